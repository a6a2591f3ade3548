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
}

impl ScoringTable {
    /// Prepares `frames`, predicting VFOA with `threshold` (radians).
    /// Blink frames and frames with neither an annotation nor a measured
    /// gaze are left out.
    pub fn new(frames: &FrameTable, threshold: f64) -> Self {
        let mut table = ScoringTable {
            threshold,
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
        match best {
            Some((k, _)) if vector_angle(g, &self.target_vecs[start + k]) < self.threshold => {
                Vfoa::Target(self.target_ids[start + k])
            }
            _ => Vfoa::Aversion,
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
