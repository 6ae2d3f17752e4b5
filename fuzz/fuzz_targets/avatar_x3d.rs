//! Every byte string as an X3D avatar (XML, or gzip of anything): the reader,
//! the reduction to a body, and rigging a character answer or refuse, never
//! panic.
#![no_main]

use libfuzzer_sys::fuzz_target;
use world::anim::Character;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        let _ = world::hanim::x3d::parse(text);
    }
    // The whole load as the host runs it: the content picks the reader
    // (XML, classic VRML encoding, gzip).
    if let Ok(avatar) = world::hanim::parse(data, "fuzz") {
        if let Ok(mut c) = Character::new(avatar.body) {
            let _ = c.walk(glam::Vec3::new(0.3, 0.0, 1.0));
            let _ = c.nod();
            for _ in 0..3 {
                let _ = c.advance(1.0 / 30.0);
            }
        }
    }
});
