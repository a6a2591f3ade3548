//! Control requests waiting for the calibration thread's answer: settings
//! requests for users the IPC thread does not serve, which only the
//! calibration thread can look up (in memory, then in the store). The IPC
//! thread keeps each request's handle (an iceoryx2 `ActiveRequest`) here
//! and answers it when the answer comes back, so a client learns whether
//! the user was kept anywhere. A client's copy of a waiting request (it
//! heard nothing for a while) takes its place, without being done again.

use super::answered::Key;
use gazecal_ipc_types::ControlRequest;

/// Requests that may wait at once: far more than operators ask in the time
/// the calibration thread takes to answer; beyond it, `Busy`.
pub const WAITING: usize = 16;

/// How long a request is waited for: past it, its answer is taken as lost
/// (the calibration thread's ring was full) and a copy is done afresh.
/// Longer than a client's usual wait (5 s) plus a refit.
pub const FORGET_AFTER_NS: u64 = 10_000_000_000;

/// One waiting request.
struct Waiting<H> {
    key: Key,
    /// When it was forwarded to the calibration thread, monotonic ns.
    since_ns: u64,
    /// Its latest copy's handle; `None` once that client stopped listening
    /// (the key stays, so that a copy sent next is still known).
    handle: Option<H>,
}

/// Handles `H` of waiting requests, in the order they came; sized at start,
/// nothing allocated after.
pub struct Awaiting<H> {
    waiting: Vec<Waiting<H>>,
}

impl<H> Awaiting<H> {
    /// Nothing waiting.
    pub fn new() -> Self {
        Awaiting {
            waiting: Vec::with_capacity(WAITING),
        }
    }

    /// Whether another request may wait.
    pub fn has_room(&self) -> bool {
        self.waiting.len() < WAITING
    }

    /// At monotonic `now_ns`: drops the handles whose client stopped
    /// `listening` (each holds one of that client's few request buffers,
    /// `max_active_requests_per_client`), keeping their requests' keys for
    /// a copy, and forgets requests waited for longer than
    /// [`FORGET_AFTER_NS`].
    pub fn release(&mut self, mut listening: impl FnMut(&H) -> bool, now_ns: u64) {
        self.waiting
            .retain(|w| now_ns.saturating_sub(w.since_ns) < FORGET_AFTER_NS);
        for w in &mut self.waiting {
            if w.handle.as_ref().is_some_and(|h| !listening(h)) {
                w.handle = None;
            }
        }
    }

    /// Whether an earlier copy of `request` (same non-zero `request_id`,
    /// op and user) waits: then `request` is kept with it, not done again.
    pub fn has_copy_of(&self, request: &ControlRequest) -> bool {
        request.request_id != 0 && self.waiting.iter().any(|w| w.key == Key::of(request))
    }

    /// Keeps `handle` of `request`, forwarded at `now_ns`, until its answer;
    /// gives it back if there is no room. The handle of a copy replaces the
    /// earlier copy's (which is dropped unanswered): a client listens only
    /// for the answer to the copy it sent last.
    pub fn keep(&mut self, request: &ControlRequest, handle: H, now_ns: u64) -> Result<(), H> {
        let key = Key::of(request);
        if request.request_id != 0 {
            if let Some(w) = self.waiting.iter_mut().find(|w| w.key == key) {
                w.handle = Some(handle);
                return Ok(());
            }
        }
        if !self.has_room() {
            return Err(handle);
        }
        self.waiting.push(Waiting {
            key,
            since_ns: now_ns,
            handle: Some(handle),
        });
        Ok(())
    }

    /// The handle the answer to `request` is for, if its client still
    /// listens: that of the oldest request with its key (requests without an
    /// id cannot be told apart from their copies; each was done, and is
    /// answered, on its own, in order). The request stops waiting.
    pub fn answered(&mut self, request: &ControlRequest) -> Option<H> {
        let key = Key::of(request);
        let i = self.waiting.iter().position(|w| w.key == key)?;
        self.waiting.remove(i).handle
    }
}

impl<H> Default for Awaiting<H> {
    fn default() -> Self {
        Awaiting::new()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use gazecal_ipc_types::{ControlOp, Id};

    fn request(id: u64, user: &str) -> ControlRequest {
        ControlRequest {
            request_id: id,
            user: Id::new(user).unwrap(),
            ..ControlRequest::new(ControlOp::ForceModel)
        }
    }

    #[test]
    fn an_answer_reaches_the_last_copy_of_its_request_and_no_other() {
        let mut awaiting = Awaiting::new();
        awaiting.keep(&request(7, "p1"), "first", 0).unwrap();
        assert!(awaiting.has_copy_of(&request(7, "p1")));
        assert!(!awaiting.has_copy_of(&request(7, "p2")));
        assert!(!awaiting.has_copy_of(&request(8, "p1")));
        awaiting.keep(&request(7, "p1"), "copy", 1).unwrap();
        awaiting.keep(&request(8, "p1"), "other", 2).unwrap();
        assert_eq!(awaiting.waiting.len(), 2, "the copy replaced the first");
        assert_eq!(awaiting.answered(&request(7, "p1")), Some("copy"));
        assert!(!awaiting.has_copy_of(&request(7, "p1")));
        assert_eq!(awaiting.answered(&request(7, "p1")), None);
        assert_eq!(awaiting.answered(&request(8, "p1")), Some("other"));
    }

    #[test]
    fn requests_without_an_id_are_answered_one_by_one_in_order() {
        let mut awaiting = Awaiting::new();
        awaiting.keep(&request(0, "p1"), 1, 0).unwrap();
        awaiting.keep(&request(0, "p1"), 2, 0).unwrap();
        assert!(!awaiting.has_copy_of(&request(0, "p1")));
        assert_eq!(awaiting.answered(&request(0, "p1")), Some(1));
        assert_eq!(awaiting.answered(&request(0, "p1")), Some(2));
        assert_eq!(awaiting.answered(&request(0, "p1")), None);
    }

    /// The Rust client drops its wait for the first copy before it sends the
    /// next: the handle goes, the request is still known, and the next copy
    /// gets the answer.
    #[test]
    fn a_handle_nobody_listens_to_is_dropped_and_its_request_still_known() {
        let mut awaiting = Awaiting::new();
        awaiting.keep(&request(7, "p1"), (7, false), 0).unwrap();
        awaiting.keep(&request(8, "p1"), (8, true), 0).unwrap();
        awaiting.release(|(_, listening)| *listening, 1);
        assert!(awaiting.has_copy_of(&request(7, "p1")), "the key stays");
        assert_eq!(awaiting.answered(&request(7, "p1")), None, "no handle to answer");
        awaiting.keep(&request(9, "p1"), (9, false), 0).unwrap();
        awaiting.release(|(_, listening)| *listening, 1);
        awaiting.keep(&request(9, "p1"), (90, true), 2).unwrap();
        assert_eq!(
            awaiting.answered(&request(9, "p1")),
            Some((90, true)),
            "the copy's"
        );
        assert_eq!(awaiting.answered(&request(8, "p1")), Some((8, true)));
    }

    #[test]
    fn a_request_waited_for_too_long_is_forgotten_and_its_copy_done_afresh() {
        let mut awaiting = Awaiting::new();
        awaiting.keep(&request(7, "p1"), 7, 0).unwrap();
        awaiting.release(|_| true, FORGET_AFTER_NS - 1);
        assert!(awaiting.has_copy_of(&request(7, "p1")));
        awaiting.release(|_| true, FORGET_AFTER_NS);
        assert!(!awaiting.has_copy_of(&request(7, "p1")));
        assert!(awaiting.waiting.is_empty());
    }

    #[test]
    fn beyond_its_room_a_request_is_given_back() {
        let mut awaiting = Awaiting::new();
        for i in 0..WAITING as u64 {
            assert!(awaiting.keep(&request(i + 1, "p1"), i, 0).is_ok());
        }
        assert!(!awaiting.has_room());
        assert_eq!(awaiting.keep(&request(99, "p1"), 99, 0), Err(99));
        // A copy still finds its place.
        assert_eq!(awaiting.keep(&request(1, "p1"), 100, 0), Ok(()));
        assert_eq!(awaiting.waiting.capacity(), WAITING);
    }
}
