//! `updraft log`: inspect a recorded MCAP flight log — what it holds, how the
//! estimator did against the truth recorded with it, its figures, and its topics as
//! CSV or JSON lines.
//!
//! Reading never panics on a bad file: a truncated file (recorder killed) or a damaged
//! chunk gives a partial result and a warning on stderr; a file that is not MCAP is an
//! error naming the file.

use std::cell::RefCell;
use std::io::Write;
use std::path::{Path, PathBuf};

use clap::{Subcommand, ValueEnum};
use updraft_flight_recorder::export::ExportError;
use updraft_flight_recorder::export::{ExportFormat, export_topic};
use updraft_flight_recorder::plot::flight::flight_plots;
use updraft_flight_recorder::{DecodeError, FlightLog, LogError, Recordable, Stamped};
use updraft_interfaces::{
    EnergyRate, NavState, PlantTruth, Scenario, ThermalEstimate, stats, topics,
};
use updraft_pipeline::summary::{soaring_summary_streams, summarize_streams};

use crate::{CliResult, Error, out};

#[derive(Subcommand)]
pub enum LogCommand {
    /// Channels, schemas, message counts and rates, time range, loss counts, scenario
    /// and version.
    Info {
        /// The MCAP file.
        file: PathBuf,
        /// Also print the recorded scenario TOML in full.
        #[arg(long)]
        scenario: bool,
    },
    /// The estimator against the truth recorded in the same file (the run summary).
    Summary {
        file: PathBuf,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Figures: map.{png,svg} and timeseries.{png,svg}.
    Plot {
        file: PathBuf,
        /// Output folder (created if missing).
        #[arg(long, default_value = "plots")]
        out: PathBuf,
        /// Replace existing figures (a symlink there is replaced, never followed).
        #[arg(long)]
        force: bool,
    },
    /// One topic as CSV or JSON lines; for a replayed flight (`updraft replay`) every
    /// row also has its UTC time (`utc_s`, seconds of the flight's first day) and the
    /// latitude/longitude of its positions (`lat_deg`, `lon_deg`; an estimate's centre
    /// `centre_lat_deg`, `centre_lon_deg`).
    Export {
        file: PathBuf,
        /// Topic name, e.g. thermal/estimate (`updraft log info` lists them).
        #[arg(long)]
        topic: String,
        #[arg(long, value_enum, default_value_t = Format::Csv)]
        format: Format,
        /// Output file (created new); standard output when absent.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Replace an existing --out file (a symlink there is replaced, never followed).
        #[arg(long)]
        force: bool,
    },
}

/// The files `updraft log plot` writes into its folder.
const PLOT_FILES: [&str; 4] = ["map.png", "map.svg", "timeseries.png", "timeseries.svg"];

#[derive(Clone, Copy, ValueEnum)]
pub enum Format {
    Csv,
    Jsonl,
}

pub fn run(cmd: LogCommand) -> CliResult {
    match cmd {
        LogCommand::Info { file, scenario } => {
            let log = open(&file)?;
            let text = info_text(&log, &file, scenario);
            if log.message_count() == 0 {
                out::print(text)?;
                return Err(format!("{} holds no readable message", file.display()).into());
            }
            Ok(out::print(text)?)
        }
        LogCommand::Summary { file, json } => {
            let log = open(&file)?;
            if log.message_count() == 0 {
                return Err(format!("{} holds no readable message", file.display()).into());
            }
            let s = log_summary(&log);
            if json {
                out::println(serde_json::to_string_pretty(&s.to_json())?)?;
            } else {
                out::print(s.to_text())?;
            }
            Ok(())
        }
        LogCommand::Plot { file, out, force } => {
            let log = open(&file)?;
            if log.message_count() == 0 {
                return Err(format!("{} holds no messages to plot", file.display()).into());
            }
            // Each figure is created new here (the plotting backends then write into
            // these files), so none is overwritten without --force or through a link.
            std::fs::create_dir_all(&out)
                .map_err(|e| format!("cannot create {}: {e}", out.display()))?;
            for name in PLOT_FILES {
                drop(updraft_interfaces::files::create_new(
                    &out.join(name),
                    force,
                )?);
            }
            let mut files = flight_plots(&log, &out)?;
            // A replayed flight: the thermals found and the turn centres on the map.
            if let Some(r) = replay_summary(&log) {
                files.extend(updraft_log_replay::logs::replay_map(&log, &r?, &out)?);
            }
            files.sort();
            files.dedup();
            for f in files {
                out::println(format_args!("wrote {}", f.display()))?;
            }
            Ok(())
        }
        LogCommand::Export {
            file,
            topic,
            format,
            out,
            force,
        } => {
            let log = open(&file)?;
            let format = match format {
                Format::Csv => ExportFormat::Csv,
                Format::Jsonl => ExportFormat::Jsonl,
            };
            // A replayed flight: every row also in UTC and latitude/longitude.
            let geo = match updraft_log_replay::run::GeoReference::from_log(&log) {
                Some(g) => Some(g?),
                None => None,
            };
            let export = |w: &mut dyn Write| match &geo {
                None => export_topic(&log, &topic, format, &mut &mut *w),
                Some(g) => {
                    let mut buf = Vec::new();
                    let s = export_topic(&log, &topic, format, &mut buf)?;
                    let geo_rows = match format {
                        ExportFormat::Csv => updraft_log_replay::logs::add_geo_columns_csv(&buf, g),
                        ExportFormat::Jsonl => {
                            updraft_log_replay::logs::add_geo_columns_jsonl(&buf, g)
                        }
                    };
                    w.write_all(&geo_rows.map_err(std::io::Error::other)?)?;
                    Ok(s)
                }
            };
            let written = match &out {
                Some(path) => {
                    let f = updraft_interfaces::files::create_new(path, force)?;
                    let mut w = std::io::BufWriter::new(f);
                    let s = export(&mut w);
                    s.and_then(|s| w.flush().map(|_| s).map_err(ExportError::Io))
                }
                None => {
                    let stdout = std::io::stdout();
                    let mut w = std::io::BufWriter::new(stdout.lock());
                    let s = export(&mut w);
                    s.and_then(|s| w.flush().map(|_| s).map_err(ExportError::Io))
                }
            };
            let stats = match written {
                Ok(s) => s,
                // Keep the kind: a closed stdout (`| head`) is the one broken-pipe rule's.
                Err(ExportError::Io(e)) => {
                    return Err(std::io::Error::new(
                        e.kind(),
                        format!("cannot write the export: {e}"),
                    )
                    .into());
                }
                Err(e) => return Err(e.into()),
            };
            if let Some(path) = &out {
                eprintln!(
                    "wrote {} rows from {} {topic} messages to {}",
                    stats.rows,
                    stats.messages,
                    path.display()
                );
            }
            if stats.skipped > 0 {
                eprintln!(
                    "warning: {} messages were not JSON and were skipped",
                    stats.skipped
                );
            }
            Ok(())
        }
    }
}

/// Opens a log and reports its reading warnings on stderr.
fn open(file: &Path) -> Result<FlightLog, Error> {
    let log = FlightLog::open(file).map_err(|e| match e {
        LogError::Io(..) => e.to_string(),
        LogError::NotMcap(_) => format!("{}: {e}", file.display()),
    })?;
    for w in log.warnings() {
        eprintln!("warning: {}: {w}", file.display());
    }
    Ok(log)
}

fn fmt_time_s(ns: u64) -> String {
    format!("{:.3} s", ns as f64 * 1e-9)
}

/// The text of `updraft log info`.
pub fn info_text(log: &FlightLog, file: &Path, full_scenario: bool) -> String {
    let mut s = String::new();
    let mut line = |t: String| {
        s.push_str(&t);
        s.push('\n');
    };
    line(format!(
        "file        {} ({} bytes, {})",
        file.display(),
        log.file_size(),
        if log.is_complete() {
            "complete"
        } else {
            "NOT finished: partial read"
        }
    ));
    line(format!(
        "version     {}",
        log.software_version()
            .unwrap_or("unknown (no `updraft` metadata record)")
    ));
    match log.scenario() {
        Ok(sc) => line(format!(
            "scenario    {:?}, seed {}, {} s, filter {} with {} particles at {} Hz, plant {} Hz",
            sc.name,
            sc.seed,
            sc.duration_s,
            sc.filter.kind,
            sc.filter.particles,
            sc.filter.update_hz,
            sc.clock.plant_hz
        )),
        Err(e) => line(format!("scenario    {e}")),
    }
    match log.time_range_ns() {
        Some((a, b)) => line(format!(
            "time        {} to {} (sim time, {:.3} s)",
            fmt_time_s(a),
            fmt_time_s(b),
            (b - a) as f64 * 1e-9
        )),
        None => line("time        no messages".into()),
    }
    line(format!(
        "messages    {} on {} channels; truth {}",
        log.message_count(),
        log.channels().len(),
        if log.has_truth() {
            "present (simulated run)"
        } else {
            "absent (real flight, or no plant/truth recorded)"
        }
    ));
    line(String::new());
    line(format!(
        "{:<20} {:>9} {:>9}  {:<9} {:<40} time range",
        "topic", "messages", "rate Hz", "encoding", "schema"
    ));
    for c in log.channels() {
        let range = match (c.first_log_time_ns, c.last_log_time_ns) {
            (Some(a), Some(b)) => format!("{:.3} to {:.3} s", a as f64 * 1e-9, b as f64 * 1e-9),
            _ => "-".into(),
        };
        let schema = if c.schema_name.is_empty() {
            "(none)".to_string()
        } else {
            format!("{} ({})", c.schema_name, c.schema_encoding)
        };
        line(format!(
            "{:<20} {:>9} {:>9}  {:<9} {:<40} {range}",
            c.topic,
            c.message_count,
            c.rate_hz().map_or("-".into(), |r| format!("{r:.2}")),
            c.message_encoding,
            schema
        ));
    }
    let expected: Vec<&str> = topics::ALL_TOPICS
        .iter()
        .copied()
        .filter(|t| log.channel(t).is_none())
        .collect();
    if !expected.is_empty() {
        line(format!("missing topics: {}", expected.join(", ")));
    }
    for (topic, n, first) in undecodable(log) {
        line(format!(
            "undecodable {n} {topic} message(s) (not decoded or implausible; first: {first})"
        ));
    }
    line(String::new());
    match log.losses() {
        Ok(l) => {
            let t = l.total();
            line(format!(
                "recorder    received {}, written {}, lost {}, duplicates {}, reordered {}, rejected {}",
                t.received, t.written, t.lost, t.duplicates, t.reordered, t.rejected
            ));
            for (topic, c) in &l.per_topic {
                if !c.is_clean() {
                    line(format!(
                        "  {topic:<18} lost {}, duplicates {}, reordered {}, rejected {}",
                        c.lost, c.duplicates, c.reordered, c.rejected
                    ));
                }
                if c.restarts > 0 {
                    line(format!(
                        "  {topic:<18} {} publisher restart(s): its numbering began again at 0",
                        c.restarts
                    ));
                }
            }
        }
        Err(e) => {
            line(format!("recorder    {e}"));
            let t = log.sequence_report().total();
            line(format!(
                "            from the sequence numbers in the file: lost {}, duplicates {}, reordered {}, undecodable {}",
                t.lost, t.duplicates, t.reordered, t.rejected
            ));
        }
    }
    for (name, m) in log.metadata() {
        if name == "updraft" || name == "updraft.losses" {
            continue;
        }
        line(format!("metadata    {name}: {} keys", m.len()));
    }
    if let (true, Some(t)) = (full_scenario, log.scenario_toml()) {
        line(String::new());
        line("# recorded scenario".into());
        line(t.trim_end().to_string());
    }
    s
}

/// A log file's run summary and what reading it met.
pub struct FileSummary {
    pub summary: updraft_pipeline::RunSummary,
    /// Plant truths that decoded.
    pub truths: u64,
    /// Per topic: messages that did not decode or were implausible, and the first
    /// reason.
    pub undecodable: Vec<(&'static str, u64, String)>,
}

/// Per recorded topic: messages that do not decode into their type or fail its
/// plausibility checks, and the first reason (topics with none left out).
pub fn undecodable(log: &FlightLog) -> Vec<(&'static str, u64, String)> {
    fn count<T: Recordable>(log: &FlightLog) -> Option<(&'static str, u64, String)> {
        let r = log.read_errors::<T>();
        (r.0 > 0).then(|| {
            (
                T::TOPIC,
                r.0,
                r.1.map_or_else(String::new, |e| e.to_string()),
            )
        })
    }
    use updraft_flight_recorder::ParticleCloud;
    use updraft_interfaces::{AirData, GuidanceCommand, Health};
    [
        count::<PlantTruth>(log),
        count::<NavState>(log),
        count::<AirData>(log),
        count::<EnergyRate>(log),
        count::<ThermalEstimate>(log),
        count::<ParticleCloud>(log),
        count::<GuidanceCommand>(log),
        count::<Health>(log),
    ]
    .into_iter()
    .flatten()
    .collect()
}

/// Decoded messages of `T`'s topic in file order; failures counted in `bad`.
fn decoded<'a, T: Recordable + 'a>(
    log: &'a FlightLog,
    bad: &'a RefCell<(u64, Option<DecodeError>)>,
) -> impl Iterator<Item = T> + 'a {
    log.messages::<T>().filter_map(move |m| match m {
        Ok(s) => Some(s.msg),
        Err(e) => {
            let mut b = bad.borrow_mut();
            b.0 += 1;
            b.1.get_or_insert(e);
            None
        }
    })
}

/// The pipeline's run summary of a log file, streamed from it (memory does not grow
/// with the file); `on_estimate` sees every decoded estimate. `scenario` is the run's
/// concrete scenario (a draw resolved, as the launcher records it). `messages.recorded` is every message read,
/// `messages.undecodable` those of the scored topics that did not decode or were
/// implausible.
pub fn stream_summary(
    log: &FlightLog,
    scenario: &Scenario,
    mut on_estimate: impl FnMut(&ThermalEstimate),
) -> FileSummary {
    let bad_t = RefCell::new((0, None));
    let bad_e = RefCell::new((0, None));
    let bad_r = RefCell::new((0, None));
    let bad_n = RefCell::new((0, None));
    let truths = std::cell::Cell::new(0u64);
    let nav = decoded::<NavState>(log, &bad_n).count() as u64;
    let mut summary = summarize_streams(
        scenario,
        decoded::<PlantTruth>(log, &bad_t).inspect(|_| truths.set(truths.get() + 1)),
        decoded::<ThermalEstimate>(log, &bad_e).inspect(|e| on_estimate(e)),
        decoded::<EnergyRate>(log, &bad_r),
        nav,
    );
    let mut undecodable = Vec::new();
    for (topic, bad) in [
        (topics::PLANT_TRUTH, bad_t),
        (topics::THERMAL_ESTIMATE, bad_e),
        (topics::ENERGY_RATE, bad_r),
        (topics::NAV_STATE, bad_n),
    ] {
        let (n, first) = bad.into_inner();
        if n > 0 {
            summary.messages.undecodable += n;
            undecodable.push((topic, n, first.map_or_else(String::new, |e| e.to_string())));
        }
    }
    summary.messages.recorded = log.message_count();
    if let Some(f) = &mut summary.faults {
        f.set_counts(crate::run_checks::fault_counts(
            &crate::run_checks::last_health(log),
        ));
    }
    FileSummary {
        summary,
        truths: truths.get(),
        undecodable,
    }
}

/// Percentiles of wall-clock figures (nearest rank), ms.
#[derive(Debug, Clone, Copy, Default, serde::Serialize)]
pub struct Timing {
    pub count: u64,
    pub p50_ms: Option<f64>,
    pub p99_ms: Option<f64>,
    pub max_ms: Option<f64>,
}

fn timing(v: Vec<f64>) -> Timing {
    let v = stats::sorted_finite(v);
    Timing {
        count: v.len() as u64,
        p50_ms: stats::percentile_sorted(&v, 50.0),
        p99_ms: stats::percentile_sorted(&v, 99.0),
        max_ms: stats::percentile_sorted(&v, 100.0),
    }
}

/// `updraft log summary`: the pipeline's run summary plus what only the log knows.
pub struct LogSummary {
    pub summary: updraft_pipeline::RunSummary,
    pub truth_present: bool,
    pub complete: bool,
    /// Wall-clock interval between consecutive plant ticks (publish times).
    pub tick_interval: Timing,
    /// Wall time from a tick's plant truth to the estimate of the same tick.
    pub estimate_latency: Timing,
    /// The estimator's own update time (from `update_time_us`).
    pub update_time: Timing,
    /// A replayed real flight: the thermals found and the score against its circling.
    pub replay: Option<updraft_log_replay::logs::ReplaySummary>,
    pub notes: Vec<String>,
}

/// Computes the summary of a log (see [`LogSummary`]).
pub fn log_summary(log: &FlightLog) -> LogSummary {
    let mut notes = Vec::new();
    let mut recorded = true;
    let scenario = log.scenario().unwrap_or_else(|e| {
        notes.push(format!(
            "{e}; the default scenario's windows and thresholds are used"
        ));
        recorded = false;
        Scenario::default()
    });
    let update = RefCell::new(Vec::new());
    let file = stream_summary(log, &scenario, |e| {
        update.borrow_mut().push(e.update_time_us * 1e-3)
    });
    let mut summary = file.summary;
    summary.soaring = soaring_of(log, &scenario);
    if !recorded {
        // Not the default scenario's run: say so rather than print its name and seed.
        summary.scenario = "(not recorded)".into();
        summary.seed = 0;
    }
    let truth_present = file.truths > 0;
    if !truth_present {
        notes.push(
            "truth absent (real flight): localization and strength errors, lock time and \
             the Ėa residual need plant/truth and are n/a"
                .into(),
        );
        // The summary's duration comes from the truth; without it, the log's time span.
        if let Some((a, b)) = log.time_range_ns() {
            summary.duration_s = (b - a) as f64 * 1e-9;
        }
    }
    if summary.estimates == 0 {
        notes.push("no thermal/estimate messages: nothing to score".into());
    }
    for (topic, n, first) in &file.undecodable {
        notes.push(format!(
            "{n} {topic} message(s) undecodable or implausible, left out (first: {first})"
        ));
    }
    match log.losses() {
        Ok(l) => summary.messages.lost = l.total().lost,
        Err(e) => {
            let l = log.sequence_report().total();
            summary.messages.lost = l.lost;
            notes.push(format!(
                "{e}; `lost` is recounted from the sequence numbers in the file ({} gaps, \
                 {} duplicates, {} reordered)",
                l.lost, l.duplicates, l.reordered
            ));
        }
    }
    summary.end_reason = Some(if log.is_complete() {
        "recorder finished the file".into()
    } else {
        "file not finished (recorder killed?)".into()
    });
    // Timing from publish (wall) times, in file order: ticks by plant truth, else nav.
    let tick_topic = if truth_present {
        topics::PLANT_TRUTH
    } else {
        topics::NAV_STATE
    };
    let mut intervals = Vec::new();
    let mut prev: Option<f64> = None;
    for m in log.raw_messages(tick_topic) {
        let t = m.publish_time_ns as f64 * 1e-6;
        if let Some(p) = prev {
            intervals.push(t - p);
        }
        prev = Some(t);
    }
    // Plant-to-estimate latency: the two streams joined on the tick (both in tick
    // order), one message of each held at a time.
    let ticked = |s: Stamped<PlantTruth>| (s.msg.header.tick, s.publish_time_ns as f64 * 1e-6);
    let mut plant = log
        .messages::<PlantTruth>()
        .filter_map(Result::ok)
        .map(ticked)
        .peekable();
    let mut latency = Vec::new();
    for e in log.messages::<ThermalEstimate>().filter_map(Result::ok) {
        let (tick, t) = (e.msg.header.tick, e.publish_time_ns as f64 * 1e-6);
        while plant.next_if(|p| p.0 < tick).is_some() {}
        if let Some(&(pt, p)) = plant.peek()
            && pt == tick
        {
            latency.push(t - p);
        }
    }
    let update = update.into_inner();
    let replay = match replay_summary(log) {
        Some(Ok(r)) => Some(r),
        Some(Err(e)) => {
            notes.push(e);
            None
        }
        None => None,
    };
    LogSummary {
        replay,
        summary,
        truth_present,
        complete: log.is_complete(),
        tick_interval: timing(intervals),
        estimate_latency: timing(latency),
        update_time: timing(update),
        notes,
    }
}

impl LogSummary {
    /// The JSON of `--json`: the run summary's fields, plus `truth_present`,
    /// `complete`, `timing` and `notes`.
    pub fn to_json(&self) -> serde_json::Value {
        let mut v = serde_json::to_value(&self.summary).expect("a summary serialises");
        if let Some(o) = v.as_object_mut() {
            o.insert("truth_present".into(), self.truth_present.into());
            o.insert("complete".into(), self.complete.into());
            o.insert(
                "timing".into(),
                serde_json::json!({
                    "tick_interval": self.tick_interval,
                    "estimate_latency": self.estimate_latency,
                    "update_time": self.update_time,
                }),
            );
            if let Some(r) = &self.replay {
                o.insert(
                    "replay".into(),
                    serde_json::to_value(r).expect("a replay summary serialises"),
                );
            }
            o.insert("notes".into(), self.notes.clone().into());
        }
        v
    }

    pub fn to_text(&self) -> String {
        let t = |x: &Timing| match (x.p50_ms, x.p99_ms, x.max_ms) {
            (Some(a), Some(b), Some(c)) => {
                format!(
                    "p50 {a:.3} ms, p99 {b:.3} ms, max {c:.3} ms ({} samples)",
                    x.count
                )
            }
            _ => "n/a".into(),
        };
        let mut s = format!("{}\n", self.summary);
        s.push_str(&format!(
            "  tick interval        {} (wall clock)\n",
            t(&self.tick_interval)
        ));
        s.push_str(&format!(
            "  estimate latency     {} (plant tick → estimate)\n",
            t(&self.estimate_latency)
        ));
        s.push_str(&format!(
            "  filter update time   {}\n",
            t(&self.update_time)
        ));
        if let Some(r) = &self.replay {
            s.push_str(&r.to_text());
        }
        for n in &self.notes {
            s.push_str(&format!("  note: {n}\n"));
        }
        s
    }
}

/// The soaring loop's figures of a soar-mode log (`None` for any other), streamed
/// from the file (messages that do not decode are skipped here and counted by
/// [`stream_summary`]).
pub fn soaring_of(
    log: &FlightLog,
    scenario: &Scenario,
) -> Option<updraft_pipeline::SoaringSummary> {
    fn ok<'a, T: Recordable + 'a>(log: &'a FlightLog) -> impl Iterator<Item = T> + 'a {
        log.messages::<T>().filter_map(|m| m.ok().map(|s| s.msg))
    }
    soaring_summary_streams(
        scenario,
        ok::<PlantTruth>(log),
        ok::<ThermalEstimate>(log),
        ok::<updraft_interfaces::GuidanceCommand>(log),
    )
}

/// The replay part of a summary, for a replayed (georeferenced) flight only; `None`
/// for any other log. A replayed flight's navigation and estimates are read into
/// memory (one fix per second or slower: a day's flight is a few MB).
fn replay_summary(
    log: &FlightLog,
) -> Option<Result<updraft_log_replay::logs::ReplaySummary, String>> {
    // Cheap: the georeference is metadata; its errors are the summary's to report.
    updraft_log_replay::run::GeoReference::from_log(log)
        .is_some()
        .then_some(())?;
    let nav = log.read_sorted::<NavState>();
    let estimates = log.read_sorted::<ThermalEstimate>();
    updraft_log_replay::logs::replay_summary(log, &nav, &estimates)
}

#[cfg(test)]
mod tests {
    use super::*;
    use updraft_flight_recorder::synthetic::synthetic_run;

    #[test]
    fn summary_of_a_synthetic_log_has_the_required_keys() {
        let log = FlightLog::from_bytes(&synthetic_run(120.0, 3).to_mcap_bytes()).unwrap();
        let s = log_summary(&log);
        let j = s.to_json();
        for key in [
            "duration_s",
            "lock_time_s",
            "loc_err_m",
            "strength_err_w",
            "messages",
        ] {
            assert!(j.get(key).is_some(), "{key} missing: {j}");
        }
        for key in ["mean", "std", "p95"] {
            assert!(j["loc_err_m"][key].is_number(), "loc_err_m.{key}: {j}");
        }
        assert_eq!(j["messages"]["recorded"], log.message_count());
        assert_eq!(j["messages"]["lost"], 0);
        assert!(j["truth_present"].as_bool().unwrap());
        // The synthetic estimate converges to within a few metres.
        assert!(j["loc_err_m"]["mean"].as_f64().unwrap() < 15.0, "{j}");
        // Fake wall clock: 1 ms per 20 ms tick.
        assert_eq!(s.tick_interval.p50_ms, Some(1.0));
        assert!(info_text(&log, Path::new("x.mcap"), false).contains("thermal/estimate"));
    }

    #[test]
    fn a_real_flight_without_truth_gives_estimates_only_and_says_so() {
        let run = synthetic_run(30.0, 4);
        let mut w = updraft_flight_recorder::FlightLogWriter::new(
            std::io::Cursor::new(Vec::new()),
            &updraft_flight_recorder::RunMetadata::default(),
        )
        .unwrap();
        for n in &run.navs {
            w.write(n, 0).unwrap();
        }
        for e in &run.estimates {
            w.write(e, 0).unwrap();
        }
        w.finish().unwrap();
        let log = FlightLog::from_bytes(&w.into_inner().unwrap().into_inner()).unwrap();
        let s = log_summary(&log);
        let j = s.to_json();
        assert_eq!(j["truth_present"], false);
        assert!(j["loc_err_m"]["mean"].is_null(), "{j}");
        assert_eq!(j["estimates"], 150);
        assert!((j["duration_s"].as_f64().unwrap() - 29.98).abs() < 1e-9);
        let notes = j["notes"].to_string();
        assert!(notes.contains("truth absent"), "{notes}");
        // No scenario in the file: said, and the default is used.
        assert!(notes.contains("no scenario"), "{notes}");
        assert!(info_text(&log, Path::new("f.mcap"), false).contains("truth absent"));
    }
}
