//! `updraft`: the command-line front end and launcher.
//!
//! Each subcommand lives in its own module; this file parses the flags (into types,
//! up front), dispatches, and is the one place that reports an error and the one rule
//! for a closed standard output:
//!
//! - every command returns `Result`; an error is printed here as `error: ...` (a
//!   component process prefixes its name: `thermal-estimator: error: ...`), exit status 1;
//! - every command writes standard output through [`out`] (or a writer whose
//!   `io::Error` it returns), so a write to a closed pipe (`updraft scenario default
//!   | head -1`) is an `io::Error` of kind `BrokenPipe`, never a panic; reaching
//!   here, it ends the program quietly with exit status 0: the reader wanted no
//!   more.

use clap::{Parser, Subcommand};
use std::process::ExitCode;

mod bench_cmd;
mod campaign_cmd;
mod component_cmd;
#[cfg(test)]
mod fuzz;
mod log_cmd;
mod mavlink_args;
mod model_cmd;
mod process;
mod progress;
mod replay_cmd;
mod run_checks;
mod run_cmd;
mod scenario_args;
mod scenario_cmd;
mod sim_cmd;

/// An error a command reports to the user; printed by `main` as `error: ...`, exit
/// status 1 (a broken pipe excepted: see the module docs).
pub type Error = Box<dyn std::error::Error>;

/// What a command returns: `CliResult` for those that succeed with status 0, and
/// `CliResult<ExitCode>` for those with statuses of their own (`run`, `component`).
pub type CliResult<T = ()> = Result<T, Error>;

/// A value parser over a type's own list of names (its `ALL` by its `name`), with a
/// line of `--help` for each value (`help` is a `match`, so a new value cannot go
/// without one): `--help` lists the possible values and clap rejects others, and the
/// list is never copied into the CLI. Exact match, unless the argument sets
/// `ignore_case`.
pub fn named_with_help<T: Copy + Send + Sync + 'static>(
    all: &'static [T],
    name: fn(T) -> &'static str,
    help: fn(T) -> &'static str,
) -> impl clap::builder::TypedValueParser<Value = T> {
    values(all, name, Some(help))
}

fn values<T: Copy + Send + Sync + 'static>(
    all: &'static [T],
    name: fn(T) -> &'static str,
    help: Option<fn(T) -> &'static str>,
) -> impl clap::builder::TypedValueParser<Value = T> {
    use clap::builder::{PossibleValue, PossibleValuesParser, TypedValueParser};
    let possible = all.iter().map(move |&v| {
        let p = PossibleValue::new(name(v));
        match help {
            Some(h) => p.help(h(v)),
            None => p,
        }
    });
    PossibleValuesParser::new(possible).map(move |s| {
        *all.iter()
            .find(|&&v| name(v).eq_ignore_ascii_case(&s))
            .expect("clap accepts only the possible values")
    })
}

/// Standard output, written one way by every command: the write error comes back to
/// the caller (and on to `main`) instead of `print!`'s panic on a closed pipe.
pub mod out {
    use std::fmt::Display;
    use std::io::{self, Write};

    /// Writes `text` as is, and flushes.
    pub fn print(text: impl Display) -> io::Result<()> {
        let mut o = io::stdout().lock();
        write!(o, "{text}")?;
        o.flush()
    }

    /// Writes `text` and a newline, and flushes.
    pub fn println(text: impl Display) -> io::Result<()> {
        print(format_args!("{text}\n"))
    }

    /// Whether `e`, or an error it was made from, is a write to a closed pipe.
    pub fn is_broken_pipe(e: &(dyn std::error::Error + 'static)) -> bool {
        let mut cause = Some(e);
        while let Some(c) = cause {
            if c.downcast_ref::<io::Error>()
                .is_some_and(|io| io.kind() == io::ErrorKind::BrokenPipe)
            {
                return true;
            }
            cause = c.source();
        }
        false
    }
}

/// Updraft: find and characterise thermals from a small aircraft's own energy
/// measurements (a regularized adaptive particle filter over Allen's updraft model).
#[derive(Parser)]
#[command(name = "updraft", version, about, long_about = None, propagate_version = true)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

// Parsed once per process: the size of the largest variant does not matter.
#[allow(clippy::large_enum_variant)]
#[derive(Subcommand)]
enum Command {
    /// Run the multi-process bench: every component its own process over iceoryx2,
    /// every topic recorded to MCAP; prints the run summary.
    #[command(after_help = run_cmd::EXIT_STATUS_HELP)]
    Run(run_cmd::RunArgs),
    /// Monte Carlo campaign: every estimator on the same flights; Table II and sweeps.
    Campaign(CampaignCommand),
    /// Run one component of the bench as its own process (what `run` starts).
    #[command(after_help = component_cmd::EXIT_STATUS_HELP)]
    Component(component_cmd::ComponentArgs),
    /// Benchmarks (the estimator's update time).
    #[command(subcommand)]
    Bench(bench_cmd::BenchCommand),
    /// Inspect a recorded MCAP flight log: info, summary, plots, export.
    #[command(subcommand)]
    Log(log_cmd::LogCommand),
    /// Evaluate the physics models (Allen's updraft model) on CSV input.
    #[command(subcommand)]
    Model(model_cmd::ModelCommand),
    /// List, print or check scenarios (embedded ones and files).
    #[command(subcommand)]
    Scenario(scenario_cmd::ScenarioCommand),
    /// Run a scenario in-process (every core in one loop) and print its summary.
    Sim(sim_cmd::SimArgs),
    /// Replay a real flight (IGC) through the estimators in one process: MCAP logs and
    /// the score against the flight's own circling.
    Replay(replay_cmd::ReplayArgs),
}

/// `updraft campaign [OPTIONS] --out DIR` or `updraft campaign merge DIR...`.
#[derive(clap::Args)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
struct CampaignCommand {
    #[command(subcommand)]
    merge: Option<CampaignSub>,
    /// The scenario every run flies; its seed is the campaign's (run i flies with
    /// derive_seed(seed, i), and with a [thermal_field.draw] draws its own thermal
    /// from that seed).
    #[command(flatten)]
    scenario: scenario_args::ScenarioArgs,
    /// Present whenever `merge` is not (clap requires `--out` then).
    #[command(flatten)]
    args: Option<campaign_cmd::CampaignArgs>,
}

#[derive(Subcommand)]
enum CampaignSub {
    /// Combine the output directories of `--shard K/N` campaigns exactly.
    Merge(campaign_cmd::MergeArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    // Several component processes share one terminal: their errors carry the name.
    let prefix = match &cli.command {
        Command::Component(a) => format!("{}: ", a.name),
        _ => String::new(),
    };
    match run(cli) {
        Ok(code) => code,
        Err(e) if out::is_broken_pipe(e.as_ref()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("{prefix}error: {e}");
            ExitCode::FAILURE
        }
    }
}

/// Runs the command; its exit status, or the error [`main`] reports.
fn run(cli: Cli) -> CliResult<ExitCode> {
    let done = |r: CliResult| r.map(|()| ExitCode::SUCCESS);
    match cli.command {
        Command::Run(a) => run_cmd::run(&a),
        Command::Component(a) => component_cmd::run(a),
        Command::Bench(c) => done(bench_cmd::run(c)),
        Command::Campaign(c) => done(match (c.merge, c.args) {
            (Some(CampaignSub::Merge(m)), _) => campaign_cmd::merge(m),
            (None, Some(a)) => campaign_cmd::run(a, &c.scenario),
            (None, None) => Err("campaign needs --out DIR, or `merge DIR...`".into()),
        }),
        Command::Log(c) => done(log_cmd::run(c)),
        Command::Model(c) => done(model_cmd::run(c)),
        Command::Scenario(c) => done(scenario_cmd::run(c)),
        Command::Sim(a) => done(sim_cmd::run(a)),
        Command::Replay(a) => done(replay_cmd::run(a)),
    }
}

#[cfg(test)]
mod tests {
    use clap::ValueEnum;
    use updraft_runtime::{ClockMode, ComponentId};

    #[test]
    fn command_line_values_are_the_types_own_names() {
        // What `run` passes to its children (`--clock <name>`, `component <name>`)
        // parses back to the same value.
        for c in ClockMode::value_variants() {
            assert_eq!(c.to_possible_value().unwrap().get_name(), c.name());
        }
        for c in ComponentId::value_variants() {
            assert_eq!(ComponentId::from_str(c.name(), false), Ok(*c));
        }
        assert_eq!(
            ComponentId::value_variants().len(),
            ComponentId::PROCESSES.len()
        );
    }

    #[test]
    fn broken_pipe_is_found_anywhere_in_the_chain() {
        #[derive(Debug)]
        struct Wrapper(std::io::Error);
        impl std::fmt::Display for Wrapper {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                write!(f, "writing: {}", self.0)
            }
        }
        impl std::error::Error for Wrapper {
            fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
                Some(&self.0)
            }
        }
        let pipe = || std::io::Error::from(std::io::ErrorKind::BrokenPipe);
        assert!(super::out::is_broken_pipe(&pipe()));
        assert!(super::out::is_broken_pipe(&Wrapper(pipe())));
        let other = std::io::Error::from(std::io::ErrorKind::PermissionDenied);
        assert!(!super::out::is_broken_pipe(&Wrapper(other)));
        let e: super::Error = "a message".into();
        assert!(!super::out::is_broken_pipe(e.as_ref()));
    }
}
