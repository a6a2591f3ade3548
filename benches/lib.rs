//! Shared pieces of the gazecal benchmarks (the benchmarks themselves live in
//! `benches/benches/`).
//!
//! [`straightforward_lmeds`] is the baseline the engine's robust fit is
//! compared with in the same run: the method written the obvious way, as a
//! numpy port would be — every proposal builds its subset, fits it with the
//! general least-squares routine, computes every residual and sorts them for
//! the weighted median.
//!
//! [`tick`] is the IPC thread's 64-user tick that the `hot_tick` bench and
//! the `tick_after_sleep` binary time.

pub mod tick;

use gazecal_engine::median::weighted_median_by_sorting;
use gazecal_engine::robust::fit_least_squares;
use gazecal_engine::weights::target_weights;
use gazecal_engine::{ModelKind, Params, SampleSet};
use rand::Rng;

/// LMedS by the book, without the engine's optimisations (no early
/// rejection, sorting median, allocation per proposal). Returns the best
/// proposal's parameters and weighted median.
pub fn straightforward_lmeds<R: Rng>(
    set: &SampleSet,
    model: ModelKind,
    iterations: u32,
    rng: &mut R,
) -> Option<(Params, f64)> {
    let (mut weights, mut work) = (Vec::new(), Vec::new());
    target_weights(set.labels(), &mut weights, &mut work);
    let samples: Vec<_> = set.iter().collect();
    let mut best: Option<(Params, f64)> = None;
    for _ in 0..iterations {
        let subset: SampleSet = rand::seq::index::sample(rng, samples.len(), model.minimal_subset())
            .iter()
            .map(|i| samples[i])
            .collect();
        let Ok(params) = fit_least_squares(&subset, model, 0.0) else {
            continue;
        };
        let pairs: Vec<(f64, f64)> = samples
            .iter()
            .zip(&weights)
            .map(|(s, w)| ((s.target - params.apply(s.gaze, s.head)).norm_squared(), *w))
            .collect();
        let median = weighted_median_by_sorting(&pairs);
        if best.is_none_or(|(_, m)| median < m) {
            best = Some((params, median));
        }
    }
    best
}
