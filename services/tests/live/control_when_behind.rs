//! A control request that changes calibration state while the calibration
//! thread's queue is full is refused as busy and changes nothing — a
//! delete is not half-done (forgotten by the IPC thread, kept by the
//! calibration) — and done once the queue has room.

use crate::common;

use gazecal_ipc_types::{
    monotonic_ns, ControlOp, ControlRequest, Id, ModelCode, ModelParams, Status, CORRECTED_FLAG_CALIBRATED,
};
use gazecal_service::hot::{HotState, KnownParams};
use gazecal_service::messages::Inbound;
use gazecal_service::ServiceConfig;

/// A stored model for `user` (what the service loads from its store).
fn stored(user: Id) -> ModelParams {
    let mut p = ModelParams::identity(user);
    p.model = ModelCode::LinGaze.code();
    p.sample_count = 80;
    p.generation = 3;
    p.set_rows([[1.1, 0.0, 0.0, 0.0, 0.02], [0.0, 0.9, 0.0, 0.0, -0.01]]);
    p
}

fn request(op: ControlOp, user: Id) -> ControlRequest {
    ControlRequest {
        user,
        ..ControlRequest::new(op)
    }
}

#[test]
fn writes_are_refused_while_the_calibration_queue_is_full_and_change_nothing() {
    let config = ServiceConfig::default();
    let (served, kept, fresh) = (
        Id::new("served").unwrap(),
        Id::new("kept").unwrap(),
        Id::new("fresh").unwrap(),
    );
    let mut known = KnownParams::new();
    known.insert(*kept.as_bytes(), stored(kept));
    known.insert(*fresh.as_bytes(), stored(fresh));
    let (mut to_calib, mut from_hot) = rtrb::RingBuffer::new(8);
    let mut state = HotState::new(&config, known, &mut to_calib);
    state.set_watched(true);
    let mut sequence = 0;
    let mut t = 1.0;
    let mut frame = |state: &mut HotState, user: Id| {
        sequence += 1;
        t += 1.0 / 30.0;
        state.frame(common::still_frame(user, t, sequence), monotonic_ns(), t)
    };
    // Frames fill the queue; they are served all the same.
    for _ in 0..20 {
        assert!(frame(&mut state, served).is_some());
    }
    let lost = state.stats().ring_full;
    assert!(lost > 0, "the queue is full");

    for op in [
        ControlOp::ResetUser,
        ControlOp::ForceModel,
        ControlOp::SetRefitPolicy,
        ControlOp::DeleteUser,
    ] {
        let who = if op == ControlOp::DeleteUser { kept } else { served };
        let response = state.answer(&request(op, who), true).now().unwrap();
        assert_eq!(
            response.status(),
            Ok(Status::Busy),
            "{op:?} while the queue is full"
        );
    }
    assert_eq!(
        state.stats().ring_full,
        lost,
        "a refused write is not counted as a lost message"
    );
    let queued = std::iter::from_fn(|| from_hot.pop().ok()).collect::<Vec<_>>();
    assert!(
        !queued.iter().any(|m| matches!(m, Inbound::Control(_))),
        "no refused request reached the calibration thread"
    );

    // With room again: the refused delete changed nothing (the stored
    // model is served when the user comes), and a delete now is done.
    let first = frame(&mut state, kept).unwrap();
    assert_ne!(
        first.flags & CORRECTED_FLAG_CALIBRATED,
        0,
        "kept is served its stored model"
    );
    assert_eq!(first.params_generation, 3);
    let response = state
        .answer(&request(ControlOp::DeleteUser, fresh), true)
        .now()
        .unwrap();
    assert_eq!(response.status(), Ok(Status::Ok));
    let first = frame(&mut state, fresh).unwrap();
    assert_eq!(
        first.flags & CORRECTED_FLAG_CALIBRATED,
        0,
        "fresh was forgotten: served uncalibrated"
    );
    let queued = std::iter::from_fn(|| from_hot.pop().ok()).collect::<Vec<_>>();
    let deletes: Vec<Id> = queued
        .iter()
        .filter_map(|m| match m {
            Inbound::Control(r) if r.op() == Ok(ControlOp::DeleteUser) => Some(r.user),
            _ => None,
        })
        .collect();
    assert_eq!(
        deletes,
        [fresh],
        "the calibration thread is told of the delete that was done"
    );
}
