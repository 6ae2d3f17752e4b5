//! H-Anim joint names: the standard names of H-Anim 1.x and 2.0, how a
//! file's name is normalised to one, which names serve each [`Part`], and
//! the levels of articulation.
//!
//! Files write `l_knee`, `hanim_l_knee`, `HumanoidRoot` or `humanoid_root`,
//! and H-Anim 2 gives some joints anatomical names (`l_talocrural` is the
//! ankle, `l_radiocarpal` the wrist); all of these are accepted.

use std::collections::HashSet;
use std::sync::OnceLock;

use crate::body::Part;

fn sided(out: &mut Vec<String>, base: &[&str]) {
    for s in ["l_", "r_"] {
        for b in base {
            out.push(format!("{s}{b}"));
        }
    }
}

fn known() -> &'static HashSet<String> {
    static KNOWN: OnceLock<HashSet<String>> = OnceLock::new();
    KNOWN.get_or_init(|| {
        let mut v: Vec<String> = [
            "humanoid_root",
            "sacroiliac",
            "skullbase",
            "temporomandibular",
        ]
        .iter()
        .map(|s| (*s).to_string())
        .collect();
        for i in 1..=5 {
            v.push(format!("vl{i}"));
        }
        for i in 1..=12 {
            v.push(format!("vt{i}"));
        }
        for i in 1..=7 {
            v.push(format!("vc{i}"));
        }
        // H-Anim 1.x.
        sided(
            &mut v,
            &[
                "hip",
                "knee",
                "ankle",
                "subtalar",
                "midtarsal",
                "metatarsal",
                "sternoclavicular",
                "acromioclavicular",
                "shoulder",
                "elbow",
                "wrist",
                "eyelid_joint",
                "eyeball_joint",
                "eyebrow_joint",
                "eyeball",
                "eyelid",
                "eyebrow",
            ],
        );
        let mut fingers = Vec::new();
        for f in ["thumb1", "thumb2", "thumb3"] {
            fingers.push(f.to_string());
        }
        for f in ["index", "middle", "ring", "pinky"] {
            for i in 0..=3 {
                fingers.push(format!("{f}{i}"));
            }
        }
        // H-Anim 2.0 (ISO/IEC 19774-1:2019) anatomical names.
        for n in [
            "talocrural",
            "talocalcaneonavicular",
            "transversetarsal",
            "radiocarpal",
        ] {
            fingers.push(n.to_string());
        }
        for i in 1..=5 {
            for n in [
                "tarsometatarsal",
                "metatarsophalangeal",
                "carpometacarpal",
                "metacarpophalangeal",
            ] {
                fingers.push(format!("{n}_{i}"));
            }
        }
        for i in 1..=3 {
            fingers.push(format!("cuneonavicular_{i}"));
        }
        for i in 2..=5 {
            for n in [
                "tarsal_proximal_interphalangeal",
                "tarsal_middle_interphalangeal",
                "tarsal_distal_interphalangeal",
                "carpal_proximal_interphalangeal",
                "carpal_distal_interphalangeal",
            ] {
                fingers.push(format!("{n}_{i}"));
            }
        }
        for n in [
            "tarsal_interphalangeal_1",
            "carpal_interphalangeal_1",
            "midcarpal_1",
            "midcarpal_2",
            "midcarpal_3",
            "midcarpal_4_5",
        ] {
            fingers.push(n.to_string());
        }
        let f: Vec<&str> = fingers.iter().map(String::as_str).collect();
        sided(&mut v, &f);
        v.into_iter().collect()
    })
}

/// True for a standard H-Anim joint name (normalised).
#[must_use]
pub fn is_standard(name: &str) -> bool {
    known().contains(name)
}

/// A file's joint or site name in our canonical spelling: lower case,
/// without the `hanim_` prefix, `HumanoidRoot` as `humanoid_root`; a
/// model's own prefix (`Joe_l_hip`) is dropped when what follows is a
/// standard joint name.
#[must_use]
pub fn normalise(raw: &str) -> String {
    let mut n = raw.trim().to_ascii_lowercase();
    if let Some(rest) = n.strip_prefix("hanim_") {
        n = rest.to_string();
    }
    if n == "humanoidroot" {
        n = "humanoid_root".into();
    }
    if !is_standard(&n) {
        let mut rest = n.as_str();
        while let Some(i) = rest.find('_') {
            rest = &rest[i + 1..];
            if is_standard(rest) {
                return rest.to_string();
            }
        }
    }
    n
}

/// The side a normalised name belongs to: `Some(true)` for left.
#[must_use]
pub fn side_of(name: &str) -> Option<bool> {
    if name.starts_with("l_") {
        Some(true)
    } else if name.starts_with("r_") {
        Some(false)
    } else {
        None
    }
}

/// The same name on the other side.
#[must_use]
pub fn swap_side(name: &str) -> String {
    match side_of(name) {
        Some(true) => format!("r_{}", &name[2..]),
        Some(false) => format!("l_{}", &name[2..]),
        None => name.to_string(),
    }
}

/// The joint names that serve a part, most preferred first (for a sided
/// part, the left names; swap for the right). Where the spine has several
/// joints in a region, the lowest one present serves: the back bends from
/// the bottom of each region.
#[must_use]
pub fn candidates(part: Part) -> Vec<String> {
    use Part::*;
    let left = |v: &[&str]| v.iter().map(|s| (*s).to_string()).collect::<Vec<_>>();
    let (names, right): (Vec<String>, bool) = match part {
        Pelvis => (left(&["sacroiliac", "humanoid_root"]), false),
        LowerBack => ((1..=5).rev().map(|i| format!("vl{i}")).collect(), false),
        UpperBack => ((1..=12).rev().map(|i| format!("vt{i}")).collect(), false),
        Neck => ((1..=7).rev().map(|i| format!("vc{i}")).collect(), false),
        Head => (left(&["skullbase"]), false),
        LHip | RHip => (left(&["l_hip"]), part == RHip),
        LKnee | RKnee => (left(&["l_knee"]), part == RKnee),
        LAnkle | RAnkle => (left(&["l_ankle", "l_talocrural"]), part == RAnkle),
        LToes | RToes => (
            left(&[
                "l_metatarsal",
                "l_metatarsophalangeal_2",
                "l_metatarsophalangeal_1",
                "l_metatarsophalangeal_3",
                "l_midtarsal",
                "l_tarsometatarsal_2",
                "l_transversetarsal",
                "l_cuneonavicular_2",
            ]),
            part == RToes,
        ),
        LShoulder | RShoulder => (left(&["l_shoulder"]), part == RShoulder),
        LElbow | RElbow => (left(&["l_elbow"]), part == RElbow),
        LWrist | RWrist => (left(&["l_wrist", "l_radiocarpal"]), part == RWrist),
        LHandTip | RHandTip => (
            left(&[
                "l_hand_tip",
                // H-Anim 2 landmark: the tip of the middle finger.
                "l_dactylion_pt",
                "l_dactylion",
                "l_middle_distal_tip",
                "l_index_distal_tip",
                "l_middle3",
                "l_carpal_distal_interphalangeal_3",
                "l_index3",
                "l_carpal_distal_interphalangeal_2",
                "l_middle2",
                "l_carpal_proximal_interphalangeal_3",
            ]),
            part == RHandTip,
        ),
    };
    if right {
        names.iter().map(|n| swap_side(n)).collect()
    } else {
        names
    }
}

/// Alternatives that satisfy one requirement of a level of articulation.
type Req = Vec<String>;

fn reqs_sided(out: &mut Vec<Req>, alts: &[&str]) {
    for s in ["l_", "r_"] {
        out.push(alts.iter().map(|a| format!("{s}{a}")).collect());
    }
}

/// The joints each level of articulation requires, after H-Anim 1.1 Annex
/// A with the H-Anim 2 names as alternatives. The face joints (eyelids,
/// eyebrows, jaw) are not required, as common checkers treat them.
#[must_use]
pub fn loa_requirements(level: u8) -> Vec<Req> {
    let one = |s: &str| vec![s.to_string()];
    let mut r: Vec<Req> = Vec::new();
    if level == 0 {
        return vec![one("humanoid_root")];
    }
    r.extend(["humanoid_root", "sacroiliac", "vl5", "vc4", "skullbase"].map(one));
    reqs_sided(&mut r, &["hip"]);
    reqs_sided(&mut r, &["knee"]);
    reqs_sided(&mut r, &["ankle", "talocrural"]);
    reqs_sided(&mut r, &["shoulder"]);
    reqs_sided(&mut r, &["elbow"]);
    reqs_sided(&mut r, &["wrist", "radiocarpal"]);
    if level == 1 {
        return r;
    }
    r.extend(["vl3", "vl1", "vt10", "vt6", "vt1", "vc7", "vc2"].map(one));
    reqs_sided(&mut r, &["subtalar", "talocalcaneonavicular"]);
    reqs_sided(&mut r, &["midtarsal", "transversetarsal"]);
    reqs_sided(&mut r, &["metatarsal", "metatarsophalangeal_2"]);
    reqs_sided(&mut r, &["sternoclavicular"]);
    reqs_sided(&mut r, &["acromioclavicular"]);
    let h2 = |f: &str, i: u8| -> String {
        let ray = match f {
            "thumb" => 1,
            "index" => 2,
            "middle" => 3,
            "ring" => 4,
            _ => 5,
        };
        match (f, i) {
            ("thumb", 1) => "carpometacarpal_1".into(),
            ("thumb", 2) => "metacarpophalangeal_1".into(),
            ("thumb", _) => "carpal_interphalangeal_1".into(),
            (_, 0) => format!("carpometacarpal_{ray}"),
            (_, 1) => format!("metacarpophalangeal_{ray}"),
            (_, 2) => format!("carpal_proximal_interphalangeal_{ray}"),
            _ => format!("carpal_distal_interphalangeal_{ray}"),
        }
    };
    for f in ["thumb", "index", "middle", "ring", "pinky"] {
        for i in 1..=3 {
            let a = format!("{f}{i}");
            let b = h2(f, i);
            reqs_sided(&mut r, &[a.as_str(), b.as_str()]);
        }
    }
    if level == 2 {
        return r;
    }
    r.extend(["vl4", "vl2"].map(one));
    r.extend([12, 11, 9, 8, 7, 5, 4, 3, 2].map(|i| one(&format!("vt{i}"))));
    r.extend([6, 5, 3, 1].map(|i| one(&format!("vc{i}"))));
    for f in ["index", "middle", "ring", "pinky"] {
        let a = format!("{f}0");
        let b = h2(f, 0);
        reqs_sided(&mut r, &[a.as_str(), b.as_str()]);
    }
    reqs_sided(&mut r, &["eyeball_joint", "eyeball"]);
    r
}

/// The highest level of articulation whose joints are all present, and
/// what the next level lacks (its first alternative names).
#[must_use]
pub fn level_of_articulation(present: &HashSet<String>) -> (Option<u8>, Vec<String>) {
    let mut best = None;
    for level in 0..=3u8 {
        let missing: Vec<String> = loa_requirements(level)
            .into_iter()
            .filter(|alts| !alts.iter().any(|a| present.contains(a)))
            .map(|alts| alts.join(" or "))
            .collect();
        if missing.is_empty() {
            best = Some(level);
        } else {
            return (best, missing);
        }
    }
    (best, Vec::new())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_normalise() {
        assert_eq!(normalise("hanim_l_knee"), "l_knee");
        assert_eq!(normalise("HumanoidRoot"), "humanoid_root");
        assert_eq!(normalise("Joe_l_hip"), "l_hip");
        assert_eq!(normalise("l_talocrural"), "l_talocrural");
        assert_eq!(normalise("belt_buckle"), "belt_buckle");
        assert!(is_standard("r_metacarpophalangeal_3"));
        assert_eq!(swap_side("l_knee"), "r_knee");
        assert_eq!(candidates(Part::RAnkle), vec!["r_ankle", "r_talocrural"]);
    }

    #[test]
    fn levels_count_as_the_spec_does() {
        assert_eq!(loa_requirements(1).len(), 17);
        let lo1: HashSet<String> = loa_requirements(1)
            .into_iter()
            .map(|a| a[0].clone())
            .collect();
        assert_eq!(level_of_articulation(&lo1).0, Some(1));
        let all: HashSet<String> = loa_requirements(3)
            .into_iter()
            .map(|a| a[1.min(a.len() - 1)].clone())
            .collect();
        assert_eq!(level_of_articulation(&all).0, Some(3));
        // Joe's 89 joints are LOA 3 (H-Anim 1.1 counts 89 there, less the face joints it lacks).
        assert_eq!(loa_requirements(3).len(), 89);
    }
}
