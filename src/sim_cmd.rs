//! `updraft sim`: run a scenario through the in-process pipeline and print its summary.

use clap::Args;
use std::io::Write;
use std::path::PathBuf;
use std::time::Instant;

use crate::CliResult;

#[derive(Args)]
pub struct SimArgs {
    /// Scenario file (TOML; `-` reads standard input); the embedded default if omitted.
    #[arg(long)]
    scenario: Option<PathBuf>,
    /// Override the scenario's seed.
    #[arg(long)]
    seed: Option<u64>,
    /// Override the scenario's duration, s of sim time.
    #[arg(long)]
    duration: Option<f64>,
    /// Print the summary as JSON instead of text.
    #[arg(long)]
    json: bool,
}

pub fn run(args: SimArgs) -> CliResult {
    let mut scenario = crate::scenario_cmd::load_or_default(args.scenario.as_ref())?;
    if let Some(seed) = args.seed {
        scenario.seed = seed;
    }
    if let Some(d) = args.duration {
        let (with_d, note) = scenario.with_duration(d)?;
        if let Some(note) = note {
            eprintln!("note: {note}");
        }
        scenario = with_d;
    }
    // Overrides are checked like the file itself (names the field and its range).
    scenario.validate()?;
    let start = Instant::now();
    let record = updraft_pipeline::run(&scenario)?;
    let wall_s = start.elapsed().as_secs_f64();
    let summary = record.summary(&scenario);
    let text = if args.json {
        serde_json::to_string_pretty(&summary)?
    } else {
        format!(
            "{summary}\n  wall time            {:.1} ms ({:.0}× real time)",
            wall_s * 1e3,
            summary.duration_s / wall_s.max(1e-9)
        )
    };
    // A closed pipe (`| head`) is not an error of the run.
    match writeln!(std::io::stdout().lock(), "{text}") {
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        r => Ok(r?),
    }
}
