//! Every byte string and every text, as a participant's frame: the host's
//! decoder must answer with a message or an error, never panic.
#![no_main]

use libfuzzer_sys::fuzz_target;
use net::codec::hello_version;
use net::{ClientMsg, Encoding, Frame, Limits, decode};

fuzz_target!(|data: &[u8]| {
    let limits = Limits::default();
    for expected in [None, Some(Encoding::Binary), Some(Encoding::Json)] {
        let _ = decode::<ClientMsg>(Frame::Binary(data), expected, &limits);
        if let Ok(text) = std::str::from_utf8(data) {
            let _ = decode::<ClientMsg>(Frame::Text(text), expected, &limits);
        }
    }
    let _ = hello_version(Frame::Binary(data));
});
