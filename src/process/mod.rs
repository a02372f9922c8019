//! The component processes of the bench: each component's core inside the generic
//! shell of `updraft_runtime::shell`.
//!
//! Each file here is one component's adapter: its ports (what it subscribes to and
//! publishes) and how a tick's messages become its core's input. Every process but the
//! plant runs the shell's [`updraft_runtime::shell::run_stage`] loop; the plant
//! ([`plant`]) owns the clock: lockstep (the latency barrier) or realtime (wall-clock
//! pacing); the log replay is the plant's clock with a logged flight for its world.

pub mod energy;
pub mod estimator;
pub mod guidance;
pub mod mavlink;
pub mod plant;
pub mod recorder;
pub mod sensor;

use updraft_runtime::shell::enter_realtime_scheduling;
pub use updraft_runtime::shell::{Ending, ProcessConfig};
use updraft_runtime::{ClockMode, ComponentId, RuntimeError};

/// Runs the component `id` until the run ends.
pub fn run(id: ComponentId, cfg: &ProcessConfig) -> Result<Ending, RuntimeError> {
    if cfg.clock == ClockMode::Realtime {
        enter_realtime_scheduling(id);
    }
    match id {
        ComponentId::SimPlant => plant::run(cfg),
        ComponentId::SensorBridge => sensor::run(cfg),
        ComponentId::EnergyEstimator => energy::run(cfg),
        ComponentId::ThermalEstimator => estimator::run(cfg),
        ComponentId::SoaringGuidance => guidance::run(cfg),
        ComponentId::FlightRecorder => recorder::run(cfg),
        ComponentId::LogReplay => plant::run_replay(cfg),
        ComponentId::MavlinkBridge => mavlink::run(cfg),
    }
}
