//! Voice-activity detection: the layer between who really speaks and the
//! `speech` records. It reacts late to onsets and offsets (bridging short
//! pauses), misses some very short sounds, fires on noise and cross-talk,
//! and often reports overlapping speech as the first speaker only.

use gazecal_recording::Record;

use crate::events::EventQueue;
use crate::random::{chance, normal, SimRng};

/// Parameters of one detector.
#[derive(Debug, Clone, Copy)]
pub struct VadParams {
    /// Onset detection delay, seconds (mean, sd; clamped ≥ 0.03).
    pub onset_delay: (f64, f64),
    /// Offset delay ("hangover"), seconds (mean, sd; clamped ≥ 0.05).
    pub hangover: (f64, f64),
    /// Sounds shorter than this (seconds) are missed with
    /// [`miss_short_p`](Self::miss_short_p).
    pub min_detect_s: f64,
    /// Probability of missing a short sound.
    pub miss_short_p: f64,
    /// Probability that speech starting while another channel is detected
    /// is suppressed until that channel goes silent (overlap reported as
    /// one speaker).
    pub merge_overlap_p: f64,
    /// Rate of false alarms per channel (noise, laughter, coughs), per minute.
    pub false_alarm_per_min: f64,
    /// Duration range of a false alarm, seconds.
    pub false_alarm_s: (f64, f64),
    /// Probability that an utterance leaks into another person's channel
    /// (cross-talk on close-talk microphones).
    pub crosstalk_p: f64,
}

/// UBImpressed-like microphone array that localises one source at a time
/// ("a microphone array that automatically detects the beginning and end
/// of each participant utterances", paper Sec. 3.1). Onset 0.15 s and
/// hangover 0.3 s are typical of frame-based energy VADs with smoothing
/// (e.g. ITU-T G.729 Annex B uses a hangover; assumption for the values);
/// a source-localising array mostly reports one speaker in overlaps
/// (merge 0.7, assumption); 1 false alarm/min (assumption).
pub const MIC_ARRAY: VadParams = VadParams {
    onset_delay: (0.15, 0.05),
    hangover: (0.3, 0.1),
    min_detect_s: 0.3,
    miss_short_p: 0.4,
    merge_overlap_p: 0.7,
    false_alarm_per_min: 1.0,
    false_alarm_s: (0.2, 0.8),
    crosstalk_p: 0.0,
};

/// KTH-Idiap-like lapel microphones with an intensity threshold ("the
/// utterance information was also estimated using sound intensity", paper
/// Sec. 3.2): separate channels (merge 0.4), cross-talk on 5% of
/// utterances, 1 false alarm/min (assumptions).
pub const LAPEL: VadParams = VadParams {
    onset_delay: (0.12, 0.05),
    hangover: (0.35, 0.1),
    min_detect_s: 0.25,
    miss_short_p: 0.3,
    merge_overlap_p: 0.4,
    false_alarm_per_min: 1.0,
    false_alarm_s: (0.2, 0.8),
    crosstalk_p: 0.05,
};

/// The detector state: per channel, the currently reported interval.
pub struct Vad {
    params: VadParams,
    ids: Vec<String>,
    active: Vec<Option<(f64, f64)>>,
}

impl Vad {
    /// A detector for the people `ids`, everyone silent.
    pub fn new(params: VadParams, ids: Vec<String>) -> Self {
        let n = ids.len();
        Vad {
            params,
            ids,
            active: vec![None; n],
        }
    }

    /// The detector's parameters.
    pub fn params(&self) -> &VadParams {
        &self.params
    }

    fn emit(&self, q: &mut EventQueue, ch: usize, t: f64, speaking: bool) {
        q.push(Record::Speech {
            t,
            id: self.ids[ch].clone(),
            speaking,
        });
    }

    /// Feeds one true sound of channel `ch` in `[start, end]`. Sounds must
    /// be fed in (roughly) increasing `start`.
    pub fn feed(&mut self, rng: &mut SimRng, q: &mut EventQueue, ch: usize, start: f64, end: f64) {
        let p = self.params;
        if end - start < p.min_detect_s && chance(rng, p.miss_short_p) {
            return;
        }
        let mut on = start + normal(rng, p.onset_delay.0, p.onset_delay.1).max(0.03);
        let off = end + normal(rng, p.hangover.0, p.hangover.1).max(0.05);
        let already_on = self.active[ch].is_some_and(|(_, until)| on <= until);
        if !already_on {
            for (other, a) in self.active.iter().enumerate() {
                if let Some((_, until)) = a {
                    if other != ch && *until > on && chance(rng, p.merge_overlap_p) {
                        on = until + 0.03;
                    }
                }
            }
            if on >= off {
                return;
            }
        }
        match self.active[ch] {
            Some((since, until)) if on <= until => self.active[ch] = Some((since, until.max(off))),
            Some((_, until)) => {
                self.emit(q, ch, until, false);
                self.emit(q, ch, on, true);
                self.active[ch] = Some((on, off));
            }
            None => {
                self.emit(q, ch, on, true);
                self.active[ch] = Some((on, off));
            }
        }
    }

    /// Reports the end of every detection that ends before `before` (no
    /// later sound can extend it).
    pub fn flush(&mut self, q: &mut EventQueue, before: f64) {
        for ch in 0..self.active.len() {
            if let Some((_, until)) = self.active[ch] {
                if until < before {
                    self.emit(q, ch, until, false);
                    self.active[ch] = None;
                }
            }
        }
    }
}
