//! The flight log's own figures: the map (the paper's Fig. 6) and the time series (its
//! Fig. 7), built from a [`FlightLog`]. A log without truth (a real flight) gets the
//! same figures without the truth curves and the error panel, and says so.

use std::path::{Path, PathBuf};

use plotters::style::RGBColor;
use updraft_interfaces::{
    EnergyRate, GuidanceCommand, NavState, PlantTruth, ThermalEstimate, ThermalTruth, soar_state,
};

use super::{
    ESTIMATE, MEASURED, MapPlot, Mark, Panel, PlotError, Series, TRUTH, VMarker, map_plot,
    stacked_plot,
};
use crate::reader::FlightLog;
use crate::record::ParticleCloud;

use updraft_models::G_MPS2;
/// Particle-cloud snapshots drawn on the map.
const MAP_SNAPSHOTS: usize = 5;

pub use updraft_interfaces::scoring::{localization_error_m, scored_thermal, truth_at};

/// The thermal the aircraft is in: the truth's `nearest_thermal` (index checked).
pub fn target_thermal(t: &PlantTruth) -> Option<&ThermalTruth> {
    let n = (t.thermal_count as usize).min(t.thermals.len());
    if n == 0 {
        return None;
    }
    t.thermals.get((t.nearest_thermal as usize).min(n - 1))
}

/// Messages of a topic kept for the figures (evenly decimated beyond: a 600 s flight
/// at 50 Hz is kept whole, and memory stays bounded however long the flight).
pub const MAX_POINTS: usize = 32_768;
/// Particle clouds kept for the map's snapshots.
pub const MAX_CLOUDS: usize = 256;

/// What the figures are drawn from.
#[derive(Debug, Clone, Default)]
pub struct FlightData {
    pub title: String,
    pub steady_state_start_s: Option<f64>,
    pub truths: Vec<PlantTruth>,
    pub navs: Vec<NavState>,
    pub energies: Vec<EnergyRate>,
    pub estimates: Vec<ThermalEstimate>,
    pub clouds: Vec<ParticleCloud>,
    pub commands: Vec<GuidanceCommand>,
}

impl FlightData {
    /// Everything the figures need from the log, at most [`MAX_POINTS`] messages of a
    /// topic (messages that do not decode are skipped; the reader's warnings say why).
    pub fn from_log(log: &FlightLog) -> Self {
        let scenario = log.scenario().ok();
        let title = match &scenario {
            Some(s) => format!(
                "{} — {} {} particles, seed {}",
                s.name,
                s.filter.kind.name().to_uppercase(),
                s.filter.particles,
                s.seed
            ),
            None => "flight log".to_string(),
        };
        Self {
            title,
            steady_state_start_s: scenario.map(|s| s.steady_state_start_s),
            truths: log.read_decimated::<PlantTruth>(MAX_POINTS),
            navs: log.read_decimated::<NavState>(MAX_POINTS),
            energies: log.read_decimated::<EnergyRate>(MAX_POINTS),
            estimates: log.read_decimated::<ThermalEstimate>(MAX_POINTS),
            clouds: log.read_decimated::<ParticleCloud>(MAX_CLOUDS),
            commands: log.read_decimated::<GuidanceCommand>(MAX_POINTS),
        }
    }

    pub fn has_truth(&self) -> bool {
        !self.truths.is_empty()
    }

    /// Whether guidance flew the soaring state machine (its commands carry a state).
    pub fn has_soar_states(&self) -> bool {
        self.commands.iter().any(|c| c.state != soar_state::NONE)
    }
}

/// The soaring states drawn, with their colours.
const SOAR_STATES: [(u32, RGBColor); 5] = [
    (soar_state::SEARCH, RGBColor(86, 180, 233)),
    (soar_state::DETECT, RGBColor(240, 228, 66)),
    (soar_state::IDENTIFY, RGBColor(230, 159, 0)),
    (soar_state::CENTRE, RGBColor(0, 158, 115)),
    (soar_state::LEAVE, RGBColor(204, 121, 167)),
];

/// Track points (east, north) per soaring state, one every half second.
fn track_by_state(d: &FlightData) -> Vec<(u32, Vec<(f64, f64)>)> {
    SOAR_STATES
        .iter()
        .map(|&(st, _)| {
            let pts = d
                .commands
                .iter()
                .filter(|c| c.state == st && c.header.tick % 25 == 0)
                .filter_map(|c| {
                    if d.has_truth() {
                        truth_at(&d.truths, c.header.sim_time_ns)
                            .map(|t| (t.position_ned_m[1], t.position_ned_m[0]))
                    } else {
                        let i = d
                            .navs
                            .partition_point(|n| n.header.sim_time_ns <= c.header.sim_time_ns);
                        i.checked_sub(1)
                            .map(|i| (d.navs[i].position_ned_m[1], d.navs[i].position_ned_m[0]))
                    }
                })
                .collect();
            (st, pts)
        })
        .collect()
}

fn t_s(ns: u64) -> f64 {
    ns as f64 * 1e-9
}

/// Light orange to dark purple, `f` in 0..1 (earlier snapshots lighter).
fn snapshot_color(f: f64) -> RGBColor {
    let f = f.clamp(0.0, 1.0);
    let lerp = |a: f64, b: f64| (a + (b - a) * f).round() as u8;
    RGBColor(lerp(250.0, 90.0), lerp(180.0, 20.0), lerp(60.0, 130.0))
}

/// The map: aircraft track, true and estimated centre tracks, particle-cloud snapshots,
/// the final true and estimated r2 circles.
pub fn map_figure(d: &FlightData) -> MapPlot {
    let mut series = Vec::new();
    let track: Vec<(f64, f64)> = if d.has_truth() {
        d.truths
            .iter()
            .map(|t| (t.position_ned_m[1], t.position_ned_m[0]))
            .collect()
    } else {
        d.navs
            .iter()
            .map(|n| (n.position_ned_m[1], n.position_ned_m[0]))
            .collect()
    };
    // Particle clouds first, so the tracks are drawn over them.
    let n = d.clouds.len();
    let picks: Vec<usize> = if n <= MAP_SNAPSHOTS {
        (0..n).collect()
    } else {
        (0..MAP_SNAPSHOTS)
            .map(|k| k * (n - 1) / (MAP_SNAPSHOTS - 1))
            .collect()
    };
    for (k, &i) in picks.iter().enumerate() {
        let c = &d.clouds[i];
        let f = if picks.len() > 1 {
            k as f64 / (picks.len() - 1) as f64
        } else {
            1.0
        };
        series.push(
            Series::line(
                format!("particles at t = {:.0} s", c.header.sim_time_s()),
                c.particles.iter().map(|p| (p.y_m, p.x_m)).collect(),
                snapshot_color(f),
            )
            .with_mark(Mark::Dots)
            .with_width(2),
        );
    }
    series.push(
        Series::line(
            if d.has_truth() {
                "aircraft track"
            } else {
                "aircraft track (nav)"
            },
            track.clone(),
            RGBColor(120, 120, 120),
        )
        .with_width(2),
    );
    if d.has_soar_states() {
        for ((st, pts), (_, color)) in track_by_state(d).into_iter().zip(SOAR_STATES) {
            if !pts.is_empty() {
                series.push(
                    Series::line(soar_state::name(st), pts, color)
                        .with_mark(Mark::Dots)
                        .with_width(3),
                );
            }
        }
    }
    series.push(
        Series::line(
            "estimated centre",
            d.estimates
                .iter()
                .map(|e| (e.state_mean[1], e.state_mean[0]))
                .collect(),
            ESTIMATE,
        )
        .with_width(2),
    );
    if d.has_truth() {
        let count = d
            .truths
            .iter()
            .map(|t| t.thermal_count as usize)
            .max()
            .unwrap_or(0);
        for k in 0..count.min(updraft_interfaces::MAX_THERMALS) {
            let pts: Vec<(f64, f64)> = d
                .truths
                .iter()
                .filter(|t| (t.thermal_count as usize) > k)
                .map(|t| (t.thermals[k].y_m, t.thermals[k].x_m))
                .collect();
            let name = if count > 1 {
                format!("true centre, thermal {k}")
            } else {
                "true centre".to_string()
            };
            series.push(Series::line(name, pts, TRUTH).with_width(3));
        }
    }
    if let (Some(first), Some(last)) = (track.first(), track.last()) {
        series.push(
            Series::line("aircraft start", vec![*first], RGBColor(0, 0, 0))
                .with_mark(Mark::Dots)
                .with_width(7),
        );
        series.push(
            Series::line("aircraft end", vec![*last], RGBColor(0, 158, 115))
                .with_mark(Mark::Dots)
                .with_width(7),
        );
    }
    let mut circles = Vec::new();
    if let Some(th) = d.truths.last().and_then(target_thermal) {
        circles.push((
            th.y_m,
            th.x_m,
            th.r2_m,
            format!("true r2 = {:.0} m (end)", th.r2_m),
            TRUTH,
        ));
    }
    if let Some(e) = d.estimates.last() {
        circles.push((
            e.state_mean[1],
            e.state_mean[0],
            e.r2_m,
            format!("estimated r2 = {:.0} m (end)", e.r2_m),
            ESTIMATE,
        ));
    }
    // Frame the tracks, the circles and the last particle cloud: the first clouds are
    // spread over the whole generation disc and would shrink the thermal to a dot.
    let mut e_vals: Vec<f64> = Vec::new();
    let mut n_vals: Vec<f64> = Vec::new();
    for s in series
        .iter()
        .filter(|s| s.mark != Mark::Dots || s.name.starts_with("aircraft"))
    {
        e_vals.extend(s.points.iter().map(|p| p.0));
        n_vals.extend(s.points.iter().map(|p| p.1));
    }
    if let Some(c) = d.clouds.last() {
        e_vals.extend(c.particles.iter().map(|p| p.y_m));
        n_vals.extend(c.particles.iter().map(|p| p.x_m));
    }
    for c in &circles {
        e_vals.extend([c.0 - c.2, c.0 + c.2]);
        n_vals.extend([c.1 - c.2, c.1 + c.2]);
    }
    let (e0, e1) = super::padded_range(e_vals.into_iter(), 0.12);
    let (n0, n1) = super::padded_range(n_vals.into_iter(), 0.12);
    MapPlot {
        title: format!("Map: {}", d.title),
        series,
        circles,
        focus: Some((e0, e1, n0, n1)),
        size_px: (1300, 1200),
    }
}

/// The time-series panels: localization error, Ėa measured vs predicted, r2, zi, w*,
/// strength, trust (estimate against truth where the log has it).
pub fn timeseries_panels(d: &FlightData) -> Vec<Panel> {
    let truth = d.has_truth();
    let est_t = |f: fn(&ThermalEstimate) -> f64| -> Vec<(f64, f64)> {
        d.estimates
            .iter()
            .map(|e| (t_s(e.header.sim_time_ns), f(e)))
            .collect()
    };
    let truth_t = |f: fn(&ThermalTruth, &PlantTruth) -> f64| -> Vec<(f64, f64)> {
        d.truths
            .iter()
            .filter_map(|t| target_thermal(t).map(|th| (t_s(t.header.sim_time_ns), f(th, t))))
            .collect()
    };
    let pair = |label: &str, e: Vec<(f64, f64)>, t: Vec<(f64, f64)>| {
        let mut s = vec![Series::line("estimate", e, ESTIMATE)];
        if truth {
            s.insert(0, Series::line("truth", t, TRUTH).with_width(3));
        }
        Panel::new(label, s)
    };
    let mut panels = Vec::new();
    if truth {
        let err: Vec<(f64, f64)> = d
            .estimates
            .iter()
            .map(|e| {
                let t = truth_at(&d.truths, e.header.sim_time_ns);
                (
                    t_s(e.header.sim_time_ns),
                    t.and_then(|t| localization_error_m(e, t))
                        .unwrap_or(f64::NAN),
                )
            })
            .collect();
        let mut p = Panel::new(
            "localization error (m)",
            vec![Series::line(
                "|estimated − true centre|",
                err.clone(),
                ESTIMATE,
            )],
        );
        if let Some(start) = d.steady_state_start_s {
            let ss: Vec<f64> = err
                .iter()
                .filter(|(t, v)| *t >= start && v.is_finite())
                .map(|p| p.1)
                .collect();
            if !ss.is_empty() {
                let mean = ss.iter().sum::<f64>() / ss.len() as f64;
                p.note = Some(format!("steady state (t ≥ {start:.0} s): mean {mean:.1} m"));
            }
        }
        let hi = err
            .iter()
            .map(|p| p.1)
            .filter(|v| v.is_finite())
            .fold(0.0, f64::max);
        p.y_range = Some((0.0, (hi * 1.08).max(1.0)));
        panels.push(p);
    }
    let mut ea = Vec::new();
    if !d.energies.is_empty() {
        ea.push(
            Series::line(
                "Ėa measured (energy/rate)",
                d.energies
                    .iter()
                    .map(|e| (t_s(e.header.sim_time_ns), e.energy_rate_w))
                    .collect(),
                MEASURED,
            )
            .with_width(1),
        );
    }
    ea.push(Series::line(
        "Ėa predicted by the filter",
        est_t(|e| e.predicted_energy_rate_w),
        ESTIMATE,
    ));
    if truth {
        ea.push(
            Series::line(
                "Ėa ideal (truth)",
                d.truths
                    .iter()
                    .map(|t| (t_s(t.header.sim_time_ns), t.expected_energy_rate_w))
                    .collect(),
                TRUTH,
            )
            .with_mark(Mark::Dashed),
        );
    }
    panels.push(Panel::new("air-mass energy rate Ėa (W)", ea));
    panels.push(pair(
        "outer radius r2 (m)",
        est_t(|e| e.r2_m),
        truth_t(|th, _| th.r2_m),
    ));
    panels.push(pair(
        "mixing layer zi (m)",
        est_t(|e| e.state_mean[4]),
        truth_t(|th, _| th.zi_m),
    ));
    panels.push(pair(
        "convective velocity w* (m/s)",
        est_t(|e| e.state_mean[5]),
        truth_t(|th, _| th.wstar_mps),
    ));
    panels.push(pair(
        "strength m·g·wc (W)",
        est_t(|e| e.strength_w),
        truth_t(|th, t| t.mass_kg * G_MPS2 * th.wc_mps),
    ));
    let mut trust = Panel::new(
        "trust (0–1)",
        vec![
            Series::line("trust", est_t(|e| e.trust), ESTIMATE),
            Series::line(
                "locked",
                est_t(|e| if e.locked { 1.0 } else { 0.0 }),
                RGBColor(0, 158, 115),
            )
            .with_mark(Mark::Dashed)
            .with_width(1),
        ],
    );
    trust.y_range = Some((-0.05, 1.05));
    panels.push(trust);
    if d.has_soar_states() {
        let height: Vec<(f64, f64)> = if truth {
            d.truths
                .iter()
                .map(|t| (t_s(t.header.sim_time_ns), -t.position_ned_m[2]))
                .collect()
        } else {
            d.navs
                .iter()
                .map(|n| (t_s(n.header.sim_time_ns), -n.position_ned_m[2]))
                .collect()
        };
        panels.push(Panel::new(
            "height (m)",
            vec![Series::line("aircraft", height, RGBColor(120, 120, 120))],
        ));
        let mut states = Panel::new(
            "soaring state (1 search, 2 detect, 3 identify, 4 centre, 5 leave)",
            vec![Series::line(
                "state",
                d.commands
                    .iter()
                    .map(|c| (t_s(c.header.sim_time_ns), f64::from(c.state)))
                    .collect(),
                ESTIMATE,
            )],
        );
        states.y_range = Some((0.5, 5.5));
        panels.push(states);
    }
    if let (false, Some(p)) = (truth, panels.first_mut()) {
        p.note = Some("no truth in this log (real flight): estimates only".to_string());
    }
    panels
}

/// The figures of a flight log written into `out_dir`: `map.{png,svg}` and
/// `timeseries.{png,svg}`. Returns the files written.
pub fn flight_plots(log: &FlightLog, out_dir: &Path) -> Result<Vec<PathBuf>, PlotError> {
    let d = FlightData::from_log(log);
    flight_plots_from(&d, out_dir)
}

/// As [`flight_plots`], from data already extracted.
pub fn flight_plots_from(d: &FlightData, out_dir: &Path) -> Result<Vec<PathBuf>, PlotError> {
    let mut files = map_plot(&out_dir.join("map"), &map_figure(d))?;
    let markers: Vec<VMarker> = d
        .steady_state_start_s
        .map(|s| VMarker {
            x: s,
            label: "steady state →".into(),
        })
        .into_iter()
        .collect();
    files.extend(stacked_plot(
        &out_dir.join("timeseries"),
        &format!("Time series: {}", d.title),
        "sim time (s)",
        &timeseries_panels(d),
        &markers,
        1500,
    )?);
    Ok(files)
}

#[cfg(test)]
mod tests {
    use super::*;

    // `truth_at` and `localization_error_m` are tested where they live
    // (`updraft_interfaces::scoring`).
    #[test]
    fn target_thermal_checks_the_nearest_index() {
        let mut t = PlantTruth {
            thermal_count: 1,
            ..Default::default()
        };
        t.thermals[0].x_m = 300.0;
        t.nearest_thermal = 7; // corrupt index: clamped
        assert_eq!(target_thermal(&t).unwrap().x_m, 300.0);
        t.thermal_count = 0;
        assert!(target_thermal(&t).is_none());
    }
}
