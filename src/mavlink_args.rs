//! The MAVLink flags shared by `updraft run` and `updraft component` (companion-computer
//! mode, see `updraft_mavlink_bridge`).

use clap::Args;
use updraft_mavlink_bridge::Address;
use updraft_runtime::shell::MavlinkOptions;

fn parse_address(s: &str) -> Result<Address, String> {
    s.parse()
}

fn parse_efficiency(s: &str) -> Result<f64, String> {
    let v: f64 = s.parse().map_err(|_| format!("{s:?} is not a number"))?;
    if v.is_finite() && v > 0.0 && v <= 1.0 {
        Ok(v)
    } else {
        Err(format!("must be in (0, 1], got {v}"))
    }
}

#[derive(Args, Debug, Clone, Default)]
pub struct MavlinkArgs {
    /// Companion-computer mode: the autopilot's MAVLink 2 link (ardupilotmega dialect):
    /// udpin:0.0.0.0:14550, udpout:HOST:PORT, tcpout:HOST:PORT (ArduPilot SITL:
    /// tcpout:127.0.0.1:5760), tcpin:ADDR:PORT or serial:/dev/ttyUSB0:57600. The
    /// mavlink-bridge then takes the place of sim-plant and sensor-bridge and the
    /// telemetry is the clock. (`updraft component sim-plant`: where its simulated
    /// autopilot sends, udpout:HOST:PORT.)
    #[arg(long, value_name = "ADDRESS", value_parser = parse_address)]
    pub mavlink: Option<Address>,
    /// Send the guidance to the autopilot as GUIDED-mode commands (DO_REPOSITION to the
    /// orbit centre with its radius, clockwise, or 200 m beyond a pass's waypoint;
    /// DO_CHANGE_SPEED), rate-limited to one of each per second; without this flag
    /// only estimates are sent (NAMED_VALUE_FLOAT). In the loopback the simulated
    /// autopilot flies them.
    #[arg(long)]
    pub mavlink_command: bool,
    /// The autopilot's MAVLink system id [default: the first autopilot heard].
    #[arg(long, value_name = "ID")]
    pub mavlink_system: Option<u8>,
    /// Propulsion power per battery power V·I, for the Ėa's power term (a real electric
    /// aircraft is nearer 0.5) [default: 1].
    #[arg(long, value_name = "FRACTION", value_parser = parse_efficiency)]
    pub mavlink_efficiency: Option<f64>,
}

impl MavlinkArgs {
    /// The options a process is started with.
    pub fn options(&self, loopback: bool) -> MavlinkOptions {
        MavlinkOptions {
            address: self.mavlink.as_ref().map(|a| a.to_string()),
            command: self.mavlink_command,
            loopback,
            system: self.mavlink_system,
            propulsive_efficiency: self.mavlink_efficiency,
        }
    }

    /// The flags that give a child process these options (all but the address).
    pub fn child_flags(&self) -> Vec<String> {
        let mut v = Vec::new();
        if self.mavlink_command {
            v.push("--mavlink-command".into());
        }
        if let Some(s) = self.mavlink_system {
            v.extend(["--mavlink-system".into(), s.to_string()]);
        }
        if let Some(e) = self.mavlink_efficiency {
            v.extend(["--mavlink-efficiency".into(), e.to_string()]);
        }
        v
    }
}
