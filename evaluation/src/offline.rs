//! Offline evaluation of one user and one row: the whole session's set, one
//! fit, every frame corrected with it.

use crate::data::FrameTable;
use crate::protocol::EvalConfig;
use crate::score::ScoringTable;
use gazecal_engine::metrics::Scores;
use gazecal_engine::offline::calibrate_offline;
use gazecal_engine::{seeded_rng, ModelChoice, ModelKind, Params, SampleSet};

/// The outcome of one (user, row) evaluation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UserResult {
    /// The user's scores.
    pub scores: Scores,
    /// Calibration samples the fit in use was computed on (0: none).
    pub n_calib: usize,
    /// The model actually fitted (differs from the row's for `auto`).
    pub fitted_model: Option<ModelKind>,
    /// The parameters in use at the end (`None`: never calibrated, frames
    /// scored uncorrected).
    pub params: Option<Params>,
}

/// Scores the uncorrected gaze.
pub fn baseline(frames: &FrameTable, table: &ScoringTable) -> UserResult {
    UserResult {
        scores: table.score_all(|i| frames.gaze[i]),
        n_calib: 0,
        fitted_model: None,
        params: None,
    }
}

/// Fits `set` once with `choice` (generator seeded with `seed`) and scores
/// every frame corrected with it. When the set cannot be fitted (too small,
/// degenerate), the frames are scored uncorrected and `params` is `None`.
pub fn offline(
    set: &SampleSet,
    choice: ModelChoice,
    frames: &FrameTable,
    table: &ScoringTable,
    config: &EvalConfig,
    seed: u64,
) -> UserResult {
    let mut rng = seeded_rng(seed);
    match calibrate_offline(set, choice, &config.robust, &config.auto, &mut rng) {
        Ok(calibration) => {
            let fit = calibration.fit;
            let p = fit.params;
            UserResult {
                scores: table.score_all(|i| p.apply(frames.gaze[i], frames.head[i])),
                n_calib: fit.n_samples,
                fitted_model: Some(fit.model),
                params: Some(p),
            }
        }
        Err(_) => baseline(frames, table),
    }
}
