//! Replays every committed fuzz input (`fuzz/corpus/<target>/`) through the
//! fuzz targets' own bodies, on stable, in the normal test suite: a corpus
//! file that makes a body panic (a crash the fuzzer found, kept as a
//! regression input, or an invariant broken by a later change) fails here.
//!
//! The bodies are the very files the libFuzzer binaries use (`fuzz/src/`),
//! included as modules at the root of this test binary (`suite.rs`; they name
//! each other `crate::pipeline`, as in the fuzz crate), so there is one copy of
//! each.

use std::path::{Path, PathBuf};

use crate::{idiap_txt, payload_validation, pipeline, session_recording};

fn corpus(target: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../fuzz/corpus")
        .join(target)
}

/// Runs `body` on every file of the target's corpus; fails listing every
/// input that panicked. Returns how many inputs ran.
fn replay(target: &str, body: fn(&[u8])) -> usize {
    let dir = corpus(target);
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|entry| entry.expect("corpus entry").path())
        .filter(|path| path.is_file())
        .collect();
    files.sort();
    let mut panicked = Vec::new();
    for path in &files {
        let data = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        if std::panic::catch_unwind(|| body(&data)).is_err() {
            panicked.push(path.display().to_string());
        }
    }
    assert!(
        panicked.is_empty(),
        "{target}: inputs that panic:\n{}",
        panicked.join("\n")
    );
    files.len()
}

#[test]
fn session_recording_corpus_never_panics() {
    let n = replay("session_recording", session_recording::run);
    assert!(n >= 10, "the session_recording corpus has only {n} inputs");
}

#[test]
fn idiap_txt_corpus_never_panics() {
    let n = replay("idiap_txt", idiap_txt::run);
    assert!(n >= 5, "the idiap_txt corpus has only {n} inputs");
}

#[test]
fn payload_validation_corpus_never_panics() {
    let n = replay("payload_validation", payload_validation::run);
    assert!(n >= 9, "the payload_validation corpus has only {n} inputs");
}

/// The bodies' checks can fail: a record that the recording writer refuses
/// (here the removal of a target that never was there) makes the pipeline
/// panic, as it must for a record that a reader or converter yielded.
#[test]
fn the_pipeline_panics_on_an_invalid_record() {
    let result = std::panic::catch_unwind(|| {
        let header = gazecal_recording::Header::new("t");
        let mut p = pipeline::Pipeline::new(&header);
        p.push(gazecal_recording::Record::TargetGone {
            t: 0.0,
            id: "never-there".into(),
        });
    });
    assert!(
        result.is_err(),
        "the pipeline must panic on a record the writer refuses"
    );
}
