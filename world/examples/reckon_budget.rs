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

use std::str::FromStr;

use world::reckon::sim::{Network, Trajectory, simulate, simulate_with};
use world::reckon::{Budget, Drone, Model, PilotReckoner, Policy};

/// Argument `i` (or `default`) as a comma-separated list.
fn list<T: FromStr>(i: usize, default: &str) -> Vec<T> {
    let arg = std::env::args()
        .nth(i)
        .unwrap_or_else(|| default.to_string());
    arg.split(',')
        .map(|x| {
            x.parse()
                .unwrap_or_else(|_| panic!("argument {i}: cannot read '{x}'"))
        })
        .collect()
}

/// Argument `i` (or `default`) as a comma-separated list of `A:B` pairs.
fn pairs<T: FromStr>(i: usize, default: &str) -> Vec<(T, T)> {
    list::<String>(i, default)
        .iter()
        .map(|p| {
            let (a, b) = p
                .split_once(':')
                .unwrap_or_else(|| panic!("argument {i}: '{p}' is not A:B"));
            let read = |x: &str| {
                x.parse()
                    .unwrap_or_else(|_| panic!("argument {i}: cannot read '{x}'"))
            };
            (read(a), read(b))
        })
        .collect()
}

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
                    simulate(&traj, *m, Policy::default(), Network::default(), &size).updates_per_s
                })
                .fold(f64::MAX, f64::min);
            let name = f.file_name().unwrap().to_string_lossy();
            (name.chars().take(10).collect(), traj, best)
        })
        .collect();
    let shares: Vec<f64> = list(1, "0,0.035");
    let scales: Vec<(f32, f32)> = pairs(2, "1:0.8,1.5:0.7");
    let glides: Vec<(f64, f64)> = pairs(3, "0.25:0.033");
    let velocity_glides: Vec<f64> = list(4, "0.1");
    for &velocity_glide in &velocity_glides {
        for &(pos_glide, heading_glide) in &glides {
            for &share in &shares {
                // No budget: the scales do not matter.
                let scales = if share > 0.0 {
                    &scales[..]
                } else {
                    &scales[..1]
                };
                for &(high, low) in scales {
                    let budget = (share > 0.0).then_some(Budget { share, high, low });
                    let mut line = format!(
                        "glide {pos_glide:.2}/{heading_glide:.3}/{velocity_glide:.2} share {share:.3} high/low {high:.2}/{low:.2}:"
                    );
                    let (mut sum, mut within) = (0.0, 0);
                    for (name, traj, best) in &clips {
                        let pilot = PilotReckoner::new(Model::Ours, Policy::default())
                            .with_budget(budget)
                            .with_glide(pos_glide, heading_glide, velocity_glide);
                        let mut drone = Drone::new(Model::Ours);
                        drone.blend_s = pos_glide;
                        drone.heading_blend_s = heading_glide;
                        drone.velocity_blend_s = velocity_glide;
                        let m = simulate_with(traj, pilot, drone, Network::default(), &size);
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
                    let mean = sum / clips.len() as f64;
                    println!("{line} | mean {mean:.3} within {within}");
                }
            }
        }
    }
}
