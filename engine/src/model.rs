//! The calibration models of Eq. 10–13: `ĝ' = A g + B h + c`.

use crate::geometry::Angles;
use nalgebra::{Matrix2, Vector2};
use std::fmt;
use std::str::FromStr;

/// The family of a calibration model: which of `A`, `B`, `c` are free and
/// whether they are pulled towards the identity by ridge regularisation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ModelKind {
    /// A constant offset: `A = I`, `B = 0`; only `c` is fitted.
    Cst,
    /// Linear in gaze, unregularised: `A`, `c` free, `B = 0`.
    LinGaze,
    /// Linear in gaze with ridge regularisation of `A` towards `I`.
    LinGazeReg,
    /// Linear in gaze and head pose, unregularised.
    LinHeadGaze,
    /// Linear in gaze and head pose with `A → I`, `B → 0` regularisation.
    LinHeadGazeReg,
}

impl ModelKind {
    /// Every model, simplest first.
    pub const ALL: [ModelKind; 5] = [
        ModelKind::Cst,
        ModelKind::LinGaze,
        ModelKind::LinGazeReg,
        ModelKind::LinHeadGaze,
        ModelKind::LinHeadGazeReg,
    ];

    /// The snake_case name used in files, the CLI and the eval JSON.
    pub fn name(self) -> &'static str {
        match self {
            ModelKind::Cst => "cst",
            ModelKind::LinGaze => "lin_gaze",
            ModelKind::LinGazeReg => "lin_gaze_reg",
            ModelKind::LinHeadGaze => "lin_head_gaze",
            ModelKind::LinHeadGazeReg => "lin_head_gaze_reg",
        }
    }

    /// Free parameters per axis (1, 3 or 5).
    pub fn params_per_axis(self) -> usize {
        match self {
            ModelKind::Cst => 1,
            ModelKind::LinGaze | ModelKind::LinGazeReg => 3,
            ModelKind::LinHeadGaze | ModelKind::LinHeadGazeReg => 5,
        }
    }

    /// Size of a minimal subset for LMedS: as many samples as free
    /// parameters per axis.
    pub fn minimal_subset(self) -> usize {
        self.params_per_axis()
    }

    /// True when `B` (the head-pose term) is free.
    pub fn uses_head(self) -> bool {
        matches!(self, ModelKind::LinHeadGaze | ModelKind::LinHeadGazeReg)
    }

    /// True when `A` is free (every model but [`ModelKind::Cst`]).
    pub fn uses_gaze(self) -> bool {
        self != ModelKind::Cst
    }

    /// True for the ridge-regularised ("Reg") models.
    pub fn regularised(self) -> bool {
        matches!(self, ModelKind::LinGazeReg | ModelKind::LinHeadGazeReg)
    }
}

impl fmt::Display for ModelKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A model name that is not one of [`ModelKind::ALL`].
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "unknown model `{0}` (expected one of cst, lin_gaze, lin_gaze_reg, lin_head_gaze, lin_head_gaze_reg)"
)]
pub struct UnknownModel(pub String);

impl FromStr for ModelKind {
    type Err = UnknownModel;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        ModelKind::ALL
            .into_iter()
            .find(|m| m.name() == s)
            .ok_or_else(|| UnknownModel(s.to_owned()))
    }
}

/// Fitted parameters of `ĝ' = A g + B h + c`; every model is this shape
/// (the simpler ones with `A = I` and/or `B = 0`), so correcting a sample is
/// one code path for all of them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Params {
    /// Gaze gain `A` (rows: output yaw, pitch; columns: gaze yaw, pitch).
    pub a: Matrix2<f64>,
    /// Head-pose gain `B`.
    pub b: Matrix2<f64>,
    /// Offset `c`.
    pub c: Vector2<f64>,
}

impl Params {
    /// The uncalibrated estimator: `ĝ' = g`.
    pub fn identity() -> Self {
        Params {
            a: Matrix2::identity(),
            b: Matrix2::zeros(),
            c: Vector2::zeros(),
        }
    }

    /// The corrected gaze `ĝ' = A g + B h + c`.
    #[inline]
    pub fn apply(&self, gaze: Angles, head: Angles) -> Angles {
        self.a * gaze + self.b * head + self.c
    }

    /// The parameters as rows `[a11 a12 b11 b12 c1; a21 a22 b21 b22 c2]`,
    /// the layout the per-axis regressions solve for.
    pub fn to_rows(&self) -> [[f64; 5]; 2] {
        let row = |i: usize| {
            [
                self.a[(i, 0)],
                self.a[(i, 1)],
                self.b[(i, 0)],
                self.b[(i, 1)],
                self.c[i],
            ]
        };
        [row(0), row(1)]
    }

    /// Inverse of [`Params::to_rows`].
    pub fn from_rows(rows: [[f64; 5]; 2]) -> Self {
        let [y, p] = rows;
        Params {
            a: Matrix2::new(y[0], y[1], p[0], p[1]),
            b: Matrix2::new(y[2], y[3], p[2], p[3]),
            c: Vector2::new(y[4], p[4]),
        }
    }

    /// True when every parameter is finite.
    pub fn is_finite(&self) -> bool {
        self.to_rows().iter().flatten().all(|v| v.is_finite())
    }
}

impl Default for Params {
    fn default() -> Self {
        Self::identity()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::angles;

    #[test]
    fn names_round_trip() {
        for m in ModelKind::ALL {
            assert_eq!(m.name().parse::<ModelKind>().unwrap(), m);
        }
        assert!("linear".parse::<ModelKind>().is_err());
    }

    #[test]
    fn apply_matches_the_equations() {
        let p = Params::from_rows([[1.1, 0.1, 0.2, 0.0, 0.05], [0.0, 0.9, 0.0, -0.3, -0.02]]);
        let out = p.apply(angles(0.2, -0.1), angles(0.4, 0.1));
        assert!((out.x - (1.1 * 0.2 + 0.1 * -0.1 + 0.2 * 0.4 + 0.05)).abs() < 1e-15);
        assert!((out.y - (0.9 * -0.1 - 0.3 * 0.1 - 0.02)).abs() < 1e-15);
        assert_eq!(Params::from_rows(p.to_rows()), p);
    }
}
