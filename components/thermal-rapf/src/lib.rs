//! The thermal estimator: the paper's four particle filters (PF, APF, RPF, RAPF) over
//! 6-state thermal hypotheses `[xT, yT, uT, vT, zi, w*]`, with a trust measure.
//!
//! The core is [`ThermalFilter`], a plain, seeded, deterministic struct: it is fed one
//! `EnergyRate` + `NavState` per plant tick and returns a `ThermalEstimate` after each
//! filter update (5 Hz by default). It knows nothing of IPC, files or clocks (the one
//! exception: the update's wall time is measured for `update_time_us`).
//!
//! - [`filter`]: the filter, its update cycle, robustness rules, trust and lock;
//! - [`fastmath`]: inlinable `ln`, `exp`, `powf`, `cbrt` of the hot loop;
//! - [`gauss`]: bulk standard-normal draws (ziggurat on eight vectorised xoshiro lanes);
//! - [`batch`]: the fast observation of the whole particle set at once
//!   ([`batch::fast_batch`]: `f32`, tabulated bell, branch-free, vectorised): the hot
//!   loop;
//! - [`observation`]: the exact observation model `h` per particle
//!   ([`observation::particle_observation`], `f64`: Allen's reference function with
//!   its analytic gradient, one pass), the reference the fast batch is tested against;
//! - [`resample`]: normalisation of the weights and low-variance resampling;
//! - [`regularize`]: weighted covariance, its Cholesky factor (with fallback) and the
//!   kernel bandwidth `h = G · hopt`;
//! - [`simd`]: `f64` lanes (portable, AVX, AVX-512) for the kernels the
//!   auto-vectoriser handles badly, the same bits on every CPU;
//! - [`synthetic`]: a fixed synthetic measurement stream (aircraft on random passes or
//!   a circle through a known Allen thermal) shared by the benchmark and the tests;
//!
//! Particles are stored as a struct of arrays; every buffer is allocated in
//! [`ThermalFilter::new`], an update allocates nothing (tested with a counting global
//! allocator) and costs O(N).

/// `$vis fn $name(args) -> ret` calling `$generic::<V>(args)` with `V` the AVX lanes
/// ([`simd::Avx`], in a function compiled for AVX2) when the CPU has AVX2 (detected at
/// run time, cached), else the portable lanes `[f64; 4]`. Both do the same IEEE
/// operations without fused multiply-add, so they give bit-identical results.
macro_rules! dispatch_lanes {
    ($(#[$m:meta])* $vis:vis fn $name:ident($($arg:ident : $ty:ty),* $(,)?) $(-> $ret:ty)? = $generic:ident) => {
        $(#[$m])* $vis fn $name($($arg: $ty),*) $(-> $ret)? {
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx2")]
                fn avx2($($arg: $ty),*) $(-> $ret)? {
                    $generic::<crate::simd::Avx>($($arg),*)
                }
                if std::is_x86_feature_detected!("avx2") {
                    // SAFETY: AVX2 is available (checked just above).
                    return unsafe { avx2($($arg),*) };
                }
            }
            $generic::<[f64; 4]>($($arg),*)
        }
    };
}

/// [`dispatch_lanes!`] for element-wise kernels generic over [`simd::Wide`]: AVX-512
/// lanes ([`simd::Avx512`]) where the CPU has AVX-512F, else as `dispatch_lanes!`.
/// Every width gives the same bits (no reduction across lanes).
macro_rules! dispatch_wide {
    ($(#[$m:meta])* $vis:vis fn $name:ident($($arg:ident : $ty:ty),* $(,)?) $(-> $ret:ty)? = $generic:ident) => {
        $(#[$m])* $vis fn $name($($arg: $ty),*) $(-> $ret)? {
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx512f,avx2")]
                fn avx512($($arg: $ty),*) $(-> $ret)? {
                    $generic::<crate::simd::Avx512>($($arg),*)
                }
                if std::is_x86_feature_detected!("avx512f") {
                    // SAFETY: AVX-512F and AVX2 are available (checked just above).
                    return unsafe { avx512($($arg),*) };
                }
            }
            // Otherwise AVX2 or portable, as `dispatch_lanes!` chooses.
            dispatch_lanes! {
                fn narrow($($arg: $ty),*) $(-> $ret)? = $generic
            }
            narrow($($arg),*)
        }
    };
}

pub mod batch;
pub mod fastmath;
pub mod filter;
pub mod gauss;
pub mod observation;
pub mod prior_walk;
pub mod regularize;
pub mod resample;
pub mod simd;
pub mod synthetic;

pub use filter::ThermalFilter;
