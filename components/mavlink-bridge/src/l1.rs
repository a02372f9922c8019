//! The simulated autopilot's navigation in GUIDED mode, as ArduPlane flies it: the L1
//! controller's loiter (`AP_L1_Control::update_loiter`, after Park, Deyst and How,
//! AIAA 2004-4900, with a PD law on the circle) about the guided point.
//!
//! Outside the circle the aircraft captures the centre with the L1 law
//! `a = K_L1 V² / L1 sin ν` (`K_L1 = 4 ζ²`, `L1 = ζ T V / π`, ν the angle from the
//! ground velocity to the line to the centre, limited to ±90°); on the circle it
//! follows `a = dir (Kx e + Kv ė + V_t² / max(R/2, R + e))` (`ω = 2π / T`,
//! `Kx = ω²`, `Kv = 2 ζ ω`, `e` the radial distance outside the circle, `V_t` the
//! tangential ground speed), switching where the two demands cross. The bank is
//! `cos θ · atan(a / g)`, limited to the aircraft's bank limit. `T` = [`L1_PERIOD_S`],
//! `ζ` = [`L1_DAMPING`]; with no radius commanded, [`WP_LOITER_RAD_M`].

use updraft_models::G_MPS2;

/// NAVL1_PERIOD, s: tuned for the scenario's small, light aircraft, as ArduPlane's
/// docs advise for agile airframes (its default, 17, turns the passes too wide for it:
/// docs/RESULTS.md).
pub const L1_PERIOD_S: f64 = 12.0;
/// NAVL1_DAMPING (ArduPlane's default).
pub const L1_DAMPING: f64 = 0.75;
/// WP_LOITER_RAD, m: the loiter radius when none is commanded (ArduPlane's default).
pub const WP_LOITER_RAD_M: f64 = 60.0;

/// The L1 loiter controller (it remembers its last ν to avoid indecision when the
/// centre is straight behind).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct L1Loiter {
    period_s: f64,
    damping: f64,
    last_nu: f64,
}

impl Default for L1Loiter {
    fn default() -> Self {
        Self::new(L1_PERIOD_S, L1_DAMPING)
    }
}

fn wrap_pi(a: f64) -> f64 {
    let x = (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU);
    x - std::f64::consts::PI
}

impl L1Loiter {
    pub fn new(period_s: f64, damping: f64) -> Self {
        Self {
            period_s,
            damping,
            last_nu: 0.0,
        }
    }

    /// The lateral acceleration demand (m/s², positive: turn right) to loiter about
    /// `centre` (north/east, m) at `radius_m`, `direction` +1 clockwise, −1
    /// counter-clockwise, from the position `pos`, the ground velocity `vel` (north/east,
    /// m/s) and the yaw (rad; used when the velocity gives no direction).
    pub fn lateral_accel(
        &mut self,
        pos: [f64; 2],
        vel: [f64; 2],
        yaw: f64,
        centre: [f64; 2],
        radius_m: f64,
        direction: i8,
    ) -> f64 {
        let dir = if direction < 0 { -1.0 } else { 1.0 };
        let omega = std::f64::consts::TAU / self.period_s;
        let kx = omega * omega;
        let kv = 2.0 * self.damping * omega;
        let k_l1 = 4.0 * self.damping * self.damping;
        let speed = vel[0].hypot(vel[1]).max(1.0);
        let l1_dist = self.damping * self.period_s * speed / std::f64::consts::PI;
        // From the centre to the aircraft.
        let a = [pos[0] - centre[0], pos[1] - centre[1]];
        let dist = a[0].hypot(a[1]);
        let unit = if dist > 0.1 {
            [a[0] / dist, a[1] / dist]
        } else if vel[0].hypot(vel[1]) >= 0.1 {
            let v = vel[0].hypot(vel[1]);
            [vel[0] / v, vel[1] / v]
        } else {
            [yaw.cos(), yaw.sin()]
        };
        // Across and along the radial line inbound to the centre.
        let xtrack_vel = unit[0] * vel[1] - unit[1] * vel[0];
        let ltrack_vel = -(vel[0] * unit[0] + vel[1] * unit[1]);
        let mut nu = xtrack_vel.atan2(ltrack_vel);
        // Indecision: pointing away from the centre, ν near ±180° and flipping sign.
        let bearing_to_centre = (-a[1]).atan2(-a[0]);
        let limit = 0.9 * std::f64::consts::PI;
        if nu.abs() > limit
            && self.last_nu.abs() > limit
            && wrap_pi(bearing_to_centre - yaw).abs() > 120f64.to_radians()
            && nu * self.last_nu < 0.0
        {
            nu = self.last_nu;
        }
        self.last_nu = nu;
        let nu = nu.clamp(-std::f64::consts::FRAC_PI_2, std::f64::consts::FRAC_PI_2);
        let capture = k_l1 * speed * speed / l1_dist * nu.sin();
        let err = dist - radius_m;
        let radial_out = -ltrack_vel;
        let mut pd = err * kx + radial_out * kv;
        let tangential = xtrack_vel * dir;
        if ltrack_vel < 0.0 && tangential < 0.0 {
            pd = pd.max(0.0);
        }
        let centripetal = tangential * tangential / (0.5 * radius_m).max(radius_m + err);
        let circle = dir * (pd + centripetal);
        if err > 0.0 && dir * capture < dir * circle {
            capture
        } else {
            circle
        }
    }
}

/// The bank demand of a lateral acceleration, rad: `cos θ · atan(a / g)`, limited to
/// ±`max_bank_rad`.
pub fn bank_for_accel(accel_mps2: f64, pitch_rad: f64, max_bank_rad: f64) -> f64 {
    (pitch_rad.cos() * (accel_mps2 / G_MPS2).atan()).clamp(-max_bank_rad, max_bank_rad)
}
