//! Injected faults (`[faults]`) through the in-process pipeline: each is counted, none
//! makes the estimator trust a wrong thermal, the estimator locks again after it, and
//! a fault-free scenario's summary has no `faults` section.

use updraft_interfaces::{FaultChannel, FaultKind, Scenario, SensorPreset};
use updraft_pipeline::{FaultSummary, RunSummary, run};

/// 200 s of the default flight, the fault at 80 s for `duration_s`.
fn faulted(kind: FaultKind, duration_s: f64) -> Scenario {
    let mut s = Scenario {
        duration_s: 200.0,
        steady_state_start_s: 60.0,
        ..Default::default()
    };
    s.faults.kind = kind;
    s.faults.start_s = 80.0;
    s.faults.duration_s = duration_s;
    s
}

fn summary(s: &Scenario) -> (RunSummary, FaultSummary) {
    let r = run(s).unwrap().summary(s);
    let f = r
        .faults
        .clone()
        .expect("a faulted run has a faults section");
    (r, f)
}

/// Held by every sensor fault: no estimate trusted while more than 30 m off (so none
/// outside the thermal), a lock again within `relock_s` of the window's end, and 90 %
/// of the estimates after it under 30 m (80 % for a fresh estimator, which converges
/// first).
fn assert_recovers(f: &FaultSummary, relock_s: f64) {
    assert_eq!((f.wrong_trusted, f.wrong_locks), (0, 0), "{f:?}");
    let r = f.relock_s.expect("locks again");
    assert!(r <= relock_s, "relocked after {r} s: {f:?}");
    let min = if f.estimator_restarts > 0 { 0.8 } else { 0.9 };
    assert!(f.locked_fraction_after.unwrap() > min, "{f:?}");
}

#[test]
fn a_fault_free_run_has_no_faults_section() {
    let s = faulted(FaultKind::None, 5.0);
    assert_eq!(run(&s).unwrap().summary(&s).faults, None);
}

#[test]
fn non_finite_readings_are_injected_counted_and_refused() {
    for kind in [FaultKind::Nan, FaultKind::Inf] {
        for channel in [FaultChannel::VerticalSpeed, FaultChannel::Airspeed] {
            let mut s = faulted(kind, 10.0);
            s.faults.channel = channel;
            let (_, f) = summary(&s);
            // 10 s at 50 Hz, every reading of the channel.
            assert_eq!((f.injected, f.rejected), (500, 500), "{kind} {channel:?}");
            assert_recovers(&f, 10.0);
        }
    }
}

#[test]
fn a_stuck_noisy_vario_is_refused_and_never_trusted() {
    let mut s = faulted(FaultKind::Stuck, 30.0);
    s.sensors.preset = SensorPreset::Realistic;
    let (_, f) = summary(&s);
    // 30 s of readings (less 1 % dropped); all but the first 24 refused as stuck,
    // less those whose air data was dropped (no pair to judge).
    assert!((1450..=1500).contains(&f.injected), "{f:?}");
    assert!(f.implausible + 24 + 30 >= f.injected, "{f:?}");
    assert_recovers(&f, 60.0);
}

#[test]
fn spikes_are_refused_as_implausible() {
    let mut s = faulted(FaultKind::Spike, 20.0);
    s.faults.probability = 0.3;
    let (_, f) = summary(&s);
    assert!((250..=350).contains(&f.injected), "{f:?}");
    // Every spike is refused (and some of their neighbours, by dead reckoning).
    assert!(f.implausible >= f.injected, "{f:?}");
    assert_recovers(&f, 10.0);
}

#[test]
fn clock_jumps_back_and_ahead_are_refused() {
    for jump in [-1.0, 2.0, -0.1] {
        let mut s = faulted(FaultKind::ClockJump, 10.0);
        s.faults.clock_jump_s = jump;
        let (_, f) = summary(&s);
        assert_eq!(f.injected, 1000, "{jump}");
        // A jump back or ahead by more than the staleness limit: every pair of the
        // window; 0.1 s back: the 5 pairs stamped at or before the last one used.
        let want = if jump == -0.1 { 5 } else { 500 };
        assert_eq!((f.clock_refusals, f.rejected), (want, want), "{jump}");
        assert_recovers(&f, 10.0);
    }
}

#[test]
fn a_dropout_burst_longer_than_the_reset_gap_restarts_the_estimator() {
    let (_, short) = summary(&faulted(FaultKind::Dropout, 10.0));
    assert_eq!((short.injected, short.estimator_restarts), (1000, 0));
    assert_recovers(&short, 10.0);
    // 300 s, so that the 80 % after the restart measures the fresh estimator's steady
    // state, not its convergence (which `relock_s` bounds): a 200 s run leaves it 80 s.
    let mut s = faulted(FaultKind::Dropout, 40.0);
    s.duration_s = 300.0;
    let (_, long) = summary(&s);
    assert_eq!((long.injected, long.estimator_restarts), (4000, 1));
    assert_recovers(&long, 60.0);
}

#[test]
fn a_restarted_estimator_reconverges() {
    let s = faulted(FaultKind::Restart, 5.0);
    let rec = run(&s).unwrap();
    // Down for 5 s: no estimate in [80 s, 85 s).
    let down = rec
        .estimates
        .iter()
        .filter(|e| (80.0..85.0).contains(&e.header.sim_time_s()))
        .count();
    assert_eq!(down, 0);
    // A new core numbers its estimates from 0, as a restarted process does: one
    // step back, at the first estimate after the window.
    let seqs: Vec<u64> = rec.estimates.iter().map(|e| e.header.seq).collect();
    let backs: Vec<usize> = (1..seqs.len())
        .filter(|&i| seqs[i] <= seqs[i - 1])
        .collect();
    assert_eq!(backs.len(), 1, "{seqs:?}");
    let i = backs[0];
    assert_eq!(seqs[i], 0);
    assert!(rec.estimates[i].header.sim_time_s() >= 85.0);
    assert!(rec.estimates[i - 1].header.sim_time_s() < 80.0);
    assert!(seqs[..i].windows(2).all(|w| w[1] == w[0] + 1));
    assert!(seqs[i..].windows(2).all(|w| w[1] == w[0] + 1));
    let f = rec.summary(&s).faults.unwrap();
    assert_eq!((f.injected, f.estimator_restarts), (1, 1));
    // A fresh filter in mid-flight is not the paper's start over the thermal: this
    // seed's settles on a fit 30–47 m off for a while (11 trusted estimates), inside
    // the thermal (r2 ≈ 90 m), and locks again after 103 s.
    assert_eq!(f.wrong_locks, 0, "{f:?}");
    assert!(f.wrong_trusted <= 15, "{f:?}");
    assert!(f.relock_s.is_some_and(|r| r < 110.0), "{f:?}");
}

#[test]
fn faulted_runs_are_deterministic() {
    let mut s = faulted(FaultKind::Spike, 20.0);
    s.faults.probability = 0.5;
    s.sensors.preset = SensorPreset::Realistic;
    let a = run(&s).unwrap().summary(&s);
    let b = run(&s).unwrap().summary(&s);
    assert_eq!(a.faults, b.faults);
    assert_eq!(a.loc_err_m, b.loc_err_m);
}
