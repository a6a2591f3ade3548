//! `gazecal`: the command line of the gazecal project.

mod bar;
mod config;
mod control;
mod convert;
mod demo;
mod engine_demo;
mod eval;
mod live;
mod priors;
mod replay;
mod serve;
mod simulate;
mod users;
mod watch;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// Online, session-free calibration of remote gaze estimators from
/// conversation and manipulation attention priors.
///
/// Start with `gazecal demo`: a simulated four-person meeting replayed in
/// real time through the live system (calibration service, three publisher
/// processes, a consumer; iceoryx2 shared memory), with a live per-user
/// table and a summary of the accuracy gained. By hand, the same is:
///
///   gazecal simulate --scenario meeting4 --duration 60 -o m.jsonl
///   gazecal serve --prefix demo &
///   gazecal watch --prefix demo --truth m.jsonl &
///   gazecal replay m.jsonl --prefix demo
///   gazecal control list --prefix demo     (while it runs: users, models)
///
/// Offline: `gazecal eval` scores recordings with the paper's protocol.
/// Logs go to stderr (RUST_LOG filters them, default info).
#[derive(Debug, Parser)]
#[command(name = "gazecal", version, about, verbatim_doc_comment)]
struct Cli {
    /// Default log filter when RUST_LOG is not set (e.g. warn, info, debug).
    #[arg(
        long,
        global = true,
        default_value = "info",
        value_name = "FILTER",
        hide = true
    )]
    log: String,
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// The live demo: a simulated meeting through the real processes.
    ///
    /// Simulates a four-person meeting (`meeting4`, 50 s by default) to a
    /// temporary file, starts `gazecal serve` and the three publishers
    /// (`gazecal publish`) as child processes on a fresh service prefix,
    /// replays the meeting in real time and consumes the corrected gaze
    /// here, showing per user whether the calibration has converged, the
    /// model, the sample count, the current VFOA, latencies and the error
    /// against the simulation's truth over the last 5 s. At the end: per
    /// user the raw vs calibrated angular error and VFOA accuracy (second
    /// half of the session, calibrated frames) and the latency percentiles
    /// from the estimator's publish to this process's receipt. Ctrl-C stops
    /// everything and removes the temporary file.
    ///
    /// `--engine`: the engine alone, in process — a meeting user and a dyad
    /// user with a known estimator error and weak labels right only part of
    /// the time, calibrated offline and online with every model, and the
    /// angular error and VFOA accuracy of each against the truth.
    Demo(demo::DemoArgs),
    /// Run the calibration service in the foreground until Ctrl-C / SIGTERM.
    ///
    /// Subscribes to `<prefix>/v1/{gaze,targets,speech,actions,clock}`,
    /// keeps an online calibration per user and publishes corrected gaze +
    /// VFOA on `<prefix>/v1/corrected` and each user's parameters on
    /// `<prefix>/v1/params`; answers control requests on `<prefix>/v1/control`.
    Serve(serve::ServeArgs),
    /// Replay a recording into a running service.
    ///
    /// Starts the three publisher
    /// processes (`gazecal publish --role estimator|scene|context`) with a
    /// shared start instant and returns when all three finish (an error
    /// naming the one that failed otherwise).
    Replay(replay::ReplayArgs),
    /// Live per-user table of a running service's corrected gaze.
    ///
    /// Per user: calibrated
    /// or not, model, sample count, current VFOA, latencies (service publish
    /// − estimator publish, and receipt here − estimator publish) and, with
    /// `--truth`, the error against the recording's truth. Ctrl-C ends it
    /// and prints a summary.
    Watch(watch::WatchArgs),
    /// Print (`default`) or check (`check FILE`) the service's configuration.
    #[command(subcommand)]
    Config(config::ConfigCommand),
    /// One publisher process (what `gazecal replay` starts).
    ///
    /// Replays one role's share of a recording
    /// (what `gazecal replay` starts three times; same flags as the
    /// gazecal-estimator, gazecal-scene and gazecal-context binaries).
    Publish(PublishArgs),
    /// Score calibration on session recordings (spec/eval-json-v1.md).
    ///
    /// Rows: the uncalibrated baseline, then every model fitted on the
    /// annotated targets (oracle) and on the weak labels of the attention
    /// priors (prior). A table by default; `--json` prints one JSON document
    /// on stdout. Reads .jsonl / .jsonl.gz session recordings and idiap-txt
    /// (.txt) files.
    Eval(eval::EvalArgs),
    /// Write a simulated session recording (gzip when FILE ends in .gz).
    Simulate(simulate::SimulateArgs),
    /// Convert idiap-txt files (one subject each) into one session recording.
    Convert(convert::ConvertArgs),
    /// The calibration store: list, export, delete stored users, or change their settings.
    ///
    /// Works on the store of a running or a stopped service (`--store`, or
    /// the path `gazecal serve` uses for the same `--config`/`--prefix`).
    /// `list [--json]`: id, model, sample count and last update of everyone;
    /// `export ID`: one user's whole calibration as JSON; `delete ID`: the
    /// running service forgets them (memory and store), or, with no service
    /// running, they are removed from the file; `force ID MODEL`,
    /// `refit-policy ID …`, `clear-settings ID`: the model choice and refit
    /// policy of a stored user, set through the running service (served or
    /// not) or, with no service running, in the file.
    Users(users::UsersArgs),
    /// The control API of a running service: served users, counters, resets, models.
    ///
    /// `list [--json]`: the users served now (id, model, calibration-set
    /// size); `get ID [--json]`: one user's model, parameters and frames
    /// admitted and refused since joining; `stats [--json]`: samples
    /// received and refused per reason; `reset ID`, `force ID MODEL|auto`,
    /// `refit-policy [--user ID] --every-samples N --every-seconds S`,
    /// `clear-settings ID|--all` (model choice and refit policy back to the
    /// configuration's): change what the service does from the next frame
    /// on. `gazecal users` works on the calibration store instead.
    Control(control::ControlArgs),
    /// Labelling statistics of the priors (paper Fig. 7–8): precision of the
    /// weak labels against the annotation and the share of frames kept,
    /// with and without the physical and gaze-cue constraints.
    Priors(priors::PriorsArgs),
}

/// Options of `gazecal publish`.
#[derive(Debug, clap::Args)]
struct PublishArgs {
    /// estimator: gaze → `<P>/v1/gaze`; scene: target, target_gone →
    /// `<P>/v1/targets`; context: speech, action → `<P>/v1/speech`, `<P>/v1/actions`.
    #[arg(long, value_enum)]
    role: gazecal_clients::publisher::Role,
    #[command(flatten)]
    args: gazecal_clients::publisher::PublisherArgs,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    live::set_log_filter(&cli.log);
    gazecal_ipc_types::log::init(
        tracing_subscriber::EnvFilter::try_from_default_env()
            .or_else(|_| tracing_subscriber::EnvFilter::try_new(&cli.log))
            .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
    );
    let outcome = match cli.command {
        Command::Demo(args) => demo::run(&args),
        Command::Serve(args) => serve::run(&args),
        Command::Replay(args) => replay::run(&args),
        Command::Watch(args) => watch::run(&args),
        Command::Config(command) => config::run(&command),
        Command::Publish(p) => gazecal_clients::publisher::run(p.role, &p.args).map(|_| ()),
        Command::Eval(args) => eval::run(&args),
        Command::Simulate(args) => simulate::run(&args),
        Command::Convert(args) => convert::run(&args),
        Command::Priors(args) => priors::run(&args),
        Command::Users(args) => users::run(&args),
        Command::Control(args) => control::run(&args),
    };
    match outcome {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // One line: the context chain joined by ": ".
            eprintln!("gazecal: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
