//! `CLOCK_MONOTONIC` timestamps and session-clock pacing.

use std::time::Duration;

pub use gazecal_ipc_types::monotonic_ns;

/// Maps session time to `CLOCK_MONOTONIC` instants: session time `t0` happens at `start_ns`,
/// and later times follow at `speed` × real time. Speed 0 means "as fast as possible": every
/// record is due at once.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pacer {
    start_ns: u64,
    t0: f64,
    speed: f64,
}

impl Pacer {
    /// A pacer starting session time `t0` at `start_ns`; `speed` ≥ 0 (0: no pacing).
    pub fn new(start_ns: u64, t0: f64, speed: f64) -> Pacer {
        Pacer { start_ns, t0, speed }
    }

    /// True when records are sent as fast as possible.
    pub fn is_unpaced(&self) -> bool {
        self.speed == 0.0
    }

    /// The `CLOCK_MONOTONIC` instant at which session time `t` is due.
    pub fn due_ns(&self, t: f64) -> u64 {
        if self.is_unpaced() {
            return self.start_ns;
        }
        let offset = ((t - self.t0).max(0.0) / self.speed * 1e9).min(u64::MAX as f64 / 2.0);
        self.start_ns.saturating_add(offset as u64)
    }

    /// The session time at `CLOCK_MONOTONIC` instant `now_ns` (`t0` before the start; `t0`
    /// throughout when unpaced).
    pub fn session_time(&self, now_ns: u64) -> f64 {
        if self.is_unpaced() {
            return self.t0;
        }
        self.t0 + now_ns.saturating_sub(self.start_ns) as f64 / 1e9 * self.speed
    }

    /// How long to wait from now until session time `t` is due (zero if it is due already).
    pub fn wait_for(&self, t: f64) -> Duration {
        Duration::from_nanos(self.due_ns(t).saturating_sub(monotonic_ns()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn monotonic_advances() {
        let a = monotonic_ns();
        std::thread::sleep(Duration::from_millis(2));
        let b = monotonic_ns();
        assert!(b >= a + 2_000_000, "{a} → {b}");
    }

    #[test]
    fn pacer_scales_session_time() {
        let p = Pacer::new(1_000, 10.0, 2.0);
        assert_eq!(p.due_ns(10.0), 1_000);
        assert_eq!(p.due_ns(12.0), 1_000 + 1_000_000_000);
        assert_eq!(p.due_ns(5.0), 1_000, "times before t0 are due at the start");
        assert_eq!(p.session_time(1_000 + 1_000_000_000), 12.0);
        assert_eq!(p.session_time(0), 10.0, "before the start");
        let fast = Pacer::new(7, 0.0, 0.0);
        assert!(fast.is_unpaced());
        assert_eq!(fast.due_ns(1e6), 7);
    }
}
