//! The paper's Chair affordance: where a sitter's pelvis, back and hands go.
//!
//! As in "Avatars in LivingSpace", a chair tells the avatar what it needs to
//! sit: the centres and boxes of its seat, its back and its arms, and the
//! chair's position, orientation and scale in the world. Boxes are in the
//! chair's own frame: Y up, the sitter facing +Z (so the back is at −Z and
//! the sitter's left arm at +X, as for an avatar), origin on the floor under
//! the seat's centre. The shared-objects issue extends this with the zone's
//! state (who sits where).

use glam::{Quat, Vec3};
use serde::{Deserialize, Serialize};

/// An axis-aligned box in the chair's frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Box3 {
    pub centre: Vec3,
    /// Half the box's size along each axis, ≥ 0.
    pub half_size: Vec3,
}

impl Box3 {
    /// The centre of the box's top face.
    #[must_use]
    pub fn top(&self) -> Vec3 {
        self.centre + Vec3::Y * self.half_size.y
    }

    /// The centre of the face toward +Z (the seat's front edge).
    #[must_use]
    pub fn front(&self) -> Vec3 {
        self.centre + Vec3::Z * self.half_size.z
    }
}

/// A chair: seat, optional back and arms, placed in the world.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Chair {
    /// The chair's origin in the world (on the floor under the seat).
    pub position: Vec3,
    /// Chair frame to world; identity: a sitter faces +Z.
    pub orientation: Quat,
    /// Uniform scale of the chair's boxes, > 0.
    pub scale: f32,
    pub seat: Box3,
    pub back: Option<Box3>,
    /// The sitter's left (+X) and right arm rests.
    pub arms: [Option<Box3>; 2],
}

/// Why a chair description cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ChairError {
    #[error("the chair's {what} is not finite")]
    NotFinite { what: &'static str },
    #[error("the chair's scale must be positive, is {0}")]
    Scale(f32),
    #[error("the chair's {what} has a negative size")]
    NegativeSize { what: &'static str },
}

impl Chair {
    /// An office chair with its seat top `seat_height` m above the floor, a
    /// back, and arms if `arms`; at the origin, facing +Z, scale 1.
    #[must_use]
    pub fn office(seat_height: f32, arms: bool) -> Chair {
        let t = 0.04;
        let seat = Box3 {
            centre: Vec3::new(0.0, seat_height - t / 2.0, 0.0),
            half_size: Vec3::new(0.23, t / 2.0, 0.22),
        };
        let back = Box3 {
            centre: Vec3::new(0.0, seat_height + 0.3, -0.24),
            half_size: Vec3::new(0.22, 0.25, 0.02),
        };
        let arm = |x: f32| Box3 {
            centre: Vec3::new(x, seat_height + 0.2, -0.02),
            half_size: Vec3::new(0.03, 0.02, 0.2),
        };
        Chair {
            position: Vec3::ZERO,
            orientation: Quat::IDENTITY,
            scale: 1.0,
            seat,
            back: Some(back),
            arms: if arms {
                [Some(arm(0.27)), Some(arm(-0.27))]
            } else {
                [None, None]
            },
        }
    }

    /// # Errors
    ///
    /// [`ChairError`] for non-finite values, a non-positive scale or a box
    /// of negative size.
    pub fn validate(&self) -> Result<(), ChairError> {
        if !self.position.is_finite() {
            return Err(ChairError::NotFinite { what: "position" });
        }
        if !self.orientation.is_finite() || self.orientation.length() < 1e-6 {
            return Err(ChairError::NotFinite {
                what: "orientation",
            });
        }
        if !self.scale.is_finite() || self.scale <= 0.0 {
            return Err(ChairError::Scale(self.scale));
        }
        let boxes = [
            ("seat", Some(self.seat)),
            ("back", self.back),
            ("left arm", self.arms[0]),
            ("right arm", self.arms[1]),
        ];
        for (what, b) in boxes {
            if let Some(b) = b {
                if !b.centre.is_finite() || !b.half_size.is_finite() {
                    return Err(ChairError::NotFinite { what });
                }
                if b.half_size.min_element() < 0.0 {
                    return Err(ChairError::NegativeSize { what });
                }
            }
        }
        Ok(())
    }

    /// A point in the chair's frame, in the world.
    #[must_use]
    pub fn to_world(&self, p_chair: Vec3) -> Vec3 {
        self.position + self.orientation.normalize() * (p_chair * self.scale)
    }

    /// The centre of the seat's top, in the world: where the sitter's weight
    /// goes.
    #[must_use]
    pub fn seat_top_world(&self) -> Vec3 {
        self.to_world(self.seat.top())
    }

    /// The direction a sitter faces, horizontal, in the world.
    #[must_use]
    pub fn facing_world(&self) -> Vec3 {
        let f = self.orientation.normalize() * Vec3::Z;
        Vec3::new(f.x, 0.0, f.z).try_normalize().unwrap_or(Vec3::Z)
    }

    /// The yaw of [`Chair::facing_world`] (the project's heading convention).
    #[must_use]
    pub fn heading(&self) -> f32 {
        let f = self.facing_world();
        f.x.atan2(f.z)
    }

    /// The seat's depth (front to back), metres in the world.
    #[must_use]
    pub fn seat_depth(&self) -> f32 {
        2.0 * self.seat.half_size.z * self.scale
    }

    /// The centre of the front face of the backrest, in the world.
    #[must_use]
    pub fn back_world(&self) -> Option<Vec3> {
        self.back.map(|b| self.to_world(b.front()))
    }

    /// The top of the arm rest on the sitter's left (0) or right (1).
    #[must_use]
    pub fn arm_top_world(&self, side: usize) -> Option<Vec3> {
        self.arms
            .get(side)
            .copied()
            .flatten()
            .map(|b| self.to_world(b.top()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn placed_chairs_put_their_parts_in_the_world() {
        let mut c = Chair::office(0.45, true);
        c.position = Vec3::new(2.0, 0.0, 1.0);
        c.orientation = Quat::from_rotation_y(std::f32::consts::FRAC_PI_2);
        assert!(c.validate().is_ok());
        assert!((c.seat_top_world() - Vec3::new(2.0, 0.45, 1.0)).length() < 1e-5);
        assert!((c.facing_world() - Vec3::X).length() < 1e-5);
        assert!((c.heading() - std::f32::consts::FRAC_PI_2).abs() < 1e-5);
        // The back is behind the seat (−facing); the left arm on the left.
        let back = c.back_world().expect("back");
        assert!((back - c.seat_top_world()).dot(c.facing_world()) < -0.1);
        let left = c.arm_top_world(0).expect("arm");
        // Facing +X, the sitter's left is −Z.
        assert!(left.z < 1.0 - 0.2);
        c.scale = 0.0;
        assert_eq!(c.validate(), Err(ChairError::Scale(0.0)));
        c.scale = 1.0;
        c.seat.half_size.x = -1.0;
        assert!(matches!(c.validate(), Err(ChairError::NegativeSize { .. })));
        c.position.x = f32::NAN;
        assert!(matches!(c.validate(), Err(ChairError::NotFinite { .. })));
    }
}
