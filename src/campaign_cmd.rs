//! `updraft campaign`: the command line of [`updraft_campaign`] — Monte Carlo
//! evaluation of the estimators on identical flights, sweeps, shards and their merge.
//! Arguments are parsed into the library's types by clap; this module loads the
//! scenario, shows progress and prints the table.

use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use std::path::{Path, PathBuf};
use updraft_campaign::{
    By, CampaignConfig, DEFAULT_ESTIMATORS, DEFAULT_PARTICLES, DEFAULT_RUNS, EstimatorKind, Plan,
    Shard, Vary, io,
};

use crate::scenario_args::ScenarioArgs;
use crate::{CliResult, out};

#[derive(Args, Debug, Clone)]
pub struct CampaignArgs {
    /// Estimators to compare (comma-separated).
    #[arg(long, value_enum, value_delimiter = ',', default_values_t = DEFAULT_ESTIMATORS)]
    pub filters: Vec<EstimatorKind>,
    /// Particle counts for the particle filters.
    #[arg(long, value_delimiter = ',', default_values_t = DEFAULT_PARTICLES)]
    pub particles: Vec<u32>,
    /// Monte Carlo runs per cell.
    #[arg(long, default_value_t = DEFAULT_RUNS)]
    pub runs: usize,
    /// Sensitivity sweep: one scenario key and its values, e.g.
    /// `filter.update_hz=1,2,5,10` or `thermal_field.truth_model=allen-reference,gaussian`.
    #[arg(long, value_name = "KEY=V1,V2,...")]
    pub vary: Option<Vary>,
    /// Also split the table by a drawn value (a scenario with [thermal_field.draw],
    /// e.g. `--scenario climatology`): one table per bin in table.md. `KEY` (3 bins of
    /// equal run counts; one per model for thermal.truth_model), `KEY:N` (N such
    /// bins) or `KEY=E1,E2,...` (edges: < E1, [E1, E2), ..., ≥ Ek). KEY is a drawn
    /// column of runs.csv: thermal.zi_m, thermal.wstar_mps, thermal.height_m,
    /// thermal.drift_mps, thermal.drift_dir_deg, thermal.radius_gain,
    /// thermal.strength_gain, thermal.gain_sigma, thermal.gain_tau_s,
    /// thermal.truth_model.
    #[arg(long, value_name = "KEY[:N]|KEY=E1,E2,...")]
    pub by: Option<By>,
    /// Output directory (created): table.md, runs.csv, summary.json, campaign.json
    /// (and plots of a sweep).
    #[arg(long)]
    pub out: PathBuf,
    /// Replace the results of an earlier campaign in --out.
    #[arg(long)]
    pub force: bool,
    /// Run only shard K of N (1-based, `K/N`): runs i with i mod N = K − 1.
    #[arg(long, value_name = "K/N")]
    pub shard: Option<Shard>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

#[derive(Args, Debug, Clone)]
pub struct MergeArgs {
    /// Shard output directories to combine.
    #[arg(required = true)]
    pub dirs: Vec<PathBuf>,
    /// Output directory for the merged table (default: the first directory's parent
    /// /merged); never one of the shards.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Replace the results of an earlier merge in --out.
    #[arg(long)]
    pub force: bool,
}

/// Runs the campaign of `scenario` (its seed is the campaign seed: run i flies with
/// `derive_seed(seed, i)`).
pub fn run(args: CampaignArgs, scenario: &ScenarioArgs) -> CliResult {
    let mut config = CampaignConfig::new(scenario.load()?);
    config.estimators = args.filters;
    config.particles = args.particles;
    config.runs = args.runs;
    config.vary = args.vary;
    config.shard = args.shard;
    config.by = args.by;
    config.threads = args.jobs.unwrap_or(config.threads);
    let plan = Plan::new(&config)?;
    io::check_out_dir(&args.out, args.force, &[])?;

    let bar = if args.quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(plan.flights() as u64)
    };
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} campaign [{elapsed_precise}] {bar:40} {pos}/{len} flights (eta {eta})",
        )
        .expect("valid template"),
    );
    let campaign = updraft_campaign::run(&plan, &|| bar.inc(1));
    bar.finish_and_clear();
    let table = io::write_dir(&args.out, &campaign?, args.force)?;
    out::print(table)?;
    eprintln!(
        "wrote {}/{{{},{},{},{}}}",
        args.out.display(),
        io::TABLE_MD,
        io::RUNS_CSV,
        io::SUMMARY_JSON,
        io::CAMPAIGN_JSON
    );
    Ok(())
}

/// `updraft campaign merge`: combines shard directories exactly.
pub fn merge(args: MergeArgs) -> CliResult {
    let out = args.out.clone().unwrap_or_else(|| {
        args.dirs[0]
            .parent()
            .unwrap_or(Path::new("."))
            .join("merged")
    });
    io::check_out_dir(&out, args.force, &args.dirs)?;
    let parts = args
        .dirs
        .iter()
        .map(|d| io::read_dir(d).map(|c| (d.clone(), c)))
        .collect::<Result<Vec<_>, _>>()?;
    let merged = updraft_campaign::merge(parts)?;
    let table = io::write_dir(&out, &merged, args.force)?;
    out::print(table)?;
    eprintln!("merged {} rows into {}", merged.rows.len(), out.display());
    Ok(())
}
