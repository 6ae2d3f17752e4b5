//! Predictors: where an avatar is at a given sender time, from the last
//! update. The pilot runs the very same function as the drones, so both
//! agree on what the others see.
//!
//! - `hold`: stays put.
//! - `fpw`: DIS "FPW", constant velocity, fixed orientation.
//! - `rpw`: DIS "RPW", constant velocity, constant turn rate.
//! - `rvw`: DIS "RVW", constant acceleration, constant turn rate.
//! - `circle`: the paper's osculating circle (§3.2): the velocity turns at
//!   ω₁ = f′×f″/|f′|² (sent as the path curvature), the position runs round
//!   the circle of radius |f′|/|ω₁| about c = f − r·n; orientation goes its
//!   own way at ω₂ (the body's angular velocity), as §3.2 warns it must.
//! - `ours`: the circle for the locomotion, plus the stride's sway forecast
//!   from the gait the pilot measured, turning with the walker.

use std::fmt;
use std::str::FromStr;

use glam::Vec3;

use crate::state::{AvatarState, Gait, heading_of};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Model {
    Hold,
    Fpw,
    Rpw,
    Rvw,
    Circle,
    Ours,
}

impl Model {
    pub const ALL: [Model; 6] = [
        Model::Hold,
        Model::Fpw,
        Model::Rpw,
        Model::Rvw,
        Model::Circle,
        Model::Ours,
    ];

    /// The DIS models, against which `ours` is measured.
    pub const DIS: [Model; 3] = [Model::Fpw, Model::Rpw, Model::Rvw];

    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Model::Hold => "hold",
            Model::Fpw => "fpw",
            Model::Rpw => "rpw",
            Model::Rvw => "rvw",
            Model::Circle => "circle",
            Model::Ours => "ours",
        }
    }
}

impl fmt::Display for Model {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Model {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Model::ALL
            .into_iter()
            .find(|m| m.name().eq_ignore_ascii_case(s.trim()))
            .ok_or_else(|| format!("unknown model '{s}': use hold, fpw, rpw, rvw, circle or ours"))
    }
}

/// The walker's left and front for a heading, in the floor plane.
#[must_use]
pub fn frame(heading: f32) -> (Vec3, Vec3) {
    let (s, c) = heading.sin_cos();
    (Vec3::new(c, 0.0, -s), Vec3::new(s, 0.0, c))
}

/// Position `dt` seconds along the osculating circle of turn rate `omega`
/// (rad/s about +Y), starting at `p0` with velocity `v0`.
#[must_use]
pub fn along_circle(p0: Vec3, v0: Vec3, omega: f32, dt: f32) -> Vec3 {
    let flat = Vec3::new(v0.x, 0.0, v0.z);
    let vertical = Vec3::Y * v0.y * dt;
    let theta = omega * dt;
    if theta.abs() < 1e-6 {
        return p0 + flat * dt + vertical;
    }
    let side = Vec3::Y.cross(flat);
    p0 + flat * (theta.sin() / omega) + side * ((1.0 - theta.cos()) / omega) + vertical
}

/// Root position and heading (radians, unwrapped about the state's) at
/// sender time `t_us`. `gait` is the drone's current gait (used by `ours`).
#[must_use]
pub fn predict(model: Model, s: &AvatarState, gait: Option<&Gait>, t_us: u64) -> (Vec3, f32) {
    let dt = ((t_us as f64 - s.time_us as f64) * 1e-6) as f32;
    let h0 = heading_of(s.orientation);
    let yaw_rate = s.angular_velocity_world.y;
    let v = s.velocity_world;
    match model {
        Model::Hold => (s.pos_world, h0),
        Model::Fpw => (s.pos_world + v * dt, h0),
        Model::Rpw => (s.pos_world + v * dt, h0 + yaw_rate * dt),
        Model::Rvw => (
            s.pos_world + v * dt + 0.5 * s.acceleration_world * dt * dt,
            h0 + yaw_rate * dt,
        ),
        Model::Circle | Model::Ours => {
            let speed = Vec3::new(v.x, 0.0, v.z).length();
            let p = along_circle(s.pos_world, v, s.curvature * speed, dt);
            let h = h0 + yaw_rate * dt;
            match (model, gait) {
                (Model::Ours, Some(g)) => {
                    let (yaw, off) = g.at(t_us);
                    let (left, fwd) = frame(h);
                    (p + left * off.x + Vec3::Y * off.y + fwd * off.z, h + yaw)
                }
                _ => (p, h),
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::state::yaw_quat;

    fn state(v: Vec3, curvature: f32, yaw_rate: f32) -> AvatarState {
        AvatarState {
            time_us: 1_000_000,
            velocity_world: v,
            curvature,
            angular_velocity_world: Vec3::Y * yaw_rate,
            ..AvatarState::default()
        }
    }

    #[test]
    fn the_circle_stays_on_its_circle() {
        // Walking +Z at 1 m/s, turning left on a 2 m radius: the centre is
        // 2 m to the left (+X).
        let s = state(Vec3::Z, 0.5, 0.5);
        let centre = Vec3::new(2.0, 0.0, 0.0);
        for k in 0..50 {
            let t = 1_000_000 + k * 200_000;
            let (p, h) = predict(Model::Circle, &s, None, t);
            assert!(((p - centre).length() - 2.0).abs() < 1e-4, "{p}");
            let dt = k as f32 * 0.2;
            assert!((h - 0.5 * dt).abs() < 1e-5);
        }
        // A quarter turn later it is at the centre's far side, beside it.
        let quarter = (std::f32::consts::PI * 1e6) as u64;
        let (p, _) = predict(Model::Circle, &s, None, 1_000_000 + quarter);
        assert!((p - Vec3::new(2.0, 0.0, 2.0)).length() < 1e-3, "{p}");
    }

    #[test]
    fn dis_models_extrapolate_as_defined() {
        let mut s = state(Vec3::new(1.0, 0.0, 0.0), 0.0, 0.2);
        s.acceleration_world = Vec3::new(0.0, 0.0, 2.0);
        s.orientation = yaw_quat(0.1);
        let t = 3_000_000; // 2 s later
        assert_eq!(
            predict(Model::Hold, &s, None, t),
            (Vec3::ZERO, heading_of(s.orientation))
        );
        let (p, h) = predict(Model::Fpw, &s, None, t);
        assert!((p - Vec3::new(2.0, 0.0, 0.0)).length() < 1e-5 && (h - 0.1).abs() < 1e-6);
        let (_, h) = predict(Model::Rpw, &s, None, t);
        assert!((h - 0.5).abs() < 1e-5);
        let (p, _) = predict(Model::Rvw, &s, None, t);
        assert!((p - Vec3::new(2.0, 0.0, 4.0)).length() < 1e-5);
    }

    #[test]
    fn ours_adds_the_sway_in_the_walking_frame() {
        let mut s = state(Vec3::ZERO, 0.0, 0.0);
        s.orientation = yaw_quat(std::f32::consts::FRAC_PI_2); // facing +X, left is -Z
        let g = Gait::new(
            1_000_000,
            1.0,
            [0.1, 0.0, 0.0, 0.0],
            [[0.03, 0.0, 0.0, 0.0], [0.0; 4], [0.0; 4]],
        );
        let (p, h) = predict(Model::Ours, &s, Some(&g), 1_000_000);
        assert!((p - Vec3::new(0.0, 0.0, -0.03)).length() < 1e-5, "{p}");
        assert!((h - std::f32::consts::FRAC_PI_2 - 0.1).abs() < 1e-5);
        // Half a stride later the sway has swung to the other side.
        let (p, _) = predict(Model::Ours, &s, Some(&g), 1_500_000);
        assert!((p - Vec3::new(0.0, 0.0, 0.03)).length() < 1e-5, "{p}");
        assert_eq!("RPW".parse::<Model>(), Ok(Model::Rpw));
        assert!("dis".parse::<Model>().is_err());
    }
}
