//! Closed-form two-bone inverse kinematics for legs and arms.
//!
//! Two solvers: the paper's planar leg (§2.1 of "Avatars in LivingSpace":
//! hip, knee and ankle angles from the ankle target's z and y relative to
//! the hip, with AB the thigh and BC the shin), and a 3D two-bone solver
//! with a pole vector that says which way the middle joint (knee, elbow)
//! bends. `anim` uses the 3D one for foot lock, reaching and sitting; the
//! planar one is kept exactly as the paper gives it, and a test holds the
//! two to each other in the sagittal plane.
//!
//! Both compute in `f64`: the property tests ask FK of a solution to land
//! within 1e-6 m of its target, a margin `f32` trigonometry does not keep.
//! An unreachable target gives the straightest pose toward it (fully
//! stretched, or fully folded when it is nearer than |a − b|), with
//! `reached == false`; nothing here panics or returns NaN for finite input.

use glam::{DMat3, DQuat, DVec3};

/// §2.1's leg angles, radians, in the sagittal plane (z forward, y up,
/// origin at the hip A).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LegAngles {
    /// Thigh AB from straight down, positive forward (flexion).
    pub hip: f64,
    /// Knee flexion: the shin BC behind the thigh's line, ≥ 0.
    pub knee: f64,
    /// Ankle angle that keeps the foot level: knee − hip.
    pub ankle: f64,
    /// Whether the ankle C lands on the target.
    pub reached: bool,
}

/// The paper's closed-form leg (§2.1). With d = √(z² + y²) from hip to the
/// ankle target, the law of cosines gives the knee's inner angle
/// β = acos((AB² + BC² − d²) / (2·AB·BC)), so knee = π − β; the thigh lies
/// α = acos((AB² + d² − BC²) / (2·AB·d)) in front of the hip–target line,
/// which hangs atan2(z, −y) forward of vertical, so hip = atan2(z, −y) + α;
/// and the ankle = knee − hip keeps the sole level. A target out of reach
/// clamps d into [|AB − BC|, AB + BC].
#[must_use]
pub fn leg_sagittal(z: f64, y: f64, ab: f64, bc: f64) -> LegAngles {
    let d_true = z.hypot(y);
    let (lo, hi) = ((ab - bc).abs(), ab + bc);
    let d = d_true.clamp(lo, hi);
    let reached = d_true >= lo - 1e-12 && d_true <= hi + 1e-12;
    let line = if d_true > 0.0 { z.atan2(-y) } else { 0.0 };
    // A bone of zero length (a degenerate file) leaves a straight leg.
    let alpha = if ab * d > 1e-12 {
        acos_clamped((ab * ab + d * d - bc * bc) / (2.0 * ab * d))
    } else {
        0.0
    };
    let beta = if ab * bc > 1e-12 {
        acos_clamped((ab * ab + bc * bc - d * d) / (2.0 * ab * bc))
    } else {
        std::f64::consts::PI
    };
    let hip = line + alpha;
    let knee = std::f64::consts::PI - beta;
    LegAngles {
        hip,
        knee,
        ankle: knee - hip,
        reached,
    }
}

/// Forward kinematics of [`leg_sagittal`]'s angles: knee B and ankle C as
/// (z, y) relative to the hip.
#[must_use]
pub fn leg_sagittal_fk(a: &LegAngles, ab: f64, bc: f64) -> ((f64, f64), (f64, f64)) {
    let knee = (ab * a.hip.sin(), -ab * a.hip.cos());
    let shin = a.hip - a.knee;
    let ankle = (knee.0 + bc * shin.sin(), knee.1 - bc * shin.cos());
    (knee, ankle)
}

fn acos_clamped(c: f64) -> f64 {
    c.clamp(-1.0, 1.0).acos()
}

/// A 3D two-bone solution, world frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TwoBone {
    /// The middle joint (knee, elbow).
    pub mid: DVec3,
    /// Where the end (ankle, wrist) lands: the target when `reached`.
    pub end: DVec3,
    pub reached: bool,
}

/// Solves a chain root → mid (length `a`) → end (length `b`) for the end to
/// reach `target`, the middle joint bending toward `pole` (a direction; only
/// its part perpendicular to root→target counts).
#[must_use]
pub fn two_bone(root: DVec3, a: f64, b: f64, target: DVec3, pole: DVec3) -> TwoBone {
    let to = target - root;
    let d_true = to.length();
    let dir = if d_true > 1e-12 {
        to / d_true
    } else {
        any_perpendicular(pole)
    };
    let mut side = pole - dir * pole.dot(dir);
    if side.length_squared() < 1e-18 {
        side = any_perpendicular(dir);
    }
    let side = side.normalize();
    let (lo, hi) = ((a - b).abs(), a + b);
    let reached = d_true >= lo - 1e-12 && d_true <= hi + 1e-12;
    let d = d_true.clamp(lo, hi);
    let cos_a = if a * d > 1e-12 {
        ((a * a + d * d - b * b) / (2.0 * a * d)).clamp(-1.0, 1.0)
    } else {
        1.0
    };
    // Heron's form: exactly 0 at both ends of the reach, where
    // √(1 − cos²) would turn rounding into a crooked "straight" limb.
    let area16 = (a + b + d) * (-a + b + d) * (a - b + d) * (a + b - d);
    let sin_a = if a * d > 1e-12 {
        (area16.max(0.0).sqrt() / (2.0 * a * d)).min(1.0)
    } else {
        0.0
    };
    let mid = root + dir * (a * cos_a) + side * (a * sin_a);
    let end = root + dir * d;
    TwoBone { mid, end, reached }
}

/// A unit vector perpendicular to `v` (any, stable).
#[must_use]
pub fn any_perpendicular(v: DVec3) -> DVec3 {
    let v = v.try_normalize().unwrap_or(DVec3::Y);
    let other = if v.x.abs() < 0.9 { DVec3::X } else { DVec3::Z };
    v.cross(other).normalize()
}

/// The rotation carrying direction `from` onto `to` while carrying the
/// plane of (`from`, `from_side`) onto the plane of (`to`, `to_side`): the
/// world rotation of a bone whose rest direction is `from`, with no twist
/// beyond what the bend plane asks.
#[must_use]
pub fn aim(from: DVec3, from_side: DVec3, to: DVec3, to_side: DVec3) -> DQuat {
    let frame = |d: DVec3, s: DVec3| {
        let d = d.try_normalize().unwrap_or(DVec3::Y);
        let mut s = s - d * s.dot(d);
        if s.length_squared() < 1e-18 {
            s = any_perpendicular(d);
        }
        let s = s.normalize();
        DMat3::from_cols(d, s, d.cross(s))
    };
    let q =
        DQuat::from_mat3(&frame(to, to_side)) * DQuat::from_mat3(&frame(from, from_side)).inverse();
    q.normalize()
}

/// World rotations (from rest) of the two bones of a solved chain: the upper
/// carries `rest_mid − rest_root` onto `mid − root`, the lower carries
/// `rest_end − rest_mid` onto `end − mid`; both carry the rest bend plane's
/// normal (root→end × `rest_pole`) onto the solved one (root→target ×
/// `pole`), so the middle joint turns as a hinge and neither bone twists
/// however far it swings.
#[must_use]
pub fn bone_rotations(
    rest: [DVec3; 3],
    rest_pole: DVec3,
    solved: &TwoBone,
    root: DVec3,
    pole: DVec3,
) -> (DQuat, DQuat) {
    let normal = |axis: DVec3, pole: DVec3| {
        axis.cross(pole)
            .try_normalize()
            .unwrap_or_else(|| any_perpendicular(axis))
    };
    let n_rest = normal(rest[2] - rest[0], rest_pole);
    let n_new = normal(solved.end - root, pole);
    let (ru, rl) = (rest[1] - rest[0], rest[2] - rest[1]);
    let (u, l) = (solved.mid - root, solved.end - solved.mid);
    (aim(ru, n_rest, u, n_new), aim(rl, n_rest, l, n_new))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn fk3(root: DVec3, rest: [DVec3; 3], q: (DQuat, DQuat)) -> DVec3 {
        root + q.0 * (rest[1] - rest[0]) + q.1 * (rest[2] - rest[1])
    }

    proptest! {
        #[test]
        fn sagittal_fk_lands_on_reachable_targets(
            ab in 0.2f64..0.6, bc in 0.2f64..0.6, f in 0.0f64..1.0, ang in -1.5f64..1.5,
        ) {
            let (lo, hi) = ((ab - bc).abs() + 1e-4, ab + bc - 1e-4);
            let d = lo + f * (hi - lo);
            let (z, y) = (d * ang.sin(), -d * ang.cos());
            let s = leg_sagittal(z, y, ab, bc);
            prop_assert!(s.reached);
            let (_, c) = leg_sagittal_fk(&s, ab, bc);
            prop_assert!((c.0 - z).hypot(c.1 - y) < 1e-6, "{c:?} vs {z},{y}");
            prop_assert!(s.knee >= 0.0);
            // The foot stays level: hip − knee + ankle = 0.
            prop_assert!((s.hip - s.knee + s.ankle).abs() < 1e-12);
        }

        #[test]
        fn three_d_fk_lands_on_reachable_targets(
            a in 0.1f64..0.6, b in 0.1f64..0.6, f in 0.0f64..1.0,
            dir in prop::array::uniform3(-1.0f64..1.0), pole in prop::array::uniform3(-1.0f64..1.0),
            root in prop::array::uniform3(-2.0f64..2.0),
        ) {
            let dir = DVec3::from_array(dir);
            let pole = DVec3::from_array(pole);
            prop_assume!(dir.length() > 0.1 && pole.cross(dir).length() > 0.05 * pole.length().max(1e-9));
            let root = DVec3::from_array(root);
            let (lo, hi) = ((a - b).abs() + 1e-4, a + b - 1e-4);
            let target = root + dir.normalize() * (lo + f * (hi - lo));
            let s = two_bone(root, a, b, target, pole);
            prop_assert!(s.reached);
            prop_assert!((s.end - target).length() < 1e-9);
            prop_assert!(((s.mid - root).length() - a).abs() < 1e-9);
            prop_assert!(((s.end - s.mid).length() - b).abs() < 1e-9);
            // The knee bends toward the pole.
            let axis = (target - root).normalize();
            let off = (s.mid - root) - axis * (s.mid - root).dot(axis);
            prop_assert!(off.dot(pole) >= -1e-9);
            // FK of the bone rotations (from a straight rest limb) lands too.
            let rest = [DVec3::ZERO, DVec3::new(0.0, -a, 0.0), DVec3::new(0.0, -a - b, 0.0)];
            let q = bone_rotations(rest, DVec3::Z, &s, root, pole);
            let end = fk3(root, rest, q);
            prop_assert!((end - target).length() < 1e-6, "{end} vs {target}");
        }

        #[test]
        fn unreachable_targets_give_the_straightest_pose(
            a in 0.1f64..0.6, b in 0.1f64..0.6, far in 1.01f64..3.0,
            dir in prop::array::uniform3(-1.0f64..1.0),
        ) {
            let dir = DVec3::from_array(dir);
            prop_assume!(dir.length() > 0.1);
            let dir = dir.normalize();
            let s = two_bone(DVec3::ZERO, a, b, dir * (a + b) * far, DVec3::Z);
            prop_assert!(!s.reached);
            prop_assert!((s.end - dir * (a + b)).length() < 1e-9);
            prop_assert!((s.mid - dir * a).length() < 1e-9);
            let p = leg_sagittal(dir.z * (a + b) * far, -(a + b) * far, a, b);
            prop_assert!(!p.reached);
            prop_assert!(p.knee.abs() < 1e-6);
            prop_assert!(p.hip.is_finite() && p.ankle.is_finite());
        }

        #[test]
        fn paper_and_3d_solver_agree_in_the_sagittal_plane(
            ab in 0.2f64..0.6, bc in 0.2f64..0.6, f in 0.0f64..1.0, ang in -1.2f64..1.2,
        ) {
            let (lo, hi) = ((ab - bc).abs() + 1e-4, ab + bc - 1e-4);
            let d = lo + f * (hi - lo);
            let (z, y) = (d * ang.sin(), -d * ang.cos());
            let p = leg_sagittal(z, y, ab, bc);
            let (knee, _) = leg_sagittal_fk(&p, ab, bc);
            // Knees bend forward (+Z); the sagittal plane is x = 0.
            let s = two_bone(DVec3::ZERO, ab, bc, DVec3::new(0.0, y, z), DVec3::Z);
            prop_assert!(s.mid.x.abs() < 1e-12);
            prop_assert!((s.mid.z - knee.0).abs() < 1e-9 && (s.mid.y - knee.1).abs() < 1e-9,
                "3D knee {} vs paper {knee:?}", s.mid);
        }
    }

    #[test]
    fn too_near_folds_and_degenerate_input_stays_finite() {
        let s = two_bone(DVec3::ZERO, 0.5, 0.3, DVec3::new(0.0, -0.1, 0.0), DVec3::Z);
        assert!(!s.reached);
        assert!((s.end.length() - 0.2).abs() < 1e-9);
        let s = two_bone(DVec3::ZERO, 0.4, 0.4, DVec3::ZERO, DVec3::ZERO);
        assert!(s.mid.is_finite() && s.end.is_finite());
        let p = leg_sagittal(0.0, 0.0, 0.4, 0.4);
        assert!(p.hip.is_finite() && p.knee.is_finite());
        // Bones of zero length (a degenerate avatar file).
        for (a, b) in [(0.0, 0.4), (0.4, 0.0), (0.0, 0.0)] {
            let s = two_bone(DVec3::ZERO, a, b, DVec3::new(0.1, -0.3, 0.2), DVec3::Z);
            assert!(s.mid.is_finite() && s.end.is_finite(), "{a} {b}: {s:?}");
            let p = leg_sagittal(0.2, -0.3, a, b);
            assert!(
                p.hip.is_finite() && p.knee.is_finite() && p.ankle.is_finite(),
                "{a} {b}: {p:?}"
            );
            let q = bone_rotations(
                [
                    DVec3::ZERO,
                    DVec3::new(0.0, -a, 0.0),
                    DVec3::new(0.0, -a - b, 0.0),
                ],
                DVec3::Z,
                &s,
                DVec3::ZERO,
                DVec3::Z,
            );
            assert!(q.0.is_finite() && q.1.is_finite(), "{a} {b}");
        }
        // Straight down, straight leg.
        let p = leg_sagittal(0.0, -0.8, 0.4, 0.4);
        assert!(p.reached && p.hip.abs() < 1e-6 && p.knee.abs() < 1e-6);
    }
}
