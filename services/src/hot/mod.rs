//! The IPC thread — the hot path. It owns every iceoryx2 port: it receives
//! gaze frames and context, corrects each frame with its user's latest
//! parameters as it is read (in batches of up to 16, see
//! `drain_in_batches`; in immediate serving, while a process subscribes to
//! the corrected stream), publishes the corrected gaze, forwards everything to
//! the calibration thread through a wait-free ring, installs the parameters
//! that thread sends back, and answers control requests.
//!
//! Every inbound sample is validated and then put through the input guard
//! ([`crate::guard`]: times, duplicates, rate limit); a refused one is
//! counted under its reason and dropped, never forwarded. Per frame it does
//! a hash lookup in a table sized at start, a 2×2 affine correction, a
//! VFOA over at most `max_targets` targets and one zero-copy publish (the
//! last three only while a process subscribes to the corrected stream:
//! `HotState::set_watched`): no allocation of
//! its own (iceoryx2 0.10 boxes a small state per loaned sample and per
//! wait-set wake-up; `tests/hot_path_allocations.rs` tells the two apart), no
//! lock, and never a wait for a refit (refits run on the calibration thread,
//! whose results arrive through the other ring). It reads at most
//! `input.drain_per_round` samples from a port before turning to the next,
//! so a flooded port cannot hold up the others.
//!
//! This module holds the ports, the loop, the waits and the notifications;
//! what is done with each sample is [`HotState`]'s (`state.rs`), which has
//! no port and can be driven in-process (the `hot_tick` bench).

mod answered;
mod awaiting;
mod state;

pub use state::{away_answer, Answer, ContextSample, HotState, Installed};

use crate::config::{ServiceConfig, Serving, WakePolicy, DEFAULT_SPIN_US};
use crate::counters::SharedCounters;
use crate::doorbell::Doorbell;
use crate::guard::{Rejects, WarnEvery};
use crate::messages::{Inbound, Outbound};
use crate::registry::UserKey;
use anyhow::Context;
use awaiting::Awaiting;
use gazecal_ipc_types::monotonic_ns;
use gazecal_ipc_types::{
    qos, ActionEvent, ControlRequest, ControlResponse, CorrectedGaze, GazeFrame, ModelParams, Payload,
    ServiceNames, SpeechEvent, TargetUpdate, Watermark,
};
use iceoryx2::active_request::ActiveRequest;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::server::Server;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use iceoryx2::waitset::{WaitSet, WaitSetGuard, WaitSetRunError, WaitSetRunResult};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::Thread;
use std::time::{Duration, Instant};

/// The handle of a control request received, to answer it with.
type ControlHandle = ActiveRequest<ipc::Service, ControlRequest, (), ControlResponse, ()>;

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
    /// Frames of immediate serving not corrected because no process
    /// subscribed to the corrected stream ([`HotState::set_watched`]).
    pub unwatched: u64,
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
            unwatched: 0,
        }
    }
}

/// Watermarks read per loop round (the rest wait for the next round).
const MARKS_PER_ROUND: usize = 64;

type Sub<T> = Subscriber<ipc::Service, T, ()>;
type Pub<T> = Publisher<ipc::Service, T, ()>;
type CorrectedService =
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, CorrectedGaze, ()>;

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
    /// The corrected stream's service, for its subscriber count.
    corrected_service: CorrectedService,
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
            corrected_service: corrected,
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

/// The last parameters of users not served now (read from the store at
/// start, and kept when a user leaves), so that a returning user's first
/// frame is corrected with their model before the calibration thread has
/// resumed them. Grows only when a user leaves, never per frame.
pub type KnownParams = std::collections::HashMap<UserKey, ModelParams>;

/// What the IPC thread shares with the calibration thread besides the
/// two rings.
pub struct CalibLink<'a> {
    /// The calibration thread, woken through `bell`.
    pub thread: &'a Thread,
    /// Rung after messages were queued for the calibration thread.
    pub bell: &'a Doorbell,
    /// The calibration thread's counters, for `ControlOp::Counters`.
    pub counters: Arc<SharedCounters>,
}

/// Runs the IPC thread until `stop` is set.
pub fn run(
    config: &ServiceConfig,
    stop: &AtomicBool,
    to_calib: &mut rtrb::Producer<Inbound>,
    from_calib: &mut rtrb::Consumer<Outbound>,
    calib: CalibLink<'_>,
    known: KnownParams,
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
    let mut state = HotState::new(config, known, to_calib).with_counters(calib.counters);
    let limit = config.input.drain_per_round;
    // The start (`now_ns`) of the round that forwarded the oldest message
    // not yet announced to the calibration thread (see `RoundEnd::after`);
    // the round's own clock reading, so the bell adds none.
    let mut unrung_since_ns: Option<u64> = None;
    let started = Instant::now();
    let mut last_work = Instant::now();
    let mut last_housekeeping = Instant::now();
    // Watermarks read but not forwarded yet (see below); kept across rounds.
    let mut marks = [Watermark::ZEROED; MARKS_PER_ROUND];
    let mut n_marks = 0;
    // Corrected samples published since consumers were last notified.
    let mut unnotified = 0u32;
    // A batch of frames with their receive times, and what it publishes.
    let mut frames = [(GazeFrame::ZEROED, 0u64); BATCH];
    let mut outputs = [CorrectedGaze::ZEROED; BATCH];
    // The same for the context ports.
    let mut targets = [TargetUpdate::ZEROED; BATCH];
    let mut speech = [SpeechEvent::ZEROED; BATCH];
    let mut actions = [ActionEvent::ZEROED; BATCH];
    // Control requests waiting for the calibration thread's answer.
    let mut awaiting: Awaiting<ControlHandle> = Awaiting::new();
    let mut control_errors = WarnEvery::new(1.0);
    tracing::info!(prefix = config.prefix, capacity = config.capacity, "serving");

    while !stop.load(Ordering::Relaxed) {
        let mut work = 0usize;
        // A port whose drain reached the limit before the port was seen
        // empty (samples may be left).
        let mut cut = false;
        let now = started.elapsed().as_secs_f64();
        let now_ns = monotonic_ns();

        // Watermarks are read before the streams they cover and forwarded
        // once those streams were drained empty: a publisher sends its
        // samples before the watermark covering them, so every sample a
        // watermark covers is visible once the watermark is, and has been
        // forwarded once every port was found empty after it. While marks
        // wait for that (a drain was cut at its limit), no new ones are read.
        // The session clock advances when a mark is forwarded, after the
        // streams it covers were drained: advanced on reading, a sample sent
        // just before the mark (still unread on its own port) could count
        // as older than its stream's latest time.
        if n_marks == 0 {
            while n_marks < MARKS_PER_ROUND {
                let Some(mark) = receive_copy(&ports.clock, "clock")? else {
                    break;
                };
                work += 1;
                if let Some(mark) = state.mark(mark, now_ns) {
                    marks[n_marks] = mark;
                    n_marks += 1;
                }
            }
        }

        // Context first, so that a frame sees the targets published before it.
        let (n, more) = drain(&ports.targets, limit, &mut targets, |u| state.context(u, now_ns))?;
        (work, cut) = (work + n, cut | more);
        let (n, more) = drain(&ports.speech, limit, &mut speech, |e| state.context(e, now_ns))?;
        (work, cut) = (work + n, cut | more);
        let (n, more) = drain(&ports.actions, limit, &mut actions, |e| state.context(e, now_ns))?;
        (work, cut) = (work + n, cut | more);

        // Frames in batches, as every port is read (`drain_in_batches`):
        // a batch is received, then handled, then published.
        let (frames_read, more) = drain_in_batches(
            &ports.gaze,
            "gaze",
            limit,
            &mut frames,
            |frame| (frame, monotonic_ns()),
            |batch| {
                // After the batch was received: a consumer that subscribed
                // before any of its frames was published is counted.
                state.set_watched(ports.corrected_service.dynamic_config().number_of_subscribers() > 0);
                let mut m = 0;
                for &(frame, receive_ns) in batch {
                    if let Some(out) = state.frame(frame, receive_ns, now) {
                        outputs[m] = out;
                        m += 1;
                    }
                }
                outputs[..m]
                    .iter()
                    .try_for_each(|out| publish(&ports, *out, &mut state, &mut unnotified))
            },
        )?;
        notify(&ports, &mut unnotified);
        (work, cut) = (work + frames_read, cut | more);

        if !cut {
            for mark in &marks[..n_marks] {
                state.forward_mark(*mark, now_ns);
            }
            n_marks = 0;
        }

        while let Ok(message) = from_calib.pop() {
            work += 1;
            match state.install(message) {
                Installed::Params(params) => {
                    ports.params.send_copy(params).context("publish params")?;
                    let _ = ports.params_event.notify();
                }
                Installed::Corrected(c) => publish(&ports, c, &mut state, &mut unnotified)?,
                Installed::Answered { request, status } => {
                    // The client may have given up meanwhile.
                    if let Some(handle) = awaiting.answered(&request) {
                        if let Err(e) = handle.send_copy(away_answer(&request, status)) {
                            tracing::debug!(user = %request.user, "a control answer found no client: {e:?}");
                        }
                    }
                }
            }
        }
        notify(&ports, &mut unnotified);

        let mut requests = 0;
        while requests < limit {
            // A client's misuse (say, more requests at once than iceoryx2
            // lets the server hold for it) must not stop the serving: the
            // rest waits for the next round.
            let active = match ports.control.receive() {
                Ok(Some(active)) => active,
                Ok(None) => break,
                Err(e) => {
                    if let Some(errors) = control_errors.note(now_ns) {
                        tracing::warn!(errors, "cannot receive a control request: {e:?}");
                    }
                    break;
                }
            };
            requests += 1;
            let request = *active;
            if awaiting.has_copy_of(&request) {
                // Asked again while the calibration thread has not answered:
                // the answer goes to this copy, and nothing is done twice.
                let _ = awaiting.keep(&request, active, now_ns);
                continue;
            }
            if !awaiting.has_room() {
                awaiting.release(|handle| handle.is_connected(), now_ns);
            }
            match state.answer(&request, awaiting.has_room()) {
                Answer::Now(response) => {
                    if let Err(e) = active.send_copy(response) {
                        tracing::debug!(user = %request.user, "a control answer found no client: {e:?}");
                    }
                }
                Answer::Later => {
                    if awaiting.keep(&request, active, now_ns).is_err() {
                        // Not reached: `answer` was told whether there is room.
                        tracing::warn!(user = %request.user, "a control request could not wait for its answer");
                    }
                }
            }
        }
        work += requests;

        if work > 0 {
            last_work = Instant::now();
        }
        if last_housekeeping.elapsed() >= Duration::from_millis(100) {
            last_housekeeping = Instant::now();
            state.expire_idle(now);
            // Handles whose client stopped listening (it resent, or gave
            // up) are freed, and a request whose answer was lost (the
            // calibration thread's ring was full) is forgotten in time.
            awaiting.release(|handle| handle.is_connected(), now_ns);
            // Late subscribers receive the parameter history on this call,
            // and new consumers of corrected gaze get connected.
            ports.params.update_connections().context("params connections")?;
            ports
                .corrected
                .update_connections()
                .context("corrected connections")?;
        }
        // After this round's samples were published and notified: a futex
        // wake-up, only if something was forwarded and the calibration
        // thread sleeps — and, when the IPC thread spins, only once the
        // burst is over (`RoundEnd::after`).
        if state.take_forwarded() {
            unrung_since_ns.get_or_insert(now_ns);
        }
        let end = RoundEnd::after(
            config,
            (work == 0).then(|| last_work.elapsed()),
            unrung_since_ns.map(|since| Duration::from_nanos(now_ns.saturating_sub(since))),
        );
        if end.ring {
            calib.bell.ring(calib.thread);
            unrung_since_ns = None;
        }
        if work > 0 {
            continue;
        }
        if end.block {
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
    Ok(*state.stats())
}

/// What the IPC thread does at the end of a round: whether it wakes the
/// calibration thread for what it forwarded, and whether it waits for a
/// notification or polls again.
#[derive(Debug, Clone, Copy)]
struct RoundEnd {
    /// Wake the calibration thread (a futex call if it sleeps).
    ring: bool,
    /// Wait on the wait set (else yield and poll again).
    block: bool,
}

impl RoundEnd {
    /// After a round that found no work for `idle` (`None`: it had work),
    /// with the oldest message not yet announced to the calibration thread
    /// forwarded in a round that began `unrung_for` before this one
    /// (`None`: nothing unannounced).
    ///
    /// Consumers that spin yield their vCPU between empty polls; a woken
    /// calibration thread queued on that vCPU takes it at such a yield, in
    /// the middle of a burst, and keeps it until it sleeps (or the
    /// scheduler's next tick): the rest of the burst waits. So a spinning
    /// thread rings once the burst is over (after [`SPINNING_BELL_QUIET`]
    /// without work) or once a message has waited [`BELL_OVERDUE`] (counted
    /// in whole rounds). Blocking and hybrid threads ring after every round
    /// (for hybrid, ringing only as it blocks was measured: faster on the
    /// corrected stream, slower for consumers correcting locally, whose
    /// aim it then missed; `benches/README.md`, ninth session). In ordered
    /// serving the corrected frames come from the calibration thread: it is
    /// rung at once. Whatever the policy, a thread that blocks has rung
    /// first.
    fn after(config: &ServiceConfig, idle: Option<Duration>, unrung_for: Option<Duration>) -> RoundEnd {
        let block = idle.is_some_and(|idle| match config.wake {
            WakePolicy::Spinning => false,
            WakePolicy::Blocking => true,
            WakePolicy::Hybrid { spin_us } => idle >= Duration::from_micros(spin_us),
        });
        let quiet = match (config.serving, config.wake) {
            (Serving::Immediate, WakePolicy::Spinning) => {
                idle.is_some_and(|idle| idle >= SPINNING_BELL_QUIET)
            }
            _ => true,
        };
        let ring = unrung_for.is_some_and(|waited| quiet || waited >= BELL_OVERDUE);
        RoundEnd { ring, block }
    }
}

/// How long a spinning IPC thread finds no work before it wakes the
/// calibration thread ([`RoundEnd::after`]): the default hybrid spin, for
/// the same reason (longer than the gaps within a burst).
const SPINNING_BELL_QUIET: Duration = Duration::from_micros(DEFAULT_SPIN_US);

/// The longest the calibration thread is left unwoken with forwarded work
/// while a spinning IPC thread is never idle long enough to ring (a stream
/// flat out): labels and refits lag the frames by about this much at most.
const BELL_OVERDUE: Duration = Duration::from_millis(2);

/// Receives up to `limit` samples from `subscriber` (in batches, read into
/// `buffer`) and hands each to `handle`; returns how many were received
/// and whether the drain reached the limit before the port was seen empty
/// (samples may be left).
fn drain<T: ContextSample + Copy>(
    subscriber: &Sub<T>,
    limit: usize,
    buffer: &mut [T; BATCH],
    mut handle: impl FnMut(T),
) -> anyhow::Result<(usize, bool)> {
    let port = T::STREAM.name();
    drain_in_batches(
        subscriber,
        port,
        limit,
        buffer,
        |payload| payload,
        |batch| {
            batch.iter().for_each(|&payload| handle(payload));
            Ok(())
        },
    )
}

/// Receives up to `limit` samples from `subscriber` (`port` names it in an
/// error) in batches of at most [`BATCH`]: each batch is read into `buffer`
/// (every sample through `entry`, e.g. to stamp its receive time), then
/// handed to `handle` whole, so that the caller's code runs for several
/// samples in a row instead of alternating with iceoryx2's for each.
/// Returns how many were received and whether the limit was reached before
/// the port was seen empty (samples may be left). On an error, the samples
/// of the batch being read are not handled: the IPC thread stops on any
/// error, so nothing is served after them.
fn drain_in_batches<T: core::fmt::Debug + ZeroCopySend + Copy, U: Copy>(
    subscriber: &Sub<T>,
    port: &'static str,
    limit: usize,
    buffer: &mut [U; BATCH],
    mut entry: impl FnMut(T) -> U,
    mut handle: impl FnMut(&[U]) -> anyhow::Result<()>,
) -> anyhow::Result<(usize, bool)> {
    let mut received = 0;
    while received < limit {
        let room = BATCH.min(limit - received);
        let (mut n, mut empty) = (0, false);
        while n < room {
            let Some(payload) = receive_copy(subscriber, port)? else {
                empty = true;
                break;
            };
            buffer[n] = entry(payload);
            n += 1;
        }
        received += n;
        handle(&buffer[..n])?;
        if empty {
            return Ok((received, false));
        }
    }
    Ok((received, true))
}

/// The next sample of `subscriber`, copied out so that its shared-memory
/// chunk is released at once (`port` names the port in an error).
fn receive_copy<T: core::fmt::Debug + ZeroCopySend + Copy>(
    subscriber: &Sub<T>,
    port: &'static str,
) -> anyhow::Result<Option<T>> {
    Ok(subscriber.receive().context(port)?.map(|sample| *sample))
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
    state: &mut HotState<'_>,
    unnotified: &mut u32,
) -> anyhow::Result<()> {
    out.publish_ns = monotonic_ns();
    ports.corrected.send_copy(out).context("publish corrected gaze")?;
    state.published();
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

/// Samples of a port received before they are handled (and, for frames,
/// published): one notification's worth.
const BATCH: usize = NOTIFY_BATCH as usize;

/// Wakes the consumers of corrected gaze if samples were published since
/// the last notification.
fn notify(ports: &Ports, unnotified: &mut u32) {
    if *unnotified > 0 {
        let _ = ports.corrected_event.notify();
        *unnotified = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn wake_policy() -> impl Strategy<Value = WakePolicy> {
        prop_oneof![
            Just(WakePolicy::Blocking),
            Just(WakePolicy::Spinning),
            (0u64..1_000).prop_map(|spin_us| WakePolicy::Hybrid { spin_us }),
        ]
    }

    fn micros() -> impl Strategy<Value = Option<Duration>> {
        proptest::option::of((0u64..5_000).prop_map(Duration::from_micros))
    }

    proptest! {
        /// The bell's rules (`RoundEnd::after`): a thread never blocks with
        /// unannounced work (the calibration thread would wait for its
        /// 20 ms timeout), a spinning thread never rings within a burst
        /// unless a message is overdue, and nothing is rung for nothing.
        #[test]
        fn a_round_rings_before_it_blocks_and_not_within_a_burst(
            wake in wake_policy(),
            ordered in any::<bool>(),
            idle in micros(),
            unrung_for in micros(),
        ) {
            let config = ServiceConfig {
                wake,
                serving: if ordered { Serving::Ordered } else { Serving::Immediate },
                ..ServiceConfig::default()
            };
            let end = RoundEnd::after(&config, idle, unrung_for);
            if end.block {
                prop_assert!(end.ring || unrung_for.is_none(), "blocked with unannounced work");
            }
            prop_assert_eq!(end.block, idle.is_some() && match wake {
                WakePolicy::Blocking => true,
                WakePolicy::Spinning => false,
                WakePolicy::Hybrid { spin_us } => idle >= Some(Duration::from_micros(spin_us)),
            });
            match unrung_for {
                None => prop_assert!(!end.ring, "rang for nothing"),
                Some(waited) if waited >= BELL_OVERDUE => prop_assert!(end.ring, "overdue, not rung"),
                Some(_) => {
                    if wake != WakePolicy::Spinning || ordered {
                        prop_assert!(end.ring, "ordered serving and non-spinning threads ring at once");
                    } else if idle.is_none() {
                        prop_assert!(!end.ring, "rang within a burst");
                    } else {
                        prop_assert_eq!(end.ring, idle >= Some(SPINNING_BELL_QUIET));
                    }
                }
            }
        }
    }

    /// `drain` reads a port batch by batch (through `drain_in_batches`, as
    /// the frame loop does): whatever the queue and the limit, it must hand
    /// over every queued sample once and in order, stop at the limit, and
    /// say that it stopped there exactly when samples may be left (a batch
    /// cut short by the limit is not an empty port).
    #[test]
    fn drain_hands_over_everything_up_to_the_limit_in_order() -> anyhow::Result<()> {
        let node = NodeBuilder::new()
            .config(&Config::default())
            .create::<ipc::Service>()?;
        let name = format!("gazecal-test/hot-drain-{}", std::process::id());
        let service = qos::TARGETS
            .apply(
                node.service_builder(&service_name(&name)?)
                    .publish_subscribe::<TargetUpdate>(),
            )
            .open_or_create()?;
        let subscriber = service
            .subscriber_builder()
            .buffer_size(qos::TARGETS.subscriber_buffer)
            .create()?;
        let publisher = service.publisher_builder().create()?;
        let mut buffer = [TargetUpdate::ZEROED; BATCH];
        for queued in [0, 1, BATCH - 1, BATCH, BATCH + 1, 3 * BATCH, 100] {
            for limit in [1, BATCH - 1, BATCH, BATCH + 3, 2 * BATCH, 256] {
                for k in 0..queued {
                    let mut update = TargetUpdate::ZEROED;
                    update.t = k as f64;
                    publisher.send_copy(update)?;
                }
                let mut seen = Vec::new();
                let (n, cut) = drain(&subscriber, limit, &mut buffer, |u: TargetUpdate| seen.push(u.t))?;
                let expected = queued.min(limit);
                let case = format!("{queued} queued, limit {limit}");
                assert_eq!(n, expected, "{case}");
                assert_eq!(
                    seen,
                    (0..expected).map(|k| k as f64).collect::<Vec<_>>(),
                    "{case}"
                );
                assert_eq!(cut, queued >= limit, "{case}");
                let mut rest = Vec::new();
                drain(&subscriber, usize::MAX, &mut buffer, |u: TargetUpdate| {
                    rest.push(u.t)
                })?;
                let left: Vec<f64> = (expected..queued).map(|k| k as f64).collect();
                assert_eq!(rest, left, "{case}: what the first drain left");
            }
        }
        Ok(())
    }
}
