//! Aircraft energy equations (MODEL.md "Aircraft energy"): the measurement and the
//! observation model of the thermal estimator.
//!
//! - The **measurement** [`measured_air_energy_rate_w`]: the air-mass energy rate
//!   `Ėa = m (Va dVa/dt - g ż) - P + Va D` from on-board data, i.e. the total energy
//!   rate `Ė` minus the nominal (engine and drag) rate `Ėn = P - Va D`.
//! - The **observation model** [`expected_air_energy_rate_w`]: the value `h` that `Ėa`
//!   should take if the air moves as a thermal hypothesis says,
//!   `h = m Va sin γa (∂Wz/∂x ẋ + ∂Wz/∂y ẏ + ∂Wz/∂z ż) - m g Wz`.
//!
//! Signs: NED, `z` down, `ż` is the ground-frame vertical speed (down positive); the
//! updraft `w` is positive up, `Wz = -w`; `γa` is positive climbing through the air.
//! Both are tested against a point-mass model flying through a non-uniform updraft.

use crate::airframe::G_MPS2;

/// Total energy `E = -m g z + ½ m Va²` (J), with `z_m` the NED down coordinate (height
/// `h = -z` above the origin).
pub fn total_energy_j(mass_kg: f64, z_m: f64, va_mps: f64) -> f64 {
    -mass_kg * G_MPS2 * z_m + 0.5 * mass_kg * va_mps * va_mps
}

/// Nominal energy rate `Ėn = P - Va · D` (W): what the engine adds and the drag takes.
pub fn nominal_energy_rate_w(power_w: f64, va_mps: f64, drag_n: f64) -> f64 {
    power_w - va_mps * drag_n
}

/// The terms of the measured air-mass energy rate (all in W).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EnergyRateParts {
    /// Kinetic energy rate `m Va dVa/dt`.
    pub kinetic_w: f64,
    /// Potential energy rate `-m g ż` (`ż` down positive: climbing is positive).
    pub potential_w: f64,
    /// Engine power `P` (subtracted).
    pub power_w: f64,
    /// Drag power `Va · D` (added back).
    pub drag_power_w: f64,
    /// `Ėa = kinetic_w + potential_w - power_w + drag_power_w`.
    pub total_w: f64,
}

/// The measured air-mass energy rate `Ėa = m (Va dVa/dt - g ż) - P + Va D` with its
/// terms: airspeed `va_mps`, its rate `dva_dt_mps2` (see
/// [`airspeed_rate_from_body_accel`]), NED vertical ground speed `zdot_mps` (down
/// positive), engine power `power_w` and drag `drag_n`. In still air it is 0; in a
/// uniform updraft `w` it is `m g w`.
pub fn measured_air_energy_rate_w(
    mass_kg: f64,
    va_mps: f64,
    dva_dt_mps2: f64,
    zdot_mps: f64,
    power_w: f64,
    drag_n: f64,
) -> EnergyRateParts {
    let kinetic_w = mass_kg * va_mps * dva_dt_mps2;
    let potential_w = -mass_kg * G_MPS2 * zdot_mps;
    let drag_power_w = va_mps * drag_n;
    EnergyRateParts {
        kinetic_w,
        potential_w,
        power_w,
        drag_power_w,
        total_w: kinetic_w + potential_w - power_w + drag_power_w,
    }
}

/// Airspeed rate `dVa/dt ≈ ẍB cos α` (m/s²) from the acceleration along the body x axis
/// and the angle of attack (valid when the wind changes slowly, sideslip 0).
pub fn airspeed_rate_from_body_accel(body_x_accel_mps2: f64, alpha_rad: f64) -> f64 {
    body_x_accel_mps2 * alpha_rad.cos()
}

/// The observation model: expected air-mass energy rate (W) if the updraft at the
/// aircraft is `w_mps` (positive up) with gradient `grad_w = [dw/dx, dw/dy, dw/dh]`
/// (1/s; `h` height above ground), for airspeed `va_mps`, air-relative flight-path
/// angle `gamma_air_rad` and NED ground velocity `[ẋ, ẏ, ż]`, constant horizontal
/// wind:
///
/// ```text
/// h = m Va sin γa (∂Wz/∂x ẋ + ∂Wz/∂y ẏ + ∂Wz/∂z ż) - m g Wz
///   = m Va sin γa (-dw/dx ẋ - dw/dy ẏ + dw/dh ż) + m g w
/// ```
///
/// since `Wz = -w` and `z = -h` (so `∂Wz/∂z = +dw/dh`). The first term (the air mass
/// accelerating the aircraft as it moves through the gradient) is small; `m g w`
/// dominates.
pub fn expected_air_energy_rate_w(
    mass_kg: f64,
    va_mps: f64,
    gamma_air_rad: f64,
    ground_velocity_ned_mps: [f64; 3],
    grad_w: [f64; 3],
    w_mps: f64,
) -> f64 {
    let [xd, yd, zd] = ground_velocity_ned_mps;
    let [dwdx, dwdy, dwdh] = grad_w;
    let dwz_dt = -dwdx * xd - dwdy * yd + dwdh * zd;
    mass_kg * va_mps * gamma_air_rad.sin() * dwz_dt + mass_kg * G_MPS2 * w_mps
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_pcg::Pcg64;

    const M: f64 = 2.8;

    /// A smooth test updraft: Gaussian in x, y, linear in h.
    fn w_field(p: [f64; 3]) -> (f64, [f64; 3]) {
        let (w0, r, hh) = (3.0, 60.0, 500.0);
        let h = -p[2];
        let (dx, dy) = (p[0] - 20.0, p[1] + 10.0);
        let g = (-(dx * dx + dy * dy) / (r * r)).exp();
        let w = w0 * g * h / hh;
        (
            w,
            [
                -2.0 * dx / (r * r) * w,
                -2.0 * dy / (r * r) * w,
                w0 * g / hh,
            ],
        )
    }

    fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
        a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
    }

    #[test]
    fn energy_definitions() {
        assert_eq!(
            total_energy_j(2.0, -100.0, 10.0),
            2.0 * G_MPS2 * 100.0 + 100.0
        );
        assert_eq!(nominal_energy_rate_w(50.0, 10.0, 2.0), 30.0);
        let p = measured_air_energy_rate_w(2.0, 10.0, 0.5, -1.0, 50.0, 2.0);
        assert_eq!(p.kinetic_w, 10.0);
        assert_eq!(p.potential_w, 2.0 * G_MPS2);
        assert_eq!(p.total_w, 10.0 + 2.0 * G_MPS2 - 50.0 + 20.0);
        assert!((airspeed_rate_from_body_accel(2.0, 0.1) - 2.0 * 0.1f64.cos()).abs() < 1e-15);
    }

    #[test]
    fn level_flight_in_an_updraft_is_m_g_w() {
        // Gliding (γa < 0) through a uniform updraft that exactly holds the height:
        // ż = -Va sin γa - w = 0.
        let (va, w): (f64, f64) = (10.0, 0.8);
        let gamma = (-w / va).asin();
        // Steady glide through the air: P - Va D = m g Va sin γa (no engine).
        let power = 0.0;
        let drag_for_steady = -(M * G_MPS2 * va * gamma.sin() - power) / va;
        let measured = measured_air_energy_rate_w(M, va, 0.0, 0.0, power, drag_for_steady);
        assert!((measured.total_w - M * G_MPS2 * w).abs() < 1e-9);
        let expected = expected_air_energy_rate_w(M, va, gamma, [va, 0.0, 0.0], [0.0; 3], w);
        assert!((expected - M * G_MPS2 * w).abs() < 1e-12);
        // A gradient adds only the small first term (here ~1.5 % of m g w).
        let expected_g =
            expected_air_energy_rate_w(M, va, gamma, [va, 0.0, 0.0], [0.01, 0.0, 0.0], w);
        let first = M * va * gamma.sin() * (-0.01 * va);
        assert!((expected_g - M * G_MPS2 * w - first).abs() < 1e-12);
        assert!(first > 0.0 && first < 0.05 * M * G_MPS2 * w);
    }

    #[test]
    fn matches_point_mass_dynamics() {
        // A point mass with air-relative velocity va (NED) in the wind W = [0, 0, -w(p)]:
        // ṗ = va + W, m dva/dt = (T - D) va/|va| + L + m g ẑ - m dW/dt, L ⊥ va.
        // Ė - Ėn must equal both the measurement formula and the observation model.
        let mut rng = Pcg64::seed_from_u64(11);
        let mut worst: f64 = 0.0;
        for _ in 0..2000 {
            let p = [
                rng.random_range(-100.0..140.0),
                rng.random_range(-130.0..110.0),
                rng.random_range(-900.0..-50.0),
            ];
            let va_vec = [
                rng.random_range(-15.0..15.0),
                rng.random_range(-15.0..15.0),
                rng.random_range(-4.0..4.0),
            ];
            let va = dot(va_vec, va_vec).sqrt();
            if va < 5.0 {
                continue;
            }
            let u = va_vec.map(|c| c / va);
            let (w, grad) = w_field(p);
            let pdot = [va_vec[0], va_vec[1], va_vec[2] - w];
            // dW/dt = [0, 0, -dw/dt], dw/dt = ∇w · (ẋ, ẏ, ḣ), ḣ = -ż.
            let wdot = grad[0] * pdot[0] + grad[1] * pdot[1] - grad[2] * pdot[2];
            let thrust = rng.random_range(0.0..6.0);
            let drag = rng.random_range(0.5..3.0);
            // Some lift perpendicular to va.
            let up = [0.0, 0.0, -1.0];
            let k = dot(up, u);
            let lperp = [up[0] - k * u[0], up[1] - k * u[1], up[2] - k * u[2]];
            let lift = rng.random_range(0.0..40.0);
            let mut acc = [0.0; 3];
            for i in 0..3 {
                acc[i] = ((thrust - drag) * u[i] + lift * lperp[i]) / M;
            }
            acc[2] += G_MPS2 + wdot; // gravity, and -dW/dt with dWz/dt = -wdot
            let e_dot = -M * G_MPS2 * pdot[2] + M * dot(va_vec, acc);
            let power = thrust * va;
            let ea_true = e_dot - nominal_energy_rate_w(power, va, drag);

            let dva_dt = dot(u, acc);
            let measured = measured_air_energy_rate_w(M, va, dva_dt, pdot[2], power, drag);
            assert!((measured.total_w - ea_true).abs() < 1e-9);

            let gamma = (-va_vec[2] / va).asin();
            let expected = expected_air_energy_rate_w(M, va, gamma, pdot, grad, w);
            worst = worst.max((expected - ea_true).abs());
        }
        assert!(worst < 1e-9, "worst {worst}");
    }

    #[test]
    fn gradient_term_sign_matters() {
        // Climbing through the air (γa > 0) and through the ground (ż < 0) where the
        // updraft grows with height: the first term is m Va sin γa · (dw/dh) ż < 0,
        // and flips with the gradient.
        let a = expected_air_energy_rate_w(M, 10.0, 0.1, [10.0, 0.0, -1.0], [0.0, 0.0, 0.01], 1.0);
        let b = expected_air_energy_rate_w(M, 10.0, 0.1, [10.0, 0.0, -1.0], [0.0, 0.0, -0.01], 1.0);
        let base = M * G_MPS2;
        assert!((a - base - M * 10.0 * 0.1f64.sin() * (-0.01)).abs() < 1e-12);
        assert!((a - base) < 0.0 && (b - base) > 0.0);
    }
}
