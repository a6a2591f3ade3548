//! When the calibration thread's users reach the store, on a thread of its
//! own so that a slow disk never delays a refit.
//!
//! Policy (the loss window):
//! - every `flush_interval_s` of wall time, each user whose calibration
//!   changed since the last flush is written, all in one transaction;
//! - a user who leaves (or expires) is written at once and their
//!   calibrator freed from memory, so memory is bounded by the users
//!   served at once, not by everyone ever seen;
//! - on a clean stop every user is written before the service exits.
//!
//! So a `kill -9` loses at most the last `flush_interval_s` (plus one
//! commit's duration) of samples and refits; an OS crash may lose what the
//! store's durability note says ([`crate::store`]).
//!
//! The writer thread gets batches through a bounded channel. When it is
//! full (the disk is slower than the flushes), the batch is not sent and
//! its users stay marked as changed for the next flush. Saves and deletions
//! pending together are written in one transaction; one that failed is
//! retried with the next command, or after a second without one, and
//! nothing after it counts as committed until it succeeds. Users parked in a batch not yet committed
//! are kept in memory until it is, so a user returning at once is never
//! resumed from an older state, and a deleted one never found again.

use crate::priority::BackgroundPriority;
use crate::store::{Store, StoreError, StoredRng, StoredUser};
use gazecal_engine::EngineRng;
use std::collections::{HashMap, HashSet};
use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, RecvTimeoutError, SyncSender, TrySendError};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

/// Batches the writer may have queued.
const QUEUE: usize = 16;

/// Counters of the persistence.
#[derive(Debug, Default)]
pub struct PersistStats {
    /// Transactions committed.
    pub commits: AtomicU64,
    /// User states written.
    pub users_written: AtomicU64,
    /// Transactions that failed (retried with the next command, or a second later).
    pub failures: AtomicU64,
}

enum Command {
    Save(u64, Vec<Arc<StoredUser>>),
    Delete(u64, String),
}

/// The calibration thread's handle on the store (see the module doc).
pub struct Persistence {
    reader: Store,
    writer: Option<SyncSender<Command>>,
    thread: Option<JoinHandle<()>>,
    committed: Arc<AtomicU64>,
    stats: Arc<PersistStats>,
    next_seq: u64,
    /// Users written (parked, or changed in the store) or deleted whose
    /// command is not committed yet: the state being written, `None` for a
    /// deletion (so that a read meanwhile does not find the old row).
    in_flight: HashMap<String, (u64, Option<Arc<StoredUser>>)>,
    flush_interval_s: f64,
    last_flush: f64,
}

impl std::fmt::Debug for Persistence {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Persistence")
            .field("path", &self.reader.path())
            .field("in_flight", &self.in_flight.len())
            .finish()
    }
}

impl Persistence {
    /// Opens (or creates, with `mode`, given to `group` if any) the store
    /// at `path` and starts its writer thread, scheduled at `priority`.
    pub fn open(
        path: &Path,
        mode: u32,
        group: Option<&str>,
        flush_interval_s: f64,
        priority: BackgroundPriority,
    ) -> Result<Persistence, StoreError> {
        let mut store = Store::open(path, mode)?;
        if let Some(group) = group {
            store.give_to_group(group)?;
        }
        let reader = Store::open_read_only(path)?;
        let (tx, rx) = sync_channel(QUEUE);
        let committed = Arc::new(AtomicU64::new(0));
        let stats = Arc::new(PersistStats::default());
        let (thread_committed, thread_stats) = (Arc::clone(&committed), Arc::clone(&stats));
        let thread = std::thread::Builder::new()
            .name("gazecal-store".into())
            .spawn(move || {
                priority.apply_or_warn();
                write_loop(&mut store, &rx, &thread_committed, &thread_stats)
            })
            .map_err(|source| StoreError::Io {
                path: path.to_owned(),
                source,
            })?;
        Ok(Persistence {
            reader,
            writer: Some(tx),
            thread: Some(thread),
            committed,
            stats,
            next_seq: 1,
            in_flight: HashMap::new(),
            flush_interval_s,
            last_flush: f64::NEG_INFINITY,
        })
    }

    /// The counters.
    pub fn stats(&self) -> &PersistStats {
        &self.stats
    }

    /// True when a periodic flush is due at wall time `now`.
    pub fn due(&self, now: f64) -> bool {
        now - self.last_flush >= self.flush_interval_s
    }

    /// Notes that a periodic flush happened at `now`.
    pub fn flushed(&mut self, now: f64) {
        // The final flush (at `now` = ∞) must not stop every later one.
        if now.is_finite() {
            self.last_flush = now;
        }
    }

    /// Queues a batch; false when the writer is backed up (nothing sent:
    /// the caller keeps these users marked as changed).
    pub fn save(&mut self, users: Vec<Arc<StoredUser>>) -> bool {
        self.send(|seq| Command::Save(seq, users)).is_some()
    }

    /// Queues a user's state — a leaving user's, or a stored one changed by
    /// the control API — and keeps it until committed; false when the
    /// writer is backed up (nothing sent: the caller keeps the user in
    /// memory, or tells the client to retry).
    pub fn park(&mut self, user: StoredUser) -> bool {
        let user = Arc::new(user);
        let id = user.id.clone();
        match self.send(|seq| Command::Save(seq, vec![Arc::clone(&user)])) {
            Some(seq) => {
                self.in_flight.insert(id, (seq, Some(user)));
                true
            }
            None => false,
        }
    }

    /// Queues the deletion of a user; until it is committed, [`load`]
    /// finds nobody (not the row the store still has).
    ///
    /// [`load`]: Persistence::load
    pub fn delete(&mut self, id: &str) {
        // A deletion must not be dropped: wait for room if need be (rare,
        // and only on the calibration thread).
        let seq = self.next_seq;
        self.next_seq += 1;
        self.in_flight.insert(id.to_owned(), (seq, None));
        if let Some(tx) = &self.writer {
            if tx.send(Command::Delete(seq, id.to_owned())).is_err() {
                tracing::error!("the store's writer thread is gone; a deletion was not written");
            }
        }
    }

    fn send(&mut self, command: impl FnOnce(u64) -> Command) -> Option<u64> {
        let seq = self.next_seq;
        let tx = self.writer.as_ref()?;
        match tx.try_send(command(seq)) {
            Ok(()) => {
                self.next_seq += 1;
                Some(seq)
            }
            Err(TrySendError::Full(_)) => None,
            Err(TrySendError::Disconnected(_)) => {
                tracing::error!("the store's writer thread is gone; calibrations are no longer saved");
                None
            }
        }
    }

    /// A user's latest stored (or being stored) state.
    pub fn load(&mut self, id: &str) -> Result<Option<Arc<StoredUser>>, StoreError> {
        let committed = self.committed.load(Ordering::Acquire);
        self.in_flight.retain(|_, (seq, _)| *seq > committed);
        if let Some((_, user)) = self.in_flight.get(id) {
            return Ok(user.clone());
        }
        Ok(self.reader.load(id)?.map(Arc::new))
    }

    /// Every calibrated user's stored fit ([`Store::fits`]), read once at start.
    pub fn fits(&self) -> Result<Vec<(String, crate::store::StoredFit, u64, u64)>, StoreError> {
        self.reader.fits()
    }

    /// Waits until everything queued is written, then stops the writer.
    pub fn close(&mut self) {
        self.writer = None;
        if let Some(thread) = self.thread.take() {
            if thread.join().is_err() {
                tracing::error!("the store's writer thread panicked");
            }
            tracing::info!(
                commits = self.stats.commits.load(Ordering::Relaxed),
                users_written = self.stats.users_written.load(Ordering::Relaxed),
                failures = self.stats.failures.load(Ordering::Relaxed),
                "calibration store closed"
            );
        }
    }
}

impl Drop for Persistence {
    fn drop(&mut self) {
        self.close();
    }
}

/// How soon the writer tries again what SQLite refused when no command
/// comes meanwhile (an idle service sends none).
const RETRY_EVERY: Duration = Duration::from_secs(1);

/// The writer thread: writes each batch and deletion (merged with what
/// failed before, in one transaction) and publishes the sequence number up
/// to which everything is written.
fn write_loop(store: &mut Store, rx: &Receiver<Command>, committed: &AtomicU64, stats: &PersistStats) {
    let mut pending = Pending::default();
    let mut last_seq = 0;
    loop {
        let command = if pending.is_empty() {
            rx.recv().ok()
        } else {
            match rx.recv_timeout(RETRY_EVERY) {
                Ok(command) => Some(command),
                Err(RecvTimeoutError::Timeout) => None,
                Err(RecvTimeoutError::Disconnected) => break,
            }
        };
        match command {
            Some(command) => last_seq = pending.add(command),
            // Stopped, with nothing pending.
            None if pending.is_empty() => break,
            // Time to retry.
            None => {}
        }
        // One command per attempt, as before: taking in everything queued
        // first would save waits under a lock held elsewhere, but made the
        // backlog that tests/live/park_backlog.rs provokes depend on
        // scheduling (the writer could drain as fast as users left); left
        // for later.
        if pending.write(store, stats) {
            committed.store(last_seq, Ordering::Release);
        }
    }
    if !pending.write(store, stats) {
        tracing::error!(
            users = pending.saves.len(),
            deletions = pending.deletes.len(),
            "the final write of the calibration store failed"
        );
    }
}

/// What the writer has still to write: states to save and users to
/// delete, kept from a failed attempt for the next. A user is never in both.
#[derive(Default)]
struct Pending {
    saves: HashMap<String, Arc<StoredUser>>,
    deletes: HashSet<String>,
    /// Attempts that failed since the last success (logged at the first
    /// and then at every [`LOG_FAILURE_EVERY`]th).
    failed: u64,
}

/// Failed attempts in a row between two error lines (an attempt a second
/// while nothing else comes and a write fails at once: a minute; a lock held
/// elsewhere makes each attempt wait 5 s first).
const LOG_FAILURE_EVERY: u64 = 60;

impl Pending {
    fn is_empty(&self) -> bool {
        self.saves.is_empty() && self.deletes.is_empty()
    }

    /// Takes in a command; its sequence number.
    fn add(&mut self, command: Command) -> u64 {
        match command {
            Command::Save(seq, users) => {
                for user in users {
                    // A later state of a user replaces their row: a deletion
                    // still to retry is overtaken by it.
                    self.deletes.remove(&user.id);
                    self.saves.insert(user.id.clone(), user);
                }
                seq
            }
            Command::Delete(seq, id) => {
                self.saves.remove(&id);
                self.deletes.insert(id);
                seq
            }
        }
    }

    /// Writes what is pending in one transaction; true when nothing is left.
    fn write(&mut self, store: &mut Store, stats: &PersistStats) -> bool {
        if self.is_empty() {
            return true;
        }
        let users = self.saves.values().map(|u| &**u);
        match store.write(users, self.deletes.iter().map(String::as_str)) {
            Ok(()) => {
                stats.commits.fetch_add(1, Ordering::Relaxed);
                stats
                    .users_written
                    .fetch_add(self.saves.len() as u64, Ordering::Relaxed);
                self.saves.clear();
                self.deletes.clear();
                if self.failed > 0 {
                    tracing::info!(
                        attempts = self.failed + 1,
                        "the calibration store is written again"
                    );
                }
                self.failed = 0;
                true
            }
            Err(e) => {
                stats.failures.fetch_add(1, Ordering::Relaxed);
                self.failed += 1;
                if self.failed % LOG_FAILURE_EVERY == 1 {
                    tracing::error!(
                        users = self.saves.len(),
                        deletions = self.deletes.len(),
                        failed_in_a_row = self.failed,
                        "writing the calibration store failed (retried every second): {e}"
                    );
                }
                false
            }
        }
    }
}

/// The stored position of a generator.
pub fn rng_state(rng: &EngineRng) -> StoredRng {
    StoredRng {
        seed: rng.get_seed(),
        stream: rng.get_stream(),
        word_pos: rng.get_word_pos(),
    }
}

/// A generator at a stored position.
pub fn rng_from(state: &StoredRng) -> EngineRng {
    use rand::SeedableRng;
    let mut rng = EngineRng::from_seed(state.seed);
    rng.set_stream(state.stream);
    rng.set_word_pos(state.word_pos);
    rng
}

/// Milliseconds since the Unix epoch, now.
pub fn unix_ms_now() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_millis() as u64)
}
