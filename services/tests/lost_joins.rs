//! The calibration thread's state machine alone, fed a simulated meeting:
//! when the IPC thread's `Joined` messages are lost (dropped by a full queue
//! between the threads), the users join on their first frame, and every
//! parameter update is published exactly as with the messages.

mod common;

use common::simulate;
use gazecal_service::calib::Calibration;
use gazecal_service::messages::Outbound;
use gazecal_service::registry::SlotRef;
use gazecal_service::ServiceConfig;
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
