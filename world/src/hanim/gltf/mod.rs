//! VRM and glTF humanoids: `.vrm` (VRM 1.0 `VRMC_vrm`, VRM 0.x `VRM`) and
//! `.glb` / `.gltf` with a skin, read with the `gltf` crate from the file
//! alone ([`container`]: a buffer outside the file is refused).
//!
//! The humanoid's bones are found ([`bones`]: the VRM humanoid, else rig
//! names, else the skeleton's shape) and named as H-Anim joints; the
//! meshes are posed at rest ([`pieces`]); a VRM 0.x figure is turned to
//! face +Z; arms held out (VRM's T-pose) are lowered to hang, with the
//! skin; and the result is written as an H-Anim scene graph (joints by
//! `center`, rigid parts in Segments, the skin as the Humanoid's
//! skinCoord) that [`reduce`](super::reduce) makes an [`Avatar`] of, as
//! it does for VRML97 and X3D files.

mod bones;
mod container;
mod pieces;
mod scene;
mod tpose;

use std::collections::BTreeMap;

use super::{Avatar, Format, LoadError};
use bones::{Bones, Found};

/// True when the bytes look like glTF (GLB magic, or JSON with an `asset`).
#[must_use]
pub fn looks_like_gltf(bytes: &[u8]) -> bool {
    if bytes.starts_with(b"glTF") {
        return true;
    }
    let t = bytes.trim_ascii_start();
    t.starts_with(b"{") && bytes.windows(7).take(4096).any(|w| w == b"\"asset\"")
}

/// Reads a VRM or glTF humanoid.
///
/// # Errors
///
/// [`LoadError::Gltf`] for a malformed file (truncated, a chunk lying
/// about its length, bad accessors), [`LoadError::GltfExternal`] for a
/// buffer outside the file, [`LoadError::NotHumanoid`] when no humanoid
/// can be found, and whatever [`reduce`](super::reduce) refuses.
pub fn parse(bytes: &[u8], name_hint: &str) -> Result<Avatar, LoadError> {
    let c = container::read(bytes)?;
    let mut notes = Vec::new();
    let mut nodes = pieces::nodes(&c)?;
    let count = nodes.world.len();
    let skinned: Vec<usize> = {
        let mut v: Vec<usize> = c
            .doc
            .skins()
            .flat_map(|s| s.joints().map(|j| j.index()).collect::<Vec<_>>())
            .collect();
        v.sort_unstable();
        v.dedup();
        v
    };
    let (found, bones) = match bones::vrm(&c.json, count, &mut notes) {
        Some(v) => v,
        None => {
            if skinned.len() > super::MAX_JOINTS {
                return Err(LoadError::TooManyJoints {
                    limit: super::MAX_JOINTS,
                });
            }
            if skinned.is_empty() {
                return Err(LoadError::NotHumanoid {
                    lacking: "it has no skin and no VRM humanoid (neither a VRMC_vrm nor a VRM \
                              extension)"
                        .into(),
                });
            }
            find_plain(&nodes, &skinned)?
        }
    };
    let missing: Vec<&str> = bones::WALKING
        .iter()
        .copied()
        .filter(|b| !bones.contains_key(*b))
        .collect();
    if !missing.is_empty() {
        return Err(LoadError::NotHumanoid {
            lacking: format!(
                "its {} lacks the bones walking needs: {}",
                match found {
                    Found::Vrm1 | Found::Vrm0 => "VRM humanoid",
                    Found::Names | Found::Shape => "skin",
                },
                missing.join(", ")
            ),
        });
    }
    let format = match found {
        Found::Vrm1 => Format::Vrm1,
        Found::Vrm0 => Format::Vrm0,
        _ if c.binary => Format::GltfBinary,
        _ => Format::GltfJson,
    };
    match found {
        Found::Names => notes.push("its bones are found by their names".into()),
        Found::Shape => notes.push(
            "its nodes have no names a rig uses: the bones are found by the skeleton's shape \
             (legs down from the hips, arms out from the chest, neck and head up)"
                .into(),
        ),
        _ => {}
    }
    if found == Found::Vrm0 {
        // VRM 0.x faces −Z: turn it to face +Z, as H-Anim and VRM 1.0 do.
        let half = glam::Mat4::from_rotation_y(std::f32::consts::PI);
        for w in &mut nodes.world {
            *w = half * *w;
        }
    }
    let mut pieces = pieces::pieces(&c, &nodes, &mut notes)?;
    let rides = rides(&nodes, &bones);
    let mut pos: BTreeMap<usize, glam::Vec3> = bones
        .values()
        .map(|n| (*n, nodes.world[*n].w_axis.truncate()))
        .collect();
    tpose::lower_arms(&bones, &rides, &nodes, &mut pos, &mut pieces, &mut notes);
    let name = meta_name(&c.json).unwrap_or_else(|| name_hint.to_string());
    let graph = scene::build(&scene::Input {
        name: &name,
        version: match found {
            Found::Vrm1 => "VRM 1.0 humanoid",
            Found::Vrm0 => "VRM 0.x humanoid",
            _ => "glTF 2.0 skin",
        },
        bones: &bones,
        pos: &pos,
        rides: &rides,
        nodes: &nodes,
        pieces: &pieces,
    })?;
    let mut avatar = super::reduce::reduce(&graph, format, name_hint)?;
    images(&c, &mut avatar.geometry, &mut notes);
    // A note of ours goes first; the reducer's follow.
    notes.dedup();
    notes.extend(avatar.warnings);
    avatar.warnings = notes;
    Ok(avatar)
}

/// Bones of a glTF without a VRM humanoid: by names, else by shape.
fn find_plain(nodes: &pieces::Nodes, skinned: &[usize]) -> Result<(Found, Bones), LoadError> {
    let names: Vec<Option<&str>> = skinned.iter().map(|i| nodes.names[*i].as_deref()).collect();
    let by_name: Bones = bones::by_names(&names)
        .into_iter()
        .map(|(b, k)| (b, skinned[k]))
        .collect();
    if bones::WALKING.iter().all(|b| by_name.contains_key(*b)) {
        return Ok((Found::Names, by_name));
    }
    // The skin's joints as a tree: each one's nearest skinned ancestor.
    let n = nodes.world.len();
    let is_joint: Vec<bool> = (0..n).map(|i| skinned.binary_search(&i).is_ok()).collect();
    let mut kids = vec![Vec::new(); n];
    let mut roots = Vec::new();
    for &j in skinned {
        let mut p = nodes.parent[j];
        while let Some(q) = p {
            if is_joint[q] {
                break;
            }
            p = nodes.parent[q];
        }
        match p {
            Some(q) => kids[q].push(j),
            None => roots.push(j),
        }
    }
    let pos: Vec<glam::Vec3> = nodes.world.iter().map(|w| w.w_axis.truncate()).collect();
    let tree = bones::Tree {
        pos: &pos,
        kids: &kids,
        roots: &roots,
    };
    match bones::by_shape(&tree) {
        Ok(b) => Ok((Found::Shape, b)),
        Err(why) => {
            let named: Vec<&str> = bones::WALKING
                .iter()
                .copied()
                .filter(|b| !by_name.contains_key(*b))
                .collect();
            Err(LoadError::NotHumanoid {
                lacking: format!(
                    "its skin of {} joints is not a humanoid: by name it lacks {}, and by shape \
                     {why}",
                    skinned.len(),
                    named.join(", ")
                ),
            })
        }
    }
}

/// For each node, the bone that carries it: itself if a bone, else its
/// nearest ancestor that is, else the hips.
fn rides(nodes: &pieces::Nodes, bones: &Bones) -> Vec<usize> {
    let is_bone: BTreeMap<usize, ()> = bones.values().map(|n| (*n, ())).collect();
    let hips = bones["hips"];
    (0..nodes.world.len())
        .map(|i| {
            let mut at = Some(i);
            while let Some(k) = at {
                if is_bone.contains_key(&k) {
                    return k;
                }
                at = nodes.parent[k];
            }
            hips
        })
        .collect()
}

/// The glTF's images behind the textures the geometry kept (PNG and JPEG,
/// as glTF allows), from its buffers or data URIs.
fn images(c: &container::Container, g: &mut super::Geometry, notes: &mut Vec<String>) {
    let images: Vec<gltf::Image<'_>> = c.doc.images().collect();
    for t in &mut g.textures {
        let Some(i) = (0..images.len()).find(|i| t.urls.contains(&scene::image_url(*i))) else {
            continue;
        };
        let bytes = match images[i].source() {
            gltf::image::Source::View { view, .. } => c.buffers[view.buffer().index()]
                .get(view.offset()..view.offset().saturating_add(view.length()))
                .map(<[u8]>::to_vec),
            gltf::image::Source::Uri { uri, .. } => container::data_uri(uri),
        };
        let mime = match &bytes {
            Some(b) if b.starts_with(&[0x89, b'P', b'N', b'G']) => "image/png",
            Some(b) if b.starts_with(&[0xff, 0xd8, 0xff]) => "image/jpeg",
            _ => {
                notes.push(format!(
                    "image {i} is not a PNG or JPEG inside the file: drawn in its base colour"
                ));
                continue;
            }
        };
        t.image = bytes.map(|bytes| super::geometry::Image {
            mime,
            bytes,
            path: format!("image {i} of the glTF"),
        });
    }
}

/// The avatar's name in its VRM meta.
fn meta_name(json: &serde_json::Value) -> Option<String> {
    let e = json.get("extensions")?;
    e.pointer("/VRMC_vrm/meta/name")
        .or_else(|| e.pointer("/VRM/meta/title"))
        .and_then(serde_json::Value::as_str)
        .filter(|s| !s.trim().is_empty())
        .map(str::to_string)
}

#[cfg(test)]
mod tests;
