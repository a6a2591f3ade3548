//! The session → engine adapter: turns a recording's records, one at a
//! time, into what the engine consumes — per-user frames with the
//! directions of the other targets in that user's HCS, weak labels from the
//! user's [`WeakLabeller`], and (for scoring only) the annotations.
//!
//! It keeps only the current scene (targets, who speaks) and per-user state
//! (the labeller with its bounded history, the latest frame), so memory does
//! not grow with the session's length. A live caller, whose users come and
//! go, releases the labeller of each user who left
//! ([`SessionAdapter::release_user`]); what remains per user ever seen is
//! its index, id and name (a few hundred bytes). It is pure — no threads, no I/O, no clock —
//! so the live service can drive it with the same records it receives.

use gazecal_engine::geometry::{angles, head_rotation, target_direction};
use gazecal_engine::metrics::Annotation;
use gazecal_engine::prior::{LabelConfig, Labelled, SpeakingState, UserFrame, WeakLabeller};
use gazecal_engine::{TargetId, TargetView, Vfoa};
use gazecal_recording::{Record, TargetKind, TruthVfoa};
use nalgebra::Point3;
use std::collections::HashMap;

/// Maps the recordings' string ids to the engine's [`TargetId`]s, in order
/// of first appearance (so the numbering is deterministic).
#[derive(Debug, Clone, Default)]
pub struct Interner {
    ids: HashMap<String, TargetId>,
    names: Vec<String>,
}

impl Interner {
    /// No id yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// The id of `name`, allocating the next one the first time.
    pub fn intern(&mut self, name: &str) -> TargetId {
        if let Some(id) = self.ids.get(name) {
            return *id;
        }
        let id = TargetId(self.names.len() as u32);
        self.names.push(name.to_owned());
        self.ids.insert(name.to_owned(), id);
        id
    }

    /// The id of `name`, if it was ever interned.
    pub fn get(&self, name: &str) -> Option<TargetId> {
        self.ids.get(name).copied()
    }

    /// The name of `id` (empty for an id this interner never issued).
    pub fn name(&self, id: TargetId) -> &str {
        self.names.get(id.0 as usize).map_or("", String::as_str)
    }
}

/// A current visual target.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SceneTarget {
    /// Its id.
    pub id: TargetId,
    /// Person or object.
    pub kind: TargetKind,
    /// Latest position, world frame.
    pub pos: Point3<f64>,
}

/// The scene as the latest records describe it: current targets and the
/// speaking state. A handful of targets, so a small vector beats a map.
#[derive(Debug, Clone, Default)]
pub struct Scene {
    targets: Vec<SceneTarget>,
    speaking: SpeakingState,
}

impl Scene {
    /// An empty scene where nobody speaks.
    pub fn new() -> Self {
        Self::default()
    }

    /// Sets (or adds) the position of a target.
    pub fn set_target(&mut self, id: TargetId, kind: TargetKind, pos: Point3<f64>) {
        match self.targets.iter_mut().find(|t| t.id == id) {
            Some(target) => {
                target.kind = kind;
                target.pos = pos;
            }
            None => self.targets.push(SceneTarget { id, kind, pos }),
        }
    }

    /// Removes a target (no-op if absent).
    pub fn remove_target(&mut self, id: TargetId) {
        self.targets.retain(|t| t.id != id);
    }

    /// The current targets, in order of appearance.
    pub fn targets(&self) -> &[SceneTarget] {
        &self.targets
    }

    /// The latest position of target `id`, if it is current.
    pub fn position(&self, id: TargetId) -> Option<Point3<f64>> {
        self.targets.iter().find(|t| t.id == id).map(|t| t.pos)
    }

    /// Who speaks now.
    pub fn speaking(&self) -> &SpeakingState {
        &self.speaking
    }

    /// Applies a change of speaking status.
    pub fn set_speaking(&mut self, person: TargetId, speaking: bool) {
        self.speaking.set(person, speaking);
    }

    /// Writes into `out` the targets other than `user` as seen from a frame
    /// (their directions in that frame's HCS); targets at the eye itself have
    /// no direction and are left out.
    pub fn views_for(&self, user: TargetId, frame: &UserFrame, out: &mut Vec<TargetView>) {
        out.clear();
        out.extend(self.targets.iter().filter(|t| t.id != user).filter_map(|t| {
            target_direction(&frame.eye, &frame.head_rot, &t.pos)
                .map(|direction| TargetView { id: t.id, direction })
        }));
    }
}

/// Which prior produced a weak label.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum LabelSource {
    /// Eq. 7: the single speaker.
    Conversation,
    /// Eq. 8: the object of a grasp or release.
    Manipulation,
}

/// What the adapter reports, in the order the records imply. A consumer
/// that calibrates online sees a frame before the labels it gives rise to.
pub trait SessionSink {
    /// A user's first frame is coming: `user` is its index (0, 1, … in order
    /// of first appearance), `id` its interned id, `name` its string id.
    fn user_added(&mut self, user: usize, id: TargetId, name: &str) {
        let _ = (user, id, name);
    }

    /// A gaze frame of `user`, with the other current targets as it sees
    /// them. Blink frames are reported too (flagged); they never give labels.
    fn frame(&mut self, user: usize, frame: &UserFrame, targets: &[TargetView]);

    /// A weak label of `user` that just became available: a conversation
    /// label right after its frame, manipulation labels when the event
    /// arrives (after the frames they label).
    fn label(&mut self, user: usize, label: &Labelled, source: LabelSource);

    /// The annotation of `user`'s latest frame (evaluation only).
    fn truth(&mut self, user: usize, annotation: &Annotation) {
        let _ = (user, annotation);
    }
}

/// A record that is valid on its own but not in the session so far.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct SessionError(pub String);

#[derive(Debug, Clone)]
struct UserState {
    id: TargetId,
    /// `None` once released ([`SessionAdapter::release_user`]) until the
    /// user's next frame.
    labeller: Option<WeakLabeller>,
    /// Time of the latest frame, if any.
    last_t: Option<f64>,
}

/// The adapter: feed it every record in file order with [`push`](Self::push).
#[derive(Debug, Clone)]
pub struct SessionAdapter {
    config: LabelConfig,
    interner: Interner,
    scene: Scene,
    users: Vec<UserState>,
    user_index: HashMap<TargetId, usize>,
    views: Vec<TargetView>,
}

impl SessionAdapter {
    /// An adapter whose labellers use `config`.
    pub fn new(config: LabelConfig) -> Self {
        SessionAdapter {
            config,
            interner: Interner::new(),
            scene: Scene::new(),
            users: Vec::new(),
            user_index: HashMap::new(),
            views: Vec::new(),
        }
    }

    /// The id table.
    pub fn interner(&self) -> &Interner {
        &self.interner
    }

    /// The id of `name`, given one if new (e.g. for the labels of a
    /// calibration resumed from a store, which name targets not yet seen).
    pub fn intern(&mut self, name: &str) -> TargetId {
        self.interner.intern(name)
    }

    /// The current scene.
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// Number of users seen so far.
    pub fn user_count(&self) -> usize {
        self.users.len()
    }

    /// The index of user `name`, if it has had a frame.
    pub fn user(&self, name: &str) -> Option<usize> {
        self.interner
            .get(name)
            .and_then(|id| self.user_index.get(&id).copied())
    }

    /// Frees the labeller of user `name` and its frame history (26 KiB
    /// with the default 256 frames) when the user has left: a live service
    /// sees users come and go, and would otherwise keep a history for every
    /// user ever seen. The user keeps its index and id; its next frame
    /// starts a fresh labeller, as if its history had aged out, so only an
    /// event arriving after the release for frames before it labels
    /// nothing. Returns false for a user that never had a frame.
    pub fn release_user(&mut self, name: &str) -> bool {
        match self.user(name) {
            Some(index) => {
                self.users[index].labeller = None;
                true
            }
            None => false,
        }
    }

    fn user_or_add(&mut self, name: &str, sink: &mut impl SessionSink) -> usize {
        let id = self.interner.intern(name);
        if let Some(index) = self.user_index.get(&id) {
            return *index;
        }
        let index = self.users.len();
        self.users.push(UserState {
            id,
            labeller: Some(WeakLabeller::new(id, self.config)),
            last_t: None,
        });
        self.user_index.insert(id, index);
        sink.user_added(index, id, name);
        index
    }

    /// Processes one record, reporting what follows from it to `sink`.
    pub fn push(&mut self, record: &Record, sink: &mut impl SessionSink) -> Result<(), SessionError> {
        match record {
            Record::Target { id, kind, pos, .. } => {
                let id = self.interner.intern(id);
                self.scene.set_target(id, *kind, Point3::from(*pos));
            }
            Record::TargetGone { id, .. } => {
                if let Some(id) = self.interner.get(id) {
                    self.scene.remove_target(id);
                }
            }
            Record::Speech { id, speaking, .. } => {
                let id = self.interner.intern(id);
                self.scene.set_speaking(id, *speaking);
            }
            Record::Gaze {
                t,
                user,
                eye,
                head_rot,
                gaze,
                head,
                blink,
            } => {
                let head_rot = head_rotation(*head_rot)
                    .map_err(|e| SessionError(format!("gaze of {user:?}: head_rot: {e}")))?;
                let index = self.user_or_add(user, sink);
                let frame = UserFrame {
                    t: *t,
                    gaze: angles(gaze[0], gaze[1]),
                    head: angles(head[0], head[1]),
                    eye: Point3::from(*eye),
                    head_rot,
                    blink: *blink,
                };
                let config = self.config;
                let state = &mut self.users[index];
                self.scene.views_for(state.id, &frame, &mut self.views);
                state.last_t = Some(*t);
                sink.frame(index, &frame, &self.views);
                let speakers = self.scene.speaking().speakers();
                let id = state.id;
                let labeller = state
                    .labeller
                    .get_or_insert_with(|| WeakLabeller::new(id, config));
                if let Some(label) = labeller.on_frame(&frame, speakers, &self.views) {
                    sink.label(index, &label, LabelSource::Conversation);
                }
            }
            Record::Action {
                t, user, object, pos, ..
            } => {
                let Some(index) = self.user(user) else {
                    return Ok(()); // no frame of this user yet: nothing to label
                };
                let label = self.interner.intern(object);
                let pos = match pos {
                    Some(p) => Point3::from(*p),
                    None => self.scene.position(label).ok_or_else(|| {
                        SessionError(format!(
                            "action on {object:?}: no position and no such current target"
                        ))
                    })?,
                };
                // A released user has no frames left to label.
                if let Some(labeller) = &self.users[index].labeller {
                    labeller.on_action(*t, &pos, label, |l| {
                        sink.label(index, &l, LabelSource::Manipulation);
                    });
                }
            }
            Record::Truth { t, user, vfoa, gaze } => {
                let index = self.user(user).filter(|i| self.users[*i].last_t == Some(*t));
                let Some(index) = index else {
                    return Err(SessionError(format!(
                        "truth of {user:?} does not follow a gaze frame of that user with the same t"
                    )));
                };
                let vfoa = match vfoa {
                    TruthVfoa::Target(name) => match self.interner.get(name) {
                        Some(id) => Some(Vfoa::Target(id)),
                        None => return Err(SessionError(format!("truth names unknown target {name:?}"))),
                    },
                    TruthVfoa::Aversion => Some(Vfoa::Aversion),
                    TruthVfoa::Unannotated => None,
                };
                let annotation = Annotation {
                    vfoa,
                    gaze: gaze.map(|g| angles(g[0], g[1])),
                };
                sink.truth(index, &annotation);
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use gazecal_recording::ActionKind;

    /// Counts labels by prior.
    #[derive(Default)]
    struct Labels {
        conversation: usize,
        manipulation: usize,
    }

    impl SessionSink for Labels {
        fn frame(&mut self, _user: usize, _frame: &UserFrame, _targets: &[TargetView]) {}

        fn label(&mut self, _user: usize, _label: &Labelled, source: LabelSource) {
            match source {
                LabelSource::Conversation => self.conversation += 1,
                LabelSource::Manipulation => self.manipulation += 1,
            }
        }
    }

    fn gaze(t: f64) -> Record {
        Record::Gaze {
            t,
            user: "u".into(),
            eye: [0.0, 1.2, 0.0],
            head_rot: [1.0, 0.0, 0.0, 0.0],
            gaze: [0.05, -0.1],
            head: [0.0, 0.0],
            blink: false,
        }
    }

    /// One second of frames of user "u" next to a cup, optionally released,
    /// then a grasp of the cup at 1.5 s, whose window [0.5, 0.9] s holds 13
    /// of those frames.
    fn grasp_after(release: bool) -> (SessionAdapter, Labels) {
        let mut adapter = SessionAdapter::new(LabelConfig::default());
        let mut sink = Labels::default();
        let cup = Record::Target {
            t: 0.0,
            id: "cup".into(),
            kind: TargetKind::Object,
            pos: [0.2, 1.0, 1.0],
        };
        adapter.push(&cup, &mut sink).unwrap();
        for k in 0..30 {
            adapter.push(&gaze(f64::from(k) / 30.0), &mut sink).unwrap();
        }
        if release {
            assert!(adapter.release_user("u"));
        }
        let grasp = Record::Action {
            t: 1.5,
            user: "u".into(),
            object: "cup".into(),
            action: ActionKind::Grasp,
            pos: None,
        };
        adapter.push(&grasp, &mut sink).unwrap();
        (adapter, sink)
    }

    #[test]
    fn a_released_user_keeps_no_frames_and_labels_again_from_its_next_frame() {
        let (_, kept) = grasp_after(false);
        assert_eq!(
            kept.manipulation, 13,
            "without a release the window's frames are labelled"
        );
        let (mut adapter, mut released) = grasp_after(true);
        assert_eq!(released.manipulation, 0, "the released history is gone");
        assert!(!adapter.release_user("nobody"));

        // The user comes back: same index, a fresh labeller.
        let person = Record::Target {
            t: 2.0,
            id: "p".into(),
            kind: TargetKind::Person,
            pos: [-0.3, 1.3, 1.5],
        };
        adapter.push(&person, &mut released).unwrap();
        let speech = Record::Speech {
            t: 2.0,
            id: "p".into(),
            speaking: true,
        };
        adapter.push(&speech, &mut released).unwrap();
        for k in 0..10 {
            adapter
                .push(&gaze(2.0 + f64::from(k) / 30.0), &mut released)
                .unwrap();
        }
        assert_eq!(adapter.user("u"), Some(0));
        assert_eq!(adapter.user_count(), 1);
        assert_eq!(
            released.conversation, 10,
            "every frame while p speaks is labelled"
        );
    }
}
