//! The writer against the default avatar, the real files, and hand-made
//! bodies: the GLB layout, the skin contract, weights, colours.

use super::*;
use crate::hanim::{default_avatar, load_file, parse};
use crate::testdata;

/// An accessor's floats (or bytes as floats), by index.
fn floats(doc: &Value, bin: &[u8], accessor: usize) -> Vec<f32> {
    let a = &doc["accessors"][accessor];
    let v = &doc["bufferViews"][a["bufferView"].as_u64().unwrap() as usize];
    let off = v["byteOffset"].as_u64().unwrap() as usize;
    let len = v["byteLength"].as_u64().unwrap() as usize;
    let bytes = &bin[off..off + len];
    match a["componentType"].as_u64().unwrap() {
        5126 => bytes
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
            .collect(),
        5121 => bytes.iter().map(|b| f32::from(*b)).collect(),
        5123 => bytes
            .chunks_exact(2)
            .map(|c| f32::from(u16::from_le_bytes(c.try_into().unwrap())))
            .collect(),
        5125 => bytes
            .chunks_exact(4)
            .map(|c| u32::from_le_bytes(c.try_into().unwrap()) as f32)
            .collect(),
        t => panic!("component type {t}"),
    }
}

fn primitives(doc: &Value) -> Vec<Value> {
    doc["meshes"][0]["primitives"].as_array().unwrap().clone()
}

fn attr(p: &Value, name: &str) -> Option<usize> {
    p["attributes"][name].as_u64().map(|x| x as usize)
}

#[test]
fn the_layout_is_a_glb_with_aligned_chunks() {
    let g = write(&default_avatar()).unwrap();
    let b = &g.bytes;
    assert_eq!(&b[0..4], b"glTF");
    assert_eq!(u32::from_le_bytes(b[4..8].try_into().unwrap()), 2);
    assert_eq!(
        u32::from_le_bytes(b[8..12].try_into().unwrap()) as usize,
        b.len()
    );
    let jlen = u32::from_le_bytes(b[12..16].try_into().unwrap()) as usize;
    assert_eq!(&b[16..20], b"JSON");
    assert_eq!(jlen % 4, 0);
    assert_eq!(&b[20 + jlen + 4..20 + jlen + 8], b"BIN\0");
    assert_eq!(b.len() % 4, 0);
    let (doc, bin) = unpack(b).unwrap();
    assert_eq!(doc["asset"]["version"], "2.0");
    assert_eq!(
        doc["buffers"][0]["byteLength"].as_u64().unwrap() as usize,
        bin.len()
    );
    for v in doc["bufferViews"].as_array().unwrap() {
        assert_eq!(v["byteOffset"].as_u64().unwrap() % 4, 0);
    }
    assert!(
        unpack(&b[..b.len() - 4]).is_none(),
        "a truncated file is no GLB"
    );
}

#[test]
fn the_skin_follows_the_contract() {
    let a = default_avatar();
    let g = write(&a).unwrap();
    let (doc, bin) = unpack(&g.bytes).unwrap();
    let parts: Vec<Part> = Part::ALL.into_iter().filter(|p| a.body.has(*p)).collect();
    let skin = &doc["skins"][0];
    let joints: Vec<usize> = skin["joints"]
        .as_array()
        .unwrap()
        .iter()
        .map(|j| j.as_u64().unwrap() as usize)
        .collect();
    assert_eq!(joints.len(), parts.len());
    assert_eq!(g.joints, parts.len());
    let nodes = doc["nodes"].as_array().unwrap();
    let names: Vec<String> = serde_json::from_str(&serde_json::to_string(&parts).unwrap()).unwrap();
    let ibm = floats(
        &doc,
        bin,
        skin["inverseBindMatrices"].as_u64().unwrap() as usize,
    );
    for (k, (&j, p)) in joints.iter().zip(&parts).enumerate() {
        let n = &nodes[j];
        assert_eq!(n["name"].as_str().unwrap(), names[k]);
        assert!(n.get("rotation").is_none() && n.get("scale").is_none());
        let t: Vec<f32> = serde_json::from_value(n["translation"].clone()).unwrap();
        let want = match a.body.parent(*p) {
            Some(q) => a.body.rest[p] - a.body.rest[&q],
            None => a.body.rest[p],
        };
        assert!((Vec3::from_slice(&t) - want).length() < 1e-6, "{p:?}");
        // The parent's children hold it.
        if let Some(q) = a.body.parent(*p) {
            let qi = parts.iter().position(|x| *x == q).unwrap();
            let kids = nodes[joints[qi]]["children"].as_array().unwrap();
            assert!(kids.iter().any(|c| c.as_u64() == Some(j as u64)), "{p:?}");
        }
        let m = &ibm[16 * k..16 * k + 16];
        assert!((Vec3::new(m[12], m[13], m[14]) + a.body.rest[p]).length() < 1e-6);
    }
    let top = doc["scenes"][0]["nodes"].as_array().unwrap();
    let pelvis = joints[0] as u64;
    assert!(top.iter().any(|n| n.as_u64() == Some(pelvis)));
    assert_eq!(nodes[pelvis as usize]["name"], "pelvis");
    assert!(
        (g.height - a.measures().standing_height).abs() < 0.02,
        "{}",
        g.height
    );
    assert!(!g.generated, "the default avatar has its own boxes");
}

/// Every vertex's weights sum to 1 over distinct joints of the skin.
fn weights_are_normalised(g: &Glb) {
    let (doc, bin) = unpack(&g.bytes).unwrap();
    let n_joints = doc["skins"][0]["joints"].as_array().unwrap().len();
    for p in primitives(&doc) {
        let w = floats(&doc, bin, attr(&p, "WEIGHTS_0").unwrap());
        let j = floats(&doc, bin, attr(&p, "JOINTS_0").unwrap());
        assert_eq!(w.len(), j.len());
        for (w, j) in w.chunks(4).zip(j.chunks(4)) {
            assert!((w.iter().sum::<f32>() - 1.0).abs() < 1e-5, "{w:?}");
            for k in 0..4 {
                assert!((j[k] as usize) < n_joints);
                if w[k] > 0.0 {
                    assert!(!(0..k).any(|i| w[i] > 0.0 && j[i] == j[k]), "{j:?} {w:?}");
                }
            }
        }
    }
}

#[test]
fn weights_sum_to_one_rigid_generated_and_skinned() {
    weights_are_normalised(&write(&default_avatar()).unwrap());
    let mut bare = default_avatar();
    bare.geometry = Geometry::default();
    let g = write(&bare).unwrap();
    assert!(g.generated);
    assert!((g.height - bare.measures().standing_height).abs() < 0.01);
    weights_are_normalised(&g);
    // BoxMan's skin blends joints (0.5 at the knees).
    if let Some(f) = testdata::require("hanim_x3d/BoxMan.x3d") {
        let a = load_file(&f).unwrap();
        let g = write(&a).unwrap();
        weights_are_normalised(&g);
        let (doc, bin) = unpack(&g.bytes).unwrap();
        let blended = primitives(&doc).iter().any(|p| {
            floats(&doc, bin, attr(p, "WEIGHTS_0").unwrap())
                .chunks(4)
                .any(|w| w[1] > 0.0)
        });
        assert!(blended, "no vertex of BoxMan's skin has two joints");
    }
}

#[test]
fn a_body_without_a_pelvis_is_refused() {
    let mut a = default_avatar();
    a.body.rest.remove(&Part::Pelvis);
    assert_eq!(write(&a).unwrap_err(), GlbError::NoPelvis);
}

#[test]
fn vertex_colours_and_transparency_become_gltf_materials() {
    let x3d = r#"<X3D><Scene><HAnimHumanoid name='t' info='"eyeHeight=1.6"'>
      <HAnimJoint name='humanoid_root' center='0 0.9 0' containerField='skeleton'>
       <HAnimJoint name='sacroiliac' center='0 0.95 0'>
        <HAnimSegment name='pelvis'><Shape><Appearance><Material diffuseColor='1 0 0' transparency='0.25'/></Appearance>
          <IndexedFaceSet coordIndex='0 1 2 -1' colorPerVertex='false'>
            <Coordinate point='0 1 0, 0.1 1 0, 0 1.1 0'/><Color color='0 1 0'/></IndexedFaceSet></Shape>
         <Shape><Appearance><Material diffuseColor='1 0 0' transparency='0.25'/></Appearance><Sphere radius='0.1'/></Shape>
        </HAnimSegment>
        <HAnimJoint name='l_hip' center='0.1 0.9 0'><HAnimJoint name='l_knee' center='0.1 0.5 0'>
         <HAnimJoint name='l_ankle' center='0.1 0.08 0'/></HAnimJoint></HAnimJoint>
        <HAnimJoint name='r_hip' center='-0.1 0.9 0'><HAnimJoint name='r_knee' center='-0.1 0.5 0'>
         <HAnimJoint name='r_ankle' center='-0.1 0.08 0'/></HAnimJoint></HAnimJoint>
        <HAnimJoint name='vl5' center='0 1.1 0'><HAnimJoint name='skullbase' center='0 1.5 0'/></HAnimJoint>
       </HAnimJoint></HAnimJoint></HAnimHumanoid></Scene></X3D>"#;
    let a = parse(x3d.as_bytes(), "t").unwrap();
    let g = write(&a).unwrap();
    let (doc, bin) = unpack(&g.bytes).unwrap();
    let mats = doc["materials"].as_array().unwrap();
    assert_eq!(mats.len(), 2, "{mats:?}");
    let prims = primitives(&doc);
    let coloured = prims.iter().find(|p| attr(p, "COLOR_0").is_some()).unwrap();
    let c = floats(&doc, bin, attr(coloured, "COLOR_0").unwrap());
    assert_eq!(&c[0..4], &[0.0, 1.0, 0.0, 1.0]);
    let m = &mats[coloured["material"].as_u64().unwrap() as usize];
    assert_eq!(
        m["pbrMetallicRoughness"]["baseColorFactor"],
        json!([1.0, 1.0, 1.0, 0.75])
    );
    assert_eq!(m["alphaMode"], "BLEND");
    let plain = prims.iter().find(|p| attr(p, "COLOR_0").is_none()).unwrap();
    let m = &mats[plain["material"].as_u64().unwrap() as usize];
    assert_eq!(
        m["pbrMetallicRoughness"]["baseColorFactor"],
        json!([1.0, 0.0, 0.0, 0.75])
    );
    // Both ride on the pelvis (sacroiliac serves it).
    let j = floats(&doc, bin, attr(plain, "JOINTS_0").unwrap());
    assert!(j.chunks(4).all(|j| j[0] == 0.0));
}

/// A colour as the glb stores it (linear) from the file's (sRGB).
fn lin(c: [f32; 3]) -> [f32; 3] {
    linear(Vec3::from_array(c))
}

#[test]
fn nancy_carries_her_materials_colours() {
    let Some(f) = testdata::require("hanim_vrml/NancyPrototypes.wrl") else {
        return;
    };
    let a = load_file(&f).unwrap();
    let g = write(&a).unwrap();
    assert!(!g.generated);
    let (doc, bin) = unpack(&g.bytes).unwrap();
    let mats = doc["materials"].as_array().unwrap();
    // Skin, shirt (red), trousers (blue), as NancyPrototypes.wrl declares
    // them (Skin_Color, Shirt_Color, Pants_Color), each drawn.
    for (name, rgb) in [
        ("Skin_Color", [0.749, 0.601, 0.462]),
        ("Shirt_Color", [0.6, 0.0745, 0.1137]),
        ("Pants_Color", [0.054, 0.233, 0.39]),
    ] {
        let want = lin(rgb);
        let used = primitives(&doc).iter().any(|p| {
            let m = &mats[p["material"].as_u64().unwrap() as usize];
            let f: Vec<f32> =
                serde_json::from_value(m["pbrMetallicRoughness"]["baseColorFactor"].clone())
                    .unwrap();
            m["name"] == name
                && f.iter().zip(want).all(|(a, b)| (a - b).abs() < 1e-4)
                && floats(&doc, bin, attr(p, "POSITION").unwrap()).len() > 30
        });
        assert!(used, "no primitive drawn in {name} {want:?}: {mats:?}");
    }
    // Her head's colours per face (skin, blue eyes, red lips) as COLOR_0.
    let head = primitives(&doc)
        .into_iter()
        .find(|p| attr(p, "COLOR_0").is_some())
        .expect("the head's colours");
    let c = floats(&doc, bin, attr(&head, "COLOR_0").unwrap());
    let has = |rgb: [f32; 3]| {
        let w = lin(rgb);
        c.chunks(4)
            .any(|x| (0..3).all(|i| (x[i] - w[i]).abs() < 1e-4))
    };
    assert!(
        has([0.749, 0.601, 0.462]) && has([0.1735, 0.2602, 0.749]) && has([0.6364, 0.133, 0.1526])
    );
    assert!(
        (g.height - a.measures().standing_height).abs() < 0.02,
        "{} vs {}",
        g.height,
        a.measures().standing_height
    );
}

#[test]
fn posing_the_joint_nodes_as_a_pose_moves_the_mesh_as_the_rig_does() {
    use crate::anim::pose::{Pose, Rig};
    use glam::{Mat4, Quat};
    let a = default_avatar();
    let rig = Rig::new(a.body.clone()).unwrap();
    let g = write(&a).unwrap();
    let (doc, bin) = unpack(&g.bytes).unwrap();
    let nodes = doc["nodes"].as_array().unwrap();
    let joints: Vec<usize> = doc["skins"][0]["joints"]
        .as_array()
        .unwrap()
        .iter()
        .map(|j| j.as_u64().unwrap() as usize)
        .collect();
    let part_of = |node: usize| {
        let name = nodes[node]["name"].as_str().unwrap();
        Part::ALL
            .into_iter()
            .find(|p| joint_name(*p) == name)
            .unwrap()
    };
    let mut pose = Pose::rest(a.body.rest[&Part::Pelvis] + Vec3::new(0.5, 0.1, -2.0));
    pose.root_rot = Quat::from_rotation_y(0.7) * Quat::from_rotation_x(0.1);
    for (k, p) in Part::ALL.into_iter().enumerate() {
        let axis = Vec3::new(1.0, (k as f32).sin(), (k as f32 * 0.7).cos()).normalize();
        pose.set(p, Quat::from_axis_angle(axis, 0.3 + 0.05 * k as f32));
    }
    // The node tree, each node's rotation set from the pose.
    let mut world = vec![Mat4::IDENTITY; nodes.len()];
    let mut stack = vec![(joints[0], Mat4::IDENTITY)];
    while let Some((n, parent)) = stack.pop() {
        let p = part_of(n);
        let t: Vec<f32> = serde_json::from_value(nodes[n]["translation"].clone()).unwrap();
        let local = if p == Part::Pelvis {
            Mat4::from_rotation_translation(pose.root_rot, pose.root_pos)
        } else {
            Mat4::from_rotation_translation(pose.get(p), Vec3::from_slice(&t))
        };
        world[n] = parent * local;
        for c in nodes[n]["children"].as_array().into_iter().flatten() {
            stack.push((c.as_u64().unwrap() as usize, world[n]));
        }
    }
    let ibm = floats(
        &doc,
        bin,
        doc["skins"][0]["inverseBindMatrices"].as_u64().unwrap() as usize,
    );
    let fk = rig.world(&pose);
    let mut checked = 0;
    for prim in primitives(&doc) {
        let pos = floats(&doc, bin, attr(&prim, "POSITION").unwrap());
        let js = floats(&doc, bin, attr(&prim, "JOINTS_0").unwrap());
        for (v, j) in pos.chunks(3).zip(js.chunks(4)) {
            let v = Vec3::from_slice(v);
            let k = j[0] as usize;
            let m = world[joints[k]]
                * Mat4::from_cols_array(ibm[16 * k..16 * k + 16].try_into().unwrap());
            let skinned = m.transform_point3(v);
            let p = part_of(joints[k]);
            let want = fk.pos(p) + fk.rot(p) * (v - a.body.rest[&p]);
            assert!(
                (skinned - want).length() < 1e-4,
                "{p:?}: {skinned} vs {want}"
            );
            checked += 1;
        }
    }
    assert!(checked > 100);
}
