//! A glTF humanoid written as the H-Anim scene graph the X3D reader would
//! make of it: an HAnimHumanoid whose HAnimJoints (H-Anim names, placed
//! by `center` at their rest positions) hold their rigid meshes in
//! HAnimSegments, the skin as the Humanoid's `skinCoord` with each joint's
//! `skinCoordIndex` / `skinCoordWeight`, and a crown site when the file
//! has no eyes to measure by.

use std::collections::BTreeMap;
use std::rc::Rc;

use glam::Vec3;

use super::super::LoadError;
use super::super::scene::{Node, NodeRef, Scene, Value};
use super::bones::{Bones, hanim_name};
use super::pieces::{Carry, Nodes, Paint, Piece};

pub(super) struct Input<'a> {
    pub name: &'a str,
    pub version: &'a str,
    pub bones: &'a Bones,
    /// Each bone node's rest position.
    pub pos: &'a BTreeMap<usize, Vec3>,
    pub rides: &'a [usize],
    pub nodes: &'a Nodes,
    pub pieces: &'a [Piece],
}

fn node(kind: &str, line: u32, fields: Vec<(&str, Value)>) -> Result<NodeRef, LoadError> {
    Ok(Rc::new(Node::new(
        kind.to_string(),
        None,
        line,
        fields
            .into_iter()
            .map(|(k, v)| (k.to_string(), v))
            .collect(),
    )?))
}

fn nums(v: impl IntoIterator<Item = f32>) -> Value {
    Value::Nums(v.into_iter().map(f64::from).collect())
}

fn points(v: &[Vec3]) -> Value {
    nums(v.iter().flat_map(|p| p.to_array()))
}

fn faces(tris: &[[u32; 3]], base: u32) -> Value {
    Value::Nums(
        tris.iter()
            .flat_map(|t| {
                [
                    f64::from(t[0] + base),
                    f64::from(t[1] + base),
                    f64::from(t[2] + base),
                    -1.0,
                ]
            })
            .collect(),
    )
}

/// The URL an ImageTexture names glTF image `i` by; [`super::parse`]
/// fills in its bytes.
pub(super) fn image_url(i: usize) -> String {
    format!("gltf-image:{i}")
}

/// One Appearance per distinct paint, one ImageTexture per image.
struct Paints(Vec<(Paint, NodeRef)>, BTreeMap<usize, NodeRef>);

impl Paints {
    fn get(&mut self, p: Paint) -> Result<NodeRef, LoadError> {
        if let Some((_, n)) = self.0.iter().find(|(q, _)| *q == p) {
            return Ok(n.clone());
        }
        let texture = match p.image {
            Some(i) => {
                let t = match self.1.entry(i) {
                    std::collections::btree_map::Entry::Occupied(e) => e.get().clone(),
                    std::collections::btree_map::Entry::Vacant(e) => e
                        .insert(node(
                            "ImageTexture",
                            0,
                            vec![("url", Value::Strs(vec![image_url(i)]))],
                        )?)
                        .clone(),
                };
                vec![("texture", Value::Nodes(vec![t]))]
            }
            None => Vec::new(),
        };
        let mat = node(
            "Material",
            0,
            vec![
                ("diffuseColor", points(&[p.diffuse])),
                ("emissiveColor", points(&[p.emissive])),
                ("transparency", nums([p.transparency])),
            ],
        )?;
        let mut fields = vec![("material", Value::Nodes(vec![mat]))];
        fields.extend(texture);
        let app = node("Appearance", 0, fields)?;
        self.0.push((p, app.clone()));
        Ok(app)
    }
}

fn shape(
    paints: &mut Paints,
    p: &Piece,
    coord: NodeRef,
    normal: Option<NodeRef>,
    uv: Option<NodeRef>,
    base: u32,
) -> Result<NodeRef, LoadError> {
    let mut ifs = vec![
        ("coord", Value::Nodes(vec![coord])),
        ("coordIndex", faces(&p.triangles, base)),
        ("solid", Value::Bools(vec![!p.paint.double_sided])),
    ];
    match normal {
        Some(n) => ifs.push(("normal", Value::Nodes(vec![n]))),
        None => ifs.push(("creaseAngle", nums([1.0]))),
    }
    if let Some(t) = uv {
        ifs.push(("texCoord", Value::Nodes(vec![t])));
    }
    let geometry = node("IndexedFaceSet", 0, ifs)?;
    node(
        "Shape",
        0,
        vec![
            ("appearance", Value::Nodes(vec![paints.get(p.paint)?])),
            ("geometry", Value::Nodes(vec![geometry])),
        ],
    )
}

/// The scene graph of the humanoid.
pub(super) fn build(i: &Input<'_>) -> Result<Scene, LoadError> {
    let mut paints = Paints(Vec::new(), BTreeMap::new());
    let name_of: BTreeMap<usize, String> = i
        .bones
        .iter()
        .map(|(b, n)| (*n, hanim_name(b).unwrap_or_else(|| b.clone())))
        .collect();
    let hips = i.bones["hips"];
    // The bone tree: each bone under its nearest bone ancestor; a bone
    // outside the hips' tree hangs on the hips.
    let mut kids: BTreeMap<usize, Vec<usize>> = BTreeMap::new();
    for &b in name_of.keys() {
        if b == hips {
            continue;
        }
        let p = i.nodes.parent[b].map_or(hips, |p| i.rides[p]);
        let p = if p == b { hips } else { p };
        kids.entry(p).or_default().push(b);
    }
    // Rigid shapes by bone; the skin's points, normals and weights.
    let mut rigid: BTreeMap<usize, Vec<NodeRef>> = BTreeMap::new();
    let mut skin_pts: Vec<Vec3> = Vec::new();
    let mut skin_nrm: Vec<Vec3> = Vec::new();
    let mut skin_uv: Vec<f32> = Vec::new();
    let mut weights: BTreeMap<usize, Vec<(u32, f32)>> = BTreeMap::new();
    for p in i.pieces {
        if let Carry::Skin(ws) = &p.carry {
            let base = skin_pts.len() as u32;
            skin_pts.extend(&p.positions);
            if p.normals.len() == p.positions.len() {
                skin_nrm.extend(&p.normals);
            } else {
                skin_nrm.extend(std::iter::repeat_n(Vec3::Y, p.positions.len()));
            }
            if p.uvs.len() == p.positions.len() {
                skin_uv.extend(p.uvs.iter().flat_map(|v| v.to_array()));
            } else {
                skin_uv.extend(std::iter::repeat_n(0.0, 2 * p.positions.len()));
            }
            for (k, w) in ws.iter().enumerate() {
                for (n, x) in w {
                    weights
                        .entry(i.rides[*n])
                        .or_default()
                        .push((base + k as u32, *x));
                }
            }
        }
    }
    let skin_coord = node("Coordinate", 0, vec![("point", points(&skin_pts))])?;
    let skin_normal = node("Normal", 0, vec![("vector", points(&skin_nrm))])?;
    let skin_texcoord = node("TextureCoordinate", 0, vec![("point", nums(skin_uv))])?;
    let mut skin = Vec::new();
    let mut base = 0u32;
    for p in i.pieces {
        match &p.carry {
            Carry::Skin(_) => {
                let normal = (p.normals.len() == p.positions.len()).then(|| skin_normal.clone());
                let uv = p.paint.image.map(|_| skin_texcoord.clone());
                skin.push(shape(&mut paints, p, skin_coord.clone(), normal, uv, base)?);
                base += p.positions.len() as u32;
            }
            Carry::Rigid(n) => {
                let coord = node("Coordinate", 0, vec![("point", points(&p.positions))])?;
                let normal = if p.normals.len() == p.positions.len() {
                    Some(node("Normal", 0, vec![("vector", points(&p.normals))])?)
                } else {
                    None
                };
                let uv = match p.paint.image {
                    Some(_) => Some(node(
                        "TextureCoordinate",
                        0,
                        vec![("point", nums(p.uvs.iter().flat_map(|v| v.to_array())))],
                    )?),
                    None => None,
                };
                rigid.entry(i.rides[*n]).or_default().push(shape(
                    &mut paints,
                    p,
                    coord,
                    normal,
                    uv,
                    0,
                )?);
            }
        }
    }
    // Without eyes, the top of the meshes is the crown.
    let head = i.bones.get("head").copied();
    let eyes = i.bones.contains_key("leftEye") || i.bones.contains_key("rightEye");
    let top = i
        .pieces
        .iter()
        .flat_map(|p| p.positions.iter().map(|v| v.y))
        .fold(f32::NAN, f32::max);
    let crown = match head {
        Some(h) if !eyes && top.is_finite() && top > i.pos[&h].y => {
            let hp = i.pos[&h];
            Some((h, Vec3::new(hp.x, top, hp.z)))
        }
        _ => None,
    };
    // Joints, children first (the tree is as deep as the file's).
    let mut order = vec![hips];
    let mut k = 0;
    while k < order.len() {
        if let Some(c) = kids.get(&order[k]) {
            order.extend(c.iter().copied());
        }
        k += 1;
    }
    let mut built: BTreeMap<usize, NodeRef> = BTreeMap::new();
    for &b in order.iter().rev() {
        let mut children: Vec<NodeRef> = kids
            .get(&b)
            .into_iter()
            .flatten()
            .filter_map(|c| built.remove(c))
            .collect();
        let mut seg = rigid.remove(&b).unwrap_or_default();
        if let Some((h, at)) = crown
            && h == b
        {
            seg.push(node(
                "HAnimSite",
                0,
                vec![
                    ("name", Value::Strs(vec!["skull_tip".into()])),
                    ("translation", points(&[at])),
                ],
            )?);
        }
        if !seg.is_empty() {
            children.push(node(
                "HAnimSegment",
                b as u32,
                vec![("children", Value::Nodes(seg))],
            )?);
        }
        let w = weights.remove(&b).unwrap_or_default();
        let joint = node(
            "HAnimJoint",
            b as u32,
            vec![
                ("name", Value::Strs(vec![name_of[&b].clone()])),
                ("center", points(&[i.pos[&b]])),
                ("children", Value::Nodes(children)),
                ("skinCoordIndex", nums(w.iter().map(|x| x.0 as f32))),
                ("skinCoordWeight", nums(w.iter().map(|x| x.1))),
            ],
        )?;
        built.insert(b, joint);
    }
    let pelvis = built.remove(&hips).ok_or_else(|| LoadError::Gltf {
        message: "the hips bone was not built".into(),
    })?;
    let root = node(
        "HAnimJoint",
        hips as u32,
        vec![
            ("name", Value::Strs(vec!["humanoid_root".into()])),
            ("center", points(&[i.pos[&hips]])),
            ("children", Value::Nodes(vec![pelvis])),
        ],
    )?;
    let humanoid = node(
        "HAnimHumanoid",
        0,
        vec![
            ("name", Value::Strs(vec![i.name.to_string()])),
            ("version", Value::Strs(vec![i.version.to_string()])),
            ("skeleton", Value::Nodes(vec![root])),
            ("skinCoord", Value::Nodes(vec![skin_coord])),
            ("skin", Value::Nodes(skin)),
        ],
    )?;
    Ok(Scene {
        roots: vec![humanoid],
        protos: Default::default(),
    })
}
