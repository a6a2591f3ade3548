//! One parsed idiap-txt line, and the parsing of its fields.

use crate::record::ActionKind;

use super::error::IdiapProblem;

/// The annotated VFOA of an idiap-txt line (`vfoa_GT`, column 16).
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub enum IdiapVfoa {
    /// A target name, as written on the line.
    Target(String),
    /// `aversion`: looking at no known target.
    Aversion,
    /// `na`, `no_data` (also an empty field or `nan`): not annotated.
    Unannotated,
    /// `blink` / `blinking`: the gaze of the frame is unusable.
    Blink,
}

/// One potential target of a line (columns 17 + 5k … 21 + 5k).
#[derive(Debug, Clone, PartialEq)]
pub struct IdiapTarget {
    /// The target's name as written.
    pub name: String,
    /// Position in the subject's HCS; NaN components when missing.
    pub pos: [f64; 3],
    /// Speaking flag: 1 speaks, 0 silent, −1 unknown (`nan` reads as −1).
    pub speaking: i8,
}

/// One data line of an idiap-txt file: one video frame of one subject.
/// Missing values (`nan`) are kept as NaN; the converter decides what a
/// frame with missing values becomes.
#[derive(Debug, Clone, PartialEq)]
pub struct IdiapFrame {
    /// The 1-based line number in the file, for messages.
    pub line: u64,
    /// Column 0: subject/session identifier.
    pub id: String,
    /// Column 1: video frame index, first frame 0.
    pub frame_index: u64,
    /// `frame_index / fps`, seconds.
    pub t: f64,
    /// Columns 2–4: eye position in the subject's HCS.
    pub eye: [f64; 3],
    /// Columns 5–7: estimated gaze direction in the HCS (uncalibrated, not
    /// necessarily unit length); NaN when tracking was lost.
    pub gaze_dir: [f64; 3],
    /// Columns 8–10: nose-tip position in the camera frame (may be NaN).
    pub head_pos: [f64; 3],
    /// Columns 11–13: head pose roll, pitch, yaw in the camera frame, radians.
    pub head_pose: [f64; 3],
    /// Column 14: 1 speaks, 0 silent, −1 unknown (`nan` reads as −1).
    pub speaking: i8,
    /// Column 15: a grasp or release and its location; `None` for anything
    /// else (`none:none`, empty, ...).
    pub action: Option<(ActionKind, String)>,
    /// Column 16: the annotated VFOA.
    pub vfoa_gt: IdiapVfoa,
    /// Columns 17 onwards: the potential targets.
    pub targets: Vec<IdiapTarget>,
}

impl IdiapFrame {
    /// Whether the frame has a usable gaze estimate: finite eye, gaze
    /// direction (non-zero) and head-pose pitch and yaw.
    pub fn has_gaze(&self) -> bool {
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        finite(&self.eye)
            && finite(&self.gaze_dir)
            && finite(&self.head_pose[1..])
            && self.gaze_dir.iter().any(|x| *x != 0.0)
    }
}

/// A field failure: the 0-based column and the problem.
pub(crate) type FieldFailure = (usize, IdiapProblem);

/// Parses a number; `nan` (any case) is NaN, infinities are refused.
pub(crate) fn number(fields: &[&str], column: usize) -> Result<f64, FieldFailure> {
    let text = fields[column];
    if text.is_empty() {
        return Err((column, IdiapProblem::EmptyField));
    }
    match text.parse::<f64>() {
        Ok(v) if v.is_infinite() => Err((column, IdiapProblem::Infinite(text.to_string()))),
        Ok(v) => Ok(v),
        Err(_) if text.eq_ignore_ascii_case("-nan") => Ok(f64::NAN),
        Err(_) => Err((column, IdiapProblem::BadNumber(text.to_string()))),
    }
}

fn vector(fields: &[&str], first: usize) -> Result<[f64; 3], FieldFailure> {
    Ok([
        number(fields, first)?,
        number(fields, first + 1)?,
        number(fields, first + 2)?,
    ])
}

fn speaking(fields: &[&str], column: usize) -> Result<i8, FieldFailure> {
    let value = number(fields, column)?;
    if value.is_nan() || value == -1.0 {
        Ok(-1)
    } else if value == 0.0 {
        Ok(0)
    } else if value == 1.0 {
        Ok(1)
    } else {
        Err((column, IdiapProblem::BadSpeaking(fields[column].to_string())))
    }
}

/// Parses column 1; `None` when it is not a number at all (a header line).
pub(crate) fn frame_index(text: &str) -> Option<Result<u64, IdiapProblem>> {
    let value = text.parse::<f64>().ok()?;
    let valid = value.is_finite() && value >= 0.0 && value.fract() == 0.0 && value < 2f64.powi(53);
    Some(if valid {
        Ok(value as u64)
    } else {
        Err(IdiapProblem::BadFrameIndex(text.to_string()))
    })
}

fn action(fields: &[&str], column: usize) -> Result<Option<(ActionKind, String)>, FieldFailure> {
    let text = fields[column];
    let (verb, location) = text.split_once(':').unwrap_or((text, ""));
    let kind = if verb.trim().eq_ignore_ascii_case("grasp") {
        ActionKind::Grasp
    } else if verb.trim().eq_ignore_ascii_case("release") {
        ActionKind::Release
    } else {
        return Ok(None);
    };
    let location = location.trim();
    if location.is_empty() {
        return Err((column, IdiapProblem::BadAction(text.to_string())));
    }
    Ok(Some((kind, location.to_string())))
}

fn vfoa(text: &str) -> IdiapVfoa {
    let is = |word: &str| text.eq_ignore_ascii_case(word);
    if text.is_empty() || is("na") || is("no_data") || is("nan") {
        IdiapVfoa::Unannotated
    } else if is("aversion") {
        IdiapVfoa::Aversion
    } else if is("blink") || is("blinking") {
        IdiapVfoa::Blink
    } else {
        IdiapVfoa::Target(text.to_string())
    }
}

/// Parses the trimmed fields of a data line whose frame index is known.
pub(crate) fn parse_fields(
    fields: &[&str],
    line: u64,
    frame_index: u64,
    fps: f64,
) -> Result<IdiapFrame, FieldFailure> {
    if fields.len() < 17 {
        return Err((fields.len(), IdiapProblem::TooFewFields(fields.len())));
    }
    if !(fields.len() - 17).is_multiple_of(5) {
        let extra = fields.len() - 17;
        return Err((fields.len() - 1, IdiapProblem::TargetGroups(extra)));
    }
    if fields[0].is_empty() {
        return Err((0, IdiapProblem::EmptyField));
    }
    let t = frame_index as f64 / fps;
    if !t.is_finite() {
        return Err((
            1,
            IdiapProblem::TimeOverflow {
                frame: frame_index,
                fps,
            },
        ));
    }
    let mut targets = Vec::with_capacity((fields.len() - 17) / 5);
    for first in (17..fields.len()).step_by(5) {
        if fields[first].is_empty() {
            return Err((first, IdiapProblem::EmptyField));
        }
        targets.push(IdiapTarget {
            name: fields[first].to_string(),
            pos: vector(fields, first + 1)?,
            speaking: speaking(fields, first + 4)?,
        });
    }
    Ok(IdiapFrame {
        line,
        id: fields[0].to_string(),
        frame_index,
        t,
        eye: vector(fields, 2)?,
        gaze_dir: vector(fields, 5)?,
        head_pos: vector(fields, 8)?,
        head_pose: vector(fields, 11)?,
        speaking: speaking(fields, 14)?,
        action: action(fields, 15)?,
        vfoa_gt: vfoa(fields[16]),
        targets,
    })
}
