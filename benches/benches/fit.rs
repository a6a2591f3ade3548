//! Robust fit of every model at N = 100, 1 000, 10 000 (500 LMedS
//! iterations, 40% gross outliers), the joint vs per-axis residual, a
//! straightforward LMedS as the in-run baseline, and correcting one sample.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use gazecal_benches::straightforward_lmeds;
use gazecal_engine::synth::{regression_set, typical_params, RegressionSpec};
use gazecal_engine::{
    angles, fit_robust, seeded_rng, Angles, FitScratch, ModelKind, ResidualNorm, RobustConfig, SampleSet,
};
use std::hint::black_box;

fn data(n: usize) -> SampleSet {
    regression_set(
        &RegressionSpec::new(n, typical_params()),
        &mut seeded_rng(n as u64),
    )
    .0
}

fn fits(c: &mut Criterion) {
    let mut group = c.benchmark_group("fit");
    group.sample_size(20);
    for n in [100, 1_000, 10_000] {
        let set = data(n);
        group.throughput(Throughput::Elements(n as u64));
        for model in ModelKind::ALL {
            let config = RobustConfig::default();
            let mut rng = seeded_rng(1);
            let mut scratch = FitScratch::new();
            group.bench_with_input(BenchmarkId::new(model.name(), n), &set, |b, set| {
                b.iter(|| fit_robust(black_box(set), model, &config, &mut rng, &mut scratch))
            });
        }
    }
    group.finish();

    let mut group = c.benchmark_group("residual_norm");
    group.sample_size(20);
    let set = data(1_000);
    for residual in [ResidualNorm::Joint, ResidualNorm::PerAxis] {
        let config = RobustConfig {
            residual,
            ..RobustConfig::default()
        };
        let mut rng = seeded_rng(1);
        let mut scratch = FitScratch::new();
        group.bench_function(format!("lin_head_gaze_reg/{residual:?}"), |b| {
            b.iter(|| {
                fit_robust(
                    black_box(&set),
                    ModelKind::LinHeadGazeReg,
                    &config,
                    &mut rng,
                    &mut scratch,
                )
            })
        });
    }
    group.finish();

    let mut group = c.benchmark_group("baseline_straightforward_lmeds");
    group.sample_size(10);
    let mut rng = seeded_rng(1);
    group.bench_function("lin_head_gaze/1000", |b| {
        b.iter(|| straightforward_lmeds(black_box(&set), ModelKind::LinHeadGaze, 500, &mut rng))
    });
    group.finish();
}

fn correction(c: &mut Criterion) {
    let params = typical_params();
    let inputs: Vec<(Angles, Angles)> = (0..1024)
        .map(|k| {
            let x = k as f64 * 1e-3;
            (angles(x, -x), angles(0.5 * x, 0.1))
        })
        .collect();
    let mut group = c.benchmark_group("correct");
    group.throughput(Throughput::Elements(inputs.len() as u64));
    group.bench_function("params_apply/1024", |b| {
        b.iter(|| {
            let p = black_box(&params);
            let mut acc = angles(0.0, 0.0);
            for (g, h) in black_box(&inputs) {
                acc += p.apply(*g, *h);
            }
            acc
        })
    });
    group.finish();
}

criterion_group!(benches, fits, correction);
criterion_main!(benches);
