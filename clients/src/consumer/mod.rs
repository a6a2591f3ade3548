//! Consumer-side gaze streams: the service's corrected gaze ([`CorrectedStream`]) or raw gaze
//! corrected in place from the published parameters ([`LocalCorrector`]), each with a
//! [`Wake`] policy.
//!
//! # Which wake policy on a 2-core machine
//!
//! Measured on the project's 2-vCPU virtual machines (see the shared iceoryx2 notes):
//!
//! - [`Wake::Blocking`] waits on the stream's event service. It costs no CPU while idle, but a
//!   wake-up that crosses cores costs ~35 µs (p99 60–75 µs), ~4 µs on the same core. Use it by
//!   default, whenever a few tens of µs do not matter, and always when several consumers run.
//! - [`Wake::Spinning`] busy-polls `receive()` (with `spin_loop` and `yield_now`): ~1 µs
//!   one-way, but it keeps a core busy. Three spinning processes on two cores starve one
//!   another; at most one process (this consumer) should spin, and only when its core is
//!   otherwise free. Next to a service that also spins, the yield hands a core to the service's
//!   idle-class calibration thread for a scheduler slice now and then (path 1 p99.9 ≈ 2.6 ms on
//!   2 vCPUs; without the yield the tail goes but calibration gets no core: `benches/README.md`).
//! - [`Wake::Hybrid`] spins for a bounded time, then blocks: samples that follow each other
//!   closely (a 30 Hz stream of several users, a burst) get the spin latency, and an idle stream
//!   costs at most `spin` of CPU per sample. A bound of 50–200 µs catches back-to-back samples
//!   without holding a core between 33 ms frames; it is the choice for a latency-sensitive
//!   consumer next to the service and the estimators.
//!
//! The cheapest hop is the one not taken: [`LocalCorrector`] applies the per-user model where
//! the gaze is consumed (one wake-up from the estimator instead of two through the service),
//! at the price of no VFOA (which only the service computes).
//!
//! Both types own an iceoryx2 node of the single-threaded `ipc::Service` variant: they are not
//! `Send`; create them on the thread that uses them.

mod corrected;
mod local;
mod wake;

pub use corrected::CorrectedStream;
pub use local::{correct, LocalCorrector};
pub use wake::{timed_wait, wait_for, Wake};
