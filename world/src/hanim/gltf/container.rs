//! The glTF container: a GLB's chunks or a `.gltf`'s JSON, the document
//! (read and validated by the `gltf` crate), the raw JSON for the VRM
//! extensions, every buffer's bytes, and accessors read with every range
//! checked. Only the file itself is read: a buffer whose URI is not a
//! `data:` URI is refused.

use gltf::accessor::{DataType, Dimensions};

use super::super::LoadError;

/// A glTF file read into memory.
pub(super) struct Container {
    pub doc: gltf::Document,
    /// The whole JSON, for the extensions the crate does not model.
    pub json: serde_json::Value,
    /// Every buffer's bytes, by index.
    pub buffers: Vec<Vec<u8>>,
    pub binary: bool,
}

fn bad(message: impl Into<String>) -> LoadError {
    LoadError::Gltf {
        message: message.into(),
    }
}

fn u32_at(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]])
}

/// Splits a GLB into its JSON and BIN chunks, checking every length.
fn split_glb(bytes: &[u8]) -> Result<(&[u8], Option<&[u8]>), LoadError> {
    if bytes.len() < 20 {
        return Err(bad(format!(
            "the GLB is truncated: {} bytes, less than its 12-byte header and a chunk header",
            bytes.len()
        )));
    }
    let version = u32_at(bytes, 4);
    if version != 2 {
        return Err(bad(format!(
            "GLB version {version}: only glTF 2.0 (version 2) is read; re-export the file as glTF 2.0"
        )));
    }
    let total = u32_at(bytes, 8) as usize;
    if total > bytes.len() {
        return Err(bad(format!(
            "the GLB is truncated: its header says {total} bytes, the file has {}",
            bytes.len()
        )));
    }
    if total < 20 {
        return Err(bad(format!(
            "the GLB header gives a length of {total} bytes, too short for any chunk"
        )));
    }
    let data = &bytes[..total];
    let json_len = u32_at(data, 12) as usize;
    if u32_at(data, 16) != 0x4E4F_534A {
        return Err(bad("the GLB's first chunk is not its JSON chunk"));
    }
    let json_end = 20usize
        .checked_add(json_len)
        .filter(|e| *e <= data.len())
        .ok_or_else(|| {
            bad(format!(
                "the GLB's JSON chunk says it is {json_len} bytes, but only {} follow it",
                data.len() - 20
            ))
        })?;
    let json = &data[20..json_end];
    let rest = &data[json_end..];
    if rest.len() < 8 {
        return Ok((json, None));
    }
    let bin_len = u32_at(rest, 0) as usize;
    if u32_at(rest, 4) != 0x004E_4942 {
        return Ok((json, None));
    }
    let bin = rest.get(8..8usize.saturating_add(bin_len)).ok_or_else(|| {
        bad(format!(
            "the GLB's BIN chunk says it is {bin_len} bytes, but only {} follow it",
            rest.len() - 8
        ))
    })?;
    Ok((json, Some(bin)))
}

/// Standard base64 (RFC 4648, with or without padding).
fn base64(text: &str) -> Option<Vec<u8>> {
    let mut out = Vec::with_capacity(text.len() * 3 / 4);
    let mut acc = 0u32;
    let mut bits = 0;
    for c in text.bytes() {
        let v = match c {
            b'A'..=b'Z' => c - b'A',
            b'a'..=b'z' => c - b'a' + 26,
            b'0'..=b'9' => c - b'0' + 52,
            b'+' => 62,
            b'/' => 63,
            b'=' | b'\n' | b'\r' | b' ' => continue,
            _ => return None,
        };
        acc = (acc << 6) | u32::from(v);
        bits += 6;
        if bits >= 8 {
            bits -= 8;
            out.push((acc >> bits) as u8);
        }
    }
    Some(out)
}

/// The bytes of a base64 `data:` URI; `None` for any other URI.
pub(super) fn data_uri(uri: &str) -> Option<Vec<u8>> {
    let (_, payload) = uri.strip_prefix("data:")?.split_once(";base64,")?;
    base64(payload)
}

/// Reads a glTF file (GLB or JSON) and its buffers.
pub(super) fn read(bytes: &[u8]) -> Result<Container, LoadError> {
    let binary = bytes.starts_with(b"glTF");
    let (json_bytes, bin) = if binary {
        split_glb(bytes)?
    } else {
        (bytes, None)
    };
    let json: serde_json::Value = serde_json::from_slice(json_bytes)
        .map_err(|e| bad(format!("its JSON does not parse: {e}")))?;
    let root = gltf::json::Root::from_slice(json_bytes)
        .map_err(|e| bad(format!("its JSON is not a glTF 2.0 document: {e}")))?;
    // gltf-json 1.4's validation indexes a primitive's POSITION accessor
    // before it checks the index: check every attribute's first.
    for (m, mesh) in root.meshes.iter().enumerate() {
        for p in &mesh.primitives {
            for (semantic, a) in &p.attributes {
                let semantic = match semantic {
                    gltf::json::validation::Checked::Valid(s) => s.to_string(),
                    gltf::json::validation::Checked::Invalid => "(unknown)".to_string(),
                };
                if a.value() >= root.accessors.len() {
                    return Err(bad(format!(
                        "mesh {m}'s attribute {semantic} names accessor {}, but the file has {} \
                         accessors",
                        a.value(),
                        root.accessors.len()
                    )));
                }
            }
        }
    }
    let doc = gltf::Document::from_json(root)
        .map_err(|e| bad(format!("the document is invalid: {e}")))?;
    let mut buffers = Vec::new();
    for b in doc.buffers() {
        let data = match b.source() {
            gltf::buffer::Source::Bin => bin
                .ok_or_else(|| {
                    bad(format!(
                        "buffer {} is the GLB's BIN chunk, which the file lacks",
                        b.index()
                    ))
                })?
                .to_vec(),
            gltf::buffer::Source::Uri(uri) => {
                let Some(rest) = uri.strip_prefix("data:") else {
                    return Err(LoadError::GltfExternal { uri: uri.into() });
                };
                let (_, payload) = rest
                    .split_once(";base64,")
                    .ok_or_else(|| bad(format!("buffer {}'s data URI is not base64", b.index())))?;
                base64(payload).ok_or_else(|| {
                    bad(format!("buffer {}'s data URI holds bad base64", b.index()))
                })?
            }
        };
        if data.len() < b.length() {
            return Err(bad(format!(
                "buffer {} says it is {} bytes, but the file holds {}",
                b.index(),
                b.length(),
                data.len()
            )));
        }
        buffers.push(data);
    }
    Ok(Container {
        doc,
        json,
        buffers,
        binary,
    })
}

impl Container {
    /// The bytes of each element of an accessor, every range checked.
    fn elements(
        &self,
        a: &gltf::Accessor<'_>,
        what: &str,
    ) -> Result<(Vec<&[u8]>, DataType, usize), LoadError> {
        let whose = || format!("accessor {} ({what})", a.index());
        if a.sparse().is_some() {
            return Err(bad(format!(
                "{} is sparse, which avatars do not use: re-export without sparse accessors",
                whose()
            )));
        }
        let view = a
            .view()
            .ok_or_else(|| bad(format!("{} has no buffer view", whose())))?;
        let buf = &self.buffers[view.buffer().index()];
        let comp = a.data_type().size();
        let n = a.dimensions().multiplicity();
        let size = comp * n;
        let stride = view.stride().unwrap_or(size);
        if stride < size {
            return Err(bad(format!(
                "{}: its stride {stride} is less than its element size {size}",
                whose()
            )));
        }
        let view_end = view
            .offset()
            .checked_add(view.length())
            .filter(|e| *e <= buf.len())
            .ok_or_else(|| bad(format!("{}: its buffer view runs past its buffer", whose())))?;
        let data = &buf[view.offset()..view_end];
        let count = a.count();
        let need = count
            .checked_sub(1)
            .and_then(|c| c.checked_mul(stride))
            .and_then(|c| c.checked_add(size))
            .and_then(|c| c.checked_add(a.offset()));
        match need {
            Some(end) if end <= data.len() => {}
            _ => {
                return Err(bad(format!(
                    "{}: {count} elements do not fit its buffer view of {} bytes",
                    whose(),
                    data.len()
                )));
            }
        }
        Ok((
            (0..count)
                .map(|i| &data[a.offset() + i * stride..a.offset() + i * stride + size])
                .collect(),
            a.data_type(),
            n,
        ))
    }

    /// An accessor as numbers (`dims` per element; normalised integers
    /// scaled to 0–1 when `normalised`).
    pub fn floats(
        &self,
        a: &gltf::Accessor<'_>,
        dims: Dimensions,
        what: &str,
    ) -> Result<Vec<Vec<f32>>, LoadError> {
        if a.dimensions() != dims {
            return Err(bad(format!(
                "accessor {} ({what}) is {:?}, expected {dims:?}",
                a.index(),
                a.dimensions()
            )));
        }
        let (els, ty, n) = self.elements(a, what)?;
        let norm = a.normalized();
        let comp = ty.size();
        let read = |b: &[u8]| -> f32 {
            match ty {
                DataType::F32 => f32::from_le_bytes([b[0], b[1], b[2], b[3]]),
                DataType::U8 => f32::from(b[0]) / if norm { 255.0 } else { 1.0 },
                DataType::I8 => f32::from(b[0] as i8) / if norm { 127.0 } else { 1.0 },
                DataType::U16 => {
                    f32::from(u16::from_le_bytes([b[0], b[1]])) / if norm { 65535.0 } else { 1.0 }
                }
                DataType::I16 => {
                    f32::from(i16::from_le_bytes([b[0], b[1]])) / if norm { 32767.0 } else { 1.0 }
                }
                DataType::U32 => u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f32,
            }
        };
        let out: Vec<Vec<f32>> = els
            .iter()
            .map(|e| (0..n).map(|k| read(&e[k * comp..])).collect())
            .collect();
        if out.iter().flatten().any(|x| !x.is_finite()) {
            return Err(bad(format!(
                "accessor {} ({what}) holds a number that is not finite",
                a.index()
            )));
        }
        Ok(out)
    }

    /// An accessor of unsigned integers (indices, joint numbers).
    pub fn ints(&self, a: &gltf::Accessor<'_>, what: &str) -> Result<Vec<Vec<u32>>, LoadError> {
        let (els, ty, n) = self.elements(a, what)?;
        let comp = ty.size();
        let read = |b: &[u8]| -> Option<u32> {
            match ty {
                DataType::U8 => Some(u32::from(b[0])),
                DataType::U16 => Some(u32::from(u16::from_le_bytes([b[0], b[1]]))),
                DataType::U32 => Some(u32::from_le_bytes([b[0], b[1], b[2], b[3]])),
                _ => None,
            }
        };
        els.iter()
            .map(|e| (0..n).map(|k| read(&e[k * comp..])).collect())
            .collect::<Option<Vec<Vec<u32>>>>()
            .ok_or_else(|| {
                bad(format!(
                    "accessor {} ({what}) is {ty:?}, expected unsigned integers",
                    a.index()
                ))
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64_decodes() {
        assert_eq!(base64("aGVsbG8=").unwrap(), b"hello");
        assert_eq!(base64("aGVsbG8").unwrap(), b"hello");
        assert!(base64("a*b").is_none());
    }
}
