//! Topic names. Every iceoryx2 service is named `updraft/<bus>/<topic>`, so that
//! benches and tests running at the same time on one host never meet.

/// Plant truth, every plant tick ([`crate::PlantTruth`]).
pub const PLANT_TRUTH: &str = "plant/truth";
/// Autopilot pose ([`crate::NavState`]).
pub const NAV_STATE: &str = "sensors/nav";
/// Air data and propulsion ([`crate::AirData`]).
pub const AIR_DATA: &str = "sensors/air";
/// The Ėa measurement ([`crate::EnergyRate`]).
pub const ENERGY_RATE: &str = "energy/rate";
/// The estimator's output ([`crate::ThermalEstimate`]).
pub const THERMAL_ESTIMATE: &str = "thermal/estimate";
/// Decimated particle cloud (slice of [`crate::Particle`], user header
/// [`crate::ParticleCloudHeader`]).
pub const PARTICLE_CLOUD: &str = "thermal/particles";
/// Guidance output ([`crate::GuidanceCommand`]).
pub const GUIDANCE_COMMAND: &str = "guidance/command";
/// Health of every component ([`crate::Health`]).
pub const HEALTH: &str = "health";

/// Every topic, in pipeline order.
pub const ALL_TOPICS: [&str; 8] = [
    PLANT_TRUTH,
    NAV_STATE,
    AIR_DATA,
    ENERGY_RATE,
    THERMAL_ESTIMATE,
    PARTICLE_CLOUD,
    GUIDANCE_COMMAND,
    HEALTH,
];

/// Default bus name.
pub const DEFAULT_BUS: &str = "default";

/// The iceoryx2 service name of `topic` on `bus`.
pub fn service_name(bus: &str, topic: &str) -> String {
    format!("updraft/{bus}/{topic}")
}

/// Checks a bus name: 1–64 characters of `[A-Za-z0-9_-]`.
pub fn validate_bus(bus: &str) -> Result<(), String> {
    if bus.is_empty() || bus.len() > 64 {
        return Err(format!(
            "bus name must be 1 to 64 characters, got {}",
            bus.len()
        ));
    }
    if let Some(c) = bus
        .chars()
        .find(|c| !(c.is_ascii_alphanumeric() || *c == '_' || *c == '-'))
    {
        return Err(format!(
            "bus name may hold only letters, digits, '_' and '-', got {c:?} in {bus:?}"
        ));
    }
    Ok(())
}

/// Lockstep control topic of one component's tick acknowledgements
/// ([`crate::TickAck`]); `component` is its process name, e.g. `sim-plant`.
/// Not one of [`ALL_TOPICS`]: it is not recorded.
pub fn tick_ack_topic(component: &str) -> String {
    format!("lockstep/ack/{component}")
}

/// Event service that wakes one component's process (iceoryx2 event, not pub/sub).
pub fn wake_topic(component: &str) -> String {
    format!("lockstep/wake/{component}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn service_names_carry_the_bus() {
        assert_eq!(service_name("t1", ENERGY_RATE), "updraft/t1/energy/rate");
        assert!(validate_bus("test-7_a").is_ok());
        assert!(validate_bus("").is_err());
        assert!(validate_bus("a/b").unwrap_err().contains("'/'"));
    }
}
