//! Sitting on a chair by its affordance, and standing up again.
//!
//! The body stands at the chair's front, facing away from the backrest, its
//! feet where they will stay; sitting moves the pelvis back and down onto
//! the seat along an eased path while the trunk hinges forward at the hips
//! (keeping the weight over the feet) and comes upright again, leaning back
//! a little toward the backrest if there is one; the hands go to the arm
//! rests if the chair has them, else onto the thighs. The feet stay planted throughout, the legs
//! reaching them by IK. Standing up runs the same path backwards.

use glam::{Quat, Vec3};

use super::gesture;
use super::limb;
use super::pose::{Pose, Rig};
use crate::body::{Part, Side};
use crate::objects::Chair;
use crate::state::yaw_quat;

/// Seconds to sit down or stand up.
pub const SIT_SECONDS: f32 = 1.4;

/// Where a body goes for a chair: its standing spot and its seated pelvis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SitPlan {
    /// The floor point the body stands on before sitting (and after).
    pub stand_root: Vec3,
    pub heading: f32,
    /// The pelvis joint's seated position, world.
    pub pelvis_seated: Vec3,
}

/// How far a seated body leans back against a backrest, rad.
fn recline(chair: &Chair) -> f32 {
    if chair.back.is_some() { 0.1 } else { 0.0 }
}

/// The seat bones (ischial tuberosities) relative to the pelvis joint at
/// rest: a tenth of a leg below the midpoint of the hip joints.
#[must_use]
pub fn seat_bones(rig: &Rig) -> Vec3 {
    let hips = (rig.rest(Part::LHip) + rig.rest(Part::RHip)) * 0.5;
    hips - rig.rest(Part::Pelvis) - Vec3::Y * (0.1 * rig.measures.leg_length)
}

/// Where `rig` stands and sits for `chair`: seated, the seat bones rest on
/// the centre of the seat's top with the pelvis leaning back against the
/// backrest, if any.
#[must_use]
pub fn plan(rig: &Rig, chair: &Chair) -> SitPlan {
    let heading = chair.heading();
    let fwd = chair.facing_world();
    let seated_rot = yaw_quat(heading) * Quat::from_rotation_x(-recline(chair));
    let pelvis_seated = chair.seat_top_world() - seated_rot * seat_bones(rig);
    // The feet a thigh's length in front of the seated hips: shins about
    // upright when seated.
    let stand = pelvis_seated + fwd * (0.95 * rig.measures.thigh);
    SitPlan {
        stand_root: Vec3::new(stand.x, 0.0, stand.z),
        heading,
        pelvis_seated,
    }
}

/// A sitting body's state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sitting {
    pub chair: Chair,
    pub plan: SitPlan,
    /// 0 standing … 1 seated.
    pub progress: f32,
    /// Whether it is going down (true) or up.
    pub down: bool,
    /// Feet prints (floor, under the ankles) and yaw.
    pub prints: [Vec3; 2],
}

impl Sitting {
    #[must_use]
    pub fn new(rig: &Rig, chair: Chair) -> Sitting {
        let plan = plan(rig, &chair);
        let rot = yaw_quat(plan.heading);
        let prints = [Side::Left, Side::Right].map(|s| {
            let a = rig.rest(Part::leg(s)[2]);
            plan.stand_root + rot * Vec3::new(a.x, 0.0, a.z)
        });
        Sitting {
            chair,
            plan,
            progress: 0.0,
            down: true,
            prints,
        }
    }

    /// Fully up again (the caller hands the body back to its feet).
    #[must_use]
    pub fn stood_up(&self) -> bool {
        !self.down && self.progress <= 0.0
    }

    #[must_use]
    pub fn seated(&self) -> bool {
        self.down && self.progress >= 1.0
    }

    pub fn advance(&mut self, dt: f32) {
        let step = dt / SIT_SECONDS;
        self.progress = if self.down {
            (self.progress + step).min(1.0)
        } else {
            (self.progress - step).max(0.0)
        };
    }

    /// Poses pelvis, trunk, legs and (if the chair has arms) hands.
    pub fn pose(&self, rig: &Rig, pose: &mut Pose) {
        let u = self.progress.clamp(0.0, 1.0);
        let e = u * u * (3.0 - 2.0 * u);
        let rot = yaw_quat(self.plan.heading);
        let rest_pelvis = rig.rest(Part::Pelvis);
        let standing = self.plan.stand_root + rot * rest_pelvis;
        // Back first, then down: the seat is behind the feet.
        let back = (e * 1.3).min(1.0);
        let down = e * e * (3.0 - 2.0 * e);
        let mut p = standing.lerp(self.plan.pelvis_seated, back);
        p.y = standing.y + (self.plan.pelvis_seated.y - standing.y) * down;
        // The trunk hinges forward mid-way (up to about 35°), and leans back
        // 6° against a backrest once seated.
        let hinge = 0.6 * (std::f32::consts::PI * e).sin();
        let recline = -recline(&self.chair) * e;
        pose.root_pos = p;
        pose.root_rot = rot * Quat::from_rotation_x(0.5 * hinge + recline);
        pose.set(Part::LowerBack, Quat::from_rotation_x(0.25 * hinge));
        pose.set(Part::UpperBack, Quat::from_rotation_x(0.25 * hinge));
        for (i, side) in [Side::Left, Side::Right].into_iter().enumerate() {
            let a = rig.rest(Part::leg(side)[2]);
            limb::leg_to(rig, pose, side, self.prints[i] + Vec3::Y * a.y, rot);
        }
        let fwd = self.chair.facing_world();
        for (i, side) in [Side::Left, Side::Right].into_iter().enumerate() {
            if !rig.body.missing_for_arm(side).is_empty() {
                continue;
            }
            // On the arm rest if there is one, else on the thigh (60% of
            // the way to the knee, on top of it).
            let rest = self.chair.arm_top_world(i).or_else(|| {
                let w = rig.world(pose);
                let [hip, knee, _, _] = Part::leg(side);
                let on = w.pos(hip).lerp(w.pos(knee), 0.6);
                Some(on + Vec3::Y * (0.08 * rig.measures.leg_length))
            });
            if let Some(top) = rest {
                let mut seated = *pose;
                gesture::hands_on(rig, &mut seated, side, top, fwd);
                pose.overlay(&seated, &Part::arm(side), e);
            }
        }
    }
}
