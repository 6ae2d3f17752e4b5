//! Which glTF node is which humanoid bone, in VRM 1.0's bone names: from a
//! VRM 1.0 (`VRMC_vrm`) or 0.x (`VRM`) humanoid, else from the nodes'
//! names (Mixamo, Blender rigify, CMU-style, Unreal-style), else from the
//! skeleton's shape. Pure: reads the JSON and node positions it is given.

use std::collections::BTreeMap;

use glam::Vec3;

/// Bone name (VRM 1.0 spelling) → node index.
pub(super) type Bones = BTreeMap<String, usize>;

/// How the bones were found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Found {
    Vrm1,
    Vrm0,
    Names,
    Shape,
}

/// The bones walking needs.
pub(super) const WALKING: [&str; 7] = [
    "hips",
    "leftUpperLeg",
    "leftLowerLeg",
    "leftFoot",
    "rightUpperLeg",
    "rightLowerLeg",
    "rightFoot",
];

/// The VRM humanoid, if the file has one: its version and bones. A bone
/// naming a node the file lacks is dropped with a note.
pub(super) fn vrm(
    json: &serde_json::Value,
    nodes: usize,
    notes: &mut Vec<String>,
) -> Option<(Found, Bones)> {
    let ext = json.get("extensions")?;
    let mut bones = Bones::new();
    let mut put = |name: &str, node: Option<u64>| match node {
        Some(n) if (n as usize) < nodes => {
            bones.insert(name.to_string(), n as usize);
        }
        _ => notes.push(format!(
            "the VRM humanoid's bone {name:?} names no node of the file: ignored"
        )),
    };
    if let Some(h) = ext.pointer("/VRMC_vrm/humanoid/humanBones") {
        for (name, b) in h.as_object()? {
            put(name, b.get("node").and_then(serde_json::Value::as_u64));
        }
        return Some((Found::Vrm1, bones));
    }
    let list = ext.pointer("/VRM/humanoid/humanBones")?.as_array()?;
    for b in list {
        let Some(name) = b.get("bone").and_then(serde_json::Value::as_str) else {
            continue;
        };
        // VRM 0.x's thumb is proximal, intermediate, distal; 1.0's is
        // metacarpal, proximal, distal.
        let name = match name {
            "leftThumbProximal" => "leftThumbMetacarpal",
            "leftThumbIntermediate" => "leftThumbProximal",
            "rightThumbProximal" => "rightThumbMetacarpal",
            "rightThumbIntermediate" => "rightThumbProximal",
            n => n,
        };
        put(name, b.get("node").and_then(serde_json::Value::as_u64));
    }
    Some((Found::Vrm0, bones))
}

/// A node name's side and what is left of it, lower case, without a rig's
/// prefix (`mixamorig:`, `DEF-`, `ORG-`).
fn split(name: &str) -> (Option<bool>, String) {
    let mut n = name.trim().to_ascii_lowercase();
    if let Some(i) = n.rfind(':') {
        n = n[i + 1..].to_string();
    }
    for p in ["def-", "org-", "def_", "bip01_", "bip01 "] {
        if let Some(r) = n.strip_prefix(p) {
            n = r.to_string();
        }
    }
    for (pre, left) in [
        ("left", true),
        ("right", false),
        ("l_", true),
        ("r_", false),
    ] {
        if let Some(r) = n.strip_prefix(pre) {
            return (
                Some(left),
                r.trim_start_matches(['_', '.', ' ']).to_string(),
            );
        }
    }
    for (suf, left) in [
        (".left", true),
        ("_left", true),
        (".right", false),
        ("_right", false),
        (".l", true),
        ("_l", true),
        (".r", false),
        ("_r", false),
    ] {
        if let Some(r) = n.strip_suffix(suf) {
            return (Some(left), r.to_string());
        }
    }
    (None, n)
}

/// A Mixamo finger (`handindex1`…`handpinky3`, `handthumb1`…) as a VRM
/// finger bone (without side).
fn finger(b: &str) -> Option<String> {
    let rest = b.strip_prefix("hand")?;
    let (name, k) = rest.split_at(rest.len().checked_sub(1)?);
    let k: usize = k.parse().ok()?;
    let name = match name {
        "thumb" => {
            return ["ThumbMetacarpal", "ThumbProximal", "ThumbDistal"]
                .get(k.checked_sub(1)?)
                .map(|s| (*s).to_string());
        }
        "index" => "Index",
        "middle" => "Middle",
        "ring" => "Ring",
        "pinky" => "Little",
        _ => return None,
    };
    let joint = ["Proximal", "Intermediate", "Distal"].get(k.checked_sub(1)?)?;
    Some(format!("{name}{joint}"))
}

/// The sided bone a base name is (without side), if any.
fn sided(base: &str) -> Option<String> {
    let b = base.replace(['_', '.', ' '], "");
    if let Some(f) = finger(&b) {
        return Some(f);
    }
    Some(
        match b.as_str() {
            "upleg" | "thigh" | "upperleg" | "hip" => "UpperLeg",
            "leg" | "shin" | "calf" | "lowerleg" | "knee" => "LowerLeg",
            "foot" | "ankle" => "Foot",
            "toebase" | "toe" | "toes" | "ball" => "Toes",
            "shoulder" | "clavicle" => "Shoulder",
            "arm" | "upperarm" => "UpperArm",
            "forearm" | "lowerarm" | "elbow" => "LowerArm",
            "hand" | "wrist" => "Hand",
            _ => return None,
        }
        .to_string(),
    )
}

/// Bones by the nodes' names; `None` when the names give too few.
pub(super) fn by_names(names: &[Option<&str>]) -> Bones {
    let split: Vec<(Option<bool>, String)> = names
        .iter()
        .map(|n| n.map_or((None, String::new()), split))
        .collect();
    let has = |b: &str| split.iter().any(|(s, n)| s.is_none() && n == b);
    let cmu = has("lowerback");
    let rigify = has("spine.001");
    let mut bones = Bones::new();
    for (i, (side, base)) in split.iter().enumerate() {
        let bone: Option<String> = match side {
            Some(left) => {
                sided(base).map(|b| format!("{}{b}", if *left { "left" } else { "right" }))
            }
            None => match base.as_str() {
                "hips" | "pelvis" | "hip" => Some("hips".into()),
                "spine" if rigify => Some("hips".into()),
                "lowerback" => Some("spine".into()),
                "spine" if cmu => Some("chest".into()),
                "spine1" if cmu => Some("upperChest".into()),
                "spine" | "spine01" | "spine_01" | "spine.001" => Some("spine".into()),
                "spine1" | "spine02" | "spine_02" | "spine.002" | "chest" => Some("chest".into()),
                "spine2" | "spine03" | "spine_03" | "spine.003" | "upperchest" => {
                    Some("upperChest".into())
                }
                "neck" | "neck_01" | "neck01" | "spine.004" => Some("neck".into()),
                "head" | "spine.006" => Some("head".into()),
                _ => None,
            },
        };
        if let Some(b) = bone {
            bones.entry(b).or_insert(i);
        }
    }
    bones
}

/// The skeleton as a tree over `nodes` (the joints considered).
pub(super) struct Tree<'a> {
    pub pos: &'a [Vec3],
    /// Children within the joints considered, by node.
    pub kids: &'a [Vec<usize>],
    pub roots: &'a [usize],
}

impl Tree<'_> {
    /// `n` and every joint below it (without recursion: a file may hang
    /// thousands of joints in one chain).
    fn all_below(&self, n: usize) -> Vec<usize> {
        let mut v = vec![n];
        let mut k = 0;
        while k < v.len() {
            v.extend(self.kids[v[k]].iter().copied());
            k += 1;
        }
        v
    }

    /// The chain from `n` always taking the child whose subtree scores
    /// highest by `f` (of its points).
    fn chain(&self, n: usize, f: &dyn Fn(Vec3) -> f32) -> Vec<usize> {
        let mut out = vec![n];
        let mut at = n;
        while let Some(&c) = self.kids[at].iter().max_by(|a, b| {
            let s = |k: usize| {
                self.all_below(k)
                    .iter()
                    .map(|i| f(self.pos[*i]))
                    .fold(f32::MIN, f32::max)
            };
            s(**a).total_cmp(&s(**b))
        }) {
            out.push(c);
            at = c;
        }
        out
    }
}

/// Bones by the skeleton's shape (Y up): the joint with two chains down
/// and one up is the hips; the two down are the legs; up the spine to the
/// joint with two chains out to the sides (the chest): those are the arms,
/// and the one up the neck and head. Left is the side the toes (else the
/// knees) say: facing where the feet point, left is up × forward.
pub(super) fn by_shape(t: &Tree<'_>) -> Result<Bones, String> {
    let all: Vec<usize> = t.roots.iter().flat_map(|r| t.all_below(*r)).collect();
    if all.is_empty() {
        return Err("the skeleton has no joints".into());
    }
    let lo = all.iter().map(|i| t.pos[*i].y).fold(f32::MAX, f32::min);
    let hi = all.iter().map(|i| t.pos[*i].y).fold(f32::MIN, f32::max);
    let span = (hi - lo).max(1e-6);
    let low_of = |c: usize| {
        t.all_below(c)
            .iter()
            .map(|i| t.pos[*i].y)
            .fold(f32::MAX, f32::min)
    };
    let high_of = |c: usize| {
        t.all_below(c)
            .iter()
            .map(|i| t.pos[*i].y)
            .fold(f32::MIN, f32::max)
    };
    let hips = all
        .iter()
        .copied()
        .find(|&j| {
            let y = t.pos[j].y;
            let down = t.kids[j]
                .iter()
                .filter(|c| low_of(**c) < y - 0.3 * span)
                .count();
            let up = t.kids[j]
                .iter()
                .filter(|c| high_of(**c) > y + 0.2 * span)
                .count();
            down >= 2 && up >= 1
        })
        .ok_or("no joint has two chains going down (legs) and one going up (the spine)")?;
    let hy = t.pos[hips].y;
    let mut legs: Vec<usize> = t.kids[hips]
        .iter()
        .copied()
        .filter(|c| low_of(*c) < hy - 0.3 * span)
        .collect();
    legs.sort_by(|a, b| low_of(*a).total_cmp(&low_of(*b)));
    legs.truncate(2);
    let up = t.kids[hips]
        .iter()
        .copied()
        .filter(|c| !legs.contains(c))
        .max_by(|a, b| high_of(*a).total_cmp(&high_of(*b)))
        .ok_or("the hips have no chain going up")?;
    let leg_chains: Vec<Vec<usize>> = legs
        .iter()
        .map(|l| {
            let mut c = t.chain(*l, &|p| -p.y);
            // A hip joint that only steps sideways (CMU's LHipJoint).
            if c.len() >= 5 {
                let d = t.pos[c[1]] - t.pos[c[0]];
                if d.y.abs() < Vec3::new(d.x, 0.0, d.z).length() {
                    c.remove(0);
                }
            }
            c
        })
        .collect();
    if leg_chains.iter().any(|c| c.len() < 3) {
        return Err("a leg has fewer than three joints (hip, knee, ankle)".into());
    }
    // Forward: where the toes point from the ankles, else the knees' bend.
    let horiz = |v: Vec3| Vec3::new(v.x, 0.0, v.z);
    let toes: Vec3 = leg_chains
        .iter()
        .filter(|c| c.len() >= 4)
        .map(|c| horiz(t.pos[c[3]] - t.pos[c[2]]))
        .sum();
    let knees: Vec3 = leg_chains
        .iter()
        .map(|c| horiz(t.pos[c[1]] - (t.pos[c[0]] + t.pos[c[2]]) / 2.0))
        .sum();
    let fwd = if toes.length() > 1e-3 * span {
        toes.normalize()
    } else if knees.length() > 1e-3 * span {
        knees.normalize()
    } else {
        Vec3::Z
    };
    let left = Vec3::Y.cross(fwd);
    let mut bones = Bones::new();
    bones.insert("hips".into(), hips);
    let side_of = |n: usize| (t.pos[n] - t.pos[hips]).dot(left) > 0.0;
    let (l, r) = if side_of(leg_chains[0][0]) == side_of(leg_chains[1][0]) {
        return Err("both legs stand on the same side of the hips".into());
    } else if side_of(leg_chains[0][0]) {
        (&leg_chains[0], &leg_chains[1])
    } else {
        (&leg_chains[1], &leg_chains[0])
    };
    for (side, c) in [("left", l), ("right", r)] {
        for (k, b) in ["UpperLeg", "LowerLeg", "Foot", "Toes"].iter().enumerate() {
            if let Some(&n) = c.get(k) {
                bones.insert(format!("{side}{b}"), n);
            }
        }
    }
    // Up the spine to the chest: the first joint with chains out to both
    // sides.
    let out_of = |c: usize, from: usize| {
        t.all_below(c)
            .iter()
            .map(|i| (t.pos[*i] - t.pos[from]).dot(left))
            .fold(0f32, |a, x| if x.abs() > a.abs() { x } else { a })
    };
    let spine = t.chain(up, &|p| p.y);
    let mut chest = None;
    for &s in &spine {
        let outs: Vec<(usize, f32)> = t.kids[s].iter().map(|c| (*c, out_of(*c, s))).collect();
        let lside = outs
            .iter()
            .filter(|o| o.1 > 0.15 * span)
            .max_by(|a, b| a.1.total_cmp(&b.1));
        let rside = outs
            .iter()
            .filter(|o| o.1 < -0.15 * span)
            .min_by(|a, b| a.1.total_cmp(&b.1));
        if let (Some(a), Some(b)) = (lside, rside) {
            chest = Some((s, a.0, b.0));
            break;
        }
    }
    let (chest, larm, rarm) =
        chest.ok_or("no joint up the spine has chains out to both sides (arms)")?;
    let below: Vec<usize> = spine.iter().copied().take_while(|s| *s != chest).collect();
    if let Some(&s) = below.first() {
        bones.insert("spine".into(), s);
    }
    bones.insert("chest".into(), chest);
    for (side, a) in [("left", larm), ("right", rarm)] {
        let dir = if side == "left" { 1.0 } else { -1.0 };
        let c = t.chain(a, &|p| p.dot(left) * dir);
        let mut c = c.as_slice();
        if c.len() >= 4 {
            let first = (t.pos[c[1]] - t.pos[c[0]]).length();
            let second = (t.pos[c[2]] - t.pos[c[1]]).length();
            if first < 0.6 * second {
                bones.insert(format!("{side}Shoulder"), c[0]);
                c = &c[1..];
            }
        }
        if c.len() < 3 {
            return Err(format!(
                "the {side} arm has fewer than three joints (shoulder, elbow, wrist)"
            ));
        }
        for (k, b) in ["UpperArm", "LowerArm", "Hand"].iter().enumerate() {
            bones.insert(format!("{side}{b}"), c[k]);
        }
    }
    if let Some(&n) = t.kids[chest]
        .iter()
        .filter(|c| **c != larm && **c != rarm)
        .max_by(|a, b| high_of(**a).total_cmp(&high_of(**b)))
    {
        let c = t.chain(n, &|p| p.y);
        if c.len() >= 2 {
            bones.insert("neck".into(), c[0]);
            bones.insert("head".into(), c[1]);
        } else {
            bones.insert("head".into(), c[0]);
        }
    }
    Ok(bones)
}

/// The H-Anim joint name of a VRM bone.
pub(super) fn hanim_name(bone: &str) -> Option<String> {
    let (side, rest) = if let Some(r) = bone.strip_prefix("left") {
        ("l_", r)
    } else if let Some(r) = bone.strip_prefix("right") {
        ("r_", r)
    } else {
        ("", bone)
    };
    let base = match rest {
        "hips" => "sacroiliac",
        "spine" => "vl5",
        "chest" => "vt10",
        "upperChest" => "vt1",
        "neck" => "vc4",
        "head" => "skullbase",
        "jaw" => "temporomandibular",
        "Eye" => "eyeball_joint",
        "UpperLeg" => "hip",
        "LowerLeg" => "knee",
        "Foot" => "ankle",
        "Toes" => "metatarsal",
        "Shoulder" => "sternoclavicular",
        "UpperArm" => "shoulder",
        "LowerArm" => "elbow",
        "Hand" => "wrist",
        "ThumbMetacarpal" => "thumb1",
        "ThumbProximal" => "thumb2",
        "ThumbDistal" => "thumb3",
        f => {
            let (finger, rest) = ["Index", "Middle", "Ring", "Little"]
                .iter()
                .find_map(|n| f.strip_prefix(n).map(|r| (*n, r)))?;
            let k = match rest {
                "Proximal" => 1,
                "Intermediate" => 2,
                "Distal" => 3,
                _ => return None,
            };
            let finger = if finger == "Little" {
                "pinky".to_string()
            } else {
                finger.to_ascii_lowercase()
            };
            return Some(format!("{side}{finger}{k}"));
        }
    };
    Some(format!("{side}{base}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rig_names_map_to_bones() {
        let names = [
            "mixamorig:Hips",
            "mixamorig:LeftUpLeg",
            "mixamorig:LeftLeg",
            "mixamorig:LeftFoot",
            "mixamorig:RightArm",
            "mixamorig:Spine1",
            "mixamorig:LeftHandMiddle3",
            "mixamorig:RightHandThumb1",
        ];
        let b = by_names(&names.map(Some));
        assert_eq!(b["hips"], 0);
        assert_eq!(b["leftUpperLeg"], 1);
        assert_eq!(b["leftLowerLeg"], 2);
        assert_eq!(b["leftFoot"], 3);
        assert_eq!(b["rightUpperArm"], 4);
        assert_eq!(b["chest"], 5);
        assert_eq!(b["leftMiddleDistal"], 6);
        assert_eq!(b["rightThumbMetacarpal"], 7);
        let rigify = [
            "DEF-spine",
            "DEF-spine.001",
            "DEF-thigh.L",
            "DEF-shin.R",
            "DEF-upper_arm.L",
        ];
        let b = by_names(&rigify.map(Some));
        assert_eq!(b["hips"], 0);
        assert_eq!(b["spine"], 1);
        assert_eq!(b["leftUpperLeg"], 2);
        assert_eq!(b["rightLowerLeg"], 3);
        assert_eq!(b["leftUpperArm"], 4);
        let cmu = ["Hips", "LowerBack", "Spine", "LeftUpLeg"];
        let b = by_names(&cmu.map(Some));
        assert_eq!(b["spine"], 1);
        assert_eq!(b["chest"], 2);
        assert_eq!(hanim_name("leftLittleDistal").unwrap(), "l_pinky3");
        assert_eq!(hanim_name("rightUpperArm").unwrap(), "r_shoulder");
        assert_eq!(hanim_name("hips").unwrap(), "sacroiliac");
    }
}
