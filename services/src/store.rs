//! The calibration store: one SQLite file per deployment holding each
//! user's learned calibration (model, parameters, sample set, the position
//! of their random generator) and what the control API set for them (a
//! forced model, a refit policy), so that a restarted service — also after
//! `kill -9` — and a returning user resume instead of starting cold.
//!
//! Why SQLite (through `rusqlite`, bundled): it is transactional and
//! crash-safe (write-ahead log: a committed transaction survives the
//! process being killed at any instruction), and — unlike redb or sled,
//! which lock the file to one process — other processes may read it while
//! the service writes, which is what `gazecal users list/export` do on a
//! running service.
//!
//! Durability: `synchronous = NORMAL` in WAL mode. A transaction committed
//! before the service process dies is never lost; after a power loss or an
//! OS crash the last transactions before the last checkpoint's fsync may be.
//! What is committed when is the persistence policy's business
//! ([`crate::persist`]).
//!
//! Files are created owner-only (`0600`, directory `0700`) unless the
//! configuration names a wider mode; SQLite gives its `-wal` and `-shm`
//! files the database file's mode.

use gazecal_engine::auto::ChoiceReason;
use gazecal_engine::{CalibratorState, Fit, ModelKind, Params, Sample, TargetId};
use rusqlite::{params, Connection, OpenFlags, OptionalExtension};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::Duration;

/// Version of the stored state's encoding; a row of another version is
/// refused (named in the error), never misread. Version 2 added
/// [`StoredUser::warm`], version 3 [`StoredUser::settings`]; older rows
/// still load, without them ([`Store::load`]).
pub const STATE_VERSION: u32 = 3;

/// The oldest state version [`Store::load`] reads: version 1 is version 2
/// without the trailing [`StoredUser::warm`], version 2 is version 3
/// without the trailing [`StoredUser::settings`].
const OLDEST_STATE_VERSION: u32 = 1;

/// Version of the table layout, kept in the `meta` table.
const SCHEMA_VERSION: &str = "1";

/// A stored fit (the parameters in use and the figures of the fit).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StoredFit {
    /// The model.
    pub model: ModelKind,
    /// Parameters as rows `[a11 a12 b11 b12 c1; a21 a22 b21 b22 c2]`.
    pub rows: [[f64; 5]; 2],
    /// Samples in the set when fitted.
    pub n_samples: u64,
    /// Inliers per axis.
    pub n_inliers: [u64; 2],
    /// Weighted median of squared residuals per axis, rad².
    pub median_sq_residual: [f64; 2],
    /// Degenerate subsets skipped.
    pub degenerate_subsets: u32,
}

/// The warm refits' memory of one user (see the engine's `online` module):
/// what the next refit starts from, so that a resumed user refits exactly as
/// if the service had never stopped. Kept out of [`StoredFit`], whose
/// encoding is also stored alone (the `fit` column) and stays as it was.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StoredWarm {
    /// The fit's winning LMedS proposal, rows as in [`StoredFit::rows`].
    pub proposal: [[f64; 5]; 2],
    /// The fit was a warm refit.
    pub warm_fit: bool,
    /// Warm refits since the last full search.
    pub warm_refits: u32,
    /// Samples accepted when the last full search ran.
    pub accepted_at_full: u64,
}

/// One stored calibration sample; the label is an index into
/// [`StoredUser::labels`] (target ids are per process, names are not).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StoredSample {
    /// Gaze yaw, pitch; head yaw, pitch; target yaw, pitch (radians).
    pub angles: [f64; 6],
    /// Index of the label's name.
    pub label: u32,
}

/// Position of a user's ChaCha8 generator.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct StoredRng {
    /// Seed.
    pub seed: [u8; 32],
    /// Stream.
    pub stream: u64,
    /// Word position.
    pub word_pos: u128,
}

/// The stored encoding of `user`: version 2's (the current one without
/// its trailing `settings`, which older builds read) when the user has no
/// settings, else the current version's.
fn encode(user: &StoredUser) -> Result<Vec<u8>, postcard::Error> {
    if user.settings.is_some() {
        return postcard::to_allocvec(&StoredUser {
            version: STATE_VERSION,
            ..user.clone()
        });
    }
    let mut blob = postcard::to_allocvec(&StoredUser {
        version: 2,
        ..user.clone()
    })?;
    // `settings: None`, the last field, is the last byte.
    blob.pop();
    Ok(blob)
}

/// Everything stored of one user.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StoredUser {
    /// Encoding version ([`STATE_VERSION`]).
    pub version: u32,
    /// The user's id.
    pub id: String,
    /// Parameter generation (how many refits produced parameters).
    pub generation: u64,
    /// Wall-clock time of this state, ms since the Unix epoch.
    pub updated_unix_ms: u64,
    /// The fit in use, if calibrated.
    pub fit: Option<StoredFit>,
    /// The automatic choice's model and reason.
    pub chosen: Option<(ModelKind, ChoiceReason)>,
    /// Refits since that choice.
    pub refits_since_choice: u32,
    /// Set size at that choice.
    pub size_at_choice: u64,
    /// Samples since the last refit.
    pub new_samples: u32,
    /// Session time of the last refit.
    pub last_refit: Option<f64>,
    /// Samples accepted in all.
    pub accepted: u64,
    /// Names of the targets the samples are labelled with.
    pub labels: Vec<String>,
    /// The sample set.
    pub samples: Vec<StoredSample>,
    /// The generator.
    pub rng: StoredRng,
    /// The warm refits' memory; `None` in a version-1 row (the user's next
    /// refit is then a full search, and a warm refit starts from the final
    /// fit). After it only [`StoredUser::settings`], so that a version-1
    /// encoding is version 2's without it.
    pub warm: Option<StoredWarm>,
    /// What the control API set for this user (a forced model, a refit
    /// policy), kept across leaving and coming back and across restarts;
    /// `None` when nothing was set, and in rows before version 3. Last, so
    /// that a version-2 encoding is this one without it.
    pub settings: Option<StoredSettings>,
}

/// A user's settings from the control API, over the service's configured
/// ones (see [`StoredUser::settings`]); each `None` follows the configuration.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StoredSettings {
    /// `ForceModel`: the model fitted, or back to the automatic choice.
    pub model: Option<StoredModelChoice>,
    /// `SetRefitPolicy`.
    pub refit: Option<StoredRefit>,
}

/// A model choice as stored (its own type, so that the engine's
/// configuration types can change without changing the encoding; the
/// encoding is the variant's index, so variants may only be added last).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StoredModelChoice {
    /// The automatic choice.
    Auto,
    /// Always this model.
    Fixed(ModelKind),
}

/// A refit policy as stored: after this many new samples, after this many
/// seconds; both `None` refits on every new sample.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StoredRefit {
    /// Refit after this many new samples.
    pub every_samples: Option<u32>,
    /// Refit after this many seconds.
    pub every_seconds: Option<f64>,
}

/// One line of [`Store::list`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct UserSummary {
    /// The user's id.
    pub id: String,
    /// Model in use (`null` while uncalibrated).
    pub model: Option<String>,
    /// Samples in the stored set.
    pub sample_count: u64,
    /// Parameter generation.
    pub generation: u64,
    /// Last update, ms since the Unix epoch.
    pub updated_unix_ms: u64,
}

/// What went wrong with the store; every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    /// The directory or file could not be created or given its mode.
    #[error("calibration store {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// SQLite refused an operation.
    #[error("calibration store {path}: {source}")]
    Sqlite {
        /// The file.
        path: PathBuf,
        /// SQLite's error.
        source: rusqlite::Error,
    },
    /// The file is a store of another layout version.
    #[error("calibration store {path}: layout version {found}, this build reads {SCHEMA_VERSION}")]
    Schema {
        /// The file.
        path: PathBuf,
        /// The version found.
        found: String,
    },
    /// A user's row cannot be decoded.
    #[error("calibration store {path}: user {id}: {problem}")]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// The user.
        id: String,
        /// What is wrong.
        problem: String,
    },
}

/// An open store (see the module doc).
#[derive(Debug)]
pub struct Store {
    conn: Connection,
    path: PathBuf,
}

impl Store {
    /// Opens or creates the store at `path`, creating a missing directory
    /// (mode `0700`) and file with `mode` (e.g. `0o600`).
    pub fn open(path: &Path, mode: u32) -> Result<Store, StoreError> {
        let io = |source| StoreError::Io {
            path: path.to_owned(),
            source,
        };
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            if !dir.exists() {
                use std::os::unix::fs::DirBuilderExt;
                std::fs::DirBuilder::new()
                    .recursive(true)
                    .mode(if mode & 0o070 != 0 { 0o750 } else { 0o700 })
                    .create(dir)
                    .map_err(io)?;
            }
        }
        {
            use std::os::unix::fs::OpenOptionsExt;
            std::fs::OpenOptions::new()
                .create(true)
                .append(true)
                .mode(mode)
                .open(path)
                .map_err(io)?;
        }
        let conn = Connection::open(path).map_err(|source| StoreError::Sqlite {
            path: path.to_owned(),
            source,
        })?;
        let store = Store {
            conn,
            path: path.to_owned(),
        };
        store.configure()?;
        store.create_tables()?;
        Ok(store)
    }

    /// Opens an existing store for reading only (another process may be
    /// writing it).
    pub fn open_read_only(path: &Path) -> Result<Store, StoreError> {
        let conn = Connection::open_with_flags(
            path,
            OpenFlags::SQLITE_OPEN_READ_ONLY | OpenFlags::SQLITE_OPEN_NO_MUTEX,
        )
        .map_err(|source| StoreError::Sqlite {
            path: path.to_owned(),
            source,
        })?;
        let store = Store {
            conn,
            path: path.to_owned(),
        };
        store
            .conn
            .busy_timeout(Duration::from_secs(5))
            .map_err(|e| store.sql(e))?;
        store.check_schema()?;
        Ok(store)
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Gives the store's directory and files to the group `group` and makes
    /// the directory set-group-id, so that the files SQLite creates later
    /// (`-wal`, `-shm`) belong to it too. With a `file_mode` of `0o640` or
    /// `0o660` the group's members may then read (or write) the store.
    pub fn give_to_group(&self, group: &str) -> Result<(), StoreError> {
        let io = |source| StoreError::Io {
            path: self.path.clone(),
            source,
        };
        let gid = group_id(group).map_err(io)?;
        let dir = self
            .path
            .parent()
            .filter(|d| !d.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        let mut paths = vec![dir.to_owned(), self.path.clone()];
        for suffix in ["-wal", "-shm"] {
            let mut name = self.path.clone().into_os_string();
            name.push(suffix);
            paths.push(PathBuf::from(name));
        }
        for path in paths.iter().filter(|p| p.exists()) {
            std::os::unix::fs::chown(path, None, Some(gid)).map_err(|source| StoreError::Io {
                path: path.clone(),
                source,
            })?;
        }
        use std::os::unix::fs::PermissionsExt;
        let mode = std::fs::metadata(dir).map_err(io)?.permissions().mode() & 0o7777;
        std::fs::set_permissions(dir, std::fs::Permissions::from_mode(mode | 0o2000 | 0o050)).map_err(io)
    }

    fn sql(&self, source: rusqlite::Error) -> StoreError {
        StoreError::Sqlite {
            path: self.path.clone(),
            source,
        }
    }

    fn configure(&self) -> Result<(), StoreError> {
        self.conn
            .busy_timeout(Duration::from_secs(5))
            .map_err(|e| self.sql(e))?;
        self.conn
            .pragma_update(None, "journal_mode", "WAL")
            .map_err(|e| self.sql(e))?;
        self.conn
            .pragma_update(None, "synchronous", "NORMAL")
            .map_err(|e| self.sql(e))?;
        Ok(())
    }

    fn create_tables(&self) -> Result<(), StoreError> {
        self.conn
            .execute_batch(
                "CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
                 CREATE TABLE IF NOT EXISTS users (
                     id TEXT PRIMARY KEY,
                     model TEXT,
                     sample_count INTEGER NOT NULL,
                     generation INTEGER NOT NULL,
                     updated_unix_ms INTEGER NOT NULL,
                     fit BLOB,
                     state BLOB NOT NULL
                 );",
            )
            .map_err(|e| self.sql(e))?;
        self.conn
            .execute(
                "INSERT OR IGNORE INTO meta (key, value) VALUES ('schema', ?1)",
                params![SCHEMA_VERSION],
            )
            .map_err(|e| self.sql(e))?;
        self.check_schema()
    }

    fn check_schema(&self) -> Result<(), StoreError> {
        let found: Option<String> = self
            .conn
            .query_row("SELECT value FROM meta WHERE key = 'schema'", [], |row| {
                row.get(0)
            })
            .optional()
            .map_err(|e| self.sql(e))?;
        match found {
            Some(v) if v == SCHEMA_VERSION => Ok(()),
            other => Err(StoreError::Schema {
                path: self.path.clone(),
                found: other.unwrap_or_else(|| "none".into()),
            }),
        }
    }

    /// Writes `users` in one transaction: all of them or, on error, none.
    pub fn save<'a>(&mut self, users: impl IntoIterator<Item = &'a StoredUser>) -> Result<(), StoreError> {
        self.write(users, std::iter::empty())
    }

    /// Writes `users` and deletes the users `deleted` in one transaction:
    /// all of it or, on error, nothing (one wait for a lock held elsewhere,
    /// not one per statement). A user should not be in both.
    pub fn write<'a>(
        &mut self,
        users: impl IntoIterator<Item = &'a StoredUser>,
        deleted: impl IntoIterator<Item = &'a str>,
    ) -> Result<(), StoreError> {
        let path = self.path.clone();
        let sql = |source| StoreError::Sqlite {
            path: path.clone(),
            source,
        };
        let tx = self.conn.transaction().map_err(sql)?;
        {
            let mut insert = tx
                .prepare_cached(
                    "INSERT INTO users (id, model, sample_count, generation, updated_unix_ms, fit, state)
                     VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7)
                     ON CONFLICT(id) DO UPDATE SET model = ?2, sample_count = ?3, generation = ?4,
                         updated_unix_ms = ?5, fit = ?6, state = ?7",
                )
                .map_err(sql)?;
            for user in users {
                let encode_error = |e: postcard::Error| StoreError::Corrupt {
                    path: path.clone(),
                    id: user.id.clone(),
                    problem: format!("cannot encode: {e}"),
                };
                let blob = encode(user).map_err(encode_error)?;
                let fit = user
                    .fit
                    .map(|f| postcard::to_allocvec(&f))
                    .transpose()
                    .map_err(encode_error)?;
                insert
                    .execute(params![
                        user.id,
                        user.fit.map(|f| f.model.name()),
                        user.samples.len() as i64,
                        user.generation as i64,
                        user.updated_unix_ms as i64,
                        fit,
                        blob
                    ])
                    .map_err(sql)?;
            }
            let mut delete = tx
                .prepare_cached("DELETE FROM users WHERE id = ?1")
                .map_err(sql)?;
            for id in deleted {
                delete.execute(params![id]).map_err(sql)?;
            }
        }
        tx.commit().map_err(sql)
    }

    /// Deletes a user; true when they were stored.
    pub fn delete(&mut self, id: &str) -> Result<bool, StoreError> {
        let n = self
            .conn
            .execute("DELETE FROM users WHERE id = ?1", params![id])
            .map_err(|e| self.sql(e))?;
        Ok(n > 0)
    }

    /// One user's stored state, if any.
    pub fn load(&self, id: &str) -> Result<Option<StoredUser>, StoreError> {
        let blob: Option<Vec<u8>> = self
            .conn
            .query_row("SELECT state FROM users WHERE id = ?1", params![id], |row| {
                row.get(0)
            })
            .optional()
            .map_err(|e| self.sql(e))?;
        let Some(blob) = blob else { return Ok(None) };
        let corrupt = |problem: String| StoreError::Corrupt {
            path: self.path.clone(),
            id: id.to_owned(),
            problem,
        };
        // The version comes first; it decides how the rest is read.
        let (version, _) = postcard::take_from_bytes::<u32>(&blob)
            .map_err(|e| corrupt(format!("cannot decode the version: {e}")))?;
        if !(OLDEST_STATE_VERSION..=STATE_VERSION).contains(&version) {
            return Err(corrupt(format!(
                "state version {version}, this build reads {OLDEST_STATE_VERSION} to {STATE_VERSION}"
            )));
        }
        let mut blob = blob;
        // Version 1 lacks the trailing `warm` and `settings`, version 2 the
        // trailing `settings`: postcard encodes structs as their fields in
        // order and `None` as the single byte 0.
        // One byte per trailing `None` the row's version lacks; a version
        // that adds anything else must say here how to read older rows.
        let missing_nones = match version {
            1 => 2, // warm, settings
            2 => 1, // settings
            _ => 0,
        };
        blob.extend(std::iter::repeat_n(0, missing_nones));
        let mut user: StoredUser =
            postcard::from_bytes(&blob).map_err(|e| corrupt(format!("cannot decode: {e}")))?;
        user.version = STATE_VERSION;
        if user.id != id {
            return Err(corrupt(format!("row holds the state of `{}`", user.id)));
        }
        if let Some(sample) = user
            .samples
            .iter()
            .position(|s| s.label as usize >= user.labels.len())
        {
            return Err(corrupt(format!("sample {sample} names an unknown label")));
        }
        Ok(Some(user))
    }

    /// Every calibrated user's fit, generation and sample count, without
    /// reading the sample sets: what the IPC thread needs to correct a
    /// returning user's first frame with their stored model.
    pub fn fits(&self) -> Result<Vec<(String, StoredFit, u64, u64)>, StoreError> {
        let mut query = self
            .conn
            .prepare("SELECT id, fit, generation, sample_count FROM users WHERE fit IS NOT NULL")
            .map_err(|e| self.sql(e))?;
        let rows = query
            .query_map([], |row| {
                Ok((
                    row.get::<_, String>(0)?,
                    row.get::<_, Vec<u8>>(1)?,
                    row.get::<_, i64>(2)? as u64,
                    row.get::<_, i64>(3)? as u64,
                ))
            })
            .map_err(|e| self.sql(e))?;
        let mut fits = Vec::new();
        for row in rows {
            let (id, blob, generation, samples) = row.map_err(|e| self.sql(e))?;
            let fit: StoredFit = postcard::from_bytes(&blob).map_err(|e| StoreError::Corrupt {
                path: self.path.clone(),
                id: id.clone(),
                problem: format!("cannot decode the fit: {e}"),
            })?;
            fits.push((id, fit, generation, samples));
        }
        Ok(fits)
    }

    /// Every stored user, sorted by id.
    pub fn list(&self) -> Result<Vec<UserSummary>, StoreError> {
        let mut query = self
            .conn
            .prepare("SELECT id, model, sample_count, generation, updated_unix_ms FROM users ORDER BY id")
            .map_err(|e| self.sql(e))?;
        let rows = query
            .query_map([], |row| {
                Ok(UserSummary {
                    id: row.get(0)?,
                    model: row.get(1)?,
                    sample_count: row.get::<_, i64>(2)? as u64,
                    generation: row.get::<_, i64>(3)? as u64,
                    updated_unix_ms: row.get::<_, i64>(4)? as u64,
                })
            })
            .map_err(|e| self.sql(e))?;
        rows.collect::<Result<Vec<_>, _>>().map_err(|e| self.sql(e))
    }
}

/// The id of the group named `name` (or given by number).
fn group_id(name: &str) -> std::io::Result<u32> {
    if let Ok(gid) = name.parse::<u32>() {
        return Ok(gid);
    }
    let c_name = std::ffi::CString::new(name)
        .map_err(|_| std::io::Error::new(std::io::ErrorKind::InvalidInput, "group name contains NUL"))?;
    let mut group: libc::group = unsafe { std::mem::zeroed() };
    let mut buffer = vec![0 as libc::c_char; 16 * 1024];
    let mut result: *mut libc::group = std::ptr::null_mut();
    // SAFETY: every pointer is valid for the call; the buffer outlives it and its length is
    // passed; `result` is only read after the call.
    let rc = unsafe {
        libc::getgrnam_r(
            c_name.as_ptr(),
            &mut group,
            buffer.as_mut_ptr(),
            buffer.len(),
            &mut result,
        )
    };
    if rc != 0 {
        return Err(std::io::Error::from_raw_os_error(rc));
    }
    if result.is_null() {
        return Err(std::io::Error::new(
            std::io::ErrorKind::NotFound,
            format!("no group named {name:?}"),
        ));
    }
    Ok(group.gr_gid)
}

impl StoredUser {
    /// The stored form of a calibrator's `state`, without settings (the
    /// caller adds them); `name_of` gives the name of each label.
    pub fn from_state<'n>(
        id: &str,
        state: &CalibratorState,
        generation: u64,
        rng: StoredRng,
        updated_unix_ms: u64,
        mut name_of: impl FnMut(TargetId) -> &'n str,
    ) -> StoredUser {
        let mut labels: Vec<String> = Vec::new();
        let mut index_of: Vec<(TargetId, u32)> = Vec::new();
        let samples = state
            .samples
            .iter()
            .map(|s| {
                let label = match index_of.iter().find(|(id, _)| *id == s.label) {
                    Some((_, i)) => *i,
                    None => {
                        let i = labels.len() as u32;
                        labels.push(name_of(s.label).to_owned());
                        index_of.push((s.label, i));
                        i
                    }
                };
                StoredSample {
                    angles: [s.gaze.x, s.gaze.y, s.head.x, s.head.y, s.target.x, s.target.y],
                    label,
                }
            })
            .collect();
        StoredUser {
            version: STATE_VERSION,
            id: id.to_owned(),
            generation,
            updated_unix_ms,
            fit: state.current.map(|f| StoredFit {
                model: f.model,
                rows: f.params.to_rows(),
                n_samples: f.n_samples as u64,
                n_inliers: f.n_inliers.map(|n| n as u64),
                median_sq_residual: f.median_sq_residual,
                degenerate_subsets: f.degenerate_subsets,
            }),
            warm: Some(StoredWarm {
                proposal: state.current.map_or([[0.0; 5]; 2], |f| f.proposal.to_rows()),
                warm_fit: state.current.is_some_and(|f| f.warm),
                warm_refits: state.warm_refits,
                accepted_at_full: state.accepted_at_full,
            }),
            settings: None,
            chosen: state.chosen,
            refits_since_choice: state.refits_since_choice,
            size_at_choice: state.size_at_choice as u64,
            new_samples: state.new_samples,
            last_refit: state.last_refit,
            accepted: state.accepted,
            labels,
            samples,
            rng,
        }
    }

    /// The calibrator state, with labels mapped to this process's ids by
    /// `intern`.
    pub fn to_state(&self, mut intern: impl FnMut(&str) -> TargetId) -> CalibratorState {
        let ids: Vec<TargetId> = self.labels.iter().map(|name| intern(name)).collect();
        let angle = |a: f64, b: f64| gazecal_engine::angles(a, b);
        CalibratorState {
            samples: self
                .samples
                .iter()
                .map(|s| Sample {
                    gaze: angle(s.angles[0], s.angles[1]),
                    head: angle(s.angles[2], s.angles[3]),
                    target: angle(s.angles[4], s.angles[5]),
                    label: ids.get(s.label as usize).copied().unwrap_or(TargetId(u32::MAX)),
                })
                .collect(),
            accepted: self.accepted,
            current: self.fit.map(|f| Fit {
                model: f.model,
                params: Params::from_rows(f.rows),
                n_samples: f.n_samples as usize,
                n_inliers: f.n_inliers.map(|n| n as usize),
                median_sq_residual: f.median_sq_residual,
                degenerate_subsets: f.degenerate_subsets,
                proposal: Params::from_rows(self.warm.map_or(f.rows, |w| w.proposal)),
                warm: self.warm.is_some_and(|w| w.warm_fit),
            }),
            chosen: self.chosen,
            refits_since_choice: self.refits_since_choice,
            size_at_choice: self.size_at_choice as usize,
            new_samples: self.new_samples,
            last_refit: self.last_refit,
            warm_refits: self.warm.map_or(0, |w| w.warm_refits),
            accepted_at_full: self.warm.map_or(0, |w| w.accepted_at_full),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn user(id: &str, n: usize) -> StoredUser {
        StoredUser {
            version: STATE_VERSION,
            id: id.into(),
            generation: 3,
            updated_unix_ms: 1_700_000_000_000,
            fit: Some(StoredFit {
                model: ModelKind::LinGazeReg,
                rows: [[0.9, 0.01, 0.0, 0.0, 0.05], [0.02, 1.1, 0.0, 0.0, -0.03]],
                n_samples: n as u64,
                n_inliers: [n as u64 / 2; 2],
                median_sq_residual: [1e-4, 2e-4],
                degenerate_subsets: 0,
            }),
            chosen: Some((ModelKind::LinGazeReg, ChoiceReason::HeldOut)),
            refits_since_choice: 2,
            size_at_choice: n as u64,
            new_samples: 4,
            last_refit: Some(12.5),
            accepted: 2 * n as u64,
            labels: vec!["alice".into(), "robot".into()],
            samples: (0..n)
                .map(|i| StoredSample {
                    angles: [i as f64 * 1e-3, -0.1, 0.2, 0.0, 0.3, -0.2],
                    label: (i % 2) as u32,
                })
                .collect(),
            rng: StoredRng {
                seed: [7; 32],
                stream: 0,
                word_pos: 123_456,
            },
            warm: Some(StoredWarm {
                proposal: [[0.91, 0.0, 0.0, 0.0, 0.04], [0.0, 1.09, 0.0, 0.0, -0.02]],
                warm_fit: true,
                warm_refits: 3,
                accepted_at_full: n as u64 + 5,
            }),
            settings: Some(StoredSettings {
                model: Some(StoredModelChoice::Fixed(ModelKind::LinGazeReg)),
                refit: Some(StoredRefit {
                    every_samples: Some(7),
                    every_seconds: None,
                }),
            }),
        }
    }

    /// Writes `blob` as `id`'s state row directly, as another build would.
    fn insert_raw(store: &Store, id: &str, blob: Vec<u8>) {
        store
            .conn
            .execute(
                "INSERT INTO users (id, model, sample_count, generation, updated_unix_ms, fit, state)
                 VALUES (?1, NULL, 0, 0, 0, NULL, ?2)",
                params![id, blob],
            )
            .unwrap();
    }

    /// The version-1 layout, written out here independently of
    /// [`StoredUser`]: what a store written before warm refits holds.
    #[derive(Serialize)]
    struct StoredUserV1 {
        version: u32,
        id: String,
        generation: u64,
        updated_unix_ms: u64,
        fit: Option<StoredFit>,
        chosen: Option<(ModelKind, ChoiceReason)>,
        refits_since_choice: u32,
        size_at_choice: u64,
        new_samples: u32,
        last_refit: Option<f64>,
        accepted: u64,
        labels: Vec<String>,
        samples: Vec<StoredSample>,
        rng: StoredRng,
    }

    /// A row written by a version-1 build still loads: everything it held
    /// is read back, without the warm memory, and the calibrator it gives
    /// starts warm refits from the final fit after a full search. A row of
    /// a version this build does not know is refused by name.
    #[test]
    fn version_1_rows_load_without_warm_memory() {
        let dir = tempfile::tempdir().unwrap();
        let mut store = Store::open(&dir.path().join("store.sqlite"), 0o600).unwrap();
        let now = user("ann", 6);
        let v1 = v1_fields(1, &now);
        insert_raw(&store, "ann", postcard::to_allocvec(&v1).unwrap());
        let loaded = store.load("ann").unwrap().unwrap();
        assert_eq!(
            loaded,
            StoredUser {
                warm: None,
                settings: None,
                ..now.clone()
            }
        );
        let state = loaded.to_state(|_| TargetId(0));
        let fit = state.current.unwrap();
        assert_eq!(fit.proposal, fit.params);
        assert!(!fit.warm);
        assert_eq!((state.warm_refits, state.accepted_at_full), (0, 0));

        let next = StoredUserV1 {
            version: STATE_VERSION + 1,
            id: "bob".into(),
            ..v1
        };
        insert_raw(&store, "bob", postcard::to_allocvec(&next).unwrap());
        let e = store.load("bob").unwrap_err().to_string();
        let version = format!("state version {}", STATE_VERSION + 1);
        assert!(e.contains("user bob") && e.contains(&version), "{e}");
        // Rewritten, the version-1 user is stored as the current version.
        store.save([&loaded]).unwrap();
        assert_eq!(store.load("ann").unwrap(), Some(loaded));
    }

    /// `now`'s version-1 fields, marked `version`.
    fn v1_fields(version: u32, now: &StoredUser) -> StoredUserV1 {
        StoredUserV1 {
            version,
            id: now.id.clone(),
            generation: now.generation,
            updated_unix_ms: now.updated_unix_ms,
            fit: now.fit,
            chosen: now.chosen,
            refits_since_choice: now.refits_since_choice,
            size_at_choice: now.size_at_choice,
            new_samples: now.new_samples,
            last_refit: now.last_refit,
            accepted: now.accepted,
            labels: now.labels.clone(),
            samples: now.samples.clone(),
            rng: now.rng,
        }
    }

    /// The version-2 layout, written out here independently of
    /// [`StoredUser`]: version 1's and the warm memory.
    #[derive(Serialize)]
    struct StoredUserV2 {
        v1: StoredUserV1,
        warm: Option<StoredWarm>,
    }

    /// The stored encoding's version of `id`, read from its raw row.
    fn row_version(store: &Store, id: &str) -> u32 {
        let blob: Vec<u8> = store
            .conn
            .query_row("SELECT state FROM users WHERE id = ?1", params![id], |row| {
                row.get(0)
            })
            .unwrap();
        postcard::take_from_bytes::<u32>(&blob).unwrap().0
    }

    /// A row written by a version-2 build loads with no settings and
    /// everything else as written; a user without settings is still
    /// written as version 2 (which such a build reads), one with settings
    /// as version 3.
    #[test]
    fn version_2_rows_load_without_settings_and_are_still_written() {
        let dir = tempfile::tempdir().unwrap();
        let mut store = Store::open(&dir.path().join("store.sqlite"), 0o600).unwrap();
        let now = StoredUser {
            settings: None,
            ..user("cid", 5)
        };
        let v2 = StoredUserV2 {
            v1: v1_fields(2, &now),
            warm: now.warm,
        };
        insert_raw(&store, "cid", postcard::to_allocvec(&v2).unwrap());
        assert_eq!(store.load("cid").unwrap(), Some(now.clone()));

        let set = user("dan", 4);
        assert!(set.settings.is_some());
        store.save([&now, &set]).unwrap();
        assert_eq!((row_version(&store, "cid"), row_version(&store, "dan")), (2, 3));
        assert_eq!(store.load("cid").unwrap(), Some(now));
        assert_eq!(store.load("dan").unwrap(), Some(set));
    }

    #[test]
    fn saves_loads_lists_and_deletes() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("sub/store.sqlite");
        let mut store = Store::open(&path, 0o600).unwrap();
        let (a, b) = (user("ann", 100), user("bob", 3));
        store.save([&a, &b]).unwrap();
        assert_eq!(store.load("ann").unwrap(), Some(a.clone()));
        assert_eq!(store.load("nobody").unwrap(), None);
        let mut a2 = a.clone();
        a2.generation = 4;
        a2.fit = None;
        store.save([&a2]).unwrap();
        // A second process reading while the first keeps it open.
        let reader = Store::open_read_only(&path).unwrap();
        let list = reader.list().unwrap();
        assert_eq!(list.len(), 2);
        assert_eq!(list[0].id, "ann");
        assert_eq!(list[0].model, None);
        assert_eq!(list[0].generation, 4);
        assert_eq!(list[1].model.as_deref(), Some(ModelKind::LinGazeReg.name()));
        assert_eq!(list[1].sample_count, 3);
        let fits = reader.fits().unwrap();
        assert_eq!(fits.len(), 1, "ann is uncalibrated now");
        assert_eq!(
            (fits[0].0.as_str(), fits[0].1, fits[0].2),
            ("bob", b.fit.unwrap(), 3)
        );
        assert!(store.delete("bob").unwrap());
        assert!(!store.delete("bob").unwrap());
        assert_eq!(reader.list().unwrap().len(), 1);
    }

    #[test]
    fn files_are_owner_only_and_other_versions_refused() {
        use std::os::unix::fs::PermissionsExt;
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("s/store.sqlite");
        let mut store = Store::open(&path, 0o600).unwrap();
        store.save([&user("ann", 2)]).unwrap();
        for p in [path.clone(), path.with_extension("sqlite-wal")] {
            let mode = std::fs::metadata(&p).unwrap().permissions().mode() & 0o777;
            assert_eq!(mode, 0o600, "{}", p.display());
        }
        let dir_mode = std::fs::metadata(path.parent().unwrap())
            .unwrap()
            .permissions()
            .mode()
            & 0o777;
        assert_eq!(dir_mode, 0o700);
        // A row of a version this build does not know (`save` writes only
        // versions it does).
        let bad = StoredUser {
            version: 99,
            ..user("eve", 2)
        };
        insert_raw(&store, "eve", postcard::to_allocvec(&bad).unwrap());
        let e = store.load("eve").unwrap_err().to_string();
        assert!(e.contains("user eve") && e.contains("version 99"), "{e}");
    }

    #[test]
    fn a_named_group_gets_the_store_and_its_directory_is_set_group_id() {
        use std::os::unix::fs::{MetadataExt, PermissionsExt};
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("g/store.sqlite");
        let mut store = Store::open(&path, 0o640).unwrap();
        store.save([&user("ann", 2)]).unwrap();
        // The current process's own group, by name: always allowed.
        let gid = unsafe { libc::getegid() };
        let name = unsafe { std::ffi::CStr::from_ptr((*libc::getgrgid(gid)).gr_name) }
            .to_str()
            .unwrap()
            .to_owned();
        store.give_to_group(&name).unwrap();
        let dir_meta = std::fs::metadata(path.parent().unwrap()).unwrap();
        assert_eq!(dir_meta.permissions().mode() & 0o7777, 0o2750);
        assert_eq!(std::fs::metadata(&path).unwrap().gid(), gid);
        assert_eq!(
            std::fs::metadata(&path).unwrap().permissions().mode() & 0o777,
            0o640
        );
        let e = store
            .give_to_group("no-such-group-gazecal")
            .unwrap_err()
            .to_string();
        assert!(e.contains("no group named"), "{e}");
    }

    /// A calibrator with warm refits (the service's default), stored in a
    /// real store file, loaded and resumed with its generator's position,
    /// refits exactly as the one that never stopped — warm refits included.
    #[test]
    fn a_stored_warm_calibrator_continues_exactly() {
        use crate::persist::{rng_from, rng_state};
        use gazecal_engine::synth::{scene, scene_samples, SceneSpec};
        use gazecal_engine::{seeded_rng, OnlineCalibrator, OnlineConfig};
        let d = |x: f64| x.to_radians();
        let spec = SceneSpec {
            targets: vec![
                gazecal_engine::angles(d(-20.0), 0.0),
                gazecal_engine::angles(d(15.0), d(5.0)),
                gazecal_engine::angles(0.0, d(-10.0)),
            ],
            frames: 900,
            params: Params {
                a: nalgebra::Matrix2::new(0.9, 0.0, 0.0, 1.1),
                b: nalgebra::Matrix2::zeros(),
                c: nalgebra::Vector2::new(d(3.0), d(-2.0)),
            },
            aversion: 0.1,
            head_follow: 0.3,
            noise: d(1.5),
            label_precision: 0.8,
            labelled: 1.0,
        };
        let samples: Vec<Sample> = scene_samples(&scene(&spec, &mut seeded_rng(11))).iter().collect();
        let config = OnlineConfig::default();
        assert!(config.warm.enabled);
        let feed = |cal: &mut OnlineCalibrator<gazecal_engine::EngineRng>, from: usize, to: usize| {
            (from..to)
                .map(|i| {
                    cal.add_sample(samples[i]).unwrap();
                    cal.refit_if_due(i as f64 / 30.0)
                })
                .collect::<Vec<_>>()
        };
        let mut original = OnlineCalibrator::new(config, seeded_rng(5));
        feed(&mut original, 0, 500);

        let dir = tempfile::tempdir().unwrap();
        let mut store = Store::open(&dir.path().join("store.sqlite"), 0o600).unwrap();
        let name = |id: TargetId| ["t0", "t1", "t2", "t3"][id.0 as usize % 4];
        let stored = StoredUser::from_state("ann", &original.state(), 7, rng_state(original.rng()), 0, name);
        store.save([&stored]).unwrap();
        let loaded = store.load("ann").unwrap().unwrap();
        assert!(loaded.warm.is_some());
        let state = loaded.to_state(|n| TargetId(n[1..].parse().unwrap()));
        assert_eq!(state, original.state());
        let mut resumed = OnlineCalibrator::resume(config, rng_from(&loaded.rng), &state).unwrap();

        let expected = feed(&mut original, 500, samples.len());
        let warm = expected.iter().flatten().flatten().filter(|f| f.warm).count();
        assert!(warm > 0, "warm refits after the restart");
        assert_eq!(feed(&mut resumed, 500, samples.len()), expected);
    }

    #[test]
    fn state_round_trips_through_names() {
        let stored = user("ann", 10);
        let mut names = vec!["x".to_string()];
        let state = stored.to_state(|name| {
            let id = names.iter().position(|n| n == name).unwrap_or_else(|| {
                names.push(name.into());
                names.len() - 1
            });
            TargetId(id as u32)
        });
        assert_eq!(
            state.samples[1].label,
            TargetId(2),
            "robot interned after x and alice"
        );
        let back = StoredUser::from_state("ann", &state, 3, stored.rng, stored.updated_unix_ms, |id| {
            names[id.0 as usize].as_str()
        });
        // The settings are the service's (`calib.rs`), not the calibrator state's.
        assert_eq!(
            back,
            StoredUser {
                settings: None,
                ..stored
            }
        );
    }
}
