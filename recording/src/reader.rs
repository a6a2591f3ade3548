//! The streaming session-recording reader.

use std::io::BufRead;
use std::path::Path;

use serde_json::Value;

use crate::error::{Problem, ReadError};
use crate::io::{display_name, open_source, read_line, Source};
use crate::parse;
use crate::record::{Header, Record};
use crate::validate::{Failure, Validator};

/// A parsed line: its `type` and the whole object.
type TypedObject = (String, serde_json::Map<String, Value>);

/// Reads a recording line by line: the header when constructed, then one
/// validated [`Record`] per iteration.
///
/// Memory is one line plus the validation state (current target ids and each
/// user's latest gaze time), so arbitrarily long sessions stream. Records of
/// unknown `type` are skipped (they are not checked for order either), unknown
/// fields are ignored. The first error ends the iteration: after yielding an
/// `Err`, the iterator yields `None`, since nothing after a broken line can be
/// trusted.
pub struct RecordingReader<R> {
    source: R,
    name: String,
    line: u64,
    buf: Vec<u8>,
    header: Header,
    validator: Validator,
    done: bool,
}

impl RecordingReader<Source> {
    /// Opens the file at `path`, gzip-compressed or not (detected from the
    /// gzip magic bytes, so `.jsonl.gz` and `.jsonl` both work), and reads
    /// its header. Errors name the path as given.
    pub fn open(path: impl AsRef<Path>) -> Result<Self, ReadError> {
        let path = path.as_ref();
        let name = display_name(path);
        let source = open_source(path).map_err(|e| ReadError::new(&name, 0, None, Problem::Io(e)))?;
        RecordingReader::new(source, name)
    }
}

impl<R: BufRead> RecordingReader<R> {
    /// Reads from an already open, uncompressed source (wrap a gzip stream in
    /// `flate2::bufread::MultiGzDecoder` first); `display_name` is the name
    /// used in error messages. Reads and checks the header.
    pub fn new(source: R, display_name: impl Into<String>) -> Result<Self, ReadError> {
        let mut reader = RecordingReader {
            source,
            name: display_name.into(),
            line: 0,
            buf: Vec::new(),
            header: Header::default(),
            validator: Validator::default(),
            done: false,
        };
        reader.header = reader.read_header()?;
        Ok(reader)
    }

    /// The header read on construction.
    pub fn header(&self) -> &Header {
        &self.header
    }

    /// The display name used in error messages.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The number of the last line read (1-based; 1 after the header).
    pub fn line(&self) -> u64 {
        self.line
    }

    fn error(&self, field: Option<String>, problem: Problem) -> ReadError {
        ReadError::new(&self.name, self.line, field, problem)
    }

    fn failure(&self, (field, problem): Failure) -> ReadError {
        self.error(Some(field), problem)
    }

    /// Reads the next line as a JSON object and its `type`; `Ok(None)` at
    /// the end of the input.
    fn next_object(&mut self) -> Result<Option<TypedObject>, ReadError> {
        let more = read_line(&mut self.source, &mut self.buf)
            .map_err(|e| ReadError::new(&self.name, self.line + 1, None, Problem::Io(e)))?;
        if !more {
            return Ok(None);
        }
        self.line += 1;
        let text = std::str::from_utf8(&self.buf).map_err(|_| self.error(None, Problem::NotUtf8))?;
        if text.trim().is_empty() {
            return Err(self.error(None, Problem::BlankLine));
        }
        let value: Value = serde_json::from_str(text).map_err(|e| {
            let column = e.column();
            let message = e.to_string();
            let message = match message.rfind(" at line ") {
                Some(cut) => &message[..cut],
                None => &message,
            };
            let truncated = if e.is_eof() { "truncated line: " } else { "" };
            let problem = Problem::Syntax(format!("{truncated}{message} at column {column}"));
            self.error(parse::field_at(text, column), problem)
        })?;
        let Value::Object(obj) = value else {
            return Err(self.error(None, Problem::NotAnObject));
        };
        let kind = match obj.get("type") {
            None => return Err(self.error(Some("type".into()), Problem::Missing)),
            Some(Value::String(kind)) => kind.clone(),
            Some(other) => {
                let found = parse::json_type(other);
                let problem = Problem::WrongType {
                    expected: "a string",
                    found,
                };
                return Err(self.error(Some("type".into()), problem));
            }
        };
        Ok(Some((kind, obj)))
    }

    fn read_header(&mut self) -> Result<Header, ReadError> {
        let Some((kind, obj)) = self.next_object()? else {
            return Err(ReadError::new(&self.name, 1, None, Problem::Empty));
        };
        if kind != "header" {
            return Err(self.error(Some("type".into()), Problem::NotHeader(kind)));
        }
        parse::header(&obj).map_err(|f| self.failure(f))
    }

    fn read_record(&mut self) -> Result<Option<Record>, ReadError> {
        loop {
            let Some((kind, obj)) = self.next_object()? else {
                return Ok(None);
            };
            if kind == "header" {
                return Err(self.error(Some("type".into()), Problem::HeaderRepeated));
            }
            let Some(record) = parse::record(&kind, &obj).map_err(|f| self.failure(f))? else {
                continue;
            };
            self.validator
                .accept(&record, self.line)
                .map_err(|f| self.failure(f))?;
            return Ok(Some(record));
        }
    }
}

impl<R: BufRead> Iterator for RecordingReader<R> {
    type Item = Result<Record, ReadError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.done {
            return None;
        }
        let result = self.read_record().transpose();
        if !matches!(result, Some(Ok(_))) {
            self.done = true;
        }
        result
    }
}
