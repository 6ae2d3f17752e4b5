//! One body's motion over time: a base (stand, walk, turn, sit) with an
//! upper-body gesture and the head layered over it.
//!
//! Layers blend with short cross-fades ([`FADE`]): a gesture fades in over
//! the base and out again, and a new gesture starts from whatever the arm
//! was doing. Gestures keep their own clocks, so a wave started while
//! walking goes on after the walk stops until it completes (the paper's
//! behaviour). A motion the body cannot do — no legs to walk on, no arm to
//! wave with, no neck or head to nod — is refused with the parts it lacks.

use glam::Vec3;

use super::gesture::{self, NOD_SECONDS, WAVE_SECONDS};
use super::locomotion::Locomotion;
use super::pose::{AnimError, Pose, Rig, World};
use super::sit::{self, Sitting};
use crate::angle::wrap_angle;
use crate::body::Side;
use crate::objects::Chair;

/// Cross-fade time between layers, s.
pub const FADE: f32 = 0.3;

/// The head has reached its look within this, radians (a twentieth of a
/// degree).
const LOOK_SETTLED: f32 = 1e-3;

/// What the upper body is doing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum GestureKind {
    Wave,
    /// Point at a world point.
    Point {
        target: Vec3,
    },
    /// Press a world point on a surface with this outward normal.
    Press {
        point: Vec3,
        normal: Vec3,
    },
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Gesture {
    pub(super) kind: GestureKind,
    pub(super) side: Side,
    pub(super) t: f32,
    /// When it began fading out (relative to `t`), if it has.
    pub(super) ending: Option<f32>,
}

impl Gesture {
    pub(super) fn weight(&self) -> f32 {
        let fade_in = smooth(self.t / FADE);
        let fade_out = self
            .ending
            .map_or(1.0, |e| 1.0 - smooth((self.t - e) / FADE));
        fade_in.min(fade_out)
    }

    fn done(&self) -> bool {
        self.ending.is_some_and(|e| self.t - e >= FADE)
    }
}

fn smooth(x: f32) -> f32 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

/// A body in motion.
#[derive(Debug, Clone)]
pub struct Character {
    pub(super) rig: Rig,
    pub(super) loco: Locomotion,
    pub(super) sitting: Option<Sitting>,
    pub(super) gesture: Option<Gesture>,
    /// The arm pose a new gesture fades in from.
    pub(super) arm_from: Option<(Side, Pose, f32)>,
    pub(super) look: (f32, f32),
    pub(super) look_now: (f32, f32),
    pub(super) nod_t: Option<f32>,
    pub(super) last: Pose,
    /// A chair being walked to, to sit on once there.
    pub(super) approach: Option<Chair>,
    /// Root, heading, velocity and turn rate given for this frame.
    pub(super) tracking: Option<(Vec3, f32, Vec3, f32)>,
    pub(super) beam: Option<(Vec3, Vec3)>,
    pub(super) palm_reached: Option<(Vec3, bool)>,
    /// A hand held up (asking for the floor), until lowered: layered over
    /// the base, under a gesture.
    pub(super) raised: Option<Raised>,
    /// Talking: the head bobs with the level (`super::talk`).
    pub(super) talk: super::talk::Talk,
}

/// A raised hand: its side, how long it has been up, and when it began
/// coming down (relative to `t`), if it has.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Raised {
    pub(super) side: Side,
    pub(super) t: f32,
    pub(super) lowering: Option<f32>,
}

impl Raised {
    fn weight(&self) -> f32 {
        let up = smooth(self.t / FADE);
        let down = self
            .lowering
            .map_or(1.0, |e| 1.0 - smooth((self.t - e) / FADE));
        up.min(down)
    }
}

impl Character {
    /// A body standing at the origin facing +Z.
    ///
    /// # Errors
    ///
    /// As [`Rig::new`].
    pub fn new(body: crate::body::Body) -> Result<Character, AnimError> {
        let rig = Rig::new(body)?;
        let loco = Locomotion::new(&rig, Vec3::ZERO, 0.0);
        let last = rig.rest_pose();
        Ok(Character {
            rig,
            loco,
            sitting: None,
            gesture: None,
            arm_from: None,
            look: (0.0, 0.0),
            look_now: (0.0, 0.0),
            nod_t: None,
            last,
            approach: None,
            tracking: None,
            beam: None,
            palm_reached: None,
            raised: None,
            talk: super::talk::Talk::default(),
        })
    }

    #[must_use]
    pub fn rig(&self) -> &Rig {
        &self.rig
    }

    /// Stands the body at `root` (floor) facing `heading`, feet under it.
    /// Only for setting a scene up: it jumps.
    pub fn place(&mut self, root: Vec3, heading: f32) {
        self.loco = Locomotion::new(&self.rig, root, heading);
        self.sitting = None;
    }

    pub(super) fn legs(&self, motion: &'static str) -> Result<(), AnimError> {
        let missing = self.rig.body.missing_for_walking();
        if missing.is_empty() {
            Ok(())
        } else {
            Err(AnimError::MissingLimb { motion, missing })
        }
    }

    pub(super) fn on_feet(&self, motion: &'static str) -> Result<(), AnimError> {
        if self.sitting.is_some() {
            return Err(AnimError::Refused {
                motion,
                reason: "the body is sitting: stand up first".into(),
            });
        }
        Ok(())
    }

    /// Walk at `velocity` (world, m/s; zero stops).
    ///
    /// # Errors
    ///
    /// When the body lacks legs or is sitting.
    pub fn walk(&mut self, velocity: Vec3) -> Result<(), AnimError> {
        self.legs("walk")?;
        self.on_feet("walk")?;
        if !velocity.is_finite() {
            return Err(AnimError::Refused {
                motion: "walk",
                reason: "the velocity is not finite".into(),
            });
        }
        self.approach = None;
        self.loco.set_velocity(velocity);
        Ok(())
    }

    /// Turn at `rate` rad/s (positive left; zero stops).
    ///
    /// # Errors
    ///
    /// When the body lacks legs or is sitting.
    pub fn turn(&mut self, rate: f32) -> Result<(), AnimError> {
        self.legs("turn")?;
        self.on_feet("turn")?;
        self.approach = None;
        self.loco.set_turn_rate(rate);
        Ok(())
    }

    /// Sit on `chair`: the body must stand still at the chair's front
    /// ([`sit::plan`]), facing away from it.
    ///
    /// # Errors
    ///
    /// When the chair is invalid, the body lacks legs, or is not standing
    /// still where the chair wants it (walk there first).
    pub fn sit(&mut self, chair: &Chair) -> Result<(), AnimError> {
        self.legs("sit")?;
        chair.validate().map_err(|e| AnimError::Refused {
            motion: "sit",
            reason: e.to_string(),
        })?;
        if self.sitting.is_some() {
            return Err(AnimError::Refused {
                motion: "sit",
                reason: "already sitting".into(),
            });
        }
        let plan = sit::plan(&self.rig, chair);
        let off = (self.loco.root - plan.stand_root).length();
        let yaw = wrap_angle(self.loco.heading - plan.heading).abs();
        if off > 0.05 || yaw > 0.1 || !self.loco.settled(&self.rig) {
            return Err(AnimError::Refused {
                motion: "sit",
                reason: format!(
                    "stand still at the chair's front first ({off:.2} m and {:.0}° off)",
                    yaw.to_degrees()
                ),
            });
        }
        self.sitting = Some(Sitting::new(&self.rig, *chair));
        Ok(())
    }

    /// Walk to `chair`'s front, turn to face away from it, and sit: what a
    /// drone told "sitting on chair X" does from wherever it stands.
    ///
    /// # Errors
    ///
    /// As [`Character::sit`], except for where the body stands.
    pub fn go_sit(&mut self, chair: &Chair) -> Result<(), AnimError> {
        self.legs("sit")?;
        self.on_feet("sit")?;
        chair.validate().map_err(|e| AnimError::Refused {
            motion: "sit",
            reason: e.to_string(),
        })?;
        self.approach = Some(*chair);
        Ok(())
    }

    /// Steers toward the chair being approached; sits once there.
    fn steer(&mut self) {
        let Some(chair) = self.approach else { return };
        let plan = sit::plan(&self.rig, &chair);
        let to = plan.stand_root - self.loco.root;
        let dist = to.length();
        let heading = self.loco.heading;
        let yaw_err = |h: f32| wrap_angle(h - heading);
        let rate = |err: f32| (3.0 * err).clamp(-1.6, 1.6);
        if dist > 0.03 {
            // Walk there, facing the way (backing up if it is close behind),
            // slowing down on arrival.
            let speed = (1.2 * dist).min(1.2);
            let dir = to / dist;
            let face = if dist < 0.5 {
                plan.heading
            } else {
                dir.x.atan2(dir.z)
            };
            self.loco.set_velocity(dir * speed);
            self.loco.set_turn_rate(rate(yaw_err(face)));
        } else {
            self.loco.set_velocity(Vec3::ZERO);
            let err = yaw_err(plan.heading);
            self.loco
                .set_turn_rate(if err.abs() > 0.03 { rate(err) } else { 0.0 });
            if err.abs() <= 0.05 && self.loco.velocity == Vec3::ZERO {
                self.loco.set_turn_rate(0.0);
                if self.loco.settled(&self.rig) && self.sit(&chair).is_ok() {
                    self.approach = None;
                }
            }
        }
    }

    /// Stand up from the chair.
    ///
    /// # Errors
    ///
    /// When not sitting.
    pub fn stand_up(&mut self) -> Result<(), AnimError> {
        match &mut self.sitting {
            Some(s) => {
                s.down = false;
                Ok(())
            }
            None => Err(AnimError::Refused {
                motion: "stand up",
                reason: "not sitting".into(),
            }),
        }
    }

    /// The pointing beam (origin at the hand tip, unit direction), while
    /// pointing.
    #[must_use]
    pub fn beam(&self) -> Option<(Vec3, Vec3)> {
        self.beam
    }

    /// The palm centre reached while pressing, and whether the arm reached.
    #[must_use]
    pub fn palm_reached(&self) -> Option<(Vec3, bool)> {
        self.palm_reached
    }

    #[must_use]
    pub fn locomotion(&self) -> &Locomotion {
        &self.loco
    }

    #[must_use]
    pub fn sitting(&self) -> Option<&Sitting> {
        self.sitting.as_ref()
    }

    /// The body's loudness now as a talker, 0 (silent) to 1: its head bobs
    /// with it from the next frame on, and comes to rest once it is 0.
    pub fn talk(&mut self, level: f32) {
        self.talk.hear(level);
    }

    /// Whether a gesture is still under way.
    #[must_use]
    pub fn gesturing(&self) -> bool {
        self.gesture.is_some()
    }

    /// Whether something plays that only time moves on: a gesture, a nod,
    /// walking to a chair, sitting (or getting up), or the head still
    /// turning to its look. A body that is not busy only follows where it
    /// is carried, so a caller may stop advancing it while nobody looks
    /// and [`Character::place`] it where it stands when somebody does
    /// again; a busy one must be advanced, or its gesture would freeze.
    #[must_use]
    pub fn busy(&self) -> bool {
        let turning = (self.look.0 - self.look_now.0).abs() > LOOK_SETTLED
            || (self.look.1 - self.look_now.1).abs() > LOOK_SETTLED;
        self.gesture.is_some()
            || self.raised.is_some()
            || self.nod_t.is_some()
            || self.approach.is_some()
            || self.sitting.is_some()
            || self.talk.moving()
            || turning
    }

    /// Walks in step with a stride clock (period, s, and phase, 0..1 with 0
    /// when the left foot passes the right: a drone's
    /// `world::reckon::Drone::stride`), or at the gait relation's cadence
    /// (`None`).
    pub fn set_stride_clock(&mut self, clock: Option<(f32, f32)>) {
        self.loco.set_stride_clock(clock);
    }

    /// Advances by `dt` seconds with the body's floor position, heading,
    /// velocity and turn rate given from outside (a drone's prediction),
    /// and gives the pose: the feet lock and step to keep up, gestures and
    /// the head go on as in [`Character::advance`]. Ignored while sitting.
    pub fn track(
        &mut self,
        root: Vec3,
        heading: f32,
        velocity: Vec3,
        turn_rate: f32,
        dt: f32,
    ) -> Pose {
        self.tracking = Some((root, heading, velocity, turn_rate));
        let p = self.advance(dt);
        self.tracking = None;
        p
    }

    /// Advances by `dt` seconds and gives the pose.
    pub fn advance(&mut self, dt: f32) -> Pose {
        let dt = if dt.is_finite() {
            dt.clamp(0.0, 0.1)
        } else {
            0.0
        };
        self.steer();
        let rig = &self.rig;
        let mut pose = rig.rest_pose();
        // Base.
        match &mut self.sitting {
            Some(s) => {
                s.advance(dt);
                s.pose(rig, &mut pose);
                if s.stood_up() {
                    self.sitting = None;
                }
            }
            None => match self.tracking {
                Some((root, heading, v, rate))
                    if self.rig.body.missing_for_walking().is_empty() =>
                {
                    self.approach = None;
                    self.loco.follow(rig, dt, root, heading, v, rate, &mut pose);
                }
                _ => self.loco.advance(rig, dt, &mut pose),
            },
        }
        // A raised hand, over the base.
        if let Some(r) = &mut self.raised {
            r.t += dt;
            let r = *r;
            let target = gesture::raise(rig, &pose, r.side);
            pose.overlay(&target, &gesture::arm_parts(r.side), r.weight());
            if r.lowering.is_some_and(|e| r.t - e >= FADE) {
                self.raised = None;
            }
        }
        // Upper body.
        if let Some(g) = &mut self.gesture {
            g.t += dt;
            if matches!(g.kind, GestureKind::Wave)
                && g.ending.is_none()
                && g.t >= WAVE_SECONDS - FADE
            {
                g.ending = Some(g.t);
            }
            let g = *g;
            let (target, beam, palm) = match g.kind {
                GestureKind::Wave => (gesture::wave(rig, &pose, g.side, g.t), None, None),
                GestureKind::Point { target } => {
                    let (p, beam) = gesture::point(rig, &pose, g.side, target);
                    (p, Some(beam), None)
                }
                GestureKind::Press { point, normal } => {
                    let (p, palm, reached) = gesture::press(rig, &pose, g.side, point, normal);
                    (p, None, Some((palm, reached)))
                }
            };
            let parts = gesture::arm_parts(g.side);
            let w = g.weight();
            // Fading in: straight from what the arm was doing to the
            // gesture (one slerp, so it cannot swing the long way round);
            // after that, the gesture over the base by its weight.
            let mut from_last = None;
            if let Some((side, from, t)) = &mut self.arm_from {
                *t += dt;
                if *side == g.side && *t < FADE {
                    from_last = Some((*from, smooth(*t / FADE)));
                }
            }
            match from_last {
                Some((mut from, s)) => {
                    from.overlay(&target, &parts, s);
                    for p in parts {
                        pose.set(p, from.get(p));
                    }
                }
                None => pose.overlay(&target, &parts, w),
            }
            let full = w >= 1.0 && from_last.is_none();
            self.beam = if full { beam } else { None };
            self.palm_reached = if full { palm } else { None };
            if g.done() {
                self.gesture = None;
                self.arm_from = None;
                self.beam = None;
                self.palm_reached = None;
            }
        }
        // Head: the look eases toward its target; a nod dips over it.
        let k = 1.0 - (-dt / (FADE / 3.0)).exp();
        self.look_now.0 += (self.look.0 - self.look_now.0) * k;
        self.look_now.1 += (self.look.1 - self.look_now.1) * k;
        let nod = match &mut self.nod_t {
            Some(t) => {
                *t += dt;
                let a = gesture::nod_angle(*t);
                if *t >= NOD_SECONDS {
                    self.nod_t = None;
                }
                a
            }
            None => 0.0,
        };
        let nod = nod + self.talk.advance(dt);
        for (part, q) in gesture::head_rotations(rig, self.look_now.0, self.look_now.1, nod) {
            if rig.has(part) {
                pose.set(part, pose.get(part) * q);
            }
        }
        self.last = pose;
        pose
    }

    /// Forward kinematics of the last pose.
    #[must_use]
    pub fn world(&self) -> World {
        self.rig.world(&self.last)
    }
}
