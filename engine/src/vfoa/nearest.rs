//! The VFOA among targets given by world position, as the service's hot
//! path needs it for every frame: exactly [`super::estimate_vfoa`] over every
//! target's [`target_direction`], without per-target trigonometry and, in
//! the usual case (one target clearly nearest, clearly within or beyond the
//! threshold), without any trigonometry beyond the gaze's own direction.
//!
//! Why not just the definition: converting each of 64 targets to angles and
//! back costs three `atan2`, four `sin_cos` and a `hypot` per target (the
//! `vfoa` bench's `definition`, ≈ 3.4 µs a frame). Here the gaze is turned
//! into the world frame once and every target is screened by the signed
//! squared cosine `c·|c|` between the gaze and the vector from the eye to
//! the target; positions are stored by coordinate so that the screen runs
//! over three arrays the compiler can vectorise.

use crate::geometry::{direction, target_direction, vector_angle, Angles};
use nalgebra::{Point3, UnitQuaternion};

/// The VFOA threshold τ, with what the screen compares against it: the
/// signed squared cosine of τ, computed once instead of for every frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VfoaThreshold {
    angle: f64,
    screen: f64,
}

impl VfoaThreshold {
    /// τ = `angle` radians (a target counts when its angular distance to the
    /// gaze is below it).
    pub fn new(angle: f64) -> Self {
        let c = angle.cos();
        VfoaThreshold {
            angle,
            screen: c * c.abs(),
        }
    }

    /// τ in radians.
    pub fn angle(&self) -> f64 {
        self.angle
    }
}

/// Target positions in the world frame, stored by coordinate, with room for
/// the screen's values: once sized with [`TargetPositions::with_capacity`],
/// neither updates within that capacity nor [`TargetPositions::nearest`]
/// allocate.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TargetPositions {
    xs: Vec<f64>,
    ys: Vec<f64>,
    zs: Vec<f64>,
    /// One screened value per target (scratch of `nearest`).
    screen: Vec<f64>,
}

/// Margin, in signed squared cosine (`c·|c|`), beyond which a screened
/// value decides alone (see [`TargetPositions::nearest`]): since
/// `d(c·|c|)/dc = 2|c| ≤ 2`, values this far apart mean cosines at least
/// half as far apart; rounding moves the screened values and the exact
/// distances by ~10⁻¹⁵, a million times less.
const SCREEN_MARGIN: f64 = 1e-9;

/// Smallest squared distance from the eye at which a target's screened
/// value is trusted to decide alone: nearer than `1e-100` m, squares of the
/// coordinates may be subnormal and lose the precision the margin assumes.
const SMALLEST_TRUSTED_NORM2: f64 = 1e-200;

impl TargetPositions {
    /// Room for `capacity` targets, allocated here.
    pub fn with_capacity(capacity: usize) -> Self {
        TargetPositions {
            xs: Vec::with_capacity(capacity),
            ys: Vec::with_capacity(capacity),
            zs: Vec::with_capacity(capacity),
            screen: Vec::with_capacity(capacity),
        }
    }

    /// How many targets are stored.
    pub fn len(&self) -> usize {
        self.xs.len()
    }

    /// True when no target is stored.
    pub fn is_empty(&self) -> bool {
        self.xs.is_empty()
    }

    /// Target `k`'s position.
    pub fn get(&self, k: usize) -> Option<Point3<f64>> {
        Some(Point3::new(*self.xs.get(k)?, self.ys[k], self.zs[k]))
    }

    /// Adds a target at index [`TargetPositions::len`] (allocates only beyond the capacity).
    pub fn push(&mut self, p: &Point3<f64>) {
        self.xs.push(p.x);
        self.ys.push(p.y);
        self.zs.push(p.z);
        self.screen.push(0.0);
    }

    /// Moves target `k` to `p`; false (nothing changed) if there is no target `k`.
    pub fn set(&mut self, k: usize, p: &Point3<f64>) -> bool {
        if k >= self.len() {
            return false;
        }
        (self.xs[k], self.ys[k], self.zs[k]) = (p.x, p.y, p.z);
        true
    }

    /// Removes target `k`, moving the last target to index `k`; its position,
    /// or `None` if there is no target `k`.
    pub fn swap_remove(&mut self, k: usize) -> Option<Point3<f64>> {
        if k >= self.len() {
            return None;
        }
        self.screen.swap_remove(k);
        Some(Point3::new(
            self.xs.swap_remove(k),
            self.ys.swap_remove(k),
            self.zs.swap_remove(k),
        ))
    }

    /// The VFOA of `gaze` for a user whose eye is at `eye` with head rotation
    /// `head_rot`: the index of the target [`super::estimate_vfoa`] would
    /// return on every target's [`target_direction`] (target `skip`, e.g.
    /// the user themselves, and targets without a direction left out),
    /// `None` for aversion — [`super::nearest_target_by_definition`], ties
    /// included.
    ///
    /// Every target gets its signed squared cosine `c·|c|` with the gaze
    /// (`(g·v)·|g·v| / |v|²`: a dot product, a squared norm and a division;
    /// it orders targets as the angle does, reversed). Then:
    /// - if every screened value is more than [`SCREEN_MARGIN`] below τ's,
    ///   every target is farther than τ: aversion;
    /// - if only one target is within the margin of the best and its value
    ///   is more than the margin above τ's, it is the nearest and nearer
    ///   than τ: that target;
    /// - otherwise (near-ties, a target near τ, or a value that could not
    ///   be screened) the exact distances of the targets within the margin
    ///   of the best decide, in order.
    ///
    /// Since `c·|c|` is monotone in the cosine with slope `2|c| ≤ 2`, a
    /// value more than the margin away means an angle that differs by more
    /// than the ~10⁻¹⁵ rounding moves either the screened value or the
    /// exact distance; so each shortcut gives the exact answer.
    ///
    /// The hot path's costliest call (a frame at 64 users screens 64
    /// targets): where the CPU has AVX2 it runs a copy compiled for it,
    /// faster, with the same answer and screened values bit for bit
    /// (tested).
    pub fn nearest(
        &mut self,
        gaze: Angles,
        eye: &Point3<f64>,
        head_rot: &UnitQuaternion<f64>,
        skip: Option<usize>,
        threshold: &VfoaThreshold,
    ) -> Option<usize> {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2, checked just above.
            return unsafe { self.nearest_avx2(gaze, eye, head_rot, skip, threshold) };
        }
        self.nearest_portable(gaze, eye, head_rot, skip, threshold)
    }

    /// [`TargetPositions::nearest_portable`] compiled for AVX2 (the screen
    /// takes four targets per instruction, `vdivpd` on `ymm` registers,
    /// instead of SSE2's two). The same IEEE operations in the same order
    /// (Rust neither fuses a multiply and an add nor reorders a sum on its
    /// own, and the trigonometry calls the same libm), so the same bits.
    ///
    /// # Safety
    /// Only on a CPU that supports AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn nearest_avx2(
        &mut self,
        gaze: Angles,
        eye: &Point3<f64>,
        head_rot: &UnitQuaternion<f64>,
        skip: Option<usize>,
        threshold: &VfoaThreshold,
    ) -> Option<usize> {
        self.nearest_portable(gaze, eye, head_rot, skip, threshold)
    }

    /// [`TargetPositions::nearest`] for any CPU (inlined into the AVX2
    /// version).
    #[inline(always)]
    fn nearest_portable(
        &mut self,
        gaze: Angles,
        eye: &Point3<f64>,
        head_rot: &UnitQuaternion<f64>,
        skip: Option<usize>,
        threshold: &VfoaThreshold,
    ) -> Option<usize> {
        // The gaze turned into the world frame once, instead of every target
        // into the HCS: a rotation keeps dot products and norms.
        let g = head_rot * direction(gaze);
        let n = self.len();
        let (xs, ys, zs) = (&self.xs[..n], &self.ys[..n], &self.zs[..n]);
        let screen = &mut self.screen[..n];
        for (((c, &x), &y), &z) in screen.iter_mut().zip(xs).zip(ys).zip(zs) {
            let (vx, vy, vz) = (x - eye.x, y - eye.y, z - eye.z);
            let dot = g.x * vx + g.y * vy + g.z * vz;
            let s = dot * dot.abs() / (vx * vx + vy * vy + vz * vz);
            // NaN where the target cannot be screened (a zero or non-finite
            // vector): such a target is always checked exactly.
            *c = if s.is_finite() { s } else { f64::NAN };
        }
        let skip = skip.unwrap_or(usize::MAX);
        if let Some(c) = screen.get_mut(skip) {
            *c = f64::NEG_INFINITY;
        }
        let (best, unscreened) = best_and_unscreened(screen);
        if !unscreened && best < threshold.screen - SCREEN_MARGIN {
            return None;
        }
        let floor = best - SCREEN_MARGIN;
        // Within the margin of the best, or not screened (NaN).
        let candidate = |k: usize, c: f64| k != skip && (c >= floor || c.is_nan());
        // One candidate alone decides if it is clearly within τ: every value
        // screened, the best above τ's (so finite: the viewer's −∞ is below
        // the floor), and one value at or above the floor (counted without a
        // branch per target).
        if !unscreened && best > threshold.screen + SCREEN_MARGIN {
            let near = screen.iter().map(|&c| usize::from(c >= floor)).sum::<usize>();
            if near == 1 {
                if let Some(k) = screen.iter().position(|&c| c >= floor) {
                    let norm2 = (Point3::new(xs[k], ys[k], zs[k]) - eye).norm_squared();
                    if norm2 >= SMALLEST_TRUSTED_NORM2 && norm2.is_finite() {
                        return Some(k);
                    }
                }
            }
        }
        // `angular_distance(gaze, target)`, with the gaze's direction
        // computed once (the same operations, so the same bits).
        let gaze_direction = direction(gaze);
        let mut nearest = None;
        let mut nearest_distance = threshold.angle;
        for (k, &c) in screen.iter().enumerate() {
            if !candidate(k, c) {
                continue;
            }
            let pos = Point3::new(xs[k], ys[k], zs[k]);
            let Some(target) = target_direction(eye, head_rot, &pos) else {
                continue;
            };
            let d = vector_angle(&gaze_direction, &direction(target));
            if d < nearest_distance {
                nearest_distance = d;
                nearest = Some(k);
            }
        }
        nearest
    }
}

/// The largest value of `screen` (NaNs ignored; −∞ if none) and whether
/// any is NaN. Four running maxima, so that the comparisons do not wait on
/// each other.
#[inline(always)]
fn best_and_unscreened(screen: &[f64]) -> (f64, bool) {
    let mut best = [f64::NEG_INFINITY; 4];
    let mut unscreened = false;
    let mut chunks = screen.chunks_exact(4);
    for chunk in &mut chunks {
        for (b, &c) in best.iter_mut().zip(chunk) {
            *b = b.max(c);
            unscreened |= c.is_nan();
        }
    }
    for &c in chunks.remainder() {
        best[0] = best[0].max(c);
        unscreened |= c.is_nan();
    }
    (best[0].max(best[1]).max(best[2].max(best[3])), unscreened)
}

#[cfg(test)]
mod tests {
    use super::super::{nearest_target_by_definition, DEFAULT_VFOA_THRESHOLD};
    use super::*;
    use crate::geometry::angles;
    use proptest::prelude::*;

    fn point() -> impl Strategy<Value = Point3<f64>> {
        (-4.0..4.0f64, -1.0..2.5f64, -4.0..4.0f64).prop_map(|(x, y, z)| Point3::new(x, y, z))
    }

    fn stored(positions: &[Point3<f64>]) -> TargetPositions {
        let mut set = TargetPositions::with_capacity(positions.len());
        for p in positions {
            set.push(p);
        }
        set
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(3000))]

        /// Random scenes of up to 80 targets, some duplicated (exact ties and
        /// near-ties),
        /// one at the eye (no direction), gaze aimed at or near a target,
        /// or exactly at τ from one (the threshold's boundary).
        #[test]
        fn the_screened_vfoa_is_exactly_the_definition(
            eye in point(),
            axis in (-1.0..1.0f64, -1.0..1.0f64, -1.0..1.0f64),
            angle in -1.5..1.5f64,
            mut positions in proptest::collection::vec(point(), 0..80),
            duplicates in proptest::collection::vec((0..64usize, 0..64usize, 0..3u32), 0..4),
            aim in 0..64usize,
            offset in (-0.3..0.3f64, -0.3..0.3f64),
            at_threshold in proptest::bool::weighted(0.2),
            threshold in 0.01..1.2f64,
            skip in 0..64usize,
            eye_target in proptest::bool::ANY,
        ) {
            let rot = UnitQuaternion::from_scaled_axis(
                nalgebra::Vector3::new(axis.0, axis.1, axis.2).normalize() * angle,
            );
            if positions.is_empty() {
                positions.push(Point3::new(0.0, 0.0, 2.0));
            }
            let n = positions.len();
            // Exact duplicates, or moved by an ulp or two (near-ties that
            // rounding may order differently in the screen and exactly).
            for (a, b, ulps) in duplicates {
                let mut p = positions[a % n];
                for _ in 0..ulps {
                    p = Point3::new(p.x.next_up(), p.y.next_down(), p.z.next_up());
                }
                positions[b % n] = p;
            }
            if eye_target {
                positions[skip % n] = eye;
            }
            let aimed = target_direction(&eye, &rot, &positions[aim % n]).unwrap_or(angles(0.0, 0.0));
            // Gaze at one target's direction, moved by `offset` — or moved
            // by τ in pitch (towards the horizon), which puts it at distance
            // τ to rounding: the threshold's boundary.
            let gaze = if at_threshold {
                aimed - angles(0.0, threshold.copysign(aimed.y))
            } else {
                aimed + angles(offset.0, offset.1)
            };
            let skipped = (skip + 1) % n;
            let fast = stored(&positions).nearest(gaze, &eye, &rot, Some(skipped), &VfoaThreshold::new(threshold));
            let slow = nearest_target_by_definition(gaze, &eye, &rot, &positions, |k| k == skipped, threshold, &mut Vec::new());
            prop_assert_eq!(fast, slow);
        }

        /// `nearest` as dispatched (AVX2 where the CPU has it) gives the
        /// portable code's answer and screened values, bit for bit: on
        /// scenes with exact and one-ulp ties, targets at the eye (NaN) and
        /// so far away that their squares overflow (NaN). A real check only
        /// on an x86-64 CPU with AVX2 (the development VM has it); elsewhere
        /// both sides run the same code.
        #[test]
        fn the_dispatched_vfoa_is_the_portable_one_bit_for_bit(
            axis in (-1.0..1.0f64, -1.0..1.0f64, -1.0..1.0f64),
            angle in -1.5..1.5f64,
            positions in proptest::collection::vec(
                prop_oneof![
                    8 => point(),
                    2 => Just(Point3::new(1.0, 0.5, 2.0)),
                    2 => Just(Point3::new(1.0f64.next_up(), 0.5, 2.0)),
                    1 => Just(Point3::new(0.5, 0.5, 0.5)),
                    1 => point().prop_map(|p| p * 1e150),
                    1 => point().prop_map(|p| p * 1e160),
                ],
                1..70,
            ),
            aim in 0..70usize,
            offset in (-0.05..0.05f64, -0.05..0.05f64),
            threshold in 0.01..1.2f64,
            skip in 0..80usize,
        ) {
            let rot = UnitQuaternion::from_scaled_axis(
                nalgebra::Vector3::new(axis.0, axis.1, axis.2).normalize() * angle,
            );
            let eye = Point3::new(0.5, 0.5, 0.5);
            let aimed = target_direction(&eye, &rot, &positions[aim % positions.len()])
                .unwrap_or(angles(0.0, 0.0));
            let gaze = aimed + angles(offset.0, offset.1);
            let tau = VfoaThreshold::new(threshold);
            let (mut dispatched, mut portable) = (stored(&positions), stored(&positions));
            let a = dispatched.nearest(gaze, &eye, &rot, Some(skip), &tau);
            let b = portable.nearest_portable(gaze, &eye, &rot, Some(skip), &tau);
            prop_assert_eq!(a, b);
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            prop_assert_eq!(bits(&dispatched.screen), bits(&portable.screen));
        }

        /// Updates and removals keep each index's position.
        #[test]
        fn updates_keep_positions_by_index(
            start in proptest::collection::vec(point(), 1..20),
            ops in proptest::collection::vec((0..25usize, point(), proptest::bool::ANY), 0..40),
        ) {
            let mut set = stored(&start);
            let mut reference = start.clone();
            for (k, p, remove) in ops {
                if remove {
                    let expected = (k < reference.len()).then(|| reference.swap_remove(k));
                    prop_assert_eq!(set.swap_remove(k), expected);
                } else {
                    prop_assert_eq!(set.set(k, &p), k < reference.len());
                    if let Some(r) = reference.get_mut(k) {
                        *r = p;
                    }
                }
            }
            prop_assert_eq!(set.len(), reference.len());
            for (k, p) in reference.iter().enumerate() {
                prop_assert_eq!(set.get(k), Some(*p));
            }
            prop_assert_eq!(set.get(reference.len()), None);
        }
    }

    #[test]
    fn the_screened_vfoa_breaks_exact_ties_by_order_and_keeps_the_threshold() {
        let eye = Point3::origin();
        let rot = UnitQuaternion::identity();
        let ahead = Point3::new(0.0, 0.0, 2.0);
        let left = Point3::new(2.0, 0.0, 2.0);
        let mut set = stored(&[left, ahead, ahead, left]);
        let tau = VfoaThreshold::new(DEFAULT_VFOA_THRESHOLD);
        let at_ahead = angles(0.0, 0.0);
        assert_eq!(set.nearest(at_ahead, &eye, &rot, None, &tau), Some(1));
        assert_eq!(set.nearest(at_ahead, &eye, &rot, Some(1), &tau), Some(2));
        // 45° to the left is `left`; 20° is farther than 10° from both.
        let between = angles(20f64.to_radians(), 0.0);
        assert_eq!(set.nearest(between, &eye, &rot, None, &tau), None);
        assert_eq!(
            set.nearest(between, &eye, &rot, None, &VfoaThreshold::new(0.5)),
            Some(1)
        );
        // 9.99° and 10.01° from `ahead` (whose near-tie `ahead` is skipped).
        let near = |deg: f64| angles(deg.to_radians(), 0.0);
        assert_eq!(set.nearest(near(9.99), &eye, &rot, Some(2), &tau), Some(1));
        assert_eq!(set.nearest(near(10.01), &eye, &rot, Some(2), &tau), None);
        // A target at the eye has no direction; a NaN threshold admits nothing.
        assert_eq!(
            stored(&[eye]).nearest(at_ahead, &eye, &rot, None, &VfoaThreshold::new(3.0)),
            None
        );
        assert_eq!(
            set.nearest(at_ahead, &eye, &rot, None, &VfoaThreshold::new(f64::NAN)),
            None
        );
        assert_eq!(
            TargetPositions::default().nearest(at_ahead, &eye, &rot, None, &tau),
            None
        );
    }
}
