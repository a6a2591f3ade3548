//! A deleted user's parameter generations go on rising. A consumer that
//! corrects gaze itself from the `params` stream keeps each user's highest
//! generation, so after a delete it must be sent the identity one generation
//! above the deleted model, and the user's later fits must be above that
//! again — whether the user was served, parked in this run, or stored by an
//! earlier run. Before, a parked or stored user started again from
//! generation 1, and such a consumer went on with the deleted model.

use crate::common;

use common::simulate;
use gazecal_ipc_types::{ControlOp, ControlRequest, Id, ModelCode, ModelParams};
use gazecal_service::messages::{Inbound, Outbound};
use gazecal_service::registry::SlotRef;
use gazecal_service::store::Store;
use gazecal_simulator::Scenario;
use std::path::Path;

fn delete(user: Id) -> ControlRequest {
    ControlRequest {
        user,
        ..ControlRequest::new(ControlOp::DeleteUser)
    }
}

/// What the calibration thread sends about `user`.
#[derive(Debug, PartialEq)]
enum Sent {
    /// Parameters for their slot.
    Params(SlotRef, ModelParams),
    /// Parameters for nobody's slot, only published.
    Withdrawn(ModelParams),
}

fn sent_about(user: Id, o: Outbound) -> Option<Sent> {
    match o {
        Outbound::Params { slot, params } if params.user == user => Some(Sent::Params(slot, params)),
        Outbound::Withdrawn(params) if params.user == user => Some(Sent::Withdrawn(params)),
        _ => None,
    }
}

/// `params` is the identity of `user` at `generation`.
fn assert_identity(params: &ModelParams, user: Id, generation: u64) {
    assert_eq!(
        *params,
        ModelParams {
            generation,
            ..ModelParams::identity(user)
        }
    );
    assert_eq!(params.model, ModelCode::None.code());
}

/// Feeds `recording` to `core`; what it sent about `user`.
fn feed(recording: &Path, core: &mut gazecal_service::calib::Calibration, user: Id) -> Vec<Sent> {
    let mut sent = Vec::new();
    common::feed_calibration(recording, core, &mut |o| sent.extend(sent_about(user, o)), true);
    sent
}

fn handle(core: &mut gazecal_service::calib::Calibration, message: Inbound, user: Id) -> Vec<Sent> {
    let mut sent = Vec::new();
    core.handle(message, 100.0, &mut |o| sent.extend(sent_about(user, o)));
    sent
}

/// The generations of the parameters among `sent`.
fn generations(sent: &[Sent]) -> Vec<u64> {
    sent.iter()
        .map(|s| match s {
            Sent::Params(_, p) | Sent::Withdrawn(p) => p.generation,
        })
        .collect()
}

#[test]
fn a_user_stored_by_an_earlier_run_is_withdrawn_and_comes_back_above_the_deleted_generation() {
    let dir = tempfile::tempdir().unwrap();
    let first = simulate(dir.path(), "first.jsonl", Scenario::Meeting4, 21, 20.0);
    let second = simulate(dir.path(), "second.jsonl", Scenario::Meeting4, 22, 20.0);
    let p1 = Id::new("p1").unwrap();
    let mut core = common::calibration_with_store(dir.path());
    feed(&first, &mut core, p1);
    core.close_store();
    let stored = Store::open_read_only(&dir.path().join("store.sqlite"))
        .unwrap()
        .load("p1")
        .unwrap()
        .expect("p1 is stored")
        .generation;
    assert!(stored > 1, "p1 was fitted more than once: {stored}");

    // A later run: p1 is deleted before they come back.
    let mut core = common::calibration_with_store(dir.path());
    let sent = handle(&mut core, Inbound::Control(delete(p1)), p1);
    match sent.as_slice() {
        [Sent::Withdrawn(params)] => assert_identity(params, p1, stored + 1),
        other => panic!("one identity for p1's consumers: {other:?}"),
    }

    let later = generations(&feed(&second, &mut core, p1));
    assert!(!later.is_empty(), "p1 was fitted again");
    assert!(
        later.iter().all(|&g| g > stored + 1),
        "p1's new fits are above the identity sent at the delete ({}): {later:?}",
        stored + 1
    );
    assert!(later.windows(2).all(|w| w[0] < w[1]), "rising: {later:?}");
    core.close_store();
    let row = Store::open_read_only(&dir.path().join("store.sqlite"))
        .unwrap()
        .load("p1")
        .unwrap()
        .expect("p1 is stored again");
    assert_eq!(
        Some(&row.generation),
        later.last(),
        "stored with their last generation"
    );
}

/// Feeds the first recording to a calibration on a store in `dir`; p1's slot
/// and the generation of their last parameters.
fn calibrated(dir: &Path, p1: Id) -> (gazecal_service::calib::Calibration, SlotRef, u64) {
    let first = simulate(dir, "first.jsonl", Scenario::Meeting4, 21, 20.0);
    let mut core = common::calibration_with_store(dir);
    let sent = feed(&first, &mut core, p1);
    let Some(Sent::Params(slot, last)) = sent.last() else {
        panic!("p1's parameters were published: {sent:?}");
    };
    assert!(last.generation > 1 && last.model != ModelCode::None.code());
    (core, *slot, last.generation)
}

#[test]
fn a_user_parked_in_this_run_is_withdrawn_and_goes_on_from_there() {
    let dir = tempfile::tempdir().unwrap();
    let p1 = Id::new("p1").unwrap();
    let (mut core, slot, last) = calibrated(dir.path(), p1);
    assert!(handle(&mut core, Inbound::Left { slot, user: p1 }, p1).is_empty());
    assert_eq!(core.generation_in_memory("p1"), None, "parked in the store");

    let sent = handle(&mut core, Inbound::Control(delete(p1)), p1);
    match sent.as_slice() {
        [Sent::Withdrawn(params)] => assert_identity(params, p1, last + 1),
        other => panic!("one identity for p1's consumers: {other:?}"),
    }
    assert_eq!(
        core.generation_in_memory("p1"),
        Some(last + 1),
        "kept cold in memory, on from the identity"
    );
    // A second delete goes one further.
    let sent = handle(&mut core, Inbound::Control(delete(p1)), p1);
    match sent.as_slice() {
        [Sent::Withdrawn(params)] => assert_identity(params, p1, last + 2),
        other => panic!("{other:?}"),
    }
}

#[test]
fn a_served_user_is_given_the_identity_in_their_slot() {
    let dir = tempfile::tempdir().unwrap();
    let p1 = Id::new("p1").unwrap();
    let (mut core, slot, last) = calibrated(dir.path(), p1);
    let sent = handle(&mut core, Inbound::Control(delete(p1)), p1);
    match sent.as_slice() {
        [Sent::Params(to, params)] => {
            assert_eq!(*to, slot);
            assert_identity(params, p1, last + 1);
        }
        other => panic!("the identity in p1's slot: {other:?}"),
    }
    assert_eq!(core.generation_in_memory("p1"), Some(last + 1));
}

#[test]
fn deleting_a_user_the_service_never_had_sends_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let p1 = Id::new("p1").unwrap();
    let nobody = Id::new("nobody").unwrap();
    let (mut core, _, _) = calibrated(dir.path(), p1);
    assert!(handle(&mut core, Inbound::Control(delete(nobody)), nobody).is_empty());
}
