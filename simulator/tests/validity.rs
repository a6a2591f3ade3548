//! Records are sorted, valid (the recording crate's writer and reader
//! accept them) and structured as the format requires.

use crate::common;

use gazecal_recording::{Record, RecordingReader, RecordingWriter};
use gazecal_simulator::{header, simulate, Scenario};

#[test]
fn every_scenario_writes_and_reads_back() {
    for sc in Scenario::ALL {
        let mut w = RecordingWriter::new(Vec::new());
        w.write_header(&header(sc, 3, Some(90.0))).unwrap();
        let summary = simulate(sc, 3, Some(90.0), &mut |r| w.write(&r)).unwrap();
        let bytes = w.finish().unwrap();
        let reader = RecordingReader::new(&bytes[..], sc.name()).unwrap();
        assert_eq!(
            reader.header().name.as_deref(),
            Some(format!("{}-seed3", sc.name()).as_str())
        );
        let mut last = f64::NEG_INFINITY;
        let mut n = 0u64;
        for r in reader {
            let r = r.unwrap_or_else(|e| panic!("{sc}: {e}"));
            assert!(r.t() >= last, "{sc}: unsorted at {}", r.t());
            last = r.t();
            n += 1;
        }
        assert_eq!(n, summary.records, "{sc}");
        assert!(last <= 90.0 + 1e-9);
        let users = summary.users.len() as u64;
        assert_eq!(summary.gaze_frames, users * (90 * 30 + 1), "{sc}: 30 Hz per user");
    }
}

#[test]
fn truth_follows_its_gaze_and_events_exist() {
    for sc in Scenario::ALL {
        let run = common::run(sc, 4, Some(120.0));
        let mut prev: Option<&Record> = None;
        let mut speech = 0;
        let mut actions = 0;
        for r in &run.records {
            match r {
                Record::Truth { t, user, .. } => match prev {
                    Some(Record::Gaze { t: gt, user: gu, .. }) => {
                        assert_eq!((t, user), (gt, gu), "{sc}: truth not right after its gaze");
                    }
                    other => panic!("{sc}: truth after {other:?}"),
                },
                Record::Speech { .. } => speech += 1,
                Record::Action { .. } => actions += 1,
                _ => {}
            }
            prev = Some(r);
        }
        if sc.is_conversation() || sc != Scenario::ManipEt {
            assert!(speech > 0, "{sc}: no speech records");
        }
        if sc == Scenario::ManipOm {
            assert!(actions >= 10, "{sc}: only {actions} actions");
            assert!(run.actions.len() >= 10);
        }
    }
}

#[test]
fn blink_rate_is_realistic() {
    let run = common::run(Scenario::DyadInterview, 9, Some(300.0));
    let mut starts = 0;
    let mut was = std::collections::HashMap::new();
    for r in &run.records {
        if let Record::Gaze { user, blink, .. } = r {
            let w = was.insert(user.clone(), *blink).unwrap_or(false);
            if *blink && !w {
                starts += 1;
            }
        }
    }
    let per_min = starts as f64 / 2.0 / 5.0;
    assert!((12.0..=26.0).contains(&per_min), "{per_min} blinks/min");
}
