//! Checks of a sensor pair against the pairs before it: time stamps that go back or
//! lie ahead of the tick, jumps no airframe makes, and a position that disagrees with
//! the integrated velocity (a stuck or biased vario or GNSS).
//!
//! A channel with sensor noise (σ > 0 in the scenario's figures) that repeats its
//! value exactly for [`Plausibility::stuck_after`] samples is stuck: noise never
//! repeats. A noise-free channel (the `ideal` preset, a quantised log) is not judged
//! this way.
//!
//! The dead-reckoning check compares, over the last [`Plausibility::window_ns`],
//! the change of position with the trapezoid integral of the velocity, per axis, over
//! every finite sample received (accepted or not, so that a fault rejected once keeps
//! being rejected while it lasts, and a good sample is accepted again one window
//! after the fault ended).

use std::collections::VecDeque;

use updraft_interfaces::{AirData, NavState};

/// Why a pair was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Refusal {
    /// Stamped after the tick that handles it, or not after the last pair.
    Clock,
    /// The vertical speed or the airspeed jumped more than an airframe can.
    Jump,
    /// Position and integrated velocity disagree over the window.
    DeadReckoning,
    /// A noisy channel repeated its value exactly.
    Stuck,
}

#[derive(Debug, Clone, Copy)]
struct Sample {
    t_ns: u64,
    position_m: [f64; 3],
    velocity_mps: [f64; 3],
    /// Trapezoid integral of the velocity from the first sample kept, m.
    integral_m: [f64; 3],
}

/// The plausibility checks' state.
#[derive(Debug, Clone)]
pub struct Plausibility {
    /// Length of the dead-reckoning window, ns. Default 4 s.
    pub window_ns: u64,
    /// Largest horizontal disagreement over the window, m. Default 12 (8σ of a
    /// 1.5 m GNSS).
    pub horizontal_tolerance_m: f64,
    /// Largest vertical disagreement over the window, m. Default 4 (5.7σ of a 0.5 m
    /// altitude): a vario off by more than 1 m/s for the window is refused.
    pub vertical_tolerance_m: f64,
    /// Largest vertical-speed step from the median of the last [`MEDIAN_OF`] readings
    /// and from the last accepted one, m/s plus m/s² times the time since that
    /// reading. Default 1.5 m/s + 30 m/s² (3 g).
    pub vertical_speed_jump: (f64, f64),
    /// Largest airspeed step, as the vertical speed's. Default 3 m/s + 20 m/s².
    pub airspeed_jump: (f64, f64),
    /// Identical consecutive samples after which a judged channel is stuck.
    /// Default 25 (0.5 s at 50 Hz).
    pub stuck_after: u32,
    /// Whether the vertical speed and the airspeed are judged for repeats (they
    /// carry noise). Default neither.
    pub judge_repeats: [bool; 2],
    /// The vertical speed's and the airspeed's last value and how often in a row.
    repeats: [(f64, u32); 2],
    samples: VecDeque<Sample>,
    /// The last accepted pair: time, vertical speed, airspeed.
    last: Option<(u64, f64, f64)>,
    /// The last readings of the vertical speed and the airspeed (accepted or not: a
    /// spike is judged against its neighbours, and a real step is followed), newest
    /// last, and the time of the newest.
    recent: [VecDeque<f64>; 2],
    recent_ns: Option<u64>,
}

/// Readings farther apart than this are not judged against each other (no jump or
/// dead-reckoning check; the window restarts): a 1 Hz log's neighbours are too far
/// apart for either, ns (0.25 s).
pub const MAX_JUDGED_GAP_NS: u64 = 250_000_000;

/// Readings whose median a new one is compared with (a spike among them is outvoted).
pub const MEDIAN_OF: usize = 5;

fn median(v: &VecDeque<f64>) -> Option<f64> {
    let mut s: Vec<f64> = v.iter().copied().collect();
    s.sort_by(f64::total_cmp);
    s.get(s.len() / 2).copied()
}

/// Samples kept at most (the window at 128 Hz).
const MAX_SAMPLES: usize = 512;

impl Default for Plausibility {
    fn default() -> Self {
        Self {
            window_ns: 4_000_000_000,
            horizontal_tolerance_m: 12.0,
            vertical_tolerance_m: 4.0,
            vertical_speed_jump: (1.5, 30.0),
            airspeed_jump: (3.0, 20.0),
            stuck_after: 25,
            judge_repeats: [false; 2],
            repeats: [(f64::NAN, 0); 2],
            samples: VecDeque::with_capacity(MAX_SAMPLES),
            last: None,
            recent: [
                VecDeque::with_capacity(MEDIAN_OF),
                VecDeque::with_capacity(MEDIAN_OF),
            ],
            recent_ns: None,
        }
    }
}

impl Plausibility {
    /// Checks a finite, in-range pair stamped `source_ns`, handled at tick time
    /// `tick_ns`; an accepted pair becomes the reference of the next.
    pub fn check(&mut self, tick_ns: u64, n: &NavState, a: &AirData) -> Result<(), Refusal> {
        let t = n.header.sim_time_ns;
        if t > tick_ns || self.last.is_some_and(|(lt, _, _)| t <= lt) {
            return Err(Refusal::Clock);
        }
        if self
            .recent_ns
            .is_some_and(|p| t.saturating_sub(p) > MAX_JUDGED_GAP_NS)
        {
            self.samples.clear();
            self.recent.iter_mut().for_each(VecDeque::clear);
            self.last = None;
        }
        let reckoning = self.dead_reckoning(t, n);
        let mut stuck = false;
        for (i, v) in [n.velocity_ned_mps[2], a.airspeed_mps]
            .into_iter()
            .enumerate()
        {
            let (last, count) = &mut self.repeats[i];
            if v == *last {
                *count = count.saturating_add(1);
            } else {
                (*last, *count) = (v, 1);
            }
            stuck |= self.judge_repeats[i] && *count >= self.stuck_after;
        }
        if stuck {
            return Err(Refusal::Stuck);
        }
        let dt = self
            .recent_ns
            .map_or(0.0, |p| t.saturating_sub(p) as f64 * 1e-9);
        self.recent_ns = Some(t);
        let mut jump = false;
        let accepted = self
            .last
            .map(|(lt, vz, va)| ((t - lt) as f64 * 1e-9, [vz, va]));
        for (i, (v, (b, r))) in [
            (n.velocity_ned_mps[2], self.vertical_speed_jump),
            (a.airspeed_mps, self.airspeed_jump),
        ]
        .into_iter()
        .enumerate()
        {
            let q = &mut self.recent[i];
            jump |= median(q).is_some_and(|m| (v - m).abs() > b + r * dt);
            jump |= accepted.is_some_and(|(since, last)| (v - last[i]).abs() > b + r * since);
            if q.len() == MEDIAN_OF {
                q.pop_front();
            }
            q.push_back(v);
        }
        if jump {
            return Err(Refusal::Jump);
        }
        reckoning?;
        self.last = Some((t, n.velocity_ned_mps[2], a.airspeed_mps));
        Ok(())
    }

    /// Adds the sample and checks the window ending at it.
    fn dead_reckoning(&mut self, t: u64, n: &NavState) -> Result<(), Refusal> {
        let integral_m = match self.samples.back() {
            Some(p) if t > p.t_ns => {
                let dt = (t - p.t_ns) as f64 * 1e-9;
                std::array::from_fn(|i| {
                    p.integral_m[i] + 0.5 * (p.velocity_mps[i] + n.velocity_ned_mps[i]) * dt
                })
            }
            Some(_) => return Ok(()), // not after the last sample: the clock check refuses it
            None => [0.0; 3],
        };
        if self.samples.len() == MAX_SAMPLES {
            self.samples.pop_front();
        }
        self.samples.push_back(Sample {
            t_ns: t,
            position_m: n.position_ned_m,
            velocity_mps: n.velocity_ned_mps,
            integral_m,
        });
        // The oldest sample at most a window old; a gap restarts the window.
        while self
            .samples
            .front()
            .is_some_and(|s| t - s.t_ns > self.window_ns)
        {
            self.samples.pop_front();
        }
        let (Some(first), Some(now)) = (self.samples.front(), self.samples.back()) else {
            return Ok(());
        };
        let r: [f64; 3] = std::array::from_fn(|i| {
            (now.position_m[i] - first.position_m[i]) - (now.integral_m[i] - first.integral_m[i])
        });
        if r[0].hypot(r[1]) > self.horizontal_tolerance_m || r[2].abs() > self.vertical_tolerance_m
        {
            Err(Refusal::DeadReckoning)
        } else {
            Ok(())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use updraft_interfaces::Header;

    fn pair(k: u64, vz_meas: f64, z: f64) -> (NavState, AirData) {
        let h = Header {
            sim_time_ns: k * 20_000_000,
            tick: k,
            seq: k,
        };
        (
            NavState {
                header: h,
                position_ned_m: [12.0 * k as f64 * 0.02, 0.0, z],
                velocity_ned_mps: [12.0, 0.0, vz_meas],
                ..Default::default()
            },
            AirData {
                header: h,
                airspeed_mps: 12.0,
                ..Default::default()
            },
        )
    }

    #[test]
    fn a_consistent_flight_passes_a_stuck_vario_does_not() {
        let mut p = Plausibility::default();
        // Climbing at 2 m/s (z falls), the vario reading it; from tick 500 the vario
        // is stuck at the glide's 0.8 m/s sink.
        let mut refused = Vec::new();
        for k in 0..1000u64 {
            let z = -300.0 - 2.0 * k as f64 * 0.02;
            let vz = if k < 500 { -2.0 } else { 0.8 };
            let (n, a) = pair(k, vz, z);
            if p.check(n.header.sim_time_ns, &n, &a).is_err() {
                refused.push(k);
            }
        }
        // The step is refused until the median of the last 5 readings follows it (3
        // readings); 2.8 m/s off crosses the 4 m tolerance after ≈ 1.4 s (72 ticks),
        // and the stuck vario stays refused from then on.
        assert_eq!(refused[..3], [500, 501, 502]);
        let from = refused[3];
        assert!((560..=580).contains(&from), "refused from tick {from}");
        assert_eq!(refused.len() as u64, 3 + 1000 - from);
    }

    #[test]
    fn a_noisy_channel_repeating_itself_is_stuck() {
        let mut p = Plausibility {
            judge_repeats: [true, false],
            ..Default::default()
        };
        let mut refused = Vec::new();
        for k in 0..100u64 {
            // Noise until tick 40, then the same reading.
            let vz = if k < 40 { 0.01 * (k % 7) as f64 } else { 0.5 };
            let (n, a) = pair(k, vz, -300.0 - 0.5 * k as f64 * 0.02);
            if p.check(n.header.sim_time_ns, &n, &a) == Err(Refusal::Stuck) {
                refused.push(k);
            }
        }
        // The 25th identical reading (tick 64) and every one after it.
        assert_eq!(refused, (64..100).collect::<Vec<_>>());
        // The airspeed (12 m/s throughout) is not judged: noise-free here.
    }

    #[test]
    fn clock_going_back_or_ahead_is_refused() {
        let mut p = Plausibility::default();
        let (n, a) = pair(10, 0.0, -300.0);
        assert_eq!(p.check(n.header.sim_time_ns, &n, &a), Ok(()));
        let (n, a) = pair(9, 0.0, -300.0);
        assert_eq!(p.check(1_000_000_000, &n, &a), Err(Refusal::Clock));
        let (n, a) = pair(100, 0.0, -300.0);
        assert_eq!(p.check(1_000_000_000, &n, &a), Err(Refusal::Clock));
        let (n, a) = pair(11, 0.0, -300.0);
        assert_eq!(p.check(n.header.sim_time_ns, &n, &a), Ok(()));
    }

    #[test]
    fn a_spike_is_refused_and_the_next_sample_accepted() {
        let mut p = Plausibility::default();
        for k in 0..50 {
            let vz = if k == 30 { 5.0 } else { 0.0 };
            let (n, a) = pair(k, vz, -300.0);
            let r = p.check(n.header.sim_time_ns, &n, &a);
            assert_eq!(r.is_err(), k == 30, "tick {k}: {r:?}");
        }
    }
}
