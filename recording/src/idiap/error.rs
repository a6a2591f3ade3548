//! Errors of the idiap-txt reader and converter.

use std::fmt;

use crate::error::LineSuffix;

/// What is wrong with an idiap-txt line.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum IdiapProblem {
    /// The underlying reader failed.
    #[error("read error: {0}")]
    Io(#[source] std::io::Error),
    /// The frame rate is not a positive finite number.
    #[error("the frame rate must be a positive number, got {0}")]
    InvalidFps(f64),
    /// The line is not UTF-8.
    #[error("the line is not valid UTF-8")]
    NotUtf8,
    /// Fewer than the 17 fixed fields.
    #[error("expected at least 17 comma-separated fields, found {0}")]
    TooFewFields(usize),
    /// The target fields are not groups of 5.
    #[error(
        "targets take 5 fields each (name, x, y, z, speaking); found {0} fields after the 17 fixed ones"
    )]
    TargetGroups(usize),
    /// A field that must not be empty is empty.
    #[error("empty field")]
    EmptyField,
    /// Not a number (and not `nan`).
    #[error("cannot parse {0:?} as a number")]
    BadNumber(String),
    /// An infinite number.
    #[error("infinite number {0:?}")]
    Infinite(String),
    /// Not a non-negative integer.
    #[error("cannot parse {0:?} as a frame index (a non-negative integer)")]
    BadFrameIndex(String),
    /// A speaking flag other than 1, 0, -1 or nan.
    #[error("speaking flag {0:?} is not 1, 0, -1 or nan")]
    BadSpeaking(String),
    /// `grasp:`/`release:` without a location.
    #[error("action {0:?} has no location (expected <action>:<location>)")]
    BadAction(String),
    /// The id (column 0) changed within one file.
    #[error("subject id changed from {first:?} to {found:?}; one file holds one subject")]
    SubjectChanged {
        /// The id of the first data line.
        first: String,
        /// The id of this line.
        found: String,
    },
    /// The frame index went backwards.
    #[error("frame index {frame} is smaller than the previous line's {previous}")]
    FrameDecreasing {
        /// This line's frame index.
        frame: u64,
        /// The previous data line's frame index.
        previous: u64,
    },
    /// `frameIndex / fps` is not a finite number of seconds (a huge index at a
    /// tiny frame rate).
    #[error("frame index {frame} at {fps} fps is not a finite time in seconds")]
    TimeOverflow {
        /// The frame index.
        frame: u64,
        /// The frame rate.
        fps: f64,
    },
    /// The same target name twice on one line.
    #[error("target {0:?} appears twice on the line")]
    DuplicateTarget(String),
    /// `vfoa_GT` names a target never seen with a position.
    #[error("vfoa_GT names {0:?}, which is not a target with a known position")]
    UnknownVfoaTarget(String),
    /// An action's location is a target never seen with a position.
    #[error("action location {0:?} is not a target with a known position")]
    UnknownActionTarget(String),
}

/// An idiap-txt error: file, 1-based line, the field (named after the spec's
/// columns, e.g. `gaze_y`, with its 0-based column) and the problem.
#[derive(Debug, thiserror::Error)]
#[error("{file}{}: {}{problem}", LineSuffix(*.line), FieldPrefix(.field.as_deref(), *.column))]
pub struct IdiapError {
    file: String,
    line: u64,
    field: Option<String>,
    column: Option<usize>,
    problem: IdiapProblem,
}

impl IdiapError {
    /// Builds an error blaming `column` (0-based) when given.
    pub fn new(file: impl Into<String>, line: u64, column: Option<usize>, problem: IdiapProblem) -> Self {
        IdiapError {
            file: file.into(),
            line,
            field: column.map(column_name),
            column,
            problem,
        }
    }

    /// The file's display name.
    pub fn file(&self) -> &str {
        &self.file
    }

    /// The 1-based line number (0 for errors before any line).
    pub fn line(&self) -> u64 {
        self.line
    }

    /// The field name of the column to blame, when one is.
    pub fn field(&self) -> Option<&str> {
        self.field.as_deref()
    }

    /// The 0-based column to blame, when one is.
    pub fn column(&self) -> Option<usize> {
        self.column
    }

    /// What is wrong.
    pub fn problem(&self) -> &IdiapProblem {
        &self.problem
    }
}

struct FieldPrefix<'a>(Option<&'a str>, Option<usize>);

impl fmt::Display for FieldPrefix<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match (self.0, self.1) {
            (Some(field), Some(column)) => write!(f, "field `{field}` (column {column}): "),
            (Some(field), None) => write!(f, "field `{field}`: "),
            _ => Ok(()),
        }
    }
}

/// The name of a 0-based column, after the spec's table: `id`, `frameIndex`,
/// `eye_x`, ..., `vfoa_GT`, then `target<k>_name`, `target<k>_x`, ...
pub fn column_name(column: usize) -> String {
    const FIXED: [&str; 17] = [
        "id",
        "frameIndex",
        "eye_x",
        "eye_y",
        "eye_z",
        "gaze_x",
        "gaze_y",
        "gaze_z",
        "head_x",
        "head_y",
        "head_z",
        "headpose_roll",
        "headpose_pitch",
        "headpose_yaw",
        "speaking",
        "action",
        "vfoa_GT",
    ];
    const TARGET: [&str; 5] = ["name", "x", "y", "z", "speaking"];
    match FIXED.get(column) {
        Some(name) => (*name).to_string(),
        None => {
            let k = (column - FIXED.len()) / 5;
            format!("target{k}_{}", TARGET[(column - FIXED.len()) % 5])
        }
    }
}
