//! The flight-recorder process: every topic to MCAP (the `updraft_flight_recorder`
//! core, `FlightLogWriter`, unchanged).
//!
//! It is part of the lockstep barrier: it handles tick `t` once every other component
//! has acknowledged `t`, writes exactly the messages their acks announce (in pipeline
//! order, so the file's order is deterministic too), then acknowledges `t` itself. The
//! plant may run at most `d + RECORDER_WINDOW_TICKS` ticks ahead of it, so no buffer
//! ever overflows; the writer still accounts for every message by sequence number and
//! writes the loss counts into the file. On SIGINT/SIGTERM or a shutdown request it
//! writes what has arrived and finishes the file (summary and index).

use std::fs::File;
use std::io::BufWriter;
use std::path::PathBuf;

use updraft_flight_recorder::{FlightLogWriter, LossReport, Recordable, RunMetadata};
use updraft_interfaces::{
    AirData, EnergyRate, GuidanceCommand, Health, NavState, PlantTruth, ThermalEstimate, Topic,
    TopicCounts, component_code,
};
use updraft_runtime::shell::{Ending, ProcessConfig, Shell, Stage, TickIn, run_stage};
use updraft_runtime::{CloudIn, ComponentId, In, RuntimeError, wall_time_ns};

type Writer = FlightLogWriter<BufWriter<File>>;

struct Recorder {
    writer: Writer,
    truth: In<PlantTruth>,
    nav: In<NavState>,
    air: In<AirData>,
    energy: In<EnergyRate>,
    estimate: In<ThermalEstimate>,
    cloud: CloudIn,
    command: In<GuidanceCommand>,
    health: In<Health>,
    /// Messages an ack announced that were not there (overwritten: never in lockstep).
    missing: u64,
}

fn werr(e: impl std::fmt::Display) -> RuntimeError {
    RuntimeError::Component(format!("flight-recorder: {e}"))
}

impl Recorder {
    fn write_n<T>(
        writer: &mut Writer,
        port: &mut In<T>,
        n: u32,
        publish_time_ns: u64,
        missing: &mut u64,
    ) -> Result<(), RuntimeError>
    where
        T: Recordable + std::fmt::Debug + Copy + updraft_interfaces::ZeroCopySend + 'static,
    {
        for _ in 0..n {
            match port.queue().pop_front() {
                Some(m) => {
                    writer.write(&m, publish_time_ns).map_err(werr)?;
                }
                None => *missing += 1,
            }
        }
        Ok(())
    }

    fn drop_own_health(&mut self) {
        // Its own Health comes back through its subscriber; it is recorded where it
        // is made ([`Stage::own_health`]), so the file order is deterministic.
        self.health
            .queue()
            .retain(|h| h.component != component_code::FLIGHT_RECORDER);
    }

    /// Writes whatever is still queued (a run stopped mid-tick), in topic order.
    fn write_leftovers(&mut self) -> Result<(), RuntimeError> {
        let _ = self.drain();
        let now = wall_time_ns();
        let mut none = 0;
        let w = &mut self.writer;
        let n = |q: usize| q as u32;
        let c = n(self.truth.queue().len());
        Self::write_n(w, &mut self.truth, c, now, &mut none)?;
        let c = n(self.nav.queue().len());
        Self::write_n(w, &mut self.nav, c, now, &mut none)?;
        let c = n(self.air.queue().len());
        Self::write_n(w, &mut self.air, c, now, &mut none)?;
        let c = n(self.energy.queue().len());
        Self::write_n(w, &mut self.energy, c, now, &mut none)?;
        let c = n(self.estimate.queue().len());
        Self::write_n(w, &mut self.estimate, c, now, &mut none)?;
        while let Some((h, p)) = self.cloud.queue().pop_front() {
            w.write_particle_cloud(&h, &p, now).map_err(werr)?;
        }
        let c = n(self.command.queue().len());
        Self::write_n(w, &mut self.command, c, now, &mut none)?;
        let c = n(self.health.queue().len());
        Self::write_n(w, &mut self.health, c, now, &mut none)?;
        Ok(())
    }
}

impl Stage for Recorder {
    const ID: ComponentId = ComponentId::FlightRecorder;

    fn drain(&mut self) -> Result<(), RuntimeError> {
        self.truth.drain()?;
        self.nav.drain()?;
        self.air.drain()?;
        self.energy.drain()?;
        self.estimate.drain()?;
        self.cloud.drain()?;
        self.command.drain()?;
        self.health.drain()?;
        self.drop_own_health();
        Ok(())
    }

    fn handle(&mut self, t: &TickIn, _published: &mut TopicCounts) -> Result<(), RuntimeError> {
        for (ack, from) in t.acks.iter().zip(Self::ID.upstream()) {
            let p = &ack.published;
            let time = ack.wall_time_ns;
            let w = &mut self.writer;
            let m = &mut self.missing;
            Self::write_n(w, &mut self.truth, p[Topic::PlantTruth], time, m)?;
            Self::write_n(w, &mut self.nav, p[Topic::NavState], time, m)?;
            Self::write_n(w, &mut self.air, p[Topic::AirData], time, m)?;
            Self::write_n(w, &mut self.energy, p[Topic::EnergyRate], time, m)?;
            Self::write_n(w, &mut self.estimate, p[Topic::ThermalEstimate], time, m)?;
            for _ in 0..p[Topic::ParticleCloud] {
                match self.cloud.queue().pop_front() {
                    Some((h, parts)) => {
                        w.write_particle_cloud(&h, &parts, time).map_err(werr)?;
                    }
                    None => *m += 1,
                }
            }
            Self::write_n(w, &mut self.command, p[Topic::GuidanceCommand], time, m)?;
            // Health shares one topic between every component: take this one's.
            let code = from.code();
            for _ in 0..p[Topic::Health] {
                let q = self.health.queue();
                match q.iter().position(|h| h.component == code) {
                    Some(i) => {
                        let h = q.remove(i).expect("index found above");
                        w.write(&h, time).map_err(werr)?;
                    }
                    None => *m += 1,
                }
            }
        }
        Ok(())
    }

    /// The recorder validates nothing: it records what it gets.
    fn rejected_inputs(&self) -> u64 {
        0
    }

    fn missing_inputs(&self) -> u64 {
        self.missing
    }

    fn own_health(&mut self, h: &Health) -> Result<(), RuntimeError> {
        self.writer.write(h, wall_time_ns()).map_err(werr)?;
        Ok(())
    }
}

/// Prints the loss report when anything was lost.
fn report_losses(r: &LossReport, missing: u64) {
    let total = r.total();
    if !total.is_clean() || missing > 0 {
        eprintln!(
            "flight-recorder: messages lost: {} (announced but missing: {missing}); per topic:",
            total.lost
        );
        for (topic, c) in &r.per_topic {
            if !c.is_clean() {
                eprintln!("  {topic}: {c:?}");
            }
        }
    }
}

pub fn run(cfg: &ProcessConfig) -> Result<Ending, RuntimeError> {
    let s = &cfg.scenario;
    let path: PathBuf = cfg
        .out
        .clone()
        .ok_or_else(|| RuntimeError::Config("flight-recorder needs --out FILE.mcap".into()))?;
    let file =
        updraft_interfaces::files::create_new(&path, cfg.force).map_err(RuntimeError::Config)?;
    let writer = FlightLogWriter::new(
        BufWriter::new(file),
        &RunMetadata {
            scenario_toml: s.to_toml(),
            software_version: env!("CARGO_PKG_VERSION").to_string(),
            scenario_name: s.name.clone(),
            seed: s.seed,
        },
    )
    .map_err(werr)?;
    let mut writer = writer;
    if let Some(igc) = &cfg.replay {
        // A replayed flight: its georeference, for UTC and latitude/longitude.
        let geo = crate::replay_cmd::bench_geo(igc, s)
            .map_err(|e| RuntimeError::Config(e.to_string()))?;
        writer
            .write_metadata(updraft_log_replay::run::METADATA_REPLAY, geo.to_metadata())
            .map_err(werr)?;
    }
    let shell = Shell::open::<Recorder>(cfg)?;
    let b = &shell.bus;
    let mut rec = Recorder {
        writer,
        truth: b.subscriber(Topic::PlantTruth)?,
        nav: b.subscriber(Topic::NavState)?,
        air: b.subscriber(Topic::AirData)?,
        energy: b.subscriber(Topic::EnergyRate)?,
        estimate: b.subscriber(Topic::ThermalEstimate)?,
        cloud: b.cloud_subscriber()?,
        command: b.subscriber(Topic::GuidanceCommand)?,
        health: b.subscriber(Topic::Health)?,
        missing: 0,
    };
    let ending = run_stage(shell, &mut rec);
    // Whatever happened, finish the file so that it is complete and readable.
    let leftovers = rec.write_leftovers();
    let report = rec.writer.finish().map_err(werr)?;
    report_losses(&report, rec.missing);
    leftovers?;
    ending
}
