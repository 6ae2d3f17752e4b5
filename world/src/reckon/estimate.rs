//! The pilot's estimator: robust derivatives and the stride from viewpoint
//! samples that come at any rate.
//!
//! Derivatives come from a least-squares quadratic over a short window
//! (noisy one-frame differences cost updates). The stride comes from a fit
//! over the last two strides of a trend plus the first two harmonics of the
//! stride frequency: in time for the heading (quadratic trend) and the
//! root's height, and in the walker's path frame for the floor position
//! (along the trend heading, the sway about it turning with it), so that a
//! stride carries through a turn. The stride period starts from how people
//! walk — the cadence the mocap relation of [`crate::anim::gait::MOCAP`]
//! gives at this speed for a leg as long as the root is high — and is
//! refined to the period, within ±15% of that, whose fit in time leaves the
//! least residual (measured in units of the update thresholds; the same
//! search on the path-frame fit sent more on the clips). Evaluated at the newest sample the fit has no
//! lag: the trend is the locomotion, the harmonics are the sway (see
//! [`crate::state::Gait`]). When the pilot sees the body's feet, the period
//! is read from them instead (the time between the left ankle's passing the
//! right one going forward, averaged over two strides).

use std::collections::VecDeque;

use glam::{DVec3, Vec3};

use super::lsq::Normal;
use crate::state::Gait;

/// One viewpoint sample: sender time, root position, facing (yaw).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    pub t_s: f64,
    pub pos: Vec3,
    pub heading: f32,
}

/// Derivatives at the newest sample.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Kinematics {
    pub t_s: f64,
    pub pos: Vec3,
    pub vel: Vec3,
    pub acc: Vec3,
    /// Unwrapped heading, radians.
    pub heading: f64,
    pub yaw_rate: f32,
    pub yaw_acc: f32,
}

/// A fitted stride: the locomotion at the newest sample and the sway.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GaitFit {
    /// The trend: the walker without its sway.
    pub loco: Kinematics,
    pub gait: Gait,
}

/// Hip height assumed when the samples do not show it, metres.
const TYPICAL_LEG_M: f32 = 0.9;
/// Slowest walk that gets a gait, m/s.
pub const MIN_GAIT_SPEED: f32 = 0.3;
/// Stride periods searched, around the mocap relation's, seconds.
pub const MIN_PERIOD_S: f64 = 0.6;
pub const MAX_PERIOD_S: f64 = 2.0;
/// Largest mean-square misfit (in threshold units) a gait may leave: its
/// residual must stay within about half the thresholds.
const MAX_GAIT_MISFIT: f64 = 0.25;
/// Strides the gait fit spans (fewer while history is short).
const FIT_STRIDES: f64 = 2.0;
/// How much history the estimator keeps, seconds.
const KEEP_S: f64 = 4.5;
/// How often the stride period is searched again, seconds.
const RESEARCH_S: f64 = 0.5;
/// Yaw sway smaller than this is no stride (radians): people sway 5–20°.
const MIN_YAW_SWAY: f64 = 1.0 * std::f64::consts::PI / 180.0;

/// The first two harmonics of angular frequency `w` at `tau`:
/// `[cos, sin, cos 2, sin 2]`.
fn harmonics(w: f64, tau: f64) -> [f64; 4] {
    [
        (w * tau).cos(),
        (w * tau).sin(),
        (2.0 * w * tau).cos(),
        (2.0 * w * tau).sin(),
    ]
}

/// Harmonic coefficients `[cos, sin, cos 2, sin 2]` in `τ = t − t₀` as the
/// same series in `τ′ = t − t₁`, where `delta = ω (t₁ − t₀)`.
fn rereferenced(c: [f64; 4], delta: f64) -> [f64; 4] {
    let turn = |a: f64, b: f64, d: f64| {
        let (s, co) = d.sin_cos();
        (a * co + b * s, b * co - a * s)
    };
    let (c1, s1) = turn(c[0], c[1], delta);
    let (c2, s2) = turn(c[2], c[3], 2.0 * delta);
    [c1, s1, c2, s2]
}

/// A stride fit's basis in time: a quadratic trend and [`harmonics`].
fn time_basis(w: f64, tau: f64) -> [f64; 7] {
    let h = harmonics(w, tau);
    [1.0, tau, tau * tau, h[0], h[1], h[2], h[3]]
}

/// The floor part of a stride fitted in the walker's path frame
/// ([`Estimator::path_fit`]), at the newest sample.
#[derive(Debug, Clone, Copy)]
struct PathFit {
    /// Floor position of the trend, (x, z), metres.
    pos: (f64, f64),
    /// Speed along the trend heading, m/s, and its rate, m/s².
    speed: f64,
    speed_rate: f64,
    /// Sideways speed (to the walker's left), m/s.
    drift: f64,
    /// Lateral (left) and forward sway, `[cos, sin, cos 2, sin 2]`, metres.
    lateral: [f64; 4],
    forward: [f64; 4],
}

#[derive(Debug, Clone, Copy)]
struct Row {
    t: f64,
    pos: DVec3,
    heading: f64,
}

#[derive(Debug, Clone, Default)]
pub struct Estimator {
    hist: VecDeque<Row>,
    period: Option<f64>,
    searched_at: f64,
    feet: StrideClock,
    /// The gait fit's span when the feet give the period, strides
    /// ([`FIT_STRIDES`] unless set otherwise, for the study of it).
    feet_fit_strides: Option<f64>,
}

/// The stride measured from the feet: the times the left ankle passed the
/// right one going forward (along the facing), one a stride.
#[derive(Debug, Clone, Default)]
struct StrideClock {
    /// The last sample's time and the ankles' fore-aft separation then
    /// (left minus right, metres).
    last: Option<(f64, f64)>,
    /// The newest crossings, oldest first.
    crossings: VecDeque<f64>,
}

/// Crossings the stride clock averages its period over (two strides).
const CLOCK_CROSSINGS: usize = 3;

impl StrideClock {
    fn push(&mut self, t: f64, separation: f64) {
        if let Some((t0, d0)) = self.last
            && t > t0
            && d0 < 0.0
            && separation >= 0.0
        {
            let u = -d0 / (separation - d0).max(1e-12);
            self.crossings.push_back(t0 + u * (t - t0));
            while self.crossings.len() > CLOCK_CROSSINGS {
                self.crossings.pop_front();
            }
        }
        self.last = Some((t, separation));
    }

    /// The newest crossing, seconds.
    fn last_crossing(&self) -> Option<f64> {
        self.crossings.back().copied()
    }

    /// The stride period, seconds, if the feet have been striding steadily
    /// up to `now`: two strides seen, each in the walking range, and the
    /// last crossing no older than one and a half of them.
    fn period(&self, now: f64) -> Option<f64> {
        let n = self.crossings.len();
        if n < 2 {
            return None;
        }
        let span = self.crossings[n - 1] - self.crossings[0];
        let period = span / (n - 1) as f64;
        let steady = self
            .crossings
            .iter()
            .zip(self.crossings.iter().skip(1))
            .all(|(a, b)| (MIN_PERIOD_S..=MAX_PERIOD_S).contains(&(b - a)));
        (steady && now - self.crossings[n - 1] <= 1.5 * period).then_some(period)
    }
}

/// The fit's weights: how many radians and metres are worth one unit of
/// misfit (the default update thresholds, 3° and 5 cm).
const YAW_UNIT: f64 = 3.0 * std::f64::consts::PI / 180.0;
const POS_UNIT: f64 = 0.05;

impl Estimator {
    #[must_use]
    pub fn new() -> Self {
        Self::default()
    }

    /// Takes a sample; samples not newer than the last are ignored.
    pub fn push(&mut self, s: Sample) {
        let heading = match self.hist.back() {
            Some(last) if s.t_s <= last.t => return,
            Some(last) => {
                last.heading
                    + f64::from(crate::angle::wrap_angle(
                        s.heading - last.heading.rem_euclid(std::f64::consts::TAU) as f32,
                    ))
            }
            None => f64::from(s.heading),
        };
        self.hist.push_back(Row {
            t: s.t_s,
            pos: s.pos.as_dvec3(),
            heading,
        });
        while self.hist.front().is_some_and(|r| s.t_s - r.t > KEEP_S) {
            self.hist.pop_front();
        }
    }

    /// The ankles (world) at the newest sample's time `t_s`, facing
    /// `heading`: the stride clock reads the period from them.
    pub fn push_feet(&mut self, t_s: f64, heading: f32, left: Vec3, right: Vec3) {
        let (s, c) = heading.sin_cos();
        let d = left - right;
        self.feet.push(t_s, f64::from(d.x * s + d.z * c));
    }

    /// This estimator with the gait fit spanning `strides` strides when the
    /// feet give the period (the training walks' study of the span:
    /// tests/reckon.rs `the_training_walks_table`).
    pub fn set_feet_fit_strides(&mut self, strides: f64) {
        self.feet_fit_strides = Some(strides);
    }

    /// The stride period the feet show now, if they stride steadily.
    #[must_use]
    pub fn feet_period(&self) -> Option<f64> {
        self.feet.period(self.hist.back()?.t)
    }

    #[must_use]
    pub fn len(&self) -> usize {
        self.hist.len()
    }

    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.hist.is_empty()
    }

    /// Seconds between the last two samples.
    #[must_use]
    pub fn last_interval_s(&self) -> Option<f64> {
        let n = self.hist.len();
        (n >= 2).then(|| self.hist[n - 1].t - self.hist[n - 2].t)
    }

    /// The samples of the last `window_s` seconds, newest first (headings
    /// unwrapped).
    pub fn recent(&self, window_s: f64) -> impl Iterator<Item = Sample> + '_ {
        let last = self.hist.back().map_or(0.0, |r| r.t);
        self.hist
            .iter()
            .rev()
            .take_while(move |r| last - r.t <= window_s + 1e-9)
            .map(|r| Sample {
                t_s: r.t,
                pos: r.pos.as_vec3(),
                heading: r.heading as f32,
            })
    }

    /// Horizontal speed over the newest sample interval (for start/stop,
    /// which must be seen within one sample).
    #[must_use]
    pub fn step_velocity(&self) -> Option<Vec3> {
        let n = self.hist.len();
        if n < 2 {
            return None;
        }
        let (a, b) = (self.hist[n - 2], self.hist[n - 1]);
        Some(((b.pos - a.pos) / (b.t - a.t)).as_vec3())
    }

    /// Quadratic least-squares derivatives over the last `window_s`.
    #[must_use]
    pub fn kinematics(&self, window_s: f64) -> Option<Kinematics> {
        let last = *self.hist.back()?;
        let rows: Vec<&Row> = self
            .hist
            .iter()
            .rev()
            .take_while(|r| last.t - r.t <= window_s + 1e-9)
            .collect();
        if rows.len() < 2 {
            return Some(Kinematics {
                t_s: last.t,
                pos: last.pos.as_vec3(),
                heading: last.heading,
                ..Kinematics::default()
            });
        }
        // A quadratic needs a few samples; with fewer, a line.
        let fit = |y: &dyn Fn(&Row) -> f64| -> Option<[f64; 3]> {
            if rows.len() >= 4 {
                let mut n = Normal::<3>::default();
                for r in &rows {
                    let tau = r.t - last.t;
                    n.add(&[1.0, tau, tau * tau], y(r), 1.0);
                }
                n.solve(1e-12)
            } else {
                let mut n = Normal::<2>::default();
                for r in &rows {
                    n.add(&[1.0, r.t - last.t], y(r), 1.0);
                }
                n.solve(1e-12).map(|[a, b]| [a, b, 0.0])
            }
        };
        let x = fit(&|r| r.pos.x)?;
        let y = fit(&|r| r.pos.y)?;
        let z = fit(&|r| r.pos.z)?;
        let h = fit(&|r| r.heading)?;
        Some(Kinematics {
            t_s: last.t,
            pos: DVec3::new(x[0], y[0], z[0]).as_vec3(),
            vel: DVec3::new(x[1], y[1], z[1]).as_vec3(),
            acc: DVec3::new(2.0 * x[2], 2.0 * y[2], 2.0 * z[2]).as_vec3(),
            heading: h[0],
            yaw_rate: h[1] as f32,
            yaw_acc: (2.0 * h[2]) as f32,
        })
    }

    /// The stride fit at the newest sample, if the walker sways periodically.
    pub fn gait(&mut self) -> Option<GaitFit> {
        let last = *self.hist.back()?;
        let kin = self.kinematics(0.5)?;
        let speed = Vec3::new(kin.vel.x, 0.0, kin.vel.z).length();
        if speed < MIN_GAIT_SPEED {
            self.period = None;
            return None;
        }
        // The root's height is the leg length when the samples are of the
        // hips; samples on the floor (a driver's viewpoint) get a typical
        // adult's.
        let leg = if (0.5..1.3).contains(&kin.pos.y) {
            kin.pos.y
        } else {
            TYPICAL_LEG_M
        };
        let steps_per_min = crate::anim::gait::MOCAP.cadence_steps_per_min(speed, leg);
        let prior = (120.0 / f64::from(steps_per_min)).clamp(MIN_PERIOD_S, MAX_PERIOD_S);
        if self.hist.front().is_none_or(|f| last.t - f.t < prior) {
            return None;
        }
        if let Some(p) = self.feet_period() {
            // The feet say the period: no search in the root's sway.
            self.period = Some(p);
            self.searched_at = last.t;
        } else if self.period.is_none() || last.t - self.searched_at >= RESEARCH_S {
            self.searched_at = last.t;
            self.period = self.search_period(prior);
        }
        let period = self.period?;
        // The heading's trend and sway, and the vertical bob, from the fit
        // in time; the floor position from the fit in the path frame.
        let (mut fit, _) = self.fit(period)?;
        let (path, misfit) = self.path_fit(period, &fit)?;
        // A walk that does not repeat (turning, stopping, fidgeting) has no
        // sway worth forecasting: leave it to the circle.
        if misfit > MAX_GAIT_MISFIT {
            return None;
        }
        let amp = |c: &[f64; 7]| (c[3].hypot(c[4])).max(c[5].hypot(c[6]));
        // A stride shows in the facing first: a path that only bends (a
        // circle) leaves position residue a trend cannot follow, which is
        // not sway.
        let swaying = amp(&fit[3]) >= MIN_YAW_SWAY;
        if !swaying {
            return None;
        }
        let h = fit[3][0];
        // The walking frame at the newest sample: +X the walker's left, +Z
        // its front.
        let left = DVec3::new(h.cos(), 0.0, -h.sin());
        let fwd = DVec3::new(h.sin(), 0.0, h.cos());
        let mut sway = [[0.0f32; 4]; 3];
        for k in 0..4 {
            sway[0][k] = path.lateral[k] as f32;
            sway[1][k] = fit[1][3 + k] as f32;
            sway[2][k] = path.forward[k] as f32;
        }
        // The locomotion at the newest sample: along the trend heading at
        // the path's speed (plus its drift), turning with the heading's
        // trend rate (d fwd/dθ = left).
        let turn = fit[3][1];
        let vel = fwd * path.speed + left * path.drift;
        let acc = fwd * path.speed_rate + left * (path.speed * turn);
        for (axis, (p, (v, a))) in [
            (0, (path.pos.0, (vel.x, acc.x))),
            (2, (path.pos.1, (vel.z, acc.z))),
        ] {
            fit[axis][0] = p;
            fit[axis][1] = v;
            fit[axis][2] = a / 2.0;
        }
        // Phase zero where the left foot passes the right (see Gait): the
        // feet's last crossing, else the hips' furthest sway to the right
        // (the lateral sway's first harmonic at its least).
        let w = std::f64::consts::TAU / period;
        let t_ref = match self.feet_period().and(self.feet.last_crossing()) {
            Some(c) => c,
            None => {
                let l = path.lateral;
                let at = (l[1].atan2(l[0]) + std::f64::consts::PI) / w;
                last.t + (at.rem_euclid(period) - period)
            }
        }
        .max(0.0);
        let delta = w * (t_ref - last.t);
        let yaw =
            rereferenced([fit[3][3], fit[3][4], fit[3][5], fit[3][6]], delta).map(|c| c as f32);
        for axis in &mut sway {
            *axis = rereferenced(axis.map(f64::from), delta).map(|c| c as f32);
        }
        Some(GaitFit {
            loco: Kinematics {
                t_s: last.t,
                pos: DVec3::new(fit[0][0], fit[1][0], fit[2][0]).as_vec3(),
                vel: DVec3::new(fit[0][1], fit[1][1], fit[2][1]).as_vec3(),
                acc: DVec3::new(2.0 * fit[0][2], 2.0 * fit[1][2], 2.0 * fit[2][2]).as_vec3(),
                heading: h,
                yaw_rate: fit[3][1] as f32,
                yaw_acc: (2.0 * fit[3][2]) as f32,
            },
            gait: Gait::new((t_ref * 1e6).round() as u64, period as f32, yaw, sway),
        })
    }

    /// The samples a stride fit spans, newest first: the last
    /// [`FIT_STRIDES`] strides, or `None` with too few for its unknowns.
    fn stride_rows(&self, period: f64) -> Option<Vec<&Row>> {
        let last = self.hist.back()?;
        let strides = if self.feet_period().is_some() {
            self.feet_fit_strides.unwrap_or(FIT_STRIDES)
        } else {
            FIT_STRIDES
        };
        let window = strides * period;
        let rows: Vec<&Row> = self
            .hist
            .iter()
            .rev()
            .take_while(|r| last.t - r.t <= window)
            .collect();
        (rows.len() >= 14).then_some(rows)
    }

    /// Trend plus two harmonics in time over the last two strides, for x,
    /// y, z and heading; with the misfit in threshold units (mean square).
    fn fit(&self, period: f64) -> Option<([[f64; 7]; 4], f64)> {
        let last = self.hist.back()?;
        let w = std::f64::consts::TAU / period;
        let mut ns = [
            Normal::<7>::default(),
            Normal::default(),
            Normal::default(),
            Normal::default(),
        ];
        let rows = self.stride_rows(period)?;
        let basis = |tau: f64| time_basis(w, tau);
        for r in &rows {
            let b = basis(r.t - last.t);
            for (n, y) in ns.iter_mut().zip([r.pos.x, r.pos.y, r.pos.z, r.heading]) {
                n.add(&b, y, 1.0);
            }
        }
        let mut c = [[0.0; 7]; 4];
        for (ci, n) in c.iter_mut().zip(&ns) {
            *ci = n.solve(1e-10)?;
        }
        let mut misfit = 0.0;
        for r in &rows {
            let b = basis(r.t - last.t);
            let at = |c: &[f64; 7]| c.iter().zip(b).map(|(c, b)| c * b).sum::<f64>();
            let dp = DVec3::new(
                r.pos.x - at(&c[0]),
                r.pos.y - at(&c[1]),
                r.pos.z - at(&c[2]),
            );
            let dh = r.heading - at(&c[3]);
            misfit += (dp.length() / POS_UNIT).powi(2) + (dh / YAW_UNIT).powi(2);
        }
        Some((c, misfit / rows.len() as f64))
    }

    /// The floor position in the walker's path frame, over the window of
    /// [`Self::fit`]: the trend heading `θ(τ)` of the heading fit (`world`)
    /// carries the walk, at speed `v₀ + v₁·τ` along it plus a constant
    /// sideways drift, and the sway about it (lateral and forward harmonics
    /// in the frame `θ(τ)` turns), so a stride learnt on a straight stretch
    /// carries through a turn, as the drones forecast it (in the frame of
    /// the predicted heading). A fit in world axes would need a trend of x
    /// and z over two strides, which no quadratic gives for an arc. With the
    /// misfit of the whole stride (the vertical and heading of `world`), in
    /// threshold units, mean square.
    fn path_fit(&self, period: f64, world: &[[f64; 7]; 4]) -> Option<(PathFit, f64)> {
        let last = self.hist.back()?;
        let w = std::f64::consts::TAU / period;
        let rows = self.stride_rows(period)?;
        let c = &world[3];
        let theta = |tau: f64| c[0] + c[1] * tau + c[2] * tau * tau;
        // (left, front) in the floor plane as (x, z) pairs.
        let frame = |tau: f64| {
            let (s, co) = theta(tau).sin_cos();
            ([co, -s], [s, co])
        };
        // The integrals from the newest sample back to each sample (τ ≤ 0)
        // of front, τ·front and left, by the trapezoid rule on a grid a
        // quarter of the sample interval.
        const SUB: usize = 4;
        let mut integrals = Vec::with_capacity(rows.len());
        let mut sum = [[0.0f64; 2]; 3];
        let mut prev = 0.0;
        let integrand = |s: f64| {
            let (l, f) = frame(s);
            [f, [s * f[0], s * f[1]], l]
        };
        for r in &rows {
            let tau = r.t - last.t;
            for k in 0..SUB {
                let a = prev + (tau - prev) * k as f64 / SUB as f64;
                let b = prev + (tau - prev) * (k + 1) as f64 / SUB as f64;
                let (fa, fb) = (integrand(a), integrand(b));
                for (j, sj) in sum.iter_mut().enumerate() {
                    for (d, sd) in sj.iter_mut().enumerate() {
                        *sd += 0.5 * (fa[j][d] + fb[j][d]) * (b - a);
                    }
                }
            }
            prev = tau;
            integrals.push(sum);
        }
        // One row per floor axis d (0: x, 1: z).
        let basis = |i: usize, tau: f64, d: usize| -> [f64; 13] {
            let (l, f) = frame(tau);
            let h = harmonics(w, tau);
            let mut row = [0.0; 13];
            row[d] = 1.0;
            row[2] = integrals[i][0][d];
            row[3] = integrals[i][1][d];
            row[4] = integrals[i][2][d];
            for k in 0..4 {
                row[5 + k] = l[d] * h[k];
                row[9 + k] = f[d] * h[k];
            }
            row
        };
        let mut n = Normal::<13>::default();
        for (i, r) in rows.iter().enumerate() {
            let tau = r.t - last.t;
            n.add(&basis(i, tau, 0), r.pos.x, 1.0);
            n.add(&basis(i, tau, 1), r.pos.z, 1.0);
        }
        let x = n.solve(1e-10)?;
        let mut misfit = 0.0;
        for (i, r) in rows.iter().enumerate() {
            let tau = r.t - last.t;
            let at = |row: [f64; 13]| row.iter().zip(&x).map(|(a, b)| a * b).sum::<f64>();
            let b7 = time_basis(w, tau);
            let at7 = |c: &[f64; 7]| c.iter().zip(b7).map(|(c, b)| c * b).sum::<f64>();
            let dp = DVec3::new(
                r.pos.x - at(basis(i, tau, 0)),
                r.pos.y - at7(&world[1]),
                r.pos.z - at(basis(i, tau, 1)),
            );
            let dh = r.heading - at7(&world[3]);
            misfit += (dp.length() / POS_UNIT).powi(2) + (dh / YAW_UNIT).powi(2);
        }
        let fit = PathFit {
            pos: (x[0], x[1]),
            speed: x[2],
            speed_rate: x[3],
            drift: x[4],
            lateral: [x[5], x[6], x[7], x[8]],
            forward: [x[9], x[10], x[11], x[12]],
        };
        Some((fit, misfit / rows.len() as f64))
    }

    /// The period within ±15% of `prior` whose fit leaves least misfit.
    fn search_period(&self, prior: f64) -> Option<f64> {
        let span = self.hist.back()?.t - self.hist.front()?.t;
        let mut best: Option<(f64, f64)> = None;
        for k in -15..=15 {
            let p = prior * (1.0 + f64::from(k) * 0.01);
            if span >= p
                && let Some((_, m)) = self.fit(p)
                && best.is_none_or(|(_, b)| m < b)
            {
                best = Some((p, m));
            }
        }
        best.map(|(p, _)| p)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn feed(e: &mut Estimator, f: impl Fn(f64) -> (Vec3, f32), secs: f64) {
        let mut t = 0.0;
        while t <= secs + 1e-9 {
            let (pos, heading) = f(t);
            e.push(Sample {
                t_s: t,
                pos,
                heading,
            });
            t += 1.0 / 60.0;
        }
    }

    #[test]
    fn quadratic_motion_gives_exact_derivatives() {
        let mut e = Estimator::new();
        feed(
            &mut e,
            |t| {
                (
                    Vec3::new(t as f32 * 1.2, 0.9, (0.5 * t * t) as f32),
                    0.3 * t as f32,
                )
            },
            2.0,
        );
        let k = e.kinematics(0.2).unwrap();
        assert!((k.vel - Vec3::new(1.2, 0.0, 2.0)).length() < 1e-3, "{k:?}");
        assert!((k.acc - Vec3::new(0.0, 0.0, 1.0)).length() < 1e-2, "{k:?}");
        assert!((k.yaw_rate - 0.3).abs() < 1e-3);
    }

    #[test]
    fn a_swaying_walk_is_split_into_trend_and_sway() {
        let period = 1.1;
        let w = std::f64::consts::TAU / period;
        let mut e = Estimator::new();
        feed(
            &mut e,
            |t| {
                let yaw = 0.1 * (w * t).sin();
                let lat = 0.025 * (w * t).cos();
                let bob = 0.02 * (2.0 * w * t).cos();
                (
                    Vec3::new(lat as f32, (0.95 + bob) as f32, (1.3 * t) as f32),
                    yaw as f32,
                )
            },
            3.0,
        );
        let g = e.gait().expect("a gait");
        assert!(
            (f64::from(g.gait.period_s()) - period).abs() < 0.03,
            "{:?}",
            g.gait
        );
        assert!((g.loco.vel.z - 1.3).abs() < 0.02, "{:?}", g.loco);
        assert!(g.loco.heading.abs() < 0.01);
        // The forecast half a stride ahead matches the generator.
        let t = 3.0 + period / 2.0;
        let (yaw, off) = g.gait.at((t * 1e6) as u64);
        assert!((f64::from(yaw) - 0.1 * (w * t).sin()).abs() < 0.01, "{yaw}");
        assert!(
            (f64::from(off.x) - 0.025 * (w * t).cos()).abs() < 0.003,
            "{off}"
        );
        assert!(
            (f64::from(off.y) - 0.02 * (2.0 * w * t).cos()).abs() < 0.003,
            "{off}"
        );
    }

    /// A stride learnt through a turn is forecast turning with the walker:
    /// a swaying walk on a 3 m circle (50° of arc over the two strides the
    /// fit spans), forecast a quarter and half a stride ahead as the drones
    /// do (measured: 1.7 mm and 0.3° off half a stride ahead; fitted in
    /// world axes, as before, 9.5 cm).
    #[test]
    fn a_swaying_walk_round_a_bend_is_forecast_in_its_path_frame() {
        use super::super::predict::{Model, predict};
        use crate::state::{AvatarState, yaw_quat};
        let (period, speed, radius) = (1.1, 1.2f32, 3.0f32);
        let w = std::f64::consts::TAU / period;
        let turn = speed / radius;
        let walker = |t: f64| {
            let loco =
                super::super::predict::along_circle(Vec3::ZERO, Vec3::Z * speed, turn, t as f32);
            let heading = turn * t as f32;
            let (left, _) = super::super::predict::frame(heading);
            let lat = 0.025 * (w * t).cos();
            let yaw = 0.1 * (w * t).sin();
            (
                loco + left * lat as f32 + Vec3::Y * 0.95,
                heading + yaw as f32,
            )
        };
        let mut e = Estimator::new();
        feed(&mut e, walker, 3.0);
        let g = e.gait().expect("a gait round the bend");
        let state = AvatarState {
            time_us: 3_000_000,
            pos_world: g.loco.pos,
            orientation: yaw_quat(g.loco.heading as f32),
            velocity_world: g.loco.vel,
            angular_velocity_world: Vec3::Y * g.loco.yaw_rate,
            curvature: super::super::pilot::curvature(g.loco.vel, g.loco.acc),
            ..AvatarState::default()
        };
        for ahead in [0.25, 0.5] {
            let t = 3.0 + ahead * period;
            let (p, h) = predict(Model::Ours, &state, Some(&g.gait), (t * 1e6).round() as u64);
            let (want_p, want_h) = walker(t);
            let (dp, dh) = ((p - want_p).length(), (h - want_h).abs().to_degrees());
            assert!(dp < 0.01 && dh < 1.0, "{ahead} stride ahead: {dp} m, {dh}°");
        }
    }

    #[test]
    fn the_feet_give_the_stride_period_and_stop_giving_it_when_they_stop() {
        let mut e = Estimator::new();
        let period = 1.1;
        for k in 0..=300 {
            let t = f64::from(k) / 60.0;
            // Facing +X; the ankles swing ±0.3 m fore and aft in antiphase
            // for 3 s, then stand side by side.
            let swing = if t < 3.0 {
                0.3 * (std::f64::consts::TAU * t / period).sin() as f32
            } else {
                0.0
            };
            let heading = std::f32::consts::FRAC_PI_2;
            e.push_feet(
                t,
                heading,
                Vec3::new(swing, 0.1, 0.1),
                Vec3::new(-swing, 0.1, -0.1),
            );
            e.push(Sample {
                t_s: t,
                pos: Vec3::new(1.2 * t as f32, 0.9, 0.0),
                heading,
            });
            if (2.5..3.0).contains(&t) {
                let p = e.feet_period().expect("two strides seen");
                assert!((p - period).abs() < 0.01, "{p} at {t}");
            }
        }
        assert_eq!(e.feet_period(), None, "standing feet give no stride");
    }

    #[test]
    fn a_gait_is_the_same_series_from_its_new_phase_zero() {
        let c = [0.3, -0.2, 0.05, 0.1];
        let (w, t0, t1) = (5.0, 2.0, 1.7);
        let d = rereferenced(c, w * (t1 - t0));
        for k in 0..20 {
            let t = 1.0 + 0.1 * f64::from(k);
            let at = |c: [f64; 4], r: f64| {
                let h = harmonics(w, t - r);
                c.iter().zip(h).map(|(a, b)| a * b).sum::<f64>()
            };
            assert!((at(c, t0) - at(d, t1)).abs() < 1e-12, "{t}");
        }
    }

    #[test]
    fn with_feet_the_gaits_phase_zero_is_the_left_foot_passing_the_right() {
        let period = 1.1;
        let mut e = Estimator::new();
        let mut fit = None;
        for k in 0..=240 {
            let t = f64::from(k) / 60.0;
            let w = std::f64::consts::TAU * t / period;
            let swing = 0.3 * w.sin() as f32;
            // Walking +Z, the heading swaying with the stride.
            let heading = 0.1 * w.sin() as f32;
            e.push_feet(
                t,
                heading,
                Vec3::new(0.1, 0.1, swing),
                Vec3::new(-0.1, 0.1, -swing),
            );
            e.push(Sample {
                t_s: t,
                pos: Vec3::new(0.02 * w.cos() as f32, 0.9, 1.2 * t as f32),
                heading,
            });
            fit = e.gait().or(fit);
        }
        let g = fit.expect("a gait").gait;
        // The last upward crossing of left − right before 4 s is at 3.3 s.
        assert!((g.t_ref_us as f64 * 1e-6 - 3.3).abs() < 0.01, "{g:?}");
        assert!((g.period_s() - 1.1).abs() < 0.002, "{g:?}");
        assert!((g.stride_phase(g.t_ref_us + 550_000) - 0.5).abs() < 1e-3);
    }

    #[test]
    fn a_smooth_circle_has_no_gait() {
        let mut e = Estimator::new();
        feed(
            &mut e,
            |t| {
                let a = t * 0.5;
                (
                    Vec3::new(2.0 * a.cos() as f32, 0.0, 2.0 * a.sin() as f32),
                    -a as f32,
                )
            },
            3.0,
        );
        assert!(e.gait().is_none());
    }
}
