//! The estimator's behaviour: model agreement, convergence, tracking, determinism,
//! resampling, regularization, injection, robustness, and a known-answer check of the
//! particle machinery against a Kalman filter.

use nalgebra::Matrix6;
use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, StandardNormal};
use rand_pcg::Pcg64Mcg;
use updraft_interfaces::{EstimatorKind, FilterConfig, ThermalEstimate};
use updraft_models::updraft::{self, ThermalGains, UpdraftModel};
use updraft_thermal_rapf::ThermalFilter;
use updraft_thermal_rapf::observation::{self, Aircraft};
use updraft_thermal_rapf::regularize;
use updraft_thermal_rapf::resample;
use updraft_thermal_rapf::synthetic::{SyntheticConfig, SyntheticStream};

fn config(kind: EstimatorKind, n: u32) -> FilterConfig {
    FilterConfig {
        kind,
        particles: n,
        ..FilterConfig::default()
    }
}

/// Runs `seconds` of the stream through the filter; returns (estimate, truth) pairs.
fn run(
    cfg: &FilterConfig,
    syn: SyntheticConfig,
    seed: u64,
    seconds: f64,
) -> Vec<(ThermalEstimate, updraft_models::ThermalState)> {
    let mut f = ThermalFilter::new(cfg, syn.mass_kg, seed);
    let ticks = (seconds * syn.plant_hz) as usize;
    let mut s = SyntheticStream::new(syn);
    let mut out = Vec::new();
    for _ in 0..ticks {
        let x = s.sample();
        if let Some(e) = f.handle(&x.energy, &x.nav) {
            out.push((e, x.truth));
        }
    }
    out
}

fn error_m(e: &ThermalEstimate, t: &updraft_models::ThermalState) -> f64 {
    (e.state_mean[0] - t.x_m).hypot(e.state_mean[1] - t.y_m)
}

#[test]
fn fast_reference_matches_models_to_1e9() {
    let mut worst = 0.0f64;
    let mut count = 0;
    for &zi in &[300.0, 700.0, 1401.0, 2500.0] {
        for &ws in &[0.5, 2.56, 5.0] {
            for &h in &[5.0, 100.0, 300.0, 650.0, 1000.0, 1300.0, 2000.0] {
                for k in 0..400 {
                    let r = k as f64 * 1.3;
                    let g = observation::reference_w_grad(r, h, zi, ws);
                    let m = updraft::allen_reference(r, h, zi, ws, ThermalGains::UNIT, None);
                    let d = (g.w_mps - m.w_mps).abs();
                    worst = worst.max(d);
                    assert!(
                        d <= 1e-9,
                        "w at r {r} h {h} zi {zi} w* {ws}: {} vs {}",
                        g.w_mps,
                        m.w_mps
                    );
                    assert!((g.r2_m - m.r2_m).abs() <= 1e-9 * m.r2_m);
                    assert!((g.wc_mps - m.wc_mps).abs() <= 1e-9);
                    count += 1;
                }
            }
        }
    }
    assert!(count > 30_000, "{worst}");
}

#[test]
fn analytic_gradient_matches_central_differences() {
    // Compared with fine central differences of the models crate's function, away from
    // the kinks (where the two one-sided differences disagree).
    let w = |r: f64, h: f64, zi: f64, ws: f64| updraft::allen_reference_w(r, h, zi, ws);
    let mut checked = 0;
    for &zi in &[500.0, 1401.0, 2000.0] {
        for &ws in &[1.0, 2.56] {
            for &h in &[50.0, 300.0, 800.0] {
                for k in 1..200 {
                    let r = k as f64 * 0.9 + 0.05;
                    let g = observation::reference_w_grad(r, h, zi, ws);
                    let d = 1e-4;
                    let fwd = (w(r + d, h, zi, ws) - w(r, h, zi, ws)) / d;
                    let bwd = (w(r, h, zi, ws) - w(r - d, h, zi, ws)) / d;
                    if (fwd - bwd).abs() < 1e-5 {
                        let c = 0.5 * (fwd + bwd);
                        assert!(
                            (g.dwdr_per_s - c).abs() <= 1e-5 + 1e-4 * c.abs(),
                            "dw/dr r {r} h {h} zi {zi}: {} vs {c}",
                            g.dwdr_per_s
                        );
                        checked += 1;
                    }
                    let fwd = (w(r, h + d, zi, ws) - w(r, h, zi, ws)) / d;
                    let bwd = (w(r, h, zi, ws) - w(r, h - d, zi, ws)) / d;
                    if (fwd - bwd).abs() < 1e-6 {
                        let c = 0.5 * (fwd + bwd);
                        assert!(
                            (g.dwdh_per_s - c).abs() <= 1e-6 + 1e-4 * c.abs(),
                            "dw/dh r {r} h {h} zi {zi}: {} vs {c}",
                            g.dwdh_per_s
                        );
                        checked += 1;
                    }
                }
            }
        }
    }
    assert!(checked > 5000, "{checked}");
}

#[test]
fn observation_model_matches_models_energy_equation() {
    // The filter writes Va sinγa = ḣ − w (the particle's hypothesis); the models crate
    // takes γa. With γa from the same state they must agree, gradient term included.
    let (va, gamma) = (12.0f64, 0.07f64);
    let (x, y, h, xt, yt, zi, ws) = (30.0, -20.0, 310.0, 5.0, 3.0, 1300.0, 2.8);
    let (dx, dy) = (x - xt, y - yt);
    let r = f64::hypot(dx, dy);
    let s = updraft::allen_reference(r, h, zi, ws, ThermalGains::UNIT, None);
    let grad = updraft::updraft_gradient(
        UpdraftModel::AllenReference,
        dx,
        dy,
        h,
        zi,
        ws,
        ThermalGains::UNIT,
        None,
    );
    let vel = [
        va * gamma.cos() * 0.6,
        -va * gamma.cos() * 0.8,
        -va * gamma.sin() - s.w_mps,
    ];
    let expected =
        updraft_models::energy::expected_air_energy_rate_w(2.5, va, gamma, vel, grad, s.w_mps);
    let a = Aircraft {
        x_m: x,
        y_m: y,
        h_m: h,
        vx_mps: vel[0],
        vy_mps: vel[1],
        hdot_mps: -vel[2],
        mass_kg: 2.5,
    };
    let (got, r2, wc) =
        observation::particle_observation(UpdraftModel::AllenReference, &a, xt, yt, zi, ws);
    let gradient_term = expected - 2.5 * updraft_models::G_MPS2 * s.w_mps;
    assert!(
        gradient_term.abs() > 0.3,
        "the check needs a gradient term: {gradient_term}"
    );
    // Central differences (0.5 m) vs analytic: agree to well below 1 % of the term.
    assert!(
        (got - expected).abs() < 0.01 * gradient_term.abs(),
        "{got} vs {expected}"
    );
    // The filter's inlined cbrt (`fastmath`) may differ from libm's in the last bit.
    assert!((r2 - s.r2_m).abs() <= 1e-12 * s.r2_m, "{r2} vs {}", s.r2_m);
    assert!(
        (wc - s.wc_mps).abs() <= 1e-12 * s.wc_mps,
        "{wc} vs {}",
        s.wc_mps
    );
}

/// The circle (radius 60 m, over the centre once a lap) is the hard geometry: one
/// crossing every 31 s leaves a thermal farther out with a larger r2 nearly as good a
/// fit (the estimate settles ≈ 40 m beyond the true centre, away from the circle:
/// 39.6 ± 4.0 m RMS over 20 seeds × 600 s in the accuracy example, `circle`; random
/// passes: 4.6 m). Measured here, 8 filter seeds × 240 s: see the assertion message.
/// Stated distance: median RMS over the window < 45 m (about half the thermal's
/// radius r2 ≈ 81 m, from the 300 m generation disc), every seed < 60 m.
#[test]
fn stationary_thermal_on_a_fixed_circle_converges_within_45_m() {
    let mut rms_by_seed = Vec::new();
    let mut wc_last = Vec::new();
    for seed in 0..8 {
        let out = run(
            &config(EstimatorKind::Rapf, 600),
            SyntheticConfig::stationary_circle(),
            seed,
            240.0,
        );
        let tail: Vec<f64> = out
            .iter()
            .filter(|(e, _)| e.header.sim_time_s() >= 120.0)
            .map(|(e, t)| error_m(e, t))
            .collect();
        rms_by_seed.push((tail.iter().map(|d| d * d).sum::<f64>() / tail.len() as f64).sqrt());
        wc_last.push(out.last().unwrap().0.wc_mps);
    }
    let mut sorted = rms_by_seed.clone();
    sorted.sort_by(f64::total_cmp);
    let median = 0.5 * (sorted[3] + sorted[4]);
    let msg = format!("RMS over 120..240 s by seed: {rms_by_seed:.1?}, median {median:.1} m");
    eprintln!("{msg}; final wc {wc_last:.2?}");
    assert!(median < 45.0, "{msg}");
    assert!(sorted[7] < 60.0, "{msg}");
    // Strength within 20 % of the truth (wc ≈ 2.74 m/s at 300 m) for most seeds.
    let good = wc_last.iter().filter(|w| (*w - 2.74).abs() < 0.55).count();
    assert!(good >= 6, "final wc by seed {wc_last:.2?}");
}

#[test]
fn drifting_thermal_is_tracked() {
    // Default stream: drift (0.8, 0.4) m/s with the truth process's noise; the thermal
    // moves ≈ 270 m in 300 s.
    let out = run(
        &config(EstimatorKind::Rapf, 600),
        SyntheticConfig::default(),
        3,
        300.0,
    );
    let tail: Vec<_> = out
        .iter()
        .filter(|(e, _)| e.header.sim_time_s() >= 120.0)
        .collect();
    let rms =
        (tail.iter().map(|(e, t)| error_m(e, t).powi(2)).sum::<f64>() / tail.len() as f64).sqrt();
    let (t0, t1) = (&tail.first().unwrap().1, &tail.last().unwrap().1);
    let moved = (t1.x_m - t0.x_m).hypot(t1.y_m - t0.y_m);
    assert!(moved > 80.0, "the thermal must move: {moved}");
    assert!(
        rms < 15.0,
        "RMS error {rms:.1} m while the thermal moved {moved:.0} m"
    );
    // The drift estimate over the tail, averaged, points the right way.
    // (the true drift wanders too: compare with its own mean over the tail).
    let (mu, mv, tu, tv) = tail
        .iter()
        .fold((0.0, 0.0, 0.0, 0.0), |(a, b, c, d), (e, t)| {
            (
                a + e.state_mean[2],
                b + e.state_mean[3],
                c + t.u_mps,
                d + t.v_mps,
            )
        });
    let n = tail.len() as f64;
    let (du, dv) = (mu / n - tu / n, mv / n - tv / n);
    assert!(du.hypot(dv) < 0.4, "drift error ({du:.2}, {dv:.2}) m/s");
}

#[test]
fn same_seed_gives_identical_estimates() {
    for kind in EstimatorKind::PARTICLE_FILTERS {
        let strip = |v: Vec<(ThermalEstimate, _)>| {
            v.into_iter()
                .map(|(mut e, _)| {
                    e.update_time_us = 0.0;
                    e
                })
                .collect::<Vec<_>>()
        };
        let a = strip(run(&config(kind, 200), SyntheticConfig::default(), 5, 30.0));
        let b = strip(run(&config(kind, 200), SyntheticConfig::default(), 5, 30.0));
        let c = strip(run(&config(kind, 200), SyntheticConfig::default(), 6, 30.0));
        assert_eq!(
            a.len(),
            150,
            "an update every 10 ticks, the first at tick 0"
        );
        assert_eq!(a, b, "{kind}");
        assert_ne!(a, c, "{kind}: another seed must differ");
        for (i, e) in a.iter().enumerate() {
            assert_eq!(e.header.seq, i as u64);
            assert_eq!(e.header.tick, 10 * i as u64);
            assert_eq!(e.measurements_used, if i == 0 { 1 } else { 10 });
        }
    }
}

#[test]
fn low_variance_resampling_keeps_expected_copy_counts() {
    let mut rng = Pcg64Mcg::seed_from_u64(1);
    let n = 50;
    let mut w: Vec<f64> = (0..n).map(|_| rng.random::<f64>().powi(3)).collect();
    let s: f64 = w.iter().sum();
    w.iter_mut().for_each(|x| *x /= s);
    let mut idx = vec![0u32; n];
    let mut mean = vec![0.0; n];
    let trials = 20_000;
    for _ in 0..trials {
        resample::low_variance(&w, rng.random(), &mut idx);
        let mut counts = vec![0usize; n];
        for &i in &idx {
            counts[i as usize] += 1;
        }
        for i in 0..n {
            let e = n as f64 * w[i];
            // Each copy count is ⌊N w⌋ or ⌈N w⌉ (rounding slack 1e-9).
            assert!(
                counts[i] as f64 >= (e - 1e-9).floor() && counts[i] as f64 <= (e + 1e-9).ceil(),
                "particle {i}: {} copies, expected {e:.3}",
                counts[i]
            );
            mean[i] += counts[i] as f64 / trials as f64;
        }
    }
    for i in 0..n {
        let e = n as f64 * w[i];
        // Bernoulli on the fractional part: σ ≤ 0.5/√trials ≈ 0.0035.
        assert!(
            (mean[i] - e).abs() < 0.02,
            "particle {i}: mean {} vs {e}",
            mean[i]
        );
    }
}

#[test]
fn jitter_covariance_is_h2_s() {
    let mut rng = Pcg64Mcg::seed_from_u64(2);
    // A random SPD S with the states' scales.
    let scales = [40.0, 30.0, 0.5, 0.4, 200.0, 0.5];
    let mut a = Matrix6::<f64>::zeros();
    for r in 0..6 {
        for c in 0..6 {
            a[(r, c)] = StandardNormal.sample(&mut rng);
        }
    }
    let mut s = a * a.transpose() + Matrix6::identity();
    for r in 0..6 {
        for c in 0..6 {
            s[(r, c)] *= scales[r] * scales[c];
        }
    }
    let (d, fallback) = regularize::covariance_factor(&s);
    assert!(!fallback);
    let h = 0.15 * regularize::h_opt(600);
    // The filter's own path: the fused factor (no drift noise here) and the
    // column-major jitter, on particles far from the speed cap and the floors.
    let l = regularize::fused_factor(h, &d, [0.0; 6]);
    let rows: [[f64; 6]; 6] = std::array::from_fn(|r| std::array::from_fn(|c| l[(r, c)]));
    let n = 200_000;
    let eps: Vec<f64> = (0..6 * n)
        .map(|_| StandardNormal.sample(&mut rng))
        .collect();
    let offset = [0.0, 0.0, 0.0, 0.0, 1.0e6, 1.0e3];
    // Every particle resampled from one source particle at `offset`.
    let src: [Vec<f64>; 6] = std::array::from_fn(|k| vec![offset[k]; 1]);
    let idx = vec![0u32; n];
    let mut cols: [Vec<f64>; 6] = std::array::from_fn(|_| vec![0.0; n]);
    let [c0, c1, c2, c3, c4, c5] = &mut cols;
    regularize::resample_jitter(
        &rows,
        std::array::from_fn(|c| &eps[c * n..(c + 1) * n]),
        &idx,
        std::array::from_fn(|k| &src[k][..]),
        [c0, c1, c2, c3, c4, c5],
        regularize::JitterLimits {
            max_speed_mps: f64::INFINITY,
            zi_floor_m: 0.0,
            wstar_floor_mps: 0.0,
        },
    );
    let mut acc = Matrix6::<f64>::zeros();
    // Particle i is row i across the six columns.
    #[allow(clippy::needless_range_loop)]
    for i in 0..n {
        let x: [f64; 6] = std::array::from_fn(|k| cols[k][i] - offset[k]);
        for r in 0..6 {
            for c in 0..6 {
                acc[(r, c)] += x[r] * x[c];
            }
        }
    }
    acc /= n as f64;
    let want = s * (h * h);
    for r in 0..6 {
        for c in 0..6 {
            // Monte Carlo σ of a covariance entry: √((S_rr S_cc + S_rc²)/n) h².
            let sd = ((want[(r, r)] * want[(c, c)] + want[(r, c)].powi(2)) / n as f64).sqrt();
            assert!(
                (acc[(r, c)] - want[(r, c)]).abs() < 5.0 * sd,
                "({r},{c}): {} vs {}",
                acc[(r, c)],
                want[(r, c)]
            );
        }
    }
}

#[test]
fn covariance_fallback_for_a_collapsed_cloud() {
    let (d, fallback) = regularize::covariance_factor(&Matrix6::zeros());
    assert!(fallback);
    assert!(d.iter().all(|v| v.is_finite()));
    assert!((d[(0, 0)] - regularize::COV_FLOOR[0]).abs() < 1e-12);
    let mut bad = Matrix6::identity();
    bad[(2, 3)] = f64::NAN;
    let (d, fallback) = regularize::covariance_factor(&bad);
    assert!(fallback && d.iter().all(|v| v.is_finite()));
}

#[test]
fn injection_rises_when_likelihood_drops_and_falls_back() {
    // Over eight seeds, not one: the settled injection level (averaged over the last
    // 10 s) is a noisy figure of a few per cent whose spread across seeds (≈ 0 to
    // 0.07, 1 in 8 seeds above 0.05) is as wide as its level, so a bound on one seed
    // tests the seed, not the filter. The median over the seeds is stable (≈ 0.02 to
    // 0.04 whatever the normal generator's stream).
    let (mut quiet, mut peak, mut after) = (Vec::new(), Vec::new(), Vec::new());
    for seed in 1..=8u64 {
        let cfg = config(EstimatorKind::Rapf, 600);
        let syn = SyntheticConfig::default();
        let mut f = ThermalFilter::new(&cfg, syn.mass_kg, seed);
        let mut s = SyntheticStream::new(syn);
        let mut phase = |secs: f64, offset: f64| {
            let mut inj = Vec::new();
            for _ in 0..(secs * 50.0) as usize {
                let mut x = s.sample();
                x.energy.energy_rate_w += offset;
                if let Some(e) = f.handle(&x.energy, &x.nav) {
                    inj.push(e.injected_fraction);
                }
            }
            inj
        };
        let settled = phase(120.0, 0.0);
        let q = settled[settled.len() - 50..].iter().sum::<f64>() / 50.0;
        // The measurements stop matching any hypothesis: a constant +150 W offset.
        let bad = phase(4.0, 150.0);
        let p = bad.iter().cloned().fold(0.0, f64::max);
        let back = phase(90.0, 0.0);
        let a = back[back.len() - 50..].iter().sum::<f64>() / 50.0;
        assert!(
            p > 0.2,
            "seed {seed}: injection must rise when the likelihood drops: {p}"
        );
        // Re-acquisition from the injected cloud takes a few passes.
        assert!(a < p / 5.0, "seed {seed}: and fall back: {a} (peak {p})");
        quiet.push(q);
        peak.push(p);
        after.push(a);
    }
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        0.5 * (v[v.len() / 2 - 1] + v[v.len() / 2])
    };
    let (q, a) = (median(&mut quiet), median(&mut after));
    assert!(q < 0.05, "median settled injection {q}: {quiet:?}");
    assert!(a < 0.05, "median injection after recovery {a}: {after:?}");
}

#[test]
fn bad_measurements_are_rejected_and_never_poison_the_state() {
    let cfg = config(EstimatorKind::Rapf, 300);
    let syn = SyntheticConfig::stationary_circle();
    let mut f = ThermalFilter::new(&cfg, syn.mass_kg, 4);
    let mut s = SyntheticStream::new(syn);
    let mut rejected = 0;
    let mut last = None;
    for k in 0..3000 {
        let mut x = s.sample();
        match k % 7 {
            1 => x.energy.energy_rate_w = f64::NAN,
            2 => x.nav.position_ned_m[0] = f64::INFINITY,
            3 => x.nav.position_ned_m[2] = 5.0, // below ground
            4 => x.energy.energy_rate_w = 1.0e6,
            _ => {}
        }
        if (1..=4).contains(&(k % 7)) {
            rejected += 1;
        }
        if let Some(e) = f.handle(&x.energy, &x.nav) {
            assert_eq!(e.rejected_measurements, rejected, "counted at the update");
            let j = serde_json::to_string(&e).unwrap();
            assert!(!j.contains("null") && !j.contains("NaN"), "{j}");
            assert!(e.trust.is_finite() && (0.0..=1.0).contains(&e.trust));
            last = Some(e);
        }
    }
    assert_eq!(f.rejected_measurements(), rejected);
    let e = last.unwrap();
    // Still converges on the good 3/7 of the data, as well as the circle allows (the
    // 45 m of `stationary_thermal_on_a_fixed_circle_converges_within_45_m`; with 300
    // particles after 60 s, seeds 0..12 end 6–58 m off, median 20 m, this one 19.6 m;
    // the generation disc is 300 m).
    let d = e.state_mean[0].hypot(e.state_mean[1]);
    assert!(d < 45.0, "error {d}");
    // Time going backwards is refused.
    let mut x = s.sample();
    x.energy.header.sim_time_ns = 0;
    assert!(f.handle(&x.energy, &x.nav).is_none());
    assert_eq!(f.rejected_measurements(), rejected + 1);
}

#[test]
fn cloud_is_decimated_and_normalised() {
    let cfg = config(EstimatorKind::Rapf, 1000);
    let syn = SyntheticConfig::stationary_circle();
    let mut f = ThermalFilter::new(&cfg, syn.mass_kg, 4);
    let mut out = Vec::new();
    f.cloud(100, &mut out);
    assert!(out.is_empty(), "no cloud before the first measurement");
    let mut s = SyntheticStream::new(syn);
    for _ in 0..500 {
        let x = s.sample();
        f.handle(&x.energy, &x.nav);
    }
    f.cloud(300, &mut out);
    assert!(out.len() <= 300 && out.len() >= 250, "{}", out.len());
    let total: f64 = out.iter().map(|p| p.weight).sum();
    assert!((total - 1.0).abs() < 1e-9);
}

/// A bootstrap PF on `x' = a x + q`, `z = x + r` (scalar, Gaussian) against the
/// Kalman filter: the machinery (normalise, low-variance resampling) must reproduce the
/// exact posterior mean within Monte Carlo error.
#[test]
fn bootstrap_pf_matches_kalman_on_linear_gaussian_model() {
    let (a, q_sd, r_sd) = (0.95f64, 1.0f64, 2.0f64);
    let n = 20_000;
    let mut rng = Pcg64Mcg::seed_from_u64(3);
    let normal = |rng: &mut Pcg64Mcg| -> f64 { StandardNormal.sample(rng) };
    // Truth and measurements.
    let mut x_true = 0.0;
    let zs: Vec<f64> = (0..60)
        .map(|_| {
            x_true = a * x_true + q_sd * normal(&mut rng);
            x_true + r_sd * normal(&mut rng)
        })
        .collect();
    // Kalman filter, prior N(0, 4).
    let (mut m, mut p) = (0.0, 4.0);
    // PF.
    let mut xs: Vec<f64> = (0..n).map(|_| 2.0 * normal(&mut rng)).collect();
    let mut next = vec![0.0; n];
    let (mut la, ls) = (vec![0.0; n], vec![1.0 / r_sd; n]);
    let mut w = vec![0.0; n];
    let mut idx = vec![0u32; n];
    let mut worst_z = 0.0f64;
    for &z in &zs {
        m *= a;
        p = a * a * p + q_sd * q_sd;
        let k = p / (p + r_sd * r_sd);
        m += k * (z - m);
        p *= 1.0 - k;
        for (x, l) in xs.iter_mut().zip(la.iter_mut()) {
            *x = a * *x + q_sd * normal(&mut rng);
            let nu = (z - *x) / r_sd;
            *l = -0.5 * nu * nu;
        }
        resample::normalise(&la, &ls, &mut w).unwrap();
        let pf_mean: f64 = xs.iter().zip(&w).map(|(x, w)| x * w).sum();
        let ess = resample::effective_sample_size(&w);
        // Monte Carlo standard error of the weighted mean ≈ √(P / ESS).
        let se = (p / ess).sqrt();
        worst_z = worst_z.max((pf_mean - m).abs() / se);
        resample::low_variance(&w, rng.random(), &mut idx);
        for (o, &i) in next.iter_mut().zip(&idx) {
            *o = xs[i as usize];
        }
        std::mem::swap(&mut xs, &mut next);
    }
    // 60 steps; resampling noise accumulates a little beyond the one-step error.
    assert!(
        worst_z < 4.5,
        "PF mean off the Kalman mean by {worst_z:.2} standard errors"
    );
}

#[test]
fn noise_scale_is_kebab_case_and_both_forms_run() {
    use updraft_interfaces::NoiseScale;
    assert_eq!(
        serde_json::from_str::<NoiseScale>("\"prediction\"").unwrap(),
        NoiseScale::Prediction
    );
    assert_eq!(
        serde_json::to_string(&NoiseScale::Measurement).unwrap(),
        "\"measurement\""
    );
    assert_eq!(FilterConfig::default().noise_scale, NoiseScale::Measurement);
    // Both forms converge on the random passes and differ from each other.
    let mut last = Vec::new();
    for ns in [NoiseScale::Prediction, NoiseScale::Measurement] {
        let cfg = FilterConfig {
            noise_scale: ns,
            ..config(EstimatorKind::Rapf, 600)
        };
        let out = run(&cfg, SyntheticConfig::default(), 3, 150.0);
        let (e, t) = out.last().unwrap();
        assert!(error_m(e, t) < 20.0, "{ns:?}: {}", error_m(e, t));
        last.push(e.state_mean);
    }
    assert_ne!(last[0], last[1]);
}

/// `filter.adaptive_noise` on a thermal gustier than the likelihood assumes (strength
/// gain σ 0.3 against K1 = 0.1): the widened σ keeps single poor updates from reading
/// as a lost thermal, so fewer particles are injected (measured: 0.058 against 0.082
/// of the cloud per update) and the estimate is closer (median 9.2 m against 11.5 m
/// from 150 s on). Four filter seeds × 300 s on the random-pass stream.
#[test]
fn adaptive_noise_injects_less_on_a_gusty_thermal_and_still_converges() {
    let syn = || {
        let mut s = SyntheticConfig::default();
        s.noise.gain_sigma = 0.3;
        s
    };
    let figures = |adaptive: bool| {
        // Every injected particle drawn from the priors: the injection rate is then the
        // adaptive noise's alone (renewals around the lift fit a gusty thermal better
        // whatever the noise, and would blur the comparison).
        let cfg = FilterConfig {
            adaptive_noise: adaptive,
            lift_proposal: 0.0,
            ..config(EstimatorKind::Rapf, 600)
        };
        let (mut injected, mut n, mut errors) = (0.0, 0usize, Vec::new());
        for seed in 0..4 {
            for (e, t) in run(&cfg, syn(), seed, 300.0) {
                injected += e.injected_fraction;
                n += 1;
                if e.header.sim_time_s() >= 150.0 {
                    errors.push(error_m(&e, &t));
                }
            }
        }
        (
            injected / n as f64,
            updraft_interfaces::stats::median(&errors).unwrap(),
        )
    };
    let (inj_off, err_off) = figures(false);
    let (inj_on, err_on) = figures(true);
    let msg = format!(
        "mean injected fraction off {inj_off:.4} / on {inj_on:.4}; median error off {err_off:.1} m / on {err_on:.1} m"
    );
    eprintln!("{msg}");
    assert!(inj_on < 0.8 * inj_off, "{msg}");
    assert!(err_on < err_off && err_on < 12.0, "{msg}");
}

#[test]
fn a_cloud_that_hears_no_thermal_stays_in_its_domain() {
    use updraft_thermal_rapf::filter::{DOMAIN_RANGE_M, WSTAR_CEILING_MPS, ZI_CEILING_M};
    // 30 min on a circle at the origin with the only thermal 20 km away and 5 W of
    // sensor noise: nothing to hear. Regularization alone grows a cloud's variance by
    // 1 + h² per update (RPF: e^49 over these 9 000 updates); the domain bounds it.
    let mut syn = SyntheticConfig::stationary_circle();
    syn.thermal.x_m = 20_000.0;
    syn.energy_noise_w = 5.0;
    for kind in [
        EstimatorKind::Rpf,
        EstimatorKind::Rapf,
        EstimatorKind::Pf,
        EstimatorKind::Apf,
    ] {
        let out = run(&config(kind, 300), syn.clone(), 3, 1800.0);
        assert!(out.len() > 8_900, "{kind:?}: {}", out.len());
        let mut regenerated = 0.0;
        for (e, _) in &out {
            let m = e.state_mean;
            // The aircraft stays within 120 m of the origin.
            assert!(
                m[0].hypot(m[1]) < DOMAIN_RANGE_M + 120.0,
                "{kind:?} at {}: {m:?}",
                e.header.sim_time_ns
            );
            assert!(
                m[4] <= ZI_CEILING_M && m[5] <= WSTAR_CEILING_MPS,
                "{kind:?}: {m:?}"
            );
            regenerated += e.injected_fraction;
        }
        if kind == EstimatorKind::Rpf {
            assert!(regenerated > 0.0, "RPF's cloud reached the domain's edge");
        }
    }
}

/// A measurement at `t_s` of an aircraft at `pos` (north, east, height) flying at
/// `va` m/s along `yaw` in a wind `wind` (north, east), measuring `ea` W.
fn measurement(
    t_s: f64,
    pos: [f64; 3],
    yaw: f64,
    va: f64,
    wind: [f64; 2],
    ea: f64,
) -> (updraft_interfaces::EnergyRate, updraft_interfaces::NavState) {
    let header = updraft_interfaces::Header {
        sim_time_ns: (t_s * 1e9).round() as u64,
        ..Default::default()
    };
    let nav = updraft_interfaces::NavState {
        header,
        position_ned_m: [pos[0], pos[1], -pos[2]],
        velocity_ned_mps: [va * yaw.cos() + wind[0], va * yaw.sin() + wind[1], 0.0],
        euler_rad: [0.0, 0.0, yaw],
        body_rates_radps: [0.0; 3],
    };
    let energy = updraft_interfaces::EnergyRate {
        header,
        energy_rate_w: ea,
        airspeed_mps: va,
        ..Default::default()
    };
    (energy, nav)
}

#[test]
fn drift_prior_wind_generates_drifts_around_the_on_board_wind() {
    // An aircraft at 28 m/s in a 7 m/s wind: the cloud generated at the first update
    // has the wind's drift (σ 1 m/s a component), above the default cap of 6 m/s; the
    // uniform prior's is centred on 0 and capped at 6.
    let wind = [5.0, -5.0];
    let first_cloud = |cfg: &FilterConfig| {
        let mut f = ThermalFilter::new(cfg, 2.5, 3);
        let (e, n) = measurement(0.0, [0.0, 0.0, 800.0], 1.0, 28.0, wind, 50.0);
        assert!(f.handle(&e, &n).is_some());
        let mut cloud = Vec::new();
        f.cloud(usize::MAX, &mut cloud);
        let n = cloud.len() as f64;
        let mean =
            |g: fn(&updraft_interfaces::Particle) -> f64| cloud.iter().map(g).sum::<f64>() / n;
        let (mu, mv) = (mean(|p| p.u_mps), mean(|p| p.v_mps));
        let su = (cloud.iter().map(|p| (p.u_mps - mu).powi(2)).sum::<f64>() / n).sqrt();
        let fastest = cloud
            .iter()
            .map(|p| p.u_mps.hypot(p.v_mps))
            .fold(0.0, f64::max);
        (mu, mv, su, fastest)
    };
    let mut cfg = config(EstimatorKind::Rapf, 2000);
    cfg.drift_prior = updraft_interfaces::DriftPrior::Wind;
    cfg.max_drift_mps = 12.0;
    let (mu, mv, su, fastest) = first_cloud(&cfg);
    assert!(
        (mu - wind[0]).hypot(mv - wind[1]) < 0.1,
        "drift ({mu:.2}, {mv:.2}) against the wind {wind:?}"
    );
    assert!((su - 1.0).abs() < 0.1, "σ {su:.2}");
    assert!(fastest <= 12.0 + 1e-9 && fastest > 6.0, "{fastest}");
    let (mu, mv, _, fastest) = first_cloud(&config(EstimatorKind::Rapf, 2000));
    assert!(mu.hypot(mv) < 0.3, "uniform prior: ({mu:.2}, {mv:.2})");
    assert!(fastest <= 6.0 + 1e-9, "{fastest}");
}

#[test]
fn time_rate_basis_is_the_update_basis_at_the_update_rate_and_keeps_time_constants() {
    // Every 0.2 s (the update period at 5 Hz) both bases give the same estimates, bit
    // for bit; with a fix every 8 s the time basis forgets a bad stretch 40 times as
    // fast per update, so its trust recovers where the update basis' lingers.
    let run = |cfg: &FilterConfig, dt: f64, n: usize| {
        let mut f = ThermalFilter::new(cfg, 2.5, 9);
        let mut out = Vec::new();
        for k in 0..n {
            let t = dt * k as f64;
            let a = t * 0.2;
            let pos = [100.0 * a.sin(), -100.0 * a.cos(), 600.0];
            // 40 W everywhere: a measurement the cloud mostly cannot explain, then 0.
            let ea = if k < n / 2 { 40.0 } else { 0.0 };
            let (e, nav) = measurement(t, pos, a, 20.0, [0.0; 2], ea);
            if let Some(mut e) = f.handle(&e, &nav) {
                e.update_time_us = 0.0;
                out.push(e);
            }
        }
        out
    };
    let upd = config(EstimatorKind::Rapf, 300);
    let mut time = upd.clone();
    time.rate_basis = updraft_interfaces::RateBasis::Time;
    assert_eq!(run(&upd, 0.2, 200), run(&time, 0.2, 200));
    let (a, b) = (run(&upd, 8.0, 40), run(&time, 8.0, 40));
    assert_eq!(a.len(), b.len());
    assert_ne!(a, b, "8 s apart, the bases differ");
}

/// A tight orbit inside the core (radius 25 m, the true zi 890 m): the measurements fix
/// the centre updraft and say little of zi, so a free walk lets the regularized cloud's
/// zi diffuse up to ≈ 4 800 m (a flatter, wider thermal fits the lap as well); the
/// prior test holds it near 3 200 m. (The centre error is no better for it: 5 m free,
/// 7–14 m tested over these seeds; `docs/RESULTS.md`.)
#[test]
fn the_prior_test_slows_the_run_away_of_zi_on_a_tight_orbit() {
    let syn = SyntheticConfig {
        thermal: updraft_models::ThermalState::new(0.0, 0.0, 890.0, 1.82),
        path: updraft_thermal_rapf::synthetic::Path::Circle {
            centre_x_m: 0.0,
            centre_y_m: 0.0,
            radius_m: 25.0,
        },
        start: [-25.0, 0.0, 300.0, std::f64::consts::FRAC_PI_2],
        ..SyntheticConfig::stationary_circle()
    };
    for seed in [1, 2, 3] {
        // The mean estimated zi over the last 50 s of 400 s.
        let zi_end = |on: bool| {
            let cfg = FilterConfig {
                prior_invariant_walk: on,
                ..config(EstimatorKind::Rapf, 600)
            };
            let out = run(&cfg, syn.clone(), seed, 400.0);
            let tail = &out[out.len() - 250..];
            tail.iter().map(|(e, _)| e.state_mean[4]).sum::<f64>() / tail.len() as f64
        };
        let (free, tested) = (zi_end(false), zi_end(true));
        assert!(free > 4000.0, "seed {seed}: the free walk's zi {free:.0} m");
        assert!(
            tested < free - 1000.0,
            "seed {seed}: {tested:.0} m against {free:.0} m"
        );
        assert!(tested > 890.0, "seed {seed}: {tested:.0} m");
    }
}
