//! The avatar state that dead reckoning needs: what a pilot tells the drones.
//!
//! The wire carries exactly this value (crate `net`), so the fields are those
//! the predictors of `reckon` consume: position, orientation, their first
//! derivatives, the path curvature and a coarse motion state.

use glam::{Quat, Vec3};
use serde::{Deserialize, Serialize};

/// A member's avatar, unique within a host's store for its whole life.
pub type AvatarId = u64;

/// What the avatar is doing, at the level animation works from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum MotionState {
    /// Standing still (may still turn its head).
    #[default]
    Still,
    /// Moving over the floor.
    Walking,
    /// Turning on the spot.
    Turning,
}

/// A pilot's sample of its avatar, in the sender's time base.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AvatarState {
    /// Sender's monotonic clock, microseconds since its own start.
    pub time_us: u64,
    /// Root position on the floor, world frame, metres.
    pub pos_world: Vec3,
    /// Body orientation, world frame (identity faces +Z).
    pub orientation: Quat,
    /// Linear velocity, world frame, m/s.
    pub velocity_world: Vec3,
    /// Angular velocity, world frame, rad/s (axis × rate).
    pub angular_velocity_world: Vec3,
    /// Signed path curvature in the floor plane, 1/m (positive turns left).
    pub curvature: f32,
    pub motion: MotionState,
}

impl Default for AvatarState {
    fn default() -> Self {
        Self {
            time_us: 0,
            pos_world: Vec3::ZERO,
            orientation: Quat::IDENTITY,
            velocity_world: Vec3::ZERO,
            angular_velocity_world: Vec3::ZERO,
            curvature: 0.0,
            motion: MotionState::Still,
        }
    }
}

impl AvatarState {
    /// Every float this state holds, named, for validation of hostile input.
    pub fn floats(&self) -> impl Iterator<Item = (&'static str, f32)> {
        let p = self.pos_world;
        let q = self.orientation;
        let v = self.velocity_world;
        let w = self.angular_velocity_world;
        [
            ("pos_world", [p.x, p.y, p.z, 0.0]),
            ("orientation", [q.x, q.y, q.z, q.w]),
            ("velocity_world", [v.x, v.y, v.z, 0.0]),
            ("angular_velocity_world", [w.x, w.y, w.z, 0.0]),
            ("curvature", [self.curvature, 0.0, 0.0, 0.0]),
        ]
        .into_iter()
        .flat_map(|(name, xs)| xs.into_iter().map(move |x| (name, x)))
    }

    /// The avatar's heading (yaw about +Y, radians, 0 faces +Z).
    #[must_use]
    pub fn heading(&self) -> f32 {
        heading_of(self.orientation)
    }
}

/// The rotation about +Y by `yaw` radians.
#[must_use]
pub fn yaw_quat(yaw: f32) -> Quat {
    Quat::from_rotation_y(yaw)
}

/// The yaw about +Y of the direction `q` turns +Z onto.
#[must_use]
pub fn heading_of(q: Quat) -> f32 {
    let fwd = q * Vec3::Z;
    fwd.x.atan2(fwd.z)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn heading_round_trips_through_yaw_quat() {
        for deg in [-170.0f32, -90.0, 0.0, 45.0, 90.0, 179.0] {
            let yaw = deg.to_radians();
            assert!((heading_of(yaw_quat(yaw)) - yaw).abs() < 1e-5, "{deg}");
        }
    }

    #[test]
    fn floats_cover_every_component() {
        let mut s = AvatarState::default();
        s.velocity_world.z = f32::NAN;
        let bad: Vec<_> = s.floats().filter(|(_, x)| !x.is_finite()).collect();
        assert_eq!(bad.len(), 1);
        assert_eq!(bad[0].0, "velocity_world");
        assert_eq!(AvatarState::default().floats().count(), 20);
    }
}
