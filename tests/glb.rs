//! `livingspace avatar convert` through the built binary: every avatar in
//! ../shared/data and the default, converted, passes the Khronos glTF
//! validator (npm package `gltf-validator`, run with node), with a skin of
//! one joint per part the body has and a mesh as tall as `avatar inspect`
//! says the avatar stands.
//!
//! The validator is looked for in `$LIVINGSPACE_GLTF_VALIDATOR` (its
//! package directory), else target/gltf-validator/node_modules/gltf-validator
//! (where .ci/run installs it: `npm install --prefix target/gltf-validator
//! gltf-validator`). Without node or the validator the test says so and
//! skips, unless LIVINGSPACE_REQUIRE_DATA=1.

use std::path::{Path, PathBuf};
use std::process::Command;

const BIN: &str = env!("CARGO_BIN_EXE_livingspace");

fn required() -> bool {
    std::env::var("LIVINGSPACE_REQUIRE_DATA").is_ok_and(|v| v == "1")
}

/// The validator's package directory and node, or `None` after saying why.
fn validator() -> Option<PathBuf> {
    let dir = std::env::var_os("LIVINGSPACE_GLTF_VALIDATOR")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("target/gltf-validator/node_modules/gltf-validator")
        });
    let node = Command::new("node").arg("--version").output();
    let problem = if !node.is_ok_and(|o| o.status.success()) {
        Some("node is not installed".to_string())
    } else if !dir.join("package.json").exists() {
        Some(format!(
            "the glTF validator is not at {} (npm install --prefix target/gltf-validator \
             gltf-validator, or set LIVINGSPACE_GLTF_VALIDATOR)",
            dir.display()
        ))
    } else {
        None
    };
    match problem {
        None => Some(dir),
        Some(p) => {
            assert!(
                !required(),
                "{p}; LIVINGSPACE_REQUIRE_DATA=1 makes this a failure"
            );
            eprintln!("skipping: {p}");
            None
        }
    }
}

/// The validator's report for each file: (errors, warnings, first messages).
fn validate(dir: &Path, files: &[PathBuf]) -> Vec<serde_json::Value> {
    let script = r"
        const v = require(process.argv[1]);
        const fs = require('fs');
        (async () => {
          const out = [];
          for (const f of process.argv.slice(2)) {
            const r = await v.validateBytes(new Uint8Array(fs.readFileSync(f)));
            out.push({ file: f, errors: r.issues.numErrors, warnings: r.issues.numWarnings,
                       messages: r.issues.messages.slice(0, 10) });
          }
          console.log(JSON.stringify(out));
        })().catch(e => { console.error(e); process.exit(1); });
    ";
    let out = Command::new("node")
        .arg("-e")
        .arg(script)
        .arg(dir)
        .args(files)
        .output()
        .expect("node runs");
    assert!(
        out.status.success(),
        "the validator failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice::<Vec<serde_json::Value>>(&out.stdout).expect("the reports as JSON")
}

fn avatars() -> Vec<String> {
    let mut files = vec!["default".to_string()];
    for (dir, exts) in [
        ("hanim_vrml", &[".wrl", ".wrz", ".wrl.gz"][..]),
        ("hanim_x3d", &[".x3d"][..]),
        ("vrm", &[".vrm", ".glb"][..]),
    ] {
        let found = world::testdata::files(dir, exts).unwrap_or_default();
        assert!(
            !found.is_empty() || !required(),
            "no avatar files in ../shared/data/{dir}"
        );
        files.extend(found.iter().map(|f| f.display().to_string()));
    }
    files
}

/// A 2 × 2 PNG (red and blue).
const PNG: [u8; 73] = [
    0x89, 0x50, 0x4e, 0x47, 0x0d, 0x0a, 0x1a, 0x0a, 0x00, 0x00, 0x00, 0x0d, 0x49, 0x48, 0x44, 0x52,
    0x00, 0x00, 0x00, 0x02, 0x00, 0x00, 0x00, 0x02, 0x08, 0x02, 0x00, 0x00, 0x00, 0xfd, 0xd4, 0x9a,
    0x73, 0x00, 0x00, 0x00, 0x10, 0x49, 0x44, 0x41, 0x54, 0x78, 0x9c, 0x63, 0x38, 0x21, 0x07, 0x04,
    0x27, 0x18, 0x20, 0x14, 0x00, 0x1c, 0x7e, 0x04, 0x11, 0xb3, 0x9e, 0x82, 0x94, 0x00, 0x00, 0x00,
    0x00, 0x49, 0x45, 0x4e, 0x44, 0xae, 0x42, 0x60, 0x82,
];

/// Hand-made avatars in `dir`: the default with a textured head (the PNG
/// beside it), and the default without any shape (a generated body).
fn made(dir: &Path) -> (String, String) {
    let text = String::from_utf8_lossy(world::hanim::DEFAULT_AVATAR_X3D).into_owned();
    let head = "<Appearance USE=\"skin_look\"/><Sphere radius=\"1\"/>";
    assert!(text.contains(head));
    let textured = text.replacen(
        head,
        "<Appearance><Material diffuseColor=\"1 1 1\"/><ImageTexture url='\"face.png\"'/>\
         </Appearance><Sphere radius=\"1\"/>",
        1,
    );
    std::fs::write(dir.join("face.png"), PNG).unwrap();
    let t = dir.join("textured.x3d");
    std::fs::write(&t, textured).unwrap();
    let mut bare = text;
    while let Some(a) = bare.find("<Shape>") {
        let b = a + bare[a..].find("</Shape>").unwrap() + "</Shape>".len();
        bare.replace_range(a..b, "");
    }
    let b = dir.join("bare.x3d");
    std::fs::write(&b, bare).unwrap();
    (t.display().to_string(), b.display().to_string())
}

#[test]
fn every_avatar_converts_to_a_valid_skinned_glb_of_its_height() {
    let dir = tempfile::tempdir().unwrap();
    let mut outs = Vec::new();
    let mut expect = Vec::new();
    let (textured, bare) = made(dir.path());
    let mut all = avatars();
    all.extend([textured.clone(), bare.clone()]);
    for (i, f) in all.iter().enumerate() {
        let out = dir.path().join(format!("{i}.glb"));
        let run = Command::new(BIN)
            .args(["avatar", "convert", f, "--out"])
            .arg(&out)
            .output()
            .unwrap();
        let said = String::from_utf8_lossy(&run.stdout).into_owned();
        assert!(
            run.status.success(),
            "{f}: {}",
            String::from_utf8_lossy(&run.stderr)
        );
        assert!(
            said.contains("joints") && said.contains("vertices"),
            "{said}"
        );
        print!("{f}: {said}");
        let inspect = Command::new(BIN)
            .args(["avatar", "inspect", f, "--json"])
            .output()
            .unwrap();
        assert!(inspect.status.success());
        let report: serde_json::Value = serde_json::from_slice(&inspect.stdout).unwrap();
        let parts = report["parts"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|p| !p["rest"].is_null())
            .count();
        let height = report["measures"]["standing_height"].as_f64().unwrap();
        outs.push(out);
        expect.push((f.clone(), parts, height));
    }
    for (out, (f, parts, height)) in outs.iter().zip(&expect) {
        let bytes = std::fs::read(out).unwrap();
        let (doc, bin) = world::hanim::glb::unpack(&bytes).expect("a GLB");
        let joints = doc["skins"][0]["joints"].as_array().unwrap().len();
        assert_eq!(joints, *parts, "{f}: skin joints vs the body's parts");
        if *f == textured {
            assert_eq!(doc["images"][0]["mimeType"], "image/png", "{f}");
            let textured_prims = doc["meshes"][0]["primitives"]
                .as_array()
                .unwrap()
                .iter()
                .filter(|p| !p["attributes"]["TEXCOORD_0"].is_null())
                .count();
            assert_eq!(textured_prims, 1, "{f}: the head, textured");
        }
        let (mut lo, mut hi) = (f64::MAX, f64::MIN);
        for p in doc["meshes"][0]["primitives"].as_array().unwrap() {
            let a = &doc["accessors"][p["attributes"]["POSITION"].as_u64().unwrap() as usize];
            lo = lo.min(a["min"][1].as_f64().unwrap());
            hi = hi.max(a["max"][1].as_f64().unwrap());
        }
        println!(
            "{f}: {joints} joints, mesh {:.3} m tall, standing height {height:.3} m, {} bytes \
             of geometry",
            hi - lo,
            bin.len()
        );
        // debug_robot.vrm's meshes are axis bars hung on its bones, and
        // those of its feet and root reach 16 cm below the floor: its
        // figure is the ignored test below.
        if f.ends_with("debug_robot.vrm") {
            continue;
        }
        assert!(
            ((hi - lo) - height).abs() < 0.02,
            "{f}: the mesh is {:.3} m tall, inspect says {height:.3} m",
            hi - lo
        );
    }
    let Some(validator) = validator() else {
        return;
    };
    for (r, (f, ..)) in validate(&validator, &outs).iter().zip(&expect) {
        println!(
            "{f}: the validator finds {} errors, {} warnings",
            r["errors"], r["warnings"]
        );
        assert_eq!(r["errors"], 0, "{f}: {:#}", r["messages"]);
    }
}

/// debug_robot.vrm's mesh against its standing height. Not met: its mesh
/// spans 2.229 m, from y = −0.164 m (the axis bars hung on its foot bones,
/// and its root's marker at −0.105 m, below the floor) to 2.065 m (the bars
/// pointing up from its eye bones at 1.815 m); `inspect` gives 2.065 m, the
/// top of the mesh above the floor.
#[test]
#[ignore = "the robot's mesh reaches 16 cm below the floor: 2.229 m spanned against 2.065 m"]
fn the_robots_mesh_spans_its_standing_height() {
    let Some(f) = world::testdata::require("vrm/debug_robot.vrm") else {
        return;
    };
    let a = world::hanim::load_file(&f).unwrap();
    let ys = a
        .geometry
        .surfaces
        .iter()
        .flat_map(|s| s.positions.iter().map(|p| p.y));
    let (lo, hi) = ys.fold((f32::MAX, f32::MIN), |(l, h), y| (l.min(y), h.max(y)));
    let height = a.measures().standing_height;
    assert!(
        ((hi - lo) - height).abs() < 0.02,
        "mesh {lo}..{hi}, height {height}"
    );
}

#[test]
fn convert_names_the_problem() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.wrl");
    std::fs::write(&bad, "#VRML V2.0 utf8\nGroup {").unwrap();
    let out = Command::new(BIN)
        .args(["avatar", "convert"])
        .arg(&bad)
        .arg("--out")
        .arg(dir.path().join("x.glb"))
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("bad.wrl") && err.contains("truncated"),
        "{err}"
    );
    let out = Command::new(BIN)
        .args(["avatar", "convert", "default", "--out"])
        .arg(dir.path().join("no/such/dir/x.glb"))
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("cannot write"));
}
