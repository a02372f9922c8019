//! The replay core: an IGC flight turned, fix by fix, into the autopilot's
//! [`NavState`] and [`AirData`], so that the project's own energy estimator and
//! thermal estimators run on it unchanged (the replay takes the place of the plant and
//! the sensor bridge).
//!
//! # One tick per fix
//! Each accepted fix in flight is one tick (`header.tick` = its index, `sim_time_ns` =
//! its time since the first fix in flight): fix intervals of 1–9 s are kept as they
//! are, never resampled. The estimators then see one measurement per fix; the particle
//! filters update at every measurement whose time has passed their next grid point
//! (`filter.update_hz` ≥ 1 Hz: every fix), propagating their particles over the real
//! interval. A gap longer than [`ReplayConfig::max_gap_s`] restarts the differences:
//! the first fix after it gives no tick (counted as `gaps`).
//!
//! # What each tick carries (all from fix k and k − 1: causal)
//! - **Position**: north/east in the local tangent plane of the first fix in flight
//!   ([`crate::frame`]); height = **pressure altitude** above that fix's (the logger's
//!   pressure sensor is what its TE vario uses, and is smoother than GNSS altitude at
//!   1–8 s; GNSS altitude only when the file's pressure altitude never changes, i.e. no
//!   sensor). Heights are above take-off, the closest the log has to above ground.
//! - **Ground velocity**: the chord `(p_k − p_{k−1}) / Δt`; vertical: `Δh / Δt`.
//! - **Airspeed** `Va`: the `TAS` extension; without it, `|v_ground − wind|` with the
//!   wind from the circling drift (the mean ground velocity over the last full turn,
//!   which cancels the circle; zero before the first turn).
//! - **Heading and bank**: heading ψ of the air velocity `v_ground − wind`; turn rate
//!   `ω = Δψ / Δt`; bank of the coordinated turn `φ = atan(Va ω / g)`, at most 60°.
//! - **Total-energy climb**: the `VAT` extension; without it `Δh/Δt + Δ(Va²)/(2 g Δt)`.
//! - **Netto** `= TE climb + sink(Va, φ)` ([`crate::polar`]), then taken from
//!   [`ReplayConfig::vario_lag_s`] later (default [`DEFAULT_VARIO_LAG_S`]): the netto
//!   the vario reports a moment after the glider flew through it.
//!
//! The energy estimator computes `Ėa = m (Va dVa/dt − g ż) − P + Va D`; the air data
//! are set so that it yields `m g · netto` exactly: `P = 0`, `α = 0`, pitch 0, the
//! accelerometer reading `dVa/dt = g (TE − ḣ) / Va` (the kinetic part of the TE climb)
//! and the drag `D = m g sink / Va` (the polar's drag in a steady glide). `m` is the
//! scenario's `aircraft.mass_kg`, not the glider's: the filters' noise is tuned in
//! watts for that mass, and netto (m/s) is what the log measures.
//!
//! Fixes before take-off and after landing (ground speed < [`FLYING_SPEED_MPS`] at the
//! ends of the flight) and with the engine running (`ENL` ≥ [`ENGINE_NOISE_ON`]) give
//! no tick.

use serde::Serialize;
use updraft_interfaces::{AirData, Header, NavState, physics::G_MPS2};

use crate::frame::LocalFrame;
use crate::igc::{Fix, Flight};
use crate::polar::{MAX_BANK_RAD, Polar};

/// Below this ground speed (m/s) at the start or end of the log the glider is on the
/// ground.
pub const FLYING_SPEED_MPS: f64 = 10.0;
/// An engine noise level (`ENL`, 0..999) from which the engine is taken as running.
pub const ENGINE_NOISE_ON: f64 = 500.0;
/// A full turn for the wind must take at most this long, s.
pub const MAX_TURN_S: f64 = 45.0;
/// The vario's lag behind the position unless told otherwise, s: a logger's
/// total-energy vario, damped, reads the air of about a second before. On the three
/// flights of the tests 1 s lowers RAPF's predictive median on each, 2 s no longer on
/// all (docs/RESULTS.md, "The vario's lag on the real flights").
pub const DEFAULT_VARIO_LAG_S: f64 = 1.0;

/// Which altitude the replay uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum AltitudeSource {
    /// Pressure altitude, unless it never changes (then GNSS).
    #[default]
    Auto,
    Pressure,
    Gnss,
}

/// How a flight is replayed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReplayConfig {
    /// The sink polar.
    pub polar: Polar,
    /// The altitude source.
    pub altitude: AltitudeSource,
    /// Mass the energy rate is expressed for, kg (the scenario's `aircraft.mass_kg`).
    pub energy_mass_kg: f64,
    /// A longer interval between fixes is a gap, s. Default 30.
    pub max_gap_s: f64,
    /// Use the `TAS` extension when present. Default true.
    pub use_tas: bool,
    /// Use the `VAT` extension when present. Default true.
    pub use_vario: bool,
    /// The vario's lag behind the position, s: each fix's netto is taken from the
    /// reading this much later (interpolated between fixes), the air at the fix's
    /// position as a low-passing vario reports it. Default [`DEFAULT_VARIO_LAG_S`].
    pub vario_lag_s: f64,
}

impl ReplayConfig {
    /// The defaults with `polar` and the energy mass.
    pub fn new(polar: Polar, energy_mass_kg: f64) -> Self {
        Self {
            polar,
            altitude: AltitudeSource::Auto,
            energy_mass_kg,
            max_gap_s: 30.0,
            use_tas: true,
            use_vario: true,
            vario_lag_s: DEFAULT_VARIO_LAG_S,
        }
    }
}

/// One tick of a replayed flight.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ReplayTick {
    pub nav: NavState,
    pub air: AirData,
    /// UTC seconds of the flight's first day (past 86 400 after midnight).
    pub utc_s: f64,
    pub lat_deg: f64,
    pub lon_deg: f64,
    /// Total-energy climb used, m/s.
    pub te_climb_mps: f64,
    /// Polar sink at the tick's airspeed and bank, m/s.
    pub sink_mps: f64,
    /// `te_climb_mps + sink_mps`, m/s.
    pub netto_mps: f64,
    /// Wind used for the air velocity, north/east m/s.
    pub wind_ne_mps: [f64; 2],
}

/// What the replay did with the fixes.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct ReplayCounts {
    /// Fixes of the parsed flight.
    pub fixes: u64,
    /// Ticks produced.
    pub ticks: u64,
    /// Fixes before take-off or after landing.
    pub on_ground: u64,
    /// Fixes with the engine running.
    pub engine_running: u64,
    /// Fixes after a gap (no differences).
    pub gaps: u64,
    /// The first fix in flight (no differences yet).
    pub first: u64,
}

/// A replayed flight: its frame, its ticks and its counts.
#[derive(Debug, Clone, PartialEq)]
pub struct Replay {
    pub frame: LocalFrame,
    /// UTC seconds of day of sim time 0.
    pub utc_start_s: f64,
    /// Altitude of sim height 0, m (of the source used).
    pub altitude_origin_m: f64,
    pub altitude: AltitudeSource,
    pub ticks: Vec<ReplayTick>,
    pub counts: ReplayCounts,
    /// Whether TAS and VAT came from the file.
    pub used_tas: bool,
    pub used_vario: bool,
}

fn wrap_pi(a: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    let r = (a + std::f64::consts::PI).rem_euclid(two_pi) - std::f64::consts::PI;
    if r.is_finite() { r } else { 0.0 }
}

/// The first and last fix in flight: the outermost fixes whose chord to their
/// neighbour is at least [`FLYING_SPEED_MPS`].
fn flight_window(fixes: &[Fix], frame: &LocalFrame) -> Option<(usize, usize)> {
    let fast = |i: usize| {
        let (a, b) = (&fixes[i - 1], &fixes[i]);
        let pa = frame.to_north_east(a.lat_deg, a.lon_deg);
        let pb = frame.to_north_east(b.lat_deg, b.lon_deg);
        let d = (pb[0] - pa[0]).hypot(pb[1] - pa[1]);
        d / (b.time_s - a.time_s) >= FLYING_SPEED_MPS
    };
    let first = (1..fixes.len()).find(|&i| fast(i))?;
    let last = (1..fixes.len()).rev().find(|&i| fast(i))?;
    Some((first - 1, last))
}

/// The previous fix used: time, position, height, airspeed, heading.
type Prev = (f64, [f64; 2], f64, Option<f64>, Option<f64>);

/// Finds, online, the mean ground velocity over the last full turn, taken while the
/// glider is still turning that way at ≥ 5 °/s and the turn took ≤ [`MAX_TURN_S`]; the
/// last one found is kept through straight flight.
#[derive(Debug, Default)]
struct WindFinder {
    /// (time, north, east, cumulative ground-track heading) of recent chords.
    recent: std::collections::VecDeque<(f64, f64, f64, f64)>,
    cum: f64,
    /// Track heading (rad) and time of the last chord.
    last_track: Option<(f64, f64)>,
    wind: [f64; 2],
}

impl WindFinder {
    fn reset(&mut self) {
        self.recent.clear();
        self.last_track = None;
    }

    /// A chord ending at `t`, `p` with ground velocity `v`; returns the wind.
    fn push(&mut self, t: f64, p: [f64; 2], v: [f64; 2]) -> [f64; 2] {
        let track = v[1].atan2(v[0]);
        let mut turn = 0.0;
        if let Some((last, t_last)) = self.last_track {
            turn = wrap_pi(track - last);
            self.cum += turn;
            turn /= (t - t_last).max(1e-3);
        }
        self.last_track = Some((track, t));
        self.recent.push_back((t, p[0], p[1], self.cum));
        while self
            .recent
            .front()
            .is_some_and(|f| t - f.0 > MAX_TURN_S + 30.0)
        {
            self.recent.pop_front();
        }
        // The latest earlier chord a full turn back.
        let tau = std::f64::consts::TAU;
        let n = self.recent.len();
        for j in (0..n.saturating_sub(1)).rev() {
            let (tj, nj, ej, cj) = self.recent[j];
            if (self.cum - cj).abs() >= tau {
                // Only while still turning that way: a turn a while back, followed by
                // straight flight, is not the air's motion now.
                let sense = (self.cum - cj).signum();
                if (turn * sense).to_degrees() < crate::circling::MIN_TURN_RATE_DEG_S {
                    break;
                }
                let (tk, nk, ek, ck) = self.recent[j + 1];
                // Interpolate the start of the turn between chords j and j + 1.
                let target = self.cum - tau * (self.cum - cj).signum();
                let f = if ck != cj {
                    ((target - cj) / (ck - cj)).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                let ts = tj + f * (tk - tj);
                let (ns, es) = (nj + f * (nk - nj), ej + f * (ek - ej));
                let dt = t - ts;
                if dt > 0.0 && dt <= MAX_TURN_S {
                    self.wind = [(p[0] - ns) / dt, (p[1] - es) / dt];
                }
                break;
            }
        }
        self.wind
    }
}

/// Takes each tick's netto from `lag_s` later, interpolated linearly between the
/// ticks around that time (no further than a gap of `max_gap_s`; the last ticks, with
/// nothing that late, keep their own), and sets the total-energy climb and the
/// accelerometer reading to match.
fn shift_netto(ticks: &mut [ReplayTick], lag_s: f64, max_gap_s: f64) {
    let netto: Vec<(f64, f64)> = ticks.iter().map(|t| (t.utc_s, t.netto_mps)).collect();
    let mut j = 0;
    for t in ticks.iter_mut() {
        let target = t.utc_s + lag_s;
        while j + 1 < netto.len() && netto[j + 1].0 <= target {
            j += 1;
        }
        let Some(&(t1, n1)) = netto.get(j + 1) else {
            continue;
        };
        let (t0, n0) = netto[j];
        if t1 - t0 > max_gap_s || t0 + 1e-9 < t.utc_s - max_gap_s {
            continue;
        }
        let f = ((target - t0) / (t1 - t0)).clamp(0.0, 1.0);
        let shifted = n0 + f * (n1 - n0);
        let climb = -t.nav.velocity_ned_mps[2];
        let te = shifted - t.sink_mps;
        t.netto_mps = shifted;
        t.te_climb_mps = te;
        t.air.body_x_accel_mps2 = G_MPS2 * (te - climb) / t.air.airspeed_mps.max(1e-3);
    }
}

impl Replay {
    /// Replays `flight` with `config`. `None` if the flight never flies (no chord at
    /// [`FLYING_SPEED_MPS`]).
    pub fn new(flight: &Flight, config: &ReplayConfig) -> Option<Self> {
        let fixes = &flight.fixes;
        let f0 = fixes.first()?;
        let rough = LocalFrame::new(f0.lat_deg, f0.lon_deg, f0.gnss_alt_m);
        let (first, last) = flight_window(fixes, &rough)?;
        let o = &fixes[first];
        let frame = LocalFrame::new(o.lat_deg, o.lon_deg, o.gnss_alt_m);
        let pressure_moves = fixes
            .iter()
            .any(|f| f.pressure_alt_m != fixes[0].pressure_alt_m);
        let altitude = match config.altitude {
            AltitudeSource::Auto if pressure_moves => AltitudeSource::Pressure,
            AltitudeSource::Auto => AltitudeSource::Gnss,
            a => a,
        };
        let alt = |f: &Fix| match altitude {
            AltitudeSource::Gnss => f.gnss_alt_m,
            _ => f.pressure_alt_m,
        };
        let used_tas = config.use_tas && flight.has_extension("TAS");
        let used_vario = config.use_vario && flight.has_extension("VAT");
        let mut counts = ReplayCounts {
            fixes: fixes.len() as u64,
            on_ground: (first + fixes.len() - 1 - last) as u64,
            ..ReplayCounts::default()
        };
        let h0 = alt(o);
        let m = config.energy_mass_kg;
        let mut ticks = Vec::with_capacity(last + 1 - first);
        let mut wind = WindFinder::default();
        // The previous fix used: (time, position, height, airspeed, heading).
        let mut prev: Option<Prev> = None;
        for f in &fixes[first..=last] {
            if f.engine_noise.is_some_and(|e| e >= ENGINE_NOISE_ON) {
                counts.engine_running += 1;
                prev = None;
                wind.reset();
                continue;
            }
            let p = frame.to_north_east(f.lat_deg, f.lon_deg);
            let h = alt(f) - h0;
            let tas = f.tas_mps.filter(|v| used_tas && *v > 0.0 && v.is_finite());
            let Some((t1, p1, h1, va1, psi1)) = prev else {
                if ticks.is_empty() {
                    counts.first += 1;
                } else {
                    counts.gaps += 1;
                }
                prev = Some((f.time_s, p, h, tas, None));
                continue;
            };
            let dt = f.time_s - t1;
            if dt > config.max_gap_s {
                counts.gaps += 1;
                wind.reset();
                prev = Some((f.time_s, p, h, tas, None));
                continue;
            }
            let v = [(p[0] - p1[0]) / dt, (p[1] - p1[1]) / dt];
            let climb = (h - h1) / dt;
            let w = wind.push(f.time_s, p, v);
            let air_v = [v[0] - w[0], v[1] - w[1]];
            let va = tas.unwrap_or_else(|| air_v[0].hypot(air_v[1]));
            let psi = air_v[1].atan2(air_v[0]);
            let omega = psi1.map_or(0.0, |p1| wrap_pi(psi - p1) / dt);
            let bank = (va * omega / G_MPS2)
                .atan()
                .clamp(-MAX_BANK_RAD, MAX_BANK_RAD);
            let te = match f.te_vario_mps.filter(|_| used_vario) {
                Some(te) => te,
                None => {
                    let va_prev = va1.unwrap_or(va);
                    climb + (va * va - va_prev * va_prev) / (2.0 * G_MPS2 * dt)
                }
            };
            let sink = config.polar.sink_mps(va, bank);
            let sim_time_ns = ((f.time_s - o.time_s) * 1e9).round().max(0.0) as u64;
            let k = ticks.len() as u64;
            let header = Header {
                sim_time_ns,
                tick: k,
                seq: k,
            };
            let va_safe = va.max(1e-3);
            let nav = NavState {
                header,
                position_ned_m: [p[0], p[1], -h],
                velocity_ned_mps: [v[0], v[1], -climb],
                euler_rad: [bank, 0.0, psi.rem_euclid(std::f64::consts::TAU)],
                body_rates_radps: [0.0, 0.0, omega],
            };
            let air = AirData {
                header,
                airspeed_mps: va,
                alpha_rad: 0.0,
                body_x_accel_mps2: G_MPS2 * (te - climb) / va_safe,
                power_w: 0.0,
                drag_n: m * G_MPS2 * sink / va_safe,
            };
            ticks.push(ReplayTick {
                nav,
                air,
                utc_s: f.time_s,
                lat_deg: f.lat_deg,
                lon_deg: f.lon_deg,
                te_climb_mps: te,
                sink_mps: sink,
                netto_mps: te + sink,
                wind_ne_mps: w,
            });
            prev = Some((f.time_s, p, h, Some(va), Some(psi)));
        }
        if config.vario_lag_s > 0.0 && config.vario_lag_s.is_finite() {
            shift_netto(&mut ticks, config.vario_lag_s, config.max_gap_s);
        }
        counts.ticks = ticks.len() as u64;
        Some(Self {
            frame,
            utc_start_s: o.time_s,
            altitude_origin_m: h0,
            altitude,
            ticks,
            counts,
            used_tas,
            used_vario,
        })
    }

    /// The netto's noise per fix, m/s: the robust scatter of fix-to-fix differences
    /// (1.4826 × their median absolute value / √2, over intervals ≤ 10 s), which the
    /// air's own change between fixes only adds to. `None` with fewer than 10.
    pub fn netto_noise_mps(&self) -> Option<f64> {
        let d: Vec<f64> = self
            .ticks
            .windows(2)
            .filter(|w| w[1].utc_s - w[0].utc_s <= 10.0)
            .map(|w| (w[1].netto_mps - w[0].netto_mps).abs())
            .collect();
        if d.len() < 10 {
            return None;
        }
        updraft_interfaces::stats::median(&d).map(|m| 1.4826 * m / std::f64::consts::SQRT_2)
    }

    /// Duration from the first to the last tick, s.
    pub fn duration_s(&self) -> f64 {
        self.ticks
            .last()
            .map_or(0.0, |t| t.nav.header.sim_time_ns as f64 * 1e-9)
    }
}
