//! `updraft replay FILE.igc`: a real flight through the estimators in one process —
//! the IGC log in place of the plant and the sensor bridge, the project's own energy
//! estimator and estimators on it, each estimator's MCAP log as `run` writes it, and
//! the score against the flight's own circling (and a reference CSV, if given).

use std::path::{Path, PathBuf};
use std::time::Instant;

use clap::{Args, ValueEnum};
use serde::Serialize;
use updraft_interfaces::{EstimatorKind, Scenario};
use updraft_log_replay::circling::{CirclingPhase, circling_phases};
use updraft_log_replay::igc::{self, Flight, Limits};
use updraft_log_replay::polar::{DEFAULT_GLIDER, GLIDERS, GliderPolar, Polar};
use updraft_log_replay::replay::{AltitudeSource, DEFAULT_VARIO_LAG_S, Replay, ReplayConfig};
use updraft_log_replay::run::{GeoReference, Restart, run_estimator, write_log};
use updraft_log_replay::score::{
    Distances, FlightScore, LOCK_TARGET_S, LOCK_TARGET_TURNS, ReferenceThermal, read_reference,
    reference_of_turns, score_flight, score_reference, write_reference,
};
use updraft_models::airframe::Airframe;

use crate::{CliResult, Error, out, scenario_args::ScenarioArgs};

/// The estimators `replay` runs unless told.
pub const DEFAULT_FILTERS: [EstimatorKind; 3] = [
    EstimatorKind::Rapf,
    EstimatorKind::Ekf,
    EstimatorKind::Centroid,
];

#[derive(Args, Debug)]
pub struct ReplayArgs {
    /// The IGC file (at most 32 MiB).
    pub file: PathBuf,
    /// The MCAP log; with several filters, one file each, the filter's name added
    /// before the extension (`replay-rapf.mcap`).
    #[arg(long, default_value = "replay.mcap")]
    pub out: PathBuf,
    /// Replace existing output files (a symlink there is replaced, never followed).
    #[arg(long)]
    pub force: bool,
    /// Estimators to run, each on the same replay.
    #[arg(long, value_enum, value_delimiter = ',', default_values_t = DEFAULT_FILTERS)]
    pub filters: Vec<EstimatorKind>,
    /// The sink polar: `auto` (the file's glider type if it names a known glider, else
    /// ls8-15m), a named polar (asg29e-18m, ls8-15m, discus2b, ask21, std-cirrus), or
    /// `scenario` (the scenario's `[aircraft]` drag polar).
    #[arg(long, default_value = "auto", value_name = "auto|NAME|scenario")]
    pub polar: String,
    /// The altitude the replay uses (`auto`: pressure, unless the file's never moves).
    #[arg(long, value_enum, default_value_t = Altitude::Auto)]
    pub altitude: Altitude,
    /// Ignore the TAS extension: airspeed from ground speed and the circling wind.
    #[arg(long)]
    pub no_tas: bool,
    /// Ignore the VAT extension: total energy from height and airspeed.
    #[arg(long)]
    pub no_vario: bool,
    /// The vario's lag, s: each fix's netto is taken from the reading this much later
    /// (a damped vario reports the air it flew through about a second before; 0 takes
    /// every reading at its own fix).
    #[arg(long, default_value_t = DEFAULT_VARIO_LAG_S, value_name = "S")]
    pub vario_lag: f64,
    /// Also score against reference thermals (CSV
    /// `utc_s,lat_deg,lon_deg,drift_north_mps,drift_east_mps`).
    #[arg(long, value_name = "CSV")]
    pub reference: Option<PathBuf>,
    /// Write the flight's own turn centres as a reference CSV.
    #[arg(long, value_name = "CSV")]
    pub reference_out: Option<PathBuf>,
    /// The particle filters' noise floor K2, W: `auto` is m g times the flight's own
    /// netto noise per fix (the robust scatter of fix-to-fix differences), `scenario`
    /// the scenario's `filter.k2_w`, or a number.
    #[arg(long, default_value = "auto", value_name = "auto|scenario|W")]
    pub k2: String,
    /// When an estimator starts afresh: `auto` (the EKF at every circling start, as
    /// ArduSoar resets it on entering thermal mode; the others never), `never`, or
    /// `circling` (every estimator at every circling start, detected online).
    #[arg(long, value_enum, default_value_t = RestartArg::Auto)]
    pub restart: RestartArg,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
    /// The scenario whose estimator settings (`filter.*`), energy mass and seed the
    /// replay uses (its world and guidance are not used); the embedded `replay` if
    /// omitted.
    #[command(flatten)]
    pub scenario: ScenarioArgs,
}

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum RestartArg {
    Auto,
    Never,
    Circling,
}

impl RestartArg {
    fn restart(self) -> Restart {
        match self {
            Self::Auto => Restart::Auto,
            Self::Never => Restart::Never,
            Self::Circling => Restart::Circling,
        }
    }
}

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum Altitude {
    Auto,
    Pressure,
    Gnss,
}

/// One estimator's replay.
#[derive(Debug, Serialize)]
pub struct FilterResult {
    pub filter: String,
    pub out: String,
    pub estimates: u64,
    pub locked_estimates: u64,
    pub energy_rejected: u64,
    pub estimator_rejected: u64,
    pub score: FlightScore,
    pub reference: Option<Distances>,
    /// Wall time of the estimator over the whole replay, and of writing the log, s.
    pub estimator_wall_s: f64,
    pub write_wall_s: f64,
    /// Flight duration over (parse + replay + estimator) wall time.
    pub real_time_factor: f64,
}

/// What `replay` reports.
#[derive(Debug, Serialize)]
pub struct ReplayReport {
    pub file: String,
    pub glider_type: Option<String>,
    pub polar: String,
    pub altitude: String,
    pub used_tas: bool,
    pub used_vario: bool,
    pub duration_s: f64,
    pub skips: igc::Skips,
    pub counts: updraft_log_replay::replay::ReplayCounts,
    pub geo: GeoReference,
    pub phases: Vec<CirclingPhase>,
    /// Wall time of parsing and replaying the file, s.
    pub parse_wall_s: f64,
    /// The netto noise per fix (m/s) and the K2 used (W).
    pub netto_noise_mps: Option<f64>,
    pub k2_w: f64,
    pub filters: Vec<FilterResult>,
}

/// The scenario of a replay: `args`' scenario, or without one the embedded `replay`
/// (the particle filters' settings for a logged flight), with `args`' overrides.
pub fn replay_scenario(args: &ScenarioArgs) -> Result<Scenario, Error> {
    if args.scenario.is_some() {
        return args.load();
    }
    ScenarioArgs {
        scenario: Some(PathBuf::from(REPLAY_SCENARIO)),
        ..args.clone()
    }
    .load()
}

/// The embedded scenario a replay takes unless given one.
pub const REPLAY_SCENARIO: &str = "replay";

/// The polar `--polar` names for `flight`.
pub fn choose_polar(name: &str, flight: &Flight, scenario: &Scenario) -> Result<Polar, Error> {
    match name {
        "auto" => {
            let g = flight
                .glider_type
                .as_deref()
                .and_then(GliderPolar::for_glider_type)
                .or_else(|| GliderPolar::by_name(DEFAULT_GLIDER))
                .ok_or("the default polar is missing")?;
            Ok(g.polar())
        }
        "scenario" => {
            let af = Airframe::from_aircraft(&scenario.aircraft);
            af.validate()?;
            Ok(Polar::Airframe(af))
        }
        n => GliderPolar::by_name(n)
            .map(GliderPolar::polar)
            .ok_or_else(|| {
                let names: Vec<&str> = GLIDERS.iter().map(|g| g.name).collect();
                format!(
                    "unknown polar `{n}`: auto, scenario or one of {}",
                    names.join(", ")
                )
                .into()
            }),
    }
}

/// Parses and replays `file` (the common first half of `replay` and `run --replay`).
pub fn load_replay(
    file: &Path,
    polar: &str,
    altitude: Altitude,
    no_tas: bool,
    no_vario: bool,
    vario_lag_s: f64,
    scenario: &Scenario,
) -> Result<(Flight, Replay, GeoReference), Error> {
    if scenario.faults.enabled() {
        // A replayed flight's data are the log's own; no sensor bridge alters them, and
        // its ticks are fixes, not the fault windows' plant ticks.
        return Err(format!(
            "faults.kind = {}: fault injection is for simulated flights, not a replay \
             (leave [faults] out of the scenario)",
            scenario.faults.kind.name()
        )
        .into());
    }
    let flight =
        igc::read_file(file, &Limits::default()).map_err(|e| format!("{}: {e}", file.display()))?;
    let polar = choose_polar(polar, &flight, scenario)?;
    let mut cfg = ReplayConfig::new(polar, scenario.aircraft.mass_kg);
    cfg.altitude = match altitude {
        Altitude::Auto => AltitudeSource::Auto,
        Altitude::Pressure => AltitudeSource::Pressure,
        Altitude::Gnss => AltitudeSource::Gnss,
    };
    cfg.use_tas = !no_tas;
    cfg.use_vario = !no_vario;
    if !(vario_lag_s.is_finite() && (0.0..=30.0).contains(&vario_lag_s)) {
        return Err(format!("--vario-lag {vario_lag_s}: a lag in [0, 30] s").into());
    }
    cfg.vario_lag_s = vario_lag_s;
    let replay = Replay::new(&flight, &cfg)
        .ok_or_else(|| format!("{}: the glider never flies in this log", file.display()))?;
    if replay.ticks.is_empty() {
        return Err(format!("{}: no fix in flight to replay", file.display()).into());
    }
    let geo = GeoReference::of(
        &replay,
        flight.date,
        &file.display().to_string(),
        polar.name(),
    );
    Ok((flight, replay, geo))
}

/// The replay `updraft run --replay` runs (every process computes the same one: the
/// file's own polar choice, pressure altitude, TAS and VAT when present, the default
/// vario lag).
pub fn bench_replay(file: &Path, scenario: &Scenario) -> Result<Replay, Error> {
    bench_load(file, scenario).map(|(_, r, _)| r)
}

/// The georeference of [`bench_replay`].
pub fn bench_geo(file: &Path, scenario: &Scenario) -> Result<GeoReference, Error> {
    bench_load(file, scenario).map(|(_, _, g)| g)
}

/// [`load_replay`] with `updraft replay`'s defaults.
fn bench_load(file: &Path, scenario: &Scenario) -> Result<(Flight, Replay, GeoReference), Error> {
    let (no_tas, no_vario) = (false, false);
    load_replay(
        file,
        "auto",
        Altitude::Auto,
        no_tas,
        no_vario,
        DEFAULT_VARIO_LAG_S,
        scenario,
    )
}

/// The K2 of `--k2 auto` (W): m g times the replay's netto noise per fix, or the
/// scenario's without enough fixes.
pub fn auto_k2_w(replay: &Replay, scenario: &Scenario) -> f64 {
    replay.netto_noise_mps().map_or(scenario.filter.k2_w, |n| {
        scenario.aircraft.mass_kg * updraft_interfaces::physics::G_MPS2 * n
    })
}

/// The output path of `kind` when several filters run.
fn out_path(out: &Path, kind: EstimatorKind, several: bool) -> PathBuf {
    if !several {
        return out.to_path_buf();
    }
    let stem = out
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let ext = out.extension().map(|e| e.to_string_lossy().into_owned());
    let name = match ext {
        Some(e) => format!("{stem}-{}.{e}", kind.name()),
        None => format!("{stem}-{}", kind.name()),
    };
    out.with_file_name(name)
}

pub fn run(args: ReplayArgs) -> CliResult {
    let scenario = replay_scenario(&args.scenario)?;
    if args.filters.is_empty() {
        return Err("--filters needs at least one estimator".into());
    }
    let reference: Option<Vec<ReferenceThermal>> = match &args.reference {
        Some(p) => {
            let f = std::fs::File::open(p).map_err(|e| format!("{}: {e}", p.display()))?;
            Some(read_reference(f).map_err(|e| format!("{}: {e}", p.display()))?)
        }
        None => None,
    };
    let started = Instant::now();
    let (flight, replay, geo) = load_replay(
        &args.file,
        &args.polar,
        args.altitude,
        args.no_tas,
        args.no_vario,
        args.vario_lag,
        &scenario,
    )?;
    let parse_wall_s = started.elapsed().as_secs_f64();
    let navs: Vec<_> = replay.ticks.iter().map(|t| t.nav).collect();
    let phases = circling_phases(&updraft_log_replay::track_of(&navs));
    if let Some(p) = &args.reference_out {
        let f = updraft_interfaces::files::create_new(p, args.force)?;
        let rows = reference_of_turns(&phases, &replay.frame, replay.utc_start_s);
        write_reference(std::io::BufWriter::new(f), &rows)
            .map_err(|e| format!("{}: {e}", p.display()))?;
    }
    let duration_s = replay.duration_s();
    let noise = replay.netto_noise_mps();
    let k2_w = match args.k2.as_str() {
        "scenario" => scenario.filter.k2_w,
        "auto" => auto_k2_w(&replay, &scenario),
        v => v
            .parse::<f64>()
            .ok()
            .filter(|k| k.is_finite() && *k > 0.0)
            .ok_or_else(|| format!("--k2 {v}: auto, scenario or a positive number of watts"))?,
    };
    let several = args.filters.len() > 1;
    let mut filters = Vec::new();
    for &kind in &args.filters {
        let mut s = scenario.clone();
        s.filter.kind = kind;
        s.filter.k2_w = k2_w;
        s.name = format!("replay-{}", kind.name());
        let t0 = Instant::now();
        let record = run_estimator(&replay, &s, args.restart.restart());
        let estimator_wall_s = t0.elapsed().as_secs_f64();
        let path = out_path(&args.out, kind, several);
        let t1 = Instant::now();
        let file = updraft_interfaces::files::create_new(&path, args.force)?;
        write_log(
            std::io::BufWriter::new(file),
            &s,
            env!("CARGO_PKG_VERSION"),
            &geo,
            &replay,
            &record,
        )?;
        let write_wall_s = t1.elapsed().as_secs_f64();
        filters.push(FilterResult {
            filter: kind.name().to_string(),
            out: path.display().to_string(),
            estimates: record.estimates.len() as u64,
            locked_estimates: record.estimates.iter().filter(|e| e.locked).count() as u64,
            energy_rejected: record.energy_rejected,
            estimator_rejected: record.estimator_rejected,
            score: score_flight(&phases, &record.estimates, replay.utc_start_s),
            reference: reference
                .as_ref()
                .map(|r| score_reference(r, &record.estimates, &replay.frame, replay.utc_start_s)),
            estimator_wall_s,
            write_wall_s,
            real_time_factor: duration_s / (parse_wall_s + estimator_wall_s),
        });
    }
    let report = ReplayReport {
        file: args.file.display().to_string(),
        glider_type: flight.glider_type.clone(),
        polar: geo.polar.clone(),
        altitude: geo.altitude.clone(),
        used_tas: replay.used_tas,
        used_vario: replay.used_vario,
        duration_s,
        skips: flight.skips,
        counts: replay.counts,
        geo,
        phases,
        parse_wall_s,
        netto_noise_mps: noise,
        k2_w,
        filters,
    };
    if args.json {
        out::println(serde_json::to_string_pretty(&report)?)?;
    } else {
        out::print(report_text(&report))?;
    }
    Ok(())
}

fn opt(v: Option<f64>, digits: usize) -> String {
    v.map_or("–".into(), |v| format!("{v:.digits$}"))
}

fn hms(utc_s: f64) -> String {
    let s = utc_s.rem_euclid(86_400.0).round() as u64;
    format!("{:02}:{:02}:{:02}", s / 3600, (s / 60) % 60, s % 60)
}

/// The text report: the flight, its circling phases, one row per estimator.
pub fn report_text(r: &ReplayReport) -> String {
    let mut s = String::new();
    let c = &r.counts;
    s.push_str(&format!(
        "{}: {} ({:.0} s in flight, {} fixes, {} ticks; {} skipped lines, {} on the ground, \
         {} engine, {} gaps)\n",
        r.file,
        r.glider_type.as_deref().unwrap_or("glider type unknown"),
        r.duration_s,
        c.fixes,
        c.ticks,
        r.skips.total(),
        c.on_ground,
        c.engine_running,
        c.gaps
    ));
    s.push_str(&format!(
        "  polar {}, altitude {}, airspeed {}, total energy {}; origin {:.5}°, {:.5}°, UTC start {}{}\n",
        r.polar,
        r.altitude,
        if r.used_tas { "TAS" } else { "ground speed − circling wind" },
        if r.used_vario { "VAT" } else { "height + airspeed" },
        r.geo.origin_lat_deg,
        r.geo.origin_lon_deg,
        hms(r.geo.utc_start_s),
        r.geo.date.as_deref().map(|d| format!(" on {d}")).unwrap_or_default()
    ));
    s.push_str(&format!(
        "  netto noise per fix {} m/s, K2 {:.1} W\n",
        opt(r.netto_noise_mps, 2),
        r.k2_w
    ));
    s.push_str(&format!(
        "  circling phases (≥ 2 turns): {}, of ≥ {LOCK_TARGET_TURNS} turns: {}\n",
        r.phases.len(),
        r.phases
            .iter()
            .filter(|p| p.turns.len() >= LOCK_TARGET_TURNS)
            .count()
    ));
    s.push_str("\n| estimator | estimates | locked | predictive median / p90 (m) | persistence median / p90 (m) | ≥3-turn phases locked ≤ 45 s (near ≤ 60 m) | median lock time (s) | median distance at lock (m) | reference median / p90 (m) | × real time |\n|---|---|---|---|---|---|---|---|---|---|\n");
    for f in &r.filters {
        let sc = &f.score;
        s.push_str(&format!(
            "| {} | {} | {} | {} / {} | {} / {} | {}/{} ({}) | {} | {} | {} | {:.0} |\n",
            f.filter,
            f.estimates,
            f.locked_estimates,
            opt(sc.estimate.median_m, 1),
            opt(sc.estimate.p90_m, 1),
            opt(sc.persistence.median_m, 1),
            opt(sc.persistence.p90_m, 1),
            sc.long_phases_locked_in_time,
            sc.long_phases,
            sc.long_phases_near_locked_in_time,
            opt(sc.median_lock_time_s, 0),
            opt(sc.median_lock_distance_m, 0),
            f.reference
                .map(|d| format!("{} / {}", opt(d.median_m, 1), opt(d.p90_m, 1)))
                .unwrap_or("–".into()),
            f.real_time_factor
        ));
    }
    s.push_str(&format!(
        "\nper phase (lock time s, predictive median m; {LOCK_TARGET_S:.0} s target from {LOCK_TARGET_TURNS} turns):\n"
    ));
    for (i, p) in r.phases.iter().enumerate() {
        s.push_str(&format!(
            "  {:>2} {} {:>4.0} s {:>2} turns climb {:+.1} m/s drift {:.1} m/s |",
            i + 1,
            hms(r.geo.utc_s(p.start_s)),
            p.duration_s(),
            p.turns.len(),
            p.climb_mps,
            p.drift_ne_mps[0].hypot(p.drift_ne_mps[1])
        ));
        for f in &r.filters {
            let ps = &f.score.phases[i];
            s.push_str(&format!(
                " {} {} {}",
                f.filter,
                opt(ps.lock_time_s, 0),
                opt(ps.estimate.median_m, 0)
            ));
        }
        if let Some(f) = r.filters.first() {
            s.push_str(&format!(
                " | persistence {}",
                opt(f.score.phases[i].persistence.median_m, 0)
            ));
        }
        s.push('\n');
    }
    for f in &r.filters {
        s.push_str(&format!("wrote {}\n", f.out));
    }
    s
}
