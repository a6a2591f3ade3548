//! One row of the benchmark: what runs, and who waits how.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

/// Spin bound of every hybrid waiter, µs (the service's default).
pub const HYBRID_SPIN_US: u64 = 200;

/// The serving path (or floor) of a row.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum PathKind {
    /// Path 1: estimator → service (calibrates, corrects) → consumer (`CorrectedStream`).
    #[serde(rename = "corrected")]
    Corrected,
    /// Path 2: estimator → consumer (`LocalCorrector`, parameters from the service).
    #[serde(rename = "local")]
    Local,
    /// Floor of path 1: estimator → iceoryx2 relay (no calibration) → consumer.
    #[serde(rename = "raw_relay_2hop")]
    RawRelay2hop,
    /// Floor of path 2: estimator → consumer over iceoryx2.
    #[serde(rename = "raw_relay_1hop")]
    RawRelay1hop,
    /// estimator → Unix-datagram relay → consumer.
    #[serde(rename = "unix_socket_2hop")]
    UnixSocket2hop,
    /// estimator → consumer over a Unix datagram socket.
    #[serde(rename = "unix_socket_1hop")]
    UnixSocket1hop,
}

impl PathKind {
    /// The name used in the output.
    pub fn name(self) -> &'static str {
        match self {
            PathKind::Corrected => "corrected",
            PathKind::Local => "local",
            PathKind::RawRelay2hop => "raw_relay_2hop",
            PathKind::RawRelay1hop => "raw_relay_1hop",
            PathKind::UnixSocket2hop => "unix_socket_2hop",
            PathKind::UnixSocket1hop => "unix_socket_1hop",
        }
    }

    /// Hops from the estimator to the consumer.
    pub fn hops(self) -> u32 {
        match self {
            PathKind::Corrected | PathKind::RawRelay2hop | PathKind::UnixSocket2hop => 2,
            _ => 1,
        }
    }

    /// True when the calibration service runs (and receives the context streams).
    pub fn has_service(self) -> bool {
        matches!(self, PathKind::Corrected | PathKind::Local)
    }

    /// True when a relay process runs (floor rows with two hops).
    pub fn has_relay(self) -> bool {
        matches!(self, PathKind::RawRelay2hop | PathKind::UnixSocket2hop)
    }

    /// True for the Unix-socket rows.
    pub fn is_unix(self) -> bool {
        matches!(self, PathKind::UnixSocket2hop | PathKind::UnixSocket1hop)
    }

    /// The iceoryx2 floor with the same hops.
    pub fn floor(self) -> PathKind {
        if self.hops() == 2 {
            PathKind::RawRelay2hop
        } else {
            PathKind::RawRelay1hop
        }
    }
}

/// The wake policy of a row.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum WakeKind {
    /// Every waiter blocks on an event (or socket).
    Blocking,
    /// The processes on the measured path after the estimator busy-poll.
    Spinning,
    /// They spin for [`HYBRID_SPIN_US`] after each sample, then block.
    Hybrid,
}

impl WakeKind {
    /// The name used in the output.
    pub fn name(self) -> &'static str {
        match self {
            WakeKind::Blocking => "blocking",
            WakeKind::Spinning => "spinning",
            WakeKind::Hybrid => "hybrid",
        }
    }
}

/// Everything a child process needs to know about its row.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Spec {
    pub path: PathKind,
    pub wake: WakeKind,
    pub users: usize,
    /// Frames per second per user; `None`: flat out (ping-pong).
    pub rate_hz: Option<f64>,
    /// Gaze frames sent first and not measured.
    pub warmup: u64,
    /// Gaze frames measured.
    pub frames: u64,
    pub prefix: String,
    pub sock_dir: PathBuf,
    pub seed: u64,
    /// Scheduling class of the service's calibration thread.
    pub background_priority: gazecal_service::BackgroundPriority,
}

impl Spec {
    /// Flat out: the estimator sends a frame once the previous one's corrected sample arrived.
    pub fn ping_pong(&self) -> bool {
        self.rate_hz.is_none()
    }

    /// The consumer's wake policy: the row's.
    pub fn consumer_wake(&self) -> WakeKind {
        self.wake
    }

    /// The service's: the row's on path 1; on path 2 (off the measured path) it never spins.
    pub fn service_wake(&self) -> WakeKind {
        match (self.path, self.wake) {
            (PathKind::Local, WakeKind::Spinning) => WakeKind::Blocking,
            (_, w) => w,
        }
    }

    /// The relay's: the row's.
    pub fn relay_wake(&self) -> WakeKind {
        self.wake
    }

    /// Which processes busy-poll in this row, in words.
    pub fn spinning(&self) -> String {
        let mut who = Vec::new();
        let policy = |w: WakeKind| match w {
            WakeKind::Blocking => "blocks",
            WakeKind::Spinning => "spins",
            WakeKind::Hybrid => "spins 200 µs then blocks",
        };
        if self.path.has_service() {
            who.push(format!("service {}", policy(self.service_wake())));
        }
        if self.path.has_relay() {
            who.push(format!("relay {}", policy(self.relay_wake())));
        }
        who.push(format!("consumer {}", policy(self.consumer_wake())));
        who.push(if self.ping_pong() {
            "estimator blocks on the ack".to_owned()
        } else {
            "estimator sleeps between frames".to_owned()
        });
        who.join(", ")
    }
}
