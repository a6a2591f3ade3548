//! Same seed → identical records; different seed → different records.

use crate::common;

use gazecal_simulator::{header, Scenario};

#[test]
fn same_seed_same_records_for_every_scenario() {
    for sc in Scenario::ALL {
        let a = common::run(sc, 11, Some(60.0));
        let b = common::run(sc, 11, Some(60.0));
        assert!(!a.records.is_empty(), "{sc}: no records");
        assert_eq!(a.records, b.records, "{sc}: not deterministic");
        assert_eq!(a.summary, b.summary);
        assert_eq!(header(sc, 11, Some(60.0)), header(sc, 11, Some(60.0)));
    }
}

#[test]
fn different_seed_different_records() {
    for sc in Scenario::ALL {
        let a = common::run(sc, 11, Some(30.0));
        let b = common::run(sc, 12, Some(30.0));
        assert_ne!(a.records, b.records, "{sc}: seed ignored");
    }
}

#[test]
fn scenario_names_round_trip() {
    for sc in Scenario::ALL {
        assert_eq!(sc.name().parse::<Scenario>(), Ok(sc));
    }
    assert!("dyad".parse::<Scenario>().is_err());
}
