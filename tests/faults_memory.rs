//! Memory does not grow with the flight's length: `log info`, `log summary` and `log
//! export` of a flight 6 times longer peak at about the same RSS (the file is
//! streamed); input files and stdin are read with a size limit and a named error
//! (`scenario check /dev/zero`, `model allen < /dev/zero`); `run --out /dev/full` is
//! refused before anything runs.

mod common;

use std::process::{Command, Stdio};

use common::scratch;
use updraft_flight_recorder::synthetic::synthetic_run;

/// Runs `updraft ARGS` (stdin from `stdin`, stdout discarded) and returns its exit
/// code, stderr and peak RSS in KiB (`wait4` reaps it).
fn run_measured(args: &[&str], stdin: Stdio) -> (Option<i32>, String, i64) {
    let err = scratch(&format!("stderr-{}.txt", args.join("-").replace('/', "_")));
    let child = Command::new(env!("CARGO_BIN_EXE_updraft"))
        .args(args)
        .stdin(stdin)
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(&err).unwrap())
        .spawn()
        .expect("updraft runs");
    let pid = child.id() as libc::pid_t;
    let mut status = 0;
    // SAFETY: a zeroed rusage is valid; `pid` is our child, reaped here exactly once
    // (`Child` does not wait on drop).
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    let r = unsafe { libc::wait4(pid, &mut status, 0, &mut usage) };
    assert_eq!(r, pid, "wait4");
    drop(child);
    let code = libc::WIFEXITED(status).then(|| libc::WEXITSTATUS(status));
    let stderr = std::fs::read_to_string(&err).unwrap_or_default();
    (code, stderr, usage.ru_maxrss)
}

#[test]
fn log_readers_use_memory_independent_of_the_flight_length() {
    let short = scratch("mem-short.mcap");
    let long = scratch("mem-long.mcap");
    std::fs::write(&short, synthetic_run(300.0, 1).to_mcap_bytes()).unwrap();
    std::fs::write(&long, synthetic_run(1800.0, 1).to_mcap_bytes()).unwrap();
    let (s_len, l_len) = (
        std::fs::metadata(&short).unwrap().len(),
        std::fs::metadata(&long).unwrap().len(),
    );
    assert!(l_len > 5 * s_len, "{l_len} vs {s_len}");
    for cmd in [
        &["log", "info"][..],
        &["log", "summary"][..],
        &["log", "export", "--topic", "plant/truth"][..],
        &[
            "log",
            "export",
            "--topic",
            "thermal/estimate",
            "--format",
            "jsonl",
        ][..],
    ] {
        let rss = |file: &std::path::Path| {
            let mut a = cmd.to_vec();
            a.insert(2, file.to_str().unwrap());
            let (code, err, rss) = run_measured(&a, Stdio::null());
            assert_eq!(code, Some(0), "{a:?}: {err}");
            rss
        };
        let (a, b) = (rss(&short), rss(&long));
        // The long file is 6x the short one and tens of MB: a reader that held it would
        // grow by that much; the streaming reader keeps a few scalars per estimate.
        let grown_kib = b - a;
        assert!(
            grown_kib < (l_len as i64 / 1024) / 4,
            "{cmd:?}: peak RSS {a} KiB for {s_len} B, {b} KiB for {l_len} B"
        );
    }
}

#[test]
fn endless_inputs_stop_at_a_named_limit() {
    let (code, err, rss) = run_measured(&["scenario", "check", "/dev/zero"], Stdio::null());
    assert_eq!(code, Some(1), "{err}");
    assert!(
        err.contains("larger than 64 MiB (the input limit)"),
        "{err}"
    );
    assert!(rss < 512 * 1024, "{rss} KiB");
    let zero = std::fs::File::open("/dev/zero").unwrap();
    let (code, err, rss) = run_measured(&["model", "allen"], zero.into());
    assert_eq!(code, Some(1), "{err}");
    assert!(err.contains("line 1 is longer than 64 KiB"), "{err}");
    assert!(rss < 512 * 1024, "{rss} KiB");
    let (code, err, _) = run_measured(
        &[
            "run",
            "--out",
            "/dev/full",
            "--force",
            "--bus",
            &common::bus("full"),
        ],
        Stdio::null(),
    );
    assert_eq!(code, Some(1), "{err}");
    assert!(
        err.contains("/dev/full exists and is not a regular file"),
        "{err}"
    );
    assert!(!err.contains("started"), "{err}");
}
