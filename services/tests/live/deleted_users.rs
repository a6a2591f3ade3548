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
fn a_user_deleted_while_served_is_not_stored_on_leaving_and_returns_above_the_identity() {
    let dir = tempfile::tempdir().unwrap();
    let p1 = Id::new("p1").unwrap();
    let (mut core, slot, last) = calibrated(dir.path(), p1);
    handle(&mut core, Inbound::Control(delete(p1)), p1);
    // A clear for every user changes nothing of p1's: not a change to store.
    let clear_all = ControlRequest::new(ControlOp::ClearSettings);
    handle(&mut core, Inbound::Control(clear_all), p1);
    assert!(handle(&mut core, Inbound::Left { slot, user: p1 }, p1).is_empty());
    assert_eq!(core.generation_in_memory("p1"), None, "freed");
    let sent = handle(&mut core, Inbound::Joined { slot, user: p1 }, p1);
    match sent.as_slice() {
        [Sent::Params(to, params)] => {
            assert_eq!(*to, slot);
            assert_identity(params, p1, last + 1);
        }
        other => panic!("p1 joins cold, on from the identity: {other:?}"),
    }
    assert!(handle(&mut core, Inbound::Left { slot, user: p1 }, p1).is_empty());
    core.close_store();
    let store = Store::open_read_only(&dir.path().join("store.sqlite")).unwrap();
    assert!(store.load("p1").unwrap().is_none(), "nothing of p1 is stored");
    assert!(store.load("p2").unwrap().is_some(), "the others are");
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

/// Over the real service process and its store: a consumer correcting gaze
/// itself (`LocalCorrector`, path 2) gets the stored model of p2 (stored by
/// an earlier run) when p2 joins; p2 leaves (is parked) and is deleted; the
/// consumer then holds the identity one generation on (before, nothing was
/// published for a user not served, and it kept the deleted model).
#[test]
fn a_consumer_correcting_gaze_itself_drops_the_model_of_a_user_deleted_after_leaving() {
    use common::{still_frame, unique_prefix, Input, ServiceProcess};
    use gazecal_clients::consumer::{LocalCorrector, Wake};
    use gazecal_clients::control::ControlClient;
    use gazecal_clients::transport;
    use gazecal_ipc_types::{qos, GazeFrame, ServiceNames, Status};
    use std::time::{Duration, Instant};

    const TIMEOUT: Duration = Duration::from_secs(10);
    let dir = tempfile::tempdir().unwrap();
    let recording = simulate(dir.path(), "earlier.jsonl", Scenario::Meeting4, 31, 20.0);
    let mut core = common::calibration_with_store(dir.path());
    common::feed_calibration(&recording, &mut core, &mut |_| {}, true);
    core.close_store();
    let store = dir.path().join("store.sqlite");
    let stored = Store::open_read_only(&store)
        .unwrap()
        .load("p2")
        .unwrap()
        .expect("p2 is stored");
    assert!(stored.fit.is_some(), "p2 was calibrated");

    let config = dir.path().join("service.toml");
    std::fs::write(&config, "idle_timeout_s = 0.3\n").unwrap();
    let prefix = unique_prefix("deleted");
    let service = ServiceProcess::start(&prefix, &["--store", store.to_str().unwrap()], Some(&config));
    let mut corrector = LocalCorrector::open(&prefix, Wake::Blocking).unwrap();
    let mut control = ControlClient::open(&prefix).unwrap();
    let p2 = Id::new("p2").unwrap();

    let names = ServiceNames::new(&prefix).unwrap();
    let node = transport::node("deleted-users-test").unwrap();
    let gaze: Input<GazeFrame> = Input::open(&node, names.gaze(), &qos::GAZE);
    for k in 0..10u64 {
        gaze.send(still_frame(p2, 1.0 + k as f64 / 30.0, k + 1));
        std::thread::sleep(Duration::from_millis(33));
    }
    let mut wait_for = |what: &str, done: &dyn Fn(&ModelParams) -> bool| {
        let started = Instant::now();
        loop {
            corrector.refresh_params().unwrap();
            if let Some(params) = corrector.params(&p2).filter(|p| done(p)) {
                return *params;
            }
            assert!(started.elapsed() < TIMEOUT, "{what}: {:?}", corrector.params(&p2));
            std::thread::sleep(Duration::from_millis(20));
        }
    };
    let held = wait_for("p2's stored model reaches the consumer on joining", &|p| {
        p.model != ModelCode::None.code()
    });
    assert_eq!(held.generation, stored.generation);

    // p2 expires, and is parked in the store.
    let get = ControlRequest {
        user: p2,
        ..ControlRequest::new(ControlOp::GetUser)
    };
    let started = Instant::now();
    while control.ask(get, TIMEOUT).unwrap().status() == Ok(Status::Ok) {
        assert!(started.elapsed() < TIMEOUT, "p2 did not expire");
        std::thread::sleep(Duration::from_millis(50));
    }
    let answer = control.ask(delete(p2), TIMEOUT).unwrap();
    assert_eq!(answer.status(), Ok(Status::Ok), "{:?}", answer.message());
    let after = wait_for("the deleted model is withdrawn", &|p| {
        p.model == ModelCode::None.code()
    });
    assert!(
        after.generation > held.generation,
        "above the deleted model's generation: {after:?}"
    );
    assert_identity(&after, p2, after.generation);
    assert!(service.stop().success());
    assert!(Store::open_read_only(&store)
        .unwrap()
        .load("p2")
        .unwrap()
        .is_none());
}

/// A model of `user` at `generation` that the identity is not.
fn fitted(user: Id, generation: u64) -> ModelParams {
    let mut params = ModelParams {
        model: ModelCode::LinGaze.code(),
        sample_count: 40,
        generation,
        ..ModelParams::identity(user)
    };
    params.params[4] = 0.05;
    params
}

/// The IPC thread's side of [`Outbound::Withdrawn`]: the withdrawn model is
/// published, and served to nobody — not to the user if they hold a slot
/// now, nor on their return (the IPC thread keeps the last model of users
/// who left for their return, and an expiry can put the deleted model back
/// there after the delete was answered).
#[test]
fn the_ipc_thread_serves_a_withdrawn_model_to_nobody() {
    use gazecal_ipc_types::{monotonic_ns, CORRECTED_FLAG_CALIBRATED};
    use gazecal_service::hot::{HotState, Installed, KnownParams};
    use gazecal_service::ServiceConfig;

    let config = ServiceConfig::default();
    let (mut to_calib, _from_hot) = rtrb::RingBuffer::new(64);
    let (p1, p2, p3) = (
        Id::new("p1").unwrap(),
        Id::new("p2").unwrap(),
        Id::new("p3").unwrap(),
    );
    let p4 = Id::new("p4").unwrap();
    let mut known = KnownParams::new();
    for params in [fitted(p1, 5), fitted(p2, 7), fitted(p3, 9), fitted(p4, 3)] {
        known.insert(*params.user.as_bytes(), params);
    }
    let mut state = HotState::new(&config, known, &mut to_calib);
    let calibrated = |c: Option<gazecal_ipc_types::CorrectedGaze>| {
        let c = c.expect("served at once");
        (c.flags & CORRECTED_FLAG_CALIBRATED != 0, c.params_generation)
    };
    let still = common::still_frame;
    assert_eq!(
        calibrated(state.frame(still(p2, 0.0, 1), monotonic_ns(), 0.0)),
        (true, 7)
    );
    assert_eq!(
        calibrated(state.frame(still(p3, 0.0, 1), monotonic_ns(), 0.0)),
        (true, 9)
    );

    for params in [
        ModelParams {
            generation: 6,
            ..ModelParams::identity(p1)
        },
        ModelParams {
            generation: 8,
            ..ModelParams::identity(p2)
        },
        // Older than what p3's slot holds: the slot keeps it.
        ModelParams {
            generation: 9,
            ..ModelParams::identity(p3)
        },
    ] {
        match state.install(Outbound::Withdrawn(params)) {
            Installed::Params(published) => assert_eq!(published, params, "published as it is"),
            other => panic!("{other:?}"),
        }
    }
    assert_eq!(
        calibrated(state.frame(still(p2, 0.1, 2), monotonic_ns(), 0.1)),
        (false, 0),
        "p2, served, is uncalibrated from their next frame"
    );
    assert_eq!(
        calibrated(state.frame(still(p1, 0.1, 1), monotonic_ns(), 0.1)),
        (false, 0),
        "p1 joins without the withdrawn model"
    );
    assert_eq!(
        calibrated(state.frame(still(p3, 0.1, 2), monotonic_ns(), 0.1)),
        (true, 9)
    );

    // The identity for a slot p4 no longer holds (they expired since, and
    // their model went back among those users return with): still
    // published, and p4 returns without the model it replaced.
    let gone = gazecal_service::registry::SlotRef {
        index: 63,
        generation: 99,
    };
    let identity = ModelParams {
        generation: 4,
        ..ModelParams::identity(p4)
    };
    match state.install(Outbound::Params {
        slot: gone,
        params: identity,
    }) {
        Installed::Params(published) => assert_eq!(published, identity),
        other => panic!("{other:?}"),
    }
    assert_eq!(
        calibrated(state.frame(still(p4, 0.1, 1), monotonic_ns(), 0.1)),
        (false, 0),
        "p4 joins without the model the identity replaced"
    );
}

/// A user the service has never calibrated, deleted while their first frames
/// still wait in alignment: the identity sent to their slot is generation 1,
/// so their first fit must be generation 2 (a consumer keeping the highest
/// generation would skip a second generation 1).
#[test]
fn a_served_user_deleted_before_their_first_frame_aligns_fits_above_the_identity() {
    let dir = tempfile::tempdir().unwrap();
    let recording = simulate(dir.path(), "first.jsonl", Scenario::Meeting4, 21, 20.0);
    let p1 = Id::new("p1").unwrap();
    let mut core = common::calibration_with_store(dir.path());
    let mut sent = Vec::new();
    let mut after_join = |joined: Id| match joined == p1 {
        true => vec![Inbound::Control(delete(p1))],
        false => Vec::new(),
    };
    common::feed_calibration_with(
        &recording,
        &mut core,
        &mut |o| sent.extend(sent_about(p1, o)),
        true,
        &mut after_join,
    );
    let Some(Sent::Params(_, identity)) = sent.first() else {
        panic!("the identity in p1's slot first: {sent:?}");
    };
    assert_identity(identity, p1, 1);
    let later = generations(&sent[1..]);
    assert!(!later.is_empty(), "p1 was fitted");
    assert_eq!(later[0], 2, "p1's first fit is above the identity: {later:?}");
    assert!(later.windows(2).all(|w| w[0] < w[1]), "rising: {later:?}");
}
