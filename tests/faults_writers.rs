//! Writers refuse to overwrite without `--force`, never write through a symlink at the
//! target, and `run --out` is checked before any process starts; `campaign merge`
//! refuses an incomplete shard set and an output that is one of its inputs.

mod common;

use std::process::{Command, Output, Stdio};

use common::{bus, scratch};

fn updraft_status(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_updraft"))
        .args(args)
        .stdin(Stdio::null())
        .output()
        .expect("updraft runs")
}

fn refs(a: &[String]) -> Vec<&str> {
    a.iter().map(String::as_str).collect()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn run_out_in_a_missing_directory_fails_before_any_process_starts() {
    let o = updraft_status(&[
        "run",
        "--bus",
        &bus("nodir"),
        "--duration",
        "10",
        "--out",
        "/nonexistent-updraft-dir/x.mcap",
    ]);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{e}");
    assert!(
        e.contains("cannot create /nonexistent-updraft-dir/x.mcap"),
        "{e}"
    );
    assert!(!e.contains("started"), "no component may start: {e}");
}

#[test]
fn run_keeps_an_existing_flight_and_a_symlink_target_unless_forced() {
    let out = scratch("kept.mcap");
    std::fs::write(&out, b"previous flight").unwrap();
    let args = |force: bool| {
        let mut a = vec![
            "run".to_string(),
            "--bus".into(),
            bus("kept"),
            "--duration".into(),
            "10".into(),
            "--out".into(),
            out.to_string_lossy().into_owned(),
        ];
        if force {
            a.push("--force".into());
        }
        a
    };
    let a = args(false);
    let o = updraft_status(&refs(&a));
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{e}");
    assert!(e.contains("exists; pass --force"), "{e}");
    assert!(!e.contains("started"), "{e}");
    assert_eq!(std::fs::read(&out).unwrap(), b"previous flight");

    // A symlink at the target: refused, and with --force the link is replaced while
    // the file it pointed to is untouched.
    let victim = scratch("victim.txt");
    std::fs::write(&victim, b"not a flight log").unwrap();
    std::fs::remove_file(&out).unwrap();
    std::os::unix::fs::symlink(&victim, &out).unwrap();
    let o = updraft_status(&refs(&a));
    assert!(stderr(&o).contains("exists (a symlink)"), "{}", stderr(&o));
    let a = args(true);
    let o = updraft_status(&refs(&a));
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert_eq!(std::fs::read(&victim).unwrap(), b"not a flight log");
    let meta = std::fs::symlink_metadata(&out).unwrap();
    assert!(meta.is_file() && meta.len() > 1000, "a new flight log");
}

#[test]
fn log_export_and_plot_refuse_to_overwrite_and_never_follow_a_link() {
    let log = scratch("export-src.mcap");
    let o = updraft_status(&[
        "run",
        "--bus",
        &bus("export"),
        "--duration",
        "10",
        "--out",
        log.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let victim = scratch("export-victim.txt");
    std::fs::write(&victim, b"keep").unwrap();
    let csv = scratch("export.csv");
    std::os::unix::fs::symlink(&victim, &csv).unwrap();
    let export = |force: bool| {
        let mut a = vec![
            "log",
            "export",
            log.to_str().unwrap(),
            "--topic",
            "plant/truth",
            "--out",
            csv.to_str().unwrap(),
        ];
        if force {
            a.push("--force");
        }
        updraft_status(&a)
    };
    let o = export(false);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("--force"), "{}", stderr(&o));
    let o = export(true);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(std::fs::read(&victim).unwrap(), b"keep");
    assert!(std::fs::read_to_string(&csv).unwrap().lines().count() > 10);
    let o = export(false);
    assert_eq!(o.status.code(), Some(1), "an existing export is kept");

    let plots = scratch("plots");
    std::fs::create_dir_all(&plots).unwrap();
    std::os::unix::fs::symlink(&victim, plots.join("map.svg")).unwrap();
    let plot = |force: bool| {
        let mut a = vec!["log", "plot", log.to_str().unwrap(), "--out"];
        a.push(plots.to_str().unwrap());
        if force {
            a.push("--force");
        }
        updraft_status(&a)
    };
    let o = plot(false);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        stderr(&o).contains("map.svg exists (a symlink)"),
        "{}",
        stderr(&o)
    );
    let o = plot(true);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(std::fs::read(&victim).unwrap(), b"keep");
    assert!(
        std::fs::read_to_string(plots.join("map.svg"))
            .unwrap()
            .contains("<svg")
    );
}

#[test]
fn campaign_out_and_merge_refuse_overwrites_and_incomplete_shards() {
    let d = scratch("campaigns");
    let p = |n: &str| d.join(n).to_string_lossy().into_owned();
    let campaign = |out: &str, shard: &str, force: bool| {
        let mut a = vec![
            "campaign",
            "--filters",
            "ekf",
            "--runs",
            "2",
            "--duration",
            "100",
            "--quiet",
            "--out",
            out,
            "--shard",
            shard,
        ];
        if force {
            a.push("--force");
        }
        updraft_status(&a)
    };
    let (m1, m2) = (p("m1"), p("m2"));
    assert!(campaign(&m1, "1/2", false).status.success());
    assert!(campaign(&m2, "2/2", false).status.success());
    let before = std::fs::read_to_string(d.join("m1/runs.csv")).unwrap();
    // A second campaign into the same directory: refused before it runs.
    let o = campaign(&m1, "2/2", false);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        stderr(&o).contains("already holds results"),
        "{}",
        stderr(&o)
    );
    assert_eq!(
        std::fs::read_to_string(d.join("m1/runs.csv")).unwrap(),
        before
    );
    // A shard that holds no run.
    let o = campaign(&p("empty"), "3/3", false);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("holds no run"), "{}", stderr(&o));

    // Merging one shard of two: incomplete, named.
    let o = updraft_status(&["campaign", "merge", &m1, "--out", &p("half")]);
    assert_eq!(o.status.code(), Some(1));
    let e = stderr(&o);
    assert!(
        e.contains("incomplete: 1 of the campaign's 2 flights") && e.contains("missing: 2/2"),
        "{e}"
    );
    assert!(!d.join("half/table.md").exists());
    // Into an input shard: refused even with --force.
    let o = updraft_status(&["campaign", "merge", &m1, &m2, "--out", &m1, "--force"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        stderr(&o).contains("is one of the shards"),
        "{}",
        stderr(&o)
    );
    assert_eq!(
        std::fs::read_to_string(d.join("m1/runs.csv")).unwrap(),
        before
    );
    let o = updraft_status(&["campaign", "merge", &m1, &m2, "--out", &p("all")]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = updraft_status(&["campaign", "merge", &m1, &m2, "--out", &p("all")]);
    assert_eq!(
        o.status.code(),
        Some(1),
        "a merge is not overwritten either"
    );
}
