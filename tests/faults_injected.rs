//! Injected faults through the six-process bench (`updraft run`, lockstep), one test per
//! fault class: each is counted in the components' Health and the run summary, which
//! agrees with `updraft sim` on the same scenario (the same cores, the same faulty
//! messages); no run fails or panics; no estimate is trusted outside the thermal
//! (the summary's wrong lock: farther off than the true r2, ≈ 90 m here), none
//! trusted beyond 40 m; the estimator locks again. The fault opens at 60 s of a 120 s
//! flight.

mod common;

use common::{bus, scratch, updraft};
use serde_json::Value;
use updraft_flight_recorder::FlightLog;
use updraft_interfaces::topics;

fn scenario(name: &str, faults: &str) -> std::path::PathBuf {
    let p = scratch(&format!("{name}.toml"));
    std::fs::write(
        &p,
        format!("duration_s = 120\nsteady_state_start_s = 30\n[faults]\nstart_s = 60\n{faults}\n"),
    )
    .unwrap();
    p
}

/// `updraft run` of scenario file `sc` on its own bus, writing `<name>.mcap`, with
/// `extra` arguments; its output and the flight log's path.
fn bench(
    name: &str,
    sc: &std::path::Path,
    extra: &[&str],
) -> (std::process::Output, std::path::PathBuf) {
    let out = scratch(&format!("{name}.mcap"));
    let (sc, bus, o) = (sc.to_str().unwrap(), bus(name), out.to_str().unwrap());
    let mut args = vec!["run", "--scenario", sc, "--bus", &bus, "--out", o];
    args.extend_from_slice(extra);
    (updraft(&args), out)
}

/// The bench's run summary (JSON), its stderr, and the sim's summary of the same file.
fn bench_and_sim(name: &str, faults: &str) -> (Value, String, Value) {
    let sc = scenario(name, faults);
    let (run, out) = bench(name, &sc, &["--json"]);
    let log = FlightLog::open(&out).unwrap();
    assert!(log.is_complete());
    assert_eq!(log.losses().unwrap().total().lost, 0, "no message lost");
    assert_eq!(log.topic_count(topics::PLANT_TRUTH), 6001);
    let sim = updraft(&["sim", "--scenario", sc.to_str().unwrap(), "--json"]);
    (
        serde_json::from_slice(&run.stdout).unwrap(),
        String::from_utf8_lossy(&run.stderr).into_owned(),
        serde_json::from_slice(&sim.stdout).unwrap(),
    )
}

fn u(v: &Value, key: &str) -> u64 {
    v["faults"][key]
        .as_u64()
        .unwrap_or_else(|| panic!("faults.{key} in {v:#}"))
}

/// What every fault holds: the bench and the sim agree on the fault's figures and the
/// errors; nothing trusted outside the thermal or beyond 40 m; a lock again.
fn assert_contained(run: &Value, sim: &Value, relock_s: f64) {
    assert_eq!(run["faults"], sim["faults"], "bench and sim disagree");
    assert_eq!(run["loc_err_m"], sim["loc_err_m"]);
    assert_eq!(u(run, "wrong_locks"), 0, "{run:#}");
    let worst = run["faults"]["max_trusted_err_m"].as_f64().unwrap_or(0.0);
    assert!(worst < 40.0, "trusted {worst} m off: {run:#}");
    let r = run["faults"]["relock_s"].as_f64().expect("locks again");
    assert!(r <= relock_s, "relocked after {r} s");
}

#[test]
fn non_finite_readings_are_counted_and_refused() {
    for kind in ["nan", "inf"] {
        let (run, stderr, sim) = bench_and_sim(
            &format!("nonfinite-{kind}"),
            &format!("kind = \"{kind}\"\nchannel = \"airspeed\"\nduration_s = 10\n"),
        );
        assert_contained(&run, &sim, 10.0);
        // Every reading of the 10 s, each refused by the energy estimator.
        assert_eq!((u(&run, "injected"), u(&run, "rejected")), (500, 500));
        assert!(
            stderr.contains("sensor-bridge: ") && stderr.contains("500 faults injected"),
            "{stderr}"
        );
        assert!(
            stderr.contains("energy-estimator: ") && stderr.contains("500 rejected"),
            "{stderr}"
        );
    }
}

#[test]
fn a_stuck_vario_is_refused_as_implausible() {
    let (run, stderr, sim) = bench_and_sim(
        "stuck",
        "kind = \"stuck\"\nduration_s = 20\n[sensors]\npreset = \"realistic\"\n",
    );
    assert_contained(&run, &sim, 60.0);
    let (inj, bad) = (u(&run, "injected"), u(&run, "implausible"));
    // 20 s of vario readings less the 1 % dropped; all refused but the first 24 and
    // those without air data to pair.
    assert!((970..=1000).contains(&inj), "{inj}");
    assert!(bad + 24 + 25 >= inj, "{bad} of {inj}");
    assert!(stderr.contains("implausible)"), "{stderr}");
}

#[test]
fn spikes_are_refused_as_implausible() {
    let (run, _, sim) = bench_and_sim(
        "spike",
        "kind = \"spike\"\nduration_s = 20\nprobability = 0.3\n",
    );
    // Refusing the window's spikes (and by dead reckoning most of it) costs the filter
    // its lock: it relocks within 30–50 s (the fault campaign's median: 39 s).
    assert_contained(&run, &sim, 50.0);
    let inj = u(&run, "injected");
    assert!((250..=350).contains(&inj), "{inj}");
    assert!(u(&run, "implausible") >= inj);
}

#[test]
fn a_dropout_burst_is_counted_and_bridged() {
    let (run, _, sim) = bench_and_sim("dropout", "kind = \"dropout\"\nduration_s = 10\n");
    assert_contained(&run, &sim, 10.0);
    // Both messages of 500 ticks, nothing refused, no restart (10 s < reset_gap_s).
    assert_eq!(u(&run, "injected"), 1000);
    assert_eq!((u(&run, "rejected"), u(&run, "estimator_restarts")), (0, 0));
}

#[test]
fn a_clock_jump_is_refused_for_its_time_stamps() {
    for (tag, jump) in [("back", -1.0), ("ahead", 2.0)] {
        let (run, stderr, sim) = bench_and_sim(
            &format!("clock-{tag}"),
            &format!("kind = \"clock-jump\"\nduration_s = 10\nclock_jump_s = {jump}\n"),
        );
        assert_contained(&run, &sim, 10.0);
        assert_eq!(u(&run, "injected"), 1000);
        assert_eq!((u(&run, "clock_refusals"), u(&run, "rejected")), (500, 500));
        assert!(stderr.contains("(500 for their time stamp)"), "{stderr}");
    }
}

#[test]
fn a_hung_estimator_delays_the_run_and_loses_nothing() {
    let (run, stderr, sim) = bench_and_sim(
        "hang",
        "kind = \"hang\"\ncomponent = \"thermal-estimator\"\nduration_s = 1.5\n",
    );
    // In lockstep a hang costs wall time only: the flight is the fault-free one.
    assert_eq!(run["loc_err_m"], sim["loc_err_m"]);
    assert_eq!(run["estimates"], sim["estimates"]);
    assert_eq!(
        u(&run, "injected"),
        1,
        "the hang, in the estimator's Health"
    );
    assert_eq!(u(&sim, "injected"), 0, "no processes in sim");
    assert!(
        stderr.contains("thermal-estimator: fault injected: hanging for 1.5 s"),
        "{stderr}"
    );
    // The plant, which owns the lockstep clock, names the component it waited for,
    // and for how long.
    let line = stderr
        .lines()
        .find(|l| l.starts_with("sim-plant: lockstep: tick "))
        .unwrap_or_else(|| panic!("no stall line: {stderr}"));
    let (waited, who) = line
        .split_once(" waited ")
        .and_then(|(_, r)| r.split_once(" s for "))
        .unwrap_or_else(|| panic!("{line}"));
    assert_eq!(who, "thermal-estimator", "{line}");
    let waited: f64 = waited.parse().unwrap();
    assert!((1.5..3.0).contains(&waited), "{line}");
}

#[test]
fn a_restarted_estimator_reconverges() {
    let (run, stderr, sim) = bench_and_sim("restart", "kind = \"restart\"\nduration_s = 5\n");
    assert_eq!(run["faults"], sim["faults"]);
    assert_eq!((u(&run, "injected"), u(&run, "estimator_restarts")), (1, 1));
    assert_eq!(u(&run, "wrong_locks"), 0);
    let r = run["faults"]["relock_s"].as_f64().expect("locks again");
    assert!(r < 60.0, "relocked after {r} s");
    assert!(
        stderr.contains("thermal-estimator: ") && stderr.contains("1 restarts"),
        "{stderr}"
    );
    // A real restart: the process exited at the window's first tick and a new one
    // took up after it.
    assert!(
        stderr.contains("thermal-estimator: fault injected: crashing at tick 3000 (60.00 s)"),
        "{stderr}"
    );
    assert!(
        stderr.contains("thermal-estimator crashed (fault injected, 1 of 1); restarted it"),
        "{stderr}"
    );
    assert!(
        stderr.contains("restarted after crash 1: handling the ticks from 3250"),
        "{stderr}"
    );
    // Health over both processes: the first handled ticks 0-2999, the second the
    // ticks from 3250 (the summary's line adds them up).
    assert!(
        stderr.contains("thermal-estimator: 5750 ticks handled, 0 inputs missing"),
        "{stderr}"
    );
}

/// `updraft run --clock realtime` of a 6 s flight with `faults` at 2 s (the file's
/// fault at 60 s moved); its output and its flight log.
fn realtime_run(name: &str, faults: &str) -> (std::process::Output, std::path::PathBuf) {
    let sc = scenario(name, faults);
    let text = std::fs::read_to_string(&sc)
        .unwrap()
        .replace(
            "duration_s = 120\nsteady_state_start_s = 30",
            "duration_s = 6\nsteady_state_start_s = 1",
        )
        .replace("start_s = 60", "start_s = 2");
    std::fs::write(&sc, text).unwrap();
    bench(name, &sc, &["--clock", "realtime"])
}

#[test]
fn a_realtime_estimator_crash_is_restarted_and_publishes_again() {
    let (run, out) = realtime_run("restart-rt", "kind = \"restart\"\nduration_s = 1.0\n");
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{stderr}");
    assert!(stderr.contains("restarted it (pid "), "{stderr}");
    let log = FlightLog::open(&out).unwrap();
    let losses = log.losses().unwrap();
    assert_eq!(losses.total().lost, 0);
    assert_eq!(losses.per_topic[topics::THERMAL_ESTIMATE].restarts, 1);
    // 5 Hz: 10 estimates before the crash at 2 s, none in [2, 3) s, the new process's
    // from 3 s on (it takes up at the first tick it sees whole).
    let times: Vec<f64> = log
        .read_sorted::<updraft_interfaces::ThermalEstimate>()
        .iter()
        .map(|e| e.header.sim_time_ns as f64 * 1e-9)
        .collect();
    assert!(times.iter().all(|t| !(2.0..3.0).contains(t)), "{times:?}");
    let after = times.iter().filter(|t| **t >= 3.0).count();
    assert!(
        (10..=16).contains(&after),
        "{after} estimates after the restart"
    );
}

#[test]
fn a_crash_in_the_runs_last_window_still_ends_the_run_cleanly() {
    // The window opens 0.1 s before the end and outlasts the run: the new process has
    // no tick to handle. Lockstep waits for it before the final ack; realtime does not.
    for clock in ["lockstep", "realtime"] {
        let name = format!("restart-end-{clock}");
        let sc = scratch(&format!("{name}.toml"));
        std::fs::write(
            &sc,
            "duration_s = 4\nsteady_state_start_s = 1\n[faults]\nkind = \"restart\"\n\
             start_s = 3.9\nduration_s = 1\n",
        )
        .unwrap();
        let (run, out) = bench(&name, &sc, &["--clock", clock]);
        let stderr = String::from_utf8_lossy(&run.stderr);
        assert!(stderr.contains("crashing at tick 195 (3.90 s)"), "{stderr}");
        assert!(!stderr.contains("error:"), "{clock}: {stderr}");
        let log = FlightLog::open(&out).unwrap();
        assert!(log.is_complete(), "{clock}");
        assert_eq!(log.losses().unwrap().total().lost, 0, "{clock}");
    }
}

#[test]
fn a_restarted_process_outside_a_restart_run_is_refused() {
    let sc = scenario("restarted-bad", "kind = \"nan\"\n");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_updraft"))
        .args([
            "component",
            "thermal-estimator",
            "--bus",
            &bus("restarted-bad"),
        ])
        .arg("--scenario")
        .arg(&sc)
        .args(["--restarted", "1"])
        .stdin(std::process::Stdio::null())
        .output()
        .expect("updraft runs");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains(
            "--restarted 1: only the thermal-estimator of a run with faults.kind = \"restart\""
        ),
        "{stderr}"
    );
}

#[test]
fn a_realtime_hang_makes_ticks_late_and_loses_no_estimate() {
    let (run, out) = realtime_run("hang-rt", "kind = \"hang\"\nduration_s = 1.0\n");
    // The file's fault at 60 s: moved to 2 s of a 6 s realtime flight.
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(
        stderr.contains("thermal-estimator: fault injected: hanging for 1.0 s"),
        "{stderr}"
    );
    assert!(stderr.contains("1 faults injected"), "{stderr}");
    // The plant kept its pace: the ticks the estimator's answer was missing from are
    // not on time (the hung second: about 50 of 301)...
    let on_time: u64 = stderr
        .lines()
        .find_map(|l| l.trim().strip_prefix("ticks on time"))
        .and_then(|l| l.split('(').nth(1))
        .and_then(|l| l.split(' ').next())
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("{stderr}"));
    assert!(
        (200..=290).contains(&on_time),
        "{on_time} of 301 on time: {stderr}"
    );
    // ...and nothing is lost: every estimate of the flight is in the log, late.
    let log = FlightLog::open(&out).unwrap();
    assert_eq!(log.losses().unwrap().total().lost, 0);
    assert_eq!(log.topic_count(topics::THERMAL_ESTIMATE), 31);
}
