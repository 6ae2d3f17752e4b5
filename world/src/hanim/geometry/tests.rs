//! The geometry walk on a hand-made humanoid: shared shapes drawn at each
//! use, one level of a LOD, the chosen child of a Switch, each shape bound
//! to the part its joint serves (or its nearest animated ancestor's), and
//! what is not drawn said.

use super::*;
use crate::hanim::parse;

const FILE: &str = r#"<X3D><Scene><HAnimHumanoid name='t' info='"eyeHeight=1.6"'>
  <HAnimJoint name='humanoid_root' center='0 0.9 0' containerField='skeleton'>
   <HAnimJoint name='sacroiliac' center='0 0.95 0'>
    <HAnimSegment name='pelvis'>
     <Transform translation='0 1 0'><Shape DEF='ball'><Sphere radius='0.1'/></Shape></Transform>
     <Transform translation='0 1.2 0'><Shape USE='ball'/></Transform>
     <LOD><Shape><Box/></Shape><Shape><Cone/></Shape></LOD>
     <Switch whichChoice='1'><Shape><Box/></Shape><Shape><Cylinder/></Shape></Switch>
     <Switch><Shape><Box/></Shape></Switch>
     <Shape><Text string='"hi"'/></Shape>
    </HAnimSegment>
    <HAnimJoint name='l_hip' center='0.1 0.9 0'><HAnimJoint name='l_knee' center='0.1 0.5 0'>
     <HAnimSegment name='l_calf'><Shape><Box size='0.1 0.4 0.1'/></Shape></HAnimSegment>
     <HAnimJoint name='l_ankle' center='0.1 0.08 0'/></HAnimJoint></HAnimJoint>
    <HAnimJoint name='r_hip' center='-0.1 0.9 0'><HAnimJoint name='r_knee' center='-0.1 0.5 0'>
     <HAnimJoint name='r_ankle' center='-0.1 0.08 0'/></HAnimJoint></HAnimJoint>
    <HAnimJoint name='vl5' center='0 1.1 0'>
     <HAnimJoint name='vl3' center='0 1.2 0'>
      <HAnimSegment name='l3'><Shape><Box size='0.1 0.1 0.1'/></Shape></HAnimSegment>
      <HAnimJoint name='skullbase' center='0 1.5 0'/></HAnimJoint></HAnimJoint>
   </HAnimJoint></HAnimJoint></HAnimHumanoid></Scene></X3D>"#;

/// The middle of a surface's bounding box.
fn centre(s: &Surface) -> Vec3 {
    let lo = s
        .positions
        .iter()
        .fold(Vec3::splat(f32::MAX), |a, p| a.min(*p));
    let hi = s
        .positions
        .iter()
        .fold(Vec3::splat(f32::MIN), |a, p| a.max(*p));
    (lo + hi) * 0.5
}

#[test]
fn shapes_are_drawn_where_and_on_what_the_file_puts_them() {
    let a = parse(FILE.as_bytes(), "t").unwrap();
    let g = &a.geometry;
    let kinds: Vec<(usize, Bind)> = g
        .surfaces
        .iter()
        .map(|s| (s.positions.len(), s.bind.clone()))
        .collect();
    // The ball twice, the LOD's box, the Switch's cylinder, the calf, l3.
    assert_eq!(g.surfaces.len(), 6, "{kinds:?}");
    let sphere = prims::sphere(1.0).positions.len();
    let cyl = prims::cylinder(1.0, 1.0, true, true, true).positions.len();
    let counts: Vec<usize> = g.surfaces.iter().map(|s| s.positions.len()).collect();
    assert_eq!(&counts[..4], &[sphere, sphere, 24, cyl]);
    assert!((centre(&g.surfaces[0]) - Vec3::new(0.0, 1.0, 0.0)).length() < 1e-4);
    assert!((centre(&g.surfaces[1]) - Vec3::new(0.0, 1.2, 0.0)).length() < 1e-4);
    for s in &g.surfaces[..4] {
        assert_eq!(s.bind, Bind::Rigid(Part::Pelvis));
    }
    assert_eq!(g.surfaces[4].bind, Bind::Rigid(Part::LKnee));
    // A joint's centre is only its pivot: the calf's box stays where the
    // file puts it, at the humanoid's origin.
    assert!(centre(&g.surfaces[4]).length() < 1e-4);
    // vl3 serves nothing: its box rides on vl5's part, the lower back.
    assert_eq!(g.surfaces[5].bind, Bind::Rigid(Part::LowerBack));
    assert!(
        a.warnings.iter().any(|w| w.contains("a Text is not drawn")),
        "{:?}",
        a.warnings
    );
    // Shapes without a Material are unlit white.
    assert!(g.looks.iter().all(|l| !l.lit && l.diffuse == Vec3::ONE));
}

#[test]
fn weights_keep_the_heaviest_four_and_sum_to_one() {
    let w = weights(
        vec![
            (Part::LHip, 0.1),
            (Part::LKnee, 2.0),
            (Part::Pelvis, 1.0),
            (Part::LAnkle, 0.5),
            (Part::LToes, 0.4),
            (Part::RHip, 0.0),
        ],
        || Part::Head,
    );
    assert_eq!(w.len(), 4);
    assert_eq!(w[0].0, Part::LKnee);
    assert!((w.iter().map(|x| x.1).sum::<f32>() - 1.0).abs() < 1e-6);
    assert!(!w.iter().any(|x| x.0 == Part::LHip));
    assert_eq!(
        weights(vec![(Part::LHip, 0.0)], || Part::Head),
        vec![(Part::Head, 1.0)]
    );
}
