//! Bulk standard-normal draws for the hot path: a 256-layer ziggurat (Marsaglia &
//! Tsang, *The Ziggurat Method for Generating Random Variables*, 2000) fed by eight
//! xoshiro256++ lanes (Blackman & Vigna, 2018) held as a struct of arrays, two normals
//! per `u64`.
//!
//! Why: a normal is drawn ≈ 8 times per particle per update, so the generator is a
//! third of the update if it is serial. `rand_distr::StandardNormal` spends one `u64`
//! of one PCG-64 stream per normal (a serial 128-bit multiply, ≈ 1.1 ns) and branches
//! on the layer test and the sign. Here (a) the eight lanes step together with
//! shifts, xors and adds only: one AVX-512 vector or two AVX2 vectors per state word
//! (intrinsics, chosen at run time; plain integer arithmetic, so every path gives
//! identical bits, tested); (b) each 32-bit half of a `u64` is one ziggurat
//! draw (8 bits layer, 1 bit sign, 23 bits abscissa: steps of ≤ 2⁻²³ · 3.9 within a
//! layer, far below anything the filter resolves), taken branch-free; (c) the rare
//! slow draws (≈ 0.6 % with 256 layers: wedge or tail) are only *listed* in the fast
//! pass (a branch-free append) and fixed up afterwards, from their own bits (the wedge
//! and tail tests need the drawn layer and abscissa, or the law would be wrong) and,
//! for their extra uniforms, a separate serial stream at full 53-bit precision.
//!
//! The draws are exact standard normals up to that resolution (the tests check the
//! moments and the tail mass). Deterministic: the same seeds give the same sequence.

use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;

/// Number of ziggurat layers.
const LAYERS: usize = 256;
/// Right edge of the base layer's rectangle (start of the tail), for 256 layers.
const R: f64 = 3.654_152_885_361_009;
/// Area of every layer, for 256 layers.
const V: f64 = 4.928_673_233_99e-3;
/// Bits of abscissa per 32-bit draw (32 − 8 layer bits − 1 sign bit).
const ABSCISSA_BITS: u32 = 23;
/// Number of generator lanes stepped together.
const LANES: usize = 8;
/// Normals per block: the fast pass lists a block's slow draws in a stack array.
const BLOCK: usize = 256;
/// `u64` words per block.
const BLOCK_WORDS: usize = BLOCK / 2;

/// Eight xoshiro256++ lanes, a serial stream for the slow path and the ziggurat's
/// tables.
#[derive(Debug, Clone)]
pub struct Gauss {
    /// `s[w][l]`: state word `w` of lane `l` (struct of arrays, so a step vectorises).
    s: [[u64; LANES]; 4],
    /// The slow path's uniforms.
    slow_rng: Pcg64Mcg,
    /// Layer edges `x[0] = V / f(R) > x[1] = R > … > x[256] = 0`.
    x: [f64; LAYERS + 1],
    /// `f(x[i]) = exp(−x[i]² / 2)`.
    f: [f64; LAYERS + 1],
    /// `x[i] · 2⁻²³`: the abscissa of a 23-bit draw in layer `i`.
    xs: [f64; LAYERS],
    /// Fast-path acceptance bounds in 23-bit units: accept when `u23 < k[i]`.
    k: [u32; LAYERS],
}

#[inline(always)]
fn pdf(x: f64) -> f64 {
    (-0.5 * x * x).exp()
}

/// Uniform in (0, 1] from the top 53 bits (never 0, so `ln` is finite).
#[inline(always)]
fn open_uniform(bits: u64) -> f64 {
    ((bits >> 11) as f64 + 1.0) * (1.0 / (1u64 << 53) as f64)
}

/// SplitMix64 (Vigna): expands a seed into well-mixed, non-zero-in-practice words.
fn splitmix(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// `n` xoshiro256++ steps of every lane into `out[LANES * k + l]`, lane by lane (the
/// portable body; [`fill_blocks_avx2`] has the same steps as vector instructions).
#[inline(always)]
fn steps(s: &mut [[u64; LANES]; 4], out: &mut [u64], n: usize) {
    let [mut s0, mut s1, mut s2, mut s3] = *s;
    for o in out.chunks_exact_mut(LANES).take(n) {
        let o: &mut [u64; LANES] = o.try_into().expect("chunks of LANES");
        for l in 0..LANES {
            o[l] = s0[l]
                .wrapping_add(s3[l])
                .rotate_left(23)
                .wrapping_add(s0[l]);
            let t = s1[l] << 17;
            s2[l] ^= s0[l];
            s3[l] ^= s1[l];
            s1[l] ^= s2[l];
            s0[l] ^= s3[l];
            s2[l] ^= t;
            s3[l] = s3[l].rotate_left(45);
        }
    }
    *s = [s0, s1, s2, s3];
}

/// [`Gauss::fill`]'s body, portable: per block of [`BLOCK`] normals, the lanes'
/// words, the branch-free fast pass with the slow draws listed, then their fix-up.
fn fill_blocks(g: &mut Gauss, out: &mut [f64]) {
    let mut s = g.s;
    let mut words = [0u64; BLOCK_WORDS];
    let mut slow = [0u16; BLOCK];
    for chunk in out.chunks_mut(BLOCK) {
        steps(&mut s, &mut words, chunk.len().div_ceil(2 * LANES));
        g.finish_block(chunk, &words, &mut slow, 0, 0);
    }
    g.s = s;
}

/// Appends to `slow` (from `*n_slow`) the draws `base + b` for every bit `b` set in
/// `mask` (the vector paths' slow draws, in increasing order).
#[inline(always)]
fn list_slow(slow: &mut [u16; BLOCK], n_slow: &mut usize, base: usize, mut mask: u32) {
    while mask != 0 {
        slow[*n_slow & (BLOCK - 1)] = (base + mask.trailing_zeros() as usize) as u16;
        *n_slow += 1;
        mask &= mask - 1;
    }
}

/// [`fill_blocks`] with AVX2 intrinsics: the eight lanes as two 4-wide vectors per
/// state word, and the fast pass eight draws at a time (the table entries by scalar
/// loads: on AMD Zen the AVX2 gathers are several times slower). The same integer and
/// IEEE operations in the same order as the portable body (no fused multiply-add), so
/// the output is bit-identical (a test checks it).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn fill_blocks_avx2(g: &mut Gauss, out: &mut [f64]) {
    use std::arch::x86_64::*;
    let mut words = [0u64; BLOCK_WORDS];
    let mut slow = [0u16; BLOCK];
    // SAFETY: AVX2 is enabled for this function (the caller checked the CPU); every
    // load and store below is in bounds of the array or slice it names (indices
    // checked by the loop bounds: `LANES * (k + 1) ≤ BLOCK_WORDS`, `8 (q + 1) ≤
    // chunk.len()`; the tables are indexed safely).
    unsafe {
        let ld = |p: &[u64; LANES], h: usize| _mm256_loadu_si256(p.as_ptr().add(4 * h).cast());
        // st[h][w]: state word w of lanes 4h .. 4h + 4.
        let mut st = [[_mm256_setzero_si256(); 4]; 2];
        for (h, sh) in st.iter_mut().enumerate() {
            for (w, v) in sh.iter_mut().enumerate() {
                *v = ld(&g.s[w], h);
            }
        }
        let layer_mask = _mm256_set1_epi32(LAYERS as i32 - 1);
        let sign_mask = _mm256_set1_epi64x(i64::MIN);
        for chunk in out.chunks_mut(BLOCK) {
            let n_steps = chunk.len().div_ceil(2 * LANES);
            for k in 0..n_steps {
                for (h, sh) in st.iter_mut().enumerate() {
                    let [s0, s1, s2, s3] = *sh;
                    let a = _mm256_add_epi64(s0, s3);
                    let rot = _mm256_or_si256(_mm256_slli_epi64(a, 23), _mm256_srli_epi64(a, 41));
                    let r = _mm256_add_epi64(rot, s0);
                    _mm256_storeu_si256(words.as_mut_ptr().add(LANES * k + 4 * h).cast(), r);
                    let t = _mm256_slli_epi64(s1, 17);
                    let s2 = _mm256_xor_si256(s2, s0);
                    let s3 = _mm256_xor_si256(s3, s1);
                    let s1 = _mm256_xor_si256(s1, s2);
                    let s0 = _mm256_xor_si256(s0, s3);
                    let s2 = _mm256_xor_si256(s2, t);
                    let s3 = _mm256_or_si256(_mm256_slli_epi64(s3, 45), _mm256_srli_epi64(s3, 19));
                    *sh = [s0, s1, s2, s3];
                }
            }
            let mut n_slow = 0usize;
            let groups = chunk.len() / 8;
            for q in 0..groups {
                // Eight 32-bit draws, in the portable body's order (low half first).
                let bits = _mm256_loadu_si256(words.as_ptr().add(4 * q).cast());
                let i = _mm256_and_si256(bits, layer_mask);
                let u = _mm256_srli_epi32(bits, (32 - ABSCISSA_BITS) as i32);
                let mut li = [0u32; 8];
                _mm256_storeu_si256(li.as_mut_ptr().cast(), i);
                let li = li.map(|l| l as usize & (LAYERS - 1));
                let k = _mm256_setr_epi32(
                    g.k[li[0]] as i32,
                    g.k[li[1]] as i32,
                    g.k[li[2]] as i32,
                    g.k[li[3]] as i32,
                    g.k[li[4]] as i32,
                    g.k[li[5]] as i32,
                    g.k[li[6]] as i32,
                    g.k[li[7]] as i32,
                );
                // Both below 2²³: the signed compare is the unsigned one.
                let fast = _mm256_movemask_ps(_mm256_castsi256_ps(_mm256_cmpgt_epi32(k, u)));
                for h in 0..2 {
                    let uh = if h == 0 {
                        _mm256_castsi256_si128(u)
                    } else {
                        _mm256_extracti128_si256(u, 1)
                    };
                    let bh = if h == 0 {
                        _mm256_castsi256_si128(bits)
                    } else {
                        _mm256_extracti128_si256(bits, 1)
                    };
                    let l = &li[4 * h..4 * h + 4];
                    let xs = _mm256_setr_pd(g.xs[l[0]], g.xs[l[1]], g.xs[l[2]], g.xs[l[3]]);
                    let z = _mm256_mul_pd(_mm256_cvtepi32_pd(uh), xs);
                    // Bit 8 (the sign) to bit 63.
                    let sign = _mm256_and_si256(
                        _mm256_slli_epi64(_mm256_cvtepu32_epi64(bh), 55),
                        sign_mask,
                    );
                    let z = _mm256_xor_pd(z, _mm256_castsi256_pd(sign));
                    _mm256_storeu_pd(chunk.as_mut_ptr().add(8 * q + 4 * h), z);
                }
                list_slow(&mut slow, &mut n_slow, 8 * q, !fast as u32 & 0xFF);
            }
            g.finish_block(chunk, &words, &mut slow, n_slow, 8 * groups);
        }
        for (h, sh) in st.iter().enumerate() {
            for (w, v) in sh.iter().enumerate() {
                _mm256_storeu_si256(g.s[w].as_mut_ptr().add(4 * h).cast(), *v);
            }
        }
    }
}

/// [`fill_blocks`] with AVX-512 intrinsics: the eight lanes as one vector per state
/// word (native 64-bit rotates), the fast pass sixteen draws at a time. The same
/// integer and IEEE operations in the same order as the portable body, so the output
/// is bit-identical (a test checks it).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx2")]
fn fill_blocks_avx512(g: &mut Gauss, out: &mut [f64]) {
    use std::arch::x86_64::*;
    let mut words = [0u64; BLOCK_WORDS];
    let mut slow = [0u16; BLOCK];
    // SAFETY: AVX-512F is enabled for this function (the caller checked the CPU);
    // every load and store below is in bounds of the array or slice it names
    // (`LANES (k + 1) ≤ BLOCK_WORDS`, `16 (q + 1) ≤ chunk.len()`, gather indices masked
    // below LAYERS = the tables' length).
    unsafe {
        let mut st = [_mm512_setzero_si512(); 4];
        for (w, v) in st.iter_mut().enumerate() {
            *v = _mm512_loadu_si512(g.s[w].as_ptr().cast());
        }
        let layer_mask = _mm512_set1_epi32(LAYERS as i32 - 1);
        let sign_mask = _mm512_set1_epi64(i64::MIN);
        for chunk in out.chunks_mut(BLOCK) {
            let n_steps = chunk.len().div_ceil(2 * LANES);
            for k in 0..n_steps {
                let [s0, s1, s2, s3] = st;
                let r = _mm512_add_epi64(_mm512_rol_epi64::<23>(_mm512_add_epi64(s0, s3)), s0);
                _mm512_storeu_si512(words.as_mut_ptr().add(LANES * k).cast(), r);
                let t = _mm512_slli_epi64::<17>(s1);
                let s2 = _mm512_xor_si512(s2, s0);
                let s3 = _mm512_xor_si512(s3, s1);
                let s1 = _mm512_xor_si512(s1, s2);
                let s0 = _mm512_xor_si512(s0, s3);
                let s2 = _mm512_xor_si512(s2, t);
                let s3 = _mm512_rol_epi64::<45>(s3);
                st = [s0, s1, s2, s3];
            }
            let mut n_slow = 0usize;
            let groups = chunk.len() / 16;
            for q in 0..groups {
                // Sixteen 32-bit draws, in the portable body's order (low half first).
                let bits = _mm512_loadu_si512(words.as_ptr().add(8 * q).cast());
                let i = _mm512_and_si512(bits, layer_mask);
                let u = _mm512_srli_epi32::<{ 32 - ABSCISSA_BITS }>(bits);
                let k = _mm512_i32gather_epi32::<4>(i, g.k.as_ptr().cast());
                // Both below 2²³: the signed compare is the unsigned one.
                let fast: u16 = _mm512_cmpgt_epi32_mask(k, u);
                for h in 0..2 {
                    let (ih, uh, bh) = if h == 0 {
                        (
                            _mm512_castsi512_si256(i),
                            _mm512_castsi512_si256(u),
                            _mm512_castsi512_si256(bits),
                        )
                    } else {
                        (
                            _mm512_extracti64x4_epi64::<1>(i),
                            _mm512_extracti64x4_epi64::<1>(u),
                            _mm512_extracti64x4_epi64::<1>(bits),
                        )
                    };
                    let xs = _mm512_i32gather_pd::<8>(ih, g.xs.as_ptr());
                    let z = _mm512_mul_pd(_mm512_cvtepi32_pd(uh), xs);
                    // Bit 8 (the sign) to bit 63.
                    let sign = _mm512_and_si512(
                        _mm512_slli_epi64::<55>(_mm512_cvtepu32_epi64(bh)),
                        sign_mask,
                    );
                    // (Integer xor: `_mm512_xor_pd` is AVX-512DQ.)
                    let z = _mm512_castsi512_pd(_mm512_xor_si512(_mm512_castpd_si512(z), sign));
                    _mm512_storeu_pd(chunk.as_mut_ptr().add(16 * q + 8 * h), z);
                }
                list_slow(&mut slow, &mut n_slow, 16 * q, u32::from(!fast));
            }
            g.finish_block(chunk, &words, &mut slow, n_slow, 16 * groups);
        }
        for (w, v) in st.iter().enumerate() {
            _mm512_storeu_si512(g.s[w].as_mut_ptr().cast(), *v);
        }
    }
}

impl Gauss {
    /// Eight lanes expanded from `seeds` (SplitMix64; distinct seeds give independent
    /// streams) and a slow-path stream.
    pub fn new(seeds: [u64; 4]) -> Self {
        let mut x = [0.0; LAYERS + 1];
        let mut f = [0.0; LAYERS + 1];
        x[0] = V / pdf(R);
        x[1] = R;
        for i in 1..LAYERS - 1 {
            // Layer i has area V: x[i] (f(x[i+1]) − f(x[i])) = V.
            x[i + 1] = (-2.0 * (V / x[i] + pdf(x[i])).ln()).sqrt();
        }
        x[LAYERS] = 0.0;
        for i in 0..=LAYERS {
            f[i] = pdf(x[i]);
        }
        let scale = (1u64 << ABSCISSA_BITS) as f64;
        let xs = std::array::from_fn(|i| x[i] / scale);
        let k = std::array::from_fn(|i| ((x[i + 1] / x[i]) * scale) as u32);
        let mut s = [[0u64; LANES]; 4];
        for l in 0..LANES {
            // Lanes l and l + 4 share a seed, with different SplitMix offsets.
            let mut sm = seeds[l % 4] ^ (0xD1B5_4A32_D192_ED03u64.wrapping_mul((l / 4) as u64));
            for w in s.iter_mut() {
                w[l] = splitmix(&mut sm);
            }
            if (0..4).all(|w| s[w][l] == 0) {
                s[0][l] = 1; // the all-zero state is xoshiro's only fixed point
            }
        }
        let mut sm = seeds[0] ^ 0x5851_F42D_4C95_7F2D;
        Gauss {
            s,
            slow_rng: Pcg64Mcg::seed_from_u64(splitmix(&mut sm)),
            x,
            f,
            xs,
            k,
        }
    }

    /// One ziggurat draw from 32 random bits, branch-free, and whether it was
    /// accepted by the fast path (if not, [`Gauss::slow`] gives the draw).
    #[inline(always)]
    fn fast(&self, bits: u32) -> (f64, bool) {
        let i = (bits & (LAYERS as u32 - 1)) as usize;
        let u = bits >> (32 - ABSCISSA_BITS);
        let z = u as f64 * self.xs[i];
        // The sign bit moved to bit 63, branch-free: a random sign is a branch the
        // predictor misses half the time (≈ 2.5 ns a draw).
        let sign = (((bits >> 8) & 1) as u64) << 63;
        (f64::from_bits(z.to_bits() ^ sign), u < self.k[i])
    }

    /// The slow path of a 32-bit draw: the wedge test, the tail, or a full redraw (at
    /// full precision from the slow stream).
    #[cold]
    #[inline(never)]
    fn slow(&mut self, mut bits: u32) -> f64 {
        loop {
            let i = (bits & (LAYERS as u32 - 1)) as usize;
            let u = bits >> (32 - ABSCISSA_BITS);
            let sign = if (bits >> 8) & 1 != 0 { -1.0 } else { 1.0 };
            let z = u as f64 * self.xs[i];
            if u < self.k[i] {
                return sign * z;
            }
            let rng = &mut self.slow_rng;
            if i == 0 {
                // Tail beyond R (Marsaglia 1964).
                loop {
                    let a = -open_uniform(rng.next_u64()).ln() / R;
                    let b = -open_uniform(rng.next_u64()).ln();
                    if 2.0 * b > a * a {
                        return sign * (R + a);
                    }
                }
            }
            let v = open_uniform(rng.next_u64());
            if self.f[i] + v * (self.f[i + 1] - self.f[i]) < pdf(z) {
                return sign * z;
            }
            bits = rng.next_u64() as u32;
        }
    }

    /// Fills `out` with independent standard normals (AVX-512 or AVX2 when the CPU has
    /// it, with identical output).
    pub fn fill(&mut self, out: &mut [f64]) {
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx512f") {
            // SAFETY: AVX-512F and AVX2 are available (checked just above).
            unsafe { fill_blocks_avx512(self, out) };
            return;
        }
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx2") {
            // SAFETY: AVX2 is available (checked just above).
            unsafe { fill_blocks_avx2(self, out) };
            return;
        }
        fill_blocks(self, out);
    }

    /// The portable body, whatever the CPU (for the test of identical output).
    pub fn fill_portable(&mut self, out: &mut [f64]) {
        fill_blocks(self, out);
    }

    /// The end of a block, common to every path: the fast draws from `from` on one by
    /// one (the slow ones appended to `slow[..n_slow]`, branch-free), then every
    /// listed slow draw replaced by its slow-path value.
    #[inline(always)]
    fn finish_block(
        &mut self,
        chunk: &mut [f64],
        words: &[u64; BLOCK_WORDS],
        slow: &mut [u16; BLOCK],
        mut n_slow: usize,
        from: usize,
    ) {
        for (j, o) in chunk.iter_mut().enumerate().skip(from) {
            let bits = (words[j / 2] >> (32 * (j & 1))) as u32;
            let (z, fast) = self.fast(bits);
            *o = z;
            // Branch-free append: always written, kept only if slow (n_slow ≤ j).
            slow[n_slow & (BLOCK - 1)] = j as u16;
            n_slow += usize::from(!fast);
        }
        for &j in &slow[..n_slow] {
            let j = j as usize;
            let bits = (words[j / 2] >> (32 * (j & 1))) as u32;
            chunk[j] = self.slow(bits);
        }
    }

    /// The layer edges (for the tests).
    pub fn edges(&self) -> &[f64] {
        &self.x
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layers_close_at_zero_with_equal_areas() {
        let g = Gauss::new([1, 2, 3, 4]);
        let x = g.edges();
        // The recursion from R must land near 0 at the top (V, R are a matched pair).
        let top = (-2.0 * (V / x[LAYERS - 1] + pdf(x[LAYERS - 1])).ln()).max(0.0);
        assert!(top.sqrt() < 1e-3, "top edge {}", top.sqrt());
        // Base: rectangle R f(R) plus the tail ∫_R^∞ f = V.
        let tail = (std::f64::consts::PI / 2.0).sqrt() * erfc_approx(R / 2f64.sqrt());
        assert!(
            (R * pdf(R) + tail - V).abs() < 1e-9,
            "{}",
            R * pdf(R) + tail
        );
    }

    /// erfc by its continued fraction (accurate to ≪ 1e-9 for x ≥ 2).
    fn erfc_approx(x: f64) -> f64 {
        let mut cf = 0.0;
        for k in (1..200).rev() {
            cf = (k as f64 / 2.0) / (x + cf);
        }
        (-x * x).exp() / std::f64::consts::PI.sqrt() / (x + cf)
    }

    #[test]
    fn moments_and_tails_are_standard_normal() {
        let mut g = Gauss::new([11, 12, 13, 14]);
        let n = 2_000_003; // not a multiple of 8: the remainder path runs too
        let mut v = vec![0.0; n];
        g.fill(&mut v);
        let nf = n as f64;
        let m1 = v.iter().sum::<f64>() / nf;
        let m2 = v.iter().map(|x| x * x).sum::<f64>() / nf;
        let m3 = v.iter().map(|x| x.powi(3)).sum::<f64>() / nf;
        let m4 = v.iter().map(|x| x.powi(4)).sum::<f64>() / nf;
        // Standard errors: 1/√n, √2/√n, √15/√n, √96/√n.
        let se = 1.0 / nf.sqrt();
        assert!(m1.abs() < 5.0 * se, "mean {m1}");
        assert!((m2 - 1.0).abs() < 5.0 * 2f64.sqrt() * se, "var {m2}");
        assert!(m3.abs() < 5.0 * 15f64.sqrt() * se, "m3 {m3}");
        assert!((m4 - 3.0).abs() < 5.0 * 96f64.sqrt() * se, "m4 {m4}");
        // Tail masses: P(|z| > 2) = 0.0455003, P(|z| > R) = erfc(R/√2) ≈ 5.8e-4 (the tail path).
        let p_tail = erfc_approx(R / 2f64.sqrt());
        for (t, p) in [(1.0, 0.317_310_5), (2.0, 0.045_500_26), (R, p_tail)] {
            let got = v.iter().filter(|x| x.abs() > t).count() as f64 / nf;
            let sd = (p * (1.0 - p) / nf).sqrt();
            assert!((got - p).abs() < 5.0 * sd, "P(|z| > {t}) = {got} vs {p}");
        }
        // The dispatched (AVX-512 or AVX2), AVX2 and portable bodies give the same
        // bits (odd length: remainders), block after block.
        let mut a = vec![0.0; 5003];
        let mut b = vec![0.0; 5003];
        let mut ga = Gauss::new([5, 6, 7, 8]);
        let mut gb = Gauss::new([5, 6, 7, 8]);
        for _ in 0..3 {
            ga.fill(&mut a);
            gb.fill_portable(&mut b);
            assert!(a.iter().zip(&b).all(|(x, y)| x.to_bits() == y.to_bits()));
        }
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx2") {
            let mut c = vec![0.0; 5003];
            // SAFETY: AVX2 is available (checked just above).
            unsafe { fill_blocks_avx2(&mut Gauss::new([5, 6, 7, 8]), &mut c) };
            Gauss::new([5, 6, 7, 8]).fill_portable(&mut b);
            assert!(c.iter().zip(&b).all(|(x, y)| x.to_bits() == y.to_bits()));
        }
        // Same seeds, same sequence.
        let mut a = vec![0.0; 1001];
        let mut b = vec![0.0; 1001];
        Gauss::new([1, 2, 3, 4]).fill(&mut a);
        Gauss::new([1, 2, 3, 4]).fill(&mut b);
        assert_eq!(a, b);
    }
}
