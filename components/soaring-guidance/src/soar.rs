//! The soaring state machine (`guidance.mode = "soar"`): what a soaring autopilot
//! flies without truth in the loop.
//!
//! - **search**: a pattern over the region (`[guidance.soar] pattern`), under motor at
//!   the hold altitude;
//! - **detect**: the lift trigger's filtered netto is above its threshold, not yet for
//!   its time (the search goes on);
//! - **identify**: the trigger fired (the estimator host restarts its estimator
//!   around the aircraft at the same reading): passes through a grid centred on the
//!   estimate (the trigger point, drifting with the estimate's drift, until one
//!   arrives; never farther from it than the widest grid), widening ×1.5 every
//!   `identify_widen_s` while trust stays below `trust_enter`, every waypoint inside
//!   the region less its margin;
//! - **centre**: orbit the estimate (the parent module's orbit);
//! - **leave**: trust below `trust_exit` for `exit_low_trust_s`, the climb over
//!   `exit_climb_window_s` below `exit_climb_mps`, the ceiling or the time limit; the
//!   thermal is remembered (also when it drifts into the region's margin) (where, its drift, its strength, when) and the aircraft
//!   flies `leave_distance_m` away from it, then searches again. A trigger within
//!   `avoid_radius_m` of a remembered thermal (where its drift has taken it) is
//!   ignored until `revisit_after_s` has passed; then it may be revisited.
//!
//! Under ArduSoar's rules (`[guidance.soar] rules`, by default with
//! `filter.kind = "ardusoar"`) the trigger is on the climb of a thermalling turn, the
//! machine loiters at once (no identify), and leaves as ArduPilot's
//! `SoaringController::check_cruise_criteria` does: after its minimum thermalling
//! time, when the estimate's climb at the loiter radius is below the trigger level
//! (`thermal-weak`) or the aircraft is below the loiter's start height or its smoothed
//! climb is negative (`alt-lost`); no trigger within its minimum cruise time after.
//!
//! A silent estimator (no estimate for `estimator_timeout_s` while identifying or
//! centring) sends the machine back to search, reason `estimator-silent`, and the
//! guidance reports itself degraded until estimates come back.

use std::collections::VecDeque;

use rand::RngExt;
use rand_pcg::Pcg64Mcg;
use updraft_interfaces::{
    SearchPattern, SoarConfig, ThermalEstimate, ardusoar, soar_reason, soar_state,
};
use updraft_models::{LiftTrigger, TriggerEvent};

/// A search waypoint counts as reached within this distance, m.
pub const SEARCH_WAYPOINT_RADIUS_M: f64 = 40.0;
/// Climb samples are kept once per this period, ns.
const CLIMB_SAMPLE_NS: u64 = 1_000_000_000;

/// A thermal left behind.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Remembered {
    /// Centre when left, north/east, m.
    pub centre_ne_m: [f64; 2],
    /// Drift, north/east, m/s.
    pub drift_ne_mps: [f64; 2],
    /// Centre updraft when left, m/s.
    pub strength_mps: f64,
    /// When it was left, ns.
    pub left_ns: u64,
}

impl Remembered {
    /// Where its drift has taken it at `t_ns`.
    pub fn centre_at(&self, t_ns: u64) -> [f64; 2] {
        let dt = t_ns.saturating_sub(self.left_ns) as f64 * 1e-9;
        [
            self.centre_ne_m[0] + self.drift_ne_mps[0] * dt,
            self.centre_ne_m[1] + self.drift_ne_mps[1] * dt,
        ]
    }
}

/// What the machine asks the lateral law for this tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Steer {
    /// Fly to this point, north/east, m.
    To([f64; 2]),
    /// Orbit the estimate.
    Orbit,
}

/// The state machine's core: pure, seeded by the guidance's stream.
#[derive(Debug, Clone)]
pub struct SoarMachine {
    cfg: SoarConfig,
    trust_enter: f64,
    trust_exit: f64,
    /// Half side of the square the waypoints stay in, m.
    half_m: f64,
    trigger: LiftTrigger,
    state: u32,
    reason: u32,
    since_ns: u64,
    started: bool,
    // search
    waypoints: Vec<[f64; 2]>,
    wp_index: usize,
    wp_forward: bool,
    spiral_leg: u32,
    spiral_from: [f64; 2],
    search_wp: Option<[f64; 2]>,
    // identify
    trigger_point: [f64; 2],
    grid_m: f64,
    identify_wp: Option<[f64; 2]>,
    identify_wp_age_s: f64,
    // centre
    low_trust_since_ns: Option<u64>,
    climb: VecDeque<(u64, f64)>,
    // leave
    leave_from: Option<Remembered>,
    leave_target: [f64; 2],
    remembered: Vec<Remembered>,
    // estimator
    last_estimate_ns: Option<u64>,
    silent: bool,
    /// ArduSoar's rules, when they apply.
    ardusoar: Option<ArdusoarRules>,
}

/// ArduSoar's rules ([`updraft_interfaces::SoarRules::Ardusoar`]) and their state.
#[derive(Debug, Clone)]
struct ArdusoarRules {
    /// Still-air sink of the thermalling turn, m/s.
    turn_sink_mps: f64,
    /// Airspeed of the loiter, m/s (it sets the climb filter's time constant).
    va_mps: f64,
    /// Height the loiter began at, m.
    start_h_m: Option<f64>,
    /// The smoothed climb rate, m/s, and the last height and time it saw.
    climb: Option<(f64, f64, u64)>,
    /// When the last loiter ended, ns.
    cruise_since_ns: Option<u64>,
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

impl SoarMachine {
    /// A machine for a square region of side `region_size_m` centred on the origin.
    /// `trigger` is the lift trigger ([`LiftTrigger::for_scenario`]).
    pub fn new(
        cfg: &SoarConfig,
        trust_enter: f64,
        trust_exit: f64,
        region_size_m: f64,
        trigger: LiftTrigger,
    ) -> Self {
        let half_m = (region_size_m / 2.0 - cfg.region_margin_m).max(1.0);
        Self {
            cfg: cfg.clone(),
            trust_enter,
            trust_exit,
            half_m,
            trigger,
            state: soar_state::SEARCH,
            reason: soar_reason::NONE,
            since_ns: 0,
            started: false,
            waypoints: lawn_mower(half_m, cfg.leg_spacing_m),
            wp_index: 0,
            wp_forward: true,
            spiral_leg: 0,
            spiral_from: [0.0; 2],
            search_wp: None,
            trigger_point: [0.0; 2],
            grid_m: cfg.identify_grid_m,
            identify_wp: None,
            identify_wp_age_s: 0.0,
            low_trust_since_ns: None,
            climb: VecDeque::new(),
            leave_from: None,
            leave_target: [0.0; 2],
            remembered: Vec::new(),
            last_estimate_ns: None,
            silent: false,
            ardusoar: None,
        }
    }

    /// The machine under ArduSoar's rules: a thermalling turn that sinks at
    /// `turn_sink_mps` (m/s), flown at `va_mps` (m/s).
    pub fn with_ardusoar_rules(mut self, turn_sink_mps: f64, va_mps: f64) -> Self {
        self.ardusoar = Some(ArdusoarRules {
            turn_sink_mps,
            va_mps,
            start_h_m: None,
            climb: None,
            cruise_since_ns: None,
        });
        self
    }

    /// The state ([`soar_state`]).
    pub fn state(&self) -> u32 {
        self.state
    }
    /// The last transition's reason ([`soar_reason`]).
    pub fn reason(&self) -> u32 {
        self.reason
    }
    /// When the last transition happened, ns.
    pub fn since_ns(&self) -> u64 {
        self.since_ns
    }
    /// The thermals remembered now.
    pub fn remembered(&self) -> &[Remembered] {
        &self.remembered
    }
    /// Whether the estimator has been silent for the timeout (guidance degraded).
    pub fn estimator_silent(&self) -> bool {
        self.silent
    }
    /// Side of the identify grid now, m.
    pub fn grid_m(&self) -> f64 {
        self.grid_m
    }

    fn go(&mut self, state: u32, reason: u32, t_ns: u64) {
        self.state = state;
        self.reason = reason;
        self.since_ns = t_ns;
    }

    fn clamp(&self, p: [f64; 2]) -> [f64; 2] {
        [
            p[0].clamp(-self.half_m, self.half_m),
            p[1].clamp(-self.half_m, self.half_m),
        ]
    }

    /// Whether a trigger at `pos` is near a thermal left less than `revisit_after_s`
    /// ago.
    fn near_remembered(&self, pos: [f64; 2], t_ns: u64) -> bool {
        self.remembered
            .iter()
            .any(|r| dist(r.centre_at(t_ns), pos) < self.cfg.avoid_radius_m)
    }

    /// Folds in the netto climb rate of an `EnergyRate` (m/s) at `t_ns`, the aircraft
    /// at `pos`. Returns the trigger's event.
    pub fn netto(&mut self, netto_mps: f64, t_ns: u64, pos: [f64; 2]) -> TriggerEvent {
        let ev = self.trigger.update(netto_mps, t_ns);
        let searching = matches!(self.state, soar_state::SEARCH | soar_state::DETECT);
        if !searching || !self.started {
            return ev;
        }
        let mut ev = ev;
        if let Some(a) = &self.ardusoar {
            // ArduSoar: no trigger within its minimum cruise time of the last loiter;
            // after it, lift that has held long enough triggers (a level check, as
            // `check_thermal_criteria`), also if it fired during that time.
            if a.cruise_since_ns.is_some_and(|since| {
                (t_ns.saturating_sub(since) as f64) < ardusoar::MIN_CRUISE_S * 1e9
            }) {
                return ev;
            }
            if ev == TriggerEvent::None && self.trigger.held(t_ns) {
                ev = TriggerEvent::Fired;
            }
        }
        match ev {
            TriggerEvent::Rising
                if self.state == soar_state::SEARCH && !self.near_remembered(pos, t_ns) =>
            {
                self.go(soar_state::DETECT, soar_reason::LIFT_RISING, t_ns);
            }
            TriggerEvent::Lost if self.state == soar_state::DETECT => {
                self.go(soar_state::SEARCH, soar_reason::LIFT_LOST, t_ns);
            }
            TriggerEvent::Fired if !self.near_remembered(pos, t_ns) => {
                if let Some(a) = &mut self.ardusoar {
                    // ArduSoar loiters at once; no identify passes.
                    a.start_h_m = None;
                    self.go(soar_state::CENTRE, soar_reason::LIFT_TRIGGER, t_ns);
                    self.low_trust_since_ns = None;
                    self.climb.clear();
                    return ev;
                }
                self.go(soar_state::IDENTIFY, soar_reason::LIFT_TRIGGER, t_ns);
                self.trigger_point = pos;
                self.grid_m = self.cfg.identify_grid_m;
                self.identify_wp = None;
            }
            _ => {}
        }
        ev
    }

    /// Notes that an estimate arrived at `t_ns`.
    pub fn estimate_arrived(&mut self, t_ns: u64) {
        self.last_estimate_ns = Some(t_ns);
        self.silent = false;
    }

    /// One tick at `t_ns`: the aircraft at `pos`, height `h_m`; `estimate`: the
    /// latest (valid) estimate, `None` before any; `dt_s`: the tick period. Returns
    /// what to steer for.
    pub fn tick(
        &mut self,
        t_ns: u64,
        pos: [f64; 2],
        h_m: f64,
        estimate: Option<&ThermalEstimate>,
        dt_s: f64,
        rng: &mut Pcg64Mcg,
    ) -> Steer {
        if !self.started {
            self.started = true;
            self.go(soar_state::SEARCH, soar_reason::START, t_ns);
            self.start_search(pos, rng);
        }
        let since_s = t_ns.saturating_sub(self.since_ns) as f64 * 1e-9;
        let timeout_ns = (self.cfg.estimator_timeout_s * 1e9) as u64;
        let last = self.last_estimate_ns.unwrap_or(self.since_ns.min(t_ns));
        if t_ns.saturating_sub(last.max(self.since_ns)) > timeout_ns
            && matches!(self.state, soar_state::IDENTIFY | soar_state::CENTRE)
        {
            self.silent = true;
            self.go(soar_state::SEARCH, soar_reason::ESTIMATOR_SILENT, t_ns);
            self.start_search(pos, rng);
        }
        // Only an estimate made since identify began speaks for this thermal.
        let fresh = estimate.filter(|e| e.header.sim_time_ns >= self.since_ns_of_encounter());
        match self.state {
            soar_state::IDENTIFY => {
                if let Some(e) = fresh
                    && e.trust >= self.trust_enter
                {
                    self.go(soar_state::CENTRE, soar_reason::TRUST_REACHED, t_ns);
                    self.low_trust_since_ns = None;
                    self.climb.clear();
                    self.climb.push_back((t_ns, h_m));
                    return Steer::Orbit;
                }
                if since_s >= self.cfg.identify_timeout_s {
                    let e = fresh.copied().unwrap_or_default();
                    self.leave(t_ns, pos, &e, fresh.is_some(), rng);
                    self.reason = soar_reason::IDENTIFY_TIMEOUT;
                    return Steer::To(self.leave_target);
                }
                let widenings = (since_s / self.cfg.identify_widen_s).floor() as i32;
                self.grid_m = (self.cfg.identify_grid_m * 1.5f64.powi(widenings))
                    .min(self.cfg.identify_grid_max_m);
                // The trigger point drifts with the air mass (the estimate's drift).
                if let Some(e) = estimate
                    && e.state_mean[2].is_finite()
                    && e.state_mean[3].is_finite()
                {
                    self.trigger_point[0] += e.state_mean[2] * dt_s;
                    self.trigger_point[1] += e.state_mean[3] * dt_s;
                }
                let c = match fresh {
                    Some(e) => {
                        // The grid follows the estimate, but never further from the
                        // trigger point than the widest grid.
                        let c = [e.state_mean[0], e.state_mean[1]];
                        let d = dist(c, self.trigger_point);
                        let lim = self.cfg.identify_grid_max_m;
                        if d > lim {
                            let k = lim / d;
                            [
                                self.trigger_point[0] + (c[0] - self.trigger_point[0]) * k,
                                self.trigger_point[1] + (c[1] - self.trigger_point[1]) * k,
                            ]
                        } else {
                            c
                        }
                    }
                    None => self.trigger_point,
                };
                let half = self.grid_m / 2.0;
                let wp = match self.identify_wp {
                    Some(off)
                        if dist([c[0] + off[0], c[1] + off[1]], pos) > 15.0
                            && self.identify_wp_age_s < 30.0 =>
                    {
                        off
                    }
                    _ => {
                        self.identify_wp_age_s = 0.0;
                        let off = [
                            rng.random_range(-half..=half),
                            rng.random_range(-half..=half),
                        ];
                        self.identify_wp = Some(off);
                        off
                    }
                };
                self.identify_wp_age_s += dt_s;
                Steer::To(self.clamp([c[0] + wp[0], c[1] + wp[1]]))
            }
            soar_state::CENTRE => {
                let Some(e) = estimate else {
                    self.go(soar_state::SEARCH, soar_reason::ESTIMATOR_SILENT, t_ns);
                    return self.search(pos, rng);
                };
                if self.ardusoar.is_some() {
                    return self.centre_ardusoar(t_ns, pos, h_m, since_s, e, rng);
                }
                if t_ns >= self.climb.back().map_or(0, |c| c.0) + CLIMB_SAMPLE_NS {
                    self.climb.push_back((t_ns, h_m));
                }
                let window_ns = (self.cfg.exit_climb_window_s * 1e9) as u64;
                while self.climb.len() > 2 && t_ns.saturating_sub(self.climb[1].0) >= window_ns {
                    self.climb.pop_front();
                }
                if e.trust < self.trust_exit {
                    let since = *self.low_trust_since_ns.get_or_insert(t_ns);
                    if t_ns - since >= (self.cfg.exit_low_trust_s * 1e9) as u64 {
                        self.leave(t_ns, pos, e, true, rng);
                        self.reason = soar_reason::TRUST_LOST;
                        return Steer::To(self.leave_target);
                    }
                } else {
                    self.low_trust_since_ns = None;
                }
                let reason = if h_m >= self.cfg.ceiling_m {
                    Some(soar_reason::CEILING)
                } else if e.state_mean[0].abs().max(e.state_mean[1].abs()) > self.half_m {
                    Some(soar_reason::REGION_EDGE)
                } else if since_s >= self.cfg.centre_time_limit_s {
                    Some(soar_reason::TIME_LIMIT)
                } else if let (Some(a), Some(b)) = (self.climb.front(), self.climb.back())
                    && b.0 - a.0 >= window_ns
                    && (b.1 - a.1) / ((b.0 - a.0) as f64 * 1e-9) < self.cfg.exit_climb_mps
                {
                    Some(soar_reason::WEAK_CLIMB)
                } else {
                    None
                };
                if let Some(r) = reason {
                    self.leave(t_ns, pos, e, true, rng);
                    self.reason = r;
                    return Steer::To(self.leave_target);
                }
                Steer::Orbit
            }
            soar_state::LEAVE => {
                let from = self.leave_from.map(|r| r.centre_at(t_ns)).unwrap_or(pos);
                if dist(from, pos) >= self.cfg.leave_distance_m
                    || dist(self.leave_target, pos) < SEARCH_WAYPOINT_RADIUS_M
                    || since_s > 3.0 * self.cfg.leave_distance_m / 5.0
                {
                    self.go(soar_state::SEARCH, soar_reason::CLEAR_OF_THERMAL, t_ns);
                    self.start_search(pos, rng);
                    return self.search(pos, rng);
                }
                Steer::To(self.leave_target)
            }
            _ => self.search(pos, rng),
        }
    }

    /// One centring tick under ArduSoar's rules (`SoaringController::
    /// check_cruise_criteria`): the ceiling and the region's edge at once, then, after
    /// its minimum thermalling time, the climb the estimate promises at the loiter
    /// radius and the height and smoothed climb actually made.
    fn centre_ardusoar(
        &mut self,
        t_ns: u64,
        pos: [f64; 2],
        h_m: f64,
        since_s: f64,
        e: &ThermalEstimate,
        rng: &mut Pcg64Mcg,
    ) -> Steer {
        let a = self.ardusoar.as_mut().expect("ArduSoar's rules");
        let start_h = *a.start_h_m.get_or_insert(h_m);
        let climb = match a.climb {
            None => 0.0,
            Some((c, h0, t0)) => {
                let dt = t_ns.saturating_sub(t0) as f64 * 1e-9;
                if dt > 0.0 {
                    ardusoar::filter_climb(c, (h_m - h0) / dt, dt, a.va_mps)
                } else {
                    c
                }
            }
        };
        a.climb = Some((climb, h_m, t_ns));
        let r = ardusoar::LOITER_RADIUS_M;
        // Non-finite (a radius of 0) reads as no climb.
        let thermalability = Some(e.wc_mps * (-(r / e.r2_m).powi(2)).exp() - a.turn_sink_mps)
            .filter(|c| c.is_finite())
            .unwrap_or(f64::NEG_INFINITY);
        let reason = if h_m >= self.cfg.ceiling_m {
            Some(soar_reason::CEILING)
        } else if e.state_mean[0].abs().max(e.state_mean[1].abs()) > self.half_m {
            Some(soar_reason::REGION_EDGE)
        } else if since_s <= ardusoar::MIN_THERMAL_S {
            None
        } else if thermalability < self.cfg.trigger_mps {
            Some(soar_reason::THERMAL_WEAK)
        } else if h_m < start_h || climb < 0.0 {
            Some(soar_reason::ALT_LOST)
        } else {
            None
        };
        match reason {
            Some(r) => {
                self.leave(t_ns, pos, e, true, rng);
                self.reason = r;
                let a = self.ardusoar.as_mut().expect("ArduSoar's rules");
                a.cruise_since_ns = Some(t_ns);
                a.climb = None;
                Steer::To(self.leave_target)
            }
            None => Steer::Orbit,
        }
    }

    /// The start of the current encounter (identify onwards), ns.
    fn since_ns_of_encounter(&self) -> u64 {
        match self.state {
            soar_state::IDENTIFY => self.since_ns,
            _ => 0,
        }
    }

    /// Leaves the thermal of estimate `e` (remembered when `known`).
    fn leave(
        &mut self,
        t_ns: u64,
        pos: [f64; 2],
        e: &ThermalEstimate,
        known: bool,
        rng: &mut Pcg64Mcg,
    ) {
        let revisit_ns = (self.cfg.revisit_after_s * 1e9) as u64;
        self.remembered
            .retain(|r| t_ns.saturating_sub(r.left_ns) < revisit_ns);
        let centre = if known {
            [e.state_mean[0], e.state_mean[1]]
        } else {
            pos
        };
        let r = Remembered {
            centre_ne_m: centre,
            drift_ne_mps: if known {
                [e.state_mean[2], e.state_mean[3]]
            } else {
                [0.0; 2]
            },
            strength_mps: if known { e.wc_mps } else { 0.0 },
            left_ns: t_ns,
        };
        self.remembered.push(r);
        self.leave_from = Some(r);
        // Away from the thermal: of a few random directions, the one whose target
        // stays farthest inside the region.
        let mut best = (f64::NEG_INFINITY, pos);
        for _ in 0..8 {
            let a = std::f64::consts::TAU * rng.random::<f64>();
            let d = 1.5 * self.cfg.leave_distance_m;
            let p = [centre[0] + d * a.cos(), centre[1] + d * a.sin()];
            let inside = self.half_m - p[0].abs().max(p[1].abs());
            if inside > best.0 {
                best = (inside, p);
            }
        }
        self.leave_target = self.clamp(best.1);
        self.go(soar_state::LEAVE, soar_reason::NONE, t_ns);
    }

    /// (Re)starts the search pattern from `pos`.
    fn start_search(&mut self, pos: [f64; 2], rng: &mut Pcg64Mcg) {
        self.search_wp = None;
        match self.cfg.pattern {
            SearchPattern::LawnMower => {
                if self.wp_index == 0 && self.wp_forward {
                    // First time: the nearest end of a leg.
                    self.wp_index = (0..self.waypoints.len())
                        .min_by(|a, b| {
                            dist(self.waypoints[*a], pos).total_cmp(&dist(self.waypoints[*b], pos))
                        })
                        .unwrap_or(0);
                }
            }
            SearchPattern::ExpandingSquare => {
                self.spiral_leg = 0;
                self.spiral_from = self.clamp(pos);
            }
            SearchPattern::RandomLegs => {
                let _ = rng;
            }
        }
    }

    fn next_search_wp(&mut self, pos: [f64; 2], rng: &mut Pcg64Mcg) -> [f64; 2] {
        match self.cfg.pattern {
            SearchPattern::LawnMower => {
                let n = self.waypoints.len();
                if n == 1 {
                    return self.waypoints[0];
                }
                if self.wp_forward && self.wp_index + 1 >= n {
                    self.wp_forward = false;
                } else if !self.wp_forward && self.wp_index == 0 {
                    self.wp_forward = true;
                }
                if self.wp_forward {
                    self.wp_index += 1;
                } else {
                    self.wp_index -= 1;
                }
                self.waypoints[self.wp_index]
            }
            SearchPattern::ExpandingSquare => {
                let k = self.spiral_leg;
                let len = self.cfg.leg_spacing_m * f64::from(k / 2 + 1);
                let dir = [[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]][(k % 4) as usize];
                let p = [
                    self.spiral_from[0] + dir[0] * len,
                    self.spiral_from[1] + dir[1] * len,
                ];
                self.spiral_leg += 1;
                let c = self.clamp(p);
                self.spiral_from = c;
                if len > 2.0 * self.half_m {
                    self.spiral_leg = 0; // the square covers the region: start again
                }
                let _ = pos;
                c
            }
            SearchPattern::RandomLegs => [
                rng.random_range(-self.half_m..=self.half_m),
                rng.random_range(-self.half_m..=self.half_m),
            ],
        }
    }

    fn search(&mut self, pos: [f64; 2], rng: &mut Pcg64Mcg) -> Steer {
        let wp = match self.search_wp {
            Some(wp) if dist(wp, pos) > SEARCH_WAYPOINT_RADIUS_M => wp,
            Some(_) => self.next_search_wp(pos, rng),
            None => match self.cfg.pattern {
                SearchPattern::LawnMower => self.waypoints[self.wp_index],
                _ => self.next_search_wp(pos, rng),
            },
        };
        self.search_wp = Some(wp);
        Steer::To(wp)
    }
}

/// The lawn-mower legs over a square of half side `half_m`: columns `spacing_m` apart,
/// flown north then south alternately.
fn lawn_mower(half_m: f64, spacing_m: f64) -> Vec<[f64; 2]> {
    let cols = (2.0 * half_m / spacing_m).floor() as usize + 1;
    let mut out = Vec::with_capacity(2 * cols);
    for i in 0..cols {
        let e = -half_m + i as f64 * spacing_m;
        if i % 2 == 0 {
            out.push([-half_m, e]);
            out.push([half_m, e]);
        } else {
            out.push([half_m, e]);
            out.push([-half_m, e]);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use updraft_interfaces::Header;

    fn machine() -> SoarMachine {
        let c = SoarConfig::default();
        let trigger = LiftTrigger::new(c.trigger_mps, c.trigger_s, c.trigger_tau_s);
        SoarMachine::new(&c, 0.8, 0.5, 4000.0, trigger)
    }

    /// ArduSoar's rules with a 0.6 m/s turn sink and a 20 s orbit (the 40 m loiter at
    /// 4π m/s).
    fn ardusoar_machine() -> SoarMachine {
        let c = SoarConfig::default();
        let trigger = LiftTrigger::new(c.trigger_mps + 0.6, c.trigger_s, c.trigger_tau_s);
        let va = 2.0 * std::f64::consts::TAU;
        SoarMachine::new(&c, 0.8, 0.5, 4000.0, trigger).with_ardusoar_rules(0.6, va)
    }

    /// Runs `m` from `t0` for `secs` at `pos` with estimate `e`, the height rising at
    /// `climb` m/s from `h0`; returns the time and height where it left centring.
    fn centre_until_leave(
        m: &mut SoarMachine,
        t0: u64,
        h0: f64,
        secs: f64,
        climb: f64,
        e: &ThermalEstimate,
        rng: &mut Pcg64Mcg,
    ) -> Option<(f64, f64)> {
        for k in 1..(secs * 50.0) as u64 {
            let t = t0 + k * TICK;
            let h = h0 + climb * (k as f64 * 0.02);
            m.estimate_arrived(t);
            m.tick(t, [0.0; 2], h, Some(e), 0.02, rng);
            if m.state() != soar_state::CENTRE {
                return Some(((t - t0) as f64 * 1e-9, h));
            }
        }
        None
    }

    #[test]
    fn ardusoar_loiters_at_the_trigger_and_leaves_by_its_own_exit_rules() {
        let mut rng = Pcg64Mcg::seed_from_u64(5);
        let mut m = ardusoar_machine();
        m.tick(0, [0.0; 2], 300.0, None, 0.02, &mut rng);
        // 1.2 m/s of lift is below 0.7 + 0.6: no trigger. 1.4 m/s fires, and the
        // machine loiters at once.
        for k in 1..500u64 {
            m.netto(1.2, k * TICK, [0.0; 2]);
        }
        assert_eq!(m.state(), soar_state::SEARCH);
        let mut t = 500 * TICK;
        for k in 0..150u64 {
            t = (500 + k) * TICK;
            m.netto(1.4, t, [0.0; 2]);
        }
        assert_eq!(
            (m.state(), m.reason()),
            (soar_state::CENTRE, soar_reason::LIFT_TRIGGER)
        );
        // A strong estimate (2 m/s, R 60 m: 2 e^-(40/60)² - 0.6 = 0.68 < 0.7) is weak
        // for ArduSoar: it leaves right after its 20 s minimum, not before, even while
        // climbing and with high trust.
        let weak = est(t, [10.0, 0.0], 0.9);
        let fired_s = (t - m.since_ns()) as f64 * 1e-9;
        let (left_s, _) =
            centre_until_leave(&mut m, t, 300.0, 60.0, 1.0, &weak, &mut rng).expect("leaves");
        let loiter_s = fired_s + left_s;
        assert!(
            (loiter_s - ardusoar::MIN_THERMAL_S).abs() < 0.03,
            "{loiter_s}"
        );
        assert_eq!(m.reason(), soar_reason::THERMAL_WEAK);
        assert_eq!(m.remembered().len(), 1);
    }

    #[test]
    fn ardusoar_leaves_when_not_climbing_and_waits_its_cruise_time() {
        let mut rng = Pcg64Mcg::seed_from_u64(6);
        let mut m = ardusoar_machine();
        m.tick(0, [0.0; 2], 300.0, None, 0.02, &mut rng);
        let mut t = 0;
        for k in 1..300u64 {
            t = k * TICK;
            m.netto(2.0, t, [0.0; 2]);
        }
        assert_eq!(m.state(), soar_state::CENTRE);
        // A promising estimate (3 m/s, R 80 m: 3 e^-0.25 - 0.6 = 1.74) and a steady
        // climb keep it loitering past the minimum; trust plays no part.
        let good = est(t, [5.0, 0.0], 0.01);
        assert_eq!(
            centre_until_leave(
                &mut m,
                t,
                300.0,
                100.0,
                0.8,
                &ThermalEstimate {
                    r2_m: 80.0,
                    wc_mps: 3.0,
                    ..good
                },
                &mut rng
            ),
            None
        );
        // Then sinking at 0.5 m/s, still above the start height: the smoothed climb
        // (τ = 3·20/2π ≈ 9.5 s) turns negative after 9.5 ln(1.3/0.5) ≈ 9.1 s.
        let t1 = t + 100 * 50 * TICK;
        let (left_s, _) = centre_until_leave(
            &mut m,
            t1,
            380.0,
            60.0,
            -0.5,
            &ThermalEstimate {
                r2_m: 80.0,
                wc_mps: 3.0,
                ..good
            },
            &mut rng,
        )
        .expect("leaves");
        assert!((left_s - 9.1).abs() < 0.3, "{left_s}");
        assert_eq!(m.reason(), soar_reason::ALT_LOST);
        // Clear of the thermal at once, searching; lift from 20 s, inside the 30 s
        // minimum cruise, triggers only once that has passed.
        let t2 = t1 + (left_s * 1e9) as u64;
        let far = [900.0, 900.0];
        m.tick(t2 + TICK, far, 300.0, None, 0.02, &mut rng);
        assert_eq!(m.state(), soar_state::SEARCH);
        let mut fired_at = None;
        for k in 2..(40 * 50) {
            let tk = t2 + k * TICK;
            m.netto(if k < 20 * 50 { 0.0 } else { 2.0 }, tk, far);
            if fired_at.is_none() && m.state() == soar_state::CENTRE {
                fired_at = Some((tk - t2) as f64 * 1e-9);
            }
        }
        let fired_at = fired_at.expect("fires after the minimum cruise");
        assert!(
            (ardusoar::MIN_CRUISE_S..ardusoar::MIN_CRUISE_S + 0.05).contains(&fired_at),
            "{fired_at}"
        );
    }

    fn est(t_ns: u64, c: [f64; 2], trust: f64) -> ThermalEstimate {
        ThermalEstimate {
            header: Header {
                sim_time_ns: t_ns,
                ..Default::default()
            },
            state_mean: [c[0], c[1], 0.5, 0.0, 1400.0, 2.5],
            r2_m: 60.0,
            wc_mps: 2.0,
            trust,
            ..Default::default()
        }
    }

    const TICK: u64 = 20_000_000;

    #[test]
    fn lawn_mower_legs_cover_the_region_inside_the_margin() {
        let w = lawn_mower(1700.0, 300.0);
        assert_eq!(w.len(), 24); // 12 columns of 2 ends
        assert!(
            w.iter()
                .all(|p| p[0].abs() <= 1700.0 && p[1].abs() <= 1700.0)
        );
        assert_eq!(w[1], [1700.0, -1700.0]);
        assert_eq!(w[2], [1700.0, -1400.0]);
    }

    #[test]
    fn search_detect_identify_centre_leave_search_with_reasons() {
        let mut m = machine();
        let mut rng = Pcg64Mcg::seed_from_u64(3);
        let pos = [0.0, 0.0];
        let mut t = 0;
        assert!(matches!(
            m.tick(t, pos, 300.0, None, 0.02, &mut rng),
            Steer::To(_)
        ));
        assert_eq!(
            (m.state(), m.reason()),
            (soar_state::SEARCH, soar_reason::START)
        );
        // 10 s of sink, then lift of 2 m/s: detect after the filter, identify 2 s later.
        let mut seen = vec![];
        for k in 1..1000u64 {
            t = k * TICK;
            let netto = if k < 500 { -0.5 } else { 2.0 };
            m.netto(netto, t, pos);
            m.estimate_arrived(t); // alive, nothing useful yet
            m.tick(t, pos, 300.0, None, 0.02, &mut rng);
            if seen.last() != Some(&m.state()) {
                seen.push(m.state());
            }
        }
        assert_eq!(
            seen,
            [soar_state::SEARCH, soar_state::DETECT, soar_state::IDENTIFY]
        );
        assert_eq!(m.reason(), soar_reason::LIFT_TRIGGER);
        let t_id = m.since_ns();
        assert!((t_id as f64 * 1e-9 - 12.66).abs() < 0.05, "{t_id}");
        // Low trust: the grid widens ×1.5 every 30 s and stays on the estimate.
        let mut far = 0.0f64;
        let mut p = pos;
        for k in 0..(45 * 50) {
            t = t_id + k * TICK;
            m.estimate_arrived(t);
            let e = est(t, [50.0, 20.0], 0.3);
            if let Steer::To(wp) = m.tick(t, p, 300.0, Some(&e), 0.02, &mut rng) {
                far = far.max((wp[0] - 50.0).abs().max((wp[1] - 20.0).abs()));
                p = wp; // reached at the next tick: a new one is drawn
            }
        }
        assert_eq!(m.state(), soar_state::IDENTIFY);
        assert_eq!(m.grid_m(), 150.0);
        assert!(far <= 75.0 + 1e-9 && far > 50.0, "{far}");
        // Trust reached: centre.
        t += TICK;
        m.estimate_arrived(t);
        let e = est(t, [50.0, 20.0], 0.9);
        assert_eq!(
            m.tick(t, pos, 300.0, Some(&e), 0.02, &mut rng),
            Steer::Orbit
        );
        assert_eq!(
            (m.state(), m.reason()),
            (soar_state::CENTRE, soar_reason::TRUST_REACHED)
        );
        // Climbing 1 m/s for 100 s keeps it centring; the ceiling ends it.
        let t_c = t;
        let mut h = 300.0;
        for k in 1..(100 * 50) {
            t = t_c + k * TICK;
            h += 0.02;
            m.estimate_arrived(t);
            assert_eq!(m.tick(t, pos, h, Some(&e), 0.02, &mut rng), Steer::Orbit);
        }
        assert_eq!(
            m.tick(t + TICK, pos, 1000.0, Some(&e), 0.02, &mut rng),
            Steer::To(m.leave_target)
        );
        assert_eq!(
            (m.state(), m.reason()),
            (soar_state::LEAVE, soar_reason::CEILING)
        );
        assert_eq!(m.remembered().len(), 1);
        assert_eq!(m.remembered()[0].centre_ne_m, [50.0, 20.0]);
        let target = m.leave_target;
        assert!(
            (dist(target, [50.0, 20.0]) - 600.0).abs() < 1e-6,
            "{target:?}"
        );
        // Flying out: search again 400 m from the (drifting) thermal.
        let mut p = pos;
        let t_l = t + TICK;
        for k in 1..(200 * 50) {
            t = t_l + k * TICK;
            let d = dist(target, p);
            p = [
                p[0] + (target[0] - p[0]) / d * 0.24,
                p[1] + (target[1] - p[1]) / d * 0.24,
            ];
            m.tick(t, p, 900.0, Some(&e), 0.02, &mut rng);
            if m.state() == soar_state::SEARCH {
                break;
            }
        }
        assert_eq!(
            (m.state(), m.reason()),
            (soar_state::SEARCH, soar_reason::CLEAR_OF_THERMAL)
        );
        let r = m.remembered()[0];
        assert!((dist(p, r.centre_at(t)) - 400.0).abs() < 1.0);
        // A trigger back at the thermal is ignored while it is remembered.
        for k in 1..500 {
            let tt = t + k * TICK;
            m.netto(2.0, tt, r.centre_at(tt));
        }
        assert_eq!(m.state(), soar_state::SEARCH);
    }

    #[test]
    fn weak_climb_and_low_trust_leave_and_a_silent_estimator_falls_back() {
        let mut rng = Pcg64Mcg::seed_from_u64(1);
        let enter_centre = |m: &mut SoarMachine, rng: &mut Pcg64Mcg| {
            m.tick(0, [0.0; 2], 300.0, None, 0.02, rng);
            let mut t = 0;
            for k in 1..400 {
                t = k * TICK;
                m.netto(2.0, t, [0.0; 2]);
                m.estimate_arrived(t);
                m.tick(t, [0.0; 2], 300.0, None, 0.02, rng);
            }
            assert_eq!(m.state(), soar_state::IDENTIFY);
            t += TICK;
            m.estimate_arrived(t);
            m.tick(t, [0.0; 2], 300.0, Some(&est(t, [0.0; 2], 0.95)), 0.02, rng);
            assert_eq!(m.state(), soar_state::CENTRE);
            t
        };
        // Level flight while centring: weak climb after the 60 s window.
        let mut m = machine();
        let t0 = enter_centre(&mut m, &mut rng);
        let mut left_at = None;
        for k in 1..(90 * 50) {
            let t = t0 + k * TICK;
            m.estimate_arrived(t);
            m.tick(
                t,
                [0.0; 2],
                300.0,
                Some(&est(t, [0.0; 2], 0.95)),
                0.02,
                &mut rng,
            );
            if m.state() == soar_state::LEAVE {
                left_at = Some((t - t0) as f64 * 1e-9);
                break;
            }
        }
        assert_eq!(m.reason(), soar_reason::WEAK_CLIMB);
        let s = left_at.unwrap();
        assert!((60.0..62.0).contains(&s), "{s}");
        // Trust below 0.5 for 10 s.
        let mut m = machine();
        let t0 = enter_centre(&mut m, &mut rng);
        let mut k = 1;
        while m.state() == soar_state::CENTRE {
            let t = t0 + k * TICK;
            m.estimate_arrived(t);
            m.tick(
                t,
                [0.0; 2],
                300.0 + k as f64 * 0.02,
                Some(&est(t, [0.0; 2], 0.4)),
                0.02,
                &mut rng,
            );
            k += 1;
        }
        assert_eq!(m.reason(), soar_reason::TRUST_LOST);
        assert!(((k - 1) as f64 * 0.02 - 10.0).abs() < 0.03, "{k}");
        // No estimate for 3 s: back to search, degraded until one arrives.
        let mut m = machine();
        let t0 = enter_centre(&mut m, &mut rng);
        let e = est(t0, [0.0; 2], 0.95);
        let mut k = 1;
        while m.state() == soar_state::CENTRE {
            m.tick(t0 + k * TICK, [0.0; 2], 300.0, Some(&e), 0.02, &mut rng);
            k += 1;
        }
        assert_eq!(
            (m.state(), m.reason()),
            (soar_state::SEARCH, soar_reason::ESTIMATOR_SILENT)
        );
        assert!(m.estimator_silent());
        assert!(((k - 1) as f64 * 0.02 - 3.0).abs() < 0.03, "{k}");
        m.estimate_arrived(t0 + k * TICK);
        assert!(!m.estimator_silent());
    }

    #[test]
    fn identify_gives_up_after_its_timeout_and_never_leaves_the_region() {
        let mut m = machine();
        let mut rng = Pcg64Mcg::seed_from_u64(9);
        let corner = [1690.0, -1690.0];
        m.tick(0, corner, 300.0, None, 0.02, &mut rng);
        let mut t = 0;
        for k in 1..400 {
            t = k * TICK;
            m.netto(2.0, t, corner);
            m.estimate_arrived(t);
            m.tick(t, corner, 300.0, None, 0.02, &mut rng);
        }
        let t_id = m.since_ns();
        while m.state() == soar_state::IDENTIFY {
            t += TICK;
            m.estimate_arrived(t);
            // An estimate outside the region, trusted little.
            let e = est(t, [2500.0, -2500.0], 0.2);
            if let Steer::To(wp) = m.tick(t, corner, 300.0, Some(&e), 0.02, &mut rng) {
                assert!(wp[0].abs() <= 1700.0 && wp[1].abs() <= 1700.0, "{wp:?}");
            }
        }
        assert_eq!(
            (m.state(), m.reason()),
            (soar_state::LEAVE, soar_reason::IDENTIFY_TIMEOUT)
        );
        assert!(((t - t_id) as f64 * 1e-9 - 120.0).abs() < 0.03);
    }
}
