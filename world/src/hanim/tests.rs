//! The loaders against the real files in ../shared/data, the default
//! avatar, hand-made oddities, and hostile input.

use super::*;
use crate::body::EyeSource;
use crate::testdata;

mod chain;
mod extremities;

fn load(dir: &str, name: &str) -> Option<Avatar> {
    let path = testdata::require(&format!("{dir}/{name}"))?;
    Some(load_file(&path).unwrap_or_else(|e| panic!("{name}: {e}")))
}

fn has_warning(a: &Avatar, needle: &str) -> bool {
    a.warnings.iter().any(|w| w.contains(needle))
}

#[test]
fn default_avatar_is_a_clean_loa1_adult() {
    let a = default_avatar();
    let m = a.measures();
    assert!((m.standing_height - 1.75).abs() < 0.01, "{m:?}");
    assert_eq!(a.body.eye_source, EyeSource::Info);
    assert!((a.body.eye_height - 1.635).abs() < 1e-5);
    assert_eq!(a.loa, Some(1));
    assert_eq!(a.format, Format::X3dXml);
    assert!(a.warnings.is_empty(), "{:?}", a.warnings);
    assert!(a.can_walk());
    for p in Part::ALL {
        assert!(a.body.has(p), "default avatar lacks {p:?}");
    }
    assert!(
        a.estimated.is_empty()
            || a.estimated
                .keys()
                .all(|p| matches!(p, Part::LToes | Part::RToes))
    );
    // Soles on the floor, facing +Z, left at +X.
    assert!(a.body.rest[&Part::LAnkle].y > 0.05 && a.body.rest[&Part::LAnkle].y < 0.1);
    assert!(a.body.rest[&Part::LHip].x > 0.0 && a.body.rest[&Part::RHip].x < 0.0);
    assert!(a.body.rest[&Part::LToes].z > a.body.rest[&Part::LAnkle].z);
    assert!(
        (m.thigh - 0.43).abs() < 0.01 && (m.hip_width - 0.18).abs() < 1e-4,
        "{m:?}"
    );
}

#[test]
fn every_data_avatar_loads_at_adult_height() {
    let mut files = Vec::new();
    files.extend(testdata::files("hanim_vrml", &[".wrl", ".wrz", ".wrl.gz"]).unwrap_or_default());
    files.extend(testdata::files("hanim_x3d", &[".x3d"]).unwrap_or_default());
    // The VRM robot is an adult's size; RiggedFigure is not (1.45 m with
    // 0.61 m legs and shoulders 0.176 m apart, as its MANIFEST entry
    // says): its own figures are checked in `gltf::tests`.
    files.extend(testdata::files("vrm", &[".vrm"]).unwrap_or_default());
    for f in &files {
        let a = load_file(f).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
        let m = a.measures();
        assert!(
            (1.4..=2.1).contains(&m.standing_height),
            "{}: standing height {} m",
            f.display(),
            m.standing_height
        );
        assert!(
            m.eye_height < m.standing_height && m.eye_height > m.leg_length,
            "{}: {m:?}",
            f.display()
        );
        assert!(a.can_walk(), "{}: {:?}", f.display(), a.warnings);
        assert!(
            m.thigh > 0.25 && m.thigh < 0.6 && m.shin > 0.25 && m.shin < 0.6,
            "{}: {m:?}",
            f.display()
        );
        assert!(
            m.upper_arm > 0.15 && m.forearm > 0.15 && m.hand > 0.05,
            "{}: {m:?}",
            f.display()
        );
        assert!(
            m.hip_width > 0.1 && m.shoulder_width > 0.2,
            "{}: {m:?}",
            f.display()
        );
        // Soles on the floor, facing +Z with the left at +X.
        let b = &a.body;
        for (l, r) in [(Part::LHip, Part::RHip), (Part::LShoulder, Part::RShoulder)] {
            assert!(
                b.rest[&l].x > b.rest[&r].x,
                "{}: {l:?} not left of {r:?}",
                f.display()
            );
        }
        let ank = b.rest[&Part::LAnkle].y.min(b.rest[&Part::RAnkle].y);
        assert!(
            (0.02..0.16).contains(&ank),
            "{}: ankle at {ank}",
            f.display()
        );
    }
}

#[test]
fn nancy_serves_the_back_with_what_it_has() {
    let Some(a) = load("hanim_vrml", "NancyPrototypes.wrl") else {
        return;
    };
    assert_eq!(a.format, Format::Vrml97);
    assert_eq!(a.joint_count(), 17);
    assert_eq!(a.body.served_by[&Part::LowerBack], "vl1");
    assert_eq!(a.body.served_by[&Part::Neck], "vc4");
    assert!(!a.body.has(Part::UpperBack));
    assert_eq!(a.body.eye_source, EyeSource::Estimated);
    // LOA 1 wants vl5, which Nancy does not have.
    assert_eq!(a.loa, Some(0));
    assert!(
        a.loa_missing.iter().any(|m| m == "vl5"),
        "{:?}",
        a.loa_missing
    );
    assert!(a.estimated.contains_key(&Part::LToes) && a.estimated.contains_key(&Part::LHandTip));
    assert!(
        has_warning(&a, "LowerBack by vl1 (LOA 1 has vl5)"),
        "{:?}",
        a.warnings
    );
}

#[test]
fn dilbert_sees_through_its_eye_viewpoints() {
    let Some(a) = load("hanim_vrml", "dilbert_005.wrl") else {
        return;
    };
    assert_eq!(a.joint_count(), 17);
    assert_eq!(a.body.eye_source, EyeSource::Viewpoint);
    assert!(
        (a.body.eye_height - 1.558).abs() < 0.005,
        "{}",
        a.body.eye_height
    );
    assert!(has_warning(&a, "62 empty placeholder"), "{:?}", a.warnings);
    assert_eq!(a.body.served_by[&Part::Neck], "vc7");
}

#[test]
fn boxman_r_knee_named_l_knee_is_taken_by_the_tree() {
    let Some(a) = load("hanim_x3d", "BoxMan.x3d") else {
        return;
    };
    assert!(has_warning(&a, "hanim_r_knee"), "{:?}", a.warnings);
    assert!(a.body.served_by[&Part::RKnee].contains("hanim_r_knee"));
    assert!(a.body.rest[&Part::RKnee].x < 0.0 && a.body.rest[&Part::LKnee].x > 0.0);
    assert_eq!(a.body.served_by[&Part::LHandTip], "l_hand_tip");
    assert_eq!(a.body.served_by[&Part::LToes], "l_midtarsal");
    assert_eq!(a.humanoid.version, "2.0");
    assert_eq!(a.humanoid.sites.len(), 5);
    // Eyes estimated from its skull_tip site (1.777 m); the standing height
    // is the top of its geometry: the 2 cm sphere marking that site.
    assert_eq!(a.body.eye_source, EyeSource::Estimated);
    assert!((a.body.eye_height - 1.777 * 0.936).abs() < 0.01);
    assert!(
        (a.measures().standing_height - (1.7771 + 0.02)).abs() < 1e-3,
        "{:?}",
        a.measures()
    );
}

#[test]
fn joe_is_posed_and_loa3() {
    let Some(a) = load("hanim_x3d", "JoeHAnimKick1a.x3d") else {
        return;
    };
    assert_eq!(a.joint_count(), 89);
    assert_eq!(a.loa, Some(3), "{:?}", a.loa_missing);
    assert!(has_warning(&a, "posed"), "{:?}", a.warnings);
    // Its root is translated 7 cm up (a pose), so the feet are put back.
    assert!(has_warning(&a, "not on y = 0"), "{:?}", a.warnings);
    assert_eq!(a.body.eye_source, EyeSource::Site);
    assert!(
        (a.body.eye_height - 1.659).abs() < 0.01,
        "{}",
        a.body.eye_height
    );
    assert_eq!(a.body.served_by[&Part::LowerBack], "vl5");
    assert_eq!(a.body.served_by[&Part::UpperBack], "vt12");
    assert!(!has_warning(&a, "spine"), "{:?}", a.warnings);
    assert!(a.humanoid.version.starts_with("unspecified"));
}

#[test]
fn gzip_vrml_reads_like_the_plain_file() {
    let Some(path) = testdata::require("hanim_vrml/NancyPrototypes.wrl") else {
        return;
    };
    let plain = std::fs::read(&path).unwrap();
    let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
    std::io::Write::write_all(&mut gz, &plain).unwrap();
    let gz = gz.finish().unwrap();
    let a = parse(&gz, "nancy").unwrap();
    let b = parse(&plain, "nancy").unwrap();
    assert_eq!(a.format, Format::Vrml97Gzip);
    assert_eq!(a.body, b.body);
    // Truncated gzip is a gzip error, not a panic.
    let e = parse(&gz[..gz.len() / 2], "nancy").unwrap_err();
    assert!(matches!(e, LoadError::Gzip { .. }), "{e}");
}

/// An X3D humanoid from (name, centre) pairs nested as given; `wrap`
/// adds attributes to the HAnimHumanoid element.
fn x3d(wrap: &str, body: &str) -> Vec<u8> {
    format!(
        "<?xml version='1.0'?><X3D><Scene><HAnimHumanoid name='t' {wrap}>{body}</HAnimHumanoid></Scene></X3D>"
    )
    .into_bytes()
}

fn skeleton(offset: Vec3, mirror: bool, names2: bool) -> String {
    skeleton_with(offset, mirror, names2, false)
}

/// `zup`: modelled Z-up facing −Y, as Blender does.
fn skeleton_with(offset: Vec3, mirror: bool, names2: bool, zup: bool) -> String {
    let m = |v: Vec3| {
        let v = if mirror {
            Vec3::new(-v.x, v.y, -v.z)
        } else {
            v
        };
        let v = if zup { Vec3::new(v.x, -v.z, v.y) } else { v };
        let v = v + offset;
        format!("{} {} {}", v.x, v.y, v.z)
    };
    let (ank, wr) = if names2 {
        ("talocrural", "radiocarpal")
    } else {
        ("ankle", "wrist")
    };
    let leg = |s: &str, x: f32| {
        format!(
            "<HAnimJoint name='{s}_hip' center='{}'><HAnimJoint name='{s}_knee' center='{}'>\
             <HAnimJoint name='{s}_{ank}' center='{}'><HAnimJoint name='{s}_metatarsal' center='{}'/>\
             </HAnimJoint></HAnimJoint></HAnimJoint>",
            m(Vec3::new(x, 0.92, 0.0)),
            m(Vec3::new(x, 0.5, 0.0)),
            m(Vec3::new(x, 0.08, 0.0)),
            m(Vec3::new(x, 0.02, 0.12)),
        )
    };
    let arm = |s: &str, x: f32| {
        format!(
            "<HAnimJoint name='{s}_shoulder' center='{}'><HAnimJoint name='{s}_elbow' center='{}'>\
             <HAnimJoint name='{s}_{wr}' center='{}'/></HAnimJoint></HAnimJoint>",
            m(Vec3::new(x, 1.44, 0.0)),
            m(Vec3::new(x, 1.14, 0.0)),
            m(Vec3::new(x, 0.88, 0.0)),
        )
    };
    format!(
        "<HAnimJoint name='humanoid_root' center='{}' containerField='skeleton'>\
         <HAnimJoint name='sacroiliac' center='{}'>{}{}</HAnimJoint>\
         <HAnimJoint name='vl5' center='{}'>{}{}<HAnimJoint name='skullbase' center='{}'/></HAnimJoint>\
         </HAnimJoint>",
        m(Vec3::new(0.0, 0.95, 0.0)),
        m(Vec3::new(0.0, 0.98, 0.0)),
        leg("l", 0.09),
        leg("r", -0.09),
        m(Vec3::new(0.0, 1.08, 0.0)),
        arm("l", 0.19),
        arm("r", -0.19),
        m(Vec3::new(0.0, 1.60, 0.0)),
    )
}

#[test]
fn oddities_are_fixed_and_said() {
    let base = parse(&x3d("", &skeleton(Vec3::ZERO, false, false)), "t").unwrap();
    assert!(base.warnings.is_empty(), "{:?}", base.warnings);
    let h = base.measures().standing_height;
    assert!((h - 1.6 * 1.02 * 1.07).abs() < 1e-3, "{h}");

    // Facing −Z (turned half a turn): turned back, with a warning.
    let a = parse(&x3d("", &skeleton(Vec3::ZERO, true, false)), "t").unwrap();
    assert!(has_warning(&a, "turned by 180"), "{:?}", a.warnings);
    for (p, v) in &base.body.rest {
        assert!(
            (a.body.rest[p] - *v).length() < 1e-4,
            "{p:?}: {} vs {v}",
            a.body.rest[p]
        );
    }

    // Modelled Z-up: stood up, with a warning.
    let a = parse(
        &x3d("", &skeleton_with(Vec3::ZERO, false, false, true)),
        "t",
    )
    .unwrap();
    assert!(has_warning(&a, "turned by 90"), "{:?}", a.warnings);
    for (p, v) in &base.body.rest {
        assert!(
            (a.body.rest[p] - *v).length() < 1e-4,
            "{p:?}: {} vs {v}",
            a.body.rest[p]
        );
    }

    // Left and right swapped (every l_ joint on the avatar's right): taken
    // the other way round, with a warning.
    let swapped = skeleton(Vec3::ZERO, false, false)
        .replace("name='l_", "name='x_")
        .replace("name='r_", "name='l_")
        .replace("name='x_", "name='r_");
    let a = parse(&x3d("", &swapped), "t").unwrap();
    assert!(
        has_warning(&a, "left and right are swapped"),
        "{:?}",
        a.warnings
    );
    for (p, v) in &base.body.rest {
        assert!(
            (a.body.rest[p] - *v).length() < 1e-4,
            "{p:?}: {} vs {v}",
            a.body.rest[p]
        );
    }
    assert_eq!(a.body.served_by[&Part::LKnee], "r_knee");

    // Feet 1 m above the floor and off to the side: moved, with a warning.
    let a = parse(
        &x3d("", &skeleton(Vec3::new(0.3, 1.0, -2.0), false, false)),
        "t",
    )
    .unwrap();
    assert!(has_warning(&a, "not on y = 0"), "{:?}", a.warnings);
    let ank = a.body.rest[&Part::LAnkle];
    assert!(
        (0.06..0.1).contains(&ank.y) && (ank.x - 0.09).abs() < 1e-4,
        "{ank}"
    );

    // Centimetres with a Humanoid scale of 0.01.
    let cm = skeleton(Vec3::ZERO, false, false);
    let cm = scale_numbers_in_centres(&cm, 100.0);
    let a = parse(&x3d("scale='0.01 0.01 0.01'", &cm), "t").unwrap();
    assert!(has_warning(&a, "scale"), "{:?}", a.warnings);
    assert!((a.measures().standing_height - h).abs() < 1e-3);
    // Scaled about a centre and translated so that the feet stay on the
    // floor (y' = 1.5 (y − 0.9) + 0.9 + 0.45 = 1.5 y): no floor fix needed.
    let a = parse(
        &x3d(
            "scale='1.5 1.5 1.5' center='0 0.9 0' translation='0 0.45 0'",
            &skeleton(Vec3::ZERO, false, false),
        ),
        "t",
    )
    .unwrap();
    assert!(!has_warning(&a, "not on y = 0"), "{:?}", a.warnings);
    assert!(
        (a.measures().standing_height - 1.5 * h).abs() < 1e-3,
        "{:?}",
        a.measures()
    );
    // Without the scale it is refused with the fix.
    let e = parse(&x3d("", &cm), "t").unwrap_err();
    assert!(
        matches!(e, LoadError::ImplausibleSize { .. }) && e.to_string().contains("scale"),
        "{e}"
    );

    // H-Anim 2 names serve the same parts.
    let a = parse(&x3d("", &skeleton(Vec3::ZERO, false, true)), "t").unwrap();
    assert_eq!(a.body.served_by[&Part::LAnkle], "l_talocrural");
    assert_eq!(a.body.served_by[&Part::RWrist], "r_radiocarpal");
    assert_eq!(a.body.rest, base.body.rest);
}

fn scale_numbers_in_centres(s: &str, k: f32) -> String {
    let mut out = String::new();
    let mut rest = s;
    while let Some(i) = rest.find("center='") {
        out.push_str(&rest[..i + 8]);
        rest = &rest[i + 8..];
        let j = rest.find('\'').unwrap();
        let nums: Vec<String> = rest[..j]
            .split_whitespace()
            .map(|x| (x.parse::<f32>().unwrap() * k).to_string())
            .collect();
        out.push_str(&nums.join(" "));
        rest = &rest[j..];
    }
    out.push_str(rest);
    out
}

#[test]
fn joints_placed_by_translation_read_like_centres() {
    // The same legs, each joint offset from its parent by `translation`.
    let by_translation = "<HAnimJoint name='humanoid_root' translation='0 0.95 0'>\
        <HAnimJoint name='sacroiliac' translation='0 0.03 0'>\
        <HAnimJoint name='l_hip' translation='0.09 -0.06 0'><HAnimJoint name='l_knee' translation='0 -0.42 0'>\
        <HAnimJoint name='l_ankle' translation='0 -0.42 0'/></HAnimJoint></HAnimJoint>\
        <HAnimJoint name='r_hip' translation='-0.09 -0.06 0'><HAnimJoint name='r_knee' translation='0 -0.42 0'>\
        <HAnimJoint name='r_ankle' translation='0 -0.42 0'/></HAnimJoint></HAnimJoint></HAnimJoint>\
        <HAnimJoint name='vl5' translation='0 0.13 0'><HAnimJoint name='skullbase' translation='0 0.52 0'/></HAnimJoint>\
        </HAnimJoint>";
    let a = parse(&x3d("", by_translation), "t").unwrap();
    let k = a.body.rest[&Part::LKnee];
    assert!((k - Vec3::new(0.09, 0.5, 0.0)).length() < 1e-4, "{k}");
    assert!((a.body.rest[&Part::Head].y - 1.6).abs() < 1e-4);
    assert!(a.can_walk());
}

#[test]
fn an_avatar_without_legs_cannot_walk_and_says_what_it_looked_for() {
    let torso = "<HAnimJoint name='humanoid_root' center='0 1 0'><HAnimJoint name='sacroiliac' center='0 1 0'/>\
        <HAnimJoint name='skullbase' center='0 1.6 0'/></HAnimJoint>";
    let a = parse(&x3d("", torso), "t").unwrap();
    assert!(!a.can_walk());
    assert!(has_warning(&a, "cannot walk"), "{:?}", a.warnings);
    assert!(
        has_warning(&a, "l_ankle or l_talocrural"),
        "{:?}",
        a.warnings
    );
}

#[test]
fn vrml_humanoid_with_info_eye_height_and_externprotos() {
    let text = "#VRML V2.0 utf8\n\
        EXTERNPROTO Humanoid [ exposedField SFString name exposedField MFString info\n\
          exposedField MFNode humanoidBody ] \"hanim.wrl#Humanoid\"\n\
        EXTERNPROTO Joint [ exposedField SFString name exposedField SFVec3f center\n\
          exposedField MFNode children ] [ \"hanim.wrl#Joint\" ]\n\
        Transform { children [ DEF H Humanoid { name \"v\" info [ \"eyeHeight=1.5\" ]\n\
          humanoidBody [ DEF hanim_HumanoidRoot Joint { center 0 0.9 0 children [\n\
            Joint { name \"l_hip\" center 0.1 0.85 0 children Joint { name \"l_knee\" center 0.1 0.45 0\n\
              children Joint { name \"l_ankle\" center 0.1 0.07 0 } } }\n\
            Joint { name \"r_hip\" center -0.1 0.85 0 children Joint { name \"r_knee\" center -0.1 0.45 0\n\
              children Joint { name \"r_ankle\" center -0.1 0.07 0 } } }\n\
            Joint { name \"skullbase\" center 0 1.45 0 } ] } ] } ] }\n\
        DEF Second Humanoid { name \"ignored\" }\n";
    let a = parse(text.as_bytes(), "v").unwrap();
    assert_eq!(a.humanoid.name, "v");
    assert_eq!(a.body.eye_source, EyeSource::Info);
    assert!((a.body.eye_height - 1.5).abs() < 1e-6);
    assert_eq!(a.body.served_by[&Part::Pelvis], "hanim_HumanoidRoot");
    assert!(has_warning(&a, "2 humanoids"), "{:?}", a.warnings);
}

#[test]
fn x3d_classic_encoding_reads_with_the_vrml_reader() {
    let text = "#X3D V3.3 utf8\nPROFILE Immersive\nCOMPONENT HAnim:1\nMETA \"title\" \"t\"\n\
        DEF H HAnimHumanoid { name \"c\" version \"2.0\" skeleton [\n\
          DEF R HAnimJoint { name \"humanoid_root\" center 0 0.95 0 children [\n\
            HAnimJoint { name \"l_hip\" center 0.1 0.9 0 children HAnimJoint { name \"l_knee\" center 0.1 0.5 0\n\
              children HAnimJoint { name \"l_talocrural\" center 0.1 0.08 0 } } }\n\
            HAnimJoint { name \"r_hip\" center -0.1 0.9 0 children HAnimJoint { name \"r_knee\" center -0.1 0.5 0\n\
              children HAnimJoint { name \"r_talocrural\" center -0.1 0.08 0 } } }\n\
            HAnimJoint { name \"skullbase\" center 0 1.6 0 children\n\
              HAnimSite { name \"l_eyeball_site\" translation 0.03 1.63 0.08 } } ] } ]\n\
          joints [ USE R ] }\n";
    let a = parse(text.as_bytes(), "c").unwrap();
    assert_eq!(a.format, Format::X3dClassic);
    assert_eq!(a.body.eye_source, EyeSource::Site);
    assert!((a.body.eye_height - 1.63).abs() < 1e-5);
    assert!(a.can_walk());
    assert_eq!(a.humanoid.version, "2.0");
}

#[test]
fn bad_files_are_clear_errors() {
    let e = parse(b"", "x").unwrap_err();
    assert_eq!(e, LoadError::Empty);
    let e = parse(&[0x7f, b'E', b'L', b'F', 2, 1, 1, 0, 0, 0], "x").unwrap_err();
    assert!(matches!(e, LoadError::NotText { .. }), "{e}");
    let e = parse(b"solid cube\nfacet normal 0 0 1\n", "x").unwrap_err();
    assert!(
        matches!(e, LoadError::UnknownFormat { .. }) && e.to_string().contains("VRML"),
        "{e}"
    );
    let e = parse(b"#VRML V1.0 ascii\nSeparator {}", "x").unwrap_err();
    assert!(matches!(e, LoadError::Unsupported { .. }), "{e}");
    // Valid VRML, no humanoid.
    let e = parse(b"#VRML V2.0 utf8\nShape { geometry Box {} }", "x").unwrap_err();
    assert!(matches!(e, LoadError::NoHumanoid { .. }), "{e}");
    let e = parse(&x3d("", ""), "x").unwrap_err();
    assert!(matches!(e, LoadError::NoJoints { .. }), "{e}");
    // Cyclic DEF/USE, both syntaxes.
    let e = parse(
        b"#VRML V2.0 utf8\nDEF H Humanoid { humanoidBody [ DEF j Joint { children [ USE j ] } ] }",
        "x",
    )
    .unwrap_err();
    assert!(
        matches!(e, LoadError::CyclicUse { ref name, line: 2 } if name == "j"),
        "{e}"
    );
    let e = parse(
        &x3d(
            "",
            "<HAnimJoint DEF='j' name='humanoid_root'><HAnimJoint USE='j'/></HAnimJoint>",
        ),
        "x",
    )
    .unwrap_err();
    assert!(matches!(e, LoadError::CyclicUse { .. }), "{e}");
    // Too large, before anything is parsed.
    let big = vec![b' '; MAX_FILE_BYTES as usize + 1];
    let e = parse(&big, "x").unwrap_err();
    assert!(matches!(e, LoadError::TooLarge { .. }), "{e}");
    // A gzip bomb: small compressed, over the limit inflated.
    let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::best());
    std::io::Write::write_all(&mut gz, b"#VRML V2.0 utf8\n").unwrap();
    std::io::Write::write_all(&mut gz, &vec![b' '; MAX_FILE_BYTES as usize]).unwrap();
    let bomb = gz.finish().unwrap();
    assert!(bomb.len() < 100_000);
    let e = parse(&bomb, "x").unwrap_err();
    assert!(matches!(e, LoadError::TooLarge { .. }), "{e}");
    // Deep nesting.
    let deep = format!("#VRML V2.0 utf8\n{}", "Group { children [ ".repeat(10_000));
    let e = parse(deep.as_bytes(), "x").unwrap_err();
    assert!(matches!(e, LoadError::TooDeep { .. }), "{e}");
    // Bad numbers name the field and line.
    let e = parse(
        &x3d("", "<HAnimJoint name='humanoid_root' center='0 1e999 0'/>"),
        "x",
    )
    .unwrap_err();
    assert!(
        matches!(e, LoadError::BadValue { ref field, .. } if field.contains("center")),
        "{e}"
    );
    let e = parse(
        &x3d("", "<HAnimJoint name='humanoid_root' center='0 1'/>"),
        "x",
    )
    .unwrap_err();
    assert!(e.to_string().contains("expected 3 numbers"), "{e}");
    let e = load_file(Path::new("/nonexistent/avatar.wrl")).unwrap_err();
    assert!(matches!(e, LoadError::Io { .. }), "{e}");
}

#[test]
fn truncated_real_files_say_so() {
    for (dir, name) in [
        ("hanim_vrml", "NancyPrototypes.wrl"),
        ("hanim_x3d", "BoxMan.x3d"),
    ] {
        let Some(path) = testdata::require(&format!("{dir}/{name}")) else {
            continue;
        };
        let bytes = std::fs::read(path).unwrap();
        let e = parse(&bytes[..bytes.len() / 3], name).unwrap_err();
        assert!(matches!(e, LoadError::Truncated { .. }), "{name}: {e}");
    }
}

mod props {
    use super::*;
    use proptest::prelude::*;

    fn real_files() -> Vec<Vec<u8>> {
        let mut v = vec![DEFAULT_AVATAR_X3D.to_vec()];
        for (dir, ext) in [
            ("hanim_vrml", ".wrl"),
            ("hanim_x3d", ".x3d"),
            ("vrm", ".vrm"),
            ("vrm", ".glb"),
        ] {
            for f in testdata::files(dir, &[ext]).unwrap_or_default() {
                v.push(std::fs::read(f).unwrap());
            }
        }
        v
    }

    proptest! {
        // 64 cases by default; PROPTEST_CASES=N for a longer fuzz.
        #![proptest_config(ProptestConfig::with_cases(
            std::env::var("PROPTEST_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(64)
        ))]

        #[test]
        fn random_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..2048)) {
            let _ = parse(&bytes, "fuzz");
            let mut v = b"#VRML V2.0 utf8\n".to_vec();
            v.extend(&bytes);
            let _ = parse(&v, "fuzz");
            let mut g = b"glTF\x02\0\0\0".to_vec();
            g.extend((bytes.len() as u32 + 12).to_le_bytes());
            g.extend(&bytes);
            let _ = parse(&g, "fuzz");
        }

        #[test]
        fn mutated_real_files_never_panic(
            which in 0usize..8,
            cut in 0.0f64..1.0,
            edits in proptest::collection::vec((0.0f64..1.0, any::<u8>()), 0..8),
        ) {
            let files = real_files();
            let mut f = files[which % files.len()].clone();
            for (at, b) in edits {
                let i = ((f.len() as f64) * at) as usize;
                if i < f.len() {
                    f[i] = b;
                }
            }
            let n = ((f.len() as f64) * cut) as usize;
            let _ = parse(&f[..n], "fuzz");
            let _ = parse(&f, "fuzz");
        }
    }
}
