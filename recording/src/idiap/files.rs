//! Whole-file conversions: the kind pre-scan, one file to records, and
//! several files to one recording.

use std::collections::HashMap;
use std::path::Path;

use crate::error::WriteError;
use crate::io::Source;
use crate::merge::merge_by_time;
use crate::record::{Header, TargetKind};
use crate::writer::RecordingWriter;

use super::convert::{idiap_to_records, IdiapRecords};
use super::error::IdiapError;
use super::reader::IdiapReader;

/// A failure of [`convert_idiap_files`].
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ConvertError {
    /// No input file was given.
    #[error("no input file")]
    NoInput,
    /// An input could not be read or converted.
    #[error(transparent)]
    Idiap(#[from] IdiapError),
    /// The output could not be written, or refused a record.
    #[error("{path}: {source}")]
    Write {
        /// The output path.
        path: String,
        /// What went wrong.
        source: WriteError,
    },
}

/// Reads the whole file once and returns the kind of every target name: a
/// person iff its speaking flag is non-zero (1 or −1) on some line, since
/// objects always have 0; otherwise an object.
pub fn scan_target_kinds(path: impl AsRef<Path>) -> Result<HashMap<String, TargetKind>, IdiapError> {
    let mut kinds = HashMap::new();
    for frame in IdiapReader::open(path, super::DEFAULT_FPS)? {
        for target in frame?.targets {
            let kind = kinds.entry(target.name).or_insert(TargetKind::Object);
            if target.speaking != 0 {
                *kind = TargetKind::Person;
            }
        }
    }
    Ok(kinds)
}

/// Converts the file at `path` into records, reading it twice: once for
/// [`scan_target_kinds`], once to convert.
pub fn open_idiap_records(path: impl AsRef<Path>, fps: f64) -> Result<IdiapRecords<Source>, IdiapError> {
    let path = path.as_ref();
    let reader = IdiapReader::open(path, fps)?;
    let kinds = scan_target_kinds(path)?;
    Ok(idiap_to_records(reader).with_target_kinds(kinds))
}

/// Converts one or several idiap-txt files (one subject each) into one
/// session recording at `output` (gzip when it ends with `.gz`), merged by
/// `t`. Returns the number of records written.
///
/// The header's name is the input's file stem (or `idiap-<n>-subjects`);
/// its notes and extra fields (`source`, `fps`, `inputs`) say where the data
/// came from. See the [module docs](super) for what a merged recording means.
pub fn convert_idiap_files<P: AsRef<Path>>(
    inputs: &[P],
    fps: f64,
    output: impl AsRef<Path>,
) -> Result<u64, ConvertError> {
    let output = output.as_ref();
    let write_error = |source| ConvertError::Write {
        path: output.display().to_string(),
        source,
    };
    if inputs.is_empty() {
        return Err(ConvertError::NoInput);
    }
    let streams = inputs
        .iter()
        .map(|p| open_idiap_records(p, fps))
        .collect::<Result<Vec<_>, _>>()?;
    let names: Vec<String> = inputs.iter().map(|p| p.as_ref().display().to_string()).collect();
    let mut header = Header::new(match inputs {
        [one] => one
            .as_ref()
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "idiap".into()),
        many => format!("idiap-{}-subjects", many.len()),
    });
    header.notes = Some(format!(
        "converted from idiap-txt at {fps} fps; world frame = each subject's HCS; \
         target ids are <subject>/<target>; only per-user processing is meaningful"
    ));
    header.extra.insert("source".into(), "idiap-txt".into());
    header.extra.insert("fps".into(), fps.into());
    header.extra.insert("inputs".into(), names.into());

    let mut writer = RecordingWriter::create(output).map_err(write_error)?;
    writer.write_header(&header).map_err(write_error)?;
    let mut count = 0;
    for record in merge_by_time(streams) {
        writer.write(&record?).map_err(write_error)?;
        count += 1;
    }
    writer.finish().map_err(write_error)?;
    Ok(count)
}
