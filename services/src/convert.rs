//! Validated IPC payloads as session records, so that the live service
//! feeds the same session adapter as `gazecal eval`.
//!
//! Also compiled into the fuzz crate by path (`fuzz/src/lib.rs`): it uses
//! nothing else of this crate.

use gazecal_ipc_types::{
    Action, ActionEvent, Field, GazeFrame, PayloadError, SpeechEvent, TargetKind, TargetOp, TargetUpdate,
};
use gazecal_recording::{ActionKind, Record};

fn id(value: &gazecal_ipc_types::Id, field: &'static str) -> Result<String, PayloadError> {
    value
        .check()
        .map(str::to_owned)
        .map_err(|source| PayloadError::Id {
            field: Field::new(field),
            source,
        })
}

/// A gaze frame as a `gaze` record.
pub fn gaze_record(f: &GazeFrame) -> Result<Record, PayloadError> {
    Ok(Record::Gaze {
        t: f.t,
        user: id(&f.user, "user")?,
        eye: f.eye,
        head_rot: f.head_rot,
        gaze: f.gaze,
        head: f.head,
        blink: f.is_blink(),
    })
}

/// A target update as a `target` or `target_gone` record.
pub fn target_record(u: &TargetUpdate) -> Result<Record, PayloadError> {
    Ok(match u.op()? {
        TargetOp::Remove => Record::TargetGone {
            t: u.t,
            id: id(&u.id, "id")?,
        },
        TargetOp::Update => Record::Target {
            t: u.t,
            id: id(&u.id, "id")?,
            kind: match u.kind()? {
                Some(TargetKind::Object) => gazecal_recording::TargetKind::Object,
                _ => gazecal_recording::TargetKind::Person,
            },
            pos: u.pos,
        },
    })
}

/// A speech change as a `speech` record.
pub fn speech_record(s: &SpeechEvent) -> Result<Record, PayloadError> {
    Ok(Record::Speech {
        t: s.t,
        id: id(&s.id, "id")?,
        speaking: s.speaking != 0,
    })
}

/// A grasp or release as an `action` record.
pub fn action_record(a: &ActionEvent) -> Result<Record, PayloadError> {
    Ok(Record::Action {
        t: a.t,
        user: id(&a.user, "user")?,
        object: id(&a.object, "object")?,
        action: match a.action()? {
            Action::Grasp => ActionKind::Grasp,
            Action::Release => ActionKind::Release,
        },
        pos: a.pos(),
    })
}
