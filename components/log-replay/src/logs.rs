//! What the log tools add for a replayed flight (a log with [`METADATA_REPLAY`]): the
//! summary's thermals found and circling score, and UTC / latitude / longitude columns
//! in exports.

use serde::Serialize;
use updraft_flight_recorder::FlightLog;
use updraft_interfaces::{NavState, ThermalEstimate};

use crate::circling::{CirclingPhase, circling_phases};
use crate::run::{GeoReference, METADATA_REPLAY};
use crate::score::{FlightScore, score_flight};
use crate::thermals::{ThermalFound, thermals_found};
use crate::track_of;

/// A thermal found, placed on the map.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PlacedThermal {
    #[serde(flatten)]
    pub found: ThermalFound,
    pub start_utc_s: f64,
    pub end_utc_s: f64,
    pub centre_start_lat_lon_deg: (f64, f64),
    pub centre_end_lat_lon_deg: (f64, f64),
}

/// The replay part of `updraft log summary`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ReplaySummary {
    pub geo: GeoReference,
    pub thermals_found: Vec<PlacedThermal>,
    pub circling_phases: usize,
    pub score: FlightScore,
    #[serde(skip)]
    pub phases: Vec<CirclingPhase>,
}

/// The summary of a log that holds a replayed flight (`None` otherwise; `Err` for a
/// damaged replay record).
pub fn replay_summary(
    log: &FlightLog,
    navs: &[NavState],
    estimates: &[ThermalEstimate],
) -> Option<Result<ReplaySummary, String>> {
    let geo = match GeoReference::from_log(log)? {
        Ok(g) => g,
        Err(e) => return Some(Err(e)),
    };
    let frame = geo.frame();
    let phases = circling_phases(&track_of(navs));
    let thermals_found = thermals_found(estimates, navs)
        .into_iter()
        .map(|f| PlacedThermal {
            start_utc_s: geo.utc_s(f.start_s),
            end_utc_s: geo.utc_s(f.end_s),
            centre_start_lat_lon_deg: frame.to_geodetic(f.centre_start_ne_m),
            centre_end_lat_lon_deg: frame.to_geodetic(f.centre_end_ne_m),
            found: f,
        })
        .collect();
    Some(Ok(ReplaySummary {
        score: score_flight(&phases, estimates, geo.utc_start_s),
        circling_phases: phases.len(),
        phases,
        thermals_found,
        geo,
    }))
}

fn hms(utc_s: f64) -> String {
    let s = utc_s.rem_euclid(86_400.0).round() as u64;
    format!("{:02}:{:02}:{:02}", s / 3600, (s / 60) % 60, s % 60)
}

fn opt(v: Option<f64>) -> String {
    v.map_or("–".into(), |v| format!("{v:.1}"))
}

impl ReplaySummary {
    /// The text block of `updraft log summary`.
    pub fn to_text(&self) -> String {
        let g = &self.geo;
        let mut s = format!(
            "  replayed flight      {} (polar {}, altitude {}), origin {:.5}°, {:.5}°, UTC start {}{}\n",
            g.source,
            g.polar,
            g.altitude,
            g.origin_lat_deg,
            g.origin_lon_deg,
            hms(g.utc_start_s),
            g.date
                .as_deref()
                .map(|d| format!(" on {d}"))
                .unwrap_or_default()
        );
        let sc = &self.score;
        s.push_str(&format!(
            "  circling phases      {} (≥ 2 turns); ≥ 3 turns locked within 45 s: {}/{}; median lock time {} s\n",
            self.circling_phases,
            sc.long_phases_locked_in_time,
            sc.long_phases,
            opt(sc.median_lock_time_s)
        ));
        s.push_str(&format!(
            "  predictive distance  median {} m, p90 {} m (persistence: median {} m, p90 {} m; {} instants)\n",
            opt(sc.estimate.median_m),
            opt(sc.estimate.p90_m),
            opt(sc.persistence.median_m),
            opt(sc.persistence.p90_m),
            sc.estimate.count
        ));
        s.push_str(&format!(
            "  thermals found       {} (episodes of lock ≥ 20 s)\n",
            self.thermals_found.len()
        ));
        for t in &self.thermals_found {
            let f = &t.found;
            s.push_str(&format!(
                "    {}–{} centre {:.5}°, {:.5}° → {:.5}°, {:.5}°, drift {:.1} m/s towards {:.0}°, wc {:.1} m/s, climb {} m/s\n",
                hms(t.start_utc_s),
                hms(t.end_utc_s),
                t.centre_start_lat_lon_deg.0,
                t.centre_start_lat_lon_deg.1,
                t.centre_end_lat_lon_deg.0,
                t.centre_end_lat_lon_deg.1,
                f.drift_ne_mps[0].hypot(f.drift_ne_mps[1]),
                f.drift_ne_mps[1].atan2(f.drift_ne_mps[0]).to_degrees().rem_euclid(360.0),
                f.strength_mps,
                f.climb_mps.map_or("–".into(), |c| format!("{c:+.1}"))
            ));
        }
        s
    }
}

/// Whether `log` holds a replayed flight.
pub fn is_replay(log: &FlightLog) -> bool {
    log.metadata().contains_key(METADATA_REPLAY)
}

/// Adds `utc_s`, `lat_deg`, `lon_deg` (from `position_ned_m`) and `centre_lat_deg`,
/// `centre_lon_deg` (from an estimate's `state_mean`) to an exported CSV of a replayed
/// flight; `utc_s` from the row's `log_time_ns`. Columns it cannot compute are left
/// empty.
pub fn add_geo_columns_csv(csv_text: &[u8], geo: &GeoReference) -> Result<Vec<u8>, String> {
    let err = |e: csv::Error| format!("cannot add the UTC and latitude/longitude columns: {e}");
    let mut rd = csv::ReaderBuilder::new().from_reader(csv_text);
    let headers = rd.headers().map_err(err)?.clone();
    let col = |name: &str| headers.iter().position(|h| h == name);
    let t = col("log_time_ns");
    let pos = col("position_ned_m[0]").zip(col("position_ned_m[1]"));
    let centre = col("state_mean[0]").zip(col("state_mean[1]"));
    let frame = geo.frame();
    let mut w = csv::Writer::from_writer(Vec::new());
    let mut h = headers.clone();
    h.push_field("utc_s");
    if pos.is_some() {
        h.push_field("lat_deg");
        h.push_field("lon_deg");
    }
    if centre.is_some() {
        h.push_field("centre_lat_deg");
        h.push_field("centre_lon_deg");
    }
    w.write_record(&h).map_err(err)?;
    let num = |r: &csv::StringRecord, i: usize| r.get(i).and_then(|v| v.parse::<f64>().ok());
    for r in rd.records() {
        let mut r = r.map_err(err)?;
        let utc = t.and_then(|i| num(&r, i)).map(|ns| geo.utc_s(ns * 1e-9));
        r.push_field(&utc.map_or(String::new(), |u| format!("{u:.3}")));
        for pair in [pos, centre].into_iter().flatten() {
            match num(&r, pair.0).zip(num(&r, pair.1)) {
                Some((n, e)) => {
                    let (lat, lon) = frame.to_geodetic([n, e]);
                    r.push_field(&format!("{lat:.7}"));
                    r.push_field(&format!("{lon:.7}"));
                }
                None => {
                    r.push_field("");
                    r.push_field("");
                }
            }
        }
        w.write_record(&r).map_err(err)?;
    }
    w.into_inner().map_err(|e| e.to_string())
}

/// The same for JSON lines: `utc_s`, and `lat_deg`/`lon_deg`, `centre_lat_deg`/
/// `centre_lon_deg` next to `message` where the message has the positions.
pub fn add_geo_columns_jsonl(text: &[u8], geo: &GeoReference) -> Result<Vec<u8>, String> {
    let frame = geo.frame();
    let mut out = Vec::with_capacity(text.len() + text.len() / 4);
    for line in text.split(|&b| b == b'\n').filter(|l| !l.is_empty()) {
        let mut v: serde_json::Value = serde_json::from_slice(line)
            .map_err(|e| format!("cannot add the UTC and latitude/longitude: {e}"))?;
        let get = |v: &serde_json::Value, k: &str, i: usize| v["message"][k][i].as_f64();
        let pos = get(&v, "position_ned_m", 0).zip(get(&v, "position_ned_m", 1));
        let centre = get(&v, "state_mean", 0).zip(get(&v, "state_mean", 1));
        if let Some(o) = v.as_object_mut() {
            if let Some(ns) = o.get("log_time_ns").and_then(|t| t.as_f64()) {
                o.insert("utc_s".into(), geo.utc_s(ns * 1e-9).into());
            }
            if let Some((n, e)) = pos {
                let (lat, lon) = frame.to_geodetic([n, e]);
                o.insert("lat_deg".into(), lat.into());
                o.insert("lon_deg".into(), lon.into());
            }
            if let Some((n, e)) = centre {
                let (lat, lon) = frame.to_geodetic([n, e]);
                o.insert("centre_lat_deg".into(), lat.into());
                o.insert("centre_lon_deg".into(), lon.into());
            }
        }
        serde_json::to_writer(&mut out, &v).map_err(|e| e.to_string())?;
        out.push(b'\n');
    }
    Ok(out)
}

/// `updraft log plot`'s map for a replayed flight: the flight's own map (track,
/// estimated centre) with the turn centres of its circling (the reference) and the
/// thermals found (where each lock began and ended) drawn on it. Writes `map.png` and
/// `map.svg` into `out_dir`.
pub fn replay_map(
    log: &FlightLog,
    summary: &ReplaySummary,
    out_dir: &std::path::Path,
) -> Result<Vec<std::path::PathBuf>, updraft_flight_recorder::plot::PlotError> {
    use plotters::style::RGBColor;
    use updraft_flight_recorder::plot::{Mark, Series, flight, map_plot};
    let d = flight::FlightData::from_log(log);
    let mut fig = flight::map_figure(&d);
    fig.title = format!("{} — thermals on the track", fig.title);
    let centres: Vec<(f64, f64)> = summary
        .phases
        .iter()
        .flat_map(|p| p.turns.iter().map(|t| (t.centre_ne_m[1], t.centre_ne_m[0])))
        .collect();
    fig.series.push(
        Series::line(
            "turn centres (circling reference)",
            centres,
            RGBColor(0, 150, 0),
        )
        .with_mark(Mark::Dots)
        .with_width(3),
    );
    let found: Vec<(f64, f64)> = summary
        .thermals_found
        .iter()
        .flat_map(|t| {
            let f = &t.found;
            [
                (f.centre_start_ne_m[1], f.centre_start_ne_m[0]),
                (f.centre_end_ne_m[1], f.centre_end_ne_m[0]),
            ]
        })
        .collect();
    fig.series.push(
        Series::line(
            "thermals found (lock start and end)",
            found,
            RGBColor(200, 0, 160),
        )
        .with_mark(Mark::Dots)
        .with_width(5),
    );
    map_plot(&out_dir.join("map"), &fig)
}
