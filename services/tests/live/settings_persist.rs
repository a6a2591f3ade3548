//! What the control API set for a user — a forced model, a refit policy —
//! is stored with their calibration: after a restart of the service (here
//! its calibration thread's state, on the same store), the user's fits
//! still use it; a reset keeps it, a delete drops it, and requests for a
//! user are done in the order they came (also while they wait for the
//! user's first frame).

use crate::common;

use common::simulate;
use gazecal_engine::ModelKind;
use gazecal_ipc_types::{ControlOp, ControlRequest, Id, ModelCode, ModelParams, Status};
use gazecal_service::messages::{Inbound, Outbound};
use gazecal_service::registry::SlotRef;
use gazecal_service::store::{Store, StoredModelChoice, StoredRefit, StoredSettings, StoredUser};
use gazecal_simulator::Scenario;
use std::path::Path;

/// Feeds `recording` to a calibration on the store in `dir`, handing it
/// `requests` (for `user`) right after `user` joins, then closes the store
/// as the service does when it stops; the model of `user`'s last update,
/// and how many of their updates came from fits in this session.
fn session(dir: &Path, recording: &Path, user: Id, requests: &[ControlRequest]) -> (u32, usize) {
    let mut core = common::calibration_with_store(dir);
    let mut updates = Vec::new();
    let mut out = |o: Outbound| {
        if let Outbound::Params { params, .. } = o {
            if params.user == user {
                updates.push(params);
            }
        }
    };
    let mut after_join = |joined: Id| match joined == user {
        true => requests.iter().map(|r| Inbound::Control(*r)).collect(),
        false => Vec::new(),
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

/// A request that forces `user`'s model to `code`.
fn forcing(user: Id, code: ModelCode) -> ControlRequest {
    ControlRequest {
        user,
        model: code.code(),
        ..ControlRequest::new(ControlOp::ForceModel)
    }
}

/// The settings stored with `user` in the store in `dir`.
fn stored_settings(dir: &Path, user: &str) -> Option<StoredSettings> {
    Store::open_read_only(&dir.join("store.sqlite"))
        .unwrap()
        .load(user)
        .unwrap()
        .expect("the user is stored")
        .settings
}

/// The model of p1's last update in a second session after a first in
/// which p1's model was forced to `force` (or not).
fn second_session_model(force: Option<(ModelCode, ModelKind)>) -> u32 {
    let dir = tempfile::tempdir().unwrap();
    let first = simulate(dir.path(), "first.jsonl", Scenario::Meeting4, 21, 30.0);
    let second = simulate(dir.path(), "second.jsonl", Scenario::Meeting4, 22, 30.0);
    let p1 = Id::new("p1").unwrap();
    let requests: Vec<ControlRequest> = force.iter().map(|(code, _)| forcing(p1, *code)).collect();
    let (model, _) = session(dir.path(), &first, p1, &requests);
    let stored = stored_settings(dir.path(), "p1");
    match force {
        Some((code, kind)) => {
            assert_eq!(model, code.code(), "the force applies in the first session");
            let settings = StoredSettings {
                model: Some(StoredModelChoice::Fixed(kind)),
                refit: None,
            };
            assert_eq!(stored, Some(settings), "stored with p1");
        }
        None => assert_eq!(stored, None),
    }
    let (model, fits) = session(dir.path(), &second, p1, &[]);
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

/// A refit policy is stored too, and kept by a reset and across a session
/// that does not touch it; a delete drops what was set before it.
#[test]
fn a_reset_keeps_the_settings_and_a_delete_drops_them() {
    let dir = tempfile::tempdir().unwrap();
    let first = simulate(dir.path(), "first.jsonl", Scenario::Meeting4, 23, 20.0);
    let second = simulate(dir.path(), "second.jsonl", Scenario::Meeting4, 24, 20.0);
    let p1 = Id::new("p1").unwrap();
    let request = |op| ControlRequest {
        user: p1,
        ..ControlRequest::new(op)
    };
    let every_sample = ControlRequest {
        refit_every_samples: 1,
        ..request(ControlOp::SetRefitPolicy)
    };
    session(
        dir.path(),
        &first,
        p1,
        &[every_sample, request(ControlOp::ResetUser)],
    );
    let expected = Some(StoredSettings {
        model: None,
        refit: Some(StoredRefit {
            every_samples: Some(1),
            every_seconds: None,
        }),
    });
    assert_eq!(
        stored_settings(dir.path(), "p1"),
        expected,
        "set, then kept by the reset"
    );
    session(dir.path(), &second, p1, &[]);
    assert_eq!(
        stored_settings(dir.path(), "p1"),
        expected,
        "kept by a session without requests"
    );

    let dir = tempfile::tempdir().unwrap();
    let first = simulate(dir.path(), "first.jsonl", Scenario::Meeting4, 23, 20.0);
    let forced = forcing(p1, ModelCode::LinGaze);
    session(dir.path(), &first, p1, &[forced, request(ControlOp::DeleteUser)]);
    assert_eq!(
        stored_settings(dir.path(), "p1"),
        None,
        "the delete came after the force"
    );
}

/// The stored state of `user` in the store in `dir`.
fn stored_user(dir: &Path, user: &str) -> gazecal_service::store::StoredUser {
    Store::open_read_only(&dir.join("store.sqlite"))
        .unwrap()
        .load(user)
        .unwrap()
        .expect("the user is stored")
}

/// A model other than the one the automatic choice gives p1 in the
/// sessions below, so that only a force explains it.
fn not_automatic() -> ModelCode {
    let automatic = second_session_model(None);
    if automatic == ModelCode::LinGaze.code() {
        ModelCode::LinHeadGazeReg
    } else {
        ModelCode::LinGaze
    }
}

/// `ClearSettings` drops a forced model: stored in one session, cleared in
/// the next, it no longer decides p1's fits there and nothing is stored
/// for it, while p1's calibration is kept — the clear does to it exactly
/// what giving the choice back (`ForceModel` auto) does under this
/// configuration (automatic choice); cleared as soon as it was set, the
/// session is the one without any request.
#[test]
fn clearing_the_settings_follows_the_configuration_and_keeps_the_calibration() {
    let forced = not_automatic();
    let p1 = Id::new("p1").unwrap();
    let clear = ControlRequest {
        user: p1,
        ..ControlRequest::new(ControlOp::ClearSettings)
    };
    let (cleared_dir, auto_dir) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let mut outcomes = Vec::new();
    for (dir, second_request) in [(&cleared_dir, clear), (&auto_dir, forcing(p1, ModelCode::None))] {
        let first = simulate(dir.path(), "first.jsonl", Scenario::Meeting4, 21, 30.0);
        let second = simulate(dir.path(), "second.jsonl", Scenario::Meeting4, 22, 30.0);
        let (model, _) = session(dir.path(), &first, p1, &[forcing(p1, forced)]);
        assert_eq!(model, forced.code(), "forced in the first session");
        assert!(stored_settings(dir.path(), "p1").is_some());
        outcomes.push(session(dir.path(), &second, p1, &[second_request]));
    }
    let (model, fits) = outcomes[0];
    assert!(fits > 0, "p1 was refitted in the second session");
    assert_ne!(model, forced.code(), "the automatic choice decides again");
    assert_ne!(model, ModelCode::None.code());
    assert_eq!(outcomes[0], outcomes[1], "as the choice given back");
    assert_eq!(
        stored_settings(cleared_dir.path(), "p1"),
        None,
        "nothing left in the store"
    );
    let (cleared, auto) = (
        stored_user(cleared_dir.path(), "p1"),
        stored_user(auto_dir.path(), "p1"),
    );
    assert_eq!(auto.settings.and_then(|s| s.model), Some(StoredModelChoice::Auto));
    assert_eq!(
        (cleared.generation, &cleared.samples, &cleared.labels),
        (auto.generation, &auto.samples, &auto.labels),
        "the same calibration, kept"
    );

    let dir = tempfile::tempdir().unwrap();
    let first = simulate(dir.path(), "first.jsonl", Scenario::Meeting4, 21, 30.0);
    let plain_dir = tempfile::tempdir().unwrap();
    let plain = session(plain_dir.path(), &first, p1, &[]);
    let cleared_dir = tempfile::tempdir().unwrap();
    let cleared = session(cleared_dir.path(), &first, p1, &[forcing(p1, forced), clear]);
    assert_eq!(cleared, plain, "forced, then cleared: as if never forced");
    assert_eq!(stored_settings(cleared_dir.path(), "p1"), None);
}

/// A clear for every user (empty user) reaches a served user none of whose
/// frames has passed alignment yet, after the requests already waiting for
/// them: a force deferred for p1's first frame, then a clear of everyone,
/// leaves p1 following the configuration.
#[test]
fn clearing_every_user_reaches_users_whose_first_frames_wait_in_alignment() {
    let forced = not_automatic();
    let p1 = Id::new("p1").unwrap();
    let dir = tempfile::tempdir().unwrap();
    let first = simulate(dir.path(), "first.jsonl", Scenario::Meeting4, 21, 30.0);
    let plain_dir = tempfile::tempdir().unwrap();
    let plain = session(plain_dir.path(), &first, p1, &[]);
    let everyone = ControlRequest::new(ControlOp::ClearSettings);
    let cleared = session(dir.path(), &first, p1, &[forcing(p1, forced), everyone]);
    assert_eq!(cleared, plain, "the force was cleared after it was done");
    assert_eq!(stored_settings(dir.path(), "p1"), None);
}

/// Hands each of `requests` to a calibration on the store in `dir` as the
/// IPC thread does for a user it does not serve (`ControlAway`), before any
/// frame (a service started while the users are away), then closes the
/// store; the status each was answered with.
fn away(dir: &Path, requests: &[ControlRequest]) -> Vec<Status> {
    let mut core = common::calibration_with_store(dir);
    let mut statuses = Vec::new();
    for request in requests {
        core.handle(Inbound::ControlAway(*request), 0.0, &mut |o| {
            if let Outbound::Answered { request: r, status } = o {
                assert_eq!(r, *request, "the answer names its request");
                statuses.push(status);
            }
        });
    }
    core.close_store();
    statuses
}

/// A setting changed while the user is away — parked in the store, not
/// served — is written to their stored calibration and decides their fits
/// when they come back; clearing it that way gives the choice back to the
/// configuration. A user neither served nor stored is answered unknown,
/// and nothing is stored for them.
#[test]
fn settings_changed_while_the_user_is_away_apply_on_their_return() {
    let forced = not_automatic();
    let p1 = Id::new("p1").unwrap();
    let nobody = Id::new("nobody").unwrap();
    let dir = tempfile::tempdir().unwrap();
    let first = simulate(dir.path(), "first.jsonl", Scenario::Meeting4, 21, 30.0);
    let second = simulate(dir.path(), "second.jsonl", Scenario::Meeting4, 22, 30.0);
    let third = simulate(dir.path(), "third.jsonl", Scenario::Meeting4, 23, 30.0);
    let (automatic, _) = session(dir.path(), &first, p1, &[]);
    assert_ne!(automatic, forced.code());
    let before = stored_user(dir.path(), "p1");

    let statuses = away(dir.path(), &[forcing(p1, forced), forcing(nobody, forced)]);
    assert_eq!(statuses, [Status::Ok, Status::UnknownUser]);
    let changed = stored_user(dir.path(), "p1");
    assert_eq!(
        changed.settings.and_then(|s| s.model),
        Some(StoredModelChoice::Fixed(model_kind_of(forced))),
        "the force is stored with p1"
    );
    assert_eq!(
        (
            changed.generation,
            &changed.samples,
            &changed.labels,
            &changed.fit
        ),
        (before.generation, &before.samples, &before.labels, &before.fit),
        "and nothing else of p1 changed"
    );
    assert!(
        Store::open_read_only(&dir.path().join("store.sqlite"))
            .unwrap()
            .load("nobody")
            .unwrap()
            .is_none(),
        "nothing stored for an unknown user"
    );

    let (model, fits) = session(dir.path(), &second, p1, &[]);
    assert!(fits > 0, "p1 was refitted on their return");
    assert_eq!(model, forced.code(), "with the model forced while away");

    let clear = ControlRequest {
        user: p1,
        ..ControlRequest::new(ControlOp::ClearSettings)
    };
    assert_eq!(away(dir.path(), &[clear]), [Status::Ok]);
    assert_eq!(stored_settings(dir.path(), "p1"), None, "cleared in the store");
    let (model, _) = session(dir.path(), &third, p1, &[]);
    assert_ne!(model, forced.code(), "the automatic choice decides again");
    assert_ne!(model, ModelCode::None.code());
}

/// Without a store, a user who left is kept in memory: a setting changed
/// while they are away is applied there; a user never seen is unknown.
#[test]
fn without_a_store_settings_reach_users_kept_in_memory() {
    let dir = tempfile::tempdir().unwrap();
    let recording = simulate(dir.path(), "first.jsonl", Scenario::Meeting4, 21, 10.0);
    let mut core =
        gazecal_service::calib::Calibration::with_store(gazecal_service::ServiceConfig::default(), None);
    let mut slot_of_p1 = None;
    let p1 = Id::new("p1").unwrap();
    common::feed_calibration(
        &recording,
        &mut core,
        &mut |o| {
            if let Outbound::Params { slot, params } = o {
                if params.user == p1 {
                    slot_of_p1 = Some(slot);
                }
            }
        },
        true,
    );
    let slot = slot_of_p1.expect("p1 was served");
    core.handle(Inbound::Left { slot, user: p1 }, 10.0, &mut |_| {});
    let mut statuses = Vec::new();
    for user in [p1, Id::new("nobody").unwrap()] {
        core.handle(
            Inbound::ControlAway(forcing(user, ModelCode::Cst)),
            10.0,
            &mut |o| {
                if let Outbound::Answered { status, .. } = o {
                    statuses.push(status);
                }
            },
        );
    }
    assert_eq!(statuses, [Status::Ok, Status::UnknownUser]);
    assert_eq!(
        core.settings_in_memory("p1").and_then(|s| s.model),
        Some(StoredModelChoice::Fixed(ModelKind::Cst)),
        "the force reached p1's calibration in memory"
    );
}

/// A user deleted a moment before a setting for them arrives — the delete
/// not yet committed, the store still holding their row — is unknown to
/// the setting, which does not bring their calibration back. A user this
/// run has seen is kept cold in memory by the delete: the setting applies
/// to that cold state, stored without a sample.
#[test]
fn a_setting_after_a_delete_does_not_bring_back_the_deleted_calibration() {
    let dir = tempfile::tempdir().unwrap();
    let first = simulate(dir.path(), "first.jsonl", Scenario::Meeting4, 21, 20.0);
    let p1 = Id::new("p1").unwrap();
    session(dir.path(), &first, p1, &[]);
    let mut core = common::calibration_with_store(dir.path());
    let delete = ControlRequest {
        user: p1,
        ..ControlRequest::new(ControlOp::DeleteUser)
    };
    let mut statuses = Vec::new();
    for message in [
        Inbound::Control(delete),
        Inbound::ControlAway(forcing(p1, ModelCode::Cst)),
    ] {
        core.handle(message, 0.0, &mut |o| {
            if let Outbound::Answered { status, .. } = o {
                statuses.push(status);
            }
        });
    }
    core.close_store();
    assert_eq!(statuses, [Status::UnknownUser]);
    let store = Store::open_read_only(&dir.path().join("store.sqlite")).unwrap();
    assert!(store.load("p1").unwrap().is_none(), "p1 stays deleted");
    assert!(store.load("p2").unwrap().is_some(), "the others are kept");

    let dir = tempfile::tempdir().unwrap();
    let first = simulate(dir.path(), "first.jsonl", Scenario::Meeting4, 21, 20.0);
    let mut core = common::calibration_with_store(dir.path());
    let mut slot_of_p1 = None;
    let mut generation = 0;
    let mut out = |o: Outbound| {
        if let Outbound::Params { slot, params } = o {
            if params.user == p1 {
                slot_of_p1 = Some(slot);
                generation = params.generation;
            }
        }
    };
    common::feed_calibration(&first, &mut core, &mut out, true);
    assert!(generation > 0, "p1 was fitted");
    let slot = slot_of_p1.unwrap();
    let mut statuses = Vec::new();
    for message in [
        Inbound::Left { slot, user: p1 },
        Inbound::Control(delete),
        Inbound::ControlAway(forcing(p1, ModelCode::Cst)),
    ] {
        core.handle(message, 20.0, &mut |o| {
            if let Outbound::Answered { status, .. } = o {
                statuses.push(status);
            }
        });
    }
    core.close_store();
    assert_eq!(statuses, [Status::Ok]);
    let p1_row = stored_user(dir.path(), "p1");
    assert!(
        p1_row.samples.is_empty() && p1_row.fit.is_none(),
        "cold, not the deleted calibration"
    );
    assert_eq!(
        p1_row.settings.and_then(|s| s.model),
        Some(StoredModelChoice::Fixed(ModelKind::Cst))
    );
}

/// The engine's model of a model code.
fn model_kind_of(code: ModelCode) -> ModelKind {
    match code {
        ModelCode::LinGaze => ModelKind::LinGaze,
        ModelCode::LinHeadGazeReg => ModelKind::LinHeadGazeReg,
        other => panic!("not used here: {other:?}"),
    }
}

/// p1 stored by a first session; in a second, p1 joins, `requests` come
/// before any frame of theirs has passed alignment (so they wait for it,
/// answered `Ok`), and p1 leaves without one. The generation p1 was stored
/// with, p1's row after the second session, and the identities withdrawn
/// for p1's consumers.
fn requests_then_leave(requests: &[ControlRequest]) -> (u64, Option<StoredUser>, Vec<ModelParams>) {
    let dir = tempfile::tempdir().unwrap();
    let first = simulate(dir.path(), "first.jsonl", Scenario::Meeting4, 21, 20.0);
    let p1 = Id::new("p1").unwrap();
    session(dir.path(), &first, p1, &[]);
    let before = stored_user(dir.path(), "p1");
    let mut core = common::calibration_with_store(dir.path());
    let slot = SlotRef {
        index: 0,
        generation: 0,
    };
    let mut withdrawn = Vec::new();
    let messages = std::iter::once(Inbound::Joined { slot, user: p1 })
        .chain(requests.iter().map(|r| Inbound::Control(*r)))
        .chain([Inbound::Left { slot, user: p1 }]);
    for message in messages {
        core.handle(message, 0.0, &mut |o| {
            if let Outbound::Withdrawn(params) = o {
                withdrawn.push(params);
            }
        });
    }
    assert_eq!(core.stats().controls_dropped, 0);
    core.close_store();
    let after = Store::open_read_only(&dir.path().join("store.sqlite"))
        .unwrap()
        .load("p1")
        .unwrap();
    assert!(before.fit.is_some(), "p1 was calibrated");
    (before.generation, after.map(|a| StoredUser::clone(&a)), withdrawn)
}

#[test]
fn requests_waiting_for_a_first_frame_are_done_when_the_user_leaves_without_one() {
    let p1 = Id::new("p1").unwrap();
    let (generation, row, withdrawn) = requests_then_leave(&[forcing(p1, ModelCode::Cst)]);
    let row = row.expect("p1 stays stored");
    assert_eq!(
        row.settings.and_then(|s| s.model),
        Some(StoredModelChoice::Fixed(ModelKind::Cst)),
        "the force reached the store"
    );
    assert!(
        row.fit.is_some() && row.generation == generation,
        "the calibration is kept"
    );
    assert!(withdrawn.is_empty());

    let reset = ControlRequest {
        user: p1,
        ..ControlRequest::new(ControlOp::ResetUser)
    };
    let (generation, row, withdrawn) = requests_then_leave(&[forcing(p1, ModelCode::Cst), reset]);
    let row = row.expect("p1 stays stored");
    assert!(row.samples.is_empty() && row.fit.is_none(), "reset in the store");
    assert_eq!(row.generation, generation + 1);
    assert_eq!(
        row.settings.and_then(|s| s.model),
        Some(StoredModelChoice::Fixed(ModelKind::Cst)),
        "a reset keeps the settings"
    );
    assert_eq!(
        withdrawn,
        [ModelParams {
            generation: generation + 1,
            ..ModelParams::identity(p1)
        }]
    );

    let delete = ControlRequest {
        user: p1,
        ..ControlRequest::new(ControlOp::DeleteUser)
    };
    let (generation, row, withdrawn) = requests_then_leave(&[forcing(p1, ModelCode::Cst), delete]);
    assert!(row.is_none(), "deleted from the store");
    assert_eq!(
        withdrawn,
        [ModelParams {
            generation: generation + 1,
            ..ModelParams::identity(p1)
        }]
    );
}
