//! What the zone is told and asked, by the sessions, the host and the
//! mixer: the actix messages, the zone's settings and its figures. Plain
//! types; uses `conn` (a member's handle), `host::avatar` (what an
//! animation is) and `host::meeting` (a moderation act) only.

use std::time::Duration;

use actix::prelude::*;
use net::{LeaveReason, Member, Reject, Welcome};
use world::interest::Interest;
use world::objects::Room;
use world::reckon::Policy;
use world::{AvatarId, AvatarState};

use crate::avatars;
use crate::conn::outgoing::Conn;

/// A session's hello, for admission.
#[derive(Message)]
#[rtype(result = "Result<Welcome, Reject>")]
pub struct Join {
    pub hello: net::Hello,
    /// The connection, which the zone sends the welcome and everything
    /// after it through.
    pub out: Conn,
    /// The hello's avatar, already checked off the zone's thread (see
    /// [`Admissible`]); when `None` and the hello carries one, the zone
    /// checks it itself.
    pub checked: Option<avatars::Accepted>,
    /// The session's connection number (unique in this host).
    pub conn: u64,
}

/// Would this hello be admitted now (token, capacity, name)? Asked before
/// an avatar file is parsed, so that no one gets a file parsed before they
/// may join, and the parse runs off the zone's thread.
#[derive(Message)]
#[rtype(result = "Result<(), Reject>")]
pub struct Admissible {
    pub hello: net::Hello,
}

/// An accepted avatar file by content hash (for `GET /avatars/HASH`).
#[derive(Message, Debug)]
#[rtype(result = "Option<Vec<u8>>")]
pub struct GetAvatar {
    pub hash: String,
}

/// Does some member of the zone wear the avatar file `hash`?
#[derive(Message, Debug)]
#[rtype(result = "bool")]
pub struct Wears {
    pub hash: String,
}

/// The body a member wears (the default avatar's when it brought none).
#[derive(Message, Debug)]
#[rtype(result = "Option<std::sync::Arc<world::body::Body>>")]
pub struct GetBody {
    pub id: AvatarId,
}

/// The avatar file a member wears, fetched from the cluster's store and
/// checked, for the zone to keep and the member's drone to wear.
#[derive(Message)]
#[rtype(result = "()")]
pub struct RemoteAvatar {
    pub id: AvatarId,
    pub bytes: Vec<u8>,
    pub accepted: avatars::Accepted,
}

/// A member's intent, for the zone to apply in its one order.
#[derive(Message, Debug)]
#[rtype(result = "()")]
pub struct ApplyIntent {
    pub id: AvatarId,
    pub msg: net::IntentMsg,
}

/// A member's meeting act (chat, hands, moderation, its own mix), for the
/// zone to decide and answer.
#[derive(Message, Debug)]
#[rtype(result = "()")]
pub struct Meet {
    pub id: AvatarId,
    pub msg: net::MeetingMsg,
}

/// Where a member steered by the host looks (its input's head angles,
/// clamped), for the host's animation of it.
#[derive(Message, Debug)]
#[rtype(result = "()")]
pub struct Look {
    pub id: AvatarId,
    pub yaw_deg: f32,
    pub pitch_deg: f32,
}

/// A member is gone.
#[derive(Message, Debug)]
#[rtype(result = "()")]
pub struct Leave {
    pub id: AvatarId,
    pub reason: LeaveReason,
    /// The connection that ended: a member that resumed on another one
    /// stays.
    pub conn: u64,
}

/// A member's pilot sent a new state.
#[derive(Message, Debug)]
#[rtype(result = "()")]
pub struct UpdateState {
    pub id: AvatarId,
    pub state: AvatarState,
    /// Who the member's session has sent it to already, sorted (its near
    /// band, [`crate::conn::nearby`]).
    pub sent: Vec<AvatarId>,
}

/// Tell every member the host is going away, and admit nobody new.
/// Answers with the number of members told.
#[derive(Message, Debug)]
#[rtype(result = "usize")]
pub struct Shutdown {
    pub reason: String,
}

/// Stop taking newcomers and move every member of this host to another
/// host of the zone (a cluster's): each connection is closed with
/// `net::close::MOVED` and the member held here as away, so that no host
/// hears it left while it resumes elsewhere. Answers with the number moved.
#[derive(Message, Debug)]
#[rtype(result = "usize")]
pub struct Drain {
    pub reason: String,
}

/// A single host stopping to start again: its members kept in the store
/// (each with its resume token's SHA-256, where it stood, its avatar) and
/// closed with `net::close::RESTARTING`, nobody told anyone left; on the
/// next start they are held away for the resume window. Answers with the
/// number kept, or why they could not be kept (the host then shuts down
/// as without a restart).
#[derive(Message, Debug)]
#[rtype(result = "Result<usize, String>")]
pub struct Restart {
    pub reason: String,
}

/// Release the store and stop: the last step of a host's shutdown, so
/// that the `--data` directory is free once [`crate::Host::shutdown`]
/// returns.
#[derive(Message, Debug)]
#[rtype(result = "()")]
pub struct Close;

/// A member's animated body as the host shows it: the pose, its joints in
/// the world, and the beam or the reached palm of a gesture.
#[derive(Message, Debug)]
#[rtype(result = "Option<crate::host::avatar::Animation>")]
pub struct GetAnimation {
    pub id: AvatarId,
}

/// A round trip to a member measured (by the session's pings).
#[derive(Message, Debug)]
#[rtype(result = "()")]
pub struct Rtt {
    pub id: AvatarId,
    pub rtt_s: f64,
}

/// Figures for status lines and the placeholder page.
#[derive(Message, Debug)]
#[rtype(result = "ZoneStats")]
pub struct GetStats;

#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct ZoneStats {
    pub members: Vec<Member>,
    pub joins: u64,
    pub states_relayed: u64,
    /// Avatar actors running, and members in the pose source: one each
    /// per member of the roster.
    pub avatars: usize,
    pub poses: usize,
    /// The meeting's latest moderation acts (who, what, to whom, when).
    pub moderation: Vec<crate::host::meeting::ModerationAct>,
}

/// Timing and limits the zone announces in every welcome.
#[derive(Debug, Clone)]
pub struct ZoneConfig {
    pub token: Option<String>,
    pub capacity: usize,
    pub heartbeat_ms: u32,
    pub timeout_ms: u32,
    pub max_message_bytes: u32,
    pub reckoning: Policy,
    /// The zone's contents, with the stored changes already replayed
    /// ([`restore`]).
    pub room: Room,
    /// Who hears of whom, and how often.
    pub interest: Interest,
    /// The zone's password, if it has one.
    pub password: Option<String>,
    /// How long a member whose connection dropped is held for a resume
    /// (zero: it leaves at once).
    pub resume_window: Duration,
    /// The moderator token and the chat's limits.
    pub meeting: crate::host::meeting::MeetingConfig,
}
