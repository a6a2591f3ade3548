//! A control request for a user who has joined but none of whose frames
//! has passed the calibration thread's alignment yet (an operator forcing a
//! model as soon as someone appears) is done once the first has, not
//! dropped: the IPC thread answered that it is applied.

use crate::common;

use common::simulate;
use gazecal_ipc_types::{ControlOp, ControlRequest, Id, ModelCode};
use gazecal_service::calib::Calibration;
use gazecal_service::messages::{Inbound, Outbound};
use gazecal_service::ServiceConfig;
use gazecal_simulator::Scenario;

/// The model of `user`'s last parameter update when the calibration thread
/// gets `force` (if any) right after `user` joined, and its statistics.
fn last_model(recording: &std::path::Path, user: Id, force: Option<ModelCode>) -> (u32, u64) {
    let mut core = Calibration::new(ServiceConfig::default());
    let mut model = None;
    let mut out = |o: Outbound| {
        if let Outbound::Params { params, .. } = o {
            if params.user == user {
                model = Some(params.model);
            }
        }
    };
    let mut after_join = |joined: Id| match force {
        Some(code) if joined == user => vec![Inbound::Control(ControlRequest {
            user,
            model: code.code(),
            ..ControlRequest::new(ControlOp::ForceModel)
        })],
        _ => Vec::new(),
    };
    common::feed_calibration_with(recording, &mut core, &mut out, true, &mut after_join);
    let deferred = core.stats().controls_deferred;
    (model.expect("p1's parameters were published"), deferred)
}

#[test]
fn a_model_forced_before_the_users_first_frame_is_used() {
    let dir = tempfile::tempdir().unwrap();
    let recording = simulate(dir.path(), "meeting.jsonl", Scenario::Meeting4, 7, 40.0);
    let p1 = Id::new("p1").unwrap();
    let (automatic, _) = last_model(&recording, p1, None);
    assert_ne!(automatic, ModelCode::None.code(), "p1 is calibrated");
    // A model the automatic choice did not take, so that only the force explains it.
    let forced = if automatic == ModelCode::LinGaze.code() {
        ModelCode::LinHeadGazeReg
    } else {
        ModelCode::LinGaze
    };
    let (model, deferred) = last_model(&recording, p1, Some(forced));
    assert_eq!(deferred, 1, "the request waited for p1's first frame");
    assert_eq!(model, forced.code(), "p1's fits use the forced model");
}
