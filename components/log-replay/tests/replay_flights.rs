//! The replay on real flights: what the estimators are given, the reference found, the
//! log written.

use updraft_flight_recorder::FlightLog;
use updraft_interfaces::{EstimatorKind, Scenario, physics::G_MPS2};
use updraft_log_replay::circling::circling_phases;
use updraft_log_replay::igc::{Flight, Limits, parse, read_file};
use updraft_log_replay::polar::GliderPolar;
use updraft_log_replay::replay::{Replay, ReplayConfig};
use updraft_log_replay::run::{GeoReference, Restart, energies, run_estimator, write_log};
use updraft_log_replay::score::score_flight;
use updraft_log_replay::track_of;

fn flight(name: &str) -> Flight {
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../tests/data/igc")
        .join(name);
    read_file(&p, &Limits::default()).unwrap()
}

fn replay(f: &Flight) -> Replay {
    let cfg = ReplayConfig::new(GliderPolar::by_name("ls8-15m").unwrap().polar(), 2.5);
    Replay::new(f, &cfg).unwrap()
}

#[test]
fn the_energy_estimator_yields_m_g_netto_for_every_fix() {
    let r = replay(&flight("olsztyn.igc"));
    assert!(r.used_tas && r.used_vario);
    let s = Scenario::default();
    let (e, index, rejected) = energies(&r, &s);
    // Every tick in flight gives a measurement (airspeed > 1 m/s once airborne).
    assert!(rejected <= 3, "{rejected} rejected");
    assert!(e.len() + 3 >= r.ticks.len());
    for (t, i) in r.ticks.iter().zip(&index) {
        if let Some(i) = i {
            let want = 2.5 * G_MPS2 * t.netto_mps;
            assert!((e[*i].energy_rate_w - want).abs() < 1e-9 * want.abs().max(1.0));
            assert!((e[*i].netto_mps - t.netto_mps).abs() < 1e-9);
        }
    }
    // The flight: 2469 fixes, 49 on the ground, 9 with the engine (ENL ≥ 500).
    assert_eq!(r.counts.fixes, 2469);
    assert_eq!(r.counts.on_ground, 49);
    assert_eq!(r.counts.engine_running, 9);
}

#[test]
fn the_circling_reference_of_a_real_flight() {
    let r = replay(&flight("olsztyn.igc"));
    let navs: Vec<_> = r.ticks.iter().map(|t| t.nav).collect();
    let phases = circling_phases(&track_of(&navs));
    // 28 phases of ≥ 2 turns (23 of ≥ 3) in this 4.9 h cross-country flight.
    assert_eq!(phases.len(), 28);
    assert_eq!(phases.iter().filter(|p| p.turns.len() >= 3).count(), 23);
    for p in &phases {
        assert!(p.turns.len() >= 2);
        for t in &p.turns {
            assert!((15.0..60.0).contains(&(t.end_s - t.start_s)), "{t:?}");
        }
        // Drifting with the wind (< 12 m/s) and mostly climbing.
        assert!(p.drift_ne_mps[0].hypot(p.drift_ne_mps[1]) < 12.0);
    }
    let climbing = phases.iter().filter(|p| p.climb_mps > 0.0).count();
    assert!(climbing >= 26, "{climbing}");
}

#[test]
fn without_tas_the_circling_wind_gives_the_airspeed() {
    let f = flight("new_zealand.igc");
    let with = replay(&f);
    let mut cfg = ReplayConfig::new(GliderPolar::by_name("ls8-15m").unwrap().polar(), 2.5);
    cfg.use_tas = false;
    let without = Replay::new(&f, &cfg).unwrap();
    assert!(!without.used_tas);
    let mut d: Vec<f64> = with
        .ticks
        .iter()
        .zip(&without.ticks)
        .map(|(a, b)| (a.air.airspeed_mps - b.air.airspeed_mps).abs())
        .collect();
    d.sort_by(f64::total_cmp);
    let median = d[d.len() / 2];
    assert!(median < 3.0, "median |TAS − |v − wind|| = {median} m/s");
}

#[test]
fn gaps_restart_the_differences_and_keep_the_time() {
    let mut text = String::from("HFDTE020911\n");
    let mut t = 36_000;
    for i in 0..200 {
        if i == 100 {
            t += 120; // a two-minute gap
        }
        let lat_min = 10.0 + 0.05 * i as f64; // 92.6 m north per 4 s fix: 23 m/s
        text.push_str(
            &format!(
                "B{:02}{:02}{:02}53{:06.3}N02025184EA0050000500\n",
                t / 3600,
                (t / 60) % 60,
                t % 60,
                lat_min
            )
            .replace('.', ""),
        );
        t += 4;
    }
    let f = parse(text.as_bytes(), &Limits::default()).unwrap();
    assert_eq!(f.fixes.len(), 200);
    let r = replay(&f);
    assert_eq!(r.counts.gaps, 1);
    assert_eq!(r.counts.first, 1);
    assert_eq!(r.ticks.len(), 198);
    // Sim time follows the fixes' own times across the gap.
    // Fix 99 at 396 s, fix 100 after the gap at 520 s (no tick), fix 101 at 524 s.
    let k = r
        .ticks
        .iter()
        .position(|t| t.utc_s > 36_000.0 + 400.0)
        .unwrap();
    assert_eq!(r.ticks[k].utc_s, 36_524.0);
    let dt = r.ticks[k].nav.header.sim_time_s() - r.ticks[k - 1].nav.header.sim_time_s();
    assert!((dt - 128.0).abs() < 1e-9, "{dt}");
    // The chord after the gap is 4 s: 23.15 m/s north.
    assert!((r.ticks[k].nav.velocity_ned_mps[0] - 23.15).abs() < 0.05);
    for w in r.ticks.windows(2) {
        assert!(w[1].nav.header.sim_time_ns > w[0].nav.header.sim_time_ns);
        assert_eq!(w[1].nav.header.tick, w[0].nav.header.tick + 1);
    }
}

#[test]
fn the_replay_is_deterministic_and_its_log_carries_the_georeference() {
    let f = flight("olsztyn.igc");
    let r = replay(&f);
    let mut s = Scenario::default();
    s.filter.kind = EstimatorKind::Rapf;
    s.filter.particles = 200;
    let strip = |mut v: Vec<updraft_interfaces::ThermalEstimate>| {
        v.iter_mut().for_each(|e| e.update_time_us = 0.0);
        v
    };
    let a = run_estimator(&r, &s, Restart::Auto);
    let b = run_estimator(&r, &s, Restart::Auto);
    assert!(!a.estimates.is_empty());
    assert_eq!(strip(a.estimates.clone()), strip(b.estimates.clone()));
    let geo = GeoReference::of(&r, f.date, "olsztyn.igc", "ls8-15m");
    let bytes = write_log(std::io::Cursor::new(Vec::new()), &s, "test", &geo, &r, &a)
        .unwrap()
        .into_inner();
    let log = FlightLog::from_bytes(&bytes).unwrap();
    assert!(log.is_complete());
    assert_eq!(GeoReference::from_log(&log).unwrap().unwrap(), geo);
    assert_eq!(log.losses().unwrap().total().lost, 0);
    let (lat, lon) = geo.frame().to_geodetic([0.0, 0.0]);
    assert!((lat - 53.7716).abs() < 1e-3 && (lon - 20.4193).abs() < 1e-3);
    // The EKF restarted at each circling start: its sequence numbers still run on.
    s.filter.kind = EstimatorKind::Ekf;
    let e = run_estimator(&r, &s, Restart::Auto);
    for (i, x) in e.estimates.iter().enumerate() {
        assert_eq!(x.header.seq, i as u64);
    }
    let navs: Vec<_> = r.ticks.iter().map(|t| t.nav).collect();
    let score = score_flight(
        &circling_phases(&track_of(&navs)),
        &e.estimates,
        r.utc_start_s,
    );
    assert_eq!(score.phases.len(), 28);
    assert!(score.estimate.count > 100);
}

#[test]
fn the_vario_lag_takes_each_netto_from_the_reading_that_much_later() {
    // new_zealand logs a fix every 1-3 s: with a lag of 2 s each tick's netto is the
    // unshifted netto interpolated 2 s later, and the energy estimator still yields
    // m g times it; positions and times are unchanged.
    let f = flight("new_zealand.igc");
    let mut cfg = ReplayConfig::new(GliderPolar::by_name("ls8-15m").unwrap().polar(), 2.5);
    cfg.vario_lag_s = 0.0;
    let r0 = Replay::new(&f, &cfg).unwrap();
    cfg.vario_lag_s = 2.0;
    let r = Replay::new(&f, &cfg).unwrap();
    assert_eq!(r.ticks.len(), r0.ticks.len());
    let mut checked = 0;
    for (k, (a, b)) in r.ticks.iter().zip(&r0.ticks).enumerate() {
        assert_eq!(a.nav, b.nav);
        let Some(j) = r0.ticks[k..].windows(2).position(|w| {
            w[0].utc_s <= a.utc_s + 2.0
                && a.utc_s + 2.0 < w[1].utc_s
                && w[1].utc_s - a.utc_s <= 10.0
        }) else {
            continue;
        };
        let (t0, t1) = (&r0.ticks[k + j], &r0.ticks[k + j + 1]);
        let f = (a.utc_s + 2.0 - t0.utc_s) / (t1.utc_s - t0.utc_s);
        let want = t0.netto_mps + f * (t1.netto_mps - t0.netto_mps);
        assert!((a.netto_mps - want).abs() < 1e-9, "tick {k}");
        assert!((a.te_climb_mps + a.sink_mps - a.netto_mps).abs() < 1e-9);
        checked += 1;
    }
    assert!(checked > 5000, "{checked}");
    let (e, index, _) = energies(&r, &Scenario::default());
    for (t, i) in r.ticks.iter().zip(&index) {
        if let Some(i) = i {
            let want = 2.5 * G_MPS2 * t.netto_mps;
            assert!((e[*i].energy_rate_w - want).abs() < 1e-6 * want.abs().max(1.0));
        }
    }
}
