//! The entries and snapshots of the zone's log, as plain code: their
//! formats (postcard, the log's format number first, bounded and checked
//! when decoded) and what every host does with a room entry, in the log's
//! order ([`apply_entry`]). An entry is a room intent or a meeting act
//! ([`Logged`]); a snapshot holds the room and the meeting's shared state
//! ([`MeetingSnapshot`]: the kept chat, hands, floor, lock, moderators,
//! mutes, removals). Touches the room, the wire's meeting types and the
//! cluster's errors and limits; no JetStream, no actors.

use serde::{Deserialize, Serialize};
use world::objects::{Actor as RoomActor, Applied, Intent, Refusal, Room};

use crate::cluster::error::ClusterError;
use crate::cluster::limits::{LOG_FORMAT, MAX_BUS_BYTES};

/// Largest snapshot read, bytes (a room of many drawn slides).
pub const MAX_SNAPSHOT_BYTES: usize = 64 << 20;

/// One entry of the zone's log: a member's intent, as its host put it in.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LogEntry {
    /// The host that put it in (it answers the member).
    pub host: String,
    /// That host's run: the id block it reserved at start, which no other
    /// run of any host shares, so a restarted host of the same name does
    /// not take its predecessor's entries for its own.
    pub run: u64,
    /// The member's own number for the intent (its outcome carries it).
    pub seq: u32,
    /// Who acts, from where, as the member's host saw it: every host
    /// applies the entry with this actor.
    pub actor: RoomActor,
    pub act: Logged,
}

/// What an entry asks: a change to the room, or to the meeting.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Logged {
    Room(Intent),
    Meeting(MeetingEntry),
}

/// A meeting act in the zone's log, with what every host needs to apply
/// it alike: the names its host knew them by, and when it took it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum MeetingEntry {
    /// A member's act (chat, a hand, a moderator's act).
    Act {
        act: net::MeetingAct,
        /// The actor's name.
        name: String,
        /// The name of the member it is done to, if any.
        target: Option<String>,
        /// Milliseconds since the Unix epoch, on the actor's host.
        time_ms: u64,
    },
    /// The actor came in with the moderator token.
    Moderator,
    /// The actor left the zone for good: out of the meeting's hands, floor,
    /// moderators and mutes at this turn on every host, so an act after it
    /// (a `next`) finds the same lists everywhere.
    Left,
}

/// The meeting's shared state, as of a snapshot's entry.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct MeetingSnapshot {
    /// The room's kept chat and the private messages among it, in order
    /// (numbered by their entries in the log).
    pub chat: Vec<net::ChatMessage>,
    pub hands: Vec<world::AvatarId>,
    pub floor: Option<world::AvatarId>,
    pub moderators: Vec<world::AvatarId>,
    pub muted: Vec<world::AvatarId>,
    /// Members with their own microphone off.
    pub self_muted: Vec<world::AvatarId>,
    pub locked: bool,
    pub ended: bool,
    /// Removed members' names (lower case), with the reason.
    pub removed_names: Vec<(String, String)>,
    /// Removed members.
    pub removed_ids: Vec<world::AvatarId>,
}

/// The room and the meeting after the log's entries up to `seq` (a stream
/// sequence).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Snapshot {
    pub seq: u64,
    pub room: Room,
    pub meeting: MeetingSnapshot,
}

/// Encodes a log entry (its format first).
#[must_use]
pub fn encode_entry(entry: &LogEntry) -> Vec<u8> {
    // Serializing these types into a Vec cannot fail.
    postcard::to_allocvec(&(LOG_FORMAT, entry)).unwrap_or_default()
}

/// Decodes a log entry, bounding its size and refusing a non-finite actor.
/// (The intent's own values are the room's to judge, as a member's are.)
pub fn decode_entry(bytes: &[u8]) -> Result<LogEntry, ClusterError> {
    let rest = check_format(bytes, MAX_BUS_BYTES)?;
    let entry: LogEntry =
        postcard::from_bytes(rest).map_err(|e| ClusterError::Malformed(e.to_string()))?;
    let a = &entry.actor;
    let finite = a.pos_world.is_finite()
        && [a.heading, a.shoulder_height, a.shoulder_width, a.reach_m]
            .iter()
            .all(|v| v.is_finite());
    if !finite {
        return Err(ClusterError::BadValue {
            host: entry.host,
            reason: "a non-finite number in a log entry's actor".to_string(),
        });
    }
    if let Logged::Meeting(MeetingEntry::Act {
        act: net::MeetingAct::Say { text } | net::MeetingAct::Tell { text, .. },
        ..
    }) = &entry.act
        && let Err(e) = net::meeting::check_chat(text)
    {
        return Err(ClusterError::BadValue {
            host: entry.host,
            reason: format!("a chat message: {e}"),
        });
    }
    Ok(entry)
}

/// Encodes a room snapshot (its format first).
#[must_use]
pub fn encode_snapshot(snapshot: &Snapshot) -> Vec<u8> {
    postcard::to_allocvec(&(LOG_FORMAT, snapshot)).unwrap_or_default()
}

pub fn decode_snapshot(bytes: &[u8]) -> Result<Snapshot, ClusterError> {
    let rest = check_format(bytes, MAX_SNAPSHOT_BYTES)?;
    postcard::from_bytes(rest).map_err(|e| ClusterError::Malformed(e.to_string()))
}

fn check_format(bytes: &[u8], max: usize) -> Result<&[u8], ClusterError> {
    if bytes.len() > max {
        return Err(ClusterError::TooLarge(bytes.len()));
    }
    let (format, rest): (u16, &[u8]) =
        postcard::take_from_bytes(bytes).map_err(|e| ClusterError::Malformed(e.to_string()))?;
    if format != LOG_FORMAT {
        return Err(ClusterError::LogFormat { theirs: format });
    }
    Ok(rest)
}

/// What every host does with every room entry (`actor`'s `intent`), in
/// the log's order. Gestures (`express`) do not go through the log; one
/// found there is refused, the same way everywhere.
pub fn apply_entry(
    room: &mut Room,
    actor: &RoomActor,
    intent: &Intent,
) -> Result<Applied, Refusal> {
    if matches!(intent, Intent::Express { .. }) {
        return Err(Refusal::HostFailure(
            "gestures do not go through the zone's log".to_string(),
        ));
    }
    room.apply(actor, intent)
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::{Vec2, Vec3};
    use world::AvatarId;

    fn entry(id: AvatarId, seq: u32, intent: Intent) -> LogEntry {
        LogEntry {
            host: "h1".into(),
            run: 3,
            seq,
            actor: RoomActor::average(id, Vec3::new(0.0, 0.0, 1.0), 0.0),
            act: Logged::Room(intent),
        }
    }

    fn room_entry(room: &mut Room, e: &LogEntry) -> Result<Applied, Refusal> {
        let Logged::Room(intent) = &e.act else {
            panic!("not a room entry: {e:?}");
        };
        apply_entry(room, &e.actor, intent)
    }

    fn stroke(y: f32) -> Intent {
        Intent::Stroke {
            board: "board".into(),
            points: vec![Vec2::new(0.1, y), Vec2::new(0.9, y)],
            colour: [0, 0, 255],
            width: 0.01,
        }
    }

    #[test]
    fn entries_and_snapshots_round_trip_and_bad_ones_are_named() {
        let e = entry(5, 9, stroke(0.5));
        assert_eq!(decode_entry(&encode_entry(&e)).unwrap(), e);
        let s = Snapshot {
            seq: 40,
            room: world::scene::conference_room(),
            meeting: MeetingSnapshot {
                hands: vec![3, 1],
                locked: true,
                moderators: vec![2],
                self_muted: vec![3],
                removed_names: vec![("eve".into(), "removed by ada".into())],
                removed_ids: vec![4],
                ..MeetingSnapshot::default()
            },
        };
        assert_eq!(decode_snapshot(&encode_snapshot(&s)).unwrap(), s);
        let said = LogEntry {
            act: Logged::Meeting(MeetingEntry::Act {
                act: net::MeetingAct::Tell {
                    to: 2,
                    text: "hi".into(),
                },
                name: "ada".into(),
                target: Some("bob".into()),
                time_ms: 7,
            }),
            ..e.clone()
        };
        assert_eq!(decode_entry(&encode_entry(&said)).unwrap(), said);
        // A chat message as the wire's rules have it.
        let mut long = said.clone();
        if let Logged::Meeting(MeetingEntry::Act { act, .. }) = &mut long.act {
            *act = net::MeetingAct::Say {
                text: "x".repeat(2001),
            };
        }
        assert!(matches!(
            decode_entry(&encode_entry(&long)),
            Err(ClusterError::BadValue { .. })
        ));
        let mut bad = e.clone();
        bad.actor.pos_world.x = f32::NAN;
        assert!(matches!(
            decode_entry(&encode_entry(&bad)),
            Err(ClusterError::BadValue { .. })
        ));
        let other = postcard::to_allocvec(&(LOG_FORMAT + 1, &e)).unwrap();
        let err = decode_entry(&other).unwrap_err();
        assert!(
            matches!(err, ClusterError::LogFormat { theirs } if theirs == LOG_FORMAT + 1),
            "{err}"
        );
        assert!(
            err.to_string().contains("matching livingspace builds"),
            "{err}"
        );
        assert!(matches!(
            decode_entry(&[u8::try_from(LOG_FORMAT).unwrap()]),
            Err(ClusterError::Malformed(_))
        ));
        assert!(matches!(
            decode_entry(&vec![0; MAX_BUS_BYTES + 1]),
            Err(ClusterError::TooLarge(_))
        ));
    }

    #[test]
    fn one_log_applied_on_two_rooms_leaves_them_alike_and_seats_one_sitter() {
        let base = world::scene::conference_room();
        let chair = base.chairs["chair2"].position;
        let near = |id| {
            let mut e = entry(
                id,
                1,
                Intent::Sit {
                    chair: Some("chair2".into()),
                },
            );
            e.actor.pos_world = chair + Vec3::Z * 0.6;
            e
        };
        let log = [
            entry(1, 1, stroke(0.2)),
            near(1),
            near(2),
            entry(2, 2, stroke(0.4)),
            entry(1, 3, Intent::Stand),
            entry(2, 3, stroke(0.6)),
        ];
        let (mut a, mut b) = (base.clone(), base);
        let ra: Vec<bool> = log.iter().map(|e| room_entry(&mut a, e).is_ok()).collect();
        let rb: Vec<bool> = log.iter().map(|e| room_entry(&mut b, e).is_ok()).collect();
        assert_eq!(a, b);
        assert_eq!(ra, rb);
        // The first sitter in the log's order has the chair; the second is
        // refused on both.
        assert_eq!(ra, [true, true, false, true, true, true]);
        assert_eq!(a.seat_of(1), None);
        assert_eq!(a.boards["board"].strokes[0].len(), 3);
        // A gesture found in the log changes nothing anywhere.
        let wave = entry(
            1,
            4,
            Intent::Express {
                gesture: world::objects::Expression::Wave,
            },
        );
        assert!(room_entry(&mut a, &wave).is_err());
        assert_eq!(a, b);
    }
}
