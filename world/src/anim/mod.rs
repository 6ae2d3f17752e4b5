//! Motion computed, not recorded: walk, turn, sit, stand, wave, nod, look,
//! point and press, fitted to each body, and their layering.
//!
//! A [`Character`] holds one body's motion state. Its base layer (stand,
//! walk, turn, sit) moves the root and the legs; over it an upper-body
//! gesture (wave, point, press) and the head (nod, look) are blended with
//! short cross-fades; a talker's head bobs with its loudness (`talk`). Each `advance(dt)` gives a [`Pose`]; `Rig::to_clip`
//! writes poses as BVH. Measurements of the result (foot slide, steps) are
//! in [`measure`]. Frames as in DESIGN.md: metres, Y up, the avatar facing
//! +Z at rest with +X to its left.

pub mod character;
mod commands;
pub mod gait;
pub mod gesture;
pub mod limb;
pub mod locomotion;
pub mod measure;
pub mod pose;
pub mod quant;
pub mod reference;
pub mod render;
pub mod sit;
pub mod talk;

pub use character::{Character, GestureKind};
pub use pose::{AnimError, Pose, Rig, World};
pub use reference::reference_body;

#[cfg(test)]
mod tests;
#[cfg(test)]
mod tests_gesture;
