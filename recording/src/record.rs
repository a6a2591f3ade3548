//! The typed content of a session recording: its header and its records.
//!
//! The types mirror `session-recording-v1.md` one to one. Serialising a
//! [`Record`] with serde produces exactly the JSON object the spec shows
//! (`type` first, optional fields omitted when absent), which is what the
//! [`RecordingWriter`](crate::RecordingWriter) writes.

use serde::ser::{SerializeMap, Serializer};
use serde::Serialize;
use serde_json::{Map, Value};

/// The value of the header's `format` field that identifies a session recording.
pub const FORMAT: &str = "gaze-session";

/// The version of the session-recording format this crate reads and writes.
pub const VERSION: u64 = 1;

/// Line 1 of a recording: identifies the format and describes the session.
///
/// `format` and `version` are implied (always [`FORMAT`] and [`VERSION`]);
/// the other fields are optional free information for people and tools.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Header {
    /// Name of the session, e.g. `kth-like-meeting-03`.
    pub name: Option<String>,
    /// Unit of the session clock; the spec's only unit is `"s"`.
    pub clock: Option<String>,
    /// Free text (how the recording was made, simulator parameters, ...).
    pub notes: Option<String>,
    /// Any other header fields, kept so that a read/write cycle loses nothing.
    /// Keys `type`, `format`, `version`, `name`, `clock` and `notes` are
    /// ignored here when writing.
    pub extra: Map<String, Value>,
}

impl Header {
    /// A header with the given session name and the clock in seconds.
    pub fn new(name: impl Into<String>) -> Self {
        Header {
            name: Some(name.into()),
            clock: Some("s".to_string()),
            notes: None,
            extra: Map::new(),
        }
    }
}

impl Serialize for Header {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        const OWN: [&str; 6] = ["type", "format", "version", "name", "clock", "notes"];
        let mut map = serializer.serialize_map(None)?;
        map.serialize_entry("type", "header")?;
        map.serialize_entry("format", FORMAT)?;
        map.serialize_entry("version", &VERSION)?;
        for (key, value) in [
            ("name", &self.name),
            ("clock", &self.clock),
            ("notes", &self.notes),
        ] {
            if let Some(value) = value {
                map.serialize_entry(key, value)?;
            }
        }
        for (key, value) in &self.extra {
            if !OWN.contains(&key.as_str()) {
                map.serialize_entry(key, value)?;
            }
        }
        map.end()
    }
}

/// Whether a visual target is a person (can speak, can be a user) or an object
/// (can be grasped and released).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum TargetKind {
    /// A person; the position is typically the nose tip.
    Person,
    /// An object; the position is typically its marker.
    Object,
}

/// The kind of a manipulation event.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum ActionKind {
    /// The instant the user's hand first touches the object (pick).
    Grasp,
    /// The instant the user's hand last touches the object (place).
    Release,
}

/// The annotated visual focus of attention of a `truth` record.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub enum TruthVfoa {
    /// The user looks at the current target with this id.
    Target(String),
    /// The user looks at no known target (`"aversion"`).
    Aversion,
    /// The frame is not annotated (`null` or absent); never scored.
    Unannotated,
}

impl Serialize for TruthVfoa {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        match self {
            TruthVfoa::Target(id) => serializer.serialize_str(id),
            TruthVfoa::Aversion => serializer.serialize_str("aversion"),
            TruthVfoa::Unannotated => serializer.serialize_none(),
        }
    }
}

fn is_false(value: &bool) -> bool {
    !*value
}

/// One record (every line after the header) of a session recording.
///
/// Times `t` are seconds on the session clock, positions metres in the world
/// frame, angles radians; see the spec for the frames.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum Record {
    /// Scene monitor: the position of a potential visual target. The target
    /// keeps this position until updated or removed.
    Target {
        /// Time, seconds.
        t: f64,
        /// Target id (a person who is also a user has the same id in both roles).
        id: String,
        /// Person or object.
        kind: TargetKind,
        /// Position in the world frame, metres.
        pos: [f64; 3],
    },
    /// Scene monitor: the target `id` is no longer present.
    TargetGone {
        /// Time, seconds.
        t: f64,
        /// Id of a current target.
        id: String,
    },
    /// Gaze estimator: one frame of one user.
    Gaze {
        /// Time, seconds.
        t: f64,
        /// User id.
        user: String,
        /// Eye position (origin of the user's HCS) in the world frame, metres.
        eye: [f64; 3],
        /// Unit quaternion `[w, x, y, z]` rotating HCS vectors into the world frame.
        head_rot: [f64; 4],
        /// Estimated, uncalibrated gaze `[yaw, pitch]` in the HCS, radians.
        gaze: [f64; 2],
        /// Head pose `[yaw, pitch]` relative to the observing sensor, radians.
        head: [f64; 2],
        /// The gaze of this frame is unusable (blink); written only when true.
        #[serde(skip_serializing_if = "is_false")]
        blink: bool,
    },
    /// Voice activity: a change of speaking status of person `id`
    /// (everyone starts silent).
    Speech {
        /// Time, seconds.
        t: f64,
        /// Person id.
        id: String,
        /// New status.
        speaking: bool,
    },
    /// Manipulation: `user` grasps or releases `object`.
    Action {
        /// Time of the event, seconds.
        t: f64,
        /// User id.
        user: String,
        /// Object (target) id.
        object: String,
        /// Grasp or release.
        action: ActionKind,
        /// Where it happens (world frame); when absent the object's position
        /// at `t` is used, so the object must then be a current target.
        #[serde(skip_serializing_if = "Option::is_none")]
        pos: Option<[f64; 3]>,
    },
    /// Annotation (evaluation only): the VFOA of `user` at its gaze frame with
    /// the identical `t`, which precedes this record.
    Truth {
        /// Time, identical to the user's gaze frame being annotated.
        t: f64,
        /// User id.
        user: String,
        /// Annotated focus; `null` when unannotated.
        vfoa: TruthVfoa,
        /// Measured ground-truth gaze `[yaw, pitch]` in the HCS, if any.
        #[serde(skip_serializing_if = "Option::is_none")]
        gaze: Option<[f64; 2]>,
    },
}

impl Record {
    /// The record's time `t`, seconds.
    pub fn t(&self) -> f64 {
        match self {
            Record::Target { t, .. }
            | Record::TargetGone { t, .. }
            | Record::Gaze { t, .. }
            | Record::Speech { t, .. }
            | Record::Action { t, .. }
            | Record::Truth { t, .. } => *t,
        }
    }

    /// The record's time `t`, to change (e.g. to shift a session in time).
    pub fn t_mut(&mut self) -> &mut f64 {
        match self {
            Record::Target { t, .. }
            | Record::TargetGone { t, .. }
            | Record::Gaze { t, .. }
            | Record::Speech { t, .. }
            | Record::Action { t, .. }
            | Record::Truth { t, .. } => t,
        }
    }

    /// The record's `type` value as written in the file, e.g. `target_gone`.
    pub fn type_name(&self) -> &'static str {
        match self {
            Record::Target { .. } => "target",
            Record::TargetGone { .. } => "target_gone",
            Record::Gaze { .. } => "gaze",
            Record::Speech { .. } => "speech",
            Record::Action { .. } => "action",
            Record::Truth { .. } => "truth",
        }
    }
}
