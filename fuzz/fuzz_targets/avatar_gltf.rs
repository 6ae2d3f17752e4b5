//! Every byte string as a VRM or glTF avatar (GLB chunks, glTF JSON, data
//! URIs, accessors, skins, the VRM extensions): the reader, the reduction
//! to a body, the body's glb and rigging a character answer or refuse,
//! never panic.
#![no_main]

use libfuzzer_sys::fuzz_target;
use world::anim::Character;

fuzz_target!(|data: &[u8]| {
    // The glTF reader alone, and the whole load as the host runs it.
    let _ = world::hanim::gltf::parse(data, "fuzz");
    if let Ok(avatar) = world::hanim::parse(data, "fuzz") {
        let _ = world::hanim::glb::write(&avatar);
        if let Ok(mut c) = Character::new(avatar.body) {
            let _ = c.walk(glam::Vec3::new(0.3, 0.0, 1.0));
            for _ in 0..3 {
                let _ = c.advance(1.0 / 30.0);
            }
        }
    }
});
