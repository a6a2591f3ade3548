//! Records that are not frames (speech, actions) wait here, ordered by
//! time, until the frame loop reaches them. Memory is bounded by the
//! planning look-ahead, not by the session length.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use gazecal_recording::Record;

struct Pending {
    t: f64,
    seq: u64,
    record: Record,
}

impl PartialEq for Pending {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other) == Ordering::Equal
    }
}
impl Eq for Pending {}
impl PartialOrd for Pending {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Pending {
    // Reversed: the heap's top is the earliest (then first pushed) record.
    fn cmp(&self, other: &Self) -> Ordering {
        other.t.total_cmp(&self.t).then(other.seq.cmp(&self.seq))
    }
}

/// A time-ordered queue of future records.
#[derive(Default)]
pub struct EventQueue {
    heap: BinaryHeap<Pending>,
    seq: u64,
    floor: f64,
}

fn set_t(record: &mut Record, value: f64) {
    match record {
        Record::Target { t, .. }
        | Record::TargetGone { t, .. }
        | Record::Gaze { t, .. }
        | Record::Speech { t, .. }
        | Record::Action { t, .. }
        | Record::Truth { t, .. } => *t = value,
    }
}

impl EventQueue {
    /// Queues `record`. A record dated before the last emitted time is
    /// re-dated to it, so the output stays sorted whatever a planner does.
    pub fn push(&mut self, mut record: Record) {
        let t = record.t().max(self.floor);
        set_t(&mut record, t);
        self.seq += 1;
        self.heap.push(Pending {
            t,
            seq: self.seq,
            record,
        });
    }

    /// Pops the earliest record dated at or before `t`.
    pub fn pop_due(&mut self, t: f64) -> Option<Record> {
        if self.heap.peek().is_some_and(|p| p.t <= t) {
            self.heap.pop().map(|p| {
                self.floor = self.floor.max(p.t);
                p.record
            })
        } else {
            None
        }
    }

    /// Declares that everything up to `t` has been emitted.
    pub fn advance_floor(&mut self, t: f64) {
        self.floor = self.floor.max(t);
    }

    /// Number of queued records.
    pub fn len(&self) -> usize {
        self.heap.len()
    }

    /// True when nothing is queued.
    pub fn is_empty(&self) -> bool {
        self.heap.is_empty()
    }
}
