//! The session-recording writer.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;

use flate2::write::GzEncoder;
use flate2::Compression;

use crate::error::WriteError;
use crate::io::{create_sink, wants_gzip};
use crate::record::{Header, Record};
use crate::validate::Validator;

/// Where the bytes go: straight to `W`, or through a gzip encoder.
enum Output<W: Write> {
    Plain(W),
    Gzip(GzEncoder<W>),
}

/// Writes a recording: [`write_header`](Self::write_header) once, then
/// [`write`](Self::write) per record, then [`finish`](Self::finish).
///
/// Each record is validated with the same rules as the reader (finite
/// numbers, non-decreasing `t`, unit quaternion, known target ids, a truth
/// record after its gaze record); a refused record is not written and the
/// writer stays usable. Numbers are written in the shortest form that reads
/// back bit-exactly (serde_json's ryu formatting), one JSON object per line.
pub struct RecordingWriter<W: Write> {
    output: Output<W>,
    line: u64,
    header_written: bool,
    validator: Validator,
    buf: Vec<u8>,
}

impl RecordingWriter<BufWriter<File>> {
    /// Creates (or truncates) the file at `path`; gzip-compressed when the
    /// path ends with `.gz`.
    pub fn create(path: impl AsRef<Path>) -> Result<Self, WriteError> {
        let path = path.as_ref();
        let sink = create_sink(path)?;
        Ok(if wants_gzip(path) {
            RecordingWriter::new_gzip(sink)
        } else {
            RecordingWriter::new(sink)
        })
    }
}

impl<W: Write> RecordingWriter<W> {
    /// Writes uncompressed JSON Lines to `inner` (buffer it if it is a file).
    pub fn new(inner: W) -> Self {
        Self::with_output(Output::Plain(inner))
    }

    /// Writes gzip-compressed JSON Lines to `inner`.
    pub fn new_gzip(inner: W) -> Self {
        Self::with_output(Output::Gzip(GzEncoder::new(inner, Compression::default())))
    }

    fn with_output(output: Output<W>) -> Self {
        RecordingWriter {
            output,
            line: 0,
            header_written: false,
            validator: Validator::default(),
            buf: Vec::new(),
        }
    }

    fn emit(&mut self) -> Result<(), WriteError> {
        self.buf.push(b'\n');
        match &mut self.output {
            Output::Plain(w) => w.write_all(&self.buf)?,
            Output::Gzip(w) => w.write_all(&self.buf)?,
        }
        self.line += 1;
        Ok(())
    }

    /// Writes the header line; must come first, exactly once.
    pub fn write_header(&mut self, header: &Header) -> Result<(), WriteError> {
        if self.header_written {
            return Err(WriteError::HeaderTwice);
        }
        self.buf.clear();
        serde_json::to_writer(&mut self.buf, header).map_err(std::io::Error::from)?;
        self.emit()?;
        self.header_written = true;
        Ok(())
    }

    /// Validates and writes one record. On a refusal nothing is written.
    pub fn write(&mut self, record: &Record) -> Result<(), WriteError> {
        if !self.header_written {
            return Err(WriteError::NoHeader);
        }
        let line = self.line + 1;
        self.validator
            .accept(record, line)
            .map_err(|(field, problem)| WriteError::Invalid { line, field, problem })?;
        self.buf.clear();
        serde_json::to_writer(&mut self.buf, record).map_err(std::io::Error::from)?;
        self.emit()
    }

    /// The number of lines written so far (header included).
    pub fn lines_written(&self) -> u64 {
        self.line
    }

    /// Finishes the gzip stream (if any), flushes, and returns the inner writer.
    pub fn finish(self) -> Result<W, WriteError> {
        let mut inner = match self.output {
            Output::Plain(w) => w,
            Output::Gzip(w) => w.finish()?,
        };
        inner.flush()?;
        Ok(inner)
    }
}
