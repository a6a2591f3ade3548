//! Conversation: turn-taking (who really speaks, with overlaps, pauses
//! and backchannels), the VAD layer's view of it, and the gaze policy of
//! speakers and listeners.

use std::collections::VecDeque;

use crate::attention::{
    aversion, choose_by_share, look_at, AversionSpec, Focus, AVERSION_LOOK, FACE_LOOK, GLANCE_LOOK,
};
use crate::events::EventQueue;
use crate::geometry::Vec3;
use crate::random::{chance, exponential, lognormal, pick, stream, uniform, SimRng};
use crate::scenario::Scenario;
use crate::vad::{Vad, VadParams, LAPEL, MIC_ARRAY};
use crate::world::TargetSlot;

/// Share of between-speaker transitions that overlap: 0.4 (Heldner &
/// Edlund 2010, "Pauses, gaps and overlaps in conversations", J. Phonetics
/// 38: ≈40% of speaker changes are overlaps).
pub const OVERLAP_SHARE: f64 = 0.4;
/// Gap before the next turn (median s, log-sd): 0.3 s (gaps cluster at
/// 0–300 ms across languages, Stivers et al. 2009, PNAS 106; long tail).
pub const GAP: (f64, f64) = (0.3, 0.8);
/// Overlap at a speaker change (median s, log-sd): 0.25 s (Heldner &
/// Edlund 2010 report most overlaps shorter than 0.5 s).
pub const OVERLAP: (f64, f64) = (0.25, 0.6);
/// Longest overlap at a speaker change, seconds (bounds the planner).
pub const MAX_OVERLAP_S: f64 = 0.8;
/// Inter-pausal unit length inside a turn (median s, log-sd): 1.8 s
/// (assumption; IPUs of conversational speech last ≈1–3 s).
pub const IPU: (f64, f64) = (1.8, 0.6);
/// Pause inside a turn (median s, log-sd): 0.4 s (within-speaker pauses
/// are longer than between-speaker gaps, Heldner & Edlund 2010).
pub const PAUSE: (f64, f64) = (0.4, 0.5);
/// Backchannels ("mm-hm") per listener, per second of the other's turn:
/// one per 15 s (assumption; of the order reported for English
/// conversation, Ward & Tsukahara 2000, J. Pragmatics 32).
pub const BACKCHANNEL_RATE: f64 = 1.0 / 15.0;
/// Backchannel duration range, seconds (uniform).
pub const BACKCHANNEL_S: (f64, f64) = (0.25, 0.6);
/// Probability that a listener turns to a new speaker shortly after the
/// turn starts: 0.9 (assumption; listeners mostly follow the floor,
/// Holler & Kendrick 2015, "Unaddressed participants' gaze in multi-person
/// interaction", Front. Psychol. 6).
pub const P_FOLLOW_NEW_SPEAKER: f64 = 0.9;
/// Lag of that gaze shift after the turn onset (median s, log-sd): 0.45 s
/// (shifts at turn transitions fall ≈0.3–0.6 s after the new onset).
pub const FOLLOW_LAG: (f64, f64) = (0.45, 0.35);
/// Probability that a new speaker looks away as they start: 0.5 (speakers
/// look away at the beginning of utterances, Kendon 1967, Acta Psychol. 26).
pub const P_SPEAKER_AVERTS_AT_START: f64 = 0.5;
/// Probability that a listener leaves the speaker before the turn ends
/// (preparing to answer, or anticipating the next speaker): 0.4 (method.md
/// §9; anticipatory shifts, Holler & Kendrick 2015).
pub const P_LEAVE_BEFORE_END: f64 = 0.4;
/// How long before the turn end a leaving listener leaves, seconds (uniform).
pub const LEAVE_LEAD_S: (f64, f64) = (0.3, 1.2);
/// Probability that an anticipating listener of a meeting looks at the
/// next speaker (else away).
pub const P_ANTICIPATE_NEXT: f64 = 0.6;
/// Monologues: after this many seconds of one turn, listeners' share of
/// looking at the speaker starts to drop (method.md §9; assumption).
pub const MONOLOGUE_START_S: f64 = 20.0;
/// ... reaching its full drop after this many more seconds.
pub const MONOLOGUE_SPAN_S: f64 = 60.0;
/// ... of this fraction of the base share.
pub const MONOLOGUE_DROP: f64 = 0.25;

/// Gaze and turn-taking style of one conversation setup.
#[derive(Debug, Clone, Copy)]
pub struct Style {
    /// Time share a listener looks at the single speaker (base value).
    pub listener_at_speaker: f64,
    /// Time share a listener looks at the other listeners (all together).
    pub listener_at_others: f64,
    /// Time share a speaker looks at listeners (all together).
    pub speaker_at_listeners: f64,
    /// Time share of looks at someone during silences.
    pub silence_look: f64,
    /// Aversion directions, relative to the main partner (dyads) or the
    /// table centre (meeting).
    pub aversion: AversionSpec,
    /// The voice-activity detector.
    pub vad: VadParams,
}

/// UBImpressed interviews: formal, applicant answers at length. Shares set
/// to the paper's Table 4 statistics (40% aversion frames in Interviews)
/// and listeners looking ≈75% at speakers vs speakers ≈40% at listeners
/// (Argyle & Cook 1976).
pub const INTERVIEW: Style = Style {
    listener_at_speaker: 0.9,
    listener_at_others: 0.0,
    speaker_at_listeners: 0.4,
    silence_look: 0.5,
    aversion: AversionSpec {
        yaw_deg: (12.0, 35.0),
        pitch_deg: (-30.0, 8.0),
    },
    vad: MIC_ARRAY,
};

/// UBImpressed desk: more animated, bill and phone on the desk (48%
/// aversion frames in Desk, paper Table 4).
pub const DESK: Style = Style {
    listener_at_speaker: 0.84,
    listener_at_others: 0.0,
    speaker_at_listeners: 0.26,
    silence_look: 0.35,
    aversion: AversionSpec {
        yaw_deg: (10.0, 50.0),
        pitch_deg: (-50.0, 5.0),
    },
    vad: MIC_ARRAY,
};

/// KTH-Idiap meeting: speakers address the others most of the time (19%
/// aversion frames, paper Sec. 3.2).
pub const MEETING: Style = Style {
    listener_at_speaker: 0.86,
    listener_at_others: 0.06,
    speaker_at_listeners: 0.62,
    silence_look: 0.7,
    aversion: AversionSpec {
        yaw_deg: (0.0, 40.0),
        pitch_deg: (-45.0, -12.0),
    },
    vad: LAPEL,
};

/// Turn lengths (median s, log-sd): interviewer questions 5 s, applicant
/// answers 18 s (assumption for 5–10 min interviews of a few questions).
pub const INTERVIEW_TURNS: [(f64, f64); 2] = [(5.0, 0.6), (18.0, 0.7)];
/// Desk turns, both people (median s, log-sd): 6 s (assumption).
pub const DESK_TURN: (f64, f64) = (6.0, 0.7);
/// Meeting: presenter turns (median s, log-sd) 20 s, others 4 s, turns in
/// open discussion 3 s (assumption: presentations alternate with
/// questions and discussions, paper Sec. 3.2).
pub const MEETING_TURNS: [(f64, f64); 3] = [(20.0, 0.7), (4.0, 0.6), (3.0, 0.6)];
/// Mean length of a meeting phase (one student presenting, or open
/// discussion), seconds (assumption).
pub const MEETING_PHASE_S: f64 = 150.0;

#[derive(Debug, Clone, Copy)]
struct Turn {
    speaker: usize,
    start: f64,
    end: f64,
}

#[derive(Debug, Clone, Copy)]
enum Cue {
    Follow(usize),
    SpeakerStart,
    Leave(Option<usize>),
}

struct Listener {
    focus: Focus,
    until: f64,
    cues: Vec<(f64, Cue)>,
    rng: SimRng,
}

/// A conversation in progress: turn plan, VAD and every person's gaze.
pub struct Conversation {
    scenario: Scenario,
    style: Style,
    n: usize,
    turns: VecDeque<Turn>,
    next_start: f64,
    next_speaker: usize,
    presenter: Option<usize>,
    phase_until: f64,
    vad: Vad,
    rng: SimRng,
    people: Vec<Listener>,
}

/// The style of a conversation scenario (the meeting style for others).
pub fn style(scenario: Scenario) -> Style {
    match scenario {
        Scenario::DyadInterview => INTERVIEW,
        Scenario::DyadDesk => DESK,
        _ => MEETING,
    }
}

impl Conversation {
    /// A conversation among `ids` (index = person = user = its target
    /// index), everyone silent at t = 0.
    pub fn new(scenario: Scenario, seed: u64, ids: Vec<String>) -> Self {
        let style = style(scenario);
        let n = ids.len();
        let mut rng = stream(seed, 100);
        let first = if scenario == Scenario::Meeting4 {
            0
        } else {
            pick(&mut rng, &[1.0, 1.0])
        };
        let people = (0..n)
            .map(|i| Listener {
                focus: Focus::Aversion { dir: Vec3::z() },
                until: 0.0,
                cues: Vec::new(),
                rng: stream(seed, 110 + i as u64),
            })
            .collect();
        Conversation {
            scenario,
            style,
            n,
            turns: VecDeque::new(),
            next_start: uniform(&mut rng, 0.5, 2.0),
            next_speaker: first,
            presenter: None,
            phase_until: 0.0,
            vad: Vad::new(style.vad, ids),
            rng,
            people,
        }
    }

    /// The main parameters, for the recording header.
    pub fn describe(&self) -> String {
        let s = &self.style;
        format!(
            "turns: overlap share {OVERLAP_SHARE}, gap median {} s, backchannels 1/{:.0} s; gaze: listener at speaker {}, speaker at listeners {}, follow lag median {} s, leave-before-end p {P_LEAVE_BEFORE_END}; VAD: onset {} s, hangover {} s, merge overlaps p {}, false alarms {}/min, cross-talk p {}",
            GAP.0,
            1.0 / BACKCHANNEL_RATE,
            s.listener_at_speaker,
            s.speaker_at_listeners,
            FOLLOW_LAG.0,
            s.vad.onset_delay.0,
            s.vad.hangover.0,
            s.vad.merge_overlap_p,
            s.vad.false_alarm_per_min,
            s.vad.crosstalk_p
        )
    }

    fn turn_length(&mut self, speaker: usize) -> (f64, f64) {
        match self.scenario {
            Scenario::DyadInterview => INTERVIEW_TURNS[speaker.min(1)],
            Scenario::DyadDesk => DESK_TURN,
            _ => match self.presenter {
                Some(p) if p == speaker => MEETING_TURNS[0],
                Some(_) => MEETING_TURNS[1],
                None => MEETING_TURNS[2],
            },
        }
    }

    fn choose_next(&mut self, speaker: usize, start: f64) -> usize {
        let rng = &mut self.rng;
        if self.n == 2 {
            return if chance(rng, 0.85) { 1 - speaker } else { speaker };
        }
        if start >= self.phase_until {
            // New phase: a student presents (p2..p4), or open discussion.
            self.phase_until = start + exponential(rng, MEETING_PHASE_S).max(30.0);
            self.presenter = match pick(rng, &[1.0, 1.0, 1.0, 0.8]) {
                3 => None,
                k => Some(k + 1),
            };
        }
        let others: Vec<usize> = (0..self.n).filter(|&j| j != speaker).collect();
        let w: Vec<f64> = others
            .iter()
            .map(|&j| match self.presenter {
                // The presenter mostly hands over to the interviewer (p1).
                Some(p) if p == speaker && j == 0 => 3.0,
                Some(p) if p == speaker => 1.0,
                Some(p) if p == j => 4.0,
                Some(_) if j == 0 => 1.5,
                _ => 1.0,
            })
            .collect();
        others[pick(rng, &w)]
    }

    /// Plans turns until the last planned turn ends after `horizon`,
    /// queueing the VAD's speech records.
    pub fn plan(&mut self, q: &mut EventQueue, horizon: f64) {
        while self.turns.back().is_none_or(|t| t.end < horizon) {
            self.plan_turn(q);
        }
        let known = self.turns.back().map_or(0.0, |t| t.end - MAX_OVERLAP_S);
        self.vad.flush(q, known);
    }

    fn plan_turn(&mut self, q: &mut EventQueue) {
        let speaker = self.next_speaker;
        let start = self.next_start;
        let previous = self.turns.back().map(|t| t.speaker);
        let (median, sd) = self.turn_length(speaker);
        let length = lognormal(&mut self.rng, median, sd).clamp(0.6, 180.0);
        let end = start + length;
        let next = self.choose_next(speaker, end);
        let gap = if next == speaker {
            lognormal(&mut self.rng, PAUSE.0, PAUSE.1).max(0.3)
        } else if chance(&mut self.rng, OVERLAP_SHARE) {
            -lognormal(&mut self.rng, OVERLAP.0, OVERLAP.1)
                .min(MAX_OVERLAP_S)
                .min(0.5 * length)
        } else {
            lognormal(&mut self.rng, GAP.0, GAP.1).min(8.0)
        };
        self.next_start = end + gap;
        self.next_speaker = next;

        // True sounds: the speaker's IPUs, backchannels, noise, cross-talk.
        let rng = &mut self.rng;
        let mut sounds: Vec<(f64, usize, f64)> = Vec::new();
        let mut t = start;
        while t < end {
            let mut e = (t + lognormal(rng, IPU.0, IPU.1)).min(end);
            if end - e < 0.4 {
                e = end;
            }
            sounds.push((t, speaker, e));
            if self.style.vad.crosstalk_p > 0.0 && chance(rng, self.style.vad.crosstalk_p) {
                let other = (speaker + 1 + pick(rng, &vec![1.0; self.n - 1])) % self.n;
                let s = t + uniform(rng, 0.0, 0.3);
                sounds.push((s, other, (s + uniform(rng, 0.3, 1.0)).min(e.max(s + 0.2))));
            }
            t = e + lognormal(rng, PAUSE.0, PAUSE.1);
        }
        for person in 0..self.n {
            if person != speaker {
                let mut b = start + 0.8 + exponential(rng, 1.0 / BACKCHANNEL_RATE);
                while b < end - 0.8 {
                    sounds.push((b, person, b + uniform(rng, BACKCHANNEL_S.0, BACKCHANNEL_S.1)));
                    b += exponential(rng, 1.0 / BACKCHANNEL_RATE).max(1.0);
                }
            }
            let rate = self.style.vad.false_alarm_per_min / 60.0;
            let mut f = start + exponential(rng, 1.0 / rate);
            while f < end {
                let (lo, hi) = self.style.vad.false_alarm_s;
                sounds.push((f, person, f + uniform(rng, lo, hi)));
                f += exponential(rng, 1.0 / rate);
            }
        }
        sounds.sort_by(|a, b| a.0.total_cmp(&b.0));
        for (s, ch, e) in sounds {
            self.vad.feed(rng, q, ch, s, e);
        }

        // Gaze cues for everyone.
        for (u, person) in self.people.iter_mut().enumerate() {
            let r = &mut person.rng;
            let mut cues = Vec::new();
            if u == speaker {
                cues.push((start, Cue::SpeakerStart));
            } else {
                if previous != Some(speaker) && chance(r, P_FOLLOW_NEW_SPEAKER) {
                    cues.push((
                        start + lognormal(r, FOLLOW_LAG.0, FOLLOW_LAG.1),
                        Cue::Follow(speaker),
                    ));
                }
                if chance(r, P_LEAVE_BEFORE_END) {
                    let lead = uniform(r, LEAVE_LEAD_S.0, LEAVE_LEAD_S.1).min(0.5 * length);
                    let to = (next != speaker && next != u).then_some(next);
                    cues.push((end - lead, Cue::Leave(to)));
                }
            }
            for cue in cues {
                let at = person.cues.partition_point(|c| c.0 <= cue.0);
                person.cues.insert(at, cue);
            }
        }
        self.turns.push_back(Turn { speaker, start, end });
    }

    fn current(&self, t: f64) -> Option<Turn> {
        self.turns
            .iter()
            .rev()
            .find(|tr| tr.start <= t && t < tr.end)
            .copied()
    }

    /// Forgets turns that ended before `t` (bounded memory).
    pub fn prune(&mut self, t: f64) {
        while self.turns.front().is_some_and(|tr| tr.end < t - 1.0) && self.turns.len() > 1 {
            self.turns.pop_front();
        }
    }

    /// The true speaker whose turn covers `t`, if any.
    pub fn speaker_at(&self, t: f64) -> Option<usize> {
        self.current(t).map(|tr| tr.speaker)
    }

    /// Person `u`'s focus at `t` (frames in non-decreasing `t`); person `j`
    /// is target `j`, eyes at `eyes[j]`.
    pub fn focus(&mut self, u: usize, t: f64, eyes: &[Vec3], targets: &[TargetSlot]) -> Focus {
        let turn = self.current(t);
        let style = self.style;
        let n = self.n;
        let partner_dir = |eyes: &[Vec3]| -> Vec3 {
            if n == 2 {
                (eyes[1 - u] - eyes[u]).normalize()
            } else {
                let centre = eyes.iter().sum::<Vec3>() / n as f64;
                (centre - eyes[u]).normalize()
            }
        };
        let p = &mut self.people[u];
        let reference = partner_dir(eyes);
        let averted = |r: &mut SimRng| aversion(r, &style.aversion, &eyes[u], &reference, targets, Some(u));
        while p.cues.first().is_some_and(|c| c.0 <= t) {
            let (_, cue) = p.cues.remove(0);
            match cue {
                Cue::Follow(s) => {
                    p.focus = look_at(&mut p.rng, s, true);
                    p.until = t + lognormal(&mut p.rng, FACE_LOOK.0, FACE_LOOK.1);
                }
                Cue::SpeakerStart => {
                    if chance(&mut p.rng, P_SPEAKER_AVERTS_AT_START) {
                        p.focus = averted(&mut p.rng);
                        p.until = t + lognormal(&mut p.rng, AVERSION_LOOK.0, AVERSION_LOOK.1);
                    }
                }
                Cue::Leave(next) => {
                    match next {
                        Some(j) if n > 2 && chance(&mut p.rng, P_ANTICIPATE_NEXT) => {
                            p.focus = look_at(&mut p.rng, j, true);
                            p.until = t + lognormal(&mut p.rng, FACE_LOOK.0, FACE_LOOK.1);
                        }
                        _ => {
                            p.focus = averted(&mut p.rng);
                            p.until = t + lognormal(&mut p.rng, AVERSION_LOOK.0, AVERSION_LOOK.1);
                        }
                    };
                }
            }
        }
        if t < p.until {
            return p.focus.clone();
        }
        // A new episode, chosen by role-dependent time shares.
        let others: Vec<usize> = (0..n).filter(|&j| j != u).collect();
        let mut options: Vec<(f64, (f64, f64))> = Vec::new();
        let mut choices: Vec<Option<usize>> = Vec::new();
        match turn {
            Some(tr) if tr.speaker == u => {
                for &j in &others {
                    options.push((style.speaker_at_listeners / others.len() as f64, FACE_LOOK));
                    choices.push(Some(j));
                }
                options.push((1.0 - style.speaker_at_listeners, AVERSION_LOOK));
            }
            Some(tr) => {
                let elapsed = t - tr.start;
                let drop =
                    MONOLOGUE_DROP * ((elapsed - MONOLOGUE_START_S) / MONOLOGUE_SPAN_S).clamp(0.0, 1.0);
                let at_speaker = style.listener_at_speaker * (1.0 - drop);
                let rest = others.len().saturating_sub(1).max(1) as f64;
                for &j in &others {
                    if j == tr.speaker {
                        options.push((at_speaker, FACE_LOOK));
                    } else {
                        options.push((style.listener_at_others / rest, GLANCE_LOOK));
                    }
                    choices.push(Some(j));
                }
                let look: f64 = options.iter().map(|o| o.0).sum();
                options.push(((1.0 - look).max(0.0), AVERSION_LOOK));
            }
            None => {
                for &j in &others {
                    options.push((style.silence_look / others.len() as f64, GLANCE_LOOK));
                    choices.push(Some(j));
                }
                options.push((1.0 - style.silence_look, AVERSION_LOOK));
            }
        }
        choices.push(None);
        let k = choose_by_share(&mut p.rng, &options);
        let (median, sd) = options[k].1;
        p.focus = match choices[k] {
            Some(j) => look_at(&mut p.rng, j, true),
            None => averted(&mut p.rng),
        };
        p.until = t + lognormal(&mut p.rng, median, sd);
        p.focus.clone()
    }
}
