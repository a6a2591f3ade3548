//! How the IPC thread wakes the calibration thread: only when it sleeps.
//!
//! The calibration thread drains its ring, then sleeps until there is more.
//! Waking a sleeping thread is a futex system call on the IPC thread, the
//! hot path; polling instead costs the calibration thread a wake-up every
//! poll, most of them finding nothing (at 30 Hz with a 1 ms poll, 30 a tick,
//! measured). So the calibration thread announces that it is about to
//! sleep and checks its ring once more; the IPC thread, after pushing, wakes
//! it only if it announced so — one wake-up per sleep, none while it works,
//! and no message left waiting for a timeout.

use std::sync::atomic::{fence, AtomicBool, Ordering};
use std::thread::Thread;
use std::time::Duration;

/// The calibration thread's "I am about to sleep" (see the module doc).
#[derive(Debug, Default)]
pub struct Doorbell {
    sleeping: AtomicBool,
}

impl Doorbell {
    /// On the sleeping side: sleeps for at most `timeout` unless
    /// `has_work()` — checked after the announcement, so that work pushed
    /// before a [`Doorbell::ring`] that missed it is seen here. Returns
    /// whether it slept.
    pub fn sleep(&self, timeout: Duration, has_work: impl FnOnce() -> bool) -> bool {
        self.sleeping.store(true, Ordering::SeqCst);
        // Orders the announcement before the check of the ring (the ringing
        // side orders its push before reading the announcement): one of the
        // two sides always sees the other's write.
        fence(Ordering::SeqCst);
        let slept = !has_work();
        if slept {
            std::thread::park_timeout(timeout);
        }
        self.sleeping.store(false, Ordering::SeqCst);
        slept
    }

    /// On the waking side, after pushing work: unparks `sleeper` if it
    /// announced a sleep that no ring has answered yet.
    pub fn ring(&self, sleeper: &Thread) {
        fence(Ordering::SeqCst);
        if self.sleeping.swap(false, Ordering::SeqCst) {
            sleeper.unpark();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::AtomicU64;
    use std::sync::Arc;
    use std::time::Instant;

    /// A producer pushing 20 000 items in bursts, ringing after each, and a
    /// consumer that sleeps with a one-hour timeout whenever it finds
    /// nothing: a lost wake-up would hang it (the test's own deadline
    /// catches that). The consumer must see every item.
    #[test]
    fn no_wake_up_is_lost() {
        const ITEMS: u64 = 20_000;
        let bell = Arc::new(Doorbell::default());
        let pushed = Arc::new(AtomicU64::new(0));
        let (bell2, pushed2) = (Arc::clone(&bell), Arc::clone(&pushed));
        let consumer = std::thread::spawn(move || {
            let mut seen = 0;
            let mut sleeps = 0u64;
            while seen < ITEMS {
                let now = pushed2.load(Ordering::Acquire);
                if now > seen {
                    seen = now;
                    continue;
                }
                if bell2.sleep(Duration::from_secs(3600), || {
                    pushed2.load(Ordering::Acquire) > seen
                }) {
                    sleeps += 1;
                }
            }
            sleeps
        });
        let sleeper = consumer.thread().clone();
        let started = Instant::now();
        for k in 0..ITEMS {
            pushed.store(k + 1, Ordering::Release);
            bell.ring(&sleeper);
            // Pauses, so that the consumer runs dry and sleeps.
            if k % 256 == 0 {
                std::thread::sleep(Duration::from_micros(50));
            }
        }
        while !consumer.is_finished() {
            assert!(started.elapsed() < Duration::from_secs(60), "a wake-up was lost");
            std::thread::sleep(Duration::from_millis(1));
        }
        let Ok(sleeps) = consumer.join() else {
            panic!("the consumer thread panicked (see its message above)");
        };
        assert!(sleeps > 0, "the consumer never slept: the test tested nothing");
    }

    #[test]
    fn a_ring_without_a_sleeper_wakes_nothing_and_a_sleeper_with_work_does_not_sleep() {
        let bell = Doorbell::default();
        bell.ring(&std::thread::current());
        assert!(!bell.sleeping.load(Ordering::SeqCst));
        let started = Instant::now();
        assert!(!bell.sleep(Duration::from_secs(3600), || true));
        assert!(started.elapsed() < Duration::from_secs(1));
    }
}
