//! The body that motion works with: an H-Anim humanoid reduced to the joints
//! that matter, at rest, in metres.
//!
//! `hanim` loaders produce a [`Body`] from whatever joints a file has (the
//! spine varies wildly between files, so the parts of the back are each
//! served by whichever standard joint is present); `ik` and `anim` pose it.
//! Frame: the avatar frame — Y up, facing +Z, +X to the avatar's left, the
//! origin on the floor between the feet, soles on y = 0.

use std::collections::BTreeMap;

use glam::Vec3;
use serde::{Deserialize, Serialize};

/// A joint of the reduced body. Variant order is the canonical order (a
/// parent always comes before its children).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Part {
    /// The pelvis (H-Anim `sacroiliac`, else `humanoid_root`): the root.
    Pelvis,
    /// A lumbar joint (`vl5` … `vl1`).
    LowerBack,
    /// A thoracic joint (`vt12` … `vt1`).
    UpperBack,
    /// A cervical joint (`vc7` … `vc1`).
    Neck,
    /// `skullbase`.
    Head,
    LHip,
    LKnee,
    /// `l_ankle` (H-Anim 1) or `l_talocrural` (H-Anim 2).
    LAnkle,
    /// Ball of the foot (`l_midtarsal`, `l_metatarsophalangeal_2`, …).
    LToes,
    RHip,
    RKnee,
    RAnkle,
    RToes,
    LShoulder,
    LElbow,
    /// `l_wrist` (H-Anim 1) or `l_radiocarpal` (H-Anim 2).
    LWrist,
    /// End of the hand: a fingertip joint or site, or estimated.
    LHandTip,
    RShoulder,
    RElbow,
    RWrist,
    RHandTip,
}

/// Which side of the body a limb is on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Side {
    Left,
    Right,
}

impl Part {
    pub const ALL: [Part; 21] = [
        Part::Pelvis,
        Part::LowerBack,
        Part::UpperBack,
        Part::Neck,
        Part::Head,
        Part::LHip,
        Part::LKnee,
        Part::LAnkle,
        Part::LToes,
        Part::RHip,
        Part::RKnee,
        Part::RAnkle,
        Part::RToes,
        Part::LShoulder,
        Part::LElbow,
        Part::LWrist,
        Part::LHandTip,
        Part::RShoulder,
        Part::RElbow,
        Part::RWrist,
        Part::RHandTip,
    ];

    /// The canonical parent, whether or not a given body has it (use
    /// [`Body::parent`] for the nearest one present).
    #[must_use]
    pub fn canonical_parent(self) -> Option<Part> {
        use Part::*;
        Some(match self {
            Pelvis => return None,
            LowerBack | LHip | RHip => Pelvis,
            UpperBack => LowerBack,
            Neck | LShoulder | RShoulder => UpperBack,
            Head => Neck,
            LKnee => LHip,
            LAnkle => LKnee,
            LToes => LAnkle,
            RKnee => RHip,
            RAnkle => RKnee,
            RToes => RAnkle,
            LElbow => LShoulder,
            LWrist => LElbow,
            LHandTip => LWrist,
            RElbow => RShoulder,
            RWrist => RElbow,
            RHandTip => RWrist,
        })
    }

    /// The hip, knee, ankle and toes of one side.
    #[must_use]
    pub fn leg(side: Side) -> [Part; 4] {
        match side {
            Side::Left => [Part::LHip, Part::LKnee, Part::LAnkle, Part::LToes],
            Side::Right => [Part::RHip, Part::RKnee, Part::RAnkle, Part::RToes],
        }
    }

    /// The shoulder, elbow, wrist and hand tip of one side.
    #[must_use]
    pub fn arm(side: Side) -> [Part; 4] {
        match side {
            Side::Left => [Part::LShoulder, Part::LElbow, Part::LWrist, Part::LHandTip],
            Side::Right => [Part::RShoulder, Part::RElbow, Part::RWrist, Part::RHandTip],
        }
    }
}

/// Where the eye height came from (the paper's convention first).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EyeSource {
    /// An `eyeHeight=x` string in the Humanoid's info.
    Info,
    /// Eye viewpoints (e.g. `LeftEyeView`).
    Viewpoint,
    /// Eye sites (`l_eye_site`, …) or eye joints.
    Site,
    /// Estimated from the head joints.
    Estimated,
}

/// A humanoid at rest, reduced to [`Part`]s.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Body {
    /// Joint centres at rest, avatar frame, metres (scale applied).
    pub rest: BTreeMap<Part, Vec3>,
    /// The file's joint that serves each part (absent for estimated parts).
    pub served_by: BTreeMap<Part, String>,
    pub eye_height: f32,
    pub eye_source: EyeSource,
    /// The top of the head at rest, where the file's own geometry shows
    /// it (above the eyes): the standing height.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub crown: Option<f32>,
}

/// The lengths motion needs, metres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Measures {
    pub thigh: f32,
    pub shin: f32,
    /// Ankle to ball of the foot (or estimated).
    pub foot: f32,
    pub upper_arm: f32,
    pub forearm: f32,
    pub hand: f32,
    pub hip_width: f32,
    pub shoulder_width: f32,
    /// Hip joint height above the floor: the leg length gait scales by.
    pub leg_length: f32,
    pub standing_height: f32,
    pub eye_height: f32,
}

impl Body {
    #[must_use]
    pub fn has(&self, part: Part) -> bool {
        self.rest.contains_key(&part)
    }

    /// The nearest ancestor of `part` this body has.
    #[must_use]
    pub fn parent(&self, part: Part) -> Option<Part> {
        let mut p = part.canonical_parent();
        while let Some(q) = p {
            if self.has(q) {
                return Some(q);
            }
            p = q.canonical_parent();
        }
        None
    }

    /// The parts this body lacks for walking (hip, knee, ankle each side).
    #[must_use]
    pub fn missing_for_walking(&self) -> Vec<Part> {
        [Side::Left, Side::Right]
            .into_iter()
            .flat_map(|s| Part::leg(s)[..3].to_vec())
            .filter(|p| !self.has(*p))
            .collect()
    }

    /// The parts this body lacks for using the arm on `side`.
    #[must_use]
    pub fn missing_for_arm(&self, side: Side) -> Vec<Part> {
        Part::arm(side)[..3]
            .iter()
            .copied()
            .filter(|p| !self.has(*p))
            .collect()
    }

    fn dist(&self, a: Part, b: Part) -> Option<f32> {
        Some((*self.rest.get(&a)? - *self.rest.get(&b)?).length())
    }

    /// Mean of the two sides' lengths between two parts, where present.
    fn both(&self, l: (Part, Part), r: (Part, Part)) -> f32 {
        let xs: Vec<f32> = [self.dist(l.0, l.1), self.dist(r.0, r.1)]
            .into_iter()
            .flatten()
            .collect();
        if xs.is_empty() {
            0.0
        } else {
            xs.iter().sum::<f32>() / xs.len() as f32
        }
    }

    /// Limb lengths, widths and heights (0 for what the body lacks).
    #[must_use]
    pub fn measures(&self) -> Measures {
        use Part::*;
        let hip_y = [LHip, RHip]
            .iter()
            .filter_map(|p| self.rest.get(p).map(|v| v.y))
            .fold(0.0f32, f32::max);
        let top = self
            .rest
            .values()
            .map(|v| v.y)
            .fold(self.eye_height, f32::max);
        Measures {
            thigh: self.both((LHip, LKnee), (RHip, RKnee)),
            shin: self.both((LKnee, LAnkle), (RKnee, RAnkle)),
            foot: self.both((LAnkle, LToes), (RAnkle, RToes)),
            upper_arm: self.both((LShoulder, LElbow), (RShoulder, RElbow)),
            forearm: self.both((LElbow, LWrist), (RElbow, RWrist)),
            hand: self.both((LWrist, LHandTip), (RWrist, RHandTip)),
            hip_width: self.dist(LHip, RHip).unwrap_or(0.0),
            shoulder_width: self.dist(LShoulder, RShoulder).unwrap_or(0.0),
            leg_length: hip_y,
            // The crown the geometry shows, else about a tenth of a head
            // above the eyes.
            standing_height: match self.crown {
                Some(c) if c > self.eye_height => c.max(top),
                _ => top.max(self.eye_height * 1.07),
            },
            eye_height: self.eye_height,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parent_skips_missing_parts() {
        let mut rest = BTreeMap::new();
        rest.insert(Part::Pelvis, Vec3::new(0.0, 1.0, 0.0));
        rest.insert(Part::LShoulder, Vec3::new(0.2, 1.4, 0.0));
        rest.insert(Part::LElbow, Vec3::new(0.2, 1.1, 0.0));
        let b = Body {
            rest,
            served_by: BTreeMap::new(),
            eye_height: 1.6,
            eye_source: EyeSource::Estimated,
            crown: None,
        };
        assert_eq!(b.parent(Part::LShoulder), Some(Part::Pelvis));
        assert_eq!(b.parent(Part::LElbow), Some(Part::LShoulder));
        assert_eq!(b.missing_for_walking().len(), 6);
        assert_eq!(b.missing_for_arm(Side::Left), vec![Part::LWrist]);
        assert!((b.measures().upper_arm - 0.3).abs() < 1e-6);
        for p in Part::ALL {
            if let Some(q) = p.canonical_parent() {
                assert!(q < p, "{q:?} before {p:?}");
            }
        }
    }
}
