//! The binaural panner: where a speaker's mouth is relative to a
//! listener's head, and the cues that put the voice there.
//!
//! Frames: the listener frame is the head's, with the H-Anim axes of the
//! whole project (world/src/lib.rs): +Z ahead, +X to the LEFT, +Y up.
//! Azimuth is measured from straight ahead, positive towards the
//! listener's RIGHT (clockwise seen from above, as the MIT KEMAR set
//! numbers it), elevation positive up.
//!
//! Cues, all from a rigid spherical head of radius `a`:
//! - interaural time difference, Woodworth's formula
//!   `ITD = a/c · (φ + sin φ)` with φ the lateral angle (Woodworth &
//!   Schlosberg 1954; Brown & Duda 1998 §II.A), rendered as a fractional
//!   delay on the far ear;
//! - head shadow, Brown & Duda's one-pole one-zero model (1998, eq. 2–3):
//!   `H(ω, θ) = (1 + jαω/2ω₀) / (1 + jω/2ω₀)`, `ω₀ = c/a`,
//!   `α(θ) = (1 + α_min/2) + (1 − α_min/2) cos(θ/θ_min · π)`, θ the angle
//!   between the ear and the source, discretised by the bilinear transform;
//! - distance attenuation, the inverse-distance-clamped law (OpenAL's),
//!   silent beyond the zone's maximum distance.
//!
//! Every parameter glides linearly across a frame from its value in the
//! previous frame, so a moving speaker never clicks.

use glam::{Quat, Vec3};

use crate::codec::SAMPLE_RATE;

/// A listener's head: position at eye height and orientation (identity
/// looks along +Z), world frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeadPose {
    pub pos_world: Vec3,
    pub orientation: Quat,
}

/// Where a source lies relative to a head.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Geometry {
    /// Radians from ahead, positive to the listener's right, in (-π, π].
    pub azimuth: f32,
    /// Radians above the horizontal plane.
    pub elevation: f32,
    /// Metres.
    pub distance: f32,
}

/// Azimuth, elevation and distance of `mouth_world` seen from `head`.
#[must_use]
pub fn geometry(head: &HeadPose, mouth_world: Vec3) -> Geometry {
    let offset_listener = head.orientation.inverse() * (mouth_world - head.pos_world);
    let distance = offset_listener.length();
    if distance < 1e-6 || !distance.is_finite() {
        return Geometry {
            azimuth: 0.0,
            elevation: 0.0,
            distance: 0.0,
        };
    }
    let dir_listener = offset_listener / distance;
    Geometry {
        // Right is −X in the listener frame.
        azimuth: (-dir_listener.x).atan2(dir_listener.z),
        elevation: dir_listener.y.clamp(-1.0, 1.0).asin(),
        distance,
    }
}

/// Loudness against distance, set per zone.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DistanceModel {
    /// Distance at which the gain is 1, metres.
    pub reference_m: f32,
    /// How fast the gain falls beyond the reference (1 = inverse distance).
    pub rolloff: f32,
    /// Beyond this nothing is heard at all, metres.
    pub max_m: f32,
}

impl Default for DistanceModel {
    fn default() -> Self {
        Self {
            reference_m: 1.0,
            rolloff: 1.0,
            max_m: 20.0,
        }
    }
}

impl DistanceModel {
    /// The gain at `distance_m`, or `None` beyond the maximum (inaudible).
    #[must_use]
    pub fn gain(&self, distance_m: f32) -> Option<f32> {
        if distance_m.is_nan() || distance_m > self.max_m {
            return None;
        }
        let r = self.reference_m.max(1e-3);
        let d = distance_m.clamp(r, self.max_m.max(r));
        Some(r / (r + self.rolloff.max(0.0) * (d - r)))
    }
}

/// The spherical head.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeadModel {
    /// Head radius, metres (8.75 cm, Brown & Duda's average adult).
    pub radius_m: f32,
    pub speed_of_sound: f32,
    /// Where the ears sit, degrees from ahead (Brown & Duda place them
    /// slightly behind the interaural axis, at ±100°).
    pub ear_angle_deg: f32,
    /// Head-shadow depth at the shadowed pole (Brown & Duda: 0.1).
    pub alpha_min: f32,
    /// Angle of deepest shadow, degrees (Brown & Duda: 150°).
    pub theta_min_deg: f32,
    /// Extra low-frequency level difference at 90°, dB per ear (boost
    /// near, cut far), below `lf_shelf_hz`. A sphere separates low voices
    /// by under 2 dB at 440 Hz and KEMAR itself by 4.0 dB; meetings need
    /// a voice on the left to sound clearly on the left, so the panner
    /// lateralises low frequencies more than a head does. Broadband ILD
    /// hardly moves (speech energy sits above the shelf); the KEMAR test
    /// still holds.
    pub lf_ild_db: f32,
    pub lf_shelf_hz: f32,
}

impl Default for HeadModel {
    fn default() -> Self {
        Self {
            radius_m: 0.0875,
            speed_of_sound: 343.0,
            ear_angle_deg: 100.0,
            alpha_min: 0.1,
            theta_min_deg: 150.0,
            lf_ild_db: 3.5,
            lf_shelf_hz: 1_000.0,
        }
    }
}

/// Fixed delay both ears get, samples: keeps the cubic interpolator's
/// taps inside the samples already received.
pub const BASE_DELAY: f32 = 2.0;
/// Samples of a speaker's past signal kept for the delay lines.
pub const HISTORY: usize = 64;

impl HeadModel {
    /// Woodworth's interaural time difference, seconds; positive when the
    /// source is to the right (the right ear hears it first).
    #[must_use]
    pub fn itd(&self, g: &Geometry) -> f32 {
        let lateral = (g.azimuth.sin() * g.elevation.cos())
            .clamp(-1.0, 1.0)
            .asin();
        self.radius_m / self.speed_of_sound * (lateral + lateral.sin())
    }

    /// Brown & Duda's α for an ear that sees the source at `theta` radians
    /// from its own axis.
    #[must_use]
    pub fn alpha(&self, theta: f32) -> f32 {
        let theta_min = self.theta_min_deg.to_radians();
        (1.0 + self.alpha_min / 2.0)
            + (1.0 - self.alpha_min / 2.0) * (theta / theta_min * std::f32::consts::PI).cos()
    }

    /// Angles between each ear's axis and the source, radians (left, right).
    #[must_use]
    pub fn incidence(&self, g: &Geometry) -> (f32, f32) {
        // Source direction in (right, up, ahead) components.
        let s = Vec3::new(
            g.azimuth.sin() * g.elevation.cos(),
            g.elevation.sin(),
            g.azimuth.cos() * g.elevation.cos(),
        );
        let e = self.ear_angle_deg.to_radians();
        let right = Vec3::new(e.sin(), 0.0, e.cos());
        let left = Vec3::new(-e.sin(), 0.0, e.cos());
        (
            s.dot(left).clamp(-1.0, 1.0).acos(),
            s.dot(right).clamp(-1.0, 1.0).acos(),
        )
    }

    /// The cues for a source at `g`, heard with overall `gain`.
    #[must_use]
    pub fn cues(&self, g: &Geometry, gain: f32) -> Cues {
        let itd_samples = self.itd(g) * SAMPLE_RATE as f32;
        let (inc_l, inc_r) = self.incidence(g);
        let lateral = g.azimuth.sin() * g.elevation.cos();
        let shelf = |sign: f32| 10f32.powf(sign * self.lf_ild_db * lateral / 20.0) - 1.0;
        Cues {
            lf_left: shelf(-1.0),
            lf_right: shelf(1.0),
            delay_left: BASE_DELAY + itd_samples.max(0.0),
            delay_right: BASE_DELAY + (-itd_samples).max(0.0),
            alpha_left: self.alpha(inc_l),
            alpha_right: self.alpha(inc_r),
            gain,
        }
    }

    /// The power each ear gets of a tone at `hz` from a source placed by
    /// `cues` at unit gain (left, right): the head's shadow and the low
    /// shelf, as `Voice::accumulate` and `EarFilters::finish` apply them.
    #[must_use]
    pub fn ear_power(&self, cues: &Cues, hz: f32) -> (f32, f32) {
        let w = std::f32::consts::TAU * hz / SAMPLE_RATE as f32;
        let (cos, sin) = (w.cos(), -w.sin());
        let k = self.k();
        let c = self.lp_coef();
        // |a + b·e^{-jω}|² with a, b real.
        let mag2 = |a: f32, b: f32| (a + b * cos).powi(2) + (b * sin).powi(2);
        let den = mag2(1.0 + k, 1.0 - k);
        // The low-pass c / (1 − (1 − c)e^{-jω}), as a complex number.
        let (lr, li) = {
            let (dr, di) = (1.0 - (1.0 - c) * cos, -(1.0 - c) * sin);
            let d2 = dr * dr + di * di;
            (c * dr / d2, -c * di / d2)
        };
        let ear = |alpha: f32, lf: f32| {
            let shadow = mag2(1.0 + alpha * k, 1.0 - alpha * k) / den;
            let shelf = (1.0 + lf * lr).powi(2) + (lf * li).powi(2);
            shadow * shelf
        };
        (
            ear(cues.alpha_left, cues.lf_left),
            ear(cues.alpha_right, cues.lf_right),
        )
    }

    /// The gain that brings a source at `g` to the same power at the ears,
    /// at `hz`, as it has before the head's shadow (both ears' mean): a
    /// voice evened this way is as loud from any direction, still placed
    /// by its balance between the ears and their delays.
    #[must_use]
    pub fn evening(&self, g: &Geometry, hz: f32) -> f32 {
        let (l, r) = self.ear_power(&self.cues(g, 1.0), hz);
        let mean = (l + r) / 2.0;
        if mean > 1e-6 {
            mean.sqrt().recip()
        } else {
            1.0
        }
    }

    /// `K = fs/ω₀`, the bilinear transform's constant for this head.
    fn k(&self) -> f32 {
        SAMPLE_RATE as f32 * self.radius_m / self.speed_of_sound
    }

    /// The low shelf's one-pole low-pass coefficient `c`
    /// (`lp = lp₁ + c·(x − lp₁)`, corner at `lf_shelf_hz`).
    fn lp_coef(&self) -> f32 {
        1.0 - (-std::f32::consts::TAU * self.lf_shelf_hz / SAMPLE_RATE as f32).exp()
    }
}

/// Render parameters for one source at one listener, for one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cues {
    /// Samples.
    pub delay_left: f32,
    pub delay_right: f32,
    pub alpha_left: f32,
    pub alpha_right: f32,
    /// Low-shelf gain minus one, per ear (see `HeadModel::lf_ild_db`).
    pub lf_left: f32,
    pub lf_right: f32,
    pub gain: f32,
}

/// A speaker's decoded signal with enough past for the delay lines:
/// `HISTORY` old samples, then the current frame.
#[derive(Debug, Clone)]
pub struct SpeakerSignal {
    buf: Vec<f32>,
    frame: usize,
    /// The current frame's energy (sum of squares).
    energy: f32,
}

impl SpeakerSignal {
    #[must_use]
    pub fn new(frame: usize) -> Self {
        Self {
            buf: vec![0.0; HISTORY + frame],
            frame,
            energy: 0.0,
        }
    }

    /// Moves on to the next frame (`pcm` must hold one frame; shorter is
    /// padded with silence, longer cut).
    pub fn push(&mut self, pcm: &[f32]) {
        self.buf.copy_within(self.frame.., 0);
        let dst = &mut self.buf[HISTORY..];
        let n = pcm.len().min(dst.len());
        dst[..n].copy_from_slice(&pcm[..n]);
        dst[n..].fill(0.0);
        self.energy = self.current().iter().map(|x| x * x).sum();
    }

    /// The current frame's energy, the sum of its samples' squares.
    #[must_use]
    pub fn energy(&self) -> f32 {
        self.energy
    }

    /// The current frame.
    #[must_use]
    pub fn current(&self) -> &[f32] {
        &self.buf[HISTORY..]
    }

    #[must_use]
    pub fn frame_len(&self) -> usize {
        self.frame
    }

    /// The signal `delay` samples before sample `n` of the current frame,
    /// by cubic (Catmull-Rom) interpolation. `delay` ≥ `BASE_DELAY`.
    #[inline]
    fn at(&self, n: usize, delay: f32) -> f32 {
        // `pos` is positive (delays are far shorter than the history), so
        // truncation is the floor, without a libm call.
        let pos = ((HISTORY + n) as f32 - delay).max(1.0);
        let i = (pos as usize).min(self.buf.len() - 3);
        let t = pos - i as f32;
        let w = &self.buf[i - 1..i + 3];
        let (y0, y1, y2, y3) = (w[0], w[1], w[2], w[3]);
        let a = -0.5 * y0 + 1.5 * y1 - 1.5 * y2 + 0.5 * y3;
        let b = y0 - 2.5 * y1 + 2.0 * y2 - 0.5 * y3;
        let c = -0.5 * y0 + 0.5 * y2;
        ((a * t + b) * t + c) * t + y1
    }

    /// Fills `out` with samples `start`, `start + 1`, … of the current
    /// frame, sample `i` delayed by `delay0 + (i + 1)·ddelay` samples (the
    /// glide from the frame's start; its step comes before each sample). A delay that does not glide has the same fractional part
    /// throughout: one set of interpolation weights, then a plain 4-tap
    /// filter.
    fn delayed(&self, start: usize, delay0: f32, ddelay: f32, out: &mut [f32]) {
        if ddelay == 0.0 {
            let pos = ((HISTORY + start) as f32 - delay0).max(1.0);
            let i = pos as usize;
            if i + out.len() + 2 <= self.buf.len() && (HISTORY + start) as f32 - delay0 >= 1.0 {
                let t = pos - i as f32;
                // Catmull-Rom as weights on y0..y3 (the `at` polynomial
                // expanded in t).
                let (t2, t3) = (t * t, t * t * t);
                let w0 = -0.5 * t3 + t2 - 0.5 * t;
                let w1 = 1.5 * t3 - 2.5 * t2 + 1.0;
                let w2 = -1.5 * t3 + 2.0 * t2 + 0.5 * t;
                let w3 = 0.5 * t3 - 0.5 * t2;
                let w = &self.buf[i - 1..i + out.len() + 2];
                for (j, o) in out.iter_mut().enumerate() {
                    *o = w0 * w[j] + w1 * w[j + 1] + w2 * w[j + 2] + w3 * w[j + 3];
                }
                return;
            }
        }
        // A gliding delay: in runs of samples whose tap position's whole
        // part moves on by one sample each (its fraction `t` then moves by
        // −ddelay per sample), the four taps are consecutive and the
        // weights a cubic in a `t` that steps linearly: a loop the
        // compiler vectorises. A delay glides by a few samples a frame at
        // most, so the runs are long; where a run would leave the signal,
        // the per-sample interpolation takes over.
        let mut j = 0;
        while j < out.len() {
            let i_frame = start + j;
            let pos = (HISTORY + i_frame) as f32 - (delay0 + (i_frame + 1) as f32 * ddelay);
            if pos < 1.0 || ddelay.abs() > 0.5 {
                out[j] = self.at(i_frame, delay0 + (i_frame + 1) as f32 * ddelay);
                j += 1;
                continue;
            }
            let base = pos as usize;
            let t0 = pos - base as f32;
            // Samples until `t` leaves [0, 1).
            let steps = if ddelay > 0.0 {
                t0 / ddelay
            } else if ddelay < 0.0 {
                (1.0 - t0) / -ddelay
            } else {
                f32::INFINITY
            };
            let run = (steps.max(0.0).min((out.len() - j) as f32) as usize)
                .max(1)
                .min(out.len() - j)
                .min(self.buf.len().saturating_sub(base + 2));
            if run == 0 {
                out[j] = self.at(i_frame, delay0 + (i_frame + 1) as f32 * ddelay);
                j += 1;
                continue;
            }
            let w = &self.buf[base - 1..base + run + 2];
            for (k, o) in out[j..j + run].iter_mut().enumerate() {
                let t = t0 - k as f32 * ddelay;
                let (t2, t3) = (t * t, t * t * t);
                let w0 = -0.5 * t3 + t2 - 0.5 * t;
                let w1 = 1.5 * t3 - 2.5 * t2 + 1.0;
                let w2 = -1.5 * t3 + 2.0 * t2 + 0.5 * t;
                let w3 = 0.5 * t3 - 0.5 * t2;
                *o = w0 * w[k] + w1 * w[k + 1] + w2 * w[k + 2] + w3 * w[k + 3];
            }
            j += run;
        }
    }
}

/// Samples the panner works on at a time: a voice's delayed signals sit
/// in a stack buffer this long, in L1 cache, between its passes.
const BLOCK: usize = 64;

/// `1, 2, …, BLOCK` as floats: a glide's steps within a block (converting
/// an integer index per sample would not vectorise).
const STEPS: [f32; BLOCK] = {
    let mut s = [0.0; BLOCK];
    let mut i = 0;
    while i < BLOCK {
        s[i] = (i + 1) as f32;
        i += 1;
    }
    s
};

/// A parameter gliding across the frame: its value at sample `i` is
/// `v0 + (i + 1)·dv`.
#[derive(Debug, Clone, Copy)]
struct Glide {
    v0: f32,
    dv: f32,
}

impl Glide {
    fn new(from: f32, to: f32, step: f32) -> Self {
        Self {
            v0: from,
            dv: (to - from) * step,
        }
    }

    /// Its value before the block starting at sample `start`: the block's
    /// sample `j` has `base + STEPS[j]·dv`.
    fn base(self, start: usize) -> f32 {
        self.v0 + start as f32 * self.dv
    }
}

/// What every voice of one listener's mix adds, per ear, ahead of the
/// filters' poles (see [`Voice::accumulate`]): `direct` is the head
/// shadow's numerator output times the voice's gain, `shelf` the same
/// times the voice's low-shelf amount. One frame each; [`EarFilters`]
/// turns them into the listener's stereo frame.
#[derive(Debug, Clone, Default)]
pub struct EarSums {
    direct_l: Vec<f32>,
    shelf_l: Vec<f32>,
    direct_r: Vec<f32>,
    shelf_r: Vec<f32>,
    /// The filters' working buffer.
    scratch: Vec<f32>,
}

impl EarSums {
    /// Empties the sums for a frame of `n` samples.
    pub fn clear(&mut self, n: usize) {
        for v in [
            &mut self.direct_l,
            &mut self.shelf_l,
            &mut self.direct_r,
            &mut self.shelf_r,
        ] {
            v.clear();
            v.resize(n, 0.0);
        }
    }
}

/// A listener's ear filters: the poles of the head shadow and of the low
/// shelf, which are the same for every voice (they depend on the head
/// alone), so that they run once per listener on the sum of its voices
/// instead of once per voice. State: each recursion's last output.
#[derive(Debug, Clone, Copy, Default)]
pub struct EarFilters {
    /// Left ear: the head shadow's direct and shelf paths, and the shelf's
    /// low-pass; then the right ear's.
    left: (f32, f32, f32),
    right: (f32, f32, f32),
}

impl EarFilters {
    /// Runs the poles over `sums` (one frame per ear, consumed) and adds
    /// the result into the interleaved stereo `out`:
    /// `ear = H(direct) + LP(H(shelf))`, with `H` the head shadow's pole
    /// `y = x − a₁·y₁` and `LP` the shelf's low-pass
    /// `lp = lp₁ + c·(x − lp₁)`.
    pub fn finish(&mut self, head: &HeadModel, sums: &mut EarSums, out: &mut [f32]) {
        let k = head.k();
        let pole = -(1.0 - k) / (1.0 + k);
        let c = head.lp_coef();
        let n = sums.direct_l.len().min(out.len() / 2);
        let w = &mut sums.scratch;
        for (v, y) in [
            (&mut sums.direct_l, &mut self.left.0),
            (&mut sums.shelf_l, &mut self.left.1),
            (&mut sums.direct_r, &mut self.right.0),
            (&mut sums.shelf_r, &mut self.right.1),
        ] {
            one_pole(pole, &mut v[..n], y, w);
        }
        for (v, y) in [
            (&mut sums.shelf_l, &mut self.left.2),
            (&mut sums.shelf_r, &mut self.right.2),
        ] {
            for x in &mut v[..n] {
                *x *= c;
            }
            one_pole(1.0 - c, &mut v[..n], y, w);
        }
        let it = out[..2 * n]
            .chunks_exact_mut(2)
            .zip(&sums.direct_l[..n])
            .zip(&sums.shelf_l[..n])
            .zip(&sums.direct_r[..n])
            .zip(&sums.shelf_r[..n]);
        for ((((o, &dl), &ll), &dr), &lr) in it {
            o[0] += dl + ll;
            o[1] += dr + lr;
        }
        // Flush denormals: a silent mix must not slow the filters down.
        let tiny = |v: &mut f32| {
            if v.abs() < 1e-20 {
                *v = 0.0;
            }
        };
        for v in [
            &mut self.left.0,
            &mut self.left.1,
            &mut self.left.2,
            &mut self.right.0,
            &mut self.right.1,
            &mut self.right.2,
        ] {
            tiny(v);
        }
    }
}

/// The recursion `y[n] = x[n] + p·y[n−1]` over `v` in place, `y_prev`
/// the output before it (moved on), `w` a scratch buffer. Four samples at
/// a time: unrolled four steps it is
/// `y[n] = x[n] + p·x[n−1] + p²·x[n−2] + p³·x[n−3] + p⁴·y[n−4]`, a filter
/// the compiler vectorises and then four recursions side by side, one
/// multiply-add on the chain per four samples instead of one per sample
/// (one at a time, these chains were most of the panner's time). The
/// vectors' four lanes are all real samples: left to pair two chains
/// itself, the compiler filled the spare lanes with stale values that the
/// pole shrank into denormals, ten times slower.
fn one_pole(p: f32, v: &mut [f32], y_prev: &mut f32, w: &mut Vec<f32>) {
    let n = v.len();
    let (p2, p3) = (p * p, p * p * p);
    let p4 = p2 * p2;
    // The filter, from the inputs (before any is overwritten); `w[4..]`
    // is written before it is read, so it needs no clearing.
    w.resize(n, 0.0);
    for j in 4..n {
        w[j] = v[j] + p * v[j - 1] + p2 * v[j - 2] + p3 * v[j - 3];
    }
    // The first four one at a time, from the output before them.
    let mut y = *y_prev;
    for x in &mut v[..n.min(4)] {
        y = *x + p * y;
        *x = y;
    }
    if n > 4 {
        let whole = 4 + (n - 4) / 4 * 4;
        let mut prev = [v[0], v[1], v[2], v[3]];
        for (wc, yc) in w[4..whole]
            .chunks_exact(4)
            .zip(v[4..whole].chunks_exact_mut(4))
        {
            for k in 0..4 {
                prev[k] = wc[k] + p4 * prev[k];
                yc[k] = prev[k];
            }
        }
        y = prev[3];
        for x in &mut v[whole..] {
            y = *x + p * y;
            *x = y;
        }
    }
    *y_prev = y;
}

/// The state one source keeps at one listener: last cues (for the glide)
/// and each ear's last delayed sample (the head shadow's numerator reads
/// one sample back).
#[derive(Debug, Clone, Default)]
pub struct Voice {
    prev: Option<Cues>,
    /// The geometry and gain `prev` was computed from, so that a source
    /// that has not moved (nor its listener) reuses its cues.
    placed: Option<(Geometry, f32)>,
    x_left: f32,
    x_right: f32,
    /// The ear filters and sums of [`Voice::render`], a voice rendered on
    /// its own (the mixer keeps one set per listener instead).
    alone: Option<Box<(EarFilters, EarSums)>>,
}

impl Voice {
    #[must_use]
    pub fn new() -> Self {
        Self::default()
    }

    /// The cues for a source at `g` heard with `gain`: [`HeadModel::cues`],
    /// or the last frame's cues again when neither has changed (a source
    /// and listener standing still, the common case: the cues take
    /// several transcendental functions).
    #[must_use]
    pub fn cues(&self, head: &HeadModel, g: &Geometry, gain: f32) -> Cues {
        match (self.placed, self.prev) {
            (Some((pg, pgain)), Some(c)) if pg == *g && pgain == gain => c,
            _ => head.cues(g, gain),
        }
    }

    /// Makes a new voice's first frame glide in from silence at `g`
    /// (instead of starting at its gain).
    pub fn start_silent(&mut self, head: &HeadModel, g: &Geometry) {
        self.prev = Some(head.cues(g, 0.0));
        self.placed = None;
    }

    /// As [`Voice::accumulate`], placed by geometry: the cues come from
    /// [`Voice::cues`] and are remembered with the geometry.
    pub fn accumulate_at(
        &mut self,
        head: &HeadModel,
        signal: &SpeakerSignal,
        g: &Geometry,
        gain: f32,
        sums: &mut EarSums,
    ) -> f32 {
        let cues = self.cues(head, g, gain);
        let e = self.accumulate(head, signal, cues, sums);
        self.placed = Some((*g, gain));
        e
    }

    /// Adds the current frame of `signal`, placed by `cues` (gliding from
    /// the previous frame's), into a listener's `sums`, ahead of the ear
    /// filters' poles ([`EarFilters::finish`] runs those once for all the
    /// listener's voices: the poles depend on the head alone, and the
    /// filters are linear). Returns the voice's energy at the ears before
    /// the head's shadow (its gain squared times its delayed signal's
    /// energy, both ears), which ranks the voices' shares of the mix.
    ///
    /// Per block of [`BLOCK`] samples and per ear, two passes, each a loop
    /// the compiler vectorises: the fractional delay (with the same delay
    /// across the frame, one set of four Catmull-Rom weights for the whole
    /// frame), then the head shadow's numerator, gliding,
    /// `((1 + αK) x + (1 − αK) x₁) / (1 + K)`, times the gain (and the
    /// shelf amount), into the sums. The gain and the shelf amount glide
    /// on the filters' input rather than their output: the same for a
    /// source that stands still, and as smooth for one that moves.
    pub fn accumulate(
        &mut self,
        head: &HeadModel,
        signal: &SpeakerSignal,
        cues: Cues,
        sums: &mut EarSums,
    ) -> f32 {
        let from = self.prev.unwrap_or(cues);
        self.prev = Some(cues);
        self.placed = None;
        let n = signal.frame_len().min(sums.direct_l.len());
        let k = head.k();
        let inv = 1.0 / (1.0 + k);
        // Every parameter moves by a fixed step per sample (the glide);
        // the head-shadow numerator's α enters as α·K/(1+K).
        let step = 1.0 / n.max(1) as f32;
        let gain = Glide::new(from.gain, cues.gain, step);
        let ears = [
            (
                Glide::new(from.delay_left, cues.delay_left, step),
                Glide::new(from.alpha_left * k * inv, cues.alpha_left * k * inv, step),
                Glide::new(from.lf_left, cues.lf_left, step),
            ),
            (
                Glide::new(from.delay_right, cues.delay_right, step),
                Glide::new(from.alpha_right * k * inv, cues.alpha_right * k * inv, step),
                Glide::new(from.lf_right, cues.lf_right, step),
            ),
        ];
        let mut s = [0.0f32; BLOCK + 1];
        // A source and listener standing still: nothing glides, and the
        // numerator is two fixed taps (the common case, and a third of
        // the work).
        let still = from == cues;
        for (e, (delay, alpha, shelf)) in ears.into_iter().enumerate() {
            let (x_prev, direct, shelved) = if e == 0 {
                (&mut self.x_left, &mut sums.direct_l, &mut sums.shelf_l)
            } else {
                (&mut self.x_right, &mut sums.direct_r, &mut sums.shelf_r)
            };
            let mut start = 0;
            while start < n {
                let m = BLOCK.min(n - start);
                s[0] = *x_prev;
                signal.delayed(start, delay.v0, delay.dv, &mut s[1..=m]);
                *x_prev = s[m];
                let d = &mut direct[start..start + m];
                let sh = &mut shelved[start..start + m];
                let it = d.iter_mut().zip(sh.iter_mut()).zip(&s[1..=m]).zip(&s[..m]);
                if still {
                    // u = g·((inv + α')·x + (inv − α')·x₁).
                    let (g, a, f) = (gain.v0, alpha.v0, shelf.v0);
                    let (b0, b1) = (g * (inv + a), g * (inv - a));
                    for (((d, sh), &x), &x1) in it {
                        let u = b0 * x + b1 * x1;
                        *d += u;
                        *sh += f * u;
                    }
                } else {
                    let (a0, da) = (alpha.base(start), alpha.dv);
                    let (f0, df) = (shelf.base(start), shelf.dv);
                    let (g0, dg) = (gain.base(start), gain.dv);
                    for ((((d, sh), &x), &x1), &t) in it.zip(&STEPS[..m]) {
                        let u = (g0 + t * dg) * (inv * (x + x1) + (a0 + t * da) * (x - x1));
                        *d += u;
                        *sh += (f0 + t * df) * u;
                    }
                }
                start += m;
            }
        }
        // Denormals: a silent voice must not slow anything down.
        for x in [&mut self.x_left, &mut self.x_right] {
            if x.abs() < 1e-20 {
                *x = 0.0;
            }
        }
        // The frame's energy at both ears before the head's shadow: the
        // mean of the squared gain over a linear glide, times the signal's
        // energy, twice (the ears' delays move it by a few samples).
        let (g0, g1) = (from.gain, cues.gain);
        2.0 * (g0 * g0 + g0 * g1 + g1 * g1) / 3.0 * signal.energy()
    }

    /// Adds the current frame of `signal`, placed by `cues`, into the
    /// interleaved stereo `out`: a voice on its own, with ear filters of
    /// its own ([`Voice::accumulate`] then [`EarFilters::finish`]).
    /// Returns the energy it added.
    pub fn render(
        &mut self,
        head: &HeadModel,
        signal: &SpeakerSignal,
        cues: Cues,
        out: &mut [f32],
    ) -> f32 {
        let n = signal.frame_len().min(out.len() / 2);
        let mut alone = self.alone.take().unwrap_or_default();
        let (filters, sums) = &mut *alone;
        sums.clear(n);
        self.accumulate(head, signal, cues, sums);
        let mut mine = vec![0.0; 2 * n];
        filters.finish(head, sums, &mut mine);
        for (o, m) in out.iter_mut().zip(&mine) {
            *o += m;
        }
        self.alone = Some(alone);
        mine.iter().map(|x| x * x).sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at_origin() -> HeadPose {
        HeadPose {
            pos_world: Vec3::new(0.0, 1.6, 0.0),
            orientation: Quat::IDENTITY,
        }
    }

    #[test]
    fn left_is_plus_x_and_right_is_positive_azimuth() {
        let h = at_origin();
        let left = geometry(&h, Vec3::new(2.0, 1.6, 0.0));
        let right = geometry(&h, Vec3::new(-2.0, 1.6, 0.0));
        let ahead = geometry(&h, Vec3::new(0.0, 1.6, 3.0));
        assert!((left.azimuth + std::f32::consts::FRAC_PI_2).abs() < 1e-5);
        assert!((right.azimuth - std::f32::consts::FRAC_PI_2).abs() < 1e-5);
        assert!(ahead.azimuth.abs() < 1e-6 && (ahead.distance - 3.0).abs() < 1e-6);
        // Turning the head left by 90° puts a source ahead on the right.
        let turned = HeadPose {
            orientation: world::yaw_quat(std::f32::consts::FRAC_PI_2),
            ..h
        };
        let g = geometry(&turned, Vec3::new(0.0, 1.6, 3.0));
        assert!((g.azimuth - std::f32::consts::FRAC_PI_2).abs() < 1e-5);
        let up = geometry(&h, Vec3::new(0.0, 2.6, 1.0));
        assert!((up.elevation - std::f32::consts::FRAC_PI_4).abs() < 1e-5);
    }

    #[test]
    fn distance_gain_falls_and_stops_at_the_maximum() {
        let m = DistanceModel::default();
        assert_eq!(m.gain(0.3), Some(1.0));
        assert_eq!(m.gain(1.0), Some(1.0));
        assert!((m.gain(4.0).unwrap() - 0.25).abs() < 1e-6);
        assert!(m.gain(20.0).is_some());
        assert_eq!(m.gain(20.01), None);
        assert_eq!(m.gain(f32::NAN), None);
    }

    #[test]
    fn woodworth_itd_is_zero_ahead_and_about_650us_at_the_side() {
        let h = HeadModel::default();
        let g = |az: f32| Geometry {
            azimuth: az.to_radians(),
            elevation: 0.0,
            distance: 2.0,
        };
        assert!(h.itd(&g(0.0)).abs() < 1e-9);
        let side = h.itd(&g(90.0));
        // a/c · (π/2 + 1) with a = 8.75 cm.
        assert!((side - 656e-6).abs() < 5e-6, "{side}");
        assert!((h.itd(&g(-90.0)) + side).abs() < 1e-9);
        assert!((h.itd(&g(30.0)) - h.itd(&g(150.0))).abs() < 1e-7);
    }

    #[test]
    fn head_shadow_brightens_the_near_ear_and_darkens_the_far_one() {
        let h = HeadModel::default();
        let c = h.cues(
            &Geometry {
                azimuth: std::f32::consts::FRAC_PI_2,
                elevation: 0.0,
                distance: 2.0,
            },
            1.0,
        );
        assert!(c.alpha_right > 1.9 && c.alpha_left < 0.3, "{c:?}");
        assert!(c.delay_left > c.delay_right + 30.0);
    }

    fn render_tone(hz: f32, cues: Cues) -> (f32, f32) {
        let head = HeadModel::default();
        let mut sig = SpeakerSignal::new(960);
        let mut v = Voice::new();
        let (mut l, mut r) = (0.0, 0.0);
        for f in 0..10 {
            let pcm = crate::codec::tests::sine(hz, 960, f * 960);
            sig.push(&pcm);
            let mut out = vec![0.0; 1920];
            v.render(&head, &sig, cues, &mut out);
            if f > 2 {
                l += out.iter().step_by(2).map(|x| x * x).sum::<f32>();
                r += out.iter().skip(1).step_by(2).map(|x| x * x).sum::<f32>();
            }
        }
        (l, r)
    }

    #[test]
    fn ear_power_matches_the_rendered_voice_and_evening_makes_every_direction_as_loud() {
        let head = HeadModel::default();
        let mut evened = Vec::new();
        for hz in [300.0, 750.0, 1500.0] {
            for deg in [0.0f32, 45.0, 90.0, 150.0, -120.0] {
                let g = Geometry {
                    azimuth: deg.to_radians(),
                    elevation: 0.0,
                    distance: 2.0,
                };
                let cues = head.cues(&g, 1.0);
                let (pl, pr) = head.ear_power(&cues, hz);
                let (l, r) = render_tone(hz, cues);
                let (l0, r0) = render_tone(
                    hz,
                    Cues {
                        alpha_left: 1.0,
                        alpha_right: 1.0,
                        lf_left: 0.0,
                        lf_right: 0.0,
                        ..cues
                    },
                );
                let db = |x: f32| 10.0 * x.log10();
                assert!(
                    (db(l / l0) - db(pl)).abs() < 0.2,
                    "{hz} Hz at {deg}°: left {} vs {}",
                    db(l / l0),
                    db(pl)
                );
                assert!(
                    (db(r / r0) - db(pr)).abs() < 0.2,
                    "{hz} Hz at {deg}°: right {} vs {}",
                    db(r / r0),
                    db(pr)
                );
                let e = head.evening(&g, hz);
                let (el, er) = render_tone(hz, Cues { gain: e, ..cues });
                evened.push((hz, deg, db((el + er) / (l0 + r0))));
            }
        }
        for (hz, deg, db) in &evened {
            assert!(db.abs() < 0.2, "{hz} Hz at {deg}° evened to {db:.2} dB");
        }
    }

    #[test]
    fn the_filter_matches_the_analog_model_at_low_and_high_frequencies() {
        let cues = Cues {
            delay_left: 2.0,
            delay_right: 2.0,
            alpha_left: 2.0,
            alpha_right: 0.1,
            lf_left: 0.0,
            lf_right: 0.0,
            gain: 1.0,
        };
        let (l, r) = render_tone(100.0, cues);
        assert!((10.0 * (l / r).log10()).abs() < 0.5, "DC is unshadowed");
        let (l, r) = render_tone(10_000.0, cues);
        let db = 10.0 * (l / r).log10();
        // |H(ω)| = |1 + jαw| / |1 + jw|, w = ω_a/2ω₀, with ω_a the
        // bilinear transform's warped frequency 2fs·tan(ω/2fs).
        let head = HeadModel::default();
        let w0 = head.speed_of_sound / head.radius_m;
        let wa = 2.0 * 48_000.0 * (std::f32::consts::TAU * 10_000.0 / 96_000.0).tan();
        let w = wa / (2.0 * w0);
        let mag = |a: f32| ((1.0 + (a * w).powi(2)) / (1.0 + w * w)).sqrt();
        let want = 20.0 * (mag(2.0) / mag(0.1)).log10();
        assert!(
            (db - want).abs() < 0.5,
            "{db} dB at 10 kHz, analog model {want}"
        );
    }

    /// The panner one sample at a time, straight from the module's
    /// formulas: the reference the block-wise [`Voice::render`] must
    /// match. The gain and the shelf amount glide on the filters' input.
    #[derive(Default)]
    struct PerSample {
        prev: Option<Cues>,
        /// Per ear: the last delayed sample, the head shadow's direct and
        /// shelf paths, the shelf's low-pass.
        left: (f32, f32, f32, f32),
        right: (f32, f32, f32, f32),
    }

    fn render_per_sample(
        v: &mut PerSample,
        head: &HeadModel,
        signal: &SpeakerSignal,
        cues: Cues,
        out: &mut [f32],
    ) {
        let from = v.prev.unwrap_or(cues);
        v.prev = Some(cues);
        let n = signal.frame_len();
        let k = head.k();
        let (a1, inv) = ((1.0 - k) / (1.0 + k), 1.0 / (1.0 + k));
        let step = 1.0 / n as f32;
        let c = 1.0 - (-std::f32::consts::TAU * head.lf_shelf_hz / SAMPLE_RATE as f32).exp();
        let lerp = |a: f32, b: f32, i: usize| a + (b - a) * step * (i + 1) as f32;
        for i in 0..n {
            let g = lerp(from.gain, cues.gain, i);
            for (ch, ear) in [&mut v.left, &mut v.right].into_iter().enumerate() {
                let (d, alpha, f) = if ch == 0 {
                    (
                        lerp(from.delay_left, cues.delay_left, i),
                        lerp(from.alpha_left, cues.alpha_left, i),
                        lerp(from.lf_left, cues.lf_left, i),
                    )
                } else {
                    (
                        lerp(from.delay_right, cues.delay_right, i),
                        lerp(from.alpha_right, cues.alpha_right, i),
                        lerp(from.lf_right, cues.lf_right, i),
                    )
                };
                let x = signal.at(i, d);
                // y = ((1 + αK) x + (1 − αK) x₁) / (1 + K) − a₁ y₁, on the
                // gained input, and again on the shelf's share of it.
                let u = g * ((1.0 + alpha * k) * x + (1.0 - alpha * k) * ear.0) * inv;
                ear.0 = x;
                ear.1 = u - a1 * ear.1;
                ear.2 = f * u - a1 * ear.2;
                ear.3 += (ear.2 - ear.3) * c;
                out[2 * i + ch] += ear.1 + ear.3;
            }
        }
    }

    #[test]
    fn the_block_wise_panner_matches_the_per_sample_one() {
        // 960: 20 ms, whole blocks; 482: a last block of 34 samples, whose
        // last two the recursions take one at a time.
        for frame in [960, 482] {
            let head = HeadModel::default();
            let mut sig = SpeakerSignal::new(frame);
            let (mut fast, mut slow) = (Voice::new(), PerSample::default());
            let mut worst = 0.0f32;
            let mut energy = (0.0f32, 0.0f32);
            for f in 0..12 {
                sig.push(&crate::codec::tests::sine(330.0, frame, f * frame));
                // Still for four frames, then walking round, then still again.
                let az = match f {
                    0..4 => -60.0f32,
                    4..8 => -60.0 + 35.0 * (f - 3) as f32,
                    _ => 80.0,
                };
                let g = Geometry {
                    azimuth: az.to_radians(),
                    elevation: 0.1,
                    distance: 1.5,
                };
                let cues = head.cues(&g, 0.7);
                let (mut a, mut b) = (vec![0.0; 2 * frame], vec![0.0; 2 * frame]);
                energy.0 += fast.render(&head, &sig, cues, &mut a);
                render_per_sample(&mut slow, &head, &sig, cues, &mut b);
                energy.1 += b.iter().map(|x| x * x).sum::<f32>();
                for (x, y) in a.iter().zip(&b) {
                    worst = worst.max((x - y).abs());
                }
            }
            // Rounding only (the signal peaks at 0.5 and the shadow boosts
            // it by at most 6 dB).
            assert!(worst < 1e-4, "frame {frame}: differs by {worst}");
            assert!(
                (energy.0 / energy.1 - 1.0).abs() < 1e-4,
                "frame {frame}: energy {energy:?}"
            );
        }
    }

    #[test]
    fn a_moving_source_glides_without_clicks() {
        let head = HeadModel::default();
        let mut sig = SpeakerSignal::new(960);
        let mut v = Voice::new();
        let mut prev_sample = 0.0f32;
        let mut worst = 0.0f32;
        for f in 0..20 {
            sig.push(&crate::codec::tests::sine(200.0, 960, f * 960));
            let az = if f % 2 == 0 { -80.0f32 } else { 80.0 };
            let g = Geometry {
                azimuth: az.to_radians(),
                elevation: 0.0,
                distance: 1.0,
            };
            let mut out = vec![0.0; 1920];
            v.render(&head, &sig, head.cues(&g, 1.0), &mut out);
            for s in out.iter().step_by(2) {
                worst = worst.max((s - prev_sample).abs());
                prev_sample = *s;
            }
        }
        // A 200 Hz sine of peak 1 (after the +6 dB shadow boost at most)
        // changes by at most 2π·200/48000 ≈ 0.026 per sample; a jump
        // between frames would show as far more.
        assert!(worst < 0.06, "largest step {worst}");
    }
}
