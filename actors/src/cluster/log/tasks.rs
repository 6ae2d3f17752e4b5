//! The zone's log while the host runs: [`split`] parts an opened log into
//! the Zone's side ([`LogSide`]) and [`LogTasks`], whose three tasks carry
//! this host's intents into the log (acks back to the Zone), the log's
//! entries to the Zone, and room snapshots into the object store, trimming
//! the log behind them. Touches JetStream, and the Zone only through its
//! `Recipient<FromLog>`.

use std::time::Duration;

use actix::prelude::*;
use async_nats::jetstream;
use futures_util::StreamExt;
use tokio::sync::mpsc;

use crate::cluster::log::entry::decode_entry;
use crate::cluster::log::ledger::Ledger;
use crate::cluster::log::open::Opened;
use crate::cluster::log::side::{FromLog, LogSide, ToLog};

/// How many times an unacked publish is sent again (with the same message
/// id, so JetStream stores it once) before it is left to the log.
const PUBLISH_TRIES: u32 = 3;

/// The Zone's side of an opened log, and what [`LogTasks::start`] needs.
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
            meeting_at_start: Some((opened.meeting.clone(), opened.meeting_entries.clone())),
        },
        LogTasks {
            opened,
            rx,
            snap_rx,
            ack_timeout,
            snapshot_every,
            lag: None,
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
    /// Where each entry's lag is counted: its publication in JetStream to
    /// this host reading it, seconds.
    pub lag: Option<prometheus::Histogram>,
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
            lag,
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
        let reader_stream = stream.clone();
        let nats = js.client();
        tokio::spawn(async move {
            // Published in order, acks awaited in that order while the next
            // ones go out.
            let mut acks = futures_util::stream::FuturesOrdered::new();
            loop {
                tokio::select! {
                    next = rx.recv() => {
                        let Some(ToLog { n, msg_id, member, seq, bytes }) = next else { break };
                        // The server gone (restarting, unreachable): not
                        // queued for whenever it is back, but refused now,
                        // so the member knows nothing changed.
                        let state = js.client().connection_state();
                        if state != async_nats::connection::State::Connected {
                            let reason = format!("the NATS server is {state}");
                            if acks_to.send(FromLog::Unreachable { n, member, seq, reason }).await.is_err() {
                                break;
                            }
                            continue;
                        }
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
            // A NATS server restarted has forgotten this reader's consumer;
            // it would notice only at its next missed heartbeat (15 s or
            // more), so a reconnection starts a new one at once.
            let mut was_connected = true;
            let mut watch = tokio::time::interval(REOPEN_WAIT);
            loop {
                let next = tokio::select! {
                    m = messages.next() => m,
                    _ = watch.tick() => {
                        let connected =
                            nats.connection_state() == async_nats::connection::State::Connected;
                        if connected && !was_connected {
                            match reader(&reader_stream, read_to).await {
                                Ok(m) => {
                                    tracing::info!(from = read_to + 1, "back on the bus: reading the zone's log again");
                                    messages = m;
                                }
                                // Not yet: the next tick tries again.
                                Err(e) => {
                                    tracing::debug!(error = %e, "cannot read the zone's log yet");
                                    continue;
                                }
                            }
                        }
                        was_connected = connected;
                        continue;
                    }
                };
                let Some(msg) = next else { break };
                let msg = match msg {
                    Ok(m) => m,
                    Err(e) => {
                        // A NATS server restarted forgets its consumers:
                        // read on from a new one, after the last entry read.
                        tracing::warn!(error = %e, from = read_to + 1, "reading the zone's log; reading it again from a new consumer");
                        tokio::time::sleep(REOPEN_WAIT).await;
                        match reader(&reader_stream, read_to).await {
                            Ok(m) => messages = m,
                            Err(e) => tracing::warn!(error = %e, "cannot read the zone's log yet"),
                        }
                        continue;
                    }
                };
                let stream_seq = match msg.info() {
                    Ok(i) => {
                        if let Some(h) = &lag {
                            let now = std::time::SystemTime::now()
                                .duration_since(std::time::UNIX_EPOCH)
                                .map_or(0, |d| d.as_nanos());
                            let published =
                                u128::try_from(i.published.unix_timestamp_nanos()).unwrap_or(0);
                            h.observe(now.saturating_sub(published) as f64 / 1e9);
                        }
                        i.stream_sequence
                    }
                    Err(e) => {
                        tracing::warn!(error = %e, "a log message without its sequence");
                        continue;
                    }
                };
                if stream_seq <= read_to {
                    // Read already (a new consumer starts at a sequence; an
                    // old one may have delivered past it meanwhile).
                    continue;
                }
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

/// How long the log's reader waits after an error before it reads again.
const REOPEN_WAIT: Duration = Duration::from_millis(200);

/// A consumer of the zone's log from the entry after `read_to` on.
async fn reader(
    stream: &jetstream::stream::Stream,
    read_to: u64,
) -> Result<jetstream::consumer::pull::Ordered, String> {
    let consumer = stream
        .create_consumer(jetstream::consumer::pull::OrderedConfig {
            deliver_policy: jetstream::consumer::DeliverPolicy::ByStartSequence {
                start_sequence: read_to + 1,
            },
            ..Default::default()
        })
        .await
        .map_err(|e| e.to_string())?;
    consumer.messages().await.map_err(|e| e.to_string())
}

/// The first entry to keep once the room is snapshotted at `seq`: those of
/// the last snapshot interval before it stay, for a host still reading
/// them.
#[must_use]
pub fn trim_point(seq: u64, every: u64) -> u64 {
    seq.saturating_sub(every) + 1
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
