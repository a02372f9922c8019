//! The bench's component processes: their names, codes and who feeds whom.
//!
//! The data graph here is the lockstep contract: a component handles tick `t` once each
//! of its [`ComponentId::upstream`] components has acknowledged `t`, and after a batch
//! of ticks it wakes its [`ComponentId::downstream`] components. It mirrors the
//! in-process pipeline's composition order (plant → sensors → energy → estimator →
//! guidance → plant, `d` ticks later).

use std::fmt;
use std::str::FromStr;

use updraft_interfaces::component_code;

/// One component process of the bench.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum ComponentId {
    SimPlant,
    SensorBridge,
    EnergyEstimator,
    ThermalEstimator,
    SoaringGuidance,
    FlightRecorder,
    /// A logged flight (IGC) in place of the plant and the sensor bridge
    /// (`updraft run --replay`): one process that takes both their roles in the
    /// protocol ([`ComponentId::ROLES_OF_LOG_REPLAY`]), so the graph below is the same.
    LogReplay,
    /// Companion-computer mode: stands in for sensor-bridge (and for sim-plant with a
    /// live autopilot) on the bus, fed over MAVLink. Not one of [`Self::ALL`], the
    /// bench's graph: it publishes the acks of the roles it takes.
    MavlinkBridge,
}

impl ComponentId {
    /// Every component, in pipeline order.
    pub const ALL: [ComponentId; 6] = [
        Self::SimPlant,
        Self::SensorBridge,
        Self::EnergyEstimator,
        Self::ThermalEstimator,
        Self::SoaringGuidance,
        Self::FlightRecorder,
    ];

    /// Every process `updraft component` can run: the graph's and the stand-ins.
    pub const PROCESSES: [ComponentId; 8] = [
        Self::SimPlant,
        Self::SensorBridge,
        Self::EnergyEstimator,
        Self::ThermalEstimator,
        Self::SoaringGuidance,
        Self::FlightRecorder,
        Self::LogReplay,
        Self::MavlinkBridge,
    ];

    /// The components whose place the log replay takes (it acks as both).
    pub const ROLES_OF_LOG_REPLAY: [ComponentId; 2] = [Self::SimPlant, Self::SensorBridge];

    /// Process name, as in `updraft component <name>` and in service names.
    pub fn name(self) -> &'static str {
        match self {
            Self::SimPlant => "sim-plant",
            Self::SensorBridge => "sensor-bridge",
            Self::EnergyEstimator => "energy-estimator",
            Self::ThermalEstimator => "thermal-estimator",
            Self::SoaringGuidance => "soaring-guidance",
            Self::FlightRecorder => "flight-recorder",
            Self::LogReplay => "log-replay",
            Self::MavlinkBridge => "mavlink-bridge",
        }
    }

    /// Code carried in `Health::component` and `TickAck::component`.
    pub fn code(self) -> u32 {
        match self {
            Self::SimPlant => component_code::SIM_PLANT,
            Self::SensorBridge => component_code::SENSOR_BRIDGE,
            Self::EnergyEstimator => component_code::ENERGY_ESTIMATOR,
            Self::ThermalEstimator => component_code::THERMAL_ESTIMATOR,
            Self::SoaringGuidance => component_code::SOARING_GUIDANCE,
            Self::FlightRecorder => component_code::FLIGHT_RECORDER,
            Self::LogReplay => component_code::LOG_REPLAY,
            Self::MavlinkBridge => component_code::MAVLINK_BRIDGE,
        }
    }

    /// The component of a code.
    pub fn from_code(code: u32) -> Option<Self> {
        Self::PROCESSES.into_iter().find(|c| c.code() == code)
    }

    /// Components whose tick acknowledgements (and data) this one waits for before it
    /// handles a tick. The plant's own input (guidance, `d` ticks late) and the
    /// barrier are handled by the plant's shell, so it lists none here; the recorder
    /// waits for everyone.
    pub fn upstream(self) -> &'static [ComponentId] {
        match self {
            Self::SimPlant | Self::MavlinkBridge | Self::LogReplay => &[],
            Self::SensorBridge => &[Self::SimPlant],
            Self::EnergyEstimator => &[Self::SensorBridge],
            Self::ThermalEstimator => &[Self::SensorBridge, Self::EnergyEstimator],
            Self::SoaringGuidance => &[
                Self::SimPlant,
                Self::SensorBridge,
                Self::EnergyEstimator,
                Self::ThermalEstimator,
            ],
            Self::FlightRecorder => &[
                Self::SimPlant,
                Self::SensorBridge,
                Self::EnergyEstimator,
                Self::ThermalEstimator,
                Self::SoaringGuidance,
            ],
        }
    }

    /// Whether this component transitively waits for `other` (or is it).
    pub fn depends_on(self, other: ComponentId) -> bool {
        self == other || self.upstream().iter().any(|u| u.depends_on(other))
    }

    /// Components to wake after this one has handled a batch of ticks: those for which
    /// it is the last upstream to finish a tick (it depends on all their other
    /// upstreams, so when it has handled tick `t` they have too). Waking the others
    /// would be a wasted wake-up: they would find the tick still incomplete. Guidance
    /// closes the loop (it wakes the plant); the recorder is woken by the plant every
    /// few ticks (so that it batches, see `lockstep`) and wakes the plant back.
    pub fn downstream(self) -> Vec<ComponentId> {
        let mut v: Vec<ComponentId> = Self::ALL
            .into_iter()
            .filter(|d| {
                *d != Self::FlightRecorder
                    && d.upstream().contains(&self)
                    && d.upstream().iter().all(|u| self.depends_on(*u))
            })
            .collect();
        if matches!(self, Self::SoaringGuidance | Self::FlightRecorder) {
            v.push(Self::SimPlant);
        }
        v
    }
}

impl fmt::Display for ComponentId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for ComponentId {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Self::PROCESSES
            .into_iter()
            .find(|c| c.name() == s)
            .ok_or_else(|| {
                let names: Vec<&str> = Self::PROCESSES.iter().map(|c| c.name()).collect();
                format!(
                    "unknown component {s:?}: expected one of {}",
                    names.join(", ")
                )
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_and_codes_round_trip() {
        for c in ComponentId::PROCESSES {
            assert_eq!(c.name().parse::<ComponentId>().unwrap(), c);
            assert_eq!(ComponentId::from_code(c.code()), Some(c));
        }
        assert!("plant".parse::<ComponentId>().is_err());
    }

    #[test]
    fn graph_is_the_pipeline_order() {
        use ComponentId::*;
        // One wake-up per hop of the chain, none wasted.
        assert_eq!(SimPlant.downstream(), vec![SensorBridge]);
        assert_eq!(SensorBridge.downstream(), vec![EnergyEstimator]);
        assert_eq!(EnergyEstimator.downstream(), vec![ThermalEstimator]);
        assert_eq!(ThermalEstimator.downstream(), vec![SoaringGuidance]);
        // Guidance closes the loop: it wakes the plant.
        assert_eq!(SoaringGuidance.downstream(), vec![SimPlant]);
        assert_eq!(FlightRecorder.downstream(), vec![SimPlant]);
        // Every upstream component comes earlier in pipeline order (no cycle but the
        // plant's delayed input).
        for c in ComponentId::ALL {
            for u in c.upstream() {
                assert!(u < &c, "{u} feeds {c}");
            }
        }
    }
}
