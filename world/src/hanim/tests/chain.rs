//! The whole transform chain: the same random skeleton (joints, sites and
//! each joint's segment geometry) written with centres only, with
//! translations only (under rotated, scaled Transforms, joint scales and a
//! transformed Humanoid), and mixed, in both X3D XML and VRML97, loads to
//! the same joints, sites, parts and surfaces.

use glam::{DAffine3, DQuat, DVec3, Vec3};
use proptest::prelude::*;

use super::super::*;

/// A small deterministic generator (splitmix64), seeded by proptest.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    /// Uniform in [a, b).
    fn f(&mut self, a: f64, b: f64) -> f64 {
        a + (b - a) * ((self.next() >> 11) as f64 / (1u64 << 53) as f64)
    }
    fn chance(&mut self, p: f64) -> bool {
        self.f(0.0, 1.0) < p
    }
    fn v(&mut self, r: f64) -> DVec3 {
        DVec3::new(self.f(-r, r), self.f(-r, r), self.f(-r, r))
    }
    fn rotation(&mut self, max_angle: f64) -> DQuat {
        let axis = loop {
            let a = self.v(1.0);
            if a.length() > 0.1 {
                break a.normalize();
            }
        };
        DQuat::from_axis_angle(axis, self.f(-max_angle, max_angle))
    }
    /// A scale for a node under `frame` that leaves the frame's overall
    /// scale between a half and double (as files in any units do: a 0.01
    /// Humanoid over centimetre joints), half the time stretched by up to
    /// a quarter along each axis. Frames magnifying a hundredfold would
    /// make the file's own digits, not the reader, the limit.
    fn scale(&mut self, frame: &DAffine3) -> DVec3 {
        let now = frame.matrix3.determinant().abs().cbrt();
        let s = DVec3::splat(self.f(0.5, 2.0) / now);
        if self.chance(0.5) {
            s
        } else {
            s * DVec3::new(self.f(0.8, 1.25), self.f(0.8, 1.25), self.f(0.8, 1.25))
        }
    }
}

/// A node's transform fields (VRML97 §6.52).
#[derive(Clone, Copy)]
struct Xf {
    t: DVec3,
    r: DQuat,
    s: DVec3,
    so: DQuat,
    c: DVec3,
}

impl Xf {
    const NONE: Xf = Xf {
        t: DVec3::ZERO,
        r: DQuat::IDENTITY,
        s: DVec3::ONE,
        so: DQuat::IDENTITY,
        c: DVec3::ZERO,
    };

    fn mat(&self) -> DAffine3 {
        DAffine3::from_translation(self.t + self.c)
            * DAffine3::from_quat(self.r * self.so)
            * DAffine3::from_scale(self.s)
            * DAffine3::from_quat(self.so.inverse())
            * DAffine3::from_translation(-self.c)
    }

    /// Random rotation, scale, scale orientation and centre, for a node
    /// under `frame`.
    fn random(rng: &mut Rng, frame: &DAffine3) -> Xf {
        Xf {
            t: rng.v(0.5),
            r: rng.rotation(std::f64::consts::PI),
            s: rng.scale(frame),
            so: rng.rotation(std::f64::consts::PI),
            c: rng.v(0.5),
        }
    }

    /// The fields as (name, value text), the defaults left out.
    fn fields(&self) -> Vec<(&'static str, String)> {
        let v = |v: DVec3| format!("{} {} {}", v.x, v.y, v.z);
        let q = |q: DQuat| {
            let (axis, angle) = q.to_axis_angle();
            format!("{} {} {} {angle}", axis.x, axis.y, axis.z)
        };
        let mut out = Vec::new();
        if self.t != DVec3::ZERO {
            out.push(("translation", v(self.t)));
        }
        if self.c != DVec3::ZERO {
            out.push(("center", v(self.c)));
        }
        if self.r != DQuat::IDENTITY {
            out.push(("rotation", q(self.r)));
        }
        if self.s != DVec3::ONE {
            out.push(("scale", v(self.s)));
        }
        if self.so != DQuat::IDENTITY {
            out.push(("scaleOrientation", q(self.so)));
        }
        out
    }
}

/// The skeleton: (name, parent, base position in metres).
const BONES: [(&str, Option<usize>, [f64; 3]); 22] = [
    ("humanoid_root", None, [0.0, 0.95, 0.0]),
    ("sacroiliac", Some(0), [0.0, 0.98, 0.0]),
    ("l_hip", Some(1), [0.09, 0.92, 0.0]),
    ("l_knee", Some(2), [0.09, 0.5, 0.0]),
    ("l_ankle", Some(3), [0.09, 0.08, 0.0]),
    ("l_metatarsal", Some(4), [0.09, 0.02, 0.12]),
    ("r_hip", Some(1), [-0.09, 0.92, 0.0]),
    ("r_knee", Some(6), [-0.09, 0.5, 0.0]),
    ("r_ankle", Some(7), [-0.09, 0.08, 0.0]),
    ("r_metatarsal", Some(8), [-0.09, 0.02, 0.12]),
    ("vl5", Some(0), [0.0, 1.08, 0.0]),
    ("l_shoulder", Some(10), [0.19, 1.44, 0.0]),
    ("l_elbow", Some(11), [0.19, 1.14, 0.0]),
    ("l_wrist", Some(12), [0.19, 0.88, 0.0]),
    ("l_middle3", Some(13), [0.19, 0.72, 0.01]),
    ("r_shoulder", Some(10), [-0.19, 1.44, 0.0]),
    ("r_elbow", Some(15), [-0.19, 1.14, 0.0]),
    ("r_wrist", Some(16), [-0.19, 0.88, 0.0]),
    ("r_middle3", Some(17), [-0.19, 0.72, 0.01]),
    ("skullbase", Some(10), [0.0, 1.6, 0.0]),
    ("l_eyeball", Some(19), [0.03, 1.66, 0.08]),
    ("r_eyeball", Some(19), [-0.03, 1.66, 0.08]),
];

/// Sites: (name, joint, base position).
const SITES: [(&str, usize, [f64; 3]); 2] = [
    ("r_hand_tip", 17, [-0.19, 0.70, 0.0]),
    ("skull_tip", 19, [0.0, 1.75, 0.0]),
];

/// One figure: where each joint and site is, and the points of each
/// joint's segment (a tetrahedron), all in the frame the Humanoid places.
struct Figure {
    joints: Vec<DVec3>,
    sites: Vec<DVec3>,
    shapes: Vec<[DVec3; 4]>,
}

impl Figure {
    fn random(rng: &mut Rng) -> Figure {
        let joints: Vec<DVec3> = BONES
            .iter()
            .map(|(_, _, p)| DVec3::from_array(*p) + rng.v(0.02))
            .collect();
        let sites = SITES
            .iter()
            .map(|(_, _, p)| DVec3::from_array(*p) + rng.v(0.01))
            .collect();
        let shapes = joints
            .iter()
            .map(|p| {
                let mut q = [DVec3::ZERO; 4];
                for (k, x) in q.iter_mut().enumerate() {
                    let e = if k == 0 {
                        DVec3::ZERO
                    } else {
                        DVec3::from_array(std::array::from_fn(
                            |a| if a + 1 == k { 0.03 } else { 0.0 },
                        ))
                    };
                    *x = *p + e + rng.v(0.005);
                }
                q
            })
            .collect();
        Figure {
            joints,
            sites,
            shapes,
        }
    }
}

#[derive(Clone, Copy, PartialEq, Debug)]
enum Way {
    Centres,
    Translations,
    Mixed,
}

/// A node of the written file.
enum Elem {
    Joint(&'static str, Xf, Vec<Elem>),
    Transform(Xf, Vec<Elem>),
    Site(&'static str, Xf),
    Segment(&'static str, Vec<Elem>),
    /// A Shape: the tetrahedron's points in its frame.
    Shape([DVec3; 4]),
}

/// Writes the figure one way: the Humanoid's transform and every node
/// below it chosen at random for the way, each joint's fields solved so
/// that it lands where the figure says.
fn build(fig: &Figure, way: Way, rng: &mut Rng) -> (Xf, Vec<Elem>) {
    let humanoid = match way {
        Way::Centres => Xf::NONE,
        Way::Translations => Xf::random(rng, &DAffine3::IDENTITY),
        Way::Mixed => Xf {
            t: rng.v(0.3),
            ..Xf::NONE
        },
    };
    let roots = (0..BONES.len())
        .filter(|&i| BONES[i].1.is_none())
        .map(|i| joint(fig, way, i, humanoid.mat(), rng))
        .collect();
    (humanoid, roots)
}

/// Joint `i` under a frame `frame`, possibly inside a Transform.
fn joint(fig: &Figure, way: Way, i: usize, frame: DAffine3, rng: &mut Rng) -> Elem {
    let wrap = way != Way::Centres && rng.chance(0.35);
    let wrapper = if wrap {
        Xf::random(rng, &frame)
    } else {
        Xf::NONE
    };
    let frame = frame * wrapper.mat();
    let v = frame.inverse().transform_point3(fig.joints[i]);
    let mut xf = Xf::NONE;
    match way {
        Way::Centres => xf.c = v,
        Way::Translations => xf.t = v,
        Way::Mixed => {
            xf.c = if rng.chance(0.5) { v } else { rng.v(1.0) };
            xf.t = v - xf.c;
        }
    }
    if way != Way::Centres && rng.chance(0.4) {
        xf.s = rng.scale(&frame);
        xf.so = rng.rotation(std::f64::consts::PI);
    }
    let jframe = frame * xf.mat();
    let mut kids = Vec::new();
    // Its segment, its shape sometimes inside a Transform of its own.
    let mut shape_frame = jframe;
    let shape_xf = if way == Way::Translations && rng.chance(0.5) {
        let x = Xf::random(rng, &jframe);
        shape_frame = jframe * x.mat();
        Some(x)
    } else {
        None
    };
    let inv = shape_frame.inverse();
    let shape = Elem::Shape(fig.shapes[i].map(|q| inv.transform_point3(q)));
    let seg = match shape_xf {
        Some(x) => vec![Elem::Transform(x, vec![shape])],
        None => vec![shape],
    };
    kids.push(Elem::Segment(BONES[i].0, seg));
    for (k, (name, j, _)) in SITES.iter().enumerate() {
        if *j != i {
            continue;
        }
        // The site's origin lands on its place: solve its translation.
        let mut s = if way == Way::Centres {
            Xf::NONE
        } else {
            Xf::random(rng, &jframe)
        };
        let want = jframe.inverse().transform_point3(fig.sites[k]);
        s.t = DVec3::ZERO;
        let origin = s.mat().transform_point3(DVec3::ZERO);
        s.t = want - origin;
        kids.push(Elem::Site(name, s));
    }
    for k in (0..BONES.len()).filter(|&k| BONES[k].1 == Some(i)) {
        kids.push(joint(fig, way, k, jframe, rng));
    }
    let j = Elem::Joint(BONES[i].0, xf, kids);
    if wrap {
        Elem::Transform(wrapper, vec![j])
    } else {
        j
    }
}

const FACES: &str = "0 1 2 -1 0 3 1 -1 1 3 2 -1 0 2 3 -1";

fn points(q: &[DVec3; 4]) -> String {
    q.iter()
        .map(|p| format!("{} {} {}", p.x, p.y, p.z))
        .collect::<Vec<_>>()
        .join(", ")
}

fn x3d_attrs(xf: &Xf) -> String {
    xf.fields()
        .iter()
        .map(|(k, v)| format!(" {k}='{v}'"))
        .collect()
}

fn x3d_elem(e: &Elem, top: bool, out: &mut String) {
    let container = if top {
        " containerField='skeleton'"
    } else {
        ""
    };
    let kids = |k: &[Elem], out: &mut String| {
        for c in k {
            x3d_elem(c, false, out);
        }
    };
    match e {
        Elem::Joint(name, xf, k) => {
            out.push_str(&format!(
                "<HAnimJoint name='{name}'{}{container}>",
                x3d_attrs(xf)
            ));
            kids(k, out);
            out.push_str("</HAnimJoint>");
        }
        Elem::Transform(xf, k) => {
            out.push_str(&format!("<Transform{}{container}>", x3d_attrs(xf)));
            kids(k, out);
            out.push_str("</Transform>");
        }
        Elem::Site(name, xf) => {
            out.push_str(&format!("<HAnimSite name='{name}'{}/>", x3d_attrs(xf)));
        }
        Elem::Segment(name, k) => {
            out.push_str(&format!("<HAnimSegment name='{name}'>"));
            kids(k, out);
            out.push_str("</HAnimSegment>");
        }
        Elem::Shape(q) => out.push_str(&format!(
            "<Shape><IndexedFaceSet coordIndex='{FACES}'><Coordinate point='{}'/>\
             </IndexedFaceSet></Shape>",
            points(q)
        )),
    }
}

fn x3d_file(h: &Xf, roots: &[Elem]) -> String {
    let mut out = format!(
        "<?xml version='1.0'?><X3D profile='Immersive'><Scene><HAnimHumanoid name='t' \
         version='2.0'{}>",
        x3d_attrs(h)
    );
    for r in roots {
        x3d_elem(r, true, &mut out);
    }
    out.push_str("</HAnimHumanoid></Scene></X3D>");
    out
}

fn vrml_fields(xf: &Xf) -> String {
    xf.fields()
        .iter()
        .map(|(k, v)| format!(" {k} {v}"))
        .collect()
}

fn vrml_elem(e: &Elem, out: &mut String) {
    let kids = |k: &[Elem], out: &mut String| {
        out.push_str(" children [\n");
        for c in k {
            vrml_elem(c, out);
        }
        out.push(']');
    };
    match e {
        Elem::Joint(name, xf, k) => {
            out.push_str(&format!("Joint {{ name \"{name}\"{}", vrml_fields(xf)));
            kids(k, out);
            out.push_str(" }\n");
        }
        Elem::Transform(xf, k) => {
            out.push_str(&format!("Transform {{{}", vrml_fields(xf)));
            kids(k, out);
            out.push_str(" }\n");
        }
        Elem::Site(name, xf) => {
            out.push_str(&format!("Site {{ name \"{name}\"{} }}\n", vrml_fields(xf)));
        }
        Elem::Segment(name, k) => {
            out.push_str(&format!("Segment {{ name \"{name}\""));
            kids(k, out);
            out.push_str(" }\n");
        }
        Elem::Shape(q) => out.push_str(&format!(
            "Shape {{ geometry IndexedFaceSet {{ coord Coordinate {{ point [ {} ] }} coordIndex [ \
             {FACES} ] }} }}\n",
            points(q)
        )),
    }
}

/// H-Anim 1.1's PROTO interfaces, each body a Transform (or Group).
const VRML_PROTOS: &str = "#VRML V2.0 utf8\n\
    PROTO Humanoid [ exposedField SFString name \"\" exposedField SFString version \"1.1\"\n\
      exposedField SFVec3f translation 0 0 0 exposedField SFRotation rotation 0 0 1 0\n\
      exposedField SFVec3f scale 1 1 1 exposedField SFRotation scaleOrientation 0 0 1 0\n\
      exposedField SFVec3f center 0 0 0 exposedField MFNode humanoidBody [ ] ]\n\
    { Transform { translation IS translation rotation IS rotation scale IS scale\n\
      scaleOrientation IS scaleOrientation center IS center children IS humanoidBody } }\n\
    PROTO Joint [ exposedField SFString name \"\" exposedField SFVec3f translation 0 0 0\n\
      exposedField SFRotation rotation 0 0 1 0 exposedField SFVec3f scale 1 1 1\n\
      exposedField SFRotation scaleOrientation 0 0 1 0 exposedField SFVec3f center 0 0 0\n\
      exposedField MFNode children [ ] ]\n\
    { Transform { translation IS translation rotation IS rotation scale IS scale\n\
      scaleOrientation IS scaleOrientation center IS center children IS children } }\n\
    PROTO Segment [ exposedField SFString name \"\" exposedField MFNode children [ ] ]\n\
    { Group { children IS children } }\n\
    PROTO Site [ exposedField SFString name \"\" exposedField SFVec3f translation 0 0 0\n\
      exposedField SFRotation rotation 0 0 1 0 exposedField SFVec3f scale 1 1 1\n\
      exposedField SFRotation scaleOrientation 0 0 1 0 exposedField SFVec3f center 0 0 0\n\
      exposedField MFNode children [ ] ]\n\
    { Transform { translation IS translation rotation IS rotation scale IS scale\n\
      scaleOrientation IS scaleOrientation center IS center children IS children } }\n";

fn vrml_file(h: &Xf, roots: &[Elem]) -> String {
    let mut out = format!(
        "{VRML_PROTOS}DEF H Humanoid {{ name \"t\"{} humanoidBody [\n",
        vrml_fields(h)
    );
    for r in roots {
        vrml_elem(r, &mut out);
    }
    out.push_str("] }\n");
    out
}

fn close(a: Vec3, b: Vec3) -> bool {
    (a - b).length() < 1e-5
}

/// Everything that must agree between two loads of the same figure.
fn same(a: &Avatar, b: &Avatar, what: &str) {
    assert_eq!(a.humanoid.joints.len(), b.humanoid.joints.len(), "{what}");
    for (x, y) in a.humanoid.joints.iter().zip(&b.humanoid.joints) {
        assert!(
            close(x.rest, y.rest),
            "{what}: {} {} vs {}",
            x.name,
            x.rest,
            y.rest
        );
    }
    for (x, y) in a.humanoid.sites.iter().zip(&b.humanoid.sites) {
        assert!(
            close(x.rest, y.rest),
            "{what}: site {} {} vs {}",
            x.name,
            x.rest,
            y.rest
        );
    }
    assert_eq!(a.body.served_by, b.body.served_by, "{what}");
    for (p, v) in &a.body.rest {
        assert!(
            close(*v, b.body.rest[p]),
            "{what}: {p:?} {v} vs {}",
            b.body.rest[p]
        );
    }
    assert!(
        (a.body.eye_height - b.body.eye_height).abs() < 1e-5,
        "{what}"
    );
    let (ga, gb) = (&a.geometry.surfaces, &b.geometry.surfaces);
    assert_eq!(ga.len(), gb.len(), "{what}: surfaces");
    for (s, t) in ga.iter().zip(gb) {
        assert_eq!(s.bind, t.bind, "{what}");
        assert_eq!(s.positions.len(), t.positions.len(), "{what}");
        for (p, q) in s.positions.iter().zip(&t.positions) {
            assert!(close(*p, *q), "{what}: vertex {p} vs {q}");
        }
    }
}

fn load_all(seed: u64) -> Vec<(String, Avatar)> {
    let mut rng = Rng(seed);
    let fig = Figure::random(&mut rng);
    let mut out = Vec::new();
    for way in [Way::Centres, Way::Translations, Way::Mixed] {
        let (h, roots) = build(&fig, way, &mut rng);
        for (syntax, text) in [
            ("X3D", x3d_file(&h, &roots)),
            ("VRML", vrml_file(&h, &roots)),
        ] {
            let a = parse(text.as_bytes(), "t")
                .unwrap_or_else(|e| panic!("{way:?} {syntax}: {e}\n{text}"));
            out.push((format!("{way:?} in {syntax}"), a));
        }
    }
    out
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(
        std::env::var("PROPTEST_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(64)
    ))]

    #[test]
    fn a_skeleton_placed_by_centres_translations_or_both_loads_the_same(seed in any::<u64>()) {
        let all = load_all(seed);
        let (_, first) = &all[0];
        // The centres-only file is the figure itself, moved onto the floor.
        let mut rng = Rng(seed);
        let fig = Figure::random(&mut rng);
        let shift = first.humanoid.joints[0].rest - fig.joints[0].as_vec3();
        for (i, j) in first.humanoid.joints.iter().enumerate() {
            prop_assert!(close(j.rest, fig.joints[i].as_vec3() + shift), "{} {}", j.name, j.rest);
        }
        for (name, a) in &all[1..] {
            same(first, a, name);
        }
    }
}

#[test]
fn translation_placed_joints_under_rotated_parents_are_where_their_frames_put_them() {
    // The forearm hangs from an elbow whose frame is turned a quarter
    // round X: its translation (0, 0, 0.26) in that frame points down.
    let text = "<?xml version='1.0'?><X3D><Scene><HAnimHumanoid name='t'>\
        <HAnimJoint name='humanoid_root' translation='0 0.95 0' containerField='skeleton'>\
        <HAnimJoint name='l_shoulder' translation='0.19 0.49 0'>\
        <HAnimJoint name='l_elbow' translation='0 -0.3 0' rotation='1 0 0 1.5707963'>\
        <HAnimJoint name='l_wrist' translation='0 0 0.26'/></HAnimJoint></HAnimJoint>\
        <HAnimJoint name='l_hip' translation='0.09 -0.03 0'><HAnimJoint name='l_knee' translation='0 -0.42 0'>\
        <HAnimJoint name='l_ankle' translation='0 -0.42 0'/></HAnimJoint></HAnimJoint>\
        <HAnimJoint name='r_hip' translation='-0.09 -0.03 0'><HAnimJoint name='r_knee' translation='0 -0.42 0'>\
        <HAnimJoint name='r_ankle' translation='0 -0.42 0'/></HAnimJoint></HAnimJoint>\
        <HAnimJoint name='skullbase' translation='0 0.65 0'/>\
        </HAnimJoint></HAnimHumanoid></Scene></X3D>";
    let a = parse(text.as_bytes(), "t").unwrap();
    let w = a.body.rest[&Part::LWrist];
    assert!((w - Vec3::new(0.19, 0.88, 0.0)).length() < 1e-4, "{w}");
    assert!(
        a.warnings
            .iter()
            .any(|w| w.contains("rotations shape the skeleton")),
        "{:?}",
        a.warnings
    );
}

#[test]
fn a_rotated_end_joint_moves_no_joint_and_keeps_its_rotation() {
    // The wrist's rotation turns only its segment's box.
    let text = "<?xml version='1.0'?><X3D><Scene><HAnimHumanoid name='t'>\
        <HAnimJoint name='humanoid_root' center='0 0.95 0' containerField='skeleton'>\
        <HAnimJoint name='l_hip' center='0.09 0.92 0'><HAnimJoint name='l_knee' center='0.09 0.5 0'>\
        <HAnimJoint name='l_ankle' center='0.09 0.08 0'/></HAnimJoint></HAnimJoint>\
        <HAnimJoint name='r_hip' center='-0.09 0.92 0'><HAnimJoint name='r_knee' center='-0.09 0.5 0'>\
        <HAnimJoint name='r_ankle' center='-0.09 0.08 0'/></HAnimJoint></HAnimJoint>\
        <HAnimJoint name='l_shoulder' center='0.19 1.44 0'><HAnimJoint name='l_elbow' center='0.19 1.14 0'>\
        <HAnimJoint name='l_wrist' center='0.19 0.88 0' rotation='0 0 1 1.5707963'>\
        <HAnimSegment name='l_hand'><Transform translation='0.19 0.78 0'><Shape>\
        <Box size='0.02 0.2 0.02'/></Shape></Transform></HAnimSegment>\
        </HAnimJoint></HAnimJoint></HAnimJoint>\
        <HAnimJoint name='skullbase' center='0 1.6 0'/>\
        </HAnimJoint></HAnimHumanoid></Scene></X3D>";
    let a = parse(text.as_bytes(), "t").unwrap();
    assert!(
        a.warnings.iter().any(|w| w.contains("move no joint")),
        "{:?}",
        a.warnings
    );
    // Turned a quarter about the wrist: the hand's box lies along X.
    let pts: Vec<Vec3> = a
        .geometry
        .surfaces
        .iter()
        .flat_map(|s| s.positions.iter().copied())
        .collect();
    let span = |f: fn(&Vec3) -> f32| {
        pts.iter().map(f).fold(f32::MIN, f32::max) - pts.iter().map(f).fold(f32::MAX, f32::min)
    };
    assert!(
        (span(|p| p.x) - 0.2).abs() < 1e-4 && (span(|p| p.y) - 0.02).abs() < 1e-4,
        "{} {}",
        span(|p| p.x),
        span(|p| p.y)
    );
}

#[test]
fn a_zero_joint_scale_is_refused_naming_the_field() {
    let text = "<?xml version='1.0'?><X3D><Scene><HAnimHumanoid name='t'>\
        <HAnimJoint name='humanoid_root' center='0 1 0' scale='1 0 1' containerField='skeleton'/>\
        </HAnimHumanoid></Scene></X3D>";
    let e = parse(text.as_bytes(), "t").unwrap_err();
    assert!(
        matches!(&e, LoadError::BadValue { field, .. } if field == "HAnimJoint.scale"),
        "{e}"
    );
}
