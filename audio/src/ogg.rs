//! Ogg Opus files (RFC 7845): the identification header (OpusHead) alone
//! on the first page, the comment header (OpusTags) on the second, then
//! one Opus packet per frame with granule positions counting 48 kHz
//! samples from the stream's start, pre-skip included (§4). The `ogg`
//! crate does the paging; the headers are ours.

use std::io::Write;
use std::path::Path;

use ogg::writing::{PacketWriteEndInfo, PacketWriter};

use crate::codec::{CodecError, Encoder, EncoderConfig};

#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum OggError {
    #[error("cannot write {path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error(transparent)]
    Codec(#[from] CodecError),
}

/// The OpusHead packet (RFC 7845 §5.1), channel mapping family 0.
#[must_use]
pub fn opus_head(channels: u8, pre_skip: u16) -> Vec<u8> {
    let mut h = Vec::with_capacity(19);
    h.extend_from_slice(b"OpusHead");
    h.push(1); // version
    h.push(channels);
    h.extend_from_slice(&pre_skip.to_le_bytes());
    h.extend_from_slice(&48_000u32.to_le_bytes()); // input sample rate
    h.extend_from_slice(&0i16.to_le_bytes()); // output gain
    h.push(0); // mapping family: mono or stereo, no table
    h
}

/// The OpusTags packet (RFC 7845 §5.2).
#[must_use]
pub fn opus_tags(vendor: &str, comments: &[&str]) -> Vec<u8> {
    let mut t = Vec::new();
    t.extend_from_slice(b"OpusTags");
    t.extend_from_slice(&(vendor.len() as u32).to_le_bytes());
    t.extend_from_slice(vendor.as_bytes());
    t.extend_from_slice(&(comments.len() as u32).to_le_bytes());
    for c in comments {
        t.extend_from_slice(&(c.len() as u32).to_le_bytes());
        t.extend_from_slice(c.as_bytes());
    }
    t
}

/// Encodes PCM frames into an Ogg Opus file.
pub struct OggOpusWriter {
    writer: PacketWriter<'static, std::io::BufWriter<std::fs::File>>,
    encoder: Encoder,
    path: String,
    serial: u32,
    granule: u64,
    /// The last packet, held back so that the final one can end the stream.
    pending: Option<Vec<u8>>,
    pages_every: u64,
    frames: u64,
}

impl std::fmt::Debug for OggOpusWriter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OggOpusWriter")
            .field("path", &self.path)
            .field("granule", &self.granule)
            .finish()
    }
}

impl OggOpusWriter {
    /// Creates `path` for frames of the given encoder settings.
    pub fn create(path: &Path, cfg: EncoderConfig) -> Result<Self, OggError> {
        let p = path.display().to_string();
        let io = |source| OggError::Io {
            path: p.clone(),
            source,
        };
        let encoder = Encoder::new(cfg)?;
        let file = std::fs::File::create(path).map_err(io)?;
        let mut writer = PacketWriter::new(std::io::BufWriter::new(file));
        // Any fixed serial is valid for a single-stream file; derive one
        // from the path so two files made at once differ.
        let serial = p
            .bytes()
            .fold(0x6c73_7063u32, |h, b| h.rotate_left(5) ^ u32::from(b));
        let channels = cfg.channels.count().get() as u8;
        let pre_skip = u16::try_from(encoder.lookahead()).unwrap_or(u16::MAX);
        writer
            .write_packet(
                opus_head(channels, pre_skip),
                serial,
                PacketWriteEndInfo::EndPage,
                0,
            )
            .map_err(io)?;
        writer
            .write_packet(
                opus_tags("livingspace", &["ENCODER=livingspace"]),
                serial,
                PacketWriteEndInfo::EndPage,
                0,
            )
            .map_err(io)?;
        Ok(Self {
            writer,
            encoder,
            path: p,
            serial,
            granule: 0,
            pending: None,
            // About one page a second (50 frames of 20 ms).
            pages_every: 50,
            frames: 0,
        })
    }

    fn io(&self) -> impl Fn(std::io::Error) -> OggError + '_ {
        |source| OggError::Io {
            path: self.path.clone(),
            source,
        }
    }

    fn flush_pending(&mut self, end: PacketWriteEndInfo) -> Result<(), OggError> {
        if let Some(p) = self.pending.take() {
            let granule = self.granule;
            let serial = self.serial;
            let r = self.writer.write_packet(p, serial, end, granule);
            r.map_err(self.io())?;
        }
        Ok(())
    }

    /// Encodes and appends one frame of interleaved samples.
    pub fn write(&mut self, pcm: &[f32]) -> Result<(), OggError> {
        let packet = self.encoder.encode(pcm)?;
        self.frames += 1;
        let end = if self.frames.is_multiple_of(self.pages_every) {
            PacketWriteEndInfo::EndPage
        } else {
            PacketWriteEndInfo::NormalPacket
        };
        self.flush_pending(end)?;
        self.granule += self.encoder.config().frame.samples() as u64;
        self.pending = Some(packet);
        Ok(())
    }

    /// Ends the stream (the last page carries the end-of-stream flag).
    pub fn finish(mut self) -> Result<(), OggError> {
        if self.pending.is_none() {
            // An empty recording still needs one audio packet to end on.
            let silence = vec![0.0; self.encoder.frame_len()];
            self.write(&silence)?;
        }
        self.flush_pending(PacketWriteEndInfo::EndStream)?;
        let r = self.writer.inner_mut().flush();
        r.map_err(self.io())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn headers_follow_rfc_7845() {
        let h = opus_head(2, 312);
        assert_eq!(h.len(), 19);
        assert_eq!(&h[..8], b"OpusHead");
        assert_eq!(h[9], 2);
        assert_eq!(u16::from_le_bytes([h[10], h[11]]), 312);
        let t = opus_tags("v", &["A=b"]);
        assert_eq!(&t[..8], b"OpusTags");
        assert_eq!(t.len(), 8 + 4 + 1 + 4 + 4 + 3);
    }

    #[test]
    fn a_file_reads_back_with_the_ogg_reader() {
        let dir = std::env::temp_dir().join(format!("ls-ogg-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("t.opus");
        let mut w = OggOpusWriter::create(&path, EncoderConfig::mix_down()).unwrap();
        for f in 0..120 {
            let s = crate::codec::tests::sine(440.0, 960, f * 960);
            let st: Vec<f32> = s.iter().flat_map(|&x| [x, x]).collect();
            w.write(&st).unwrap();
        }
        w.finish().unwrap();
        let mut r = ogg::PacketReader::new(std::fs::File::open(&path).unwrap());
        let head = r.read_packet_expected().unwrap();
        assert!(head.first_in_stream());
        assert_eq!(&head.data[..8], b"OpusHead");
        let tags = r.read_packet_expected().unwrap();
        assert_eq!(&tags.data[..8], b"OpusTags");
        let mut n = 0;
        let mut last = None;
        while let Some(p) = r.read_packet().unwrap() {
            n += 1;
            last = Some((p.last_in_stream(), p.absgp_page()));
        }
        assert_eq!(n, 120);
        assert_eq!(last, Some((true, 120 * 960)));
        std::fs::remove_dir_all(&dir).ok();
    }
}
