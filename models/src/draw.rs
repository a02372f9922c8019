//! The climatology draw: [`resolve_draw`] turns a scenario with a
//! `[thermal_field.draw]` section into the concrete scenario one run flies (its
//! thermals, wind, flight height, gains, gain noise and truth model filled in), from
//! the scenario's seed alone. It lives here, not in `updraft-interfaces`, because it
//! needs the random distributions (`rand_distr`) that this crate already uses and the
//! contracts crate does not.
//!
//! The distributions (keys in [`DrawConfig`]): `zi ~ Gamma(k_zi, mean_zi / k_zi)`
//! truncated to `[height_min / height_max_frac, 20 000 m]`; `w* ~ Gamma(k_w, mean_w /
//! k_w)` truncated to `(0, 10]`; height uniform in `[height_min, min(height_max_frac ·
//! zi, 10 000 m)]`; drift speed uniform in `[drift_min, drift_max]` and direction uniform in
//! `[0, 360)`; gains `exp(N(0, σ²))` truncated to the scenario's ranges; gain noise σ
//! and τ uniform over their ranges; the truth model uniform over the allowed list.
//! Truncation redraws (at most [`MAX_REDRAWS`] times, then clamps: with validated
//! settings the redraw probability is below 1e-3, so the clamp is never reached in
//! practice).

use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, Gamma, Normal};
use rand_pcg::Pcg64Mcg;
use updraft_interfaces::{DrawConfig, Drawn, Scenario, streams};

/// Redraws of a truncated draw before it is clamped into its range.
pub const MAX_REDRAWS: usize = 1000;

/// Margin kept between a drawn track and the region's edge, m.
pub const REGION_MARGIN_M: f64 = 500.0;

/// Highest zi drawn, m.
pub const ZI_MAX_M: f64 = 20_000.0;

/// Highest flight height drawn, m (the scenario's `aircraft.hold_altitude_m` limit).
pub const HEIGHT_MAX_M: f64 = 10_000.0;

/// Draws from `sample` until the value is in `[lo, hi]` (at most [`MAX_REDRAWS`]
/// times; then the last value clamped).
fn truncated(mut sample: impl FnMut() -> f64, lo: f64, hi: f64) -> f64 {
    let mut v = sample();
    for _ in 0..MAX_REDRAWS {
        if (lo..=hi).contains(&v) {
            return v;
        }
        v = sample();
    }
    v.clamp(lo, hi)
}

fn uniform(rng: &mut Pcg64Mcg, lo: f64, hi: f64) -> f64 {
    lo + (hi - lo) * rng.random::<f64>()
}

/// The concrete scenario of `scenario`'s draw for its seed (stream
/// [`streams::DRAW`]): `thermal_field.draw` removed and `thermal_field.drawn`
/// recording what was drawn. A scenario without a draw comes back unchanged, so
/// resolving twice is resolving once. Pure: the same scenario gives the same result.
/// `scenario` should be valid ([`Scenario::validate`]); the result then is.
pub fn resolve_draw(scenario: &Scenario) -> Scenario {
    let Some(d) = &scenario.thermal_field.draw else {
        return scenario.clone();
    };
    let mut rng = Pcg64Mcg::seed_from_u64(streams::derive_seed(scenario.seed, streams::DRAW));
    let count = (d.thermals_max > 0).then(|| rng.random_range(d.thermals_min..=d.thermals_max));
    let n = count.map_or(scenario.thermal_field.thermals.len(), |c| c as usize);
    let mut drawn = draw(d, n, &mut rng);
    drawn.thermal_count = count;
    let places = count.map(|c| places(scenario, d, c as usize, &mut rng));
    let start = d.random_start.then(|| {
        let half = scenario.thermal_field.region_size_m / 2.0 - REGION_MARGIN_M;
        [
            uniform(&mut rng, -half, half),
            uniform(&mut rng, -half, half),
            360.0 * rng.random::<f64>(),
        ]
    });
    let mut s = apply(scenario, drawn, places);
    if let Some([n, e, heading]) = start {
        s.aircraft.start_north_m = n;
        s.aircraft.start_east_m = e;
        s.aircraft.start_heading_deg = heading;
    }
    s
}

/// A drawn thermal's place and life: mid-life position north/east (m), appearance
/// time and lifetime (s).
#[derive(Debug, Clone, Copy)]
struct Place {
    mid_ne_m: [f64; 2],
    appear_s: f64,
    lifetime_s: f64,
}

/// The places of `count` drawn thermals (drawn after every other value, so those stay
/// as they were).
fn places(scenario: &Scenario, d: &DrawConfig, count: usize, rng: &mut Pcg64Mcg) -> Vec<Place> {
    let half = scenario.thermal_field.region_size_m / 2.0 - REGION_MARGIN_M;
    let run = scenario.duration_s;
    (0..count)
        .map(|i| {
            let mid_ne_m = [uniform(rng, -half, half), uniform(rng, -half, half)];
            let lifetime_s = uniform(rng, d.lifetime_min_s, d.lifetime_max_s);
            let (appear_s, lifetime_s) = if lifetime_s > 0.0 {
                // The first thermal lives at mid-run's first half, so there is lift
                // early in every run.
                let last_mid = if i == 0 { run / 2.0 } else { run };
                (uniform(rng, 0.0, last_mid) - lifetime_s / 2.0, lifetime_s)
            } else {
                (0.0, 0.0)
            };
            Place {
                mid_ne_m,
                appear_s,
                lifetime_s,
            }
        })
        .collect()
}

/// The values of one draw, in a fixed order (adding a draw at the end keeps the
/// earlier ones).
fn draw(d: &DrawConfig, thermals: usize, rng: &mut Pcg64Mcg) -> Drawn {
    let gamma = |mean: f64, shape: f64| Gamma::new(shape, mean / shape).expect("validated shape");
    let zi_lo = d.height_min_m / d.height_max_frac_zi;
    let zi_dist = gamma(d.zi_mean_m, d.zi_gamma_shape);
    let zi_m = truncated(|| zi_dist.sample(rng), zi_lo, ZI_MAX_M.max(zi_lo));
    let w_dist = gamma(d.wstar_mean_mps, d.wstar_gamma_shape);
    let wstar_mps = truncated(|| w_dist.sample(rng), f64::MIN_POSITIVE, 10.0);
    let height_hi = (d.height_max_frac_zi * zi_m).min(HEIGHT_MAX_M);
    let height_m = uniform(rng, d.height_min_m, height_hi.max(d.height_min_m));
    let drift_mps = uniform(rng, d.drift_min_mps, d.drift_max_mps);
    let drift_dir_deg = 360.0 * rng.random::<f64>();
    let log_normal = |rng: &mut Pcg64Mcg, sigma: f64, lo: f64, hi: f64| {
        let n = Normal::new(0.0, sigma).expect("validated sigma");
        truncated(|| n.sample(rng).exp(), lo, hi)
    };
    let mut radius_gains = Vec::with_capacity(thermals);
    let mut strength_gains = Vec::with_capacity(thermals);
    for _ in 0..thermals {
        radius_gains.push(log_normal(rng, d.radius_gain_sigma, 0.1, 10.0));
        strength_gains.push(log_normal(
            rng,
            d.strength_gain_sigma,
            f64::MIN_POSITIVE,
            10.0,
        ));
    }
    let gain_sigma = uniform(rng, d.gain_sigma_min, d.gain_sigma_max);
    let gain_tau_s = uniform(rng, d.gain_tau_min_s, d.gain_tau_max_s);
    let truth_model = d.truth_models[rng.random_range(0..d.truth_models.len())];
    Drawn {
        zi_m,
        wstar_mps,
        height_m,
        drift_mps,
        drift_dir_deg,
        radius_gains,
        strength_gains,
        gain_sigma,
        gain_tau_s,
        truth_model,
        thermal_count: None,
    }
}

/// `scenario` with `drawn` (and the drawn thermals' places, if any) in effect.
fn apply(scenario: &Scenario, drawn: Drawn, places: Option<Vec<Place>>) -> Scenario {
    let mut s = scenario.clone();
    if let Some(places) = &places {
        let template = s
            .thermal_field
            .thermals
            .first()
            .cloned()
            .unwrap_or_default();
        s.thermal_field.thermals = vec![template; places.len()];
    }
    let dir = drawn.drift_dir_deg.to_radians();
    let (u, v) = (drawn.drift_mps * dir.cos(), drawn.drift_mps * dir.sin());
    // Half the run's drift: the track is centred on the positions the file gives.
    let (bx, by) = (u * s.duration_s / 2.0, v * s.duration_s / 2.0);
    let f = &mut s.thermal_field;
    f.draw = None;
    f.truth_model = drawn.truth_model;
    f.wind_north_mps = u;
    f.wind_east_mps = v;
    f.gain_sigma = drawn.gain_sigma;
    f.gain_tau_s = drawn.gain_tau_s;
    let mut extent: f64 = 0.0;
    let half = f.region_size_m / 2.0;
    for (i, t) in f.thermals.iter_mut().enumerate() {
        if let Some(p) = places.as_ref().map(|p| p[i]) {
            // Where it is when it appears (or at the start, if it is already there):
            // its mid-life place less the drift until mid-life, kept in the region.
            let from = p.appear_s.max(0.0);
            let to_mid = if p.lifetime_s > 0.0 {
                p.appear_s + p.lifetime_s / 2.0 - from
            } else {
                s.duration_s / 2.0
            };
            t.x_m = (p.mid_ne_m[0] - u * to_mid).clamp(-half, half);
            t.y_m = (p.mid_ne_m[1] - v * to_mid).clamp(-half, half);
            // It may have appeared before the run (appear_s < 0): it then is at its
            // phase of life from the start.
            t.appear_s = p.appear_s;
            t.lifetime_s = p.lifetime_s;
        } else {
            extent = extent.max(t.x_m.abs().max(t.y_m.abs()) + bx.abs().max(by.abs()));
            t.x_m -= bx;
            t.y_m -= by;
        }
        t.u_mps = u;
        t.v_mps = v;
        t.zi_m = drawn.zi_m;
        t.wstar_mps = drawn.wstar_mps;
        t.radius_gain = drawn.radius_gains[i];
        t.strength_gain = drawn.strength_gains[i];
    }
    let random_start = scenario
        .thermal_field
        .draw
        .as_ref()
        .is_some_and(|d| d.random_start);
    let a = &mut s.aircraft;
    if !random_start {
        extent =
            extent.max(a.start_north_m.abs().max(a.start_east_m.abs()) + bx.abs().max(by.abs()));
        a.start_north_m -= bx;
        a.start_east_m -= by;
    }
    a.start_altitude_m = drawn.height_m;
    a.hold_altitude_m = drawn.height_m;
    f.region_size_m = f.region_size_m.max(2.0 * (extent + REGION_MARGIN_M));
    f.drawn = Some(drawn);
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use updraft_interfaces::{ThermalConfig, UpdraftModel, embedded};

    fn climatology(seed: u64) -> Scenario {
        let mut s = embedded("climatology").unwrap().scenario().unwrap();
        s.seed = seed;
        s
    }

    fn mean_var(v: &[f64]) -> (f64, f64) {
        let n = v.len() as f64;
        let m = v.iter().sum::<f64>() / n;
        (
            m,
            v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0),
        )
    }

    #[test]
    fn without_a_draw_nothing_changes() {
        let s = Scenario::default();
        assert_eq!(resolve_draw(&s), s);
    }

    #[test]
    fn draws_follow_their_distributions_over_many_seeds() {
        let n = 4000;
        let draws: Vec<(Scenario, Drawn)> = (0..n)
            .map(|seed| {
                let r = resolve_draw(&climatology(seed));
                let d = r.thermal_field.drawn.clone().unwrap();
                (r, d)
            })
            .collect();
        let d = DrawConfig::default();
        // Gamma(k, θ): mean k θ, variance k θ². The standard error of the mean is
        // σ/√n (≈ 1.1 % of the mean here), of the variance ≈ σ² √((2 + 6/k)/n).
        let check = |name: &str, v: Vec<f64>, mean: f64, shape: f64| {
            let (m, var) = mean_var(&v);
            let want_var = mean * mean / shape;
            let se_m = (want_var / n as f64).sqrt();
            let se_v = want_var * ((2.0 + 6.0 / shape) / n as f64).sqrt();
            assert!(
                (m - mean).abs() < 4.0 * se_m,
                "{name}: mean {m}, want {mean}"
            );
            assert!(
                (var - want_var).abs() < 4.0 * se_v,
                "{name}: var {var}, want {want_var}"
            );
        };
        check(
            "zi",
            draws.iter().map(|x| x.1.zi_m).collect(),
            d.zi_mean_m,
            d.zi_gamma_shape,
        );
        check(
            "w*",
            draws.iter().map(|x| x.1.wstar_mps).collect(),
            d.wstar_mean_mps,
            d.wstar_gamma_shape,
        );
        let mut models = [0usize; 3];
        for (s, x) in &draws {
            s.validate().unwrap();
            assert!(x.height_m >= 150.0 && x.height_m <= 0.5 * x.zi_m, "{x:?}");
            assert_eq!(s.aircraft.hold_altitude_m, x.height_m);
            assert_eq!(s.aircraft.start_altitude_m, x.height_m);
            assert!((0.0..=4.0).contains(&x.drift_mps), "{x:?}");
            assert!((0.0..360.0).contains(&x.drift_dir_deg), "{x:?}");
            let f = &s.thermal_field;
            let t = &f.thermals[0];
            assert_eq!((f.wind_north_mps, f.wind_east_mps), (t.u_mps, t.v_mps));
            assert!((t.u_mps.hypot(t.v_mps) - x.drift_mps).abs() < 1e-9);
            assert_eq!((t.zi_m, t.wstar_mps), (x.zi_m, x.wstar_mps));
            // Mid-run, the thermal is where the file put it (the origin).
            assert!((t.x_m + t.u_mps * s.duration_s / 2.0).abs() < 1e-6);
            assert!((0.05..=0.2).contains(&f.gain_sigma));
            assert!((30.0..=120.0).contains(&f.gain_tau_s));
            assert!(f.draw.is_none());
            models[UpdraftModel::ALL
                .iter()
                .position(|m| *m == f.truth_model)
                .unwrap()] += 1;
        }
        for c in models {
            assert!((c as f64 - n as f64 / 3.0).abs() < 4.0 * (n as f64 * 2.0 / 9.0).sqrt());
        }
        // log-normal gains with median 1: ln(gain) has mean 0 and σ 0.2.
        let (m, var) = mean_var(
            &draws
                .iter()
                .map(|x| x.1.radius_gains[0].ln())
                .collect::<Vec<_>>(),
        );
        assert!(
            m.abs() < 0.02 && (var.sqrt() - 0.2).abs() < 0.01,
            "{m} {var}"
        );
        let (m, var) = mean_var(
            &draws
                .iter()
                .map(|x| x.1.strength_gains[0].ln())
                .collect::<Vec<_>>(),
        );
        assert!(
            m.abs() < 0.02 && (var.sqrt() - 0.2).abs() < 0.01,
            "{m} {var}"
        );
        // Drift speed uniform on [0, 4]: mean 2, variance 16/12.
        let (m, var) = mean_var(&draws.iter().map(|x| x.1.drift_mps).collect::<Vec<_>>());
        assert!(
            (m - 2.0).abs() < 0.08 && (var - 16.0 / 12.0).abs() < 0.1,
            "{m} {var}"
        );
    }

    #[test]
    fn the_same_seed_draws_the_same_and_others_differ() {
        let a = resolve_draw(&climatology(7));
        assert_eq!(a, resolve_draw(&climatology(7)));
        assert_eq!(resolve_draw(&a), a, "a resolved scenario stays as it is");
        let b = resolve_draw(&climatology(8));
        let (da, db) = (
            a.thermal_field.drawn.unwrap(),
            b.thermal_field.drawn.unwrap(),
        );
        assert_ne!(da.zi_m, db.zi_m);
        assert_ne!(da.wstar_mps, db.wstar_mps);
        assert_ne!(da.height_m, db.height_m);
    }

    #[test]
    fn several_thermals_share_the_air_mass_and_keep_their_own_gains() {
        let mut s = climatology(3);
        s.thermal_field.thermals = vec![
            ThermalConfig::default(),
            ThermalConfig {
                x_m: 400.0,
                ..ThermalConfig::default()
            },
        ];
        let r = resolve_draw(&s);
        r.validate().unwrap();
        let [a, b] = &r.thermal_field.thermals[..] else {
            panic!()
        };
        assert_eq!((a.zi_m, a.u_mps), (b.zi_m, b.u_mps));
        assert!((b.x_m - a.x_m - 400.0).abs() < 1e-9);
        assert_ne!(a.radius_gain, b.radius_gain);
        assert_eq!(r.thermal_field.drawn.unwrap().radius_gains.len(), 2);
    }

    #[test]
    fn the_soaring_draw_places_one_to_four_thermals_with_lifetimes_and_a_random_start() {
        let mut counts = [0usize; 5];
        let mut first_mid_early = 0;
        for seed in 0..400 {
            let mut s = embedded("soaring").unwrap().scenario().unwrap();
            s.seed = seed;
            let r = resolve_draw(&s);
            r.validate().unwrap();
            let n = r.thermal_field.thermals.len();
            assert_eq!(
                r.thermal_field.drawn.as_ref().unwrap().thermal_count,
                Some(n as u32)
            );
            counts[n] += 1;
            for t in &r.thermal_field.thermals {
                assert!((600.0..=1800.0).contains(&t.lifetime_s), "{t:?}");
                // Mid-life within the run.
                let mid = t.appear_s + t.lifetime_s / 2.0;
                assert!((0.0..=1800.0).contains(&mid), "{t:?}");
            }
            let t0 = &r.thermal_field.thermals[0];
            if t0.appear_s + t0.lifetime_s / 2.0 <= 900.0 {
                first_mid_early += 1;
            }
            let a = &r.aircraft;
            assert!(a.start_north_m.abs() <= 1500.0 && a.start_east_m.abs() <= 1500.0);
            assert!((0.0..360.0).contains(&a.start_heading_deg));
            // The region is the scenario's: nothing drawn enlarges it.
            assert_eq!(r.thermal_field.region_size_m, 4000.0);
        }
        assert_eq!(counts[0], 0);
        assert!(counts[1..].iter().all(|c| *c > 70), "{counts:?}");
        assert_eq!(first_mid_early, 400);
    }

    #[test]
    fn a_long_run_enlarges_the_region_to_hold_the_track() {
        let mut s = climatology(1);
        s.thermal_field.draw.as_mut().unwrap().drift_min_mps = 4.0;
        s.duration_s = 3000.0;
        let r = resolve_draw(&s);
        r.validate().unwrap();
        assert!(r.thermal_field.region_size_m >= 4.0 * 3000.0 * std::f64::consts::FRAC_1_SQRT_2);
    }
}
