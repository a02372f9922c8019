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
use updraft_interfaces::scoring::{centre_error_m, scored_thermal};
use updraft_interfaces::stats::{self, StreamStats, finite};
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
/// commands), from slices in time order: [`soaring_summary_streams`].
pub fn soaring_summary(
    scenario: &Scenario,
    truths: &[PlantTruth],
    estimates: &[ThermalEstimate],
    commands: &[GuidanceCommand],
) -> Option<SoaringSummary> {
    soaring_summary_streams(
        scenario,
        truths.iter().copied(),
        estimates.iter().copied(),
        commands.iter().copied(),
    )
}

/// The soaring figures from streams of messages, each in time order, in memory that
/// does not grow with the flight (the latest truth, the open centring stretch, a few
/// sums; the centring errors' percentiles as [`StreamStats`] keeps them). On equal
/// times truths come first, then commands, then estimates: a command's height and an
/// estimate's error are the last truth's at or before its time, and an estimate
/// belongs to the last command at or before it (estimates before the first command
/// are not counted).
pub fn soaring_summary_streams(
    scenario: &Scenario,
    truths: impl IntoIterator<Item = PlantTruth>,
    estimates: impl IntoIterator<Item = ThermalEstimate>,
    commands: impl IntoIterator<Item = GuidanceCommand>,
) -> Option<SoaringSummary> {
    if scenario.guidance.mode != GuidanceMode::Soar {
        return None;
    }
    let mut truths = truths.into_iter().peekable();
    let mut estimates = estimates.into_iter().peekable();
    let mut commands = commands.into_iter().peekable();
    let mut acc = SoaringScores::new(scenario);
    loop {
        let tt = truths.peek().map(|t| t.header.sim_time_ns);
        let tc = commands.peek().map(|c| c.header.sim_time_ns);
        let te = estimates.peek().map(|e| e.header.sim_time_ns);
        if let Some(t) = tt
            && tc.is_none_or(|c| t <= c)
            && te.is_none_or(|e| t <= e)
        {
            acc.truth(truths.next().expect("peeked"));
        } else if tc.is_some_and(|c| te.is_none_or(|e| c <= e)) {
            acc.command(commands.next().expect("peeked"));
        } else if te.is_some() {
            acc.estimate(&estimates.next().expect("peeked"));
        } else {
            break;
        }
    }
    acc.finish()
}

/// Whether a soaring state is an encounter's (identify or centre).
fn engaged(state: u32) -> bool {
    matches!(state, soar_state::IDENTIFY | soar_state::CENTRE)
}

/// The open centring stretch: its start, its encounter, the heights at its start and
/// at its last command.
struct Stretch {
    start_ns: u64,
    encounter: u64,
    start_h: Option<f64>,
    end_h: Option<f64>,
}

/// [`soaring_summary_streams`]'s accumulator.
struct SoaringScores {
    lock_trust: f64,
    dt_s: f64,
    out: SoaringSummary,
    commands: u64,
    latest: Option<PlantTruth>,
    truths: u64,
    motor_j: f64,
    prev: Option<GuidanceCommand>,
    stretch: Option<Stretch>,
    /// The last encounter counted centred, climbed and locked.
    last_centred: Option<u64>,
    last_climbed: Option<u64>,
    last_locked: Option<u64>,
    errs: StreamStats,
    wrong: u64,
}

impl SoaringScores {
    fn new(scenario: &Scenario) -> Self {
        Self {
            lock_trust: scenario.filter.lock_trust,
            dt_s: scenario.plant_dt_s(),
            out: SoaringSummary::default(),
            commands: 0,
            latest: None,
            truths: 0,
            motor_j: -0.0,
            prev: None,
            stretch: None,
            last_centred: None,
            last_climbed: None,
            last_locked: None,
            errs: StreamStats::default(),
            wrong: 0,
        }
    }

    fn height(&self) -> Option<f64> {
        self.latest.map(|t| -t.position_ned_m[2])
    }

    fn truth(&mut self, t: PlantTruth) {
        if let Some(prev) = &self.latest {
            self.motor_j += prev.power_w
                * (t.header.sim_time_ns.saturating_sub(prev.header.sim_time_ns)) as f64
                * 1e-9;
        }
        self.truths += 1;
        self.latest = Some(t);
    }

    fn command(&mut self, c: GuidanceCommand) {
        self.commands += 1;
        let h = self.height();
        let out = &mut self.out;
        if c.estimator_silent {
            out.estimator_silent_s += self.dt_s;
        }
        let prev = self.prev.as_ref();
        let changed =
            prev.is_none_or(|p| p.state != c.state || p.state_since_ns != c.state_since_ns);
        if changed && prev.is_some() {
            *out.transitions
                .entry(soar_reason::name(c.reason).to_string())
                .or_default() += 1;
        }
        if engaged(c.state) && !prev.is_some_and(|p| engaged(p.state)) {
            out.encounters += 1;
        }
        if c.state == soar_state::CENTRE {
            out.centring_time_s += self.dt_s;
            match &mut self.stretch {
                Some(s) if !changed => s.end_h = h,
                _ => {
                    self.close_stretch();
                    self.stretch = Some(Stretch {
                        start_ns: c.header.sim_time_ns,
                        encounter: self.out.encounters,
                        start_h: h,
                        end_h: h,
                    });
                }
            }
        } else {
            self.close_stretch();
        }
        self.prev = Some(c);
    }

    /// Scores the open centring stretch, if any, and closes it.
    fn close_stretch(&mut self) {
        let Some(s) = self.stretch.take() else {
            return;
        };
        let out = &mut self.out;
        if self.last_centred != Some(s.encounter) {
            self.last_centred = Some(s.encounter);
            out.encounters_centred += 1;
        }
        if let (Some(ha), Some(hb)) = (s.start_h, s.end_h) {
            let gain = hb - ha;
            out.centring_gain_m += gain;
            if gain >= CLIMB_MIN_M && self.last_climbed != Some(s.encounter) {
                self.last_climbed = Some(s.encounter);
                out.thermals_climbed += 1;
                if out.time_to_first_climb_s.is_none() {
                    out.time_to_first_climb_s = Some(s.start_ns as f64 * 1e-9);
                }
            }
        }
    }

    fn estimate(&mut self, e: &ThermalEstimate) {
        let Some(c) = &self.prev else {
            return;
        };
        if !engaged(c.state) {
            return;
        }
        let Some(th) = self.latest.as_ref().and_then(|tr| scored_thermal(e, tr)) else {
            return;
        };
        let err = centre_error_m(e, th);
        if !err.is_finite() {
            return;
        }
        let encounter = self.out.encounters;
        if e.trust >= self.lock_trust && err < LOCK_RADIUS_M && self.last_locked != Some(encounter)
        {
            self.last_locked = Some(encounter);
            self.out.encounters_locked += 1;
        }
        if c.state == soar_state::CENTRE {
            self.errs.push(err);
            if err > th.r2_m {
                self.wrong += 1;
            }
        }
    }

    fn finish(mut self) -> Option<SoaringSummary> {
        if self.commands == 0 {
            return None;
        }
        self.close_stretch();
        let mut out = self.out;
        out.climbed = out.thermals_climbed > 0;
        let hours = self.latest.map_or(0.0, |t| t.header.sim_time_s()) / 3600.0;
        out.thermals_per_hour = (hours > 0.0).then(|| out.thermals_climbed as f64 / hours);
        out.centring_climb_mps =
            (out.centring_time_s > 0.0).then(|| out.centring_gain_m / out.centring_time_s);
        out.centring_err_m = stats(&self.errs);
        let n = self.errs.mean_std().2;
        out.wrong_lock_rate = (n > 0).then(|| self.wrong as f64 / n as f64);
        out.motor_energy_j = finite(self.motor_j).filter(|_| self.truths > 1);
        Some(out)
    }
}

fn stats(values: &StreamStats) -> Stats {
    let (mean, std, count) = values.mean_std();
    Stats {
        mean,
        std,
        p95: values.percentile(95.0),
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

/// Sums of the localization errors of estimates (a mean in push order).
#[derive(Default)]
struct MeanErr {
    n: u64,
    sum: f64,
}

impl MeanErr {
    fn push(&mut self, x: f64) {
        // -0.0 + x = x: the first value as `Iterator::sum` would give it.
        self.sum = if self.n == 0 { x } else { self.sum + x };
        self.n += 1;
    }
    fn mean(&self) -> Option<f64> {
        (self.n > 0).then(|| self.sum / self.n as f64)
    }
}

/// The steady-state window's figures, accumulated estimate by estimate.
#[derive(Default)]
struct Window {
    loc: StreamStats,
    strength_w: StreamStats,
    strength_mps: StreamStats,
    /// Signed strength errors, for the bias.
    signed_w: MeanErr,
    inside: u64,
    high_trust: u64,
    wrong_locks: u64,
}

impl Window {
    fn locked_fraction(&self) -> Option<f64> {
        (self.signed_w.n > 0).then(|| self.inside as f64 / self.signed_w.n as f64)
    }
    fn bias(&self) -> Option<f64> {
        self.signed_w.mean()
    }
}

/// The lock time ([`LOCK_FRACTION`] = `LOCK_NUM / LOCK_DEN`), in one pass. With `I`
/// the estimates inside [`LOCK_RADIUS_M`] and `N` all scored ones, estimate `i` starts
/// a lock when it is inside and `DEN (I − I_before(i)) ≥ NUM (N − i)`, i.e. when
/// `g(i) = DEN I_before(i) − NUM i ≤ DEN I − NUM N`: the bound is known only at the
/// end, but the earliest `i` under it is always a new low of `g` among the inside
/// estimates, so only those lows are kept (few when the run locks).
struct LockTime {
    /// Estimates scored, and of them inside.
    n: i64,
    inside: i64,
    /// The new lows of `g` among inside estimates: (`g`, sim time s), `g` falling.
    lows: Vec<(i64, f64)>,
}

/// [`LOCK_FRACTION`] as a ratio, for exact integer comparisons.
const LOCK_NUM: i64 = 9;
const LOCK_DEN: i64 = 10;
const _: () = assert!(LOCK_FRACTION == LOCK_NUM as f64 / LOCK_DEN as f64);
/// Lows kept before every second one is dropped (16 B each): past it (a flight with
/// more than this many new lows, i.e. one that hardly ever locks) the lock time may
/// come one dropped low late.
const LOCK_LOWS_CAP: usize = 1 << 16;

impl LockTime {
    fn push(&mut self, t_s: f64, inside: bool) {
        if inside {
            let g = LOCK_DEN * self.inside - LOCK_NUM * self.n;
            if self.lows.last().is_none_or(|(low, _)| g < *low) {
                if self.lows.len() == LOCK_LOWS_CAP {
                    let mut k = 0;
                    self.lows.retain(|_| {
                        k += 1;
                        k % 2 == 1
                    });
                }
                self.lows.push((g, t_s));
            }
            self.inside += 1;
        }
        self.n += 1;
    }

    fn time_s(&self, end_s: f64) -> Option<f64> {
        let bound = LOCK_DEN * self.inside - LOCK_NUM * self.n;
        let (_, t) = self.lows.iter().find(|(g, _)| *g <= bound)?;
        (end_s - t >= LOCK_MIN_SPAN_S).then_some(*t)
    }
}

/// The scored estimates' figures, accumulated in O(1) memory per estimate (the
/// percentiles are exact up to [`stats::Percentiles::EXACT_CAP`] values, then within
/// [`stats::Percentiles::RELATIVE_ERROR`]; see [`LockTime`] for the lock time).
struct Scores {
    steady_start_s: f64,
    lock_trust: f64,
    window: Window,
    lock: LockTime,
    high: MeanErr,
    low: MeanErr,
    fault: FaultScores,
}

/// From `faults.start_s` on (see [`FaultSummary`]).
#[derive(Default)]
struct FaultScores {
    start_s: f64,
    end_s: f64,
    wrong_trusted: u64,
    wrong_locks: u64,
    max_trusted_err_m: Option<f64>,
    relock_t_s: Option<f64>,
    after: u64,
    inside_after: u64,
}

impl Scores {
    fn new(scenario: &Scenario) -> Self {
        Self {
            steady_start_s: scenario.steady_state_start_s,
            lock_trust: scenario.filter.lock_trust,
            window: Window::default(),
            lock: LockTime {
                n: 0,
                inside: 0,
                lows: Vec::new(),
            },
            high: MeanErr::default(),
            low: MeanErr::default(),
            fault: FaultScores {
                start_s: scenario.faults.start_s,
                end_s: scenario.faults.first_end_s(),
                ..Default::default()
            },
        }
    }

    fn count(&self) -> u64 {
        self.lock.n as u64
    }

    fn push(&mut self, s: &Scored) {
        let inside = s.loc_m < LOCK_RADIUS_M;
        let trusted = s.trust >= self.lock_trust;
        if s.t_s >= self.steady_start_s {
            let w = &mut self.window;
            w.loc.push(s.loc_m);
            w.strength_w.push(s.strength_w.abs());
            w.strength_mps.push(s.strength_mps.abs());
            w.signed_w.push(s.strength_w);
            w.inside += inside as u64;
            w.high_trust += trusted as u64;
            w.wrong_locks += (trusted && s.loc_m > s.r2_true_m) as u64;
        }
        self.lock.push(s.t_s, inside);
        if trusted {
            self.high.push(s.loc_m);
        } else {
            self.low.push(s.loc_m);
        }
        let f = &mut self.fault;
        if s.t_s >= f.start_s && trusted {
            f.wrong_trusted += !inside as u64;
            f.wrong_locks += (s.loc_m > s.r2_true_m) as u64;
            f.max_trusted_err_m = Some(f.max_trusted_err_m.map_or(s.loc_m, |m| m.max(s.loc_m)));
        }
        if s.t_s >= f.end_s {
            f.after += 1;
            f.inside_after += inside as u64;
            if trusted && inside && f.relock_t_s.is_none() {
                f.relock_t_s = Some(s.t_s);
            }
        }
    }

    /// The estimate-based figures of [`FaultSummary`] (its counts left 0 for the
    /// caller); `None` without `[faults]`.
    fn fault_figures(&self, scenario: &Scenario) -> Option<FaultSummary> {
        let f = &self.fault;
        scenario.faults.enabled().then(|| FaultSummary {
            kind: scenario.faults.kind.name().to_string(),
            wrong_trusted: f.wrong_trusted,
            wrong_locks: f.wrong_locks,
            max_trusted_err_m: f.max_trusted_err_m,
            relock_s: f.relock_t_s.map(|t| t - f.end_s),
            locked_fraction_after: (f.after > 0).then(|| f.inside_after as f64 / f.after as f64),
            ..Default::default()
        })
    }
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
/// [`summarize`]. It holds the latest truth and running figures (`Scores`), never
/// the messages: a log file is summarised in memory that does not grow with the
/// flight.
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
    let mut scores = Scores::new(scenario);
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
                scores.push(&s);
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

    let end_s = latest.map(|t| t.header.sim_time_s()).unwrap_or(0.0);
    let threshold = scenario.filter.lock_trust;
    let faults = scores.fault_figures(scenario);
    let w = &scores.window;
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
        lock_time_s: scores.lock.time_s(end_s),
        locked: w.locked_fraction().map(|f| f >= LOCK_FRACTION),
        locked_fraction: w.locked_fraction(),
        loc_err_m: stats(&w.loc),
        strength_err_w: stats(&w.strength_w),
        strength_err_mps: stats(&w.strength_mps),
        strength_bias_w: w.bias().and_then(finite),
        energy_residual_w: residual(&residuals),
        trust: TrustCalibration {
            threshold,
            high_trust_err_m: scores.high.mean(),
            low_trust_err_m: scores.low.mean(),
            high_trust_fraction: (scores.count() > 0)
                .then(|| scores.high.n as f64 / scores.count() as f64),
            window_high_trust: w.high_trust,
            window_wrong_locks: w.wrong_locks,
        },
        climb,
        messages: Messages {
            recorded: n_truths + n_estimates + n_energy + nav_count,
            lost: 0,
            undecodable: 0,
        },
        drawn: scenario.thermal_field.drawn.clone(),
        soaring: None,
        faults,
    }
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
