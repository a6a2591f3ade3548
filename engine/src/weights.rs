//! Per-target sample weights (Eq. 18): every target weighs the same in the
//! LMedS median, however unevenly the labels are distributed among targets.

use crate::vfoa::TargetId;

/// Distinct labels whose counts are kept on the stack; with more, each
/// count is found in the sorted copy of the labels instead.
const FEW_TARGETS: usize = 64;

/// Fills `weights` with `w_i = 1 / (J · N_j)` for each label of `labels`,
/// `J` the number of distinct labels and `N_j` the count of label `j`, so the
/// weights sum to 1. `work` is reusable scratch space and holds the distinct
/// labels, sorted, afterwards. Returns `J`. Allocates only when the buffers
/// grow.
pub fn target_weights(labels: &[TargetId], weights: &mut Vec<f64>, work: &mut Vec<TargetId>) -> usize {
    work.clear();
    work.extend_from_slice(labels);
    work.sort_unstable();
    let distinct = work.chunk_by(|a, b| a == b).count();
    weights.clear();
    if distinct <= FEW_TARGETS {
        // The usual case (a handful of targets): N_j of each distinct label,
        // then one short binary search among them per sample.
        let mut counts = [0usize; FEW_TARGETS];
        for (count, run) in counts.iter_mut().zip(work.chunk_by(|a, b| a == b)) {
            *count = run.len();
        }
        work.dedup();
        weights.extend(labels.iter().map(|label| {
            let count = counts[work.partition_point(|l| l < label)];
            1.0 / (distinct as f64 * count as f64)
        }));
        return distinct;
    }
    weights.extend(labels.iter().map(|label| {
        // N_j: the length of the label's run in the sorted copy.
        let count = work.partition_point(|l| l <= label) - work.partition_point(|l| l < label);
        1.0 / (distinct as f64 * count as f64)
    }));
    // Leave the distinct labels in `work`, as documented.
    work.dedup();
    distinct
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_target_weighs_the_same() {
        let labels: Vec<TargetId> = [1, 1, 1, 2, 3, 3].map(TargetId).to_vec();
        let (mut w, mut work) = (Vec::new(), Vec::new());
        assert_eq!(target_weights(&labels, &mut w, &mut work), 3);
        let per_target = |t: u32| -> f64 {
            labels
                .iter()
                .zip(&w)
                .filter(|(l, _)| l.0 == t)
                .map(|(_, w)| w)
                .sum()
        };
        for t in 1..=3 {
            assert!((per_target(t) - 1.0 / 3.0).abs() < 1e-15);
        }
        assert!((w[0] - 1.0 / 9.0).abs() < 1e-15 && (w[3] - 1.0 / 3.0).abs() < 1e-15);
        assert_eq!(work, [1, 2, 3].map(TargetId).to_vec());
        assert_eq!(target_weights(&[], &mut w, &mut work), 0);
        assert!(w.is_empty());
    }

    #[test]
    fn many_targets_weigh_the_same_too() {
        // More distinct labels than the stack table holds, in a scrambled order.
        let labels: Vec<TargetId> = (0..1000u32)
            .map(|i| TargetId((i * 37) % 101 + (i % 7) * 1000))
            .collect();
        let (mut w, mut work) = (Vec::new(), Vec::new());
        for labels in [&labels[..], &labels[..200]] {
            let distinct = target_weights(labels, &mut w, &mut work);
            assert!(distinct > FEW_TARGETS, "{distinct}");
            assert_eq!(work.len(), distinct);
            for (label, weight) in labels.iter().zip(&w) {
                let count = labels.iter().filter(|l| *l == label).count();
                assert_eq!(*weight, 1.0 / (distinct as f64 * count as f64));
            }
            let few = &labels[..30];
            let distinct = target_weights(few, &mut w, &mut work);
            for (label, weight) in few.iter().zip(&w) {
                let count = few.iter().filter(|l| *l == label).count();
                assert_eq!(*weight, 1.0 / (distinct as f64 * count as f64));
            }
        }
    }
}
