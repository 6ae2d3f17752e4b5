//! A pilot, a link and a drone run over a trajectory, and measured: the
//! engine of `livingspace reckon` and of the dead-reckoning tests.
//!
//! The pilot samples the trajectory at its own rate (60 Hz), its updates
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
use super::estimate::Sample;
use super::pilot::{PilotReckoner, Policy};
use super::predict::Model;
use crate::sample::wrap_angle;
use crate::state::AvatarState;

/// A trajectory sampled at a fixed rate: root position and facing.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    pub samples: Vec<Sample>,
}

/// The drone's clock runs this far ahead of the sender's, seconds.
const CLOCK_OFFSET_S: f64 = 1000.0;

impl Trajectory {
    /// Resamples `points` (time-ordered, any rate) at `hz` by linear
    /// interpolation (headings the short way round).
    #[must_use]
    pub fn resample(points: &[Sample], hz: f64) -> Trajectory {
        let mut samples = Vec::new();
        let (Some(first), Some(last)) = (points.first(), points.last()) else {
            return Trajectory { samples };
        };
        let mut i = 0;
        let mut k = 0u64;
        loop {
            let t = first.t_s + k as f64 / hz;
            if t > last.t_s + 1e-9 {
                break;
            }
            while i + 1 < points.len() && points[i + 1].t_s < t {
                i += 1;
            }
            let a = points[i];
            let b = points.get(i + 1).copied().unwrap_or(a);
            let u = if b.t_s > a.t_s {
                ((t - a.t_s) / (b.t_s - a.t_s)).clamp(0.0, 1.0) as f32
            } else {
                0.0
            };
            samples.push(Sample {
                t_s: t - first.t_s,
                pos: a.pos.lerp(b.pos, u),
                heading: a.heading + wrap_angle(b.heading - a.heading) * u,
            });
            k += 1;
        }
        Trajectory { samples }
    }

    #[must_use]
    pub fn duration_s(&self) -> f64 {
        self.samples.last().map_or(0.0, |s| s.t_s)
    }

    /// The trajectory low-passed at `cutoff_hz`, forwards and backwards
    /// (second-order Butterworth each way: no lag).
    #[must_use]
    pub fn lowpass(&self, cutoff_hz: f64) -> Trajectory {
        if self.samples.len() < 2 {
            return self.clone();
        }
        let fs = (self.samples.len() - 1) as f64 / self.duration_s().max(1e-9);
        // Headings are filtered unwrapped.
        let mut unwrapped = Vec::with_capacity(self.samples.len());
        let mut h = f64::from(self.samples[0].heading);
        for (i, s) in self.samples.iter().enumerate() {
            if i > 0 {
                h += f64::from(wrap_angle(s.heading - self.samples[i - 1].heading));
            }
            unwrapped.push(h);
        }
        let chan = |f: &dyn Fn(usize) -> f64| -> Vec<f64> {
            let x: Vec<f64> = (0..self.samples.len()).map(f).collect();
            filtfilt(&x, cutoff_hz, fs)
        };
        let xs = chan(&|i| f64::from(self.samples[i].pos.x));
        let ys = chan(&|i| f64::from(self.samples[i].pos.y));
        let zs = chan(&|i| f64::from(self.samples[i].pos.z));
        let hs = chan(&|i| unwrapped[i]);
        Trajectory {
            samples: self
                .samples
                .iter()
                .enumerate()
                .map(|(i, s)| Sample {
                    t_s: s.t_s,
                    pos: Vec3::new(xs[i] as f32, ys[i] as f32, zs[i] as f32),
                    heading: hs[i] as f32,
                })
                .collect(),
        }
    }

    /// Generated paths: `circle:R:SPEED`, `line:SPEED`, `stopstart`, and
    /// `walk:SPEED` (a swaying walk with a quarter turn in the middle).
    pub fn synthetic(spec: &str) -> Result<Trajectory, String> {
        let parts: Vec<&str> = spec.split(':').collect();
        let num = |s: &str| -> Result<f64, String> {
            s.parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| format!("'{s}' in '{spec}' is not a number"))
        };
        let path: Box<dyn Fn(f64) -> (Vec3, f64)> = match parts.as_slice() {
            ["circle", r, v] => {
                let (r, v) = (num(r)?, num(v)?);
                if r <= 0.0 || v <= 0.0 {
                    return Err(format!("'{spec}': radius and speed must be positive"));
                }
                Box::new(move |t| {
                    let a = v * t / r;
                    (
                        Vec3::new((r - r * a.cos()) as f32, 0.0, (r * a.sin()) as f32),
                        a,
                    )
                })
            }
            ["line", v] => {
                let v = num(v)?;
                Box::new(move |t| (Vec3::new(0.0, 0.0, (v * t) as f32), 0.0))
            }
            ["stopstart"] => Box::new(|t| {
                // Still 2 s, walk 3 s, still 2 s, walk 3 s, still 2 s.
                let walked = (t - 2.0).clamp(0.0, 3.0) + (t - 7.0).clamp(0.0, 3.0);
                (Vec3::new(0.0, 0.0, (1.2 * walked) as f32), 0.0)
            }),
            ["walk", v] => {
                let v = num(v)?;
                Box::new(move |t| swaying_walk(v, t))
            }
            _ => {
                return Err(format!(
                    "unknown trajectory '{spec}': use a BVH file or synthetic:circle:R:SPEED, synthetic:line:SPEED, synthetic:stopstart, synthetic:walk:SPEED"
                ));
            }
        };
        let secs = if parts[0] == "stopstart" { 12.0 } else { 20.0 };
        let samples = (0..=(secs * 60.0) as u64)
            .map(|k| {
                let t = k as f64 / 60.0;
                let (pos, h) = path(t);
                Sample {
                    t_s: t,
                    pos,
                    heading: h as f32,
                }
            })
            .collect();
        Ok(Trajectory { samples })
    }
}

/// A walk with a stride's sway: straight for 6 s, a quarter turn left on a
/// 3 m radius, straight on. Yaw swings ±6° per stride, the hips ±2.5 cm
/// sideways per stride and ±2 cm up and down per step.
fn swaying_walk(v: f64, t: f64) -> (Vec3, f64) {
    let r = 3.0;
    let turn_len = r * std::f64::consts::FRAC_PI_2;
    let s = v * t;
    let (p, h) = if s < 6.0 * v {
        (glam::DVec3::new(0.0, 0.0, s), 0.0)
    } else if s < 6.0 * v + turn_len {
        let a = (s - 6.0 * v) / r;
        (
            glam::DVec3::new(r - r * a.cos(), 0.0, 6.0 * v + r * a.sin()),
            a,
        )
    } else {
        let rest = s - 6.0 * v - turn_len;
        (
            glam::DVec3::new(r + rest, 0.0, 6.0 * v + r),
            std::f64::consts::FRAC_PI_2,
        )
    };
    let period = 1.1;
    let w = std::f64::consts::TAU / period;
    let left = glam::DVec3::new(h.cos(), 0.0, -h.sin());
    let sway = left * 0.025 * (w * t).cos() + glam::DVec3::Y * (0.95 + 0.02 * (2.0 * w * t).cos());
    ((p + sway).as_vec3(), h + 0.105 * (w * t).sin())
}

/// Zero-phase second-order Butterworth low-pass.
fn filtfilt(x: &[f64], cutoff_hz: f64, fs: f64) -> Vec<f64> {
    let k = (std::f64::consts::PI * cutoff_hz / fs).tan();
    let norm = 1.0 / (1.0 + std::f64::consts::SQRT_2 * k + k * k);
    let b0 = k * k * norm;
    let (b1, b2) = (2.0 * b0, b0);
    let a1 = 2.0 * (k * k - 1.0) * norm;
    let a2 = (1.0 - std::f64::consts::SQRT_2 * k + k * k) * norm;
    let pass = |x: &mut Vec<f64>| {
        let (mut x1, mut x2) = (x[0], x[0]);
        let (mut y1, mut y2) = (x[0], x[0]);
        for v in x.iter_mut() {
            let y = b0 * *v + b1 * x1 + b2 * x2 - a1 * y1 - a2 * y2;
            x2 = x1;
            x1 = *v;
            y2 = y1;
            y1 = y;
            *v = y;
        }
    };
    let mut y = x.to_vec();
    pass(&mut y);
    y.reverse();
    pass(&mut y);
    y.reverse();
    y
}

/// The network between pilot and drone.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Link {
    pub latency_s: f64,
    pub jitter_s: f64,
    pub loss: f64,
    pub seed: u64,
}

impl Default for Link {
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
    link: Link,
    encoded_len: &dyn Fn(&AvatarState) -> usize,
) -> Metrics {
    let loco = traj.lowpass(0.5);
    let mut pilot = PilotReckoner::new(model, policy);
    let mut drone = Drone::new(model);
    let mut rng = Rng(link.seed | 1);
    let mut in_flight: Vec<(f64, AvatarState)> = Vec::new();
    let mut reasons = BTreeMap::new();
    let (mut updates, mut bytes) = (0u64, 0u64);
    let (mut pos_err, mut head_err, mut loco_err, mut loco_head) = (vec![], vec![], vec![], vec![]);
    let mut max_jump = 0.0f64;
    let mut last_draw: Option<Vec3> = None;
    let mut last_step: Option<Vec3> = None;
    let mut next_ping = 0.0;
    for (k, s) in traj.samples.iter().enumerate() {
        let t = s.t_s;
        let t_us = (t * 1e6).round() as u64;
        if let Some(u) = pilot.sample(t_us, s.pos, s.heading) {
            updates += 1;
            bytes += encoded_len(&u.state) as u64;
            *reasons
                .entry(format!("{:?}", u.reason).to_lowercase())
                .or_insert(0) += 1;
            if rng.next_f64() >= link.loss {
                let jitter = link.jitter_s * (2.0 * rng.next_f64() - 1.0);
                in_flight.push(((t + link.latency_s + jitter).max(t), u.state));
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

    fn run(spec: &str, model: Model, link: Link) -> Metrics {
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
            let m = run("circle:3:1.2", model, Link::default());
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
        let m = run("line:1.4", Model::Fpw, Link::default());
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
        let ours = run("walk:1.3", Model::Ours, Link::default());
        let rpw = run("walk:1.3", Model::Rpw, Link::default());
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
        let link = Link {
            latency_s: 0.1,
            jitter_s: 0.02,
            loss: 0.02,
            seed: 7,
        };
        let m = run("walk:1.3", Model::Ours, link);
        assert!(m.loco_err_p95_m <= 0.10, "{m:#?}");
        assert!(m.max_jump_per_frame_m <= 0.01, "{m:#?}");
    }
}

#[cfg(test)]
mod table {
    use super::*;

    /// Development aid: `cargo test -p world reckon_table -- --nocapture --ignored`.
    #[test]
    #[ignore = "prints a table"]
    fn reckon_table() {
        for spec in ["walk:1.3", "walk:0.8", "circle:3:1.2", "stopstart"] {
            let traj = Trajectory::synthetic(spec).unwrap();
            for model in Model::ALL {
                let m = simulate(&traj, model, Policy::default(), Link::default(), &|_| 64);
                println!(
                    "{spec:14} {:7} {:6.2}/s pos95 {:.3} h95 {:5.2} loco95 {:.3} jump {:.4} {:?}",
                    m.model,
                    m.updates_per_s,
                    m.pos_err_p95_m,
                    m.heading_err_p95_deg,
                    m.loco_err_p95_m,
                    m.max_jump_per_frame_m,
                    m.updates_by_reason
                );
            }
        }
    }
}
