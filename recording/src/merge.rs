//! k-way merge of several time-sorted record streams into one.
//!
//! Used to turn several per-subject idiap-txt conversions into one
//! recording. Each subject's world frame is then its own HCS, so a merged
//! recording only makes sense for per-user processing and scoring; the
//! converter keeps the subjects apart by prefixing target ids with the
//! subject id (`<subject>/<target>`).

use std::cmp::{Ordering, Reverse};
use std::collections::BinaryHeap;

use crate::record::Record;

/// Heap key: earliest `t` first, then the lowest stream index, so that all
/// records of one stream at a given `t` stay together and in their order
/// (a target before the truth naming it, a gaze before its truth).
#[derive(Debug, Clone, Copy)]
struct Key {
    t: f64,
    stream: usize,
}

impl PartialEq for Key {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other) == Ordering::Equal
    }
}

impl Eq for Key {}

impl PartialOrd for Key {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for Key {
    fn cmp(&self, other: &Self) -> Ordering {
        self.t.total_cmp(&other.t).then(self.stream.cmp(&other.stream))
    }
}

/// The iterator returned by [`merge_by_time`].
pub struct MergeByTime<I, E> {
    streams: Vec<I>,
    heads: Vec<Option<Record>>,
    heap: BinaryHeap<Reverse<Key>>,
    pending_error: Option<E>,
    started: bool,
    done: bool,
}

/// Merges streams that are each sorted by `t` into one sorted stream.
///
/// Ties in `t` are broken by stream order (all of the first stream's records
/// at that `t`, then the second's, ...), and a stream's own order is kept.
/// The first error of any stream is yielded in place and ends the merge.
/// The inputs' order is not checked here; a [`RecordingWriter`](crate::RecordingWriter)
/// checks the output.
pub fn merge_by_time<I, E>(streams: Vec<I>) -> MergeByTime<I, E>
where
    I: Iterator<Item = Result<Record, E>>,
{
    let heads = streams.iter().map(|_| None).collect();
    MergeByTime {
        streams,
        heads,
        heap: BinaryHeap::new(),
        pending_error: None,
        started: false,
        done: false,
    }
}

impl<I, E> MergeByTime<I, E>
where
    I: Iterator<Item = Result<Record, E>>,
{
    /// Pulls the next record of stream `index` into its head slot.
    fn refill(&mut self, index: usize) {
        match self.streams[index].next() {
            Some(Ok(record)) => {
                self.heap.push(Reverse(Key {
                    t: record.t(),
                    stream: index,
                }));
                self.heads[index] = Some(record);
            }
            Some(Err(e)) if self.pending_error.is_none() => self.pending_error = Some(e),
            Some(Err(_)) | None => {}
        }
    }
}

impl<I, E> Iterator for MergeByTime<I, E>
where
    I: Iterator<Item = Result<Record, E>>,
{
    type Item = Result<Record, E>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.done {
            return None;
        }
        if !self.started {
            self.started = true;
            for index in 0..self.streams.len() {
                self.refill(index);
            }
        }
        if let Some(e) = self.pending_error.take() {
            self.done = true;
            return Some(Err(e));
        }
        let Reverse(key) = self.heap.pop()?;
        let record = self.heads[key.stream].take();
        self.refill(key.stream);
        record.map(Ok)
    }
}
