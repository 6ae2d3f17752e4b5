//! BVH motion capture: read (and write) Biovision Hierarchy files, and give
//! what the rest of livingspace needs from them — per frame, the world
//! positions of the joints and the root trajectory (position and facing about
//! the vertical), in metres, Y up.
//!
//! Used by the gait relation (`anim::gait`, measured on the mocap walks in
//! ../shared/data/bvh), by `livingspace animate` (which writes its motions as
//! BVH and reads them back in its tests) and by dead reckoning (issue 4),
//! which drives pilots from recorded trajectories.
//!
//! # Why our own reader
//!
//! DESIGN.md says to try the `bvh_anim` 0.4 crate first. It reads all five
//! files in ../shared/data/bvh, but it fails the rest of what we need:
//! a `Frames:` count of 4 000 000 000 panics (it allocates first and asks
//! later), `nan` motion values and `CHANNELS 60` are accepted silently, a
//! ROOT with no channels comes back with no joints at all, and it pulls in
//! lexical-core 0.4 and smallvec 0.6, both with soundness advisories. The
//! format is small; this reader bounds every count before allocating, rejects
//! non-finite numbers, and reports the line of every error.
//!
//! # Quirks handled (see ../shared/data/MANIFEST.md)
//!
//! - Any channel order, per joint; rotations compose in the order listed
//!   (`Zrotation Xrotation Yrotation` is `Rz · Rx · Ry`).
//! - Position channels on any joint replace that joint's OFFSET (as Blender
//!   reads them): Bandai gives every joint 6 channels whose positions equal
//!   its offset, and puts the trajectory on `Hips` while `joint_Root` stays
//!   at 0. The trajectory joint is the first joint whose positions move.
//! - Units: CMU units (× 0.056444 m), centimetres, inches, millimetres or
//!   metres, chosen by [`Units::Auto`] from the trajectory joint's height.
//! - CRLF and mixed line ends, a UTF-8 byte order mark.

mod parse;
mod write;

use glam::{EulerRot, Quat, Vec3};

use crate::angle::wrap_angle;

pub use parse::{MAX_BYTES, MAX_JOINTS, MAX_VALUES};
pub use write::ClipBuilder;

/// A BVH channel.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Channel {
    Xposition,
    Yposition,
    Zposition,
    Xrotation,
    Yrotation,
    Zrotation,
}

impl Channel {
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Channel::Xposition => "Xposition",
            Channel::Yposition => "Yposition",
            Channel::Zposition => "Zposition",
            Channel::Xrotation => "Xrotation",
            Channel::Yrotation => "Yrotation",
            Channel::Zrotation => "Zrotation",
        }
    }
}

/// The length unit of a file's numbers.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Units {
    /// Choose from the trajectory joint's median height (a standing pelvis is
    /// about 0.95 m above the floor).
    Auto,
    Metres,
    Centimetres,
    Millimetres,
    Inches,
    /// CMU's ASF unit: 1/0.45 inch = 0.056444 m.
    Cmu,
    /// Metres per file unit.
    Scale(f32),
}

impl Units {
    /// Metres per file unit (`None` for `Auto`).
    #[must_use]
    pub fn metres_per_unit(self) -> Option<f32> {
        Some(match self {
            Units::Auto => return None,
            Units::Metres => 1.0,
            Units::Centimetres => 0.01,
            Units::Millimetres => 0.001,
            Units::Inches => 0.0254,
            Units::Cmu => 0.0254 / 0.45,
            Units::Scale(s) => s,
        })
    }
}

/// Why a BVH file could not be read.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum BvhError {
    #[error("the file is empty")]
    Empty,
    #[error("not a BVH file: line {line} starts with `{found}`, not `HIERARCHY`")]
    NotBvh { line: usize, found: String },
    #[error("not text: invalid UTF-8 at byte {offset}")]
    NotText { offset: usize },
    #[error("the file is {bytes} bytes; at most {max} are read")]
    TooLarge { bytes: usize, max: usize },
    #[error("more than {max} joints (or nesting deeper than 256)")]
    TooManyJoints { max: usize },
    #[error("{frames} frames × {channels} channels is more than {max} values")]
    TooManyValues {
        frames: usize,
        channels: usize,
        max: usize,
    },
    #[error("the file ends at line {line} where {expected} was expected (truncated?)")]
    Truncated { line: usize, expected: String },
    #[error("line {line}: {msg}")]
    Syntax { line: usize, msg: String },
    #[error("the motion has {found} values where Frames × channels = {expected} (truncated?)")]
    MissingValues { expected: usize, found: usize },
    #[error("line {line}: more values than {frames} frames hold")]
    ExtraValues { frames: usize, line: usize },
    #[error("cannot read {path}: {msg}")]
    Io { path: String, msg: String },
}

/// One joint of the hierarchy (End Sites belong to their joint).
#[derive(Debug, Clone, PartialEq)]
pub struct Joint {
    pub name: String,
    /// Index of the parent joint; parents come before children.
    pub parent: Option<usize>,
    /// Offset from the parent, file units.
    pub offset: Vec3,
    pub channels: Vec<Channel>,
    /// Index of this joint's first channel within a frame.
    pub channel_start: usize,
    /// End Site offset from this joint, file units.
    pub end_site: Option<Vec3>,
}

/// A joint's pose in the world at one frame, metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointPose {
    pub pos_world: Vec3,
    pub rot_world: Quat,
}

/// A motion clip: skeleton plus frames.
#[derive(Debug, Clone, PartialEq)]
pub struct Clip {
    joints: Vec<Joint>,
    frame_time: f32,
    frames: usize,
    /// `frames × channels` values, file units and degrees.
    data: Vec<f32>,
    metres_per_unit: f32,
    /// Metres per unit of the OFFSETs, when a file's skeleton disagrees with
    /// its own positions (see [`Clip::warnings`]); else `metres_per_unit`.
    offset_metres_per_unit: f32,
    trajectory_joint: usize,
    hips: Option<(usize, usize)>,
    warnings: Vec<String>,
}

impl Clip {
    /// Reads a BVH file from memory.
    ///
    /// # Errors
    ///
    /// A [`BvhError`] naming the line, for anything that is not a complete,
    /// finite, bounded BVH file.
    pub fn parse(bytes: &[u8], units: Units) -> Result<Clip, BvhError> {
        parse::parse(bytes, units)
    }

    /// Reads a BVH file from disk (the one I/O this crate allows itself).
    ///
    /// # Errors
    ///
    /// [`BvhError::Io`] when it cannot be read, else as [`Clip::parse`].
    pub fn load(path: &std::path::Path, units: Units) -> Result<Clip, BvhError> {
        let meta = std::fs::metadata(path).map_err(|e| io_err(path, &e))?;
        if meta.len() > MAX_BYTES as u64 {
            return Err(BvhError::TooLarge {
                bytes: usize::try_from(meta.len()).unwrap_or(usize::MAX),
                max: MAX_BYTES,
            });
        }
        let bytes = std::fs::read(path).map_err(|e| io_err(path, &e))?;
        Clip::parse(&bytes, units)
    }

    fn new(
        mut joints: Vec<Joint>,
        frame_time: f32,
        frames: usize,
        data: Vec<f32>,
        units: Units,
    ) -> Clip {
        let mut start = 0;
        for j in &mut joints {
            j.channel_start = start;
            start += j.channels.len();
        }
        let mut clip = Clip {
            joints,
            frame_time,
            frames,
            data,
            metres_per_unit: 1.0,
            offset_metres_per_unit: 1.0,
            trajectory_joint: 0,
            hips: None,
            warnings: Vec::new(),
        };
        clip.skip_rest_frame();
        clip.trajectory_joint = clip.find_trajectory_joint();
        clip.hips = clip.find_hips();
        let (pelvis_y, explicit) = (clip.median_trajectory_height(), units.metres_per_unit());
        clip.metres_per_unit = explicit.unwrap_or_else(|| guess_units(pelvis_y));
        clip.offset_metres_per_unit = clip.metres_per_unit;
        if explicit.is_none() {
            clip.check_skeleton_units(pelvis_y);
        }
        clip
    }

    /// Drops a leading rest pose: some converters (CMU's BVH releases among
    /// them) write frame 0 as the skeleton's rest pose before the motion
    /// starts in frame 1. Played, it snaps the body into the motion in one
    /// frame (the hips' facing jumps by up to 180°), which a pilot would
    /// read as a spin. Told apart from a motion that merely starts at rest
    /// by the snap: a rotation jumps more than 30° from frame 0 to 1, five
    /// times more than any moves from frame 1 to 2.
    fn skip_rest_frame(&mut self) {
        let width = self.channel_count();
        if self.frames < 3 || width == 0 {
            return;
        }
        let rotations: Vec<usize> = self
            .joints
            .iter()
            .flat_map(|j| {
                j.channels.iter().enumerate().filter_map(|(k, c)| {
                    matches!(
                        c,
                        Channel::Xrotation | Channel::Yrotation | Channel::Zrotation
                    )
                    .then_some(j.channel_start + k)
                })
            })
            .collect();
        let step = |f: usize| {
            rotations
                .iter()
                .map(|&c| {
                    let d = self.data[(f + 1) * width + c] - self.data[f * width + c];
                    (d + 180.0).rem_euclid(360.0) - 180.0
                })
                .fold(0.0f32, |m, d| m.max(d.abs()))
        };
        let (snap, next) = (step(0), step(1));
        if snap > 30.0 && snap > 5.0 * next {
            self.data.drain(..width);
            self.frames -= 1;
            self.warnings.push(format!(
                "frame 0 is a rest pose before the motion (a rotation snaps {snap:.0}° into \
                 frame 1, then moves {next:.1}°): skipped it"
            ));
        }
    }

    /// What was odd about the file and how it was read anyway.
    #[must_use]
    pub fn warnings(&self) -> &[String] {
        &self.warnings
    }

    /// Metres per unit of the skeleton's OFFSETs.
    #[must_use]
    pub fn offset_metres_per_unit(&self) -> f32 {
        self.offset_metres_per_unit
    }

    /// Some files (CMU 102_01 as shared here) give OFFSETs about ten times
    /// larger than their positions: the leg would be 8 m under a 0.9 m
    /// pelvis. When the left leg's chain (hip to its End Site) is not within
    /// half to twice the pelvis height, scale the offsets so that it is
    /// 1.05 × the pelvis height (a standing leg, hip to toe tip), and say so.
    fn check_skeleton_units(&mut self, pelvis_y: f32) {
        let Some((l, _)) = self.hips else { return };
        let mut chain = 0.0;
        let mut j = l;
        loop {
            match (0..self.joints.len()).find(|&k| self.joints[k].parent == Some(j)) {
                Some(k) => {
                    chain += self.joints[k].offset.length();
                    j = k;
                }
                None => {
                    chain += self.joints[j].end_site.map_or(0.0, Vec3::length);
                    break;
                }
            }
        }
        let pelvis_m = pelvis_y * self.metres_per_unit;
        if chain <= 0.0 || pelvis_m <= 0.0 {
            return;
        }
        let ratio = chain * self.metres_per_unit / pelvis_m;
        if !(0.5..=2.0).contains(&ratio) {
            self.offset_metres_per_unit = 1.05 * pelvis_m / chain;
            self.warnings.push(format!(
                "the skeleton's leg ({chain:.1} units) is {ratio:.1}× the pelvis height \
                 ({pelvis_y:.1} units): offsets read at {:.6} m/unit, positions at {:.6}",
                self.offset_metres_per_unit, self.metres_per_unit
            ));
        }
    }

    #[must_use]
    pub fn joints(&self) -> &[Joint] {
        &self.joints
    }

    #[must_use]
    pub fn frame_count(&self) -> usize {
        self.frames
    }

    /// Seconds per frame.
    #[must_use]
    pub fn frame_time(&self) -> f32 {
        self.frame_time
    }

    #[must_use]
    pub fn metres_per_unit(&self) -> f32 {
        self.metres_per_unit
    }

    /// The joint index by exact name.
    #[must_use]
    pub fn joint(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|j| j.name == name)
    }

    /// The joint that carries the trajectory (the first whose positions move).
    #[must_use]
    pub fn trajectory_joint(&self) -> usize {
        self.trajectory_joint
    }

    /// The left and right hip joints, found by name, if any.
    #[must_use]
    pub fn hips(&self) -> Option<(usize, usize)> {
        self.hips
    }

    /// One leg's joints, hip first, following first children down to the
    /// toes (`[hip, knee, ankle, toe, …]` on the shared files).
    #[must_use]
    pub fn leg_chain(&self, left: bool) -> Vec<usize> {
        let Some((l, r)) = self.hips else {
            return Vec::new();
        };
        let mut chain = vec![if left { l } else { r }];
        while let Some(k) =
            (0..self.joints.len()).find(|&k| self.joints[k].parent == chain.last().copied())
        {
            chain.push(k);
        }
        chain
    }

    /// The raw values of one frame (file units, degrees).
    #[must_use]
    pub fn frame_values(&self, frame: usize) -> &[f32] {
        let n = self.channel_count();
        let f = frame.min(self.frames.saturating_sub(1));
        self.data.get(f * n..(f + 1) * n).unwrap_or(&[])
    }

    #[must_use]
    pub fn channel_count(&self) -> usize {
        self.joints.iter().map(|j| j.channels.len()).sum()
    }

    /// Local translation (metres, given the two scales) and rotation of
    /// joint `j` at a frame.
    fn local(&self, values: &[f32], j: usize, pos_scale: f32, off_scale: f32) -> (Vec3, Quat) {
        let joint = &self.joints[j];
        let mut t = joint.offset * off_scale;
        let mut r = Quat::IDENTITY;
        for (k, c) in joint.channels.iter().enumerate() {
            let v = values.get(joint.channel_start + k).copied().unwrap_or(0.0);
            match c {
                Channel::Xposition => t.x = v * pos_scale,
                Channel::Yposition => t.y = v * pos_scale,
                Channel::Zposition => t.z = v * pos_scale,
                Channel::Xrotation => r *= Quat::from_rotation_x(v.to_radians()),
                Channel::Yrotation => r *= Quat::from_rotation_y(v.to_radians()),
                Channel::Zrotation => r *= Quat::from_rotation_z(v.to_radians()),
            }
        }
        (t, r)
    }

    /// Every joint's world pose at `frame` (clamped to the clip), metres.
    #[must_use]
    pub fn joint_world_poses(&self, frame: usize) -> Vec<JointPose> {
        let values = self.frame_values(frame);
        let mut out: Vec<JointPose> = Vec::with_capacity(self.joints.len());
        for j in 0..self.joints.len() {
            let (t, r) = self.local(values, j, self.metres_per_unit, self.offset_metres_per_unit);
            let pose = match self.joints[j].parent.and_then(|p| out.get(p)) {
                Some(p) => JointPose {
                    pos_world: p.pos_world + p.rot_world * t,
                    rot_world: p.rot_world * r,
                },
                None => JointPose {
                    pos_world: t,
                    rot_world: r,
                },
            };
            out.push(pose);
        }
        out
    }

    /// Every joint's world position at `frame`, metres, Y up.
    #[must_use]
    pub fn joint_world_positions(&self, frame: usize) -> Vec<Vec3> {
        self.joint_world_poses(frame)
            .into_iter()
            .map(|p| p.pos_world)
            .collect()
    }

    /// The world position of joint `j`'s End Site at `frame`, if it has one.
    #[must_use]
    pub fn end_site_world(&self, frame: usize, j: usize) -> Option<Vec3> {
        let end = self.joints.get(j)?.end_site?;
        let p = *self.joint_world_poses(frame).get(j)?;
        Some(p.pos_world + p.rot_world * (end * self.offset_metres_per_unit))
    }

    /// The facing about the vertical at `frame`: yaw turning +Z onto the
    /// direction the body faces. From the hips (forward = left hip − right
    /// hip, crossed with up), else the trajectory joint's +Z.
    #[must_use]
    pub fn heading(&self, frame: usize) -> f32 {
        let poses = self.joint_world_poses(frame);
        self.heading_of(&poses)
    }

    fn heading_of(&self, poses: &[JointPose]) -> f32 {
        let fwd = match self.hips {
            Some((l, r)) => (poses[l].pos_world - poses[r].pos_world).cross(Vec3::Y),
            None => poses[self.trajectory_joint].rot_world * Vec3::Z,
        };
        fwd.x.atan2(fwd.z)
    }

    /// Per frame: time (s), the trajectory joint's world position (metres,
    /// height included) and the heading (radians, unwrapped so it turns
    /// continuously past ±π).
    #[must_use]
    pub fn root_trajectory(&self) -> Vec<(f32, Vec3, f32)> {
        let mut out: Vec<(f32, Vec3, f32)> = Vec::with_capacity(self.frames);
        for f in 0..self.frames {
            let poses = self.joint_world_poses(f);
            let mut h = self.heading_of(&poses);
            if let Some(&(_, _, prev)) = out.last() {
                h = prev + wrap_angle(h - prev);
            }
            out.push((
                f as f32 * self.frame_time,
                poses[self.trajectory_joint].pos_world,
                h,
            ));
        }
        out
    }

    fn find_trajectory_joint(&self) -> usize {
        let n = self.channel_count();
        let scale = self.data.iter().fold(1.0f32, |m, v| m.max(v.abs()));
        for (j, joint) in self.joints.iter().enumerate() {
            for (k, c) in joint.channels.iter().enumerate() {
                if !matches!(c, Channel::Xposition | Channel::Zposition) {
                    continue;
                }
                let col = self
                    .data
                    .iter()
                    .skip(joint.channel_start + k)
                    .step_by(n.max(1));
                let (lo, hi) =
                    col.fold((f32::MAX, f32::MIN), |(lo, hi), &v| (lo.min(v), hi.max(v)));
                if hi - lo > 1e-4 * scale {
                    return j;
                }
            }
        }
        0
    }

    fn find_hips(&self) -> Option<(usize, usize)> {
        let find = |left: bool| {
            self.joints
                .iter()
                .position(|j| hip_side(&j.name) == Some(left))
        };
        Some((find(true)?, find(false)?))
    }

    /// The trajectory joint's median height over the clip, file units.
    fn median_trajectory_height(&self) -> f32 {
        let mut chain = Vec::new();
        let mut j = Some(self.trajectory_joint);
        while let Some(i) = j {
            chain.push(i);
            j = self.joints[i].parent;
        }
        let mut ys: Vec<f32> = (0..self.frames)
            .map(|f| {
                let values = self.frame_values(f);
                let mut pos = Vec3::ZERO;
                let mut rot = Quat::IDENTITY;
                for &i in chain.iter().rev() {
                    let (t, r) = self.local(values, i, 1.0, 1.0);
                    pos += rot * t;
                    rot *= r;
                }
                pos.y
            })
            .collect();
        ys.sort_by(f32::total_cmp);
        ys.get(ys.len() / 2).copied().unwrap_or(0.0)
    }

    /// Joint rotation as the Euler angles (degrees) of its rotation channels,
    /// in their listed order: used by the writer.
    #[must_use]
    pub fn euler_for(channels: &[Channel], q: Quat) -> Vec<f32> {
        let order: String = channels
            .iter()
            .filter_map(|c| match c {
                Channel::Xrotation => Some('X'),
                Channel::Yrotation => Some('Y'),
                Channel::Zrotation => Some('Z'),
                _ => None,
            })
            .collect();
        let rot = match order.as_str() {
            "XYZ" => EulerRot::XYZ,
            "XZY" => EulerRot::XZY,
            "YXZ" => EulerRot::YXZ,
            "YZX" => EulerRot::YZX,
            "ZXY" => EulerRot::ZXY,
            "ZYX" => EulerRot::ZYX,
            _ => return Vec::new(),
        };
        let (a, b, c) = q.to_euler(rot);
        vec![a.to_degrees(), b.to_degrees(), c.to_degrees()]
    }
}

/// The unit that puts a pelvis `y` file units high closest to 0.95 m.
fn guess_units(y: f32) -> f32 {
    if y <= 0.0 {
        return 1.0;
    }
    [
        Units::Metres,
        Units::Centimetres,
        Units::Millimetres,
        Units::Inches,
        Units::Cmu,
    ]
    .iter()
    .filter_map(|u| u.metres_per_unit())
    .min_by(|a, b| {
        let ea = (a * y / 0.95).ln().abs();
        let eb = (b * y / 0.95).ln().abs();
        ea.total_cmp(&eb)
    })
    .unwrap_or(1.0)
}

fn io_err(path: &std::path::Path, e: &std::io::Error) -> BvhError {
    BvhError::Io {
        path: path.display().to_string(),
        msg: e.to_string(),
    }
}

/// Whether a joint name is a left (`Some(true)`) or right hip / thigh.
/// CMU's `LHipJoint` sits at the pelvis centre and is not a hip.
fn hip_side(name: &str) -> Option<bool> {
    let n = name.to_ascii_lowercase();
    if n.contains("joint") {
        return None;
    }
    let (side, part) = if let Some(p) = n.strip_prefix("left") {
        (true, p.trim_start_matches('_'))
    } else if let Some(p) = n.strip_prefix("right") {
        (false, p.trim_start_matches('_'))
    } else if let Some(p) = n.strip_suffix("_l") {
        (true, p)
    } else if let Some(p) = n.strip_suffix("_r") {
        (false, p)
    } else if let Some(p) = n.strip_prefix("l_").or_else(|| n.strip_prefix('l')) {
        (true, p)
    } else if let Some(p) = n.strip_prefix("r_").or_else(|| n.strip_prefix('r')) {
        (false, p)
    } else {
        return None;
    };
    ["upleg", "upperleg", "hip", "thigh", "femur"]
        .contains(&part)
        .then_some(side)
}

#[cfg(test)]
mod tests;
