//! Online calibration (method.md §6): the bounded set with uniform random
//! replacement (checked against the closed-form survival probability), the
//! refit schedule, and the per-user calibrator that only ever corrects with
//! parameters fitted on earlier samples.

use gazecal_engine::model::ModelKind;
use gazecal_engine::online::{RefitSchedule, Slot};
use gazecal_engine::{
    angles, seeded_rng, Angles, ModelChoice, OnlineCalibrator, OnlineConfig, OnlineSet, RefitPolicy, Sample,
    TargetId,
};
use proptest::prelude::*;

fn sample(i: usize, label: u32) -> Sample {
    let x = i as f64;
    Sample {
        gaze: angles((x * 0.37).sin() * 0.3, (x * 0.91).cos() * 0.2),
        head: angles((x * 0.13).sin() * 0.2, 0.0),
        target: angles((x * 0.37).sin() * 0.3 + 0.05, (x * 0.91).cos() * 0.2 - 0.02),
        label: TargetId(label),
    }
}

const MARK: TargetId = TargetId(999);

fn holds_mark(set: &OnlineSet) -> bool {
    set.samples().labels().contains(&MARK)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    #[test]
    fn size_never_exceeds_capacity(capacity in 0usize..40, pushes in 0usize..200, seed in any::<u64>()) {
        let mut rng = seeded_rng(seed);
        let mut set = OnlineSet::new(Some(capacity));
        let cap = capacity.max(1);
        prop_assert_eq!(set.capacity(), Some(cap));
        for i in 0..pushes {
            let slot = set.push(sample(i, 0), &mut rng).unwrap();
            prop_assert!(set.len() <= cap);
            prop_assert_eq!(set.len(), (i + 1).min(cap));
            prop_assert_eq!(set.accepted(), i as u64 + 1);
            if i < cap {
                prop_assert_eq!(slot, Slot::Appended(i));
            } else {
                prop_assert!(matches!(slot, Slot::Replaced(j) if j < cap), "{:?}", slot);
            }
        }
    }
}

#[test]
fn unbounded_set_grows() {
    let mut rng = seeded_rng(1);
    let mut set = OnlineSet::new(None);
    assert_eq!(set.capacity(), None);
    for i in 0..5000 {
        assert_eq!(set.push(sample(i, 0), &mut rng).unwrap(), Slot::Appended(i));
    }
    assert_eq!(set.len(), 5000);
    // Every sample is still there, in order.
    for (i, s) in set.samples().iter().enumerate() {
        assert_eq!(s, sample(i, 0));
    }
}

#[test]
fn non_finite_samples_leave_the_set_unchanged() {
    let mut rng = seeded_rng(2);
    let mut set = OnlineSet::new(Some(3));
    for i in 0..3 {
        set.push(sample(i, 0), &mut rng).unwrap();
    }
    let before = set.samples().clone();
    let bad = Sample {
        target: angles(f64::NAN, 0.0),
        ..sample(7, 0)
    };
    assert!(set.push(bad, &mut rng).is_err());
    assert_eq!(set.samples(), &before);
    assert_eq!(set.accepted(), 3);
    set.clear();
    assert!(set.is_empty());
    assert_eq!(set.accepted(), 0);
}

/// Runs `trials` times: fill a set of capacity `cap`, push the marked sample,
/// then `k` more; returns how often the mark survived.
fn survivals(cap: usize, k: usize, trials: u64, seed: u64) -> u64 {
    let mut survived = 0;
    let mut set = OnlineSet::new(Some(cap));
    for trial in 0..trials {
        let mut rng = seeded_rng(seed.wrapping_mul(1_000_003).wrapping_add(trial));
        set.clear();
        for i in 0..cap {
            set.push(sample(i, 0), &mut rng).unwrap();
        }
        set.push(
            Sample {
                label: MARK,
                ..sample(0, 0)
            },
            &mut rng,
        )
        .unwrap();
        assert!(holds_mark(&set), "a new sample is always in the set");
        for i in 0..k {
            set.push(sample(i, 0), &mut rng).unwrap();
        }
        survived += u64::from(holds_mark(&set));
    }
    survived
}

#[test]
fn survival_follows_the_closed_form() {
    let cap = 50;
    let trials = 4000;
    for (k, seed) in [(25, 11), (50, 12), (100, 13)] {
        let p = (1.0 - 1.0 / cap as f64).powi(k as i32);
        let got = survivals(cap, k, trials, seed) as f64 / trials as f64;
        let se = (p * (1.0 - p) / trials as f64).sqrt();
        assert!(
            (got - p).abs() <= 4.0 * se,
            "k = {k}: survival {got:.4}, expected {p:.4} ± {:.4} (4 SE)",
            4.0 * se
        );
    }
}

#[test]
fn survival_test_would_catch_a_biased_replacement() {
    // Sanity of the test itself: a rate for k = 50 differing from the k = 25 rate
    // is detected, i.e. the bounds are tight enough to separate the two.
    let cap = 50;
    let p25 = (1.0 - 1.0 / cap as f64).powi(25);
    let p50 = (1.0 - 1.0 / cap as f64).powi(50);
    let se = (p25 * (1.0 - p25) / 4000.0).sqrt();
    assert!((p25 - p50).abs() > 8.0 * se);
}

#[test]
fn replacement_index_is_uniform() {
    let cap = 50;
    let draws = 100_000;
    let mut rng = seeded_rng(21);
    let mut set = OnlineSet::new(Some(cap));
    for i in 0..cap {
        set.push(sample(i, 0), &mut rng).unwrap();
    }
    let mut counts = vec![0u64; cap];
    for i in 0..draws {
        match set.push(sample(i, 1), &mut rng).unwrap() {
            Slot::Replaced(j) => counts[j] += 1,
            other => panic!("full set appended: {other:?}"),
        }
    }
    let expected = draws as f64 / cap as f64;
    let chi2: f64 = counts
        .iter()
        .map(|&c| (c as f64 - expected).powi(2) / expected)
        .sum();
    // 49 degrees of freedom: mean 49, sd ≈ 9.9. 49 + 6 sd ≈ 108.
    assert!(chi2 < 108.0, "chi² = {chi2:.1} over {cap} slots: {counts:?}");
    // Also no slot is far off: each count is Binomial(n, 1/50), sd ≈ 44.3.
    let sd = (draws as f64 * (1.0 / cap as f64) * (1.0 - 1.0 / cap as f64)).sqrt();
    for (j, &c) in counts.iter().enumerate() {
        assert!(
            (c as f64 - expected).abs() < 5.0 * sd,
            "slot {j}: {c} vs {expected}"
        );
    }
}

fn schedule(every_samples: Option<u32>, every_seconds: Option<f64>) -> RefitSchedule {
    RefitSchedule::new(RefitPolicy {
        every_samples,
        every_seconds,
    })
}

/// Drives a schedule with one sample at each of `times`, refitting whenever
/// due; returns the indices (1-based sample counts) at which it refitted.
fn refits_at(mut s: RefitSchedule, times: &[f64]) -> Vec<usize> {
    let mut out = Vec::new();
    for (i, &t) in times.iter().enumerate() {
        s.on_sample();
        if s.due(t) {
            s.refitted(t);
            out.push(i + 1);
        }
    }
    out
}

#[test]
fn refit_every_k_samples() {
    let times: Vec<f64> = (0..40).map(|i| i as f64 * 0.25).collect();
    assert_eq!(
        refits_at(schedule(Some(7), None), &times),
        vec![7, 14, 21, 28, 35]
    );
    assert_eq!(
        refits_at(schedule(Some(1), None), &times),
        (1..=40).collect::<Vec<_>>()
    );
    // k = 0 behaves as k = 1.
    assert_eq!(
        refits_at(schedule(Some(0), None), &times[..5]),
        vec![1, 2, 3, 4, 5]
    );
    // Not due before the k-th sample, whatever the time.
    let mut s = schedule(Some(3), None);
    s.on_sample();
    s.on_sample();
    assert!(!s.due(1e9));
    s.on_sample();
    assert!(s.due(0.0));
}

#[test]
fn refit_every_s_seconds() {
    // One sample every 0.25 s; refit at the first sample, then whenever 2 s have
    // passed since the last refit: samples at t = 0, 2, 4, 6, 8 (samples 1, 9, 17, 25, 33).
    let times: Vec<f64> = (0..40).map(|i| i as f64 * 0.25).collect();
    assert_eq!(
        refits_at(schedule(None, Some(2.0)), &times),
        vec![1, 9, 17, 25, 33]
    );
    // Time alone is not enough: no new sample, no refit.
    let mut s = schedule(None, Some(2.0));
    assert!(!s.due(100.0));
    s.on_sample();
    assert!(s.due(0.0));
    s.refitted(0.0);
    assert!(!s.due(1.0));
    assert!(!s.due(3.0), "due without a new sample");
    s.on_sample();
    assert!(!s.due(1.9));
    assert!(s.due(2.0));
}

#[test]
fn refit_on_whichever_comes_first() {
    // Every 4 samples or every 3 s. Samples first dense (0.1 s apart), then sparse (2 s).
    let mut times: Vec<f64> = (0..10).map(|i| i as f64 * 0.1).collect();
    times.extend((1..=6).map(|i| 0.9 + 2.0 * i as f64));
    // t:     0   .1  .2  .3  .4  .5  .6  .7  .8  .9  2.9 4.9 6.9 8.9 10.9 12.9
    // #:     1   2   3   4   5   6   7   8   9   10  11  12  13  14  15   16
    // First refit at sample 1 (no refit yet, time rule), then 5 (4 new), 9 (4 new);
    // then 10 @0.9 (1 new, 0.1 s), 11 @2.9 (2 new, 2.1 s), 12 @4.9 (3 new, 4.1 s ≥ 3 → refit),
    // 13 @6.9 (2 s), 14 @8.9 (4 s → refit), 15, 16 @12.9 (4 s → refit).
    assert_eq!(
        refits_at(schedule(Some(4), Some(3.0)), &times),
        vec![1, 5, 9, 12, 14, 16]
    );
}

#[test]
fn refit_on_every_sample_when_neither_is_set() {
    let times: Vec<f64> = (0..10).map(|i| i as f64).collect();
    assert_eq!(
        refits_at(schedule(None, None), &times),
        (1..=10).collect::<Vec<_>>()
    );
    let mut s = schedule(None, None);
    assert!(!s.due(0.0), "no sample, no refit");
    s.on_sample();
    assert!(s.due(0.0));
    s.refitted(0.0);
    assert!(!s.due(5.0), "no new sample, no refit");
}

/// Samples whose target is the gaze plus the constant offset `c`, with varying
/// gaze and head pose.
fn offset_sample(i: usize, c: Angles) -> Sample {
    let x = i as f64;
    let gaze = angles((x * 0.71).sin() * 0.35, (x * 1.37).cos() * 0.25);
    Sample {
        gaze,
        head: angles((x * 0.29).cos() * 0.2, (x * 0.53).sin() * 0.1),
        target: gaze + c,
        label: TargetId((i % 3) as u32),
    }
}

fn cst_config() -> OnlineConfig {
    OnlineConfig {
        nmin: 10,
        nmax: None,
        refit: RefitPolicy {
            every_samples: Some(5),
            every_seconds: None,
        },
        model: ModelChoice::Fixed(ModelKind::Cst),
        ..OnlineConfig::default()
    }
}

fn assert_offset(cal: &OnlineCalibrator<gazecal_engine::EngineRng>, c: Angles, what: &str) {
    for probe in [angles(0.0, 0.0), angles(0.3, -0.2), angles(-0.25, 0.1)] {
        let got = cal.correct(probe, angles(0.1, 0.05)).expect(what);
        assert!(
            (got - (probe + c)).abs().max() < 1e-12,
            "{what}: {got:?} vs {:?}",
            probe + c
        );
    }
}

#[test]
fn calibrator_corrects_only_after_nmin_with_earlier_samples() {
    let c1 = angles(0.07, -0.04);
    let c2 = angles(-0.05, 0.06);
    let mut cal = OnlineCalibrator::new(cst_config(), seeded_rng(5));
    let probe = angles(0.1, 0.1);
    // Before N_min = 10 samples: never a correction, even though refits would be due.
    for i in 0..9 {
        cal.add_sample(offset_sample(i, c1)).unwrap();
        assert!(
            cal.refit_if_due(i as f64).is_none(),
            "refit with {} samples",
            i + 1
        );
        assert_eq!(cal.correct(probe, probe), None);
        assert!(cal.params().is_none());
    }
    cal.add_sample(offset_sample(9, c1)).unwrap();
    assert_eq!(cal.correct(probe, probe), None, "no correction before the refit");
    let fit = cal.refit_if_due(9.0).expect("due at N_min").expect("fits");
    assert_eq!(fit.model, ModelKind::Cst);
    assert_eq!(fit.n_samples, 10);
    assert_offset(&cal, c1, "after the first refit");

    // Samples from another offset arrive; until the next refit the correction
    // still uses the parameters fitted on the first ten.
    for i in 10..14 {
        cal.add_sample(offset_sample(i, c2)).unwrap();
        assert!(cal.refit_if_due(i as f64).is_none());
        assert_offset(&cal, c1, "between refits");
    }
    // The fifth new sample triggers a refit; c1 still holds 10 of 15 samples.
    cal.add_sample(offset_sample(14, c2)).unwrap();
    assert_offset(&cal, c1, "new sample, refit not yet run");
    cal.refit_if_due(14.0).unwrap().unwrap();
    assert_offset(&cal, c1, "c1 still the majority");
    // Once c2 is the clear majority a refit follows it.
    for i in 15..40 {
        cal.add_sample(offset_sample(i, c2)).unwrap();
        let before = cal.params().unwrap();
        let refit = cal.refit_if_due(i as f64);
        assert_eq!(refit.is_some(), (i + 1) % 5 == 0, "sample {}", i + 1);
        if refit.is_none() {
            assert_eq!(
                cal.params().unwrap(),
                before,
                "parameters changed without a refit"
            );
        }
    }
    assert_offset(&cal, c2, "c2 the majority");
}

#[test]
fn calibrator_with_automatic_choice_fits_an_offset_on_few_samples() {
    let c = angles(-0.03, 0.08);
    let config = OnlineConfig {
        model: ModelChoice::Auto,
        ..cst_config()
    };
    let mut cal = OnlineCalibrator::new(config, seeded_rng(6));
    for i in 0..10 {
        cal.add_sample(offset_sample(i, c)).unwrap();
    }
    let fit = cal.refit_if_due(1.0).unwrap().unwrap();
    assert_eq!(fit.model, ModelKind::Cst, "below min_samples_linear only Cst");
    assert_offset(&cal, c, "auto");
}

#[test]
fn calibrator_bounded_set_stays_bounded() {
    let config = OnlineConfig {
        nmax: Some(20),
        ..cst_config()
    };
    let mut cal = OnlineCalibrator::new(config, seeded_rng(7));
    let c = angles(0.02, 0.01);
    for i in 0..200 {
        cal.add_sample(offset_sample(i, c)).unwrap();
        cal.refit_if_due(i as f64 / 30.0);
        assert!(cal.set().len() <= 20);
    }
    assert_eq!(cal.set().accepted(), 200);
    assert_eq!(cal.current().unwrap().n_samples, 20);
    assert_offset(&cal, c, "bounded");
}

#[test]
fn calibrator_reset_forgets_everything() {
    let c = angles(0.07, -0.04);
    let mut cal = OnlineCalibrator::new(cst_config(), seeded_rng(8));
    for i in 0..10 {
        cal.add_sample(offset_sample(i, c)).unwrap();
    }
    cal.refit_if_due(1.0).unwrap().unwrap();
    assert!(cal.correct(angles(0.0, 0.0), angles(0.0, 0.0)).is_some());
    cal.reset();
    assert_eq!(cal.correct(angles(0.0, 0.0), angles(0.0, 0.0)), None);
    assert!(cal.current().is_none());
    assert!(cal.set().is_empty());
    assert_eq!(cal.set().accepted(), 0);
    // After the reset N_min applies again, and the new fit uses only new samples.
    let c_new = angles(-0.02, 0.03);
    for i in 0..9 {
        cal.add_sample(offset_sample(100 + i, c_new)).unwrap();
        assert!(cal.refit_if_due(2.0 + i as f64).is_none());
        assert_eq!(cal.correct(angles(0.0, 0.0), angles(0.0, 0.0)), None);
    }
    cal.add_sample(offset_sample(109, c_new)).unwrap();
    cal.refit_if_due(20.0).unwrap().unwrap();
    assert_offset(&cal, c_new, "after reset");
}

#[test]
fn calibrator_refuses_non_finite_samples() {
    let mut cal = OnlineCalibrator::new(cst_config(), seeded_rng(9));
    let bad = Sample {
        gaze: angles(f64::INFINITY, 0.0),
        ..offset_sample(0, angles(0.0, 0.0))
    };
    assert!(cal.add_sample(bad).is_err());
    assert!(cal.set().is_empty());
    // A refused sample does not count towards the schedule either.
    for i in 0..9 {
        cal.add_sample(offset_sample(i, angles(0.01, 0.0))).unwrap();
    }
    assert!(cal.refit_if_due(0.0).is_none());
}

/// A control request applied twice must act as once: setting the refit
/// policy or the model choice in use changes nothing, so the schedule keeps
/// counting; another policy starts a fresh one.
#[test]
fn setting_the_policy_or_model_in_use_keeps_the_schedule() {
    let c = angles(0.04, -0.02);
    let run = |again: Option<RefitPolicy>| -> Vec<usize> {
        let mut cal = OnlineCalibrator::new(cst_config(), seeded_rng(3));
        let mut refits = Vec::new();
        for i in 0..20 {
            cal.add_sample(offset_sample(i, c)).unwrap();
            if i == 12 {
                if let Some(policy) = again {
                    cal.set_refit_policy(policy);
                }
                cal.set_model(ModelChoice::Fixed(ModelKind::Cst));
            }
            if cal.refit_if_due(i as f64).is_some() {
                refits.push(i);
            }
        }
        refits
    };
    let untouched = run(None);
    assert_eq!(untouched, [9, 14, 19], "every 5 samples once nmin = 10 are in");
    assert_eq!(run(Some(cst_config().refit)), untouched, "the same policy again");
    let every_three = RefitPolicy {
        every_samples: Some(3),
        every_seconds: None,
    };
    assert_eq!(
        run(Some(every_three)),
        [9, 15, 18],
        "another policy counts afresh from sample 13"
    );
}
