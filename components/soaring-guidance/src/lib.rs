//! Soaring guidance: what the autopilot is asked to do, tick by tick.
//!
//! A plain seeded core ([`Guidance`]): it takes the tick's [`NavState`] (where the
//! autopilot thinks it is), the [`ThermalEstimate`] when one arrives, and — only in the
//! paper's set-up, `random-passes` with `target = truth` — the [`PlantTruth`] for the
//! true thermal centre; it returns one [`GuidanceCommand`] per tick (bank and airspeed
//! demands for the autopilot).
//!
//! Modes (`guidance.mode`):
//! - `random-passes` (the paper): waypoints drawn uniformly in a square grid of side
//!   `grid_size_m` centred on the target (true or estimated centre) and moving with
//!   it, so the aircraft crosses the thermal in random directions. A waypoint is
//!   replaced when reached (within `waypoint_radius_m`) or after
//!   [`WAYPOINT_TIMEOUT_S`] (a waypoint inside the turn circle could otherwise be
//!   orbited for ever).
//! - `centring`: circle the estimated centre, clockwise (right bank), at the radius
//!   that maximises the expected climb rate `w(R) - sink(R)` over the estimate's
//!   thermal at the aircraft's height (updraft from the filter's observation model,
//!   sink from the airframe's polar at the bank `atan(Va² / (g R))`), unless
//!   `orbit_radius_m` fixes it.
//! - `auto`: random passes until the estimate's trust reaches `trust_enter`, centring
//!   while it stays at or above `trust_exit`, back to passes when it drops.
//! - `soar`: the soaring state machine ([`soar`]): search, detect, identify, centre,
//!   leave, each state and the reason of its last transition in the command. It also
//!   reads the tick's `EnergyRate` (the lift trigger's netto). With `target = truth`
//!   it is the *oracle*: the estimate replaced, every tick, by the true thermal
//!   nearest to the aircraft (trust 1), the reference of what the loop could climb.
//!
//! Lateral law: the demanded course `ψd` (to the waypoint, or the orbit's tangent with
//! a radial correction) gives a turn-rate demand `K (ψd − ψ)`, K = [`HEADING_GAIN_PER_S`],
//! turned into a coordinated bank `atan(Va ψ̇ / g)` (plus the orbit's feed-forward),
//! limited to `aircraft.max_bank_deg`.

pub mod soar;

use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;
use updraft_interfaces::{
    EnergyRate, GuidanceCommand, GuidanceMode, GuidanceTarget, Header, NavState, PlantTruth,
    Scenario, ThermalEstimate, UpdraftModel as ScenarioModel, ardusoar, guidance_code, soar_state,
};
use updraft_models::lift::ardusoar_thermalling_sink_mps;
use updraft_models::{G_MPS2, LiftTrigger, ThermalGains, UpdraftModel};

/// A waypoint not reached within this time is replaced, s.
pub const WAYPOINT_TIMEOUT_S: f64 = 30.0;
/// Course-error gain of the lateral law, 1/s.
pub const HEADING_GAIN_PER_S: f64 = 1.0;
/// Gain of the orbit's radial correction: the course turns by `atan(k (d − R) / R)`.
pub const ORBIT_RADIAL_GAIN: f64 = 2.0;
/// Bank margin kept below the bank limit when choosing the orbit radius, deg (room for
/// the radial correction).
pub const ORBIT_BANK_MARGIN_DEG: f64 = 8.0;

/// The guidance core.
#[derive(Debug, Clone)]
pub struct Guidance {
    mode: GuidanceMode,
    target_kind: GuidanceTarget,
    grid_size_m: f64,
    waypoint_radius_m: f64,
    fixed_orbit_radius_m: f64,
    trust_enter: f64,
    trust_exit: f64,
    cruise_airspeed_mps: f64,
    /// Airspeed in the soaring machine's search state, m/s (the cruise airspeed unless
    /// `guidance.soar.search_airspeed_mps` sets it).
    search_airspeed_mps: f64,
    max_bank_rad: f64,
    observation_model: UpdraftModel,
    airframe: SinkPolar,
    dt_s: f64,
    rng: Pcg64Mcg,
    /// Waypoint offset from the grid centre, north/east, m.
    offset_ne_m: Option<[f64; 2]>,
    waypoint_age_s: f64,
    /// Latest estimate received.
    estimate: Option<ThermalEstimate>,
    /// Orbit radius chosen for the latest estimate, m (stale while
    /// `orbit_pending_h_m` is set).
    orbit_radius_m: f64,
    /// Height at which the latest estimate arrived, while its orbit radius is not yet
    /// chosen: the search (25 updraft evaluations) runs only when the radius is used.
    orbit_pending_h_m: Option<f64>,
    centring: bool,
    last_nav: Option<NavState>,
    last_truth_centre: Option<[f64; 2]>,
    /// The soaring state machine (`mode = soar`).
    soar: Option<soar::SoarMachine>,
    /// The oracle's estimate of the tick (`mode = soar`, `target = truth`).
    oracle: Option<ThermalEstimate>,
    seq: u64,
    rejected_inputs: u64,
}

/// The airframe's sink rate in a coordinated turn, from the parabolic polar.
#[derive(Debug, Clone, Copy)]
struct SinkPolar {
    mass_kg: f64,
    wing_area_m2: f64,
    rho: f64,
    cd0: f64,
    k: f64,
}

impl SinkPolar {
    /// Still-air sink rate at airspeed `va` and bank `phi`, m/s (positive down).
    fn sink_mps(&self, va: f64, phi: f64) -> f64 {
        let q = 0.5 * self.rho * va * va;
        let cl = self.mass_kg * G_MPS2 / (phi.cos() * q * self.wing_area_m2);
        let cd = self.cd0 + self.k * cl * cl;
        q * self.wing_area_m2 * cd * va / (self.mass_kg * G_MPS2)
    }
}

fn convert_model(m: ScenarioModel) -> UpdraftModel {
    match m {
        ScenarioModel::AllenReference => UpdraftModel::AllenReference,
        ScenarioModel::AllenPrinted => UpdraftModel::AllenPrinted,
        ScenarioModel::Gaussian => UpdraftModel::Gaussian,
    }
}

fn wrap_pi(a: f64) -> f64 {
    let mut x = a % std::f64::consts::TAU;
    if x > std::f64::consts::PI {
        x -= std::f64::consts::TAU;
    } else if x < -std::f64::consts::PI {
        x += std::f64::consts::TAU;
    }
    x
}

fn finite_nav(n: &NavState) -> bool {
    n.position_ned_m.iter().all(|v| v.is_finite())
        && n.velocity_ned_mps.iter().all(|v| v.is_finite())
        && n.euler_rad.iter().all(|v| v.is_finite())
}

impl Guidance {
    /// Builds the core from the scenario; `seed` is
    /// `streams::derive_seed(scenario.seed, streams::GUIDANCE)`.
    pub fn new(scenario: &Scenario, seed: u64) -> Self {
        let g = &scenario.guidance;
        let a = &scenario.aircraft;
        let ardusoar_rules =
            g.mode == GuidanceMode::Soar && g.soar.rules.is_ardusoar(scenario.filter.kind);
        Self {
            mode: g.mode,
            target_kind: g.target,
            grid_size_m: g.grid_size_m,
            waypoint_radius_m: g.waypoint_radius_m,
            fixed_orbit_radius_m: if ardusoar_rules && g.orbit_radius_m <= 0.0 {
                ardusoar::LOITER_RADIUS_M
            } else {
                g.orbit_radius_m
            },
            trust_enter: g.trust_enter,
            trust_exit: g.trust_exit,
            cruise_airspeed_mps: a.cruise_airspeed_mps,
            search_airspeed_mps: if g.soar.search_airspeed_mps > 0.0 {
                g.soar.search_airspeed_mps
            } else {
                a.cruise_airspeed_mps
            },
            max_bank_rad: a.max_bank_deg.to_radians(),
            observation_model: convert_model(scenario.filter.observation_model),
            airframe: SinkPolar {
                mass_kg: a.mass_kg,
                wing_area_m2: a.wing_area_m2,
                rho: a.air_density_kgpm3,
                cd0: a.cd0,
                k: a.induced_drag_k,
            },
            dt_s: scenario.plant_dt_s(),
            rng: Pcg64Mcg::seed_from_u64(seed),
            offset_ne_m: None,
            waypoint_age_s: 0.0,
            estimate: None,
            orbit_radius_m: 0.0,
            orbit_pending_h_m: None,
            centring: g.mode == GuidanceMode::Centring,
            last_nav: None,
            last_truth_centre: None,
            soar: (g.mode == GuidanceMode::Soar).then(|| {
                let m = soar::SoarMachine::new(
                    &g.soar,
                    g.trust_enter,
                    g.trust_exit,
                    scenario.thermal_field.region_size_m,
                    LiftTrigger::for_scenario(scenario),
                );
                if ardusoar_rules {
                    m.with_ardusoar_rules(
                        ardusoar_thermalling_sink_mps(scenario),
                        a.cruise_airspeed_mps,
                    )
                } else {
                    m
                }
            }),
            oracle: None,
            seq: 0,
            rejected_inputs: 0,
        }
    }

    /// The soaring state machine (`mode = soar`).
    pub fn soar(&self) -> Option<&soar::SoarMachine> {
        self.soar.as_ref()
    }

    /// Whether guidance runs degraded: the soaring state machine's estimator is silent.
    pub fn degraded(&self) -> bool {
        self.soar.as_ref().is_some_and(|m| m.estimator_silent())
    }

    /// Folds in the tick's `EnergyRate` (the soaring state machine's lift trigger;
    /// nothing in the other modes). A non-finite netto is counted and ignored.
    pub fn energy(&mut self, e: &EnergyRate) {
        let pos = self
            .last_nav
            .map(|n| [n.position_ned_m[0], n.position_ned_m[1]])
            .unwrap_or([0.0; 2]);
        if let Some(m) = &mut self.soar {
            if e.netto_mps.is_finite() {
                m.netto(e.netto_mps, e.header.sim_time_ns, pos);
            } else {
                self.rejected_inputs += 1;
            }
        }
    }

    /// Inputs rejected so far (non-finite navigation state or estimate).
    pub fn rejected_inputs(&self) -> u64 {
        self.rejected_inputs
    }

    /// Whether the core is currently centring.
    pub fn is_centring(&self) -> bool {
        self.centring
    }

    /// The orbit radius the core would fly now, m (0 before any estimate).
    pub fn orbit_radius_m(&self) -> f64 {
        match self.orbit_pending_h_m {
            Some(h) => self.orbit_radius_for(h).unwrap_or(self.orbit_radius_m),
            None => self.orbit_radius_m,
        }
    }

    /// Handles one tick. `nav`: the tick's navigation state (`None` after a dropout: the
    /// last one is reused); `estimate`: a new estimate, if the filter produced one this
    /// tick; `truth`: the tick's plant truth, read only for the true thermal centre when
    /// `target = truth`. Returns the command for the tick `tick` at `sim_time_ns`.
    pub fn step(
        &mut self,
        tick: u64,
        sim_time_ns: u64,
        nav: Option<&NavState>,
        truth: Option<&PlantTruth>,
        estimate: Option<&ThermalEstimate>,
    ) -> GuidanceCommand {
        if let Some(n) = nav {
            if finite_nav(n) {
                self.last_nav = Some(*n);
            } else {
                self.rejected_inputs += 1;
            }
        }
        if let Some(e) = estimate {
            let ok = e.state_mean.iter().all(|v| v.is_finite())
                && e.trust.is_finite()
                && e.r2_m.is_finite();
            if ok {
                self.estimate = Some(*e);
                if let Some(m) = &mut self.soar
                    && self.target_kind == GuidanceTarget::Estimate
                {
                    m.estimate_arrived(sim_time_ns);
                }
                // The radius is chosen for this estimate at this height, when needed.
                self.orbit_pending_h_m =
                    Some(self.last_nav.map(|n| -n.position_ned_m[2]).unwrap_or(0.0));
            } else {
                self.rejected_inputs += 1;
            }
        }
        if self.soar.is_some() {
            if let (Some(t), Some(n)) = (truth, self.last_nav) {
                self.oracle = oracle_estimate(t, [n.position_ned_m[0], n.position_ned_m[1]]);
            }
            return self.step_soar(tick, sim_time_ns);
        }
        if let Some(t) = truth
            && t.thermal_count > 0
        {
            let th = &t.thermals[(t.nearest_thermal as usize).min(t.thermal_count as usize - 1)];
            if th.x_m.is_finite() && th.y_m.is_finite() {
                self.last_truth_centre = Some([th.x_m, th.y_m]);
            }
        }
        self.update_mode();

        let header = self.next_header(tick, sim_time_ns);
        let mut cmd = GuidanceCommand {
            header,
            mode: if self.centring {
                guidance_code::CENTRING
            } else {
                guidance_code::RANDOM_PASSES
            },
            bank_cmd_rad: 0.0,
            airspeed_cmd_mps: self.cruise_airspeed_mps,
            target_ne_m: [0.0; 2],
            orbit_radius_m: 0.0,
            ..Default::default()
        };
        let Some(nav) = self.last_nav else {
            return cmd; // nothing known yet: wings level at cruise speed
        };
        let pos = [nav.position_ned_m[0], nav.position_ned_m[1]];
        let vel = [nav.velocity_ned_mps[0], nav.velocity_ned_mps[1]];
        let psi = nav.euler_rad[2];
        let (course_d, feed_forward_rate) = if self.centring {
            let e = self.estimate.expect("centring only with an estimate");
            self.orbit(&mut cmd, pos, &e)
        } else {
            let centre = self.grid_centre(pos);
            if self.offset_ne_m.is_none() {
                self.new_waypoint();
            }
            let mut off = self.offset_ne_m.expect("just drawn");
            let mut wp = [centre[0] + off[0], centre[1] + off[1]];
            let reached = (wp[0] - pos[0]).hypot(wp[1] - pos[1]) <= self.waypoint_radius_m;
            if reached || self.waypoint_age_s >= WAYPOINT_TIMEOUT_S {
                self.new_waypoint();
                off = self.offset_ne_m.expect("just drawn");
                wp = [centre[0] + off[0], centre[1] + off[1]];
            }
            self.waypoint_age_s += self.dt_s;
            cmd.target_ne_m = wp;
            ((wp[1] - pos[1]).atan2(wp[0] - pos[0]), 0.0)
        };
        cmd.bank_cmd_rad = self.bank_for(
            self.cruise_airspeed_mps,
            vel,
            psi,
            course_d,
            feed_forward_rate,
        );
        cmd
    }

    /// The lateral law: the bank for the demanded course `course_d` (rad) and
    /// feed-forward turn rate (rad/s) at airspeed `va` (m/s), from the ground velocity
    /// `vel` (or the yaw `psi` when slow).
    fn bank_for(
        &self,
        va: f64,
        vel: [f64; 2],
        psi: f64,
        course_d: f64,
        feed_forward_rate: f64,
    ) -> f64 {
        // Heading: the ground course when moving, else the nav yaw.
        let heading = if vel[0].hypot(vel[1]) > 1.0 {
            vel[1].atan2(vel[0])
        } else {
            psi
        };
        let err = wrap_pi(course_d - heading);
        let rate = feed_forward_rate + HEADING_GAIN_PER_S * err;
        let bank = (va * rate / G_MPS2).atan();
        bank.clamp(-self.max_bank_rad, self.max_bank_rad)
    }

    /// The orbit of estimate `e` from `pos`: the demanded course and the feed-forward
    /// turn rate; fills the command's target and radius.
    fn orbit(
        &mut self,
        cmd: &mut GuidanceCommand,
        pos: [f64; 2],
        e: &ThermalEstimate,
    ) -> (f64, f64) {
        let va = self.cruise_airspeed_mps;
        let c = [e.state_mean[0], e.state_mean[1]];
        if let Some(h) = self.orbit_pending_h_m.take()
            && let Some(r) = self.orbit_radius_for(h)
        {
            self.orbit_radius_m = r;
        }
        let r = self.orbit_radius_m;
        cmd.target_ne_m = c;
        cmd.orbit_radius_m = r;
        let dn = pos[0] - c[0];
        let de = pos[1] - c[1];
        let d = dn.hypot(de);
        let bearing = de.atan2(dn); // from centre to aircraft
        // Clockwise orbit: tangent course = bearing + 90°; fly inwards when outside.
        let corr = (ORBIT_RADIAL_GAIN * (d - r) / r).atan();
        let course = bearing + std::f64::consts::FRAC_PI_2 + corr;
        (course, va / r)
    }

    /// The header of the next command (its sequence number taken).
    fn next_header(&mut self, tick: u64, sim_time_ns: u64) -> Header {
        self.seq += 1;
        Header {
            sim_time_ns,
            tick,
            seq: self.seq - 1,
        }
    }

    /// One tick of the soaring state machine (`mode = soar`).
    fn step_soar(&mut self, tick: u64, sim_time_ns: u64) -> GuidanceCommand {
        let header = self.next_header(tick, sim_time_ns);
        let mut cmd = GuidanceCommand {
            header,
            mode: guidance_code::SOAR,
            airspeed_cmd_mps: self.cruise_airspeed_mps,
            ..Default::default()
        };
        let oracle = self.target_kind == GuidanceTarget::Truth;
        if oracle {
            if let Some(o) = self.oracle {
                if self.estimate.map(|e| [e.state_mean[0], e.state_mean[1]])
                    != Some([o.state_mean[0], o.state_mean[1]])
                {
                    self.orbit_pending_h_m =
                        Some(self.last_nav.map(|n| -n.position_ned_m[2]).unwrap_or(0.0));
                }
                self.estimate = Some(o);
            }
            if let Some(m) = &mut self.soar {
                m.estimate_arrived(sim_time_ns);
            }
        }
        let Some(nav) = self.last_nav else {
            let m = self.soar.as_ref().expect("soar mode");
            cmd.state = m.state();
            return cmd;
        };
        let pos = [nav.position_ned_m[0], nav.position_ned_m[1]];
        let vel = [nav.velocity_ned_mps[0], nav.velocity_ned_mps[1]];
        let h = -nav.position_ned_m[2];
        let estimate = self.estimate;
        let dt = self.dt_s;
        let m = self.soar.as_mut().expect("soar mode");
        let steer = m.tick(sim_time_ns, pos, h, estimate.as_ref(), dt, &mut self.rng);
        cmd.state = m.state();
        cmd.reason = m.reason();
        cmd.state_since_ns = m.since_ns();
        cmd.remembered_thermals = m.remembered().len() as u32;
        cmd.estimator_silent = m.estimator_silent();
        let (course, ff) = match steer {
            soar::Steer::To(wp) => {
                cmd.target_ne_m = wp;
                ((wp[1] - pos[1]).atan2(wp[0] - pos[0]), 0.0)
            }
            soar::Steer::Orbit => {
                let e = estimate.expect("the machine orbits only with an estimate");
                self.orbit(&mut cmd, pos, &e)
            }
        };
        if cmd.state == soar_state::SEARCH {
            cmd.airspeed_cmd_mps = self.search_airspeed_mps;
        }
        cmd.bank_cmd_rad = self.bank_for(cmd.airspeed_cmd_mps, vel, nav.euler_rad[2], course, ff);
        cmd
    }

    fn grid_centre(&self, pos: [f64; 2]) -> [f64; 2] {
        match self.target_kind {
            GuidanceTarget::Truth => self.last_truth_centre,
            GuidanceTarget::Estimate => self.estimate.map(|e| [e.state_mean[0], e.state_mean[1]]),
        }
        .unwrap_or(pos)
    }

    fn new_waypoint(&mut self) {
        let half = self.grid_size_m / 2.0;
        let n = self.rng.random_range(-half..=half);
        let e = self.rng.random_range(-half..=half);
        self.offset_ne_m = Some([n, e]);
        self.waypoint_age_s = 0.0;
    }

    fn update_mode(&mut self) {
        let trust = self.estimate.map(|e| e.trust);
        self.centring = match (self.mode, trust) {
            (GuidanceMode::RandomPasses | GuidanceMode::Soar, _) | (_, None) => false,
            (GuidanceMode::Centring, Some(_)) => true,
            (GuidanceMode::Auto, Some(t)) => {
                if self.centring {
                    t >= self.trust_exit
                } else {
                    t >= self.trust_enter
                }
            }
        };
        if self.centring {
            // Restart passes with a fresh waypoint when we come back to them.
            self.offset_ne_m = None;
        }
    }

    /// Orbit radius for the latest estimate: the fixed one, or the best expected climb
    /// over a search of radii between the tightest turn the bank limit (less a margin)
    /// allows and 1.5 r2 (the updraft from the observation model, or a Gaussian
    /// `wc exp(−(r/r2)²)` for an estimate without zi and w*).
    /// `None` (keep the last radius) without an estimate. `h`: the height at which
    /// the estimate arrived.
    fn orbit_radius_for(&self, h: f64) -> Option<f64> {
        let va = self.cruise_airspeed_mps;
        let bank_max = (self.max_bank_rad - ORBIT_BANK_MARGIN_DEG.to_radians()).max(0.1);
        let r_min = va * va / (G_MPS2 * bank_max.tan());
        if self.fixed_orbit_radius_m > 0.0 {
            return Some(self.fixed_orbit_radius_m.max(r_min));
        }
        let e = self.estimate?;
        let zi = e.state_mean[4].max(1.0);
        let wstar = e.state_mean[5].max(0.0);
        let r2 = if e.r2_m > 0.0 { e.r2_m } else { 50.0 };
        let r_max = (1.5 * r2).max(r_min);
        // An estimate without a mixing layer (the EKF, the centroid: zi = w* = 0) is
        // read as a Gaussian of its centre updraft and radius.
        let gaussian = e.state_mean[4] <= 0.0 || e.state_mean[5] <= 0.0;
        const STEPS: usize = 24;
        let mut best = (f64::NEG_INFINITY, r_min);
        for i in 0..=STEPS {
            let r = r_min + (r_max - r_min) * i as f64 / STEPS as f64;
            let w = if gaussian {
                e.wc_mps.max(0.0) * (-(r / r2).powi(2)).exp()
            } else {
                updraft_models::evaluate(
                    self.observation_model,
                    r,
                    h,
                    zi,
                    wstar,
                    ThermalGains::UNIT,
                    None,
                )
                .w_mps
            };
            let phi = (va * va / (G_MPS2 * r)).atan();
            let climb = w - self.airframe.sink_mps(va, phi);
            if climb > best.0 {
                best = (climb, r);
            }
        }
        Some(best.1)
    }
}

/// The oracle's estimate: the true thermal nearest to the aircraft at `pos` of those
/// that exist now (strength gain > 0), as an estimate of trust 1; `None` without one.
pub fn oracle_estimate(t: &PlantTruth, pos: [f64; 2]) -> Option<ThermalEstimate> {
    let n = (t.thermal_count as usize).min(t.thermals.len());
    let th = t.thermals[..n]
        .iter()
        .filter(|th| th.strength_gain > 0.0 && th.x_m.is_finite() && th.y_m.is_finite())
        .min_by(|a, b| {
            (a.x_m - pos[0])
                .hypot(a.y_m - pos[1])
                .total_cmp(&(b.x_m - pos[0]).hypot(b.y_m - pos[1]))
        })?;
    Some(ThermalEstimate {
        header: t.header,
        state_mean: [th.x_m, th.y_m, th.u_mps, th.v_mps, th.zi_m, th.wstar_mps],
        r2_m: th.r2_m,
        wc_mps: th.wc_mps,
        strength_mps: th.wc_mps,
        trust: 1.0,
        locked: true,
        ..Default::default()
    })
}

/// What guidance takes at one tick.
#[derive(Debug, Clone, Copy, Default)]
pub struct GuidanceInput<'a> {
    /// The tick's navigation state (`None` after a dropout: the last one is reused).
    pub nav: Option<&'a NavState>,
    /// The tick's plant truth; read only when `guidance.target = truth`.
    pub truth: Option<&'a PlantTruth>,
    /// A new estimate, if the estimator produced one this tick.
    pub estimate: Option<&'a ThermalEstimate>,
    /// The tick's `EnergyRate`, if one was published (read by the soaring state
    /// machine's lift trigger only).
    pub energy: Option<&'a EnergyRate>,
}

impl updraft_interfaces::Component for Guidance {
    type Input<'a> = GuidanceInput<'a>;
    /// The command of the tick (it acts on the plant `command_latency_ticks` later).
    type Output = GuidanceCommand;
    type Error = std::convert::Infallible;

    fn from_scenario(scenario: &Scenario) -> Result<Self, Self::Error> {
        let seed = updraft_interfaces::streams::derive_seed(
            scenario.seed,
            updraft_interfaces::streams::GUIDANCE,
        );
        Ok(Guidance::new(scenario, seed))
    }
    fn step(
        &mut self,
        tick: updraft_interfaces::Tick,
        input: GuidanceInput<'_>,
    ) -> GuidanceCommand {
        let truth = input
            .truth
            .filter(|_| self.target_kind == GuidanceTarget::Truth);
        if let Some(n) = input.nav
            && finite_nav(n)
        {
            self.last_nav = Some(*n);
        }
        if let Some(e) = input.energy {
            self.energy(e);
        }
        Guidance::step(
            self,
            tick.index,
            tick.sim_time_ns,
            input.nav,
            truth,
            input.estimate,
        )
    }
    fn rejected_inputs(&self) -> u64 {
        Guidance::rejected_inputs(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use updraft_interfaces::physics::{WSTAR_MEAN_MPS, ZI_MEAN_M};
    use updraft_interfaces::streams;

    fn nav_at(n: f64, e: f64, vn: f64, ve: f64) -> NavState {
        NavState {
            position_ned_m: [n, e, -300.0],
            velocity_ned_mps: [vn, ve, 0.0],
            euler_rad: [0.0, 0.0, ve.atan2(vn)],
            ..Default::default()
        }
    }

    #[test]
    fn waypoints_lie_in_the_grid_around_the_truth() {
        let s = Scenario::default();
        let mut g = Guidance::new(&s, streams::derive_seed(s.seed, streams::GUIDANCE));
        let mut truth = PlantTruth {
            thermal_count: 1,
            ..Default::default()
        };
        truth.thermals[0].x_m = 500.0;
        truth.thermals[0].y_m = -200.0;
        for k in 0..20_000u64 {
            // An aircraft hopping around so waypoints get reached and time out.
            let a = k as f64 * 0.37;
            let nav = nav_at(500.0 + 60.0 * a.cos(), -200.0 + 60.0 * a.sin(), 12.0, 0.0);
            let c = g.step(k, k * 20_000_000, Some(&nav), Some(&truth), None);
            assert!(
                (c.target_ne_m[0] - 500.0).abs() <= 50.0,
                "{:?}",
                c.target_ne_m
            );
            assert!(
                (c.target_ne_m[1] + 200.0).abs() <= 50.0,
                "{:?}",
                c.target_ne_m
            );
            assert!(c.bank_cmd_rad.abs() <= 45f64.to_radians() + 1e-12);
        }
    }

    #[test]
    fn auto_switches_on_trust_with_hysteresis() {
        let mut s = Scenario::default();
        s.guidance.mode = GuidanceMode::Auto;
        let mut g = Guidance::new(&s, 7);
        let nav = nav_at(0.0, 0.0, 12.0, 0.0);
        let mut est = ThermalEstimate {
            state_mean: [30.0, 0.0, 0.0, 0.0, ZI_MEAN_M, WSTAR_MEAN_MPS],
            r2_m: 80.0,
            trust: 0.6,
            ..Default::default()
        };
        let c = g.step(0, 0, Some(&nav), None, Some(&est));
        assert_eq!(c.mode, guidance_code::RANDOM_PASSES);
        est.trust = 0.85;
        let c = g.step(1, 0, Some(&nav), None, Some(&est));
        assert_eq!(c.mode, guidance_code::CENTRING);
        assert!(
            c.orbit_radius_m > 10.0 && c.orbit_radius_m < 120.0,
            "{}",
            c.orbit_radius_m
        );
        est.trust = 0.6; // between exit and enter: stays
        let c = g.step(2, 0, Some(&nav), None, Some(&est));
        assert_eq!(c.mode, guidance_code::CENTRING);
        est.trust = 0.4;
        let c = g.step(3, 0, Some(&nav), None, Some(&est));
        assert_eq!(c.mode, guidance_code::RANDOM_PASSES);
    }

    #[test]
    fn orbit_radius_beats_the_tightest_turn_in_a_wide_thermal() {
        let mut s = Scenario::default();
        s.guidance.mode = GuidanceMode::Centring;
        let mut g = Guidance::new(&s, 1);
        let nav = nav_at(0.0, 0.0, 12.0, 0.0);
        g.step(0, 0, Some(&nav), None, None);
        let est = ThermalEstimate {
            state_mean: [0.0, 0.0, 0.0, 0.0, ZI_MEAN_M, WSTAR_MEAN_MPS],
            r2_m: 81.0,
            trust: 0.9,
            ..Default::default()
        };
        let c = g.step(1, 0, Some(&nav), None, Some(&est));
        let r_min = 144.0 / (G_MPS2 * (37f64).to_radians().tan());
        assert!(c.orbit_radius_m >= r_min - 1e-9);
        assert!(c.orbit_radius_m < 81.0, "{}", c.orbit_radius_m);
        // Clockwise orbit: at the centre's north, the aircraft flying east is on course.
        let on_orbit = nav_at(c.orbit_radius_m, 0.0, 0.0, 12.0);
        let c2 = g.step(2, 0, Some(&on_orbit), None, None);
        let ff = (144.0 / (G_MPS2 * c.orbit_radius_m)).atan();
        assert!(
            (c2.bank_cmd_rad - ff).abs() < 1e-6,
            "{} vs {ff}",
            c2.bank_cmd_rad
        );
    }

    /// 20 s of the soar machine at 50 Hz, in lift (netto 2 m/s) from the first tick,
    /// with a trusted estimate at 5 Hz for the first 10 s and none after: the guidance
    /// and every command.
    fn fly_soar(s: &Scenario) -> (Guidance, Vec<GuidanceCommand>) {
        use updraft_interfaces::{Component, Tick};
        let mut g = Guidance::from_scenario(s).unwrap();
        let nav = nav_at(0.0, 0.0, 12.0, 0.0);
        let mut est = ThermalEstimate {
            state_mean: [20.0, 0.0, 0.0, 0.0, ZI_MEAN_M, WSTAR_MEAN_MPS],
            r2_m: 80.0,
            wc_mps: 2.0,
            trust: 0.9,
            ..Default::default()
        };
        let mut commands = vec![];
        for k in 0..1000u64 {
            let t = k * 20_000_000;
            let energy = EnergyRate {
                header: Header {
                    sim_time_ns: t,
                    tick: k,
                    seq: k,
                },
                netto_mps: 2.0,
                ..Default::default()
            };
            est.header.sim_time_ns = t;
            let e = (k % 10 == 0 && k < 500).then_some(&est);
            let input = GuidanceInput {
                nav: Some(&nav),
                truth: None,
                estimate: e,
                energy: Some(&energy),
            };
            let tick = Tick {
                index: k,
                sim_time_ns: t,
            };
            commands.push(Component::step(&mut g, tick, input));
        }
        (g, commands)
    }

    fn soar_scenario() -> Scenario {
        let mut s = Scenario::default();
        s.guidance.mode = GuidanceMode::Soar;
        s.guidance.target = GuidanceTarget::Estimate;
        s
    }

    #[test]
    fn soar_mode_a_silent_estimator_falls_back_to_search_and_degrades_guidance() {
        use updraft_interfaces::{soar_reason, soar_state};
        let (g, commands) = fly_soar(&soar_scenario());
        let mut states = vec![];
        for c in &commands {
            if states.last() != Some(&c.state) {
                states.push(c.state);
            }
            assert_eq!(c.mode, guidance_code::SOAR);
            assert!(c.bank_cmd_rad.is_finite());
        }
        // Lift from the first reading: the trigger fires at 2 s, the trusted estimate
        // takes identify straight to centre.
        assert_eq!(
            states,
            [soar_state::SEARCH, soar_state::CENTRE, soar_state::SEARCH]
        );
        let last = commands.last().unwrap();
        assert_eq!(last.reason, soar_reason::ESTIMATOR_SILENT);
        assert!(last.estimator_silent && g.degraded());
        // Silent from 3 s after the last estimate (tick 490): tick 640.
        assert_eq!(last.state_since_ns, 640 * 20_000_000 + 20_000_000);
    }

    #[test]
    fn the_search_flies_at_its_own_airspeed_and_every_other_state_at_cruise() {
        use updraft_interfaces::soar_state;
        for (search, want) in [(0.0, 12.0), (18.0, 18.0)] {
            let mut s = soar_scenario();
            s.guidance.soar.search_airspeed_mps = search;
            s.validate().unwrap();
            let (_, commands) = fly_soar(&s);
            let speeds = |state: u32| -> Vec<f64> {
                let v = commands.iter().filter(|c| c.state == state);
                v.map(|c| c.airspeed_cmd_mps).collect()
            };
            let (searching, centring) = (speeds(soar_state::SEARCH), speeds(soar_state::CENTRE));
            assert!(!searching.is_empty() && !centring.is_empty());
            assert!(
                searching.iter().all(|&v| v == want),
                "{search}: {searching:?}"
            );
            assert!(
                centring.iter().all(|&v| v == 12.0),
                "{search}: {centring:?}"
            );
        }
        // Slower than 1.1 × the default airframe's stall (≈ 8.2 m/s): refused.
        let mut s = soar_scenario();
        s.guidance.soar.search_airspeed_mps = 7.0;
        let err = s.validate().unwrap_err().to_string();
        assert!(err.contains("guidance.soar.search_airspeed_mps"), "{err}");
    }

    #[test]
    fn non_finite_nav_is_rejected_and_counted() {
        let s = Scenario::default();
        let mut g = Guidance::new(&s, 1);
        let good = nav_at(0.0, 0.0, 12.0, 0.0);
        let a = g.step(0, 0, Some(&good), None, None);
        let mut bad = good;
        bad.position_ned_m[0] = f64::NAN;
        let b = g.step(1, 0, Some(&bad), None, None);
        assert_eq!(g.rejected_inputs(), 1);
        assert!(b.bank_cmd_rad.is_finite());
        assert_eq!(a.header.seq + 1, b.header.seq);
    }
}
