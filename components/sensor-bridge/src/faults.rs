//! The sensor faults of `[faults]` (NaN, ∞, stuck, spike, dropout bursts, clock
//! jumps), applied to what the bridge publishes.
//!
//! A window is open while the publication tick's sim time is inside one
//! (`FaultConfig::active_at`). Each tick makes the same two draws on its own stream
//! (`streams::FAULTS`), whatever is hit, so the fault pattern depends only on the tick
//! count, and a fault-free scenario draws nothing from the sensor noise stream that
//! it did not draw before.

use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;
use updraft_interfaces::{AirData, FaultChannel, FaultConfig, FaultKind, NavState};

use crate::SensorOutput;

/// Applies the scenario's sensor fault and counts the messages it altered or dropped.
#[derive(Debug, Clone)]
pub struct FaultInjector {
    cfg: FaultConfig,
    rng: Pcg64Mcg,
    /// The channel's value when the window opened (`stuck`), one per axis.
    held: Option<[f64; 3]>,
    injected: u64,
}

impl FaultInjector {
    /// `seed` is `streams::derive_seed(scenario.seed, streams::FAULTS)`.
    pub fn new(cfg: &FaultConfig, seed: u64) -> Self {
        Self {
            cfg: cfg.clone(),
            rng: Pcg64Mcg::seed_from_u64(seed),
            held: None,
            injected: 0,
        }
    }

    /// Messages altered or dropped so far.
    pub fn injected(&self) -> u64 {
        self.injected
    }

    /// Applies the fault of the tick published at sim time `t_ns` to `out`.
    pub fn apply(&mut self, t_ns: u64, out: &mut SensorOutput) {
        let c = &self.cfg;
        if !c.kind.is_sensor_fault() {
            return;
        }
        let hit_nav = self.rng.random::<f64>() < c.probability;
        let hit_air = self.rng.random::<f64>() < c.probability;
        if !c.active_at(t_ns) {
            self.held = None;
            return;
        }
        match c.kind {
            FaultKind::Dropout => {
                if hit_nav && out.nav.take().is_some() {
                    self.injected += 1;
                }
                if hit_air && out.air.take().is_some() {
                    self.injected += 1;
                }
            }
            FaultKind::ClockJump => {
                let shift = |t: u64| -> u64 {
                    let s = t as f64 + c.clock_jump_s * 1e9;
                    s.clamp(0.0, u64::MAX as f64) as u64
                };
                if let Some(n) = &mut out.nav {
                    n.header.sim_time_ns = shift(n.header.sim_time_ns);
                    self.injected += 1;
                }
                if let Some(a) = &mut out.air {
                    a.header.sim_time_ns = shift(a.header.sim_time_ns);
                    self.injected += 1;
                }
            }
            FaultKind::Nan | FaultKind::Inf | FaultKind::Stuck | FaultKind::Spike => {
                let on_nav = matches!(
                    c.channel,
                    FaultChannel::VerticalSpeed | FaultChannel::Position
                );
                let hit = if c.kind == FaultKind::Stuck {
                    true
                } else if on_nav {
                    hit_nav
                } else {
                    hit_air
                };
                let values = match (on_nav, &mut out.nav, &mut out.air) {
                    (true, Some(n), _) => channel_of_nav(c.channel, n),
                    (false, _, Some(a)) => channel_of_air(c.channel, a),
                    _ => return,
                };
                if !hit {
                    return;
                }
                let held = *self.held.get_or_insert_with(|| {
                    let mut h = [0.0; 3];
                    for (h, v) in h.iter_mut().zip(&values) {
                        *h = **v;
                    }
                    h
                });
                for (i, v) in values.into_iter().enumerate() {
                    *v = match c.kind {
                        FaultKind::Nan => f64::NAN,
                        FaultKind::Inf => f64::INFINITY,
                        FaultKind::Stuck => held[i],
                        _ => *v + c.spike,
                    };
                }
                self.injected += 1;
            }
            FaultKind::None | FaultKind::Hang | FaultKind::Restart => {}
        }
    }
}

/// The values of `channel` in a `NavState` (one, or the three axes).
fn channel_of_nav(channel: FaultChannel, n: &mut NavState) -> Vec<&mut f64> {
    match channel {
        FaultChannel::Position => n.position_ned_m.iter_mut().collect(),
        _ => vec![&mut n.velocity_ned_mps[2]],
    }
}

/// The value of `channel` in an `AirData`.
fn channel_of_air(channel: FaultChannel, a: &mut AirData) -> Vec<&mut f64> {
    match channel {
        FaultChannel::Airspeed => vec![&mut a.airspeed_mps],
        FaultChannel::Accel => vec![&mut a.body_x_accel_mps2],
        _ => vec![&mut a.power_w],
    }
}
