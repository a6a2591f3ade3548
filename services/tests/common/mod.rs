//! Shared helpers of the service's process tests: unique prefixes, the
//! service process, simulated recordings.

#![allow(dead_code)]

use gazecal_clients::transport::{self, IpcNode};
use gazecal_ipc_types::qos;
use gazecal_recording::{Record, RecordingWriter};
use gazecal_simulator::Scenario;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use std::path::{Path, PathBuf};
use std::process::{Child, Command};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

static COUNTER: AtomicU32 = AtomicU32::new(0);

/// A valid gaze frame of `user` at session time `t`: straight head 1.2 m
/// up, a fixed gaze, sequence `sequence`, no source timestamp.
pub fn still_frame(user: gazecal_ipc_types::Id, t: f64, sequence: u64) -> gazecal_ipc_types::GazeFrame {
    gazecal_ipc_types::GazeFrame {
        t,
        source_timestamp_ns: 0,
        sequence,
        user,
        eye: [0.0, 1.2, 0.0],
        head_rot: [1.0, 0.0, 0.0, 0.0],
        gaze: [0.1, -0.05],
        head: [0.0, 0.0],
        flags: 0,
        reserved: 0,
    }
}

/// A subscriber to the service's corrected stream under `names`, with the
/// stream's buffer.
pub fn corrected_subscriber(
    node: &IpcNode,
    names: &gazecal_ipc_types::ServiceNames,
) -> iceoryx2::port::subscriber::Subscriber<ipc::Service, gazecal_ipc_types::CorrectedGaze, ()> {
    transport::pub_sub::<gazecal_ipc_types::CorrectedGaze>(node, names.corrected(), &qos::CORRECTED)
        .unwrap()
        .subscriber_builder()
        .buffer_size(qos::CORRECTED.subscriber_buffer)
        .create()
        .unwrap()
}

/// Reads `subscriber` until the corrected sample of the frame with
/// `sequence` arrives (at most 10 s); returns it, and the sequences of the
/// samples read before it.
pub fn corrected_of(
    subscriber: &iceoryx2::port::subscriber::Subscriber<ipc::Service, gazecal_ipc_types::CorrectedGaze, ()>,
    sequence: u64,
) -> (gazecal_ipc_types::CorrectedGaze, Vec<u64>) {
    let started = Instant::now();
    let mut before = Vec::new();
    loop {
        while let Some(sample) = subscriber.receive().unwrap() {
            if sample.sequence == sequence {
                return (*sample, before);
            }
            before.push(sample.sequence);
        }
        assert!(
            started.elapsed() < Duration::from_secs(10),
            "no corrected sample for frame {sequence} (read before: {before:?})"
        );
        std::thread::sleep(Duration::from_millis(1));
    }
}

/// A service prefix no other test (or earlier run) uses.
pub fn unique_prefix(tag: &str) -> String {
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.subsec_nanos());
    format!("gazecal-test/{tag}-{}-{n}-{nanos}", std::process::id())
}

/// The calibration service as a child process; stopped (SIGINT, then
/// SIGKILL after a grace period) when dropped.
pub struct ServiceProcess {
    pub child: Child,
}

impl ServiceProcess {
    /// Starts `gazecal-service` with `args` and waits until its gaze service
    /// exists.
    pub fn start(prefix: &str, args: &[&str], config: Option<&Path>) -> ServiceProcess {
        Self::spawn(prefix, args, config, None)
    }

    /// [`ServiceProcess::start`], logging at info level to the file `log`.
    pub fn start_logging_to(
        prefix: &str,
        args: &[&str],
        config: Option<&Path>,
        log: &Path,
    ) -> ServiceProcess {
        Self::spawn(prefix, args, config, Some(log))
    }

    fn spawn(prefix: &str, args: &[&str], config: Option<&Path>, log: Option<&Path>) -> ServiceProcess {
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_gazecal-service"));
        cmd.args(["--prefix", prefix]).args(args);
        // Tests keep nothing across runs unless they name a store.
        if !args.contains(&"--store") {
            cmd.arg("--no-store");
        }
        if let Some(config) = config {
            cmd.arg("--config").arg(config);
        }
        match log {
            Some(log) => {
                cmd.env("RUST_LOG", "info").env("NO_COLOR", "1");
                cmd.stderr(std::fs::File::create(log).expect("create the service log"));
            }
            None => {
                cmd.env(
                    "RUST_LOG",
                    std::env::var("SERVICE_LOG").unwrap_or_else(|_| "warn".into()),
                );
            }
        }
        let child = cmd.spawn().expect("start gazecal-service");
        let service = ServiceProcess { child };
        let names = gazecal_ipc_types::ServiceNames::new(prefix).unwrap();
        let started = Instant::now();
        while !exists(names.control()) {
            assert!(
                started.elapsed() < Duration::from_secs(20),
                "service did not come up"
            );
            std::thread::sleep(Duration::from_millis(20));
        }
        service
    }

    /// Asks the service to stop (SIGINT) and waits for a clean exit.
    pub fn stop(mut self) -> std::process::ExitStatus {
        // SAFETY: sends a signal to our own child process.
        unsafe { libc::kill(self.child.id() as i32, libc::SIGINT) };
        let started = Instant::now();
        loop {
            if let Some(status) = self.child.try_wait().expect("wait") {
                return status;
            }
            if started.elapsed() > Duration::from_secs(10) {
                let _ = self.child.kill();
                return self.child.wait().expect("wait after kill");
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

impl Drop for ServiceProcess {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// True when a request-response service of that name exists.
pub fn exists(name: &str) -> bool {
    use iceoryx2::prelude::*;
    let Ok(name) = ServiceName::new(name) else {
        return false;
    };
    <ipc::Service as iceoryx2::service::Service>::does_exist(
        &name,
        &Config::default(),
        MessagingPattern::RequestResponse,
    )
    .unwrap_or(false)
}

/// The calibration thread's state machine with the default configuration
/// and a store at `dir/store.sqlite`.
pub fn calibration_with_store(dir: &Path) -> gazecal_service::calib::Calibration {
    let path = dir.join("store.sqlite");
    let persist =
        gazecal_service::persist::Persistence::open(&path, 0o600, None, 1.0, Default::default()).unwrap();
    gazecal_service::calib::Calibration::with_store(gazecal_service::ServiceConfig::default(), Some(persist))
}

/// Feeds `recording` to the calibration thread's state machine in file
/// order, as the IPC thread would forward it — frames with the slots a
/// registry of 64 gives their users, arriving at 4× real time (the
/// alignment lag then releases frames while the sparse speech stream is
/// silent) — and flushes it at the end. With `send_joins` false every
/// `Joined` message is dropped, as a full queue between the threads would.
pub fn feed_calibration(
    recording: &Path,
    core: &mut gazecal_service::calib::Calibration,
    out: &mut impl FnMut(gazecal_service::messages::Outbound),
    send_joins: bool,
) {
    feed_calibration_with(recording, core, out, send_joins, &mut |_| Vec::new());
}

/// [`feed_calibration`], handing the calibration thread the messages
/// `after_join` returns for a user right after their `Joined` (as the IPC
/// thread forwards a control request that arrives then).
pub fn feed_calibration_with(
    recording: &Path,
    core: &mut gazecal_service::calib::Calibration,
    out: &mut impl FnMut(gazecal_service::messages::Outbound),
    send_joins: bool,
    after_join: &mut dyn FnMut(gazecal_ipc_types::Id) -> Vec<gazecal_service::messages::Inbound>,
) {
    use gazecal_clients::convert::{to_payload, Outgoing};
    use gazecal_service::messages::Inbound;
    use gazecal_service::registry::{Lookup, Registry};
    let mut registry = Registry::new(64, 1e9);
    for record in gazecal_recording::RecordingReader::open(recording).unwrap() {
        let record = record.unwrap();
        let now = record.t() / 4.0;
        let Some(payload) = to_payload(&record).unwrap() else {
            continue;
        };
        let message = match payload {
            Outgoing::Gaze(frame) => {
                let slot = match registry.lookup(frame.user.as_bytes(), 0.0) {
                    Lookup::Known(s) => s,
                    Lookup::Joined(s) => {
                        if send_joins {
                            let joined = Inbound::Joined {
                                slot: s,
                                user: frame.user,
                            };
                            core.handle(joined, now, out);
                            for message in after_join(frame.user) {
                                core.handle(message, now, out);
                            }
                        }
                        s
                    }
                    Lookup::Refused => panic!("capacity"),
                };
                Inbound::Frame {
                    frame,
                    slot,
                    receive_ns: 0,
                }
            }
            Outgoing::Target(u) => Inbound::Target(u),
            Outgoing::Speech(s) => Inbound::Speech(s),
            Outgoing::Action(a) => Inbound::Action(a),
        };
        core.handle(message, now, out);
    }
    core.flush(out);
}

/// Simulates `scenario` into `dir/name` and returns the path.
pub fn simulate(dir: &Path, name: &str, scenario: Scenario, seed: u64, seconds: f64) -> PathBuf {
    let path = dir.join(name);
    let mut writer = RecordingWriter::create(&path).expect("create recording");
    writer
        .write_header(&gazecal_simulator::header(scenario, seed, Some(seconds)))
        .expect("header");
    gazecal_simulator::simulate(scenario, seed, Some(seconds), &mut |r: Record| writer.write(&r))
        .expect("simulate");
    writer.finish().expect("finish");
    path
}

/// A publisher with its wake-up notifier on one of the service's input
/// streams, opened once the service subscribed to it (so nothing sent is
/// lost to a subscriber that is not there yet).
pub struct Input<T: core::fmt::Debug + ZeroCopySend + 'static> {
    pub publisher: Publisher<ipc::Service, T, ()>,
    pub notifier: Notifier<ipc::Service>,
    /// Whether [`Input::queue`] sent something not notified yet.
    pending: bool,
}

impl<T: core::fmt::Debug + ZeroCopySend + Copy + 'static> Input<T> {
    /// Waits (at most 10 s) for the service's subscriber on `name`, then
    /// creates the publisher and the notifier.
    pub fn open(node: &IpcNode, name: &str, qos: &qos::PubSub) -> Input<T> {
        let service = transport::pub_sub::<T>(node, name, qos).unwrap();
        let started = Instant::now();
        while service.dynamic_config().number_of_subscribers() < 1 {
            assert!(
                started.elapsed() < Duration::from_secs(10),
                "the service did not subscribe to {name}"
            );
            std::thread::sleep(Duration::from_millis(5));
        }
        let publisher = service.publisher_builder().create().unwrap();
        publisher.update_connections().unwrap();
        let notifier = transport::event(node, name)
            .unwrap()
            .notifier_builder()
            .create()
            .unwrap();
        Input {
            publisher,
            notifier,
            pending: false,
        }
    }

    /// Sends `payload` and wakes the service.
    pub fn send(&self, payload: T) {
        self.publisher.send_copy(payload).unwrap();
        self.notifier.notify().unwrap();
    }

    /// Sends `payload` without waking the service: [`Input::flush`] does,
    /// so that a test decides how many wake-ups there are.
    pub fn queue(&mut self, payload: T) {
        self.publisher.send_copy(payload).unwrap();
        self.pending = true;
    }

    /// Notifies once if anything was queued since the last call.
    pub fn flush(&mut self) {
        if std::mem::take(&mut self.pending) {
            self.notifier.notify().unwrap();
        }
    }
}
