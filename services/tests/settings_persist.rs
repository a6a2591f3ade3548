//! What the control API set for a user — a forced model — is stored with
//! their calibration: after a restart of the service (here its calibration
//! thread's state, on the same store), the user's fits still use it.

mod common;

use common::simulate;
use gazecal_ipc_types::{ControlOp, ControlRequest, Id, ModelCode};
use gazecal_service::messages::{Inbound, Outbound};
use gazecal_simulator::Scenario;
use std::path::Path;

/// Feeds `recording` to a calibration on the store in `dir`, forcing
/// `force` on `user` right after they join (if any), then closes the store
/// as the service does when it stops; the model of `user`'s last update.
fn session(dir: &Path, recording: &Path, user: Id, force: Option<ModelCode>) -> u32 {
    let mut core = common::calibration_with_store(dir);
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
    core.close_store();
    model.expect("the user's parameters were published")
}

/// The model of p1's last update in a second session after a first in
/// which p1's model was forced to `force` (or not).
fn second_session_model(force: Option<ModelCode>) -> u32 {
    let dir = tempfile::tempdir().unwrap();
    let first = simulate(dir.path(), "first.jsonl", Scenario::Meeting4, 21, 30.0);
    let second = simulate(dir.path(), "second.jsonl", Scenario::Meeting4, 22, 30.0);
    let p1 = Id::new("p1").unwrap();
    let model = session(dir.path(), &first, p1, force);
    if let Some(forced) = force {
        assert_eq!(model, forced.code(), "the force applies in the first session");
    }
    session(dir.path(), &second, p1, None)
}

#[test]
fn a_forced_model_outlasts_a_restart() {
    let automatic = second_session_model(None);
    assert_ne!(automatic, ModelCode::None.code(), "p1 is calibrated");
    // A model the automatic choice did not take, so that only the stored
    // setting explains it.
    let forced = if automatic == ModelCode::LinGaze.code() {
        ModelCode::LinHeadGazeReg
    } else {
        ModelCode::LinGaze
    };
    assert_eq!(
        second_session_model(Some(forced)),
        forced.code(),
        "p1 resumed with the forced model"
    );
}
