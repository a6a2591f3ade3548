//! The recording crate's tests in one test binary (one link instead of one
//! per file): the published idiap-txt files (`idiap`), malformed recordings
//! named by file, line and field (`malformed`), the pipelined reader against
//! line-by-line reading (`pipelined`), and bit-exact round trips
//! (`roundtrip`). Each module is one concern, named as its file.

mod idiap;
mod malformed;
mod pipelined;
mod roundtrip;
