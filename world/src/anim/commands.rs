//! What a [`Character`] can be asked to do with its arms and head — wave,
//! point, press, release, raise a hand, nod, look — and the refusals when the body lacks
//! the parts (the base layer's commands are in `character`).

use glam::Vec3;

use super::character::{Character, Gesture, GestureKind, Raised};
use super::pose::AnimError;
use crate::body::{Part, Side};

impl Character {
    /// The arm to use: `side` if given and whole, else the other one whole.
    fn arm(&self, motion: &'static str, prefer: Side) -> Result<Side, AnimError> {
        let other = match prefer {
            Side::Left => Side::Right,
            Side::Right => Side::Left,
        };
        for s in [prefer, other] {
            if self.rig.body.missing_for_arm(s).is_empty() {
                return Ok(s);
            }
        }
        Err(AnimError::MissingLimb {
            motion,
            missing: self.rig.body.missing_for_arm(prefer),
        })
    }

    fn start_gesture(&mut self, kind: GestureKind, side: Side) {
        // The new gesture fades in from what the arm was doing. (A gesture
        // on the other arm hands that arm back to the base at once.)
        self.arm_from = Some((side, self.last, 0.0));
        self.gesture = Some(Gesture {
            kind,
            side,
            t: 0.0,
            ending: None,
        });
        self.beam = None;
        self.palm_reached = None;
    }

    /// Raises a hand (the right one unless it lacks one) and keeps it up,
    /// over standing, sitting and walking, until `up` is false; a gesture
    /// of that arm plays over it meanwhile.
    ///
    /// # Errors
    ///
    /// When the body has no whole arm.
    pub fn raise_hand(&mut self, up: bool) -> Result<(), AnimError> {
        match (up, &mut self.raised) {
            (true, Some(r)) if r.lowering.is_some() => {
                // Coming down: back up from where it is.
                let w = 1.0 - (r.t - r.lowering.unwrap_or(r.t)) / super::character::FADE;
                r.t = w.clamp(0.0, 1.0) * super::character::FADE;
                r.lowering = None;
            }
            (true, Some(_)) => {}
            (true, None) => {
                let side = self.arm("raise a hand", Side::Right)?;
                self.raised = Some(Raised {
                    side,
                    t: 0.0,
                    lowering: None,
                });
            }
            (false, Some(r)) => {
                if r.lowering.is_none() {
                    r.lowering = Some(r.t.max(super::character::FADE));
                    r.t = r.t.max(super::character::FADE);
                }
            }
            (false, None) => {}
        }
        Ok(())
    }

    /// Whether a hand is up (or still on its way down).
    #[must_use]
    pub fn hand_raised(&self) -> bool {
        self.raised.is_some_and(|r| r.lowering.is_none())
    }

    /// Wave (the right hand unless it lacks one); it ends by itself.
    ///
    /// # Errors
    ///
    /// When the body has no whole arm.
    pub fn wave(&mut self) -> Result<(), AnimError> {
        let side = self.arm("wave", Side::Right)?;
        self.start_gesture(GestureKind::Wave, side);
        Ok(())
    }

    /// Point at `target` (world) with the arm on its side; held until
    /// [`Character::release`].
    ///
    /// # Errors
    ///
    /// When the body has no whole arm or the target is not finite.
    pub fn point(&mut self, target: Vec3) -> Result<(), AnimError> {
        let side = self.arm("point", self.side_toward(target, "point")?)?;
        self.start_gesture(GestureKind::Point { target }, side);
        Ok(())
    }

    /// Press `point` (world) on a surface with outward `normal`; held until
    /// [`Character::release`].
    ///
    /// # Errors
    ///
    /// When the body has no whole arm or the input is not finite.
    pub fn press(&mut self, point: Vec3, normal: Vec3) -> Result<(), AnimError> {
        if !normal.is_finite() || normal.length() < 1e-6 {
            return Err(AnimError::Refused {
                motion: "press",
                reason: "the surface normal is zero or not finite".into(),
            });
        }
        let side = self.arm("press", self.side_toward(point, "press")?)?;
        self.start_gesture(GestureKind::Press { point, normal }, side);
        Ok(())
    }

    fn side_toward(&self, target: Vec3, motion: &'static str) -> Result<Side, AnimError> {
        if !target.is_finite() {
            return Err(AnimError::Refused {
                motion,
                reason: "the target is not finite".into(),
            });
        }
        let w = self.rig.world(&self.last);
        let left = w.rot(Part::Pelvis) * Vec3::X;
        Ok(if (target - w.pos(Part::Pelvis)).dot(left) >= 0.0 {
            Side::Left
        } else {
            Side::Right
        })
    }

    /// Ends a held gesture (point, press) with a fade.
    pub fn release(&mut self) {
        if let Some(g) = &mut self.gesture
            && g.ending.is_none()
        {
            g.ending = Some(g.t);
        }
    }

    fn head(&self, motion: &'static str) -> Result<(), AnimError> {
        if self.rig.has(Part::Neck) || self.rig.has(Part::Head) {
            Ok(())
        } else {
            Err(AnimError::MissingLimb {
                motion,
                missing: vec![Part::Neck, Part::Head],
            })
        }
    }

    /// Nod twice.
    ///
    /// # Errors
    ///
    /// When the body has neither neck nor head.
    pub fn nod(&mut self) -> Result<(), AnimError> {
        self.head("nod")?;
        self.nod_t = Some(0.0);
        Ok(())
    }

    /// Look `yaw` to the left and `pitch` up (radians, each within ±80°);
    /// the body stays as it is. (0, 0) looks ahead again.
    ///
    /// # Errors
    ///
    /// When the body has neither neck nor head, or the angles are wild.
    pub fn look(&mut self, yaw: f32, pitch: f32) -> Result<(), AnimError> {
        self.head("look")?;
        let lim = 80f32.to_radians();
        if !(yaw.is_finite() && pitch.is_finite()) || yaw.abs() > lim || pitch.abs() > lim {
            return Err(AnimError::Refused {
                motion: "look",
                reason: format!("yaw and pitch must be within ±80°, not {yaw} and {pitch} rad"),
            });
        }
        self.look = (yaw, pitch);
        Ok(())
    }

    /// Look at a world point: yaw and pitch from the eyes, relative to the
    /// way the trunk faces, clamped to ±80°.
    ///
    /// # Errors
    ///
    /// As [`Character::look`], and for a non-finite point.
    pub fn look_at(&mut self, target: Vec3) -> Result<(), AnimError> {
        if !target.is_finite() {
            return Err(AnimError::Refused {
                motion: "look",
                reason: "the target is not finite".into(),
            });
        }
        let w = self.rig.world(&self.last);
        let eye_up = self.rig.measures.eye_height - self.rig.rest(Part::Head).y;
        let eye = w.pos(Part::Head) + Vec3::Y * eye_up.max(0.0);
        let trunk = w.rot(Part::UpperBack).inverse();
        let d = trunk * (target - eye);
        let lim = 80f32.to_radians();
        let yaw = d.x.atan2(d.z).clamp(-lim, lim);
        let pitch = d.y.atan2(d.x.hypot(d.z)).clamp(-lim, lim);
        self.look(yaw, pitch)
    }
}
