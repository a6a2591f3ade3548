//! The robust fit recovers known parameters from data with 40% gross
//! outliers, for every model and both residual norms.

use gazecal_engine::synth::{regression_set, typical_params, RegressionSpec};
use gazecal_engine::{fit_robust, seeded_rng, FitScratch, ModelKind, Params, ResidualNorm, RobustConfig};
use nalgebra::Matrix2;

/// The true parameters restricted to what `model` can represent.
fn truth_for(model: ModelKind) -> Params {
    let mut p = typical_params();
    if !model.uses_head() {
        p.b = Matrix2::zeros();
    }
    if !model.uses_gaze() {
        p.a = Matrix2::identity();
    }
    p
}

fn check(model: ModelKind, residual: ResidualNorm, seed: u64) {
    let truth = truth_for(model);
    let spec = RegressionSpec::new(2000, truth);
    let mut rng = seeded_rng(seed);
    let (set, outlier) = regression_set(&spec, &mut rng);
    let config = RobustConfig {
        residual,
        ..RobustConfig::default()
    };
    let fit = fit_robust(&set, model, &config, &mut rng, &mut FitScratch::new()).unwrap();
    let got = fit.params.to_rows();
    let want = truth.to_rows();
    for axis in 0..2 {
        for k in 0..4 {
            assert!(
                (got[axis][k] - want[axis][k]).abs() < 0.02,
                "{model} {residual:?}: coefficient [{axis}][{k}] = {} instead of {}",
                got[axis][k],
                want[axis][k]
            );
        }
        let offset_error = (got[axis][4] - want[axis][4]).abs().to_degrees();
        assert!(
            offset_error < 0.15,
            "{model} {residual:?}: offset off by {offset_error}°"
        );
    }
    // The filter keeps about half the weight, and almost only inliers.
    let outliers = outlier.iter().filter(|o| **o).count();
    assert!(outliers > 700, "the data has its 40% of outliers");
    for axis in 0..2 {
        assert!(
            fit.n_inliers[axis] * 10 >= set.len() * 4,
            "kept {} of {}",
            fit.n_inliers[axis],
            set.len()
        );
    }
}

#[test]
fn every_model_recovers_its_parameters_with_the_joint_residual() {
    for (seed, model) in ModelKind::ALL.into_iter().enumerate() {
        check(model, ResidualNorm::Joint, seed as u64);
    }
}

#[test]
fn every_model_recovers_its_parameters_with_the_per_axis_residual() {
    for (seed, model) in ModelKind::ALL.into_iter().enumerate() {
        check(model, ResidualNorm::PerAxis, 100 + seed as u64);
    }
}

#[test]
fn same_seed_same_fit_and_different_seed_still_close() {
    let spec = RegressionSpec::new(500, typical_params());
    let (set, _) = regression_set(&spec, &mut seeded_rng(7));
    let fit = |seed| {
        fit_robust(
            &set,
            ModelKind::LinHeadGazeReg,
            &RobustConfig::default(),
            &mut seeded_rng(seed),
            &mut FitScratch::new(),
        )
        .unwrap()
    };
    assert_eq!(fit(1), fit(1));
    let (a, b) = (fit(1).params.to_rows(), fit(2).params.to_rows());
    for axis in 0..2 {
        for k in 0..5 {
            assert!((a[axis][k] - b[axis][k]).abs() < 0.05);
        }
    }
}
