//! The humanoid's own geometry: every Segment's shapes (Box, Sphere,
//! Cylinder, Cone, IndexedFaceSet) with their Materials and ImageTextures,
//! and the X3D Humanoid's skin with its weights, as triangle surfaces in
//! the avatar frame bound to the body's [`Part`]s.
//!
//! [`Walk`] reads them from the scene graph in the humanoid's frame, each
//! shape under the joint whose segment holds it (the joints' rest frames
//! as the skeleton reader composed them, so shapes sit where the joints
//! go);
//! [`finish`] moves them into the avatar frame with the transform the
//! skeleton took and binds each to the animated part its joint serves (or
//! the nearest animated ancestor's). Image files are read only by
//! [`resolve_textures`], from beside the avatar file.

mod ifs;
pub mod prims;

use std::collections::{BTreeMap, HashMap, HashSet};
use std::path::Path;

use glam::{Affine3A, DAffine3, Vec2, Vec3, Vec4};

use super::LoadError;
use super::scene::{Node, NodeRef, Protos};
use super::skeleton::{RawJoint, kind_base};
use crate::body::{Body, Part};

/// Most vertices read from one file: a body needs far fewer.
pub const MAX_VERTICES: usize = 500_000;
/// Most nodes the geometry walk visits (USE can repeat a subtree).
const MAX_VISITS: usize = 200_000;

/// An avatar's surfaces at rest, avatar frame, metres.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Geometry {
    pub surfaces: Vec<Surface>,
    pub looks: Vec<Look>,
    pub textures: Vec<Texture>,
}

/// Triangles sharing one look, bound to the body.
#[derive(Debug, Clone, PartialEq)]
pub struct Surface {
    pub look: usize,
    pub positions: Vec<Vec3>,
    /// Unit length.
    pub normals: Vec<Vec3>,
    /// RGBA per vertex, as the file gives them (they replace the
    /// Material's diffuse colour).
    pub colors: Option<Vec<Vec4>>,
    /// VRML texture coordinates (origin at the image's bottom left); only
    /// where the look has a texture.
    pub uvs: Option<Vec<Vec2>>,
    /// Anticlockwise seen from the front.
    pub triangles: Vec<[u32; 3]>,
    pub bind: Bind,
}

/// What moves a surface's vertices.
#[derive(Debug, Clone, PartialEq)]
pub enum Bind {
    /// Every vertex rides on one part.
    Rigid(Part),
    /// Per vertex: up to 4 parts and weights summing to 1.
    Skin(Vec<Vec<(Part, f32)>>),
}

/// A Material (and texture), as VRML97 / X3D define them.
#[derive(Debug, Clone, PartialEq)]
pub struct Look {
    /// The Material's DEF name, if any.
    pub name: Option<String>,
    pub diffuse: Vec3,
    pub emissive: Vec3,
    /// Only when the file gives one.
    pub specular: Option<Vec3>,
    pub shininess: f32,
    pub transparency: f32,
    /// False when the shape has no Material: drawn unlit.
    pub lit: bool,
    pub texture: Option<usize>,
    /// The geometry is not `solid`: both sides are drawn.
    pub double_sided: bool,
}

impl Look {
    /// A lit, opaque, one-sided colour.
    #[must_use]
    pub fn plain(name: &str, diffuse: Vec3) -> Look {
        Look {
            name: Some(name.to_string()),
            diffuse,
            emissive: Vec3::ZERO,
            specular: None,
            shininess: 0.2,
            transparency: 0.0,
            lit: true,
            texture: None,
            double_sided: false,
        }
    }
}

/// An ImageTexture: its URLs and, once [`resolve_textures`] found one of
/// them beside the avatar file, the image.
#[derive(Debug, Clone, PartialEq)]
pub struct Texture {
    pub urls: Vec<String>,
    pub repeat_s: bool,
    pub repeat_t: bool,
    pub image: Option<Image>,
}

/// A PNG or JPEG image.
#[derive(Debug, Clone, PartialEq)]
pub struct Image {
    pub mime: &'static str,
    pub bytes: Vec<u8>,
    /// Where it was read from.
    pub path: String,
}

/// A triangle mesh being built, in one frame; `source` is the point of
/// the Coordinate each vertex came from (skin weights are per point).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Mesh {
    pub positions: Vec<Vec3>,
    pub normals: Vec<Vec3>,
    pub colors: Option<Vec<Vec4>>,
    pub uvs: Option<Vec<Vec2>>,
    pub triangles: Vec<[u32; 3]>,
    pub source: Vec<u32>,
}

/// A surface in the humanoid's frame, bound to joints by index.
pub(super) struct RawSurface {
    mesh: Mesh,
    look: usize,
    /// The joint whose segment holds it, or the skin.
    joint: Option<usize>,
    skin: bool,
}

/// What the walk read: surfaces, looks, textures, the skin's weights per
/// point (joint index, weight), and what it could not draw.
pub(super) struct Raw {
    surfaces: Vec<RawSurface>,
    looks: Vec<Look>,
    textures: Vec<Texture>,
    skin_weights: Vec<Vec<(usize, f32)>>,
    pub(super) notes: Vec<String>,
}

/// Reads the humanoid `h`'s geometry; `joints` are the skeleton's.
pub(super) struct Walk<'a> {
    p: &'a Protos,
    joints: &'a [RawJoint],
    joint_of: HashMap<*const Node, usize>,
    done: HashSet<*const Node>,
    looks: Vec<Look>,
    look_of: HashMap<(usize, usize, bool), usize>,
    textures: Vec<Texture>,
    texture_of: HashMap<usize, usize>,
    surfaces: Vec<RawSurface>,
    notes: BTreeMap<String, usize>,
    skin_coord: Option<*const Node>,
    skin_points: Vec<Vec3>,
    vertices: usize,
    visits: usize,
}

fn node_ptr(n: &NodeRef) -> *const Node {
    std::rc::Rc::as_ptr(n)
}

impl<'a> Walk<'a> {
    /// Walks the humanoid; errors only for values the file gets wrong in a
    /// way the skeleton reader also refuses (non-finite numbers).
    pub(super) fn read(
        p: &'a Protos,
        h: &NodeRef,
        joints: &'a [RawJoint],
    ) -> Result<Raw, LoadError> {
        let mut w = Walk {
            p,
            joints,
            joint_of: joints
                .iter()
                .enumerate()
                .map(|(i, j)| (node_ptr(&j.node), i))
                .collect(),
            done: HashSet::new(),
            looks: Vec::new(),
            look_of: HashMap::new(),
            textures: Vec::new(),
            texture_of: HashMap::new(),
            surfaces: Vec::new(),
            notes: BTreeMap::new(),
            skin_coord: None,
            skin_points: Vec::new(),
            vertices: 0,
            visits: 0,
        };
        // The skin's points, moved by the joints' rest frames as a player
        // would move them (weights normalised; unweighted points stay).
        let mut skin_weights = Vec::new();
        if let Some(sc) = ifs::child(p, h, "skinCoord", &[]) {
            let pts = ifs::points(p, sc, "point")?;
            skin_weights = vec![Vec::new(); pts.len()];
            for (i, j) in joints.iter().enumerate() {
                let node = &j.node;
                let idx = node.numbers(p, "skinCoordIndex")?.unwrap_or_default();
                let wts = node.numbers(p, "skinCoordWeight")?.unwrap_or_default();
                for (k, x) in idx.iter().enumerate() {
                    let wt = wts.get(k).or(wts.last()).copied().unwrap_or(1.0) as f32;
                    if *x >= 0.0 && (*x as usize) < pts.len() && wt > 0.0 {
                        skin_weights[*x as usize].push((i, wt));
                    }
                }
            }
            w.skin_points = pts
                .iter()
                .zip(&skin_weights)
                .map(|(pt, ws)| {
                    let total: f32 = ws.iter().map(|(_, x)| x).sum();
                    if total <= 0.0 {
                        *pt
                    } else {
                        ws.iter()
                            .map(|(j, x)| {
                                joints[*j].frame.transform_point3(pt.as_dvec3()).as_vec3()
                                    * (x / total)
                            })
                            .sum()
                    }
                })
                .collect();
            w.skin_coord = Some(node_ptr(sc));
        }
        for field in [
            "humanoidBody",
            "skeleton",
            "children",
            "sites",
            "joints",
            "segments",
        ] {
            for c in h.nodes(p, field) {
                w.walk(c, DAffine3::IDENTITY, None, false)?;
            }
        }
        for c in h.nodes(p, "skin") {
            w.walk(c, DAffine3::IDENTITY, None, true)?;
        }
        let notes = w
            .notes
            .iter()
            .map(|(k, n)| {
                if *n > 1 {
                    format!("{k} ({n} times)")
                } else {
                    k.clone()
                }
            })
            .collect();
        Ok(Raw {
            surfaces: w.surfaces,
            looks: w.looks,
            textures: w.textures,
            skin_weights,
            notes,
        })
    }

    fn note(&mut self, s: String) {
        *self.notes.entry(s).or_default() += 1;
    }

    fn walk(
        &mut self,
        n: &NodeRef,
        frame: DAffine3,
        joint: Option<usize>,
        skin: bool,
    ) -> Result<(), LoadError> {
        self.visits += 1;
        if self.visits > MAX_VISITS {
            if self.visits == MAX_VISITS + 1 {
                self.note(format!(
                    "the geometry repeats beyond {MAX_VISITS} nodes (USE within USE): the rest \
                     is not drawn"
                ));
            }
            return Ok(());
        }
        let p = self.p;
        let kind = kind_base(&n.kind);
        match kind {
            "Joint" => {
                let Some(&i) = self.joint_of.get(&node_ptr(n)) else {
                    return Ok(());
                };
                if !self.done.insert(node_ptr(n)) {
                    return Ok(());
                }
                let f = self.joints[i].frame;
                for c in n.nodes(p, "children") {
                    self.walk(c, f, Some(i), skin)?;
                }
            }
            "Segment" | "Site" => {
                if !self.done.insert(node_ptr(n)) {
                    return Ok(());
                }
                // Placed as the skeleton reader places them.
                let f = frame * n.transform64(p, true)?;
                for c in n.nodes(p, "children") {
                    self.walk(c, f, joint, skin)?;
                }
            }
            "Humanoid" | "Displacer" | "Script" | "Viewpoint" => {}
            "Inline" => self.note("an Inline (another file) is not drawn".into()),
            "Transform" => {
                let f = frame * n.transform64(p, true)?;
                for c in n.nodes(p, "children") {
                    self.walk(c, f, joint, skin)?;
                }
            }
            "LOD" => {
                // The most detailed level only.
                let levels = n.nodes(p, "level");
                let levels = if levels.is_empty() {
                    n.nodes(p, "children")
                } else {
                    levels
                };
                if let Some(c) = levels.first() {
                    self.walk(c, frame, joint, skin)?;
                }
            }
            "Switch" => {
                let choice = n.number(p, "whichChoice")?.unwrap_or(-1.0);
                let kids = n.nodes(p, "choice");
                let kids = if kids.is_empty() {
                    n.nodes(p, "children")
                } else {
                    kids
                };
                if choice >= 0.0
                    && let Some(c) = kids.get(choice as usize)
                {
                    self.walk(c, frame, joint, skin)?;
                }
            }
            "Shape" => self.shape(n, frame, joint, skin)?,
            _ => {
                for c in n.nodes(p, "children") {
                    self.walk(c, frame, joint, skin)?;
                }
            }
        }
        Ok(())
    }

    fn look(&mut self, n: &Node, solid: bool) -> Result<usize, LoadError> {
        let p = self.p;
        let app = ifs::child(p, n, "appearance", &["Appearance"]);
        let mat = app.and_then(|a| ifs::child(p, a, "material", &["Material"]));
        let tex = app.and_then(|a| {
            ifs::child(
                p,
                a,
                "texture",
                &["ImageTexture", "PixelTexture", "MovieTexture"],
            )
        });
        let key = (
            mat.map_or(0, |m| node_ptr(m) as usize),
            tex.map_or(0, |t| node_ptr(t) as usize),
            !solid,
        );
        if let Some(&i) = self.look_of.get(&key) {
            return Ok(i);
        }
        let texture = match tex {
            Some(t) if t.kind == "ImageTexture" => {
                let k = node_ptr(t) as usize;
                Some(match self.texture_of.get(&k) {
                    Some(&i) => i,
                    None => {
                        self.textures.push(Texture {
                            urls: t.strings(p, "url"),
                            repeat_s: t.boolean(p, "repeatS").unwrap_or(true),
                            repeat_t: t.boolean(p, "repeatT").unwrap_or(true),
                            image: None,
                        });
                        self.texture_of.insert(k, self.textures.len() - 1);
                        self.textures.len() - 1
                    }
                })
            }
            Some(t) => {
                self.note(format!("a {} is not drawn (only ImageTexture)", t.kind));
                None
            }
            None => None,
        };
        let look = match mat {
            Some(m) => Look {
                name: m.def.clone(),
                diffuse: m.vec3(p, "diffuseColor")?.unwrap_or(Vec3::splat(0.8)),
                emissive: m.vec3(p, "emissiveColor")?.unwrap_or(Vec3::ZERO),
                specular: m.vec3(p, "specularColor")?,
                shininess: m.number(p, "shininess")?.unwrap_or(0.2),
                transparency: m.number(p, "transparency")?.unwrap_or(0.0),
                lit: true,
                texture,
                double_sided: !solid,
            },
            None => Look {
                name: None,
                diffuse: Vec3::ONE,
                lit: false,
                texture,
                double_sided: !solid,
                ..Look::plain("", Vec3::ONE)
            },
        };
        self.looks.push(Look {
            diffuse: look.diffuse.clamp(Vec3::ZERO, Vec3::ONE),
            emissive: look.emissive.clamp(Vec3::ZERO, Vec3::ONE),
            specular: look.specular.map(|s| s.clamp(Vec3::ZERO, Vec3::ONE)),
            shininess: look.shininess.clamp(0.0, 1.0),
            transparency: look.transparency.clamp(0.0, 1.0),
            ..look
        });
        self.look_of.insert(key, self.looks.len() - 1);
        Ok(self.looks.len() - 1)
    }

    fn shape(
        &mut self,
        n: &Node,
        frame: DAffine3,
        joint: Option<usize>,
        skin: bool,
    ) -> Result<(), LoadError> {
        let p = self.p;
        const KINDS: [&str; 12] = [
            "Box",
            "Sphere",
            "Cylinder",
            "Cone",
            "IndexedFaceSet",
            "Text",
            "IndexedLineSet",
            "PointSet",
            "ElevationGrid",
            "Extrusion",
            "IndexedTriangleSet",
            "TriangleSet",
        ];
        let Some(g) = ifs::child(p, n, "geometry", &KINDS) else {
            return Ok(());
        };
        let solid = g.boolean(p, "solid").unwrap_or(true);
        let num = |f: &str, d: f32| Ok::<f32, LoadError>(g.number(p, f)?.unwrap_or(d));
        let flag = |f: &str| g.boolean(p, f).unwrap_or(true);
        let mut on_skin = false;
        let mesh = match g.kind.as_str() {
            "Box" => prims::cuboid(g.vec3(p, "size")?.unwrap_or(Vec3::splat(2.0)).abs()),
            "Sphere" => prims::sphere(num("radius", 1.0)?.abs()),
            "Cylinder" => prims::cylinder(
                num("radius", 1.0)?.abs(),
                num("height", 2.0)?.abs(),
                flag("bottom"),
                flag("side"),
                flag("top"),
            ),
            "Cone" => prims::cone(
                num("bottomRadius", 1.0)?.abs(),
                num("height", 2.0)?.abs(),
                flag("bottom"),
                flag("side"),
            ),
            "IndexedFaceSet" => {
                let Some(c) = ifs::child(p, g, "coord", &["Coordinate"]) else {
                    return Ok(());
                };
                let look = self.look(n, solid)?;
                let uv = self.looks[look].texture.is_some();
                let pts = if skin && Some(node_ptr(c)) == self.skin_coord {
                    on_skin = true;
                    self.skin_points.clone()
                } else {
                    ifs::points(p, c, "point")?
                };
                ifs::read(p, g, &pts, uv, &mut self.notes)?
            }
            other => {
                self.note(format!(
                    "a {other} is not drawn (no surface, or not supported)"
                ));
                return Ok(());
            }
        };
        if skin && !on_skin {
            self.note(
                "a skin shape does not use the Humanoid's skinCoord: it rides on the pelvis".into(),
            );
        }
        if mesh.triangles.is_empty() {
            return Ok(());
        }
        if self.vertices + mesh.positions.len() > MAX_VERTICES {
            self.note(format!(
                "the geometry exceeds {MAX_VERTICES} vertices: the rest is not drawn"
            ));
            return Ok(());
        }
        self.vertices += mesh.positions.len();
        let look = self.look(n, solid)?;
        let mut mesh = mesh;
        if self.looks[look].texture.is_none() {
            mesh.uvs = None;
        }
        place(&mut mesh, frame.as_affine3a());
        self.surfaces.push(RawSurface {
            mesh,
            look,
            joint,
            skin: on_skin,
        });
        Ok(())
    }
}

/// Moves a mesh by `m`: points, normals (by the inverse transpose) and,
/// where `m` mirrors, the winding.
fn place(mesh: &mut Mesh, m: Affine3A) {
    let lin = glam::Mat3::from(m.matrix3);
    let nm = lin.inverse().transpose();
    for p in &mut mesh.positions {
        *p = m.transform_point3(*p);
    }
    for n in &mut mesh.normals {
        *n = (nm * *n).normalize_or(*n);
    }
    if lin.determinant() < 0.0 {
        for t in &mut mesh.triangles {
            t.swap(1, 2);
        }
    }
}

/// The raw geometry in the avatar frame (`to_avatar` is the transform the
/// skeleton took), bound to parts: `part_of[j]` is the animated part joint
/// `j` rides on.
pub(super) fn finish(raw: Raw, to_avatar: Affine3A, part_of: &[Part], body: &Body) -> Geometry {
    let root = body.rest.keys().next().copied().unwrap_or(Part::Pelvis);
    let nearest = |v: Vec3| {
        body.rest
            .iter()
            .min_by(|a, b| (*a.1 - v).length().total_cmp(&(*b.1 - v).length()))
            .map_or(root, |(p, _)| *p)
    };
    let surfaces = raw
        .surfaces
        .into_iter()
        .map(|s| {
            let mut mesh = s.mesh;
            place(&mut mesh, to_avatar);
            let bind = if s.skin {
                Bind::Skin(
                    mesh.source
                        .iter()
                        .zip(&mesh.positions)
                        .map(|(src, pos)| {
                            let mut by: BTreeMap<Part, f32> = BTreeMap::new();
                            for (j, w) in &raw.skin_weights[*src as usize] {
                                *by.entry(part_of[*j]).or_default() += w;
                            }
                            weights(by.into_iter().collect(), || nearest(*pos))
                        })
                        .collect(),
                )
            } else {
                Bind::Rigid(s.joint.map_or(root, |j| part_of[j]))
            };
            Surface {
                look: s.look,
                positions: mesh.positions,
                normals: mesh.normals,
                colors: mesh.colors,
                uvs: mesh.uvs,
                triangles: mesh.triangles,
                bind,
            }
        })
        .collect();
    Geometry {
        surfaces,
        looks: raw.looks,
        textures: raw.textures,
    }
}

/// The four heaviest of a vertex's weights, normalised; none at all rides
/// on `fallback`.
pub fn weights(mut w: Vec<(Part, f32)>, fallback: impl FnOnce() -> Part) -> Vec<(Part, f32)> {
    w.retain(|(_, x)| *x > 0.0 && x.is_finite());
    w.sort_by(|a, b| b.1.total_cmp(&a.1));
    w.truncate(4);
    let total: f32 = w.iter().map(|(_, x)| x).sum();
    if total <= 0.0 {
        return vec![(fallback(), 1.0)];
    }
    w.iter().map(|(p, x)| (*p, x / total)).collect()
}

/// Reads each texture's image from beside the avatar file (`dir`): the
/// first of its URLs that names a PNG or JPEG file there. Says what it
/// could not find.
pub fn resolve_textures(g: &mut Geometry, dir: &Path) -> Vec<String> {
    let mut notes = Vec::new();
    for t in &mut g.textures {
        // A glTF's images came with the file.
        if t.image.is_some() {
            continue;
        }
        let mut tried = Vec::new();
        for url in &t.urls {
            let rel = url.trim();
            if rel.is_empty() || rel.contains("://") || rel.starts_with('/') || rel.contains("..") {
                continue;
            }
            let path = dir.join(rel);
            tried.push(path.display().to_string());
            let Ok(bytes) = std::fs::read(&path) else {
                continue;
            };
            let mime = if bytes.starts_with(&[0x89, b'P', b'N', b'G']) {
                "image/png"
            } else if bytes.starts_with(&[0xff, 0xd8, 0xff]) {
                "image/jpeg"
            } else {
                notes.push(format!(
                    "the texture {} is neither PNG nor JPEG (all glTF can carry): drawn without it",
                    path.display()
                ));
                continue;
            };
            t.image = Some(Image {
                mime,
                bytes,
                path: path.display().to_string(),
            });
            break;
        }
        if t.image.is_none() && !notes.iter().any(|n| t.urls.iter().any(|u| n.contains(u))) {
            notes.push(format!(
                "the ImageTexture {:?} is not beside the avatar file (tried {}): drawn without it",
                t.urls.first().cloned().unwrap_or_default(),
                if tried.is_empty() {
                    "no relative file name".to_string()
                } else {
                    tried.join(", ")
                }
            ));
        }
    }
    notes
}

#[cfg(test)]
mod tests;
