//! Over the real service process and its store: a setting changed for a
//! user the service does not serve — stored by an earlier run, or parked
//! after leaving in this one — waits for the calibration thread, which
//! writes it to their stored calibration, and is answered then: `Ok` for a
//! kept user, `UnknownUser` for nobody. The store holds the change after
//! the service stops. (What a stored setting does on the user's return is
//! `settings_persist.rs`'s.)

use crate::common;

use common::{simulate, still_frame, unique_prefix, Input, ServiceProcess};
use gazecal_clients::control::ControlClient;
use gazecal_clients::transport;
use gazecal_engine::ModelKind;
use gazecal_ipc_types::{qos, ControlOp, ControlRequest, GazeFrame, Id, ModelCode, ServiceNames, Status};
use gazecal_service::store::{Store, StoredModelChoice, StoredRefit, StoredSettings};
use gazecal_simulator::Scenario;
use std::time::{Duration, Instant};

const TIMEOUT: Duration = Duration::from_secs(10);

fn request(op: ControlOp, user: Id) -> ControlRequest {
    ControlRequest {
        user,
        ..ControlRequest::new(op)
    }
}

#[test]
fn a_setting_for_a_user_away_is_stored_and_answered_after_the_lookup() {
    let dir = tempfile::tempdir().unwrap();
    let recording = simulate(dir.path(), "earlier.jsonl", Scenario::Meeting4, 31, 10.0);
    // An earlier run stored p1…p4.
    let mut core = common::calibration_with_store(dir.path());
    common::feed_calibration(&recording, &mut core, &mut |_| {}, true);
    core.close_store();
    let store = dir.path().join("store.sqlite");
    let config = dir.path().join("service.toml");
    std::fs::write(&config, "idle_timeout_s = 0.3\n").unwrap();
    let prefix = unique_prefix("away");
    let service = ServiceProcess::start(&prefix, &["--store", store.to_str().unwrap()], Some(&config));
    let mut control = ControlClient::open(&prefix).unwrap();
    let (p1, p2, nobody) = (
        Id::new("p1").unwrap(),
        Id::new("p2").unwrap(),
        Id::new("nobody").unwrap(),
    );

    // Stored by the earlier run, not served in this one.
    let force = ControlRequest {
        model: ModelCode::LinGaze.code(),
        ..request(ControlOp::ForceModel, p2)
    };
    let answer = control.ask(force, TIMEOUT).unwrap();
    assert_eq!(answer.status(), Ok(Status::Ok), "{:?}", answer.message());
    assert!(
        answer.message().unwrap().contains("not served now"),
        "{:?}",
        answer.message()
    );
    let answer = control
        .ask(
            ControlRequest {
                user: nobody,
                ..force
            },
            TIMEOUT,
        )
        .unwrap();
    assert_eq!(answer.status(), Ok(Status::UnknownUser), "{:?}", answer.message());
    // A reset still needs a served user.
    let answer = control.ask(request(ControlOp::ResetUser, p2), TIMEOUT).unwrap();
    assert_eq!(answer.status(), Ok(Status::UnknownUser));

    // p1 comes, is served, and leaves (expires) in this run.
    let names = ServiceNames::new(&prefix).unwrap();
    let node = transport::node("settings-away-test").unwrap();
    let gaze: Input<GazeFrame> = Input::open(&node, names.gaze(), &qos::GAZE);
    for k in 0..10u64 {
        gaze.send(still_frame(p1, 1.0 + k as f64 / 30.0, k + 1));
        std::thread::sleep(Duration::from_millis(33));
    }
    let get = request(ControlOp::GetUser, p1);
    assert_eq!(
        control.ask(get, TIMEOUT).unwrap().status(),
        Ok(Status::Ok),
        "p1 is served"
    );
    let started = Instant::now();
    while control.ask(get, TIMEOUT).unwrap().status() == Ok(Status::Ok) {
        assert!(started.elapsed() < TIMEOUT, "p1 did not expire");
        std::thread::sleep(Duration::from_millis(50));
    }
    let policy = ControlRequest {
        refit_every_samples: 5,
        ..request(ControlOp::SetRefitPolicy, p1)
    };
    let answer = control.ask(policy, TIMEOUT).unwrap();
    assert_eq!(answer.status(), Ok(Status::Ok), "{:?}", answer.message());

    let expected_p2 = Some(StoredSettings {
        model: Some(StoredModelChoice::Fixed(ModelKind::LinGaze)),
        refit: None,
    });
    let expected_p1 = Some(StoredSettings {
        model: None,
        refit: Some(StoredRefit {
            every_samples: Some(5),
            every_seconds: None,
        }),
    });
    // In the store while the service runs (not only by its final save):
    // written by the writer thread right after the change.
    let reader = Store::open_read_only(&store).unwrap();
    let settings = |user: &str| reader.load(user).unwrap().expect("stored").settings;
    let started = Instant::now();
    while (settings("p1"), settings("p2")) != (expected_p1, expected_p2) {
        assert!(
            started.elapsed() < TIMEOUT,
            "not in the store while serving: {:?}",
            (settings("p1"), settings("p2"))
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(service.stop().success());

    let store = Store::open_read_only(&store).unwrap();
    let settings = |user: &str| store.load(user).unwrap().expect("stored").settings;
    assert_eq!(settings("p2"), expected_p2);
    assert_eq!(settings("p1"), expected_p1);
    assert_eq!(settings("p3"), None, "nobody else's settings changed");
    assert!(store.load("nobody").unwrap().is_none());
}
