//! The VRM and glTF reader against the data's two files and hand-made bad
//! files.

use super::super::{Format, LoadError, load_file, parse};
use crate::body::Part;
use crate::testdata;

fn data(name: &str) -> Option<Vec<u8>> {
    let p = testdata::require(&format!("vrm/{name}"))?;
    Some(std::fs::read(p).expect("reads"))
}

/// A GLB of `json` and `bin`, chunk lengths as given.
fn glb(json: &str, bin: &[u8]) -> Vec<u8> {
    let mut j = json.as_bytes().to_vec();
    while !j.len().is_multiple_of(4) {
        j.push(b' ');
    }
    let mut out = b"glTF".to_vec();
    out.extend(2u32.to_le_bytes());
    let total = 12 + 8 + j.len() + if bin.is_empty() { 0 } else { 8 + bin.len() };
    out.extend((total as u32).to_le_bytes());
    out.extend((j.len() as u32).to_le_bytes());
    out.extend(b"JSON");
    out.extend(&j);
    if !bin.is_empty() {
        out.extend((bin.len() as u32).to_le_bytes());
        out.extend(b"BIN\0");
        out.extend(bin);
    }
    out
}

#[test]
fn the_vrm_robot_is_a_vrm1_humanoid_with_arms_lowered() {
    let Some(path) = testdata::require("vrm/debug_robot.vrm") else {
        return;
    };
    let a = load_file(&path).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(a.format, Format::Vrm1);
    assert!(a.can_walk());
    // The MANIFEST's rest positions: upper legs at y 1.00, x ±0.25; knees
    // 0.50; ankles 0.0625; neck 1.4375; head 1.5625; eyes 1.75.
    let r = &a.body.rest;
    assert!((r[&Part::LHip] - glam::Vec3::new(0.25, 1.0, 0.0)).length() < 1e-4);
    assert!((r[&Part::RKnee] - glam::Vec3::new(-0.25, 0.5, 0.0)).length() < 1e-4);
    assert!((r[&Part::LAnkle].y - 0.0625).abs() < 1e-4);
    assert!((r[&Part::Head].y - 1.5625).abs() < 1e-4);
    assert!((a.body.eye_height - 1.75).abs() < 1e-4);
    // Lowered from the T-pose: the arm keeps its lengths and hangs.
    let m = a.measures();
    assert!((m.upper_arm - 0.25).abs() < 1e-4 && (m.forearm - 0.25).abs() < 1e-4);
    for (sh, wr, sign) in [
        (Part::LShoulder, Part::LWrist, 1.0),
        (Part::RShoulder, Part::RWrist, -1.0),
    ] {
        let d = r[&wr] - r[&sh];
        assert!(d.y < -0.4 && d.x * sign > 0.0, "{sh:?} to {wr:?}: {d}");
        // Clear of the hip joints' sides.
        assert!(r[&wr].x * sign > 0.25, "{wr:?} at {}", r[&wr]);
    }
    assert!(a.warnings.iter().any(|w| w.contains("T- or A-pose")));
    // Its boxes ride on its bones, textured with its own three PNGs.
    assert!(
        a.geometry.surfaces.len() >= 20,
        "{}",
        a.geometry.surfaces.len()
    );
    assert_eq!(a.geometry.textures.len(), 3);
    for t in &a.geometry.textures {
        let img = t.image.as_ref().expect("the glTF's image");
        assert_eq!(img.mime, "image/png");
    }
    assert!(
        a.geometry
            .surfaces
            .iter()
            .all(|s| s.uvs.as_ref().is_some_and(|u| u.len() == s.positions.len()))
    );
}

#[test]
fn the_rigged_figure_is_found_by_its_shape() {
    let Some(bytes) = data("RiggedFigure.glb") else {
        return;
    };
    let a = parse(&bytes, "RiggedFigure").unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(a.format, Format::GltfBinary);
    let r = &a.body.rest;
    // The MANIFEST: hips 0.614 at x ±0.068 (left at +X), knees 0.354,
    // ankles 0.085, shoulders 1.074 at ±0.088, neck 1.126 and 1.193.
    assert!((r[&Part::LHip].y - 0.614).abs() < 0.002 && (r[&Part::LHip].x - 0.068).abs() < 0.002);
    assert!(r[&Part::RHip].x < -0.06);
    assert!((r[&Part::LKnee].y - 0.354).abs() < 0.002);
    assert!((r[&Part::RAnkle].y - 0.085).abs() < 0.002);
    assert!((r[&Part::LShoulder].y - 1.074).abs() < 0.002);
    assert!((r[&Part::Neck].y - 1.126).abs() < 0.002 && (r[&Part::Head].y - 1.193).abs() < 0.002);
    // The mesh reaches 1.45 m: the standing height.
    let h = a.measures().standing_height;
    assert!((h - 1.45).abs() < 0.02, "{h}");
    // Skinned, every vertex weighted.
    assert!(
        a.geometry
            .surfaces
            .iter()
            .any(|s| matches!(s.bind, super::super::geometry::Bind::Skin(_)))
    );
}

#[test]
fn bad_gltf_files_are_typed_errors() {
    // No skin and no VRM humanoid.
    let plain = r#"{"asset":{"version":"2.0"},"nodes":[{"name":"Hips"}],"scenes":[{"nodes":[0]}]}"#;
    let e = parse(plain.as_bytes(), "x").unwrap_err();
    assert!(
        matches!(&e, LoadError::NotHumanoid { lacking } if lacking.contains("no skin")),
        "{e}"
    );
    // A skin of two joints: fewer than walking needs.
    let two = r#"{"asset":{"version":"2.0"},"nodes":[{"name":"Hips","children":[1]},{"name":"LeftUpLeg","translation":[0.1,-0.1,0]}],"skins":[{"joints":[0,1]}],"scenes":[{"nodes":[0]}]}"#;
    let e = parse(two.as_bytes(), "x").unwrap_err();
    assert!(
        matches!(&e, LoadError::NotHumanoid { lacking } if lacking.contains("leftLowerLeg")),
        "{e}"
    );
    // A VRM humanoid without legs.
    let vrm = r#"{"asset":{"version":"2.0"},"nodes":[{"name":"h"}],"extensions":{"VRMC_vrm":{"humanoid":{"humanBones":{"hips":{"node":0}}}}}}"#;
    let e = parse(vrm.as_bytes(), "x").unwrap_err();
    assert!(
        matches!(&e, LoadError::NotHumanoid { lacking } if lacking.contains("VRM humanoid lacks")),
        "{e}"
    );
    // A primitive naming an accessor the file lacks (found by the fuzzer:
    // gltf-json's own validation indexed it and panicked).
    let missing =
        r#"{"asset":{"version":"2.0"},"meshes":[{"primitives":[{"attributes":{"POSITION":5}}]}]}"#;
    let e = parse(missing.as_bytes(), "x").unwrap_err();
    assert!(e.to_string().contains("names accessor 5"), "{e}");
    // A buffer outside the file.
    let ext =
        r#"{"asset":{"version":"2.0"},"buffers":[{"uri":"../../etc/passwd","byteLength":4}]}"#;
    let e = parse(ext.as_bytes(), "x").unwrap_err();
    assert!(
        matches!(&e, LoadError::GltfExternal { uri } if uri.contains("passwd")),
        "{e}"
    );
    let net = r#"{"asset":{"version":"2.0"},"buffers":[{"uri":"http://example.com/b.bin","byteLength":4}]}"#;
    assert!(matches!(
        parse(net.as_bytes(), "x"),
        Err(LoadError::GltfExternal { .. })
    ));
    // A truncated GLB, and one whose JSON chunk lies about its length.
    let good = glb(r#"{"asset":{"version":"2.0"}}"#, &[]);
    for cut in [4, 12, 19, good.len() - 3] {
        let e = parse(&good[..cut], "x").unwrap_err();
        assert!(matches!(e, LoadError::Gltf { .. }), "cut at {cut}: {e}");
        assert!(
            e.to_string().contains("truncated") || e.to_string().contains("JSON"),
            "{e}"
        );
    }
    let mut lying = good.clone();
    lying[12..16].copy_from_slice(&1000u32.to_le_bytes());
    let e = parse(&lying, "x").unwrap_err();
    assert!(
        e.to_string().contains("JSON chunk says it is 1000 bytes"),
        "{e}"
    );
    // A BIN chunk shorter than the buffer it holds, and an accessor past it.
    let short = glb(
        r#"{"asset":{"version":"2.0"},"buffers":[{"byteLength":64}]}"#,
        &[0; 8],
    );
    assert!(
        parse(&short, "x")
            .unwrap_err()
            .to_string()
            .contains("says it is 64 bytes")
    );
    // The real files cut anywhere are errors, never panics.
    if let Some(bytes) = data("RiggedFigure.glb") {
        for cut in (0..bytes.len()).step_by(997) {
            assert!(parse(&bytes[..cut], "x").is_err(), "cut at {cut}");
        }
        // Every byte of the JSON chunk flipped in turn: no panic.
        let json_len = u32::from_le_bytes([bytes[12], bytes[13], bytes[14], bytes[15]]) as usize;
        for i in (20..20 + json_len).step_by(37) {
            let mut b = bytes.clone();
            b[i] ^= 0x55;
            let _ = parse(&b, "x");
        }
    }
}

const MIXAMO_GLTF: &[u8] = include_bytes!("../../../../fuzz/seeds/avatar_gltf/mixamo.gltf");
const MIXAMO_GLB: &[u8] = include_bytes!("../../../../fuzz/seeds/avatar_gltf/mixamo.glb");

#[test]
fn a_mixamo_rig_is_found_by_its_names_in_json_and_binary_alike() {
    let a = parse(MIXAMO_GLTF, "mixamo").unwrap_or_else(|e| panic!("{e}"));
    let b = parse(MIXAMO_GLB, "mixamo").unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(a.format, Format::GltfJson);
    assert_eq!(b.format, Format::GltfBinary);
    assert_eq!(a.body, b.body);
    assert!(a.warnings.iter().any(|w| w.contains("by their names")));
    let r = &a.body.rest;
    assert!((r[&Part::LKnee] - glam::Vec3::new(0.09, 0.52, 0.01)).length() < 1e-5);
    assert!((r[&Part::Head].y - 1.6).abs() < 1e-5);
    // The quad over the head is the crown: 1.75 m.
    assert!((a.measures().standing_height - 1.75).abs() < 1e-4);
    // The T-pose arm hangs, its length kept.
    assert!((a.measures().upper_arm - 0.27).abs() < 1e-4);
    assert!(r[&Part::LWrist].y < r[&Part::LElbow].y && r[&Part::LElbow].y < r[&Part::LShoulder].y);
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(400))]
    /// Random edits of a good GLB (bytes changed, cut short) are read or
    /// refused, never a panic.
    #[test]
    fn edited_glbs_never_panic(
        edits in proptest::collection::vec((0usize..MIXAMO_GLB.len(), proptest::prelude::any::<u8>()), 1..8),
        cut in MIXAMO_GLB.len() / 2..=MIXAMO_GLB.len(),
    ) {
        let mut b = MIXAMO_GLB.to_vec();
        for (i, x) in edits {
            b[i] = x;
        }
        b.truncate(cut);
        if let Ok(a) = parse(&b, "x") {
            let _ = super::super::glb::write(&a);
        }
    }
}

/// The Mixamo seed turned to face −Z with its left at −X and given a VRM
/// 0.x humanoid: read as VRM 0.x, turned back, the same body.
#[test]
fn a_vrm0_figure_facing_minus_z_is_turned_to_the_same_body() {
    let mut doc: serde_json::Value = serde_json::from_slice(MIXAMO_GLTF).unwrap();
    let names: Vec<String> = doc["nodes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|n| n["name"].as_str().unwrap_or_default().to_string())
        .collect();
    for n in doc["nodes"].as_array_mut().unwrap() {
        if let Some(t) = n.get_mut("translation") {
            let x = -t[0].as_f64().unwrap();
            let z = -t[2].as_f64().unwrap();
            t[0] = x.into();
            t[2] = z.into();
        }
        // Names say nothing: the VRM humanoid does.
        n["name"] = "bone".into();
    }
    // Inverse binds and the mesh turn with it.
    let bones: Vec<serde_json::Value> = [
        ("Hips", "hips"),
        ("Spine", "spine"),
        ("Spine1", "chest"),
        ("Spine2", "upperChest"),
        ("Neck", "neck"),
        ("Head", "head"),
        ("LeftShoulder", "leftShoulder"),
        ("LeftArm", "leftUpperArm"),
        ("LeftForeArm", "leftLowerArm"),
        ("LeftHand", "leftHand"),
        ("RightShoulder", "rightShoulder"),
        ("RightArm", "rightUpperArm"),
        ("RightForeArm", "rightLowerArm"),
        ("RightHand", "rightHand"),
        ("LeftUpLeg", "leftUpperLeg"),
        ("LeftLeg", "leftLowerLeg"),
        ("LeftFoot", "leftFoot"),
        ("LeftToeBase", "leftToes"),
        ("RightUpLeg", "rightUpperLeg"),
        ("RightLeg", "rightLowerLeg"),
        ("RightFoot", "rightFoot"),
        ("RightToeBase", "rightToes"),
    ]
    .iter()
    .map(|(m, b)| {
        let node = names
            .iter()
            .position(|n| n == &format!("mixamorig:{m}"))
            .unwrap();
        serde_json::json!({"bone": b, "node": node})
    })
    .collect();
    doc["extensions"] = serde_json::json!({"VRM": {"meta": {"title": "turned"}, "humanoid": {"humanBones": bones}}});
    // The skinned quad turns with the skeleton: its world positions come
    // from the joints, so the inverse binds must follow the turn.
    doc["skins"][0]
        .as_object_mut()
        .unwrap()
        .remove("inverseBindMatrices");
    let turned = serde_json::to_vec(&doc).unwrap();
    let a = parse(&turned, "x").unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(a.format, Format::Vrm0);
    assert_eq!(a.humanoid.name, "turned");
    assert!(
        !a.warnings.iter().any(|w| w.contains("turned by")),
        "{:?}",
        a.warnings
    );
    let want = parse(MIXAMO_GLTF, "x").unwrap().body;
    for (p, v) in &want.rest {
        if matches!(p, Part::LHandTip | Part::RHandTip) {
            continue;
        }
        assert!(
            (a.body.rest[p] - *v).length() < 1e-4,
            "{p:?}: {} vs {v}",
            a.body.rest[p]
        );
    }
}

/// A skin of 4000 joints in one chain is refused by its shape, quickly and
/// without deep recursion; more nodes than the limit are refused at once.
#[test]
fn a_long_chain_is_refused_not_overflowed() {
    let chain = |n: usize| {
        let nodes: Vec<serde_json::Value> = (0..n)
            .map(|i| {
                if i + 1 < n {
                    serde_json::json!({"children": [i + 1], "translation": [0.0, 0.001, 0.0]})
                } else {
                    serde_json::json!({})
                }
            })
            .collect();
        serde_json::to_vec(&serde_json::json!({
            "asset": {"version": "2.0"},
            "nodes": nodes,
            "skins": [{"joints": (0..n).collect::<Vec<_>>()}],
        }))
        .unwrap()
    };
    let t = std::time::Instant::now();
    let e = parse(&chain(4000), "x").unwrap_err();
    assert!(matches!(e, LoadError::NotHumanoid { .. }), "{e}");
    assert!(t.elapsed().as_secs_f32() < 20.0, "{:?}", t.elapsed());
    let e = parse(&chain(20_000), "x").unwrap_err();
    assert!(e.to_string().contains("20000 nodes"), "{e}");
}
