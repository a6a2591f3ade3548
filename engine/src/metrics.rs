//! Scoring (Eq. 19): angular error and VFOA accuracy per user, then averaged
//! over users, with the recording format's conventions.

use crate::geometry::{angular_distance, Angles};
use crate::vfoa::{estimate_vfoa, TargetView, Vfoa};

/// The annotation of one frame, as far as scoring needs it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Annotation {
    /// The annotated VFOA (`None`: unannotated, not scored).
    pub vfoa: Option<Vfoa>,
    /// A measured ground-truth gaze direction, if the recording has one.
    pub gaze: Option<Angles>,
}

/// Running sums of one user's scores.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct UserScore {
    err_sum: f64,
    err_frames: u64,
    err_all_sum: f64,
    err_all_frames: u64,
    vfoa_correct: u64,
    vfoa_frames: u64,
}

/// One user's (or one average's) scores; `None` where nothing was scored.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Scores {
    /// `angErr`, degrees.
    pub ang_err_deg: Option<f64>,
    /// `angErrAll`, degrees.
    pub ang_err_all_deg: Option<f64>,
    /// `vfoaAcc`, 0–1.
    pub vfoa_acc: Option<f64>,
    /// Annotated frames scored for VFOA.
    pub n_scored: u64,
}

impl UserScore {
    /// Nothing scored yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// Scores one frame whose (possibly corrected) gaze is `gaze`. Blink
    /// frames and unannotated frames are not scored; `targets` are the
    /// user's current targets, `threshold` the VFOA threshold (radians).
    pub fn add(
        &mut self,
        gaze: Angles,
        blink: bool,
        annotation: &Annotation,
        targets: &[TargetView],
        threshold: f64,
    ) {
        if blink {
            return;
        }
        if let Some(truth) = annotation.gaze {
            self.err_all_sum += angular_distance(gaze, truth).to_degrees();
            self.err_all_frames += 1;
        }
        let Some(vfoa) = annotation.vfoa else {
            return;
        };
        if let Vfoa::Target(id) = vfoa {
            let truth = annotation
                .gaze
                .or_else(|| targets.iter().find(|t| t.id == id).map(|t| t.direction));
            if let Some(truth) = truth {
                self.err_sum += angular_distance(gaze, truth).to_degrees();
                self.err_frames += 1;
            }
        }
        self.vfoa_frames += 1;
        if estimate_vfoa(gaze, targets, threshold) == vfoa {
            self.vfoa_correct += 1;
        }
    }

    /// The user's scores.
    pub fn scores(&self) -> Scores {
        let mean = |sum: f64, n: u64| (n > 0).then(|| sum / n as f64);
        Scores {
            ang_err_deg: mean(self.err_sum, self.err_frames),
            ang_err_all_deg: mean(self.err_all_sum, self.err_all_frames),
            vfoa_acc: mean(self.vfoa_correct as f64, self.vfoa_frames),
            n_scored: self.vfoa_frames,
        }
    }
}

/// The average over users of each score, over the users where it exists.
pub fn average_over_users(users: &[Scores]) -> Scores {
    let mean = |f: fn(&Scores) -> Option<f64>| {
        let values: Vec<f64> = users.iter().filter_map(f).collect();
        (!values.is_empty()).then(|| values.iter().sum::<f64>() / values.len() as f64)
    };
    Scores {
        ang_err_deg: mean(|s| s.ang_err_deg),
        ang_err_all_deg: mean(|s| s.ang_err_all_deg),
        vfoa_acc: mean(|s| s.vfoa_acc),
        n_scored: users.iter().map(|s| s.n_scored).sum(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::angles;
    use crate::vfoa::TargetId;

    #[test]
    fn scores_follow_the_conventions() {
        let d = |x: f64| x.to_radians();
        let targets = [
            TargetView {
                id: TargetId(1),
                direction: angles(d(-20.0), 0.0),
            },
            TargetView {
                id: TargetId(2),
                direction: angles(d(20.0), 0.0),
            },
        ];
        let at = |id| Annotation {
            vfoa: Some(Vfoa::Target(TargetId(id))),
            gaze: None,
        };
        let mut s = UserScore::new();
        let thr = d(10.0);
        s.add(angles(d(-16.0), 0.0), false, &at(1), &targets, thr); // 4°, correct
        s.add(angles(d(8.0), 0.0), false, &at(2), &targets, thr); // 12°, aversion predicted: wrong
        s.add(
            angles(0.0, 0.0),
            false,
            &Annotation {
                vfoa: Some(Vfoa::Aversion),
                gaze: None,
            },
            &targets,
            thr,
        ); // correct
        s.add(angles(0.0, 0.0), true, &at(1), &targets, thr); // blink: ignored
        s.add(
            angles(0.0, 0.0),
            false,
            &Annotation {
                vfoa: None,
                gaze: None,
            },
            &targets,
            thr,
        ); // unannotated
        let r = s.scores();
        assert!((r.ang_err_deg.unwrap() - 8.0).abs() < 1e-9);
        assert!((r.vfoa_acc.unwrap() - 2.0 / 3.0).abs() < 1e-12);
        assert_eq!(r.ang_err_all_deg, None);
        assert_eq!(r.n_scored, 3);
        let avg = average_over_users(&[r, UserScore::new().scores()]);
        assert_eq!(avg.ang_err_deg, r.ang_err_deg);
    }
}
