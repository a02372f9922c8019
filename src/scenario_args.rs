//! The one set of scenario flags: every command that runs a scenario (`run`, `sim`,
//! `component`, `campaign`) flattens [`ScenarioArgs`] and gets its scenario from
//! [`ScenarioArgs::load`], which applies the overrides and validates the result the
//! same way everywhere.

use std::path::PathBuf;

use clap::Args;
use updraft_interfaces::Scenario;

use crate::Error;

/// `--scenario NAME|FILE`, `--seed N`, `--duration S`.
///
/// The fields are public and the flags have no short forms or defaults, so a command
/// with more options of its own can flatten this next to them.
#[derive(Args, Debug, Clone, Default, PartialEq)]
pub struct ScenarioArgs {
    /// An embedded scenario's name (`updraft scenario list`: default, climatology,
    /// soaring, replay) or a scenario file (TOML; `-` reads standard input; a value
    /// with a `/` or ending in `.toml` is always a file); the embedded default if
    /// omitted (`replay`, `run --replay`: the embedded `replay`).
    #[arg(long, value_name = "NAME|FILE")]
    pub scenario: Option<PathBuf>,
    /// Override the scenario's seed.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Override the scenario's duration, s of sim time.
    #[arg(long, value_name = "SECONDS")]
    pub duration: Option<f64>,
}

impl ScenarioArgs {
    /// The scenario: the file (or the embedded default), then the seed and duration
    /// overrides, then validated like a file (the error names the field and its
    /// range). A duration that moves the scenario's steady-state start is said on
    /// stderr as a `note:`.
    pub fn load(&self) -> Result<Scenario, Error> {
        let mut s = crate::scenario_cmd::load_or_default(self.scenario.as_ref())?;
        if let Some(seed) = self.seed {
            s.seed = seed;
        }
        if let Some(d) = self.duration {
            let (with_d, note) = s.with_duration(d)?;
            if let Some(note) = note {
                eprintln!("note: {note}");
            }
            s = with_d;
        }
        s.validate()?;
        Ok(s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn no_flags_give_the_embedded_default() {
        assert_eq!(ScenarioArgs::default().load().unwrap(), Scenario::default());
    }

    #[test]
    fn overrides_apply_and_are_validated() {
        let args = ScenarioArgs {
            seed: Some(42),
            duration: Some(90.0),
            ..Default::default()
        };
        let s = args.load().unwrap();
        assert_eq!((s.seed, s.duration_s), (42, 90.0));
        let bad = ScenarioArgs {
            duration: Some(-1.0),
            ..Default::default()
        };
        assert!(bad.load().is_err());
    }

    #[test]
    fn an_embedded_name_is_a_scenario_and_a_stranger_names_both_possibilities() {
        let args = ScenarioArgs {
            scenario: Some("climatology".into()),
            ..Default::default()
        };
        let s = args.load().unwrap();
        assert_eq!(s.name, "climatology");
        assert!(s.thermal_field.draw.is_some());
        let args = ScenarioArgs {
            scenario: Some("climatologie".into()),
            ..Default::default()
        };
        let e = args.load().unwrap_err().to_string();
        assert!(
            e.contains(
                "\"climatologie\" is neither an embedded scenario (default, climatology, soaring, replay) nor a file"
            ),
            "{e}"
        );
    }

    #[test]
    fn a_missing_file_is_named() {
        let args = ScenarioArgs {
            scenario: Some("/nonexistent/s.toml".into()),
            ..Default::default()
        };
        let e = args.load().unwrap_err().to_string();
        assert!(e.contains("/nonexistent/s.toml"), "{e}");
    }
}
