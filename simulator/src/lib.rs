//! # gazecal-simulator
//!
//! Realistic synthetic session recordings (`session-recording-v1`) for
//! testing unsupervised gaze calibration, after the paper's three datasets:
//! UBImpressed dyads ([`Scenario::DyadInterview`], [`Scenario::DyadDesk`]),
//! KTH-Idiap four-party meetings ([`Scenario::Meeting4`]) and ManiGaze
//! manipulation sessions ([`Scenario::ManipMt`], [`Scenario::ManipEt`],
//! [`Scenario::ManipOm`]).
//!
//! The simulator is independent of the method it tests (it does not use
//! `gazecal-engine`). It models people's attention (semi-Markov fixations,
//! aversions, blinks, conversation turn-taking with the listeners' and
//! speakers' gaze conventions and their exceptions, eye–hand coordination
//! in pick-and-place), head–eye coordination per person, a noisy voice
//! activity detector and action detector, and a remote gaze estimator's
//! errors per person. Every parameter is a named constant documented with
//! its value and source; see the crate's README.
//!
//! [`simulate`] streams the records in file order to a sink; memory does
//! not grow with the session length. Same scenario and seed, same records
//! (ChaCha8 streams per subsystem).
//!
//! ```
//! use gazecal_simulator::{simulate, Scenario};
//! let mut n = 0;
//! let summary = simulate(Scenario::DyadInterview, 7, Some(5.0), &mut |_record| {
//!     n += 1;
//!     Ok::<(), std::convert::Infallible>(())
//! })
//! .unwrap();
//! assert_eq!(summary.records, n);
//! ```
#![deny(missing_docs)]

pub mod attention;
pub mod blink;
pub mod conversation;
pub mod estimator;
mod events;
pub mod geometry;
pub mod head;
pub mod manipulation;
pub mod random;
mod scenario;
mod sim;
pub mod vad;
pub mod world;

pub use manipulation::TrueAction;
pub use scenario::{Scenario, UnknownScenario};
pub use sim::{header, simulate_observed, SimSummary, FPS, LOOKAHEAD_S};

use gazecal_recording::Record;

/// Simulates `scenario` with `seed` for `duration_s` seconds (the
/// scenario's default when `None` or not a finite non-negative number),
/// passing every record to `sink` in file order (non-decreasing `t`; a
/// target record before any truth naming it; each truth right after its
/// user's gaze record). The first error of `sink` stops the simulation and
/// is returned. Write [`header`] first when producing a file.
pub fn simulate<E>(
    scenario: Scenario,
    seed: u64,
    duration_s: Option<f64>,
    sink: &mut impl FnMut(Record) -> Result<(), E>,
) -> Result<SimSummary, E> {
    simulate_observed(scenario, seed, duration_s, sink, &mut |_| {})
}
