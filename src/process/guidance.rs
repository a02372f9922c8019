//! The soaring-guidance process: the `NavState` and `ThermalEstimate` published at tick
//! `k` (and `PlantTruth[k]` when `guidance.target = truth`) in, the `GuidanceCommand`
//! of tick `k` out (the `updraft_soaring_guidance` core, unchanged). It closes the
//! loop: it wakes the plant, which applies the command at tick `k + d`.

use updraft_interfaces::{
    GuidanceCommand, GuidanceTarget, NavState, PlantTruth, ThermalEstimate, streams, topics,
};
use updraft_runtime::{ComponentId, In, Out, RuntimeError};
use updraft_soaring_guidance::Guidance;

use super::{Ending, ProcessConfig, Shell, Stage, TickIn, take};

struct GuidanceStage {
    core: Guidance,
    use_truth: bool,
    truth_in: In<PlantTruth>,
    nav_in: In<NavState>,
    estimate_in: In<ThermalEstimate>,
    command_out: Out<GuidanceCommand>,
}

impl Stage for GuidanceStage {
    const ID: ComponentId = ComponentId::SoaringGuidance;

    fn drain(&mut self) -> Result<(), RuntimeError> {
        self.truth_in.drain()?;
        self.nav_in.drain()?;
        self.estimate_in.drain()?;
        Ok(())
    }

    fn handle(&mut self, t: &TickIn, published: &mut [u32; 8]) -> Result<(), RuntimeError> {
        let up = Self::ID.upstream();
        let truth = take(
            &mut self.truth_in,
            t.count(up, ComponentId::SimPlant, topics::PLANT_TRUTH),
            t.tick,
        )?;
        let nav = take(
            &mut self.nav_in,
            t.count(up, ComponentId::SensorBridge, topics::NAV_STATE),
            t.tick,
        )?;
        let estimate = take(
            &mut self.estimate_in,
            t.count(up, ComponentId::ThermalRapf, topics::THERMAL_ESTIMATE),
            t.tick,
        )?;
        let truth = if self.use_truth { truth.as_ref() } else { None };
        let cmd = self.core.step(
            t.tick,
            t.sim_time_ns,
            nav.as_ref(),
            truth,
            estimate.as_ref(),
        );
        self.command_out.send(&cmd, published)
    }

    fn rejected_inputs(&self) -> u64 {
        self.core.rejected_inputs()
    }
}

pub fn run(cfg: &ProcessConfig) -> Result<Ending, RuntimeError> {
    let s = &cfg.scenario;
    let shell = Shell::open(ComponentId::SoaringGuidance, cfg)?;
    let mut stage = GuidanceStage {
        core: Guidance::new(s, streams::derive_seed(s.seed, streams::GUIDANCE)),
        use_truth: s.guidance.target == GuidanceTarget::Truth,
        truth_in: shell.bus.subscriber(topics::PLANT_TRUTH)?,
        nav_in: shell.bus.subscriber(topics::NAV_STATE)?,
        estimate_in: shell.bus.subscriber(topics::THERMAL_ESTIMATE)?,
        command_out: shell.bus.publisher(topics::GUIDANCE_COMMAND)?,
    };
    super::run_stage(shell, &mut stage)
}
