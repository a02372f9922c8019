//! The one wait of a component process: block on its wake-up listener (an iceoryx2
//! WaitSet) until an upstream process notifies it, a deadline passes, or a signal
//! arrives. No busy polling and no sleep loops: between ticks a process uses no CPU.
//!
//! The loop also ends the process in order: SIGINT/SIGTERM (iceoryx2's WaitSet wakes
//! on them), a [`wake_id::SHUTDOWN`] event from `updraft run`, or the parent process
//! going away (checked at most once a second, on a WaitSet timeout) all return an
//! [`Exit`] so the shell can finish what is open (the recorder closes its file). A
//! signal's [`Exit::Signal`] says which one, for the conventional exit status
//! ([`Signal::exit_code`]: 130 for SIGINT, 143 for SIGTERM).

use std::time::{Duration, Instant};

use iceoryx2::prelude::*;
use iceoryx2::waitset::WaitSetRunResult;
use iceoryx2_bb_posix::signal::{NonFatalFetchableSignal, SignalHandler};

use crate::RuntimeError;
use crate::bus::{Wake, wake_id};

/// Longest single wait: the parent-process check runs this often when idle.
pub const WATCHDOG_PERIOD: Duration = Duration::from_secs(1);

/// Why the shell's step function was called.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wakeup {
    /// Before the first wait.
    Start,
    /// Other processes notified this one (`ready`: some sent [`wake_id::READY`]).
    Notified { ready: bool },
    /// The deadline the step asked for passed (or the watchdog period).
    Timeout,
}

/// What the step function wants next.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Flow {
    /// Block until notified.
    Wait,
    /// Block until notified or until this instant.
    WaitUntil(Instant),
    /// Leave the loop: the process is done.
    Done,
}

/// How the loop ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Exit {
    /// The step function said [`Flow::Done`].
    Done,
    /// SIGINT or SIGTERM (which one: see [`Signal`]).
    Signal(Signal),
    /// `updraft run` asked this process to stop ([`wake_id::SHUTDOWN`]).
    ShutdownRequested,
    /// The process that started this one is gone.
    Orphaned,
}

/// The signal that ended an [`EventLoop`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Signal {
    /// SIGINT (Ctrl-C). Also any other signal that interrupted the wait and was not
    /// SIGTERM: the loop has always ended on those, as on an interrupt.
    Interrupt,
    /// SIGTERM.
    Terminate,
}

impl Signal {
    /// The POSIX signal number.
    pub fn number(self) -> i32 {
        match self {
            Self::Interrupt => libc::SIGINT,
            Self::Terminate => libc::SIGTERM,
        }
    }

    /// `SIGINT` or `SIGTERM`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Interrupt => "SIGINT",
            Self::Terminate => "SIGTERM",
        }
    }

    /// The conventional exit status of a process ended by this signal: 128 plus the
    /// signal number (130 for SIGINT, 143 for SIGTERM), as a shell reports it.
    pub fn exit_code(self) -> u8 {
        u8::try_from(128 + self.number()).expect("SIGINT and SIGTERM are below 128")
    }

    /// Takes the last termination signal iceoryx2's handler recorded, if any (other
    /// signals it records are dropped: they do not end the loop).
    fn take() -> Option<Self> {
        match SignalHandler::last_signal() {
            Some(NonFatalFetchableSignal::Interrupt) => Some(Self::Interrupt),
            Some(NonFatalFetchableSignal::Terminate) => Some(Self::Terminate),
            _ => None,
        }
    }
}

/// A process's event loop around its wake-up listener.
pub struct EventLoop {
    wake: Wake,
    /// More wake-up services this process listens on (see [`Self::also_on`]).
    extra: Vec<Wake>,
    parent: u32,
}

impl EventLoop {
    pub fn new(wake: Wake) -> Self {
        Self {
            wake,
            extra: Vec::new(),
            parent: std::os::unix::process::parent_id(),
        }
    }

    /// Also wakes on `wake` (another process's wake-up service this one listens to
    /// beside its own: the MAVLink bridge hears what wakes the plant it stands in for).
    pub fn also_on(mut self, wake: Wake) -> Self {
        self.extra.push(wake);
        self
    }

    /// Runs `step` at the start and after every wake-up until it says
    /// [`Flow::Done`] or the process is told to stop.
    pub fn run(
        &self,
        mut step: impl FnMut(Wakeup) -> Result<Flow, RuntimeError>,
    ) -> Result<Exit, RuntimeError> {
        let waitset = WaitSetBuilder::new()
            .create::<ipc::Service>()
            .map_err(|e| RuntimeError::Ipc(format!("cannot create a WaitSet: {e:?}")))?;
        let guard = waitset
            .attach_notification(&self.wake.listener)
            .map_err(|e| RuntimeError::Ipc(format!("cannot attach the listener: {e:?}")))?;
        let extra_guards = self
            .extra
            .iter()
            .map(|w| waitset.attach_notification(&w.listener))
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| RuntimeError::Ipc(format!("cannot attach a listener: {e:?}")))?;
        let mut flow = step(Wakeup::Start)?;
        loop {
            let timeout = match flow {
                Flow::Done => return Ok(Exit::Done),
                Flow::Wait => WATCHDOG_PERIOD,
                Flow::WaitUntil(t) => t
                    .saturating_duration_since(Instant::now())
                    .min(WATCHDOG_PERIOD),
            };
            // Take a signal that came while `step` ran here, not in the WaitSet: its
            // own check consumes it without saying which signal it was.
            if let Some(sig) = Signal::take() {
                return Ok(Exit::Signal(sig));
            }
            let mut notified = false;
            let mut ready = false;
            let mut shutdown = false;
            let mut listen_err = None;
            let r = waitset
                .wait_and_process_once_with_timeout(
                    |id| {
                        if id.has_event_from(&guard) {
                            // Consume every pending notification, or the WaitSet
                            // would report the listener ready again at once.
                            if let Err(e) = self.wake.listener.try_wait(|ev| {
                                notified = true;
                                match ev.id.as_value() {
                                    wake_id::READY => ready = true,
                                    wake_id::SHUTDOWN => shutdown = true,
                                    _ => {}
                                }
                            }) {
                                listen_err = Some(e);
                            }
                        }
                        for (g, w) in extra_guards.iter().zip(&self.extra) {
                            if id.has_event_from(g)
                                && let Err(e) = w.listener.try_wait(|ev| {
                                    notified = true;
                                    match ev.id.as_value() {
                                        wake_id::READY => ready = true,
                                        wake_id::SHUTDOWN => shutdown = true,
                                        _ => {}
                                    }
                                })
                            {
                                listen_err = Some(e);
                            }
                        }
                        CallbackProgression::Continue
                    },
                    timeout,
                )
                .map_err(|e| RuntimeError::Ipc(format!("WaitSet wait failed: {e:?}")))?;
            if let Some(e) = listen_err {
                return Err(RuntimeError::Ipc(format!("listener wait failed: {e:?}")));
            }
            match r {
                WaitSetRunResult::Interrupt | WaitSetRunResult::TerminationRequest => {
                    // The WaitSet reports either for either signal (`Interrupt` is any
                    // EINTR); iceoryx2's handler recorded which one came.
                    return Ok(Exit::Signal(Signal::take().unwrap_or(Signal::Interrupt)));
                }
                WaitSetRunResult::StopRequest | WaitSetRunResult::AllEventsHandled => {}
            }
            if shutdown {
                return Ok(Exit::ShutdownRequested);
            }
            if std::os::unix::process::parent_id() != self.parent {
                return Ok(Exit::Orphaned);
            }
            let wakeup = if notified {
                Wakeup::Notified { ready }
            } else {
                Wakeup::Timeout
            };
            flow = step(wakeup)?;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn signal_exit_codes_are_128_plus_the_signal_number() {
        assert_eq!(Signal::Interrupt.exit_code(), 130);
        assert_eq!(Signal::Terminate.exit_code(), 143);
        assert_eq!(Signal::Terminate.name(), "SIGTERM");
    }
}
