//! Inlinable `ln`, `exp`, `powf` and `cbrt` for the observation model's hot loop.
//!
//! libm's `pow` (≈ 25 ns here, 19 % of a 600-particle update) and the software `cbrt`
//! of `compiler_builtins` (≈ 5 ns) are opaque calls; these are a few dozen plain IEEE
//! operations the compiler can inline and schedule across particles. Accuracy
//! (tested against `std` over the ranges used): `ln` and `exp` to ≈ 1e-15 relative,
//! `powf` to ≈ 1e-13 relative for exponents up to 43, `cbrt` to 2 ulp. No fused
//! multiply-add is used, so the results are the same on every x86-64 (and any IEEE)
//! target: determinism does not depend on the CPU.

use std::f64::consts::{LN_2, SQRT_2};

use crate::simd::Real;

/// High and low parts of ln 2 (Cody–Waite): `LN2_HI` has zeros in its low bits, so
/// `k · LN2_HI` is exact for |k| < 2¹¹.
const LN2_HI: f64 = f64::from_bits(0x3FE6_2E42_FEE0_0000);
const LN2_LO: f64 = f64::from_bits(0x3DEA_39EF_3579_3C76);

/// `ln x` for finite `x > 0` (subnormals are treated as the smallest normal: the
/// callers never pass one).
#[inline(always)]
pub fn ln(x: f64) -> f64 {
    let x = x.max(f64::MIN_POSITIVE);
    let bits = x.to_bits();
    let mut e = ((bits >> 52) & 0x7ff) as i64 - 1023;
    let mut m = f64::from_bits((bits & ((1u64 << 52) - 1)) | (1023u64 << 52));
    // m in [1, 2) → [√½, √2): |t| ≤ 0.1716 below.
    let big = m > SQRT_2;
    m = if big { 0.5 * m } else { m };
    e += big as i64;
    let t = (m - 1.0) / (m + 1.0);
    let t2 = t * t;
    // ln m = 2 atanh t = 2 (t + t³/3 + t⁵/5 + …); the first omitted term is
    // 2 t¹⁹/19 < 3e-16. Estrin's scheme in t² (short dependency chains: the loop
    // around this is latency-bound, not throughput-bound).
    let t4 = t2 * t2;
    let t8 = t4 * t4;
    let c = |k: u32| 2.0 / (2 * k + 1) as f64;
    let p01 = c(0) + t2 * c(1);
    let p23 = c(2) + t2 * c(3);
    let p45 = c(4) + t2 * c(5);
    let p67 = c(6) + t2 * c(7);
    let p = (p01 + t4 * p23) + t8 * ((p45 + t4 * p67) + t8 * c(8));
    let ef = e as f64;
    ef * LN2_HI + (t * p + ef * LN2_LO)
}

/// `exp y`; `y` is clamped to [−708, 708] (so the result is finite and normal: below
/// −708 it is ≤ 3e-308, i.e. 0 for every use here; a NaN gives that too).
#[inline(always)]
pub fn exp(y: f64) -> f64 {
    exp_lanes(y)
}

/// [`exp`] lane by lane, in any [`Real`] lanes (the same bits in each).
#[inline(always)]
pub fn exp_lanes<V: Real>(y: V) -> V {
    // max/min, not clamp: a NaN maps to −708 (no NaN inside; callers discard it).
    let y = y.pick_max(V::splat(-708.0)).pick_min(V::splat(708.0));
    // Round to nearest by the 1.5 · 2⁵² trick (`round` is a call without SSE4.1).
    const SHIFTER: f64 = 6_755_399_441_055_744.0;
    let kplus = y.mul(V::splat(1.0 / LN_2)).add(V::splat(SHIFTER));
    let k = kplus.sub(V::splat(SHIFTER));
    let r = y.sub(k.mul(V::splat(LN2_HI))).sub(k.mul(V::splat(LN2_LO)));
    // Taylor to r¹³ on |r| ≤ 0.347 (the first omitted term is < 1.5e-17), by
    // Estrin's scheme (see `ln`).
    const F: [f64; 14] = [
        1.0,
        1.0,
        1.0 / 2.0,
        1.0 / 6.0,
        1.0 / 24.0,
        1.0 / 120.0,
        1.0 / 720.0,
        1.0 / 5040.0,
        1.0 / 40_320.0,
        1.0 / 362_880.0,
        1.0 / 3_628_800.0,
        1.0 / 39_916_800.0,
        1.0 / 479_001_600.0,
        1.0 / 6_227_020_800.0,
    ];
    let r2 = r.mul(r);
    let r4 = r2.mul(r2);
    let r8 = r4.mul(r4);
    let q = |k: usize| V::splat(F[k]).add(r.mul(V::splat(F[k + 1])));
    let lo = q(0).add(r2.mul(q(2))).add(r4.mul(q(4).add(r2.mul(q(6)))));
    let hi = q(8).add(r2.mul(q(10))).add(r4.mul(q(12)));
    let p = lo.add(r8.mul(hi));
    // 2^k with k in [−1021, 1021]: a valid normal exponent. The low bits of
    // `y / ln 2 + SHIFTER` hold k + 2⁵¹; shifted by 52 only (k + 1023) mod 2¹² stays:
    // no float-to-integer conversion, so the loops around this vectorise.
    p.mul(kplus.bits_add_shl(1023, 52))
}

/// `x^k` for `x ≥ 0` and `k > 0`: `exp(k ln x)`, 0 at `x = 0`.
#[inline(always)]
pub fn powf(x: f64, k: f64) -> f64 {
    if x > 0.0 { exp(k * ln(x)) } else { 0.0 }
}

/// `∛x` for finite `x ≥ 0` (0 for `x ≤ 0`).
#[inline(always)]
pub fn cbrt(x: f64) -> f64 {
    if x > f64::MIN_POSITIVE {
        // Initial guess from the exponent bits (≈ 3 % off), then three Halley steps
        // (cubic convergence: 3e-2 → 1e-5 → 1e-15 → rounding).
        let mut y = f64::from_bits(x.to_bits() / 3 + 0x2A9F_7893_782D_A1CE);
        for _ in 0..3 {
            let y3 = y * y * y;
            y *= (y3 + 2.0 * x) / (2.0 * y3 + x);
        }
        y
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rel(a: f64, b: f64) -> f64 {
        if b == 0.0 {
            a.abs()
        } else {
            ((a - b) / b).abs()
        }
    }

    #[test]
    fn exp_lanes_give_the_same_bits_in_every_back_end() {
        let ys: Vec<f64> = (0..4001)
            .map(|i| -750.0 + 1500.0 * i as f64 / 4000.0)
            .chain([f64::NAN, f64::INFINITY, f64::NEG_INFINITY, -0.0, 1e-300])
            .collect();
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx2")]
        fn avx(y: &[f64; 4]) -> [f64; 4] {
            use crate::simd::{Avx, F64x4};
            exp_lanes(Avx::load(y)).to_array()
        }
        for c in ys.chunks(4) {
            let mut y = [0.0; 4];
            y[..c.len()].copy_from_slice(c);
            let scalar = y.map(exp);
            let array = exp_lanes(y);
            assert_eq!(scalar.map(f64::to_bits), array.map(f64::to_bits), "{y:?}");
            #[cfg(target_arch = "x86_64")]
            if std::is_x86_feature_detected!("avx2") {
                // SAFETY: AVX2 is available (checked just above).
                let v = unsafe { avx(&y) };
                assert_eq!(scalar.map(f64::to_bits), v.map(f64::to_bits), "{y:?}");
            }
            assert!(scalar.iter().all(|v| v.is_finite() && *v > 0.0));
        }
    }

    #[test]
    fn agree_with_std() {
        let (mut wl, mut we, mut wp, mut wc) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
        for i in 0..200_000 {
            let f = i as f64 / 200_000.0;
            // ln over 1e-12 … 1e12, exp over −700 … 700.
            let x = 10f64.powf(-12.0 + 24.0 * f);
            wl = wl.max((ln(x) - x.ln()).abs() / x.ln().abs().max(1.0));
            let y = -700.0 + 1400.0 * f;
            we = we.max(rel(exp(y), y.exp()));
            // The bell's range: u in (0, 1.3], k2 in [2.5, 43].
            let u = 1.3 * f + 1e-9;
            for k in [2.5826, 7.7904, 23.994, 42.7965] {
                let want = u.powf(k);
                if want > 1e-300 {
                    wp = wp.max(rel(powf(u, k), want));
                }
            }
            let z = 4.0 * f;
            wc = wc.max(rel(cbrt(z), z.cbrt()));
        }
        assert!(wl < 1e-15, "ln {wl:e}");
        assert!(we < 1e-15, "exp {we:e}");
        assert!(wp < 2e-13, "powf {wp:e}");
        assert!(wc < 1e-15, "cbrt {wc:e}");
        assert_eq!(powf(0.0, 3.0), 0.0);
        assert_eq!(cbrt(0.0), 0.0);
        assert!(exp(-1e9) >= 0.0 && exp(1e9).is_finite());
    }
}
