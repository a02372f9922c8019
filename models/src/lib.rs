//! Updraft's physics: pure functions and plain data, no I/O, no IPC.
//!
//! - [`updraft`]: the Allen (2006) updraft model of one thermal (the MATLAB reference
//!   function, the printed equations, a Gaussian variant), its gradient, and the
//!   regional statistics. The particle filter's hot path.
//! - [`field`]: the true thermal field the simulator flies through: thermals that
//!   drift, whose `zi` and `w*` wander and whose strength is perturbed by a
//!   Gauss–Markov gain, summed under one environmental sink.
//! - [`lift`]: the lift trigger of ArduPilot's soaring mode (filtered netto above a
//!   threshold for a time).
//! - [`draw`]: the climatology draw of a run's thermals (`[thermal_field.draw]`).
//! - [`airframe`]: a small electric motor glider's parabolic drag polar (lift, drag,
//!   stall, sink rate).
//! - [`energy`]: the aircraft energy equations: total energy, the air-mass energy rate
//!   measured from on-board data, and the expected rate given a thermal hypothesis (the
//!   observation model).
//! - [`turbulence`]: Dryden gusts (MIL-F-8785C) with the convective boundary layer's
//!   intensities and length scales, a seeded process the simulator adds to the air.
//!
//! Conventions (`MODEL.md`): SI units, carried in names (`_m`, `_mps`, `_w`, `_n`,
//! `_kg`, `_rad`); the fixed frame is NED with the origin on the ground, `h = -z` is
//! the height above ground; the updraft speed `w` is positive up (`Wz = -w`).
#![deny(missing_docs)]

pub mod airframe;
pub mod draw;
pub mod energy;
pub mod field;
pub mod lift;
pub mod turbulence;
pub mod updraft;

pub use airframe::{Airframe, G_MPS2};
pub use energy::EnergyRateParts;
pub use field::{FieldNoise, FieldSample, ThermalField, ThermalState, life_factor};
pub use lift::{LiftTrigger, TriggerEvent};
pub use turbulence::{DrydenGusts, GustScales};
pub use updraft::{
    RegionSink, ThermalGains, UpdraftError, UpdraftModel, UpdraftSample, allen_printed,
    allen_reference, allen_reference_w, evaluate, gaussian, updraft_gradient,
};
