//! Offline calibration (Sec. 4.7): the whole session's weak labels, one fit,
//! every frame corrected with it.

use crate::online::ModelChoice;
use crate::robust::{fit_robust, Fit, FitError, FitScratch, RobustConfig};
use crate::sample::SampleSet;
use crate::{auto::choose_and_fit, AutoConfig};
use rand::Rng;

/// The outcome of an offline calibration: the fit and, for `auto`, the model
/// the rule chose and why.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OfflineCalibration {
    /// The fit used to correct every frame.
    pub fit: Fit,
    /// The automatic choice, when `auto` was asked for.
    pub auto: Option<crate::auto::AutoChoice>,
}

/// Fits the whole-session set `set` with `choice`.
pub fn calibrate_offline<R: Rng + ?Sized>(
    set: &SampleSet,
    choice: ModelChoice,
    robust: &RobustConfig,
    auto: &AutoConfig,
    rng: &mut R,
) -> Result<OfflineCalibration, FitError> {
    let mut scratch = FitScratch::new();
    match choice {
        ModelChoice::Fixed(model) => Ok(OfflineCalibration {
            fit: fit_robust(set, model, robust, rng, &mut scratch)?,
            auto: None,
        }),
        ModelChoice::Auto => {
            let chosen = choose_and_fit(set, auto, robust, rng, &mut scratch)?;
            Ok(OfflineCalibration {
                fit: chosen.fit,
                auto: Some(chosen),
            })
        }
    }
}
