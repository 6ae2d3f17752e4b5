//! Reading a humanoid's skeleton from the scene graph: the first humanoid,
//! its joints, sites and viewpoints at rest (in the humanoid's own frame),
//! and the standard name each joint is taken as.
//!
//! Every Joint, Site, Segment and Transform between the Humanoid and a
//! joint places it by the full VRML97 / X3D composition (T·C·R·SR·S·SR⁻¹·C⁻¹
//! down the tree), so a file may place its joints by `center`, by
//! `translation`, or both. A Joint's `rotation` is composed too, unless the
//! walk is told to read the rest pose without joint rotations (a posed
//! file; the caller decides which).

use std::collections::{HashMap, HashSet};

use glam::{DAffine3, Vec3};

use super::LoadError;
use super::View;
use super::names::{self, normalise, side_of, swap_side};
use super::scene::{Node, NodeRef, Protos, Scene};

/// More joints and sites than this is not a human skeleton.
pub const MAX_JOINTS: usize = 4096;

pub(super) fn kind_base(kind: &str) -> &str {
    kind.strip_prefix("HAnim").unwrap_or(kind)
}

pub(super) struct RawJoint {
    pub(super) name: Option<String>,
    pub(super) def: Option<String>,
    pub(super) parent: Option<usize>,
    pub(super) pos: Vec3,
    pub(super) line: u32,
    /// The node, to find the joint again from the scene graph.
    pub(super) node: NodeRef,
    /// Its frame at rest (the composed transforms, with or without the
    /// joints' rotations as the walk was told): what carries its geometry
    /// and moves the skin it weights.
    pub(super) frame: DAffine3,
}

pub(super) struct RawSite {
    pub(super) name: String,
    pub(super) def: Option<String>,
    pub(super) joint: Option<usize>,
    pub(super) pos: Vec3,
}

pub(super) struct Walk<'a> {
    pub(super) protos: &'a Protos,
    pub(super) joints: Vec<RawJoint>,
    pub(super) sites: Vec<RawSite>,
    pub(super) views: Vec<View>,
    pub(super) visited: HashSet<*const Node>,
    /// The rotated joints, by name.
    pub(super) posed: Vec<String>,
    pub(super) placeholders: usize,
    /// Whether a Joint's `rotation` is composed into its children's frame.
    rotations: bool,
}

/// Kinds other than Joint whose transform fields place their children.
pub(super) fn places_children(kind: &str) -> bool {
    matches!(kind, "Transform" | "Site" | "Segment")
}

impl Walk<'_> {
    fn count(&self) -> Result<(), LoadError> {
        if self.joints.len() + self.sites.len() > MAX_JOINTS {
            return Err(LoadError::TooManyJoints { limit: MAX_JOINTS });
        }
        Ok(())
    }

    fn walk(
        &mut self,
        n: &NodeRef,
        frame: DAffine3,
        joint: Option<usize>,
    ) -> Result<(), LoadError> {
        // A node reached twice through USE is read once: that keeps the walk
        // linear however the file shares nodes.
        if !self.visited.insert(std::rc::Rc::as_ptr(n)) {
            return Ok(());
        }
        let p = self.protos;
        match kind_base(&n.kind) {
            "Joint" => {
                if n.is_empty() {
                    self.placeholders += 1;
                    return Ok(());
                }
                let t = n.vec3(p, "translation")?.unwrap_or(Vec3::ZERO);
                let c = n.vec3(p, "center")?.unwrap_or(Vec3::ZERO);
                if let Some(s) = n.vec3(p, "scale")?
                    && s.abs().min_element() < 1e-6
                {
                    return Err(LoadError::BadValue {
                        field: format!("{}.scale", n.kind),
                        line: n.line,
                        message: format!(
                            "({} {} {}) has a zero component, which collapses the joints below                              it to a plane; give every axis a non-zero scale (1 1 1 for none)",
                            s.x, s.y, s.z
                        ),
                    });
                }
                // The joint itself is at its parent's frame's T + C; its
                // children are placed by its whole transform.
                let pos = frame.transform_point3((t + c).as_dvec3()).as_vec3();
                let jframe = frame * n.transform64(p, self.rotations)?;
                let name = n.string(p, "name").filter(|s| !s.trim().is_empty());
                if let Some(r) = n.rotation(p, "rotation")?
                    && 2.0 * r.w.abs().min(1.0).acos() > 1e-3
                {
                    self.posed
                        .push(name.clone().or(n.def.clone()).unwrap_or_default());
                }
                self.joints.push(RawJoint {
                    name,
                    def: n.def.clone(),
                    parent: joint,
                    pos,
                    line: n.line,
                    node: n.clone(),
                    frame: jframe,
                });
                self.count()?;
                let me = Some(self.joints.len() - 1);
                for (_, c) in n.all_children() {
                    self.walk(c, jframe, me)?;
                }
            }
            "Site" => {
                // A site is the origin of its own frame.
                let sframe = frame * n.transform64(p, true)?;
                let name = n
                    .string(p, "name")
                    .filter(|s| !s.trim().is_empty())
                    .or(n.def.clone())
                    .unwrap_or_default();
                self.sites.push(RawSite {
                    name,
                    def: n.def.clone(),
                    joint,
                    pos: sframe.translation.as_vec3(),
                });
                self.count()?;
                for (_, c) in n.all_children() {
                    self.walk(c, sframe, joint)?;
                }
            }
            "Viewpoint" => {
                let pos = n.vec3(p, "position")?.unwrap_or(Vec3::new(0.0, 0.0, 10.0));
                self.views.push(View {
                    def: n.def.clone(),
                    description: n.string(p, "description").unwrap_or_default(),
                    rest: frame.transform_point3(pos.as_dvec3()).as_vec3(),
                });
            }
            // Another humanoid inside this one, or morph targets: not ours.
            "Humanoid" | "Displacer" => {}
            kind => {
                let f = if places_children(kind) {
                    frame * n.transform64(p, true)?
                } else {
                    frame
                };
                for (_, c) in n.all_children() {
                    self.walk(c, f, joint)?;
                }
            }
        }
        Ok(())
    }
}

/// What a first look through the whole file finds.
pub(super) struct Found {
    /// The first humanoid in document order.
    pub humanoid: Option<NodeRef>,
    /// How many humanoids there are.
    pub humanoids: usize,
    /// Empty placeholder `Joint {}` nodes anywhere.
    pub placeholders: usize,
}

pub(super) fn find_humanoid(scene: &Scene) -> Found {
    let mut seen = HashSet::new();
    let mut stack: Vec<NodeRef> = scene.roots.iter().rev().cloned().collect();
    let mut found = None;
    let mut humanoids = 0;
    let mut empty = 0;
    while let Some(n) = stack.pop() {
        if !seen.insert(std::rc::Rc::as_ptr(&n)) {
            continue;
        }
        match kind_base(&n.kind) {
            "Humanoid" => {
                humanoids += 1;
                if found.is_none() {
                    found = Some(n.clone());
                }
            }
            "Joint" if n.is_empty() => empty += 1,
            _ => {}
        }
        let kids: Vec<NodeRef> = n.all_children().map(|(_, c)| c.clone()).collect();
        stack.extend(kids.into_iter().rev());
    }
    Found {
        humanoid: found,
        humanoids,
        placeholders: empty,
    }
}

/// Walks the humanoid `h` into joints, sites and viewpoints, composing the
/// joints' rotations when `rotations` is true.
pub(super) fn read<'a>(
    protos: &'a Protos,
    h: &NodeRef,
    rotations: bool,
) -> Result<Walk<'a>, LoadError> {
    let p = protos;
    let mut w = Walk {
        protos: p,
        joints: Vec::new(),
        sites: Vec::new(),
        views: Vec::new(),
        visited: HashSet::new(),
        posed: Vec::new(),
        placeholders: 0,
        rotations,
    };
    w.visited.insert(std::rc::Rc::as_ptr(h));
    // The skeleton first (H-Anim 1 `humanoidBody`, H-Anim 2 `skeleton`, X3D
    // children), then the lists, whose entries are mostly USEs of the
    // skeleton's nodes; a joint only listed there becomes a root.
    for field in [
        "humanoidBody",
        "skeleton",
        "children",
        "viewpoints",
        "sites",
        "joints",
        "segments",
    ] {
        for c in h.nodes(p, field) {
            w.walk(c, DAffine3::IDENTITY, None)?;
        }
    }
    Ok(w)
}

/// What each joint is taken as, and how the file names it.
pub(super) struct Roles {
    /// Normalised standard name (or the file's own), per joint.
    pub roles: Vec<String>,
    /// The file's name, with its DEF where that says something else.
    pub file_names: Vec<String>,
    /// The first joint of each role.
    pub by_role: HashMap<String, usize>,
    /// The joints whose names are not H-Anim's (they serve a part only
    /// when found by their place, as a hand tip may be).
    pub nonstandard: Vec<usize>,
}

/// Names each joint, trusting the tree where a name contradicts it.
pub(super) fn roles(joints: &[RawJoint], warnings: &mut Vec<String>) -> Roles {
    // Names → roles, trusting the tree where a name contradicts it.
    let mut roles: Vec<String> = Vec::with_capacity(joints.len());
    let mut file_names: Vec<String> = Vec::with_capacity(joints.len());
    for j in joints {
        let from_name = j.name.as_deref().map(normalise);
        let from_def = j.def.as_deref().map(normalise);
        let role = match (&from_name, &from_def) {
            (Some(n), _) if names::is_standard(n) => n.clone(),
            (_, Some(d)) if names::is_standard(d) => d.clone(),
            (Some(n), _) => n.clone(),
            (None, Some(d)) => d.clone(),
            (None, None) => format!("joint_line_{}", j.line),
        };
        let mut shown = j
            .name
            .clone()
            .or(j.def.clone())
            .unwrap_or_else(|| role.clone());
        if let (Some(n), Some(d)) = (&from_name, &from_def)
            && n != d
            && j.name.is_some()
        {
            shown = format!("{shown} (DEF {})", j.def.clone().unwrap_or_default());
        }
        file_names.push(shown);
        roles.push(role);
    }
    for i in 0..joints.len() {
        let Some(mine) = side_of(&roles[i]) else {
            continue;
        };
        let mut a = joints[i].parent;
        while let Some(k) = a {
            if let Some(theirs) = side_of(&roles[k]) {
                if theirs != mine {
                    let fixed = swap_side(&roles[i]);
                    warnings.push(format!(
                        "joint {}(line {}) is named {:?} but sits under {} ({:?}): taken as {}, \
                         trusting the tree",
                        joints[i]
                            .def
                            .as_ref()
                            .map(|d| format!("DEF {d} "))
                            .unwrap_or_default(),
                        joints[i].line,
                        joints[i]
                            .name
                            .clone()
                            .unwrap_or_else(|| file_names[i].clone()),
                        roles[k],
                        file_names[k],
                        fixed
                    ));
                    roles[i] = fixed;
                }
                break;
            }
            a = joints[k].parent;
        }
    }
    let mut by_role: HashMap<String, usize> = HashMap::new();
    let mut nonstandard = Vec::new();
    for (i, r) in roles.iter().enumerate() {
        if let Some(&first) = by_role.get(r) {
            warnings.push(format!(
                "two joints are taken as {r} (lines {} and {}): the first serves",
                joints[first].line, joints[i].line
            ));
        } else {
            by_role.insert(r.clone(), i);
        }
        if !names::is_standard(r) {
            nonstandard.push(i);
        }
    }
    Roles {
        roles,
        file_names,
        by_role,
        nonstandard,
    }
}
