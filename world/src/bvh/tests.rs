use super::*;
use crate::testdata;

fn load(name: &str) -> Option<Clip> {
    let path = testdata::require(&format!("bvh/{name}"))?;
    Some(Clip::load(&path, Units::Auto).unwrap_or_else(|e| panic!("{name}: {e}")))
}

/// Horizontal distance travelled by the trajectory, metres.
fn travel(c: &Clip) -> f32 {
    let tr = c.root_trajectory();
    let a = tr[0].1;
    let b = tr[tr.len() - 1].1;
    Vec3::new(b.x - a.x, 0.0, b.z - a.z).length()
}

#[test]
fn reads_the_cmu_walk_in_metres() {
    let Some(c) = load("cmu_02_01_walk.bvh") else {
        return;
    };
    assert_eq!(c.frame_count(), 343);
    assert_eq!(c.joints().len(), 31);
    assert!((c.metres_per_unit() - 0.056444).abs() < 1e-5);
    assert_eq!(c.trajectory_joint(), 0);
    let (l, r) = c.hips().expect("hips");
    assert_eq!(c.joints()[l].name, "LeftUpLeg");
    assert_eq!(c.joints()[r].name, "RightUpLeg");
    // About 3.6 m at about 1.25 m/s (MANIFEST.md).
    let d = travel(&c);
    let secs = (c.frame_count() - 1) as f32 * c.frame_time();
    assert!((3.2..4.0).contains(&d), "travel {d}");
    assert!((1.0..1.5).contains(&(d / secs)), "speed {}", d / secs);
    // The pelvis stands about a leg above the floor; the feet touch it.
    let tr = c.root_trajectory();
    assert!(
        (0.8..1.1).contains(&tr[0].1.y),
        "pelvis height {}",
        tr[0].1.y
    );
    let foot = c.joint("LeftFoot").expect("LeftFoot");
    // Walking straight: heading agrees with the direction of travel.
    for a in (0..tr.len() - 60).step_by(60) {
        let d = tr[a + 60].1 - tr[a].1;
        let err = wrap_angle(d.x.atan2(d.z) - tr[a].2).to_degrees();
        assert!(err.abs() < 20.0, "heading vs travel {err}° at frame {a}");
    }
    let lowest = (0..c.frame_count())
        .map(|f| c.joint_world_positions(f)[foot].y)
        .fold(f32::MAX, f32::min);
    assert!((-0.05..0.15).contains(&lowest), "ankle low point {lowest}");
}

#[test]
fn bandai_trajectory_is_on_hips_in_centimetres() {
    let Some(c) = load("bandai_dataset-2_walk-turn-left_normal_001.bvh") else {
        return;
    };
    assert_eq!(c.joints().len(), 22);
    assert!(c.joints().iter().all(|j| j.channels.len() == 6));
    assert_eq!(c.joints()[c.trajectory_joint()].name, "Hips");
    assert!((c.metres_per_unit() - 0.01).abs() < 1e-7);
    // Spine's position channels equal its offset: replacing, not adding,
    // keeps the spine one spine-length from the hips.
    let p = c.joint_world_positions(0);
    let spine = c.joint("Spine").expect("Spine");
    let hips = c.joint("Hips").expect("Hips");
    assert!(((p[spine] - p[hips]).length() - 0.157357).abs() < 1e-3);
    // MANIFEST.md calls this a 180° U-turn; the clip itself walks along +X
    // and ends walking along −Z, a left turn of about 100°. The heading
    // must agree with the direction of travel at both ends.
    let tr = c.root_trajectory();
    let turn = (tr[tr.len() - 1].2 - tr[0].2).to_degrees();
    assert!((80.0..120.0).contains(&turn), "turned {turn}°");
    for (a, b) in [(0, 15), (tr.len() - 16, tr.len() - 1)] {
        let d = tr[b].1 - tr[a].1;
        let travel = d.x.atan2(d.z);
        let err = wrap_angle(travel - tr[a].2).to_degrees();
        assert!(err.abs() < 25.0, "heading vs travel {err}° at frame {a}");
    }
    // Upright: the head is above the hips in every frame.
    let head = c.joint("Head").expect("Head");
    for f in 0..c.frame_count() {
        let p = c.joint_world_positions(f);
        assert!(p[head].y > p[hips].y + 0.3, "frame {f}");
    }
}

#[test]
fn every_shared_file_reads_with_upright_plausible_units() {
    let Some(files) = testdata::files("bvh", &[".bvh"]) else {
        return;
    };
    for path in files {
        let c =
            Clip::load(&path, Units::Auto).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let tr = c.root_trajectory();
        let mut ys: Vec<f32> = tr.iter().map(|t| t.1.y).collect();
        ys.sort_by(f32::total_cmp);
        let y = ys[ys.len() / 2];
        assert!(
            (0.7..1.2).contains(&y),
            "{}: pelvis height {y}",
            path.display()
        );
        assert!(c.hips().is_some(), "{}: no hips found", path.display());
        // The feet reach the floor (within 10 cm) and never go far below it.
        let (l, _) = c.hips().expect("hips");
        let lowest = (0..c.frame_count())
            .flat_map(|f| c.joint_world_positions(f).into_iter().skip(l))
            .map(|p| p.y)
            .fold(f32::MAX, f32::min);
        assert!(
            (-0.05..0.1).contains(&lowest),
            "{}: lowest joint {lowest}",
            path.display()
        );
        let odd = path.ends_with("cmu_102_01_right_wide_turn.bvh");
        assert_eq!(
            !c.warnings().is_empty(),
            odd,
            "{}: {:?}",
            path.display(),
            c.warnings()
        );
    }
}

#[test]
fn the_131_walk_turns_about_88_degrees() {
    let Some(c) = load("cmu_131_01_start_walk_stop.bvh") else {
        return;
    };
    let tr = c.root_trajectory();
    let hi = tr.iter().map(|t| t.2).fold(f32::MIN, f32::max).to_degrees();
    assert!((75.0..115.0).contains(&hi), "yaw swings to {hi}°");
}

/// Every shared clip's hips turn smoothly from the first frame on: no
/// frame snaps the facing round (CMU 102_01 opens with a rest pose, which
/// the reader skips).
#[test]
fn no_clip_starts_with_a_snap_of_the_facing() {
    let Some(files) = testdata::files("bvh", &[".bvh"]) else {
        return;
    };
    for path in files {
        let name = path.display().to_string();
        let c = Clip::load(&path, Units::Auto).unwrap_or_else(|e| panic!("{name}: {e}"));
        let tr = c.root_trajectory();
        let dt = c.frame_time();
        let worst = tr
            .windows(2)
            .map(|w| wrap_angle(w[1].2 - w[0].2).abs().to_degrees() / dt)
            .fold(0.0f32, f32::max);
        // A person turns at a few hundred degrees a second at most.
        assert!(worst < 720.0, "{name}: the facing turns at {worst:.0}°/s");
        if name.contains("102_01") {
            assert!(
                c.warnings().iter().any(|w| w.contains("rest pose")),
                "{name}: {:?}",
                c.warnings()
            );
        }
    }
}

const REST_THEN_MOTION: &str = "HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 0\n  \
    CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n  \
    JOINT Knee\n  {\n    OFFSET 0 -45 0\n    CHANNELS 3 Zrotation Xrotation Yrotation\n    \
    End Site\n    {\n      OFFSET 0 -45 0\n    }\n  }\n}\nMOTION\nFrames: 4\n\
    Frame Time: 0.0333333\n";

#[test]
fn a_leading_rest_pose_is_skipped_and_a_still_clip_is_kept() {
    let moving = format!(
        "{REST_THEN_MOTION}1 95 2 0 0 0 0 0 0\n1 95 2 0 0 80 5 0 0\n\
         1 95 3 0 0 79 6 0 0\n1 95 4 0 0 78 7 0 0\n"
    );
    let c = Clip::parse(moving.as_bytes(), Units::Centimetres).unwrap();
    assert_eq!(c.frame_count(), 3, "{:?}", c.warnings());
    assert!(c.warnings().iter().any(|w| w.contains("rest pose")));
    let first = c.root_trajectory()[0].2.to_degrees();
    assert!((first - 80.0).abs() < 1.0, "starts facing {first}°");
    // A clip that stands in its rest pose throughout is a clip, not a quirk.
    let still = format!("{REST_THEN_MOTION}{}", "1 95 2 0 0 0 0 0 0\n".repeat(4));
    let c = Clip::parse(still.as_bytes(), Units::Centimetres).unwrap();
    assert_eq!(c.frame_count(), 4);
    assert!(c.warnings().is_empty(), "{:?}", c.warnings());
}

#[test]
fn write_then_read_round_trips() {
    let mut b = ClipBuilder::new(1.0 / 30.0);
    let root = b.joint("Pelvis", None, Vec3::ZERO, None);
    let back = b.joint("Back", Some(root), Vec3::new(0.0, 0.2, 0.0), None);
    let hip = b.joint("LHip", Some(root), Vec3::new(0.1, -0.05, 0.0), None);
    let _neck = b.joint(
        "Neck",
        Some(back),
        Vec3::new(0.0, 0.3, 0.0),
        Some(Vec3::Y * 0.2),
    );
    let _knee = b.joint(
        "LKnee",
        Some(hip),
        Vec3::new(0.0, -0.45, 0.0),
        Some(Vec3::Y * -0.4),
    );
    for f in 0..10 {
        let a = f as f32 * 0.1;
        b.frame(
            Vec3::new(a, 0.95, 0.0),
            &[
                Quat::from_rotation_y(a),
                Quat::from_rotation_x(a),
                Quat::from_rotation_z(-a),
                Quat::from_euler(EulerRot::XYZ, a, 0.3, -0.2),
                Quat::from_rotation_x(-a),
            ],
        );
    }
    let made = b.build();
    let text = made.to_bvh();
    let read = Clip::parse(text.as_bytes(), Units::Metres).expect("reads back");
    assert_eq!(read.frame_count(), 10);
    for f in 0..10 {
        let a = made.joint_world_positions(f);
        let b = read.joint_world_positions(f);
        for (j, pa) in a.iter().enumerate() {
            let name = &made.joints()[j].name;
            let k = read.joint(name).expect("same joints");
            assert!((*pa - b[k]).length() < 1e-4, "frame {f} joint {name}");
        }
    }
    // Auto units on a file in metres picks metres.
    let auto = Clip::parse(text.as_bytes(), Units::Auto).expect("reads back");
    assert!((auto.metres_per_unit() - 1.0).abs() < 1e-9);
}

#[test]
fn hostile_input_gives_errors_not_panics() {
    let good = "HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\nCHANNELS 3 Xposition Yposition Zposition\n\
                End Site\n{\nOFFSET 0 1 0\n}\n}\nMOTION\nFrames: 2\nFrame Time: 0.1\n0 1 2\n3 4 5\n";
    let c = Clip::parse(good.as_bytes(), Units::Metres).expect("minimal file");
    assert_eq!(c.joints().len(), 1);
    assert_eq!(c.joint_world_positions(1)[0], Vec3::new(3.0, 4.0, 5.0));
    assert_eq!(c.end_site_world(1, 0), Some(Vec3::new(3.0, 5.0, 5.0)));
    let cases: Vec<(String, &str)> = vec![
        (String::new(), "empty"),
        ("\u{1}\u{2}garbage".into(), "not a BVH"),
        ("HIERARCHY\nROOT a\n{\nOFFSET 0 0".into(), "truncated"),
        (good.replace("Frames: 2", "Frames: 4000000000"), "more than"),
        (good.replace("Frames: 2", "Frames: 3"), "truncated"),
        (good.replace("Frames: 2", "Frames: 1"), "more values"),
        (good.replace("3 4 5", "3 nan 5"), "not finite"),
        (good.replace("3 4 5", "3 inf 5"), "not finite"),
        (good.replace("3 4 5", "3 x 5"), "expected a number"),
        (good.replace("CHANNELS 3", "CHANNELS 60"), "0 to 6 channels"),
        (good.replace("Zposition", "Qrotation"), "unknown channel"),
        (good.replace("Zposition", "Xposition"), "twice"),
        (good.replace("Frame Time: 0.1", "Frame Time: 0"), "positive"),
        (
            good.replace("OFFSET 0 0 0", "OFFSET 0 0 1e39"),
            "not finite",
        ),
        (good.replace("ROOT a", "ROOT"), "name"),
    ];
    for (text, want) in cases {
        let e = Clip::parse(text.as_bytes(), Units::Auto).expect_err(want);
        assert!(e.to_string().contains(want), "{want}: got {e}");
    }
    let e = Clip::parse(&[0xff, 0xfe, 0x00], Units::Auto).expect_err("binary");
    assert!(matches!(e, BvhError::NotText { .. }), "{e}");
    let deep = format!(
        "HIERARCHY\nROOT a\n{}",
        "{\nOFFSET 0 0 0\nCHANNELS 0\nJOINT b\n".repeat(2000)
    );
    let e = Clip::parse(deep.as_bytes(), Units::Auto).expect_err("deep");
    assert!(matches!(e, BvhError::TooManyJoints { .. }), "{e}");
    let big = vec![b' '; MAX_BYTES + 1];
    assert!(matches!(
        Clip::parse(&big, Units::Auto),
        Err(BvhError::TooLarge { .. })
    ));
}
