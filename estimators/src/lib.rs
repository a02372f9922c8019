//! The one registry of thermal estimators: [`build`] makes the estimator that
//! `scenario.filter.kind` names, behind [`ThermalEstimator`], for every host — the
//! in-process pipeline, the bench's estimator process, the campaign and the benchmark.
//!
//! # Adding an estimator
//! 1. Write it as a plain, seeded, deterministic struct implementing
//!    [`ThermalEstimator`] (the simplest example: `updraft_baselines::peak::PeakLift`).
//! 2. Give it a variant of [`EstimatorKind`] with the next code (its discriminant),
//!    its name in `EstimatorKind::name` and its place in `EstimatorKind::ALL`.
//! 3. Add its arm in [`build`] below.
//!
//! The compiler points at `name` and `build` (exhaustive matches) and a test at `ALL`.
//! The estimator then runs in `updraft sim`, `updraft run` (`filter.kind = "<name>"`),
//! the campaign (`--filters <name>`) and `updraft bench filter --kind <name>`
//! (`tests/new_estimator.rs` checks all four for `peak`).

pub mod bench;

use updraft_baselines::{centroid::LiftCentroid, ekf::SoaringEkf, peak::PeakLift};
use updraft_interfaces::{
    Component, EnergyRate, EstimatorKind, GuidanceMode, NavState, Particle, RestartPlan, Scenario,
    ThermalEstimate, Tick, streams,
};
use updraft_models::{LiftTrigger, TriggerEvent};
use updraft_thermal_rapf::ThermalFilter;

pub use updraft_interfaces::ThermalEstimator;

/// The estimator `scenario.filter.kind` names, with the scenario's tunables
/// (`filter.*`, the aircraft's mass) and, for those that draw random numbers, the
/// `streams::FILTER` stream of `scenario.seed`.
pub fn build(scenario: &Scenario) -> Box<dyn ThermalEstimator> {
    build_seeded(
        scenario,
        streams::derive_seed(scenario.seed, streams::FILTER),
    )
}

/// [`build`] with the random stream's seed given.
fn build_seeded(scenario: &Scenario, seed: u64) -> Box<dyn ThermalEstimator> {
    let f = &scenario.filter;
    let mass_kg = scenario.aircraft.mass_kg;
    match f.kind {
        EstimatorKind::Pf | EstimatorKind::Apf | EstimatorKind::Rpf | EstimatorKind::Rapf => {
            Box::new(ThermalFilter::new(f, mass_kg, seed))
        }
        EstimatorKind::Ekf => Box::new(SoaringEkf::new(f, mass_kg)),
        EstimatorKind::Ardusoar => Box::new(SoaringEkf::ardusoar(f, mass_kg)),
        EstimatorKind::Centroid => Box::new(LiftCentroid::new(f, mass_kg)),
        EstimatorKind::Peak => Box::new(PeakLift::new(f, mass_kg)),
    }
}

/// The estimator as a component core: the `EnergyRate` of a tick and the `NavState`
/// it was computed from in, a `ThermalEstimate` out when the estimator updated.
///
/// With `guidance.mode = "soar"` and `guidance.soar.restart_estimator`, it runs the
/// soaring state machine's lift trigger ([`LiftTrigger`], the same keys, the same
/// readings as the guidance's) and restarts its estimator — a fresh one, whose
/// particles are generated around the aircraft at its first measurement (the paper's
/// IV.E) — when the trigger fires unless its latest estimate is trusted
/// (`filter.lock_trust`) and the aircraft is within [`RESTART_NEAR_M`] or its r2 of it.
///
/// A gap of more than `filter.reset_gap_s` between measurements also starts a fresh
/// estimator (counted in [`Estimator::gap_resets`]): it holds its last estimate while
/// nothing comes, and does not resume from a belief the air has left behind.
///
/// With `faults.kind = "restart"` the estimator is down at the ticks of each fault
/// window ([`RestartPlan`]: its inputs are lost) and is then a new core, as a crashed
/// and restarted process would be: everything it held is gone (the trigger's filter,
/// the gap clock, the estimate sequence, which starts again at 0) but the counts it
/// reports ([`Estimator::fault_restarts`]). The bench's restarted process starts as
/// [`Estimator::after_crash`], so both paths give the same messages.
#[derive(Debug)]
pub struct Estimator {
    kind: EstimatorKind,
    inner: Box<dyn ThermalEstimator>,
    /// What a fresh estimator is built from.
    scenario: Scenario,
    /// Rejected measurements of the estimators replaced.
    rejected_before: u64,
    restart: Option<Restart>,
    gap: GapReset,
    /// `faults.kind = "restart"`: the ticks it is down.
    plan: Option<RestartPlan>,
    /// Whether the estimator is down now (it restarts at the next measurement).
    down: bool,
    fault_restarts: u64,
    /// Counts of the cores before the last crash restart (reported, not used).
    before_crash: Counts,
}

/// What a crashed core had counted, carried into the next one's reports.
#[derive(Debug, Clone, Copy, Default)]
struct Counts {
    rejected: u64,
    gap_resets: u64,
    trigger_restarts: u64,
}

/// The restart after a gap in the measurements.
#[derive(Debug)]
struct GapReset {
    /// `filter.reset_gap_s`, ns.
    gap_ns: u64,
    last_ns: Option<u64>,
    resets: u64,
    /// Estimates published before the last reset (the topic's sequence runs on).
    seq_offset: u64,
    published: u64,
}

/// A trigger near a trusted estimate (closer than this or its r2) does not restart it, m.
pub const RESTART_NEAR_M: f64 = 150.0;

/// The estimator's restart on the lift trigger.
#[derive(Debug)]
struct Restart {
    trigger: LiftTrigger,
    last: Option<ThermalEstimate>,
    restarts: u64,
    /// Estimates published so far (the topic's sequence runs on across restarts).
    published: u64,
}

impl Estimator {
    /// Replaces the estimator by a fresh one on the `stream`-th substream of the
    /// filter's random stream (its rejected measurements kept in the count).
    fn replace(&mut self, stream: u64) {
        self.rejected_before += self.inner.rejected_measurements();
        let seed = streams::derive_seed(
            streams::derive_seed(self.scenario.seed, streams::FILTER),
            stream,
        );
        self.inner = build_seeded(&self.scenario, seed);
    }

    /// Times the estimator was started afresh after a gap in the measurements.
    pub fn gap_resets(&self) -> u64 {
        self.gap.resets + self.before_crash.gap_resets
    }

    /// The core a restarted process starts with after the `n`-th crash of
    /// `faults.kind = "restart"` (1-based): what `updraft sim`'s core is at the first
    /// measurement after that crash's window. Counts of the earlier process (its
    /// rejected inputs, resets) are not known to it and start at 0.
    pub fn after_crash(scenario: &Scenario, n: u64) -> Self {
        let mut e = Self::fresh(scenario);
        e.fault_restarts = n;
        e.replace(Self::crash_stream(n));
        e
    }

    /// The filter's substream after the `n`-th crash.
    fn crash_stream(n: u64) -> u64 {
        u64::MAX / 2 - n
    }

    /// A crash restart: a new core (as [`Self::after_crash`]), the counts carried.
    fn crash_restart(&mut self) {
        let carried = Counts {
            rejected: self.rejected_inputs(),
            gap_resets: self.gap_resets(),
            trigger_restarts: self.restarts(),
        };
        *self = Self::after_crash(&self.scenario, self.fault_restarts + 1);
        self.before_crash = carried;
    }

    /// Substream offset of the resets after the latest crash (0 before any): each
    /// core draws from its own substreams.
    fn crash_offset(&self) -> u64 {
        self.fault_restarts << 32
    }

    /// Times the estimator was started afresh after an injected downtime
    /// (`faults.kind = "restart"`).
    pub fn fault_restarts(&self) -> u64 {
        self.fault_restarts
    }

    /// Times the estimator was restarted by the lift trigger.
    pub fn restarts(&self) -> u64 {
        self.restart.as_ref().map_or(0, |r| r.restarts) + self.before_crash.trigger_restarts
    }
}

impl Estimator {
    /// Which estimator this is.
    pub fn kind(&self) -> EstimatorKind {
        self.kind
    }
    /// Particles held (0 for an estimator without particles).
    pub fn particle_count(&self) -> usize {
        self.inner.particle_count()
    }
    /// Up to `max` particles of the belief into `out` (empty without particles).
    pub fn cloud(&self, max: usize, out: &mut Vec<Particle>) {
        self.inner.cloud(max, out)
    }
}

impl Component for Estimator {
    /// The tick's `EnergyRate` (if one was published) and `NavState`.
    type Input<'a> = (Option<&'a EnergyRate>, Option<&'a NavState>);
    type Output = Option<ThermalEstimate>;
    type Error = std::convert::Infallible;

    fn from_scenario(scenario: &Scenario) -> Result<Self, Self::Error> {
        Ok(Self::fresh(scenario))
    }
    /// Called only with both inputs does it reach the estimator; with
    /// `faults.kind = "restart"`, not at the ticks it is down.
    fn step(
        &mut self,
        tick: Tick,
        (energy, nav): (Option<&EnergyRate>, Option<&NavState>),
    ) -> Option<ThermalEstimate> {
        if self.plan.as_ref().is_some_and(|p| p.down(tick.index)) {
            self.down = true;
            return None;
        }
        let (Some(e), Some(n)) = (energy, nav) else {
            return None;
        };
        if self.down {
            self.crash_restart();
        }
        self.measure(e, n)
    }
    fn rejected_inputs(&self) -> u64 {
        self.inner.rejected_measurements() + self.rejected_before + self.before_crash.rejected
    }
}

impl Estimator {
    /// A new core, as `from_scenario` builds it.
    fn fresh(scenario: &Scenario) -> Self {
        let g = &scenario.guidance;
        let restart = (g.mode == GuidanceMode::Soar && g.soar.restart_estimator).then(|| Restart {
            trigger: LiftTrigger::for_scenario(scenario),
            last: None,
            restarts: 0,
            published: 0,
        });
        let gap = GapReset {
            gap_ns: (scenario.filter.reset_gap_s * 1e9).min(u64::MAX as f64) as u64,
            last_ns: None,
            resets: 0,
            seq_offset: 0,
            published: 0,
        };
        Self {
            kind: scenario.filter.kind,
            inner: build(scenario),
            scenario: scenario.clone(),
            rejected_before: 0,
            restart,
            gap,
            plan: RestartPlan::of(scenario),
            down: false,
            fault_restarts: 0,
            before_crash: Counts::default(),
        }
    }

    /// One measurement (the estimator is up).
    fn measure(&mut self, e: &EnergyRate, n: &NavState) -> Option<ThermalEstimate> {
        let t_ns = e.header.sim_time_ns;
        let g = &mut self.gap;
        let gapped = g
            .last_ns
            .is_some_and(|last| t_ns > last.saturating_add(g.gap_ns));
        g.last_ns = Some(g.last_ns.map_or(t_ns, |l| l.max(t_ns)));
        if gapped {
            self.gap.resets += 1;
            let stream = u64::MAX - self.gap.resets - self.crash_offset();
            self.gap.seq_offset = self.gap.published;
            self.replace(stream);
            if let Some(r) = &mut self.restart {
                r.last = None;
            }
        }
        let lock_trust = self.scenario.filter.lock_trust;
        let mut triggered = None;
        if let Some(r) = &mut self.restart
            && r.trigger.update(e.netto_mps, t_ns) == TriggerEvent::Fired
        {
            let p = [n.position_ned_m[0], n.position_ned_m[1]];
            let near_trusted = r.last.is_some_and(|l| {
                l.trust >= lock_trust
                    && (l.state_mean[0] - p[0]).hypot(l.state_mean[1] - p[1])
                        < RESTART_NEAR_M.max(l.r2_m)
            });
            if !near_trusted && p.iter().all(|v| v.is_finite()) {
                r.restarts += 1;
                r.last = None;
                triggered = Some((r.restarts, r.trigger.filtered_mps()));
            }
        }
        if let Some((n, filtered)) = triggered {
            self.replace(n + self.crash_offset());
            if let Some(f) = filtered {
                self.inner.on_lift_trigger(f);
            }
        }
        let mut out = self.inner.handle(e, n);
        if let Some(o) = &mut out {
            o.header.seq += self.gap.seq_offset;
            self.gap.published = o.header.seq + 1;
        }
        if let (Some(r), Some(o)) = (&mut self.restart, &mut out) {
            o.header.seq = r.published;
            r.published += 1;
            r.last = Some(*o);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_kind_builds_and_stamps_its_own_code() {
        // Ten seconds of level flight under the default scenario's thermal field are
        // enough for each estimator to publish; each stamps its kind's code.
        for kind in EstimatorKind::ALL {
            let mut s = Scenario::default();
            s.filter.kind = kind;
            s.filter.particles = 200;
            let mut est = Estimator::from_scenario(&s).unwrap();
            assert_eq!(est.kind(), kind);
            assert_eq!(
                est.particle_count() > 0,
                kind.is_particle_filter(),
                "{kind}"
            );
            let mut nav = NavState::default();
            let mut energy = EnergyRate::default();
            let mut codes = Vec::new();
            for k in 0..500u64 {
                let t = k * 20_000_000;
                nav.header.sim_time_ns = t;
                nav.header.tick = k;
                nav.position_ned_m = [k as f64 * 0.24, 0.0, -300.0];
                nav.velocity_ned_mps = [12.0, 0.0, 0.0];
                energy.header = nav.header;
                energy.source_time_ns = t;
                energy.airspeed_mps = 12.0;
                energy.netto_mps = 1.0;
                energy.energy_rate_w = 2.5 * updraft_interfaces::physics::G_MPS2;
                let tick = Tick {
                    index: k,
                    sim_time_ns: t,
                };
                if let Some(e) = est.step(tick, (Some(&energy), Some(&nav))) {
                    codes.push(e.estimator);
                }
            }
            assert!(!codes.is_empty(), "{kind}: no estimate");
            assert!(codes.iter().all(|c| *c == kind.code()), "{kind}: {codes:?}");
            assert_eq!(est.rejected_inputs(), 0, "{kind}");
        }
    }

    /// A level 12 m/s flight's measurement at tick `k` (50 Hz), 1 m/s of netto lift.
    fn level_flight(k: u64) -> (Tick, EnergyRate, NavState) {
        let t = k * 20_000_000;
        let mut nav = NavState::default();
        nav.header.sim_time_ns = t;
        nav.header.tick = k;
        nav.position_ned_m = [k as f64 * 0.24, 0.0, -300.0];
        nav.velocity_ned_mps = [12.0, 0.0, 0.0];
        let mut energy = EnergyRate {
            header: nav.header,
            source_time_ns: t,
            airspeed_mps: 12.0,
            netto_mps: 1.0,
            ..Default::default()
        };
        energy.energy_rate_w = 2.5 * updraft_interfaces::physics::G_MPS2;
        let tick = Tick {
            index: k,
            sim_time_ns: t,
        };
        (tick, energy, nav)
    }

    /// The estimates of `est` over the level flight's `ticks`.
    fn run(est: &mut Estimator, ticks: std::ops::Range<u64>) -> Vec<ThermalEstimate> {
        ticks
            .filter_map(|k| {
                let (tick, e, n) = level_flight(k);
                est.step(tick, (Some(&e), Some(&n)))
            })
            .collect()
    }

    #[test]
    fn a_gap_longer_than_reset_gap_starts_the_estimator_afresh() {
        let mut s = Scenario::default();
        s.filter.kind = EstimatorKind::Ekf;
        // 10 s, a 40 s gap (> the default 30 s), 10 s.
        let mut est = Estimator::from_scenario(&s).unwrap();
        let before = run(&mut est, 0..500);
        let after = run(&mut est, 2500..3000);
        assert_eq!(est.gap_resets(), 1);
        // The topic's sequence runs on across the reset.
        let seqs: Vec<u64> = before.iter().chain(&after).map(|e| e.header.seq).collect();
        assert!(seqs.windows(2).all(|w| w[1] == w[0] + 1), "{seqs:?}");
        // What follows the gap is a fresh estimator's answer to what follows the gap.
        let fresh = run(&mut Estimator::from_scenario(&s).unwrap(), 2500..3000);
        assert_eq!(fresh.len(), after.len());
        for (a, f) in after.iter().zip(&fresh) {
            assert_eq!(a.state_mean, f.state_mean);
            assert_eq!(a.trust, f.trust);
        }
        // A gap of 20 s does not reset it, and then it answers otherwise.
        let mut held = Estimator::from_scenario(&s).unwrap();
        run(&mut held, 0..500);
        let resumed = run(&mut held, 1500..2000);
        assert_eq!(held.gap_resets(), 0);
        let fresh = run(&mut Estimator::from_scenario(&s).unwrap(), 1500..2000);
        assert_ne!(resumed[0].state_mean, fresh[0].state_mean);
    }

    #[test]
    fn a_crash_restart_is_a_new_core_as_a_restarted_process_builds_it() {
        let mut s = Scenario::default();
        s.filter.particles = 300;
        s.faults.kind = updraft_interfaces::FaultKind::Restart;
        s.faults.start_s = 4.0;
        s.faults.duration_s = 2.0;
        // 50 Hz: down at ticks 200..300, a new core from 300.
        let mut sim = Estimator::from_scenario(&s).unwrap();
        let before = run(&mut sim, 0..200);
        assert!(run(&mut sim, 200..300).is_empty(), "down in the window");
        let after = run(&mut sim, 300..600);
        let restarted = run(&mut Estimator::after_crash(&s, 1), 300..600);
        assert!(!before.is_empty() && !after.is_empty());
        // Equal but for the wall-clock update time.
        let key = |v: &[ThermalEstimate]| -> Vec<_> {
            v.iter()
                .map(|e| (e.header, e.state_mean, e.state_cov, e.trust, e.r2_m))
                .collect()
        };
        assert_eq!(key(&after), key(&restarted));
        assert_eq!(after[0].header.seq, 0, "a new process numbers from 0");
        assert_eq!(sim.fault_restarts(), 1);
        // Not the first core's continuation, nor a fresh run's first core.
        let fresh = run(&mut Estimator::from_scenario(&s).unwrap(), 300..600);
        assert_ne!(after[0].state_mean, fresh[0].state_mean);
    }

    #[test]
    fn a_missing_input_reaches_no_estimator() {
        let mut est = Estimator::from_scenario(&Scenario::default()).unwrap();
        let tick = Tick {
            index: 0,
            sim_time_ns: 0,
        };
        assert!(est.step(tick, (None, Some(&NavState::default()))).is_none());
        assert!(
            est.step(tick, (Some(&EnergyRate::default()), None))
                .is_none()
        );
        assert_eq!(est.rejected_inputs(), 0);
    }
}
