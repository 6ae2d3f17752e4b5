//! Scratch: does the whole body say where the heading goes? Forecasts of
//! the heading fitted on bvh-train only, measured as the mean seconds each
//! holds within 3° from every sample after the first second, on the four
//! walking clips of bvh/ (and, in-sample, on bvh-train):
//! - `root`: a linear forecast of the next 0.6 s from the root's past;
//! - `body`: the same with the ankles (where they stand about the root, now
//!   and 0.1 s ago, and which way each foot points);
//! - `phasor`: the sway as a fixed linear function of the ankles' fore-aft
//!   separation and its rate (a sinusoid at the stride frequency the feet
//!   give, forecast from its phasor), about the de-swayed heading's trend
//!   (its 0.3 s slope; `TW=S` sets the window);
//! - `adaptive`: the same phasor with the walker's own coefficients, fitted
//!   with the trend over the last 0.7 s at every sample (`AW=S`).
//!
//!     cargo run --release -p world --example reckon_body
//!
//! Measured 2026-12-21 (mean seconds held; rpw, root, body, phasor,
//! adaptive): Bandai 0.152 0.150 0.213 0.126 0.093, 02_01 0.135 0.145
//! 0.115 0.102 0.136, 102_01 0.063 0.097 0.089 0.036 0.034, 131_01 0.165
//! 0.158 0.123 0.127 0.047 (adaptive beats RPW only on the slow straight
//! training walks: elderly 0.69 and 0.50 against 0.31 and 0.33). The feet help
//! on the Bandai clip (the skeleton of the training walks) and hurt on the
//! CMU ones: a linear map of where the feet stand does not carry across
//! skeletons, and nowhere does it hold twice as long as RPW. The phasor
//! explains 58% of the sway's variance on bvh-train (sway = −0.171 d +
//! 0.049 d′/ω, d in leg lengths) and holds less than RPW everywhere: the
//! rest of the sway, and the trend's slope under it, cost more than the
//! phasor forecasts.
use world::reckon::sim::Trajectory;

#[allow(dead_code)]
#[path = "support/study.rs"]
mod study;

const LIM: f64 = 3.0 * std::f64::consts::PI / 180.0;
const TAPS: [usize; 12] = [1, 2, 3, 4, 6, 8, 10, 13, 16, 20, 25, 30];
const AHEAD: usize = 36;
const FIRST: usize = 60;

struct Clip {
    name: String,
    /// The heading's sway: less its zero-phase 0.5 Hz low-pass.
    sway: Vec<f64>,
    t: Vec<f64>,
    h: Vec<f64>,
    pos: Vec<glam::Vec3>,
    /// Per sample: left ankle, left toe, right ankle, right toe.
    feet: Vec<[glam::Vec3; 4]>,
    leg: f64,
}

fn load(f: &std::path::Path) -> Clip {
    let clip = world::bvh::Clip::load(f, world::bvh::Units::Auto).unwrap();
    let traj = Trajectory::from_clip(&clip, 60.0);
    let lp = study::unwrapped_heading(&traj.lowpass(0.5).samples);
    let s = traj.samples;
    let l = clip.leg_chain(true);
    let r = clip.leg_chain(false);
    let ft = f64::from(clip.frame_time());
    let n = clip.frame_count();
    let at = |fr: usize| {
        let p = clip.joint_world_positions(fr);
        [p[l[2]], p[l[3]], p[r[2]], p[r[3]]]
    };
    let frames: Vec<[glam::Vec3; 4]> = (0..n).map(at).collect();
    let feet = s
        .iter()
        .map(|x| {
            let u = x.t_s / ft;
            let i = (u.floor() as usize).min(n - 1);
            let j = (i + 1).min(n - 1);
            let w = (u - i as f64).clamp(0.0, 1.0) as f32;
            std::array::from_fn(|q| frames[i][q].lerp(frames[j][q], w))
        })
        .collect();
    let mut ys: Vec<f64> = s.iter().map(|x| f64::from(x.pos.y)).collect();
    ys.sort_by(f64::total_cmp);
    let h = study::unwrapped_heading(&s);
    Clip {
        name: f.file_name().unwrap().to_string_lossy().into_owned(),
        sway: h.iter().zip(&lp).map(|(a, b)| a - b).collect(),
        t: s.iter().map(|x| x.t_s).collect(),
        h,
        pos: s.iter().map(|x| x.pos).collect(),
        feet,
        leg: ys[ys.len() / 2],
    }
}

fn features(c: &Clip, k: usize, body: bool) -> Vec<f64> {
    let mut x = vec![1.0];
    x.extend(TAPS.iter().map(|&j| c.h[k] - c.h[k - j]));
    if body {
        let h = c.h[k];
        let (s, co) = h.sin_cos();
        // Left and front of the walker at k, (x, z).
        let rel = |v: glam::Vec3, at: usize| {
            let d = v - c.pos[at];
            let (dx, dz) = (f64::from(d.x), f64::from(d.z));
            ((dx * co - dz * s) / c.leg, (dx * s + dz * co) / c.leg)
        };
        for back in [0usize, 6] {
            for q in [0, 2] {
                let (a, b) = rel(c.feet[k - back][q], k - back);
                x.push(a);
                x.push(b);
            }
        }
        for q in [0, 2] {
            let d = c.feet[k][q + 1] - c.feet[k][q];
            let yaw = f64::from(d.x).atan2(f64::from(d.z));
            x.push(world::angle::wrap_angle((yaw - h) as f32) as f64);
        }
    }
    x
}

fn learn(clips: &[Clip], body: bool) -> Vec<Vec<f64>> {
    let inputs: Vec<(Vec<f64>, &Clip, usize)> = clips
        .iter()
        .flat_map(|c| {
            (FIRST..c.h.len().saturating_sub(AHEAD)).map(move |k| (features(c, k, body), c, k))
        })
        .collect();
    let n = inputs[0].0.len();
    let ridge = (1e-4 * inputs.len() as f64).sqrt();
    (0..AHEAD)
        .map(|m| {
            let rows: Vec<(Vec<f64>, f64)> = inputs
                .iter()
                .map(|(x, c, k)| (x.clone(), c.h[k + m + 1] - c.h[*k]))
                .chain((0..n).map(|p| {
                    let mut e = vec![0.0; n];
                    e[p] = ridge;
                    (e, 0.0)
                }))
                .collect();
            study::solve(&rows).expect("ridged")
        })
        .collect()
}

fn held(c: &Clip, k: usize, f: impl Fn(usize) -> f64) -> usize {
    (1..c.h.len() - k)
        .take_while(|&m| (c.h[k] + f(m) - c.h[k + m]).abs() <= LIM)
        .count()
}

fn learnt(c: &Clip, k: usize, w: &[Vec<f64>], body: bool) -> impl Fn(usize) -> f64 {
    let x = features(c, k, body);
    let out: Vec<f64> = w
        .iter()
        .map(|row| row.iter().zip(&x).map(|(a, b)| a * b).sum())
        .collect();
    move |m| {
        if m <= AHEAD {
            out[m - 1]
        } else {
            out[AHEAD - 1] + (out[AHEAD - 1] - out[AHEAD - 2]) * (m - AHEAD) as f64
        }
    }
}

/// Per sample: the ankles' fore-aft separation along the facing (left
/// minus right, in leg lengths), its rate (0.1 s causal fit) over ω, and ω
/// (the stride's angular frequency: from the last two upward crossings of
/// the separation, else the cadence prior).
fn phasor(c: &Clip) -> Vec<(f64, f64, f64)> {
    let d: Vec<f64> = (0..c.h.len())
        .map(|k| {
            let (s, co) = c.h[k].sin_cos();
            let v = c.feet[k][0] - c.feet[k][2];
            (f64::from(v.x) * s + f64::from(v.z) * co) / c.leg
        })
        .collect();
    let samples: Vec<world::reckon::estimate::Sample> = (0..c.h.len())
        .map(|k| world::reckon::estimate::Sample {
            t_s: c.t[k],
            pos: c.pos[k],
            heading: c.h[k] as f32,
        })
        .collect();
    let prior = study::cadence_period(&samples);
    let mut crossings: Vec<f64> = Vec::new();
    (0..c.h.len())
        .map(|k| {
            if k > 0 && d[k - 1] < 0.0 && d[k] >= 0.0 {
                let u = -d[k - 1] / (d[k] - d[k - 1]);
                crossings.push(c.t[k - 1] + u * (c.t[k] - c.t[k - 1]));
            }
            let n = crossings.len();
            let period = if n >= 2
                && (0.6..2.0).contains(&(crossings[n - 1] - crossings[n - 2]))
                && c.t[k] - crossings[n - 1] < 1.5 * (crossings[n - 1] - crossings[n - 2])
            {
                crossings[n - 1] - crossings[n - 2]
            } else {
                prior[k]
            };
            let w = std::f64::consts::TAU / period;
            let rate = study::quadratic(&c.t, &d, k, 0.1).map_or(0.0, |q| q.0);
            (d[k], rate / w, w)
        })
        .collect()
}

fn main() {
    let train: Vec<Clip> = world::testdata::files("bvh-train", &[".bvh"])
        .expect("bvh-train")
        .iter()
        .map(|f| load(f))
        .collect();
    let test: Vec<Clip> = world::testdata::walking_clips()
        .expect("bvh")
        .iter()
        .map(|f| load(f))
        .collect();
    let root = learn(&train, false);
    let body = learn(&train, true);
    // The sway on the feet's phasor, fitted on the training walks.
    let rows: Vec<(Vec<f64>, f64)> = train
        .iter()
        .flat_map(|c| {
            let ph = phasor(c);
            (FIRST..c.h.len()).map(move |k| (vec![ph[k].0, ph[k].1], c.sway[k]))
        })
        .collect();
    let ab = study::solve(&rows).unwrap();
    let var: f64 = rows.iter().map(|r| r.1 * r.1).sum();
    let res: f64 = rows
        .iter()
        .map(|r| (r.1 - ab[0] * r.0[0] - ab[1] * r.0[1]).powi(2))
        .sum();
    println!(
        "sway = {:.4} d + {:.4} d'/w (R2 {:.3})",
        ab[0],
        ab[1],
        1.0 - res / var
    );
    let tw: f64 = std::env::var("TW")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(0.3);
    let dt = 1.0 / 60.0;
    println!("clip                                   rpw   root  body  phasor (s held at 3°)");
    for c in test.iter().chain(train.iter()) {
        let ph = phasor(c);
        let sway_at = |k: usize, tau: f64| {
            let (d, q, w) = ph[k];
            let (sn, cs) = (w * tau).sin_cos();
            ab[0] * (d * cs + q * sn) + ab[1] * (-d * sn + q * cs)
        };
        // Adaptive: over the last `AW` s, heading = c0 + c1 τ + a d + b q
        // fitted per sample (the walker's own sway on the feet's phasor).
        let aw: f64 = std::env::var("AW")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(0.7);
        let adapt: Vec<Option<Vec<f64>>> = (0..c.h.len())
            .map(|k| {
                let lo = (0..=k).find(|&i| c.t[k] - c.t[i] <= aw + 1e-9)?;
                let rows: Vec<(Vec<f64>, f64)> = (lo..=k)
                    .map(|i| (vec![1.0, c.t[i] - c.t[k], ph[i].0, ph[i].1], c.h[i]))
                    .collect();
                study::solve(&rows)
            })
            .collect();
        let adaptive = |k: usize, m: usize| -> f64 {
            let Some(x) = &adapt[k] else { return 0.0 };
            let (d, q, w) = ph[k];
            let tau = m as f64 * dt;
            let (sn, cs) = (w * tau).sin_cos();
            let (dd, qq) = (d * cs + q * sn, -d * sn + q * cs);
            x[0] + x[1] * tau + x[2] * dd + x[3] * qq - c.h[k]
        };
        let trend: Vec<f64> = (0..c.h.len()).map(|k| c.h[k] - sway_at(k, 0.0)).collect();
        let trate: Vec<f64> = (0..c.h.len())
            .map(|k| study::quadratic(&c.t, &trend, k, tw).map_or(0.0, |q| q.0))
            .collect();
        let rate: Vec<f64> = (0..c.h.len())
            .map(|k| study::quadratic(&c.t, &c.h, k, 0.2).map_or(0.0, |q| q.0))
            .collect();
        let ks = FIRST..c.h.len();
        let n = ks.len() as f64;
        let mean = |f: &dyn Fn(usize) -> usize| ks.clone().map(f).sum::<usize>() as f64 * dt / n;
        println!(
            "{:38} {:.3} {:.3} {:.3} {:.3} {:.3}",
            c.name,
            mean(&|k| held(c, k, |m| rate[k] * m as f64 * dt)),
            mean(&|k| held(c, k, learnt(c, k, &root, false))),
            mean(&|k| held(c, k, learnt(c, k, &body, true))),
            mean(&|k| held(c, k, |m| {
                let tau = m as f64 * dt;
                trend[k] - c.h[k] + trate[k] * tau + sway_at(k, tau)
            })),
            mean(&|k| held(c, k, |m| adaptive(k, m))),
        );
    }
}
