//! The aircraft's aerodynamics: a parabolic drag polar `CD = CD0 + k CL²`.
//!
//! Used by the simulator for the plant's drag and sink rate, and by the energy
//! estimator for the drag term `Va · D` of the air-mass energy rate. The default
//! [`Airframe`] is a small electric motor glider (2.8 kg, 0.6 m², aspect ratio 12).
//!
//! All methods take the airspeed as a magnitude (its absolute value is used) and never
//! return NaN for a valid airframe ([`Airframe::validate`]): the dynamic pressure is
//! floored at [`MIN_DYNAMIC_PRESSURE_PA`] and the bank angle clamped to
//! ±[`MAX_BANK_RAD`], so at `Va = 0` lift coefficients and induced drag are large but
//! finite.

use std::fmt;

use serde::{Deserialize, Serialize};

/// Standard gravity (m/s²), defined in `updraft_interfaces::physics` (the scenario's
/// stall check needs it there, and interfaces cannot depend on this crate).
pub use updraft_interfaces::physics::G_MPS2;
/// Floor of the dynamic pressure (Pa) in the polar's denominators.
pub const MIN_DYNAMIC_PRESSURE_PA: f64 = 1.0e-3;
/// Bank angles are clamped to ±85° (load factor ≤ 11.5).
pub const MAX_BANK_RAD: f64 = 85.0 * std::f64::consts::PI / 180.0;
/// The polar's optimum speeds (min sink, best glide) are limited to at least this
/// multiple of the 1 g stall speed: with a constant `CD0` the parabolic polar puts the
/// minimum sink near the stall (`CL = sqrt(3 CD0 / k) ≈ 1.39` for the default).
/// Defined in `updraft_interfaces::physics` (the scenario's checks use it too).
pub use updraft_interfaces::physics::STALL_SPEED_MARGIN;

/// Airframe parameters.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Airframe {
    /// Mass (kg).
    pub mass_kg: f64,
    /// Wing reference area (m²).
    pub wing_area_m2: f64,
    /// Zero-lift drag coefficient `CD0`.
    pub cd0: f64,
    /// Induced drag factor `k = 1 / (π e AR)`.
    pub induced_drag_k: f64,
    /// Maximum lift coefficient.
    pub cl_max: f64,
    /// Maximum propulsive (shaft times propeller efficiency) power (W).
    pub max_power_w: f64,
    /// Air density (kg/m³).
    pub air_density_kgpm3: f64,
}

/// An airframe parameter is not positive and finite.
#[derive(Clone, Debug, PartialEq)]
pub struct AirframeError {
    /// The parameter's name.
    pub field: &'static str,
    /// Its value.
    pub value: f64,
}

impl fmt::Display for AirframeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "airframe parameter {} = {} must be positive and finite",
            self.field, self.value
        )
    }
}

impl std::error::Error for AirframeError {}

impl Default for Airframe {
    /// A small electric motor glider: 2.8 kg, 0.6 m² wing (wing loading 4.7 kg/m²),
    /// `CD0 = 0.02`, aspect ratio 12 with Oswald factor 0.85 (`k = 0.0312`),
    /// `CLmax = 1.3`, 300 W propulsive power, sea-level ISA density. Stall 7.6 m/s,
    /// minimum sink ≈ 0.44 m/s at 8.3 m/s, best L/D ≈ 20.
    fn default() -> Self {
        Airframe {
            mass_kg: 2.8,
            wing_area_m2: 0.6,
            cd0: 0.02,
            induced_drag_k: Airframe::induced_drag_k_from(12.0, 0.85),
            cl_max: 1.3,
            max_power_w: 300.0,
            air_density_kgpm3: 1.225,
        }
    }
}

impl Airframe {
    /// The scenario's `[aircraft]` figures. `max_power_w` is raised to the smallest
    /// positive value: [`Airframe::validate`] wants it positive, while a glider without
    /// a motor has 0 (the plant clamps the power with the scenario's own figure).
    pub fn from_aircraft(a: &updraft_interfaces::AircraftConfig) -> Self {
        Airframe {
            mass_kg: a.mass_kg,
            wing_area_m2: a.wing_area_m2,
            cd0: a.cd0,
            induced_drag_k: a.induced_drag_k,
            cl_max: a.cl_max,
            max_power_w: a.max_power_w.max(f64::MIN_POSITIVE),
            air_density_kgpm3: a.air_density_kgpm3,
        }
    }

    /// `k = 1 / (π e AR)` from the aspect ratio and the Oswald efficiency factor.
    pub fn induced_drag_k_from(aspect_ratio: f64, oswald_efficiency: f64) -> f64 {
        1.0 / (std::f64::consts::PI * oswald_efficiency * aspect_ratio)
    }

    /// Check that every parameter is positive and finite.
    pub fn validate(&self) -> Result<(), AirframeError> {
        let fields = [
            ("mass_kg", self.mass_kg),
            ("wing_area_m2", self.wing_area_m2),
            ("cd0", self.cd0),
            ("induced_drag_k", self.induced_drag_k),
            ("cl_max", self.cl_max),
            ("max_power_w", self.max_power_w),
            ("air_density_kgpm3", self.air_density_kgpm3),
        ];
        for (field, value) in fields {
            if !(value > 0.0 && value.is_finite()) {
                return Err(AirframeError { field, value });
            }
        }
        Ok(())
    }

    /// Weight `m g` (N).
    pub fn weight_n(&self) -> f64 {
        self.mass_kg * G_MPS2
    }

    /// Dynamic pressure `½ ρ Va²` (Pa), floored at [`MIN_DYNAMIC_PRESSURE_PA`].
    pub fn dynamic_pressure_pa(&self, va_mps: f64) -> f64 {
        (0.5 * self.air_density_kgpm3 * va_mps * va_mps).max(MIN_DYNAMIC_PRESSURE_PA)
    }

    /// Load factor `n = 1 / cos φ` of a level (coordinated) turn at bank `bank_rad`
    /// (clamped to ±[`MAX_BANK_RAD`]).
    pub fn load_factor(bank_rad: f64) -> f64 {
        let bank = bank_rad.abs().min(MAX_BANK_RAD);
        1.0 / bank.cos()
    }

    /// Lift coefficient `CL = L / (q S)` needed for `lift_n` at airspeed `va_mps`.
    pub fn lift_coefficient(&self, va_mps: f64, lift_n: f64) -> f64 {
        lift_n / (self.dynamic_pressure_pa(va_mps) * self.wing_area_m2)
    }

    /// Drag (N) at airspeed `va_mps` while producing `lift_n`:
    /// `D = q S (CD0 + k CL²) = q S CD0 + k L² / (q S)`.
    pub fn drag_n(&self, va_mps: f64, lift_n: f64) -> f64 {
        let qs = self.dynamic_pressure_pa(va_mps) * self.wing_area_m2;
        qs * self.cd0 + self.induced_drag_k * lift_n * lift_n / qs
    }

    /// Drag (N) at airspeed `va_mps` and load factor `n` (lift `n m g`).
    pub fn drag_at_load_factor_n(&self, va_mps: f64, load_factor: f64) -> f64 {
        self.drag_n(va_mps, load_factor * self.weight_n())
    }

    /// Stall speed (m/s) at load factor `n`: `sqrt(2 n m g / (ρ S CLmax))` (`n < 0`
    /// is taken as 0).
    pub fn stall_speed_mps(&self, load_factor: f64) -> f64 {
        (2.0 * load_factor.max(0.0) * self.weight_n()
            / (self.air_density_kgpm3 * self.wing_area_m2 * self.cl_max))
            .sqrt()
    }

    /// Steady sink rate (m/s, positive down) gliding at airspeed `va_mps` in a
    /// coordinated turn at bank `bank_rad` (0 = straight): the power balance
    /// `sink = Va · D(Va, n m g) / (m g)`, `n = 1 / cos φ`, with the small-angle
    /// approximation `cos γ ≈ 1` for the lift. Does not check the stall.
    pub fn sink_rate_mps(&self, va_mps: f64, bank_rad: f64) -> f64 {
        let va = va_mps.abs();
        va * self.drag_at_load_factor_n(va, Airframe::load_factor(bank_rad)) / self.weight_n()
    }

    /// Power (W) to hold level flight at `va_mps` and bank `bank_rad`: `Va · D`.
    pub fn level_power_w(&self, va_mps: f64, bank_rad: f64) -> f64 {
        self.sink_rate_mps(va_mps, bank_rad) * self.weight_n()
    }

    fn speed_for_cl(&self, cl: f64) -> f64 {
        (2.0 * self.weight_n() / (self.air_density_kgpm3 * self.wing_area_m2 * cl)).sqrt()
    }

    /// Speed (m/s) of least sink in straight flight: the polar's optimum
    /// `CL = sqrt(3 CD0 / k)`, but not slower than [`STALL_SPEED_MARGIN`] × stall speed.
    pub fn min_sink_speed_mps(&self) -> f64 {
        let polar = self.speed_for_cl((3.0 * self.cd0 / self.induced_drag_k).sqrt());
        polar.max(STALL_SPEED_MARGIN * self.stall_speed_mps(1.0))
    }

    /// The least sink rate (m/s, positive down) in straight flight, at
    /// [`Airframe::min_sink_speed_mps`].
    pub fn min_sink_rate_mps(&self) -> f64 {
        self.sink_rate_mps(self.min_sink_speed_mps(), 0.0)
    }

    /// Speed (m/s) of best glide in straight flight: `CL = sqrt(CD0 / k)`, but not
    /// slower than [`STALL_SPEED_MARGIN`] × stall speed.
    pub fn best_glide_speed_mps(&self) -> f64 {
        let polar = self.speed_for_cl((self.cd0 / self.induced_drag_k).sqrt());
        polar.max(STALL_SPEED_MARGIN * self.stall_speed_mps(1.0))
    }

    /// The polar's maximum lift-to-drag ratio `1 / (2 sqrt(CD0 k))`.
    pub fn max_lift_to_drag(&self) -> f64 {
        0.5 / (self.cd0 * self.induced_drag_k).sqrt()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_is_a_plausible_small_glider() {
        let a = Airframe::default();
        a.validate().unwrap();
        assert!((a.induced_drag_k - 0.031_207).abs() < 1e-6);
        let vs = a.stall_speed_mps(1.0);
        assert!((vs - 7.58).abs() < 0.01, "stall {vs}");
        let v_ms = a.min_sink_speed_mps();
        assert!(
            (v_ms - 1.1 * vs).abs() < 1e-12,
            "min sink limited by the stall margin"
        );
        let sink = a.min_sink_rate_mps();
        assert!((0.40..0.48).contains(&sink), "min sink {sink}");
        assert!((a.max_lift_to_drag() - 20.0).abs() < 0.1);
        let v_bg = a.best_glide_speed_mps();
        let ld = v_bg / a.sink_rate_mps(v_bg, 0.0);
        assert!(
            (ld - a.max_lift_to_drag()).abs() < 1e-9,
            "L/D at best glide {ld}"
        );
    }

    #[test]
    fn polar_identities() {
        let a = Airframe::default();
        let va = 12.0;
        let lift = a.weight_n();
        let cl = a.lift_coefficient(va, lift);
        let q = 0.5 * 1.225 * va * va;
        assert!((cl - lift / (q * 0.6)).abs() < 1e-12);
        let d = a.drag_n(va, lift);
        assert!((d - q * 0.6 * (a.cd0 + a.induced_drag_k * cl * cl)).abs() < 1e-12);
        // Level turn: the load factor raises drag and sink.
        let bank = 30f64.to_radians();
        assert!((Airframe::load_factor(bank) - 1.0 / bank.cos()).abs() < 1e-12);
        assert!(a.sink_rate_mps(va, bank) > a.sink_rate_mps(va, 0.0));
        assert!((a.stall_speed_mps(2.0) / a.stall_speed_mps(1.0) - 2f64.sqrt()).abs() < 1e-12);
        // Minimum sink is a minimum over the allowed speeds.
        let v_ms = a.min_sink_speed_mps();
        let s_ms = a.min_sink_rate_mps();
        let mut v = v_ms;
        while v < 30.0 {
            assert!(a.sink_rate_mps(v, 0.0) >= s_ms - 1e-12);
            v += 0.05;
        }
        assert!((a.level_power_w(va, 0.0) - va * d).abs() < 1e-9);
    }

    #[test]
    fn polar_optimum_when_the_stall_allows() {
        let a = Airframe {
            cl_max: 2.0,
            ..Airframe::default()
        };
        let v = a.min_sink_speed_mps();
        let cl = a.lift_coefficient(v, a.weight_n());
        assert!((cl - (3.0 * a.cd0 / a.induced_drag_k).sqrt()).abs() < 1e-12);
        for dv in [-0.1, 0.1] {
            assert!(a.sink_rate_mps(v + dv, 0.0) > a.sink_rate_mps(v, 0.0));
        }
    }

    #[test]
    fn finite_at_edges() {
        let a = Airframe::default();
        for va in [0.0, -0.0, 1e-300, -10.0, 1e4] {
            for bank in [0.0, std::f64::consts::FRAC_PI_2, -10.0, 1e10] {
                assert!(a.sink_rate_mps(va, bank).is_finite());
                assert!(
                    a.drag_at_load_factor_n(va, Airframe::load_factor(bank))
                        .is_finite()
                );
                assert!(a.lift_coefficient(va, 27.0).is_finite());
            }
        }
        let bad = Airframe {
            mass_kg: 0.0,
            ..Airframe::default()
        };
        let err = bad.validate().unwrap_err();
        assert_eq!(err.field, "mass_kg");
        assert!(err.to_string().contains("positive"));
    }
}
