//! The bodies of gazecal's fuzz targets, one module per target, each with a
//! `run(&[u8])` that must never panic on any input. The libFuzzer binaries in
//! `fuzz_targets/` call them, and the workspace test `fuzz_corpus` (crate
//! gazecal-tests) includes the same files to replay the committed corpus on
//! stable, so both run exactly the same code.

pub mod idiap_txt;
pub mod payload_validation;
pub mod pipeline;
pub mod session_recording;
