//! Checking the avatar a participant brings (the paper's §3: choosing
//! one's avatar), as plain code the Zone calls: size, the avatar loader's
//! verdict, and the content hash the file is kept and served under.

use std::sync::Arc;

use net::MAX_AVATAR_BYTES;
use world::body::Body;

/// An avatar file the host accepted.
#[derive(Debug, Clone)]
pub struct Accepted {
    /// SHA-256 of the file, lower-case hex: its name at `/avatars/HASH`.
    pub hash: String,
    pub body: Arc<Body>,
    /// What the loader found odd (logged, not refused).
    pub warnings: Vec<String>,
}

/// Avatar files are kept under their content hash, as slide images are:
/// one hex SHA-256 for both.
pub use world::objects::picture::{content_hash, is_hash};

/// Checks an uploaded avatar file; the error is the reason in words.
pub fn check(bytes: &[u8]) -> Result<Accepted, String> {
    if bytes.len() > MAX_AVATAR_BYTES {
        return Err(format!(
            "the file is {} bytes, over the host's limit of {MAX_AVATAR_BYTES} bytes for an avatar \
             (gzip it, or drop its animations)",
            bytes.len()
        ));
    }
    let avatar = world::hanim::parse(bytes, "avatar").map_err(|e| e.to_string())?;
    Ok(Accepted {
        hash: content_hash(bytes),
        body: Arc::new(avatar.body),
        warnings: avatar.warnings,
    })
}

/// The media type to serve an avatar file with, from its content.
#[must_use]
pub fn media_type(bytes: &[u8]) -> &'static str {
    if bytes.starts_with(&[0x1f, 0x8b]) {
        "application/gzip"
    } else if bytes.starts_with(b"glTF") {
        "model/gltf-binary"
    } else if world::hanim::gltf::looks_like_gltf(bytes) {
        "model/gltf+json"
    } else if bytes.trim_ascii_start().starts_with(b"<") {
        "model/x3d+xml"
    } else {
        "model/vrml"
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn accepts_the_default_avatar_and_refuses_junk_with_reasons() {
        let a = check(world::hanim::DEFAULT_AVATAR_X3D).unwrap();
        assert!(is_hash(&a.hash));
        assert_eq!(a.hash, content_hash(world::hanim::DEFAULT_AVATAR_X3D));
        assert!(a.body.has(world::body::Part::LKnee));
        assert_eq!(
            media_type(world::hanim::DEFAULT_AVATAR_X3D),
            "model/x3d+xml"
        );
        let e = check(b"#VRML V2.0 utf8\nShape {}").unwrap_err();
        assert!(e.contains("no H-Anim humanoid"), "{e}");
        let e = check(&vec![b' '; MAX_AVATAR_BYTES + 1]).unwrap_err();
        assert!(e.contains("over the host's limit"), "{e}");
        assert!(!is_hash("../etc/passwd") && !is_hash(&"A".repeat(64)));
    }
}
