//! What `updraft run` checks in its flight log besides the summary: whether every
//! component kept up (a truth and a command recorded per tick; in realtime,
//! enough plant ticks started on time), and what each component's Health counted
//! (rejected, late and missing inputs). A run that falls below a threshold
//! (`clock.min_delivered_fraction`, `clock.min_on_time_fraction`) fails and names
//! the component and by how much.

use std::collections::BTreeMap;

use updraft_flight_recorder::FlightLog;
use updraft_interfaces::stats::Percentiles;
use updraft_interfaces::{Health, Scenario, topics};

use updraft_runtime::ComponentId;

/// One component's recorded output against what its rate calls for.
#[derive(Debug, Clone, PartialEq)]
pub struct Delivery {
    pub component: ComponentId,
    pub topic: &'static str,
    pub recorded: u64,
    pub expected: u64,
}

impl Delivery {
    /// Recorded / expected (1 when nothing was expected).
    pub fn fraction(&self) -> f64 {
        if self.expected == 0 {
            1.0
        } else {
            self.recorded as f64 / self.expected as f64
        }
    }
}

/// The rate-bound outputs of a run of `ticks` plant ticks of the bench `processes`:
/// every tick the data source's (sim-plant's truth; else the log replay's or the
/// MAVLink bridge's navigation state) and a command. (Estimates are not counted: an
/// estimator may publish fewer than one per filter update; a slow one shows in the
/// lags and the on-time rate.)
pub fn deliveries(log: &FlightLog, ticks: u64, processes: &[ComponentId]) -> Vec<Delivery> {
    let source = [
        (ComponentId::SimPlant, topics::PLANT_TRUTH),
        (ComponentId::LogReplay, topics::NAV_STATE),
        (ComponentId::MavlinkBridge, topics::NAV_STATE),
    ]
    .into_iter()
    .find(|(c, _)| processes.contains(c));
    source
        .into_iter()
        .chain([(ComponentId::SoaringGuidance, topics::GUIDANCE_COMMAND)])
        .map(|(component, topic)| Delivery {
            component,
            topic,
            recorded: log.topic_count(topic),
            expected: ticks,
        })
        .collect()
}

/// Each component's Health at the end of the log, over all its processes: a Health
/// whose sequence number does not follow the last one is a new process (a restarted
/// estimator), which counts from 0, so the counts of the process before are added.
pub fn last_health(log: &FlightLog) -> BTreeMap<u32, Health> {
    fold_health(
        log.messages::<Health>()
            .filter_map(Result::ok)
            .map(|h| h.msg),
    )
}

/// [`last_health`] of a sequence of Health messages.
fn fold_health(messages: impl IntoIterator<Item = Health>) -> BTreeMap<u32, Health> {
    // Per component: the summed counts of its earlier processes, and its last Health.
    let mut folded: BTreeMap<u32, (Health, Health)> = BTreeMap::new();
    for h in messages {
        match folded.get_mut(&h.component) {
            None => {
                let zero = Health {
                    header: h.header,
                    component: h.component,
                    state: h.state,
                    ..Health::default()
                };
                folded.insert(h.component, (zero, h));
            }
            Some((before, last)) => {
                if h.header.seq <= last.header.seq {
                    add_counts(before, last);
                }
                *last = h;
            }
        }
    }
    folded
        .into_iter()
        .map(|(c, (mut before, last))| {
            add_counts(&mut before, &last);
            before.header = last.header;
            before.state = last.state;
            (c, before)
        })
        .collect()
}

/// Adds `h`'s counts to `sum`'s.
fn add_counts(sum: &mut Health, h: &Health) {
    sum.ticks_handled += h.ticks_handled;
    sum.rejected_inputs += h.rejected_inputs;
    sum.late_inputs += h.late_inputs;
    sum.missing_inputs += h.missing_inputs;
    sum.clock_refusals += h.clock_refusals;
    sum.implausible_inputs += h.implausible_inputs;
    sum.faults_injected += h.faults_injected;
    sum.restarts += h.restarts;
}

/// The summary's Health lines: one per component that counted a rejected, late or
/// missing input.
pub fn health_lines(health: &BTreeMap<u32, Health>) -> Vec<String> {
    health
        .values()
        .filter(|h| h.rejected_inputs + h.late_inputs + h.missing_inputs + h.faults_injected > 0)
        .map(|h| {
            let name = ComponentId::from_code(h.component).map_or("unknown", ComponentId::name);
            let mut line = format!(
                "{name}: {} ticks handled, {} inputs missing, {} late, {} rejected",
                h.ticks_handled, h.missing_inputs, h.late_inputs, h.rejected_inputs
            );
            for (n, what) in [
                (h.clock_refusals, "for their time stamp"),
                (h.implausible_inputs, "implausible"),
            ] {
                if n > 0 {
                    line.push_str(&format!(" ({n} {what})"));
                }
            }
            for (n, what) in [
                (h.faults_injected, "faults injected"),
                (h.restarts, "restarts"),
            ] {
                if n > 0 {
                    line.push_str(&format!(", {n} {what}"));
                }
            }
            line
        })
        .collect()
}

/// The run summary's fault counts from the components' last Health: what was
/// injected (every component) and what the energy estimator and the estimator refused,
/// as the in-process pipeline counts them.
pub fn fault_counts(health: &BTreeMap<u32, Health>) -> updraft_pipeline::FaultCounts {
    let mut c = updraft_pipeline::FaultCounts::default();
    for h in health.values() {
        c.injected += h.faults_injected;
        c.clock_refusals += h.clock_refusals;
        c.implausible += h.implausible_inputs;
        c.estimator_restarts += h.restarts;
        if [ComponentId::EnergyEstimator, ComponentId::ThermalEstimator]
            .iter()
            .any(|id| id.code() == h.component)
        {
            c.rejected += h.rejected_inputs;
        }
    }
    c
}

/// Median wall time from the plant's start of a tick to each component's ack of it,
/// ms (realtime; `lag_ns` indexed like `ComponentId::ALL`; components with no
/// sample left out).
pub fn median_lags(lag_ns: &[Percentiles; 6]) -> Vec<(ComponentId, f64)> {
    ComponentId::ALL
        .iter()
        .zip(lag_ns)
        .filter_map(|(c, v)| v.percentile(50.0).map(|p| (*c, p * 1e-6)))
        .collect()
}

/// The component that adds the most time to a tick over its slowest input, with its
/// own share, ms (`None` without lags).
fn slowest(lags: &[(ComponentId, f64)]) -> Option<(ComponentId, f64, f64)> {
    let lag = |c: ComponentId| lags.iter().find(|l| l.0 == c).map_or(0.0, |l| l.1);
    lags.iter()
        .filter(|(c, _)| *c != ComponentId::FlightRecorder)
        .map(|&(c, l)| {
            let inputs = c.upstream().iter().map(|u| lag(*u)).fold(0.0, f64::max);
            (c, l, l - inputs)
        })
        .max_by(|a, b| a.2.total_cmp(&b.2))
}

/// The summary's lag lines (realtime): each component's median lag behind the plant.
pub fn lag_lines(lags: &[(ComponentId, f64)]) -> Vec<String> {
    if lags.is_empty() {
        return Vec::new();
    }
    let list: Vec<String> = lags.iter().map(|(c, l)| format!("{c} {l:.2} ms")).collect();
    vec![format!("tick start to ack (p50): {}", list.join(", "))]
}

/// The failures of a run that fell behind: each delivery below
/// `clock.min_delivered_fraction`; a component whose Health counted more missing
/// inputs than that fraction allows (the component that adds the most lag, from
/// `lags`, is named as the one that fell behind); and (realtime: `on_time` = ticks on
/// time, ticks seen) an on-time rate below `clock.min_on_time_fraction`.
pub fn fell_behind(
    deliveries: &[Delivery],
    on_time: Option<(u64, u64)>,
    health: &BTreeMap<u32, Health>,
    lags: &[(ComponentId, f64)],
    scenario: &Scenario,
) -> Vec<String> {
    let min_d = scenario.clock.min_delivered_fraction;
    let mut out: Vec<String> = deliveries
        .iter()
        .filter(|d| d.fraction() < min_d)
        .map(|d| {
            format!(
                "{} fell behind: {} of {} {} messages recorded ({:.1} %, below \
                 clock.min_delivered_fraction = {min_d}; {} missing)",
                d.component,
                d.recorded,
                d.expected,
                d.topic,
                100.0 * d.fraction(),
                d.expected.saturating_sub(d.recorded)
            )
        })
        .collect();
    let tick_ms = 1e3 / scenario.clock.plant_hz;
    // The component that adds the most lag, named with either failure below.
    let culprit = match slowest(lags) {
        Some((c, total, own)) => format!(
            "{c} fell behind: it acknowledged a tick {total:.1} ms after the plant \
             started it (p50; {own:.1} ms of that its own, a tick is {tick_ms:.1} ms); "
        ),
        None => String::new(),
    };
    for h in health.values() {
        let got = h.ticks_handled.saturating_sub(h.missing_inputs);
        if h.ticks_handled == 0 || got as f64 / h.ticks_handled as f64 >= min_d {
            continue;
        }
        let name = ComponentId::from_code(h.component).map_or("unknown", ComponentId::name);
        out.push(format!(
            "{culprit}{name} had its inputs for {got} of {} ticks ({:.1} %, below \
             clock.min_delivered_fraction = {min_d}; {} missing, {} late)",
            h.ticks_handled,
            100.0 * got as f64 / h.ticks_handled as f64,
            h.missing_inputs,
            h.late_inputs
        ));
    }
    if let Some((on, seen)) = on_time
        && seen > 0
    {
        let f = on as f64 / seen as f64;
        let min = scenario.clock.min_on_time_fraction;
        if f < min {
            out.push(format!(
                "{culprit}{on} of {seen} plant ticks had every answer in time ({:.1} %, \
                 below clock.min_on_time_fraction = {min})",
                100.0 * f
            ));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn health_lines_name_components_with_counts() {
        let mut h = BTreeMap::new();
        for (c, missing) in [(ComponentId::SimPlant, 396), (ComponentId::SensorBridge, 0)] {
            h.insert(
                c.code(),
                Health {
                    component: c.code(),
                    ticks_handled: 401,
                    missing_inputs: missing,
                    late_inputs: 5,
                    ..Health::default()
                },
            );
        }
        h.get_mut(&ComponentId::SensorBridge.code())
            .unwrap()
            .late_inputs = 0;
        assert_eq!(
            health_lines(&h),
            ["sim-plant: 401 ticks handled, 396 inputs missing, 5 late, 0 rejected"]
        );
    }

    #[test]
    fn a_restarted_process_adds_its_counts_to_its_predecessors() {
        let est = ComponentId::ThermalEstimator.code();
        let plant = ComponentId::SimPlant.code();
        let health = |component, seq, ticks, rejected, crashes| Health {
            header: updraft_interfaces::Header {
                seq,
                ..Default::default()
            },
            component,
            ticks_handled: ticks,
            rejected_inputs: rejected,
            faults_injected: crashes,
            restarts: crashes,
            ..Health::default()
        };
        let folded = fold_health([
            health(est, 0, 10, 1, 0),
            health(plant, 0, 10, 0, 0),
            health(est, 1, 30, 2, 0),
            // The estimator's second process (its seq starts over), then its third.
            health(est, 0, 5, 0, 1),
            health(plant, 1, 60, 0, 0),
            health(est, 1, 20, 4, 1),
            health(est, 0, 7, 1, 1),
        ]);
        let e = folded[&est];
        assert_eq!(
            (
                e.ticks_handled,
                e.rejected_inputs,
                e.faults_injected,
                e.restarts
            ),
            (30 + 20 + 7, 2 + 4 + 1, 2, 2)
        );
        assert_eq!(e.header.seq, 0, "the last message's header");
        let p = folded[&plant];
        assert_eq!(p.ticks_handled, 60, "one process: its last counts");
    }

    #[test]
    fn a_component_below_the_threshold_is_named_with_its_shortfall() {
        let s = Scenario::default();
        let d = [
            Delivery {
                component: ComponentId::ThermalEstimator,
                topic: topics::THERMAL_ESTIMATE,
                recorded: 261,
                expected: 401,
            },
            Delivery {
                component: ComponentId::SimPlant,
                topic: topics::PLANT_TRUTH,
                recorded: 401,
                expected: 401,
            },
        ];
        let mut health = BTreeMap::new();
        health.insert(
            ComponentId::SimPlant.code(),
            Health {
                component: ComponentId::SimPlant.code(),
                ticks_handled: 400,
                missing_inputs: 396,
                ..Health::default()
            },
        );
        let lags = [
            (ComponentId::SensorBridge, 0.2),
            (ComponentId::EnergyEstimator, 0.3),
            (ComponentId::ThermalEstimator, 70.0),
            (ComponentId::SoaringGuidance, 70.4),
        ];
        let f = fell_behind(&d, Some((4, 401)), &health, &lags, &s);
        assert_eq!(f.len(), 3, "{f:?}");
        assert!(
            f[0].starts_with("thermal-estimator fell behind: 261 of 401"),
            "{f:?}"
        );
        assert!(
            f[0].contains("65.1 %") && f[0].contains("140 missing"),
            "{f:?}"
        );
        assert!(
            f[1].starts_with("thermal-estimator fell behind: it acknowledged a tick 70.0 ms")
                && f[1].contains("69.7 ms of that its own")
                && f[1].contains("sim-plant had its inputs for 4 of 400 ticks"),
            "{f:?}"
        );
        assert!(
            f[2].starts_with("thermal-estimator fell behind")
                && f[2].contains("4 of 401 plant ticks had every answer in time"),
            "{f:?}"
        );
        assert!(fell_behind(&d[1..], Some((400, 401)), &BTreeMap::new(), &lags, &s).is_empty());
    }
}
