//! The measurement: the air-mass energy rate Ėa from on-board data only.
//!
//! A plain core ([`EnergyEstimator`], deterministic, no random numbers): each tick it
//! takes the tick's [`NavState`] and [`AirData`] (never the plant's truth) and returns
//! an [`EnergyRate`] (MODEL.md "Aircraft energy"):
//!
//! ```text
//! Ėa = m (Va dVa/dt − g ż) − P + Va D
//! ```
//!
//! `dVa/dt` comes from the body-x accelerometer. The accelerometer reads specific
//! force `f_x`; the kinematic acceleration along body x is `ẍB = f_x − g sin θ`.
//! MODEL.md's `dVa/dt ≈ ẍB cos α` ([`updraft_models::energy::airspeed_rate_from_body_accel`])
//! leaves in the normal acceleration's share along body x, which in a coordinated
//! turn is `n⊥ sin α` with `n⊥ = g cos γ sin φ tan φ` (the extra lift of the turn):
//! about 0.5 m/s², i.e. 15 W, at 45° bank — as large as a weak thermal's signal.
//! **Choice**: remove it, `dVa/dt = (ẍB − n⊥ sin α) / cos α` with `γ = θ − α`
//! ([`AirspeedRate::CoordinatedTurn`], the default); the MODEL.md form stays available
//! as [`AirspeedRate::Model`].
//!
//! Inputs are paired by their measurement time (`header.sim_time_ns`): a pair whose
//! values are non-finite or out of range ([`Limits`]), or older than
//! [`Limits::max_age_ns`] at the tick it is handled, is rejected and counted
//! (`rejected_inputs`) and produces nothing. A tick with one of the two missing
//! (dropout) produces nothing either; it is not an error. A valid pair is then held
//! against the pairs before it ([`plausibility`]): a time stamp ahead of the tick or not
//! after the last pair's, a jump no airframe makes (a spike), or a position that
//! disagrees with the integrated velocity (a stuck vario) is refused, counted in
//! `rejected_inputs` and by its cause ([`EnergyEstimator::clock_refusals`],
//! [`EnergyEstimator::implausible`]).

pub mod plausibility;

use plausibility::{Plausibility, Refusal};
use updraft_interfaces::{AirData, EnergyRate, Header, NavState, Scenario};
use updraft_models::{G_MPS2, energy::measured_air_energy_rate_w};

/// How `dVa/dt` is taken from the accelerometer.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum AirspeedRate {
    /// MODEL.md: `ẍB cos α`.
    Model,
    /// `(ẍB − g cos γ sin φ tan φ sin α) / cos α`: exact for a coordinated turn with
    /// quasi-steady lift.
    #[default]
    CoordinatedTurn,
}

/// Ranges outside which an input is rejected.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    pub min_airspeed_mps: f64,
    pub max_airspeed_mps: f64,
    pub max_abs_alpha_rad: f64,
    pub max_abs_accel_mps2: f64,
    pub max_power_w: f64,
    pub max_drag_n: f64,
    pub max_abs_vertical_speed_mps: f64,
    pub max_abs_attitude_rad: f64,
    /// Inputs older than this when handled are stale, ns.
    pub max_age_ns: u64,
}

impl Default for Limits {
    fn default() -> Self {
        Self {
            min_airspeed_mps: 1.0,
            max_airspeed_mps: 100.0,
            max_abs_alpha_rad: 0.5,
            max_abs_accel_mps2: 100.0,
            max_power_w: 1.0e5,
            max_drag_n: 1.0e4,
            max_abs_vertical_speed_mps: 100.0,
            max_abs_attitude_rad: 1.4,
            max_age_ns: 500_000_000,
        }
    }
}

/// The energy-estimator core.
#[derive(Debug, Clone)]
pub struct EnergyEstimator {
    mass_kg: f64,
    limits: Limits,
    method: AirspeedRate,
    nav: Option<NavState>,
    air: Option<AirData>,
    seq: u64,
    rejected_inputs: u64,
    plausibility: Plausibility,
    clock_refusals: u64,
    implausible: u64,
}

impl EnergyEstimator {
    /// Builds the core from the scenario (the aircraft's mass; no random numbers).
    pub fn new(scenario: &Scenario) -> Self {
        let mut e = Self::with_options(
            scenario.aircraft.mass_kg,
            Limits::default(),
            AirspeedRate::default(),
        );
        let f = scenario.sensors.figures();
        e.plausibility.judge_repeats =
            [f.vertical_speed_sigma_mps > 0.0, f.airspeed_sigma_mps > 0.0];
        e
    }

    /// Builds the core with explicit options.
    pub fn with_options(mass_kg: f64, limits: Limits, method: AirspeedRate) -> Self {
        Self {
            mass_kg,
            limits,
            method,
            nav: None,
            air: None,
            seq: 0,
            rejected_inputs: 0,
            plausibility: Plausibility::default(),
            clock_refusals: 0,
            implausible: 0,
        }
    }

    /// Pairs refused for their time stamp so far: stale, ahead of the tick, or not
    /// after the last pair's.
    pub fn clock_refusals(&self) -> u64 {
        self.clock_refusals
    }

    /// Pairs refused as implausible so far: a jump, or a position the integrated
    /// velocity does not explain.
    pub fn implausible(&self) -> u64 {
        self.implausible
    }

    /// Inputs rejected so far.
    pub fn rejected_inputs(&self) -> u64 {
        self.rejected_inputs
    }

    fn valid(&self, n: &NavState, a: &AirData) -> bool {
        let l = &self.limits;
        let finite = n.position_ned_m.iter().all(|v| v.is_finite())
            && n.velocity_ned_mps.iter().all(|v| v.is_finite())
            && n.euler_rad.iter().all(|v| v.is_finite())
            && [
                a.airspeed_mps,
                a.alpha_rad,
                a.body_x_accel_mps2,
                a.power_w,
                a.drag_n,
            ]
            .iter()
            .all(|v| v.is_finite());
        finite
            && (l.min_airspeed_mps..=l.max_airspeed_mps).contains(&a.airspeed_mps)
            && a.alpha_rad.abs() <= l.max_abs_alpha_rad
            && a.body_x_accel_mps2.abs() <= l.max_abs_accel_mps2
            && (0.0..=l.max_power_w).contains(&a.power_w)
            && (0.0..=l.max_drag_n).contains(&a.drag_n)
            && n.velocity_ned_mps[2].abs() <= l.max_abs_vertical_speed_mps
            && n.euler_rad[0].abs() <= l.max_abs_attitude_rad
            && n.euler_rad[1].abs() <= l.max_abs_attitude_rad
    }

    /// `dVa/dt` from the accelerometer, attitude and angle of attack.
    pub fn airspeed_rate_mps2(&self, n: &NavState, a: &AirData) -> f64 {
        let [phi, theta, _] = n.euler_rad;
        let ax = a.body_x_accel_mps2 - G_MPS2 * theta.sin();
        let alpha = a.alpha_rad;
        match self.method {
            AirspeedRate::Model => updraft_models::energy::airspeed_rate_from_body_accel(ax, alpha),
            AirspeedRate::CoordinatedTurn => {
                let gamma = theta - alpha;
                let n_perp = G_MPS2 * gamma.cos() * phi.sin() * phi.tan();
                (ax - n_perp * alpha.sin()) / alpha.cos()
            }
        }
    }

    /// Handles one tick: `nav` and `air` are what arrived at this tick (`None` on a
    /// dropout). Returns the measurement, stamped with this tick, or `None`.
    pub fn step(
        &mut self,
        tick: u64,
        sim_time_ns: u64,
        nav: Option<&NavState>,
        air: Option<&AirData>,
    ) -> Option<EnergyRate> {
        if let Some(n) = nav {
            self.nav = Some(*n);
        }
        if let Some(a) = air {
            self.air = Some(*a);
        }
        let (Some(n), Some(a)) = (self.nav, self.air) else {
            return None;
        };
        if n.header.sim_time_ns != a.header.sim_time_ns {
            return None; // waiting for the other half of the pair
        }
        // Each pair is used once.
        self.nav = None;
        self.air = None;
        let source = n.header.sim_time_ns;
        let stale = sim_time_ns.saturating_sub(source) > self.limits.max_age_ns;
        if stale {
            self.clock_refusals += 1;
        }
        if stale || !self.valid(&n, &a) {
            self.rejected_inputs += 1;
            return None;
        }
        if let Err(why) = self.plausibility.check(sim_time_ns, &n, &a) {
            match why {
                Refusal::Clock => self.clock_refusals += 1,
                Refusal::Jump | Refusal::DeadReckoning | Refusal::Stuck => self.implausible += 1,
            }
            self.rejected_inputs += 1;
            return None;
        }
        let va = a.airspeed_mps;
        let dva = self.airspeed_rate_mps2(&n, &a);
        let parts = measured_air_energy_rate_w(
            self.mass_kg,
            va,
            dva,
            n.velocity_ned_mps[2],
            a.power_w,
            a.drag_n,
        );
        if !parts.total_w.is_finite() {
            self.rejected_inputs += 1;
            return None;
        }
        let header = Header {
            sim_time_ns,
            tick,
            seq: self.seq,
        };
        self.seq += 1;
        Some(EnergyRate {
            header,
            energy_rate_w: parts.total_w,
            kinetic_w: parts.kinetic_w,
            potential_w: parts.potential_w,
            power_w: parts.power_w,
            drag_power_w: parts.drag_power_w,
            airspeed_mps: va,
            netto_mps: parts.total_w / (self.mass_kg * G_MPS2),
            source_time_ns: source,
            rejected_inputs: self.rejected_inputs,
        })
    }
}

impl updraft_interfaces::Component for EnergyEstimator {
    /// The `NavState` and `AirData` that arrived at this tick (`None` on a dropout).
    type Input<'a> = (Option<&'a NavState>, Option<&'a AirData>);
    /// The tick's measurement, when it has a matching, valid pair.
    type Output = Option<EnergyRate>;
    type Error = std::convert::Infallible;

    fn from_scenario(scenario: &Scenario) -> Result<Self, Self::Error> {
        Ok(EnergyEstimator::new(scenario))
    }
    fn step(
        &mut self,
        tick: updraft_interfaces::Tick,
        (nav, air): (Option<&NavState>, Option<&AirData>),
    ) -> Option<EnergyRate> {
        EnergyEstimator::step(self, tick.index, tick.sim_time_ns, nav, air)
    }
    fn rejected_inputs(&self) -> u64 {
        EnergyEstimator::rejected_inputs(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pair(t_ns: u64) -> (NavState, AirData) {
        let h = Header {
            sim_time_ns: t_ns,
            tick: 0,
            seq: 0,
        };
        (
            NavState {
                header: h,
                velocity_ned_mps: [12.0, 0.0, -1.0],
                euler_rad: [0.0, 0.05, 0.0],
                ..Default::default()
            },
            AirData {
                header: h,
                airspeed_mps: 12.0,
                alpha_rad: 0.08,
                body_x_accel_mps2: G_MPS2 * 0.05f64.sin(),
                power_w: 20.0,
                drag_n: 1.5,
            },
        )
    }

    #[test]
    fn steady_climb_reads_potential_minus_net_power() {
        let mut e = EnergyEstimator::new(&Scenario::default());
        let (n, a) = pair(0);
        let r = e.step(0, 0, Some(&n), Some(&a)).unwrap();
        // ẍB = 0 (steady), so Ėa = m g 1 − 20 + 18.
        let m = Scenario::default().aircraft.mass_kg;
        assert!((r.kinetic_w).abs() < 1e-12);
        assert!((r.energy_rate_w - (m * G_MPS2 - 20.0 + 18.0)).abs() < 1e-9);
        assert_eq!(r.source_time_ns, 0);
        assert_eq!(r.header.seq, 0);
    }

    #[test]
    fn invalid_and_stale_inputs_are_rejected_and_counted() {
        let mut e = EnergyEstimator::new(&Scenario::default());
        let (n, mut a) = pair(0);
        a.airspeed_mps = f64::NAN;
        assert!(e.step(0, 0, Some(&n), Some(&a)).is_none());
        let (n, mut a) = pair(20);
        a.power_w = -5.0;
        assert!(e.step(1, 20, Some(&n), Some(&a)).is_none());
        let (n, a) = pair(40);
        assert!(e.step(2, 40 + 600_000_000, Some(&n), Some(&a)).is_none());
        assert_eq!(e.rejected_inputs(), 3);
        let (n, a) = pair(60);
        let r = e.step(3, 60, Some(&n), Some(&a)).unwrap();
        assert_eq!(r.rejected_inputs, 3);
        assert!(r.energy_rate_w.is_finite());
        assert_eq!(r.header.seq, 0);
    }

    #[test]
    fn a_missing_half_produces_nothing_and_is_not_an_error() {
        let mut e = EnergyEstimator::new(&Scenario::default());
        let (n, _) = pair(0);
        assert!(e.step(0, 0, Some(&n), None).is_none());
        let (n, a) = pair(20);
        assert!(e.step(1, 20, None, Some(&a)).is_none()); // nav of t=0 does not pair
        assert!(e.step(2, 40, Some(&n), None).is_some());
        assert_eq!(e.rejected_inputs(), 0);
    }

    #[test]
    fn coordinated_turn_correction_removes_the_turn_load() {
        // A level, steady 45° turn: the true dVa/dt is 0.
        let (phi, alpha, gamma) = (45f64.to_radians(), 0.1f64, 0.0f64);
        let theta = (alpha.cos() * gamma.sin() + alpha.sin() * gamma.cos() * phi.cos()).asin();
        let lift_per_m = G_MPS2 / phi.cos();
        let drag_per_m = 0.6;
        let fx = -drag_per_m * alpha.cos() + lift_per_m * alpha.sin() + drag_per_m * alpha.cos();
        let (mut n, mut a) = pair(0);
        n.euler_rad = [phi, theta, 0.0];
        a.alpha_rad = alpha;
        a.body_x_accel_mps2 = fx;
        let c = EnergyEstimator::new(&Scenario::default());
        let m = EnergyEstimator::with_options(2.5, Limits::default(), AirspeedRate::Model);
        let exact = c.airspeed_rate_mps2(&n, &a);
        let model = m.airspeed_rate_mps2(&n, &a);
        // θ − α differs from γ by O(α φ²) when banked, so not exactly 0.
        assert!(exact.abs() < 0.02, "{exact}");
        assert!(model > 0.4, "{model}");
    }
}
