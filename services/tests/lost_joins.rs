//! The calibration thread's state machine alone, when messages of the IPC
//! thread are lost (dropped by a full queue between the threads): users
//! whose `Joined` was lost join on their first frame, and every parameter
//! update is published exactly as with the messages; a user whose `Left`
//! was lost leaves — is parked in the store — when another joins in their
//! slot.

mod common;

use common::simulate;
use gazecal_ipc_types::Id;
use gazecal_service::calib::Calibration;
use gazecal_service::messages::{Inbound, Outbound};
use gazecal_service::persist::Persistence;
use gazecal_service::registry::SlotRef;
use gazecal_service::{BackgroundPriority, ServiceConfig};
use gazecal_simulator::Scenario;

/// A parameter update: slot, user, model, sample count, generation, rows.
type Published = (SlotRef, String, u32, u32, u64, String);

/// Every parameter update the calibration thread published for `recording`
/// (slot, user, model, sample count, generation, rows), with or without
/// the IPC thread's `Joined` messages, and how many users joined on a frame.
fn published(recording: &std::path::Path, send_joins: bool) -> (Vec<Published>, u64) {
    let mut core = Calibration::new(ServiceConfig::default());
    let mut params = Vec::new();
    let mut out = |o: Outbound| {
        if let Outbound::Params { slot, params: p } = o {
            let rows = format!("{:?}", p.rows());
            params.push((
                slot,
                p.user.to_string(),
                p.model,
                p.sample_count,
                p.generation,
                rows,
            ));
        }
    };
    common::feed_calibration(recording, &mut core, &mut out, send_joins);
    (params, core.stats().joined_by_frame)
}

#[test]
fn users_whose_join_was_lost_join_on_their_first_frame() {
    let dir = tempfile::tempdir().unwrap();
    let recording = simulate(dir.path(), "meeting.jsonl", Scenario::Meeting4, 5, 40.0);
    let (with, joined_by_frame) = published(&recording, true);
    assert_eq!(joined_by_frame, 0, "every user joined by their message");
    let users: std::collections::BTreeSet<_> = with.iter().map(|p| p.1.clone()).collect();
    assert_eq!(users.len(), 4, "all four users were calibrated: {users:?}");
    let (without, joined_by_frame) = published(&recording, false);
    assert_eq!(joined_by_frame, 4, "each user joined on their first frame");
    assert_eq!(without, with, "the same parameters, for the same slots");
}

#[test]
fn a_user_whose_leave_was_lost_is_parked_when_their_slot_is_given_out_again() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("store.sqlite");
    let persist = Persistence::open(&path, 0o600, None, 1.0, BackgroundPriority::default()).unwrap();
    let mut core = Calibration::with_store(ServiceConfig::default(), Some(persist));
    let mut out = |_| {};
    let (a, b) = (Id::new("a").unwrap(), Id::new("b").unwrap());
    let first = SlotRef {
        index: 0,
        generation: 1,
    };
    core.handle(Inbound::Joined { slot: first, user: a }, 0.0, &mut out);
    for k in 0..3u32 {
        let frame = common::still_frame(a, f64::from(k) / 30.0, k.into());
        let message = Inbound::Frame {
            frame,
            slot: first,
            receive_ns: 0,
        };
        core.handle(message, 0.0, &mut out);
    }
    // Past the alignment lag the frames are released: `a` has a
    // calibration in memory, which leaving parks.
    core.tick(1.0, &mut out);
    assert_eq!(core.pending(), 0);
    assert_eq!(core.stats().parked, 0);
    // `a`'s Left was lost; the slot is given to `b`.
    let second = SlotRef {
        index: 0,
        generation: 2,
    };
    core.handle(
        Inbound::Joined {
            slot: second,
            user: b,
        },
        1.1,
        &mut out,
    );
    let stats = core.stats();
    assert_eq!((stats.left_by_join, stats.parked), (1, 1), "{stats:?}");
}
