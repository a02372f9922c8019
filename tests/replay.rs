//! `updraft replay` on a real flight, then `updraft log` on what it wrote.

mod common;

use common::updraft;

#[test]
fn a_real_flight_replays_scores_and_exports_in_utc_and_lat_lon() {
    let dir = std::env::temp_dir().join(format!("updraft-replay-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let igc = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/igc/olsztyn.igc");
    let out = dir.join("r.mcap");
    let o = updraft(&[
        "replay",
        igc,
        "--filters",
        "centroid,ekf",
        "--out",
        out.to_str().unwrap(),
        "--json",
    ]);
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(j["phases"].as_array().unwrap().len(), 28);
    assert_eq!(j["used_tas"], true);
    assert_eq!(j["filters"].as_array().unwrap().len(), 2);
    let centroid = &j["filters"][0];
    assert_eq!(centroid["filter"], "centroid");
    // The centroid locks on 22 of the 23 phases of ≥ 3 turns within 45 s, and predicts
    // the next turn's centre better than persistence.
    assert_eq!(centroid["score"]["long_phases"], 23);
    assert!(
        centroid["score"]["long_phases_locked_in_time"]
            .as_u64()
            .unwrap()
            >= 20
    );
    let med = centroid["score"]["estimate"]["median_m"].as_f64().unwrap();
    let pers = centroid["score"]["persistence"]["median_m"]
        .as_f64()
        .unwrap();
    assert!(med < pers, "{med} vs persistence {pers}");
    let log = dir.join("r-centroid.mcap");
    assert!(log.exists() && dir.join("r-ekf.mcap").exists());

    let s = updraft(&["log", "summary", log.to_str().unwrap(), "--json"]);
    let s: serde_json::Value = serde_json::from_slice(&s.stdout).unwrap();
    assert_eq!(s["truth_present"], false);
    assert_eq!(s["replay"]["circling_phases"], 28);
    let found = s["replay"]["thermals_found"].as_array().unwrap();
    assert!(found.len() >= 10, "{}", found.len());
    for t in found {
        let (lat, lon) = (
            t["centre_start_lat_lon_deg"][0].as_f64().unwrap(),
            t["centre_start_lat_lon_deg"][1].as_f64().unwrap(),
        );
        // Around Olsztyn, during the flight (UTC 10:16-15:12).
        assert!(
            (53.0..54.5).contains(&lat) && (19.5..21.5).contains(&lon),
            "{t}"
        );
        let utc = t["start_utc_s"].as_f64().unwrap();
        assert!((36_900.0..54_800.0).contains(&utc), "{t}");
    }

    let e = updraft(&[
        "log",
        "export",
        log.to_str().unwrap(),
        "--topic",
        "sensors/nav",
    ]);
    let text = String::from_utf8(e.stdout).unwrap();
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |n: &str| head.iter().position(|h| *h == n).unwrap();
    let (u, la, lo) = (col("utc_s"), col("lat_deg"), col("lon_deg"));
    let first: Vec<&str> = lines.next().unwrap().split(',').collect();
    // The first tick is the second fix in flight: 10:17:0x UTC at the airfield.
    let utc: f64 = first[u].parse().unwrap();
    assert!((37_020.0..37_040.0).contains(&utc), "{utc}");
    let lat: f64 = first[la].parse().unwrap();
    let lon: f64 = first[lo].parse().unwrap();
    assert!(
        (lat - 53.7716).abs() < 0.01 && (lon - 20.4193).abs() < 0.01,
        "{lat} {lon}"
    );
    // The flight's own turn centres as a reference CSV, read back as the reference:
    // every estimate within 60 s of a turn centre is scored against it.
    let csv = dir.join("turns.csv");
    updraft(&[
        "replay",
        igc,
        "--filters",
        "centroid",
        "--out",
        out.to_str().unwrap(),
        "--reference-out",
        csv.to_str().unwrap(),
    ]);
    // An existing log is not replaced without --force.
    let again = std::process::Command::new(env!("CARGO_BIN_EXE_updraft"))
        .args(["replay", igc, "--filters", "centroid", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(again.status.code(), Some(1));
    let text = std::fs::read_to_string(&csv).unwrap();
    assert!(text.starts_with("utc_s,lat_deg,lon_deg,drift_north_mps,drift_east_mps\n"));
    assert!(
        text.lines().count() > 100,
        "{} turns",
        text.lines().count() - 1
    );
    let o = updraft(&[
        "replay",
        igc,
        "--filters",
        "centroid",
        "--out",
        out.to_str().unwrap(),
        "--reference",
        csv.to_str().unwrap(),
        "--json",
        "--force",
    ]);
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let r = &j["filters"][0]["reference"];
    assert!(r["count"].as_u64().unwrap() > 500, "{r}");
    let m = r["median_m"].as_f64().unwrap();
    assert!(m > 5.0 && m < 200.0, "{r}");

    let plots = dir.join("plots");
    let p = updraft(&[
        "log",
        "plot",
        log.to_str().unwrap(),
        "--out",
        plots.to_str().unwrap(),
    ]);
    let listed = String::from_utf8(p.stdout).unwrap();
    assert_eq!(listed.lines().count(), 4, "{listed}");
    let svg = std::fs::read_to_string(plots.join("map.svg")).unwrap();
    assert!(svg.contains("thermals found") && svg.contains("turn centres"));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn bad_input_is_a_named_error() {
    let dir = std::env::temp_dir().join(format!("updraft-replay-bad-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let garbage = dir.join("g.igc");
    std::fs::write(&garbage, b"\x00\x01 not an igc file\nBxxxx\n").unwrap();
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_updraft"))
        .args(["replay", garbage.to_str().unwrap(), "--out"])
        .arg(dir.join("g.mcap"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("no valid fix (B record) in 2 lines (1 malformed"),
        "{err}"
    );
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_updraft"))
        .args([
            "replay",
            concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/igc/olsztyn.igc"),
        ])
        .args(["--polar", "glider-x", "--out"])
        .arg(dir.join("g.mcap"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("unknown polar `glider-x`"), "{err}");
    // Faults are for simulated flights: refused by name, in-process and on the bench.
    let faulty = dir.join("faulty.toml");
    std::fs::write(&faulty, "[faults]\nkind = \"restart\"\n").unwrap();
    let flight = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/igc/olsztyn.igc");
    for cmd in [&["replay", flight][..], &["run", "--replay", flight][..]] {
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_updraft"))
            .args(cmd)
            .arg("--scenario")
            .arg(&faulty)
            .arg("--out")
            .arg(dir.join("f.mcap"))
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(1), "{cmd:?}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            err.contains("faults.kind = restart: fault injection is for simulated flights"),
            "{cmd:?}: {err}"
        );
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The estimates of a log, as recorded, without the wall-clock field.
fn estimates_of(log: &std::path::Path) -> Vec<serde_json::Value> {
    let e = updraft(&[
        "log",
        "export",
        log.to_str().unwrap(),
        "--topic",
        "thermal/estimate",
        "--format",
        "jsonl",
    ]);
    String::from_utf8(e.stdout)
        .unwrap()
        .lines()
        .map(|l| {
            let mut v: serde_json::Value = serde_json::from_str(l).unwrap();
            let m = v["message"].as_object_mut().unwrap();
            m.remove("update_time_us");
            v["message"].take()
        })
        .collect()
}

#[test]
fn the_bench_replays_a_flight_as_the_in_process_replay_does() {
    let dir = std::env::temp_dir().join(format!("updraft-run-replay-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let igc = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/igc/olsztyn.igc");
    let bench = dir.join("bench.mcap");
    let bus = format!("test-replay-{}", std::process::id());
    let run = updraft(&[
        "run",
        "--replay",
        igc,
        "--bus",
        &bus,
        "--out",
        bench.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(!err.contains("missing") && !err.contains("lost:"), "{err}");
    let inproc = dir.join("inproc.mcap");
    updraft(&[
        "replay",
        igc,
        "--filters",
        "rapf",
        "--restart",
        "never",
        "--out",
        inproc.to_str().unwrap(),
    ]);
    // Message for message: the five processes in lockstep give the in-process replay's
    // estimates (the wall-clock update time aside).
    let (a, b) = (estimates_of(&bench), estimates_of(&inproc));
    assert_eq!(a.len(), 2407);
    assert!(
        a == b,
        "the bench's estimates differ from the in-process replay's"
    );
    // The bench's log is a replayed flight for the log tools too.
    let s = updraft(&["log", "summary", bench.to_str().unwrap(), "--json"]);
    let s: serde_json::Value = serde_json::from_slice(&s.stdout).unwrap();
    assert_eq!(s["replay"]["circling_phases"], 28);
    assert_eq!(s["messages"]["lost"], 0);
    // Realtime is refused with the reason.
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_updraft"))
        .args([
            "run", "--replay", igc, "--clock", "realtime", "--bus", &bus, "--out",
        ])
        .arg(dir.join("rt.mcap"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--replay runs in lockstep only"));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn the_rapf_with_the_replay_scenario_beats_persistence_on_real_flights() {
    // The embedded `replay` scenario (the default of `updraft replay`), seed 1: the
    // RAPF's predictive median on olsztyn is 54.3 m and on new_zealand 42.9 m, within
    // the 60 m aimed at and well below the persistence baseline (127.8, 176.6 m); with
    // the simulator's filter settings (`--scenario default`) 94.3 and 64.7 m.
    let dir = std::env::temp_dir().join(format!("updraft-replay-rapf-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let rapf = |name: &str, scenario: Option<&str>| {
        let igc = format!("{}/tests/data/igc/{name}.igc", env!("CARGO_MANIFEST_DIR"));
        let out = dir.join(format!("{name}.mcap"));
        let mut args = vec![
            "replay".to_string(),
            igc,
            "--filters".into(),
            "rapf".into(),
            "--out".into(),
            out.to_str().unwrap().into(),
            "--force".into(),
            "--json".into(),
        ];
        if let Some(s) = scenario {
            args.extend(["--scenario".to_string(), s.to_string()]);
        }
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let j: serde_json::Value = serde_json::from_slice(&updraft(&args).stdout).unwrap();
        let s = &j["filters"][0]["score"];
        (
            s["estimate"]["median_m"].as_f64().unwrap(),
            s["persistence"]["median_m"].as_f64().unwrap(),
        )
    };
    for (name, most_m) in [("olsztyn", 60.0), ("new_zealand", 60.0)] {
        let (med, pers) = rapf(name, None);
        assert!(med <= most_m, "{name}: RAPF median {med:.1} m > {most_m} m");
        assert!(
            med < 0.75 * pers,
            "{name}: RAPF median {med:.1} m against persistence {pers:.1} m"
        );
        // The replay scenario's keys are worth more than 10 m here.
        let (sim, _) = rapf(name, Some("default"));
        assert!(
            sim > med + 10.0,
            "{name}: the simulator's settings give {sim:.1} m, the replay's {med:.1} m"
        );
    }
    std::fs::remove_dir_all(&dir).ok();
}
