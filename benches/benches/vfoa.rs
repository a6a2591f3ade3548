//! The VFOA of one frame among 64 targets, as the service's hot path needs it
//! for every frame: `definition` converts every target to HCS angles and
//! takes `estimate_vfoa` (`nearest_target_by_definition`, what the hot path did before), `screened` is
//! `TargetPositions::nearest` (a cosine screen over positions stored by
//! coordinate; exact distances only for near-ties or a target near the
//! threshold). Both return the same target; the bench checks it.
//! 16 four-person meetings 20 m apart, as in the `latency` bench's 64 users.

use criterion::{criterion_group, criterion_main, Criterion};
use gazecal_engine::geometry::{angles, target_direction};
use gazecal_engine::vfoa::{
    nearest_target_by_definition, TargetPositions, VfoaThreshold, DEFAULT_VFOA_THRESHOLD,
};
use nalgebra::{Point3, UnitQuaternion, Vector3};
use std::hint::black_box;

const MEETINGS: usize = 16;

/// Target positions (each person's head) and one viewer: person 0 of meeting 0.
fn scene() -> (Vec<Point3<f64>>, Point3<f64>, UnitQuaternion<f64>) {
    let mut positions = Vec::new();
    for m in 0..MEETINGS {
        let x0 = 20.0 * m as f64;
        for (dx, dz) in [(0.0, 0.0), (1.5, 0.0), (0.0, 1.6), (1.5, 1.6)] {
            positions.push(Point3::new(x0 + dx, 1.2, dz));
        }
    }
    let eye = positions[0];
    let rot = UnitQuaternion::from_scaled_axis(Vector3::new(0.0, 0.5, 0.0));
    (positions, eye, rot)
}

fn vfoa(c: &mut Criterion) {
    let (positions, eye, rot) = scene();
    // Looking near person 3 of the viewer's meeting.
    let gaze = target_direction(&eye, &rot, &positions[3]).unwrap_or(angles(0.0, 0.0)) + angles(0.02, -0.01);
    let mut views = Vec::with_capacity(positions.len());
    let by_definition = |gaze, positions: &[_], views: &mut Vec<_>| {
        nearest_target_by_definition(
            gaze,
            &eye,
            &rot,
            positions,
            |k| k == 0,
            DEFAULT_VFOA_THRESHOLD,
            views,
        )
    };
    let expected = by_definition(gaze, &positions, &mut views);
    let mut stored = TargetPositions::with_capacity(positions.len());
    for p in &positions {
        stored.push(p);
    }
    let tau = VfoaThreshold::new(DEFAULT_VFOA_THRESHOLD);
    let screened = stored.nearest(gaze, &eye, &rot, Some(0), &tau);
    assert_eq!(expected, Some(3));
    assert_eq!(screened, expected, "the screened VFOA must equal the definition");

    let mut group = c.benchmark_group("vfoa/64_targets");
    group.bench_function("definition", |b| {
        b.iter(|| by_definition(black_box(gaze), black_box(&positions), &mut views))
    });
    group.bench_function("screened", |b| {
        b.iter(|| black_box(&mut stored).nearest(black_box(gaze), &eye, &rot, Some(0), &tau))
    });
    group.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(30).measurement_time(std::time::Duration::from_secs(3));
    targets = vfoa
}
criterion_main!(benches);
