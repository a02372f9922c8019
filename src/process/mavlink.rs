//! The mavlink-bridge process: the `updraft_mavlink_bridge` core between a MAVLink link
//! and the bus, in place of sensor-bridge (and of sim-plant with a live autopilot).
//!
//! - Live (`updraft run --mavlink ADDR`): the telemetry is the clock. Each ATTITUDE
//!   closes its tick; the bridge publishes the tick's acks as sim-plant (no truth) and
//!   as sensor-bridge (the tick's `NavState` and `AirData`), so energy-estimator, the
//!   estimator, guidance and the recorder run unchanged. It holds ticks back while the
//!   bench has not handled tick `k − d` (the plant's latency barrier) and ends the run
//!   at the scenario's duration of telemetry time, or on Ctrl-C.
//! - Loopback (`--mavlink-loopback`): sim-plant keeps the clock and speaks MAVLink as a
//!   simulated autopilot; the bridge handles tick `k` once the plant has acknowledged
//!   it and the tick's telemetry (its SYSTEM_TIME marker) has arrived over UDP.
//!
//! Either way it sends each estimate back as NAMED_VALUE_FLOAT, the guidance as GUIDED
//! commands when the operator allowed it, a heartbeat every second, and reports the
//! link, the fallbacks in use and the refused packets in its Health (state degraded)
//! and on standard error. Its Health and acks carry the codes of the roles it takes.
//! At the end it prints its counts and the telemetry-in → estimate-out latency.
//!
//! A reader thread blocks on the link and wakes the process through its own wake-up
//! service; the process also listens on sim-plant's, which guidance notifies after
//! every tick, and on guidance's, which the estimator notifies after each estimate, so
//! an estimate goes out as soon as it is published.

use std::collections::VecDeque;
use std::io::{Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream, UdpSocket};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, Sender, channel};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use updraft_interfaces::stats::{percentile_sorted, sorted_finite};
use updraft_interfaces::{
    AirData, GuidanceCommand, Health, NavState, ThermalEstimate, TickAck, Topic, TopicCounts,
    ack_flags,
};
use updraft_mavlink_bridge::{
    Address, BridgeConfig, LinkState, MavlinkBridge, autopilot::SimAutopilot, degradation,
};
use updraft_runtime::health::{Counters, HealthReporter, state};
use updraft_runtime::shell::{Ending, ProcessConfig, open_bus};
use updraft_runtime::{
    AckGate, AckIn, AckOut, Barrier, Bus, ComponentId, EventLoop, Exit, Flow, GateState, In, Out,
    RuntimeError, Waker, wake_id,
};

/// Loopback: how long the bridge waits for a tick's telemetry once the plant has
/// acknowledged the tick, before it publishes the tick empty (a lost datagram).
pub const LOOPBACK_TELEMETRY_TIMEOUT: Duration = Duration::from_secs(1);
/// How often the bridge looks at its link when nothing arrives (heartbeat, loss).
pub const POLL_PERIOD: Duration = Duration::from_millis(100);
/// Loopback: while a tick the plant has acknowledged waits for its telemetry, the
/// bridge looks again this often (the link thread's wake-up is the normal path).
pub const HELD_TICK_RECHECK: Duration = Duration::from_millis(1);
/// Live: ticks the bridge holds while the bench catches up (≈ 80 s at 50 Hz); older
/// ones are dropped and counted late, so memory stays bounded.
pub const MAX_HELD_TICKS: usize = 4096;

fn cfg_err(m: impl std::fmt::Display) -> RuntimeError {
    RuntimeError::Config(format!("mavlink-bridge: {m}"))
}

type SendFn = Box<dyn FnMut(&[u8]) -> std::io::Result<()> + Send>;

/// Writes one line to standard error in a single write (`eprintln!` may split a line
/// into several writes, which interleave with the other processes' on a shared pipe).
macro_rules! say {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let line = format!("{}\n", format_args!($($arg)*));
        let _ = std::io::stderr().write_all(line.as_bytes());
    }};
}

/// Wake-ups of the bridge the link thread could not deliver (printed at the end; the
/// bridge then finds the data at its next timed look, [`HELD_TICK_RECHECK`]).
static WAKE_FAILURES: AtomicU64 = AtomicU64::new(0);

/// Hands bytes read from the link to the bridge and wakes it; false once the bridge
/// has gone (the reader thread then ends).
fn forward(tx: &std::sync::mpsc::Sender<Rx>, waker: &Option<(Bus, Waker)>, bytes: &[u8]) -> bool {
    let item = Rx::Bytes {
        at: Instant::now(),
        bytes: bytes.to_vec(),
    };
    if tx.send(item).is_err() {
        return false;
    }
    wake(waker);
    true
}

fn wake(waker: &Option<(Bus, Waker)>) {
    let ok = waker
        .as_ref()
        .is_some_and(|(_, w)| w.notify(wake_id::DATA).is_ok());
    if !ok {
        WAKE_FAILURES.fetch_add(1, Ordering::Relaxed);
    }
}

/// The write side of the link, set by the reader thread once the peer is known.
#[derive(Clone, Default)]
struct LinkOut(Arc<Mutex<Option<SendFn>>>);

impl LinkOut {
    fn set(&self, f: SendFn) {
        if let Ok(mut g) = self.0.lock() {
            *g = Some(f);
        }
    }
    /// Sends one frame; false if the peer is not known yet or the send failed.
    fn send(&self, bytes: &[u8]) -> bool {
        match self.0.lock() {
            Ok(mut g) => g.as_mut().is_some_and(|f| f(bytes).is_ok()),
            Err(_) => false,
        }
    }
}

/// What the reader thread hands over.
enum Rx {
    Bytes { at: Instant, bytes: Vec<u8> },
    Failed(String),
}

fn udp_send(sock: UdpSocket, peer: Option<SocketAddr>) -> SendFn {
    Box::new(move |b| match peer {
        Some(p) => sock.send_to(b, p).map(|_| ()),
        None => sock.send(b).map(|_| ()),
    })
}

/// Opens the link and starts its reader thread; returns whether it carries
/// datagrams.
fn open_link(
    addr: &Address,
    bus: &str,
    out: LinkOut,
    tx: Sender<Rx>,
    fifo_priority: Option<i32>,
) -> Result<bool, RuntimeError> {
    let bus = bus.to_string();
    // Realtime: the thread takes the process's SCHED_FIFO class itself (a new thread
    // does not inherit it: SCHED_RESET_ON_FORK), or a loaded machine delays every
    // datagram by milliseconds.
    let fifo = move || {
        if let Some(p) = fifo_priority {
            let _ = updraft_runtime::realtime::enter_fifo(p);
        }
    };
    // The thread's own node: iceoryx2 ports stay in the thread that made them.
    let notifier = move || -> Option<(Bus, Waker)> {
        let b = Bus::open_sibling(&bus, "mavlink-bridge-rx").ok()?;
        let w = b.waker(ComponentId::MavlinkBridge.name()).ok()?;
        Some((b, w))
    };
    let spawn = |name: &str, f: Box<dyn FnOnce() + Send>| {
        std::thread::Builder::new()
            .name(name.into())
            .spawn(f)
            .map(|_| ())
            .map_err(|e| cfg_err(format!("cannot start the link thread: {e}")))
    };
    match addr.clone() {
        Address::UdpIn(a) | Address::UdpOut(a) => {
            let listen = matches!(addr, Address::UdpIn(_));
            let sock = if listen {
                UdpSocket::bind(a)
            } else {
                UdpSocket::bind(if a.is_ipv4() { "0.0.0.0:0" } else { "[::]:0" })
                    .and_then(|s| s.connect(a).map(|_| s))
            }
            .map_err(|e| cfg_err(format!("{addr}: {e}")))?;
            let writer = sock
                .try_clone()
                .map_err(|e| cfg_err(format!("{addr}: {e}")))?;
            let mut writer = Some(writer);
            if !listen && let Some(w) = writer.take() {
                out.set(udp_send(w, None));
            }
            let mut peer: Option<SocketAddr> = None;
            spawn(
                "mavlink-rx",
                Box::new(move || {
                    fifo();
                    let waker = notifier();
                    let mut buf = vec![0u8; 65536];
                    loop {
                        let r = if listen {
                            sock.recv_from(&mut buf).map(|(n, from)| (n, Some(from)))
                        } else {
                            sock.recv(&mut buf).map(|n| (n, None))
                        };
                        match r {
                            Ok((n, from)) => {
                                if listen && peer.is_none() {
                                    peer = from;
                                    if let Some(w) = writer.take() {
                                        out.set(udp_send(w, peer));
                                    }
                                }
                                if !forward(&tx, &waker, &buf[..n]) {
                                    return;
                                }
                            }
                            // A udpout peer not listening yet: try again.
                            Err(e) if e.kind() == std::io::ErrorKind::ConnectionRefused => {
                                std::thread::sleep(Duration::from_millis(50));
                            }
                            Err(e) => {
                                let _ = tx.send(Rx::Failed(e.to_string()));
                                return;
                            }
                        }
                    }
                }),
            )?;
            Ok(true)
        }
        Address::TcpOut(_) | Address::TcpIn(_) | Address::Serial { .. } => {
            let a = addr.clone();
            spawn(
                "mavlink-rx",
                Box::new(move || {
                    fifo();
                    let waker = notifier();
                    let opened: std::io::Result<(Box<dyn Read + Send>, SendFn)> = (|| {
                        let (r, w): (Box<dyn Read + Send>, Box<dyn Write + Send>) = match &a {
                            Address::TcpOut(s) => {
                                let t = TcpStream::connect(s)?;
                                t.set_nodelay(true)?;
                                (Box::new(t.try_clone()?), Box::new(t))
                            }
                            Address::TcpIn(s) => {
                                let (t, _) = TcpListener::bind(s)?.accept()?;
                                t.set_nodelay(true)?;
                                (Box::new(t.try_clone()?), Box::new(t))
                            }
                            Address::Serial { device, baud } => {
                                let f = open_serial(device, *baud)?;
                                (Box::new(f.try_clone()?), Box::new(f))
                            }
                            _ => unreachable!("datagram kinds are handled above"),
                        };
                        let mut w = w;
                        Ok((r, Box::new(move |b: &[u8]| w.write_all(b)) as SendFn))
                    })(
                    );
                    let (mut reader, writer) = match opened {
                        Ok(x) => x,
                        Err(e) => {
                            let _ = tx.send(Rx::Failed(format!("{a}: {e}")));
                            return;
                        }
                    };
                    out.set(writer);
                    let mut buf = vec![0u8; 4096];
                    loop {
                        match reader.read(&mut buf) {
                            Ok(0) => {
                                let _ = tx.send(Rx::Failed(format!("{a}: closed by the peer")));
                                return;
                            }
                            Ok(n) => {
                                if !forward(&tx, &waker, &buf[..n]) {
                                    return;
                                }
                            }
                            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                            Err(e) => {
                                let _ = tx.send(Rx::Failed(format!("{a}: {e}")));
                                return;
                            }
                        }
                    }
                }),
            )?;
            Ok(false)
        }
    }
}

/// Opens a serial device raw at `baud` (8N1, no flow control).
fn open_serial(device: &str, baud: u32) -> std::io::Result<std::fs::File> {
    use std::os::fd::AsRawFd;
    use std::os::unix::fs::OpenOptionsExt;
    let f = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .custom_flags(libc::O_NOCTTY)
        .open(device)?;
    let speed = match baud {
        9600 => libc::B9600,
        19200 => libc::B19200,
        38400 => libc::B38400,
        57600 => libc::B57600,
        115200 => libc::B115200,
        230400 => libc::B230400,
        460800 => libc::B460800,
        500000 => libc::B500000,
        921600 => libc::B921600,
        _ => libc::B1500000,
    };
    // SAFETY: `t` is a plain C struct filled by tcgetattr before it is read; the fd is
    // open for the whole block; the calls touch only that struct and the terminal.
    unsafe {
        let mut t: libc::termios = std::mem::zeroed();
        if libc::tcgetattr(f.as_raw_fd(), &mut t) != 0 {
            return Err(std::io::Error::last_os_error());
        }
        libc::cfmakeraw(&mut t);
        t.c_cflag |= libc::CLOCAL | libc::CREAD;
        t.c_cflag &= !libc::CRTSCTS;
        t.c_cc[libc::VMIN] = 1;
        t.c_cc[libc::VTIME] = 0;
        libc::cfsetispeed(&mut t, speed);
        libc::cfsetospeed(&mut t, speed);
        if libc::tcsetattr(f.as_raw_fd(), libc::TCSANOW, &t) != 0 {
            return Err(std::io::Error::last_os_error());
        }
    }
    Ok(f)
}

/// A tick waiting to be published.
struct Pending {
    tick: u64,
    sim_time_ns: u64,
    /// The telemetry that closed it arrived at.
    received: Instant,
    output: updraft_mavlink_bridge::BridgeOutput,
}

struct BridgeShell {
    core: MavlinkBridge,
    start: Instant,
    live: bool,
    total_ticks: u64,
    rx: Receiver<Rx>,
    datagram: bool,
    link_out: LinkOut,
    send_failures: u64,
    last_rx: Option<Instant>,
    /// Loopback: datagrams not yet fed to the core.
    inbox: VecDeque<(Instant, Vec<u8>)>,
    nav_out: Out<NavState>,
    air_out: Out<AirData>,
    health_out: Out<Health>,
    estimate_in: In<ThermalEstimate>,
    command_in: In<GuidanceCommand>,
    sensor_ack: AckOut,
    /// Live: the plant's ack stream (the bridge is the clock).
    plant_ack: Option<AckOut>,
    /// Loopback: the plant's acks; live: the others', for the barrier.
    plant_acks: Option<AckIn>,
    gate: AckGate,
    held: Option<(u64, u64, Instant)>,
    down_acks: Vec<AckIn>,
    barrier: Barrier,
    energy: Waker,
    recorder: Waker,
    everyone: Vec<Waker>,
    health: HealthReporter,
    counters: Counters,
    next: u64,
    queue: VecDeque<Pending>,
    /// Telemetry receipt per published tick, for the latency.
    received: VecDeque<(u64, Instant)>,
    latency_ns: Vec<f64>,
    ended: bool,
    /// Live: every other component is up (before that the telemetry is not ticked).
    bench_up: bool,
    shown_link: LinkState,
    shown_degradation: u32,
    shown_unknown: u64,
    shown_v1: bool,
    failed: Option<String>,
    /// The lockstep clock (the loopback then orders commands and telemetry).
    lockstep: bool,
    /// Guidance's commands handled: up to this tick (exclusive).
    commands_through: u64,
    /// Link losses a Health report has said.
    losses_reported: u64,
    /// Lockstep loopback: waiting for guidance's command before tick `.0` since `.1`.
    command_wait: Option<(u64, Instant)>,
}

impl BridgeShell {
    fn now_ns(&self, t: Instant) -> u64 {
        t.saturating_duration_since(self.start).as_nanos() as u64
    }

    fn flush(&mut self) {
        for f in self.core.take_outbox() {
            if !self.link_out.send(&f) {
                self.send_failures += 1;
            }
        }
    }

    /// Takes what the link thread received. Live: into the core at once (each
    /// ATTITUDE closes its tick). Loopback: queued, and fed one datagram at a time as
    /// the plant's ticks come ([`Self::feed_until`]), so a tick's data are never
    /// overtaken by the next tick's.
    fn drain_link(&mut self) {
        while let Ok(item) = self.rx.try_recv() {
            match item {
                Rx::Bytes { at, bytes } if self.live => self.feed(at, &bytes),
                Rx::Bytes { at, bytes } => self.inbox.push_back((at, bytes)),
                Rx::Failed(why) => self.failed = Some(why),
            }
        }
    }

    fn feed(&mut self, at: Instant, bytes: &[u8]) {
        let t = self.now_ns(at);
        self.core.receive(t, bytes, self.datagram);
        self.last_rx = Some(at);
    }

    /// Loopback: feeds queued datagrams until the telemetry reaches `t_ns`.
    fn feed_until(&mut self, t_ns: u64) -> bool {
        while !self.core.has_reached(t_ns) {
            let Some((at, bytes)) = self.inbox.pop_front() else {
                return false;
            };
            self.feed(at, &bytes);
        }
        true
    }

    fn report_changes(&mut self) {
        let link = self.core.link();
        if link != self.shown_link {
            match link {
                LinkState::Up => say!(
                    "mavlink-bridge: link up: autopilot system {}",
                    self.core.autopilot_system().unwrap_or(0)
                ),
                LinkState::Lost => say!(
                    "mavlink-bridge: link lost (no HEARTBEAT): commanding stopped, estimates held"
                ),
                LinkState::Waiting => {}
            }
            self.shown_link = link;
        }
        let d = self.core.degradation();
        if d != self.shown_degradation {
            let now = degradation::describe(d & !self.shown_degradation);
            if !now.is_empty() {
                say!("mavlink-bridge: Ėa degraded: {}", now.join("; "));
            }
            self.shown_degradation = d;
        }
        let s = self.core.stats();
        if s.frames.unknown_message > self.shown_unknown && self.shown_unknown == 0 {
            say!(
                "mavlink-bridge: packets with message ids the ardupilotmega dialect does not \
                 define (id {}): ignored and counted; is the autopilot on another dialect?",
                s.frames.last_unknown_id.unwrap_or(0)
            );
        }
        self.shown_unknown = s.frames.unknown_message;
        if s.frames.v1_frames > 0 && !self.shown_v1 {
            say!(
                "mavlink-bridge: the autopilot speaks MAVLink 1 (decoded; MAVLink 2 is \
                 expected: set its SERIALn_PROTOCOL to 2)"
            );
            self.shown_v1 = true;
        }
    }

    /// Publishes one tick (nav, air, Health, the acks) and wakes energy-estimator.
    fn publish(&mut self, p: &Pending) -> Result<(), RuntimeError> {
        let mut published = TopicCounts::default();
        if let Some(n) = &p.output.nav {
            self.nav_out.send(n, &mut published)?;
        }
        if let Some(a) = &p.output.air {
            self.air_out.send(a, &mut published)?;
        }
        if p.output.nav.is_none() || p.output.air.is_none() {
            self.counters.missing_inputs += 1;
        }
        self.counters.ticks_handled += 1;
        self.counters.rejected_inputs = self.core.rejected_inputs();
        if self.health.due(p.tick) {
            // A loss since the last report is reported even if the link is back: while
            // a live link is silent no tick (and so no Health) is published.
            let lost = self.core.stats().link_losses > self.losses_reported;
            let st = if self.core.link() != LinkState::Up || self.core.degradation() != 0 || lost {
                state::DEGRADED
            } else {
                state::RUNNING
            };
            let h = self
                .health
                .report(p.tick, p.sim_time_ns, st, &self.counters);
            self.health_out.send(&h, &mut published)?;
            self.losses_reported = self.core.stats().link_losses;
        }
        if let Some(plant) = &mut self.plant_ack {
            plant.send(p.tick, p.sim_time_ns, TopicCounts::default(), 0)?;
        }
        self.sensor_ack.send(p.tick, p.sim_time_ns, published, 0)?;
        self.barrier.acknowledge(ComponentId::SensorBridge, p.tick);
        self.received.push_back((p.tick, p.received));
        while self.received.len() > 1024 {
            self.received.pop_front();
        }
        Ok(())
    }

    /// Guidance's commands to the autopilot (GUIDED commands when allowed; the core
    /// decides), rate-limited on the telemetry's time. Loopback: each tick's commands
    /// are followed by the tick marker the simulated autopilot waits for.
    fn handle_commands(&mut self) -> Result<(), RuntimeError> {
        self.command_in.drain()?;
        let tel = self.core.telemetry_time_ns().unwrap_or(0);
        while let Some(c) = self.command_in.queue().pop_front() {
            self.core.command(tel, &c);
            if !self.live {
                self.core.tick_marker(c.header.sim_time_ns);
            }
            self.commands_through = self.commands_through.max(c.header.tick + 1);
        }
        self.flush();
        Ok(())
    }

    /// Lockstep loopback: whether tick `self.next`'s telemetry may be fed, i.e.
    /// guidance's command of the tick before has been turned into MAVLink (so the
    /// commands are made from the telemetry of their own tick, whatever the
    /// scheduling). A command that does not come within
    /// [`LOOPBACK_TELEMETRY_TIMEOUT`] is not waited for (counted missing).
    fn commands_caught_up(&mut self) -> Result<bool, RuntimeError> {
        if !self.lockstep || self.next == 0 || self.commands_through >= self.next {
            return Ok(true);
        }
        self.handle_commands()?;
        if self.commands_through >= self.next {
            self.command_wait = None;
            return Ok(true);
        }
        let since = match self.command_wait {
            Some((k, t)) if k == self.next => t,
            _ => {
                let now = Instant::now();
                self.command_wait = Some((self.next, now));
                now
            }
        };
        if since.elapsed() >= LOOPBACK_TELEMETRY_TIMEOUT {
            self.counters.missing_inputs += 1;
            self.commands_through = self.next;
            self.command_wait = None;
            return Ok(true);
        }
        Ok(false)
    }

    fn step_loopback(&mut self) -> Result<Flow, RuntimeError> {
        if let Some(a) = &mut self.plant_acks {
            let g = &mut self.gate;
            a.drain(|ack| g.push(ComponentId::SimPlant, ack))?;
        }
        let mut handled = false;
        loop {
            if self.held.is_none() {
                if !self.commands_caught_up()? {
                    break;
                }
                match self.gate.take(self.next) {
                    GateState::Ready(acks) => {
                        self.held = Some((self.next, acks[0].header.sim_time_ns, Instant::now()))
                    }
                    GateState::Waiting => break,
                    GateState::Finished => {
                        self.ended = true;
                        break;
                    }
                }
            }
            let Some((tick, t_ns, since)) = self.held else {
                break;
            };
            let reached = self.feed_until(t_ns);
            if !reached && since.elapsed() < LOOPBACK_TELEMETRY_TIMEOUT {
                break;
            }
            let output = if reached {
                self.core.sample(tick)
            } else {
                Default::default()
            };
            let p = Pending {
                tick,
                sim_time_ns: t_ns,
                received: self.last_rx.unwrap_or_else(Instant::now),
                output,
            };
            self.publish(&p)?;
            self.held = None;
            self.next += 1;
            handled = true;
        }
        if handled {
            self.energy.notify(wake_id::DATA)?;
        }
        Ok(Flow::Wait)
    }

    fn step_live(&mut self) -> Result<Flow, RuntimeError> {
        if !self.bench_up {
            // Tick 0 is the first attitude once every component can take it.
            self.core.restart_clock();
            return Ok(Flow::Wait);
        }
        for a in &mut self.down_acks {
            let of = a.of();
            let b = &mut self.barrier;
            a.drain(|ack| b.acknowledge(of, ack.header.tick))?;
        }
        while let Some(t) = self.core.take_live_tick() {
            if t.tick < self.total_ticks {
                self.queue.push_back(Pending {
                    tick: t.tick,
                    sim_time_ns: t.sim_time_ns,
                    received: self
                        .start
                        .checked_add(Duration::from_nanos(t.received_ns))
                        .unwrap_or(self.start),
                    output: t.output,
                });
                if self.queue.len() > MAX_HELD_TICKS {
                    // Published empty, so the bench's tick sequence has no hole.
                    if let Some(mut old) = self.queue.pop_front() {
                        old.output = Default::default();
                        self.counters.late_inputs += 1;
                        self.publish(&old)?;
                        self.next = old.tick + 1;
                    }
                }
            }
        }
        let mut handled = false;
        while let Some(p) = self.queue.front() {
            if !self.barrier.may_start(p.tick) {
                break;
            }
            let p = self.queue.pop_front().expect("front exists");
            self.publish(&p)?;
            self.next = p.tick + 1;
            handled = true;
        }
        if handled {
            self.energy.notify(wake_id::DATA)?;
            self.recorder.notify(wake_id::DATA)?;
        }
        if self.next >= self.total_ticks && self.barrier.all_handled(self.next) {
            self.finish(ack_flags::END_DURATION_REACHED)?;
            self.ended = true;
        }
        Ok(Flow::Wait)
    }

    /// Live: the plant's last word (everyone may exit).
    fn finish(&mut self, reason: u32) -> Result<(), RuntimeError> {
        if let Some(plant) = &mut self.plant_ack {
            plant.send_ack(TickAck::final_ack(0, self.next, reason))?;
            for w in &self.everyone {
                w.notify(wake_id::DATA)?;
            }
        }
        Ok(())
    }

    fn step(&mut self) -> Result<Flow, RuntimeError> {
        self.drain_link();
        if let Some(why) = self.failed.take() {
            return Err(RuntimeError::Component(format!(
                "mavlink-bridge: link: {why}"
            )));
        }
        let now = self.now_ns(Instant::now());
        if self.live && !self.bench_up {
            self.bench_up = updraft_runtime::bus::ack_streams(&self.down_acks, false).is_empty();
        }
        // Live: the companion announces itself (heartbeat, stream requests) once the
        // bench can take telemetry.
        if !self.live || self.bench_up {
            self.core.poll(now);
        }
        let flow = if self.live {
            self.step_live()?
        } else {
            self.step_loopback()?
        };
        self.estimate_in.drain()?;
        while let Some(e) = self.estimate_in.queue().pop_front() {
            self.core.publish_estimate(&e);
            self.flush();
            let sent = Instant::now();
            if let Some((_, rx)) = self.received.iter().find(|(k, _)| *k == e.header.tick) {
                self.latency_ns
                    .push(sent.saturating_duration_since(*rx).as_nanos() as f64);
            }
        }
        self.handle_commands()?;
        self.report_changes();
        if self.ended {
            return Ok(Flow::Done);
        }
        let next = if self.held.is_some() || self.command_wait.is_some() {
            HELD_TICK_RECHECK
        } else {
            POLL_PERIOD
        };
        Ok(match flow {
            Flow::Done => Flow::Done,
            _ => Flow::WaitUntil(Instant::now() + next),
        })
    }

    fn print_summary(&self) {
        let s = self.core.stats();
        let f = s.frames;
        say!(
            "mavlink-bridge: {} frames; refused: {} bad checksum, {} unknown id, {} bad payload; \
             {} MAVLink 1; {} from other systems; {} bad values; {} bytes of noise",
            f.frames,
            f.bad_checksum,
            f.unknown_message,
            f.bad_payload,
            f.v1_frames,
            s.foreign_frames,
            s.rejected_values,
            f.garbage_bytes
        );
        say!(
            "mavlink-bridge: commands sent {}, rate-limited {}, refused {}, withheld {}; \
             estimates sent {}; link losses {}; unsent frames {}",
            s.commands_sent,
            s.commands_rate_limited,
            s.commands_refused,
            s.commands_withheld,
            s.estimates_sent,
            s.link_losses,
            self.send_failures
        );
        let missed = WAKE_FAILURES.load(Ordering::Relaxed);
        if missed > 0 {
            say!("mavlink-bridge: note: {missed} wake-ups from the link thread not delivered");
        }
        let l = sorted_finite(self.latency_ns.iter().copied());
        let ms = |v: Option<f64>| v.map_or("-".into(), |x| format!("{:.3} ms", x * 1e-6));
        say!(
            "mavlink-bridge: telemetry-in to estimate-out  p50 {}  p99 {}  max {}  ({} estimates)",
            ms(percentile_sorted(&l, 50.0)),
            ms(percentile_sorted(&l, 99.0)),
            ms(percentile_sorted(&l, 100.0)),
            l.len()
        );
    }
}

pub fn run(cfg: &ProcessConfig) -> Result<Ending, RuntimeError> {
    let me = ComponentId::MavlinkBridge;
    let o = &cfg.mavlink;
    let address: Address = o
        .address
        .as_deref()
        .ok_or_else(|| cfg_err("needs --mavlink ADDRESS"))?
        .parse()
        .map_err(cfg_err)?;
    let eff = o.propulsive_efficiency.unwrap_or(1.0);
    if !(eff.is_finite() && eff > 0.0 && eff <= 1.0) {
        return Err(cfg_err(format!(
            "--mavlink-efficiency must be in (0, 1], got {eff}"
        )));
    }
    let live = !o.loopback;
    let s = &cfg.scenario;
    let core = MavlinkBridge::new(
        s,
        BridgeConfig {
            autopilot_system: o.system,
            command: o.command,
            propulsive_efficiency: eff,
            live_clock: live,
            ..Default::default()
        },
    );
    let bus = open_bus(me, cfg)?;
    let (tx, rx) = channel();
    let link_out = LinkOut::default();
    let wake = bus.wake_listener(me.name())?;
    let fifo = (cfg.clock == updraft_runtime::ClockMode::Realtime)
        .then(|| updraft_runtime::realtime::fifo_priority(me));
    let datagram = open_link(&address, &cfg.bus, link_out.clone(), tx, fifo)?;
    let others: Vec<ComponentId> = [
        ComponentId::EnergyEstimator,
        ComponentId::ThermalEstimator,
        ComponentId::SoaringGuidance,
        ComponentId::FlightRecorder,
    ]
    .into();
    let mut shell = BridgeShell {
        core,
        start: Instant::now(),
        live,
        total_ticks: s.total_ticks() + 1,
        rx,
        datagram,
        link_out,
        send_failures: 0,
        last_rx: None,
        inbox: VecDeque::new(),
        nav_out: bus.publisher(Topic::NavState)?,
        air_out: bus.publisher(Topic::AirData)?,
        health_out: bus.publisher(Topic::Health)?,
        estimate_in: bus.subscriber(Topic::ThermalEstimate)?,
        command_in: bus.subscriber(Topic::GuidanceCommand)?,
        plant_acks: if live {
            None
        } else {
            Some(bus.ack_subscriber(ComponentId::SimPlant)?)
        },
        gate: AckGate::new(&[ComponentId::SimPlant]),
        held: None,
        down_acks: if live {
            others
                .iter()
                .map(|c| bus.ack_subscriber(*c))
                .collect::<Result<Vec<_>, _>>()?
        } else {
            Vec::new()
        },
        barrier: Barrier::new(s.command_latency_ticks())
            .with_restarts(updraft_interfaces::RestartPlan::of(s)),
        energy: bus.waker(ComponentId::EnergyEstimator.name())?,
        recorder: bus.waker(ComponentId::FlightRecorder.name())?,
        everyone: others
            .iter()
            .map(|c| bus.waker(c.name()))
            .collect::<Result<Vec<_>, _>>()?,
        health: HealthReporter::new(ComponentId::SensorBridge, s),
        counters: Counters::default(),
        next: 0,
        queue: VecDeque::new(),
        received: VecDeque::new(),
        latency_ns: Vec::new(),
        ended: false,
        bench_up: false,
        shown_link: LinkState::Waiting,
        shown_degradation: 0,
        shown_unknown: 0,
        shown_v1: false,
        failed: None,
        lockstep: cfg.clock == updraft_runtime::ClockMode::Lockstep,
        commands_through: 0,
        losses_reported: 0,
        command_wait: None,
        // The ack publishers last: their existence says this process is up.
        plant_ack: if live {
            Some(bus.ack_publisher(ComponentId::SimPlant)?)
        } else {
            None
        },
        sensor_ack: bus.ack_publisher(ComponentId::SensorBridge)?,
    };
    // Guidance wakes sim-plant after every tick: listen there too; and on guidance's
    // own, which the estimator wakes after each estimate (in realtime guidance may run
    // a tick before its estimate is in: without this the estimate would wait a tick).
    let plant_wake = bus.wake_listener(ComponentId::SimPlant.name())?;
    let guidance_wake = bus.wake_listener(ComponentId::SoaringGuidance.name())?;
    for of in [ComponentId::SimPlant.name(), updraft_runtime::LAUNCHER] {
        bus.waker(of)?.notify(wake_id::READY)?;
    }
    say!(
        "mavlink-bridge: {} on {address}; commands {}",
        if live {
            "live autopilot"
        } else {
            "loopback autopilot"
        },
        if o.command {
            "on (--mavlink-command)"
        } else {
            "off (estimates only)"
        }
    );
    let exit = EventLoop::new(wake)
        .also_on(plant_wake)
        .also_on(guidance_wake)
        .run(|_| shell.step());
    let exit = match exit {
        Ok(e) => e,
        Err(e) => {
            shell.print_summary();
            let _ = shell.finish(ack_flags::END_STOPPED);
            return Err(e);
        }
    };
    shell.print_summary();
    match exit {
        Exit::Done => Ok(Ending::Completed),
        other => {
            let _ = shell.finish(ack_flags::END_STOPPED);
            Ok(Ending::Stopped(other))
        }
    }
}

/// sim-plant's simulated autopilot (loopback): the sensor-bridge core on the plant's
/// truth, its messages as MAVLink to the bridge over UDP, and the GUIDED commands that
/// come back, flown (see [`updraft_mavlink_bridge::autopilot`]).
pub struct AutopilotLink {
    sock: UdpSocket,
    sensors: updraft_sensor_bridge::SensorBridge,
    autopilot: SimAutopilot,
    /// Its navigation state: the sensors' latest.
    nav: Option<NavState>,
    send_failures: u64,
    /// Lockstep: ticks whose commands' marker did not come in time.
    missed_markers: u64,
    /// Sim time GUIDED was entered, ns.
    guided_since_ns: Option<u64>,
    /// Datagrams received and not yet applied (lockstep: they wait for their tick).
    inbox: VecDeque<Vec<u8>>,
    buf: Vec<u8>,
}

/// Lockstep loopback: how long the simulated autopilot waits for the companion's
/// marker of the guidance tick whose commands act now.
pub const COMMAND_MARKER_TIMEOUT: Duration = Duration::from_secs(1);

impl AutopilotLink {
    /// `address`: `udpout:HOST:PORT`, the bridge's `udpin`.
    pub fn open(
        address: &str,
        scenario: &updraft_interfaces::Scenario,
    ) -> Result<Self, RuntimeError> {
        let to = match address.parse::<Address>().map_err(cfg_err)? {
            Address::UdpOut(a) => a,
            other => {
                return Err(RuntimeError::Config(format!(
                    "sim-plant: the simulated autopilot speaks udpout:HOST:PORT, got {other}"
                )));
            }
        };
        let sock = UdpSocket::bind("127.0.0.1:0")
            .and_then(|s| s.connect(to).map(|_| s))
            .and_then(|s| s.set_nonblocking(true).map(|_| s))
            .map_err(|e| RuntimeError::Config(format!("sim-plant: {address}: {e}")))?;
        say!(
            "sim-plant: simulated autopilot in AUTO: it flies the bench's guidance until a \
             GUIDED reposition comes (run with --mavlink-command to send them)"
        );
        Ok(Self {
            sock,
            sensors: updraft_interfaces::component::build(scenario),
            autopilot: SimAutopilot::new(&scenario.aircraft),
            nav: None,
            send_failures: 0,
            missed_markers: 0,
            guided_since_ns: None,
            inbox: VecDeque::new(),
            buf: vec![0u8; 65536],
        })
    }

    /// Sends the telemetry of the tick of `truth` and reads what came back.
    pub fn tick(&mut self, truth: &updraft_interfaces::PlantTruth) {
        let out = self.sensors.step(truth);
        if let Some(n) = out.nav {
            self.nav = Some(n);
        }
        let bytes =
            self.autopilot
                .telemetry(truth.header.sim_time_ns, out.nav.as_ref(), out.air.as_ref());
        if self.sock.send(&bytes).is_err() {
            self.send_failures += 1;
        }
        self.receive_into_inbox();
    }

    /// The command the plant flies at tick `tick_time_ns`: in GUIDED the autopilot's
    /// own (its L1 loiter about the companion's target), in AUTO `bus`, the bench's
    /// guidance. `lockstep`: first waits for the companion's marker of `bus`'s tick,
    /// so the commands made from that tick act now whatever the scheduling.
    pub fn command(
        &mut self,
        tick_time_ns: u64,
        bus: Option<GuidanceCommand>,
        lockstep: bool,
    ) -> Option<GuidanceCommand> {
        if !lockstep {
            self.drain();
        } else if let Some(c) = &bus {
            self.await_marker(c.header.sim_time_ns);
        }
        let demand = self.nav.as_ref().and_then(|n| self.autopilot.fly(n));
        let Some(d) = demand else {
            return bus;
        };
        if self.guided_since_ns.is_none() {
            self.guided_since_ns = Some(tick_time_ns);
            say!(
                "sim-plant: simulated autopilot in GUIDED at {:.2} s: it flies the companion's \
                 repositions (L1 loiter)",
                tick_time_ns as f64 * 1e-9
            );
        }
        Some(GuidanceCommand {
            bank_cmd_rad: d.bank_rad,
            airspeed_cmd_mps: d.airspeed_mps,
            ..bus.unwrap_or_default()
        })
    }

    /// Lockstep: applies what the companion sent, in order, up to its SYSTEM_TIME
    /// marker of `sim_time_ns` (waiting for it up to [`COMMAND_MARKER_TIMEOUT`]);
    /// whatever came after it waits for its own tick.
    fn await_marker(&mut self, sim_time_ns: u64) {
        let want = updraft_mavlink_bridge::autopilot::boot_ms(sim_time_ns);
        let reached = |a: &SimAutopilot| a.companion_time_ms().is_some_and(|t| t >= want);
        let mut deadline = None;
        while !reached(&self.autopilot) {
            if let Some(b) = self.inbox.pop_front() {
                self.autopilot.receive(&b);
                continue;
            }
            self.receive_into_inbox();
            if !self.inbox.is_empty() {
                continue;
            }
            let d = *deadline.get_or_insert_with(|| Instant::now() + COMMAND_MARKER_TIMEOUT);
            let left = d.saturating_duration_since(Instant::now());
            if left.is_zero() {
                self.missed_markers += 1;
                return;
            }
            // Nothing queued: block for the next datagram, up to the deadline.
            let _ = self.sock.set_nonblocking(false);
            let _ = self.sock.set_read_timeout(Some(left));
            if let Ok(n) = self.sock.recv(&mut self.buf) {
                self.inbox.push_back(self.buf[..n].to_vec());
            }
            let _ = self.sock.set_nonblocking(true);
        }
    }

    /// Queues every datagram waiting on the socket.
    fn receive_into_inbox(&mut self) {
        while let Ok(n) = self.sock.recv(&mut self.buf) {
            self.inbox.push_back(self.buf[..n].to_vec());
        }
    }

    /// Applies everything received (realtime, and the summary at the end).
    fn drain(&mut self) {
        self.receive_into_inbox();
        while let Some(b) = self.inbox.pop_front() {
            self.autopilot.receive(&b);
        }
    }

    /// Prints what the simulated autopilot received and flew.
    pub fn print_summary(&mut self) {
        self.drain();
        let l = self.autopilot.log();
        say!(
            "sim-plant: simulated autopilot received {} heartbeats, {} GUIDED repositions, \
             {} speed changes, {} stream requests, {} estimate values; {} invalid commands, \
             {} refused outside GUIDED, {} refused packets; {} telemetry datagrams not sent; \
             {} command markers late",
            l.heartbeats,
            l.repositions,
            l.speed_changes,
            l.stream_requests,
            l.named_values,
            l.invalid_commands,
            l.refused_not_guided,
            l.refused_packets,
            self.send_failures,
            self.missed_markers
        );
        match self.guided_since_ns {
            Some(t) => say!(
                "sim-plant: simulated autopilot flew GUIDED from {:.2} s",
                t as f64 * 1e-9
            ),
            None => say!(
                "sim-plant: simulated autopilot stayed in AUTO (no GUIDED reposition): it \
                 flew the bench's guidance"
            ),
        }
    }
}
