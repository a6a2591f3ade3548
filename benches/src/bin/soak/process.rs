//! The service child process and what `/proc` tells of it.

use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use serde::Serialize;

/// The service child process: killed (SIGKILL) and reaped when dropped unless it was
/// stopped, so that an error or a panic of the soak never leaves it running. It also gets
/// `PR_SET_PDEATHSIG`, so it dies if the soak itself is killed.
pub struct ServiceGuard {
    child: Option<Child>,
    /// The service's process id.
    pub pid: u32,
}

impl ServiceGuard {
    /// Starts `binary` with `--prefix prefix --config config`, its log (stderr) into `log`.
    pub fn start(binary: &Path, prefix: &str, config: &Path, log: &Path) -> Result<ServiceGuard> {
        let log_file =
            std::fs::File::create(log).with_context(|| format!("cannot create {}", log.display()))?;
        let mut cmd = Command::new(binary);
        cmd.arg("--prefix")
            .arg(prefix)
            .arg("--config")
            .arg(config)
            .env(
                "RUST_LOG",
                std::env::var("SOAK_SERVICE_LOG").unwrap_or_else(|_| "info".into()),
            )
            .env("NO_COLOR", "1")
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(log_file);
        // SAFETY: between fork and exec the child only calls prctl, which is async-signal-safe
        // and changes nothing but the child's parent-death signal.
        unsafe {
            cmd.pre_exec(|| {
                libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL);
                Ok(())
            });
        }
        let child = cmd
            .spawn()
            .with_context(|| format!("cannot start {}", binary.display()))?;
        let pid = child.id();
        Ok(ServiceGuard {
            child: Some(child),
            pid,
        })
    }

    /// Fails when the service has exited on its own.
    pub fn check_alive(&mut self) -> Result<()> {
        if let Some(child) = &mut self.child {
            if let Some(status) = child.try_wait().context("cannot poll the service")? {
                self.child = None;
                bail!("the service exited during the run: {status}");
            }
        }
        Ok(())
    }

    /// SIGINT, then waits up to `timeout` for the exit (SIGKILL and an error after that).
    pub fn stop(&mut self, timeout: Duration) -> Result<ExitStatus> {
        let Some(mut child) = self.child.take() else {
            bail!("the service is not running");
        };
        // SAFETY: sends a signal to our own child process, which has not been reaped yet.
        unsafe { libc::kill(child.id() as i32, libc::SIGINT) };
        let started = Instant::now();
        loop {
            if let Some(status) = child.try_wait().context("cannot wait for the service")? {
                return Ok(status);
            }
            if started.elapsed() > timeout {
                let _ = child.kill();
                let _ = child.wait();
                bail!("the service did not stop within {timeout:?} of SIGINT; killed");
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

impl Drop for ServiceGuard {
    fn drop(&mut self) {
        if let Some(child) = &mut self.child {
            if let Ok(None) = child.try_wait() {
                let _ = child.kill();
            }
            let _ = child.wait();
        }
    }
}

/// `gazecal-service` next to this executable (`target/release/soak` →
/// `target/release/gazecal-service`).
pub fn service_binary() -> Result<PathBuf> {
    let exe = std::env::current_exe().context("cannot find this executable")?;
    let dir = exe.parent().context("this executable has no directory")?;
    let bin = dir.join(format!("gazecal-service{}", std::env::consts::EXE_SUFFIX));
    if !bin.is_file() {
        bail!(
            "gazecal-service not found at {} — build it first: `cargo build --release -p gazecal-service`",
            bin.display()
        );
    }
    Ok(bin)
}

/// Memory figures of `/proc/<pid>/status`, KiB.
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct Memory {
    /// `VmRSS`: resident set.
    pub rss_kib: u64,
    /// `VmHWM`: peak resident set so far.
    pub hwm_kib: u64,
    /// `RssAnon`: resident anonymous memory (heap, stacks).
    pub anon_kib: u64,
    /// `RssFile`: resident file-backed pages (the binary, libraries).
    pub file_kib: u64,
    /// `RssShmem`: resident shared memory (iceoryx2's segments).
    pub shmem_kib: u64,
}

/// The memory figures of process `pid`.
pub fn read_memory(pid: u32) -> Result<Memory> {
    let path = format!("/proc/{pid}/status");
    let text = std::fs::read_to_string(&path).with_context(|| format!("cannot read {path}"))?;
    let mut m = Memory::default();
    for line in text.lines() {
        let Some((key, rest)) = line.split_once(':') else {
            continue;
        };
        let kib = || {
            rest.trim()
                .trim_end_matches("kB")
                .trim()
                .parse::<u64>()
                .unwrap_or(0)
        };
        match key {
            "VmRSS" => m.rss_kib = kib(),
            "VmHWM" => m.hwm_kib = kib(),
            "RssAnon" => m.anon_kib = kib(),
            "RssFile" => m.file_kib = kib(),
            "RssShmem" => m.shmem_kib = kib(),
            _ => {}
        }
    }
    if m.rss_kib == 0 {
        bail!("{path} has no VmRSS line");
    }
    Ok(m)
}

/// User + system CPU seconds of a process (all threads).
pub fn read_cpu_s(pid: u32) -> Result<f64> {
    let path = format!("/proc/{pid}/stat");
    let text = std::fs::read_to_string(&path).with_context(|| format!("cannot read {path}"))?;
    // The command name may contain spaces; the fields after it are space separated.
    let after = text
        .rsplit_once(')')
        .map(|(_, rest)| rest)
        .with_context(|| format!("{path}: unexpected format"))?;
    let fields: Vec<&str> = after.split_whitespace().collect();
    // utime and stime are fields 14 and 15 of stat; `after` starts at field 3.
    let ticks = |i: usize| -> Result<f64> {
        fields
            .get(i)
            .and_then(|f| f.parse::<f64>().ok())
            .with_context(|| format!("{path}: no field {}", i + 3))
    };
    // SAFETY: sysconf has no preconditions.
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) }.max(1) as f64;
    Ok((ticks(11)? + ticks(12)?) / hz)
}

/// Bytes of the store: the database file plus its write-ahead log.
pub fn store_bytes(path: &Path) -> u64 {
    let size = |p: &Path| std::fs::metadata(p).map_or(0, |m| m.len());
    let mut wal = path.as_os_str().to_owned();
    wal.push("-wal");
    size(path) + size(Path::new(&wal))
}
