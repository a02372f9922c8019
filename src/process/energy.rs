//! The energy-estimator process: the `NavState` and `AirData` published at tick `k` in,
//! `EnergyRate` of tick `k` out (the `updraft_energy_estimator` core, unchanged).

use updraft_energy_estimator::EnergyEstimator;
use updraft_interfaces::{AirData, EnergyRate, NavState, topics};
use updraft_runtime::{ComponentId, In, Out, RuntimeError};

use super::{Ending, ProcessConfig, Shell, Stage, TickIn, take};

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

    fn handle(&mut self, t: &TickIn, published: &mut [u32; 8]) -> Result<(), RuntimeError> {
        let up = Self::ID.upstream();
        let nav = take(
            &mut self.nav_in,
            t.count(up, ComponentId::SensorBridge, topics::NAV_STATE),
            t.tick,
        )?;
        let air = take(
            &mut self.air_in,
            t.count(up, ComponentId::SensorBridge, topics::AIR_DATA),
            t.tick,
        )?;
        if let Some(rate) = self
            .core
            .step(t.tick, t.sim_time_ns, nav.as_ref(), air.as_ref())
        {
            self.rate_out.send(&rate, published)?;
        }
        Ok(())
    }

    fn rejected_inputs(&self) -> u64 {
        self.core.rejected_inputs()
    }
}

pub fn run(cfg: &ProcessConfig) -> Result<Ending, RuntimeError> {
    let shell = Shell::open(ComponentId::EnergyEstimator, cfg)?;
    let mut stage = Energy {
        core: EnergyEstimator::new(&cfg.scenario),
        nav_in: shell.bus.subscriber(topics::NAV_STATE)?,
        air_in: shell.bus.subscriber(topics::AIR_DATA)?,
        rate_out: shell.bus.publisher(topics::ENERGY_RATE)?,
    };
    super::run_stage(shell, &mut stage)
}
