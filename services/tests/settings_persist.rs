//! What the control API set for a user — a forced model — is stored with
//! their calibration: after a restart of the service (here its calibration
//! thread's state, on the same store), the user's fits still use it.

mod common;

use common::simulate;
use gazecal_engine::ModelKind;
use gazecal_ipc_types::{ControlOp, ControlRequest, Id, ModelCode};
use gazecal_service::messages::{Inbound, Outbound};
use gazecal_service::store::{Store, StoredModelChoice, StoredSettings};
use gazecal_simulator::Scenario;
use std::path::Path;

/// Feeds `recording` to a calibration on the store in `dir`, forcing
/// `force` on `user` right after they join (if any), then closes the store
/// as the service does when it stops; the model of `user`'s last update,
/// and how many of their updates came from fits in this session.
fn session(dir: &Path, recording: &Path, user: Id, force: Option<ModelCode>) -> (u32, usize) {
    let mut core = common::calibration_with_store(dir);
    let mut updates = Vec::new();
    let mut out = |o: Outbound| {
        if let Outbound::Params { params, .. } = o {
            if params.user == user {
                updates.push(params);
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
    let last = updates.last().expect("the user's parameters were published");
    // The first update is the model they joined with.
    let fits = updates
        .iter()
        .filter(|p| p.generation > updates[0].generation)
        .count();
    (last.model, fits)
}

/// The model of p1's last update in a second session after a first in
/// which p1's model was forced to `force` (or not).
fn second_session_model(force: Option<(ModelCode, ModelKind)>) -> u32 {
    let dir = tempfile::tempdir().unwrap();
    let first = simulate(dir.path(), "first.jsonl", Scenario::Meeting4, 21, 30.0);
    let second = simulate(dir.path(), "second.jsonl", Scenario::Meeting4, 22, 30.0);
    let p1 = Id::new("p1").unwrap();
    let (model, _) = session(dir.path(), &first, p1, force.map(|(code, _)| code));
    let stored = Store::open_read_only(&dir.path().join("store.sqlite"))
        .unwrap()
        .load("p1")
        .unwrap()
        .expect("p1 is stored");
    match force {
        Some((code, kind)) => {
            assert_eq!(model, code.code(), "the force applies in the first session");
            let settings = StoredSettings {
                model: Some(StoredModelChoice::Fixed(kind)),
                refit: None,
            };
            assert_eq!(stored.settings, Some(settings), "stored with p1");
        }
        None => assert_eq!(stored.settings, None),
    }
    let (model, fits) = session(dir.path(), &second, p1, None);
    assert!(fits > 0, "p1 was refitted in the second session");
    model
}

#[test]
fn a_forced_model_outlasts_a_restart() {
    let automatic = second_session_model(None);
    assert_ne!(automatic, ModelCode::None.code(), "p1 is calibrated");
    // A model the automatic choice did not take, so that only the stored
    // setting explains it.
    let forced = if automatic == ModelCode::LinGaze.code() {
        (ModelCode::LinHeadGazeReg, ModelKind::LinHeadGazeReg)
    } else {
        (ModelCode::LinGaze, ModelKind::LinGaze)
    };
    assert_eq!(
        second_session_model(Some(forced)),
        forced.0.code(),
        "p1's refits after the restart use the forced model"
    );
}
