//! The sim-plant process and the bench's clock.
//!
//! - Lockstep: tick `k` starts once the [`Barrier`] allows it (every component has
//!   handled `k − d`, the recorder `k − d − window`); the command applied at `k` is the
//!   one guidance produced at `k − d`, exactly as in the in-process pipeline. Up to
//!   `d` ticks run per wake-up.
//! - Realtime: tick `k` starts at `t0 + k·dt` on the wall clock (a WaitSet timeout,
//!   not a sleep); the command of `k − d` is used if it has arrived, else the plant
//!   keeps its last command and counts a missing input; a command that arrives after
//!   its tick is discarded and counted late, never used.
//!
//! At the end (duration reached, ground contact or region left: the plant core says
//! which), the plant waits until everyone has handled the last tick, then publishes
//! its final ack (flag `FINAL`, with the end reason) and wakes everyone to exit.
//!
//! **Log replay** (`updraft component log-replay --replay FILE.igc`, what `updraft run
//! --replay` starts in place of sim-plant and sensor-bridge): the same clock, with a
//! logged flight for its world: tick k publishes the replay's `NavState` and `AirData`
//! of fix k (`updraft_log_replay::replay`) and acknowledges the tick both as the plant
//! (no truth) and as the sensor bridge, so every other process runs unchanged. The
//! guidance commands are taken (the protocol is kept) and not used: the pilot flew.
//! The run ends after the last fix (`duration-reached`). Lockstep only.

use std::collections::VecDeque;
use std::time::{Duration, Instant};

use updraft_interfaces::{
    AirData, Component, GuidanceCommand, Health, NavState, PlantTruth, RunEnd, Scenario, TickAck,
    Topic, TopicCounts, ack_flags,
};
use updraft_runtime::health::{Counters, HealthReporter, state};
use updraft_runtime::lockstep::RECORDER_WAKE_EVERY_TICKS;
use updraft_runtime::tick_timer::TickTimer;
use updraft_runtime::{
    AckIn, Barrier, ClockMode, ComponentId, EventLoop, Exit, Flow, In, Out, RuntimeError, Waker,
    Wakeup, realtime, wake_id,
};
use updraft_sim_plant::Plant;

use crate::process::mavlink::AutopilotLink;
use updraft_runtime::shell::{Ending, ProcessConfig, open_bus};

/// Realtime: a tick is on time if it started less than this late.
pub const ON_TIME_TOLERANCE: Duration = Duration::from_millis(1);

/// Realtime: the last stretch before a tick is slept on the [`TickTimer`] rather than
/// waited on the WaitSet (whose timeouts are whole milliseconds, rounded up, and armed
/// on one CPU only). Long enough that a CPU stalling at the start of the stretch
/// rarely outlasts it, at most half a tick so signals are still seen every tick.
pub const PRECISE_WAIT: Duration = Duration::from_millis(8);

/// Realtime: how long the plant waits after its last tick for the others to finish.
pub const REALTIME_DRAIN_TIMEOUT: Duration = Duration::from_secs(5);
/// Lockstep: one wait of the barrier for a tick. Each stretch between two wake-ups
/// is charged to the components that blocked the tick at the first of them; the one
/// it waited for is the most upstream of those charged the most (the others waited
/// for it).
#[derive(Debug, Clone)]
struct Wait {
    since: Instant,
    tick: u64,
    last_wake: Instant,
    blockers: Vec<ComponentId>,
    /// Indexed like `ComponentId::ALL`.
    charged: [Duration; 6],
}

impl Wait {
    fn new(tick: u64) -> Self {
        let now = Instant::now();
        Self {
            since: now,
            tick,
            last_wake: now,
            blockers: Vec::new(),
            charged: [Duration::ZERO; 6],
        }
    }

    /// Charges the time since the last wake-up to the blockers seen then.
    fn account(&mut self) {
        let now = Instant::now();
        let d = now - self.last_wake;
        for (c, charged) in ComponentId::ALL.iter().zip(&mut self.charged) {
            if self.blockers.contains(c) {
                *charged += d;
            }
        }
        self.last_wake = now;
    }

    fn culprit(&self) -> Option<ComponentId> {
        let most = self.charged.iter().max().copied()?;
        (most > Duration::ZERO).then(|| {
            ComponentId::ALL
                .into_iter()
                .zip(self.charged)
                .find(|(_, d)| *d == most)
                .map(|(c, _)| c)
        })?
    }
}

/// Lockstep: a tick held back longer than this is reported (the longest of the run,
/// with the component it waited for), wall time.
pub const STALL_REPORT: Duration = Duration::from_millis(500);

/// What the clock drives: the simulated plant, or a logged flight.
enum World {
    Sim(Box<Plant>),
    Replay(Box<ReplayWorld>),
}

/// A logged flight's ticks and the sensor bridge's ports it publishes on.
struct ReplayWorld {
    ticks: Vec<updraft_log_replay::replay::ReplayTick>,
    nav_out: Out<NavState>,
    air_out: Out<AirData>,
    sensor_ack: updraft_runtime::AckOut,
}

struct PlantShell {
    /// The process's name in messages.
    name: &'static str,
    clock: ClockMode,
    world: World,
    /// The scenario, for the clock rules (`command_tick_for`).
    scenario: Scenario,
    plant_hz: f64,
    truth_out: Out<PlantTruth>,
    health_out: Out<Health>,
    health: HealthReporter,
    counters: Counters,
    command_in: In<GuidanceCommand>,
    acks: Vec<AckIn>,
    barrier: Barrier,
    /// `faults.kind = "restart"`: when the estimator crashes.
    restarts: Option<updraft_interfaces::RestartPlan>,
    /// The first tick the latest restarted estimator handles (its rejoin ack's + 1).
    rejoined: u64,
    /// Commands received, with the tick that produced them, oldest first.
    pending: VecDeque<GuidanceCommand>,
    ack_out: updraft_runtime::AckOut,
    /// Downstream wakers (sensor-bridge, guidance).
    downstream: Vec<Waker>,
    recorder: Waker,
    /// Every other component, for the final ack.
    everyone: Vec<Waker>,
    next: u64,
    /// Set once the last tick has been published.
    end: Option<u32>,
    started: bool,
    t0: Option<Instant>,
    end_wall: Option<Instant>,
    last_sim_ns: u64,
    recorder_poked_for: Option<u64>,
    /// Lockstep: the barrier's current wait.
    waiting: Option<Wait>,
    /// Lockstep: the longest wait of the run so far: its length, the tick, the
    /// component it waited for.
    longest_wait: Option<(Duration, u64, ComponentId)>,
    /// Realtime: the tick deadlines' redundant wake-up.
    timer: Option<TickTimer>,
    /// Loopback: the simulated autopilot that sends each tick over MAVLink.
    autopilot: Option<AutopilotLink>,
}

impl PlantShell {
    fn drain(&mut self) -> Result<(), RuntimeError> {
        let mut received: Vec<(ComponentId, TickAck)> = Vec::new();
        for a in &mut self.acks {
            let of = a.of();
            a.drain(|ack| received.push((of, ack)))?;
        }
        // Data after acks: whatever an ack announces was published before it.
        self.command_in.drain()?;
        for (of, ack) in received {
            self.barrier.acknowledge(of, ack.header.tick);
            if ack.flags & ack_flags::REJOIN != 0 && of == ComponentId::ThermalEstimator {
                self.rejoined = self.rejoined.max(ack.header.tick + 1);
            }
            if of == ComponentId::SoaringGuidance {
                let n = ack.published[Topic::GuidanceCommand];
                for _ in 0..n {
                    let Some(c) = self.command_in.queue().pop_front() else {
                        return Err(RuntimeError::Protocol(format!(
                            "guidance announced a command for tick {} that never arrived",
                            ack.header.tick
                        )));
                    };
                    self.pending.push_back(c);
                }
            }
        }
        Ok(())
    }

    /// The command that acts at tick `k` (produced at `k − d`).
    fn command_for(&mut self, k: u64) -> Result<Option<GuidanceCommand>, RuntimeError> {
        let Some(want) = self.scenario.command_tick_for(k) else {
            return Ok(None);
        };
        match self.clock {
            ClockMode::Lockstep => match self.pending.pop_front() {
                Some(c) if c.header.tick == want => Ok(Some(c)),
                other => Err(RuntimeError::Protocol(format!(
                    "tick {k} needs the command of tick {want}, found {:?}",
                    other.map(|c| c.header.tick)
                ))),
            },
            ClockMode::Realtime => {
                // Anything older arrived after its tick: counted, never used.
                while self.pending.front().is_some_and(|c| c.header.tick < want) {
                    self.pending.pop_front();
                    self.counters.late_inputs += 1;
                }
                match self.pending.front() {
                    Some(c) if c.header.tick == want => Ok(self.pending.pop_front()),
                    _ => {
                        self.counters.missing_inputs += 1;
                        Ok(None)
                    }
                }
            }
        }
    }

    /// Runs tick `self.next`.
    fn tick(&mut self, lateness_ns: u64, on_time: bool) -> Result<(), RuntimeError> {
        let k = self.next;
        let mut command = self.command_for(k)?;
        if let Some(a) = &mut self.autopilot {
            // Loopback: the simulated autopilot flies its GUIDED target, else the bus's.
            let t_ns = (k as f64 * 1e9 / self.plant_hz).round() as u64;
            command = a.command(t_ns, command, self.clock == ClockMode::Lockstep);
        }
        let mut published = TopicCounts::default();
        let (sim_time_ns, truth) = match &mut self.world {
            World::Sim(core) => {
                let truth = match core.step(command.as_ref()) {
                    Ok(t) => t,
                    Err(r) => {
                        // Only possible if the previous tick did not notice the end.
                        self.end = Some(r.code());
                        return Ok(());
                    }
                };
                self.truth_out.send(&truth, &mut published)?;
                self.counters.rejected_inputs = core.rejected_commands();
                (truth.header.sim_time_ns, Some(truth))
            }
            World::Replay(r) => {
                let Some(t) = r.ticks.get(k as usize) else {
                    self.end = Some(RunEnd::DurationReached.code());
                    return Ok(());
                };
                // The sensor bridge's part: its data, then its ack.
                let mut sensed = TopicCounts::default();
                r.nav_out.send(&t.nav, &mut sensed)?;
                r.air_out.send(&t.air, &mut sensed)?;
                let ns = t.nav.header.sim_time_ns;
                r.sensor_ack
                    .send_with(k, ns, sensed, 0, lateness_ns, u32::from(on_time))?;
                self.barrier.acknowledge(ComponentId::SensorBridge, k);
                (ns, None)
            }
        };
        self.counters.ticks_handled += 1;
        if self.health.due(k) {
            let h = self
                .health
                .report(k, sim_time_ns, state::RUNNING, &self.counters);
            self.health_out.send(&h, &mut published)?;
        }
        self.ack_out.send_with(
            k,
            sim_time_ns,
            published,
            0,
            lateness_ns,
            u32::from(on_time),
        )?;
        // After the ack: the bridge handles the tick once both are in.
        if let (Some(a), Some(truth)) = (&mut self.autopilot, &truth) {
            a.tick(truth);
        }
        self.last_sim_ns = sim_time_ns;
        self.next += 1;
        self.end = match &self.world {
            World::Sim(core) => core.ended().map(RunEnd::code),
            World::Replay(r) => {
                (self.next >= r.ticks.len() as u64).then(|| RunEnd::DurationReached.code())
            }
        };
        if self.next.is_multiple_of(RECORDER_WAKE_EVERY_TICKS) {
            self.recorder.notify(wake_id::DATA)?;
        }
        Ok(())
    }

    fn finish(&mut self, reason: u32) -> Result<(), RuntimeError> {
        if let World::Replay(r) = &mut self.world {
            // The sensor bridge's stream ends with the run too.
            r.sensor_ack
                .send_ack(TickAck::final_ack(self.last_sim_ns, self.next, reason))?;
        }
        self.ack_out
            .send_ack(TickAck::final_ack(self.last_sim_ns, self.next, reason))?;
        for w in &self.everyone {
            w.notify(wake_id::DATA)?;
        }
        Ok(())
    }

    fn notify_downstream(&self) -> Result<(), RuntimeError> {
        for w in &self.downstream {
            w.notify(wake_id::DATA)?;
        }
        Ok(())
    }

    /// Wakes the recorder when it alone holds the plant back (once per tick).
    fn poke_recorder_if_blocking(&mut self, blockers: &[ComponentId]) -> Result<(), RuntimeError> {
        if blockers == [ComponentId::FlightRecorder] && self.recorder_poked_for != Some(self.next) {
            self.recorder.notify(wake_id::DATA)?;
            self.recorder_poked_for = Some(self.next);
        }
        Ok(())
    }

    /// Lockstep, `faults.kind = "restart"`: whether the estimator is up for tick `k`:
    /// after a crash window, tick `k` waits for the new process's rejoin ack (so it
    /// has its ports before anything of `k` is published). At the run's end (`k` =
    /// the ticks run) a crash still open waits for it too, or it would miss the end.
    fn estimator_up_for(&self, k: u64) -> bool {
        let Some(p) = &self.restarts else {
            return true;
        };
        match k.checked_sub(1) {
            Some(prev) if p.down(prev) => self.rejoined >= p.up_from(prev),
            _ => true,
        }
    }

    fn step_lockstep(&mut self) -> Result<Flow, RuntimeError> {
        let before = self.next;
        while self.end.is_none()
            && self.barrier.may_start(self.next)
            && self.estimator_up_for(self.next)
        {
            self.tick(0, true)?;
        }
        if self.next > before {
            self.notify_downstream()?;
            if let Some(mut w) = self.waiting.take() {
                w.account();
                let waited = w.since.elapsed();
                if let Some(c) = w.culprit()
                    && self.longest_wait.is_none_or(|l| waited > l.0)
                {
                    self.longest_wait = Some((waited, w.tick, c));
                }
            }
        }
        if let Some(reason) = self.end {
            if self.barrier.all_handled(self.next) && self.estimator_up_for(self.next) {
                self.report_longest_wait();
                self.finish(reason)?;
                return Ok(Flow::Done);
            }
            let blockers: Vec<ComponentId> = ComponentId::ALL
                .into_iter()
                .filter(|c| *c != ComponentId::SimPlant && self.barrier.handled(*c) < self.next)
                .collect();
            self.poke_recorder_if_blocking(&blockers)?;
        } else {
            let blockers = self.barrier.blockers(self.next);
            self.poke_recorder_if_blocking(&blockers)?;
            if !blockers.is_empty() {
                let next = self.next;
                let w = self.waiting.get_or_insert_with(|| Wait::new(next));
                w.account();
                w.blockers = blockers;
            }
        }
        Ok(Flow::Wait)
    }

    /// Lockstep: says on stderr which component held the clock longest, when that
    /// was longer than [`STALL_REPORT`] (a hung or stalled process), see [`Wait`].
    fn report_longest_wait(&self) {
        let Some((waited, k, first)) = &self.longest_wait else {
            return;
        };
        if *waited < STALL_REPORT {
            return;
        }
        eprintln!(
            "{}: lockstep: tick {k} waited {:.2} s for {first}",
            self.name,
            waited.as_secs_f64()
        );
    }

    fn step_realtime(&mut self) -> Result<Flow, RuntimeError> {
        let dt = Duration::from_secs_f64(1.0 / self.plant_hz);
        let t0 = *self.t0.get_or_insert_with(Instant::now);
        if let Some(reason) = self.end {
            let end_wall = *self.end_wall.get_or_insert_with(Instant::now);
            if self.barrier.all_handled(self.next) || end_wall.elapsed() >= REALTIME_DRAIN_TIMEOUT {
                self.finish(reason)?;
                return Ok(Flow::Done);
            }
            self.poke_recorder_if_blocking(&[ComponentId::FlightRecorder])?;
            return Ok(Flow::WaitUntil(end_wall + REALTIME_DRAIN_TIMEOUT));
        }
        let due = t0 + dt.mul_f64(self.next as f64);
        let precise = PRECISE_WAIT.min(dt / 2);
        let mut now = Instant::now();
        if now < due && due - now <= precise {
            // iceoryx2's WaitSet waits in whole milliseconds (epoll), rounded up; the
            // last stretch before a tick is a precise sleep instead, on timers armed on
            // every CPU, so ticks start on time. This is the clock itself, not a
            // polling loop.
            match &mut self.timer {
                Some(t) => t.sleep_until(due),
                None => std::thread::sleep(due - now),
            }
            now = Instant::now();
            // What arrived during the sleep arrived before the tick: take it, or an
            // answer that was in time would be counted missing now and late later.
            self.drain()?;
        }
        if now >= due {
            let lateness = now - due;
            let inputs_in = self.scenario.command_tick_for(self.next).is_none() || {
                let k = self.next;
                ComponentId::ALL
                    .into_iter()
                    .filter(|c| !matches!(c, ComponentId::SimPlant | ComponentId::FlightRecorder))
                    .all(|c| self.barrier.handled(c) >= self.barrier.required(c, k))
            };
            let on_time = inputs_in && lateness < ON_TIME_TOLERANCE;
            self.tick(lateness.as_nanos() as u64, on_time)?;
            self.notify_downstream()?;
            if self.end.is_some() {
                return self.step_realtime();
            }
        }
        // Wake (on the WaitSet) a little before the next tick, then sleep precisely.
        let next_due = t0 + dt.mul_f64(self.next as f64);
        Ok(Flow::WaitUntil(
            next_due.checked_sub(precise).unwrap_or(next_due),
        ))
    }

    fn step(&mut self, wakeup: Wakeup) -> Result<Flow, RuntimeError> {
        self.drain()?;
        if !self.started {
            let missing = updraft_runtime::bus::ack_streams(&self.acks, false);
            if !missing.is_empty() {
                if wakeup == Wakeup::Start {
                    let names: Vec<&str> = missing.iter().map(|c| c.name()).collect();
                    eprintln!("{}: waiting for {}", self.name, names.join(", "));
                }
                return Ok(Flow::Wait);
            }
            self.started = true;
        }
        match self.clock {
            ClockMode::Lockstep => self.step_lockstep(),
            ClockMode::Realtime => self.step_realtime(),
        }
    }
}

pub fn run(cfg: &ProcessConfig) -> Result<Ending, RuntimeError> {
    let core = Plant::from_scenario(&cfg.scenario)
        .map_err(|e| RuntimeError::Config(format!("cannot build the plant: {e}")))?;
    run_world(cfg, |_| Ok(World::Sim(Box::new(core))), "sim-plant")
}

/// The log-replay process: the plant's clock over a logged flight (see the module docs).
pub fn run_replay(cfg: &ProcessConfig) -> Result<Ending, RuntimeError> {
    let file = cfg
        .replay
        .as_ref()
        .ok_or_else(|| RuntimeError::Config("log-replay needs --replay FILE.igc".into()))?;
    if cfg.clock != ClockMode::Lockstep {
        return Err(RuntimeError::Config(
            "log-replay runs in lockstep only (a log's fixes are not paced to a clock)".into(),
        ));
    }
    let replay = crate::replay_cmd::bench_replay(file, &cfg.scenario)
        .map_err(|e| RuntimeError::Config(e.to_string()))?;
    let ticks = replay.ticks;
    run_world(
        cfg,
        move |bus| {
            Ok(World::Replay(Box::new(ReplayWorld {
                ticks,
                nav_out: bus.publisher(Topic::NavState)?,
                air_out: bus.publisher(Topic::AirData)?,
                sensor_ack: bus.ack_publisher(ComponentId::SensorBridge)?,
            })))
        },
        "log-replay",
    )
}

fn run_world(
    cfg: &ProcessConfig,
    world: impl FnOnce(&updraft_runtime::Bus) -> Result<World, RuntimeError>,
    name: &'static str,
) -> Result<Ending, RuntimeError> {
    // In the protocol the log replay is the plant (and the sensor bridge).
    let me = ComponentId::SimPlant;
    let s = &cfg.scenario;
    let bus = open_bus(me, cfg)?;
    let world = world(&bus)?;
    let replaying = matches!(world, World::Replay(_));
    let others: Vec<ComponentId> = ComponentId::ALL
        .into_iter()
        .filter(|c| *c != me && !(replaying && *c == ComponentId::SensorBridge))
        .collect();
    let downstream = if replaying {
        ComponentId::SensorBridge.downstream()
    } else {
        me.downstream()
    };
    let mut shell = PlantShell {
        name,
        clock: cfg.clock,
        world,
        scenario: s.clone(),
        plant_hz: s.clock.plant_hz,
        truth_out: bus.publisher(Topic::PlantTruth)?,
        health_out: bus.publisher(Topic::Health)?,
        // The log replay's Health carries the plant's code, the role it acks as (the
        // recorder takes each role's Health by its code).
        health: HealthReporter::new(me, s),
        counters: Counters::default(),
        command_in: bus.subscriber(Topic::GuidanceCommand)?,
        acks: others
            .iter()
            .map(|c| bus.ack_subscriber(*c))
            .collect::<Result<Vec<_>, _>>()?,
        barrier: Barrier::new(s.command_latency_ticks())
            .with_restarts(updraft_interfaces::RestartPlan::of(s)),
        restarts: updraft_interfaces::RestartPlan::of(s),
        rejoined: 0,
        pending: VecDeque::new(),
        downstream: downstream
            .iter()
            .map(|c| bus.waker(c.name()))
            .collect::<Result<Vec<_>, _>>()?,
        recorder: bus.waker(ComponentId::FlightRecorder.name())?,
        everyone: others
            .iter()
            .map(|c| bus.waker(c.name()))
            .collect::<Result<Vec<_>, _>>()?,
        ack_out: bus.ack_publisher(me)?,
        next: 0,
        end: None,
        started: false,
        t0: None,
        end_wall: None,
        last_sim_ns: 0,
        recorder_poked_for: None,
        waiting: None,
        longest_wait: None,
        timer: None,
        autopilot: match &cfg.mavlink.address {
            Some(a) => Some(AutopilotLink::open(a, s)?),
            None => None,
        },
    };
    let wake = bus.wake_listener(me.name())?;
    if cfg.clock == ClockMode::Realtime {
        // Before locking memory, so the helpers' stacks are locked too.
        let timer = TickTimer::new(realtime::fifo_priority(me));
        match timer.helper_cpus() {
            [] => eprintln!("note: sim-plant: realtime: tick timer on one CPU only"),
            cpus => eprintln!("sim-plant: realtime: tick timer on CPUs {cpus:?}"),
        }
        shell.timer = Some(timer);
        // Every port is mapped by now: keep it all resident so no tick waits on a
        // page fault. A refusal is a note; the on-time figures show any cost.
        match realtime::lock_memory() {
            realtime::MemoryLock::Locked => eprintln!("sim-plant: realtime: memory locked"),
            refused => eprintln!("note: sim-plant: realtime: {refused}"),
        }
    }
    bus.waker(updraft_runtime::LAUNCHER)?
        .notify(wake_id::READY)?;
    let event_loop = EventLoop::new(wake);
    let exit = event_loop.run(|w| shell.step(w));
    if let Some(a) = &mut shell.autopilot {
        a.print_summary();
    }
    let exit = exit?;
    match exit {
        Exit::Done => Ok(Ending::Completed),
        other => {
            // Tell everyone the run is over (stopped), so nobody waits for a tick that
            // will never come.
            let _ = shell.finish(ack_flags::END_STOPPED);
            Ok(Ending::Stopped(other))
        }
    }
}
