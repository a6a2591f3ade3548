//! The configuration of the service (one TOML file; every field optional,
//! defaults below). `gazecal config default` prints [`DEFAULT_TOML`], which a
//! test keeps equal to [`ServiceConfig::default`].

use crate::priority::BackgroundPriority;
use gazecal_engine::prior::LabelConfig;
use gazecal_engine::{ModelChoice, OnlineConfig};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The service's default [`WakePolicy::Hybrid`] spin, in µs: longer than
/// the gaps within a 30 Hz tick's burst (a publisher's tick of 64 users is
/// sent in about 180 µs).
pub const DEFAULT_SPIN_US: u64 = 200;

/// How a waiting thread wakes up when a sample arrives.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "policy")]
pub enum WakePolicy {
    /// Sleep on an iceoryx2 event until a publisher notifies: no CPU when
    /// idle, but ≈ 35 µs per wake-up across cores on these machines.
    Blocking,
    /// Poll continuously: ≈ 1 µs latency, one core fully used. Never spin
    /// more processes than there are cores.
    Spinning,
    /// Spin for `spin_us` after the last sample, then block: microsecond
    /// latency during bursts (a 30 Hz stream of many users), no CPU when
    /// idle.
    Hybrid {
        /// Microseconds to keep polling before blocking.
        spin_us: u64,
    },
}

/// What the corrected-gaze stream carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Serving {
    /// Correct each frame on arrival with the latest parameters (the live
    /// mode: microseconds, never waits for labelling or refits).
    Immediate,
    /// Correct each frame after the streams were aligned and the labels and
    /// refits before it were applied — exactly `gazecal eval --mode online`
    /// on the same input, at the cost of the alignment delay. For
    /// verification and research replays.
    Ordered,
}

/// Upper bound of `max_targets`: every frame's VFOA scans every tracked target.
pub const MAX_TARGETS_LIMIT: usize = 4096;

/// Everything the service is configured with.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ServiceConfig {
    /// Service-name prefix of the deployment (`<prefix>/v1/gaze`, …).
    pub prefix: String,
    /// Most users served at once; frames of further users are refused
    /// (counted, logged) until someone leaves.
    pub capacity: usize,
    /// Seconds without a frame after which a user is expired.
    pub idle_timeout_s: f64,
    /// Wake-up policy of the service's IPC thread.
    pub wake: WakePolicy,
    /// Scheduling class of the calibration and store threads (see
    /// [`crate::priority`]): by default they yield to every other thread, so
    /// a refit never delays a frame.
    pub background_priority: BackgroundPriority,
    /// Immediate or ordered serving.
    pub serving: Serving,
    /// Seed of every user's calibration randomness.
    pub seed: u64,
    /// VFOA threshold, degrees.
    pub vfoa_threshold_deg: f64,
    /// Most targets (people, objects) the IPC thread tracks at once for the
    /// VFOA of each frame it corrects (immediate serving); updates of
    /// further targets are left out of it (warned about) until one is
    /// removed. It bounds the hot path's work per frame: labels, and the
    /// VFOA of ordered serving, come from the calibration thread, which
    /// tracks every target, as `gazecal eval` does. Sized at start.
    pub max_targets: usize,
    /// Records a stream may queue while the others catch up.
    pub align_capacity: usize,
    /// Seconds a silent stream may hold the others back.
    pub align_max_lag_s: f64,
    /// Bounds on inbound samples beyond their validation: times, rate limit
    /// per user, samples read per port and round (see [`crate::guard`]).
    pub input: crate::guard::InputConfig,
    /// How weak labels are produced.
    pub labels: LabelConfig,
    /// Online calibration: N_min, N_max, refit policy, model choice, fit.
    pub online: OnlineConfig,
    /// Where user calibrations are kept across restarts.
    pub store: StoreConfig,
}

/// Where and how user calibrations are kept across restarts (see
/// `services/src/persist.rs` for the loss window).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct StoreConfig {
    /// Keep calibrations at all; off, a restart starts every user cold.
    pub enabled: bool,
    /// The store file; empty: `$XDG_STATE_HOME/gazecal/<prefix>.sqlite`
    /// (`~/.local/state/gazecal/…` without `XDG_STATE_HOME`).
    pub path: PathBuf,
    /// Seconds between commits of changed users: at most this much
    /// learning is lost when the service is killed.
    pub flush_interval_s: f64,
    /// Mode of the store's files: `0o600` owner only; `0o640` lets the
    /// file's group read it (e.g. for `gazecal users list` by another
    /// account of that group).
    pub file_mode: u32,
    /// Group given the store (name or number); empty: the creator's.
    pub group: String,
}

impl Default for StoreConfig {
    fn default() -> Self {
        StoreConfig {
            enabled: true,
            path: PathBuf::new(),
            flush_interval_s: 1.0,
            file_mode: 0o600,
            group: String::new(),
        }
    }
}

impl StoreConfig {
    /// The store file for a deployment with service-name `prefix`.
    pub fn resolve(&self, prefix: &str) -> PathBuf {
        if !self.path.as_os_str().is_empty() {
            return self.path.clone();
        }
        let base = std::env::var_os("XDG_STATE_HOME")
            .filter(|v| !v.is_empty())
            .map(PathBuf::from)
            .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".local/state")))
            .unwrap_or_else(|| PathBuf::from("."));
        base.join("gazecal")
            .join(format!("{}.sqlite", prefix.replace('/', "_")))
    }
}

impl Default for ServiceConfig {
    fn default() -> Self {
        ServiceConfig {
            prefix: gazecal_ipc_types::DEFAULT_PREFIX.to_owned(),
            capacity: 64,
            idle_timeout_s: 30.0,
            wake: WakePolicy::Hybrid {
                spin_us: DEFAULT_SPIN_US,
            },
            background_priority: BackgroundPriority::Idle,
            serving: Serving::Immediate,
            seed: 0,
            vfoa_threshold_deg: 10.0,
            max_targets: crate::scene::DEFAULT_MAX_TARGETS,
            align_capacity: 65_536,
            align_max_lag_s: 0.5,
            input: crate::guard::InputConfig::default(),
            labels: LabelConfig::default(),
            online: OnlineConfig {
                model: ModelChoice::Auto,
                ..OnlineConfig::default()
            },
            store: StoreConfig::default(),
        }
    }
}

/// Why a configuration could not be used.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read {path}: {source}")]
    Read {
        /// The file.
        path: String,
        /// The OS error.
        source: std::io::Error,
    },
    /// The file is not valid TOML for this configuration.
    #[error("{path}: {source}")]
    Parse {
        /// The file.
        path: String,
        /// What is wrong, with line and column.
        source: toml::de::Error,
    },
    /// A value is out of range.
    #[error("{path}: `{field}` {problem}")]
    Invalid {
        /// The file.
        path: String,
        /// The field.
        field: &'static str,
        /// What is wrong.
        problem: &'static str,
    },
}

impl ServiceConfig {
    /// Reads and checks a configuration file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let name = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: name.clone(),
            source,
        })?;
        Self::parse(&text, &name)
    }

    /// Parses and checks configuration text; `name` appears in errors.
    pub fn parse(text: &str, name: &str) -> Result<Self, ConfigError> {
        let config: ServiceConfig = toml::from_str(text).map_err(|source| ConfigError::Parse {
            path: name.to_owned(),
            source,
        })?;
        config.check(name)?;
        Ok(config)
    }

    fn check(&self, name: &str) -> Result<(), ConfigError> {
        let invalid = |field, problem| ConfigError::Invalid {
            path: name.to_owned(),
            field,
            problem,
        };
        if gazecal_ipc_types::ServiceNames::new(&self.prefix).is_err() {
            return Err(invalid(
                "prefix",
                "must be non-empty letters, digits, '_', '-' or '/'",
            ));
        }
        if self.capacity == 0 || self.capacity > gazecal_ipc_types::qos::MAX_USERS {
            return Err(invalid("capacity", "must be between 1 and 64"));
        }
        if self.idle_timeout_s.is_nan() || self.idle_timeout_s <= 0.0 {
            return Err(invalid("idle_timeout_s", "must be positive"));
        }
        if !(0.0..=180.0).contains(&self.vfoa_threshold_deg) || self.vfoa_threshold_deg == 0.0 {
            return Err(invalid("vfoa_threshold_deg", "must be in (0, 180]"));
        }
        if !(1..=MAX_TARGETS_LIMIT).contains(&self.max_targets) {
            return Err(invalid("max_targets", "must be between 1 and 4096"));
        }
        if self.align_capacity == 0 || self.align_max_lag_s.is_nan() || self.align_max_lag_s < 0.0 {
            return Err(invalid("align_capacity", "and align_max_lag_s must be positive"));
        }
        if let Err((field, problem)) = self.input.check() {
            return Err(invalid(field, problem));
        }
        if self.store.flush_interval_s.is_nan() || self.store.flush_interval_s <= 0.0 {
            return Err(invalid("store.flush_interval_s", "must be positive"));
        }
        if self.store.file_mode & !0o660 != 0 || self.store.file_mode & 0o600 != 0o600 {
            return Err(invalid(
                "store.file_mode",
                "must give the owner read and write and nobody but the group anything (0o600 … 0o660)",
            ));
        }
        if self.online.robust.iterations == 0 {
            return Err(invalid("online.robust.iterations", "must be at least 1"));
        }
        let warm = &self.online.warm;
        if warm.tolerance.is_nan() || warm.tolerance < 0.0 {
            return Err(invalid("online.warm.tolerance", "must be at least 0"));
        }
        if !(warm.inlier_share > 0.0 && warm.inlier_share <= 1.0) {
            return Err(invalid(
                "online.warm.inlier_share",
                "must be above 0 and at most 1",
            ));
        }
        if !(warm.miss_probability > 0.0 && warm.miss_probability < 1.0) {
            return Err(invalid("online.warm.miss_probability", "must be between 0 and 1"));
        }
        if warm.full_every == 0 {
            return Err(invalid("online.warm.full_every", "must be at least 1"));
        }
        if warm.max_new_share.is_nan() || warm.max_new_share <= 0.0 {
            return Err(invalid("online.warm.max_new_share", "must be positive"));
        }
        Ok(())
    }
}

/// The default configuration as a commented TOML file.
pub const DEFAULT_TOML: &str = r#"# gazecal service configuration. Every field is optional; these are the defaults.

# Service-name prefix of this deployment: services are <prefix>/v1/gaze, …
prefix = "gazecal"
# Most users served at once; frames of further users are refused.
capacity = 64
# Seconds without a frame after which a user is expired.
idle_timeout_s = 30.0
# immediate: correct on arrival with the latest parameters (live);
# ordered: correct after alignment, exactly as `gazecal eval --mode online`.
serving = "immediate"
# Seed of every user's calibration randomness.
seed = 0
# VFOA threshold, degrees.
vfoa_threshold_deg = 10.0
# Most targets (people and objects) tracked at once for each frame's VFOA
# in immediate serving; updates of further targets are left out of it, with
# a warning (labels and ordered serving use every target).
max_targets = 128
# Records a stream may queue while the others catch up, and how long (s) a
# silent stream may hold the others back.
align_capacity = 65536
align_max_lag_s = 0.5
# Scheduling of the calibration and store threads: "idle" (Linux SCHED_IDLE:
# they run only on CPU time no other thread wants, so a refit never delays a
# frame; on a saturated machine calibration pauses and the last parameters
# keep being served), "low" (nice 19: a small share even under saturation,
# a frame may occasionally wait for a refit) or "normal".
background_priority = "idle"

# Wake-up of the IPC thread: { policy = "blocking" } (no idle CPU, ~35 µs
# per cross-core wake-up here), { policy = "spinning" } (~1 µs, one core
# busy), or { policy = "hybrid", spin_us = N } (spin N µs, then block).
[wake]
policy = "hybrid"
spin_us = 200

# Inbound samples beyond their validation (refusals are counted per reason:
# `gazecal watch`, control op stats). Session time t may lag the latest of
# its stream by max_past_s and lead the latest of any stream by max_future_s
# (plus the wall time since); a source_timestamp_ns (0 = unknown) may lag the
# service's clock by max_age_s and lead it by max_ahead_s. Each user may send
# rate_hz frames per second of session time (0 = no limit; 90 = 3x a 30 Hz
# estimator) with bursts of `burst`. The IPC thread reads at most
# drain_per_round samples from a port before turning to the others, and
# warns about each reason at most every log_interval_s.
[input]
max_past_s = 30.0
max_future_s = 30.0
max_age_s = 10.0
max_ahead_s = 1.0
rate_hz = 90.0
burst = 30.0
drain_per_round = 256
log_interval_s = 1.0

# Weak labels (method.md §3).
[labels]
conversation = true
manipulation = true
# Seconds frames are kept for events that arrive late, and at most how many.
event_delay = 1.0
history_capacity = 256

[labels.window]
# Frames in [t0 - before_start, t0 - before_end] before a grasp/release.
before_start = 1.0
before_end = 0.6

[labels.constraints]
# gaze_cue = 0.349  # radians: keep labels within this angle of the raw gaze

[labels.constraints.physical]
# Bounds on the label direction in the HCS, radians (30° = 0.5236).
yaw_min = -0.5235987755982988
yaw_max = 0.5235987755982988
pitch_min = -0.5235987755982988
pitch_max = 0.5235987755982988

# Online calibration (method.md §6).
[online]
nmin = 10
nmax = 1000        # remove the line for an unbounded set
model = "auto"     # or { fixed = "lin_head_gaze_reg" }, "cst", …

[online.refit]
every_samples = 30
every_seconds = 1.0

[online.robust]
iterations = 500
residual = "joint"           # or "per_axis" (the authors' code)
lambda = 3.046174197867086   # ridge precision, angles in radians
regularise_proposals = false

[online.auto]
min_samples_linear = 30
min_label_share = 0.1
min_label_samples = 20
min_spread = 0.05235987755982989
folds = 3
margin = 0.05
rechoose_every = 10

# Warm refits (beyond the paper; the engine's `online` module doc): a refit
# starts from the previous fit's winning proposal; while its median of
# squared residuals grew by at most `tolerance`, only enough random
# proposals follow to find an all-inlier subset with inlier_share inliers
# except with probability miss_probability (10, 52, 218 for subsets of 1,
# 3, 5). A full search runs at least every full_every refits and once the
# samples accepted since the last one are max_new_share of the set.
# enabled = false: every refit is a full search, as in the paper.
[online.warm]
enabled = true
tolerance = 0.25
inlier_share = 0.5
miss_probability = 0.001
full_every = 10
max_new_share = 0.25

# User calibrations kept across restarts and returns (README: reliability).
[store]
enabled = true
# Empty: $XDG_STATE_HOME/gazecal/<prefix>.sqlite (~/.local/state/gazecal/…).
path = ""
# Seconds between commits of changed users: the most a kill -9 loses.
flush_interval_s = 1.0
# 0o600: owner only; 0o640 or 0o660 open it to the file's group.
file_mode = 0o600
# Group given the store's directory and files (name or number); empty: yours.
group = ""
"#;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_printed_default_is_the_default() {
        let parsed = ServiceConfig::parse(DEFAULT_TOML, "default").unwrap();
        assert_eq!(parsed, ServiceConfig::default());
    }

    #[test]
    fn bad_values_name_the_field() {
        let e = ServiceConfig::parse("capacity = 0", "x.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("x.toml") && e.contains("capacity"), "{e}");
        for bad in ["max_targets = 0", "max_targets = 4097"] {
            let e = ServiceConfig::parse(bad, "x.toml").unwrap_err().to_string();
            assert!(e.contains("max_targets"), "{e}");
        }
        assert_eq!(
            ServiceConfig::parse("max_targets = 300", "x.toml")
                .map(|c| c.max_targets)
                .ok(),
            Some(300)
        );
        let e = ServiceConfig::parse("capacty = 3", "x.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("capacty"), "{e}");
        let e = ServiceConfig::parse("[wake]\npolicy = \"hybrid\"\nspin_us = 50\n", "x").unwrap();
        assert_eq!(e.wake, WakePolicy::Hybrid { spin_us: 50 });
        let e = ServiceConfig::parse("[input]\nburst = 0.0\n", "x.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("input.burst"), "{e}");
        let e = ServiceConfig::parse("[online.warm]\ninlier_share = 1.5\n", "x.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("online.warm.inlier_share"), "{e}");
        let cold = ServiceConfig::parse("[online.warm]\nenabled = false\n", "x.toml").unwrap();
        assert!(!cold.online.warm.enabled);
        assert!(
            ServiceConfig::default().online.warm.enabled,
            "the service refits warm by default"
        );
    }
}
