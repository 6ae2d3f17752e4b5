//! Scratch: bounds on how long a heading forecast can hold (3°) on the
//! walking clips, from every sample after the first second (issue 4).
//!
//!     cargo run --release -p world --example reckon_bounds
//!
//! Per clip, mean seconds each forecast holds, and update counts:
//! - `rpw`: the sample's heading and the 0.2 s quadratic fit's rate.
//! - `line*`: the best line with hindsight (an oracle): through the
//!   sample's heading with the rate that holds longest, or with its offset
//!   free too (the update need not start on the sample: the band is 2 × 3°
//!   wide).
//! - `centred`: the causal way to use that band: the line that fits the
//!   0.2 s quadratic's forecast best (minimax) over the next `H` seconds.
//! - `learnt`: the best linear predictor (least squares) of the next 0.6 s
//!   from the last 0.5 s of heading, trained on the other clips (`own`: on
//!   all four, this one included, so an upper bound for the kind).
//! - `sends`: RPW's updates on the heading alone when each is sent as the
//!   last leaves the band, and when, with hindsight, each is sent at the
//!   moment whose forecast reaches furthest (`timed`); and, over all clips,
//!   sent early where the forecast may hold longer (the fit's curvature is
//!   small), the best of a grid of settings.
use world::reckon::sim::Trajectory;

// Not every helper is used here (the cadence prior).
#[allow(dead_code)]
#[path = "support/study.rs"]
mod study;
use study::solve;

/// The heading threshold, radians.
const LIM: f64 = 3.0 * std::f64::consts::PI / 180.0;
/// Samples of history the learnt predictor reads (0.5 s at 60 Hz).
const TAPS: usize = 30;
/// Samples it forecasts (0.6 s).
const AHEAD: usize = 36;
/// The first sample a forecast is made at (after the first second).
const FIRST: usize = 60;
/// Early sending: fractions of the threshold, and curvatures (°/s²).
const ALPHAS: [f64; 6] = [0.3, 0.5, 0.6, 0.7, 0.8, 0.9];
const GAMMAS: [f64; 6] = [5.0, 10.0, 20.0, 40.0, 80.0, 160.0];

struct Clip {
    name: String,
    t: Vec<f64>,
    h: Vec<f64>,
}

/// Samples after k that the forecast `f` (heading change after `m`
/// samples) keeps within the threshold.
fn held(c: &Clip, k: usize, f: impl Fn(usize) -> f64) -> usize {
    (1..c.h.len() - k)
        .take_while(|&m| (c.h[k] + f(m) - c.h[k + m]).abs() <= LIM)
        .count()
}

/// The half-width of the narrowest band about a line over samples k..=e:
/// through h[k] (`free` false) or anywhere.
fn band(c: &Clip, k: usize, e: usize, free: bool) -> f64 {
    let width = |r: f64| {
        let (mut lo, mut hi) = (f64::MAX, f64::MIN);
        for j in k..=e {
            let v = c.h[j] - c.h[k] - r * (c.t[j] - c.t[k]);
            lo = lo.min(v);
            hi = hi.max(v);
        }
        if free { (hi - lo) / 2.0 } else { hi.max(-lo) }
    };
    // Convex in the rate: ternary search.
    let (mut a, mut b) = (-20.0, 20.0);
    for _ in 0..80 {
        let (m1, m2) = (a + (b - a) / 3.0, b - (b - a) / 3.0);
        if width(m1) < width(m2) {
            b = m2;
        } else {
            a = m1;
        }
    }
    width((a + b) / 2.0)
}

/// Samples after k the best line (with hindsight) keeps within the band.
fn oracle(c: &Clip, k: usize, free: bool) -> usize {
    let mut e = k;
    while e + 1 < c.h.len() && band(c, k, e + 1, free) <= LIM {
        e += 1;
    }
    e - k
}

/// The learnt predictor's input at sample k: the heading's change since
/// each of the last `TAPS` samples, and a constant.
fn taps(c: &Clip, k: usize) -> Vec<f64> {
    let mut x = vec![1.0];
    x.extend((1..=TAPS).map(|j| c.h[k] - c.h[k - j]));
    x
}

/// Least squares of the change over the next 1..=AHEAD samples on `taps`,
/// over every sample of `clips`, ridged (`1e-4` × rows on the diagonal,
/// as one row per input of that weight and no value): `weights[m][p]` is
/// output m's weight on input p.
fn learn(clips: &[&Clip]) -> Vec<Vec<f64>> {
    let n = TAPS + 1;
    let inputs: Vec<(Vec<f64>, &Clip, usize)> = clips
        .iter()
        .flat_map(|c| {
            (TAPS.max(FIRST)..c.h.len().saturating_sub(AHEAD)).map(move |k| (taps(c, k), *c, k))
        })
        .collect();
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
            solve(&rows).expect("the ridge keeps the fit solvable")
        })
        .collect()
}

/// The learnt forecast from sample k (carried on in a line past AHEAD).
fn learnt(c: &Clip, k: usize, w: &[Vec<f64>]) -> impl Fn(usize) -> f64 {
    let x = taps(c, k);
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

fn main() {
    let Some(files) = world::testdata::walking_clips() else {
        eprintln!("no test data (see world::testdata)");
        return;
    };
    let clips: Vec<Clip> = files
        .iter()
        .map(|f| {
            let clip = world::bvh::Clip::load(f, world::bvh::Units::Auto).unwrap();
            let s = Trajectory::from_clip(&clip, 60.0).samples;
            Clip {
                name: f.file_name().unwrap().to_string_lossy()[..12].to_string(),
                t: s.iter().map(|x| x.t_s).collect(),
                h: study::unwrapped_heading(&s),
            }
        })
        .collect();
    let mut early = vec![0; GAMMAS.len() * ALPHAS.len()];
    let mut forced_total = 0;
    let own = learn(&clips.iter().collect::<Vec<_>>());
    let dt = 1.0 / 60.0;
    println!(
        "clip          rpw  line  line-free  centred .1/.2/.3   learnt (own) | sends: rpw  timed"
    );
    for c in &clips {
        let others = learn(
            &clips
                .iter()
                .filter(|o| o.name != c.name)
                .collect::<Vec<_>>(),
        );
        // The 0.2 s fit at every sample: RPW's rate and the curvature.
        let (rpw_rate, accel): (Vec<f64>, Vec<f64>) = (0..c.h.len())
            .map(|k| study::quadratic(&c.t, &c.h, k, 0.2).unwrap_or((0.0, 0.0)))
            .unzip();
        let rpw_hold = |k: usize| held(c, k, |m| rpw_rate[k] * m as f64 * dt);
        let ks = FIRST..c.h.len();
        let n = ks.len() as f64;
        let mean = |f: &dyn Fn(usize) -> usize| ks.clone().map(f).sum::<usize>() as f64 * dt / n;
        let centred = |hh: f64| {
            mean(&|k| {
                let (r, a) = (rpw_rate[k], accel[k]);
                // The minimax line to h0 + r τ + a τ²/2 over [0, hh].
                let off = -a * hh * hh / 16.0;
                let rate = r + 0.5 * a * hh;
                held(c, k, |m| off + rate * m as f64 * dt)
            })
        };
        // Sends on the heading alone, from the first sample.
        let holds: Vec<usize> = (0..c.h.len()).map(&rpw_hold).collect();
        let forced = {
            let (mut k, mut sends) = (12, 1);
            while k + holds[k] + 1 < c.h.len() {
                k += holds[k] + 1;
                sends += 1;
            }
            sends
        };
        let timed = {
            let (mut k, mut sends) = (12, 1);
            while k + holds[k] + 1 < c.h.len() {
                k = (k + 1..=k + holds[k] + 1)
                    .max_by_key(|&j| j + holds[j])
                    .unwrap();
                sends += 1;
            }
            sends
        };
        // Sent early: past `alpha` of the threshold where the 0.2 s fit's
        // curvature is under `gamma`.
        for (g, &gamma) in GAMMAS.iter().enumerate() {
            for (a, &alpha) in ALPHAS.iter().enumerate() {
                let (mut u, mut sends) = (12, 1);
                for (k, acc) in accel.iter().enumerate().skip(13) {
                    let e = (c.h[u] + rpw_rate[u] * (k - u) as f64 * dt - c.h[k]).abs();
                    if e > LIM || (e > alpha * LIM && acc.abs() < gamma.to_radians()) {
                        u = k;
                        sends += 1;
                    }
                }
                early[g * ALPHAS.len() + a] += sends;
            }
        }
        forced_total += forced;
        println!(
            "{}  {:.3} {:.3} {:.3}     {:.3} {:.3} {:.3}   {:.3} ({:.3}) | {:>3} {:>4}",
            c.name,
            mean(&rpw_hold),
            mean(&|k| oracle(c, k, false)),
            mean(&|k| oracle(c, k, true)),
            centred(0.1),
            centred(0.2),
            centred(0.3),
            mean(&|k| held(c, k, learnt(c, k, &others))),
            mean(&|k| held(c, k, learnt(c, k, &own))),
            forced,
            timed,
        );
    }
    let (best, at) = early
        .iter()
        .enumerate()
        .map(|(i, &n)| (n, i))
        .min()
        .unwrap();
    println!(
        "sent early (the best of {} settings): {best} updates against {forced_total} \
         (past {:.0}% of the threshold, curvature under {}°/s²)",
        early.len(),
        ALPHAS[at % ALPHAS.len()] * 100.0,
        GAMMAS[at / ALPHAS.len()],
    );
}
