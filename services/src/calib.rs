//! The calibration thread's state: streams aligned by time, the session
//! adapter shared with `gazecal eval`, one online calibrator per user, and
//! parameter updates for the IPC thread.
//!
//! Everything here is deterministic given the aligned input: the same
//! recording gives the same labels, refits and parameters as
//! `gazecal eval --mode online`, which is what ordered serving publishes.
//! Wall time enters only through the `now` arguments (stream alignment).

use crate::align::{Aligner, Stream, Timed};
use crate::config::{ServiceConfig, Serving};
use crate::convert::{action_record, gaze_record, speech_record, target_record};
use crate::messages::{Inbound, Outbound};
use crate::persist::{rng_from, rng_state, unix_ms_now, Persistence};
use crate::registry::SlotRef;
use crate::store::{StoredModelChoice, StoredRefit, StoredSettings, StoredUser};
use gazecal_engine::geometry::Angles;
use gazecal_engine::prior::{Labelled, UserFrame};
use gazecal_engine::vfoa::estimate_vfoa;
use gazecal_engine::{
    angles, seeded_rng, EngineRng, ModelChoice, ModelKind, OnlineCalibrator, OnlineConfig, RefitPolicy,
    ResumeError, TargetId, TargetView, Vfoa,
};
use gazecal_eval::protocol::{task_seed, Method, Row};
use gazecal_eval::session::{LabelSource, SessionAdapter, SessionSink};
use gazecal_ipc_types::{
    ActionEvent, ControlOp, ControlRequest, CorrectedGaze, GazeFrame, Id, ModelCode, ModelParams, Payload,
    SpeechEvent, Status, StreamCode, TargetUpdate, VfoaKind, CORRECTED_FLAG_BLINK, CORRECTED_FLAG_CALIBRATED,
};
use std::collections::HashMap;

/// An input record waiting for alignment.
#[derive(Debug, Clone, Copy)]
#[allow(clippy::large_enum_variant)]
pub enum Item {
    /// A frame with its slot and receive time.
    Frame(GazeFrame, SlotRef, u64),
    /// A target update.
    Target(TargetUpdate),
    /// A speech change.
    Speech(SpeechEvent),
    /// A grasp or release.
    Action(ActionEvent),
}

impl Timed for Item {
    fn t(&self) -> f64 {
        match self {
            Item::Frame(f, ..) => f.t,
            Item::Target(u) => u.t,
            Item::Speech(s) => s.t,
            Item::Action(a) => a.t,
        }
    }
}

/// Counters of what the calibration thread refused or lost.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct CalibStats {
    /// Records dropped because a stream's queue was full.
    pub queue_full: u64,
    /// Records refused because their stream went back in time.
    pub out_of_order: u64,
    /// Users who joined on a frame, their `Joined` message having been
    /// dropped by a full queue (or naming another slot).
    pub joined_by_frame: u64,
    /// Users who left when another joined in their slot, their `Left`
    /// message having been dropped by a full queue.
    pub left_by_join: u64,
    /// Records inconsistent with the session (e.g. an action on an unknown
    /// object).
    pub session_errors: u64,
    /// Successful refits.
    pub refits: u64,
    /// Refits that failed (not enough data, degenerate); the previous
    /// parameters stayed in use.
    pub failed_refits: u64,
    /// Users resumed from the store.
    pub resumed: u64,
    /// Stored states that could not be read or resumed (the user started
    /// cold; the error was logged).
    pub resume_errors: u64,
    /// Users written to the store on leaving (and freed from memory).
    pub parked: u64,
    /// Leaving users kept in memory because the store's writer was backed
    /// up (e.g. many users expiring at once); parked at a later flush.
    pub parks_deferred: u64,
    /// Labels dropped because their user's calibration was not in memory.
    pub labels_unplaced: u64,
    /// Speakers learned from a repeat (`SpeechEvent::STILL_SPEAKING`): the
    /// turn had begun before this service heard its start (e.g. it was
    /// restarted).
    pub speakers_learned: u64,
    /// Control requests for a served user whose first frame had not passed
    /// alignment yet, done once it had, or when the user left before (see
    /// [`MAX_DEFERRED`]).
    pub controls_deferred: u64,
    /// Deferred control requests dropped: more than [`MAX_DEFERRED`] waited,
    /// or their user left before their first frame and the request could
    /// not be done on what the service keeps of them (e.g. a reset of a
    /// user who is not stored).
    pub controls_dropped: u64,
}

/// Control requests (for users the calibration does not know yet) kept
/// until their user's first frame passes alignment: a few per user joining
/// at once, bounded against a client repeating requests for a silent user.
pub const MAX_DEFERRED: usize = 256;

/// Users deleted while not in the session whose last generation is kept
/// for their return (see `Calibration::deleted`); beyond it, one is
/// forgotten, an arbitrary one (their generations would start again from 1).
pub const MAX_DELETED_KEPT: usize = 65_536;

/// One user's calibration.
#[derive(Debug)]
struct UserCalibration {
    calibrator: OnlineCalibrator<EngineRng>,
    generation: u64,
    /// Session time of the fit in use (`ModelParams::t_fit`) if made since
    /// the user joined; 0 for the model they joined with (from the store or
    /// an earlier visit, fitted on another clock) until their next fit.
    fitted_at: f64,
    /// What the control API set for this user, over the configuration;
    /// stored with them, so that it outlasts a leave and a restart.
    settings: StoredSettings,
    /// Changed since last written to the store.
    dirty: bool,
    /// Deleted in this run (the cold state that replaced the deleted one):
    /// not written to the store while it holds nothing (see [`is_empty`]).
    ///
    /// [`is_empty`]: UserCalibration::is_empty
    forgotten: bool,
}

impl UserCalibration {
    /// No sample, no fit and no setting: nothing a store row would keep
    /// but the id and generation.
    fn is_empty(&self) -> bool {
        self.calibrator.set().is_empty()
            && self.calibrator.current().is_none()
            && self.settings == NO_SETTINGS
    }
}

/// The calibration thread's state (see the module doc).
#[derive(Debug)]
pub struct Calibration {
    config: ServiceConfig,
    aligner: Aligner<Item>,
    adapter: SessionAdapter,
    /// Indexed like the adapter's users (order of first aligned frame);
    /// `None` while parked in the store (the user left). Boxed, so that a
    /// parked user costs a pointer here, not a calibrator (1.3 KiB).
    users: Vec<Option<Box<UserCalibration>>>,
    /// Calibrations resumed from the store for users the adapter has not
    /// seen yet (taken when it adds them).
    staged: HashMap<String, Box<UserCalibration>>,
    persist: Option<Persistence>,
    /// Their names, same index.
    names: Vec<String>,
    /// Slot of each user name currently served.
    slots: HashMap<String, SlotRef>,
    /// Users who left while the store's writer was backed up: still in
    /// memory, parked again at the next flush unless they came back.
    unparked: Vec<String>,
    /// Control requests for served users the session adapter has not seen
    /// yet (their frames still in alignment), in arrival order.
    deferred: Vec<ControlRequest>,
    /// Users whose calibration is neither in memory nor stored but who
    /// were published parameters in this run — deleted when the session
    /// adapter did not know them, or left with nothing to store after a
    /// delete — with the last generation published: a cold calibration of
    /// theirs starts from it, so that their generations go on rising for
    /// consumers that keep the highest (at most [`MAX_DELETED_KEPT`]).
    deleted: HashMap<String, u64>,
    stats: CalibStats,
    threshold: f64,
}

impl Calibration {
    /// Fresh state for `config`, keeping nothing across restarts.
    pub fn new(config: ServiceConfig) -> Self {
        Self::with_store(config, None)
    }

    /// Fresh state for `config` that resumes users from, and keeps them
    /// in, `persist`.
    pub fn with_store(config: ServiceConfig, persist: Option<Persistence>) -> Self {
        Calibration {
            aligner: Aligner::new(config.align_capacity, config.align_max_lag_s),
            adapter: SessionAdapter::new(config.labels),
            users: Vec::new(),
            staged: HashMap::new(),
            persist,
            names: Vec::new(),
            slots: HashMap::new(),
            unparked: Vec::new(),
            deferred: Vec::new(),
            deleted: HashMap::new(),
            stats: CalibStats::default(),
            threshold: config.vfoa_threshold_deg.to_radians(),
            config,
        }
    }

    /// Counters so far.
    pub fn stats(&self) -> CalibStats {
        self.stats
    }

    /// The store's `(commits, failures)` so far, if this calibration keeps
    /// users in one.
    pub fn store_counts(&self) -> Option<(u64, u64)> {
        use std::sync::atomic::Ordering::Relaxed;
        let stats = self.persist.as_ref()?.stats();
        Some((stats.commits.load(Relaxed), stats.failures.load(Relaxed)))
    }

    /// Records waiting for alignment.
    pub fn pending(&self) -> usize {
        self.aligner.pending()
    }

    /// Handles one message from the IPC thread received at wall time `now`
    /// (seconds on any monotonic clock), then releases what alignment
    /// allows; `out` receives parameter updates and ordered corrections.
    pub fn handle(&mut self, message: Inbound, now: f64, out: &mut impl FnMut(Outbound)) {
        let queued = match message {
            Inbound::Frame {
                frame,
                slot,
                receive_ns,
            } => {
                // The frame's slot is the IPC thread's word: if its `Joined`
                // was dropped (the queue was full) or came for another slot,
                // the user joins here, or they would never be given their
                // parameters.
                if let Ok(name) = frame.user.as_str() {
                    if self.slots.get(name) != Some(&slot) {
                        self.stats.joined_by_frame += 1;
                        self.joined(name, slot, out);
                    }
                }
                self.aligner
                    .push(Stream::Gaze, Item::Frame(frame, slot, receive_ns), now)
            }
            Inbound::Target(u) => self.aligner.push(Stream::Targets, Item::Target(u), now),
            Inbound::Speech(s) if s.speaking == SpeechEvent::STILL_SPEAKING => {
                self.still_speaking(&s);
                Ok(())
            }
            Inbound::Speech(s) => self.aligner.push(Stream::Speech, Item::Speech(s), now),
            Inbound::Action(a) => self.aligner.push(Stream::Actions, Item::Action(a), now),
            Inbound::Watermark(mark) => {
                if let Ok(code) = mark.stream() {
                    let stream = match code {
                        StreamCode::Gaze => Stream::Gaze,
                        StreamCode::Targets => Stream::Targets,
                        StreamCode::Speech => Stream::Speech,
                        StreamCode::Actions => Stream::Actions,
                    };
                    self.aligner.advance(stream, mark.t, now);
                }
                Ok(())
            }
            Inbound::Joined { slot, user } => {
                if let Ok(name) = user.as_str() {
                    self.joined(name, slot, out);
                }
                Ok(())
            }
            Inbound::Left { user, .. } => {
                if let Ok(name) = user.as_str() {
                    self.left(name, out);
                }
                Ok(())
            }
            Inbound::Control(request) => {
                self.control(&request, out);
                Ok(())
            }
            Inbound::ControlAway(request) => {
                let status = self.control_away(&request, out);
                out(Outbound::Answered { request, status });
                Ok(())
            }
        };
        if let Err(e) = queued {
            match e {
                crate::align::AlignError::QueueFull { .. } => self.stats.queue_full += 1,
                crate::align::AlignError::OutOfOrder { .. } => self.stats.out_of_order += 1,
            }
            tracing::debug!("{e}");
        }
        self.pump(now, out);
    }

    /// A user given `slot` by the IPC thread. A returning user keeps their
    /// calibration (from memory or the store): it is published before their
    /// frames align. Another user still holding the slot has left (the IPC
    /// thread gives a slot out again only then): their `Left` was dropped.
    fn joined(&mut self, name: &str, slot: SlotRef, out: &mut impl FnMut(Outbound)) {
        let holder = self
            .slots
            .iter()
            .find(|(n, s)| s.index == slot.index && n.as_str() != name);
        if let Some(holder) = holder.map(|(n, _)| n.clone()) {
            self.stats.left_by_join += 1;
            self.left(&holder, out);
        }
        self.slots.insert(name.to_owned(), slot);
        self.revive(name);
        if let Some(cal) = self.calibration_of_mut(name) {
            // The model a user joins with was fitted before this visit (on
            // an earlier visit's or another session's clock).
            cal.fitted_at = 0.0;
            publish_params(cal, name, slot, out);
        }
    }

    /// A user who left: their calibration is parked in the store and their
    /// frame history, of no use any more, released. Requests of theirs that
    /// waited for their first frame to pass alignment (answered `Ok`) are
    /// done now, on what the service keeps of them, as for a user not served.
    fn left(&mut self, name: &str, out: &mut impl FnMut(Outbound)) {
        self.slots.remove(name);
        let (waiting, others): (Vec<_>, Vec<_>) = std::mem::take(&mut self.deferred)
            .into_iter()
            .partition(|r| r.user.as_str() == Ok(name));
        self.deferred = others;
        // Read from the store for frames that never aligned: the store has
        // the same (nothing changes a staged calibration).
        self.staged.remove(name);
        self.park(name);
        self.adapter.release_user(name);
        for request in &waiting {
            self.done_after_leaving(name, request, out);
        }
    }

    /// A request for `name` that waited for their first frame, done after
    /// they left without one: a setting or a delete as for any user not
    /// served, a reset on their stored calibration.
    fn done_after_leaving(&mut self, name: &str, request: &ControlRequest, out: &mut impl FnMut(Outbound)) {
        let status = match request.op() {
            Ok(ControlOp::DeleteUser) => {
                self.delete_user(name, out);
                Status::Ok
            }
            Ok(ControlOp::ResetUser) => self.reset_stored(name, out),
            Ok(op) if op.is_setting() => self.control_away(request, out),
            _ => Status::InvalidRequest,
        };
        if status != Status::Ok {
            self.stats.controls_dropped += 1;
            tracing::warn!(
                user = name,
                op = request.op,
                ?status,
                "a request that waited for the user's first frame could not be done after they left"
            );
        }
    }

    /// `name`'s stored row, read to `purpose`: `UnknownUser` if there is no
    /// store or no row, `Internal` (logged) if it cannot be read.
    fn stored_row(&mut self, name: &str, purpose: &str) -> Result<std::sync::Arc<StoredUser>, Status> {
        let persist = self.persist.as_mut().ok_or(Status::UnknownUser)?;
        match persist.load(name) {
            Ok(Some(row)) => Ok(row),
            Ok(None) => Err(Status::UnknownUser),
            Err(e) => {
                tracing::error!(
                    user = name,
                    "cannot read the stored calibration to {purpose}: {e}"
                );
                Err(Status::Internal)
            }
        }
    }

    /// Resets the calibration `name` has in the store (settings kept), one
    /// generation on, and withdraws its model from consumers that correct
    /// gaze themselves; `UnknownUser` if not stored.
    fn reset_stored(&mut self, name: &str, out: &mut impl FnMut(Outbound)) -> Status {
        let row = match self.stored_row(name, "reset it") {
            Ok(row) => row,
            Err(status) => return status,
        };
        let mut cal = match self.decode(&row) {
            Ok(cal) => cal,
            Err(e) => {
                tracing::error!(user = name, "the stored calibration to reset is unusable: {e}");
                return Status::Internal;
            }
        };
        cal.calibrator.reset();
        cal.generation += 1;
        cal.fitted_at = 0.0;
        let interner = self.adapter.interner();
        let Some(persist) = &mut self.persist else {
            return Status::UnknownUser;
        };
        if !persist.park(stored(name, &cal, |id| interner.name(id))) {
            return Status::Busy;
        }
        if let Ok(id) = Id::new(name) {
            out(Outbound::Withdrawn(ModelParams {
                generation: cal.generation,
                ..ModelParams::identity(id)
            }));
        }
        Status::Ok
    }

    /// Releases what alignment allows at wall time `now` without new input
    /// (a silent stream stops holding the others back after the lag).
    pub fn tick(&mut self, now: f64, out: &mut impl FnMut(Outbound)) {
        self.pump(now, out);
    }

    /// Releases every queued record regardless of lag (end of input).
    pub fn flush(&mut self, out: &mut impl FnMut(Outbound)) {
        self.pump(f64::INFINITY, out);
    }

    fn pump(&mut self, now: f64, out: &mut impl FnMut(Outbound)) {
        while let Some((_, item)) = self.aligner.pop(now) {
            self.process(item, out);
        }
        if self.persist.as_ref().is_some_and(|p| p.due(now)) {
            self.save_changed(false);
            self.retry_parks();
            if let Some(p) = &mut self.persist {
                p.flushed(now);
            }
        }
    }

    /// Writes every user in memory to the store and waits until it is
    /// written (a clean stop).
    pub fn close_store(&mut self) {
        self.save_changed(true);
        if let Some(p) = &mut self.persist {
            p.close();
        }
    }

    /// Sends the changed users (`all`: every user in memory) to the store;
    /// not, even then, a user deleted in this run (kept cold in memory) who
    /// has nothing to keep since: they would be stored again.
    fn save_changed(&mut self, all: bool) {
        let Some(persist) = &mut self.persist else { return };
        let interner = self.adapter.interner();
        let mut batch = Vec::new();
        let mut indices = Vec::new();
        for (index, cal) in self.users.iter().enumerate() {
            let Some(cal) = cal else { continue };
            if cal.dirty || (all && !(cal.forgotten && cal.is_empty())) {
                let name = self.names.get(index).map_or("", String::as_str);
                batch.push(std::sync::Arc::new(stored(name, cal, |id| interner.name(id))));
                indices.push(index);
            }
        }
        if batch.is_empty() {
            return;
        }
        if persist.save(batch) {
            for index in indices {
                if let Some(Some(cal)) = self.users.get_mut(index) {
                    cal.dirty = false;
                }
            }
        }
    }

    /// The settings the control API gave `name`, if their calibration is in
    /// memory (served, or away and kept there): what their fits follow
    /// over the configuration.
    pub fn settings_in_memory(&self, name: &str) -> Option<StoredSettings> {
        let index = self.adapter.user(name)?;
        self.users.get(index)?.as_ref().map(|cal| cal.settings)
    }

    /// The parameter generation of `name`'s calibration in memory, if any:
    /// what their next published parameters go on from.
    pub fn generation_in_memory(&self, name: &str) -> Option<u64> {
        let index = self.adapter.user(name)?;
        self.users.get(index)?.as_ref().map(|cal| cal.generation)
    }

    /// The calibration of `name` in memory, if any.
    fn calibration_of_mut(&mut self, name: &str) -> Option<&mut UserCalibration> {
        match self.adapter.user(name) {
            Some(index) => self.users.get_mut(index)?.as_deref_mut(),
            None => self.staged.get_mut(name).map(Box::as_mut),
        }
    }

    /// A repeat of who speaks: applied at once, outside alignment, and only
    /// if this service does not know (so an uninterrupted run labels
    /// exactly as without repeats) — unless the start of that turn still
    /// waits in alignment, where it will be applied in order.
    fn still_speaking(&mut self, event: &SpeechEvent) {
        let Ok(name) = event.id.as_str() else { return };
        let start_pending = self.aligner.any_pending(
            Stream::Speech,
            |item| matches!(item, Item::Speech(s) if s.id == event.id),
        );
        if !start_pending && self.adapter.ensure_speaking(name) {
            self.stats.speakers_learned += 1;
            tracing::info!(speaker = name, t = event.t, "learned who speaks from a repeat");
        }
    }

    /// Brings `name`'s calibration back into memory from the store when it
    /// is not there: parked after leaving, or stored by an earlier run.
    fn revive(&mut self, name: &str) {
        let index = self.adapter.user(name);
        let in_memory = match index {
            Some(i) => self.users.get(i).is_some_and(Option::is_some),
            None => self.staged.contains_key(name),
        };
        if in_memory {
            return;
        }
        let resumed = self.resume(name);
        match index {
            Some(i) => {
                let cal = resumed.unwrap_or_else(|| {
                    let mut cold = cold_calibration(&self.config, i);
                    // On from what was published for them (see `deleted`),
                    // and still not to be stored while they bring nothing.
                    if let Some(&generation) = self.deleted.get(name) {
                        cold.generation = generation;
                        cold.forgotten = true;
                    }
                    Box::new(cold)
                });
                if let Some(slot) = self.users.get_mut(i) {
                    *slot = Some(cal);
                }
            }
            None => {
                if let Some(cal) = resumed {
                    self.staged.insert(name.to_owned(), cal);
                }
            }
        }
    }

    /// `name`'s calibration from the store, if stored and readable.
    fn resume(&mut self, name: &str) -> Option<Box<UserCalibration>> {
        let persist = self.persist.as_mut()?;
        let stored = match persist.load(name) {
            Ok(stored) => stored?,
            Err(e) => {
                self.stats.resume_errors += 1;
                tracing::error!(
                    user = name,
                    "cannot read the stored calibration, starting cold: {e}"
                );
                return None;
            }
        };
        match self.decode(&stored) {
            Ok(cal) => {
                self.stats.resumed += 1;
                tracing::info!(
                    user = name,
                    samples = cal.calibrator.set().len(),
                    model = ?cal.calibrator.current().map(|f| f.model),
                    "resumed the stored calibration"
                );
                Some(cal)
            }
            Err(e) => {
                self.stats.resume_errors += 1;
                tracing::error!(
                    user = name,
                    "the stored calibration is unusable, starting cold: {e}"
                );
                None
            }
        }
    }

    /// A stored calibration as one in memory (its labels' targets interned
    /// in the session adapter).
    fn decode(&mut self, stored: &StoredUser) -> Result<Box<UserCalibration>, ResumeError> {
        let state = stored.to_state(|label| self.adapter.intern(label));
        let settings = stored.settings.unwrap_or(NO_SETTINGS);
        let calibrator = OnlineCalibrator::resume(
            with_settings(self.config.online, &settings),
            rng_from(&stored.rng),
            &state,
        )?;
        Ok(Box::new(UserCalibration {
            calibrator,
            generation: stored.generation,
            fitted_at: 0.0,
            settings,
            dirty: false,
            forgotten: false,
        }))
    }

    /// Writes a leaving user to the store and frees their calibration.
    fn park(&mut self, name: &str) {
        let Some(index) = self.adapter.user(name) else {
            return;
        };
        let Some(persist) = &mut self.persist else { return };
        let Some(Some(cal)) = self.users.get(index) else {
            return;
        };
        let forgotten = cal.forgotten && !cal.dirty && cal.is_empty();
        // Deleted in this run, nothing to keep since, and no row of theirs
        // in the store or being parked there (`Persistence::load`; else that
        // older state would be resumed: written anew below; a periodic save
        // still on its way writes this same empty state): freed without a
        // row, so that their id does not come back; their next generations
        // go on from this one.
        if forgotten && matches!(persist.load(name), Ok(None)) {
            if cal.generation > 0 {
                let generation = cal.generation;
                self.remember_generation(name, generation);
            }
            self.users[index] = None;
            return;
        }
        let interner = self.adapter.interner();
        if persist.park(stored(name, cal, |id| interner.name(id))) {
            self.users[index] = None;
            self.stats.parked += 1;
        } else if !self.unparked.iter().any(|n| n == name) {
            self.stats.parks_deferred += 1;
            self.unparked.push(name.to_owned());
        }
    }

    /// Parks the users whose parking was deferred and who have not come back.
    fn retry_parks(&mut self) {
        for name in std::mem::take(&mut self.unparked) {
            if !self.slots.contains_key(&name) {
                self.park(&name);
            }
        }
    }

    fn process(&mut self, item: Item, out: &mut impl FnMut(Outbound)) {
        let record = match &item {
            Item::Frame(f, ..) => gaze_record(f),
            Item::Target(u) => target_record(u),
            Item::Speech(s) => speech_record(s),
            Item::Action(a) => action_record(a),
        };
        let Ok(record) = record else {
            self.stats.session_errors += 1;
            return;
        };
        let current = match item {
            Item::Frame(frame, slot, receive_ns) => Some((frame, slot, receive_ns)),
            _ => None,
        };
        let user = current.map(|(frame, ..)| frame.user);
        if let Some(name) = user.as_ref().and_then(|id| id.as_str().ok()) {
            self.revive(name);
        }
        let mut sink = Sink {
            config: &self.config,
            users: &mut self.users,
            staged: &mut self.staged,
            deleted: &self.deleted,
            names: &mut self.names,
            current,
            threshold: self.threshold,
            refitted: None,
            corrected: None,
            stats: &mut self.stats,
        };
        if let Err(e) = self.adapter.push(&record, &mut sink) {
            self.stats.session_errors += 1;
            tracing::debug!("session: {e}");
            return;
        }
        let (refitted, corrected) = (sink.refitted, sink.corrected);
        if let Some(mut c) = corrected {
            if let Some(vfoa) = c.1 {
                c.0.vfoa_target = Id::new(self.adapter.interner().name(vfoa)).unwrap_or(Id::EMPTY);
            }
            out(Outbound::Corrected(c.0));
        }
        if let Some(user) = refitted {
            if let Some(name) = self.names.get(user) {
                if let (Some(slot), Some(Some(cal))) = (self.slots.get(name), self.users.get(user)) {
                    publish_params(cal, name, *slot, out);
                }
            }
        }
        // This record may have made a user known: their requests are due.
        self.undefer(out);
    }

    fn control(&mut self, request: &ControlRequest, out: &mut impl FnMut(Outbound)) {
        let Ok(op) = request.op() else { return };
        let named = request.user.as_str().ok().filter(|name| !name.is_empty());
        if named.is_some() && self.deferred.iter().any(|r| r.user == request.user) {
            // After the user's deferred requests, in order (a delete too).
            self.defer(request);
            return;
        }
        if let (ControlOp::DeleteUser, Some(name)) = (op, named) {
            self.delete_user(name, out);
            return;
        }
        let targets: Vec<usize> = match named {
            // Every user in memory (parked ones keep their own settings,
            // stored with them). A served user none of whose frames has
            // passed alignment yet (possibly still in the store) gets a copy
            // of the request, done after their own waiting requests.
            None => {
                let waiting: Vec<Id> = self
                    .slots
                    .keys()
                    .filter(|name| self.adapter.user(name).is_none())
                    .filter_map(|name| Id::new(name).ok())
                    .collect();
                for user in waiting {
                    self.defer(&ControlRequest { user, ..*request });
                }
                (0..self.users.len()).collect()
            }
            Some(name) => {
                self.revive(name);
                let Some(index) = self.adapter.user(name) else {
                    // Served, but none of their frames has passed alignment:
                    // done when the first has (`process`), as answered.
                    self.defer(request);
                    return;
                };
                vec![index]
            }
        };
        for index in targets {
            let Some(Some(cal)) = self.users.get_mut(index) else {
                continue;
            };
            match op {
                ControlOp::ResetUser => {
                    cal.dirty = true;
                    cal.calibrator.reset();
                    cal.generation += 1;
                    cal.fitted_at = 0.0;
                    let name = self.names.get(index).map_or("", String::as_str);
                    if let Some(slot) = self.slots.get(name) {
                        publish_params(cal, name, *slot, out);
                    }
                }
                ControlOp::ForceModel | ControlOp::SetRefitPolicy | ControlOp::ClearSettings => {
                    let before = cal.settings;
                    change_settings(&mut cal.settings, request, op);
                    apply_settings(cal, self.config.online);
                    // Unchanged (e.g. a clear for every user reaching one
                    // with nothing set): nothing to write.
                    cal.dirty |= cal.settings != before;
                }
                _ => {}
            }
        }
    }

    /// A settings request for a user the IPC thread does not serve
    /// ([`Inbound::ControlAway`]): done on their calibration in memory if
    /// they have one, else on their stored one, which is read, changed and
    /// written back like a leaving user's (so that a return at once reads
    /// the change); returns what became of it.
    fn control_away(&mut self, request: &ControlRequest, out: &mut impl FnMut(Outbound)) -> Status {
        let Ok(op) = request.op() else {
            return Status::InvalidRequest;
        };
        let Some(name) = request.user.as_str().ok().filter(|name| !name.is_empty()) else {
            return Status::InvalidRequest;
        };
        if self.slots.contains_key(name) || self.deferred.iter().any(|r| r.user == request.user) {
            // Served after all (their `Left` was dropped), or requests of
            // theirs wait for their first frame: done as theirs, in order.
            self.control(request, out);
            return Status::Ok;
        }
        if self.adapter.user(name).is_none() {
            // Read from the store for a join whose frames never aligned
            // (the user left first): the store has the same, and is where
            // the change must go (a staged calibration is never saved).
            self.staged.remove(name);
        }
        let online = self.config.online;
        if let Some(cal) = self.calibration_of_mut(name) {
            let before = cal.settings;
            change_settings(&mut cal.settings, request, op);
            apply_settings(cal, online);
            cal.dirty |= cal.settings != before;
            return Status::Ok;
        }
        let stored = match self.stored_row(name, "change its settings") {
            Ok(stored) => stored,
            Err(status) => return status,
        };
        let changed = StoredUser {
            settings: stored_settings_after(stored.settings, request),
            updated_unix_ms: unix_ms_now(),
            ..StoredUser::clone(&stored)
        };
        // A row was read: there is a store.
        if self.persist.as_mut().is_some_and(|persist| persist.park(changed)) {
            tracing::info!(user = name, op = ?op, "settings changed in the store");
            Status::Ok
        } else {
            Status::Busy
        }
    }

    /// Keeps `request` until its user is known to the session adapter.
    fn defer(&mut self, request: &ControlRequest) {
        if self.deferred.len() >= MAX_DEFERRED {
            self.stats.controls_dropped += 1;
            tracing::warn!(user = %request.user, "too many control requests wait for their users' first frames; dropped");
            return;
        }
        self.stats.controls_deferred += 1;
        self.deferred.push(*request);
    }

    /// Does the deferred requests whose users the session adapter now knows.
    fn undefer(&mut self, out: &mut impl FnMut(Outbound)) {
        if self.deferred.is_empty() {
            return;
        }
        let adapter = &self.adapter;
        let (ready, waiting): (Vec<_>, Vec<_>) = std::mem::take(&mut self.deferred)
            .into_iter()
            .partition(|r| r.user.as_str().is_ok_and(|name| adapter.user(name).is_some()));
        self.deferred = waiting;
        for request in &ready {
            self.control(request, out);
        }
    }

    /// Forgets a user everywhere: memory, staging and the store. If they
    /// are served, they continue uncalibrated and learn afresh. Their
    /// parameter generations go on rising from the last published, so a
    /// consumer that keeps each user's highest generation takes the
    /// identity now and their new fits later; one not served is sent the
    /// identity as [`Outbound::Withdrawn`].
    fn delete_user(&mut self, name: &str, out: &mut impl FnMut(Outbound)) {
        let last = self.last_generation(name);
        self.staged.remove(name);
        // Parked later, they would be stored again (cold).
        self.unparked.retain(|n| n != name);
        if let Some(persist) = &mut self.persist {
            persist.delete(name);
        }
        let generation = last + 1;
        let served = self.slots.get(name).copied();
        if let Ok(id) = Id::new(name) {
            let identity = ModelParams {
                generation,
                ..ModelParams::identity(id)
            };
            match served {
                // Their slot serves them uncalibrated from their next frame.
                Some(slot) => out(Outbound::Params {
                    slot,
                    params: identity,
                }),
                None if last > 0 => out(Outbound::Withdrawn(identity)),
                None => {}
            }
        }
        tracing::info!(user = name, generation, "deleted");
        let Some(index) = self.adapter.user(name) else {
            // Something was published at `generation`: their first fit
            // must be above it.
            if last > 0 || served.is_some() {
                self.remember_generation(name, generation);
            }
            return;
        };
        let mut fresh = cold_calibration(&self.config, index);
        fresh.generation = generation;
        // Not dirty: nothing is stored until they give new samples, are
        // given a setting or are reset.
        fresh.dirty = false;
        fresh.forgotten = true;
        if let Some(entry) = self.users.get_mut(index) {
            *entry = Some(Box::new(fresh));
        }
    }

    /// Keeps `generation` as the last published for `name`, whose
    /// calibration is neither in memory nor stored (see `deleted`).
    fn remember_generation(&mut self, name: &str, generation: u64) {
        if self.deleted.len() >= MAX_DELETED_KEPT && !self.deleted.contains_key(name) {
            if let Some(forgotten) = self.deleted.keys().next().cloned() {
                self.deleted.remove(&forgotten);
            }
        }
        self.deleted.insert(name.to_owned(), generation);
    }

    /// The highest parameter generation `name` was published with, as far
    /// as this service knows: in memory, staged, stored (a parked user, or
    /// one stored by an earlier run) or at an earlier delete; 0 if none.
    fn last_generation(&mut self, name: &str) -> u64 {
        let in_memory = self.calibration_of_mut(name).map(|cal| cal.generation);
        let stored = match (in_memory, self.persist.as_mut()) {
            (None, Some(persist)) => match persist.load(name) {
                Ok(stored) => stored.map(|s| s.generation),
                Err(e) => {
                    tracing::warn!(
                        user = name,
                        "cannot read the stored generation before a delete: {e}"
                    );
                    None
                }
            },
            _ => None,
        };
        [in_memory, stored, self.deleted.get(name).copied()]
            .into_iter()
            .flatten()
            .max()
            .unwrap_or(0)
    }
}

/// What a settings request (`ForceModel`, `SetRefitPolicy`,
/// `ClearSettings`) changes in a user's settings; the one rule for users in
/// memory and in the store alike.
fn change_settings(settings: &mut StoredSettings, request: &ControlRequest, op: ControlOp) {
    match op {
        ControlOp::ForceModel => {
            let kind = ModelCode::from_code(request.model).and_then(model_kind);
            settings.model = Some(kind.map_or(StoredModelChoice::Auto, StoredModelChoice::Fixed));
        }
        ControlOp::SetRefitPolicy => {
            settings.refit = Some(StoredRefit {
                every_samples: (request.refit_every_samples > 0).then_some(request.refit_every_samples),
                every_seconds: (request.refit_every_seconds > 0.0).then_some(request.refit_every_seconds),
            });
        }
        ControlOp::ClearSettings => *settings = NO_SETTINGS,
        _ => {}
    }
}

/// A stored user's settings after a settings request (`None`: nothing set,
/// the configuration decides): the rule of [`change_settings`], for a user
/// changed in the store — by this thread, or by `gazecal users` while no
/// service runs.
pub fn stored_settings_after(
    stored: Option<StoredSettings>,
    request: &ControlRequest,
) -> Option<StoredSettings> {
    let mut settings = stored.unwrap_or(NO_SETTINGS);
    if let Ok(op) = request.op() {
        change_settings(&mut settings, request, op);
    }
    (settings != NO_SETTINGS).then_some(settings)
}

/// The stored form of a user's calibration.
fn stored<'n>(name: &str, cal: &UserCalibration, name_of: impl FnMut(TargetId) -> &'n str) -> StoredUser {
    let state = cal.calibrator.state();
    let stored = StoredUser::from_state(
        name,
        &state,
        cal.generation,
        rng_state(cal.calibrator.rng()),
        unix_ms_now(),
        name_of,
    );
    StoredUser {
        settings: (cal.settings != NO_SETTINGS).then_some(cal.settings),
        ..stored
    }
}

/// A user's calibration with no sample yet; its randomness depends only on
/// the service's seed and the user's index, as in `gazecal eval`.
fn cold_calibration(config: &ServiceConfig, index: usize) -> UserCalibration {
    let row = Row {
        method: Method::Prior,
        model: Some(config.online.model),
    };
    let seed = task_seed(config.seed, 0, index, &row);
    UserCalibration {
        calibrator: OnlineCalibrator::new(config.online, seeded_rng(seed)),
        generation: 0,
        fitted_at: 0.0,
        settings: NO_SETTINGS,
        dirty: false,
        forgotten: false,
    }
}

/// No setting from the control API: the configuration's.
const NO_SETTINGS: StoredSettings = StoredSettings {
    model: None,
    refit: None,
};

/// The online configuration `config` with a user's `settings` over it.
fn with_settings(mut config: OnlineConfig, settings: &StoredSettings) -> OnlineConfig {
    if let Some(model) = settings.model {
        config.model = model_choice(model);
    }
    if let Some(refit) = settings.refit {
        config.refit = refit_policy(refit);
    }
    config
}

/// Makes `cal`'s calibrator follow its settings over `config` (the
/// engine's setters do nothing for an unchanged value, so a request sent
/// twice is done once).
fn apply_settings(cal: &mut UserCalibration, config: OnlineConfig) {
    let effective = with_settings(config, &cal.settings);
    cal.calibrator.set_model(effective.model);
    cal.calibrator.set_refit_policy(effective.refit);
}

/// The engine's model choice for a stored one.
fn model_choice(stored: StoredModelChoice) -> ModelChoice {
    match stored {
        StoredModelChoice::Auto => ModelChoice::Auto,
        StoredModelChoice::Fixed(kind) => ModelChoice::Fixed(kind),
    }
}

/// The engine's refit policy for a stored one.
fn refit_policy(stored: StoredRefit) -> RefitPolicy {
    RefitPolicy {
        every_samples: stored.every_samples,
        every_seconds: stored.every_seconds,
    }
}

/// Tells the IPC thread (and consumers) the parameters of `cal`, or that
/// the user is uncalibrated (model `None`, identity parameters).
fn publish_params(cal: &UserCalibration, name: &str, slot: SlotRef, out: &mut impl FnMut(Outbound)) {
    let Ok(id) = Id::new(name) else { return };
    let mut params = ModelParams::identity(id);
    if let Some(fit) = cal.calibrator.current() {
        params.set_rows(fit.params.to_rows());
        params.model = model_code(fit.model).code();
    }
    params.sample_count = cal.calibrator.set().len() as u32;
    params.generation = cal.generation;
    params.t_fit = cal.fitted_at;
    out(Outbound::Params { slot, params });
}

/// The session adapter's callbacks during one record.
struct Sink<'a> {
    config: &'a ServiceConfig,
    users: &'a mut Vec<Option<Box<UserCalibration>>>,
    staged: &'a mut HashMap<String, Box<UserCalibration>>,
    deleted: &'a HashMap<String, u64>,
    names: &'a mut Vec<String>,
    current: Option<(GazeFrame, SlotRef, u64)>,
    threshold: f64,
    /// A user whose parameters changed during this record.
    refitted: Option<usize>,
    /// The ordered correction of this record's frame, with its VFOA target.
    corrected: Option<(CorrectedGaze, Option<TargetId>)>,
    stats: &'a mut CalibStats,
}

impl SessionSink for Sink<'_> {
    fn user_added(&mut self, user: usize, _id: TargetId, name: &str) {
        if self.names.len() <= user {
            self.names.resize(user + 1, String::new());
        }
        self.names[user] = name.to_owned();
        while self.users.len() <= user {
            let index = self.users.len();
            self.users
                .push(Some(Box::new(cold_calibration(self.config, index))));
        }
        if let Some(resumed) = self.staged.remove(name) {
            self.users[user] = Some(resumed);
        } else if let (Some(&generation), Some(Some(cal))) =
            (self.deleted.get(name), self.users.get_mut(user))
        {
            // Deleted earlier in this run: on from the identity published
            // then, and not stored while they bring nothing.
            cal.generation = cal.generation.max(generation);
            cal.forgotten = true;
        }
    }

    fn frame(&mut self, user: usize, frame: &UserFrame, targets: &[TargetView]) {
        let Some(Some(cal)) = self.users.get_mut(user) else {
            return;
        };
        if let Some(outcome) = cal.calibrator.refit_if_due(frame.t) {
            match outcome {
                Ok(_) => {
                    cal.dirty = true;
                    cal.generation += 1;
                    cal.fitted_at = frame.t;
                    self.stats.refits += 1;
                    self.refitted = Some(user);
                }
                Err(_) => self.stats.failed_refits += 1,
            }
        }
        if self.config.serving != Serving::Ordered {
            return;
        }
        let Some((source, _, receive_ns)) = self.current else {
            return;
        };
        let corrected = cal.calibrator.correct(frame.gaze, frame.head);
        let gaze = corrected.unwrap_or(frame.gaze);
        let vfoa = estimate_vfoa(gaze, targets, self.threshold);
        let fit = cal.calibrator.current();
        let mut c = corrected_frame(&source, gaze, receive_ns);
        c.vfoa_kind = match vfoa {
            Vfoa::Target(_) => VfoaKind::Target.code(),
            Vfoa::Aversion => VfoaKind::Aversion.code(),
        };
        c.model = fit.map_or(ModelCode::None, |f| model_code(f.model)).code();
        c.sample_count = cal.calibrator.set().len() as u32;
        c.flags = if corrected.is_some() {
            CORRECTED_FLAG_CALIBRATED
        } else {
            0
        } | if frame.blink { CORRECTED_FLAG_BLINK } else { 0 };
        c.params_generation = cal.generation;
        let target = match vfoa {
            Vfoa::Target(id) => Some(id),
            Vfoa::Aversion => None,
        };
        self.corrected = Some((c, target));
    }

    fn label(&mut self, user: usize, label: &Labelled, _source: LabelSource) {
        match self.users.get_mut(user) {
            Some(Some(cal)) => {
                // Labels are finite (the adapter's frames were validated).
                if cal.calibrator.add_sample(label.sample).is_ok() {
                    cal.dirty = true;
                }
            }
            _ => self.stats.labels_unplaced += 1,
        }
    }
}

/// A corrected-gaze payload for `source` with gaze `gaze` (wrapped into the
/// valid ranges).
pub fn corrected_frame(source: &GazeFrame, gaze: Angles, receive_ns: u64) -> CorrectedGaze {
    let mut c = <CorrectedGaze as Payload>::ZEROED;
    c.t = source.t;
    c.source_timestamp_ns = source.source_timestamp_ns;
    c.sequence = source.sequence;
    c.user = source.user;
    c.raw_gaze = source.gaze;
    c.corrected = wrap(gaze);
    c.vfoa_kind = VfoaKind::Unknown.code();
    c.receive_ns = receive_ns;
    c
}

/// Yaw wrapped into [−π, π], pitch clamped to [−π/2, π/2].
pub fn wrap(a: Angles) -> [f64; 2] {
    use std::f64::consts::{FRAC_PI_2, PI, TAU};
    let yaw = (a.x + PI).rem_euclid(TAU) - PI;
    [yaw, a.y.clamp(-FRAC_PI_2, FRAC_PI_2)]
}

/// The wire code of a model.
pub fn model_code(model: ModelKind) -> ModelCode {
    match model {
        ModelKind::Cst => ModelCode::Cst,
        ModelKind::LinGaze => ModelCode::LinGaze,
        ModelKind::LinGazeReg => ModelCode::LinGazeReg,
        ModelKind::LinHeadGaze => ModelCode::LinHeadGaze,
        ModelKind::LinHeadGazeReg => ModelCode::LinHeadGazeReg,
    }
}

/// The model of a wire code (`None` for "no model").
pub fn model_kind(code: ModelCode) -> Option<ModelKind> {
    match code {
        ModelCode::None => None,
        ModelCode::Cst => Some(ModelKind::Cst),
        ModelCode::LinGaze => Some(ModelKind::LinGaze),
        ModelCode::LinGazeReg => Some(ModelKind::LinGazeReg),
        ModelCode::LinHeadGaze => Some(ModelKind::LinHeadGaze),
        ModelCode::LinHeadGazeReg => Some(ModelKind::LinHeadGazeReg),
    }
}

/// `angles` re-exported for the IPC thread's scene.
pub fn to_angles(a: [f64; 2]) -> Angles {
    angles(a[0], a[1])
}
