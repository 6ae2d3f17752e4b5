//! Every text as a world file (`host --world FILE`): the reader answers with
//! a room or an error naming the problem, never panics.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        let _ = world::scene::parse(text, "fuzz.toml");
    }
});
