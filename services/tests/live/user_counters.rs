//! `GetUser` tells what one user sent since they joined: frames admitted
//! and frames refused per reason, apart from every other user's, so that
//! one person's misbehaving estimator can be told apart; a user who leaves
//! and comes back starts counting afresh, and a frame refused before its
//! user had a slot (over capacity) is nobody's.

use crate::common;

use gazecal_ipc_types::{
    monotonic_ns, ControlOp, ControlRequest, ControlResponse, GazeFrame, Id, RejectReason, Status,
};
use gazecal_service::hot::{HotState, KnownParams};
use gazecal_service::ServiceConfig;

fn get(state: &mut HotState<'_>, user: Id) -> ControlResponse {
    let answer = state
        .answer(
            &ControlRequest {
                user,
                ..ControlRequest::new(ControlOp::GetUser)
            },
            true,
        )
        .now()
        .unwrap();
    assert_eq!(answer.status(), Ok(Status::Ok), "{user} is served");
    answer
}

/// The non-zero refusal counts of an answer, by reason.
fn refused(answer: &ControlResponse) -> Vec<(RejectReason, u64)> {
    RejectReason::ALL
        .iter()
        .map(|&r| (r, answer.rejected(r)))
        .filter(|&(_, n)| n > 0)
        .collect()
}

#[test]
fn get_user_counts_each_users_frames_since_they_joined() {
    let config = ServiceConfig {
        capacity: 2,
        idle_timeout_s: 1.0,
        ..Default::default()
    };
    let (mut to_calib, _from_hot) = rtrb::RingBuffer::new(4096);
    let mut state = HotState::new(&config, KnownParams::new(), &mut to_calib);
    state.set_watched(true);
    let (p1, p2, p3) = (
        Id::new("p1").unwrap(),
        Id::new("p2").unwrap(),
        Id::new("p3").unwrap(),
    );
    let send = |state: &mut HotState<'_>, frame: GazeFrame, now: f64| {
        state.frame(frame, monotonic_ns(), now).is_some()
    };

    for k in 0..5u64 {
        let t = k as f64 / 30.0;
        assert!(send(&mut state, common::still_frame(p1, t, k + 1), t));
        if k < 3 {
            assert!(send(&mut state, common::still_frame(p2, t, k + 1), t));
        }
    }
    // p1 sends frame 5 again, a frame with a NaN gaze (refused by
    // validation) and one far ahead of the session (by the session clock,
    // both before the user's slot is looked up).
    assert!(!send(&mut state, common::still_frame(p1, 4.0 / 30.0, 5), 0.2));
    let mut bad = common::still_frame(p1, 5.0 / 30.0, 6);
    bad.gaze[0] = f64::NAN;
    assert!(!send(&mut state, bad, 0.2));
    assert!(!send(&mut state, common::still_frame(p1, 1e5, 7), 0.2));
    // p3 finds every slot taken.
    assert!(!send(&mut state, common::still_frame(p3, 0.2, 1), 0.2));

    let one = get(&mut state, p1);
    assert_eq!(one.received, 5, "p1's admitted frames");
    assert_eq!(
        refused(&one),
        [
            (RejectReason::NonFinite, 1),
            (RejectReason::TooFarFuture, 1),
            (RejectReason::Duplicate, 1)
        ],
        "p1's refusals"
    );
    let two = get(&mut state, p2);
    assert_eq!((two.received, refused(&two)), (3, vec![]), "p2 is counted apart");
    let stats = state
        .answer(&ControlRequest::new(ControlOp::Stats), true)
        .now()
        .unwrap();
    assert_eq!(
        stats.rejected(RejectReason::OverCapacity),
        1,
        "p3's refusal is the service's"
    );
    assert_eq!(
        RejectReason::ALL.iter().map(|&r| stats.rejected(r)).sum::<u64>(),
        4,
        "every refusal counted once in the service's totals"
    );

    // Everyone expires; p1 comes back and counts from zero.
    state.expire_idle(10.0);
    assert!(send(&mut state, common::still_frame(p1, 1.0, 1), 10.1));
    let back = get(&mut state, p1);
    assert_eq!((back.received, refused(&back)), (1, vec![]), "a new visit");
}
