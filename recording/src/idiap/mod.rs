//! The paper's published per-frame text format ("idiap-txt", see
//! `spec/idiap-txt.md`): reading it, and converting it to session records.
//!
//! * [`IdiapReader`] streams the lines of one file as typed [`IdiapFrame`]s.
//! * [`idiap_to_records`] / [`IdiapRecords`] convert one subject's frames to
//!   [`Record`](crate::Record)s (the rules are in the [`convert`] docs).
//! * [`open_idiap_records`] does the same from a path, with a first pass
//!   ([`scan_target_kinds`]) that fixes each target's kind.
//! * [`convert_idiap_files`] converts several files (several subjects) into
//!   one recording, merged by `t`. Each subject keeps its own HCS as world
//!   frame and its targets are named `<subject>/<target>`, so such a
//!   recording is only meaningful per user (calibrating and scoring each
//!   user on their own targets), never across users.

pub mod convert;
mod error;
mod files;
mod frame;
mod reader;

pub use convert::{idiap_to_records, target_id, yaw_pitch, IdiapRecords};
pub use error::{column_name, IdiapError, IdiapProblem};
pub use files::{convert_idiap_files, open_idiap_records, scan_target_kinds, ConvertError};
pub use frame::{IdiapFrame, IdiapTarget, IdiapVfoa};
pub use reader::{IdiapReader, DEFAULT_FPS};
