//! The soaring-guidance process: the `NavState`, `EnergyRate` and `ThermalEstimate`
//! published at tick `k` (and `PlantTruth[k]` when `guidance.target = truth`) in, the `GuidanceCommand`
//! of tick `k` out (the `updraft_soaring_guidance` core). It closes the
//! loop: it wakes the plant, which applies the command at tick `k + d`.

use updraft_interfaces::{
    Component, EnergyRate, GuidanceCommand, NavState, PlantTruth, ThermalEstimate, Topic,
    TopicCounts, component,
};
use updraft_runtime::{ComponentId, In, Out, RuntimeError};
use updraft_soaring_guidance::{Guidance, GuidanceInput};

use updraft_runtime::shell::{Ending, ProcessConfig, Shell, Stage, TickIn, run_stage};

struct GuidanceStage {
    core: Guidance,
    truth_in: In<PlantTruth>,
    nav_in: In<NavState>,
    energy_in: In<EnergyRate>,
    estimate_in: In<ThermalEstimate>,
    command_out: Out<GuidanceCommand>,
}

impl Stage for GuidanceStage {
    const ID: ComponentId = ComponentId::SoaringGuidance;

    fn drain(&mut self) -> Result<(), RuntimeError> {
        self.truth_in.drain()?;
        self.nav_in.drain()?;
        self.energy_in.drain()?;
        self.estimate_in.drain()?;
        Ok(())
    }

    fn handle(&mut self, t: &TickIn, published: &mut TopicCounts) -> Result<(), RuntimeError> {
        let truth = t.take(&mut self.truth_in, ComponentId::SimPlant)?;
        let nav = t.take(&mut self.nav_in, ComponentId::SensorBridge)?;
        let energy = t.take(&mut self.energy_in, ComponentId::EnergyEstimator)?;
        let estimate = t.take(&mut self.estimate_in, ComponentId::ThermalEstimator)?;
        let tick = t.core_tick();
        let input = GuidanceInput {
            nav: nav.as_ref(),
            truth: truth.as_ref(),
            estimate: estimate.as_ref(),
            energy: energy.as_ref(),
        };
        let cmd = Component::step(&mut self.core, tick, input);
        self.command_out.send(&cmd, published)
    }

    fn rejected_inputs(&self) -> u64 {
        self.core.rejected_inputs()
    }

    fn degraded(&self) -> bool {
        self.core.degraded()
    }
}

pub fn run(cfg: &ProcessConfig) -> Result<Ending, RuntimeError> {
    let s = &cfg.scenario;
    let shell = Shell::open::<GuidanceStage>(cfg)?;
    let mut stage = GuidanceStage {
        core: component::build(s),
        truth_in: shell.bus.subscriber(Topic::PlantTruth)?,
        nav_in: shell.bus.subscriber(Topic::NavState)?,
        energy_in: shell.bus.subscriber(Topic::EnergyRate)?,
        estimate_in: shell.bus.subscriber(Topic::ThermalEstimate)?,
        command_out: shell.bus.publisher(Topic::GuidanceCommand)?,
    };
    run_stage(shell, &mut stage)
}
