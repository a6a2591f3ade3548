//! The streaming session-recording reader.

use std::collections::VecDeque;
use std::io::BufRead;
use std::path::Path;

use rayon::prelude::*;
use serde_json::Value;

use crate::error::{Problem, ReadError};
use crate::io::{display_name, open_source, read_line, Source};
use crate::line::{self, LineFailure};
use crate::parse;
use crate::record::{Header, Record};
use crate::validate::{Failure, Validator};

/// A parsed line: its `type` and the whole object.
type TypedObject = (String, serde_json::Map<String, Value>);

/// One record line parsed on its own: a record, `None` for an unknown type,
/// or what is wrong with the line.
type Parsed = Result<Option<Record>, LineFailure>;

/// Reads a recording line by line: the header when constructed, then one
/// validated [`Record`] per iteration.
///
/// Memory is one line plus the validation state (current target ids and each
/// user's latest gaze time), so arbitrarily long sessions stream. Records of
/// unknown `type` are skipped (they are not checked for order either), unknown
/// fields are ignored. The first error ends the iteration: after yielding an
/// `Err`, the iterator yields `None`, since nothing after a broken line can be
/// trusted.
///
/// For bulk reading, [`parse_ahead`](Self::parse_ahead) makes the reader
/// parse blocks of lines on all cores; records, errors and line numbers stay
/// exactly those of the line-by-line reading.
pub struct RecordingReader<R> {
    source: R,
    name: String,
    /// The line of the latest record or error returned (or of the header).
    line: u64,
    buf: Vec<u8>,
    header: Header,
    validator: Validator,
    done: bool,
    ahead: Ahead,
}

/// Lines read from the source and parsed, waiting to be validated in order.
#[derive(Default)]
struct Ahead {
    /// Lines per block; 0 or 1 reads line by line.
    lines: usize,
    /// The lines parsed, in order.
    parsed: VecDeque<Parsed>,
    /// A read error met after the lines in `parsed`, with its line number.
    failed: Option<(u64, std::io::Error)>,
    /// Lines read from the source so far, header included.
    lines_read: u64,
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
            ahead: Ahead::default(),
        };
        reader.header = reader.read_header()?;
        reader.ahead.lines_read = reader.line;
        Ok(reader)
    }

    /// Reads `lines` lines ahead of the caller and parses them in parallel
    /// (on rayon's pool), checking them in order afterwards: for bulk reading,
    /// where parsing is the bottleneck. Memory grows by `lines` lines and
    /// records; the iterator yields exactly what line-by-line reading does
    /// (records, the first error, [`line`](Self::line) after each item). A
    /// value of 0 or 1 reads line by line, the default, which suits readers
    /// that wait between records (a paced replay).
    pub fn parse_ahead(mut self, lines: usize) -> Self {
        self.ahead.lines = lines;
        self
    }

    /// The header read on construction.
    pub fn header(&self) -> &Header {
        &self.header
    }

    /// The display name used in error messages.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The number of the line of the latest record or error returned
    /// (1-based; 1 after the header; a skipped line of unknown type counts
    /// once a later record is returned).
    pub fn line(&self) -> u64 {
        self.line
    }

    fn error(&self, field: Option<String>, problem: Problem) -> ReadError {
        ReadError::new(&self.name, self.line, field, problem)
    }

    fn failure(&self, (field, problem): Failure) -> ReadError {
        self.error(Some(field), problem)
    }

    /// Reads the next line as a JSON object and its `type` (the header line:
    /// its unknown fields are kept, so it is read into a `Value`); `Ok(None)`
    /// at the end of the input.
    fn next_object(&mut self) -> Result<Option<TypedObject>, ReadError> {
        let Some(text) = next_text(&mut self.source, &mut self.buf, &self.name, &mut self.line)? else {
            return Ok(None);
        };
        let value: Value = serde_json::from_str(text).map_err(|e| {
            let (field, problem) = line::syntax_failure(text, &e);
            ReadError::new(&self.name, self.line, field, problem)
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
        if self.ahead.lines > 1 {
            return self.read_record_ahead();
        }
        loop {
            let more = read_line(&mut self.source, &mut self.buf)
                .map_err(|e| ReadError::new(&self.name, self.line + 1, None, Problem::Io(e)))?;
            if !more {
                return Ok(None);
            }
            self.line += 1;
            let parsed = parse_line(&self.buf);
            let Some(record) = parsed.map_err(|(field, problem)| self.error(field, problem))? else {
                continue;
            };
            self.validator
                .accept(&record, self.line)
                .map_err(|f| self.failure(f))?;
            return Ok(Some(record));
        }
    }
}

impl<R: BufRead> RecordingReader<R> {
    /// [`Self::read_record`] from blocks parsed ahead.
    fn read_record_ahead(&mut self) -> Result<Option<Record>, ReadError> {
        loop {
            if self.ahead.parsed.is_empty() {
                if let Some((line, error)) = self.ahead.failed.take() {
                    return Err(ReadError::new(&self.name, line, None, Problem::Io(error)));
                }
                if !self.read_block() {
                    return Ok(None);
                }
            }
            let Some(parsed) = self.ahead.parsed.pop_front() else {
                continue;
            };
            self.line += 1;
            let Some(record) = parsed.map_err(|(field, problem)| self.error(field, problem))? else {
                continue;
            };
            self.validator
                .accept(&record, self.line)
                .map_err(|f| self.failure(f))?;
            return Ok(Some(record));
        }
    }

    /// Reads and parses the next block of lines; `false` when there is
    /// nothing more (no line, no error).
    fn read_block(&mut self) -> bool {
        let ahead = &mut self.ahead;
        let block = Block::read(&mut self.source, ahead.lines, &mut ahead.lines_read);
        ahead.parsed.extend(block.parsed);
        ahead.failed = block.failed;
        !ahead.parsed.is_empty() || ahead.failed.is_some()
    }
}

/// Lines read and parsed together, with the read error that ended them.
struct Block {
    parsed: Vec<Parsed>,
    /// A read error met after the lines in `parsed`, with its line number.
    failed: Option<(u64, std::io::Error)>,
}

impl Block {
    /// Reads up to `lines` lines of `source` (counting them in
    /// `lines_read`) and parses them in parallel on rayon's pool.
    fn read(source: &mut impl BufRead, lines: usize, lines_read: &mut u64) -> Block {
        let (mut text, mut ends) = (Vec::new(), Vec::with_capacity(lines));
        let mut failed = None;
        while ends.len() < lines {
            match source.read_until(b'\n', &mut text) {
                Ok(0) => break,
                Ok(_) => {
                    if text.last() == Some(&b'\n') {
                        text.pop();
                    }
                    ends.push(text.len());
                    *lines_read += 1;
                }
                Err(error) => {
                    failed = Some((*lines_read + 1, error));
                    break;
                }
            }
        }
        let parsed: Vec<Parsed> = (0..ends.len())
            .into_par_iter()
            .with_min_len(64)
            .map(|i| {
                let start = if i == 0 { 0 } else { ends[i - 1] };
                parse_line(&text[start..ends[i]])
            })
            .collect();
        Block { parsed, failed }
    }

    /// True when the block holds neither a line nor an error: the end.
    fn is_end(&self) -> bool {
        self.parsed.is_empty() && self.failed.is_none()
    }
}

impl<R: BufRead + Send> RecordingReader<R> {
    /// Hands every remaining record to `f`, in order, while the next block
    /// of lines is read and parsed on rayon's other threads: what the
    /// iterator does with [`parse_ahead`](Self::parse_ahead), but with the
    /// caller's work on one block overlapping the parse of the next (the
    /// iterator parses a block only once the caller has taken every record
    /// of the one before, leaving the other cores idle meanwhile).
    ///
    /// Stops at the first error, which is exactly the one the iterator
    /// would yield (same line, same field, same problem), or the first
    /// error of `f`. Blocks have the [`parse_ahead`](Self::parse_ahead)
    /// size, at least 64 lines. Waiting on the next block never blocks a
    /// rayon thread: the two halves run under `rayon::join`, whose waiting
    /// side takes on other work. Memory is two blocks of lines and records.
    pub fn try_for_each_pipelined<E, F>(mut self, mut f: F) -> Result<(), E>
    where
        E: From<ReadError> + Send,
        F: FnMut(Record) -> Result<(), E> + Send,
    {
        if self.done {
            return Ok(());
        }
        // Whatever the iterator had already read ahead comes first.
        while !self.ahead.parsed.is_empty() || self.ahead.failed.is_some() {
            match self.read_record_ahead() {
                Ok(Some(record)) => f(record)?,
                Ok(None) => return Ok(()),
                Err(e) => return Err(e.into()),
            }
        }
        let lines = self.ahead.lines.max(64);
        let RecordingReader {
            mut source,
            name,
            mut line,
            mut validator,
            ahead: Ahead { mut lines_read, .. },
            ..
        } = self;
        let mut block = Block::read(&mut source, lines, &mut lines_read);
        while !block.is_end() {
            let Block { parsed, failed } = block;
            // Nothing is read after a read error.
            let more = failed.is_none();
            let (taken, next) = rayon::join(
                || -> Result<(), E> {
                    for parsed in parsed {
                        line += 1;
                        let record =
                            parsed.map_err(|(field, problem)| ReadError::new(&name, line, field, problem))?;
                        let Some(record) = record else {
                            continue;
                        };
                        validator
                            .accept(&record, line)
                            .map_err(|(field, problem)| ReadError::new(&name, line, Some(field), problem))?;
                        f(record)?;
                    }
                    match failed {
                        Some((at, error)) => Err(ReadError::new(&name, at, None, Problem::Io(error)).into()),
                        None => Ok(()),
                    }
                },
                || match more {
                    true => Block::read(&mut source, lines, &mut lines_read),
                    false => Block {
                        parsed: Vec::new(),
                        failed: None,
                    },
                },
            );
            taken?;
            block = next;
        }
        Ok(())
    }
}

/// Checks and parses one record line on its own (no other line needed).
fn parse_line(bytes: &[u8]) -> Parsed {
    let text = std::str::from_utf8(bytes).map_err(|_| (None, Problem::NotUtf8))?;
    if text.trim().is_empty() {
        return Err((None, Problem::BlankLine));
    }
    line::record_line(text)
}

/// Reads the next line of `source` into `buf` (without its `\n`), counting
/// it in `line`, and returns it as text once it is known to be UTF-8 and not
/// blank; `Ok(None)` at the end of the input.
fn next_text<'b>(
    source: &mut impl BufRead,
    buf: &'b mut Vec<u8>,
    name: &str,
    line: &mut u64,
) -> Result<Option<&'b str>, ReadError> {
    let more = read_line(source, buf).map_err(|e| ReadError::new(name, *line + 1, None, Problem::Io(e)))?;
    if !more {
        return Ok(None);
    }
    *line += 1;
    let text = std::str::from_utf8(buf).map_err(|_| ReadError::new(name, *line, None, Problem::NotUtf8))?;
    if text.trim().is_empty() {
        return Err(ReadError::new(name, *line, None, Problem::BlankLine));
    }
    Ok(Some(text))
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
