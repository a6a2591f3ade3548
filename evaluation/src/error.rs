//! Errors of the evaluation library.

use gazecal_recording::idiap::IdiapError;
use gazecal_recording::ReadError;

/// Why an evaluation (or a statistic over recordings) could not be carried out.
///
/// Input errors keep the reader's wording, which names the file, the line and
/// the field (``meeting.jsonl:17: field `head_rot`: …``).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum EvalError {
    /// A session recording could not be read, or is invalid.
    #[error(transparent)]
    Read(#[from] ReadError),
    /// An idiap-txt file could not be read, or is invalid.
    #[error(transparent)]
    Idiap(#[from] IdiapError),
    /// The records are valid one by one but not as a session (e.g. a truth
    /// record of a user without a gaze frame at that time).
    #[error("{file}: record {record} (t = {t}): {message}")]
    Session {
        /// The recording's display name.
        file: String,
        /// 1-based index of the offending record (header excluded).
        record: u64,
        /// Its time.
        t: f64,
        /// What is wrong.
        message: String,
    },
    /// No recording was given.
    #[error("no recording to evaluate")]
    NoRecordings,
    /// Cross-session evaluation found no user of the scored recordings in
    /// the calibration recording.
    #[error("--calibrate-on {0}: no user of the scored recordings appears in it")]
    NoCommonUser(String),
    /// The options do not make sense together.
    #[error("invalid evaluation options: {0}")]
    Config(String),
    /// Writing an output file (a plot) failed.
    #[error("{path}: {source}")]
    Write {
        /// The file being written.
        path: String,
        /// What went wrong.
        source: std::io::Error,
    },
}
