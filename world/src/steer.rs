//! Steering from input: the keys a person holds (and where they look) turned
//! into an avatar's motion, for participants whose pilot the host runs (the
//! browser page sends its keys, not positions; issue 7).
//!
//! This is direct control (the paper's §4): velocity and turn rate come from
//! the keys exactly, never from differentiating positions, and between input
//! changes the avatar walks the exact circle (or line) that the drones'
//! circle model predicts, so a [`Steer`] sends an update only when the keys
//! change, at a wall, or on the heartbeat.

use glam::{Vec2, Vec3};
use serde::{Deserialize, Serialize};

use crate::objects::Room;
use crate::objects::room::Bounds;
use crate::reckon::pilot::{PilotReckoner, Policy, Update};
use crate::reckon::predict::{Model, along_circle};
use crate::state::Viewpoint;

/// Walking speed forward, m/s (a comfortable walk).
pub const WALK_SPEED: f32 = 1.4;
/// Speed forward with the run key held, m/s.
pub const RUN_SPEED: f32 = 2.8;
/// Speed walking backwards, m/s.
pub const BACK_SPEED: f32 = 0.7;
/// Speed stepping sideways, m/s.
pub const SIDESTEP_SPEED: f32 = 0.8;
/// Turn rate with a turn key held, rad/s (90°/s).
pub const TURN_RATE: f32 = std::f32::consts::FRAC_PI_2;
/// How far a steered avatar keeps from the room's walls, metres.
pub const WALL_MARGIN: f32 = 0.25;
/// Furthest the head looks aside or up and down, degrees (what
/// `anim::Character::look` accepts).
pub const MAX_LOOK_DEG: f32 = 80.0;

/// Which keys are down. JSON: `{"forward":true,"turn_left":true}`, absent
/// keys are up.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(default)]
pub struct Keys {
    pub forward: bool,
    pub back: bool,
    pub turn_left: bool,
    pub turn_right: bool,
    pub step_left: bool,
    pub step_right: bool,
    pub run: bool,
}

impl Keys {
    /// Velocity in the walker's frame (+X left, +Z ahead), m/s, and turn
    /// rate (positive turns left), rad/s. Opposite keys cancel.
    #[must_use]
    pub fn rates(self) -> (Vec3, f32) {
        let ahead = match (self.forward, self.back) {
            (true, false) if self.run => RUN_SPEED,
            (true, false) => WALK_SPEED,
            (false, true) => -BACK_SPEED,
            _ => 0.0,
        };
        let aside = match (self.step_left, self.step_right) {
            (true, false) => SIDESTEP_SPEED,
            (false, true) => -SIDESTEP_SPEED,
            _ => 0.0,
        };
        let turn = match (self.turn_left, self.turn_right) {
            (true, false) => TURN_RATE,
            (false, true) => -TURN_RATE,
            _ => 0.0,
        };
        (Vec3::new(aside, 0.0, ahead), turn)
    }
}

/// A participant's pilot run from its input: where it is, what it holds
/// down, and the dead reckoning that decides what the drones are told.
#[derive(Debug, Clone)]
pub struct Steer {
    vp: Viewpoint,
    keys: Keys,
    /// The walkable floor (the room's bounds less the margin), if any.
    floor: Option<(Vec2, Vec2)>,
    reckoner: PilotReckoner,
    /// The pilot's clock at `vp`, microseconds.
    t_us: u64,
}

impl Steer {
    /// A pilot standing at `start` at pilot time `t_us`, kept inside
    /// `bounds` (less [`WALL_MARGIN`]) when given.
    #[must_use]
    pub fn new(start: Viewpoint, bounds: Option<&Bounds>, policy: Policy, t_us: u64) -> Self {
        let floor = bounds.map(|b| {
            let m = Vec2::splat(WALL_MARGIN);
            let (lo, hi) = (b.min + m, b.max - m);
            // A room narrower than two margins: its middle line.
            (lo.min((b.min + b.max) / 2.0), hi.max((b.min + b.max) / 2.0))
        });
        let mut vp = start;
        if let Some((lo, hi)) = floor {
            vp.pos_world = clamp_floor(vp.pos_world, lo, hi);
        }
        Self {
            vp,
            keys: Keys::default(),
            floor,
            reckoner: PilotReckoner::new(Model::Circle, policy),
            t_us,
        }
    }

    /// Where the avatar is and faces at the last step.
    #[must_use]
    pub fn viewpoint(&self) -> Viewpoint {
        self.vp
    }

    #[must_use]
    pub fn keys(&self) -> Keys {
        self.keys
    }

    /// World velocity and turn rate now: the keys' rates, less any part
    /// that would walk into a wall the avatar stands at.
    #[must_use]
    pub fn rates(&self) -> (Vec3, f32) {
        let (v_local, w) = self.keys.rates();
        let mut v = self.vp.left() * v_local.x + self.vp.forward() * v_local.z;
        if let Some((lo, hi)) = self.floor {
            let p = self.vp.pos_world;
            // At a wall (within a millimetre), no speed into it.
            if (p.x <= lo.x + 1e-3 && v.x < 0.0) || (p.x >= hi.x - 1e-3 && v.x > 0.0) {
                v.x = 0.0;
            }
            if (p.z <= lo.y + 1e-3 && v.z < 0.0) || (p.z >= hi.y - 1e-3 && v.z > 0.0) {
                v.z = 0.0;
            }
        }
        (v, w)
    }

    /// Walks on to pilot time `t_us` with the current rates (the exact
    /// circle), then runs the dead reckoning there. Earlier times are
    /// ignored.
    pub fn advance(&mut self, t_us: u64) -> Option<Update> {
        if t_us < self.t_us {
            return None;
        }
        let dt = (t_us - self.t_us) as f32 * 1e-6;
        let (v, w) = self.rates();
        // Walking into a wall part-way through the step: stop at it (the
        // next step's rates have no speed into it, and the reckoner sends
        // that as an input change).
        let mut p = along_circle(self.vp.pos_world, v, w, dt);
        if let Some((lo, hi)) = self.floor {
            p = clamp_floor(p, lo, hi);
        }
        self.vp = Viewpoint::new(p, self.vp.heading + w * dt);
        self.t_us = t_us;
        let (v, w) = self.rates();
        self.reckoner
            .direct(t_us, self.vp.pos_world, self.vp.heading, v, w)
    }

    /// New keys at pilot time `t_us`: walks on to then with the old ones,
    /// then tells the drones of the new motion at once.
    pub fn input(&mut self, t_us: u64, keys: Keys) -> Option<Update> {
        let walked = self.advance(t_us);
        if keys == self.keys {
            return walked;
        }
        self.keys = keys;
        let (v, w) = self.rates();
        self.reckoner
            .direct(self.t_us, self.vp.pos_world, self.vp.heading, v, w)
            .or(walked)
    }
}

/// Where a steered participant first stands: 3 m in front of the room's
/// first slideboard, facing it, the n-th newcomer half a metre further
/// along a row of five so that newcomers do not stand in each other;
/// without a board, the middle of the room facing +Z.
#[must_use]
pub fn spawn_point(room: &Room, n: u64) -> Viewpoint {
    let along = ((n % 5) as f32 - 2.0) * 0.5;
    match room.boards.values().next() {
        Some(b) => {
            let normal = b.normal_world();
            let side = Vec3::Y.cross(normal);
            let p = b.position + normal * 3.0 + side * along;
            Viewpoint::new(Vec3::new(p.x, 0.0, p.z), (-normal.x).atan2(-normal.z))
        }
        None => {
            let c = (room.bounds.min + room.bounds.max) / 2.0;
            Viewpoint::new(Vec3::new(c.x + along, 0.0, c.y), 0.0)
        }
    }
}

fn clamp_floor(p: Vec3, lo: Vec2, hi: Vec2) -> Vec3 {
    Vec3::new(p.x.clamp(lo.x, hi.x), p.y, p.z.clamp(lo.y, hi.y))
}

/// A head look from input angles (degrees), clamped to what a head does:
/// yaw (positive left) and pitch (positive up), each within
/// ±[`MAX_LOOK_DEG`]. `None` for non-finite input.
#[must_use]
pub fn look(yaw_deg: f32, pitch_deg: f32) -> Option<(f32, f32)> {
    (yaw_deg.is_finite() && pitch_deg.is_finite()).then(|| {
        (
            yaw_deg.clamp(-MAX_LOOK_DEG, MAX_LOOK_DEG),
            pitch_deg.clamp(-MAX_LOOK_DEG, MAX_LOOK_DEG),
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::reckon::Drone;
    use crate::reckon::pilot::Reason;

    const SEC: u64 = 1_000_000;

    fn room() -> Bounds {
        Bounds {
            min: Vec2::new(-5.0, -5.0),
            max: Vec2::new(5.0, 5.0),
            floor: 0.0,
        }
    }

    fn keys(f: impl FnOnce(&mut Keys)) -> Keys {
        let mut k = Keys::default();
        f(&mut k);
        k
    }

    #[test]
    fn keys_give_speeds_and_turn_rates_and_opposites_cancel() {
        assert_eq!(Keys::default().rates(), (Vec3::ZERO, 0.0));
        let (v, w) = keys(|k| k.forward = true).rates();
        assert_eq!((v, w), (Vec3::new(0.0, 0.0, WALK_SPEED), 0.0));
        let (v, _) = keys(|k| {
            k.forward = true;
            k.run = true;
        })
        .rates();
        assert_eq!(v.z, RUN_SPEED);
        assert_eq!(keys(|k| k.back = true).rates().0.z, -BACK_SPEED);
        assert_eq!(keys(|k| k.step_left = true).rates().0.x, SIDESTEP_SPEED);
        assert_eq!(keys(|k| k.turn_left = true).rates().1, TURN_RATE);
        assert_eq!(keys(|k| k.turn_right = true).rates().1, -TURN_RATE);
        let both = keys(|k| {
            k.forward = true;
            k.back = true;
            k.turn_left = true;
            k.turn_right = true;
        });
        assert_eq!(both.rates(), (Vec3::ZERO, 0.0));
    }

    #[test]
    fn forward_walks_along_the_heading_at_walking_speed() {
        let start = Viewpoint::new(Vec3::ZERO, std::f32::consts::FRAC_PI_2);
        let mut s = Steer::new(start, Some(&room()), Policy::default(), 0);
        s.input(0, keys(|k| k.forward = true));
        for i in 1..=60 {
            s.advance(i * SEC / 60);
        }
        // Heading +90° faces +X.
        let p = s.viewpoint().pos_world;
        assert!((p - Vec3::new(WALK_SPEED, 0.0, 0.0)).length() < 1e-4, "{p}");
        let (v, w) = s.rates();
        assert!((v - Vec3::X * WALK_SPEED).length() < 1e-5 && w == 0.0);
    }

    #[test]
    fn walking_while_turning_is_a_circle_of_the_rates_radius() {
        let mut s = Steer::new(Viewpoint::new(Vec3::ZERO, 0.0), None, Policy::default(), 0);
        s.input(
            0,
            keys(|k| {
                k.forward = true;
                k.turn_left = true;
            }),
        );
        let r = WALK_SPEED / TURN_RATE;
        // Turning left from heading 0 (facing +Z): the centre is on the left.
        let centre = Vec3::new(r, 0.0, 0.0);
        for i in 1..=240 {
            s.advance(i * SEC / 60);
            let d = (s.viewpoint().pos_world - centre).length();
            assert!((d - r).abs() < 1e-3, "off the circle by {}", d - r);
        }
        // Four seconds at 90°/s: a full turn, back at the start.
        assert!(s.viewpoint().pos_world.length() < 1e-3);
    }

    /// The drones, told only what the steer sends, show the avatar exactly
    /// where it is at every frame: the update goes out when the keys
    /// change, not when the drift is noticed.
    #[test]
    fn a_drone_told_only_the_updates_stays_on_the_avatar() {
        let policy = Policy::default();
        let mut s = Steer::new(Viewpoint::new(Vec3::ZERO, 0.3), Some(&room()), policy, 0);
        let mut drone = Drone::new(Model::Circle);
        let mut sent = Vec::new();
        let script = [
            (0, keys(|k| k.forward = true)),
            (
                SEC,
                keys(|k| {
                    k.forward = true;
                    k.turn_left = true;
                }),
            ),
            (2 * SEC + SEC / 3, keys(|k| k.step_right = true)),
            (3 * SEC, keys(|k| k.turn_right = true)),
            (4 * SEC, Keys::default()),
        ];
        let mut worst: f32 = 0.0;
        let mut next = 0;
        for frame in 0..=(5 * 60) {
            let t = frame * SEC / 60;
            while let Some(&(at, k)) = script.get(next).filter(|(at, _)| *at <= t) {
                next += 1;
                if let Some(u) = s.input(at, k) {
                    drone.receive(u.state, at as f64 * 1e-6);
                    sent.push(u.reason);
                }
            }
            if let Some(u) = s.advance(t) {
                drone.receive(u.state, t as f64 * 1e-6);
                sent.push(u.reason);
            }
            // The prediction, without the glide the drone adds to smooth
            // a kink in velocity (which lags by design, a few centimetres).
            let (p, h) = drone.predicted(t as f64 * 1e-6).unwrap();
            let vp = s.viewpoint();
            worst = worst.max((p - vp.pos_world).length());
            assert!(
                crate::angle::wrap_angle(h - vp.heading).abs() < 1e-3,
                "heading off at {t}"
            );
        }
        assert!(worst < 1e-3, "the drone was {worst} m off");
        // One update per input change (the first, a start or an input
        // change, and the stop), no drift corrections.
        assert_eq!(sent.len(), script.len(), "{sent:?}");
        assert!(!sent.contains(&Reason::Threshold), "{sent:?}");
        assert!(sent.contains(&Reason::Stop), "{sent:?}");
        let last = drone.state().unwrap();
        assert_eq!(last.velocity_world, Vec3::ZERO);
        assert_eq!(last.angular_velocity_world, Vec3::ZERO);
    }

    #[test]
    fn a_wall_stops_the_walk_and_the_drones_hear_of_it() {
        let start = Viewpoint::new(Vec3::new(0.0, 0.0, 4.0), 0.0);
        let mut s = Steer::new(start, Some(&room()), Policy::default(), 0);
        assert!(s.input(0, keys(|k| k.forward = true)).is_some());
        let mut updates = Vec::new();
        for i in 1..=120 {
            if let Some(u) = s.advance(i * SEC / 60) {
                updates.push(u);
            }
        }
        let p = s.viewpoint().pos_world;
        assert!((p.z - (5.0 - WALL_MARGIN)).abs() < 1e-4, "{p}");
        // Standing at the wall still holding forward: no speed, and the
        // drones were told so (a stop).
        assert_eq!(s.rates().0, Vec3::ZERO);
        let last = updates.last().expect("an update at the wall");
        assert_eq!(last.state.velocity_world, Vec3::ZERO);
        // Turning away lets it walk again.
        s.input(
            2 * SEC,
            keys(|k| {
                k.forward = true;
                k.turn_left = true;
            }),
        );
        for i in 121..=300 {
            s.advance(i * SEC / 60);
        }
        assert!(s.viewpoint().pos_world.z < 5.0 - WALL_MARGIN - 0.1);
    }

    #[test]
    fn a_start_outside_the_room_is_brought_in() {
        let s = Steer::new(
            Viewpoint::new(Vec3::new(40.0, 0.0, -9.0), 0.0),
            Some(&room()),
            Policy::default(),
            0,
        );
        let p = s.viewpoint().pos_world;
        assert_eq!((p.x, p.z), (5.0 - WALL_MARGIN, -5.0 + WALL_MARGIN));
    }

    #[test]
    fn newcomers_stand_before_the_board_facing_it() {
        let room = crate::scene::conference_room();
        let b = room.boards.values().next().unwrap();
        let a = spawn_point(&room, 0);
        let c = spawn_point(&room, 1);
        for vp in [a, c] {
            let to_board = (b.position - vp.pos_world).normalize();
            assert!(vp.forward().dot(Vec3::new(to_board.x, 0.0, to_board.z)) > 0.9);
            assert!(room.bounds.contains(vp.pos_world));
        }
        assert!((a.pos_world - c.pos_world).length() > 0.4);
    }

    #[test]
    fn looks_are_clamped_and_non_finite_ones_refused() {
        assert_eq!(look(10.0, -5.0), Some((10.0, -5.0)));
        assert_eq!(look(200.0, -95.0), Some((MAX_LOOK_DEG, -MAX_LOOK_DEG)));
        assert_eq!(look(f32::NAN, 0.0), None);
    }
}
