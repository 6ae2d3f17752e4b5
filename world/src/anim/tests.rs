//! The must-show checks of issue 3's motion half, on bodies of several
//! sizes (and, once the loader lands, on every avatar file).

use glam::Vec3;

use super::gait::MOCAP;
use super::reference::reference_body;
use super::render::{self, Motion, Spec};
use crate::body::{Body, Part};

/// Bodies to test on: a short, a middling and a tall adult.
fn bodies() -> Vec<(String, Body)> {
    [1.55f32, 1.75, 1.95]
        .into_iter()
        .map(|h| (format!("reference {h} m"), reference_body(h)))
        .collect()
}

#[test]
fn walks_keep_feet_planted_and_follow_the_gait_relation() {
    for (name, body) in bodies() {
        let leg = body.measures().leg_length;
        for v in [0.5f32, 1.0, 1.4, 2.0] {
            let spec = Spec {
                motion: Motion::Walk,
                speed: v,
                seconds: Some(10.0),
                ..Spec::default()
            };
            let r = render::render(body.clone(), &spec).expect("walks");
            let m = &r.measurements;
            let (s0, c0) = (
                MOCAP.step_length(v, leg),
                MOCAP.cadence_steps_per_min(v, leg),
            );
            eprintln!(
                "{name}, {v} m/s: slide {:.3} mm, below floor {:.3} mm, step {:.3} m (relation {s0:.3}), cadence {:.1}/min (relation {c0:.1})",
                m.foot_slide_mm_max,
                m.foot_below_floor_mm_max,
                m.step_length_m.unwrap_or(0.0),
                m.cadence_steps_per_min.unwrap_or(0.0)
            );
            assert!(
                m.foot_slide_mm_max <= 2.0,
                "{name} {v}: slide {}",
                m.foot_slide_mm_max
            );
            assert!(
                m.foot_below_floor_mm_max <= 1.0,
                "{name} {v}: below {}",
                m.foot_below_floor_mm_max
            );
            let s = m.step_length_m.expect("steps");
            let c = m.cadence_steps_per_min.expect("cadence");
            assert!((s / s0 - 1.0).abs() <= 0.15, "{name} {v}: step {s} vs {s0}");
            assert!(
                (c / c0 - 1.0).abs() <= 0.15,
                "{name} {v}: cadence {c} vs {c0}"
            );
            assert!((m.speed_m_s.unwrap_or(0.0) / v - 1.0).abs() < 0.05);
        }
    }
}

#[test]
fn backwards_and_sideways_step_with_planted_feet() {
    let body = reference_body(1.75);
    for (fwd, side) in [(-1.0f32, 0.0f32), (0.0, 0.6), (0.0, -0.6), (0.7, 0.7)] {
        let spec = Spec {
            motion: Motion::Walk,
            speed: fwd,
            sideways: side,
            seconds: Some(8.0),
            ..Spec::default()
        };
        let r = render::render(body.clone(), &spec).expect("walks");
        let m = &r.measurements;
        assert!(
            m.foot_slide_mm_max <= 2.0,
            "{fwd},{side}: slide {}",
            m.foot_slide_mm_max
        );
        assert!(m.foot_below_floor_mm_max <= 1.0);
        assert!(m.steps > 4, "{fwd},{side}: {} steps", m.steps);
        // The body really travels at the asked velocity.
        let speed = fwd.hypot(side);
        assert!((m.speed_m_s.expect("speed") / speed - 1.0).abs() < 0.05);
        // The feet never cross, nor come closer than half a hip width.
        let hip_width = r.rig.measures.hip_width;
        for p in &r.poses {
            let w = r.rig.world(p);
            let left = w.rot(Part::Pelvis) * Vec3::X;
            let gap = (w.pos(Part::LAnkle) - w.pos(Part::RAnkle)).dot(left);
            assert!(gap > 0.5 * hip_width, "{fwd},{side}: feet {gap} m apart");
        }
    }
}
