//! Properties of the updraft models: never NaN, the sink balances the regional flux,
//! the gradient matches a fine finite difference away from kinks.

use std::f64::consts::PI;

use proptest::prelude::*;
use updraft_models::airframe::Airframe;
use updraft_models::field::{ThermalField, ThermalState};
use updraft_models::updraft::{
    self, REFERENCE_SHAPE, RegionSink, ThermalGains, UpdraftModel, evaluate, updraft_gradient,
};

/// Any finite f64 (all magnitudes, both signs, zero, subnormals), plus values in the
/// model's working ranges (where the interesting branches are).
fn wide() -> impl Strategy<Value = f64> {
    prop_oneof![
        prop::num::f64::NORMAL | prop::num::f64::SUBNORMAL | prop::num::f64::ZERO,
        -10.0f64..10.0,
        -5000.0f64..5000.0,
        Just(0.0),
        Just(-0.0),
    ]
}

fn model() -> impl Strategy<Value = UpdraftModel> {
    prop_oneof![
        Just(UpdraftModel::AllenReference),
        Just(UpdraftModel::AllenPrinted),
        Just(UpdraftModel::Gaussian),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    #[test]
    fn never_nan(
        model in model(),
        r in wide(), dy in wide(), h in wide(), zi in wide(), wstar in wide(),
        rg in wide(), sg in wide(), n in wide(), area in wide(), with_sink in any::<bool>(),
    ) {
        let gains = ThermalGains { radius_gain: rg, strength_gain: sg };
        let sink = with_sink.then_some(RegionSink { n_thermals: n, area_m2: area });
        let s = evaluate(model, r, h, zi, wstar, gains, sink);
        for v in [s.w_mps, s.r2_m, s.r1_m, s.wc_mps, s.we_mps] {
            prop_assert!(v.is_finite(), "{s:?}");
        }
        prop_assert!((1..=7).contains(&s.shape_row));
        prop_assert!(s.r2_m >= 10.0 && s.r1_m > 0.0);
        let g = updraft_gradient(model, r, dy, h, zi, wstar, gains, sink);
        prop_assert!(g.iter().all(|v| v.is_finite()), "{g:?}");
        let p = updraft::updraft_parts(model, r, h, zi, wstar, gains);
        prop_assert!(p.up_mps.is_finite() && p.sink_weight.is_finite());
        prop_assert!(updraft::gaussian_radius_m(h, zi, wstar, gains).is_finite());
        prop_assert!(updraft::allen_reference_w(r, h, zi, wstar).is_finite());
        // check_sink never panics, whatever the sink.
        if let Some(sink) = sink {
            let _ = updraft::check_sink(zi, h, sink);
        }
    }

    #[test]
    fn never_nan_even_for_non_finite_input(
        model in model(),
        r in prop::num::f64::ANY, h in prop::num::f64::ANY, zi in prop::num::f64::ANY,
        wstar in prop::num::f64::ANY, rg in prop::num::f64::ANY, sg in prop::num::f64::ANY,
        n in prop::num::f64::ANY, area in prop::num::f64::ANY,
    ) {
        let gains = ThermalGains { radius_gain: rg, strength_gain: sg };
        let sink = Some(RegionSink { n_thermals: n, area_m2: area });
        let s = evaluate(model, r, h, zi, wstar, gains, sink);
        for v in [s.w_mps, s.r2_m, s.r1_m, s.wc_mps, s.we_mps] {
            prop_assert!(v.is_finite(), "{s:?}");
        }
        let g = updraft_gradient(model, r, r, h, zi, wstar, gains, sink);
        prop_assert!(g.iter().all(|v| v.is_finite()), "{g:?}");
    }

    #[test]
    fn field_never_nan(
        model in model(),
        x in wide(), y in wide(), h in wide(), zi in wide(), wstar in wide(),
        n in wide(), area in wide(),
    ) {
        let field = ThermalField::new(
            vec![ThermalState::new(0.0, 0.0, zi, wstar), ThermalState::new(100.0, 30.0, zi, wstar)],
            model,
            Some(RegionSink { n_thermals: n, area_m2: area }),
        );
        let s = field.updraft_at(x, y, h);
        prop_assert!(s.w_mps.is_finite() && s.gradient.iter().all(|v| v.is_finite()));
    }

    #[test]
    fn airframe_never_nan(va in -1.0e4f64..1.0e4, bank in wide(), lift in -1.0e4f64..1.0e4) {
        let a = Airframe::default();
        prop_assert!(a.sink_rate_mps(va, bank).is_finite());
        prop_assert!(a.drag_n(va, lift).is_finite());
        prop_assert!(a.lift_coefficient(va, lift).is_finite());
        prop_assert!(a.sink_rate_mps(va, bank) >= 0.0);
    }
}

/// Composite Simpson on `[a, b]` with `n` (even) intervals.
fn simpson(f: impl Fn(f64) -> f64, a: f64, b: f64, n: usize) -> f64 {
    if b <= a {
        return 0.0;
    }
    let h = (b - a) / n as f64;
    let mut s = f(a) + f(b);
    for j in 1..n {
        s += if j % 2 == 1 { 4.0 } else { 2.0 } * f(a + j as f64 * h);
    }
    s * h / 3.0
}

/// Fluxes (m³/s) over one thermal's share of the region, the disc of area `A/N`.
struct Fluxes {
    /// Net flux of `w` with the sink.
    net: f64,
    /// Updraft flux: integral of the positive part of the sink-free `w`.
    updraft: f64,
    /// The model's own imbalance: the sink-free net flux (bell and ring) minus the flux
    /// the sink is designed to cancel, `π r̄² w̄ (1 - swd)` (Allen's trapezoid).
    intrinsic: f64,
    sink: RegionSink,
}

fn fluxes(zi: f64, wstar: f64, h: f64, n: f64, covered: f64) -> Fluxes {
    let rbar = updraft::mean_radius_m(h, zi);
    let wbar = updraft::mean_updraft_mps(h, zi, wstar);
    let area = n * PI * rbar * rbar / covered;
    let sink = RegionSink::new(n, area).unwrap();
    let g = ThermalGains::UNIT;
    let s0 = updraft::allen_reference(0.0, h, zi, wstar, g, Some(sink));
    let (r1, r2) = (s0.r1_m, s0.r2_m);
    let r_region = (area / (n * PI)).sqrt();
    assert!(r_region > 2.0 * r2);
    let w = |r: f64| updraft::allen_reference(r, h, zi, wstar, g, Some(sink)).w_mps * r;
    // w jumps at r1 (the sink blend) and is exactly we beyond 2 r2.
    let net = 2.0 * PI * (simpson(w, 0.0, r1, 2000) + simpson(w, r1, 2.0 * r2, 8000))
        + s0.we_mps * PI * (r_region * r_region - 4.0 * r2 * r2);
    let w2 = |r: f64| updraft::allen_reference_w(r, h, zi, wstar);
    let updraft = 2.0 * PI * simpson(|r| w2(r).max(0.0) * r, 0.0, 2.0 * r2, 10_000);
    let f2 = 2.0 * PI * simpson(|r| w2(r) * r, 0.0, 2.0 * r2, 10_000);
    let zeta = h / zi;
    let swd = if zeta > 0.5 && zeta <= 0.9 {
        2.5 * (zeta - 0.5)
    } else {
        0.0
    };
    Fluxes {
        net,
        updraft,
        intrinsic: f2 - PI * rbar * rbar * wbar * (1.0 - swd),
        sink,
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    /// With the sink on, the region's net flux is within 5 % of the updraft flux once
    /// the model's own imbalance is set aside (the sink cancels the flux it is designed
    /// to cancel), and within 10 % in all.
    #[test]
    fn sink_balances_regional_flux(
        zi in 500.0f64..3000.0,
        wstar in 0.5f64..5.0,
        zeta in 0.1f64..0.9,
        n in 1u32..10,
        covered in 0.001f64..0.05,
    ) {
        let f = fluxes(zi, wstar, zeta * zi, n as f64, covered);
        prop_assert!(updraft::check_sink(zi, zeta * zi, f.sink).is_ok());
        prop_assert!(f.updraft > 0.0);
        let balance = (f.net - f.intrinsic) / f.updraft;
        prop_assert!(balance.abs() <= 0.05, "sink balance error {balance}");
        prop_assert!(f.net.abs() <= 0.10 * f.updraft, "net/updraft {}", f.net / f.updraft);
    }
}

#[test]
fn regional_flux_figures() {
    // Worst ratios to the updraft flux over a grid, per covered fraction At/A.
    for covered in [0.001, 0.01, 0.05, 0.1, 0.2] {
        let (mut worst_net, mut worst_balance, mut worst_intrinsic) = (0.0f64, 0.0f64, 0.0f64);
        for zi in [500.0, 800.0, 1401.0, 2000.0, 3000.0] {
            for k in 1..=40 {
                let zeta = 0.1 + 0.02 * k as f64;
                if zeta >= 0.9 {
                    break;
                }
                let f = fluxes(zi, 2.56, zeta * zi, 1.0, covered);
                let pick = |worst: &mut f64, v: f64| {
                    if v.abs() > worst.abs() {
                        *worst = v
                    }
                };
                pick(&mut worst_net, f.net / f.updraft);
                pick(&mut worst_balance, (f.net - f.intrinsic) / f.updraft);
                pick(&mut worst_intrinsic, f.intrinsic / f.updraft);
            }
        }
        println!(
            "At/A = {covered}: worst net/updraft {worst_net:+.4}, \
             sink balance error {worst_balance:+.4}, model's own imbalance {worst_intrinsic:+.4}"
        );
        if covered <= 0.05 {
            assert!(worst_balance.abs() <= 0.05);
            assert!(worst_net.abs() <= 0.10);
        }
    }
    // Without the sink the net flux is the updraft's (ζ < 0.5: no ring): clearly positive.
    let f = fluxes(1401.0, 2.56, 300.0, 1.0, 0.01);
    let w = |r: f64| updraft::allen_reference_w(r, 300.0, 1401.0, 2.56) * r;
    let net_no_sink = 2.0 * PI * simpson(w, 0.0, 300.0, 20_000);
    assert!((net_no_sink - f.updraft).abs() < 1e-3 * f.updraft);
}

/// Distances (m) near which the model's `w(r)` has a kink or jump.
fn radial_kinks(model: UpdraftModel, s: &updraft::UpdraftSample) -> Vec<f64> {
    let (r1, r2) = (s.r1_m, s.r2_m);
    let row = s.shape_row as usize - 1;
    let [k1, _, k3, _] = REFERENCE_SHAPE[row];
    match model {
        UpdraftModel::AllenReference => {
            // The bell's zero (found by bisection), |ρ + k3| = 0, r1, ρ = 1, ρ = 2.
            let bell = |rho: f64| {
                let [k1, k2, k3, k4] = REFERENCE_SHAPE[row];
                1.0 / (1.0 + (k1 * (rho + k3).abs()).powf(k2)) + k4 * rho
            };
            let (mut lo, mut hi) = (0.9, 1.2);
            for _ in 0..60 {
                let mid = 0.5 * (lo + hi);
                if bell(mid) > 0.0 { lo = mid } else { hi = mid }
            }
            // The centre is a cusp too: the bell depends on |ρ + k3|, whose slope at
            // ρ = 0 is not 0.
            vec![0.0, lo * r2, -k3 * r2, r1, r2, 2.0 * r2]
        }
        UpdraftModel::AllenPrinted => vec![0.0, -k3 / k1 * r2, r1, r2, 2.0 * r2],
        UpdraftModel::Gaussian => vec![],
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(3000))]

    /// Away from kinks the gradient agrees with a fine finite difference in x, y, h.
    #[test]
    fn gradient_matches_fine_difference(
        model in model(),
        zi in 300.0f64..3000.0,
        wstar in 0.5f64..5.0,
        zeta in 0.02f64..0.98,
        rfrac in 0.0f64..2.5,
        angle in 0.0f64..(2.0 * PI),
        rg in 0.5f64..2.0,
        sg in 0.5f64..2.0,
        with_sink in any::<bool>(),
    ) {
        let h = zeta * zi;
        let gains = ThermalGains { radius_gain: rg, strength_gain: sg };
        let rbar = updraft::mean_radius_m(h, zi);
        let sink = with_sink.then(|| RegionSink::new(3.0, 3.0 * PI * rbar * rbar / 0.02).unwrap());
        let s0 = evaluate(model, 0.0, h, zi, wstar, gains, sink);
        let r = rfrac * s0.r2_m;
        let (dx, dy) = (r * angle.cos(), r * angle.sin());
        // Skip points near a kink in r or in h (row switches, ζ = 0.5, 0.9, 1/1.1, 1).
        prop_assume!(radial_kinks(model, &s0).iter().all(|k| (r - k).abs() > 2.0));
        // ... and near the kinks of r2(h): the 10 m floor and r1/r2 = 0.8 from 600 m.
        let at = |h: f64| {
            let s = evaluate(model, 0.0, h, zi, wstar, gains, sink);
            (s.shape_row, s.r2_m > 10.0, s.r2_m < 600.0)
        };
        prop_assume!(at(h - 2.0) == at(h) && at(h + 2.0) == at(h));
        // ζ = 1/1.1: w̄ changes sign and the sink's clamp at 0 bites.
        prop_assume!([0.5, 0.9, 1.0 / 1.1, 1.0].iter().all(|z| ((zeta - z) * zi).abs() > 2.0));

        let w = |dx: f64, dy: f64, h: f64| evaluate(model, dx.hypot(dy), h, zi, wstar, gains, sink).w_mps;
        let e = 1e-4;
        let fine = [
            (w(dx + e, dy, h) - w(dx - e, dy, h)) / (2.0 * e),
            (w(dx, dy + e, h) - w(dx, dy - e, h)) / (2.0 * e),
            (w(dx, dy, h + e) - w(dx, dy, h - e)) / (2.0 * e),
        ];
        let g = updraft_gradient(model, dx, dy, h, zi, wstar, gains, sink);
        let scale = s0.wc_mps.abs() / s0.r2_m;
        for k in 0..3 {
            let tol = 5e-3 * (fine[k].abs() + scale) + 1e-7;
            prop_assert!((g[k] - fine[k]).abs() <= tol,
                "{model} component {k}: {g:?} vs fine {fine:?} at r {r} h {h} zi {zi}");
        }
    }
}

#[test]
fn gradient_at_the_centre_is_vertical_only() {
    for model in UpdraftModel::ALL {
        let g = updraft_gradient(
            model,
            0.0,
            0.0,
            500.0,
            1401.0,
            2.56,
            ThermalGains::UNIT,
            None,
        );
        assert_eq!(g[0], 0.0);
        assert_eq!(g[1], 0.0);
        assert!(g[2] != 0.0);
    }
    // Just off-centre the horizontal gradient points back to the centre (w peaks there).
    let g = updraft_gradient(
        UpdraftModel::AllenReference,
        3.0,
        4.0,
        500.0,
        1401.0,
        2.56,
        ThermalGains::UNIT,
        None,
    );
    assert!(g[0] < 0.0 && g[1] < 0.0);
    assert!((g[0] / g[1] - 0.75).abs() < 1e-9);
}

/// At the region's mean mixing layer (zi = 1401 m) and sparse thermals (At/A ≤ 1 %),
/// the net flux with the sink is within 5 % of the updraft flux over the working
/// heights ζ ∈ [0.15, 0.85] (measured 0.3–4.1 %). Away from the mean zi the shape-row
/// quantisation alone adds up to 7.3 % (see `regional_flux_figures`).
#[test]
fn net_flux_within_five_percent_at_the_regional_mean() {
    for covered in [0.001, 0.005, 0.01] {
        for k in 0..=70 {
            let zeta = 0.15 + 0.01 * k as f64;
            let f = fluxes(1401.0, 2.56, zeta * 1401.0, 1.0, covered);
            let ratio = f.net / f.updraft;
            assert!(
                ratio.abs() <= 0.05,
                "zeta {zeta:.2}, At/A {covered}: net/updraft {ratio:+.4}"
            );
        }
    }
}
