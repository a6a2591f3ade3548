//! What the IPC thread knows and what it does with each inbound sample —
//! validation and the input guard, user slots, the correction, the VFOA,
//! and what it forwards to the calibration thread — without its ports: the
//! loop in [`super::run`] receives, publishes and waits; this decides.
//!
//! Kept apart from the ports so that one 30 Hz tick's work can be timed
//! in-process (`benches/benches/hot_tick.rs`) and reasoned about without
//! shared memory. Nothing here allocates after [`HotState::new`] (user
//! slots, the parameter table and the scene are sized there), takes a
//! lock or waits.

use super::answered::Answered;
use super::{HotStats, KnownParams};
use crate::calib::{corrected_frame, to_angles};
use crate::config::{ServiceConfig, Serving};
use crate::counters::SharedCounters;
use crate::guard::{check_source_clock, SessionClock, Stream, UserGate, WarnEvery};
use crate::messages::{Inbound, Outbound};
use crate::registry::{Lookup, Registry, SlotRef, UserKey};
use crate::scene::HotScene;
use gazecal_engine::vfoa::VfoaThreshold;
use gazecal_ipc_types::{
    monotonic_ns, ActionEvent, ControlOp, ControlRequest, ControlResponse, CorrectedGaze, Counter, GazeFrame,
    Id, ModelCode, ModelParams, Payload, RejectReason, SpeechEvent, Status, StreamCode, TargetUpdate,
    VfoaKind, Watermark, CORRECTED_FLAG_BLINK, CORRECTED_FLAG_CALIBRATED, REJECT_SLOTS,
};
use std::sync::Arc;

/// What the IPC thread keeps per slot: the parameters in use, the
/// generation of the user holding the slot, the guard's state of that
/// user (last frame, rate limiter), and how many of the user's frames were
/// admitted since they joined (answered by `GetUser`).
#[derive(Debug, Clone, Copy)]
struct SlotState {
    generation: u32,
    params: Option<ModelParams>,
    gate: UserGate,
    frames: u64,
}

impl SlotState {
    /// The state of a slot given to a user at `generation`.
    fn joined(generation: u32, params: Option<ModelParams>) -> SlotState {
        SlotState {
            generation,
            params,
            gate: UserGate::default(),
            frames: 0,
        }
    }
}

/// Whether the user of a refused frame has a slot, as far as the caller
/// knows ([`HotState::refuse_frame`]).
#[derive(Debug, Clone, Copy)]
enum Served {
    /// In this slot.
    In(u32),
    /// Not looked up yet.
    Unknown,
    /// Not served (refused a slot).
    Not,
}

/// A message of the calibration thread, once installed: what to publish.
#[derive(Debug, Clone, Copy)]
pub enum Installed {
    /// New parameters of a user, for consumers that correct locally.
    Params(ModelParams),
    /// A corrected frame of ordered serving.
    Corrected(CorrectedGaze),
    /// The answer to a request that waited for the calibration thread
    /// ([`Answer::Later`]), for the client still waiting for it.
    /// (Its response is [`away_answer`]'s, made by the caller: this enum
    /// stays small on the path of every corrected frame.)
    Answered {
        /// The request.
        request: ControlRequest,
        /// What became of it.
        status: Status,
    },
}

/// How the IPC thread answers a control request.
#[derive(Debug, Clone, Copy)]
// Returned once per control request, never stored: boxing the response
// would allocate on the IPC thread.
#[allow(clippy::large_enum_variant)]
pub enum Answer {
    /// At once, with this response.
    Now(ControlResponse),
    /// Later: the request was forwarded to the calibration thread, which
    /// alone knows whether the user is kept anywhere (a settings request for
    /// a user not served); its answer comes back as
    /// [`Installed::Answered`].
    Later,
}

impl Answer {
    /// The response, if answered at once.
    pub fn now(self) -> Option<ControlResponse> {
        match self {
            Answer::Now(response) => Some(response),
            Answer::Later => None,
        }
    }
}

/// The IPC thread's state (see the module doc).
pub struct HotState<'a> {
    config: &'a ServiceConfig,
    /// The VFOA threshold.
    threshold: VfoaThreshold,
    registry: Registry,
    slots: Vec<SlotState>,
    /// Per slot, the frames of its user refused since they joined, per
    /// [`RejectReason`] (apart from `slots`: touched on refusals only).
    refused: Vec<[u64; REJECT_SLOTS]>,
    /// Room for the served users, sorted to answer `ListUsers`.
    listing: Vec<(UserKey, SlotRef)>,
    /// The last resets and deletes done, so that a resent copy is not done
    /// again.
    answered: Answered,
    known: KnownParams,
    scene: HotScene,
    /// Target updates left out of a full scene.
    scene_full: WarnEvery,
    /// Messages the calibration thread's full queue had no room for.
    queue_full: WarnEvery,
    clock: SessionClock,
    stats: HotStats,
    to_calib: &'a mut rtrb::Producer<Inbound>,
    /// Whether a message was pushed to the calibration thread since
    /// [`HotState::take_forwarded`].
    forwarded: bool,
    /// Whether anyone subscribes to the corrected stream (see
    /// [`HotState::set_watched`]).
    watched: bool,
    /// The calibration thread's counters (`ControlOp::Counters`).
    counters: Arc<SharedCounters>,
}

/// A context payload: what the guard needs of it and how it is forwarded.
pub trait ContextSample: Payload {
    /// The port, for warnings.
    const STREAM: Stream;
    /// The data stream, for the session clock.
    const CODE: StreamCode;
    /// Session time.
    fn t(&self) -> f64;
    /// The id a warning names.
    fn id(&self) -> &Id;
    /// The message that forwards it to the calibration thread.
    fn inbound(self) -> Inbound;
    /// The update, if it is one of a target's (applied to the hot scene).
    fn as_target(&self) -> Option<&TargetUpdate>;
}

fn target_itself(update: &TargetUpdate) -> Option<&TargetUpdate> {
    Some(update)
}

fn no_target<T>(_: &T) -> Option<&TargetUpdate> {
    None
}

macro_rules! context_impl {
    ($($t:ty: $stream:ident, $id:ident, $variant:ident, $as_target:ident;)*) => {$(
        impl ContextSample for $t {
            const STREAM: Stream = Stream::$stream;
            const CODE: StreamCode = StreamCode::$stream;
            fn t(&self) -> f64 {
                self.t
            }
            fn id(&self) -> &Id {
                &self.$id
            }
            fn inbound(self) -> Inbound {
                Inbound::$variant(self)
            }
            fn as_target(&self) -> Option<&TargetUpdate> {
                $as_target(self)
            }
        }
    )*};
}
context_impl! {
    TargetUpdate: Targets, id, Target, target_itself;
    SpeechEvent: Speech, id, Speech, no_target;
    ActionEvent: Actions, user, Action, no_target;
}

impl<'a> HotState<'a> {
    /// Room for `config.capacity` users and `config.max_targets` targets;
    /// `known` holds the last parameters of users not served now (a
    /// returning user's first frame is corrected with them); messages for
    /// the calibration thread go to `to_calib`.
    pub fn new(
        config: &'a ServiceConfig,
        known: KnownParams,
        to_calib: &'a mut rtrb::Producer<Inbound>,
    ) -> Self {
        let slot = SlotState::joined(0, None);
        HotState {
            config,
            threshold: VfoaThreshold::new(config.vfoa_threshold_deg.to_radians()),
            registry: Registry::new(config.capacity, config.idle_timeout_s),
            slots: vec![slot; config.capacity],
            refused: vec![[0; REJECT_SLOTS]; config.capacity],
            listing: Vec::with_capacity(config.capacity.max(1)),
            answered: Answered::new(),
            known,
            scene: HotScene::with_capacity(config.max_targets),
            scene_full: WarnEvery::new(config.input.log_interval_s),
            queue_full: WarnEvery::new(config.input.log_interval_s),
            clock: SessionClock::default(),
            stats: HotStats::new(config.input.log_interval_s),
            to_calib,
            forwarded: false,
            watched: true,
            counters: Arc::default(),
        }
    }

    /// The same, answering `ControlOp::Counters` with the calibration
    /// thread's counters as it copies them into `counters` (without, they
    /// read 0).
    pub fn with_counters(self, counters: Arc<SharedCounters>) -> Self {
        HotState { counters, ..self }
    }

    /// What was received, refused, lost and published so far.
    pub fn stats(&self) -> &HotStats {
        &self.stats
    }

    /// Tells whether any process subscribes to the corrected stream now.
    /// While none does, immediate serving skips the correction and the
    /// VFOA of each frame (nobody would read them: consumers that correct
    /// locally, path 2, need only the parameters) and counts the frame as
    /// unwatched; the frame is still validated, guarded and forwarded for
    /// calibration. The IPC thread reads the count after it has received
    /// each batch of frames and before it handles them, so a frame
    /// published after a consumer subscribed is served. Ordered serving's
    /// frames, corrected by the calibration thread, are published either
    /// way. True until told otherwise.
    pub fn set_watched(&mut self, watched: bool) {
        if watched != self.watched {
            if watched {
                tracing::info!(
                    "a process subscribes to the corrected stream: frames are corrected and published"
                );
            } else {
                tracing::info!(
                    "no process subscribes to the corrected stream: frames are calibrated, not corrected"
                );
            }
        }
        self.watched = watched;
    }

    /// Counts a corrected sample published.
    pub fn published(&mut self) {
        self.stats.published += 1;
    }

    /// Queues `message` for the calibration thread at `now_ns` (see
    /// [`queue_for_calibration`]); whether it was queued.
    fn forward(&mut self, message: Inbound, now_ns: u64) -> bool {
        let lost = &mut self.stats.ring_full;
        let queued = queue_for_calibration(self.to_calib, message, lost, &mut self.queue_full, now_ns);
        self.forwarded |= queued;
        queued
    }

    /// Queues a control request that changes calibration state; whether it
    /// was queued. Not counted as lost when the queue is full: it is
    /// refused, and the client told (`behind`).
    fn forward_control(&mut self, request: &ControlRequest) -> bool {
        let queued = self.to_calib.push(Inbound::Control(*request)).is_ok();
        self.forwarded |= queued;
        queued
    }

    /// Whether anything was pushed to the calibration thread since the last
    /// call (the caller then wakes it).
    pub fn take_forwarded(&mut self) -> bool {
        std::mem::take(&mut self.forwarded)
    }

    /// A watermark read from the clock port at `now_ns`: the mark if it is
    /// valid and within the guard's bounds (to be forwarded with
    /// [`HotState::forward_mark`] once the streams it covers were drained),
    /// `None` if refused (counted).
    pub fn mark(&mut self, mark: Watermark, now_ns: u64) -> Option<Watermark> {
        self.stats.received += 1;
        let code = match mark.validate().and_then(|()| mark.stream()) {
            Ok(code) => code,
            Err(e) => {
                self.stats.rejects.invalid(&e, Stream::Clock, None, now_ns);
                return None;
            }
        };
        let input = &self.config.input;
        let guarded = check_source_clock(mark.source_timestamp_ns, now_ns, input)
            .and_then(|()| self.clock.check(code, mark.t, now_ns, input));
        if let Err(r) = guarded {
            self.stats
                .rejects
                .refuse(r.reason, Stream::Clock, None, &r, now_ns);
            return None;
        }
        Some(mark)
    }

    /// Advances the session clock to an accepted mark and forwards it.
    pub fn forward_mark(&mut self, mark: Watermark, now_ns: u64) {
        if let Ok(code) = mark.stream() {
            self.clock.advance(code, mark.t, now_ns);
        }
        self.forward(Inbound::Watermark(mark), now_ns);
    }

    /// A context sample read at `now_ns`: validated and guarded (a refused
    /// one is counted and dropped), applied to the hot scene if it is a
    /// target update, and forwarded.
    pub fn context<T: ContextSample + Copy>(&mut self, payload: T, now_ns: u64) {
        self.stats.received += 1;
        if let Err(e) = payload.validate() {
            self.stats
                .rejects
                .invalid(&e, T::STREAM, Some(payload.id()), now_ns);
            return;
        }
        if let Err(r) = self.clock.check(T::CODE, payload.t(), now_ns, &self.config.input) {
            self.stats
                .rejects
                .refuse(r.reason, T::STREAM, Some(payload.id()), &r, now_ns);
            return;
        }
        self.clock.advance(T::CODE, payload.t(), now_ns);
        if let Some(update) = payload.as_target() {
            self.apply_target(update, now_ns);
        }
        self.forward(payload.inbound(), now_ns);
    }

    fn apply_target(&mut self, update: &TargetUpdate, now_ns: u64) {
        if self.scene.apply(update) {
            return;
        }
        if let Some(left_out) = self.scene_full.note(now_ns) {
            tracing::warn!(
                target_id = %update.id,
                left_out,
                max_targets = self.config.max_targets,
                "the scene is full: target updates are left out of the VFOA until a target is removed (raise max_targets)"
            );
        }
    }

    /// A gaze frame received at `receive_ns` (wall time `now` in seconds
    /// since start, for idle expiry): validated, guarded, its user found or
    /// admitted, forwarded — and, in immediate serving, corrected: the
    /// sample to publish. `None` when refused (counted) or in ordered
    /// serving.
    pub fn frame(&mut self, frame: GazeFrame, receive_ns: u64, now: f64) -> Option<CorrectedGaze> {
        self.stats.received += 1;
        self.stats.frames += 1;
        if let Err(e) = frame.validate() {
            self.refuse_frame(&frame.user, Served::Unknown, e.reason(), &e, receive_ns);
            return None;
        }
        let config = self.config;
        let input = &config.input;
        let guarded = check_source_clock(frame.source_timestamp_ns, receive_ns, input)
            .and_then(|()| self.clock.check(StreamCode::Gaze, frame.t, receive_ns, input));
        if let Err(r) = guarded {
            self.refuse_frame(&frame.user, Served::Unknown, r.reason, &r, receive_ns);
            return None;
        }
        let slot = match self.registry.lookup(frame.user.as_bytes(), now) {
            Lookup::Known(slot) => {
                let gate = &self.slots[slot.index as usize].gate;
                if let Err(r) = gate.check(frame.t, frame.sequence, input) {
                    self.refuse_frame(&frame.user, Served::In(slot.index), r.reason, &r, receive_ns);
                    return None;
                }
                slot
            }
            Lookup::Joined(slot) => {
                self.slots[slot.index as usize] =
                    SlotState::joined(slot.generation, self.known.get(frame.user.as_bytes()).copied());
                self.refused[slot.index as usize] = [0; REJECT_SLOTS];
                tracing::info!(user = %frame.user, slot = slot.index, "user joined");
                self.forward(
                    Inbound::Joined {
                        slot,
                        user: frame.user,
                    },
                    receive_ns,
                );
                slot
            }
            Lookup::Refused => {
                let detail = "every slot is taken";
                let reason = RejectReason::OverCapacity;
                self.refuse_frame(&frame.user, Served::Not, reason, &detail, receive_ns);
                return None;
            }
        };
        let state = &mut self.slots[slot.index as usize];
        state.gate.admit(frame.t, frame.sequence, input);
        state.frames += 1;
        let params = state.params;
        self.clock.advance(StreamCode::Gaze, frame.t, receive_ns);
        let serve = config.serving == Serving::Immediate;
        self.stats.unwatched += u64::from(serve && !self.watched);
        let out = (serve && self.watched).then(|| {
            let corrected = params.map(|p| p.apply(frame.gaze, frame.head));
            let gaze = to_angles(corrected.unwrap_or(frame.gaze));
            let mut out = corrected_frame(&frame, gaze, receive_ns);
            match self.scene.vfoa(&frame, gaze, &self.threshold) {
                Some(target) => {
                    out.vfoa_kind = VfoaKind::Target.code();
                    out.vfoa_target = target;
                }
                None => out.vfoa_kind = VfoaKind::Aversion.code(),
            }
            if let Some(p) = params {
                out.model = p.model;
                out.sample_count = p.sample_count;
                out.params_generation = p.generation;
                out.flags |= CORRECTED_FLAG_CALIBRATED;
            }
            if frame.is_blink() {
                out.flags |= CORRECTED_FLAG_BLINK;
            }
            out
        });
        self.forward(
            Inbound::Frame {
                frame,
                slot,
                receive_ns,
            },
            receive_ns,
        );
        out
    }

    /// Counts a frame of `user` refused for `reason` (`detail`: field,
    /// value, bound) in the service's totals, and against the user if they
    /// are served, and warns (rate-limited).
    fn refuse_frame(
        &mut self,
        user: &Id,
        served: Served,
        reason: RejectReason,
        detail: &dyn std::fmt::Display,
        receive_ns: u64,
    ) {
        let slot = match served {
            Served::In(index) => Some(index),
            // The refusal path only: one hash lookup.
            Served::Unknown => self.registry.get(user.as_bytes()).map(|s| s.index),
            Served::Not => None,
        };
        if let Some(counts) = slot.and_then(|index| self.refused.get_mut(index as usize)) {
            counts[reason.index()] += 1;
        }
        self.stats
            .rejects
            .refuse(reason, Stream::Gaze, Some(user), detail, receive_ns);
    }

    /// A message of the calibration thread: new parameters are installed
    /// for the user's next frame (unless the slot changed hands since; they
    /// are published all the same); returns what to publish.
    pub fn install(&mut self, message: Outbound) -> Installed {
        match message {
            Outbound::Params { slot, params } => {
                // What the user returns with is never older than this (an
                // expiry since may have put an older model there, e.g. the
                // one a delete or reset just replaced). No allocation: an
                // entry is only replaced or removed.
                if let Some(held) = self.known.get_mut(params.user.as_bytes()) {
                    if held.generation < params.generation {
                        if params.model == ModelCode::None.code() {
                            self.known.remove(params.user.as_bytes());
                        } else {
                            *held = ModelParams { t_fit: 0.0, ..params };
                        }
                    }
                }
                let state = &mut self.slots[slot.index as usize];
                // A slot that changed hands since keeps its holder's; the
                // parameters are the user's all the same, for the stream.
                if state.generation == slot.generation {
                    // Model `None`: the user is uncalibrated again (reset, deleted).
                    state.params = (params.model != ModelCode::None.code()).then_some(params);
                }
                Installed::Params(params)
            }
            Outbound::Withdrawn(params) => {
                // A user deleted or reset while not served: not served the
                // withdrawn model on their return either (it may have come
                // back into `known` when they expired meanwhile), nor now
                // if they have joined since.
                let key = params.user.as_bytes();
                self.known.remove(key);
                if let Some(slot) = self.registry.get(key) {
                    let state = &mut self.slots[slot.index as usize];
                    if state
                        .params
                        .is_some_and(|held| held.generation < params.generation)
                    {
                        state.params = None;
                    }
                }
                Installed::Params(params)
            }
            Outbound::Corrected(c) => Installed::Corrected(c),
            Outbound::Answered { request, status } => Installed::Answered { request, status },
        }
    }

    /// Expires the users idle for longer than the configured timeout at
    /// wall time `now` (their parameters are kept for their return) and,
    /// once everyone has left, resets the session clock.
    pub fn expire_idle(&mut self, now: f64) {
        let HotState {
            registry,
            slots,
            known,
            to_calib,
            stats,
            forwarded,
            queue_full,
            ..
        } = self;
        let now_ns = monotonic_ns();
        let mut any = false;
        registry.expire(now, |slot, key| {
            let user = Id::from_bytes(key);
            tracing::info!(user = %user, "user expired");
            match slots[slot.index as usize].params.take() {
                // Served again on their return, as the calibration thread
                // publishes it then: a model from before that visit.
                Some(params) => drop(known.insert(key, ModelParams { t_fit: 0.0, ..params })),
                None => drop(known.remove(&key)),
            }
            let left = Inbound::Left { slot, user };
            if queue_for_calibration(to_calib, left, &mut stats.ring_full, queue_full, now_ns) {
                *forwarded = true;
            }
            any = true;
        });
        if any && self.registry.is_empty() {
            // Everyone left: the next session may start at any time.
            self.clock.reset();
        }
    }

    /// Answers a control request (counted as received); requests that
    /// change calibration state are forwarded to the calibration thread. A
    /// settings request for a user not served is answered [`Answer::Later`]
    /// if the caller `can_wait` for the calibration thread's answer (has
    /// room to keep the request), else `Busy`.
    pub fn answer(&mut self, request: &ControlRequest, can_wait: bool) -> Answer {
        if let Some(answer) = self.answer_away(request, can_wait) {
            return answer;
        }
        Answer::Now(self.answer_now(request))
    }

    /// [`Answer::Later`] (or `Busy`) for a valid settings request of a named
    /// user not served; `None` for any other request.
    fn answer_away(&mut self, request: &ControlRequest, can_wait: bool) -> Option<Answer> {
        let settings = request.op().ok()?.is_setting();
        let named = request.user.as_str().is_ok_and(|name| !name.is_empty());
        if !settings
            || !named
            || request.validate().is_err()
            || self.registry.get(request.user.as_bytes()).is_some()
        {
            return None;
        }
        self.stats.received += 1;
        if !can_wait {
            let mut r = ControlResponse::reply(request, Status::Busy);
            r.set_message("too many requests for users not served wait for the calibration thread: nothing changed; retry");
            return Some(Answer::Now(r));
        }
        if self.to_calib.push(Inbound::ControlAway(*request)).is_err() {
            return Some(Answer::Now(behind(request)));
        }
        self.forwarded = true;
        Some(Answer::Later)
    }

    /// The answer to every request but [`HotState::answer_away`]'s.
    fn answer_now(&mut self, request: &ControlRequest) -> ControlResponse {
        self.stats.received += 1;
        if let Err(e) = request.validate() {
            self.stats
                .rejects
                .invalid(&e, Stream::Control, None, monotonic_ns());
            let mut r = ControlResponse::reply(request, Status::InvalidRequest);
            r.write_message(format_args!("{e}"));
            return r;
        }
        let Ok(op) = request.op() else {
            return ControlResponse::reply(request, Status::InvalidRequest);
        };
        // A resent copy of a reset or delete already done: answered again,
        // not done again.
        if !op.is_idempotent() && self.answered.was_done(request) {
            return applied(request, op);
        }
        let slots = &self.slots;
        let params_of = |index: u32| slots.get(index as usize).and_then(|s| s.params);
        match op {
            ControlOp::ListUsers => {
                let mut r = ControlResponse::reply(request, Status::Ok);
                // Sorted into room made at start: nothing allocated.
                let users = &mut self.listing;
                users.clear();
                users.extend(self.registry.users().map(|(key, slot)| (*key, slot)));
                users.sort_unstable_by_key(|(key, _)| *key);
                r.total = users.len() as u32;
                let start = request.offset as usize;
                let mut next = start;
                for (key, slot) in users.iter().skip(start) {
                    let p = params_of(slot.index);
                    let model = p
                        .and_then(|p| ModelCode::from_code(p.model))
                        .unwrap_or(ModelCode::None);
                    if !r.push_user(Id::from_bytes(*key), model, p.map_or(0, |p| p.sample_count)) {
                        break;
                    }
                    next += 1;
                }
                r.next_offset = if next < users.len() { next as u32 } else { 0 };
                r
            }
            ControlOp::Stats => {
                let mut r = ControlResponse::reply(request, Status::Ok);
                r.total = self.registry.len() as u32;
                r.received = self.stats.received;
                r.rejects = *self.stats.rejects.counts();
                r
            }
            ControlOp::Counters => {
                let mut r = ControlResponse::reply(request, Status::Ok);
                r.total = self.registry.len() as u32;
                for counter in Counter::ALL {
                    r.rejects[counter.index()] = match counter {
                        Counter::Published => self.stats.published,
                        Counter::Unwatched => self.stats.unwatched,
                        Counter::ToCalibrationDropped => self.stats.ring_full,
                        other => self.counters.get(*other),
                    };
                }
                r
            }
            ControlOp::GetUser => match self.registry.get(request.user.as_bytes()) {
                None => ControlResponse::reply(request, Status::UnknownUser),
                Some(slot) => {
                    let mut r = ControlResponse::reply(request, Status::Ok);
                    let p = params_of(slot.index);
                    r.total = 1;
                    let model = p
                        .and_then(|p| ModelCode::from_code(p.model))
                        .unwrap_or(ModelCode::None);
                    r.push_user(request.user, model, p.map_or(0, |p| p.sample_count));
                    r.params = p.unwrap_or(ModelParams::identity(request.user));
                    r.received = slots[slot.index as usize].frames;
                    r.rejects = self.refused[slot.index as usize];
                    r
                }
            },
            ControlOp::DeleteUser => {
                // The user may be stored without being served: always forwarded.
                if !self.forward_control(request) {
                    return behind(request);
                }
                self.known.remove(request.user.as_bytes());
                self.answered.remember(request);
                applied(request, op)
            }
            ControlOp::ResetUser
            | ControlOp::ForceModel
            | ControlOp::SetRefitPolicy
            | ControlOp::ClearSettings => {
                let known = request.user.as_str().map_or(true, str::is_empty)
                    || self.registry.get(request.user.as_bytes()).is_some();
                if !known {
                    return ControlResponse::reply(request, Status::UnknownUser);
                }
                if !self.forward_control(request) {
                    return behind(request);
                }
                if !op.is_idempotent() {
                    self.answered.remember(request);
                }
                applied(request, op)
            }
        }
    }
}

/// The response to a settings request for a user not served
/// ([`Answer::Later`]), from what the calibration thread made of it.
pub fn away_answer(request: &ControlRequest, status: Status) -> ControlResponse {
    let mut r = ControlResponse::reply(request, status);
    r.set_message(match status {
        Status::Ok => "not served now: applied to their calibration kept for their return",
        Status::UnknownUser => "neither served nor kept (in memory or the store)",
        Status::Busy => "the store's writer is behind: nothing changed; retry",
        _ => "their stored calibration could not be read: nothing changed (see the service's log)",
    });
    r
}

/// The answer to a request that changes calibration state, done (queued
/// for the calibration thread) — also to a copy of one done earlier.
fn applied(request: &ControlRequest, op: ControlOp) -> ControlResponse {
    let mut r = ControlResponse::reply(request, Status::Ok);
    r.set_message(match op {
        ControlOp::DeleteUser => "forgotten from memory and the calibration store",
        _ => "applied from the next frame on",
    });
    r
}

/// The answer to a request that changes calibration state when the
/// calibration thread's queue is full: nothing was changed (a delete is not
/// half-done, forgotten by this thread and kept by the calibration), and the
/// client may ask again.
fn behind(request: &ControlRequest) -> ControlResponse {
    let mut r = ControlResponse::reply(request, Status::Busy);
    r.set_message("the calibration thread is behind (its queue is full): nothing changed; retry");
    r
}

/// Queues `message` for the calibration thread; if its queue is full,
/// counts the message in `lost` and warns at `now_ns`, at most every
/// `log_interval_s` (`warnings`): calibration misses it, serving goes on.
/// Returns whether it was queued.
fn queue_for_calibration(
    to_calib: &mut rtrb::Producer<Inbound>,
    message: Inbound,
    lost: &mut u64,
    warnings: &mut WarnEvery,
    now_ns: u64,
) -> bool {
    if to_calib.push(message).is_ok() {
        return true;
    }
    *lost += 1;
    if let Some(dropped) = warnings.note(now_ns) {
        tracing::warn!(
            dropped,
            queue = to_calib.buffer().capacity(),
            "the calibration thread is behind: messages for it were dropped, so labels and refits miss them (corrected gaze is still served); if the machine is saturated, a background_priority of \"low\" gives calibration a share"
        );
    }
    false
}
