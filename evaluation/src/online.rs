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
use gazecal_engine::{seeded_rng, ModelChoice, OnlineCalibrator, OnlineConfig};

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
        ..OnlineConfig::default()
    }
}

/// Runs one user's session through an [`OnlineCalibrator`] fed with
/// `labels` (in order of arrival) and scores every frame as it comes.
pub fn online(
    labels: &[LabelEntry],
    choice: ModelChoice,
    frames: &FrameTable,
    table: &ScoringTable,
    config: &EvalConfig,
    seed: u64,
) -> UserResult {
    let mut calibrator = OnlineCalibrator::new(online_config(choice, config), seeded_rng(seed));
    let mut stepper = table.stepper();
    let mut next = 0;
    for i in 0..frames.len() {
        while let Some(label) = labels.get(next).filter(|l| l.available_from as usize <= i) {
            // Non-finite samples never reach a set; the labels are finite.
            let _ = calibrator.add_sample(label.sample);
            next += 1;
        }
        calibrator.refit_if_due(frames.t[i]);
        if stepper.wants(i) {
            let (g, h) = (frames.gaze[i], frames.head[i]);
            stepper.score(calibrator.correct(g, h).unwrap_or(g));
        }
    }
    let fit = calibrator.current();
    UserResult {
        scores: stepper.scores(),
        n_calib: fit.map_or(0, |f| f.n_samples),
        fitted_model: fit.map(|f| f.model),
        params: fit.map(|f| f.params),
    }
}
