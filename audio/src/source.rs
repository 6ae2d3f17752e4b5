//! Where voice comes from and where it goes, for tests and for people
//! without a sound card: simulated sources (`sine:HZ`, `chirp`, `noise`,
//! `wav:FILE`, `silence`) and sinks (`none`, `wav:FILE`, `ogg:FILE`), as
//! named on the command line (`--mic`, `--speaker`); with feature `device`
//! also `default`, the system's microphone and speakers ([`crate::device`]).

use std::fmt;
use std::path::PathBuf;
use std::str::FromStr;
use std::sync::{Arc, Mutex};

use crate::codec::{EncoderConfig, SAMPLE_RATE};
use crate::ogg::{OggError, OggOpusWriter};
use crate::wav::{WavError, WavWriter, read_mono};

/// Level of the simulated signals (−6 dBFS peak).
pub const LEVEL: f32 = 0.5;

#[derive(Debug, Clone, PartialEq)]
pub enum SourceSpec {
    Sine(f32),
    /// A 200 Hz → 4 kHz logarithmic sweep every two seconds.
    Chirp,
    /// White noise.
    Noise,
    /// A 16-bit 48 kHz WAV file, looped.
    Wav(PathBuf),
    Silence,
    /// The system's default microphone (`default`).
    #[cfg(feature = "device")]
    Device,
}

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("'{given}' is not a {what}; use one of: {choices}")]
pub struct SpecError {
    given: String,
    what: &'static str,
    choices: &'static str,
}

#[cfg(not(feature = "device"))]
const SOURCES: &str = "sine:HZ (e.g. sine:440), chirp, noise, wav:FILE, silence";
#[cfg(feature = "device")]
const SOURCES: &str =
    "default (the microphone), sine:HZ (e.g. sine:440), chirp, noise, wav:FILE, silence";
#[cfg(not(feature = "device"))]
const SINKS: &str = "none, wav:FILE, ogg:FILE";
#[cfg(feature = "device")]
const SINKS: &str = "default (the speakers), none, wav:FILE, ogg:FILE";

impl FromStr for SourceSpec {
    type Err = SpecError;

    fn from_str(s: &str) -> Result<Self, SpecError> {
        let err = || SpecError {
            given: s.to_string(),
            what: "voice source",
            choices: SOURCES,
        };
        let (kind, arg) = s.split_once(':').unwrap_or((s, ""));
        match (kind, arg) {
            ("sine", hz) => hz
                .parse::<f32>()
                .ok()
                .filter(|h| h.is_finite() && *h > 0.0 && *h < SAMPLE_RATE as f32 / 2.0)
                .map(SourceSpec::Sine)
                .ok_or_else(err),
            ("chirp", "") => Ok(SourceSpec::Chirp),
            ("noise", "") => Ok(SourceSpec::Noise),
            ("silence", "") => Ok(SourceSpec::Silence),
            ("wav", f) if !f.is_empty() => Ok(SourceSpec::Wav(PathBuf::from(f))),
            #[cfg(feature = "device")]
            ("default", "") => Ok(SourceSpec::Device),
            _ => Err(err()),
        }
    }
}

impl fmt::Display for SourceSpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SourceSpec::Sine(hz) => write!(f, "sine:{hz}"),
            SourceSpec::Chirp => f.write_str("chirp"),
            SourceSpec::Noise => f.write_str("noise"),
            SourceSpec::Wav(p) => write!(f, "wav:{}", p.display()),
            SourceSpec::Silence => f.write_str("silence"),
            #[cfg(feature = "device")]
            SourceSpec::Device => f.write_str("default"),
        }
    }
}

/// A running source: fills mono frames at 48 kHz.
#[derive(Debug)]
pub struct Source {
    kind: SourceKind,
    n: u64,
}

#[derive(Debug)]
enum SourceKind {
    Sine {
        step: f64,
        phase: f64,
    },
    Chirp,
    Noise(u64),
    Wav(Vec<f32>),
    Silence,
    #[cfg(feature = "device")]
    Device(crate::device::Mic),
}

/// Why a source cannot be opened.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SourceError {
    #[error(transparent)]
    Wav(#[from] WavError),
    #[cfg(feature = "device")]
    #[error(transparent)]
    Device(#[from] crate::device::DeviceError),
}

impl Source {
    /// Opens the source (reads a WAV file whole, starts a microphone).
    pub fn open(spec: &SourceSpec) -> Result<Self, SourceError> {
        let kind = match spec {
            SourceSpec::Sine(hz) => SourceKind::Sine {
                step: f64::from(*hz) / f64::from(SAMPLE_RATE),
                phase: 0.0,
            },
            SourceSpec::Chirp => SourceKind::Chirp,
            SourceSpec::Noise => SourceKind::Noise(0x2545_f491_4f6c_dd1d),
            SourceSpec::Wav(p) => {
                let s = read_mono(p)?;
                if s.is_empty() {
                    SourceKind::Silence
                } else {
                    SourceKind::Wav(s)
                }
            }
            SourceSpec::Silence => SourceKind::Silence,
            #[cfg(feature = "device")]
            SourceSpec::Device => SourceKind::Device(crate::device::Mic::open_default()?),
        };
        Ok(Self { kind, n: 0 })
    }

    /// Fills `out` with the next samples.
    pub fn fill(&mut self, out: &mut [f32]) {
        #[cfg(feature = "device")]
        if let SourceKind::Device(mic) = &mut self.kind {
            mic.fill(out);
            self.n += out.len() as u64;
            return;
        }
        let tau = std::f64::consts::TAU;
        for x in out.iter_mut() {
            *x = match &mut self.kind {
                SourceKind::Sine { step, phase } => {
                    let v = (tau * *phase).sin() as f32 * LEVEL;
                    *phase = (*phase + *step).fract();
                    v
                }
                SourceKind::Chirp => {
                    let period = 2 * u64::from(SAMPLE_RATE);
                    let t = (self.n % period) as f64 / f64::from(SAMPLE_RATE);
                    let (f0, f1, d) = (200.0f64, 4000.0f64, 2.0f64);
                    let k = (f1 / f0).ln() / d;
                    let phase = f0 * ((k * t).exp() - 1.0) / k;
                    (tau * phase).sin() as f32 * LEVEL
                }
                SourceKind::Noise(state) => {
                    // xorshift64*: deterministic, so recordings repeat.
                    *state ^= *state >> 12;
                    *state ^= *state << 25;
                    *state ^= *state >> 27;
                    let r = state.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 40;
                    (r as f32 / (1u64 << 24) as f32 * 2.0 - 1.0) * LEVEL
                }
                SourceKind::Wav(s) => s[(self.n % s.len() as u64) as usize],
                SourceKind::Silence => 0.0,
                #[cfg(feature = "device")]
                SourceKind::Device(_) => 0.0,
            };
            self.n += 1;
        }
    }
}

/// Where a received mix goes.
#[derive(Debug, Clone)]
pub enum SinkSpec {
    None,
    Wav(PathBuf),
    Ogg(PathBuf),
    /// Kept in memory (interleaved stereo), for tests: not on the command
    /// line.
    Memory(Arc<Mutex<Vec<f32>>>),
    /// The system's default speakers (`default`).
    #[cfg(feature = "device")]
    Device,
}

impl PartialEq for SinkSpec {
    fn eq(&self, other: &Self) -> bool {
        match (self, other) {
            (SinkSpec::None, SinkSpec::None) => true,
            (SinkSpec::Wav(a), SinkSpec::Wav(b)) | (SinkSpec::Ogg(a), SinkSpec::Ogg(b)) => a == b,
            (SinkSpec::Memory(a), SinkSpec::Memory(b)) => Arc::ptr_eq(a, b),
            #[cfg(feature = "device")]
            (SinkSpec::Device, SinkSpec::Device) => true,
            _ => false,
        }
    }
}

impl FromStr for SinkSpec {
    type Err = SpecError;

    fn from_str(s: &str) -> Result<Self, SpecError> {
        let err = || SpecError {
            given: s.to_string(),
            what: "voice sink",
            choices: SINKS,
        };
        match s.split_once(':').unwrap_or((s, "")) {
            ("none", "") => Ok(SinkSpec::None),
            ("wav", f) if !f.is_empty() => Ok(SinkSpec::Wav(PathBuf::from(f))),
            ("ogg", f) if !f.is_empty() => Ok(SinkSpec::Ogg(PathBuf::from(f))),
            #[cfg(feature = "device")]
            ("default", "") => Ok(SinkSpec::Device),
            _ => Err(err()),
        }
    }
}

impl fmt::Display for SinkSpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SinkSpec::None => f.write_str("none"),
            SinkSpec::Wav(p) => write!(f, "wav:{}", p.display()),
            SinkSpec::Ogg(p) => write!(f, "ogg:{}", p.display()),
            SinkSpec::Memory(_) => f.write_str("memory"),
            #[cfg(feature = "device")]
            SinkSpec::Device => f.write_str("default"),
        }
    }
}

#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SinkError {
    #[error(transparent)]
    Wav(#[from] WavError),
    #[error(transparent)]
    Ogg(#[from] OggError),
    #[cfg(feature = "device")]
    #[error(transparent)]
    Device(#[from] crate::device::DeviceError),
}

/// A running sink for stereo frames.
#[derive(Debug)]
pub enum Sink {
    None,
    Wav(WavWriter),
    Ogg(Box<OggOpusWriter>),
    Memory(Arc<Mutex<Vec<f32>>>),
    #[cfg(feature = "device")]
    Device(crate::device::Speaker),
}

impl Sink {
    pub fn open(spec: &SinkSpec) -> Result<Self, SinkError> {
        Ok(match spec {
            SinkSpec::None => Sink::None,
            SinkSpec::Wav(p) => Sink::Wav(WavWriter::create(p, 2)?),
            SinkSpec::Ogg(p) => Sink::Ogg(Box::new(OggOpusWriter::create(
                p,
                EncoderConfig::mix_down(),
            )?)),
            SinkSpec::Memory(m) => Sink::Memory(m.clone()),
            #[cfg(feature = "device")]
            SinkSpec::Device => Sink::Device(crate::device::Speaker::open_default()?),
        })
    }

    /// Takes one frame of interleaved stereo.
    pub fn write(&mut self, stereo: &[f32]) -> Result<(), SinkError> {
        match self {
            Sink::None => {}
            Sink::Wav(w) => w.write(stereo)?,
            Sink::Ogg(o) => o.write(stereo)?,
            Sink::Memory(m) => m
                .lock()
                .unwrap_or_else(std::sync::PoisonError::into_inner)
                .extend_from_slice(stereo),
            #[cfg(feature = "device")]
            Sink::Device(s) => s.write(stereo),
        }
        Ok(())
    }

    /// Closes the file, if any (headers patched, stream ended).
    pub fn finish(self) -> Result<(), SinkError> {
        match self {
            Sink::None | Sink::Memory(_) => {}
            #[cfg(feature = "device")]
            Sink::Device(_) => {}
            Sink::Wav(w) => w.finish()?,
            Sink::Ogg(o) => o.finish()?,
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn specs_parse_and_bad_ones_name_the_choices() {
        assert_eq!("sine:440".parse(), Ok(SourceSpec::Sine(440.0)));
        assert_eq!("chirp".parse(), Ok(SourceSpec::Chirp));
        assert_eq!(
            "wav:a.wav".parse(),
            Ok(SourceSpec::Wav(PathBuf::from("a.wav")))
        );
        let e = "sine:abc".parse::<SourceSpec>().unwrap_err().to_string();
        assert!(e.contains("sine:440"), "{e}");
        assert!("sine:30000".parse::<SourceSpec>().is_err());
        assert_eq!("ogg:x.opus".parse(), Ok(SinkSpec::Ogg("x.opus".into())));
        assert!(
            "speaker"
                .parse::<SinkSpec>()
                .unwrap_err()
                .to_string()
                .contains("ogg:FILE")
        );
    }

    #[test]
    fn sources_are_in_range_and_sine_has_its_frequency() {
        for spec in ["sine:440", "chirp", "noise", "silence"] {
            let mut s = Source::open(&spec.parse().unwrap()).unwrap();
            let mut buf = vec![0.0; 4800];
            s.fill(&mut buf);
            assert!(buf.iter().all(|x| x.abs() <= LEVEL + 1e-6), "{spec}");
            if spec != "silence" {
                assert!(buf.iter().any(|x| x.abs() > 0.1), "{spec}");
            }
        }
        let mut s = Source::open(&SourceSpec::Sine(440.0)).unwrap();
        let mut buf = vec![0.0; 48_000];
        s.fill(&mut buf);
        let crossings = buf.windows(2).filter(|w| w[0] < 0.0 && w[1] >= 0.0).count();
        assert!((439..=441).contains(&crossings), "{crossings}");
    }
}
