//! A run that does not reach its end still gets a summary that says why: SIGINT gives
//! end reason "interrupted (SIGINT)"; a recorder killed with SIGKILL leaves a file the
//! launcher still summarises (and the run fails, naming the recorder and the
//! unfinished file).

mod common;

use common::{Bench, bus, scratch, signal};
use updraft_pipeline::RunSummary;

fn start(tag: &str) -> Bench {
    let out = scratch(&format!("{tag}.mcap"));
    let b = Bench::start(&[
        "run",
        "--bus",
        &bus(tag),
        "--duration",
        "3000",
        "--json",
        "--out",
        out.to_str().unwrap(),
    ]);
    b.wait_for_line("components connected");
    std::thread::sleep(std::time::Duration::from_millis(500));
    b
}

#[test]
fn an_interrupted_run_names_the_signal_as_its_end() {
    let b = start("crash-int");
    signal(b.pid(), "INT");
    let (status, stdout, stderr) = b.finish();
    assert_eq!(status.code(), Some(130), "{stderr}");
    let s: RunSummary = serde_json::from_str(&stdout).expect("a summary");
    assert_eq!(s.end_reason.as_deref(), Some("interrupted (SIGINT)"));
    assert!(s.duration_s > 0.0 && s.duration_s < 3000.0);
}

#[test]
fn a_killed_recorder_still_gets_a_summary_of_its_file() {
    let b = start("crash-rec");
    signal(b.component_pid("flight-recorder"), "KILL");
    let (status, stdout, stderr) = b.finish();
    assert_eq!(status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("flight-recorder failed: killed by signal 9"),
        "{stderr}"
    );
    assert!(stderr.contains("not finished by the recorder"), "{stderr}");
    let s: RunSummary = serde_json::from_str(&stdout).expect("a summary of the partial file");
    assert!(
        s.end_reason
            .as_deref()
            .unwrap()
            .starts_with("stopped: flight-recorder failed"),
        "{s:?}"
    );
    assert!(s.messages.recorded > 0);
}
