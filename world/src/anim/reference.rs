//! A body built in code with human proportions, for tests and for
//! `livingspace animate` when no avatar file is given.
//!
//! Joint heights and widths are fractions of standing height from Winter,
//! "Biomechanics and Motor Control of Human Movement" (4th ed., 2009,
//! fig. 4.1): hip 0.530, knee 0.285, ankle 0.039, shoulder 0.818, elbow
//! 0.630, wrist 0.485, fingertip 0.377, chin 0.870, eyes 0.936, foot length
//! 0.152, hip joints 0.105 apart, shoulder joints 0.20 apart.

use std::collections::BTreeMap;

use glam::Vec3;

use crate::body::{Body, EyeSource, Part};

/// A body `height` metres tall (1.0–2.5 gives a human), in the avatar frame:
/// facing +Z, +X to its left, soles on y = 0.
#[must_use]
pub fn reference_body(height: f32) -> Body {
    let h = height;
    let mut rest = BTreeMap::new();
    let mut put = |p: Part, x: f32, y: f32, z: f32| {
        rest.insert(p, Vec3::new(x, y, z) * h);
    };
    put(Part::Pelvis, 0.0, 0.565, -0.01);
    put(Part::LowerBack, 0.0, 0.62, -0.02);
    put(Part::UpperBack, 0.0, 0.72, -0.02);
    put(Part::Neck, 0.0, 0.83, -0.015);
    put(Part::Head, 0.0, 0.87, 0.0);
    for (s, x) in [(1.0f32, 0.0525f32), (-1.0, -0.0525)] {
        let left = s > 0.0;
        let [hip, knee, ankle, toes] = Part::leg(if left {
            crate::body::Side::Left
        } else {
            crate::body::Side::Right
        });
        put(hip, x, 0.530, 0.0);
        put(knee, x, 0.285, 0.005);
        put(ankle, x, 0.039, -0.005);
        put(toes, x, 0.008, 0.08);
        let [sh, el, wr, tip] = Part::arm(if left {
            crate::body::Side::Left
        } else {
            crate::body::Side::Right
        });
        put(sh, s * 0.10, 0.818, -0.01);
        put(el, s * 0.105, 0.630, -0.015);
        put(wr, s * 0.105, 0.485, 0.0);
        put(tip, s * 0.105, 0.377, 0.01);
    }
    Body {
        rest,
        served_by: BTreeMap::new(),
        eye_height: 0.936 * h,
        eye_source: EyeSource::Estimated,
        crown: None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn proportions_are_human() {
        let b = reference_body(1.75);
        let m = b.measures();
        assert!(b.missing_for_walking().is_empty());
        assert!((m.leg_length - 0.9275).abs() < 1e-4);
        assert!((0.40..0.45).contains(&m.thigh) && (0.40..0.45).contains(&m.shin));
        assert!((0.30..0.36).contains(&m.upper_arm) && (0.23..0.28).contains(&m.forearm));
        assert!(
            (1.70..1.80).contains(&m.standing_height),
            "{}",
            m.standing_height
        );
        for p in Part::ALL {
            assert!(b.has(p), "{p:?}");
        }
    }
}
