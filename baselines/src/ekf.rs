//! ArduSoar's soaring EKF (ArduPilot `SoaringController`, after Edwards 2008), from its
//! published description.
//!
//! State `[W, R, x, y]`: centre updraft W (m/s), radius R (m), centre north/east (m).
//! Updraft model: a Gaussian `w = W exp(-d²/R²)`, `d` the horizontal distance from the
//! aircraft to the centre. Measurement: the netto climb rate `Ėa / (m g)`, every
//! measurement (the measurement rate). Process model: identity (A = I), the centre
//! moving with the wind the aircraft infers on board; Q = diag(1e-6, 9e-4, 9e-4, 9e-4),
//! R = 0.45² (m/s)², P0 = diag(0.0049, 400, 400, 400), X0 = [first measurement, 80 m,
//! 5 m ahead of the aircraft]. R is clamped at ≥ 40 m after every update.
//!
//! [`SoaringEkf::ardusoar`] is the same filter wired as ArduPilot's `AP_Soaring` wires
//! it (`SoaringController::init_thermalling`, `update_thermalling`; read in its
//! sources, not copied): the initial strength is the lift trigger's filtered netto
//! ([`updraft_interfaces::ThermalEstimator::on_lift_trigger`], else the first
//! measurement), and the centre's drift step is the wind scaled by the low-passed
//! climb rate over the strength, `wind · Δt · ċ / W` (ArduPilot's `wind_drift`), not
//! the full wind: `ċ` is the aircraft's vertical speed low-passed at a cutoff of
//! `1 / (3 τ)`, τ = 2π r / V the time of one orbit of ArduPilot's loiter radius
//! ([`updraft_interfaces::ardusoar::LOITER_RADIUS_M`]; [`updraft_interfaces::ardusoar::filter_climb`]).
//!
//! Trust (for the campaign's wrong-lock statistics): `1 − σ_pos / R` clamped to
//! [0, 1], σ_pos = √((Pxx + Pyy)/2): the EKF's own belief that the centre lies well
//! inside the thermal. Estimates are emitted at `filter.update_hz`.

use nalgebra::{Matrix4, Vector4};
use updraft_interfaces::{
    EnergyRate, FilterConfig, Header, NavState, ThermalEstimate, estimator_code,
};
use updraft_models::G_MPS2;

use crate::{inputs_finite, wind_estimate_ne};

/// Process noise diagonal.
pub const Q_DIAG: [f64; 4] = [1e-6, 9e-4, 9e-4, 9e-4];
/// Measurement noise variance, (m/s)².
pub const R_MEAS: f64 = 0.2025;
/// Initial covariance diagonal.
pub const P0_DIAG: [f64; 4] = [0.0049, 400.0, 400.0, 400.0];
/// Initial radius, m.
pub const R0_M: f64 = 80.0;
/// Lower clamp on the radius, m.
pub const R_MIN_M: f64 = 40.0;
/// The initial centre sits this far ahead of the aircraft, m.
pub const AHEAD_M: f64 = 5.0;

/// How the centre moves between updates.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Drift {
    /// With the full wind the aircraft infers (this project's `ekf`).
    FullWind,
    /// ArduSoar's: the wind scaled by the low-passed climb rate over the strength.
    ClimbScaled {
        /// Low-passed vertical speed of the aircraft, m/s.
        climb_mps: f64,
    },
}

/// The soaring EKF.
#[derive(Debug, Clone)]
pub struct SoaringEkf {
    drift: Drift,
    /// Initial strength for the next initialisation (ArduSoar: the trigger's reading).
    init_strength: Option<f64>,
    code: u32,
    x: Vector4<f64>,
    p: Matrix4<f64>,
    initialised: bool,
    last_time_ns: u64,
    mass_kg: f64,
    lock_trust: f64,
    output_period_ns: u64,
    next_output_ns: u64,
    seq: u64,
    used_since_output: u32,
    rejected: u64,
}

impl SoaringEkf {
    pub fn new(config: &FilterConfig, mass_kg: f64) -> Self {
        Self {
            drift: Drift::FullWind,
            init_strength: None,
            code: estimator_code::EKF,
            x: Vector4::zeros(),
            p: Matrix4::from_diagonal(&Vector4::from(P0_DIAG)),
            initialised: false,
            last_time_ns: 0,
            mass_kg,
            lock_trust: config.lock_trust,
            output_period_ns: (1e9 / config.update_hz).round() as u64,
            next_output_ns: 0,
            seq: 0,
            used_since_output: 0,
            rejected: 0,
        }
    }

    /// The filter as ArduPilot's soaring controller wires it (see the module docs).
    pub fn ardusoar(config: &FilterConfig, mass_kg: f64) -> Self {
        Self {
            drift: Drift::ClimbScaled { climb_mps: 0.0 },
            code: estimator_code::ARDUSOAR,
            ..Self::new(config, mass_kg)
        }
    }

    /// Sets the strength the next initialisation starts from (the lift trigger's
    /// filtered netto), m/s; ignored unless finite.
    pub fn set_initial_strength(&mut self, w_mps: f64) {
        if w_mps.is_finite() {
            self.init_strength = Some(w_mps);
        }
    }

    /// The state `[W_mps, R_m, x_m, y_m]`.
    pub fn state(&self) -> [f64; 4] {
        [self.x[0], self.x[1], self.x[2], self.x[3]]
    }

    pub fn rejected_measurements(&self) -> u64 {
        self.rejected
    }

    /// Folds in one measurement; returns an estimate when one is due.
    pub fn handle(&mut self, energy: &EnergyRate, nav: &NavState) -> Option<ThermalEstimate> {
        let z = energy.netto_mps;
        if !inputs_finite(nav, z, energy.airspeed_mps) || z.abs() > 50.0 {
            self.rejected += 1;
            return None;
        }
        let t_ns = energy.header.sim_time_ns;
        let [px, py, _] = nav.position_ned_m;
        let wind = wind_estimate_ne(nav, energy.airspeed_mps);
        if !self.initialised {
            let yaw = nav.euler_rad[2];
            let w0 = self.init_strength.take().unwrap_or(z);
            self.x = Vector4::new(w0, R0_M, px + AHEAD_M * yaw.cos(), py + AHEAD_M * yaw.sin());
            self.p = Matrix4::from_diagonal(&Vector4::from(P0_DIAG));
            self.initialised = true;
            self.next_output_ns = t_ns;
            if let Drift::ClimbScaled { climb_mps } = &mut self.drift {
                *climb_mps = -nav.velocity_ned_mps[2];
            }
        } else {
            let dt = t_ns.saturating_sub(self.last_time_ns) as f64 * 1e-9;
            match &mut self.drift {
                Drift::FullWind => {
                    self.x[2] += wind[0] * dt;
                    self.x[3] += wind[1] * dt;
                }
                Drift::ClimbScaled { climb_mps } => {
                    let va = energy.airspeed_mps.max(1.0);
                    *climb_mps = updraft_interfaces::ardusoar::filter_climb(
                        *climb_mps,
                        -nav.velocity_ned_mps[2],
                        dt,
                        va,
                    );
                    let k = if self.x[0].abs() > 1e-3 {
                        (*climb_mps / self.x[0]).clamp(-1.0, 1.0)
                    } else {
                        0.0
                    };
                    self.x[2] += wind[0] * dt * k;
                    self.x[3] += wind[1] * dt * k;
                }
            }
            self.p += Matrix4::from_diagonal(&Vector4::from(Q_DIAG));
            self.update(z, px, py);
        }
        self.last_time_ns = t_ns;
        self.used_since_output += 1;
        if t_ns < self.next_output_ns {
            return None;
        }
        self.next_output_ns = t_ns + self.output_period_ns;
        Some(self.estimate(energy, nav, wind))
    }

    fn update(&mut self, z: f64, px: f64, py: f64) {
        let (w, r, x, y) = (self.x[0], self.x[1], self.x[2], self.x[3]);
        let (dx, dy) = (x - px, y - py);
        let d2 = dx * dx + dy * dy;
        let e = (-d2 / (r * r)).exp();
        let h = w * e;
        let jac = Vector4::new(
            e,
            w * e * 2.0 * d2 / (r * r * r),
            -w * e * 2.0 * dx / (r * r),
            -w * e * 2.0 * dy / (r * r),
        );
        let ph = self.p * jac;
        let s = jac.dot(&ph) + R_MEAS;
        let k = ph / s;
        let candidate = self.x + k * (z - h);
        // Joseph form keeps P symmetric and positive definite.
        let ikh = Matrix4::identity() - k * jac.transpose();
        let p = ikh * self.p * ikh.transpose() + k * k.transpose() * R_MEAS;
        if candidate.iter().all(|v| v.is_finite()) && p.iter().all(|v| v.is_finite()) {
            self.x = candidate;
            self.p = (p + p.transpose()) * 0.5;
        }
        self.x[1] = self.x[1].max(R_MIN_M);
    }

    fn estimate(&mut self, energy: &EnergyRate, nav: &NavState, wind: [f64; 2]) -> ThermalEstimate {
        let (w, r, x, y) = (self.x[0], self.x[1], self.x[2], self.x[3]);
        let [px, py, _] = nav.position_ned_m;
        let d2 = (x - px).powi(2) + (y - py).powi(2);
        let predicted_w = w * (-d2 / (r * r)).exp();
        let sigma_pos = ((self.p[(2, 2)] + self.p[(3, 3)]) * 0.5).max(0.0).sqrt();
        let trust = (1.0 - sigma_pos / r).clamp(0.0, 1.0);
        let mut cov = [[0.0; 6]; 6];
        cov[0][0] = self.p[(2, 2)];
        cov[0][1] = self.p[(2, 3)];
        cov[1][0] = self.p[(3, 2)];
        cov[1][1] = self.p[(3, 3)];
        let header = Header {
            seq: self.seq,
            ..energy.header
        };
        self.seq += 1;
        let used = std::mem::take(&mut self.used_since_output);
        ThermalEstimate {
            header,
            estimator: self.code,
            particle_count: 0,
            state_mean: [x, y, wind[0], wind[1], 0.0, 0.0],
            state_cov: cov,
            r2_m: r,
            wc_mps: w,
            strength_w: self.mass_kg * G_MPS2 * w,
            strength_mps: w,
            predicted_energy_rate_w: self.mass_kg * G_MPS2 * predicted_w,
            measured_energy_rate_w: energy.energy_rate_w,
            effective_sample_size: 0.0,
            injected_fraction: 0.0,
            trust,
            locked: trust >= self.lock_trust,
            update_time_us: 0.0,
            measurements_used: used,
            rejected_measurements: self.rejected,
            weight_recoveries: 0,
            covariance_fallbacks: 0,
        }
    }
}

impl updraft_interfaces::ThermalEstimator for SoaringEkf {
    fn handle(&mut self, energy: &EnergyRate, nav: &NavState) -> Option<ThermalEstimate> {
        SoaringEkf::handle(self, energy, nav)
    }
    fn rejected_measurements(&self) -> u64 {
        SoaringEkf::rejected_measurements(self)
    }
    fn on_lift_trigger(&mut self, filtered_netto_mps: f64) {
        if self.code == estimator_code::ARDUSOAR {
            self.set_initial_strength(filtered_netto_mps);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::circle_sample;

    #[test]
    fn converges_on_a_circled_gaussian_thermal() {
        let mut ekf = SoaringEkf::new(&FilterConfig::default(), crate::testing::MASS_KG);
        let mut last = None;
        for k in 0..50 * 120 {
            let (e, n) = circle_sample(k, [30.0, -20.0], [0.0, 0.0], 45.0, 2.5, 70.0);
            if let Some(est) = ekf.handle(&e, &n) {
                last = Some(est);
            }
        }
        let est = last.unwrap();
        let err = (est.state_mean[0] - 30.0).hypot(est.state_mean[1] + 20.0);
        assert!(err < 5.0, "centre error {err} m, state {:?}", ekf.state());
        // W barely moves from its first measurement (P0 and Q on W are tiny, as in
        // ArduSoar); R adapts so that the predicted lift on the circle fits.
        let measured_w = 2.5 * (-(45.0f64 * 45.0) / (70.0 * 70.0)).exp();
        let predicted_w = est.predicted_energy_rate_w / (crate::testing::MASS_KG * G_MPS2);
        assert!(
            (predicted_w - measured_w).abs() < 0.05,
            "{predicted_w} vs {measured_w}"
        );
    }

    #[test]
    fn rejects_nan_and_stays_finite() {
        let mut ekf = SoaringEkf::new(&FilterConfig::default(), 2.5);
        for k in 0..500 {
            let (mut e, n) = circle_sample(k, [0.0, 0.0], [0.0, 0.0], 45.0, 2.5, 70.0);
            if k % 7 == 0 {
                e.netto_mps = f64::NAN;
            }
            if let Some(est) = ekf.handle(&e, &n) {
                assert!(est.state_mean.iter().all(|v| v.is_finite()));
                assert!(est.r2_m >= R_MIN_M);
            }
        }
        assert_eq!(ekf.rejected_measurements(), 72);
    }

    #[test]
    fn ardusoar_drifts_with_the_climb_scaled_wind_and_starts_from_the_trigger() {
        // Air moving east at 3 m/s; the aircraft level (climb 0): ArduSoar's centre
        // stays where it started, the full-wind EKF's moves 3 m/s east.
        let mut ardu = SoaringEkf::ardusoar(&FilterConfig::default(), 2.5);
        ardu.set_initial_strength(1.7);
        let mut ekf = SoaringEkf::new(&FilterConfig::default(), 2.5);
        let mut nav = NavState::default();
        let mut e = EnergyRate::default();
        let (mut a0, mut b0, mut a1, mut b1) = (None, None, None, None);
        for k in 0..500u64 {
            let t = k * 20_000_000;
            nav.header.sim_time_ns = t;
            nav.position_ned_m = [0.0, 0.0, -300.0];
            nav.velocity_ned_mps = [12.0, 3.0, 0.0];
            nav.euler_rad = [0.0, 0.0, 0.0];
            e.header = nav.header;
            e.airspeed_mps = 12.0;
            e.netto_mps = 0.0;
            let x = ardu.handle(&e, &nav);
            let y = ekf.handle(&e, &nav);
            if k == 0 {
                assert_eq!(x.unwrap().estimator, estimator_code::ARDUSOAR);
                a0 = x.map(|v| v.state_mean);
                b0 = y.map(|v| v.state_mean);
                assert_eq!(ardu.state()[0], 1.7);
            }
            if k == 499 {
                a1 = Some(ardu.state());
                b1 = Some(ekf.state());
            }
        }
        let (a0, b0, a1, b1) = (a0.unwrap(), b0.unwrap(), a1.unwrap(), b1.unwrap());
        // 9.98 s of 3 m/s: the EKF's centre moved ≈ 30 m east (its update pulls a
        // little), ArduSoar's well under 1 m.
        assert!((b1[3] - b0[1] - 29.9).abs() < 2.0, "{b1:?} {b0:?}");
        assert!((a1[3] - a0[1]).abs() < 1.0, "{a1:?} {a0:?}");
    }

    #[test]
    fn emits_at_update_rate() {
        let mut ekf = SoaringEkf::new(&FilterConfig::default(), 2.5);
        let n_out = (0..500)
            .filter_map(|k| {
                let (e, n) = circle_sample(k, [0.0, 0.0], [0.0, 0.0], 45.0, 2.5, 70.0);
                ekf.handle(&e, &n)
            })
            .count();
        assert_eq!(n_out, 50); // 10 s at 5 Hz
    }
}
