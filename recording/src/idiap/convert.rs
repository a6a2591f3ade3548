//! Converting one subject's idiap-txt frames to session records, after the
//! spec's "Mapping to session-recording-v1".
//!
//! Rules (the spec leaves these to the implementation):
//!
//! * **World frame** = the subject's HCS: every gaze record has the identity
//!   `head_rot` and the file's `eye`; target positions are re-published as
//!   `target` records on every line where they are finite. A target whose
//!   position is `nan` keeps its last position (no record); targets are never
//!   removed.
//! * **Ids**: the user is column 0; a target is `<subject>/<name>`, so that
//!   targets of different subjects (each in its own HCS) never collide when
//!   recordings are merged.
//! * **Kinds**: with a kind table (see [`scan_target_kinds`](super::scan_target_kinds),
//!   used by [`open_idiap_records`](super::open_idiap_records)) a target is a
//!   person iff its speaking flag is non-zero (1 or −1) somewhere in the file,
//!   since objects always have 0. Without one (pure streaming) the same rule
//!   is applied to the lines seen so far, so a person who has not spoken yet
//!   is published as an object and becomes a person from its first non-zero
//!   flag.
//! * **Speech**: everyone starts silent; `speech` records are emitted on
//!   changes only, for the subject (id = subject) and every target; −1
//!   (unknown) and `nan` count as silent.
//! * **Actions**: `grasp:<loc>` / `release:<loc>` become `action` records on
//!   target `<subject>/<loc>`, with `pos` = that target's position on the line
//!   when finite. Runs of identical consecutive action lines give one record
//!   (the first line). A location that is not a target with a known position
//!   is an error.
//! * **Gaze**: `t = frameIndex / fps`, `gaze = V⁻¹(gaze direction)` (after
//!   normalisation: yaw = atan2(x, z), pitch = asin(y)), `head = (yaw, −pitch)`
//!   of the camera-frame head pose. A line without a usable estimate (see
//!   [`IdiapFrame::has_gaze`]) gets no gaze and no truth record, but its
//!   targets, speech and action are still converted.
//! * **Truth**: a target name → that target (it must have a known position,
//!   else error), `aversion` → aversion, `na`/`no_data` → unannotated,
//!   `blink` → a `blink: true` gaze record and an unannotated truth.
//! * **Order within a line**: targets, speech, action, gaze, truth.

use std::collections::{HashMap, VecDeque};
use std::io::BufRead;

use crate::record::{ActionKind, Record, TargetKind, TruthVfoa};

use super::error::{IdiapError, IdiapProblem};
use super::frame::{IdiapFrame, IdiapVfoa};
use super::reader::IdiapReader;

/// `V⁻¹`: the `[yaw, pitch]` of a 3-D direction (normalised first);
/// `None` for a zero or non-finite vector.
pub fn yaw_pitch(v: [f64; 3]) -> Option<[f64; 2]> {
    let norm = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    if !(norm.is_finite() && norm > 0.0) {
        return None;
    }
    let y = (v[1] / norm).clamp(-1.0, 1.0);
    Some([v[0].atan2(v[2]), y.asin()])
}

/// The session-recording id of target `name` of subject `subject`.
pub fn target_id(subject: &str, name: &str) -> String {
    format!("{subject}/{name}")
}

#[derive(Debug, Default)]
struct TargetState {
    /// Has had a finite position (so it is a current target).
    current: bool,
    speaking: bool,
    voiced: bool,
}

/// Session records converted from one subject's idiap-txt frames; see the
/// module documentation for the rules. The first error ends the iteration.
pub struct IdiapRecords<R> {
    frames: IdiapReader<R>,
    kinds: Option<HashMap<String, TargetKind>>,
    subject: Option<String>,
    previous_frame: Option<u64>,
    subject_speaking: bool,
    targets: HashMap<String, TargetState>,
    previous_action: Option<(ActionKind, String)>,
    pending: VecDeque<Record>,
    done: bool,
}

/// Converts the frames of `reader` (one subject) into session records as
/// they are read, with the streaming kind rule.
pub fn idiap_to_records<R: BufRead>(reader: IdiapReader<R>) -> IdiapRecords<R> {
    IdiapRecords {
        frames: reader,
        kinds: None,
        subject: None,
        previous_frame: None,
        subject_speaking: false,
        targets: HashMap::new(),
        previous_action: None,
        pending: VecDeque::new(),
        done: false,
    }
}

impl<R: BufRead> IdiapRecords<R> {
    /// Uses a fixed kind per target name (as found by
    /// [`scan_target_kinds`](super::scan_target_kinds)); names missing from
    /// the table fall back to the streaming rule.
    pub fn with_target_kinds(mut self, kinds: HashMap<String, TargetKind>) -> Self {
        self.kinds = Some(kinds);
        self
    }

    fn error(&self, frame: &IdiapFrame, column: Option<usize>, problem: IdiapProblem) -> IdiapError {
        IdiapError::new(self.frames.name(), frame.line, column, problem)
    }

    fn convert(&mut self, frame: IdiapFrame) -> Result<(), IdiapError> {
        let subject = match &self.subject {
            Some(subject) if *subject != frame.id => {
                let problem = IdiapProblem::SubjectChanged {
                    first: subject.clone(),
                    found: frame.id.clone(),
                };
                return Err(self.error(&frame, Some(0), problem));
            }
            Some(subject) => subject.clone(),
            None => frame.id.clone(),
        };
        self.subject = Some(subject.clone());
        if let Some(previous) = self.previous_frame {
            if frame.frame_index < previous {
                let problem = IdiapProblem::FrameDecreasing {
                    frame: frame.frame_index,
                    previous,
                };
                return Err(self.error(&frame, Some(1), problem));
            }
        }
        self.previous_frame = Some(frame.frame_index);
        let t = frame.t;

        let mut speech = Vec::new();
        for (k, target) in frame.targets.iter().enumerate() {
            if frame.targets[..k].iter().any(|other| other.name == target.name) {
                let problem = IdiapProblem::DuplicateTarget(target.name.clone());
                return Err(self.error(&frame, Some(17 + 5 * k), problem));
            }
            let state = self.targets.entry(target.name.clone()).or_default();
            state.voiced |= target.speaking != 0;
            let kind = match self.kinds.as_ref().and_then(|k| k.get(&target.name)) {
                Some(kind) => *kind,
                None if state.voiced => TargetKind::Person,
                None => TargetKind::Object,
            };
            let id = target_id(&subject, &target.name);
            if target.pos.iter().all(|x| x.is_finite()) {
                state.current = true;
                self.pending.push_back(Record::Target {
                    t,
                    id: id.clone(),
                    kind,
                    pos: target.pos,
                });
            }
            let speaking = target.speaking == 1;
            if speaking != state.speaking {
                state.speaking = speaking;
                speech.push(Record::Speech { t, id, speaking });
            }
        }
        let speaking = frame.speaking == 1;
        if speaking != self.subject_speaking {
            self.subject_speaking = speaking;
            let id = subject.clone();
            self.pending.push_back(Record::Speech { t, id, speaking });
        }
        self.pending.extend(speech);

        if frame.action.is_some() && frame.action != self.previous_action {
            if let Some((action, location)) = &frame.action {
                let on_line = frame.targets.iter().find(|x| x.name == *location);
                let pos = on_line.map(|x| x.pos).filter(|p| p.iter().all(|x| x.is_finite()));
                let known = self.targets.get(location).is_some_and(|s| s.current);
                if pos.is_none() && !known {
                    let problem = IdiapProblem::UnknownActionTarget(location.clone());
                    return Err(self.error(&frame, Some(15), problem));
                }
                self.pending.push_back(Record::Action {
                    t,
                    user: subject.clone(),
                    object: target_id(&subject, location),
                    action: *action,
                    pos,
                });
            }
        }
        self.previous_action = frame.action.clone();

        let gaze = yaw_pitch(frame.gaze_dir);
        if let (Some(gaze), true) = (gaze, frame.has_gaze()) {
            let vfoa = match &frame.vfoa_gt {
                IdiapVfoa::Target(name) => {
                    if !self.targets.get(name).is_some_and(|s| s.current) {
                        let problem = IdiapProblem::UnknownVfoaTarget(name.clone());
                        return Err(self.error(&frame, Some(16), problem));
                    }
                    TruthVfoa::Target(target_id(&subject, name))
                }
                IdiapVfoa::Aversion => TruthVfoa::Aversion,
                IdiapVfoa::Unannotated | IdiapVfoa::Blink => TruthVfoa::Unannotated,
            };
            self.pending.push_back(Record::Gaze {
                t,
                user: subject.clone(),
                eye: frame.eye,
                head_rot: [1.0, 0.0, 0.0, 0.0],
                gaze,
                head: [frame.head_pose[2], -frame.head_pose[1]],
                blink: frame.vfoa_gt == IdiapVfoa::Blink,
            });
            self.pending.push_back(Record::Truth {
                t,
                user: subject,
                vfoa,
                gaze: None,
            });
        }
        Ok(())
    }
}

impl<R: BufRead> Iterator for IdiapRecords<R> {
    type Item = Result<Record, IdiapError>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            if let Some(record) = self.pending.pop_front() {
                return Some(Ok(record));
            }
            if self.done {
                return None;
            }
            let converted = match self.frames.next()? {
                Ok(frame) => self.convert(frame),
                Err(e) => Err(e),
            };
            if let Err(e) = converted {
                self.done = true;
                self.pending.clear();
                return Some(Err(e));
            }
        }
    }
}
