//! The flight log read by the reference Python MCAP reader: every message decodes as
//! JSON and validates against its channel's JSON schema (`tests/python/validate_mcap.py`).
//!
//! Needs `python3` with `mcap` and `jsonschema` (`python3 -m pip install mcap
//! jsonschema`). Without them the test prints why and passes, unless
//! `UPDRAFT_REQUIRE_PYTHON=1` (CI sets it) makes that a failure.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use updraft_flight_recorder::FlightLog;
use updraft_flight_recorder::synthetic::synthetic_run;

fn script() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python/validate_mcap.py")
}

#[test]
fn the_reference_python_reader_validates_every_message() {
    if let Some(why) = common::python_missing("mcap, jsonschema") {
        if std::env::var_os("UPDRAFT_REQUIRE_PYTHON").is_some_and(|v| v == "1") {
            panic!("{why} (UPDRAFT_REQUIRE_PYTHON=1)");
        }
        println!("SKIPPED: {why}; install with `python3 -m pip install mcap jsonschema`");
        return;
    }
    let path = std::env::temp_dir().join(format!("updraft-pyvalidate-{}.mcap", std::process::id()));
    let bytes = synthetic_run(20.0, 11).to_mcap_bytes();
    std::fs::write(&path, &bytes).unwrap();
    let out = Command::new("python3")
        .arg(script())
        .arg(&path)
        .output()
        .unwrap();
    let _ = std::fs::remove_file(&path);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "validation failed:\n{stderr}");
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    // The Python reader saw exactly what ours reads.
    let log = FlightLog::from_bytes(&bytes).unwrap();
    assert_eq!(report["validated"], log.message_count());
    for c in log.channels() {
        assert_eq!(
            report["counts"][&c.topic].as_u64().unwrap_or(0),
            c.message_count,
            "{}",
            c.topic
        );
    }
    assert_eq!(report["errors"], 0);
}
