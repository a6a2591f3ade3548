//! Random helpers: deterministic per-subsystem generators, log-normal
//! durations, Student-t noise and Ornstein–Uhlenbeck processes.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal, StudentT};

/// The simulator's generator (portable, reproducible from a seed).
pub type SimRng = ChaCha8Rng;

/// A generator for one subsystem: the session seed with its own ChaCha
/// stream, so that subsystems do not perturb each other's draws.
pub fn stream(seed: u64, stream: u64) -> SimRng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(stream);
    rng
}

/// Standard normal draw.
pub fn gauss(rng: &mut SimRng) -> f64 {
    StandardNormal.sample(rng)
}

/// Normal draw with mean and standard deviation.
pub fn normal(rng: &mut SimRng, mean: f64, sd: f64) -> f64 {
    mean + sd * gauss(rng)
}

/// Log-normal draw given its median and the sd `sigma` of its logarithm.
pub fn lognormal(rng: &mut SimRng, median: f64, sigma: f64) -> f64 {
    median * (sigma * gauss(rng)).exp()
}

/// Mean of a log-normal with this median and log-sd.
pub fn lognormal_mean(median: f64, sigma: f64) -> f64 {
    median * (0.5 * sigma * sigma).exp()
}

/// Uniform draw in `[lo, hi)` (`lo` when the range is empty).
pub fn uniform(rng: &mut SimRng, lo: f64, hi: f64) -> f64 {
    if hi <= lo {
        lo
    } else {
        rng.random_range(lo..hi)
    }
}

/// True with probability `p` (clamped to `[0, 1]`).
pub fn chance(rng: &mut SimRng, p: f64) -> bool {
    rng.random::<f64>() < p.clamp(0.0, 1.0)
}

/// Exponential draw with the given mean.
pub fn exponential(rng: &mut SimRng, mean: f64) -> f64 {
    let u: f64 = rng.random();
    -mean * (1.0 - u).ln()
}

/// Student-t draw with `nu` degrees of freedom (standard normal if `nu`
/// is not a valid parameter).
pub fn student_t(rng: &mut SimRng, nu: f64) -> f64 {
    match StudentT::new(nu) {
        Ok(d) => d.sample(rng),
        Err(_) => gauss(rng),
    }
}

/// Picks an index with probability proportional to `weights` (the last
/// index if all weights are zero).
pub fn pick(rng: &mut SimRng, weights: &[f64]) -> usize {
    let total: f64 = weights.iter().map(|w| w.max(0.0)).sum();
    if weights.is_empty() {
        return 0;
    }
    if total <= 0.0 {
        return weights.len() - 1;
    }
    let mut u = rng.random::<f64>() * total;
    for (i, w) in weights.iter().enumerate() {
        let w = w.max(0.0);
        if u < w {
            return i;
        }
        u -= w;
    }
    weights.len() - 1
}

/// A stationary Ornstein–Uhlenbeck process: mean 0, stationary sd `sd`,
/// correlation time `tau` seconds, stepped exactly.
#[derive(Debug, Clone)]
pub struct Ou {
    /// Current value.
    pub x: f64,
    tau: f64,
    sd: f64,
}

impl Ou {
    /// A process started from its stationary distribution.
    pub fn new(rng: &mut SimRng, sd: f64, tau: f64) -> Self {
        Ou {
            x: sd * gauss(rng),
            tau: tau.max(1e-6),
            sd,
        }
    }

    /// Advances by `dt` seconds and returns the new value.
    pub fn step(&mut self, rng: &mut SimRng, dt: f64) -> f64 {
        let a = (-dt / self.tau).exp();
        self.x = a * self.x + self.sd * (1.0 - a * a).sqrt() * gauss(rng);
        self.x
    }
}
