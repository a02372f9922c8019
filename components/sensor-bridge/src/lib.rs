//! Sensor bridge: the plant's truth turned into what the flight computer sees.
//!
//! A plain seeded core ([`SensorBridge`]): every tick it takes the tick's
//! [`PlantTruth`] and returns a [`NavState`] (autopilot pose: GNSS/baro position,
//! ground velocity, attitude, body rates) and an [`AirData`] (pitot airspeed, vane
//! angle of attack, body-x accelerometer, propulsion power, on-board drag model), each
//! possibly dropped. Figures come from `sensors` in the scenario (the `ideal` preset —
//! the paper: no noise, no latency, no dropouts — or `realistic`, each figure
//! overridable; see [`SensorFigures`]).
//!
//! Error model, per message:
//! - white Gaussian noise of the stated σ on each channel (position north/east share
//!   `position_sigma_m`, down uses `altitude_sigma_m`; velocity north/east
//!   `velocity_sigma_mps`, down `vertical_speed_sigma_mps`; roll, pitch, yaw and the
//!   angle of attack `attitude_sigma_deg`); body rates are passed through;
//! - power: `P (1 + N(0, power_error_frac²))`;
//! - drag: the on-board drag model is the true polar off by a fixed relative bias
//!   `drag_model_error_frac` for the whole run: `D (1 + bias)`;
//! - latency: the messages published at tick k carry the truth of tick
//!   `k − latency_ticks` (nothing is published before that tick exists);
//!   `header.sim_time_ns` is the time of the data (the measurement instant),
//!   `header.tick` is the tick of publication;
//! - dropouts: each of the two messages is independently lost with
//!   `dropout_probability`.
//!
//! Faults (`[faults]`, off by default): [`faults::FaultInjector`] alters or drops the
//! published messages inside the fault windows; [`SensorBridge::faults_injected`]
//! counts them.
//!
//! Determinism: the same number of random draws is made every tick, whatever is
//! dropped, so the stream (and every later figure) depends only on the tick count.

pub mod faults;

use std::collections::VecDeque;

use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, StandardNormal};
use rand_pcg::Pcg64Mcg;
use updraft_interfaces::{AirData, Header, NavState, PlantTruth, Scenario, SensorFigures};

/// What the bridge publishes in one tick.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SensorOutput {
    pub nav: Option<NavState>,
    pub air: Option<AirData>,
}

/// What the bridge keeps of a truth while it waits out the latency (the fields it
/// measures: a ~200 B copy instead of the whole ~700 B `PlantTruth`).
#[derive(Debug, Clone, Copy)]
struct Sensed {
    sim_time_ns: u64,
    position_ned_m: [f64; 3],
    velocity_ned_mps: [f64; 3],
    roll_rad: f64,
    pitch_rad: f64,
    yaw_rad: f64,
    body_rates_radps: [f64; 3],
    airspeed_mps: f64,
    alpha_rad: f64,
    body_x_accel_mps2: f64,
    power_w: f64,
    drag_n: f64,
}

impl Sensed {
    fn of(t: &PlantTruth) -> Self {
        Self {
            sim_time_ns: t.header.sim_time_ns,
            position_ned_m: t.position_ned_m,
            velocity_ned_mps: t.velocity_ned_mps,
            roll_rad: t.roll_rad,
            pitch_rad: t.pitch_rad,
            yaw_rad: t.yaw_rad,
            body_rates_radps: t.body_rates_radps,
            airspeed_mps: t.airspeed_mps,
            alpha_rad: t.alpha_rad,
            body_x_accel_mps2: t.body_x_accel_mps2,
            power_w: t.power_w,
            drag_n: t.drag_n,
        }
    }
}

/// The sensor-bridge core.
#[derive(Debug, Clone)]
pub struct SensorBridge {
    figures: SensorFigures,
    rng: Pcg64Mcg,
    /// Truths waiting out the latency, oldest first.
    queue: VecDeque<Sensed>,
    nav_seq: u64,
    air_seq: u64,
    dropped_nav: u64,
    dropped_air: u64,
    rejected_inputs: u64,
    faults: faults::FaultInjector,
}

impl SensorBridge {
    /// Builds the core from the scenario; `seed` is
    /// `streams::derive_seed(scenario.seed, streams::SENSORS)`.
    pub fn new(scenario: &Scenario, seed: u64) -> Self {
        let mut b = Self::with_figures(scenario.sensors.figures(), seed);
        b.faults = faults::FaultInjector::new(
            &scenario.faults,
            updraft_interfaces::streams::derive_seed(
                scenario.seed,
                updraft_interfaces::streams::FAULTS,
            ),
        );
        b
    }

    /// Builds the core from explicit figures.
    pub fn with_figures(figures: SensorFigures, seed: u64) -> Self {
        Self {
            figures,
            rng: Pcg64Mcg::seed_from_u64(seed),
            queue: VecDeque::with_capacity(figures.latency_ticks as usize + 1),
            nav_seq: 0,
            air_seq: 0,
            dropped_nav: 0,
            dropped_air: 0,
            rejected_inputs: 0,
            faults: faults::FaultInjector::new(&Default::default(), 0),
        }
    }

    /// The figures in use.
    pub fn figures(&self) -> &SensorFigures {
        &self.figures
    }

    /// Messages dropped so far: (nav, air).
    pub fn dropped(&self) -> (u64, u64) {
        (self.dropped_nav, self.dropped_air)
    }

    /// Messages the scenario's fault altered or dropped so far.
    pub fn faults_injected(&self) -> u64 {
        self.faults.injected()
    }

    /// Truths rejected so far (non-finite values).
    pub fn rejected_inputs(&self) -> u64 {
        self.rejected_inputs
    }

    /// Handles the truth of one tick; returns what is published at that tick.
    pub fn step(&mut self, truth: &PlantTruth) -> SensorOutput {
        let mut out = self.sense(truth);
        self.faults.apply(truth.header.sim_time_ns, &mut out);
        // Each topic's sequence counts what is published (a fault's dropout is not a
        // lost message).
        if let Some(n) = &mut out.nav {
            n.header.seq = self.nav_seq;
            self.nav_seq += 1;
        }
        if let Some(a) = &mut out.air {
            a.header.seq = self.air_seq;
            self.air_seq += 1;
        }
        out
    }

    /// The tick's messages before any injected fault.
    fn sense(&mut self, truth: &PlantTruth) -> SensorOutput {
        let f = self.figures;
        // Draw every tick's random numbers up front so the stream never depends on
        // which messages are dropped or rejected.
        let mut n = [0.0f64; 13];
        for v in n.iter_mut() {
            *v = StandardNormal.sample(&mut self.rng);
        }
        let drop_nav = self.rng.random::<f64>() < f.dropout_probability;
        let drop_air = self.rng.random::<f64>() < f.dropout_probability;
        let publish_tick = truth.header.tick;

        let finite = truth.position_ned_m.iter().all(|v| v.is_finite())
            && truth.velocity_ned_mps.iter().all(|v| v.is_finite())
            && [
                truth.airspeed_mps,
                truth.alpha_rad,
                truth.roll_rad,
                truth.pitch_rad,
                truth.yaw_rad,
                truth.body_x_accel_mps2,
                truth.power_w,
                truth.drag_n,
            ]
            .iter()
            .all(|v| v.is_finite());
        if finite {
            self.queue.push_back(Sensed::of(truth));
        } else {
            self.rejected_inputs += 1;
        }
        if self.queue.len() <= f.latency_ticks as usize {
            return SensorOutput::default();
        }
        let Some(src) = self.queue.pop_front() else {
            return SensorOutput::default();
        };
        let att = f.attitude_sigma_deg.to_radians();
        let mut out = SensorOutput::default();
        if drop_nav {
            self.dropped_nav += 1;
        } else {
            let header = Header {
                sim_time_ns: src.sim_time_ns,
                tick: publish_tick,
                seq: 0, // numbered in `step`, after the faults
            };
            out.nav = Some(NavState {
                header,
                position_ned_m: [
                    src.position_ned_m[0] + f.position_sigma_m * n[0],
                    src.position_ned_m[1] + f.position_sigma_m * n[1],
                    src.position_ned_m[2] + f.altitude_sigma_m * n[2],
                ],
                velocity_ned_mps: [
                    src.velocity_ned_mps[0] + f.velocity_sigma_mps * n[3],
                    src.velocity_ned_mps[1] + f.velocity_sigma_mps * n[4],
                    src.velocity_ned_mps[2] + f.vertical_speed_sigma_mps * n[5],
                ],
                euler_rad: [
                    src.roll_rad + att * n[6],
                    src.pitch_rad + att * n[7],
                    src.yaw_rad + att * n[8],
                ],
                body_rates_radps: src.body_rates_radps,
            });
        }
        if drop_air {
            self.dropped_air += 1;
        } else {
            let header = Header {
                sim_time_ns: src.sim_time_ns,
                tick: publish_tick,
                seq: 0, // numbered in `step`, after the faults
            };
            out.air = Some(AirData {
                header,
                airspeed_mps: src.airspeed_mps + f.airspeed_sigma_mps * n[9],
                alpha_rad: src.alpha_rad + att * n[10],
                body_x_accel_mps2: src.body_x_accel_mps2 + f.accel_sigma_mps2 * n[11],
                power_w: (src.power_w * (1.0 + f.power_error_frac * n[12])).max(0.0),
                drag_n: src.drag_n * (1.0 + f.drag_model_error_frac),
            });
        }
        out
    }
}

impl updraft_interfaces::Component for SensorBridge {
    /// The plant truth of the tick.
    type Input<'a> = &'a PlantTruth;
    type Output = SensorOutput;
    type Error = std::convert::Infallible;

    fn from_scenario(scenario: &Scenario) -> Result<Self, Self::Error> {
        let seed = updraft_interfaces::streams::derive_seed(
            scenario.seed,
            updraft_interfaces::streams::SENSORS,
        );
        Ok(SensorBridge::new(scenario, seed))
    }
    /// The bridge stamps its messages from the truth: `tick` is not read.
    fn step(&mut self, _tick: updraft_interfaces::Tick, truth: &PlantTruth) -> SensorOutput {
        SensorBridge::step(self, truth)
    }
    fn rejected_inputs(&self) -> u64 {
        SensorBridge::rejected_inputs(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use updraft_interfaces::{SensorConfig, SensorPreset};

    fn truth(tick: u64) -> PlantTruth {
        PlantTruth {
            header: Header {
                sim_time_ns: tick * 20_000_000,
                tick,
                seq: tick,
            },
            position_ned_m: [tick as f64, 2.0, -300.0],
            velocity_ned_mps: [12.0, 0.0, 0.5],
            airspeed_mps: 12.0,
            alpha_rad: 0.08,
            pitch_rad: 0.04,
            body_x_accel_mps2: 0.3,
            power_w: 20.0,
            drag_n: 1.4,
            ..Default::default()
        }
    }

    #[test]
    fn ideal_passes_truth_through() {
        let mut b = SensorBridge::new(&Scenario::default(), 3);
        let t = truth(5);
        let o = b.step(&t);
        let nav = o.nav.unwrap();
        let air = o.air.unwrap();
        assert_eq!(nav.position_ned_m, t.position_ned_m);
        assert_eq!(nav.velocity_ned_mps, t.velocity_ned_mps);
        assert_eq!(nav.euler_rad, [t.roll_rad, t.pitch_rad, t.yaw_rad]);
        assert_eq!(air.airspeed_mps, 12.0);
        assert_eq!(air.body_x_accel_mps2, 0.3);
        assert_eq!(air.power_w, 20.0);
        assert_eq!(air.drag_n, 1.4);
        assert_eq!(nav.header.tick, t.header.tick);
        assert_eq!(nav.header.sim_time_ns, t.header.sim_time_ns);
        assert_eq!((nav.header.seq, air.header.seq), (0, 0));
    }

    #[test]
    fn latency_delays_the_data_not_the_publication() {
        let mut f = SensorFigures::IDEAL;
        f.latency_ticks = 2;
        let mut b = SensorBridge::with_figures(f, 1);
        assert_eq!(b.step(&truth(0)), SensorOutput::default());
        assert_eq!(b.step(&truth(1)), SensorOutput::default());
        let o = b.step(&truth(2));
        let nav = o.nav.unwrap();
        assert_eq!(nav.header.tick, 2);
        assert_eq!(nav.header.sim_time_ns, 0);
        assert_eq!(nav.header.seq, 0);
        assert_eq!(nav.position_ned_m[0], 0.0);
    }

    #[test]
    fn realistic_noise_has_its_stated_sigma_and_dropouts_their_rate() {
        let s = Scenario {
            sensors: SensorConfig {
                preset: SensorPreset::Realistic,
                latency_ticks: Some(0),
                ..Default::default()
            },
            ..Default::default()
        };
        let mut b = SensorBridge::new(&s, 11);
        let n = 40_000u64;
        let (mut s1, mut s2, mut got) = (0.0, 0.0, 0u64);
        for k in 0..n {
            let t = truth(k);
            if let Some(a) = b.step(&t).air {
                let e = a.airspeed_mps - 12.0;
                s1 += e;
                s2 += e * e;
                got += 1;
                assert!((a.drag_n - 1.4 * 1.05).abs() < 1e-12);
            }
        }
        let mean = s1 / got as f64;
        let sd = (s2 / got as f64 - mean * mean).sqrt();
        assert!((sd - 0.3).abs() < 0.01, "airspeed σ {sd}");
        assert!(mean.abs() < 0.01, "airspeed bias {mean}");
        let rate = 1.0 - got as f64 / n as f64;
        assert!((rate - 0.01).abs() < 0.003, "dropout rate {rate}");
        assert_eq!(b.dropped().1, n - got);
    }

    #[test]
    fn non_finite_truth_is_rejected() {
        let mut b = SensorBridge::new(&Scenario::default(), 1);
        let mut t = truth(0);
        t.airspeed_mps = f64::NAN;
        assert_eq!(b.step(&t), SensorOutput::default());
        assert_eq!(b.rejected_inputs(), 1);
        assert!(b.step(&truth(1)).nav.is_some());
    }

    #[test]
    fn same_seed_same_stream() {
        let s = Scenario {
            sensors: SensorConfig {
                preset: SensorPreset::Realistic,
                ..Default::default()
            },
            ..Default::default()
        };
        let mut a = SensorBridge::new(&s, 9);
        let mut b = SensorBridge::new(&s, 9);
        for k in 0..500 {
            assert_eq!(a.step(&truth(k)), b.step(&truth(k)));
        }
    }

    fn with_fault(kind: updraft_interfaces::FaultKind) -> Scenario {
        let mut s = Scenario::default();
        s.faults.kind = kind;
        s.faults.start_s = 1.0;
        s.faults.duration_s = 0.5;
        s
    }

    /// Ticks 0..150 (3 s at 50 Hz) through a bridge built from `s`.
    fn outputs(s: &Scenario) -> (Vec<SensorOutput>, u64) {
        let mut b = SensorBridge::new(s, 4);
        let out = (0..150).map(|k| b.step(&truth(k))).collect();
        (out, b.faults_injected())
    }

    #[test]
    fn channel_faults_hit_only_their_window_and_channel() {
        use updraft_interfaces::FaultKind::*;
        let (clean, n0) = outputs(&Scenario::default());
        assert_eq!(n0, 0);
        for kind in [Nan, Inf, Stuck, Spike] {
            let (out, n) = outputs(&with_fault(kind));
            // Ticks 50..75 are [1 s, 1.5 s): 25 vario readings.
            assert_eq!(n, 25, "{kind}");
            for (k, (o, c)) in out.iter().zip(&clean).enumerate() {
                let (vz, cz) = (
                    o.nav.unwrap().velocity_ned_mps[2],
                    c.nav.unwrap().velocity_ned_mps[2],
                );
                assert_eq!(o.air, c.air, "{kind}: air data untouched");
                if !(50..75).contains(&k) {
                    assert_eq!(o, c, "{kind} at tick {k}");
                    continue;
                }
                match kind {
                    Nan => assert!(vz.is_nan()),
                    Inf => assert_eq!(vz, f64::INFINITY),
                    Stuck => assert_eq!(vz, clean[50].nav.unwrap().velocity_ned_mps[2]),
                    _ => assert_eq!(vz, cz + 5.0),
                }
            }
        }
    }

    #[test]
    fn dropout_bursts_and_clock_jumps() {
        use updraft_interfaces::FaultKind::*;
        let (clean, _) = outputs(&Scenario::default());
        let (out, n) = outputs(&with_fault(Dropout));
        assert_eq!(n, 50);
        assert!(
            out[50..75]
                .iter()
                .all(|o| o.nav.is_none() && o.air.is_none())
        );
        // The same data after the burst; the sequences count what was published (25
        // fewer of each), so the recorder sees no loss.
        let (mut nav, mut air) = (out[75].nav.unwrap(), out[75].air.unwrap());
        assert_eq!((nav.header.seq, air.header.seq), (50, 50));
        nav.header.seq = 75;
        air.header.seq = 75;
        assert_eq!((Some(nav), Some(air)), (clean[75].nav, clean[75].air));
        let (out, n) = outputs(&with_fault(ClockJump));
        assert_eq!(n, 50);
        let t = |o: &SensorOutput| o.nav.unwrap().header.sim_time_ns;
        // One second back, clamped at 0.
        assert_eq!(t(&out[60]), t(&clean[60]) - 1_000_000_000);
        assert_eq!(t(&out[50]), 0);
        assert_eq!(out[60].air.unwrap().header.sim_time_ns, t(&out[60]));
        assert_eq!(out[75], clean[75]);
    }

    #[test]
    fn a_partial_fault_is_seeded_and_leaves_the_noise_alone() {
        let mut s = with_fault(updraft_interfaces::FaultKind::Spike);
        s.faults.probability = 0.5;
        s.faults.duration_s = 100.0;
        s.sensors.preset = SensorPreset::Realistic;
        let (a, na) = outputs(&s);
        let (b, nb) = outputs(&s);
        assert_eq!((a, na), (b.clone(), nb));
        // About half of the 100 vario readings from tick 50 on (nav dropouts aside).
        assert!((35..=65).contains(&nb), "{nb}");
        // The sensor noise stream is the fault-free one.
        s.faults.kind = updraft_interfaces::FaultKind::None;
        let (clean, _) = outputs(&s);
        assert_eq!(b[..50], clean[..50]);
        assert_eq!(b[60].air, clean[60].air);
    }
}
