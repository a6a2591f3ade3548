//! # gazecal-engine
//!
//! The calibration method of Siegfried & Odobez (ACM TOMM 2021), as stated
//! in the project's `method.md`, as a pure library: no IPC, no threads, no
//! clock, deterministic given a seed. The offline evaluation, the live
//! service and the tests all call this code.
//!
//! The pieces, in the order data flows through them:
//! - [`geometry`]: directions, head rotations, angles between directions;
//! - [`vfoa`]: target ids and the VFOA estimate (Eq. 5–6);
//! - [`prior`] and [`constraint`]: weak labels from conversation and
//!   manipulation, filtered by the physical and gaze-cue constraints;
//! - [`sample`]: calibration samples, stored as a structure of arrays;
//! - [`model`]: the models `Cst` … `LinHeadGazeReg` and their parameters;
//! - [`weights`], [`median`], [`lstsq`](crate::robust) and [`robust`]: the
//!   LMedS search with the weighted median, then ridge least squares;
//! - [`offline`] and [`online`]: whole-session and bounded online sets;
//! - [`auto`]: the automatic per-user model choice;
//! - [`metrics`]: angErr and vfoaAcc;
//! - [`synth`]: synthetic data from known parameters.

#![deny(missing_docs)]

pub mod auto;
pub mod constraint;
pub mod geometry;
mod lstsq;
pub mod median;
pub mod metrics;
pub mod model;
pub mod offline;
pub mod online;
pub mod prior;
pub mod resume;
pub mod robust;
pub mod sample;
pub mod synth;
pub mod vfoa;
pub mod weights;

pub use auto::{choose_and_fit, AutoChoice, AutoConfig};
pub use geometry::{angles, Angles};
pub use model::{ModelKind, Params};
pub use online::{ModelChoice, OnlineCalibrator, OnlineConfig, OnlineSet, RefitPolicy, WarmConfig};
pub use resume::{CalibratorState, ResumeError};
pub use robust::{
    fit_robust, fit_robust_warm, Fit, FitError, FitScratch, ResidualNorm, RobustConfig, WarmStart,
};
pub use sample::{Sample, SampleSet};
pub use vfoa::{TargetId, TargetView, Vfoa};

/// The random generator the engine is tested and evaluated with: portable
/// and reproducible across platforms and versions, unlike `rand`'s default.
pub type EngineRng = rand_chacha::ChaCha8Rng;

/// A reproducible generator from a seed.
pub fn seeded_rng(seed: u64) -> EngineRng {
    rand::SeedableRng::seed_from_u64(seed)
}
