//! The drone: predicts a remote avatar every frame from its latest update,
//! in the sender's time base, and glides onto each new update instead of
//! jumping (the paper left this undone).
//!
//! Clock: the sender's time is estimated from the smallest observed
//! `receipt − send` (which is the clock offset plus the fastest delivery)
//! and the one-way latency (half the round trip, when pings measure it).
//! The estimate slews at a bounded rate, so a new minimum never makes the
//! avatar jump.
//!
//! Convergence: when an update arrives, the difference between what the
//! drone was showing and what the new update predicts for the same instant
//! becomes an offset, position and velocity both (`o₀ + o₁·τ`), whose parts
//! decay to zero as `(1 − τ/T)²` and `(1 − τ/T_v)²`. The drawn path stays
//! continuous and so does its velocity, but for the deliberate pull `2·o₀/T`
//! towards the new prediction: the error starts shrinking at once (a
//! smoothstep would let it linger), and `T` — at least `blend_s`, default
//! 250 ms, longer for big corrections — keeps that pull under about 0.8 cm
//! per 60 Hz frame. The velocity part lets go sooner (`T_v` at least
//! 100 ms, longer when that would change a frame's step by more than the
//! position part leaves of 0.95 cm). A heading correction glides the same
//! way over at least two frames (33 ms), never turning the body more than 180°/s faster
//! than the prediction.

use std::collections::VecDeque;

use glam::Vec3;

use super::predict::{Model, predict};
use crate::angle::wrap_angle;
use crate::state::{AvatarState, Gait, yaw_quat};

/// Shortest glide onto a new update, seconds.
pub const DEFAULT_BLEND_S: f64 = 0.25;
/// Seconds of glide per metre of correction: the pull is `2·o₀/T`, so
/// 4.2 s/m keeps its change per 60 Hz frame under 0.8 cm.
const BLEND_S_PER_M: f64 = 4.2;
/// Half-width of the difference that measures velocities, seconds.
const EPS_S: f64 = 0.004;
/// Longest glide, seconds.
const MAX_BLEND_S: f64 = 1.5;
/// Shortest glide of a heading correction, seconds. Headings converge
/// faster than positions: a correction is at most a few degrees (the
/// threshold), and a walker's hips swing at about 100°/s with every stride,
/// so a 3° correction over two frames (at most 180°/s more for a moment) is
/// within what the body does anyway, while a longer glide keeps the error
/// on screen: over 250 ms it alone put every model's `head95` over 3° on
/// the CMU walks, and 33 ms instead of 100 lowers `ours`' by 0.3–0.7° at no
/// cost in updates. Bigger corrections glide longer
/// ([`MAX_GLIDE_TURN_RATE`]).
pub const HEADING_BLEND_S: f64 = 1.0 / 30.0;
/// Fastest extra turn a heading glide may show, rad/s (the pull of an
/// offset `o` over `T` starts at `2·o/T`, so `T ≥ 2·o/ω`): half a turn a
/// second, about as fast as a person turns on the spot.
pub const MAX_GLIDE_TURN_RATE: f64 = std::f64::consts::PI;
/// Shortest glide of the velocity part of a correction, seconds. The
/// drawn velocity stays continuous, but the old velocity it carries is
/// let go of sooner than the position offset: kept for the whole 250 ms
/// it carried the drawn path on along the old velocity (an accelerating
/// walker left behind by 1–4 cm beyond the prediction's own error).
pub const VELOCITY_BLEND_S: f64 = 0.1;
/// Largest change of step a correction may make in one 60 Hz frame, metres:
/// the position part's pull changes the step by `2·o₀/T·Δt` at once, the
/// velocity part's fade by about `2·o₁/T_v·Δt²` (half its starting
/// `4·o₁/T_v`, over the frame), and the velocity part glides as quickly as
/// what the position part leaves of this allows.
const MAX_STEP_CHANGE_M: f64 = 0.0095;
/// A 60 Hz frame, seconds.
const FRAME_S: f64 = 1.0 / 60.0;
/// How fast the clock estimate may change, seconds per second.
const CLOCK_SLEW: f64 = 0.05;
/// Updates over which the smallest delay is taken.
const DELAY_WINDOW: usize = 64;

#[derive(Debug, Clone, Default)]
struct Clock {
    delays: VecDeque<f64>,
    rtts: VecDeque<f64>,
    /// Offset applied at `since` (local − sender, seconds), moving towards
    /// `target` at [`CLOCK_SLEW`].
    applied: f64,
    target: f64,
    since: f64,
    ready: bool,
}

impl Clock {
    fn offset(&self, local_s: f64) -> f64 {
        let step = CLOCK_SLEW * (local_s - self.since).max(0.0);
        self.applied + (self.target - self.applied).clamp(-step, step)
    }

    fn latency(&self) -> f64 {
        let mut r: Vec<f64> = self.rtts.iter().copied().collect();
        if r.is_empty() {
            return 0.0;
        }
        r.sort_by(f64::total_cmp);
        r[r.len() / 2] / 2.0
    }

    fn retarget(&mut self, local_s: f64) {
        let min = self.delays.iter().copied().fold(f64::INFINITY, f64::min);
        let target = min - self.latency();
        if self.ready {
            self.applied = self.offset(local_s);
            self.since = local_s;
            self.target = target;
        } else {
            self.applied = target;
            self.target = target;
            self.since = local_s;
            self.ready = true;
        }
    }

    fn observe(&mut self, delay_s: f64, local_s: f64) {
        self.delays.push_back(delay_s);
        if self.delays.len() > DELAY_WINDOW {
            self.delays.pop_front();
        }
        self.retarget(local_s);
    }

    fn observe_rtt(&mut self, rtt_s: f64, local_s: f64) {
        self.rtts.push_back(rtt_s.max(0.0));
        if self.rtts.len() > 9 {
            self.rtts.pop_front();
        }
        if self.ready {
            self.retarget(local_s);
        }
    }
}

#[derive(Debug, Clone)]
pub struct Drone {
    model: Model,
    state: Option<AvatarState>,
    gait: Option<Gait>,
    clock: Clock,
    offset_pos: Vec3,
    offset_heading: f32,
    /// Velocity parts of the offset, per second.
    offset_vel: Vec3,
    offset_yaw_rate: f32,
    blend_start: f64,
    blend_dur: f64,
    heading_blend_dur: f64,
    velocity_blend_dur: f64,
    /// Shortest glide of a position correction, seconds.
    pub blend_s: f64,
    /// Shortest glide of a heading correction, seconds.
    pub heading_blend_s: f64,
    /// Shortest glide of the velocity part of a correction, seconds.
    pub velocity_blend_s: f64,
}

/// `(pos, heading)` of `f` differentiated at `t`.
fn rate(f: impl Fn(f64) -> Option<(Vec3, f32)>, t: f64) -> Option<(Vec3, f32)> {
    let (a, ha) = f(t - EPS_S)?;
    let (b, hb) = f(t + EPS_S)?;
    let k = (1.0 / (2.0 * EPS_S)) as f32;
    Some(((b - a) * k, wrap_angle(hb - ha) * k))
}

impl Drone {
    #[must_use]
    pub fn new(model: Model) -> Self {
        Self {
            model,
            state: None,
            gait: None,
            clock: Clock::default(),
            offset_pos: Vec3::ZERO,
            offset_heading: 0.0,
            offset_vel: Vec3::ZERO,
            offset_yaw_rate: 0.0,
            blend_start: 0.0,
            blend_dur: DEFAULT_BLEND_S,
            heading_blend_dur: HEADING_BLEND_S,
            velocity_blend_dur: VELOCITY_BLEND_S,
            blend_s: DEFAULT_BLEND_S,
            heading_blend_s: HEADING_BLEND_S,
            velocity_blend_s: VELOCITY_BLEND_S,
        }
    }

    /// The latest update applied.
    #[must_use]
    pub fn state(&self) -> Option<&AvatarState> {
        self.state.as_ref()
    }

    /// The walker's stride at `local_s`, as the gait the drone holds says:
    /// period (s) and phase (0..1, 0 when the left foot passes the right);
    /// `None` without a gait. A host's walk cycle runs on it.
    #[must_use]
    pub fn stride(&self, local_s: f64) -> Option<(f32, f32)> {
        let g = self.gait.as_ref()?;
        Some((g.period_s(), g.stride_phase(self.sender_time_us(local_s))))
    }

    /// The sender's clock as this drone estimates it at `local_s`, µs.
    #[must_use]
    pub fn sender_time_us(&self, local_s: f64) -> u64 {
        ((local_s - self.clock.offset(local_s)).max(0.0) * 1e6).round() as u64
    }

    /// A round trip to the sender measured (by pings), seconds.
    pub fn observe_rtt(&mut self, rtt_s: f64, local_s: f64) {
        self.clock.observe_rtt(rtt_s, local_s);
    }

    /// The latest update's prediction at `local_s`, without the glide.
    #[must_use]
    pub fn predicted(&self, local_s: f64) -> Option<(Vec3, f32)> {
        let s = self.state.as_ref()?;
        Some(predict(
            self.model,
            s,
            self.gait.as_ref(),
            self.sender_time_us(local_s),
        ))
    }

    /// Applies an update received at local time `local_s`; false when it is
    /// older than the one held (reordered) and so ignored.
    pub fn receive(&mut self, s: AvatarState, local_s: f64) -> bool {
        if self.state.is_some_and(|old| s.time_us <= old.time_us) {
            return false;
        }
        let before = self.pose(local_s);
        let before_rate = rate(|t| self.pose(t), local_s);
        self.clock
            .observe(local_s - s.time_us as f64 * 1e-6, local_s);
        if let Some(g) = s.gait {
            self.gait = Some(g);
        } else if s.gait_cleared {
            self.gait = None;
        }
        self.state = Some(s);
        let after = self.predicted(local_s);
        let after_rate = rate(|t| self.predicted(t), local_s);
        match (before, after, before_rate, after_rate) {
            (Some((bp, bh)), Some((ap, ah)), Some((bv, bw)), Some((av, aw))) => {
                self.offset_pos = bp - ap;
                self.offset_heading = wrap_angle(bh - ah);
                self.offset_vel = bv - av;
                // Headings converge without carrying the old turn rate: a
                // kink in turning is not seen the way a kink in walking is.
                let _ = (bw, aw);
                self.offset_yaw_rate = 0.0;
                let by_size = f64::from(self.offset_pos.length()) * BLEND_S_PER_M;
                // An update during a glide keeps the glide's schedule (else
                // updates every frame would restart it forever and the drone
                // would never converge), unless the new offset needs longer.
                let elapsed = local_s - self.blend_start;
                let left = self.blend_dur - elapsed;
                let base = if left > 0.0 { left } else { self.blend_s };
                self.blend_dur = base.max(by_size).min(MAX_BLEND_S);
                let left = self.heading_blend_dur - elapsed;
                let base = if left > 0.0 {
                    left
                } else {
                    self.heading_blend_s
                };
                let by_rate = 2.0 * f64::from(self.offset_heading.abs()) / MAX_GLIDE_TURN_RATE;
                self.heading_blend_dur = base.max(by_rate).min(MAX_BLEND_S);
                let pull = 2.0 * f64::from(self.offset_pos.length()) / self.blend_dur * FRAME_S;
                let room = (MAX_STEP_CHANGE_M - pull).max(0.001);
                let by_accel = 2.0 * f64::from(self.offset_vel.length()) * FRAME_S * FRAME_S / room;
                self.velocity_blend_dur = self.velocity_blend_s.max(by_accel).min(self.blend_dur);
                self.blend_start = local_s;
            }
            _ => {
                self.offset_pos = Vec3::ZERO;
                self.offset_heading = 0.0;
                self.offset_vel = Vec3::ZERO;
                self.offset_yaw_rate = 0.0;
                self.blend_start = local_s;
            }
        }
        true
    }

    /// Brings the avatar to rest where the drone shows it at `local_s`: the
    /// latest update is replaced by one standing there, facing the same way,
    /// stamped with the sender's time as estimated, so that a sender fallen
    /// silent stops rather than being carried on by its last velocity.
    /// Returns that state, for the other drones of the avatar; `None`
    /// before any update, or when the latest already stands still. The
    /// clock estimate is left alone (the state was not sent by anyone).
    pub fn halt(&mut self, local_s: f64) -> Option<AvatarState> {
        let last = self.state?;
        if last.velocity_world == Vec3::ZERO
            && last.acceleration_world == Vec3::ZERO
            && last.angular_velocity_world == Vec3::ZERO
        {
            return None;
        }
        let (pos_world, heading) = self.pose(local_s)?;
        let rest = AvatarState {
            time_us: self.sender_time_us(local_s).max(last.time_us + 1),
            pos_world,
            orientation: yaw_quat(heading),
            gait_cleared: true,
            ..AvatarState::default()
        };
        self.state = Some(rest);
        self.gait = None;
        self.offset_pos = Vec3::ZERO;
        self.offset_heading = 0.0;
        self.offset_vel = Vec3::ZERO;
        self.offset_yaw_rate = 0.0;
        self.blend_start = local_s;
        Some(rest)
    }

    /// Where to draw the avatar at local time `local_s`: root position and
    /// heading (radians).
    #[must_use]
    pub fn pose(&self, local_s: f64) -> Option<(Vec3, f32)> {
        let (p, h) = self.predicted(local_s)?;
        let tau = (local_s - self.blend_start).max(0.0);
        let fade = |dur: f64| {
            let u = (tau / dur).min(1.0);
            ((1.0 - u) * (1.0 - u)) as f32
        };
        let (w, wh) = (fade(self.blend_dur), fade(self.heading_blend_dur));
        let wv = fade(self.velocity_blend_dur);
        let tau = tau as f32;
        Some((
            p + self.offset_pos * w + self.offset_vel * tau * wv,
            h + (self.offset_heading + self.offset_yaw_rate * tau) * wh,
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn walking(t_us: u64, z: f32) -> AvatarState {
        AvatarState {
            time_us: t_us,
            pos_world: Vec3::new(0.0, 0.0, z),
            velocity_world: Vec3::Z,
            orientation: yaw_quat(0.0),
            ..AvatarState::default()
        }
    }

    #[test]
    fn predicts_in_the_senders_time_base() {
        // The sender's clock is 100 s behind ours; delivery takes 50 ms.
        let mut d = Drone::new(Model::Fpw);
        assert!(d.receive(walking(1_000_000, 0.0), 101.05));
        d.observe_rtt(0.1, 101.05);
        // The clock slews onto the latency: give it time.
        let (p, _) = d.pose(103.05).unwrap();
        // Sender time then is 3.05 s: 2.05 m walked since the update.
        assert!((p.z - 2.05).abs() < 0.01, "{p}");
        assert!(
            !d.receive(walking(500_000, 9.0), 103.1),
            "older updates are ignored"
        );
    }

    /// The drone's poses at `times`, with `at(drone, frame, time)` run
    /// before each: the largest change of the per-frame step, in metres
    /// (a jump shows as a step that differs from the one before it).
    fn worst_step_change(
        d: &mut Drone,
        times: impl Iterator<Item = f64>,
        mut at: impl FnMut(&mut Drone, usize, f64),
    ) -> f32 {
        let (mut prev, mut prev_step, mut worst) = (None::<Vec3>, None::<Vec3>, 0.0f32);
        for (k, t) in times.enumerate() {
            at(d, k, t);
            let (p, _) = d.pose(t).unwrap();
            if let Some(q) = prev {
                let step = p - q;
                if let Some(s) = prev_step {
                    worst = worst.max((step - s).length());
                }
                prev_step = Some(step);
            }
            prev = Some(p);
        }
        worst
    }

    #[test]
    fn corrections_glide_without_jumps() {
        let mut d = Drone::new(Model::Fpw);
        d.receive(walking(0, 0.0), 0.0);
        // At 1 s the sender says it is 30 cm behind the prediction.
        let worst = worst_step_change(&mut d, (0..180).map(|k| f64::from(k) / 60.0), |d, k, t| {
            if k == 60 {
                d.receive(walking(1_000_000, 0.7), t);
            }
        });
        assert!(worst < 0.01, "a frame jumped {worst} m");
        // And it has converged onto the new line.
        let (p, _) = d.pose(3.0).unwrap();
        assert!((p.z - 2.7).abs() < 1e-3, "{p}");
    }

    #[test]
    fn a_halted_drone_stands_where_it_was_drawn_and_a_later_update_moves_it_again() {
        let mut d = Drone::new(Model::Ours);
        assert_eq!(d.halt(0.0), None, "nothing to halt yet");
        d.receive(walking(0, 0.0), 0.0);
        let (drawn, heading) = d.pose(2.0).unwrap();
        let rest = d.halt(2.0).unwrap();
        assert!(
            (rest.pos_world - drawn).length() < 1e-5,
            "{rest:?} vs {drawn}"
        );
        assert!((rest.heading() - heading).abs() < 1e-5);
        assert_eq!(rest.velocity_world, Vec3::ZERO);
        assert!(rest.time_us > 0);
        // It stays there, however long nothing comes.
        let (later, _) = d.pose(60.0).unwrap();
        assert!((later - drawn).length() < 1e-5, "{later}");
        assert_eq!(d.halt(61.0), None, "already at rest");
        // The sender's next update is newer and takes over.
        assert!(d.receive(walking(rest.time_us + 1_000_000, 3.0), 62.0));
    }

    #[test]
    fn a_heading_correction_glides_in_two_frames() {
        let mut d = Drone::new(Model::Rpw);
        d.receive(walking(0, 0.0), 0.0);
        // At 1 s the sender faces 3° further left than predicted.
        let mut s = walking(1_000_000, 1.0);
        s.orientation = yaw_quat(3f32.to_radians());
        d.receive(s, 1.0);
        let deg = |t: f64| d.pose(t).unwrap().1.to_degrees();
        // No snap: the drawn heading starts where it was...
        assert!(deg(1.0).abs() < 1e-3, "{}", deg(1.0));
        // ... moves towards the update without overshooting ...
        let mid = deg(1.0 + HEADING_BLEND_S / 2.0);
        assert!(mid > 1.5 && mid < 3.0, "{mid}");
        // ... and is on it after the heading's glide, while the position
        // (unchanged here) keeps its own, longer schedule.
        assert!((deg(1.0 + HEADING_BLEND_S) - 3.0).abs() < 1e-3);
    }

    #[test]
    fn a_big_heading_correction_never_spins_the_body() {
        let mut d = Drone::new(Model::Rpw);
        d.receive(walking(0, 0.0), 0.0);
        // The sender faces 30° further left than predicted (a lost update).
        let mut s = walking(1_000_000, 1.0);
        s.orientation = yaw_quat(30f32.to_radians());
        d.receive(s, 1.0);
        let mut worst = 0.0f64;
        for k in 0..60 {
            let (a, b) = (1.0 + f64::from(k) / 600.0, 1.0 + f64::from(k + 1) / 600.0);
            let turn = f64::from(d.pose(b).unwrap().1 - d.pose(a).unwrap().1) * 600.0;
            worst = worst.max(turn.abs());
        }
        assert!(
            worst <= MAX_GLIDE_TURN_RATE * 1.001,
            "turned at {:.0}°/s",
            worst.to_degrees()
        );
        assert!((d.pose(2.0).unwrap().1.to_degrees() - 30.0).abs() < 1e-3);
    }

    #[test]
    fn the_old_velocity_is_let_go_of_sooner_than_the_offset_and_never_jumps() {
        let mut d = Drone::new(Model::Fpw);
        d.receive(walking(0, 0.0), 0.0);
        // At 1 s the walker is where predicted but twice as fast.
        let mut s = walking(1_000_000, 1.0);
        s.velocity_world = Vec3::Z * 2.0;
        let mut s = Some(s);
        let worst = worst_step_change(
            &mut d,
            (0..120).map(|k| f64::from(k) / 60.0 + 0.5),
            |d, k, t| {
                if k == 30
                    && let Some(s) = s.take()
                {
                    d.receive(s, t);
                }
            },
        );
        assert!(worst <= 0.01, "a frame's step changed by {worst} m");
        // 150 ms on, the drone is on the new line: kept over the position's
        // 250 ms, the old velocity would leave it 2.4 cm behind.
        let (p, _) = d.pose(1.15).unwrap();
        assert!((p.z - 1.3).abs() < 0.005, "{p}");
    }
}
