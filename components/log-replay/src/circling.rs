//! The reference from the flight itself: circling phases and the centre of each of
//! their turns.
//!
//! **Circling**: consecutive chords (fix to fix) turning the same way at
//! ≥ [`MIN_TURN_RATE_DEG_S`] (the ground track's heading change over the time between
//! the chords' midpoints), at most [`MAX_FIX_GAP_S`] apart, one weaker chord tolerated
//! inside a phase; kept if the heading turns through at least [`MIN_TURNS`] full turns.
//! **Turns**: turn j spans the times at which the cumulative track heading, counted
//! from the phase's first chord, passes `j · 360°` (interpolated between chord
//! midpoints). The ground track's heading returns to a value once per turn through
//! the air (wind below airspeed), so a turn so found is exactly one circle of the air
//! mass. **Turn centre**: the time mean of the piecewise-linear track over exactly that
//! turn, which cancels the circle and leaves the centre at the turn's mid-time (the
//! drift moves it on linearly); its time is the turn's mid-time.

use serde::Serialize;

/// The least turn rate of a circling chord, °/s (a 40 s circle is 9 °/s; straight
/// flight with course corrections stays below 3 °/s).
pub const MIN_TURN_RATE_DEG_S: f64 = 5.0;
/// Fixes further apart end a phase, s.
pub const MAX_FIX_GAP_S: f64 = 20.0;
/// Full turns a circling phase needs.
pub const MIN_TURNS: usize = 2;

/// One point of the track: time (s), north and east (m), height (m).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TrackPoint {
    pub t_s: f64,
    pub north_m: f64,
    pub east_m: f64,
    pub h_m: f64,
}

/// One full turn.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Turn {
    pub start_s: f64,
    pub end_s: f64,
    /// Mid-time, the time of the centre, s.
    pub time_s: f64,
    /// Mean position over the turn, north/east m.
    pub centre_ne_m: [f64; 2],
}

/// A circling phase of ≥ [`MIN_TURNS`] full turns.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CirclingPhase {
    /// Start of the first turn, s.
    pub start_s: f64,
    /// End of the last full turn, s.
    pub end_s: f64,
    /// +1 right (clockwise), −1 left.
    pub direction: i8,
    pub turns: Vec<Turn>,
    /// Height gained over the phase divided by its duration, m/s.
    pub climb_mps: f64,
    /// Least-squares drift of the turn centres, north/east m/s.
    pub drift_ne_mps: [f64; 2],
}

impl CirclingPhase {
    /// Duration, s.
    pub fn duration_s(&self) -> f64 {
        self.end_s - self.start_s
    }
}

fn wrap_pi(a: f64) -> f64 {
    let r = (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
    if r.is_finite() { r } else { 0.0 }
}

/// Position and height on the piecewise-linear track at `t` (clamped to its ends).
pub fn at(track: &[TrackPoint], t: f64) -> Option<TrackPoint> {
    let i = track.partition_point(|p| p.t_s < t);
    if i == 0 {
        return track.first().copied();
    }
    if i >= track.len() {
        return track.last().copied();
    }
    let (a, b) = (track[i - 1], track[i]);
    let f = if b.t_s > a.t_s {
        (t - a.t_s) / (b.t_s - a.t_s)
    } else {
        0.0
    };
    Some(TrackPoint {
        t_s: t,
        north_m: a.north_m + f * (b.north_m - a.north_m),
        east_m: a.east_m + f * (b.east_m - a.east_m),
        h_m: a.h_m + f * (b.h_m - a.h_m),
    })
}

/// The time mean of the track's position over `[t0, t1]` (exact for the
/// piecewise-linear track).
pub fn mean_position(track: &[TrackPoint], t0: f64, t1: f64) -> Option<[f64; 2]> {
    if t1.partial_cmp(&t0) != Some(std::cmp::Ordering::Greater) {
        return None;
    }
    let mut knots = vec![at(track, t0)?];
    knots.extend(track.iter().filter(|p| p.t_s > t0 && p.t_s < t1).copied());
    knots.push(at(track, t1)?);
    let (mut n, mut e) = (0.0, 0.0);
    for w in knots.windows(2) {
        let dt = w[1].t_s - w[0].t_s;
        n += 0.5 * dt * (w[0].north_m + w[1].north_m);
        e += 0.5 * dt * (w[0].east_m + w[1].east_m);
    }
    Some([n / (t1 - t0), e / (t1 - t0)])
}

/// One chord's turn: mid-time of the chord and the heading change from the previous
/// chord (rad), or `None` where the track breaks.
struct Chord {
    mid_s: f64,
    dpsi: f64,
    rate: f64,
    joined: bool,
}

/// Every circling phase of `track` (points in time order).
pub fn circling_phases(track: &[TrackPoint]) -> Vec<CirclingPhase> {
    let mut chords: Vec<Chord> = Vec::with_capacity(track.len());
    let mut last: Option<(f64, f64)> = None; // (mid, heading) of the previous chord
    for w in track.windows(2) {
        let dt = w[1].t_s - w[0].t_s;
        let (dn, de) = (w[1].north_m - w[0].north_m, w[1].east_m - w[0].east_m);
        if dt.is_nan() || dt <= 0.0 || dt > MAX_FIX_GAP_S || (dn == 0.0 && de == 0.0) {
            last = None;
            continue;
        }
        let mid = 0.5 * (w[0].t_s + w[1].t_s);
        let psi = de.atan2(dn);
        match last {
            Some((m0, p0)) if mid - m0 <= MAX_FIX_GAP_S => {
                let dpsi = wrap_pi(psi - p0);
                chords.push(Chord {
                    mid_s: mid,
                    dpsi,
                    rate: dpsi.to_degrees() / (mid - m0),
                    joined: chords
                        .last()
                        .is_some_and(|c: &Chord| mid - c.mid_s <= MAX_FIX_GAP_S),
                });
            }
            _ => {}
        }
        last = Some((mid, psi));
    }
    let mut phases = Vec::new();
    let mut i = 0;
    while i < chords.len() {
        let dir = chords[i].rate.signum();
        if chords[i].rate.abs() < MIN_TURN_RATE_DEG_S {
            i += 1;
            continue;
        }
        // Extend while turning the same way (one weak chord tolerated).
        let mut j = i + 1;
        while j < chords.len() && chords[j].joined {
            let strong = chords[j].rate * dir >= MIN_TURN_RATE_DEG_S;
            let next_strong = chords
                .get(j + 1)
                .is_some_and(|c| c.joined && c.rate * dir >= MIN_TURN_RATE_DEG_S);
            if strong || (chords[j].rate * dir > 0.0 && next_strong) {
                j += 1;
            } else {
                break;
            }
        }
        if let Some(p) = phase(track, &chords[i..j], dir) {
            phases.push(p);
        }
        i = j;
    }
    phases
}

/// The phase of chords `c` (all turning `dir`), if it holds ≥ [`MIN_TURNS`] turns.
fn phase(track: &[TrackPoint], c: &[Chord], dir: f64) -> Option<CirclingPhase> {
    // Cumulative heading at each chord's midpoint, from the chord before the first.
    let t_first = c.first()?.mid_s - (c.first()?.dpsi / c.first()?.rate.to_radians()).abs();
    let mut times = vec![t_first];
    let mut cum = vec![0.0];
    for ch in c {
        times.push(ch.mid_s);
        cum.push(cum.last()? + ch.dpsi * dir);
    }
    let total = *cum.last()?;
    let n_turns = (total / std::f64::consts::TAU).floor() as usize;
    if n_turns < MIN_TURNS || !t_first.is_finite() {
        return None;
    }
    let time_at = |target: f64| -> f64 {
        let k = cum.partition_point(|&x| x < target).clamp(1, cum.len() - 1);
        let (a, b) = (cum[k - 1], cum[k]);
        let f = if b > a { (target - a) / (b - a) } else { 0.0 };
        times[k - 1] + f.clamp(0.0, 1.0) * (times[k] - times[k - 1])
    };
    let bounds: Vec<f64> = (0..=n_turns)
        .map(|j| time_at(j as f64 * std::f64::consts::TAU))
        .collect();
    let mut turns = Vec::with_capacity(n_turns);
    for w in bounds.windows(2) {
        turns.push(Turn {
            start_s: w[0],
            end_s: w[1],
            time_s: 0.5 * (w[0] + w[1]),
            centre_ne_m: mean_position(track, w[0], w[1])?,
        });
    }
    let (start_s, end_s) = (bounds[0], *bounds.last()?);
    let climb = (at(track, end_s)?.h_m - at(track, start_s)?.h_m) / (end_s - start_s);
    Some(CirclingPhase {
        start_s,
        end_s,
        direction: if dir > 0.0 { 1 } else { -1 },
        drift_ne_mps: drift(&turns),
        turns,
        climb_mps: climb,
    })
}

/// Least-squares velocity of the turn centres, m/s.
fn drift(turns: &[Turn]) -> [f64; 2] {
    let n = turns.len() as f64;
    let tm = turns.iter().map(|t| t.time_s).sum::<f64>() / n;
    let nm = turns.iter().map(|t| t.centre_ne_m[0]).sum::<f64>() / n;
    let em = turns.iter().map(|t| t.centre_ne_m[1]).sum::<f64>() / n;
    let stt: f64 = turns.iter().map(|t| (t.time_s - tm).powi(2)).sum();
    if stt.is_nan() || stt <= 0.0 {
        return [0.0, 0.0];
    }
    let sn: f64 = turns
        .iter()
        .map(|t| (t.time_s - tm) * (t.centre_ne_m[0] - nm))
        .sum();
    let se: f64 = turns
        .iter()
        .map(|t| (t.time_s - tm) * (t.centre_ne_m[1] - em))
        .sum();
    [sn / stt, se / stt]
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A straight leg, `turns` circles of radius r and period T drifting with the wind
    /// (the air circle plus wind), then straight again; fixes every `dt`.
    fn synthetic(turns: f64, dt: f64, wind: [f64; 2]) -> Vec<TrackPoint> {
        let (r, period) = (80.0, 25.3);
        let omega = std::f64::consts::TAU / period;
        let mut track = Vec::new();
        let mut t = 0.0;
        let t_in = 60.0;
        let t_out = t_in + turns * period;
        while t < t_out + 60.0 {
            let (n, e) = if t < t_in {
                (25.0 * (t - t_in), 0.0)
            } else if t <= t_out {
                let a = omega * (t - t_in);
                // Air circle entered heading north, turning right, centre to the east.
                (r * a.sin(), r * (1.0 - a.cos()))
            } else {
                let a = omega * (t_out - t_in);
                let (n0, e0) = (r * a.sin(), r * (1.0 - a.cos()));
                let (vn, ve) = (r * omega * a.cos(), r * omega * a.sin());
                (n0 + vn * (t - t_out), e0 + ve * (t - t_out))
            };
            track.push(TrackPoint {
                t_s: t,
                north_m: n + wind[0] * t,
                east_m: e + wind[1] * t,
                h_m: 500.0
                    + if t > t_in {
                        (t.min(t_out) - t_in) * 1.5
                    } else {
                        0.0
                    },
            });
            t += dt;
        }
        track
    }

    #[test]
    fn a_drifting_circle_gives_its_turns_centres_and_drift() {
        for dt in [1.0, 4.0, 8.0] {
            let wind = [2.0, -3.0];
            let track = synthetic(5.3, dt, wind);
            let phases = circling_phases(&track);
            assert_eq!(phases.len(), 1, "dt {dt}: {phases:?}");
            let p = &phases[0];
            assert_eq!(p.direction, 1);
            assert!(
                (4..=5).contains(&p.turns.len()),
                "dt {dt}: {}",
                p.turns.len()
            );
            for (j, turn) in p.turns.iter().enumerate() {
                // The true centre: (0, 80) carried by the wind to the turn's time.
                let c = [wind[0] * turn.time_s, 80.0 + wind[1] * turn.time_s];
                let d = (turn.centre_ne_m[0] - c[0]).hypot(turn.centre_ne_m[1] - c[1]);
                // The first turn starts off the straight entry (its start interpolated
                // over one chord); the others within 1.5 m even at 8 s fixes.
                let tol = if j == 0 { 8.0 } else { 1.5 };
                assert!(d < tol, "dt {dt}: centre off by {d:.1} m");
                assert!((turn.end_s - turn.start_s - 25.3).abs() < dt, "{turn:?}");
            }
            assert!(
                (p.drift_ne_mps[0] - wind[0]).abs() < 0.3,
                "{:?}",
                p.drift_ne_mps
            );
            assert!(
                (p.drift_ne_mps[1] - wind[1]).abs() < 0.3,
                "{:?}",
                p.drift_ne_mps
            );
            assert!((p.climb_mps - 1.5).abs() < 0.2, "{}", p.climb_mps);
        }
    }

    #[test]
    fn one_and_a_half_turns_is_no_phase_and_straight_flight_none() {
        assert!(circling_phases(&synthetic(1.6, 1.0, [0.0, 0.0])).is_empty());
        let straight: Vec<TrackPoint> = (0..300)
            .map(|i| TrackPoint {
                t_s: i as f64,
                north_m: 30.0 * i as f64,
                east_m: 0.0,
                h_m: 0.0,
            })
            .collect();
        assert!(circling_phases(&straight).is_empty());
        assert!(circling_phases(&[]).is_empty());
    }

    #[test]
    fn mean_position_of_a_line_is_its_middle() {
        let track = [
            TrackPoint {
                t_s: 0.0,
                north_m: 0.0,
                east_m: 0.0,
                h_m: 0.0,
            },
            TrackPoint {
                t_s: 10.0,
                north_m: 100.0,
                east_m: 50.0,
                h_m: 0.0,
            },
        ];
        let m = mean_position(&track, 2.0, 8.0).unwrap();
        assert!((m[0] - 50.0).abs() < 1e-9 && (m[1] - 25.0).abs() < 1e-9);
        assert!(mean_position(&track, 5.0, 5.0).is_none());
    }
}

/// Heading turned one way within [`ONLINE_WINDOW_S`] that starts circling, rad (half a
/// turn).
pub const ONLINE_START_RAD: f64 = std::f64::consts::PI;
/// Window of the online detector, s.
pub const ONLINE_WINDOW_S: f64 = 30.0;
/// Below [`MIN_TURN_RATE_DEG_S`] for this long ends circling, s.
pub const ONLINE_STOP_S: f64 = 10.0;

/// Circling detected as it happens (causal, from the track so far): what a glide
/// computer or a soaring controller knows when it decides to thermal. Circling starts
/// once the track has turned [`ONLINE_START_RAD`] one way within [`ONLINE_WINDOW_S`],
/// and stops after [`ONLINE_STOP_S`] below [`MIN_TURN_RATE_DEG_S`].
#[derive(Debug, Default, Clone)]
pub struct OnlineCircling {
    last: Option<TrackPoint>,
    last_track: Option<(f64, f64)>,
    /// (time, heading change) of recent chords.
    recent: std::collections::VecDeque<(f64, f64)>,
    circling: bool,
    slow_since: Option<f64>,
}

impl OnlineCircling {
    /// Whether circling is on.
    pub fn circling(&self) -> bool {
        self.circling
    }

    /// Takes the next track point; `true` when circling starts at it.
    pub fn push(&mut self, p: TrackPoint) -> bool {
        let Some(a) = self.last.replace(p) else {
            return false;
        };
        let dt = p.t_s - a.t_s;
        let (dn, de) = (p.north_m - a.north_m, p.east_m - a.east_m);
        if dt.is_nan() || dt <= 0.0 || dt > MAX_FIX_GAP_S || (dn == 0.0 && de == 0.0) {
            self.last_track = None;
            self.recent.clear();
            self.circling = false;
            return false;
        }
        let mid = 0.5 * (a.t_s + p.t_s);
        let psi = de.atan2(dn);
        let Some((m0, p0)) = self.last_track.replace((mid, psi)) else {
            return false;
        };
        let dpsi = wrap_pi(psi - p0);
        let rate = dpsi.to_degrees().abs() / (mid - m0).max(1e-3);
        self.recent.push_back((mid, dpsi));
        while self
            .recent
            .front()
            .is_some_and(|r| mid - r.0 > ONLINE_WINDOW_S)
        {
            self.recent.pop_front();
        }
        if self.circling {
            if rate < MIN_TURN_RATE_DEG_S {
                let since = *self.slow_since.get_or_insert(mid);
                if mid - since >= ONLINE_STOP_S {
                    self.circling = false;
                    self.recent.clear();
                }
            } else {
                self.slow_since = None;
            }
            return false;
        }
        let turned: f64 = self.recent.iter().map(|r| r.1).sum();
        if turned.abs() >= ONLINE_START_RAD {
            self.circling = true;
            self.slow_since = None;
            return true;
        }
        false
    }
}

#[cfg(test)]
mod online_tests {
    use super::*;

    #[test]
    fn online_circling_starts_after_half_a_turn_and_stops_on_straight_flight() {
        let (r, period) = (80.0, 25.0);
        let omega = std::f64::consts::TAU / period;
        let mut d = OnlineCircling::default();
        let mut starts = Vec::new();
        for i in 0..300 {
            let t = i as f64;
            let (n, e) = if t < 50.0 {
                (25.0 * t, 0.0)
            } else if t < 150.0 {
                let a = omega * (t - 50.0);
                (1250.0 + r * a.sin(), r * (1.0 - a.cos()))
            } else {
                (1250.0 + 25.0 * (t - 150.0), 0.0)
            };
            if d.push(TrackPoint {
                t_s: t,
                north_m: n,
                east_m: e,
                h_m: 0.0,
            }) {
                starts.push(t);
            }
        }
        // Half a turn after entering at 50 s: ≈ 62.5 s, and once only.
        assert_eq!(starts.len(), 1, "{starts:?}");
        assert!((60.0..66.0).contains(&starts[0]), "{starts:?}");
        assert!(!d.circling());
    }
}
