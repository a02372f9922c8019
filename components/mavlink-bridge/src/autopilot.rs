//! The simulated autopilot of `updraft run --mavlink-loopback`: what an ArduPlane would
//! send a companion computer, made from the bench's own sensor messages, and a check
//! of what comes back.
//!
//! Every plant tick it encodes the tick's [`NavState`] and [`AirData`] (the
//! sensor-bridge core's output, so the scenario's noise, latency and dropouts apply as
//! on the direct bench) as the messages the bridge reads (see [`crate::bridge`]),
//! ending with SYSTEM_TIME (the tick marker: the bridge handles tick `k` once it has
//! seen it), and a HEARTBEAT once a second (custom mode AUTO, or GUIDED once a
//! reposition has been accepted). Quantisation is MAVLink's: `f32` fields, power as
//! SYS_STATUS millivolts × centiamperes.
//!
//! It flies what the companion sends as ArduPlane does in GUIDED mode
//! (`GCS_MAVLINK_Plane::handle_command_int_do_reposition`, `ModeGuided`):
//! `MAV_CMD_DO_REPOSITION` (COMMAND_INT, global frame) with the change-mode flag (or
//! while already GUIDED) switches to GUIDED and loiters about the point, param3 > 0 its
//! radius (kept until another positive one; entering GUIDED resets it to
//! [`WP_LOITER_RAD_M`]), param4 non-zero counter-clockwise, else clockwise; without the
//! flag outside GUIDED it is refused (MAV_RESULT_FAILED) and counted.
//! `MAV_CMD_DO_CHANGE_SPEED` sets the airspeed demand. Its navigation is the L1 loiter
//! ([`crate::l1`]) on its own navigation state (the tick's [`NavState`]): [`SimAutopilot::fly`]
//! gives the bank and airspeed demands for the plant. Until a reposition is accepted it
//! is in AUTO and flies its own plan: the bench's guidance (`fly` returns `None`). The
//! altitude of a reposition is checked, not flown: the plant's own power loop holds
//! `aircraft.hold_altitude_m`, as on the direct bench. Commands with a NaN, an
//! out-of-range field, the wrong target or frame are refused and counted;
//! NAMED_VALUE_FLOAT estimates are counted. The companion's SYSTEM_TIME, sent after
//! the commands of each guidance tick in the loopback, is its tick marker
//! ([`SimAutopilot::companion_time_ms`]).

use mavlink::MavHeader;
use mavlink::dialects::ardupilotmega::{
    AOA_SSA_DATA, ATTITUDE_DATA, GLOBAL_POSITION_INT_DATA, HEARTBEAT_DATA, HIGHRES_IMU_DATA,
    HighresImuUpdatedFlags, LOCAL_POSITION_NED_DATA, MavAutopilot, MavCmd, MavFrame, MavMessage,
    MavModeFlag, MavState, MavSysStatusSensor, MavType, SYS_STATUS_DATA, SYSTEM_TIME_DATA,
    VFR_HUD_DATA,
};
use updraft_interfaces::{AirData, NavState};

use crate::frame::{FrameParser, encode};
use crate::geo::LatLon;
use crate::l1::{L1Loiter, WP_LOITER_RAD_M, bank_for_accel};

/// ArduPlane's custom mode numbers in HEARTBEAT.
pub mod plane_mode {
    pub const AUTO: u32 = 10;
    pub const GUIDED: u32 = 15;
}

/// The simulated autopilot's system id.
pub const SYSTEM_ID: u8 = 1;
/// Its `time_boot_ms` at sim time 0 (it has been up a minute).
pub const BOOT_OFFSET_MS: u32 = 60_000;
/// Home: ArduPilot SITL's default location.
pub const HOME: LatLon = LatLon {
    lat_deg: -35.363261,
    lon_deg: 149.165230,
};
/// The battery voltage it reports, V.
pub const BATTERY_V: f64 = 12.6;

/// What the simulated autopilot has received.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct AutopilotLog {
    pub heartbeats: u64,
    pub repositions: u64,
    pub speed_changes: u64,
    pub stream_requests: u64,
    pub named_values: u64,
    /// Commands with a NaN, an out-of-range field, the wrong target or frame.
    pub invalid_commands: u64,
    /// Valid repositions refused outside GUIDED without the change-mode flag.
    pub refused_not_guided: u64,
    /// Packets refused by the framing check.
    pub refused_packets: u64,
}

/// The GUIDED target: the loiter point (the autopilot's local north/east, m), the
/// radius commanded (param3; 0: none, [`WP_LOITER_RAD_M`] is flown), the direction and
/// the airspeed demanded (DO_CHANGE_SPEED).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GuidedTarget {
    pub north_m: f64,
    pub east_m: f64,
    pub radius_m: f64,
    pub counter_clockwise: bool,
    pub airspeed_mps: Option<f64>,
}

impl GuidedTarget {
    /// The radius flown, m (ArduPlane's `update_loiter`: ≤ 1 m is WP_LOITER_RAD).
    pub fn loiter_radius_m(&self) -> f64 {
        if self.radius_m <= 1.0 {
            WP_LOITER_RAD_M
        } else {
            self.radius_m
        }
    }
}

/// The demands of the autopilot's navigation for the plant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Demand {
    pub bank_rad: f64,
    pub airspeed_mps: f64,
}

/// The simulated autopilot.
#[derive(Debug, Clone)]
pub struct SimAutopilot {
    seq: u8,
    last_heartbeat_ms: Option<u64>,
    max_power_w: f64,
    max_bank_rad: f64,
    cruise_airspeed_mps: f64,
    parser: FrameParser,
    log: AutopilotLog,
    /// In GUIDED (a reposition accepted), its target.
    target: Option<GuidedTarget>,
    /// The airspeed demanded by DO_CHANGE_SPEED (kept across modes).
    airspeed_mps: Option<f64>,
    l1: L1Loiter,
    companion_time_ms: Option<u32>,
}

/// The autopilot's `time_boot_ms` of a sim time.
pub fn boot_ms(sim_time_ns: u64) -> u32 {
    BOOT_OFFSET_MS.saturating_add(u32::try_from(sim_time_ns / 1_000_000).unwrap_or(u32::MAX))
}

impl SimAutopilot {
    /// From the scenario's aircraft: its power (VFR_HUD's throttle percentage), bank
    /// limit and cruise airspeed (the airspeed demand until DO_CHANGE_SPEED).
    pub fn new(aircraft: &updraft_interfaces::AircraftConfig) -> Self {
        Self {
            seq: 0,
            last_heartbeat_ms: None,
            max_power_w: aircraft.max_power_w,
            max_bank_rad: aircraft.max_bank_deg.to_radians(),
            cruise_airspeed_mps: aircraft.cruise_airspeed_mps,
            parser: FrameParser::new(),
            log: AutopilotLog::default(),
            target: None,
            airspeed_mps: None,
            l1: L1Loiter::default(),
            companion_time_ms: None,
        }
    }

    /// Whether it is in GUIDED (a reposition accepted), else AUTO.
    pub fn guided(&self) -> bool {
        self.target.is_some()
    }

    /// The latest `time_boot_ms` of the companion's SYSTEM_TIME (its tick marker in the
    /// loopback: the commands of guidance's tick at that time have all been sent).
    pub fn companion_time_ms(&self) -> Option<u32> {
        self.companion_time_ms
    }

    /// GUIDED: the bank and airspeed demands of the L1 loiter about the target, from
    /// the autopilot's navigation state `nav`; `None` in AUTO (the plant flies its own
    /// plan) or with a non-finite state.
    pub fn fly(&mut self, nav: &NavState) -> Option<Demand> {
        let t = self.target?;
        let finite = nav
            .position_ned_m
            .iter()
            .chain(&nav.velocity_ned_mps)
            .chain(&nav.euler_rad)
            .all(|v| v.is_finite());
        if !finite {
            return None;
        }
        let accel = self.l1.lateral_accel(
            [nav.position_ned_m[0], nav.position_ned_m[1]],
            [nav.velocity_ned_mps[0], nav.velocity_ned_mps[1]],
            nav.euler_rad[2],
            [t.north_m, t.east_m],
            t.loiter_radius_m(),
            if t.counter_clockwise { -1 } else { 1 },
        );
        Some(Demand {
            bank_rad: bank_for_accel(accel, nav.euler_rad[1], self.max_bank_rad),
            airspeed_mps: self.airspeed_mps.unwrap_or(self.cruise_airspeed_mps),
        })
    }

    pub fn log(&self) -> AutopilotLog {
        let mut l = self.log;
        l.refused_packets = self.parser.counts().refused();
        l
    }

    /// The latest GUIDED target received.
    pub fn target(&self) -> Option<GuidedTarget> {
        self.target
    }

    fn frame(&mut self, out: &mut Vec<u8>, m: &MavMessage) {
        let h = MavHeader {
            system_id: u32::from(SYSTEM_ID),
            component_id: 1,
            sequence: self.seq,
        };
        self.seq = self.seq.wrapping_add(1);
        out.extend(encode(h, m));
    }

    /// The telemetry of one tick (one UDP datagram): `tick_time_ns` is the plant
    /// tick's sim time, `nav` and `air` what the sensors produced for it.
    pub fn telemetry(
        &mut self,
        tick_time_ns: u64,
        nav: Option<&NavState>,
        air: Option<&AirData>,
    ) -> Vec<u8> {
        let mut out = Vec::with_capacity(400);
        let now_ms = u64::from(boot_ms(tick_time_ns));
        if self.last_heartbeat_ms.is_none_or(|t| now_ms >= t + 1000) {
            self.last_heartbeat_ms = Some(now_ms);
            self.frame(
                &mut out,
                &MavMessage::HEARTBEAT(HEARTBEAT_DATA {
                    custom_mode: if self.guided() {
                        plane_mode::GUIDED
                    } else {
                        plane_mode::AUTO
                    },
                    mavtype: MavType::MAV_TYPE_FIXED_WING,
                    autopilot: MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
                    base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
                        | MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED,
                    system_status: MavState::MAV_STATE_ACTIVE,
                    mavlink_version: 3,
                }),
            );
        }
        let f = |x: f64| x as f32;
        if let Some(a) = air {
            let t = boot_ms(a.header.sim_time_ns);
            self.frame(
                &mut out,
                &MavMessage::HIGHRES_IMU(HIGHRES_IMU_DATA {
                    time_usec: u64::from(t) * 1000,
                    xacc: f(a.body_x_accel_mps2),
                    fields_updated: HighresImuUpdatedFlags::HIGHRES_IMU_UPDATED_XACC,
                    ..Default::default()
                }),
            );
            self.frame(
                &mut out,
                &MavMessage::AOA_SSA(AOA_SSA_DATA {
                    time_usec: u64::from(t) * 1000,
                    AOA: f(a.alpha_rad.to_degrees()),
                    SSA: 0.0,
                }),
            );
            let current_ca = (a.power_w / BATTERY_V * 100.0).round().clamp(0.0, 32767.0);
            let sensors = MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_DIFFERENTIAL_PRESSURE
                | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_ACCEL
                | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_GPS;
            self.frame(
                &mut out,
                &MavMessage::SYS_STATUS(SYS_STATUS_DATA {
                    onboard_control_sensors_present: sensors,
                    onboard_control_sensors_enabled: sensors,
                    onboard_control_sensors_health: sensors,
                    voltage_battery: (BATTERY_V * 1000.0) as u16,
                    current_battery: current_ca as i16,
                    battery_remaining: -1,
                    ..Default::default()
                }),
            );
        }
        if let Some(n) = nav {
            let t = boot_ms(n.header.sim_time_ns);
            let [pn, pe, pd] = n.position_ned_m;
            let [vn, ve, vd] = n.velocity_ned_mps;
            self.frame(
                &mut out,
                &MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
                    time_boot_ms: t,
                    x: f(pn),
                    y: f(pe),
                    z: f(pd),
                    vx: f(vn),
                    vy: f(ve),
                    vz: f(vd),
                }),
            );
            let ll = HOME.offset(pn, pe);
            let (lat, lon) = ll.to_e7().unwrap_or((0, 0));
            let cm = |v: f64| (v * 100.0).round().clamp(-32768.0, 32767.0) as i16;
            self.frame(
                &mut out,
                &MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
                    time_boot_ms: t,
                    lat,
                    lon,
                    alt: (-pd * 1000.0) as i32,
                    relative_alt: (-pd * 1000.0) as i32,
                    vx: cm(vn),
                    vy: cm(ve),
                    vz: cm(vd),
                    hdg: (n.euler_rad[2].to_degrees().rem_euclid(360.0) * 100.0) as u16,
                }),
            );
        }
        if let Some(a) = air {
            let ground = nav.map_or(0.0, |n| n.velocity_ned_mps[0].hypot(n.velocity_ned_mps[1]));
            let throttle = if self.max_power_w > 0.0 {
                (100.0 * a.power_w / self.max_power_w)
                    .round()
                    .clamp(0.0, 100.0)
            } else {
                0.0
            };
            self.frame(
                &mut out,
                &MavMessage::VFR_HUD(VFR_HUD_DATA {
                    airspeed: f(a.airspeed_mps),
                    groundspeed: f(ground),
                    alt: nav.map_or(0.0, |n| f(-n.position_ned_m[2])),
                    climb: nav.map_or(0.0, |n| f(-n.velocity_ned_mps[2])),
                    heading: nav
                        .map_or(0, |n| n.euler_rad[2].to_degrees().rem_euclid(360.0) as i16),
                    throttle: throttle as u16,
                }),
            );
        }
        if let Some(n) = nav {
            let t = boot_ms(n.header.sim_time_ns);
            let [r, p, y] = n.euler_rad;
            let [rp, rq, rr] = n.body_rates_radps;
            self.frame(
                &mut out,
                &MavMessage::ATTITUDE(ATTITUDE_DATA {
                    time_boot_ms: t,
                    roll: f(r),
                    pitch: f(p),
                    yaw: f(y),
                    rollspeed: f(rp),
                    pitchspeed: f(rq),
                    yawspeed: f(rr),
                }),
            );
        }
        self.frame(
            &mut out,
            &MavMessage::SYSTEM_TIME(SYSTEM_TIME_DATA {
                time_unix_usec: 0,
                time_boot_ms: boot_ms(tick_time_ns),
            }),
        );
        out
    }

    /// Decodes one datagram from the companion and checks its commands.
    pub fn receive(&mut self, bytes: &[u8]) {
        let mut msgs = Vec::new();
        self.parser.push_datagram(bytes, |f| msgs.push(f.message));
        for m in msgs {
            self.check(&m);
        }
    }

    fn check(&mut self, m: &MavMessage) {
        match m {
            MavMessage::HEARTBEAT(_) => self.log.heartbeats += 1,
            MavMessage::NAMED_VALUE_FLOAT(v) => {
                if v.value.is_finite() {
                    self.log.named_values += 1;
                } else {
                    self.log.invalid_commands += 1;
                }
            }
            MavMessage::COMMAND_INT(c) if c.command == MavCmd::MAV_CMD_DO_REPOSITION => {
                let ll = LatLon::from_e7(c.x, c.y);
                let ok = c.target_system == SYSTEM_ID
                    && c.frame == MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT
                    && [c.param1, c.param2, c.param3, c.param4, c.z]
                        .iter()
                        .all(|v| v.is_finite())
                    && ll.lat_deg.abs() <= 90.0
                    && ll.lon_deg.abs() <= 180.0
                    && c.param3.abs() <= 2000.0
                    && (0.0..10_000.0).contains(&c.z);
                let change_mode = (c.param2 as i32) & 1 != 0;
                if !ok {
                    self.log.invalid_commands += 1;
                } else if !change_mode && !self.guided() {
                    self.log.refused_not_guided += 1;
                } else {
                    let ne = ll.ne_from(HOME);
                    // Entering GUIDED resets the radius to WP_LOITER_RAD; a positive
                    // param3 sets it, 0 keeps the last one.
                    let kept = self.target.map_or(0.0, |t| t.radius_m);
                    self.target = Some(GuidedTarget {
                        north_m: ne[0],
                        east_m: ne[1],
                        radius_m: if c.param3 > 0.0 {
                            f64::from(c.param3)
                        } else {
                            kept
                        },
                        counter_clockwise: c.param4 != 0.0,
                        airspeed_mps: self.airspeed_mps,
                    });
                    self.log.repositions += 1;
                }
            }
            MavMessage::COMMAND_LONG(c) if c.command == MavCmd::MAV_CMD_DO_CHANGE_SPEED => {
                if c.target_system == SYSTEM_ID
                    && c.param2.is_finite()
                    && (1.0..100.0).contains(&c.param2)
                {
                    self.log.speed_changes += 1;
                    self.airspeed_mps = Some(f64::from(c.param2));
                    if let Some(t) = &mut self.target {
                        t.airspeed_mps = self.airspeed_mps;
                    }
                } else {
                    self.log.invalid_commands += 1;
                }
            }
            MavMessage::SYSTEM_TIME(t) => {
                self.companion_time_ms = Some(
                    self.companion_time_ms
                        .map_or(t.time_boot_ms, |m| m.max(t.time_boot_ms)),
                );
            }
            MavMessage::COMMAND_LONG(c) if c.command == MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL => {
                self.log.stream_requests += 1;
            }
            MavMessage::COMMAND_INT(_) | MavMessage::COMMAND_LONG(_) => {
                self.log.invalid_commands += 1;
            }
            _ => {}
        }
    }
}
