//! The actors of livingspace, on actix and tokio: the host of a meeting,
//! its cluster links, and the participant who joins it. Actor shells stay
//! thin over plain code with unit tests beside it (the rules of the room
//! live in the `world` crate).
//!
//! # Layout
//!
//! - `conn` — what reaches one member: bounded outbox and writer, the
//!   member's handle, nearby lists, writer threads, rate limits. Imports
//!   nothing else of this crate.
//! - `avatars` — checking and hashing avatar files. Imports nothing else of
//!   this crate.
//! - `host` — `livingspace host`: the HTTP/WebSocket front door, a Session
//!   per connection, the Zone, an Avatar per member (its drone and
//!   animation) publishing in the host's one pose source, the mixer,
//!   roster, store, slide images (POST /slides, GET /slides/HASH), the
//!   meeting's rules (chat, hands, moderation, each
//!   listener's mix) and the process's figures for /stats (procstat). Uses
//!   `conn`, `avatars` and `cluster`.
//! - `cluster` — hosts of one zone over NATS/JetStream: the bus, the
//!   membership records, the zone's log, shared avatar files and slide images. Uses
//!   `avatars` only; never `host` (it reaches the host's actors through the
//!   `Recipient`s it defines).
//! - `client` — `livingspace join`: connecting, the Client actor, the
//!   Pilot, acting on the room and the meeting (`--script`), bringing
//!   slides (`--slides`), the report.
//!   Uses only the `net`, `audio` and `world` crates.
//!
//! Modules are private; what other crates use is re-exported here.

mod avatars;
mod client;
mod cluster;
mod conn;
mod host;

pub use avatars::content_hash;
pub use client::acts::{Acts, ScriptAction, parse_script, run_script};
pub use client::connect::mend_url;
pub use client::slides::{SlideFile, bring_slides, upload_slide};
pub use client::{
    ActionReport, BoardReport, ChangeSeen, ChatSeen, ChatSent, ClientEvent, ClientHandle,
    GestureSeen, JoinError, JoinOptions, MeetingActReport, PeerReport, Report, SpeakerShare,
    VoiceReport, join,
};
pub use cluster::ClusterConfig;
pub use cluster::error::{ClusterError, check_name};
pub use cluster::log::SNAPSHOT_EVERY;
pub use conn::outbox::OutboxLimits;
pub use conn::rate::RateLimits;
pub use host::meeting::{ChatLimits, MeetingConfig, ModerationAct};
pub use host::mixer::{AudioStats, OverrunKinds, StreamStats, VoiceConfig};
pub use host::page::INDEX as VIEWER_PAGE;
pub use host::session::{SessionConfig, close_code};
pub use host::store::{Checked as StoreChecked, Store, StoreError};
pub use host::zone::{Animation, GetAnimation, GetBody};
pub use host::{Host, HostConfig, HostError, HostStats, READ_BUFFER, VoiceCounters};

pub use host::procstat::{Usage, usage};

/// The wire size of one avatar update as a native client sends it (binary
/// encoding, with its frame header): what dead reckoning's byte figures
/// count.
#[must_use]
pub fn wire_len(state: &world::AvatarState) -> usize {
    net::encode(&net::ClientMsg::State(*state), net::Encoding::Binary).map_or(0, |f| f.len())
}
