//! Hands and feet by the skeleton's shape: every data avatar's hand tips
//! and balls of the feet where a hand and a foot are, and named joints
//! that are not replaced or estimated, with a warning and in the report.

use super::*;

/// Every avatar there is: the data files (H-Anim, VRM and glTF), the
/// default and its variants.
fn every_avatar() -> Vec<(String, Avatar)> {
    let mut out = vec![("default".to_string(), default_avatar())];
    for k in 0..4 {
        let a = parse(default_variant(k).as_bytes(), "bot").unwrap();
        out.push((format!("variant {k}"), a));
    }
    let mut files = Vec::new();
    for (dir, ext) in [
        ("hanim_vrml", &[".wrl", ".wrz", ".wrl.gz"][..]),
        ("hanim_x3d", &[".x3d"][..]),
        ("vrm", &[".vrm", ".glb"][..]),
    ] {
        let found = testdata::files(dir, ext).unwrap_or_default();
        if found.is_empty() {
            // `testdata::files` has said which directory is missing.
            continue;
        }
        files.extend(found);
    }
    for f in files {
        let a = load_file(&f).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
        out.push((f.display().to_string(), a));
    }
    out
}

#[test]
fn every_hand_tip_is_on_its_own_side_beyond_its_elbow_and_every_ball_ahead_of_its_ankle() {
    for (name, a) in every_avatar() {
        let r = &a.body.rest;
        for (left, shoulder, elbow, wrist, tip) in [
            (
                true,
                Part::LShoulder,
                Part::LElbow,
                Part::LWrist,
                Part::LHandTip,
            ),
            (
                false,
                Part::RShoulder,
                Part::RElbow,
                Part::RWrist,
                Part::RHandTip,
            ),
        ] {
            let (s, e, w, t) = (r[&shoulder], r[&elbow], r[&wrist], r[&tip]);
            assert!(
                (t.x > 0.0) == left && (t.x - r[&Part::Pelvis].x > 0.0) == left,
                "{name}: {tip:?} at {t} is not on its side"
            );
            assert!(
                (t - s).length() > (e - s).length(),
                "{name}: {tip:?} {t} is no farther from {shoulder:?} {s} than {elbow:?} {e}"
            );
            assert!((t - e).length() > (w - e).length(), "{name}: {tip:?} {t}");
            let hand = (t - w).length() / a.measures().standing_height;
            assert!((0.05..0.16).contains(&hand), "{name}: hand {hand} H");
        }
        for (ankle, toes) in [(Part::LAnkle, Part::LToes), (Part::RAnkle, Part::RToes)] {
            let (an, b) = (r[&ankle], r[&toes]);
            assert!(
                b.z > an.z + 0.03 && b.y < an.y && b.y > -0.03,
                "{name}: {toes:?} {b} is not ahead of {ankle:?} {an} near the floor"
            );
        }
    }
}

/// The test skeleton with `extra` inside its left wrist.
fn with_left_hand(extra: &str) -> Vec<u8> {
    let s = skeleton(Vec3::ZERO, false, false);
    let wrist = "<HAnimJoint name='l_wrist' center='0.19 0.88 0'/>";
    assert!(s.contains(wrist), "{s}");
    x3d(
        "",
        &s.replace(
            wrist,
            &format!("<HAnimJoint name='l_wrist' center='0.19 0.88 0'>{extra}</HAnimJoint>"),
        ),
    )
}

#[test]
fn a_hand_tip_longer_than_the_arm_gives_way_to_the_fingers_under_the_wrist() {
    // The named tip is 90 cm below the wrist; the unnamed finger joints
    // are where a hand is.
    let a = parse(
        &with_left_hand(
            "<HAnimJoint name='finger_a' center='0.19 0.80 0.01'>\
             <HAnimJoint name='finger_b' center='0.19 0.72 0.01'/></HAnimJoint>\
             <HAnimJoint name='l_middle3' center='0.19 -0.02 0'/>",
        ),
        "t",
    )
    .unwrap();
    assert_eq!(a.body.served_by[&Part::LHandTip], "finger_b");
    let t = a.body.rest[&Part::LHandTip];
    assert!((t.y - 0.72).abs() < 1e-4, "{t}");
    assert!(
        has_warning(&a, "left hand tip l_middle3") && has_warning(&a, "finger_b"),
        "{:?}",
        a.warnings
    );
    assert!(!a.estimated.contains_key(&Part::LHandTip));
}

#[test]
fn a_hand_tip_off_the_hand_is_estimated_from_the_forearm_and_reported() {
    // Above the head, and then on the other side of the body.
    for (tip, why) in [
        ("0.19 1.2 0", "no farther from the elbow"),
        ("-0.05 0.75 0", "other side"),
    ] {
        let a = parse(
            &with_left_hand(&format!("<HAnimJoint name='l_middle3' center='{tip}'/>")),
            "t",
        )
        .unwrap();
        assert!(
            has_warning(&a, "left hand tip l_middle3") && has_warning(&a, why),
            "{tip}: {:?}",
            a.warnings
        );
        assert!(!a.body.served_by.contains_key(&Part::LHandTip));
        let how = &a.estimated[&Part::LHandTip];
        assert!(how.contains("forearm"), "{how}");
        // Along the forearm, a hand's length below the wrist.
        let (w, t) = (a.body.rest[&Part::LWrist], a.body.rest[&Part::LHandTip]);
        let h = a.measures().standing_height;
        assert!(t.y < w.y && (t.x - w.x).abs() < 1e-3, "{t} {w}");
        assert!(((w - t).length() / h - 0.108).abs() < 0.02, "{t} {w} {h}");
        // `avatar inspect` lists the estimate.
        let report = Report::new("t.x3d", &a);
        let line = report
            .parts
            .iter()
            .find(|p| p.part == Part::LHandTip)
            .unwrap();
        assert!(line.joint.is_none() && line.estimated.as_deref() == Some(how.as_str()));
        assert!(report.to_string().contains("estimated along the forearm"));
    }
    // A tip where a hand is stays, without a word.
    let a = parse(
        &with_left_hand("<HAnimJoint name='l_middle3' center='0.19 0.72 0.01'/>"),
        "t",
    )
    .unwrap();
    assert_eq!(a.body.served_by[&Part::LHandTip], "l_middle3");
    assert!(a.warnings.is_empty(), "{:?}", a.warnings);
}

#[test]
fn toes_above_the_ankle_or_behind_it_are_estimated_with_a_warning() {
    let base = skeleton(Vec3::ZERO, false, false);
    let toes = "<HAnimJoint name='l_metatarsal' center='0.09 0.02 0.12'/>";
    assert!(base.contains(toes));
    for (bad, why) in [
        ("0.09 0.3 0.12", "not between the floor and the ankle"),
        ("0.09 0.02 -0.1", "not in front"),
    ] {
        let s = base.replace(
            toes,
            &format!("<HAnimJoint name='l_metatarsal' center='{bad}'/>"),
        );
        let a = parse(&x3d("", &s), "t").unwrap();
        assert!(
            has_warning(&a, "left ball of the foot l_metatarsal") && has_warning(&a, why),
            "{bad}: {:?}",
            a.warnings
        );
        let (an, b) = (a.body.rest[&Part::LAnkle], a.body.rest[&Part::LToes]);
        assert!(b.z > an.z + 0.05 && b.y < an.y, "{b} {an}");
        assert!(a.estimated.contains_key(&Part::LToes));
        assert_eq!(a.body.served_by[&Part::RToes], "r_metatarsal");
    }
}
