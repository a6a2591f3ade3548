//! The `gazecal` binary end to end, in one test binary (each test binary links
//! the whole command line, the service and iceoryx2 again): `cli_eval` the
//! offline commands (`eval`, `simulate`, `convert`, `priors`), `cli_live` the
//! live ones over real shared memory. The fault tests (`tests/process/faults.rs`)
//! keep a binary of their own: they kill processes and replay in real time.

mod cli_eval;
mod cli_live;
