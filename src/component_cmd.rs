//! `updraft component <name>`: run one component of the bench as its own process, on
//! a bus, so that it can be started alone or replaced by a user's own (their plant,
//! say). `updraft run` starts every component this way.
//!
//! Exit status: see [`EXIT_STATUS_HELP`].

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;
use updraft_runtime::{ClockMode, ComponentId, Exit};

use crate::CliResult;
use crate::process::{self, Ending, ProcessConfig};
use crate::scenario_args::ScenarioArgs;

/// Exit status of a component stopped early by a shutdown request or because the
/// process that started it went away.
pub const EXIT_STOPPED: u8 = 3;

/// The exit statuses, for `--help`.
pub const EXIT_STATUS_HELP: &str = "\
Exit status:
  0    the component completed the run
  1    error (printed as `<name>: error: ...`)
  2    invalid arguments (the usage error is printed)
  3    stopped early: `updraft run` asked it to stop, or the process that started
       it went away
  75   crashed on purpose (thermal-estimator under faults.kind = restart):
       `updraft run` starts a new one
  130  stopped by SIGINT (128 + 2)
  143  stopped by SIGTERM (128 + 15)";

#[derive(Args, Debug, Clone)]
pub struct ComponentArgs {
    /// The component to run.
    #[arg(value_enum)]
    pub name: ComponentId,
    /// Bus name: services are `updraft/<bus>/...`; every process of a run uses the same.
    #[arg(long, default_value = updraft_interfaces::DEFAULT_BUS)]
    pub bus: String,
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// The clock: every process of a run uses the same.
    #[arg(long, value_enum, default_value_t = ClockMode::Lockstep)]
    pub clock: ClockMode,
    /// flight-recorder: the MCAP file to write.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// flight-recorder: replace an existing --out file (never writes through a symlink).
    #[arg(long)]
    pub force: bool,
    /// thermal-estimator: particle-cloud rate of a particle filter, Hz of sim time (0: none).
    #[arg(long, default_value_t = crate::process::estimator::DEFAULT_CLOUD_HZ)]
    pub cloud_hz: f64,
    /// log-replay (required) and flight-recorder: the IGC flight replayed.
    #[arg(long, value_name = "FILE.igc")]
    pub replay: Option<PathBuf>,
    /// thermal-estimator: particles kept in the decimated cloud.
    #[arg(long, default_value_t = crate::process::estimator::DEFAULT_CLOUD_PARTICLES)]
    pub cloud_particles: usize,
    #[command(flatten)]
    pub mavlink: crate::mavlink_args::MavlinkArgs,
    /// mavlink-bridge: the autopilot is sim-plant's simulated one (the plant keeps the
    /// clock; `updraft run --mavlink-loopback`).
    #[arg(long)]
    pub mavlink_loopback: bool,
    /// thermal-estimator: this process replaces the one that crashed (exit status 75)
    /// for the N-th time under `faults.kind = "restart"`; it handles the ticks after
    /// that crash's fault window (`updraft run` passes it).
    #[arg(long, value_name = "N", default_value_t = 0)]
    pub restarted: u64,
}

/// Runs the component; its exit status is one of [`EXIT_STATUS_HELP`].
pub fn run(args: ComponentArgs) -> CliResult<ExitCode> {
    let name = args.name;
    let cfg = ProcessConfig {
        bus: args.bus,
        // `updraft run` passes a concrete scenario; a component started by hand with a
        // draw resolves it as every other process would (the same seed, the same draw).
        scenario: updraft_models::draw::resolve_draw(&args.scenario.load()?),
        clock: args.clock,
        out: args.out,
        force: args.force,
        cloud_hz: args.cloud_hz,
        cloud_particles: args.cloud_particles,
        mavlink: args.mavlink.options(args.mavlink_loopback),
        replay: args.replay,
        restarted: args.restarted,
    };
    Ok(match process::run(name, &cfg)? {
        Ending::Completed => ExitCode::SUCCESS,
        Ending::Stopped(why) => {
            let (why, code) = match why {
                Exit::Signal(s) => (s.name(), s.exit_code()),
                Exit::ShutdownRequested => ("shutdown request", EXIT_STOPPED),
                Exit::Orphaned => ("parent process gone", EXIT_STOPPED),
                Exit::Done => ("done", EXIT_STOPPED),
            };
            eprintln!("{name}: stopped ({why})");
            ExitCode::from(code)
        }
    })
}
