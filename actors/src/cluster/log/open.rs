//! Opening the zone's log at start ([`open`]): its JetStream stream (made
//! by the zone's first host), the start-up checks, the latest room snapshot
//! (from the object store, or the KV record of an older build) and the
//! replay of the entries after it, up to the log's end as it stands (room
//! entries applied here, the meeting's handed on to the Zone).
//! Touches JetStream, the checks and the plain entry code; the running
//! tasks are `tasks`'.

use std::time::Duration;

use async_nats::jetstream;
use futures_util::StreamExt;
use world::objects::Room;

use crate::cluster::error::ClusterError;
use crate::cluster::limits::MAX_BUS_BYTES;
use crate::cluster::log::checks::{WorldId, check_resume_window, check_world};
use crate::cluster::log::entry::{
    LogEntry, Logged, MAX_SNAPSHOT_BYTES, MeetingSnapshot, apply_entry, decode_entry,
    decode_snapshot,
};
use crate::cluster::nats::kv_bucket;

/// The JetStream KV bucket holding each zone's latest room snapshot (key:
/// the zone's name).
pub const ROOMS_BUCKET: &str = "livingspace-rooms";

/// The JetStream object store holding each zone's latest room snapshot
/// (object: the zone's name), chunked, so a room of any size is kept.
pub const SNAPSHOTS_BUCKET: &str = "livingspace-snapshots";

/// Longest a host waits for the log while catching up at start.
const CATCH_UP_WAIT: Duration = Duration::from_secs(30);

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
    /// The meeting as of the snapshot, and the meeting entries after it
    /// (with their stream sequences), for the Zone to apply in order.
    pub meeting: MeetingSnapshot,
    pub meeting_entries: Vec<(u64, LogEntry)>,
    pub(super) js: jetstream::Context,
    pub(super) subject: String,
    pub(super) zone: String,
    pub(super) snapshots: jetstream::object_store::ObjectStore,
    pub(super) stream: jetstream::stream::Stream,
    pub(super) messages: jetstream::consumer::pull::Ordered,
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
    let mut meeting = MeetingSnapshot::default();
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
            Ok(s) if s.seq <= last => (seq, room, meeting) = (s.seq, s.room, s.meeting),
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
    let mut meeting_entries = Vec::new();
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
            Ok(entry) => match &entry.act {
                Logged::Room(intent) => {
                    let _ = apply_entry(&mut room, &entry.actor, intent);
                }
                Logged::Meeting(_) => meeting_entries.push((stream_seq, entry)),
            },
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
        meeting,
        meeting_entries,
        js,
        subject,
        zone: zone.to_string(),
        snapshots,
        stream,
        messages,
    })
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
