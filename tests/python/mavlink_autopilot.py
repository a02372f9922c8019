#!/usr/bin/env python3
"""Plays an ArduPlane autopilot with pymavlink for tests/mavlink_python.rs.

Reads a recorded flight (an `updraft run` MCAP: sensors/nav, sensors/air and
plant/truth), sends its telemetry to the companion at the recorded rate as ArduPlane
would (ATTITUDE, LOCAL_POSITION_NED, GLOBAL_POSITION_INT, VFR_HUD, HIGHRES_IMU,
AOA_SSA, SYS_STATUS, HEARTBEAT once a second), plus a few bad packets (corrupt
checksums, another system's frames), withholds its heartbeat for a while (a link
loss), and decodes everything that comes back. Prints one JSON report on stdout.

usage: mavlink_autopilot.py FLIGHT.mcap PORT [--gap START END]
"""

import json
import math
import os
import sys
import time

os.environ["MAVLINK20"] = "1"
from mcap.reader import make_reader  # noqa: E402
from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

HOME_LAT, HOME_LON = -35.363261, 149.165230
R = 6378137.0
BOOT_MS = 60000
SYSTEM = 1


def ne_to_latlon(n, e):
    lat = HOME_LAT + math.degrees(n / R)
    lon = HOME_LON + math.degrees(e / (R * math.cos(math.radians(HOME_LAT))))
    return lat, lon


def latlon_to_ne(lat, lon):
    return (
        math.radians(lat - HOME_LAT) * R,
        math.radians(lon - HOME_LON) * R * math.cos(math.radians(HOME_LAT)),
    )


def read_flight(path):
    nav, air, truth = {}, {}, {}
    with open(path, "rb") as f:
        for _, ch, msg in make_reader(f).iter_messages(
            topics=["sensors/nav", "sensors/air", "plant/truth"]
        ):
            d = json.loads(msg.data)
            k = d["header"]["tick"]
            {"sensors/nav": nav, "sensors/air": air, "plant/truth": truth}[ch.topic][k] = d
    return nav, air, truth


def main():
    path, port = sys.argv[1], int(sys.argv[2])
    gap = (float(sys.argv[4]), float(sys.argv[5])) if "--gap" in sys.argv else None
    nav, air, truth = read_flight(path)
    ticks = sorted(nav)
    conn = mavutil.mavlink_connection(
        f"udpout:127.0.0.1:{port}", source_system=SYSTEM, source_component=1, dialect="ardupilotmega"
    )
    mav = conn.mav
    foreign = mavlink.MAVLink(None, srcSystem=42, srcComponent=1)
    foreign.robust_parsing = True
    report = {
        "sent_ticks": 0,
        "companion_heartbeats": 0,
        "named": {},
        "estimates": [],
        "repositions": [],
        "speed_changes": [],
        "stream_requests": 0,
        "other_commands": 0,
        "bad_packets_sent": 0,
        "foreign_frames_sent": 0,
        "decode_errors": 0,
    }

    def heartbeat():
        mav.heartbeat_send(
            mavlink.MAV_TYPE_FIXED_WING,
            mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
            mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_SAFETY_ARMED,
            15 if report["repositions"] else 10,
            mavlink.MAV_STATE_ACTIVE,
        )

    t_start = None

    def poll():
        while True:
            m = conn.recv_match(blocking=False)
            if m is None:
                return
            kind = m.get_type()
            now = time.monotonic() - (t_start or time.monotonic())
            if kind == "BAD_DATA":
                report["decode_errors"] += 1
            elif kind == "HEARTBEAT":
                report["companion_heartbeats"] += 1
            elif kind == "NAMED_VALUE_FLOAT":
                name = m.name.rstrip("\x00") if isinstance(m.name, str) else m.name
                report["named"][name] = report["named"].get(name, 0) + 1
                report["estimates"].append([m.time_boot_ms, name, m.value])
            elif kind == "COMMAND_INT" and m.command == mavlink.MAV_CMD_DO_REPOSITION:
                report["repositions"].append(
                    {
                        "t": now,
                        "target_system": m.target_system,
                        "frame": m.frame,
                        "params": [m.param1, m.param2, m.param3, m.param4],
                        "lat": m.x * 1e-7,
                        "lon": m.y * 1e-7,
                        "alt": m.z,
                        "ne": latlon_to_ne(m.x * 1e-7, m.y * 1e-7),
                    }
                )
            elif kind == "COMMAND_LONG" and m.command == mavlink.MAV_CMD_DO_CHANGE_SPEED:
                report["speed_changes"].append(
                    {"t": now, "target_system": m.target_system, "params": [m.param1, m.param2, m.param3]}
                )
            elif kind == "COMMAND_LONG" and m.command == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
                report["stream_requests"] += 1
            elif kind in ("COMMAND_LONG", "COMMAND_INT"):
                report["other_commands"] += 1

    # Wait for the companion: heartbeats until it answers with its own.
    deadline = time.monotonic() + 20
    while report["companion_heartbeats"] == 0 and time.monotonic() < deadline:
        try:
            heartbeat()
        except OSError:
            pass
        time.sleep(0.2)
        poll()
    if report["companion_heartbeats"] == 0:
        print(json.dumps({"error": "no heartbeat from the companion"}))
        return 1

    dt = 1.0 / 50.0
    t_start = time.monotonic()
    last_hb = -10.0
    for i, k in enumerate(ticks):
        n, a = nav[k], air.get(k)
        t_s = n["header"]["sim_time_ns"] * 1e-9
        due = t_start + t_s
        while time.monotonic() < due:
            poll()
            time.sleep(min(0.002, max(0.0, due - time.monotonic())))
        in_gap = gap is not None and gap[0] <= t_s < gap[1]
        if t_s - last_hb >= 1.0 and not in_gap:
            heartbeat()
            last_hb = t_s
        ms = BOOT_MS + int(round(t_s * 1000))
        pn, pe, pd = n["position_ned_m"]
        vn, ve, vd = n["velocity_ned_mps"]
        roll, pitch, yaw = n["euler_rad"]
        p, q, r = n["body_rates_radps"]
        if a is not None:
            mav.highres_imu_send(ms * 1000, a["body_x_accel_mps2"], 0, -9.8, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1)
            mav.aoa_ssa_send(ms * 1000, math.degrees(a["alpha_rad"]), 0.0)
            sensors = (
                mavlink.MAV_SYS_STATUS_SENSOR_DIFFERENTIAL_PRESSURE
                | mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL
                | mavlink.MAV_SYS_STATUS_SENSOR_GPS
            )
            mav.sys_status_send(
                sensors, sensors, sensors, 0, 12600, int(round(a["power_w"] / 12.6 * 100)), -1, 0, 0, 0, 0, 0, 0
            )
        mav.local_position_ned_send(ms, pn, pe, pd, vn, ve, vd)
        lat, lon = ne_to_latlon(pn, pe)
        mav.global_position_int_send(
            ms, int(lat * 1e7), int(lon * 1e7), int(-pd * 1000), int(-pd * 1000),
            int(vn * 100), int(ve * 100), int(vd * 100), int(math.degrees(yaw) % 360 * 100),
        )
        if a is not None:
            mav.vfr_hud_send(a["airspeed_mps"], math.hypot(vn, ve), int(math.degrees(yaw) % 360), 0, -pd, -vd)
        mav.attitude_send(ms, roll, pitch, yaw, p, q, r)
        report["sent_ticks"] += 1
        if i % 250 == 100:
            # Bad input: a corrupt checksum, and a frame from another system.
            raw = bytearray(mav.attitude_encode(ms, roll, pitch, yaw, p, q, r).pack(mav))
            raw[-1] ^= 0x5A
            conn.write(bytes(raw))
            report["bad_packets_sent"] += 1
            conn.write(foreign.attitude_encode(ms, 1.0, 0.0, 0.0, 0, 0, 0).pack(foreign))
            report["foreign_frames_sent"] += 1
    end = time.monotonic() + 1.5
    while time.monotonic() < end:
        heartbeat()
        poll()
        time.sleep(0.05)
    # Localization error of each estimate against the recorded truth at its time.
    centre = {}
    for k, t in truth.items():
        th = t["thermals"][t["nearest_thermal"]]
        centre[BOOT_MS + int(round(t["header"]["sim_time_ns"] * 1e-6))] = (th["x_m"], th["y_m"])
    by_time = {}
    for ms, name, v in report["estimates"]:
        by_time.setdefault(ms, {})[name] = v
    errors = []
    for ms in sorted(by_time):
        e = by_time[ms]
        if "THML_N" in e and "THML_E" in e and ms in centre:
            c = centre[ms]
            errors.append([(ms - BOOT_MS) * 1e-3, math.hypot(e["THML_N"] - c[0], e["THML_E"] - c[1])])
    report["loc_errors"] = errors
    del report["estimates"]
    print(json.dumps(report))
    return 0


if __name__ == "__main__":
    sys.exit(main())
