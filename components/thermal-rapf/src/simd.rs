//! Four `f64` lanes, written once for two back ends: a plain array (portable) and an
//! AVX vector (x86-64). A kernel generic over [`F64x4`] compiles to explicit vector
//! instructions where the compiler's auto-vectoriser shuffles (reductions into many
//! accumulators, e.g. the 21 products of a covariance).
//!
//! Both back ends do the same IEEE operations per lane (add, subtract, multiply; no
//! fused multiply-add), and [`F64x4::sum`] adds the lanes in one fixed order, so a
//! kernel gives bit-identical results on either (a test checks it).

/// Four `f64` lanes.
pub trait F64x4: Copy {
    /// All lanes 0.
    fn zero() -> Self;
    /// All lanes `x`.
    fn splat(x: f64) -> Self;
    /// The lanes of `a`.
    fn load(a: &[f64; 4]) -> Self;
    /// Lane-wise `self + o`.
    fn add(self, o: Self) -> Self;
    /// Lane-wise `self − o`.
    fn sub(self, o: Self) -> Self;
    /// Lane-wise `self · o`.
    fn mul(self, o: Self) -> Self;
    /// The lanes as an array.
    fn to_array(self) -> [f64; 4];
    /// `(l0 + l1) + (l2 + l3)`.
    #[inline(always)]
    fn sum(self) -> f64 {
        let a = self.to_array();
        (a[0] + a[1]) + (a[2] + a[3])
    }
}

impl F64x4 for [f64; 4] {
    #[inline(always)]
    fn zero() -> Self {
        [0.0; 4]
    }
    #[inline(always)]
    fn splat(x: f64) -> Self {
        [x; 4]
    }
    #[inline(always)]
    fn load(a: &[f64; 4]) -> Self {
        *a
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
    fn to_array(self) -> [f64; 4] {
        self
    }
}

/// An AVX vector of four `f64`.
///
/// Only ever used inside functions compiled with `#[target_feature(enable = "avx2")]`
/// and entered after `is_x86_feature_detected!("avx2")` (the [`crate::multiversion`]
/// pattern): that is what makes the intrinsics below sound, and lets them inline.
#[cfg(target_arch = "x86_64")]
#[derive(Clone, Copy)]
pub struct Avx(std::arch::x86_64::__m256d);

#[cfg(target_arch = "x86_64")]
impl F64x4 for Avx {
    #[inline(always)]
    fn zero() -> Self {
        // SAFETY: AVX is available wherever `Avx` is used (see the type's docs).
        Avx(unsafe { std::arch::x86_64::_mm256_setzero_pd() })
    }
    #[inline(always)]
    fn splat(x: f64) -> Self {
        // SAFETY: as in `zero`.
        Avx(unsafe { std::arch::x86_64::_mm256_set1_pd(x) })
    }
    #[inline(always)]
    fn load(a: &[f64; 4]) -> Self {
        // SAFETY: as in `zero`; `a` holds four f64 (an unaligned load).
        Avx(unsafe { std::arch::x86_64::_mm256_loadu_pd(a.as_ptr()) })
    }
    #[inline(always)]
    fn add(self, o: Self) -> Self {
        // SAFETY: as in `zero`.
        Avx(unsafe { std::arch::x86_64::_mm256_add_pd(self.0, o.0) })
    }
    #[inline(always)]
    fn sub(self, o: Self) -> Self {
        // SAFETY: as in `zero`.
        Avx(unsafe { std::arch::x86_64::_mm256_sub_pd(self.0, o.0) })
    }
    #[inline(always)]
    fn mul(self, o: Self) -> Self {
        // SAFETY: as in `zero`.
        Avx(unsafe { std::arch::x86_64::_mm256_mul_pd(self.0, o.0) })
    }
    #[inline(always)]
    fn to_array(self) -> [f64; 4] {
        let mut a = [0.0; 4];
        // SAFETY: as in `zero`; `a` has room for four f64 (an unaligned store).
        unsafe { std::arch::x86_64::_mm256_storeu_pd(a.as_mut_ptr(), self.0) };
        a
    }
}
