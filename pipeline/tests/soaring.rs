//! The soaring state machine in the loop: a thermal on the first search leg is
//! detected, identified, centred and climbed by every estimator and by the oracle;
//! the run is a function of its seed; the embedded `soaring` scenario flies.

use updraft_interfaces::{
    EstimatorKind, GuidanceMode, GuidanceTarget, Scenario, SearchPattern, embedded, soar_reason,
    soar_state,
};
use updraft_pipeline::run;

/// The default thermal (origin, drifting with the default wind) 150 m ahead of the
/// start, the expanding square's first leg through it; realistic sensors.
fn thermal_ahead(kind: EstimatorKind, duration_s: f64) -> Scenario {
    let mut s = Scenario {
        duration_s,
        steady_state_start_s: 0.0,
        ..Scenario::default()
    };
    s.sensors.preset = updraft_interfaces::SensorPreset::Realistic;
    s.filter.kind = kind;
    s.filter.k2_w = 5.0;
    s.guidance.mode = GuidanceMode::Soar;
    s.guidance.target = GuidanceTarget::Estimate;
    s.guidance.trust_enter = 0.2;
    s.guidance.trust_exit = 0.05;
    s.guidance.soar.pattern = SearchPattern::ExpandingSquare;
    s
}

#[test]
fn every_estimator_and_the_oracle_find_centre_and_climb_a_thermal_ahead() {
    for (kind, target) in [
        (EstimatorKind::Rapf, GuidanceTarget::Estimate),
        (EstimatorKind::Ekf, GuidanceTarget::Estimate),
        (EstimatorKind::Ardusoar, GuidanceTarget::Estimate),
        (EstimatorKind::Centroid, GuidanceTarget::Estimate),
        (EstimatorKind::Rapf, GuidanceTarget::Truth),
    ] {
        let mut s = thermal_ahead(kind, 300.0);
        s.guidance.target = target;
        let rec = run(&s).unwrap();
        let states: Vec<u32> = rec.commands.iter().map(|c| c.state).collect();
        let first = |st: u32| states.iter().position(|x| *x == st);
        let trig = first(soar_state::IDENTIFY).or(first(soar_state::CENTRE));
        let centre = first(soar_state::CENTRE);
        let label = format!("{kind} {target:?}");
        assert!(
            trig.is_some() && centre.is_some(),
            "{label}: {:?}",
            rec.summary(&s).soaring
        );
        // The trigger fires on the first pass, within 30 s of the start.
        assert!(
            trig.unwrap() < 30 * 50,
            "{label}: trigger at tick {}",
            trig.unwrap()
        );
        let trigger_cmd = rec
            .commands
            .iter()
            .find(|c| c.reason == soar_reason::LIFT_TRIGGER || c.state == soar_state::CENTRE)
            .unwrap();
        assert!(trigger_cmd.state_since_ns > 0, "{label}");
        let sum = rec.summary(&s);
        let soar = sum.soaring.expect("soar mode has soaring figures");
        assert!(soar.climbed, "{label}: {soar:?}");
        assert!(soar.centring_gain_m > 100.0, "{label}: {soar:?}");
        assert!(soar.centring_climb_mps.unwrap() > 0.5, "{label}: {soar:?}");
        assert_eq!(soar.estimator_silent_s, 0.0, "{label}");
    }
}

#[test]
fn a_soaring_run_is_a_function_of_its_seed_and_the_embedded_scenario_flies() {
    let mut s = embedded("soaring").unwrap().scenario().unwrap();
    s.duration_s = 300.0;
    s.seed = 3;
    let a = run(&s).unwrap();
    let b = run(&s).unwrap();
    // Everything but the estimates' wall-clock update time.
    assert_eq!(a.truths, b.truths);
    assert_eq!(a.commands, b.commands);
    assert!(
        a.commands
            .iter()
            .all(|c| c.state != soar_state::NONE || c.header.tick < 2)
    );
    let sum = a.summary(&s);
    let soar = sum.soaring.unwrap();
    assert_eq!(soar.transitions.get("start"), Some(&1));
    // The search stays inside the region less its margin.
    let half = 2000.0;
    assert!(
        a.truths
            .iter()
            .all(|t| t.position_ned_m[0].abs() < half && t.position_ned_m[1].abs() < half)
    );
    s.seed = 4;
    assert_ne!(run(&s).unwrap().commands, a.commands);
}
