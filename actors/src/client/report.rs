//! The `join --report` schema (docs/report.md) and the tally behind it:
//! what the Client actor and the acts record as they go, shared with the
//! handle so a report can be read at any time. Plain data; imports
//! nothing else of the crate.

use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};
use std::time::Instant;

use audio::phone::PhoneStats;
use net::LeaveReason;
use serde::Serialize;
use world::AvatarId;
use world::objects::Room;

/// What one participant saw of another.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct PeerReport {
    pub id: AvatarId,
    pub name: String,
    pub updates_received: u64,
    /// Last known root position `[x, y, z]`, metres; `null` before any state.
    pub last_position: Option<[f32; 3]>,
    /// Still in the zone when the report was taken.
    pub present: bool,
    /// Why it left, when it did.
    pub left: Option<LeaveReason>,
    /// Content hash of the avatar it wears (`GET /avatars/HASH`); `null`
    /// for the host's default avatar.
    pub avatar: Option<String>,
}

impl PeerReport {
    /// A member as first seen (in the welcome, or joining later).
    pub(crate) fn seen(m: &net::Member) -> Self {
        Self {
            id: m.id,
            name: m.name.clone(),
            updates_received: 0,
            last_position: m.state.map(|s| s.pos_world.to_array()),
            present: true,
            left: None,
            avatar: m.avatar.clone(),
        }
    }
}

/// The report `join --report FILE` writes (docs/report.md).
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Report {
    pub id: AvatarId,
    pub name: String,
    pub host: String,
    pub protocol: u16,
    pub duration_s: f64,
    pub updates_sent: u64,
    /// Updates sent per second of connection (dead reckoning's figure).
    pub updates_per_s: f64,
    pub updates_received: u64,
    pub bytes_sent: u64,
    pub bytes_received: u64,
    pub peers: Vec<PeerReport>,
    pub errors: Vec<String>,
    /// Why the connection ended (`null` while it is open).
    pub closed: Option<String>,
    /// How far the host's drone of this avatar was from the truth, from
    /// the host's echoes (`null` before the first).
    pub drone_error: Option<DroneErrorReport>,
    /// Every intent sent, with what became of it.
    pub actions: Vec<ActionReport>,
    /// Every gesture seen (by anyone, this member included): who did what
    /// to which object.
    pub gestures_seen: Vec<GestureSeen>,
    /// Every change to a shared object seen (gestures aside), in order.
    pub changes_seen: Vec<ChangeSeen>,
    /// Each slideboard as this member last saw it.
    pub boards: BTreeMap<String, BoardReport>,
    pub voice: VoiceReport,
    /// Times the connection dropped and came back.
    pub reconnects: u64,
    /// Every chat message sent, with what became of it.
    pub chat_sent: Vec<ChatSent>,
    /// Every chat message received (the room's kept ones after a welcome
    /// first), in the order they came.
    pub chat_received: Vec<ChatSeen>,
    /// Every other meeting act sent (hands, moderation, one's own mix),
    /// with what became of it.
    pub meeting_acts: Vec<MeetingActReport>,
    /// The meeting as last told (hands, floor, moderators, mutes, lock).
    pub meeting: net::MeetingState,
    /// This member's own mix as the host keeps it.
    pub mix: net::MixSettings,
    /// The acoustic place this member stands in (its id), `null` in none.
    pub place: Option<String>,
    /// Each place it came into, in order (`null`: out of every place),
    /// with the seconds since it joined.
    pub places_entered: Vec<PlaceEntered>,
}

/// A move into an acoustic place (or out of all of them).
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct PlaceEntered {
    pub at_s: f64,
    pub place: Option<String>,
}

/// A chat message sent.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct ChatSent {
    pub t_s: f64,
    /// The member it was for; `null` for the room.
    pub to: Option<AvatarId>,
    pub text: String,
    /// `done`, `refused` or `unanswered`.
    pub result: String,
    /// The host's number for it, once stored.
    pub seq: Option<u64>,
    pub reason: Option<String>,
}

/// A chat message received.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct ChatSeen {
    pub t_s: f64,
    pub seq: u64,
    pub from: AvatarId,
    pub name: String,
    /// `null` for the room; this member's id for a private message to it
    /// (or the other's, for one it sent).
    pub to: Option<AvatarId>,
    pub text: String,
}

/// A meeting act other than chat, sent.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct MeetingActReport {
    pub t_s: f64,
    /// The act, as JSON.
    pub act: serde_json::Value,
    /// `done`, `refused` or `unanswered`.
    pub result: String,
    pub reason: Option<String>,
}

/// The host's drone of this avatar against where the pilot really was.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct DroneErrorReport {
    pub echoes: u64,
    pub pos_p95_m: f32,
    pub pos_max_m: f32,
    pub heading_p95_deg: f32,
    pub heading_max_deg: f32,
}

fn p95(xs: &[f32]) -> f32 {
    let mut v = xs.to_vec();
    v.sort_by(f32::total_cmp);
    v.get(((v.len().saturating_sub(1)) as f32 * 0.95).round() as usize)
        .copied()
        .unwrap_or(0.0)
}

/// The `voice` object of the report (docs/report.md).
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct VoiceReport {
    /// The `--mic` source, `null` when silent.
    pub mic: Option<String>,
    /// The `--speaker` sink, `null` when none.
    pub speaker: Option<String>,
    /// The phone's counters, as fields of this object.
    #[serde(flatten)]
    pub stats: PhoneStats,
    /// Who the host mixed into what we heard, by share (from the host's
    /// per-listener mix metadata), loudest first.
    pub speakers: Vec<SpeakerShare>,
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct SpeakerShare {
    pub id: AvatarId,
    /// The speaker's name, when we know it.
    pub name: Option<String>,
    /// Mean share of the mix's energy, 0–1.
    pub share: f64,
    /// The acoustic place it stood in by its latest state, `null` in none.
    pub place: Option<String>,
}

#[derive(Debug)]
pub(crate) struct Tally {
    pub(crate) started: Instant,
    pub(crate) report: Report,
    /// The room as this member sees it: the welcome's, with every change
    /// since applied in the zone's order.
    pub(crate) room: world::objects::Room,
    pub(crate) peers: BTreeMap<AvatarId, PeerReport>,
    /// (position m, heading °) errors of the host's drone, per echo.
    pub(crate) drone_errors: Vec<(f32, f32)>,
}

pub(crate) type Shared = Arc<Mutex<Tally>>;

pub(crate) fn tally(shared: &Shared) -> std::sync::MutexGuard<'_, Tally> {
    // A panic while holding this lock cannot leave the counters
    // inconsistent in a way worth refusing to report, so take it anyway.
    shared
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

pub(crate) fn snapshot(shared: &Shared) -> Report {
    let t = tally(shared);
    let mut r = t.report.clone();
    if r.closed.is_none() {
        r.duration_s = t.started.elapsed().as_secs_f64();
    }
    r.peers = t.peers.values().cloned().collect();
    r.boards = boards(&t.room);
    r.updates_per_s = r.updates_sent as f64 / r.duration_s.max(1e-9);
    if !t.drone_errors.is_empty() {
        let pos: Vec<f32> = t.drone_errors.iter().map(|e| e.0).collect();
        let head: Vec<f32> = t.drone_errors.iter().map(|e| e.1).collect();
        r.drone_error = Some(DroneErrorReport {
            echoes: pos.len() as u64,
            pos_p95_m: p95(&pos),
            pos_max_m: pos.iter().copied().fold(0.0, f32::max),
            heading_p95_deg: p95(&head),
            heading_max_deg: head.iter().copied().fold(0.0, f32::max),
        });
    }
    r
}

/// One intent sent and what became of it.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct ActionReport {
    /// Seconds since joining.
    pub t_s: f64,
    /// The intent, as JSON.
    pub intent: serde_json::Value,
    /// `applied`, `refused`, or `unanswered` (the connection ended first,
    /// or no outcome came within the client's act timeout: `reason` says).
    pub result: String,
    pub object: Option<String>,
    pub version: Option<u64>,
    pub reason: Option<String>,
}

/// A gesture someone's avatar played.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct GestureSeen {
    pub t_s: f64,
    pub who: u64,
    pub object: String,
    /// `press`, `point`, `sit`, `stand`, `wave`, `nod`, `look`.
    pub gesture: String,
    pub version: u64,
}

/// A change to a shared object, in the order it reached the member (the
/// zone's order): who made it, to which object, the object's version
/// after it.
#[derive(Debug, Clone, Serialize, PartialEq, Eq)]
pub struct ChangeSeen {
    pub who: u64,
    pub object: String,
    pub version: u64,
}

/// A slideboard as a member last saw it.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct BoardReport {
    pub slide: u32,
    /// Strokes on the slide shown.
    pub strokes: u32,
    pub version: u64,
}

pub(crate) fn boards(room: &Room) -> BTreeMap<String, BoardReport> {
    room.boards
        .iter()
        .map(|(id, b)| {
            (
                id.clone(),
                BoardReport {
                    slide: b.current as u32,
                    strokes: b.strokes.get(b.current).map_or(0, Vec::len) as u32,
                    version: room.versions.get(id).copied().unwrap_or(0),
                },
            )
        })
        .collect()
}
