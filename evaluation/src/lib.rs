//! # gazecal-eval
//!
//! Scores gazecal's calibration on session recordings the way the paper's
//! Tables 1–3 do, for `gazecal eval` (`spec/eval-json-v1.md`), and computes
//! the labelling statistics of its Fig. 7–8 for `gazecal priors`.
//!
//! Data flows:
//! - [`source`] opens a recording (session JSON Lines, gzip or not, or an
//!   idiap-txt file) as a stream of records, one at a time;
//! - [`session`] is the adapter from records to the engine (scene, speaking
//!   state, per-user weak labellers) — pure, the same code a live service
//!   can run;
//! - [`data`] keeps, per user, compact per-frame arrays and the labels;
//! - [`protocol`] says what is evaluated (rows, options, seeds);
//! - [`offline`] and [`online`] calibrate one user for one row, [`score`]
//!   scores by the recording spec's conventions;
//! - [`evaluate`] runs everything in parallel; [`report`] and [`table`]
//!   present it; [`plot`] draws it; [`labelstats`] measures the priors.
#![deny(missing_docs)]

pub mod data;
pub mod error;
pub mod evaluate;
pub mod labelstats;
pub mod offline;
pub mod online;
pub mod plot;
pub mod progress;
pub mod protocol;
pub mod report;
pub mod score;
pub mod session;
pub mod source;
pub mod table;

pub use error::EvalError;
pub use evaluate::{evaluate, Evaluation};
pub use progress::{NoProgress, Progress};
pub use protocol::{EvalConfig, Method, Mode, Row};
pub use report::EvalReport;
