//! `updraft run --mavlink-loopback`: the bench with the MAVLink path in the loop
//! (sim-plant's simulated autopilot → UDP → mavlink-bridge in sensor-bridge's place)
//! against the direct bench on the same scenario and seed.
//!
//! Without `--mavlink-command` the simulated autopilot stays in AUTO and flies the
//! bench's guidance (on the bus, `d` ticks later), so the flights agree; what differs
//! is MAVLink's quantisation of the sensor data: `f32` fields, and power as SYS_STATUS
//! millivolts × centiamperes (12.6 V × 5 mA = 0.063 W at most). Every tick's Ėa must
//! agree to that bound, the flight path to float precision.
//!
//! With it, the bridge's GUIDED commands are flown: the autopilot's L1 loiter about
//! each reposition, so the flight differs from the direct bench's; it must fly the
//! passes through guidance's waypoints, converge as well, and be deterministic.

mod common;

use std::collections::BTreeMap;

use updraft_flight_recorder::FlightLog;
use updraft_interfaces::{EnergyRate, GuidanceCommand, NavState, PlantTruth, ThermalEstimate};

/// The largest Ėa difference MAVLink's power quantisation allows, W (half a
/// centiampere at 12.6 V, plus `f32` rounding of the other terms).
const ENERGY_RATE_TOLERANCE_W: f64 = 0.0635;

/// A count from the simulated autopilot's report on standard error.
fn autopilot_count(err: &str, what: &str) -> u64 {
    const REPORT: &str = "sim-plant: simulated autopilot received";
    let line = err
        .lines()
        .find_map(|l| l.find(REPORT).map(|i| &l[i..]))
        .unwrap_or_else(|| panic!("no autopilot report in:\n{err}"));
    common::count_before(line, what)
}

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
    let (lb, err, f2) = run("loopback", &["--mavlink-loopback"]);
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

    // Without the operator's flag no command went out and the autopilot said it stayed
    // in AUTO; what the bridge sent decoded.
    let count = |what: &str| autopilot_count(&err, what);
    assert_eq!(count(" GUIDED repositions"), 0, "{err}");
    assert_eq!(count(" invalid commands"), 0);
    assert_eq!(count(" refused packets"), 0);
    assert!(
        err.contains("sim-plant: simulated autopilot stayed in AUTO"),
        "{err}"
    );
    // Six values per estimate, all but the last few (sent after the plant finished).
    assert!(count(" estimate values") >= 6 * 290, "{err}");
    assert!(
        err.contains("mavlink-bridge: telemetry-in to estimate-out"),
        "{err}"
    );
    for f in [f1, f2] {
        let _ = std::fs::remove_file(f);
    }
}

#[test]
fn the_loopback_flies_the_bridges_guided_commands() {
    let flags = ["--mavlink-loopback", "--mavlink-command"];
    let (direct, _, f0) = run("guided-direct", &[]);
    let (a, err, f1) = run("guided-a", &flags);
    let (b, _, f2) = run("guided-b", &flags);
    assert!(a.is_complete() && b.is_complete());
    assert_eq!(a.losses().map(|l| l.total().lost), Ok(0));

    // The autopilot switched to GUIDED at the first reposition and flew them.
    let count = |what: &str| autopilot_count(&err, what);
    assert!(count(" GUIDED repositions") >= 30, "{err}");
    assert!(count(" speed changes") >= 1);
    assert_eq!(count(" invalid commands"), 0);
    assert_eq!(count(" refused outside GUIDED"), 0);
    assert_eq!(count(" refused packets"), 0);
    assert_eq!(count(" command markers late"), 0);
    assert!(
        err.contains("sim-plant: simulated autopilot flew GUIDED from 0."),
        "{err}"
    );

    // Lockstep: the same flight twice, message for message.
    let ta = a.read_all::<PlantTruth>().messages;
    let tb = b.read_all::<PlantTruth>().messages;
    assert_eq!(ta.len(), 3001);
    assert_eq!(ta, tb);

    // Another flight than the direct bench's (the autopilot's L1 navigation, not
    // guidance's bank demands)...
    let td = direct.read_all::<PlantTruth>().messages;
    let apart = ta
        .iter()
        .zip(&td)
        .map(|(x, y)| {
            (x.position_ned_m[0] - y.position_ned_m[0])
                .hypot(x.position_ned_m[1] - y.position_ned_m[1])
        })
        .fold(0.0, f64::max);
    assert!(apart > 20.0, "the flights never parted: {apart} m");
    // ...that flies guidance's passes: most waypoints (they move with the drifting
    // thermal; a new one is a jump) are reached, within guidance's 10 m waypoint
    // radius, before guidance's 30 s timeout replaces them.
    let cmds = a.read_all::<GuidanceCommand>().messages;
    let mut spans: Vec<Vec<&GuidanceCommand>> = Vec::new();
    for c in &cmds {
        let jump = spans.last().and_then(|s| s.last()).is_none_or(|p| {
            (p.target_ne_m[0] - c.target_ne_m[0]).hypot(p.target_ne_m[1] - c.target_ne_m[1]) > 2.0
        });
        if jump {
            spans.push(Vec::new());
        }
        spans.last_mut().unwrap().push(c);
    }
    // Whole spans only (the first starts at tick 0, the last is cut by the end).
    let whole = &spans[1..spans.len() - 1];
    assert!(whole.len() >= 4, "{} waypoints", whole.len());
    let reached = whole
        .iter()
        .filter(|span| {
            span.iter().any(|c| {
                let t = &ta[c.header.tick as usize];
                (t.position_ned_m[0] - c.target_ne_m[0])
                    .hypot(t.position_ned_m[1] - c.target_ne_m[1])
                    < 12.0
            })
        })
        .count();
    assert!(
        reached * 10 >= whole.len() * 7,
        "{reached} of {} waypoints flown through",
        whole.len()
    );
    // And the estimator converges as on the direct bench.
    let est = a.read_all::<ThermalEstimate>().messages;
    let last = est.last().unwrap();
    let t = ta.last().unwrap();
    let th = &t.thermals[t.nearest_thermal as usize];
    let err_m = (last.state_mean[0] - th.x_m).hypot(last.state_mean[1] - th.y_m);
    assert!(err_m < 10.0, "final localization error {err_m} m");
    for f in [f0, f1, f2] {
        let _ = std::fs::remove_file(f);
    }
}
