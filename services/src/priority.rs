//! How the service's background threads (calibration, store writer) are
//! scheduled next to the IPC thread, the publishers and the consumers.
//!
//! On a 2-core machine a refit that runs on the core a woken IPC thread or
//! consumer needs delays that frame by up to a scheduler slice (measured:
//! p99 of the corrected path 10× the raw relay's with the calibration thread
//! at normal priority). Under `SCHED_IDLE` every normally scheduled thread
//! that wakes preempts it at once, so a refit costs the hot path nothing —
//! it only uses CPU time no one else wants, and pauses (the hot path keeps
//! serving the last parameters) while the machine is saturated.

use serde::{Deserialize, Serialize};

/// Scheduling class of the calibration and store threads.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BackgroundPriority {
    /// Linux `SCHED_IDLE`: runs only when no normal thread wants the CPU.
    /// Frames never wait for a refit; on a saturated machine calibration
    /// pauses until a core is free.
    #[default]
    Idle,
    /// Normal class at nice 19: yields to the hot path most of the time and
    /// still gets a small share (≈ 1.5% of a contended core) under
    /// saturation.
    Low,
    /// The same class and nice value as the IPC thread.
    Normal,
}

/// Why the scheduling class could not be set (the thread keeps running at
/// its inherited class; the service warns and goes on).
#[derive(Debug, thiserror::Error)]
#[error("cannot set scheduling class {priority:?} for thread {thread}: {source}")]
pub struct PriorityError {
    /// What was asked.
    pub priority: BackgroundPriority,
    /// The thread's name.
    pub thread: String,
    /// The OS error.
    pub source: std::io::Error,
}

impl BackgroundPriority {
    /// Applies this class to the calling thread only (Linux schedules
    /// threads individually; other threads of the process are unchanged).
    pub fn apply_to_current_thread(self) -> Result<(), PriorityError> {
        let rc = match self {
            BackgroundPriority::Normal => return Ok(()),
            BackgroundPriority::Idle => {
                let param = libc::sched_param { sched_priority: 0 };
                // SAFETY: `param` is a valid sched_param; pid 0 is the calling thread.
                unsafe { libc::sched_setscheduler(0, libc::SCHED_IDLE, &param) }
            }
            BackgroundPriority::Low => {
                // SAFETY: plain syscalls on the calling thread's id.
                let tid = unsafe { libc::gettid() };
                unsafe { libc::setpriority(libc::PRIO_PROCESS, tid as libc::id_t, 19) }
            }
        };
        if rc == 0 {
            return Ok(());
        }
        // Read before anything else can overwrite errno.
        let source = std::io::Error::last_os_error();
        Err(PriorityError {
            priority: self,
            thread: std::thread::current().name().unwrap_or("?").to_owned(),
            source,
        })
    }

    /// Applies the class, logging instead of failing: a thread that keeps
    /// its normal class still works, only with the latency cost above.
    pub fn apply_or_warn(self) {
        match self.apply_to_current_thread() {
            Ok(()) => tracing::debug!(priority = ?self, "background thread scheduling set"),
            Err(e) => tracing::warn!("{e}; the thread keeps its inherited scheduling"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The class a thread reports after `apply` (read back from the kernel).
    fn policy_and_nice() -> (i32, i32) {
        // SAFETY: plain syscalls on the calling thread.
        unsafe {
            let policy = libc::sched_getscheduler(0);
            let tid = libc::gettid();
            *libc::__errno_location() = 0;
            let nice = libc::getpriority(libc::PRIO_PROCESS, tid as libc::id_t);
            (policy, nice)
        }
    }

    #[test]
    fn each_class_is_applied_to_the_calling_thread_only() {
        let before = policy_and_nice();
        for (priority, policy, nice) in [
            (BackgroundPriority::Idle, libc::SCHED_IDLE, None),
            (BackgroundPriority::Low, libc::SCHED_OTHER, Some(19)),
            (BackgroundPriority::Normal, libc::SCHED_OTHER, Some(before.1)),
        ] {
            let seen =
                std::thread::spawn(move || priority.apply_to_current_thread().map(|()| policy_and_nice()))
                    .join()
                    .unwrap()
                    .unwrap();
            assert_eq!(seen.0, policy, "{priority:?}");
            if let Some(nice) = nice {
                assert_eq!(seen.1, nice, "{priority:?}");
            }
        }
        assert_eq!(policy_and_nice(), before, "the spawning thread is unchanged");
    }
}
