//! How an estimate is scored against the truth, written once: the run summary, the
//! log plots and the campaign all use these.

use crate::messages::{PlantTruth, ThermalEstimate, ThermalTruth};

/// The truth sample for sim time `t_ns`: the last one at or before it (`truths` in
/// time order); `None` if there is none that early.
pub fn truth_at(truths: &[PlantTruth], t_ns: u64) -> Option<&PlantTruth> {
    let i = truths.partition_point(|t| t.header.sim_time_ns <= t_ns);
    i.checked_sub(1).map(|i| &truths[i])
}

/// The true thermal an estimate is scored against: of the truth's valid thermals (the
/// count clamped to the array) that exist now (strength gain > 0; all of them if none
/// does), the one nearest to the estimated centre. `None` with
/// no thermal or a non-finite estimated centre.
pub fn scored_thermal<'a>(e: &ThermalEstimate, t: &'a PlantTruth) -> Option<&'a ThermalTruth> {
    let n = (t.thermal_count as usize).min(t.thermals.len());
    let (ex, ey) = (e.state_mean[0], e.state_mean[1]);
    if !(ex.is_finite() && ey.is_finite()) {
        return None;
    }
    let all = &t.thermals[..n];
    let nearest = |alive: bool| {
        all.iter()
            .filter(|th| !alive || th.strength_gain > 0.0)
            .min_by(|a, b| {
                (a.x_m - ex)
                    .hypot(a.y_m - ey)
                    .total_cmp(&(b.x_m - ex).hypot(b.y_m - ey))
            })
    };
    // Thermals that have not appeared yet or have dissipated (strength gain 0) are
    // not scored against while any other exists.
    nearest(true).or_else(|| nearest(false))
}

/// Horizontal distance between the estimated centre and the centre of `th`, m (not
/// finite if the estimate is not).
pub fn centre_error_m(e: &ThermalEstimate, th: &ThermalTruth) -> f64 {
    (e.state_mean[0] - th.x_m).hypot(e.state_mean[1] - th.y_m)
}

/// Localization error: horizontal distance between the estimated centre and the
/// scored thermal's centre, m; `None` without a thermal or for a non-finite estimate.
pub fn localization_error_m(e: &ThermalEstimate, t: &PlantTruth) -> Option<f64> {
    let d = centre_error_m(e, scored_thermal(e, t)?);
    d.is_finite().then_some(d)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn truth_lookup_and_nearest_thermal() {
        let mk = |ns| {
            let mut t = PlantTruth::default();
            t.header.sim_time_ns = ns;
            t
        };
        let ts = vec![mk(10), mk(20)];
        assert!(truth_at(&ts, 5).is_none());
        assert_eq!(truth_at(&ts, 15).unwrap().header.sim_time_ns, 10);
        // The last sample at or before: exactly at one, and after the last.
        let ts = vec![mk(0), mk(20), mk(40)];
        assert_eq!(truth_at(&ts, 25).unwrap().header.sim_time_ns, 20);
        assert_eq!(truth_at(&ts, 40).unwrap().header.sim_time_ns, 40);
        assert_eq!(truth_at(&ts, 99).unwrap().header.sim_time_ns, 40);
        assert!(truth_at(&[], 5).is_none());
        let mut t = PlantTruth {
            thermal_count: 2,
            ..Default::default()
        };
        t.thermals[0].x_m = 300.0;
        t.thermals[1] = ThermalTruth {
            x_m: 30.0,
            y_m: 40.0,
            ..Default::default()
        };
        let mut e = ThermalEstimate::default();
        assert_eq!(localization_error_m(&e, &t), Some(50.0));
        t.thermal_count = 99; // corrupt count: clamped to the array (whose zeros win)
        assert_eq!(localization_error_m(&e, &t), Some(0.0));
        t.thermal_count = 0;
        assert_eq!(localization_error_m(&e, &t), None);
        t.thermal_count = 2;
        e.state_mean[0] = f64::NAN;
        assert_eq!(localization_error_m(&e, &t), None);
    }
}
