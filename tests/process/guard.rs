//! A child process of a process test, SIGKILLed when dropped so a failing test leaves nothing
//! running (shared by `tests/process/faults.rs` and `cli/tests/cli_live.rs`).
#![allow(dead_code)]

use std::process::Child;
use std::time::{Duration, Instant};

/// A child process, SIGKILLed when dropped so a failing test leaves nothing running.
pub struct Guard(pub Child);

impl Guard {
    /// SIGKILL and reap.
    pub fn kill9(&mut self) {
        // SIGKILL: no handler, no flush, no cleanup.
        self.0.kill().unwrap();
        self.0.wait().unwrap();
    }

    /// SIGINT, then wait up to 15 s for the exit (SIGKILL after that).
    pub fn interrupt_and_wait(&mut self) -> std::process::ExitStatus {
        // SAFETY: a signal to our own, not yet reaped, child.
        unsafe { libc::kill(self.0.id() as i32, libc::SIGINT) };
        let started = Instant::now();
        loop {
            if let Some(status) = self.0.try_wait().unwrap() {
                return status;
            }
            if started.elapsed() > Duration::from_secs(15) {
                let _ = self.0.kill();
                return self.0.wait().unwrap();
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Waits for the exit; fails the test after `timeout`.
    pub fn wait_exit(&mut self, timeout: Duration) -> std::process::ExitStatus {
        let started = Instant::now();
        loop {
            if let Some(status) = self.0.try_wait().unwrap() {
                return status;
            }
            assert!(
                started.elapsed() < timeout,
                "process did not finish in {timeout:?}"
            );
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    /// True while the process runs.
    pub fn alive(&mut self) -> bool {
        matches!(self.0.try_wait(), Ok(None))
    }
}

impl Drop for Guard {
    fn drop(&mut self) {
        if let Ok(None) = self.0.try_wait() {
            let _ = self.0.kill();
            let _ = self.0.wait();
        }
    }
}
