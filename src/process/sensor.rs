//! The sensor-bridge process: `PlantTruth[k]` in, `NavState` and `AirData` of tick `k`
//! out (the `updraft_sensor_bridge` core).

use updraft_interfaces::{AirData, NavState, PlantTruth, Topic, TopicCounts, component};
use updraft_runtime::{ComponentId, In, Out, RuntimeError};
use updraft_sensor_bridge::SensorBridge;

use updraft_runtime::shell::{Ending, FaultCounts, ProcessConfig, Shell, Stage, TickIn, run_stage};

struct Sensor {
    core: SensorBridge,
    truth_in: In<PlantTruth>,
    nav_out: Out<NavState>,
    air_out: Out<AirData>,
}

impl Stage for Sensor {
    const ID: ComponentId = ComponentId::SensorBridge;

    fn drain(&mut self) -> Result<(), RuntimeError> {
        self.truth_in.drain().map(|_| ())
    }

    fn handle(&mut self, t: &TickIn, published: &mut TopicCounts) -> Result<(), RuntimeError> {
        let Some(truth) = t.take(&mut self.truth_in, ComponentId::SimPlant)? else {
            return Err(RuntimeError::Protocol(format!(
                "the plant published no truth for tick {}",
                t.tick
            )));
        };
        let out = self.core.step(&truth);
        if let Some(nav) = &out.nav {
            self.nav_out.send(nav, published)?;
        }
        if let Some(air) = &out.air {
            self.air_out.send(air, published)?;
        }
        Ok(())
    }

    fn rejected_inputs(&self) -> u64 {
        self.core.rejected_inputs()
    }

    fn fault_counts(&self) -> FaultCounts {
        FaultCounts {
            faults_injected: self.core.faults_injected(),
            ..Default::default()
        }
    }
}

pub fn run(cfg: &ProcessConfig) -> Result<Ending, RuntimeError> {
    let shell = Shell::open::<Sensor>(cfg)?;
    let s = &cfg.scenario;
    let mut stage = Sensor {
        core: component::build(s),
        truth_in: shell.bus.subscriber(Topic::PlantTruth)?,
        nav_out: shell.bus.publisher(Topic::NavState)?,
        air_out: shell.bus.publisher(Topic::AirData)?,
    };
    run_stage(shell, &mut stage)
}
