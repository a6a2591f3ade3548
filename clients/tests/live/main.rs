//! The client library's tests over real shared memory, in one test binary:
//! one binary links the clients and iceoryx2 once instead of once per file,
//! which is most of the test build's time. Each module is one concern, named
//! as its file.

#[path = "../common/mod.rs"]
mod common;

mod consumers;
mod control;
mod publishers;
