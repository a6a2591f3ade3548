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

/// Handles `H` of waiting requests, in the order they came; sized at start,
/// nothing allocated after.
pub struct Awaiting<H> {
    waiting: Vec<(Key, H)>,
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

    /// Drops the handles `keep` refuses (whose client stopped listening).
    pub fn retain(&mut self, mut keep: impl FnMut(&H) -> bool) {
        self.waiting.retain(|(_, handle)| keep(handle));
    }

    /// Whether an earlier copy of `request` (same non-zero `request_id`,
    /// op and user) waits: then `request` is kept with it, not done again.
    pub fn has_copy_of(&self, request: &ControlRequest) -> bool {
        request.request_id != 0 && self.waiting.iter().any(|(key, _)| *key == Key::of(request))
    }

    /// Keeps `handle` of `request` until its answer; gives it back if there
    /// is no room. The handle of a copy replaces the earlier copy's (which
    /// is dropped unanswered): a client listens only for the answer to the
    /// copy it sent last, and each handle held keeps one of the client's
    /// few request buffers (`max_active_requests_per_client`).
    pub fn keep(&mut self, request: &ControlRequest, handle: H) -> Result<(), H> {
        let key = Key::of(request);
        if request.request_id != 0 {
            if let Some(entry) = self.waiting.iter_mut().find(|(k, _)| *k == key) {
                entry.1 = handle;
                return Ok(());
            }
        }
        if !self.has_room() {
            return Err(handle);
        }
        self.waiting.push((key, handle));
        Ok(())
    }

    /// The handle the answer to `request` is for, if it still waits: the
    /// oldest of that request (requests without an id cannot be told apart
    /// from their copies; each was done, and is answered, on its own, in
    /// order).
    pub fn answered(&mut self, request: &ControlRequest) -> Option<H> {
        let key = Key::of(request);
        let i = self.waiting.iter().position(|(k, _)| *k == key)?;
        Some(self.waiting.remove(i).1)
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
        awaiting.keep(&request(7, "p1"), "first").unwrap();
        assert!(awaiting.has_copy_of(&request(7, "p1")));
        assert!(!awaiting.has_copy_of(&request(7, "p2")));
        assert!(!awaiting.has_copy_of(&request(8, "p1")));
        awaiting.keep(&request(7, "p1"), "copy").unwrap();
        awaiting.keep(&request(8, "p1"), "other").unwrap();
        assert_eq!(awaiting.waiting.len(), 2, "the copy replaced the first");
        assert_eq!(awaiting.answered(&request(7, "p1")), Some("copy"));
        assert!(!awaiting.has_copy_of(&request(7, "p1")));
        assert_eq!(awaiting.answered(&request(7, "p1")), None);
        assert_eq!(awaiting.answered(&request(8, "p1")), Some("other"));
    }

    #[test]
    fn requests_without_an_id_are_answered_one_by_one_in_order() {
        let mut awaiting = Awaiting::new();
        awaiting.keep(&request(0, "p1"), 1).unwrap();
        awaiting.keep(&request(0, "p1"), 2).unwrap();
        assert!(!awaiting.has_copy_of(&request(0, "p1")));
        assert_eq!(awaiting.answered(&request(0, "p1")), Some(1));
        assert_eq!(awaiting.answered(&request(0, "p1")), Some(2));
        assert_eq!(awaiting.answered(&request(0, "p1")), None);
    }

    #[test]
    fn handles_whose_client_stopped_listening_are_dropped() {
        let mut awaiting = Awaiting::new();
        for (id, live) in [(1, true), (2, false), (3, true)] {
            awaiting.keep(&request(id, "p1"), (id, live)).unwrap();
        }
        awaiting.retain(|(_, live)| *live);
        assert_eq!(awaiting.answered(&request(2, "p1")), None);
        assert_eq!(awaiting.answered(&request(1, "p1")), Some((1, true)));
        assert_eq!(awaiting.answered(&request(3, "p1")), Some((3, true)));
    }

    #[test]
    fn beyond_its_room_a_request_is_given_back() {
        let mut awaiting = Awaiting::new();
        for i in 0..WAITING as u64 {
            assert!(awaiting.keep(&request(i + 1, "p1"), i).is_ok());
        }
        assert!(!awaiting.has_room());
        assert_eq!(awaiting.keep(&request(99, "p1"), 99), Err(99));
        // A copy still finds its place.
        assert_eq!(awaiting.keep(&request(1, "p1"), 100), Ok(()));
        assert_eq!(awaiting.waiting.capacity(), WAITING);
    }
}
