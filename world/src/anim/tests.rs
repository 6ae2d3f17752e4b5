//! The must-show checks of issue 3's motion half (walking, turning and
//! tracking here; gestures and sitting in `tests_gesture`), on bodies of
//! several sizes, the default avatar and every avatar file in the shared
//! data.

use glam::Vec3;

use super::gait::MOCAP;
use super::reference::reference_body;
use super::render::{self, Motion, Spec};
use crate::body::{Body, Part, Side};

/// Bodies to test on: a short, a middling and a tall adult, one with only
/// the 17 joints of a VRML-era LOA 1 humanoid like Nancy (no upper back,
/// toes or finger tips: the parts motion must do without), the default
/// avatar and every avatar in ../shared/data/hanim_vrml, hanim_x3d and vrm.
pub(super) fn bodies() -> Vec<(String, Body)> {
    let mut out: Vec<(String, Body)> = [1.55f32, 1.75, 1.95]
        .into_iter()
        .map(|h| (format!("reference {h} m"), reference_body(h)))
        .collect();
    let mut sparse = reference_body(1.65);
    for p in [
        Part::UpperBack,
        Part::LToes,
        Part::RToes,
        Part::LHandTip,
        Part::RHandTip,
    ] {
        sparse.rest.remove(&p);
    }
    out.push(("sparse LOA 1, 1.65 m".into(), sparse));
    // The project's default avatar and every avatar file in the shared
    // data: each must load and be able to do all of this.
    out.push(("default avatar".into(), crate::hanim::default_avatar().body));
    for dir in ["hanim_vrml", "hanim_x3d", "vrm"] {
        for path in crate::testdata::files(dir, &[".wrl", ".wrz", ".gz", ".x3d", ".vrm", ".glb"])
            .unwrap_or_default()
        {
            let a = crate::hanim::load_file(&path)
                .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            let name = path
                .file_name()
                .map_or_else(String::new, |n| n.to_string_lossy().into_owned());
            out.push((name, a.body));
        }
    }
    out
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

#[test]
fn turning_on_the_spot_twists_first_then_steps() {
    let spec = Spec {
        motion: Motion::Turn,
        turn_rate_deg: 90.0,
        seconds: Some(4.0),
        ..Spec::default()
    };
    let r = render::render(reference_body(1.75), &spec).expect("turns");
    let m = &r.measurements;
    assert!(m.foot_slide_mm_max <= 2.0, "slide {}", m.foot_slide_mm_max);
    assert!(m.foot_below_floor_mm_max <= 1.0);
    // Phase 1: for the first 0.2 s (18° of turn) the feet do not move while
    // the pelvis turns.
    let first = r.rig.world(&r.poses[0]);
    let at = r.rig.world(&r.poses[12]);
    assert!((at.pos(Part::LAnkle) - first.pos(Part::LAnkle)).length() < 1e-3);
    assert!((at.pos(Part::RAnkle) - first.pos(Part::RAnkle)).length() < 1e-3);
    let yaw = crate::state::heading_of(at.rot(Part::Pelvis));
    assert!(yaw > 0.15, "pelvis yaw {yaw}");
    // Phase 2 followed: 4 s at 90°/s is a full turn, and the feet came round.
    let end = r.rig.world(r.poses.last().expect("poses"));
    let feet_yaw = crate::state::heading_of(end.rot(Part::LAnkle));
    let body_yaw = crate::state::heading_of(end.rot(Part::Pelvis));
    assert!(
        crate::angle::wrap_angle(feet_yaw - body_yaw).abs() < 0.1,
        "feet {feet_yaw} body {body_yaw}"
    );
}

#[test]
fn rendered_bvh_reads_back_with_our_reader() {
    let spec = Spec {
        motion: Motion::Walk,
        speed: 1.4,
        seconds: Some(3.0),
        ..Spec::default()
    };
    let r = render::render(reference_body(1.75), &spec).expect("walks");
    let text = r.clip().to_bvh();
    let clip = crate::bvh::Clip::parse(text.as_bytes(), crate::bvh::Units::Auto).expect("reads");
    assert_eq!(clip.frame_count(), r.poses.len());
    let tr = clip.root_trajectory();
    // 3 s from standing at 1.5 m/s² to 1.4 m/s: about 3.55 m.
    let d = tr.last().expect("frames").1.z - tr[0].1.z;
    assert!((3.3..3.8).contains(&d), "travelled {d}");
    assert!(tr.iter().all(|t| t.2.abs() < 0.2), "heading stays ahead");
    for f in [0, 50, 170] {
        let w = r.rig.world(&r.poses[f]);
        let got = clip.joint_world_positions(f);
        for p in r.rig.parts() {
            let j = clip.joint(super::pose::part_name(p)).expect("joint");
            assert!((got[j] - w.pos(p)).length() < 2e-4, "frame {f} {p:?}");
        }
    }
}

#[test]
fn a_curving_walk_and_a_stop_keep_the_feet_planted() {
    let body = reference_body(1.75);
    let mut ch = super::Character::new(body).expect("character");
    let rig = ch.rig().clone();
    // A left-hand curve: 1.2 m/s turning 30°/s (a circle of 2.3 m radius),
    // the velocity following the heading.
    ch.turn(30f32.to_radians()).expect("turn");
    let mut worlds = Vec::new();
    for f in 0..(12 * 60) {
        let h = ch.locomotion().heading;
        let v = if f < 8 * 60 { 1.2 } else { 0.0 };
        if f == 8 * 60 {
            ch.turn(0.0).expect("stop turning");
        }
        ch.walk(crate::state::yaw_quat(h) * Vec3::Z * v)
            .expect("walk");
        let p = ch.advance(1.0 / 60.0);
        worlds.push(rig.world(&p));
    }
    let m = super::measure::feet(&rig, &worlds, 1.0 / 60.0);
    assert!(m.foot_slide_mm_max <= 2.0, "slide {}", m.foot_slide_mm_max);
    assert!(m.foot_below_floor_mm_max <= 1.0);
    // Stopped and settled: both feet under the hips, facing ahead.
    assert!(ch.locomotion().settled(&rig), "not settled after stopping");
    let w = worlds.last().expect("frames");
    let heading = ch.locomotion().heading;
    for ankle in [Part::LAnkle, Part::RAnkle] {
        let yaw = crate::state::heading_of(w.rot(ankle));
        assert!(crate::angle::wrap_angle(yaw - heading).abs() < 0.06);
    }
    // It went round: 8 s at 30°/s is 240°.
    assert!(
        (heading.to_degrees() - 240.0).abs() < 2.0,
        "{}",
        heading.to_degrees()
    );
}

#[test]
fn tracking_a_drones_path_keeps_the_feet_planted() {
    // A drone's prediction: a circle of 3 m radius at 1.2 m/s, then a
    // straight line, then standing, fed frame by frame.
    let mut ch = super::Character::new(reference_body(1.75)).expect("character");
    let rig = ch.rig().clone();
    let dt = 1.0 / 60.0;
    let (r, v) = (3.0f32, 1.2f32);
    let w_rate = v / r;
    let mut worlds = Vec::new();
    let mut pelvis_off = 0.0f32;
    for f in 0..(12 * 60) {
        let t = f as f32 * dt;
        let (root, heading, vel, rate) = if t < 8.0 {
            let a = w_rate * t;
            // Counter-clockwise seen from above, heading along the tangent.
            let root = Vec3::new(r - r * a.cos(), 0.0, r * a.sin());
            let vel = Vec3::new(v * a.sin(), 0.0, v * a.cos());
            (root, a, vel, w_rate)
        } else {
            let a = w_rate * 8.0;
            let start = Vec3::new(r - r * a.cos(), 0.0, r * a.sin());
            let dir = Vec3::new(a.sin(), 0.0, a.cos());
            let moving = t < 10.0;
            let along = v * (t.min(10.0) - 8.0);
            (
                start + dir * along,
                a,
                if moving { dir * v } else { Vec3::ZERO },
                0.0,
            )
        };
        let p = ch.track(root, heading, vel, rate, dt);
        let w = rig.world(&p);
        pelvis_off = pelvis_off.max((w.pos(Part::Pelvis) - root).with_y(0.0).length());
        worlds.push(w);
    }
    let m = super::measure::feet(&rig, &worlds, dt);
    assert!(m.foot_slide_mm_max <= 2.0, "slide {}", m.foot_slide_mm_max);
    assert!(m.foot_below_floor_mm_max <= 1.0);
    assert!(m.steps > 10, "{} steps", m.steps);
    // The body is where the drone is (the pelvis over the root, give or
    // take its rest offset and sway).
    assert!(pelvis_off < 0.06, "pelvis {pelvis_off} m off the drone");
    assert!(
        ch.locomotion().settled(&rig),
        "settles once the drone stops"
    );
}

#[test]
fn a_drones_stride_clock_sets_the_feet_in_step() {
    // Walking +Z at 1.3 m/s, the drone's gait saying a stride of 1.2 s
    // (not the gait relation's) whose phase zero, the left foot passing
    // the right, falls at t = 0.3 s + k·1.2 s.
    let mut ch = super::Character::new(reference_body(1.75)).expect("character");
    let rig = ch.rig().clone();
    let dt = 1.0 / 60.0;
    let (v, period) = (1.3f32, 1.2f32);
    let mut worlds = Vec::new();
    let (mut checked, mut in_step) = (0, 0);
    for f in 0..(8 * 60) {
        let t = f as f32 * dt;
        let phase = ((t - 0.3) / period).rem_euclid(1.0);
        ch.set_stride_clock(Some((period, phase)));
        let root = Vec3::new(0.0, 0.0, v * t);
        let p = ch.track(root, 0.0, Vec3::Z * v, 0.0, dt);
        worlds.push(rig.world(&p));
        let loco = ch.locomotion();
        let (left, right) = (loco.foot(Side::Left), loco.foot(Side::Right));
        // After two seconds to fall in step: the left foot swings round
        // phase zero and stands half a stride later; the right the other
        // way round.
        let near = |c: f32| (phase - c + 0.5).rem_euclid(1.0) - 0.5;
        if t > 2.0 && near(0.0).abs() < 0.05 {
            checked += 1;
            in_step += usize::from(!left.planted && right.planted);
        }
        if t > 2.0 && near(0.5).abs() < 0.05 {
            checked += 1;
            in_step += usize::from(left.planted && !right.planted);
        }
    }
    assert!(checked > 20, "{checked}");
    assert_eq!(in_step, checked, "{in_step} of {checked} frames in step");
    let m = super::measure::feet(&rig, &worlds, dt);
    assert!(m.foot_slide_mm_max <= 2.0, "slide {}", m.foot_slide_mm_max);
}
