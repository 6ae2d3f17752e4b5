//! The must-show checks of the gestures, sitting and layering (press,
//! point, sit, look, wave, refusals), on the bodies of `tests::bodies`.

use glam::Vec3;

use super::reference::reference_body;
use super::render::{self, Motion, Spec};
use super::tests::bodies;
use crate::body::Part;

#[test]
fn press_reaches_and_point_aims_within_a_centimetre() {
    for (name, body) in bodies() {
        let rig = super::Rig::new(body.clone()).expect("rig");
        let sh = rig.rest(Part::RShoulder);
        let m = rig.measures;
        let arm = m.upper_arm + m.forearm;
        // Reachable presses in front, to the side and low; points far off.
        let presses = [
            sh + Vec3::new(0.0, 0.0, 0.7 * arm),
            sh + Vec3::new(-0.3 * arm, 0.2, 0.5 * arm),
            sh + Vec3::new(0.1, -0.3 * arm, 0.5 * arm),
        ];
        for target in presses {
            let spec = Spec {
                motion: Motion::Press,
                target: Some(target),
                ..Spec::default()
            };
            let r = render::render(body.clone(), &spec).expect("press");
            let e = r.measurements.target_error_m.expect("error");
            eprintln!("{name}: press {target} error {:.4} m", e);
            assert!(e <= 0.01, "{name}: press {target} missed by {e} m");
            assert!(
                r.measurements.notes.is_empty(),
                "{:?}",
                r.measurements.notes
            );
            assert!(r.measurements.foot_slide_mm_max <= 2.0);
            // The palm lies against the wall (which faces −Z).
            let w = r.rig.world(r.poses.last().expect("poses"));
            let side = if target.x > 0.0 {
                crate::body::Side::Left
            } else {
                crate::body::Side::Right
            };
            let (_, n) = super::gesture::palm(&r.rig, &w, side);
            assert!(n.dot(Vec3::Z) > 0.99, "{name}: palm normal {n}");
        }
        for target in [
            Vec3::new(-1.0, 2.0, 3.0),
            Vec3::new(1.5, 0.5, 2.0),
            Vec3::new(0.0, 1.2, 4.0),
            Vec3::new(-3.0, 1.0, 0.5),
        ] {
            let spec = Spec {
                motion: Motion::Point,
                target: Some(target),
                ..Spec::default()
            };
            let r = render::render(body.clone(), &spec).expect("point");
            let e = r.measurements.target_error_m.expect("error");
            eprintln!("{name}: point {target} beam misses by {:.5} m", e);
            assert!(e <= 0.01, "{name}: beam misses {target} by {e} m");
        }
    }
}

/// Every avatar (the data's VRM and glTF files among them) presses a
/// target at three quarters of its arm's reach, ahead of each shoulder,
/// within a centimetre, and sits on the default chair (seat 0.45 m) with
/// its pelvis on the seat within a centimetre.
#[test]
fn every_avatar_presses_at_three_quarter_reach_and_sits_on_the_default_chair() {
    for (name, body) in bodies() {
        let rig = super::Rig::new(body.clone()).expect("rig");
        let m = rig.measures;
        let reach = 0.75 * (m.upper_arm + m.forearm);
        for sh in [Part::LShoulder, Part::RShoulder] {
            let target = rig.rest(sh) + Vec3::new(0.0, 0.0, reach);
            let spec = Spec {
                motion: Motion::Press,
                target: Some(target),
                ..Spec::default()
            };
            let r = render::render(body.clone(), &spec).expect("press");
            let e = r.measurements.target_error_m.expect("error");
            eprintln!("{name}: press at 3/4 reach ({reach:.3} m) ahead of {sh:?}: {e:.4} m off");
            assert!(e <= 0.01, "{name}: press {target} missed by {e} m");
        }
        let r = render::render(
            body.clone(),
            &Spec {
                motion: Motion::Sit,
                ..Spec::default()
            },
        )
        .expect("sits");
        let e = r.measurements.pelvis_seat_error_m.expect("seat error");
        eprintln!("{name}: default chair: pelvis {e:.4} m off the seat");
        assert!(
            e <= 0.01,
            "{name}: pelvis {e} m off the default chair's seat"
        );
        assert!(r.measurements.foot_below_floor_mm_max <= 1.0);
    }
}

#[test]
fn an_unreachable_press_reaches_toward_it_and_says_so() {
    let spec = Spec {
        motion: Motion::Press,
        target: Some(Vec3::new(0.0, 1.3, 2.0)),
        ..Spec::default()
    };
    let r = render::render(reference_body(1.75), &spec).expect("press");
    assert!(!r.measurements.notes.is_empty());
    let e = r.measurements.target_error_m.expect("error");
    assert!(e > 0.5 && e.is_finite(), "{e}");
}

#[test]
fn sitting_lands_the_pelvis_on_seats_from_40_to_55_cm() {
    for (name, body) in bodies() {
        // A seat above three quarters of the leg is a stool for this body
        // (RiggedFigure's legs are 0.61 m, its knees at 0.35 m): not tried.
        let leg = body.measures().leg_length;
        for seat in [0.40f32, 0.45, 0.50, 0.55] {
            if seat > 0.75 * leg {
                eprintln!("{name}: seat {seat} is over 3/4 of its {leg:.3} m leg: not tried");
                continue;
            }
            for arms in [false, true] {
                let spec = Spec {
                    motion: Motion::Sit,
                    seat_height: seat,
                    chair_arms: arms,
                    ..Spec::default()
                };
                let r = render::render(body.clone(), &spec).expect("sits");
                let e = r.measurements.pelvis_seat_error_m.expect("seat error");
                eprintln!(
                    "{name}: seat {seat} arms {arms}: pelvis {e:.4} m off, slide {:.3} mm",
                    r.measurements.foot_slide_mm_max
                );
                assert!(e <= 0.02, "{name} seat {seat}: pelvis {e} m off the seat");
                assert!(r.measurements.foot_slide_mm_max <= 2.0);
                assert!(r.measurements.foot_below_floor_mm_max <= 1.0);
                let w = r.rig.world(r.poses.last().expect("poses"));
                // Facing away from the backrest, upright-ish.
                let fwd = w.rot(Part::UpperBack) * Vec3::Z;
                assert!(fwd.z > 0.9, "{name}: faces {fwd}");
                if !arms {
                    // Hands on the thighs, not through the seat.
                    for side in [crate::body::Side::Left, crate::body::Side::Right] {
                        let [hip, knee, _, _] = Part::leg(side);
                        let (palm, _) = super::gesture::palm(&r.rig, &w, side);
                        let thigh = w.pos(hip).lerp(w.pos(knee), 0.6);
                        assert!(
                            palm.y > seat && (palm - thigh).length() < 0.15,
                            "{name}: hand {palm}"
                        );
                    }
                }
                if arms {
                    let chair = crate::objects::Chair::office(seat, true);
                    for (i, side) in [crate::body::Side::Left, crate::body::Side::Right]
                        .into_iter()
                        .enumerate()
                    {
                        let (palm, _) = super::gesture::palm(&r.rig, &w, side);
                        let top = chair.arm_top_world(i).expect("arm");
                        assert!(
                            (palm - top).length() < 0.03,
                            "{name}: hand {palm} vs arm rest {top}"
                        );
                    }
                }
            }
        }
    }
}

#[test]
fn standing_up_returns_to_the_feet() {
    let body = reference_body(1.75);
    let spec = Spec {
        motion: Motion::Stand,
        ..Spec::default()
    };
    let r = render::render(body, &spec).expect("stands");
    assert!(r.measurements.foot_slide_mm_max <= 2.0);
    let w = r.rig.world(r.poses.last().expect("poses"));
    let rest_y = r.rig.rest(Part::Pelvis).y;
    assert!(
        (w.pos(Part::Pelvis).y - rest_y).abs() < 0.02,
        "pelvis at {}",
        w.pos(Part::Pelvis).y
    );
}

/// The highest and lowest any sole point goes, and its horizontal travel,
/// over a motion that should leave the feet alone (mm).
fn feet_still(r: &render::Rendered) -> (f32, f32, f32) {
    let first = r.rig.world(&r.poses[0]);
    let mut hi = 0.0f32;
    let mut lo = 0.0f32;
    let mut travel = 0.0f32;
    for p in &r.poses {
        let w = r.rig.world(p);
        for side in [crate::body::Side::Left, crate::body::Side::Right] {
            let a = r.rig.sole_points(&first, side);
            for (k, s) in r.rig.sole_points(&w, side).into_iter().enumerate() {
                hi = hi.max(s.y * 1000.0);
                lo = lo.min(s.y * 1000.0);
                travel = travel.max((s - a[k]).with_y(0.0).length() * 1000.0);
            }
        }
    }
    (hi, lo, travel)
}

#[test]
fn looking_up_and_down_40_degrees_keeps_both_feet_on_the_floor() {
    for (name, body) in bodies() {
        for pitch in [40.0f32, -40.0] {
            let mut ch = super::Character::new(body.clone()).expect("character");
            ch.look(0.0, pitch.to_radians()).expect("look");
            let rig = ch.rig().clone();
            let poses: Vec<_> = (0..120).map(|_| ch.advance(1.0 / 60.0)).collect();
            let r = render::Rendered {
                rig,
                poses,
                measurements: Default::default(),
            };
            let (hi, lo, travel) = feet_still(&r);
            assert!(
                hi <= 1.0 && lo >= -1.0 && travel <= 1.0,
                "{name} pitch {pitch}: {hi} {lo} {travel}"
            );
            // The head really turned: the face points up or down by about
            // the asked angle.
            let w = r.rig.world(r.poses.last().expect("poses"));
            let face = w.rot(Part::Head) * Vec3::Z;
            let got = face.y.asin().to_degrees();
            assert!(
                (got - pitch).abs() < 2.0,
                "{name}: face pitched {got}° for {pitch}°"
            );
        }
    }
}

#[test]
fn a_wave_begun_walking_goes_on_after_the_walk_stops() {
    let mut ch = super::Character::new(reference_body(1.75)).expect("character");
    ch.walk(Vec3::Z * 1.2).expect("walk");
    for _ in 0..120 {
        ch.advance(1.0 / 60.0);
    }
    ch.wave().expect("wave");
    for _ in 0..30 {
        ch.advance(1.0 / 60.0);
    }
    ch.walk(Vec3::ZERO).expect("stop");
    // Stopped within about two seconds; the wave (3 s) is still going.
    for _ in 0..90 {
        ch.advance(1.0 / 60.0);
    }
    assert!(ch.gesturing(), "the wave ended with the walk");
    let w = ch.world();
    assert!(
        w.pos(Part::RWrist).y > w.pos(Part::RShoulder).y,
        "the hand is up"
    );
    for _ in 0..80 {
        ch.advance(1.0 / 60.0);
    }
    assert!(!ch.gesturing(), "the wave completes");
    let w = ch.world();
    assert!(
        w.pos(Part::RWrist).y < w.pos(Part::RElbow).y,
        "the arm is down again"
    );
}

#[test]
fn motions_the_body_cannot_do_are_refused_with_the_missing_parts() {
    use super::AnimError;
    let mut no_arms = reference_body(1.7);
    for p in [Part::LWrist, Part::RWrist, Part::LHandTip, Part::RHandTip] {
        no_arms.rest.remove(&p);
    }
    let mut ch = super::Character::new(no_arms).expect("character");
    for r in [ch.wave(), ch.point(Vec3::Z), ch.press(Vec3::Z, Vec3::NEG_Z)] {
        assert!(
            matches!(r, Err(AnimError::MissingLimb { ref missing, .. }) if missing.contains(&Part::RWrist) || missing.contains(&Part::LWrist)),
            "{r:?}"
        );
    }
    // It can still walk and nod.
    ch.walk(Vec3::Z).expect("walks");
    ch.nod().expect("nods");
    let mut no_legs = reference_body(1.7);
    for p in [
        Part::LKnee,
        Part::RKnee,
        Part::LAnkle,
        Part::RAnkle,
        Part::LToes,
        Part::RToes,
    ] {
        no_legs.rest.remove(&p);
    }
    let mut ch = super::Character::new(no_legs).expect("character");
    let e = ch.walk(Vec3::Z).expect_err("no legs");
    assert!(e.to_string().contains("LKnee"), "{e}");
    assert!(ch.turn(1.0).is_err());
    assert!(ch.sit(&crate::objects::Chair::office(0.45, false)).is_err());
    ch.wave().expect("waves");
    for _ in 0..200 {
        let p = ch.advance(1.0 / 60.0);
        assert!(p.root_pos.is_finite());
    }
    let mut headless = reference_body(1.7);
    headless.rest.remove(&Part::Neck);
    headless.rest.remove(&Part::Head);
    let mut ch = super::Character::new(headless).expect("character");
    assert!(ch.nod().is_err() && ch.look(0.1, 0.1).is_err());
    // Wild input is refused, not obeyed.
    let mut ch = super::Character::new(reference_body(1.7)).expect("character");
    assert!(ch.walk(Vec3::NAN).is_err());
    assert!(ch.look(3.0, 0.0).is_err());
    assert!(ch.press(Vec3::Z, Vec3::ZERO).is_err());
    assert!(ch.point(Vec3::INFINITY).is_err());
    assert!(
        ch.sit(&crate::objects::Chair::office(0.45, false)).is_err(),
        "not at the chair"
    );
    assert!(ch.stand_up().is_err());
}

#[test]
fn a_t_pose_body_presses_and_points_as_well() {
    // Arms held out sideways at rest, as some avatar files have them.
    let mut body = reference_body(1.75);
    for side in [crate::body::Side::Left, crate::body::Side::Right] {
        let [sh, el, wr, tip] = Part::arm(side);
        let s = body.rest[&sh];
        let out = Vec3::X * s.x.signum();
        body.rest.insert(el, s + out * 0.33);
        body.rest.insert(wr, s + out * 0.585);
        body.rest.insert(tip, s + out * 0.775);
    }
    let rig = super::Rig::new(body.clone()).expect("rig");
    let sh = rig.rest(Part::RShoulder);
    let spec = Spec {
        motion: Motion::Press,
        target: Some(sh + Vec3::new(0.0, 0.0, 0.45)),
        ..Spec::default()
    };
    let r = render::render(body.clone(), &spec).expect("press");
    assert!(r.measurements.target_error_m.expect("error") <= 0.01);
    // The palm faces the wall (its normal against the surface's).
    let w = r.rig.world(r.poses.last().expect("poses"));
    let (_, n) = super::gesture::palm(&r.rig, &w, crate::body::Side::Right);
    assert!(n.dot(Vec3::Z) > 0.99, "palm normal {n}");
    let spec = Spec {
        motion: Motion::Point,
        target: Some(Vec3::new(-1.0, 2.0, 3.0)),
        ..Spec::default()
    };
    let r = render::render(body, &spec).expect("point");
    assert!(r.measurements.target_error_m.expect("error") <= 0.01);
}

#[test]
fn layers_cross_fade_without_jumps() {
    // Walk, wave on the way, stop, point, press, release, nod and look:
    // no joint may jump — turn by more than 20° between two frames at 60
    // fps (the fastest fades swing an arm at about 800°/s) — nor the pelvis
    // by more than 5 cm.
    let mut ch = super::Character::new(reference_body(1.75)).expect("character");
    let dt = 1.0 / 60.0;
    let mut last: Option<super::Pose> = None;
    let mut worst = (0.0f32, 0.0f32);
    for f in 0..(14 * 60) {
        match f {
            0 => ch.walk(Vec3::Z * 1.3).expect("walk"),
            60 => ch.wave().expect("wave"),
            150 => ch.walk(Vec3::ZERO).expect("stop"),
            420 => ch.point(Vec3::new(-2.0, 2.0, 3.0)).expect("point"),
            510 => ch
                .press(Vec3::new(-0.2, 1.3, 0.75), Vec3::NEG_Z)
                .expect("press"),
            600 => ch.release(),
            620 => ch.nod().expect("nod"),
            650 => ch.look(0.6, 0.3).expect("look"),
            _ => {}
        }
        let p = ch.advance(dt);
        if let Some(q) = last {
            for i in 0..super::pose::PARTS {
                let a = p.local[i].angle_between(q.local[i]);
                if a > 0.2 {
                    eprintln!(
                        "frame {f}: {:?} turned {:.1}°",
                        Part::ALL[i],
                        a.to_degrees()
                    );
                }
                worst.0 = worst.0.max(a);
            }
            worst.0 = worst.0.max(p.root_rot.angle_between(q.root_rot));
            worst.1 = worst.1.max((p.root_pos - q.root_pos).length());
        }
        last = Some(p);
    }
    assert!(
        worst.0 < 20f32.to_radians(),
        "a joint turned {}° in a frame",
        worst.0.to_degrees()
    );
    assert!(worst.1 < 0.05, "the pelvis jumped {} m", worst.1);
}

#[test]
fn go_sit_walks_to_the_chair_turns_and_sits() {
    use crate::objects::Chair;
    let body = reference_body(1.75);
    for (start, heading) in [
        (Vec3::new(3.0, 0.0, 2.0), 2.0f32),
        (Vec3::new(-1.0, 0.0, -3.0), -0.5),
    ] {
        let mut ch = super::Character::new(body.clone()).expect("character");
        ch.place(start, heading);
        let mut chair = Chair::office(0.47, true);
        chair.position = Vec3::new(0.5, 0.0, 0.3);
        chair.orientation = glam::Quat::from_rotation_y(2.5);
        ch.go_sit(&chair).expect("go sit");
        let rig = ch.rig().clone();
        let mut worlds = Vec::new();
        let mut seated_at = None;
        for f in 0..(25 * 60) {
            let p = ch.advance(1.0 / 60.0);
            worlds.push(rig.world(&p));
            if seated_at.is_none() && ch.sitting().is_some_and(super::sit::Sitting::seated) {
                seated_at = Some(f as f32 / 60.0);
            }
        }
        let t = seated_at
            .unwrap_or_else(|| panic!("from {start}: never sat ({:?})", ch.locomotion().root));
        eprintln!("from {start}: seated after {t:.1} s");
        let m = super::measure::feet(&rig, &worlds, 1.0 / 60.0);
        assert!(m.foot_slide_mm_max <= 2.0, "slide {}", m.foot_slide_mm_max);
        assert!(m.foot_below_floor_mm_max <= 1.0);
        let w = worlds.last().expect("frames");
        let bones = w.pos(Part::Pelvis) + w.rot(Part::Pelvis) * super::sit::seat_bones(&rig);
        let e = (bones - chair.seat_top_world()).length();
        assert!(e <= 0.02, "seat bones {e} m off");
    }
}

mod hostile {
    use glam::Vec3;
    use proptest::prelude::*;

    use crate::anim::Character;
    use crate::anim::reference::reference_body;
    use crate::body::Part;
    use crate::objects::Chair;

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(48))]

        /// Odd bodies (parts missing, joints moved, bones of zero length)
        /// and any sequence of commands: refusals are fine, panics and
        /// non-finite poses are not.
        #[test]
        fn odd_bodies_and_commands_never_panic_or_go_non_finite(
            drop in prop::collection::vec(any::<bool>(), 21),
            jitter in prop::collection::vec(prop::array::uniform3(-0.3f32..0.3), 21),
            collapse in 0usize..6,
            cmds in prop::collection::vec((0u8..10, -3.0f32..3.0, -3.0f32..3.0), 1..8),
        ) {
            let mut body = reference_body(1.7);
            for (i, p) in Part::ALL.into_iter().enumerate().skip(1) {
                if drop[i] {
                    body.rest.remove(&p);
                } else if let Some(v) = body.rest.get_mut(&p) {
                    *v += Vec3::from_array(jitter[i]);
                }
            }
            // One limb bone of zero length.
            let c = [Part::LKnee, Part::RAnkle, Part::LElbow, Part::RWrist, Part::LAnkle, Part::RKnee][collapse];
            if let Some(parent) = body.parent(c) {
                let at = body.rest[&parent];
                if body.rest.contains_key(&c) {
                    body.rest.insert(c, at);
                }
            }
            let Ok(mut ch) = Character::new(body) else { return Ok(()); };
            for (k, a, b) in cmds {
                let _ = match k {
                    0 => ch.walk(Vec3::new(a, 0.0, b)),
                    1 => ch.turn(a),
                    2 => ch.wave(),
                    3 => ch.point(Vec3::new(a, 1.0 + b, 2.0)),
                    4 => ch.press(Vec3::new(a * 0.2, 1.2, 0.4), Vec3::new(0.0, b, -1.0)),
                    5 => ch.look(a * 0.4, b * 0.4),
                    6 => ch.nod(),
                    7 => ch.go_sit(&Chair::office(0.45, a > 0.0)),
                    8 => ch.stand_up(),
                    _ => { ch.release(); Ok(()) }
                };
                for _ in 0..40 {
                    let p = ch.advance(1.0 / 30.0);
                    prop_assert!(p.root_pos.is_finite() && p.root_rot.is_finite());
                    prop_assert!(p.local.iter().all(|q| q.is_finite()));
                }
            }
        }
    }
}

#[test]
fn look_at_turns_the_face_to_the_point() {
    let mut ch = super::Character::new(reference_body(1.75)).expect("character");
    ch.advance(1.0 / 60.0);
    let target = Vec3::new(1.5, 2.5, 2.0);
    ch.look_at(target).expect("look at");
    for _ in 0..90 {
        ch.advance(1.0 / 60.0);
    }
    let w = ch.world();
    let eye_up = ch.rig().measures.eye_height - ch.rig().rest(Part::Head).y;
    let eye = w.pos(Part::Head) + Vec3::Y * eye_up;
    let face = w.rot(Part::Head) * Vec3::Z;
    let want = (target - eye).normalize();
    // The look eases in; after 1.5 s it is within 3°. (The eye is taken
    // above the head joint, so the face aims from there.)
    assert!(
        face.angle_between(want) < 3f32.to_radians(),
        "face {face} want {want}"
    );
    assert!(ch.look_at(Vec3::NAN).is_err());
}

#[test]
fn a_body_is_busy_while_time_moves_a_gesture_and_idle_after() {
    let mut c = super::Character::new(reference_body(1.75)).expect("rig");
    let idle = |c: &mut super::Character| {
        for _ in 0..200 {
            c.track(Vec3::ZERO, 0.0, Vec3::new(0.0, 0.0, 1.0), 0.0, 1.0 / 30.0);
        }
        !c.busy()
    };
    assert!(!c.busy(), "a new body, walking nowhere");
    assert!(idle(&mut c), "walking alone is not busy");
    c.wave().expect("wave");
    assert!(c.busy());
    assert!(idle(&mut c), "the wave ends");
    c.nod().expect("nod");
    assert!(c.busy());
    assert!(idle(&mut c), "the nod ends");
    c.look(0.5, 0.0).expect("look");
    assert!(c.busy(), "the head turns");
    assert!(idle(&mut c), "and settles");
    c.point(Vec3::new(2.0, 1.5, 3.0)).expect("point");
    assert!(c.busy());
    assert!(!idle(&mut c), "a point is held");
    c.release();
    assert!(idle(&mut c), "until released");
}

#[test]
fn a_raised_hand_stays_above_the_head_walking_and_seated_until_lowered() {
    for (name, body) in bodies() {
        let mut ch = super::Character::new(body).expect("character");
        let above = |ch: &super::Character, what: &str| {
            let w = ch.world();
            let (wrist, head) = (w.pos(Part::RWrist), w.pos(Part::Head));
            assert!(
                wrist.y > head.y + 0.1,
                "{name}, {what}: wrist at {:.2} m, head at {:.2} m",
                wrist.y,
                head.y
            );
        };
        ch.raise_hand(true).expect("raise");
        assert!(ch.hand_raised());
        ch.walk(Vec3::Z * 1.2).expect("walk");
        // Up through a whole walk of two seconds, sampled every frame once
        // it is up.
        for i in 0..120 {
            ch.advance(1.0 / 60.0);
            if i >= 20 {
                above(&ch, "walking");
            }
        }
        ch.walk(Vec3::ZERO).expect("stop");
        for _ in 0..120 {
            ch.advance(1.0 / 60.0);
        }
        ch.go_sit(&crate::objects::Chair::office(0.45, false))
            .expect("sit");
        for _ in 0..900 {
            ch.advance(1.0 / 60.0);
            if ch.sitting().is_some_and(|s| s.seated()) {
                break;
            }
        }
        for _ in 0..60 {
            ch.advance(1.0 / 60.0);
        }
        assert!(ch.sitting().is_some(), "{name}: seated");
        above(&ch, "seated");
        ch.raise_hand(false).expect("lower");
        assert!(!ch.hand_raised());
        for _ in 0..60 {
            ch.advance(1.0 / 60.0);
        }
        let w = ch.world();
        assert!(
            w.pos(Part::RWrist).y < w.pos(Part::RShoulder).y,
            "{name}: the hand came down"
        );
    }
}
