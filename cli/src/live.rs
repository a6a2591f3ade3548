//! What the live subcommands share: the stop flag, child processes of this same binary, the
//! dead-node cleanup, truth from a recording, and the per-user live table.

use anyhow::{bail, Context, Result};
use gazecal_clients::clock::monotonic_ns;
use gazecal_clients::consumer::{CorrectedStream, Wake};
use gazecal_clients::replay::Launcher;
use gazecal_engine::geometry::{angular_distance, Angles};
use gazecal_engine::vfoa::{estimate_vfoa, DEFAULT_VFOA_THRESHOLD};
use gazecal_engine::{angles, Vfoa};
use gazecal_eval::data::{collect_recording, FrameTable};
use gazecal_ipc_types::{CorrectedGaze, ServiceNames, VfoaKind};
use std::collections::{BTreeMap, HashMap, VecDeque};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Child, Command};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, OnceLock};
use std::time::{Duration, Instant};

/// Set by Ctrl-C / SIGTERM. The handler is installed on first use.
pub fn stop_flag() -> Result<Arc<AtomicBool>> {
    static FLAG: OnceLock<Arc<AtomicBool>> = OnceLock::new();
    if let Some(flag) = FLAG.get() {
        return Ok(Arc::clone(flag));
    }
    let flag = Arc::new(AtomicBool::new(false));
    let handler = Arc::clone(&flag);
    ctrlc::set_handler(move || handler.store(true, Ordering::Relaxed))
        .context("cannot install the Ctrl-C / SIGTERM handler")?;
    Ok(Arc::clone(FLAG.get_or_init(|| flag)))
}

/// This executable: every process the command line starts is `gazecal <subcommand>`.
pub fn exe() -> Result<PathBuf> {
    std::env::current_exe().context("cannot find the gazecal executable (current_exe)")
}

static LOG: OnceLock<String> = OnceLock::new();

/// Remembers the `--log` filter, which the child processes get too.
pub fn set_log_filter(filter: &str) {
    let _ = LOG.set(filter.to_owned());
}

/// `--log <filter>`, as given to this process, for a child's command line.
pub fn log_args() -> Vec<String> {
    vec![
        "--log".into(),
        LOG.get().map_or("info", String::as_str).to_owned(),
    ]
}

/// `gazecal --log <filter> publish --role <role>` as the publishers' launcher.
pub fn launcher() -> Result<Launcher> {
    let mut args = log_args();
    args.push("publish".into());
    Ok(Launcher {
        program: exe()?,
        args,
    })
}

/// What [`next_or_stop`] got.
pub enum Next {
    /// A corrected frame.
    Sample(CorrectedGaze),
    /// Nothing within the timeout.
    Idle,
    /// Ctrl-C / SIGTERM.
    Stop,
}

/// The next corrected frame within `timeout`, or [`Next::Stop`] once `stop` is set. A wait cut
/// short by the signal (iceoryx2 reports it as an error) counts as a stop when the flag
/// follows within 200 ms (the Ctrl-C handler runs on its own thread).
pub fn next_or_stop(stream: &mut CorrectedStream, stop: &AtomicBool, timeout: Duration) -> Result<Next> {
    if stop.load(Ordering::Relaxed) {
        return Ok(Next::Stop);
    }
    match stream.next(timeout) {
        Ok(Some(sample)) => Ok(Next::Sample(sample)),
        Ok(None) => Ok(Next::Idle),
        Err(e) => {
            let started = Instant::now();
            while started.elapsed() < Duration::from_millis(200) {
                if stop.load(Ordering::Relaxed) {
                    return Ok(Next::Stop);
                }
                std::thread::sleep(Duration::from_millis(5));
            }
            Err(e)
        }
    }
}

/// Removes the shared-memory resources of iceoryx2 nodes whose process died (a crashed or
/// killed earlier run).
pub fn cleanup_dead_nodes() -> Result<()> {
    let node = gazecal_clients::transport::node(&format!("gazecal-cleanup-{}", std::process::id()))?;
    let state = node.try_cleanup_dead_nodes();
    if state.cleanups > 0 || state.failed_cleanups > 0 {
        tracing::info!(
            cleaned = state.cleanups,
            failed = state.failed_cleanups,
            "stale iceoryx2 nodes of earlier runs removed"
        );
    }
    Ok(())
}

/// The wake policy of a consumer, on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum WakeArg {
    /// Block on the stream's event service (no idle CPU, ~35 µs per cross-core wake-up).
    Blocking,
    /// Busy-poll (~1 µs, one core busy).
    Spinning,
    /// Spin 200 µs after each sample, then block.
    Hybrid,
}

impl WakeArg {
    /// The consumer's policy.
    pub fn wake(self) -> Wake {
        match self {
            WakeArg::Blocking => Wake::Blocking,
            WakeArg::Spinning => Wake::Spinning,
            WakeArg::Hybrid => Wake::Hybrid {
                spin: Duration::from_micros(200),
            },
        }
    }
}

/// `gazecal serve` as a child process; stopped with SIGINT (then SIGKILL after 10 s) by
/// [`ServiceChild::stop`] or on drop.
pub struct ServiceChild {
    child: Option<Child>,
}

impl ServiceChild {
    /// Starts `gazecal serve --prefix <prefix> <args>` and waits (≤ 20 s, or until `stop`)
    /// until it has created all its services. Readiness is the params event service, the last
    /// one the service creates: a consumer or publisher that opened an event service before
    /// the service would create it with iceoryx2's default limits, which the service then
    /// refuses to open (`DoesNotSupportRequestedAmountOfNotifiers`).
    pub fn start(prefix: &str, args: &[&str], stop: &AtomicBool) -> Result<ServiceChild> {
        let names = ServiceNames::new(prefix).with_context(|| format!("prefix {prefix:?}"))?;
        let child = Command::new(exe()?)
            .arg("serve")
            .args(["--prefix", prefix])
            .args(args)
            .spawn()
            .context("cannot start `gazecal serve`")?;
        let mut service = ServiceChild { child: Some(child) };
        let started = Instant::now();
        loop {
            if gazecal_clients::transport::exists(names.params(), iceoryx2::prelude::MessagingPattern::Event)?
            {
                return Ok(service);
            }
            if let Some(status) = service.child.as_mut().and_then(|c| c.try_wait().ok().flatten()) {
                service.child = None;
                bail!("`gazecal serve` exited before it was ready: {status}");
            }
            if stop.load(Ordering::Relaxed) {
                bail!("interrupted while the service was starting");
            }
            if started.elapsed() > Duration::from_secs(20) {
                bail!("`gazecal serve` did not come up within 20 s");
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Fails when the service has exited (it should run until stopped).
    pub fn check_running(&mut self) -> Result<()> {
        if let Some(child) = self.child.as_mut() {
            if let Some(status) = child.try_wait().context("cannot wait for the service")? {
                self.child = None;
                bail!("`gazecal serve` exited unexpectedly: {status}");
            }
        }
        Ok(())
    }

    /// Sends SIGINT and waits for the exit; true when the service stopped cleanly.
    pub fn stop(&mut self) -> Result<bool> {
        let Some(mut child) = self.child.take() else {
            return Ok(true);
        };
        if child.try_wait().ok().flatten().is_none() {
            // SAFETY: sends a signal to our own child process, which has not been reaped.
            unsafe { libc::kill(child.id() as i32, libc::SIGINT) };
        }
        let started = Instant::now();
        loop {
            if let Some(status) = child.try_wait().context("cannot wait for the service")? {
                return Ok(status.success());
            }
            if started.elapsed() > Duration::from_secs(10) {
                tracing::warn!("the service did not stop within 10 s of SIGINT; killing it");
                let _ = child.kill();
                let _ = child.wait();
                return Ok(false);
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

impl Drop for ServiceChild {
    fn drop(&mut self) {
        let _ = self.stop();
    }
}

/// Truth of a recording: per user, its frames with annotation and the targets as seen
/// (`gazecal eval`'s own data collection), looked up by (user, t).
pub struct Truth {
    users: HashMap<String, FrameTable>,
}

impl Truth {
    /// Reads the whole recording once.
    pub fn load(path: &Path) -> Result<Truth> {
        let users = collect_recording(path, 30.0, Default::default(), 0)
            .with_context(|| format!("cannot read truth from {}", path.display()))?;
        Ok(Truth {
            users: users.into_iter().map(|u| (u.name, u.frames)).collect(),
        })
    }

    /// Gaze frames of the recording, all users.
    pub fn frames(&self) -> usize {
        self.users.values().map(FrameTable::len).sum()
    }

    /// Scores one served frame: `None` when the frame is unknown, a blink or unannotated.
    fn score(&self, user: &str, t: f64, raw: Angles, corrected: Angles) -> Option<Scored> {
        let table = self.users.get(user)?;
        let i = table.index_of(t)?;
        if table.blink[i] {
            return None;
        }
        let views = table.views(i);
        let annotation = table.annotation(i);
        let vfoa = annotation.vfoa?;
        let truth = match vfoa {
            Vfoa::Target(id) => annotation
                .gaze
                .or_else(|| views.iter().find(|v| v.id == id).map(|v| v.direction)),
            Vfoa::Aversion => None,
        };
        let hit = |g| estimate_vfoa(g, views, DEFAULT_VFOA_THRESHOLD) == vfoa;
        let (t0, t1) = (table.t[0], table.t[table.len() - 1]);
        Some(Scored {
            err: truth.map(|d| {
                (
                    angular_distance(raw, d).to_degrees(),
                    angular_distance(corrected, d).to_degrees(),
                )
            }),
            vfoa: (hit(raw), hit(corrected)),
            second_half: t >= 0.5 * (t0 + t1),
        })
    }
}

struct Scored {
    /// Angular error (raw, corrected) in degrees, when the truth has a direction.
    err: Option<(f64, f64)>,
    /// VFOA right (raw, corrected).
    vfoa: (bool, bool),
    second_half: bool,
}

/// Frames of the recent window shown in the live table (5 s at 30 Hz).
const WINDOW: usize = 150;

#[derive(Default)]
struct Sums {
    raw_err: f64,
    cal_err: f64,
    err_n: u64,
    raw_hit: u64,
    cal_hit: u64,
    vfoa_n: u64,
}

impl Sums {
    fn add(&mut self, s: &Scored) {
        if let Some((r, c)) = s.err {
            self.raw_err += r;
            self.cal_err += c;
            self.err_n += 1;
        }
        self.vfoa_n += 1;
        self.raw_hit += u64::from(s.vfoa.0);
        self.cal_hit += u64::from(s.vfoa.1);
    }
}

#[derive(Default)]
struct UserRow {
    frames: u64,
    calibrated_frames: u64,
    first_calibrated_t: Option<f64>,
    last: Option<CorrectedGaze>,
    /// Recent (publish − source, receipt − source), ns.
    recent_latency: VecDeque<(u64, u64)>,
    /// Recent (raw, corrected) errors, degrees.
    recent_err: VecDeque<(f64, f64)>,
    /// Second half of the session, calibrated frames.
    late: Sums,
}

/// The live per-user table and the end-of-run statistics.
pub struct Board {
    truth: Option<Truth>,
    users: BTreeMap<String, UserRow>,
    /// Every frame's receipt − source latency, ns (the summary's percentiles).
    e2e: Vec<u64>,
    /// Every frame's service publish − source latency, ns.
    service: Vec<u64>,
    started: Instant,
}

impl Board {
    /// An empty board, scoring against `truth` when given.
    pub fn new(truth: Option<Truth>) -> Board {
        Board {
            truth,
            users: BTreeMap::new(),
            e2e: Vec::new(),
            service: Vec::new(),
            started: Instant::now(),
        }
    }

    /// Frames received so far, all users.
    pub fn received(&self) -> usize {
        self.e2e.len()
    }

    /// Takes in one served frame received at `receipt_ns` (`CLOCK_MONOTONIC`).
    pub fn add(&mut self, sample: &CorrectedGaze, receipt_ns: u64) {
        let name = sample.user.to_string();
        let e2e = receipt_ns.saturating_sub(sample.source_timestamp_ns);
        let service = sample.publish_ns.saturating_sub(sample.source_timestamp_ns);
        self.e2e.push(e2e);
        self.service.push(service);
        let scored = self.truth.as_ref().and_then(|truth| {
            let raw = angles(sample.raw_gaze[0], sample.raw_gaze[1]);
            let corrected = angles(sample.corrected[0], sample.corrected[1]);
            truth.score(&name, sample.t, raw, corrected)
        });
        let row = self.users.entry(name).or_default();
        row.frames += 1;
        if sample.is_calibrated() {
            row.calibrated_frames += 1;
            row.first_calibrated_t.get_or_insert(sample.t);
        }
        row.last = Some(*sample);
        row.recent_latency.push_back((service, e2e));
        if row.recent_latency.len() > 2 * WINDOW {
            row.recent_latency.pop_front();
        }
        if let Some(s) = scored {
            if let Some(e) = s.err {
                row.recent_err.push_back(e);
                if row.recent_err.len() > WINDOW {
                    row.recent_err.pop_front();
                }
            }
            if s.second_half && sample.is_calibrated() {
                row.late.add(&s);
            }
        }
    }

    /// The live table, one line per user.
    pub fn table(&self) -> String {
        let mut out = String::new();
        let truth = self.truth.is_some();
        let _ = write!(
            out,
            "{:<10} {:>4} {:<18} {:>5} {:<10} {:>6} {:>15} {:>15}",
            "user", "cal", "model", "n", "vfoa", "frames", "svc µs p50/p99", "here µs p50/p99"
        );
        if truth {
            let _ = write!(out, " {:>16}", "err° raw→cal 5s");
        }
        out.push('\n');
        for (name, row) in &self.users {
            let Some(last) = &row.last else { continue };
            let model = last.model().map_or("?", |m| m.name());
            let vfoa = match last.vfoa_kind() {
                Ok(VfoaKind::Target) => last.vfoa_target.to_string(),
                Ok(VfoaKind::Aversion) => "aversion".into(),
                _ => "-".into(),
            };
            let mut svc: Vec<u64> = row.recent_latency.iter().map(|l| l.0).collect();
            let mut here: Vec<u64> = row.recent_latency.iter().map(|l| l.1).collect();
            svc.sort_unstable();
            here.sort_unstable();
            let pair = |v: &[u64]| format!("{:.0}/{:.0}", us(percentile(v, 0.5)), us(percentile(v, 0.99)));
            let _ = write!(
                out,
                "{:<10} {:>4} {:<18} {:>5} {:<10} {:>6} {:>15} {:>15}",
                name,
                if last.is_calibrated() { "yes" } else { "no" },
                model,
                last.sample_count,
                vfoa,
                row.frames,
                pair(&svc),
                pair(&here)
            );
            if truth {
                let n = row.recent_err.len().max(1) as f64;
                let (r, c) = row
                    .recent_err
                    .iter()
                    .fold((0.0, 0.0), |(r, c), e| (r + e.0, c + e.1));
                let cell = if row.recent_err.is_empty() {
                    "-".to_string()
                } else {
                    format!("{:.1} → {:.1}", r / n, c / n)
                };
                let _ = write!(out, " {cell:>16}");
            }
            out.push('\n');
        }
        if self.users.is_empty() {
            out.push_str("(no corrected gaze yet)\n");
        }
        out
    }

    /// The end-of-run summary: per-user errors and VFOA accuracy (second half of the
    /// session, calibrated frames), then latency percentiles.
    pub fn summary(&self) -> String {
        let mut out = String::new();
        let _ = writeln!(
            out,
            "received {} corrected frames in {:.1} s",
            self.received(),
            self.started.elapsed().as_secs_f64()
        );
        if let Some(truth) = &self.truth {
            let _ = writeln!(out, "recording has {} gaze frames", truth.frames());
            let _ = writeln!(
                out,
                "\nAccuracy against the truth — second half of the session, calibrated frames:"
            );
            let _ = writeln!(
                out,
                "{:<10} {:<18} {:>8} {:>9} {:>9} {:>9} {:>9} {:>9} {:>10}",
                "user",
                "model",
                "frames",
                "calib@s",
                "raw err°",
                "cal err°",
                "raw vfoa",
                "cal vfoa",
                "scored"
            );
            let mut all = Sums::default();
            for (name, row) in &self.users {
                let s = &row.late;
                let model = row
                    .last
                    .as_ref()
                    .and_then(|l| l.model().ok())
                    .map_or("?", |m| m.name());
                let at = row.first_calibrated_t.map_or("-".into(), |t| format!("{t:.1}"));
                let _ = writeln!(
                    out,
                    "{:<10} {:<18} {:>8} {:>9} {:>9} {:>9} {:>9} {:>9} {:>10}",
                    name,
                    model,
                    row.frames,
                    at,
                    mean(s.raw_err, s.err_n),
                    mean(s.cal_err, s.err_n),
                    mean(s.raw_hit as f64 * 100.0, s.vfoa_n) + "%",
                    mean(s.cal_hit as f64 * 100.0, s.vfoa_n) + "%",
                    s.vfoa_n
                );
                all.raw_err += s.raw_err;
                all.cal_err += s.cal_err;
                all.err_n += s.err_n;
                all.raw_hit += s.raw_hit;
                all.cal_hit += s.cal_hit;
                all.vfoa_n += s.vfoa_n;
            }
            let _ = writeln!(
                out,
                "{:<10} {:<18} {:>8} {:>9} {:>9} {:>9} {:>9} {:>9} {:>10}",
                "all",
                "",
                self.received(),
                "",
                mean(all.raw_err, all.err_n),
                mean(all.cal_err, all.err_n),
                mean(all.raw_hit as f64 * 100.0, all.vfoa_n) + "%",
                mean(all.cal_hit as f64 * 100.0, all.vfoa_n) + "%",
                all.vfoa_n
            );
            if all.err_n > 0 {
                let (r, c) = (all.raw_err / all.err_n as f64, all.cal_err / all.err_n as f64);
                let _ = writeln!(
                    out,
                    "calibrated error {c:.2}° vs raw {r:.2}° ({:+.0}%)",
                    100.0 * (c - r) / r
                );
            } else {
                let _ = writeln!(out, "calibrated error: no calibrated frame in the second half");
            }
        }
        let _ = writeln!(out, "\nLatency, µs (all frames):");
        let _ = writeln!(
            out,
            "{:<40} {:>8} {:>8} {:>8} {:>8}",
            "", "p50", "p99", "p99.9", "max"
        );
        for (label, values) in [
            ("estimator publish → receipt here", &self.e2e),
            ("estimator publish → service publish", &self.service),
        ] {
            let mut v = values.clone();
            v.sort_unstable();
            let _ = writeln!(
                out,
                "{:<40} {:>8.1} {:>8.1} {:>8.1} {:>8.1}",
                label,
                us(percentile(&v, 0.5)),
                us(percentile(&v, 0.99)),
                us(percentile(&v, 0.999)),
                us(v.last().copied().unwrap_or(0))
            );
        }
        out
    }
}

fn mean(sum: f64, n: u64) -> String {
    if n == 0 {
        "-".into()
    } else {
        format!("{:.2}", sum / n as f64)
    }
}

fn us(ns: u64) -> f64 {
    ns as f64 / 1000.0
}

/// The `q` quantile (nearest rank) of sorted values; 0 when empty.
pub fn percentile(sorted: &[u64], q: f64) -> u64 {
    if sorted.is_empty() {
        return 0;
    }
    let rank = (q * sorted.len() as f64).ceil() as usize;
    sorted[rank.clamp(1, sorted.len()) - 1]
}

/// Redraws the table about twice a second: on a terminal with ANSI clear + home, otherwise
/// (a pipe, a test) as plain text every `plain_every`.
pub struct Redraw {
    last: Option<Instant>,
    tty: bool,
    plain_every: Duration,
}

impl Redraw {
    /// A redraw schedule for stdout.
    pub fn new(plain_every: Duration) -> Redraw {
        use std::io::IsTerminal;
        Redraw {
            last: None,
            tty: std::io::stdout().is_terminal(),
            plain_every,
        }
    }

    /// Prints `title` and the board's table if it is time.
    pub fn tick(&mut self, title: &str, board: &Board) {
        let every = if self.tty {
            Duration::from_millis(500)
        } else {
            self.plain_every
        };
        if self.last.is_some_and(|l| l.elapsed() < every) {
            return;
        }
        self.last = Some(Instant::now());
        if self.tty {
            print!("\x1b[2J\x1b[H{title}\n\n{}", board.table());
        } else {
            print!("{title}\n{}\n", board.table());
        }
        use std::io::Write;
        let _ = std::io::stdout().flush();
    }
}

/// Now, on the clock the payloads' timestamps use.
pub fn now_ns() -> u64 {
    monotonic_ns()
}
