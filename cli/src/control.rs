//! `gazecal control`: the control API of a running service (`<prefix>/v1/control`) from the
//! shell — who is served and with what model, the input counters, and the writes: reset a
//! user, force a model, set the refit policy, clear those settings. Where `gazecal users` works on the calibration
//! store (running service or not), this asks the running service, which alone may write a
//! user's state while it runs: the settings of a user it does not serve now it changes in
//! their calibration kept in memory or in its store.

use anyhow::{bail, Context, Result};
use gazecal_clients::control::ControlClient;
use gazecal_ipc_types::{
    ControlOp, ControlRequest, ControlResponse, Counter, Id, ModelCode, RejectReason, Status,
};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Duration;

/// Options of `gazecal control`.
#[derive(Debug, clap::Args)]
pub struct ControlArgs {
    #[command(subcommand)]
    command: ControlCommand,
    /// The service's configuration file (for its prefix).
    #[arg(long, global = true, value_name = "FILE")]
    config: Option<PathBuf>,
    /// The service-name prefix of the deployment (overrides the file's; default `gazecal`).
    #[arg(long, global = true, value_name = "P")]
    prefix: Option<String>,
    /// How long to wait for an answer, seconds (a write the service answers busy, which
    /// changed nothing, is asked again for as long).
    #[arg(long, global = true, value_name = "S", default_value_t = 5.0)]
    timeout: f64,
}

#[derive(Debug, clap::Subcommand)]
enum ControlCommand {
    /// The users the service serves now: id, model, calibration-set size.
    List {
        /// One JSON document on stdout: `{"prefix", "users": [{"id", "model",
        /// "sample_count"}]}` (`model` null while uncalibrated).
        #[arg(long)]
        json: bool,
    },
    /// One served user: model, calibration-set size, generation, the parameters of
    /// `ĝ' = A g + B h + c` (rows `a1 a2 b1 b2 c`, yaw then pitch), and their frames admitted
    /// and refused (per reason) since they joined.
    Get {
        /// The user's id.
        id: String,
        /// One JSON document on stdout: `{"id", "model", "sample_count", "generation",
        /// "t_fit", "rows", "frames_admitted", "refused": {reason: count}}` (frames since the
        /// user joined, every reason, zeros included).
        #[arg(long)]
        json: bool,
    },
    /// The service's counters since it started: samples received and refused per reason,
    /// and its work — corrected frames published (or not corrected, nobody subscribing),
    /// refits done and failed, users resumed from and parked in the store, store commits
    /// and failures, and messages dropped between its threads or in alignment.
    Stats {
        /// One JSON document on stdout: `{"prefix", "users", "received", "refused":
        /// {reason: count}, "counters": {counter: count}}` (every reason and counter, zeros
        /// included; `counters` is null from a service built before 2026-12-14, which counts
        /// the question as one refused control request).
        #[arg(long)]
        json: bool,
    },
    /// Forget a served user's calibration samples and model: they learn afresh from their
    /// next frame (the store follows at the service's next save). A forced model and refit
    /// policy are kept.
    Reset {
        /// The user's id.
        id: String,
    },
    /// Fix a user's model, or give the choice back to the service (`auto`, also over a fixed
    /// model in the configuration). Kept with the user's calibration, in the store too: it
    /// outlasts a leave, a restart and a change of the configuration (another `force`,
    /// `clear-settings` or `gazecal users delete` undoes it). A user not served now gets it
    /// in their calibration kept in memory or the store, for their return ("unknown user" if
    /// the service keeps them nowhere).
    Force {
        /// The user's id.
        id: String,
        /// `cst`, `lin_gaze`, `lin_gaze_reg`, `lin_head_gaze`, `lin_head_gaze_reg` or `auto`.
        #[arg(value_parser = parse_model)]
        model: ModelCode,
    },
    /// When to refit: after a number of new samples and/or seconds; both 0 refits on every
    /// new sample. `clear-settings` gives the user the configuration's policy back.
    RefitPolicy {
        /// Only this user, served or kept in memory or the store (default: every user served or
        /// in the service's memory now; users new to the service start with the configured
        /// policy, and users parked in the store keep theirs).
        /// Kept with the user's calibration, in the store too, over the configuration's.
        #[arg(long, value_name = "ID")]
        user: Option<String>,
        /// Refit after this many new samples (0: no count trigger).
        #[arg(long, value_name = "N")]
        every_samples: u32,
        /// Refit after this many seconds (0: no time trigger).
        #[arg(long, value_name = "S")]
        every_seconds: f64,
    },
    /// Undo `force` and `refit-policy` for a user — served, or kept in memory or the store —
    /// (or, with `--all`, every user served or in the service's memory now): their model
    /// choice and refit policy follow the configuration again, in the store too. Their
    /// calibration is kept (`reset` erases it).
    ClearSettings {
        /// The user's id.
        #[arg(required_unless_present = "all")]
        id: Option<String>,
        /// Every user in the service's memory now (users only in the store keep theirs).
        #[arg(long, conflicts_with = "id")]
        all: bool,
    },
}

/// A model name or `auto` (the service's automatic choice, model code 0).
pub(crate) fn parse_model(name: &str) -> Result<ModelCode, String> {
    if name == "auto" {
        return Ok(ModelCode::None);
    }
    match ModelCode::from_name(name) {
        Some(ModelCode::None) | None => {
            let names: Vec<&str> = ModelCode::ALL[1..].iter().map(|m| m.name()).collect();
            Err(format!(
                "unknown model {name:?}: one of {}, or auto",
                names.join(", ")
            ))
        }
        Some(model) => Ok(model),
    }
}

/// Runs `gazecal control …`.
pub fn run(args: &ControlArgs) -> Result<()> {
    let config = crate::config::service_config(args.config.as_deref(), args.prefix.as_deref())?;
    let timeout = Duration::try_from_secs_f64(args.timeout)
        .ok()
        .filter(|t| !t.is_zero())
        .with_context(|| {
            format!(
                "--timeout must be a positive number of seconds, not {}",
                args.timeout
            )
        })?;
    let prefix = config.prefix;
    let Some(client) = ControlClient::connect(&prefix)? else {
        bail!("no service is running with prefix {prefix:?} (start it with `gazecal serve`)");
    };
    let mut session = Session {
        client,
        prefix,
        timeout,
    };
    match &args.command {
        ControlCommand::List { json } => session.list(*json),
        ControlCommand::Get { id, json } => session.get(id, *json),
        ControlCommand::Stats { json } => session.stats(*json),
        ControlCommand::Reset { id } => session.write(
            ControlRequest {
                user: user_id(id)?,
                ..ControlRequest::new(ControlOp::ResetUser)
            },
            &format!("reset {id:?}"),
        ),
        ControlCommand::Force { id, model } => session.write(
            ControlRequest {
                user: user_id(id)?,
                model: model.code(),
                ..ControlRequest::new(ControlOp::ForceModel)
            },
            &match model {
                ModelCode::None => format!("{id:?}: model chosen automatically"),
                m => format!("{id:?}: model fixed to {}", m.name()),
            },
        ),
        ControlCommand::RefitPolicy {
            user,
            every_samples,
            every_seconds,
        } => {
            let (target, who) = user_or_every(user.as_deref(), "every user")?;
            session.write(
                ControlRequest {
                    user: target,
                    refit_every_samples: *every_samples,
                    refit_every_seconds: *every_seconds,
                    ..ControlRequest::new(ControlOp::SetRefitPolicy)
                },
                &format!("refit policy of {who}: every {every_samples} samples / {every_seconds} s"),
            )
        }
        ControlCommand::ClearSettings { id, .. } => {
            let (target, who) = user_or_every(id.as_deref(), "every user in the service's memory")?;
            session.write(
                ControlRequest {
                    user: target,
                    ..ControlRequest::new(ControlOp::ClearSettings)
                },
                &format!("{who}: model choice and refit policy follow the configuration"),
            )
        }
    }
}

/// Every reason's count of a `Stats` or `GetUser` answer, zeros included: `{reason: count}`.
fn refused_json(r: &ControlResponse) -> serde_json::Map<String, serde_json::Value> {
    RejectReason::ALL
        .iter()
        .map(|reason| (reason.name().to_owned(), r.rejected(*reason).into()))
        .collect()
}

/// Every counter of a `Counters` answer, zeros included: `{counter: count}`.
fn counters_json(r: &ControlResponse) -> serde_json::Map<String, serde_json::Value> {
    Counter::ALL
        .iter()
        .map(|counter| (counter.name().to_owned(), r.counter(*counter).into()))
        .collect()
}

/// The request's user and how the answer names them: `id`, or every user (the empty id),
/// named `every`.
fn user_or_every(id: Option<&str>, every: &str) -> Result<(Id, String)> {
    match id {
        Some(id) => Ok((user_id(id)?, format!("{id:?}"))),
        None => Ok((Id::EMPTY, every.to_owned())),
    }
}

fn user_id(id: &str) -> Result<Id> {
    Id::new(id).with_context(|| format!("user id {id:?}"))
}

/// A connected client and what its answers are checked against.
struct Session {
    client: ControlClient,
    prefix: String,
    timeout: Duration,
}

impl Session {
    /// Asks `request` and checks that it succeeded; the error names the op, the user and the
    /// service's reason.
    fn ask(&mut self, request: ControlRequest) -> Result<ControlResponse> {
        let op = request.op().context("invalid control request")?;
        let response = self
            .client
            .ask_while_busy(request, self.timeout)
            .with_context(|| format!("asking the service {:?} ({op:?})", self.prefix))?;
        match response.status() {
            Ok(Status::Ok) => Ok(response),
            status => {
                let who = request.user.as_str().unwrap_or("");
                let what = match &status {
                    Ok(Status::UnknownUser) if op.is_setting() => {
                        format!("the service neither serves nor keeps a user {who:?}")
                    }
                    Ok(Status::UnknownUser) => format!("the service serves no user {who:?}"),
                    Ok(Status::Busy) => {
                        format!("the service stayed busy for {:?}; nothing changed", self.timeout)
                    }
                    other => format!("the service refused: {other:?}"),
                };
                // The service's text for Busy says to retry: done above.
                let message = match &status {
                    Ok(Status::Busy) => "",
                    _ => response.message().unwrap_or(""),
                };
                if message.is_empty() {
                    bail!("{op:?}: {what}")
                }
                bail!("{op:?}: {what} ({message})")
            }
        }
    }

    /// Every page of `ListUsers`, deduplicated by id (a user joining or leaving between
    /// pages shifts the pages: one may then be missed, none is listed twice).
    fn users(&mut self) -> Result<BTreeMap<String, (ModelCode, u32)>> {
        let mut users = BTreeMap::new();
        let mut offset = 0;
        loop {
            let page = self.ask(ControlRequest {
                offset,
                ..ControlRequest::new(ControlOp::ListUsers)
            })?;
            for (id, model, samples) in page.entries() {
                let model = ModelCode::from_code(model).unwrap_or(ModelCode::None);
                users.insert(id.as_str().unwrap_or("?").to_owned(), (model, samples));
            }
            if page.next_offset == 0 || page.next_offset <= offset {
                return Ok(users);
            }
            offset = page.next_offset;
        }
    }

    fn list(&mut self, json: bool) -> Result<()> {
        let users = self.users()?;
        if json {
            let entries: Vec<serde_json::Value> = users
                .iter()
                .map(|(id, (model, samples))| {
                    serde_json::json!({ "id": id, "model": model_name(*model), "sample_count": samples })
                })
                .collect();
            let doc = serde_json::json!({ "prefix": self.prefix, "users": entries });
            println!("{}", serde_json::to_string_pretty(&doc)?);
            return Ok(());
        }
        println!("{} user(s) served by {:?}", users.len(), self.prefix);
        if !users.is_empty() {
            println!("{:<32} {:<20} {:>8}", "id", "model", "samples");
        }
        for (id, (model, samples)) in &users {
            println!(
                "{id:<32} {:<20} {samples:>8}",
                model_name(*model).unwrap_or("(uncalibrated)")
            );
        }
        Ok(())
    }

    fn get(&mut self, id: &str, json: bool) -> Result<()> {
        let response = self.ask(ControlRequest {
            user: user_id(id)?,
            ..ControlRequest::new(ControlOp::GetUser)
        })?;
        let p = response.params;
        let model = response
            .entries()
            .next()
            .and_then(|(_, code, _)| ModelCode::from_code(code))
            .unwrap_or(ModelCode::None);
        let samples = response.entries().next().map_or(0, |(_, _, n)| n);
        if json {
            let doc = serde_json::json!({
                "id": id,
                "model": model_name(model),
                "sample_count": samples,
                "generation": p.generation,
                "t_fit": p.t_fit,
                "rows": p.rows(),
                "frames_admitted": response.received,
                "refused": refused_json(&response),
            });
            println!("{}", serde_json::to_string_pretty(&doc)?);
            return Ok(());
        }
        println!("user {id:?} served by {:?}", self.prefix);
        println!("  model        {}", model_name(model).unwrap_or("(uncalibrated)"));
        println!("  samples      {samples}");
        println!("  generation   {}", p.generation);
        println!(
            "  frames       {} admitted since joining, {}",
            response.received,
            crate::watch::refusals(&response)
        );
        if p.t_fit > 0.0 {
            println!("  fitted at    t = {:.3} s (session time)", p.t_fit);
        } else {
            println!("  fitted at    not since the user joined");
        }
        println!("  parameters   a1        a2        b1        b2        c");
        for (axis, row) in ["yaw", "pitch"].iter().zip(p.rows()) {
            let cells: Vec<String> = row.iter().map(|v| format!("{v:>9.5}")).collect();
            println!("    {axis:<10} {}", cells.join(" "));
        }
        Ok(())
    }

    fn stats(&mut self, json: bool) -> Result<()> {
        let r = self.ask(ControlRequest::new(ControlOp::Stats))?;
        // A service built before the op answers it "invalid request": shown without.
        let counters = self
            .client
            .ask_while_busy(ControlRequest::new(ControlOp::Counters), self.timeout)
            .with_context(|| format!("asking the service {:?} (Counters)", self.prefix))?;
        let counters = (counters.status() == Ok(Status::Ok)).then_some(counters);
        if json {
            let doc = serde_json::json!({
                "prefix": self.prefix,
                "users": r.total,
                "received": r.received,
                "refused": refused_json(&r),
                "counters": counters.as_ref().map(counters_json),
            });
            println!("{}", serde_json::to_string_pretty(&doc)?);
            return Ok(());
        }
        println!("service {:?}: {} user(s) served", self.prefix, r.total);
        println!("{}", crate::watch::input_line(Some(&r)));
        if let Some(c) = &counters {
            let cells: Vec<String> = Counter::ALL
                .iter()
                .map(|counter| format!("{} {}", counter.name(), c.counter(*counter)))
                .collect();
            println!("work: {}", cells.join(", "));
        }
        Ok(())
    }

    /// Asks a write and says what was done.
    fn write(&mut self, request: ControlRequest, done: &str) -> Result<()> {
        let response = self.ask(request)?;
        let message = response.message().unwrap_or("");
        if message.is_empty() {
            println!("{done}");
        } else {
            println!("{done}: {message}");
        }
        Ok(())
    }
}

/// The model's name, `None` while uncalibrated.
fn model_name(model: ModelCode) -> Option<&'static str> {
    (model != ModelCode::None).then(|| model.name())
}
