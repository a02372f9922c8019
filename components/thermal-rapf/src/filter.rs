//! [`ThermalFilter`]: the PF, APF, RPF and RAPF of MODEL.md over 6-state particles
//! `[xT, yT, uT, vT, zi, w*]`, as a plain, seeded, deterministic struct.
//!
//! # One update (every `1 / filter.update_hz` of sim time)
//!
//! 1. **Measurements between updates: block average.** Every accepted measurement
//!    (one `EnergyRate` + `NavState` per plant tick) is added to a block; at the update
//!    the block's mean Ėa is weighed against the observation model evaluated at the
//!    block's mean aircraft position, height and velocity, with the *unreduced* noise
//!    `σ = K1 |z| + K2` (`filter.noise_scale`, below). Why: (a) averaging removes the
//!    white part of the sensor noise (at 50 Hz / 5 Hz, √10 less); (b) `σ` is dominated
//!    by model error (`K1` is a fraction of the signal, `K2` covers the unmodelled
//!    strength gain and sink), which is
//!    correlated over a 0.2 s block, so multiplying the 10 likelihoods (or dividing `σ`
//!    by √10) would count the same error ten times, make the filter overconfident and
//!    collapse the cloud onto wrong hypotheses; (c) it costs one model evaluation per
//!    particle per update whatever the plant rate. Over 0.2 s the aircraft moves ≈ 2.4
//!    m, where `h` is linear to ≪ 0.1 W. The thermal's motion within the block (≤ 0.1 s
//!    × 6 m/s) is neglected, and the update time is that of the triggering measurement.
//! 2. **Propagate** (skipped at the first update): `xT += uT Δt`, `yT += vT Δt`;
//!    `[uT, vT] += ε`, `ε ~ N(0, (δdrift²/2) (Δt/T) I₂)` (`T` = the update period: `δ` is
//!    per update, scaled if updates were skipped), speed capped at 6 m/s by scaling;
//!    `zi += N(0, δzi² Δt/T)`, `w* += N(0, δw*² Δt/T)`, both kept above [`ZI_FLOOR_M`],
//!    [`WSTAR_FLOOR_MPS`] by reflection. RPF/RAPF keep each particle's `zi`, `w*` move
//!    by the Metropolis test against the Gamma priors where
//!    `filter.prior_invariant_walk` is set ([`crate::prior_walk`]; off by default), so
//!    the walk's stationary law is the prior. **Change of noise model** (for speed):
//!    MODEL.md's drift noise is `|ε| ~ N(0, δdrift²)` along a uniformly random direction; this
//!    isotropic Gaussian has the same covariance `δdrift²/2 · I₂` (a Rayleigh instead of
//!    a half-normal magnitude) and costs two normals instead of three plus a square root.
//!    For RPF/RAPF the drift noise is **fused** into this update's regularization jitter
//!    (step 6: one 6-D draw with covariance `h² S + diag(0, 0, q, q, 0, 0)`); that is
//!    exact in law because the drift noise of this update does not enter this update's
//!    weights (`xT`, `yT` advance with the old drift), and copies of a resampled particle
//!    now get independent drift noise. Likewise the `zi`, `w*` walk of the *next*
//!    interval (one update period) rides on this update's jitter (covariance
//!    `+ diag(0, 0, q, q, δzi², δw*²)`): independent Gaussians added to the same
//!    resampled particles before the next weighing, so the same law; `propagate` draws
//!    only what a longer interval (a postponed update) needs beyond the period. (A
//!    shorter one, the second update after a start off the update grid, gets the full
//!    period's walk: slightly more noise, once.) A particle that has left the domain
//!    (centred more than [`DOMAIN_RANGE_M`] from the aircraft, `zi` above
//!    [`ZI_CEILING_M`], `w*` above [`WSTAR_CEILING_MPS`]) is renewed (step 7) and
//!    counted in `injected_fraction`: without it a regularized cloud that
//!    hears no thermal grows by `1 + h²` in variance at every update, without bound.
//! 3. **Weigh**: Gaussian likelihood of the block Ėa given each particle (see
//!    [`crate::observation`], gradient term included; for the reference model the whole
//!    set at once, [`crate::batch::fast_batch`]: tabulated bell, vectorised), normalised
//!    without a per-particle logarithm ([`crate::resample::normalise_exp`]; likelihoods
//!    below 1e-30 of the best are set to 0, see [`crate::resample::LOG_WEIGHT_FLOOR`]).
//!    **Noise scale**
//!    (`filter.noise_scale`): `measurement` (default) takes `σ = K1 |z| + K2` from the
//!    measurement, the same for every particle, so the weights have no bias towards
//!    weak predictions; `prediction` is MODEL.md's reading, `σ = K1 |h| + K2` from each
//!    particle's own prediction, whose `1/σ` factor and `ν²` term favour hypotheses
//!    predicting a weaker signal (the likelihood peaks at `h ≈ z − K1 σ`). The
//!    measurement form is a deliberate choice against MODEL.md's reading; with it the
//!    best `K1` is 0.1 (figures in `docs/RESULTS.md`); the paper's 0.5 makes `σ` ≈ 35
//!    W in the core, which then carries almost no position information.
//!    **Adaptive noise** (`filter.adaptive_noise`, off by default): `σ` is multiplied
//!    by `√ν̄²`, `ν̄²` the trust's ≈ 10 s average of the squared normalised innovation
//!    (below; at least 1, at most [`MAX_NOISE_INFLATION2`]), so air motion the model
//!    does not hold (gusts, a strength that varies faster than the `w*` walk) widens
//!    the likelihood instead of making every particle improbable, which the adaptive
//!    kinds would read as a lost thermal and answer with injection.
//! 4. **Estimate** from the weighted set (before resampling, the lower-variance
//!    choice): mean and covariance of the 6 states, posterior means of `r2`, `wc` and
//!    the predicted Ėa, effective sample size, trust.
//! 5. **Resample** (low variance), every update, as in the paper.
//! 6. RPF/RAPF: **regularize** with `h = G · hopt` and the Cholesky factor of the
//!    covariance of step 4 ([`crate::regularize`]), fused with the drift noise (step
//!    2, [`crate::regularize::fused_factor`]); drift speed, `zi`, `w*` are then kept in
//!    range as in step 2 and the jitter's `zi`, `w*` move passes step 2's prior test,
//!    if set (a rejected copy keeps its parent's `zi`, `w*`). The normals come in bulk
//!    from [`crate::gauss`]. Steps 5 and 6 are one pass
//!    ([`crate::regularize::resample_jitter`]: each copy is gathered from the weighted
//!    set and jittered on the way).
//! 7. APF/RAPF: **inject**: each particle is replaced by a renewed one with
//!    probability `max(0, 1 − w_fast / w_slow)` (independently; drawn as geometric gaps
//!    between replaced particles, the same law at `N p + 1` draws). A renewed particle
//!    (injected, or out of the domain) is, with probability `filter.lift_proposal`
//!    while the lift centroid (`updraft_baselines::centroid`, fed every accepted
//!    measurement) has a recent estimate, a random particle of the cloud moved to a
//!    point drawn around that centroid; otherwise a newly generated one. `w_slow`,
//!    `w_fast` are the
//!    slow and fast exponential averages of the mean likelihood (Thrun et al. §8.3.5),
//!    kept in the log domain. **Choice**: the mean likelihood is scaled by
//!    `σ(z) √(2π)`, `σ(z) = K1 |z| + K2` (one factor per update, so the weights are
//!    unchanged), because the raw density's `1/σ` falls several-fold whenever the
//!    aircraft enters the thermal, which would read as a lost thermal at every pass. The averages are tracked by every kind (they feed the
//!    trust), only the adaptive kinds inject.
//!
//! # Robustness
//!
//! A measurement with a NaN/Inf field, a height outside (0, 20 km), a speed above
//! 150 m/s, |Ėa| above `m g · 30 m/s`, or a sim time earlier than the previous one is
//! rejected and counted ([`ThermalFilter::rejected_measurements`]); it never enters the
//! weights. An update that finds no finite likelihood regenerates the whole cloud
//! around the aircraft (counted in `weight_recoveries`). A covariance that is not
//! positive definite takes the fallback of [`crate::regularize`] (counted in
//! `covariance_fallbacks`). Every output field is finite.
//!
//! # Trust and lock
//!
//! `trust = c_spread · c_fit · c_health ∈ [0, 1]`, from the filter's own state:
//! - `c_spread = 1 / (1 + (s / (0.25 r2))²)` with `s = √(Sxx + Syy)` the cloud's RMS
//!   horizontal spread and `r2` the estimated radius: a cloud much tighter than the
//!   thermal is localised (0.5 at a spread of a quarter radius);
//! - `c_fit = exp(−ν̄² / 8)`, `ν̄²` an exponential average (α = 0.02 per update, ≈ 10 s at
//!   5 Hz, longer than the gaps between passes; per update period with
//!   `filter.rate_basis = "time"`, below)
//!   of the squared normalised innovation `((z − ĥ⁻) / σ)²` of the prior
//!   predictive mean ĥ⁻ (`σ` of the noise scale: `σ(z)`, or `σ(ĥ⁻)` for `prediction`): a tight cloud in the wrong place mispredicts the measurements;
//! - `c_health = min(1, w_fast / w_slow)`: the recent likelihood has fallen behind the
//!   long-run one when the thermal is being lost.
//!
//! **Rate basis** (`filter.rate_basis`): `update` (default) moves `w_slow`, `w_fast`
//! and `ν̄²` by their rate at every update; `time` counts the rates per update period
//! `T`, an update `Δt` after the last applying `1 − (1 − α)^(Δt / T)`, which keeps
//! their time constants when measurements come every 1–8 s (a logged flight's fixes)
//! and is the same at one update per `T`.
//!
//! **Drift prior** (`filter.drift_prior`): generated particles take their drift
//! uniform in the disc of `filter.max_drift_mps` (default), or `wind`: the wind the
//! aircraft infers on board (ground velocity minus the airspeed along the heading,
//! averaged over [`WIND_AVERAGE_S`]) plus `N(0, filter.drift_prior_sigma_mps²)` per
//! component, capped.
//!
//! `locked = trust ≥ filter.lock_trust`. The scale constants are first guesses, to be
//! calibrated by the campaign (trust is only useful if high trust means a small error).
//!
//! # Determinism
//!
//! The same config, mass, seed and measurement sequence give bit-identical estimates,
//! except `update_time_us`, the wall time of the update (`std::time::Instant`), the one
//! non-deterministic field.

use std::time::Instant;

use nalgebra::Matrix6;
use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, Gamma, StandardNormal};
use rand_pcg::Pcg64Mcg;
use updraft_baselines::centroid::LiftCentroid;
use updraft_interfaces::{
    DriftPrior, EnergyRate, EstimatorKind, FilterConfig, Header, NavState, NoiseScale, Particle,
    RateBasis, ThermalEstimate,
};
use updraft_models::G_MPS2;
use updraft_models::updraft::UpdraftModel;

use crate::batch::{self, BellTable};
use crate::gauss::Gauss;
use crate::observation::{Aircraft, particle_observation, to_models};
use crate::prior_walk::{GammaLog, PriorTest, SERIES_T_MAX, keep_log_ratio};
use crate::regularize::{self, NX};
use crate::resample;

/// `zi` is kept above this, m (a random walk or jitter may not make it vanish).
pub const ZI_FLOOR_M: f64 = 50.0;
/// `w*` is kept above this, m/s.
pub const WSTAR_FLOOR_MPS: f64 = 0.05;
/// A particle centred farther than this from the aircraft has left the filter's
/// domain, m: the aircraft's own lift readings say nothing of a thermal kilometres
/// away (ten times the default generation radius).
pub const DOMAIN_RANGE_M: f64 = 3000.0;
/// A particle with `zi` above this has left the domain, m (deeper than any measured
/// convective boundary layer, ≈ 5 km over deserts).
pub const ZI_CEILING_M: f64 = 6000.0;
/// A particle with `w*` above this has left the domain, m/s: strong convection gives
/// 3–4 m/s; the bound stays far above every prior's tail (the `replay` scenario's
/// w* prior, mean 6 m/s, shape 4, puts 15 % above 10 m/s).
pub const WSTAR_CEILING_MPS: f64 = 20.0;
/// A measurement with |Ėa| above `m g` times this is rejected, m/s of netto climb.
pub const MAX_NETTO_MPS: f64 = 30.0;
/// Heights outside (0, this) are rejected, m.
pub const MAX_HEIGHT_M: f64 = 20_000.0;
/// Speeds above this are rejected, m/s.
pub const MAX_SPEED_MPS: f64 = 150.0;
/// Positions farther than this from the origin are rejected, m.
pub const MAX_POSITION_M: f64 = 1.0e7;
/// Spread scale of the trust: `c_spread = 0.5` at `s = SPREAD_SCALE · r2`.
pub const TRUST_SPREAD_SCALE: f64 = 0.25;
/// Fit scale of the trust: `c_fit = exp(−ν̄² / TRUST_FIT_SCALE)`.
pub const TRUST_FIT_SCALE: f64 = 8.0;
/// Rate of the innovation average of the trust, per update.
pub const TRUST_NIS_ALPHA: f64 = 0.02;
/// With `filter.adaptive_noise`, the most σ is widened: a factor √ of this.
pub const MAX_NOISE_INFLATION2: f64 = 100.0;
/// Time constant of the on-board wind average of `filter.drift_prior = "wind"`, s:
/// about one thermalling turn, over which the heading and airspeed errors of single
/// measurements cancel.
pub const WIND_AVERAGE_S: f64 = 30.0;

/// Struct-of-arrays particle states.
#[derive(Debug, Clone)]
struct Soa {
    x: Vec<f64>,
    y: Vec<f64>,
    u: Vec<f64>,
    v: Vec<f64>,
    zi: Vec<f64>,
    ws: Vec<f64>,
}

impl Soa {
    fn new(n: usize) -> Self {
        Soa {
            x: vec![0.0; n],
            y: vec![0.0; n],
            u: vec![0.0; n],
            v: vec![0.0; n],
            zi: vec![0.0; n],
            ws: vec![0.0; n],
        }
    }

    /// The six state columns (each of length N), in state order, mutable.
    fn cols_mut(&mut self) -> [&mut [f64]; NX] {
        [
            &mut self.x,
            &mut self.y,
            &mut self.u,
            &mut self.v,
            &mut self.zi,
            &mut self.ws,
        ]
    }

    /// The six state columns (each of length N), in state order.
    fn cols(&self) -> [&[f64]; NX] {
        [&self.x, &self.y, &self.u, &self.v, &self.zi, &self.ws]
    }
}

/// Where the lift centroid put the lift, and when.
#[derive(Debug, Clone, Copy)]
struct LiftCentre {
    x_m: f64,
    y_m: f64,
    radius_m: f64,
    time_ns: u64,
}

/// The lift centroid is a proposal for this long after its estimate, ns (it estimates
/// once per sim second).
const LIFT_CENTRE_MAX_AGE_NS: u64 = 2_000_000_000;

/// σ of a renewal around the lift, per axis, as a fraction of the centroid's radius
/// (the lift-weighted RMS distance of its fixes): about the centroid's own error
/// (≈ 13 m over the climatology, for radii of ≈ 50 m); a wider spread (radius / √2)
/// locked the climatology in 88 % instead of 95 % (`docs/RESULTS.md`).
const LIFT_SPREAD: f64 = 0.25;

/// Sums of the measurements since the last update.
#[derive(Debug, Clone, Copy, Default)]
struct Block {
    count: u32,
    z_w: f64,
    x_m: f64,
    y_m: f64,
    h_m: f64,
    vx_mps: f64,
    vy_mps: f64,
    hdot_mps: f64,
}

/// The thermal estimator (see the module docs).
#[derive(Debug, Clone)]
pub struct ThermalFilter {
    kind: EstimatorKind,
    model: UpdraftModel,
    /// The tabulated bell of the reference model (process-wide, built once).
    bell: &'static BellTable,
    /// Work columns of the batch observation model.
    scratch: batch::Scratch,
    n: usize,
    mass_kg: f64,
    period_ns: u64,
    regularization_gain: f64,
    alpha_slow: f64,
    alpha_fast: f64,
    drift_sigma_mps: f64,
    zi_sigma_m: f64,
    wstar_sigma_mps: f64,
    k1: f64,
    k2_w: f64,
    noise_scale: NoiseScale,
    adaptive_noise: bool,
    generation_radius_m: f64,
    zi_prior: Gamma<f64>,
    wstar_prior: Gamma<f64>,
    lock_trust: f64,
    /// Drift speed cap, m/s, and its square.
    max_drift_mps: f64,
    max_drift2: f64,
    drift_prior: DriftPrior,
    drift_prior_sigma_mps: f64,
    rate_basis: RateBasis,
    /// The Metropolis test of every `zi`, `w*` move (`filter.prior_invariant_walk`).
    prior_test: Option<PriorTest>,
    /// Share of renewed particles placed around the lift (`filter.lift_proposal`), the
    /// centroid locator fed every accepted measurement (only when the share is
    /// positive), and its latest estimate.
    lift_proposal: f64,
    lift: Option<LiftCentroid>,
    lift_centre: Option<LiftCentre>,
    /// The on-board wind average (north, east, m/s) and the time of its last sample,
    /// ns (`drift_prior = "wind"` only).
    wind_ne_mps: [f64; 2],
    wind_time_ns: Option<u64>,

    rng: Pcg64Mcg,
    /// Bulk normals of propagation and regularization.
    gauss: Gauss,
    /// Buffer of those normals: 6 per particle.
    eps: Vec<f64>,
    /// Per-component variance of this update's drift noise, m²/s², when it is fused
    /// into the regularization jitter (regularized kinds); 0 otherwise.
    uv_var: f64,
    /// Length of the next interval whose zi, w* walk the last jitter already added, s
    /// (regularized kinds; 0 otherwise).
    walk_ahead_s: f64,
    p: Soa,
    /// Back buffer of resampling; after an update it holds the weighted set of that
    /// update (before resampling), whose weights are in `w`.
    q: Soa,
    a: Vec<f64>,
    inv_sigma: Vec<f64>,
    w: Vec<f64>,
    r2: Vec<f64>,
    wc: Vec<f64>,
    hpred: Vec<f64>,
    idx: Vec<u32>,
    /// Whether `q`/`w` hold an update's weighted set (else `p` is the uniform prior).
    weighted_cloud: bool,

    block: Block,
    next_due_ns: u64,
    last_time_ns: Option<u64>,
    last_update_ns: Option<u64>,
    initialised: bool,
    log_w_slow: f64,
    log_w_fast: f64,
    nis_avg: f64,
    seq: u64,
    rejected: u64,
    weight_recoveries: u64,
    covariance_fallbacks: u64,
}

fn finite_or(x: f64, fallback: f64) -> f64 {
    if x.is_finite() { x } else { fallback }
}

fn positive_or(x: f64, fallback: f64) -> f64 {
    if x.is_finite() && x > 0.0 {
        x
    } else {
        fallback
    }
}

/// Whether a particle's drift, `zi` and `w*` are inside the filter's domain (finite
/// drift, `zi` ≤ [`ZI_CEILING_M`], `w*` ≤ [`WSTAR_CEILING_MPS`]; a NaN fails). Without
/// branches (non-short-circuit `&`), so the domain scan vectorises.
#[inline(always)]
fn states_in_domain(u: f64, v: f64, zi: f64, ws: f64) -> bool {
    (zi <= ZI_CEILING_M) & (ws <= WSTAR_CEILING_MPS) & u.is_finite() & v.is_finite()
}

/// `ln((1 − α) e^a + α e^b)`, exactly, without overflow.
fn log_mix(a: f64, b: f64, alpha: f64) -> f64 {
    if alpha <= 0.0 {
        return a;
    }
    if alpha >= 1.0 {
        return b;
    }
    let la = a + (1.0 - alpha).ln();
    let lb = b + alpha.ln();
    let m = la.max(lb);
    m + ((la - m).exp() + (lb - m).exp()).ln()
}

/// A point uniform in the unit disc, by rejection from the square (accepted with
/// probability π/4): the same law as `√u (cos 2πv, sin 2πv)`, without the square root
/// and the libm sine and cosine (injection generates ≈ 1–6 % of the particles at
/// every update).
fn unit_disc(rng: &mut Pcg64Mcg) -> (f64, f64) {
    loop {
        let a = 2.0 * rng.random::<f64>() - 1.0;
        let b = 2.0 * rng.random::<f64>() - 1.0;
        if a * a + b * b <= 1.0 {
            return (a, b);
        }
    }
}

impl ThermalFilter {
    /// A filter with `config`'s tunables (assumed validated by `Scenario::validate`;
    /// values that would break the filter are replaced: `N ≥ 1`, a non-positive rate
    /// by 5 Hz, non-positive `K2`, priors or radius by the defaults). `mass_kg` from
    /// `scenario.aircraft`; `seed` = `streams::derive_seed(scenario.seed,
    /// streams::FILTER)`. The cloud is generated at the first accepted measurement,
    /// around the aircraft.
    ///
    /// # Panics
    /// If `config.kind` is not a particle filter (a caller's bug: estimators are built
    /// by kind in `updraft_estimators::build`).
    pub fn new(config: &FilterConfig, mass_kg: f64, seed: u64) -> Self {
        assert!(
            config.kind.is_particle_filter(),
            "ThermalFilter::new: {} is not a particle filter",
            config.kind
        );
        let d = FilterConfig::default();
        let n = (config.particles.max(1)) as usize;
        let update_hz = positive_or(config.update_hz, d.update_hz);
        let period_ns = ((1.0e9 / update_hz).round() as u64).max(1);
        let max_drift_mps = positive_or(config.max_drift_mps, d.max_drift_mps);
        let lift_proposal = finite_or(config.lift_proposal, 0.0).clamp(0.0, 1.0);
        // The priors' mean and shape, a non-positive one replaced by the default's.
        let zi_ms = (
            positive_or(config.zi_mean_m, d.zi_mean_m),
            positive_or(config.zi_gamma_shape, d.zi_gamma_shape),
        );
        let ws_ms = (
            positive_or(config.wstar_mean_mps, d.wstar_mean_mps),
            positive_or(config.wstar_gamma_shape, d.wstar_gamma_shape),
        );
        let gamma = |(mean, shape): (f64, f64), dm: f64, ds: f64| {
            Gamma::new(shape, mean / shape)
                .unwrap_or_else(|_| Gamma::new(ds, dm / ds).expect("default prior is valid"))
        };
        ThermalFilter {
            kind: config.kind,
            model: to_models(config.observation_model),
            bell: BellTable::get(),
            scratch: batch::Scratch::new(n),
            n,
            mass_kg: positive_or(mass_kg, 2.5),
            period_ns,
            regularization_gain: finite_or(config.regularization_gain, d.regularization_gain)
                .max(0.0),
            alpha_slow: finite_or(config.alpha_slow, d.alpha_slow).clamp(0.0, 1.0),
            alpha_fast: finite_or(config.alpha_fast, d.alpha_fast).clamp(0.0, 1.0),
            drift_sigma_mps: finite_or(config.drift_sigma_mps, d.drift_sigma_mps).max(0.0),
            zi_sigma_m: finite_or(config.zi_sigma_m, d.zi_sigma_m).max(0.0),
            wstar_sigma_mps: finite_or(config.wstar_sigma_mps, d.wstar_sigma_mps).max(0.0),
            k1: finite_or(config.k1(), config.kind.default_k1()).max(0.0),
            k2_w: positive_or(config.k2_w, d.k2_w),
            noise_scale: config.noise_scale,
            adaptive_noise: config.adaptive_noise,
            generation_radius_m: positive_or(config.generation_radius_m, d.generation_radius_m),
            zi_prior: gamma(zi_ms, d.zi_mean_m, d.zi_gamma_shape),
            wstar_prior: gamma(ws_ms, d.wstar_mean_mps, d.wstar_gamma_shape),
            prior_test: (config.prior_invariant_walk && config.kind.is_regularized()).then(|| {
                PriorTest {
                    zi: GammaLog::new(zi_ms.0, zi_ms.1),
                    wstar: GammaLog::new(ws_ms.0, ws_ms.1),
                }
            }),
            lock_trust: finite_or(config.lock_trust, d.lock_trust).clamp(0.0, 1.0),
            lift_proposal,
            lift: (lift_proposal > 0.0).then(|| LiftCentroid::new(config, mass_kg)),
            lift_centre: None,
            max_drift_mps,
            max_drift2: max_drift_mps * max_drift_mps,
            drift_prior: config.drift_prior,
            drift_prior_sigma_mps: finite_or(config.drift_prior_sigma_mps, 0.0).max(0.0),
            rate_basis: config.rate_basis,
            wind_ne_mps: [0.0; 2],
            wind_time_ns: None,
            rng: Pcg64Mcg::seed_from_u64(seed),
            // The normal generator's four seeds: derived from the filter seed by a fixed
            // odd-constant offset per lane (splitmix-like; any distinct seeds do).
            gauss: Gauss::new(std::array::from_fn(|k| {
                seed ^ (0x9E37_79B9_7F4A_7C15u64.wrapping_mul(k as u64 + 1))
            })),
            eps: vec![0.0; NX * n],
            uv_var: 0.0,
            walk_ahead_s: 0.0,
            p: Soa::new(n),
            q: Soa::new(n),
            a: vec![0.0; n],
            inv_sigma: vec![0.0; n],
            w: vec![1.0 / n as f64; n],
            r2: vec![0.0; n],
            wc: vec![0.0; n],
            hpred: vec![0.0; n],
            idx: vec![0; n],
            weighted_cloud: false,
            block: Block::default(),
            next_due_ns: 0,
            last_time_ns: None,
            last_update_ns: None,
            initialised: false,
            log_w_slow: 0.0,
            log_w_fast: 0.0,
            nis_avg: 0.0,
            seq: 0,
            rejected: 0,
            weight_recoveries: 0,
            covariance_fallbacks: 0,
        }
    }

    /// The filter kind.
    pub fn kind(&self) -> EstimatorKind {
        self.kind
    }

    /// Number of particles N.
    pub fn particle_count(&self) -> usize {
        self.n
    }

    /// Measurements rejected so far (NaN, Inf, out of range, time going backwards).
    pub fn rejected_measurements(&self) -> u64 {
        self.rejected
    }

    /// Feed one measurement (every plant tick, with the `EnergyRate` and `NavState` of
    /// that tick). Runs a filter update when one is due (on the sim-time grid
    /// `k / update_hz`, the first at the first measurement) and returns its estimate;
    /// `None` between updates, and at a due update whose block holds no accepted
    /// measurement (the update is then postponed to the next grid point).
    pub fn handle(&mut self, energy: &EnergyRate, nav: &NavState) -> Option<ThermalEstimate> {
        let t_ns = energy.header.sim_time_ns;
        if let Some(last) = self.last_time_ns
            && t_ns < last
        {
            self.rejected += 1;
            return None;
        }
        self.last_time_ns = Some(t_ns);
        if self.accept(energy, nav) {
            if self.drift_prior == DriftPrior::Wind {
                self.track_wind(t_ns, energy.airspeed_mps, nav);
            }
            if let Some(e) = self.lift.as_mut().and_then(|l| l.handle(energy, nav)) {
                self.lift_centre = Some(LiftCentre {
                    x_m: e.state_mean[0],
                    y_m: e.state_mean[1],
                    radius_m: e.r2_m,
                    time_ns: t_ns,
                });
            }
            let b = &mut self.block;
            b.count += 1;
            b.z_w += energy.energy_rate_w;
            b.x_m += nav.position_ned_m[0];
            b.y_m += nav.position_ned_m[1];
            b.h_m += -nav.position_ned_m[2];
            b.vx_mps += nav.velocity_ned_mps[0];
            b.vy_mps += nav.velocity_ned_mps[1];
            b.hdot_mps += -nav.velocity_ned_mps[2];
        } else {
            self.rejected += 1;
        }
        if t_ns < self.next_due_ns {
            return None;
        }
        self.next_due_ns = (t_ns / self.period_ns + 1) * self.period_ns;
        if self.block.count == 0 {
            return None;
        }
        let started = Instant::now();
        let mut est = self.update(&energy.header);
        est.update_time_us = started.elapsed().as_secs_f64() * 1e6;
        Some(est)
    }

    /// Adds one measurement's wind (ground velocity minus the airspeed along the
    /// heading) to the exponential average of [`WIND_AVERAGE_S`]; a non-finite or
    /// implausible (above the drift cap's double) sample is left out.
    fn track_wind(&mut self, t_ns: u64, airspeed_mps: f64, nav: &NavState) {
        let yaw = nav.euler_rad[2];
        let w = [
            nav.velocity_ned_mps[0] - airspeed_mps * yaw.cos(),
            nav.velocity_ned_mps[1] - airspeed_mps * yaw.sin(),
        ];
        if !(w[0].is_finite() && w[1].is_finite()) || w[0].hypot(w[1]) > 2.0 * self.max_drift_mps {
            return;
        }
        let k = match self.wind_time_ns {
            None => 1.0,
            Some(t0) => 1.0 - (-(t_ns.saturating_sub(t0) as f64 * 1e-9) / WIND_AVERAGE_S).exp(),
        };
        self.wind_time_ns = Some(t_ns);
        for (a, x) in self.wind_ne_mps.iter_mut().zip(w) {
            *a += k * (x - *a);
        }
    }

    /// Caps the drift speed at the filter's cap by scaling (the jitter's rule).
    #[inline(always)]
    fn cap_drift(&self, u: f64, v: f64) -> (f64, f64) {
        regularize::cap_speed(u, v, self.max_drift_mps, self.max_drift2, 1.0)
    }

    fn accept(&self, e: &EnergyRate, nav: &NavState) -> bool {
        let max_rate = self.mass_kg * G_MPS2 * MAX_NETTO_MPS;
        let p = nav.position_ned_m;
        let v = nav.velocity_ned_mps;
        let h = -p[2];
        e.energy_rate_w.is_finite()
            && e.energy_rate_w.abs() <= max_rate
            && p.iter().chain(v.iter()).all(|x| x.is_finite())
            && p[0].abs() <= MAX_POSITION_M
            && p[1].abs() <= MAX_POSITION_M
            && h > 0.0
            && h < MAX_HEIGHT_M
            && (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt() <= MAX_SPEED_MPS
    }

    /// Draws a new particle around the aircraft into slot `i` of `p`: the centre
    /// uniform in the disc of the generation radius, the drift uniform in the disc of
    /// the speed cap (or around the on-board wind, `drift_prior = "wind"`), `zi` and
    /// `w*` from their priors.
    fn generate(&mut self, i: usize, ax: f64, ay: f64) {
        let (dx, dy) = unit_disc(&mut self.rng);
        let (u, v) = match self.drift_prior {
            DriftPrior::Uniform => {
                let (du, dv) = unit_disc(&mut self.rng);
                (self.max_drift_mps * du, self.max_drift_mps * dv)
            }
            DriftPrior::Wind => {
                let nu: f64 = StandardNormal.sample(&mut self.rng);
                let nv: f64 = StandardNormal.sample(&mut self.rng);
                let s = self.drift_prior_sigma_mps;
                self.cap_drift(self.wind_ne_mps[0] + s * nu, self.wind_ne_mps[1] + s * nv)
            }
        };
        let zi: f64 = self.zi_prior.sample(&mut self.rng);
        let ws: f64 = self.wstar_prior.sample(&mut self.rng);
        self.p.x[i] = ax + self.generation_radius_m * dx;
        self.p.y[i] = ay + self.generation_radius_m * dy;
        self.p.u[i] = u;
        self.p.v[i] = v;
        self.p.zi[i] = regularize::reflect_above(zi, ZI_FLOOR_M);
        self.p.ws[i] = regularize::reflect_above(ws, WSTAR_FLOOR_MPS);
    }

    /// Renews slot `i` of `p` (an injected particle, or one that left the domain):
    /// with probability `filter.lift_proposal`, while the lift centroid has a recent
    /// estimate within the generation radius of the aircraft at `(ax, ay)` (a centroid
    /// of fixes with next to no lift can lie anywhere), a random particle of the cloud
    /// (its drift, `zi`, `w*`: what the cloud has learnt) moved to a point drawn around
    /// the lift, each axis `σ = LIFT_SPREAD · radius` (the radius at most the
    /// generation radius); otherwise [`Self::generate`].
    fn renew(&mut self, i: usize, ax: f64, ay: f64) {
        if let Some(c) = self.lift_centre
            && self.last_time_ns.unwrap_or(0).saturating_sub(c.time_ns) <= LIFT_CENTRE_MAX_AGE_NS
            && (c.x_m - ax).hypot(c.y_m - ay) <= self.generation_radius_m
            && self.rng.random::<f64>() < self.lift_proposal
        {
            let j = self.rng.random_range(0..self.n);
            let p = &self.p;
            if states_in_domain(p.u[j], p.v[j], p.zi[j], p.ws[j]) {
                let s = LIFT_SPREAD * c.radius_m.min(self.generation_radius_m);
                let nx: f64 = StandardNormal.sample(&mut self.rng);
                let ny: f64 = StandardNormal.sample(&mut self.rng);
                let p = &mut self.p;
                p.x[i] = c.x_m + s * nx;
                p.y[i] = c.y_m + s * ny;
                (p.u[i], p.v[i], p.zi[i], p.ws[i]) = (p.u[j], p.v[j], p.zi[j], p.ws[j]);
                return;
            }
        }
        self.generate(i, ax, ay);
    }

    /// Renews ([`Self::renew`], the aircraft at `(ax, ay)`) every particle that has
    /// left the domain ([`DOMAIN_RANGE_M`], [`ZI_CEILING_M`], [`WSTAR_CEILING_MPS`]; a
    /// non-finite state too); returns how many.
    fn regenerate_out_of_domain(&mut self, ax: f64, ay: f64) -> usize {
        let mut count = 0;
        let mut from = 0;
        while let Some(i) = self.first_out_of_domain(from, ax, ay) {
            self.renew(i, ax, ay);
            count += 1;
            from = i + 1;
        }
        count
    }

    /// The first particle at or after `from` outside the domain (see
    /// [`Self::regenerate_out_of_domain`]). A particle out of the domain is rare, so the
    /// scan is the cost: the test is branch-free, eight particles at a time (it
    /// vectorises), the exact one looked for only in a group that has one.
    fn first_out_of_domain(&self, from: usize, ax: f64, ay: f64) -> Option<usize> {
        const GROUP: usize = 8;
        let r2max = DOMAIN_RANGE_M * DOMAIN_RANGE_M;
        let n = self.n;
        let [x, y, u, v, zi, ws] = self.p.cols().map(|c| &c[from.min(n)..n]);
        // Non-short-circuit `&` (a NaN fails every `<=`).
        let inside = |x: f64, y: f64, u: f64, v: f64, zi: f64, ws: f64| {
            let (dx, dy) = (x - ax, y - ay);
            (dx * dx + dy * dy <= r2max) & states_in_domain(u, v, zi, ws)
        };
        let at = |i: usize| !inside(x[i], y[i], u[i], v[i], zi[i], ws[i]);
        let groups = x.len() / GROUP;
        let group_out = |g: usize| {
            let r = g * GROUP..(g + 1) * GROUP;
            let c: [&[f64; GROUP]; NX] =
                [x, y, u, v, zi, ws].map(|c| c[r.clone()].try_into().expect("one group"));
            !(0..GROUP).fold(true, |all, k| {
                all & inside(c[0][k], c[1][k], c[2][k], c[3][k], c[4][k], c[5][k])
            })
        };
        (0..groups)
            .find(|&g| group_out(g))
            .map_or(groups * GROUP..x.len(), |g| g * GROUP..(g + 1) * GROUP)
            .find(|&i| at(i))
            .map(|i| from + i)
    }

    fn regenerate_all(&mut self, ax: f64, ay: f64) {
        for i in 0..self.n {
            self.generate(i, ax, ay);
        }
        self.w.fill(1.0 / self.n as f64);
    }

    fn propagate(&mut self, dt_s: f64) {
        let period_s = self.period_ns as f64 * 1e-9;
        let scale2 = dt_s / period_s;
        // Drift noise: an isotropic 2-D Gaussian with σ = δdrift/√2 per component, the
        // same covariance (δdrift²/2 · I) as MODEL.md's |ε| ~ N(0, δdrift²) along a
        // uniformly random direction. Regularized kinds fuse it into this update's
        // jitter (it does not touch this update's weights: x, y advance with the old
        // drift), so it costs no draws here.
        let uv_var = 0.5 * self.drift_sigma_mps * self.drift_sigma_mps * scale2;
        let fused = self.kind.is_regularized();
        // The zi, w* walk over this interval, less what the last jitter already added.
        let walk_s = (dt_s - std::mem::take(&mut self.walk_ahead_s)).max(0.0);
        let walk_scale = (walk_s / period_s).sqrt();
        let (sz, sw) = (
            self.zi_sigma_m * walk_scale,
            self.wstar_sigma_mps * walk_scale,
        );
        let walk = walk_s > 0.0 && (sz > 0.0 || sw > 0.0);
        let n = self.n;
        let per = usize::from(walk) * 2 + usize::from(!fused) * 2;
        let eps = &mut self.eps[..per * n];
        self.gauss.fill(eps);
        let [x, y, u, v, zi, ws] = self.p.cols_mut();
        for i in 0..n {
            x[i] += u[i] * dt_s;
            y[i] += v[i] * dt_s;
        }
        let (ewalk, euv) = eps.split_at(usize::from(walk) * 2 * n);
        if walk {
            let (ez, ew) = ewalk.split_at(n);
            for i in 0..n {
                let z1 = regularize::reflect_above(zi[i] + sz * ez[i], ZI_FLOOR_M);
                let w1 = regularize::reflect_above(ws[i] + sw * ew[i], WSTAR_FLOOR_MPS);
                let keep = match &self.prior_test {
                    None => true,
                    Some(t) => t.keep(zi[i], ws[i], z1, w1, || self.rng.random()),
                };
                if keep {
                    (zi[i], ws[i]) = (z1, w1);
                }
            }
        }
        if fused {
            self.uv_var = uv_var;
        } else {
            let sd = uv_var.sqrt();
            let (eu, ev) = euv.split_at(n);
            for i in 0..n {
                (u[i], v[i]) = regularize::cap_speed(
                    u[i] + sd * eu[i],
                    v[i] + sd * ev[i],
                    self.max_drift_mps,
                    self.max_drift2,
                    1.0,
                );
            }
        }
    }

    fn update(&mut self, header: &Header) -> ThermalEstimate {
        let b = std::mem::take(&mut self.block);
        let k = 1.0 / b.count as f64;
        let z = b.z_w * k;
        let ac = Aircraft {
            x_m: b.x_m * k,
            y_m: b.y_m * k,
            h_m: b.h_m * k,
            vx_mps: b.vx_mps * k,
            vy_mps: b.vy_mps * k,
            hdot_mps: b.hdot_mps * k,
            mass_kg: self.mass_kg,
        };
        let t_ns = header.sim_time_ns;
        // Update periods since the last update: what the averages' rates count with
        // `rate_basis = "time"`.
        let periods = match (self.rate_basis, self.last_update_ns) {
            (RateBasis::Time, Some(last)) => {
                t_ns.saturating_sub(last) as f64 / self.period_ns as f64
            }
            _ => 1.0,
        };
        let rate = |alpha: f64| {
            if periods == 1.0 {
                alpha
            } else {
                1.0 - (1.0 - alpha).powf(periods)
            }
        };
        self.uv_var = 0.0;
        if !self.initialised {
            self.regenerate_all(ac.x_m, ac.y_m);
            self.initialised = true;
        } else if let Some(last) = self.last_update_ns {
            let dt_s = t_ns.saturating_sub(last) as f64 * 1e-9;
            if dt_s > 0.0 {
                self.propagate(dt_s);
            }
        }
        self.last_update_ns = Some(t_ns);
        let mut injected = self.regenerate_out_of_domain(ac.x_m, ac.y_m);

        // Weigh.
        let (k1, k2) = (self.k1, self.k2_w);
        let sigma_base = k1 * z.abs() + k2;
        // Widened while the recent innovations say the model misses part of the signal.
        let inflation = if self.adaptive_noise {
            self.nis_avg.clamp(1.0, MAX_NOISE_INFLATION2).sqrt()
        } else {
            1.0
        };
        let sigma_z = sigma_base * inflation;
        let n = self.n;
        let prior_pred;
        {
            let p = &self.p;
            let (px, py, pzi, pws) = (&p.x[..n], &p.y[..n], &p.zi[..n], &p.ws[..n]);
            let (a, hpred, r2v, wcv) = (
                &mut self.a[..n],
                &mut self.hpred[..n],
                &mut self.r2[..n],
                &mut self.wc[..n],
            );
            if self.model == UpdraftModel::AllenReference {
                batch::fast_batch(
                    self.bell,
                    &ac,
                    [px, py, pzi, pws],
                    batch::Outputs {
                        hpred: &mut *hpred,
                        r2: r2v,
                        wc: wcv,
                    },
                    &mut self.scratch,
                );
            } else {
                for i in 0..n {
                    let (h, r2, wc) =
                        particle_observation(self.model, &ac, px[i], py[i], pzi[i], pws[i]);
                    hpred[i] = h;
                    r2v[i] = r2;
                    wcv[i] = wc;
                }
            }
            prior_pred = regularize::sum(hpred) / n as f64;
            match self.noise_scale {
                NoiseScale::Measurement => {
                    let inv = 1.0 / sigma_z;
                    for i in 0..n {
                        let nu = (z - hpred[i]) * inv;
                        a[i] = -0.5 * nu * nu;
                    }
                }
                NoiseScale::Prediction => {
                    let inv_sigma = &mut self.inv_sigma[..n];
                    for i in 0..n {
                        let sigma = (k1 * hpred[i].abs() + k2) * inflation;
                        let s = 1.0 / sigma;
                        let nu = (z - hpred[i]) * s;
                        a[i] = -0.5 * nu * nu;
                        inv_sigma[i] = s;
                    }
                }
            }
        }
        let normalised = match self.noise_scale {
            // The common factor 1/σ(z) is left out of the weights and taken back below.
            NoiseScale::Measurement => {
                resample::normalise_exp(&self.a, &mut self.w).map(|ls| ls - sigma_z.ln())
            }
            NoiseScale::Prediction => resample::normalise(&self.a, &self.inv_sigma, &mut self.w),
        };
        let log_sum = match normalised {
            Some(ls) => ls,
            None => {
                // No finite likelihood: start again around the aircraft.
                self.weight_recoveries += 1;
                self.regenerate_all(ac.x_m, ac.y_m);
                self.initialised = true;
                f64::NEG_INFINITY
            }
        };
        // Mean likelihood, scaled by σ(z)·√(2π) (the same factor for every particle,
        // so the weights are unchanged): the density's own 1/σ would make the mean
        // likelihood fall ~17× whenever the aircraft enters the thermal (σ grows with
        // |h| through K1), which the adaptive filters would mistake for a lost
        // thermal. Scaled, it measures the fit alone (1 for a perfect prediction).
        let log_w_avg = log_sum - (n as f64).ln() + sigma_z.ln();
        if log_w_avg.is_finite() {
            if self.seq == 0 || !self.log_w_slow.is_finite() {
                self.log_w_slow = log_w_avg;
                self.log_w_fast = log_w_avg;
            } else {
                self.log_w_slow = log_mix(self.log_w_slow, log_w_avg, rate(self.alpha_slow));
                self.log_w_fast = log_mix(self.log_w_fast, log_w_avg, rate(self.alpha_fast));
            }
        }

        // Estimate from the weighted set (one pass).
        let mo =
            regularize::weighted_moments(self.p.cols(), [&self.r2, &self.wc, &self.hpred], &self.w);
        let (mean, cov) = (mo.mean, mo.cov);
        let [r2_mean, wc_mean, pred] = mo.extra_mean;
        let ess = if mo.sum_w2 > 0.0 {
            1.0 / mo.sum_w2
        } else {
            0.0
        };
        let sigma_prior = match self.noise_scale {
            NoiseScale::Measurement => sigma_base,
            NoiseScale::Prediction => k1 * prior_pred.abs() + k2,
        };
        let nu_prior = (z - prior_pred) / sigma_prior;
        let nis = finite_or(nu_prior * nu_prior, 1.0e6);
        self.nis_avg = if self.seq == 0 {
            nis
        } else {
            self.nis_avg + rate(TRUST_NIS_ALPHA) * (nis - self.nis_avg)
        };
        let ratio = (self.log_w_fast - self.log_w_slow).exp();
        let spread = (cov[(0, 0)] + cov[(1, 1)]).max(0.0).sqrt();
        let c_spread = {
            let x = spread / (TRUST_SPREAD_SCALE * r2_mean.max(1.0));
            1.0 / (1.0 + x * x)
        };
        let c_fit = (-self.nis_avg / TRUST_FIT_SCALE).exp();
        let c_health = finite_or(ratio, 0.0).min(1.0);
        let trust = finite_or(c_spread * c_fit * c_health, 0.0).clamp(0.0, 1.0);

        // Resample into the back buffer, then swap: `q` keeps the weighted set. The
        // regularized kinds move each copy by their jitter in the same pass.
        let u0: f64 = self.rng.random();
        resample::low_variance(&self.w, u0, &mut self.idx);
        if self.kind.is_regularized() {
            let (d, fallback) = regularize::covariance_factor(&cov);
            if fallback {
                self.covariance_fallbacks += 1;
            }
            let h = self.regularization_gain * regularize::h_opt(n);
            // The next interval's zi, w* walk rides on this jitter (one update period
            // ahead; `propagate` adds what a longer interval needs): exact in law, the
            // walk and the jitter being independent Gaussians added to the same
            // resampled particles before the next weighing.
            let q = [
                0.0,
                0.0,
                self.uv_var,
                self.uv_var,
                self.zi_sigma_m * self.zi_sigma_m,
                self.wstar_sigma_mps * self.wstar_sigma_mps,
            ];
            let l = regularize::fused_factor(h, &d, q);
            self.resample_regularized(&l);
            self.walk_ahead_s = self.period_ns as f64 * 1e-9;
            if let Some(t) = self.prior_test {
                self.test_jitter(&t);
            }
        } else {
            // Every column cut to n, so the index checks below are provably in range
            // and compile away.
            let [px, py, pu, pv, pz, pw] = self.p.cols().map(|c| &c[..n]);
            let [qx, qy, qu, qv, qz, qw] = self.q.cols_mut().map(|c| &mut c[..n]);
            for (m, &j) in self.idx[..n].iter().enumerate() {
                // `low_variance` returns indices < n.
                let j = (j as usize).min(n - 1);
                qx[m] = px[j];
                qy[m] = py[j];
                qu[m] = pu[j];
                qv[m] = pv[j];
                qz[m] = pz[j];
                qw[m] = pw[j];
            }
        }
        std::mem::swap(&mut self.p, &mut self.q);
        self.weighted_cloud = true;

        if self.kind.is_adaptive() {
            let p_inject = (1.0 - ratio).max(0.0);
            if p_inject > 0.0 && p_inject.is_finite() {
                injected += self.inject(p_inject, ac.x_m, ac.y_m);
            }
        }

        let mut state_mean = [0.0; 6];
        let mut state_cov = [[0.0; 6]; 6];
        for r in 0..NX {
            state_mean[r] = finite_or(mean[r], 0.0);
            for c in 0..NX {
                state_cov[r][c] = finite_or(cov[(r, c)], 0.0);
            }
        }
        let wc_mps = finite_or(wc_mean, 0.0);
        let est = ThermalEstimate {
            header: Header {
                sim_time_ns: header.sim_time_ns,
                tick: header.tick,
                seq: self.seq,
            },
            estimator: self.kind.code(),
            particle_count: n as u32,
            state_mean,
            state_cov,
            r2_m: finite_or(r2_mean, 0.0),
            wc_mps,
            strength_w: self.mass_kg * G_MPS2 * wc_mps,
            strength_mps: wc_mps,
            predicted_energy_rate_w: finite_or(pred, 0.0),
            measured_energy_rate_w: z,
            effective_sample_size: finite_or(ess, 0.0),
            injected_fraction: injected as f64 / n as f64,
            trust,
            locked: trust >= self.lock_trust,
            update_time_us: 0.0,
            measurements_used: b.count,
            rejected_measurements: self.rejected,
            weight_recoveries: self.weight_recoveries,
            covariance_fallbacks: self.covariance_fallbacks,
        };
        self.seq += 1;
        est
    }

    /// Replaces each particle by a newly generated one with probability `p`
    /// (independently), returns how many. The gaps between replaced particles are
    /// drawn from their geometric law (`⌊ln u / ln(1 − p)⌋`), which is the same
    /// Bernoulli process as one uniform per particle but costs `N p + 1` draws.
    fn inject(&mut self, p: f64, ax: f64, ay: f64) -> usize {
        let n = self.n;
        if p >= 1.0 {
            for i in 0..n {
                self.renew(i, ax, ay);
            }
            return n;
        }
        let ln_q = (-p).ln_1p();
        let mut i = 0usize;
        let mut count = 0usize;
        loop {
            // u in (0, 1]: ln u is finite and ≤ 0.
            let u = 1.0 - self.rng.random::<f64>();
            let gap = (u.ln() / ln_q).floor();
            if gap.is_nan() || gap >= (n - i) as f64 {
                break;
            }
            i += gap as usize;
            self.renew(i, ax, ay);
            count += 1;
            i += 1;
            if i >= n {
                break;
            }
        }
        count
    }

    /// The prior test on each copy's `zi`, `w*` jitter (`q` holds the jittered copies,
    /// `p` their parents, `idx` who is whose): a rejected move takes the parent's
    /// `zi`, `w*` back. Two passes: every copy's log prior ratio by the branch-free
    /// series (into `a` and `inv_sigma`, free once the moments are taken), then the
    /// draws, with the exact ratio where a step was too large for the series.
    fn test_jitter(&mut self, t: &PriorTest) {
        let n = self.n;
        let (pz, pw) = (&self.p.zi[..n], &self.p.ws[..n]);
        let (qz, qw) = (&mut self.q.zi[..n], &mut self.q.ws[..n]);
        let (lr, tmax) = (&mut self.a[..n], &mut self.inv_sigma[..n]);
        let idx = &self.idx[..n];
        for m in 0..n {
            let j = (idx[m] as usize).min(n - 1);
            (lr[m], tmax[m]) = t.log_ratio_series(qz[m], pz[j], qw[m], pw[j]);
        }
        for m in 0..n {
            let j = (idx[m] as usize).min(n - 1);
            let l = if tmax[m] <= SERIES_T_MAX {
                lr[m]
            } else {
                t.log_ratio(qz[m], pz[j], qw[m], pw[j])
            };
            if !keep_log_ratio(l, || self.rng.random()) {
                (qz[m], qw[m]) = (pz[j], pw[j]);
            }
        }
    }

    /// The resampled set (`idx`, from `p`) moved by `L ε` (`L` lower triangular,
    /// `ε ~ N(0, I)`), with the drift cap and the floors of `zi`, `w*`, into `q`.
    fn resample_regularized(&mut self, l: &Matrix6<f64>) {
        let n = self.n;
        let eps = &mut self.eps[..NX * n];
        self.gauss.fill(eps);
        let mut lt = [[0.0; NX]; NX];
        for (r, row) in lt.iter_mut().enumerate() {
            for (c, e) in row.iter_mut().enumerate().take(r + 1) {
                *e = l[(r, c)];
            }
        }
        let eps: [&[f64]; NX] = std::array::from_fn(|c| &eps[c * n..(c + 1) * n]);
        regularize::resample_jitter(
            &lt,
            eps,
            &self.idx[..n],
            self.p.cols().map(|c| &c[..n]),
            self.q.cols_mut(),
            regularize::JitterLimits {
                max_speed_mps: self.max_drift_mps,
                zi_floor_m: ZI_FLOOR_M,
                wstar_floor_mps: WSTAR_FLOOR_MPS,
            },
        );
    }

    /// The particle cloud, decimated to at most `max` particles (every ⌈N/max⌉-th),
    /// weights renormalised over the kept ones. After an update it is that update's
    /// weighted set (before resampling, the set the estimate was computed from);
    /// before the first update, the prior cloud with equal weights (empty before the
    /// first measurement). Clears `out` first; allocates only if `out` is too small.
    pub fn cloud(&self, max: usize, out: &mut Vec<Particle>) {
        out.clear();
        if max == 0 || !self.initialised {
            return;
        }
        let stride = self.n.div_ceil(max);
        let (set, uniform) = if self.weighted_cloud {
            (&self.q, false)
        } else {
            (&self.p, true)
        };
        let mut total = 0.0;
        for i in (0..self.n).step_by(stride) {
            let weight = if uniform { 1.0 } else { self.w[i] };
            total += weight;
            out.push(Particle {
                x_m: set.x[i],
                y_m: set.y[i],
                u_mps: set.u[i],
                v_mps: set.v[i],
                zi_m: set.zi[i],
                wstar_mps: set.ws[i],
                weight,
            });
        }
        let inv = if total > 0.0 {
            1.0 / total
        } else {
            1.0 / out.len() as f64
        };
        for p in out.iter_mut() {
            p.weight = if total > 0.0 { p.weight * inv } else { inv };
        }
    }
}

impl updraft_interfaces::ThermalEstimator for ThermalFilter {
    fn handle(&mut self, energy: &EnergyRate, nav: &NavState) -> Option<ThermalEstimate> {
        ThermalFilter::handle(self, energy, nav)
    }
    fn rejected_measurements(&self) -> u64 {
        ThermalFilter::rejected_measurements(self)
    }
    fn particle_count(&self) -> usize {
        ThermalFilter::particle_count(self)
    }
    fn cloud(&self, max: usize, out: &mut Vec<Particle>) {
        ThermalFilter::cloud(self, max, out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every particle out of the domain is found and renewed, wherever it lies (in a
    /// group of the scan or in the tail after the last whole group), and only those.
    #[test]
    fn the_domain_scan_renews_exactly_the_particles_outside() {
        let config = FilterConfig {
            kind: EstimatorKind::Rapf,
            particles: 605,
            ..FilterConfig::default()
        };
        let mut f = ThermalFilter::new(&config, 2.5, 7);
        f.regenerate_all(0.0, 0.0);
        assert_eq!(f.regenerate_out_of_domain(0.0, 0.0), 0);
        const FAR: f64 = DOMAIN_RANGE_M + 1.0;
        type Spoil = fn(&mut Soa, usize);
        let bad: [(usize, Spoil); 8] = [
            (0, |p, i| p.x[i] = FAR),
            (7, |p, i| p.y[i] = -FAR),
            (8, |p, i| p.u[i] = f64::INFINITY),
            (9, |p, i| p.v[i] = f64::NAN),
            (300, |p, i| p.zi[i] = ZI_CEILING_M * 1.01),
            (301, |p, i| p.ws[i] = f64::NAN),
            (600, |p, i| p.x[i] = f64::NAN),
            (604, |p, i| p.ws[i] = WSTAR_CEILING_MPS + 1.0),
        ];
        let before = f.p.x.clone();
        for (i, spoil) in &bad {
            spoil(&mut f.p, *i);
        }
        assert_eq!(f.regenerate_out_of_domain(0.0, 0.0), bad.len());
        assert_eq!(f.first_out_of_domain(0, 0.0, 0.0), None);
        let renewed: Vec<usize> = (0..f.n).filter(|&i| f.p.x[i] != before[i]).collect();
        // A renewed particle's centre is new (the spoiled `x` ones certainly are).
        assert!(
            renewed.iter().all(|i| bad.iter().any(|(b, _)| b == i)),
            "{renewed:?}"
        );
        assert!(renewed.contains(&0) && renewed.contains(&600));
    }
}
