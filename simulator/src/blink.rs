//! Blinks: a renewal process per person.

use crate::random::{exponential, lognormal, SimRng};

/// Mean blink rate, blinks per minute: 20. Spontaneous blink rate is
/// ≈17/min at rest and ≈26/min in conversation (Bentivoglio et al. 1997,
/// "Analysis of blink rate patterns in normal subjects", Mov. Disord. 12).
pub const BLINK_RATE_PER_MIN: f64 = 20.0;
/// Shortest interval between blinks, seconds (refractory part of the
/// inter-blink interval; assumption).
pub const MIN_INTER_BLINK_S: f64 = 0.5;
/// Median blink duration, seconds: 0.15 (the lid is closed ≈100–200 ms of
/// a 100–400 ms blink; Caffier et al. 2003, "Experimental evaluation of
/// eye-blink parameters", Eur. J. Appl. Physiol. 89).
pub const BLINK_MEDIAN_S: f64 = 0.15;
/// Log-sd of the blink duration.
pub const BLINK_LOG_SD: f64 = 0.3;

/// One person's blink process.
#[derive(Debug, Clone)]
pub struct Blinker {
    start: f64,
    end: f64,
}

impl Blinker {
    /// A process whose first blink comes after a random interval.
    pub fn new(rng: &mut SimRng) -> Self {
        let mut b = Blinker { start: 0.0, end: 0.0 };
        b.schedule(rng, 0.0);
        b
    }

    fn schedule(&mut self, rng: &mut SimRng, after: f64) {
        let mean = 60.0 / BLINK_RATE_PER_MIN - MIN_INTER_BLINK_S;
        self.start = after + MIN_INTER_BLINK_S + exponential(rng, mean);
        self.end = self.start + lognormal(rng, BLINK_MEDIAN_S, BLINK_LOG_SD);
    }

    /// Whether the eyes are closed at `t` (call with non-decreasing `t`).
    pub fn closed(&mut self, rng: &mut SimRng, t: f64) -> bool {
        while t >= self.end {
            let end = self.end;
            self.schedule(rng, end);
        }
        t >= self.start
    }
}
