//! The base layer on its feet: stand, walk by velocity, turn on the spot.
//!
//! Feet are planted or swinging. A planted foot does not move (foot lock):
//! its print is fixed when it lands, and the leg reaches it by IK from the
//! hip. Walking runs a stride cycle whose step length and cadence come from
//! the gait relation (`gait::MOCAP`) and the body's leg length; each swing
//! lands where the hip will be at that foot's mid-stance, so the feet keep
//! up with the body at any velocity and heading rate, forward, backward or
//! sideways (sideways steps are capped by the hip width so the feet never
//! cross, and backward steps are shorter, as people take them).
//!
//! Turning on the spot follows the paper's two phases (§2.2): first the body
//! turns over planted feet, twisting at the hips; when the twist passes
//! 20°, the feet step round to the new heading one after the other, the
//! one on the turning side first. Standing still, a foot away from its rest
//! print steps back under its hip the same way.
//!
//! The pelvis rises and falls because it must: its height is the highest
//! that every planted (and landing) foot can still reach with a leg at 98%
//! of its length, capped at standing height, so it rides highest at
//! mid-stance and dips in double support, like an inverted pendulum. Each
//! foot lands on its heel with the toes up and rolls down flat about the
//! heel; late in the stance the heel rises and the foot turns about its
//! ball (toe-off). Both levers let the legs reach further, so the pelvis
//! dips less: on a 1.75 m body it rides 1.7–4.3 cm below standing height
//! at 0.5 m/s, 1.7–10 cm at 1.4 m/s and 3.8–15 cm at 2 m/s (steps of 0.9 m).

use glam::{Quat, Vec3};

mod footwork;

use super::gait::MOCAP;
use super::limb;
use super::pose::{Pose, Rig};
use crate::angle::wrap_angle;
use crate::body::{Part, Side};
use crate::state::yaw_quat;

const SIDES: [Side; 2] = [Side::Left, Side::Right];
/// Largest change of speed, m/s².
const ACCEL: f32 = 1.5;
/// Twist between body and a foot that starts phase 2 of a turn.
const TURN_TWIST: f32 = 0.35;
/// Error of a foot against its rest print that makes a standing body step.
const SETTLE_DIST: f32 = 0.015;
const SETTLE_YAW: f32 = 0.05;
/// Duration of a step taken standing (turning or settling), s.
const SPOT_STEP: f32 = 0.4;

#[derive(Debug, Clone, Copy, PartialEq)]
struct Swing {
    from: Vec3,
    from_yaw: f32,
    /// The ankle and the heel-rise pitch at lift-off.
    from_ankle: Vec3,
    from_pitch: f32,
    /// Progress 0..1 (for spot steps; the stride phase drives walking ones).
    u: f32,
    /// Landing print and yaw, updated while in flight.
    to: Vec3,
    to_yaw: f32,
    /// Seconds until it lands.
    left: f32,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Foot {
    /// The floor point under the ankle (y = 0) while planted.
    print: Vec3,
    yaw: f32,
    /// Heel rise while planted, rad (the foot turning about its ball).
    pitch: f32,
    swing: Option<Swing>,
}

/// Stance and swing of a foot at this frame, for measurements and tests.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FootState {
    pub planted: bool,
    /// The print (planted) or the landing target (swinging), on the floor.
    pub print: Vec3,
}

/// Feet, root and pelvis of a body that stands, walks or turns.
#[derive(Debug, Clone, PartialEq)]
pub struct Locomotion {
    /// The body's floor origin (between the feet at rest), world.
    pub root: Vec3,
    /// Facing, yaw about +Y (the project's convention).
    pub heading: f32,
    /// Current horizontal velocity, world, m/s.
    pub velocity: Vec3,
    target_velocity: Vec3,
    /// Heading rate, rad/s (positive turns left).
    pub turn_rate: f32,
    /// Stride phase 0..1 of the left foot (the right is half a cycle on).
    phase: f32,
    walking: bool,
    feet: [Foot; 2],
    /// Whether a leg fell short of its foot in the last pose.
    reach_missed: bool,
    pelvis_y: Option<f32>,
    last_dt: f32,
    /// The walker's own stride, when a drone's gait gives it: period (s)
    /// and phase (0..1, 0 when the left foot passes the right).
    clock: Option<(f32, f32)>,
}

/// How fast the walk cycle is pulled onto a given stride clock: the phase
/// error left after `t` seconds is `exp(−t / PHASE_LOCK_S)`.
const PHASE_LOCK_S: f32 = 0.25;

impl Locomotion {
    /// Standing at `root` (on the floor) facing `heading`.
    #[must_use]
    pub fn new(rig: &Rig, root: Vec3, heading: f32) -> Locomotion {
        let mut l = Locomotion {
            root: Vec3::new(root.x, 0.0, root.z),
            heading,
            velocity: Vec3::ZERO,
            target_velocity: Vec3::ZERO,
            turn_rate: 0.0,
            phase: 0.0,
            walking: false,
            feet: [Foot {
                print: Vec3::ZERO,
                yaw: heading,
                pitch: 0.0,
                swing: None,
            }; 2],
            reach_missed: false,
            pelvis_y: None,
            last_dt: 0.0,
            clock: None,
        };
        for (i, side) in SIDES.into_iter().enumerate() {
            l.feet[i].print = l.rest_print(rig, side, l.root, heading);
        }
        l
    }

    /// Walk at `velocity` (world, horizontal part used), m/s.
    pub fn set_velocity(&mut self, velocity: Vec3) {
        let v = Vec3::new(velocity.x, 0.0, velocity.z);
        self.target_velocity = if v.is_finite() { v } else { Vec3::ZERO };
    }

    /// Walk in step with a stride clock — period (s) and phase (0..1, 0 when
    /// the left foot passes the right), as a drone's gait gives them — or
    /// (`None`, or a period outside 0.6–2 s) at the gait relation's own
    /// cadence.
    pub fn set_stride_clock(&mut self, clock: Option<(f32, f32)>) {
        self.clock = clock.filter(|(p, ph)| ph.is_finite() && (0.6..=2.0).contains(p));
    }

    /// Turn at `rate` rad/s (positive: left).
    pub fn set_turn_rate(&mut self, rate: f32) {
        self.turn_rate = if rate.is_finite() { rate } else { 0.0 };
    }

    /// Both feet planted at their rest prints and no motion asked.
    #[must_use]
    pub fn settled(&self, rig: &Rig) -> bool {
        self.target_velocity == Vec3::ZERO
            && self.velocity == Vec3::ZERO
            && self.turn_rate == 0.0
            && SIDES.iter().enumerate().all(|(i, &s)| {
                self.feet[i].swing.is_none() && !self.needs_step(rig, i, s, SETTLE_YAW)
            })
    }

    #[must_use]
    pub fn foot(&self, side: Side) -> FootState {
        let f = &self.feet[usize::from(side == Side::Right)];
        FootState {
            planted: f.swing.is_none(),
            print: f.swing.map_or(f.print, |s| s.to),
        }
    }

    /// Whether the legs could not reach their feet in the last pose.
    #[must_use]
    pub fn reach_missed(&self) -> bool {
        self.reach_missed
    }

    fn rest_print(&self, rig: &Rig, side: Side, root: Vec3, heading: f32) -> Vec3 {
        let a = rig.rest(Part::leg(side)[2]);
        root + yaw_quat(heading) * Vec3::new(a.x, 0.0, a.z)
    }

    /// Stepping sideways, each foot lands half a side-step further out, so
    /// the feet close to a hip width apart and never cross.
    fn spread(&self, rig: &Rig, side: Side, heading: f32) -> Vec3 {
        let v = self.velocity.length();
        if v < 1e-3 {
            return Vec3::ZERO;
        }
        let left = yaw_quat(heading) * Vec3::X;
        let lateral = (self.velocity / v).dot(left).abs();
        let (s, _) = self.stride(rig);
        let out = if side == Side::Left { left } else { -left };
        out * (0.5 * s * lateral)
    }

    /// Whether foot `i` is off its rest print by more than the tolerance: a
    /// yaw of `yaw_tol`, or the distance a foot that far round would be.
    fn needs_step(&self, rig: &Rig, i: usize, side: Side, yaw_tol: f32) -> bool {
        let want = self.rest_print(rig, side, self.root, self.heading);
        let f = &self.feet[i];
        let a = rig.rest(Part::leg(side)[2]);
        let dist_tol = SETTLE_DIST + a.x.hypot(a.z) * yaw_tol;
        (f.print - want).length() > dist_tol || wrap_angle(f.yaw - self.heading).abs() > yaw_tol
    }

    /// Step length (m) and stride period (s) at the current velocity.
    fn stride(&self, rig: &Rig) -> (f32, f32) {
        let v = self.velocity.length();
        let leg = rig.measures.leg_length;
        let mut s = MOCAP.step_length(v, leg);
        if v > 1e-3 {
            let fwd = yaw_quat(self.heading) * Vec3::Z;
            let dir = self.velocity / v;
            let along = dir.dot(fwd);
            if along < 0.0 {
                // People step shorter backwards (about 85% at the same speed).
                s *= 1.0 + 0.15 * along;
            }
            // Sideways steps are side-steps: no longer than a quarter leg.
            let lateral = (1.0 - along * along).max(0.0).sqrt();
            let cap = 0.25 * leg;
            if lateral * s > cap {
                s = cap / lateral;
            }
        }
        // Slow walking: steps no slower than 0.9 s each (the relation asks
        // 0.79 s at 0.5 m/s; slower than that, steps shorten instead).
        let t_step = if v > 1e-3 { (s / v).min(0.9) } else { 0.9 };
        (s, 2.0 * t_step)
    }

    /// Fraction of the stride a foot is planted: about 0.62 when strolling,
    /// 0.56 at 2 m/s (Perry, "Gait Analysis", 1992: 60% at normal speed).
    fn duty(&self) -> f32 {
        (0.64 - 0.04 * self.velocity.length()).clamp(0.55, 0.64)
    }

    /// Advances by `dt` seconds and poses the pelvis and legs in `pose`
    /// (which holds the upper body's locals already, or rest).
    pub fn advance(&mut self, rig: &Rig, dt: f32, pose: &mut Pose) {
        let dt = dt.clamp(0.0, 0.1);
        self.last_dt = dt;
        let walk_ok = rig.body.missing_for_walking().is_empty();
        let mut target = if walk_ok {
            self.target_velocity
        } else {
            Vec3::ZERO
        };
        // Start walking only from planted feet (a spot step finishes first).
        if !self.walking && self.feet.iter().any(|f| f.swing.is_some()) {
            target = Vec3::ZERO;
        }
        let dv = target - self.velocity;
        let max = ACCEL * dt;
        self.velocity += if dv.length() > max {
            dv.normalize() * max
        } else {
            dv
        };
        if self.velocity.length() < 0.02 && target == Vec3::ZERO {
            self.velocity = Vec3::ZERO;
        }
        self.root += self.velocity * dt;
        self.heading += self.turn_rate * dt;
        self.feet_and_pose(rig, dt, walk_ok, pose);
    }

    /// Like [`Locomotion::advance`], but the root, heading, velocity and
    /// turn rate are given (by a drone's prediction, say) instead of
    /// integrated: the feet still lock and step to keep up. A jump of more
    /// than a metre puts the feet under the body anew.
    #[allow(clippy::too_many_arguments)]
    pub fn follow(
        &mut self,
        rig: &Rig,
        dt: f32,
        root: Vec3,
        heading: f32,
        velocity: Vec3,
        turn_rate: f32,
        pose: &mut Pose,
    ) {
        let dt = dt.clamp(0.0, 0.1);
        let ok = root.is_finite()
            && heading.is_finite()
            && velocity.is_finite()
            && turn_rate.is_finite();
        if ok {
            let root = Vec3::new(root.x, 0.0, root.z);
            if (root - self.root).length() > 1.0 {
                *self = Locomotion::new(rig, root, heading);
            }
            let v = Vec3::new(velocity.x, 0.0, velocity.z);
            let v = if v.length() < 0.02 { Vec3::ZERO } else { v };
            self.root = root;
            self.heading = heading;
            self.velocity = v;
            self.target_velocity = v;
            self.turn_rate = turn_rate;
        }
        self.last_dt = dt;
        let walk_ok = rig.body.missing_for_walking().is_empty();
        self.feet_and_pose(rig, dt, walk_ok, pose);
    }

    fn feet_and_pose(&mut self, rig: &Rig, dt: f32, walk_ok: bool, pose: &mut Pose) {
        let moving = self.velocity != Vec3::ZERO;
        if moving && !self.walking {
            // One foot lifts at once, the other is mid-stance: the right
            // first when stepping off to the right (so the trailing foot
            // never swings across), else the left.
            self.walking = true;
            let left = yaw_quat(self.heading) * Vec3::X;
            let rightward = self.velocity.normalize_or_zero().dot(left) < -0.3;
            self.phase = (self.duty() - if rightward { 0.5 } else { 0.0 }).rem_euclid(1.0);
        }
        if self.walking {
            self.advance_gait(rig, dt);
            let swinging = self.feet.iter().any(|f| f.swing.is_some());
            if !moving && !swinging {
                self.walking = false;
            }
        } else if walk_ok {
            self.advance_spot(rig, dt);
        }
        self.pose_legs(rig, pose);
    }

    fn advance_gait(&mut self, rig: &Rig, dt: f32) {
        let (_, own) = self.stride(rig);
        let duty = self.duty();
        let period = self.clock.map_or(own, |c| c.0);
        self.phase = (self.phase + dt / period).rem_euclid(1.0);
        if let Some((_, at)) = self.clock {
            // The left foot is mid-swing when it passes the right.
            let target = (1.0 + duty) / 2.0 + at;
            let err = (target - self.phase + 0.5).rem_euclid(1.0) - 0.5;
            let pull = 1.0 - (-dt / PHASE_LOCK_S).exp();
            self.phase = (self.phase + err * pull).rem_euclid(1.0);
        }
        let moving = self.velocity != Vec3::ZERO;
        for (i, side) in SIDES.into_iter().enumerate() {
            let psi = (self.phase + 0.5 * i as f32).rem_euclid(1.0);
            let in_swing = psi >= duty;
            let other_planted = self.feet[1 - i].swing.is_none();
            // Landing target: the floor under this hip at this foot's next
            // mid-stance (or its rest print if the body has stopped).
            let ahead = ((1.0 - psi) + duty / 2.0) * period;
            let heading = self.heading + self.turn_rate * ahead;
            let root = self.root + self.velocity * ahead;
            let to = self.rest_print(rig, side, root, heading) + self.spread(rig, side, heading);
            let foot = &mut self.feet[i];
            match (&mut foot.swing, in_swing) {
                (None, true) => {
                    // Lift unless stopping and already where it belongs.
                    let at_rest = (foot.print - to).length() < SETTLE_DIST
                        && wrap_angle(foot.yaw - heading).abs() < SETTLE_YAW;
                    if other_planted && (moving || !at_rest) && psi < duty + 0.1 {
                        let (from_ankle, _) = Self::planted_ankle(rig, side, foot, foot.pitch);
                        foot.swing = Some(Swing {
                            from: foot.print,
                            from_yaw: foot.yaw,
                            from_ankle,
                            from_pitch: foot.pitch,
                            u: 0.0,
                            to,
                            to_yaw: heading,
                            left: (1.0 - psi) * period,
                        });
                    }
                }
                (Some(s), true) => {
                    s.u = (psi - duty) / (1.0 - duty);
                    s.to = to;
                    s.to_yaw = heading;
                    s.left = (1.0 - psi) * period;
                }
                (Some(s), false) => {
                    foot.print = s.to;
                    foot.yaw = s.to_yaw;
                    foot.pitch = 0.0;
                    foot.swing = None;
                }
                (None, false) => {}
            }
            if self.feet[i].swing.is_none() {
                let r = self.roll(psi.min(duty), duty);
                self.feet[i].pitch = r;
            }
        }
    }

    fn advance_spot(&mut self, rig: &Rig, dt: f32) {
        // A heel still risen from walking comes down (the ball stays put).
        for f in &mut self.feet {
            f.pitch = if f.pitch > 0.0 {
                (f.pitch - 2.0 * dt).max(0.0)
            } else {
                (f.pitch + 2.0 * dt).min(0.0)
            };
        }
        let turning = self.turn_rate != 0.0;
        let yaw_tol = if turning { TURN_TWIST } else { SETTLE_YAW };
        for (i, side) in SIDES.into_iter().enumerate() {
            if let Some(s) = &mut self.feet[i].swing {
                s.u = (s.u + dt / SPOT_STEP).min(1.0);
                let ahead = (1.0 - s.u) * SPOT_STEP;
                let heading = self.heading + self.turn_rate * ahead;
                s.to = {
                    let a = rig.rest(Part::leg(side)[2]);
                    self.root + yaw_quat(heading) * Vec3::new(a.x, 0.0, a.z)
                };
                s.to_yaw = heading;
                s.left = ahead;
                if s.u >= 1.0 {
                    let s = *s;
                    self.feet[i].print = s.to;
                    self.feet[i].yaw = s.to_yaw;
                    self.feet[i].swing = None;
                }
            }
        }
        if self.feet.iter().any(|f| f.swing.is_some()) {
            return;
        }
        // Phase 2 of a turn (or settling): the foot on the turning side
        // first, else the one further off.
        let order: [usize; 2] = if self.turn_rate < 0.0 { [1, 0] } else { [0, 1] };
        for i in order {
            let side = SIDES[i];
            if self.needs_step(rig, i, side, yaw_tol) {
                let f = self.feet[i];
                let (from_ankle, _) = Self::planted_ankle(rig, side, &f, f.pitch);
                self.feet[i].swing = Some(Swing {
                    from: f.print,
                    from_yaw: f.yaw,
                    from_ankle,
                    from_pitch: f.pitch,
                    u: 0.0,
                    to: f.print,
                    to_yaw: f.yaw,
                    left: SPOT_STEP,
                });
                break;
            }
        }
    }

    fn pose_legs(&mut self, rig: &Rig, pose: &mut Pose) {
        let targets = self.ankle_targets(rig);
        let fwd = yaw_quat(self.heading) * Vec3::Z;
        // Which foot leads, −1..1, for pelvic rotation and arm swing.
        let (s, _) = self.stride(rig);
        let lead = ((targets[0].0 - targets[1].0).dot(fwd) / s.max(0.3)).clamp(-1.0, 1.0);
        let amp = 0.05 * (self.velocity.length() / 1.4).min(1.5);
        // The leading leg's hip goes forward: a left lead turns the pelvis
        // right (negative yaw), by up to about 4°.
        let twist = -amp * lead;
        let pelvis_rot = yaw_quat(self.heading + twist);
        let rest_pelvis = rig.rest(Part::Pelvis);
        let mut pelvis =
            self.root + yaw_quat(self.heading) * Vec3::new(rest_pelvis.x, 0.0, rest_pelvis.z);
        // The highest pelvis every planted or landing foot can reach.
        let mut y = rest_pelvis.y;
        for (i, side) in SIDES.into_iter().enumerate() {
            let [hip, knee, ankle, _] = Part::leg(side);
            let reach = 0.98
                * ((rig.rest(knee) - rig.rest(hip)).length()
                    + (rig.rest(ankle) - rig.rest(knee)).length());
            let hip_off = rig.rest(hip) - rest_pelvis;
            let hip_xz = pelvis + pelvis_rot * Vec3::new(hip_off.x, 0.0, hip_off.z);
            let ankle_h = rig.rest(ankle).y;
            let limit = |print: Vec3, hip: Vec3| {
                let d = Vec3::new(print.x - hip.x, 0.0, print.z - hip.z).length();
                ankle_h + (reach * reach - d * d).max(0.0).sqrt() - hip_off.y
            };
            let f = &self.feet[i];
            let lim = match f.swing {
                // A planted foot's ankle may have risen with its heel.
                None => {
                    let (a, _) = targets[i];
                    limit(a, hip_xz) + (a.y - ankle_h)
                }
                // A swinging foot only asks to be reachable where it will
                // land (the hip will have moved on by then), its pull
                // growing as it nears the floor so the pelvis never drops
                // at a touchdown.
                // Near the floor (leaving it or landing) it must also reach
                // where it is now.
                Some(s) => {
                    let hip_then = hip_xz + self.velocity * s.left;
                    let (land, _) = self.landing(rig, side, &s);
                    let landing = (1.0 - s.u) * (1.0 - s.u) * 0.3;
                    let near_floor = (4.0 * s.u * (1.0 - s.u)).powi(2) * 0.3;
                    let (now, _) = targets[i];
                    let lift = now.y - ankle_h;
                    (limit(land, hip_then) + (land.y - ankle_h) + landing)
                        .min(limit(now, hip_xz) + lift + near_floor)
                }
            };
            y = y.min(lim);
        }
        // Down at once when a foot needs it; up no faster than 0.5 m/s, so
        // a foot leaving the floor behind does not jolt the pelvis upward.
        if let Some(prev) = self.pelvis_y {
            y = y.min(prev + 0.5 * self.last_dt);
        }
        self.pelvis_y = Some(y);
        pelvis.y = y;
        pose.root_pos = pelvis;
        pose.root_rot = pelvis_rot;
        // Shoulders turn back against the pelvis; the arms swing against
        // the legs (the left arm forward with the right foot).
        pose.set(Part::UpperBack, Quat::from_rotation_y(-1.2 * twist));
        let swing = 0.45 * (s / 0.75).min(1.3) * (self.velocity.length() / 1.0).min(1.0);
        // Forward flexion of a hanging arm is a negative turn about +X.
        for (side, sign) in [(Side::Left, 1.0f32), (Side::Right, -1.0)] {
            let [sh, el, _, _] = Part::arm(side);
            pose.set(sh, Quat::from_rotation_x(sign * swing * lead));
            pose.set(el, Quat::from_rotation_x(-0.15 - 0.25 * swing));
        }
        // A swinging foot that falls short only lifts a little early; a
        // planted one that does would slide, and is reported.
        self.reach_missed = false;
        let w = rig.world(pose);
        for (i, side) in SIDES.into_iter().enumerate() {
            let (mut p, r) = targets[i];
            if self.feet[i].swing.is_some() {
                // A swinging foot out of a bent leg's reach (just after
                // toe-off, behind the hip) rises until it is in reach, so
                // the knee flexes through the swing instead of snapping
                // straight.
                let [hip, knee, ankle, _] = Part::leg(side);
                let reach = 0.96
                    * ((rig.rest(knee) - rig.rest(hip)).length()
                        + (rig.rest(ankle) - rig.rest(knee)).length());
                let h = w.pos(hip);
                let d = Vec3::new(p.x - h.x, 0.0, p.z - h.z).length();
                if d < reach {
                    p.y = p.y.max(h.y - (reach * reach - d * d).sqrt());
                }
            }
            let ok = limb::leg_to(rig, pose, side, p, r);
            if !ok && self.feet[i].swing.is_none() {
                self.reach_missed = true;
            }
        }
    }
}
