//! The microphone and the speakers through cpal (cargo feature `device`;
//! on Linux cpal needs ALSA's headers, Debian's libasound2-dev).
//!
//! The device's callback runs on cpal's audio thread and does nothing but
//! push samples into, or pop them from, a lock-free ring buffer (rtrb, one
//! producer and one consumer; rodio's `microphone.rs` does the same): no
//! locks, no allocation, no codec there. Everything else, mixing down to
//! mono, framing, underruns, runs in [`Mic::fill`] and [`Speaker::write`]
//! on the caller's 20 ms clock.
//!
//! A machine without a sound card usually still names a default device,
//! whose configuration or stream calls then fail (../shared/DESIGN.md,
//! "Dependencies"): every such failure is [`DeviceError::NoDevice`], whose
//! message names the simulated source and file sink to use instead.

use cpal::traits::{DeviceTrait, HostTrait, StreamTrait};
use cpal::{SampleFormat, StreamConfig};
use rtrb::{Consumer, Producer, RingBuffer};

use crate::codec::SAMPLE_RATE;

/// Samples per channel the rings hold: 200 ms at 48 kHz.
const RING_FRAMES: usize = 9_600;
/// Samples per channel the microphone may run ahead of its reader before
/// the excess is dropped (60 ms: the reader's clock and the card's drift).
const MIC_AHEAD: usize = 2_880;

const FALLBACK: &str = "talk with a simulated microphone such as --mic sine:440, and hear the zone by recording it with --speaker ogg:FILE";

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum DeviceError {
    #[error("no audio device: the {what} cannot be opened ({detail}); {FALLBACK}")]
    NoDevice { what: &'static str, detail: String },
    #[error(
        "the {what} cannot run at 48 kHz in 32-bit float or 16-bit samples (it offers {offered}); {FALLBACK}"
    )]
    NoConfig { what: &'static str, offered: String },
}

fn no_device(what: &'static str, detail: impl ToString) -> DeviceError {
    DeviceError::NoDevice {
        what,
        detail: detail.to_string(),
    }
}

/// A 48 kHz configuration in a sample format the rings take.
fn pick(
    what: &'static str,
    configs: impl Iterator<Item = cpal::SupportedStreamConfigRange>,
) -> Result<(StreamConfig, SampleFormat), DeviceError> {
    let mut offered = Vec::new();
    let mut best: Option<cpal::SupportedStreamConfig> = None;
    for range in configs {
        offered.push(format!(
            "{}–{} Hz × {} ch {:?}",
            range.min_sample_rate(),
            range.max_sample_rate(),
            range.channels(),
            range.sample_format()
        ));
        let format_ok = matches!(range.sample_format(), SampleFormat::F32 | SampleFormat::I16);
        if format_ok && let Some(c) = range.try_with_sample_rate(SAMPLE_RATE) {
            // Float first, then the fewest channels.
            let better = best.as_ref().is_none_or(|b| {
                (
                    c.sample_format() == SampleFormat::F32,
                    std::cmp::Reverse(c.channels()),
                ) > (
                    b.sample_format() == SampleFormat::F32,
                    std::cmp::Reverse(b.channels()),
                )
            });
            if better {
                best = Some(c);
            }
        }
    }
    let Some(c) = best else {
        if offered.is_empty() {
            return Err(no_device(what, "it offers no configuration"));
        }
        return Err(DeviceError::NoConfig {
            what,
            offered: offered.join(", "),
        });
    };
    let format = c.sample_format();
    let mut config = c.config();
    config.buffer_size = cpal::BufferSize::Default;
    Ok((config, format))
}

/// Which way a device carries sound.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Direction {
    Input,
    Output,
}

impl Direction {
    /// The device's name in errors.
    fn what(self) -> &'static str {
        match self {
            Self::Input => "microphone",
            Self::Output => "speaker",
        }
    }
}

/// The system's default device for `dir`, and a 48 kHz configuration of
/// it the rings take.
fn open(dir: Direction) -> Result<(cpal::Device, StreamConfig, SampleFormat), DeviceError> {
    let what = dir.what();
    let host = cpal::default_host();
    let device = match dir {
        Direction::Input => host.default_input_device(),
        Direction::Output => host.default_output_device(),
    };
    let name = match dir {
        Direction::Input => "input",
        Direction::Output => "output",
    };
    let device = device
        .ok_or_else(|| no_device(what, format!("the system names no default {name} device")))?;
    let configs: Vec<cpal::SupportedStreamConfigRange> = match dir {
        Direction::Input => device
            .supported_input_configs()
            .map_err(|e| no_device(what, e))?
            .collect(),
        Direction::Output => device
            .supported_output_configs()
            .map_err(|e| no_device(what, e))?
            .collect(),
    };
    let (config, format) = pick(what, configs.into_iter())?;
    Ok((device, config, format))
}

/// The default microphone, captured into a ring.
pub struct Mic {
    _stream: cpal::Stream,
    rx: Consumer<f32>,
    channels: usize,
    started: bool,
    /// Frames [`Mic::fill`] padded with silence because the card had not
    /// delivered enough yet.
    pub underruns: u64,
}

impl std::fmt::Debug for Mic {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Mic")
            .field("channels", &self.channels)
            .field("underruns", &self.underruns)
            .finish()
    }
}

impl Mic {
    /// Opens and starts the system's default input device at 48 kHz.
    pub fn open_default() -> Result<Self, DeviceError> {
        const WHAT: &str = "microphone";
        let (device, config, format) = open(Direction::Input)?;
        let channels = usize::from(config.channels.max(1));
        let (mut tx, rx) = RingBuffer::<f32>::new(RING_FRAMES * channels);
        let on_error = |e: cpal::Error| tracing_free_log("microphone", &e);
        let stream = match format {
            SampleFormat::F32 => device.build_input_stream::<f32, _, _>(
                config,
                move |data, _| push_all(&mut tx, data.iter().copied()),
                on_error,
                None,
            ),
            _ => device.build_input_stream::<i16, _, _>(
                config,
                move |data, _| push_all(&mut tx, data.iter().map(|&x| f32::from(x) / 32_768.0)),
                on_error,
                None,
            ),
        }
        .map_err(|e| no_device(WHAT, e))?;
        stream.play().map_err(|e| no_device(WHAT, e))?;
        Ok(Self {
            _stream: stream,
            rx,
            channels,
            started: false,
            underruns: 0,
        })
    }

    /// Fills `out` with the next mono samples: the card's channels
    /// averaged. Until the card has delivered a whole frame, and whenever
    /// it falls behind, the rest is silence; when it has run ahead of the
    /// reader by more than 60 ms, the oldest samples are dropped.
    pub fn fill(&mut self, out: &mut [f32]) {
        let ch = self.channels;
        let have = self.rx.slots() / ch;
        if !self.started {
            if have < out.len() {
                out.fill(0.0);
                return;
            }
            self.started = true;
        }
        if have > out.len() + MIC_AHEAD {
            let drop = (have - out.len() - MIC_AHEAD / 2) * ch;
            if let Ok(chunk) = self.rx.read_chunk(drop) {
                chunk.commit_all();
            }
        }
        let n = out.len().min(self.rx.slots() / ch);
        if n < out.len() {
            self.underruns += 1;
        }
        if let Ok(chunk) = self.rx.read_chunk(n * ch) {
            let (a, b) = chunk.as_slices();
            let mut samples = a.iter().chain(b);
            for o in &mut out[..n] {
                let sum: f32 = samples.by_ref().take(ch).sum();
                *o = sum / ch as f32;
            }
            chunk.commit_all();
        }
        out[n..].fill(0.0);
    }
}

/// The default speakers, fed from a ring.
pub struct Speaker {
    _stream: cpal::Stream,
    tx: Producer<f32>,
    channels: usize,
    /// Samples per channel [`Speaker::write`] dropped: the ring was full
    /// (the card stopped taking them).
    pub dropped: u64,
}

impl std::fmt::Debug for Speaker {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Speaker")
            .field("channels", &self.channels)
            .field("dropped", &self.dropped)
            .finish()
    }
}

impl Speaker {
    /// Opens and starts the system's default output device at 48 kHz.
    pub fn open_default() -> Result<Self, DeviceError> {
        const WHAT: &str = "speaker";
        let (device, config, format) = open(Direction::Output)?;
        let channels = usize::from(config.channels.max(1));
        let (tx, mut rx) = RingBuffer::<f32>::new(RING_FRAMES * channels);
        let on_error = |e: cpal::Error| tracing_free_log("speaker", &e);
        let stream = match format {
            SampleFormat::F32 => device.build_output_stream::<f32, _, _>(
                config,
                move |data: &mut [f32], _| pop_all(&mut rx, data.iter_mut(), |x| x, 0.0),
                on_error,
                None,
            ),
            _ => device.build_output_stream::<i16, _, _>(
                config,
                move |data: &mut [i16], _| {
                    pop_all(
                        &mut rx,
                        data.iter_mut(),
                        |x| (x * 32_767.0).round() as i16,
                        0,
                    )
                },
                on_error,
                None,
            ),
        }
        .map_err(|e| no_device(WHAT, e))?;
        stream.play().map_err(|e| no_device(WHAT, e))?;
        Ok(Self {
            _stream: stream,
            tx,
            channels,
            dropped: 0,
        })
    }

    /// Queues one frame of interleaved stereo for the card: left and right
    /// on its first two channels (their mean on a mono card), silence on
    /// any others.
    pub fn write(&mut self, stereo: &[f32]) {
        let ch = self.channels;
        let frames = stereo.len() / 2;
        let fit = (self.tx.slots() / ch).min(frames);
        self.dropped += (frames - fit) as u64;
        if let Ok(chunk) = self.tx.write_chunk_uninit(fit * ch) {
            let samples = stereo.chunks_exact(2).take(fit).flat_map(|lr| {
                (0..ch).map(move |c| match (ch, c) {
                    (1, _) => 0.5 * (lr[0] + lr[1]),
                    (_, 0) => lr[0],
                    (_, 1) => lr[1],
                    _ => 0.0,
                })
            });
            let n = chunk.fill_from_iter(samples);
            debug_assert_eq!(n, fit * ch);
        }
    }
}

/// The input callback's whole work: into the ring, dropping what does not
/// fit (the reader stalled).
fn push_all(tx: &mut Producer<f32>, samples: impl Iterator<Item = f32>) {
    for s in samples {
        if tx.push(s).is_err() {
            break;
        }
    }
}

/// The output callback's whole work: out of the ring, silence when it is
/// empty.
fn pop_all<'a, T: 'a + Copy>(
    rx: &mut Consumer<f32>,
    out: impl Iterator<Item = &'a mut T>,
    convert: impl Fn(f32) -> T,
    silence: T,
) {
    for o in out {
        *o = rx.pop().map_or(silence, &convert);
    }
}

/// A stream error from cpal's audio thread (a card unplugged, an xrun):
/// said on standard error, since this crate logs nothing else and the
/// callback thread has no caller to hand it to.
fn tracing_free_log(what: &str, e: &cpal::Error) {
    eprintln!("audio device ({what}): {e}");
}

#[cfg(test)]
mod tests {
    use super::*;

    /// This machine, like CI's, has no sound card: opening either device
    /// must fail with the error that names the simulated source and file
    /// sink. On a machine with a card it opens and runs instead.
    #[test]
    fn no_sound_card_is_a_clear_error_and_a_card_opens() {
        match Mic::open_default() {
            Ok(mut mic) => {
                let mut buf = vec![1.0; 960];
                mic.fill(&mut buf);
                assert!(buf.iter().all(|x| x.is_finite()));
            }
            Err(e) => {
                let msg = e.to_string();
                assert!(msg.contains("--mic sine:440"), "{msg}");
                assert!(msg.contains("--speaker ogg:FILE"), "{msg}");
                assert!(msg.contains("microphone"), "{msg}");
            }
        }
        match Speaker::open_default() {
            Ok(mut speaker) => speaker.write(&vec![0.0; 1920]),
            Err(e) => {
                let msg = e.to_string();
                assert!(msg.contains("--speaker ogg:FILE"), "{msg}");
                assert!(msg.contains("speaker"), "{msg}");
            }
        }
    }

    #[test]
    fn the_rings_carry_samples_and_silence_on_underrun() {
        let (mut tx, mut rx) = RingBuffer::<f32>::new(8);
        push_all(&mut tx, [0.5, -0.5, 0.25].into_iter());
        let mut out = [9i16; 5];
        pop_all(&mut rx, out.iter_mut(), |x| (x * 100.0) as i16, 0);
        assert_eq!(out, [50, -50, 25, 0, 0]);
        // A full ring drops the rest instead of blocking the callback.
        push_all(&mut tx, std::iter::repeat_n(1.0, 20));
        assert_eq!(rx.slots(), 8);
    }
}
