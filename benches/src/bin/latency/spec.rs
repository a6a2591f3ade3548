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
    /// estimator → iceoryx2 relay (no calibration) → consumer, gaze frames only.
    #[serde(rename = "raw_relay_2hop")]
    RawRelay2hop,
    /// estimator → consumer over iceoryx2, gaze frames only.
    #[serde(rename = "raw_relay_1hop")]
    RawRelay1hop,
    /// Floor of path 1: as [`PathKind::RawRelay2hop`], but the estimator also publishes the
    /// context streams the service reads (targets, speech, actions, watermarks) and the relay
    /// reads and drops them, as the service must: the same input traffic, no calibration.
    #[serde(rename = "raw_relay_2hop_ctx")]
    RawRelay2hopCtx,
    /// Floor of path 2: as [`PathKind::RawRelay1hop`], plus a sink beside the consumer that
    /// reads the gaze and context streams and drops them, where path 2's service runs.
    #[serde(rename = "raw_relay_1hop_ctx")]
    RawRelay1hopCtx,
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
            PathKind::RawRelay2hopCtx => "raw_relay_2hop_ctx",
            PathKind::RawRelay1hopCtx => "raw_relay_1hop_ctx",
            PathKind::UnixSocket2hop => "unix_socket_2hop",
            PathKind::UnixSocket1hop => "unix_socket_1hop",
        }
    }

    /// Hops from the estimator to the consumer.
    pub fn hops(self) -> u32 {
        match self {
            PathKind::Corrected
            | PathKind::RawRelay2hop
            | PathKind::RawRelay2hopCtx
            | PathKind::UnixSocket2hop => 2,
            _ => 1,
        }
    }

    /// True when the calibration service runs (and receives the context streams).
    pub fn has_service(self) -> bool {
        matches!(self, PathKind::Corrected | PathKind::Local)
    }

    /// True when a relay process runs (floor rows with two hops; the context sink of
    /// [`PathKind::RawRelay1hopCtx`]).
    pub fn has_relay(self) -> bool {
        matches!(
            self,
            PathKind::RawRelay2hop
                | PathKind::UnixSocket2hop
                | PathKind::RawRelay2hopCtx
                | PathKind::RawRelay1hopCtx
        )
    }

    /// True when the estimator publishes the context streams too (someone reads them).
    pub fn carries_context(self) -> bool {
        self.has_service() || matches!(self, PathKind::RawRelay2hopCtx | PathKind::RawRelay1hopCtx)
    }

    /// True when the relay forwards gaze frames to the consumer (not the 1-hop sink).
    pub fn relay_forwards(self) -> bool {
        self != PathKind::RawRelay1hopCtx
    }

    /// True for the Unix-socket rows.
    pub fn is_unix(self) -> bool {
        matches!(self, PathKind::UnixSocket2hop | PathKind::UnixSocket1hop)
    }

    /// The iceoryx2 floor a row is compared with: the same hops and input traffic.
    pub fn floor(self) -> PathKind {
        match self {
            PathKind::Corrected => PathKind::RawRelay2hopCtx,
            PathKind::Local => PathKind::RawRelay1hopCtx,
            p => p.bare_floor(),
        }
    }

    /// The iceoryx2 floor with the same hops, gaze frames only.
    pub fn bare_floor(self) -> PathKind {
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
    /// The service's configuration file (`--service-config`); the row still sets the prefix,
    /// the wake policy and the background priority, and the store is off.
    #[serde(default)]
    pub service_config: Option<PathBuf>,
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

    /// The relay's: the row's; the 1-hop context sink waits as path 2's service does.
    pub fn relay_wake(&self) -> WakeKind {
        match (self.path, self.wake) {
            (PathKind::RawRelay1hopCtx, WakeKind::Spinning) => WakeKind::Blocking,
            (_, w) => w,
        }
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
            let what = if self.path.relay_forwards() {
                "relay"
            } else {
                "sink"
            };
            who.push(format!("{what} {}", policy(self.relay_wake())));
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
