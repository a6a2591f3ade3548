//! Runs a fixed number of robust fits, for instruction counting under
//! `valgrind --tool=callgrind` (repeatable on a loaded machine, unlike wall
//! time): `one_fit [MODEL] [N] [FITS]`.

use gazecal_engine::synth::{regression_set, typical_params, RegressionSpec};
use gazecal_engine::{fit_robust, seeded_rng, FitScratch, ModelKind, RobustConfig};

fn main() {
    let mut args = std::env::args().skip(1);
    let model: ModelKind = args
        .next()
        .and_then(|m| m.parse().ok())
        .unwrap_or(ModelKind::LinHeadGazeReg);
    let n: usize = args.next().and_then(|v| v.parse().ok()).unwrap_or(1000);
    let fits: usize = args.next().and_then(|v| v.parse().ok()).unwrap_or(10);
    let (set, _) = regression_set(&RegressionSpec::new(n, typical_params()), &mut seeded_rng(3));
    let mut rng = seeded_rng(1);
    let mut scratch = FitScratch::new();
    let mut kept = 0;
    for _ in 0..fits {
        if let Ok(fit) = fit_robust(&set, model, &RobustConfig::default(), &mut rng, &mut scratch) {
            kept += fit.n_inliers[0];
        }
    }
    println!("{model} N={n}: {fits} fits, {kept} inliers in all");
}
