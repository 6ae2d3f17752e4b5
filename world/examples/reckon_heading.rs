//! Scratch: how long heading forecasts hold (3°) going forward, at every
//! sample of the walking clips, alone and chosen at each sample by how the
//! same forecasts made a little earlier have held since (prequential).
//!
//!     cargo run -p world --example reckon_heading
//!
//! `LAGS=6,12,18` (the default) sets the lags, in samples, of that choice.
use world::reckon::sim::Trajectory;

#[path = "support/study.rs"]
mod study;
use study::solve;

struct Clip {
    t: Vec<f64>,
    h: Vec<f64>,
    period: Vec<f64>,
}

/// A family: (window in strides or seconds, harmonics). harm 0 = the rpw
/// rate from a quadratic over `w` seconds.
#[derive(Clone, Copy)]
struct Fam {
    w: f64,
    harm: usize,
}

/// The forecast family `f` makes at sample k: heading at k + tau.
fn forecast(c: &Clip, f: Fam, k: usize) -> Option<Box<dyn Fn(f64) -> f64>> {
    let t0 = c.t[k];
    let h0 = c.h[k];
    let om = std::f64::consts::TAU / c.period[k];
    let harm = f.harm;
    if harm == 0 {
        let (r, _) = study::quadratic(&c.t, &c.h, k, f.w)?;
        return Some(Box::new(move |tau| h0 + r * tau));
    }
    let window = f.w * c.period[k];
    let lo = (0..=k).find(|&i| t0 - c.t[i] <= window + 1e-9)?;
    let basis = move |tau: f64| -> Vec<f64> {
        let mut b = vec![1.0, tau];
        for m in 1..=harm {
            let m = m as f64;
            b.push((m * om * tau).cos());
            b.push((m * om * tau).sin());
        }
        b
    };
    let rows: Vec<_> = (lo..=k).map(|i| (basis(c.t[i] - t0), c.h[i])).collect();
    let x = solve(&rows)?;
    let at = move |tau: f64| basis(tau).iter().zip(&x).map(|(a, b)| a * b).sum::<f64>();
    let off = h0 - at(0.0);
    Some(Box::new(move |tau| off + at(tau)))
}

/// How long (s) the forecast made at k held, looking at samples up to `end`.
fn held(c: &Clip, f: &dyn Fn(f64) -> f64, k: usize, end: usize) -> f64 {
    let lim = 3f64.to_radians();
    let mut held = 0.0;
    for j in k..=end.min(c.t.len() - 1) {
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
    let fams = [
        Fam { w: 0.2, harm: 0 },
        Fam { w: 0.5, harm: 1 },
        Fam { w: 0.75, harm: 1 },
        Fam { w: 1.0, harm: 1 },
        Fam { w: 1.0, harm: 2 },
        Fam { w: 1.5, harm: 1 },
        Fam { w: 2.0, harm: 2 },
    ];
    let lags: Vec<usize> = std::env::var("LAGS")
        .ok()
        .map(|v| v.split(',').map(|x| x.parse().unwrap()).collect())
        .unwrap_or(vec![6, 12, 18]);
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
            period,
        };
        let mut sums = vec![0.0; fams.len()];
        let (mut chosen, mut oracle, mut n) = (0.0, 0.0, 0);
        for k in 60..s.len() {
            let mut best_score = (f64::MIN, 0);
            let mut best_hold: f64 = 0.0;
            for (i, fam) in fams.iter().enumerate() {
                let hold = forecast(&c, *fam, k).map_or(0.0, |f| held(&c, &*f, k, usize::MAX));
                sums[i] += hold;
                best_hold = best_hold.max(hold);
                // Prequential score: how the forecasts made `lag` samples
                // ago have held up to now.
                let score: f64 = lags
                    .iter()
                    .filter(|&&lag| k >= lag + 30)
                    .map(|&lag| {
                        forecast(&c, *fam, k - lag)
                            .map_or(0.0, |f| held(&c, &*f, k - lag, k) / (c.t[k] - c.t[k - lag]))
                    })
                    .sum();
                if score > best_score.0 + 1e-9 {
                    best_score = (score, i);
                }
            }
            chosen +=
                forecast(&c, fams[best_score.1], k).map_or(0.0, |f| held(&c, &*f, k, usize::MAX));
            oracle += best_hold;
            n += 1;
        }
        print!("{name}");
        for (fam, v) in fams.iter().zip(&sums) {
            print!(" {}:{} {:.3}", fam.w, fam.harm, v / n as f64);
        }
        println!(
            " | chosen {:.3} oracle {:.3}",
            chosen / n as f64,
            oracle / n as f64
        );
    }
}
