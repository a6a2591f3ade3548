//! The Python client (`clients/python/gazecal_client.py`, iceoryx2 wheel 0.10.0) against the
//! real `gazecal-service` process: `clients/python/test_client.py` publishes frames for one
//! user from Python, reads the corrected frames in Python and checks them; this test starts
//! the service, runs the script and asserts its exit status.
//!
//! Without `python3` or the `iceoryx2==0.10.0` module the test prints `SKIPPED: …` to stderr
//! and passes, unless `GAZECAL_REQUIRE_PYTHON=1` (as in CI), where it fails.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// The `gazecal-service` binary next to this test's directory: the test runs as
/// `target/<profile>/deps/python_client-<hash>`, the binary is `target/<profile>/gazecal-service`
/// (built by `cargo test --workspace`, or `cargo build --release -p gazecal-service`).
fn service_binary() -> PathBuf {
    let exe = std::env::current_exe().expect("current_exe");
    let profile_dir = exe
        .parent()
        .and_then(Path::parent)
        .expect("test executable lies in target/<profile>/deps");
    let bin = profile_dir.join(format!("gazecal-service{}", std::env::consts::EXE_SUFFIX));
    assert!(
        bin.is_file(),
        "gazecal-service binary not found at {}: build it first (`cargo build --release -p \
         gazecal-service`, or run `cargo test --workspace --release`, which builds it)",
        bin.display()
    );
    bin
}

fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("tests/ lies in the workspace")
        .to_path_buf()
}

/// `Err(reason)` when `python3` or the iceoryx2 0.10.0 module is unavailable.
fn python_ready() -> Result<(), String> {
    let check = "import importlib.metadata as m, iceoryx2; v = m.version('iceoryx2'); \
                 assert v == '0.10.0', f'iceoryx2 {v} installed, 0.10.0 needed'";
    match Command::new("python3").args(["-c", check]).output() {
        Err(e) => Err(format!("cannot run python3: {e}")),
        Ok(out) if !out.status.success() => Err(format!(
            "python3 lacks the iceoryx2==0.10.0 module (`python3 -m pip install iceoryx2==0.10.0`): {}",
            String::from_utf8_lossy(&out.stderr).trim()
        )),
        Ok(_) => Ok(()),
    }
}

fn unique_prefix() -> String {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos());
    format!("gazecal-test/python-{}-{nanos}", std::process::id())
}

/// Waits up to `limit` for `child` to exit.
fn wait_timeout(child: &mut Child, limit: Duration) -> Option<ExitStatus> {
    let started = Instant::now();
    loop {
        if let Some(status) = child.try_wait().expect("wait") {
            return Some(status);
        }
        if started.elapsed() > limit {
            return None;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// The service process; killed if still running when dropped (e.g. on a failed assertion).
struct Service(Child);

impl Service {
    /// Stops the service with SIGINT and waits for its exit (SIGKILL after 10 s).
    fn stop(mut self) -> ExitStatus {
        // SAFETY: sends a signal to our own child process.
        unsafe { libc::kill(self.0.id() as i32, libc::SIGINT) };
        wait_timeout(&mut self.0, Duration::from_secs(10)).unwrap_or_else(|| {
            let _ = self.0.kill();
            self.0.wait().expect("wait after kill")
        })
    }
}

impl Drop for Service {
    fn drop(&mut self) {
        if let Ok(None) = self.0.try_wait() {
            let _ = self.0.kill();
            let _ = self.0.wait();
        }
    }
}

#[test]
fn python_client_publishes_and_reads_corrected_gaze() {
    if let Err(reason) = python_ready() {
        if std::env::var("GAZECAL_REQUIRE_PYTHON").as_deref() == Ok("1") {
            panic!("GAZECAL_REQUIRE_PYTHON=1 but {reason}");
        }
        // Straight to stderr, not `eprintln!`: libtest captures that and shows it only on failure.
        let _ = writeln!(
            std::io::stderr(),
            "\n!!!!! SKIPPED: python_client test: {reason} (set GAZECAL_REQUIRE_PYTHON=1 to fail) !!!!!\n"
        );
        return;
    }
    let prefix = unique_prefix();
    let mut service = Service(
        Command::new(service_binary())
            .args(["--prefix", &prefix, "--no-store"])
            .env(
                "RUST_LOG",
                std::env::var("SERVICE_LOG").unwrap_or_else(|_| "warn".into()),
            )
            .spawn()
            .expect("start gazecal-service"),
    );
    // The script waits (with a timeout) until the service's ports are connected.
    let script = workspace_root().join("clients/python/test_client.py");
    let mut python = Command::new("python3")
        .arg(&script)
        .args(["--prefix", &prefix])
        .env("PYTHONDONTWRITEBYTECODE", "1")
        .stdin(Stdio::null())
        .spawn()
        .expect("start python3 test_client.py");
    let status = wait_timeout(&mut python, Duration::from_secs(90));
    if status.is_none() {
        let _ = python.kill();
        let _ = python.wait();
    }
    assert!(
        service.0.try_wait().expect("wait").is_none(),
        "gazecal-service exited during the Python client's run"
    );
    let status = status.expect("test_client.py did not finish within 90 s");
    assert!(
        status.success(),
        "python3 {} --prefix {prefix} failed: {status} (see its MISMATCH lines above)",
        script.display()
    );
    assert!(
        service.stop().success(),
        "gazecal-service did not stop cleanly on SIGINT"
    );
}
