//! Every byte string as a BVH motion file (`reckon --trajectory`,
//! `join --drive bvh:FILE`): the reader answers or refuses, never panics, and
//! an accepted clip gives a trajectory.
#![no_main]

use libfuzzer_sys::fuzz_target;
use world::bvh::{Clip, Units};
use world::reckon::trajectory::Trajectory;

fuzz_target!(|data: &[u8]| {
    for units in [Units::Auto, Units::Centimetres] {
        if let Ok(clip) = Clip::parse(data, units) {
            // Bounded: a fuzzed frame time may ask for millions of samples.
            if clip.frame_count() <= 2_000 && clip.frame_time() >= 1.0 / 1_000.0 {
                let _ = Trajectory::from_clip(&clip, 60.0);
            }
        }
    }
});
