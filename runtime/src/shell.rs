//! The generic process shell of a component: the loop every process of the bench but
//! the plant runs around its core, whatever the core.
//!
//! A process blocks on its wake-up event; drains its subscribers; hands each tick whose
//! upstream acknowledgements are in (the [`AckGate`]) to its [`Stage`] with exactly the
//! messages those acks announce; publishes the stage's outputs, a `Health` once per sim
//! second and its own ack; and wakes its downstream processes once per batch. What a
//! core gets at tick `k` is the in-process pipeline's composition order (see
//! `updraft_pipeline`), so the two paths produce the same messages. The plant owns the
//! clock and has its own loop (lockstep barrier or realtime pacing).

use std::path::PathBuf;

use updraft_interfaces::{
    Health, RestartPlan, Scenario, Tick, TickAck, Topic, TopicCounts, ack_flags,
};

use crate::health::{Counters, HealthReporter, state};
use crate::{
    AckGate, AckIn, AckOut, Bus, ClockMode, ComponentId, EventLoop, Exit, Flow, GateState, In, Out,
    RuntimeError, Waker, realtime, wake_id,
};

/// Everything a component process is started with.
#[derive(Debug, Clone)]
pub struct ProcessConfig {
    pub bus: String,
    pub scenario: Scenario,
    pub clock: ClockMode,
    /// The recorder's output file.
    pub out: Option<PathBuf>,
    /// Whether the recorder may replace an existing output file.
    pub force: bool,
    /// The filter's particle-cloud rate, Hz (0: none).
    pub cloud_hz: f64,
    /// Particles kept in the decimated cloud.
    pub cloud_particles: usize,
    /// MAVLink: the mavlink-bridge's link, or sim-plant's simulated autopilot.
    pub mavlink: MavlinkOptions,
    /// log-replay and flight-recorder: the IGC file replayed (`updraft run --replay`).
    pub replay: Option<PathBuf>,
    /// thermal-estimator: this process replaces the one that crashed for the
    /// `restarted`-th time (`faults.kind = "restart"`); 0: the first process.
    pub restarted: u64,
}

/// MAVLink options of a process (companion-computer mode and its loopback).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MavlinkOptions {
    /// mavlink-bridge: the autopilot's connection (`udpin:ADDR:PORT`, `udpout:…`,
    /// `tcpout:…`, `tcpin:…`, `serial:DEVICE:BAUD`); sim-plant: where its simulated
    /// autopilot sends telemetry (`udpout:HOST:PORT`). `None`: no MAVLink.
    pub address: Option<String>,
    /// mavlink-bridge: send the guidance as GUIDED-mode commands (else estimates only).
    pub command: bool,
    /// mavlink-bridge: the autopilot is sim-plant's (the plant keeps the clock).
    pub loopback: bool,
    /// mavlink-bridge: the autopilot's system id (`None`: the first autopilot heard).
    pub system: Option<u8>,
    /// mavlink-bridge: propulsion power per battery power V·I (`None`: 1).
    pub propulsive_efficiency: Option<f64>,
}

/// How a process ended, for its exit status.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ending {
    /// The run completed (the plant's final ack).
    Completed,
    /// Stopped early: signal, shutdown request or orphaned.
    Stopped(Exit),
}

/// Realtime clock: puts this process's thread in its `SCHED_FIFO` class
/// ([`realtime::fifo_priority`]) so machine load cannot delay a tick or its answer.
/// Before any port exists, so threads iceoryx2 may start inherit it. A refusal is a
/// note, not a failure: the run goes on with the normal scheduler and its on-time
/// figures show the difference.
pub fn enter_realtime_scheduling(id: ComponentId) {
    match realtime::enter_fifo(realtime::fifo_priority(id)) {
        realtime::Scheduling::Fifo(p) => eprintln!("{id}: realtime: SCHED_FIFO priority {p}"),
        refused => eprintln!("note: {id}: realtime: {refused}"),
    }
}

/// The tick being handled, as a core's shell sees it.
pub struct TickIn<'a> {
    pub tick: u64,
    pub sim_time_ns: u64,
    /// The upstream components, in `ComponentId::upstream()` order.
    pub upstream: &'static [ComponentId],
    /// Their acks of the tick, in the same order.
    pub acks: &'a [TickAck],
}

impl TickIn<'_> {
    /// The tick as a core takes it.
    pub fn core_tick(&self) -> Tick {
        Tick {
            index: self.tick,
            sim_time_ns: self.sim_time_ns,
        }
    }

    /// Takes from `port` the messages `from` announced for this tick on the port's
    /// topic (the last of them: at most one per tick), or names what never arrived.
    pub fn take<T: std::fmt::Debug + Copy + updraft_interfaces::ZeroCopySend + 'static>(
        &self,
        port: &mut In<T>,
        from: ComponentId,
    ) -> Result<Option<T>, RuntimeError> {
        let count = self.count(from, port.topic());
        port.take(count).map_err(|missing| {
            RuntimeError::Protocol(format!(
                "{missing} message(s) of {} announced for tick {} never arrived",
                port.topic(),
                self.tick
            ))
        })
    }

    /// How many messages of `topic` the upstream `from` published for this tick (0 if
    /// `from` is not upstream).
    pub fn count(&self, from: ComponentId, topic: Topic) -> u32 {
        self.upstream
            .iter()
            .position(|c| *c == from)
            .map_or(0, |i| self.acks[i].published.get(topic))
    }
}

/// A core inside the generic shell.
pub trait Stage {
    const ID: ComponentId;
    /// Moves everything received into the ports' queues.
    fn drain(&mut self) -> Result<(), RuntimeError>;
    /// Handles one tick: takes its inputs, runs the core, publishes (counting each
    /// message in `published`).
    fn handle(&mut self, t: &TickIn, published: &mut TopicCounts) -> Result<(), RuntimeError>;
    /// Inputs the core refused so far (bad values: counted, dropped).
    fn rejected_inputs(&self) -> u64;
    /// The fault counts of its Health: clock refusals, implausible inputs, faults
    /// injected, restarts (all 0 unless the core has them).
    fn fault_counts(&self) -> FaultCounts {
        FaultCounts::default()
    }
    /// Messages an upstream ack announced that never arrived, so far (the recorder
    /// counts these instead of failing; the other stages fail on them).
    fn missing_inputs(&self) -> u64 {
        0
    }
    /// Called with each Health message this process publishes (the recorder records
    /// its own here, in tick order).
    fn own_health(&mut self, _h: &Health) -> Result<(), RuntimeError> {
        Ok(())
    }
    /// Whether the core runs degraded now (its Health says so: state 2).
    fn degraded(&self) -> bool {
        false
    }
}

/// A stage's fault counts for its Health (see [`Counters`]).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FaultCounts {
    pub clock_refusals: u64,
    pub implausible_inputs: u64,
    pub faults_injected: u64,
    pub restarts: u64,
}

/// `faults.kind = "hang"` of this process: stops servicing once, for
/// `faults.duration_s` of wall time, at the first tick at or after `faults.start_s`.
#[derive(Debug, Clone, Copy)]
struct Hang {
    at_ns: u64,
    duration: std::time::Duration,
    done: bool,
}

impl Hang {
    fn of(me: ComponentId, s: &Scenario) -> Option<Self> {
        let f = &s.faults;
        (f.kind == updraft_interfaces::FaultKind::Hang && f.component.name() == me.name()).then(
            || Hang {
                at_ns: (f.start_s * 1e9) as u64,
                duration: std::time::Duration::from_secs_f64(f.duration_s),
                done: false,
            },
        )
    }
}

/// Opens the bus as the node of `me`, removing (and saying so) the dead nodes of an
/// earlier run.
pub fn open_bus(me: ComponentId, cfg: &ProcessConfig) -> Result<Bus, RuntimeError> {
    let (bus, cleaned) = Bus::open(&cfg.bus, me.name())?;
    if cleaned > 0 {
        eprintln!("{me}: removed {cleaned} dead node(s) of an earlier run");
    }
    Ok(bus)
}

/// The shell's ports shared by every stage.
pub struct Shell {
    pub bus: Bus,
    me: ComponentId,
    /// The components whose acks gate a tick (`me.upstream()` unless opened with
    /// [`Shell::open_with_upstream`]).
    upstream: &'static [ComponentId],
    upstream_acks: Vec<AckIn>,
    /// The plant's acks, where the plant is not upstream (for its final ack only).
    plant_acks: Option<AckIn>,
    gate: AckGate,
    health_out: Out<Health>,
    health: HealthReporter,
    wakers: Vec<Waker>,
    counters: Counters,
    hang: Option<Hang>,
    /// The first tick this process handles: 0, or for a restarted process the first
    /// after its predecessor's crash.
    first_tick: u64,
    clock: ClockMode,
    scenario: Scenario,
}

impl Shell {
    /// Opens the bus for the component of stage `S` (its node; dead nodes cleaned
    /// up). Create the stage's ports on `shell.bus` next, then hand both to
    /// [`run_stage`].
    pub fn open<S: Stage>(cfg: &ProcessConfig) -> Result<Self, RuntimeError> {
        Self::open_with_upstream::<S>(cfg, S::ID.upstream())
    }

    /// As [`Shell::open`], gated by the acks of `upstream` only (a subset of
    /// `S::ID.upstream()`): the stage reads the other inputs as they come.
    pub fn open_with_upstream<S: Stage>(
        cfg: &ProcessConfig,
        upstream: &'static [ComponentId],
    ) -> Result<Self, RuntimeError> {
        let me = S::ID;
        let bus = open_bus(me, cfg)?;
        let upstream_acks = upstream
            .iter()
            .map(|c| bus.ack_subscriber(*c))
            .collect::<Result<Vec<_>, _>>()?;
        let plant_acks = if upstream.contains(&ComponentId::SimPlant) {
            None
        } else {
            Some(bus.ack_subscriber(ComponentId::SimPlant)?)
        };
        let health_out = bus.publisher::<Health>(Topic::Health)?;
        // In realtime every process that feeds a stage wakes it (not only the last
        // of its inputs): a stage gated on fewer inputs than it reads
        // ([`Shell::open_with_upstream`]) still runs when a slow one has not answered.
        let plan = RestartPlan::of(&cfg.scenario);
        let mut wake = me.downstream();
        // With a crashing estimator its downstream cannot rely on its wake-ups either.
        if cfg.clock == ClockMode::Realtime || plan.is_some() {
            for d in ComponentId::ALL {
                if d != ComponentId::FlightRecorder
                    && d.upstream().contains(&me)
                    && !wake.contains(&d)
                {
                    wake.push(d);
                }
            }
        }
        let wakers = wake
            .iter()
            .map(|c| bus.waker(c.name()))
            .collect::<Result<Vec<_>, _>>()?;
        let first_tick = match (cfg.restarted, &plan) {
            (0, _) => 0,
            (n, Some(p)) if me == ComponentId::ThermalEstimator => match p.crash(n) {
                Some((_, up)) => up,
                None => {
                    return Err(RuntimeError::Config(format!(
                        "--restarted {n}: the scenario's run has {} estimator crash(es)",
                        p.crashes()
                    )));
                }
            },
            (n, _) => {
                return Err(RuntimeError::Config(format!(
                    "--restarted {n}: only the thermal-estimator of a run with \
                     faults.kind = \"restart\" is restarted"
                )));
            }
        };
        Ok(Self {
            gate: AckGate::new(upstream).with_restarts(plan),
            upstream,
            health: HealthReporter::new(me, &cfg.scenario),
            bus,
            me,
            upstream_acks,
            plant_acks,
            health_out,
            wakers,
            counters: Counters::default(),
            hang: Hang::of(me, &cfg.scenario),
            first_tick,
            clock: cfg.clock,
            scenario: cfg.scenario.clone(),
        })
    }

    /// The first tick this process handles (see [`ProcessConfig::restarted`]).
    pub fn first_tick(&self) -> u64 {
        self.first_tick
    }

    /// Creates the ack publisher (last: its existence says every port is up) and
    /// tells the plant and `updraft run` this process is ready.
    fn finish_setup(&self) -> Result<(AckOut, EventLoop), RuntimeError> {
        let wake = self.bus.wake_listener(self.me.name())?;
        let mut ack_out = self.bus.ack_publisher(self.me)?;
        if let Some(last_down) = self.first_tick.checked_sub(1) {
            // A restarted process: its first word, before the plant is woken.
            let ns = self.scenario.tick_time_ns(last_down);
            ack_out.send(last_down, ns, TopicCounts::default(), ack_flags::REJOIN)?;
        }
        for of in [ComponentId::SimPlant.name(), crate::LAUNCHER] {
            self.bus.waker(of)?.notify(wake_id::READY)?;
        }
        Ok((ack_out, EventLoop::new(wake)))
    }

    fn drain_acks(&mut self) -> Result<(), RuntimeError> {
        let gate = &mut self.gate;
        for a in &mut self.upstream_acks {
            let of = a.of();
            a.drain(|ack| gate.push(of, ack))?;
        }
        if let Some(p) = &mut self.plant_acks {
            p.drain(|ack| gate.push(ComponentId::SimPlant, ack))?;
        }
        Ok(())
    }

    fn publish_health(
        &mut self,
        tick: u64,
        sim_time_ns: u64,
        st: u32,
        published: &mut TopicCounts,
    ) -> Result<Health, RuntimeError> {
        let h = self.health.report(tick, sim_time_ns, st, &self.counters);
        self.health_out.send(&h, published)?;
        Ok(h)
    }
}

/// Runs a stage until the run ends.
pub fn run_stage<S: Stage>(mut shell: Shell, stage: &mut S) -> Result<Ending, RuntimeError> {
    if shell.me != S::ID {
        return Err(RuntimeError::Config(format!(
            "the shell of {} cannot run the stage of {}",
            shell.me,
            S::ID
        )));
    }
    let (mut ack_out, event_loop) = shell.finish_setup()?;
    let mut next: u64 = shell.first_tick;
    // Realtime: a restarted process takes up at the first tick all its inputs are
    // still to come for, acknowledging the ones before it with nothing published.
    let mut catch_up = shell.first_tick > 0 && shell.clock == ClockMode::Realtime;
    let mut last_sim_ns: u64 = 0;
    let exit = event_loop.run(|_| {
        shell.drain_acks()?;
        stage.drain()?;
        let mut handled = 0;
        if catch_up && let Some(first) = shell.gate.first_complete() {
            catch_up = false;
            while next < first {
                let ns = shell.scenario.tick_time_ns(next);
                ack_out.send(next, ns, TopicCounts::default(), 0)?;
                next += 1;
                handled += 1;
            }
        }
        loop {
            match shell.gate.take(next) {
                GateState::Ready(acks) => {
                    let t = TickIn {
                        tick: next,
                        sim_time_ns: acks[0].header.sim_time_ns,
                        upstream: shell.upstream,
                        acks: &acks,
                    };
                    if let Some(h) = &mut shell.hang
                        && !h.done
                        && t.sim_time_ns >= h.at_ns
                    {
                        // The injected hang: this process stops servicing (a blocking
                        // sleep, as a stuck driver or a long GC pause would), after
                        // waking its downstream for what it has acknowledged.
                        if handled > 0 {
                            for w in &shell.wakers {
                                w.notify(wake_id::DATA)?;
                            }
                        }
                        eprintln!(
                            "{}: fault injected: hanging for {:.1} s at tick {}",
                            shell.me,
                            h.duration.as_secs_f64(),
                            t.tick
                        );
                        std::thread::sleep(h.duration);
                        h.done = true;
                    }
                    let mut published = TopicCounts::default();
                    stage.handle(&t, &mut published)?;
                    shell.counters.ticks_handled += 1;
                    shell.counters.rejected_inputs = stage.rejected_inputs();
                    let fc = stage.fault_counts();
                    let hangs = u64::from(shell.hang.is_some_and(|h| h.done));
                    shell.counters.clock_refusals = fc.clock_refusals;
                    shell.counters.implausible_inputs = fc.implausible_inputs;
                    shell.counters.faults_injected = fc.faults_injected + hangs;
                    shell.counters.restarts = fc.restarts;
                    shell.counters.missing_inputs =
                        shell.gate.skipped_ticks() + stage.missing_inputs();
                    if shell.health.due(next) {
                        let st = if stage.degraded() {
                            state::DEGRADED
                        } else {
                            state::RUNNING
                        };
                        let h = shell.publish_health(next, t.sim_time_ns, st, &mut published)?;
                        stage.own_health(&h)?;
                    }
                    ack_out.send(next, t.sim_time_ns, published, 0)?;
                    last_sim_ns = t.sim_time_ns;
                    next += 1;
                    handled += 1;
                }
                GateState::Waiting => break,
                GateState::Finished => return Ok(Flow::Done),
            }
        }
        if handled > 0 {
            for w in &shell.wakers {
                w.notify(wake_id::DATA)?;
            }
        }
        Ok(Flow::Wait)
    })?;
    match exit {
        Exit::Done => Ok(Ending::Completed),
        other => {
            // Best effort: say so on the bus; the run is over anyway.
            let mut p = TopicCounts::default();
            if let Ok(h) = shell.publish_health(next, last_sim_ns, state::STOPPING, &mut p) {
                let _ = stage.own_health(&h);
            }
            Ok(Ending::Stopped(other))
        }
    }
}
