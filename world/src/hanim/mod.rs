//! H-Anim humanoids from real files: VRML97 (`.wrl`, gzip-compressed `.wrz`
//! / `.wrl.gz`) and X3D XML (`.x3d`), H-Anim 1.0, 1.1 and 2.0, reduced to the
//! [`Body`] that motion works with (see ../shared/DESIGN.md, `world/hanim`).
//!
//! [`parse`] detects the format from the content, reads the file into a
//! scene graph ([`vrml`] or [`x3d`]), takes the first humanoid and reduces
//! it ([`reduce`]): joints placed by the whole VRML97 / X3D transform chain
//! ([`skeleton`]; [`rest`] decides whether rotated joints are a pose), hand
//! tips and feet checked by the skeleton's shape ([`extremities`]), rest
//! positions in the avatar frame (metres, Y up, facing
//! +Z, +X to the avatar's left, soles on y = 0), the joint that serves each
//! part, the eye height and where it came from. Whatever is odd about the
//! file and was fixed or guessed is said in [`Avatar::warnings`]; whatever
//! cannot be read is a [`LoadError`] naming the problem, never a panic.
//! The humanoid's own shapes are kept too ([`geometry`]), in the same
//! frame, and [`glb`] writes the avatar as a skinned glTF binary. VRM and
//! skinned glTF files ([`gltf`]) are read into the same scene graph and
//! reduced the same way.

mod error;
mod extremities;
pub mod geometry;
pub mod glb;
pub mod gltf;
pub mod names;
mod reduce;
mod report;
mod rest;
pub mod scene;
mod skeleton;
mod variant;
pub mod vrml;
pub mod x3d;

use std::collections::BTreeMap;
use std::io::Read;
use std::path::Path;

use glam::Vec3;
use serde::Serialize;

use crate::body::{Body, Measures, Part};
pub use error::LoadError;
pub use geometry::Geometry;
pub use reduce::{MAX_HEIGHT_M, MIN_HEIGHT_M};
pub use report::{PartLine, Report};
pub use skeleton::MAX_JOINTS;
pub use variant::default_variant;

/// Largest avatar file accepted, before and after decompression.
pub const MAX_FILE_BYTES: u64 = 16 * 1024 * 1024;

/// The project's own avatar (H-Anim 2.0 X3D, LOA 1 with a few extra joints,
/// 1.75 m, `eyeHeight=1.63`), used when a user brings none.
pub const DEFAULT_AVATAR_X3D: &[u8] = include_bytes!("../../assets/default_avatar.x3d");

/// How the file was written.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[non_exhaustive]
#[serde(rename_all = "snake_case")]
pub enum Format {
    Vrml97,
    /// VRML97 compressed with gzip (`.wrz`, `.wrl.gz`).
    Vrml97Gzip,
    /// X3D in the classic VRML encoding (`.x3dv`).
    X3dClassic,
    X3dXml,
    /// VRM 1.0 (`VRMC_vrm`), a GLB.
    Vrm1,
    /// VRM 0.x (`VRM`), a GLB.
    Vrm0,
    /// A skinned glTF 2.0 binary (`.glb`).
    GltfBinary,
    /// A skinned glTF 2.0 JSON file (`.gltf`, buffers as data URIs).
    GltfJson,
}

impl std::fmt::Display for Format {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Format::Vrml97 => "VRML97",
            Format::Vrml97Gzip => "gzip-compressed VRML97",
            Format::X3dClassic => "X3D classic (VRML) encoding",
            Format::X3dXml => "X3D XML",
            Format::Vrm1 => "VRM 1.0",
            Format::Vrm0 => "VRM 0.x",
            Format::GltfBinary => "glTF binary",
            Format::GltfJson => "glTF JSON",
        })
    }
}

/// A joint of the file's skeleton, at rest in the avatar frame.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Joint {
    /// The name the file gives it (its `name`, else its DEF).
    pub name: String,
    pub def: Option<String>,
    /// The standard name it is taken as (normalised; a side the tree
    /// contradicts is corrected).
    pub role: String,
    /// Index of the parent joint in [`Humanoid::joints`].
    pub parent: Option<usize>,
    pub rest: Vec3,
    pub line: u32,
}

/// A site (end effector, landmark) at rest in the avatar frame.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Site {
    pub name: String,
    pub def: Option<String>,
    pub role: String,
    /// The joint whose segment holds it.
    pub joint: Option<usize>,
    pub rest: Vec3,
}

/// A viewpoint of the humanoid (the eye views among them give the eye height).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct View {
    pub def: Option<String>,
    pub description: String,
    pub rest: Vec3,
}

/// The file's humanoid: its skeleton as written, in the avatar frame.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Humanoid {
    pub name: String,
    /// The `version` field, or what the names suggest when it is empty.
    pub version: String,
    pub info: Vec<String>,
    /// The Humanoid's scale, already applied to every position.
    pub scale: Vec3,
    /// Parents before children.
    pub joints: Vec<Joint>,
    pub sites: Vec<Site>,
    pub viewpoints: Vec<View>,
    /// Where the Humanoid node starts in the file.
    pub line: u32,
}

/// A loaded avatar: the humanoid, the body motion uses, and what was odd.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Avatar {
    pub humanoid: Humanoid,
    pub body: Body,
    /// Everything odd about the file, and what was done about it.
    pub warnings: Vec<String>,
    pub format: Format,
    /// The highest H-Anim level of articulation (0–3) whose joints are all
    /// present, `None` when not even LOA 0 (no humanoid_root).
    pub loa: Option<u8>,
    /// What the next level lacks.
    pub loa_missing: Vec<String>,
    /// Parts the file lacks that were estimated, and how.
    pub estimated: BTreeMap<Part, String>,
    /// The humanoid's own surfaces at rest (empty when the file has none).
    #[serde(skip)]
    pub geometry: Geometry,
}

impl Avatar {
    #[must_use]
    pub fn measures(&self) -> Measures {
        self.body.measures()
    }

    /// True when both legs (hip, knee, ankle) were found.
    #[must_use]
    pub fn can_walk(&self) -> bool {
        self.body.missing_for_walking().is_empty()
    }

    #[must_use]
    pub fn joint_count(&self) -> usize {
        self.humanoid.joints.len()
    }
}

/// Gunzips with a bound on the output, so a small bomb stays small.
fn gunzip(bytes: &[u8]) -> Result<Vec<u8>, LoadError> {
    let mut out = Vec::new();
    flate2::read::MultiGzDecoder::new(bytes)
        .take(MAX_FILE_BYTES + 1)
        .read_to_end(&mut out)
        .map_err(|e| LoadError::Gzip {
            message: e.to_string(),
        })?;
    if out.len() as u64 > MAX_FILE_BYTES {
        return Err(LoadError::TooLarge {
            bytes: out.len() as u64,
            limit: MAX_FILE_BYTES,
        });
    }
    Ok(out)
}

/// Text, or the first byte that shows it is binary. Old VRML files hold
/// Latin-1 in comments and strings, so invalid UTF-8 alone is not binary.
fn as_text(bytes: &[u8]) -> Result<String, LoadError> {
    if let Some(offset) = bytes
        .iter()
        .position(|&b| b == 0 || (b < 0x20 && !matches!(b, b'\n' | b'\r' | b'\t' | 0x0c)))
    {
        return Err(LoadError::NotText {
            offset,
            byte: bytes[offset],
        });
    }
    Ok(String::from_utf8_lossy(bytes).into_owned())
}

/// Reads an avatar from a file's bytes; the format comes from the content.
/// `name_hint` (usually the file name) names a humanoid that has no name.
///
/// # Errors
///
/// A [`LoadError`] naming what is wrong: too large, binary, not VRML97,
/// X3D, VRM or glTF (and [`gltf::parse`]'s refusals), truncated, a syntax
/// error (with its line), a USE cycle, no humanoid, no joints, or a body
/// of implausible size.
pub fn parse(bytes: &[u8], name_hint: &str) -> Result<Avatar, LoadError> {
    if bytes.len() as u64 > MAX_FILE_BYTES {
        return Err(LoadError::TooLarge {
            bytes: bytes.len() as u64,
            limit: MAX_FILE_BYTES,
        });
    }
    if bytes.is_empty() {
        return Err(LoadError::Empty);
    }
    if gltf::looks_like_gltf(bytes) {
        return gltf::parse(bytes, name_hint);
    }
    let (gz, raw) = if bytes.starts_with(&[0x1f, 0x8b]) {
        (true, std::borrow::Cow::Owned(gunzip(bytes)?))
    } else {
        (false, std::borrow::Cow::Borrowed(bytes))
    };
    let text = as_text(&raw)?;
    let body = text.trim_start_matches('\u{feff}').trim_start();
    if body.is_empty() {
        return Err(LoadError::Empty);
    }
    let (format, scene) = if body.starts_with("#VRML V2.0") {
        let f = if gz {
            Format::Vrml97Gzip
        } else {
            Format::Vrml97
        };
        (f, vrml::parse(body)?)
    } else if body.starts_with("#VRML V1.0") {
        return Err(LoadError::Unsupported {
            what: "VRML 1.0".into(),
            fix: "H-Anim humanoids are VRML97 (V2.0) or X3D; convert the file (e.g. with \
                  vrml1tovrml2)"
                .into(),
        });
    } else if body.starts_with("#X3D") {
        (Format::X3dClassic, vrml::parse(body)?)
    } else if body.starts_with('<') {
        (Format::X3dXml, x3d::parse(body)?)
    } else {
        let start: String = body.chars().take(24).collect();
        return Err(LoadError::UnknownFormat { start });
    };
    reduce::reduce(&scene, format, name_hint)
}

/// Reads an avatar file.
///
/// # Errors
///
/// As [`parse`], and [`LoadError::Io`] when the file cannot be read. The
/// ImageTextures it names are read from beside it (a texture that is not
/// there is a warning).
pub fn load_file(path: &Path) -> Result<Avatar, LoadError> {
    let io = |e: std::io::Error| LoadError::Io {
        path: path.display().to_string(),
        message: e.to_string(),
    };
    let len = std::fs::metadata(path).map_err(io)?.len();
    if len > MAX_FILE_BYTES {
        return Err(LoadError::TooLarge {
            bytes: len,
            limit: MAX_FILE_BYTES,
        });
    }
    let mut bytes = Vec::new();
    std::fs::File::open(path)
        .map_err(io)?
        .take(MAX_FILE_BYTES + 1)
        .read_to_end(&mut bytes)
        .map_err(io)?;
    let hint = path
        .file_stem()
        .and_then(|s| s.to_str())
        .unwrap_or("avatar");
    let mut avatar = parse(&bytes, hint)?;
    // Textures are files beside the avatar's.
    let dir = path.parent().unwrap_or(Path::new("."));
    let notes = geometry::resolve_textures(&mut avatar.geometry, dir);
    avatar.warnings.extend(notes);
    Ok(avatar)
}

/// The project's own avatar.
///
/// # Panics
///
/// Never in a build whose tests pass: the embedded file is loaded by a unit
/// test.
#[must_use]
pub fn default_avatar() -> Avatar {
    parse(DEFAULT_AVATAR_X3D, "default_avatar").expect("the embedded default avatar loads")
}

#[cfg(test)]
mod tests;
