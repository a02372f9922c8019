//! Regularization (Ristic et al., *Beyond the Kalman Filter*, §3.5.3): after
//! resampling, every particle is moved by `h · D ε`, `ε ~ N(0, I)`, where `D Dᵀ = S`
//! is the weighted empirical covariance of the particles before resampling and
//! `h = G · hopt`, `hopt = (4 / ((nx + 2) N))^(1/(nx+4))`.
//!
//! The covariance factor is the Cholesky factor of `S` (nalgebra, on the stack).
//! **Fallback** when `S` is not positive definite (a collapsed cloud, a state with no
//! spread, or rounding): `S + diag(floor²)` is tried, with the per-state floors of
//! [`COV_FLOOR`] (1 m, 1 m, 0.05 m/s, 0.05 m/s, 5 m, 0.01 m/s — well below any spread
//! that matters, so the jitter stays alive but negligible); if that still fails (a NaN
//! slipped in), the diagonal `D = diag(√max(Sᵢᵢ, floorᵢ²))`. Each fallback is counted.

use nalgebra::{Matrix6, Vector6};

/// Number of states `nx`.
pub const NX: usize = 6;

/// Standard deviations added to the diagonal of `S` when it is not positive definite.
pub const COV_FLOOR: [f64; NX] = [1.0, 1.0, 0.05, 0.05, 5.0, 0.01];

/// `hopt = (4 / ((nx + 2) N))^(1/(nx + 4))` for `nx = 6`: `(1/(2N))^0.1`.
pub fn h_opt(n: usize) -> f64 {
    let nx = NX as f64;
    (4.0 / ((nx + 2.0) * n.max(1) as f64)).powf(1.0 / (nx + 4.0))
}

/// Weighted mean and covariance of a struct-of-arrays particle set
/// (`cols[k][i]` = state `k` of particle `i`), normalised weights `w`. Two passes
/// (mean, then centred products) for accuracy.
pub fn weighted_mean_cov(cols: [&[f64]; NX], w: &[f64]) -> (Vector6<f64>, Matrix6<f64>) {
    let mut mean = Vector6::zeros();
    for k in 0..NX {
        mean[k] = cols[k].iter().zip(w).map(|(x, wi)| x * wi).sum();
    }
    // Upper triangle, accumulated per pair in a tight loop over particles.
    let mut cov = Matrix6::zeros();
    for a in 0..NX {
        let (ca, ma) = (cols[a], mean[a]);
        for b in a..NX {
            let (cb, mb) = (cols[b], mean[b]);
            let mut s = 0.0;
            for i in 0..w.len() {
                s += w[i] * (ca[i] - ma) * (cb[i] - mb);
            }
            cov[(a, b)] = s;
            cov[(b, a)] = s;
        }
    }
    (mean, cov)
}

/// The lower-triangular factor `D` with `D Dᵀ = S` (or the documented fallback), and
/// whether the fallback was used.
pub fn covariance_factor(s: &Matrix6<f64>) -> (Matrix6<f64>, bool) {
    if s.iter().all(|v| v.is_finite())
        && let Some(c) = s.cholesky()
    {
        return (c.l(), false);
    }
    let mut floored = *s;
    for (k, f) in COV_FLOOR.iter().enumerate() {
        floored[(k, k)] += f * f;
    }
    if floored.iter().all(|v| v.is_finite())
        && let Some(c) = floored.cholesky()
    {
        return (c.l(), true);
    }
    let mut d = Matrix6::zeros();
    for (k, f) in COV_FLOOR.iter().enumerate() {
        let v = s[(k, k)];
        let v = if v.is_finite() { v.max(f * f) } else { f * f };
        d[(k, k)] = v.sqrt();
    }
    (d, true)
}

/// `x + h · D ε` for one particle: `d` lower triangular, `eps` standard normal.
#[inline(always)]
pub fn jitter(x: &mut [f64; NX], h: f64, d: &Matrix6<f64>, eps: &[f64; NX]) {
    for r in 0..NX {
        let mut s = 0.0;
        for c in 0..=r {
            s += d[(r, c)] * eps[c];
        }
        x[r] += h * s;
    }
}
