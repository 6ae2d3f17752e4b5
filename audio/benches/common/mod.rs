//! What the audio benches share.

use glam::Vec3;
use world::AvatarState;

/// Member `id` of `n`, standing on a sunflower spiral 10 m across: every
/// member at its own distance and bearing from the others.
pub fn state_of(id: u64, n: u64) -> AvatarState {
    let a = id as f32 * 2.399; // golden angle
    let r = 10.0 * (id as f32 / n as f32).sqrt();
    AvatarState {
        pos_world: Vec3::new(r * a.cos(), 0.0, r * a.sin()),
        ..AvatarState::default()
    }
}
