//! The thermal-estimator process: at tick `k`, if an `EnergyRate` was published, that
//! rate and the `NavState` of tick `k` in; a `ThermalEstimate` out when the estimator
//! updated (whichever estimator `filter.kind` names, built by the one registry). A
//! particle filter also publishes its decimated particle cloud on the slice topic,
//! after an update, at most at `cloud_hz`.

use updraft_estimators::Estimator;
use updraft_interfaces::{
    Component, EnergyRate, NavState, Particle, ParticleCloudHeader, ThermalEstimate, Topic,
    TopicCounts, component,
};
use updraft_runtime::shell::{Ending, ProcessConfig, Shell, Stage, TickIn, run_stage};
use updraft_runtime::{CloudOut, ComponentId, In, Out, RuntimeError, qos};

/// Particle-cloud rate unless told otherwise, Hz of sim time.
pub const DEFAULT_CLOUD_HZ: f64 = 1.0;
/// Particles kept in the decimated cloud unless told otherwise.
pub const DEFAULT_CLOUD_PARTICLES: usize = 200;

struct EstimatorStage {
    core: Estimator,
    nav_in: In<NavState>,
    rate_in: In<EnergyRate>,
    estimate_out: Out<ThermalEstimate>,
    cloud_out: Option<CloudOut>,
    /// Sim time between clouds, ns.
    cloud_period_ns: u64,
    next_cloud_ns: u64,
    cloud_particles: usize,
    cloud_seq: u64,
    cloud: Vec<Particle>,
    /// `filter.reset_gap_s`, for the message of a fresh start.
    reset_gap_s: f64,
    /// `faults.kind = "restart"`: the ticks this process crashes at.
    crashes: Option<updraft_interfaces::RestartPlan>,
}

impl Stage for EstimatorStage {
    const ID: ComponentId = ComponentId::ThermalEstimator;

    fn drain(&mut self) -> Result<(), RuntimeError> {
        self.nav_in.drain()?;
        self.rate_in.drain()?;
        Ok(())
    }

    fn handle(&mut self, t: &TickIn, published: &mut TopicCounts) -> Result<(), RuntimeError> {
        if self.crashes.as_ref().is_some_and(|p| p.down(t.tick)) {
            // The injected crash: gone at once, the ports left as a killed process
            // leaves them; `updraft run` starts a new process for the ticks after
            // the window.
            use std::io::Write as _;
            let line = format!(
                "thermal-estimator: fault injected: crashing at tick {} ({:.2} s)\n",
                t.tick,
                t.sim_time_ns as f64 * 1e-9
            );
            let _ = std::io::stderr().write_all(line.as_bytes());
            std::process::exit(updraft_interfaces::faults::EXIT_INJECTED_CRASH);
        }
        // A restarted process may hold what was published for its predecessor's
        // down ticks: never this tick's.
        self.nav_in.drop_before(t.tick, |m| m.header.tick);
        self.rate_in.drop_before(t.tick, |m| m.header.tick);
        let nav = t.take(&mut self.nav_in, ComponentId::SensorBridge)?;
        let rate = t.take(&mut self.rate_in, ComponentId::EnergyEstimator)?;
        let tick = t.core_tick();
        let resets = self.core.gap_resets();
        let estimate = self.core.step(tick, (rate.as_ref(), nav.as_ref()));
        if self.core.gap_resets() > resets {
            // One write: a line split over several interleaves with the others'.
            use std::io::Write as _;
            let line = format!(
                "thermal-estimator: fresh start at {:.2} s: no measurement for more than \
                 filter.reset_gap_s ({} s)\n",
                t.sim_time_ns as f64 * 1e-9,
                self.reset_gap_s
            );
            let _ = std::io::stderr().write_all(line.as_bytes());
        }
        let Some(estimate) = estimate else {
            return Ok(());
        };
        self.estimate_out.send(&estimate, published)?;
        if let Some(cloud_out) = &self.cloud_out
            && t.sim_time_ns >= self.next_cloud_ns
        {
            self.core.cloud(self.cloud_particles, &mut self.cloud);
            let header = ParticleCloudHeader {
                header: updraft_interfaces::Header {
                    sim_time_ns: t.sim_time_ns,
                    tick: t.tick,
                    seq: self.cloud_seq,
                },
                total_particles: self.core.particle_count() as u32,
                count: self.cloud.len() as u32,
            };
            cloud_out.send(&header, &self.cloud, published)?;
            self.cloud_seq += 1;
            self.next_cloud_ns = t.sim_time_ns.saturating_add(self.cloud_period_ns);
        }
        Ok(())
    }

    fn rejected_inputs(&self) -> u64 {
        self.core.rejected_inputs()
    }

    fn fault_counts(&self) -> updraft_runtime::shell::FaultCounts {
        // A process that took over from a crashed one (its core is `after_crash`)
        // counts that one crash: its Health counts are its own, and the log's reader
        // adds the processes up.
        let crash = self.core.fault_restarts().min(1);
        updraft_runtime::shell::FaultCounts {
            faults_injected: crash,
            restarts: crash + self.core.gap_resets(),
            ..Default::default()
        }
    }
}

/// The period of the cloud in sim ns, or an error if the rate would overrun its
/// subscriber buffers (at most one cloud per `qos::CLOUD_MIN_INTERVAL_TICKS` ticks).
pub fn cloud_period_ns(cloud_hz: f64, plant_hz: f64) -> Result<Option<u64>, RuntimeError> {
    if cloud_hz == 0.0 {
        return Ok(None);
    }
    let max_hz = plant_hz / qos::CLOUD_MIN_INTERVAL_TICKS as f64;
    if !cloud_hz.is_finite() || cloud_hz < 0.0 || cloud_hz > max_hz {
        return Err(RuntimeError::Config(format!(
            "--cloud-hz must be in [0, {max_hz}] (plant rate / {}), got {cloud_hz}",
            qos::CLOUD_MIN_INTERVAL_TICKS
        )));
    }
    Ok(Some((1e9 / cloud_hz).round() as u64))
}

pub fn run(cfg: &ProcessConfig) -> Result<Ending, RuntimeError> {
    let s = &cfg.scenario;
    let period = cloud_period_ns(cfg.cloud_hz, s.clock.plant_hz)?;
    if cfg.cloud_particles == 0 || cfg.cloud_particles > qos::CLOUD_MAX_PARTICLES {
        return Err(RuntimeError::Config(format!(
            "--cloud-particles must be in [1, {}], got {}",
            qos::CLOUD_MAX_PARTICLES,
            cfg.cloud_particles
        )));
    }
    let shell = Shell::open::<EstimatorStage>(cfg)?;
    let core: Estimator = match cfg.restarted {
        0 => component::build(s),
        n => {
            eprintln!(
                "thermal-estimator: restarted after crash {n}: handling the ticks from {}",
                shell.first_tick()
            );
            Estimator::after_crash(s, n)
        }
    };
    // Only an estimator with particles has a cloud to publish.
    let period = period.filter(|_| core.particle_count() > 0);
    let mut stage = EstimatorStage {
        core,
        nav_in: shell.bus.subscriber(Topic::NavState)?,
        rate_in: shell.bus.subscriber(Topic::EnergyRate)?,
        estimate_out: shell.bus.publisher(Topic::ThermalEstimate)?,
        cloud_out: match period {
            Some(_) => Some(shell.bus.cloud_publisher()?),
            None => None,
        },
        cloud_period_ns: period.unwrap_or(u64::MAX),
        next_cloud_ns: 0,
        cloud_particles: cfg.cloud_particles,
        cloud_seq: 0,
        cloud: Vec::with_capacity(cfg.cloud_particles),
        reset_gap_s: s.filter.reset_gap_s,
        crashes: updraft_interfaces::RestartPlan::of(s),
    };
    run_stage(shell, &mut stage)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cloud_rate_is_bounded_by_the_buffers() {
        assert_eq!(cloud_period_ns(1.0, 50.0).unwrap(), Some(1_000_000_000));
        assert_eq!(cloud_period_ns(0.0, 50.0).unwrap(), None);
        assert!(cloud_period_ns(50.0, 50.0).is_err());
        assert!(cloud_period_ns(f64::NAN, 50.0).is_err());
    }
}
