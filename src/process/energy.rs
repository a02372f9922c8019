//! The energy-estimator process: the `NavState` and `AirData` published at tick `k` in,
//! `EnergyRate` of tick `k` out (the `updraft_energy_estimator` core).

use updraft_energy_estimator::EnergyEstimator;
use updraft_interfaces::{AirData, Component, EnergyRate, NavState, Topic, TopicCounts, component};
use updraft_runtime::{ComponentId, In, Out, RuntimeError};

use updraft_runtime::shell::{Ending, ProcessConfig, Shell, Stage, TickIn, run_stage};

struct Energy {
    core: EnergyEstimator,
    nav_in: In<NavState>,
    air_in: In<AirData>,
    rate_out: Out<EnergyRate>,
}

impl Stage for Energy {
    const ID: ComponentId = ComponentId::EnergyEstimator;

    fn drain(&mut self) -> Result<(), RuntimeError> {
        self.nav_in.drain()?;
        self.air_in.drain()?;
        Ok(())
    }

    fn handle(&mut self, t: &TickIn, published: &mut TopicCounts) -> Result<(), RuntimeError> {
        let nav = t.take(&mut self.nav_in, ComponentId::SensorBridge)?;
        let air = t.take(&mut self.air_in, ComponentId::SensorBridge)?;
        let tick = t.core_tick();
        if let Some(rate) = Component::step(&mut self.core, tick, (nav.as_ref(), air.as_ref())) {
            self.rate_out.send(&rate, published)?;
        }
        Ok(())
    }

    fn rejected_inputs(&self) -> u64 {
        self.core.rejected_inputs()
    }

    fn fault_counts(&self) -> updraft_runtime::shell::FaultCounts {
        updraft_runtime::shell::FaultCounts {
            clock_refusals: self.core.clock_refusals(),
            implausible_inputs: self.core.implausible(),
            ..Default::default()
        }
    }
}

pub fn run(cfg: &ProcessConfig) -> Result<Ending, RuntimeError> {
    let shell = Shell::open::<Energy>(cfg)?;
    let mut stage = Energy {
        core: component::build(&cfg.scenario),
        nav_in: shell.bus.subscriber(Topic::NavState)?,
        air_in: shell.bus.subscriber(Topic::AirData)?,
        rate_out: shell.bus.publisher(Topic::EnergyRate)?,
    };
    run_stage(shell, &mut stage)
}
