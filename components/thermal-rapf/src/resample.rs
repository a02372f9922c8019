//! Weights and low-variance resampling: the generic machinery of every particle
//! filter here, kept free of the thermal model so it can be checked on a
//! textbook linear-Gaussian problem against the Kalman filter (see the tests).

use crate::simd::{F64x4, Real};

/// Likelihoods below `e^LOG_WEIGHT_FLOOR ≈ 1e-30` of the best particle's (in the
/// exponent) are set to 0. Why: such a weight changes no estimate (at N = 10⁶ the
/// neglected mass is ≤ 1e-24), but weights of 1e-300 make the moment products
/// subnormal, and each subnormal operation costs ≈ 100 cycles of microcode (it
/// doubled the update time with the sharp measurement-scaled likelihood).
pub const LOG_WEIGHT_FLOOR: f64 = -69.0;

/// Turns per-particle log-likelihood parts into normalised weights, robustly.
///
/// The likelihood of particle `i` is `exp(a[i]) · s[i]` (for a Gaussian,
/// `a = −½ ν²` and `s = 1/σ`), so no logarithm is taken per particle: the exponent is
/// shifted by `max a` before `exp`, which cannot underflow every particle to zero
/// as long as the scale factors are bounded away from 0 (they are: `σ ≤ K1 |h|max + K2`).
/// Non-finite entries and those below [`LOG_WEIGHT_FLOOR`] get weight 0. On return `w` holds the normalised weights.
///
/// Returns `ln (Σ exp(a) s)`, i.e. the log of the *sum* of the likelihoods, or `None`
/// when no entry is finite (then `w` is left uniform: the caller recovers).
pub fn normalise(a: &[f64], s: &[f64], w: &mut [f64]) -> Option<f64> {
    debug_assert!(a.len() == s.len() && a.len() == w.len());
    let mut m = f64::NEG_INFINITY;
    for &ai in a {
        // NaN compares false: ignored.
        if ai > m {
            m = ai;
        }
    }
    let n = w.len();
    if !m.is_finite() || n == 0 {
        w.fill(1.0 / n.max(1) as f64);
        return None;
    }
    let mut sum = 0.0;
    for ((wi, &ai), &si) in w.iter_mut().zip(a).zip(s) {
        let d = ai - m;
        let l = if d > LOG_WEIGHT_FLOOR {
            crate::fastmath::exp(d) * si
        } else {
            0.0
        };
        // NaN/Inf/negative (a bad scale) never enter.
        let l = if l.is_finite() && l > 0.0 { l } else { 0.0 };
        *wi = l;
        sum += l;
    }
    finish(w, m, sum)
}

dispatch_lanes! {
/// [`normalise`] with every scale factor 1: likelihood `exp(a[i])`. Returns
/// `ln Σ exp(a)`, or `None` when no entry is finite (`w` left uniform). Branch-free
/// loops over explicit four-lane vectors (AVX where the CPU has AVX2: the
/// auto-vectoriser made two-lane code of them), four partial maxima and sums in a fixed
/// order: deterministic, and the same bits on either path.
pub fn normalise_exp(a: &[f64], w: &mut [f64]) -> Option<f64> = normalise_exp_in
}

/// [`normalise_exp`] in lanes `V`.
#[inline(always)]
fn normalise_exp_in<V: F64x4>(a: &[f64], w: &mut [f64]) -> Option<f64> {
    debug_assert!(a.len() == w.len());
    let n = w.len();
    let a = &a[..n];
    let (a4, ar) = a.as_chunks::<4>();
    let mut mx = V::splat(f64::NEG_INFINITY);
    for c in a4 {
        // `pick_max(x, m)`: x if x > m; a NaN compares false and is ignored.
        mx = V::load(c).pick_max(mx);
    }
    let mut mx = mx.to_array();
    for &ai in ar {
        mx[0] = ai.pick_max(mx[0]);
    }
    let m = mx[3].pick_max(mx[2]).pick_max(mx[1].pick_max(mx[0]));
    if !m.is_finite() || n == 0 {
        w.fill(1.0 / n.max(1) as f64);
        return None;
    }
    // exp of a non-positive number; below the floor (NaN and −∞ too) 0, see
    // [`LOG_WEIGHT_FLOOR`].
    #[inline(always)]
    fn weight<V: Real>(ai: V, m: V) -> V {
        let d = ai.sub(m);
        d.select_gt(
            V::splat(LOG_WEIGHT_FLOOR),
            crate::fastmath::exp_lanes(d),
            V::splat(0.0),
        )
    }
    let mut acc = V::zero();
    let vm = V::splat(m);
    let (w4, wr) = w.as_chunks_mut::<4>();
    for (wc, ac) in w4.iter_mut().zip(a4) {
        let v = weight(V::load(ac), vm);
        *wc = v.to_array();
        acc = acc.add(v);
    }
    let mut acc = acc.to_array();
    for (wi, &ai) in wr.iter_mut().zip(ar) {
        let v = weight(ai, m);
        *wi = v;
        acc[0] += v;
    }
    finish(w, m, acc.sum())
}

/// The common end of [`normalise`] and [`normalise_exp`]: `w` (unnormalised
/// likelihoods relative to `exp(m)`, summing to `sum`) scaled to sum 1, and
/// `ln Σ = m + ln sum`; or, when the sum is 0 or not finite, `w` uniform and `None`.
#[inline(always)]
fn finish(w: &mut [f64], m: f64, sum: f64) -> Option<f64> {
    if !(sum > 0.0 && sum.is_finite()) {
        w.fill(1.0 / w.len() as f64);
        return None;
    }
    let inv = 1.0 / sum;
    for wi in w.iter_mut() {
        *wi *= inv;
    }
    Some(m + sum.ln())
}

/// Effective sample size `1 / Σ w²` of normalised weights.
pub fn effective_sample_size(w: &[f64]) -> f64 {
    let s: f64 = w.iter().map(|x| x * x).sum();
    if s > 0.0 { 1.0 / s } else { 0.0 }
}

/// Low-variance (systematic) resampling (Thrun et al., Probabilistic Robotics, Table
/// 4.4): one uniform `u0 ∈ [0, 1)`, pointers `(u0 + m) / N`, `m = 0..N`, walked
/// along the cumulative weights. Particle `i` is copied `⌊N wᵢ⌋` or `⌈N wᵢ⌉` times
/// (in expectation exactly `N wᵢ`). Writes the chosen indices into `out`
/// (`out.len()` copies are drawn; usually `out.len() == w.len()`). O(N + M).
pub fn low_variance(w: &[f64], u0: f64, out: &mut [u32]) {
    let n = w.len();
    let m_total = out.len();
    if n == 0 || m_total == 0 {
        return;
    }
    let step = 1.0 / m_total as f64;
    let mut c = w[0];
    let mut i = 0usize;
    for (m, o) in out.iter_mut().enumerate() {
        let u = (u0.clamp(0.0, 1.0) + m as f64) * step;
        while u > c && i + 1 < n {
            i += 1;
            c += w[i];
        }
        *o = i as u32;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normalise_exp_paths_agree_and_handle_bad_entries() {
        let a: Vec<f64> = (0..1003)
            .map(|i| match i % 97 {
                5 => f64::NAN,
                6 => f64::NEG_INFINITY,
                7 => -1.0e6,
                _ => -0.5 * ((i * 37 % 101) as f64 / 9.0).powi(2),
            })
            .collect();
        let (mut w1, mut w2) = (vec![0.0; a.len()], vec![0.0; a.len()]);
        let l1 = normalise_exp(&a, &mut w1).expect("finite entries");
        let l2 = normalise_exp_in::<[f64; 4]>(&a, &mut w2).expect("finite entries");
        assert_eq!(l1.to_bits(), l2.to_bits());
        assert_eq!(w1, w2);
        // Against the plain formula.
        let m = a
            .iter()
            .cloned()
            .filter(|x| x.is_finite())
            .fold(f64::MIN, f64::max);
        let e: Vec<f64> = a
            .iter()
            .map(|&x| {
                if x - m > LOG_WEIGHT_FLOOR {
                    (x - m).exp()
                } else {
                    0.0
                }
            })
            .collect();
        let s: f64 = e.iter().sum();
        for (wi, ei) in w1.iter().zip(&e) {
            assert!((wi - ei / s).abs() <= 1e-14 * (ei / s) + 1e-300);
        }
        assert!((l1 - (m + s.ln())).abs() < 1e-12);
        // Nothing finite: uniform, None.
        let mut w = vec![0.0; 10];
        assert_eq!(normalise_exp(&[f64::NAN; 10], &mut w), None);
        assert!(w.iter().all(|&x| x == 0.1));
    }
}
