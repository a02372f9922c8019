//! Operating-system help for the realtime clock: a fixed-priority scheduling class for
//! the processes on the tick's critical path, and locked memory for the plant.
//!
//! Under the default time-sharing scheduler (`SCHED_OTHER`) a process woken at its
//! deadline waits behind whatever else is runnable: on a 2-core machine with a compile
//! running, the plant started ticks up to 25 ms late (0.6 % of ticks past the 1 ms
//! tolerance). A `SCHED_FIFO` thread preempts every time-shared one as soon as it is
//! woken, so the wall-clock pacing no longer depends on the machine's load.
//!
//! Both requests need privileges (`CAP_SYS_NICE`, `CAP_IPC_LOCK` or a matching
//! `RLIMIT_RTPRIO` / `RLIMIT_MEMLOCK`). Refusal is not an error: the process keeps the
//! normal scheduler, says so once, and the run's on-time figures show the cost. The
//! kernel's realtime throttling (`sched_rt_runtime_us`, 95 % by default) still leaves
//! time to the rest of the machine should a realtime process spin.
//!
//! Lockstep never calls this: its determinism does not depend on scheduling, and its
//! speed is best with the ordinary scheduler sharing the cores.

use std::fmt;

use crate::component::ComponentId;

/// `SCHED_FIFO` priority (1..=99) of `c` in a realtime run.
///
/// The plant owns the clock and is highest; the pipeline that must answer before the
/// next tick (sensor-bridge → energy-estimator → thermal-estimator → soaring-guidance) is
/// below it, so its work never delays a tick start; the recorder is lowest but still
/// above time-shared load, so a busy machine cannot make it fall behind its subscriber
/// buffers and lose messages. All stay below 50, where Linux runs threaded interrupt
/// handlers.
pub fn fifo_priority(c: ComponentId) -> i32 {
    match c {
        ComponentId::SimPlant | ComponentId::MavlinkBridge | ComponentId::LogReplay => 40,
        ComponentId::SensorBridge
        | ComponentId::EnergyEstimator
        | ComponentId::ThermalEstimator
        | ComponentId::SoaringGuidance => 30,
        ComponentId::FlightRecorder => 10,
    }
}

/// What [`enter_fifo`] obtained.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Scheduling {
    /// The calling thread now runs `SCHED_FIFO` at this priority.
    Fifo(i32),
    /// The request was refused; the thread keeps the normal scheduler.
    Refused(String),
}

impl fmt::Display for Scheduling {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Fifo(p) => write!(f, "SCHED_FIFO priority {p}"),
            Self::Refused(why) => write!(f, "normal scheduling (SCHED_FIFO refused: {why})"),
        }
    }
}

/// Moves the calling thread to `SCHED_FIFO` at `priority` (clamped to the system's
/// range), with `SCHED_RESET_ON_FORK` so nothing it starts inherits the class.
///
/// Never fails: a refusal (no privilege, unsupported system) comes back as
/// [`Scheduling::Refused`] with the reason.
pub fn enter_fifo(priority: i32) -> Scheduling {
    imp::enter_fifo(priority)
}

/// What [`lock_memory`] obtained.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum MemoryLock {
    /// Every page mapped now is resident and stays so.
    Locked,
    /// The request was refused; pages may be paged out (and fault back in late).
    Refused(String),
}

impl fmt::Display for MemoryLock {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Locked => f.write_str("memory locked"),
            Self::Refused(why) => write!(f, "memory not locked ({why})"),
        }
    }
}

/// Locks the pages the process has mapped now (code, heap, the iceoryx2 shared
/// memory: call it once the ports are created) so no tick waits on a page fault.
///
/// Only current mappings (`MCL_CURRENT`): with `MCL_FUTURE` every later allocation
/// would be pinned too and could fail outright under a small `RLIMIT_MEMLOCK`.
/// Never fails: a refusal comes back as [`MemoryLock::Refused`].
pub fn lock_memory() -> MemoryLock {
    imp::lock_memory()
}

#[cfg(target_os = "linux")]
mod imp {
    use super::{MemoryLock, Scheduling};

    fn last_error() -> String {
        std::io::Error::last_os_error().to_string()
    }

    pub fn enter_fifo(priority: i32) -> Scheduling {
        // SAFETY: both calls only read their integer argument and return an integer.
        let (lo, hi) = unsafe {
            (
                libc::sched_get_priority_min(libc::SCHED_FIFO),
                libc::sched_get_priority_max(libc::SCHED_FIFO),
            )
        };
        if lo < 0 || hi < lo {
            return Scheduling::Refused(format!("no SCHED_FIFO range: {}", last_error()));
        }
        let p = priority.clamp(lo, hi);
        let param = libc::sched_param { sched_priority: p };
        // SAFETY: `param` is a valid, initialised `sched_param` that outlives the
        // call, which only reads it; pid 0 is the calling thread. The call changes
        // scheduling only, no memory.
        let r = unsafe {
            libc::sched_setscheduler(0, libc::SCHED_FIFO | libc::SCHED_RESET_ON_FORK, &param)
        };
        if r == 0 {
            Scheduling::Fifo(p)
        } else {
            Scheduling::Refused(last_error())
        }
    }

    pub fn lock_memory() -> MemoryLock {
        // SAFETY: mlockall takes flags only and touches no memory of ours; locking
        // pages changes residency, not contents.
        let r = unsafe { libc::mlockall(libc::MCL_CURRENT) };
        if r == 0 {
            MemoryLock::Locked
        } else {
            MemoryLock::Refused(last_error())
        }
    }
}

#[cfg(not(target_os = "linux"))]
mod imp {
    use super::{MemoryLock, Scheduling};

    pub fn enter_fifo(_priority: i32) -> Scheduling {
        Scheduling::Refused("only implemented on Linux".into())
    }

    pub fn lock_memory() -> MemoryLock {
        MemoryLock::Refused("only implemented on Linux".into())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_plant_outranks_the_pipeline_which_outranks_the_recorder() {
        let p = fifo_priority;
        let pipeline = [
            ComponentId::SensorBridge,
            ComponentId::EnergyEstimator,
            ComponentId::ThermalEstimator,
            ComponentId::SoaringGuidance,
        ];
        for c in pipeline {
            assert!(p(ComponentId::SimPlant) > p(c), "{c}");
            assert!(p(c) > p(ComponentId::FlightRecorder), "{c}");
        }
        for c in ComponentId::ALL {
            assert!((1..50).contains(&p(c)), "{c}: {}", p(c));
        }
    }

    #[cfg(target_os = "linux")]
    #[test]
    fn the_outcome_is_reported_not_raised() {
        // Run in a helper thread so the test harness's own threads keep their class.
        // Either outcome is legitimate (it depends on the privileges of the test run);
        // what must hold is that the reported state is the thread's real state.
        let (s, policy) = std::thread::spawn(|| {
            let s = enter_fifo(1);
            // SAFETY: reads the calling thread's policy; no memory is touched.
            let policy = unsafe { libc::sched_getscheduler(0) };
            (s, policy)
        })
        .join()
        .expect("the helper thread ran");
        match s {
            Scheduling::Fifo(p) => {
                assert_eq!(p, 1);
                assert_eq!(policy & !libc::SCHED_RESET_ON_FORK, libc::SCHED_FIFO);
            }
            Scheduling::Refused(why) => {
                assert!(!why.is_empty());
                assert_eq!(policy, libc::SCHED_OTHER);
            }
        }
    }
}
