//! Posing a limb by IK: the 3D two-bone solver of `ik` turned into the
//! local rotations of a [`Pose`].

use glam::{DVec3, Quat, Vec3};

use super::pose::{Pose, Rig};
use crate::body::{Part, Side};
use crate::ik;

/// Poses the three rotations of a two-bone chain `[root, mid, end]` so that
/// `end` lands on `target` (world), the middle joint bending toward `pole`
/// (world direction) as it bends toward `rest_pole` at rest; the end part's
/// world rotation becomes `end_rot` when given. Returns whether the target
/// was reached; when not, the chain points straight at it.
pub fn chain_to(
    rig: &Rig,
    pose: &mut Pose,
    chain: [Part; 3],
    target: Vec3,
    pole: Vec3,
    rest_pole: Vec3,
    end_rot: Option<Quat>,
) -> bool {
    let [root, mid, end] = chain;
    if !(rig.has(root) && rig.has(mid) && rig.has(end)) {
        return false;
    }
    let w = rig.world(pose);
    let parent = rig.body.parent(root).unwrap_or(Part::Pelvis);
    let parent_rot = w.rot(parent);
    let rest = [rig.rest(root), rig.rest(mid), rig.rest(end)].map(|v| v.as_dvec3());
    let a = (rest[1] - rest[0]).length();
    let b = (rest[2] - rest[1]).length();
    let root_w = w.pos(root).as_dvec3();
    let pole = pole.as_dvec3();
    let sol = ik::two_bone(root_w, a, b, target.as_dvec3(), pole);
    let (up, lo) = ik::bone_rotations(rest, rest_pole.as_dvec3(), &sol, root_w, pole);
    let (up, lo) = (up.as_quat(), lo.as_quat());
    pose.set(root, parent_rot.inverse() * up);
    pose.set(mid, up.inverse() * lo);
    if let Some(r) = end_rot {
        pose.set(end, lo.inverse() * r);
    }
    sol.reached
}

/// Poses a leg so its ankle lands on `ankle_target` with the foot's world
/// rotation `foot_rot` (the knee bends toward the foot's forward).
pub fn leg_to(rig: &Rig, pose: &mut Pose, side: Side, ankle_target: Vec3, foot_rot: Quat) -> bool {
    let [hip, knee, ankle, _] = Part::leg(side);
    let fwd = foot_rot * Vec3::Z;
    chain_to(
        rig,
        pose,
        [hip, knee, ankle],
        ankle_target,
        fwd,
        Vec3::Z,
        Some(foot_rot),
    )
}

/// Poses an arm so its wrist lands on `wrist_target`, the elbow bending
/// toward `pole`; the hand's world rotation becomes `hand_rot` when given.
pub fn arm_to(
    rig: &Rig,
    pose: &mut Pose,
    side: Side,
    wrist_target: Vec3,
    pole: Vec3,
    hand_rot: Option<Quat>,
) -> bool {
    let [sh, el, wr, _] = Part::arm(side);
    // At rest the arm hangs; its elbow, when it bends, goes backward.
    chain_to(
        rig,
        pose,
        [sh, el, wr],
        wrist_target,
        pole,
        -Vec3::Z,
        hand_rot,
    )
}

/// The world rotation that carries `from` (rest direction) onto `to`, with
/// the rest `from_side` carried as near `to_side` as the aim allows.
#[must_use]
pub fn aim(from: Vec3, from_side: Vec3, to: Vec3, to_side: Vec3) -> Quat {
    ik::aim(
        from.as_dvec3(),
        from_side.as_dvec3(),
        to.as_dvec3(),
        to_side.as_dvec3(),
    )
    .as_quat()
}

/// `v` in f64.
#[must_use]
pub fn d(v: Vec3) -> DVec3 {
    v.as_dvec3()
}
