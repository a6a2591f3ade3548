//! Aligning the input streams by timestamp.
//!
//! Frames, target updates, speech and actions come from different processes
//! and reach the service in whatever order the operating system delivers
//! them. Labelling needs them in session-time order — a `speech` change at
//! `t` applies to frames at or after `t`, an `action` labels frames before
//! it — so each stream is queued and records are released in `t` order,
//! earliest first, once no other stream can still deliver something
//! earlier: every other stream has either a queued record at or after that
//! time, has been seen at or after it, or has been silent for longer than
//! the allowed lag (a stopped or crashed publisher must not stall the
//! service). Ties go to the stream listed first, so the order is
//! deterministic: speech, actions, targets, then gaze frames. From the first
//! record of the session on, a stream not heard from yet also holds the
//! others back for the lag, so that a publisher starting a moment later
//! than the others loses nothing.
//!
//! Pure: wall time is passed in by the caller.

use std::collections::VecDeque;

/// The input streams, in tie-breaking order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Stream {
    /// Voice-activity changes.
    Speech = 0,
    /// Grasp and release events.
    Actions = 1,
    /// Target positions and removals.
    Targets = 2,
    /// Gaze frames of every user.
    Gaze = 3,
}

/// Number of streams.
pub const STREAMS: usize = 4;

impl Stream {
    /// Every stream in tie-breaking order.
    pub const ALL: [Stream; STREAMS] = [Stream::Speech, Stream::Actions, Stream::Targets, Stream::Gaze];
}

/// Something with a session time.
pub trait Timed {
    /// Session time, seconds.
    fn t(&self) -> f64;
}

/// Why a record was not queued.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum AlignError {
    /// The stream's queue is full (the oldest records were not released in
    /// time); the record was dropped.
    #[error("{stream:?} queue is full ({capacity} records); record at t = {t} dropped")]
    QueueFull {
        /// Which stream.
        stream: Stream,
        /// Its capacity.
        capacity: usize,
        /// Time of the dropped record.
        t: f64,
    },
    /// The record is older than what the stream already delivered: streams
    /// must be in time order.
    #[error("{stream:?} went back in time: t = {t} after {last}")]
    OutOfOrder {
        /// Which stream.
        stream: Stream,
        /// Time of the refused record.
        t: f64,
        /// Latest time seen on that stream.
        last: f64,
    },
}

#[derive(Debug, Clone)]
struct Queue<T> {
    records: VecDeque<T>,
    /// Latest session time seen on this stream (more records at that same
    /// time may follow).
    last_t: Option<f64>,
    /// Session time up to which the stream is known complete (watermarks).
    complete: Option<f64>,
    /// Wall time (seconds, caller's clock) of the latest arrival.
    last_arrival: Option<f64>,
}

/// Per-stream queues released in time order (see the module doc).
#[derive(Debug, Clone)]
pub struct Aligner<T> {
    queues: [Queue<T>; STREAMS],
    capacity: usize,
    max_lag: f64,
    /// Session time of the latest record released.
    released: f64,
    /// Records that arrived after something later had been released (the
    /// lag was too short for their publisher): processed anyway, late.
    late: u64,
}

impl<T: Timed> Aligner<T> {
    /// Queues of `capacity` records each; a silent stream stops holding the
    /// others back after `max_lag` seconds of wall time.
    pub fn new(capacity: usize, max_lag: f64) -> Self {
        let queue = || Queue {
            records: VecDeque::with_capacity(capacity),
            last_t: None,
            complete: None,
            last_arrival: None,
        };
        Aligner {
            queues: [queue(), queue(), queue(), queue()],
            capacity: capacity.max(1),
            max_lag,
            released: f64::NEG_INFINITY,
            late: 0,
        }
    }

    /// True when a record of `stream` waiting for release satisfies `test`.
    pub fn any_pending(&self, stream: Stream, test: impl Fn(&T) -> bool) -> bool {
        self.queues[stream as usize].records.iter().any(test)
    }

    /// Queues a record that arrived at wall time `now`.
    pub fn push(&mut self, stream: Stream, record: T, now: f64) -> Result<(), AlignError> {
        let capacity = self.capacity;
        let queue = &mut self.queues[stream as usize];
        let t = record.t();
        if let Some(last) = queue.last_t {
            if t < last {
                return Err(AlignError::OutOfOrder { stream, t, last });
            }
        }
        if queue.records.len() >= capacity {
            return Err(AlignError::QueueFull { stream, capacity, t });
        }
        if self.queues.iter().all(|q| q.last_arrival.is_none()) {
            // The first record of the session: every stream is expected from
            // now on, so the others get the lag to deliver their first
            // record before this one is released.
            for q in &mut self.queues {
                q.last_arrival = Some(now);
            }
        }
        if t < self.released {
            self.late += 1;
            tracing::warn!(
                ?stream,
                t,
                released = self.released,
                "record arrived after later ones were released"
            );
        }
        let queue = &mut self.queues[stream as usize];
        queue.last_t = Some(t);
        queue.last_arrival = Some(now);
        queue.records.push_back(record);
        Ok(())
    }

    /// Notes that `stream` is complete up to session time `t` (a watermark
    /// from its publisher), received at wall time `now`: records up to `t`
    /// no longer wait for it.
    pub fn advance(&mut self, stream: Stream, t: f64, now: f64) {
        if self.queues.iter().all(|q| q.last_arrival.is_none()) {
            for q in &mut self.queues {
                q.last_arrival = Some(now);
            }
        }
        let queue = &mut self.queues[stream as usize];
        if queue.complete.is_none_or(|c| t > c) {
            queue.complete = Some(t);
        }
        if queue.last_t.is_none_or(|last| t > last) {
            queue.last_t = Some(t);
        }
        queue.last_arrival = Some(now);
    }

    /// The next record in time order, if it can be released at wall time
    /// `now`.
    pub fn pop(&mut self, now: f64) -> Option<(Stream, T)> {
        let (index, t) = self
            .queues
            .iter()
            .enumerate()
            .filter_map(|(i, q)| q.records.front().map(|r| (i, r.t())))
            .fold(None, |best: Option<(usize, f64)>, (i, t)| match best {
                Some((_, bt)) if bt <= t => best,
                _ => Some((i, t)),
            })?;
        // A stream holds the record back unless it has something queued,
        // has moved past `t`, or is known complete up to `t` — having seen a
        // record *at* `t` is not enough, more may follow at the same time.
        let blocked = self.queues.iter().enumerate().any(|(i, q)| {
            i != index
                && q.records.is_empty()
                && q.last_t.is_none_or(|last| last <= t)
                && q.complete.is_none_or(|c| c < t)
                && q.last_arrival
                    .is_some_and(|arrival| now - arrival <= self.max_lag)
        });
        if blocked {
            return None;
        }
        let record = self.queues[index].records.pop_front()?;
        self.released = self.released.max(t);
        Some((Stream::ALL[index], record))
    }

    /// Releases everything, in time order, regardless of lag (at shutdown
    /// or end of a replay).
    pub fn drain(&mut self) -> impl Iterator<Item = (Stream, T)> + '_ {
        std::iter::from_fn(move || self.pop(f64::INFINITY))
    }

    /// Records that arrived after later ones had been released.
    pub fn late(&self) -> u64 {
        self.late
    }

    /// Records waiting, all streams together.
    pub fn pending(&self) -> usize {
        self.queues.iter().map(|q| q.records.len()).sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, Clone, Copy, PartialEq)]
    struct R(f64, u32);
    impl Timed for R {
        fn t(&self) -> f64 {
            self.0
        }
    }

    #[test]
    fn releases_in_time_order_once_other_streams_caught_up() {
        let mut a = Aligner::new(16, 0.5);
        a.push(Stream::Gaze, R(1.0, 1), 0.0).unwrap();
        a.push(Stream::Gaze, R(2.0, 2), 0.0).unwrap();
        // Speech has been heard only up to t = 0.5; targets and actions never
        // (after the start-up lag they hold nothing back).
        a.push(Stream::Speech, R(0.5, 10), 0.55).unwrap();
        assert_eq!(a.pop(0.6), Some((Stream::Speech, R(0.5, 10))));
        assert_eq!(
            a.pop(0.6),
            None,
            "speech may still deliver something before t = 1"
        );
        a.push(Stream::Speech, R(1.5, 11), 0.7).unwrap();
        assert_eq!(a.pop(0.7), Some((Stream::Gaze, R(1.0, 1))));
        assert_eq!(a.pop(0.7), Some((Stream::Speech, R(1.5, 11))));
        // Speech silent: after the lag, gaze goes on alone.
        assert_eq!(a.pop(0.8), None);
        assert_eq!(a.pop(1.21), Some((Stream::Gaze, R(2.0, 2))));
    }

    #[test]
    fn streams_not_heard_from_yet_get_the_lag_to_start() {
        let mut a = Aligner::new(16, 0.5);
        a.push(Stream::Gaze, R(1.0, 1), 0.0).unwrap();
        assert_eq!(a.pop(0.2), None, "the other streams may still start");
        a.push(Stream::Targets, R(0.9, 2), 0.3).unwrap();
        assert_eq!(a.pop(0.3), None, "speech and actions may still start");
        assert_eq!(
            a.pop(0.51),
            Some((Stream::Targets, R(0.9, 2))),
            "until the lag has passed"
        );
        assert_eq!(
            a.pop(0.51),
            None,
            "targets, heard at 0.3, may still send before t = 1"
        );
        assert_eq!(a.pop(0.81), Some((Stream::Gaze, R(1.0, 1))));
    }

    #[test]
    fn a_watermark_releases_without_waiting_out_the_lag() {
        let mut a = Aligner::new(16, 10.0);
        a.push(Stream::Speech, R(0.5, 1), 0.0).unwrap();
        a.advance(Stream::Targets, 5.0, 0.0);
        a.advance(Stream::Actions, 5.0, 0.0);
        a.push(Stream::Gaze, R(1.0, 2), 0.0).unwrap();
        assert_eq!(a.pop(0.0), Some((Stream::Speech, R(0.5, 1))));
        assert_eq!(a.pop(0.0), None, "speech may still send something before t = 1");
        a.advance(Stream::Speech, 0.99, 0.1);
        assert_eq!(a.pop(0.1), None, "complete up to 0.99 is not enough for t = 1");
        a.advance(Stream::Speech, 1.0, 0.1);
        assert_eq!(a.pop(0.1), Some((Stream::Gaze, R(1.0, 2))));
        a.advance(Stream::Speech, 0.5, 0.2);
        assert!(
            a.push(Stream::Speech, R(0.7, 3), 0.2).is_err(),
            "watermarks never go back"
        );
    }

    #[test]
    fn a_record_at_the_same_time_may_still_follow() {
        let mut a = Aligner::new(16, 10.0);
        for s in [Stream::Speech, Stream::Actions] {
            a.advance(s, 5.0, 0.0);
        }
        a.push(Stream::Targets, R(1.0, 1), 0.0).unwrap();
        a.push(Stream::Gaze, R(1.0, 2), 0.0).unwrap();
        assert_eq!(a.pop(0.0), Some((Stream::Targets, R(1.0, 1))));
        assert_eq!(a.pop(0.0), None, "another target at t = 1 may follow");
        a.push(Stream::Targets, R(1.0, 3), 0.0).unwrap();
        assert_eq!(a.pop(0.0), Some((Stream::Targets, R(1.0, 3))));
        a.advance(Stream::Targets, 1.0, 0.0);
        assert_eq!(
            a.pop(0.0),
            Some((Stream::Gaze, R(1.0, 2))),
            "complete through t = 1"
        );
    }

    #[test]
    fn ties_follow_stream_order_and_unseen_streams_do_not_block() {
        let mut a = Aligner::new(16, 10.0);
        a.push(Stream::Gaze, R(1.0, 1), 0.0).unwrap();
        a.push(Stream::Targets, R(1.0, 2), 0.0).unwrap();
        a.push(Stream::Speech, R(1.0, 3), 0.0).unwrap();
        let order: Vec<u32> = a.drain().map(|(_, r)| r.1).collect();
        assert_eq!(order, vec![3, 2, 1]);
    }

    #[test]
    fn refuses_out_of_order_and_overflow_without_losing_queued_records() {
        let mut a = Aligner::new(2, 1.0);
        a.push(Stream::Gaze, R(1.0, 1), 0.0).unwrap();
        assert!(matches!(
            a.push(Stream::Gaze, R(0.5, 2), 0.0),
            Err(AlignError::OutOfOrder { .. })
        ));
        a.push(Stream::Gaze, R(1.5, 3), 0.0).unwrap();
        assert!(matches!(
            a.push(Stream::Gaze, R(2.0, 4), 0.0),
            Err(AlignError::QueueFull { .. })
        ));
        assert_eq!(a.pending(), 2);
        let kept: Vec<u32> = a.drain().map(|(_, r)| r.1).collect();
        assert_eq!(kept, vec![1, 3]);
    }
}
