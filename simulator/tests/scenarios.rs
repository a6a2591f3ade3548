//! The simulator's tests in one test binary (one link instead of one per
//! file): scenarios against the statistics the paper reports (`baselines`,
//! `stats`), determinism by seed, and the validity of what is written. Each
//! module is one concern, named as its file; `common` holds their helpers.

mod common;

mod baselines;
mod determinism;
mod stats;
mod validity;
