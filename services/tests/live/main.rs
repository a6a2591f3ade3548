//! The service's tests that need no process of their own, in one test binary:
//! one binary links the service, its clients and iceoryx2 once instead of
//! once per file, which is most of the test build's time. Each module is one
//! concern, named as its file. The tests that do need a process to
//! themselves stay apart: `hostile.rs` (its flood tests measure latency),
//! `hot_path_allocations.rs` and `control_allocations.rs` (a counting global
//! allocator), `page_in.rs` (which pages this process has resident).

#[path = "../common/mod.rs"]
mod common;

mod control_at_start;
mod control_before_first_frame;
mod control_when_behind;
mod core_matches_eval;
mod deleted_users;
mod live_matches_eval;
mod lost_messages;
mod multi_user;
mod park_backlog;
mod resent_requests;
mod return_within_session;
mod scene_capacity;
mod security;
mod settings_away;
mod settings_persist;
mod store_writes;
mod user_counters;
mod watched;
