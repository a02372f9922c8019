//! The thermal field truth process: what the simulator's aircraft flies through.
//!
//! A [`ThermalField`] holds thermals ([`ThermalState`]: centre, drift velocity, own
//! `zi` and `w*`, radius and strength gains) and an optional regional sink. Each
//! [`ThermalField::step`] moves the thermals and perturbs them with the noise processes
//! of the paper's simulation ([`FieldNoise`]); [`ThermalField::updraft_at`] gives the
//! vertical air speed and its gradient at a point.
//!
//! # Several thermals (MODEL.md step 11, **choice**)
//!
//! The reference evaluates only the nearest thermal, which makes `w` jump on the
//! bisector between two thermals. Here instead
//!
//! ```text
//! w = Σᵢ upᵢ + we · Πᵢ sink_weightᵢ
//! ```
//!
//! with each thermal's own updraft `upᵢ` (bell and ring: `w2` of the reference, zero
//! beyond about `1.14 r2` for the bell and `2 r2` for the ring) and its sink weight
//! (`1 - w2/wc` outside its core, 0 inside, 1 far away), and **one** environmental sink
//! `we` computed once from the mean thermal's sink terms
//! ([`crate::updraft::environmental_sink_mps`] with the means of
//! [`crate::updraft::UpdraftParts::sink_source_m3ps`] and `sink_area_m2` over the
//! field's thermals, and `N` = `sink.n_thermals`, the number of thermals in the
//! region, which may exceed the number simulated). This is continuous across bisectors,
//! and with one thermal it is bit-for-bit [`crate::updraft::evaluate`] with the same
//! sink (tested). Overlapping thermals add.
//!
//! # Determinism
//!
//! [`ThermalField::step`] draws a fixed sequence of random numbers per thermal per step
//! (six: drift magnitude and direction, `zi`, `w*`, strength gain, radius gain), in
//! thermal order, whatever the noise levels; the same seed gives the same trajectory.

use std::f64::consts::PI;

use rand::{Rng, RngExt};
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};
use updraft_interfaces::{ThermalConfig, ThermalTruth};

use crate::updraft::{
    self, GRADIENT_STEP_HORIZONTAL_M, GRADIENT_STEP_VERTICAL_M, MAX_DRIFT_SPEED_MPS, RegionSink,
    ThermalGains, UpdraftModel, UpdraftParts, UpdraftSample,
};

/// One thermal's true state: the scenario's [`ThermalConfig`] as it evolves (built
/// from it by `From`), sent as a [`ThermalTruth`] ([`ThermalState::truth`]).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ThermalState {
    /// Centre, north (m).
    pub x_m: f64,
    /// Centre, east (m).
    pub y_m: f64,
    /// Drift velocity, north (m/s).
    pub u_mps: f64,
    /// Drift velocity, east (m/s).
    pub v_mps: f64,
    /// Mixing-layer thickness `zi` (m).
    pub zi_m: f64,
    /// Convective velocity scale `w*` (m/s).
    pub wstar_mps: f64,
    /// Radius gain (1 = average thermal).
    pub radius_gain: f64,
    /// Strength gain (1 = average thermal).
    pub strength_gain: f64,
    /// When the thermal appears, s of sim time (it does not move before). 0 with
    /// [`ThermalState::new`].
    #[serde(default)]
    pub appear_s: f64,
    /// Its lifetime from `appear_s`, s; 0 = for ever.
    #[serde(default)]
    pub lifetime_s: f64,
    /// Its life cycle's factor on the strength now, 0..1 ([`life_factor`]; 1 for a
    /// thermal without a lifetime, from its start).
    #[serde(default = "one")]
    pub life: f64,
}

fn one() -> f64 {
    1.0
}

/// Longest rise (and decay) of a thermal's life cycle, s.
pub const LIFE_RAMP_MAX_S: f64 = 120.0;

/// A thermal's strength factor at `age_s` after it appeared, of a lifetime
/// `lifetime_s` (0 = for ever): 0 before it appears and after it dies, rising as
/// `sin²` over the first quarter of its life (at most [`LIFE_RAMP_MAX_S`]) and decaying
/// the same way over the last, 1 between.
pub fn life_factor(age_s: f64, lifetime_s: f64) -> f64 {
    if age_s < 0.0 {
        return 0.0;
    }
    if lifetime_s <= 0.0 {
        return 1.0;
    }
    if age_s >= lifetime_s {
        return 0.0;
    }
    let ramp = (lifetime_s / 4.0).min(LIFE_RAMP_MAX_S);
    let edge = age_s.min(lifetime_s - age_s);
    if edge >= ramp {
        1.0
    } else {
        (0.5 * PI * edge / ramp).sin().powi(2)
    }
}

impl ThermalState {
    /// A thermal at rest at `(x_m, y_m)` with unit gains.
    pub fn new(x_m: f64, y_m: f64, zi_m: f64, wstar_mps: f64) -> Self {
        ThermalState {
            x_m,
            y_m,
            u_mps: 0.0,
            v_mps: 0.0,
            zi_m,
            wstar_mps,
            radius_gain: 1.0,
            strength_gain: 1.0,
            appear_s: 0.0,
            lifetime_s: 0.0,
            life: 1.0,
        }
    }

    /// The thermal's gains.
    pub fn gains(&self) -> ThermalGains {
        ThermalGains {
            radius_gain: self.radius_gain,
            strength_gain: self.strength_gain * self.life,
        }
    }

    /// Whether the thermal exists now (appeared and not yet dissipated).
    pub fn alive(&self) -> bool {
        self.life > 0.0
    }

    /// Drift speed (m/s).
    pub fn drift_speed_mps(&self) -> f64 {
        self.u_mps.hypot(self.v_mps)
    }

    /// This thermal as the truth message carries it, with its outer radius `r2_m` (m)
    /// and centre updraft `wc_mps` (m/s) at the aircraft's height.
    pub fn truth(&self, r2_m: f64, wc_mps: f64) -> ThermalTruth {
        ThermalTruth {
            x_m: self.x_m,
            y_m: self.y_m,
            u_mps: self.u_mps,
            v_mps: self.v_mps,
            zi_m: self.zi_m,
            wstar_mps: self.wstar_mps,
            strength_gain: self.strength_gain * self.life,
            radius_gain: self.radius_gain,
            r2_m,
            wc_mps,
        }
    }
}

/// A scenario's thermal (its initial state) as the field's thermal: the same eight
/// fields.
impl From<&ThermalConfig> for ThermalState {
    fn from(t: &ThermalConfig) -> Self {
        ThermalState {
            x_m: t.x_m,
            y_m: t.y_m,
            u_mps: t.u_mps,
            v_mps: t.v_mps,
            zi_m: t.zi_m,
            wstar_mps: t.wstar_mps,
            radius_gain: t.radius_gain,
            strength_gain: t.strength_gain,
            appear_s: t.appear_s,
            lifetime_s: t.lifetime_s,
            life: life_factor(-t.appear_s, t.lifetime_s),
        }
    }
}

/// Noise of the thermal field's truth process (the paper's simulation: drift direction
/// and speed noise, random walks of `zi` and `w*`, and a scalar Gauss–Markov gain on
/// the updraft). The default values are this project's judgement (the paper gives
/// none): over a 10 min run the drift changes by about 1.2 m/s, `zi` by about 25 m,
/// `w*` by about 0.12 m/s, and the strength gain wanders ±0.1 around 1 with a 60 s
/// correlation time.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct FieldNoise {
    /// Drift velocity change per step: a vector of magnitude
    /// `N(0, σ² Δt)` (σ in m/s per √s) in a uniformly random direction.
    pub drift_sigma_mps_per_sqrt_s: f64,
    /// Drift speed cap (m/s); the velocity is scaled back onto it.
    pub max_drift_speed_mps: f64,
    /// Random walk of `zi`: `zi += N(0, σ² Δt)` (σ in m per √s).
    pub zi_walk_sigma_m_per_sqrt_s: f64,
    /// `zi` is kept above this (m), by reflection.
    pub zi_min_m: f64,
    /// Random walk of `w*`: `w* += N(0, σ² Δt)` (σ in m/s per √s).
    pub wstar_walk_sigma_mps_per_sqrt_s: f64,
    /// `w*` is kept above this (m/s), by reflection.
    pub wstar_min_mps: f64,
    /// Correlation time of the Gauss–Markov gains (s). `≤ 0` makes them white.
    pub gain_tau_s: f64,
    /// Stationary standard deviation of the strength gain around 1.
    pub gain_sigma: f64,
    /// Stationary standard deviation of the radius gain around 1 (the paper perturbs
    /// only the strength: default 0).
    pub radius_gain_sigma: f64,
}

impl FieldNoise {
    /// No noise: thermals drift at constant velocity and keep their parameters.
    pub const NONE: FieldNoise = FieldNoise {
        drift_sigma_mps_per_sqrt_s: 0.0,
        max_drift_speed_mps: MAX_DRIFT_SPEED_MPS,
        zi_walk_sigma_m_per_sqrt_s: 0.0,
        zi_min_m: 100.0,
        wstar_walk_sigma_mps_per_sqrt_s: 0.0,
        wstar_min_mps: 0.1,
        gain_tau_s: 60.0,
        gain_sigma: 0.0,
        radius_gain_sigma: 0.0,
    };
}

impl Default for FieldNoise {
    fn default() -> Self {
        FieldNoise {
            drift_sigma_mps_per_sqrt_s: 0.05,
            zi_walk_sigma_m_per_sqrt_s: 1.0,
            wstar_walk_sigma_mps_per_sqrt_s: 0.005,
            gain_sigma: 0.1,
            ..FieldNoise::NONE
        }
    }
}

/// The field's vertical air speed at a point.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct FieldSample {
    /// Vertical air speed of the whole field, positive up (m/s).
    pub w_mps: f64,
    /// Index of the nearest thermal (`usize::MAX` in an empty field).
    pub nearest: usize,
    /// The nearest thermal evaluated alone with the field's model and sink (its `w_mps`
    /// equals the field's when the field has one thermal). Zeros (shape row 1) in an
    /// empty field.
    pub sample: UpdraftSample,
    /// `[dw/dx, dw/dy, dw/dh]` of the field (1/s): central differences in x, y and h
    /// with the steps of [`crate::updraft::updraft_gradient`].
    pub gradient: [f64; 3],
}

/// The thermal field truth process.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ThermalField {
    /// The thermals.
    pub thermals: Vec<ThermalState>,
    /// Their noise processes.
    pub noise: FieldNoise,
    /// Updraft model of every thermal.
    pub model: UpdraftModel,
    /// Regional sink (`n_thermals` = thermals in the region, usually
    /// `thermals.len()`), or none.
    pub sink: Option<RegionSink>,
    /// Sim time the field has been stepped to, s.
    #[serde(default)]
    pub time_s: f64,
}

/// Reflect `x` above `lo` (keeps a random walk above a floor without piling up on it).
fn reflect_above(x: f64, lo: f64) -> f64 {
    if x < lo { (2.0 * lo - x).max(lo) } else { x }
}

impl ThermalField {
    /// A field with the default noise.
    pub fn new(thermals: Vec<ThermalState>, model: UpdraftModel, sink: Option<RegionSink>) -> Self {
        ThermalField {
            thermals,
            noise: FieldNoise::default(),
            model,
            sink,
            time_s: 0.0,
        }
    }

    /// Advance the field by `dt_s` (does nothing, and draws nothing, for `dt_s ≤ 0` or
    /// non-finite). Per thermal: the centre moves with the current drift velocity
    /// (`x += u Δt`), then the drift velocity gets a random change (see
    /// [`FieldNoise`]) and is capped; `zi` and `w*` take a random-walk step, reflected
    /// above their floors; the gains take an exact Gauss–Markov step
    /// `g = 1 + a (g - 1) + σ √(1 - a²) n`, `a = exp(-Δt/τ)`, floored at 0.
    pub fn step<R: Rng + ?Sized>(&mut self, dt_s: f64, rng: &mut R) {
        if !(dt_s > 0.0 && dt_s.is_finite()) {
            return;
        }
        let n = self.noise;
        let sqrt_dt = dt_s.sqrt();
        let (a, b) = if n.gain_tau_s > 0.0 {
            let a = (-dt_s / n.gain_tau_s).exp();
            (a, (1.0 - a * a).max(0.0).sqrt())
        } else {
            (0.0, 1.0)
        };
        for t in &mut self.thermals {
            let n_drift: f64 = StandardNormal.sample(rng);
            let theta = 2.0 * PI * rng.random::<f64>();
            let n_zi: f64 = StandardNormal.sample(rng);
            let n_wstar: f64 = StandardNormal.sample(rng);
            let n_gain: f64 = StandardNormal.sample(rng);
            let n_rgain: f64 = StandardNormal.sample(rng);

            if self.time_s >= t.appear_s {
                t.x_m += t.u_mps * dt_s;
                t.y_m += t.v_mps * dt_s;
            }
            let dv = n.drift_sigma_mps_per_sqrt_s * sqrt_dt * n_drift;
            t.u_mps += dv * theta.cos();
            t.v_mps += dv * theta.sin();
            let speed = t.drift_speed_mps();
            let cap = n.max_drift_speed_mps.max(0.0);
            if speed > cap {
                let k = cap / speed;
                t.u_mps *= k;
                t.v_mps *= k;
            }
            t.zi_m = reflect_above(
                t.zi_m + n.zi_walk_sigma_m_per_sqrt_s * sqrt_dt * n_zi,
                n.zi_min_m,
            );
            t.wstar_mps = reflect_above(
                t.wstar_mps + n.wstar_walk_sigma_mps_per_sqrt_s * sqrt_dt * n_wstar,
                n.wstar_min_mps,
            );
            t.strength_gain =
                (1.0 + a * (t.strength_gain - 1.0) + n.gain_sigma * b * n_gain).max(0.0);
            t.radius_gain =
                (1.0 + a * (t.radius_gain - 1.0) + n.radius_gain_sigma * b * n_rgain).max(0.0);
        }
        self.time_s += dt_s;
        for t in &mut self.thermals {
            t.life = life_factor(self.time_s - t.appear_s, t.lifetime_s);
        }
    }

    /// Vertical air speed (m/s, up) of the field at `(x_m, y_m)` and height `h_m`, and
    /// the index of the nearest thermal (`usize::MAX` if none).
    pub fn w_and_nearest(&self, x_m: f64, y_m: f64, h_m: f64) -> (f64, usize) {
        let (w, nearest, _) = self.w_nearest_parts(x_m, y_m, h_m, |_, _| {});
        (w, nearest)
    }

    /// The field's `w` and nearest thermal, with the nearest thermal's own parts, and
    /// `each(i, parts)` called with every thermal's parts at this point (in order).
    #[inline]
    fn w_nearest_parts(
        &self,
        x_m: f64,
        y_m: f64,
        h_m: f64,
        mut each: impl FnMut(usize, &UpdraftParts),
    ) -> (f64, usize, Option<UpdraftParts>) {
        let mut up = 0.0;
        let mut weight = 1.0;
        let mut source = 0.0;
        let mut area = 0.0;
        let mut nearest = usize::MAX;
        let mut nearest_r = f64::INFINITY;
        let mut nearest_parts = None;
        for (i, t) in self.thermals.iter().enumerate() {
            let r = (x_m - t.x_m).hypot(y_m - t.y_m);
            let p = updraft::updraft_parts(self.model, r, h_m, t.zi_m, t.wstar_mps, t.gains());
            if r < nearest_r || nearest == usize::MAX {
                nearest = i;
                nearest_r = r;
                nearest_parts = Some(p);
            }
            each(i, &p);
            up += p.up_mps;
            weight *= p.sink_weight;
            source += p.sink_source_m3ps;
            area += p.sink_area_m2;
        }
        if self.thermals.is_empty() {
            return (0.0, nearest, None);
        }
        let count = self.thermals.len() as f64;
        let we =
            updraft::environmental_sink_mps(self.model, self.sink, source / count, area / count);
        let w = up + we * weight;
        (if w.is_finite() { w } else { 0.0 }, nearest, nearest_parts)
    }

    /// Vertical air speed (m/s, up) of the field at a point.
    pub fn w_mps(&self, x_m: f64, y_m: f64, h_m: f64) -> f64 {
        self.w_and_nearest(x_m, y_m, h_m).0
    }

    /// Vertical air speed, nearest thermal, its own sample, and the gradient of the
    /// field at `(x_m, y_m)`, height `h_m`.
    pub fn updraft_at(&self, x_m: f64, y_m: f64, h_m: f64) -> FieldSample {
        self.updraft_at_each(x_m, y_m, h_m, |_, _| {})
    }

    /// [`Self::updraft_at`], also calling `each(i, parts)` with every thermal's
    /// [`UpdraftParts`] at this point, in thermal order (their `r2_m`, `r1_m`,
    /// `wc_mps` and `shape_row` depend on the height only: they are what
    /// [`crate::updraft::evaluate`] gives at any `r` for this thermal and height).
    /// Saves a caller that needs them per thermal one evaluation each.
    pub fn updraft_at_each(
        &self,
        x_m: f64,
        y_m: f64,
        h_m: f64,
        each: impl FnMut(usize, &UpdraftParts),
    ) -> FieldSample {
        let (w_mps, nearest, parts) = self.w_nearest_parts(x_m, y_m, h_m, each);
        // The nearest thermal's sample from the parts already computed: the same
        // arithmetic as `updraft::evaluate` (its parts, then `we` from its own sink
        // terms), so bit-for-bit the same, one evaluation fewer.
        let sample = match parts {
            Some(p) => {
                let we_mps = updraft::environmental_sink_mps(
                    self.model,
                    self.sink,
                    p.sink_source_m3ps,
                    p.sink_area_m2,
                );
                UpdraftSample {
                    w_mps: p.up_mps + we_mps * p.sink_weight,
                    r2_m: p.r2_m,
                    r1_m: p.r1_m,
                    wc_mps: p.wc_mps,
                    we_mps,
                    shape_row: p.shape_row,
                }
            }
            None => UpdraftSample {
                w_mps: 0.0,
                r2_m: 0.0,
                r1_m: 0.0,
                wc_mps: 0.0,
                we_mps: 0.0,
                shape_row: 1,
            },
        };
        let d = GRADIENT_STEP_HORIZONTAL_M;
        let dh = GRADIENT_STEP_VERTICAL_M;
        let gradient = [
            (self.w_mps(x_m + d, y_m, h_m) - self.w_mps(x_m - d, y_m, h_m)) / (2.0 * d),
            (self.w_mps(x_m, y_m + d, h_m) - self.w_mps(x_m, y_m - d, h_m)) / (2.0 * d),
            (self.w_mps(x_m, y_m, h_m + dh) - self.w_mps(x_m, y_m, h_m - dh)) / (2.0 * dh),
        ]
        .map(|g| if g.is_finite() { g } else { 0.0 });
        FieldSample {
            w_mps,
            nearest,
            sample,
            gradient,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_pcg::Pcg64;

    #[test]
    fn a_thermal_appears_rises_lives_decays_and_dissipates() {
        assert_eq!(life_factor(-1.0, 600.0), 0.0);
        assert_eq!(life_factor(5.0, 0.0), 1.0);
        // 600 s: rises over 120 s (a quarter would be 150), sin² halfway at 60 s.
        assert!((life_factor(60.0, 600.0) - 0.5).abs() < 1e-12);
        assert_eq!(life_factor(300.0, 600.0), 1.0);
        assert!((life_factor(540.0, 600.0) - 0.5).abs() < 1e-12);
        assert_eq!(life_factor(600.0, 600.0), 0.0);
        // 200 s: the ramp is a quarter, 50 s.
        assert!((life_factor(25.0, 200.0) - 0.5).abs() < 1e-12);
        let c = ThermalConfig {
            appear_s: 100.0,
            lifetime_s: 400.0,
            ..ThermalConfig::default()
        };
        let mut field = ThermalField::new(
            vec![ThermalState::from(&c)],
            UpdraftModel::AllenReference,
            None,
        );
        field.noise = FieldNoise::NONE;
        let mut rng = Pcg64::seed_from_u64(1);
        let w = |f: &ThermalField| f.w_mps(f.thermals[0].x_m, f.thermals[0].y_m, 300.0);
        assert_eq!(w(&field), 0.0);
        let mut series = vec![];
        for _ in 0..600 {
            field.step(1.0, &mut rng);
            series.push((field.thermals[0].x_m, w(&field)));
        }
        // Still and without lift before it appears; moving and lifting while alive.
        assert_eq!(series[98], (0.0, 0.0));
        assert!(series[300].1 > 2.0 && series[300].0 > 100.0);
        assert_eq!(series[550].1, 0.0);
    }

    #[test]
    fn config_state_and_truth_carry_the_same_thermal() {
        let c = ThermalConfig {
            x_m: 1.0,
            y_m: 2.0,
            u_mps: 3.0,
            v_mps: 4.0,
            zi_m: 5.0,
            wstar_mps: 6.0,
            radius_gain: 7.0,
            strength_gain: 8.0,
            ..ThermalConfig::default()
        };
        let s = ThermalState::from(&c);
        let t = s.truth(9.0, 10.0);
        assert_eq!(
            [t.x_m, t.y_m, t.u_mps, t.v_mps, t.zi_m, t.wstar_mps],
            [c.x_m, c.y_m, c.u_mps, c.v_mps, c.zi_m, c.wstar_mps]
        );
        assert_eq!([t.radius_gain, t.strength_gain], [7.0, 8.0]);
        assert_eq!([t.r2_m, t.wc_mps], [9.0, 10.0]);
        assert_eq!(s.gains().radius_gain, c.radius_gain);
        assert_eq!(s.gains().strength_gain, c.strength_gain);
    }

    fn two_thermals(model: UpdraftModel, sink: Option<RegionSink>) -> ThermalField {
        ThermalField::new(
            vec![
                ThermalState::new(0.0, 0.0, 1401.0, 2.56),
                ThermalState::new(200.0, 50.0, 1300.0, 2.2),
            ],
            model,
            sink,
        )
    }

    #[test]
    fn one_thermal_is_the_single_model() {
        let sink = Some(RegionSink::new(1.0, 1.0e6).unwrap());
        for model in UpdraftModel::ALL {
            for s in [None, sink] {
                let mut t = ThermalState::new(30.0, -20.0, 1401.0, 2.56);
                t.radius_gain = 1.2;
                t.strength_gain = 0.9;
                let field = ThermalField::new(vec![t], model, s);
                for i in 0..400 {
                    let x = 30.0 + (i as f64) * 0.77 - 150.0;
                    let y = -20.0 + (i as f64 * 0.37).sin() * 60.0;
                    for h in [-5.0, 0.0, 100.0, 600.0, 800.0, 1200.0, 1300.0, 1500.0] {
                        let r = (x - 30.0f64).hypot(y + 20.0);
                        let single = updraft::evaluate(model, r, h, 1401.0, 2.56, t.gains(), s);
                        let f = field.updraft_at(x, y, h);
                        assert_eq!(f.w_mps, single.w_mps, "{model} x {x} y {y} h {h}");
                        assert_eq!(f.sample, single);
                        assert_eq!(f.nearest, 0);
                    }
                }
            }
        }
    }

    #[test]
    fn sum_is_continuous_across_the_bisector() {
        // Without sink the reference w is continuous in r; the field's sum stays
        // continuous where the nearest-thermal rule jumps.
        let mut field = two_thermals(UpdraftModel::AllenReference, None);
        field.thermals[1] = ThermalState::new(150.0, 0.0, 1300.0, 2.0);
        let h = 800.0; // ring on: both thermals reach the bisector at x = 75 m
        let mut prev = field.w_mps(65.0, 0.0, h);
        let mut max_jump: f64 = 0.0;
        let mut x = 65.0;
        while x < 85.0 {
            x += 0.001;
            let w = field.w_mps(x, 0.0, h);
            max_jump = max_jump.max((w - prev).abs());
            prev = w;
        }
        assert!(max_jump < 1e-3, "max jump {max_jump}");
        // The nearest-thermal rule jumps there, from one thermal's w to the other's.
        let near_a = updraft::allen_reference_w(75.0, h, 1401.0, 2.56);
        let near_b = updraft::allen_reference_w(75.0, h, 1300.0, 2.0);
        assert!((near_a - near_b).abs() > 0.05, "{near_a} {near_b}");
    }

    #[test]
    fn same_seed_same_trajectory() {
        let run = |seed: u64| {
            let mut field = two_thermals(UpdraftModel::AllenReference, None);
            field.thermals[0].u_mps = 2.0;
            let mut rng = Pcg64::seed_from_u64(seed);
            let mut trace = Vec::new();
            for _ in 0..2000 {
                field.step(0.2, &mut rng);
                trace.push(field.thermals.clone());
            }
            trace
        };
        let a = run(7);
        assert_eq!(a, run(7));
        assert_ne!(a, run(8));
        // And the noise does something, within its bounds.
        let last = a.last().unwrap();
        for t in last {
            assert!(t.drift_speed_mps() <= MAX_DRIFT_SPEED_MPS + 1e-12);
            assert!(t.zi_m >= 100.0 && t.wstar_mps >= 0.1 && t.strength_gain >= 0.0);
        }
        assert_ne!(last[0].strength_gain, 1.0);
        assert_ne!(last[1].zi_m, 1300.0);
    }

    #[test]
    fn drift_cap_and_noise_free_motion() {
        let mut field = two_thermals(UpdraftModel::Gaussian, None);
        field.noise = FieldNoise::NONE;
        field.thermals[0].u_mps = 3.0;
        field.thermals[0].v_mps = -4.0;
        field.thermals[1].u_mps = 30.0; // above the cap
        let mut rng = Pcg64::seed_from_u64(1);
        field.step(1.0, &mut rng);
        assert_eq!(field.thermals[0].x_m, 3.0);
        assert_eq!(field.thermals[0].y_m, -4.0);
        assert!((field.thermals[1].drift_speed_mps() - 6.0).abs() < 1e-12);
        assert_eq!(field.thermals[0].zi_m, 1401.0);
        assert_eq!(field.thermals[0].strength_gain, 1.0);
        let before = field.clone();
        field.step(0.0, &mut rng);
        field.step(f64::NAN, &mut rng);
        assert_eq!(field, before);
    }

    #[test]
    fn gauss_markov_gain_statistics() {
        let mut field = ThermalField::new(
            vec![ThermalState::new(0.0, 0.0, 1401.0, 2.56)],
            UpdraftModel::AllenReference,
            None,
        );
        let mut rng = Pcg64::seed_from_u64(3);
        let (mut sum, mut sum2, mut count) = (0.0, 0.0, 0.0);
        for i in 0..200_000 {
            field.step(0.5, &mut rng);
            if i > 1000 {
                let g = field.thermals[0].strength_gain;
                sum += g;
                sum2 += g * g;
                count += 1.0;
            }
        }
        let mean = sum / count;
        let sd = (sum2 / count - mean * mean).sqrt();
        assert!((mean - 1.0).abs() < 0.01, "mean {mean}");
        assert!((sd - 0.1).abs() < 0.01, "sd {sd}");
    }

    #[test]
    fn empty_field() {
        let field = ThermalField::new(vec![], UpdraftModel::AllenReference, None);
        let s = field.updraft_at(0.0, 0.0, 300.0);
        assert_eq!(s.w_mps, 0.0);
        assert_eq!(s.nearest, usize::MAX);
        assert_eq!(s.gradient, [0.0; 3]);
    }

    #[test]
    fn field_gradient_matches_single_gradient() {
        let field = ThermalField::new(
            vec![ThermalState::new(10.0, 20.0, 1401.0, 2.56)],
            UpdraftModel::Gaussian,
            None,
        );
        let f = field.updraft_at(40.0, 60.0, 500.0);
        let g = updraft::updraft_gradient(
            UpdraftModel::Gaussian,
            30.0,
            40.0,
            500.0,
            1401.0,
            2.56,
            ThermalGains::UNIT,
            None,
        );
        for k in 0..3 {
            assert!(
                (f.gradient[k] - g[k]).abs() < 1e-4,
                "{k}: {:?} vs {:?}",
                f.gradient,
                g
            );
        }
        assert!(f.gradient[0] < 0.0 && f.gradient[1] < 0.0);
    }

    #[test]
    fn serde_round_trip() {
        let field = two_thermals(
            UpdraftModel::AllenPrinted,
            Some(RegionSink::new(2.0, 4.0e6).unwrap()),
        );
        let json = serde_json::to_string(&field).unwrap();
        assert!(json.contains("\"allen-printed\""));
        let back: ThermalField = serde_json::from_str(&json).unwrap();
        assert_eq!(back, field);
    }
}
