//! A small synthetic run, for testing the log tools without the simulator: the aircraft
//! circles near a drifting thermal, the estimate converges onto it, and every topic gets
//! plausible, deterministic messages (noise from a fixed-seed SplitMix64).
//!
//! It is test equipment, not physics: the updraft is a Gaussian bell and the energy
//! terms are consistent only to first order.

use std::io::{Seek, Write};

use updraft_interfaces::{
    AirData, EnergyRate, GuidanceCommand, Header, Health, NavState, Particle, ParticleCloudHeader,
    PlantTruth, Scenario, ThermalEstimate, ThermalTruth, component_code, estimator_code,
    guidance_code, streams,
};

use updraft_models::G_MPS2 as G;
use updraft_models::updraft::{RBAR_SCALE, RBAR_ZETA_SLOPE, WBAR_ZETA_SLOPE};

use crate::record::ParticleCloud;
use crate::writer::{FlightLogWriter, LossReport, RecorderError, RunMetadata};

/// Every message of a synthetic run, per topic, in time order.
#[derive(Debug, Clone, Default)]
pub struct SyntheticRun {
    pub scenario: Scenario,
    pub truths: Vec<PlantTruth>,
    pub navs: Vec<NavState>,
    pub airs: Vec<AirData>,
    pub energies: Vec<EnergyRate>,
    pub estimates: Vec<ThermalEstimate>,
    pub clouds: Vec<ParticleCloud>,
    pub guidance: Vec<GuidanceCommand>,
    pub health: Vec<Health>,
}

struct Noise(u64);

impl Noise {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        streams::derive_seed(self.0, 0)
    }
    /// Uniform in [-1, 1).
    fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }
    /// Roughly standard normal (sum of uniforms).
    fn normal(&mut self) -> f64 {
        (0..6).map(|_| self.uniform()).sum::<f64>() / 2.0_f64.sqrt()
    }
}

/// A synthetic run of `duration_s` seconds (50 Hz plant, 5 Hz estimator, 1 Hz cloud
/// and health), deterministic in `seed`.
pub fn synthetic_run(duration_s: f64, seed: u64) -> SyntheticRun {
    let scenario = Scenario {
        name: "synthetic".into(),
        seed,
        duration_s,
        steady_state_start_s: (duration_s * 0.3).min(120.0),
        ..Scenario::default()
    };
    let mut noise = Noise(seed);
    let plant_hz = 50u64;
    let ticks = (duration_s * plant_hz as f64).round() as u64;
    let mass_kg = 2.5;
    let airspeed = 14.0;
    let height_m = 400.0;
    let orbit_r = 70.0;
    let mut run = SyntheticRun {
        scenario,
        ..Default::default()
    };
    // Thermal: starts 150 m north-east, drifts; strength and zi wander slowly.
    let (x0, y0, u, v) = (150.0, 120.0, 0.8, -0.5);
    // Estimate starts at the first guess and converges (time constant 25 s).
    // First-guess errors of the estimate: [x, y, u, v, zi, w*].
    let est0 = [-x0, -y0, -u, -v, -400.0, -1.1];
    let mut est = [0.0; 6];
    let mut seqs = [0u64; 8];
    let mut next = |i: usize| {
        let s = seqs[i];
        seqs[i] += 1;
        s
    };
    for tick in 0..ticks {
        let t = tick as f64 / plant_hz as f64;
        let ns = tick * 1_000_000_000 / plant_hz;
        let hdr = |seq| Header {
            sim_time_ns: ns,
            tick,
            seq,
        };
        let zi = 1400.0 + 80.0 * (t / 90.0).sin();
        let wstar = 2.6 + 0.3 * (t / 60.0).cos();
        let (xt, yt) = (x0 + u * t, y0 + v * t);
        let r2 = RBAR_SCALE
            * (height_m / zi).powf(1.0 / 3.0)
            * (1.0 - RBAR_ZETA_SLOPE * height_m / zi)
            * zi;
        let wc =
            3.0 * wstar * (height_m / zi).powf(1.0 / 3.0) * (1.0 - WBAR_ZETA_SLOPE * height_m / zi);
        // Circle around a point that chases the thermal (guidance centring).
        let (cx, cy) = (
            xt * (1.0 - (-t / 40.0).exp()),
            yt * (1.0 - (-t / 40.0).exp()),
        );
        let psi = airspeed / orbit_r * t;
        let (ax, ay) = (cx + orbit_r * psi.cos(), cy + orbit_r * psi.sin());
        let r = ((ax - xt).powi(2) + (ay - yt).powi(2)).sqrt();
        let w = wc * (-(r / r2).powi(2)).exp();
        let vel = [
            -airspeed * psi.sin() + u,
            airspeed * psi.cos() + v,
            -0.3 * w,
        ];
        let truth_thermal = ThermalTruth {
            x_m: xt,
            y_m: yt,
            u_mps: u,
            v_mps: v,
            zi_m: zi,
            wstar_mps: wstar,
            strength_gain: 1.0,
            radius_gain: 1.0,
            r2_m: r2,
            wc_mps: wc,
        };
        let mut thermals = [ThermalTruth::default(); 4];
        thermals[0] = truth_thermal;
        let drag_n = 1.6;
        let power_w = 20.0;
        let measured_w = mass_kg * G * w + 3.0 * noise.normal();
        run.truths.push(PlantTruth {
            header: hdr(next(0)),
            position_ned_m: [ax, ay, -height_m],
            velocity_ned_mps: vel,
            airspeed_mps: airspeed,
            gamma_air_rad: 0.0,
            alpha_rad: 0.08,
            roll_rad: 0.5,
            pitch_rad: 0.08,
            yaw_rad: psi + std::f64::consts::FRAC_PI_2,
            body_rates_radps: [0.0, 0.0, airspeed / orbit_r],
            body_x_accel_mps2: 0.0,
            airspeed_rate_mps2: 0.0,
            power_w,
            drag_n,
            mass_kg,
            total_energy_j: mass_kg * G * height_m + 0.5 * mass_kg * airspeed * airspeed,
            wind_ned_mps: [u, v, -w],
            gust_ned_mps: [0.0; 3],
            updraft_gradient_per_s: [0.0; 3],
            expected_energy_rate_w: mass_kg * G * w,
            nearest_thermal: 0,
            thermal_count: 1,
            thermals,
        });
        run.navs.push(NavState {
            header: hdr(next(1)),
            position_ned_m: [ax, ay, -height_m],
            velocity_ned_mps: vel,
            euler_rad: [0.5, 0.08, psi + std::f64::consts::FRAC_PI_2],
            body_rates_radps: [0.0, 0.0, airspeed / orbit_r],
        });
        run.airs.push(AirData {
            header: hdr(next(2)),
            airspeed_mps: airspeed,
            alpha_rad: 0.08,
            body_x_accel_mps2: 0.0,
            power_w,
            drag_n,
        });
        run.energies.push(EnergyRate {
            header: hdr(next(3)),
            energy_rate_w: measured_w,
            kinetic_w: 0.0,
            potential_w: measured_w - power_w + airspeed * drag_n,
            power_w,
            drag_power_w: airspeed * drag_n,
            airspeed_mps: airspeed,
            netto_mps: measured_w / (mass_kg * G),
            source_time_ns: ns,
            rejected_inputs: 0,
        });
        if tick % 10 == 0 {
            // The estimate's error against the truth decays with a 25 s time constant.
            let decay = (-t / 25.0).exp();
            let target = [xt, yt, u, v, zi, wstar];
            for ((e, tg), e0) in est.iter_mut().zip(target).zip(est0) {
                *e = tg + e0 * decay;
            }
            let wobble = 6.0 * (-t / 40.0).exp() + 1.5;
            let ex = est[0] + wobble * noise.normal();
            let ey = est[1] + wobble * noise.normal();
            let er2 = RBAR_SCALE
                * (height_m / est[4]).powf(1.0 / 3.0)
                * (1.0 - RBAR_ZETA_SLOPE * height_m / est[4])
                * est[4];
            let ewc = 3.0
                * est[5]
                * (height_m / est[4]).powf(1.0 / 3.0)
                * (1.0 - WBAR_ZETA_SLOPE * height_m / est[4]);
            let er = ((ax - ex).powi(2) + (ay - ey).powi(2)).sqrt();
            let spread = 10.0 + 150.0 * (-t / 30.0).exp();
            let mut cov = [[0.0; 6]; 6];
            cov[0][0] = spread * spread;
            cov[1][1] = spread * spread;
            cov[2][2] = 1.0;
            cov[3][3] = 1.0;
            cov[4][4] = 100.0 * 100.0;
            cov[5][5] = 0.3 * 0.3;
            let trust = (1.0 - (-t / 40.0).exp()) * 0.95;
            run.estimates.push(ThermalEstimate {
                header: hdr(next(4)),
                estimator: estimator_code::RAPF,
                particle_count: 600,
                state_mean: [ex, ey, est[2], est[3], est[4], est[5]],
                state_cov: cov,
                r2_m: er2,
                wc_mps: ewc,
                strength_w: mass_kg * G * ewc,
                strength_mps: ewc,
                predicted_energy_rate_w: mass_kg * G * ewc * (-(er / er2).powi(2)).exp(),
                measured_energy_rate_w: measured_w,
                effective_sample_size: 300.0,
                injected_fraction: 0.01,
                trust,
                locked: trust > 0.5,
                update_time_us: 0.0,
                measurements_used: 10,
                rejected_measurements: 0,
                weight_recoveries: 0,
                covariance_fallbacks: 0,
            });
            run.guidance.push(GuidanceCommand {
                header: hdr(next(5)),
                mode: if trust > 0.5 {
                    guidance_code::CENTRING
                } else {
                    guidance_code::RANDOM_PASSES
                },
                bank_cmd_rad: 0.5,
                airspeed_cmd_mps: airspeed,
                target_ne_m: [cx, cy],
                orbit_radius_m: orbit_r,
                ..Default::default()
            });
            if tick % plant_hz == 0 {
                let particles: Vec<Particle> = (0..120)
                    .map(|_| Particle {
                        x_m: ex + spread * noise.normal(),
                        y_m: ey + spread * noise.normal(),
                        u_mps: est[2] + noise.normal(),
                        v_mps: est[3] + noise.normal(),
                        zi_m: est[4] + 100.0 * noise.normal(),
                        wstar_mps: (est[5] + 0.3 * noise.normal()).max(0.1),
                        weight: 1.0 / 120.0,
                    })
                    .collect();
                let h = ParticleCloudHeader {
                    header: hdr(next(6)),
                    total_particles: 600,
                    count: particles.len() as u32,
                };
                run.clouds.push(ParticleCloud::from_parts(&h, &particles));
            }
        }
        if tick % plant_hz == 0 {
            for component in [
                component_code::SIM_PLANT,
                component_code::SENSOR_BRIDGE,
                component_code::ENERGY_ESTIMATOR,
                component_code::THERMAL_ESTIMATOR,
                component_code::SOARING_GUIDANCE,
            ] {
                run.health.push(Health {
                    header: hdr(tick / plant_hz),
                    component,
                    state: 1,
                    ticks_handled: tick,
                    rejected_inputs: 0,
                    late_inputs: 0,
                    missing_inputs: 0,
                    ..Default::default()
                });
            }
        }
    }
    run
}

impl SyntheticRun {
    /// Records the run, interleaving topics by sim time as the bench would; the wall
    /// clock is faked as 1 ms per plant tick after a fixed epoch.
    pub fn record<W: Write + Seek>(
        &self,
        w: W,
    ) -> Result<(FlightLogWriter<W>, LossReport), RecorderError> {
        let meta = RunMetadata {
            scenario_toml: self.scenario.to_toml(),
            software_version: env!("CARGO_PKG_VERSION").to_string(),
            scenario_name: self.scenario.name.clone(),
            seed: self.scenario.seed,
        };
        let mut wr = FlightLogWriter::new(w, &meta)?;
        let wall = |ns: u64| 1_700_000_000_000_000_000u64 + ns / 20;
        let (mut e, mut c, mut g, mut h) = (0, 0, 0, 0);
        for (i, truth) in self.truths.iter().enumerate() {
            let ns = truth.header.sim_time_ns;
            wr.write(truth, wall(ns))?;
            wr.write(&self.navs[i], wall(ns))?;
            wr.write(&self.airs[i], wall(ns))?;
            wr.write(&self.energies[i], wall(ns))?;
            while e < self.estimates.len() && self.estimates[e].header.sim_time_ns <= ns {
                wr.write(&self.estimates[e], wall(ns))?;
                e += 1;
            }
            while c < self.clouds.len() && self.clouds[c].header.sim_time_ns <= ns {
                wr.write(&self.clouds[c], wall(ns))?;
                c += 1;
            }
            while g < self.guidance.len() && self.guidance[g].header.sim_time_ns <= ns {
                wr.write(&self.guidance[g], wall(ns))?;
                g += 1;
            }
            while h < self.health.len() && self.health[h].header.sim_time_ns <= ns {
                wr.write(&self.health[h], wall(ns))?;
                h += 1;
            }
        }
        let report = wr.finish()?;
        Ok((wr, report))
    }

    /// The run recorded into memory: the bytes of a complete MCAP file.
    pub fn to_mcap_bytes(&self) -> Vec<u8> {
        let (wr, _) = self
            .record(std::io::Cursor::new(Vec::new()))
            .expect("writing to memory cannot fail");
        wr.into_inner()
            .expect("the writer is finished")
            .into_inner()
    }
}
