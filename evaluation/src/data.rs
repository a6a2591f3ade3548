//! What one streaming pass over a recording keeps per user for evaluation:
//! compact per-frame arrays (gaze, head, targets as seen, annotation) and the
//! weak labels with the moment each became available. O(frames) numbers,
//! no records and no strings.

use crate::error::EvalError;
use crate::session::{LabelSource, SessionAdapter, SessionSink};
use crate::source::{detect_format, display_name, open_records, InputFormat, PARSE_AHEAD_LINES};
use gazecal_engine::geometry::Angles;
use gazecal_engine::metrics::Annotation;
use gazecal_engine::prior::{oracle_label, LabelConfig, Labelled, UserFrame};
use gazecal_engine::{Sample, TargetId, TargetView, Vfoa};
use gazecal_recording::{Record, RecordingReader};
use std::path::Path;

/// One user's frames, column by column, in time order.
#[derive(Debug, Clone, Default)]
pub struct FrameTable {
    /// Session time of each frame.
    pub t: Vec<f64>,
    /// Uncalibrated gaze `g`.
    pub gaze: Vec<Angles>,
    /// Head pose `h`.
    pub head: Vec<Angles>,
    /// Blink flag (never scored, never labelled).
    pub blink: Vec<bool>,
    /// Annotated VFOA (`None`: no truth record or unannotated).
    pub vfoa: Vec<Option<Vfoa>>,
    /// Measured ground-truth gaze, when the truth record carries one.
    pub truth_gaze: Vec<Option<Angles>>,
    /// Frame `i` sees `views[view_start[i]..view_start[i + 1]]`.
    pub view_start: Vec<u32>,
    /// The other targets as seen from each frame.
    pub views: Vec<TargetView>,
}

impl FrameTable {
    /// Number of frames.
    pub fn len(&self) -> usize {
        self.t.len()
    }

    /// True when there is no frame.
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }

    /// The targets seen from frame `i`.
    pub fn views(&self, i: usize) -> &[TargetView] {
        let end = self
            .view_start
            .get(i + 1)
            .map_or(self.views.len(), |e| *e as usize);
        &self.views[self.view_start[i] as usize..end]
    }

    /// The annotation of frame `i`.
    pub fn annotation(&self, i: usize) -> Annotation {
        Annotation {
            vfoa: self.vfoa[i],
            gaze: self.truth_gaze[i],
        }
    }

    /// The index of the frame at exactly time `t`, if any.
    pub fn index_of(&self, t: f64) -> Option<usize> {
        let i = self.t.partition_point(|x| *x < t);
        (self.t.get(i) == Some(&t)).then_some(i)
    }

    fn push(&mut self, frame: &UserFrame, targets: &[TargetView]) {
        self.t.push(frame.t);
        self.gaze.push(frame.gaze);
        self.head.push(frame.head);
        self.blink.push(frame.blink);
        self.vfoa.push(None);
        self.truth_gaze.push(None);
        self.view_start.push(self.views.len() as u32);
        self.views.extend_from_slice(targets);
    }
}

/// A calibration sample and when it became available.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LabelEntry {
    /// Index of the labelled frame.
    pub frame: u32,
    /// The label can be used from this frame on (frames before it were
    /// already corrected when it arrived): one past the labelled frame for
    /// conversation and oracle labels, one past the last frame before the
    /// event for manipulation labels.
    pub available_from: u32,
    /// The sample.
    pub sample: Sample,
    /// Which prior produced it (`None` for an oracle label).
    pub source: Option<LabelSource>,
}

/// Everything evaluation needs about one user of one recording.
#[derive(Debug, Clone)]
pub struct UserData {
    /// The user's id in the recording.
    pub name: String,
    /// The recording's display name.
    pub recording: String,
    /// Position of the recording in the evaluation's input list.
    pub recording_index: usize,
    /// Position of the user in the recording (order of first frame).
    pub user_index: usize,
    /// The user's interned id.
    pub id: TargetId,
    /// The frames.
    pub frames: FrameTable,
    /// Weak labels in order of arrival.
    pub weak: Vec<LabelEntry>,
}

impl UserData {
    /// The oracle labels: every non-blink frame annotated with a target it
    /// sees, available right after that frame.
    pub fn oracle_labels(&self) -> Vec<LabelEntry> {
        let f = &self.frames;
        (0..f.len())
            .filter_map(|i| {
                let truth = match f.vfoa[i] {
                    Some(Vfoa::Target(id)) => Some(id),
                    _ => None,
                };
                let frame = UserFrame {
                    t: f.t[i],
                    gaze: f.gaze[i],
                    head: f.head[i],
                    eye: nalgebra::Point3::origin(),
                    head_rot: nalgebra::UnitQuaternion::identity(),
                    blink: f.blink[i],
                };
                let sample = oracle_label(&frame, truth, f.views(i))?;
                Some(LabelEntry {
                    frame: i as u32,
                    available_from: i as u32 + 1,
                    sample,
                    source: None,
                })
            })
            .filter(|l| l.sample.is_finite())
            .collect()
    }
}

/// The [`SessionSink`] that fills one [`UserData`] per user.
#[derive(Debug)]
struct Collector {
    recording: String,
    recording_index: usize,
    users: Vec<UserData>,
}

impl SessionSink for Collector {
    fn user_added(&mut self, user: usize, id: TargetId, name: &str) {
        debug_assert_eq!(user, self.users.len());
        self.users.push(UserData {
            name: name.to_owned(),
            recording: self.recording.clone(),
            recording_index: self.recording_index,
            user_index: user,
            id,
            frames: FrameTable::default(),
            weak: Vec::new(),
        });
    }

    fn frame(&mut self, user: usize, frame: &UserFrame, targets: &[TargetView]) {
        self.users[user].frames.push(frame, targets);
    }

    fn label(&mut self, user: usize, label: &Labelled, source: LabelSource) {
        let data = &mut self.users[user];
        let frames = &data.frames;
        let frame = match source {
            LabelSource::Conversation => frames.len().checked_sub(1),
            LabelSource::Manipulation => frames.index_of(label.t),
        };
        if let Some(frame) = frame {
            data.weak.push(LabelEntry {
                frame: frame as u32,
                available_from: frames.len() as u32,
                sample: label.sample,
                source: Some(source),
            });
        }
    }

    fn truth(&mut self, user: usize, annotation: &Annotation) {
        let frames = &mut self.users[user].frames;
        if let Some(last) = frames.len().checked_sub(1) {
            frames.vfoa[last] = annotation.vfoa;
            frames.truth_gaze[last] = annotation.gaze;
        }
    }
}

/// Reads the recording at `path` once, streaming, and returns its users'
/// data in order of first frame. `fps` is used for idiap-txt files.
///
/// A session recording is read pipelined
/// ([`RecordingReader::try_for_each_pipelined`]): the session adapter
/// works on one block of records while the next is read and parsed on the
/// other cores. (Handing the parsed records one by one to a second thread
/// was measured before: no faster, since the records' strings are then
/// freed across threads; here a block's records stay on the thread that
/// adapts them.)
pub fn collect_recording(
    path: &Path,
    fps: f64,
    labels: LabelConfig,
    recording_index: usize,
) -> Result<Vec<UserData>, EvalError> {
    let name = display_name(path);
    let mut adapter = SessionAdapter::new(labels);
    let mut collector = Collector {
        recording: name.clone(),
        recording_index,
        users: Vec::new(),
    };
    let mut k = 0u64;
    let mut take = |record: Record| {
        k += 1;
        adapter
            .push(&record, &mut collector)
            .map_err(|e| EvalError::Session {
                file: name.clone(),
                record: k,
                t: record.t(),
                message: e.0,
            })
    };
    match detect_format(path) {
        InputFormat::Session => {
            let reader = RecordingReader::open(path)?.parse_ahead(PARSE_AHEAD_LINES);
            reader.try_for_each_pipelined(take)?;
        }
        InputFormat::IdiapTxt => {
            for record in open_records(path, fps)? {
                take(record?)?;
            }
        }
    }
    Ok(collector.users)
}
