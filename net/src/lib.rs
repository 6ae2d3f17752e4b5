//! The wire: one serde type tree for everything that crosses a socket, and
//! its two encodings (compact binary for native clients, JSON for browsers).
//!
//! Both directions are here: [`ClientMsg`] (participant to host) and
//! [`ServerMsg`] (host to participant). The first message of every
//! connection is a [`Hello`] carrying [`PROTOCOL_VERSION`]; a host that
//! speaks another version answers with [`RejectReason::ProtocolMismatch`]
//! naming both. Decoders in [`codec`] bound every size, tell unknown message
//! kinds from malformed ones and refuse non-finite numbers, so that a
//! session can answer bad input with an [`ErrorMsg`] instead of panicking.
//! [`close`] holds the WebSocket close codes and which are worth a
//! reconnect, for the host, `join` and the page alike.
//! This crate knows no sockets and no actors (../shared/DESIGN.md, "Wire").
//!
//! # Layout
//!
//! - `proto` — the message types; uses `meeting`.
//! - `meeting` — chat, hands, moderation, one's own mix; uses nothing.
//! - `close` — close codes; uses nothing.
//! - `codec` — the two encodings and their bounds; uses `proto`.
//! - `voice` — the binary voice frame; uses `codec`.

pub mod close;
pub mod codec;
pub mod meeting;
pub mod proto;
pub mod voice;

pub use codec::{DecodeError, EncodeError, Frame, Limits, OwnedFrame, WireMessage, decode, encode};
pub use meeting::{
    ChatMessage, MeetingAct, MeetingMsg, MeetingOutcome, MeetingRefusal, MeetingResult,
    MeetingState, MixSettings,
};
pub use proto::*;
pub use voice::{FRAME_VOICE, VoiceFrame, is_voice};
