//! Recording records → iceoryx2 payloads.
//!
//! Only the time-invariant part is filled in here; a publisher sets
//! `GazeFrame::source_timestamp_ns` and `sequence` when it sends.

use anyhow::{Context, Result};
use gazecal_ipc_types::{
    Action, ActionEvent, GazeFrame, Id, Payload, SpeechEvent, TargetKind, TargetOp, TargetUpdate,
    GAZE_FLAG_BLINK,
};
use gazecal_recording::{ActionKind, Record, TargetKind as RecordTargetKind};

/// A payload for one of the four inbound streams.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Outgoing {
    /// For `<prefix>/v1/gaze`.
    Gaze(GazeFrame),
    /// For `<prefix>/v1/targets`.
    Target(TargetUpdate),
    /// For `<prefix>/v1/speech`.
    Speech(SpeechEvent),
    /// For `<prefix>/v1/actions`.
    Action(ActionEvent),
}

impl Outgoing {
    /// Runs the payload's own `validate()`.
    pub fn validate(&self) -> Result<(), gazecal_ipc_types::PayloadError> {
        match self {
            Outgoing::Gaze(p) => p.validate(),
            Outgoing::Target(p) => p.validate(),
            Outgoing::Speech(p) => p.validate(),
            Outgoing::Action(p) => p.validate(),
        }
    }

    /// The payload's session time.
    pub fn t(&self) -> f64 {
        match self {
            Outgoing::Gaze(p) => p.t,
            Outgoing::Target(p) => p.t,
            Outgoing::Speech(p) => p.t,
            Outgoing::Action(p) => p.t,
        }
    }
}

fn id(field: &str, s: &str) -> Result<Id> {
    Id::new(s).with_context(|| format!("{field} {s:?}"))
}

/// The payload for `record`, or `Ok(None)` for a `truth` record (never published). Fails when
/// an id does not fit an [`Id`] (empty, longer than 32 bytes, NUL inside). `sequence` and
/// `source_timestamp_ns` of a gaze frame are left 0.
pub fn to_payload(record: &Record) -> Result<Option<Outgoing>> {
    Ok(Some(match record {
        Record::Gaze {
            t,
            user,
            eye,
            head_rot,
            gaze,
            head,
            blink,
        } => Outgoing::Gaze(GazeFrame {
            t: *t,
            user: id("user", user)?,
            eye: *eye,
            head_rot: *head_rot,
            gaze: *gaze,
            head: *head,
            flags: if *blink { GAZE_FLAG_BLINK } else { 0 },
            ..GazeFrame::ZEROED
        }),
        Record::Target {
            t,
            id: target,
            kind,
            pos,
        } => Outgoing::Target(TargetUpdate {
            t: *t,
            id: id("id", target)?,
            kind: match kind {
                RecordTargetKind::Person => TargetKind::Person.code(),
                RecordTargetKind::Object => TargetKind::Object.code(),
            },
            op: TargetOp::Update.code(),
            pos: *pos,
        }),
        Record::TargetGone { t, id: target } => Outgoing::Target(TargetUpdate {
            t: *t,
            id: id("id", target)?,
            op: TargetOp::Remove.code(),
            ..TargetUpdate::ZEROED
        }),
        Record::Speech {
            t,
            id: person,
            speaking,
        } => Outgoing::Speech(SpeechEvent {
            t: *t,
            id: id("id", person)?,
            speaking: u8::from(*speaking),
            ..SpeechEvent::ZEROED
        }),
        Record::Action {
            t,
            user,
            object,
            action,
            pos,
        } => Outgoing::Action(ActionEvent {
            t: *t,
            user: id("user", user)?,
            object: id("object", object)?,
            action: match action {
                ActionKind::Grasp => Action::Grasp.code(),
                ActionKind::Release => Action::Release.code(),
            },
            has_pos: u32::from(pos.is_some()),
            pos: pos.unwrap_or([0.0; 3]),
        }),
        Record::Truth { .. } => return Ok(None),
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn converts_and_validates() {
        let gaze = Record::Gaze {
            t: 1.5,
            user: "p1".into(),
            eye: [0.0, 1.2, 0.0],
            head_rot: [1.0, 0.0, 0.0, 0.0],
            gaze: [0.1, -0.2],
            head: [0.3, 0.0],
            blink: true,
        };
        let Some(Outgoing::Gaze(frame)) = to_payload(&gaze).unwrap() else {
            panic!("not a gaze frame")
        };
        assert_eq!(frame.user, "p1");
        assert!(frame.is_blink());
        frame.validate().unwrap();

        let gone = Record::TargetGone {
            t: 2.0,
            id: "cup".into(),
        };
        let Some(Outgoing::Target(update)) = to_payload(&gone).unwrap() else {
            panic!("not a target update")
        };
        assert_eq!(update.op(), Ok(TargetOp::Remove));
        update.validate().unwrap();

        let long = Record::Speech {
            t: 0.0,
            id: "x".repeat(40),
            speaking: true,
        };
        let err = to_payload(&long).unwrap_err();
        assert!(format!("{err:#}").contains("id"), "{err:#}");
    }
}
