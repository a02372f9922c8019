//! The one wait of a component process: block on its wake-up listener (an iceoryx2
//! WaitSet) until an upstream process notifies it, a deadline passes, or a signal
//! arrives. No busy polling and no sleep loops: between ticks a process uses no CPU.
//!
//! The loop also ends the process in order: SIGINT/SIGTERM (they interrupt the wait),
//! a [`wake_id::SHUTDOWN`] event from `updraft run`, or the parent process
//! going away (checked at most once a second, on a WaitSet timeout) all return an
//! [`Exit`] so the shell can finish what is open (the recorder closes its file). A
//! signal's [`Exit::Signal`] says which one, for the conventional exit status
//! ([`Signal::exit_code`]: 130 for SIGINT, 143 for SIGTERM).
//!
//! Only SIGINT and SIGTERM end the loop. Any other signal that interrupts the wait
//! (SIGCONT after Ctrl-Z and `fg`, SIGURG, a debugger attaching) resumes it. The loop
//! records SIGINT/SIGTERM in a flag of its own that no other signal overwrites, and
//! gives the job-control and urgent-data signals back their default action (iceoryx2
//! catches them): Ctrl-Z suspends the process, SIGURG is ignored.

use std::sync::Once;
use std::sync::atomic::{AtomicI32, Ordering};
use std::time::{Duration, Instant};

use iceoryx2::port::listener::Listener;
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
    /// SIGINT (Ctrl-C).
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

    /// Takes the termination signal received since the last call, if any (SIGTERM
    /// wins over SIGINT when both came).
    fn take() -> Option<Self> {
        match TERMINATION.swap(0, Ordering::Relaxed) {
            libc::SIGINT => Some(Self::Interrupt),
            libc::SIGTERM => Some(Self::Terminate),
            _ => None,
        }
    }
}

/// The termination signal received and not yet taken (0: none).
static TERMINATION: AtomicI32 = AtomicI32::new(0);

extern "C" fn record_termination(signal: libc::c_int) {
    // Async-signal-safe: one atomic operation. SIGTERM is never replaced by SIGINT.
    if signal == libc::SIGTERM || TERMINATION.load(Ordering::Relaxed) != libc::SIGTERM {
        TERMINATION.store(signal, Ordering::Relaxed);
    }
}

/// Signals iceoryx2 catches that must not be caught here: default action restored.
const DEFAULT_ACTION: [libc::c_int; 5] = [
    libc::SIGCONT,
    libc::SIGTSTP,
    libc::SIGTTIN,
    libc::SIGTTOU,
    libc::SIGURG,
];

/// Installs this module's signal dispositions once per process (see the module docs).
fn install_signal_handlers() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // iceoryx2 installs its handlers on first use of its signal handler; make that
        // happen now so it cannot replace these later, and keep a termination signal
        // it caught before.
        match SignalHandler::last_signal() {
            Some(NonFatalFetchableSignal::Interrupt) => record_termination(libc::SIGINT),
            Some(NonFatalFetchableSignal::Terminate) => record_termination(libc::SIGTERM),
            _ => {}
        }
        let set = |signal: libc::c_int, handler: libc::sighandler_t| {
            // SAFETY: a zeroed sigaction with an empty mask is valid; the handler only
            // touches an atomic (async-signal-safe), or is SIG_DFL.
            unsafe {
                let mut action: libc::sigaction = std::mem::zeroed();
                action.sa_sigaction = handler;
                // Restart ordinary system calls; the WaitSet's wait is never restarted,
                // so a termination signal still ends it.
                action.sa_flags = libc::SA_RESTART;
                libc::sigemptyset(&mut action.sa_mask);
                libc::sigaction(signal, &action, std::ptr::null_mut());
            }
        };
        let handler = record_termination as extern "C" fn(libc::c_int) as libc::sighandler_t;
        set(libc::SIGINT, handler);
        set(libc::SIGTERM, handler);
        for s in DEFAULT_ACTION {
            set(s, libc::SIG_DFL);
        }
    });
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
        install_signal_handlers();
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
        // The WaitSet's own check would consume a termination signal without saying
        // which one; this loop checks its flag itself.
        let waitset = WaitSetBuilder::new()
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(|e| RuntimeError::Ipc(format!("cannot create a WaitSet: {e:?}")))?;
        // The wake-up listener first, then those of `also_on`, each with its guard.
        let listeners: Vec<_> = std::iter::once(&self.wake)
            .chain(&self.extra)
            .map(|w| &w.listener)
            .collect();
        let _guards = listeners
            .iter()
            .map(|l| waitset.attach_notification(*l))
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
            // A termination signal that came while `step` ran.
            if let Some(sig) = Signal::take() {
                return Ok(Exit::Signal(sig));
            }
            let r = waitset
                .wait_and_process_once_with_timeout(|_| CallbackProgression::Continue, timeout)
                .map_err(|e| RuntimeError::Ipc(format!("WaitSet wait failed: {e:?}")))?;
            // Whatever woke the wait (a notification, the deadline, a signal), take what
            // every listener holds, each until a take finds nothing (see `settle`).
            let mut notified = false;
            let mut ready = false;
            let mut shutdown = false;
            for l in &listeners {
                settle(l, |id| {
                    notified = true;
                    match id {
                        wake_id::READY => ready = true,
                        wake_id::SHUTDOWN => shutdown = true,
                        _ => {}
                    }
                })?;
            }
            match r {
                WaitSetRunResult::Interrupt | WaitSetRunResult::TerminationRequest => {
                    // `Interrupt` is any EINTR: end only on SIGINT/SIGTERM, resume the
                    // wait after any other signal (the deadline is recomputed).
                    match Signal::take() {
                        Some(sig) => return Ok(Exit::Signal(sig)),
                        None if !notified => continue,
                        None => {}
                    }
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

/// Most takes in a row [`settle`] makes: beyond it, notifiers that never pause are
/// waking this process anyway, and the next wait returns at once.
const MAX_TAKES: usize = 16;

/// Takes every pending notification of `listener`, calling `on_event` with each event
/// id, and repeats until a take finds none.
///
/// Why repeat: iceoryx2 (0.10) skips the datagram of a notification while the
/// listener's state says "notified", and a listener resets that state before it
/// empties its socket. A notifier that sends between the two leaves the state at
/// "notified" with no datagram queued: every later notification of every notifier is
/// then skipped and the process would wake only at its watchdog. A take resets the
/// state; one that finds no event shows no notifier slipped in meanwhile (a notifier
/// sets its event before its datagram), so a take that finds nothing leaves the
/// listener able to wake.
fn settle(
    listener: &Listener<ipc::Service>,
    mut on_event: impl FnMut(usize),
) -> Result<(), RuntimeError> {
    for _ in 0..MAX_TAKES {
        let n = listener
            .try_wait(|ev| on_event(ev.id.as_value()))
            .map_err(|e| RuntimeError::Ipc(format!("listener wait failed: {e:?}")))?;
        if n == 0 {
            break;
        }
    }
    Ok(())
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
