//! The thermals an estimator found on a flight without truth: episodes of locked
//! estimates, with the centre's track, drift, strength, and the climb the aircraft got.
//!
//! An **episode** is a run of locked estimates, ended by an unlocked estimate more than
//! [`UNLOCK_GRACE_S`] after the last locked one, or by [`UNLOCK_GRACE_S`] without any
//! estimate; episodes shorter than [`MIN_EPISODE_S`] are dropped.

use serde::Serialize;
use updraft_interfaces::{NavState, ThermalEstimate, stats};

/// A lock lost for longer than this ends an episode, s.
pub const UNLOCK_GRACE_S: f64 = 20.0;
/// Shorter episodes are not listed, s.
pub const MIN_EPISODE_S: f64 = 20.0;

/// One thermal found.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ThermalFound {
    /// First and last locked estimate, sim time s.
    pub start_s: f64,
    pub end_s: f64,
    /// Estimated centre at the first and last locked estimate, north/east m.
    pub centre_start_ne_m: [f64; 2],
    pub centre_end_ne_m: [f64; 2],
    /// Median estimated drift, north/east m/s.
    pub drift_ne_mps: [f64; 2],
    /// Median estimated centre updraft wc, m/s.
    pub strength_mps: f64,
    /// The aircraft's height gain over the episode divided by its duration, m/s
    /// (`None` without navigation data in it).
    pub climb_mps: Option<f64>,
    pub estimates: u64,
}

/// The episodes of `estimates` (time-ordered), climbs from `navs` (time-ordered).
pub fn thermals_found(estimates: &[ThermalEstimate], navs: &[NavState]) -> Vec<ThermalFound> {
    let mut out = Vec::new();
    let mut run: Vec<&ThermalEstimate> = Vec::new();
    let flush = |run: &mut Vec<&ThermalEstimate>, out: &mut Vec<ThermalFound>| {
        if let (Some(a), Some(b)) = (run.first(), run.last()) {
            let (t0, t1) = (a.header.sim_time_s(), b.header.sim_time_s());
            if t1 - t0 >= MIN_EPISODE_S {
                let med = |f: &dyn Fn(&ThermalEstimate) -> f64| {
                    stats::median(&run.iter().map(|e| f(e)).collect::<Vec<_>>()).unwrap_or(f64::NAN)
                };
                let h = |t: f64| {
                    let i = navs.partition_point(|n| n.header.sim_time_s() < t);
                    navs.get(i).map(|n| -n.position_ned_m[2])
                };
                let nav_end = navs.partition_point(|n| n.header.sim_time_s() <= t1);
                let h1 = nav_end
                    .checked_sub(1)
                    .and_then(|i| navs.get(i))
                    .map(|n| -n.position_ned_m[2]);
                out.push(ThermalFound {
                    start_s: t0,
                    end_s: t1,
                    centre_start_ne_m: [a.state_mean[0], a.state_mean[1]],
                    centre_end_ne_m: [b.state_mean[0], b.state_mean[1]],
                    drift_ne_mps: [med(&|e| e.state_mean[2]), med(&|e| e.state_mean[3])],
                    strength_mps: med(&|e| e.wc_mps),
                    climb_mps: h(t0).zip(h1).map(|(a, b)| (b - a) / (t1 - t0)),
                    estimates: run.len() as u64,
                });
            }
        }
        run.clear();
    };
    for e in estimates {
        let t = e.header.sim_time_s();
        let last_t = run.last().map(|l| l.header.sim_time_s());
        if last_t.is_some_and(|l| t - l > UNLOCK_GRACE_S) {
            flush(&mut run, &mut out);
        }
        if e.locked && e.state_mean.iter().all(|v| v.is_finite()) {
            run.push(e);
        }
    }
    flush(&mut run, &mut out);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn est(t: f64, locked: bool) -> ThermalEstimate {
        let mut e = ThermalEstimate::default();
        e.header.sim_time_ns = (t * 1e9) as u64;
        e.locked = locked;
        e.state_mean = [100.0 + t, 50.0, 1.0, 0.0, 1500.0, 2.0];
        e.wc_mps = 2.5;
        e
    }

    #[test]
    fn locked_runs_become_episodes_short_ones_dropped() {
        let mut v: Vec<ThermalEstimate> = (0..100)
            .map(|i| est(i as f64, (10..60).contains(&i)))
            .collect();
        v.extend((100..200).map(|i| est(i as f64, (150..160).contains(&i))));
        let navs: Vec<NavState> = (0..200)
            .map(|i| {
                let mut n = NavState::default();
                n.header.sim_time_ns = i as u64 * 1_000_000_000;
                n.position_ned_m[2] = -(300.0 + 2.0 * i as f64);
                n
            })
            .collect();
        let f = thermals_found(&v, &navs);
        assert_eq!(f.len(), 1, "{f:?}");
        assert!((f[0].start_s - 10.0).abs() < 1e-9 && (f[0].end_s - 59.0).abs() < 1e-9);
        assert!((f[0].climb_mps.unwrap() - 2.0).abs() < 1e-9);
        assert_eq!(f[0].strength_mps, 2.5);
        assert_eq!(f[0].drift_ne_mps, [1.0, 0.0]);
    }
}
