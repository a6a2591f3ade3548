//! What the two file targets do with every record a reader yields: write it
//! again, read the written bytes back, and drive the evaluation's session
//! adapter with one online calibrator per user, as `gazecal eval --mode
//! online` and the service do.
//!
//! The invariants checked (a failed `assert!` is a found bug):
//! - the writer accepts every record the reader accepted (they share one
//!   validator), and the written recording reads back to the same header and
//!   the same records, bit for bit;
//! - the session adapter accepts every record of a valid recording;
//! - target directions are finite and in range, every weak label is finite,
//!   every fit either fails with a typed error or has finite parameters, and
//!   a corrected gaze is finite whenever the user's data so far lie in the
//!   documented angle ranges.

use std::f64::consts::{FRAC_PI_2, PI};

use gazecal_engine::geometry::Angles;
use gazecal_engine::prior::{LabelConfig, Labelled, UserFrame};
use gazecal_engine::{
    seeded_rng, EngineRng, ModelChoice, ModelKind, OnlineCalibrator, OnlineConfig, RefitPolicy, TargetId,
    TargetView,
};
use gazecal_eval::session::{LabelSource, SessionAdapter, SessionSink};
use gazecal_recording::{Header, Record, RecordingReader, RecordingWriter};

/// Robust-fit iterations per refit: far fewer than the default 500, so that
/// an input with many labels stays fast; the code paths are the same.
const ITERATIONS: u32 = 40;

/// The model choice of the `index`-th user: users cycle through automatic
/// choice and every fixed model, so one input exercises several of them.
fn model_choice(index: usize) -> ModelChoice {
    match index % (ModelKind::ALL.len() + 1) {
        0 => ModelChoice::Auto,
        k => ModelChoice::Fixed(ModelKind::ALL[k - 1]),
    }
}

/// True for `[yaw, pitch]` within [−π, π] × [−π/2, π/2].
fn in_range(a: &Angles) -> bool {
    a.x.abs() <= PI && a.y.abs() <= FRAC_PI_2
}

/// One user's calibrator, and whether every frame seen so far had angles in
/// the documented ranges.
struct User {
    calibrator: OnlineCalibrator<EngineRng>,
    in_range: bool,
}

/// The sink of the session adapter: calibrates each user online.
#[derive(Default)]
struct Calibrators {
    users: Vec<User>,
}

impl SessionSink for Calibrators {
    fn user_added(&mut self, user: usize, _id: TargetId, _name: &str) {
        assert_eq!(
            user,
            self.users.len(),
            "users are numbered in order of appearance"
        );
        let mut config = OnlineConfig {
            model: model_choice(user),
            refit: RefitPolicy {
                every_samples: Some(5),
                every_seconds: None,
            },
            nmin: 5,
            ..OnlineConfig::default()
        };
        config.robust.iterations = ITERATIONS;
        self.users.push(User {
            calibrator: OnlineCalibrator::new(config, seeded_rng(user as u64)),
            in_range: true,
        });
    }

    fn frame(&mut self, user: usize, frame: &UserFrame, targets: &[TargetView]) {
        for view in targets {
            let d = view.direction;
            assert!(in_range(&d), "target direction {d:?} is not finite and in range");
        }
        let state = &mut self.users[user];
        state.in_range &= in_range(&frame.gaze) && in_range(&frame.head);
        if let Some(corrected) = state.calibrator.correct(frame.gaze, frame.head) {
            if state.in_range {
                assert!(
                    corrected.x.is_finite() && corrected.y.is_finite(),
                    "corrected gaze {corrected:?} of an in-range frame is not finite"
                );
            }
        }
    }

    fn label(&mut self, user: usize, label: &Labelled, _source: LabelSource) {
        let state = &mut self.users[user];
        assert!(label.sample.is_finite(), "non-finite weak label {label:?}");
        assert!(state.calibrator.add_sample(label.sample).is_ok());
        if let Some(Ok(fit)) = state.calibrator.refit_if_due(label.t) {
            assert!(fit.params.is_finite(), "fit with non-finite parameters: {fit:?}");
        }
    }
}

/// Feeds records one at a time; [`Pipeline::finish`] checks the round trip.
pub struct Pipeline {
    header: Header,
    writer: RecordingWriter<Vec<u8>>,
    records: Vec<Record>,
    adapter: SessionAdapter,
    sink: Calibrators,
}

impl Pipeline {
    /// A pipeline for a recording with `header`.
    pub fn new(header: &Header) -> Self {
        let mut writer = RecordingWriter::new(Vec::new());
        if let Err(e) = writer.write_header(header) {
            panic!("the writer refuses a header the reader accepted: {e}");
        }
        Pipeline {
            header: header.clone(),
            writer,
            records: Vec::new(),
            adapter: SessionAdapter::new(LabelConfig::default()),
            sink: Calibrators::default(),
        }
    }

    /// Processes one record that a reader accepted (or a converter produced).
    pub fn push(&mut self, record: Record) {
        if let Err(e) = self.writer.write(&record) {
            panic!("the writer refuses {record:?}, which the reader yielded: {e}");
        }
        if let Err(e) = self.adapter.push(&record, &mut self.sink) {
            panic!("the session adapter refuses {record:?} of a valid recording: {e}");
        }
        self.records.push(record);
    }

    /// Reads the written recording back and compares it with what was fed.
    pub fn finish(self) {
        let bytes = match self.writer.finish() {
            Ok(bytes) => bytes,
            Err(e) => panic!("finishing an in-memory recording failed: {e}"),
        };
        let reader = match RecordingReader::new(&bytes[..], "written") {
            Ok(reader) => reader,
            Err(e) => panic!("the written recording's header does not read back: {e}"),
        };
        assert_eq!(
            *reader.header(),
            self.header,
            "header changed in a write/read cycle"
        );
        let read: Result<Vec<Record>, _> = reader.collect();
        match read {
            Ok(read) => assert_eq!(read, self.records, "records changed in a write/read cycle"),
            Err(e) => panic!("the written recording does not read back: {e}"),
        }
    }
}
