//! The command line and run loop shared by the three publisher processes.
//!
//! Each process streams the recording once, converts the records of its [`Role`] to payloads,
//! validates them, waits until each is due on the session clock ([`Pacer`]), and sends it on
//! its [`Outlet`]. Records of other roles and `truth` records are skipped silently. A record
//! whose payload fails conversion or `validate()` is reported with its file line and skipped
//! (`--strict`: the process stops with an error instead). A recording read error (syntax,
//! order, ...) ends the process with an error, as the reader cannot continue past it.
//!
//! Session clock: the file's first record (of any type, so the same in every process) is due
//! at `--start-at-ns` (default: when the process is ready to send), later records at
//! `start + (t − t_first) / speed`.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{bail, Context, Result};
use clap::Args;
use gazecal_ipc_types::{
    qos, ActionEvent, GazeFrame, ServiceNames, SpeechEvent, StreamCode, TargetUpdate, Watermark,
    DEFAULT_PREFIX,
};
use gazecal_recording::{Record, RecordingReader};
use tracing::{info, warn};

use crate::clock::{monotonic_ns, Pacer};
use crate::convert::{to_payload, Outgoing};
use crate::outlet::{Flow, Outlet};
use crate::speakers::SpeakerRepeat;
use crate::transport::{self, IpcNode};

/// Which streams a publisher process sends (on a command line: `estimator`, `scene`, `context`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, clap::ValueEnum)]
pub enum Role {
    /// `gaze` records → `<prefix>/v1/gaze` (binary `gazecal-estimator`).
    Estimator,
    /// `target`, `target_gone` → `<prefix>/v1/targets` (binary `gazecal-scene`).
    Scene,
    /// `speech` → `<prefix>/v1/speech`, `action` → `<prefix>/v1/actions` (binary `gazecal-context`).
    Context,
}

impl Role {
    /// All roles, in the order replay starts them.
    pub const ALL: [Role; 3] = [Role::Estimator, Role::Scene, Role::Context];

    /// The binary that plays this role.
    pub fn binary(self) -> &'static str {
        match self {
            Role::Estimator => "gazecal-estimator",
            Role::Scene => "gazecal-scene",
            Role::Context => "gazecal-context",
        }
    }

    /// The role's command-line name: `estimator`, `scene` or `context`.
    pub fn name(self) -> &'static str {
        match self {
            Role::Estimator => "estimator",
            Role::Scene => "scene",
            Role::Context => "context",
        }
    }

    /// True when this role publishes `record`'s type.
    pub fn publishes(self, record: &Record) -> bool {
        matches!(
            (self, record),
            (Role::Estimator, Record::Gaze { .. })
                | (Role::Scene, Record::Target { .. } | Record::TargetGone { .. })
                | (Role::Context, Record::Speech { .. } | Record::Action { .. })
        )
    }
}

fn parse_speed(s: &str) -> Result<f64, String> {
    let v: f64 = s.parse().map_err(|e| format!("{s:?} is not a number: {e}"))?;
    if v.is_finite() && v >= 0.0 {
        Ok(v)
    } else {
        Err(format!("{s:?}: the speed must be a finite number ≥ 0"))
    }
}

/// Command-line options of every publisher process.
#[derive(Debug, Clone, Args)]
pub struct PublisherArgs {
    /// Session recording to replay (session-recording-v1; .jsonl or .jsonl.gz), streamed.
    #[arg(long, value_name = "FILE")]
    pub recording: PathBuf,

    /// Replay speed: 1 = real time by the session clock, 2 = twice as fast, 0 = as fast as the
    /// slowest subscriber reads (flow-controlled, nothing is dropped).
    #[arg(long, default_value_t = 1.0, value_parser = parse_speed, value_name = "X")]
    pub speed: f64,

    /// Service-name prefix of the deployment (services are `<prefix>/v1/<stream>`).
    #[arg(long, default_value = DEFAULT_PREFIX, value_name = "P")]
    pub prefix: String,

    /// CLOCK_MONOTONIC instant (ns) at which the file's first record is due; give the same value
    /// to the three processes so that their session clocks line up. Default: when ready.
    #[arg(long, value_name = "N")]
    pub start_at_ns: Option<u64>,

    /// Before the first sample, wait until each stream has at least N subscribers (e.g. 1: the
    /// calibration service), so that nothing is lost at the start.
    #[arg(long, default_value_t = 0, value_name = "N")]
    pub wait_subscribers: usize,

    /// Give up waiting for subscribers after this long (then send anyway, with a warning).
    #[arg(long, default_value_t = 5000, value_name = "MS")]
    pub wait_timeout_ms: u64,

    /// Keep the node alive this long after the last sample so subscribers can read it (a
    /// publisher's unread samples vanish when it exits). With --speed 0 the process first waits
    /// until every subscriber has read everything (up to --stall-timeout-ms).
    #[arg(long, default_value_t = 200, value_name = "MS")]
    pub end_linger_ms: u64,

    /// With --speed 0: samples in flight per stream (default: half the stream's subscriber
    /// buffer, e.g. 128 gaze frames).
    #[arg(long, value_name = "N")]
    pub window: Option<usize>,

    /// With --speed 0: fail when no subscriber has read a sample for this long (and stop waiting
    /// for the last samples to be read at the end).
    #[arg(long, default_value_t = 10_000, value_name = "MS")]
    pub stall_timeout_ms: u64,

    /// Stop with an error at the first record that fails validation (default: report it with
    /// its line and skip it).
    #[arg(long)]
    pub strict: bool,

    /// Skip records already more than MS late by the session clock instead of sending them in
    /// a burst: a publisher restarted mid-session with the original --start-at-ns then carries
    /// on with the present, as a restarted sensor would (paced replays only).
    #[arg(long, value_name = "MS")]
    pub skip_late_ms: Option<u64>,

    /// Context publisher: while someone speaks, send "still speaking" every MS, so that a
    /// service started or restarted mid-turn learns who speaks within MS instead of at the
    /// next change (a service that knows ignores it). 0: never. Paced replays only.
    #[arg(long, default_value_t = 1000, value_name = "MS")]
    pub repeat_speakers_ms: u64,
}

/// What a publisher process did.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Summary {
    /// Samples sent, all streams.
    pub sent: u64,
    /// Records of this role skipped because their payload failed conversion or validation.
    pub invalid: u64,
    /// Records of other roles (and `truth` records), not published by this process.
    pub ignored: u64,
    /// Own records skipped because they were already late (`--skip-late-ms`).
    pub skipped_late: u64,
    /// "Still speaking" repeats sent (`--repeat-speakers-ms`).
    pub repeated: u64,
}

struct Outlets {
    gaze: Option<Outlet<GazeFrame>>,
    targets: Option<Outlet<TargetUpdate>>,
    speech: Option<Outlet<SpeechEvent>>,
    actions: Option<Outlet<ActionEvent>>,
    /// Watermarks of this process's streams (see [`Outlets::mark`]).
    clock: Option<Outlet<Watermark>>,
    /// The streams this process publishes, for its watermarks.
    streams: &'static [StreamCode],
    /// Who speaks, per the recording's speech records (sent or skipped
    /// late), repeated while they speak (see [`Outlets::wait_until`]).
    speakers: SpeakerRepeat,
}

impl Outlets {
    fn open(node: &IpcNode, role: Role, names: &ServiceNames, args: &PublisherArgs) -> Result<Outlets> {
        fn one<T: core::fmt::Debug + Copy + iceoryx2::prelude::ZeroCopySend + 'static>(
            node: &IpcNode,
            name: &str,
            qos: &qos::PubSub,
            args: &PublisherArgs,
        ) -> Result<Option<Outlet<T>>> {
            let flow = if args.speed == 0.0 {
                Flow::Window(args.window.unwrap_or(qos.subscriber_buffer / 2))
            } else {
                Flow::Lossy
            };
            let mut outlet = Outlet::open(node, name, qos, flow)?;
            outlet.set_stall_timeout(Duration::from_millis(args.stall_timeout_ms));
            Ok(Some(outlet))
        }
        let mut outlets = Outlets {
            gaze: None,
            targets: None,
            speech: None,
            actions: None,
            clock: None,
            speakers: SpeakerRepeat::new(match (role, args.speed == 0.0) {
                (Role::Context, false) => args.repeat_speakers_ms.saturating_mul(1_000_000),
                _ => 0,
            }),
            streams: match role {
                Role::Estimator => &[StreamCode::Gaze],
                Role::Scene => &[StreamCode::Targets],
                Role::Context => &[StreamCode::Speech, StreamCode::Actions],
            },
        };
        // Watermarks are never worth waiting for: a lost one only makes the
        // service wait out its alignment lag.
        let mut clock = Outlet::open(node, names.clock(), &qos::CLOCK, Flow::Lossy)?;
        clock.set_stall_timeout(Duration::from_millis(args.stall_timeout_ms));
        outlets.clock = Some(clock);
        match role {
            Role::Estimator => outlets.gaze = one(node, names.gaze(), &qos::GAZE, args)?,
            Role::Scene => outlets.targets = one(node, names.targets(), &qos::TARGETS, args)?,
            Role::Context => {
                outlets.speech = one(node, names.speech(), &qos::SPEECH, args)?;
                outlets.actions = one(node, names.actions(), &qos::ACTIONS, args)?;
            }
        }
        Ok(outlets)
    }

    fn wait_for_subscribers(&self, node: &IpcNode, n: usize, timeout: Duration) -> Result<()> {
        if let Some(o) = &self.gaze {
            o.wait_for_subscribers(node, n, timeout)?;
        }
        if let Some(o) = &self.targets {
            o.wait_for_subscribers(node, n, timeout)?;
        }
        if let Some(o) = &self.speech {
            o.wait_for_subscribers(node, n, timeout)?;
        }
        if let Some(o) = &self.actions {
            o.wait_for_subscribers(node, n, timeout)?;
        }
        Ok(())
    }

    /// Follows an own record skipped as late: who speaks is the recording's
    /// state, sent or not.
    fn skipped(&mut self, payload: &Outgoing) {
        if let (Outgoing::Speech(event), Some(_)) = (payload, &self.speech) {
            self.speakers.observe(event);
        }
    }

    /// True while someone speaks whose repeats are due now and then.
    fn repeating(&self) -> bool {
        self.speech.is_some() && !self.speakers.speakers().is_empty()
    }

    /// Waits until session time `t` is due, this process's streams marked
    /// complete up to `marked`; returns the "still speaking" repeats sent.
    /// Meanwhile it repeats the watermark as a heartbeat — a silent stream
    /// stays known to be alive (and complete up to its mark), so the service
    /// keeps waiting for its next record instead of giving up on it after
    /// its alignment lag — and sends the repeats that are due
    /// ([`SpeakerRepeat`]).
    fn wait_until(&mut self, node: &IpcNode, pacer: &Pacer, t: f64, marked: Option<f64>) -> Result<u64> {
        let mut repeated = 0;
        loop {
            let wait = pacer.wait_for(t);
            if let Some(speech) = &mut self.speech {
                // Stamped with the present, but after what this stream has
                // marked complete (marks run ahead: the file says nothing of
                // ours comes before the next record) and not after `t`, so
                // the stream stays in time order and true to its marks.
                let now = monotonic_ns();
                let stamp = pacer
                    .session_time(now)
                    .max(marked.map_or(f64::NEG_INFINITY, f64::next_up))
                    .min(t);
                for event in self.speakers.due(now, stamp) {
                    speech.send(node, || event)?;
                    repeated += 1;
                }
            }
            if wait.is_zero() {
                return Ok(repeated);
            }
            node.wait(wait.min(HEARTBEAT)).context("interrupted")?;
            if let (true, Some(m)) = (wait > HEARTBEAT, marked) {
                self.mark(node, m)?;
            }
        }
    }

    /// Sends `payload` if this process publishes its stream; `Ok(false)` if not.
    fn send(&mut self, node: &IpcNode, payload: Outgoing, sequence: &mut u64) -> Result<bool> {
        match payload {
            Outgoing::Gaze(frame) => {
                let Some(o) = &mut self.gaze else { return Ok(false) };
                *sequence += 1;
                let seq = *sequence;
                o.send(node, || GazeFrame {
                    sequence: seq,
                    source_timestamp_ns: monotonic_ns(),
                    ..frame
                })?;
            }
            Outgoing::Target(p) => match &mut self.targets {
                Some(o) => drop(o.send(node, || p)?),
                None => return Ok(false),
            },
            Outgoing::Speech(p) => match &mut self.speech {
                Some(o) => {
                    self.speakers.observe(&p);
                    o.send(node, || p)?;
                }
                None => return Ok(false),
            },
            Outgoing::Action(p) => match &mut self.actions {
                Some(o) => drop(o.send(node, || p)?),
                None => return Ok(false),
            },
        }
        Ok(true)
    }

    /// Publishes, for each stream of this process, that everything up to
    /// session time `t` has been sent. Sent after the samples it covers, on
    /// its own service, so the service must read watermarks before the
    /// streams they cover (it does).
    fn mark(&mut self, node: &IpcNode, t: f64) -> Result<()> {
        let Some(clock) = &mut self.clock else {
            return Ok(());
        };
        for stream in self.streams {
            let mark = Watermark {
                t,
                source_timestamp_ns: monotonic_ns(),
                stream: stream.code(),
                reserved: 0,
            };
            if mark.validate().is_ok() {
                clock.send(node, || mark)?;
            }
        }
        Ok(())
    }

    /// Waits until every subscriber has read every sample (window mode; see
    /// [`Outlet::wait_until_read`]); warns about streams still unread after `timeout`.
    fn wait_until_read(&self, node: &IpcNode, timeout: Duration) -> Result<()> {
        fn one<T: core::fmt::Debug + Copy + iceoryx2::prelude::ZeroCopySend + 'static>(
            outlet: &Option<Outlet<T>>,
            node: &IpcNode,
            timeout: Duration,
        ) -> Result<()> {
            if let Some(o) = outlet {
                if !o.wait_until_read(node, timeout)? {
                    warn!(service = %o.name(), "samples still unread after {timeout:?}; they are lost at exit");
                }
            }
            Ok(())
        }
        one(&self.gaze, node, timeout)?;
        one(&self.targets, node, timeout)?;
        one(&self.speech, node, timeout)?;
        one(&self.actions, node, timeout)
    }

    fn log_summary(&self) {
        self.gaze.iter().for_each(Outlet::log_summary);
        self.targets.iter().for_each(Outlet::log_summary);
        self.speech.iter().for_each(Outlet::log_summary);
        self.actions.iter().for_each(Outlet::log_summary);
    }
}

/// Longest silence of a stream while it waits for its next record's time;
/// well below the service's default alignment lag (0.5 s).
const HEARTBEAT: Duration = Duration::from_millis(100);

/// Replays `args.recording` in the given role until the end of the file; see the module doc.
pub fn run(role: Role, args: &PublisherArgs) -> Result<Summary> {
    let names = ServiceNames::new(&args.prefix).with_context(|| format!("--prefix {:?}", args.prefix))?;
    let mut reader = RecordingReader::open(&args.recording)
        .with_context(|| format!("cannot open recording {}", args.recording.display()))?;
    let file = reader.name().to_owned();
    let node = transport::node(&format!("{}-{}", role.binary(), std::process::id()))?;
    let mut outlets = Outlets::open(&node, role, &names, args)?;
    if args.wait_subscribers > 0 {
        outlets.wait_for_subscribers(
            &node,
            args.wait_subscribers,
            Duration::from_millis(args.wait_timeout_ms),
        )?;
    }

    let mut next = reader.next();
    let mut line = reader.line();
    let t_first = match &next {
        Some(Ok(record)) => record.t(),
        _ => 0.0,
    };
    let pacer = Pacer::new(args.start_at_ns.unwrap_or_else(monotonic_ns), t_first, args.speed);
    info!(
        role = role.binary(),
        recording = %file,
        speed = args.speed,
        prefix = %args.prefix,
        t_first,
        "replay starts"
    );

    let mut summary = Summary::default();
    let mut sequence = 0u64;
    // Watermarks: the file is in time order, so once a record at a later
    // time is read, every record of the earlier times has been read — and
    // this process's own have been sent. Before each own record (which may
    // wait for its time) the stream is marked complete up to the latest
    // such earlier time: a sparse stream then tells at once how far ahead
    // it is silent.
    let (mut current, mut complete, mut marked) = (f64::NEG_INFINITY, None::<f64>, None::<f64>);
    while let Some(item) = next {
        let record = item.context("cannot read the recording")?;
        if record.t() > current {
            complete = (current > f64::NEG_INFINITY).then_some(current);
            current = record.t();
        }
        let payload = match role.publishes(&record) {
            false => Ok(None),
            true => to_payload(&record).and_then(|p| {
                p.iter().try_for_each(Outgoing::validate)?;
                Ok(p)
            }),
        };
        match payload {
            Ok(None) => summary.ignored += 1,
            Ok(Some(payload)) if is_late(&pacer, payload.t(), args.skip_late_ms) => {
                outlets.skipped(&payload);
                summary.skipped_late += 1;
            }
            Ok(Some(payload)) => {
                if let Some(t) = complete.filter(|t| marked.is_none_or(|m| *t > m)) {
                    outlets.mark(&node, t)?;
                    marked = Some(t);
                }
                summary.repeated += outlets.wait_until(&node, &pacer, payload.t(), marked)?;
                if outlets.send(&node, payload, &mut sequence)? {
                    summary.sent += 1;
                }
            }
            Err(e) if args.strict => bail!("{file}:{line}: {} record refused: {e:#}", record.type_name()),
            Err(e) => {
                summary.invalid += 1;
                warn!("{file}:{line}: {} record skipped: {e:#}", record.type_name());
            }
        }
        next = reader.next();
        line = reader.line();
    }

    if current > f64::NEG_INFINITY {
        outlets.mark(&node, current)?;
        // Whoever still speaks at the end of the file speaks until its last
        // instant: their repeats go on until then.
        if outlets.repeating() {
            summary.repeated += outlets.wait_until(&node, &pacer, current, Some(current))?;
        }
    }
    outlets.wait_until_read(&node, Duration::from_millis(args.stall_timeout_ms))?;
    if args.end_linger_ms > 0 {
        // An interrupt here only cuts the linger short.
        node.wait(Duration::from_millis(args.end_linger_ms)).ok();
    }
    outlets.log_summary();
    info!(
        role = role.binary(),
        sent = summary.sent,
        invalid = summary.invalid,
        ignored = summary.ignored,
        skipped_late = summary.skipped_late,
        repeated_speakers = summary.repeated,
        "replay done"
    );
    Ok(summary)
}

/// True when session time `t` was due more than `skip_late_ms` ago (never without the option or
/// when unpaced).
fn is_late(pacer: &Pacer, t: f64, skip_late_ms: Option<u64>) -> bool {
    let Some(ms) = skip_late_ms else { return false };
    !pacer.is_unpaced() && monotonic_ns().saturating_sub(pacer.due_ns(t)) > ms.saturating_mul(1_000_000)
}

/// Logs to stderr through `tracing`, filtered by `RUST_LOG` (default `info`); iceoryx2's own
/// log messages arrive through the same subscriber (`gazecal_ipc_types::log`). A second
/// initialisation (e.g. from a test) keeps the first subscriber.
pub fn init_tracing() {
    gazecal_ipc_types::log::init(
        tracing_subscriber::EnvFilter::try_from_default_env()
            .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
    );
}
