//! The in-process pipeline: every component core composed tick by tick, and the run
//! summary ([`summary`]).
//!
//! This is THE one place the composition order lives. The multi-process lockstep bench
//! wraps the same cores as separate processes and must reproduce exactly what this
//! module does, message for message.
//!
//! # What each core sees at tick `k` (d = `clock.command_latency_ticks` ≥ 1)
//!
//! 1. **sim-plant** ([`Plant`]) gets the [`GuidanceCommand`] produced at tick
//!    `k − d` (none for `k < d`: it keeps its initial command, wings level at cruise
//!    speed) and publishes `PlantTruth` of tick `k` (tick 0 is the initial state; tick
//!    `k ≥ 1` integrates from `k − 1` to `k`).
//! 2. **sensor-bridge** ([`SensorBridge`]) gets `PlantTruth[k]` and publishes, at
//!    tick `k`, `NavState` and `AirData` carrying the truth of tick
//!    `k − sensors.latency_ticks` (nothing before that exists; either may be dropped).
//! 3. **energy-estimator** ([`EnergyEstimator`]) gets the `NavState` and
//!    `AirData` published at tick `k` (those that were not dropped) and publishes
//!    `EnergyRate` of tick `k` when it has a matching, valid pair.
//! 4. **the estimator** ([`Estimator`]: whichever `filter.kind` names) gets, at tick
//!    `k`, only if an `EnergyRate` was published at tick `k`, that `EnergyRate` and
//!    the `NavState` published at tick `k` (the one it was computed from); it publishes a
//!    `ThermalEstimate` at tick `k` when an update is due (at `filter.update_hz`).
//! 5. **soaring-guidance** ([`Guidance`]) gets the `NavState` published at tick
//!    `k` (if any; it keeps the last one otherwise), the `ThermalEstimate` published at
//!    tick `k` (if any) and — only when `guidance.target = truth` — `PlantTruth[k]`
//!    (for the true thermal centre, the paper's set-up), and the `EnergyRate` of tick
//!    `k` if one was published (the soaring state machine's lift trigger); it publishes the
//!    `GuidanceCommand` of tick `k`, which acts on the plant at tick `k + d`.
//!
//! Every message's header carries `tick = k`; `sim_time_ns` is the tick's time, except
//! for the sensor messages, whose `sim_time_ns` is the time of the truth they carry
//! (the measurement instant; `EnergyRate.source_time_ns` repeats it).
//!
//! # The end of a run
//! The plant decides ([`Plant::ended`]): ticks run from 0 to `scenario.total_ticks()`
//! inclusive (`duration_s` of sim time), or end with the tick in which the aircraft
//! touches the ground or leaves the region; the last tick is still handled by every
//! core and returned. The next
//! [`Pipeline::step`] returns `None`, and [`Pipeline::end`] says why.
//!
//! The particle cloud and the health topics are not produced in-process (they are
//! observability of the process shells, not inputs of any core).

pub mod summary;

use std::collections::VecDeque;

use serde::{Deserialize, Serialize};
use updraft_energy_estimator::EnergyEstimator;
use updraft_estimators::Estimator;
use updraft_interfaces::{
    AirData, Component, EnergyRate, GuidanceCommand, NavState, PlantTruth, Scenario, ScenarioError,
    ThermalEstimate, Tick, component::build,
};
use updraft_models::draw::resolve_draw;
use updraft_sensor_bridge::SensorBridge;
use updraft_sim_plant::{Plant, PlantError};
use updraft_soaring_guidance::{Guidance, GuidanceInput};

pub use summary::{
    FaultCounts, FaultSummary, RunSummary, SoaringSummary, soaring_summary, summarize,
};
pub use updraft_interfaces::RunEnd;

/// Every message produced in one tick.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TickMessages {
    pub tick: u64,
    pub truth: PlantTruth,
    pub nav: Option<NavState>,
    pub air: Option<AirData>,
    pub energy: Option<EnergyRate>,
    pub estimate: Option<ThermalEstimate>,
    pub command: GuidanceCommand,
}

/// One tick's messages, the truth borrowed (what [`Pipeline::step_with`] hands out:
/// [`run`] copies the ~700 B truth once, into the record, instead of through a
/// [`TickMessages`]).
#[derive(Debug, Clone, Copy)]
struct TickRef<'a> {
    tick: u64,
    truth: &'a PlantTruth,
    nav: Option<NavState>,
    air: Option<AirData>,
    energy: Option<EnergyRate>,
    estimate: Option<ThermalEstimate>,
    command: GuidanceCommand,
}

/// Every message of a whole run, per topic in tick order, and why it ended.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct RunRecord {
    pub truths: Vec<PlantTruth>,
    pub navs: Vec<NavState>,
    pub airs: Vec<AirData>,
    pub energies: Vec<EnergyRate>,
    pub estimates: Vec<ThermalEstimate>,
    pub commands: Vec<GuidanceCommand>,
    /// `None` only for an empty record.
    pub end: Option<RunEnd>,
    /// What the cores counted of the injected fault (all 0 without one).
    #[serde(default)]
    pub fault_counts: FaultCounts,
}

impl RunRecord {
    /// Number of messages of every topic.
    pub fn message_count(&self) -> u64 {
        (self.truths.len()
            + self.navs.len()
            + self.airs.len()
            + self.energies.len()
            + self.estimates.len()
            + self.commands.len()) as u64
    }

    /// The summary of this run (the end reason filled in); `scenario` is the one the
    /// run was made from (its draw, if any, is resolved here again: the drawn values
    /// are reported).
    pub fn summary(&self, scenario: &Scenario) -> RunSummary {
        let mut s = summarize(
            &resolve_draw(scenario),
            &self.truths,
            &self.estimates,
            &self.energies,
            &self.navs,
        );
        s.end_reason = self.end.map(|e| e.name().to_string());
        s.messages.recorded = self.message_count();
        s.soaring = summary::soaring_summary(
            &resolve_draw(scenario),
            &self.truths,
            &self.estimates,
            &self.commands,
        );
        if let Some(f) = &mut s.faults {
            f.set_counts(self.fault_counts);
        }
        s
    }

    fn push(&mut self, m: TickRef<'_>) {
        self.truths.push(*m.truth);
        self.navs.extend(m.nav);
        self.airs.extend(m.air);
        self.energies.extend(m.energy);
        self.estimates.extend(m.estimate);
        self.commands.push(m.command);
    }
}

/// A pipeline that could not be built.
#[derive(Debug, Clone, PartialEq)]
pub enum PipelineError {
    Scenario(ScenarioError),
    Plant(PlantError),
}

impl std::fmt::Display for PipelineError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Scenario(e) => write!(f, "{e}"),
            Self::Plant(e) => write!(f, "cannot build the plant: {e}"),
        }
    }
}

impl std::error::Error for PipelineError {}

/// The in-process composition of every core.
#[derive(Debug)]
pub struct Pipeline {
    scenario: Scenario,
    plant: Plant,
    sensors: SensorBridge,
    energy: EnergyEstimator,
    estimator: Estimator,
    guidance: Guidance,
    /// Commands produced but not yet acting, oldest first (at most d).
    pending: VecDeque<GuidanceCommand>,
    tick: u64,
    end: Option<RunEnd>,
}

impl Pipeline {
    /// Builds every core from the scenario (validated first; a `[thermal_field.draw]`
    /// resolved by [`resolve_draw`] first, so every core sees the same concrete
    /// thermals); each derives its own random stream from the scenario's seed.
    pub fn new(scenario: &Scenario) -> Result<Self, PipelineError> {
        scenario.validate().map_err(PipelineError::Scenario)?;
        let scenario = &resolve_draw(scenario);
        scenario.validate().map_err(PipelineError::Scenario)?;
        let d = scenario.command_latency_ticks() as usize;
        Ok(Self {
            scenario: scenario.clone(),
            plant: Plant::from_scenario(scenario).map_err(PipelineError::Plant)?,
            sensors: build(scenario),
            energy: build(scenario),
            estimator: build(scenario),
            guidance: build(scenario),
            pending: VecDeque::with_capacity(d + 1),
            tick: 0,
            end: None,
        })
    }

    /// The concrete scenario the pipeline was built from (its draw resolved).
    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }

    /// Why the run ended (`None` while it runs).
    pub fn end(&self) -> Option<RunEnd> {
        self.end
    }

    /// The estimator core (e.g. for its particle cloud).
    pub fn estimator(&self) -> &Estimator {
        &self.estimator
    }

    /// What the cores counted so far of the injected fault.
    pub fn fault_counts(&self) -> FaultCounts {
        FaultCounts {
            injected: self.sensors.faults_injected() + self.estimator.fault_restarts(),
            rejected: self.energy.rejected_inputs() + Component::rejected_inputs(&self.estimator),
            clock_refusals: self.energy.clock_refusals(),
            implausible: self.energy.implausible(),
            estimator_restarts: self.estimator.fault_restarts() + self.estimator.gap_resets(),
        }
    }

    /// The plant core (e.g. for its drag and propulsion work).
    pub fn plant(&self) -> &Plant {
        &self.plant
    }

    /// Runs one tick; `None` once the run has ended.
    pub fn step(&mut self) -> Option<TickMessages> {
        self.step_with(|m| TickMessages {
            tick: m.tick,
            truth: *m.truth,
            nav: m.nav,
            air: m.air,
            energy: m.energy,
            estimate: m.estimate,
            command: m.command,
        })
    }

    /// Runs one tick and hands its messages to `emit`; `None` once the run has ended.
    #[inline]
    fn step_with<R>(&mut self, emit: impl FnOnce(TickRef<'_>) -> R) -> Option<R> {
        if self.end.is_some() {
            return None;
        }
        let k = self.tick;
        let command = self
            .scenario
            .command_tick_for(k)
            .and_then(|_| self.pending.pop_front());
        let truth = match self.plant.step(command.as_ref()) {
            Ok(t) => t,
            Err(r) => {
                self.end = Some(r);
                return None;
            }
        };
        let tick = Tick {
            index: k,
            sim_time_ns: truth.header.sim_time_ns,
        };
        let sensed = self.sensors.step(&truth);
        let energy = Component::step(
            &mut self.energy,
            tick,
            (sensed.nav.as_ref(), sensed.air.as_ref()),
        );
        let estimate = self
            .estimator
            .step(tick, (energy.as_ref(), sensed.nav.as_ref()));
        let command = Component::step(
            &mut self.guidance,
            tick,
            GuidanceInput {
                nav: sensed.nav.as_ref(),
                truth: Some(&truth),
                estimate: estimate.as_ref(),
                energy: energy.as_ref(),
            },
        );
        self.pending.push_back(command);
        self.tick += 1;
        self.end = self.plant.ended();
        Some(emit(TickRef {
            tick: k,
            truth: &truth,
            nav: sensed.nav,
            air: sensed.air,
            energy,
            estimate,
            command,
        }))
    }
}

/// Runs a whole scenario in-process and returns every message and the end reason.
pub fn run(scenario: &Scenario) -> Result<RunRecord, PipelineError> {
    let mut p = Pipeline::new(scenario)?;
    let n = scenario.total_ticks() as usize + 1;
    let per_update = scenario.ticks_per_filter_update() as usize;
    let mut rec = RunRecord {
        truths: Vec::with_capacity(n),
        navs: Vec::with_capacity(n),
        airs: Vec::with_capacity(n),
        energies: Vec::with_capacity(n),
        estimates: Vec::with_capacity(n / per_update + 2),
        commands: Vec::with_capacity(n),
        end: None,
        fault_counts: FaultCounts::default(),
    };
    while p.step_with(|m| rec.push(m)).is_some() {}
    rec.end = p.end();
    rec.fault_counts = p.fault_counts();
    Ok(rec)
}
