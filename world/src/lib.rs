//! The pure domain of livingspace: the values every other crate shares.
//!
//! No I/O, no async: this crate is plain synchronous Rust with unit tests
//! beside the code (see ../shared/DESIGN.md, "Workspace").
//!
//! Axis convention, once for the whole project: metres, Y up. An avatar at
//! rest faces +Z with +X to its left (the H-Anim convention); its heading is
//! the yaw about +Y that turns +Z onto the direction it faces.
//!
//! # Layout
//!
//! One line a module: what it does; what it uses of the crate.
//!
//! - `angle` — heading differences the short way ([`angle::wrap_angle`]); uses nothing.
//! - `state` — the avatar state pilots send, the [`Viewpoint`]; uses nothing.
//! - `body` — a humanoid at rest reduced to the parts motion needs; uses nothing.
//! - `ik` — closed-form two-bone IK for legs and arms; uses nothing.
//! - `bvh` — BVH motion capture read and written, root trajectories; uses angle.
//! - `hanim` — H-Anim files (VRML97, X3D) and VRM / glTF humanoids
//!   (`hanim::gltf`) reduced to a body, their geometry kept, and the skinned
//!   glTF body (`hanim::glb`); uses body.
//! - `interest` — who hears of whom, and how often; uses state.
//! - `places` — acoustic places (booth, table, stage, quiet) on the floor; uses nothing.
//! - `objects` — shared objects (chairs, slideboards, sensors, the room; slide images
//!   checked, decks); uses places, state.
//! - `scene` — the TOML world file (its slide images read and checked) and the built-in
//!   room; uses interest, objects, places.
//! - `anim` — motion computed for a body, layered; uses angle, body, bvh, ik, objects, state.
//! - `reckon` — dead reckoning: estimator, predictors, pilot, drone; uses angle, anim, bvh, state.
//! - `drive` — scripted drivers (still, line, circle, a BVH clip); uses angle, bvh, reckon, state.
//! - `steer` — keys held turned into motion; uses objects, reckon, state.
//! - `testdata` — where tests find the third-party data (tests and feature
//!   `testdata` only: it reads the environment); uses nothing.

pub mod angle;
pub mod anim;
pub mod body;
pub mod bvh;
pub mod drive;
pub mod hanim;
pub mod ik;
pub mod interest;
pub mod objects;
pub mod places;
pub mod reckon;
pub mod scene;
pub mod state;
pub mod steer;
#[cfg(any(test, feature = "testdata"))]
pub mod testdata;

pub use drive::{Driver, DriverParseError};
pub use state::{
    AvatarId, AvatarState, GAIT_UNIT, Gait, MotionState, Viewpoint, heading_of, limits, yaw_quat,
};
