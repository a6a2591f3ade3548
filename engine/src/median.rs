//! The weighted median used by LMedS (Eq. 14 with the weights of Eq. 18).

/// The weighted median of `(value, weight)` pairs whose weights sum to
/// `total`: the smallest value `v` such that the pairs with value `≤ v` carry
/// at least half of `total`.
///
/// Runs in expected linear time by quickselect and reorders `pairs`; it
/// allocates nothing. Weights must be positive and values must not be NaN;
/// an empty slice gives `+∞`.
pub fn weighted_median(pairs: &mut [(f64, f64)], total: f64) -> f64 {
    let mut need = 0.5 * total;
    let (mut lo, mut hi) = (0usize, pairs.len());
    loop {
        match hi - lo {
            0 => return f64::INFINITY,
            1 => return pairs[lo].0,
            _ => {}
        }
        let pivot = median_of_three(pairs[lo].0, pairs[lo + (hi - lo) / 2].0, pairs[hi - 1].0);
        // Three-way partition: [lo, lt) < pivot, [lt, gt) == pivot, [gt, hi) > pivot.
        let (mut lt, mut i, mut gt) = (lo, lo, hi);
        let (mut weight_less, mut weight_equal) = (0.0, 0.0);
        while i < gt {
            let v = pairs[i].0;
            if v < pivot {
                weight_less += pairs[i].1;
                pairs.swap(lt, i);
                lt += 1;
                i += 1;
            } else if v > pivot {
                gt -= 1;
                pairs.swap(i, gt);
            } else {
                weight_equal += pairs[i].1;
                i += 1;
            }
        }
        if weight_less >= need && lt > lo {
            hi = lt;
        } else if weight_less + weight_equal >= need || gt == hi {
            return pivot;
        } else {
            need -= weight_less + weight_equal;
            lo = gt;
        }
    }
}

#[inline]
fn median_of_three(a: f64, b: f64, c: f64) -> f64 {
    if a < b {
        if b < c {
            b
        } else if a < c {
            c
        } else {
            a
        }
    } else if a < c {
        a
    } else if b < c {
        c
    } else {
        b
    }
}

/// The weighted median by sorting: the reference that [`weighted_median`] is
/// tested against, and a readable statement of the definition.
pub fn weighted_median_by_sorting(pairs: &[(f64, f64)]) -> f64 {
    let mut sorted = pairs.to_vec();
    sorted.sort_by(|a, b| a.0.total_cmp(&b.0));
    let total: f64 = pairs.iter().map(|p| p.1).sum();
    let mut cumulative = 0.0;
    for (value, weight) in &sorted {
        cumulative += weight;
        if cumulative >= 0.5 * total {
            return *value;
        }
    }
    sorted.last().map_or(f64::INFINITY, |p| p.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn small_cases() {
        assert_eq!(weighted_median(&mut [], 0.0), f64::INFINITY);
        assert_eq!(weighted_median(&mut [(3.0, 1.0)], 1.0), 3.0);
        assert_eq!(weighted_median(&mut [(1.0, 1.0), (2.0, 1.0)], 2.0), 1.0);
        assert_eq!(weighted_median(&mut [(1.0, 1.0), (2.0, 3.0)], 4.0), 2.0);
        let mut p = [(5.0, 1.0), (1.0, 1.0), (4.0, 1.0), (2.0, 1.0), (3.0, 1.0)];
        assert_eq!(weighted_median(&mut p, 5.0), 3.0);
    }

    proptest! {
        // Integer weights make every partial sum exact, so both algorithms
        // must agree to the bit.
        #[test]
        fn quickselect_equals_sorting(
            pairs in prop::collection::vec((0u32..50, 1u32..8), 1..300)
        ) {
            let pairs: Vec<(f64, f64)> = pairs.into_iter().map(|(v, w)| (v as f64 * 0.25, w as f64)).collect();
            let total: f64 = pairs.iter().map(|p| p.1).sum();
            let expected = weighted_median_by_sorting(&pairs);
            let mut work = pairs.clone();
            prop_assert_eq!(weighted_median(&mut work, total), expected);
        }

        #[test]
        fn quickselect_equals_sorting_on_continuous_values(
            values in prop::collection::vec(-1e3f64..1e3, 1..200),
            seed_weights in prop::collection::vec(1u32..1000, 200)
        ) {
            let pairs: Vec<(f64, f64)> = values.iter().zip(&seed_weights).map(|(v, w)| (*v, *w as f64)).collect();
            let total: f64 = pairs.iter().map(|p| p.1).sum();
            let expected = weighted_median_by_sorting(&pairs);
            let mut work = pairs.clone();
            prop_assert_eq!(weighted_median(&mut work, total), expected);
        }
    }
}
