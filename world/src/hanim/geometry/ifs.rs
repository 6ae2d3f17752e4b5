//! An IndexedFaceSet as triangles: faces split at −1 and fanned, its
//! normals as given (per vertex or per face, indexed or not) or computed
//! with its creaseAngle, its colours per vertex or per face, its texture
//! coordinates (or the specification's default mapping over the bounding
//! box when a texture needs them). Faces with indices outside their lists
//! and faces of no area are dropped and counted, never a panic.

use std::collections::BTreeMap;

use glam::{Vec2, Vec3, Vec4};

use super::super::LoadError;
use super::super::scene::{Node, Protos};
use super::Mesh;

/// The node of field `field`, or (X3D, where children land in `children`
/// unless they say otherwise) the first child of one of `kinds`.
pub(super) fn child<'a>(
    p: &'a Protos,
    n: &'a Node,
    field: &str,
    kinds: &[&str],
) -> Option<&'a super::super::scene::NodeRef> {
    n.nodes(p, field).first().or_else(|| {
        n.all_children()
            .map(|(_, c)| c)
            .find(|c| kinds.contains(&c.kind.as_str()))
    })
}

fn ints(p: &Protos, n: &Node, field: &str) -> Result<Vec<i64>, LoadError> {
    Ok(n.numbers(p, field)?
        .unwrap_or_default()
        .iter()
        .map(|x| *x as i64)
        .collect())
}

fn vec3s(v: &[f64]) -> Vec<Vec3> {
    v.chunks_exact(3)
        .map(|c| Vec3::new(c[0] as f32, c[1] as f32, c[2] as f32))
        .collect()
}

/// The points of a Coordinate (or Normal, Color) node's list field.
pub(super) fn points(p: &Protos, n: &Node, field: &str) -> Result<Vec<Vec3>, LoadError> {
    Ok(vec3s(&n.numbers(p, field)?.unwrap_or_default()))
}

/// Per corner or per face: the index of an attribute.
fn lookup(index: &[i64], per_vertex: bool, k: usize, face: usize, v: u32) -> i64 {
    match (per_vertex, index.is_empty()) {
        (true, true) => i64::from(v),
        (true, false) => index.get(k).copied().unwrap_or(-1),
        (false, true) => face as i64,
        (false, false) => index.get(face).copied().unwrap_or(-1),
    }
}

/// Newell's normal of a polygon: twice its area along its normal.
fn newell(pts: &[Vec3]) -> Vec3 {
    let mut n = Vec3::ZERO;
    for (i, a) in pts.iter().enumerate() {
        let b = pts[(i + 1) % pts.len()];
        n += Vec3::new(
            (a.y - b.y) * (a.z + b.z),
            (a.z - b.z) * (a.x + b.x),
            (a.x - b.x) * (a.y + b.y),
        );
    }
    n
}

/// The default texture mapping: s along the bounding box's longest side,
/// t along the second, both from its minimum corner, in the same units.
fn default_uvs(pts: &[Vec3]) -> impl Fn(Vec3) -> Vec2 + use<> {
    let lo = pts.iter().fold(Vec3::splat(f32::MAX), |a, p| a.min(*p));
    let hi = pts.iter().fold(Vec3::splat(f32::MIN), |a, p| a.max(*p));
    let size = (hi - lo).max(Vec3::splat(1e-9));
    let mut axes = [0usize, 1, 2];
    axes.sort_by(|a, b| size[*b].total_cmp(&size[*a]));
    let (s, t) = (axes[0], axes[1]);
    move |p: Vec3| {
        let d = p - lo;
        Vec2::new(d[s] / size[s], d[t] / size[s])
    }
}

/// Reads the IndexedFaceSet `n` over `pts` (its Coordinate's points, in
/// the frame it is drawn in). `uv` asks for texture coordinates. Problems
/// with the set's lists are added to `notes`.
pub(super) fn read(
    p: &Protos,
    n: &Node,
    pts: &[Vec3],
    uv: bool,
    notes: &mut BTreeMap<String, usize>,
) -> Result<Mesh, LoadError> {
    let coord_index = ints(p, n, "coordIndex")?;
    let ccw = n.boolean(p, "ccw").unwrap_or(true);
    let crease = n.number(p, "creaseAngle")?.unwrap_or(0.0);
    let mut note = |s: String| *notes.entry(s).or_default() += 1;

    // Faces: (position in coordIndex, vertex) per corner.
    let mut faces: Vec<Vec<(usize, u32)>> = Vec::new();
    // Faces that cannot be drawn keep their number (per-face lists count
    // them) but are not drawn.
    let mut broken: Vec<bool> = Vec::new();
    let mut cur: Vec<(usize, u32)> = Vec::new();
    let mut bad = false;
    for (k, &v) in coord_index.iter().chain(std::iter::once(&-1)).enumerate() {
        if v < 0 {
            if !cur.is_empty() {
                broken.push(bad || cur.len() < 3);
                faces.push(std::mem::take(&mut cur));
            }
            bad = false;
        } else if (v as usize) < pts.len() {
            cur.push((k, v as u32));
        } else {
            bad = true;
            cur.push((k, 0));
        }
    }
    // Face normals (the front is anticlockwise unless ccw is FALSE).
    let mut face_n: Vec<Vec3> = faces
        .iter()
        .zip(&broken)
        .map(|(f, b)| {
            if *b {
                return Vec3::ZERO;
            }
            let poly: Vec<Vec3> = f.iter().map(|(_, v)| pts[*v as usize]).collect();
            let n = newell(&poly);
            if ccw { n } else { -n }
        })
        .collect();
    let scale = pts
        .iter()
        .fold(0f32, |a, p| a.max(p.abs().max_element()))
        .max(1e-6);
    let keep: Vec<bool> = face_n
        .iter()
        .map(|n| n.length() > 1e-10 * scale * scale)
        .collect();
    let dropped = keep.iter().filter(|k| !**k).count();
    if dropped > 0 {
        note(format!(
            "IndexedFaceSet (line {}): faces with fewer than 3 corners, indices beyond its points, \
             or no area, dropped",
            n.line
        ));
    }

    // Given normals, colours and texture coordinates.
    let normal_node = child(p, n, "normal", &["Normal"]);
    let given_n = match normal_node {
        Some(nn) => points(p, nn, "vector")?,
        None => Vec::new(),
    };
    let normal_per_vertex = n.boolean(p, "normalPerVertex").unwrap_or(true);
    let normal_index = ints(p, n, "normalIndex")?;
    let color_node = child(p, n, "color", &["Color", "ColorRGBA"]);
    let colors: Vec<Vec4> = match color_node {
        Some(c) => {
            let raw = c.numbers(p, "color")?.unwrap_or_default();
            let k = if c.kind == "ColorRGBA" { 4 } else { 3 };
            raw.chunks_exact(k)
                .map(|v| {
                    Vec4::new(
                        v[0] as f32,
                        v[1] as f32,
                        v[2] as f32,
                        if k == 4 { v[3] as f32 } else { 1.0 },
                    )
                })
                .collect()
        }
        None => Vec::new(),
    };
    let color_per_vertex = n.boolean(p, "colorPerVertex").unwrap_or(true);
    let color_index = ints(p, n, "colorIndex")?;
    let tex_node = child(p, n, "texCoord", &["TextureCoordinate"]);
    let tex: Vec<Vec2> = match tex_node {
        Some(t) => t
            .numbers(p, "point")?
            .unwrap_or_default()
            .chunks_exact(2)
            .map(|c| Vec2::new(c[0] as f32, c[1] as f32))
            .collect(),
        None => Vec::new(),
    };
    let tex_index = ints(p, n, "texCoordIndex")?;
    let fallback_uv = default_uvs(pts);

    // Check every lookup first: a list that does not cover the faces is
    // ignored as a whole, with a note.
    let kept = || faces.iter().enumerate().filter(|(f, _)| keep[*f]);
    let covers = |len: usize, index: &[i64], per_vertex: bool| {
        kept().all(|(f, c)| {
            c.iter().all(|(k, v)| {
                let i = lookup(index, per_vertex, *k, f, *v);
                i >= 0 && (i as usize) < len
            })
        })
    };
    let use_normals =
        !given_n.is_empty() && covers(given_n.len(), &normal_index, normal_per_vertex);
    if !given_n.is_empty() && !use_normals {
        note(format!(
            "IndexedFaceSet (line {}): its normals do not cover its faces; computed instead",
            n.line
        ));
    }
    let use_colors = !colors.is_empty() && covers(colors.len(), &color_index, color_per_vertex);
    if !colors.is_empty() && !use_colors {
        note(format!(
            "IndexedFaceSet (line {}): its colours do not cover its faces; its Material's colour \
             is used",
            n.line
        ));
    }
    let use_tex = uv && !tex.is_empty() && covers(tex.len(), &tex_index, true);
    if uv && !tex.is_empty() && !use_tex {
        note(format!(
            "IndexedFaceSet (line {}): its texture coordinates do not cover its faces; the default \
             mapping is used",
            n.line
        ));
    }

    // Smooth normals: per corner, the faces around its vertex within the
    // crease angle (area weighted).
    let mut around: Vec<Vec<u32>> = Vec::new();
    if !use_normals && crease > 0.0 {
        around = vec![Vec::new(); pts.len()];
        for (f, c) in kept() {
            for (_, v) in c {
                around[*v as usize].push(f as u32);
            }
        }
    }
    let cos_crease = crease.min(std::f32::consts::PI).cos();
    for fnrm in face_n.iter_mut() {
        *fnrm = fnrm.normalize_or_zero();
    }
    let mut m = Mesh {
        colors: use_colors.then(Vec::new),
        uvs: uv.then(Vec::new),
        ..Mesh::default()
    };
    for (f, c) in kept() {
        let nf = face_n[f];
        let base = m.positions.len() as u32;
        for (k, v) in c {
            let pos = pts[*v as usize];
            let normal = if use_normals {
                let i = lookup(&normal_index, normal_per_vertex, *k, f, *v) as usize;
                // Given normals point to the front whatever the winding.
                given_n[i].try_normalize().unwrap_or(nf)
            } else if around.is_empty() {
                nf
            } else {
                let mut s = Vec3::ZERO;
                for &g in &around[*v as usize] {
                    let ng = face_n[g as usize];
                    if ng.dot(nf) >= cos_crease - 1e-6 {
                        s += ng;
                    }
                }
                s.try_normalize().unwrap_or(nf)
            };
            m.positions.push(pos);
            m.normals.push(normal);
            m.source.push(*v);
            if let Some(cs) = m.colors.as_mut() {
                cs.push(colors[lookup(&color_index, color_per_vertex, *k, f, *v) as usize]);
            }
            if let Some(us) = m.uvs.as_mut() {
                us.push(if use_tex {
                    tex[lookup(&tex_index, true, *k, f, *v) as usize]
                } else {
                    fallback_uv(pos)
                });
            }
        }
        for i in 1..c.len() as u32 - 1 {
            m.triangles.push(if ccw {
                [base, base + i, base + i + 1]
            } else {
                [base, base + i + 1, base + i]
            });
        }
    }
    Ok(m)
}

#[cfg(test)]
mod tests {
    use super::super::super::scene::Value;
    use super::*;
    use std::rc::Rc;

    fn node(kind: &str, fields: Vec<(&str, Value)>) -> Node {
        Node {
            kind: kind.into(),
            fields: fields.into_iter().map(|(k, v)| (k.into(), v)).collect(),
            ..Node::default()
        }
    }

    fn raw(s: &str) -> Value {
        Value::Raw(s.into())
    }

    #[test]
    fn faces_fan_into_triangles_with_crease_normals_and_colours() {
        // A unit cube's top and front faces sharing an edge, one a quad.
        let pts = vec![
            Vec3::new(0.0, 1.0, 1.0),
            Vec3::new(1.0, 1.0, 1.0),
            Vec3::new(1.0, 1.0, 0.0),
            Vec3::new(0.0, 1.0, 0.0),
            Vec3::new(0.0, 0.0, 1.0),
            Vec3::new(1.0, 0.0, 1.0),
        ];
        let colour = Rc::new(node("Color", vec![("color", raw("1 0 0 0 0 1"))]));
        let mut notes = BTreeMap::new();
        let flat = node(
            "IndexedFaceSet",
            vec![
                ("coordIndex", raw("0 1 2 3 -1 4 5 1 0 -1 0 1 9 -1")),
                ("color", Value::Nodes(vec![colour.clone()])),
                ("colorPerVertex", raw("false")),
            ],
        );
        let m = read(&Protos::default(), &flat, &pts, false, &mut notes).unwrap();
        assert_eq!(m.triangles.len(), 4);
        assert_eq!(m.positions.len(), 8);
        assert_eq!(
            notes.len(),
            1,
            "the face with index 9 is dropped: {notes:?}"
        );
        assert_eq!(m.normals[0], Vec3::Y);
        assert_eq!(m.normals[4], Vec3::Z);
        let cs = m.colors.as_ref().unwrap();
        assert_eq!(
            (cs[0], cs[4]),
            (Vec4::new(1.0, 0.0, 0.0, 1.0), Vec4::Z + Vec4::W)
        );
        // A crease angle over 90° smooths the shared edge.
        let smooth = node(
            "IndexedFaceSet",
            vec![
                ("coordIndex", raw("0 1 2 3 -1 4 5 1 0")),
                ("creaseAngle", raw("1.6")),
                ("ccw", raw("true")),
            ],
        );
        let m = read(&Protos::default(), &smooth, &pts, true, &mut notes).unwrap();
        let shared = m.normals[0];
        assert!((shared - (Vec3::Y + Vec3::Z).normalize()).length() < 1e-5);
        assert_eq!(
            m.normals[2],
            Vec3::Y,
            "a corner on one face only stays flat"
        );
        assert_eq!(m.uvs.as_ref().unwrap().len(), m.positions.len());
        // Clockwise faces are turned round.
        let cw = node(
            "IndexedFaceSet",
            vec![("coordIndex", raw("0 1 2 3")), ("ccw", raw("false"))],
        );
        let m = read(&Protos::default(), &cw, &pts, false, &mut notes).unwrap();
        assert_eq!(m.normals[0], Vec3::NEG_Y);
        let [a, b, c] = m.triangles[0].map(|i| m.positions[i as usize]);
        assert!((b - a).cross(c - a).dot(Vec3::NEG_Y) > 0.0);
        // Given normals, one per face, unnormalised: used as given.
        let normal = Rc::new(node("Normal", vec![("vector", raw("0 2 0, 0 0 3"))]));
        let given = node(
            "IndexedFaceSet",
            vec![
                ("coordIndex", raw("0 1 2 3 -1 4 5 1 0")),
                ("normal", Value::Nodes(vec![normal])),
                ("normalPerVertex", raw("false")),
                ("normalIndex", raw("1 0")),
            ],
        );
        let m = read(&Protos::default(), &given, &pts, false, &mut notes).unwrap();
        assert_eq!((m.normals[0], m.normals[4]), (Vec3::Z, Vec3::Y));
    }
}
