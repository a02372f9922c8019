//! Property tests: random, truncated and corrupted bytes fed to every reader function
//! never panic, and what is read from a truncated file is a prefix of the run.

use std::collections::BTreeMap;
use std::sync::OnceLock;

use proptest::prelude::*;
use updraft_flight_recorder::export::{ExportFormat, export_topic};
use updraft_flight_recorder::plot::flight::{FlightData, map_figure, timeseries_panels};
use updraft_flight_recorder::synthetic::synthetic_run;
use updraft_flight_recorder::{FlightLog, LossReport, ParticleCloud};
use updraft_interfaces::{
    AirData, EnergyRate, GuidanceCommand, Health, NavState, PlantTruth, ThermalEstimate, topics,
};

fn base() -> &'static [u8] {
    static B: OnceLock<Vec<u8>> = OnceLock::new();
    B.get_or_init(|| synthetic_run(4.0, 9).to_mcap_bytes())
}

/// Calls every read-side function on whatever `bytes` give.
fn exercise(bytes: &[u8]) {
    let Ok(log) = FlightLog::from_bytes(bytes) else {
        return;
    };
    let _ = (
        log.channels(),
        log.time_range_ns(),
        log.metadata(),
        log.warnings(),
    );
    let _ = (
        log.scenario(),
        log.software_version(),
        log.losses(),
        log.has_truth(),
    );
    let _ = log.sequence_report().total();
    for c in log.channels() {
        let _ = c.rate_hz();
        let _ = log.raw_messages(&c.topic).count();
    }
    let _ = log.read_all::<PlantTruth>();
    let _ = log.read_all::<NavState>();
    let _ = log.read_all::<AirData>();
    let _ = log.read_all::<EnergyRate>();
    let _ = log.read_all::<ThermalEstimate>();
    let _ = log.read_all::<ParticleCloud>();
    let _ = log.read_all::<GuidanceCommand>();
    let _ = log.read_all::<Health>();
    for topic in topics::ALL_TOPICS {
        let _ = export_topic(&log, topic, ExportFormat::Csv, &mut std::io::sink());
        let _ = export_topic(&log, topic, ExportFormat::Jsonl, &mut std::io::sink());
    }
    let d = FlightData::from_log(&log);
    let _ = map_figure(&d);
    let _ = timeseries_panels(&d);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(96))]

    #[test]
    fn random_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..4096)) {
        exercise(&bytes);
    }

    #[test]
    fn random_bytes_after_the_magic_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..4096)) {
        let mut b = mcap::MAGIC.to_vec();
        b.extend_from_slice(&bytes);
        exercise(&b);
    }

    #[test]
    fn truncated_files_read_a_prefix(frac in 0.0f64..1.0) {
        let full = base();
        let cut = (full.len() as f64 * frac) as usize;
        exercise(&full[..cut]);
        if let Ok(log) = FlightLog::from_bytes(&full[..cut]) {
            let all = FlightLog::from_bytes(full).unwrap().read_all::<NavState>().messages;
            let got = log.read_all::<NavState>().messages;
            prop_assert!(got.len() <= all.len());
            prop_assert!(got.iter().zip(&all).all(|(a, b)| a == b));
        }
    }

    #[test]
    fn corrupted_files_never_panic(
        flips in proptest::collection::vec((0.0f64..1.0, any::<u8>()), 1..16),
        cut in 0.5f64..1.0,
    ) {
        let mut b = base().to_vec();
        for (pos, x) in flips {
            let i = ((b.len() - 1) as f64 * pos) as usize;
            b[i] ^= x | 1;
        }
        let cut = (b.len() as f64 * cut) as usize;
        exercise(&b);
        exercise(&b[..cut]);
    }

    #[test]
    fn loss_records_with_any_content_never_panic(
        m in proptest::collection::btree_map(".{0,24}", ".{0,24}", 0..12)
    ) {
        let m: BTreeMap<String, String> = m;
        let _ = LossReport::from_metadata(&m);
    }
}
