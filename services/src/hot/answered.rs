//! The last answers to control requests that must not be done twice
//! (`ResetUser`, `DeleteUser`: done again, they would erase what the user's
//! frames taught the service in between), by request id. A client that
//! heard nothing sends the same request again with the same `request_id`
//! (`gazecal_clients::control::ControlClient::ask`); the IPC thread then
//! answers it as the first time instead of doing it again.

use gazecal_ipc_types::{ControlRequest, ControlResponse};

/// Answers remembered: far more than a client's resends of one request
/// (one every 200 ms) while other clients ask between them.
pub const REMEMBERED: usize = 64;

/// A ring of the last [`REMEMBERED`] answers done, with their requests;
/// sized at start, nothing allocated after.
pub struct Answered {
    entries: Vec<(ControlRequest, ControlResponse)>,
    /// Where the next answer goes once the ring is full.
    next: usize,
}

impl Answered {
    /// Nothing remembered yet.
    pub fn new() -> Self {
        Answered {
            entries: Vec::with_capacity(REMEMBERED),
            next: 0,
        }
    }

    /// The answer given to an earlier copy of `request`: the same non-zero
    /// `request_id`, op and user (a request id 0 is never matched: the
    /// client chose none).
    pub fn get(&self, request: &ControlRequest) -> Option<ControlResponse> {
        if request.request_id == 0 {
            return None;
        }
        self.entries
            .iter()
            .find(|(r, _)| r.request_id == request.request_id && r.op == request.op && r.user == request.user)
            .map(|(_, answer)| *answer)
    }

    /// Remembers `answer`, given to `request` (which was done).
    pub fn remember(&mut self, request: &ControlRequest, answer: &ControlResponse) {
        if request.request_id == 0 {
            return;
        }
        if self.entries.len() < REMEMBERED {
            self.entries.push((*request, *answer));
        } else {
            self.entries[self.next] = (*request, *answer);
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
    use gazecal_ipc_types::{ControlOp, Id, Status};

    fn reset(id: u64, user: &str) -> ControlRequest {
        ControlRequest {
            request_id: id,
            user: Id::new(user).unwrap(),
            ..ControlRequest::new(ControlOp::ResetUser)
        }
    }

    #[test]
    fn a_copy_is_found_until_it_is_pushed_out() {
        let mut answered = Answered::new();
        let first = reset(7, "p1");
        let answer = ControlResponse::reply(&first, Status::Ok);
        answered.remember(&first, &answer);
        assert_eq!(answered.get(&first), Some(answer));
        // Another id, user or op is another request.
        assert_eq!(answered.get(&reset(8, "p1")), None);
        assert_eq!(answered.get(&reset(7, "p2")), None);
        let delete = ControlRequest {
            op: ControlOp::DeleteUser.code(),
            ..first
        };
        assert_eq!(answered.get(&delete), None);
        // Id 0 is never remembered.
        answered.remember(&reset(0, "p1"), &answer);
        assert_eq!(answered.get(&reset(0, "p1")), None);
        // REMEMBERED later answers push the first out, one by one.
        for k in 0..REMEMBERED as u64 {
            assert!(answered.get(&first).is_some(), "still there after {k}");
            let later = reset(100 + k, "p3");
            answered.remember(&later, &ControlResponse::reply(&later, Status::Ok));
        }
        assert_eq!(answered.get(&first), None);
        assert!(answered.get(&reset(100 + REMEMBERED as u64 - 1, "p3")).is_some());
    }
}
