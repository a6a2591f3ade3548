//! The IPC thread's own small copy of the scene — target positions only —
//! so that it can give each corrected frame its VFOA without waiting for
//! the calibration thread. Fixed capacity, no allocation after start.
//!
//! Targets are found by a 64-bit fingerprint of their id first and the
//! full 32-byte id second: every target update and every frame's "which
//! target is the viewer" scan compares one word per target instead of 32
//! bytes (at 64 users, 64 updates and 64 frames per 30 Hz tick each scan up
//! to 64 targets; a scene holds up to the configured `max_targets`, 128 by
//! default, sized at start).
//!
//! Also compiled into the fuzz crate by path (`fuzz/src/lib.rs`): it uses
//! nothing else of this crate.

use gazecal_engine::geometry::head_rotation;
use gazecal_engine::vfoa::{TargetPositions, VfoaThreshold};
use gazecal_engine::Angles;
use gazecal_ipc_types::{GazeFrame, Id, TargetOp, TargetUpdate};
use nalgebra::Point3;

/// Targets tracked by [`HotScene::default`] (the service sizes its scene
/// from its configuration's `max_targets`).
pub const DEFAULT_MAX_TARGETS: usize = 128;

/// Target positions by id (see the module doc).
#[derive(Debug, Clone)]
pub struct HotScene {
    capacity: usize,
    fingerprints: Vec<u64>,
    ids: Vec<Id>,
    positions: TargetPositions,
}

impl Default for HotScene {
    fn default() -> Self {
        HotScene::with_capacity(DEFAULT_MAX_TARGETS)
    }
}

/// All 32 bytes of an id folded into one word. Equal ids have equal
/// fingerprints; unequal ones rarely do, and a match is confirmed on the
/// full id, so a collision costs a comparison, never a wrong target.
fn fingerprint(id: &Id) -> u64 {
    let b = id.as_bytes();
    let word = |k: usize| {
        let mut w = [0u8; 8];
        w.copy_from_slice(&b[8 * k..8 * k + 8]);
        u64::from_le_bytes(w)
    };
    word(0) ^ word(1).rotate_left(17) ^ word(2).rotate_left(34) ^ word(3).rotate_left(51)
}

impl HotScene {
    /// Room for `capacity` targets (at least one), allocated here: applying
    /// updates never allocates.
    pub fn with_capacity(capacity: usize) -> Self {
        let capacity = capacity.max(1);
        HotScene {
            capacity,
            fingerprints: Vec::with_capacity(capacity),
            ids: Vec::with_capacity(capacity),
            positions: TargetPositions::with_capacity(capacity),
        }
    }

    /// Applies a validated update; when the scene is full, a new target is
    /// left out (returns false) until another is removed.
    pub fn apply(&mut self, update: &TargetUpdate) -> bool {
        let key = fingerprint(&update.id);
        let index = self.index_of(key, &update.id);
        match (update.op(), index) {
            (Ok(TargetOp::Remove), Some(i)) => {
                self.fingerprints.swap_remove(i);
                self.ids.swap_remove(i);
                self.positions.swap_remove(i);
            }
            (Ok(TargetOp::Update), Some(i)) => {
                self.positions.set(i, &Point3::from(update.pos));
            }
            (Ok(TargetOp::Update), None) if self.ids.len() < self.capacity => {
                self.fingerprints.push(key);
                self.ids.push(update.id);
                self.positions.push(&Point3::from(update.pos));
            }
            (Ok(TargetOp::Update), None) => return false,
            _ => {}
        }
        true
    }

    /// The VFOA of `gaze` for the user of `frame` (who is never their own
    /// target): the nearest target's id, `None` for aversion — exactly the
    /// engine's `estimate_vfoa` over every target's direction, computed
    /// without converting every target to angles (see
    /// `TargetPositions::nearest`).
    pub fn vfoa(&mut self, frame: &GazeFrame, gaze: Angles, threshold: &VfoaThreshold) -> Option<Id> {
        let rotation = head_rotation(frame.head_rot).ok()?;
        let eye = Point3::from(frame.eye);
        let own = self.index_of(fingerprint(&frame.user), &frame.user);
        let nearest = self.positions.nearest(gaze, &eye, &rotation, own, threshold)?;
        self.ids.get(nearest).copied()
    }

    /// Where the target `id` (with fingerprint `key`) is kept.
    fn index_of(&self, key: u64, id: &Id) -> Option<usize> {
        self.fingerprints
            .iter()
            .zip(&self.ids)
            .position(|(&k, other)| k == key && other == id)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use gazecal_engine::geometry::angles;
    use gazecal_engine::vfoa::nearest_target_by_definition;
    use gazecal_ipc_types::Payload;
    use proptest::prelude::*;

    /// Ids that share long prefixes (what fingerprints must still tell
    /// apart) and differ only in their last bytes.
    fn id(n: u8) -> Id {
        let mut s = String::from("meeting-room-4-participant-");
        s.push(char::from(b'a' + n % 26));
        s.push(char::from(b'a' + n / 26));
        Id::new(&s).unwrap_or(Id::EMPTY)
    }

    fn update(n: u8, pos: [f64; 3], remove: bool) -> TargetUpdate {
        let mut u = TargetUpdate::ZEROED;
        u.id = id(n);
        u.pos = pos;
        u.op = if remove {
            TargetOp::Remove
        } else {
            TargetOp::Update
        }
        .code();
        u
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(300))]

        /// After any sequence of updates and removals (over 80 ids, in scenes
        /// of room for 1 to 99), the scene holds exactly what a plain list keyed by the full
        /// id holds, and every viewer's VFOA is the definition's over it.
        #[test]
        fn the_scene_is_a_list_keyed_by_id(
            ops in proptest::collection::vec(
                (0..80u8, -3.0..3.0f64, 0.5..2.0f64, -3.0..3.0f64, proptest::bool::weighted(0.2)),
                1..300,
            ),
            viewer in 0..80u8,
            aim in 0..80u8,
            capacity in 1..100usize,
        ) {
            let mut scene = HotScene::with_capacity(capacity);
            let mut reference: Vec<(Id, Point3<f64>)> = Vec::new();
            for &(n, x, y, z, remove) in &ops {
                let u = update(n, [x, y, z], remove);
                let applied = scene.apply(&u);
                let at = reference.iter().position(|(i, _)| *i == u.id);
                match (remove, at) {
                    (true, Some(i)) => drop(reference.swap_remove(i)),
                    (false, Some(i)) => reference[i].1 = Point3::from(u.pos),
                    (false, None) if reference.len() < capacity => reference.push((u.id, Point3::from(u.pos))),
                    (false, None) => prop_assert!(!applied, "a full scene refuses a new target"),
                    (true, None) => {}
                }
            }
            prop_assert_eq!(&scene.ids, &reference.iter().map(|(i, _)| *i).collect::<Vec<_>>());
            let stored: Vec<_> = (0..scene.positions.len()).filter_map(|k| scene.positions.get(k)).collect();
            prop_assert_eq!(stored, reference.iter().map(|(_, p)| *p).collect::<Vec<_>>());
            prop_assert!(scene.fingerprints.iter().zip(&scene.ids).all(|(&k, i)| k == fingerprint(i)));

            let mut frame = GazeFrame::ZEROED;
            frame.user = id(viewer);
            frame.eye = [0.0, 1.2, -2.0];
            frame.head_rot = [1.0, 0.0, 0.0, 0.0];
            let positions: Vec<_> = reference.iter().map(|(_, p)| *p).collect();
            let rotation = head_rotation(frame.head_rot).map_err(|e| TestCaseError::fail(format!("{e:?}")))?;
            let eye = Point3::from(frame.eye);
            let gaze = reference
                .iter()
                .find(|(i, _)| *i == id(aim))
                .and_then(|(_, p)| gazecal_engine::geometry::target_direction(&eye, &rotation, p))
                .unwrap_or(angles(0.1, 0.0));
            let threshold = 10f64.to_radians();
            let own = |k: usize| reference[k].0 == frame.user;
            let expected = nearest_target_by_definition(gaze, &eye, &rotation, &positions, own, threshold, &mut Vec::new())
                .map(|k| reference[k].0);
            prop_assert_eq!(scene.vfoa(&frame, gaze, &VfoaThreshold::new(threshold)), expected);
        }
    }
}
