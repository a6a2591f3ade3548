//! The whole evaluation: one streaming pass per recording (in parallel over
//! recordings) collects each user's compact data, then every (user, row)
//! pair is fitted and scored in parallel (rayon). Each pair has its own
//! generator seeded from `--seed`, the user and the row, so the result does
//! not depend on scheduling.

use crate::data::{collect_recording, LabelEntry, UserData};
use crate::error::EvalError;
use crate::offline::{baseline, offline, UserResult};
use crate::online::online;
use crate::progress::Progress;
use crate::protocol::{choice_name, rows, task_seed, EvalConfig, Method, Mode, Row};
use crate::report::{EvalReport, RowReport, UserReport, FORMAT, VERSION};
use crate::score::ScoringTable;
use crate::source::display_name;
use gazecal_engine::{ModelChoice, SampleSet};
use rayon::prelude::*;
use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

/// One scored user with what its rows were fitted on.
#[derive(Debug, Clone)]
pub struct EvaluatedUser {
    /// The user's data in the scored recording.
    pub data: UserData,
    /// The weak labels the prior rows were fitted on (the calibration
    /// recording's, in cross-session mode).
    pub prior: SampleSet,
    /// One result per row, in report order.
    pub results: Vec<UserResult>,
}

/// The report and the per-user details behind it (for plots).
#[derive(Debug, Clone)]
pub struct Evaluation {
    /// The report.
    pub report: EvalReport,
    /// The rows, in report order.
    pub rows: Vec<Row>,
    /// Every scored user.
    pub users: Vec<EvaluatedUser>,
}

/// Where one user's calibration samples come from.
struct Prepared {
    table: ScoringTable,
    oracle: Vec<LabelEntry>,
    oracle_set: SampleSet,
    prior_set: SampleSet,
}

fn set_of(labels: &[LabelEntry]) -> SampleSet {
    labels.iter().map(|l| l.sample).collect()
}

/// The tasks' indices, the likely longest first: the automatic choice's
/// rows (nine fold fits and a final one each) before the fixed models, the
/// larger sample sets first within each, the uncalibrated baseline last.
/// Started in this order, the last task to finish is a short one, so both
/// cores stay busy until the end (results do not depend on the order:
/// each task has its own generator).
fn longest_first(tasks: &[(usize, usize)], rows: &[Row], prepared: &[Prepared]) -> Vec<usize> {
    let cost = |&(u, r): &(usize, usize)| {
        let row = &rows[r];
        let set = match row.method {
            Method::Oracle => &prepared[u].oracle_set,
            _ => &prepared[u].prior_set,
        };
        match row.model {
            None => 0,
            Some(ModelChoice::Auto) => 10 * set.len() + 1,
            Some(ModelChoice::Fixed(_)) => set.len() + 1,
        }
    };
    let mut order: Vec<usize> = (0..tasks.len()).collect();
    // A stable sort: equal costs keep the report order.
    order.sort_by_key(|&t| std::cmp::Reverse(cost(&tasks[t])));
    order
}

/// Runs `task(t)` for every `t` of `order` on rayon's threads, each thread
/// taking the next task of `order` when it is free (rather than rayon's
/// halving of the range, which would start the longest tasks last on one
/// thread); returns the results by task index (`count` tasks).
fn run_in_order<T: Send>(order: &[usize], count: usize, task: impl Fn(usize) -> T + Sync) -> Vec<T> {
    let next = AtomicUsize::new(0);
    let workers = rayon::current_num_threads().clamp(1, order.len().max(1));
    let mut done: Vec<(usize, T)> = (0..workers)
        .into_par_iter()
        .flat_map_iter(|_| {
            let mut mine = Vec::new();
            while let Some(&t) = order.get(next.fetch_add(1, Ordering::Relaxed)) {
                mine.push((t, task(t)));
            }
            mine
        })
        .collect();
    done.sort_unstable_by_key(|(t, _)| *t);
    debug_assert!(done.len() == count && done.iter().enumerate().all(|(i, (t, _))| i == *t));
    done.into_iter().map(|(_, result)| result).collect()
}

/// Reads every recording (in parallel, each streamed) and returns their
/// users; the first failing input in argument order is the error reported.
pub fn collect_all(
    paths: &[PathBuf],
    config: &EvalConfig,
    first_index: usize,
    progress: &dyn Progress,
) -> Result<Vec<UserData>, EvalError> {
    let collected: Vec<Result<Vec<UserData>, EvalError>> = paths
        .par_iter()
        .enumerate()
        .map(|(k, path)| {
            let users = collect_recording(path, config.fps, config.labels, first_index + k);
            progress.advance(1);
            users
        })
        .collect();
    let mut users = Vec::new();
    for recording in collected {
        users.extend(recording?);
    }
    Ok(users)
}

fn check(config: &EvalConfig) -> Result<(), EvalError> {
    let bad = |m: &str| Err(EvalError::Config(m.to_owned()));
    if !(config.vfoa_threshold_deg.is_finite() && config.vfoa_threshold_deg > 0.0) {
        return bad("the VFOA threshold must be a positive number of degrees");
    }
    if config.calibrate_on.is_some() && config.mode == Mode::Online {
        return bad("--calibrate-on is an offline protocol (fit on one session, score another)");
    }
    if !(config.fps.is_finite() && config.fps > 0.0) {
        return bad("--fps must be positive");
    }
    Ok(())
}

/// Evaluates `paths` (pooled: every user of every recording is one user of
/// the averages) under `config`.
pub fn evaluate(
    paths: &[PathBuf],
    config: &EvalConfig,
    progress: &dyn Progress,
) -> Result<Evaluation, EvalError> {
    let started = Instant::now();
    check(config)?;
    if paths.is_empty() {
        return Err(EvalError::NoRecordings);
    }
    let all_paths: Vec<PathBuf> = paths
        .iter()
        .chain(config.calibrate_on.as_ref())
        .cloned()
        .collect();
    progress.start("reading", all_paths.len() as u64);
    let mut users = collect_all(&all_paths, config, 0, progress)?;
    progress.finish();
    let mut timings = vec![("read", started.elapsed().as_secs_f64())];
    let mut warnings = Vec::new();

    // Cross-session: the calibration recording's users are fit sources only.
    let sources: Vec<UserData> = match &config.calibrate_on {
        Some(path) => {
            let calibration: Vec<UserData> = users
                .extract_if(.., |u| u.recording_index == paths.len())
                .collect();
            users.retain(|u| {
                let found = calibration.iter().any(|c| c.name == u.name);
                if !found {
                    warnings.push(format!(
                        "{}: user {} is not in {}; left out",
                        u.recording,
                        u.name,
                        display_name(path)
                    ));
                }
                found
            });
            if users.is_empty() {
                return Err(EvalError::NoCommonUser(display_name(path)));
            }
            calibration
        }
        None => Vec::new(),
    };

    let threshold = config.vfoa_threshold_deg.to_radians();
    let prepared: Vec<Prepared> = users
        .par_iter()
        .map(|u| {
            let source = sources.iter().find(|c| c.name == u.name).unwrap_or(u);
            let oracle = source.oracle_labels();
            Prepared {
                table: ScoringTable::new(&u.frames, threshold),
                oracle_set: set_of(&oracle),
                oracle,
                prior_set: set_of(&source.weak),
            }
        })
        .collect();

    timings.push(("prepare", started.elapsed().as_secs_f64()));
    let rows = rows(&config.models);
    let tasks: Vec<(usize, usize)> = (0..users.len())
        .flat_map(|u| (0..rows.len()).map(move |r| (u, r)))
        .collect();
    progress.start("calibrating", tasks.len() as u64);
    let order = longest_first(&tasks, &rows, &prepared);
    let results: Vec<UserResult> = run_in_order(&order, tasks.len(), |t| {
        let (u, r) = tasks[t];
        let (user, prep, row) = (&users[u], &prepared[u], &rows[r]);
        let seed = task_seed(config.seed, user.recording_index, user.user_index, row);
        let frames = &user.frames;
        let result = match (row.method, row.model, config.mode) {
            (Method::Baseline, _, _) | (_, None, _) => baseline(frames, &prep.table),
            (method, Some(choice), Mode::Offline) => {
                let set = if method == Method::Oracle {
                    &prep.oracle_set
                } else {
                    &prep.prior_set
                };
                offline(set, choice, frames, &prep.table, config, seed)
            }
            (method, Some(choice), Mode::Online) => {
                let labels = if method == Method::Oracle {
                    &prep.oracle
                } else {
                    &user.weak
                };
                online(labels, choice, frames, &prep.table, config, seed)
            }
        };
        progress.advance(1);
        result
    });
    progress.finish();
    timings.push(("calibrate and score", started.elapsed().as_secs_f64()));

    let mut per_row: Vec<Vec<UserReport>> = vec![Vec::with_capacity(users.len()); rows.len()];
    for (&(u, r), result) in tasks.iter().zip(&results) {
        let user = &users[u];
        per_row[r].push(UserReport {
            user: user.name.clone(),
            recording: user.recording.clone(),
            ang_err_deg: result.scores.ang_err_deg,
            ang_err_all_deg: result.scores.ang_err_all_deg,
            vfoa_acc: result.scores.vfoa_acc,
            n_scored: result.scores.n_scored,
            n_calib: result.n_calib,
            fitted_model: result.fitted_model.map(|m| m.name()),
        });
    }
    let row_reports = rows
        .iter()
        .zip(per_row)
        .map(|(row, per_user)| RowReport::new(row.method.name(), row.model.map(choice_name), per_user))
        .collect();

    let mut results = results.into_iter();
    let evaluated = users
        .into_iter()
        .zip(prepared)
        .map(|(data, prep)| EvaluatedUser {
            data,
            prior: prep.prior_set,
            results: results.by_ref().take(rows.len()).collect(),
        })
        .collect();

    let report = EvalReport {
        format: FORMAT,
        version: VERSION,
        recordings: paths.iter().map(|p| display_name(p)).collect(),
        mode: config.mode.name(),
        nmin: config.nmin,
        nmax: match config.mode {
            Mode::Offline => None,
            Mode::Online => config.nmax,
        },
        vfoa_threshold_deg: config.vfoa_threshold_deg,
        seed: config.seed,
        calibrate_on: config.calibrate_on.as_deref().map(display_name),
        rows: row_reports,
        elapsed_s: started.elapsed().as_secs_f64(),
        warnings,
        timings,
    };
    Ok(Evaluation {
        report,
        rows,
        users: evaluated,
    })
}
