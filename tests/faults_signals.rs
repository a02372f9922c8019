//! Signals that are not a request to stop must not end a run: SIGURG and SIGCONT to a
//! component or to the launcher, and a component stopped (SIGSTOP, as by Ctrl-Z or a
//! debugger) and continued, leave a lockstep run that completes with status 0, the
//! whole duration recorded and nothing lost. SIGTERM still ends it with 143.

mod common;

use common::{Bench, bus, scratch, signal};
use updraft_pipeline::RunSummary;

const DURATION_S: &str = "2500";

fn start(tag: &str) -> (Bench, std::path::PathBuf) {
    let out = scratch(&format!("{tag}.mcap"));
    let b = Bench::start(&[
        "run",
        "--bus",
        &bus(tag),
        "--duration",
        DURATION_S,
        "--json",
        "--out",
        out.to_str().unwrap(),
    ]);
    b.wait_for_line("components connected");
    (b, out)
}

#[test]
fn urg_cont_and_stop_cont_do_not_end_a_run() {
    let (b, out) = start("sigurg");
    let rapf = b.component_pid("thermal-estimator");
    let sensor = b.component_pid("sensor-bridge");
    let launcher = b.pid();
    for _ in 0..3 {
        signal(rapf, "URG");
        signal(rapf, "CONT");
        signal(launcher, "CONT");
        signal(launcher, "URG");
        signal(sensor, "STOP");
        std::thread::sleep(std::time::Duration::from_millis(50));
        signal(sensor, "CONT");
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    let (status, stdout, stderr) = b.finish();
    assert_eq!(status.code(), Some(0), "stderr:\n{stderr}");
    let summary: RunSummary = serde_json::from_str(&stdout).expect("JSON summary");
    assert_eq!(summary.end_reason.as_deref(), Some("duration-reached"));
    assert_eq!(summary.duration_s, 2500.0);
    assert_eq!(summary.messages.lost, 0);
    assert!(!stderr.contains("interrupted"), "{stderr}");
    let _ = std::fs::remove_file(out);
}

#[test]
fn sigterm_to_the_launcher_after_other_signals_exits_143() {
    let (b, out) = start("sigterm");
    let launcher = b.pid();
    signal(launcher, "URG");
    signal(launcher, "TERM");
    // Another signal right after must not hide the SIGTERM.
    signal(launcher, "CONT");
    let (status, _, stderr) = b.finish();
    assert_eq!(status.code(), Some(143), "stderr:\n{stderr}");
    assert!(stderr.contains("interrupted"), "{stderr}");
    let _ = std::fs::remove_file(out);
}
