//! Updraft's contracts, written once: every topic's payload type and name, and the
//! scenario (configuration) every component is built from.
//!
//! Conventions (see `MODEL.md`): SI units, the unit in each field name; fixed frame NED
//! with the origin on the ground (`x` north, `y` east, `z` down, height `h = -z`); body
//! frame `x` nose, `y` right wing, `z` down; an updraft of `w > 0` is `Wz = -w`; sim time
//! in `u64` nanoseconds since scenario start.
//!
//! Every payload is `#[repr(C)]`, fixed size, [`ZeroCopySend`] with a versioned
//! iceoryx2 type name (iceoryx2 checks only name, size and alignment between processes,
//! so a layout change must bump the `.vN` suffix), serde-serialisable for the MCAP
//! recorder and `schemars::JsonSchema` for its channel schemas.

pub mod component;
pub mod embedded;
pub mod estimator;
pub mod faults;
pub mod files;
pub mod messages;
pub mod physics;
pub mod scenario;
pub mod scoring;
pub mod stats;
pub mod topics;

pub use component::{Component, RunEnd, Tick};
pub use embedded::{EMBEDDED, Embedded, embedded};
pub use estimator::ThermalEstimator;
pub use faults::{FaultChannel, FaultComponent, FaultConfig, FaultKind, RestartPlan};
pub use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;
pub use messages::*;
pub use scenario::*;
pub use topics::*;

/// Random streams of a run: each component draws from its own stream, derived from the
/// scenario seed, so adding draws to one never changes another's.
pub mod streams {
    pub const PLANT: u64 = 1;
    pub const SENSORS: u64 = 2;
    pub const ENERGY: u64 = 3;
    pub const FILTER: u64 = 4;
    pub const GUIDANCE: u64 = 5;
    /// The climatology draw of a scenario's thermals (`updraft_models::draw`).
    pub const DRAW: u64 = 6;
    /// Injected sensor faults (`[faults]`, applied by the sensor bridge).
    pub const FAULTS: u64 = 7;

    /// The seed of `stream` for a run seeded with `seed` (SplitMix64 of both).
    pub fn derive_seed(seed: u64, stream: u64) -> u64 {
        let mut z = seed ^ stream.wrapping_mul(0x9E37_79B9_7F4A_7C15);
        z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
}
