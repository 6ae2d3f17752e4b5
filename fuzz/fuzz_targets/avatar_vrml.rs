//! Every text as a VRML97 avatar (what `join --avatar` uploads and the host
//! parses before anyone sees it): the reader, the reduction to a body, and
//! rigging a character on an accepted body answer or refuse, never panic.
#![no_main]

use libfuzzer_sys::fuzz_target;
use world::anim::Character;

fuzz_target!(|data: &[u8]| {
    // The syntax reader alone, on whatever text comes.
    if let Ok(text) = std::str::from_utf8(data) {
        let _ = world::hanim::vrml::parse(text);
    }
    // The whole load, as the host runs it, with the header that routes the
    // bytes to the VRML reader.
    let mut file = b"#VRML V2.0 utf8\n".to_vec();
    file.extend_from_slice(data);
    if let Ok(avatar) = world::hanim::parse(&file, "fuzz") {
        animate(avatar.body);
    }
});

/// What the host does with an accepted body: a character, a few frames of
/// walking and a gesture.
fn animate(body: world::body::Body) {
    let Ok(mut c) = Character::new(body) else {
        return;
    };
    let _ = c.walk(glam::Vec3::new(0.0, 0.0, 1.2));
    let _ = c.wave();
    for _ in 0..3 {
        let _ = c.advance(1.0 / 30.0);
    }
}
