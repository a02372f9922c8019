//! The flight log end to end: record a synthetic run, read it back, damage it.

use std::io::Cursor;

use updraft_flight_recorder::export::{ExportFormat, export_topic};
use updraft_flight_recorder::synthetic::synthetic_run;
use updraft_flight_recorder::writer::{METADATA_LOSSES, METADATA_RUN};
use updraft_flight_recorder::{
    FlightLog, FlightLogWriter, LogError, ParticleCloud, RunMetadata, SeqVerdict, WriteOutcome,
};
use updraft_interfaces::{
    EnergyRate, Header, Health, NavState, PlantTruth, Scenario, ThermalEstimate, topics,
};

/// A file whose bytes the test can look at while the writer still holds it.
#[derive(Clone, Default)]
struct SharedFile(std::rc::Rc<std::cell::RefCell<Cursor<Vec<u8>>>>);

impl std::io::Write for SharedFile {
    fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
        self.0.borrow_mut().write(b)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

impl std::io::Seek for SharedFile {
    fn seek(&mut self, p: std::io::SeekFrom) -> std::io::Result<u64> {
        self.0.borrow_mut().seek(p)
    }
}

/// Equality without printing two huge vectors on failure.
fn same<T: PartialEq>(a: &[T], b: &[T]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x == y)
}

fn meta() -> RunMetadata {
    RunMetadata {
        scenario_toml: Scenario::default().to_toml(),
        software_version: "9.9.9-test".into(),
        scenario_name: "paper-default".into(),
        seed: 1,
    }
}

#[test]
fn a_recorded_run_reads_back_message_for_message() {
    let run = synthetic_run(30.0, 7);
    let bytes = run.to_mcap_bytes();
    let log = FlightLog::from_bytes(&bytes).unwrap();
    assert!(log.is_complete(), "{:?}", log.warnings());
    assert!(log.warnings().is_empty(), "{:?}", log.warnings());
    assert_eq!(log.channels().len(), topics::ALL_TOPICS.len());
    for c in log.channels() {
        assert_eq!(c.message_encoding, "json");
        assert_eq!(c.schema_encoding, "jsonschema");
        assert!(c.schema.contains("\"header\""), "{}", c.topic);
    }
    assert_eq!(log.topic_count(topics::PLANT_TRUTH), 1500);
    assert_eq!(log.topic_count(topics::THERMAL_ESTIMATE), 150);
    assert_eq!(log.topic_count(topics::PARTICLE_CLOUD), 30);
    assert_eq!(log.topic_count(topics::HEALTH), 5 * 30);
    let rate = log.channel(topics::PLANT_TRUTH).unwrap().rate_hz().unwrap();
    assert!((rate - 50.0).abs() < 1e-9, "{rate}");
    assert_eq!(log.time_range_ns(), Some((0, 29_980_000_000)));
    // Payloads are identical after the round trip (JSON floats round-trip exactly).
    assert!(same(&log.read_all::<PlantTruth>().messages, &run.truths));
    assert!(same(
        &log.read_all::<ThermalEstimate>().messages,
        &run.estimates
    ));
    assert!(same(&log.read_all::<ParticleCloud>().messages, &run.clouds));
    assert!(same(&log.read_all::<Health>().messages, &run.health));
    let stamped: Vec<_> = log.messages::<EnergyRate>().map(|m| m.unwrap()).collect();
    assert_eq!(stamped[10].log_time_ns, run.energies[10].header.sim_time_ns);
    assert!(stamped[10].publish_time_ns > 1_700_000_000_000_000_000);
    // Metadata: scenario and version, and clean loss counts.
    assert_eq!(log.scenario().unwrap(), run.scenario);
    assert_eq!(log.software_version(), Some(env!("CARGO_PKG_VERSION")));
    let losses = log.losses().unwrap();
    assert_eq!(losses.per_topic.len(), 8);
    let total = losses.total();
    assert!(total.is_clean(), "{total:?}");
    assert_eq!(total.received, log.message_count());
    assert_eq!(total.written, log.message_count());
    assert!(log.has_truth());
}

#[test]
fn recording_is_deterministic() {
    let run = synthetic_run(10.0, 3);
    assert_eq!(run.to_mcap_bytes(), run.to_mcap_bytes());
    assert_eq!(synthetic_run(10.0, 3).to_mcap_bytes(), run.to_mcap_bytes());
}

#[test]
fn decimated_reads_are_bounded_evenly_spread_and_whole_below_the_cap() {
    // 20 s at 50 Hz: 1 000 truths.
    let log = FlightLog::from_bytes(&synthetic_run(20.0, 5).to_mcap_bytes()).unwrap();
    let all = log.read_sorted::<PlantTruth>();
    assert_eq!(all.len(), 1000);
    assert_eq!(log.read_decimated::<PlantTruth>(1000), all);
    for cap in [7, 100, 999] {
        let d = log.read_decimated::<PlantTruth>(cap);
        assert!(
            d.len() <= cap && d.len() > cap / 2,
            "cap {cap}: {} kept",
            d.len()
        );
        // Every k-th message from the first (k a power of two): equal spacing.
        let k = all.iter().position(|m| *m == d[1]).unwrap();
        assert!(k.is_power_of_two(), "cap {cap}: stride {k}");
        assert_eq!(d.len(), all.len().div_ceil(k), "cap {cap}");
        for (i, m) in d.iter().enumerate() {
            assert_eq!(*m, all[i * k], "cap {cap}, kept #{i}");
        }
    }
}

#[test]
fn gaps_duplicates_and_non_finite_values_are_counted_in_the_file() {
    let mut w = FlightLogWriter::new(Cursor::new(Vec::new()), &meta()).unwrap();
    let mut nav = NavState::default();
    for seq in [0u64, 1, 2, 5, 4, 4, 6] {
        nav.header = Header {
            sim_time_ns: seq * 20_000_000,
            tick: seq,
            seq,
        };
        w.write(&nav, 0).unwrap();
    }
    let mut bad = NavState::default();
    bad.header.seq = 7;
    bad.position_ned_m[2] = f64::NAN;
    assert_eq!(w.write(&bad, 0).unwrap(), WriteOutcome::Rejected);
    bad.position_ned_m[2] = f64::INFINITY;
    bad.header.seq = 8;
    assert_eq!(w.write(&bad, 0).unwrap(), WriteOutcome::Rejected);
    // Two health publishers with their own sequence numbers: no false gaps.
    for component in [0u32, 3] {
        for seq in 0..3 {
            let h = Health {
                header: Header {
                    seq,
                    ..Default::default()
                },
                component,
                ..Default::default()
            };
            assert_eq!(
                w.write(&h, 0).unwrap(),
                WriteOutcome::Written(SeqVerdict::InOrder)
            );
        }
    }
    let report = w.finish().unwrap();
    assert!(w.write(&nav, 0).is_err(), "writes after finish are refused");
    let bytes = w.into_inner().unwrap().into_inner();
    let log = FlightLog::from_bytes(&bytes).unwrap();
    let l = log.losses().unwrap();
    assert_eq!(l, report);
    let n = l.per_topic[topics::NAV_STATE];
    assert_eq!(
        (
            n.received,
            n.written,
            n.lost,
            n.reordered,
            n.duplicates,
            n.rejected
        ),
        (9, 7, 1, 1, 1, 2)
    );
    assert!(l.per_topic[topics::HEALTH].is_clean());
    assert_eq!(log.topic_count(topics::NAV_STATE), 7);
    assert!(log.metadata().contains_key(METADATA_RUN));
    assert!(log.metadata().contains_key(METADATA_LOSSES));
}

#[test]
fn a_particle_slice_is_recorded_without_copy_and_reads_back() {
    let run = synthetic_run(3.0, 2);
    let mut w = FlightLogWriter::new(Cursor::new(Vec::new()), &meta()).unwrap();
    for c in &run.clouds {
        let h = updraft_interfaces::ParticleCloudHeader {
            header: c.header,
            total_particles: c.total_particles,
            count: c.particles.len() as u32,
        };
        assert_eq!(
            w.write_particle_cloud(&h, &c.particles, 5).unwrap(),
            WriteOutcome::Written(SeqVerdict::InOrder)
        );
    }
    w.finish().unwrap();
    let log = FlightLog::from_bytes(&w.into_inner().unwrap().into_inner()).unwrap();
    assert!(same(&log.read_all::<ParticleCloud>().messages, &run.clouds));
}

#[test]
fn a_log_without_truth_says_so() {
    let run = synthetic_run(12.0, 1);
    let mut w = FlightLogWriter::new(Cursor::new(Vec::new()), &meta()).unwrap();
    for (nav, est) in run.navs.iter().zip(run.estimates.iter().cycle()) {
        w.write(nav, 0).unwrap();
        let _ = est;
    }
    for e in &run.estimates {
        w.write(e, 0).unwrap();
    }
    w.finish().unwrap();
    let log = FlightLog::from_bytes(&w.into_inner().unwrap().into_inner()).unwrap();
    assert!(!log.has_truth());
    assert!(log.read_all::<PlantTruth>().messages.is_empty());
    // The channel exists (the recorder declares every topic) but holds nothing.
    assert_eq!(log.topic_count(topics::PLANT_TRUTH), 0);
    let dir = std::env::temp_dir().join(format!("updraft-notruth-{}", std::process::id()));
    let files = updraft_flight_recorder::plot::flight::flight_plots(&log, &dir).unwrap();
    assert_eq!(files.len(), 4);
    for f in &files {
        assert!(
            std::fs::metadata(f).unwrap().len() > 5_000,
            "{}",
            f.display()
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_killed_recorder_leaves_a_readable_prefix() {
    let run = synthetic_run(60.0, 2);
    let file = SharedFile::default();
    let mut w = FlightLogWriter::with_chunk_size(file.clone(), &meta(), 64 * 1024).unwrap();
    for t in &run.truths {
        w.write(t, 0).unwrap();
    }
    w.flush().unwrap();
    // The bytes on disk at this point are what a SIGKILL leaves.
    let bytes = file.0.borrow().get_ref().clone();
    drop(w);
    let full = FlightLog::from_bytes(&bytes).unwrap();
    let n_full = full.topic_count(topics::PLANT_TRUTH);
    // Everything flushed is readable, though the file was never finished.
    assert_eq!(n_full, 3000);
    assert!(!full.is_complete());
    assert!(
        full.warnings()[0].contains("killed"),
        "{:?}",
        full.warnings()
    );
    let mut last = 0;
    let mut saw_partial = false;
    for frac in [0.1, 0.3, 0.5, 0.7, 0.9, 0.99] {
        let cut = (bytes.len() as f64 * frac) as usize;
        let log = FlightLog::from_bytes(&bytes[..cut]).unwrap();
        assert!(!log.is_complete());
        assert!(!log.warnings().is_empty());
        let n = log.topic_count(topics::PLANT_TRUTH);
        assert!(n >= last, "more of the file never yields fewer messages");
        assert!(n < n_full);
        if n > 0 {
            saw_partial = true;
            // What was read is exactly the run's prefix.
            let got = log.read_all::<PlantTruth>().messages;
            assert!(same(&got, &run.truths[..got.len()]));
        }
        assert!(log.losses().is_err(), "no loss record in a killed file");
        last = n;
    }
    assert!(saw_partial);
    assert!(last > 2000, "a 1 % cut keeps most of the data: {last}");
}

#[test]
fn foreign_and_empty_files_are_refused_with_a_reason() {
    match FlightLog::from_bytes(b"") {
        Err(LogError::NotMcap(why)) => assert!(why.contains("empty")),
        other => panic!("{other:?}"),
    }
    match FlightLog::from_bytes(b"PK\x03\x04 this is a zip file, not a log") {
        Err(e) => assert!(e.to_string().contains("not an MCAP file"), "{e}"),
        Ok(_) => panic!("a zip file was accepted"),
    }
    let e = FlightLog::open(std::path::Path::new("/nonexistent/run.mcap")).unwrap_err();
    assert!(e.to_string().contains("/nonexistent/run.mcap"), "{e}");
    // Magic bytes followed by garbage: an (empty) log with a warning, no panic.
    let mut junk = mcap::MAGIC.to_vec();
    junk.extend_from_slice(&[0xff; 64]);
    let log = FlightLog::from_bytes(&junk).unwrap();
    assert_eq!(log.message_count(), 0);
    assert!(!log.warnings().is_empty());
}

#[test]
fn a_damaged_chunk_in_the_middle_loses_only_itself() {
    let run = synthetic_run(60.0, 4);
    let mut w =
        FlightLogWriter::with_chunk_size(Cursor::new(Vec::new()), &meta(), 64 * 1024).unwrap();
    for t in &run.truths {
        w.write(t, 0).unwrap();
    }
    w.finish().unwrap();
    let mut bytes = w.into_inner().unwrap().into_inner();
    // Flip bytes in the middle of the file (inside some chunk's compressed data).
    let mid = bytes.len() / 2;
    for b in &mut bytes[mid..mid + 16] {
        *b ^= 0x5a;
    }
    let log = FlightLog::from_bytes(&bytes).unwrap();
    let n = log.topic_count(topics::PLANT_TRUTH);
    assert!(n < 3000 && n > 2000, "{n}");
    assert!(
        log.warnings().iter().any(|w| w.contains("damaged")),
        "{:?}",
        log.warnings()
    );
    // Every message that was read is intact.
    for t in log.read_all::<PlantTruth>().messages {
        assert!(t == run.truths[t.header.seq as usize]);
    }
}

#[test]
fn export_writes_csv_and_json_lines() {
    let run = synthetic_run(5.0, 1);
    let log = FlightLog::from_bytes(&run.to_mcap_bytes()).unwrap();
    let mut csv = Vec::new();
    let s = export_topic(&log, topics::THERMAL_ESTIMATE, ExportFormat::Csv, &mut csv).unwrap();
    assert_eq!(s.messages, 25);
    let text = String::from_utf8(csv).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(
        &header[..5],
        &[
            "log_time_ns",
            "publish_time_ns",
            "header.sim_time_ns",
            "header.tick",
            "header.seq"
        ]
    );
    let trust_col = header.iter().position(|h| *h == "trust").unwrap();
    let cov_col = header.iter().position(|h| *h == "state_cov[5][5]").unwrap();
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 25);
    assert_eq!(
        rows[3][trust_col].parse::<f64>().unwrap(),
        run.estimates[3].trust
    );
    assert_eq!(
        rows[3][cov_col].parse::<f64>().unwrap(),
        run.estimates[3].state_cov[5][5]
    );
    // The cloud is a table of particles.
    let mut csv = Vec::new();
    let s = export_topic(&log, topics::PARTICLE_CLOUD, ExportFormat::Csv, &mut csv).unwrap();
    assert_eq!((s.messages, s.rows), (5, 5 * 120));
    // JSON lines: one object per message, the payload as recorded.
    let mut jl = Vec::new();
    export_topic(&log, topics::NAV_STATE, ExportFormat::Jsonl, &mut jl).unwrap();
    let first: serde_json::Value =
        serde_json::from_str(String::from_utf8(jl).unwrap().lines().next().unwrap()).unwrap();
    let nav: NavState = serde_json::from_value(first["message"].clone()).unwrap();
    assert_eq!(nav, run.navs[0]);
    let e = export_topic(&log, "no/such", ExportFormat::Csv, &mut Vec::new()).unwrap_err();
    assert!(e.to_string().contains("thermal/estimate"), "{e}");
}

fn names_of(f: &std::path::Path) -> String {
    f.file_name().unwrap().to_string_lossy().into_owned()
}

#[test]
fn plots_of_a_synthetic_run_are_written_as_png_and_svg() {
    // Set UPDRAFT_PLOT_DIR to keep the figures for a look.
    let dir = std::env::var_os("UPDRAFT_PLOT_DIR")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| {
            std::env::temp_dir().join(format!("updraft-plots-{}", std::process::id()))
        });
    let log = FlightLog::from_bytes(&synthetic_run(200.0, 5).to_mcap_bytes()).unwrap();
    let files = updraft_flight_recorder::plot::flight::flight_plots(&log, &dir).unwrap();
    let names: Vec<String> = files
        .iter()
        .map(|f| f.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    assert_eq!(
        names,
        ["map.png", "map.svg", "timeseries.png", "timeseries.svg"]
    );
    for f in &files {
        let bytes = std::fs::read(f).unwrap();
        assert!(
            bytes.len() > 10_000,
            "{} is {} bytes",
            f.display(),
            bytes.len()
        );
        if f.extension().unwrap() == "png" {
            assert_eq!(&bytes[1..4], b"PNG");
        } else {
            let svg = String::from_utf8(bytes).unwrap();
            let must = if names_of(f) == "map.svg" {
                "estimated centre"
            } else {
                "trust"
            };
            assert!(svg.contains(must), "{} lacks {must:?}", f.display());
        }
    }
    if std::env::var_os("UPDRAFT_PLOT_DIR").is_none() {
        let _ = std::fs::remove_dir_all(&dir);
    }
}
