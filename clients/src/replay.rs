//! Starting the three publisher processes on one recording (`gazecal replay`).
//!
//! The binaries `gazecal-estimator`, `gazecal-scene` and `gazecal-context` are looked up next to
//! the current executable (or its parent directory when that is cargo's `deps/`, as for test
//! binaries), or in [`ReplayOptions::bin_dir`] — unless [`ReplayOptions::launcher`] names one
//! program that plays every role (e.g. `gazecal publish --role <role>`). In paced mode the three get the same
//! `--start-at-ns` (now + [`ReplayOptions::startup_delay`]) so their session clocks line up.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus};
use std::time::Duration;

use anyhow::{anyhow, bail, Context, Result};
use tracing::{debug, warn};

use crate::clock::monotonic_ns;
use crate::publisher::Role;

/// Options of [`spawn_publishers`] beyond the recording, speed and prefix.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayOptions {
    /// Time between spawning and the shared start instant, to let the processes start and
    /// connect (paced mode only). Default 300 ms.
    pub startup_delay: Duration,
    /// An explicit shared start instant (`CLOCK_MONOTONIC` ns) instead of now + startup delay.
    pub start_at_ns: Option<u64>,
    /// `--wait-subscribers`: subscribers each stream waits for before its first sample.
    /// Default 1 (the calibration service).
    pub wait_subscribers: usize,
    /// `--wait-timeout-ms`. Default 5 s.
    pub wait_timeout: Duration,
    /// `--end-linger-ms`. Default 200 ms.
    pub end_linger: Duration,
    /// Where the binaries are; default: next to the current executable.
    pub bin_dir: Option<PathBuf>,
    /// Further arguments passed to every process (e.g. `--strict`, `--window 64`).
    pub extra_args: Vec<String>,
    /// One program for every role instead of the three binaries (then `bin_dir` is unused).
    pub launcher: Option<Launcher>,
}

/// A program that plays any publisher role: the process for `role` is started as
/// `program args… --role <role.name()> <publisher flags>`, e.g. `gazecal publish --role scene …`
/// with `program` = `std::env::current_exe()` and `args` = `["publish"]`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Launcher {
    /// The executable.
    pub program: PathBuf,
    /// Leading arguments, before `--role <role>` and the publisher flags.
    pub args: Vec<String>,
}

impl Default for ReplayOptions {
    fn default() -> Self {
        ReplayOptions {
            startup_delay: Duration::from_millis(300),
            start_at_ns: None,
            wait_subscribers: 1,
            wait_timeout: Duration::from_secs(5),
            end_linger: Duration::from_millis(200),
            bin_dir: None,
            extra_args: Vec::new(),
            launcher: None,
        }
    }
}

/// The directory holding the publisher binaries: `bin_dir`, else the current executable's
/// directory, else (for cargo test binaries in `deps/`) its parent. Fails with the paths tried.
pub fn locate_binaries(bin_dir: Option<&Path>) -> Result<PathBuf> {
    let candidates: Vec<PathBuf> = match bin_dir {
        Some(dir) => vec![dir.to_path_buf()],
        None => {
            let exe = std::env::current_exe().context("cannot find the current executable")?;
            let dir = exe
                .parent()
                .ok_or_else(|| anyhow!("executable {} has no parent directory", exe.display()))?;
            let mut dirs = vec![dir.to_path_buf()];
            if dir.file_name().is_some_and(|n| n == "deps") {
                dirs.extend(dir.parent().map(Path::to_path_buf));
            }
            dirs
        }
    };
    for dir in &candidates {
        if Role::ALL.iter().all(|r| dir.join(r.binary()).is_file()) {
            return Ok(dir.clone());
        }
    }
    let tried: Vec<String> = candidates.iter().map(|d| d.display().to_string()).collect();
    bail!(
        "publisher binaries {} not found in {} (build them with `cargo build -p gazecal-clients`)",
        Role::ALL.map(Role::binary).join(", "),
        tried.join(" or ")
    )
}

/// The running publisher processes. Dropping it kills (and reaps) those still running.
#[derive(Debug)]
pub struct Publishers {
    children: Vec<(Role, Child)>,
}

/// Starts `gazecal-estimator`, `gazecal-scene` and `gazecal-context` on `recording` at `speed`
/// (0: as fast as possible) under service prefix `prefix`. Stdout/stderr are inherited.
pub fn spawn_publishers(
    recording: &Path,
    speed: f64,
    prefix: &str,
    options: &ReplayOptions,
) -> Result<Publishers> {
    if !(speed.is_finite() && speed >= 0.0) {
        bail!("replay speed {speed} must be a finite number ≥ 0");
    }
    if !recording.is_file() {
        bail!("recording {} is not a file", recording.display());
    }
    let dir = match &options.launcher {
        Some(_) => PathBuf::new(),
        None => locate_binaries(options.bin_dir.as_deref())?,
    };
    let start = options
        .start_at_ns
        .unwrap_or_else(|| monotonic_ns() + options.startup_delay.as_nanos() as u64);
    let mut publishers = Publishers { children: Vec::new() };
    for role in Role::ALL {
        let (exe, mut cmd) = match &options.launcher {
            Some(launcher) => {
                let mut cmd = Command::new(&launcher.program);
                cmd.args(&launcher.args).arg("--role").arg(role.name());
                (launcher.program.clone(), cmd)
            }
            None => {
                let exe = dir.join(role.binary());
                (exe.clone(), Command::new(exe))
            }
        };
        cmd.arg("--recording")
            .arg(recording)
            .arg("--speed")
            .arg(speed.to_string())
            .arg("--prefix")
            .arg(prefix)
            .arg("--wait-subscribers")
            .arg(options.wait_subscribers.to_string())
            .arg("--wait-timeout-ms")
            .arg(options.wait_timeout.as_millis().to_string())
            .arg("--end-linger-ms")
            .arg(options.end_linger.as_millis().to_string())
            .args(&options.extra_args);
        if speed > 0.0 {
            cmd.arg("--start-at-ns").arg(start.to_string());
        }
        debug!(?cmd, "spawning");
        let child = cmd
            .spawn()
            .with_context(|| format!("cannot start {} ({})", exe.display(), role.binary()))?;
        publishers.children.push((role, child));
    }
    Ok(publishers)
}

impl Publishers {
    /// Process ids, by role.
    pub fn pids(&self) -> Vec<(Role, u32)> {
        self.children.iter().map(|(r, c)| (*r, c.id())).collect()
    }

    /// Sends SIGKILL to the process of `role` (if still running), as fault tests do.
    pub fn kill(&mut self, role: Role) -> Result<()> {
        for (r, child) in &mut self.children {
            if *r == role {
                child
                    .kill()
                    .with_context(|| format!("cannot kill {}", role.binary()))?;
            }
        }
        Ok(())
    }

    /// True once every process has exited successfully; fails (after killing the others) as
    /// soon as one exits unsuccessfully, naming it and its exit status. Never blocks.
    pub fn try_finished(&mut self) -> Result<bool> {
        let mut running = 0;
        for (role, child) in &mut self.children {
            match child
                .try_wait()
                .with_context(|| format!("cannot wait for {}", role.binary()))?
            {
                Some(status) if !status.success() => {
                    let role = *role;
                    self.kill_all();
                    bail!("{} failed: {}", role.binary(), describe(status));
                }
                Some(_) => {}
                None => running += 1,
            }
        }
        if running == 0 {
            self.children.clear();
        }
        Ok(running == 0)
    }

    /// Waits until every process has exited (see [`Publishers::try_finished`]).
    pub fn wait(mut self) -> Result<()> {
        while !self.try_finished()? {
            std::thread::sleep(Duration::from_millis(10));
        }
        Ok(())
    }

    fn kill_all(&mut self) {
        for (role, child) in &mut self.children {
            if matches!(child.try_wait(), Ok(None)) {
                if let Err(e) = child.kill() {
                    warn!("cannot kill {}: {e}", role.binary());
                }
            }
            let _ = child.wait();
        }
        self.children.clear();
    }
}

fn describe(status: ExitStatus) -> String {
    use std::os::unix::process::ExitStatusExt;
    match (status.code(), status.signal()) {
        (Some(code), _) => format!("exit code {code}"),
        (None, Some(signal)) => format!("killed by signal {signal}"),
        _ => status.to_string(),
    }
}

impl Drop for Publishers {
    fn drop(&mut self) {
        self.kill_all();
    }
}
