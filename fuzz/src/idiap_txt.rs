//! Target `idiap_txt`: arbitrary bytes as an idiap-txt file (plain, or gzip
//! when they start with the gzip magic) through [`IdiapReader`] and the
//! streaming conversion to session records ([`idiap_to_records`]).
//!
//! Errors are expected; a panic is a bug. At the default 30 fps every
//! converted record goes through the [`Pipeline`](crate::pipeline::Pipeline):
//! a conversion must produce a valid recording (the writer accepts it, it
//! reads back unchanged) that the session adapter and the calibrators take.
//! A second pass at the smallest positive frame rate (the reader accepts any
//! positive finite one) checks that even then every record is valid.

use std::io::BufRead;

use flate2::bufread::MultiGzDecoder;
use gazecal_recording::idiap::{idiap_to_records, IdiapReader, DEFAULT_FPS};
use gazecal_recording::{Header, RecordingWriter};

use crate::pipeline::Pipeline;

/// The two bytes every gzip stream starts with.
const GZIP_MAGIC: [u8; 2] = [0x1f, 0x8b];

/// Reads `data` as an idiap-txt file, converts it and checks the invariants.
pub fn run(data: &[u8]) {
    if data.starts_with(&GZIP_MAGIC) {
        let source = || std::io::BufReader::new(MultiGzDecoder::new(data));
        convert(source(), DEFAULT_FPS);
        convert_tiny_fps(source());
    } else {
        convert(data, DEFAULT_FPS);
        convert_tiny_fps(data);
    }
}

fn convert(source: impl BufRead, fps: f64) {
    let Ok(reader) = IdiapReader::new(source, "fuzz.txt", fps) else {
        panic!("IdiapReader refuses the frame rate {fps}");
    };
    let mut pipeline = Pipeline::new(&Header::new("fuzz"));
    for record in idiap_to_records(reader) {
        match record {
            Ok(record) => pipeline.push(record),
            // The message names the line and column; building it must not panic.
            Err(e) => drop(e.to_string()),
        }
    }
    pipeline.finish();
}

fn convert_tiny_fps(source: impl BufRead) {
    let fps = f64::MIN_POSITIVE;
    let Ok(reader) = IdiapReader::new(source, "fuzz.txt", fps) else {
        panic!("IdiapReader refuses the frame rate {fps}");
    };
    let mut writer = RecordingWriter::new(std::io::sink());
    if let Err(e) = writer.write_header(&Header::new("fuzz")) {
        panic!("header refused: {e}");
    }
    for record in idiap_to_records(reader) {
        match record {
            Ok(record) => {
                if let Err(e) = writer.write(&record) {
                    panic!("at {fps} fps the converter produced {record:?}, which is invalid: {e}");
                }
            }
            Err(e) => drop(e.to_string()),
        }
    }
}
