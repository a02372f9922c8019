//! `updraft scenario`: list and print the embedded scenarios, check a file. Also the
//! loading of scenarios that [`crate::scenario_args::ScenarioArgs`] uses.
//!
//! A scenario is named or a file ([`load`]): a value without `/` that does not end in
//! `.toml` and is an embedded name (`updraft scenario list`) is that embedded
//! scenario; anything else is a file (`-`: standard input). A file called like an
//! embedded scenario is reached as `./NAME`.

use clap::Subcommand;
use std::path::PathBuf;
use updraft_interfaces::{EMBEDDED, Scenario, embedded};

use crate::out;
use crate::{CliResult, Error};

#[derive(Subcommand)]
pub enum ScenarioCommand {
    /// Print the embedded default scenario as TOML (every key, with its default).
    Default,
    /// List the embedded scenarios (the names `--scenario` takes), one line each.
    List,
    /// Print a scenario (an embedded name or a file) as TOML, every key with its value.
    Show {
        /// An embedded scenario's name or a scenario file (TOML; `-` reads standard input).
        #[arg(value_name = "NAME|FILE")]
        scenario: PathBuf,
    },
    /// Validate a scenario: TOML syntax, unknown keys, types and value ranges.
    Check {
        /// Scenario file (TOML) or an embedded name; `/dev/stdin` or `-` reads standard input.
        #[arg(value_name = "FILE|NAME")]
        file: PathBuf,
    },
    /// Print the JSON schema of the scenario file.
    Schema,
}

pub fn run(cmd: ScenarioCommand) -> CliResult {
    match cmd {
        ScenarioCommand::Default => out::print(Scenario::default_toml())?,
        ScenarioCommand::List => {
            let width = EMBEDDED.iter().map(|e| e.name.len()).max().unwrap_or(0);
            let lines: Vec<String> = EMBEDDED
                .iter()
                .map(|e| format!("{:width$}  {}", e.name, e.description))
                .collect();
            out::println(lines.join("\n"))?;
        }
        ScenarioCommand::Show { scenario } => {
            let s = load(&scenario)?;
            out::print(format!(
                "# Updraft scenario {:?} ({}); every key with its value.\n\n{}",
                s.name,
                scenario.display(),
                s.to_toml()
            ))?;
        }
        ScenarioCommand::Check { file } => {
            let scenario = load(&file)?;
            out::println(format_args!(
                "{}: ok (scenario {:?}, {} s, {} thermal(s){}, filter {} with {} particles)",
                file.display(),
                scenario.name,
                scenario.duration_s,
                scenario.thermal_field.thermals.len(),
                if scenario.thermal_field.draw.is_some() {
                    " drawn per run from its seed"
                } else {
                    ""
                },
                scenario.filter.kind,
                scenario.filter.particles
            ))?;
        }
        ScenarioCommand::Schema => {
            let schema = schemars::schema_for!(Scenario);
            out::println(serde_json::to_string_pretty(&schema)?)?;
        }
    }
    Ok(())
}

/// Loads a scenario (an embedded name or a file, see [`load`]), or the embedded
/// default when `None`.
pub fn load_or_default(file: Option<&PathBuf>) -> Result<Scenario, Error> {
    match file {
        Some(f) => load(f),
        None => Ok(Scenario::default()),
    }
}

/// Whether `value` is written as a name (no `/`, not ending in `.toml`), not a path.
fn looks_like_a_name(value: &str) -> bool {
    !value.contains('/') && !value.ends_with(".toml") && value != "-"
}

/// Loads and validates a scenario: an embedded one when `file` is written as a name
/// (no `/`, no `.toml`) and is one, else the file (`-` = stdin). The error names the
/// file, and for a name that is neither, both possibilities.
pub fn load(file: &std::path::Path) -> Result<Scenario, Error> {
    let value = file.to_string_lossy();
    if looks_like_a_name(&value)
        && let Some(e) = embedded(&value)
    {
        return e
            .scenario()
            .map_err(|err| format!("embedded scenario {}: {err}", e.name).into());
    }
    if looks_like_a_name(&value) && !file.exists() {
        return Err(format!(
            "{value:?} is neither an embedded scenario ({}) nor a file",
            updraft_interfaces::embedded::embedded_names()
        )
        .into());
    }
    let limit = updraft_interfaces::files::MAX_TEXT_INPUT_BYTES;
    let text = if file.as_os_str() == "-" {
        updraft_interfaces::files::read_to_string_limited(
            std::io::stdin().lock(),
            limit,
            "the scenario on standard input",
        )?
    } else {
        updraft_interfaces::files::read_file_limited(file, limit)?
    };
    Scenario::from_toml(&text).map_err(|e| format!("{}: {e}", file.display()).into())
}
