//! Weights and low-variance resampling: the generic machinery of every particle
//! filter here, kept free of the thermal model so it can be checked on a
//! textbook linear-Gaussian problem against the Kalman filter (see the tests).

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

multiversion! {
/// [`normalise`] with every scale factor 1: likelihood `exp(a[i])`. Returns
/// `ln Σ exp(a)`, or `None` when no entry is finite (`w` left uniform). Branch-free
/// loops with four partial maxima and sums (a fixed order: deterministic), vectorised.
pub fn normalise_exp(a: &[f64], w: &mut [f64]) -> Option<f64> {
    debug_assert!(a.len() == w.len());
    let n = w.len();
    let a = &a[..n];
    let mut mx = [f64::NEG_INFINITY; 4];
    let chunks = a.chunks_exact(4);
    for &ai in chunks.remainder() {
        // NaN compares false: ignored.
        mx[0] = if ai > mx[0] { ai } else { mx[0] };
    }
    for c in chunks {
        for l in 0..4 {
            mx[l] = if c[l] > mx[l] { c[l] } else { mx[l] };
        }
    }
    let m01 = if mx[1] > mx[0] { mx[1] } else { mx[0] };
    let m23 = if mx[3] > mx[2] { mx[3] } else { mx[2] };
    let m = if m23 > m01 { m23 } else { m01 };
    if !m.is_finite() || n == 0 {
        w.fill(1.0 / n.max(1) as f64);
        return None;
    }
    let mut acc = [0.0; 4];
    let mut wc = w.chunks_exact_mut(4);
    let ac = a.chunks_exact(4);
    let ar = ac.remainder();
    for (wc, ac) in (&mut wc).zip(ac) {
        for l in 0..4 {
            // exp of a non-positive number, inlined (`fastmath`); below the floor (NaN
            // and −∞ too) 0, see [`LOG_WEIGHT_FLOOR`].
            let d = ac[l] - m;
            let e = crate::fastmath::exp(d);
            let v = if d > LOG_WEIGHT_FLOOR { e } else { 0.0 };
            wc[l] = v;
            acc[l] += v;
        }
    }
    for (wi, &ai) in wc.into_remainder().iter_mut().zip(ar) {
        let d = ai - m;
        let e = crate::fastmath::exp(d);
        let v = if d > LOG_WEIGHT_FLOOR { e } else { 0.0 };
        *wi = v;
        acc[0] += v;
    }
    let sum = (acc[0] + acc[1]) + (acc[2] + acc[3]);
    finish(w, m, sum)
}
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
