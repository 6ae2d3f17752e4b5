//! The pilot's update policy: predict exactly as the drones do, and send
//! only when that prediction drifts past a threshold, when motion starts or
//! stops, or on a heartbeat (the paper's §3; DIS's thresholds).

use glam::Vec3;

use super::drone::Drone;
use super::estimate::{Estimator, Sample};
use super::predict::{Model, frame, predict};
use crate::angle::wrap_angle;
use crate::state::{AvatarState, Gait, MotionState, yaw_quat};

/// Thresholds and heartbeat, per zone (the welcome carries them).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Policy {
    pub pos_threshold_m: f32,
    pub deg_threshold: f32,
    pub heartbeat_s: f32,
}

impl Default for Policy {
    /// 5 cm, 3°, and DIS's heartbeat for life forms, 5 s.
    fn default() -> Self {
        Self {
            pos_threshold_m: 0.05,
            deg_threshold: 3.0,
            heartbeat_s: 5.0,
        }
    }
}

/// Speed over one sample above which a standing avatar has started, m/s.
pub const START_SPEED: f32 = 0.15;
/// Speed over one sample below which a moving avatar has stopped, m/s.
pub const STOP_SPEED: f32 = 0.08;
/// Turn rate above which a standing avatar is turning, rad/s.
pub const TURN_RATE: f32 = 0.3;
/// Samples the first update waits for.
const FIRST_AFTER_SAMPLES: usize = 3;
/// Window of the derivative fit the DIS models and the circle use, s.
pub const DERIVATIVE_WINDOW_S: f64 = 0.2;
/// How far back `ours` checks a candidate state against its samples, s.
const BACKCAST_S: f64 = 1.0;
/// The shorter derivative window `ours` also tries, s: it follows a
/// curving path with less lag, at the price of more noise, and the pilot
/// takes it only when it would have held longer.
const QUICK_WINDOW_S: f64 = 0.1;

/// An error budget for the update policy, off by default (measured in
/// `world/examples/reckon_budget.rs`, docs/reckoning.md). The goal of issue 4
/// is on the 95th percentile of the drones' error, so a pilot may let a
/// share of the frames the drones draw go over a threshold: it counts them
/// (its mirror of the drones draws exactly what they draw when nothing is
/// lost) and sends at `high` × the thresholds while fewer than `share` of
/// the frames so far were over, at `low` × while more were. `high` above 1
/// spends the budget on drifts that may come back by themselves; `low`
/// below 1 sends early once the glides after updates have spent it. On the
/// walking clips neither pays: see the docs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Budget {
    /// Share of the frames drawn that may be over a threshold.
    pub share: f64,
    /// The drift, in thresholds, that sends while within the share...
    pub high: f32,
    /// ... and while over it.
    pub low: f32,
}

/// Why an update was sent.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reason {
    First,
    Start,
    Stop,
    Threshold,
    Heartbeat,
    /// Direct control: the input changed.
    Input,
    /// The host's echo showed the drones holding something else (an update
    /// was lost).
    Repair,
}

impl Reason {
    /// Start and stop go ahead of everything else.
    #[must_use]
    pub fn urgent(self) -> bool {
        matches!(self, Reason::Start | Reason::Stop | Reason::First)
    }
}

/// Which threshold a [`Reason::Threshold`] update was sent for: the
/// position, the heading, or both (now, or at the next sample for an
/// update sent a sample early).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Over {
    Position,
    Heading,
    Both,
}

impl Over {
    fn of(pos: bool, heading: bool) -> Option<Over> {
        match (pos, heading) {
            (true, true) => Some(Over::Both),
            (true, false) => Some(Over::Position),
            (false, true) => Some(Over::Heading),
            (false, false) => None,
        }
    }

    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Over::Position => "position",
            Over::Heading => "heading",
            Over::Both => "both",
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Update {
    pub state: AvatarState,
    pub reason: Reason,
    /// For a threshold update, which threshold.
    pub over: Option<Over>,
}

/// One avatar's pilot-side dead reckoning.
#[derive(Debug, Clone)]
pub struct PilotReckoner {
    model: Model,
    policy: Policy,
    est: Estimator,
    sent: Option<AvatarState>,
    /// The gait the drones hold (the last one sent and not cleared).
    drone_gait: Option<Gait>,
    moving: bool,
    last_sent_us: u64,
    last_sample: Option<(u64, Vec3, f32)>,
    /// A drone in the pilot's own clock that gets every update: what the
    /// host's echo should show.
    mirror: Drone,
    /// Direct control's last input: body-frame velocity and turn rate.
    last_input: Option<(Vec3, f32)>,
    budget: Option<Budget>,
    /// Frames the drones drew since the first update (one a sample), and
    /// how many of them were over the position and the heading threshold.
    frames: u64,
    over_pos: u64,
    over_heading: u64,
    /// The next sample is sent whatever its drift ([`PilotReckoner::resend`]).
    resend: bool,
}

fn us_to_s(t_us: u64) -> f64 {
    t_us as f64 * 1e-6
}

/// The motion state animation works from: walking, else turning on the
/// spot, else still.
fn motion_of(moving: bool, yaw_rate: f32) -> MotionState {
    if moving {
        MotionState::Walking
    } else if yaw_rate.abs() >= TURN_RATE {
        MotionState::Turning
    } else {
        MotionState::Still
    }
}

/// Signed path curvature from velocity and acceleration (positive turns
/// left), 1/m, bounded.
#[must_use]
pub fn curvature(v: Vec3, a: Vec3) -> f32 {
    let flat = Vec3::new(v.x, 0.0, v.z);
    let speed = flat.length();
    if speed < STOP_SPEED {
        return 0.0;
    }
    (flat.cross(Vec3::new(a.x, 0.0, a.z)).y / speed.powi(3)).clamp(-100.0, 100.0)
}

impl PilotReckoner {
    #[must_use]
    pub fn new(model: Model, policy: Policy) -> Self {
        Self {
            model,
            policy,
            est: Estimator::new(),
            sent: None,
            drone_gait: None,
            moving: false,
            last_sent_us: 0,
            last_sample: None,
            last_input: None,
            mirror: Drone::new(model),
            budget: None,
            frames: 0,
            over_pos: 0,
            over_heading: 0,
            resend: false,
        }
    }

    /// Sends the next sample whatever its drift, as a heartbeat due early:
    /// for a host that holds no state of this avatar (its client resumed
    /// on a host that never knew it), which would otherwise show nothing
    /// of it until the next heartbeat.
    pub fn resend(&mut self) {
        self.resend = true;
    }

    /// This pilot with an error budget (or none, the default).
    #[must_use]
    pub fn with_budget(mut self, budget: Option<Budget>) -> Self {
        self.budget = budget;
        self
    }

    /// This pilot for drones that glide other than by default (the
    /// shortest glides of position, heading and velocity, seconds; see
    /// [`Drone`]): its mirror of them must draw what they draw.
    #[must_use]
    pub fn with_glide(mut self, blend_s: f64, heading_blend_s: f64, velocity_blend_s: f64) -> Self {
        self.mirror.blend_s = blend_s;
        self.mirror.heading_blend_s = heading_blend_s;
        self.mirror.velocity_blend_s = velocity_blend_s;
        self
    }

    /// This pilot with its gait fit spanning `strides` strides when the
    /// feet give the period (the study of the span on the training walks).
    #[must_use]
    pub fn with_feet_fit_strides(mut self, strides: f64) -> Self {
        self.est.set_feet_fit_strides(strides);
        self
    }

    /// Drift of (`p`, `h`) from (`pos`, `heading`), in thresholds.
    fn off(&self, p: Vec3, h: f32, pos: Vec3, heading: f32) -> (f32, f32) {
        (
            (p - pos).length() / self.policy.pos_threshold_m,
            wrap_angle(h - heading).abs().to_degrees() / self.policy.deg_threshold,
        )
    }

    /// Counts the frame the drones draw at this sample.
    fn tally(&mut self, t_us: u64, pos: Vec3, heading: f32) {
        let Some((p, h)) = self.mirror.pose(us_to_s(t_us)) else {
            return;
        };
        let (dp, dh) = self.off(p, h, pos, heading);
        self.frames += 1;
        self.over_pos += u64::from(dp > 1.0);
        self.over_heading += u64::from(dh > 1.0);
    }

    /// The drift, in thresholds, at which position and heading send.
    fn scales(&self) -> (f32, f32) {
        let Some(b) = self.budget else {
            return (1.0, 1.0);
        };
        let room = |over: u64| {
            if (over + 1) as f64 <= b.share * self.frames as f64 {
                b.high
            } else {
                b.low
            }
        };
        (room(self.over_pos), room(self.over_heading))
    }

    #[must_use]
    pub fn model(&self) -> Model {
        self.model
    }

    /// What every drone predicts for sender time `t_us`: the target the
    /// drones glide onto (the glide itself shortens each correction but
    /// never lengthens the time the prediction is wrong, so the policy
    /// watches the prediction, as DIS does).
    #[must_use]
    pub fn predicted(&self, t_us: u64) -> Option<(Vec3, f32)> {
        let s = self.sent.as_ref()?;
        Some(predict(self.model, s, self.drone_gait.as_ref(), t_us))
    }

    /// The last update sent.
    #[must_use]
    pub fn last_sent(&self) -> Option<&AvatarState> {
        self.sent.as_ref()
    }

    fn drift(&self, t_us: u64, pos: Vec3, heading: f32) -> Option<(Reason, Option<Over>)> {
        let Some((p, h)) = self.predicted(t_us) else {
            return Some((Reason::First, None));
        };
        let (sp, sh) = self.scales();
        let over = |e: (f32, f32)| Over::of(e.0 > sp, e.1 > sh);
        if let Some(o) = over(self.off(p, h, pos, heading)) {
            return Some((Reason::Threshold, Some(o)));
        }
        if self.resend {
            return Some((Reason::Heartbeat, None));
        }
        // Send a sample early rather than a sample late: if the drift will
        // pass the threshold by the next sample (the walker carried on at
        // its current rates), send now, so the drones never show it.
        if let (Some(kin), Some(dt_us)) = (
            self.est.kinematics(DERIVATIVE_WINDOW_S),
            self.sample_interval_us(),
        ) && let Some((pn, hn)) = self.predicted(t_us + dt_us)
        {
            let dt = dt_us as f32 * 1e-6;
            if let Some(o) = over(self.off(pn, hn, pos + kin.vel * dt, heading + kin.yaw_rate * dt))
            {
                return Some((Reason::Threshold, Some(o)));
            }
        }
        (us_to_s(t_us - self.last_sent_us.min(t_us)) >= f64::from(self.policy.heartbeat_s))
            .then_some((Reason::Heartbeat, None))
    }

    /// The interval between the last two samples, µs.
    fn sample_interval_us(&self) -> Option<u64> {
        self.est.last_interval_s().map(|s| (s * 1e6).round() as u64)
    }

    fn commit(&mut self, state: AvatarState, reason: Reason) -> Update {
        // What the wire accepts, and so what the drones (and the mirror of
        // them here) will hold.
        let state = state.bounded();
        if let Some(g) = state.gait {
            self.drone_gait = Some(g);
        } else if state.gait_cleared {
            self.drone_gait = None;
        }
        self.sent = Some(state);
        self.mirror.receive(state, us_to_s(state.time_us));
        self.last_sent_us = state.time_us;
        self.resend = false;
        Update {
            state,
            reason,
            over: None,
        }
    }

    /// A sample of a tracked body: the root as for [`Self::sample`], and
    /// the left and right ankles (world), from which the pilot reads the
    /// stride.
    pub fn sample_body(
        &mut self,
        t_us: u64,
        pos: Vec3,
        heading: f32,
        feet: Option<[Vec3; 2]>,
    ) -> Option<Update> {
        if let Some([l, r]) = feet
            && self.last_sample.is_none_or(|(t, _, _)| t_us > t)
        {
            self.est.push_feet(us_to_s(t_us), heading, l, r);
        }
        self.sample(t_us, pos, heading)
    }

    /// A viewpoint sample from a driver or tracker, at any rate.
    pub fn sample(&mut self, t_us: u64, pos: Vec3, heading: f32) -> Option<Update> {
        if self.last_sample.is_some_and(|(t, _, _)| t_us <= t) {
            return None;
        }
        self.last_sample = Some((t_us, pos, heading));
        self.est.push(Sample {
            t_s: us_to_s(t_us),
            pos,
            heading,
        });
        if self.sent.is_some() {
            self.tally(t_us, pos, heading);
        }
        let step = self.est.step_velocity().unwrap_or(Vec3::ZERO);
        let step_speed = Vec3::new(step.x, 0.0, step.z).length();
        if self.sent.is_none() {
            // The first update waits for a few samples, so that it carries
            // a velocity: an avatar that joins walking is seen walking.
            if self.est.len() < FIRST_AFTER_SAMPLES {
                return None;
            }
            self.moving = step_speed > START_SPEED;
            let state = self.estimate(t_us, pos, heading);
            return Some(self.commit(state, Reason::First));
        }
        if !self.moving && step_speed > START_SPEED {
            self.moving = true;
            let state = self.still(t_us, pos, heading, step, MotionState::Walking);
            return Some(self.commit(state, Reason::Start));
        }
        if self.moving && step_speed < STOP_SPEED {
            self.moving = false;
            let state = self.still(t_us, pos, heading, Vec3::ZERO, MotionState::Still);
            return Some(self.commit(state, Reason::Stop));
        }
        let (reason, over) = self.drift(t_us, pos, heading)?;
        let state = self.estimate(t_us, pos, heading);
        Some(Update {
            over,
            ..self.commit(state, reason)
        })
    }

    /// The host's drone of this avatar stood at (`pos`, `heading`) at
    /// sender time `t_us`. If that is not what the pilot believes the
    /// drones show (an update was lost), a fresh update repairs it.
    pub fn echo(&mut self, t_us: u64, pos: Vec3, heading: f32) -> Option<Update> {
        // What a drone that got every update shows then, glide included.
        let (p, h) = self.mirror.pose(us_to_s(t_us))?;
        let (now, npos, nh) = self.last_sample?;
        let off = (p - pos).length() > self.policy.pos_threshold_m
            || wrap_angle(h - heading).abs().to_degrees() > self.policy.deg_threshold;
        if !off || self.moving_changed_since(t_us) {
            return None;
        }
        // The drones may lack the last gait, or hold one the pilot has since
        // cleared: a repair says which stride they are to forecast, either
        // one sent afresh or none.
        self.drone_gait = None;
        let mut state = self.estimate(now, npos, nh);
        state.gait_cleared = state.gait.is_none();
        Some(self.commit(state, Reason::Repair))
    }

    /// True when an update newer than `t_us` has been sent (the echo is
    /// older than what the drones now hold).
    fn moving_changed_since(&self, t_us: u64) -> bool {
        self.last_sent_us > t_us
    }

    /// Samples have ceased (the driver or tracker went quiet): a moving
    /// avatar is stopped where it was last seen.
    pub fn samples_ceased(&mut self, t_us: u64) -> Option<Update> {
        let (_, pos, heading) = self.last_sample?;
        if !self.moving {
            return None;
        }
        self.moving = false;
        let state = self.still(t_us, pos, heading, Vec3::ZERO, MotionState::Still);
        Some(self.commit(state, Reason::Stop))
    }

    /// Direct control (keys, bots): velocity and turn rate are known
    /// exactly, so the circle is exact between input changes and the pilot
    /// sends on those (and heartbeats) only.
    pub fn direct(
        &mut self,
        t_us: u64,
        pos: Vec3,
        heading: f32,
        velocity: Vec3,
        yaw_rate: f32,
    ) -> Option<Update> {
        let flat = Vec3::new(velocity.x, 0.0, velocity.z);
        let speed = flat.length();
        let moving = speed >= STOP_SPEED;
        // Inputs are compared in the body frame: walking a circle keeps
        // the same input while the world velocity turns.
        let input = (yaw_quat(-heading) * velocity, yaw_rate);
        let changed = self
            .last_input
            .is_none_or(|(v, w)| (v - input.0).length() > 1e-4 || (w - input.1).abs() > 1e-4);
        self.last_input = Some(input);
        let reason = if moving != self.moving {
            if moving { Reason::Start } else { Reason::Stop }
        } else if changed && self.sent.is_some() {
            Reason::Input
        } else {
            self.drift(t_us, pos, heading)?.0
        };
        self.moving = moving;
        self.last_sample = Some((t_us, pos, heading));
        let motion = motion_of(moving, yaw_rate);
        let state = AvatarState {
            time_us: t_us,
            pos_world: pos,
            orientation: yaw_quat(heading),
            velocity_world: velocity,
            acceleration_world: Vec3::ZERO,
            angular_velocity_world: Vec3::Y * yaw_rate,
            curvature: if moving { yaw_rate / speed } else { 0.0 },
            motion,
            gait: None,
            gait_cleared: self.drone_gait.is_some(),
        };
        Some(self.commit(state, reason))
    }

    /// A start or stop state: the sample itself, moving at `v`.
    fn still(
        &self,
        t_us: u64,
        pos: Vec3,
        heading: f32,
        v: Vec3,
        motion: MotionState,
    ) -> AvatarState {
        AvatarState {
            time_us: t_us,
            pos_world: pos,
            orientation: yaw_quat(heading),
            velocity_world: v,
            acceleration_world: Vec3::ZERO,
            angular_velocity_world: Vec3::ZERO,
            curvature: 0.0,
            motion,
            gait: None,
            gait_cleared: self.drone_gait.is_some(),
        }
    }

    /// The state to send now, for this pilot's model.
    fn estimate(&mut self, t_us: u64, pos: Vec3, heading: f32) -> AvatarState {
        let kin = self.est.kinematics(DERIVATIVE_WINDOW_S).unwrap_or_default();
        let motion = motion_of(self.moving, kin.yaw_rate);
        let plain = AvatarState {
            time_us: t_us,
            pos_world: pos,
            orientation: yaw_quat(heading),
            velocity_world: if self.moving { kin.vel } else { Vec3::ZERO },
            acceleration_world: if self.moving { kin.acc } else { Vec3::ZERO },
            angular_velocity_world: Vec3::Y * kin.yaw_rate,
            curvature: curvature(kin.vel, kin.acc),
            motion,
            gait: None,
            gait_cleared: self.drone_gait.is_some(),
        };
        if self.model != Model::Ours || !self.moving {
            return plain;
        }
        // Ours: of the states the pilot could send now — the plain circle, a
        // quicker circle, the circle on the stride trend plus the stride the
        // drones already hold, or plus the stride just fitted — the one that
        // would have predicted the recent past longest, run backwards from
        // now as the drones will run it forwards (a stride that does not
        // repeat fails this at once). Ties go to the smaller update.
        let mut best = (self.backcast(&plain, None), plain);
        if let Some(k) = self.est.kinematics(QUICK_WINDOW_S) {
            // Its velocity over the floor and its turn rate only: the
            // vertical velocity and the acceleration of so short a window
            // are the stride's bob, which runs away with the drones when
            // the next update is lost.
            let quick = AvatarState {
                velocity_world: Vec3::new(k.vel.x, plain.velocity_world.y, k.vel.z),
                angular_velocity_world: Vec3::Y * k.yaw_rate,
                ..plain
            };
            let held = self.backcast(&quick, None);
            if held > best.0 + 1e-9 {
                best = (held, quick);
            }
        }
        if let Some(fit) = self.est.gait() {
            let mut consider = |gait: &Gait, send: Option<Gait>| {
                let s = with_gait(&plain, &fit, gait, send, t_us, pos, heading);
                let held = self.backcast(&s, Some(gait));
                if held > best.0 + 1e-9 {
                    best = (held, s);
                }
            };
            if let Some(old) = self.drone_gait {
                consider(&old, None);
            }
            consider(&fit.gait, Some(fit.gait));
        }
        best.1
    }

    /// How far back, seconds, the prediction from `state` (with `gait`, or
    /// none) stays within the thresholds of the samples the pilot took.
    fn backcast(&self, state: &AvatarState, gait: Option<&Gait>) -> f64 {
        let now = us_to_s(state.time_us);
        let mut held = 0.0;
        for s in self.est.recent(BACKCAST_S) {
            let (p, h) = predict(Model::Ours, state, gait, (s.t_s * 1e6).round() as u64);
            if (p - s.pos).length() > self.policy.pos_threshold_m
                || wrap_angle(h - s.heading).abs().to_degrees() > self.policy.deg_threshold
            {
                break;
            }
            held = now - s.t_s;
        }
        held
    }
}

/// A state that carries the stride `gait` (sent as `send`, or already held
/// by the drones) on the locomotion of `fit`, based so that the prediction
/// starts exactly on the sample.
fn with_gait(
    plain: &AvatarState,
    fit: &super::estimate::GaitFit,
    gait: &Gait,
    send: Option<Gait>,
    t_us: u64,
    pos: Vec3,
    heading: f32,
) -> AvatarState {
    let (yaw, off) = gait.at(t_us);
    let base_heading = heading - yaw;
    let (left, fwd) = frame(base_heading);
    AvatarState {
        pos_world: pos - left * off.x - Vec3::Y * off.y - fwd * off.z,
        orientation: yaw_quat(base_heading),
        velocity_world: fit.loco.vel,
        acceleration_world: fit.loco.acc,
        angular_velocity_world: Vec3::Y * fit.loco.yaw_rate,
        curvature: curvature(fit.loco.vel, fit.loco.acc),
        gait: send,
        gait_cleared: false,
        ..*plain
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(p: &mut PilotReckoner, secs: f64, f: impl Fn(f64) -> (Vec3, f32)) -> Vec<(f64, Reason)> {
        let mut sent = Vec::new();
        let mut k = 0u64;
        loop {
            let t = k as f64 / 60.0;
            if t > secs {
                return sent;
            }
            let (pos, h) = f(t);
            if let Some(u) = p.sample((t * 1e6) as u64, pos, h) {
                sent.push((t, u.reason));
            }
            k += 1;
        }
    }

    /// A pilot fed the first `secs` of the synthetic swaying walk.
    fn swaying(model: Model, secs: f64) -> PilotReckoner {
        let walk = super::super::trajectory::Trajectory::synthetic("walk:1.3").unwrap();
        let mut p = PilotReckoner::new(model, Policy::default());
        for s in walk.samples.iter().take_while(|s| s.t_s <= secs) {
            p.sample((s.t_s * 1e6).round() as u64, s.pos, s.heading);
        }
        p
    }

    #[test]
    fn ours_sends_the_forecast_that_would_have_held_longest() {
        let mut p = swaying(Model::Ours, 4.0);
        // Two strides in, the drones forecast the sway...
        let gait = p.drone_gait.expect("a stride forecast");
        let sent = *p.last_sent().unwrap();
        assert!(sent.gait.is_some() || !sent.gait_cleared);
        // ... because the stride held longer over the past than the plain
        // circle from the same sample would have.
        let (t_us, pos, heading) = p.last_sample.unwrap();
        let plain = AvatarState {
            gait: None,
            ..p.estimate(t_us, pos, heading)
        };
        let kin = p.est.kinematics(DERIVATIVE_WINDOW_S).unwrap();
        let circle = AvatarState {
            pos_world: pos,
            orientation: yaw_quat(heading),
            velocity_world: kin.vel,
            angular_velocity_world: Vec3::Y * kin.yaw_rate,
            curvature: curvature(kin.vel, kin.acc),
            ..plain
        };
        let fit = p.est.gait().expect("the walk sways");
        let striding = with_gait(&circle, &fit, &gait, None, t_us, pos, heading);
        let held_circle = p.backcast(&circle, None);
        let held_stride = p.backcast(&striding, Some(&gait));
        assert!(
            held_stride >= 2.0 * held_circle && held_stride > 0.5,
            "stride {held_stride} s, circle {held_circle} s"
        );
    }

    #[test]
    fn a_repair_says_which_stride_the_drones_are_to_forecast() {
        let mut p = swaying(Model::Ours, 4.0);
        assert!(p.drone_gait.is_some());
        let (t_us, pos, heading) = p.last_sample.unwrap();
        // The host's drone stands a metre off: an update was lost.
        let u = p.echo(t_us, pos + Vec3::X, heading).expect("a repair");
        assert_eq!(u.reason, Reason::Repair);
        assert!(
            u.state.gait.is_some() || u.state.gait_cleared,
            "a repair must not leave the drones' stride to chance: {:?}",
            u.state
        );
    }

    #[test]
    fn a_resend_sends_the_next_sample_once_where_the_avatar_is() {
        let at = Vec3::new(1.0, 0.0, 2.0);
        let mut p = PilotReckoner::new(Model::Ours, Policy::default());
        let sent = run(&mut p, 2.0, |_| (at, 0.5));
        assert_eq!(
            sent.len(),
            1,
            "standing still, the first update only: {sent:?}"
        );
        p.resend();
        let u = p
            .sample(2_100_000, at, 0.5)
            .expect("the next sample is sent");
        assert_eq!(u.reason, Reason::Heartbeat);
        assert_eq!(
            u.state.time_us, 2_100_000,
            "sent fresh, in the pilot's clock"
        );
        assert!((u.state.pos_world - at).length() < 1e-4, "{:?}", u.state);
        assert_eq!(p.sample(2_120_000, at, 0.5), None, "once");
    }

    #[test]
    fn a_circle_needs_only_heartbeats() {
        for model in [Model::Circle, Model::Ours] {
            let mut p = PilotReckoner::new(model, Policy::default());
            let sent = run(&mut p, 20.0, |t| {
                let a = t * 0.6;
                (
                    Vec3::new(2.0 - 2.0 * a.cos() as f32, 0.0, 2.0 * a.sin() as f32),
                    a as f32,
                )
            });
            // The start, the state right after it, then heartbeats only.
            let late: Vec<_> = sent.iter().filter(|(t, _)| *t > 1.0).collect();
            assert!(
                late.iter().all(|(_, r)| *r == Reason::Heartbeat),
                "{model}: {sent:?}"
            );
            assert!(late.len() <= 4, "{model}: {sent:?}");
        }
    }

    /// A stalled sampler — samples bunched microseconds apart after a
    /// pause, one of them far off — must not make the pilot claim rates
    /// the wire refuses (the host would drop the whole state, and in the
    /// end the session).
    #[test]
    fn a_stalled_sampler_sends_only_what_the_wire_accepts() {
        use crate::state::limits::*;
        for model in [Model::Rvw, Model::Circle, Model::Ours] {
            let mut p = swaying(model, 4.0);
            let mut updates = Vec::new();
            let t0 = 4_000_000 + 700_000;
            for (k, (dz, h)) in [(0.0, 0.0), (40.0, 3.0), (0.2, -2.9), (0.3, 0.1)]
                .into_iter()
                .enumerate()
            {
                let t = t0 + 150 * k as u64;
                updates.extend(p.sample(t, Vec3::new(0.0, 0.0, 5.2 + dz), h));
            }
            assert!(!updates.is_empty(), "{model}: a jump of 40 m is an update");
            for u in updates {
                let s = u.state;
                assert!(
                    s.velocity_world.length() <= MAX_SPEED * 1.0001,
                    "{model}: {s:?}"
                );
                assert!(
                    s.acceleration_world.length() <= MAX_ACCELERATION * 1.0001,
                    "{model}: {s:?}"
                );
                assert!(
                    s.angular_velocity_world.length() <= MAX_TURN_RATE * 1.0001,
                    "{model}: {s:?}"
                );
                assert!(s.curvature.abs() <= MAX_CURVATURE, "{model}: {s:?}");
                assert!(s.gait.is_none_or(|g| g.within_limits()), "{model}: {s:?}");
            }
        }
    }

    #[test]
    fn stop_and_start_are_sent_within_one_sample() {
        let mut p = PilotReckoner::new(Model::Ours, Policy::default());
        let sent = run(&mut p, 6.0, |t| {
            let walk = (t - 2.0).clamp(0.0, 2.0);
            (Vec3::new(0.0, 0.0, 1.2 * walk as f32), 0.0)
        });
        let start = sent
            .iter()
            .find(|(_, r)| *r == Reason::Start)
            .expect("a start");
        let stop = sent
            .iter()
            .find(|(_, r)| *r == Reason::Stop)
            .expect("a stop");
        assert!(
            start.0 > 2.0 && start.0 <= 2.0 + 1.0 / 60.0 + 1e-9,
            "{sent:?}"
        );
        assert!(
            stop.0 > 4.0 && stop.0 <= 4.0 + 1.0 / 60.0 + 1e-9,
            "{sent:?}"
        );
    }

    #[test]
    fn direct_control_sends_on_input_changes_only() {
        let mut p = PilotReckoner::new(Model::Circle, Policy::default());
        let mut sent = Vec::new();
        for k in 0..600u64 {
            let t = k as f32 / 60.0;
            // Straight on for 5 s, then a left turn at 0.5 rad/s.
            let (pos, h, v, w) = if t < 5.0 {
                (Vec3::Z * t, 0.0, Vec3::Z, 0.0)
            } else {
                let dt = t - 5.0;
                let v = Vec3::new((0.5 * dt).sin(), 0.0, (0.5 * dt).cos());
                (
                    super::super::predict::along_circle(Vec3::Z * 5.0, Vec3::Z, 0.5, dt),
                    0.5 * dt,
                    v,
                    0.5,
                )
            };
            if let Some(u) = p.direct(k * 16_667, pos, h, v, w) {
                sent.push(u.reason);
            }
        }
        assert_eq!(sent, [Reason::Start, Reason::Input]);
    }
}
