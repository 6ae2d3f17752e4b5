//! A zone served by several hosts over NATS (docs/cluster.md).
//!
//! Every host of a cluster publishes what happens to its own members —
//! joins, departures, avatar states, gestures — on the zone's subjects, and
//! relays what the other hosts publish to its members, so that each Zone
//! holds the remote members too (no Session, their state from the bus).
//! Hosts heartbeat on the bus with the list of their members; a host not
//! heard from within the timeout is taken as dead, and its members leave.
//!
//! Here: [`IdBlock`] (avatar ids from a block reserved in a JetStream KV
//! bucket, so no two hosts hand out the same id), [`ZoneLink`] (what the
//! Zone holds of the cluster) and [`ClusterLink`], the thin async part: the NATS
//! connection, the reservation, and the tasks that carry messages between
//! the bus and the host's actors. Beneath it: `error`, `nats` (bucket
//! helpers), `bus` (subjects, events, envelope, codec), `peers`,
//! `members` (the zone's membership records), `log` (the zone's log of
//! shared-object changes) and `avatars` (avatar files shared between
//! hosts). This module and those never import `host`: the host's actors
//! are reached through the `Recipient`s defined here.

pub mod avatars;
pub mod bus;
pub mod error;
pub mod limits;
pub mod log;
pub mod members;
pub mod nats;
pub mod peers;

use std::time::Duration;

use actix::prelude::*;
use futures_util::StreamExt;
use tokio::sync::mpsc;
use world::AvatarId;

use crate::cluster::bus::{BusEvent, Envelope, FromBus, Subjects, decode, encode};
use crate::cluster::error::{ClusterError, check_name};
use crate::cluster::limits::{ID_BLOCK_BITS, IDS_BUCKET};
use crate::cluster::nats::kv_bucket;
use crate::cluster::peers::Peers;

const NEXT_BLOCK_KEY: &str = "next_block";

/// Avatar ids from one reserved block.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct IdBlock {
    next: AvatarId,
    end: AvatarId,
}

impl IdBlock {
    /// Block number `block` (at least 1).
    #[must_use]
    pub fn new(block: u64) -> Self {
        let block = block.max(1);
        Self {
            next: block << ID_BLOCK_BITS,
            end: (block + 1) << ID_BLOCK_BITS,
        }
    }

    /// The next id, or `None` when the block is spent.
    pub fn take(&mut self) -> Option<AvatarId> {
        (self.next < self.end).then(|| {
            self.next += 1;
            self.next - 1
        })
    }
}

/// What the Zone needs to take part in a cluster.
#[derive(Debug)]
pub struct ZoneLink {
    pub host_id: String,
    /// To the publishing task.
    pub tx: mpsc::UnboundedSender<BusEvent>,
    /// The zone's log of shared-object intents.
    pub log: crate::cluster::log::LogSide,
    pub ids: IdBlock,
    pub peers: Peers,
    /// The zone's memberships, so that a member may come back to any host.
    pub members: crate::cluster::members::Members,
    /// The zone's avatar files, so that a member wears its own on every host.
    pub avatars: crate::cluster::avatars::Avatars,
    /// The zone's slide images, so that every host serves an uploaded deck.
    pub slides: crate::cluster::avatars::Avatars,
    /// How often this host beats (a third of the timeout).
    pub beat_every: Duration,
    /// Every membership record of the zone, kept up to date by the
    /// bucket's watch.
    pub records: crate::cluster::members::Mirror,
}

impl ZoneLink {
    /// How long (zone time, s) this host must have heard the bus to know
    /// every live host of the zone: the timeout, and a beat more, by which
    /// a host that died just before this one started has been found silent
    /// by the others.
    #[must_use]
    pub fn settled_s(&self) -> f64 {
        self.peers.timeout_s() + self.beat_every.as_secs_f64()
    }

    /// Publishes what this host says (dropped, with a debug line, once the
    /// publishing task is gone at shutdown).
    pub fn say(&self, event: BusEvent) {
        if self.tx.send(event).is_err() {
            tracing::debug!("cluster link closed; bus message dropped");
        }
    }
}

/// `livingspace host --cluster`'s settings.
#[derive(Debug, Clone)]
pub struct ClusterConfig {
    /// The NATS server, e.g. `nats://127.0.0.1:4222`.
    pub url: String,
    /// This host's name in the cluster (unique among its hosts).
    pub host_id: String,
    /// The zone the hosts share.
    pub zone: String,
    /// A host not heard from for this long is taken as dead.
    pub timeout: Duration,
    /// Snapshot the room after every this many entries of the zone's log.
    pub snapshot_every: u64,
    /// How long a publish to the zone's log waits for JetStream's ack
    /// before it is sent again (docs/cluster.md).
    pub ack_timeout: Duration,
    /// The world file this host loaded, as its messages name it (every
    /// host of a zone must load the same).
    pub world: String,
}

/// A host's connection to the cluster: made before the Zone starts (the
/// Zone needs its id block and publisher), started once the Zone runs.
/// Asks whether a host's NATS connection is up ([`ClusterLink::bus_probe`]).
#[derive(Debug, Clone)]
pub struct BusProbe(async_nats::Client);

impl BusProbe {
    /// The connection's state in words (`connected`, `disconnected`,
    /// `pending`), and whether it is up.
    #[must_use]
    pub fn state(&self) -> (String, bool) {
        let s = self.0.connection_state();
        (s.to_string(), s == async_nats::connection::State::Connected)
    }
}

pub struct ClusterLink {
    client: async_nats::Client,
    subjects: Subjects,
    cfg: ClusterConfig,
    rx: mpsc::UnboundedReceiver<BusEvent>,
    subscriber: async_nats::Subscriber,
    log: crate::cluster::log::LogTasks,
    records: crate::cluster::members::Watching,
}

impl ClusterLink {
    /// Counts each entry of the zone's log into `lag`: its publication to
    /// this host reading it, seconds.
    #[must_use]
    pub fn with_log_lag(mut self, lag: prometheus::Histogram) -> Self {
        self.log.lag = Some(lag);
        self
    }

    /// Whether this host is connected to the NATS server now, as a probe
    /// to keep (for `/readyz`).
    #[must_use]
    pub fn bus_probe(&self) -> BusProbe {
        BusProbe(self.client.clone())
    }

    /// Connects, reserves an id block, subscribes to the zone's hosts and
    /// catches up with the zone's log from `base` (the world file's room);
    /// returns the link, the Zone's side of it, and the room as of the
    /// log's end.
    /// `resume_window` is how long this host holds a member whose
    /// connection dropped; every host of the zone must hold them as long.
    pub async fn connect(
        cfg: ClusterConfig,
        base: world::objects::Room,
        resume_window: Duration,
    ) -> Result<(ClusterLink, ZoneLink, world::objects::Room), ClusterError> {
        check_name("host id", &cfg.host_id)?;
        let subjects = Subjects::new(&cfg.zone)?;
        let client = async_nats::ConnectOptions::new()
            .name(format!("livingspace host {}", cfg.host_id))
            .connection_timeout(Duration::from_secs(5))
            .connect(cfg.url.as_str())
            .await
            .map_err(|e| ClusterError::Connect {
                url: cfg.url.clone(),
                reason: e.to_string(),
            })?;
        let block = reserve_block(&client, &cfg.url).await?;
        let subject = subjects.all_hosts();
        let subscriber =
            client
                .subscribe(subject.clone())
                .await
                .map_err(|e| ClusterError::Subscribe {
                    subject,
                    reason: e.to_string(),
                })?;
        let members = crate::cluster::members::Members::open(&client, &cfg.zone, &cfg.url).await?;
        let (records, watching) = members.mirror(&cfg.url).await?;
        let avatars = crate::cluster::avatars::Avatars::open(&client, &cfg.url).await?;
        let slides = crate::cluster::avatars::Avatars::open_slides(&client, &cfg.url).await?;
        let world = crate::cluster::log::WorldId::of(&base, &cfg.world);
        let opened =
            crate::cluster::log::open(&client, &cfg.zone, &cfg.url, base, &world, resume_window)
                .await?;
        let room = opened.room.clone();
        let (log_side, log) = crate::cluster::log::split(
            opened,
            &cfg.host_id,
            block,
            cfg.snapshot_every,
            cfg.ack_timeout,
        );
        let (tx, rx) = mpsc::unbounded_channel();
        tracing::info!(url = %cfg.url, host = %cfg.host_id, zone = %cfg.zone, block, "joined the cluster");
        let zone_side = ZoneLink {
            host_id: cfg.host_id.clone(),
            tx,
            log: log_side,
            ids: IdBlock::new(block),
            peers: Peers::new(&cfg.host_id, cfg.timeout),
            members,
            avatars,
            slides,
            beat_every: cfg.timeout / 3,
            records,
        };
        Ok((
            ClusterLink {
                client,
                subjects,
                cfg,
                rx,
                subscriber,
                log,
                records: watching,
            },
            zone_side,
            room,
        ))
    }

    /// Runs the tasks: the Zone's events onto the bus, the bus's messages
    /// from other hosts into the Zone, the log's ([`crate::cluster::log`]), and
    /// the watch on the zone's membership records (`records`).
    /// They end when the Zone's publisher is dropped or the connection
    /// closes.
    /// Voice frames go straight to the mixer (`voice`), not through the
    /// Zone.
    pub fn start(
        self,
        zone: Recipient<FromBus>,
        log: Recipient<crate::cluster::log::FromLog>,
        voice: Recipient<crate::cluster::bus::RemoteVoice>,
        records: Recipient<crate::cluster::members::RecordSeen>,
    ) {
        let ClusterLink {
            client,
            subjects,
            cfg,
            mut rx,
            mut subscriber,
            log: log_tasks,
            records: watching,
        } = self;
        log_tasks.start(log);
        watching.start(records);
        let subject = subjects.host(&cfg.host_id);
        let host = cfg.host_id.clone();
        let publisher = client.clone();
        tokio::spawn(async move {
            while let Some(event) = rx.recv().await {
                let last = matches!(event, BusEvent::Bye);
                let bytes = encode(&host, &event);
                if let Err(e) = publisher.publish(subject.clone(), bytes.into()).await {
                    tracing::warn!(error = %e, "cannot publish on the bus");
                }
                if last {
                    let _ = publisher.flush().await;
                    break;
                }
            }
        });
        let me = cfg.host_id;
        tokio::spawn(async move {
            while let Some(msg) = subscriber.next().await {
                match decode(&msg.payload) {
                    Ok(env) if env.host == me => {}
                    Ok(Envelope {
                        host,
                        event:
                            BusEvent::Voice {
                                id,
                                seq,
                                timestamp,
                                packet,
                            },
                        ..
                    }) => voice.do_send(crate::cluster::bus::RemoteVoice {
                        host,
                        id,
                        seq,
                        timestamp,
                        packet,
                        arrived: std::time::Instant::now(),
                    }),
                    // `send`, not `try_send`, which fails once the Zone's
                    // mailbox holds 16 (a burst of states does that): a
                    // busy Zone slows this reader down instead of losing
                    // what the bus said.
                    Ok(env) => {
                        if zone.send(FromBus(env)).await.is_err() {
                            break;
                        }
                    }
                    Err(e) => {
                        tracing::warn!(subject = %msg.subject, error = %e, "bus message ignored")
                    }
                }
            }
            drop(client);
        });
    }
}

/// Reserves the next free id block with a compare-and-set on the KV
/// bucket's counter (retried when another host got there first).
async fn reserve_block(client: &async_nats::Client, url: &str) -> Result<u64, ClusterError> {
    let js = async_nats::jetstream::new(client.clone());
    let kv = kv_bucket(
        &js,
        IDS_BUCKET,
        "livingspace: the next free block of avatar ids",
        url,
    )
    .await?;
    for _ in 0..100 {
        let entry = kv
            .entry(NEXT_BLOCK_KEY)
            .await
            .map_err(|e| ClusterError::Ids(e.to_string()))?;
        let won = match entry {
            None => kv
                .create(NEXT_BLOCK_KEY, b"2".to_vec().into())
                .await
                .ok()
                .map(|_| 1),
            Some(e) => {
                let text = String::from_utf8_lossy(&e.value).into_owned();
                let block: u64 = text.trim().parse().map_err(|_| {
                    ClusterError::Ids(format!(
                        "the counter holds '{text}', not a number; delete the bucket to reset it"
                    ))
                })?;
                let next = block
                    .checked_add(1)
                    .filter(|n| {
                        n.checked_shl(ID_BLOCK_BITS)
                            .is_some_and(|v| v >> ID_BLOCK_BITS == *n)
                    })
                    .ok_or_else(|| ClusterError::Ids("every id block is spent".to_string()))?;
                kv.update(
                    NEXT_BLOCK_KEY,
                    next.to_string().into_bytes().into(),
                    e.revision,
                )
                .await
                .ok()
                .map(|_| block)
            }
        };
        if let Some(block) = won {
            return Ok(block);
        }
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    Err(ClusterError::Ids(
        "another host kept winning the counter for 100 tries".to_string(),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn id_blocks_do_not_overlap_and_skip_block_zero() {
        let mut a = IdBlock::new(1);
        let mut b = IdBlock::new(2);
        let first = a.take().unwrap();
        assert_eq!(first, 1 << ID_BLOCK_BITS);
        assert_eq!(b.take().unwrap(), 2 << ID_BLOCK_BITS);
        assert_eq!(IdBlock::new(0), IdBlock::new(1));
        let mut n = 1;
        while a.take().is_some() {
            n += 1;
        }
        assert_eq!(n, 1 << ID_BLOCK_BITS);
    }
}
