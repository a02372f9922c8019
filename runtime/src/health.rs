//! A component's [`Health`] message: once per second of sim time, and a last one when
//! it stops. In lockstep its figures are deterministic (the late and missing counts
//! stay 0), so two runs with the same seed record the same Health messages.

use updraft_interfaces::{Header, Health, Scenario};

use crate::component::ComponentId;

/// Health states of [`Health::state`].
pub mod state {
    pub const STARTING: u32 = 0;
    pub const RUNNING: u32 = 1;
    pub const DEGRADED: u32 = 2;
    pub const STOPPING: u32 = 3;
}

/// Counters a component keeps for its Health messages.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Counters {
    pub ticks_handled: u64,
    /// Inputs the core rejected (invalid values).
    pub rejected_inputs: u64,
    /// Inputs that arrived after their deadline (realtime clock).
    pub late_inputs: u64,
    /// Inputs that were not there by their deadline.
    pub missing_inputs: u64,
    /// Of the rejected inputs, those refused for their time stamp.
    pub clock_refusals: u64,
    /// Of the rejected inputs, those refused as implausible.
    pub implausible_inputs: u64,
    /// Faults injected by this component (`[faults]`).
    pub faults_injected: u64,
    /// Times the estimator started afresh.
    pub restarts: u64,
}

/// Decides when a Health message is due and builds it.
#[derive(Debug, Clone)]
pub struct HealthReporter {
    component: u32,
    plant_hz: f64,
    seq: u64,
}

impl HealthReporter {
    pub fn new(me: ComponentId, scenario: &Scenario) -> Self {
        Self {
            component: me.code(),
            plant_hz: scenario.clock.plant_hz,
            seq: 0,
        }
    }

    fn sim_second(&self, tick: u64) -> u64 {
        // Whole seconds at the start of `tick`, from the same rounding as
        // `Scenario::tick_time_ns`.
        ((tick as f64 * 1e9 / self.plant_hz).round() as u64) / 1_000_000_000
    }

    /// Whether a Health message is due after handling `tick`: the tick is the last of
    /// a sim second.
    pub fn due(&self, tick: u64) -> bool {
        self.sim_second(tick + 1) != self.sim_second(tick)
    }

    /// The Health message for `tick` (its sim time `sim_time_ns`).
    pub fn report(&mut self, tick: u64, sim_time_ns: u64, state: u32, c: &Counters) -> Health {
        let h = Health {
            header: Header {
                sim_time_ns,
                tick,
                seq: self.seq,
            },
            component: self.component,
            state,
            ticks_handled: c.ticks_handled,
            rejected_inputs: c.rejected_inputs,
            late_inputs: c.late_inputs,
            missing_inputs: c.missing_inputs,
            clock_refusals: c.clock_refusals,
            implausible_inputs: c.implausible_inputs,
            faults_injected: c.faults_injected,
            restarts: c.restarts,
        };
        self.seq += 1;
        h
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn due_once_per_sim_second() {
        let s = Scenario::default();
        let r = HealthReporter::new(ComponentId::SensorBridge, &s);
        let due: Vec<u64> = (0..200).filter(|t| r.due(*t)).collect();
        assert_eq!(due, vec![49, 99, 149, 199]);
        let mut s3 = Scenario::default();
        s3.clock.plant_hz = 3.0;
        let r = HealthReporter::new(ComponentId::SensorBridge, &s3);
        let due: Vec<u64> = (0..9).filter(|t| r.due(*t)).collect();
        assert_eq!(due, vec![2, 5, 8]);
    }

    #[test]
    fn reports_count_their_own_sequence() {
        let s = Scenario::default();
        let mut r = HealthReporter::new(ComponentId::ThermalEstimator, &s);
        let c = Counters {
            ticks_handled: 50,
            rejected_inputs: 2,
            ..Default::default()
        };
        let a = r.report(49, 980_000_000, state::RUNNING, &c);
        let b = r.report(99, 1_980_000_000, state::RUNNING, &c);
        assert_eq!((a.header.seq, b.header.seq), (0, 1));
        assert_eq!(
            a.component,
            updraft_interfaces::component_code::THERMAL_ESTIMATOR
        );
        assert_eq!(a.rejected_inputs, 2);
    }
}
