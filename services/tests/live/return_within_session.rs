//! A user who leaves and comes back while the service runs is given back
//! the calibration they left with, at once on joining: with a store
//! (parked there on leaving, freed from memory, read back on returning,
//! even before the store's writer has committed it, when the store holds an
//! older state) and without one (kept in memory). What the control API set for them comes back too.

use crate::common;

use common::simulate;
use gazecal_ipc_types::{ControlOp, ControlRequest, Id, ModelCode, ModelParams};
use gazecal_service::calib::Calibration;
use gazecal_service::messages::{Inbound, Outbound};
use gazecal_service::registry::SlotRef;
use gazecal_simulator::Scenario;

/// Runs a meeting in which p1's model is forced to lin_gaze, then p1
/// leaves and joins again under another slot; p1's last parameters before
/// leaving and the first after returning. With `lock`, another connection
/// holds the store's write lock from just before the leave to just after
/// the return (as a slow disk would hold a commit), so that the return finds
/// the parked calibration not yet written.
fn leave_and_return(
    core: &mut Calibration,
    dir: &std::path::Path,
    lock: Option<&std::path::Path>,
) -> (ModelParams, ModelParams) {
    let recording = simulate(dir, "m.jsonl", Scenario::Meeting4, 31, 30.0);
    let p1 = Id::new("p1").unwrap();
    let mut before: Vec<(SlotRef, ModelParams)> = Vec::new();
    let force = ControlRequest {
        user: p1,
        model: ModelCode::LinGaze.code(),
        ..ControlRequest::new(ControlOp::ForceModel)
    };
    common::feed_calibration_with(
        &recording,
        core,
        &mut |o| {
            if let Outbound::Params { slot, params } = o {
                if params.user == p1 {
                    before.push((slot, params));
                }
            }
        },
        true,
        &mut |joined| match joined == p1 {
            true => vec![Inbound::Control(force)],
            false => Vec::new(),
        },
    );
    let &(slot, mut last) = before.last().expect("p1 was served");
    assert_eq!(
        last.model,
        ModelCode::LinGaze.code(),
        "p1 was fitted with the forced model"
    );
    assert!(last.generation > 0 && last.sample_count > 0, "{last:?}");

    let mut published = Vec::new();
    let lock = lock.map(|path| {
        let connection = rusqlite::Connection::open(path).unwrap();
        connection.execute_batch("BEGIN EXCLUSIVE;").unwrap();
        connection
    });
    if lock.is_some() {
        // What the store holds (written at the end of the meeting) is then
        // older than what p1 leaves with: only the parked state explains
        // the reset coming back.
        let reset = ControlRequest {
            user: p1,
            ..ControlRequest::new(ControlOp::ResetUser)
        };
        core.handle(Inbound::Control(reset), 99.0, &mut |o| published.push(o));
        match published.pop() {
            Some(Outbound::Params { params, .. }) => last = params,
            other => panic!("the reset publishes p1's identity: {other:?}"),
        }
        assert_eq!(last.model, ModelCode::None.code());
    }
    let mut after = Vec::new();
    let mut out = |o| {
        if let Outbound::Params { slot, params } = o {
            after.push((slot, params));
        }
    };
    core.handle(Inbound::Left { slot, user: p1 }, 100.0, &mut out);
    let back = SlotRef {
        index: 40,
        generation: slot.generation + 1,
    };
    core.handle(Inbound::Joined { slot: back, user: p1 }, 101.0, &mut out);
    if let Some(connection) = lock {
        connection.execute_batch("COMMIT;").unwrap();
    }
    let &(slot_back, first) = after.first().expect("p1's parameters are published on joining");
    assert_eq!(slot_back, back, "for the new slot");
    (last, first)
}

fn assert_resumed(last: &ModelParams, first: &ModelParams) {
    assert_eq!(first.user, last.user);
    assert_eq!(first.model, last.model, "the model they left with");
    assert_eq!(first.params, last.params, "the parameters they left with");
    assert_eq!(
        first.sample_count, last.sample_count,
        "the calibration set they left with"
    );
    assert_eq!(
        first.generation, last.generation,
        "no fit and no reset since they left"
    );
    assert_eq!(first.t_fit, 0.0, "fitted before this visit");
}

#[test]
fn a_returning_user_is_resumed_from_the_store() {
    for locked in [false, true] {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("store.sqlite");
        let mut core = common::calibration_with_store(dir.path());
        let (last, first) = leave_and_return(&mut core, dir.path(), locked.then_some(path.as_path()));
        let stats = core.stats();
        assert_eq!(
            (stats.parked, stats.resumed),
            (1, 1),
            "parked and read back (store locked: {locked}): {stats:?}"
        );
        assert_resumed(&last, &first);
        // The force came back with the calibration: it is still stored.
        core.close_store();
        let stored = gazecal_service::store::Store::open_read_only(&path)
            .unwrap()
            .load("p1")
            .unwrap()
            .expect("p1 is stored");
        assert!(
            stored.settings.and_then(|s| s.model).is_some(),
            "the forced model is kept: {:?}",
            stored.settings
        );
    }
}

#[test]
fn a_returning_user_is_resumed_from_memory_without_a_store() {
    let dir = tempfile::tempdir().unwrap();
    let mut core = Calibration::new(gazecal_service::ServiceConfig::default());
    let (last, first) = leave_and_return(&mut core, dir.path(), None);
    let stats = core.stats();
    assert_eq!((stats.parked, stats.resumed), (0, 0), "{stats:?}");
    assert_resumed(&last, &first);
}

/// The IPC thread's side: a user who expires and comes back has their
/// first frame corrected with the parameters they left with, before the
/// calibration thread has resumed them; a user deleted while away comes
/// back uncalibrated.
#[test]
fn the_first_frame_of_a_returning_user_is_corrected_with_their_kept_parameters() {
    use gazecal_ipc_types::{monotonic_ns, ControlResponse, Status, CORRECTED_FLAG_CALIBRATED};
    use gazecal_service::hot::{HotState, KnownParams};
    let config = gazecal_service::ServiceConfig {
        idle_timeout_s: 1.0,
        ..Default::default()
    };
    let (mut to_calib, mut from_hot) = rtrb::RingBuffer::new(1024);
    let mut state = HotState::new(&config, KnownParams::new(), &mut to_calib);
    state.set_watched(true);
    let p1 = Id::new("p1").unwrap();
    let frame = |t: f64, sequence: u64| common::still_frame(p1, t, sequence);
    let raw = frame(0.0, 0).gaze;

    let first = state.frame(frame(0.0, 0), monotonic_ns(), 0.0).expect("served");
    assert_eq!(first.model, ModelCode::None.code(), "uncalibrated on arrival");
    let slot = match from_hot.pop() {
        Ok(Inbound::Joined { slot, user }) if user == p1 => slot,
        other => panic!("p1 joined first: {other:?}"),
    };
    // The calibration thread's fit: a constant offset.
    let mut params = ModelParams::identity(p1);
    params.set_rows([[1.0, 0.0, 0.0, 0.0, 0.1], [0.0, 1.0, 0.0, 0.0, -0.02]]);
    params.model = ModelCode::Cst.code();
    params.sample_count = 50;
    params.generation = 3;
    params.t_fit = 0.5;
    state.install(Outbound::Params { slot, params });
    let fitted = state.frame(frame(0.5, 1), monotonic_ns(), 0.5).expect("served");
    assert_eq!(fitted.model, ModelCode::Cst.code());

    let returned = |state: &mut HotState<'_>, t: f64, now: f64| {
        // Idle past the timeout: expired, everyone gone.
        state.expire_idle(now);
        assert_eq!(
            state
                .answer(&ControlRequest::new(ControlOp::ListUsers), true)
                .now()
                .unwrap()
                .total,
            0
        );
        state
            .frame(frame(t, 0), monotonic_ns(), now + 0.1)
            .expect("served again")
    };
    let back = returned(&mut state, 2.0, 10.0);
    assert_eq!(
        back.model,
        ModelCode::Cst.code(),
        "the model they left with, at once"
    );
    assert_eq!((back.sample_count, back.params_generation), (50, 3));
    assert_ne!(back.flags & CORRECTED_FLAG_CALIBRATED, 0);
    assert!((back.corrected[0] - (raw[0] + 0.1)).abs() < 1e-12, "{back:?}");
    assert!((back.corrected[1] - (raw[1] - 0.02)).abs() < 1e-12, "{back:?}");

    let delete = ControlRequest {
        user: p1,
        ..ControlRequest::new(ControlOp::DeleteUser)
    };
    state.expire_idle(20.0);
    let answer: ControlResponse = state.answer(&delete, true).now().unwrap();
    assert_eq!(answer.status(), Ok(Status::Ok));
    let after_delete = returned(&mut state, 3.0, 30.0);
    assert_eq!(
        after_delete.model,
        ModelCode::None.code(),
        "deleted while away: {after_delete:?}"
    );
    for (corrected, raw) in after_delete.corrected.iter().zip(raw) {
        assert!((corrected - raw).abs() < 1e-12, "{after_delete:?}");
    }
}
