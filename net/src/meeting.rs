//! The meeting's messages: chat, raised hands, moderation and each
//! listener's own mix. A participant sends a [`MeetingMsg`] (numbered, like
//! an intent) and hears what became of it in a [`MeetingOutcome`]; the
//! zone tells everyone the meeting's state ([`MeetingState`]) when it
//! changes, each member its own mix settings ([`MixSettings`]), and every
//! chat message its members ([`ChatMessage`]). Plain types; uses nothing
//! of the crate.

use serde::{Deserialize, Serialize};
use world::AvatarId;

/// Longest chat message, bytes of UTF-8.
pub const MAX_CHAT_BYTES: usize = 2000;

/// Room messages the host keeps and gives a late joiner.
pub const CHAT_HISTORY: usize = 200;

/// Longest reason a moderator may give for a removal, bytes.
pub const MAX_REASON_BYTES: usize = 200;

/// Loudest a listener may set a speaker, percent of as the room has it.
pub const MAX_VOLUME_PERCENT: f32 = 200.0;

/// A meeting act, numbered by the sender to match its outcome.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MeetingMsg {
    pub seq: u32,
    pub act: MeetingAct,
}

/// What a member asks of the meeting. The moderator's acts (`next`,
/// `mute`, `unmute`, `remove`, `lock`, `unlock`, `end`) are refused to
/// anyone else.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MeetingAct {
    /// A message to the whole room.
    Say {
        text: String,
    },
    /// A message to one member: stored for, and sent to, the two of them.
    Tell {
        to: AvatarId,
        text: String,
    },
    /// Raise or lower one's own hand.
    Hand {
        up: bool,
    },
    /// Give the floor to the first raised hand (lowering it).
    Next,
    /// Drop a member's voice from every mix (only a moderator lifts it).
    Mute {
        who: AvatarId,
    },
    Unmute {
        who: AvatarId,
    },
    /// Close a member's connection with the reason; its token is refused
    /// for the rest of the session.
    Remove {
        who: AvatarId,
        reason: String,
    },
    /// Refuse newcomers (members resuming are taken back).
    Lock,
    Unlock,
    /// End the meeting for everyone: the host tells all and exits.
    End,
    /// How loud `who` is in the sender's own mix, 0–200 % (100 as the
    /// room has it).
    Volume {
        who: AvatarId,
        percent: f32,
    },
    /// Hear nothing of `who` (the sender's mix only).
    Ignore {
        who: AvatarId,
    },
    Unignore {
        who: AvatarId,
    },
    /// The sender's own microphone is off (or on again): shown to others.
    SelfMute {
        muted: bool,
    },
}

impl MeetingAct {
    /// The act's name, as JSON spells it.
    #[must_use]
    pub fn name(&self) -> &'static str {
        match self {
            MeetingAct::Say { .. } => "say",
            MeetingAct::Tell { .. } => "tell",
            MeetingAct::Hand { .. } => "hand",
            MeetingAct::Next => "next",
            MeetingAct::Mute { .. } => "mute",
            MeetingAct::Unmute { .. } => "unmute",
            MeetingAct::Remove { .. } => "remove",
            MeetingAct::Lock => "lock",
            MeetingAct::Unlock => "unlock",
            MeetingAct::End => "end",
            MeetingAct::Volume { .. } => "volume",
            MeetingAct::Ignore { .. } => "ignore",
            MeetingAct::Unignore { .. } => "unignore",
            MeetingAct::SelfMute { .. } => "self_mute",
        }
    }

    /// The member the act is about, when it names one.
    #[must_use]
    pub fn target(&self) -> Option<AvatarId> {
        match self {
            MeetingAct::Tell { to, .. } => Some(*to),
            MeetingAct::Mute { who }
            | MeetingAct::Unmute { who }
            | MeetingAct::Remove { who, .. }
            | MeetingAct::Volume { who, .. }
            | MeetingAct::Ignore { who }
            | MeetingAct::Unignore { who } => Some(*who),
            _ => None,
        }
    }

    /// Only a moderator may do this.
    #[must_use]
    pub fn moderators_only(&self) -> bool {
        matches!(
            self,
            MeetingAct::Next
                | MeetingAct::Mute { .. }
                | MeetingAct::Unmute { .. }
                | MeetingAct::Remove { .. }
                | MeetingAct::Lock
                | MeetingAct::Unlock
                | MeetingAct::End
        )
    }
}

/// What became of a meeting act, sent to its sender only.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MeetingOutcome {
    pub seq: u32,
    pub result: MeetingResult,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MeetingResult {
    /// Done (a chat message: stored, as number `chat`).
    Done { chat: Option<u64> },
    /// Refused; nothing changed.
    Refused {
        reason: MeetingRefusal,
        message: String,
    },
}

impl MeetingResult {
    #[must_use]
    pub fn refused(reason: MeetingRefusal) -> Self {
        MeetingResult::Refused {
            message: reason.to_string(),
            reason,
        }
    }
}

/// Why a meeting act was refused.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, thiserror::Error)]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum MeetingRefusal {
    #[error("the message is empty; write something")]
    Empty,
    #[error("the message has {bytes} bytes, more than the limit of {max}; send it in parts")]
    TooLong { bytes: u32, max: u32 },
    #[error("the message holds control characters other than newlines and tabs; send text")]
    ControlCharacters,
    #[error("more than {limit} chat messages; wait {retry_after_ms} ms and send again")]
    RateLimited { limit: String, retry_after_ms: u64 },
    #[error("only a moderator may {act}; join with --moderator-token to moderate")]
    NotModerator { act: String },
    #[error("no member {id} in this meeting; see who is here in the people list")]
    UnknownMember { id: AvatarId },
    #[error("{0}")]
    BadValue(String),
    #[error("nobody has a hand up")]
    NoHands,
    #[error("the host could not do it: {0}")]
    HostFailure(String),
}

/// A chat message as the host numbered and stored it.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ChatMessage {
    /// The host's number for it: later messages have larger ones.
    pub seq: u64,
    /// When the host took it, milliseconds since the Unix epoch.
    pub time_ms: u64,
    pub from: AvatarId,
    /// The sender's name then.
    pub name: String,
    /// The one member it is for; `None` for the room.
    pub to: Option<AvatarId>,
    pub text: String,
}

/// The meeting as the host keeps it, sent to everyone whenever it changes
/// (and after every welcome).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct MeetingState {
    /// Raised hands, first raised first.
    pub hands: Vec<AvatarId>,
    /// Who holds the floor (given by `next`).
    pub floor: Option<AvatarId>,
    pub moderators: Vec<AvatarId>,
    /// Muted by a moderator: nobody hears them.
    pub muted: Vec<AvatarId>,
    /// Muted by themselves.
    pub self_muted: Vec<AvatarId>,
    /// Newcomers are refused.
    pub locked: bool,
    /// What just happened, in words ("Ada muted Bob"), if anything.
    pub notice: Option<String>,
}

/// One listener's own mix, as the host keeps and applies it.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct MixSettings {
    /// Speakers set to other than 100 %, with their percent.
    pub volumes: Vec<(AvatarId, f32)>,
    /// Speakers the listener hears nothing of.
    pub ignored: Vec<AvatarId>,
}

/// Checks a chat text against the protocol's rules: not empty, at most
/// [`MAX_CHAT_BYTES`], no control characters but newline and tab.
pub fn check_chat(text: &str) -> Result<(), MeetingRefusal> {
    if text.trim().is_empty() {
        return Err(MeetingRefusal::Empty);
    }
    if text.len() > MAX_CHAT_BYTES {
        return Err(MeetingRefusal::TooLong {
            bytes: u32::try_from(text.len()).unwrap_or(u32::MAX),
            max: MAX_CHAT_BYTES as u32,
        });
    }
    if text
        .chars()
        .any(|c| c.is_control() && c != '\n' && c != '\t')
    {
        return Err(MeetingRefusal::ControlCharacters);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chat_texts_are_checked_by_bytes_not_characters() {
        assert_eq!(check_chat("hello\nthere\t!"), Ok(()));
        assert_eq!(check_chat("  \n"), Err(MeetingRefusal::Empty));
        assert_eq!(check_chat(&"a".repeat(2000)), Ok(()));
        assert!(matches!(
            check_chat(&"a".repeat(2001)),
            Err(MeetingRefusal::TooLong {
                bytes: 2001,
                max: 2000
            })
        ));
        // 1,000 two-byte characters fit; 1,001 do not.
        assert_eq!(check_chat(&"é".repeat(1000)), Ok(()));
        assert!(check_chat(&"é".repeat(1001)).is_err());
        assert_eq!(check_chat("a\u{7}"), Err(MeetingRefusal::ControlCharacters));
    }

    #[test]
    fn refusals_say_what_to_do() {
        let m = MeetingResult::refused(MeetingRefusal::NotModerator { act: "mute".into() });
        let MeetingResult::Refused { message, .. } = m else {
            panic!()
        };
        assert!(message.contains("--moderator-token"), "{message}");
        assert!(MeetingAct::End.moderators_only());
        assert!(!MeetingAct::Hand { up: true }.moderators_only());
        assert_eq!(MeetingAct::Mute { who: 3 }.target(), Some(3));
    }
}
