//! libFuzzer entry point; the body is [`gazecal_fuzz::session_recording::run`], shared with the
//! corpus replay test of `cargo test` (tests/tests/fuzz_corpus.rs).
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| gazecal_fuzz::session_recording::run(data));
