//! Drone prediction cost: one drone for one frame, and 10,000 drones for one
//! 60 Hz frame on one core (the host runs a drone per avatar).

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use glam::Vec3;
use world::reckon::{Drone, Model, PilotReckoner, Policy};

/// A drone fed by a pilot over a few seconds of a swaying walk, so that it
/// holds a gait and is mid-glide like a real one.
fn warmed_drone(seed: f32) -> Drone {
    let traj = world::reckon::sim::Trajectory::synthetic("walk:1.3").unwrap();
    let mut pilot = PilotReckoner::new(Model::Ours, Policy::default());
    let mut drone = Drone::new(Model::Ours);
    for s in traj.samples.iter().take(300) {
        let pos = s.pos + Vec3::new(seed, 0.0, 0.0);
        if let Some(u) = pilot.sample((s.t_s * 1e6) as u64, pos, s.heading) {
            drone.receive(u.state, s.t_s);
        }
    }
    drone
}

fn bench(c: &mut Criterion) {
    let drone = warmed_drone(0.0);
    let mut t = 5.0;
    c.bench_function("drone_pose_one_frame", |b| {
        b.iter(|| {
            t += 1.0 / 60.0;
            black_box(drone.pose(black_box(t)))
        });
    });
    let drones: Vec<Drone> = (0..10_000).map(|i| warmed_drone(i as f32 * 0.01)).collect();
    let mut t = 5.0;
    c.bench_function("drones_10000_one_frame", |b| {
        b.iter(|| {
            t += 1.0 / 60.0;
            let mut sum = Vec3::ZERO;
            for d in &drones {
                if let Some((p, _)) = d.pose(t) {
                    sum += p;
                }
            }
            black_box(sum)
        });
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
