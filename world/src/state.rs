//! The avatar state that dead reckoning needs: what a pilot tells the drones,
//! and the [`Viewpoint`] (place and facing) a pilot samples it from.
//!
//! The wire carries exactly this value (crate `net`), so the fields are those
//! the predictors of `reckon` consume: position, orientation, their first
//! derivatives, the path curvature and a coarse motion state. Uses nothing
//! else in the crate.

use glam::{Quat, Vec3};
use serde::{Deserialize, Serialize};

/// A member's avatar, unique within a host's store for its whole life.
pub type AvatarId = u64;

/// What the avatar is doing, at the level animation works from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum MotionState {
    /// Standing still (may still turn its head).
    #[default]
    Still,
    /// Moving over the floor.
    Walking,
    /// Turning on the spot.
    Turning,
}

/// A pilot's sample of its avatar, in the sender's time base.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AvatarState {
    /// Sender's monotonic clock, microseconds since its own start.
    pub time_us: u64,
    /// Root position on the floor, world frame, metres.
    pub pos_world: Vec3,
    /// Body orientation, world frame (identity faces +Z).
    pub orientation: Quat,
    /// Linear velocity, world frame, m/s.
    pub velocity_world: Vec3,
    /// Linear acceleration, world frame, m/s² (for the quadratic models).
    #[serde(default)]
    pub acceleration_world: Vec3,
    /// Angular velocity, world frame, rad/s (axis × rate).
    pub angular_velocity_world: Vec3,
    /// Signed path curvature in the floor plane, 1/m (positive turns left).
    pub curvature: f32,
    pub motion: MotionState,
    /// The stride the drones should forecast, when the pilot sends one;
    /// `None` keeps the drones' last gait (or none, when not walking).
    #[serde(default)]
    pub gait: Option<Gait>,
    /// True when `gait` is absent because the avatar stopped striding (as
    /// opposed to "unchanged since the last update").
    pub gait_cleared: bool,
}

/// The periodic part of a walk — the sway of hips and facing with every
/// stride — as the pilot measured it, so drones can forecast it instead of
/// being corrected for it (issue 4: a 3° threshold chasing the sway is what
/// makes DIS models send 5–7 updates a second).
///
/// Each series is a Fourier pair per harmonic of the stride frequency
/// `f = 1 / period_s`: `[cos f, sin f, cos 2f, sin 2f]`, with phase zero at
/// `t_ref_us` (sender time). Offsets are in the walking frame (rotated with
/// the locomotion heading), so the forecast turns with the walker. Phase
/// zero is the left foot passing the right one in its swing (the right
/// foot's mid-stance): where the pilot sees the feet, the moment they
/// cross; else the moment the hips sway furthest right. So a drone's walk
/// cycle can run in step with the walker ([`Gait::stride_phase`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Gait {
    pub t_ref_us: u64,
    /// Stride period, milliseconds.
    pub period_ms: u16,
    /// Heading sway, in units of [`GAIT_UNIT`] radians (fixed point keeps
    /// an update small: the wire carries each as a varint of 1–3 bytes).
    pub yaw: [i16; 4],
    /// Root offset sway in units of [`GAIT_UNIT`] metres: lateral (+X, the
    /// walker's left), vertical, forward.
    pub sway: [[i16; 4]; 3],
}

/// The fixed-point unit of a gait's coefficients: 0.1 mm, or 0.0057°.
pub const GAIT_UNIT: f32 = 1e-4;

fn fixed(x: f32) -> i16 {
    (x / GAIT_UNIT)
        .round()
        .clamp(f32::from(i16::MIN), f32::from(i16::MAX)) as i16
}

impl Gait {
    /// Quantises a measured gait to what the wire carries.
    #[must_use]
    pub fn new(t_ref_us: u64, period_s: f32, yaw: [f32; 4], sway: [[f32; 4]; 3]) -> Self {
        Self {
            t_ref_us,
            period_ms: (period_s * 1000.0).round().clamp(1.0, f32::from(u16::MAX)) as u16,
            yaw: yaw.map(fixed),
            sway: sway.map(|s| s.map(fixed)),
        }
    }

    #[must_use]
    pub fn period_s(&self) -> f32 {
        f32::from(self.period_ms) / 1000.0
    }

    /// The stride phase at sender time `t_us`, 0..1: 0 when the left foot
    /// passes the right one.
    #[must_use]
    pub fn stride_phase(&self, t_us: u64) -> f32 {
        let dt = (t_us as f64 - self.t_ref_us as f64) * 1e-6;
        (dt / f64::from(self.period_s().max(1e-3))).rem_euclid(1.0) as f32
    }

    /// The harmonic basis at sender time `t_us`: `[cos, sin, cos 2, sin 2]`.
    #[must_use]
    pub fn basis(&self, t_us: u64) -> [f32; 4] {
        let dt = (t_us as f64 - self.t_ref_us as f64) * 1e-6;
        let w = std::f64::consts::TAU * dt / f64::from(self.period_s().max(1e-3));
        [
            w.cos() as f32,
            w.sin() as f32,
            (2.0 * w).cos() as f32,
            (2.0 * w).sin() as f32,
        ]
    }

    /// Heading sway (radians) and root offset (walking frame) at `t_us`.
    #[must_use]
    pub fn at(&self, t_us: u64) -> (f32, Vec3) {
        let b = self.basis(t_us);
        let dot =
            |c: &[i16; 4]| c.iter().zip(b).map(|(c, b)| f32::from(*c) * b).sum::<f32>() * GAIT_UNIT;
        (
            dot(&self.yaw),
            Vec3::new(dot(&self.sway[0]), dot(&self.sway[1]), dot(&self.sway[2])),
        )
    }
}

impl Default for AvatarState {
    fn default() -> Self {
        Self {
            time_us: 0,
            pos_world: Vec3::ZERO,
            orientation: Quat::IDENTITY,
            velocity_world: Vec3::ZERO,
            acceleration_world: Vec3::ZERO,
            angular_velocity_world: Vec3::ZERO,
            curvature: 0.0,
            motion: MotionState::Still,
            gait: None,
            gait_cleared: false,
        }
    }
}

/// What a state may claim: the wire's decoder (`net::codec`) refuses a
/// state beyond these, and a pilot bounds what it sends to them.
pub mod limits {
    /// Furthest from the origin a position may be, metres.
    pub const MAX_COORD: f32 = 100_000.0;
    /// Fastest an avatar may claim to move, m/s.
    pub const MAX_SPEED: f32 = 100.0;
    /// Fastest an avatar may claim to turn, rad/s.
    pub const MAX_TURN_RATE: f32 = 100.0;
    /// Tightest path curvature accepted, 1/m.
    pub const MAX_CURVATURE: f32 = 1_000.0;
    /// Largest acceleration an avatar may claim, m/s².
    pub const MAX_ACCELERATION: f32 = 1_000.0;
    /// Stride periods a gait may have, seconds.
    pub const GAIT_PERIOD_S: std::ops::RangeInclusive<f32> = 0.2..=5.0;
    /// Largest sway a gait may forecast (radians of yaw, metres of offset).
    pub const MAX_SWAY: f32 = 1.0;
}

impl Gait {
    /// Whether the wire accepts this gait ([`limits`]: its period and the
    /// size of every sway coefficient).
    #[must_use]
    pub fn within_limits(&self) -> bool {
        limits::GAIT_PERIOD_S.contains(&self.period_s())
            && self
                .yaw
                .iter()
                .chain(self.sway.iter().flatten())
                .all(|x| (f32::from(*x) * GAIT_UNIT).abs() <= limits::MAX_SWAY)
    }
}

impl AvatarState {
    /// This state with its rates held to [`limits`] and a gait beyond them
    /// replaced by "no stride" — what a pilot may send. A stalled sampler
    /// (samples bunched after a pause, a fit over a gap) can estimate
    /// absurd rates; the wire would refuse the whole state, and a host
    /// closes a session that keeps sending such states.
    #[must_use]
    pub fn bounded(mut self) -> Self {
        use limits::*;
        self.velocity_world = self.velocity_world.clamp_length_max(MAX_SPEED);
        self.acceleration_world = self.acceleration_world.clamp_length_max(MAX_ACCELERATION);
        self.angular_velocity_world = self.angular_velocity_world.clamp_length_max(MAX_TURN_RATE);
        self.curvature = self.curvature.clamp(-MAX_CURVATURE, MAX_CURVATURE);
        if self.gait.is_some_and(|g| !g.within_limits()) {
            self.gait = None;
            self.gait_cleared = true;
        }
        self
    }

    /// Every float this state holds, named, for validation of hostile input.
    pub fn floats(&self) -> impl Iterator<Item = (&'static str, f32)> {
        let p = self.pos_world;
        let q = self.orientation;
        let v = self.velocity_world;
        let a = self.acceleration_world;
        let w = self.angular_velocity_world;
        [
            ("pos_world", [p.x, p.y, p.z, 0.0]),
            ("orientation", [q.x, q.y, q.z, q.w]),
            ("velocity_world", [v.x, v.y, v.z, 0.0]),
            ("acceleration_world", [a.x, a.y, a.z, 0.0]),
            ("angular_velocity_world", [w.x, w.y, w.z, 0.0]),
            ("curvature", [self.curvature, 0.0, 0.0, 0.0]),
        ]
        .into_iter()
        .flat_map(|(name, xs)| xs.into_iter().map(move |x| (name, x)))
    }

    /// The avatar's heading (yaw about +Y, radians, 0 faces +Z).
    #[must_use]
    pub fn heading(&self) -> f32 {
        heading_of(self.orientation)
    }
}

/// The rotation about +Y by `yaw` radians.
#[must_use]
pub fn yaw_quat(yaw: f32) -> Quat {
    Quat::from_rotation_y(yaw)
}

/// The yaw about +Y of the direction `q` turns +Z onto.
#[must_use]
pub fn heading_of(q: Quat) -> f32 {
    let fwd = q * Vec3::Z;
    fwd.x.atan2(fwd.z)
}

/// Where a participant stands and which way it faces.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Viewpoint {
    /// Floor position, world frame, metres.
    pub pos_world: Vec3,
    /// Yaw about +Y, radians (0 faces +Z, positive turns left towards +X).
    pub heading: f32,
}

impl Viewpoint {
    #[must_use]
    pub fn new(pos_world: Vec3, heading: f32) -> Self {
        Self { pos_world, heading }
    }

    /// Unit vector the viewpoint faces, in the floor plane.
    #[must_use]
    pub fn forward(&self) -> Vec3 {
        Vec3::new(self.heading.sin(), 0.0, self.heading.cos())
    }

    /// Unit vector to the viewpoint's left, in the floor plane.
    #[must_use]
    pub fn left(&self) -> Vec3 {
        Vec3::new(self.heading.cos(), 0.0, -self.heading.sin())
    }

    /// A world point in this viewpoint's frame (+X left, +Z ahead).
    #[must_use]
    pub fn to_local(&self, p_world: Vec3) -> Vec3 {
        let d = p_world - self.pos_world;
        Vec3::new(d.dot(self.left()), d.y, d.dot(self.forward()))
    }

    /// `local` (a viewpoint in this one's frame) in the world.
    #[must_use]
    pub fn compose(&self, local: Viewpoint) -> Viewpoint {
        let p = self.pos_world
            + self.left() * local.pos_world.x
            + Vec3::Y * local.pos_world.y
            + self.forward() * local.pos_world.z;
        Viewpoint::new(p, self.heading + local.heading)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn heading_round_trips_through_yaw_quat() {
        for deg in [-170.0f32, -90.0, 0.0, 45.0, 90.0, 179.0] {
            let yaw = deg.to_radians();
            assert!((heading_of(yaw_quat(yaw)) - yaw).abs() < 1e-5, "{deg}");
        }
    }

    #[test]
    fn a_bounded_state_claims_nothing_beyond_the_limits() {
        let wild = AvatarState {
            velocity_world: Vec3::new(3e4, 0.0, -4e4),
            acceleration_world: Vec3::splat(1e7),
            angular_velocity_world: Vec3::Y * -377.0,
            curvature: 5e4,
            gait: Some(Gait::new(0, 1.0, [2.5, 0.0, 0.0, 0.0], [[0.0; 4]; 3])),
            ..AvatarState::default()
        };
        let b = wild.bounded();
        assert!((b.velocity_world.length() - limits::MAX_SPEED).abs() < 1e-3);
        // Direction kept: only the size is held.
        assert!(
            b.velocity_world
                .normalize()
                .dot(wild.velocity_world.normalize())
                > 0.999
        );
        assert!(b.acceleration_world.length() <= limits::MAX_ACCELERATION * 1.0001);
        assert!((b.angular_velocity_world.y + limits::MAX_TURN_RATE).abs() < 1e-3);
        assert_eq!(b.curvature, limits::MAX_CURVATURE);
        assert!(b.gait.is_none() && b.gait_cleared, "{b:?}");
        // A sane state is left as it is.
        let calm = AvatarState {
            velocity_world: Vec3::new(1.2, 0.0, 0.3),
            angular_velocity_world: Vec3::Y * 0.4,
            curvature: 0.3,
            gait: Some(Gait::new(0, 1.1, [0.1, 0.0, 0.02, 0.0], [[0.03; 4]; 3])),
            ..AvatarState::default()
        };
        assert_eq!(calm.bounded(), calm);
        let slow = Gait::new(0, 9.0, [0.0; 4], [[0.0; 4]; 3]);
        assert!(!slow.within_limits());
    }

    #[test]
    fn floats_cover_every_component() {
        let mut s = AvatarState::default();
        s.velocity_world.z = f32::NAN;
        let bad: Vec<_> = s.floats().filter(|(_, x)| !x.is_finite()).collect();
        assert_eq!(bad.len(), 1);
        assert_eq!(bad[0].0, "velocity_world");
        assert_eq!(AvatarState::default().floats().count(), 24);
    }
}
