//! The simulated data show the paper's statistics (method.md §8): the
//! uncalibrated angular error, the aversion share, the conversation and
//! manipulation priors' precision. Estimator magnitudes were set only to
//! match the uncalibrated error; the ranges here are documented in the
//! README.

use crate::common;

use gazecal_simulator::Scenario;

const SEEDS: [u64; 3] = [1, 2, 3];
/// Manipulation sessions have one user each, whose personal bias
/// dominates: average over more sessions (the paper averages 16 subjects).
const MANIP_SEEDS: [u64; 6] = [1, 2, 3, 4, 5, 6];

fn mean_over(sc: Scenario, seeds: &[u64], f: impl Fn(&common::Run) -> f64) -> f64 {
    seeds.iter().map(|&s| f(&common::run(sc, s, None))).sum::<f64>() / seeds.len() as f64
}

#[test]
fn dyads_match_ubimpressed() {
    for sc in [Scenario::DyadInterview, Scenario::DyadDesk] {
        let err = mean_over(sc, &SEEDS, |r| common::ang_err(&r.records));
        assert!((7.0..=11.0).contains(&err), "{sc}: angErr {err}° (paper 9.19°)");
        let av = mean_over(sc, &SEEDS, |r| common::aversion_share(&r.records));
        let range = if sc == Scenario::DyadInterview {
            0.30..=0.50
        } else {
            0.38..=0.58
        };
        assert!(range.contains(&av), "{sc}: aversion {av} (paper 0.40 / 0.48)");
        let ls = mean_over(sc, &SEEDS, |r| common::listener_at_speaker(&r.records).0);
        assert!((0.7..=0.95).contains(&ls), "{sc}: listener at speaker {ls}");
    }
}

#[test]
fn meeting_matches_kth_idiap() {
    let sc = Scenario::Meeting4;
    let err = mean_over(sc, &SEEDS, |r| common::ang_err(&r.records));
    assert!((12.0..=17.0).contains(&err), "angErr {err}° (paper 14.52°)");
    let av = mean_over(sc, &SEEDS, |r| common::aversion_share(&r.records));
    assert!((0.12..=0.27).contains(&av), "aversion {av} (paper 0.19)");
    let ls = mean_over(sc, &SEEDS, |r| common::listener_at_speaker(&r.records).0);
    assert!((0.7..=0.95).contains(&ls), "listener at speaker {ls}");
}

#[test]
fn manipulation_matches_manigaze() {
    for sc in [Scenario::ManipMt, Scenario::ManipEt, Scenario::ManipOm] {
        let err = mean_over(sc, &MANIP_SEEDS, |r| common::ang_err(&r.records));
        assert!((14.0..=21.0).contains(&err), "{sc}: angErr {err}° (paper 16–19°)");
        let av = mean_over(sc, &MANIP_SEEDS, |r| common::aversion_share(&r.records));
        assert!(av <= 0.3, "{sc}: aversion {av}");
    }
}

#[test]
fn people_look_at_origin_and_destination_before_touching() {
    for seed in MANIP_SEEDS {
        let run = common::run(Scenario::ManipOm, seed, None);
        let (share, n) = common::window_share(&run);
        assert!(n > 200, "seed {seed}: {n} window frames");
        assert!(share > 0.85, "seed {seed}: {share} (paper > 0.9)");
    }
}
