//! `f64` lanes written once for several back ends: a scalar, a plain array of four
//! (portable), an AVX vector of four and an AVX-512 vector of eight (x86-64). A kernel
//! generic over [`Real`] ([`F64x4`] for reductions, [`Wide`] for element-wise work)
//! compiles to explicit vector instructions where the compiler's auto-vectoriser would
//! shuffle (reductions into many accumulators, e.g. the 21 products of a covariance)
//! or settle for two-lane `xmm` code. Reductions keep four lanes on every back end, so
//! their summation order, and hence their bits, do not depend on the CPU.
//!
//! Every back end does the same IEEE operations per lane (add, subtract, multiply; no
//! fused multiply-add), the comparisons have the semantics of the x86 instructions
//! (`pick_max(a, b)` is `if a > b { a } else { b }`: a NaN in `a` gives `b`), and
//! [`F64x4::sum`] adds the lanes in one fixed order, so a kernel gives bit-identical
//! results on each (tests check it).

/// `f64` lanes and the lane-wise operations the kernels use.
pub trait Real: Copy {
    /// All lanes `x`.
    fn splat(x: f64) -> Self;
    /// `self + o`.
    fn add(self, o: Self) -> Self;
    /// `self − o`.
    fn sub(self, o: Self) -> Self;
    /// `self · o`.
    fn mul(self, o: Self) -> Self;
    /// `self / o`.
    fn div(self, o: Self) -> Self;
    /// `√self`.
    fn sqrt(self) -> Self;
    /// `if self > o { self } else { o }`.
    fn pick_max(self, o: Self) -> Self;
    /// `if self < o { self } else { o }`.
    fn pick_min(self, o: Self) -> Self;
    /// `if self > o { a } else { b }`.
    fn select_gt(self, o: Self, a: Self, b: Self) -> Self;
    /// Whether `self > o` in any lane.
    fn any_gt(self, o: Self) -> bool;
    /// The IEEE bits of `self` plus `add`, shifted left by `shift`, as an `f64` (the
    /// exponent-field trick of `exp`).
    fn bits_add_shl(self, add: u64, shift: u32) -> Self;
}

/// Four `f64` lanes.
pub trait F64x4: Real {
    /// All lanes 0.
    #[inline(always)]
    fn zero() -> Self {
        Self::splat(0.0)
    }
    /// The lanes of `a`.
    fn load(a: &[f64; 4]) -> Self;
    /// The lanes as an array.
    fn to_array(self) -> [f64; 4];
    /// `[col[i0], col[i1], col[i2], col[i3]]`.
    ///
    /// # Safety
    /// Every index is below `col.len()`, and `col.len() ≤ 2³¹` (the portable lanes
    /// check anyway).
    unsafe fn gather(col: &[f64], idx: &[u32; 4]) -> Self;
    /// `(l0 + l1) + (l2 + l3)`.
    #[inline(always)]
    fn sum(self) -> f64 {
        let a = self.to_array();
        (a[0] + a[1]) + (a[2] + a[3])
    }
}

/// `N` lanes for element-wise kernels (no reduction across particles), so any width
/// gives the same bits: 4 (portable, AVX) or 8 (AVX-512).
pub trait Wide: Real {
    /// Lanes.
    const N: usize;
    /// The first `N` entries of `s` (`s.len() ≥ N`).
    fn load_from(s: &[f64]) -> Self;
    /// Into the first `N` entries of `s` (`s.len() ≥ N`).
    fn store_to(self, s: &mut [f64]);
    /// `col[idx[l]]` for the first `N` indices.
    ///
    /// # Safety
    /// `idx.len() ≥ N`, every index below `col.len()`, and `col.len() ≤ 2³¹`.
    unsafe fn gather_from(col: &[f64], idx: &[u32]) -> Self;
}

impl<V: F64x4> Wide for V {
    const N: usize = 4;
    #[inline(always)]
    fn load_from(s: &[f64]) -> Self {
        V::load(s[..4].try_into().expect("four lanes"))
    }
    #[inline(always)]
    fn store_to(self, s: &mut [f64]) {
        s[..4].copy_from_slice(&self.to_array());
    }
    #[inline(always)]
    unsafe fn gather_from(col: &[f64], idx: &[u32]) -> Self {
        // SAFETY: the caller's contract is `gather`'s.
        unsafe { V::gather(col, idx[..4].try_into().expect("four lanes")) }
    }
}

impl Real for f64 {
    #[inline(always)]
    fn splat(x: f64) -> Self {
        x
    }
    #[inline(always)]
    fn add(self, o: Self) -> Self {
        self + o
    }
    #[inline(always)]
    fn sub(self, o: Self) -> Self {
        self - o
    }
    #[inline(always)]
    fn mul(self, o: Self) -> Self {
        self * o
    }
    #[inline(always)]
    fn div(self, o: Self) -> Self {
        self / o
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        f64::sqrt(self)
    }
    #[inline(always)]
    fn pick_max(self, o: Self) -> Self {
        if self > o { self } else { o }
    }
    #[inline(always)]
    fn pick_min(self, o: Self) -> Self {
        if self < o { self } else { o }
    }
    #[inline(always)]
    fn select_gt(self, o: Self, a: Self, b: Self) -> Self {
        if self > o { a } else { b }
    }
    #[inline(always)]
    fn any_gt(self, o: Self) -> bool {
        self > o
    }
    #[inline(always)]
    fn bits_add_shl(self, add: u64, shift: u32) -> Self {
        f64::from_bits(self.to_bits().wrapping_add(add) << shift)
    }
}

impl Real for [f64; 4] {
    #[inline(always)]
    fn splat(x: f64) -> Self {
        [x; 4]
    }
    #[inline(always)]
    fn add(self, o: Self) -> Self {
        std::array::from_fn(|l| self[l] + o[l])
    }
    #[inline(always)]
    fn sub(self, o: Self) -> Self {
        std::array::from_fn(|l| self[l] - o[l])
    }
    #[inline(always)]
    fn mul(self, o: Self) -> Self {
        std::array::from_fn(|l| self[l] * o[l])
    }
    #[inline(always)]
    fn div(self, o: Self) -> Self {
        std::array::from_fn(|l| self[l] / o[l])
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        self.map(f64::sqrt)
    }
    #[inline(always)]
    fn pick_max(self, o: Self) -> Self {
        std::array::from_fn(|l| self[l].pick_max(o[l]))
    }
    #[inline(always)]
    fn pick_min(self, o: Self) -> Self {
        std::array::from_fn(|l| self[l].pick_min(o[l]))
    }
    #[inline(always)]
    fn select_gt(self, o: Self, a: Self, b: Self) -> Self {
        std::array::from_fn(|l| self[l].select_gt(o[l], a[l], b[l]))
    }
    #[inline(always)]
    fn any_gt(self, o: Self) -> bool {
        (self[0] > o[0]) | (self[1] > o[1]) | (self[2] > o[2]) | (self[3] > o[3])
    }
    #[inline(always)]
    fn bits_add_shl(self, add: u64, shift: u32) -> Self {
        std::array::from_fn(|l| self[l].bits_add_shl(add, shift))
    }
}

impl F64x4 for [f64; 4] {
    #[inline(always)]
    fn load(a: &[f64; 4]) -> Self {
        *a
    }
    #[inline(always)]
    fn to_array(self) -> [f64; 4] {
        self
    }
    #[inline(always)]
    unsafe fn gather(col: &[f64], idx: &[u32; 4]) -> Self {
        idx.map(|i| col[i as usize])
    }
}

/// An AVX vector of four `f64`.
///
/// Only ever used inside functions compiled with `#[target_feature(enable = "avx2")]`
/// and entered after `is_x86_feature_detected!("avx2")` (the `dispatch_lanes!` macro
/// of this crate): that is what makes the intrinsics below sound, and lets them
/// inline.
#[cfg(target_arch = "x86_64")]
#[derive(Clone, Copy)]
pub struct Avx(std::arch::x86_64::__m256d);

// SAFETY (every `unsafe` block below): AVX2 is available wherever `Avx` is used (see
// the type's docs); loads and stores go through references to four `f64`.
#[cfg(target_arch = "x86_64")]
impl Real for Avx {
    #[inline(always)]
    fn splat(x: f64) -> Self {
        Avx(unsafe { std::arch::x86_64::_mm256_set1_pd(x) })
    }
    #[inline(always)]
    fn add(self, o: Self) -> Self {
        Avx(unsafe { std::arch::x86_64::_mm256_add_pd(self.0, o.0) })
    }
    #[inline(always)]
    fn sub(self, o: Self) -> Self {
        Avx(unsafe { std::arch::x86_64::_mm256_sub_pd(self.0, o.0) })
    }
    #[inline(always)]
    fn mul(self, o: Self) -> Self {
        Avx(unsafe { std::arch::x86_64::_mm256_mul_pd(self.0, o.0) })
    }
    #[inline(always)]
    fn div(self, o: Self) -> Self {
        Avx(unsafe { std::arch::x86_64::_mm256_div_pd(self.0, o.0) })
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        Avx(unsafe { std::arch::x86_64::_mm256_sqrt_pd(self.0) })
    }
    #[inline(always)]
    fn pick_max(self, o: Self) -> Self {
        // `maxpd a, b`: a if a > b, else b (also when either is NaN).
        Avx(unsafe { std::arch::x86_64::_mm256_max_pd(self.0, o.0) })
    }
    #[inline(always)]
    fn pick_min(self, o: Self) -> Self {
        Avx(unsafe { std::arch::x86_64::_mm256_min_pd(self.0, o.0) })
    }
    #[inline(always)]
    fn select_gt(self, o: Self, a: Self, b: Self) -> Self {
        use std::arch::x86_64::*;
        // Ordered, quiet: false when either is NaN, as `>`.
        unsafe {
            let m = _mm256_cmp_pd::<_CMP_GT_OQ>(self.0, o.0);
            Avx(_mm256_blendv_pd(b.0, a.0, m))
        }
    }
    #[inline(always)]
    fn any_gt(self, o: Self) -> bool {
        use std::arch::x86_64::*;
        unsafe { _mm256_movemask_pd(_mm256_cmp_pd::<_CMP_GT_OQ>(self.0, o.0)) != 0 }
    }
    #[inline(always)]
    fn bits_add_shl(self, add: u64, shift: u32) -> Self {
        use std::arch::x86_64::*;
        unsafe {
            let b = _mm256_add_epi64(_mm256_castpd_si256(self.0), _mm256_set1_epi64x(add as i64));
            let s = _mm_cvtsi32_si128(shift as i32);
            Avx(_mm256_castsi256_pd(_mm256_sll_epi64(b, s)))
        }
    }
}

#[cfg(target_arch = "x86_64")]
impl F64x4 for Avx {
    #[inline(always)]
    fn load(a: &[f64; 4]) -> Self {
        Avx(unsafe { std::arch::x86_64::_mm256_loadu_pd(a.as_ptr()) })
    }
    #[inline(always)]
    fn to_array(self) -> [f64; 4] {
        let mut a = [0.0; 4];
        unsafe { std::arch::x86_64::_mm256_storeu_pd(a.as_mut_ptr(), self.0) };
        a
    }
    #[inline(always)]
    unsafe fn gather(col: &[f64], idx: &[u32; 4]) -> Self {
        use std::arch::x86_64::*;
        // Four loads, not `vgatherdpd` (slow on AMD Zen). In bounds: the caller's
        // contract (indices < len).
        unsafe {
            let at = |k: usize| *col.get_unchecked(idx[k] as usize);
            Avx(_mm256_setr_pd(at(0), at(1), at(2), at(3)))
        }
    }
}

/// An AVX-512 vector of eight `f64`, under the same rule as [`Avx`]: only used inside
/// functions compiled with `#[target_feature(enable = "avx512f")]` and entered after
/// `is_x86_feature_detected!("avx512f")`. Element-wise kernels only ([`Wide`]): the
/// reductions keep the four-lane order, so every CPU gives the same bits.
#[cfg(target_arch = "x86_64")]
#[derive(Clone, Copy)]
pub struct Avx512(std::arch::x86_64::__m512d);

// SAFETY (every `unsafe` block below): AVX-512F is available wherever `Avx512` is
// used (see the type's docs); loads and stores go through slices of ≥ 8 `f64`
// (checked).
#[cfg(target_arch = "x86_64")]
impl Real for Avx512 {
    #[inline(always)]
    fn splat(x: f64) -> Self {
        Avx512(unsafe { std::arch::x86_64::_mm512_set1_pd(x) })
    }
    #[inline(always)]
    fn add(self, o: Self) -> Self {
        Avx512(unsafe { std::arch::x86_64::_mm512_add_pd(self.0, o.0) })
    }
    #[inline(always)]
    fn sub(self, o: Self) -> Self {
        Avx512(unsafe { std::arch::x86_64::_mm512_sub_pd(self.0, o.0) })
    }
    #[inline(always)]
    fn mul(self, o: Self) -> Self {
        Avx512(unsafe { std::arch::x86_64::_mm512_mul_pd(self.0, o.0) })
    }
    #[inline(always)]
    fn div(self, o: Self) -> Self {
        Avx512(unsafe { std::arch::x86_64::_mm512_div_pd(self.0, o.0) })
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        Avx512(unsafe { std::arch::x86_64::_mm512_sqrt_pd(self.0) })
    }
    #[inline(always)]
    fn pick_max(self, o: Self) -> Self {
        // `vmaxpd a, b`: a if a > b, else b (also when either is NaN), as `maxpd`.
        Avx512(unsafe { std::arch::x86_64::_mm512_max_pd(self.0, o.0) })
    }
    #[inline(always)]
    fn pick_min(self, o: Self) -> Self {
        Avx512(unsafe { std::arch::x86_64::_mm512_min_pd(self.0, o.0) })
    }
    #[inline(always)]
    fn select_gt(self, o: Self, a: Self, b: Self) -> Self {
        use std::arch::x86_64::*;
        unsafe {
            let m = _mm512_cmp_pd_mask::<_CMP_GT_OQ>(self.0, o.0);
            Avx512(_mm512_mask_blend_pd(m, b.0, a.0))
        }
    }
    #[inline(always)]
    fn any_gt(self, o: Self) -> bool {
        use std::arch::x86_64::*;
        unsafe { _mm512_cmp_pd_mask::<_CMP_GT_OQ>(self.0, o.0) != 0 }
    }
    #[inline(always)]
    fn bits_add_shl(self, add: u64, shift: u32) -> Self {
        use std::arch::x86_64::*;
        unsafe {
            let b = _mm512_add_epi64(_mm512_castpd_si512(self.0), _mm512_set1_epi64(add as i64));
            let s = _mm_cvtsi32_si128(shift as i32);
            Avx512(_mm512_castsi512_pd(_mm512_sll_epi64(b, s)))
        }
    }
}

#[cfg(target_arch = "x86_64")]
impl Wide for Avx512 {
    const N: usize = 8;
    #[inline(always)]
    fn load_from(s: &[f64]) -> Self {
        let s = &s[..8];
        Avx512(unsafe { std::arch::x86_64::_mm512_loadu_pd(s.as_ptr()) })
    }
    #[inline(always)]
    fn store_to(self, s: &mut [f64]) {
        let s = &mut s[..8];
        unsafe { std::arch::x86_64::_mm512_storeu_pd(s.as_mut_ptr(), self.0) }
    }
    #[inline(always)]
    unsafe fn gather_from(col: &[f64], idx: &[u32]) -> Self {
        use std::arch::x86_64::*;
        let idx = &idx[..8];
        // In bounds: the caller's contract (indices < len ≤ 2³¹, non-negative as the
        // signed 32-bit offsets of the gather).
        unsafe {
            let i = _mm256_loadu_si256(idx.as_ptr().cast());
            Avx512(_mm512_i32gather_pd::<8>(i, col.as_ptr()))
        }
    }
}
