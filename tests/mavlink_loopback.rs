//! `updraft run --mavlink-loopback`: the bench with the MAVLink path in the loop
//! (sim-plant's simulated autopilot → UDP → mavlink-bridge in sensor-bridge's place)
//! against the direct bench on the same scenario and seed.
//!
//! The plant flies the same commands (guidance's, on the bus, `d` ticks later), so the
//! flights agree; what differs is MAVLink's quantisation of the sensor data: `f32`
//! fields, and power as SYS_STATUS millivolts × centiamperes (12.6 V × 5 mA =
//! 0.063 W at most). Every tick's Ėa must agree to that bound, the flight path to
//! float precision; the commands the bridge sends must all be valid GUIDED commands.

mod common;

use std::collections::BTreeMap;

use updraft_flight_recorder::FlightLog;
use updraft_interfaces::{EnergyRate, NavState, PlantTruth, ThermalEstimate};

/// The largest Ėa difference MAVLink's power quantisation allows, W (half a
/// centiampere at 12.6 V, plus `f32` rounding of the other terms).
const ENERGY_RATE_TOLERANCE_W: f64 = 0.0635;

fn scratch(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join("updraft-mavlink-tests");
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(format!("{}-{name}", std::process::id()))
}

/// Runs the bench; returns its flight log (the file stays until the test removes it:
/// the log is read from it) and standard error.
fn run(tag: &str, extra: &[&str]) -> (FlightLog, String, std::path::PathBuf) {
    let out = scratch(&format!("{tag}.mcap"));
    let bus = format!("mavlb-{tag}-{}", std::process::id());
    let mut args = vec![
        "run",
        "--duration",
        "60",
        "--seed",
        "3",
        "--bus",
        &bus,
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    let o = common::updraft(&args);
    let log = FlightLog::open(&out).unwrap();
    (log, String::from_utf8_lossy(&o.stderr).into_owned(), out)
}

#[test]
fn the_loopback_matches_the_direct_bench_to_mavlink_precision() {
    let (direct, _, f1) = run("direct", &[]);
    let (lb, err, f2) = run("loopback", &["--mavlink-loopback", "--mavlink-command"]);
    assert!(direct.is_complete() && lb.is_complete());
    assert_eq!(lb.losses().map(|l| l.total().lost), Ok(0));

    // Every tick has its navigation state and Ėa, as on the direct bench.
    let navs_d = direct.read_all::<NavState>().messages;
    let navs_l = lb.read_all::<NavState>().messages;
    assert_eq!(navs_d.len(), navs_l.len());
    assert_eq!(navs_l.len(), 3001);
    for (a, b) in navs_d.iter().zip(&navs_l) {
        assert_eq!(a.header.tick, b.header.tick);
        assert_eq!(a.header.sim_time_ns, b.header.sim_time_ns);
        for i in 0..3 {
            assert!((a.position_ned_m[i] - b.position_ned_m[i]).abs() < 1e-4);
            assert!((a.euler_rad[i] - b.euler_rad[i]).abs() < 1e-6);
        }
    }
    let by_tick = |l: &FlightLog| -> BTreeMap<u64, EnergyRate> {
        l.read_all::<EnergyRate>()
            .messages
            .into_iter()
            .map(|e| (e.header.tick, e))
            .collect()
    };
    let (ed, el) = (by_tick(&direct), by_tick(&lb));
    assert_eq!(ed.len(), el.len());
    let mut worst: f64 = 0.0;
    for (k, a) in &ed {
        let b = &el[k];
        worst = worst.max((a.energy_rate_w - b.energy_rate_w).abs());
    }
    assert!(worst <= ENERGY_RATE_TOLERANCE_W, "Ėa differs by {worst} W");
    assert!(
        worst > 0.0,
        "the MAVLink path quantises: an exact match is suspicious"
    );

    // The same flight (the plant flies the bus's commands on both benches).
    let td = direct.read_all::<PlantTruth>().messages;
    let tl = lb.read_all::<PlantTruth>().messages;
    let (a, b) = (td.last().unwrap(), tl.last().unwrap());
    for i in 0..3 {
        assert!((a.position_ned_m[i] - b.position_ned_m[i]).abs() < 1e-3);
    }
    // An estimate at every filter update on both.
    assert_eq!(
        direct.read_all::<ThermalEstimate>().messages.len(),
        lb.read_all::<ThermalEstimate>().messages.len()
    );

    // What the bridge sent the simulated autopilot decoded, and every command was valid.
    let line = err
        .lines()
        .find(|l| l.starts_with("sim-plant: simulated autopilot received"))
        .unwrap_or_else(|| panic!("no autopilot report in:\n{err}"));
    let count = |what: &str| -> u64 {
        let i = line
            .find(what)
            .unwrap_or_else(|| panic!("{what} in {line}"));
        line[..i]
            .split_whitespace()
            .last()
            .unwrap()
            .parse()
            .unwrap()
    };
    assert!(count(" GUIDED repositions") >= 10, "{line}");
    assert!(count(" speed changes") >= 1, "{line}");
    assert_eq!(count(" invalid commands"), 0, "{line}");
    assert_eq!(count(" refused packets"), 0, "{line}");
    // Six values per estimate, all but the last few (sent after the plant finished).
    assert!(count(" estimate values") >= 6 * 290, "{line}");
    assert!(
        err.contains("mavlink-bridge: telemetry-in to estimate-out"),
        "{err}"
    );
    for f in [f1, f2] {
        let _ = std::fs::remove_file(f);
    }
}
