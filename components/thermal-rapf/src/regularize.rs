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

use crate::simd::{F64x4, Real, Wide};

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

/// `Σ xᵢ`, in four partial sums (a fixed order: deterministic).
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
    acc.sum()
}

/// Particles per block of [`MomentSums::add`]: a block's 10 input and 6 centred
/// columns take 8 KiB, so the passes over a block run in the L1 cache and the set is
/// read from memory once, whatever N is (64 measured fastest of 64, 128, 256: at
/// N = 10 000, 39 µs against 72 µs for 32 whole-set passes).
pub const MOMENT_BLOCK: usize = 64;

/// Running weighted moments of a particle set, fed block by block (in any number of
/// calls, in a fixed order: deterministic). Each block's mean and centred products are
/// computed in two passes over the block (accurate: no large-offset cancellation), and
/// the blocks are combined by the pairwise update of Chan, Golub & LeVeque (1979):
/// with `δ = m_b − m_a`, `W = W_a + W_b`: `m = m_a + δ W_b / W`,
/// `M2 = M2_a + M2_b + δ δᵀ W_a W_b / W`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MomentSums {
    /// `Σ w`.
    w: f64,
    /// `Σ w²`.
    w2: f64,
    /// The weighted mean of the states so far.
    mean: [f64; NX],
    /// `Σ w (x − mean)(x − mean)ᵀ`, upper triangle (`m2[a][b]`, `b ≥ a`).
    m2: [[f64; NX]; NX],
    /// `Σ w e` of the extra quantities.
    extra: [f64; 3],
}

impl Default for MomentSums {
    fn default() -> Self {
        Self::new()
    }
}

impl MomentSums {
    /// No particle yet.
    pub const fn new() -> Self {
        MomentSums {
            w: 0.0,
            w2: 0.0,
            mean: [0.0; NX],
            m2: [[0.0; NX]; NX],
            extra: [0.0; 3],
        }
    }

    /// Adds the particles `cols[k][i]`, extra quantities `extra[j][i]` and weights
    /// `w[i]` (finite, ≥ 0; normalised or not), `i < w.len()`.
    pub fn add(&mut self, cols: [&[f64]; NX], extra: [&[f64]; 3], w: &[f64]) {
        add_blocks(self, cols, extra, w);
    }

    /// The moments of everything added (zeros if the weights sum to 0).
    pub fn finish(&self) -> Moments {
        let inv = if self.w > 0.0 { 1.0 / self.w } else { 0.0 };
        let mut cov = Matrix6::zeros();
        for a in 0..NX {
            for b in a..NX {
                let v = self.m2[a][b] * inv;
                cov[(a, b)] = v;
                cov[(b, a)] = v;
            }
        }
        let mean = if self.w > 0.0 {
            Vector6::from(self.mean)
        } else {
            Vector6::zeros()
        };
        Moments {
            mean,
            cov,
            extra_mean: self.extra.map(|e| e * inv),
            sum_w2: self.w2 * inv * inv,
        }
    }
}

/// A block's column as vectors of [`LANES`].
type Lanes = [[f64; LANES]; MOMENT_BLOCK / LANES];

/// The block of `c` starting at `at`, as vectors.
#[inline(always)]
fn block_at(c: &[f64], at: usize) -> &Lanes {
    let b: &[f64; MOMENT_BLOCK] = c[at..at + MOMENT_BLOCK].try_into().expect("one block");
    b.as_chunks::<LANES>().0.try_into().expect("whole vectors")
}

dispatch_lanes! {
/// [`MomentSums::add`]: AVX where the CPU has AVX2, else the portable lanes (the same
/// operations: bit-identical).
fn add_blocks(s: &mut MomentSums, cols: [&[f64]; NX], extra: [&[f64]; 3], w: &[f64]) = add_blocks_in
}

/// [`add_blocks`] in lanes `V`, block by block of [`MOMENT_BLOCK`]; a last partial
/// block is copied into zero-weight padding (it adds nothing), so the block kernel has
/// fixed trip counts.
#[inline(always)]
fn add_blocks_in<V: F64x4>(s: &mut MomentSums, cols: [&[f64]; NX], extra: [&[f64]; 3], w: &[f64]) {
    let n = w.len();
    let full = n / MOMENT_BLOCK;
    for b in 0..full {
        let at = b * MOMENT_BLOCK;
        add_block::<V>(
            s,
            cols.map(|c| block_at(c, at)),
            extra.map(|c| block_at(c, at)),
            block_at(w, at),
        );
    }
    let rest = full * MOMENT_BLOCK..n;
    if !rest.is_empty() {
        // One zeroed buffer filled in place (the columns, the three extras, the
        // weights): `cols.map(pad)` would return (and copy) each padded array by value.
        let mut pad = [[0.0; MOMENT_BLOCK]; NX + 3 + 1];
        for (p, c) in pad.iter_mut().zip(cols.iter().chain(&extra).chain([&w])) {
            p[..rest.len()].copy_from_slice(&c[rest.clone()]);
        }
        let (pc, pe) = pad.split_at(NX);
        add_block::<V>(
            s,
            std::array::from_fn(|k| block_at(&pc[k], 0)),
            std::array::from_fn(|j| block_at(&pe[j], 0)),
            block_at(&pe[3], 0),
        );
    }
}

/// One block into `s`: its weighted sums, its centred products (two passes over the
/// block, in the L1 cache), then combined with what came before.
#[inline(always)]
fn add_block<V: F64x4>(s: &mut MomentSums, x: [&Lanes; NX], e: [&Lanes; 3], w: &Lanes) {
    const Q: usize = MOMENT_BLOCK / LANES;
    // Pass 1: Σ w, Σ w², Σ w x, Σ w e.
    let mut aw = V::zero();
    let mut aw2 = V::zero();
    let mut ax = [V::zero(); NX];
    let mut ae = [V::zero(); 3];
    for q in 0..Q {
        let wq = V::load(&w[q]);
        aw = aw.add(wq);
        aw2 = aw2.add(wq.mul(wq));
        for k in 0..NX {
            ax[k] = ax[k].add(wq.mul(V::load(&x[k][q])));
        }
        for j in 0..3 {
            ae[j] = ae[j].add(wq.mul(V::load(&e[j][q])));
        }
    }
    let wb = aw.sum();
    s.w2 += aw2.sum();
    for (sum, acc) in s.extra.iter_mut().zip(ae) {
        *sum += acc.sum();
    }
    if wb <= 0.0 || !wb.is_finite() {
        return;
    }
    let inv = 1.0 / wb;
    let mb: [f64; NX] = std::array::from_fn(|k| ax[k].sum() * inv);
    // Pass 2: the centred columns, then row by row (the row index a constant, so its
    // accumulators stay in registers) `Σ w d_a d_b`, b ≥ a.
    // Written once, element by element, without zeroing it first (a memset per
    // block, ≈ 1 % of a 10 000-particle update; `array::from_fn` would hide the
    // vector operations in closures the AVX code cannot inline).
    let mut d = std::mem::MaybeUninit::<[Lanes; NX]>::uninit();
    let dp = d.as_mut_ptr().cast::<[f64; LANES]>();
    for k in 0..NX {
        let m = V::splat(mb[k]);
        for (q, xq) in x[k].iter().enumerate() {
            // SAFETY: `k Q + q < NX Q`, the number of `[f64; LANES]` in `d`.
            unsafe { dp.add(k * Q + q).write(V::load(xq).sub(m).to_array()) };
        }
    }
    // SAFETY: every one of the NX Q entries was written just above. (A reference: a
    // move would copy the block.)
    let d = unsafe { d.assume_init_ref() };
    let m2b = [
        m2_row::<V, 0>(w, d),
        m2_row::<V, 1>(w, d),
        m2_row::<V, 2>(w, d),
        m2_row::<V, 3>(w, d),
        m2_row::<V, 4>(w, d),
        m2_row::<V, 5>(w, d),
    ];
    // Combine with what came before (Chan et al.).
    if s.w > 0.0 {
        let wt = s.w + wb;
        let f = wb / wt;
        let g = s.w * f;
        let delta: [f64; NX] = std::array::from_fn(|k| mb[k] - s.mean[k]);
        for a in 0..NX {
            for b in a..NX {
                s.m2[a][b] += m2b[a][b] + delta[a] * delta[b] * g;
            }
            s.mean[a] += delta[a] * f;
        }
        s.w = wt;
    } else {
        s.mean = mb;
        s.m2 = m2b;
        s.w = wb;
    }
}

/// Row `A` of a block's centred products: `Σ w d_A d_b` for `b ≥ A` (0 below).
#[inline(always)]
fn m2_row<V: F64x4, const A: usize>(w: &Lanes, d: &[Lanes; NX]) -> [f64; NX] {
    let mut acc = [V::zero(); NX];
    for q in 0..MOMENT_BLOCK / LANES {
        let wda = V::load(&w[q]).mul(V::load(&d[A][q]));
        for b in A..NX {
            acc[b] = acc[b].add(wda.mul(V::load(&d[b][q])));
        }
    }
    std::array::from_fn(|b| if b >= A { acc[b].sum() } else { 0.0 })
}

/// Weighted moments of `cols[k][i]` (state `k` of particle `i`) and of three extra
/// per-particle quantities, weights `w` (finite, ≥ 0; normalised or not): one
/// [`MomentSums`] over the whole set.
pub fn weighted_moments(cols: [&[f64]; NX], extra: [&[f64]; 3], w: &[f64]) -> Moments {
    let mut s = MomentSums::new();
    s.add(cols, extra, w);
    s.finish()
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

/// Limits applied after the jitter: the drift speed is capped at `max_speed_mps` by
/// scaling, `zi` and `w*` are reflected above their floors.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JitterLimits {
    /// Drift speed cap, m/s.
    pub max_speed_mps: f64,
    /// Floor of `zi`, m.
    pub zi_floor_m: f64,
    /// Floor of `w*`, m/s.
    pub wstar_floor_mps: f64,
}

dispatch_wide! {
/// Resampling and regularization in one pass: output particle `m` is source particle
/// `idx[m]` moved by `L ε_m` (`l` lower triangular, as rows; `eps[c][m]` normal `c` of
/// output `m`), then `limits` applied. Every column of `dst` and `eps` has
/// `idx.len()` entries, every source column the same length (panics otherwise); an
/// index beyond the source is clamped to its last particle.
///
/// Explicit vectors (eight lanes with AVX-512, four with AVX2 or portable; the same
/// bits on every path), the source particles gathered. Fusing the copy into the jitter saves a
/// write and a read of the whole set.
pub fn resample_jitter(
    l: &[[f64; NX]; NX],
    eps: [&[f64]; NX],
    idx: &[u32],
    src: [&[f64]; NX],
    dst: [&mut [f64]; NX],
    limits: JitterLimits,
) = resample_jitter_in
}

/// One particle's (or four lanes') jitter and limits: `p + L e`, capped and floored.
#[inline(always)]
fn jitter_one<R: Real>(l: &[[R; NX]; NX], e: [R; NX], p: [R; NX], lim: &[R; 5]) -> [R; NX] {
    let [max_speed, max2, one, zi_floor, ws_floor] = *lim;
    let j = |r: usize| {
        // From 0, in the order c = 0..=r (the oracle's order: the same bits).
        let mut s = R::splat(0.0);
        for c in 0..r + 1 {
            s = s.add(l[r][c].mul(e[c]));
        }
        s
    };
    let (u, v) = cap_speed(p[2].add(j(2)), p[3].add(j(3)), max_speed, max2, one);
    [
        p[0].add(j(0)),
        p[1].add(j(1)),
        u,
        v,
        reflect_above(p[4].add(j(4)), zi_floor),
        reflect_above(p[5].add(j(5)), ws_floor),
    ]
}

/// `x` reflected above `lo` (`2 lo − x`, at least `lo`, where `x < lo`), lane by lane;
/// the filter's scalar rule too (`R = f64`).
#[inline(always)]
pub fn reflect_above<R: Real>(x: R, lo: R) -> R {
    let r = lo.add(lo).sub(x).pick_max(lo);
    lo.select_gt(x, r, x)
}

/// The speed of `(a, b)` capped at `max` (`max2 = max²`, `one = 1`) by scaling, lane by
/// lane; the filter's scalar rule too (`R = f64`). The square root and division only
/// where a lane is over the cap (rare; they are the slowest operations of the jitter);
/// `× 1` in the other lanes, the same bits.
#[inline(always)]
pub fn cap_speed<R: Real>(a: R, b: R, max: R, max2: R, one: R) -> (R, R) {
    let s2 = a.mul(a).add(b.mul(b));
    if !s2.any_gt(max2) {
        return (a, b);
    }
    let k = s2.select_gt(max2, max.div(s2.sqrt()), one);
    (a.mul(k), b.mul(k))
}

/// [`resample_jitter`] in lanes `V`, the remainder one by one.
#[inline(always)]
fn resample_jitter_in<V: Wide>(
    l: &[[f64; NX]; NX],
    eps: [&[f64]; NX],
    idx: &[u32],
    src: [&[f64]; NX],
    dst: [&mut [f64]; NX],
    limits: JitterLimits,
) {
    let n = idx.len();
    if n == 0 {
        return;
    }
    // One length for every source column, so one clamp per index covers all.
    let len = src[0].len();
    assert!(
        len > 0 && len <= i32::MAX as usize && src.iter().all(|c| c.len() == len),
        "resample from an empty or ragged set"
    );
    let last = (len - 1) as u32;
    let lim = [
        limits.max_speed_mps,
        limits.max_speed_mps * limits.max_speed_mps,
        1.0,
        limits.zi_floor_m,
        limits.wstar_floor_mps,
    ];
    let eps = eps.map(|e| &e[..n]);
    let [d0, d1, d2, d3, d4, d5] = dst;
    let mut dst = [d0, d1, d2, d3, d4, d5].map(|d| &mut d[..n]);
    let lv: [[V; NX]; NX] = l.map(|row| row.map(V::splat));
    let limv = lim.map(V::splat);
    // Room for the widest lanes (AVX-512: 8).
    const { assert!(V::N <= 8) };
    let mut clamped = [0u32; 8];
    let full = n - n % V::N;
    for m in (0..full).step_by(V::N) {
        for (c, &i) in clamped.iter_mut().zip(&idx[m..m + V::N]) {
            *c = i.min(last);
        }
        let e: [V; NX] = std::array::from_fn(|c| V::load_from(&eps[c][m..]));
        // SAFETY: every index ≤ last < len = every column's length ≤ 2³¹, and
        // `clamped` holds 8 ≥ N of them.
        let p: [V; NX] = std::array::from_fn(|k| unsafe { V::gather_from(src[k], &clamped) });
        let out = jitter_one(&lv, e, p, &limv);
        for (dk, ok) in dst.iter_mut().zip(out) {
            ok.store_to(&mut dk[m..]);
        }
    }
    for m in full..n {
        let i = idx[m].min(last) as usize;
        let e: [f64; NX] = std::array::from_fn(|c| eps[c][m]);
        let p: [f64; NX] = std::array::from_fn(|k| src[k][i]);
        let out = jitter_one(l, e, p, &lim);
        for (dk, ok) in dst.iter_mut().zip(out) {
            dk[m] = ok;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `x += L ε` for every particle (`l` lower triangular as rows, `eps` six standard
    /// normals per particle, particle-major), then the drift speed capped at `max_speed`
    /// by scaling and `zi`, `w*` reflected above their floors: the plain particle-major
    /// statement of what [`resample_jitter`] computes after the copy, kept as its test
    /// oracle.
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

    /// A particle set far from the origin with a small spread, zero weights among
    /// them, and a length that is not a multiple of the block.
    fn moment_set(n: usize) -> (Vec<Vec<f64>>, Vec<Vec<f64>>, Vec<f64>) {
        let h = |i: usize, k: usize| ((i * 7919 + k * 104_729) % 1000) as f64 / 1000.0 - 0.5;
        let cols = (0..NX)
            .map(|k| {
                (0..n)
                    .map(|i| 1.0e5 * (k + 1) as f64 + (k + 1) as f64 * h(i, k) + 0.3 * h(i, 0))
                    .collect()
            })
            .collect();
        let extra = (0..3)
            .map(|j| (0..n).map(|i| 50.0 + h(i, j + 7)).collect())
            .collect();
        let w = (0..n)
            .map(|i| {
                if i % 5 == 3 || (130..200).contains(&i) {
                    0.0
                } else {
                    0.5 + h(i, 11)
                }
            })
            .collect();
        (cols, extra, w)
    }

    /// The textbook two passes over the whole set, in plain `f64`.
    fn two_pass(cols: &[Vec<f64>], extra: &[Vec<f64>], w: &[f64]) -> Moments {
        let wt: f64 = w.iter().sum();
        let mean: [f64; NX] =
            std::array::from_fn(|k| cols[k].iter().zip(w).map(|(x, w)| x * w).sum::<f64>() / wt);
        let mut cov = Matrix6::zeros();
        for a in 0..NX {
            for b in 0..NX {
                cov[(a, b)] = (0..w.len())
                    .map(|i| w[i] * (cols[a][i] - mean[a]) * (cols[b][i] - mean[b]))
                    .sum::<f64>()
                    / wt;
            }
        }
        Moments {
            mean: Vector6::from(mean),
            cov,
            extra_mean: std::array::from_fn(|j| {
                extra[j].iter().zip(w).map(|(x, w)| x * w).sum::<f64>() / wt
            }),
            sum_w2: w.iter().map(|w| w * w).sum::<f64>() / (wt * wt),
        }
    }

    #[test]
    fn blocked_moments_match_two_passes_and_both_lane_paths_agree() {
        for n in [1, 3, MOMENT_BLOCK, 1000, 10_007] {
            let (cols, extra, w) = moment_set(n);
            let c: [&[f64]; NX] = std::array::from_fn(|k| &cols[k][..]);
            let e: [&[f64]; 3] = std::array::from_fn(|j| &extra[j][..]);
            let got = weighted_moments(c, e, &w);
            let want = two_pass(&cols, &extra, &w);
            // Spreads of ~0.1–1 m at 1e5–6e5 m from the origin: a one-pass Σ x² would
            // lose ~11 digits here; the centred blocks keep ~1e-9 relative.
            for a in 0..NX {
                assert!(
                    (got.mean[a] - want.mean[a]).abs() < 1e-9 * want.mean[a].abs(),
                    "n {n} mean {a}"
                );
                for b in 0..NX {
                    let scale = (want.cov[(a, a)] * want.cov[(b, b)]).sqrt().max(1e-300);
                    assert!(
                        (got.cov[(a, b)] - want.cov[(a, b)]).abs() <= 1e-9 * scale,
                        "n {n} cov ({a},{b}): {} vs {}",
                        got.cov[(a, b)],
                        want.cov[(a, b)]
                    );
                }
            }
            for j in 0..3 {
                assert!((got.extra_mean[j] - want.extra_mean[j]).abs() < 1e-12 * 50.0);
            }
            assert!((got.sum_w2 - want.sum_w2).abs() < 1e-12 * want.sum_w2);
            // The dispatched path (AVX where available) and the portable lanes: the
            // same bits.
            let mut portable = MomentSums::new();
            add_blocks_in::<[f64; LANES]>(&mut portable, c, e, &w);
            assert_eq!(portable.finish(), got, "n {n}");
        }
        // All weights zero: zeros, no NaN.
        let (cols, extra, _) = moment_set(100);
        let c: [&[f64]; NX] = std::array::from_fn(|k| &cols[k][..]);
        let e: [&[f64]; 3] = std::array::from_fn(|j| &extra[j][..]);
        let m = weighted_moments(c, e, &[0.0; 100]);
        assert!(m.mean.iter().chain(m.cov.iter()).all(|&v| v == 0.0) && m.sum_w2 == 0.0);
    }

    #[test]
    fn resample_jitter_equals_copy_then_jitter_all() {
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
        let by_column: Vec<Vec<f64>> = (0..NX).map(|c| (0..n).map(|i| e(c, i)).collect()).collect();
        // A resampling with repeats and skips (non-decreasing, as low-variance gives).
        let idx: Vec<u32> = (0..n as u32).map(|m| (m / 2) * 2 + (m % 3) / 2).collect();
        let src: [Vec<f64>; NX] =
            std::array::from_fn(|k| (0..n).map(|i| (k + i) as f64 * 0.5).collect());
        let mut a: [Vec<f64>; NX] =
            std::array::from_fn(|k| idx.iter().map(|&i| src[k][i as usize]).collect());
        let [a0, a1, a2, a3, a4, a5] = &mut a;
        jitter_all(&l, &by_particle, [a0, a1, a2, a3, a4, a5], 6.0, 2.0, 0.5);
        let limits = JitterLimits {
            max_speed_mps: 6.0,
            zi_floor_m: 2.0,
            wstar_floor_mps: 0.5,
        };
        let eps: [&[f64]; NX] = std::array::from_fn(|c| &by_column[c][..]);
        let srcs: [&[f64]; NX] = std::array::from_fn(|k| &src[k][..]);
        let mut b: [Vec<f64>; NX] = std::array::from_fn(|_| vec![0.0; n]);
        let [b0, b1, b2, b3, b4, b5] = &mut b;
        resample_jitter(&l, eps, &idx, srcs, [b0, b1, b2, b3, b4, b5], limits);
        assert_eq!(a, b);
        let mut c: [Vec<f64>; NX] = std::array::from_fn(|_| vec![0.0; n]);
        let [c0, c1, c2, c3, c4, c5] = &mut c;
        resample_jitter_in::<[f64; 4]>(&l, eps, &idx, srcs, [c0, c1, c2, c3, c4, c5], limits);
        assert_eq!(a, c);
        // The AVX2 lanes explicitly (the dispatch takes AVX-512 where there is one).
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx2") {
            #[target_feature(enable = "avx2")]
            fn avx2(
                l: &[[f64; NX]; NX],
                eps: [&[f64]; NX],
                idx: &[u32],
                src: [&[f64]; NX],
                dst: [&mut [f64]; NX],
                limits: JitterLimits,
            ) {
                resample_jitter_in::<crate::simd::Avx>(l, eps, idx, src, dst, limits)
            }
            let mut c: [Vec<f64>; NX] = std::array::from_fn(|_| vec![0.0; n]);
            let [c0, c1, c2, c3, c4, c5] = &mut c;
            // SAFETY: AVX2 is available (checked just above).
            unsafe { avx2(&l, eps, &idx, srcs, [c0, c1, c2, c3, c4, c5], limits) };
            assert_eq!(a, c);
        }
        assert!(
            a[2].iter()
                .zip(&a[3])
                .any(|(u, v)| (u * u + v * v - 36.0).abs() < 1e-9)
        );
        assert!(a[4].iter().all(|&z| z >= 2.0) && a[5].iter().all(|&w| w >= 0.5));
    }
}
