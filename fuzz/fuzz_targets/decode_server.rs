//! Every byte string as a host's frame: the client's decoder must not panic.
#![no_main]

use libfuzzer_sys::fuzz_target;
use net::{Encoding, Frame, Limits, ServerMsg, decode};

fuzz_target!(|data: &[u8]| {
    let limits = Limits::default();
    let _ = decode::<ServerMsg>(Frame::Binary(data), Some(Encoding::Binary), &limits);
    if let Ok(text) = std::str::from_utf8(data) {
        let _ = decode::<ServerMsg>(Frame::Text(text), Some(Encoding::Json), &limits);
    }
});
