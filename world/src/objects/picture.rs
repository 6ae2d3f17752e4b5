//! Slide images: the one check every image slide passes, whether named in
//! the world file or uploaded, before the host keeps or serves it.
//!
//! An image is a PNG or a JPEG of at most [`MAX_IMAGE_BYTES`] and
//! [`MAX_IMAGE_SIDE`] pixels a side. The size in pixels is read from the
//! file's header before anything is decoded, so a huge image is refused
//! without its pixels ever being allocated; then the whole file is decoded
//! (the `image` crate), so a corrupt one is refused too. An image is named
//! by its content hash (hex SHA-256), which is how it is stored and served
//! (`/slides/HASH`). Plain code: no files, no store.

use std::io::Cursor;

use sha2::{Digest, Sha256};

/// Largest slide image, bytes.
pub const MAX_IMAGE_BYTES: usize = 8 * 1024 * 1024;
/// Largest width or height of a slide image, pixels.
pub const MAX_IMAGE_SIDE: u32 = 4096;

/// The kinds of image a slide may be.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    Png,
    Jpeg,
}

impl Format {
    /// The HTTP content type it is served with.
    #[must_use]
    pub fn media_type(self) -> &'static str {
        match self {
            Format::Png => "image/png",
            Format::Jpeg => "image/jpeg",
        }
    }

    /// What the file's first bytes say it is, if a PNG or a JPEG.
    #[must_use]
    pub fn sniff(bytes: &[u8]) -> Option<Format> {
        if bytes.starts_with(b"\x89PNG\r\n\x1a\n") {
            Some(Format::Png)
        } else if bytes.starts_with(&[0xff, 0xd8, 0xff]) {
            Some(Format::Jpeg)
        } else {
            None
        }
    }
}

/// A checked slide image.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Picture {
    /// Hex SHA-256 of the file: its name in the store and at `/slides/HASH`.
    pub hash: String,
    pub format: Format,
    pub width: u32,
    pub height: u32,
}

/// Why a file is no slide image.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PictureError {
    #[error(
        "it is {bytes} bytes, over the limit of {max} bytes (8 MiB) for a slide image; save it smaller or as a JPEG"
    )]
    TooManyBytes { bytes: usize, max: usize },
    #[error("it is not a PNG or a JPEG image ({0}); save the slide as PNG or JPEG")]
    NotAnImage(String),
    #[error("it is {width} × {height} pixels, over the limit of {max} × {max}; scale it down")]
    TooLarge { width: u32, height: u32, max: u32 },
    #[error("it is a damaged {kind} ({reason}); export the slide again")]
    Corrupt { kind: &'static str, reason: String },
}

/// Hex SHA-256 of `bytes`.
#[must_use]
pub fn content_hash(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// True for something shaped like a [`content_hash`] (64 lower-case hex
/// digits).
#[must_use]
pub fn is_hash(s: &str) -> bool {
    s.len() == 64
        && s.bytes()
            .all(|b| b.is_ascii_digit() || (b'a'..=b'f').contains(&b))
}

/// What a file that is not an image looks like, for the refusal.
fn describe(bytes: &[u8]) -> String {
    let head = bytes.trim_ascii_start();
    let lower: Vec<u8> = head.iter().take(16).map(u8::to_ascii_lowercase).collect();
    if bytes.is_empty() {
        "the file is empty".into()
    } else if lower.starts_with(b"<!doctype html") || lower.starts_with(b"<html") {
        "it is an HTML page".into()
    } else if lower.starts_with(b"<") {
        "it is text markup (XML or HTML)".into()
    } else if head.iter().take(512).all(|b| b.is_ascii()) {
        "it is plain text".into()
    } else {
        let n = bytes.len().min(4);
        format!("it starts with the bytes {:02x?}", &bytes[..n])
    }
}

/// Checks a slide image: its size in bytes, its kind, its size in pixels
/// (from the header, before decoding), then the whole decode.
pub fn check(bytes: &[u8]) -> Result<Picture, PictureError> {
    if bytes.len() > MAX_IMAGE_BYTES {
        return Err(PictureError::TooManyBytes {
            bytes: bytes.len(),
            max: MAX_IMAGE_BYTES,
        });
    }
    let format = Format::sniff(bytes).ok_or_else(|| PictureError::NotAnImage(describe(bytes)))?;
    let kind = match format {
        Format::Png => "PNG",
        Format::Jpeg => "JPEG",
    };
    let corrupt = |e: image::ImageError| PictureError::Corrupt {
        kind,
        reason: e.to_string(),
    };
    let reader = || {
        let mut r = image::ImageReader::new(Cursor::new(bytes));
        r.set_format(match format {
            Format::Png => image::ImageFormat::Png,
            Format::Jpeg => image::ImageFormat::Jpeg,
        });
        r
    };
    // The header alone: no pixel buffer yet.
    let (width, height) = reader().into_dimensions().map_err(corrupt)?;
    if width > MAX_IMAGE_SIDE || height > MAX_IMAGE_SIDE {
        return Err(PictureError::TooLarge {
            width,
            height,
            max: MAX_IMAGE_SIDE,
        });
    }
    if width == 0 || height == 0 {
        return Err(PictureError::Corrupt {
            kind,
            reason: format!("it is {width} × {height} pixels"),
        });
    }
    let mut r = reader();
    let mut limits = image::Limits::default();
    limits.max_image_width = Some(MAX_IMAGE_SIDE);
    limits.max_image_height = Some(MAX_IMAGE_SIDE);
    r.limits(limits);
    r.decode().map_err(corrupt)?;
    Ok(Picture {
        hash: content_hash(bytes),
        format,
        width,
        height,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn png(w: u32, h: u32, rgb: [u8; 3]) -> Vec<u8> {
        let img = image::RgbImage::from_pixel(w, h, image::Rgb(rgb));
        let mut out = Cursor::new(Vec::new());
        img.write_to(&mut out, image::ImageFormat::Png).unwrap();
        out.into_inner()
    }

    #[test]
    fn a_png_and_a_jpeg_pass_with_their_size_and_hash() {
        let p = png(64, 48, [200, 30, 30]);
        let c = check(&p).unwrap();
        assert_eq!((c.format, c.width, c.height), (Format::Png, 64, 48));
        assert_eq!(c.hash, content_hash(&p));
        assert!(is_hash(&c.hash));
        let img = image::RgbImage::from_pixel(32, 32, image::Rgb([10, 200, 10]));
        let mut j = Cursor::new(Vec::new());
        img.write_to(&mut j, image::ImageFormat::Jpeg).unwrap();
        let c = check(j.get_ref()).unwrap();
        assert_eq!((c.format, c.width), (Format::Jpeg, 32));
        assert_eq!(c.format.media_type(), "image/jpeg");
    }

    #[test]
    fn bad_files_are_refused_with_the_reason() {
        let mut p = png(64, 64, [1, 2, 3]);
        let n = p.len();
        p.truncate(n / 2);
        let e = check(&p).unwrap_err();
        assert!(matches!(e, PictureError::Corrupt { .. }), "{e}");
        let e = check(b"<!DOCTYPE html><html><body>hi</body></html>").unwrap_err();
        assert!(e.to_string().contains("HTML page"), "{e}");
        let e = check(&vec![0u8; MAX_IMAGE_BYTES + 1]).unwrap_err();
        assert!(e.to_string().contains("8 MiB"), "{e}");
    }

    /// A small PNG whose header is rewritten to claim `w` × `h` pixels.
    fn png_claiming(w: u32, h: u32) -> Vec<u8> {
        let mut p = png(8, 8, [9, 9, 9]);
        p[16..20].copy_from_slice(&w.to_be_bytes());
        p[20..24].copy_from_slice(&h.to_be_bytes());
        let mut c = !0u32;
        for b in &p[12..29] {
            c ^= u32::from(*b);
            for _ in 0..8 {
                c = if c & 1 == 1 {
                    0xedb8_8320 ^ (c >> 1)
                } else {
                    c >> 1
                };
            }
        }
        p[29..33].copy_from_slice(&(!c).to_be_bytes());
        p
    }

    /// A PNG whose header says 10,000 × 10,000 is refused from the header:
    /// its pixels (400 MB as RGBA) are never decoded (they are not even in
    /// the file, which would be corrupt past its header).
    #[test]
    fn a_huge_image_is_refused_from_its_header() {
        let e = check(&png_claiming(10_000, 10_000)).unwrap_err();
        assert_eq!(
            e,
            PictureError::TooLarge {
                width: 10_000,
                height: 10_000,
                max: MAX_IMAGE_SIDE
            }
        );
        // The same file claiming 8 × 8 is what it says, and passes.
        assert!(check(&png_claiming(8, 8)).is_ok());
        assert!(matches!(
            check(&png_claiming(4096, 4096)),
            Err(PictureError::Corrupt { .. })
        ));
    }
}
