//! Scratch: heading forecasts that turn with the walker (issue 4), measured
//! by how long each holds within 3° going forward from every sample of the
//! walking clips (the hold-time method of reckon_heading.rs).
//!
//!     cargo run --release -p world --example reckon_turn
//!
//! A family that makes no forecast at a sample (too little history, too
//! slow) counts as rpw there, what a pilot would send instead; each line
//! also gives the share of samples where the family made one, and its mean
//! and rpw's there. `ONLY=rpw,damp` keeps the families named so.
//!
//! The forecasts:
//! - `rpw`: the heading's rate from a quadratic over 0.2 s (the baseline).
//! - `pathW`: the path's turn rate (curvature × speed of a quadratic fit of
//!   the floor position over W seconds) from the sample's heading: the
//!   circle's direction of travel with the sample's offset from it held.
//! - `dampT`: the rpw rate fading with time constant T seconds (a turn
//!   that dies away, or a sway that swings back).
//! - `quadW/T`: the heading's rate and its rate of change from a quadratic
//!   over W seconds, the change held for at most T seconds.
//! - `tosc`, `tdampT`: the mean rate over the last stride (the sway cancels)
//!   plus the sample's rate's excess over it, swinging back at the stride
//!   frequency (`tosc`) or fading with T.
//! - `meanN/R`, `chordN/R`, `distN/R`, `searchN/R`: a stride template plus a
//!   line. The template is the sway, the heading less its locomotion, over
//!   the last N strides that are at least half a stride old, fitted with 3
//!   harmonics of the stride; the locomotion at a past sample is the
//!   heading's mean over the stride centred on it (`mean`, `search`) or the
//!   direction of the stride-long chord of the floor path centred on it
//!   (`chord`, `dist`: the path's tangent there, whatever the turn does).
//!   The phase is time over the cadence's stride period, or (`dist`) the
//!   distance walked over the stride length, advancing at the last stride's
//!   speed; `search` takes the period within ±15% of the cadence's whose
//!   template fits its strides best (the misfit printed is that fit's RMS).
//!   The line is fitted to the heading less the template over the last R
//!   seconds; the forecast is that line plus the template, through the
//!   sample.
//! - the best of all of them at each sample (an oracle), and the best of
//!   rpw and the fading rates.
use std::f64::consts::TAU;

use world::reckon::sim::Trajectory;

#[path = "support/study.rs"]
mod study;
use study::solve;

struct Clip {
    t: Vec<f64>,
    h: Vec<f64>,
    x: Vec<f64>,
    z: Vec<f64>,
    /// Stride period from the cadence relation at the last second's speed.
    period: Vec<f64>,
}

impl Clip {
    /// Index of the first sample within `w` seconds before sample k.
    fn since(&self, k: usize, w: f64) -> usize {
        (0..=k)
            .find(|&i| self.t[k] - self.t[i] <= w + 1e-9)
            .unwrap()
    }

    /// Rate at sample k of a quadratic fit of `y` over the last `w` s.
    fn rate(&self, y: &[f64], k: usize, w: f64) -> Option<(f64, f64)> {
        study::quadratic(&self.t, y, k, w)
    }

    /// Path turn rate at k from a quadratic of the floor position over w.
    fn path_rate(&self, k: usize, w: f64) -> Option<f64> {
        let (vx, ax) = self.rate(&self.x, k, w)?;
        let (vz, az) = self.rate(&self.z, k, w)?;
        let v2 = vx * vx + vz * vz;
        if v2 < 0.09 {
            return None;
        }
        // +Y turn (heading = atan2(x, z)): d/dt atan2(vx, vz).
        Some((ax * vz - az * vx) / v2)
    }
}

#[derive(Clone, Copy, Debug)]
enum Loco {
    Mean,
    Chord,
}

#[derive(Clone, Copy, Debug)]
enum Fam {
    Rpw,
    Path(f64),
    Tmpl {
        n: f64,
        r: f64,
        loco: Loco,
        dist: bool,
        search: bool,
    },
    Damp(f64),
    /// The heading's rate and its rate of change from a quadratic over W
    /// seconds, the change held for at most T seconds (a turn that ramps
    /// up or down, then holds).
    Quad(f64, f64),
    /// Trend rate over the last stride (its mean rate: the sway cancels),
    /// the sample's rate's excess over it decaying (T > 0) or swinging back
    /// at the stride frequency (T = 0).
    TrendDamp(f64),
}

/// The locomotion heading at past sample i (None within half a stride of k
/// or of the start).
fn loco_at(c: &Clip, i: usize, half: usize, loco: Loco) -> Option<f64> {
    if i < half || i + half >= c.t.len() {
        return None;
    }
    Some(match loco {
        Loco::Mean => c.h[i - half..=i + half].iter().sum::<f64>() / (2 * half + 1) as f64,
        Loco::Chord => {
            let (dx, dz) = (c.x[i + half] - c.x[i - half], c.z[i + half] - c.z[i - half]);
            if dx.hypot(dz) < 0.05 {
                return None;
            }
            // Unwrapped about the heading there.
            let d = dx.atan2(dz);
            c.h[i] + wrap(d - c.h[i])
        }
    })
}

fn wrap(a: f64) -> f64 {
    (a + std::f64::consts::PI).rem_euclid(TAU) - std::f64::consts::PI
}

/// Floor arc length along the chord-smoothed path up to each sample.
fn arc(c: &Clip) -> Vec<f64> {
    let mut s = vec![0.0];
    for i in 1..c.t.len() {
        let d = (c.x[i] - c.x[i - 1]).hypot(c.z[i] - c.z[i - 1]);
        s.push(s[i - 1] + d);
    }
    s
}

type Forecast<'a> = Box<dyn Fn(f64) -> f64 + 'a>;

thread_local! {
    /// Sum and count of the templates' RMS misfit to their own strides.
    static MISFIT: std::cell::Cell<(f64, usize)> = const { std::cell::Cell::new((0.0, 0)) };
}

fn forecast<'a>(c: &'a Clip, arc: &'a [f64], f: Fam, k: usize) -> Option<Forecast<'a>> {
    let t0 = c.t[k];
    let h0 = c.h[k];
    match f {
        Fam::Rpw => {
            let (r, _) = c.rate(&c.h, k, 0.2)?;
            Some(Box::new(move |tau| h0 + r * tau))
        }
        Fam::Damp(tc) => {
            let (r, _) = c.rate(&c.h, k, 0.2)?;
            Some(Box::new(move |tau| h0 + r * tc * (1.0 - (-tau / tc).exp())))
        }
        Fam::Quad(w, hold) => {
            let (r, a) = c.rate(&c.h, k, w)?;
            Some(Box::new(move |tau| {
                let ta = tau.min(hold);
                h0 + r * tau + a * (ta * tau - 0.5 * ta * ta)
            }))
        }
        Fam::TrendDamp(tc) => {
            let (r, _) = c.rate(&c.h, k, 0.2)?;
            let p = c.period[k];
            let lo = c.since(k, p);
            if c.t[k] - c.t[lo] < 0.9 * p {
                return None;
            }
            let trend = (c.h[k] - c.h[lo]) / (c.t[k] - c.t[lo]);
            let w = TAU / p;
            Some(Box::new(move |tau| {
                let sway = if tc > 0.0 {
                    tc * (1.0 - (-tau / tc).exp())
                } else {
                    (w * tau).sin() / w
                };
                h0 + trend * tau + (r - trend) * sway
            }))
        }
        Fam::Path(w) => {
            let r = c.path_rate(k, w)?;
            Some(Box::new(move |tau| h0 + r * tau))
        }
        Fam::Tmpl {
            n,
            r,
            loco,
            dist,
            search,
        } => {
            let prior = c.period[k];
            let speed = {
                let lo = c.since(k, prior);
                (arc[k] - arc[lo]) / (c.t[k] - c.t[lo]).max(1e-3)
            };
            if dist && speed < 0.3 {
                return None;
            }
            let basis = |ph: f64| -> Vec<f64> {
                let mut b = vec![1.0];
                for m in 1..=3 {
                    let m = f64::from(m);
                    b.push((m * ph).cos());
                    b.push((m * ph).sin());
                }
                b
            };
            // The template for stride period p: its coefficients and its
            // RMS misfit to the strides it was fitted to.
            let fit = |p: f64| -> Option<(Vec<f64>, f64)> {
                let dt = c.t[1] - c.t[0];
                let half = (p / 2.0 / dt).round() as usize;
                let newest = k.checked_sub(half)?;
                let oldest_t = c.t[newest] - n * p;
                if oldest_t < c.t[0] + p / 2.0 {
                    return None;
                }
                let stride_len = speed * p;
                let phase = |i: usize| -> f64 {
                    if dist {
                        TAU * (arc[i] - arc[k]) / stride_len
                    } else {
                        TAU * (c.t[i] - t0) / p
                    }
                };
                let rows: Vec<_> = (0..=newest)
                    .filter(|&i| c.t[i] >= oldest_t)
                    .filter_map(|i| Some((basis(phase(i)), c.h[i] - loco_at(c, i, half, loco)?)))
                    .collect();
                let x = solve(&rows)?;
                let ss: f64 = rows
                    .iter()
                    .map(|(b, y)| (y - b.iter().zip(&x).map(|(a, b)| a * b).sum::<f64>()).powi(2))
                    .sum();
                Some((x, (ss / rows.len() as f64).sqrt()))
            };
            // With `search`, the period within ±15% of the cadence's whose
            // template fits its strides best.
            let tries: Vec<f64> = if search {
                (0..=12)
                    .map(|i| prior * (0.85 + 0.025 * f64::from(i)))
                    .collect()
            } else {
                vec![prior]
            };
            let (p, (mut x, rms)) = tries
                .into_iter()
                .filter_map(|p| Some((p, fit(p)?)))
                .min_by(|a, b| a.1.1.total_cmp(&b.1.1))?;
            MISFIT.with(|m| {
                let (a, n) = m.get();
                m.set((a + rms, n + 1));
            });
            let stride_len = speed * p;
            let phase = move |i: usize| -> f64 {
                if dist {
                    TAU * (arc[i] - arc[k]) / stride_len
                } else {
                    TAU * (c.t[i] - t0) / p
                }
            };
            x[0] = 0.0; // the template's mean goes to the line
            let tmpl = move |ph: f64| basis(ph).iter().zip(&x).map(|(a, b)| a * b).sum::<f64>();
            // The line through the de-swayed recent heading.
            let lo = c.since(k, r);
            let rows: Vec<_> = (lo..=k)
                .map(|i| (vec![1.0, c.t[i] - t0], c.h[i] - tmpl(phase(i))))
                .collect();
            let line = solve(&rows)?;
            let rate = line[1];
            let s0 = tmpl(0.0);
            let w = TAU / p; // forecast phase rate (= speed / stride length)
            Some(Box::new(move |tau| h0 + rate * tau + tmpl(w * tau) - s0))
        }
    }
}

/// How long (s) the forecast made at k held within `lim` radians.
fn held(c: &Clip, f: &dyn Fn(f64) -> f64, k: usize, lim: f64) -> f64 {
    let mut held = 0.0;
    for j in k..c.t.len() {
        if (f(c.t[j] - c.t[k]) - c.h[j]).abs() > lim {
            break;
        }
        held = c.t[j] - c.t[k];
    }
    held
}

fn main() {
    let Some(files) = world::testdata::walking_clips() else {
        eprintln!("no test data (see world::testdata)");
        return;
    };
    let mut fams = vec![
        ("rpw", Fam::Rpw),
        ("path0.1", Fam::Path(0.1)),
        ("path0.2", Fam::Path(0.2)),
        ("path0.5", Fam::Path(0.5)),
        ("damp0.1", Fam::Damp(0.1)),
        ("damp0.15", Fam::Damp(0.15)),
        ("damp0.2", Fam::Damp(0.2)),
        ("damp0.3", Fam::Damp(0.3)),
        ("damp0.45", Fam::Damp(0.45)),
        ("damp0.6", Fam::Damp(0.6)),
        ("damp1", Fam::Damp(1.0)),
        ("quad0.2/0.1", Fam::Quad(0.2, 0.1)),
        ("quad0.2/0.2", Fam::Quad(0.2, 0.2)),
        ("quad0.3/0.1", Fam::Quad(0.3, 0.1)),
        ("quad0.3/0.2", Fam::Quad(0.3, 0.2)),
        ("quad0.3/9", Fam::Quad(0.3, 9.0)),
        ("quad0.4/0.2", Fam::Quad(0.4, 0.2)),
        ("tosc", Fam::TrendDamp(0.0)),
        ("tdamp0.15", Fam::TrendDamp(0.15)),
        ("tdamp0.3", Fam::TrendDamp(0.3)),
        ("tdamp0.6", Fam::TrendDamp(0.6)),
    ];
    let strides = [1.0, 1.5, 2.0, 3.0, 4.0];
    let lines = [0.2, 0.5];
    let names: Vec<String> = strides
        .iter()
        .flat_map(|n| {
            lines.iter().flat_map(move |r| {
                ["mean", "chord", "dist"]
                    .iter()
                    .map(move |l| format!("{l}{n}/{r}"))
                    .chain(std::iter::once(format!("search{n}/{r}")))
            })
        })
        .collect();
    let mut i = 0;
    for n in strides {
        for r in lines {
            for (loco, dist, search) in [
                (Loco::Mean, false, false),
                (Loco::Chord, false, false),
                (Loco::Chord, true, false),
                (Loco::Mean, false, true),
            ] {
                let name: &'static str = Box::leak(names[i].clone().into_boxed_str());
                fams.push((
                    name,
                    Fam::Tmpl {
                        n,
                        r,
                        loco,
                        dist,
                        search,
                    },
                ));
                i += 1;
            }
        }
    }
    if let Ok(only) = std::env::var("ONLY") {
        fams.retain(|(n, _)| only.split(',').any(|o| n.starts_with(o)));
    }
    let lim = 3f64.to_radians();
    for f in files {
        let clip = world::bvh::Clip::load(&f, world::bvh::Units::Auto).unwrap();
        let traj = Trajectory::from_clip(&clip, 60.0);
        let name = f.file_name().unwrap().to_string_lossy()[..12].to_string();
        let s = &traj.samples;
        let h = study::unwrapped_heading(s);
        let period = study::cadence_period(s);
        let c = Clip {
            t: s.iter().map(|x| x.t_s).collect(),
            h,
            x: s.iter().map(|x| f64::from(x.pos.x)).collect(),
            z: s.iter().map(|x| f64::from(x.pos.z)).collect(),
            period,
        };
        let arc = arc(&c);
        // Mean hold from every sample after the first second; a family that
        // makes no forecast at a sample falls back to rpw there (what a
        // pilot would send), and its coverage is printed.
        let mut sums = vec![0.0; fams.len()];
        let mut made = vec![0usize; fams.len()];
        // Where the family made a forecast: its hold and rpw's.
        let mut where_made = vec![(0.0, 0.0); fams.len()];
        // Each family's templates' misfit (sum of RMS, count).
        let mut misfit = vec![(0.0, 0usize); fams.len()];
        let (mut oracle, mut oracle_fade) = (0.0, 0.0);
        let mut n = 0;
        for k in 60..s.len() {
            let (mut best, mut best_fade) = (0.0f64, 0.0f64);
            let rpw = forecast(&c, &arc, Fam::Rpw, k).map_or(0.0, |f| held(&c, &*f, k, lim));
            for (i, (_, fam)) in fams.iter().enumerate() {
                MISFIT.with(|m| m.set((0.0, 0)));
                let made_now = forecast(&c, &arc, *fam, k);
                let (rms, count) = MISFIT.with(std::cell::Cell::get);
                misfit[i].0 += rms;
                misfit[i].1 += count;
                let hold = match made_now {
                    Some(f) => {
                        made[i] += 1;
                        let h = held(&c, &*f, k, lim);
                        where_made[i].0 += h;
                        where_made[i].1 += rpw;
                        h
                    }
                    None => rpw,
                };
                sums[i] += hold;
                best = best.max(hold);
                if matches!(fam, Fam::Rpw | Fam::Damp(_)) {
                    best_fade = best_fade.max(hold);
                }
            }
            oracle += best;
            oracle_fade += best_fade;
            n += 1;
        }
        println!("{name} ({:.1} s)", traj.duration_s());
        for (i, (fname, _)) in fams.iter().enumerate() {
            let m = made[i].max(1) as f64;
            let fit = if misfit[i].1 > 0 {
                format!(
                    "; template misfit {:.1}° rms",
                    (misfit[i].0 / misfit[i].1 as f64).to_degrees()
                )
            } else {
                String::new()
            };
            println!(
                "  {fname:14} {:.3} s  (made at {:3.0}% of samples; there {:.3} s, rpw {:.3} s{fit})",
                sums[i] / n as f64,
                100.0 * made[i] as f64 / n as f64,
                where_made[i].0 / m,
                where_made[i].1 / m
            );
        }
        println!(
            "  the best of these at each sample {:.3} s; of rpw and the fading rates {:.3} s",
            oracle / n as f64,
            oracle_fade / n as f64
        );
    }
}
