//! Messages of the IPC thread lost to a full queue between the service's
//! threads, without processes: the IPC thread's state drops them, counted,
//! and serves every frame; the calibration thread's state heals what they
//! carried — users whose `Joined` was lost join on their first frame, and
//! every parameter update is published exactly as with the messages; a
//! user whose `Left` was lost leaves — is parked in the store — when
//! another joins in their slot.

use crate::common;

use common::simulate;
use gazecal_ipc_types::{monotonic_ns, Id};
use gazecal_service::calib::Calibration;
use gazecal_service::hot::{HotState, KnownParams};
use gazecal_service::messages::{Inbound, Outbound};
use gazecal_service::registry::SlotRef;
use gazecal_service::ServiceConfig;
use gazecal_simulator::Scenario;

/// A parameter update: slot, user, model, sample count, generation, rows,
/// session time of the fit.
type Published = (SlotRef, String, u32, u32, u64, String, f64);

/// Every parameter update the calibration thread published for `recording`
/// (slot, user, model, sample count, generation, rows, fit time), with or without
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
                p.t_fit,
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
    // Each fit says when it was made: within the 40 s recording, never
    // earlier than the user's fit before.
    let mut last: std::collections::HashMap<&str, f64> = Default::default();
    for (_, user, model, _, _, _, t_fit) in &with {
        if *model == 0 {
            continue;
        }
        assert!(*t_fit > 0.0 && *t_fit <= 40.0, "{user}: fit at t = {t_fit}");
        let before = last.insert(user.as_str(), *t_fit).unwrap_or(0.0);
        assert!(*t_fit >= before, "{user}: fit at {t_fit} after one at {before}");
    }
    let (without, joined_by_frame) = published(&recording, false);
    assert_eq!(joined_by_frame, 4, "each user joined on their first frame");
    assert_eq!(without, with, "the same parameters, for the same slots");
}

#[test]
fn a_user_whose_leave_was_lost_is_parked_when_their_slot_is_given_out_again() {
    let dir = tempfile::tempdir().unwrap();
    let mut core = common::calibration_with_store(dir.path());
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

/// A calibration thread that has fallen behind (its queue full) costs
/// calibration the messages that find no room, counted, and nothing else:
/// every frame is still corrected and served, and what was queued is the
/// oldest input, in order.
#[test]
fn a_full_calibration_queue_drops_messages_not_frames() {
    let config = ServiceConfig::default();
    let (mut to_calib, mut from_hot) = rtrb::RingBuffer::new(8);
    let mut state = HotState::new(&config, KnownParams::new(), &mut to_calib);
    let mut served = 0;
    for tick in 0..5u64 {
        for user in ["a", "b", "c"] {
            let f = common::still_frame(Id::new(user).unwrap(), tick as f64 / 30.0, tick);
            served += usize::from(state.frame(f, monotonic_ns(), 0.0).is_some());
        }
    }
    assert_eq!(served, 15, "every frame is served");
    // 3 joins and 15 frames, 8 of them queued.
    assert_eq!(state.stats().ring_full, 3 + 15 - 8);
    assert!(state.take_forwarded());
    drop(state);
    let mut queued = Vec::new();
    while let Ok(message) = from_hot.pop() {
        queued.push(match message {
            Inbound::Joined { user, .. } => format!("joined {user}"),
            Inbound::Frame { frame, .. } => format!("{} {}", frame.user, frame.sequence),
            other => format!("{other:?}"),
        });
    }
    assert_eq!(
        queued,
        ["joined a", "a 0", "joined b", "b 0", "joined c", "c 0", "a 1", "b 1"]
    );
}
