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
//! deterministic: speech, actions, targets, then gaze frames.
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
    /// Latest session time seen on this stream.
    last_t: Option<f64>,
    /// Wall time (seconds, caller's clock) of the latest arrival.
    last_arrival: Option<f64>,
}

/// Per-stream queues released in time order (see the module doc).
#[derive(Debug, Clone)]
pub struct Aligner<T> {
    queues: [Queue<T>; STREAMS],
    capacity: usize,
    max_lag: f64,
}

impl<T: Timed> Aligner<T> {
    /// Queues of `capacity` records each; a silent stream stops holding the
    /// others back after `max_lag` seconds of wall time.
    pub fn new(capacity: usize, max_lag: f64) -> Self {
        let queue = || Queue {
            records: VecDeque::with_capacity(capacity),
            last_t: None,
            last_arrival: None,
        };
        Aligner {
            queues: [queue(), queue(), queue(), queue()],
            capacity: capacity.max(1),
            max_lag,
        }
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
        queue.last_t = Some(t);
        queue.last_arrival = Some(now);
        queue.records.push_back(record);
        Ok(())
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
        let blocked = self.queues.iter().enumerate().any(|(i, q)| {
            i != index
                && q.records.is_empty()
                && q.last_t.is_none_or(|last| last < t)
                && q.last_arrival
                    .is_some_and(|arrival| now - arrival <= self.max_lag)
        });
        if blocked {
            return None;
        }
        let record = self.queues[index].records.pop_front()?;
        Some((Stream::ALL[index], record))
    }

    /// Releases everything, in time order, regardless of lag (at shutdown
    /// or end of a replay).
    pub fn drain(&mut self) -> impl Iterator<Item = (Stream, T)> + '_ {
        std::iter::from_fn(move || self.pop(f64::INFINITY))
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
        // Speech has been seen but only up to 0.5: frame 1.0 must wait.
        a.push(Stream::Speech, R(0.5, 10), 0.0).unwrap();
        assert_eq!(a.pop(0.1), Some((Stream::Speech, R(0.5, 10))));
        assert_eq!(
            a.pop(0.1),
            None,
            "speech may still deliver something before t = 1"
        );
        a.push(Stream::Speech, R(1.5, 11), 0.2).unwrap();
        assert_eq!(a.pop(0.2), Some((Stream::Gaze, R(1.0, 1))));
        assert_eq!(a.pop(0.2), Some((Stream::Speech, R(1.5, 11))));
        // Speech silent: after the lag, gaze goes on alone.
        assert_eq!(a.pop(0.3), None);
        assert_eq!(a.pop(0.71), Some((Stream::Gaze, R(2.0, 2))));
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
