//! Animation cost: one body advanced by one 60 Hz frame while walking (legs
//! by IK, the arm swing, FK for the world pose) and while pointing, and the
//! two-bone solve alone. Where drones run, each animates its own body.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use glam::{DVec3, Vec3};
use world::anim::{Character, reference_body};

fn bench(c: &mut Criterion) {
    let mut walker = Character::new(reference_body(1.75)).expect("body");
    walker.walk(Vec3::Z * 1.4).expect("walk");
    for _ in 0..120 {
        walker.advance(1.0 / 60.0);
    }
    c.bench_function("walk_one_frame", |b| {
        b.iter(|| black_box(walker.advance(black_box(1.0 / 60.0))));
    });
    let mut pointer = Character::new(reference_body(1.75)).expect("body");
    pointer.point(Vec3::new(-1.0, 2.0, 3.0)).expect("point");
    c.bench_function("stand_and_point_one_frame", |b| {
        b.iter(|| black_box(pointer.advance(black_box(1.0 / 60.0))));
    });
    c.bench_function("two_bone_solve", |b| {
        b.iter(|| {
            black_box(world::ik::two_bone(
                black_box(DVec3::ZERO),
                0.42,
                0.43,
                black_box(DVec3::new(0.1, -0.7, 0.3)),
                DVec3::Z,
            ))
        });
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
