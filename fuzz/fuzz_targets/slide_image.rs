//! Every byte string as a slide image (a world file's or an upload):
//! the check answers with the picture or the reason, never panics, and
//! never decodes past the size limits.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = world::objects::picture::check(data);
});
