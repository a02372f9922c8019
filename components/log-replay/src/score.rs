//! Scoring an estimator on a real flight, against the flight's own circling
//! ([`crate::circling`]) or against reference thermals from elsewhere (a CSV).
//!
//! **Predictive distance** (own circling): at the time `t` of every estimate inside a
//! circling phase after its first full turn, the *next* turn is the one in progress at
//! `t` (the first whose end is after `t`: its centre is not known yet) and the *last*
//! turn the latest finished one. The estimate's centre, advected by its own drift to
//! the next turn's mid-time, is compared with that turn's centre; the **persistence
//! baseline** (the last finished turn's centre, unmoved) with the same. Both over the
//! same instants. **Time to lock**: from the phase's start to its first locked
//! estimate (none: not locked); a lock carried over from before the phase may be far
//! from it, so the distance at that lock is reported too, and the **time to a near
//! lock**: to the first locked estimate within [`NEAR_LOCK_M`] of the turn in progress.
//!
//! **Reference CSV** (`utc_s,lat_deg,lon_deg,drift_north_mps,drift_east_mps`, one
//! observed thermal position per row, UTC seconds of the flight's first day): every
//! estimate within [`REFERENCE_WINDOW_S`] of a row is compared with the nearest row in
//! time, advected by its drift to the estimate's time.

use serde::Serialize;
use updraft_interfaces::{ThermalEstimate, stats};

use crate::circling::CirclingPhase;
use crate::frame::LocalFrame;

/// Estimates further than this from every reference row are not scored, s.
pub const REFERENCE_WINDOW_S: f64 = 60.0;
/// The target of a circling phase of at least [`LOCK_TARGET_TURNS`] turns: locked
/// within this long of its start, s.
pub const LOCK_TARGET_S: f64 = 45.0;
/// Turns from which a phase is held to [`LOCK_TARGET_S`].
pub const LOCK_TARGET_TURNS: usize = 3;
/// A lock counts as *near* within this distance of the turn in progress, m.
pub const NEAR_LOCK_M: f64 = 60.0;

/// Median and 90th percentile (nearest rank) of distances, m, and their count.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Distances {
    pub count: u64,
    pub median_m: Option<f64>,
    pub p90_m: Option<f64>,
}

impl Distances {
    pub fn of(d: &[f64]) -> Self {
        let s = stats::sorted_finite(d.iter().copied());
        Self {
            count: s.len() as u64,
            median_m: stats::percentile_sorted(&s, 50.0),
            p90_m: stats::percentile_sorted(&s, 90.0),
        }
    }
}

/// One circling phase's score.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PhaseScore {
    /// Start (UTC s of day) and duration, s.
    pub start_utc_s: f64,
    pub duration_s: f64,
    pub turns: usize,
    pub climb_mps: f64,
    /// From the phase's start to its first locked estimate, s.
    pub lock_time_s: Option<f64>,
    /// That estimate's distance from the centre of the turn in progress (advected by
    /// its drift to the turn's mid-time), m: a lock far from where the glider circles
    /// is no lock on this thermal.
    pub lock_distance_m: Option<f64>,
    /// From the phase's start to its first locked estimate within [`NEAR_LOCK_M`] of
    /// the turn in progress, s.
    pub near_lock_time_s: Option<f64>,
    pub estimate: Distances,
    pub persistence: Distances,
}

/// A flight's score: per phase and over all phases.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FlightScore {
    pub phases: Vec<PhaseScore>,
    pub estimate: Distances,
    pub persistence: Distances,
    /// Phases of ≥ [`LOCK_TARGET_TURNS`] turns, and those locked within
    /// [`LOCK_TARGET_S`].
    pub long_phases: u64,
    pub long_phases_locked_in_time: u64,
    /// Those with a lock within [`NEAR_LOCK_M`] within [`LOCK_TARGET_S`].
    pub long_phases_near_locked_in_time: u64,
    /// Median time to lock over the phases that locked, s.
    pub median_lock_time_s: Option<f64>,
    /// Median distance at the first lock over the phases that locked, m.
    pub median_lock_distance_m: Option<f64>,
}

/// The estimate's predicted centre at `t_target`, north/east m.
fn advected(e: &ThermalEstimate, t_target_s: f64) -> [f64; 2] {
    let dt = t_target_s - e.header.sim_time_s();
    [
        e.state_mean[0] + e.state_mean[2] * dt,
        e.state_mean[1] + e.state_mean[3] * dt,
    ]
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// Scores `estimates` (time-ordered, sim time) against `phases` (sim time);
/// `utc_start_s` turns sim time into UTC seconds of day for the report.
pub fn score_flight(
    phases: &[CirclingPhase],
    estimates: &[ThermalEstimate],
    utc_start_s: f64,
) -> FlightScore {
    let (mut all_e, mut all_p) = (Vec::new(), Vec::new());
    let mut out = Vec::with_capacity(phases.len());
    for ph in phases {
        let lo = estimates.partition_point(|e| e.header.sim_time_s() < ph.start_s);
        let hi = estimates.partition_point(|e| e.header.sim_time_s() <= ph.end_s);
        let inside = &estimates[lo..hi];
        let near = |e: &ThermalEstimate| {
            let t = e.header.sim_time_s();
            let next = ph.turns.iter().find(|tu| tu.end_s > t)?;
            Some(dist(advected(e, next.time_s), next.centre_ne_m))
        };
        let near_lock_time_s = inside
            .iter()
            .find(|e| e.locked && near(e).is_some_and(|d| d <= NEAR_LOCK_M))
            .map(|e| e.header.sim_time_s() - ph.start_s);
        let first_lock = inside.iter().find(|e| e.locked);
        let lock_time_s = first_lock.map(|e| e.header.sim_time_s() - ph.start_s);
        let lock_distance_m = first_lock.and_then(near);
        let (mut de, mut dp) = (Vec::new(), Vec::new());
        for e in inside {
            let t = e.header.sim_time_s();
            let Some(last) = ph.turns.iter().rev().find(|tu| tu.end_s <= t) else {
                continue;
            };
            let Some(next) = ph.turns.iter().find(|tu| tu.end_s > t) else {
                continue;
            };
            let p = advected(e, next.time_s);
            de.push(dist(p, next.centre_ne_m));
            dp.push(dist(last.centre_ne_m, next.centre_ne_m));
        }
        all_e.extend_from_slice(&de);
        all_p.extend_from_slice(&dp);
        out.push(PhaseScore {
            start_utc_s: ph.start_s + utc_start_s,
            duration_s: ph.duration_s(),
            turns: ph.turns.len(),
            climb_mps: ph.climb_mps,
            lock_time_s,
            lock_distance_m,
            near_lock_time_s,
            estimate: Distances::of(&de),
            persistence: Distances::of(&dp),
        });
    }
    let long: Vec<&PhaseScore> = out
        .iter()
        .filter(|p| p.turns >= LOCK_TARGET_TURNS)
        .collect();
    let locks: Vec<f64> = out.iter().filter_map(|p| p.lock_time_s).collect();
    FlightScore {
        long_phases: long.len() as u64,
        long_phases_locked_in_time: long
            .iter()
            .filter(|p| p.lock_time_s.is_some_and(|t| t <= LOCK_TARGET_S))
            .count() as u64,
        long_phases_near_locked_in_time: long
            .iter()
            .filter(|p| p.near_lock_time_s.is_some_and(|t| t <= LOCK_TARGET_S))
            .count() as u64,
        median_lock_time_s: stats::median(&locks),
        median_lock_distance_m: stats::median(
            &out.iter()
                .filter_map(|p| p.lock_distance_m)
                .collect::<Vec<_>>(),
        ),
        estimate: Distances::of(&all_e),
        persistence: Distances::of(&all_p),
        phases: out,
    }
}

/// One row of a reference-thermals CSV.
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize, Serialize)]
pub struct ReferenceThermal {
    pub utc_s: f64,
    pub lat_deg: f64,
    pub lon_deg: f64,
    pub drift_north_mps: f64,
    pub drift_east_mps: f64,
}

/// A reference CSV that could not be read.
#[derive(Debug)]
pub struct ReferenceError(pub String);

impl std::fmt::Display for ReferenceError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for ReferenceError {}

/// The most rows a reference CSV may hold.
pub const MAX_REFERENCE_ROWS: usize = 100_000;

/// Reads a reference-thermals CSV (header row required; every value finite, latitude
/// within ±90°, longitude within ±180°; rows in any order).
pub fn read_reference<R: std::io::Read>(r: R) -> Result<Vec<ReferenceThermal>, ReferenceError> {
    let mut rd = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .from_reader(r);
    let mut rows = Vec::new();
    for (i, row) in rd.deserialize::<ReferenceThermal>().enumerate() {
        let line = i + 2;
        let row = row.map_err(|e| ReferenceError(format!("reference CSV row {line}: {e}")))?;
        let finite = [
            row.utc_s,
            row.lat_deg,
            row.lon_deg,
            row.drift_north_mps,
            row.drift_east_mps,
        ]
        .iter()
        .all(|v| v.is_finite());
        if !finite || row.lat_deg.abs() > 90.0 || row.lon_deg.abs() > 180.0 {
            return Err(ReferenceError(format!(
                "reference CSV row {line}: values must be finite, |lat| ≤ 90, |lon| ≤ 180"
            )));
        }
        if rows.len() == MAX_REFERENCE_ROWS {
            return Err(ReferenceError(format!(
                "reference CSV holds more than {MAX_REFERENCE_ROWS} rows"
            )));
        }
        rows.push(row);
    }
    rows.sort_by(|a, b| a.utc_s.total_cmp(&b.utc_s));
    Ok(rows)
}

/// The reference rows of a flight's own turn centres (to share them, or to score
/// another flight of the same day against them).
pub fn reference_of_turns(
    phases: &[CirclingPhase],
    frame: &LocalFrame,
    utc_start_s: f64,
) -> Vec<ReferenceThermal> {
    phases
        .iter()
        .flat_map(|p| {
            p.turns.iter().map(move |t| {
                let (lat, lon) = frame.to_geodetic(t.centre_ne_m);
                ReferenceThermal {
                    utc_s: t.time_s + utc_start_s,
                    lat_deg: lat,
                    lon_deg: lon,
                    drift_north_mps: p.drift_ne_mps[0],
                    drift_east_mps: p.drift_ne_mps[1],
                }
            })
        })
        .collect()
}

/// Distances from `estimates` to the reference rows (see the module docs).
pub fn score_reference(
    reference: &[ReferenceThermal],
    estimates: &[ThermalEstimate],
    frame: &LocalFrame,
    utc_start_s: f64,
) -> Distances {
    let pos: Vec<(f64, [f64; 2], [f64; 2])> = reference
        .iter()
        .map(|r| {
            (
                r.utc_s - utc_start_s,
                frame.to_north_east(r.lat_deg, r.lon_deg),
                [r.drift_north_mps, r.drift_east_mps],
            )
        })
        .collect();
    let mut d = Vec::new();
    for e in estimates {
        let t = e.header.sim_time_s();
        let i = pos.partition_point(|p| p.0 < t);
        let nearest = [i.checked_sub(1), Some(i)]
            .into_iter()
            .flatten()
            .filter_map(|k| pos.get(k))
            .min_by(|a, b| (a.0 - t).abs().total_cmp(&(b.0 - t).abs()));
        if let Some((tr, p, v)) = nearest
            && (tr - t).abs() <= REFERENCE_WINDOW_S
        {
            let r = [p[0] + v[0] * (t - tr), p[1] + v[1] * (t - tr)];
            d.push(dist([e.state_mean[0], e.state_mean[1]], r));
        }
    }
    Distances::of(&d)
}

/// Writes reference rows as the CSV [`read_reference`] reads.
pub fn write_reference<W: std::io::Write>(
    w: W,
    rows: &[ReferenceThermal],
) -> Result<(), ReferenceError> {
    let err = |e: csv::Error| ReferenceError(format!("cannot write the reference CSV: {e}"));
    let mut w = csv::Writer::from_writer(w);
    for r in rows {
        w.serialize(r).map_err(err)?;
    }
    w.flush()
        .map_err(|e| ReferenceError(format!("cannot write the reference CSV: {e}")))
}
