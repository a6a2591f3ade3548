//! The service's work counters (`ControlOp::Counters`): the calibration
//! thread copies its own into [`SharedCounters`] after each round of work
//! (and every 64 messages within one),
//! and the IPC thread answers a request at once from them and its own, so
//! that asking never waits for a refit and never touches the calibration
//! thread's state.

use crate::calib::CalibStats;
use gazecal_ipc_types::{Counter, REJECT_SLOTS};
use std::sync::atomic::{AtomicU64, Ordering};

/// The calibration thread's counters as last copied, readable from any
/// thread without a lock (each value on its own: a reader may see one
/// counter of a round and another of the round before).
#[derive(Debug, Default)]
pub struct SharedCounters {
    values: [AtomicU64; REJECT_SLOTS],
}

impl SharedCounters {
    /// The value of `counter` as last copied (0 for the IPC thread's own).
    pub fn get(&self, counter: Counter) -> u64 {
        self.values[counter.index()].load(Ordering::Relaxed)
    }

    fn set(&self, counter: Counter, value: u64) {
        self.values[counter.index()].store(value, Ordering::Relaxed);
    }

    /// Copies the calibration thread's counters: its own `stats`, its
    /// store's `(commits, failures)` if it has one, and the messages for the
    /// IPC thread it `dropped` (that queue full).
    pub fn record_calibration(&self, stats: &CalibStats, store: Option<(u64, u64)>, dropped: u64) {
        let (commits, failures) = store.unwrap_or((0, 0));
        for (counter, value) in [
            (Counter::FromCalibrationDropped, dropped),
            (Counter::Refits, stats.refits),
            (Counter::FailedRefits, stats.failed_refits),
            (Counter::AlignmentFull, stats.queue_full),
            (Counter::OutOfOrder, stats.out_of_order),
            (Counter::SessionErrors, stats.session_errors),
            (Counter::Resumed, stats.resumed),
            (Counter::ResumeErrors, stats.resume_errors),
            (Counter::Parked, stats.parked),
            (Counter::ControlsDropped, stats.controls_dropped),
            (Counter::StoreCommits, commits),
            (Counter::StoreFailures, failures),
        ] {
            self.set(counter, value);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_calibration_counter_lands_in_its_own_entry() {
        let shared = SharedCounters::default();
        let stats = CalibStats {
            refits: 4,
            failed_refits: 5,
            queue_full: 6,
            out_of_order: 7,
            session_errors: 8,
            resumed: 9,
            resume_errors: 10,
            parked: 11,
            controls_dropped: 12,
            ..CalibStats::default()
        };
        shared.record_calibration(&stats, Some((13, 14)), 3);
        for counter in Counter::ALL {
            let expected = match counter {
                Counter::Published | Counter::Unwatched | Counter::ToCalibrationDropped => 0,
                other => other.code() as u64,
            };
            assert_eq!(shared.get(*counter), expected, "{counter:?}");
        }
    }
}
