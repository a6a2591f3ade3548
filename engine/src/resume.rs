//! What an online calibrator has learned, as plain data, and resuming from
//! it: a service that stops (or crashes) and restarts, or a person who comes
//! back another day, continues from the stored model instead of starting
//! cold.
//!
//! The state holds the sample set (so learning continues where it stopped),
//! the fit in use, the automatic choice's memory and the schedule's count of
//! samples since the last refit. It does not hold the random generator (the
//! caller owns it and stores it as it likes) nor the time of the last refit:
//! session time need not continue across a restart, so a resumed calibrator
//! refits at its first new sample.

use crate::auto::{ChoiceReason, ModelSelector};
use crate::model::ModelKind;
use crate::online::{OnlineCalibrator, OnlineConfig, OnlineSet, RefitSchedule};
use crate::robust::{Fit, FitScratch};
use crate::sample::Sample;
use rand::Rng;

/// The learned state of one [`OnlineCalibrator`] (see the module doc).
#[derive(Debug, Clone, PartialEq)]
pub struct CalibratorState {
    /// The sample set, in slot order.
    pub samples: Vec<Sample>,
    /// Samples accepted since the set was created, including replaced ones.
    pub accepted: u64,
    /// The fit in use, if calibrated.
    pub current: Option<Fit>,
    /// The automatic choice's model and reason, if one was made.
    pub chosen: Option<(ModelKind, ChoiceReason)>,
    /// Refits since that choice.
    pub refits_since_choice: u32,
    /// Set size when the choice was made.
    pub size_at_choice: usize,
    /// Samples added since the last refit.
    pub new_samples: u32,
    /// Session time of the last refit (a later time going backwards, as
    /// when a session clock restarts, makes a refit due).
    pub last_refit: Option<f64>,
}

/// Why a stored state cannot be resumed; the caller starts the user cold
/// (or keeps what it had), never half-restored.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ResumeError {
    /// A stored sample has a non-finite value.
    #[error("stored sample {index} has a non-finite value")]
    NonFiniteSample {
        /// Its position in the stored set.
        index: usize,
    },
    /// The stored fit has non-finite parameters.
    #[error("the stored fit has non-finite parameters")]
    NonFiniteFit,
}

impl<R: Rng> OnlineCalibrator<R> {
    /// The learned state, to store.
    pub fn state(&self) -> CalibratorState {
        CalibratorState {
            samples: self.set.samples().iter().collect(),
            accepted: self.set.accepted(),
            current: self.current,
            chosen: self.selector.chosen,
            refits_since_choice: self.selector.refits_since_choice,
            size_at_choice: self.selector.size_at_choice,
            new_samples: self.schedule.new_samples,
            last_refit: self.schedule.last_refit,
        }
    }

    /// A calibrator configured with `config` that continues from `state`,
    /// drawing further randomness from `rng`. When `config` allows fewer
    /// samples than were stored, the first `nmax` are kept (the set's
    /// order is random, so this is a uniform subset).
    pub fn resume(config: OnlineConfig, rng: R, state: &CalibratorState) -> Result<Self, ResumeError> {
        if state.current.is_some_and(|fit| !fit.params.is_finite()) {
            return Err(ResumeError::NonFiniteFit);
        }
        let mut set = OnlineSet::new(config.nmax);
        let keep = config.nmax.map_or(state.samples.len(), |cap| cap.max(1));
        // Every stored sample must be finite, also those beyond the capacity.
        for (index, sample) in state.samples.iter().enumerate() {
            let refused = ResumeError::NonFiniteSample { index };
            if index < keep {
                set.samples.push(*sample).map_err(|_| refused)?;
            } else if !sample.is_finite() {
                return Err(refused);
            }
        }
        set.accepted = state.accepted.max(set.len() as u64);
        let mut schedule = RefitSchedule::new(config.refit);
        schedule.new_samples = state.new_samples;
        schedule.last_refit = state.last_refit;
        let selector = ModelSelector {
            chosen: state.chosen,
            refits_since_choice: state.refits_since_choice,
            size_at_choice: state.size_at_choice,
        };
        Ok(OnlineCalibrator {
            config,
            set,
            schedule,
            current: state.current,
            selector,
            rng,
            scratch: FitScratch::new(),
        })
    }

    /// The generator, so the caller can store its position.
    pub fn rng(&self) -> &R {
        &self.rng
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::angles;
    use crate::seeded_rng;
    use crate::synth::{scene, scene_samples, SceneSpec};
    use crate::Params;

    fn samples() -> Vec<Sample> {
        let d = |x: f64| x.to_radians();
        let spec = SceneSpec {
            targets: vec![
                angles(d(-20.0), 0.0),
                angles(d(15.0), d(5.0)),
                angles(0.0, d(-10.0)),
            ],
            frames: 800,
            params: Params {
                a: nalgebra::Matrix2::new(0.9, 0.0, 0.0, 1.1),
                b: nalgebra::Matrix2::zeros(),
                c: nalgebra::Vector2::new(d(3.0), d(-2.0)),
            },
            aversion: 0.1,
            head_follow: 0.3,
            noise: d(1.5),
            label_precision: 0.8,
            labelled: 1.0,
        };
        scene_samples(&scene(&spec, &mut seeded_rng(7))).iter().collect()
    }

    /// A resumed calibrator, given the generator at the same position,
    /// continues exactly as the one that never stopped.
    #[test]
    fn resumed_calibrator_continues_identically() {
        let config = OnlineConfig {
            nmax: Some(200),
            ..OnlineConfig::default()
        };
        let all = samples();
        let (first, rest) = all.split_at(400);
        let mut original = OnlineCalibrator::new(config, seeded_rng(1));
        for (i, s) in first.iter().enumerate() {
            original.add_sample(*s).unwrap();
            original.refit_if_due(i as f64 / 30.0);
        }
        assert!(original.current().is_some());
        let state = original.state();
        let mut resumed = OnlineCalibrator::resume(config, original.rng().clone(), &state).unwrap();
        assert_eq!(resumed.state(), state);
        for (i, s) in rest.iter().enumerate() {
            let t = (400 + i) as f64 / 30.0;
            original.add_sample(*s).unwrap();
            resumed.add_sample(*s).unwrap();
            let (a, b) = (original.refit_if_due(t), resumed.refit_if_due(t));
            assert_eq!(a, b, "refit {i} differs");
        }
        assert_eq!(original.state(), resumed.state());
    }

    #[test]
    fn refuses_non_finite_state_and_trims_to_capacity() {
        let config = OnlineConfig {
            nmax: Some(50),
            ..OnlineConfig::default()
        };
        let mut state = CalibratorState {
            samples: samples()[..120].to_vec(),
            accepted: 120,
            current: None,
            chosen: None,
            refits_since_choice: 0,
            size_at_choice: 0,
            new_samples: 3,
            last_refit: None,
        };
        let resumed = OnlineCalibrator::resume(config, seeded_rng(0), &state).unwrap();
        assert_eq!(resumed.set().len(), 50);
        assert_eq!(resumed.set().accepted(), 120);
        state.samples[7].gaze.x = f64::NAN;
        assert_eq!(
            OnlineCalibrator::resume(config, seeded_rng(0), &state).unwrap_err(),
            ResumeError::NonFiniteSample { index: 7 }
        );
    }
}
