//! Running a campaign: a [`CampaignConfig`] is checked and expanded into a [`Plan`]
//! (every swept scenario built and validated, every estimator with its particle count,
//! the runs of the shard), then [`run`] flies the plan's flights over worker threads.
//!
//! Run `i` flies with seed `derive_seed(campaign seed, i)` whatever the shard or the
//! thread count, and the rows come out in the same order (by value, then run, then
//! estimator), so the results do not depend on either.

use crate::io::{CampaignInfo, RunRow};
use crate::spec::{By, Estimator, EstimatorKind, MAX_PARTICLES, Shard, Vary};
use crate::{Campaign, Error};
use std::collections::BTreeMap;
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};
use updraft_interfaces::{
    Component, EnergyRate, GuidanceMode, NavState, Scenario, ThermalEstimate, Tick, stats, streams,
};
use updraft_models::draw::resolve_draw;
use updraft_pipeline::{RunRecord, RunSummary};

/// Monte Carlo runs per cell unless told otherwise.
pub const DEFAULT_RUNS: usize = 50;

/// Particle counts of each particle filter unless told otherwise.
pub const DEFAULT_PARTICLES: [u32; 2] = [600, 2000];

/// The estimators of a campaign unless told otherwise: the paper's four particle
/// filters and the two published baselines.
pub const DEFAULT_ESTIMATORS: [EstimatorKind; 6] = [
    EstimatorKind::Pf,
    EstimatorKind::Apf,
    EstimatorKind::Rpf,
    EstimatorKind::Rapf,
    EstimatorKind::Ekf,
    EstimatorKind::Centroid,
];

/// What to run.
#[derive(Debug, Clone, PartialEq)]
pub struct CampaignConfig {
    /// The scenario every run flies (duration, thermals, filter settings); required.
    pub scenario: Scenario,
    /// Estimators to compare, in table order; default [`DEFAULT_ESTIMATORS`].
    pub estimators: Vec<EstimatorKind>,
    /// Particle counts of each particle filter, 1..=[`MAX_PARTICLES`]; default [`DEFAULT_PARTICLES`].
    pub particles: Vec<u32>,
    /// Monte Carlo runs per cell, ≥ 1; default [`DEFAULT_RUNS`].
    pub runs: usize,
    /// Campaign seed: run `i` flies with `derive_seed(seed, i)`; default: the scenario's.
    pub seed: u64,
    /// Sensitivity sweep over one scenario key; default none.
    pub vary: Option<Vary>,
    /// Only this shard's runs; default none (all runs).
    pub shard: Option<Shard>,
    /// Worker threads (0 counts as 1); default: the available cores.
    pub threads: usize,
    /// The drawn value table.md is also split by (the scenario must draw its
    /// thermals); default none.
    pub by: Option<By>,
}

impl CampaignConfig {
    /// The default campaign of `scenario`.
    pub fn new(scenario: Scenario) -> Self {
        Self {
            seed: scenario.seed,
            scenario,
            estimators: DEFAULT_ESTIMATORS.to_vec(),
            particles: DEFAULT_PARTICLES.to_vec(),
            runs: DEFAULT_RUNS,
            vary: None,
            shard: None,
            threads: std::thread::available_parallelism().map_or(1, |n| n.get()),
            by: None,
        }
    }
}

/// A checked campaign: its settings, the scenario of each swept value and the runs
/// to fly.
#[derive(Debug, Clone)]
pub struct Plan {
    info: CampaignInfo,
    /// One scenario per swept value (one without a sweep), with its value ("" without).
    scenarios: Vec<(String, Scenario)>,
    runs: Vec<usize>,
    threads: usize,
}

impl Plan {
    /// Checks `config` and builds every swept scenario; an error names the bad setting.
    pub fn new(config: &CampaignConfig) -> Result<Self, Error> {
        if config.runs == 0 {
            return Err(Error::Config("runs must be at least 1".into()));
        }
        let base = &config.scenario;
        let scenarios: Vec<(String, Scenario)> = match &config.vary {
            Some(vary) => vary
                .values()
                .iter()
                .map(|v| {
                    // A swept duration moves a steady-state start it would pass, as
                    // `--duration` does.
                    let swept = if vary.key() == "duration_s" {
                        v.parse::<f64>()
                            .map_err(|e| format!("not a number: {e}"))
                            .and_then(|d| {
                                base.with_duration(d)
                                    .map(|(s, _)| s)
                                    .map_err(|e| e.to_string())
                            })
                    } else {
                        base.with_override(vary.key(), v).map_err(|e| e.to_string())
                    };
                    swept
                        .map(|s| (v.clone(), s))
                        .map_err(|e| Error::Config(format!("sweep {}={v}: {e}", vary.key())))
                })
                .collect::<Result<_, _>>()?,
            None => vec![(String::new(), base.clone())],
        };
        let estimators = expand_estimators(config, base)?;
        if let Some(by) = &config.by
            && scenarios
                .iter()
                .any(|(_, s)| s.thermal_field.draw.is_none())
        {
            return Err(Error::Config(format!(
                "--by {by}: the scenario {:?} draws nothing to split by (it has no [thermal_field.draw]; try --scenario climatology)",
                base.name
            )));
        }
        let info = CampaignInfo {
            scenario: base.name.clone(),
            seed: config.seed,
            runs: config.runs,
            duration_s: base.duration_s,
            vary_key: config.vary.as_ref().map(|v| v.key().to_string()),
            vary_values: config
                .vary
                .as_ref()
                .map_or_else(Vec::new, |v| v.values().to_vec()),
            estimators,
            lock_trust: base.filter.lock_trust,
            shard: config.shard,
            version: env!("CARGO_PKG_VERSION").to_string(),
            by: config.by.clone(),
        };
        let runs: Vec<usize> = (0..config.runs)
            .filter(|&i| config.shard.is_none_or(|s| s.contains(i)))
            .collect();
        if runs.is_empty()
            && let Some(s) = config.shard
        {
            return Err(Error::Config(format!(
                "shard {s} of a campaign of {} run(s) holds no run (use at most {} shards)",
                config.runs, config.runs
            )));
        }
        Ok(Self {
            info,
            scenarios,
            runs,
            threads: config.threads.max(1),
        })
    }

    /// The settings written to campaign.json.
    pub fn info(&self) -> &CampaignInfo {
        &self.info
    }

    /// Flights to simulate: runs of the shard × swept values.
    pub fn flights(&self) -> usize {
        self.runs.len() * self.scenarios.len()
    }
}

/// Every estimator of the campaign in table order: each particle filter once per
/// particle count (once with the scenario's count when the sweep sets it), each
/// baseline once; repeated neighbours dropped.
fn expand_estimators(config: &CampaignConfig, base: &Scenario) -> Result<Vec<Estimator>, Error> {
    let sweeps_particles = config.vary.as_ref().is_some_and(Vary::sets_particles);
    let mut out = Vec::new();
    for &kind in &config.estimators {
        if !kind.is_particle_filter() || sweeps_particles {
            // The swept key sets the count of a particle filter, flight by flight.
            out.push(Estimator::new(kind, base.filter.particles));
            continue;
        }
        if config.particles.is_empty() {
            return Err(Error::Config(format!(
                "{kind} is a particle filter: it needs at least one particle count"
            )));
        }
        for &n in &config.particles {
            if n == 0 || n > MAX_PARTICLES {
                return Err(Error::Config(format!(
                    "particles: each count must be in [1, {MAX_PARTICLES}], got {n}"
                )));
            }
            out.push(Estimator::new(kind, n));
        }
    }
    if out.is_empty() {
        return Err(Error::Config("no estimator to compare".into()));
    }
    out.dedup();
    Ok(out)
}

/// The rows of one flight, or why it could not be flown.
type FlightRows = Result<Vec<RunRow>, Error>;

/// Flies every flight of `plan` over its worker threads, calling `progress` after each
/// one (from the worker that flew it). The rows are in the campaign's order.
pub fn run(plan: &Plan, progress: &(dyn Fn() + Sync)) -> Result<Campaign, Error> {
    let flights: Vec<(usize, usize)> = (0..plan.scenarios.len())
        .flat_map(|v| plan.runs.iter().map(move |&r| (v, r)))
        .collect();
    let sweeps_particles = plan.info.sweeps_particles();
    let next = AtomicUsize::new(0);
    let results: Mutex<Vec<Option<FlightRows>>> = Mutex::new(vec![None; flights.len()]);
    std::thread::scope(|scope| {
        for _ in 0..plan.threads.min(flights.len()) {
            scope.spawn(|| {
                loop {
                    let j = next.fetch_add(1, Ordering::Relaxed);
                    let Some(&(v, r)) = flights.get(j) else { break };
                    let (value, scenario) = &plan.scenarios[v];
                    let out = fly(
                        scenario,
                        r,
                        plan.info.seed,
                        value,
                        &plan.info.estimators,
                        sweeps_particles,
                    );
                    results
                        .lock()
                        .expect("no worker panics while holding the lock")[j] = Some(out);
                    progress();
                }
            });
        }
    });
    let mut rows = Vec::new();
    for r in results.into_inner().expect("the workers are done") {
        rows.extend(r.expect("every flight was flown")?);
    }
    Ok(Campaign {
        info: plan.info.clone(),
        rows,
    })
}

/// Flies run `run` of `scenario` once and scores every estimator on it.
fn fly(
    scenario: &Scenario,
    run: usize,
    campaign_seed: u64,
    vary_value: &str,
    estimators: &[Estimator],
    sweeps_particles: bool,
) -> FlightRows {
    let mut sc = scenario.clone();
    sc.seed = streams::derive_seed(campaign_seed, run as u64);
    // Each run draws its own thermal from its seed (nothing changes without a draw).
    let sc = resolve_draw(&sc);
    if sc.guidance.mode == GuidanceMode::Soar {
        return fly_closed_loops(&sc, run, vary_value, estimators, sweeps_particles);
    }
    let record = updraft_pipeline::run(&sc).map_err(|e| Error::Flight {
        run,
        message: e.to_string(),
    })?;
    let end_reason = record.end.map(|e| e.name().to_string()).unwrap_or_default();
    let nav_by_tick: BTreeMap<u64, &NavState> =
        record.navs.iter().map(|n| (n.header.tick, n)).collect();
    let own = Estimator::new(sc.filter.kind, sc.filter.particles);
    let mut rows = Vec::with_capacity(estimators.len());
    for spec in estimators.iter().map(|&e| swept(e, sweeps_particles, &sc)) {
        // The pipeline already ran the scenario's own filter on this stream, with the
        // same seed: its estimates are the replay's (tested), so reuse them.
        let replayed;
        let estimates: &[ThermalEstimate] = if spec == own {
            &record.estimates
        } else {
            replayed = replay(spec, &sc, &record, &nav_by_tick);
            &replayed
        };
        let s = updraft_pipeline::summarize(
            &sc,
            &record.truths,
            estimates,
            &record.energies,
            &record.navs,
        );
        rows.push(
            row_from_summary(&s, spec, run, sc.seed, vary_value, &end_reason, estimates)
                .with_drawn(s.drawn.as_ref())
                .with_faults(&s, record.fault_counts),
        );
    }
    Ok(rows)
}

/// The soaring loop: guidance flies on the estimate, so each estimator flies its own
/// flight (same seed, same thermals, same start): one closed loop per estimator.
fn fly_closed_loops(
    sc: &Scenario,
    run: usize,
    vary_value: &str,
    estimators: &[Estimator],
    sweeps_particles: bool,
) -> FlightRows {
    let mut rows = Vec::with_capacity(estimators.len());
    for spec in estimators.iter().map(|&e| swept(e, sweeps_particles, sc)) {
        let mut own = sc.clone();
        own.filter.kind = spec.kind();
        if let Some(n) = spec.particles() {
            own.filter.particles = n;
        }
        let record = updraft_pipeline::run(&own).map_err(|e| Error::Flight {
            run,
            message: e.to_string(),
        })?;
        let end_reason = record.end.map(|e| e.name().to_string()).unwrap_or_default();
        let s = record.summary(&own);
        rows.push(
            row_from_summary(
                &s,
                spec,
                run,
                sc.seed,
                vary_value,
                &end_reason,
                &record.estimates,
            )
            .with_drawn(s.drawn.as_ref())
            .with_soar(&s)
            .with_faults(&s, record.fault_counts),
        );
    }
    Ok(rows)
}

/// Feeds the flight's measurements to a new estimator core exactly as the pipeline
/// feeds its own: at every tick, that tick's `EnergyRate` (if any) with its `NavState`,
/// so the core's gap resets and a `faults.kind = "restart"` apply to it too.
fn replay(
    spec: Estimator,
    sc: &Scenario,
    record: &RunRecord,
    nav_by_tick: &BTreeMap<u64, &NavState>,
) -> Vec<ThermalEstimate> {
    let mut own = sc.clone();
    own.filter.kind = spec.kind();
    if let Some(n) = spec.particles() {
        own.filter.particles = n;
    }
    let mut est: updraft_estimators::Estimator = updraft_interfaces::component::build(&own);
    let energy_by_tick: BTreeMap<u64, &EnergyRate> =
        record.energies.iter().map(|e| (e.header.tick, e)).collect();
    let mut estimates = Vec::with_capacity(record.estimates.len() + 16);
    for t in &record.truths {
        let tick = Tick {
            index: t.header.tick,
            sim_time_ns: t.header.sim_time_ns,
        };
        let energy = energy_by_tick.get(&tick.index).copied();
        let nav = nav_by_tick.get(&tick.index).copied();
        if let Some(out) = est.step(tick, (energy, nav)) {
            estimates.push(out);
        }
    }
    estimates
}

fn row_from_summary(
    s: &RunSummary,
    spec: Estimator,
    run: usize,
    seed: u64,
    vary_value: &str,
    end_reason: &str,
    estimates: &[ThermalEstimate],
) -> RunRow {
    let update_us_median = spec.particles().and_then(|_| {
        let times: Vec<f64> = estimates.iter().map(|e| e.update_time_us).collect();
        stats::median(&times)
    });
    RunRow {
        vary_value: vary_value.to_string(),
        run,
        seed,
        estimator: spec.kind(),
        particles: spec.particles_column(),
        end_reason: end_reason.to_string(),
        duration_s: s.duration_s,
        window_estimates: s.loc_err_m.count,
        loc_err_mean_m: s.loc_err_m.mean,
        loc_err_std_m: s.loc_err_m.std,
        loc_err_p95_m: s.loc_err_m.p95,
        strength_err_mean_w: s.strength_err_w.mean,
        strength_err_std_w: s.strength_err_w.std,
        strength_err_mean_mps: s.strength_err_mps.mean,
        strength_err_std_mps: s.strength_err_mps.std,
        locked: s.locked == Some(true),
        lock_time_s: s.lock_time_s,
        high_trust_estimates: s.trust.window_high_trust,
        wrong_locks: s.trust.window_wrong_locks,
        high_trust_err_m: s.trust.high_trust_err_m,
        low_trust_err_m: s.trust.low_trust_err_m,
        all_estimates: s.estimates,
        update_us_median,
        // The drawn columns: `RunRow::with_drawn`, for a run that drew.
        ..RunRow::default()
    }
}

/// The estimator as run on a scenario of a particle-count sweep (`--vary
/// filter.particles`: the swept count), else as listed.
fn swept(spec: Estimator, sweeps_particles: bool, sc: &Scenario) -> Estimator {
    if sweeps_particles {
        spec.with_particles(sc.filter.particles)
    } else {
        spec
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::spec::FILTER_PARTICLES;

    fn short() -> Scenario {
        Scenario::default().with_duration(60.0).unwrap().0
    }

    #[test]
    fn replaying_the_scenarios_filter_reproduces_the_pipelines_estimates() {
        let sc = short();
        let record = updraft_pipeline::run(&sc).unwrap();
        let navs: BTreeMap<u64, &NavState> =
            record.navs.iter().map(|n| (n.header.tick, n)).collect();
        let spec = Estimator::new(sc.filter.kind, sc.filter.particles);
        let wall_time_free = |v: &[ThermalEstimate]| -> Vec<ThermalEstimate> {
            v.iter()
                .map(|e| ThermalEstimate {
                    update_time_us: 0.0,
                    ..*e
                })
                .collect()
        };
        let replayed = replay(spec, &sc, &record, &navs);
        assert_eq!(replayed.len(), 301);
        assert_eq!(wall_time_free(&replayed), wall_time_free(&record.estimates));
        // With an estimator crash and restart (a window of 5 s at 20 s) as well: the
        // replay's core is down, then a new one, as the pipeline's.
        let mut sc = sc;
        sc.faults.kind = updraft_interfaces::FaultKind::Restart;
        sc.faults.start_s = 20.0;
        let record = updraft_pipeline::run(&sc).unwrap();
        let navs: BTreeMap<u64, &NavState> =
            record.navs.iter().map(|n| (n.header.tick, n)).collect();
        let replayed = replay(spec, &sc, &record, &navs);
        assert_eq!(replayed.len(), 301 - 25);
        assert_eq!(wall_time_free(&replayed), wall_time_free(&record.estimates));
    }

    #[test]
    fn plans_expand_estimators_and_check_settings() {
        let mut c = CampaignConfig::new(short());
        c.estimators = vec![EstimatorKind::Rapf, EstimatorKind::Ekf];
        c.particles = vec![600, 2000];
        c.runs = 5;
        c.shard = Some(Shard::new(2, 2).unwrap());
        let plan = Plan::new(&c).unwrap();
        assert_eq!(
            plan.info().estimators,
            [
                Estimator::new(EstimatorKind::Rapf, 600),
                Estimator::new(EstimatorKind::Rapf, 2000),
                Estimator::new(EstimatorKind::Ekf, 0),
            ]
        );
        assert_eq!(plan.runs, [1, 3]);
        assert_eq!(plan.flights(), 2);

        c.vary = Some(format!("{FILTER_PARTICLES}=100,300").parse().unwrap());
        let plan = Plan::new(&c).unwrap();
        assert_eq!(plan.flights(), 4);
        assert_eq!(plan.info().estimators.len(), 2, "one rapf, its count swept");
        assert_eq!(plan.scenarios[1].1.filter.particles, 300);

        let bad = |f: &dyn Fn(&mut CampaignConfig)| {
            let mut c = CampaignConfig::new(short());
            f(&mut c);
            Plan::new(&c).unwrap_err().to_string()
        };
        assert!(bad(&|c| c.runs = 0).contains("runs"));
        assert!(bad(&|c| c.particles = vec![0]).contains("got 0"));
        assert!(bad(&|c| c.particles.clear()).contains("pf is a particle filter"));
        assert!(bad(&|c| c.estimators.clear()).contains("no estimator"));
        let e = bad(&|c| c.vary = Some("filter.nope=1".parse().unwrap()));
        assert!(e.starts_with("sweep filter.nope=1: "), "{e}");
        let e = bad(&|c| c.vary = Some("filter.particles=0".parse().unwrap()));
        assert!(e.contains("filter.particles"), "{e}");
        let mut c = CampaignConfig::new(Scenario::default());
        c.vary = Some("duration_s=10,30".parse().unwrap());
        let plan = Plan::new(&c).expect("a swept duration clamps the steady-state start");
        assert!(
            plan.scenarios
                .iter()
                .all(|(_, s)| s.steady_state_start_s < s.duration_s)
        );
        let e = bad(&|c| c.vary = Some("duration_s=-1".parse().unwrap()));
        assert!(e.contains("duration_s"), "{e}");
    }

    #[test]
    fn a_run_is_the_same_whatever_the_threads_and_shards() {
        let mut c = CampaignConfig::new(Scenario::default().with_duration(40.0).unwrap().0);
        c.estimators = vec![EstimatorKind::Rapf, EstimatorKind::Centroid];
        c.particles = vec![200];
        c.runs = 3;
        c.threads = 3;
        let count = AtomicUsize::new(0);
        let progress = || {
            count.fetch_add(1, Ordering::Relaxed);
        };
        let full = run(&Plan::new(&c).unwrap(), &progress).unwrap();
        assert_eq!(count.load(Ordering::Relaxed), 3);
        assert_eq!(full.rows.len(), 6);
        let order: Vec<(usize, EstimatorKind)> =
            full.rows.iter().map(|r| (r.run, r.estimator)).collect();
        assert_eq!(
            order[..3],
            [
                (0, EstimatorKind::Rapf),
                (0, EstimatorKind::Centroid),
                (1, EstimatorKind::Rapf)
            ]
        );
        assert!(full.rows[0].update_us_median.is_some());
        assert_eq!(full.rows[1].update_us_median, None);
        assert_eq!(full.rows[1].particles, 0);

        let shards: Vec<_> = [(1, 2), (2, 2)]
            .into_iter()
            .map(|(k, n)| {
                let mut c = c.clone();
                c.threads = 1;
                c.shard = Some(Shard::new(k, n).unwrap());
                let part = run(&Plan::new(&c).unwrap(), &|| {}).unwrap();
                (format!("{k}/{n}").into(), part)
            })
            .collect();
        let merged = crate::merge(shards).unwrap();
        let wall_time_free = |c: &Campaign| -> Vec<RunRow> {
            c.rows
                .iter()
                .map(|r| RunRow {
                    update_us_median: None,
                    ..r.clone()
                })
                .collect()
        };
        assert_eq!(merged.info, full.info);
        assert_eq!(wall_time_free(&merged), wall_time_free(&full));
    }
}
