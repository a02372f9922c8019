//! The Metropolis test that makes the `zi`, `w*` walk leave the Gamma priors invariant.
//!
//! A symmetric random walk on a static parameter has no stationary law: where the
//! likelihood is flat in that parameter it diffuses without bound, and the reflection
//! at the floor pushes it up. On a tight orbit inside the core no measurement tells a
//! 2 000 m `zi` from a 4 000 m one, and the regularized cloud, whose jitter scales with
//! its own spread, drifted from 900 m to 4 600 m in one traced flight
//! (`docs/RESULTS.md`). Under this test a move `(zi, w*) → (zi′, w*′)` (the walk's, or
//! the regularization jitter's) is kept with probability `min(1, π(zi′, w*′) / π(zi,
//! w*))`, `π` the product of the two Gamma priors, and undone otherwise (both values
//! together; the position and drift moves stay). The walk's stationary law is then the
//! prior: where the measurements say nothing, the cloud forgets towards what the
//! region's climatology calls likely, not towards ever higher `zi`; where they do, the
//! likelihood dominates as before (a prior ratio over one 5 m step is ≈ 1).
//!
//! Used by RPF/RAPF where `filter.prior_invariant_walk` is set (off by default: it costs
//! the soaring loop's centring, and with the lift proposal no longer lifts the
//! climatology campaign's lock; undoing the whole 6-state move instead of `zi`, `w*`
//! alone did no better; `docs/RESULTS.md`).

use crate::fastmath;

/// A Gamma law's log-density up to its constant: `(k − 1) ln x − x / θ` (shape `k`,
/// scale `θ`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GammaLog {
    k_minus_1: f64,
    inv_scale: f64,
}

impl GammaLog {
    /// The Gamma law of this mean and shape (both > 0; the caller checks).
    pub fn new(mean: f64, shape: f64) -> Self {
        GammaLog {
            k_minus_1: shape - 1.0,
            inv_scale: shape / mean,
        }
    }

    /// `ln π(x1) − ln π(x0)`, both > 0.
    #[inline(always)]
    pub fn log_ratio(self, x1: f64, x0: f64) -> f64 {
        self.log_ratio_given(ln_ratio(x1, x0), x1, x0)
    }

    /// [`GammaLog::log_ratio`] given `ln (x1 / x0)`.
    #[inline(always)]
    fn log_ratio_given(self, ln_x1_x0: f64, x1: f64, x0: f64) -> f64 {
        self.k_minus_1 * ln_x1_x0 - (x1 - x0) * self.inv_scale
    }
}

/// Where the series of [`ln_ratio`] holds: `|t| ≤ 0.17`, a step of up to 40 % of the
/// value (every walk and jitter step but those next to a floor).
pub const SERIES_T_MAX: f64 = 0.17;

/// `ln (x1 / x0)` for `x1, x0 > 0`: `2 atanh t`, `t = (x1 − x0) / (x1 + x0)`, by its
/// series where `|t| ≤` [`SERIES_T_MAX`] ([`ln_ratio_series`]), else [`fastmath::ln`].
#[inline(always)]
pub fn ln_ratio(x1: f64, x0: f64) -> f64 {
    let (ln, t) = ln_ratio_series(x1, x0);
    if t.abs() > SERIES_T_MAX {
        return fastmath::ln(x1 / x0);
    }
    ln
}

/// The series of [`ln_ratio`] and its `t`, without a branch (so a loop over
/// particles vectorises): `2 (t + t³/3 + … + t¹³/13)`, first omitted term `2 t¹⁵/15`,
/// < 4e-13 where `|t| ≤` [`SERIES_T_MAX`]; beyond it the caller must not use it.
#[inline(always)]
pub fn ln_ratio_series(x1: f64, x0: f64) -> (f64, f64) {
    let t = (x1 - x0) / (x1 + x0);
    let t2 = t * t;
    let t4 = t2 * t2;
    let p = (2.0 + t2 * (2.0 / 3.0))
        + t4 * ((2.0 / 5.0 + t2 * (2.0 / 7.0))
            + t4 * ((2.0 / 9.0 + t2 * (2.0 / 11.0)) + t4 * (2.0 / 13.0)));
    (t * p, t)
}

/// The test over the two priors, `zi` (m) and `w*` (m/s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PriorTest {
    /// The `zi` prior.
    pub zi: GammaLog,
    /// The `w*` prior.
    pub wstar: GammaLog,
}

impl PriorTest {
    /// Whether the move `(z0, w0) → (z1, w1)` is kept, `u` drawing a uniform in [0, 1)
    /// (only for a move towards less likely values: one towards likelier ones always
    /// is). A NaN never is.
    #[inline(always)]
    pub fn keep(&self, z0: f64, w0: f64, z1: f64, w1: f64, u: impl FnOnce() -> f64) -> bool {
        keep_log_ratio(self.log_ratio(z1, z0, w1, w0), u)
    }

    /// `ln π(z1, w1) − ln π(z0, w0)`.
    #[inline(always)]
    pub fn log_ratio(&self, z1: f64, z0: f64, w1: f64, w0: f64) -> f64 {
        self.zi.log_ratio(z1, z0) + self.wstar.log_ratio(w1, w0)
    }

    /// [`PriorTest::log_ratio`] by the series alone, and the larger `|t|` of the two
    /// (the result holds where that is ≤ [`SERIES_T_MAX`]): branch-free, for a first
    /// pass over the particles.
    #[inline(always)]
    pub fn log_ratio_series(&self, z1: f64, z0: f64, w1: f64, w0: f64) -> (f64, f64) {
        let (lz, tz) = ln_ratio_series(z1, z0);
        let (lw, tw) = ln_ratio_series(w1, w0);
        let lr = self.zi.log_ratio_given(lz, z1, z0) + self.wstar.log_ratio_given(lw, w1, w0);
        (lr, tz.abs().max(tw.abs()))
    }
}

/// The Metropolis rule on a log prior ratio `lr`: keep with probability `min(1, e^lr)`,
/// `u` drawing a uniform in [0, 1) only where `lr < 0`. A NaN is never kept (it fails
/// both comparisons).
#[inline(always)]
pub fn keep_log_ratio(lr: f64, u: impl FnOnce() -> f64) -> bool {
    lr >= 0.0 || (lr < 0.0 && u() < fastmath::exp(lr))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_distr::{Distribution, Normal};
    use rand_pcg::Pcg64Mcg;

    fn test() -> PriorTest {
        PriorTest {
            zi: GammaLog::new(1401.0, 8.0),
            wstar: GammaLog::new(2.56, 8.0),
        }
    }

    #[test]
    fn ln_ratio_is_ln_on_both_branches() {
        for (x1, x0) in [
            (1.0f64, 1.0f64),
            (1401.0, 1396.0),
            (3.0, 2.0),
            (2.0, 3.0),
            (0.01, 5.0),
        ] {
            let want = (x1 / x0).ln();
            let got = ln_ratio(x1, x0);
            assert!(
                (got - want).abs() <= 1e-13 * want.abs().max(1e-3),
                "{x1} {x0}"
            );
        }
    }

    #[test]
    fn the_log_ratio_is_the_gamma_densitys() {
        let g = GammaLog::new(1401.0, 8.0);
        let theta = 1401.0 / 8.0;
        let ln_pdf = |x: f64| 7.0 * x.ln() - x / theta;
        for (x1, x0) in [(900.0, 1400.0), (4600.0, 1401.0), (1225.0, 1226.0)] {
            let want = ln_pdf(x1) - ln_pdf(x0);
            assert!((g.log_ratio(x1, x0) - want).abs() < 1e-12, "{x1} {x0}");
        }
    }

    #[test]
    fn moves_to_likelier_values_are_kept_and_nan_is_not() {
        let t = test();
        // Towards the mode ((k − 1) θ = 1226 m, 2.24 m/s) from above: always kept.
        assert!(t.keep(3000.0, 4.0, 2900.0, 3.9, || 0.999_999));
        assert!(!t.keep(1226.0, 2.24, f64::NAN, 2.24, || 0.0));
        assert!(!t.keep(1226.0, 2.24, 1226.0, f64::NAN, || 0.0));
        // A jump far into the tail is kept with the prior's ratio, here ≈ e^-10.
        let lr = t.zi.log_ratio(4600.0, 1226.0);
        assert!(lr < -9.0, "{lr}");
        assert!(!t.keep(1226.0, 2.24, 4600.0, 2.24, || 1e-3));
    }

    /// The property the test exists for: a symmetric walk under it has the prior as
    /// its stationary law (a chain started far in the tail forgets its start).
    #[test]
    fn a_walk_under_the_test_samples_the_prior() {
        let t = test();
        let mut rng = Pcg64Mcg::seed_from_u64(7);
        let step = [
            Normal::new(0.0, 150.0).unwrap(),
            Normal::new(0.0, 0.3).unwrap(),
        ];
        let (mut z, mut w) = (5000.0, 6.0);
        let (mut sz, mut sw, mut szz, mut n) = (0.0, 0.0, 0.0, 0.0);
        for i in 0..400_000 {
            let z1 = crate::regularize::reflect_above(z + step[0].sample(&mut rng), 1.0);
            let w1 = crate::regularize::reflect_above(w + step[1].sample(&mut rng), 0.01);
            if t.keep(z, w, z1, w1, || rng.random()) {
                (z, w) = (z1, w1);
            }
            if i >= 20_000 {
                sz += z;
                sw += w;
                szz += z * z;
                n += 1.0;
            }
        }
        let (mz, mw) = (sz / n, sw / n);
        let sdz = (szz / n - mz * mz).sqrt();
        // Gamma(8, 1401/8): mean 1401 m, σ 495 m; w* mean 2.56 m/s.
        assert!((mz - 1401.0).abs() < 40.0, "zi mean {mz}");
        assert!((sdz - 495.0).abs() < 40.0, "zi sd {sdz}");
        assert!((mw - 2.56).abs() < 0.08, "w* mean {mw}");
    }
}
