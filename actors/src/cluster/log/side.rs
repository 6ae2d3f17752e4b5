//! The Zone's side of the zone's log, and the messages between the Zone and
//! the log's tasks: [`LogSide`] (what the Zone holds: it puts its members'
//! intents in, numbered, tells this run's entries from the others', and
//! hands a due snapshot on), [`FromLog`] (from the tasks to the Zone) and
//! `ToLog` (from the Zone to the publishing task). Touches the entry
//! formats and the ledger; reaches the tasks through channels only.

use actix::prelude::*;
use tokio::sync::mpsc;
use world::AvatarId;
use world::objects::{Actor as RoomActor, Room};

use crate::cluster::log::entry::{
    LogEntry, Logged, MeetingSnapshot, Snapshot, encode_entry, encode_snapshot,
};
use crate::cluster::log::ledger::{Ledger, Ticket};

/// How often, in log entries, the room is snapshotted by default.
pub const SNAPSHOT_EVERY: u64 = 200;

/// What the log tells the Zone.
#[derive(Message, Debug)]
#[rtype(result = "()")]
pub enum FromLog {
    /// The next entry, in the log's order, with its message id.
    Entry {
        stream_seq: u64,
        entry: LogEntry,
        msg_id: Option<String>,
    },
    /// JetStream stored this run's entry `n` (this member's intent).
    Stored {
        n: u64,
        member: AvatarId,
        seq: Ticket,
    },
    /// JetStream did not ack entry `n`: it may be stored all the same.
    Unconfirmed {
        n: u64,
        member: AvatarId,
        seq: Ticket,
        reason: String,
    },
    /// Entry `n` was not sent: the NATS server cannot be reached now. The
    /// intent is refused (nothing changed), to be tried again.
    Unreachable {
        n: u64,
        member: AvatarId,
        seq: Ticket,
        reason: String,
    },
}

/// A member's intent for the log, encoded, with this run's number for it.
#[derive(Debug)]
pub(super) struct ToLog {
    pub(super) n: u64,
    pub(super) msg_id: String,
    pub(super) member: AvatarId,
    pub(super) seq: Ticket,
    pub(super) bytes: Vec<u8>,
}

/// The Zone's side of the log.
#[derive(Debug)]
pub struct LogSide {
    pub host_id: String,
    /// This run's id block (see [`LogEntry::run`]).
    pub run: u64,
    /// The stream sequence of the last entry applied to the room.
    pub applied_seq: u64,
    pub ledger: Ledger,
    /// Snapshot the room after every this many entries.
    pub snapshot_every: u64,
    pub(super) tx: mpsc::UnboundedSender<ToLog>,
    pub(super) snapshots: mpsc::UnboundedSender<(u64, Vec<u8>)>,
    /// The next entry's number in this run.
    pub(super) next: std::sync::atomic::AtomicU64,
    /// The meeting as the log had it at start, for the Zone to take once:
    /// the snapshot's, and the meeting entries replayed after it.
    pub meeting_at_start: Option<(MeetingSnapshot, Vec<(u64, LogEntry)>)>,
}

impl LogSide {
    /// Puts an intent in the log, with the actor as this host sees it;
    /// `false` once the log's task is gone (the host is shutting down).
    /// Its outcome is answered to the actor when it is one of this host's
    /// members still (a leaver's stand is answered to nobody).
    pub fn put(&self, actor: RoomActor, seq: Ticket, act: Logged) -> bool {
        let entry = LogEntry {
            host: self.host_id.clone(),
            run: self.run,
            seq: match seq {
                Ticket::Intent(s) | Ticket::Meeting(s) => s,
                Ticket::Own => 0,
            },
            actor,
            act,
        };
        let n = self.next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        self.tx
            .send(ToLog {
                n,
                msg_id: self.msg_id(n),
                member: actor.id,
                seq,
                bytes: encode_entry(&entry),
            })
            .is_ok()
    }

    /// Puts a member's room intent in the log ([`LogSide::put`]).
    pub fn put_intent(&self, actor: RoomActor, seq: u32, intent: world::objects::Intent) -> bool {
        self.put(actor, Ticket::Intent(seq), Logged::Room(intent))
    }

    /// The message id of this run's entry `n`: unique in the zone, so that
    /// JetStream stores a publish sent again once.
    fn msg_id(&self, n: u64) -> String {
        format!("{}.{}.{n}", self.host_id, self.run)
    }

    /// This run's number for an entry, from its message id; `None` for
    /// another host's or run's.
    #[must_use]
    pub fn own_number(&self, entry: &LogEntry, msg_id: Option<&str>) -> Option<u64> {
        if !self.ours(entry) {
            return None;
        }
        let prefix = format!("{}.{}.", self.host_id, self.run);
        msg_id?.strip_prefix(prefix.as_str())?.parse().ok()
    }

    /// Is this entry one this run of this host put in for a member?
    #[must_use]
    pub fn ours(&self, entry: &LogEntry) -> bool {
        entry.host == self.host_id && entry.run == self.run
    }

    /// After applying entry `stream_seq` (`own`: this run put it in): the
    /// room and the meeting (made by `meeting`, only then) are snapshotted
    /// when the count is due, by the entry's host only (so one host writes
    /// each snapshot).
    pub fn maybe_snapshot(
        &self,
        stream_seq: u64,
        own: bool,
        room: &Room,
        meeting: impl FnOnce() -> MeetingSnapshot,
    ) {
        if own && self.snapshot_every > 0 && stream_seq.is_multiple_of(self.snapshot_every) {
            let bytes = encode_snapshot(&Snapshot {
                seq: stream_seq,
                room: room.clone(),
                meeting: meeting(),
            });
            let _ = self.snapshots.send((stream_seq, bytes));
        }
    }
}
