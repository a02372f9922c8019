//! The bridge core: an autopilot's MAVLink telemetry in, [`NavState`] and [`AirData`]
//! out on the telemetry's own clock; guidance and estimates back out as MAVLink.
//!
//! Which message feeds which field (units as sent → ours):
//!
//! | field | message | conversion |
//! |---|---|---|
//! | tick clock, `euler_rad`, `body_rates_radps` | ATTITUDE (`time_boot_ms`, roll/pitch/yaw rad, roll/pitch/yawspeed rad/s) | as is; sim time = `time_boot_ms` − the first one's |
//! | `position_ned_m`, `velocity_ned_mps` | LOCAL_POSITION_NED (m, m/s, the autopilot's NED frame) | as is |
//! | — (fallback) | GLOBAL_POSITION_INT (deg×10⁷, mm above home, cm/s) | flat earth about the first fix; z = −relative_alt |
//! | `airspeed_mps` | VFR_HUD.airspeed (m/s) | as is; SYS_STATUS without a differential-pressure sensor marks it the autopilot's synthetic estimate |
//! | `alpha_rad` | AOA_SSA.AOA (deg, ardupilotmega) | to rad; fallback: the lift model `CL/CLα`, `CL = m g cos γ / (q S cos φ)` |
//! | `body_x_accel_mps2` | HIGHRES_IMU.xacc (m/s², body x specific force) | as is; fallback SCALED_IMU.xacc (mG), then `dVa/dt` from successive airspeeds |
//! | `power_w` | SYS_STATUS voltage_battery (mV) × current_battery (cA) × `propulsive_efficiency` | fallback VFR_HUD.throttle (%) × `aircraft.max_power_w`, then 0 (gliding) |
//! | `drag_n` | (no message) | the scenario's polar at `L = m g cos γ / cos φ`, γ from θ, α, φ ([`flight_path_angle`]) |
//!
//! Each fallback in use is a bit of [`degradation`] (reported in Health as state
//! degraded, and named once on the bridge's standard error): the Ėa is then noisier
//! or biased as the table says, never silently. A value that is non-finite or out of
//! range is rejected and counted, never published.
//!
//! Out: HEARTBEAT once a second (an onboard controller of the autopilot's system,
//! component 191); SET_MESSAGE_INTERVAL requests for the streams above until they
//! come; each estimate as NAMED_VALUE_FLOAT (as ArduPilot's soaring code reports its
//! filter), and — only while the operator allows it and the link is up — the
//! guidance's intent as GUIDED-mode commands: `MAV_CMD_DO_REPOSITION` (COMMAND_INT,
//! relative altitude, the change-mode flag) to the orbit centre with its radius
//! (param3) and direction (param4 0: clockwise, guidance's), or for a pass to a point
//! [`PASS_LEAD_M`] beyond the waypoint on the line from the aircraft (ArduPlane loiters
//! about any GUIDED point: aiming beyond the waypoint makes it fly through it), and
//! `MAV_CMD_DO_CHANGE_SPEED` for the airspeed, rate-limited and checked (no NaN,
//! latitude/longitude/radius/speed in range) before they are sent.
//!
//! Link loss: no HEARTBEAT from the autopilot for [`BridgeConfig::heartbeat_timeout_ns`]
//! stops commanding until one comes again.

use std::collections::VecDeque;

use mavlink::MavHeader;
use mavlink::dialects::ardupilotmega::{
    COMMAND_INT_DATA, COMMAND_LONG_DATA, HEARTBEAT_DATA, MavAutopilot, MavCmd, MavFrame,
    MavMessage, MavModeFlag, MavState, MavSysStatusSensor, MavType, NAMED_VALUE_FLOAT_DATA,
    SYSTEM_TIME_DATA,
};
use updraft_interfaces::{
    AirData, GuidanceCommand, Header, NavState, Scenario, ThermalEstimate, guidance_code,
};
use updraft_models::{Airframe, G_MPS2};

use crate::frame::{Frame, FrameCounts, FrameParser, encode};
use crate::geo::LatLon;

/// Our component id: MAV_COMP_ID_ONBOARD_COMPUTER.
pub const COMPANION_COMPONENT_ID: u8 = 191;

/// The streams requested (message id, interval µs): the tick clock and navigation at
/// 50 Hz, air data and the IMU at 50 Hz, power at 10 Hz.
pub const STREAMS: [(u32, f32); 7] = [
    (30, 20_000.0),    // ATTITUDE
    (32, 20_000.0),    // LOCAL_POSITION_NED
    (33, 100_000.0),   // GLOBAL_POSITION_INT
    (74, 20_000.0),    // VFR_HUD
    (105, 20_000.0),   // HIGHRES_IMU
    (11020, 20_000.0), // AOA_SSA
    (1, 100_000.0),    // SYS_STATUS
];

/// NAMED_VALUE_FLOAT names of an estimate (≤ 10 characters each): centre north and
/// east in the autopilot's local frame (m), centre updraft wc (m/s), radius r2 (m),
/// trust (0..1), locked (0/1).
pub const ESTIMATE_NAMES: [&str; 6] = [
    "THML_N",
    "THML_E",
    "THML_WC",
    "THML_R2",
    "THML_TRST",
    "THML_LOCK",
];

/// Bits of [`MavlinkBridge::degradation`]: which fallback of the module table is in use.
pub mod degradation {
    /// Position and velocity from GLOBAL_POSITION_INT (cm/s, flat earth).
    pub const POSITION_FROM_GLOBAL: u32 = 1;
    /// The airspeed is the autopilot's synthetic estimate (no sensor).
    pub const SYNTHETIC_AIRSPEED: u32 = 2;
    /// Angle of attack from the lift model (no AOA_SSA).
    pub const ALPHA_FROM_LIFT_MODEL: u32 = 4;
    /// Body-x acceleration from SCALED_IMU (mG resolution).
    pub const ACCEL_FROM_SCALED_IMU: u32 = 8;
    /// Body-x acceleration from successive airspeeds (no IMU message).
    pub const ACCEL_FROM_AIRSPEED: u32 = 16;
    /// Power from the throttle setting (no battery current).
    pub const POWER_FROM_THROTTLE: u32 = 32;
    /// Power taken as 0 (no battery current, no throttle): right only when gliding.
    pub const POWER_ASSUMED_ZERO: u32 = 64;

    /// The name of each bit, for messages.
    pub const NAMES: [(u32, &str); 7] = [
        (
            POSITION_FROM_GLOBAL,
            "position from GLOBAL_POSITION_INT (no LOCAL_POSITION_NED)",
        ),
        (
            SYNTHETIC_AIRSPEED,
            "airspeed is the autopilot's estimate (no airspeed sensor)",
        ),
        (
            ALPHA_FROM_LIFT_MODEL,
            "angle of attack from the lift model (no AOA_SSA)",
        ),
        (
            ACCEL_FROM_SCALED_IMU,
            "body-x acceleration from SCALED_IMU (no HIGHRES_IMU)",
        ),
        (
            ACCEL_FROM_AIRSPEED,
            "dVa/dt from successive airspeeds (no IMU message)",
        ),
        (
            POWER_FROM_THROTTLE,
            "power from the throttle setting (no battery current)",
        ),
        (
            POWER_ASSUMED_ZERO,
            "power taken as 0 (no battery current or throttle)",
        ),
    ];

    /// The names of the bits set in `bits`.
    pub fn describe(bits: u32) -> Vec<&'static str> {
        NAMES
            .iter()
            .filter(|(b, _)| bits & b != 0)
            .map(|(_, n)| *n)
            .collect()
    }
}

/// Operator settings of the bridge.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BridgeConfig {
    /// The autopilot's system id; `None`: the first autopilot whose HEARTBEAT arrives.
    pub autopilot_system: Option<u8>,
    /// Send guidance as GUIDED-mode commands (the operator's `--mavlink-command`);
    /// otherwise estimates only. Default off.
    pub command: bool,
    /// No HEARTBEAT for this long is a lost link, ns. Default 3 s.
    pub heartbeat_timeout_ns: u64,
    /// A sample older than this (telemetry time) is not used, ns. Default 0.5 s.
    pub stale_after_ns: u64,
    /// At most one reposition and one speed command per this interval, ns. Default 1 s.
    pub command_interval_ns: u64,
    /// A new reposition is sent only when the target moved this far or the radius
    /// changed this much, m. Default 5.
    pub command_deadband_m: f64,
    /// Propulsion power per electrical power (V·I). Default 1 (the simulated
    /// autopilot reports propulsion power; a real electric aircraft is nearer 0.5).
    pub propulsive_efficiency: f64,
    /// The telemetry is the clock (live mode: each ATTITUDE closes its tick, see
    /// [`MavlinkBridge::take_live_tick`]); otherwise the caller names the ticks
    /// ([`MavlinkBridge::sample`], the loopback). Default true.
    pub live_clock: bool,
}

impl Default for BridgeConfig {
    fn default() -> Self {
        Self {
            autopilot_system: None,
            command: false,
            heartbeat_timeout_ns: 3_000_000_000,
            stale_after_ns: 500_000_000,
            command_interval_ns: 1_000_000_000,
            command_deadband_m: 5.0,
            propulsive_efficiency: 1.0,
            live_clock: true,
        }
    }
}

/// Most live ticks queued for the caller (at 50 Hz, 82 s of telemetry).
const MAX_QUEUED_TICKS: usize = 4096;

/// Counters of the bridge (all since start).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct BridgeStats {
    /// Framing: checksums, unknown ids (wrong dialect), MAVLink 1, noise.
    pub frames: FrameCounts,
    /// Frames from another system (or before the autopilot was known): ignored.
    pub foreign_frames: u64,
    /// Telemetry values rejected (non-finite, out of range).
    pub rejected_values: u64,
    /// Times the autopilot's clock went backwards (a reboot): re-anchored.
    pub clock_resets: u64,
    /// Guidance commands sent, suppressed by the rate limit or deadband, refused by
    /// the range checks, held back by a lost link or the operator flag.
    pub commands_sent: u64,
    pub commands_rate_limited: u64,
    pub commands_refused: u64,
    pub commands_withheld: u64,
    /// Link losses (heartbeat timeouts).
    pub link_losses: u64,
    /// NAMED_VALUE_FLOAT estimate messages sent.
    pub estimates_sent: u64,
}

/// The link to the autopilot.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LinkState {
    /// No HEARTBEAT from an autopilot yet.
    Waiting,
    /// Heartbeats arriving.
    Up,
    /// No heartbeat within the timeout: commanding stopped.
    Lost,
}

#[derive(Debug, Clone, Copy, Default)]
struct Sample<T> {
    value: Option<T>,
    /// Telemetry time of receipt, ns.
    at_ns: u64,
}

impl<T: Copy> Sample<T> {
    fn set(&mut self, v: T, at_ns: u64) {
        self.value = Some(v);
        self.at_ns = at_ns;
    }
    fn fresh(&self, now_ns: u64, stale_ns: u64) -> Option<T> {
        self.value
            .filter(|_| now_ns.saturating_sub(self.at_ns) <= stale_ns)
    }
}

#[derive(Debug, Clone, Copy, Default)]
struct Attitude {
    t_ns: u64,
    euler: [f64; 3],
    rates: [f64; 3],
}

/// What the bridge publishes for one tick.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct BridgeOutput {
    pub nav: Option<NavState>,
    pub air: Option<AirData>,
}

/// A tick the telemetry closed (live mode: the bridge is the clock).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LiveTick {
    pub tick: u64,
    pub sim_time_ns: u64,
    pub output: BridgeOutput,
    /// Wall (or caller) time the closing ATTITUDE arrived, ns.
    pub received_ns: u64,
}

/// The bridge core.
#[derive(Debug, Clone)]
pub struct MavlinkBridge {
    cfg: BridgeConfig,
    airframe: Airframe,
    cl_alpha_per_rad: f64,
    max_power_w: f64,
    cruise_airspeed_mps: f64,
    plant_hz: f64,
    parser: FrameParser,
    stats: BridgeStats,
    system: Option<u8>,
    out_seq: u8,
    outbox: Vec<Vec<u8>>,
    // Link and clock (receipt times are the caller's monotonic ns).
    link: LinkState,
    last_heartbeat_ns: Option<u64>,
    last_own_heartbeat_ns: Option<u64>,
    last_stream_request_ns: Option<u64>,
    guided: bool,
    boot_t0_ms: Option<u32>,
    last_boot_ms: u32,
    /// Re-anchoring after a clock reset: sim time of the new t0, ns.
    t0_sim_ns: u64,
    telemetry_ns: Option<u64>,
    // Latest samples.
    attitude: Sample<Attitude>,
    attitude_fresh: bool,
    local: Sample<([f64; 3], [f64; 3])>,
    global: Sample<([f64; 3], [f64; 3])>,
    home: Option<LatLon>,
    latest_latlon: Option<(LatLon, f64)>,
    airspeed: Sample<f64>,
    /// The airspeed and attitude time of the last tick with a new airspeed.
    prev_airspeed: Option<(u64, f64)>,
    airspeed_new: bool,
    airspeed_rate: Option<f64>,
    throttle: Sample<f64>,
    alpha: Sample<f64>,
    accel_highres: Sample<f64>,
    accel_scaled: Sample<f64>,
    power: Sample<f64>,
    synthetic_airspeed: bool,
    degradation: u32,
    // Ticks (live mode) and sequence numbers.
    next_live_tick: u64,
    live: VecDeque<LiveTick>,
    nav_seq: u64,
    air_seq: u64,
    // Commanding.
    last_reposition: Option<(u64, [f64; 2], f64)>,
    last_speed: Option<(u64, f64)>,
}

/// A pass is commanded as a reposition this far beyond the waypoint, on the line from
/// the aircraft through it, m: more than the default loiter radius (60 m) plus the
/// distance at which the L1 loiter leaves its capture of the centre for the circle
/// (≈ 50 m at 12 m/s), so the aircraft is still flying straight at the waypoint.
pub const PASS_LEAD_M: f64 = 200.0;

/// Largest loiter radius sent, m.
pub const MAX_LOITER_RADIUS_M: f64 = 2000.0;
/// Smallest loiter radius sent (0 is "the autopilot's default"), m.
pub const MIN_LOITER_RADIUS_M: f64 = 10.0;

/// The air-relative flight-path angle γ of coordinated flight (no sideslip) from
/// pitch θ, angle of attack α and bank φ: `sin θ = cos α sin γ + sin α cos φ cos γ`,
/// solved for γ (`θ − α` wings level).
pub fn flight_path_angle(theta: f64, alpha: f64, phi: f64) -> f64 {
    let (sa, ca) = alpha.sin_cos();
    let b = sa * phi.cos();
    let amp = ca.hypot(b);
    (theta.sin() / amp).clamp(-1.0, 1.0).asin() - b.atan2(ca)
}

/// The reposition point of a pass: [`PASS_LEAD_M`] beyond the waypoint `wp` on the
/// line from the aircraft at `pos` (north/east, m); the waypoint itself when the
/// aircraft is on it.
pub fn pass_point(pos: [f64; 2], wp: [f64; 2]) -> [f64; 2] {
    let d = [wp[0] - pos[0], wp[1] - pos[1]];
    let n = d[0].hypot(d[1]);
    if n.is_nan() || n <= 1e-3 {
        return wp;
    }
    [
        wp[0] + d[0] / n * PASS_LEAD_M,
        wp[1] + d[1] / n * PASS_LEAD_M,
    ]
}

impl MavlinkBridge {
    /// Builds the core: the aircraft (mass, polar, power) and the tick rate from the
    /// scenario.
    pub fn new(scenario: &Scenario, cfg: BridgeConfig) -> Self {
        let a = &scenario.aircraft;
        let airframe = Airframe::from_aircraft(a);
        let aspect =
            1.0 / (std::f64::consts::PI * updraft_sim_plant::OSWALD_E * a.induced_drag_k.max(1e-6));
        Self {
            cfg,
            airframe,
            cl_alpha_per_rad: 2.0 * std::f64::consts::PI * aspect / (aspect + 2.0),
            max_power_w: a.max_power_w,
            cruise_airspeed_mps: a.cruise_airspeed_mps,
            plant_hz: scenario.clock.plant_hz,
            parser: FrameParser::new(),
            stats: BridgeStats::default(),
            system: cfg.autopilot_system,
            out_seq: 0,
            outbox: Vec::new(),
            link: LinkState::Waiting,
            last_heartbeat_ns: None,
            last_own_heartbeat_ns: None,
            last_stream_request_ns: None,
            guided: false,
            boot_t0_ms: None,
            last_boot_ms: 0,
            t0_sim_ns: 0,
            telemetry_ns: None,
            attitude: Sample::default(),
            attitude_fresh: false,
            local: Sample::default(),
            global: Sample::default(),
            home: None,
            latest_latlon: None,
            airspeed: Sample::default(),
            prev_airspeed: None,
            airspeed_new: false,
            airspeed_rate: None,
            throttle: Sample::default(),
            alpha: Sample::default(),
            accel_highres: Sample::default(),
            accel_scaled: Sample::default(),
            power: Sample::default(),
            synthetic_airspeed: false,
            degradation: 0,
            next_live_tick: 0,
            live: VecDeque::new(),
            nav_seq: 0,
            air_seq: 0,
            last_reposition: None,
            last_speed: None,
        }
    }

    pub fn stats(&self) -> BridgeStats {
        let mut s = self.stats;
        s.frames = *self.parser.counts();
        s
    }

    /// Packets and values refused so far (framing, foreign systems, bad values).
    pub fn rejected_inputs(&self) -> u64 {
        let s = self.stats();
        s.frames.refused() + s.foreign_frames + s.rejected_values
    }

    pub fn link(&self) -> LinkState {
        self.link
    }

    /// The autopilot's system id, once known.
    pub fn autopilot_system(&self) -> Option<u8> {
        self.system
    }

    /// Fallbacks in use at the last tick ([`degradation`] bits).
    pub fn degradation(&self) -> u32 {
        self.degradation
    }

    /// The latest telemetry time (sim time of the newest stamped message), ns.
    pub fn telemetry_time_ns(&self) -> Option<u64> {
        self.telemetry_ns
    }

    /// Whether the telemetry has reached the tick at `tick_time_ns` (its messages, or
    /// a later stamp, have arrived; stamps are whole milliseconds).
    pub fn has_reached(&self, tick_time_ns: u64) -> bool {
        self.telemetry_ns
            .is_some_and(|t| t >= tick_time_ns / 1_000_000 * 1_000_000)
    }

    /// Queues the loopback's tick marker: a SYSTEM_TIME stamped with guidance's tick
    /// at `sim_time_ns`, sent once the commands of that tick are queued (the simulated
    /// autopilot flies a tick's commands once it has seen the marker, so the lockstep
    /// loopback is deterministic). Not sent to a live autopilot.
    pub fn tick_marker(&mut self, sim_time_ns: u64) {
        let time_boot_ms = self.boot_ms_of(sim_time_ns);
        self.send(&MavMessage::SYSTEM_TIME(SYSTEM_TIME_DATA {
            time_unix_usec: 0,
            time_boot_ms,
        }));
    }

    /// Frames to send, in order (taken).
    pub fn take_outbox(&mut self) -> Vec<Vec<u8>> {
        std::mem::take(&mut self.outbox)
    }

    /// Forgets the telemetry clock: the next ATTITUDE is tick 0 again (live mode,
    /// while the bench is not up yet: nobody would take the ticks), and the messages
    /// sampled meanwhile (none was published: the topics' sequences start at 0).
    pub fn restart_clock(&mut self) {
        self.nav_seq = 0;
        self.air_seq = 0;
        self.boot_t0_ms = None;
        self.last_boot_ms = 0;
        self.t0_sim_ns = 0;
        self.telemetry_ns = None;
        self.next_live_tick = 0;
        self.live.clear();
        self.attitude = Sample::default();
        self.attitude_fresh = false;
    }

    /// Ticks closed by the telemetry (live mode), oldest first.
    pub fn take_live_tick(&mut self) -> Option<LiveTick> {
        self.live.pop_front()
    }

    /// Feeds received bytes; `datagram`: a whole UDP datagram (else a stream chunk).
    /// `now_ns`: the caller's monotonic time of receipt.
    pub fn receive(&mut self, now_ns: u64, bytes: &[u8], datagram: bool) {
        let mut frames = Vec::new();
        if datagram {
            self.parser.push_datagram(bytes, |f| frames.push(f));
        } else {
            self.parser.push(bytes, |f| frames.push(f));
        }
        for f in frames {
            self.handle_frame(now_ns, f);
        }
    }

    fn send(&mut self, msg: &MavMessage) {
        let header = MavHeader {
            system_id: u32::from(self.system.unwrap_or(1)),
            component_id: COMPANION_COMPONENT_ID,
            sequence: self.out_seq,
        };
        self.out_seq = self.out_seq.wrapping_add(1);
        self.outbox.push(encode(header, msg));
    }

    fn reject(&mut self) {
        self.stats.rejected_values += 1;
    }

    /// Handles one decoded frame.
    pub fn handle_frame(&mut self, now_ns: u64, f: Frame) {
        let sys = u8::try_from(f.header.system_id).ok();
        if let MavMessage::HEARTBEAT(h) = &f.message {
            let is_autopilot = h.autopilot != MavAutopilot::MAV_AUTOPILOT_INVALID
                && h.mavtype != MavType::MAV_TYPE_GCS;
            if self.system.is_none() && is_autopilot {
                self.system = sys;
            }
            if sys.is_some() && sys == self.system && is_autopilot {
                self.last_heartbeat_ns = Some(now_ns);
                // ArduPlane's GUIDED is custom mode 15.
                self.guided = h.custom_mode == 15;
                if self.link != LinkState::Up {
                    self.link = LinkState::Up;
                }
                return;
            }
        }
        if sys.is_none() || sys != self.system {
            self.stats.foreign_frames += 1;
            return;
        }
        self.handle_message(now_ns, &f.message);
    }

    /// Sim time of an autopilot `time_boot_ms`, ns (anchoring the clock on first use).
    fn sim_ns(&mut self, boot_ms: u32) -> u64 {
        let reset = self.boot_t0_ms.is_some() && boot_ms.saturating_add(1000) < self.last_boot_ms;
        if reset {
            // The autopilot rebooted: our time keeps running from where it was.
            self.stats.clock_resets += 1;
            self.t0_sim_ns = self.telemetry_ns.unwrap_or(0);
            self.boot_t0_ms = Some(boot_ms);
            self.last_boot_ms = boot_ms;
        } else {
            self.last_boot_ms = self.last_boot_ms.max(boot_ms);
        }
        let t0 = *self.boot_t0_ms.get_or_insert(boot_ms);
        let ns = self.t0_sim_ns + u64::from(boot_ms.saturating_sub(t0)) * 1_000_000;
        self.telemetry_ns = Some(self.telemetry_ns.map_or(ns, |t| t.max(ns)));
        ns
    }

    fn now_tel(&self) -> u64 {
        self.telemetry_ns.unwrap_or(0)
    }

    fn handle_message(&mut self, now_ns: u64, msg: &MavMessage) {
        let finite = |v: &[f32]| v.iter().all(|x| x.is_finite());
        match msg {
            MavMessage::ATTITUDE(a) => {
                let v = [
                    a.roll,
                    a.pitch,
                    a.yaw,
                    a.rollspeed,
                    a.pitchspeed,
                    a.yawspeed,
                ];
                if !finite(&v) || a.roll.abs() > 3.2 || a.pitch.abs() > 1.6 {
                    return self.reject();
                }
                let t = self.sim_ns(a.time_boot_ms);
                let f = |x: f32| f64::from(x);
                self.attitude.set(
                    Attitude {
                        t_ns: t,
                        euler: [f(a.roll), f(a.pitch), f(a.yaw)],
                        rates: [f(a.rollspeed), f(a.pitchspeed), f(a.yawspeed)],
                    },
                    t,
                );
                self.attitude_fresh = true;
                if self.cfg.live_clock {
                    self.close_live_ticks(now_ns, t);
                }
            }
            MavMessage::LOCAL_POSITION_NED(p) => {
                let v = [p.x, p.y, p.z, p.vx, p.vy, p.vz];
                if !finite(&v) {
                    return self.reject();
                }
                let t = self.sim_ns(p.time_boot_ms);
                let f = |x: f32| f64::from(x);
                self.local
                    .set(([f(p.x), f(p.y), f(p.z)], [f(p.vx), f(p.vy), f(p.vz)]), t);
            }
            MavMessage::GLOBAL_POSITION_INT(g) => {
                let ll = LatLon::from_e7(g.lat, g.lon);
                if ll.lat_deg.abs() > 90.0 || ll.lon_deg.abs() > 180.0 || (g.lat == 0 && g.lon == 0)
                {
                    return self.reject();
                }
                let t = self.sim_ns(g.time_boot_ms);
                let home = *self.home.get_or_insert(ll);
                let ne = ll.ne_from(home);
                let h = f64::from(g.relative_alt) * 1e-3;
                self.latest_latlon = Some((ll, h));
                let v = [
                    f64::from(g.vx) * 0.01,
                    f64::from(g.vy) * 0.01,
                    f64::from(g.vz) * 0.01,
                ];
                self.global.set(([ne[0], ne[1], -h], v), t);
            }
            MavMessage::VFR_HUD(h) => {
                if !h.airspeed.is_finite() || !(0.0..=150.0).contains(&h.airspeed) {
                    return self.reject();
                }
                let t = self.now_tel();
                let va = f64::from(h.airspeed);
                self.airspeed.set(va, t);
                self.airspeed_new = true;
                if h.throttle <= 100 {
                    self.throttle.set(f64::from(h.throttle), t);
                }
            }
            MavMessage::AOA_SSA(a) => {
                if !a.AOA.is_finite() || a.AOA.abs() > 45.0 {
                    return self.reject();
                }
                let t = self.now_tel();
                self.alpha.set(f64::from(a.AOA).to_radians(), t);
            }
            MavMessage::HIGHRES_IMU(i) => {
                if !i.xacc.is_finite() || i.xacc.abs() > 160.0 {
                    return self.reject();
                }
                let t = self.now_tel();
                self.accel_highres.set(f64::from(i.xacc), t);
            }
            MavMessage::SCALED_IMU(i) => {
                let t = self.sim_ns(i.time_boot_ms);
                self.accel_scaled.set(f64::from(i.xacc) * 1e-3 * G_MPS2, t);
            }
            MavMessage::SYS_STATUS(s) => {
                let t = self.now_tel();
                self.synthetic_airspeed = !s
                    .onboard_control_sensors_present
                    .contains(MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_DIFFERENTIAL_PRESSURE);
                // current_battery −1: not measured.
                if s.current_battery >= 0 && s.voltage_battery != u16::MAX {
                    let p = f64::from(s.voltage_battery)
                        * 1e-3
                        * f64::from(s.current_battery)
                        * 1e-2
                        * self.cfg.propulsive_efficiency;
                    self.power.set(p, t);
                }
            }
            MavMessage::SYSTEM_TIME(s) => {
                // The tick marker of the simulated autopilot (and a clock on a real one).
                self.sim_ns(s.time_boot_ms);
            }
            _ => {}
        }
    }

    /// The tick index of a sim time (nearest tick).
    fn tick_of(&self, t_ns: u64) -> u64 {
        (t_ns as f64 * 1e-9 * self.plant_hz).round() as u64
    }

    fn tick_time_ns(&self, tick: u64) -> u64 {
        (tick as f64 * 1e9 / self.plant_hz).round() as u64
    }

    /// Live mode: an ATTITUDE at `t_ns` closes its tick (and names the ticks it
    /// skipped: they are published empty).
    fn close_live_ticks(&mut self, received_ns: u64, t_ns: u64) {
        let k = self.tick_of(t_ns);
        if k < self.next_live_tick || self.live.len() > MAX_QUEUED_TICKS {
            return; // a second ATTITUDE in the same tick, or nobody takes ticks
        }
        // Bounded: a clock jump (a time_boot_ms far ahead) names at most the queue's
        // room of skipped ticks, not millions.
        while self.next_live_tick < k && self.live.len() < MAX_QUEUED_TICKS {
            let tick = self.next_live_tick;
            self.live.push_back(LiveTick {
                tick,
                sim_time_ns: self.tick_time_ns(tick),
                output: BridgeOutput::default(),
                received_ns,
            });
            self.next_live_tick += 1;
        }
        let output = self.sample(k);
        self.live.push_back(LiveTick {
            tick: k,
            sim_time_ns: self.tick_time_ns(k),
            output,
            received_ns,
        });
        self.next_live_tick = k + 1;
    }

    /// The navigation state and air data for tick `tick` from the latest samples: the
    /// attitude must have arrived since the previous call (it is the clock); the other
    /// samples may be older, up to [`BridgeConfig::stale_after_ns`]. Both messages
    /// are stamped with the attitude's time (the measurement instant) and `tick`.
    pub fn sample(&mut self, tick: u64) -> BridgeOutput {
        let mut out = BridgeOutput::default();
        let stale = self.cfg.stale_after_ns;
        let now = self.now_tel();
        if !std::mem::take(&mut self.attitude_fresh) {
            return out;
        }
        let Some(att) = self.attitude.value else {
            return out;
        };
        let header = Header {
            sim_time_ns: att.t_ns,
            tick,
            seq: 0,
        };
        let mut deg = 0;
        let posvel = match self.local.fresh(now, stale) {
            Some(pv) => Some(pv),
            None => {
                let g = self.global.fresh(now, stale);
                if g.is_some() {
                    deg |= degradation::POSITION_FROM_GLOBAL;
                }
                g
            }
        };
        if let Some((pos, vel)) = posvel {
            out.nav = Some(NavState {
                header: Header {
                    seq: self.nav_seq,
                    ..header
                },
                position_ned_m: pos,
                velocity_ned_mps: vel,
                euler_rad: att.euler,
                body_rates_radps: att.rates,
            });
            self.nav_seq += 1;
        }
        if let Some(va) = self.airspeed.fresh(now, stale) {
            if std::mem::take(&mut self.airspeed_new) {
                if let Some((t_prev, va_prev)) = self.prev_airspeed
                    && att.t_ns > t_prev
                {
                    self.airspeed_rate = Some((va - va_prev) / ((att.t_ns - t_prev) as f64 * 1e-9));
                }
                self.prev_airspeed = Some((att.t_ns, va));
            }
            if self.synthetic_airspeed {
                deg |= degradation::SYNTHETIC_AIRSPEED;
            }
            let [phi, theta, _] = att.euler;
            let alpha = match self.alpha.fresh(now, stale) {
                Some(a) => a,
                None => {
                    deg |= degradation::ALPHA_FROM_LIFT_MODEL;
                    // Level-turn lift at this bank: CL = m g / (q S cos φ).
                    let cl = self
                        .airframe
                        .lift_coefficient(va, self.airframe.weight_n() / phi.cos().max(0.1));
                    cl / self.cl_alpha_per_rad
                }
            };
            let gamma = flight_path_angle(theta, alpha, phi);
            let accel = match (
                self.accel_highres.fresh(now, stale),
                self.accel_scaled.fresh(now, stale),
            ) {
                (Some(a), _) => Some(a),
                (None, Some(a)) => {
                    deg |= degradation::ACCEL_FROM_SCALED_IMU;
                    Some(a)
                }
                (None, None) => self.airspeed_rate.map(|dva| {
                    deg |= degradation::ACCEL_FROM_AIRSPEED;
                    // The specific force the energy estimator inverts (its
                    // coordinated-turn form) to get back this dVa/dt.
                    let n_perp = G_MPS2 * gamma.cos() * phi.sin() * phi.tan();
                    dva * alpha.cos() + n_perp * alpha.sin() + G_MPS2 * theta.sin()
                }),
            };
            let power = match (
                self.power.fresh(now, stale),
                self.throttle.fresh(now, stale),
            ) {
                (Some(p), _) => p,
                (None, Some(thr)) => {
                    deg |= degradation::POWER_FROM_THROTTLE;
                    thr * 0.01 * self.max_power_w
                }
                (None, None) => {
                    deg |= degradation::POWER_ASSUMED_ZERO;
                    0.0
                }
            };
            let lift = self.airframe.weight_n() * gamma.cos() / phi.cos().max(0.1);
            let drag = self.airframe.drag_n(va, lift);
            if let Some(ax) = accel
                && [alpha, ax, power, drag].iter().all(|v| v.is_finite())
            {
                out.air = Some(AirData {
                    header: Header {
                        seq: self.air_seq,
                        ..header
                    },
                    airspeed_mps: va,
                    alpha_rad: alpha,
                    body_x_accel_mps2: ax,
                    power_w: power.max(0.0),
                    drag_n: drag,
                });
                self.air_seq += 1;
            }
        }
        self.degradation = deg;
        out
    }

    /// Periodic work at caller time `now_ns`: our heartbeat (1 Hz), the stream
    /// requests (every 5 s until ATTITUDE flows), the link-loss check.
    pub fn poll(&mut self, now_ns: u64) {
        if self
            .last_own_heartbeat_ns
            .is_none_or(|t| now_ns.saturating_sub(t) >= 1_000_000_000)
        {
            self.last_own_heartbeat_ns = Some(now_ns);
            self.send(&MavMessage::HEARTBEAT(HEARTBEAT_DATA {
                custom_mode: 0,
                mavtype: MavType::MAV_TYPE_ONBOARD_CONTROLLER,
                autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
                base_mode: MavModeFlag::empty(),
                system_status: MavState::MAV_STATE_ACTIVE,
                mavlink_version: 3,
            }));
        }
        if let (LinkState::Up, Some(t)) = (self.link, self.last_heartbeat_ns)
            && now_ns.saturating_sub(t) > self.cfg.heartbeat_timeout_ns
        {
            self.link = LinkState::Lost;
            self.stats.link_losses += 1;
        }
        let attitude_flows = self
            .attitude
            .value
            .is_some_and(|a| self.now_tel().saturating_sub(a.t_ns) < self.cfg.stale_after_ns);
        if let Some(sys) = self.system
            && self.link == LinkState::Up
            && !attitude_flows
            && self
                .last_stream_request_ns
                .is_none_or(|t| now_ns.saturating_sub(t) >= 5_000_000_000)
        {
            self.last_stream_request_ns = Some(now_ns);
            for (id, interval_us) in STREAMS {
                self.send(&MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
                    param1: id as f32,
                    param2: interval_us,
                    command: MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
                    target_system: sys,
                    target_component: 1,
                    ..Default::default()
                }));
            }
        }
    }

    /// The estimate, for ground stations: [`ESTIMATE_NAMES`] as NAMED_VALUE_FLOAT.
    /// Non-finite values are not sent.
    pub fn publish_estimate(&mut self, e: &ThermalEstimate) {
        let boot_ms = self.boot_ms_of(e.header.sim_time_ns);
        let values = [
            e.state_mean[0],
            e.state_mean[1],
            e.wc_mps,
            e.r2_m,
            e.trust,
            if e.locked { 1.0 } else { 0.0 },
        ];
        for (name, v) in ESTIMATE_NAMES.iter().zip(values) {
            if !v.is_finite() {
                self.stats.rejected_values += 1;
                continue;
            }
            self.send(&MavMessage::NAMED_VALUE_FLOAT(NAMED_VALUE_FLOAT_DATA {
                time_boot_ms: boot_ms,
                value: v as f32,
                name: (*name).into(),
            }));
            self.stats.estimates_sent += 1;
        }
    }

    fn boot_ms_of(&self, sim_ns: u64) -> u32 {
        let t0 = self.boot_t0_ms.unwrap_or(0);
        let rel = sim_ns.saturating_sub(self.t0_sim_ns) / 1_000_000;
        t0.saturating_add(u32::try_from(rel).unwrap_or(u32::MAX))
    }

    /// The guidance's intent as GUIDED-mode commands (see the module docs); `now_ns`
    /// is the time of the rate limit: the telemetry's ([`Self::telemetry_time_ns`]),
    /// so a faster-than-real-time loopback commands at the same sim-time rate. Returns how many frames
    /// were queued.
    pub fn command(&mut self, now_ns: u64, c: &GuidanceCommand) -> usize {
        if !self.cfg.command || self.link != LinkState::Up {
            self.stats.commands_withheld += 1;
            return 0;
        }
        let Some(sys) = self.system else {
            self.stats.commands_withheld += 1;
            return 0;
        };
        // The aircraft's own position ties our local frame to latitude/longitude.
        let (Some((here_ll, rel_alt)), Some(att_pos)) = (
            self.latest_latlon,
            self.local
                .value
                .map(|(p, _)| [p[0], p[1]])
                .or(self.global.value.map(|(p, _)| [p[0], p[1]])),
        ) else {
            self.stats.commands_withheld += 1;
            return 0;
        };
        let mut queued = 0;
        let radius = if c.mode == guidance_code::CENTRING {
            c.orbit_radius_m
        } else {
            0.0 // passes: fly to the waypoint; the autopilot's default loiter there
        };
        let target = if c.mode == guidance_code::CENTRING {
            c.target_ne_m
        } else {
            pass_point(att_pos, c.target_ne_m)
        };
        let finite = target.iter().all(|v| v.is_finite()) && radius.is_finite();
        let radius_ok =
            radius == 0.0 || (MIN_LOITER_RADIUS_M..=MAX_LOITER_RADIUS_M).contains(&radius);
        let ll = here_ll.offset(target[0] - att_pos[0], target[1] - att_pos[1]);
        match (finite && radius_ok && rel_alt.is_finite())
            .then(|| ll.to_e7())
            .flatten()
        {
            None => self.stats.commands_refused += 1,
            Some((lat, lon)) => {
                let due = self.last_reposition.is_none_or(|(t, p, r)| {
                    let moved = (p[0] - target[0]).hypot(p[1] - target[1]);
                    now_ns.saturating_sub(t) >= self.cfg.command_interval_ns
                        && (moved >= self.cfg.command_deadband_m
                            || (r - radius).abs() >= self.cfg.command_deadband_m
                            || !self.guided)
                });
                if due {
                    self.last_reposition = Some((now_ns, target, radius));
                    self.send(&MavMessage::COMMAND_INT(COMMAND_INT_DATA {
                        param1: -1.0, // ground speed: unchanged
                        param2: 1.0,  // MAV_DO_REPOSITION_FLAGS_CHANGE_MODE: to GUIDED
                        param3: radius as f32,
                        param4: 0.0,
                        x: lat,
                        y: lon,
                        z: rel_alt as f32,
                        command: MavCmd::MAV_CMD_DO_REPOSITION,
                        target_system: sys,
                        target_component: 1,
                        frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
                        current: 0,
                        autocontinue: 0,
                    }));
                    self.stats.commands_sent += 1;
                    queued += 1;
                } else {
                    self.stats.commands_rate_limited += 1;
                }
            }
        }
        let va = c.airspeed_cmd_mps;
        let stall = self.airframe.stall_speed_mps(1.0);
        if !va.is_finite() || va < stall || va > 3.0 * self.cruise_airspeed_mps {
            self.stats.commands_refused += 1;
        } else if self.last_speed.is_none_or(|(t, v)| {
            (v - va).abs() >= 0.5 && now_ns.saturating_sub(t) >= self.cfg.command_interval_ns
        }) {
            self.last_speed = Some((now_ns, va));
            self.send(&MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
                param1: 0.0, // airspeed
                param2: va as f32,
                param3: -1.0, // throttle: unchanged
                command: MavCmd::MAV_CMD_DO_CHANGE_SPEED,
                target_system: sys,
                target_component: 1,
                ..Default::default()
            }));
            self.stats.commands_sent += 1;
            queued += 1;
        }
        queued
    }
}
