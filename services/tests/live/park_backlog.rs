//! Users who leave while the store's writer is backed up (here: another
//! connection holds the database's write lock, as a slow disk would hold a
//! commit) stay in memory only until the writer catches up: every one of
//! them is parked — written and freed — at a later flush, none is kept for
//! good.

use crate::common;

use gazecal_ipc_types::{GazeFrame, Id};
use gazecal_service::messages::Inbound;
use gazecal_service::registry::SlotRef;
use std::time::{Duration, Instant};

const USERS: u32 = 40;

fn frame(user: Id, t: f64) -> GazeFrame {
    common::still_frame(user, t, 0)
}

#[test]
fn users_leaving_during_a_store_backlog_are_all_parked_once_it_clears() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("store.sqlite");
    let mut core = common::calibration_with_store(dir.path());
    let mut out = |_| {};
    let users: Vec<(Id, SlotRef)> = (0..USERS)
        .map(|k| {
            let id = Id::new(&format!("u{k:02}")).unwrap();
            (
                id,
                SlotRef {
                    index: k,
                    generation: 1,
                },
            )
        })
        .collect();
    let mut now = 0.0;
    for &(user, slot) in &users {
        core.handle(Inbound::Joined { slot, user }, now, &mut out);
    }
    for k in 0..3 {
        for &(user, slot) in &users {
            let frame = frame(user, f64::from(k) / 30.0);
            let message = Inbound::Frame {
                frame,
                slot,
                receive_ns: 0,
            };
            core.handle(message, now, &mut out);
        }
    }
    // The other streams are silent: past the alignment lag every frame is
    // released and every user has a calibration in memory.
    now += 1.0;
    core.tick(now, &mut out);
    assert_eq!(core.pending(), 0);
    assert_eq!(core.stats().out_of_order, 0);

    let lock = rusqlite::Connection::open(&path).unwrap();
    lock.execute_batch("BEGIN EXCLUSIVE;").unwrap();
    now += 0.1;
    for &(user, slot) in &users {
        core.handle(Inbound::Left { slot, user }, now, &mut out);
    }
    let during = core.stats();
    assert!(
        during.parks_deferred > 0 && during.parked < u64::from(USERS),
        "the writer's queue filled up: {during:?}"
    );
    lock.execute_batch("COMMIT;").unwrap();
    drop(lock);

    let started = Instant::now();
    while core.stats().parked < u64::from(USERS) && started.elapsed() < Duration::from_secs(30) {
        now += 1.1;
        core.tick(now, &mut out);
        std::thread::sleep(Duration::from_millis(20));
    }
    let after = core.stats();
    assert_eq!(
        after.parked,
        u64::from(USERS),
        "every leaver was parked: {after:?}"
    );
    core.close_store();
}
