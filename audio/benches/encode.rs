//! What one stereo downlink encode costs under each encoder setting that
//! matters (issue 5: the listeners' encodes are most of a mixer tick).
//!
//! `cargo bench -p audio --bench encode`: one table, each row one setting
//! changed from the host's former downlink (VOIP, FEC planned for 10%
//! loss) or, in the LOWDELAY rows, from its downlink now
//! (`EncoderConfig::mix_down`: CELT alone), each
//! figure the median of `FRAMES` encodes of 20 ms stereo frames by a fresh
//! encoder (after a warm-up), with the packets' mean size and the Opus
//! mode they came out in (SILK, hybrid or CELT, from the TOC byte).
//!
//! Inputs (all at the level a listener's mix has): silence, a 440 Hz tone
//! panned left, white noise, the mixer bench's eight-tone mix, and a
//! speech-like mix: three synthetic talkers (a glottal pulse train at a
//! wandering pitch through moving formants, in syllables and pauses)
//! placed around a listener by the real mixer. `LIVINGSPACE_SPEECH_WAV=FILE`
//! (a 48 kHz 16-bit mono WAV of real speech) adds a row of that speech,
//! spatialised the same way.

use std::hint::black_box;
use std::time::Instant;

use audio::codec::{Application, Bandwidth, Encoder, EncoderConfig, Signal};
use audio::mixer::{Listener, MixConfig, Mixer, Talker};
use audio::spatial::HeadPose;
use glam::{Quat, Vec3};

const FRAME: usize = 960;
/// Frames timed per row (and frames of each input, looped).
const FRAMES: usize = 250;
const WARMUP: usize = 25;

/// Frames of one stereo input.
type Input = Vec<Vec<f32>>;

fn stereo_frames(mut sample: impl FnMut(usize) -> (f32, f32)) -> Input {
    (0..FRAMES)
        .map(|f| {
            (f * FRAME..(f + 1) * FRAME)
                .flat_map(|i| {
                    let (l, r) = sample(i);
                    [l, r]
                })
                .collect()
        })
        .collect()
}

/// A small xorshift: reproducible noise without a dependency.
fn noise() -> impl FnMut() -> f32 {
    let mut x = 0x9e37_79b9_7f4a_7c15u64;
    move || {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        (x >> 40) as f32 / (1u64 << 23) as f32 - 1.0
    }
}

/// A two-pole resonator at `hz` with bandwidth `bw` Hz.
struct Resonator {
    y1: f32,
    y2: f32,
}

impl Resonator {
    fn run(&mut self, x: f32, hz: f32, bw: f32) -> f32 {
        let r = (-std::f32::consts::PI * bw / 48_000.0).exp();
        let c = 2.0 * r * (std::f32::consts::TAU * hz / 48_000.0).cos();
        let y = (1.0 - r) * x + c * self.y1 - r * r * self.y2;
        (self.y2, self.y1) = (self.y1, y);
        y
    }
}

/// One synthetic talker, mono, `FRAMES` frames: voiced syllables at about
/// four a second with pauses between words, pitch wandering round `f0`.
fn talker(f0: f32, seed: u64) -> Vec<f32> {
    let mut rnd = noise();
    for _ in 0..seed {
        rnd();
    }
    let (mut f1, mut f2) = (
        Resonator { y1: 0.0, y2: 0.0 },
        Resonator { y1: 0.0, y2: 0.0 },
    );
    let mut phase = 0.0f32;
    let n = FRAMES * FRAME;
    let mut out = Vec::with_capacity(n);
    for i in 0..n {
        let t = i as f32 / 48_000.0;
        let syllable = (t * 4.0 + seed as f32 * 0.37).fract();
        let word = ((t * 0.8 + seed as f32 * 0.21).fract() < 0.75) as u8 as f32;
        let env = word * (std::f32::consts::PI * syllable).sin().powi(2);
        let pitch = f0 * (1.0 + 0.15 * (std::f32::consts::TAU * 0.7 * t).sin());
        phase += pitch / 48_000.0;
        let pulse = if phase >= 1.0 {
            phase -= 1.0;
            1.0
        } else {
            0.0
        };
        let src = pulse + 0.02 * rnd();
        let vowel = (t * 4.0 + seed as f32).floor() as usize % 3;
        let (a, b) = [(700.0, 1_200.0), (300.0, 2_300.0), (500.0, 1_700.0)][vowel];
        let y = f1.run(src, a, 90.0) + 0.6 * f2.run(src, b, 120.0);
        out.push(env * y);
    }
    // Speech-like level: peaks near −6 dBFS.
    let peak = out.iter().fold(0.0f32, |m, x| m.max(x.abs())).max(1e-9);
    out.iter_mut().for_each(|x| *x *= 0.5 / peak);
    out
}

/// Mono signals placed around a listener by the real mixer: left, ahead,
/// right, at 1.5–3 m.
fn spatial_mix(voices: &[Vec<f32>]) -> Input {
    let mut mixer = Mixer::new(MixConfig::default());
    let listener = Listener {
        id: 0,
        head: HeadPose {
            pos_world: Vec3::new(0.0, 1.6, 0.0),
            orientation: Quat::IDENTITY,
        },
    };
    let places = [
        Vec3::new(1.5, 1.5, 0.5),
        Vec3::new(0.0, 1.5, 3.0),
        Vec3::new(-2.0, 1.5, 1.0),
    ];
    (0..FRAMES)
        .map(|f| {
            let talkers: Vec<Talker<'_>> = voices
                .iter()
                .enumerate()
                .map(|(i, v)| Talker {
                    id: i as u64 + 1,
                    mouth_world: places[i % places.len()],
                    pcm: &v[(f * FRAME) % v.len()..][..FRAME],
                })
                .collect();
            mixer.begin(&talkers);
            let mut out = vec![0.0; 2 * FRAME];
            mixer.mix(&listener, &mut out);
            out
        })
        .collect()
}

/// The mixer bench's talkers: eight tones, 200 Hz + 45 Hz apart.
fn tone_mix() -> Input {
    let tones: Vec<Vec<f32>> = (0..8)
        .map(|t| {
            let hz = 200.0 + 45.0 * t as f32;
            (0..FRAMES * FRAME)
                .map(|i| 0.3 * (std::f32::consts::TAU * hz * i as f32 / 48_000.0).sin())
                .collect()
        })
        .collect();
    spatial_mix(&tones)
}

fn wav_speech() -> Option<Input> {
    let path = std::env::var_os("LIVINGSPACE_SPEECH_WAV")?;
    let mono = audio::wav::read_mono(std::path::Path::new(&path))
        .unwrap_or_else(|e| panic!("LIVINGSPACE_SPEECH_WAV: {e}"));
    assert!(mono.len() >= FRAME, "LIVINGSPACE_SPEECH_WAV: under a frame");
    let looped = |shift: usize| -> Vec<f32> {
        (0..FRAMES * FRAME)
            .map(|i| mono[(i + shift) % mono.len()])
            .collect()
    };
    Some(spatial_mix(&[looped(0), looped(mono.len() / 3)]))
}

/// (median µs, mean bytes, modes seen) of encoding `input` with `cfg`.
fn measure(cfg: EncoderConfig, input: &Input) -> (f64, f64, String) {
    let mut enc = Encoder::new(cfg).expect("an encoder");
    let mut out = Vec::with_capacity(1275);
    for f in input.iter().cycle().take(WARMUP) {
        enc.encode_into(f, &mut out).expect("encodes");
    }
    let mut times = Vec::with_capacity(FRAMES);
    let (mut bytes, mut modes) = (0usize, [0usize; 3]);
    for f in input {
        let t = Instant::now();
        enc.encode_into(f, &mut out).expect("encodes");
        times.push(t.elapsed().as_secs_f64());
        black_box(&out);
        bytes += out.len();
        let config = out[0] >> 3;
        modes[match config {
            0..12 => 0,
            12..16 => 1,
            _ => 2,
        }] += 1;
    }
    times.sort_unstable_by(f64::total_cmp);
    let names = ["SILK", "hybrid", "CELT"];
    let seen: Vec<String> = modes
        .iter()
        .zip(names)
        .filter(|(n, _)| **n > 0)
        .map(|(n, name)| {
            if *n == FRAMES {
                name.to_string()
            } else {
                format!("{name} {}%", n * 100 / FRAMES)
            }
        })
        .collect();
    (
        times[times.len() / 2] * 1e6,
        bytes as f64 / FRAMES as f64,
        seen.join(" + "),
    )
}

fn main() {
    let speech = spatial_mix(&[talker(110.0, 1), talker(190.0, 2), talker(140.0, 3)]);
    // The downlink as it was (VOIP, FEC planned for 10% loss) is the base
    // of the first rows; the LOWDELAY rows change the downlink as it is.
    let base = EncoderConfig {
        application: Application::Voip,
        fec: true,
        expected_loss_percent: 10,
        ..EncoderConfig::mix_down()
    };
    println!(
        "\none stereo 20 ms encode, median of {FRAMES} (fresh encoder, {WARMUP} frames' warm-up); \
         base: {} kb/s, VOIP, FEC {} at {}% loss, complexity {}, signal voice, fullband; \
         LOWDELAY rows: the downlink (EncoderConfig::mix_down); input the speech-like mix unless named",
        base.bitrate / 1000,
        if base.fec { "on" } else { "off" },
        base.expected_loss_percent,
        base.complexity
    );
    println!("{:<48} {:>9} {:>7}  mode", "setting", "µs", "bytes");
    let row = |name: &str, cfg: EncoderConfig, input: &Input| {
        let (us, bytes, modes) = measure(cfg, input);
        println!("{name:<48} {us:>9.1} {bytes:>7.0}  {modes}");
    };
    for c in 0..=10u8 {
        row(
            &format!("complexity {c}"),
            EncoderConfig {
                complexity: c,
                ..base
            },
            &speech,
        );
    }
    for kbps in [24u32, 32, 48, 64, 96, 128] {
        for c in [1u8, 5] {
            row(
                &format!("{kbps} kb/s, complexity {c}"),
                EncoderConfig {
                    bitrate: kbps * 1000,
                    complexity: c,
                    ..base
                },
                &speech,
            );
        }
    }
    row("FEC off", EncoderConfig { fec: false, ..base }, &speech);
    for loss in [0u8, 5, 20] {
        row(
            &format!("FEC on, {loss}% expected loss"),
            EncoderConfig {
                expected_loss_percent: loss,
                ..base
            },
            &speech,
        );
    }
    row(
        "signal auto",
        EncoderConfig {
            signal: Signal::Auto,
            ..base
        },
        &speech,
    );
    for (name, bw) in [
        ("max bandwidth wideband", Bandwidth::Wideband),
        ("max bandwidth superwideband", Bandwidth::SuperWideband),
    ] {
        for c in [1u8, 5] {
            row(
                &format!("{name}, complexity {c}"),
                EncoderConfig {
                    max_bandwidth: bw,
                    complexity: c,
                    ..base
                },
                &speech,
            );
        }
    }
    for c in [1u8, 5] {
        row(
            &format!("AUDIO application, complexity {c}"),
            EncoderConfig {
                application: Application::Audio,
                complexity: c,
                ..base
            },
            &speech,
        );
        row(
            &format!("AUDIO + signal auto, complexity {c}"),
            EncoderConfig {
                application: Application::Audio,
                signal: Signal::Auto,
                complexity: c,
                ..base
            },
            &speech,
        );
    }
    row(
        "AUDIO application, FEC off",
        EncoderConfig {
            application: Application::Audio,
            fec: false,
            ..base
        },
        &speech,
    );
    let low = EncoderConfig::mix_down();
    for c in 0..=10u8 {
        row(
            &format!("LOWDELAY (CELT), complexity {c}"),
            EncoderConfig {
                complexity: c,
                ..low
            },
            &speech,
        );
    }
    for kbps in [32u32, 48, 96] {
        row(
            &format!("LOWDELAY (CELT), {kbps} kb/s, c5"),
            EncoderConfig {
                bitrate: kbps * 1000,
                ..low
            },
            &speech,
        );
    }
    let mut rnd = noise();
    let inputs: Vec<(&str, Input)> = vec![
        ("silence", stereo_frames(|_| (0.0, 0.0))),
        (
            "440 Hz tone, panned left",
            stereo_frames(|i| {
                let x = 0.4 * (std::f32::consts::TAU * 440.0 * i as f32 / 48_000.0).sin();
                (x, 0.3 * x)
            }),
        ),
        ("white noise", stereo_frames(|_| (0.3 * rnd(), 0.3 * rnd()))),
        ("eight-tone mix (mixer bench)", tone_mix()),
    ];
    let inputs = inputs
        .into_iter()
        .chain(wav_speech().map(|w| ("speech (LIVINGSPACE_SPEECH_WAV)", w)));
    for (name, input) in inputs {
        for c in [1u8, 5] {
            row(
                &format!("{name}, c{c}"),
                EncoderConfig {
                    complexity: c,
                    ..base
                },
                &input,
            );
        }
        for c in [1u8, 5] {
            row(
                &format!("{name}, LOWDELAY c{c}"),
                EncoderConfig {
                    complexity: c,
                    ..low
                },
                &input,
            );
        }
    }
}
