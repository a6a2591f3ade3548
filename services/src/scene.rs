//! The IPC thread's own small copy of the scene — target positions only —
//! so that it can give each corrected frame its VFOA without waiting for
//! the calibration thread. Fixed capacity, no allocation after start.

use gazecal_engine::geometry::head_rotation;
use gazecal_engine::vfoa::nearest_target;
use gazecal_engine::Angles;
use gazecal_ipc_types::{GazeFrame, Id, TargetOp, TargetUpdate};
use nalgebra::Point3;

/// Most targets tracked at once.
pub const MAX_TARGETS: usize = 64;

/// Target positions by id (see the module doc).
#[derive(Debug, Clone)]
pub struct HotScene {
    ids: Vec<Id>,
    positions: Vec<Point3<f64>>,
}

impl Default for HotScene {
    fn default() -> Self {
        HotScene {
            ids: Vec::with_capacity(MAX_TARGETS),
            positions: Vec::with_capacity(MAX_TARGETS),
        }
    }
}

impl HotScene {
    /// Applies a validated update; beyond [`MAX_TARGETS`] new targets are
    /// ignored (returns false).
    pub fn apply(&mut self, update: &TargetUpdate) -> bool {
        let index = self.ids.iter().position(|id| *id == update.id);
        match (update.op(), index) {
            (Ok(TargetOp::Remove), Some(i)) => {
                self.ids.swap_remove(i);
                self.positions.swap_remove(i);
            }
            (Ok(TargetOp::Update), Some(i)) => self.positions[i] = Point3::from(update.pos),
            (Ok(TargetOp::Update), None) if self.ids.len() < MAX_TARGETS => {
                self.ids.push(update.id);
                self.positions.push(Point3::from(update.pos));
            }
            (Ok(TargetOp::Update), None) => return false,
            _ => {}
        }
        true
    }

    /// The VFOA of `gaze` for the user of `frame` (who is never their own
    /// target): the nearest target's id, `None` for aversion — exactly the
    /// engine's `estimate_vfoa` over every target's direction, computed
    /// without converting every target to angles (see `nearest_target`).
    pub fn vfoa(&self, frame: &GazeFrame, gaze: Angles, threshold: f64) -> Option<Id> {
        let rotation = head_rotation(frame.head_rot).ok()?;
        let eye = Point3::from(frame.eye);
        let own = |k: usize| self.ids[k] == frame.user;
        nearest_target(gaze, &eye, &rotation, &self.positions, own, threshold).map(|k| self.ids[k])
    }
}
