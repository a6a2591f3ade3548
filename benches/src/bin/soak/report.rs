//! Samples, the summary and checks of a run, and their table.

use std::io::{BufRead, Write};
use std::path::Path;
use std::process::ExitStatus;

use anyhow::{Context, Result};
use serde::Serialize;

use gazecal_service::align::STREAMS;

use crate::check::{Checker, Checks};
use crate::process::Memory;
use crate::world::NEW_USERS_UNTIL;
use crate::Options;

/// One sample of the service, taken every second.
#[derive(Debug, Clone, Serialize)]
pub struct Sample {
    /// Session time, seconds since the first frame.
    pub t_s: f64,
    /// Distinct users that have had a visit so far.
    pub users_seen: usize,
    /// Users sending frames now.
    pub present: usize,
    /// Users the service says it serves (control API `ListUsers`: present, plus those who
    /// left less than the idle timeout ago), when it answered.
    pub served: Option<u32>,
    /// The service's memory.
    #[serde(flatten)]
    pub memory: Memory,
    /// Size of the store file and its write-ahead log.
    pub store_bytes: u64,
    /// Gaze frames sent so far.
    pub frames_sent: u64,
    /// Corrected frames read back so far.
    pub corrected_received: u64,
    /// Share of the corrected frames of the last second that were calibrated.
    pub calibrated_share: f64,
    /// Mean calibration-set size of the users of those calibrated frames.
    pub mean_set_size: f64,
    /// The service's user + system CPU seconds since the start of the run.
    pub service_cpu_s: f64,
}

/// The figures of a run (RSS in MiB at fractions of the run, slopes in KiB per minute).
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    /// Wall seconds of the publishing part.
    pub run_s: f64,
    /// RSS one second in, with 40 users joined.
    pub rss_first_mib: f64,
    /// RSS at 25, 50, 75 and 100% of the run.
    pub rss_25_mib: f64,
    /// See `rss_25_mib`.
    pub rss_50_mib: f64,
    /// See `rss_25_mib`.
    pub rss_75_mib: f64,
    /// See `rss_25_mib`.
    pub rss_100_mib: f64,
    /// RSS once every user expired and was parked.
    pub rss_after_all_left_mib: f64,
    /// Highest VmHWM seen.
    pub peak_hwm_mib: f64,
    /// Least-squares slope of RSS over the second half.
    pub rss_slope_second_half_kib_per_min: f64,
    /// The same for anonymous memory.
    pub anon_slope_second_half_kib_per_min: f64,
    /// From 25% of the run to the last new user (75%).
    pub rss_slope_new_users_kib_per_min: f64,
    /// New users per minute in that window.
    pub new_users_per_min: f64,
    /// The RSS slope over the new-user rate there.
    pub rss_per_new_user_kib: Option<f64>,
    /// The last quarter, when only users seen before come back.
    pub rss_slope_returns_only_kib_per_min: f64,
    /// Store size at the end.
    pub store_mib: f64,
    /// The service's CPU over the whole run, % of one core.
    pub service_cpu_percent: f64,
    /// Visits started.
    pub visits: u64,
    /// … of which returns.
    pub returns: u64,
    /// Distinct users.
    pub users_seen: usize,
    /// Gaze frames sent.
    pub frames_sent: u64,
    /// Ticks the publisher sent more than a frame period late.
    pub ticks_late: u64,
    /// The latest a tick was sent, ms.
    pub max_tick_late_ms: f64,
    /// Median and p90 angle between raw gaze and the truth on calibrated frames, degrees.
    pub raw_err_median_deg: Option<f64>,
    /// See `raw_err_median_deg`.
    pub raw_err_p90_deg: Option<f64>,
    /// The same for the corrected gaze.
    pub corrected_err_median_deg: Option<f64>,
    /// See `corrected_err_median_deg`.
    pub corrected_err_p90_deg: Option<f64>,
    /// How the service exited.
    pub service_exit: String,
}

/// Buffers the service allocates once at start: the two rings between its threads, paged in
/// at start (`page_in` in `services/src/lib.rs`), and the alignment queues, filled page by
/// page as records pass through them (a `VecDeque`'s head moves on through the whole
/// buffer): their pages count in RSS only once touched, so RSS rises up to this bound
/// without anything growing — within a minute for the gaze queue, in hours for the target
/// and speech queues.
#[derive(Debug, Clone, Serialize)]
pub struct Preallocated {
    /// Messages in each of the two rings between the service's threads
    /// (`gazecal_service::RING`).
    pub ring_capacity: usize,
    /// Size of one message IPC thread → calibration thread.
    pub inbound_bytes: usize,
    /// Size of one message calibration thread → IPC thread.
    pub outbound_bytes: usize,
    /// Records each of the four alignment queues holds (`align_capacity`).
    pub align_capacity: usize,
    /// Size of one queued record.
    pub item_bytes: usize,
    /// Both rings and the four queues, fully touched.
    pub rings_and_queues_mib: f64,
    /// A weak labeller's frame history (`labels.history_capacity` frames), per user.
    pub labeller_history_kib: f64,
}

/// The service's preallocated buffers, from its types and default configuration.
pub fn preallocated() -> Preallocated {
    use gazecal_service::{calib::Item, messages};
    let config = gazecal_service::ServiceConfig::default();
    let ring_capacity = gazecal_service::RING;
    let (inbound_bytes, outbound_bytes) = (
        std::mem::size_of::<messages::Inbound>(),
        std::mem::size_of::<messages::Outbound>(),
    );
    let item_bytes = std::mem::size_of::<Item>();
    let bytes =
        ring_capacity * (inbound_bytes + outbound_bytes) + STREAMS * config.align_capacity * item_bytes;
    Preallocated {
        ring_capacity,
        inbound_bytes,
        outbound_bytes,
        align_capacity: config.align_capacity,
        item_bytes,
        rings_and_queues_mib: bytes as f64 / (1024.0 * 1024.0),
        labeller_history_kib: (config.labels.history_capacity
            * std::mem::size_of::<gazecal_engine::prior::UserFrame>()) as f64
            / 1024.0,
    }
}

/// Everything a run found (the `--json` document).
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    /// The command line.
    pub options: Options,
    /// CPU, cores, kernel, load.
    pub machine: String,
    /// The service's preallocated buffers.
    pub preallocated: Preallocated,
    /// The figures.
    pub summary: Summary,
    /// What the corrected stream showed.
    pub checks: Checks,
    /// Each check and whether it passed.
    pub verdicts: Vec<(String, bool)>,
    /// What the service's log said.
    pub service_log: ServiceLog,
    /// Every sample.
    pub samples: Vec<Sample>,
}

/// What the service's own log says (joins, resumes, the final counters).
#[derive(Debug, Clone, Default, Serialize)]
pub struct ServiceLog {
    /// "user joined" lines.
    pub joined: u64,
    /// "user expired" lines.
    pub expired: u64,
    /// "resumed the stored calibration" lines.
    pub resumed: u64,
    /// Lines of a stored calibration that could not be used ("starting cold").
    pub resume_errors_logged: u64,
    /// WARN lines.
    pub warnings: u64,
    /// ERROR lines.
    pub errors: u64,
    /// The first WARN and ERROR lines (at most 10).
    pub first_problems: Vec<String>,
    /// The calibration thread's final counters (`CalibStats`).
    pub calib_stats: String,
    /// The IPC thread's final counters (`HotStats`).
    pub hot_stats: String,
}

/// Reads the service's log.
pub fn parse_log(path: &Path) -> Result<ServiceLog> {
    let file = std::fs::File::open(path).with_context(|| format!("cannot open {}", path.display()))?;
    let mut log = ServiceLog::default();
    for line in std::io::BufReader::new(file).lines() {
        let line = line.context("service log")?;
        if line.contains("user joined") {
            log.joined += 1;
        } else if line.contains("user expired") {
            log.expired += 1;
        } else if line.contains("resumed the stored calibration") {
            log.resumed += 1;
        } else if line.contains("starting cold") {
            log.resume_errors_logged += 1;
        }
        let warn = line.contains(" WARN ");
        let error = line.contains(" ERROR ");
        log.warnings += u64::from(warn);
        log.errors += u64::from(error);
        if (warn || error) && log.first_problems.len() < 10 {
            log.first_problems.push(line.clone());
        }
        if let Some(at) = line.find("stats=CalibStats") {
            log.calib_stats = line[at + 6..].to_owned();
        }
        if let Some(at) = line.find("stats=HotStats") {
            log.hot_stats = line[at + 6..].to_owned();
        }
    }
    Ok(log)
}

/// The last `lines` lines of a file (for an error message).
pub fn log_tail(path: &Path, lines: usize) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let all: Vec<&str> = text.lines().collect();
    all[all.len().saturating_sub(lines)..].join("\n")
}

/// Least-squares slope of `y` on `x`.
pub fn slope(points: &[(f64, f64)]) -> f64 {
    let n = points.len() as f64;
    if points.len() < 2 {
        return 0.0;
    }
    let (mx, my) = points
        .iter()
        .fold((0.0, 0.0), |(a, b), (x, y)| (a + x / n, b + y / n));
    let (sxy, sxx) = points.iter().fold((0.0, 0.0), |(a, b), (x, y)| {
        (a + (x - mx) * (y - my), b + (x - mx) * (x - mx))
    });
    if sxx == 0.0 {
        0.0
    } else {
        sxy / sxx
    }
}

/// KiB → MiB.
pub fn mib(kib: u64) -> f64 {
    kib as f64 / 1024.0
}

/// What this machine is: CPU, cores, kernel, load average.
pub fn machine() -> String {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split_once(':'))
                .map(|(_, v)| v.trim().to_owned())
        })
        .unwrap_or_else(|| "unknown CPU".into());
    let cores = std::thread::available_parallelism().map_or(0, |n| n.get());
    let load = std::fs::read_to_string("/proc/loadavg")
        .map(|l| l.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_default();
    let kernel = std::fs::read_to_string("/proc/sys/kernel/osrelease").unwrap_or_default();
    format!(
        "{cpu}, {cores} cores, kernel {}, load average at start {load}",
        kernel.trim()
    )
}

/// What the publishing loop counted.
pub struct RunStats {
    /// Visits started.
    pub visits: u64,
    /// … of which returns.
    pub returns: u64,
    /// Distinct users.
    pub users_seen: usize,
    /// Gaze frames sent.
    pub frames_sent: u64,
    /// Ticks sent more than a frame period late.
    pub ticks_late: u64,
    /// The latest a tick was sent, ms.
    pub max_late_ms: f64,
    /// Wall seconds of the publishing loop.
    pub run_s: f64,
    /// The sample taken once everyone expired.
    pub after_all_left: Option<Sample>,
    /// Users served then, per the control API.
    pub served_after_all_left: Option<u32>,
    /// Inbound samples the service refused over the run, any reason, per
    /// the control API's `Stats` (the soak sends only valid samples).
    pub refused: Option<u64>,
}

/// The figures and checks of a run.
pub fn build_report(
    options: &Options,
    machine: String,
    samples: Vec<Sample>,
    checker: Checker,
    stats: RunStats,
    status: ExitStatus,
    service_log: ServiceLog,
) -> Report {
    let run_s = samples.last().map_or(0.0, |s| s.t_s);
    let at = |q: f64| -> f64 {
        let want = q * run_s;
        samples
            .iter()
            .min_by(|a, b| (a.t_s - want).abs().total_cmp(&(b.t_s - want).abs()))
            .map_or(0.0, |s| mib(s.memory.rss_kib))
    };
    let per_min = |from: f64, to: f64, f: &dyn Fn(&Sample) -> f64| {
        slope(
            &samples
                .iter()
                .filter(|s| s.t_s >= from * run_s && s.t_s <= to * run_s)
                .map(|s| (s.t_s / 60.0, f(s)))
                .collect::<Vec<_>>(),
        )
    };
    let rss = |s: &Sample| s.memory.rss_kib as f64;
    let rss_slope = per_min(0.5, 1.0, &rss);
    let anon_slope = per_min(0.5, 1.0, &|s| s.memory.anon_kib as f64);
    let new_slope = per_min(0.25, NEW_USERS_UNTIL, &rss);
    let users_slope = per_min(0.25, NEW_USERS_UNTIL, &|s| s.users_seen as f64);
    // A few seconds after the last new user, so that their first visits are over.
    let returns_slope = per_min(NEW_USERS_UNTIL + 0.02, 1.0, &rss);
    let last = samples.last();
    let after = stats.after_all_left.as_ref();
    let cpu_s = after.map_or(0.0, |s| s.service_cpu_s);
    let summary = Summary {
        run_s: stats.run_s,
        rss_first_mib: samples.first().map_or(0.0, |s| mib(s.memory.rss_kib)),
        rss_25_mib: at(0.25),
        rss_50_mib: at(0.5),
        rss_75_mib: at(0.75),
        rss_100_mib: at(1.0),
        rss_after_all_left_mib: after.map_or(0.0, |s| mib(s.memory.rss_kib)),
        peak_hwm_mib: after
            .map(|s| s.memory.hwm_kib)
            .into_iter()
            .chain(samples.iter().map(|s| s.memory.hwm_kib))
            .max()
            .map_or(0.0, mib),
        rss_slope_second_half_kib_per_min: rss_slope,
        anon_slope_second_half_kib_per_min: anon_slope,
        rss_slope_new_users_kib_per_min: new_slope,
        new_users_per_min: users_slope,
        rss_per_new_user_kib: (users_slope > 0.5).then(|| new_slope / users_slope),
        rss_slope_returns_only_kib_per_min: returns_slope,
        store_mib: after.map_or(0.0, |s| s.store_bytes as f64 / (1024.0 * 1024.0)),
        service_cpu_percent: 100.0 * cpu_s / (stats.run_s + options.idle_timeout_s + 2.0),
        visits: stats.visits,
        returns: stats.returns,
        users_seen: stats.users_seen,
        frames_sent: stats.frames_sent,
        ticks_late: stats.ticks_late,
        max_tick_late_ms: stats.max_late_ms,
        raw_err_median_deg: checker.error_quantiles(0.5).0,
        raw_err_p90_deg: checker.error_quantiles(0.9).0,
        corrected_err_median_deg: checker.error_quantiles(0.5).1,
        corrected_err_p90_deg: checker.error_quantiles(0.9).1,
        service_exit: status.to_string(),
    };
    let c = checker.checks;
    let share = |a: u64, b: u64| if b == 0 { 0.0 } else { a as f64 / b as f64 };
    let verdicts = vec![
        ("the service exited 0 after SIGINT".to_owned(), status.success()),
        (
            "no user is served after everyone left".to_owned(),
            stats.served_after_all_left == Some(0),
        ),
        (
            "≥ 90% of the users seen got calibrated".to_owned(),
            share(c.users_ever_calibrated as u64, stats.users_seen as u64) >= 0.9,
        ),
        (
            "≥ 99% of returns after a calibrated visit are calibrated from their first frame".to_owned(),
            c.returns_after_calibrated > 0
                && share(c.returns_first_frame_calibrated, c.returns_after_calibrated) >= 0.99,
        ),
        (
            "every return's first refit continued its stored calibration".to_owned(),
            c.returns_resumed_with_history > 0 && c.returns_cold == 0,
        ),
        (
            "calibrated gaze is at least twice as close to the truth as raw gaze (median)".to_owned(),
            match (summary.corrected_err_median_deg, summary.raw_err_median_deg) {
                (Some(corr), Some(raw)) => corr * 2.0 <= raw,
                _ => false,
            },
        ),
        (
            "no sample was refused (control API's Stats)".to_owned(),
            stats.refused == Some(0),
        ),
        (
            "every corrected frame was valid and of a known user".to_owned(),
            c.corrected_invalid == 0 && c.corrected_unknown_user == 0,
        ),
        (
            "memory sampled throughout".to_owned(),
            last.is_some() && samples.len() as f64 >= run_s * 0.9,
        ),
    ];
    Report {
        options: options.clone(),
        machine,
        preallocated: preallocated(),
        summary,
        checks: c,
        verdicts,
        service_log,
        samples,
    }
}

/// Prints the table and summary (stdout, or stderr with `json`, where stdout gets the
/// whole report as one JSON document).
pub fn print_report(report: &Report, json: bool) -> Result<()> {
    let mut text = String::new();
    use std::fmt::Write as _;
    let s = &report.summary;
    let o = &report.options;
    writeln!(
        text,
        "\nsoak: {:.1} min, {} distinct users, {} present at once, idle timeout {} s, nmax {}, seed {}\nmachine: {}\n",
        o.minutes,
        o.users,
        o.present,
        o.idle_timeout_s,
        o.nmax.map_or("1000 (default)".into(), |n| n.to_string()),
        o.seed,
        report.machine
    )?;
    writeln!(
        text,
        "| time s | users seen | present | served | RSS MiB | anon MiB | shmem MiB | HWM MiB | store MiB | calibrated | mean set |"
    )?;
    writeln!(text, "|---|---|---|---|---|---|---|---|---|---|---|")?;
    let n = report.samples.len();
    let step = n.div_ceil(24).max(1);
    for (i, x) in report.samples.iter().enumerate() {
        if i % step != 0 && i + 1 != n {
            continue;
        }
        writeln!(
            text,
            "| {:.0} | {} | {} | {} | {:.1} | {:.1} | {:.1} | {:.1} | {:.2} | {:.0}% | {:.0} |",
            x.t_s,
            x.users_seen,
            x.present,
            x.served.map_or("?".into(), |v| v.to_string()),
            mib(x.memory.rss_kib),
            mib(x.memory.anon_kib),
            mib(x.memory.shmem_kib),
            mib(x.memory.hwm_kib),
            x.store_bytes as f64 / (1024.0 * 1024.0),
            100.0 * x.calibrated_share,
            x.mean_set_size
        )?;
    }
    let opt = |v: Option<f64>| v.map_or("–".into(), |v| format!("{v:.2}"));
    writeln!(
        text,
        "\nRSS MiB: start {:.1}, 25% {:.1}, 50% {:.1}, 75% {:.1}, 100% {:.1}; after everyone left {:.1}; peak (VmHWM) {:.1}",
        s.rss_first_mib, s.rss_25_mib, s.rss_50_mib, s.rss_75_mib, s.rss_100_mib, s.rss_after_all_left_mib, s.peak_hwm_mib
    )?;
    writeln!(
        text,
        "RSS slope: second half {:+.0} KiB/min (anonymous {:+.0}); 25–75% of the run, {:.0} new users/min: {:+.0} KiB/min = {} KiB per new user; last quarter, returns only: {:+.0} KiB/min",
        s.rss_slope_second_half_kib_per_min,
        s.anon_slope_second_half_kib_per_min,
        s.new_users_per_min,
        s.rss_slope_new_users_kib_per_min,
        opt(s.rss_per_new_user_kib),
        s.rss_slope_returns_only_kib_per_min
    )?;
    writeln!(
        text,
        "visits {} ({} returns), users seen {}, frames sent {}, store {:.1} MiB, service CPU {:.1}% of one core",
        s.visits, s.returns, s.users_seen, s.frames_sent, s.store_mib, s.service_cpu_percent
    )?;
    writeln!(
        text,
        "publisher ticks late by more than a frame: {} (max {:.1} ms)",
        s.ticks_late, s.max_tick_late_ms
    )?;
    let c = &report.checks;
    writeln!(
        text,
        "corrected frames {} ({} calibrated); users ever calibrated {}; visits observed {}, ending calibrated {}",
        c.corrected_frames, c.calibrated_frames, c.users_ever_calibrated, c.visits_observed, c.visits_ending_calibrated
    )?;
    writeln!(
        text,
        "returns after a calibrated visit {}: calibrated from the first frame {}, first refit continued the stored calibration {}, cold {}",
        c.returns_after_calibrated, c.returns_first_frame_calibrated, c.returns_resumed_with_history, c.returns_cold
    )?;
    writeln!(
        text,
        "error vs true gaze on calibrated frames: raw median {}° p90 {}°, corrected median {}° p90 {}°",
        opt(s.raw_err_median_deg),
        opt(s.raw_err_p90_deg),
        opt(s.corrected_err_median_deg),
        opt(s.corrected_err_p90_deg)
    )?;
    let l = &report.service_log;
    writeln!(
        text,
        "service log: {} joins, {} expiries, {} resumed from the store, {} resume errors, {} warnings, {} errors\n  calibration thread: {}\n  IPC thread: {}\n  exit: {}",
        l.joined, l.expired, l.resumed, l.resume_errors_logged, l.warnings, l.errors, l.calib_stats, l.hot_stats, s.service_exit
    )?;
    for line in &l.first_problems {
        writeln!(text, "  log: {line}")?;
    }
    let p = &report.preallocated;
    writeln!(
        text,
        "preallocated: 2 rings × {} messages ({} + {} B, paged in at start) and {STREAMS} alignment queues of {} records ({} B, touched as records pass) = {:.1} MiB; a labeller's history {:.1} KiB per user",
        p.ring_capacity, p.inbound_bytes, p.outbound_bytes, p.align_capacity, p.item_bytes, p.rings_and_queues_mib, p.labeller_history_kib
    )?;
    for (name, ok) in &report.verdicts {
        writeln!(text, "{} {name}", if *ok { "PASS" } else { "FAIL" })?;
    }
    if json {
        eprint!("{text}");
        let stdout = std::io::stdout();
        let mut out = stdout.lock();
        serde_json::to_writer_pretty(&mut out, report)?;
        writeln!(out)?;
    } else {
        print!("{text}");
    }
    Ok(())
}
