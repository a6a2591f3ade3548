//! gazecal's client processes and the libraries they are built from.
//!
//! - **Publishers** (binaries `gazecal-estimator`, `gazecal-scene`, `gazecal-context`): each
//!   streams one session recording (session-recording-v1) and publishes its share of it over
//!   iceoryx2 — `gaze` records as [`GazeFrame`](gazecal_ipc_types::GazeFrame)s, `target` /
//!   `target_gone` as [`TargetUpdate`](gazecal_ipc_types::TargetUpdate)s, `speech` and `action`
//!   as [`SpeechEvent`](gazecal_ipc_types::SpeechEvent)s and
//!   [`ActionEvent`](gazecal_ipc_types::ActionEvent)s — paced by the session clock or as fast as
//!   the slowest subscriber reads. [`publisher`] holds the shared command line and run loop,
//!   [`transport`] opens nodes and services, [`outlet`] is one flow-controlled publish + wake-up port pair.
//! - **Replay** ([`replay::spawn_publishers`]): starts the three publisher processes on one
//!   recording with a shared start instant, for `gazecal replay`.
//! - **Consumers** ([`consumer`]): [`consumer::CorrectedStream`] reads the service's corrected
//!   gaze, [`consumer::LocalCorrector`] corrects raw gaze itself from the published parameters;
//!   both with a choice of [`consumer::Wake`] policy.
//! - **Control** ([`control::ControlClient`]): requests to the service's control API (users,
//!   models, refit policy, input counters, deleting a user), waited for or polled.
//!
//! Conventions shared with the calibration service: service names from
//! [`ServiceNames`](gazecal_ipc_types::ServiceNames), QoS from [`gazecal_ipc_types::qos`], every
//! pub/sub service opened with `open_or_create`, and after every `send` a `notify` on the event
//! service of the same name. Timestamps are `CLOCK_MONOTONIC` ([`clock::monotonic_ns`]).
#![warn(missing_docs)]

pub mod clock;
pub mod consumer;
pub mod control;
pub mod convert;
pub mod outlet;
pub mod publisher;
pub mod replay;
pub mod transport;
