//! Which skeleton is the rest pose when a file's joints are rotated.
//!
//! VRML97 and X3D place a Joint's children by its whole transform, its
//! `rotation` included, and the skeleton reader composes it. But H-Anim's
//! default pose has every joint's rotation at identity, and many files
//! store a pose there (JoeHAnimKick is rotated into a kick), while others
//! rotate joint frames to build the figure (a translation-placed file
//! whose child offsets are in the rotated frame). The skeleton is read both
//! ways and the one that stands straighter is the rest pose: legs and arms
//! unbent, the legs parallel and in line with the trunk. Reads the scene
//! graph only through [`skeleton`](super::skeleton).

use std::collections::HashMap;

use glam::Vec3;

use super::LoadError;
use super::names::candidates;
use super::scene::{NodeRef, Protos};
use super::skeleton::{self, RawJoint, Walk};
use crate::body::Part;

/// How much straighter (summed bends, radians) the skeleton without its
/// joints' rotations must stand to be taken instead of the composed one.
const STRAIGHTER_BY: f32 = 0.1;

/// The angle between two directions; zero when either is too short to say.
fn bend(a: Vec3, b: Vec3) -> f32 {
    if a.length() < 1e-6 || b.length() < 1e-6 {
        return 0.0;
    }
    a.normalize().dot(b.normalize()).clamp(-1.0, 1.0).acos()
}

/// How far the skeleton is from standing straight: the bend at each knee
/// and elbow, between the two thighs and the two shins, and between the
/// legs and the trunk, in radians. Parts it lacks add nothing.
pub(super) fn crookedness(joints: &[RawJoint], by_role: &HashMap<String, usize>) -> f32 {
    let at = |part: Part| {
        candidates(part)
            .iter()
            .find_map(|c| by_role.get(c))
            .map(|&i| joints[i].pos)
    };
    use Part::*;
    let mut sum = 0.0;
    let mut limb = |a: Part, b: Part, c: Part| -> Option<(Vec3, Vec3)> {
        let (a, b, c) = (at(a)?, at(b)?, at(c)?);
        sum += bend(b - a, c - b);
        Some((b - a, c - b))
    };
    let left = limb(LHip, LKnee, LAnkle);
    let right = limb(RHip, RKnee, RAnkle);
    limb(LShoulder, LElbow, LWrist);
    limb(RShoulder, RElbow, RWrist);
    if let (Some(l), Some(r)) = (left, right) {
        sum += bend(l.0, r.0) + bend(l.1, r.1);
    }
    let mid = |l: Part, r: Part| Some((at(l)? + at(r)?) / 2.0);
    if let (Some(hips), Some(ankles), Some(pelvis), Some(head)) = (
        mid(LHip, RHip),
        mid(LAnkle, RAnkle),
        at(Pelvis),
        at(Head).or(at(Neck)),
    ) {
        sum += bend(hips - ankles, head - pelvis);
    }
    sum
}

/// The humanoid's skeleton at rest, and what to say about rotated joints.
///
/// # Errors
///
/// As [`skeleton::read`].
pub(super) fn read<'a>(
    protos: &'a Protos,
    h: &NodeRef,
) -> Result<(Walk<'a>, Option<String>), LoadError> {
    let composed = skeleton::read(protos, h, true)?;
    if composed.posed.is_empty() {
        return Ok((composed, None));
    }
    let unrotated = skeleton::read(protos, h, false)?;
    let by_role = skeleton::roles(&composed.joints, &mut Vec::new()).by_role;
    let with = crookedness(&composed.joints, &by_role);
    let without = crookedness(&unrotated.joints, &by_role);
    let names = composed
        .posed
        .iter()
        .take(6)
        .cloned()
        .collect::<Vec<_>>()
        .join(", ")
        + if composed.posed.len() > 6 {
            ", …"
        } else {
            ""
        };
    let n = composed.posed.len();
    let moved = composed
        .joints
        .iter()
        .zip(&unrotated.joints)
        .any(|(a, b)| (a.pos - b.pos).length() > 1e-5);
    if !moved {
        let note = format!(
            "{n} joints are rotated ({names}); the rotations move no joint and are kept (they turn \
             only the shapes below them)"
        );
        return Ok((composed, Some(note)));
    }
    Ok(if without + STRAIGHTER_BY < with {
        let note = format!(
            "{n} joints are rotated (the file is posed: {names}); the rest pose is taken without \
             those rotations, as H-Anim's default pose is (with them, knees, elbows, legs and trunk \
             bend {:.0}° more in all)",
            (with - without).to_degrees()
        );
        (unrotated, Some(note))
    } else {
        let note = format!(
            "{n} joints are rotated ({names}); the rotations shape the skeleton and are kept \
             (without them, knees, elbows, legs and trunk would bend {:.0}° more in all)",
            (without - with).max(0.0).to_degrees()
        );
        (composed, Some(note))
    })
}
