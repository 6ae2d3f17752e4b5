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

    /// `K = fs/ω₀`, the bilinear transform's constant for this head.
    fn k(&self) -> f32 {
        SAMPLE_RATE as f32 * self.radius_m / self.speed_of_sound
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
}

impl SpeakerSignal {
    #[must_use]
    pub fn new(frame: usize) -> Self {
        Self {
            buf: vec![0.0; HISTORY + frame],
            frame,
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
        for (j, o) in out.iter_mut().enumerate() {
            let i = start + j;
            *o = self.at(i, delay0 + (i + 1) as f32 * ddelay);
        }
    }
}

/// Samples the panner works on at a time: its delayed signals sit in two
/// stack buffers this long, in L1 cache, between the passes.
const BLOCK: usize = 64;

/// The state one source keeps at one listener: last cues (for the glide)
/// and the head-shadow filters' memories.
#[derive(Debug, Clone, Default)]
pub struct Voice {
    prev: Option<Cues>,
    /// The geometry and gain `prev` was computed from, so that a source
    /// that has not moved (nor its listener) reuses its cues.
    placed: Option<(Geometry, f32)>,
    /// (x[n−1], y[n−1]) per ear.
    left: (f32, f32),
    right: (f32, f32),
    /// Low-shelf low-pass memories per ear.
    lp: (f32, f32),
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

    /// As [`Voice::render`], placed by geometry: the cues come from
    /// [`Voice::cues`] and are remembered with the geometry.
    pub fn render_at(
        &mut self,
        head: &HeadModel,
        signal: &SpeakerSignal,
        g: &Geometry,
        gain: f32,
        out: &mut [f32],
    ) -> f32 {
        let cues = self.cues(head, g, gain);
        let e = self.render(head, signal, cues, out);
        self.placed = Some((*g, gain));
        e
    }

    /// Adds the current frame of `signal`, placed by `cues` (gliding from
    /// the previous frame's), into the interleaved stereo `out`. Returns
    /// the energy it added.
    ///
    /// Per block of [`BLOCK`] samples, two passes: the ears' fractional
    /// delays (with the same delay across the frame, one set of four
    /// Catmull-Rom weights for the whole frame, a loop the compiler
    /// vectorises), then the recursive filters, whose four independent
    /// recurrences (two ears, head shadow and shelf) run side by side.
    pub fn render(
        &mut self,
        head: &HeadModel,
        signal: &SpeakerSignal,
        cues: Cues,
        out: &mut [f32],
    ) -> f32 {
        let from = self.prev.unwrap_or(cues);
        self.prev = Some(cues);
        self.placed = None;
        let n = signal.frame_len().min(out.len() / 2);
        let k = head.k();
        let a1 = (1.0 - k) / (1.0 + k);
        let inv = 1.0 / (1.0 + k);
        let step = 1.0 / n.max(1) as f32;
        let lp_coef = 1.0 - (-std::f32::consts::TAU * head.lf_shelf_hz / SAMPLE_RATE as f32).exp();
        // Every parameter moves by a fixed step per sample (the glide);
        // the head-shadow numerator's α enters as α·K/(1+K).
        let ramp = |a: f32, b: f32| (a, (b - a) * step);
        let (mut g, dg) = ramp(from.gain, cues.gain);
        let (dl, ddl) = ramp(from.delay_left, cues.delay_left);
        let (dr, ddr) = ramp(from.delay_right, cues.delay_right);
        let (mut al, dal) = ramp(from.alpha_left * k * inv, cues.alpha_left * k * inv);
        let (mut ar, dar) = ramp(from.alpha_right * k * inv, cues.alpha_right * k * inv);
        let (mut fl, dfl) = ramp(from.lf_left, cues.lf_left);
        let (mut fr, dfr) = ramp(from.lf_right, cues.lf_right);
        let (mut xl, mut yl) = self.left;
        let (mut xr, mut yr) = self.right;
        let (mut lpl, mut lpr) = self.lp;
        let mut energy = 0.0;
        let (mut sl, mut sr) = ([0.0f32; BLOCK], [0.0f32; BLOCK]);
        let mut start = 0;
        while start < n {
            let m = BLOCK.min(n - start);
            signal.delayed(start, dl, ddl, &mut sl[..m]);
            signal.delayed(start, dr, ddr, &mut sr[..m]);
            let o = &mut out[2 * start..2 * (start + m)];
            for ((o, &sl), &sr) in o.chunks_exact_mut(2).zip(&sl[..m]).zip(&sr[..m]) {
                g += dg;
                al += dal;
                ar += dar;
                fl += dfl;
                fr += dfr;
                // y = ((1 + αK) x + (1 − αK) x₁) / (1 + K) − a₁ y₁
                let l = inv * (sl + xl) + al * (sl - xl) - a1 * yl;
                let r = inv * (sr + xr) + ar * (sr - xr) - a1 * yr;
                (xl, yl, xr, yr) = (sl, l, sr, r);
                lpl += (l - lpl) * lp_coef;
                lpr += (r - lpr) * lp_coef;
                let ol = (l + fl * lpl) * g;
                let or = (r + fr * lpr) * g;
                o[0] += ol;
                o[1] += or;
                energy += ol * ol + or * or;
            }
            start += m;
        }
        // Flush denormals: a silent voice must not slow the filters down.
        let tiny = |v: f32| if v.abs() < 1e-20 { 0.0 } else { v };
        self.left = (tiny(xl), tiny(yl));
        self.right = (tiny(xr), tiny(yr));
        self.lp = (tiny(lpl), tiny(lpr));
        energy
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

    /// The panner as it was first written, one sample at a time: the
    /// reference the block-wise [`Voice::render`] must match.
    fn render_per_sample(
        v: &mut Voice,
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
        let lp_coef = 1.0 - (-std::f32::consts::TAU * head.lf_shelf_hz / SAMPLE_RATE as f32).exp();
        let lerp = |a: f32, b: f32, i: usize| a + (b - a) * step * (i + 1) as f32;
        let ((mut xl, mut yl), (mut xr, mut yr), (mut lpl, mut lpr)) = (v.left, v.right, v.lp);
        for i in 0..n {
            let g = lerp(from.gain, cues.gain, i);
            let sl = signal.at(i, lerp(from.delay_left, cues.delay_left, i));
            let sr = signal.at(i, lerp(from.delay_right, cues.delay_right, i));
            let al = lerp(from.alpha_left, cues.alpha_left, i) * k * inv;
            let ar = lerp(from.alpha_right, cues.alpha_right, i) * k * inv;
            let l = inv * (sl + xl) + al * (sl - xl) - a1 * yl;
            let r = inv * (sr + xr) + ar * (sr - xr) - a1 * yr;
            (xl, yl, xr, yr) = (sl, l, sr, r);
            lpl += (l - lpl) * lp_coef;
            lpr += (r - lpr) * lp_coef;
            out[2 * i] += (l + lerp(from.lf_left, cues.lf_left, i) * lpl) * g;
            out[2 * i + 1] += (r + lerp(from.lf_right, cues.lf_right, i) * lpr) * g;
        }
        (v.left, v.right, v.lp) = ((xl, yl), (xr, yr), (lpl, lpr));
    }

    #[test]
    fn the_block_wise_panner_matches_the_per_sample_one() {
        let head = HeadModel::default();
        let mut sig = SpeakerSignal::new(960);
        let (mut fast, mut slow) = (Voice::new(), Voice::new());
        let mut worst = 0.0f32;
        for f in 0..12 {
            sig.push(&crate::codec::tests::sine(330.0, 960, f * 960));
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
            let (mut a, mut b) = (vec![0.0; 1920], vec![0.0; 1920]);
            fast.render(&head, &sig, cues, &mut a);
            render_per_sample(&mut slow, &head, &sig, cues, &mut b);
            for (x, y) in a.iter().zip(&b) {
                worst = worst.max((x - y).abs());
            }
        }
        // Rounding only (the signal peaks at 0.5 and the shadow boosts it
        // by at most 6 dB).
        assert!(worst < 1e-4, "differs by {worst}");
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
