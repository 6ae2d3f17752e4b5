//! How people walk: step length and cadence against speed, scaled by leg
//! length, and the step detector that measures them (on motion capture here,
//! on our own rendered walks in `livingspace animate`).
//!
//! The relation is the dynamic-similarity one of Alexander ("Optimization
//! and gaits in the locomotion of vertebrates", Physiol. Rev. 69, 1989;
//! Alexander & Jayes, J. Zool. 201, 1983): bodies of different size walk
//! alike at equal Froude number Fr = v² / (g·L), L the hip height, and
//! relative stride length follows a power law, stride / L ≈ 2.3 · Fr^0.3
//! across people and animals. A step is half a stride, so
//! step / L = k · Fr^β with Alexander's k = 1.15, β = 0.3.
//!
//! [`MOCAP`] is that law refitted to the walks in ../shared/data/bvh (CMU
//! 02_01, CMU 131_01 and the Bandai walk; 102_01 is left out, it speeds up
//! into a run): the test `mocap_walks_follow_the_relation` detects every
//! step there (12 walking steps at 0.83–1.31 m/s, leg lengths 0.90–0.93 m,
//! 100–113 steps/min) and fits k by least squares on log(step / L) with
//! Alexander's β = 0.3: k = 1.25 (Alexander's 1.15 is 8% lower). β is not
//! refitted: over so narrow a band of speeds the cadence hardly changes and
//! a free fit gives β ≈ 0.5 (steps growing in proportion to speed, cadence
//! constant), which would have people at 0.5 m/s take 0.25 m steps 105 times
//! a minute; the literature's β is what carries the relation to 0.5 and
//! 2.0 m/s. Cadence follows from speed and step length: steps per minute =
//! 60 · v / step.

use glam::{Vec2, Vec3};

/// Standard gravity, m/s².
pub const G: f32 = 9.80665;

/// step / L = `coeff` · (v² / (g·L))^`exponent`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GaitRelation {
    pub coeff: f32,
    pub exponent: f32,
}

/// Alexander's relation (stride / L = 2.3 · Fr^0.3), as steps.
pub const ALEXANDER: GaitRelation = GaitRelation {
    coeff: 1.15,
    exponent: 0.3,
};

/// The relation measured on the shared motion capture (see the module doc
/// and the test that checks these numbers against the data).
pub const MOCAP: GaitRelation = GaitRelation {
    coeff: 1.25,
    exponent: 0.3,
};

impl GaitRelation {
    /// Step length (m) at `speed` (m/s) for a leg `leg_length` (m) long.
    #[must_use]
    pub fn step_length(&self, speed: f32, leg_length: f32) -> f32 {
        let l = leg_length.max(0.1);
        let fr = speed * speed / (G * l);
        l * self.coeff * fr.max(0.0).powf(self.exponent)
    }

    /// Steps per minute at `speed` for a leg `leg_length` long.
    #[must_use]
    pub fn cadence_steps_per_min(&self, speed: f32, leg_length: f32) -> f32 {
        let s = self.step_length(speed, leg_length);
        if s > 0.0 { 60.0 * speed / s } else { 0.0 }
    }
}

/// One step: from one foot's strike to the other's.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Step {
    /// Time of the strike that ends the step, s.
    pub t: f32,
    pub duration: f32,
    /// How far the body travelled over the step, m (the gait lab's "mean
    /// step length", distance / steps, so that cadence = 60 · speed / length).
    pub length: f32,
    /// Horizontal distance between the two footprints (mid-stance), m.
    pub footprint_distance: f32,
    /// The body's mean horizontal speed over the step, m/s.
    pub speed: f32,
}

/// A stretch of frames during which a foot is planted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Stance {
    pub first: usize,
    pub last: usize,
}

/// Frames where a foot point moves slower than `max_speed` (m/s) over the
/// floor and is within `max_lift` of its lowest height, as stances of at
/// least `min_frames`.
#[must_use]
pub fn stances(
    foot: &[Vec3],
    dt: f32,
    max_speed: f32,
    max_lift: f32,
    min_frames: usize,
) -> Vec<Stance> {
    let floor = foot.iter().map(|p| p.y).fold(f32::MAX, f32::min);
    let planted: Vec<bool> = (0..foot.len())
        .map(|i| {
            let (a, b) = (foot[i.saturating_sub(1)], foot[(i + 1).min(foot.len() - 1)]);
            let frames = ((i + 1).min(foot.len() - 1) - i.saturating_sub(1)).max(1) as f32;
            let v = Vec2::new(b.x - a.x, b.z - a.z).length() / (frames * dt);
            v < max_speed && foot[i].y < floor + max_lift
        })
        .collect();
    let mut runs: Vec<Stance> = Vec::new();
    let mut start = None;
    for (i, &p) in planted.iter().chain(std::iter::once(&false)).enumerate() {
        match (p, start) {
            (true, None) => start = Some(i),
            (false, Some(s)) => {
                // A planted foot that flickers for a frame or two (heel to
                // toe roll in mocap) is one stance, not two.
                match runs.last_mut() {
                    Some(r) if s - r.last <= min_frames => r.last = i - 1,
                    _ => runs.push(Stance {
                        first: s,
                        last: i - 1,
                    }),
                }
                start = None;
            }
            _ => {}
        }
    }
    runs.retain(|r| r.last + 1 - r.first >= min_frames);
    runs
}

/// The steps of a walk from both feet's points (ankle–toe midpoints, say)
/// and the body's trajectory, all sampled every `dt` seconds. Steps at the
/// clip's ends (which may start from standing) are kept; callers filter.
/// The step's time is measured between strikes; each ends where the
/// other foot strikes, within 0.25–1.25 s.
#[must_use]
pub fn steps(feet: [&[Vec3]; 2], body: &[Vec3], dt: f32) -> Vec<Step> {
    let mut planted: Vec<(Stance, usize)> = Vec::new();
    for (side, foot) in feet.iter().enumerate() {
        if foot.is_empty() {
            continue;
        }
        let min_frames = ((0.1 / dt).ceil() as usize).max(2);
        // A swinging foot moves at about twice the body's speed, a planted
        // one hardly at all: 0.25 m/s parts them at every walking speed.
        // A stance under way when the clip starts has no strike.
        for s in stances(foot, dt, 0.25, 0.06, min_frames) {
            if s.first > 0 {
                planted.push((s, side));
            }
        }
    }
    planted.sort_unstable_by_key(|(s, side)| (s.first, *side));
    let print = |(s, side): (Stance, usize)| feet[side][(s.first + s.last) / 2];
    let mut out = Vec::new();
    for w in planted.windows(2) {
        let ((a, s0), (b, s1)) = (w[0], w[1]);
        // A step goes from one foot's strike to the other's within a
        // walking step's time (a quarter to one and a quarter seconds); its
        // length is the distance between the two footprints (mid-stance).
        let duration = (b.first - a.first) as f32 * dt;
        if s0 == s1 || b.first >= body.len() || !(0.25..=1.25).contains(&duration) {
            continue;
        }
        let (p0, p1) = (print((a, s0)), print((b, s1)));
        let travel = body[b.first] - body[a.first];
        let length = Vec2::new(travel.x, travel.z).length();
        out.push(Step {
            t: b.first as f32 * dt,
            duration,
            length,
            footprint_distance: Vec2::new(p1.x - p0.x, p1.z - p0.z).length(),
            speed: length / duration,
        });
    }
    out
}

/// Least-squares fit of log(step / L) = log k + β · log Fr over `samples`
/// (each step with its walker's leg length). With `exponent` given, only k
/// is fitted (the data's speeds may be too narrow a range to pin β).
#[must_use]
pub fn fit(samples: &[(Step, f32)], exponent: Option<f32>) -> Option<GaitRelation> {
    let pts: Vec<(f64, f64)> = samples
        .iter()
        .filter(|(s, l)| s.speed > 0.1 && s.length > 0.05 && *l > 0.1)
        .map(|(s, l)| {
            let fr = f64::from(s.speed).powi(2) / (f64::from(G) * f64::from(*l));
            (fr.ln(), (f64::from(s.length) / f64::from(*l)).ln())
        })
        .collect();
    if pts.len() < 3 {
        return None;
    }
    let n = pts.len() as f64;
    let (mx, my) = (
        pts.iter().map(|p| p.0).sum::<f64>() / n,
        pts.iter().map(|p| p.1).sum::<f64>() / n,
    );
    let beta = match exponent {
        Some(b) => f64::from(b),
        None => {
            let sxx: f64 = pts.iter().map(|p| (p.0 - mx).powi(2)).sum();
            let sxy: f64 = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
            if sxx <= 0.0 {
                return None;
            }
            sxy / sxx
        }
    };
    Some(GaitRelation {
        coeff: (my - beta * mx).exp() as f32,
        exponent: beta as f32,
    })
}
#[cfg(test)]
mod tests {
    use super::*;
    use crate::bvh::{Clip, Units};
    use crate::testdata;

    /// Steps of one mocap walk, with its leg length (hip joint height above
    /// the floor: thigh + shin + the ankle's height in stance).
    fn mocap_steps(name: &str) -> Option<(Vec<Step>, f32)> {
        let path = testdata::require(&format!("bvh/{name}"))?;
        let c = Clip::load(&path, Units::Auto).expect("reads");
        let legs = [c.leg_chain(true), c.leg_chain(false)];
        let mut feet: [Vec<Vec3>; 2] = [Vec::new(), Vec::new()];
        let mut body = Vec::new();
        let mut ankle_y = Vec::new();
        for f in 0..c.frame_count() {
            let p = c.joint_world_positions(f);
            for s in 0..2 {
                feet[s].push((p[legs[s][2]] + p[legs[s][3]]) * 0.5);
                ankle_y.push(p[legs[s][2]].y);
            }
            body.push(p[c.trajectory_joint()]);
        }
        // Leg length as Body::measures has it, the hip joint's height when
        // standing: thigh + shin from the skeleton, plus the ankle's height
        // over the floor (its lowest decile, where the foot is planted).
        ankle_y.sort_by(f32::total_cmp);
        let j = c.joints();
        let bones = (j[legs[0][1]].offset.length() + j[legs[0][2]].offset.length())
            * c.offset_metres_per_unit();
        let l = bones + ankle_y[ankle_y.len() / 10];
        let st = steps([&feet[0], &feet[1]], &body, c.frame_time());
        // Walking steps (131_01 starts and ends standing).
        let keep: Vec<Step> = st.iter().copied().filter(|s| s.speed > 0.4).collect();
        Some((keep, l))
    }

    #[test]
    fn mocap_walks_follow_the_relation() {
        let mut samples = Vec::new();
        for name in [
            "cmu_02_01_walk.bvh",
            "cmu_131_01_start_walk_stop.bvh",
            "bandai_dataset-2_walk-turn-left_normal_001.bvh",
        ] {
            let Some((st, l)) = mocap_steps(name) else {
                return;
            };
            assert!(st.len() >= 3, "{name}: only {} steps found", st.len());
            for s in &st {
                eprintln!(
                    "{name}: L {l:.3} m, v {:.2} m/s, step {:.3} m (footprints {:.3} m), {:.0} steps/min",
                    s.speed,
                    s.length,
                    s.footprint_distance,
                    60.0 / s.duration
                );
                samples.push((*s, l));
            }
        }
        let free = fit(&samples, None).expect("enough steps");
        let fitted = fit(&samples, Some(ALEXANDER.exponent)).expect("enough steps");
        eprintln!(
            "fitted over {} steps: step/L = {:.3} · Fr^{:.3} (β free), {:.3} · Fr^0.3 (β fixed)",
            samples.len(),
            free.coeff,
            free.exponent,
            fitted.coeff
        );
        // MOCAP holds what the data says (to rounding).
        assert!((fitted.coeff - MOCAP.coeff).abs() < 0.02, "{fitted:?}");
        assert!(
            (fitted.exponent - MOCAP.exponent).abs() < 0.02,
            "{fitted:?}"
        );
        // And it agrees with Alexander's law to 20% (about the scatter of
        // the data he fitted).
        assert!((MOCAP.coeff / ALEXANDER.coeff - 1.0).abs() < 0.2);
        // The measured steps lie near the relation: on average within 10%,
        // the worst (a step inside the Bandai U-turn) within 20%.
        let devs: Vec<f32> = samples
            .iter()
            .map(|(s, l)| (s.length / MOCAP.step_length(s.speed, *l) - 1.0).abs())
            .collect();
        let worst = devs.iter().copied().fold(0.0f32, f32::max);
        let mean = devs.iter().sum::<f32>() / devs.len() as f32;
        eprintln!(
            "off the relation: mean {:.1}%, worst {:.1}%",
            mean * 100.0,
            worst * 100.0
        );
        assert!(mean < 0.10 && worst < 0.20, "mean {mean}, worst {worst}");
    }

    #[test]
    fn cadence_is_speed_over_step() {
        let s = MOCAP.step_length(1.4, 0.9);
        let c = MOCAP.cadence_steps_per_min(1.4, 0.9);
        assert!((c - 60.0 * 1.4 / s).abs() < 1e-3);
        // Ordinary walking: 0.6–0.8 m steps, 100–130 steps/min at 1.4 m/s.
        assert!((0.6..0.85).contains(&s), "{s}");
        assert!((95.0..135.0).contains(&c), "{c}");
        assert_eq!(MOCAP.step_length(0.0, 0.9), 0.0);
        assert_eq!(MOCAP.cadence_steps_per_min(0.0, 0.9), 0.0);
    }
}
