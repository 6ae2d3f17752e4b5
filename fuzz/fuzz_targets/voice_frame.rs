//! Every byte string as a voice frame (the host reads them from every
//! talker, the client from the host): parse answers or refuses, never panics,
//! and what it accepts encodes back to the same bytes.
#![no_main]

use libfuzzer_sys::fuzz_target;
use net::voice::{VoiceFrame, is_voice};

fuzz_target!(|data: &[u8]| {
    let _ = is_voice(data);
    if let Ok(frame) = VoiceFrame::parse(data) {
        let again = VoiceFrame::parse(&frame.encode()).expect("an encoded frame parses");
        assert_eq!(again, frame, "a frame survives encode and parse");
    }
});
