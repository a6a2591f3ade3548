//! Target `session_recording`: arbitrary bytes as a session-recording-v1
//! file, plain or (when the bytes start with the gzip magic) gzip-compressed,
//! through the streaming [`RecordingReader`].
//!
//! Errors are expected; a panic is a bug. Every record the reader yields
//! goes through the [`Pipeline`](crate::pipeline::Pipeline) and its checks.

use std::io::BufRead;

use flate2::bufread::MultiGzDecoder;
use gazecal_recording::RecordingReader;

use crate::pipeline::Pipeline;

/// The two bytes every gzip stream starts with.
const GZIP_MAGIC: [u8; 2] = [0x1f, 0x8b];

/// Reads `data` as a recording and checks the invariants.
pub fn run(data: &[u8]) {
    if data.starts_with(&GZIP_MAGIC) {
        read(std::io::BufReader::new(MultiGzDecoder::new(data)));
    } else {
        read(data);
    }
}

fn read(source: impl BufRead) {
    let Ok(reader) = RecordingReader::new(source, "fuzz.jsonl") else {
        return;
    };
    let mut pipeline = Pipeline::new(reader.header());
    for record in reader {
        match record {
            Ok(record) => pipeline.push(record),
            // The message names the line and field; building it must not panic.
            Err(e) => drop(e.to_string()),
        }
    }
    // Whatever prefix was valid must survive a write/read cycle.
    pipeline.finish();
}
