//! The embedded, named scenarios (`--scenario NAME` wherever a scenario is taken):
//! TOML files under `interfaces/scenarios/`, compiled in.

use crate::scenario::{Scenario, ScenarioError};

/// One embedded scenario: its name, a one-line description and its TOML text.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Embedded {
    /// The name `--scenario` takes.
    pub name: &'static str,
    /// What it is, in one line (`updraft scenario list`).
    pub description: &'static str,
    /// The TOML file (`interfaces/scenarios/<name>.toml`).
    pub toml: &'static str,
}

impl Embedded {
    /// The scenario, parsed and validated (the embedded files are tested to be valid).
    pub fn scenario(&self) -> Result<Scenario, ScenarioError> {
        Scenario::from_toml(self.toml)
    }
}

/// Every embedded scenario, `default` first.
pub const EMBEDDED: [Embedded; 4] = [
    Embedded {
        name: "default",
        description: "the paper's simulation: one thermal at Allen's means (zi 1401 m, w* 2.56 m/s), random passes, RAPF 600",
        toml: include_str!("../scenarios/default.toml"),
    },
    Embedded {
        name: "climatology",
        description: "the default, but every run draws its thermal (zi, w*, height, drift and wind, gains, truth model) from its seed",
        toml: include_str!("../scenarios/climatology.toml"),
    },
    Embedded {
        name: "soaring",
        description: "the soaring loop on its own: 30 min, 4 km, 1-4 drawn thermals with lifetimes, realistic sensors, a random start, the soar state machine",
        toml: include_str!("../scenarios/soaring.toml"),
    },
    Embedded {
        name: "replay",
        description: "the particle filters' settings for a logged real flight (`updraft replay`'s default): rates in time, drift around the wind, wider and stronger thermals",
        toml: include_str!("../scenarios/replay.toml"),
    },
];

/// The embedded scenario called `name`.
pub fn embedded(name: &str) -> Option<&'static Embedded> {
    EMBEDDED.iter().find(|e| e.name == name)
}

/// The embedded names, comma-separated (for error messages).
pub fn embedded_names() -> String {
    EMBEDDED
        .iter()
        .map(|e| e.name)
        .collect::<Vec<_>>()
        .join(", ")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::DrawConfig;

    #[test]
    fn every_embedded_scenario_is_valid_and_the_default_is_the_default() {
        for e in EMBEDDED {
            e.scenario()
                .unwrap_or_else(|err| panic!("{}: {err}", e.name));
        }
        assert_eq!(
            embedded("default").unwrap().scenario().unwrap(),
            Scenario::default()
        );
        let mut want = Scenario {
            name: "climatology".into(),
            ..Scenario::default()
        };
        want.thermal_field.draw = Some(DrawConfig::default());
        assert_eq!(embedded("climatology").unwrap().scenario().unwrap(), want);
        assert!(embedded("nope").is_none());
        assert_eq!(embedded_names(), "default, climatology, soaring, replay");
        let s = embedded("soaring").unwrap().scenario().unwrap();
        assert_eq!(s.guidance.mode, crate::GuidanceMode::Soar);
        assert_eq!(s.duration_s, 1800.0);
        assert_eq!(s.thermal_field.draw.as_ref().unwrap().thermals_max, 4);
    }
}
