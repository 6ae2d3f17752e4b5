//! A pilot, a link and a drone run over a trajectory, and measured: the
//! engine of `livingspace reckon` and of the dead-reckoning tests.
//!
//! The pilot samples the trajectory at its own rate (60 Hz), with the
//! body's ankles where the trajectory has them (motion capture), its updates
//! cross a simulated link (latency, jitter, loss; seeded, so runs repeat),
//! and the drone draws a frame at every sample, in a clock 1000 s ahead of
//! the sender's. Errors are taken against the raw trajectory and against
//! its locomotion (the trajectory low-passed at 0.5 Hz both ways, so
//! without lag: what is left when the stride's sway is gone).
//! `max_jump_per_frame_m` is the largest change between consecutive frames'
//! steps (the second difference of the drawn position): smooth walking
//! scores under a millimetre, a correction snapped in one frame scores its
//! full size. A trajectory that itself jumps (the synthetic stop-start goes
//! from 0 to 1.2 m/s in one sample, 2 cm a frame) scores that too.

use std::collections::BTreeMap;

use glam::Vec3;
use serde::Serialize;

use super::drone::Drone;
use super::pilot::{PilotReckoner, Policy};
use super::predict::Model;
pub use super::trajectory::Trajectory;
use crate::angle::wrap_angle;
use crate::state::AvatarState;

/// The drone's clock runs this far ahead of the sender's, seconds.
const CLOCK_OFFSET_S: f64 = 1000.0;

/// The network between pilot and drone.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Network {
    pub latency_s: f64,
    pub jitter_s: f64,
    pub loss: f64,
    pub seed: u64,
}

impl Default for Network {
    fn default() -> Self {
        Self {
            latency_s: 0.0,
            jitter_s: 0.0,
            loss: 0.0,
            seed: 0x5eed,
        }
    }
}

/// A tiny seeded generator (xorshift*), so runs repeat exactly.
#[derive(Debug, Clone)]
struct Rng(u64);

impl Rng {
    fn next_f64(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// One model's figures over one trajectory.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Metrics {
    pub model: String,
    pub duration_s: f64,
    pub updates: u64,
    pub updates_per_s: f64,
    pub bytes_per_s: f64,
    pub updates_by_reason: BTreeMap<String, u64>,
    /// The threshold updates by which threshold sent them: position,
    /// heading or both.
    pub threshold_by_cause: BTreeMap<String, u64>,
    /// Updates that changed the stride the drones forecast (a new gait, or
    /// one cleared).
    pub gait_changes: u64,
    pub pos_err_p95_m: f64,
    pub pos_err_max_m: f64,
    pub heading_err_p95_deg: f64,
    pub heading_err_max_deg: f64,
    pub loco_err_p95_m: f64,
    pub loco_heading_err_p95_deg: f64,
    pub max_jump_per_frame_m: f64,
}

fn p95(xs: &mut [f64]) -> f64 {
    if xs.is_empty() {
        return 0.0;
    }
    xs.sort_by(f64::total_cmp);
    xs[((xs.len() - 1) as f64 * 0.95).round() as usize]
}

/// Runs `model` over `traj`. `encoded_len` gives the wire size of an
/// update (the caller's real encoding; `world` knows no wire).
pub fn simulate(
    traj: &Trajectory,
    model: Model,
    policy: Policy,
    link: Network,
    encoded_len: &dyn Fn(&AvatarState) -> usize,
) -> Metrics {
    simulate_with(
        traj,
        PilotReckoner::new(model, policy),
        Drone::new(model),
        link,
        encoded_len,
    )
}

/// [`simulate`] with a pilot and a drone set up by the caller (the
/// analysis examples try other settings of them).
pub fn simulate_with(
    traj: &Trajectory,
    mut pilot: PilotReckoner,
    mut drone: Drone,
    link: Network,
    encoded_len: &dyn Fn(&AvatarState) -> usize,
) -> Metrics {
    let model = pilot.model();
    let loco = traj.lowpass(0.5);
    // splitmix64 of the seed: every seed its own stream, never zero.
    let mut z = link.seed.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    let mut rng = Rng((z ^ (z >> 31)) | 1);
    let mut in_flight: Vec<(f64, AvatarState)> = Vec::new();
    let mut reasons = BTreeMap::new();
    let mut causes = BTreeMap::new();
    let mut gait_changes = 0u64;
    let (mut updates, mut bytes) = (0u64, 0u64);
    let (mut pos_err, mut head_err, mut loco_err, mut loco_head) = (vec![], vec![], vec![], vec![]);
    let mut max_jump = 0.0f64;
    let mut last_draw: Option<Vec3> = None;
    let mut last_step: Option<Vec3> = None;
    let mut next_ping = 0.0;
    let mut next_echo = 1.0;
    let mut echoes: Vec<(f64, u64, Vec3, f32)> = Vec::new();
    for (k, s) in traj.samples.iter().enumerate() {
        let t = s.t_s;
        let t_us = (t * 1e6).round() as u64;
        if let Some(u) = pilot.sample_body(t_us, s.pos, s.heading, traj.feet_at(k)) {
            updates += 1;
            bytes += encoded_len(&u.state) as u64;
            *reasons
                .entry(format!("{:?}", u.reason).to_lowercase())
                .or_insert(0) += 1;
            if let Some(o) = u.over {
                *causes.entry(o.name().to_string()).or_insert(0) += 1;
            }
            gait_changes += u64::from(u.state.gait.is_some() || u.state.gait_cleared);
            if rng.next_f64() >= link.loss {
                let jitter = link.jitter_s * (2.0 * rng.next_f64() - 1.0);
                in_flight.push(((t + link.latency_s + jitter).max(t), u.state));
            }
        }
        // Once a second the host tells the pilot where its drone stands
        // (over the same link, so echoes are late and may be lost too).
        if t >= next_echo {
            next_echo += 1.0;
            let local = t + CLOCK_OFFSET_S;
            if let Some((p, h)) = drone.pose(local)
                && rng.next_f64() >= link.loss
            {
                let sender_t = drone.sender_time_us(local);
                echoes.push((t + link.latency_s, sender_t, p, h));
            }
        }
        while echoes.first().is_some_and(|e| e.0 <= t) {
            let (_, at_us, p, h) = echoes.remove(0);
            if let Some(u) = pilot.echo(at_us, p, h) {
                updates += 1;
                bytes += encoded_len(&u.state) as u64;
                *reasons.entry("repair".to_string()).or_insert(0) += 1;
                if rng.next_f64() >= link.loss {
                    let jitter = link.jitter_s * (2.0 * rng.next_f64() - 1.0);
                    in_flight.push(((t + link.latency_s + jitter).max(t), u.state));
                }
            }
        }
        if t >= next_ping {
            next_ping += 1.0;
            let rtt =
                2.0 * link.latency_s + link.jitter_s * (rng.next_f64() + rng.next_f64() - 1.0);
            drone.observe_rtt(rtt, t + CLOCK_OFFSET_S);
        }
        in_flight.sort_by(|a, b| a.0.total_cmp(&b.0));
        while in_flight.first().is_some_and(|(at, _)| *at <= t) {
            let (at, state) = in_flight.remove(0);
            drone.receive(state, at + CLOCK_OFFSET_S);
        }
        let Some((p, h)) = drone.pose(t + CLOCK_OFFSET_S) else {
            continue;
        };
        pos_err.push(f64::from((p - s.pos).length()));
        head_err.push(f64::from(wrap_angle(h - s.heading).abs().to_degrees()));
        let l = loco.samples[k];
        loco_err.push(f64::from((p - l.pos).length()));
        loco_head.push(f64::from(wrap_angle(h - l.heading).abs().to_degrees()));
        if let Some(q) = last_draw {
            let step = p - q;
            if let Some(prev) = last_step {
                max_jump = max_jump.max(f64::from((step - prev).length()));
            }
            last_step = Some(step);
        }
        last_draw = Some(p);
    }
    let duration_s = traj.duration_s().max(1e-9);
    let max = |xs: &[f64]| xs.iter().copied().fold(0.0, f64::max);
    Metrics {
        model: model.name().to_string(),
        duration_s,
        updates,
        updates_per_s: updates as f64 / duration_s,
        bytes_per_s: bytes as f64 / duration_s,
        updates_by_reason: reasons,
        threshold_by_cause: causes,
        gait_changes,
        pos_err_max_m: max(&pos_err),
        heading_err_max_deg: max(&head_err),
        pos_err_p95_m: p95(&mut pos_err),
        heading_err_p95_deg: p95(&mut head_err),
        loco_err_p95_m: p95(&mut loco_err),
        loco_heading_err_p95_deg: p95(&mut loco_head),
        max_jump_per_frame_m: max_jump,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn size(_: &AvatarState) -> usize {
        64
    }

    fn run(spec: &str, model: Model, link: Network) -> Metrics {
        simulate(
            &Trajectory::synthetic(spec).unwrap(),
            model,
            Policy::default(),
            link,
            &size,
        )
    }

    #[test]
    fn a_circle_runs_ten_seconds_on_heartbeats_alone() {
        for model in [Model::Circle, Model::Ours] {
            let m = run("circle:3:1.2", model, Network::default());
            let others: u64 = m
                .updates_by_reason
                .iter()
                .filter(|(r, _)| !matches!(r.as_str(), "heartbeat" | "start" | "first"))
                .map(|(_, n)| n)
                .sum();
            assert!(others <= 1, "{m:#?}");
            assert!(
                m.updates_by_reason.get("heartbeat").copied().unwrap_or(0) <= 4,
                "{m:#?}"
            );
            assert!(m.pos_err_p95_m < 0.05, "{m:#?}");
        }
        let m = run("line:1.4", Model::Fpw, Network::default());
        assert!(m.updates <= 6, "{m:#?}");
    }

    #[test]
    fn the_lowpass_has_no_lag() {
        let t = Trajectory::synthetic("line:1.0").unwrap().lowpass(0.5);
        let mid = &t.samples[600];
        assert!((mid.pos.z - 10.0).abs() < 1e-3, "{mid:?}");
    }

    #[test]
    fn ours_forecasts_the_sway_of_a_synthetic_walk() {
        let ours = run("walk:1.3", Model::Ours, Network::default());
        let rpw = run("walk:1.3", Model::Rpw, Network::default());
        assert!(
            ours.updates_per_s <= 0.5 * rpw.updates_per_s,
            "ours {ours:#?}\nrpw {rpw:#?}"
        );
        assert!(
            ours.pos_err_p95_m <= 0.05 && ours.heading_err_p95_deg <= 3.0,
            "{ours:#?}"
        );
    }

    #[test]
    fn a_bad_link_still_glides() {
        let link = Network {
            latency_s: 0.1,
            jitter_s: 0.02,
            loss: 0.02,
            seed: 7,
        };
        let m = run("walk:1.3", Model::Ours, link);
        assert!(m.loco_err_p95_m <= 0.10, "{m:#?}");
        assert!(m.max_jump_per_frame_m <= 0.01, "{m:#?}");
    }

    #[test]
    fn a_spent_error_budget_makes_the_pilot_send_early() {
        let traj = Trajectory::synthetic("walk:1.3").unwrap();
        let with = |budget| {
            let pilot = PilotReckoner::new(Model::Rpw, Policy::default()).with_budget(budget);
            simulate_with(
                &traj,
                pilot,
                Drone::new(Model::Rpw),
                Network::default(),
                &size,
            )
        };
        let plain = with(None);
        // No share at all: from the first frame over a threshold on, the
        // pilot sends at half the thresholds.
        let strict = with(Some(super::super::pilot::Budget {
            share: 0.0,
            high: 1.0,
            low: 0.5,
        }));
        assert!(strict.updates > plain.updates, "{strict:#?}\n{plain:#?}");
        assert!(
            strict.pos_err_p95_m < plain.pos_err_p95_m
                && strict.heading_err_p95_deg < plain.heading_err_p95_deg,
            "{strict:#?}\n{plain:#?}"
        );
    }
}
