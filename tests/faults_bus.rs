//! Two starts on one bus at the same moment: exactly one runs (and completes, its file
//! whole), the other is refused at once, naming the bus; neither harms the other.

mod common;

use common::{Bench, bus, scratch};
use updraft_flight_recorder::FlightLog;

#[test]
fn two_simultaneous_starts_on_one_bus_one_runs_one_is_refused() {
    let name = bus("race");
    let outs = [scratch("race-a.mcap"), scratch("race-b.mcap")];
    let start = |out: &std::path::Path| {
        Bench::start(&[
            "run",
            "--bus",
            &name,
            "--duration",
            "200",
            "--out",
            out.to_str().unwrap(),
        ])
    };
    let (a, b) = (start(&outs[0]), start(&outs[1]));
    let results = [a.finish(), b.finish()];
    let ok: Vec<usize> = (0..2).filter(|i| results[*i].0.success()).collect();
    assert_eq!(ok.len(), 1, "exactly one run: {results:?}");
    let (won, lost) = (ok[0], 1 - ok[0]);
    assert_eq!(results[lost].0.code(), Some(1));
    assert!(
        results[lost]
            .2
            .contains(&format!("bus {name:?} is in use by another run")),
        "{}",
        results[lost].2
    );
    assert!(!results[lost].2.contains("started"), "{}", results[lost].2);
    assert!(!outs[lost].exists(), "the refused run created no file");
    let log = FlightLog::open(&outs[won]).unwrap();
    assert!(log.is_complete());
    assert_eq!(log.losses().unwrap().total().lost, 0);
}
