//! The log reader on hostile content: a `thermal/estimate` with a missing field or a
//! wrong type, and one with trust 5 or a centre at 1e308, are counted as undecodable
//! (`log info`, `log summary`), not silently dropped or scored; a file with no readable
//! message is an error; a file without a recorded scenario is not presented as the
//! default scenario's run.

mod common;

use std::process::{Command, Output, Stdio};

use common::scratch;
use updraft_flight_recorder::Recordable;
use updraft_flight_recorder::synthetic::synthetic_run;
use updraft_flight_recorder::writer::{FlightLogWriter, RunMetadata};
use updraft_interfaces::{Header, topics};

/// A `thermal/estimate` that lacks every field but two, one of the wrong type.
#[derive(serde::Serialize, serde::Deserialize, schemars::JsonSchema)]
struct Broken {
    header: Header,
    trust: String,
}

impl Recordable for Broken {
    const TOPIC: &'static str = topics::THERMAL_ESTIMATE;
    const SCHEMA_NAME: &'static str = "updraft.ThermalEstimate";
    fn header(&self) -> &Header {
        &self.header
    }
}

fn updraft(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_updraft"))
        .args(args)
        .stdin(Stdio::null())
        .output()
        .expect("updraft runs")
}

fn write_log(name: &str, scenario: bool, broken: usize, absurd: bool) -> std::path::PathBuf {
    let mut run = synthetic_run(200.0, 7);
    if absurd {
        run.estimates[600].trust = 5.0;
        run.estimates[601].state_mean[0] = 1e308;
    }
    let meta = RunMetadata {
        scenario_toml: if scenario {
            run.scenario.to_toml()
        } else {
            String::new()
        },
        software_version: "test".into(),
        scenario_name: String::new(),
        seed: 0,
    };
    let mut w = FlightLogWriter::new(std::io::Cursor::new(Vec::new()), &meta).unwrap();
    for t in &run.truths {
        w.write(t, 1).unwrap();
    }
    for (i, e) in run.estimates.iter().enumerate() {
        if i < broken {
            let b = Broken {
                header: e.header,
                trust: "high".into(),
            };
            w.write(&b, 1).unwrap();
        } else {
            w.write(e, 1).unwrap();
        }
    }
    w.finish().unwrap();
    let bytes = w.into_inner().unwrap().into_inner();
    let p = scratch(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

#[test]
fn schema_invalid_and_implausible_estimates_are_counted() {
    let all = write_log("broken-all.mcap", true, usize::MAX, false);
    let o = updraft(&["log", "summary", all.to_str().unwrap(), "--json"]);
    assert!(o.status.success());
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["estimates"], 0);
    assert_eq!(v["messages"]["undecodable"], 1000, "{v}");
    let notes = v["notes"].to_string();
    assert!(
        notes.contains("1000 thermal/estimate message(s) undecodable"),
        "{notes}"
    );
    let o = updraft(&["log", "info", all.to_str().unwrap()]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("undecodable 1000 thermal/estimate"), "{text}");

    let absurd = write_log("absurd.mcap", true, 0, true);
    let o = updraft(&["log", "summary", absurd.to_str().unwrap(), "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["estimates"], 998, "{v}");
    assert_eq!(v["messages"]["undecodable"], 2, "{v}");
    let notes = v["notes"].to_string();
    assert!(notes.contains("implausible trust = 5"), "{notes}");
    // The 1e308 centre is not scored: the p95 stays a flight's distance.
    assert!(v["loc_err_m"]["p95"].as_f64().unwrap() < 1e4, "{v}");
}

#[test]
fn an_empty_or_foreign_log_is_not_a_clean_run() {
    let empty = write_log("empty.mcap", true, 0, false);
    // Rewrite it with no messages at all.
    let meta = RunMetadata {
        scenario_toml: String::new(),
        software_version: "test".into(),
        scenario_name: String::new(),
        seed: 0,
    };
    let mut w = FlightLogWriter::new(std::io::Cursor::new(Vec::new()), &meta).unwrap();
    w.finish().unwrap();
    std::fs::write(&empty, w.into_inner().unwrap().into_inner()).unwrap();
    for cmd in ["info", "summary"] {
        let o = updraft(&["log", cmd, empty.to_str().unwrap()]);
        assert_eq!(o.status.code(), Some(1), "log {cmd}");
        assert!(String::from_utf8_lossy(&o.stderr).contains("no readable message"));
    }
    let foreign = write_log("foreign.mcap", false, 0, false);
    let o = updraft(&["log", "summary", foreign.to_str().unwrap(), "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["scenario"], "(not recorded)", "{v}");
    assert_ne!(v["scenario"], "paper-default");
}
