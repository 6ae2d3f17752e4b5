//! The message types. Variant order is part of the binary encoding: append
//! new variants at the end, never reorder, and keep `Hello` first forever so
//! that any version can read another's version number.

use serde::{Deserialize, Serialize};
use world::objects::{Applied, Intent, Refusal, Room};
use world::reckon::Policy;
use world::{AvatarId, AvatarState};

/// The protocol this build speaks. Bump it when a message changes shape.
pub const PROTOCOL_VERSION: u16 = 16;

/// Largest avatar file a hello may carry, bytes. Real H-Anim avatars are
/// 40–150 KB (gzip makes them a third of that); textured or finely meshed
/// ones reach a few megabytes. The host refuses more with
/// [`RejectReason::BadAvatar`], and cuts a frame larger than
/// [`MAX_HELLO_BYTES`] off at its header, unread.
pub const MAX_AVATAR_BYTES: usize = 4 * 1024 * 1024;

/// Largest hello frame the host reads, whatever the control-message limit:
/// room for an avatar of [`MAX_AVATAR_BYTES`] in JSON, which writes each byte
/// as up to four characters (`255,`), plus the rest of the hello.
pub const MAX_HELLO_BYTES: usize = 4 * MAX_AVATAR_BYTES + 64 * 1024;

/// Longest display name, in characters.
pub const MAX_NAME_CHARS: usize = 64;

/// How a connection encodes its control messages, chosen in the hello.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Encoding {
    /// postcard in binary WebSocket frames (native clients).
    Binary,
    /// JSON in text WebSocket frames (browsers).
    Json,
}

impl std::fmt::Display for Encoding {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Encoding::Binary => "binary",
            Encoding::Json => "json",
        })
    }
}

/// Participant to host.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ClientMsg {
    /// Must be first, and only once.
    Hello(Hello),
    /// The pilot's latest avatar state.
    State(AvatarState),
    Ping(Ping),
    Pong(Pong),
    /// Leaving on purpose; the host tells the others and closes.
    Leave(Leave),
    /// Asks the zone to act on a shared object (or to show a gesture).
    Intent(IntentMsg),
    /// The keys held and where the head looks, for a participant whose
    /// pilot the host runs (the browser page): sent whenever they change.
    /// The first one places the avatar; a session that steers this way
    /// sends no [`ClientMsg::State`].
    Input(InputMsg),
    /// Chat, hands, moderation, one's own mix ([`crate::meeting`]).
    Meeting(crate::meeting::MeetingMsg),
}

/// A participant's input, as it stands now (not a change).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct InputMsg {
    #[serde(default)]
    pub keys: world::steer::Keys,
    /// Head yaw (positive looks left) and pitch (positive looks up),
    /// degrees from straight ahead; the host clamps them to ±80°.
    #[serde(default)]
    pub look_yaw_deg: f32,
    #[serde(default)]
    pub look_pitch_deg: f32,
}

/// An intent, numbered by the sender so it can match the outcome.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct IntentMsg {
    pub seq: u32,
    pub intent: Intent,
}

/// What became of an intent, sent to its sender only (everyone, the sender
/// included, gets the change itself as [`ServerMsg::Changed`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct IntentOutcome {
    pub seq: u32,
    pub outcome: Outcome,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    /// Applied and stored: the object's new version.
    Applied { object: String, version: u64 },
    /// Refused; nothing changed.
    Refused { reason: Refusal, message: String },
}

/// Host to participant.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ServerMsg {
    Welcome(Welcome),
    /// The hello was refused; the host closes the connection after this.
    Reject(Reject),
    MemberJoined(Member),
    MemberLeft(MemberLeft),
    /// Another member's avatar state, relayed.
    State(PeerState),
    Ping(Ping),
    Pong(HostPong),
    /// Something the participant sent was wrong; the session goes on unless
    /// the code is [`ErrorCode::TooManyErrors`].
    Error(ErrorMsg),
    /// The host is going away (shutdown); the connection closes after this.
    Closing(Closing),
    /// Where the host's drone of your avatar is, so you can measure what
    /// the others see.
    DroneEcho(DroneEcho),
    /// What became of your intent.
    Outcome(IntentOutcome),
    /// A shared object changed (or someone gestured): who did what, the
    /// object's new version, and the gesture their avatar plays.
    Changed(Applied),
    /// Everyone's pose as the host animates it (to watchers only).
    Poses(PoseFrame),
    /// A chat message for the room or for this member (after a welcome,
    /// the room's latest first of all, in order).
    Chat(crate::meeting::ChatMessage),
    /// What became of your meeting act.
    MeetingOutcome(crate::meeting::MeetingOutcome),
    /// The meeting's state: hands, floor, moderators, who is muted, the
    /// lock (after a welcome, and whenever it changes).
    Meeting(crate::meeting::MeetingState),
    /// Your own mix settings, as the host keeps them (after a welcome, and
    /// whenever you change them).
    Mix(crate::meeting::MixSettings),
}

/// One frame of the host's animation of every member.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PoseFrame {
    /// Host time, milliseconds.
    pub time_ms: u64,
    pub avatars: Vec<AvatarPose>,
    /// Who is talking now, and how loud, from the host's mixer.
    #[serde(default)]
    pub speaking: Vec<Speaking>,
}

/// A member the mixer heard in the last tenth of a second.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Speaking {
    pub id: AvatarId,
    /// Loudness on a 60 dB scale: 0 is -60 dBFS or quieter, 255 full scale.
    pub level: u8,
}

impl Speaking {
    /// The loudness of a frame whose RMS is `rms` (full scale 1.0).
    #[must_use]
    pub fn from_rms(id: AvatarId, rms: f32) -> Self {
        let db = 20.0 * rms.max(1e-6).log10();
        let level = ((db + 60.0) / 60.0 * 255.0).round().clamp(0.0, 255.0) as u8;
        Self { id, level }
    }
}

/// A member's body in one frame: the pelvis in the world, and every joint
/// relative to it in millimetres, in `world::body::Part::ALL` order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AvatarPose {
    pub id: AvatarId,
    pub root: glam::Vec3,
    pub heading: f32,
    pub joints_mm: Vec<[i16; 3]>,
    /// Every part's rotation in the same order, as
    /// `world::anim::quant::wire_rotations` packs them (smallest three:
    /// `[largest, a, b, c]`): the pelvis's in the world, every other part's
    /// local to its parent from rest, so the page skins the avatar's body
    /// exactly as the host poses it.
    #[serde(default)]
    pub rot: Vec<[i16; 4]>,
    /// A pointing beam: origin and end, world, metres.
    pub beam: Option<[glam::Vec3; 2]>,
}

/// The host's drone of the receiver's own avatar at one instant, in the
/// receiver's (the pilot's) time base.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DroneEcho {
    /// The pilot's clock at that instant, as the host's drone estimates it.
    pub time_us: u64,
    pub pos_world: glam::Vec3,
    /// Heading, radians.
    pub heading: f32,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Hello {
    /// Kept first: see the module docs.
    pub protocol: u16,
    pub name: String,
    pub token: Option<String>,
    pub encoding: Encoding,
    /// The H-Anim avatar file this participant wears (VRML97, gzipped
    /// VRML97 or X3D, at most [`MAX_AVATAR_BYTES`]); `None` wears the
    /// host's default avatar. JSON: an array of byte values, or absent.
    #[serde(default)]
    pub avatar: Option<Vec<u8>>,
    /// Stream everyone's animated pose ([`ServerMsg::Poses`], 20 a
    /// second): what the viewer page draws.
    #[serde(default)]
    pub watch: bool,
    /// The resume token of an earlier welcome: within the zone's resume
    /// window after that connection dropped, this hello takes the same
    /// membership back (avatar id, seat, place). An unknown or expired
    /// token is no error: the hello joins afresh, and the welcome says so
    /// (`resumed: false`).
    #[serde(default)]
    pub resume: Option<String>,
    /// The zone's password, when it has one (`host --password`, or
    /// `password` in the world file).
    #[serde(default)]
    pub password: Option<String>,
    /// The session's moderator token (`host --moderator-token`): a hello
    /// presenting it makes the member a moderator; a wrong one is refused.
    #[serde(default)]
    pub moderator_token: Option<String>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Welcome {
    pub protocol: u16,
    /// The avatar this connection pilots.
    pub you: AvatarId,
    /// The name the host accepted (trimmed).
    pub name: String,
    /// Every other member, with their latest state.
    pub members: Vec<Member>,
    /// Send something at least this often or be dropped after
    /// `timeout_ms`.
    pub heartbeat_ms: u32,
    pub timeout_ms: u32,
    /// Largest control message the host accepts, bytes.
    pub max_message_bytes: u32,
    /// The zone's dead-reckoning thresholds and heartbeat: pilots send an
    /// update only when the shared prediction drifts past them.
    pub reckoning: Policy,
    /// The zone's contents and their shared state, as of this welcome.
    pub room: Room,
    /// Give this in a later hello's `resume` to take this membership back
    /// after the connection drops (random, 128 bits, new in every welcome).
    pub resume_token: String,
    /// True when this welcome resumed an earlier membership: same avatar,
    /// seat and place, and the others were told nothing.
    pub resumed: bool,
    /// How long after a dropped connection the membership is held for a
    /// resume, milliseconds (0: not at all).
    pub resume_window_ms: u32,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Member {
    pub id: AvatarId,
    pub name: String,
    /// `None` until the member's pilot has sent its first state.
    pub state: Option<AvatarState>,
    /// The SHA-256 (hex) of the avatar file this member wears, served at
    /// `GET /avatars/HASH`; `None` for the default avatar.
    #[serde(default)]
    pub avatar: Option<String>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MemberLeft {
    pub id: AvatarId,
    pub reason: LeaveReason,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LeaveReason {
    /// Said goodbye (leave message or WebSocket close).
    Left,
    /// The connection dropped without a goodbye.
    Disconnected,
    /// Heard nothing for longer than the heartbeat timeout.
    TimedOut,
    /// Closed by the host for repeated bad input.
    Expelled,
    /// Disconnected by the host: its connection could not keep up with
    /// what it had to be sent (`session::outbox`).
    Behind,
    /// Removed by a moderator.
    Removed,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PeerState {
    pub id: AvatarId,
    pub state: AvatarState,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Ping {
    pub nonce: u64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Pong {
    pub nonce: u64,
}

/// The host's answer to a participant's ping (protocol 8): the nonce, and
/// how long until the host's voice mixer next ticks as the pong left, so
/// that a talker can time its frames to land just before a tick (the
/// wait for the tick is most of the server-added latency otherwise).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct HostPong {
    pub nonce: u64,
    /// Microseconds, under one voice frame (20 000).
    pub mixer_tick_in_us: u32,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Leave {
    pub reason: String,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Closing {
    pub reason: String,
}

/// A refused hello: the typed reason, and the same in words for people.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Reject {
    pub reason: RejectReason,
    pub message: String,
}

impl Reject {
    #[must_use]
    pub fn new(reason: RejectReason) -> Self {
        let message = reason.to_string();
        Self { reason, message }
    }
}

#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, thiserror::Error)]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum RejectReason {
    #[error(
        "protocol version mismatch: this host speaks version {ours}, the client version {theirs}; use matching livingspace builds"
    )]
    ProtocolMismatch { ours: u16, theirs: u16 },
    #[error("wrong token: ask the host for the session's token and pass it with --token")]
    BadToken,
    #[error("wrong password for this zone: ask its host, and pass it with --password")]
    BadPassword,
    #[error("the zone is full ({capacity} members); try again when someone leaves")]
    ZoneFull { capacity: u32 },
    #[error("bad name: {0}")]
    BadName(NameProblem),
    #[error("the host is shutting down")]
    ShuttingDown,
    #[error("the host could not admit you: {0}; tell the host's operator")]
    HostFailure(String),
    #[error(
        "your avatar file was refused: {0}; check it with `livingspace avatar inspect FILE`, or join without --avatar"
    )]
    BadAvatar(String),
    #[error(
        "this membership was taken back on another connection with the same resume token (at the same moment, or just before): that connection has it; close it first, or join afresh under another name"
    )]
    TakenBack,
    #[error("the meeting is locked to newcomers: {0}")]
    Locked(String),
    #[error("you were removed from this meeting: {0}")]
    Removed(String),
    #[error(
        "wrong moderator token: ask the host for it and pass it with --moderator-token, or join without one"
    )]
    BadModeratorToken,
    #[error("the meeting has ended")]
    Ended,
}

#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, thiserror::Error)]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum NameProblem {
    #[error("the name is empty; pick a name with --name")]
    Empty,
    #[error("the name has {chars} characters, more than the limit of {max}; pick a shorter one")]
    TooLong { chars: u32, max: u32 },
    #[error("the name holds control characters; use printable text")]
    ControlCharacters,
    #[error("'{0}' is already taken in this zone; pick another name")]
    Taken(String),
}

/// Trims a requested name and checks it against the protocol's rules
/// (uniqueness is the zone's to check).
pub fn check_name(name: &str) -> Result<&str, NameProblem> {
    let name = name.trim();
    let chars = name.chars().count();
    if chars == 0 {
        Err(NameProblem::Empty)
    } else if chars > MAX_NAME_CHARS {
        Err(NameProblem::TooLong {
            chars: u32::try_from(chars).unwrap_or(u32::MAX),
            max: MAX_NAME_CHARS as u32,
        })
    } else if name.chars().any(char::is_control) {
        Err(NameProblem::ControlCharacters)
    } else {
        Ok(name)
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ErrorMsg {
    pub code: ErrorCode,
    pub message: String,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum ErrorCode {
    /// Not decodable as a message of this protocol.
    Malformed,
    /// Decodable envelope, but a message kind this protocol does not have.
    UnknownKind,
    /// A binary frame on a JSON session or a text frame on a binary one.
    WrongFrameType,
    /// Larger than the host's limit.
    TooLarge,
    /// A NaN or infinity where a number belongs.
    NonFinite,
    /// A number out of its range (position beyond the world, and so on).
    BadValue,
    /// A second hello on a joined session.
    DuplicateHello,
    /// A message other than hello before the hello.
    NotJoined,
    /// Too much bad input: the host closes the session.
    TooManyErrors,
    /// Over one of the host's per-connection rate limits (messages, bytes,
    /// strokes or voice frames a second); the message was dropped.
    RateLimited,
    /// The connection fell too far behind what it had to be sent; the host
    /// closes it after this.
    Behind,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_trimmed_and_checked() {
        assert_eq!(check_name("  Ada "), Ok("Ada"));
        assert_eq!(check_name("   "), Err(NameProblem::Empty));
        assert!(matches!(
            check_name(&"x".repeat(65)),
            Err(NameProblem::TooLong { chars: 65, max: 64 })
        ));
        assert_eq!(check_name(&"é".repeat(64)).map(str::len), Ok(128));
        assert_eq!(check_name("a\u{7}b"), Err(NameProblem::ControlCharacters));
    }

    #[test]
    fn loudness_spans_sixty_decibels() {
        assert_eq!(Speaking::from_rms(1, 1.0).level, 255);
        assert_eq!(Speaking::from_rms(1, 0.001).level, 0);
        assert_eq!(Speaking::from_rms(1, 0.0).level, 0);
        assert_eq!(Speaking::from_rms(1, f32::NAN).level, 0);
        // -30 dBFS is half way.
        assert_eq!(Speaking::from_rms(1, 10f32.powf(-1.5)).level, 128);
    }

    #[test]
    fn rejects_read_as_sentences_naming_both_versions() {
        let r = Reject::new(RejectReason::ProtocolMismatch { ours: 1, theirs: 7 });
        assert!(r.message.contains("version 1") && r.message.contains("version 7"));
        assert!(
            Reject::new(RejectReason::BadToken)
                .message
                .contains("--token")
        );
    }
}
