//! gazecal's integration tests that need no binary of the command line, in one
//! test binary (a binary per file linked the engine, the evaluation and the
//! service again each time): the engine's behaviour on data with known answers,
//! the evaluation, the committed fuzz corpus, and the Python client against the
//! real service process. Each module is one concern, named as its file.

mod auto_choice;
mod degenerate;
mod eval_session;
mod eval_simulated;
mod extreme_streams;
mod fuzz_corpus;
mod geometry;
mod online;
mod priors;
mod python_client;
mod recovery;
mod warm_refits;

// The fuzz targets' bodies, at the root because they name each other
// `crate::pipeline` as in the fuzz crate; replayed by `fuzz_corpus`.
#[path = "../../fuzz/src/idiap_txt.rs"]
mod idiap_txt;
#[path = "../../fuzz/src/payload_validation.rs"]
mod payload_validation;
#[path = "../../fuzz/src/pipeline.rs"]
mod pipeline;
#[path = "../../fuzz/src/session_recording.rs"]
mod session_recording;
// What the fuzz crate compiles from the service's files, here the service's own.
use gazecal_service::{convert, scene};
