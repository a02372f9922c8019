//! The bridge's stream links, each a process-level run against a test that plays the
//! autopilot: `tcpout:` (the bridge connects, as to ArduPilot SITL's 5760), `tcpin:`
//! (the bridge listens) and `serial:` on a pseudo-terminal pair (`openpty`: the bridge
//! opens the slave as a serial device, raw at 57600 baud; the test holds the master).
//!
//! The autopilot side is the simulated autopilot's encoder (`SimAutopilot`) over a
//! straight 12 m/s flight, at about 10 × real time, until the run ends; what comes back
//! is decoded. Checked on each link: the run completes (10 s of telemetry time), every
//! tick's navigation state is recorded, the estimates come back as NAMED_VALUE_FLOAT,
//! the companion's heartbeats arrive, nothing that comes back fails to decode. (The
//! telemetry flows from the start, so the bridge has no streams to request.)
//!
//! Bad input on a live link: another dialect's message id, MAVLink 1, another system,
//! a corrupt frame are each counted, and the first two named on standard error.
//!
//! And a lost link end to end: the autopilot falls silent, then comes back 40 s later
//! in its own time: the bridge says the link was lost and Health reads degraded, the
//! estimator holds, then starts afresh (`filter.reset_gap_s`), commanding resumes.

mod common;

use std::io::{ErrorKind, Read, Write};
use std::net::{TcpListener, TcpStream};
use std::process::{Command, Stdio};

use common::Guard;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use updraft_flight_recorder::FlightLog;
use updraft_interfaces::{AirData, Header, NavState, Scenario, ThermalEstimate};
use updraft_mavlink_bridge::autopilot::SimAutopilot;
use updraft_mavlink_bridge::frame::FrameParser;
use updraft_mavlink_bridge::mavlink::dialects::ardupilotmega::{MavCmd, MavMessage};

const EXE: &str = env!("CARGO_BIN_EXE_updraft");
/// Telemetry time of the run, s.
const DURATION_S: u64 = 10;
/// Wall time between telemetry ticks (a tick is 20 ms of telemetry).
const PACE: Duration = Duration::from_millis(2);
/// No test waits longer than this for the other side.
const PATIENCE: Duration = Duration::from_secs(60);

fn scratch(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join("updraft-mavlink-tests");
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(format!("{}-{name}", std::process::id()))
}

/// What came back from the companion.
#[derive(Default)]
struct Back {
    frames: AtomicU64,
    named_values: AtomicU64,
    heartbeats: AtomicU64,
    refused: AtomicU64,
    /// When each reposition arrived.
    repositions: Mutex<Vec<Instant>>,
    /// The autopilot's silence (a played link loss), wall time.
    pause: Mutex<Option<(Instant, Instant)>>,
}

/// The autopilot's tick `k`: a straight flight north at 12 m/s, 300 m up.
fn tick(k: u64) -> (u64, NavState, AirData) {
    let t = k * 20_000_000;
    let header = Header {
        sim_time_ns: t,
        tick: k,
        seq: k,
    };
    let nav = NavState {
        header,
        position_ned_m: [-150.0 + 0.24 * k as f64, 0.0, -300.0],
        velocity_ned_mps: [12.0, 0.0, 0.0],
        euler_rad: [0.0, 0.02, 0.0],
        body_rates_radps: [0.0; 3],
    };
    let air = AirData {
        header,
        airspeed_mps: 12.0,
        alpha_rad: 0.08,
        body_x_accel_mps2: 0.2,
        power_w: 30.0,
        drag_n: 2.5,
    };
    (t, nav, air)
}

/// A link loss the autopilot plays: after tick `at` nothing is sent for `pause` of
/// wall time, then the telemetry resumes `skip` ticks later (the autopilot's clock ran
/// on).
#[derive(Clone, Copy)]
struct Gap {
    at: u64,
    pause: Duration,
    skip: u64,
}

/// Plays the autopilot on a byte stream (`reader`, `writer`: its two ends) until
/// `stop`: sends telemetry at [`PACE`] (with `gap`, if any), decodes what comes back.
/// Non-blocking ends are polled. Returns the ticks sent.
fn play(
    reader: impl Read + Send + 'static,
    writer: impl Write,
    stop: Arc<AtomicBool>,
    back: Arc<Back>,
) -> u64 {
    play_with_gap(reader, writer, stop, back, None, Vec::new())
}

/// [`play`] with a link loss (`gap`) and extra bytes sent after the telemetry of the
/// given ticks (`inject`).
fn play_with_gap(
    mut reader: impl Read + Send + 'static,
    mut writer: impl Write,
    stop: Arc<AtomicBool>,
    back: Arc<Back>,
    gap: Option<Gap>,
    inject: Vec<(u64, Vec<u8>)>,
) -> u64 {
    let rstop = stop.clone();
    let rback = back.clone();
    let rx = std::thread::spawn(move || {
        let mut parser = FrameParser::new();
        let mut buf = [0u8; 4096];
        while !rstop.load(Ordering::Relaxed) {
            match reader.read(&mut buf) {
                Ok(0) => break,
                Ok(n) => parser.push(&buf[..n], |f| {
                    rback.frames.fetch_add(1, Ordering::Relaxed);
                    if let MavMessage::COMMAND_INT(c) = &f.message
                        && c.command == MavCmd::MAV_CMD_DO_REPOSITION
                        && let Ok(mut v) = rback.repositions.lock()
                    {
                        v.push(Instant::now());
                    }
                    let c = match f.message {
                        MavMessage::NAMED_VALUE_FLOAT(_) => &rback.named_values,
                        MavMessage::HEARTBEAT(_) => &rback.heartbeats,
                        _ => return,
                    };
                    c.fetch_add(1, Ordering::Relaxed);
                }),
                Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::Interrupted) => {
                    std::thread::sleep(Duration::from_millis(1))
                }
                Err(_) => break,
            }
        }
        rback
            .refused
            .store(parser.counts().refused(), Ordering::Relaxed);
    });
    let mut ap = SimAutopilot::new(&Scenario::default().aircraft);
    let mut k = 0;
    let mut sent = 0;
    let end = Instant::now() + PATIENCE;
    'send: while !stop.load(Ordering::Relaxed) && Instant::now() < end {
        if let Some(g) = gap
            && k == g.at
        {
            let from = Instant::now();
            std::thread::sleep(g.pause);
            if let Ok(mut p) = back.pause.lock() {
                *p = Some((from, Instant::now()));
            }
            k += g.skip;
        }
        let (t, nav, air) = tick(k);
        let mut bytes = ap.telemetry(t, Some(&nav), Some(&air));
        for (_, extra) in inject.iter().filter(|(at, _)| *at == k) {
            bytes.extend(extra);
        }
        let mut off = 0;
        while off < bytes.len() {
            match writer.write(&bytes[off..]) {
                Ok(n) => off += n,
                Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::Interrupted) => {
                    if stop.load(Ordering::Relaxed) {
                        break 'send;
                    }
                    std::thread::sleep(Duration::from_millis(1));
                }
                Err(_) => break 'send, // the bridge has gone
            }
        }
        k += 1;
        sent += 1;
        std::thread::sleep(PACE);
    }
    stop.store(true, Ordering::Relaxed);
    rx.join().unwrap();
    sent
}

/// Starts `updraft run --mavlink ADDRESS`; returns the child and its flight log and
/// standard-error paths.
fn start(tag: &str, address: &str) -> (Guard, std::path::PathBuf, std::path::PathBuf) {
    start_with(tag, address, DURATION_S, &[])
}

fn start_with(
    tag: &str,
    address: &str,
    duration_s: u64,
    extra: &[&str],
) -> (Guard, std::path::PathBuf, std::path::PathBuf) {
    let out = scratch(&format!("{tag}.mcap"));
    let err = scratch(&format!("{tag}.err"));
    let child = Command::new(EXE)
        .args([
            "run",
            "--bus",
            &format!("mavlink-{tag}-{}", std::process::id()),
            "--mavlink",
            address,
            "--duration",
            &duration_s.to_string(),
            "--out",
            out.to_str().unwrap(),
        ])
        .args(extra)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(&err).unwrap())
        .spawn()
        .unwrap();
    (Guard(Some(child)), out, err)
}

/// Waits for the run (stopping the autopilot side once it has ended); returns the
/// ticks sent and the run's standard error; fails unless it succeeded.
fn wait(
    tag: &str,
    mut run: Guard,
    err: &std::path::Path,
    stop: Arc<AtomicBool>,
    player: std::thread::JoinHandle<u64>,
) -> (u64, String) {
    let mut child = run.0.take().unwrap();
    let end = Instant::now() + PATIENCE;
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break Some(s);
        }
        if Instant::now() > end {
            let _ = child.kill();
            let _ = child.wait();
            break None;
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    stop.store(true, Ordering::Relaxed);
    let sent = player.join().unwrap();
    let stderr = std::fs::read_to_string(err).unwrap();
    let status = status.unwrap_or_else(|| panic!("{tag}: the run did not end\n{stderr}"));
    assert!(status.success(), "{tag}: {status}\n{stderr}");
    (sent, stderr)
}

/// Waits for the run and checks it (see the module docs).
fn finish(
    tag: &str,
    run: Guard,
    out: std::path::PathBuf,
    err: std::path::PathBuf,
    stop: Arc<AtomicBool>,
    back: &Back,
    player: std::thread::JoinHandle<u64>,
) {
    let (sent, stderr) = wait(tag, run, &err, stop, player);
    assert!(
        stderr.contains("mavlink-bridge: link up: autopilot system 1"),
        "{tag}: {stderr}"
    );
    let log = FlightLog::open(&out).unwrap();
    assert!(log.is_complete());
    let navs = log.read_all::<NavState>().messages;
    assert_eq!(navs.len() as u64, DURATION_S * 50 + 1, "{tag}: {stderr}");
    assert!(sent > DURATION_S * 50, "{tag}: {sent} ticks sent");
    let estimates = log.read_all::<ThermalEstimate>().messages.len() as u64;
    assert!(
        estimates >= DURATION_S * 5 - 5,
        "{tag}: {estimates} estimates"
    );
    let n = |c: &AtomicU64| c.load(Ordering::Relaxed);
    // Six values per estimate; the last few may go out after the autopilot stopped.
    assert!(
        n(&back.named_values) >= 6 * (estimates - 5),
        "{tag}: {} values for {estimates} estimates",
        n(&back.named_values)
    );
    assert!(n(&back.heartbeats) >= 1, "{tag}: no companion heartbeat");
    assert_eq!(n(&back.refused), 0, "{tag}: undecodable frames came back");
    let _ = std::fs::remove_file(out);
    let _ = std::fs::remove_file(err);
}

/// The bridge's connection to `listener` (a `tcpout:` bench), non-blocking; panics
/// after [`PATIENCE`].
fn accept_bridge(listener: &TcpListener) -> TcpStream {
    listener.set_nonblocking(true).unwrap();
    let end = Instant::now() + PATIENCE;
    let stream = loop {
        match listener.accept() {
            Ok((s, _)) => break s,
            Err(e) if e.kind() == ErrorKind::WouldBlock && Instant::now() < end => {
                std::thread::sleep(Duration::from_millis(10))
            }
            Err(e) => panic!("the bridge never connected: {e}"),
        }
    };
    stream.set_nonblocking(true).unwrap();
    stream
}

#[test]
fn tcpout_the_bridge_connects_to_the_autopilot() {
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let port = listener.local_addr().unwrap().port();
    let (run, out, err) = start("tcpout", &format!("tcpout:127.0.0.1:{port}"));
    let stream = accept_bridge(&listener);
    let stop = Arc::new(AtomicBool::new(false));
    let back = Arc::new(Back::default());
    let (s, b) = (stop.clone(), back.clone());
    let reader = stream.try_clone().unwrap();
    let player = std::thread::spawn(move || play(reader, stream, s, b));
    finish("tcpout", run, out, err, stop, &back, player);
}

#[test]
fn tcpin_the_bridge_accepts_the_autopilot() {
    let port = TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let (run, out, err) = start("tcpin", &format!("tcpin:127.0.0.1:{port}"));
    let end = Instant::now() + PATIENCE;
    let stream = loop {
        match TcpStream::connect(("127.0.0.1", port)) {
            Ok(s) => break s,
            Err(_) if Instant::now() < end => std::thread::sleep(Duration::from_millis(20)),
            Err(e) => panic!("the bridge never listened on {port}: {e}"),
        }
    };
    stream.set_nonblocking(true).unwrap();
    let stop = Arc::new(AtomicBool::new(false));
    let back = Arc::new(Back::default());
    let (s, b) = (stop.clone(), back.clone());
    let reader = stream.try_clone().unwrap();
    let player = std::thread::spawn(move || play(reader, stream, s, b));
    finish("tcpin", run, out, err, stop, &back, player);
}

/// A pseudo-terminal pair: the master end (non-blocking, close-on-exec) and the
/// slave's path; the slave fd is kept open (raw) so the line never hangs up.
fn pty() -> (std::fs::File, std::fs::File, String) {
    use std::os::fd::FromRawFd;
    let (mut master, mut slave) = (0, 0);
    // SAFETY: openpty writes the two fds; the name, termios and winsize pointers are
    // null (allowed); the fds are then owned by the Files below, each exactly once.
    let rc = unsafe {
        libc::openpty(
            &mut master,
            &mut slave,
            std::ptr::null_mut(),
            std::ptr::null(),
            std::ptr::null(),
        )
    };
    assert_eq!(rc, 0, "openpty: {}", std::io::Error::last_os_error());
    // SAFETY: both fds were just opened by openpty and are valid; the termios struct is
    // filled by tcgetattr before it is read.
    unsafe {
        for fd in [master, slave] {
            libc::fcntl(fd, libc::F_SETFD, libc::FD_CLOEXEC);
        }
        libc::fcntl(master, libc::F_SETFL, libc::O_NONBLOCK);
        // Raw before the bridge opens it: no echo of what the test writes meanwhile.
        let mut t: libc::termios = std::mem::zeroed();
        assert_eq!(libc::tcgetattr(slave, &mut t), 0);
        libc::cfmakeraw(&mut t);
        assert_eq!(libc::tcsetattr(slave, libc::TCSANOW, &t), 0);
    }
    let path = std::fs::read_link(format!("/proc/self/fd/{slave}"))
        .unwrap()
        .to_string_lossy()
        .into_owned();
    // SAFETY: see above: each fd owned once.
    unsafe {
        (
            std::fs::File::from_raw_fd(master),
            std::fs::File::from_raw_fd(slave),
            path,
        )
    }
}

#[test]
fn serial_the_bridge_reads_a_pseudo_terminal_as_a_serial_line() {
    let (master, _slave, path) = pty();
    let (run, out, err) = start("serial", &format!("serial:{path}:57600"));
    let stop = Arc::new(AtomicBool::new(false));
    let back = Arc::new(Back::default());
    let (s, b) = (stop.clone(), back.clone());
    let reader = master.try_clone().unwrap();
    let player = std::thread::spawn(move || play(reader, master, s, b));
    finish("serial", run, out, err, stop, &back, player);
}

#[test]
fn a_serial_device_that_does_not_exist_is_named() {
    let out = scratch("nodev.mcap");
    let o = Command::new(EXE)
        .args([
            "run",
            "--bus",
            &format!("mavlink-nodev-{}", std::process::id()),
            "--mavlink",
            "serial:/dev/updraft-no-such-tty:57600",
            "--duration",
            "5",
            "--out",
            out.to_str().unwrap(),
        ])
        .stdin(Stdio::null())
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(
        err.contains("/dev/updraft-no-such-tty") && err.contains("No such file"),
        "{err}"
    );
    let _ = std::fs::remove_file(out);
}

#[test]
fn a_lost_link_stops_the_commands_says_so_and_the_estimator_starts_afresh() {
    // 120 s of telemetry over TCP; at 20 s the autopilot falls silent for 4.5 s of
    // wall time and comes back 40 s later in its own time (over filter.reset_gap_s,
    // 30 s). The skipped ticks are published empty: a third of the run, so the
    // delivery check is relaxed for this run.
    let scenario = scratch("gap.toml");
    std::fs::write(&scenario, "[clock]\nmin_delivered_fraction = 0.5\n").unwrap();
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let port = listener.local_addr().unwrap().port();
    let (run, out, err) = start_with(
        "gap",
        &format!("tcpout:127.0.0.1:{port}"),
        120,
        &[
            "--mavlink-command",
            "--scenario",
            scenario.to_str().unwrap(),
        ],
    );
    let stream = accept_bridge(&listener);
    let stop = Arc::new(AtomicBool::new(false));
    let back = Arc::new(Back::default());
    let (s, b) = (stop.clone(), back.clone());
    let reader = stream.try_clone().unwrap();
    let gap = Gap {
        at: 1000,
        pause: Duration::from_millis(4500),
        skip: 2000,
    };
    let player =
        std::thread::spawn(move || play_with_gap(reader, stream, s, b, Some(gap), Vec::new()));
    let (_, stderr) = wait("gap", run, &err, stop, player);

    // The bridge said the link was lost, and back, and commanding resumed. (That no
    // command goes out while heartbeats stop but telemetry flows is
    // tests/mavlink_python.rs's gap.)
    let lost = stderr.find("mavlink-bridge: link lost").expect(&stderr);
    assert!(
        stderr[lost..].contains("mavlink-bridge: link up"),
        "{stderr}"
    );
    let (_, to) = back.pause.lock().unwrap().expect("the gap was played");
    let reps = back.repositions.lock().unwrap().clone();
    assert!(reps.iter().any(|t| *t > to), "commanding resumed");

    // Its Health said degraded while lost.
    let log = FlightLog::open(&out).unwrap();
    let health = log.read_all::<updraft_interfaces::Health>().messages;
    let bridge: Vec<_> = health
        .iter()
        .filter(|h| h.component == updraft_interfaces::component_code::SENSOR_BRIDGE)
        .collect();
    assert!(bridge.iter().any(|h| h.state == 2), "no degraded Health");
    assert_eq!(bridge.last().unwrap().state, 1, "running again at the end");

    // The estimator held (no estimate over the gap: 40 s of the autopilot's time, which
    // the bench's clock follows from its first tick), then started afresh once, at the
    // first measurement after it.
    let est = log.read_all::<ThermalEstimate>().messages;
    let t = |e: &ThermalEstimate| e.header.sim_time_ns as f64 * 1e-9;
    let (before, after) = est
        .windows(2)
        .map(|w| (t(&w[0]), t(&w[1])))
        .max_by(|a, b| (a.1 - a.0).total_cmp(&(b.1 - b.0)))
        .unwrap();
    assert!(
        (39.5..40.5).contains(&(after - before)),
        "the longest pause between estimates: {before} → {after} s"
    );
    let starts: Vec<f64> = stderr
        .lines()
        .filter_map(|l| l.strip_prefix("thermal-estimator: fresh start at "))
        .map(|l| l.split(' ').next().unwrap().parse().unwrap())
        .collect();
    assert_eq!(starts.len(), 1, "{stderr}");
    assert!(
        starts[0] > before && starts[0] <= after + 1e-9 && after - starts[0] < 0.3,
        "fresh start at {} s, estimates resumed at {after} s",
        starts[0]
    );
    // The topic's sequence runs on across the fresh start.
    assert!(
        est.windows(2)
            .all(|w| w[1].header.seq == w[0].header.seq + 1)
    );
    for f in [out, err, scenario] {
        let _ = std::fs::remove_file(f);
    }
}

#[test]
fn a_wrong_dialect_mavlink_1_foreign_and_corrupt_frames_are_named_and_counted() {
    use updraft_mavlink_bridge::frame::{encode, encode_v1};
    use updraft_mavlink_bridge::mavlink::MavHeader;
    use updraft_mavlink_bridge::mavlink::dialects::ardupilotmega::{
        HEARTBEAT_DATA, MavAutopilot, MavType,
    };
    let header = |system_id| MavHeader {
        system_id,
        component_id: 1,
        sequence: 0,
    };
    let heartbeat = MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        mavtype: MavType::MAV_TYPE_FIXED_WING,
        autopilot: MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
        custom_mode: 10,
        ..Default::default()
    });
    let good = encode(header(1), &heartbeat);
    // Another dialect's message: an id ardupilotmega does not define (0xAB37).
    let mut unknown = good.clone();
    unknown[7] = 0x37;
    unknown[8] = 0xAB;
    let mut corrupt = good.clone();
    corrupt[12] ^= 0x40;
    let inject = [
        (100, unknown),
        (120, encode_v1(header(1), &heartbeat)),
        (140, encode(header(42), &heartbeat)),
        (160, corrupt),
    ];
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let port = listener.local_addr().unwrap().port();
    let (run, out, err) = start("dialect", &format!("tcpout:127.0.0.1:{port}"));
    let stream = accept_bridge(&listener);
    let stop = Arc::new(AtomicBool::new(false));
    let back = Arc::new(Back::default());
    let (s, b) = (stop.clone(), back.clone());
    let reader = stream.try_clone().unwrap();
    // The bridge starts its clock once the bench is up: keep injecting until then by
    // repeating the bad frames every 200 ticks (the counts below are at least 1).
    let inject: Vec<(u64, Vec<u8>)> = (0..20)
        .flat_map(|r| inject.iter().map(move |(k, b)| (k + 200 * r, b.clone())))
        .collect();
    let player = std::thread::spawn(move || play_with_gap(reader, stream, s, b, None, inject));
    let (_, stderr) = wait("dialect", run, &err, stop, player);
    assert!(
        stderr.contains(
            "packets with message ids the ardupilotmega dialect does not define (id 43831)"
        ),
        "{stderr}"
    );
    assert!(
        stderr.contains("the autopilot speaks MAVLink 1"),
        "{stderr}"
    );
    let line = stderr
        .lines()
        .find(|l| l.starts_with("mavlink-bridge: ") && l.contains(" frames; refused: "))
        .expect(&stderr);
    let count = |what: &str| common::count_before(line, what);
    for what in [
        " bad checksum",
        " unknown id",
        " MAVLink 1",
        " from other systems",
    ] {
        assert!(count(what) >= 1, "{what}: {line}");
    }
    assert_eq!(count(" bad payload"), 0, "{line}");
    // The run itself is unharmed.
    let log = FlightLog::open(&out).unwrap();
    assert_eq!(
        log.read_all::<NavState>().messages.len() as u64,
        DURATION_S * 50 + 1
    );
    let _ = std::fs::remove_file(out);
    let _ = std::fs::remove_file(err);
}
