//! The bridge against the simulated autopilot and hand-made packets.

use mavlink::MavHeader;
use mavlink::dialects::ardupilotmega::{
    ATTITUDE_DATA, HEARTBEAT_DATA, LOCAL_POSITION_NED_DATA, MavAutopilot, MavCmd, MavMessage,
    MavType, VFR_HUD_DATA,
};
use updraft_interfaces::{
    AirData, GuidanceCommand, Header, NavState, Scenario, ThermalEstimate, guidance_code,
};
use updraft_models::{Airframe, G_MPS2};

use crate::autopilot::{self, SimAutopilot};
use crate::frame::{FrameParser, encode};
use crate::{BridgeConfig, LinkState, MavlinkBridge, degradation};

const MS: u64 = 1_000_000;
const S: u64 = 1_000_000_000;

fn nav(t_ns: u64, tick: u64) -> NavState {
    NavState {
        header: Header {
            sim_time_ns: t_ns,
            tick,
            seq: 0,
        },
        position_ned_m: [-150.0 + 12.0 * t_ns as f64 * 1e-9, 3.5, -300.0],
        velocity_ned_mps: [12.0, 0.25, 0.8],
        euler_rad: [0.3, 0.05, 0.02],
        body_rates_radps: [0.01, 0.02, 0.2],
    }
}

fn air(t_ns: u64, tick: u64) -> AirData {
    AirData {
        header: Header {
            sim_time_ns: t_ns,
            tick,
            seq: 0,
        },
        airspeed_mps: 12.3,
        alpha_rad: 0.09,
        body_x_accel_mps2: 0.41,
        power_w: 37.5,
        drag_n: 1.6,
    }
}

fn loopback() -> (MavlinkBridge, SimAutopilot) {
    let s = Scenario::default();
    let cfg = BridgeConfig {
        live_clock: false,
        ..Default::default()
    };
    (MavlinkBridge::new(&s, cfg), SimAutopilot::new(&s.aircraft))
}

fn airframe(s: &Scenario) -> Airframe {
    Airframe::from_aircraft(&s.aircraft)
}

#[test]
fn the_simulated_autopilot_round_trips_every_field_to_mavlink_precision() {
    let (mut b, mut ap) = loopback();
    for k in 0..3u64 {
        let t = k * 20 * MS;
        let bytes = ap.telemetry(t, Some(&nav(t, k)), Some(&air(t, k)));
        b.receive(k, &bytes, true);
        assert!(b.has_reached(t));
        assert!(!b.has_reached(t + 20 * MS));
        let out = b.sample(k);
        let (n, a) = (out.nav.unwrap(), out.air.unwrap());
        let wn = nav(t, k);
        assert_eq!(n.header.sim_time_ns, t);
        assert_eq!((n.header.tick, a.header.tick), (k, k));
        assert_eq!((n.header.seq, a.header.seq), (k, k));
        for i in 0..3 {
            // f32: 2⁻²⁴ relative.
            assert!((n.position_ned_m[i] - wn.position_ned_m[i]).abs() < 3e-5);
            assert!((n.velocity_ned_mps[i] - wn.velocity_ned_mps[i]).abs() < 1e-6);
            assert!((n.euler_rad[i] - wn.euler_rad[i]).abs() < 1e-7);
        }
        assert!((a.airspeed_mps - 12.3).abs() < 1e-6);
        assert!((a.alpha_rad - 0.09).abs() < 1e-7);
        assert!((a.body_x_accel_mps2 - 0.41).abs() < 1e-7);
        // 12.6 V × round(37.5 W / 12.6 V in cA) = 37.548 W: within one centiampere.
        assert!(
            (a.power_w - 37.5).abs() <= 0.126 / 2.0 + 1e-9,
            "{}",
            a.power_w
        );
        // Drag from the scenario's polar at L = m g cos(θ − α) / cos φ.
        let s = Scenario::default();
        let af = airframe(&s);
        let gamma = crate::bridge::flight_path_angle(0.05, 0.09, 0.3);
        let lift = af.weight_n() * gamma.cos() / 0.3f64.cos();
        assert!((a.drag_n - af.drag_n(12.3, lift)).abs() < 1e-5);
        assert_eq!(b.degradation(), 0);
    }
    assert_eq!(b.link(), LinkState::Up);
    assert_eq!(b.autopilot_system(), Some(autopilot::SYSTEM_ID));
    assert_eq!(b.rejected_inputs(), 0);
}

#[test]
fn a_tick_without_a_new_attitude_publishes_nothing() {
    let (mut b, mut ap) = loopback();
    let bytes = ap.telemetry(0, Some(&nav(0, 0)), Some(&air(0, 0)));
    b.receive(0, &bytes, true);
    assert!(b.sample(0).nav.is_some());
    // Tick 1: the navigation message was dropped; only air data and the marker came.
    let bytes = ap.telemetry(20 * MS, None, Some(&air(20 * MS, 1)));
    b.receive(1, &bytes, true);
    assert!(b.has_reached(20 * MS));
    assert_eq!(b.sample(1), Default::default());
}

#[test]
fn missing_messages_degrade_as_documented() {
    let s = Scenario::default();
    let mut b = MavlinkBridge::new(&s, BridgeConfig::default());
    let h = MavHeader {
        system_id: 1,
        component_id: 1,
        sequence: 0,
    };
    let mut bytes = encode(
        h,
        &MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            mavtype: MavType::MAV_TYPE_FIXED_WING,
            autopilot: MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
            ..Default::default()
        }),
    );
    // LOCAL_POSITION_NED, VFR_HUD and ATTITUDE only: no AOA, no IMU, no battery.
    let local = |t: u32| {
        MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
            time_boot_ms: t,
            x: -150.0,
            z: -300.0,
            vx: 12.0,
            ..Default::default()
        })
    };
    bytes.extend(encode(h, &local(autopilot::BOOT_OFFSET_MS)));
    let hud = |va: f32, thr: u16| {
        MavMessage::VFR_HUD(VFR_HUD_DATA {
            airspeed: va,
            throttle: thr,
            ..Default::default()
        })
    };
    let att = |t: u32, roll: f32| {
        MavMessage::ATTITUDE(ATTITUDE_DATA {
            time_boot_ms: t,
            roll,
            pitch: 0.05,
            ..Default::default()
        })
    };
    bytes.extend(encode(h, &hud(12.0, 20)));
    bytes.extend(encode(h, &att(autopilot::BOOT_OFFSET_MS, 0.0)));
    b.receive(0, &bytes, true);
    let t0 = b.take_live_tick().unwrap();
    assert_eq!(t0.tick, 0);
    // No IMU and only one airspeed: no dVa/dt yet, so no air data.
    assert!(t0.output.nav.is_some() && t0.output.air.is_none());
    let mut bytes = encode(h, &local(autopilot::BOOT_OFFSET_MS + 20));
    bytes.extend(encode(h, &hud(12.5, 20)));
    bytes.extend(encode(h, &att(autopilot::BOOT_OFFSET_MS + 20, 0.0)));
    b.receive(1, &bytes, true);
    let t1 = b.take_live_tick().unwrap();
    let air = t1.output.air.expect("air data from the fallbacks");
    let d = b.degradation();
    assert_ne!(d & degradation::ALPHA_FROM_LIFT_MODEL, 0);
    assert_ne!(d & degradation::ACCEL_FROM_AIRSPEED, 0);
    assert_ne!(d & degradation::POWER_FROM_THROTTLE, 0);
    assert_eq!(degradation::describe(d).len(), 3);
    // Power: 20 % of the 250 W motor.
    assert!((air.power_w - 50.0).abs() < 1e-9);
    // α from the lift model: level flight at 12.5 m/s, CL = m g / (q S).
    let af = airframe(&s);
    let cl = af.lift_coefficient(12.5, af.weight_n());
    assert!((0.05..0.2).contains(&air.alpha_rad), "{}", air.alpha_rad);
    assert!(cl > 0.4 && cl < 0.6);
    // The synthetic specific force gives back dVa/dt = 0.5 m/s / 0.02 s = 25 m/s²
    // through the energy estimator's own formula (level: no turn term).
    let ax = air.body_x_accel_mps2 - G_MPS2 * 0.05f64.sin();
    assert!((ax / air.alpha_rad.cos() - 25.0).abs() < 1e-3, "{ax}");
}

#[test]
fn foreign_systems_and_bad_values_are_ignored_and_counted() {
    let (mut b, mut ap) = loopback();
    b.receive(
        0,
        &ap.telemetry(0, Some(&nav(0, 0)), Some(&air(0, 0))),
        true,
    );
    let _ = b.sample(0);
    let other = MavHeader {
        system_id: 42,
        component_id: 1,
        sequence: 0,
    };
    let mine = MavHeader {
        system_id: 1,
        component_id: 1,
        sequence: 0,
    };
    let att = |roll: f32| {
        MavMessage::ATTITUDE(ATTITUDE_DATA {
            time_boot_ms: autopilot::BOOT_OFFSET_MS + 20,
            roll,
            ..Default::default()
        })
    };
    let mut bytes = encode(other, &att(0.1));
    bytes.extend(encode(mine, &att(f32::NAN)));
    bytes.extend([0xFD, 3, 0, 0]); // a torn frame at the end of the datagram
    b.receive(1, &bytes, true);
    let s = b.stats();
    assert_eq!(s.foreign_frames, 1);
    assert_eq!(s.rejected_values, 1);
    assert!(s.frames.garbage_bytes >= 4);
    assert_eq!(b.rejected_inputs(), 2);
    // Neither became a tick's attitude.
    assert_eq!(b.sample(1), Default::default());
}

fn commanding() -> (MavlinkBridge, SimAutopilot) {
    let s = Scenario::default();
    let cfg = BridgeConfig {
        live_clock: false,
        command: true,
        ..Default::default()
    };
    let mut b = MavlinkBridge::new(&s, cfg);
    let mut ap = SimAutopilot::new(&Scenario::default().aircraft);
    b.receive(
        0,
        &ap.telemetry(0, Some(&nav(0, 0)), Some(&air(0, 0))),
        true,
    );
    let _ = b.sample(0);
    (b, ap)
}

fn centring(target: [f64; 2], radius: f64, va: f64) -> GuidanceCommand {
    GuidanceCommand {
        mode: guidance_code::CENTRING,
        bank_cmd_rad: 0.4,
        airspeed_cmd_mps: va,
        target_ne_m: target,
        orbit_radius_m: radius,
        ..Default::default()
    }
}

#[test]
fn commands_decode_to_guided_repositions_with_their_fields_and_are_rate_limited() {
    let (mut b, mut ap) = commanding();
    let _ = b.take_outbox();
    assert_eq!(b.command(S, &centring([40.0, -25.0], 55.0, 13.0)), 2);
    for f in b.take_outbox() {
        ap.receive(&f);
    }
    let log = ap.log();
    assert_eq!(
        (log.repositions, log.speed_changes, log.invalid_commands),
        (1, 1, 0)
    );
    let t = ap.target().unwrap();
    // The simulated autopilot's home is the local origin: the target comes back to
    // within the 1e-7° (≈ 1 cm) resolution.
    assert!(
        (t.north_m - 40.0).abs() < 0.02 && (t.east_m + 25.0).abs() < 0.02,
        "{t:?}"
    );
    assert!((t.radius_m - 55.0).abs() < 1e-6);
    assert_eq!(t.airspeed_mps, Some(13.0));
    // The autopilot's next heartbeat reports GUIDED (until then a reposition is
    // repeated at the interval whatever the deadband).
    b.receive(
        S,
        &ap.telemetry(S, Some(&nav(S, 50)), Some(&air(S, 50))),
        true,
    );
    // Within the interval: nothing; after it, a moved target is sent again.
    assert_eq!(
        b.command(S + 500 * MS, &centring([80.0, -25.0], 55.0, 13.0)),
        0
    );
    assert_eq!(
        b.command(2 * S + MS, &centring([80.0, -25.0], 55.0, 13.0)),
        1
    );
    // A target within the deadband is not resent.
    assert_eq!(b.command(4 * S, &centring([81.0, -25.0], 55.0, 13.0)), 0);
    let s = b.stats();
    assert_eq!(s.commands_sent, 3);
    assert!(s.commands_rate_limited >= 2);
}

#[test]
fn no_command_with_nan_or_out_of_range_fields_is_sent() {
    let (mut b, _) = commanding();
    let _ = b.take_outbox();
    assert_eq!(b.command(S, &centring([f64::NAN, 0.0], 55.0, 12.0)), 1); // speed only
    let frames = b.take_outbox();
    assert_eq!(frames.len(), 1);
    assert_eq!(
        b.command(3 * S, &centring([0.0, 0.0], 1.0e5, f64::INFINITY)),
        0
    );
    assert_eq!(b.command(5 * S, &centring([1e9, 0.0], 55.0, 500.0)), 0);
    assert!(b.take_outbox().is_empty());
    assert_eq!(b.stats().commands_refused, 5);
    // Whatever was sent decodes with finite fields only.
    let mut p = FrameParser::new();
    p.push(&frames[0], |f| match f.message {
        MavMessage::COMMAND_LONG(c) => {
            assert_eq!(c.command, MavCmd::MAV_CMD_DO_CHANGE_SPEED);
            assert!(c.param2 == 12.0 && [c.param1, c.param3].iter().all(|v| v.is_finite()));
        }
        m => panic!("{m:?}"),
    });
}

#[test]
fn without_the_operator_flag_only_estimates_go_out() {
    let (mut b, mut ap) = loopback();
    b.receive(
        0,
        &ap.telemetry(0, Some(&nav(0, 0)), Some(&air(0, 0))),
        true,
    );
    assert_eq!(b.command(S, &centring([0.0, 0.0], 50.0, 12.0)), 0);
    assert_eq!(b.stats().commands_withheld, 1);
    let mut e = ThermalEstimate::default();
    e.state_mean[0] = 12.5;
    e.wc_mps = 2.1;
    e.r2_m = f64::NAN; // not sent
    e.trust = 0.9;
    e.locked = true;
    b.publish_estimate(&e);
    for f in b.take_outbox() {
        ap.receive(&f);
    }
    assert_eq!(ap.log().named_values, 5);
    assert_eq!(b.stats().estimates_sent, 5);
    assert_eq!(b.stats().rejected_values, 1);
}

#[test]
fn link_loss_stops_commanding_until_heartbeats_return() {
    let (mut b, mut ap) = commanding();
    b.poll(S);
    assert_eq!(b.link(), LinkState::Up);
    b.poll(3 * S + 1); // the last heartbeat came at 0
    assert_eq!(b.link(), LinkState::Lost);
    assert_eq!(b.stats().link_losses, 1);
    assert_eq!(b.command(4 * S, &centring([0.0, 0.0], 50.0, 12.0)), 0);
    // A heartbeat a second of telemetry later (the autopilot sends one per second).
    let bytes = ap.telemetry(S, Some(&nav(S, 50)), Some(&air(S, 50)));
    b.receive(5 * S, &bytes, true);
    assert_eq!(b.link(), LinkState::Up);
    assert_eq!(b.command(5 * S, &centring([0.0, 0.0], 50.0, 12.0)), 2);
}

#[test]
fn live_ticks_follow_the_attitude_clock_and_name_the_gaps() {
    let s = Scenario::default();
    let mut b = MavlinkBridge::new(&s, BridgeConfig::default());
    let mut ap = SimAutopilot::new(&Scenario::default().aircraft);
    for (k, t_ms) in [(0u64, 0u64), (1, 20), (3, 60), (4, 79)] {
        let t = t_ms * MS;
        b.receive(
            t,
            &ap.telemetry(t, Some(&nav(t, k)), Some(&air(t, k))),
            true,
        );
    }
    let ticks: Vec<_> = std::iter::from_fn(|| b.take_live_tick()).collect();
    let idx: Vec<u64> = ticks.iter().map(|t| t.tick).collect();
    assert_eq!(idx, vec![0, 1, 2, 3, 4]);
    assert!(ticks[2].output.nav.is_none() && ticks[2].output.air.is_none());
    assert_eq!(ticks[3].sim_time_ns, 60 * MS);
    // The 79 ms attitude closes tick 4 (80 ms); its data keep their own time.
    assert_eq!(ticks[4].output.nav.unwrap().header.sim_time_ns, 79 * MS);
    assert!(
        ticks
            .iter()
            .all(|t| t.output.nav.is_none_or(|n| n.header.tick == t.tick))
    );
}

#[test]
fn the_stream_requests_and_heartbeat_go_out_until_telemetry_flows() {
    let s = Scenario::default();
    let mut b = MavlinkBridge::new(&s, BridgeConfig::default());
    let h = MavHeader {
        system_id: 7,
        component_id: 1,
        sequence: 0,
    };
    let hb = encode(
        h,
        &MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            mavtype: MavType::MAV_TYPE_FIXED_WING,
            autopilot: MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
            ..Default::default()
        }),
    );
    b.receive(0, &hb, true);
    b.poll(0);
    let mut ap = SimAutopilot::new(&Scenario::default().aircraft);
    for f in b.take_outbox() {
        ap.receive(&f);
    }
    let log = ap.log();
    assert_eq!(log.heartbeats, 1);
    assert_eq!(log.stream_requests, crate::bridge::STREAMS.len() as u64);
    assert_eq!(b.autopilot_system(), Some(7));
    // Half a second later: nothing due.
    b.poll(500 * MS);
    assert!(b.take_outbox().is_empty());
}

#[test]
fn the_flight_path_angle_inverts_the_pitch_of_coordinated_flight() {
    for (gamma, alpha, phi) in [
        (0.0f64, 0.08f64, 0.0f64),
        (-0.06, 0.1, 0.7),
        (0.1, 0.05, -0.4),
    ] {
        let theta = (alpha.cos() * gamma.sin() + alpha.sin() * gamma.cos() * phi.cos()).asin();
        let back = crate::bridge::flight_path_angle(theta, alpha, phi);
        assert!((back - gamma).abs() < 1e-12, "{gamma} {back}");
    }
    // Wings level it is θ − α.
    assert!((crate::bridge::flight_path_angle(0.05, 0.09, 0.0) + 0.04).abs() < 1e-12);
}

/// A reposition as the companion sends it (COMMAND_INT, relative altitude) to local
/// `ne` of the simulated autopilot's home, `param2` its flags, `param3` the radius,
/// `param4` the direction.
fn reposition(ne: [f64; 2], param2: f32, param3: f32, param4: f32) -> Vec<u8> {
    use mavlink::dialects::ardupilotmega::{COMMAND_INT_DATA, MavFrame};
    let (x, y) = autopilot::HOME.offset(ne[0], ne[1]).to_e7().unwrap();
    encode(
        MavHeader {
            system_id: 1,
            component_id: crate::bridge::COMPANION_COMPONENT_ID,
            sequence: 0,
        },
        &MavMessage::COMMAND_INT(COMMAND_INT_DATA {
            param1: -1.0,
            param2,
            param3,
            param4,
            x,
            y,
            z: 300.0,
            command: MavCmd::MAV_CMD_DO_REPOSITION,
            target_system: 1,
            target_component: 1,
            frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
            current: 0,
            autocontinue: 0,
        }),
    )
}

/// Flies the autopilot's demands on a point mass at 12 m/s (bank to turn rate
/// `g tan φ / V`, the bank lagging with 0.5 s) for `seconds` from `pos`, heading
/// north; returns the track (position, heading) at 50 Hz.
fn fly_kinematic(ap: &mut SimAutopilot, pos: [f64; 2], seconds: f64) -> Vec<([f64; 2], f64)> {
    let dt = 0.02;
    let (mut p, mut psi, mut phi) = (pos, 0.0f64, 0.0f64);
    let mut track = Vec::new();
    for k in 0..(seconds / dt) as u64 {
        let va = 12.0;
        let n = NavState {
            header: Header {
                sim_time_ns: k * 20 * MS,
                tick: k,
                seq: k,
            },
            position_ned_m: [p[0], p[1], -300.0],
            velocity_ned_mps: [va * psi.cos(), va * psi.sin(), 0.0],
            euler_rad: [phi, 0.03, psi],
            body_rates_radps: [0.0; 3],
        };
        let d = ap.fly(&n).expect("GUIDED");
        assert!(d.bank_rad.abs() <= 45f64.to_radians() + 1e-12);
        assert_eq!(d.airspeed_mps, 12.0);
        phi += (d.bank_rad - phi) * (1.0 - (-dt / 0.5f64).exp());
        psi += G_MPS2 * phi.tan() / va * dt;
        p = [p[0] + va * psi.cos() * dt, p[1] + va * psi.sin() * dt];
        track.push((p, psi));
    }
    track
}

#[test]
fn the_simulated_autopilot_enters_guided_and_takes_radius_and_direction_as_arduplane() {
    let s = Scenario::default();
    let mut ap = SimAutopilot::new(&s.aircraft);
    let n = nav(0, 0);
    // AUTO: it flies its own plan (the bench's guidance).
    assert!(!ap.guided() && ap.fly(&n).is_none());
    // Without the change-mode flag outside GUIDED: refused (MAV_RESULT_FAILED).
    ap.receive(&reposition([100.0, 50.0], 0.0, 80.0, 0.0));
    assert!(!ap.guided());
    assert_eq!(ap.log().refused_not_guided, 1);
    // With it: GUIDED, about the point, the radius param3, clockwise (param4 0).
    ap.receive(&reposition([100.0, 50.0], 1.0, 80.0, 0.0));
    let t = ap.target().unwrap();
    assert!(ap.guided());
    assert!((t.north_m - 100.0).abs() < 0.02 && (t.east_m - 50.0).abs() < 0.02);
    assert_eq!((t.loiter_radius_m(), t.counter_clockwise), (80.0, false));
    // Once GUIDED the flag is not needed; radius 0 keeps the last radius; param4 ≠ 0
    // is counter-clockwise.
    ap.receive(&reposition([-40.0, 10.0], 0.0, 0.0, 1.0));
    let t = ap.target().unwrap();
    assert_eq!((t.loiter_radius_m(), t.counter_clockwise), (80.0, true));
    assert!((t.north_m + 40.0).abs() < 0.02);
    // A fresh autopilot entering GUIDED with radius 0 flies WP_LOITER_RAD.
    let mut fresh = SimAutopilot::new(&s.aircraft);
    fresh.receive(&reposition([0.0, 0.0], 1.0, 0.0, 0.0));
    assert_eq!(
        fresh.target().unwrap().loiter_radius_m(),
        crate::l1::WP_LOITER_RAD_M
    );
    assert!(fresh.fly(&n).is_some());
    let l = ap.log();
    assert_eq!((l.repositions, l.invalid_commands), (2, 0));
    // The heartbeat says GUIDED (ArduPlane's custom mode 15).
    let mut p = FrameParser::new();
    let mut mode = None;
    p.push_datagram(&ap.telemetry(0, None, None), |f| {
        if let MavMessage::HEARTBEAT(h) = f.message {
            mode = Some(h.custom_mode);
        }
    });
    assert_eq!(mode, Some(autopilot::plane_mode::GUIDED));
}

#[test]
fn the_l1_loiter_settles_on_the_commanded_circle_in_the_commanded_direction() {
    let s = Scenario::default();
    for (radius, param4, dir) in [(60.0f32, 0.0f32, 1.0f64), (45.0, 1.0, -1.0)] {
        let mut ap = SimAutopilot::new(&s.aircraft);
        let centre = [200.0, -120.0];
        ap.receive(&reposition(centre, 1.0, radius, param4));
        // From 400 m away, heading north.
        let track = fly_kinematic(&mut ap, [-150.0, 0.0], 240.0);
        let last_minute = &track[track.len() - 3000..];
        let mut worst: f64 = 0.0;
        let mut turned = 0.0;
        for w in last_minute.windows(2) {
            let (p, _) = w[1];
            let r = (p[0] - centre[0]).hypot(p[1] - centre[1]);
            worst = worst.max((r - f64::from(radius)).abs());
            let a0 = (w[0].0[1] - centre[1]).atan2(w[0].0[0] - centre[0]);
            let a1 = (p[1] - centre[1]).atan2(p[0] - centre[0]);
            let mut da = a1 - a0;
            if da > std::f64::consts::PI {
                da -= std::f64::consts::TAU;
            } else if da < -std::f64::consts::PI {
                da += std::f64::consts::TAU;
            }
            turned += da;
        }
        assert!(worst < 3.0, "radius {radius}: off the circle by {worst} m");
        // Clockwise seen from above in north/east axes is increasing bearing; a minute
        // on the circle at 12 m/s turns 720 m / R rad.
        let expected = 60.0 * 12.0 / f64::from(radius);
        assert!(
            (turned * dir - expected).abs() < 0.05 * expected,
            "radius {radius}: turned {turned} rad, expected {expected}"
        );
    }
}

#[test]
fn a_pass_is_aimed_beyond_the_waypoint_so_the_loiter_flies_through_it() {
    let s = Scenario::default();
    let pos = [-150.0, 0.0];
    let wp = [-60.0, 70.0];
    let p = crate::bridge::pass_point(pos, wp);
    let along = [(wp[0] - pos[0]), (wp[1] - pos[1])];
    let beyond = [(p[0] - wp[0]), (p[1] - wp[1])];
    assert!((beyond[0].hypot(beyond[1]) - crate::bridge::PASS_LEAD_M).abs() < 1e-9);
    assert!(
        (along[0] * beyond[1] - along[1] * beyond[0]).abs() < 1e-6,
        "on the line"
    );
    assert_eq!(crate::bridge::pass_point(wp, wp), wp);
    // Flown by the L1 loiter from the aircraft, the pass comes within a few metres of
    // the waypoint (the guidance's waypoint radius is 10 m).
    let mut ap = SimAutopilot::new(&s.aircraft);
    ap.receive(&reposition(p, 1.0, 0.0, 0.0));
    let track = fly_kinematic(&mut ap, pos, 25.0);
    let closest = track
        .iter()
        .map(|(q, _)| (q[0] - wp[0]).hypot(q[1] - wp[1]))
        .fold(f64::INFINITY, f64::min);
    assert!(closest < 10.0, "closest {closest} m");
}

#[test]
fn the_loopback_tick_marker_reaches_the_simulated_autopilot_after_the_commands() {
    let (mut b, mut ap) = commanding();
    let _ = b.take_outbox();
    b.command(S, &centring([40.0, -25.0], 55.0, 13.0));
    b.tick_marker(S);
    let frames = b.take_outbox();
    for f in &frames[..frames.len() - 1] {
        ap.receive(f);
    }
    assert_eq!(ap.companion_time_ms(), None);
    assert!(ap.guided());
    ap.receive(frames.last().unwrap());
    assert_eq!(ap.companion_time_ms(), Some(autopilot::boot_ms(S)));
}

#[test]
fn telemetry_before_the_bench_is_up_leaves_no_gap_in_the_sequences() {
    // An autopilot that streams from the start (ArduPilot's default SRn rates): the
    // ticks sampled before the bench can take them are dropped with the clock, and
    // the first published messages are number 0 (else the recorder counts them lost).
    let s = Scenario::default();
    let mut b = MavlinkBridge::new(&s, BridgeConfig::default());
    let mut ap = SimAutopilot::new(&s.aircraft);
    for k in 0..30u64 {
        let t = k * 20 * MS;
        b.receive(
            t,
            &ap.telemetry(t, Some(&nav(t, k)), Some(&air(t, k))),
            true,
        );
    }
    assert!(b.take_live_tick().is_some());
    b.restart_clock();
    assert!(b.take_live_tick().is_none());
    let t = 30 * 20 * MS;
    b.receive(
        t,
        &ap.telemetry(t, Some(&nav(t, 30)), Some(&air(t, 30))),
        true,
    );
    let first = b.take_live_tick().unwrap();
    assert_eq!(first.tick, 0);
    assert_eq!(first.output.nav.unwrap().header.seq, 0);
    assert_eq!(first.output.air.unwrap().header.seq, 0);
}
