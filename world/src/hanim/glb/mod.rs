//! An avatar as a glTF 2.0 binary (`.glb`) with one skin, for the browser
//! page and for glTF tools. Pure: bytes in memory, no files.
//!
//! The contract the page relies on: the skin's joints are nodes named by
//! each present [`Part`]'s snake_case name, parented as the body's parts
//! are ([`Body::parent`]); at rest each joint node's translation is its
//! rest position minus its parent's (the pelvis's is its rest position,
//! a top-level node), rotation identity, scale 1; the inverse bind
//! matrices are translations by minus the rest positions. Setting each
//! joint's rotation to a pose's `local[part]` and the pelvis's position
//! and rotation to the pose's root reproduces `Rig::world`. The mesh is in
//! the avatar frame at rest, each vertex weighted to the parts that move
//! it (rigid shapes 1.0 to one part, the X3D skin up to 4 parts).
//! Colours are the file's, converted from sRGB to glTF's linear factors.

mod figure;

use std::collections::{BTreeMap, HashMap};

use glam::{Vec3, Vec4};
use serde_json::{Value, json};

use super::Avatar;
use super::geometry::{Bind, Geometry, Look, Surface};
use crate::body::{Body, Part};

pub use figure::generate;

/// Why an avatar cannot be written as glTF.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum GlbError {
    #[error("the body has no pelvis (sacroiliac or humanoid_root joint) for the skin's root")]
    NoPelvis,
    #[error("the body's {part:?} is not at a finite position")]
    NotFinite { part: Part },
    #[error("the geometry makes a {bytes}-byte binary, over glTF's 4 GiB limit")]
    TooLarge { bytes: usize },
}

/// A written `.glb` and what is in it.
#[derive(Debug, Clone, PartialEq)]
pub struct Glb {
    pub bytes: Vec<u8>,
    /// Joints of the skin (the body's present parts).
    pub joints: usize,
    pub vertices: usize,
    pub triangles: usize,
    /// Top minus bottom of the mesh at rest, metres.
    pub height: f32,
    /// True when the file had no usable geometry and a body was generated.
    pub generated: bool,
    /// What was left out (textures without an image).
    pub warnings: Vec<String>,
}

/// The glTF name of a part: its serde snake_case name.
#[must_use]
pub fn joint_name(p: Part) -> String {
    serde_json::to_value(p)
        .ok()
        .and_then(|v| v.as_str().map(str::to_string))
        .unwrap_or_else(|| format!("{p:?}"))
}

/// The avatar's own geometry, or a generated body when it has none.
///
/// # Errors
///
/// [`GlbError`] when the body has no pelvis or a joint at no finite place.
pub fn write(avatar: &Avatar) -> Result<Glb, GlbError> {
    write_body(&avatar.body, &avatar.geometry)
}

fn srgb_to_linear(c: f32) -> f32 {
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

fn linear(c: Vec3) -> [f32; 3] {
    [
        srgb_to_linear(c.x),
        srgb_to_linear(c.y),
        srgb_to_linear(c.z),
    ]
}

/// The binary chunk being built: each view 4-byte aligned.
#[derive(Default)]
struct Bin {
    data: Vec<u8>,
    views: Vec<Value>,
    accessors: Vec<Value>,
}

impl Bin {
    fn view(&mut self, bytes: &[u8], target: Option<u32>) -> usize {
        while !self.data.len().is_multiple_of(4) {
            self.data.push(0);
        }
        let mut v = json!({
            "buffer": 0,
            "byteOffset": self.data.len(),
            "byteLength": bytes.len(),
        });
        if let Some(t) = target {
            v["target"] = json!(t);
        }
        self.data.extend_from_slice(bytes);
        self.views.push(v);
        self.views.len() - 1
    }

    /// An accessor over `count` elements of `kind` (`VEC3`…) made of
    /// `component` (5126 float, 5121 u8, 5123 u16, 5125 u32).
    fn accessor(
        &mut self,
        bytes: &[u8],
        target: Option<u32>,
        component: u32,
        kind: &str,
        count: usize,
        extra: Value,
    ) -> usize {
        let view = self.view(bytes, target);
        let mut a = json!({
            "bufferView": view,
            "componentType": component,
            "count": count,
            "type": kind,
        });
        if let (Value::Object(a), Value::Object(e)) = (&mut a, extra) {
            a.extend(e);
        }
        self.accessors.push(a);
        self.accessors.len() - 1
    }

    fn floats(&mut self, v: &[f32], kind: &str, count: usize, extra: Value) -> usize {
        let bytes: Vec<u8> = v.iter().flat_map(|x| x.to_le_bytes()).collect();
        self.accessor(&bytes, Some(34962), 5126, kind, count, extra)
    }
}

/// One primitive's vertices, merged where equal.
#[derive(Default)]
struct Prim {
    pos: Vec<Vec3>,
    nrm: Vec<Vec3>,
    col: Vec<Vec4>,
    uv: Vec<[f32; 2]>,
    joints: Vec<[u8; 4]>,
    weights: Vec<[f32; 4]>,
    index: Vec<u32>,
    seen: HashMap<Vec<u32>, u32>,
}

impl Prim {
    fn vertex(
        &mut self,
        p: Vec3,
        n: Vec3,
        c: Option<Vec4>,
        uv: Option<[f32; 2]>,
        j: [u8; 4],
        w: [f32; 4],
    ) -> u32 {
        let mut key: Vec<u32> = Vec::with_capacity(20);
        key.extend(p.to_array().map(f32::to_bits));
        key.extend(n.to_array().map(f32::to_bits));
        if let Some(c) = c {
            key.extend(c.to_array().map(f32::to_bits));
        }
        if let Some(uv) = uv {
            key.extend(uv.map(f32::to_bits));
        }
        key.push(u32::from_le_bytes(j));
        key.extend(w.map(f32::to_bits));
        if let Some(&i) = self.seen.get(&key) {
            return i;
        }
        let i = self.pos.len() as u32;
        self.pos.push(p);
        self.nrm.push(n);
        if let Some(c) = c {
            self.col.push(c);
        }
        if let Some(uv) = uv {
            self.uv.push(uv);
        }
        self.joints.push(j);
        self.weights.push(w);
        self.seen.insert(key, i);
        i
    }
}

fn material(
    look: &Look,
    vertex_colours: bool,
    texture: Option<usize>,
) -> (Value, Vec<&'static str>) {
    let alpha = 1.0 - look.transparency;
    // Vertex colours replace the diffuse colour (COLOR_0 multiplies it).
    let base = if vertex_colours {
        [1.0, 1.0, 1.0]
    } else {
        linear(look.diffuse)
    };
    // Blinn-Phong's exponent (128 × shininess) to a roughness.
    let roughness = match look.specular {
        Some(s) if s.max_element() > 0.0 => (2.0 / (128.0 * look.shininess + 2.0))
            .sqrt()
            .sqrt()
            .clamp(0.05, 1.0),
        _ => 1.0,
    };
    let mut pbr = json!({
        "baseColorFactor": [base[0], base[1], base[2], alpha],
        "metallicFactor": 0.0,
        "roughnessFactor": roughness,
    });
    if let Some(t) = texture {
        pbr["baseColorTexture"] = json!({ "index": t });
    }
    let mut m = json!({
        "name": look.name.clone().unwrap_or_else(|| "material".into()),
        "pbrMetallicRoughness": pbr,
        "doubleSided": look.double_sided,
    });
    let mut used = Vec::new();
    if look.emissive.max_element() > 0.0 {
        m["emissiveFactor"] = json!(linear(look.emissive));
    }
    if alpha < 1.0 {
        m["alphaMode"] = json!("BLEND");
    }
    let mut ext = serde_json::Map::new();
    if !look.lit {
        ext.insert("KHR_materials_unlit".into(), json!({}));
        used.push("KHR_materials_unlit");
    } else if let Some(s) = look.specular
        && s.max_element() > 0.0
    {
        // glTF's dielectric F0 is 0.04 times this factor: white VRML
        // specular becomes a strong (F0 0.25) highlight.
        let f = linear(s).map(|x| x * 6.25);
        ext.insert(
            "KHR_materials_specular".into(),
            json!({ "specularColorFactor": f }),
        );
        used.push("KHR_materials_specular");
    }
    if !ext.is_empty() {
        m["extensions"] = Value::Object(ext);
    }
    (m, used)
}

/// The skinned glTF of a body with its geometry (a generated one when
/// `geometry` has no triangles).
///
/// # Errors
///
/// As [`write`].
pub fn write_body(body: &Body, geometry: &Geometry) -> Result<Glb, GlbError> {
    if !body.has(Part::Pelvis) {
        return Err(GlbError::NoPelvis);
    }
    if let Some((p, _)) = body.rest.iter().find(|(_, v)| !v.is_finite()) {
        return Err(GlbError::NotFinite { part: *p });
    }
    let generated_geometry;
    let usable = geometry.surfaces.iter().any(|s| !s.triangles.is_empty());
    let geometry = if usable {
        geometry
    } else {
        generated_geometry = figure::generate(body);
        &generated_geometry
    };
    let parts: Vec<Part> = Part::ALL.into_iter().filter(|p| body.has(*p)).collect();
    let index_of: BTreeMap<Part, u8> = parts
        .iter()
        .enumerate()
        .map(|(i, p)| (*p, i as u8))
        .collect();
    let mut warnings = Vec::new();
    let mut bin = Bin::default();

    // Images and textures: only those with an image.
    let mut images = Vec::new();
    let mut textures = Vec::new();
    let mut samplers = Vec::new();
    let mut texture_of: Vec<Option<usize>> = Vec::new();
    for t in &geometry.textures {
        match &t.image {
            Some(img) => {
                let view = bin.view(&img.bytes, None);
                images.push(json!({ "bufferView": view, "mimeType": img.mime }));
                let wrap = |r: bool| if r { 10497 } else { 33071 };
                samplers.push(json!({
                    "magFilter": 9729, "minFilter": 9987,
                    "wrapS": wrap(t.repeat_s), "wrapT": wrap(t.repeat_t),
                }));
                textures.push(json!({ "source": images.len() - 1, "sampler": samplers.len() - 1 }));
                texture_of.push(Some(textures.len() - 1));
            }
            None => {
                warnings.push(format!(
                    "the texture {:?} has no image beside the file: drawn in its Material's colour",
                    t.urls.first().cloned().unwrap_or_default()
                ));
                texture_of.push(None);
            }
        }
    }

    // Primitives by (look, vertex colours).
    let mut prims: BTreeMap<(usize, bool), Prim> = BTreeMap::new();
    for s in geometry.surfaces.iter() {
        add_surface(s, geometry, &texture_of, &index_of, &mut prims);
    }
    let mut materials = Vec::new();
    let mut used_ext: Vec<&str> = Vec::new();
    let mut primitives = Vec::new();
    let (mut lo, mut hi) = (Vec3::splat(f32::MAX), Vec3::splat(f32::MIN));
    let (mut vertices, mut triangles) = (0, 0);
    for ((look_i, colours), p) in &prims {
        if p.index.is_empty() {
            continue;
        }
        let look = &geometry.looks[*look_i];
        let tex = look.texture.and_then(|t| texture_of[t]);
        let (m, used) = material(look, *colours, tex);
        materials.push(m);
        for u in used {
            if !used_ext.contains(&u) {
                used_ext.push(u);
            }
        }
        let plo = p.pos.iter().fold(Vec3::splat(f32::MAX), |a, v| a.min(*v));
        let phi = p.pos.iter().fold(Vec3::splat(f32::MIN), |a, v| a.max(*v));
        lo = lo.min(plo);
        hi = hi.max(phi);
        vertices += p.pos.len();
        triangles += p.index.len() / 3;
        let n = p.pos.len();
        let flat = |v: &[Vec3]| v.iter().flat_map(|x| x.to_array()).collect::<Vec<f32>>();
        let mut attrs = serde_json::Map::new();
        attrs.insert(
            "POSITION".into(),
            json!(bin.floats(
                &flat(&p.pos),
                "VEC3",
                n,
                json!({"min": plo.to_array(), "max": phi.to_array()})
            )),
        );
        attrs.insert(
            "NORMAL".into(),
            json!(bin.floats(&flat(&p.nrm), "VEC3", n, json!({}))),
        );
        if *colours {
            let c: Vec<f32> = p.col.iter().flat_map(|x| x.to_array()).collect();
            attrs.insert(
                "COLOR_0".into(),
                json!(bin.floats(&c, "VEC4", n, json!({}))),
            );
        }
        if tex.is_some() && p.uv.len() == n {
            let u: Vec<f32> = p.uv.iter().flatten().copied().collect();
            attrs.insert(
                "TEXCOORD_0".into(),
                json!(bin.floats(&u, "VEC2", n, json!({}))),
            );
        }
        let j: Vec<u8> = p.joints.iter().flatten().copied().collect();
        attrs.insert(
            "JOINTS_0".into(),
            json!(bin.accessor(&j, Some(34962), 5121, "VEC4", n, json!({}))),
        );
        let w: Vec<f32> = p.weights.iter().flatten().copied().collect();
        attrs.insert(
            "WEIGHTS_0".into(),
            json!(bin.floats(&w, "VEC4", n, json!({}))),
        );
        let indices = if n < 65535 {
            let b: Vec<u8> = p
                .index
                .iter()
                .flat_map(|i| (*i as u16).to_le_bytes())
                .collect();
            bin.accessor(&b, Some(34963), 5123, "SCALAR", p.index.len(), json!({}))
        } else {
            let b: Vec<u8> = p.index.iter().flat_map(|i| i.to_le_bytes()).collect();
            bin.accessor(&b, Some(34963), 5125, "SCALAR", p.index.len(), json!({}))
        };
        primitives.push(json!({
            "attributes": attrs,
            "indices": indices,
            "material": materials.len() - 1,
        }));
    }

    // Joints: translation from the parent, the pelvis a top-level node.
    let mut nodes: Vec<Value> = parts
        .iter()
        .map(|p| {
            let rest = body.rest[p];
            let t = match body.parent(*p) {
                Some(q) => rest - body.rest[&q],
                None => rest,
            };
            let mut n = json!({ "name": joint_name(*p), "translation": t.to_array() });
            let kids: Vec<usize> = parts
                .iter()
                .enumerate()
                .filter(|(_, c)| body.parent(**c) == Some(*p))
                .map(|(i, _)| i)
                .collect();
            if !kids.is_empty() {
                n["children"] = json!(kids);
            }
            n
        })
        .collect();
    let ibm: Vec<f32> = parts
        .iter()
        .flat_map(|p| glam::Mat4::from_translation(-body.rest[p]).to_cols_array())
        .collect();
    let ibm_bytes: Vec<u8> = ibm.iter().flat_map(|x| x.to_le_bytes()).collect();
    let ibm = bin.accessor(&ibm_bytes, None, 5126, "MAT4", parts.len(), json!({}));
    let pelvis = index_of[&Part::Pelvis] as usize;
    let mesh_node = nodes.len();
    nodes.push(json!({ "name": "body", "mesh": 0, "skin": 0 }));

    let mut doc = json!({
        "asset": { "version": "2.0", "generator": "livingspace world::hanim::glb" },
        "scene": 0,
        "scenes": [{ "name": "avatar", "nodes": [pelvis, mesh_node] }],
        "nodes": nodes,
        "skins": [{ "name": "body", "joints": (0..parts.len()).collect::<Vec<_>>(),
                    "inverseBindMatrices": ibm, "skeleton": pelvis }],
        "meshes": [{ "name": "body", "primitives": primitives }],
        "materials": materials,
        "accessors": bin.accessors,
        "bufferViews": bin.views,
        "buffers": [{ "byteLength": bin.data.len() }],
    });
    if !images.is_empty() {
        doc["images"] = json!(images);
        doc["textures"] = json!(textures);
        doc["samplers"] = json!(samplers);
    }
    if !used_ext.is_empty() {
        doc["extensionsUsed"] = json!(used_ext);
    }
    let bytes = pack(&doc, &bin.data)?;
    Ok(Glb {
        bytes,
        joints: parts.len(),
        vertices,
        triangles,
        height: if vertices > 0 { hi.y - lo.y } else { 0.0 },
        generated: !usable,
        warnings,
    })
}

/// Adds a surface's triangles to the primitive of its look.
fn add_surface(
    s: &Surface,
    g: &Geometry,
    texture_of: &[Option<usize>],
    index_of: &BTreeMap<Part, u8>,
    prims: &mut BTreeMap<(usize, bool), Prim>,
) {
    let look = &g.looks[s.look];
    let textured = look.texture.and_then(|t| texture_of[t]).is_some();
    let colours = s.colors.as_ref().filter(|c| c.len() == s.positions.len());
    let prim = prims.entry((s.look, colours.is_some())).or_default();
    // Parts the body lacks ride on the nearest it has.
    let slot = |p: Part| -> u8 {
        let mut q = Some(p);
        while let Some(x) = q {
            if let Some(i) = index_of.get(&x) {
                return *i;
            }
            q = x.canonical_parent();
        }
        0
    };
    let influence = |v: usize| -> ([u8; 4], [f32; 4]) {
        match &s.bind {
            Bind::Rigid(p) => ([slot(*p), 0, 0, 0], [1.0, 0.0, 0.0, 0.0]),
            Bind::Skin(w) => {
                let mut by: BTreeMap<u8, f32> = BTreeMap::new();
                for (p, x) in w.get(v).map_or(&[][..], Vec::as_slice) {
                    *by.entry(slot(*p)).or_default() += x;
                }
                let mut list: Vec<(u8, f32)> = by.into_iter().collect();
                list.sort_by(|a, b| b.1.total_cmp(&a.1));
                list.truncate(4);
                let total: f32 = list.iter().map(|x| x.1).sum();
                let (mut j, mut wt) = ([0u8; 4], [0f32; 4]);
                if total <= 0.0 {
                    wt[0] = 1.0;
                } else {
                    for (k, (i, x)) in list.iter().enumerate() {
                        j[k] = *i;
                        wt[k] = x / total;
                    }
                }
                (j, wt)
            }
        }
    };
    let mut map = vec![u32::MAX; s.positions.len()];
    for t in &s.triangles {
        let mut idx = [0u32; 3];
        for (k, &v) in t.iter().enumerate() {
            let v = v as usize;
            if map[v] == u32::MAX {
                let c = colours.map(|c| {
                    let c = c[v].clamp(Vec4::ZERO, Vec4::ONE);
                    let l = linear(c.truncate());
                    Vec4::new(l[0], l[1], l[2], c.w)
                });
                let uv = if textured {
                    s.uvs
                        .as_ref()
                        .and_then(|u| u.get(v))
                        .map(|u| [u.x, 1.0 - u.y])
                } else {
                    None
                };
                let (j, w) = influence(v);
                let n = s.normals[v].try_normalize().unwrap_or(Vec3::Y);
                map[v] = prim.vertex(s.positions[v], n, c, uv, j, w);
            }
            idx[k] = map[v];
        }
        if idx[0] != idx[1] && idx[1] != idx[2] && idx[0] != idx[2] {
            prim.index.extend(idx);
        }
    }
}

/// The GLB container: header, JSON chunk (space padded), BIN chunk (zero
/// padded), each a multiple of 4 bytes.
fn pack(doc: &Value, bin: &[u8]) -> Result<Vec<u8>, GlbError> {
    let mut json = serde_json::to_vec(doc).unwrap_or_default();
    while !json.len().is_multiple_of(4) {
        json.push(b' ');
    }
    let mut data = bin.to_vec();
    while !data.len().is_multiple_of(4) {
        data.push(0);
    }
    let total = 12 + 8 + json.len() + 8 + data.len();
    let too_large = || GlbError::TooLarge { bytes: total };
    let len32 = |n: usize| u32::try_from(n).map_err(|_| too_large());
    let mut out = Vec::with_capacity(total);
    out.extend_from_slice(b"glTF");
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&len32(total)?.to_le_bytes());
    out.extend_from_slice(&len32(json.len())?.to_le_bytes());
    out.extend_from_slice(b"JSON");
    out.extend_from_slice(&json);
    out.extend_from_slice(&len32(data.len())?.to_le_bytes());
    out.extend_from_slice(b"BIN\0");
    out.extend_from_slice(&data);
    Ok(out)
}

/// The JSON and binary chunks of a GLB, checked for the layout [`pack`]
/// writes; `None` when it is not one.
#[must_use]
pub fn unpack(glb: &[u8]) -> Option<(Value, &[u8])> {
    let u32_at = |o: usize| Some(u32::from_le_bytes(glb.get(o..o + 4)?.try_into().ok()?) as usize);
    if glb.get(0..4)? != b"glTF" || u32_at(4)? != 2 || u32_at(8)? != glb.len() {
        return None;
    }
    let jlen = u32_at(12)?;
    if glb.get(16..20)? != b"JSON" {
        return None;
    }
    let json = serde_json::from_slice(glb.get(20..20 + jlen)?).ok()?;
    let b = 20 + jlen;
    let blen = u32_at(b)?;
    if glb.get(b + 4..b + 8)? != b"BIN\0" {
        return None;
    }
    Some((json, glb.get(b + 8..b + 8 + blen)?))
}

#[cfg(test)]
mod tests;
