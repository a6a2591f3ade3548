//! The child processes of one row: estimator, service, relay and consumer. The driver starts
//! each as `latency --role <role> --spec <json>`; they talk to it through one line each on
//! stdout (`READY`, `START`, `END`, `RESULT <json>`).

use std::io::Write;
use std::os::fd::AsRawFd;
use std::os::unix::net::UnixDatagram;
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use gazecal_clients::clock::monotonic_ns;
use gazecal_clients::consumer::{correct, timed_wait, wait_for, CorrectedStream, LocalCorrector, Wake};
use gazecal_clients::convert::Outgoing;
use gazecal_clients::outlet::{Flow, Outlet};
use gazecal_clients::transport::{self, IpcNode};
use gazecal_ipc_types::{
    qos, ActionEvent, CorrectedGaze, GazeFrame, Payload, ServiceNames, SpeechEvent, StreamCode, TargetUpdate,
    Watermark, CORRECTED_FLAG_CALIBRATED,
};
use gazecal_service::hot::{wait_and_drain_fired, NOTIFY_BATCH};
use gazecal_service::{ServiceConfig, WakePolicy};
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::{ipc, SignalHandlingMode, WaitSetBuilder, ZeroCopySend};
use serde::{Deserialize, Serialize};

use crate::spec::{PathKind, Spec, WakeKind, HYBRID_SPIN_US};
use crate::workload;

/// Ping-pong acknowledgements, consumer → estimator (not measured).
const ACK_QOS: qos::PubSub = qos::PubSub {
    max_publishers: 2,
    max_subscribers: 2,
    max_nodes: 8,
    subscriber_buffer: 16,
    history: 0,
    safe_overflow: true,
};
/// How long the estimator waits for the acknowledgement of a frame before sending the next.
const ACK_TIMEOUT: Duration = Duration::from_secs(1);
/// Speed-up of the session clock during a paced row's warm-up.
pub const WARMUP_SPEED: f64 = 10.0;
/// How long the consumer waits after the last sample before it gives up on missing ones.
const SILENCE: Duration = Duration::from_secs(2);
/// Poll timeout of the relay loops (they check for a stop signal in between).
const RELAY_POLL: Duration = Duration::from_millis(20);

fn ack_name(prefix: &str) -> String {
    format!("{prefix}/bench/ack")
}

fn say(line: &str) {
    let mut out = std::io::stdout().lock();
    let _ = writeln!(out, "{line}");
    let _ = out.flush();
}

/// Makes the child die with the driver, and returns a flag set on SIGINT/SIGTERM.
fn child_setup() -> Result<Arc<AtomicBool>> {
    // SAFETY: prctl with PR_SET_PDEATHSIG takes a signal number and changes nothing else.
    unsafe { libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL) };
    let stop = Arc::new(AtomicBool::new(false));
    let flag = Arc::clone(&stop);
    ctrlc::set_handler(move || flag.store(true, Ordering::Relaxed)).context("signal handler")?;
    Ok(stop)
}

/// Runs the role named `role`.
pub fn run(role: &str, spec: &Spec) -> Result<()> {
    match role {
        "estimator" => estimator(spec),
        "service" => service(spec),
        "relay" => relay(spec),
        "consumer" => consumer(spec),
        other => bail!("unknown role {other:?}"),
    }
}

fn wake_of(kind: WakeKind) -> Wake {
    match kind {
        WakeKind::Blocking => Wake::Blocking,
        WakeKind::Spinning => Wake::Spinning,
        WakeKind::Hybrid => Wake::Hybrid {
            spin: Duration::from_micros(HYBRID_SPIN_US),
        },
    }
}

// ---------------------------------------------------------------- service

fn service(spec: &Spec) -> Result<()> {
    let stop = child_setup()?;
    // The service's own log (its statistics at exit with LATENCY_SERVICE_LOG=info).
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::new(
            std::env::var("LATENCY_SERVICE_LOG").unwrap_or_else(|_| "warn,iceoryx2_bb_loggers=error".into()),
        ))
        .with_writer(std::io::stderr)
        .init();
    let wake = match spec.service_wake() {
        WakeKind::Blocking => WakePolicy::Blocking,
        WakeKind::Spinning => WakePolicy::Spinning,
        WakeKind::Hybrid => WakePolicy::Hybrid {
            spin_us: HYBRID_SPIN_US,
        },
    };
    let base = match &spec.service_config {
        Some(path) => {
            ServiceConfig::load(path).with_context(|| format!("--service-config {}", path.display()))?
        }
        None => ServiceConfig::default(),
    };
    let mut config = ServiceConfig {
        prefix: spec.prefix.clone(),
        wake,
        background_priority: spec.background_priority,
        ..base
    };
    config.store.enabled = false;
    gazecal_service::run(config, stop)
}

// ---------------------------------------------------------------- waiting

/// One datagram under `wake` within `timeout` (the socket has a short read timeout set).
fn recv_unix(sock: &UnixDatagram, buf: &mut [u8], wake: Wake, timeout: Duration) -> Result<Option<usize>> {
    let start = Instant::now();
    let spin = match wake {
        Wake::Blocking => Duration::ZERO,
        Wake::Spinning => timeout,
        Wake::Hybrid { spin } => spin.min(timeout),
    };
    loop {
        // SAFETY: `buf` is valid for writes of `buf.len()` bytes; the fd is an open socket.
        let n = unsafe {
            libc::recv(
                sock.as_raw_fd(),
                buf.as_mut_ptr().cast(),
                buf.len(),
                libc::MSG_DONTWAIT,
            )
        };
        if n >= 0 {
            return Ok(Some(n as usize));
        }
        let e = std::io::Error::last_os_error();
        if e.kind() != std::io::ErrorKind::WouldBlock {
            return Err(e).context("recv");
        }
        if start.elapsed() >= spin {
            break;
        }
        std::hint::spin_loop();
        std::thread::yield_now();
    }
    loop {
        match sock.recv(buf) {
            Ok(n) => return Ok(Some(n)),
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                if start.elapsed() >= timeout {
                    return Ok(None);
                }
            }
            Err(e) => return Err(e).context("recv"),
        }
    }
}

fn bind_unix(path: &Path) -> Result<UnixDatagram> {
    let _ = std::fs::remove_file(path);
    let sock = UnixDatagram::bind(path).with_context(|| format!("bind {}", path.display()))?;
    sock.set_read_timeout(Some(RELAY_POLL)).context("read timeout")?;
    Ok(sock)
}

// ---------------------------------------------------------------- relay

/// The floor's middle process: forwards every `GazeFrame` as a `CorrectedGaze` of the same
/// content (identity correction, no calibration, no VFOA).
fn relay(spec: &Spec) -> Result<()> {
    let stop = child_setup()?;
    let wake = wake_of(spec.relay_wake());
    if spec.path.carries_context() {
        return context_relay(spec, wake, &stop);
    }
    if spec.path.is_unix() {
        let sock = bind_unix(&spec.sock_dir.join("relay.sock"))?;
        // Not connected: a connected datagram socket refuses senders other than its peer.
        let consumer = spec.sock_dir.join("consumer.sock");
        say("READY");
        let mut buf = [0u8; 512];
        while !stop.load(Ordering::Relaxed) {
            let n = match recv_unix(&sock, &mut buf, wake, RELAY_POLL) {
                Ok(Some(n)) => n,
                Ok(None) => continue,
                Err(e) => {
                    // EINTR from the stop signal, before the handler sets the flag.
                    std::thread::sleep(Duration::from_millis(50));
                    if stop.load(Ordering::Relaxed) {
                        break;
                    }
                    return Err(e);
                }
            };
            let receive_ns = monotonic_ns();
            let Ok(frame) = GazeFrame::from_bytes(&buf[..n]) else {
                continue;
            };
            let out = correct(&frame, None, receive_ns);
            sock.send_to(out.as_bytes(), &consumer).context("send")?;
        }
        return Ok(());
    }
    let names = ServiceNames::new(&spec.prefix)?;
    let node = transport::node(&format!("bench-relay-{}", std::process::id()))?;
    let gaze: Subscriber<ipc::Service, GazeFrame, ()> =
        transport::pub_sub::<GazeFrame>(&node, names.gaze(), &qos::GAZE)?
            .subscriber_builder()
            .create()
            .context("gaze subscriber")?;
    let listener = transport::event(&node, names.gaze())?
        .listener_builder()
        .create()
        .context("listener")?;
    let (corrected, notifier) = corrected_outlet(&node, &names)?;
    say("READY");
    while !stop.load(Ordering::Relaxed) {
        let got = match wait_for(wake, &listener, RELAY_POLL, || {
            Ok(gaze.receive().context("receive")?.map(|s| (*s, monotonic_ns())))
        }) {
            Ok(got) => got,
            Err(e) => {
                // The stop signal interrupts the wait before the handler sets the flag.
                std::thread::sleep(Duration::from_millis(50));
                if stop.load(Ordering::Relaxed) {
                    break;
                }
                return Err(e);
            }
        };
        if let Some((frame, receive_ns)) = got {
            corrected
                .send_copy(correct(&frame, None, receive_ns))
                .context("send")?;
            let _ = notifier.notify();
        }
    }
    Ok(())
}

/// A relay's output: the corrected-gaze publisher and its notifier.
fn corrected_outlet(
    node: &IpcNode,
    names: &ServiceNames,
) -> Result<(Publisher<ipc::Service, CorrectedGaze, ()>, Notifier<ipc::Service>)> {
    let publisher = transport::pub_sub::<CorrectedGaze>(node, names.corrected(), &qos::CORRECTED)?
        .publisher_builder()
        .create()
        .context("corrected publisher")?;
    let notifier = transport::event(node, names.corrected())?
        .notifier_builder()
        .create()
        .context("notifier")?;
    Ok((publisher, notifier))
}

/// Every sample queued on `sub`, read and dropped; how many.
fn drop_all<T: std::fmt::Debug + ZeroCopySend>(sub: &Subscriber<ipc::Service, T, ()>) -> Result<usize> {
    let mut n = 0;
    while sub.receive().context("receive")?.is_some() {
        n += 1;
    }
    Ok(n)
}

/// The middle process of the same-traffic floors: reads every stream the service's IPC thread
/// reads, woken by any of their events through one WaitSet (as the service is), drops the
/// context samples and — on the 2-hop floor — forwards each gaze frame with identity
/// correction. No validation, no guard, no VFOA, no calibration.
fn context_relay(spec: &Spec, wake: Wake, stop: &AtomicBool) -> Result<()> {
    let names = ServiceNames::new(&spec.prefix)?;
    let node = transport::node(&format!("bench-relay-{}", std::process::id()))?;
    macro_rules! subscriber {
        ($t:ty, $name:expr, $qos:expr) => {
            transport::pub_sub::<$t>(&node, $name, &$qos)?
                .subscriber_builder()
                .buffer_size($qos.subscriber_buffer)
                .create()
                .with_context(|| format!("subscriber {}", $name))?
        };
    }
    let gaze: Subscriber<ipc::Service, GazeFrame, ()> = subscriber!(GazeFrame, names.gaze(), qos::GAZE);
    let targets: Subscriber<ipc::Service, TargetUpdate, ()> =
        subscriber!(TargetUpdate, names.targets(), qos::TARGETS);
    let speech: Subscriber<ipc::Service, SpeechEvent, ()> =
        subscriber!(SpeechEvent, names.speech(), qos::SPEECH);
    let actions: Subscriber<ipc::Service, ActionEvent, ()> =
        subscriber!(ActionEvent, names.actions(), qos::ACTIONS);
    let clock: Subscriber<ipc::Service, Watermark, ()> = subscriber!(Watermark, names.clock(), qos::CLOCK);
    let mut listeners = Vec::new();
    for name in names.inputs() {
        listeners.push(
            transport::event(&node, name)?
                .listener_builder()
                .create()
                .context("listener")?,
        );
    }
    let out = if spec.path.relay_forwards() {
        Some(corrected_outlet(&node, &names)?)
    } else {
        None
    };
    let waitset = WaitSetBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .context("wait set")?;
    let mut guards = Vec::new();
    for listener in &listeners {
        guards.push(waitset.attach_notification(listener).context("attach")?);
    }
    let spin = match wake {
        Wake::Blocking => Duration::ZERO,
        Wake::Spinning => Duration::MAX,
        Wake::Hybrid { spin } => spin,
    };
    say("READY");
    let mut last_work = Instant::now();
    while !stop.load(Ordering::Relaxed) {
        let mut work = drop_all(&targets)? + drop_all(&speech)? + drop_all(&actions)? + drop_all(&clock)?;
        // Notified as the service does: once per drain, at most NOTIFY_BATCH samples apart.
        let mut unnotified = 0;
        while let Some(sample) = gaze.receive().context("receive")? {
            let receive_ns = monotonic_ns();
            let frame = *sample;
            drop(sample);
            work += 1;
            if let Some((publisher, notifier)) = &out {
                publisher
                    .send_copy(correct(&frame, None, receive_ns))
                    .context("send")?;
                unnotified += 1;
                if unnotified == NOTIFY_BATCH {
                    let _ = notifier.notify();
                    unnotified = 0;
                }
            }
        }
        if let Some((_, notifier)) = out.as_ref().filter(|_| unnotified > 0) {
            let _ = notifier.notify();
        }
        if work > 0 {
            last_work = Instant::now();
            continue;
        }
        if last_work.elapsed() < spin {
            std::hint::spin_loop();
            std::thread::yield_now();
            continue;
        }
        // The stop signal interrupts the wait with an error; the loop condition decides.
        let _ = wait_and_drain_fired(&waitset, &guards, &listeners, RELAY_POLL);
    }
    drop(guards);
    Ok(())
}

// ---------------------------------------------------------------- consumer

/// What the consumer keeps of a received sample.
struct Got {
    sequence: u64,
    source_ns: u64,
    calibrated: bool,
    generation: u64,
}

impl Got {
    fn of_corrected(c: &CorrectedGaze) -> Got {
        Got {
            sequence: c.sequence,
            source_ns: c.source_timestamp_ns,
            calibrated: c.flags & CORRECTED_FLAG_CALIBRATED != 0,
            generation: c.params_generation,
        }
    }
}

/// What a consumer reports to the driver.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ConsumerReport {
    /// Samples measured (after the warm-up).
    pub measured: u64,
    /// Samples expected but never received.
    pub lost: u64,
    /// Percentiles in µs.
    pub p50_us: f64,
    pub p99_us: f64,
    pub p99_9_us: f64,
    pub max_us: f64,
    pub mean_us: f64,
    /// Share of measured samples corrected by a fitted model.
    pub calibrated_share: f64,
    /// Highest parameter generation seen (grows with every refit of a user).
    pub max_params_generation: u64,
}

type Rx<'a> = Box<dyn FnMut(Duration) -> Result<Option<Got>> + 'a>;

fn consumer(spec: &Spec) -> Result<()> {
    let _stop = child_setup()?;
    let wake = wake_of(spec.consumer_wake());
    let names = ServiceNames::new(&spec.prefix)?;
    let node = transport::node(&format!("bench-consumer-{}", std::process::id()))?;
    let mut buf = [0u8; 512];
    let mut rx: Rx = match spec.path {
        PathKind::Corrected => {
            let mut s = CorrectedStream::open(&spec.prefix, wake)?;
            Box::new(move |t| Ok(s.next(t)?.map(|c| Got::of_corrected(&c))))
        }
        PathKind::Local => {
            let mut s = LocalCorrector::open(&spec.prefix, wake)?;
            Box::new(move |t| Ok(s.next(t)?.map(|c| Got::of_corrected(&c))))
        }
        PathKind::RawRelay2hop | PathKind::RawRelay2hopCtx => {
            let sub: Subscriber<ipc::Service, CorrectedGaze, ()> =
                transport::pub_sub::<CorrectedGaze>(&node, names.corrected(), &qos::CORRECTED)?
                    .subscriber_builder()
                    .create()?;
            let listener = transport::event(&node, names.corrected())?
                .listener_builder()
                .create()?;
            Box::new(move |t| {
                wait_for(wake, &listener, t, || {
                    Ok(sub.receive()?.map(|s| Got::of_corrected(&s)))
                })
            })
        }
        PathKind::RawRelay1hop | PathKind::RawRelay1hopCtx => {
            let sub: Subscriber<ipc::Service, GazeFrame, ()> =
                transport::pub_sub::<GazeFrame>(&node, names.gaze(), &qos::GAZE)?
                    .subscriber_builder()
                    .create()?;
            let listener = transport::event(&node, names.gaze())?
                .listener_builder()
                .create()?;
            Box::new(move |t| {
                wait_for(wake, &listener, t, || {
                    Ok(sub.receive()?.map(|s| Got {
                        sequence: s.sequence,
                        source_ns: s.source_timestamp_ns,
                        calibrated: false,
                        generation: 0,
                    }))
                })
            })
        }
        PathKind::UnixSocket2hop | PathKind::UnixSocket1hop => {
            let sock = bind_unix(&spec.sock_dir.join("consumer.sock"))?;
            let two = spec.path == PathKind::UnixSocket2hop;
            Box::new(move |t| {
                let Some(n) = recv_unix(&sock, &mut buf, wake, t)? else {
                    return Ok(None);
                };
                Ok(if two {
                    CorrectedGaze::from_bytes(&buf[..n])
                        .ok()
                        .map(|c| Got::of_corrected(&c))
                } else {
                    GazeFrame::from_bytes(&buf[..n]).ok().map(|f| Got {
                        sequence: f.sequence,
                        source_ns: f.source_timestamp_ns,
                        calibrated: false,
                        generation: 0,
                    })
                })
            })
        }
    };
    let ack: Option<Publisher<ipc::Service, u64, ()>> = if spec.ping_pong() {
        let service = transport::pub_sub::<u64>(&node, &ack_name(&spec.prefix), &ACK_QOS)?;
        Some(service.publisher_builder().create().context("ack publisher")?)
    } else {
        None
    };
    let ack_notifier = match &ack {
        Some(_) => Some(
            transport::event(&node, &ack_name(&spec.prefix))?
                .notifier_builder()
                .create()
                .context("ack notifier")?,
        ),
        None => None,
    };
    say("READY");

    let total = spec.warmup + spec.frames;
    let mut hist = hdrhistogram::Histogram::<u64>::new_with_bounds(1, 3_600_000_000_000, 3)?;
    let (mut received, mut calibrated, mut max_gen) = (0u64, 0u64, 0u64);
    let mut first = true;
    let started = Instant::now();
    let mut last = Instant::now();
    loop {
        match rx(Duration::from_millis(100))? {
            Some(got) => {
                let now = monotonic_ns();
                if first {
                    first = false;
                    if let Some(p) = &ack {
                        p.update_connections().context("ack connections")?;
                    }
                }
                last = Instant::now();
                if got.sequence > spec.warmup {
                    hist.saturating_record(now.saturating_sub(got.source_ns).max(1));
                    received += 1;
                    calibrated += u64::from(got.calibrated);
                    max_gen = max_gen.max(got.generation);
                }
                if let (Some(p), Some(n)) = (&ack, &ack_notifier) {
                    p.send_copy(got.sequence).context("ack")?;
                    let _ = n.notify();
                }
                if got.sequence >= total {
                    break;
                }
            }
            None => {
                let waited = if first { started.elapsed() } else { last.elapsed() };
                let limit = if first { Duration::from_secs(60) } else { SILENCE };
                if waited > limit {
                    break;
                }
            }
        }
    }
    let us = |ns: u64| (ns as f64 / 100.0).round() / 10.0;
    let report = ConsumerReport {
        measured: received,
        lost: spec.frames.saturating_sub(received),
        p50_us: us(hist.value_at_quantile(0.5)),
        p99_us: us(hist.value_at_quantile(0.99)),
        p99_9_us: us(hist.value_at_quantile(0.999)),
        max_us: us(hist.max()),
        mean_us: (hist.mean() / 100.0).round() / 10.0,
        calibrated_share: if received > 0 {
            calibrated as f64 / received as f64
        } else {
            0.0
        },
        max_params_generation: max_gen,
    };
    say(&format!("RESULT {}", serde_json::to_string(&report)?));
    Ok(())
}

// ---------------------------------------------------------------- estimator

/// How the estimator sends gaze frames.
enum GazeTx {
    Ipc(Box<Outlet<GazeFrame>>),
    Unix(UnixDatagram),
}

/// What the estimator reports to the driver.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct EstimatorReport {
    /// Gaze frames sent.
    pub sent: u64,
    /// Frames whose acknowledgement did not arrive within a second (ping-pong only).
    pub ack_timeouts: u64,
    /// Seconds from the first to the last frame.
    pub seconds: f64,
}

fn estimator(spec: &Spec) -> Result<()> {
    let _stop = child_setup()?;
    let total = spec.warmup + spec.frames;
    let records = workload::build(spec.users, total, spec.seed)?;
    let names = ServiceNames::new(&spec.prefix)?;
    let node: IpcNode = transport::node(&format!("bench-estimator-{}", std::process::id()))?;
    let connect = Duration::from_secs(30);
    let mut gaze = if spec.path.is_unix() {
        let sock = UnixDatagram::unbound().context("socket")?;
        let target = if spec.path == PathKind::UnixSocket2hop {
            "relay.sock"
        } else {
            "consumer.sock"
        };
        sock.connect(spec.sock_dir.join(target)).context("connect")?;
        GazeTx::Unix(sock)
    } else {
        let outlet = Outlet::open(&node, names.gaze(), &qos::GAZE, Flow::Lossy)?;
        let wanted = if matches!(spec.path, PathKind::Local | PathKind::RawRelay1hopCtx) {
            2
        } else {
            1
        };
        outlet.wait_for_subscribers(&node, wanted, connect)?;
        GazeTx::Ipc(Box::new(outlet))
    };
    // Context streams and watermarks, only when a calibration service listens.
    let mut context = if spec.path.carries_context() {
        let targets = Outlet::open(&node, names.targets(), &qos::TARGETS, Flow::Lossy)?;
        let speech = Outlet::open(&node, names.speech(), &qos::SPEECH, Flow::Lossy)?;
        let actions = Outlet::open(&node, names.actions(), &qos::ACTIONS, Flow::Lossy)?;
        let clock = Outlet::<Watermark>::open(&node, names.clock(), &qos::CLOCK, Flow::Lossy)?;
        targets.wait_for_subscribers(&node, 1, connect)?;
        speech.wait_for_subscribers(&node, 1, connect)?;
        actions.wait_for_subscribers(&node, 1, connect)?;
        clock.wait_for_subscribers(&node, 1, connect)?;
        Some((targets, speech, actions, clock))
    } else {
        None
    };
    let ack = if spec.ping_pong() {
        let sub: Subscriber<ipc::Service, u64, ()> =
            transport::pub_sub::<u64>(&node, &ack_name(&spec.prefix), &ACK_QOS)?
                .subscriber_builder()
                .create()
                .context("ack subscriber")?;
        let listener = transport::event(&node, &ack_name(&spec.prefix))?
            .listener_builder()
            .create()
            .context("ack listener")?;
        Some((sub, listener))
    } else {
        None
    };
    // Let the service finish creating its ports (the corrected publisher comes last).
    std::thread::sleep(Duration::from_millis(100));

    say("START");
    let start_ns = monotonic_ns();
    let started = Instant::now();
    let t0 = records.first().map_or(0.0, Outgoing::t);
    let scale = spec.rate_hz.map(|r| gazecal_simulator::FPS / r);
    // Paced rows: the warm-up (users calibrating) runs at WARMUP_SPEED× the session clock, the
    // measured part at 1×, so that the measured frames see calibrated users and running refits.
    let t_measured = records
        .iter()
        .filter(|r| matches!(r, Outgoing::Gaze(_)))
        .nth(spec.warmup as usize)
        .map_or(t0, Outgoing::t);
    let offset_s = |t: f64| {
        if t < t_measured {
            (t - t0) / WARMUP_SPEED
        } else {
            (t_measured - t0) / WARMUP_SPEED + (t - t_measured)
        }
    };
    let (mut sequence, mut acked, mut ack_timeouts) = (0u64, 0u64, 0u64);
    let mut current = t0;
    for record in &records {
        let t = record.t();
        if let Some(scale) = scale {
            let due = start_ns + (offset_s(t) * scale * 1e9) as u64;
            let now = monotonic_ns();
            if due > now {
                std::thread::sleep(Duration::from_nanos(due - now));
            }
        }
        if let Some((_, _, _, clock)) = &mut context {
            if t > current {
                for stream in [StreamCode::Speech, StreamCode::Actions, StreamCode::Targets] {
                    let mark = Watermark {
                        t: current,
                        source_timestamp_ns: monotonic_ns(),
                        stream: stream.code(),
                        reserved: 0,
                    };
                    clock.send(&node, || mark)?;
                }
            }
        }
        current = t;
        match *record {
            Outgoing::Gaze(mut frame) => {
                sequence += 1;
                if sequence == spec.warmup + 1 {
                    // the driver starts the service's CPU count here
                    say("MEASURE");
                }
                frame.sequence = sequence;
                match &mut gaze {
                    GazeTx::Ipc(outlet) => {
                        outlet.send(&node, || {
                            frame.source_timestamp_ns = monotonic_ns();
                            frame
                        })?;
                    }
                    GazeTx::Unix(sock) => {
                        frame.source_timestamp_ns = monotonic_ns();
                        if let Err(e) = sock.send(frame.as_bytes()) {
                            // The consumer (or relay) is gone; stop early.
                            return Err(e).context("send");
                        }
                    }
                }
                if let Some((sub, listener)) = &ack {
                    let wait_start = Instant::now();
                    'ack: loop {
                        while let Some(s) = sub.receive().context("ack receive")? {
                            acked = acked.max(*s);
                        }
                        if acked >= sequence {
                            break 'ack;
                        }
                        let Some(left) = ACK_TIMEOUT
                            .checked_sub(wait_start.elapsed())
                            .filter(|d| !d.is_zero())
                        else {
                            ack_timeouts += 1;
                            break 'ack;
                        };
                        timed_wait(listener, left).context("ack wait")?;
                    }
                }
            }
            Outgoing::Target(p) => {
                if let Some((targets, ..)) = &mut context {
                    targets.send(&node, || p)?;
                }
            }
            Outgoing::Speech(p) => {
                if let Some((_, speech, ..)) = &mut context {
                    speech.send(&node, || p)?;
                }
            }
            Outgoing::Action(p) => {
                if let Some((_, _, actions, _)) = &mut context {
                    actions.send(&node, || p)?;
                }
            }
        }
    }
    let report = EstimatorReport {
        sent: sequence,
        ack_timeouts,
        seconds: started.elapsed().as_secs_f64(),
    };
    say(&format!("END {}", serde_json::to_string(&report)?));
    // Keep the publishers (and their data segments) alive until the consumer has read the tail.
    std::thread::sleep(Duration::from_millis(300));
    Ok(())
}
