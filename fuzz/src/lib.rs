//! The bodies of gazecal's fuzz targets, one module per target, each with a
//! `run(&[u8])` that must never panic on any input. The libFuzzer binaries in
//! `fuzz_targets/` call them, and the workspace test `fuzz_corpus` (crate
//! gazecal-tests) includes the same files to replay the committed corpus on
//! stable, so both run exactly the same code.

// The service's conversion of payloads to session records and its IPC
// thread's scene, compiled here from their own files (they use nothing else
// of the service): depending on the whole service would build its store
// (SQLite), ports and command line with the sanitizers too, a third of a
// cold `cargo fuzz build`. The workspace's copy of these bodies
// (`tests/tests/suite.rs`) names the service's own modules instead.
#[path = "../../services/src/convert.rs"]
pub mod convert;
#[path = "../../services/src/scene.rs"]
pub mod scene;

pub mod idiap_txt;
pub mod payload_validation;
pub mod pipeline;
pub mod session_recording;
