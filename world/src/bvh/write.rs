//! The BVH writer, and a builder for clips made in code (`anim` renders its
//! motions through it; Blender and our reader both read the result).

use std::fmt::Write as _;

use glam::{Quat, Vec3};

use super::{Channel, Clip, Joint, Units};

const ROOT_CHANNELS: [Channel; 6] = [
    Channel::Xposition,
    Channel::Yposition,
    Channel::Zposition,
    Channel::Zrotation,
    Channel::Xrotation,
    Channel::Yrotation,
];
const JOINT_CHANNELS: [Channel; 3] = [Channel::Zrotation, Channel::Xrotation, Channel::Yrotation];

/// Builds a clip in metres: a skeleton of named joints (parents first), then
/// frames of root position plus one rotation per joint (local, relative to
/// the rest pose where every rotation is the identity).
#[derive(Debug, Clone)]
pub struct ClipBuilder {
    joints: Vec<Joint>,
    frame_time: f32,
    data: Vec<f32>,
    frames: usize,
}

impl ClipBuilder {
    /// `frame_time` in seconds, positive.
    #[must_use]
    pub fn new(frame_time: f32) -> Self {
        Self {
            joints: Vec::new(),
            frame_time,
            data: Vec::new(),
            frames: 0,
        }
    }

    /// Adds a joint and returns its index. The first joint is the root and
    /// gets position channels; `parent` must be an earlier joint.
    pub fn joint(
        &mut self,
        name: &str,
        parent: Option<usize>,
        offset: Vec3,
        end_site: Option<Vec3>,
    ) -> usize {
        let root = self.joints.is_empty();
        self.joints.push(Joint {
            name: name.replace(char::is_whitespace, "_"),
            parent: if root { None } else { parent.or(Some(0)) },
            offset,
            channels: if root {
                ROOT_CHANNELS.to_vec()
            } else {
                JOINT_CHANNELS.to_vec()
            },
            channel_start: 0,
            end_site,
        });
        self.joints.len() - 1
    }

    /// Appends a frame: the root's world position and every joint's local
    /// rotation (missing ones are the identity).
    pub fn frame(&mut self, root_pos: Vec3, rotations: &[Quat]) {
        for (j, joint) in self.joints.iter().enumerate() {
            let q = rotations.get(j).copied().unwrap_or(Quat::IDENTITY);
            if j == 0 {
                self.data.extend([root_pos.x, root_pos.y, root_pos.z]);
            }
            let rot: Vec<Channel> = joint
                .channels
                .iter()
                .copied()
                .filter(|c| {
                    matches!(
                        c,
                        Channel::Xrotation | Channel::Yrotation | Channel::Zrotation
                    )
                })
                .collect();
            self.data.extend(Clip::euler_for(&rot, q));
        }
        self.frames += 1;
    }

    #[must_use]
    pub fn build(self) -> Clip {
        Clip::new(
            self.joints,
            self.frame_time,
            self.frames,
            self.data,
            Units::Metres,
        )
    }
}

impl Clip {
    /// The clip as BVH text (LF line ends, the clip's own units).
    #[must_use]
    pub fn to_bvh(&self) -> String {
        let mut s = String::from("HIERARCHY\n");
        self.write_joint(&mut s, 0, 0);
        let _ = write!(
            s,
            "MOTION\nFrames: {}\nFrame Time: {:.6}\n",
            self.frames, self.frame_time
        );
        // The file lists channels in hierarchy (depth-first) order, which
        // need not be the order joints were added in.
        let order = self.depth_first();
        let mut line = Vec::with_capacity(self.channel_count());
        for f in 0..self.frames {
            let row = self.frame_values(f);
            line.clear();
            for &j in &order {
                let joint = &self.joints[j];
                let vals = &row[joint.channel_start..joint.channel_start + joint.channels.len()];
                line.extend(vals.iter().map(|v| format!("{v:.5}")));
            }
            s.push_str(&line.join(" "));
            s.push('\n');
        }
        s
    }

    fn depth_first(&self) -> Vec<usize> {
        let mut out = Vec::with_capacity(self.joints.len());
        let mut stack = vec![0usize];
        while let Some(j) = stack.pop() {
            if j >= self.joints.len() {
                continue;
            }
            out.push(j);
            let kids: Vec<usize> = (0..self.joints.len())
                .filter(|&k| self.joints[k].parent == Some(j))
                .collect();
            stack.extend(kids.into_iter().rev());
        }
        out
    }

    fn write_joint(&self, s: &mut String, j: usize, depth: usize) {
        let Some(joint) = self.joints.get(j) else {
            return;
        };
        let pad = "\t".repeat(depth);
        let kind = if depth == 0 { "ROOT" } else { "JOINT" };
        let o = joint.offset;
        let _ = writeln!(s, "{pad}{kind} {}\n{pad}{{", joint.name);
        let _ = writeln!(s, "{pad}\tOFFSET {:.6} {:.6} {:.6}", o.x, o.y, o.z);
        let names: Vec<&str> = joint.channels.iter().map(|c| c.name()).collect();
        let _ = writeln!(
            s,
            "{pad}\tCHANNELS {} {}",
            joint.channels.len(),
            names.join(" ")
        );
        for (k, child) in self.joints.iter().enumerate() {
            if child.parent == Some(j) {
                self.write_joint(s, k, depth + 1);
            }
        }
        if let Some(e) = joint.end_site {
            let _ = writeln!(
                s,
                "{pad}\tEnd Site\n{pad}\t{{\n{pad}\t\tOFFSET {:.6} {:.6} {:.6}\n{pad}\t}}",
                e.x, e.y, e.z
            );
        }
        let _ = writeln!(s, "{pad}}}");
    }
}
