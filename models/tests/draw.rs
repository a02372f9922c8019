//! Properties of the climatology draw over any valid `[thermal_field.draw]`: the
//! concrete scenario is valid, every drawn value is in its range and in effect, and
//! the draw is a function of the scenario alone.

use proptest::prelude::*;
use updraft_interfaces::{DrawConfig, Scenario, UpdraftModel};
use updraft_models::draw::resolve_draw;

prop_compose! {
    fn config()(
        zi_mean_m in 300.0f64..5000.0,
        zi_gamma_shape in 0.5f64..50.0,
        wstar_mean_mps in 0.1f64..8.0,
        wstar_gamma_shape in 0.5f64..50.0,
        frac in 0.05f64..0.9,
        min_frac in 0.0f64..1.0,
        drift in (0.0f64..6.0, 0.0f64..6.0),
        radius_gain_sigma in 0.0f64..1.0,
        strength_gain_sigma in 0.0f64..1.0,
        gain_sigma in (0.0f64..0.5, 0.0f64..0.5),
        gain_tau in (0.1f64..1000.0, 0.1f64..1000.0),
        models in proptest::sample::subsequence(UpdraftModel::ALL.to_vec(), 1..=3),
        duration_s in 10.0f64..3000.0,
    ) -> Scenario {
        let mut s = Scenario {
            duration_s,
            steady_state_start_s: duration_s / 5.0,
            ..Scenario::default()
        };
        let sorted = |(a, b): (f64, f64)| (a.min(b), a.max(b));
        let (drift_min_mps, drift_max_mps) = sorted(drift);
        let (gain_sigma_min, gain_sigma_max) = sorted(gain_sigma);
        let (gain_tau_min_s, gain_tau_max_s) = sorted(gain_tau);
        s.thermal_field.draw = Some(DrawConfig {
            zi_mean_m,
            zi_gamma_shape,
            wstar_mean_mps,
            wstar_gamma_shape,
            // Anywhere in [10 m, frac × mean zi], the band the checks allow.
            height_min_m: 10.0 + min_frac * (frac * zi_mean_m - 10.0).max(0.0),
            height_max_frac_zi: frac,
            drift_min_mps,
            drift_max_mps,
            radius_gain_sigma,
            strength_gain_sigma,
            gain_sigma_min,
            gain_sigma_max,
            gain_tau_min_s,
            gain_tau_max_s,
            truth_models: models,
            ..DrawConfig::default()
        });
        s
    }
}

proptest! {
    #[test]
    fn any_valid_draw_resolves_to_a_valid_concrete_scenario(s in config(), seed in any::<u64>()) {
        let mut s = s;
        s.seed = seed;
        prop_assume!(s.validate().is_ok());
        let d = s.thermal_field.draw.clone().unwrap();
        let r = resolve_draw(&s);
        prop_assert_eq!(&r, &resolve_draw(&s));
        if let Err(e) = r.validate() {
            return Err(TestCaseError::fail(format!("{e}\n{:?}", r.thermal_field.drawn)));
        }
        let x = r.thermal_field.drawn.clone().unwrap();
        prop_assert!(r.thermal_field.draw.is_none());
        prop_assert!(x.height_m >= d.height_min_m - 1e-9);
        prop_assert!(x.height_m <= (d.height_max_frac_zi * x.zi_m).min(10_000.0) + 1e-9);
        prop_assert!(x.drift_mps >= d.drift_min_mps && x.drift_mps <= d.drift_max_mps);
        prop_assert!(x.gain_sigma >= d.gain_sigma_min && x.gain_sigma <= d.gain_sigma_max);
        prop_assert!(x.gain_tau_s >= d.gain_tau_min_s && x.gain_tau_s <= d.gain_tau_max_s);
        prop_assert!(d.truth_models.contains(&x.truth_model));
        prop_assert_eq!(r.thermal_field.truth_model, x.truth_model);
        prop_assert_eq!(r.aircraft.hold_altitude_m, x.height_m);
        let t = &r.thermal_field.thermals[0];
        prop_assert_eq!((t.zi_m, t.wstar_mps), (x.zi_m, x.wstar_mps));
        prop_assert_eq!((t.radius_gain, t.strength_gain), (x.radius_gains[0], x.strength_gains[0]));
        prop_assert_eq!((r.thermal_field.wind_north_mps, r.thermal_field.wind_east_mps), (t.u_mps, t.v_mps));
    }
}
