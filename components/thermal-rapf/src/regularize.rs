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

/// Weighted moments of a struct-of-arrays particle set, from one pass.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Moments {
    /// Weighted mean of the states.
    pub mean: Vector6<f64>,
    /// Weighted covariance of the states (`Σ w (x − m)(x − m)ᵀ / Σ w`).
    pub cov: Matrix6<f64>,
    /// Weighted means of the extra per-particle quantities.
    pub extra_mean: [f64; 3],
    /// `Σ w²` (for the effective sample size `1 / Σ w²` of normalised weights).
    pub sum_w2: f64,
}

/// Independent partial sums of the reductions: they break the add latency chain and
/// let the compiler use vector registers; the summation order is fixed, so the result
/// is deterministic.
const LANES: usize = 4;

#[inline(always)]
fn lanes_sum(acc: [f64; LANES]) -> f64 {
    (acc[0] + acc[1]) + (acc[2] + acc[3])
}

/// `Σ xᵢ`, in [`LANES`] partial sums (a fixed order: deterministic).
#[inline(always)]
pub fn sum(x: &[f64]) -> f64 {
    let mut acc = [0.0; LANES];
    let c = x.chunks_exact(LANES);
    let r = c.remainder();
    for c in c {
        for l in 0..LANES {
            acc[l] += c[l];
        }
    }
    for x in r {
        acc[0] += x;
    }
    lanes_sum(acc)
}

/// `Σ wᵢ xᵢ`.
#[inline(always)]
fn wsum(w: &[f64], x: &[f64]) -> f64 {
    let x = &x[..w.len()];
    let mut acc = [0.0; LANES];
    let (wc, xc) = (w.chunks_exact(LANES), x.chunks_exact(LANES));
    let (wr, xr) = (wc.remainder(), xc.remainder());
    for (wc, xc) in wc.zip(xc) {
        for l in 0..LANES {
            acc[l] += wc[l] * xc[l];
        }
    }
    for (w, x) in wr.iter().zip(xr) {
        acc[0] += w * x;
    }
    lanes_sum(acc)
}

/// `Σ wᵢ (aᵢ − ma)(bᵢ − mb)`.
#[inline(always)]
fn wcov(w: &[f64], a: &[f64], ma: f64, b: &[f64], mb: f64) -> f64 {
    let (a, b) = (&a[..w.len()], &b[..w.len()]);
    let mut acc = [0.0; LANES];
    let (wc, ac, bc) = (
        w.chunks_exact(LANES),
        a.chunks_exact(LANES),
        b.chunks_exact(LANES),
    );
    let (wr, ar, br) = (wc.remainder(), ac.remainder(), bc.remainder());
    for ((wc, ac), bc) in wc.zip(ac).zip(bc) {
        for l in 0..LANES {
            acc[l] += wc[l] * (ac[l] - ma) * (bc[l] - mb);
        }
    }
    for ((w, a), b) in wr.iter().zip(ar).zip(br) {
        acc[0] += w * (a - ma) * (b - mb);
    }
    lanes_sum(acc)
}

multiversion! {
/// Weighted moments of `cols[k][i]` (state `k` of particle `i`) and of three extra
/// per-particle quantities, weights `w` (normalised or not). Two passes (means, then
/// centred products) for accuracy, each a set of short vectorisable reductions over
/// contiguous columns.
pub fn weighted_moments(cols: [&[f64]; NX], extra: [&[f64]; 3], w: &[f64]) -> Moments {
    let wtot = sum(w);
    let inv = if wtot > 0.0 { 1.0 / wtot } else { 0.0 };
    let mut mean = Vector6::zeros();
    for k in 0..NX {
        mean[k] = wsum(w, cols[k]) * inv;
    }
    let mut cov = Matrix6::zeros();
    for a in 0..NX {
        for b in a..NX {
            let v = wcov(w, cols[a], mean[a], cols[b], mean[b]) * inv;
            cov[(a, b)] = v;
            cov[(b, a)] = v;
        }
    }
    Moments {
        mean,
        cov,
        extra_mean: extra.map(|e| wsum(w, e) * inv),
        sum_w2: wsum(w, w) * inv * inv,
    }
}
}

/// Weighted mean and covariance of a struct-of-arrays particle set
/// (`cols[k][i]` = state `k` of particle `i`), weights `w` (one pass, see
/// [`weighted_moments`]).
pub fn weighted_mean_cov(cols: [&[f64]; NX], w: &[f64]) -> (Vector6<f64>, Matrix6<f64>) {
    let m = weighted_moments(cols, [w, w, w], w);
    (m.mean, m.cov)
}

/// The factor `L` (lower triangular) of the fused per-particle noise
/// `h² D Dᵀ + diag(q)`: the regularization jitter plus independent process noise of
/// variance `q[k]` on state `k` (the drift noise of this update, the `zi`, `w*` walk of
/// the next interval), in one draw of six normals. With `q = 0` it is `h D`. If the
/// sum has no Cholesky factor (`h = 0`, where this is exact, or rounding), `h D` with
/// the rows of the noisy states replaced by the diagonal `√(q + h² (DDᵀ)ᵢᵢ)` (their
/// variances kept, their correlations dropped).
pub fn fused_factor(h: f64, d: &Matrix6<f64>, q: [f64; NX]) -> Matrix6<f64> {
    let hd = d * h;
    if q.iter().all(|&v| v <= 0.0) {
        return hd;
    }
    let mut c = hd * hd.transpose();
    for (k, &v) in q.iter().enumerate() {
        c[(k, k)] += v.max(0.0);
    }
    if c.iter().all(|v| v.is_finite())
        && let Some(ch) = c.cholesky()
    {
        return ch.l();
    }
    let mut l = hd;
    for k in (0..NX).filter(|&k| q[k] > 0.0) {
        for j in 0..NX {
            l[(k, j)] = 0.0;
        }
        l[(k, k)] = c[(k, k)].max(0.0).sqrt();
    }
    l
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

multiversion! {
/// `x += L ε` for every particle (`l` lower triangular as rows), then the drift speed
/// capped at `max_speed` by scaling and `zi`, `w*` reflected above their floors, with
/// the normals column-major: `eps[c * n + i]` is normal `c` of
/// particle `i` (`n` particles). Contiguous columns
/// let the loop run 4-wide (the particle-major layout does not vectorise: each lane
/// would need a stride-6 gather). This is the filter's path.
#[allow(clippy::too_many_arguments)]
pub fn jitter_columns(
    l: &[[f64; NX]; NX],
    eps: &[f64],
    cols: [&mut [f64]; NX],
    max_speed: f64,
    zi_floor: f64,
    ws_floor: f64,
) {
    let [x, y, u, v, zi, ws] = cols;
    let n = x.len();
    let (y, u, v, zi, ws) = (&mut y[..n], &mut u[..n], &mut v[..n], &mut zi[..n], &mut ws[..n]);
    let eps = &eps[..NX * n];
    let (e0, rest) = eps.split_at(n);
    let (e1, rest) = rest.split_at(n);
    let (e2, rest) = rest.split_at(n);
    let (e3, rest) = rest.split_at(n);
    let (e4, e5) = rest.split_at(n);
    let max2 = max_speed * max_speed;
    // One particle; inlined into a fixed loop over four particles (below), which the
    // compiler packs into 4-wide vectors (the plain loop vectoriser gives up here).
    let one = |e: [f64; NX], p: [&mut f64; NX]| {
        let j = |r: usize| {
            let mut s = 0.0;
            for c in 0..r + 1 {
                s += l[r][c] * e[c];
            }
            s
        };
        let [x, y, u, v, zi, ws] = p;
        *x += j(0);
        *y += j(1);
        let (a, b) = (*u + j(2), *v + j(3));
        let s2 = a * a + b * b;
        // Both sides computed, then selected: a branch here blocks the vectoriser.
        let cap = max_speed / s2.sqrt();
        let k = if s2 > max2 { cap } else { 1.0 };
        *u = a * k;
        *v = b * k;
        let z = *zi + j(4);
        let zr = (2.0 * zi_floor - z).max(zi_floor);
        *zi = if z < zi_floor { zr } else { z };
        let w = *ws + j(5);
        let wr = (2.0 * ws_floor - w).max(ws_floor);
        *ws = if w < ws_floor { wr } else { w };
    };
    let n4 = n - n % 4;
    let (x4, _) = x[..n4].as_chunks_mut::<4>();
    let (y4, _) = y[..n4].as_chunks_mut::<4>();
    let (u4, _) = u[..n4].as_chunks_mut::<4>();
    let (v4, _) = v[..n4].as_chunks_mut::<4>();
    let (z4, _) = zi[..n4].as_chunks_mut::<4>();
    let (w4, _) = ws[..n4].as_chunks_mut::<4>();
    let ec: [&[[f64; 4]]; NX] = [e0, e1, e2, e3, e4, e5].map(|e| e[..n4].as_chunks::<4>().0);
    for q in 0..n4 / 4 {
        // `one` for four particles, each step a loop over the four lanes (the form
        // the compiler packs into vectors); the same operations in the same order.
        // `0..r + 1`, not `0..=r`: an inclusive range is not unrolled.
        let e: [[f64; 4]; NX] = std::array::from_fn(|c| ec[c][q]);
        let mut jr = [[0.0; 4]; NX];
        for (r, jrow) in jr.iter_mut().enumerate() {
            for (k, jk) in jrow.iter_mut().enumerate() {
                let mut s = 0.0;
                for c in 0..r + 1 {
                    s += l[r][c] * e[c][k];
                }
                *jk = s;
            }
        }
        let (xq, yq, uq, vq, zq, wq) = (
            &mut x4[q], &mut y4[q], &mut u4[q], &mut v4[q], &mut z4[q], &mut w4[q],
        );
        for k in 0..4 {
            xq[k] += jr[0][k];
            yq[k] += jr[1][k];
            let (a, b) = (uq[k] + jr[2][k], vq[k] + jr[3][k]);
            let s2 = a * a + b * b;
            let cap = max_speed / s2.sqrt();
            let f = if s2 > max2 { cap } else { 1.0 };
            uq[k] = a * f;
            vq[k] = b * f;
            let z = zq[k] + jr[4][k];
            let zr = (2.0 * zi_floor - z).max(zi_floor);
            zq[k] = if z < zi_floor { zr } else { z };
            let w = wq[k] + jr[5][k];
            let wr = (2.0 * ws_floor - w).max(ws_floor);
            wq[k] = if w < ws_floor { wr } else { w };
        }
    }
    for i in n4..n {
        one(
            [e0[i], e1[i], e2[i], e3[i], e4[i], e5[i]],
            [&mut x[i], &mut y[i], &mut u[i], &mut v[i], &mut zi[i], &mut ws[i]],
        );
    }
}
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `x += L ε` for every particle (`l` lower triangular as rows, `eps` six standard
    /// normals per particle, particle-major), then the drift speed capped at `max_speed`
    /// by scaling and `zi`, `w*` reflected above their floors: the plain particle-major
    /// statement of what [`jitter_columns`] computes, kept as its test oracle.
    #[allow(clippy::too_many_arguments)]
    fn jitter_all(
        l: &[[f64; NX]; NX],
        eps: &[f64],
        cols: [&mut [f64]; NX],
        max_speed: f64,
        zi_floor: f64,
        ws_floor: f64,
    ) {
        let [x, y, u, v, zi, ws] = cols;
        let n = x.len();
        let (y, u, v, zi, ws) = (
            &mut y[..n],
            &mut u[..n],
            &mut v[..n],
            &mut zi[..n],
            &mut ws[..n],
        );
        let eps = &eps[..NX * n];
        for i in 0..n {
            let e = &eps[NX * i..NX * i + NX];
            let j = |r: usize| {
                let mut s = 0.0;
                for c in 0..=r {
                    s += l[r][c] * e[c];
                }
                s
            };
            x[i] += j(0);
            y[i] += j(1);
            let (a, b) = (u[i] + j(2), v[i] + j(3));
            let s2 = a * a + b * b;
            let k = if s2 > max_speed * max_speed {
                max_speed / s2.sqrt()
            } else {
                1.0
            };
            u[i] = a * k;
            v[i] = b * k;
            let z = zi[i] + j(4);
            zi[i] = if z < zi_floor {
                (2.0 * zi_floor - z).max(zi_floor)
            } else {
                z
            };
            let w = ws[i] + j(5);
            ws[i] = if w < ws_floor {
                (2.0 * ws_floor - w).max(ws_floor)
            } else {
                w
            };
        }
    }

    #[test]
    fn jitter_columns_equals_jitter_all_on_transposed_normals() {
        let n = 37; // not a multiple of the vector width
        let l: [[f64; NX]; NX] = std::array::from_fn(|r| {
            std::array::from_fn(|c| {
                if c <= r {
                    0.3 + r as f64 - 0.2 * c as f64
                } else {
                    0.0
                }
            })
        });
        // Normals large enough that the cap and both floors are hit.
        let e = |c: usize, i: usize| ((c * 7 + i * 13) % 23) as f64 / 3.0 - 3.5;
        let by_particle: Vec<f64> = (0..n * NX).map(|k| e(k % NX, k / NX)).collect();
        let by_column: Vec<f64> = (0..n * NX).map(|k| e(k / n, k % n)).collect();
        let init = |k: usize| -> Vec<f64> { (0..n).map(|i| (k + i) as f64 * 0.5).collect() };
        let mut a: [Vec<f64>; NX] = std::array::from_fn(init);
        let mut b: [Vec<f64>; NX] = std::array::from_fn(init);
        let [a0, a1, a2, a3, a4, a5] = &mut a;
        jitter_all(&l, &by_particle, [a0, a1, a2, a3, a4, a5], 6.0, 2.0, 0.5);
        let [b0, b1, b2, b3, b4, b5] = &mut b;
        jitter_columns(&l, &by_column, [b0, b1, b2, b3, b4, b5], 6.0, 2.0, 0.5);
        assert_eq!(a, b);
        assert!(
            a[2].iter()
                .zip(&a[3])
                .any(|(u, v)| (u * u + v * v - 36.0).abs() < 1e-9)
        );
        assert!(a[4].iter().all(|&z| z >= 2.0) && a[5].iter().all(|&w| w >= 0.5));
    }
}
