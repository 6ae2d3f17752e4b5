//! Packet-loss concealment by pitch repetition (the idea of ITU-T G.711
//! Appendix I): a lost frame continues the last pitch period heard,
//! fading over consecutive losses, and the first real frame after a loss
//! cross-fades from the continuation so nothing clicks.
//!
//! Why not libopus's own PLC: as translated in unsafe-libopus 0.2.0 it
//! drives its output to full scale within a millisecond for any input
//! (codec.rs, test `unsafe_libopus_plc_saturates`).

/// Samples per channel of the cross-fade into the next real frame (2.5 ms).
const XFADE: usize = 120;
/// Pitch periods searched, samples at 48 kHz (2.5 ms to 15 ms: 67–400 Hz).
const MIN_PERIOD: usize = 120;
const MAX_PERIOD: usize = 720;
/// Samples compared in the period search (10 ms).
const WINDOW: usize = 480;

#[derive(Debug, Clone)]
pub struct Concealer {
    channels: usize,
    frame: usize,
    /// The last `2 × frame` samples heard, per channel.
    history: Vec<Vec<f32>>,
    /// Concealed frames in a row so far.
    run: u32,
    period: usize,
    /// Position within the repeated period.
    phase: usize,
}

impl Concealer {
    #[must_use]
    pub fn new(channels: usize, frame: usize) -> Self {
        Self {
            channels,
            frame,
            history: vec![vec![0.0; 2 * frame]; channels],
            run: 0,
            period: MIN_PERIOD,
            phase: 0,
        }
    }

    /// Gain at the start of concealed frame `run` (0-based): full, then
    /// −3 dB per frame down to silence after five.
    fn gain(run: u32) -> f32 {
        (1.0 - 0.25 * run as f32).max(0.0)
    }

    fn continuation(&self, ch: usize, n: usize) -> f32 {
        let h = &self.history[ch];
        h[h.len() - self.period + (self.phase + n) % self.period]
    }

    /// Takes a frame that was really decoded (interleaved).
    pub fn decoded(&mut self, out: &mut [f32]) {
        let ch = self.channels;
        let frames = out.len() / ch;
        if self.run > 0 {
            let g = Self::gain(self.run);
            for i in 0..XFADE.min(frames) {
                let w = (i + 1) as f32 / (XFADE + 1) as f32;
                for c in 0..ch {
                    let tail = self.continuation(c, i) * g;
                    out[i * ch + c] = out[i * ch + c] * w + tail * (1.0 - w);
                }
            }
        }
        self.run = 0;
        self.phase = 0;
        for (c, h) in self.history.iter_mut().enumerate() {
            let keep = h.len().saturating_sub(frames);
            let from = h.len() - keep;
            h.copy_within(from.., 0);
            for (i, slot) in h[keep..].iter_mut().enumerate() {
                *slot = out[i * ch + c];
            }
        }
    }

    /// The pitch period of the history's end: the lag whose normalised
    /// correlation with the last `WINDOW` samples is highest.
    fn find_period(&self) -> usize {
        let len = self.history[0].len();
        let mono: Vec<f32> = (0..len)
            .map(|i| self.history.iter().map(|h| h[i]).sum::<f32>())
            .collect();
        let end = &mono[len - WINDOW..];
        let mut best = (MIN_PERIOD, f32::MIN);
        for lag in MIN_PERIOD..=MAX_PERIOD.min(len - WINDOW) {
            let past = &mono[len - WINDOW - lag..len - lag];
            let (mut xy, mut yy) = (0.0f32, 0.0f32);
            for (a, b) in end.iter().zip(past) {
                xy += a * b;
                yy += b * b;
            }
            let score = if yy > 1e-9 { xy / yy.sqrt() } else { 0.0 };
            if score > best.1 {
                best = (lag, score);
            }
        }
        best.0
    }

    /// Fills one lost frame (interleaved).
    pub fn conceal(&mut self, out: &mut [f32]) {
        let ch = self.channels;
        if self.run == 0 {
            self.period = self.find_period();
            self.phase = 0;
        }
        let (g0, g1) = (Self::gain(self.run), Self::gain(self.run + 1));
        let frames = (out.len() / ch).min(self.frame);
        for i in 0..frames {
            let g = g0 + (g1 - g0) * (i as f32 / frames as f32);
            for c in 0..ch {
                out[i * ch + c] = self.continuation(c, i) * g;
            }
        }
        self.phase = (self.phase + frames) % self.period;
        self.run += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn continues_a_tone_in_phase_and_fades_over_a_long_loss() {
        let hz = 200.0f32;
        let tone = |n: usize| 0.5 * (std::f32::consts::TAU * hz * n as f32 / 48_000.0).sin();
        let mut c = Concealer::new(1, 960);
        let mut frame: Vec<f32> = (0..960).map(tone).collect();
        c.decoded(&mut frame);
        let mut frame: Vec<f32> = (960..1920).map(tone).collect();
        c.decoded(&mut frame);
        let mut lost = vec![0.0; 960];
        c.conceal(&mut lost);
        // 200 Hz has a 240-sample period: the continuation is the tone.
        let err: f32 = lost[..240]
            .iter()
            .enumerate()
            .map(|(i, x)| (x - tone(1920 + i)).abs())
            .fold(0.0, f32::max);
        assert!(err < 0.05, "max error {err}");
        for _ in 0..5 {
            c.conceal(&mut lost);
        }
        assert!(
            lost.iter().all(|x| x.abs() < 1e-6),
            "silent after a long loss"
        );
    }

    #[test]
    fn silence_conceals_as_silence() {
        let mut c = Concealer::new(2, 960);
        let mut out = vec![1.0; 1920];
        c.conceal(&mut out);
        assert!(out.iter().all(|x| *x == 0.0));
    }
}
