//! A client that heard no answer sends a copy of its request (the same
//! `request_id`): the IPC thread answers a copy of a reset or delete it has
//! done with its first answer and does not do it again, which would erase
//! what the user's frames taught the service in between. A request refused
//! as busy was not done, so its copy is; id 0 (no id chosen) is never
//! taken for a copy.

use crate::common;

use gazecal_ipc_types::{monotonic_ns, ControlOp, ControlRequest, Id, Status};
use gazecal_service::hot::{HotState, KnownParams};
use gazecal_service::messages::Inbound;
use gazecal_service::ServiceConfig;

#[test]
fn a_copy_of_a_reset_or_delete_done_is_answered_not_done_again() {
    let config = ServiceConfig::default();
    let (mut to_calib, mut from_hot) = rtrb::RingBuffer::new(8);
    let mut state = HotState::new(&config, KnownParams::new(), &mut to_calib);
    let p1 = Id::new("p1").unwrap();
    state.frame(common::still_frame(p1, 0.0, 1), monotonic_ns(), 0.0);
    let mut controls_forwarded = || {
        let mut n = 0;
        while let Ok(message) = from_hot.pop() {
            n += usize::from(matches!(message, Inbound::Control(_)));
        }
        n
    };
    let _ = controls_forwarded();
    let request = |op, request_id| ControlRequest {
        request_id,
        user: p1,
        ..ControlRequest::new(op)
    };

    for op in [ControlOp::ResetUser, ControlOp::DeleteUser] {
        let first = state.answer(&request(op, 42), true).now().unwrap();
        assert_eq!(first.status(), Ok(Status::Ok), "{op:?}");
        let copy = state.answer(&request(op, 42), true).now().unwrap();
        assert_eq!(copy, first, "{op:?}: the copy gets the first answer");
        assert_eq!(controls_forwarded(), 1, "{op:?} done once");
        assert_eq!(
            state.answer(&request(op, 43), true).now().unwrap().status(),
            Ok(Status::Ok)
        );
        assert_eq!(controls_forwarded(), 1, "{op:?}: another id is another request");
        state.answer(&request(op, 0), true).now().unwrap();
        state.answer(&request(op, 0), true).now().unwrap();
        assert_eq!(controls_forwarded(), 2, "{op:?}: id 0 is no copy");
    }
    // The same id for another user is another request.
    let p2 = Id::new("p2").unwrap();
    state.frame(common::still_frame(p2, 0.1, 1), monotonic_ns(), 0.1);
    let _ = controls_forwarded();
    let other = ControlRequest {
        user: p2,
        ..request(ControlOp::ResetUser, 42)
    };
    assert_eq!(state.answer(&other, true).now().unwrap().status(), Ok(Status::Ok));
    assert_eq!(controls_forwarded(), 1);

    // Busy: nothing was done, so the copy is done.
    for k in 0..8 {
        state
            .answer(&request(ControlOp::ResetUser, 100 + k), true)
            .now()
            .unwrap();
    }
    let busy = state
        .answer(&request(ControlOp::ResetUser, 60), true)
        .now()
        .unwrap();
    assert_eq!(busy.status(), Ok(Status::Busy));
    assert_eq!(controls_forwarded(), 8);
    let copy = state
        .answer(&request(ControlOp::ResetUser, 60), true)
        .now()
        .unwrap();
    assert_eq!(copy.status(), Ok(Status::Ok));
    assert_eq!(controls_forwarded(), 1, "done when there was room");
}
