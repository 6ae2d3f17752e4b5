//! A pose of a body, its forward kinematics, and its export as BVH.
//!
//! [`Pose`] is the value motions produce and layers blend: the root (pelvis)
//! transform in the world plus one rotation per [`Part`], local to its
//! parent and relative to the rest pose (identity everywhere is the rest
//! pose). That is the shape a quantised pose stream to browsers will carry.

use glam::{Quat, Vec3};
use serde::{Deserialize, Serialize};

use crate::body::{Body, Measures, Part, Side};
use crate::bvh::{Clip, ClipBuilder};

/// How many parts a pose holds (every [`Part`], present or not).
pub const PARTS: usize = Part::ALL.len();

/// Index of a part in a pose's arrays.
#[must_use]
pub fn ix(p: Part) -> usize {
    p as usize
}

/// A body's pose: the pelvis's world transform and each part's rotation
/// relative to its parent, from rest.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// The pelvis joint's world position, metres.
    pub root_pos: Vec3,
    /// The pelvis's world rotation (identity: facing +Z, upright).
    pub root_rot: Quat,
    /// Rotation of each part relative to its parent, from rest; the
    /// pelvis's own entry is unused (its rotation is `root_rot`).
    pub local: [Quat; PARTS],
}

impl Pose {
    /// The rest pose with the pelvis at `root_pos`.
    #[must_use]
    pub fn rest(root_pos: Vec3) -> Pose {
        Pose {
            root_pos,
            root_rot: Quat::IDENTITY,
            local: [Quat::IDENTITY; PARTS],
        }
    }

    #[must_use]
    pub fn get(&self, p: Part) -> Quat {
        self.local[ix(p)]
    }

    pub fn set(&mut self, p: Part, q: Quat) {
        self.local[ix(p)] = q.normalize();
    }

    /// `self` toward `other` by `w` ∈ [0, 1] (slerp of every rotation, lerp
    /// of the root position).
    #[must_use]
    pub fn blend(&self, other: &Pose, w: f32) -> Pose {
        let w = w.clamp(0.0, 1.0);
        let mut out = *self;
        out.root_pos = self.root_pos.lerp(other.root_pos, w);
        out.root_rot = self.root_rot.slerp(other.root_rot, w).normalize();
        for i in 0..PARTS {
            out.local[i] = self.local[i].slerp(other.local[i], w).normalize();
        }
        out
    }

    /// Takes `parts` from `other`, blended in by `w`.
    pub fn overlay(&mut self, other: &Pose, parts: &[Part], w: f32) {
        let w = w.clamp(0.0, 1.0);
        for &p in parts {
            let i = ix(p);
            self.local[i] = self.local[i].slerp(other.local[i], w).normalize();
        }
    }
}

/// Every part's world position and rotation (absent parts hold their
/// parent's, so lookups never fail).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct World {
    pub pos: [Vec3; PARTS],
    pub rot: [Quat; PARTS],
}

impl World {
    #[must_use]
    pub fn pos(&self, p: Part) -> Vec3 {
        self.pos[ix(p)]
    }

    #[must_use]
    pub fn rot(&self, p: Part) -> Quat {
        self.rot[ix(p)]
    }
}

/// A body prepared for posing: parents and rest offsets per part, and the
/// points of each sole.
#[derive(Debug, Clone, PartialEq)]
pub struct Rig {
    pub body: Body,
    pub measures: Measures,
    present: [bool; PARTS],
    parent: [Option<Part>; PARTS],
    /// Rest offset from the parent, metres.
    offset: [Vec3; PARTS],
    /// Heel and ball of each foot, relative to its ankle at rest; y = 0 is
    /// the floor at rest, so these reach down to the sole.
    sole: [[Vec3; 2]; 2],
}

/// Why a body cannot be posed, or a motion cannot be done by it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum AnimError {
    #[error("the body has no pelvis to hang the rest from")]
    NoPelvis,
    #[error("the body's {part:?} is not a finite position")]
    NotFinite { part: Part },
    #[error("cannot {motion}: the body lacks {missing:?}")]
    MissingLimb {
        motion: &'static str,
        missing: Vec<Part>,
    },
    #[error("cannot {motion}: {reason}")]
    Refused {
        motion: &'static str,
        reason: String,
    },
}

impl Rig {
    /// # Errors
    ///
    /// [`AnimError`] when the body has no pelvis or a non-finite joint.
    pub fn new(body: Body) -> Result<Rig, AnimError> {
        if !body.has(Part::Pelvis) {
            return Err(AnimError::NoPelvis);
        }
        for (p, v) in &body.rest {
            if !v.is_finite() {
                return Err(AnimError::NotFinite { part: *p });
            }
        }
        let measures = body.measures();
        let mut present = [false; PARTS];
        let mut parent = [None; PARTS];
        let mut offset = [Vec3::ZERO; PARTS];
        for p in Part::ALL {
            if let Some(&r) = body.rest.get(&p) {
                present[ix(p)] = true;
                parent[ix(p)] = body.parent(p);
                offset[ix(p)] = match body.parent(p) {
                    Some(q) => r - body.rest[&q],
                    None => r,
                };
            }
        }
        let leg = measures.leg_length.max(0.3);
        let mut sole = [[Vec3::ZERO; 2]; 2];
        for (i, side) in [Side::Left, Side::Right].into_iter().enumerate() {
            let [_, _, ankle, toes] = Part::leg(side);
            let Some(&a) = body.rest.get(&ankle) else {
                continue;
            };
            // The heel sits a little behind the ankle; the ball under the
            // toe joint, or about 0.16 of a leg in front of the ankle.
            let heel = Vec3::new(a.x, 0.0, a.z - 0.06 * leg);
            let ball = match body.rest.get(&toes) {
                Some(t) if t.z > a.z => Vec3::new(t.x, 0.0, t.z),
                _ => Vec3::new(a.x, 0.0, a.z + 0.16 * leg),
            };
            sole[i] = [heel - a, ball - a];
        }
        Ok(Rig {
            body,
            measures,
            present,
            parent,
            offset,
            sole,
        })
    }

    #[must_use]
    pub fn has(&self, p: Part) -> bool {
        self.present[ix(p)]
    }

    #[must_use]
    pub fn rest(&self, p: Part) -> Vec3 {
        self.body.rest.get(&p).copied().unwrap_or_else(|| {
            self.body
                .parent(p)
                .and_then(|q| self.body.rest.get(&q).copied())
                .unwrap_or(Vec3::ZERO)
        })
    }

    /// The rest pose standing on the floor at the origin.
    #[must_use]
    pub fn rest_pose(&self) -> Pose {
        Pose::rest(self.rest(Part::Pelvis))
    }

    /// Forward kinematics.
    #[must_use]
    pub fn world(&self, pose: &Pose) -> World {
        let mut w = World {
            pos: [pose.root_pos; PARTS],
            rot: [pose.root_rot; PARTS],
        };
        for p in Part::ALL {
            let i = ix(p);
            if p == Part::Pelvis {
                continue;
            }
            // Absent parts stand in at their nearest present ancestor.
            let q = self.parent[i]
                .or_else(|| p.canonical_parent())
                .unwrap_or(Part::Pelvis);
            let (pp, pr) = (w.pos[ix(q)], w.rot[ix(q)]);
            if self.present[i] {
                w.pos[i] = pp + pr * self.offset[i];
                w.rot[i] = pr * pose.local[i];
            } else {
                w.pos[i] = pp;
                w.rot[i] = pr;
            }
        }
        w
    }

    /// Heel and ball of a foot, in the world.
    #[must_use]
    pub fn sole_points(&self, w: &World, side: Side) -> [Vec3; 2] {
        let i = usize::from(side == Side::Right);
        let ankle = Part::leg(side)[2];
        let (p, r) = (w.pos(ankle), w.rot(ankle));
        [p + r * self.sole[i][0], p + r * self.sole[i][1]]
    }

    /// The sole offsets (heel, ball) from the ankle at rest.
    #[must_use]
    pub fn sole(&self, side: Side) -> [Vec3; 2] {
        self.sole[usize::from(side == Side::Right)]
    }

    /// The parts present, parents first.
    #[must_use]
    pub fn parts(&self) -> Vec<Part> {
        Part::ALL.into_iter().filter(|&p| self.has(p)).collect()
    }

    /// A BVH clip of `poses`, `dt` seconds apart, in metres.
    #[must_use]
    pub fn to_clip(&self, poses: &[Pose], dt: f32) -> Clip {
        let parts = self.parts();
        let mut b = ClipBuilder::new(dt);
        let mut index = [usize::MAX; PARTS];
        for &p in &parts {
            let leaf = !parts.iter().any(|&c| self.parent[ix(c)] == Some(p));
            let end = leaf.then(|| self.end_site(p));
            let parent = self.parent[ix(p)].map(|q| index[ix(q)]);
            // The root's OFFSET is 0: its position channels carry where
            // it is, and readers that add the two (rather than replace the
            // offset, as Blender and ours do) then agree.
            let offset = if p == Part::Pelvis {
                Vec3::ZERO
            } else {
                self.offset[ix(p)]
            };
            index[ix(p)] = b.joint(part_name(p), parent, offset, end);
        }
        for pose in poses {
            let rots: Vec<Quat> = parts
                .iter()
                .map(|&p| {
                    if p == Part::Pelvis {
                        pose.root_rot
                    } else {
                        pose.local[ix(p)]
                    }
                })
                .collect();
            b.frame(pose.root_pos, &rots);
        }
        b.build()
    }

    fn end_site(&self, p: Part) -> Vec3 {
        match p {
            Part::Head => {
                Vec3::Y * (self.measures.standing_height - self.rest(Part::Head).y).max(0.05)
            }
            Part::LAnkle => self.sole[0][1] + Vec3::Y * self.rest(Part::LAnkle).y,
            Part::RAnkle => self.sole[1][1] + Vec3::Y * self.rest(Part::RAnkle).y,
            _ => {
                let d = self.offset[ix(p)];
                d.try_normalize().unwrap_or(Vec3::Y) * (d.length() * 0.3).clamp(0.02, 0.1)
            }
        }
    }
}

/// The H-Anim name of a part, as written in BVH files.
#[must_use]
pub fn part_name(p: Part) -> &'static str {
    match p {
        Part::Pelvis => "sacroiliac",
        Part::LowerBack => "vl1",
        Part::UpperBack => "vt6",
        Part::Neck => "vc4",
        Part::Head => "skullbase",
        Part::LHip => "l_hip",
        Part::LKnee => "l_knee",
        Part::LAnkle => "l_ankle",
        Part::LToes => "l_midtarsal",
        Part::RHip => "r_hip",
        Part::RKnee => "r_knee",
        Part::RAnkle => "r_ankle",
        Part::RToes => "r_midtarsal",
        Part::LShoulder => "l_shoulder",
        Part::LElbow => "l_elbow",
        Part::LWrist => "l_wrist",
        Part::LHandTip => "l_middle_distal",
        Part::RShoulder => "r_shoulder",
        Part::RElbow => "r_elbow",
        Part::RWrist => "r_wrist",
        Part::RHandTip => "r_middle_distal",
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::anim::reference::reference_body;
    use crate::bvh::Units;

    #[test]
    fn rest_pose_fk_is_the_rest_and_soles_touch_the_floor() {
        let rig = Rig::new(reference_body(1.75)).expect("rig");
        let w = rig.world(&rig.rest_pose());
        for p in Part::ALL {
            assert!((w.pos(p) - rig.body.rest[&p]).length() < 1e-6, "{p:?}");
        }
        for side in [Side::Left, Side::Right] {
            for s in rig.sole_points(&w, side) {
                assert!(s.y.abs() < 1e-6);
            }
        }
    }

    #[test]
    fn bvh_export_reads_back_to_the_same_joints() {
        let rig = Rig::new(reference_body(1.6)).expect("rig");
        let mut poses = Vec::new();
        for k in 0..5 {
            let mut p = rig.rest_pose();
            p.root_rot = Quat::from_rotation_y(0.3 * k as f32);
            p.root_pos.x += 0.1 * k as f32;
            p.set(Part::LKnee, Quat::from_rotation_x(0.2 * k as f32));
            p.set(Part::RShoulder, Quat::from_rotation_z(-0.3 * k as f32));
            p.set(Part::Neck, Quat::from_rotation_y(0.1 * k as f32));
            poses.push(p);
        }
        let clip = rig.to_clip(&poses, 1.0 / 30.0);
        let read = Clip::parse(clip.to_bvh().as_bytes(), Units::Auto).expect("reads");
        assert!((read.metres_per_unit() - 1.0).abs() < 1e-9);
        for (f, pose) in poses.iter().enumerate() {
            let w = rig.world(pose);
            let got = read.joint_world_positions(f);
            for p in rig.parts() {
                let j = read.joint(part_name(p)).expect("joint");
                assert!((got[j] - w.pos(p)).length() < 1e-4, "frame {f} {p:?}");
            }
        }
    }

    #[test]
    fn a_body_without_a_pelvis_is_refused() {
        let mut b = reference_body(1.7);
        b.rest.remove(&Part::Pelvis);
        assert_eq!(Rig::new(b), Err(AnimError::NoPelvis));
        let mut b = reference_body(1.7);
        b.rest.insert(Part::LKnee, Vec3::NAN);
        assert!(matches!(Rig::new(b), Err(AnimError::NotFinite { .. })));
    }
}
