//! A campaign's output directory: `runs.csv` (one [`RunRow`] per run and estimator),
//! `summary.json` (one object per [`CellSummary`]), `table.md`, `campaign.json` (the
//! [`CampaignInfo`], so that shards can be merged) and, for a sweep, its plots.
//!
//! runs.csv is written and read through serde by the `csv` crate: the fields of
//! [`RunRow`], in order, are its columns. Numbers are printed as Rust prints them
//! (the shortest text that parses back to the same `f64`, never an exponent), `locked`
//! as `0`/`1`, a missing value as an empty field, so a file reads back bit for bit.
//! The drawn values of a `[thermal_field.draw]` ([`DRAWN_COLUMNS`], `thermal.*`) are
//! the last columns; a file whose runs drew nothing leaves them out (so the file of a
//! campaign without a draw keeps its columns), and reading a file without them gives
//! empty values.

use crate::aggregate::CellSummary;
use crate::spec::{By, Estimator, EstimatorKind, FILTER_PARTICLES, Shard};
use crate::{Campaign, Error};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use updraft_interfaces::files::clip_message;
use updraft_interfaces::{Drawn, UpdraftModel};

/// Rows of every run and estimator.
pub const RUNS_CSV: &str = "runs.csv";
/// The markdown table.
pub const TABLE_MD: &str = "table.md";
/// The cells of the table.
pub const SUMMARY_JSON: &str = "summary.json";
/// The campaign's settings.
pub const CAMPAIGN_JSON: &str = "campaign.json";

/// One run of one estimator: the figures the cells are built from; one line of runs.csv.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunRow {
    /// The swept key's value for this run, as given (empty without a sweep).
    pub vary_value: String,
    /// Index of the run in the campaign, 0-based.
    pub run: usize,
    /// Seed the run flew with: `derive_seed(campaign seed, run)`.
    pub seed: u64,
    /// The estimator's kind.
    pub estimator: EstimatorKind,
    /// Its particle count; 0 for a baseline.
    pub particles: u32,
    /// Why the flight ended (`duration-reached`, ...; empty if it recorded none).
    pub end_reason: String,
    /// Flight duration, s.
    #[serde(serialize_with = "text::f64")]
    pub duration_s: f64,
    /// Estimates in the steady-state window.
    pub window_estimates: u64,
    /// Mean localization error over the window, m.
    #[serde(serialize_with = "text::opt_f64")]
    pub loc_err_mean_m: Option<f64>,
    /// Its population standard deviation, m.
    #[serde(serialize_with = "text::opt_f64")]
    pub loc_err_std_m: Option<f64>,
    /// Its nearest-rank 95th percentile, m.
    #[serde(serialize_with = "text::opt_f64")]
    pub loc_err_p95_m: Option<f64>,
    /// Mean strength error over the window, W.
    #[serde(serialize_with = "text::opt_f64")]
    pub strength_err_mean_w: Option<f64>,
    /// Its standard deviation, W.
    #[serde(serialize_with = "text::opt_f64")]
    pub strength_err_std_w: Option<f64>,
    /// Mean strength error over the window, m/s.
    #[serde(serialize_with = "text::opt_f64")]
    pub strength_err_mean_mps: Option<f64>,
    /// Its standard deviation, m/s.
    #[serde(serialize_with = "text::opt_f64")]
    pub strength_err_std_mps: Option<f64>,
    /// Locked: error < 30 m for ≥ 90 % of the window (`0`/`1` in the file).
    #[serde(serialize_with = "text::bool01", deserialize_with = "text::de_bool01")]
    pub locked: bool,
    /// Time of lock, s (none if it never locked).
    #[serde(serialize_with = "text::opt_f64")]
    pub lock_time_s: Option<f64>,
    /// Window estimates with trust ≥ `filter.lock_trust`.
    pub high_trust_estimates: u64,
    /// Of those, the ones whose error exceeds the true r2.
    pub wrong_locks: u64,
    /// Mean error of the high-trust estimates, m.
    #[serde(serialize_with = "text::opt_f64")]
    pub high_trust_err_m: Option<f64>,
    /// Mean error of the other estimates, m.
    #[serde(serialize_with = "text::opt_f64")]
    pub low_trust_err_m: Option<f64>,
    /// Estimates of the whole flight.
    pub all_estimates: u64,
    /// Median wall time per update on this machine, µs (none for a baseline).
    #[serde(serialize_with = "text::opt_f64")]
    pub update_us_median: Option<f64>,
    // The soaring loop's figures (`guidance.mode = "soar"`; the `soar.*` columns,
    // [`SOAR_COLUMNS`], absent from runs.csv when no run has them).
    /// At least one thermal found and climbed (`0`/`1`).
    #[serde(rename = "soar.climbed", default)]
    pub soar_climbed: Option<u8>,
    /// Lift triggers that started an identify.
    #[serde(rename = "soar.encounters", default)]
    pub soar_encounters: Option<u64>,
    /// Encounters that reached a locked estimate.
    #[serde(rename = "soar.encounters_locked", default)]
    pub soar_encounters_locked: Option<u64>,
    /// Encounters climbed.
    #[serde(rename = "soar.thermals_climbed", default)]
    pub soar_thermals_climbed: Option<u64>,
    /// Time to the first climb, s.
    #[serde(
        rename = "soar.time_to_first_climb_s",
        default,
        serialize_with = "text::opt_f64"
    )]
    pub soar_time_to_first_climb_s: Option<f64>,
    /// Thermals climbed per hour.
    #[serde(
        rename = "soar.thermals_per_hour",
        default,
        serialize_with = "text::opt_f64"
    )]
    pub soar_thermals_per_hour: Option<f64>,
    /// Mean localization error while centring, m.
    #[serde(
        rename = "soar.centring_err_mean_m",
        default,
        serialize_with = "text::opt_f64"
    )]
    pub soar_centring_err_mean_m: Option<f64>,
    /// Its 95th percentile, m.
    #[serde(
        rename = "soar.centring_err_p95_m",
        default,
        serialize_with = "text::opt_f64"
    )]
    pub soar_centring_err_p95_m: Option<f64>,
    /// Time centring, s.
    #[serde(
        rename = "soar.centring_time_s",
        default,
        serialize_with = "text::opt_f64"
    )]
    pub soar_centring_time_s: Option<f64>,
    /// Height gained while centring, m.
    #[serde(
        rename = "soar.centring_gain_m",
        default,
        serialize_with = "text::opt_f64"
    )]
    pub soar_centring_gain_m: Option<f64>,
    /// Height change over the flight, m.
    #[serde(
        rename = "soar.altitude_gain_m",
        default,
        serialize_with = "text::opt_f64"
    )]
    pub soar_altitude_gain_m: Option<f64>,
    /// Motor energy spent, J.
    #[serde(
        rename = "soar.motor_energy_j",
        default,
        serialize_with = "text::opt_f64"
    )]
    pub soar_motor_energy_j: Option<f64>,
    /// Fraction of centring estimates farther off than r2.
    #[serde(
        rename = "soar.wrong_lock_rate",
        default,
        serialize_with = "text::opt_f64"
    )]
    pub soar_wrong_lock_rate: Option<f64>,
    /// Drawn zi, m (`thermal_field.drawn`; empty without a draw).
    #[serde(rename = "thermal.zi_m", default, serialize_with = "text::opt_f64")]
    pub drawn_zi_m: Option<f64>,
    /// Drawn w*, m/s.
    #[serde(
        rename = "thermal.wstar_mps",
        default,
        serialize_with = "text::opt_f64"
    )]
    pub drawn_wstar_mps: Option<f64>,
    /// Drawn flight height, m above ground.
    #[serde(rename = "thermal.height_m", default, serialize_with = "text::opt_f64")]
    pub drawn_height_m: Option<f64>,
    /// Drawn drift (= wind) speed, m/s.
    #[serde(
        rename = "thermal.drift_mps",
        default,
        serialize_with = "text::opt_f64"
    )]
    pub drawn_drift_mps: Option<f64>,
    /// Drawn drift direction (towards), deg from north.
    #[serde(
        rename = "thermal.drift_dir_deg",
        default,
        serialize_with = "text::opt_f64"
    )]
    pub drawn_drift_dir_deg: Option<f64>,
    /// Drawn radius gain of the first thermal.
    #[serde(
        rename = "thermal.radius_gain",
        default,
        serialize_with = "text::opt_f64"
    )]
    pub drawn_radius_gain: Option<f64>,
    /// Drawn strength gain of the first thermal.
    #[serde(
        rename = "thermal.strength_gain",
        default,
        serialize_with = "text::opt_f64"
    )]
    pub drawn_strength_gain: Option<f64>,
    /// Drawn strength-gain noise σ.
    #[serde(
        rename = "thermal.gain_sigma",
        default,
        serialize_with = "text::opt_f64"
    )]
    pub drawn_gain_sigma: Option<f64>,
    /// Drawn strength-gain correlation time, s.
    #[serde(
        rename = "thermal.gain_tau_s",
        default,
        serialize_with = "text::opt_f64"
    )]
    pub drawn_gain_tau_s: Option<f64>,
    /// Drawn truth model.
    #[serde(rename = "thermal.truth_model", default)]
    pub drawn_truth_model: Option<UpdraftModel>,
    // The injected fault's figures (`[faults]`; the `fault.*` columns,
    // [`FAULT_COLUMNS`], absent from runs.csv when no run has them).
    /// Faults injected (sensor messages altered or dropped, hangs, restarts).
    #[serde(rename = "fault.injected", default)]
    pub fault_injected: Option<u64>,
    /// Inputs the energy estimator and the estimator refused.
    #[serde(rename = "fault.rejected", default)]
    pub fault_rejected: Option<u64>,
    /// Estimates from the fault's start on trusted while more than 30 m off.
    #[serde(rename = "fault.wrong_trusted", default)]
    pub fault_wrong_trusted: Option<u64>,
    /// Of those, the ones outside the true r2.
    #[serde(rename = "fault.wrong_locks", default)]
    pub fault_wrong_locks: Option<u64>,
    /// The largest error of a trusted estimate from the fault's start on, m.
    #[serde(
        rename = "fault.max_trusted_err_m",
        default,
        serialize_with = "text::opt_f64"
    )]
    pub fault_max_trusted_err_m: Option<f64>,
    /// From the end of the first window to a trusted estimate under 30 m, s.
    #[serde(rename = "fault.relock_s", default, serialize_with = "text::opt_f64")]
    pub fault_relock_s: Option<f64>,
    /// Share of the estimates after the first window under 30 m.
    #[serde(
        rename = "fault.locked_fraction_after",
        default,
        serialize_with = "text::opt_f64"
    )]
    pub fault_locked_fraction_after: Option<f64>,
}

impl RunRow {
    /// The row with the soaring columns of the run's summary (left empty without its
    /// soaring figures).
    pub fn with_soar(mut self, s: &updraft_pipeline::RunSummary) -> Self {
        let Some(x) = &s.soaring else {
            return self;
        };
        self.soar_climbed = Some(u8::from(x.climbed));
        self.soar_encounters = Some(x.encounters);
        self.soar_encounters_locked = Some(x.encounters_locked);
        self.soar_thermals_climbed = Some(x.thermals_climbed);
        self.soar_time_to_first_climb_s = x.time_to_first_climb_s;
        self.soar_thermals_per_hour = x.thermals_per_hour;
        self.soar_centring_err_mean_m = x.centring_err_m.mean;
        self.soar_centring_err_p95_m = x.centring_err_m.p95;
        self.soar_centring_time_s = Some(x.centring_time_s);
        self.soar_centring_gain_m = Some(x.centring_gain_m);
        self.soar_altitude_gain_m = s.climb.altitude_gain_m;
        self.soar_motor_energy_j = x.motor_energy_j;
        self.soar_wrong_lock_rate = x.wrong_lock_rate;
        self
    }
}

impl RunRow {
    /// The row with the fault columns of the run's summary (left empty without a
    /// fault); `counts` are the flight's (the pipeline's cores).
    pub fn with_faults(
        mut self,
        s: &updraft_pipeline::RunSummary,
        counts: updraft_pipeline::FaultCounts,
    ) -> Self {
        let Some(f) = &s.faults else {
            return self;
        };
        self.fault_injected = Some(counts.injected);
        self.fault_rejected = Some(counts.rejected);
        self.fault_wrong_trusted = Some(f.wrong_trusted);
        self.fault_wrong_locks = Some(f.wrong_locks);
        self.fault_max_trusted_err_m = f.max_trusted_err_m;
        self.fault_relock_s = f.relock_s;
        self.fault_locked_fraction_after = f.locked_fraction_after;
        self
    }

    /// Whether the row has the fault columns.
    pub fn has_faults(&self) -> bool {
        self.fault_injected.is_some()
    }
}

/// The fault columns' names (`fault.*`), in order.
pub const FAULT_COLUMNS: [&str; 7] = [
    "fault.injected",
    "fault.rejected",
    "fault.wrong_trusted",
    "fault.wrong_locks",
    "fault.max_trusted_err_m",
    "fault.relock_s",
    "fault.locked_fraction_after",
];

/// The soaring columns' names (`soar.*`), in order.
pub const SOAR_COLUMNS: [&str; 13] = [
    "soar.climbed",
    "soar.encounters",
    "soar.encounters_locked",
    "soar.thermals_climbed",
    "soar.time_to_first_climb_s",
    "soar.thermals_per_hour",
    "soar.centring_err_mean_m",
    "soar.centring_err_p95_m",
    "soar.centring_time_s",
    "soar.centring_gain_m",
    "soar.altitude_gain_m",
    "soar.motor_energy_j",
    "soar.wrong_lock_rate",
];

/// The columns of the drawn values, in order: the last ones of runs.csv, and the keys
/// `--by` takes.
pub const DRAWN_COLUMNS: [&str; 10] = [
    "thermal.zi_m",
    "thermal.wstar_mps",
    "thermal.height_m",
    "thermal.drift_mps",
    "thermal.drift_dir_deg",
    "thermal.radius_gain",
    "thermal.strength_gain",
    "thermal.gain_sigma",
    "thermal.gain_tau_s",
    "thermal.truth_model",
];

/// A drawn value of a row: a number, or the truth model's name.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum DrawnValue {
    /// A numeric column.
    Number(f64),
    /// `thermal.truth_model`.
    Model(UpdraftModel),
}

impl RunRow {
    /// The estimator of this row.
    pub fn spec(&self) -> Estimator {
        Estimator::new(self.estimator, self.particles)
    }

    /// The row with the drawn columns of `drawn` (the first thermal's gains).
    pub fn with_drawn(mut self, drawn: Option<&Drawn>) -> Self {
        let Some(d) = drawn else { return self };
        self.drawn_zi_m = Some(d.zi_m);
        self.drawn_wstar_mps = Some(d.wstar_mps);
        self.drawn_height_m = Some(d.height_m);
        self.drawn_drift_mps = Some(d.drift_mps);
        self.drawn_drift_dir_deg = Some(d.drift_dir_deg);
        self.drawn_radius_gain = d.radius_gains.first().copied();
        self.drawn_strength_gain = d.strength_gains.first().copied();
        self.drawn_gain_sigma = Some(d.gain_sigma);
        self.drawn_gain_tau_s = Some(d.gain_tau_s);
        self.drawn_truth_model = Some(d.truth_model);
        self
    }

    /// Whether the run drew its thermals (its drawn columns are filled).
    pub fn has_drawn(&self) -> bool {
        self.drawn_zi_m.is_some()
    }

    /// Whether the run flew the soaring state machine (its `soar.*` columns are filled).
    pub fn has_soar(&self) -> bool {
        self.soar_encounters.is_some()
    }

    /// The value of drawn column `column` (one of [`DRAWN_COLUMNS`]); `None` if the
    /// run drew nothing or the column is not a drawn one.
    pub fn drawn(&self, column: &str) -> Option<DrawnValue> {
        let n = |v: Option<f64>| v.map(DrawnValue::Number);
        match column {
            "thermal.zi_m" => n(self.drawn_zi_m),
            "thermal.wstar_mps" => n(self.drawn_wstar_mps),
            "thermal.height_m" => n(self.drawn_height_m),
            "thermal.drift_mps" => n(self.drawn_drift_mps),
            "thermal.drift_dir_deg" => n(self.drawn_drift_dir_deg),
            "thermal.radius_gain" => n(self.drawn_radius_gain),
            "thermal.strength_gain" => n(self.drawn_strength_gain),
            "thermal.gain_sigma" => n(self.drawn_gain_sigma),
            "thermal.gain_tau_s" => n(self.drawn_gain_tau_s),
            "thermal.truth_model" => self.drawn_truth_model.map(DrawnValue::Model),
            _ => None,
        }
    }
}

/// How runs.csv prints what serde's defaults would print otherwise (the `csv` crate
/// writes `600.0`, `1e-7` and `true`; the file has `600`, `0.0000001` and `1`).
mod text {
    use serde::{Deserialize, Deserializer, Serializer, de::Error as _};

    pub fn f64<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(v)
    }

    pub fn opt_f64<S: Serializer>(v: &Option<f64>, s: S) -> Result<S::Ok, S::Error> {
        match v {
            Some(v) => s.collect_str(v),
            None => s.serialize_none(),
        }
    }

    pub fn bool01<S: Serializer>(v: &bool, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_u8(u8::from(*v))
    }

    pub fn de_bool01<'de, D: Deserializer<'de>>(d: D) -> Result<bool, D::Error> {
        match u8::deserialize(d)? {
            0 => Ok(false),
            1 => Ok(true),
            n => Err(D::Error::custom(format!("expected 0 or 1, got {n}"))),
        }
    }
}

/// The campaign's settings, written to campaign.json so that shards can be merged.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CampaignInfo {
    /// The scenario's name.
    pub scenario: String,
    /// Campaign seed: run `i` flies with `derive_seed(seed, i)`.
    pub seed: u64,
    /// Monte Carlo runs per cell (of the whole campaign, not of a shard).
    pub runs: usize,
    /// Duration of each flight, s.
    pub duration_s: f64,
    /// The swept scenario key (none without a sweep).
    pub vary_key: Option<String>,
    /// Its values, in order (empty without a sweep).
    pub vary_values: Vec<String>,
    /// The estimators, in table order (a swept particle count replaces theirs).
    #[serde(with = "named_estimators")]
    pub estimators: Vec<Estimator>,
    /// Trust from which an estimate counts as a lock claim (`filter.lock_trust`).
    pub lock_trust: f64,
    /// The shard these results are (none for a whole campaign).
    pub shard: Option<Shard>,
    /// Version of the software that ran it.
    pub version: String,
    /// The drawn value table.md is also split by (`--by`); none: one table.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub by: Option<By>,
}

impl CampaignInfo {
    /// Whether the sweep sets the particle count of every particle filter.
    pub fn sweeps_particles(&self) -> bool {
        self.vary_key.as_deref() == Some(FILTER_PARTICLES)
    }

    /// Where `row` goes in an unsharded campaign: (value, run, estimator) indices;
    /// `None` if its estimator or value is not one of this campaign's.
    pub fn row_order(&self, row: &RunRow) -> Option<(usize, usize, usize)> {
        let value = if self.vary_key.is_some() {
            self.vary_values.iter().position(|v| *v == row.vary_value)?
        } else if row.vary_value.is_empty() {
            0
        } else {
            return None;
        };
        let estimator = self.estimators.iter().position(|e| {
            e.kind() == row.estimator
                && (row.particles == e.particles_column()
                    || (self.sweeps_particles() && e.particles().is_some()))
        })?;
        Some((value, row.run, estimator))
    }
}

/// campaign.json lists each estimator as `{"name": ..., "particles": ...}`.
mod named_estimators {
    use crate::spec::{Estimator, EstimatorKind};
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    #[derive(Serialize, Deserialize)]
    struct Named {
        name: EstimatorKind,
        particles: u32,
    }

    pub fn serialize<S: Serializer>(v: &[Estimator], s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(v.iter().map(|e| Named {
            name: e.kind(),
            particles: e.particles_column(),
        }))
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<Estimator>, D::Error> {
        Ok(Vec::<Named>::deserialize(d)?
            .into_iter()
            .map(|n| Estimator::new(n.name, n.particles))
            .collect())
    }
}

/// runs.csv of `rows`: the header, then one line per row; the drawn columns only if a
/// row has drawn values.
pub fn runs_csv(rows: &[RunRow]) -> String {
    let mut w = csv::Writer::from_writer(Vec::new());
    if rows.is_empty() {
        w.write_record(runs_csv_full_header())
            .expect("writing to memory");
    }
    for r in rows {
        w.serialize(r).expect("a RunRow serializes to one record");
    }
    let full = String::from_utf8(w.into_inner().expect("writing to memory")).expect("UTF-8 fields");
    let drawn = rows.iter().any(RunRow::has_drawn);
    let soar = rows.iter().any(RunRow::has_soar);
    let faults = rows.iter().any(RunRow::has_faults);
    if drawn && soar && faults {
        return full;
    }
    // Without a draw (without the soaring loop) the file keeps the columns of a
    // campaign without one.
    let header = runs_csv_full_header();
    let keep: Vec<bool> = header
        .iter()
        .map(|h| {
            (drawn || !DRAWN_COLUMNS.contains(&h.as_str()))
                && (soar || !SOAR_COLUMNS.contains(&h.as_str()))
                && (faults || !FAULT_COLUMNS.contains(&h.as_str()))
        })
        .collect();
    let mut r = csv::ReaderBuilder::new()
        .has_headers(false)
        .from_reader(full.as_bytes());
    let mut w = csv::Writer::from_writer(Vec::new());
    for record in r.records() {
        let record = record.expect("our own CSV reads back");
        w.write_record(
            record
                .iter()
                .zip(&keep)
                .filter(|(_, k)| **k)
                .map(|(c, _)| c),
        )
        .expect("writing to memory");
    }
    String::from_utf8(w.into_inner().expect("writing to memory")).expect("UTF-8 fields")
}

/// The column names of runs.csv without a draw, in order: the field names of
/// [`RunRow`] before the drawn ones ([`DRAWN_COLUMNS`] follow when there is a draw).
pub fn runs_csv_header() -> Vec<String> {
    runs_csv_full_header()
        .into_iter()
        .filter(|h| {
            !DRAWN_COLUMNS.contains(&h.as_str())
                && !SOAR_COLUMNS.contains(&h.as_str())
                && !FAULT_COLUMNS.contains(&h.as_str())
        })
        .collect()
}

/// Every field name of [`RunRow`], the drawn columns included.
fn runs_csv_full_header() -> Vec<String> {
    let sample = RunRow::default();
    let mut w = csv::Writer::from_writer(Vec::new());
    w.serialize(&sample).expect("a RunRow serializes");
    let text = String::from_utf8(w.into_inner().expect("writing to memory")).expect("UTF-8");
    let header = text.lines().next().expect("the header line");
    header.split(',').map(str::to_string).collect()
}

/// The rows of runs.csv text (`path` names the file in errors), each with its line
/// number (the header is line 1). An error names the file, the line and the column.
pub fn parse_runs_csv(text: &str, path: &Path) -> Result<Vec<(u64, RunRow)>, Error> {
    // The message may quote a field of any length: it is clipped.
    let fail = |line: Option<u64>, message: String| Error::File {
        path: path.to_path_buf(),
        message: match line {
            Some(l) => format!("line {l}: {}", clip_message(&message)),
            None => clip_message(&message),
        },
    };
    let mut r = csv::Reader::from_reader(text.as_bytes());
    let header = r
        .headers()
        .map_err(|e| fail(Some(1), e.to_string()))?
        .clone();
    let mut rows = Vec::new();
    for record in r.records() {
        let record = record.map_err(|e| {
            let line = e.position().map(|p| p.line());
            let message = match e.kind() {
                csv::ErrorKind::UnequalLengths {
                    expected_len, len, ..
                } => format!("{len} fields, expected {expected_len}"),
                _ => e.to_string(),
            };
            fail(line, message)
        })?;
        let line = record.position().map_or(0, |p| p.line());
        let row: RunRow = record.deserialize(Some(&header)).map_err(|e| {
            let message = match e.kind() {
                csv::ErrorKind::Deserialize { err, .. } => match err.field() {
                    Some(i) => format!(
                        "column {} ({}) = {:?}: {}",
                        i + 1,
                        header.get(i as usize).unwrap_or("?"),
                        record.get(i as usize).unwrap_or(""),
                        err.kind()
                    ),
                    None => err.kind().to_string(),
                },
                _ => e.to_string(),
            };
            fail(Some(line), message)
        })?;
        rows.push((line, row));
    }
    Ok(rows)
}

/// The objects of summary.json: each cell, with the swept key if there is one.
pub fn summary_json(cells: &[CellSummary], vary_key: Option<&str>) -> serde_json::Value {
    serde_json::Value::Array(
        cells
            .iter()
            .map(|c| {
                let mut v = serde_json::to_value(c).expect("a cell serializes");
                if let (Some(k), Some(obj)) = (vary_key, v.as_object_mut()) {
                    obj.insert("vary_key".into(), k.into());
                }
                v
            })
            .collect(),
    )
}

fn write(dir: &Path, name: &str, text: &str, force: bool) -> Result<(), Error> {
    use std::io::Write;
    let path = dir.join(name);
    let file = updraft_interfaces::files::create_new(&path, force);
    file.and_then(|mut f| {
        f.write_all(text.as_bytes())
            .map_err(|e| format!("cannot write: {e}"))
    })
    .map_err(|message| Error::File { path, message })
}

/// The files [`write_dir`] writes.
pub const RESULT_FILES: [&str; 4] = [RUNS_CSV, TABLE_MD, SUMMARY_JSON, CAMPAIGN_JSON];

/// Checks, before anything runs, that results can be written to `dir`: it is not a
/// symlink, is not one of `inputs` (a merge's shards: never overwritten, even with
/// `force`), and holds no results unless `force`.
pub fn check_out_dir(dir: &Path, force: bool, inputs: &[PathBuf]) -> Result<(), Error> {
    let err = |message: String| Error::File {
        path: dir.to_path_buf(),
        message,
    };
    let Ok(meta) = std::fs::symlink_metadata(dir) else {
        return Ok(());
    };
    if meta.file_type().is_symlink() {
        return Err(err("is a symlink; give the real directory".into()));
    }
    if !meta.is_dir() {
        return Err(err("exists and is not a directory".into()));
    }
    let same = |p: &PathBuf| match (p.canonicalize(), dir.canonicalize()) {
        (Ok(a), Ok(b)) => a == b,
        _ => false,
    };
    if inputs.iter().any(same) {
        return Err(err(
            "is one of the shards being merged; choose another --out".into(),
        ));
    }
    let present: Vec<&str> = RESULT_FILES
        .iter()
        .copied()
        .filter(|f| std::fs::symlink_metadata(dir.join(f)).is_ok())
        .collect();
    if !force && !present.is_empty() {
        return Err(err(format!(
            "already holds results ({}); pass --force to replace them, or choose another --out",
            present.join(", ")
        )));
    }
    Ok(())
}

fn read(dir: &Path, name: &str) -> Result<(PathBuf, String), Error> {
    let path = dir.join(name);
    match std::fs::read_to_string(&path) {
        Ok(text) => Ok((path, text)),
        Err(e) => Err(Error::File {
            path,
            message: format!("cannot read: {e}"),
        }),
    }
}

/// Writes the campaign's directory `dir` (created): runs.csv, table.md, summary.json,
/// campaign.json and, for a sweep, its plots. Returns the table.
///
/// Each file is created new: an existing one is replaced only with `force` (see
/// [`check_out_dir`], which callers run before the campaign).
pub fn write_dir(dir: &Path, campaign: &Campaign, force: bool) -> Result<String, Error> {
    std::fs::create_dir_all(dir).map_err(|e| Error::File {
        path: dir.to_path_buf(),
        message: format!("cannot create: {e}"),
    })?;
    let info = &campaign.info;
    let cells = campaign.cells();
    let table = campaign.table_of(&cells);
    write(dir, RUNS_CSV, &runs_csv(&campaign.rows), force)?;
    write(dir, TABLE_MD, &table, force)?;
    let summary = summary_json(&cells, info.vary_key.as_deref());
    write(dir, SUMMARY_JSON, &pretty(&summary), force)?;
    write(dir, CAMPAIGN_JSON, &pretty(info), force)?;
    if let Some(key) = &info.vary_key {
        crate::plot::error_vs_value(dir, key, &info.vary_values, &cells).map_err(|e| {
            Error::File {
                path: dir.to_path_buf(),
                message: e.to_string(),
            }
        })?;
    }
    Ok(table)
}

fn pretty<T: Serialize>(v: &T) -> String {
    serde_json::to_string_pretty(v).expect("plain data serializes") + "\n"
}

/// The settings of campaign.json text (`path` names the file in errors; a quoted value
/// of any length is cut).
pub fn parse_campaign_json(text: &str, path: &Path) -> Result<CampaignInfo, Error> {
    serde_json::from_str(text).map_err(|e| Error::File {
        path: path.to_path_buf(),
        message: clip_message(&e.to_string()),
    })
}

/// Reads a campaign's directory back: its campaign.json and runs.csv. Every row must
/// belong to the settings; an error names the file (and line).
pub fn read_dir(dir: &Path) -> Result<Campaign, Error> {
    let (path, text) = read(dir, CAMPAIGN_JSON)?;
    let info = parse_campaign_json(&text, &path)?;
    let (path, text) = read(dir, RUNS_CSV)?;
    let mut rows = Vec::new();
    for (line, row) in parse_runs_csv(&text, &path)? {
        if info.row_order(&row).is_none() {
            return Err(Error::File {
                path,
                message: format!(
                    "line {line}: {} with value {:?} is not one of the campaign's (see {CAMPAIGN_JSON})",
                    row.spec(),
                    row.vary_value
                ),
            });
        }
        rows.push(row);
    }
    Ok(Campaign { info, rows })
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    pub(crate) fn row(run: usize, estimator: EstimatorKind, err: Option<f64>) -> RunRow {
        RunRow {
            vary_value: String::new(),
            run,
            seed: run as u64,
            estimator,
            particles: Estimator::new(estimator, 600).particles_column(),
            end_reason: "duration-reached".into(),
            duration_s: 600.0,
            window_estimates: 100,
            loc_err_mean_m: err,
            loc_err_std_m: err.map(|_| 2.0),
            loc_err_p95_m: err,
            strength_err_mean_w: Some(1.0 / 3.0),
            strength_err_std_w: Some(0.1),
            strength_err_mean_mps: Some(0.01),
            strength_err_std_mps: Some(0.001),
            locked: err.is_some_and(|e| e < 30.0),
            lock_time_s: Some(33.2),
            high_trust_estimates: 80,
            wrong_locks: 1,
            high_trust_err_m: Some(4.0),
            low_trust_err_m: Some(40.0),
            all_estimates: 2900,
            update_us_median: Some(21.5),
            drawn_zi_m: None,
            drawn_wstar_mps: None,
            drawn_height_m: None,
            drawn_drift_mps: None,
            drawn_drift_dir_deg: None,
            drawn_radius_gain: None,
            drawn_strength_gain: None,
            drawn_gain_sigma: None,
            drawn_gain_tau_s: None,
            drawn_truth_model: None,
            ..RunRow::default()
        }
    }

    /// A row of a run that drew zi and w* as given (the other values fixed).
    pub(crate) fn drawn_row(run: usize, estimator: EstimatorKind, zi: f64, wstar: f64) -> RunRow {
        row(run, estimator, Some(5.0)).with_drawn(Some(&Drawn {
            zi_m: zi,
            wstar_mps: wstar,
            height_m: 300.0,
            drift_mps: 1.5,
            drift_dir_deg: 90.0,
            radius_gains: vec![1.25],
            strength_gains: vec![0.75],
            gain_sigma: 0.1,
            gain_tau_s: 60.0,
            truth_model: if run.is_multiple_of(2) {
                UpdraftModel::AllenReference
            } else {
                UpdraftModel::Gaussian
            },
            thermal_count: None,
        }))
    }

    #[test]
    fn soar_columns_only_when_a_run_flew_the_soaring_loop_and_they_read_back() {
        let plain = runs_csv(&[row(0, EstimatorKind::Rapf, Some(5.0))]);
        assert!(!plain.lines().next().unwrap().contains("soar."));
        let mut r = row(0, EstimatorKind::Rapf, Some(5.0));
        r.soar_climbed = Some(1);
        r.soar_encounters = Some(2);
        r.soar_centring_err_mean_m = Some(7.5);
        let text = runs_csv(&[r.clone(), row(1, EstimatorKind::Ekf, None)]);
        let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
        for c in SOAR_COLUMNS {
            assert!(header.contains(&c), "{c} missing");
        }
        assert!(!header.iter().any(|h| h.starts_with("thermal.")));
        let back = parse_runs_csv(&text, Path::new("runs.csv")).unwrap();
        assert_eq!(back[0].1, r);
        assert!(!back[1].1.has_soar());
    }

    #[test]
    fn drawn_columns_come_last_and_only_with_a_draw() {
        let text = runs_csv(&[
            drawn_row(0, EstimatorKind::Rapf, 1400.0, 2.5),
            row(1, EstimatorKind::Rapf, Some(5.0)),
        ]);
        let mut lines = text.lines();
        let header = lines.next().unwrap();
        assert_eq!(header, format!("{HEADER},{}", DRAWN_COLUMNS.join(",")));
        assert!(
            lines
                .next()
                .unwrap()
                .ends_with(",21.5,1400,2.5,300,1.5,90,1.25,0.75,0.1,60,allen-reference")
        );
        assert!(lines.next().unwrap().ends_with(",21.5,,,,,,,,,,"));
        let back = parse_runs_csv(&text, Path::new("runs.csv")).unwrap();
        assert_eq!(back[0].1, drawn_row(0, EstimatorKind::Rapf, 1400.0, 2.5));
        assert_eq!(back[1].1, row(1, EstimatorKind::Rapf, Some(5.0)));
        assert_eq!(
            back[0].1.drawn("thermal.truth_model"),
            Some(DrawnValue::Model(UpdraftModel::AllenReference))
        );
        assert_eq!(
            back[0].1.drawn("thermal.zi_m"),
            Some(DrawnValue::Number(1400.0))
        );
        assert_eq!(back[1].1.drawn("thermal.zi_m"), None);
    }

    /// The columns of the files written before runs.csv went through serde.
    const HEADER: &str = "vary_value,run,seed,estimator,particles,end_reason,duration_s,window_estimates,loc_err_mean_m,loc_err_std_m,loc_err_p95_m,strength_err_mean_w,strength_err_std_w,strength_err_mean_mps,strength_err_std_mps,locked,lock_time_s,high_trust_estimates,wrong_locks,high_trust_err_m,low_trust_err_m,all_estimates,update_us_median";

    #[test]
    fn the_columns_are_the_ones_of_existing_files() {
        assert_eq!(runs_csv_header().join(","), HEADER);
        assert_eq!(runs_csv(&[]), format!("{HEADER}\n"));
        let text = runs_csv(&[row(4, EstimatorKind::Ekf, None)]);
        assert_eq!(
            text.lines().collect::<Vec<_>>(),
            [
                HEADER,
                ",4,4,ekf,0,duration-reached,600,100,,,,0.3333333333333333,0.1,0.01,0.001,0,33.2,80,1,4,40,2900,21.5"
            ]
        );
    }

    #[test]
    fn rows_round_trip_exactly() {
        let mut a = row(3, EstimatorKind::Rapf, Some(0.1 + 0.2));
        a.vary_value = "a,\"b\"".into();
        a.lock_time_s = Some(1e-7);
        a.strength_err_std_w = Some(f64::MIN_POSITIVE);
        a.duration_s = 1e300;
        let b = row(4, EstimatorKind::Centroid, None);
        let text = runs_csv(&[a.clone(), b.clone()]);
        assert!(text.contains(",0.0000001,"), "{text}");
        assert!(text.contains("\"a,\"\"b\"\"\""), "{text}");
        let back = parse_runs_csv(&text, Path::new("x/runs.csv")).unwrap();
        assert_eq!(back, [(2, a), (3, b)]);
    }

    #[test]
    fn a_bad_line_is_named_with_its_file_line_and_column() {
        let good = runs_csv(&[row(0, EstimatorKind::Rapf, Some(5.0))]);
        let line = good.lines().nth(1).unwrap();
        let p = Path::new("d/runs.csv");
        let err = |text: String| parse_runs_csv(&text, p).unwrap_err().to_string();

        let bad = format!("{good}{}\n", line.replacen(",5,", ",five,", 1));
        let e = err(bad);
        assert!(
            e.starts_with("d/runs.csv: line 3: column 9 (loc_err_mean_m) = \"five\""),
            "{e}"
        );
        let e = err(format!("{good}1,2,3\n"));
        assert_eq!(e, "d/runs.csv: line 3: 3 fields, expected 23");
        let e = err(good.replace(",rapf,", ",kalman,"));
        assert!(
            e.contains("line 2: unknown variant `kalman`, expected one of `pf`,"),
            "{e}"
        );
        let e = err(good.replace(",1,33.2,", ",2,33.2,"));
        assert_eq!(e, "d/runs.csv: line 2: expected 0 or 1, got 2");
        let e = err(good.replacen("vary_value", "value", 1));
        assert!(
            e.starts_with("d/runs.csv: line 2: unknown field `value`"),
            "{e}"
        );
    }

    #[test]
    fn campaign_json_keeps_its_shape() {
        let info = CampaignInfo {
            scenario: "s".into(),
            seed: 1,
            runs: 2,
            duration_s: 60.0,
            vary_key: None,
            vary_values: vec![],
            estimators: vec![
                Estimator::new(EstimatorKind::Rapf, 600),
                Estimator::new(EstimatorKind::Ekf, 0),
            ],
            lock_trust: 0.8,
            shard: Some(Shard::new(1, 2).unwrap()),
            version: "0.1.0".into(),
            by: None,
        };
        let text = serde_json::to_string(&info).unwrap();
        assert!(
            text.contains(r#""estimators":[{"name":"rapf","particles":600},{"name":"ekf","particles":0}],"lock_trust":0.8,"shard":[1,2]"#),
            "{text}"
        );
        assert_eq!(serde_json::from_str::<CampaignInfo>(&text).unwrap(), info);
    }

    #[test]
    fn rows_are_placed_by_value_run_and_estimator() {
        let mut info = CampaignInfo {
            scenario: "s".into(),
            seed: 1,
            runs: 2,
            duration_s: 60.0,
            vary_key: Some(FILTER_PARTICLES.into()),
            vary_values: vec!["100".into(), "300".into()],
            estimators: vec![
                Estimator::new(EstimatorKind::Rapf, 600),
                Estimator::new(EstimatorKind::Ekf, 0),
            ],
            lock_trust: 0.8,
            shard: None,
            version: "0.1.0".into(),
            by: None,
        };
        let mut r = row(1, EstimatorKind::Rapf, None);
        r.vary_value = "300".into();
        r.particles = 300;
        assert_eq!(info.row_order(&r), Some((1, 1, 0)));
        r.vary_value = "200".into();
        assert_eq!(info.row_order(&r), None);
        info.vary_key = Some("filter.update_hz".into());
        r.vary_value = "100".into();
        assert_eq!(info.row_order(&r), None, "300 particles are not rapf 600");
        r.particles = 600;
        assert_eq!(info.row_order(&r), Some((0, 1, 0)));
        let mut ekf = row(0, EstimatorKind::Ekf, None);
        ekf.vary_value = "100".into();
        assert_eq!(info.row_order(&ekf), Some((0, 0, 1)));
        ekf.particles = 600;
        assert_eq!(info.row_order(&ekf), None, "a baseline has no particles");
    }
}
