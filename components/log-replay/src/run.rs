//! A replayed flight through the project's own cores in one process: the replay ticks
//! ([`crate::replay`]) into the energy estimator, its measurements into each
//! estimator; the same composition as the in-process pipeline with the plant and the
//! sensor bridge replaced by the log (no guidance: the pilot flew).
//!
//! Writes the MCAP file as `updraft run` does (the same topics and metadata), plus the
//! metadata record [`METADATA_REPLAY`]: the frame's origin, the UTC time of sim time
//! 0, the flight's date, the polar and the altitude source, so that tools can turn
//! the log's positions back into UTC and latitude/longitude ([`GeoReference`]).

use std::collections::BTreeMap;
use std::io::{Seek, Write};

use serde::Serialize;
use updraft_energy_estimator::EnergyEstimator;
use updraft_estimators::Estimator;
use updraft_flight_recorder::{FlightLog, FlightLogWriter, RecorderError, RunMetadata};
use updraft_interfaces::{Component, EnergyRate, EstimatorKind, Scenario, ThermalEstimate, Tick};

use crate::circling::{OnlineCircling, TrackPoint};

use crate::frame::LocalFrame;
use crate::replay::Replay;

/// Name of the metadata record of a replayed flight.
pub const METADATA_REPLAY: &str = "updraft.replay";

/// What turns a replayed log's sim time and north/east back into UTC and WGS-84.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GeoReference {
    /// Latitude and longitude of north/east (0, 0), degrees.
    pub origin_lat_deg: f64,
    pub origin_lon_deg: f64,
    /// UTC seconds of day of sim time 0.
    pub utc_start_s: f64,
    /// The flight's first UTC day, `YYYY-MM-DD`, if the file said.
    pub date: Option<String>,
    /// The IGC file replayed, the polar and the altitude source.
    pub source: String,
    pub polar: String,
    pub altitude: String,
    /// Altitude of height 0, m.
    pub altitude_origin_m: f64,
}

impl GeoReference {
    /// The reference of a replay.
    pub fn of(replay: &Replay, date: Option<(u16, u8, u8)>, source: &str, polar: &str) -> Self {
        let (lat, lon) = replay.frame.origin_deg();
        Self {
            origin_lat_deg: lat,
            origin_lon_deg: lon,
            utc_start_s: replay.utc_start_s,
            date: date.map(|(y, m, d)| format!("{y:04}-{m:02}-{d:02}")),
            source: source.to_string(),
            polar: polar.to_string(),
            altitude: format!("{:?}", replay.altitude).to_lowercase(),
            altitude_origin_m: replay.altitude_origin_m,
        }
    }

    /// The frame (its origin at the altitude origin's height).
    pub fn frame(&self) -> LocalFrame {
        LocalFrame::new(
            self.origin_lat_deg,
            self.origin_lon_deg,
            self.altitude_origin_m,
        )
    }

    /// UTC seconds of day of sim time `t_s` (past 86 400 after midnight).
    pub fn utc_s(&self, t_s: f64) -> f64 {
        self.utc_start_s + t_s
    }

    /// The [`METADATA_REPLAY`] record's keys and values.
    pub fn to_metadata(&self) -> BTreeMap<String, String> {
        let mut m = BTreeMap::new();
        m.insert(
            "origin_lat_deg".into(),
            format!("{:?}", self.origin_lat_deg),
        );
        m.insert(
            "origin_lon_deg".into(),
            format!("{:?}", self.origin_lon_deg),
        );
        m.insert("utc_start_s".into(), format!("{:?}", self.utc_start_s));
        m.insert(
            "altitude_origin_m".into(),
            format!("{:?}", self.altitude_origin_m),
        );
        if let Some(d) = &self.date {
            m.insert("date".into(), d.clone());
        }
        m.insert("source".into(), self.source.clone());
        m.insert("polar".into(), self.polar.clone());
        m.insert("altitude".into(), self.altitude.clone());
        m
    }

    /// The reference recorded in a log, if it is a replayed flight (`Err` names a
    /// damaged record).
    pub fn from_log(log: &FlightLog) -> Option<Result<Self, String>> {
        let m = log.metadata().get(METADATA_REPLAY)?;
        let num = |k: &str| -> Result<f64, String> {
            m.get(k)
                .and_then(|v| v.parse::<f64>().ok())
                .filter(|v| v.is_finite())
                .ok_or_else(|| {
                    format!("metadata `{METADATA_REPLAY}`: `{k}` missing or not a number")
                })
        };
        let text = |k: &str| m.get(k).cloned().unwrap_or_default();
        Some((|| {
            let lat = num("origin_lat_deg")?;
            let lon = num("origin_lon_deg")?;
            if lat.abs() > 90.0 || lon.abs() > 180.0 {
                return Err(format!("metadata `{METADATA_REPLAY}`: origin out of range"));
            }
            Ok(Self {
                origin_lat_deg: lat,
                origin_lon_deg: lon,
                utc_start_s: num("utc_start_s")?,
                altitude_origin_m: num("altitude_origin_m")?,
                date: m.get("date").cloned(),
                source: text("source"),
                polar: text("polar"),
                altitude: text("altitude"),
            })
        })())
    }
}

/// Every message of one estimator's replay.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ReplayRecord {
    pub energies: Vec<EnergyRate>,
    pub estimates: Vec<ThermalEstimate>,
    /// Inputs the energy estimator and the estimator rejected.
    pub energy_rejected: u64,
    pub estimator_rejected: u64,
}

/// The energy measurements of a replay (one energy estimator, built from `scenario`).
pub fn energies(
    replay: &Replay,
    scenario: &Scenario,
) -> (Vec<EnergyRate>, Vec<Option<usize>>, u64) {
    let mut energy = EnergyEstimator::new(scenario);
    let mut out = Vec::with_capacity(replay.ticks.len());
    let mut index = Vec::with_capacity(replay.ticks.len());
    for t in &replay.ticks {
        let h = t.nav.header;
        let e = energy.step(h.tick, h.sim_time_ns, Some(&t.nav), Some(&t.air));
        index.push(e.map(|e| {
            out.push(e);
            out.len() - 1
        }));
    }
    (out, index, energy.rejected_inputs())
}

/// When an estimator starts afresh during a replay.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Restart {
    /// The EKF at every circling start (as ArduSoar resets its EKF on entering thermal
    /// mode), every other estimator never.
    #[default]
    Auto,
    /// Never: one estimator over the whole flight.
    Never,
    /// At every circling start, detected online ([`OnlineCircling`]).
    Circling,
}

impl Restart {
    /// Whether `kind` restarts at a circling start.
    pub fn at_circling(self, kind: EstimatorKind) -> bool {
        match self {
            Self::Auto => kind == EstimatorKind::Ekf,
            Self::Never => false,
            Self::Circling => true,
        }
    }
}

/// Runs the estimator `scenario.filter.kind` names over a replay, restarting it (a new
/// core from the same scenario) where `restart` says. The estimates' sequence numbers
/// run on across restarts.
pub fn run_estimator(replay: &Replay, scenario: &Scenario, restart: Restart) -> ReplayRecord {
    let (energies, index, energy_rejected) = energies(replay, scenario);
    let build = || updraft_interfaces::component::build::<Estimator>(scenario);
    let mut est = build();
    let restarts = restart.at_circling(scenario.filter.kind);
    let mut online = OnlineCircling::default();
    let mut estimates: Vec<ThermalEstimate> = Vec::new();
    let mut rejected_before = 0;
    for (t, i) in replay.ticks.iter().zip(&index) {
        let n = &t.nav;
        let start = online.push(TrackPoint {
            t_s: n.header.sim_time_s(),
            north_m: n.position_ned_m[0],
            east_m: n.position_ned_m[1],
            h_m: -n.position_ned_m[2],
        });
        if start && restarts {
            rejected_before += est.rejected_inputs();
            est = build();
        }
        let tick = Tick {
            index: n.header.tick,
            sim_time_ns: n.header.sim_time_ns,
        };
        let e = i.map(|i| &energies[i]);
        if let Some(mut out) = est.step(tick, (e, Some(n))) {
            out.header.seq = estimates.len() as u64;
            estimates.push(out);
        }
    }
    ReplayRecord {
        estimator_rejected: rejected_before + est.rejected_inputs(),
        energies,
        estimates,
        energy_rejected,
    }
}

/// Writes a replayed flight's log: the scenario and version, the georeference, every
/// nav, air-data, energy and estimate message. `publish_time_ns` of every message is
/// its sim time (a replay has no wall clock of its own).
pub fn write_log<W: Write + Seek>(
    w: W,
    scenario: &Scenario,
    version: &str,
    geo: &GeoReference,
    replay: &Replay,
    record: &ReplayRecord,
) -> Result<W, RecorderError> {
    let meta = RunMetadata {
        scenario_toml: scenario.to_toml(),
        software_version: version.to_string(),
        scenario_name: scenario.name.clone(),
        seed: scenario.seed,
    };
    let mut log = FlightLogWriter::new(w, &meta)?;
    log.write_metadata(METADATA_REPLAY, geo.to_metadata())?;
    for t in &replay.ticks {
        log.write(&t.nav, t.nav.header.sim_time_ns)?;
        log.write(&t.air, t.air.header.sim_time_ns)?;
    }
    for e in &record.energies {
        log.write(e, e.header.sim_time_ns)?;
    }
    for e in &record.estimates {
        log.write(e, e.header.sim_time_ns)?;
    }
    log.finish()?;
    log.into_inner()
}
