//! livingspace's voice, as plain synchronous Rust (../shared/DESIGN.md,
//! "Workspace"): the Opus codec ([`codec`]), a jitter buffer per incoming
//! stream ([`jitter`]), the binaural panner ([`spatial`]), the per-listener
//! mixer ([`mixer`]), simulated sources and sinks ([`source`]), WAV and
//! Ogg Opus files ([`wav`], [`ogg`]). The actors crate runs this on a
//! 20 ms clock in the host (the Audio actor) and in each client.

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
