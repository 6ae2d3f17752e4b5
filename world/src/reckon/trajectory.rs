//! Trajectories to measure dead reckoning on: motion capture (the root of a
//! BVH clip: position and facing, and the feet the pilot also sees,
//! resampled), and generated paths.

use glam::Vec3;

use super::estimate::Sample;
use crate::angle::wrap_angle;
use crate::bvh::Clip;

/// A trajectory sampled at a fixed rate: root position and facing, and
/// where the body's whole skeleton is known (motion capture), the ankles.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    pub samples: Vec<Sample>,
    /// Per sample, the left and right ankle (world, metres); empty when
    /// only the root is known.
    pub feet: Vec<[Vec3; 2]>,
}

impl Trajectory {
    /// Resamples `points` (time-ordered, any rate) at `hz` by linear
    /// interpolation (headings the short way round).
    #[must_use]
    pub fn resample(points: &[Sample], hz: f64) -> Trajectory {
        Self::resample_with(points, &[], hz)
    }

    /// [`Self::resample`], with the ankles at each point (`feet` empty, or
    /// one pair per point) resampled alike.
    #[must_use]
    pub fn resample_with(points: &[Sample], feet: &[[Vec3; 2]], hz: f64) -> Trajectory {
        let mut samples = Vec::new();
        let mut out_feet = Vec::new();
        let with_feet = feet.len() == points.len();
        let (Some(first), Some(last)) = (points.first(), points.last()) else {
            return Trajectory {
                samples,
                feet: out_feet,
            };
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
            if with_feet {
                let (fa, fb) = (feet[i], feet[(i + 1).min(feet.len() - 1)]);
                out_feet.push([fa[0].lerp(fb[0], u), fa[1].lerp(fb[1], u)]);
            }
            k += 1;
        }
        Trajectory {
            samples,
            feet: out_feet,
        }
    }

    /// A trajectory of the root alone.
    #[must_use]
    pub fn of_root(samples: Vec<Sample>) -> Trajectory {
        Trajectory {
            samples,
            feet: Vec::new(),
        }
    }

    /// The ankles at sample `k`, if known.
    #[must_use]
    pub fn feet_at(&self, k: usize) -> Option<[Vec3; 2]> {
        self.feet.get(k).copied()
    }

    /// The root of a BVH clip (its trajectory joint, and the facing from
    /// the hips) and its ankles (the third joint of each leg chain, when
    /// the clip has legs), resampled at `hz`.
    #[must_use]
    pub fn from_clip(clip: &Clip, hz: f64) -> Trajectory {
        let points: Vec<Sample> = clip
            .root_trajectory()
            .into_iter()
            .map(|(t, pos, heading)| Sample {
                t_s: f64::from(t),
                pos,
                heading,
            })
            .collect();
        let (l, r) = (clip.leg_chain(true), clip.leg_chain(false));
        let feet: Vec<[Vec3; 2]> = match (l.get(2), r.get(2)) {
            (Some(&la), Some(&ra)) => (0..clip.frame_count())
                .map(|f| {
                    let p = clip.joint_world_positions(f);
                    [p[la], p[ra]]
                })
                .collect(),
            _ => Vec::new(),
        };
        Trajectory::resample_with(&points, &feet, hz)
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
            feet: self.feet.clone(),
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
        Ok(Trajectory::of_root(samples))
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
    // Pad both ends by odd reflection (2·x₀ − x₁…), three time constants
    // long, so a walker already moving at the first sample is not taken
    // for one starting from rest.
    let n = x.len();
    let pad = ((3.0 * fs / cutoff_hz) as usize).min(n - 1);
    let mut y = Vec::with_capacity(n + 2 * pad);
    y.extend((1..=pad).rev().map(|i| 2.0 * x[0] - x[i]));
    y.extend_from_slice(x);
    y.extend((1..=pad).map(|i| 2.0 * x[n - 1] - x[n - 1 - i]));
    pass(&mut y);
    y.reverse();
    pass(&mut y);
    y.reverse();
    y[pad..pad + n].to_vec()
}
