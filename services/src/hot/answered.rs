//! The last answers to control requests that must not be done twice
//! (`ResetUser`, `DeleteUser`: done again, they would erase what the user's
//! frames taught the service in between), by request id. A client that
//! heard nothing sends the same request again with the same `request_id`
//! (`gazecal_clients::control::ControlClient::ask`); the IPC thread then
//! answers it as the first time instead of doing it again.

use gazecal_ipc_types::{ControlRequest, Id};

/// Requests remembered: far more than a client's copies of one request
/// (one every 200 ms) while other clients ask between them.
pub const REMEMBERED: usize = 64;

/// What identifies a request and its copies (also of requests waiting for
/// the calibration thread's answer, `super::awaiting`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct Key {
    request_id: u64,
    op: u32,
    user: Id,
}

impl Key {
    pub(super) fn of(request: &ControlRequest) -> Key {
        Key {
            request_id: request.request_id,
            op: request.op,
            user: request.user,
        }
    }
}

/// A ring of the last [`REMEMBERED`] requests done (answered Ok: the answer
/// of a done reset or delete is always the same, so it is made again, not
/// stored); sized at start, nothing allocated after. In memory only: a copy
/// that reaches a restarted service is done again.
pub struct Answered {
    done: Vec<Key>,
    /// Where the next request goes once the ring is full.
    next: usize,
}

impl Answered {
    /// Nothing remembered yet.
    pub fn new() -> Self {
        Answered {
            done: Vec::with_capacity(REMEMBERED),
            next: 0,
        }
    }

    /// Whether an earlier copy of `request` was done: the same non-zero
    /// `request_id`, op and user (a request id 0 is never matched: the
    /// client chose none).
    pub fn was_done(&self, request: &ControlRequest) -> bool {
        request.request_id != 0 && self.done.contains(&Key::of(request))
    }

    /// Remembers that `request` was done.
    pub fn remember(&mut self, request: &ControlRequest) {
        if request.request_id == 0 {
            return;
        }
        if self.done.len() < REMEMBERED {
            self.done.push(Key::of(request));
        } else {
            self.done[self.next] = Key::of(request);
            self.next = (self.next + 1) % REMEMBERED;
        }
    }
}

impl Default for Answered {
    fn default() -> Self {
        Answered::new()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use gazecal_ipc_types::ControlOp;

    fn reset(id: u64, user: &str) -> ControlRequest {
        ControlRequest {
            request_id: id,
            user: Id::new(user).unwrap(),
            ..ControlRequest::new(ControlOp::ResetUser)
        }
    }

    #[test]
    fn a_copy_is_found_until_it_is_pushed_out_oldest_first() {
        let mut answered = Answered::new();
        let first = reset(7, "p1");
        answered.remember(&first);
        assert!(answered.was_done(&first));
        // Another id, user or op is another request.
        assert!(!answered.was_done(&reset(8, "p1")));
        assert!(!answered.was_done(&reset(7, "p2")));
        let delete = ControlRequest {
            op: ControlOp::DeleteUser.code(),
            ..first
        };
        assert!(!answered.was_done(&delete));
        // Id 0 is never remembered.
        answered.remember(&reset(0, "p1"));
        assert!(!answered.was_done(&reset(0, "p1")));
        // Later requests push the earliest out, one by one: after 2 ×
        // REMEMBERED more, exactly the last REMEMBERED are there.
        let n = REMEMBERED as u64;
        for k in 0..2 * n {
            assert_eq!(answered.was_done(&first), k < n, "after {k} more");
            answered.remember(&reset(100 + k, "p3"));
        }
        for k in 0..2 * n {
            assert_eq!(answered.was_done(&reset(100 + k, "p3")), k >= n, "request {k}");
        }
    }
}
