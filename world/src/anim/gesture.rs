//! Upper-body gestures (wave, point, press, a raised hand) and head
//! motions (nod, look), each computed on top of the base pose it is
//! layered over.
//!
//! Frames: the avatar faces +Z with +X to its left. A hanging arm's palm
//! faces the thigh (−X on the left, +X on the right), its forward swing is a
//! negative turn about +X; the head looks down with a positive turn about
//! +X and to its left with a positive turn about +Y.

use glam::{Quat, Vec3};

use super::limb;
use super::pose::{Pose, Rig, World};
use crate::body::{Part, Side};

/// Seconds a wave takes (three side-to-side swings after the raise).
pub const WAVE_SECONDS: f32 = 3.0;
/// Seconds a nod takes (two dips).
pub const NOD_SECONDS: f32 = 1.2;

/// The sign of a side along +X (left is +X).
#[must_use]
pub fn side_sign(side: Side) -> f32 {
    match side {
        Side::Left => 1.0,
        Side::Right => -1.0,
    }
}

/// The parts an arm gesture on `side` takes over.
#[must_use]
pub fn arm_parts(side: Side) -> [Part; 4] {
    Part::arm(side)
}

/// A hand's rest direction (wrist to hand tip) and palm normal, body frame.
/// The palm faces the body's midline (a hanging arm's palm faces the
/// thigh); a hand held out sideways at rest (a T-pose) has it face down.
fn hand_rest(rig: &Rig, side: Side) -> (Vec3, Vec3) {
    let [_, el, wr, tip] = Part::arm(side);
    let dir = if rig.has(tip) {
        rig.rest(tip) - rig.rest(wr)
    } else {
        (rig.rest(wr) - rig.rest(el)).normalize_or(-Vec3::Y) * (0.1 * rig.measures.leg_length)
    };
    let d = dir.normalize_or(-Vec3::Y);
    let inward = Vec3::X * -side_sign(side);
    let n = inward - d * inward.dot(d);
    let n = if n.length() > 0.3 {
        n.normalize()
    } else {
        (-Vec3::Y - d * -d.y).normalize_or(Vec3::Z)
    };
    (dir, n)
}

/// The palm's centre relative to the wrist at rest: 45% along the hand and
/// 1.5 cm out of the palm.
fn palm_offset(rig: &Rig, side: Side) -> Vec3 {
    let (dir, normal) = hand_rest(rig, side);
    dir * 0.45 + normal * 0.015
}

/// Pose of a wave at time `t` (s) on `side`, over `base`.
pub fn wave(rig: &Rig, base: &Pose, side: Side, t: f32) -> Pose {
    let mut pose = *base;
    let w = rig.world(&pose);
    let [sh, ..] = Part::arm(side);
    let (fwd, up, out) = body_axes(&w, side);
    let (ua, fa) = arm_lengths(rig, side);
    // Upper arm out and a little up, forearm up, the hand swinging.
    let swing = (std::f32::consts::TAU * 1.2 * t).sin() * 0.3 * fa;
    let wrist =
        w.pos(sh) + out * (0.85 * ua + swing) + up * (0.2 * ua + 0.9 * fa) + fwd * (0.15 * ua);
    let pole = (-up + out * 0.6).normalize();
    let (rest_dir, rest_n) = hand_rest(rig, side);
    let hand = limb::aim(rest_dir, rest_n, up + out * (swing / fa.max(0.1)), fwd);
    limb::arm_to(rig, &mut pose, side, wrist, pole, Some(hand));
    pose
}

/// Pose with the hand on `side` raised above the head (asking for the
/// floor), over `base`: the arm up and a little out and forward, the
/// elbow slightly bent outward, the palm facing forward.
pub fn raise(rig: &Rig, base: &Pose, side: Side) -> Pose {
    let mut pose = *base;
    let w = rig.world(&pose);
    let [sh, ..] = Part::arm(side);
    let (fwd, up, out) = body_axes(&w, side);
    let (ua, fa) = arm_lengths(rig, side);
    let reach = ua + fa;
    let wrist = w.pos(sh) + up * (0.9 * reach) + out * (0.2 * ua) + fwd * (0.15 * ua);
    let (rest_dir, rest_n) = hand_rest(rig, side);
    let hand = limb::aim(rest_dir, rest_n, up, fwd);
    limb::arm_to(rig, &mut pose, side, wrist, out - up * 0.2, Some(hand));
    pose
}

/// Pose pointing at `target` (world) with the arm on `side`: the arm
/// straight toward the target, the index (hand tip) on the line from the
/// wrist to it. Returns the pose and the beam (origin at the hand tip, unit
/// direction).
pub fn point(rig: &Rig, base: &Pose, side: Side, target: Vec3) -> (Pose, (Vec3, Vec3)) {
    let mut pose = *base;
    let w = rig.world(&pose);
    let [sh, _, wr, _] = Part::arm(side);
    let (_, up, out) = body_axes(&w, side);
    let (ua, fa) = arm_lengths(rig, side);
    let dir = (target - w.pos(sh)).normalize_or(out);
    // Nearly straight (a straight limb has no bend plane to keep).
    let wrist = w.pos(sh) + dir * (0.995 * (ua + fa));
    limb::arm_to(rig, &mut pose, side, wrist, -up + out * 0.5, None);
    let w = rig.world(&pose);
    let aim_dir = (target - w.pos(wr)).normalize_or(dir);
    let (rest_dir, rest_n) = hand_rest(rig, side);
    let hand = limb::aim(rest_dir, rest_n, aim_dir, -up);
    let [_, el, _, _] = Part::arm(side);
    pose.set(wr, w.rot(el).inverse() * hand);
    let w = rig.world(&pose);
    let tip = w.pos(wr) + hand * rest_dir;
    (pose, (tip, aim_dir))
}

/// Pose pressing `point` (world) on a surface whose outward normal is
/// `normal`, with the arm on `side`: the palm's centre on the point, the
/// palm against the surface, the fingers up along it (or forward on a
/// level surface). Returns the pose, the palm centre reached and whether
/// the arm could reach.
pub fn press(rig: &Rig, base: &Pose, side: Side, point: Vec3, normal: Vec3) -> (Pose, Vec3, bool) {
    let mut pose = *base;
    let w = rig.world(&pose);
    let (fwd, up, out) = body_axes(&w, side);
    let n = normal.normalize_or(-fwd);
    let mut fingers = up - n * up.dot(n);
    if fingers.length_squared() < 1e-4 {
        fingers = fwd - n * fwd.dot(n);
    }
    let fingers = fingers.normalize_or(fwd);
    let (rest_dir, rest_n) = hand_rest(rig, side);
    let hand = limb::aim(rest_dir, rest_n, fingers, -n);
    let wrist = point - hand * palm_offset(rig, side);
    let reached = limb::arm_to(rig, &mut pose, side, wrist, -up + out * 0.7, Some(hand));
    let w = rig.world(&pose);
    let [_, _, wr, _] = Part::arm(side);
    let palm = w.pos(wr) + w.rot(wr) * palm_offset(rig, side);
    (pose, palm, reached)
}

/// Hands resting on `rests` (world points, the tops of a chair's arms),
/// palms down, fingers along `fwd`.
pub fn hands_on(rig: &Rig, pose: &mut Pose, side: Side, rest_top: Vec3, fwd: Vec3) {
    let w = rig.world(pose);
    let (_, up, out) = body_axes(&w, side);
    let (rest_dir, rest_n) = hand_rest(rig, side);
    let hand = limb::aim(rest_dir, rest_n, fwd, -Vec3::Y);
    let wrist = rest_top - hand * palm_offset(rig, side);
    limb::arm_to(
        rig,
        pose,
        side,
        wrist,
        -up * 0.3 - fwd + out * 0.3,
        Some(hand),
    );
}

/// The palm's centre and outward normal in a posed world.
#[must_use]
pub fn palm(rig: &Rig, w: &World, side: Side) -> (Vec3, Vec3) {
    let [_, _, wr, _] = Part::arm(side);
    let (_, rest_n) = hand_rest(rig, side);
    (
        w.pos(wr) + w.rot(wr) * palm_offset(rig, side),
        w.rot(wr) * rest_n,
    )
}

/// Head rotations for a look (`yaw` left, `pitch` up, radians) plus a nod
/// dip `nod` (radians down): 40% to the neck, 60% to the head, or all to
/// whichever the body has.
#[must_use]
pub fn head_rotations(rig: &Rig, yaw: f32, pitch: f32, nod: f32) -> [(Part, Quat); 2] {
    let share = match (rig.has(Part::Neck), rig.has(Part::Head)) {
        (true, true) => 0.4,
        (true, false) => 1.0,
        _ => 0.0,
    };
    let q = |k: f32| Quat::from_rotation_y(k * yaw) * Quat::from_rotation_x(k * (nod - pitch));
    [(Part::Neck, q(share)), (Part::Head, q(1.0 - share))]
}

/// The nod's dip at time `t`: two dips of 0.3 rad.
#[must_use]
pub fn nod_angle(t: f32) -> f32 {
    if !(0.0..NOD_SECONDS).contains(&t) {
        return 0.0;
    }
    let x = std::f32::consts::TAU * t / (NOD_SECONDS / 2.0);
    0.15 * (1.0 - x.cos())
}

/// The body's forward and up (from the upper back, or pelvis) and the
/// outward direction of `side`, world.
fn body_axes(w: &World, side: Side) -> (Vec3, Vec3, Vec3) {
    let r = w.rot(Part::UpperBack);
    let fwd = r * Vec3::Z;
    let up = r * Vec3::Y;
    (fwd, up, r * Vec3::X * side_sign(side))
}

fn arm_lengths(rig: &Rig, side: Side) -> (f32, f32) {
    let [sh, el, wr, _] = Part::arm(side);
    (
        (rig.rest(el) - rig.rest(sh)).length(),
        (rig.rest(wr) - rig.rest(el)).length(),
    )
}
