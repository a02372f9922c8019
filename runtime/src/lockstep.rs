//! The lockstep rules, as plain logic (no IPC), so they can be tested alone.
//!
//! - [`Barrier`]: DESIGN.md's latency rule. With a command latency of `d` ticks the
//!   plant starts tick `k` once every component has handled tick `k − d` (`d = 1` is
//!   the strict loop), so up to `d` ticks are in flight and every process handles a
//!   batch per wake-up. The recorder is part of the barrier with a window of
//!   [`RECORDER_WINDOW_TICKS`] more: it is off the critical path (it batches) but can
//!   never fall so far behind that a subscriber buffer ([`crate::qos`]) overflows, so
//!   nothing is ever dropped.
//! - [`AckGate`]: a component's view of its upstream components' acknowledgements:
//!   tick `t` is ready once each upstream has acknowledged `t`, and the ack says how
//!   many messages of each topic belong to `t`.
//!
//! Determinism does not depend on scheduling: every queue is FIFO per publisher,
//! nothing is dropped, and each core sees exactly the messages its upstream published
//! for the tick, in tick order.

use std::collections::VecDeque;

use updraft_interfaces::{RestartPlan, TickAck, ack_flags};

use crate::component::ComponentId;

/// How many ticks more than `d` the recorder may lag behind the plant.
pub const RECORDER_WINDOW_TICKS: u64 = 128;

/// The plant wakes the recorder every this many ticks (it drains a batch per wake).
pub const RECORDER_WAKE_EVERY_TICKS: u64 = 32;

/// Tracks how many ticks each component has handled; answers whether the plant may
/// start a tick.
#[derive(Debug, Clone)]
pub struct Barrier {
    latency_ticks: u64,
    /// Ticks handled (last acknowledged tick + 1), indexed like [`ComponentId::ALL`].
    handled: [u64; 6],
    /// `faults.kind = "restart"`: the ticks the thermal estimator is down, which count
    /// as handled by it (its process crashed; nobody waits for its ack of them).
    restarts: Option<RestartPlan>,
}

impl Barrier {
    /// A barrier for command latency `d` ticks (`Scenario::command_latency_ticks`,
    /// `d ≥ 1`).
    pub fn new(latency_ticks: u64) -> Self {
        debug_assert!(latency_ticks >= 1, "the scenario's latency is at least 1");
        Self {
            latency_ticks,
            handled: [0; 6],
            restarts: None,
        }
    }

    /// The barrier of a run with `faults.kind = "restart"` (`plan`), see
    /// [`RestartPlan`]: the estimator's down ticks count as handled.
    pub fn with_restarts(mut self, plan: Option<RestartPlan>) -> Self {
        self.restarts = plan;
        self
    }

    fn index(c: ComponentId) -> usize {
        ComponentId::ALL
            .iter()
            .position(|x| *x == c)
            .expect("every component is in ALL")
    }

    /// Records that `c` has handled every tick up to and including `tick`.
    pub fn acknowledge(&mut self, c: ComponentId, tick: u64) {
        let i = Self::index(c);
        self.handled[i] = self.handled[i].max(tick + 1);
    }

    /// Ticks `c` has handled (a crashed estimator's down ticks included).
    pub fn handled(&self, c: ComponentId) -> u64 {
        let h = self.handled[Self::index(c)];
        match &self.restarts {
            Some(p) if c == ComponentId::ThermalEstimator => p.up_from(h),
            _ => h,
        }
    }

    /// Ticks component `c` must have handled before the plant starts tick `k`.
    pub fn required(&self, c: ComponentId, k: u64) -> u64 {
        let lag = match c {
            ComponentId::SimPlant => return 0,
            ComponentId::FlightRecorder => self.latency_ticks + RECORDER_WINDOW_TICKS,
            _ => self.latency_ticks,
        };
        (k + 1).saturating_sub(lag)
    }

    /// The components that hold tick `k` back (empty: the plant may start it).
    pub fn blockers(&self, k: u64) -> Vec<ComponentId> {
        ComponentId::ALL
            .into_iter()
            .filter(|c| self.handled(*c) < self.required(*c, k))
            .collect()
    }

    /// Whether the plant may start tick `k`.
    pub fn may_start(&self, k: u64) -> bool {
        ComponentId::ALL
            .into_iter()
            .all(|c| self.handled(c) >= self.required(c, k))
    }

    /// Whether every component (the recorder included) has handled all `ticks` ticks.
    pub fn all_handled(&self, ticks: u64) -> bool {
        ComponentId::ALL
            .into_iter()
            .filter(|c| *c != ComponentId::SimPlant)
            .all(|c| self.handled(c) >= ticks)
    }
}

/// What an [`AckGate`] says about a tick.
#[derive(Debug, Clone, PartialEq)]
pub enum GateState {
    /// Every upstream has acknowledged the tick; its acks, in upstream order.
    Ready(Vec<TickAck>),
    /// Some upstream has not handled it yet.
    Waiting,
    /// The plant said the run is over (its final ack arrived and nothing is pending).
    Finished,
}

/// A component's queue of its upstream components' acknowledgements.
#[derive(Debug, Clone)]
pub struct AckGate {
    upstream: Vec<ComponentId>,
    queues: Vec<VecDeque<TickAck>>,
    /// Acks that skipped ticks (only possible if a buffer overflowed: never in lockstep).
    skipped_ticks: u64,
    final_seen: bool,
    /// `faults.kind = "restart"`: the ticks the thermal estimator (if upstream) is
    /// down, ready for it with a zero ack (nothing published).
    restarts: Option<(usize, RestartPlan)>,
}

impl AckGate {
    pub fn new(upstream: &[ComponentId]) -> Self {
        Self {
            upstream: upstream.to_vec(),
            queues: vec![VecDeque::new(); upstream.len()],
            skipped_ticks: 0,
            final_seen: false,
            restarts: None,
        }
    }

    /// The gate of a run with `faults.kind = "restart"` (`plan`): at the thermal
    /// estimator's down ticks its ack is not waited for ([`RestartPlan`]).
    pub fn with_restarts(mut self, plan: Option<RestartPlan>) -> Self {
        let i = self
            .upstream
            .iter()
            .position(|c| *c == ComponentId::ThermalEstimator);
        self.restarts = i.zip(plan);
        self
    }

    /// Queues an ack received from `from`. The plant's final ack is remembered and
    /// not queued.
    pub fn push(&mut self, from: ComponentId, ack: TickAck) {
        if ack.flags & ack_flags::FINAL != 0 {
            self.final_seen = true;
            return;
        }
        if let Some(i) = self.upstream.iter().position(|c| *c == from) {
            self.queues[i].push_back(ack);
        }
    }

    /// Whether the plant's final ack arrived.
    pub fn final_seen(&self) -> bool {
        self.final_seen
    }

    /// Ticks some upstream skipped (its ack for the tick never arrived).
    pub fn skipped_ticks(&self) -> u64 {
        self.skipped_ticks
    }

    /// The latest of the upstreams' oldest queued acks, once each has one: the first
    /// tick that may be complete for a process that joined late (realtime restart).
    pub fn first_complete(&self) -> Option<u64> {
        self.queues
            .iter()
            .map(|q| q.front().map(|a| a.header.tick))
            .try_fold(0, |m, t| t.map(|t| m.max(t)))
    }

    /// The state of tick `t`. Stale acks (ticks before `t`) are discarded. `Ready`
    /// removes the tick's acks from the queues.
    pub fn take(&mut self, t: u64) -> GateState {
        let mut all = true;
        let down = match &self.restarts {
            Some((i, p)) if p.down(t) => Some(*i),
            _ => None,
        };
        for (i, q) in self.queues.iter_mut().enumerate() {
            while q.front().is_some_and(|a| a.header.tick < t) {
                q.pop_front();
            }
            match q.front() {
                _ if down == Some(i) => {}
                Some(a) if a.header.tick == t => {}
                Some(_) => {
                    // This upstream moved past `t` without acknowledging it.
                    self.skipped_ticks += 1;
                    all = false;
                }
                None => all = false,
            }
        }
        if all {
            let mut acks: Vec<TickAck> = Vec::with_capacity(self.queues.len());
            for (i, q) in self.queues.iter_mut().enumerate() {
                if down == Some(i) {
                    // The crashed estimator's tick: nothing published.
                    let mut a = TickAck::default();
                    a.header.tick = t;
                    a.component = ComponentId::ThermalEstimator.code();
                    acks.push(a);
                } else {
                    acks.push(q.pop_front().expect("checked above"));
                }
            }
            // A zero ack takes its sim time from the others (every gate with the
            // estimator upstream has another upstream).
            if let Some(i) = down {
                let ns = acks
                    .iter()
                    .enumerate()
                    .find(|(j, _)| *j != i)
                    .map_or(0, |(_, a)| a.header.sim_time_ns);
                acks[i].header.sim_time_ns = ns;
            }
            GateState::Ready(acks)
        } else if self.final_seen {
            GateState::Finished
        } else {
            GateState::Waiting
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ComponentId::*;

    fn ack(tick: u64) -> TickAck {
        let mut a = TickAck::default();
        a.header.tick = tick;
        a
    }

    fn restart_plan() -> RestartPlan {
        let s = updraft_interfaces::Scenario {
            duration_s: 10.0,
            faults: updraft_interfaces::FaultConfig {
                kind: updraft_interfaces::FaultKind::Restart,
                start_s: 1.0,
                duration_s: 0.1,
                ..Default::default()
            },
            ..Default::default()
        };
        // 50 Hz: the estimator is down at ticks 50..55.
        RestartPlan::of(&s).unwrap()
    }

    #[test]
    fn a_crashed_estimators_down_ticks_count_as_handled_and_pass_the_gates() {
        let plan = restart_plan();
        let mut b = Barrier::new(1).with_restarts(Some(plan.clone()));
        for c in ComponentId::ALL {
            b.acknowledge(c, 49);
        }
        // The estimator died at tick 50: nobody waits for its ticks 50..55.
        assert_eq!(b.handled(ThermalEstimator), 55);
        for c in ComponentId::ALL {
            if c != ThermalEstimator {
                b.acknowledge(c, 54);
            }
        }
        assert!(b.may_start(55));
        assert!(!b.may_start(56), "tick 55 is the new process's");
        // Guidance's gate: zero acks for the estimator at 50..55, its own from 55.
        let mut g = AckGate::new(SoaringGuidance.upstream()).with_restarts(Some(plan));
        for k in 50..56 {
            for c in SoaringGuidance.upstream() {
                if *c != ThermalEstimator || k == 55 {
                    let mut a = ack(k);
                    a.header.sim_time_ns = k * 20_000_000;
                    g.push(*c, a);
                }
            }
        }
        for k in 50..55 {
            let GateState::Ready(acks) = g.take(k) else {
                panic!("tick {k} not ready");
            };
            assert_eq!(acks[3].published, Default::default());
            assert_eq!(acks[3].header.sim_time_ns, k * 20_000_000);
        }
        assert!(matches!(g.take(55), GateState::Ready(_)));
        assert_eq!(g.take(56), GateState::Waiting);
        // Without the plan the same acks leave tick 50 waiting.
        let mut plain = AckGate::new(SoaringGuidance.upstream());
        for c in &SoaringGuidance.upstream()[..3] {
            plain.push(*c, ack(50));
        }
        assert_eq!(plain.take(50), GateState::Waiting);
    }

    #[test]
    fn strict_loop_needs_every_component_at_the_previous_tick() {
        let mut b = Barrier::new(1);
        assert!(b.may_start(0));
        assert!(!b.may_start(1));
        for c in [
            SensorBridge,
            EnergyEstimator,
            ThermalEstimator,
            SoaringGuidance,
        ] {
            b.acknowledge(c, 0);
        }
        // The recorder has a window: it does not hold tick 1 back.
        assert!(b.may_start(1));
        assert!(!b.may_start(2));
        assert_eq!(
            b.blockers(2),
            vec![
                SensorBridge,
                EnergyEstimator,
                ThermalEstimator,
                SoaringGuidance
            ]
        );
    }

    #[test]
    fn latency_lets_d_ticks_be_in_flight() {
        let mut b = Barrier::new(3);
        // Ticks 0, 1, 2 need nothing; tick 3 needs tick 0 handled by everyone.
        assert!(b.may_start(2));
        assert!(!b.may_start(3));
        for c in [
            SensorBridge,
            EnergyEstimator,
            ThermalEstimator,
            SoaringGuidance,
        ] {
            b.acknowledge(c, 0);
        }
        assert!(b.may_start(3));
        assert!(!b.may_start(4));
    }

    #[test]
    fn the_recorder_holds_the_plant_beyond_its_window() {
        let mut b = Barrier::new(1);
        let k = 1 + RECORDER_WINDOW_TICKS + 5;
        for c in [
            SensorBridge,
            EnergyEstimator,
            ThermalEstimator,
            SoaringGuidance,
        ] {
            b.acknowledge(c, k - 1);
        }
        assert_eq!(b.blockers(k), vec![FlightRecorder]);
        b.acknowledge(FlightRecorder, k - 1 - RECORDER_WINDOW_TICKS);
        assert!(b.may_start(k));
        assert!(!b.all_handled(k));
        b.acknowledge(FlightRecorder, k - 1);
        assert!(b.all_handled(k));
    }

    #[test]
    fn gate_releases_a_tick_once_every_upstream_acknowledged_it() {
        let mut g = AckGate::new(&[SimPlant, SensorBridge]);
        g.push(SimPlant, ack(0));
        g.push(SimPlant, ack(1));
        assert_eq!(g.take(0), GateState::Waiting);
        g.push(SensorBridge, ack(0));
        match g.take(0) {
            GateState::Ready(a) => assert_eq!(a.len(), 2),
            s => panic!("{s:?}"),
        }
        assert_eq!(g.take(1), GateState::Waiting);
        let f = TickAck {
            flags: ack_flags::FINAL,
            ..Default::default()
        };
        g.push(SimPlant, f);
        assert_eq!(g.take(1), GateState::Finished);
    }

    #[test]
    fn gate_counts_skipped_ticks() {
        let mut g = AckGate::new(&[SimPlant]);
        g.push(SimPlant, ack(2));
        assert_eq!(g.take(1), GateState::Waiting);
        assert_eq!(g.skipped_ticks(), 1);
        assert!(matches!(g.take(2), GateState::Ready(_)));
    }
}
