//! The pure domain of livingspace: the values every other crate shares.
//!
//! No I/O, no async: this crate is plain synchronous Rust with unit tests
//! beside the code (see ../shared/DESIGN.md, "Workspace").
//!
//! Axis convention, once for the whole project: metres, Y up. An avatar at
//! rest faces +Z with +X to its left (the H-Anim convention); its heading is
//! the yaw about +Y that turns +Z onto the direction it faces.

pub mod angle;
pub mod anim;
pub mod body;
pub mod bvh;
pub mod drive;
pub mod hanim;
pub mod ik;
pub mod interest;
pub mod objects;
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
