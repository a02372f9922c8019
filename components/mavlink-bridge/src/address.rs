//! The MAVLink connection strings of the `mavlink` crate (and MAVProxy), parsed up
//! front so a typo is an error naming it, not a failed socket later.

use std::fmt;
use std::net::{SocketAddr, ToSocketAddrs};
use std::str::FromStr;

/// Where the autopilot is.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Address {
    /// `udpin:ADDR:PORT`: listen here; the peer is whoever sends first (a GCS-style
    /// port: ArduPilot SITL and MAVProxy send to 14550).
    UdpIn(SocketAddr),
    /// `udpout:HOST:PORT`: send there from an ephemeral port; replies come back to it.
    UdpOut(SocketAddr),
    /// `tcpout:HOST:PORT`: connect (SITL listens on 5760).
    TcpOut(SocketAddr),
    /// `tcpin:ADDR:PORT`: accept one connection.
    TcpIn(SocketAddr),
    /// `serial:DEVICE:BAUD` (e.g. `serial:/dev/ttyUSB0:57600`).
    Serial { device: String, baud: u32 },
}

/// The baud rates a serial link may use.
pub const BAUD_RATES: [u32; 10] = [
    9600, 19200, 38400, 57600, 115200, 230400, 460800, 500000, 921600, 1500000,
];

fn socket(kind: &str, rest: &str) -> Result<SocketAddr, String> {
    rest.to_socket_addrs()
        .map_err(|e| format!("{kind}:{rest}: not a HOST:PORT address ({e})"))?
        .next()
        .ok_or_else(|| format!("{kind}:{rest}: the host has no address"))
}

impl FromStr for Address {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let (kind, rest) = s.split_once(':').ok_or_else(|| {
            format!(
                "MAVLink address {s:?}: expected udpin:ADDR:PORT, udpout:HOST:PORT, \
                 tcpout:HOST:PORT, tcpin:ADDR:PORT or serial:DEVICE:BAUD"
            )
        })?;
        match kind {
            "udpin" => socket(kind, rest).map(Self::UdpIn),
            "udpout" | "udp" => socket(kind, rest).map(Self::UdpOut),
            "tcpout" | "tcp" => socket(kind, rest).map(Self::TcpOut),
            "tcpin" => socket(kind, rest).map(Self::TcpIn),
            "serial" => {
                let (device, baud) = rest
                    .rsplit_once(':')
                    .ok_or_else(|| format!("{s}: expected serial:DEVICE:BAUD"))?;
                let baud: u32 = baud
                    .parse()
                    .map_err(|_| format!("{s}: baud rate {baud:?} is not a number"))?;
                if !BAUD_RATES.contains(&baud) {
                    return Err(format!(
                        "{s}: baud rate {baud} is not one of {BAUD_RATES:?}"
                    ));
                }
                if device.is_empty() {
                    return Err(format!("{s}: no device"));
                }
                Ok(Self::Serial {
                    device: device.to_string(),
                    baud,
                })
            }
            other => Err(format!(
                "MAVLink address {s:?}: unknown kind {other:?} (udpin, udpout, tcpout, tcpin, serial)"
            )),
        }
    }
}

impl fmt::Display for Address {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::UdpIn(a) => write!(f, "udpin:{a}"),
            Self::UdpOut(a) => write!(f, "udpout:{a}"),
            Self::TcpOut(a) => write!(f, "tcpout:{a}"),
            Self::TcpIn(a) => write!(f, "tcpin:{a}"),
            Self::Serial { device, baud } => write!(f, "serial:{device}:{baud}"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn connection_strings_parse_or_name_the_problem() {
        assert_eq!(
            "udpin:0.0.0.0:14550".parse::<Address>().unwrap(),
            Address::UdpIn("0.0.0.0:14550".parse().unwrap())
        );
        assert_eq!(
            "serial:/dev/ttyUSB0:57600".parse::<Address>().unwrap(),
            Address::Serial {
                device: "/dev/ttyUSB0".into(),
                baud: 57600
            }
        );
        let a: Address = "tcpout:127.0.0.1:5760".parse().unwrap();
        assert_eq!(a.to_string().parse::<Address>().unwrap(), a);
        assert!(
            "udpin:14550"
                .parse::<Address>()
                .unwrap_err()
                .contains("HOST:PORT")
        );
        assert!(
            "serial:/dev/ttyS0:1234"
                .parse::<Address>()
                .unwrap_err()
                .contains("1234")
        );
        assert!(
            "ws:x:1"
                .parse::<Address>()
                .unwrap_err()
                .contains("unknown kind")
        );
        assert!(
            "nonsense"
                .parse::<Address>()
                .unwrap_err()
                .contains("expected")
        );
    }
}
