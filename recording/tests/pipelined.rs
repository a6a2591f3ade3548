//! `RecordingReader::try_for_each_pipelined` hands over exactly the records
//! and the first error that reading line by line gives, over many blocks:
//! whatever breaks a long recording (a syntax error, a check spanning
//! lines, a read error, the caller's own error) and wherever it is.

use std::io::{BufRead, BufReader, Read};

use gazecal_recording::{ReadError, Record, RecordingReader};

const HEADER: &str = r#"{"type":"header","format":"gaze-session","version":1,"name":"m"}"#;

/// A valid recording of `n` record lines: targets, gaze frames with their
/// truth, and lines of an unknown type (skipped, yet counted as lines).
fn recording(n: usize) -> Vec<String> {
    let mut lines = vec![HEADER.to_string()];
    for i in 0..n {
        let t = i as f64 / 30.0;
        lines.push(match i % 5 {
            0 => format!(r#"{{"type":"target","t":{t},"id":"p2","kind":"person","pos":[0.8,1.1,{i}.5]}}"#),
            1 | 2 => format!(
                r#"{{"type":"gaze","t":{t},"user":"p1","eye":[0.0,1.1,0.0],"head_rot":[1.0,0.0,0.0,0.0],"gaze":[0.2,-0.{i}],"head":[0.3,0.1]}}"#
            ),
            3 => format!(r#"{{"type":"imu","t":{t},"acc":[1,2,{i}]}}"#),
            _ => format!(r#"{{"type":"speech","t":{t},"id":"p2","speaking":{}}}"#, i % 2 == 0),
        });
    }
    lines
}

fn text(lines: &[String]) -> String {
    let mut text = lines.join("\n");
    text.push('\n');
    text
}

/// What a reader yields line by line: the records up to the first error,
/// and that error's message.
fn by_line<R: BufRead>(reader: RecordingReader<R>) -> (Vec<Record>, Option<String>) {
    let mut records = Vec::new();
    for item in reader {
        match item {
            Ok(record) => records.push(record),
            Err(e) => return (records, Some(e.to_string())),
        }
    }
    (records, None)
}

/// The pipelined reading's records and error, the caller stopping with its
/// own error after `stop_after` records if given.
fn pipelined<R: BufRead + Send>(
    reader: RecordingReader<R>,
    stop_after: Option<usize>,
) -> (Vec<Record>, Option<String>) {
    let mut records = Vec::new();
    let outcome = reader.try_for_each_pipelined(|record| {
        if Some(records.len()) == stop_after {
            return Err(Stop::Caller);
        }
        records.push(record);
        Ok(())
    });
    let error = match outcome {
        Ok(()) => None,
        Err(Stop::Read(e)) => Some(e),
        Err(Stop::Caller) => Some("stopped by the caller".to_string()),
    };
    (records, error)
}

#[derive(Debug)]
enum Stop {
    Read(String),
    Caller,
}

impl From<ReadError> for Stop {
    fn from(e: ReadError) -> Self {
        Stop::Read(e.to_string())
    }
}

fn open(text: &str, ahead: usize) -> RecordingReader<&[u8]> {
    match RecordingReader::new(text.as_bytes(), "long.jsonl") {
        Ok(reader) => reader.parse_ahead(ahead),
        Err(e) => panic!("header: {e}"),
    }
}

/// Line by line and pipelined (blocks of several sizes) agree on `text`.
fn agree(text: &str) -> (Vec<Record>, Option<String>) {
    let expected = by_line(open(text, 0));
    for ahead in [0, 64, 100, 4096] {
        let got = pipelined(open(text, ahead), None);
        assert_eq!(got.1, expected.1, "error, blocks of {ahead}");
        assert!(got.0 == expected.0, "records, blocks of {ahead}");
    }
    expected
}

#[test]
fn a_long_valid_recording_is_read_whole() {
    let (records, error) = agree(&text(&recording(2000)));
    assert_eq!(error, None);
    assert_eq!(records.len(), 1600, "every line but the 400 of unknown type");
}

#[test]
fn the_first_error_is_the_one_reported_wherever_it_is() {
    let base = recording(1000);
    for at in [1, 63, 64, 65, 500, 999, 1000] {
        for (what, line) in [
            ("syntax", r#"{"type":"gaze","t":1e999}"#.to_string()),
            (
                "decreasing t",
                r#"{"type":"speech","t":-1.0,"id":"p2","speaking":true}"#.to_string(),
            ),
            (
                "unknown id",
                format!(r#"{{"type":"target_gone","t":{},"id":"nobody"}}"#, 40.0),
            ),
        ] {
            if what == "decreasing t" && at == 1 {
                continue; // no earlier record to decrease from
            }
            let mut lines = base.clone();
            lines[at] = line;
            // A later error, in the same block or the next, is never the
            // one reported.
            for later in [at + 5, at + 80] {
                if let Some(slot) = lines.get_mut(later) {
                    *slot = "not json".to_string();
                }
            }
            let (records, error) = agree(&text(&lines));
            let error = error.unwrap_or_else(|| panic!("{what} at {at}: no error"));
            assert!(
                error.starts_with(&format!("long.jsonl:{}:", at + 1)),
                "{what} at {at}: {error}"
            );
            assert!(records.len() <= at, "{what} at {at}");
        }
    }
}

/// A source whose bytes end in a read error after `limit` bytes.
struct Failing<'a> {
    bytes: &'a [u8],
    limit: usize,
}

impl Read for Failing<'_> {
    fn read(&mut self, out: &mut [u8]) -> std::io::Result<usize> {
        if self.limit == 0 {
            return Err(std::io::Error::other("disk on fire"));
        }
        let n = out.len().min(self.limit).min(self.bytes.len());
        out[..n].copy_from_slice(&self.bytes[..n]);
        self.bytes = &self.bytes[n..];
        self.limit -= n;
        Ok(n)
    }
}

#[test]
fn a_read_error_ends_the_records_where_line_by_line_reading_meets_it() {
    let text = text(&recording(1000));
    for limit in [HEADER.len() + 1, 5_000, 40_000, text.len() - 10] {
        let open = |ahead: usize| {
            let source = BufReader::with_capacity(
                512,
                Failing {
                    bytes: text.as_bytes(),
                    limit,
                },
            );
            match RecordingReader::new(source, "long.jsonl") {
                Ok(reader) => reader.parse_ahead(ahead),
                Err(e) => panic!("header: {e}"),
            }
        };
        let expected = by_line(open(0));
        let message = expected.1.clone().unwrap_or_default();
        assert!(message.contains("disk on fire"), "{limit}: {message}");
        for ahead in [0, 64, 300] {
            let got = pipelined(open(ahead), None);
            assert_eq!(got.1, expected.1, "limit {limit}, blocks of {ahead}");
            assert!(got.0 == expected.0, "limit {limit}, blocks of {ahead}");
        }
    }
}

#[test]
fn the_callers_error_stops_the_reading_at_once() {
    let text = text(&recording(1000));
    let all = by_line(open(&text, 0)).0;
    for stop in [0, 1, 50, 51, 700] {
        let (records, error) = pipelined(open(&text, 64), Some(stop));
        assert_eq!(error.as_deref(), Some("stopped by the caller"));
        assert!(records[..] == all[..stop], "stop after {stop}");
    }
}

#[test]
fn records_the_iterator_already_read_ahead_come_first() {
    let text = text(&recording(1000));
    let all = by_line(open(&text, 0)).0;
    let mut reader = open(&text, 100);
    let first: Vec<Record> = reader
        .by_ref()
        .take(30)
        .map(|r| r.unwrap_or_else(|e| panic!("{e}")))
        .collect();
    let (rest, error) = pipelined(reader, None);
    assert_eq!(error, None);
    assert!(first[..] == all[..30] && rest[..] == all[30..]);
}
