//! The zone's log, when several hosts serve one zone (docs/cluster.md,
//! "Shared objects"): a JetStream stream per zone that orders every host's
//! shared-object intents.
//!
//! A host puts its members' intents in the log, each with the actor as that
//! host saw it (where its drone stood, the reach of its arms); every host
//! reads the log from its start, in its one order, and applies each entry
//! to its own [`Room`] with the actor the entry names, so every host's room
//! goes through the same changes and a contested change (two people, one
//! chair) resolves the same everywhere. The host that put an entry in
//! answers its member once JetStream has stored the entry (the publish
//! ack) and the entry's turn in the log has come (its outcome): see
//! [`Ledger`]. Snapshots of the room, every so many entries, in a KV
//! bucket, bound the replay of a host that starts later.
//!
//! The plain parts are here with unit tests: the entry and snapshot
//! formats (postcard, bounded, checked), [`apply_entry`] and [`Ledger`].
//! The async parts ([`open`], [`start`]) are thin: the stream, the
//! catch-up replay, and the tasks between JetStream and the Zone.

mod checks;
mod entry;
mod ledger;

use std::time::Duration;

use actix::prelude::*;
use async_nats::jetstream;
use futures_util::StreamExt;
use tokio::sync::mpsc;
use world::AvatarId;
use world::objects::{Actor as RoomActor, Intent, Room};

use crate::cluster::error::ClusterError;
use crate::cluster::limits::MAX_BUS_BYTES;
pub use crate::cluster::log::checks::WorldId;
use crate::cluster::log::checks::{check_resume_window, check_world};
pub use crate::cluster::log::entry::apply_entry;
use crate::cluster::log::entry::{
    LogEntry, MAX_SNAPSHOT_BYTES, Snapshot, decode_entry, decode_snapshot, encode_entry,
    encode_snapshot,
};
pub use crate::cluster::log::ledger::{Answer, Ledger};
use crate::cluster::nats::kv_bucket;

/// The JetStream KV bucket holding each zone's latest room snapshot (key:
/// the zone's name).
pub const ROOMS_BUCKET: &str = "livingspace-rooms";

/// The JetStream object store holding each zone's latest room snapshot
/// (object: the zone's name), chunked, so a room of any size is kept.
pub const SNAPSHOTS_BUCKET: &str = "livingspace-snapshots";

/// How often, in log entries, the room is snapshotted by default.
pub const SNAPSHOT_EVERY: u64 = 200;

/// Longest a host waits for the log while catching up at start.
const CATCH_UP_WAIT: Duration = Duration::from_secs(30);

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
    Stored { n: u64, member: AvatarId, seq: u32 },
    /// JetStream did not ack entry `n`: it may be stored all the same.
    Unconfirmed {
        n: u64,
        member: AvatarId,
        seq: u32,
        reason: String,
    },
}

/// A member's intent for the log, encoded, with this run's number for it.
#[derive(Debug)]
struct ToLog {
    n: u64,
    msg_id: String,
    member: AvatarId,
    seq: u32,
    bytes: Vec<u8>,
}

/// How many times an unacked publish is sent again (with the same message
/// id, so JetStream stores it once) before it is left to the log.
const PUBLISH_TRIES: u32 = 3;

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
    tx: mpsc::UnboundedSender<ToLog>,
    snapshots: mpsc::UnboundedSender<(u64, Vec<u8>)>,
    /// The next entry's number in this run.
    next: std::sync::atomic::AtomicU64,
}

impl LogSide {
    /// Puts an intent in the log, with the actor as this host sees it;
    /// `false` once the log's task is gone (the host is shutting down).
    /// Its outcome is answered to the actor when it is one of this host's
    /// members still (a leaver's stand is answered to nobody).
    pub fn put(&self, actor: RoomActor, seq: u32, intent: Intent) -> bool {
        let entry = LogEntry {
            host: self.host_id.clone(),
            run: self.run,
            seq,
            actor,
            intent,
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
    /// room is snapshotted when the count is due, by the entry's host only
    /// (so one host writes each snapshot).
    pub fn maybe_snapshot(&self, stream_seq: u64, own: bool, room: &Room) {
        if own && self.snapshot_every > 0 && stream_seq.is_multiple_of(self.snapshot_every) {
            let bytes = encode_snapshot(&Snapshot {
                seq: stream_seq,
                room: room.clone(),
            });
            let _ = self.snapshots.send((stream_seq, bytes));
        }
    }
}

/// The log's subject and stream for `zone`.
fn names(zone: &str) -> (String, String) {
    (
        format!("livingspace.{zone}.log"),
        format!("LIVINGSPACE_LOG_{zone}"),
    )
}

/// The log opened and caught up with: the room as of `seq`, and the
/// consumer reading on from there.
pub struct Opened {
    pub room: Room,
    pub seq: u64,
    js: jetstream::Context,
    subject: String,
    zone: String,
    snapshots: jetstream::object_store::ObjectStore,
    stream: jetstream::stream::Stream,
    messages: jetstream::consumer::pull::Ordered,
}

impl std::fmt::Debug for Opened {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Opened").field("seq", &self.seq).finish()
    }
}

/// Opens the zone's log (made by the first host), loads the latest
/// snapshot (or starts from `base`, the world file's room) and replays the
/// entries after it up to the log's end as it stands now.
pub async fn open(
    client: &async_nats::Client,
    zone: &str,
    url: &str,
    base: Room,
    world: &WorldId,
    resume_window: Duration,
) -> Result<Opened, ClusterError> {
    let js = jetstream::new(client.clone());
    let js_err = |e: &dyn std::fmt::Display| ClusterError::jetstream(url, e);
    let (subject, stream_name) = names(zone);
    let stream = js
        .get_or_create_stream(jetstream::stream::Config {
            name: stream_name.clone(),
            description: Some(
                "livingspace: the zone's shared-object intents, in order".to_string(),
            ),
            subjects: vec![subject.clone()],
            storage: jetstream::stream::StorageType::File,
            max_message_size: i32::try_from(MAX_BUS_BYTES).unwrap_or(i32::MAX),
            ..Default::default()
        })
        .await
        .map_err(|e| js_err(&e))?;
    let rooms = kv_bucket(
        &js,
        ROOMS_BUCKET,
        "livingspace: each zone's world (and, before snapshots moved, its room)",
        url,
    )
    .await?;
    check_world(&rooms, zone, world, url).await?;
    check_resume_window(&rooms, zone, resume_window, url).await?;
    let snapshots = crate::cluster::nats::object_bucket(
        &js,
        SNAPSHOTS_BUCKET,
        "livingspace: each zone's latest room snapshot",
        url,
    )
    .await?;
    let state = stream.get_info().await.map_err(|e| js_err(&e))?.state;
    let (first, last) = (state.first_sequence, state.last_sequence);
    let (mut seq, mut room) = (0, base.clone());
    let latest = match read_snapshot(&snapshots, zone).await {
        Ok(Some(bytes)) => Ok(Some(bytes)),
        // A zone snapshotted by an older build: its room is in the KV.
        Ok(None) => rooms
            .get(zone)
            .await
            .map(|b| b.map(|b| b.to_vec()))
            .map_err(|e| e.to_string()),
        Err(e) => Err(e),
    };
    match latest {
        Ok(Some(bytes)) => match decode_snapshot(&bytes) {
            Ok(s) if s.seq <= last => (seq, room) = (s.seq, s.room),
            Ok(s) => tracing::warn!(
                snapshot = s.seq,
                last,
                "the room snapshot is newer than the zone's log (was the log's stream deleted?); replaying the log from its start"
            ),
            Err(e) => {
                tracing::warn!(error = %e, "room snapshot unreadable; replaying the log from its start")
            }
        },
        Ok(None) => {}
        Err(e) => {
            tracing::warn!(error = %e, "cannot read the room snapshot; replaying the log from its start")
        }
    }
    if seq < last && first > seq + 1 {
        return Err(js_err(&format!(
            "the zone's log begins at entry {first}, but the room it has a snapshot of is at entry {seq}: the entries between are gone, and this host cannot rebuild the room (restore the snapshot object '{zone}' in {SNAPSHOTS_BUCKET}, or start the zone afresh)"
        )));
    }
    let from = seq;
    let consumer = stream
        .create_consumer(jetstream::consumer::pull::OrderedConfig {
            deliver_policy: if seq == 0 {
                jetstream::consumer::DeliverPolicy::All
            } else {
                jetstream::consumer::DeliverPolicy::ByStartSequence {
                    start_sequence: seq + 1,
                }
            },
            ..Default::default()
        })
        .await
        .map_err(|e| js_err(&e))?;
    let mut messages = consumer.messages().await.map_err(|e| js_err(&e))?;
    while seq < last {
        let msg = match tokio::time::timeout(CATCH_UP_WAIT, messages.next()).await {
            Ok(Some(Ok(m))) => m,
            Ok(Some(Err(e))) => return Err(js_err(&e)),
            Ok(None) => return Err(js_err(&"the log's consumer ended")),
            Err(_) => {
                return Err(js_err(&format!(
                    "the log stopped at entry {seq} of {last} for {} s",
                    CATCH_UP_WAIT.as_secs()
                )));
            }
        };
        let stream_seq = msg.info().map_err(|e| js_err(&e))?.stream_sequence;
        match decode_entry(&msg.payload) {
            Ok(entry) => {
                let _ = apply_entry(&mut room, &entry);
            }
            Err(e) => tracing::warn!(stream_seq, error = %e, "log entry skipped"),
        }
        seq = stream_seq;
    }
    tracing::info!(
        from_snapshot = from,
        replayed = seq - from,
        "room caught up with the zone's log"
    );
    Ok(Opened {
        room,
        seq,
        js,
        subject,
        zone: zone.to_string(),
        snapshots,
        stream,
        messages,
    })
}

/// The Zone's side of an opened log, and what [`start`] needs.
pub fn split(
    opened: Opened,
    host_id: &str,
    run: u64,
    snapshot_every: u64,
    ack_timeout: Duration,
) -> (LogSide, LogTasks) {
    let (tx, rx) = mpsc::unbounded_channel();
    let (snap_tx, snap_rx) = mpsc::unbounded_channel::<(u64, Vec<u8>)>();
    (
        LogSide {
            host_id: host_id.to_string(),
            run,
            applied_seq: opened.seq,
            ledger: Ledger::default(),
            snapshot_every,
            tx,
            snapshots: snap_tx,
            next: std::sync::atomic::AtomicU64::new(0),
        },
        LogTasks {
            opened,
            rx,
            snap_rx,
            ack_timeout,
            snapshot_every,
        },
    )
}

/// The log's tasks, not yet running.
pub struct LogTasks {
    opened: Opened,
    rx: mpsc::UnboundedReceiver<ToLog>,
    snap_rx: mpsc::UnboundedReceiver<(u64, Vec<u8>)>,
    /// How long a publish's ack is waited for.
    ack_timeout: Duration,
    snapshot_every: u64,
}

impl LogTasks {
    /// Runs the three tasks: intents into the log (acks back to the Zone),
    /// the log into the Zone, snapshots into the KV bucket. They end when
    /// the Zone is gone.
    ///
    /// Messages go to the Zone with `send().await`, never `try_send`: the
    /// Zone's mailbox holds 16 before it pushes back, a burst of states or
    /// entries fills it, and a `try_send` that fails then would lose the
    /// entry (a reader that stopped on it left every later intent
    /// unanswered: the first attempt at this step hung so).
    pub fn start(self, zone: Recipient<FromLog>) {
        let LogTasks {
            opened,
            mut rx,
            mut snap_rx,
            ack_timeout,
            snapshot_every,
        } = self;
        let Opened {
            js,
            subject,
            zone: zone_name,
            snapshots,
            stream,
            mut messages,
            seq: caught_up,
            ..
        } = opened;
        let acks_to = zone.clone();
        tokio::spawn(async move {
            // Published in order, acks awaited in that order while the next
            // ones go out.
            let mut acks = futures_util::stream::FuturesOrdered::new();
            loop {
                tokio::select! {
                    next = rx.recv() => {
                        let Some(ToLog { n, msg_id, member, seq, bytes }) = next else { break };
                        let first = publish(&js, &subject, &msg_id, bytes.clone()).await;
                        let (js, subject) = (js.clone(), subject.clone());
                        acks.push_back(async move {
                            let mut ack = first;
                            let mut tries = 1;
                            let stored = loop {
                                let got = match ack {
                                    Ok(ack) => match tokio::time::timeout(ack_timeout, ack).await {
                                        Ok(Ok(a)) => Ok(a.sequence),
                                        Ok(Err(e)) => Err(e.to_string()),
                                        Err(_) => Err(format!("no ack within {ack_timeout:?}")),
                                    },
                                    Err(e) => Err(e),
                                };
                                if got.is_ok() || tries >= PUBLISH_TRIES {
                                    break got;
                                }
                                tries += 1;
                                ack = publish(&js, &subject, &msg_id, bytes.clone()).await;
                            };
                            (n, member, seq, stored)
                        });
                    }
                    Some((n, member, seq, stored)) = acks.next(), if !acks.is_empty() => {
                        let msg = match stored {
                            Ok(_) => FromLog::Stored { n, member, seq },
                            Err(reason) => {
                                tracing::warn!(%reason, "the zone's log did not ack an intent; its entry answers it if it was stored");
                                FromLog::Unconfirmed { n, member, seq, reason }
                            }
                        };
                        if acks_to.send(msg).await.is_err() {
                            break;
                        }
                    }
                }
            }
        });
        tokio::spawn(async move {
            // The last entry this host has read: a later one that does not
            // follow it means entries were trimmed (a snapshot interval
            // behind) before this host read them.
            let mut read_to = caught_up;
            while let Some(msg) = messages.next().await {
                let msg = match msg {
                    Ok(m) => m,
                    Err(e) => {
                        tracing::warn!(error = %e, "reading the zone's log");
                        continue;
                    }
                };
                let stream_seq = match msg.info() {
                    Ok(i) => i.stream_sequence,
                    Err(e) => {
                        tracing::warn!(error = %e, "a log message without its sequence");
                        continue;
                    }
                };
                if stream_seq > read_to + 1 {
                    tracing::error!(
                        missing_from = read_to + 1,
                        missing_to = stream_seq - 1,
                        "entries of the zone's log were trimmed before this host read them, so its room may differ from the other hosts': restart this host (it loads the latest snapshot)"
                    );
                }
                read_to = read_to.max(stream_seq);
                let entry = match decode_entry(&msg.payload) {
                    Ok(entry) => entry,
                    Err(e) => {
                        // Every host skips it alike, so rooms stay alike.
                        tracing::warn!(stream_seq, error = %e, "log entry skipped");
                        continue;
                    }
                };
                let msg_id = msg
                    .headers
                    .as_ref()
                    .and_then(|h| h.get(async_nats::header::NATS_MESSAGE_ID))
                    .map(|v| v.as_str().to_string());
                if zone
                    .send(FromLog::Entry {
                        stream_seq,
                        entry,
                        msg_id,
                    })
                    .await
                    .is_err()
                {
                    break;
                }
            }
            tracing::debug!("the zone's log reader ended");
        });
        tokio::spawn(async move {
            while let Some((seq, bytes)) = snap_rx.recv().await {
                let mut reader = bytes.as_slice();
                if let Err(e) = snapshots.put(zone_name.as_str(), &mut reader).await {
                    tracing::warn!(error = %e, "cannot keep a room snapshot (later hosts replay more of the log)");
                    continue;
                }
                // Entries up to the snapshot before this one are no longer
                // needed by anyone: a host starting now loads this one, and
                // a running host is never a whole snapshot interval behind.
                let keep_from = trim_point(seq, snapshot_every);
                if keep_from > 1 {
                    match stream.purge().sequence(keep_from).await {
                        Ok(p) => tracing::info!(
                            snapshot = seq,
                            below = keep_from,
                            purged = p.purged,
                            "trimmed the zone's log"
                        ),
                        Err(e) => tracing::warn!(error = %e, "cannot trim the zone's log"),
                    }
                }
            }
        });
    }
}

/// The first entry to keep once the room is snapshotted at `seq`: those of
/// the last snapshot interval before it stay, for a host still reading
/// them.
#[must_use]
pub fn trim_point(seq: u64, every: u64) -> u64 {
    seq.saturating_sub(every) + 1
}

/// The zone's latest snapshot from the object store, bounded.
async fn read_snapshot(
    store: &jetstream::object_store::ObjectStore,
    zone: &str,
) -> Result<Option<Vec<u8>>, String> {
    use jetstream::object_store::InfoErrorKind;
    use tokio::io::AsyncReadExt;
    match store.info(zone).await {
        Ok(i) if i.deleted => return Ok(None),
        Ok(i) if i.size > MAX_SNAPSHOT_BYTES => {
            return Err(format!(
                "a snapshot of {} bytes, over the limit of {MAX_SNAPSHOT_BYTES}",
                i.size
            ));
        }
        Ok(_) => {}
        Err(e) if e.kind() == InfoErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(e.to_string()),
    }
    let object = store.get(zone).await.map_err(|e| e.to_string())?;
    let mut bytes = Vec::new();
    object
        .take(u64::try_from(MAX_SNAPSHOT_BYTES).unwrap_or(u64::MAX) + 1)
        .read_to_end(&mut bytes)
        .await
        .map_err(|e| e.to_string())?;
    Ok(Some(bytes))
}

/// Publishes one entry under its message id; answers with the ack to await.
async fn publish(
    js: &jetstream::Context,
    subject: &str,
    msg_id: &str,
    bytes: Vec<u8>,
) -> Result<jetstream::context::PublishAckFuture, String> {
    js.send_publish(
        subject.to_string(),
        jetstream::message::PublishMessage::build()
            .payload(bytes.into())
            .message_id(msg_id),
    )
    .await
    .map_err(|e| e.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_log_keeps_the_last_interval_behind_a_snapshot() {
        assert_eq!(trim_point(80, 10), 71);
        assert_eq!(trim_point(200, 200), 1, "the first snapshot trims nothing");
        assert_eq!(trim_point(5, 10), 1);
    }
}
