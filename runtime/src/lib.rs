//! The process shell shared by every component of the bench: iceoryx2 ports on a bus,
//! the lockstep and realtime clocks, event-driven waiting, signals and health.
//!
//! A component process is its core (a plain struct from its component crate) inside
//! this shell:
//! - [`bus`]: the iceoryx2 node (`updraft/<bus>/<component>`, dead nodes of crashed
//!   runs cleaned up at start) and typed ports of `updraft-interfaces` payloads;
//! - [`lockstep`]: the rules that make a multi-process run a deterministic function of
//!   its scenario and seed (the plant's latency barrier, the upstream ack gate);
//! - [`event_loop`]: the one blocking wait (WaitSet on the process's wake-up event
//!   service), ended in order by SIGINT/SIGTERM or a shutdown request;
//! - [`health`]: the once-per-sim-second [`updraft_interfaces::Health`] message;
//! - [`component`]: the process names and the data graph between them;
//! - [`realtime`]: `SCHED_FIFO` and locked memory for the realtime clock.
//!
//! - [`shell`]: the generic loop of a component process around its core ([`shell::Stage`]).
//!
//! Each component's adapter (its ports and its core's inputs) lives in the `updraft`
//! binary (`src/process/<component>.rs`), the one crate that depends on every core.

pub mod bus;
pub mod component;
pub mod event_loop;
pub mod health;
pub mod lockstep;
pub mod realtime;
pub mod shell;
pub mod tick_timer;

pub use bus::{
    AckIn, AckOut, Bus, CloudIn, CloudOut, In, LAUNCHER, Out, Wake, Waker, qos, wake_id,
    wall_time_ns,
};
pub use component::ComponentId;
pub use event_loop::{EventLoop, Exit, Flow, Signal, Wakeup};
pub use lockstep::{AckGate, Barrier, GateState};

use std::fmt;

/// The two clocks of DESIGN.md.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum ClockMode {
    /// Time advances when every component has handled the tick (deterministic).
    #[default]
    Lockstep,
    /// The plant paces ticks to the wall clock; late or missing inputs are counted.
    Realtime,
}

impl ClockMode {
    pub fn name(self) -> &'static str {
        match self {
            Self::Lockstep => "lockstep",
            Self::Realtime => "realtime",
        }
    }
}

impl fmt::Display for ClockMode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for ClockMode {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "lockstep" => Ok(Self::Lockstep),
            "realtime" => Ok(Self::Realtime),
            _ => Err(format!(
                "unknown clock {s:?}: expected lockstep or realtime"
            )),
        }
    }
}

/// Component names as command-line values (`updraft component <name>`): the values
/// are [`ComponentId::PROCESSES`] by [`ComponentId::name`], so the list is never copied.
#[cfg(feature = "clap")]
impl clap::ValueEnum for ComponentId {
    fn value_variants<'a>() -> &'a [Self] {
        &Self::PROCESSES
    }

    fn to_possible_value(&self) -> Option<clap::builder::PossibleValue> {
        Some(clap::builder::PossibleValue::new(self.name()))
    }
}

/// Errors of the shell.
#[derive(Debug)]
pub enum RuntimeError {
    /// iceoryx2 refused something (the message names the service or port).
    Ipc(String),
    /// Bad configuration (bus name, arguments).
    Config(String),
    /// The protocol was broken: a message an ack announced is missing, etc.
    Protocol(String),
    /// The component's own work failed (e.g. the recorder's file).
    Component(String),
}

impl fmt::Display for RuntimeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Ipc(m) => write!(f, "iceoryx2: {m}"),
            Self::Config(m) => write!(f, "{m}"),
            Self::Protocol(m) => write!(f, "lockstep protocol: {m}"),
            Self::Component(m) => write!(f, "{m}"),
        }
    }
}

impl std::error::Error for RuntimeError {}
