//! The simulated world: the aircraft's dynamics and the true thermal field.
//!
//! A plain seeded core ([`Plant`]): each [`Plant::step`] takes the guidance command
//! acting at this tick and returns the tick's [`PlantTruth`], or the reason the run
//! ended ([`RunEnd`]: ground contact, leaving the region, the duration reached).
//!
//! # Aircraft (a 3-DOF point mass flying bank-to-turn)
//! State: NED position, airspeed `Va`, heading `ψ`, bank `φ`, air-relative flight-path
//! angle `γa`, propulsion power `P`. With `L = m g cos γa / cos φ` (quasi-steady lift:
//! the `m Va γ̇a` term is neglected; lift does no work, so the energy balance is
//! unaffected), `D` from the parabolic polar ([`updraft_models::Airframe`]) at that
//! lift, thrust `T = P / Va` along the air velocity:
//!
//! ```text
//! dVa/dt = (T − D)/m − g sin γa − ẇ sin γa      (ẇ: updraft rate along the path)
//! ψ̇      = g tan φ / Va
//! ẋ = Va cos ψ cos γa,  ẏ = Va sin ψ cos γa,  ż = −Va sin γa − w
//! ```
//!
//! The `ẇ` term is the air mass's acceleration `−dW/dt` projected on the air velocity
//! (`ẇ = ∂w/∂x (ẋ − u_T) + ∂w/∂y (ẏ − v_T) + ∂w/∂h ḣ`, with the nearest thermal's
//! drift `u_T, v_T`); it gives the small first term of MODEL.md's `h`. A constant
//! horizontal wind (`thermal_field.wind_*_mps`) adds to the ground velocity `ẋ, ẏ`;
//! the thermals drift at their own velocity (by default the wind's).
//!
//! # Turbulence (`[thermal_field.turbulence]`, off by default)
//! [`updraft_models::DrydenGusts`]: Dryden gusts `g = [gN, gE, gD]` (NED) with the
//! convective boundary layer's intensities and length scales at the aircraft's height,
//! from the nearest thermal's `zi` and `w*`, times `intensity_scale` and
//! `length_scale_gain` ([`updraft_models::GustScales`]). The gust is part of the air
//! the aircraft flies in: it adds to the ground velocity (`ẋ, ẏ, ż` above, so the
//! vertical gust `−gD` adds to the updraft `w`), and the air's acceleration along the
//! air velocity `ê_a = (cos ψ cos γa, sin ψ cos γa, −sin γa)` enters the airspeed rate:
//!
//! ```text
//! dVa/dt = (T − D)/m − g sin γa − ẇ sin γa − (g[k+1] − g[k])/Δt · ê_a
//! ```
//!
//! (the ground velocity is continuous; a gust step is taken up by the airspeed). So
//! the energy balance stays exact: over a step the aircraft's energy changes by
//! `(P − Va D + m g (w − gD) − m Va a_air) Δt`, `a_air` the two air-acceleration terms
//! (tested). The accelerometer reads the aerodynamic and thrust forces only, so the
//! measured Ėa sees the vertical gust as `m g (−gD)`, as on a real aircraft, and not the
//! horizontal gusts' airspeed changes. `PlantTruth::wind_ned_mps` is the whole air
//! velocity (wind, updraft and gust), `gust_ned_mps` the gust alone, and
//! `expected_energy_rate_w` includes the vertical gust in its `m g w` term. The scales
//! of the gust at tick `k + 1` are those at the state of tick `k` (the process is
//! stepped with that state's height and airspeed; a 20 ms lag). The gusts draw from
//! their own stream, derived from the plant's seed ([`TURBULENCE_STREAM`]): with
//! turbulence off nothing is drawn and every figure is bit-identical to a plant
//! without it (tested), and with it on the thermal field's noise is unchanged.
//!
//! Low-level loops (an autopilot, first-order):
//! - bank `φ → φcmd` (clamped to `max_bank_deg`) with `bank_tau_s`;
//! - airspeed by pitch: the demanded `γa` is the one that would give
//!   `dVa/dt = (Va_cmd − Va) / airspeed_tau_s` (clamped to ±[`MAX_GAMMA_DEG`]), and `γa`
//!   follows it with [`GAMMA_TAU_S`] (an overall well-damped airspeed response);
//! - power from the altitude: `P → clamp(Va D + m g ḣd, 0, max_power_w)` with
//!   `ḣd = clamp(`[`ALTITUDE_GAIN_PER_S`]` (h_hold − h), −∞, `[`MAX_CLIMB_MPS`]`)`, with
//!   [`POWER_TAU_S`]. It never brakes: above the hold altitude it glides, so lift is
//!   kept.
//!
//! Angle of attack from the lift coefficient, `α = CL / CLα` (measured from the
//! zero-lift line; `CLα = 2π AR/(AR + 2)`, `AR = 1/(π e k)`, `e` = [`OSWALD_E`]).
//! Pitch from the body-x axis direction: `sin θ = cos α sin γa + sin α cos γa cos φ`.
//! The accelerometer's body-x specific force is `((T − D) cos α + L sin α)/m`.
//!
//! # Integration
//! Explicit Euler at the plant rate, the derivatives taken from the state published at
//! the previous tick (the same values that tick's `PlantTruth` carries), so that the
//! energy bookkeeping of the published messages is exact up to `½ m V̇a² Δt²` per tick
//! (tested: with no thermal and no propulsion the total energy falls by exactly the
//! drag work `Σ Va D Δt` of the published ticks). The lag states use exact discrete
//! first-order steps. Tick 0 is the initial state, no step.
//!
//! # Thermal field
//! [`updraft_models::ThermalField`] with the scenario's thermals, noise (drift,
//! zi and w* walks, Gauss–Markov strength gain), sink (`N` = `sink_thermal_count` or
//! the number of thermals, `A` = the region's area) and `truth_model`; stepped once per
//! tick after the aircraft.

use rand::SeedableRng;
use rand_pcg::Pcg64Mcg;
use updraft_interfaces::{
    Component, GuidanceCommand, Header, MAX_THERMALS, PlantTruth, RunEnd, Scenario, ThermalTruth,
    Tick, UpdraftModel as ScenarioModel, streams,
};
use updraft_models::{
    Airframe, DrydenGusts, FieldNoise, G_MPS2, GustScales, RegionSink, ThermalField, ThermalState,
    UpdraftModel,
    airframe::STALL_SPEED_MARGIN,
    energy::{expected_air_energy_rate_w, total_energy_j},
};

/// Limit of the demanded air-relative flight-path angle, deg.
pub const MAX_GAMMA_DEG: f64 = 20.0;
/// Time constant of the flight-path angle following its demand, s.
pub const GAMMA_TAU_S: f64 = 0.3;
/// Time constant of the motor power, s.
pub const POWER_TAU_S: f64 = 0.2;
/// Altitude-hold gain: demanded climb rate per metre below the hold altitude, 1/s.
pub const ALTITUDE_GAIN_PER_S: f64 = 0.2;
/// Largest climb rate the altitude hold demands, m/s.
pub const MAX_CLIMB_MPS: f64 = 2.0;
/// Oswald efficiency assumed to turn `induced_drag_k` into an aspect ratio (lift slope).
pub const OSWALD_E: f64 = 0.85;
/// The gusts' random stream: their seed is `streams::derive_seed(plant seed, this)`.
pub const TURBULENCE_STREAM: u64 = 0x7475_7262; // "turb"

/// The turbulent air: the gust process and the gust at this tick and the next.
#[derive(Debug, Clone)]
struct Turbulence {
    gusts: DrydenGusts,
    intensity_scale: f64,
    length_scale_gain: f64,
    /// Gust at this tick, NED, m/s.
    now: [f64; 3],
    /// Gust at the next tick, NED, m/s.
    next: [f64; 3],
}

impl Turbulence {
    /// The gust scales at the aircraft's position: the nearest thermal's `zi` and `w*`
    /// (calm air without thermals).
    fn scales(&self, field: &ThermalField, pos_ned_m: [f64; 3]) -> GustScales {
        let nearest = field.thermals.iter().min_by(|a, b| {
            let ra = (pos_ned_m[0] - a.x_m).hypot(pos_ned_m[1] - a.y_m);
            let rb = (pos_ned_m[0] - b.x_m).hypot(pos_ned_m[1] - b.y_m);
            ra.total_cmp(&rb)
        });
        match nearest {
            Some(t) => GustScales::convective(-pos_ned_m[2], t.zi_m, t.wstar_mps)
                .scaled(self.intensity_scale, self.length_scale_gain),
            None => GustScales::CALM,
        }
    }

    /// Moves to the next tick and draws the one after, stepped from the state at
    /// `pos_ned_m` and airspeed `va_mps`.
    fn advance(&mut self, dt_s: f64, field: &ThermalField, pos_ned_m: [f64; 3], va_mps: f64) {
        let scales = self.scales(field, pos_ned_m);
        self.now = self.next;
        self.gusts.step(dt_s, va_mps, &scales);
        self.next = self.gusts.gust_ned_mps(&scales);
    }
}

/// The aircraft's state.
#[derive(Debug, Clone, Copy, PartialEq)]
struct AircraftState {
    pos_ned_m: [f64; 3],
    va_mps: f64,
    psi_rad: f64,
    phi_rad: f64,
    gamma_rad: f64,
    power_w: f64,
}

/// What follows from a state and the field (everything the derivatives need).
#[derive(Debug, Clone, Copy, Default)]
struct Derived {
    w_mps: f64,
    grad: [f64; 3],
    drag_n: f64,
    va_dot_mps2: f64,
    psi_dot_radps: f64,
    vel_ned_mps: [f64; 3],
    alpha_rad: f64,
    theta_rad: f64,
    fx_mps2: f64,
    nearest: usize,
    /// The gust at this state, NED, m/s (zeros without turbulence).
    gust: [f64; 3],
    /// `(r2, wc)` of each thermal at the aircraft's height (they depend on the height
    /// only), from the same evaluation as `w`: the truth's per-thermal figures.
    columns: [(f64, f64); MAX_THERMALS],
}

/// The plant core.
#[derive(Debug, Clone)]
pub struct Plant {
    airframe: Airframe,
    cl_alpha_per_rad: f64,
    hold_altitude_m: f64,
    cruise_airspeed_mps: f64,
    max_bank_rad: f64,
    airspeed_tau_s: f64,
    half_region_m: f64,
    dt_s: f64,
    /// Exact first-order step factors `1 − exp(−Δt/τ)` of the bank, flight-path angle
    /// and power lags (constant: computed once instead of three `exp` per tick).
    lag_bank: f64,
    lag_gamma: f64,
    lag_power: f64,
    plant_hz: f64,
    field: ThermalField,
    /// Constant horizontal wind, north/east, m/s.
    wind_ne_mps: [f64; 2],
    /// Turbulent gusts, if `thermal_field.turbulence` is on.
    turbulence: Option<Turbulence>,
    rng: Pcg64Mcg,
    state: AircraftState,
    derived: Derived,
    /// The last valid command (the initial one: wings level at cruise speed).
    command: (f64, f64),
    tick: u64,
    /// The last tick of the run (`scenario.total_ticks()`).
    last_tick: u64,
    seq: u64,
    rejected_commands: u64,
    ended: Option<RunEnd>,
    /// Σ Va D Δt over the steps taken, J.
    drag_work_j: f64,
    /// Σ P Δt over the steps taken, J.
    propulsion_work_j: f64,
    /// Largest propulsion power, W (0: a pure glider).
    max_power_w: f64,
    /// Derived values and state of the previous tick (for the body rates).
    rates_prev: Option<(Derived, AircraftState)>,
}

fn to_models(m: ScenarioModel) -> UpdraftModel {
    match m {
        ScenarioModel::AllenReference => UpdraftModel::AllenReference,
        ScenarioModel::AllenPrinted => UpdraftModel::AllenPrinted,
        ScenarioModel::Gaussian => UpdraftModel::Gaussian,
    }
}

/// An error building the plant from a scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct PlantError(pub String);

impl std::fmt::Display for PlantError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}
impl std::error::Error for PlantError {}

impl Plant {
    /// Builds the plant from the scenario; `seed` is
    /// `streams::derive_seed(scenario.seed, streams::PLANT)`.
    pub fn new(scenario: &Scenario, seed: u64) -> Result<Self, PlantError> {
        let a = &scenario.aircraft;
        let airframe = Airframe::from_aircraft(a);
        airframe
            .validate()
            .map_err(|e| PlantError(format!("aircraft: {e}")))?;
        let aspect = 1.0 / (std::f64::consts::PI * OSWALD_E * a.induced_drag_k);
        let cl_alpha = 2.0 * std::f64::consts::PI * aspect / (aspect + 2.0);
        let f = &scenario.thermal_field;
        let thermals: Vec<ThermalState> = f.thermals.iter().map(ThermalState::from).collect();
        let sink = if f.sink && !thermals.is_empty() {
            let n = if f.sink_thermal_count > 0 {
                f.sink_thermal_count as f64
            } else {
                thermals.len() as f64
            };
            Some(
                RegionSink::new(n, f.region_size_m * f.region_size_m)
                    .map_err(|e| PlantError(format!("thermal_field sink: {e}")))?,
            )
        } else {
            None
        };
        let mut field = ThermalField::new(thermals, to_models(f.truth_model), sink);
        field.noise = FieldNoise {
            drift_sigma_mps_per_sqrt_s: f.drift_noise_mps_per_sqrt_s,
            zi_walk_sigma_m_per_sqrt_s: f.zi_walk_m_per_sqrt_s,
            wstar_walk_sigma_mps_per_sqrt_s: f.wstar_walk_mps_per_sqrt_s,
            gain_sigma: f.gain_sigma,
            gain_tau_s: f.gain_tau_s,
            ..FieldNoise::NONE
        };
        let state = AircraftState {
            pos_ned_m: [a.start_north_m, a.start_east_m, -a.start_altitude_m],
            va_mps: a.cruise_airspeed_mps,
            psi_rad: a.start_heading_deg.to_radians(),
            phi_rad: 0.0,
            gamma_rad: 0.0,
            power_w: 0.0,
        };
        let mut plant = Self {
            airframe,
            cl_alpha_per_rad: cl_alpha,
            hold_altitude_m: a.hold_altitude_m,
            cruise_airspeed_mps: a.cruise_airspeed_mps,
            max_bank_rad: a.max_bank_deg.to_radians(),
            airspeed_tau_s: a.airspeed_tau_s,
            half_region_m: f.region_size_m / 2.0,
            dt_s: scenario.plant_dt_s(),
            lag_bank: lag(scenario.plant_dt_s(), a.bank_tau_s),
            lag_gamma: lag(scenario.plant_dt_s(), GAMMA_TAU_S),
            lag_power: lag(scenario.plant_dt_s(), POWER_TAU_S),
            plant_hz: scenario.clock.plant_hz,
            field,
            wind_ne_mps: [f.wind_north_mps, f.wind_east_mps],
            turbulence: None,
            rng: Pcg64Mcg::seed_from_u64(seed),
            state,
            derived: Derived::default(),
            command: (0.0, a.cruise_airspeed_mps),
            tick: 0,
            last_tick: scenario.total_ticks(),
            seq: 0,
            rejected_commands: 0,
            ended: None,
            drag_work_j: 0.0,
            propulsion_work_j: 0.0,
            max_power_w: a.max_power_w.max(0.0),
            rates_prev: None,
        };
        if f.turbulence.enabled() {
            let mut t = Turbulence {
                gusts: DrydenGusts::new(streams::derive_seed(seed, TURBULENCE_STREAM)),
                intensity_scale: f.turbulence.intensity_scale,
                length_scale_gain: f.turbulence.length_scale_gain,
                now: [0.0; 3],
                next: [0.0; 3],
            };
            let scales = t.scales(&plant.field, plant.state.pos_ned_m);
            t.next = t.gusts.gust_ned_mps(&scales);
            t.advance(
                plant.dt_s,
                &plant.field,
                plant.state.pos_ned_m,
                plant.state.va_mps,
            );
            plant.turbulence = Some(t);
        }
        // Start in trim: the power and flight-path angle of steady flight at the start.
        plant.derived = plant.derive();
        let trim_power =
            (plant.state.va_mps * plant.derived.drag_n).min(scenario.aircraft.max_power_w.max(0.0));
        if plant.state.pos_ned_m[2] >= -plant.hold_altitude_m - 1e-9 {
            plant.state.power_w = trim_power;
        }
        let sin_g = ((plant.state.power_w / plant.state.va_mps - plant.derived.drag_n)
            / a.mass_kg
            / G_MPS2)
            .clamp(-1.0, 1.0);
        plant.state.gamma_rad = sin_g.asin();
        plant.derived = plant.derive();
        Ok(plant)
    }

    /// The true thermal field.
    pub fn field(&self) -> &ThermalField {
        &self.field
    }

    /// Commands rejected so far (non-finite values).
    pub fn rejected_commands(&self) -> u64 {
        self.rejected_commands
    }

    /// Drag work Σ Va D Δt over the steps taken, J.
    pub fn drag_work_j(&self) -> f64 {
        self.drag_work_j
    }

    /// Propulsion work Σ P Δt over the steps taken, J.
    pub fn propulsion_work_j(&self) -> f64 {
        self.propulsion_work_j
    }

    /// Why the run ended, once it has: after the tick in which the aircraft touched the
    /// ground or left the region, or after tick `scenario.total_ticks()` (that tick is
    /// still returned).
    pub fn ended(&self) -> Option<RunEnd> {
        self.ended
    }

    fn derive(&self) -> Derived {
        let s = &self.state;
        let m = self.airframe.mass_kg;
        let h = -s.pos_ned_m[2];
        let mut columns = [(0.0, 0.0); MAX_THERMALS];
        let fs = self
            .field
            .updraft_at_each(s.pos_ned_m[0], s.pos_ned_m[1], h, |i, p| {
                if let Some(c) = columns.get_mut(i) {
                    *c = (p.r2_m, p.wc_mps);
                }
            });
        let (w, grad) = (fs.w_mps, fs.gradient);
        let (sg, cg) = s.gamma_rad.sin_cos();
        let (sp, cp) = s.psi_rad.sin_cos();
        let va = s.va_mps;
        let mut vel = [
            va * cp * cg + self.wind_ne_mps[0],
            va * sp * cg + self.wind_ne_mps[1],
            -va * sg - w,
        ];
        // With turbulence: the gust moves the aircraft with the air, and its change to
        // the next tick, along the air velocity, is the air's acceleration.
        let gust = self.turbulence.as_ref().map(|t| {
            for (v, g) in vel.iter_mut().zip(t.now) {
                *v += g;
            }
            let rate = |i: usize| (t.next[i] - t.now[i]) / self.dt_s;
            (t.now, (rate(0) * cp + rate(1) * sp) * cg - rate(2) * sg)
        });
        let (ut, vt) = self
            .field
            .thermals
            .get(fs.nearest)
            .map(|t| (t.u_mps, t.v_mps))
            .unwrap_or((0.0, 0.0));
        let wdot = grad[0] * (vel[0] - ut) + grad[1] * (vel[1] - vt) - grad[2] * vel[2];
        let lift = m * G_MPS2 * cg / s.phi_rad.cos();
        let drag = self.airframe.drag_n(va, lift);
        let thrust = s.power_w / va;
        let mut va_dot = (thrust - drag) / m - G_MPS2 * sg - wdot * sg;
        if let Some((_, gust_accel_mps2)) = gust {
            va_dot -= gust_accel_mps2;
        }
        let cl = self.airframe.lift_coefficient(va, lift);
        let alpha = cl / self.cl_alpha_per_rad;
        let (sa, ca) = alpha.sin_cos();
        let theta = (ca * sg + sa * cg * s.phi_rad.cos())
            .clamp(-1.0, 1.0)
            .asin();
        Derived {
            w_mps: w,
            grad,
            drag_n: drag,
            va_dot_mps2: va_dot,
            psi_dot_radps: G_MPS2 * s.phi_rad.tan() / va,
            vel_ned_mps: vel,
            alpha_rad: alpha,
            theta_rad: theta,
            fx_mps2: ((thrust - drag) * ca + lift * sa) / m,
            nearest: fs.nearest,
            gust: gust.map_or([0.0; 3], |(g, _)| g),
            columns,
        }
    }

    /// Produces the next tick. `command`: the guidance command acting at this tick
    /// (`None`: keep the last one; a non-finite one is rejected, counted and the last
    /// one kept). Tick 0 returns the initial state and ignores the command. After the
    /// run has ended, returns the reason again without stepping.
    pub fn step(&mut self, command: Option<&GuidanceCommand>) -> Result<PlantTruth, RunEnd> {
        if let Some(reason) = self.ended {
            return Err(reason);
        }
        if let Some(c) = command {
            if c.bank_cmd_rad.is_finite() && c.airspeed_cmd_mps.is_finite() {
                self.command = (c.bank_cmd_rad, c.airspeed_cmd_mps);
            } else {
                self.rejected_commands += 1;
            }
        }
        if self.tick > 0 {
            self.integrate();
        }
        let truth = self.truth();
        self.tick += 1;
        self.seq += 1;
        let h = -self.state.pos_ned_m[2];
        let p = self.state.pos_ned_m;
        if h <= 0.0 || h.is_nan() {
            self.ended = Some(RunEnd::GroundContact);
        } else if p[0].is_nan()
            || p[1].is_nan()
            || p[0].abs() > self.half_region_m
            || p[1].abs() > self.half_region_m
        {
            self.ended = Some(RunEnd::LeftRegion);
        } else if self.tick > self.last_tick {
            self.ended = Some(RunEnd::DurationReached);
        }
        Ok(truth)
    }

    fn integrate(&mut self) {
        let dt = self.dt_s;
        let d = self.derived;
        let m = self.airframe.mass_kg;
        let s = self.state;
        self.drag_work_j += s.va_mps * d.drag_n * dt;
        self.propulsion_work_j += s.power_w * dt;
        // Demands, from the state the derivatives came from.
        let (bank_cmd, va_cmd) = self.command;
        let stall = self
            .airframe
            .stall_speed_mps(Airframe::load_factor(s.phi_rad));
        let va_cmd = va_cmd.clamp(STALL_SPEED_MARGIN * stall, 3.0 * self.cruise_airspeed_mps);
        let bank_cmd = bank_cmd.clamp(-self.max_bank_rad, self.max_bank_rad);
        let va_dot_d = (va_cmd - s.va_mps) / self.airspeed_tau_s;
        let max_g = MAX_GAMMA_DEG.to_radians();
        let sin_gd = ((s.power_w / s.va_mps - d.drag_n) / m - va_dot_d) / G_MPS2;
        let gamma_d = sin_gd.clamp(-1.0, 1.0).asin().clamp(-max_g, max_g);
        let h = -s.pos_ned_m[2];
        let climb_d = (ALTITUDE_GAIN_PER_S * (self.hold_altitude_m - h)).min(MAX_CLIMB_MPS);
        let power_d = (s.va_mps * d.drag_n + m * G_MPS2 * climb_d).clamp(0.0, self.max_power_w);

        let n = &mut self.state;
        n.pos_ned_m[0] += d.vel_ned_mps[0] * dt;
        n.pos_ned_m[1] += d.vel_ned_mps[1] * dt;
        n.pos_ned_m[2] += d.vel_ned_mps[2] * dt;
        n.va_mps = (s.va_mps + d.va_dot_mps2 * dt).max(1.0);
        n.psi_rad = wrap_pi(s.psi_rad + d.psi_dot_radps * dt);
        n.phi_rad = s.phi_rad + self.lag_bank * (bank_cmd - s.phi_rad);
        n.gamma_rad = s.gamma_rad + self.lag_gamma * (gamma_d - s.gamma_rad);
        n.power_w = s.power_w + self.lag_power * (power_d - s.power_w);
        self.field.step(dt, &mut self.rng);
        if let Some(t) = &mut self.turbulence {
            t.advance(dt, &self.field, n.pos_ned_m, n.va_mps);
        }
        let prev = self.derived;
        self.derived = self.derive();
        self.rates_prev = Some((prev, s));
    }

    fn truth(&self) -> PlantTruth {
        let s = &self.state;
        let d = &self.derived;
        let m = self.airframe.mass_kg;
        // Euler rates from the change since the previous tick.
        let (phi_dot, theta_dot) = match self.rates_prev {
            Some((pd, ps)) => (
                (s.phi_rad - ps.phi_rad) * self.plant_hz,
                (d.theta_rad - pd.theta_rad) * self.plant_hz,
            ),
            None => (0.0, 0.0),
        };
        let psi_dot = d.psi_dot_radps;
        let (sphi, cphi) = s.phi_rad.sin_cos();
        let (sth, cth) = d.theta_rad.sin_cos();
        let body_rates = [
            phi_dot - psi_dot * sth,
            theta_dot * cphi + psi_dot * cth * sphi,
            -theta_dot * sphi + psi_dot * cth * cphi,
        ];
        let mut thermals = [ThermalTruth::default(); MAX_THERMALS];
        // r2 and wc at the aircraft's height: `derive` got them from the field's
        // evaluation at this state and field (what `evaluate` gives at r = 0).
        for (i, t) in self.field.thermals.iter().take(MAX_THERMALS).enumerate() {
            let (r2_m, wc_mps) = d.columns[i];
            thermals[i] = t.truth(r2_m, wc_mps);
        }
        let count = self.field.thermals.len().min(MAX_THERMALS);
        let mut wind_ned_mps = [self.wind_ne_mps[0], self.wind_ne_mps[1], -d.w_mps];
        // The vertical air speed (up) in the observation model's m g w term.
        let mut w_air_mps = d.w_mps;
        if self.turbulence.is_some() {
            for (v, g) in wind_ned_mps.iter_mut().zip(d.gust) {
                *v += g;
            }
            w_air_mps -= d.gust[2];
        }
        PlantTruth {
            header: Header {
                sim_time_ns: (self.tick as f64 * 1e9 / self.plant_hz).round() as u64,
                tick: self.tick,
                seq: self.seq,
            },
            position_ned_m: s.pos_ned_m,
            velocity_ned_mps: d.vel_ned_mps,
            airspeed_mps: s.va_mps,
            gamma_air_rad: s.gamma_rad,
            alpha_rad: d.alpha_rad,
            roll_rad: s.phi_rad,
            pitch_rad: d.theta_rad,
            yaw_rad: s.psi_rad,
            body_rates_radps: body_rates,
            body_x_accel_mps2: d.fx_mps2,
            airspeed_rate_mps2: d.va_dot_mps2,
            power_w: s.power_w,
            drag_n: d.drag_n,
            mass_kg: m,
            total_energy_j: total_energy_j(m, s.pos_ned_m[2], s.va_mps),
            wind_ned_mps,
            gust_ned_mps: d.gust,
            updraft_gradient_per_s: d.grad,
            expected_energy_rate_w: expected_air_energy_rate_w(
                m,
                s.va_mps,
                s.gamma_rad,
                d.vel_ned_mps,
                d.grad,
                w_air_mps,
            ),
            nearest_thermal: if d.nearest < count {
                d.nearest as u32
            } else {
                0
            },
            thermal_count: count as u32,
            thermals,
        }
    }
}

/// Step factor of an exact discrete first-order lag: `1 − exp(−Δt/τ)`.
fn lag(dt_s: f64, tau_s: f64) -> f64 {
    1.0 - (-dt_s / tau_s).exp()
}

fn wrap_pi(a: f64) -> f64 {
    let x = (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU);
    x - std::f64::consts::PI
}

impl Component for Plant {
    /// The guidance command acting at this tick (`None`: keep the last one).
    type Input<'a> = Option<&'a GuidanceCommand>;
    /// The tick's truth, or why the run has ended (see [`Plant::ended`]).
    type Output = Result<PlantTruth, RunEnd>;
    type Error = PlantError;

    fn from_scenario(scenario: &Scenario) -> Result<Self, PlantError> {
        Plant::new(
            scenario,
            streams::derive_seed(scenario.seed, streams::PLANT),
        )
    }
    /// The plant counts its own ticks: `tick` is not read.
    fn step(&mut self, _tick: Tick, command: Option<&GuidanceCommand>) -> Self::Output {
        Plant::step(self, command)
    }
    fn rejected_inputs(&self) -> u64 {
        self.rejected_commands
    }
}
