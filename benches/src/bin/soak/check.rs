//! Checking the corrected stream against the known truth: who got calibrated, whether
//! returning users resumed their stored calibration, and how close corrected gaze is.

use gazecal_engine::angles;
use gazecal_engine::geometry::angular_distance;
use gazecal_ipc_types::CorrectedGaze;
use serde::Serialize;

use crate::world::{user_of, World, FPS};

/// What a corrected frame said about its user's calibration.
#[derive(Debug, Clone, Copy, Default)]
struct Obs {
    calibrated: bool,
    sample_count: u32,
    generation: u64,
}

/// What the checker knows of one user.
#[derive(Debug, Clone, Default)]
struct Track {
    /// Visits started (by the publisher).
    visits: u32,
    /// Tick the latest visit started on.
    visit_start_tick: u64,
    /// Visit of the latest corrected frame, 1-based; 0: none yet.
    observed_visit: u32,
    /// First and latest corrected frame of the observed visit.
    first: Option<Obs>,
    last: Option<Obs>,
    /// Latest corrected frame of the visit before.
    previous_end: Option<Obs>,
    /// The observed visit's first refit was looked at.
    refit_checked: bool,
    ever_calibrated: bool,
}

/// An error histogram in 0.05° bins up to 45°.
#[derive(Debug, Clone)]
struct Histogram {
    bins: Vec<u64>,
    count: u64,
}

const BIN_DEG: f64 = 0.05;

impl Histogram {
    fn new() -> Self {
        Histogram {
            bins: vec![0; 900],
            count: 0,
        }
    }

    fn add(&mut self, deg: f64) {
        let i = ((deg / BIN_DEG) as usize).min(self.bins.len() - 1);
        self.bins[i] += 1;
        self.count += 1;
    }

    fn quantile(&self, q: f64) -> Option<f64> {
        if self.count == 0 {
            return None;
        }
        let want = (q * self.count as f64).ceil().max(1.0) as u64;
        let mut seen = 0;
        for (i, n) in self.bins.iter().enumerate() {
            seen += n;
            if seen >= want {
                return Some((i as f64 + 0.5) * BIN_DEG);
            }
        }
        Some(self.bins.len() as f64 * BIN_DEG)
    }
}

/// Counts of what the corrected stream showed.
#[derive(Debug, Default, Clone, Copy, Serialize)]
pub struct Checks {
    /// Corrected frames read (valid, of a known user).
    pub corrected_frames: u64,
    /// … with the calibrated flag.
    pub calibrated_frames: u64,
    /// Corrected frames of a user id this soak never used.
    pub corrected_unknown_user: u64,
    /// Corrected frames that failed validation.
    pub corrected_invalid: u64,
    /// Users with at least one calibrated frame.
    pub users_ever_calibrated: usize,
    /// Observed visits (at least one corrected frame).
    pub visits_observed: u64,
    /// Observed visits whose last corrected frame was calibrated.
    pub visits_ending_calibrated: u64,
    /// Returns of a user whose previous visit ended calibrated.
    pub returns_after_calibrated: u64,
    /// … whose first corrected frame was already calibrated.
    pub returns_first_frame_calibrated: u64,
    /// … whose first refit in the new visit continued the stored calibration (generation
    /// above, and sample count at least, those of the previous visit's end).
    pub returns_resumed_with_history: u64,
    /// … whose first refit looked like a cold start.
    pub returns_cold: u64,
}

/// Reads every corrected frame and keeps [`Checks`] and the error histograms.
pub struct Checker {
    tracks: Vec<Track>,
    /// The counts so far.
    pub checks: Checks,
    /// Angle between raw gaze and the truth, calibrated frames, degrees.
    raw_err: Histogram,
    /// Angle between corrected gaze and the truth, calibrated frames, degrees.
    corrected_err: Histogram,
    second_frames: u64,
    second_calibrated: u64,
    second_samples: u64,
}

impl Checker {
    /// A checker for user ids `0..users`.
    pub fn new(users: usize) -> Self {
        Checker {
            tracks: vec![Track::default(); users],
            checks: Checks::default(),
            raw_err: Histogram::new(),
            corrected_err: Histogram::new(),
            second_frames: 0,
            second_calibrated: 0,
            second_samples: 0,
        }
    }

    /// The publisher started a visit of `user` on `tick`.
    pub fn visit_started(&mut self, user: usize, tick: u64) {
        if let Some(t) = self.tracks.get_mut(user) {
            t.visits += 1;
            t.visit_start_tick = tick;
        }
    }

    /// The `q` quantile of the raw and of the corrected gaze's error on calibrated frames,
    /// degrees (`None` before any).
    pub fn error_quantiles(&self, q: f64) -> (Option<f64>, Option<f64>) {
        (self.raw_err.quantile(q), self.corrected_err.quantile(q))
    }

    /// One corrected frame read back.
    pub fn corrected(&mut self, world: &World, c: &CorrectedGaze) {
        if c.validate().is_err() {
            self.checks.corrected_invalid += 1;
            return;
        }
        let Some(user) = user_of(&c.user).filter(|&u| u < self.tracks.len()) else {
            self.checks.corrected_unknown_user += 1;
            return;
        };
        let tick = (c.t * FPS).round().max(0.0) as u64;
        self.checks.corrected_frames += 1;
        self.second_frames += 1;
        let obs = Obs {
            calibrated: c.is_calibrated(),
            sample_count: c.sample_count,
            generation: c.params_generation,
        };
        let checks = &mut self.checks;
        let track = &mut self.tracks[user];
        let visit = if tick >= track.visit_start_tick {
            track.visits
        } else {
            track.visits.saturating_sub(1)
        };
        if visit > track.observed_visit {
            // A new visit: close the previous one, then look at how this one starts.
            if let Some(last) = track.last {
                track.previous_end = Some(last);
                checks.visits_ending_calibrated += u64::from(last.calibrated);
            }
            track.observed_visit = visit;
            track.first = Some(obs);
            track.refit_checked = false;
            checks.visits_observed += 1;
            if track.previous_end.is_some_and(|p| p.calibrated) {
                checks.returns_after_calibrated += 1;
                checks.returns_first_frame_calibrated += u64::from(obs.calibrated);
            }
        }
        if visit == track.observed_visit {
            track.last = Some(obs);
            let first = track.first.unwrap_or(obs);
            if !track.refit_checked && obs.generation > first.generation {
                track.refit_checked = true;
                if let Some(prev) = track.previous_end.filter(|p| p.calibrated) {
                    if obs.generation > prev.generation && obs.sample_count >= prev.sample_count {
                        checks.returns_resumed_with_history += 1;
                    } else {
                        checks.returns_cold += 1;
                    }
                }
            }
        }
        if obs.calibrated {
            checks.calibrated_frames += 1;
            self.second_calibrated += 1;
            self.second_samples += u64::from(obs.sample_count);
            if !track.ever_calibrated {
                track.ever_calibrated = true;
                checks.users_ever_calibrated += 1;
            }
            if c.flags & gazecal_ipc_types::CORRECTED_FLAG_BLINK == 0 {
                if let Some(truth) = world.true_gaze(user, tick) {
                    let raw = angles(c.raw_gaze[0], c.raw_gaze[1]);
                    let corrected = angles(c.corrected[0], c.corrected[1]);
                    self.raw_err.add(angular_distance(raw, truth).to_degrees());
                    self.corrected_err
                        .add(angular_distance(corrected, truth).to_degrees());
                }
            }
        }
    }

    /// Closes every user's last observed visit (end of the run).
    pub fn finish(&mut self) {
        for t in &self.tracks {
            if let Some(last) = t.last {
                self.checks.visits_ending_calibrated += u64::from(last.calibrated);
            }
        }
    }

    /// Since the last call: the share of calibrated frames, and their users' mean
    /// calibration-set size (what a calibrator in memory holds).
    pub fn take_second(&mut self) -> (f64, f64) {
        let per = |n: u64, d: u64| if d == 0 { 0.0 } else { n as f64 / d as f64 };
        let out = (
            per(self.second_calibrated, self.second_frames),
            per(self.second_samples, self.second_calibrated),
        );
        self.second_frames = 0;
        self.second_calibrated = 0;
        self.second_samples = 0;
        out
    }
}
