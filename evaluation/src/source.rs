//! Opening a recording as a stream of records, whatever its format: session
//! recordings (`.jsonl`, `.jsonl.gz`) and the published idiap-txt files
//! (`.txt`, one user per file). Records are read one at a time.

use crate::error::EvalError;
use gazecal_recording::idiap::open_idiap_records;
use gazecal_recording::{Record, RecordingReader};
use std::path::Path;

/// Lines a session recording is read ahead and parsed in parallel by
/// (≈ 1 MB of text): parsing is most of the cost of reading, and the other
/// core is idle while one recording is read.
pub const PARSE_AHEAD_LINES: usize = 4096;

/// A stream of validated records; the first error ends it.
pub type RecordStream = Box<dyn Iterator<Item = Result<Record, EvalError>> + Send>;

/// The input formats `eval` reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InputFormat {
    /// `session-recording-v1` JSON Lines, plain or gzip.
    Session,
    /// The idiap-txt per-frame text format, read at a given frame rate.
    IdiapTxt,
}

/// The format of `path`, by extension: `.txt` is idiap-txt, anything else a
/// session recording.
pub fn detect_format(path: &Path) -> InputFormat {
    match path.extension() {
        Some(ext) if ext.eq_ignore_ascii_case("txt") => InputFormat::IdiapTxt,
        _ => InputFormat::Session,
    }
}

/// Opens `path` for streaming; `fps` is the frame rate of idiap-txt files.
pub fn open_records(path: &Path, fps: f64) -> Result<RecordStream, EvalError> {
    match detect_format(path) {
        InputFormat::Session => {
            let reader = RecordingReader::open(path)?.parse_ahead(PARSE_AHEAD_LINES);
            Ok(Box::new(reader.map(|r| r.map_err(EvalError::from))))
        }
        InputFormat::IdiapTxt => {
            let records = open_idiap_records(path, fps)?;
            Ok(Box::new(records.map(|r| r.map_err(EvalError::from))))
        }
    }
}

/// The name a recording is reported under: the path as given.
pub fn display_name(path: &Path) -> String {
    path.display().to_string()
}
