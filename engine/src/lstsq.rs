//! Regularised linear least squares for the per-axis regressions of the
//! calibration models (Eq. 15–16), by normal equations on a 5×5 system.
//!
//! Every model is written over the same five regressors
//! `x = [g_yaw, g_pitch, h_yaw, h_pitch, 1]`; a model's unused columns are
//! pinned to zero, and the constant model fits `ĝ − g` (its fixed `A = I`).
//! One code path therefore serves all five models, at the price of a few
//! multiplications by zero.

// Matrix code reads best with explicit indices, as the formulas are written.
#![allow(clippy::needless_range_loop)]

use crate::model::ModelKind;
use nalgebra::{Matrix5, Vector5};

/// Number of regressors of the widest model.
pub(crate) const WIDTH: usize = 5;

/// Index of the constant (translation) regressor, which is never penalised.
const OFFSET_COLUMN: usize = 4;

/// Smallest accepted ratio of a Cholesky pivot to its diagonal entry: below
/// it the regressors are (numerically) collinear and the system is refused.
const MIN_PIVOT_RATIO: f64 = 1e-10;

/// The regressors a model fits and what it keeps fixed.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Design {
    active: [bool; WIDTH],
    /// `A` is fixed to the identity (the constant model): fit `ĝ − g`.
    fixed_identity: bool,
    /// The ridge precision λ applied to every active `a`, `b` coefficient.
    lambda: f64,
}

impl Design {
    /// The design of `model` with precision `lambda` on its `a`, `b`
    /// coefficients (ignored for models that are not regularised unless
    /// `force_lambda` is set, which the proposal fits use).
    pub(crate) fn new(model: ModelKind, lambda: f64) -> Self {
        let gaze = model.uses_gaze();
        let head = model.uses_head();
        Design {
            active: [gaze, gaze, head, head, true],
            fixed_identity: !gaze,
            lambda: if model.regularised() { lambda } else { 0.0 },
        }
    }

    /// True when the design penalises its coefficients (λ > 0).
    pub(crate) fn is_regularised(&self) -> bool {
        self.lambda > 0.0
    }

    /// The same design without regularisation.
    pub(crate) fn unregularised(self) -> Self {
        Design { lambda: 0.0, ..self }
    }

    /// The regression target of one axis for a sample: `ĝ` minus the fixed
    /// part of the model.
    #[inline]
    pub(crate) fn response(&self, target: f64, gaze_same_axis: f64) -> f64 {
        if self.fixed_identity {
            target - gaze_same_axis
        } else {
            target
        }
    }

    /// Completes solved rows into full `[a b c]` rows (adds back `A = I` for
    /// the constant model).
    pub(crate) fn full_rows(&self, mut rows: [[f64; WIDTH]; 2]) -> [[f64; WIDTH]; 2] {
        if self.fixed_identity {
            rows[0][0] += 1.0;
            rows[1][1] += 1.0;
        }
        rows
    }
}

/// Accumulated `XᵀX` and `Xᵀy` (both axes) of a set of samples.
#[derive(Debug, Clone, Copy)]
pub(crate) struct NormalEquations {
    xtx: Matrix5<f64>,
    xty: [Vector5<f64>; 2],
    count: usize,
}

impl NormalEquations {
    /// No sample yet.
    pub(crate) fn new() -> Self {
        NormalEquations {
            xtx: Matrix5::zeros(),
            xty: [Vector5::zeros(), Vector5::zeros()],
            count: 0,
        }
    }

    /// Adds one sample with regressors `x` and responses `y` (yaw, pitch).
    #[inline]
    pub(crate) fn add(&mut self, x: [f64; WIDTH], y: [f64; 2]) {
        for i in 0..WIDTH {
            for j in i..WIDTH {
                self.xtx[(i, j)] += x[i] * x[j];
            }
            self.xty[0][i] += x[i] * y[0];
            self.xty[1][i] += x[i] * y[1];
        }
        self.count += 1;
    }

    /// Number of samples added.
    pub(crate) fn count(&self) -> usize {
        self.count
    }

    /// Solves axis `axis` (0 = yaw, 1 = pitch):
    /// `θ = (XᵀX + Λ)⁻¹ (Xᵀy + Λ θ₀)` over the design's active columns, the
    /// others held at zero. `None` when the system is singular.
    pub(crate) fn solve_axis(&self, design: &Design, axis: usize) -> Option<[f64; WIDTH]> {
        let factor = self.factorise(design)?;
        finite(factor.solve(self.rhs(design, axis)))
    }

    /// Solves both axes with one factorisation (they share `XᵀX + Λ`);
    /// `None` when the system is singular.
    pub(crate) fn solve(&self, design: &Design) -> Option<[[f64; WIDTH]; 2]> {
        let factor = self.factorise(design)?;
        Some([
            finite(factor.solve(self.rhs(design, 0)))?,
            finite(factor.solve(self.rhs(design, 1)))?,
        ])
    }

    /// Cholesky factor of `XᵀX + Λ` restricted to the active columns (the
    /// inactive ones get an identity row and column), or `None` when a pivot
    /// is too small relative to its diagonal entry.
    fn factorise(&self, design: &Design) -> Option<Cholesky5> {
        let mut m = [[0.0; WIDTH]; WIDTH];
        for i in 0..WIDTH {
            if !design.active[i] {
                m[i][i] = 1.0;
                continue;
            }
            for j in 0..=i {
                if design.active[j] {
                    m[i][j] = self.xtx[(j, i)];
                }
            }
            if i != OFFSET_COLUMN {
                m[i][i] += design.lambda;
            }
        }
        Cholesky5::new(m)
    }

    /// `Xᵀy + Λ θ₀` of one axis over the active columns; θ₀ is the identity
    /// prior: 1 on the own-axis gaze gain, 0 elsewhere.
    fn rhs(&self, design: &Design, axis: usize) -> [f64; WIDTH] {
        let mut rhs = [0.0; WIDTH];
        for (i, slot) in rhs.iter_mut().enumerate() {
            if design.active[i] {
                *slot = self.xty[axis][i];
            }
        }
        if design.active[axis] && !design.fixed_identity {
            rhs[axis] += design.lambda;
        }
        rhs
    }
}

/// The Cholesky factor `L` (`M = L Lᵀ`) of a symmetric positive definite
/// 5×5 matrix, on plain arrays: the LMedS loop solves one such system per
/// proposal, and a fully unrolled fixed-size factorisation is several times
/// cheaper there than a general one.
struct Cholesky5 {
    l: [[f64; WIDTH]; WIDTH],
}

impl Cholesky5 {
    /// Factorises the lower triangle of `m`; `None` when a pivot is not
    /// clearly positive (the matrix is singular or nearly so).
    #[inline]
    fn new(m: [[f64; WIDTH]; WIDTH]) -> Option<Self> {
        let mut l = [[0.0; WIDTH]; WIDTH];
        for j in 0..WIDTH {
            let mut d = m[j][j];
            for k in 0..j {
                d -= l[j][k] * l[j][k];
            }
            if d.is_nan() || d <= MIN_PIVOT_RATIO * m[j][j] {
                return None;
            }
            let pivot = d.sqrt();
            l[j][j] = pivot;
            for i in j + 1..WIDTH {
                let mut v = m[i][j];
                for k in 0..j {
                    v -= l[i][k] * l[j][k];
                }
                l[i][j] = v / pivot;
            }
        }
        Some(Cholesky5 { l })
    }

    /// Solves `L Lᵀ x = b`.
    #[inline]
    fn solve(&self, b: [f64; WIDTH]) -> [f64; WIDTH] {
        let l = &self.l;
        let mut z = [0.0; WIDTH];
        for i in 0..WIDTH {
            let mut v = b[i];
            for k in 0..i {
                v -= l[i][k] * z[k];
            }
            z[i] = v / l[i][i];
        }
        let mut x = [0.0; WIDTH];
        for i in (0..WIDTH).rev() {
            let mut v = z[i];
            for k in i + 1..WIDTH {
                v -= l[k][i] * x[k];
            }
            x[i] = v / l[i][i];
        }
        x
    }
}

fn finite(theta: [f64; WIDTH]) -> Option<[f64; WIDTH]> {
    theta.iter().all(|v| v.is_finite()).then_some(theta)
}
#[cfg(test)]
mod tests {
    use super::*;

    fn x(gy: f64, gp: f64, hy: f64, hp: f64) -> [f64; WIDTH] {
        [gy, gp, hy, hp, 1.0]
    }

    #[test]
    fn exact_data_is_solved_exactly() {
        let truth = [[1.1, 0.05, 0.2, -0.1, 0.03], [-0.04, 0.9, 0.0, 0.3, -0.02]];
        let design = Design::new(ModelKind::LinHeadGaze, 0.0);
        let mut ne = NormalEquations::new();
        let pts = [
            x(0.1, 0.2, -0.3, 0.05),
            x(-0.2, 0.1, 0.2, 0.1),
            x(0.3, -0.1, 0.1, -0.2),
            x(0.0, 0.0, -0.1, 0.3),
            x(0.25, 0.3, 0.4, 0.0),
            x(-0.3, -0.2, 0.0, 0.1),
        ];
        for p in pts {
            let y = [0, 1].map(|a| (0..WIDTH).map(|i| truth[a][i] * p[i]).sum::<f64>());
            ne.add(p, y);
        }
        let rows = design.full_rows(ne.solve(&design).unwrap());
        for a in 0..2 {
            for i in 0..WIDTH {
                assert!((rows[a][i] - truth[a][i]).abs() < 1e-10, "{rows:?}");
            }
        }
    }

    #[test]
    fn collinear_data_is_refused_and_ridge_rescues_it() {
        let mut ne = NormalEquations::new();
        for k in 0..10 {
            let v = k as f64 * 0.01;
            ne.add(x(v, 2.0 * v, 0.0, 0.0), [v, 2.0 * v]);
        }
        assert!(ne.solve(&Design::new(ModelKind::LinGaze, 0.0)).is_none());
        let rows = ne.solve(&Design::new(ModelKind::LinGazeReg, 3.0)).unwrap();
        assert!(rows.iter().flatten().all(|v| v.is_finite()));
    }

    #[test]
    fn huge_lambda_pins_the_prior_and_leaves_the_offset_free() {
        let mut ne = NormalEquations::new();
        for k in 0..20 {
            let v = k as f64 * 0.02 - 0.2;
            ne.add(x(v, -v, 0.0, 0.0), [2.0 * v + 0.1, -0.5 * v - 0.05]);
        }
        let design = Design::new(ModelKind::LinGazeReg, 1e12);
        let rows = ne.solve(&design).unwrap();
        assert!((rows[0][0] - 1.0).abs() < 1e-6 && rows[0][1].abs() < 1e-6);
        assert!((rows[1][1] - 1.0).abs() < 1e-6 && rows[1][0].abs() < 1e-6);
        // With A pinned to I the offsets are the mean residuals (0.1, −0.05 + mean(v)…).
        assert!(rows[0][4].is_finite() && rows[1][4].is_finite());
        assert_eq!(rows[0][2], 0.0);
    }
}
