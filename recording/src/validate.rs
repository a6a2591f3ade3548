//! The checks that span records (order of `t`, known target ids, truth after
//! gaze) and the numeric checks, shared by the reader and the writer so that
//! whatever the writer accepts, the reader accepts too.
//!
//! State is O(#current targets + #users): the set of current target ids and
//! each user's latest gaze time.

use std::collections::{HashMap, HashSet};

use crate::error::Problem;
use crate::record::{Record, TruthVfoa};

/// Largest accepted deviation of `‖head_rot‖` from 1.
pub const QUATERNION_TOLERANCE: f64 = 0.01;

/// A failed check: the field to blame and the problem.
pub(crate) type Failure = (String, Problem);

/// Cross-record validation state.
#[derive(Debug, Default)]
pub(crate) struct Validator {
    last: Option<(f64, u64)>,
    targets: HashSet<String>,
    last_gaze_t: HashMap<String, f64>,
}

fn finite<const N: usize>(field: &str, values: &[f64; N]) -> Result<(), Failure> {
    for (i, v) in values.iter().enumerate() {
        if !v.is_finite() {
            let name = if N == 1 {
                field.to_string()
            } else {
                format!("{field}[{i}]")
            };
            return Err((name, Problem::NonFinite(*v)));
        }
    }
    Ok(())
}

fn id(field: &str, value: &str) -> Result<(), Failure> {
    if value.is_empty() {
        Err((field.to_string(), Problem::EmptyId))
    } else {
        Ok(())
    }
}

impl Validator {
    /// Checks `record` (on line `line`) without changing any state.
    fn check(&self, record: &Record) -> Result<(), Failure> {
        let t = record.t();
        finite("t", &[t])?;
        if let Some((previous, previous_line)) = self.last {
            if t < previous {
                let problem = Problem::Decreasing {
                    t,
                    previous,
                    previous_line,
                };
                return Err(("t".into(), problem));
            }
        }
        match record {
            Record::Target { id: tid, pos, .. } => {
                id("id", tid)?;
                if tid == "aversion" {
                    return Err(("id".into(), Problem::ReservedId(tid.clone())));
                }
                finite("pos", pos)?;
            }
            Record::TargetGone { id: tid, .. } => {
                id("id", tid)?;
                if !self.targets.contains(tid) {
                    return Err(("id".into(), Problem::UnknownTarget(tid.clone())));
                }
            }
            Record::Gaze {
                user,
                eye,
                head_rot,
                gaze,
                head,
                ..
            } => {
                id("user", user)?;
                finite("eye", eye)?;
                finite("head_rot", head_rot)?;
                let norm = head_rot.iter().map(|q| q * q).sum::<f64>().sqrt();
                if (norm - 1.0).abs() > QUATERNION_TOLERANCE {
                    return Err(("head_rot".into(), Problem::QuaternionNorm(norm)));
                }
                finite("gaze", gaze)?;
                finite("head", head)?;
            }
            Record::Speech { id: sid, .. } => id("id", sid)?,
            Record::Action {
                user, object, pos, ..
            } => {
                id("user", user)?;
                id("object", object)?;
                match pos {
                    Some(pos) => finite("pos", pos)?,
                    None if !self.targets.contains(object) => {
                        return Err(("object".into(), Problem::UnknownTarget(object.clone())));
                    }
                    None => {}
                }
            }
            Record::Truth { t, user, vfoa, gaze } => {
                id("user", user)?;
                if let TruthVfoa::Target(target) = vfoa {
                    if target == user {
                        return Err(("vfoa".into(), Problem::SelfTarget(target.clone())));
                    }
                    if target == "aversion" {
                        return Err(("vfoa".into(), Problem::ReservedId(target.clone())));
                    }
                    if !self.targets.contains(target) {
                        let problem = Problem::UnknownVfoaTarget(target.clone());
                        return Err(("vfoa".into(), problem));
                    }
                }
                if let Some(gaze) = gaze {
                    finite("gaze", gaze)?;
                }
                if self.last_gaze_t.get(user) != Some(t) {
                    let problem = Problem::TruthWithoutGaze {
                        user: user.clone(),
                        t: *t,
                    };
                    return Err(("t".into(), problem));
                }
            }
        }
        Ok(())
    }

    /// Checks `record`, found on (or destined for) `line`, and on success
    /// updates the state with it. On failure the state is unchanged.
    pub(crate) fn accept(&mut self, record: &Record, line: u64) -> Result<(), Failure> {
        self.check(record)?;
        self.last = Some((record.t(), line));
        match record {
            Record::Target { id, .. } if !self.targets.contains(id) => {
                self.targets.insert(id.clone());
            }
            Record::TargetGone { id, .. } => {
                self.targets.remove(id);
            }
            Record::Gaze { t, user, .. } => match self.last_gaze_t.get_mut(user) {
                Some(last) => *last = *t,
                None => {
                    self.last_gaze_t.insert(user.clone(), *t);
                }
            },
            _ => {}
        }
        Ok(())
    }
}
