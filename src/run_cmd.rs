//! `updraft run`: the multi-process bench. Spawns every component as its own process
//! (`updraft component <name>`, this same executable) on one iceoryx2 bus, waits until
//! all are connected, shows progress, and at the end prints the run summary (the
//! pipeline's `RunSummary`, computed from the recorded MCAP file) and the bench's own
//! figures (real-time factor; in realtime, tick jitter, on-time ticks and
//! plant-to-estimate latency).
//!
//! Exit status: see [`EXIT_STATUS_HELP`]. Children are always reaped; when one
//! crashes the others are asked to stop, and the recorder still finishes the MCAP
//! file. A closed standard output is not a failure of the run: the summary is not
//! written, and the run's own outcome decides the status.

use std::path::PathBuf;
use std::process::{Child, Command, ExitCode, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use clap::Args;

use crate::component_cmd::EXIT_STOPPED;
use crate::progress::Progress;
use crate::scenario_args::ScenarioArgs;
use crate::{CliResult, out};
use updraft_flight_recorder::FlightLog;
use updraft_interfaces::faults::EXIT_INJECTED_CRASH;
use updraft_interfaces::scoring::localization_error_m;
use updraft_interfaces::stats::Percentiles;
use updraft_interfaces::{PlantTruth, Scenario, ThermalEstimate, Topic, ack_flags};
use updraft_pipeline::{RunEnd, RunSummary};
use updraft_runtime::bus::ack_streams;
use updraft_runtime::{
    AckIn, Bus, ClockMode, ComponentId, EventLoop, Exit, Flow, In, Signal, Waker, wake_id,
};

/// How long the processes may take to connect.
pub const CONNECT_TIMEOUT: Duration = Duration::from_secs(30);
/// How long stopping processes get before they are killed.
pub const STOP_TIMEOUT: Duration = Duration::from_secs(5);
/// How often the launcher looks at its children and redraws the progress bar.
pub const POLL_PERIOD: Duration = Duration::from_millis(100);

/// The exit statuses, for `--help`.
pub const EXIT_STATUS_HELP: &str = "\
Exit status:
  0    the run completed, every component exited cleanly and no message was lost
  1    error: a component failed (named, with its exit status) or did not connect,
       messages were lost, or the run could not start (printed as `error: ...`)
  2    invalid arguments (the usage error is printed)
  130  interrupted by SIGINT (128 + 2), or the process that started it went away;
       the flight log holds the run so far
  143  interrupted by SIGTERM (128 + 15); the flight log holds the run so far";

/// The exit status of an interrupted run (parent gone: as for Ctrl-C).
fn interrupted_code(exit: Exit) -> Option<u8> {
    match exit {
        Exit::Signal(s) => Some(s.exit_code()),
        Exit::Orphaned => Some(Signal::Interrupt.exit_code()),
        Exit::Done | Exit::ShutdownRequested => None,
    }
}

#[derive(Args, Debug, Clone)]
pub struct RunArgs {
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// The clock: lockstep is deterministic and as fast as the machine allows; in
    /// realtime the plant paces ticks to the wall clock.
    #[arg(long, value_enum, default_value_t = ClockMode::Lockstep)]
    pub clock: ClockMode,
    /// The MCAP flight log to write (created new: an existing file is kept unless
    /// --force; checked before any process starts).
    #[arg(long, default_value = "updraft.mcap")]
    pub out: PathBuf,
    /// Replace an existing --out file (a symlink there is replaced, never followed).
    #[arg(long)]
    pub force: bool,
    /// Bus name (services `updraft/<bus>/...`): give concurrent runs different ones.
    #[arg(long, default_value = updraft_interfaces::DEFAULT_BUS)]
    pub bus: String,
    /// Particle-cloud rate of a particle filter, Hz of sim time (0: none).
    #[arg(long, default_value_t = crate::process::estimator::DEFAULT_CLOUD_HZ)]
    pub cloud_hz: f64,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub mavlink: crate::mavlink_args::MavlinkArgs,
    /// The bench with the MAVLink path in the loop: sim-plant speaks MAVLink as a
    /// simulated ArduPlane over a local UDP pair to the mavlink-bridge, which takes
    /// sensor-bridge's place. With --mavlink-command the autopilot enters GUIDED at the
    /// bridge's first reposition and flies its commands (its own L1 loiter about each
    /// point); without it, it stays in AUTO and flies the bench's guidance (the sensor
    /// path alone over MAVLink), and says so.
    #[arg(long, conflicts_with = "mavlink")]
    pub mavlink_loopback: bool,
    /// Replay a logged flight (IGC) in place of sim-plant and sensor-bridge: one
    /// log-replay process publishes its nav and air data fix by fix; every other
    /// process is unchanged (lockstep only; the embedded `replay` scenario unless
    /// `--scenario` is given, and the particle filters' K2 from the flight's
    /// netto noise, as `updraft replay --k2 auto`; no estimator restarts; no particle
    /// cloud: at one tick per fix, 1–9 s of sim time, it would come every tick).
    #[arg(long, value_name = "FILE.igc", conflicts_with_all = ["mavlink", "mavlink_loopback"])]
    pub replay: Option<PathBuf>,
}

impl RunArgs {
    /// The processes this run starts: the bench, or with MAVLink the bridge in place
    /// of sensor-bridge (loopback) or of sim-plant and sensor-bridge (live), or with
    /// `--replay` the log replay in place of sim-plant and sensor-bridge.
    pub fn processes(&self) -> Vec<ComponentId> {
        if self.replay.is_some() {
            return std::iter::once(ComponentId::LogReplay)
                .chain(
                    ComponentId::ALL
                        .into_iter()
                        .filter(|c| !ComponentId::ROLES_OF_LOG_REPLAY.contains(c)),
                )
                .collect();
        }
        let live = self.mavlink.mavlink.is_some();
        let mut v: Vec<ComponentId> = ComponentId::ALL
            .into_iter()
            .filter(|c| match c {
                ComponentId::SensorBridge => !live && !self.mavlink_loopback,
                ComponentId::SimPlant => !live,
                _ => true,
            })
            .collect();
        if live || self.mavlink_loopback {
            v.insert(usize::from(!live), ComponentId::MavlinkBridge);
        }
        v
    }
}

/// The children, killed and reaped on drop whatever happens.
struct Children {
    procs: Vec<(ComponentId, Child, Option<ExitStatus>)>,
}

impl Children {
    fn alive(&self) -> usize {
        self.procs.iter().filter(|p| p.2.is_none()).count()
    }

    /// Reaps whoever exited; returns the newly exited.
    fn poll(&mut self) -> Vec<(ComponentId, ExitStatus)> {
        let mut out = Vec::new();
        for (id, child, status) in &mut self.procs {
            if status.is_none()
                && let Ok(Some(s)) = child.try_wait()
            {
                *status = Some(s);
                out.push((*id, s));
            }
        }
        out
    }

    /// Puts `child`, a new process of `id`, in the place of the one that exited.
    fn replace(&mut self, id: ComponentId, child: Child) {
        if let Some(p) = self.procs.iter_mut().find(|p| p.0 == id) {
            p.1 = child;
            p.2 = None;
        }
    }

    fn kill_all(&mut self) {
        for (_, child, status) in &mut self.procs {
            if status.is_none() {
                let _ = child.kill();
                *status = child.wait().ok();
            }
        }
    }
}

impl Drop for Children {
    fn drop(&mut self) {
        self.kill_all();
    }
}

/// Ticks of plant wall times the launcher keeps to match the components' acks against
/// (an ack more than this many ticks behind the plant's has no lag: at 50 Hz, 82 s).
const PLANT_WALL_TICKS: usize = 4096;

/// Values of each of the launcher's timing figures kept exactly (at 50 Hz, 82 s of
/// ticks; then a histogram, within 0.8 %).
const EXACT_TIMINGS: usize = 4096;

/// Figures the launcher collects from the acks (bounded memory: the percentiles are
/// [`Percentiles`]).
struct Figures {
    last_tick: Option<u64>,
    last_sim_s: f64,
    end_reason: Option<u32>,
    lateness_ns: Percentiles,
    on_time: u64,
    ticks_seen: u64,
    /// Plant ack wall time of the latest [`PLANT_WALL_TICKS`] ticks (realtime), for the
    /// latency: `(tick, wall ns)` at `tick % PLANT_WALL_TICKS`.
    plant_wall_ns: Vec<(u64, u64)>,
    latency_ns: Percentiles,
    /// Per component (indexed like `ComponentId::ALL`, realtime): wall time from the
    /// plant's start of a tick to the component's ack of it, ns.
    lag_ns: [Percentiles; 6],
    truth: Option<PlantTruth>,
    estimate: Option<ThermalEstimate>,
}

impl Default for Figures {
    fn default() -> Self {
        let timings = || Percentiles::with_exact_cap(EXACT_TIMINGS);
        Self {
            last_tick: None,
            last_sim_s: 0.0,
            end_reason: None,
            lateness_ns: timings(),
            on_time: 0,
            ticks_seen: 0,
            plant_wall_ns: Vec::new(),
            latency_ns: timings(),
            lag_ns: std::array::from_fn(|_| timings()),
            truth: None,
            estimate: None,
        }
    }
}

impl Figures {
    /// The latest estimate's localization error against the latest truth.
    fn loc_err_m(&self) -> Option<f64> {
        localization_error_m(self.estimate.as_ref()?, self.truth.as_ref()?)
    }
}

struct Observer {
    acks: Vec<AckIn>,
    truth: In<PlantTruth>,
    estimate: In<ThermalEstimate>,
    wakers: Vec<Waker>,
}

impl Observer {
    fn drain(&mut self, f: &mut Figures, realtime: bool) {
        for a in &mut self.acks {
            let of = a.of();
            let _ = a.drain(|ack| match of {
                ComponentId::SimPlant => {
                    if ack.flags & ack_flags::FINAL != 0 {
                        f.end_reason = Some(ack.end_reason);
                        return;
                    }
                    f.last_tick = Some(ack.header.tick);
                    f.last_sim_s = ack.header.sim_time_s();
                    if realtime {
                        f.ticks_seen += 1;
                        f.on_time += u64::from(ack.on_time);
                        f.lateness_ns.push(ack.start_lateness_ns as f64);
                        let k = ack.header.tick;
                        if f.plant_wall_ns.is_empty() {
                            f.plant_wall_ns = vec![(u64::MAX, 0); PLANT_WALL_TICKS];
                        }
                        f.plant_wall_ns[(k % PLANT_WALL_TICKS as u64) as usize] =
                            (k, ack.wall_time_ns);
                    }
                }
                c if realtime && ack.flags == 0 => {
                    let k = ack.header.tick;
                    if let Some(&(tick, p)) =
                        f.plant_wall_ns.get((k % PLANT_WALL_TICKS as u64) as usize)
                        && tick == k
                        && p > 0
                    {
                        let lag = ack.wall_time_ns.saturating_sub(p) as f64;
                        if c == ComponentId::ThermalEstimator
                            && ack.published[Topic::ThermalEstimate] > 0
                        {
                            f.latency_ns.push(lag);
                        }
                        if let Some(i) = ComponentId::ALL.iter().position(|x| *x == c) {
                            f.lag_ns[i].push(lag);
                        }
                    }
                }
                _ => {}
            });
        }
        if self.truth.drain().is_ok()
            && let Some(t) = self.truth.latest()
        {
            f.truth = Some(t);
        }
        if self.estimate.drain().is_ok()
            && let Some(e) = self.estimate.latest()
        {
            f.estimate = Some(e);
        }
    }

    fn shutdown_all(&self) {
        for w in &self.wakers {
            let _ = w.notify(wake_id::SHUTDOWN);
        }
    }
}

/// Starts component `id`; `restarted` > 0: the thermal-estimator that replaces the
/// one that crashed for the `restarted`-th time (`faults.kind = "restart"`).
fn spawn(
    id: ComponentId,
    args: &RunArgs,
    scenario_file: &std::path::Path,
    loopback_port: Option<u16>,
    restarted: u64,
) -> CliResult<Child> {
    let exe = std::env::current_exe()?;
    let mut cmd = Command::new(exe);
    cmd.arg("component")
        .arg(id.name())
        .arg("--bus")
        .arg(&args.bus)
        .arg("--scenario")
        .arg(scenario_file)
        .arg("--clock")
        .arg(args.clock.name())
        .stdin(Stdio::null())
        .stdout(Stdio::null());
    if let (Some(igc), ComponentId::LogReplay | ComponentId::FlightRecorder) = (&args.replay, id) {
        cmd.arg("--replay").arg(igc);
    }
    match id {
        ComponentId::FlightRecorder => {
            // The launcher created the file (new) before starting anyone; the recorder
            // replaces that empty file.
            cmd.arg("--out").arg(&args.out).arg("--force");
        }
        ComponentId::ThermalEstimator => {
            let hz = if args.replay.is_some() {
                0.0
            } else {
                args.cloud_hz
            };
            cmd.arg("--cloud-hz").arg(hz.to_string());
            if restarted > 0 {
                cmd.arg("--restarted").arg(restarted.to_string());
            }
        }
        ComponentId::MavlinkBridge => {
            match (&args.mavlink.mavlink, loopback_port) {
                (Some(a), _) => cmd.arg("--mavlink").arg(a.to_string()),
                (None, Some(p)) => cmd
                    .arg("--mavlink")
                    .arg(format!("udpin:127.0.0.1:{p}"))
                    .arg("--mavlink-loopback"),
                (None, None) => return Err("the mavlink-bridge needs an address".into()),
            };
            cmd.args(args.mavlink.child_flags());
        }
        ComponentId::SimPlant => {
            if let Some(p) = loopback_port {
                cmd.arg("--mavlink").arg(format!("udpout:127.0.0.1:{p}"));
            }
        }
        _ => {}
    }
    Ok(cmd.spawn().map_err(|e| format!("cannot start {id}: {e}"))?)
}

fn describe(status: &ExitStatus) -> String {
    use std::os::unix::process::ExitStatusExt;
    match (status.code(), status.signal()) {
        (Some(c), _) => format!("exit status {c}"),
        (None, Some(s)) => format!("killed by signal {s}"),
        _ => status.to_string(),
    }
}

/// Takes the bus for this launcher: an exclusive lock on a file named after it in the
/// temp dir, held until the launcher exits (the kernel drops it with the process, so
/// a killed run leaves nothing stale). A second start on the same bus fails here, at
/// once, however close together the two start.
fn lock_bus(bus: &str) -> CliResult<std::fs::File> {
    let safe: String = bus
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect();
    let path = std::env::temp_dir().join(format!("updraft-bus-{safe}.lock"));
    let f = std::fs::OpenOptions::new()
        .create(true)
        .truncate(false)
        .write(true)
        .open(&path)
        .map_err(|e| format!("cannot open the bus lock {}: {e}", path.display()))?;
    match f.try_lock() {
        Ok(()) => Ok(f),
        Err(std::fs::TryLockError::WouldBlock) => Err(format!(
            "bus {bus:?} is in use by another run (it holds {}); pass --bus NAME",
            path.display()
        )
        .into()),
        Err(std::fs::TryLockError::Error(e)) => {
            Err(format!("cannot lock {}: {e}", path.display()).into())
        }
    }
}

/// Runs the bench; its exit status is one of [`EXIT_STATUS_HELP`].
pub fn run(args: &RunArgs) -> CliResult<ExitCode> {
    // The children get the concrete scenario: a draw is resolved once, here, so every
    // process (and the recorder's metadata) has the same thermals.
    let base = match &args.replay {
        Some(_) => crate::replay_cmd::replay_scenario(&args.scenario)?,
        None => args.scenario.load()?,
    };
    let mut scenario = updraft_models::draw::resolve_draw(&base);
    scenario.validate()?;
    let mut replay_ticks = None;
    if let Some(igc) = &args.replay {
        if args.clock != ClockMode::Lockstep {
            return Err("--replay runs in lockstep only (a log's fixes are not paced)".into());
        }
        let replay = crate::replay_cmd::bench_replay(igc, &scenario)?;
        scenario.filter.k2_w = crate::replay_cmd::auto_k2_w(&replay, &scenario);
        replay_ticks = Some(replay.ticks.len() as u64);
    }
    if args.mavlink.mavlink.is_some()
        && scenario.guidance.target == updraft_interfaces::GuidanceTarget::Truth
    {
        eprintln!(
            "note: with a live autopilot there is no true thermal: guidance.target = truth \
             centres the passes on the aircraft (set guidance.target = \"estimate\"), and \
             the summary's errors against the truth are empty"
        );
    }
    if args.cloud_hz != 0.0 {
        crate::process::estimator::cloud_period_ns(args.cloud_hz, scenario.clock.plant_hz)?;
    }
    let _bus_lock = lock_bus(&args.bus)?;
    let (bus, cleaned) = Bus::open(&args.bus, updraft_runtime::LAUNCHER)?;
    if cleaned > 0 {
        eprintln!("removed {cleaned} dead node(s) of an earlier run");
    }
    let mut obs = Observer {
        acks: ComponentId::ALL
            .iter()
            .map(|c| bus.ack_subscriber(*c))
            .collect::<Result<Vec<_>, _>>()?,
        truth: bus.subscriber(Topic::PlantTruth)?,
        estimate: bus.subscriber(Topic::ThermalEstimate)?,
        wakers: ComponentId::ALL
            .iter()
            .map(|c| bus.waker(c.name()))
            .collect::<Result<Vec<_>, _>>()?,
    };
    let busy = ack_streams(&obs.acks, true);
    if !busy.is_empty() {
        return Err(format!(
            "bus {:?} is in use by another run ({} connected); pass --bus NAME",
            args.bus,
            busy.iter().map(|c| c.name()).collect::<Vec<_>>().join(", ")
        )
        .into());
    }
    // The output is checked, and created new, before any process starts.
    drop(updraft_interfaces::files::create_new(
        &args.out, args.force,
    )?);
    let scenario_file =
        std::env::temp_dir().join(format!("updraft-{}-{}.toml", args.bus, std::process::id()));
    std::fs::write(&scenario_file, scenario.to_toml())?;
    let result = supervise(
        args,
        &scenario,
        &scenario_file,
        &bus,
        &mut obs,
        replay_ticks,
    );
    let _ = std::fs::remove_file(&scenario_file);
    result
}

fn supervise(
    args: &RunArgs,
    scenario: &Scenario,
    scenario_file: &std::path::Path,
    bus: &Bus,
    obs: &mut Observer,
    replay_ticks: Option<u64>,
) -> CliResult<ExitCode> {
    let realtime = args.clock == ClockMode::Realtime;
    let wake = bus.wake_listener(updraft_runtime::LAUNCHER)?;
    let mut children = Children { procs: Vec::new() };
    let processes = args.processes();
    // The loopback's UDP port: a free one, taken from the system.
    let loopback_port = if args.mavlink_loopback {
        let s = std::net::UdpSocket::bind("127.0.0.1:0")?;
        Some(s.local_addr()?.port())
    } else {
        None
    };
    for id in processes.iter().copied() {
        let child = spawn(id, args, scenario_file, loopback_port, 0)?;
        eprintln!("updraft run: started {id} (pid {})", child.id());
        children.procs.push((id, child, None));
    }
    let crashes = updraft_interfaces::RestartPlan::of(scenario).map_or(0, |p| p.crashes());
    let mut restarts = 0u64;
    let total_ticks = replay_ticks.unwrap_or(scenario.total_ticks() + 1);
    let mut progress = Progress::new(total_ticks);
    let mut figures = Figures::default();
    let mut failures: Vec<String> = Vec::new();
    let start = Instant::now();
    let mut connected_at: Option<Instant> = None;
    let mut stopping_since: Option<Instant> = None;
    let mut ended_at: Option<Instant> = None;
    let mut wall_s = 0.0;

    let event_loop = EventLoop::new(wake);
    let exit = event_loop.run(|_| {
        obs.drain(&mut figures, realtime);
        if figures.end_reason.is_some() && ended_at.is_none() {
            ended_at = Some(Instant::now());
            wall_s = connected_at
                .map(|t| t.elapsed().as_secs_f64())
                .unwrap_or(0.0);
        }
        for (id, status) in children.poll() {
            let injected = id == ComponentId::ThermalEstimator
                && status.code() == Some(EXIT_INJECTED_CRASH)
                && restarts < crashes;
            // The injected crash of `faults.kind = "restart"`, the run already over
            // (realtime: the plant does not wait for a new process): nothing to do.
            if injected && figures.end_reason.is_some() {
                restarts += 1;
                continue;
            }
            // The injected crash during the run: a new process.
            if injected && stopping_since.is_none() {
                restarts += 1;
                match spawn(id, args, scenario_file, loopback_port, restarts) {
                    Ok(child) => {
                        eprintln!(
                            "updraft run: {id} crashed (fault injected, {restarts} of \
                             {crashes}); restarted it (pid {})",
                            child.id()
                        );
                        children.replace(id, child);
                        continue;
                    }
                    Err(e) => failures.push(format!("cannot restart {id}: {e}")),
                }
            }
            let expected = status.success() && figures.end_reason.is_some();
            if !expected && stopping_since.is_none() {
                failures.push(format!("{id} failed: {}", describe(&status)));
                stopping_since = Some(Instant::now());
                obs.shutdown_all();
            }
        }
        if children.alive() == 0 {
            return Ok(Flow::Done);
        }
        match connected_at {
            None => {
                let waiting = ack_streams(&obs.acks, false);
                if waiting.is_empty() {
                    connected_at = Some(Instant::now());
                    progress.start();
                    eprintln!("updraft run: all {} components connected", processes.len());
                } else if start.elapsed() > CONNECT_TIMEOUT && stopping_since.is_none() {
                    let names: Vec<&str> = waiting.iter().map(|c| c.name()).collect();
                    failures.push(format!(
                        "not connected after {} s: {}",
                        CONNECT_TIMEOUT.as_secs(),
                        names.join(", ")
                    ));
                    stopping_since = Some(Instant::now());
                    obs.shutdown_all();
                }
            }
            Some(_) => {
                if let Some(k) = figures.last_tick {
                    progress.update(k + 1, figures.last_sim_s, figures.loc_err_m());
                }
            }
        }
        let overdue = |t: Option<Instant>, limit: Duration| t.is_some_and(|t| t.elapsed() > limit);
        if overdue(stopping_since, STOP_TIMEOUT) || overdue(ended_at, STOP_TIMEOUT * 2) {
            for (id, _, st) in &children.procs {
                if st.is_none() {
                    failures.push(format!("{id} did not stop; killed"));
                }
            }
            children.kill_all();
            return Ok(Flow::Done);
        }
        Ok(Flow::WaitUntil(Instant::now() + POLL_PERIOD))
    })?;
    let interrupted = interrupted_code(exit);
    if interrupted.is_some() {
        // The children of a terminal's Ctrl-C got the signal too; tell them anyway
        // (a `kill -INT` reaches only this process) and give them time to finish.
        obs.shutdown_all();
        let deadline = Instant::now() + STOP_TIMEOUT;
        while children.alive() > 0 && Instant::now() < deadline {
            children.poll();
            // Bounded reaping during shutdown only; the run itself never polls.
            std::thread::sleep(Duration::from_millis(20));
        }
        children.kill_all();
    }
    progress.finish();
    obs.drain(&mut figures, realtime);
    if wall_s == 0.0 {
        wall_s = connected_at
            .map(|t| t.elapsed().as_secs_f64())
            .unwrap_or(0.0);
    }
    for (id, _, st) in &children.procs {
        if let Some(s) = st
            && !s.success()
            && interrupted.is_none()
            && failures.iter().all(|f| !f.starts_with(id.name()))
            && !(stopping_since.is_some() && s.code() == Some(i32::from(EXIT_STOPPED)))
            && !(crashes > 0 && s.code() == Some(EXIT_INJECTED_CRASH))
        {
            failures.push(format!("{id} failed: {}", describe(s)));
        }
    }

    // The summary comes from the file: what was recorded is what the run produced.
    let mut lost = 0;
    let mut health = Vec::new();
    let ticks_run = figures.last_tick.map_or(0, |k| k + 1);
    // A run that did not reach its end says why, not "unknown".
    let stopped_why = match exit {
        Exit::Signal(s) => Some(format!("interrupted ({})", s.name())),
        Exit::Orphaned => Some("interrupted (parent process gone)".to_string()),
        Exit::Done | Exit::ShutdownRequested => failures.first().map(|f| format!("stopped: {f}")),
    };
    match summarize_file(&args.out, scenario, figures.end_reason) {
        Ok((mut summary, file_lost, log)) => {
            lost = file_lost;
            if summary.end_reason.is_none() {
                summary.end_reason = stopped_why;
            }
            if !log.is_complete() {
                failures.push(format!(
                    "flight log {}: not finished by the recorder; the summary is of what \
                     could be read",
                    args.out.display()
                ));
            }
            health = crate::run_checks::health_lines(&crate::run_checks::last_health(&log));
            if realtime {
                health.extend(crate::run_checks::lag_lines(
                    &crate::run_checks::median_lags(&figures.lag_ns),
                ));
            }
            // Only a run that reached its end is held to its rates.
            if figures.end_reason.is_some() && failures.is_empty() && interrupted.is_none() {
                let on_time = realtime.then_some((figures.on_time, figures.ticks_seen));
                let d = crate::run_checks::deliveries(&log, ticks_run, &args.processes());
                let lags = crate::run_checks::median_lags(&figures.lag_ns);
                let last = crate::run_checks::last_health(&log);
                failures.extend(crate::run_checks::fell_behind(
                    &d, on_time, &last, &lags, scenario,
                ));
            }
            let printed = if args.json {
                out::println(serde_json::to_string_pretty(&summary)?)
            } else {
                out::println(&summary)
            };
            // A closed stdout is the reader's choice (the broken-pipe rule), not a
            // failure of the run; any other write error is.
            if let Err(e) = printed
                && !out::is_broken_pipe(&e)
            {
                failures.push(format!("cannot write the summary: {e}"));
            }
        }
        Err(e) => failures.push(format!("flight log {}: {e}", args.out.display())),
    }
    let sim_s = figures.last_sim_s;
    eprintln!(
        "  bench                {} clock, {} processes, {sim_s:.1} s of sim in {wall_s:.2} s wall ({:.0}x real time)",
        args.clock,
        processes.len(),
        sim_s / wall_s.max(1e-9)
    );
    if realtime && figures.ticks_seen > 0 {
        let ms = |v: Option<f64>| {
            v.map(|x| format!("{:.3} ms", x * 1e-6))
                .unwrap_or("-".into())
        };
        let lateness = figures.lateness_ns.percentiles(&[50.0, 99.0, 100.0]);
        eprintln!(
            "  tick jitter          p50 {}  p99 {}  max {}",
            ms(lateness[0]),
            ms(lateness[1]),
            ms(lateness[2]),
        );
        eprintln!(
            "  ticks on time        {:.3} % ({} of {})",
            100.0 * figures.on_time as f64 / figures.ticks_seen as f64,
            figures.on_time,
            figures.ticks_seen
        );
        // Every tick the plant ran counts: one whose ack this observer missed is
        // neither on time nor late above, so say so rather than let it vanish.
        if figures.ticks_seen != ticks_run {
            eprintln!(
                "  note: the plant ran {ticks_run} ticks; {} of their acks were not seen",
                ticks_run.abs_diff(figures.ticks_seen)
            );
        }
        let latency = figures.latency_ns.percentiles(&[50.0, 99.0]);
        eprintln!(
            "  truth-to-estimate    p50 {}  p99 {}  ({} estimates)",
            ms(latency[0]),
            ms(latency[1]),
            figures.latency_ns.count()
        );
    }
    for h in &health {
        eprintln!("  health               {h}");
    }
    eprintln!("  flight log           {}", args.out.display());
    if lost > 0 {
        failures.push(format!(
            "{lost} message(s) lost (see the file's loss counts)"
        ));
    }
    if interrupted.is_some() {
        eprintln!("updraft run: interrupted; the flight log holds the run so far");
    }
    for f in &failures {
        eprintln!("error: {f}");
    }
    Ok(if !failures.is_empty() {
        ExitCode::FAILURE
    } else if let Some(code) = interrupted {
        ExitCode::from(code)
    } else {
        ExitCode::SUCCESS
    })
}

/// Reads the recorded run back and summarises it with the pipeline's summary (streamed
/// from the file, also when the recorder did not finish it: the caller checks
/// [`FlightLog::is_complete`]); returns it, the number of lost messages and the log.
pub fn summarize_file(
    path: &std::path::Path,
    scenario: &Scenario,
    end_reason: Option<u32>,
) -> Result<(RunSummary, u64, FlightLog), String> {
    let log = FlightLog::open(path).map_err(|e| e.to_string())?;
    let mut summary = crate::log_cmd::stream_summary(&log, scenario, |_| {}).summary;
    summary.soaring = crate::log_cmd::soaring_of(&log, scenario);
    summary.end_reason = end_reason
        .and_then(RunEnd::from_code)
        .map(|e| e.name().to_string());
    let lost = log.losses().map(|r| r.total().lost).unwrap_or(0);
    summary.messages.lost = lost;
    Ok((summary, lost, log))
}
