//! Scoring corrected gaze by the recording spec's conventions (`angErr`,
//! `angErrAll`, `vfoaAcc`), fast: each user's scorable frames are prepared
//! once — target and ground-truth unit vectors precomputed — and every row
//! then costs one `V(ĝ')` and a few cross products per frame.
//!
//! The arithmetic is the engine's ([`gazecal_engine::metrics::UserScore`]):
//! the same `vector_angle(V(a), V(b))` and the same nearest-target rule with
//! a strict threshold and ties to the first target; only the repeated
//! `V(target)` is hoisted out and the nearest target is found by dot
//! products (see [`ScoringTable`]'s VFOA prediction), so the numbers agree
//! with the engine's to rounding.

use crate::data::FrameTable;
use gazecal_engine::geometry::{direction, vector_angle, Angles};
use gazecal_engine::metrics::Scores;
use gazecal_engine::{TargetId, Vfoa};
use nalgebra::Vector3;

/// A frame that counts for at least one score.
#[derive(Debug, Clone, Copy, PartialEq)]
struct ScoredFrame {
    /// Index in the user's [`FrameTable`].
    frame: u32,
    /// Its targets are `targets[start..end]`.
    start: u32,
    end: u32,
    /// Annotated VFOA (`None`: counts only for `angErrAll`).
    vfoa: Option<Vfoa>,
    /// Ground truth for `angErr` (frames annotated with a target).
    err_truth: Option<Vector3<f64>>,
    /// Ground truth for `angErrAll` (`truth.gaze`).
    all_truth: Option<Vector3<f64>>,
}

/// One user's frames prepared for scoring any number of corrections.
#[derive(Debug, Clone, Default)]
pub struct ScoringTable {
    frames: Vec<ScoredFrame>,
    target_ids: Vec<TargetId>,
    target_vecs: Vec<Vector3<f64>>,
    /// VFOA threshold, radians.
    threshold: f64,
    /// `cos τ ∓ COS_MARGIN`, when `0 < τ < π/2`: a nearest target whose
    /// dot product with the gaze is below the first is surely beyond the
    /// threshold, above the second surely within it (see [`COS_MARGIN`]).
    cos_band: Option<(f64, f64)>,
}

/// How far the dot product of two unit vectors must be from `cos τ` for
/// the VFOA test to be decided without the angle: the computed dot and
/// angle are each within ~1e-14 of the exact ones, so a dot product more
/// than 1e-6 from `cos τ` puts the computed angle on the same side of `τ`
/// (by at least 1e-6 / sin τ − 1e-14). The test then decides exactly as
/// computing the angle would, and one `atan2` per scored frame is saved.
const COS_MARGIN: f64 = 1e-6;

impl ScoringTable {
    /// Prepares `frames`, predicting VFOA with `threshold` (radians).
    /// Blink frames and frames with neither an annotation nor a measured
    /// gaze are left out.
    pub fn new(frames: &FrameTable, threshold: f64) -> Self {
        let cos_band = (threshold > 0.0 && threshold < std::f64::consts::FRAC_PI_2)
            .then(|| (threshold.cos() - COS_MARGIN, threshold.cos() + COS_MARGIN));
        let mut table = ScoringTable {
            threshold,
            cos_band,
            ..Self::default()
        };
        for i in 0..frames.len() {
            let (vfoa, truth_gaze) = (frames.vfoa[i], frames.truth_gaze[i]);
            if frames.blink[i] || (vfoa.is_none() && truth_gaze.is_none()) {
                continue;
            }
            let views = frames.views(i);
            let start = table.target_ids.len() as u32;
            for v in views {
                table.target_ids.push(v.id);
                table.target_vecs.push(direction(v.direction));
            }
            let err_truth = match vfoa {
                Some(Vfoa::Target(id)) => truth_gaze
                    .or_else(|| views.iter().find(|v| v.id == id).map(|v| v.direction))
                    .map(direction),
                _ => None,
            };
            table.frames.push(ScoredFrame {
                frame: i as u32,
                start,
                end: table.target_ids.len() as u32,
                vfoa,
                err_truth,
                all_truth: truth_gaze.map(direction),
            });
        }
        table
    }

    /// Number of frames that count for some score.
    pub fn len(&self) -> usize {
        self.frames.len()
    }

    /// True when nothing can be scored.
    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    /// Scores every frame with the gaze `correct(frame index)` returns.
    pub fn score_all(&self, mut correct: impl FnMut(usize) -> Angles) -> Scores {
        let mut acc = Accumulator::default();
        for f in &self.frames {
            let gaze = correct(f.frame as usize);
            self.add(&mut acc, f, gaze);
        }
        acc.scores()
    }

    /// A scorer that receives the frames one by one in time order (online
    /// mode: the correction changes as the session goes on).
    pub fn stepper(&self) -> Stepper<'_> {
        Stepper {
            table: self,
            next: 0,
            acc: Accumulator::default(),
        }
    }

    #[inline]
    fn add(&self, acc: &mut Accumulator, f: &ScoredFrame, gaze: Angles) {
        let g = direction(gaze);
        let mut err = None;
        if let Some(truth) = &f.err_truth {
            let e = vector_angle(&g, truth).to_degrees();
            acc.err_sum += e;
            acc.err_n += 1;
            err = Some(e);
        }
        if let Some(truth) = &f.all_truth {
            // With a measured gaze, angErr's truth is that same vector.
            let e = match err {
                Some(e) if f.err_truth.as_ref() == Some(truth) => e,
                _ => vector_angle(&g, truth).to_degrees(),
            };
            acc.all_sum += e;
            acc.all_n += 1;
        }
        let Some(vfoa) = f.vfoa else {
            return;
        };
        acc.vfoa_n += 1;
        acc.vfoa_correct += u64::from(self.predict(f, &g) == vfoa);
    }

    /// The nearest target by angle if nearer than the threshold, else
    /// aversion. The nearest is found by the largest dot product (the same
    /// order as the angle, up to rounding in exact ties; ties go to the first
    /// target), and only its angle is computed.
    #[inline]
    fn predict(&self, f: &ScoredFrame, g: &Vector3<f64>) -> Vfoa {
        let (start, end) = (f.start as usize, f.end as usize);
        let mut best: Option<(usize, f64)> = None;
        for (k, v) in self.target_vecs[start..end].iter().enumerate() {
            let dot = g.dot(v);
            if best.is_none_or(|(_, b)| dot > b) {
                best = Some((k, dot));
            }
        }
        let Some((k, dot)) = best else {
            return Vfoa::Aversion;
        };
        let within = match self.cos_band {
            Some((below, _)) if dot < below => false,
            Some((_, above)) if dot > above => true,
            _ => vector_angle(g, &self.target_vecs[start + k]) < self.threshold,
        };
        match within {
            true => Vfoa::Target(self.target_ids[start + k]),
            false => Vfoa::Aversion,
        }
    }

    /// The angular error (degrees) of every frame annotated with a target,
    /// as `(frame index, error)` pairs, for gaze `correct(frame index)`
    /// (plots).
    pub fn errors(&self, mut correct: impl FnMut(usize) -> Angles) -> Vec<(usize, f64)> {
        self.frames
            .iter()
            .filter_map(|f| {
                let truth = f.err_truth.as_ref()?;
                let g = direction(correct(f.frame as usize));
                Some((f.frame as usize, vector_angle(&g, truth).to_degrees()))
            })
            .collect()
    }
}

/// Running sums, as the engine's `UserScore` keeps them.
#[derive(Debug, Clone, Copy, Default)]
struct Accumulator {
    err_sum: f64,
    err_n: u64,
    all_sum: f64,
    all_n: u64,
    vfoa_correct: u64,
    vfoa_n: u64,
}

impl Accumulator {
    fn scores(&self) -> Scores {
        let mean = |sum: f64, n: u64| (n > 0).then(|| sum / n as f64);
        Scores {
            ang_err_deg: mean(self.err_sum, self.err_n),
            ang_err_all_deg: mean(self.all_sum, self.all_n),
            vfoa_acc: mean(self.vfoa_correct as f64, self.vfoa_n),
            n_scored: self.vfoa_n,
        }
    }
}

/// Scores frames in time order; see [`ScoringTable::stepper`].
#[derive(Debug)]
pub struct Stepper<'a> {
    table: &'a ScoringTable,
    next: usize,
    acc: Accumulator,
}

impl Stepper<'_> {
    /// True when frame `frame` (an index in the user's frame table) is
    /// scored; frames must be asked about in increasing order.
    #[inline]
    pub fn wants(&self, frame: usize) -> bool {
        self.table
            .frames
            .get(self.next)
            .is_some_and(|f| f.frame as usize == frame)
    }

    /// Scores the frame [`wants`](Self::wants) returned true for.
    #[inline]
    pub fn score(&mut self, gaze: Angles) {
        if let Some(f) = self.table.frames.get(self.next) {
            self.table.add(&mut self.acc, f, gaze);
            self.next += 1;
        }
    }

    /// The scores so far.
    pub fn scores(&self) -> Scores {
        self.acc.scores()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use gazecal_engine::geometry::angles;
    use gazecal_engine::TargetView;
    use rand::{Rng, SeedableRng};

    /// One frame seeing `targets`, annotated with the first.
    fn table(targets: &[Angles], threshold: f64) -> ScoringTable {
        let views: Vec<TargetView> = (targets.iter().enumerate())
            .map(|(i, &direction)| TargetView {
                id: TargetId(i as u32),
                direction,
            })
            .collect();
        let frames = FrameTable {
            t: vec![0.0],
            gaze: vec![angles(0.0, 0.0)],
            head: vec![angles(0.0, 0.0)],
            blink: vec![false],
            vfoa: vec![Some(Vfoa::Target(TargetId(0)))],
            truth_gaze: vec![None],
            view_start: vec![0],
            views,
        };
        ScoringTable::new(&frames, threshold)
    }

    /// The prediction by the angle alone, as before the dot-product band.
    fn by_angle(table: &ScoringTable, g: &Vector3<f64>) -> Vfoa {
        let f = &table.frames[0];
        let (start, end) = (f.start as usize, f.end as usize);
        let mut best: Option<(usize, f64)> = None;
        for (k, v) in table.target_vecs[start..end].iter().enumerate() {
            let dot = g.dot(v);
            if best.is_none_or(|(_, b)| dot > b) {
                best = Some((k, dot));
            }
        }
        match best {
            Some((k, _)) if vector_angle(g, &table.target_vecs[start + k]) < table.threshold => {
                Vfoa::Target(table.target_ids[start + k])
            }
            _ => Vfoa::Aversion,
        }
    }

    #[test]
    fn the_dot_product_band_predicts_as_the_angle_does() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(7);
        let mut decided_by_dot = 0;
        for case in 0..20_000 {
            let threshold = [10f64, 1.0, 45.0, 89.0, 120.0][case % 5].to_radians();
            let targets: Vec<Angles> = (0..1 + case % 4)
                .map(|_| angles(rng.random_range(-1.2..1.2), rng.random_range(-0.8..0.8)))
                .collect();
            let table = table(&targets, threshold);
            // Gaze anywhere, or at the threshold's edge of a target, give or
            // take a few ulps to a few micro-radians.
            let gaze = match case % 3 {
                0 => angles(rng.random_range(-1.5..1.5), rng.random_range(-1.0..1.0)),
                _ => {
                    let off = threshold + [0.0, 1e-15, -1e-15, 3e-9, -3e-9, 1e-5][case % 6];
                    let turn: f64 = rng.random_range(0.0..std::f64::consts::TAU);
                    angles(targets[0].x + off * turn.cos(), targets[0].y + off * turn.sin())
                }
            };
            let g = direction(gaze);
            let f = table.frames[0];
            assert_eq!(table.predict(&f, &g), by_angle(&table, &g), "case {case}");
            if let Some((below, above)) = table.cos_band {
                let best = table
                    .target_vecs
                    .iter()
                    .map(|v| g.dot(v))
                    .fold(f64::MIN, f64::max);
                decided_by_dot += usize::from(best < below || best > above);
            }
        }
        assert!(
            decided_by_dot > 10_000,
            "{decided_by_dot} decided by the dot product"
        );
    }
}
