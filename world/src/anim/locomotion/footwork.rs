//! The feet's own motion: heel strike and toe-off while planted, the
//! swing's path from toe-off to the next heel strike.

use glam::{Quat, Vec3};

use super::{Foot, Locomotion, SIDES, Swing};
use crate::angle::wrap_angle;
use crate::anim::pose::Rig;
use crate::body::{Part, Side};
use crate::state::yaw_quat;

impl Locomotion {
    /// Heel rise of a planted foot at stance phase `psi`: over the last 30%
    /// of the stance the heel lifts and the foot turns about its ball, up
    /// to about 0.3 rad per m/s (toe-off), so the trailing leg reaches
    /// further and the pelvis need not dip as far.
    ///
    /// Before that, the foot lands on its heel with the toes up (heel
    /// strike, about 0.2 rad per m/s) and comes down flat about the heel
    /// over the first 12% of the stance. Negative pitch is toes up.
    pub(super) fn roll(&self, psi: f32, duty: f32) -> f32 {
        let smooth = |x: f32| {
            let x = x.clamp(0.0, 1.0);
            x * x * (3.0 - 2.0 * x)
        };
        let strike = 0.12 * duty;
        if psi < strike {
            return -self.heel_strike() * (1.0 - smooth(psi / strike));
        }
        let start = 0.7 * duty;
        (0.3 * self.velocity.length()).min(0.6) * smooth((psi - start) / (duty - start))
    }

    /// How far the toes point up when a walking foot lands, rad.
    pub(super) fn heel_strike(&self) -> f32 {
        (0.2 * self.velocity.length()).min(0.35)
    }

    /// The ankle of a planted foot turned by `pitch` about the part of its
    /// sole still on the floor: the ball when the heel has risen (pitch >
    /// 0), the heel when the toes are up (pitch < 0).
    pub(super) fn planted_ankle(rig: &Rig, side: Side, f: &Foot, pitch: f32) -> (Vec3, Quat) {
        let ankle_h = rig.rest(Part::leg(side)[2]).y;
        let sole = rig.sole(side);
        let pivot = if pitch < 0.0 { sole[0] } else { sole[1] };
        let flat = yaw_quat(f.yaw);
        let rot = flat * Quat::from_rotation_x(pitch);
        let pivot_world = f.print + Vec3::Y * ankle_h + flat * pivot;
        (pivot_world - rot * pivot, rot)
    }

    /// Where a swinging foot lands: its ankle and rotation at heel strike.
    pub(super) fn landing(&self, rig: &Rig, side: Side, s: &Swing) -> (Vec3, Quat) {
        let f = Foot {
            print: s.to,
            yaw: s.to_yaw,
            pitch: -self.heel_strike(),
            swing: None,
        };
        Self::planted_ankle(rig, side, &f, f.pitch)
    }

    /// Where each ankle goes now, and the foot's world rotation.
    pub(super) fn ankle_targets(&self, rig: &Rig) -> [(Vec3, Quat); 2] {
        let leg = rig.measures.leg_length;
        let mut out = [(Vec3::ZERO, Quat::IDENTITY); 2];
        for (i, side) in SIDES.into_iter().enumerate() {
            let f = &self.feet[i];
            out[i] = match f.swing {
                None => Self::planted_ankle(rig, side, f, f.pitch),
                Some(s) => {
                    // Lift first, travel, then set down: the horizontal move
                    // runs over the middle 80% of the swing, from where the
                    // ankle was at toe-off to where it lands on the heel;
                    // the foot levels out, then lifts its toes to land.
                    let smooth = |x: f32| {
                        let x = x.clamp(0.0, 1.0);
                        x * x * (3.0 - 2.0 * x)
                    };
                    let (land, _) = self.landing(rig, side, &s);
                    let h = smooth((s.u - 0.1) / 0.8);
                    let lift = 0.06 * leg * (std::f32::consts::PI * s.u).sin();
                    let start = Vec3::new(s.from_ankle.x, 0.0, s.from_ankle.z);
                    let end = Vec3::new(land.x, 0.0, land.z);
                    let base_y = s.from_ankle.y + (land.y - s.from_ankle.y) * smooth(s.u / 0.6);
                    let p = start.lerp(end, h) + Vec3::Y * (base_y + lift);
                    let yaw = s.from_yaw + wrap_angle(s.to_yaw - s.from_yaw) * h;
                    let pitch = s.from_pitch * (1.0 - smooth(s.u / 0.5))
                        - self.heel_strike() * smooth((s.u - 0.5) / 0.5);
                    (p, yaw_quat(yaw) * Quat::from_rotation_x(pitch))
                }
            };
        }
        out
    }
}
