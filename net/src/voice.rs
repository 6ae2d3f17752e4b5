//! Voice frames: binary WebSocket frames of their own kind, beside the
//! control messages (../shared/DESIGN.md, "Wire"). Both JSON and binary
//! sessions send voice this way: a browser's JSON session still sends and
//! receives its Opus packets as binary frames.
//!
//! Layout, little-endian:
//!
//! ```text
//! 0     kind    u8   0x56 'V'
//! 1     flags   u8   bit 0: mix metadata follows the header
//! 2..6  stream  u32  the sender's stream (0: a participant's microphone,
//!                    or the host's mix for this listener)
//! 6..8  seq     u16  wrapping sequence number, +1 per frame
//! 8..12 ts      u32  media time of the frame's first sample, 48 kHz ticks
//! [metadata: n u8 (≤ MAX_MIX_SPEAKERS), then n × (avatar id u64, share u8)]
//! ...   packet  the Opus packet (1..=1275 bytes)
//! ```
//!
//! Mix metadata (host to listener only) names who is in the mix and what
//! share of its energy each has (0–255 for 0–1); the host sends it every
//! few frames, not every frame.

use world::AvatarId;

use crate::codec::DecodeError;

/// First byte of a binary frame that holds a voice frame.
pub const FRAME_VOICE: u8 = 0x56; // 'V'
/// Header bytes before any metadata.
pub const VOICE_HEADER_BYTES: usize = 12;
/// Largest Opus packet (RFC 6716 §3.4).
pub const MAX_OPUS_BYTES: usize = 1275;
/// Most speakers a mix's metadata may name.
pub const MAX_MIX_SPEAKERS: usize = 16;
/// Largest voice frame on the wire.
pub const MAX_VOICE_FRAME_BYTES: usize =
    VOICE_HEADER_BYTES + 1 + MAX_MIX_SPEAKERS * 9 + MAX_OPUS_BYTES;

const FLAG_MIX: u8 = 1;

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct VoiceFrame {
    pub stream: u32,
    pub seq: u16,
    /// Media time, 48 kHz samples (wraps).
    pub timestamp: u32,
    /// (speaker, share 0–255) when this frame carries mix metadata.
    pub mix: Option<Vec<(AvatarId, u8)>>,
    pub packet: Vec<u8>,
}

impl VoiceFrame {
    /// A talker's own frame to the host: stream 0, no mix metadata.
    #[must_use]
    pub fn uplink(seq: u16, timestamp: u32, packet: Vec<u8>) -> Self {
        Self {
            stream: 0,
            seq,
            timestamp,
            mix: None,
            packet,
        }
    }

    /// The frame's bytes.
    #[must_use]
    pub fn encode(&self) -> Vec<u8> {
        let meta = self.mix.as_ref().map_or(0, |m| 1 + 9 * m.len());
        let mut out = Vec::with_capacity(VOICE_HEADER_BYTES + meta + self.packet.len());
        out.push(FRAME_VOICE);
        out.push(if self.mix.is_some() { FLAG_MIX } else { 0 });
        out.extend_from_slice(&self.stream.to_le_bytes());
        out.extend_from_slice(&self.seq.to_le_bytes());
        out.extend_from_slice(&self.timestamp.to_le_bytes());
        if let Some(mix) = &self.mix {
            let n = mix.len().min(MAX_MIX_SPEAKERS);
            out.push(n as u8);
            for (id, share) in &mix[..n] {
                out.extend_from_slice(&id.to_le_bytes());
                out.push(*share);
            }
        }
        out.extend_from_slice(&self.packet);
        out
    }

    /// Reads a voice frame, checking every length.
    pub fn parse(bytes: &[u8]) -> Result<Self, DecodeError> {
        if bytes.len() > MAX_VOICE_FRAME_BYTES {
            return Err(DecodeError::TooLarge {
                size: bytes.len(),
                limit: MAX_VOICE_FRAME_BYTES,
            });
        }
        let bad = |why: String| DecodeError::Malformed(format!("voice frame: {why}"));
        if bytes.first() != Some(&FRAME_VOICE) {
            return Err(bad("does not start with 0x56".into()));
        }
        if bytes.len() < VOICE_HEADER_BYTES + 1 {
            return Err(bad(format!(
                "{} bytes, shorter than the {VOICE_HEADER_BYTES}-byte header and a packet",
                bytes.len()
            )));
        }
        let flags = bytes[1];
        if flags & !FLAG_MIX != 0 {
            return Err(bad(format!("unknown flags 0x{flags:02x}")));
        }
        let stream = u32::from_le_bytes([bytes[2], bytes[3], bytes[4], bytes[5]]);
        let seq = u16::from_le_bytes([bytes[6], bytes[7]]);
        let timestamp = u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]);
        let mut rest = &bytes[VOICE_HEADER_BYTES..];
        let mix = if flags & FLAG_MIX != 0 {
            let (&n, after) = rest
                .split_first()
                .ok_or_else(|| bad("metadata flag without metadata".into()))?;
            let n = usize::from(n);
            if n > MAX_MIX_SPEAKERS {
                return Err(bad(format!(
                    "metadata names {n} speakers, more than {MAX_MIX_SPEAKERS}"
                )));
            }
            if after.len() < 9 * n + 1 {
                return Err(bad(format!(
                    "metadata for {n} speakers needs {} bytes and a packet",
                    9 * n
                )));
            }
            let entries = after[..9 * n]
                .chunks_exact(9)
                .map(|c| {
                    let mut id = [0u8; 8];
                    id.copy_from_slice(&c[..8]);
                    (u64::from_le_bytes(id), c[8])
                })
                .collect();
            rest = &after[9 * n..];
            Some(entries)
        } else {
            None
        };
        if rest.len() > MAX_OPUS_BYTES {
            return Err(bad(format!(
                "an Opus packet of {} bytes exceeds {MAX_OPUS_BYTES}",
                rest.len()
            )));
        }
        Ok(Self {
            stream,
            seq,
            timestamp,
            mix,
            packet: rest.to_vec(),
        })
    }
}

/// True when a binary frame is a voice frame (by its kind byte).
#[must_use]
pub fn is_voice(bytes: &[u8]) -> bool {
    bytes.first() == Some(&FRAME_VOICE)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn round_trips_with_and_without_metadata() {
        let f = VoiceFrame {
            stream: 0,
            seq: 65535,
            timestamp: 960 * 7,
            mix: None,
            packet: vec![0x48, 1, 2, 3],
        };
        let b = f.encode();
        assert_eq!(b.len(), VOICE_HEADER_BYTES + 4);
        assert_eq!(VoiceFrame::parse(&b), Ok(f.clone()));
        let g = VoiceFrame {
            mix: Some(vec![(7, 200), (u64::MAX, 55)]),
            ..f
        };
        assert_eq!(VoiceFrame::parse(&g.encode()), Ok(g));
    }

    #[test]
    fn hostile_frames_are_refused_with_reasons() {
        let ok = VoiceFrame {
            stream: 1,
            seq: 2,
            timestamp: 3,
            mix: None,
            packet: vec![9],
        }
        .encode();
        let mut cut = ok.clone();
        cut.truncate(VOICE_HEADER_BYTES);
        assert!(matches!(
            VoiceFrame::parse(&cut),
            Err(DecodeError::Malformed(m)) if m.contains("shorter")
        ));
        let mut flags = ok.clone();
        flags[1] = 0x80;
        assert!(VoiceFrame::parse(&flags).is_err());
        let mut lying = ok[..VOICE_HEADER_BYTES].to_vec();
        lying[1] = FLAG_MIX;
        lying.extend_from_slice(&[200, 1, 2]);
        assert!(matches!(
            VoiceFrame::parse(&lying),
            Err(DecodeError::Malformed(m)) if m.contains("more than")
        ));
        let huge = vec![FRAME_VOICE; MAX_VOICE_FRAME_BYTES + 1];
        assert!(matches!(
            VoiceFrame::parse(&huge),
            Err(DecodeError::TooLarge { .. })
        ));
        let mut big_packet = ok[..VOICE_HEADER_BYTES].to_vec();
        big_packet.extend(std::iter::repeat_n(0, MAX_OPUS_BYTES + 1));
        assert!(VoiceFrame::parse(&big_packet).is_err());
    }

    proptest! {
        #[test]
        fn never_panics_on_any_bytes(bytes in proptest::collection::vec(any::<u8>(), 0..1600)) {
            let mut b = bytes;
            if let Some(first) = b.first_mut() {
                *first = FRAME_VOICE;
            }
            let _ = VoiceFrame::parse(&b);
        }

        #[test]
        fn round_trips_any_frame(
            stream in any::<u32>(), seq in any::<u16>(), ts in any::<u32>(),
            mix in proptest::option::of(proptest::collection::vec((any::<u64>(), any::<u8>()), 0..=16)),
            packet in proptest::collection::vec(any::<u8>(), 1..=1275),
        ) {
            let f = VoiceFrame { stream, seq, timestamp: ts, mix, packet };
            prop_assert_eq!(VoiceFrame::parse(&f.encode()), Ok(f));
        }
    }
}
