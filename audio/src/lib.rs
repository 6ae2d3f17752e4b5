//! livingspace's voice, as plain synchronous Rust (../shared/DESIGN.md,
//! "Workspace"): the Opus codec ([`codec`]), a jitter buffer per incoming
//! stream ([`jitter`]), the binaural panner ([`spatial`]), the per-listener
//! mixer ([`mixer`]), simulated sources and sinks ([`source`]), WAV and
//! Ogg Opus files ([`wav`], [`ogg`]). The actors crate runs this on a
//! 20 ms clock in the host (the mixer actor) and in each client.
//!
//! # Layout
//!
//! - `clock` — the mixer's clock and frame timing, the talker's send phase;
//!   uses nothing.
//! - `plc`, `link`, `governor` — concealment, a simulated network link, the
//!   encoder-complexity governor; use nothing.
//! - `codec` — Opus behind `VoiceCodec` (Rust or C libopus); uses `plc`.
//! - `jitter` — a jitter buffer per incoming stream; uses `link`.
//! - `spatial` — the binaural panner; uses `codec`.
//! - `places` — acoustic places (booth, table, stage, quiet) in the mix;
//!   uses `spatial`.
//! - `mixer` — one listener's mix; uses `places`, `spatial`.
//! - `hub` — every listener's mix for a host; uses `codec`, `jitter`,
//!   `mixer`, `spatial`.
//! - `wav`, `ogg`, `device` — files and the sound card; use `codec`.
//! - `source` — simulated and real sources and sinks; uses `codec`,
//!   `device`, `ogg`, `wav`.
//! - `phone` — a participant's voice end to end; uses `codec`, `jitter`,
//!   `mixer`, `source`.

pub mod clock;
pub mod codec;
#[cfg(feature = "device")]
pub mod device;
pub mod governor;
pub mod hub;
pub mod jitter;
pub mod link;
pub mod mixer;
pub mod ogg;
pub mod phone;
pub mod places;
pub mod plc;
pub mod source;
pub mod spatial;
pub mod wav;

pub use codec::{
    Application, Backend, Bandwidth, Channels, CodecError, Decoded, Decoder, Encoder,
    EncoderConfig, FrameMs, Signal,
};
pub use jitter::{JitterBuffer, JitterConfig, JitterStats, Playout};
pub use mixer::{Listener, MixConfig, MixInfo, Mixer, Talker};
pub use source::{Sink, SinkSpec, Source, SourceError, SourceSpec};
pub use spatial::{DistanceModel, HeadModel, HeadPose};
