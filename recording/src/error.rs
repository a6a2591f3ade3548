//! Errors of the session-recording reader and writer.
//!
//! A [`ReadError`] always says where (file, 1-based line, and the field when
//! one is to blame) and what ([`Problem`]), rendered like
//! ``meeting.jsonl:17: field `head_rot`: quaternion norm 1.2 is not within 1 ± 0.01``.

use std::fmt;

/// What is wrong with a line or a record; shared by the reader and the writer.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Problem {
    /// The underlying reader failed (includes a truncated gzip stream).
    #[error("read error: {0}")]
    Io(#[source] std::io::Error),
    /// The line is not UTF-8.
    #[error("the line is not valid UTF-8")]
    NotUtf8,
    /// A blank line; JSON Lines allows none (except the final newline).
    #[error("blank line (a recording has no blank lines)")]
    BlankLine,
    /// The line is not valid JSON (a `NaN` token, a truncated line, ...).
    #[error("invalid JSON: {0}")]
    Syntax(String),
    /// The line is valid JSON but not an object.
    #[error("the line is not a JSON object")]
    NotAnObject,
    /// The file has no line at all.
    #[error("empty file: the header line is missing")]
    Empty,
    /// Line 1 is not a header record.
    #[error("line 1 must be the header (\"type\":\"header\"), found type {0:?}")]
    NotHeader(String),
    /// A second header after line 1.
    #[error("a header is only allowed on line 1")]
    HeaderRepeated,
    /// The header's `format` is not `gaze-session`.
    #[error("refusing to read: format is {0:?}, not \"gaze-session\"")]
    WrongFormat(String),
    /// The header's `version` is not 1.
    #[error("refusing to read: unsupported version {0} (this reader reads version 1)")]
    UnsupportedVersion(String),
    /// A required field is absent.
    #[error("required field is missing")]
    Missing,
    /// A field has the wrong JSON type.
    #[error("expected {expected}, found {found}")]
    WrongType {
        /// The JSON type the spec requires.
        expected: &'static str,
        /// The JSON type found.
        found: &'static str,
    },
    /// An array has the wrong length.
    #[error("expected an array of {expected} numbers, found {found} elements")]
    WrongLength {
        /// Required length.
        expected: usize,
        /// Length found.
        found: usize,
    },
    /// A field has a value outside its vocabulary (e.g. `kind`).
    #[error("invalid value {value:?}, expected {expected}")]
    BadValue {
        /// The value found.
        value: String,
        /// What is allowed.
        expected: &'static str,
    },
    /// A string id is empty.
    #[error("an id must not be empty")]
    EmptyId,
    /// A number is NaN or infinite.
    #[error("non-finite number {0}")]
    NonFinite(f64),
    /// `head_rot` is not a unit quaternion.
    #[error("quaternion norm {0} is not within 1 ± 0.01")]
    QuaternionNorm(f64),
    /// `t` is smaller than the previous record's.
    #[error("t = {t} is earlier than t = {previous} on line {previous_line} (records must be sorted by t)")]
    Decreasing {
        /// This record's time.
        t: f64,
        /// The previous record's time.
        previous: f64,
        /// The previous record's line.
        previous_line: u64,
    },
    /// A `truth.vfoa` names no current target.
    #[error("no current target has id {0:?} (truth.vfoa must name a current target)")]
    UnknownVfoaTarget(String),
    /// A `truth.vfoa` names the user itself.
    #[error("{0:?} is the user itself, never a target of their own (truth.vfoa)")]
    SelfTarget(String),
    /// A `target_gone` or a position-less `action` names no current target.
    #[error("no current target has id {0:?}")]
    UnknownTarget(String),
    /// A target id that would be read as a keyword.
    #[error("the id {0:?} is reserved (it means aversion in truth.vfoa)")]
    ReservedId(String),
    /// A truth record without the gaze record it annotates.
    #[error("the latest gaze record of user {user:?} does not have t = {t} (a truth record follows the gaze record it annotates)")]
    TruthWithoutGaze {
        /// The truth record's user.
        user: String,
        /// The truth record's time.
        t: f64,
    },
}

/// A refusal of the reader: the file, the 1-based line, the field to blame
/// (when one is) and the [`Problem`].
#[derive(Debug, thiserror::Error)]
#[error("{file}{}: {}{problem}", LineSuffix(*.line), FieldPrefix(.field.as_deref()))]
pub struct ReadError {
    file: String,
    line: u64,
    field: Option<String>,
    problem: Problem,
}

impl ReadError {
    /// Builds an error; `field` is the JSON key (e.g. `head_rot`, `pos[1]`).
    pub fn new(file: impl Into<String>, line: u64, field: Option<String>, problem: Problem) -> Self {
        ReadError {
            file: file.into(),
            line,
            field,
            problem,
        }
    }

    /// The file's display name.
    pub fn file(&self) -> &str {
        &self.file
    }

    /// The 1-based line number (0 when the file could not be opened).
    pub fn line(&self) -> u64 {
        self.line
    }

    /// The field to blame, when one is.
    pub fn field(&self) -> Option<&str> {
        self.field.as_deref()
    }

    /// What is wrong.
    pub fn problem(&self) -> &Problem {
        &self.problem
    }
}

/// Renders ":line", or nothing for line 0 (before any line was read).
pub(crate) struct LineSuffix(pub(crate) u64);

impl fmt::Display for LineSuffix {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.0 {
            0 => Ok(()),
            line => write!(f, ":{line}"),
        }
    }
}

/// Renders "field `name`: " or nothing.
struct FieldPrefix<'a>(Option<&'a str>);

impl fmt::Display for FieldPrefix<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.0 {
            Some(field) => write!(f, "field `{field}`: "),
            None => Ok(()),
        }
    }
}

/// A refusal of the writer. A refused record leaves the output untouched.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum WriteError {
    /// The underlying writer failed.
    #[error("write error: {0}")]
    Io(#[from] std::io::Error),
    /// A record was written before the header.
    #[error("the header must be written before any record")]
    NoHeader,
    /// The header was written twice.
    #[error("the header was already written")]
    HeaderTwice,
    /// The record breaks the format; it was not written.
    #[error("record refused (it would be line {line}): field `{field}`: {problem}")]
    Invalid {
        /// The line the record would have had in the output.
        line: u64,
        /// The field to blame.
        field: String,
        /// What is wrong.
        problem: Problem,
    },
}
