//! The pilot's first estimator: avatar state from consecutive viewpoint samples.
//!
//! This is the simple backward difference the foundation needs; the
//! dead-reckoning work (`reckon`) replaces it with a windowed least-squares
//! fit. Samples may come at any rate; a repeated or backwards time stamp is
//! ignored rather than dividing by zero.

use glam::Vec3;

use crate::drive::Viewpoint;
use crate::state::{AvatarState, MotionState, yaw_quat};

/// Speed below which the avatar counts as standing, m/s.
pub const STILL_SPEED: f32 = 0.05;
/// Turn rate below which a standing avatar counts as not turning, rad/s.
pub const STILL_TURN_RATE: f32 = 0.1;

/// Turns a stream of (time, viewpoint) samples into avatar states.
#[derive(Debug, Clone, Default)]
pub struct Sampler {
    last: Option<(u64, Viewpoint)>,
    state: AvatarState,
}

/// Wraps an angle difference into (-π, π].
#[must_use]
pub fn wrap_angle(a: f32) -> f32 {
    let tau = std::f32::consts::TAU;
    let r = a.rem_euclid(tau);
    if r > std::f32::consts::PI { r - tau } else { r }
}

impl Sampler {
    #[must_use]
    pub fn new() -> Self {
        Self::default()
    }

    /// Takes a sample at `time_us` (sender clock) and returns the estimate.
    pub fn sample(&mut self, time_us: u64, vp: Viewpoint) -> AvatarState {
        let (velocity_world, yaw_rate) = match self.last {
            Some((t0, vp0)) if time_us > t0 => {
                let dt = (time_us - t0) as f32 * 1e-6;
                (
                    (vp.pos_world - vp0.pos_world) / dt,
                    wrap_angle(vp.heading - vp0.heading) / dt,
                )
            }
            Some(_) => (
                self.state.velocity_world,
                self.state.angular_velocity_world.y,
            ),
            None => (Vec3::ZERO, 0.0),
        };
        if self.last.is_none_or(|(t0, _)| time_us > t0) {
            self.last = Some((time_us, vp));
        }
        let speed = velocity_world.length();
        let motion = if speed >= STILL_SPEED {
            MotionState::Walking
        } else if yaw_rate.abs() >= STILL_TURN_RATE {
            MotionState::Turning
        } else {
            MotionState::Still
        };
        let curvature = if speed >= STILL_SPEED {
            yaw_rate / speed
        } else {
            0.0
        };
        self.state = AvatarState {
            time_us,
            pos_world: vp.pos_world,
            orientation: yaw_quat(vp.heading),
            velocity_world,
            acceleration_world: Vec3::ZERO,
            angular_velocity_world: Vec3::Y * yaw_rate,
            curvature,
            motion,
            gait: None,
            gait_cleared: false,
        };
        self.state
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::drive::Driver;

    #[test]
    fn circle_gives_speed_turn_rate_and_curvature() {
        let start = Viewpoint::new(Vec3::ZERO, 0.0);
        let d = Driver::Circle {
            radius: 2.0,
            speed: 1.0,
        };
        let mut s = Sampler::new();
        let mut st = AvatarState::default();
        for i in 0..120u64 {
            let t = i * 16_667;
            st = s.sample(t, d.viewpoint_at(start, t as f32 * 1e-6));
        }
        assert_eq!(st.motion, MotionState::Walking);
        assert!((st.velocity_world.length() - 1.0).abs() < 1e-2);
        assert!((st.angular_velocity_world.y - 0.5).abs() < 1e-2);
        assert!((st.curvature - 0.5).abs() < 1e-2);
    }

    #[test]
    fn still_and_repeated_stamps_are_still() {
        let mut s = Sampler::new();
        let vp = Viewpoint::new(Vec3::new(1.0, 0.0, 1.0), 1.0);
        for t in [0, 1000, 1000, 500, 2000] {
            let st = s.sample(t, vp);
            assert_eq!(st.motion, MotionState::Still);
            assert!(st.velocity_world.is_finite());
        }
    }

    #[test]
    fn wrap_angle_takes_the_short_way() {
        assert!(
            (wrap_angle(3.0 * std::f32::consts::PI / 2.0) + std::f32::consts::FRAC_PI_2).abs()
                < 1e-5
        );
        assert!((wrap_angle(-0.1) + 0.1).abs() < 1e-6);
    }
}
