//! The estimator side's input: simulated four-person meetings (`gazecal_simulator`,
//! `Scenario::Meeting4`), one per four users, each meeting renamed (`m<k>-<id>`) and moved 20 m
//! along x so that the meetings do not overlap, merged in session-time order. The records carry
//! gaze frames, target positions, speech and actions, so the service labels frames and refits
//! its models exactly as it would live. Only the first two meetings publish speech (the service
//! keeps one conversation per deployment): with 64 users, 8 get conversation labels and refits.

use anyhow::{Context, Result};
use gazecal_clients::convert::{to_payload, Outgoing};
use gazecal_recording::Record;
use gazecal_simulator::Scenario;

/// Users in one simulated meeting.
const PER_MEETING: usize = 4;
/// Meetings whose speech is published (see `build`).
const SPEAKING_MEETINGS: usize = 2;
/// Distance between two meetings along x, metres.
const SPACING_M: f64 = 20.0;

/// The payloads of `users` users in session-time order, truncated right after the
/// `gaze_frames`-th gaze frame.
pub fn build(users: usize, gaze_frames: u64, seed: u64) -> Result<Vec<Outgoing>> {
    let meetings = users.div_ceil(PER_MEETING).max(1);
    let per_user = gaze_frames.div_ceil(users.max(1) as u64);
    let seconds = per_user as f64 / gazecal_simulator::FPS + 2.0;
    let mut all: Vec<(f64, usize, Outgoing)> = Vec::new();
    for k in 0..meetings {
        let keep = (users - k * PER_MEETING).min(PER_MEETING);
        let mut seen: Vec<String> = Vec::new();
        let shift = k as f64 * SPACING_M;
        let rename = |id: &mut String| *id = format!("m{k}-{id}");
        let mut sink = |mut record: Record| -> Result<()> {
            match &mut record {
                Record::Gaze { user, eye, .. } => {
                    if !seen.contains(user) {
                        seen.push(user.clone());
                    }
                    if seen.iter().position(|u| u == user).is_some_and(|i| i >= keep) {
                        return Ok(());
                    }
                    rename(user);
                    eye[0] += shift;
                }
                Record::Target { id, pos, .. } => {
                    rename(id);
                    pos[0] += shift;
                }
                // The service keeps one speaking state per deployment (one conversation): with
                // many simultaneous meetings someone is nearly always talking elsewhere and the
                // conversation prior labels nothing. Only the first SPEAKING_MEETINGS talk.
                Record::Speech { .. } if k >= SPEAKING_MEETINGS => return Ok(()),
                Record::TargetGone { id, .. } | Record::Speech { id, .. } => rename(id),
                Record::Action {
                    user, object, pos, ..
                } => {
                    rename(user);
                    rename(object);
                    if let Some(p) = pos {
                        p[0] += shift;
                    }
                }
                Record::Truth { .. } => return Ok(()),
            }
            if let Some(payload) = to_payload(&record)? {
                if payload.validate().is_ok() {
                    all.push((payload.t(), k, payload));
                }
            }
            Ok(())
        };
        gazecal_simulator::simulate(Scenario::Meeting4, seed + k as u64, Some(seconds), &mut sink)
            .with_context(|| format!("simulating meeting {k}"))?;
    }
    // Stable: each meeting's own order is kept among equal times.
    all.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    let mut out = Vec::with_capacity(all.len());
    let mut gaze = 0u64;
    for (_, _, payload) in all {
        if gaze >= gaze_frames {
            break;
        }
        if matches!(payload, Outgoing::Gaze(_)) {
            gaze += 1;
        }
        out.push(payload);
    }
    anyhow::ensure!(
        gaze == gaze_frames,
        "the simulation gave {gaze} gaze frames, {gaze_frames} wanted"
    );
    Ok(out)
}
