//! The IPC thread — the hot path. It owns every iceoryx2 port: it receives
//! gaze frames and context, corrects each frame on arrival with its user's
//! latest parameters, publishes the corrected gaze, forwards everything to
//! the calibration thread through a wait-free ring, installs the parameters
//! that thread sends back, and answers control requests.
//!
//! Every inbound sample is validated and then put through the input guard
//! ([`crate::guard`]: times, duplicates, rate limit); a refused one is
//! counted under its reason and dropped, never forwarded. Per frame it does
//! a hash lookup in a table sized at start, a 2×2 affine correction, a
//! VFOA over at most `max_targets` targets and one zero-copy publish: no allocation of
//! its own (iceoryx2 0.10 boxes a small state per loaned sample and per
//! wait-set wake-up; `tests/hot_path_allocations.rs` tells the two apart), no
//! lock, and never a wait for a refit (refits run on the calibration thread,
//! whose results arrive through the other ring). It reads at most
//! `input.drain_per_round` samples from a port before turning to the next,
//! so a flooded port cannot hold up the others.

use crate::calib::{corrected_frame, to_angles};
use crate::config::{ServiceConfig, Serving, WakePolicy};
use crate::guard::{check_source_clock, InputConfig, Rejects, SessionClock, Stream, UserGate};
use crate::messages::{Inbound, Outbound};
use crate::registry::{Lookup, Registry, UserKey};
use crate::scene::HotScene;
use anyhow::Context;
use gazecal_ipc_types::monotonic_ns;
use gazecal_ipc_types::{
    qos, ActionEvent, ControlOp, ControlRequest, ControlResponse, CorrectedGaze, GazeFrame, Id, ModelCode,
    ModelParams, Payload, RejectReason, ServiceNames, SpeechEvent, Status, StreamCode, TargetUpdate,
    VfoaKind, Watermark, CORRECTED_FLAG_BLINK, CORRECTED_FLAG_CALIBRATED,
};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::server::Server;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use iceoryx2::waitset::{WaitSet, WaitSetGuard, WaitSetRunError, WaitSetRunResult};
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::Thread;
use std::time::{Duration, Instant};

/// What the IPC thread received, refused (per reason), lost and published.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct HotStats {
    /// Inbound samples received on every input port (control requests
    /// included).
    pub received: u64,
    /// Gaze frames received.
    pub frames: u64,
    /// Inbound samples refused, per reason.
    pub rejects: Rejects,
    /// Messages the calibration thread's ring had no room for.
    pub ring_full: u64,
    /// Corrected frames published.
    pub published: u64,
}

impl HotStats {
    /// Nothing yet; refusal warnings at most every `log_interval_s` per reason.
    pub fn new(log_interval_s: f64) -> Self {
        HotStats {
            received: 0,
            frames: 0,
            rejects: Rejects::new(log_interval_s),
            ring_full: 0,
            published: 0,
        }
    }
}

/// Watermarks read per loop round (the rest wait for the next round).
const MARKS_PER_ROUND: usize = 64;

type Sub<T> = Subscriber<ipc::Service, T, ()>;
type Pub<T> = Publisher<ipc::Service, T, ()>;

/// Every port of the service.
struct Ports {
    // Ports borrow nothing from the node but must not outlive it: declared
    // first, dropped first.
    gaze: Sub<GazeFrame>,
    targets: Sub<TargetUpdate>,
    speech: Sub<SpeechEvent>,
    actions: Sub<ActionEvent>,
    clock: Sub<Watermark>,
    corrected: Pub<CorrectedGaze>,
    corrected_event: Notifier<ipc::Service>,
    params: Pub<ModelParams>,
    params_event: Notifier<ipc::Service>,
    control: Server<ipc::Service, ControlRequest, (), ControlResponse, ()>,
    listeners: Vec<Listener<ipc::Service>>,
    _node: Node<ipc::Service>,
}

fn service_name(name: &str) -> anyhow::Result<ServiceName> {
    name.try_into()
        .with_context(|| format!("invalid service name {name}"))
}

impl Ports {
    fn open(names: &ServiceNames) -> anyhow::Result<Ports> {
        let node = NodeBuilder::new()
            .name(&"gazecal-service".try_into().context("node name")?)
            .config(&Config::default())
            .create::<ipc::Service>()
            .context("cannot create the iceoryx2 node")?;
        // Creating the node has removed the resources of crashed processes
        // (a service killed with -9, a dead publisher): iceoryx2's default
        // `cleanup_dead_nodes_on_creation`, which `Config::default()` keeps.
        macro_rules! pubsub {
            ($qos:expr, $name:expr, $t:ty) => {
                $qos.apply(
                    node.service_builder(&service_name($name)?)
                        .publish_subscribe::<$t>(),
                )
                .open_or_create()
                .with_context(|| format!("cannot open service {}", $name))?
            };
        }
        let event = |name: &str| -> anyhow::Result<_> {
            qos::event_service(node.service_builder(&service_name(name)?).event())
                .open_or_create()
                .with_context(|| format!("cannot open event service {name}"))
        };
        let gaze = pubsub!(qos::GAZE, names.gaze(), GazeFrame);
        let targets = pubsub!(qos::TARGETS, names.targets(), TargetUpdate);
        let speech = pubsub!(qos::SPEECH, names.speech(), SpeechEvent);
        let actions = pubsub!(qos::ACTIONS, names.actions(), ActionEvent);
        let clock = pubsub!(qos::CLOCK, names.clock(), Watermark);
        let corrected = pubsub!(qos::CORRECTED, names.corrected(), CorrectedGaze);
        let params = pubsub!(qos::PARAMS, names.params(), ModelParams);
        let control = qos::CONTROL
            .apply(
                node.service_builder(&service_name(names.control())?)
                    .request_response::<ControlRequest, ControlResponse>(),
            )
            .open_or_create()
            .context("cannot open the control service")?;
        let mut listeners = Vec::new();
        for name in names.inputs() {
            listeners.push(event(name)?.listener_builder().create().context("listener")?);
        }
        Ok(Ports {
            gaze: gaze
                .subscriber_builder()
                .buffer_size(qos::GAZE.subscriber_buffer)
                .create()
                .context("gaze subscriber")?,
            targets: targets
                .subscriber_builder()
                .create()
                .context("targets subscriber")?,
            speech: speech
                .subscriber_builder()
                .create()
                .context("speech subscriber")?,
            actions: actions
                .subscriber_builder()
                .create()
                .context("actions subscriber")?,
            clock: clock
                .subscriber_builder()
                .buffer_size(qos::CLOCK.subscriber_buffer)
                .create()
                .context("clock subscriber")?,
            corrected: corrected
                .publisher_builder()
                .create()
                .context("corrected publisher")?,
            corrected_event: event(names.corrected())?
                .notifier_builder()
                .create()
                .context("notifier")?,
            params: params.publisher_builder().create().context("params publisher")?,
            params_event: event(names.params())?
                .notifier_builder()
                .create()
                .context("notifier")?,
            control: control.server_builder().create().context("control server")?,
            listeners,
            _node: node,
        })
    }
}

/// What the IPC thread keeps per slot: the parameters in use, the
/// generation of the user holding the slot, and the guard's state of that
/// user (last frame, rate limiter).
#[derive(Debug, Clone, Copy)]
struct SlotState {
    generation: u32,
    params: Option<ModelParams>,
    gate: UserGate,
}

/// The last parameters of users not served now (read from the store at
/// start, and kept when a user leaves), so that a returning user's first
/// frame is corrected with their model before the calibration thread has
/// resumed them. Grows only when a user leaves, never per frame.
pub type KnownParams = std::collections::HashMap<UserKey, ModelParams>;

/// Least time between two unparks of the calibration thread (see
/// `crate::run`, whose calibration loop polls this often while it has work).
pub const UNPARK_EVERY: Duration = Duration::from_millis(1);

/// Runs the IPC thread until `stop` is set.
pub fn run(
    config: &ServiceConfig,
    stop: &AtomicBool,
    to_calib: &mut rtrb::Producer<Inbound>,
    from_calib: &mut rtrb::Consumer<Outbound>,
    calib_thread: &Thread,
    mut known: KnownParams,
) -> anyhow::Result<HotStats> {
    let names = ServiceNames::new(&config.prefix).context("service-name prefix")?;
    let ports = Ports::open(&names)?;
    let waitset = WaitSetBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .context("cannot create the wait set")?;
    let mut guards = Vec::new();
    for listener in &ports.listeners {
        guards.push(waitset.attach_notification(listener).context("attach listener")?);
    }
    let mut registry = Registry::new(config.capacity, config.idle_timeout_s);
    let mut slots = vec![
        SlotState {
            generation: 0,
            params: None,
            gate: UserGate::default(),
        };
        config.capacity
    ];
    let mut scene = HotScene::with_capacity(config.max_targets);
    // Target updates left out of a full scene since the last warning.
    let mut scene_full = 0u64;
    let mut scene_full_warned_ns = 0u64;
    let input = config.input;
    let mut stats = HotStats::new(input.log_interval_s);
    let mut clock = SessionClock::default();
    let limit = input.drain_per_round;
    let threshold = config.vfoa_threshold_deg.to_radians();
    let started = Instant::now();
    let mut last_work = Instant::now();
    let mut last_unpark = Instant::now()
        .checked_sub(UNPARK_EVERY)
        .unwrap_or_else(Instant::now);
    let mut last_housekeeping = Instant::now();
    // Watermarks read but not forwarded yet (see below); kept across rounds.
    let mut marks = [Watermark::ZEROED; MARKS_PER_ROUND];
    let mut n_marks = 0;
    // Corrected samples published since consumers were last notified.
    let mut unnotified = 0u32;
    tracing::info!(prefix = config.prefix, capacity = config.capacity, "serving");

    while !stop.load(Ordering::Relaxed) {
        let mut work = 0usize;
        // A port whose drain stopped at the limit with samples left.
        let mut cut = false;
        let now = started.elapsed().as_secs_f64();
        let now_ns = monotonic_ns();

        // Watermarks are read before the streams they cover and forwarded
        // once those streams were drained empty: a publisher sends its
        // samples before the watermark covering them, so every sample a
        // watermark covers is visible once the watermark is, and has been
        // forwarded once every port was found empty after it. While marks
        // wait for that (a drain was cut at its limit), no new ones are read.
        if n_marks == 0 {
            while n_marks < MARKS_PER_ROUND {
                let Some(sample) = ports.clock.receive().context("clock")? else {
                    break;
                };
                let mark = *sample;
                drop(sample);
                work += 1;
                stats.received += 1;
                let checked = mark.validate().and_then(|()| mark.stream());
                let code = match checked {
                    Ok(code) => code,
                    Err(e) => {
                        stats.rejects.invalid(&e, Stream::Clock, None, now_ns);
                        continue;
                    }
                };
                let guarded = check_source_clock(mark.source_timestamp_ns, now_ns, &input)
                    .and_then(|()| clock.check(code, mark.t, now_ns, &input));
                if let Err(r) = guarded {
                    stats.rejects.refuse(r.reason, Stream::Clock, None, &r, now_ns);
                    continue;
                }
                // The session clock advances when the mark is forwarded,
                // after the streams it covers were drained: advanced now, a
                // sample sent just before the mark (still unread on its own
                // port) could count as older than its stream's latest time.
                marks[n_marks] = mark;
                n_marks += 1;
            }
        }

        // Context first, so that a frame sees the targets published before it.
        let mut guard = Guard {
            input: &input,
            clock: &mut clock,
            stats: &mut stats,
            now_ns,
        };
        let (n, more) = drain(&ports.targets, limit, &mut guard, |update, stats| {
            if !scene.apply(&update) {
                scene_full += 1;
                let interval_ns = (input.log_interval_s * 1e9) as u64;
                if scene_full_warned_ns == 0 || now_ns.saturating_sub(scene_full_warned_ns) >= interval_ns {
                    tracing::warn!(
                        target_id = %update.id,
                        left_out = scene_full,
                        max_targets = config.max_targets,
                        "the scene is full: target updates are left out of the VFOA until a target is removed (raise max_targets)"
                    );
                    scene_full = 0;
                    scene_full_warned_ns = now_ns.max(1);
                }
            }
            forward(to_calib, Inbound::Target(update), stats);
        })?;
        (work, cut) = (work + n, cut | more);
        let (n, more) = drain(&ports.speech, limit, &mut guard, |event, stats| {
            forward(to_calib, Inbound::Speech(event), stats)
        })?;
        (work, cut) = (work + n, cut | more);
        let (n, more) = drain(&ports.actions, limit, &mut guard, |event, stats| {
            forward(to_calib, Inbound::Action(event), stats)
        })?;
        (work, cut) = (work + n, cut | more);

        let mut frames_read = 0;
        while frames_read < limit {
            let Some(sample) = ports.gaze.receive().context("gaze")? else {
                break;
            };
            let frame = *sample;
            drop(sample);
            frames_read += 1;
            let receive_ns = monotonic_ns();
            stats.received += 1;
            stats.frames += 1;
            if let Err(e) = frame.validate() {
                stats
                    .rejects
                    .invalid(&e, Stream::Gaze, Some(&frame.user), receive_ns);
                continue;
            }
            let guarded = check_source_clock(frame.source_timestamp_ns, receive_ns, &input)
                .and_then(|()| clock.check(StreamCode::Gaze, frame.t, receive_ns, &input));
            if let Err(r) = guarded {
                stats
                    .rejects
                    .refuse(r.reason, Stream::Gaze, Some(&frame.user), &r, receive_ns);
                continue;
            }
            let slot = match registry.lookup(frame.user.as_bytes(), now) {
                Lookup::Known(slot) => {
                    let gate = &slots[slot.index as usize].gate;
                    if let Err(r) = gate.check(frame.t, frame.sequence, &input) {
                        stats
                            .rejects
                            .refuse(r.reason, Stream::Gaze, Some(&frame.user), &r, receive_ns);
                        continue;
                    }
                    slot
                }
                Lookup::Joined(slot) => {
                    slots[slot.index as usize] = SlotState {
                        generation: slot.generation,
                        params: known.get(frame.user.as_bytes()).copied(),
                        gate: UserGate::default(),
                    };
                    tracing::info!(user = %frame.user, slot = slot.index, "user joined");
                    forward(
                        to_calib,
                        Inbound::Joined {
                            slot,
                            user: frame.user,
                        },
                        &mut stats,
                    );
                    slot
                }
                Lookup::Refused => {
                    let detail = "every slot is taken";
                    stats.rejects.refuse(
                        RejectReason::OverCapacity,
                        Stream::Gaze,
                        Some(&frame.user),
                        &detail,
                        receive_ns,
                    );
                    continue;
                }
            };
            let state = &mut slots[slot.index as usize];
            state.gate.admit(frame.t, frame.sequence, &input);
            clock.advance(StreamCode::Gaze, frame.t, receive_ns);
            if config.serving == Serving::Immediate {
                let corrected = state.params.map(|p| p.apply(frame.gaze, frame.head));
                let gaze = to_angles(corrected.unwrap_or(frame.gaze));
                let mut out = corrected_frame(&frame, gaze, receive_ns);
                match scene.vfoa(&frame, gaze, threshold) {
                    Some(target) => {
                        out.vfoa_kind = VfoaKind::Target.code();
                        out.vfoa_target = target;
                    }
                    None => out.vfoa_kind = VfoaKind::Aversion.code(),
                }
                if let Some(p) = state.params {
                    out.model = p.model;
                    out.sample_count = p.sample_count;
                    out.params_generation = p.generation;
                    out.flags |= CORRECTED_FLAG_CALIBRATED;
                }
                if frame.is_blink() {
                    out.flags |= CORRECTED_FLAG_BLINK;
                }
                publish(&ports, out, &mut stats, &mut unnotified)?;
            }
            forward(
                to_calib,
                Inbound::Frame {
                    frame,
                    slot,
                    receive_ns,
                },
                &mut stats,
            );
        }
        notify(&ports, &mut unnotified);
        work += frames_read;
        cut |= frames_read == limit;

        if !cut {
            for mark in &marks[..n_marks] {
                if let Ok(code) = mark.stream() {
                    clock.advance(code, mark.t, now_ns);
                }
                forward(to_calib, Inbound::Watermark(*mark), &mut stats);
            }
            n_marks = 0;
        }

        while let Ok(message) = from_calib.pop() {
            work += 1;
            match message {
                Outbound::Params { slot, params } => {
                    let state = &mut slots[slot.index as usize];
                    if state.generation == slot.generation {
                        // Model `None`: the user is uncalibrated again (reset, deleted).
                        state.params = (params.model != ModelCode::None.code()).then_some(params);
                        ports.params.send_copy(params).context("publish params")?;
                        let _ = ports.params_event.notify();
                    }
                }
                Outbound::Corrected(c) => publish(&ports, c, &mut stats, &mut unnotified)?,
            }
        }
        notify(&ports, &mut unnotified);

        let mut requests = 0;
        while requests < limit {
            let Some(active) = ports.control.receive().context("control")? else {
                break;
            };
            requests += 1;
            stats.received += 1;
            let request = *active;
            let response = answer(&request, &registry, &slots, &mut known, to_calib, &mut stats);
            active.send_copy(response).context("control response")?;
        }
        work += requests;

        if work > 0 {
            last_work = Instant::now();
            // An unpark of a parked thread is a futex wake-up (a syscall, and
            // a thread scheduled next to the consumer): at most one per
            // `UNPARK_EVERY`; the calibration thread polls as often while busy.
            if last_work.duration_since(last_unpark) >= UNPARK_EVERY {
                calib_thread.unpark();
                last_unpark = last_work;
            }
        }
        if last_housekeeping.elapsed() >= Duration::from_millis(100) {
            last_housekeeping = Instant::now();
            let mut expired = false;
            registry.expire(now, |slot, key| {
                let user = Id::from_bytes(key);
                tracing::info!(user = %user, "user expired");
                match slots[slot.index as usize].params.take() {
                    Some(params) => drop(known.insert(key, params)),
                    None => drop(known.remove(&key)),
                }
                forward(to_calib, Inbound::Left { slot, user }, &mut stats);
                expired = true;
            });
            if expired && registry.is_empty() {
                // Everyone left: the next session may start at any time.
                clock.reset();
            }
            // Late subscribers receive the parameter history on this call,
            // and new consumers of corrected gaze get connected.
            ports.params.update_connections().context("params connections")?;
            ports
                .corrected
                .update_connections()
                .context("corrected connections")?;
        }
        if work > 0 {
            continue;
        }
        let block = match config.wake {
            WakePolicy::Spinning => false,
            WakePolicy::Blocking => true,
            WakePolicy::Hybrid { spin_us } => last_work.elapsed() >= Duration::from_micros(spin_us),
        };
        if block {
            // A signal (the Ctrl-C that stops us) interrupts the wait with an
            // error: that is not a failure, the loop condition decides.
            if let Err(e) =
                wait_and_drain_fired(&waitset, &guards, &ports.listeners, Duration::from_millis(20))
            {
                if !stop.load(Ordering::Relaxed) {
                    tracing::debug!("wait interrupted: {e:?}");
                }
            }
        } else {
            std::hint::spin_loop();
            std::thread::yield_now();
        }
    }
    drop(guards);
    Ok(stats)
}

/// What a context sample is checked with during one round.
struct Guard<'a> {
    input: &'a InputConfig,
    clock: &'a mut SessionClock,
    stats: &'a mut HotStats,
    now_ns: u64,
}

/// A context payload: validation, and what the guard needs of it.
trait ContextSample: Payload {
    /// The port, for warnings.
    const STREAM: Stream;
    /// The data stream, for the session clock.
    const CODE: StreamCode;
    /// Session time.
    fn t(&self) -> f64;
    /// The id a warning names.
    fn id(&self) -> &Id;
}

macro_rules! context_impl {
    ($($t:ty: $stream:ident, $id:ident;)*) => {$(
        impl ContextSample for $t {
            const STREAM: Stream = Stream::$stream;
            const CODE: StreamCode = StreamCode::$stream;
            fn t(&self) -> f64 {
                self.t
            }
            fn id(&self) -> &Id {
                &self.$id
            }
        }
    )*};
}
context_impl! {
    TargetUpdate: Targets, id;
    SpeechEvent: Speech, id;
    ActionEvent: Actions, user;
}

/// Receives up to `limit` samples from `subscriber`, counts the refused ones
/// (invalid, or out of the session's time bounds) and hands each accepted
/// one to `handle`; returns how many were received and whether the limit
/// stopped the drain (samples may be left).
fn drain<T: ContextSample>(
    subscriber: &Sub<T>,
    limit: usize,
    guard: &mut Guard<'_>,
    mut handle: impl FnMut(T, &mut HotStats),
) -> anyhow::Result<(usize, bool)> {
    let mut received = 0;
    while received < limit {
        let Some(sample) = subscriber.receive().context(T::STREAM.name())? else {
            return Ok((received, false));
        };
        let payload = *sample;
        drop(sample);
        received += 1;
        guard.stats.received += 1;
        let now_ns = guard.now_ns;
        if let Err(e) = payload.validate() {
            guard
                .stats
                .rejects
                .invalid(&e, T::STREAM, Some(payload.id()), now_ns);
            continue;
        }
        if let Err(r) = guard.clock.check(T::CODE, payload.t(), now_ns, guard.input) {
            guard
                .stats
                .rejects
                .refuse(r.reason, T::STREAM, Some(payload.id()), &r, now_ns);
            continue;
        }
        guard.clock.advance(T::CODE, payload.t(), now_ns);
        handle(payload, guard.stats);
    }
    Ok((received, true))
}

fn forward(to_calib: &mut rtrb::Producer<Inbound>, message: Inbound, stats: &mut HotStats) {
    if to_calib.push(message).is_err() {
        stats.ring_full += 1;
    }
}

/// Waits on `waitset` for at most `timeout`, then drains the wake-up events
/// of only those `listeners` whose guard (`guards[k]` attaches
/// `listeners[k]`) fired: a drain is a syscall, and a listener that did not
/// fire stays ready and wakes the next wait at once. The IPC thread waits
/// this way, and so does the latency bench's same-traffic relay, so that the
/// floor waits as the service does.
pub fn wait_and_drain_fired(
    waitset: &WaitSet<ipc::Service>,
    guards: &[WaitSetGuard<'_, '_, ipc::Service>],
    listeners: &[Listener<ipc::Service>],
    timeout: Duration,
) -> Result<WaitSetRunResult, WaitSetRunError> {
    let mut ready = 0u64;
    let result = waitset.wait_and_process_once_with_timeout(
        |id| {
            for (k, guard) in guards.iter().enumerate() {
                if id.has_event_from(guard) {
                    ready |= 1 << k;
                }
            }
            CallbackProgression::Continue
        },
        timeout,
    );
    for (k, listener) in listeners.iter().enumerate() {
        if ready & (1 << k) != 0 {
            let _ = listener.try_wait(|_| {});
        }
    }
    result
}

/// Publishes a corrected sample; its consumers are notified by [`notify`]
/// after the batch, or here once [`NOTIFY_BATCH`] samples wait.
fn publish(
    ports: &Ports,
    mut out: CorrectedGaze,
    stats: &mut HotStats,
    unnotified: &mut u32,
) -> anyhow::Result<()> {
    out.publish_ns = monotonic_ns();
    ports.corrected.send_copy(out).context("publish corrected gaze")?;
    stats.published += 1;
    *unnotified += 1;
    if *unnotified >= NOTIFY_BATCH {
        notify(ports, unnotified);
    }
    Ok(())
}

/// Most corrected samples published before their consumers are notified:
/// a notification is a syscall per consumer, and a consumer that is awake
/// reads every queued sample anyway; frames read in one drain are
/// published, then notified together (at most this many at a time).
pub const NOTIFY_BATCH: u32 = 16;

/// Wakes the consumers of corrected gaze if samples were published since
/// the last notification.
fn notify(ports: &Ports, unnotified: &mut u32) {
    if *unnotified > 0 {
        let _ = ports.corrected_event.notify();
        *unnotified = 0;
    }
}

fn answer(
    request: &ControlRequest,
    registry: &Registry,
    slots: &[SlotState],
    known: &mut KnownParams,
    to_calib: &mut rtrb::Producer<Inbound>,
    stats: &mut HotStats,
) -> ControlResponse {
    if let Err(e) = request.validate() {
        stats.rejects.invalid(&e, Stream::Control, None, monotonic_ns());
        let mut r = ControlResponse::reply(request, Status::InvalidRequest);
        r.set_message(&e.to_string());
        return r;
    }
    let Ok(op) = request.op() else {
        return ControlResponse::reply(request, Status::InvalidRequest);
    };
    let params_of = |index: u32| slots.get(index as usize).and_then(|s| s.params);
    match op {
        ControlOp::ListUsers => {
            let mut r = ControlResponse::reply(request, Status::Ok);
            let mut users: Vec<_> = registry.users().collect();
            users.sort_by_key(|(key, _)| **key);
            r.total = users.len() as u32;
            let start = request.offset as usize;
            let mut next = start;
            for (key, slot) in users.iter().skip(start) {
                let p = params_of(slot.index);
                let model = p
                    .and_then(|p| ModelCode::from_code(p.model))
                    .unwrap_or(ModelCode::None);
                if !r.push_user(Id::from_bytes(**key), model, p.map_or(0, |p| p.sample_count)) {
                    break;
                }
                next += 1;
            }
            r.next_offset = if next < users.len() { next as u32 } else { 0 };
            r
        }
        ControlOp::Stats => {
            let mut r = ControlResponse::reply(request, Status::Ok);
            r.total = registry.len() as u32;
            r.received = stats.received;
            r.rejects = *stats.rejects.counts();
            r
        }
        ControlOp::GetUser => match registry.get(request.user.as_bytes()) {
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
                r
            }
        },
        ControlOp::DeleteUser => {
            known.remove(request.user.as_bytes());
            // The user may be stored without being served: always forwarded.
            forward(to_calib, Inbound::Control(*request), stats);
            let mut r = ControlResponse::reply(request, Status::Ok);
            r.set_message("forgotten from memory and the calibration store");
            r
        }
        ControlOp::ResetUser | ControlOp::ForceModel | ControlOp::SetRefitPolicy => {
            let known = request.user.as_str().map_or(true, str::is_empty)
                || registry.get(request.user.as_bytes()).is_some();
            if !known {
                return ControlResponse::reply(request, Status::UnknownUser);
            }
            forward(to_calib, Inbound::Control(*request), stats);
            let mut r = ControlResponse::reply(request, Status::Ok);
            r.set_message("applied from the next frame on");
            r
        }
    }
}
