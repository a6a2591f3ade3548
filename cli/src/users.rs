//! `gazecal users`: the calibration store of a running or stopped service.
//!
//! `list` and `export` read the store file directly (SQLite allows readers
//! beside the service's writer). `delete` asks a running service to forget
//! the user (memory and store, in the order of its own writes, so a save
//! already queued cannot bring the user back) and waits until the store
//! shows it; with no service running it deletes from the file itself.
//! `force`, `refit-policy` and `clear-settings` change a stored user's
//! settings through a running service (which changes a user it does not
//! serve in their stored calibration, and answers once it has), else in
//! the file.

use anyhow::{bail, Context, Result};
use gazecal_clients::control::ControlClient;
use gazecal_ipc_types::{ControlOp, ControlRequest, ControlResponse, Id, ModelCode, Status};
use gazecal_service::calib::stored_settings_after;
use gazecal_service::persist::unix_ms_now;
use gazecal_service::store::{Store, StoredUser, UserSummary};
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// Options of `gazecal users`.
#[derive(Debug, clap::Args)]
pub struct UsersArgs {
    #[command(subcommand)]
    command: UsersCommand,
    /// The store file. Default: the one `gazecal serve` uses with the same `--config` and
    /// `--prefix` (`[store] path`, else `$XDG_STATE_HOME/gazecal/<prefix>.sqlite`).
    #[arg(long, global = true, value_name = "FILE")]
    store: Option<PathBuf>,
    /// The service's configuration file (for its prefix and store path).
    #[arg(long, global = true, value_name = "FILE")]
    config: Option<PathBuf>,
    /// The service-name prefix of the deployment (overrides the file's; default `gazecal`).
    #[arg(long, global = true, value_name = "P")]
    prefix: Option<String>,
}

#[derive(Debug, clap::Subcommand)]
enum UsersCommand {
    /// Every stored user: id, model, sample count, last update.
    List {
        /// One JSON document on stdout: `{"store": …, "users": [{"id", "model",
        /// "sample_count", "generation", "last_update", "updated_unix_ms"}]}`.
        #[arg(long)]
        json: bool,
    },
    /// One user's whole stored calibration as JSON on stdout (parameters, model choice,
    /// samples with their target names, generator position, control settings).
    Export {
        /// The user's id.
        id: String,
    },
    /// Forget a user: from the running service (if any) and the store. They start cold
    /// if they come back.
    Delete {
        /// The user's id.
        id: String,
    },
    /// Fix a stored user's model, or give the choice back to the service (`auto`), for their
    /// next visit and after: through the running service if there is one (it alone writes
    /// the store while it runs; the user need not be served), else in the store file. Kept
    /// until another `force`, `clear-settings` or `delete`.
    Force {
        /// The user's id.
        id: String,
        /// `cst`, `lin_gaze`, `lin_gaze_reg`, `lin_head_gaze`, `lin_head_gaze_reg` or `auto`.
        #[arg(value_parser = crate::control::parse_model)]
        model: ModelCode,
    },
    /// When to refit a stored user: after a number of new samples and/or seconds (both 0:
    /// on every new sample); through the running service if any, else in the store file.
    RefitPolicy {
        /// The user's id.
        id: String,
        /// Refit after this many new samples (0: no count trigger).
        #[arg(long, value_name = "N")]
        every_samples: u32,
        /// Refit after this many seconds (0: no time trigger).
        #[arg(long, value_name = "S")]
        every_seconds: f64,
    },
    /// Undo `force` and `refit-policy` for a stored user: their model choice and refit
    /// policy follow the configuration again; their calibration is kept. Through the running
    /// service if any, else in the store file.
    ClearSettings {
        /// The user's id.
        id: String,
    },
}

/// Runs `gazecal users …`.
pub fn run(args: &UsersArgs) -> Result<()> {
    let config = crate::config::service_config(args.config.as_deref(), args.prefix.as_deref())?;
    let path = args
        .store
        .clone()
        .unwrap_or_else(|| config.store.resolve(&config.prefix));
    match &args.command {
        UsersCommand::List { json } => list(&path, *json),
        UsersCommand::Export { id } => export(&path, id),
        UsersCommand::Delete { id } => delete(&path, &config.prefix, id),
        UsersCommand::Force { id, model } => {
            let request = ControlRequest {
                model: model.code(),
                ..ControlRequest::new(ControlOp::ForceModel)
            };
            let name = match model {
                ModelCode::None => "auto",
                m => m.name(),
            };
            change(
                &path,
                &config.prefix,
                id,
                request,
                &format!("forced model {name} for"),
            )
        }
        UsersCommand::RefitPolicy {
            id,
            every_samples,
            every_seconds,
        } => {
            let request = ControlRequest {
                refit_every_samples: *every_samples,
                refit_every_seconds: *every_seconds,
                ..ControlRequest::new(ControlOp::SetRefitPolicy)
            };
            change(&path, &config.prefix, id, request, "set the refit policy of")
        }
        UsersCommand::ClearSettings { id } => {
            let request = ControlRequest::new(ControlOp::ClearSettings);
            change(&path, &config.prefix, id, request, "cleared the settings of")
        }
    }
}

/// The store at `path` opened for writing, once no service runs under
/// `prefix` (the caller found none); an error if there is no store.
fn open_without_service(path: &std::path::Path, prefix: &str) -> Result<Store> {
    if !path.exists() {
        bail!(
            "no service {prefix:?} is running and there is no store at {}",
            path.display()
        );
    }
    Ok(Store::open(path, 0o600)?)
}

/// Asks the service running under `prefix`, if there is one, to `verb` the
/// user of `request`: its answer if it did (`None`: no service runs), an
/// error naming the reason if it did not.
fn ask_running_service(prefix: &str, request: ControlRequest, verb: &str) -> Result<Option<ControlResponse>> {
    let Some(mut client) = ControlClient::connect(prefix)? else {
        return Ok(None);
    };
    let id = request.user.as_str().unwrap_or("");
    let timeout = Duration::from_secs(5);
    let response = client
        .ask_while_busy(request, timeout)
        .with_context(|| format!("asking the service {prefix:?} to {verb} {id:?}"))?;
    let message = response.message().unwrap_or("");
    match response.status() {
        Ok(Status::Ok) => Ok(Some(response)),
        Ok(Status::Busy) => bail!("the service {prefix:?} stayed busy for {timeout:?}; nothing changed"),
        Ok(Status::UnknownUser) => {
            bail!("the running service {prefix:?} neither serves nor keeps a user {id:?}")
        }
        Ok(status) => bail!("the service {prefix:?} refused to {verb} {id:?}: {status:?} ({message})"),
        Err(e) => bail!("the service {prefix:?} answered with an unknown status: {e}"),
    }
}

/// Changes the settings of user `id` by `request` (its user filled in):
/// through the service running under `prefix` if there is one — which
/// alone writes the store while it runs, and changes a user it does not
/// serve in their stored calibration — else in the store at `path`, by the
/// service's own rule (`stored_settings_after`). `done` says what was done,
/// for the report.
fn change(path: &std::path::Path, prefix: &str, id: &str, request: ControlRequest, done: &str) -> Result<()> {
    let user = Id::new(id).with_context(|| format!("user id {id:?}"))?;
    let request = ControlRequest { user, ..request };
    request.validate().context("invalid request")?;
    if let Some(response) = ask_running_service(prefix, request, "change")? {
        let message = response.message().unwrap_or("");
        println!("{done} {id:?} through the running service {prefix:?} ({message})");
        return Ok(());
    }
    let mut store = open_without_service(path, prefix)?;
    let Some(stored) = store.load(id)? else {
        bail!("no user {id:?} in {}", path.display());
    };
    let changed = StoredUser {
        settings: stored_settings_after(stored.settings, &request),
        updated_unix_ms: unix_ms_now(),
        ..stored
    };
    store.save([&changed])?;
    println!("{done} {id:?} in {} (no service was running)", path.display());
    Ok(())
}

fn open(path: &std::path::Path) -> Result<Store> {
    if !path.exists() {
        bail!(
            "no calibration store at {} (start `gazecal serve` once, or name it with --store)",
            path.display()
        );
    }
    Ok(Store::open_read_only(path)?)
}

fn list(path: &std::path::Path, json: bool) -> Result<()> {
    let users = open(path)?.list()?;
    if json {
        let entries: Vec<serde_json::Value> = users.iter().map(summary_json).collect();
        let doc = serde_json::json!({ "store": path.display().to_string(), "users": entries });
        println!("{}", serde_json::to_string_pretty(&doc)?);
        return Ok(());
    }
    println!("{} user(s) in {}", users.len(), path.display());
    if users.is_empty() {
        return Ok(());
    }
    println!(
        "{:<24} {:<20} {:>8} {:>6}  last update (UTC)",
        "id", "model", "samples", "gen"
    );
    for u in &users {
        println!(
            "{:<24} {:<20} {:>8} {:>6}  {}",
            u.id,
            u.model.as_deref().unwrap_or("(uncalibrated)"),
            u.sample_count,
            u.generation,
            rfc3339(u.updated_unix_ms)
        );
    }
    Ok(())
}

fn summary_json(u: &UserSummary) -> serde_json::Value {
    serde_json::json!({
        "id": u.id,
        "model": u.model,
        "sample_count": u.sample_count,
        "generation": u.generation,
        "last_update": rfc3339(u.updated_unix_ms),
        "updated_unix_ms": u.updated_unix_ms,
    })
}

fn export(path: &std::path::Path, id: &str) -> Result<()> {
    let store = open(path)?;
    let Some(user) = store.load(id)? else {
        bail!("no user {id:?} in {}", path.display());
    };
    let mut doc = serde_json::to_value(&user)?;
    if let Some(map) = doc.as_object_mut() {
        map.insert("last_update".into(), rfc3339(user.updated_unix_ms).into());
    }
    println!("{}", serde_json::to_string_pretty(&doc)?);
    Ok(())
}

fn delete(path: &std::path::Path, prefix: &str, id: &str) -> Result<()> {
    let user = Id::new(id).with_context(|| format!("user id {id:?}"))?;
    let stored = |path: &std::path::Path| -> Result<bool> {
        Ok(path.exists() && Store::open_read_only(path)?.load(id)?.is_some())
    };
    let was_stored = stored(path)?;
    let request = ControlRequest {
        user,
        ..ControlRequest::new(ControlOp::DeleteUser)
    };
    if ask_running_service(prefix, request, "delete")?.is_some() {
        let started = Instant::now();
        while stored(path)? {
            if started.elapsed() > Duration::from_secs(10) {
                bail!(
                    "the service accepted the deletion but {id:?} is still in {}",
                    path.display()
                );
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        println!(
            "deleted {id:?} from the running service {prefix:?}{}",
            if was_stored {
                " and its store"
            } else {
                " (it was not stored)"
            }
        );
        return Ok(());
    }
    let mut store = open_without_service(path, prefix)?;
    if !store.delete(id)? {
        bail!("no user {id:?} in {}", path.display());
    }
    println!("deleted {id:?} from {} (no service was running)", path.display());
    Ok(())
}

/// `YYYY-MM-DDTHH:MM:SS.mmmZ` of milliseconds since the Unix epoch.
fn rfc3339(unix_ms: u64) -> String {
    let secs = unix_ms / 1000;
    let (days, rem) = (secs / 86_400, secs % 86_400);
    // Civil date from days since 1970-01-01 (proleptic Gregorian).
    let z = days as i64 + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!(
        "{year:04}-{month:02}-{day:02}T{:02}:{:02}:{:02}.{:03}Z",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60,
        unix_ms % 1000
    )
}

#[cfg(test)]
mod tests {
    #[test]
    fn rfc3339_dates() {
        assert_eq!(super::rfc3339(0), "1970-01-01T00:00:00.000Z");
        // 2026-12-12T11:04:35.250Z, from `date -d @1797073475`.
        assert_eq!(super::rfc3339(1_797_073_475_250), "2026-12-12T11:04:35.250Z");
        assert_eq!(super::rfc3339(951_782_400_000), "2000-02-29T00:00:00.000Z");
    }
}
