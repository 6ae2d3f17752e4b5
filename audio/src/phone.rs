//! A participant's voice, as plain code: what the Client actor runs every
//! 20 ms. Up: a source (microphone or simulated) → mono Opus packets. Down:
//! the host's mix packets → jitter buffer → stereo decode → sink, with the
//! counters and the per-speaker shares the join report shows.

use std::collections::BTreeMap;

use crate::codec::{Channels, CodecError, Decoder, Encoder, EncoderConfig, FrameMs};
use crate::jitter::{JitterBuffer, JitterConfig, Playout, Seq};
use crate::mixer::Id;
use crate::source::{Sink, SinkError, SinkSpec, Source, SourceError, SourceSpec};

#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PhoneError {
    #[error("cannot open the voice source: {0}")]
    Source(#[from] SourceError),
    #[error("cannot open the voice sink: {0}")]
    Sink(#[from] SinkError),
    #[error(transparent)]
    Codec(#[from] CodecError),
}

/// One packet to send.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Captured {
    pub seq: Seq,
    /// Media time of the first sample, 48 kHz ticks (wraps).
    pub timestamp: u32,
    pub packet: Vec<u8>,
}

/// What the phone has done: the counters of the join report's `voice`
/// object (docs/report.md), which embeds this as it is.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct PhoneStats {
    pub frames_sent: u64,
    pub frames_received: u64,
    pub frames_played: u64,
    /// Frames rebuilt from the next packet's FEC.
    pub frames_fec: u64,
    /// Frames made up by concealment.
    pub frames_concealed: u64,
    pub frames_late: u64,
    /// Frames the jitter buffer holds back, and the jitter it measured.
    pub jitter_depth: usize,
    pub jitter_ms: f64,
}

struct Up {
    source: Source,
    encoder: Encoder,
    pcm: Vec<f32>,
    seq: Seq,
    timestamp: u32,
}

struct Down {
    jitter: JitterBuffer,
    decoder: Decoder,
    sink: Sink,
    pcm: Vec<f32>,
}

pub struct Phone {
    up: Option<Up>,
    down: Option<Down>,
    sent: u64,
    received: u64,
    share_sums: BTreeMap<Id, f64>,
    metadata_frames: u64,
}

impl std::fmt::Debug for Phone {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Phone")
            .field("talks", &self.up.is_some())
            .field("listens", &self.down.is_some())
            .finish()
    }
}

impl Phone {
    /// A phone that talks from `mic` (if any) and plays into `speaker`
    /// (if any; without one, received voice is counted and dropped).
    pub fn open(mic: Option<&SourceSpec>, speaker: Option<&SinkSpec>) -> Result<Self, PhoneError> {
        let up = match mic {
            Some(spec) => Some(Up {
                source: Source::open(spec)?,
                encoder: Encoder::new(EncoderConfig::voice_up())?,
                pcm: vec![0.0; FrameMs::Twenty.samples()],
                seq: 0,
                timestamp: 0,
            }),
            None => None,
        };
        let down = Down {
            jitter: JitterBuffer::new(JitterConfig::default()),
            decoder: Decoder::new(Channels::Stereo, FrameMs::Twenty)?,
            sink: Sink::open(speaker.unwrap_or(&SinkSpec::None))?,
            pcm: vec![0.0; 2 * FrameMs::Twenty.samples()],
        };
        Ok(Self {
            up,
            down: Some(down),
            sent: 0,
            received: 0,
            share_sums: BTreeMap::new(),
            metadata_frames: 0,
        })
    }

    /// The next 20 ms from the source, encoded; `None` without a source.
    pub fn capture(&mut self) -> Result<Option<Captured>, PhoneError> {
        let Some(up) = self.up.as_mut() else {
            return Ok(None);
        };
        up.source.fill(&mut up.pcm);
        let packet = up.encoder.encode(&up.pcm)?;
        let c = Captured {
            seq: up.seq,
            timestamp: up.timestamp,
            packet,
        };
        up.seq = up.seq.wrapping_add(1);
        up.timestamp = up.timestamp.wrapping_add(up.pcm.len() as u32);
        self.sent += 1;
        Ok(Some(c))
    }

    /// A mix packet from the host, arrived at `arrival_us` (local clock).
    pub fn receive(
        &mut self,
        seq: Seq,
        timestamp: u32,
        arrival_us: u64,
        packet: Vec<u8>,
        mix: Option<&[(Id, u8)]>,
    ) {
        self.received += 1;
        // A frame of a pause (the host names no speaker in it) is no share
        // of anyone's: the shares are over the frames someone was heard in.
        if let Some(mix) = mix.filter(|m| !m.is_empty()) {
            self.metadata_frames += 1;
            for (id, share) in mix {
                *self.share_sums.entry(*id).or_default() += f64::from(*share) / 255.0;
            }
        }
        if let Some(d) = self.down.as_mut() {
            let media_us = u64::from(timestamp) * 1_000 / 48;
            d.jitter.push(seq, media_us, arrival_us, packet);
        }
    }

    /// Plays the next 20 ms into the sink (nothing while idle).
    pub fn play(&mut self) -> Result<(), PhoneError> {
        let Some(d) = self.down.as_mut() else {
            return Ok(());
        };
        let r = match d.jitter.pop() {
            Playout::Packet(p) => d.decoder.decode(&p, &mut d.pcm),
            Playout::Fec(p) => d.decoder.decode_fec(&p, &mut d.pcm),
            Playout::Conceal => d.decoder.conceal(&mut d.pcm),
            Playout::Idle => return Ok(()),
        };
        if r.is_err() {
            d.decoder.conceal(&mut d.pcm)?;
        }
        d.sink.write(&d.pcm)?;
        Ok(())
    }

    #[must_use]
    pub fn stats(&self) -> PhoneStats {
        let (js, depth, jitter_ms) = self.down.as_ref().map_or_else(
            || (Default::default(), 0, 0.0),
            |d| (d.jitter.stats(), d.jitter.depth(), d.jitter.jitter_ms()),
        );
        PhoneStats {
            frames_sent: self.sent,
            frames_received: self.received,
            frames_played: js.played,
            frames_fec: js.fec,
            frames_concealed: js.concealed,
            frames_late: js.late,
            jitter_depth: depth,
            jitter_ms,
        }
    }

    /// Speaker → mean share of the mix it had, over the metadata received
    /// that names a speaker.
    #[must_use]
    pub fn speaker_shares(&self) -> BTreeMap<Id, f64> {
        let n = self.metadata_frames.max(1) as f64;
        self.share_sums.iter().map(|(id, s)| (*id, s / n)).collect()
    }

    /// Closes the sink (an Ogg file gets its end-of-stream page).
    pub fn finish(&mut self) -> Result<(), PhoneError> {
        if let Some(d) = self.down.take() {
            d.sink.finish()?;
        }
        self.up = None;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_phone_talks_to_another_through_packets() {
        let mut a = Phone::open(Some(&SourceSpec::Sine(440.0)), None).unwrap();
        let mem = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
        let mut b = Phone::open(None, Some(&SinkSpec::Memory(mem.clone()))).unwrap();
        // The host would mix; a stereo encode of a's tone stands in for it.
        let mut enc = Encoder::new(EncoderConfig::mix_down()).unwrap();
        for t in 0..20u64 {
            let c = a.capture().unwrap().unwrap();
            assert_eq!(c.seq, t as u16);
            let mut dec = Decoder::new(Channels::Mono, FrameMs::Twenty).unwrap();
            let mut mono = vec![0.0; 960];
            dec.decode(&c.packet, &mut mono).unwrap();
            let stereo: Vec<f32> = mono.iter().flat_map(|&x| [x, x]).collect();
            let p = enc.encode(&stereo).unwrap();
            // Every other tenth frame's metadata is of a pause: nobody.
            let meta = [(7u64, 255u8)];
            let heard: &[(u64, u8)] = if t % 20 == 10 { &[] } else { &meta };
            b.receive(c.seq, c.timestamp, t * 20_000, p, Some(heard));
            b.play().unwrap();
        }
        let s = b.stats();
        assert_eq!(s.frames_received, 20);
        assert!(s.frames_played >= 17, "{s:?}");
        assert_eq!(b.speaker_shares().get(&7), Some(&1.0));
        assert!(mem.lock().unwrap().len() >= 17 * 1920);
        assert_eq!(a.stats().frames_sent, 20);
        b.finish().unwrap();
    }
}
