//! A board's slides as the world file names them: its `[[slideboard.slide]]`
//! tables (text, or an `image` file) and its `slides = ["deck/01.png", …]`
//! list of image files, each path relative to the world file. Every file
//! is read and checked here ([`crate::objects::picture::check`]) while the
//! world file is loaded, so a bad one stops the host before it serves;
//! the slide then names its image by hash and the bytes go to the host to
//! keep and serve. Reads files; uses `crate::objects` only.

use std::io::Read;
use std::path::Path;
use std::sync::Arc;

use crate::objects::picture::{self, MAX_IMAGE_BYTES, PictureError};
use crate::objects::slideboard::Slide;

/// A checked image a world file's slide shows: what the host keeps and
/// serves at `/slides/HASH`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SlideImage {
    pub hash: String,
    /// `image/png` or `image/jpeg`.
    pub media_type: &'static str,
    pub bytes: Arc<[u8]>,
}

/// Reads and checks the image file `name` (relative to `base`); the error
/// names the file and what is wrong.
pub fn read_image(base: &Path, name: &str) -> Result<SlideImage, String> {
    let path = base.join(name);
    let say = |why: String| format!("slide image '{name}' ({}): {why}", path.display());
    // Read with a bound: a file that says nothing of its length (a
    // device, a pipe) is cut one byte over the limit, not read forever.
    let mut bytes = Vec::new();
    std::fs::File::open(&path)
        .and_then(|f| f.take(MAX_IMAGE_BYTES as u64 + 1).read_to_end(&mut bytes))
        .map_err(|e| say(format!("cannot read it: {e}")))?;
    if bytes.len() > MAX_IMAGE_BYTES {
        let len = std::fs::metadata(&path).map_or(0, |m| m.len());
        return Err(say(PictureError::TooManyBytes {
            bytes: usize::try_from(len).unwrap_or(usize::MAX).max(bytes.len()),
            max: MAX_IMAGE_BYTES,
        }
        .to_string()));
    }
    let p = picture::check(&bytes).map_err(|e| say(e.to_string()))?;
    Ok(SlideImage {
        hash: p.hash,
        media_type: p.format.media_type(),
        bytes: Arc::from(bytes),
    })
}

/// A board's slides: its text slides (each `image` path read, checked and
/// named by hash), then one image slide per file in `files`, titled by the
/// file's name. The images read are added to `images` (once each).
pub fn board_slides(
    base: &Path,
    slides: Vec<Slide>,
    files: &[String],
    images: &mut Vec<SlideImage>,
) -> Result<Vec<Slide>, String> {
    let mut keep = |img: SlideImage| {
        let hash = img.hash.clone();
        if !images.iter().any(|i| i.hash == hash) {
            images.push(img);
        }
        hash
    };
    let mut out = Vec::with_capacity(slides.len() + files.len());
    for mut s in slides {
        if let Some(name) = s.image.take() {
            s.image = Some(keep(read_image(base, &name)?));
        }
        out.push(s);
    }
    for name in files {
        let title = Path::new(name)
            .file_stem()
            .map_or_else(|| name.clone(), |s| s.to_string_lossy().into_owned());
        out.push(Slide {
            title,
            bullets: Vec::new(),
            image: Some(keep(read_image(base, name)?)),
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use std::io::Cursor;

    /// A fresh folder under the system's temporary one.
    fn folder(name: &str) -> std::path::PathBuf {
        let d = std::env::temp_dir().join(format!("ls-slides-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(d.join("deck")).unwrap();
        d
    }

    fn png(rgb: [u8; 3]) -> Vec<u8> {
        let mut out = Cursor::new(Vec::new());
        image::RgbImage::from_pixel(16, 9, image::Rgb(rgb))
            .write_to(&mut out, image::ImageFormat::Png)
            .unwrap();
        out.into_inner()
    }

    const WORLD: &str = "name = \"r\"\n[[slideboard]]\nid = \"board\"\nposition = [0, 0, -3]\nsize = [3, 1.7]\nslides = [\"deck/01.png\", \"deck/02.png\"]\n[[slideboard.slide]]\ntitle = \"Welcome\"\n";

    #[test]
    fn a_world_file_names_image_slides_beside_it() {
        let d = folder("ok");
        std::fs::write(d.join("deck/01.png"), png([200, 0, 0])).unwrap();
        std::fs::write(d.join("deck/02.png"), png([0, 0, 200])).unwrap();
        let file = d.join("w.toml");
        std::fs::write(&file, WORLD).unwrap();
        let w = crate::scene::load_world(&file).unwrap();
        let b = &w.room.boards["board"];
        let titles: Vec<&str> = b.slides.iter().map(|s| s.title.as_str()).collect();
        assert_eq!(titles, ["Welcome", "01", "02"]);
        assert_eq!(b.slides[0].image, None);
        assert_eq!(w.images.len(), 2);
        for (s, img) in b.slides[1..].iter().zip(&w.images) {
            assert_eq!(s.image.as_deref(), Some(img.hash.as_str()));
            assert_eq!(img.media_type, "image/png");
            assert_eq!(crate::objects::picture::content_hash(&img.bytes), img.hash);
        }
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn a_file_without_a_length_is_read_only_up_to_the_limit() {
        let e = super::read_image(std::path::Path::new("/"), "dev/zero").unwrap_err();
        assert!(e.contains("'dev/zero'") && e.contains("8 MiB"), "{e}");
    }

    #[test]
    fn a_bad_image_refuses_the_world_file_naming_it() {
        let d = folder("bad");
        std::fs::write(d.join("deck/01.png"), png([200, 0, 0])).unwrap();
        std::fs::write(
            d.join("deck/02.png"),
            b"<html><body>not a slide</body></html>",
        )
        .unwrap();
        let file = d.join("w.toml");
        std::fs::write(&file, WORLD).unwrap();
        let e = crate::scene::load_world(&file).unwrap_err().to_string();
        assert!(e.contains("deck/02.png") && e.contains("HTML page"), "{e}");
        assert!(e.contains("w.toml:3"), "{e}");
        std::fs::remove_file(d.join("deck/02.png")).unwrap();
        let e = crate::scene::load_world(&file).unwrap_err().to_string();
        assert!(
            e.contains("deck/02.png") && e.contains("cannot read it"),
            "{e}"
        );
        let _ = std::fs::remove_dir_all(&d);
    }
}
