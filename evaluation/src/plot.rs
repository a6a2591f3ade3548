//! SVG figures of an evaluation, written by hand (no plotting dependency):
//! per user, the angular error over time (raw vs calibrated, moving
//! average), and the calibration samples' `ĝ − g` with the LMedS inliers and
//! outliers of a constant-offset fit and the fitted offset (as the paper's
//! Fig. 11).
//!
//! The calibrated curve uses the parameters a row ends with: the prior
//! `auto` row when evaluated, else the last prior row (online: its final
//! parameters, so the curve shows what the end state would do, not the
//! online trajectory).

use crate::error::EvalError;
use crate::evaluate::{EvaluatedUser, Evaluation};
use crate::protocol::{choice_name, EvalConfig, Method};
use crate::score::ScoringTable;
use gazecal_engine::{fit_robust, seeded_rng, FitScratch, ModelChoice, ModelKind};
use std::fmt::Write;
use std::path::{Path, PathBuf};

const W: f64 = 720.0;
const H: f64 = 360.0;
const MARGIN: f64 = 50.0;

/// A plot area with data ranges mapped to pixels.
struct Canvas {
    body: String,
    x: (f64, f64),
    y: (f64, f64),
}

impl Canvas {
    fn new(title: &str, x: (f64, f64), y: (f64, f64), x_label: &str, y_label: &str) -> Self {
        let mut c = Canvas {
            body: String::new(),
            x: widen(x),
            y: widen(y),
        };
        let _ = write!(
            c.body,
            r##"<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{H}" font-family="sans-serif" font-size="11"><rect width="100%" height="100%" fill="white"/><text x="{}" y="18" text-anchor="middle" font-size="13">{}</text><rect x="{MARGIN}" y="{MARGIN}" width="{}" height="{}" fill="none" stroke="#444"/><text x="{}" y="{}" text-anchor="middle">{}</text><text transform="translate(14 {}) rotate(-90)" text-anchor="middle">{}</text>"##,
            W / 2.0,
            escape(title),
            W - 2.0 * MARGIN,
            H - 2.0 * MARGIN,
            W / 2.0,
            H - 12.0,
            escape(x_label),
            H / 2.0,
            escape(y_label)
        );
        for k in 0..=4 {
            let f = k as f64 / 4.0;
            let (xv, yv) = (c.x.0 + f * (c.x.1 - c.x.0), c.y.0 + f * (c.y.1 - c.y.0));
            let _ = write!(
                c.body,
                r##"<text x="{:.1}" y="{:.1}" text-anchor="middle">{:.3}</text><text x="{:.1}" y="{:.1}" text-anchor="end">{:.3}</text>"##,
                c.px(xv),
                H - MARGIN + 14.0,
                Tick(xv),
                MARGIN - 4.0,
                c.py(yv) + 4.0,
                Tick(yv)
            );
        }
        c
    }

    fn px(&self, x: f64) -> f64 {
        MARGIN + (x - self.x.0) / (self.x.1 - self.x.0) * (W - 2.0 * MARGIN)
    }

    fn py(&self, y: f64) -> f64 {
        H - MARGIN - (y - self.y.0) / (self.y.1 - self.y.0) * (H - 2.0 * MARGIN)
    }

    fn polyline(&mut self, points: &[(f64, f64)], colour: &str) {
        let mut d = String::new();
        for (x, y) in points {
            let _ = write!(
                d,
                "{:.1},{:.1} ",
                self.px(*x),
                self.py(y.clamp(self.y.0, self.y.1))
            );
        }
        let _ = write!(
            self.body,
            r#"<polyline fill="none" stroke="{colour}" stroke-width="1.2" points="{d}"/>"#
        );
    }

    fn dot(&mut self, x: f64, y: f64, r: f64, colour: &str) {
        let _ = write!(
            self.body,
            r#"<circle cx="{:.1}" cy="{:.1}" r="{r}" fill="{colour}" fill-opacity="0.5"/>"#,
            self.px(x),
            self.py(y)
        );
    }

    fn legend(&mut self, k: usize, text: &str, colour: &str) {
        let y = MARGIN + 14.0 + 14.0 * k as f64;
        let _ = write!(
            self.body,
            r#"<rect x="{}" y="{}" width="10" height="10" fill="{colour}"/><text x="{}" y="{}">{}</text>"#,
            W - MARGIN - 150.0,
            y - 9.0,
            W - MARGIN - 135.0,
            y,
            escape(text)
        );
    }

    fn finish(mut self) -> String {
        self.body.push_str("</svg>\n");
        self.body
    }
}

/// Tick labels with few digits.
struct Tick(f64);

impl std::fmt::Display for Tick {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let v = self.0;
        if v.abs() >= 100.0 {
            write!(f, "{v:.0}")
        } else {
            write!(f, "{v:.1}")
        }
    }
}

fn widen((lo, hi): (f64, f64)) -> (f64, f64) {
    if !(lo.is_finite() && hi.is_finite()) {
        (0.0, 1.0)
    } else if hi - lo < 1e-9 {
        (lo - 0.5, hi + 0.5)
    } else {
        (lo, hi)
    }
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}

fn range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
        (lo.min(v), hi.max(v))
    })
}

/// Centred moving average over `window` points, then at most `keep` points.
fn smooth(series: &[(f64, f64)], window: usize, keep: usize) -> Vec<(f64, f64)> {
    if series.is_empty() {
        return Vec::new();
    }
    let half = window / 2;
    let mut prefix = Vec::with_capacity(series.len() + 1);
    prefix.push(0.0);
    for (_, y) in series {
        prefix.push(prefix.last().copied().unwrap_or(0.0) + y);
    }
    let step = series.len().div_ceil(keep.max(1)).max(1);
    (0..series.len())
        .step_by(step)
        .map(|i| {
            let (a, b) = (i.saturating_sub(half), (i + half + 1).min(series.len()));
            (series[i].0, (prefix[b] - prefix[a]) / (b - a) as f64)
        })
        .collect()
}

fn error_figure(user: &EvaluatedUser, row_name: &str, row: usize, threshold: f64) -> String {
    let f = &user.data.frames;
    let table = ScoringTable::new(f, threshold);
    let to_time = |v: Vec<(usize, f64)>| v.into_iter().map(|(i, e)| (f.t[i], e)).collect::<Vec<_>>();
    let raw = to_time(table.errors(|i| f.gaze[i]));
    let params = user.results.get(row).and_then(|r| r.params);
    let calibrated = params.map(|p| to_time(table.errors(|i| p.apply(f.gaze[i], f.head[i]))));
    let (raw_s, cal_s) = (smooth(&raw, 61, 1500), calibrated.map(|c| smooth(&c, 61, 1500)));
    let t = range(raw.iter().map(|p| p.0));
    let top = range(raw_s.iter().chain(cal_s.iter().flatten()).map(|p| p.1)).1;
    let title = format!(
        "{} {}: angular error (2 s moving average)",
        user.data.recording, user.data.name
    );
    let mut c = Canvas::new(&title, t, (0.0, top.max(1.0) * 1.05), "time (s)", "angErr (°)");
    c.polyline(&raw_s, "#d62728");
    c.legend(0, "uncalibrated", "#d62728");
    if let Some(cal) = &cal_s {
        c.polyline(cal, "#1f77b4");
        c.legend(1, &format!("calibrated ({row_name})"), "#1f77b4");
    }
    c.finish()
}

fn residual_figure(user: &EvaluatedUser, seed: u64, config: &EvalConfig) -> Option<String> {
    let set = &user.prior;
    let mut scratch = FitScratch::new();
    let fit = fit_robust(
        set,
        ModelKind::Cst,
        &config.robust,
        &mut seeded_rng(seed),
        &mut scratch,
    )
    .ok()?;
    let inliers = scratch.inliers(0);
    let points: Vec<(f64, f64, bool)> = set
        .iter()
        .zip(inliers)
        .map(|(s, inlier)| {
            let d = s.target - s.gaze;
            (d.x.to_degrees(), d.y.to_degrees(), *inlier)
        })
        .collect();
    let step = points.len().div_ceil(4000).max(1);
    let x = range(points.iter().map(|p| p.0));
    let y = range(points.iter().map(|p| p.1));
    let title = format!(
        "{} {}: ĝ − g of {} prior samples, Cst LMedS ({} inliers)",
        user.data.recording, user.data.name, fit.n_samples, fit.n_inliers[0]
    );
    let mut c = Canvas::new(&title, x, y, "yaw difference (°)", "pitch difference (°)");
    for p in points.iter().step_by(step) {
        let colour = if p.2 { "#2ca02c" } else { "#999999" };
        c.dot(p.0, p.1, 1.6, colour);
    }
    let (cx, cy) = (fit.params.c.x.to_degrees(), fit.params.c.y.to_degrees());
    c.dot(cx, cy, 5.0, "#d62728");
    c.legend(0, "inlier", "#2ca02c");
    c.legend(1, "outlier", "#999999");
    c.legend(2, &format!("offset ({cx:.1}°, {cy:.1}°)"), "#d62728");
    Some(c.finish())
}

fn file_stem(user: &EvaluatedUser) -> String {
    let stem = Path::new(&user.data.recording)
        .file_name()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let stem = stem.split('.').next().unwrap_or_default().to_owned();
    let clean = |s: &str| {
        s.chars()
            .map(|c| if c.is_alphanumeric() || c == '-' { c } else { '_' })
            .collect::<String>()
    };
    format!("{}_{}", clean(&stem), clean(&user.data.name))
}

/// Writes the figures of every user into `dir` (created if needed);
/// returns how many files were written.
pub fn write_plots(dir: &Path, evaluation: &Evaluation, config: &EvalConfig) -> Result<usize, EvalError> {
    let write = |path: PathBuf, text: String| {
        std::fs::write(&path, text).map_err(|source| EvalError::Write {
            path: path.display().to_string(),
            source,
        })
    };
    std::fs::create_dir_all(dir).map_err(|source| EvalError::Write {
        path: dir.display().to_string(),
        source,
    })?;
    let rows = &evaluation.rows;
    let shown = rows
        .iter()
        .position(|r| r.method == Method::Prior && r.model == Some(ModelChoice::Auto))
        .or_else(|| rows.iter().rposition(|r| r.method == Method::Prior))
        .unwrap_or(0);
    let row_name = rows[shown].model.map_or("baseline", choice_name);
    let threshold = config.vfoa_threshold_deg.to_radians();
    let mut written = 0;
    for (k, user) in evaluation.users.iter().enumerate() {
        let stem = file_stem(user);
        write(
            dir.join(format!("{stem}_error.svg")),
            error_figure(user, row_name, shown, threshold),
        )?;
        written += 1;
        if let Some(svg) = residual_figure(user, config.seed ^ k as u64, config) {
            write(dir.join(format!("{stem}_residuals.svg")), svg)?;
            written += 1;
        }
    }
    Ok(written)
}
