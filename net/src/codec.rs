//! The two encodings of the message tree, and decoders that treat every byte
//! as hostile.
//!
//! Binary frames start with a one-byte frame kind ([`FRAME_CONTROL`] for
//! control messages; voice frames get their own kind) followed by the
//! postcard encoding. Text frames hold JSON in serde's external tagging:
//! `{"ping":{"nonce":1}}`. Decoding goes in the order a session needs to
//! answer well: size, frame type, envelope and kind, then the body, then the
//! values ([`WireMessage::validate`]).

use serde::Serialize;
use serde::de::DeserializeOwned;

use crate::proto::{ClientMsg, Encoding, ErrorCode, PROTOCOL_VERSION, ServerMsg};

/// First byte of a binary frame that holds a control message.
pub const FRAME_CONTROL: u8 = 0x43; // 'C'

/// Default limit for one control message, bytes.
pub const DEFAULT_MAX_MESSAGE_BYTES: usize = 64 * 1024;

pub use world::limits::{
    GAIT_PERIOD_S, MAX_ACCELERATION, MAX_COORD, MAX_CURVATURE, MAX_SPEED, MAX_SWAY, MAX_TURN_RATE,
};

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Limits {
    pub max_message_bytes: usize,
}

impl Default for Limits {
    fn default() -> Self {
        Self {
            max_message_bytes: DEFAULT_MAX_MESSAGE_BYTES,
        }
    }
}

/// A received WebSocket data frame, borrowed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Frame<'a> {
    Text(&'a str),
    Binary(&'a [u8]),
}

impl Frame<'_> {
    #[must_use]
    pub fn len(&self) -> usize {
        match self {
            Frame::Text(s) => s.len(),
            Frame::Binary(b) => b.len(),
        }
    }

    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The encoding this frame type carries.
    #[must_use]
    pub fn encoding(&self) -> Encoding {
        match self {
            Frame::Text(_) => Encoding::Json,
            Frame::Binary(_) => Encoding::Binary,
        }
    }
}

/// An encoded message, ready to send.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum OwnedFrame {
    Text(String),
    Binary(Vec<u8>),
}

impl OwnedFrame {
    #[must_use]
    pub fn as_frame(&self) -> Frame<'_> {
        match self {
            OwnedFrame::Text(s) => Frame::Text(s),
            OwnedFrame::Binary(b) => Frame::Binary(b),
        }
    }

    #[must_use]
    pub fn len(&self) -> usize {
        self.as_frame().len()
    }

    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// Why a frame was not a message. Each maps to an [`ErrorCode`] for the
/// error reply, and reads as a sentence that says what to fix.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum DecodeError {
    #[error("message of {size} bytes exceeds the limit of {limit} bytes")]
    TooLarge { size: usize, limit: usize },
    #[error("{got} frame on a {expected} session: this session chose {expected} in its hello; send {want} frames", want = if *.expected == Encoding::Json { "text" } else { "binary" })]
    WrongFrameType {
        expected: Encoding,
        got: FrameKindName,
    },
    #[error("binary frame of unknown kind 0x{0:02x}; control messages start with 0x43")]
    UnknownFrameKind(u8),
    #[error("empty frame; send a message")]
    Empty,
    #[error("unknown message kind {0}; known kinds are: {1}")]
    UnknownKind(String, String),
    #[error("malformed message: {0}")]
    Malformed(String),
    #[error("'{field}' is not a finite number; send finite values")]
    NonFinite { field: &'static str },
    #[error("'{field}' is out of range: {why}")]
    BadValue { field: &'static str, why: String },
}

/// Names a frame type in messages.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameKindName {
    Text,
    Binary,
}

impl std::fmt::Display for FrameKindName {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            FrameKindName::Text => "text",
            FrameKindName::Binary => "binary",
        })
    }
}

impl DecodeError {
    /// The error code a host sends back for this.
    #[must_use]
    pub fn code(&self) -> ErrorCode {
        match self {
            DecodeError::TooLarge { .. } => ErrorCode::TooLarge,
            DecodeError::WrongFrameType { .. } => ErrorCode::WrongFrameType,
            DecodeError::UnknownFrameKind(_) | DecodeError::UnknownKind(..) => {
                ErrorCode::UnknownKind
            }
            DecodeError::Empty | DecodeError::Malformed(_) => ErrorCode::Malformed,
            DecodeError::NonFinite { .. } => ErrorCode::NonFinite,
            DecodeError::BadValue { .. } => ErrorCode::BadValue,
        }
    }
}

#[derive(Debug, thiserror::Error)]
#[error("cannot encode message: {0}")]
pub struct EncodeError(String);

/// A message type of the tree: its kinds in variant order, and the checks on
/// its values that serde cannot express.
pub trait WireMessage: Serialize + DeserializeOwned {
    /// Variant names as JSON spells them, in declaration order (which is the
    /// binary variant index).
    const KINDS: &'static [&'static str];

    /// Checks the decoded values (finite numbers, ranges).
    fn validate(&self) -> Result<(), DecodeError>;
}

/// Encodes `msg` for a connection that chose `encoding`.
pub fn encode<T: WireMessage>(msg: &T, encoding: Encoding) -> Result<OwnedFrame, EncodeError> {
    match encoding {
        Encoding::Json => serde_json::to_string(msg)
            .map(OwnedFrame::Text)
            .map_err(|e| EncodeError(e.to_string())),
        Encoding::Binary => {
            let mut out = vec![FRAME_CONTROL];
            postcard::to_io(msg, &mut out).map_err(|e| EncodeError(e.to_string()))?;
            Ok(OwnedFrame::Binary(out))
        }
    }
}

/// Decodes one frame. `expected` is the session's encoding once chosen
/// (`None` before the hello, when the frame type chooses).
pub fn decode<T: WireMessage>(
    frame: Frame<'_>,
    expected: Option<Encoding>,
    limits: &Limits,
) -> Result<T, DecodeError> {
    if frame.len() > limits.max_message_bytes {
        return Err(DecodeError::TooLarge {
            size: frame.len(),
            limit: limits.max_message_bytes,
        });
    }
    if let Some(expected) = expected
        && expected != frame.encoding()
    {
        return Err(DecodeError::WrongFrameType {
            expected,
            got: match frame {
                Frame::Text(_) => FrameKindName::Text,
                Frame::Binary(_) => FrameKindName::Binary,
            },
        });
    }
    let msg: T = match frame {
        Frame::Binary(bytes) => decode_binary(bytes)?,
        Frame::Text(text) => decode_json(text)?,
    };
    msg.validate()?;
    Ok(msg)
}

fn kinds_list(kinds: &[&str]) -> String {
    kinds.join(", ")
}

fn decode_binary<T: WireMessage>(bytes: &[u8]) -> Result<T, DecodeError> {
    let (&kind, body) = bytes.split_first().ok_or(DecodeError::Empty)?;
    if kind != FRAME_CONTROL {
        return Err(DecodeError::UnknownFrameKind(kind));
    }
    let (variant, _) = postcard::take_from_bytes::<u32>(body)
        .map_err(|e| DecodeError::Malformed(format!("no message kind: {e}")))?;
    if variant as usize >= T::KINDS.len() {
        return Err(DecodeError::UnknownKind(
            format!("#{variant}"),
            kinds_list(T::KINDS),
        ));
    }
    let (msg, rest) =
        postcard::take_from_bytes::<T>(body).map_err(|e| DecodeError::Malformed(e.to_string()))?;
    if !rest.is_empty() {
        return Err(DecodeError::Malformed(format!(
            "{} bytes after the end of the message",
            rest.len()
        )));
    }
    Ok(msg)
}

fn decode_json<T: WireMessage>(text: &str) -> Result<T, DecodeError> {
    let value: serde_json::Value =
        serde_json::from_str(text).map_err(|e| DecodeError::Malformed(format!("not JSON: {e}")))?;
    let kind = match &value {
        serde_json::Value::Object(map) if map.len() == 1 => map.keys().next().cloned(),
        _ => None,
    }
    .ok_or_else(|| {
        DecodeError::Malformed(
            "expected an object with one key naming the message kind, like {\"ping\":{\"nonce\":1}}"
                .into(),
        )
    })?;
    if !T::KINDS.contains(&kind.as_str()) {
        return Err(DecodeError::UnknownKind(
            format!("'{kind}'"),
            kinds_list(T::KINDS),
        ));
    }
    serde_json::from_value(value).map_err(|e| DecodeError::Malformed(format!("{kind}: {e}")))
}

/// The protocol version a hello claims, read without decoding the rest, so
/// that a host can name a peer's version even when the peer's hello has
/// another shape. `None` when the frame is not a hello at all.
#[must_use]
pub fn hello_version(frame: Frame<'_>) -> Option<u16> {
    match frame {
        Frame::Binary(bytes) => {
            let body = bytes.strip_prefix(&[FRAME_CONTROL])?;
            let ((variant, version), _) = postcard::take_from_bytes::<(u32, u16)>(body).ok()?;
            (variant == 0).then_some(version)
        }
        Frame::Text(text) => {
            let value: serde_json::Value = serde_json::from_str(text).ok()?;
            let v = value.get("hello")?.get("protocol")?.as_u64()?;
            u16::try_from(v).ok()
        }
    }
}

/// True when `frame` is a hello from a different protocol version.
#[must_use]
pub fn is_foreign_hello(frame: Frame<'_>) -> Option<u16> {
    hello_version(frame).filter(|&v| v != PROTOCOL_VERSION)
}

fn check_state(state: &world::AvatarState) -> Result<(), DecodeError> {
    if let Some((field, _)) = state.floats().find(|(_, x)| !x.is_finite()) {
        return Err(DecodeError::NonFinite { field });
    }
    let bad = |field, why: String| Err(DecodeError::BadValue { field, why });
    if state.pos_world.abs().max_element() > MAX_COORD {
        return bad(
            "pos_world",
            format!("coordinates must lie within ±{MAX_COORD} m"),
        );
    }
    let len = state.orientation.length();
    if !(0.99..=1.01).contains(&len) {
        return bad(
            "orientation",
            format!("a rotation quaternion has length 1, this one {len}"),
        );
    }
    if state.velocity_world.length() > MAX_SPEED {
        return bad("velocity_world", format!("speeds above {MAX_SPEED} m/s"));
    }
    if state.angular_velocity_world.length() > MAX_TURN_RATE {
        return bad(
            "angular_velocity_world",
            format!("turn rates above {MAX_TURN_RATE} rad/s"),
        );
    }
    if state.curvature.abs() > MAX_CURVATURE {
        return bad("curvature", format!("curvatures above {MAX_CURVATURE} 1/m"));
    }
    if state.acceleration_world.length() > MAX_ACCELERATION {
        return bad(
            "acceleration_world",
            format!("accelerations above {MAX_ACCELERATION} m/s²"),
        );
    }
    if let Some(g) = &state.gait {
        if !GAIT_PERIOD_S.contains(&g.period_s()) {
            return bad(
                "gait",
                format!("a stride period of {} s; use 0.2 to 5 s", g.period_s()),
            );
        }
        let unit = world::GAIT_UNIT;
        if g.yaw
            .iter()
            .chain(g.sway.iter().flatten())
            .any(|x| (f32::from(*x) * unit).abs() > MAX_SWAY)
        {
            return bad("gait", format!("sway coefficients above {MAX_SWAY}"));
        }
    }
    Ok(())
}

fn check_input(input: &crate::proto::InputMsg) -> Result<(), DecodeError> {
    for (field, x) in [
        ("look_yaw_deg", input.look_yaw_deg),
        ("look_pitch_deg", input.look_pitch_deg),
    ] {
        if !x.is_finite() {
            return Err(DecodeError::NonFinite { field });
        }
        if x.abs() > 360.0 {
            return Err(DecodeError::BadValue {
                field,
                why: format!("{x}° is more than a turn; send degrees from straight ahead"),
            });
        }
    }
    Ok(())
}

/// A listener's volume for a speaker: a finite percent within 0–200.
fn check_volume(percent: f32) -> Result<(), DecodeError> {
    if !percent.is_finite() {
        return Err(DecodeError::NonFinite { field: "percent" });
    }
    let max = crate::meeting::MAX_VOLUME_PERCENT;
    if !(0.0..=max).contains(&percent) {
        return Err(DecodeError::BadValue {
            field: "percent",
            why: format!("{percent} %; a volume is 0 to {max} % (100 as the room has it)"),
        });
    }
    Ok(())
}

/// The values of a meeting act serde cannot check: volumes, and the sizes
/// of a removal's reason (a chat text's size is the zone's to refuse, with
/// an outcome).
fn check_meeting(act: &crate::meeting::MeetingAct) -> Result<(), DecodeError> {
    use crate::meeting::{MAX_REASON_BYTES, MeetingAct};
    match act {
        MeetingAct::Volume { percent, .. } => check_volume(*percent),
        MeetingAct::Remove { reason, .. } if reason.len() > MAX_REASON_BYTES => {
            Err(DecodeError::BadValue {
                field: "reason",
                why: format!(
                    "{} bytes; a removal's reason is at most {MAX_REASON_BYTES}",
                    reason.len()
                ),
            })
        }
        _ => Ok(()),
    }
}

impl WireMessage for ClientMsg {
    const KINDS: &'static [&'static str] = &[
        "hello", "state", "ping", "pong", "leave", "intent", "input", "meeting",
    ];

    fn validate(&self) -> Result<(), DecodeError> {
        match self {
            ClientMsg::State(state) => check_state(state),
            ClientMsg::Input(i) => check_input(i),
            ClientMsg::Meeting(m) => check_meeting(&m.act),
            ClientMsg::Hello(_)
            | ClientMsg::Ping(_)
            | ClientMsg::Pong(_)
            | ClientMsg::Leave(_)
            | ClientMsg::Intent(_) => Ok(()),
        }
    }
}

impl WireMessage for ServerMsg {
    const KINDS: &'static [&'static str] = &[
        "welcome",
        "reject",
        "member_joined",
        "member_left",
        "state",
        "ping",
        "pong",
        "error",
        "closing",
        "drone_echo",
        "outcome",
        "changed",
        "poses",
        "chat",
        "meeting_outcome",
        "meeting",
        "mix",
    ];

    fn validate(&self) -> Result<(), DecodeError> {
        match self {
            ServerMsg::Welcome(w) => w
                .members
                .iter()
                .filter_map(|m| m.state.as_ref())
                .try_for_each(check_state),
            ServerMsg::MemberJoined(m) => m.state.as_ref().map_or(Ok(()), check_state),
            ServerMsg::State(p) => check_state(&p.state),
            ServerMsg::Reject(_)
            | ServerMsg::MemberLeft(_)
            | ServerMsg::Ping(_)
            | ServerMsg::Pong(_)
            | ServerMsg::Error(_)
            | ServerMsg::Closing(_) => Ok(()),
            // The zone applies every rule before it sends these.
            ServerMsg::Outcome(_) | ServerMsg::Changed(_) | ServerMsg::Poses(_) => Ok(()),
            ServerMsg::Chat(_) | ServerMsg::MeetingOutcome(_) | ServerMsg::Meeting(_) => Ok(()),
            ServerMsg::Mix(m) => m.volumes.iter().try_for_each(|(_, p)| check_volume(*p)),
            ServerMsg::DroneEcho(e) => {
                let p = e.pos_world;
                if [p.x, p.y, p.z, e.heading].iter().all(|x| x.is_finite()) {
                    Ok(())
                } else {
                    Err(DecodeError::NonFinite {
                        field: "drone_echo",
                    })
                }
            }
        }
    }
}
