//! Just enough RIFF WAVE for test signals and recordings: 16-bit PCM at
//! 48 kHz, mono or stereo, read and written by hand (the format is a
//! 44-byte header and samples).

use std::io::{Seek, SeekFrom, Write};
use std::path::Path;

use crate::codec::SAMPLE_RATE;

#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum WavError {
    #[error("cannot read or write {path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("{path} is not a WAV file this reader takes: {why}")]
    Format { path: String, why: String },
}

/// Samples of a WAV file as f32 in [-1, 1], mixed down to mono.
pub fn read_mono(path: &Path) -> Result<Vec<f32>, WavError> {
    let p = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|source| WavError::Io {
        path: p.clone(),
        source,
    })?;
    let bad = |why: &str| WavError::Format {
        path: p.clone(),
        why: why.to_string(),
    };
    if bytes.len() < 12 || &bytes[0..4] != b"RIFF" || &bytes[8..12] != b"WAVE" {
        return Err(bad("no RIFF/WAVE header"));
    }
    let (mut fmt, mut data) = (None, None);
    let mut at = 12;
    while at + 8 <= bytes.len() {
        let id = &bytes[at..at + 4];
        let len = u32::from_le_bytes([bytes[at + 4], bytes[at + 5], bytes[at + 6], bytes[at + 7]])
            as usize;
        let body = &bytes[at + 8..(at + 8).saturating_add(len).min(bytes.len())];
        match id {
            b"fmt " => fmt = Some(body),
            b"data" => data = Some(body),
            _ => {}
        }
        at = at + 8 + len + (len & 1);
    }
    let fmt = fmt.ok_or_else(|| bad("no fmt chunk"))?;
    let data = data.ok_or_else(|| bad("no data chunk"))?;
    if fmt.len() < 16 {
        return Err(bad("fmt chunk too short"));
    }
    let format = u16::from_le_bytes([fmt[0], fmt[1]]);
    let channels = u16::from_le_bytes([fmt[2], fmt[3]]);
    let rate = u32::from_le_bytes([fmt[4], fmt[5], fmt[6], fmt[7]]);
    let bits = u16::from_le_bytes([fmt[14], fmt[15]]);
    if format != 1 || bits != 16 {
        return Err(bad(&format!(
            "format {format} with {bits} bits; convert it to 16-bit PCM (e.g. `sox IN -b 16 OUT.wav`)"
        )));
    }
    if rate != SAMPLE_RATE {
        return Err(bad(&format!(
            "{rate} Hz; voice runs at 48000 Hz, resample it (e.g. `sox IN -r 48000 OUT.wav`)"
        )));
    }
    if channels == 0 || channels > 2 {
        return Err(bad(&format!("{channels} channels; use mono or stereo")));
    }
    let ch = usize::from(channels);
    Ok(data
        .chunks_exact(2 * ch)
        .map(|frame| {
            frame
                .chunks_exact(2)
                .map(|s| f32::from(i16::from_le_bytes([s[0], s[1]])) / 32768.0)
                .sum::<f32>()
                / ch as f32
        })
        .collect())
}

/// Converts a sample to 16 bits, saturating (never wrapping).
#[must_use]
pub fn to_i16(x: f32) -> i16 {
    (x.clamp(-1.0, 1.0) * 32767.0).round() as i16
}

/// Writes 16-bit PCM as it comes; the sizes are patched on `finish`.
#[derive(Debug)]
pub struct WavWriter {
    file: std::io::BufWriter<std::fs::File>,
    path: String,
    channels: u16,
    samples: u64,
}

impl WavWriter {
    pub fn create(path: &Path, channels: u16) -> Result<Self, WavError> {
        let p = path.display().to_string();
        let io = |source| WavError::Io {
            path: p.clone(),
            source,
        };
        let file = std::fs::File::create(path).map_err(io)?;
        let mut w = Self {
            file: std::io::BufWriter::new(file),
            path: p.clone(),
            channels,
            samples: 0,
        };
        w.header(0).map_err(io)?;
        Ok(w)
    }

    fn header(&mut self, data_bytes: u32) -> std::io::Result<()> {
        let ch = self.channels;
        let mut h = Vec::with_capacity(44);
        h.extend_from_slice(b"RIFF");
        h.extend_from_slice(&(36 + data_bytes).to_le_bytes());
        h.extend_from_slice(b"WAVEfmt ");
        h.extend_from_slice(&16u32.to_le_bytes());
        h.extend_from_slice(&1u16.to_le_bytes());
        h.extend_from_slice(&ch.to_le_bytes());
        h.extend_from_slice(&SAMPLE_RATE.to_le_bytes());
        h.extend_from_slice(&(SAMPLE_RATE * 2 * u32::from(ch)).to_le_bytes());
        h.extend_from_slice(&(2 * ch).to_le_bytes());
        h.extend_from_slice(&16u16.to_le_bytes());
        h.extend_from_slice(b"data");
        h.extend_from_slice(&data_bytes.to_le_bytes());
        self.file.write_all(&h)
    }

    /// Appends interleaved samples.
    pub fn write(&mut self, pcm: &[f32]) -> Result<(), WavError> {
        let mut buf = Vec::with_capacity(pcm.len() * 2);
        for &x in pcm {
            buf.extend_from_slice(&to_i16(x).to_le_bytes());
        }
        self.samples += pcm.len() as u64;
        self.file.write_all(&buf).map_err(|source| WavError::Io {
            path: self.path.clone(),
            source,
        })
    }

    /// Patches the header's sizes and flushes.
    pub fn finish(mut self) -> Result<(), WavError> {
        let bytes = u32::try_from(self.samples * 2).unwrap_or(u32::MAX - 36);
        let path = self.path.clone();
        let io = |source| WavError::Io {
            path: path.clone(),
            source,
        };
        self.file.seek(SeekFrom::Start(0)).map_err(io)?;
        self.header(bytes).map_err(io)?;
        self.file.flush().map_err(io)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_and_reads_back() {
        let dir = std::env::temp_dir().join(format!("ls-wav-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("t.wav");
        let mut w = WavWriter::create(&path, 2).unwrap();
        w.write(&[0.5, -0.5, 2.0, -2.0]).unwrap();
        w.finish().unwrap();
        let mono = read_mono(&path).unwrap();
        assert_eq!(mono.len(), 2);
        assert!(mono[0].abs() < 1e-3 && mono[1].abs() < 1e-3);
        assert_eq!(std::fs::metadata(&path).unwrap().len(), 44 + 8);
        std::fs::write(&path, b"RIFF....WAVE").unwrap();
        let e = read_mono(&path).unwrap_err().to_string();
        assert!(e.contains("no fmt chunk"), "{e}");
        assert_eq!(to_i16(3.0), 32767);
        assert_eq!(to_i16(-3.0), -32767);
        std::fs::remove_dir_all(&dir).ok();
    }
}
