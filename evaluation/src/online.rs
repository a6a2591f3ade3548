//! Online evaluation of one user and one row, in session time: for each
//! frame, the labels that arrived before it are added, the calibrator
//! refits if its policy says so (`refit_if_due(t)`), then the frame is
//! corrected with the current parameters and scored.
//!
//! Until the first successful fit (which needs `N_min` samples) frames are
//! scored **uncorrected**: raw gaze is what a live system would publish
//! before it is calibrated. Conversation and oracle labels become
//! available right after their own frame; manipulation labels only when the
//! grasp/release arrives, after the frames they label.

use crate::data::{FrameTable, LabelEntry};
use crate::offline::UserResult;
use crate::protocol::EvalConfig;
use crate::score::ScoringTable;
use gazecal_engine::{seeded_rng, Angles, EngineRng, ModelChoice, OnlineCalibrator, OnlineConfig};

/// The engine's online configuration for `choice` under `config`.
#[allow(clippy::needless_update)] // fields the engine adds later keep their defaults
pub fn online_config(choice: ModelChoice, config: &EvalConfig) -> OnlineConfig {
    OnlineConfig {
        nmin: config.nmin,
        nmax: config.nmax,
        refit: config.refit,
        model: choice,
        robust: config.robust,
        auto: config.auto,
        warm: config.warm,
        ..OnlineConfig::default()
    }
}

/// Runs one user's session through an [`OnlineCalibrator`] fed with
/// `labels` (in order of arrival), calling `each(i, corrected)` for every
/// frame `i` in order with the correction in use at that frame (`None`
/// until the first successful fit). The live service in ordered serving
/// computes exactly this; tests compare the two frame by frame.
pub fn run_online(
    labels: &[LabelEntry],
    choice: ModelChoice,
    frames: &FrameTable,
    config: &EvalConfig,
    seed: u64,
    mut each: impl FnMut(usize, Option<Angles>),
) -> OnlineCalibrator<EngineRng> {
    let mut calibrator = OnlineCalibrator::new(online_config(choice, config), seeded_rng(seed));
    let mut next = 0;
    for i in 0..frames.len() {
        while let Some(label) = labels.get(next).filter(|l| l.available_from as usize <= i) {
            // Non-finite samples never reach a set; the labels are finite.
            let _ = calibrator.add_sample(label.sample);
            next += 1;
        }
        calibrator.refit_if_due(frames.t[i]);
        each(i, calibrator.correct(frames.gaze[i], frames.head[i]));
    }
    calibrator
}

/// Runs one user's session online (see [`run_online`]) and scores every
/// frame as it comes; uncalibrated frames are scored uncorrected.
pub fn online(
    labels: &[LabelEntry],
    choice: ModelChoice,
    frames: &FrameTable,
    table: &ScoringTable,
    config: &EvalConfig,
    seed: u64,
) -> UserResult {
    let mut stepper = table.stepper();
    let calibrator = run_online(labels, choice, frames, config, seed, |i, corrected| {
        if stepper.wants(i) {
            stepper.score(corrected.unwrap_or(frames.gaze[i]));
        }
    });
    let fit = calibrator.current();
    UserResult {
        scores: stepper.scores(),
        n_calib: fit.map_or(0, |f| f.n_samples),
        fitted_model: fit.map(|f| f.model),
        params: fit.map(|f| f.params),
    }
}
