//! The glTF's nodes at rest and its meshes as triangle pieces in the
//! file's world frame: skinned meshes posed by their joints' rest
//! transforms and inverse bind matrices, rigid meshes by their node's
//! transform, each bound to the humanoid bone that carries it.

use glam::{Mat4, Vec2, Vec3};

use super::super::LoadError;
use super::container::Container;
use gltf::accessor::Dimensions;

/// Most nodes read from one file (a VRoid avatar has a few hundred).
pub(super) const MAX_NODES: usize = 4 * super::super::MAX_JOINTS;

/// The node tree at rest.
pub(super) struct Nodes {
    pub parent: Vec<Option<usize>>,
    pub world: Vec<Mat4>,
    pub names: Vec<Option<String>>,
}

fn bad(message: impl Into<String>) -> LoadError {
    LoadError::Gltf {
        message: message.into(),
    }
}

/// Every node's parent and rest transform in the world, refusing a node
/// with two parents or a cycle.
pub(super) fn nodes(c: &Container) -> Result<Nodes, LoadError> {
    let n = c.doc.nodes().count();
    if n > MAX_NODES {
        return Err(bad(format!(
            "it has {n} nodes, more than the {MAX_NODES} an avatar is read with"
        )));
    }
    let mut parent = vec![None; n];
    for node in c.doc.nodes() {
        for k in node.children() {
            if let Some(p) = parent[k.index()] {
                return Err(bad(format!(
                    "node {} is a child of both node {p} and node {}: nodes must form trees",
                    k.index(),
                    node.index()
                )));
            }
            parent[k.index()] = Some(node.index());
        }
    }
    let local: Vec<Mat4> = c
        .doc
        .nodes()
        .map(|node| Mat4::from_cols_array_2d(&node.transform().matrix()))
        .collect();
    if local.iter().any(|m| !m.is_finite()) {
        return Err(bad("a node's transform is not finite"));
    }
    let mut world: Vec<Option<Mat4>> = vec![None; n];
    let mut order: Vec<usize> = (0..n).filter(|i| parent[*i].is_none()).collect();
    let mut k = 0;
    while k < order.len() {
        let i = order[k];
        world[i] = Some(parent[i].and_then(|p| world[p]).unwrap_or(Mat4::IDENTITY) * local[i]);
        for ch in c.doc.nodes().nth(i).into_iter().flat_map(|x| x.children()) {
            order.push(ch.index());
        }
        k += 1;
    }
    let world: Vec<Mat4> = world
        .into_iter()
        .enumerate()
        .map(|(i, w)| w.ok_or_else(|| bad(format!("node {i} is its own ancestor (a cycle)"))))
        .collect::<Result<_, _>>()?;
    Ok(Nodes {
        parent,
        world,
        names: c
            .doc
            .nodes()
            .map(|x| x.name().map(str::to_string))
            .collect(),
    })
}

/// A material as the scene's Material fields.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Paint {
    pub diffuse: Vec3,
    pub emissive: Vec3,
    pub transparency: f32,
    pub double_sided: bool,
    /// The glTF image of its base colour texture.
    pub image: Option<usize>,
}

/// What carries a piece's vertices: one node, or per vertex nodes and
/// weights (nodes of the file, before they are mapped to bones).
pub(super) enum Carry {
    Rigid(usize),
    Skin(Vec<Vec<(usize, f32)>>),
}

/// Triangles of one primitive in the file's world frame.
pub(super) struct Piece {
    pub positions: Vec<Vec3>,
    /// Empty when the file gives none.
    pub normals: Vec<Vec3>,
    pub triangles: Vec<[u32; 3]>,
    /// Texture coordinates, VRML's way up (origin at the image's bottom
    /// left); empty without a texture.
    pub uvs: Vec<Vec2>,
    pub paint: Paint,
    pub carry: Carry,
}

fn paint(m: &gltf::Material<'_>) -> Paint {
    let pbr = m.pbr_metallic_roughness();
    let b = pbr.base_color_factor();
    let blend = matches!(m.alpha_mode(), gltf::material::AlphaMode::Blend);
    Paint {
        diffuse: Vec3::new(b[0], b[1], b[2]),
        emissive: Vec3::from(m.emissive_factor()),
        transparency: if blend { 1.0 - b[3] } else { 0.0 },
        double_sided: m.double_sided(),
        image: pbr
            .base_color_texture()
            .map(|t| t.texture().source().index()),
    }
}

/// Most vertices read from one file (as the H-Anim readers).
const MAX_VERTICES: usize = super::super::geometry::MAX_VERTICES;

/// Every triangle primitive of every node with a mesh; what was not drawn
/// goes to `notes`.
pub(super) fn pieces(
    c: &Container,
    nodes: &Nodes,
    notes: &mut Vec<String>,
) -> Result<Vec<Piece>, LoadError> {
    let mut out = Vec::new();
    let mut vertices = 0usize;
    for node in c.doc.nodes() {
        let Some(mesh) = node.mesh() else { continue };
        let skin = node.skin();
        // The skin's joints' rest transforms times their inverse binds.
        let joint_mats: Vec<(usize, Mat4)> = match &skin {
            Some(s) => {
                let joints: Vec<usize> = s.joints().map(|j| j.index()).collect();
                let ibms = match s.inverse_bind_matrices() {
                    Some(a) => c
                        .floats(&a, Dimensions::Mat4, "inverse bind matrices")?
                        .into_iter()
                        .map(|v| Mat4::from_cols_slice(&v))
                        .collect(),
                    None => vec![Mat4::IDENTITY; joints.len()],
                };
                if ibms.len() < joints.len() {
                    return Err(bad(format!(
                        "skin {} has {} joints but {} inverse bind matrices",
                        s.index(),
                        joints.len(),
                        ibms.len()
                    )));
                }
                joints
                    .iter()
                    .zip(&ibms)
                    .map(|(j, ibm)| (*j, nodes.world[*j] * *ibm))
                    .collect()
            }
            None => Vec::new(),
        };
        for prim in mesh.primitives() {
            if prim.mode() != gltf::mesh::Mode::Triangles {
                notes.push(format!(
                    "mesh {} has a primitive of {:?}, not triangles: not drawn",
                    mesh.index(),
                    prim.mode()
                ));
                continue;
            }
            let Some(pa) = prim.get(&gltf::Semantic::Positions) else {
                continue;
            };
            let pos: Vec<Vec3> = c
                .floats(&pa, Dimensions::Vec3, "positions")?
                .into_iter()
                .map(|v| Vec3::new(v[0], v[1], v[2]))
                .collect();
            if vertices + pos.len() > MAX_VERTICES {
                notes.push(format!(
                    "the meshes exceed {MAX_VERTICES} vertices: the rest is not drawn"
                ));
                return Ok(out);
            }
            vertices += pos.len();
            let nrm: Vec<Vec3> = match prim.get(&gltf::Semantic::Normals) {
                Some(a) => c
                    .floats(&a, Dimensions::Vec3, "normals")?
                    .into_iter()
                    .map(|v| Vec3::new(v[0], v[1], v[2]))
                    .collect(),
                None => Vec::new(),
            };
            if !nrm.is_empty() && nrm.len() != pos.len() {
                return Err(bad(format!(
                    "mesh {}: {} normals for {} positions",
                    mesh.index(),
                    nrm.len(),
                    pos.len()
                )));
            }
            let idx: Vec<u32> = match prim.indices() {
                Some(a) => c.ints(&a, "indices")?.into_iter().map(|v| v[0]).collect(),
                None => (0..pos.len() as u32).collect(),
            };
            if let Some(i) = idx.iter().find(|i| **i as usize >= pos.len()) {
                return Err(bad(format!(
                    "mesh {}: index {i} is beyond its {} vertices",
                    mesh.index(),
                    pos.len()
                )));
            }
            let triangles: Vec<[u32; 3]> =
                idx.chunks_exact(3).map(|t| [t[0], t[1], t[2]]).collect();
            let mut p = paint(&prim.material());
            let set = prim
                .material()
                .pbr_metallic_roughness()
                .base_color_texture()
                .map_or(0, |t| t.tex_coord());
            let uvs: Vec<Vec2> = match (p.image, prim.get(&gltf::Semantic::TexCoords(set))) {
                (Some(_), Some(a)) => c
                    .floats(&a, Dimensions::Vec2, "texture coordinates")?
                    .into_iter()
                    .map(|v| Vec2::new(v[0], 1.0 - v[1]))
                    .collect(),
                _ => Vec::new(),
            };
            if uvs.len() != pos.len() {
                p.image = None;
            }
            let skinned = match (
                joint_mats.is_empty(),
                prim.get(&gltf::Semantic::Joints(0)),
                prim.get(&gltf::Semantic::Weights(0)),
            ) {
                (false, Some(j), Some(w)) => Some((c.ints(&j, "joints")?, {
                    c.floats(&w, Dimensions::Vec4, "weights")?
                })),
                _ => None,
            };
            let piece = match skinned {
                Some((js, ws)) => {
                    if js.len() != pos.len() || ws.len() != pos.len() {
                        return Err(bad(format!(
                            "mesh {}: joints and weights do not match its {} vertices",
                            mesh.index(),
                            pos.len()
                        )));
                    }
                    let mut positions = Vec::with_capacity(pos.len());
                    let mut normals = Vec::with_capacity(nrm.len());
                    let mut carry = Vec::with_capacity(pos.len());
                    for (v, (j, w)) in pos.iter().zip(js.iter().zip(&ws)) {
                        let mut m = Mat4::ZERO;
                        let mut by = Vec::new();
                        let total: f32 = w.iter().filter(|x| **x > 0.0).sum();
                        for (k, x) in j.iter().zip(w) {
                            if *x <= 0.0 {
                                continue;
                            }
                            let (node, jm) = joint_mats.get(*k as usize).ok_or_else(|| {
                                bad(format!(
                                    "mesh {}: joint {k} is beyond its skin's {} joints",
                                    mesh.index(),
                                    joint_mats.len()
                                ))
                            })?;
                            m += *jm * (*x / total);
                            by.push((*node, *x / total));
                        }
                        if by.is_empty() {
                            m = nodes.world[node.index()];
                        }
                        let i = positions.len();
                        positions.push(m.transform_point3(*v));
                        if let Some(n) = nrm.get(i) {
                            normals.push(m.transform_vector3(*n).normalize_or(Vec3::Y));
                        }
                        carry.push(by);
                    }
                    Piece {
                        positions,
                        normals,
                        triangles,
                        uvs,
                        paint: p,
                        carry: Carry::Skin(carry),
                    }
                }
                None => {
                    let m = nodes.world[node.index()];
                    // A mirroring transform turns the faces inside out.
                    let triangles = if m.determinant() < 0.0 {
                        triangles.iter().map(|t| [t[0], t[2], t[1]]).collect()
                    } else {
                        triangles
                    };
                    Piece {
                        positions: pos.iter().map(|v| m.transform_point3(*v)).collect(),
                        normals: nrm
                            .iter()
                            .map(|n| m.transform_vector3(*n).normalize_or(Vec3::Y))
                            .collect(),
                        triangles,
                        uvs,
                        paint: p,
                        carry: Carry::Rigid(node.index()),
                    }
                }
            };
            out.push(piece);
        }
    }
    notes.dedup();
    Ok(out)
}
