//! `updraft component <name>`: run one component of the bench as its own process, on
//! a bus, so that it can be started alone or replaced by a user's own (their plant,
//! say). `updraft run` starts every component this way.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;
use updraft_runtime::{ClockMode, ComponentId, Exit};

use crate::process::{self, Ending, ProcessConfig};

/// Exit status of a component stopped early by a signal or a shutdown request.
pub const EXIT_STOPPED: u8 = 3;

#[derive(Args, Debug, Clone)]
pub struct ComponentArgs {
    /// sim-plant, sensor-bridge, energy-estimator, thermal-rapf, soaring-guidance or
    /// flight-recorder.
    pub name: ComponentId,
    /// Bus name: services are `updraft/<bus>/...`; every process of a run uses the same.
    #[arg(long, default_value = updraft_interfaces::DEFAULT_BUS)]
    pub bus: String,
    /// Scenario file (TOML); the embedded default without it.
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    /// Override the scenario's seed.
    #[arg(long)]
    pub seed: Option<u64>,
    /// lockstep (deterministic, as fast as possible) or realtime (wall-clock paced).
    #[arg(long, default_value = "lockstep")]
    pub clock: ClockMode,
    /// flight-recorder: the MCAP file to write.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// thermal-rapf: particle-cloud rate, Hz of sim time (0: none).
    #[arg(long, default_value_t = 1.0)]
    pub cloud_hz: f64,
    /// thermal-rapf: particles kept in the decimated cloud.
    #[arg(long, default_value_t = 200)]
    pub cloud_particles: usize,
}

/// Runs the component; its exit status: 0 completed, [`EXIT_STOPPED`] stopped early,
/// 1 failed.
pub fn run(args: ComponentArgs) -> ExitCode {
    let name = args.name;
    match run_inner(args) {
        Ok(Ending::Completed) => ExitCode::SUCCESS,
        Ok(Ending::Stopped(why)) => {
            let why = match why {
                Exit::Signal => "signal",
                Exit::ShutdownRequested => "shutdown request",
                Exit::Orphaned => "parent process gone",
                Exit::Done => "done",
            };
            eprintln!("{name}: stopped ({why})");
            ExitCode::from(EXIT_STOPPED)
        }
        Err(e) => {
            eprintln!("{name}: error: {e}");
            ExitCode::FAILURE
        }
    }
}

fn run_inner(args: ComponentArgs) -> Result<Ending, Box<dyn std::error::Error>> {
    let mut scenario = crate::scenario_cmd::load_or_default(args.scenario.as_ref())?;
    if let Some(seed) = args.seed {
        scenario.seed = seed;
    }
    let cfg = ProcessConfig {
        bus: args.bus,
        scenario,
        clock: args.clock,
        out: args.out,
        cloud_hz: args.cloud_hz,
        cloud_particles: args.cloud_particles,
    };
    Ok(process::run(args.name, &cfg)?)
}
