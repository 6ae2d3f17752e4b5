//! A pose packed small for streaming to viewers: the root position in
//! millimetres and every rotation as its "smallest three" components.
//!
//! A unit quaternion's largest component follows from the other three, so
//! each rotation is the index of the largest (made positive) and the other
//! three, each within ±1/√2, as 16-bit integers: 7 bytes per part instead
//! of 16, with an angular error under 2·10⁻⁴ rad.

use glam::{Quat, Vec3};
use serde::{Deserialize, Serialize};

use super::pose::{PARTS, Pose};

const SCALE: f32 = 32767.0 * std::f32::consts::SQRT_2;

/// One rotation, smallest three.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct QuantRot {
    /// Which component (x, y, z, w) was dropped.
    pub largest: u8,
    pub rest: [i16; 3],
}

impl QuantRot {
    #[must_use]
    pub fn pack(q: Quat) -> QuantRot {
        let q = q.normalize();
        let q = if q.is_finite() { q } else { Quat::IDENTITY };
        let a = q.to_array();
        let (largest, _) = a.iter().enumerate().fold((0, -1.0f32), |(bi, bv), (i, v)| {
            if v.abs() > bv { (i, v.abs()) } else { (bi, bv) }
        });
        let sign = if a[largest] < 0.0 { -1.0 } else { 1.0 };
        let mut rest = [0i16; 3];
        let mut k = 0;
        for (i, v) in a.iter().enumerate() {
            if i != largest {
                rest[k] = (v * sign * SCALE).round().clamp(-32767.0, 32767.0) as i16;
                k += 1;
            }
        }
        QuantRot {
            largest: largest as u8,
            rest,
        }
    }

    /// As four integers: the dropped component's index, then the rest.
    #[must_use]
    pub fn wire(&self) -> [i16; 4] {
        [
            i16::from(self.largest.min(3)),
            self.rest[0],
            self.rest[1],
            self.rest[2],
        ]
    }

    /// Back from [`QuantRot::wire`]; an index out of 0..=3 is taken as 3.
    #[must_use]
    pub fn from_wire(w: [i16; 4]) -> QuantRot {
        QuantRot {
            largest: w[0].clamp(0, 3) as u8,
            rest: [w[1], w[2], w[3]],
        }
    }

    #[must_use]
    pub fn unpack(&self) -> Quat {
        let r = self.rest.map(|v| f32::from(v) / SCALE);
        let big = (1.0 - r.iter().map(|v| v * v).sum::<f32>()).max(0.0).sqrt();
        let mut a = [0.0f32; 4];
        let largest = usize::from(self.largest.min(3));
        let mut k = 0;
        for (i, slot) in a.iter_mut().enumerate() {
            if i == largest {
                *slot = big;
            } else {
                *slot = r[k];
                k += 1;
            }
        }
        Quat::from_array(a).normalize()
    }
}

/// A pose's rotations as pose frames carry them to the page: one
/// `[largest, a, b, c]` per part in `Part::ALL` order ([`QuantRot::wire`]),
/// the pelvis's entry its world rotation (`root_rot`), every other entry
/// local to its parent from rest.
#[must_use]
pub fn wire_rotations(p: &Pose) -> Vec<[i16; 4]> {
    p.local
        .iter()
        .enumerate()
        .map(|(i, q)| {
            let q = if i == 0 { p.root_rot } else { *q };
            QuantRot::pack(q).wire()
        })
        .collect()
}

/// The pose [`wire_rotations`] and a root position stand for (entries
/// beyond [`PARTS`] are ignored, missing ones stay at rest).
#[must_use]
pub fn from_wire(root: Vec3, rot: &[[i16; 4]]) -> Pose {
    let mut p = Pose::rest(root);
    for (i, w) in rot.iter().take(PARTS).enumerate() {
        let q = QuantRot::from_wire(*w).unpack();
        if i == 0 {
            p.root_rot = q;
        } else {
            p.local[i] = q;
        }
    }
    p
}

/// A [`Pose`], packed.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct QuantPose {
    /// The pelvis's world position, millimetres.
    pub root_mm: [i32; 3],
    pub root_rot: QuantRot,
    /// One per part, in `Part::ALL` order.
    pub local: Vec<QuantRot>,
}

impl QuantPose {
    #[must_use]
    pub fn pack(p: &Pose) -> QuantPose {
        let mm = |v: f32| {
            let v = if v.is_finite() { v } else { 0.0 };
            (v * 1000.0).round().clamp(i32::MIN as f32, i32::MAX as f32) as i32
        };
        QuantPose {
            root_mm: [mm(p.root_pos.x), mm(p.root_pos.y), mm(p.root_pos.z)],
            root_rot: QuantRot::pack(p.root_rot),
            local: p.local.iter().map(|q| QuantRot::pack(*q)).collect(),
        }
    }

    /// The pose back (parts beyond what was sent stay at rest).
    #[must_use]
    pub fn unpack(&self) -> Pose {
        let mut p = Pose::rest(Vec3::from_array(self.root_mm.map(|v| v as f32 / 1000.0)));
        p.root_rot = self.root_rot.unpack();
        for (i, q) in self.local.iter().take(PARTS).enumerate() {
            p.local[i] = q.unpack();
        }
        p
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// The angle between two rotations, precise when small (f32's acos of a
    /// dot product near 1 is not).
    fn angle_of(a: Quat, b: Quat) -> f32 {
        let d = a.inverse() * b;
        2.0 * Vec3::new(d.x, d.y, d.z).length().min(1.0).asin()
    }

    proptest! {
        #[test]
        fn rotations_survive_packing(
            axis in prop::array::uniform3(-1.0f32..1.0), angle in -7.0f32..7.0,
        ) {
            let axis = Vec3::from_array(axis);
            prop_assume!(axis.length() > 0.1);
            let q = Quat::from_axis_angle(axis.normalize(), angle);
            let back = QuantRot::pack(q).unpack();
            prop_assert!(angle_of(back, q) < 2e-4, "{q} → {back}: {}", angle_of(back, q));
        }
    }

    #[test]
    fn wire_rotations_pose_the_body_as_the_pose_does() {
        let body = crate::anim::reference_body(1.75);
        let rig = crate::anim::pose::Rig::new(body.clone()).expect("rig");
        let mut ch = crate::anim::Character::new(body).expect("body");
        ch.walk(Vec3::new(0.6, 0.0, 1.2)).expect("walk");
        for _ in 0..45 {
            let p = ch.advance(1.0 / 30.0);
            let wire = wire_rotations(&p);
            assert_eq!(wire.len(), PARTS);
            let back = from_wire(p.root_pos, &wire);
            assert!(angle_of(back.root_rot, p.root_rot) < 2e-4);
            let (a, b) = (rig.world(&p), rig.world(&back));
            for part in crate::body::Part::ALL {
                let d = (a.pos(part) - b.pos(part)).length();
                assert!(d < 1e-3, "{part:?} {d} m off");
            }
        }
        // An index out of range is read as the last, never a panic.
        assert!(QuantRot::from_wire([99, 5, 5, 5]).unpack().is_finite());
    }

    #[test]
    fn a_walking_pose_round_trips_and_garbage_stays_finite() {
        let mut ch = crate::anim::Character::new(crate::anim::reference_body(1.75)).expect("body");
        ch.walk(Vec3::Z * 1.4).expect("walk");
        ch.wave().expect("wave");
        for _ in 0..90 {
            let p = ch.advance(1.0 / 60.0);
            let back = QuantPose::pack(&p).unpack();
            assert!((back.root_pos - p.root_pos).length() < 1e-3);
            for i in 0..PARTS {
                assert!(angle_of(back.local[i], p.local[i]) < 2e-4);
            }
        }
        let bad = QuantPose {
            root_mm: [i32::MAX, i32::MIN, 0],
            root_rot: QuantRot {
                largest: 9,
                rest: [i16::MAX, i16::MIN, i16::MAX],
            },
            local: vec![
                QuantRot {
                    largest: 200,
                    rest: [i16::MIN; 3]
                };
                40
            ],
        };
        let p = bad.unpack();
        assert!(p.root_pos.is_finite() && p.root_rot.is_finite());
        assert!(p.local.iter().all(|q| q.is_finite()));
        let nan = Pose::rest(Vec3::NAN);
        assert!(QuantPose::pack(&nan).unpack().root_pos.is_finite());
    }
}
