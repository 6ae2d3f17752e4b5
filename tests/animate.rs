//! `livingspace animate` end to end: the binary renders a motion to BVH,
//! our reader reads the file back, and the printed measurements hold.

use std::process::Command;

use world::bvh::{Clip, Units};

const BIN: &str = env!("CARGO_BIN_EXE_livingspace");

fn animate(args: &[&str]) -> (std::process::Output, tempfile::TempDir) {
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path().join("out.bvh");
    let mut all: Vec<&str> = vec!["animate", "--out", out.to_str().expect("utf-8 path")];
    all.extend_from_slice(args);
    let o = Command::new(BIN)
        .args(&all)
        .output()
        .expect("the binary runs");
    (o, dir)
}

fn json(o: &std::process::Output) -> serde_json::Value {
    assert!(
        o.status.success(),
        "animate failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_slice(&o.stdout).expect("JSON on stdout")
}

#[test]
fn walk_renders_a_bvh_our_reader_reads_and_measures_it() {
    let (o, dir) = animate(&[
        "--motion",
        "walk",
        "--speed",
        "1.4",
        "--seconds",
        "10",
        "--json",
    ]);
    let m = json(&o);
    assert!(
        m["foot_slide_mm_max"].as_f64().expect("slide") <= 2.0,
        "{m}"
    );
    assert!(
        m["foot_below_floor_mm_max"].as_f64().expect("floor") <= 1.0,
        "{m}"
    );
    let step = m["step_length_m"].as_f64().expect("step");
    let cadence = m["cadence_steps_per_min"].as_f64().expect("cadence");
    // The default avatar: leg 0.93 m, so about 0.73 m at 115/min.
    assert!((step - 0.732).abs() < 0.11, "{step}");
    assert!((cadence - 114.8).abs() < 17.0, "{cadence}");
    let clip = Clip::load(&dir.path().join("out.bvh"), Units::Auto).expect("our reader reads it");
    assert_eq!(clip.frame_count(), 600);
    let tr = clip.root_trajectory();
    let travelled = tr[tr.len() - 1].1.z - tr[0].1.z;
    // 10 s at 1.4 m/s less the start (0.93 s accelerating at 1.5 m/s²).
    assert!((13.0..13.7).contains(&travelled), "travelled {travelled} m");
}

#[test]
fn press_point_and_sit_report_their_errors() {
    let (o, _d) = animate(&["--motion", "press", "--target", "-0.15,1.45,0.4", "--json"]);
    let m = json(&o);
    assert!(m["target_error_m"].as_f64().expect("error") <= 0.01, "{m}");
    let (o, _d) = animate(&["--motion", "point", "--target", "-2,2.5,3", "--json"]);
    let m = json(&o);
    assert!(m["target_error_m"].as_f64().expect("error") <= 0.01, "{m}");
    let (o, _d) = animate(&["--motion", "sit", "--seat-height", "0.5", "--json"]);
    let m = json(&o);
    assert!(
        m["pelvis_seat_error_m"].as_f64().expect("error") <= 0.02,
        "{m}"
    );
    for motion in ["turn", "stand", "wave", "nod", "look"] {
        let (o, d) = animate(&["--motion", motion, "--json"]);
        let m = json(&o);
        assert!(
            m["foot_slide_mm_max"].as_f64().expect("slide") <= 2.0,
            "{motion}: {m}"
        );
        Clip::load(&d.path().join("out.bvh"), Units::Auto).expect("reads");
    }
}

#[test]
fn bad_arguments_get_clear_errors() {
    for (args, want) in [
        (vec!["--motion", "dance"], "unknown motion"),
        (vec!["--motion", "walk", "--speed", "nan"], "--speed"),
        (vec!["--motion", "walk", "--speed", "40"], "--speed"),
        (vec!["--motion", "press", "--target", "1,2"], "X,Y,Z"),
        (
            vec!["--motion", "sit", "--seat-height", "3"],
            "--seat-height",
        ),
        (vec!["--motion", "walk", "--seconds", "-1"], "--seconds"),
    ] {
        let (o, _d) = animate(&args);
        assert!(!o.status.success(), "{args:?} succeeded");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(want), "{args:?}: {err}");
    }
}

#[test]
fn every_shared_avatar_walks_from_its_file() {
    for rel in ["hanim_vrml/NancyPrototypes.wrl", "hanim_x3d/BoxMan.x3d"] {
        let Some(path) = world::testdata::require(rel) else {
            continue;
        };
        let p = path.to_str().expect("utf-8 path");
        let (o, _d) = animate(&[
            "--avatar", p, "--motion", "walk", "--speed", "1.0", "--json",
        ]);
        let m = json(&o);
        assert!(
            m["foot_slide_mm_max"].as_f64().expect("slide") <= 2.0,
            "{rel}: {m}"
        );
        assert!(m["step_length_m"].as_f64().is_some(), "{rel}: {m}");
    }
    let dir = tempfile::tempdir().expect("temp dir");
    let bad = dir.path().join("bad.wrl");
    std::fs::write(&bad, b"#VRML V2.0 utf8\nTransform { children [ ] }\n").expect("write");
    let (o, _d) = animate(&["--avatar", bad.to_str().expect("utf-8"), "--motion", "walk"]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("cannot load the avatar"), "{err}");
}
