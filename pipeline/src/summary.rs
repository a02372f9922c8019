//! The run summary: ONE implementation, computed from message slices only, used by
//! `updraft sim`, `updraft run`, `updraft log summary` (rebuilt from MCAP messages) and
//! the campaign.
//!
//! Definitions (every figure is `None`/`null` when its inputs are missing, never
//! NaN):
//! - **Localization error** of an estimate: horizontal distance between its centre
//!   (`state_mean[0..2]`) and the true centre, at the estimate's tick, of the true
//!   thermal nearest to the estimated centre (the only one with one thermal).
//! - **Steady-state window**: estimates with sim time ≥ `scenario.steady_state_start_s`.
//!   `loc_err_m`, `strength_err_*` and `locked_fraction` are over this window.
//! - **Locked run**: error < [`LOCK_RADIUS_M`] for at least [`LOCK_FRACTION`] of the
//!   window's estimates (each estimate stands for one filter period of the window).
//! - **Lock time**: the earliest estimate time `t` after which the error stays below
//!   [`LOCK_RADIUS_M`] for at least [`LOCK_FRACTION`] of the estimates in `[t, end]`,
//!   the estimate at `t` itself included and below it, with at least
//!   [`LOCK_MIN_SPAN_S`] of run left after `t`; `None` if there is no such `t`.
//! - **Strength error**: `|strength_w − m g wc_true|` (W) and `|strength_mps − wc_true|`
//!   (m/s), `wc_true` of the same true thermal at the aircraft's height.
//! - **Ėa residual**: measured `energy_rate_w` minus the truth's
//!   `expected_energy_rate_w` at the measurement's source time, over the whole run.
//! - **Trust calibration**: mean localization error of all estimates with trust ≥
//!   `filter.lock_trust` vs below it; over the window, how many estimates were trusted
//!   and how many of those were farther off than the true thermal's r2 at the
//!   aircraft's height (wrong locks: trusted, yet outside the thermal).
//! - **Faults** (`[faults]` set only, see [`FaultSummary`]): what was injected and
//!   refused, and from the fault's start on, the estimates trusted while more than
//!   [`LOCK_RADIUS_M`] off and the time to lock again after the first window.
//! - **Climb**: height and total-energy change from the first to the last truth, and
//!   the propulsion energy `Σ P Δt` spent in between.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fmt;
use updraft_interfaces::scoring::{centre_error_m, scored_thermal, truth_at};
use updraft_interfaces::stats::{self, finite};
use updraft_interfaces::{
    Drawn, EnergyRate, GuidanceCommand, GuidanceMode, NavState, PlantTruth, Scenario,
    ThermalEstimate, soar_reason, soar_state,
};
use updraft_models::G_MPS2;

/// Error radius of a lock, m.
pub const LOCK_RADIUS_M: f64 = 30.0;
/// Fraction of the time the error must stay under [`LOCK_RADIUS_M`].
pub const LOCK_FRACTION: f64 = 0.9;
/// A lock time needs at least this much run after it, s.
pub const LOCK_MIN_SPAN_S: f64 = 60.0;

/// Mean, standard deviation and 95th percentile.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Stats {
    pub mean: Option<f64>,
    pub std: Option<f64>,
    pub p95: Option<f64>,
    pub count: u64,
}

/// Mean, standard deviation and root mean square of a signed residual.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Residual {
    pub mean: Option<f64>,
    pub std: Option<f64>,
    pub rms: Option<f64>,
    pub count: u64,
}

/// Mean localization error with trust high and low.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct TrustCalibration {
    /// The threshold (`filter.lock_trust`).
    pub threshold: f64,
    pub high_trust_err_m: Option<f64>,
    pub low_trust_err_m: Option<f64>,
    /// Fraction of the estimates with trust at or above the threshold.
    pub high_trust_fraction: Option<f64>,
    /// Estimates of the steady-state window with trust at or above the threshold.
    pub window_high_trust: u64,
    /// Of those, the ones whose error exceeds the true r2: trusted, yet outside the
    /// thermal.
    pub window_wrong_locks: u64,
}

/// Height and energy gained over the run.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Climb {
    pub start_altitude_m: Option<f64>,
    pub end_altitude_m: Option<f64>,
    pub altitude_gain_m: Option<f64>,
    pub energy_gain_j: Option<f64>,
    /// Energy gain as a height, `ΔE / (m g)`, m.
    pub energy_gain_m: Option<f64>,
    /// Propulsion energy spent, `Σ P Δt`, J.
    pub propulsion_energy_j: Option<f64>,
}

/// The injected fault and its effect (present only when `faults.kind` is not `none`).
/// The counts come from the cores (in-process) or their last Health (`updraft run`);
/// the figures from the estimates.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct FaultSummary {
    /// `faults.kind`.
    pub kind: String,
    /// Faults injected: sensor messages altered or dropped, hangs, estimator restarts.
    pub injected: u64,
    /// Inputs the energy estimator and the estimator refused.
    pub rejected: u64,
    /// Of those, refused for their time stamp (stale, ahead of the tick, going back).
    pub clock_refusals: u64,
    /// Of those, refused as implausible (a jump, position against velocity).
    pub implausible: u64,
    /// Times the estimator started afresh (after a gap or an injected restart).
    pub estimator_restarts: u64,
    /// Estimates from `faults.start_s` on with trust ≥ `filter.lock_trust` and an error
    /// above [`LOCK_RADIUS_M`]: a wrong thermal held with high trust.
    pub wrong_trusted: u64,
    /// Of those, the ones farther off than the true thermal's r2 (outside it: the
    /// summary's wrong locks).
    pub wrong_locks: u64,
    /// The largest error of those trusted estimates from `faults.start_s` on, m.
    pub max_trusted_err_m: Option<f64>,
    /// From the end of the first window to the first estimate under [`LOCK_RADIUS_M`]
    /// with trust ≥ `filter.lock_trust`, s (`None`: never).
    pub relock_s: Option<f64>,
    /// Share of the estimates after the first window under [`LOCK_RADIUS_M`].
    pub locked_fraction_after: Option<f64>,
}

/// The counts of [`FaultSummary`], as the cores (or their Health) report them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct FaultCounts {
    pub injected: u64,
    pub rejected: u64,
    pub clock_refusals: u64,
    pub implausible: u64,
    pub estimator_restarts: u64,
}

impl FaultSummary {
    /// Fills in the counts.
    pub fn set_counts(&mut self, c: FaultCounts) {
        self.injected = c.injected;
        self.rejected = c.rejected;
        self.clock_refusals = c.clock_refusals;
        self.implausible = c.implausible;
        self.estimator_restarts = c.estimator_restarts;
    }
}

/// Message accounting. [`summarize`] counts the messages it was given; the callers
/// that know every topic overwrite it: `RunRecord::summary` (in-process, nothing is
/// lost), `updraft log summary` and `updraft run` (every message in the MCAP file, and
/// the recorder's loss count).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Messages {
    pub recorded: u64,
    pub lost: u64,
    /// Recorded messages that did not decode or failed the reader's plausibility
    /// checks (a log file only; absent when 0).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub undecodable: u64,
}

fn is_zero(v: &u64) -> bool {
    *v == 0
}

/// The run summary.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct RunSummary {
    pub scenario: String,
    pub seed: u64,
    /// Sim time covered by the truth messages, s.
    pub duration_s: f64,
    /// Why the run ended (filled by the caller that knows: pipeline, recorder).
    pub end_reason: Option<String>,
    pub steady_state_start_s: f64,
    pub estimates: u64,
    pub lock_time_s: Option<f64>,
    pub locked: Option<bool>,
    /// Fraction of the window's estimates with error < 30 m.
    pub locked_fraction: Option<f64>,
    pub loc_err_m: Stats,
    pub strength_err_w: Stats,
    pub strength_err_mps: Stats,
    /// Signed mean of `strength_w − m g wc_true` over the window, W.
    pub strength_bias_w: Option<f64>,
    pub energy_residual_w: Residual,
    pub trust: TrustCalibration,
    pub climb: Climb,
    pub messages: Messages,
    /// What the scenario's `[thermal_field.draw]` drew for this run
    /// (`thermal_field.drawn` of the concrete scenario); absent without a draw.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub drawn: Option<Drawn>,
    /// The soaring loop's figures (`guidance.mode = "soar"` only, see
    /// [`soaring_summary`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub soaring: Option<SoaringSummary>,
    /// The injected fault's counts and effect (`[faults]` set only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub faults: Option<FaultSummary>,
}

/// An encounter climbed at least this much while centring counts as a thermal found
/// and climbed, m.
pub const CLIMB_MIN_M: f64 = 50.0;

/// The soaring loop's figures, from the guidance commands (their state), the truth and
/// the estimates. An *encounter* is a stretch of identify and centre states (entered
/// on a lift trigger); it is *climbed* when its centring gained at least [`CLIMB_MIN_M`],
/// *locked* when some estimate of it had trust ≥ `filter.lock_trust` and an error
/// under [`LOCK_RADIUS_M`]. Errors are the summary's (the nearest existing thermal to
/// the estimated centre), over the estimates made while centring.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct SoaringSummary {
    /// Lift triggers that started an identify.
    pub encounters: u64,
    /// Encounters that reached centring.
    pub encounters_centred: u64,
    /// Encounters that reached a locked estimate.
    pub encounters_locked: u64,
    /// Encounters climbed (≥ [`CLIMB_MIN_M`] while centring).
    pub thermals_climbed: u64,
    /// Whether at least one thermal was found and climbed.
    pub climbed: bool,
    /// Sim time at which the first climbed encounter began centring, s.
    pub time_to_first_climb_s: Option<f64>,
    /// Climbed encounters per hour of flight.
    pub thermals_per_hour: Option<f64>,
    /// Localization error of the estimates made while centring, m.
    pub centring_err_m: Stats,
    /// Time spent centring, s.
    pub centring_time_s: f64,
    /// Height gained while centring, summed over the encounters, m.
    pub centring_gain_m: f64,
    /// `centring_gain_m / centring_time_s`, m/s.
    pub centring_climb_mps: Option<f64>,
    /// Fraction of the centring estimates farther from the true centre than its r2:
    /// orbiting a wrong place.
    pub wrong_lock_rate: Option<f64>,
    /// Propulsion energy spent over the run, J.
    pub motor_energy_j: Option<f64>,
    /// Time the guidance ran degraded (estimator silent), s.
    pub estimator_silent_s: f64,
    /// Transitions by reason (its name, [`soar_reason::name`]).
    pub transitions: BTreeMap<String, u64>,
}

/// The soaring figures of a run (`None` unless `guidance.mode = "soar"` and there are
/// commands). `commands` and `truths` in time order.
pub fn soaring_summary(
    scenario: &Scenario,
    truths: &[PlantTruth],
    estimates: &[ThermalEstimate],
    commands: &[GuidanceCommand],
) -> Option<SoaringSummary> {
    if scenario.guidance.mode != GuidanceMode::Soar || commands.is_empty() {
        return None;
    }
    let height = |t_ns: u64| truth_at(truths, t_ns).map(|t| -t.position_ned_m[2]);
    let dt_s = scenario.plant_dt_s();
    let mut out = SoaringSummary::default();
    // Centring stretches: (start ns, end ns, encounter index).
    let mut stretches: Vec<(u64, u64, usize)> = Vec::new();
    let mut prev: Option<&GuidanceCommand> = None;
    for c in commands {
        let t = c.header.sim_time_ns;
        if c.estimator_silent {
            out.estimator_silent_s += dt_s;
        }
        let changed =
            prev.is_none_or(|p| p.state != c.state || p.state_since_ns != c.state_since_ns);
        if changed && prev.is_some() {
            *out.transitions
                .entry(soar_reason::name(c.reason).to_string())
                .or_default() += 1;
        }
        let engaged = |st: u32| matches!(st, soar_state::IDENTIFY | soar_state::CENTRE);
        if engaged(c.state) && !prev.is_some_and(|p| engaged(p.state)) {
            out.encounters += 1;
        }
        if c.state == soar_state::CENTRE {
            out.centring_time_s += dt_s;
            match stretches.last_mut() {
                Some(s) if !changed => s.1 = t,
                _ => stretches.push((t, t, out.encounters as usize)),
            }
        }
        prev = Some(c);
    }
    let mut centred = vec![false; out.encounters as usize + 1];
    let mut climbed = vec![false; out.encounters as usize + 1];
    for &(a, b, enc) in &stretches {
        centred[enc] = true;
        if let (Some(ha), Some(hb)) = (height(a), height(b)) {
            let gain = hb - ha;
            out.centring_gain_m += gain;
            if gain >= CLIMB_MIN_M && !climbed[enc] {
                climbed[enc] = true;
                if out.time_to_first_climb_s.is_none() {
                    out.time_to_first_climb_s = Some(a as f64 * 1e-9);
                }
            }
        }
    }
    out.encounters_centred = centred.iter().filter(|c| **c).count() as u64;
    out.thermals_climbed = climbed.iter().filter(|c| **c).count() as u64;
    out.climbed = out.thermals_climbed > 0;
    let hours = truths.last().map_or(0.0, |t| t.header.sim_time_s()) / 3600.0;
    out.thermals_per_hour = (hours > 0.0).then(|| out.thermals_climbed as f64 / hours);
    out.centring_climb_mps =
        (out.centring_time_s > 0.0).then(|| out.centring_gain_m / out.centring_time_s);
    // Estimates: which encounter and state each falls in.
    let lock = scenario.filter.lock_trust;
    let mut locked = vec![false; out.encounters as usize + 1];
    let mut errs = Vec::new();
    let mut wrong = 0usize;
    let mut enc = 0usize;
    let mut ci = 0usize;
    for e in estimates {
        let t = e.header.sim_time_ns;
        while ci + 1 < commands.len() && commands[ci + 1].header.sim_time_ns <= t {
            ci += 1;
            let engaged = |st: u32| matches!(st, soar_state::IDENTIFY | soar_state::CENTRE);
            if engaged(commands[ci].state) && !engaged(commands[ci - 1].state) {
                enc += 1;
            }
        }
        let c = &commands[ci];
        if !matches!(c.state, soar_state::IDENTIFY | soar_state::CENTRE) {
            continue;
        }
        let Some(tr) = truth_at(truths, t) else {
            continue;
        };
        let Some(th) = scored_thermal(e, tr) else {
            continue;
        };
        let err = centre_error_m(e, th);
        if !err.is_finite() {
            continue;
        }
        if e.trust >= lock && err < LOCK_RADIUS_M {
            let last = locked.len() - 1;
            locked[enc.min(last)] = true;
        }
        if c.state == soar_state::CENTRE {
            errs.push(err);
            if err > th.r2_m {
                wrong += 1;
            }
        }
    }
    out.encounters_locked = locked.iter().filter(|l| **l).count() as u64;
    out.centring_err_m = stats(&errs);
    out.wrong_lock_rate = (!errs.is_empty()).then(|| wrong as f64 / errs.len() as f64);
    out.motor_energy_j = finite(
        truths
            .windows(2)
            .map(|w| {
                w[0].power_w
                    * (w[1]
                        .header
                        .sim_time_ns
                        .saturating_sub(w[0].header.sim_time_ns)) as f64
                    * 1e-9
            })
            .sum(),
    )
    .filter(|_| truths.len() > 1);
    Some(out)
}

fn stats(values: &[f64]) -> Stats {
    let (mean, std, count) = stats::mean_std(values);
    Stats {
        mean,
        std,
        p95: stats::percentile(values, 95.0),
        count,
    }
}

fn residual(values: &stats::MeanStdRms) -> Residual {
    let (mean, std, rms, count) = values.get();
    Residual {
        mean,
        std,
        rms,
        count,
    }
}

/// Per-estimate errors against the truth.
struct Scored {
    t_s: f64,
    loc_m: f64,
    strength_w: f64,
    strength_mps: f64,
    trust: f64,
    /// True outer radius r2 of the scored thermal at the aircraft's height, m.
    r2_true_m: f64,
}

/// Computes the summary from message slices (each in time order).
pub fn summarize(
    scenario: &Scenario,
    truths: &[PlantTruth],
    estimates: &[ThermalEstimate],
    energy: &[EnergyRate],
    nav: &[NavState],
) -> RunSummary {
    summarize_streams(
        scenario,
        truths.iter().copied(),
        estimates.iter().copied(),
        energy.iter().copied(),
        nav.len() as u64,
    )
}

/// The summary from streams of messages, each in time order (estimates by their sim
/// time, energy rates by their source time): the one implementation behind
/// [`summarize`]. It holds the latest truth, a few scalars per estimate (48 B: the
/// percentiles and the lock time are exact) and running sums of the energy rates'
/// residuals, never the messages: a log file is summarised in memory that does not
/// grow with the flight's truth, sensor or energy-rate data.
/// `nav_count` is only counted.
pub fn summarize_streams(
    scenario: &Scenario,
    truths: impl IntoIterator<Item = PlantTruth>,
    estimates: impl IntoIterator<Item = ThermalEstimate>,
    energy: impl IntoIterator<Item = EnergyRate>,
    nav_count: u64,
) -> RunSummary {
    let mut truths = truths.into_iter().peekable();
    let mut estimates = estimates.into_iter().peekable();
    let mut energy = energy.into_iter().peekable();
    let mut mass = None;
    let mut first: Option<PlantTruth> = None;
    let mut latest: Option<PlantTruth> = None;
    let mut prop = 0.0;
    let (mut n_truths, mut n_estimates, mut n_energy) = (0u64, 0u64, 0u64);
    let mut scored = Vec::new();
    // O(1): the residual of every energy rate (50 Hz) is summed, not kept.
    let mut residuals = stats::MeanStdRms::default();
    loop {
        let t_truth = truths.peek().map(|t| t.header.sim_time_ns);
        let t_est = estimates.peek().map(|e| e.header.sim_time_ns);
        let t_energy = energy.peek().map(|e| e.source_time_ns);
        let other = t_est.into_iter().chain(t_energy).min();
        // Truths first on equal times: a message is scored against the last truth at
        // or before its time.
        if let Some(tt) = t_truth
            && other.is_none_or(|o| tt <= o)
        {
            let t = truths.next().expect("peeked");
            n_truths += 1;
            if let Some(prev) = &latest {
                let dt =
                    (t.header.sim_time_ns.saturating_sub(prev.header.sim_time_ns)) as f64 * 1e-9;
                prop += prev.power_w * dt;
            }
            if first.is_none() {
                mass = Some(t.mass_kg)
                    .filter(|m| *m > 0.0 && m.is_finite())
                    .or(Some(scenario.aircraft.mass_kg));
                first = Some(t);
            }
            latest = Some(t);
            continue;
        }
        if t_est.is_some() && t_est == other {
            let e = estimates.next().expect("peeked");
            n_estimates += 1;
            let (Some(t), Some(mass)) = (&latest, mass) else {
                continue;
            };
            let Some(th) = scored_thermal(&e, t) else {
                continue;
            };
            let s = Scored {
                t_s: e.header.sim_time_s(),
                loc_m: centre_error_m(&e, th),
                strength_w: e.strength_w - mass * G_MPS2 * th.wc_mps,
                strength_mps: e.strength_mps - th.wc_mps,
                trust: e.trust,
                r2_true_m: th.r2_m,
            };
            if s.loc_m.is_finite() && s.strength_w.is_finite() && s.strength_mps.is_finite() {
                scored.push(s);
            }
            continue;
        }
        if t_energy.is_some() {
            let e = energy.next().expect("peeked");
            n_energy += 1;
            if let Some(t) = latest
                .as_ref()
                .filter(|t| t.header.sim_time_ns == e.source_time_ns)
            {
                residuals.push(e.energy_rate_w - t.expected_energy_rate_w);
            }
            continue;
        }
        break;
    }
    let mass = mass.unwrap_or(scenario.aircraft.mass_kg);

    let window: Vec<&Scored> = scored
        .iter()
        .filter(|s| s.t_s >= scenario.steady_state_start_s)
        .collect();
    let loc: Vec<f64> = window.iter().map(|s| s.loc_m).collect();
    let sw: Vec<f64> = window.iter().map(|s| s.strength_w.abs()).collect();
    let sm: Vec<f64> = window.iter().map(|s| s.strength_mps.abs()).collect();
    let bias = (!window.is_empty())
        .then(|| window.iter().map(|s| s.strength_w).sum::<f64>() / window.len() as f64);
    let locked_fraction = (!window.is_empty()).then(|| {
        window.iter().filter(|s| s.loc_m < LOCK_RADIUS_M).count() as f64 / window.len() as f64
    });

    let end_s = latest.map(|t| t.header.sim_time_s()).unwrap_or(0.0);
    // Lock time: suffix counts of "inside" estimates.
    let mut lock_time_s = None;
    let mut inside_after = 0usize;
    for (i, s) in scored.iter().enumerate().rev() {
        if s.loc_m < LOCK_RADIUS_M {
            inside_after += 1;
        }
        let total = scored.len() - i;
        if s.loc_m < LOCK_RADIUS_M
            && inside_after as f64 >= LOCK_FRACTION * total as f64
            && end_s - s.t_s >= LOCK_MIN_SPAN_S
        {
            lock_time_s = Some(s.t_s);
        }
    }

    let threshold = scenario.filter.lock_trust;
    let (hi, lo): (Vec<&Scored>, Vec<&Scored>) = scored.iter().partition(|s| s.trust >= threshold);
    let mean_err = |v: &[&Scored]| {
        (!v.is_empty()).then(|| v.iter().map(|s| s.loc_m).sum::<f64>() / v.len() as f64)
    };

    let climb = match (first, latest) {
        (Some(a), Some(b)) => {
            let de = b.total_energy_j - a.total_energy_j;
            Climb {
                start_altitude_m: finite(-a.position_ned_m[2]),
                end_altitude_m: finite(-b.position_ned_m[2]),
                altitude_gain_m: finite(a.position_ned_m[2] - b.position_ned_m[2]),
                energy_gain_j: finite(de),
                energy_gain_m: finite(de / (mass * G_MPS2)),
                propulsion_energy_j: finite(prop),
            }
        }
        _ => Climb::default(),
    };

    RunSummary {
        scenario: scenario.name.clone(),
        seed: scenario.seed,
        duration_s: end_s,
        end_reason: None,
        steady_state_start_s: scenario.steady_state_start_s,
        estimates: n_estimates,
        lock_time_s,
        locked: locked_fraction.map(|f| f >= LOCK_FRACTION),
        locked_fraction,
        loc_err_m: stats(&loc),
        strength_err_w: stats(&sw),
        strength_err_mps: stats(&sm),
        strength_bias_w: bias.and_then(finite),
        energy_residual_w: residual(&residuals),
        trust: TrustCalibration {
            threshold,
            high_trust_err_m: mean_err(&hi),
            low_trust_err_m: mean_err(&lo),
            high_trust_fraction: (!scored.is_empty())
                .then(|| hi.len() as f64 / scored.len() as f64),
            window_high_trust: window.iter().filter(|s| s.trust >= threshold).count() as u64,
            window_wrong_locks: window
                .iter()
                .filter(|s| s.trust >= threshold && s.loc_m > s.r2_true_m)
                .count() as u64,
        },
        climb,
        messages: Messages {
            recorded: n_truths + n_estimates + n_energy + nav_count,
            lost: 0,
            undecodable: 0,
        },
        drawn: scenario.thermal_field.drawn.clone(),
        soaring: None,
        faults: fault_figures(scenario, &scored),
    }
}

/// The estimate-based figures of [`FaultSummary`] (its counts left 0 for the caller).
fn fault_figures(scenario: &Scenario, scored: &[Scored]) -> Option<FaultSummary> {
    let f = &scenario.faults;
    if !f.enabled() {
        return None;
    }
    let lock = scenario.filter.lock_trust;
    let trusted: Vec<&Scored> = scored
        .iter()
        .filter(|s| s.t_s >= f.start_s && s.trust >= lock)
        .collect();
    let end = f.first_end_s();
    let after: Vec<&Scored> = scored.iter().filter(|s| s.t_s >= end).collect();
    Some(FaultSummary {
        kind: f.kind.name().to_string(),
        wrong_trusted: trusted.iter().filter(|s| s.loc_m > LOCK_RADIUS_M).count() as u64,
        wrong_locks: trusted.iter().filter(|s| s.loc_m > s.r2_true_m).count() as u64,
        max_trusted_err_m: trusted.iter().map(|s| s.loc_m).reduce(f64::max),
        relock_s: after
            .iter()
            .find(|s| s.trust >= lock && s.loc_m < LOCK_RADIUS_M)
            .map(|s| s.t_s - end),
        locked_fraction_after: (!after.is_empty()).then(|| {
            after.iter().filter(|s| s.loc_m < LOCK_RADIUS_M).count() as f64 / after.len() as f64
        }),
        ..Default::default()
    })
}

struct Opt(Option<f64>, usize, &'static str);
impl fmt::Display for Opt {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.0 {
            Some(v) => write!(f, "{:.*}{}", self.1, v, self.2),
            None => f.write_str("n/a"),
        }
    }
}

impl fmt::Display for RunSummary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let o = |v: Option<f64>, p: usize, u: &'static str| Opt(v, p, u);
        writeln!(
            f,
            "run {:?} (seed {}): {:.1} s, ended: {}",
            self.scenario,
            self.seed,
            self.duration_s,
            self.end_reason.as_deref().unwrap_or("unknown")
        )?;
        writeln!(
            f,
            "  estimates            {} ({} in the steady-state window from {} s)",
            self.estimates, self.loc_err_m.count, self.steady_state_start_s
        )?;
        writeln!(
            f,
            "  lock time            {}",
            o(self.lock_time_s, 1, " s")
                .to_string()
                .replace("n/a", "never")
        )?;
        writeln!(
            f,
            "  locked               {} ({} of the window under {LOCK_RADIUS_M} m)",
            match self.locked {
                Some(true) => "yes",
                Some(false) => "no",
                None => "n/a",
            },
            o(self.locked_fraction.map(|v| 100.0 * v), 0, " %")
        )?;
        writeln!(
            f,
            "  localization error   {} ± {} (p95 {})",
            o(self.loc_err_m.mean, 1, " m"),
            o(self.loc_err_m.std, 1, " m"),
            o(self.loc_err_m.p95, 1, " m")
        )?;
        writeln!(
            f,
            "  strength error       {} ± {} ({} ± {}), bias {}",
            o(self.strength_err_w.mean, 1, " W"),
            o(self.strength_err_w.std, 1, " W"),
            o(self.strength_err_mps.mean, 2, " m/s"),
            o(self.strength_err_mps.std, 2, " m/s"),
            o(self.strength_bias_w, 1, " W")
        )?;
        writeln!(
            f,
            "  Ėa residual          mean {}, std {}, rms {}",
            o(self.energy_residual_w.mean, 2, " W"),
            o(self.energy_residual_w.std, 2, " W"),
            o(self.energy_residual_w.rms, 2, " W")
        )?;
        writeln!(
            f,
            "  trust calibration    error {} at trust ≥ {}, {} below ({} of the time high)",
            o(self.trust.high_trust_err_m, 1, " m"),
            self.trust.threshold,
            o(self.trust.low_trust_err_m, 1, " m"),
            o(self.trust.high_trust_fraction.map(|v| 100.0 * v), 0, " %")
        )?;
        writeln!(
            f,
            "  climb                {} → {} (gain {}), energy gain {} ({}), motor {}",
            o(self.climb.start_altitude_m, 1, " m"),
            o(self.climb.end_altitude_m, 1, " m"),
            o(self.climb.altitude_gain_m, 1, " m"),
            o(self.climb.energy_gain_j, 0, " J"),
            o(self.climb.energy_gain_m, 1, " m"),
            o(self.climb.propulsion_energy_j, 0, " J")
        )?;
        write!(
            f,
            "  messages             {} recorded, {} lost",
            self.messages.recorded, self.messages.lost
        )?;
        if self.messages.undecodable > 0 {
            write!(f, ", {} undecodable", self.messages.undecodable)?;
        }
        if let Some(s) = &self.soaring {
            write!(
                f,
                "\n  soaring              {} encounters, {} centred, {} locked, {} climbed (first at {}, {} per hour)\n  centring             {} ({} gained, {}), error {} (p95 {}), wrong-lock {}, motor {}, estimator silent {:.1} s",
                s.encounters,
                s.encounters_centred,
                s.encounters_locked,
                s.thermals_climbed,
                o(s.time_to_first_climb_s, 0, " s")
                    .to_string()
                    .replace("n/a", "never"),
                o(s.thermals_per_hour, 1, ""),
                o(Some(s.centring_time_s), 0, " s"),
                o(Some(s.centring_gain_m), 0, " m"),
                o(s.centring_climb_mps, 2, " m/s"),
                o(s.centring_err_m.mean, 1, " m"),
                o(s.centring_err_m.p95, 1, " m"),
                o(s.wrong_lock_rate.map(|v| 100.0 * v), 0, " %"),
                o(s.motor_energy_j, 0, " J"),
                s.estimator_silent_s
            )?;
            if !s.transitions.is_empty() {
                let list: Vec<String> = s
                    .transitions
                    .iter()
                    .map(|(k, v)| format!("{k} {v}"))
                    .collect();
                write!(f, "\n  transitions          {}", list.join(", "))?;
            }
        }
        if let Some(x) = &self.faults {
            write!(
                f,
                "\n  faults               {}: {} injected, {} inputs refused ({} for their time stamp, {} implausible), {} estimator restarts\n  after the fault      {} trusted estimates over {LOCK_RADIUS_M} m off, {} outside the thermal (largest trusted error {}), relocked {} after the first window, {} of the estimates since under {LOCK_RADIUS_M} m",
                x.kind,
                x.injected,
                x.rejected,
                x.clock_refusals,
                x.implausible,
                x.estimator_restarts,
                x.wrong_trusted,
                x.wrong_locks,
                o(x.max_trusted_err_m, 1, " m"),
                o(x.relock_s, 1, " s").to_string().replace("n/a", "never"),
                o(x.locked_fraction_after.map(|v| 100.0 * v), 0, " %"),
            )?;
        }
        if let Some(d) = &self.drawn {
            let list = |v: &[f64]| {
                v.iter()
                    .map(|g| format!("{g:.3}"))
                    .collect::<Vec<_>>()
                    .join(", ")
            };
            write!(
                f,
                "\n  drawn                zi {:.0} m, w* {:.2} m/s, height {:.0} m, drift {:.2} m/s towards {:.0}° (= wind), radius gain {}, strength gain {}, gain noise σ {:.3} τ {:.0} s, truth {}",
                d.zi_m,
                d.wstar_mps,
                d.height_m,
                d.drift_mps,
                d.drift_dir_deg,
                list(&d.radius_gains),
                list(&d.strength_gains),
                d.gain_sigma,
                d.gain_tau_s,
                d.truth_model
            )?;
        }
        Ok(())
    }
}
