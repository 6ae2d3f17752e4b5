//! A zone served by several hosts over NATS (docs/cluster.md).
//!
//! Every host of a cluster publishes what happens to its own members —
//! joins, departures, avatar states, gestures — on the zone's subjects, and
//! relays what the other hosts publish to its members, so that each Zone
//! holds the remote members too (no Session, their state from the bus).
//! Hosts heartbeat on the bus with the list of their members; a host not
//! heard from within the timeout is taken as dead, and its members leave.
//!
//! The plain parts are here with unit tests: subject naming, the bus
//! message and its (de)coding (postcard, bounded, values checked as the
//! wire's are), [`Peers`] (who is on which host, who has fallen silent),
//! and [`IdBlock`] (avatar ids from a block reserved in a JetStream KV
//! bucket, so no two hosts hand out the same id). [`Link`] is the thin
//! async part: the NATS connection, the reservation, and two tasks that
//! carry messages between the bus and the Zone.

pub mod avatars;
pub mod log;
pub mod members;

use std::collections::{BTreeMap, BTreeSet};
use std::time::Duration;

use actix::prelude::*;
use futures_util::StreamExt;
use net::{Member, MemberLeft, PeerState, ServerMsg, WireMessage};
use serde::{Deserialize, Serialize};
use tokio::sync::mpsc;
use world::AvatarId;
use world::objects::Applied;

/// The version of [`Envelope`]'s shape; hosts of another version are
/// ignored (with a warning), not misread.
pub const CLUSTER_FORMAT: u16 = 3;

/// Largest bus message read, bytes (a beat lists every member of a host).
pub const MAX_BUS_BYTES: usize = 1 << 20;

/// Ids a host reserves at once: block `b` holds `b << ID_BLOCK_BITS` up to
/// the next block's first id. Block 0 is never handed out, so a cluster's
/// ids never meet a single host's (which count from 1).
pub const ID_BLOCK_BITS: u32 = 20;

/// The JetStream KV bucket holding the cluster's next free id block.
pub const IDS_BUCKET: &str = "livingspace-ids";
const NEXT_BLOCK_KEY: &str = "next_block";

#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ClusterError {
    #[error(
        "bad {what} '{value}': use 1 to 64 letters, digits, '-' or '_' (it becomes part of a NATS subject)"
    )]
    BadName { what: &'static str, value: String },
    #[error(
        "cannot reach the NATS server at {url}: {reason} (is nats-server running with -js? start one with `nats-server -js -sd DIR`)"
    )]
    Connect { url: String, reason: String },
    #[error(
        "JetStream is not answering at {url}: {reason} (start nats-server with -js to enable it)"
    )]
    JetStream { url: String, reason: String },
    #[error("cannot reserve avatar ids in the NATS KV bucket {IDS_BUCKET}: {0}")]
    Ids(String),
    #[error("cannot subscribe to {subject}: {reason}")]
    Subscribe { subject: String, reason: String },
    #[error("bus message of {0} bytes, over the limit of {MAX_BUS_BYTES}")]
    TooLarge(usize),
    #[error("undecodable bus message: {0}")]
    Malformed(String),
    #[error(
        "bus message of cluster format {theirs} from host '{host}', this host reads {CLUSTER_FORMAT}: run matching livingspace builds"
    )]
    Format { host: String, theirs: u16 },
    #[error("bus message from host '{host}' holds a bad value: {reason}")]
    BadValue { host: String, reason: String },
    #[error(
        "an entry of the zone's log in format {theirs}, this host reads {}: run matching livingspace builds",
        crate::cluster::log::LOG_FORMAT
    )]
    LogFormat { theirs: u16 },
    #[error(
        "zone '{zone}' is served from the world {theirs_file} (sha256 {theirs_hash}), and this host loads {ours_file} (sha256 {ours_hash}): every host of a zone must load the same world file; start this host with that one (--world), or, to give the zone a new world, stop all its hosts and delete its log and records (nats stream rm LIVINGSPACE_LOG_{zone}; nats kv del livingspace-rooms {zone}; nats kv del livingspace-rooms {zone}.world)"
    )]
    WorldMismatch {
        zone: String,
        ours_file: String,
        ours_hash: String,
        theirs_file: String,
        theirs_hash: String,
    },
    #[error(
        "zone '{zone}' holds a member whose connection dropped for {theirs_s} s (--resume-window), and this host would for {ours_s} s: every host of a zone must hold members as long, since a member may resume on any of them; start this host with --resume-window {theirs_s}, or, to change the zone's window, stop all its hosts and delete the record (nats kv del livingspace-rooms {zone}.resume_window_ms)"
    )]
    ResumeWindowMismatch {
        zone: String,
        ours_s: f64,
        theirs_s: f64,
    },
}

/// Checks a host id or zone name: it becomes one token of a subject.
pub fn check_name(what: &'static str, value: &str) -> Result<(), ClusterError> {
    let ok = (1..=64).contains(&value.len())
        && value
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_');
    if ok {
        Ok(())
    } else {
        Err(ClusterError::BadName {
            what,
            value: value.to_string(),
        })
    }
}

/// The zone's subjects: `livingspace.ZONE.host.HOST` carries everything
/// one host says about its members.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Subjects {
    zone: String,
}

impl Subjects {
    pub fn new(zone: &str) -> Result<Self, ClusterError> {
        check_name("zone name", zone)?;
        Ok(Self {
            zone: zone.to_string(),
        })
    }

    /// Where `host` publishes.
    #[must_use]
    pub fn host(&self, host: &str) -> String {
        format!("livingspace.{}.host.{host}", self.zone)
    }

    /// What every host of the zone subscribes to.
    #[must_use]
    pub fn all_hosts(&self) -> String {
        format!("livingspace.{}.host.*", self.zone)
    }
}

/// What a host says about its own members. Variant order is part of the
/// encoding: append, never reorder.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum BusEvent {
    /// I am alive, and these are all my members (with their latest
    /// states): how a host that starts later learns who is where, and how
    /// a lost join or leave is made good.
    Beat {
        members: Vec<Member>,
    },
    Joined(Member),
    Left(MemberLeft),
    State(PeerState),
    /// A member gestured (an `Express` intent applied by its host).
    Gesture(Applied),
    /// I am shutting down: my members are gone.
    Bye,
    /// One voice frame of a member of this host, as it sent it (once per
    /// frame, whatever the number of hosts and listeners): every other
    /// host mixes it for its own listeners.
    Voice {
        id: AvatarId,
        seq: u16,
        timestamp: u32,
        packet: Vec<u8>,
    },
    /// A member came back here with its resume token (from another host,
    /// alive or dead, or from this one): it is this host's now. The
    /// membership's record says so first ([`crate::cluster::members`]), so of two
    /// hosts only one ever says this of a member at a time.
    Took(Member),
}

/// One bus message: who says it, in which format.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Envelope {
    pub format: u16,
    pub host: String,
    pub event: BusEvent,
}

/// Encodes what `host` says.
#[must_use]
pub fn encode(host: &str, event: &BusEvent) -> Vec<u8> {
    #[derive(Serialize)]
    struct Out<'a> {
        format: u16,
        host: &'a str,
        event: &'a BusEvent,
    }
    // Serializing these types into a Vec cannot fail.
    postcard::to_allocvec(&Out {
        format: CLUSTER_FORMAT,
        host,
        event,
    })
    .unwrap_or_default()
}

/// Decodes a bus message, bounding its size and checking its values as the
/// wire's decoder does for the same types.
pub fn decode(bytes: &[u8]) -> Result<Envelope, ClusterError> {
    if bytes.len() > MAX_BUS_BYTES {
        return Err(ClusterError::TooLarge(bytes.len()));
    }
    // The format and host come first, so that another format is named as
    // such rather than reported as garbage.
    let (format, rest): (u16, &[u8]) =
        postcard::take_from_bytes(bytes).map_err(|e| ClusterError::Malformed(e.to_string()))?;
    let (host, _): (String, &[u8]) =
        postcard::take_from_bytes(rest).map_err(|e| ClusterError::Malformed(e.to_string()))?;
    if format != CLUSTER_FORMAT {
        return Err(ClusterError::Format {
            host,
            theirs: format,
        });
    }
    let env: Envelope =
        postcard::from_bytes(bytes).map_err(|e| ClusterError::Malformed(e.to_string()))?;
    check_name("host id", &env.host).map_err(|_| {
        ClusterError::Malformed(format!("host id '{}' is not a subject token", env.host))
    })?;
    let states: Vec<PeerState> = match &env.event {
        BusEvent::Beat { members } => members
            .iter()
            .filter_map(|m| m.state.map(|state| PeerState { id: m.id, state }))
            .collect(),
        BusEvent::Joined(m) | BusEvent::Took(m) => m
            .state
            .map(|state| PeerState { id: m.id, state })
            .into_iter()
            .collect(),
        BusEvent::State(s) => vec![s.clone()],
        BusEvent::Voice { packet, .. } => {
            if packet.len() > net::voice::MAX_OPUS_BYTES {
                return Err(ClusterError::BadValue {
                    host: env.host,
                    reason: format!(
                        "a voice packet of {} bytes, over Opus's largest ({})",
                        packet.len(),
                        net::voice::MAX_OPUS_BYTES
                    ),
                });
            }
            Vec::new()
        }
        BusEvent::Left(_) | BusEvent::Gesture(_) | BusEvent::Bye => Vec::new(),
    };
    for s in states {
        ServerMsg::State(s)
            .validate()
            .map_err(|e| ClusterError::BadValue {
                host: env.host.clone(),
                reason: e.to_string(),
            })?;
    }
    Ok(env)
}

/// What the zone must do about remote members after hearing the bus.
#[derive(Debug, Clone, PartialEq)]
pub enum Change {
    /// A member of another host, new to this one.
    Join(Member),
    /// A known remote member's latest state.
    State(PeerState),
    /// A remote member left, as its host says (the host stands it up if
    /// it sat).
    Leave(MemberLeft),
    /// A remote member is gone with its host (silent, or said goodbye):
    /// nobody on that host will stand it up, and it may come back to any
    /// host within the resume window.
    Gone(MemberLeft),
    /// A member this host knew of from no other host (one of its own, one
    /// gone with its host, or a stranger) came back on another host.
    Took(Member),
    /// A remote member moved from one other host to another, with its
    /// resume token: the same member, nothing to tell anyone.
    Moved(Member),
}

#[derive(Debug)]
struct PeerHost {
    last_heard_s: f64,
    members: BTreeSet<AvatarId>,
}

/// The other hosts of the zone and their members, as the bus tells them.
#[derive(Debug)]
pub struct Peers {
    me: String,
    timeout_s: f64,
    hosts: BTreeMap<String, PeerHost>,
    /// Which host each remote member is on.
    owner: BTreeMap<AvatarId, String>,
}

impl Peers {
    #[must_use]
    pub fn new(me: &str, timeout: Duration) -> Self {
        Self {
            me: me.to_string(),
            timeout_s: timeout.as_secs_f64(),
            hosts: BTreeMap::new(),
            owner: BTreeMap::new(),
        }
    }

    /// The host a remote member is on; `None` for a local or unknown id.
    #[must_use]
    pub fn owner(&self, id: AvatarId) -> Option<&str> {
        self.owner.get(&id).map(String::as_str)
    }

    /// How long a host may stay silent before it is taken as dead, s.
    #[must_use]
    pub fn timeout_s(&self) -> f64 {
        self.timeout_s
    }

    /// Hosts heard from and not yet timed out.
    pub fn hosts(&self) -> impl Iterator<Item = &str> {
        self.hosts.keys().map(String::as_str)
    }

    /// Takes in one message from the bus at `now_s` and says what changes.
    /// Our own messages (the bus echoes them) change nothing; nor does a
    /// message about an id another host claims.
    pub fn heard(&mut self, env: Envelope, now_s: f64) -> Vec<Change> {
        if env.host == self.me {
            return Vec::new();
        }
        let host = env.host;
        let entry = self.hosts.entry(host.clone()).or_insert_with(|| PeerHost {
            last_heard_s: now_s,
            members: BTreeSet::new(),
        });
        entry.last_heard_s = now_s;
        let mut out = Vec::new();
        match env.event {
            BusEvent::Beat { members } => {
                let listed: BTreeSet<AvatarId> = members.iter().map(|m| m.id).collect();
                let gone: Vec<AvatarId> = entry.members.difference(&listed).copied().collect();
                for id in gone {
                    out.extend(self.drop_member(&host, id, net::LeaveReason::Disconnected));
                }
                for m in members {
                    out.extend(self.add_member(&host, m));
                }
            }
            BusEvent::Joined(m) => out.extend(self.add_member(&host, m)),
            BusEvent::Took(m) => out.push(self.took(&host, m)),
            BusEvent::Left(l) => out.extend(self.drop_member(&host, l.id, l.reason)),
            BusEvent::State(s) => {
                if self.owner.get(&s.id) == Some(&host) {
                    out.push(Change::State(s));
                }
            }
            BusEvent::Gesture(_) | BusEvent::Voice { .. } => {}
            BusEvent::Bye => {
                out.extend(self.drop_host(&host, net::LeaveReason::Disconnected));
            }
        }
        out
    }

    /// Hosts silent for longer than the timeout at `now_s`: they and their
    /// members are dropped.
    pub fn expire(&mut self, now_s: f64) -> Vec<(String, Vec<Change>)> {
        let dead: Vec<String> = self
            .hosts
            .iter()
            .filter(|(_, h)| now_s - h.last_heard_s > self.timeout_s)
            .map(|(name, _)| name.clone())
            .collect();
        dead.into_iter()
            .map(|h| {
                let changes = self.drop_host(&h, net::LeaveReason::TimedOut);
                (h, changes)
            })
            .collect()
    }

    /// This host took member `id` back (it came back here with its resume
    /// token): no other host holds it any more, whatever they last said.
    pub fn take(&mut self, id: AvatarId) {
        if let Some(h) = self.owner.remove(&id)
            && let Some(h) = self.hosts.get_mut(&h)
        {
            h.members.remove(&id);
        }
    }

    /// `host` took member `m` back: it is that host's now.
    fn took(&mut self, host: &str, m: Member) -> Change {
        let before = self.owner.insert(m.id, host.to_string());
        if let Some(h) = self.hosts.get_mut(host) {
            h.members.insert(m.id);
        }
        match before {
            None => Change::Took(m),
            Some(old) => {
                if let Some(h) = self.hosts.get_mut(&old)
                    && old != host
                {
                    h.members.remove(&m.id);
                }
                Change::Moved(m)
            }
        }
    }

    fn add_member(&mut self, host: &str, m: Member) -> Option<Change> {
        match self.owner.get(&m.id) {
            Some(h) if h == host => m
                .state
                .map(|state| Change::State(PeerState { id: m.id, state })),
            Some(other) => {
                tracing::warn!(id = m.id, host, other = %other, "two hosts claim one avatar id; keeping the first");
                None
            }
            None => {
                self.owner.insert(m.id, host.to_string());
                if let Some(h) = self.hosts.get_mut(host) {
                    h.members.insert(m.id);
                }
                Some(Change::Join(m))
            }
        }
    }

    fn drop_member(
        &mut self,
        host: &str,
        id: AvatarId,
        reason: net::LeaveReason,
    ) -> Option<Change> {
        if self.owner.get(&id).map(String::as_str) != Some(host) {
            return None;
        }
        self.owner.remove(&id);
        if let Some(h) = self.hosts.get_mut(host) {
            h.members.remove(&id);
        }
        Some(Change::Leave(MemberLeft { id, reason }))
    }

    fn drop_host(&mut self, host: &str, reason: net::LeaveReason) -> Vec<Change> {
        let Some(h) = self.hosts.remove(host) else {
            return Vec::new();
        };
        h.members
            .into_iter()
            .filter(|id| self.owner.remove(id).is_some())
            .map(|id| Change::Gone(MemberLeft { id, reason }))
            .collect()
    }

    /// Is this host the first by name of the hosts left, the one that
    /// makes the changes a gone host can no longer make (standing its
    /// sitters up)?
    #[must_use]
    pub fn first(&self) -> bool {
        self.hosts.keys().all(|h| *h > self.me)
    }
}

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

/// A bus message from another host, for the Zone.
#[derive(Message, Debug)]
#[rtype(result = "()")]
pub struct FromBus(pub Envelope);

/// A host's connection to the cluster: made before the Zone starts (the
/// Zone needs its id block and publisher), started once the Zone runs.
pub struct Link {
    client: async_nats::Client,
    subjects: Subjects,
    cfg: ClusterConfig,
    rx: mpsc::UnboundedReceiver<BusEvent>,
    subscriber: async_nats::Subscriber,
    log: crate::cluster::log::LogTasks,
    records: crate::cluster::members::Watching,
}

impl Link {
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
    ) -> Result<(Link, ZoneLink, world::objects::Room), ClusterError> {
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
            beat_every: cfg.timeout / 3,
            records,
        };
        Ok((
            Link {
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
        voice: Recipient<crate::host::mixer::RemoteVoice>,
        records: Recipient<crate::cluster::members::RecordSeen>,
    ) {
        let Link {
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
                    }) => voice.do_send(crate::host::mixer::RemoteVoice {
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

impl ClusterError {
    /// A JetStream call at `url` that failed with `e`.
    pub(crate) fn jetstream(url: &str, e: &dyn std::fmt::Display) -> Self {
        Self::JetStream {
            url: url.to_string(),
            reason: e.to_string(),
        }
    }
}

/// A JetStream object store, made if it is not there yet: its stream is
/// made here with the settings `create_object_store` would use, but
/// tolerating a stream another host made first.
pub(crate) async fn object_bucket(
    js: &async_nats::jetstream::Context,
    bucket: &str,
    description: &str,
    url: &str,
) -> Result<async_nats::jetstream::object_store::ObjectStore, ClusterError> {
    use async_nats::jetstream;
    let stream = jetstream::stream::Config {
        name: format!("OBJ_{bucket}"),
        description: Some(description.to_string()),
        subjects: vec![format!("$O.{bucket}.C.>"), format!("$O.{bucket}.M.>")],
        discard: jetstream::stream::DiscardPolicy::New,
        allow_rollup: true,
        allow_direct: true,
        ..Default::default()
    };
    let js_err = |e: &dyn std::fmt::Display| ClusterError::jetstream(url, e);
    js.get_or_create_stream(stream)
        .await
        .map_err(|e| js_err(&e))?;
    js.get_object_store(bucket).await.map_err(|e| js_err(&e))
}

/// A JetStream KV bucket, made if it is not there yet. Its stream is made
/// here as the KV convention has it, rather than through
/// `create_key_value`: that asks for the account's info first, which this
/// client cannot read from nats-server 2.9.
pub(crate) async fn kv_bucket(
    js: &async_nats::jetstream::Context,
    bucket: &str,
    description: &str,
    url: &str,
) -> Result<async_nats::jetstream::kv::Store, ClusterError> {
    use async_nats::jetstream;
    let stream = jetstream::stream::Config {
        name: format!("KV_{bucket}"),
        description: Some(description.to_string()),
        subjects: vec![format!("$KV.{bucket}.>")],
        max_messages_per_subject: 1,
        max_message_size: i32::try_from(MAX_BUS_BYTES).unwrap_or(i32::MAX),
        allow_rollup: true,
        deny_delete: true,
        allow_direct: true,
        discard: jetstream::stream::DiscardPolicy::New,
        ..Default::default()
    };
    let js_err = |e: &dyn std::fmt::Display| ClusterError::jetstream(url, e);
    js.get_or_create_stream(stream)
        .await
        .map_err(|e| js_err(&e))?;
    js.get_key_value(bucket).await.map_err(|e| js_err(&e))
}

#[cfg(test)]
mod tests {
    use super::*;
    use net::LeaveReason;
    use world::AvatarState;

    fn member(id: AvatarId, name: &str) -> Member {
        Member {
            id,
            name: name.into(),
            state: None,
            avatar: None,
        }
    }

    fn env(host: &str, event: BusEvent) -> Envelope {
        Envelope {
            format: CLUSTER_FORMAT,
            host: host.into(),
            event,
        }
    }

    #[test]
    fn subjects_name_the_zone_and_host_and_refuse_bad_tokens() {
        let s = Subjects::new("lobby").unwrap();
        assert_eq!(s.host("h-1"), "livingspace.lobby.host.h-1");
        assert_eq!(s.all_hosts(), "livingspace.lobby.host.*");
        for bad in ["", "a.b", "a b", "*", ">", &"x".repeat(65)] {
            let e = Subjects::new(bad).unwrap_err().to_string();
            assert!(e.contains("letters, digits"), "{e}");
        }
        assert!(check_name("host id", "host_2-b").is_ok());
    }

    #[test]
    fn messages_round_trip_and_bad_ones_are_named() {
        let mut m = member(5, "ada");
        m.state = Some(AvatarState {
            time_us: 9,
            ..AvatarState::default()
        });
        for event in [
            BusEvent::Beat {
                members: vec![m.clone()],
            },
            BusEvent::Joined(m.clone()),
            BusEvent::Left(MemberLeft {
                id: 5,
                reason: LeaveReason::Left,
            }),
            BusEvent::State(PeerState {
                id: 5,
                state: m.state.unwrap(),
            }),
            BusEvent::Bye,
            BusEvent::Voice {
                id: 5,
                seq: 9,
                timestamp: 960,
                packet: vec![1, 2, 3],
            },
        ] {
            let bytes = encode("h1", &event);
            assert_eq!(decode(&bytes).unwrap(), env("h1", event));
        }
        // Another format is named as such.
        let mut other = postcard::to_allocvec(&(CLUSTER_FORMAT + 1, "h9")).unwrap();
        other.extend_from_slice(&[0; 4]);
        let e = decode(&other).unwrap_err();
        assert!(
            matches!(e, ClusterError::Format { ref host, theirs } if host == "h9" && theirs == CLUSTER_FORMAT + 1),
            "{e}"
        );
        assert!(matches!(decode(&[1, 2]), Err(ClusterError::Malformed(_))));
        assert!(matches!(
            decode(&vec![0; MAX_BUS_BYTES + 1]),
            Err(ClusterError::TooLarge(_))
        ));
        // Values are checked as the wire checks them.
        let mut nan = m.state.unwrap();
        nan.pos_world.x = f32::NAN;
        let bytes = encode("h1", &BusEvent::State(PeerState { id: 5, state: nan }));
        assert!(matches!(decode(&bytes), Err(ClusterError::BadValue { .. })));
        // A voice packet over the wire's bound is refused.
        let big = BusEvent::Voice {
            id: 5,
            seq: 0,
            timestamp: 0,
            packet: vec![0; net::voice::MAX_OPUS_BYTES + 1],
        };
        assert!(matches!(
            decode(&encode("h1", &big)),
            Err(ClusterError::BadValue { .. })
        ));
        // A host id that is not a subject token is refused.
        let bytes = encode("h.1", &BusEvent::Bye);
        assert!(matches!(decode(&bytes), Err(ClusterError::Malformed(_))));
    }

    #[test]
    fn peers_follow_joins_states_leaves_and_beats() {
        let mut p = Peers::new("me", Duration::from_secs(3));
        // Our own echo changes nothing.
        assert!(
            p.heard(env("me", BusEvent::Joined(member(1, "x"))), 0.0)
                .is_empty()
        );
        assert_eq!(
            p.heard(env("h2", BusEvent::Joined(member(7, "bob"))), 0.0),
            [Change::Join(member(7, "bob"))]
        );
        assert_eq!(p.owner(7), Some("h2"));
        // A second join of the same id (a beat) is no news.
        assert!(
            p.heard(env("h2", BusEvent::Joined(member(7, "bob"))), 0.1)
                .is_empty()
        );
        // Another host claiming that id is ignored.
        assert!(
            p.heard(env("h3", BusEvent::Joined(member(7, "eve"))), 0.1)
                .is_empty()
        );
        let s = PeerState {
            id: 7,
            state: AvatarState::default(),
        };
        assert_eq!(
            p.heard(env("h2", BusEvent::State(s.clone())), 0.2),
            [Change::State(s.clone())]
        );
        // Nor may h3 move h2's member.
        assert!(p.heard(env("h3", BusEvent::State(s)), 0.2).is_empty());
        // A beat that lists a new member and not an old one: both told.
        let changes = p.heard(
            env(
                "h2",
                BusEvent::Beat {
                    members: vec![member(8, "cy")],
                },
            ),
            1.0,
        );
        assert_eq!(
            changes,
            [
                Change::Leave(MemberLeft {
                    id: 7,
                    reason: LeaveReason::Disconnected
                }),
                Change::Join(member(8, "cy"))
            ]
        );
        assert_eq!(
            p.heard(
                env(
                    "h2",
                    BusEvent::Left(MemberLeft {
                        id: 8,
                        reason: LeaveReason::Left
                    })
                ),
                1.1
            ),
            [Change::Leave(MemberLeft {
                id: 8,
                reason: LeaveReason::Left
            })]
        );
        assert_eq!(p.owner(8), None);
    }

    #[test]
    fn a_silent_host_takes_its_members_with_it() {
        let mut p = Peers::new("me", Duration::from_secs(3));
        p.heard(
            env(
                "h2",
                BusEvent::Beat {
                    members: vec![member(1, "a"), member(2, "b")],
                },
            ),
            0.0,
        );
        p.heard(
            env(
                "h3",
                BusEvent::Beat {
                    members: vec![member(3, "c")],
                },
            ),
            0.0,
        );
        p.heard(
            env(
                "h3",
                BusEvent::Beat {
                    members: vec![member(3, "c")],
                },
            ),
            2.5,
        );
        assert!(p.expire(3.0).is_empty());
        let dead = p.expire(3.1);
        assert_eq!(dead.len(), 1);
        assert_eq!(dead[0].0, "h2");
        let ids: Vec<AvatarId> = dead[0]
            .1
            .iter()
            .map(|c| match c {
                Change::Gone(l) => {
                    assert_eq!(l.reason, LeaveReason::TimedOut);
                    l.id
                }
                other => panic!("{other:?}"),
            })
            .collect();
        assert_eq!(ids, [1, 2]);
        assert_eq!(p.hosts().collect::<Vec<_>>(), ["h3"]);
        // A host that says goodbye goes at once.
        let bye = p.heard(env("h3", BusEvent::Bye), 2.6);
        assert_eq!(bye.len(), 1);
        assert_eq!(p.hosts().count(), 0);
    }

    #[test]
    fn a_member_taken_back_moves_between_hosts_without_leaving() {
        let mut p = Peers::new("me", Duration::from_secs(3));
        p.heard(
            env(
                "h2",
                BusEvent::Beat {
                    members: vec![member(1, "a")],
                },
            ),
            0.0,
        );
        // h3 takes h2's member back: moved, not left and joined.
        assert_eq!(
            p.heard(env("h3", BusEvent::Took(member(1, "a"))), 0.1),
            [Change::Moved(member(1, "a"))]
        );
        assert_eq!(p.owner(1), Some("h3"));
        // h2's later beat without it, or its leave, is no news of it now.
        assert!(
            p.heard(env("h2", BusEvent::Beat { members: vec![] }), 0.2)
                .is_empty()
        );
        assert!(
            p.heard(
                env(
                    "h2",
                    BusEvent::Left(MemberLeft {
                        id: 1,
                        reason: LeaveReason::Disconnected
                    })
                ),
                0.3
            )
            .is_empty()
        );
        // And h2 dying takes nothing of h3's with it.
        assert!(
            p.expire(3.25)
                .iter()
                .all(|(h, c)| h != "h2" || c.is_empty())
        );
        // A member nobody else held (ours, or one gone with its host) is
        // named as taken, for the zone to sort out.
        assert_eq!(
            p.heard(env("h3", BusEvent::Took(member(2, "b"))), 3.3),
            [Change::Took(member(2, "b"))]
        );
        // This host taking one back: no other host holds it any more.
        p.take(2);
        assert_eq!(p.owner(2), None);
        assert!(
            p.heard(
                env(
                    "h3",
                    BusEvent::Left(MemberLeft {
                        id: 2,
                        reason: LeaveReason::Left
                    })
                ),
                3.4
            )
            .is_empty()
        );
        let bytes = encode("h3", &BusEvent::Took(member(2, "b")));
        assert_eq!(
            decode(&bytes).unwrap(),
            env("h3", BusEvent::Took(member(2, "b")))
        );
    }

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
