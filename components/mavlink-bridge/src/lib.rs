//! Companion-computer mode: the bench's components fed by an autopilot over MAVLink
//! (the `mavlink` crate, ardupilotmega dialect), and the guidance sent back.
//!
//! - [`bridge`]: the core ([`MavlinkBridge`], a plain struct, no sockets): telemetry
//!   bytes in, [`updraft_interfaces::NavState`] and [`updraft_interfaces::AirData`]
//!   out on the telemetry's own clock (the message-to-field table is in its docs);
//!   guidance commands and estimates out as MAVLink frames; link and bad-packet
//!   accounting.
//! - [`autopilot`]: the simulated autopilot of the loopback bench (the bench's sensor
//!   messages as an ArduPlane would send them; the GUIDED commands that come back
//!   checked and flown as ArduPlane flies them).
//! - [`l1`]: its navigation, ArduPlane's L1 loiter.
//! - [`address`]: the connection strings (`udpin:…`, `serial:DEVICE:BAUD`, …).
//! - [`frame`]: MAVLink 1/2 framing with every refused packet counted.
//! - [`geo`]: local north/east ↔ latitude/longitude.
//!
//! Sockets, threads and clocks live in the `updraft` binary (`src/process/mavlink.rs`).

pub mod address;
pub mod autopilot;
pub mod bridge;
pub mod frame;
pub mod geo;
pub mod l1;

pub use address::Address;
pub use bridge::{
    BridgeConfig, BridgeOutput, BridgeStats, LinkState, LiveTick, MavlinkBridge, degradation,
};
pub use mavlink;

#[cfg(test)]
mod tests;
