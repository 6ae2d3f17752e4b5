//! `livingspace avatar inspect` through the built binary, on the default
//! avatar, the real files in ../shared/data, a legless one and a bad one.

use std::process::Command;

const BIN: &str = env!("CARGO_BIN_EXE_livingspace");

fn inspect(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(BIN)
        .arg("avatar")
        .arg("inspect")
        .args(args)
        .output()
        .expect("the binary runs");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn inspect_prints_parts_lengths_eye_height_and_warnings() {
    let (ok, out, err) = inspect(&["default"]);
    assert!(ok, "{err}");
    for want in [
        "X3D XML",
        "level of articulation: 1",
        "LAnkle     l_talocrural",
        "standing height 1.750",
        "eye height: 1.635 m (from the eyeHeight= info string)",
        "can walk: yes",
        "warnings: none",
    ] {
        assert!(out.contains(want), "no {want:?} in:\n{out}");
    }
    let Some(boxman) = world::testdata::require("hanim_x3d/BoxMan.x3d") else {
        return;
    };
    let (ok, out, err) = inspect(&[boxman.to_str().unwrap()]);
    assert!(ok, "{err}");
    assert!(
        out.contains("RKnee      l_knee (DEF hanim_r_knee)"),
        "{out}"
    );
    assert!(out.contains("trusting the tree"), "{out}");
    assert!(out.contains("estimated from the head"), "{out}");
}

#[test]
fn inspect_json_for_every_data_file() {
    let mut files = world::testdata::files("hanim_vrml", &[".wrl"]).unwrap_or_default();
    files.extend(world::testdata::files("hanim_x3d", &[".x3d"]).unwrap_or_default());
    files.extend(world::testdata::files("vrm", &[".vrm", ".glb"]).unwrap_or_default());
    for f in files {
        let (ok, out, err) = inspect(&[f.to_str().unwrap(), "--json"]);
        assert!(ok, "{}: {err}", f.display());
        let v: serde_json::Value = serde_json::from_str(&out).expect("JSON");
        let h = v["measures"]["standing_height"].as_f64().unwrap();
        assert!((1.4..=2.1).contains(&h), "{}: {h}", f.display());
        assert_eq!(v["can_walk"], true);
        assert_eq!(v["parts"].as_array().unwrap().len(), 21);
        assert!(v["eye_source"].is_string() && v["warnings"].is_array());
        // Every part placed is served by a joint or listed as estimated.
        for part in v["parts"].as_array().unwrap() {
            if part["rest"].is_array() {
                assert!(
                    part["joint"].is_string() != part["estimated"].is_string(),
                    "{}: {part}",
                    f.display()
                );
            }
        }
    }
}

#[test]
fn inspect_reports_a_legless_avatar_and_refuses_a_bad_file() {
    let dir = tempfile::tempdir().unwrap();
    let torso = dir.path().join("torso.x3d");
    std::fs::write(
        &torso,
        "<X3D><Scene><HAnimHumanoid name='torso'>\
         <HAnimJoint name='humanoid_root' center='0 1 0'><HAnimJoint name='sacroiliac' center='0 1 0'/>\
         <HAnimJoint name='skullbase' center='0 1.6 0'/></HAnimJoint></HAnimHumanoid></Scene></X3D>",
    )
    .unwrap();
    let (ok, out, err) = inspect(&[torso.to_str().unwrap()]);
    assert!(ok, "{err}");
    assert!(out.contains("can walk: NO"), "{out}");
    assert!(
        out.contains("LAnkle (looked for l_ankle or l_talocrural)"),
        "{out}"
    );
    let (ok, out, _) = inspect(&[torso.to_str().unwrap(), "--json"]);
    assert!(ok);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["can_walk"], false);
    assert_eq!(v["missing_for_walking"].as_array().unwrap().len(), 6);

    let bad = dir.path().join("cut.wrl");
    std::fs::write(&bad, "#VRML V2.0 utf8\nDEF H Humanoid {\n humanoidBody [\n").unwrap();
    let (ok, out, err) = inspect(&[bad.to_str().unwrap()]);
    assert!(!ok, "{out}");
    assert!(err.contains("truncated") && err.contains("line 4"), "{err}");
}
