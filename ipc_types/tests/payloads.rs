//! The payload crate's tests in one test binary (one link instead of one per
//! file): the payloads over real iceoryx2 shared memory (`ipc`), the byte
//! layout against `src/layout.md` (`layout`), and the validation of every
//! field (`validation`). Each module is one concern, named as its file.

mod ipc;
mod layout;
mod validation;
