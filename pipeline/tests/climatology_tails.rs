//! RAPF on thermals from both tails of the climatology (ideal sensors, the paper's grid
//! round the true centre, the default filter), several fixed seeds each: a weak, low
//! thermal and a strong, high one, both within 1.7 σ of the filter's Gamma priors.

use updraft_interfaces::{FilterConfig, Scenario, ThermalConfig};
use updraft_pipeline::run;

/// The default scenario for 600 s with one thermal of `zi_m`, `wstar_mps`, flown at
/// `height_m`, and the filter's lift proposal at `lift_proposal`.
fn tail(zi_m: f64, wstar_mps: f64, height_m: f64, lift_proposal: f64, seed: u64) -> Scenario {
    let mut s = Scenario {
        seed,
        ..Default::default()
    };
    s.aircraft.start_altitude_m = height_m;
    s.aircraft.hold_altitude_m = height_m;
    s.thermal_field.thermals = vec![ThermalConfig {
        zi_m,
        wstar_mps,
        ..ThermalConfig::default()
    }];
    s.filter.lift_proposal = lift_proposal;
    s
}

/// (locked runs, mean of the runs' mean localisation errors in m) over `seeds`.
fn locks(zi_m: f64, wstar_mps: f64, height_m: f64, lift_proposal: f64) -> (usize, f64) {
    let seeds = 1..=4;
    let n = seeds.clone().count() as f64;
    let (mut locked, mut err) = (0, 0.0);
    for seed in seeds {
        let s = tail(zi_m, wstar_mps, height_m, lift_proposal, seed);
        let sum = run(&s).unwrap().summary(&s);
        locked += usize::from(sum.locked == Some(true));
        err += sum.loc_err_m.mean.expect("estimates in the window") / n;
        eprintln!(
            "zi {zi_m} w* {wstar_mps} at {height_m} m, lift proposal {lift_proposal}, seed \
             {seed}: locked {:?}, error {:.1} m",
            sum.locked,
            sum.loc_err_m.mean.unwrap_or(f64::NAN)
        );
    }
    (locked, err)
}

#[test]
fn rapf_locks_on_a_weak_low_thermal_with_its_lift_proposal() {
    // zi 900 m, w* 1.5 m/s at 200 m. Measured over 20 seeds (`updraft campaign`): lock
    // 100 %, 3.1 m with the default lift proposal, 10 %, 17.0 m without; here 3.4 m
    // with, 21.8 m without.
    let (locked, err) = locks(900.0, 1.5, 200.0, default_lift_proposal());
    assert!(
        locked == 4 && err < 8.0,
        "default: {locked} of 4 locked, {err:.1} m"
    );
    let (locked0, err0) = locks(900.0, 1.5, 200.0, 0.0);
    assert!(
        locked0 < locked && err0 > err,
        "without the lift proposal: {locked0} of 4 locked, {err0:.1} m"
    );
}

#[test]
fn rapf_stays_inside_a_strong_high_thermal_and_locks_in_some_flights() {
    // zi 2 200 m, w* 3.5 m/s at 600 m (r2 ≈ 135 m, the 100 m grid inside the core):
    // measured over 20 seeds, 65 % lock at 16.2 ± 11.0 m (the centroid 90 %, 14.6 m);
    // here 2 of 4, 16.3 m. The flat core pins the centre loosely: the filter stays well
    // inside the thermal and locks in some flights.
    let (locked, err) = locks(2200.0, 3.5, 600.0, default_lift_proposal());
    assert!(
        locked >= 2 && err < 22.0,
        "{locked} of 4 locked, {err:.1} m"
    );
}

/// The filter's default lift proposal.
fn default_lift_proposal() -> f64 {
    FilterConfig::default().lift_proposal
}
