//! The human-readable table of an evaluation (the default output of
//! `gazecal eval`).

use crate::report::EvalReport;
use std::fmt::Write;

fn num(value: Option<f64>, decimals: usize) -> String {
    value.map_or_else(|| "–".to_owned(), |v| format!("{v:.decimals$}"))
}

/// The report as a table: one line per row with the averages over users,
/// then one block per row with every user when `per_user` is set.
pub fn render(report: &EvalReport, per_user: bool) -> String {
    let mut out = String::new();
    let users = report.rows.first().map_or(0, |r| r.per_user.len());
    let _ = writeln!(
        out,
        "{} evaluation of {} ({} users), τ = {}°, seed {}{}",
        report.mode,
        report.recordings.join(", "),
        users,
        report.vfoa_threshold_deg,
        report.seed,
        report
            .calibrate_on
            .as_ref()
            .map_or(String::new(), |c| format!(", calibrated on {c}")),
    );
    let _ = writeln!(
        out,
        "{:<9} {:<18} {:>8} {:>10} {:>8} {:>9}",
        "method", "model", "angErr°", "angErrAll°", "vfoaAcc", "n_calib"
    );
    for row in &report.rows {
        let n_calib = if row.per_user.is_empty() {
            0.0
        } else {
            row.per_user.iter().map(|u| u.n_calib as f64).sum::<f64>() / row.per_user.len() as f64
        };
        let _ = writeln!(
            out,
            "{:<9} {:<18} {:>8} {:>10} {:>8} {:>9.0}",
            row.method,
            row.model.unwrap_or("–"),
            num(row.ang_err_deg, 2),
            num(row.ang_err_all_deg, 2),
            num(row.vfoa_acc, 3),
            n_calib
        );
    }
    if per_user {
        for row in &report.rows {
            let _ = writeln!(out, "\n{} {}", row.method, row.model.unwrap_or(""));
            for u in &row.per_user {
                let _ = writeln!(
                    out,
                    "  {:<24} {:<8} {:>8} {:>10} {:>8} {:>9} {}",
                    u.recording,
                    u.user,
                    num(u.ang_err_deg, 2),
                    num(u.ang_err_all_deg, 2),
                    num(u.vfoa_acc, 3),
                    u.n_calib,
                    u.fitted_model.unwrap_or("")
                );
            }
        }
    }
    let _ = writeln!(out, "({:.2} s)", report.elapsed_s);
    out
}
