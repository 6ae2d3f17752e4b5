//! Dead reckoning (the paper's §3): the pilot predicts exactly as the drones
//! do and sends only when the prediction drifts, when motion starts or
//! stops, or on a heartbeat; drones predict every frame and glide onto new
//! updates.
//!
//! - [`estimate`]: robust derivatives and the stride from samples.
//! - [`predict`]: the models (hold, DIS FPW/RPW/RVW, the paper's circle, ours).
//! - [`pilot`]: the update policy.
//! - [`drone`]: clock estimation and convergence.
//! - [`sim`]: a pilot, a link and a drone run over a trajectory, measured.
//! - [`trajectory`]: motion capture and generated paths to run it on.
//! - `lsq`: the small least-squares solver the fits share (hidden; public
//!   for the studies in world/examples).

pub mod drone;
pub mod estimate;
#[doc(hidden)]
pub mod lsq;
pub mod pilot;
pub mod predict;
pub mod sim;
pub mod trajectory;

pub use drone::Drone;
pub use pilot::{Budget, PilotReckoner, Policy, Reason, Update};
pub use predict::{Model, predict};
