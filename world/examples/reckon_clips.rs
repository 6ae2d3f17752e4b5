//! Scratch analysis of dead reckoning on the walking clips (issue 4): per
//! clip, the updates of each DIS model and of `ours`, their errors, the ratio
//! of `ours` to the best DIS model, and which threshold each of `ours`'
//! threshold updates was sent for (position, heading, or both, at the sample
//! or at the next one, which the pilot sends a sample early for), and what
//! the walker was doing then (on the spot, turning, walking).
//! `POS=M DEG=D` set the thresholds (default 0.05 m, 3°).
//!
//!     cargo run -p world --example reckon_clips
//!
//! Bytes are left to `livingspace reckon` and tests/reckon.rs, which have
//! the wire encoding; this counts updates only.

use world::angle::wrap_angle;
use world::reckon::sim::{Network, Trajectory, simulate};
use world::reckon::{Model, PilotReckoner, Policy, Reason};

fn policy() -> Policy {
    let env = |k: &str, d: f32| {
        std::env::var(k)
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(d)
    };
    Policy {
        pos_threshold_m: env("POS", 0.05),
        deg_threshold: env("DEG", 3.0),
        ..Policy::default()
    }
}

/// Below this speed over half a second the walker is on the spot, m/s.
const SLOW_M_S: f32 = 0.3;
/// Above this turn over a second a walker is turning, °/s.
const TURNING_DEG_S: f32 = 30.0;

/// `ours`' threshold updates by what was over (position, heading, both),
/// and by what the walker was doing (on the spot, walking and turning,
/// walking otherwise).
fn why(traj: &Trajectory) -> ((u32, u32, u32), [u32; 3]) {
    let policy = policy();
    let mut p = PilotReckoner::new(Model::Ours, policy);
    let mut counts = ((0, 0, 0), [0; 3]);
    for (k, s) in traj.samples.iter().enumerate() {
        let t_us = (s.t_s * 1e6).round() as u64;
        // Over now, or (sent a sample early) over at the next sample.
        let next = traj.samples.get(k + 1).unwrap_or(s);
        let over = |at: &world::reckon::estimate::Sample| {
            let (pp, ph) = p.predicted((at.t_s * 1e6).round() as u64)?;
            let dp = (pp - at.pos).length() > policy.pos_threshold_m;
            let dh = wrap_angle(ph - at.heading).abs().to_degrees() > policy.deg_threshold;
            (dp || dh).then_some((dp, dh))
        };
        let cause = over(s).or_else(|| over(next));
        if p.sample(t_us, s.pos, s.heading)
            .is_some_and(|u| u.reason == Reason::Threshold)
        {
            // What the walker was doing: its speed over the last half
            // second, its turn over the last second (about a stride, so
            // that the sway cancels).
            let rate = |back: usize, f: &dyn Fn(&world::reckon::estimate::Sample) -> f32| {
                let lo = traj.samples[k.saturating_sub(back)];
                f(&lo) / (s.t_s - lo.t_s).max(1e-3) as f32
            };
            let speed = rate(30, &|lo| {
                let d = s.pos - lo.pos;
                glam::Vec3::new(d.x, 0.0, d.z).length()
            });
            let turn = rate(60, &|lo| {
                wrap_angle(s.heading - lo.heading).abs().to_degrees()
            });
            let doing = if speed < SLOW_M_S {
                &mut counts.1[0]
            } else if turn > TURNING_DEG_S {
                &mut counts.1[1]
            } else {
                &mut counts.1[2]
            };
            *doing += 1;
            let counts = &mut counts.0;
            match cause {
                Some((true, false)) => counts.0 += 1,
                Some((false, true)) => counts.1 += 1,
                _ => counts.2 += 1,
            }
        }
    }
    counts
}

fn main() {
    let Some(files) = world::testdata::walking_clips() else {
        eprintln!("no test data (see world::testdata)");
        return;
    };
    let size = |_: &world::AvatarState| 0usize;
    let mut ratios = vec![];
    for f in files {
        let clip = world::bvh::Clip::load(&f, world::bvh::Units::Auto).unwrap();
        let traj = Trajectory::from_clip(&clip, 60.0);
        let name = f.file_name().unwrap().to_string_lossy().into_owned();
        println!("{name} ({:.1} s)", traj.duration_s());
        let mut best = f64::MAX;
        for m in [Model::Fpw, Model::Rpw, Model::Rvw, Model::Ours] {
            let r = simulate(&traj, m, policy(), Network::default(), &size);
            println!(
                "  {:6} {:6.2}/s pos95 {:.3} head95 {:.2} {:?}",
                r.model,
                r.updates_per_s,
                r.pos_err_p95_m,
                r.heading_err_p95_deg,
                r.updates_by_reason
            );
            if m == Model::Ours {
                ratios.push(r.updates_per_s / best);
            } else {
                best = best.min(r.updates_per_s);
            }
        }
        let ((pos, head, both), [spot, turning, walking]) = why(&traj);
        println!(
            "  ours' threshold updates for position {pos}, heading {head}, both {both}; ratio {:.2}",
            ratios.last().unwrap()
        );
        println!(
            "  ... sent on the spot (under {SLOW_M_S} m/s over 0.5 s) {spot}, walking and turning (over {TURNING_DEG_S}°/s over 1 s) {turning}, walking otherwise {walking}"
        );
    }
    println!(
        "mean ratio of updates {:.3}",
        ratios.iter().sum::<f64>() / ratios.len() as f64
    );
}
