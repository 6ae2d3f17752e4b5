//! Render one motion of a body to poses, measure it, and make its BVH:
//! what `livingspace animate` does, as a library call its tests share.

use glam::Vec3;

use super::character::Character;
use super::measure::{self, Measurements};
use super::pose::{AnimError, Pose, Rig, World};
use super::sit;
use crate::body::{Body, Part, Side};
use crate::bvh::Clip;
use crate::objects::Chair;

/// Frames per second of the rendering (and of the BVH).
pub const FPS: f32 = 60.0;

/// A motion `animate` can render.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Motion {
    Walk,
    Turn,
    Sit,
    Stand,
    Wave,
    Nod,
    Look,
    Point,
    Press,
}

impl std::str::FromStr for Motion {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Ok(match s {
            "walk" => Motion::Walk,
            "turn" => Motion::Turn,
            "sit" => Motion::Sit,
            "stand" => Motion::Stand,
            "wave" => Motion::Wave,
            "nod" => Motion::Nod,
            "look" => Motion::Look,
            "point" => Motion::Point,
            "press" => Motion::Press,
            _ => {
                return Err(format!(
                    "unknown motion `{s}`: walk, turn, sit, stand, wave, nod, look, point or press"
                ));
            }
        })
    }
}

/// What to render.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Spec {
    pub motion: Motion,
    /// Walking speed along the avatar's facing, m/s (negative: backwards).
    pub speed: f32,
    /// Sideways speed to the avatar's left, m/s.
    pub sideways: f32,
    /// Turning rate, degrees per second (positive: left).
    pub turn_rate_deg: f32,
    /// Point, press and look: the world point (press: on a surface facing
    /// the avatar). `None` picks one in front of the body.
    pub target: Option<Vec3>,
    /// Length of the clip; `None` for the motion's own length.
    pub seconds: Option<f32>,
    /// Sit and stand: the seat's height and whether the chair has arms.
    pub seat_height: f32,
    pub chair_arms: bool,
}

impl Default for Spec {
    fn default() -> Self {
        Spec {
            motion: Motion::Walk,
            speed: 1.4,
            sideways: 0.0,
            turn_rate_deg: 90.0,
            target: None,
            seconds: None,
            seat_height: 0.45,
            chair_arms: true,
        }
    }
}

/// A rendered motion.
#[derive(Debug, Clone)]
pub struct Rendered {
    pub rig: Rig,
    pub poses: Vec<Pose>,
    pub measurements: Measurements,
}

impl Rendered {
    /// The motion as a BVH clip (metres, [`FPS`]).
    #[must_use]
    pub fn clip(&self) -> Clip {
        self.rig.to_clip(&self.poses, 1.0 / FPS)
    }
}

/// A default target for point / press / look: in front of the right
/// shoulder, within reach for press, further for point.
#[must_use]
pub fn default_target(rig: &Rig, motion: Motion) -> Vec3 {
    let sh = rig.rest(Part::RShoulder);
    let m = &rig.measures;
    let arm = m.upper_arm + m.forearm;
    match motion {
        Motion::Press => sh + Vec3::new(0.05, 0.05, 0.75 * arm),
        Motion::Look => Vec3::new(0.0, m.eye_height + 1.0, 1.5),
        _ => Vec3::new(sh.x - 0.5, sh.y + 0.3, 2.5),
    }
}

/// Renders `spec` on `body`.
///
/// # Errors
///
/// [`AnimError`] when the body cannot do the motion (with the reason).
pub fn render(body: Body, spec: &Spec) -> Result<Rendered, AnimError> {
    let mut ch = Character::new(body)?;
    let rig = ch.rig().clone();
    let dt = 1.0 / FPS;
    let mut poses = Vec::new();
    let mut worlds = Vec::new();
    let mut notes = Vec::new();
    let run = |ch: &mut Character, secs: f32, poses: &mut Vec<Pose>, worlds: &mut Vec<World>| {
        for _ in 0..(secs * FPS).round() as usize {
            let p = ch.advance(dt);
            worlds.push(rig.world(&p));
            poses.push(p);
        }
    };
    let mut target_error = None;
    let mut seat_error = None;
    match spec.motion {
        Motion::Walk => {
            let v = Vec3::new(spec.sideways, 0.0, spec.speed);
            ch.walk(v)?;
            run(
                &mut ch,
                spec.seconds.unwrap_or(10.0),
                &mut poses,
                &mut worlds,
            );
        }
        Motion::Turn => {
            ch.turn(spec.turn_rate_deg.to_radians())?;
            run(
                &mut ch,
                spec.seconds.unwrap_or(4.0),
                &mut poses,
                &mut worlds,
            );
            ch.turn(0.0)?;
            run(&mut ch, 1.0, &mut poses, &mut worlds);
        }
        Motion::Sit | Motion::Stand => {
            let chair = Chair::office(spec.seat_height, spec.chair_arms);
            let plan = sit::plan(&rig, &chair);
            ch.place(plan.stand_root, plan.heading);
            ch.sit(&chair)?;
            run(&mut ch, sit::SIT_SECONDS + 0.5, &mut poses, &mut worlds);
            let w = worlds
                .last()
                .copied()
                .unwrap_or_else(|| rig.world(&rig.rest_pose()));
            // Where the seat bones are, from the posed hips: a tenth of a
            // leg below their midpoint, along the pelvis's down; the error
            // is their distance from the centre of the seat's top.
            let hips = (w.pos(Part::LHip) + w.pos(Part::RHip)) * 0.5;
            let bones = hips - w.rot(Part::Pelvis) * Vec3::Y * (0.1 * rig.measures.leg_length);
            seat_error = Some((bones - chair.seat_top_world()).length());
            if spec.motion == Motion::Stand {
                ch.stand_up()?;
                run(&mut ch, sit::SIT_SECONDS + 0.5, &mut poses, &mut worlds);
            }
            if let Some(s) = spec.seconds {
                let done = poses.len() as f32 / FPS;
                run(&mut ch, (s - done).max(0.0), &mut poses, &mut worlds);
            }
        }
        Motion::Wave => {
            ch.wave()?;
            run(
                &mut ch,
                spec.seconds.unwrap_or(3.5),
                &mut poses,
                &mut worlds,
            );
        }
        Motion::Nod => {
            ch.nod()?;
            run(
                &mut ch,
                spec.seconds.unwrap_or(1.5),
                &mut poses,
                &mut worlds,
            );
        }
        Motion::Look => {
            let secs = spec.seconds.unwrap_or(4.0);
            let looks: Vec<(f32, f32)> = match spec.target {
                Some(t) => vec![look_angles(&rig, t)],
                // Up 40°, down 40°, then left and right.
                None => [(0.0, 40.0), (0.0, -40.0), (50.0, 0.0), (-50.0, 0.0)]
                    .iter()
                    .map(|&(y, p): &(f32, f32)| (y.to_radians(), p.to_radians()))
                    .collect(),
            };
            for (yaw, pitch) in &looks {
                ch.look(*yaw, *pitch)?;
                run(&mut ch, secs / looks.len() as f32, &mut poses, &mut worlds);
            }
        }
        Motion::Point => {
            let target = spec
                .target
                .unwrap_or_else(|| default_target(&rig, Motion::Point));
            ch.point(target)?;
            run(
                &mut ch,
                spec.seconds.unwrap_or(2.0),
                &mut poses,
                &mut worlds,
            );
            if let Some(w) = worlds.last() {
                target_error = Some(beam_miss(&rig, w, &ch, target));
            }
        }
        Motion::Press => {
            let target = spec
                .target
                .unwrap_or_else(|| default_target(&rig, Motion::Press));
            // A wall facing the avatar.
            ch.press(target, Vec3::NEG_Z)?;
            run(
                &mut ch,
                spec.seconds.unwrap_or(2.0),
                &mut poses,
                &mut worlds,
            );
            if let Some((_, false)) = ch.palm_reached() {
                notes.push(
                    "press: the target is out of the arm's reach; the hand reaches toward it"
                        .to_string(),
                );
            }
            if let Some(w) = worlds.last() {
                let side = pressing_side(&rig, w, target);
                let (palm, _) = super::gesture::palm(&rig, w, side);
                target_error = Some((palm - target).length());
            }
        }
    }
    let mut m = measure::feet(&rig, &worlds, dt);
    m.target_error_m = target_error;
    m.pelvis_seat_error_m = seat_error;
    m.notes = notes;
    Ok(Rendered {
        rig,
        poses,
        measurements: m,
    })
}

/// Yaw (left) and pitch (up) from the eyes to `target`, for a body standing
/// at the origin facing +Z.
#[must_use]
pub fn look_angles(rig: &Rig, target: Vec3) -> (f32, f32) {
    let eye = Vec3::new(0.0, rig.measures.eye_height, rig.rest(Part::Head).z);
    let d = target - eye;
    let yaw = d.x.atan2(d.z).clamp(-1.39, 1.39);
    let pitch = d.y.atan2(d.x.hypot(d.z)).clamp(-1.39, 1.39);
    (yaw, pitch)
}

/// The arm whose palm is nearer `target`.
fn pressing_side(rig: &Rig, w: &World, target: Vec3) -> Side {
    let l = super::gesture::palm(rig, w, Side::Left).0;
    let r = super::gesture::palm(rig, w, Side::Right).0;
    if (l - target).length() < (r - target).length() {
        Side::Left
    } else {
        Side::Right
    }
}

/// How far the pointing beam passes from `target`: the ray from the hand
/// tip along the index (from the posed joints where the body has a hand
/// tip; else the beam the character reports).
fn beam_miss(rig: &Rig, w: &World, ch: &Character, target: Vec3) -> f32 {
    let Some((origin, dir)) = ch.beam() else {
        return f32::INFINITY;
    };
    let (origin, dir) = [Side::Left, Side::Right]
        .into_iter()
        .map(Part::arm)
        .find(|[_, _, wr, tip]| {
            rig.has(*tip) && (w.pos(*tip) - origin).length() < 1e-3 && rig.has(*wr)
        })
        .map_or((origin, dir), |[_, _, wr, tip]| {
            (w.pos(tip), (w.pos(tip) - w.pos(wr)).normalize_or(dir))
        });
    let t = (target - origin).dot(dir).max(0.0);
    (origin + dir * t - target).length()
}
