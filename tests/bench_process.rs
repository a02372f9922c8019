//! Process-level tests of the multi-process bench: they spawn the real `updraft`
//! binary (`updraft run`, which spawns one process per component over iceoryx2), each
//! test on its own bus, and read the MCAP file it writes.
//!
//! - a lockstep run records every topic with no sequence gap, and its messages and
//!   summary are exactly the in-process pipeline's for the same scenario and seed
//!   (also when the scenario draws its thermal: the launcher resolves the draw once);
//! - two lockstep runs with the same seed record identical payloads;
//! - SIGINT or SIGTERM mid-run exits with the documented status (130, 143) and
//!   leaves a complete, readable file;
//! - killing one component, or stopping it with SIGTERM (it exits 143), makes
//!   `updraft run` fail and name it;
//! - a short realtime run completes cleanly;
//! - a run whose standard output is closed completes with status 0.
//!
//! Children are always reaped: a guard kills and waits for `updraft run` on drop, and
//! `updraft run` reaps its own children.

use std::collections::BTreeMap;
use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::mpsc::{Receiver, channel};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use updraft_flight_recorder::FlightLog;
use updraft_interfaces::{
    AirData, EnergyRate, GuidanceCommand, GuidanceMode, GuidanceTarget, Health, NavState,
    PlantTruth, Scenario, SensorPreset, ThermalEstimate, topics,
};
use updraft_pipeline::RunSummary;

const EXE: &str = env!("CARGO_BIN_EXE_updraft");

fn unique(tag: &str) -> String {
    format!("test-{tag}-{}", std::process::id())
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join("updraft-bench-tests");
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

/// A running `updraft run`, killed and reaped on drop.
struct Run {
    child: Option<Child>,
    stderr_lines: Receiver<String>,
    stderr_all: Arc<Mutex<String>>,
    stdout: Option<std::process::ChildStdout>,
}

impl Run {
    fn start(scenario: &Scenario, tag: &str, extra: &[&str]) -> (Run, PathBuf) {
        let scen = scratch(&format!("{tag}.toml"));
        std::fs::write(&scen, scenario.to_toml()).unwrap();
        let out = scratch(&format!("{tag}.mcap"));
        let _ = std::fs::remove_file(&out);
        let mut child = Command::new(EXE)
            .arg("run")
            .arg("--scenario")
            .arg(&scen)
            .arg("--out")
            .arg(&out)
            .arg("--bus")
            .arg(unique(tag))
            .arg("--json")
            .args(extra)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("updraft runs");
        let stderr = child.stderr.take().unwrap();
        let stdout = child.stdout.take();
        let (tx, rx) = channel();
        let all = Arc::new(Mutex::new(String::new()));
        let all2 = all.clone();
        std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                all2.lock().unwrap().push_str(&format!("{line}\n"));
                let _ = tx.send(line);
            }
        });
        (
            Run {
                child: Some(child),
                stderr_lines: rx,
                stderr_all: all,
                stdout,
            },
            out,
        )
    }

    /// Waits for a stderr line containing `needle`; returns it.
    fn wait_for_line(&self, needle: &str) -> String {
        loop {
            match self.stderr_lines.recv_timeout(Duration::from_secs(120)) {
                Ok(l) if l.contains(needle) => return l,
                Ok(_) => {}
                Err(e) => panic!(
                    "no line with {needle:?} ({e}); stderr so far:\n{}",
                    self.stderr_all.lock().unwrap()
                ),
            }
        }
    }

    fn pid(&self) -> u32 {
        self.child.as_ref().unwrap().id()
    }

    /// Waits for the exit; returns status, stdout and stderr.
    fn finish(mut self) -> (ExitStatus, String, String) {
        let mut out = String::new();
        if let Some(mut s) = self.stdout.take() {
            s.read_to_string(&mut out).unwrap();
        }
        let status = self.child.take().unwrap().wait().unwrap();
        // Let the reader thread catch the last lines.
        while self
            .stderr_lines
            .recv_timeout(Duration::from_secs(5))
            .is_ok()
        {}
        let err = self.stderr_all.lock().unwrap().clone();
        (status, out, err)
    }
}

impl Drop for Run {
    fn drop(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

fn signal(pid: u32, sig: &str) {
    let s = Command::new("kill")
        .arg(format!("-{sig}"))
        .arg(pid.to_string())
        .status()
        .expect("kill runs");
    assert!(s.success(), "kill -{sig} {pid}");
}

fn short_scenario(duration_s: f64) -> Scenario {
    Scenario {
        duration_s,
        steady_state_start_s: duration_s / 5.0,
        ..Scenario::default()
    }
}

/// Realistic sensors (noise, 2 ticks latency, dropouts), a 3-tick command latency and
/// guidance on the estimate: every path of the lockstep protocol.
fn busy_scenario(duration_s: f64) -> Scenario {
    let mut s = short_scenario(duration_s);
    s.seed = 7;
    s.sensors.preset = SensorPreset::Realistic;
    s.sensors.dropout_probability = Some(0.05);
    s.clock.command_latency_ticks = 3;
    s.guidance.mode = GuidanceMode::Auto;
    s.guidance.target = GuidanceTarget::Estimate;
    s.filter.particles = 300;
    s
}

/// JSON of every message of `topic` in file order, wall-time fields removed.
fn payloads(log: &FlightLog, topic: &str) -> Vec<serde_json::Value> {
    log.raw_messages(topic)
        .map(|m| {
            let mut v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
            if let Some(o) = v.as_object_mut() {
                o.remove("update_time_us");
            }
            v
        })
        .collect()
}

fn strip<T: serde::Serialize>(msgs: &[T]) -> Vec<serde_json::Value> {
    msgs.iter()
        .map(|m| {
            let mut v = serde_json::to_value(m).unwrap();
            if let Some(o) = v.as_object_mut() {
                o.remove("update_time_us");
            }
            v
        })
        .collect()
}

/// Checks the file: complete, every topic present with messages, sequence numbers
/// contiguous from 0 per publisher (and process of it), no loss recorded.
fn check_complete_and_gapless(log: &FlightLog) {
    assert!(log.is_complete(), "file not finished: {:?}", log.warnings());
    for topic in topics::ALL_TOPICS {
        assert!(log.channel(topic).is_some(), "no channel {topic}");
        assert!(log.topic_count(topic) > 0, "no message on {topic}");
    }
    let mut seqs: BTreeMap<(String, u64), Vec<u64>> = BTreeMap::new();
    for topic in topics::ALL_TOPICS {
        for v in payloads(log, topic) {
            let seq = v["header"]["seq"].as_u64().unwrap();
            let key = v.get("component").and_then(|c| c.as_u64()).unwrap_or(0);
            seqs.entry((topic.to_string(), key)).or_default().push(seq);
        }
    }
    for ((topic, key), s) in &seqs {
        // A restarted process numbers from 0 again: contiguous within each epoch.
        for epoch in s.split(|q| *q == 0).skip(1) {
            let expect: Vec<u64> = (1..=epoch.len() as u64).collect();
            assert_eq!(epoch, &expect, "sequence gap on {topic} (publisher {key})");
        }
        assert_eq!(s[0], 0, "{topic} (publisher {key}) starts at 0");
    }
    // Health comes from every component.
    let health_publishers = seqs.keys().filter(|(t, _)| t == topics::HEALTH).count();
    assert_eq!(health_publishers, 6);
    let losses = log.losses().expect("loss counts in the file");
    assert!(losses.total().is_clean(), "{losses:?}");
}

fn run_to_completion(scenario: &Scenario, tag: &str, extra: &[&str]) -> (PathBuf, String) {
    let (run, out) = Run::start(scenario, tag, extra);
    let (status, stdout, stderr) = run.finish();
    assert!(status.success(), "updraft run failed: {status}\n{stderr}");
    (out, stdout)
}

fn assert_same_as_pipeline(scenario: &Scenario, tag: &str) {
    let (out, stdout) = run_to_completion(scenario, tag, &[]);
    let log = FlightLog::open(&out).unwrap();
    check_complete_and_gapless(&log);
    let rec = updraft_pipeline::run(scenario).unwrap();
    assert!(rec.truths.len() > 100);
    assert_eq!(payloads(&log, topics::PLANT_TRUTH), strip(&rec.truths));
    assert_eq!(payloads(&log, topics::NAV_STATE), strip(&rec.navs));
    assert_eq!(payloads(&log, topics::AIR_DATA), strip(&rec.airs));
    assert_eq!(payloads(&log, topics::ENERGY_RATE), strip(&rec.energies));
    assert_eq!(
        payloads(&log, topics::THERMAL_ESTIMATE),
        strip(&rec.estimates)
    );
    assert_eq!(
        payloads(&log, topics::GUIDANCE_COMMAND),
        strip(&rec.commands)
    );
    // Typed too (the schema-level decode of every message).
    assert_eq!(log.read_all::<PlantTruth>().decode_errors, 0);
    assert_eq!(log.read_all::<NavState>().decode_errors, 0);
    assert_eq!(log.read_all::<AirData>().decode_errors, 0);
    assert_eq!(log.read_all::<EnergyRate>().decode_errors, 0);
    assert_eq!(log.read_all::<ThermalEstimate>().decode_errors, 0);
    assert_eq!(log.read_all::<GuidanceCommand>().decode_errors, 0);
    assert_eq!(log.read_all::<Health>().decode_errors, 0);
    // The printed summary is the pipeline's, field for field, except the message
    // count: the bench counts every message in its file (particle cloud and health
    // too, which the in-process pipeline does not produce).
    let mut bench: RunSummary = serde_json::from_str(&stdout).expect("summary JSON on stdout");
    assert_eq!(bench.messages.recorded, log.message_count());
    let in_process = rec.summary(scenario);
    assert!(bench.messages.recorded > in_process.messages.recorded);
    bench.messages.recorded = in_process.messages.recorded;
    assert_eq!(bench, in_process);
    // The scenario the processes ran is in the file: the concrete one (a draw
    // resolved by the launcher, once).
    assert_eq!(
        log.scenario().unwrap(),
        updraft_models::draw::resolve_draw(scenario)
    );
}

#[test]
fn lockstep_run_matches_the_in_process_pipeline() {
    assert_same_as_pipeline(&short_scenario(30.0), "match-default");
}

#[test]
fn lockstep_run_matches_with_latency_noise_and_dropouts() {
    assert_same_as_pipeline(&busy_scenario(30.0), "match-busy");
}

#[test]
fn lockstep_run_matches_with_a_drawn_thermal() {
    let mut s = updraft_interfaces::embedded("climatology")
        .unwrap()
        .scenario()
        .unwrap();
    s.duration_s = 30.0;
    s.steady_state_start_s = 6.0;
    s.seed = 5;
    assert_same_as_pipeline(&s, "match-drawn");
}

#[test]
fn lockstep_run_matches_in_the_soaring_loop() {
    // The soaring state machine with a thermal on its first leg: search, the lift
    // trigger (guidance reads EnergyRate), the estimator's restart, centring; realistic
    // sensors.
    let mut s = updraft_interfaces::embedded("soaring")
        .unwrap()
        .scenario()
        .unwrap();
    s.thermal_field.draw = None;
    s.thermal_field.thermals = vec![Default::default()];
    s.aircraft = Default::default();
    s.guidance.soar.pattern = updraft_interfaces::SearchPattern::ExpandingSquare;
    s.duration_s = 60.0;
    assert_same_as_pipeline(&s, "match-soaring");
    let rec = updraft_pipeline::run(&s).unwrap();
    assert!(
        rec.commands
            .iter()
            .any(|c| c.state == updraft_interfaces::soar_state::CENTRE)
    );
}

#[test]
fn lockstep_run_matches_across_an_estimator_crash_and_restart() {
    // The estimator process exits at 10 s and at 22 s (each window 2 s); updraft run
    // starts a new one each time, which takes up after the window as the pipeline's
    // core does: the same messages, the numbering of the new process's from 0.
    let mut s = short_scenario(30.0);
    s.faults.kind = updraft_interfaces::FaultKind::Restart;
    s.faults.start_s = 10.0;
    s.faults.duration_s = 2.0;
    s.faults.period_s = 12.0;
    let (run, out) = Run::start(&s, "match-restart", &[]);
    let (status, _, stderr) = run.finish();
    assert!(status.success(), "{stderr}");
    let started: Vec<&str> = stderr
        .lines()
        .filter(|l| {
            l.starts_with("updraft run: started thermal-estimator")
                || l.contains("thermal-estimator crashed (fault injected")
        })
        .collect();
    assert_eq!(started.len(), 3, "one start, two restarts: {stderr}");
    let pids: std::collections::BTreeSet<&str> = started
        .iter()
        .map(|l| l.rsplit("(pid ").next().unwrap())
        .collect();
    assert_eq!(pids.len(), 3, "three processes: {started:?}");
    let log = FlightLog::open(&out).unwrap();
    check_complete_and_gapless(&log);
    let losses = log.losses().unwrap();
    assert_eq!(losses.per_topic[topics::THERMAL_ESTIMATE].restarts, 2);
    let rec = updraft_pipeline::run(&s).unwrap();
    let estimates = payloads(&log, topics::THERMAL_ESTIMATE);
    assert_eq!(estimates, strip(&rec.estimates));
    assert_eq!(
        payloads(&log, topics::GUIDANCE_COMMAND),
        strip(&rec.commands)
    );
    // Nothing from the down windows [10, 12) and [22, 24) s.
    let t = |v: &serde_json::Value| v["header"]["sim_time_ns"].as_u64().unwrap() as f64 * 1e-9;
    assert!(
        estimates
            .iter()
            .all(|e| !(10.0..12.0).contains(&t(e)) && !(22.0..24.0).contains(&t(e)))
    );
    assert!(estimates.iter().any(|e| t(e) >= 24.0));
}

#[test]
fn two_lockstep_runs_with_one_seed_record_identical_payloads() {
    let s = busy_scenario(20.0);
    let (a, _) = run_to_completion(&s, "same-a", &[]);
    let (b, _) = run_to_completion(&s, "same-b", &[]);
    let (la, lb) = (FlightLog::open(&a).unwrap(), FlightLog::open(&b).unwrap());
    for topic in topics::ALL_TOPICS {
        let (pa, pb) = (payloads(&la, topic), payloads(&lb, topic));
        assert!(!pa.is_empty(), "{topic}");
        assert_eq!(pa, pb, "{topic} differs between two runs of one seed");
        let times =
            |l: &FlightLog| -> Vec<u64> { l.raw_messages(topic).map(|m| m.log_time_ns).collect() };
        assert_eq!(times(&la), times(&lb), "{topic} log times");
    }
}

fn wait_for_file(path: &Path, min_bytes: u64) {
    let start = Instant::now();
    // The recorder flushes a chunk every 256 KiB; wait until one is on disk (a wait
    // for progress, not a timed assertion: the bound only stops a hung test).
    while std::fs::metadata(path).map(|m| m.len()).unwrap_or(0) < min_bytes {
        assert!(
            start.elapsed() < Duration::from_secs(120),
            "no data in {path:?}"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Interrupts a long run with `sig` once data is on disk; checks the documented exit
/// status (`updraft run --help`: 128 + the signal number) and that the file is
/// complete, readable and gapless up to where it stopped.
fn interrupt_mid_run(sig: &str, tag: &str, expected_code: i32) {
    let (run, out) = Run::start(&short_scenario(600.0), tag, &[]);
    run.wait_for_line("components connected");
    wait_for_file(&out, 100_000);
    signal(run.pid(), sig);
    let (status, _, stderr) = run.finish();
    assert_eq!(
        status.code(),
        Some(expected_code),
        "SIG{sig}: {status}\n{stderr}"
    );
    assert!(stderr.contains("interrupted"), "{stderr}");
    let log = FlightLog::open(&out).unwrap();
    assert!(log.is_complete(), "{:?}", log.warnings());
    let truths = log.read_all::<PlantTruth>();
    assert_eq!(truths.decode_errors, 0);
    assert!(!truths.messages.is_empty());
    assert!((truths.messages.len() as u64) < short_scenario(600.0).total_ticks());
    // What is there is gapless.
    let ticks: Vec<u64> = truths.messages.iter().map(|t| t.header.tick).collect();
    let expect: Vec<u64> = (0..ticks.len() as u64).collect();
    assert_eq!(ticks, expect);
    assert!(log.losses().unwrap().total().is_clean());
}

#[test]
fn sigint_mid_run_exits_130_and_leaves_a_complete_readable_file() {
    interrupt_mid_run("INT", "sigint", 130);
}

#[test]
fn sigterm_mid_run_exits_143_and_leaves_a_complete_readable_file() {
    interrupt_mid_run("TERM", "sigterm", 143);
}

/// Starts a long run, waits until data is on disk, and sends `sig` to the
/// thermal-estimator process alone; returns `updraft run`'s exit status and stderr.
fn signal_one_component(sig: &str, tag: &str) -> (ExitStatus, String, PathBuf) {
    let (run, out) = Run::start(&short_scenario(600.0), tag, &[]);
    let line = run.wait_for_line("started thermal-estimator (pid ");
    let pid: u32 = line
        .rsplit("(pid ")
        .next()
        .unwrap()
        .trim_end_matches(')')
        .parse()
        .unwrap();
    run.wait_for_line("components connected");
    wait_for_file(&out, 100_000);
    signal(pid, sig);
    let (status, _, stderr) = run.finish();
    (status, stderr, out)
}

#[test]
fn killing_a_component_fails_the_run_and_names_it() {
    let (status, stderr, out) = signal_one_component("KILL", "kill");
    assert_eq!(status.code(), Some(1), "{status}\n{stderr}");
    assert!(
        stderr.contains("thermal-estimator failed: killed by signal 9"),
        "{stderr}"
    );
    // The recorder still finished the file.
    let log = FlightLog::open(&out).unwrap();
    assert!(log.is_complete(), "{:?}", log.warnings());
    assert_eq!(log.read_all::<PlantTruth>().decode_errors, 0);
}

#[test]
fn a_component_stopped_by_sigterm_exits_143_and_fails_the_run() {
    // `updraft component --help`: 143 for SIGTERM. The run did not ask for it, so
    // the run fails and names the component with that status.
    let (status, stderr, out) = signal_one_component("TERM", "term-one");
    assert_eq!(status.code(), Some(1), "{status}\n{stderr}");
    assert!(
        stderr.contains("thermal-estimator: stopped (SIGTERM)"),
        "{stderr}"
    );
    assert!(
        stderr.contains("thermal-estimator failed: exit status 143"),
        "{stderr}"
    );
    let log = FlightLog::open(&out).unwrap();
    assert!(log.is_complete(), "{:?}", log.warnings());
}

#[test]
fn a_short_realtime_run_completes_cleanly() {
    let mut s = short_scenario(3.0);
    s.filter.particles = 200;
    let (out, _) = run_to_completion(&s, "realtime", &["--clock", "realtime"]);
    let log = FlightLog::open(&out).unwrap();
    check_complete_and_gapless(&log);
    assert_eq!(
        log.topic_count(topics::PLANT_TRUTH),
        s.total_ticks() + 1,
        "every plant tick recorded"
    );
}

#[test]
fn a_run_whose_stdout_is_closed_still_completes_with_status_0() {
    // The one broken-pipe rule: the reader left, which is not a failure of the run;
    // the bench's figures still go to stderr and the file is finished.
    let s = short_scenario(5.0);
    let scen = scratch("closed-stdout.toml");
    std::fs::write(&scen, s.to_toml()).unwrap();
    let out = scratch("closed-stdout.mcap");
    let _ = std::fs::remove_file(&out);
    let (reader, writer) = std::io::pipe().unwrap();
    drop(reader);
    // `output()` waits for the child whatever happens.
    let r = Command::new(EXE)
        .arg("run")
        .arg("--scenario")
        .arg(&scen)
        .arg("--out")
        .arg(&out)
        .arg("--bus")
        .arg(unique("closed-stdout"))
        .stdin(Stdio::null())
        .stdout(writer)
        .stderr(Stdio::piped())
        .output()
        .expect("updraft runs");
    let stderr = String::from_utf8_lossy(&r.stderr);
    assert_eq!(r.status.code(), Some(0), "{}\n{stderr}", r.status);
    assert!(
        !stderr.contains("panicked") && !stderr.contains("error"),
        "{stderr}"
    );
    assert!(stderr.contains("flight log"), "{stderr}");
    check_complete_and_gapless(&FlightLog::open(&out).unwrap());
}
