//! A body for a file without usable geometry: capsules for the limbs,
//! boxes for the trunk and feet, an ellipsoid for the head, sized by the
//! body's own joints and standing height (soles on y = 0, the crown at the
//! standing height), each shape rigid on the part it belongs to.

use glam::{Quat, Vec2, Vec3};

use super::super::geometry::prims;
use super::super::geometry::{Bind, Geometry, Look, Surface};
use crate::body::{Body, Part};

/// Skin, shirt, trousers, shoes.
const SKIN: usize = 0;
const SHIRT: usize = 1;
const TROUSERS: usize = 2;
const SHOES: usize = 3;

fn looks() -> Vec<Look> {
    vec![
        Look::plain("skin", Vec3::new(0.87, 0.68, 0.56)),
        Look::plain("shirt", Vec3::new(0.30, 0.45, 0.65)),
        Look::plain("trousers", Vec3::new(0.22, 0.22, 0.28)),
        Look::plain("shoes", Vec3::new(0.15, 0.10, 0.08)),
    ]
}

/// Segments around a capsule, and bands from its pole to its equator.
const SLICES: u32 = 12;
const RINGS: u32 = 4;

/// A capsule from `a` to `b` of radius `r`.
fn capsule(a: Vec3, b: Vec3, r: f32, look: usize, part: Part) -> Surface {
    let half = (b - a).length() * 0.5;
    let rings = RINGS;
    let mut positions = Vec::new();
    let mut normals = Vec::new();
    // Upper hemisphere lifted by half the length, lower lowered; the two
    // equators make the cylinder between.
    let mut rows = Vec::new();
    for i in 0..=rings {
        rows.push((std::f32::consts::FRAC_PI_2 * i as f32 / rings as f32, half));
    }
    for i in rings..=2 * rings {
        rows.push((std::f32::consts::FRAC_PI_2 * i as f32 / rings as f32, -half));
    }
    for (theta, dy) in &rows {
        for j in 0..=SLICES {
            let phi = std::f32::consts::TAU * j as f32 / SLICES as f32;
            let n = Vec3::new(
                -theta.sin() * phi.sin(),
                theta.cos(),
                -theta.sin() * phi.cos(),
            );
            positions.push(n * r + Vec3::Y * *dy);
            normals.push(n);
        }
    }
    let row = SLICES + 1;
    let mut triangles = Vec::new();
    for i in 0..rows.len() as u32 - 1 {
        for j in 0..SLICES {
            let a = i * row + j;
            let (b, c, d) = (a + row, a + row + 1, a + 1);
            if i > 0 {
                triangles.push([a, b, d]);
            }
            if i + 2 < rows.len() as u32 {
                triangles.push([d, b, c]);
            }
        }
    }
    let q = Quat::from_rotation_arc(Vec3::Y, (b - a).normalize_or(Vec3::Y));
    let mid = (a + b) * 0.5;
    Surface {
        look,
        positions: positions.iter().map(|p| mid + q * *p).collect(),
        normals: normals.iter().map(|n| q * *n).collect(),
        colors: None,
        uvs: None,
        triangles,
        bind: Bind::Rigid(part),
    }
}

/// An axis-aligned box between `lo` and `hi`.
fn block(lo: Vec3, hi: Vec3, look: usize, part: Part) -> Surface {
    let m = prims::cuboid((hi - lo).abs());
    let c = (lo + hi) * 0.5;
    Surface {
        look,
        positions: m.positions.iter().map(|p| *p + c).collect(),
        normals: m.normals,
        colors: None,
        uvs: None,
        triangles: m.triangles,
        bind: Bind::Rigid(part),
    }
}

/// An ellipsoid of radii `r` about `c`.
fn ellipsoid(c: Vec3, r: Vec3, look: usize, part: Part) -> Surface {
    let m = prims::sphere(1.0);
    Surface {
        look,
        positions: m.positions.iter().map(|p| c + *p * r).collect(),
        normals: m.normals.iter().map(|n| (*n / r).normalize()).collect(),
        colors: None,
        uvs: None::<Vec<Vec2>>,
        triangles: m.triangles,
        bind: Bind::Rigid(part),
    }
}

/// The generated body (see the module's doc).
#[must_use]
pub fn generate(body: &Body) -> Geometry {
    use Part::*;
    let m = body.measures();
    let h = m.standing_height;
    let at = |p: Part| body.rest.get(&p).copied();
    let mut s = Vec::new();
    let limb = |s: &mut Vec<Surface>, from: Part, to: Part, r: f32, look: usize| {
        if let (Some(a), Some(b)) = (at(from), at(to)) {
            s.push(capsule(a, b, r, look, from));
        }
    };
    for (hip, knee, ankle) in [(LHip, LKnee, LAnkle), (RHip, RKnee, RAnkle)] {
        limb(&mut s, hip, knee, 0.042 * h, TROUSERS);
        limb(&mut s, knee, ankle, 0.031 * h, TROUSERS);
    }
    for (sh, el, wr, tip) in [
        (LShoulder, LElbow, LWrist, LHandTip),
        (RShoulder, RElbow, RWrist, RHandTip),
    ] {
        limb(&mut s, sh, el, 0.026 * h, SHIRT);
        limb(&mut s, el, wr, 0.021 * h, SKIN);
        limb(&mut s, wr, tip, 0.018 * h, SKIN);
        if let (Some(a), Some(q)) = (at(sh), body.parent(sh)) {
            s.push(capsule(body.rest[&q].lerp(a, 0.35), a, 0.03 * h, SHIRT, q));
        }
    }
    // Feet: a block from the heel to the toes joint on the ankle, and on
    // to the tip on the toes.
    for (ankle, toes) in [(LAnkle, LToes), (RAnkle, RToes)] {
        let Some(a) = at(ankle) else { continue };
        let w = 0.05 * h;
        let top = a.y + 0.02 * h;
        let heel = a.z - 0.04 * h;
        let ball = at(toes).map_or(a.z + 0.1 * h, |t| t.z.max(a.z + 0.02 * h));
        s.push(block(
            Vec3::new(a.x - w / 2.0, 0.0, heel),
            Vec3::new(a.x + w / 2.0, top, ball),
            SHOES,
            ankle,
        ));
        let tip_part = if body.has(toes) { toes } else { ankle };
        s.push(block(
            Vec3::new(a.x - w / 2.0, 0.0, ball),
            Vec3::new(a.x + w / 2.0, (top * 0.5).max(0.02 * h), ball + 0.045 * h),
            SHOES,
            tip_part,
        ));
    }
    // The trunk: blocks up the spine, from the hips to the shoulders.
    let hip_y = m.leg_length;
    let shoulder_y = [LShoulder, RShoulder]
        .iter()
        .filter_map(|p| at(*p).map(|v| v.y))
        .fold(f32::NAN, f32::max);
    let shoulder_y = if shoulder_y.is_finite() {
        shoulder_y
    } else {
        0.82 * h
    };
    let spine: Vec<Part> = [Pelvis, LowerBack, UpperBack]
        .into_iter()
        .filter(|p| body.has(*p))
        .collect();
    let hip_w = m.hip_width.max(0.1 * h) + 0.06 * h;
    let chest_w = m.shoulder_width.max(0.2 * h) * 0.95;
    let bottom = (hip_y - 0.05 * h).max(0.0);
    let top = shoulder_y + 0.02 * h;
    for (k, part) in spine.iter().enumerate() {
        let y0 = if k == 0 { bottom } else { body.rest[part].y };
        let y1 = spine
            .get(k + 1)
            .map_or(top, |q| body.rest[q].y.max(y0 + 0.01));
        let f = |y: f32| ((y - bottom) / (top - bottom).max(1e-3)).clamp(0.0, 1.0);
        let w = hip_w + (chest_w - hip_w) * f((y0 + y1) * 0.5);
        let c = body.rest[part];
        let d = 0.12 * h;
        let look = if k == 0 { TROUSERS } else { SHIRT };
        s.push(block(
            Vec3::new(c.x - w / 2.0, y0, c.z - d / 2.0),
            Vec3::new(c.x + w / 2.0, y1, c.z + d / 2.0),
            look,
            *part,
        ));
    }
    // Neck and head: the crown at the standing height.
    let head_part = [Head, Neck, UpperBack, LowerBack, Pelvis]
        .into_iter()
        .find(|p| body.has(*p))
        .unwrap_or(Pelvis);
    let base = at(head_part).unwrap_or(Vec3::new(0.0, 0.87 * h, 0.0));
    let ry = 0.068 * h;
    let centre = Vec3::new(base.x, h - ry, base.z + 0.01 * h);
    if let Some(n) = [Neck, UpperBack].into_iter().find(|p| body.has(*p)) {
        let from = Vec3::new(body.rest[&n].x, top - 0.02 * h, body.rest[&n].z);
        s.push(capsule(from, centre, 0.028 * h, SKIN, n));
    }
    s.push(ellipsoid(
        centre,
        Vec3::new(0.05 * h, ry, 0.06 * h),
        SKIN,
        head_part,
    ));
    Geometry {
        surfaces: s,
        looks: looks(),
        textures: Vec::new(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_generated_body_spans_the_standing_height_on_its_parts() {
        use Part::*;
        let a = crate::hanim::default_avatar();
        let g = generate(&a.body);
        let ys = g
            .surfaces
            .iter()
            .flat_map(|s| s.positions.iter().map(|p| p.y));
        let (lo, hi) = ys.fold((f32::MAX, f32::MIN), |(l, h), y| (l.min(y), h.max(y)));
        let height = a.measures().standing_height;
        assert!(lo.abs() < 1e-4, "soles at {lo}");
        assert!(
            (hi - height).abs() < 1e-3,
            "crown at {hi}, standing {height}"
        );
        for s in &g.surfaces {
            let Bind::Rigid(p) = s.bind else {
                panic!("generated shapes are rigid")
            };
            assert!(a.body.has(p), "{p:?}");
            for t in &s.triangles {
                assert!(t.iter().all(|i| (*i as usize) < s.positions.len()));
            }
            assert!(s.normals.iter().all(|n| (n.length() - 1.0).abs() < 1e-4));
        }
        // Each limb has its own shape: both thighs, shins, upper arms.
        for p in [
            LHip, RHip, LKnee, RKnee, LShoulder, RShoulder, LElbow, RElbow,
        ] {
            assert!(
                g.surfaces.iter().any(|s| s.bind == Bind::Rigid(p)),
                "nothing rides on {p:?}"
            );
        }
    }
}
