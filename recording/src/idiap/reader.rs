//! The streaming idiap-txt reader.

use std::io::BufRead;
use std::path::Path;

use crate::io::{display_name, open_source, read_line, Source};

use super::error::{IdiapError, IdiapProblem};
use super::frame::{frame_index, parse_fields, IdiapFrame};

/// The frame rate assumed when none is known (the dataset's video rate).
pub const DEFAULT_FPS: f64 = 30.0;

/// Reads an idiap-txt file line by line, yielding one [`IdiapFrame`] per
/// data line.
///
/// Skipped, not errors: blank lines, comment lines (first non-blank
/// character `#`), and header lines before the first data line (a line whose
/// column 1 is not a number, e.g. `id,frameIndex,...`). A later line with a
/// non-numeric frame index is an error. Fields are trimmed; a single empty
/// field after the last target (a trailing comma) is ignored. The first error
/// ends the iteration.
pub struct IdiapReader<R> {
    source: R,
    name: String,
    fps: f64,
    line: u64,
    buf: Vec<u8>,
    seen_data: bool,
    done: bool,
}

impl IdiapReader<Source> {
    /// Opens the file at `path` (plain or gzip, detected from its magic
    /// bytes); `fps` converts frame indices into seconds.
    pub fn open(path: impl AsRef<Path>, fps: f64) -> Result<Self, IdiapError> {
        let path = path.as_ref();
        let name = display_name(path);
        let source = open_source(path).map_err(|e| IdiapError::new(&name, 0, None, IdiapProblem::Io(e)))?;
        IdiapReader::new(source, name, fps)
    }
}

impl<R: BufRead> IdiapReader<R> {
    /// Reads from an open source; `display_name` names it in errors. Fails
    /// when `fps` is not a positive finite number.
    pub fn new(source: R, display_name: impl Into<String>, fps: f64) -> Result<Self, IdiapError> {
        let name = display_name.into();
        if !(fps.is_finite() && fps > 0.0) {
            return Err(IdiapError::new(name, 0, None, IdiapProblem::InvalidFps(fps)));
        }
        Ok(IdiapReader {
            source,
            name,
            fps,
            line: 0,
            buf: Vec::new(),
            seen_data: false,
            done: false,
        })
    }

    /// The display name used in errors.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The frame rate, frames per second.
    pub fn fps(&self) -> f64 {
        self.fps
    }

    fn error(&self, column: Option<usize>, problem: IdiapProblem) -> IdiapError {
        IdiapError::new(&self.name, self.line, column, problem)
    }

    fn read_frame(&mut self) -> Result<Option<IdiapFrame>, IdiapError> {
        loop {
            let more = read_line(&mut self.source, &mut self.buf)
                .map_err(|e| IdiapError::new(&self.name, self.line + 1, None, IdiapProblem::Io(e)))?;
            if !more {
                return Ok(None);
            }
            self.line += 1;
            let text = std::str::from_utf8(&self.buf).map_err(|_| self.error(None, IdiapProblem::NotUtf8))?;
            let text = text.trim();
            if text.is_empty() || text.starts_with('#') {
                continue;
            }
            let mut fields: Vec<&str> = text.split(',').map(str::trim).collect();
            let index = match fields.get(1).and_then(|f| frame_index(f)) {
                None if !self.seen_data => continue,
                None => {
                    let found = fields.get(1).copied().unwrap_or_default().to_string();
                    return Err(self.error(Some(1), IdiapProblem::BadFrameIndex(found)));
                }
                Some(Err(problem)) => return Err(self.error(Some(1), problem)),
                Some(Ok(index)) => index,
            };
            self.seen_data = true;
            if fields.len() > 17 && (fields.len() - 17) % 5 == 1 && fields.last() == Some(&"") {
                fields.pop();
            }
            return parse_fields(&fields, self.line, index, self.fps)
                .map(Some)
                .map_err(|(column, problem)| self.error(Some(column), problem));
        }
    }
}

impl<R: BufRead> Iterator for IdiapReader<R> {
    type Item = Result<IdiapFrame, IdiapError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.done {
            return None;
        }
        let result = self.read_frame().transpose();
        if !matches!(result, Some(Ok(_))) {
            self.done = true;
        }
        result
    }
}
