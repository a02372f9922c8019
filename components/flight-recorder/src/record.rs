//! What goes into the flight log: which payload type is recorded on which topic, and
//! the JSON form of the particle cloud (whose iceoryx2 form is a header plus a slice).

use schemars::JsonSchema;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use updraft_interfaces::{
    AirData, EnergyRate, GuidanceCommand, Header, Health, NavState, Particle, ParticleCloudHeader,
    PlantTruth, ThermalEstimate, topics,
};

/// A payload that the flight log records on one topic.
///
/// Sequence numbers are accounted per `(TOPIC, publisher_key)`: every topic has a single
/// publisher except [`topics::HEALTH`], which every component publishes to with its own
/// sequence numbers (the key is [`Health::component`]).
pub trait Recordable: Serialize + DeserializeOwned + JsonSchema {
    /// Topic name, from [`updraft_interfaces::topics`]; also the MCAP channel topic.
    const TOPIC: &'static str;
    /// Schema name in the MCAP file (the Rust type's name, as Foxglove shows it).
    const SCHEMA_NAME: &'static str;
    /// The payload's header.
    fn header(&self) -> &Header;
    /// Which publisher of the topic sent it (0 where there is only one).
    fn publisher_key(&self) -> u32 {
        0
    }
    /// Whether the decoded values are plausible (a reader counts an implausible message
    /// as undecodable, naming the value): ranges the producer guarantees.
    fn check(&self) -> Result<(), String> {
        Ok(())
    }
}

/// Largest plausible magnitude of a position or a strength in a log, m or W (10 000 km).
pub const MAX_PLAUSIBLE: f64 = 1e7;

fn plausible(name: &str, v: f64) -> Result<(), String> {
    if v.is_finite() && v.abs() <= MAX_PLAUSIBLE {
        Ok(())
    } else {
        Err(format!(
            "implausible {name} = {v:e} (|value| > {MAX_PLAUSIBLE:e} or not finite)"
        ))
    }
}

macro_rules! recordable {
    ($($t:ty => $topic:expr, $name:expr;)*) => {$(
        impl Recordable for $t {
            const TOPIC: &'static str = $topic;
            const SCHEMA_NAME: &'static str = $name;
            fn header(&self) -> &Header {
                &self.header
            }
        }
    )*};
}

recordable! {
    NavState => topics::NAV_STATE, "updraft.NavState";
    AirData => topics::AIR_DATA, "updraft.AirData";
    EnergyRate => topics::ENERGY_RATE, "updraft.EnergyRate";
    GuidanceCommand => topics::GUIDANCE_COMMAND, "updraft.GuidanceCommand";
    ParticleCloud => topics::PARTICLE_CLOUD, "updraft.ParticleCloud";
}

impl Recordable for PlantTruth {
    const TOPIC: &'static str = topics::PLANT_TRUTH;
    const SCHEMA_NAME: &'static str = "updraft.PlantTruth";
    fn header(&self) -> &Header {
        &self.header
    }
    fn check(&self) -> Result<(), String> {
        for (i, v) in self.position_ned_m.iter().enumerate() {
            plausible(&format!("position_ned_m[{i}]"), *v)?;
        }
        Ok(())
    }
}

impl Recordable for ThermalEstimate {
    const TOPIC: &'static str = topics::THERMAL_ESTIMATE;
    const SCHEMA_NAME: &'static str = "updraft.ThermalEstimate";
    fn header(&self) -> &Header {
        &self.header
    }
    fn check(&self) -> Result<(), String> {
        if !(0.0..=1.0).contains(&self.trust) {
            return Err(format!(
                "implausible trust = {} (outside [0, 1])",
                self.trust
            ));
        }
        // A diverged estimator may publish a non-finite state (the summary skips it);
        // a finite absurd one is a damaged or foreign message.
        for (i, v) in self.state_mean.iter().enumerate() {
            if v.is_finite() {
                plausible(&format!("state_mean[{i}]"), *v)?;
            }
        }
        if self.strength_w.is_finite() {
            plausible("strength_w", self.strength_w)?;
        }
        Ok(())
    }
}

impl Recordable for Health {
    const TOPIC: &'static str = topics::HEALTH;
    const SCHEMA_NAME: &'static str = "updraft.Health";
    fn header(&self) -> &Header {
        &self.header
    }
    fn publisher_key(&self) -> u32 {
        self.component
    }
}

/// The particle cloud as one JSON message: the slice topic's user header and its
/// particles (decimated by the estimator; `total_particles` is the filter's count).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct ParticleCloud {
    pub header: Header,
    /// Particles in the filter (the message may hold fewer: the cloud is decimated).
    pub total_particles: u32,
    /// The particles of this message, with their normalised weights.
    pub particles: Vec<Particle>,
}

impl ParticleCloud {
    /// Builds the JSON form from the slice topic's parts.
    pub fn from_parts(header: &ParticleCloudHeader, particles: &[Particle]) -> Self {
        Self {
            header: header.header,
            total_particles: header.total_particles,
            particles: particles.to_vec(),
        }
    }
}

/// Borrowed twin of [`ParticleCloud`], so the recorder serialises a received slice
/// without copying it; the JSON is identical (tested).
#[derive(Serialize)]
pub(crate) struct ParticleCloudRef<'a> {
    pub header: Header,
    pub total_particles: u32,
    pub particles: &'a [Particle],
}

/// Every recorded topic with its schema name and JSON schema text, in pipeline order.
pub fn topic_schemas() -> Vec<(&'static str, &'static str, String)> {
    fn one<T: Recordable>() -> (&'static str, &'static str, String) {
        let schema = schemars::schema_for!(T);
        let text = serde_json::to_string(&schema).expect("a JSON schema serialises");
        (T::TOPIC, T::SCHEMA_NAME, text)
    }
    vec![
        one::<PlantTruth>(),
        one::<NavState>(),
        one::<AirData>(),
        one::<EnergyRate>(),
        one::<ThermalEstimate>(),
        one::<ParticleCloud>(),
        one::<GuidanceCommand>(),
        one::<Health>(),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_topic_has_one_schema() {
        let s = topic_schemas();
        let mut names: Vec<&str> = s.iter().map(|t| t.0).collect();
        names.sort_unstable();
        let mut all = topics::ALL_TOPICS.to_vec();
        all.sort_unstable();
        assert_eq!(names, all);
        for (_, _, text) in &s {
            let v: serde_json::Value = serde_json::from_str(text).unwrap();
            assert!(v["properties"]["header"].is_object(), "{text}");
        }
    }

    #[test]
    fn borrowed_cloud_serialises_like_the_owned_one() {
        let h = ParticleCloudHeader {
            header: Header {
                sim_time_ns: 5,
                tick: 1,
                seq: 2,
            },
            total_particles: 600,
            count: 2,
        };
        let p = [
            Particle {
                x_m: 1.5,
                weight: 0.25,
                ..Default::default()
            },
            Particle {
                y_m: -3.0,
                weight: 0.75,
                ..Default::default()
            },
        ];
        let owned = serde_json::to_string(&ParticleCloud::from_parts(&h, &p)).unwrap();
        let borrowed = serde_json::to_string(&ParticleCloudRef {
            header: h.header,
            total_particles: 600,
            particles: &p,
        })
        .unwrap();
        assert_eq!(owned, borrowed);
        let back: ParticleCloud = serde_json::from_str(&owned).unwrap();
        assert_eq!(back.particles, p.to_vec());
    }
}
