//! Fault injection (`[faults]` of the scenario): one fault kind per run, in time
//! windows of sim time, off by default.
//!
//! Sensor faults (`nan`, `inf`, `stuck`, `spike`, `dropout`, `clock-jump`) are applied
//! by the sensor-bridge core, seeded from the run's seed (stream
//! [`crate::streams::FAULTS`]), so `updraft sim` and a lockstep `updraft run` see the
//! same faulty messages. `restart` crashes the estimator at the start of each window
//! and brings up a new one after it ([`RestartPlan`]: a real process exit and restart
//! on the bench, a new core in `updraft sim`; both give the same messages). `hang` stops a component
//! process for a time in the bench (wall time; in lockstep it delays the run, not its
//! data; `updraft sim` has no processes and ignores it).

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use std::fmt;

/// Which fault a run injects.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum FaultKind {
    /// No fault.
    #[default]
    None,
    /// The channel reads NaN.
    Nan,
    /// The channel reads +∞.
    Inf,
    /// The channel holds the value it had when the window opened.
    Stuck,
    /// `faults.spike` is added to the channel.
    Spike,
    /// Both sensor messages are dropped (a burst of dropouts).
    Dropout,
    /// Both sensor messages' time stamps are shifted by `faults.clock_jump_s`.
    ClockJump,
    /// `faults.component` stops servicing for `faults.duration_s` of wall time (bench).
    Hang,
    /// The estimator crashes and is down for `faults.duration_s` (its inputs lost),
    /// then a new one starts (on the bench a new process, started by `updraft run`).
    Restart,
}

impl FaultKind {
    pub const ALL: [FaultKind; 9] = [
        Self::None,
        Self::Nan,
        Self::Inf,
        Self::Stuck,
        Self::Spike,
        Self::Dropout,
        Self::ClockJump,
        Self::Hang,
        Self::Restart,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Self::None => "none",
            Self::Nan => "nan",
            Self::Inf => "inf",
            Self::Stuck => "stuck",
            Self::Spike => "spike",
            Self::Dropout => "dropout",
            Self::ClockJump => "clock-jump",
            Self::Hang => "hang",
            Self::Restart => "restart",
        }
    }

    /// Whether the sensor bridge applies it.
    pub fn is_sensor_fault(self) -> bool {
        matches!(
            self,
            Self::Nan | Self::Inf | Self::Stuck | Self::Spike | Self::Dropout | Self::ClockJump
        )
    }

    /// Whether it alters one channel (`faults.channel`).
    pub fn uses_channel(self) -> bool {
        matches!(self, Self::Nan | Self::Inf | Self::Stuck | Self::Spike)
    }
}

impl fmt::Display for FaultKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// The sensor channel a `nan`, `inf`, `stuck` or `spike` fault alters.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum FaultChannel {
    /// `NavState.velocity_ned_mps[2]` (the vario), m/s.
    #[default]
    VerticalSpeed,
    /// `AirData.airspeed_mps`, m/s.
    Airspeed,
    /// `NavState.position_ned_m`, every axis, m.
    Position,
    /// `AirData.body_x_accel_mps2`, m/s².
    Accel,
    /// `AirData.power_w`, W.
    Power,
}

impl FaultChannel {
    pub fn name(self) -> &'static str {
        match self {
            Self::VerticalSpeed => "vertical-speed",
            Self::Airspeed => "airspeed",
            Self::Position => "position",
            Self::Accel => "accel",
            Self::Power => "power",
        }
    }
}

/// The component process a `hang` stops or a `restart` restarts.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum FaultComponent {
    SensorBridge,
    EnergyEstimator,
    #[default]
    ThermalEstimator,
    SoaringGuidance,
}

impl FaultComponent {
    /// The component's process name (as `updraft component NAME`).
    pub fn name(self) -> &'static str {
        match self {
            Self::SensorBridge => "sensor-bridge",
            Self::EnergyEstimator => "energy-estimator",
            Self::ThermalEstimator => "thermal-estimator",
            Self::SoaringGuidance => "soaring-guidance",
        }
    }
}

/// `[faults]`: the fault a run injects, and when.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct FaultConfig {
    /// Which fault. Default `none` (the run is fault-free).
    pub kind: FaultKind,
    /// The channel of `nan`, `inf`, `stuck` and `spike`. Default `vertical-speed`.
    pub channel: FaultChannel,
    /// Start of the first fault window, s of sim time. Default 60.
    pub start_s: f64,
    /// Length of each window, s (of wall time for `hang`). Default 5.
    pub duration_s: f64,
    /// The window repeats every `period_s` from `start_s`, s (0: once). Default 0.
    pub period_s: f64,
    /// Share of the sensor messages inside a window that are hit (`nan`, `inf`,
    /// `spike`, `dropout`), drawn per tick. Default 1.
    pub probability: f64,
    /// `spike`: added to the channel, in its unit (m, m/s, m/s², W). Default 5.
    pub spike: f64,
    /// `clock-jump`: shift of the sensor time stamps inside a window, s (negative:
    /// backwards). Default -1.
    pub clock_jump_s: f64,
    /// `hang`: the component stopped. Default `thermal-estimator` (`restart` always
    /// restarts the estimator).
    pub component: FaultComponent,
}

impl Default for FaultConfig {
    fn default() -> Self {
        Self {
            kind: FaultKind::None,
            channel: FaultChannel::VerticalSpeed,
            start_s: 60.0,
            duration_s: 5.0,
            period_s: 0.0,
            probability: 1.0,
            spike: 5.0,
            clock_jump_s: -1.0,
            component: FaultComponent::ThermalEstimator,
        }
    }
}

/// Longest `hang`, s of wall time.
pub const MAX_HANG_S: f64 = 60.0;

impl FaultConfig {
    /// Whether a fault is injected at all.
    pub fn enabled(&self) -> bool {
        self.kind != FaultKind::None
    }

    /// Whether sim time `t_ns` is inside a fault window (false without a fault).
    pub fn active_at(&self, t_ns: u64) -> bool {
        if !self.enabled() {
            return false;
        }
        let t = t_ns as f64 * 1e-9 - self.start_s;
        if t < 0.0 {
            return false;
        }
        let t = if self.period_s > 0.0 {
            t % self.period_s
        } else {
            t
        };
        t < self.duration_s
    }

    /// End of the first window, s of sim time.
    pub fn first_end_s(&self) -> f64 {
        self.start_s + self.duration_s
    }

    /// The range violations of `[faults]`, each naming its key.
    pub fn errors(&self) -> Vec<String> {
        let mut e = Vec::new();
        let mut check = |key: &str, v: f64, ok: bool, want: &str| {
            if !v.is_finite() {
                e.push(format!("faults.{key} must be a finite number, got {v}"));
            } else if !ok {
                e.push(format!("faults.{key} must be {want}, got {v}"));
            }
        };
        check("start_s", self.start_s, self.start_s >= 0.0, ">= 0");
        check("duration_s", self.duration_s, self.duration_s > 0.0, "> 0");
        check(
            "period_s",
            self.period_s,
            self.period_s == 0.0 || self.period_s > self.duration_s,
            "0 or > faults.duration_s",
        );
        check(
            "probability",
            self.probability,
            (0.0..=1.0).contains(&self.probability),
            "in [0, 1]",
        );
        check("spike", self.spike, true, "finite");
        check(
            "clock_jump_s",
            self.clock_jump_s,
            self.clock_jump_s != 0.0 && self.clock_jump_s.abs() <= 3600.0,
            "non-zero and within ±3600",
        );
        if self.kind == FaultKind::Restart {
            check(
                "duration_s",
                self.duration_s,
                self.duration_s <= MAX_RESTART_DOWN_S,
                &format!("<= {MAX_RESTART_DOWN_S} for a restart"),
            );
        }
        if self.kind == FaultKind::Hang {
            check(
                "duration_s",
                self.duration_s,
                self.duration_s <= MAX_HANG_S,
                &format!("<= {MAX_HANG_S} for a hang"),
            );
        }
        e
    }
}

/// Most estimator restarts in one run (`faults.kind = "restart"` with a period):
/// beyond it the scenario is refused.
pub const MAX_RESTARTS: u64 = 1000;

/// Longest downtime of a `restart`, s of sim time.
pub const MAX_RESTART_DOWN_S: f64 = 3600.0;

/// Exit status of a component process that crashed on purpose (`faults.kind =
/// "restart"`: the estimator exits at the first tick of each fault window, its ports
/// left as a killed process leaves them); `updraft run` restarts it (EX_TEMPFAIL).
pub const EXIT_INJECTED_CRASH: i32 = 75;

/// The ticks a `faults.kind = "restart"` run has the thermal estimator down: plain,
/// deterministic rules every process of the bench (and `updraft sim`) applies alike.
/// The estimator is down at tick `k` when `k`'s sim time is inside a fault window; a
/// maximal run of down ticks is one crash: the process dies at its first tick and a
/// new one handles the ticks from the first tick after it.
#[derive(Debug, Clone, PartialEq)]
pub struct RestartPlan {
    faults: FaultConfig,
    plant_hz: f64,
    total_ticks: u64,
}

impl RestartPlan {
    /// The plan of a scenario, `None` unless it injects `restart`.
    pub fn of(s: &crate::Scenario) -> Option<Self> {
        (s.faults.kind == FaultKind::Restart).then(|| Self {
            faults: s.faults.clone(),
            plant_hz: s.clock.plant_hz,
            total_ticks: s.total_ticks(),
        })
    }

    fn time_ns(&self, tick: u64) -> u64 {
        (tick as f64 * 1e9 / self.plant_hz).round() as u64
    }

    /// Whether the estimator is down at `tick`.
    pub fn down(&self, tick: u64) -> bool {
        self.faults.active_at(self.time_ns(tick))
    }

    /// The first tick at or after `tick` at which the estimator is up.
    pub fn up_from(&self, tick: u64) -> u64 {
        if !self.down(tick) {
            return tick;
        }
        let f = &self.faults;
        let t = self.time_ns(tick) as f64 * 1e-9 - f.start_s;
        let w = if f.period_s > 0.0 {
            (t / f.period_s).floor().max(0.0)
        } else {
            0.0
        };
        let end_s = f.start_s + w * f.period_s + f.duration_s;
        // Just before the window's end, then tick by tick (rounding checked by `down`).
        let mut k = ((end_s * self.plant_hz).floor() as u64)
            .saturating_sub(1)
            .max(tick);
        while self.down(k) {
            k += 1;
        }
        k
    }

    /// The crash of fault window `w` (0-based): its first down tick and the first
    /// tick after it; `None` if no tick of the run falls inside the window.
    fn window_crash(&self, w: u64) -> Option<(u64, u64)> {
        let f = &self.faults;
        let a = f.start_s + w as f64 * f.period_s;
        // The first tick at or after the window's start (rounding checked by `down`).
        let mut k = ((a * self.plant_hz).floor() as u64).saturating_sub(1);
        let last = (((a + f.duration_s) * self.plant_hz).ceil() as u64).min(self.total_ticks);
        while k <= last {
            if self.down(k) {
                return Some((k, self.up_from(k)));
            }
            k += 1;
        }
        None
    }

    /// Fault windows that open within the run (at most [`MAX_RESTARTS`] + 1 counted).
    fn windows(&self) -> u64 {
        let f = &self.faults;
        let run_s = self.total_ticks as f64 / self.plant_hz;
        if f.start_s > run_s {
            0
        } else if f.period_s > 0.0 {
            (((run_s - f.start_s) / f.period_s).floor() as u64).min(MAX_RESTARTS) + 1
        } else {
            1
        }
    }

    /// The `n`-th crash (1-based): its first down tick and the first tick after it;
    /// `None` if the run has fewer.
    pub fn crash(&self, n: u64) -> Option<(u64, u64)> {
        (0..self.windows())
            .filter_map(|w| self.window_crash(w))
            .nth(usize::try_from(n.checked_sub(1)?).ok()?)
    }

    /// Crashes in the whole run (counted up to [`MAX_RESTARTS`] + 1).
    pub fn crashes(&self) -> u64 {
        (0..self.windows())
            .filter(|w| self.window_crash(*w).is_some())
            .count() as u64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn windows_open_and_repeat() {
        let f = FaultConfig {
            kind: FaultKind::Nan,
            start_s: 10.0,
            duration_s: 2.0,
            period_s: 5.0,
            ..Default::default()
        };
        let at = |s: f64| f.active_at((s * 1e9) as u64);
        assert!(!at(9.99));
        assert!(at(10.0) && at(11.9));
        assert!(!at(12.1) && !at(14.9));
        assert!(at(15.5) && at(21.0));
        let none = FaultConfig::default();
        assert!(!none.active_at(60_500_000_000));
    }

    #[test]
    fn bad_values_are_named() {
        let f = FaultConfig {
            kind: FaultKind::Hang,
            duration_s: 100.0,
            probability: 1.5,
            period_s: 50.0,
            clock_jump_s: 0.0,
            ..Default::default()
        };
        let e = f.errors().join("\n");
        assert!(
            e.contains("faults.duration_s must be <= 60 for a hang, got 100"),
            "{e}"
        );
        assert!(
            e.contains("faults.probability must be in [0, 1], got 1.5"),
            "{e}"
        );
        assert!(
            e.contains("faults.period_s must be 0 or > faults.duration_s"),
            "{e}"
        );
        assert!(e.contains("faults.clock_jump_s must be non-zero"), "{e}");
        assert!(FaultConfig::default().errors().is_empty());
    }

    #[test]
    fn a_restart_plan_has_one_crash_per_window_with_a_tick_in_it() {
        let mut s = crate::Scenario {
            duration_s: 100.0,
            faults: FaultConfig {
                kind: FaultKind::Restart,
                start_s: 10.0,
                duration_s: 2.0,
                period_s: 30.0,
                ..Default::default()
            },
            ..Default::default()
        };
        let p = RestartPlan::of(&s).unwrap();
        // 50 Hz: windows [10, 12), [40, 42), [70, 72) s; [100, 102) is past the end
        // but its first tick (the last of the run, 5000) is in it; the next process
        // would start after the window, past the run.
        assert_eq!(p.crash(1), Some((500, 600)));
        assert_eq!(p.crash(2), Some((2000, 2100)));
        assert_eq!(p.crash(3), Some((3500, 3600)));
        assert_eq!(p.crash(4), Some((5000, 5100)));
        assert_eq!((p.crash(5), p.crashes()), (None, 4));
        assert!(!p.down(499) && p.down(500) && p.down(599) && !p.down(600));
        assert_eq!(p.up_from(550), 600);
        assert_eq!(p.up_from(601), 601);
        s.faults.kind = FaultKind::Nan;
        assert!(RestartPlan::of(&s).is_none());
    }

    #[test]
    fn names_match_the_serde_names() {
        for k in FaultKind::ALL {
            let v = serde_json::to_value(k).unwrap();
            assert_eq!(v, serde_json::Value::String(k.name().into()));
        }
    }
}
