//! The store's writer thread when SQLite refuses a write: here another
//! connection holds the database's write lock past the writer's 5 s busy
//! timeout. A deletion that failed is retried (a second later if no command
//! comes), and until it succeeds the deleted user is found by nobody, also
//! after later saves commit (before, it was not retried, and the next
//! successful save made the old row visible again).

use crate::common;

use common::simulate;
use gazecal_service::persist::Persistence;
use gazecal_service::priority::BackgroundPriority;
use gazecal_service::store::{Store, StoredUser};
use gazecal_simulator::Scenario;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

fn wait_until(what: &str, limit: Duration, mut done: impl FnMut() -> bool) {
    let started = Instant::now();
    while !done() {
        assert!(started.elapsed() < limit, "{what}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn a_deletion_refused_by_sqlite_is_retried_and_the_user_stays_deleted() {
    let dir = tempfile::tempdir().unwrap();
    let recording = simulate(dir.path(), "earlier.jsonl", Scenario::Meeting4, 31, 10.0);
    let mut core = common::calibration_with_store(dir.path());
    common::feed_calibration(&recording, &mut core, &mut |_| {}, true);
    core.close_store();
    let path = dir.path().join("store.sqlite");
    // The writer at normal priority: at the default (idle) a loaded machine
    // could starve it past the waits below.
    let mut persist = Persistence::open(&path, 0o600, None, 1.0, BackgroundPriority::Normal).unwrap();
    let p2 = persist.load("p2").unwrap().expect("p2 is stored");
    assert!(persist.load("p1").unwrap().is_some(), "p1 is stored");

    // Another process's transaction holds the write lock.
    let lock = rusqlite::Connection::open(&path).unwrap();
    lock.execute_batch("BEGIN IMMEDIATE").unwrap();
    persist.delete("p1");
    wait_until("the deletion failed on the lock", Duration::from_secs(20), || {
        persist.stats().failures.load(Ordering::Relaxed) > 0
    });
    lock.execute_batch("ROLLBACK").unwrap();
    assert!(
        persist.load("p1").unwrap().is_none(),
        "deleted for the service at once"
    );
    // Retried without waiting for another command (an idle service sends none).
    let reader = Store::open_read_only(&path).unwrap();
    wait_until("the deletion is retried", Duration::from_secs(10), || {
        reader.load("p1").unwrap().is_none()
    });

    // A later write commits, and the deletion with it.
    let changed = StoredUser {
        updated_unix_ms: p2.updated_unix_ms + 1,
        ..StoredUser::clone(&p2)
    };
    assert!(persist.park(changed.clone()));
    wait_until("p2's new state is written", Duration::from_secs(10), || {
        reader.load("p2").unwrap().as_ref() == Some(&changed)
    });
    assert!(
        persist.load("p1").unwrap().is_none(),
        "the deleted row did not come back once the later save committed"
    );
    assert!(reader.load("p1").unwrap().is_none());
    persist.close();
    let store = Store::open_read_only(&path).unwrap();
    assert!(store.load("p1").unwrap().is_none());
    assert_eq!(store.load("p2").unwrap(), Some(changed));
    assert!(store.load("p3").unwrap().is_some(), "the others are kept");
}

/// A reset user whose reset the writer has not written yet (another
/// connection holds the lock) leaves and comes back: they come back reset,
/// not with the stored model from before the reset (the flush that took
/// their reset marked them unchanged, and their leaving must not drop them
/// as if the store had nothing of theirs).
#[test]
fn a_reset_not_yet_written_outlasts_leaving_and_coming_back() {
    use gazecal_ipc_types::{ControlOp, ControlRequest, Id, ModelCode, ModelParams};
    use gazecal_service::messages::{Inbound, Outbound};

    let dir = tempfile::tempdir().unwrap();
    let recording = simulate(dir.path(), "first.jsonl", Scenario::Meeting4, 21, 20.0);
    let p1 = Id::new("p1").unwrap();
    let path = dir.path().join("store.sqlite");
    // The writer at normal priority, as above.
    let persist = Persistence::open(&path, 0o600, None, 1.0, BackgroundPriority::Normal).unwrap();
    let mut core = gazecal_service::calib::Calibration::with_store(
        gazecal_service::ServiceConfig::default(),
        Some(persist),
    );
    let mut last = None;
    common::feed_calibration(
        &recording,
        &mut core,
        &mut |o| {
            if let Outbound::Params { slot, params } = o {
                if params.user == p1 {
                    last = Some((slot, params));
                }
            }
        },
        true,
    );
    let (slot, fitted) = last.expect("p1's parameters were published");
    assert_ne!(fitted.model, ModelCode::None.code(), "p1 is calibrated");
    let reader = Store::open_read_only(&path).unwrap();
    wait_until("p1's model is in the file", Duration::from_secs(20), || {
        reader.load("p1").unwrap().is_some_and(|s| s.fit.is_some())
    });

    let lock = rusqlite::Connection::open(&path).unwrap();
    lock.execute_batch("BEGIN IMMEDIATE").unwrap();
    let mut sent = Vec::new();
    let mut out = |o| {
        if let Outbound::Params { params, .. } = o {
            if params.user == p1 {
                sent.push(params);
            }
        }
    };
    let reset = ControlRequest {
        user: p1,
        ..ControlRequest::new(ControlOp::ResetUser)
    };
    let failures = |core: &gazecal_service::calib::Calibration| core.store_counts().unwrap().1;
    assert_eq!(failures(&core), 0);
    core.handle(Inbound::Control(reset), 100.0, &mut out);
    // Long enough after for a flush: it takes the reset (p1 is unchanged
    // since for the calibration thread), and the writer fails on the lock.
    core.tick(200.0, &mut out);
    wait_until("the flush met the lock", Duration::from_secs(20), || {
        failures(&core) > 0
    });
    core.handle(Inbound::Left { slot, user: p1 }, 201.0, &mut out);
    core.handle(Inbound::Joined { slot, user: p1 }, 202.0, &mut out);
    lock.execute_batch("ROLLBACK").unwrap();
    let identity = ModelParams {
        generation: fitted.generation + 1,
        ..ModelParams::identity(p1)
    };
    assert_eq!(sent, [identity, identity], "reset, and back reset: {sent:?}");
    core.close_store();
    let row = Store::open_read_only(&path)
        .unwrap()
        .load("p1")
        .unwrap()
        .expect("p1 stays stored");
    assert!(row.fit.is_none() && row.samples.is_empty(), "stored reset");
    assert_eq!(row.generation, fitted.generation + 1);
}
