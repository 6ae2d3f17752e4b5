//! Analysis for issue 4: `ours` with an error budget (the goal is on the
//! 95th percentile of the drones' error, not its maximum; see
//! [`world::reckon::Budget`]) and other glides, per walking clip: the ratio
//! of its updates to the best DIS model's, `pos95/posmax` and
//! `head95/headmax`, `*` where over a threshold.
//!
//!     cargo run -p world --example reckon_budget -- SHARES HIGH:LOW,.. POS:HEADING,.. VELOCITY,..
//!     cargo run -p world --example reckon_budget -- 0,0.035 1:0.8,1.5:0.7 0.25:0.033 0.1
//!
//! (a share of 0 is no budget; glides are the drones' shortest, seconds).

use world::reckon::sim::{Link, Metrics, Trajectory, simulate, simulate_with};
use world::reckon::{Budget, Drone, Model, PilotReckoner, Policy};

fn main() {
    let Some(files) = world::testdata::walking_clips() else {
        eprintln!("no test data (see world::testdata)");
        return;
    };
    let size = |_: &world::AvatarState| 0usize;
    let clips: Vec<(String, Trajectory, f64)> = files
        .iter()
        .map(|f| {
            let clip = world::bvh::Clip::load(f, world::bvh::Units::Auto).unwrap();
            let traj = Trajectory::from_clip(&clip, 60.0);
            let best = Model::DIS
                .iter()
                .map(|m| {
                    simulate(&traj, *m, Policy::default(), Link::default(), &size).updates_per_s
                })
                .fold(f64::MAX, f64::min);
            let name: String = f
                .file_name()
                .unwrap()
                .to_string_lossy()
                .chars()
                .take(10)
                .collect();
            (name, traj, best)
        })
        .collect();
    let arg = |i: usize, d: &str| std::env::args().nth(i).unwrap_or_else(|| d.to_string());
    let shares: Vec<f64> = arg(1, "0,0.035")
        .split(',')
        .map(|x| x.parse().unwrap())
        .collect();
    let exc: Vec<(f32, f32)> = arg(2, "1:0.8,1.5:0.7")
        .split(',')
        .map(|g| {
            let (a, b) = g.split_once(':').unwrap();
            (a.parse().unwrap(), b.parse().unwrap())
        })
        .collect();
    let glides: Vec<(f64, f64)> = arg(3, "0.25:0.033")
        .split(',')
        .map(|g| {
            let (a, b) = g.split_once(':').unwrap();
            (a.parse().unwrap(), b.parse().unwrap())
        })
        .collect();
    let vels: Vec<f64> = arg(4, "0.1")
        .split(',')
        .map(|x| x.parse().unwrap())
        .collect();
    for &vel_glide in &vels {
        for &(pos_glide, head_glide) in &glides {
            {
                for &share in &shares {
                    for &e in &exc {
                        if share == 0.0 && e != exc[0] {
                            continue;
                        }
                        let budget = (share > 0.0).then_some(Budget {
                            share,
                            high: e.0,
                            low: e.1,
                        });
                        let mut line = format!(
                            "glide {pos_glide:.2}/{head_glide:.2}/{vel_glide:.2} share {share:.3} high/low {:.2}/{:.2}:",
                            e.0, e.1
                        );
                        let (mut sum, mut within) = (0.0, 0);
                        for (name, traj, best) in &clips {
                            let pilot = PilotReckoner::new(Model::Ours, Policy::default())
                                .with_budget(budget)
                                .with_glide(pos_glide, head_glide, vel_glide);
                            let mut drone = Drone::new(Model::Ours);
                            drone.blend_s = pos_glide;
                            drone.heading_blend_s = head_glide;
                            drone.velocity_blend_s = vel_glide;
                            let m: Metrics =
                                simulate_with(traj, pilot, drone, Link::default(), &size);
                            let r = m.updates_per_s / best;
                            sum += r;
                            let ok = m.pos_err_p95_m <= 0.05 && m.heading_err_p95_deg <= 3.0;
                            within += usize::from(ok);
                            line += &format!(
                                " | {name} {r:.2} {:.4}/{:.3}m {:.2}/{:.2}°{}",
                                m.pos_err_p95_m,
                                m.pos_err_max_m,
                                m.heading_err_p95_deg,
                                m.heading_err_max_deg,
                                if ok { "" } else { "*" }
                            );
                        }
                        println!(
                            "{line} | mean {:.3} within {within}",
                            sum / clips.len() as f64
                        );
                    }
                }
            }
        }
    }
}
