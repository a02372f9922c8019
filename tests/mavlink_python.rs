//! Companion-computer mode against a MAVLink implementation nobody here wrote:
//! `pymavlink` plays the ArduPlane autopilot (`tests/python/mavlink_autopilot.py`).
//!
//! The direct bench records a 60 s flight; `updraft run --mavlink udpin:…
//! --mavlink-command` then runs the estimator and guidance against pymavlink, which
//! sends that flight's telemetry at its real rate (50 Hz), with corrupt and foreign
//! packets and a 5 s heartbeat gap, and decodes what comes back. Checked: the
//! estimates come back as NAMED_VALUE_FLOAT and converge on the recorded thermal; every
//! command decodes to a valid GUIDED-mode command (target, frame, finite fields,
//! positions near home, the rate limit) and none is sent while the link is lost; the
//! bad packets are counted; the run's flight log holds the Health that says degraded.
//!
//! Needs `python3` with `pymavlink` and `mcap` (`python3 -m pip install pymavlink
//! mcap`). Without them the test prints why and passes, unless
//! `UPDRAFT_REQUIRE_PYTHON=1` (CI sets it) makes that a failure. It takes ≈ 65 s of
//! wall time: the telemetry goes at its real rate.

mod common;

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use common::Guard;

use updraft_flight_recorder::FlightLog;
use updraft_interfaces::{EnergyRate, Health, NavState, Scenario, ThermalEstimate, component_code};

const EXE: &str = env!("CARGO_BIN_EXE_updraft");
/// Long enough for the default flight's estimate to settle inside the thermal (seed 1:
/// within 20 m from ≈ 42 s), s.
const DURATION_S: f64 = 60.0;
/// Heartbeats withheld over this span of flight time, s.
const GAP: (f64, f64) = (18.0, 23.0);

fn script() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python/mavlink_autopilot.py")
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join("updraft-mavlink-tests");
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(format!("{}-{name}", std::process::id()))
}

#[test]
fn pymavlink_autopilot_gets_converging_estimates_and_valid_guided_commands() {
    if let Some(why) = common::python_missing("mcap, pymavlink") {
        if std::env::var_os("UPDRAFT_REQUIRE_PYTHON").is_some_and(|v| v == "1") {
            panic!("{why} (UPDRAFT_REQUIRE_PYTHON=1)");
        }
        println!("SKIPPED: {why}; install with `python3 -m pip install pymavlink mcap`");
        return;
    }
    let pid = std::process::id();
    let dur = DURATION_S.to_string();
    // The recorded flight: the direct bench, default scenario.
    let flight = scratch("flight.mcap");
    common::updraft(&[
        "run",
        "--bus",
        &format!("mavrec-{pid}"),
        "--duration",
        &dur,
        "--out",
        flight.to_str().unwrap(),
    ]);
    let port = std::net::UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let live = scratch("live.mcap");
    let stderr_path = scratch("bridge.err");
    let mut run = Guard(Some(
        Command::new(EXE)
            .args([
                "run",
                "--bus",
                &format!("mavlive-{pid}"),
                "--mavlink",
                &format!("udpin:127.0.0.1:{port}"),
                "--mavlink-command",
                "--duration",
                &dur,
                "--out",
                live.to_str().unwrap(),
            ])
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(&stderr_path).unwrap())
            .spawn()
            .unwrap(),
    ));
    let py = Command::new("python3")
        .arg(script())
        .arg(&flight)
        .arg(port.to_string())
        .args(["--gap", &GAP.0.to_string(), &GAP.1.to_string()])
        .stdin(Stdio::null())
        .output()
        .unwrap();
    let status = run.0.take().unwrap().wait().unwrap();
    let mut bridge_err = String::new();
    std::fs::File::open(&stderr_path)
        .unwrap()
        .read_to_string(&mut bridge_err)
        .unwrap();
    assert!(
        py.status.success(),
        "pymavlink autopilot failed:\n{}",
        String::from_utf8_lossy(&py.stderr)
    );
    assert!(
        status.success(),
        "updraft run --mavlink: {status}\n{bridge_err}"
    );
    let r: serde_json::Value = serde_json::from_slice(&py.stdout).unwrap();
    let n = |k: &str| r[k].as_u64().unwrap_or(0);
    // The default scenario's plant and filter rates, Hz (the flight is its).
    let (plant_hz, update_hz) = {
        let s = Scenario::default();
        (s.clock.plant_hz, s.filter.update_hz)
    };

    // The whole flight went out at 50 Hz and everything that came back decoded.
    assert_eq!(n("sent_ticks"), (DURATION_S * plant_hz) as u64 + 1, "{r}");
    assert_eq!(n("decode_errors"), 0);
    assert!(n("companion_heartbeats") >= 20, "{r}");
    assert_eq!(
        n("stream_requests"),
        7,
        "one SET_MESSAGE_INTERVAL per stream"
    );
    assert_eq!(n("other_commands"), 0);

    // Estimates: every filter update (5 Hz) as six NAMED_VALUE_FLOAT, converging.
    for name in [
        "THML_N",
        "THML_E",
        "THML_WC",
        "THML_R2",
        "THML_TRST",
        "THML_LOCK",
    ] {
        let c = r["named"][name].as_u64().unwrap_or(0);
        let updates = (DURATION_S * update_hz) as u64;
        assert!((updates - 10..=updates + 2).contains(&c), "{name}: {c}");
    }
    let errs: Vec<(f64, f64)> = r["loc_errors"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| (e[0].as_f64().unwrap(), e[1].as_f64().unwrap()))
        .collect();
    let first = errs.first().unwrap().1;
    let last: Vec<f64> = errs
        .iter()
        .filter(|(t, _)| *t >= DURATION_S - 5.0)
        .map(|e| e.1)
        .collect();
    let last_mean = last.iter().sum::<f64>() / last.len() as f64;
    assert!(first > 100.0, "the prior is far from the thermal: {first}");
    assert!(
        last_mean < 20.0,
        "converged to {last_mean} m (first {first} m)"
    );

    // Commands: valid GUIDED repositions near home, rate-limited, none while lost.
    let reps = r["repositions"].as_array().unwrap();
    assert!(reps.len() >= 10, "{} repositions", reps.len());
    let mut prev: Option<f64> = None;
    for c in reps {
        let t = c["t"].as_f64().unwrap();
        assert_eq!(c["target_system"], 1);
        // MAV_FRAME_GLOBAL_RELATIVE_ALT (3), the frame ArduPlane takes for COMMAND_INT.
        assert_eq!(c["frame"], 3);
        let p: Vec<f64> = c["params"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        assert!(p.iter().all(|v| v.is_finite()), "{c}");
        assert_eq!(p[1], 1.0, "MAV_DO_REPOSITION_FLAGS_CHANGE_MODE");
        assert!((0.0..=2000.0).contains(&p[2]), "radius {}", p[2]);
        let ne = c["ne"].as_array().unwrap();
        let d = ne[0].as_f64().unwrap().hypot(ne[1].as_f64().unwrap());
        assert!(d < 1000.0, "target {d} m from home");
        let alt = c["alt"].as_f64().unwrap();
        assert!((200.0..500.0).contains(&alt), "altitude {alt}");
        if let Some(tp) = prev {
            assert!(t - tp >= 0.9, "repositions {tp} s and {t} s: rate limit");
        }
        prev = Some(t);
        // The last heartbeat before the gap came at ≤ 18 s, so the link is lost by
        // 21 s; heartbeats resume at 23 s.
        assert!(
            !(GAP.0 + 3.5..GAP.1 - 0.1).contains(&t),
            "a command at {t} s while the link was lost"
        );
    }
    for c in r["speed_changes"].as_array().unwrap() {
        let p2 = c["params"][1].as_f64().unwrap();
        assert!((5.0..40.0).contains(&p2), "airspeed {p2}");
    }
    assert!(!r["speed_changes"].as_array().unwrap().is_empty());

    // Bad input counted; the loss said so.
    let bad = n("bad_packets_sent");
    let foreign = n("foreign_frames_sent");
    // The script sends one of each at every tick i ≡ 100 (mod 250).
    let each = ((DURATION_S * plant_hz) as u64 - 100) / 250 + 1;
    assert_eq!((bad, foreign), (each, each));
    assert!(
        bridge_err.contains(&format!("{bad} bad checksum")),
        "{bridge_err}"
    );
    assert!(
        bridge_err.contains(&format!("{foreign} from other systems")),
        "{bridge_err}"
    );
    assert!(bridge_err.contains("link lost"), "{bridge_err}");
    assert!(bridge_err.contains("link losses 1"), "{bridge_err}");

    // The flight log of the live run: the bench's topics, Health degraded in the gap.
    let log = FlightLog::open(&live).unwrap();
    assert!(log.is_complete());
    let navs = log.read_all::<NavState>().messages;
    assert!(navs.len() >= 1490, "{} navigation states", navs.len());
    assert!(log.read_all::<EnergyRate>().messages.len() >= 1490);
    assert!(log.read_all::<ThermalEstimate>().messages.len() >= 140);
    let health: Vec<Health> = log
        .read_all::<Health>()
        .messages
        .into_iter()
        .filter(|h| h.component == component_code::SENSOR_BRIDGE)
        .collect();
    assert!(
        health.len() >= 29,
        "{} bridge Health messages",
        health.len()
    );
    let degraded: Vec<f64> = health
        .iter()
        .filter(|h| h.state == updraft_runtime::health::state::DEGRADED)
        .map(|h| h.header.sim_time_s())
        .collect();
    assert!(
        !degraded.is_empty() && degraded.iter().all(|t| (GAP.0..GAP.1 + 1.5).contains(t)),
        "degraded at {degraded:?}"
    );
    // Each bad packet is a rejected input in the Health.
    assert!(health.last().unwrap().rejected_inputs >= bad + foreign);
    for p in [&flight, &live, &stderr_path] {
        let _ = std::fs::remove_file(p);
    }
}
