//! The simulated autopilot of `updraft run --mavlink-loopback`: what an ArduPlane would
//! send a companion computer, made from the bench's own sensor messages, and a check
//! of what comes back.
//!
//! Every plant tick it encodes the tick's [`NavState`] and [`AirData`] (the
//! sensor-bridge core's output, so the scenario's noise, latency and dropouts apply as
//! on the direct bench) as the messages the bridge reads (see [`crate::bridge`]),
//! ending with SYSTEM_TIME (the tick marker: the bridge handles tick `k` once it has
//! seen it), and a HEARTBEAT once a second. Quantisation is MAVLink's: `f32` fields,
//! power as SYS_STATUS millivolts × centiamperes. It decodes what the companion sends:
//! GUIDED-mode commands are checked field by field and counted valid or invalid;
//! NAMED_VALUE_FLOAT estimates are counted.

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
    /// Packets refused by the framing check.
    pub refused_packets: u64,
}

/// The last reposition received: where, how, and the airspeed demanded.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GuidedTarget {
    pub north_m: f64,
    pub east_m: f64,
    pub radius_m: f64,
    pub airspeed_mps: Option<f64>,
}

/// The simulated autopilot.
#[derive(Debug, Clone, Default)]
pub struct SimAutopilot {
    seq: u8,
    last_heartbeat_ms: Option<u64>,
    max_power_w: f64,
    parser: FrameParser,
    log: AutopilotLog,
    target: Option<GuidedTarget>,
}

/// The autopilot's `time_boot_ms` of a sim time.
pub fn boot_ms(sim_time_ns: u64) -> u32 {
    BOOT_OFFSET_MS.saturating_add(u32::try_from(sim_time_ns / 1_000_000).unwrap_or(u32::MAX))
}

impl SimAutopilot {
    /// `max_power_w`: the aircraft's, for VFR_HUD's throttle percentage.
    pub fn new(max_power_w: f64) -> Self {
        Self {
            max_power_w,
            ..Default::default()
        }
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
                    custom_mode: if self.target.is_some() { 15 } else { 10 }, // GUIDED / AUTO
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
                if ok {
                    let ne = ll.ne_from(HOME);
                    let airspeed = self.target.and_then(|t| t.airspeed_mps);
                    self.target = Some(GuidedTarget {
                        north_m: ne[0],
                        east_m: ne[1],
                        radius_m: f64::from(c.param3),
                        airspeed_mps: airspeed,
                    });
                    self.log.repositions += 1;
                } else {
                    self.log.invalid_commands += 1;
                }
            }
            MavMessage::COMMAND_LONG(c) if c.command == MavCmd::MAV_CMD_DO_CHANGE_SPEED => {
                if c.target_system == SYSTEM_ID
                    && c.param2.is_finite()
                    && (1.0..100.0).contains(&c.param2)
                {
                    self.log.speed_changes += 1;
                    if let Some(t) = &mut self.target {
                        t.airspeed_mps = Some(f64::from(c.param2));
                    }
                } else {
                    self.log.invalid_commands += 1;
                }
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
