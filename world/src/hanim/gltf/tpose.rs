//! Arms held out at rest (VRM's T-pose, a rig's A-pose) lowered to hang,
//! as H-Anim's rest pose has them: each arm turns about its shoulder in
//! the body's frontal plane until it hangs just clear of the hips, and
//! the meshes it carries turn with it (a skinned vertex by its weights).
//! Motion then starts from the same rest pose it does for H-Anim files.

use std::collections::{BTreeMap, HashSet};

use glam::{Quat, Vec3};

use super::bones::Bones;
use super::pieces::{Carry, Nodes, Piece};

/// Arms further than this from hanging are lowered.
const HANGS_WITHIN: f32 = 35.0;
/// The hanging hand clears the hip joint's side by this much, metres.
const CLEAR_HIPS_M: f32 = 0.05;

/// Lowers both arms where they are held out; says what it did.
pub(super) fn lower_arms(
    bones: &Bones,
    rides: &[usize],
    nodes: &Nodes,
    pos: &mut BTreeMap<usize, Vec3>,
    pieces: &mut [Piece],
    notes: &mut Vec<String>,
) {
    let at = |b: &str, pos: &BTreeMap<usize, Vec3>| bones.get(b).and_then(|n| pos.get(n)).copied();
    let (Some(hips), Some(lh), Some(rh)) = (
        at("hips", pos),
        at("leftUpperLeg", pos),
        at("rightUpperLeg", pos),
    ) else {
        return;
    };
    let left = Vec3::new(lh.x - rh.x, 0.0, lh.z - rh.z).normalize_or(Vec3::X);
    let bone_parent = |b: usize| nodes.parent[b].map(|p| rides[p]).filter(|p| *p != b);
    let mut turns: BTreeMap<usize, (Vec3, Quat)> = BTreeMap::new();
    let mut said = Vec::new();
    for (side, sign, hip) in [("left", 1.0, lh), ("right", -1.0, rh)] {
        let (Some(&ua), Some(s)) = (
            bones.get(&format!("{side}UpperArm")),
            at(&format!("{side}UpperArm"), pos),
        ) else {
            continue;
        };
        let Some(end) = at(&format!("{side}Hand"), pos).or(at(&format!("{side}LowerArm"), pos))
        else {
            continue;
        };
        let d0 = (end - s).normalize_or_zero();
        if d0 == Vec3::ZERO {
            continue;
        }
        let from_down = d0.dot(-Vec3::Y).clamp(-1.0, 1.0).acos().to_degrees();
        if from_down <= HANGS_WITHIN {
            continue;
        }
        let out = left * sign;
        let len = (end - s).length();
        let need = ((hip - hips).dot(out) + CLEAR_HIPS_M - (s - hips).dot(out)) / len;
        let alpha = need
            .clamp(6f32.to_radians().sin(), 40f32.to_radians().sin())
            .asin();
        let target = -Vec3::Y * alpha.cos() + out * alpha.sin();
        let r = Quat::from_rotation_arc(d0, target);
        // Every bone below the upper arm, the upper arm included.
        let arm: HashSet<usize> = bones
            .values()
            .copied()
            .filter(|b| {
                let mut at = Some(*b);
                while let Some(k) = at {
                    if k == ua {
                        return true;
                    }
                    at = bone_parent(k);
                }
                false
            })
            .collect();
        for b in arm {
            turns.insert(b, (s, r));
        }
        said.push(format!(
            "{side} {from_down:.0}° from hanging, lowered to {:.0}° out",
            alpha.to_degrees()
        ));
    }
    if turns.is_empty() {
        return;
    }
    let turn = |b: usize, p: Vec3| match turns.get(&b) {
        Some((s, r)) => *s + *r * (p - *s),
        None => p,
    };
    let spin = |b: usize, v: Vec3| match turns.get(&b) {
        Some((_, r)) => *r * v,
        None => v,
    };
    for (b, p) in pos.iter_mut() {
        *p = turn(*b, *p);
    }
    for piece in pieces.iter_mut() {
        match &piece.carry {
            Carry::Rigid(n) => {
                let b = rides[*n];
                for p in &mut piece.positions {
                    *p = turn(b, *p);
                }
                for v in &mut piece.normals {
                    *v = spin(b, *v);
                }
            }
            Carry::Skin(ws) => {
                for (i, w) in ws.iter().enumerate() {
                    if w.is_empty() {
                        continue;
                    }
                    let p = piece.positions[i];
                    piece.positions[i] = w.iter().map(|(n, x)| turn(rides[*n], p) * *x).sum();
                    if let Some(v) = piece.normals.get_mut(i) {
                        *v = w
                            .iter()
                            .map(|(n, x)| spin(rides[*n], *v) * *x)
                            .sum::<Vec3>()
                            .normalize_or(*v);
                    }
                }
            }
        }
    }
    notes.push(format!(
        "the arms rest held out from the sides (a T- or A-pose: {}); they are lowered to hang, as \
         H-Anim's rest pose has them, and the meshes with them",
        said.join(", ")
    ));
}
