//! The lift trigger of ArduPilot's soaring mode: the netto climb rate `Ėa / (m g)`
//! (the air mass's vertical speed), low-passed, above a threshold for a time. One
//! implementation, fed the same `EnergyRate` stream by the guidance (which switches
//! to identify when it fires) and the estimator host (which restarts its estimator
//! then), so both see the same firings.

use updraft_interfaces::{Scenario, ardusoar};

use crate::{Airframe, G_MPS2};

/// The lift trigger: a first-order low-pass of the netto climb rate and a timer.
#[derive(Debug, Clone, PartialEq)]
pub struct LiftTrigger {
    threshold_mps: f64,
    hold_ns: u64,
    tau_s: f64,
    filtered_mps: Option<f64>,
    last_ns: u64,
    /// Since when the filtered netto has been above the threshold.
    above_since_ns: Option<u64>,
    /// Fired during the current stretch above the threshold (re-armed below it).
    fired: bool,
}

/// What one reading did to the trigger.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TriggerEvent {
    /// Nothing changed.
    None,
    /// The filtered netto rose above the threshold.
    Rising,
    /// It fell back below before the trigger's time.
    Lost,
    /// It stayed above for the trigger's time: a probable thermal.
    Fired,
}

impl LiftTrigger {
    /// A trigger at `threshold_mps` (m/s) held for `hold_s` (s), the netto low-passed
    /// with time constant `tau_s` (s; 0 = unfiltered).
    pub fn new(threshold_mps: f64, hold_s: f64, tau_s: f64) -> Self {
        Self {
            threshold_mps,
            hold_ns: (hold_s.max(0.0) * 1e9).round() as u64,
            tau_s: tau_s.max(0.0),
            filtered_mps: None,
            last_ns: 0,
            above_since_ns: None,
            fired: false,
        }
    }

    /// The filtered netto climb rate, m/s (`None` before the first reading).
    pub fn filtered_mps(&self) -> Option<f64> {
        self.filtered_mps
    }

    /// Whether the filtered netto has been above the threshold for the trigger's time
    /// at `t_ns` (whether or not it fired then).
    pub fn held(&self, t_ns: u64) -> bool {
        self.above_since_ns
            .is_some_and(|since| t_ns.saturating_sub(since) >= self.hold_ns)
    }

    /// Whether the filtered netto is above the threshold now.
    pub fn above(&self) -> bool {
        self.above_since_ns.is_some()
    }

    /// Folds in the netto reading `netto_mps` of sim time `t_ns`; a non-finite
    /// reading is ignored ([`TriggerEvent::None`]).
    pub fn update(&mut self, netto_mps: f64, t_ns: u64) -> TriggerEvent {
        if !netto_mps.is_finite() {
            return TriggerEvent::None;
        }
        let f = match self.filtered_mps {
            None => netto_mps,
            Some(prev) => {
                let dt = t_ns.saturating_sub(self.last_ns) as f64 * 1e-9;
                let a = if self.tau_s > 0.0 {
                    1.0 - (-dt / self.tau_s).exp()
                } else {
                    1.0
                };
                prev + a * (netto_mps - prev)
            }
        };
        self.filtered_mps = Some(f);
        self.last_ns = t_ns;
        if f > self.threshold_mps {
            let since = *self.above_since_ns.get_or_insert(t_ns);
            if !self.fired && t_ns - since >= self.hold_ns {
                self.fired = true;
                return TriggerEvent::Fired;
            }
            if since == t_ns {
                return TriggerEvent::Rising;
            }
            TriggerEvent::None
        } else {
            let was = self.above_since_ns.take();
            let fired = std::mem::replace(&mut self.fired, false);
            if was.is_some() && !fired {
                TriggerEvent::Lost
            } else {
                TriggerEvent::None
            }
        }
    }
}

impl LiftTrigger {
    /// The trigger `[guidance.soar]` configures: its threshold, hold and filter; under
    /// ArduSoar's rules ([`updraft_interfaces::SoarRules::is_ardusoar`]) the threshold is on the climb of
    /// a thermalling turn, `trigger_mps` plus [`ardusoar_thermalling_sink_mps`].
    pub fn for_scenario(sc: &Scenario) -> Self {
        let s = &sc.guidance.soar;
        let sink = if s.rules.is_ardusoar(sc.filter.kind) {
            ardusoar_thermalling_sink_mps(sc)
        } else {
            0.0
        };
        Self::new(s.trigger_mps + sink, s.trigger_s, s.trigger_tau_s)
    }
}

/// Still-air sink of ArduSoar's thermalling turn, m/s: the loiter radius
/// ([`ardusoar::LOITER_RADIUS_M`]) flown at the cruise airspeed (bank
/// `atan(V² / (g r))`), on the scenario's airframe.
pub fn ardusoar_thermalling_sink_mps(sc: &Scenario) -> f64 {
    let va = sc.aircraft.cruise_airspeed_mps;
    let bank = (va * va / (G_MPS2 * ardusoar::LOITER_RADIUS_M)).atan();
    Airframe::from_aircraft(&sc.aircraft).sink_rate_mps(va, bank)
}

#[cfg(test)]
mod tests {
    use super::*;
    use updraft_interfaces::SoarRules;

    /// 50 Hz readings of `netto(t)` for `secs` s; the events with their times.
    fn run(
        tr: &mut LiftTrigger,
        secs: f64,
        netto: impl Fn(f64) -> f64,
    ) -> Vec<(f64, TriggerEvent)> {
        let mut out = Vec::new();
        for k in 0..(secs * 50.0) as u64 {
            let t = k as f64 / 50.0;
            let e = tr.update(netto(t), k * 20_000_000);
            if e != TriggerEvent::None {
                out.push((t, e));
            }
        }
        out
    }

    #[test]
    fn a_step_of_lift_fires_once_after_the_filter_and_the_hold() {
        let mut tr = LiftTrigger::new(0.7, 2.0, 1.0);
        // Sink, then 2 m/s of lift from t = 10 s: the filter crosses 0.7 m/s after
        // τ ln(2.5 / 1.3) ≈ 0.65 s (from -0.5), the trigger fires 2 s later.
        let ev = run(&mut tr, 30.0, |t| if t < 10.0 { -0.5 } else { 2.0 });
        assert_eq!(ev.len(), 2, "{ev:?}");
        assert_eq!(ev[0].1, TriggerEvent::Rising);
        assert!((ev[0].0 - 10.66).abs() < 0.05, "{ev:?}");
        assert_eq!(ev[1].1, TriggerEvent::Fired);
        assert!((ev[1].0 - ev[0].0 - 2.0).abs() < 0.021, "{ev:?}");
    }

    #[test]
    fn a_short_gust_is_lost_and_the_trigger_rearms_below_the_threshold() {
        let mut tr = LiftTrigger::new(0.7, 2.0, 0.0);
        let ev = run(&mut tr, 20.0, |t| {
            if (5.0..6.0).contains(&t) || t >= 10.0 {
                1.0
            } else {
                0.0
            }
        });
        let kinds: Vec<TriggerEvent> = ev.iter().map(|e| e.1).collect();
        assert_eq!(
            kinds,
            [
                TriggerEvent::Rising,
                TriggerEvent::Lost,
                TriggerEvent::Rising,
                TriggerEvent::Fired
            ]
        );
        assert!((ev[3].0 - 12.0).abs() < 1e-9, "{ev:?}");
        // Below again, then above: fires again.
        let mut later = Vec::new();
        for k in 0..400u64 {
            let t_ns = 20_000_000_000 + k * 20_000_000;
            later.push(tr.update(if k < 100 { 0.0 } else { 1.0 }, t_ns));
        }
        assert_eq!(
            later.iter().filter(|e| **e == TriggerEvent::Fired).count(),
            1
        );
        assert_eq!(tr.update(f64::NAN, 99_000_000_000), TriggerEvent::None);
    }

    #[test]
    fn ardusoar_rules_raise_the_threshold_by_the_thermalling_turns_sink() {
        let mut sc = Scenario::default();
        sc.guidance.soar.rules = SoarRules::Ardusoar;
        let sink = ardusoar_thermalling_sink_mps(&sc);
        // The default airframe's sink in a 40 m turn at cruise speed: a few tenths of
        // a metre per second, more than its straight-flight minimum sink.
        let a = Airframe::from_aircraft(&sc.aircraft);
        assert!(sink > a.min_sink_rate_mps() && sink < 1.5, "{sink}");
        // 0.7 + sink - 0.05 m/s of lift does not fire; 0.7 + sink + 0.05 does.
        for (lift, fires) in [(0.7 + sink - 0.05, false), (0.7 + sink + 0.05, true)] {
            let mut tr = LiftTrigger::for_scenario(&sc);
            let ev = run(&mut tr, 10.0, |_| lift);
            assert_eq!(
                ev.contains(&(2.0, TriggerEvent::Fired)),
                fires,
                "{lift}: {ev:?}"
            );
        }
        sc.guidance.soar.rules = SoarRules::Updraft;
        let mut tr = LiftTrigger::for_scenario(&sc);
        assert!(run(&mut tr, 10.0, |_| 0.75).contains(&(2.0, TriggerEvent::Fired)));
    }
}
