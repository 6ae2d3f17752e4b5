//! The actors of livingspace, on actix and tokio: the host side (a Session
//! per connection, the Zone) and the participant side (a Client owning the
//! connection, a Pilot sampling the viewpoint). Actor shells stay thin: the
//! rules live in plain code (`roster`, and the `world` crate).

pub mod acts;
pub mod animation;
pub mod audio;
pub mod avatars;
pub mod client;
pub mod cluster;
pub mod held;
pub mod host;
pub mod load;
pub mod nearby;
pub mod outbox;
pub mod outgoing;
pub mod page;
pub mod pilot;
pub mod procstat;
pub mod rate;
pub mod roster;
pub mod session;
pub mod shared_avatars;
pub mod spread;
pub mod store;
pub mod zone;
pub mod zonelog;

pub use audio::{AudioStats, StreamStats, VoiceConfig};
pub use client::{
    ClientEvent, ClientHandle, JoinError, JoinOptions, PeerReport, Report, SpeakerShare,
    VoiceReport, join,
};
pub use host::{Host, HostConfig, HostError, HostStats};
pub use session::SessionConfig;

/// The wire size of one avatar update as a native client sends it (binary
/// encoding, with its frame header): what dead reckoning's byte figures
/// count.
#[must_use]
pub fn wire_len(state: &world::AvatarState) -> usize {
    net::encode(&net::ClientMsg::State(*state), net::Encoding::Binary).map_or(0, |f| f.len())
}
