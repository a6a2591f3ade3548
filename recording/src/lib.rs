//! # gazecal-recording
//!
//! Reading and writing the two file formats of gazecal:
//!
//! * **Session recordings** (`session-recording-v1`): JSON Lines, optionally
//!   gzip-compressed, holding what the live processes published during one
//!   interaction — target positions, gaze frames, speech and manipulation
//!   events, and annotations. [`RecordingReader`] streams and validates one
//!   (field-precise [`ReadError`]s such as
//!   ``meeting.jsonl:17: field `head_rot`: quaternion norm 1.2 is not within 1 ± 0.01``),
//!   [`RecordingWriter`] writes one, refusing records the reader would
//!   refuse, with floats that read back bit-exactly.
//! * **idiap-txt**: the per-frame text files of the paper's published
//!   dataset. [`idiap::IdiapReader`] parses them and [`idiap::IdiapRecords`]
//!   converts one subject's file to session records, following the spec's
//!   "Mapping to session-recording-v1"; [`merge_by_time`] merges several
//!   record streams (one per subject) by `t`, and
//!   [`idiap::convert_idiap_files`] does the whole conversion to a file.
//!
//! Everything streams: memory does not grow with the length of a session,
//! only with the number of targets and users.
#![deny(missing_docs)]

mod error;
pub mod idiap;
mod io;
mod line;
mod merge;
mod parse;
mod reader;
mod record;
#[cfg(test)]
mod reference;
mod validate;
mod writer;

pub use error::{Problem, ReadError, WriteError};
pub use io::Source;
pub use merge::{merge_by_time, MergeByTime};
pub use reader::RecordingReader;
pub use record::{ActionKind, Header, Record, TargetKind, TruthVfoa, FORMAT, VERSION};
pub use validate::QUATERNION_TOLERANCE;
pub use writer::RecordingWriter;
