//! The Zone actor: membership and the relay of avatar state.
//!
//! One per host for now. It owns the [`Roster`] and the [`Store`], admits
//! or rejects hellos, tells everyone of joins and departures, and relays
//! each member's state to the others. It also runs a drone of every member
//! (dead reckoning, `world::reckon`), the host's view of where each avatar
//! is between updates, and once a second tells each member where its own
//! drone stands, so a pilot can measure what the others see. States are
//! relayed by interest ([`world::interest`]): everything of near avatars,
//! less of far ones, nothing beyond the zone's radius. A local member's
//! near band has its states from the member's own session, at once
//! ([`crate::conn::nearby`], from the places and connections the zone publishes
//! every pass); the zone sends everyone else.
//!
//! A member is connected here or to another host of a cluster
//! ([`crate::host::roster::Link`]); the zone reaches only those here, through
//! their connections' queues ([`Conn`]). One here whose connection drops
//! is held away for the resume window (its avatar brought to rest where it stood, on its
//! seat if it sat) and comes back with its resume token. In a cluster the
//! token works on any host ([`crate::cluster::members`]): a member of another host may
//! come back here (taken over, with nobody told), one of this host's may
//! come back on another (then it is elsewhere here), and the members of a
//! host that died are held here for the resume window, seat kept.

use std::collections::HashMap;
use std::sync::Arc;
use std::time::{Duration, Instant};

use actix::prelude::*;
use net::{
    Closing, DroneEcho, LeaveReason, Member, MemberLeft, PROTOCOL_VERSION, PeerState, Reject,
    RejectReason, ServerMsg, Welcome,
};
use world::interest::{Interest, Relay};
use world::objects::{Actor as RoomActor, Applied, Intent, Refusal, Room};
use world::reckon::{Drone, Model, Policy};
use world::{AvatarId, AvatarState};

use crate::avatars;
use crate::cluster::ZoneLink;
use crate::cluster::bus::{BusEvent, Change, FromBus};
use crate::cluster::log::{Answer, FromLog};
use crate::conn::nearby::Nearby;
use crate::conn::outgoing::{Conn, Outgoing};
use crate::host::roster::{Link, Roster};
use crate::host::store::Store;

/// A session's hello, for admission.
#[derive(Message)]
#[rtype(result = "Result<Welcome, Reject>")]
pub struct Join {
    pub hello: net::Hello,
    /// The connection, which the zone sends the welcome and everything
    /// after it through.
    pub out: Conn,
    /// The hello's avatar, already checked off the zone's thread (see
    /// [`Admissible`]); when `None` and the hello carries one, the zone
    /// checks it itself.
    pub checked: Option<avatars::Accepted>,
    /// The session's connection number (unique in this host).
    pub conn: u64,
}

/// Would this hello be admitted now (token, capacity, name)? Asked before
/// an avatar file is parsed, so that no one gets a file parsed before they
/// may join, and the parse runs off the zone's thread.
#[derive(Message)]
#[rtype(result = "Result<(), Reject>")]
pub struct Admissible {
    pub hello: net::Hello,
}

/// An accepted avatar file by content hash (for `GET /avatars/HASH`).
#[derive(Message, Debug)]
#[rtype(result = "Option<Vec<u8>>")]
pub struct GetAvatar {
    pub hash: String,
}

/// Does some member of the zone wear the avatar file `hash`?
#[derive(Message, Debug)]
#[rtype(result = "bool")]
pub struct Wears {
    pub hash: String,
}

/// The body a member wears (the default avatar's when it brought none).
#[derive(Message, Debug)]
#[rtype(result = "Option<std::sync::Arc<world::body::Body>>")]
pub struct GetBody {
    pub id: AvatarId,
}

/// The avatar file a member wears, fetched from the cluster's store and
/// checked, for the zone to keep and the member's drone to wear.
#[derive(Message)]
#[rtype(result = "()")]
pub struct RemoteAvatar {
    pub id: AvatarId,
    pub bytes: Vec<u8>,
    pub accepted: avatars::Accepted,
}

/// A member's intent, for the zone to apply in its one order.
#[derive(Message, Debug)]
#[rtype(result = "()")]
pub struct ApplyIntent {
    pub id: AvatarId,
    pub msg: net::IntentMsg,
}

/// Where a member steered by the host looks (its input's head angles,
/// clamped), for the host's animation of it.
#[derive(Message, Debug)]
#[rtype(result = "()")]
pub struct Look {
    pub id: AvatarId,
    pub yaw_deg: f32,
    pub pitch_deg: f32,
}

/// A member is gone.
#[derive(Message, Debug)]
#[rtype(result = "()")]
pub struct Leave {
    pub id: AvatarId,
    pub reason: LeaveReason,
    /// The connection that ended: a member that resumed on another one
    /// stays.
    pub conn: u64,
}

/// A member's pilot sent a new state.
#[derive(Message, Debug)]
#[rtype(result = "()")]
pub struct UpdateState {
    pub id: AvatarId,
    pub state: AvatarState,
    /// Who the member's session has sent it to already, sorted (its near
    /// band, [`crate::conn::nearby`]).
    pub sent: Vec<AvatarId>,
}

/// Tell every member the host is going away, and admit nobody new.
/// Answers with the number of members told.
#[derive(Message, Debug)]
#[rtype(result = "usize")]
pub struct Shutdown {
    pub reason: String,
}

/// Release the store and stop: the last step of a host's shutdown, so
/// that the `--data` directory is free once [`crate::Host::shutdown`]
/// returns.
#[derive(Message, Debug)]
#[rtype(result = "()")]
pub struct Close;

/// A member's animated body as the host shows it: the pose, its joints in
/// the world, and the beam or the reached palm of a gesture.
#[derive(Message, Debug)]
#[rtype(result = "Option<Animation>")]
pub struct GetAnimation {
    pub id: AvatarId,
}

#[derive(Debug, Clone)]
pub struct Animation {
    pub pose: world::anim::Pose,
    pub world: world::anim::World,
    pub beam: Option<(glam::Vec3, glam::Vec3)>,
    pub palm: Option<(glam::Vec3, bool)>,
    pub sitting: bool,
}

/// A round trip to a member measured (by the session's pings).
#[derive(Message, Debug)]
#[rtype(result = "()")]
pub struct Rtt {
    pub id: AvatarId,
    pub rtt_s: f64,
}

/// Figures for status lines and the placeholder page.
#[derive(Message, Debug)]
#[rtype(result = "ZoneStats")]
pub struct GetStats;

#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct ZoneStats {
    pub members: Vec<Member>,
    pub joins: u64,
    pub states_relayed: u64,
}

/// Timing and limits the zone announces in every welcome.
#[derive(Debug, Clone)]
pub struct ZoneConfig {
    pub token: Option<String>,
    pub capacity: usize,
    pub heartbeat_ms: u32,
    pub timeout_ms: u32,
    pub max_message_bytes: u32,
    pub reckoning: Policy,
    /// The zone's contents, with the stored changes already replayed
    /// ([`restore`]).
    pub room: Room,
    /// Who hears of whom, and how often.
    pub interest: Interest,
    /// The zone's password, if it has one.
    pub password: Option<String>,
    /// How long a member whose connection dropped is held for a resume
    /// (zero: it leaves at once).
    pub resume_window: Duration,
}

/// A fresh resume token: 128 random bits from the OS-seeded generator, in
/// hex.
fn resume_token() -> String {
    format!("{:032x}", rand::random::<u128>())
}

/// The room `world` describes, with every change the store holds replayed
/// onto it in order. Changes to objects the world no longer has are
/// skipped, with a warning.
pub fn restore(mut room: Room, store: &Store) -> Result<Room, crate::host::store::StoreError> {
    let changes = store.changes()?;
    let mut skipped = 0;
    for a in &changes {
        if !room.redo(a) {
            skipped += 1;
        }
    }
    if skipped > 0 {
        tracing::warn!(
            skipped,
            "stored changes name objects this world does not have"
        );
    }
    tracing::info!(changes = changes.len(), "room restored");
    Ok(room)
}

/// How often the host animates every member (30 frames a second: what
/// viewers are streamed).
const ANIMATE_EVERY: Duration = Duration::from_millis(33);

/// How often watchers get everyone's pose.
const POSES_EVERY: Duration = Duration::from_millis(50);

/// How often the relay looks at where everyone stands: who came into
/// someone's range.
const INTEREST_EVERY: Duration = Duration::from_millis(250);

/// How often the relay sends the held-back states whose interval is up:
/// often, so that each goes out soon after its own interval, and the far
/// band's traffic (most of a full room's) flows evenly instead of in a
/// burst per [`INTEREST_EVERY`] that the near band's states queue behind.
const FAR_EVERY: Duration = Duration::from_millis(20);

/// How long a far-band state may wait for its receiver's next write before
/// the zone has it written (at its next [`FAR_EVERY`] pass: 40–60 ms),
/// against the band's half a second between updates, which the drones
/// predict across in the sender's time anyway. Nine in ten of a full room's states
/// are the far band's; sent on their own, each was a write, a wake of the
/// writer and one of the reader at the other end, and the near band's
/// states, due at once, queued behind them on both cores (docs/load.md,
/// "Deferred far states"). Waiting, most go out with a voice frame or a
/// near state the member gets anyway.
const DEFER_FOR: Duration = Duration::from_millis(40);

/// Speaker levels older than this (seconds) are not shown.
const SPEAKING_STALE_S: f64 = 0.5;

/// How often each member hears where the host's drone of it stands.
const ECHO_EVERY: Duration = Duration::from_secs(1);

/// How often a cluster's host looks for hosts fallen silent.
const EXPIRE_EVERY: Duration = Duration::from_millis(50);

/// How many records nobody holds the first host forgets a beat, at most
/// ([`Zone::tidy_records`]).
const TIDY_MOST: usize = 64;

pub struct Zone {
    cfg: ZoneConfig,
    /// `None` once closed.
    store: Option<Store>,
    roster: Roster<Conn>,
    closing: bool,
    joins: u64,
    states_relayed: u64,
    /// Members sent far-band states that may wait for their next write
    /// (`Conn::send_deferred`): [`Zone::far_pass`] has them written once
    /// they have waited [`DEFER_FOR`].
    deferred: std::collections::HashSet<AvatarId>,
    drones: HashMap<AvatarId, Drone>,
    t0: Instant,
    /// Worn by members who bring no avatar.
    default_body: Arc<world::body::Body>,
    room: Room,
    animator: crate::host::animation::Animator,
    /// Members who asked for pose frames (the viewer page).
    watchers: std::collections::BTreeSet<AvatarId>,
    relay: Relay,
    /// Who the mixer last heard talking, and when (zone time, seconds).
    speaking: (Vec<net::Speaking>, f64),
    /// The other hosts serving this zone, when it is served by a cluster.
    cluster: Option<ZoneLink>,
    /// The mixer, told of the other hosts' members (where they stand, when
    /// they go) so that this host's listeners hear them placed.
    audio: Option<Addr<crate::host::mixer::Audio>>,
    /// Members of hosts that died, held for the resume window: they may
    /// come back to any host with their resume token, on their seat.
    orphans: std::collections::BTreeMap<AvatarId, Orphan>,
    /// This zone's address, for the tasks it starts to answer to.
    me: Option<Addr<Zone>>,
    /// Who is connected here and where, for the sessions' threads to relay
    /// the near band from.
    nearby: Arc<Nearby>,
    /// The roster's generation [`Zone::nearby`] was last told of.
    nearby_generation: Option<u64>,
}

/// A member whose host died, as it was when the host fell silent.
#[derive(Debug, Clone)]
struct Orphan {
    member: Member,
    /// As the rules saw it last (to stand it up if it does not come back).
    actor: RoomActor,
    host: String,
    /// Zone time (seconds) after which it is gone for good.
    until_s: f64,
}

impl Zone {
    #[must_use]
    pub fn new(cfg: ZoneConfig, store: Store) -> Self {
        let roster =
            Roster::new(cfg.capacity, cfg.token.clone()).with_password(cfg.password.clone());
        let room = cfg.room.clone();
        Self {
            nearby: Arc::new(Nearby::new(cfg.interest.near_m)),
            nearby_generation: None,
            relay: Relay::new(cfg.interest),
            speaking: (Vec::new(), 0.0),
            room,
            animator: crate::host::animation::Animator::default(),
            watchers: std::collections::BTreeSet::new(),
            cfg,
            store: Some(store),
            roster,
            closing: false,
            joins: 0,
            states_relayed: 0,
            deferred: std::collections::HashSet::new(),
            drones: HashMap::new(),
            t0: Instant::now(),
            default_body: Arc::new(world::hanim::default_avatar().body),
            cluster: None,
            audio: None,
            orphans: std::collections::BTreeMap::new(),
            me: None,
        }
    }

    /// Tells `audio` of remote members (a single host's sessions tell it
    /// of their own).
    #[must_use]
    pub fn with_audio(mut self, audio: Addr<crate::host::mixer::Audio>) -> Self {
        self.audio = Some(audio);
        self
    }

    /// Who is connected here and where they stand, as the zone publishes
    /// it for the sessions (see [`crate::conn::nearby`]).
    #[must_use]
    pub fn nearby(&self) -> Arc<Nearby> {
        self.nearby.clone()
    }

    /// Tells [`Zone::nearby`] where everyone connected here stands now,
    /// and who that is if it changed.
    fn publish_nearby(&mut self) {
        let generation = self.roster.generation();
        if self.nearby_generation != Some(generation) {
            self.nearby_generation = Some(generation);
            self.nearby.publish_conns(
                self.roster
                    .reachable()
                    .map(|(id, conn)| (id, conn.clone()))
                    .collect(),
            );
        }
        self.nearby.publish_places(
            self.roster
                .reachable()
                .filter_map(|(id, _)| Some((id, self.relay.position(id)?)))
                .collect(),
        );
    }

    fn remote(&self, id: AvatarId) -> bool {
        self.roster.contains(id) && !self.roster.is_here(id)
    }

    /// Serves the zone together with the other hosts of a cluster.
    #[must_use]
    pub fn with_cluster(mut self, link: ZoneLink) -> Self {
        self.cluster = Some(link);
        self
    }

    /// The member's session, when it is connected to this host (not away,
    /// not on another host).
    fn local(&self, id: AvatarId) -> Option<&Conn> {
        self.roster.handle(id)
    }

    /// Every member connected to this host.
    fn locals(&self) -> impl Iterator<Item = &Conn> {
        self.roster.handles()
    }

    /// Tells the other hosts (when in a cluster).
    fn say(&self, event: BusEvent) {
        if let Some(link) = &self.cluster {
            link.say(event);
        }
    }

    /// This host's members, for a cluster heartbeat: those held away for a
    /// resume too, since they are still members (a beat without one would
    /// tell the other hosts it left).
    fn beat(&self) {
        let members = self
            .roster
            .snapshot_except(0)
            .into_iter()
            .filter(|m| self.roster.is_here(m.id))
            .collect();
        self.say(BusEvent::Beat { members });
    }

    /// Drops the members of hosts fallen silent.
    fn expire_hosts(&mut self, ctx: &mut Context<Self>) {
        let now = self.now_s();
        let Some(link) = &mut self.cluster else {
            return;
        };
        for (host, changes) in link.peers.expire(now) {
            tracing::warn!(host = %host, members = changes.len(), "cluster host fell silent; its members are gone");
            for c in changes {
                self.remote_change(c, &host);
            }
        }
        self.expire_orphans(now, ctx);
        let refused = match &mut self.cluster {
            Some(link) => link.log.ledger.expire(now),
            None => Vec::new(),
        };
        for a in refused {
            self.answer(a);
        }
    }

    /// Members of dead hosts not back within the resume window are gone
    /// for good: the first host left forgets their memberships and stands
    /// them up — unless one was taken back meanwhile (by a host that never
    /// knew it, through its record, its `Took` maybe not here yet).
    fn expire_orphans(&mut self, now: f64, ctx: &mut Context<Self>) {
        let Some(link) = &self.cluster else {
            return;
        };
        let first = link.peers.first();
        let gone: Vec<AvatarId> = self
            .orphans
            .iter()
            .filter(|(_, o)| o.until_s <= now)
            .map(|(id, _)| *id)
            .collect();
        for id in gone {
            let Some(o) = self.orphans.remove(&id) else {
                continue;
            };
            tracing::info!(id, name = %o.member.name, "a member of a dead host did not come back");
            if first {
                self.forget(ctx, id, o.host, Some(o.actor));
            }
        }
    }

    /// Deletes member `id`'s record if it still names `holder` (a
    /// compare-and-set: a host that took the member back meanwhile keeps
    /// it) and, unless it was taken back, stands the member up through the
    /// log if the room seats it: as `actor` when this host saw it last, else
    /// where its drone has it.
    fn forget(
        &self,
        ctx: &mut Context<Self>,
        id: AvatarId,
        holder: String,
        actor: Option<RoomActor>,
    ) {
        let Some(link) = &self.cluster else {
            return;
        };
        let members = link.members.clone();
        let expired = async move { members.expire(id, &holder).await };
        ctx.spawn(expired.into_actor(self).map(move |expired, act, _| {
            if let Some(link) = &mut act.cluster {
                link.records.tidied(id);
            }
            if expired == crate::cluster::members::Expired::Held || act.roster.contains(id) {
                tracing::info!(
                    id,
                    "a member of a dead host was taken back before it was forgotten"
                );
                return;
            }
            let seated = act.room.seat_of(id).is_some();
            tracing::info!(id, seated, "forgot a member nobody holds");
            if seated && let Some(link) = &act.cluster {
                let actor = actor.unwrap_or_else(|| act.actor(id));
                link.log.put(actor, 0, Intent::Stand);
            }
        }));
    }

    /// Members this host never held and nobody will take back: an orphan
    /// whose window passed with no host left that held it (its host died,
    /// then the host that held it), a record whose host died with nobody
    /// to notice, one left from an earlier run under this host's id. The
    /// first host of the zone, once it has heard every live host (as the
    /// hello of an unknown member waits to), deletes such a record when it
    /// has stayed so for that long again, and stands its member up if the
    /// room still seats it.
    fn tidy_records(&mut self, ctx: &mut Context<Self>) {
        let now = self.now_s();
        let window = self.cfg.resume_window;
        let (roster, orphans) = (&self.roster, &self.orphans);
        let Some(link) = &mut self.cluster else {
            return;
        };
        let settle = link.settled_s();
        if now < settle {
            return;
        }
        let sweep = crate::cluster::members::Sweep {
            now_ms: crate::cluster::members::unix_ms(),
            window,
            linger_ms: (settle * 1000.0) as u64,
            me: &link.host_id,
            act: link.peers.first(),
            most: TIDY_MOST,
        };
        let peers = &link.peers;
        let due = link.records.sweep(
            &sweep,
            |id| roster.contains(id) || orphans.contains_key(&id),
            |h| peers.hosts().any(|p| p == h),
        );
        for (id, holder) in due {
            self.forget(ctx, id, holder, None);
        }
    }

    /// Applies what the bus said about a member of another host (`host`).
    fn remote_change(&mut self, change: Change, host: &str) {
        match change {
            Change::Join(m) => {
                if self.roster.is_here(m.id) {
                    // Ours, whatever that host says (it has not heard that
                    // we took it back yet).
                    if let Some(link) = &mut self.cluster {
                        link.peers.take(m.id);
                    }
                    return;
                }
                if self.roster.contains(m.id) {
                    return;
                }
                self.orphans.remove(&m.id);
                let body = self.default_body.clone();
                self.animator.add(m.id, &body);
                self.relay.join(m.id);
                let member = self.roster.insert(
                    m.id,
                    m.name.clone(),
                    m.avatar.clone(),
                    body,
                    Link::Elsewhere,
                );
                tracing::info!(id = m.id, name = %m.name, "remote member joined");
                if let Some(hash) = &m.avatar {
                    self.fetch_avatar(m.id, hash);
                }
                if let (Some(audio), Some(host)) = (
                    &self.audio,
                    self.cluster.as_ref().and_then(|c| c.peers.owner(m.id)),
                ) {
                    audio.do_send(crate::host::mixer::RemoteTalker {
                        id: m.id,
                        host: host.to_string(),
                    });
                }
                self.broadcast_except(m.id, ServerMsg::MemberJoined(member));
                if let Some(state) = m.state {
                    self.take_state(m.id, state, &[]);
                }
            }
            Change::State(s) => {
                self.take_state(s.id, s.state, &[]);
            }
            // Its host stands it up (through the log) if it sat.
            Change::Leave(l) => self.remove_member(l.id, l.reason, false),
            // Nobody on its host can stand it up; it may come back to any
            // host within the resume window, on its seat: held till then
            // (the first host left stands it up if it does not).
            Change::Gone(l) => {
                let window = self.cfg.resume_window.as_secs_f64();
                if window > 0.0
                    && let Some(member) = self.roster.member(l.id)
                {
                    let orphan = Orphan {
                        actor: self.actor(l.id),
                        member,
                        host: host.to_string(),
                        until_s: self.now_s() + window,
                    };
                    self.orphans.insert(l.id, orphan);
                    // So that a host that never heard of it (started
                    // after its host died) may take it in too.
                    if let Some(link) = &self.cluster {
                        link.members
                            .orphaned(l.id, host, crate::cluster::members::unix_ms());
                    }
                    self.remove_member(l.id, l.reason, false);
                } else {
                    let first = self.cluster.as_ref().is_some_and(|c| c.peers.first());
                    self.remove_member(l.id, l.reason, first);
                    if let Some(link) = &self.cluster
                        && first
                    {
                        link.members.release(l.id, host);
                    }
                }
            }
            Change::Took(m) => {
                if self.roster.is_here(m.id) {
                    self.send_elsewhere(m.id, host);
                    if let Some(state) = m.state {
                        self.take_state(m.id, state, &[]);
                    }
                } else {
                    self.remote_change(Change::Join(m), host);
                }
            }
            Change::Moved(m) => {
                if let Some(audio) = &self.audio {
                    audio.do_send(crate::host::mixer::RemoteTalker {
                        id: m.id,
                        host: host.to_string(),
                    });
                }
                if let Some(state) = m.state {
                    self.take_state(m.id, state, &[]);
                }
            }
        }
    }

    /// Dresses member `id` in the avatar file `hash`: from this host's
    /// store if it has it, else from the cluster's
    /// ([`crate::cluster::avatars`]); checked off the zone's thread, then
    /// worn ([`RemoteAvatar`]). Until then, and if it cannot be had (said
    /// in a warning), the member wears the default body here.
    fn fetch_avatar(&self, id: AvatarId, hash: &str) {
        let (Some(link), Some(me)) = (&self.cluster, self.me.clone()) else {
            return;
        };
        let kept = self
            .store
            .as_ref()
            .and_then(|s| s.avatar(hash).ok().flatten());
        let (avatars, hash) = (link.avatars.clone(), hash.to_string());
        tokio::spawn(async move {
            let bytes = match kept {
                Some(b) => b,
                None => match avatars.get(&hash, true).await {
                    Ok(b) => b,
                    Err(e) => {
                        tracing::warn!(id, error = %e, "a remote member's avatar is not to be had; it wears the default here");
                        return;
                    }
                },
            };
            let checked = tokio::task::spawn_blocking(move || {
                let accepted = avatars::check(&bytes);
                (bytes, accepted)
            })
            .await;
            match checked {
                Ok((bytes, Ok(accepted))) => me.do_send(RemoteAvatar {
                    id,
                    bytes,
                    accepted,
                }),
                Ok((_, Err(why))) => {
                    tracing::warn!(id, %why, "a remote member's avatar does not load here; it wears the default")
                }
                Err(e) => tracing::warn!(id, error = %e, "checking a remote avatar failed"),
            }
        });
    }

    /// A member of this host came back on another (`host`) with its resume
    /// token: it is that host's now. Nobody is told it left, since it did
    /// not; a connection it still had here is closed.
    fn send_elsewhere(&mut self, id: AvatarId, host: &str) {
        let conn = self.roster.current_conn(id);
        let Some((old, was_away)) = self.roster.send_elsewhere(id) else {
            return;
        };
        tracing::info!(id, host, was_away, "member resumed on another host");
        if !was_away {
            old.close(Closing {
                reason: format!(
                    "you reconnected to host '{host}' of this zone; this connection is closed"
                ),
            });
        }
        self.watchers.remove(&id);
        if let Some(audio) = &self.audio {
            if let Some(conn) = conn {
                audio.do_send(crate::host::mixer::Forget { id, conn });
            }
            audio.do_send(crate::host::mixer::RemoteTalker {
                id,
                host: host.to_string(),
            });
        }
    }

    /// Keeps a member's latest state and relays it to the local members
    /// whose interest it meets now (the relay holds it back for the rest).
    /// `sent` (sorted) have it already.
    fn take_state(&mut self, id: AvatarId, state: AvatarState, sent: &[AvatarId]) -> bool {
        if !self.roster.update(id, state) {
            return false;
        }
        let now = self.now_s();
        self.drones
            .entry(id)
            .or_insert_with(|| Drone::new(Model::Ours))
            .receive(state, now);
        // A local member's session tells the mixer itself.
        if let Some(audio) = &self.audio
            && self.remote(id)
        {
            audio.do_send(crate::host::mixer::Pose { id, state });
        }
        self.relay_state(id, state, now, sent);
        true
    }

    /// Sends a member's state to the local members whose interest it meets
    /// now, less `sent` (sorted), who have it.
    fn relay_state(&mut self, id: AvatarId, state: AvatarState, now: f64, sent: &[AvatarId]) {
        self.states_relayed += sent.len() as u64;
        let fanout = self.relay.fanout(id, &state, now, sent);
        let out = Outgoing::new(ServerMsg::State(PeerState { id, state }));
        for to in fanout.now {
            if let Some(h) = self.local(to) {
                h.send(&out);
                self.states_relayed += 1;
            }
        }
        for to in fanout.far {
            if let Some(h) = self.local(to) {
                h.send_deferred([&out]);
                self.states_relayed += 1;
                self.deferred.insert(to);
            }
        }
    }

    /// Removes a member (once) and tells the local others why it left. A
    /// sitter who leaves gets up, for everyone to see: on a host of its
    /// own, at once; in a cluster, through the zone's log, put in by one
    /// host (`stand_up`: this one).
    fn remove_member(&mut self, id: AvatarId, reason: LeaveReason, stand_up: bool) {
        if self.room.seat_of(id).is_some() {
            let actor = self.actor(id);
            match &self.cluster {
                None => {
                    if let Err(e) = self.apply(&actor, &Intent::Stand) {
                        tracing::warn!(id, error = %e, "cannot stand a leaving member up");
                    }
                }
                Some(link) if stand_up => {
                    link.log.put(actor, 0, Intent::Stand);
                }
                Some(_) => {}
            }
        }
        if let Some(audio) = &self.audio
            && self.remote(id)
        {
            // A remote talker has no connection here: any number does.
            audio.do_send(crate::host::mixer::Forget { id, conn: 0 });
        }
        self.drones.remove(&id);
        self.animator.remove(id);
        self.watchers.remove(&id);
        self.relay.leave(id);
        if let Some(entry) = self.roster.remove(id) {
            tracing::info!(id, name = %entry.name, reason = ?reason, "member left");
            self.broadcast_except(id, ServerMsg::MemberLeft(MemberLeft { id, reason }));
        }
    }

    /// A member of this host leaves for good: removed, and the other hosts
    /// told.
    fn depart(&mut self, id: AvatarId, reason: LeaveReason) {
        self.remove_member(id, reason, true);
        self.say(BusEvent::Left(MemberLeft { id, reason }));
        if let Some(link) = &self.cluster {
            link.members.release(id, &link.host_id);
        }
    }

    /// Holds a member whose connection `conn` dropped for a resume: it no
    /// longer watches, and its avatar comes to rest where the host's drone
    /// shows it now, for everyone (its last state would otherwise carry it
    /// on walking in every drone until it came back).
    fn hold_away(&mut self, id: AvatarId, conn: u64) {
        if !self.roster.set_away(id, conn) {
            return;
        }
        self.watchers.remove(&id);
        let now = self.now_s();
        let Some(rest) = self.drones.get_mut(&id).and_then(|d| d.halt(now)) else {
            return;
        };
        self.roster.update(id, rest);
        self.relay_state(id, rest, now, &[]);
        self.say(BusEvent::State(PeerState { id, state: rest }));
    }

    fn now_s(&self) -> f64 {
        self.t0.elapsed().as_secs_f64()
    }

    /// Everyone's pose, to the watchers: each gets the avatars it hears of
    /// (everyone, until it has a place of its own).
    fn send_poses(&self) {
        if self.watchers.is_empty() {
            return;
        }
        let time_ms = u64::try_from(self.t0.elapsed().as_millis()).unwrap_or(u64::MAX);
        let avatars = self.animator.frame();
        // Levels the mixer has not refreshed lately are stale (the mixer
        // stopped, or lags): nobody is shown talking from them.
        let speaking: &[net::Speaking] = if self.now_s() - self.speaking.1 < SPEAKING_STALE_S {
            &self.speaking.0
        } else {
            &[]
        };
        for id in &self.watchers {
            let Some(out) = self.local(*id) else {
                continue;
            };
            let avatars = avatars
                .iter()
                .filter(|a| self.relay.hears(*id, a.id))
                .cloned()
                .collect();
            let speaking = speaking
                .iter()
                .filter(|s| self.relay.hears(*id, s.id))
                .copied()
                .collect();
            out.send(&Outgoing::new(ServerMsg::Poses(net::PoseFrame {
                time_ms,
                avatars,
                speaking,
            })));
        }
    }

    /// The relay's periodic pass: the latest state of every avatar that
    /// came into someone's range.
    fn interest_tick(&mut self) {
        let now = self.now_s();
        let positions: Vec<(AvatarId, glam::Vec3)> = self
            .drones
            .iter()
            .filter_map(|(id, d)| Some((*id, d.pose(now)?.0)))
            .collect();
        let came = self.relay.tick(positions);
        self.send_latest(came, false);
    }

    /// Held-back states whose interval is up, deferred; and the deferred
    /// states that have waited [`DEFER_FOR`], written.
    fn far_pass(&mut self) {
        let roster = &self.roster;
        self.deferred.retain(|id| {
            roster
                .handle(*id)
                .is_some_and(|h| h.wake_deferred(DEFER_FOR))
        });
        let due = self.relay.due(self.now_s());
        self.send_latest(due, true);
        self.publish_nearby();
    }

    /// Sends each `(to, about)`: `about`'s latest state to `to`, encoded
    /// once for all its receivers and queued for each receiver at once;
    /// with `defer`, for its next write ([`DEFER_FOR`]).
    fn send_latest(&mut self, mut pairs: Vec<(AvatarId, AvatarId)>, defer: bool) {
        if pairs.is_empty() {
            return;
        }
        pairs.sort_unstable();
        let mut msgs: HashMap<AvatarId, Outgoing> = HashMap::new();
        for (to, abouts) in pairs.chunk_by(|a, b| a.0 == b.0).map(|c| (c[0].0, c)) {
            let Some(out) = self.roster.handle(to) else {
                continue;
            };
            for (_, about) in abouts {
                if let Some(state) = self.roster.state(*about) {
                    msgs.entry(*about).or_insert_with(|| {
                        Outgoing::new(ServerMsg::State(PeerState { id: *about, state }))
                    });
                }
            }
            let batch: Vec<&Outgoing> = abouts.iter().filter_map(|(_, a)| msgs.get(a)).collect();
            self.states_relayed += batch.len() as u64;
            if defer {
                out.send_deferred(batch);
                self.deferred.insert(to);
            } else {
                out.send_all(batch);
            }
        }
    }

    /// A member as the rules see it: where its drone stands now, and the
    /// reach of its own arms.
    fn actor(&self, id: AvatarId) -> RoomActor {
        let now = self.now_s();
        let (pos, heading) = self
            .drones
            .get(&id)
            .and_then(|d| d.pose(now))
            .unwrap_or((glam::Vec3::ZERO, 0.0));
        let mut actor = RoomActor::average(id, pos, heading);
        if let Some(body) = self.roster.body(id) {
            let m = body.measures();
            let reach = m.upper_arm + m.forearm + 0.5 * m.hand;
            let shoulder = [world::body::Part::LShoulder, world::body::Part::RShoulder]
                .iter()
                .filter_map(|p| body.rest.get(p).map(|v| v.y))
                .fold(0.0f32, f32::max);
            if reach > 0.3 && shoulder > 0.5 {
                actor.reach_m = reach;
                actor.shoulder_height = shoulder;
                if m.shoulder_width > 0.1 {
                    actor.shoulder_width = m.shoulder_width;
                }
            }
        }
        actor
    }

    /// Applies an intent in the zone's one order: validates, stores (before
    /// anyone hears of it), and tells everyone. On a store failure the room
    /// is put back and the intent refused. (In a cluster, only gestures
    /// come here: the zone's log orders and keeps every other change.)
    fn apply(&mut self, actor: &RoomActor, intent: &Intent) -> Result<Applied, Refusal> {
        let before = (!matches!(intent, Intent::Express { .. })).then(|| self.room.clone());
        let applied = self.room.apply(actor, intent)?;
        if let Some(before) = before {
            let stored = match &self.store {
                Some(store) => store.append_change(&applied).map_err(|e| e.to_string()),
                None => Err("the host is shutting down".to_string()),
            };
            if let Err(why) = stored {
                tracing::error!(error = %why, "cannot store a change");
                self.room = before;
                return Err(Refusal::HostFailure(why));
            }
        }
        if let Some(g) = &applied.gesture {
            let now = self.now_s();
            self.animator
                .gesture(actor.id, g, &self.room, &self.drones, now);
        }
        if matches!(intent, Intent::Express { .. }) {
            self.say(BusEvent::Gesture(applied.clone()));
        }
        let msg = Outgoing::new(ServerMsg::Changed(applied.clone()));
        for out in self.locals() {
            out.send(&msg);
        }
        Ok(applied)
    }

    /// Tells each member where the host's drone of it stands.
    fn echo(&mut self) {
        let now = self.now_s();
        for (id, drone) in &self.drones {
            let (Some((pos_world, heading)), Some(out)) = (drone.pose(now), self.local(*id)) else {
                continue;
            };
            out.send(&Outgoing::new(ServerMsg::DroneEcho(DroneEcho {
                time_us: drone.sender_time_us(now),
                pos_world,
                heading,
            })));
        }
    }

    fn broadcast_except(&self, id: AvatarId, msg: ServerMsg) -> u64 {
        let msg = Outgoing::new(msg);
        let mut n = 0;
        for out in self.roster.others(id) {
            out.send(&msg);
            n += 1;
        }
        n
    }
}

impl Actor for Zone {
    type Context = Context<Self>;

    fn started(&mut self, ctx: &mut Self::Context) {
        self.me = Some(ctx.address());
        ctx.run_interval(ECHO_EVERY, |act, _| act.echo());
        ctx.run_interval(ANIMATE_EVERY, |act, _| {
            let now = act.now_s();
            // Only avatars some watcher hears of are shown (and busy ones
            // must go on): nobody watching, nothing to draw.
            let (watchers, relay) = (&act.watchers, &act.relay);
            act.animator.tick(&act.drones, now, |id| {
                watchers.iter().any(|w| relay.hears(*w, id))
            });
        });
        ctx.run_interval(POSES_EVERY, |act, _| act.send_poses());
        ctx.run_interval(INTEREST_EVERY, |act, _| act.interest_tick());
        ctx.run_interval(FAR_EVERY, |act, _| act.far_pass());
        if let Some(link) = &self.cluster {
            ctx.run_interval(link.beat_every, |act, _| act.beat());
            ctx.run_interval(EXPIRE_EVERY, |act, ctx| act.expire_hosts(ctx));
            ctx.run_interval(link.beat_every, |act, ctx| act.tidy_records(ctx));
            self.beat();
        }
    }
}

impl Handler<Join> for Zone {
    type Result = ResponseActFuture<Self, Result<Welcome, Reject>>;

    /// Admits the member, tells the others, and answers with the welcome
    /// holding everyone else's latest state. In a cluster, a hello with a
    /// resume token first claims the membership in the zone's bucket
    /// ([`crate::cluster::members`]): it may be held by any host, and of two claims
    /// at once one wins.
    fn handle(&mut self, msg: Join, _ctx: &mut Self::Context) -> Self::Result {
        let claim = match (&self.cluster, msg.hello.resume.as_deref()) {
            (Some(link), Some(token)) if !self.closing => crate::cluster::members::token_id(token)
                .map(|id| {
                    (
                        link.members.clone(),
                        link.host_id.clone(),
                        id,
                        token.to_string(),
                        link.settled_s(),
                    )
                }),
            _ => None,
        };
        let Some((members, host, id, token, settled_s)) = claim else {
            return Box::pin(fut::ready(self.join_now(msg)));
        };
        let known = self
            .roster
            .member(id)
            .or_else(|| self.orphans.get(&id).map(|o| o.member.clone()))
            .map(|m| crate::cluster::members::Known {
                name: m.name,
                avatar: m.avatar,
            });
        // A host that has listened to the bus for less than the cluster's
        // timeout may not have heard every live host's beat yet: it cannot
        // tell a member of a live host it has not heard of from one whose
        // host died unnoticed. The resume of a member it does not know
        // (and whose record does not say orphaned) waits until it can, and
        // a beat longer: a host that died just before this one started has
        // been found silent by the others by then, and its members'
        // records marked orphaned.
        let unsure = if known.is_some() {
            Duration::ZERO
        } else {
            Duration::from_secs_f64((settled_s - self.now_s()).max(0.0))
        };
        let window = self.cfg.resume_window;
        let new_token = crate::cluster::members::token(id);
        let claimed = async move {
            if !unsure.is_zero()
                && !members
                    .peek(id)
                    .await
                    .is_some_and(|r| r.orphaned_within(window, crate::cluster::members::unix_ms()))
            {
                tokio::time::sleep(unsure).await;
            }
            let got = members.claim(id, &token, &new_token, &host, known).await;
            (got, new_token)
        };
        Box::pin(
            claimed
                .into_actor(self)
                .map(move |(got, new_token), act, _| act.join_claimed(msg, id, got, new_token)),
        )
    }
}

impl Zone {
    /// A resuming hello after its claim: the member back here (from this
    /// host, another, or a dead one), or a fresh join when nobody holds it.
    fn join_claimed(
        &mut self,
        mut msg: Join,
        id: AvatarId,
        got: crate::cluster::members::Claim,
        token: String,
    ) -> Result<Welcome, Reject> {
        use crate::cluster::members::Claim;
        if self.closing {
            return Err(Reject::new(RejectReason::ShuttingDown));
        }
        let old = match got {
            Claim::Won(old) => old,
            Claim::NotHeld => return self.join_now(msg),
            Claim::Lost | Claim::Superseded => {
                tracing::info!(id, outcome = ?got, "a resume token another connection used first");
                return Err(Reject::new(RejectReason::TakenBack));
            }
            Claim::Failed(why) => {
                tracing::error!(id, error = %why, "cannot claim a membership");
                return Err(Reject::new(RejectReason::HostFailure(format!(
                    "cannot reach the zone's memberships ({why}); try again"
                ))));
            }
        };
        self.roster.admit_resume(&msg.hello).map_err(Reject::new)?;
        if self.roster.is_here(id) {
            return self.resume(id, msg, token);
        }
        if self.roster.contains(id) {
            return self.take_over(id, msg, token);
        }
        if let Some(orphan) = self.orphans.remove(&id) {
            return Ok(self.take_orphan(orphan.member, msg, token));
        }
        // A member of a host that died before this one heard of it: an
        // orphan all the same, while its record says so.
        if let (Some(name), true) = (
            &old.name,
            old.orphaned_within(self.cfg.resume_window, crate::cluster::members::unix_ms()),
        ) {
            let member = Member {
                id,
                name: name.clone(),
                state: None,
                avatar: old.avatar.clone(),
            };
            return Ok(self.take_orphan(member, msg, token));
        }
        // The record outlived its member (gone for good meanwhile, or its
        // host died with nobody left to notice): this host's claim is
        // void, and the hello joins afresh. A seat the member still holds
        // in the room, nobody will free but this host.
        if let Some(link) = &self.cluster {
            tracing::info!(id, holder = %old.host, "a resume token of a member nobody holds; joining afresh");
            link.members.release(id, &link.host_id);
            if self.room.seat_of(id).is_some() {
                link.log.put(self.actor(id), 0, Intent::Stand);
            }
        }
        msg.hello.resume = None;
        self.join_now(msg)
    }

    /// A member of another (live or not yet silent) host back here: this
    /// host's now, for everyone else the same member as before.
    fn take_over(&mut self, id: AvatarId, msg: Join, token: String) -> Result<Welcome, Reject> {
        let vanished = || Reject::new(RejectReason::HostFailure("the member vanished".into()));
        let out = msg.out.clone();
        if !self.roster.take_here(id, msg.out, msg.conn, token.clone()) {
            return Err(vanished());
        }
        if let Some(link) = &mut self.cluster {
            link.peers.take(id);
        }
        if let Some(audio) = &self.audio {
            // A remote talker until now: its session here listens anew.
            audio.do_send(crate::host::mixer::Forget { id, conn: 0 });
        }
        if msg.hello.watch {
            self.watchers.insert(id);
        }
        let member = self.roster.member(id).ok_or_else(vanished)?;
        tracing::info!(id, name = %member.name, "member resumed from another host");
        self.say(BusEvent::Took(member.clone()));
        let members = self.roster.snapshot_except(id);
        Ok(self.welcome(&out, id, member.name, members, token, true))
    }

    /// A member of a dead host back here within the resume window: the
    /// same id, name and seat, where it stood (as this host held it, or,
    /// when it never knew the member, where its pilot says next); this
    /// host's members hear it come back, and the other hosts take it as
    /// this host's.
    fn take_orphan(&mut self, m: Member, msg: Join, token: String) -> Welcome {
        let id = m.id;
        if let Some(audio) = &self.audio {
            audio.do_send(crate::host::mixer::Forget { id, conn: 0 });
        }
        let body = self.default_body.clone();
        self.animator.add(id, &body);
        self.relay.join(id);
        if msg.hello.watch {
            self.watchers.insert(id);
        }
        let out = msg.out.clone();
        let member = self.roster.insert(
            id,
            m.name.clone(),
            m.avatar.clone(),
            body,
            Link::here(msg.out, msg.conn, token.clone()),
        );
        tracing::info!(id, name = %m.name, "member of a dead host resumed here");
        if let Some(hash) = &m.avatar {
            self.fetch_avatar(id, hash);
        }
        self.broadcast_except(id, ServerMsg::MemberJoined(member));
        if let Some(state) = m.state {
            self.take_state(id, state, &[]);
        }
        let announced = self.roster.member(id).unwrap_or(m);
        self.say(BusEvent::Took(announced.clone()));
        let members = self.roster.snapshot_except(id);
        self.welcome(&out, id, announced.name, members, token, true)
    }

    /// Refuses a new member the name of a member of a dead host that may
    /// come back under it within the resume window: one held here, or one
    /// whose record says so (this host may have started after its host
    /// died). Not to the member `hello`'s resume token names, though: that
    /// is the member coming back (its token is checked when it is claimed).
    fn not_an_orphans(&self, name: &str, hello: &net::Hello) -> Result<(), Reject> {
        let lower = name.to_lowercase();
        let resuming = hello
            .resume
            .as_deref()
            .and_then(crate::cluster::members::token_id);
        if self
            .orphans
            .iter()
            .any(|(id, o)| Some(*id) != resuming && o.member.name.to_lowercase() == lower)
            || self.cluster.as_ref().is_some_and(|link| {
                link.records.holds_name(
                    name,
                    resuming,
                    self.cfg.resume_window,
                    crate::cluster::members::unix_ms(),
                )
            })
        {
            return Err(Reject::new(RejectReason::BadName(net::NameProblem::Taken(
                name.to_string(),
            ))));
        }
        Ok(())
    }

    /// A resume token for member `id`: in a cluster one that names it, with
    /// its record put in the zone's bucket, so it works on any host.
    /// Its record holds what another host needs to take the member in
    /// without having known it: `name` and `avatar`.
    fn fresh_token(&self, id: AvatarId, name: &str, avatar: Option<&str>) -> String {
        match &self.cluster {
            Some(link) => {
                let token = crate::cluster::members::token(id);
                link.members.put(id, &link.host_id, &token, name, avatar);
                token
            }
            None => resume_token(),
        }
    }

    /// Admits a hello now: a member here resuming, or a new member.
    fn join_now(&mut self, msg: Join) -> Result<Welcome, Reject> {
        if self.closing {
            return Err(Reject::new(RejectReason::ShuttingDown));
        }
        if let Some(id) = self.roster.resumable(&msg.hello) {
            let (name, avatar) = self
                .roster
                .member(id)
                .map(|m| (m.name, m.avatar))
                .unwrap_or_default();
            let token = self.fresh_token(id, &name, avatar.as_deref());
            return self.resume(id, msg, token);
        }
        // The token, capacity and name first: nobody gets a file parsed
        // before they may join.
        let name = self.roster.admit(&msg.hello).map_err(Reject::new)?;
        self.not_an_orphans(&name, &msg.hello)?;
        let worn = match (&msg.hello.avatar, msg.checked) {
            (None, _) => None,
            (Some(bytes), Some(accepted)) => Some((accepted, bytes)),
            (Some(bytes), None) => {
                let accepted = avatars::check(bytes).map_err(|why| {
                    tracing::info!(name = %name, %why, "avatar refused");
                    Reject::new(RejectReason::BadAvatar(why))
                })?;
                for w in &accepted.warnings {
                    tracing::debug!(name = %name, warning = %w, "avatar");
                }
                Some((accepted, bytes))
            }
        };
        let store = self
            .store
            .as_ref()
            .ok_or_else(|| Reject::new(RejectReason::ShuttingDown))?;
        // In a cluster, ids come from this host's reserved block, so that
        // no two hosts hand out the same one.
        let id = match &mut self.cluster {
            Some(link) => link.ids.take().ok_or_else(|| {
                tracing::error!("this host's block of avatar ids is spent");
                Reject::new(RejectReason::HostFailure(
                    "this host's block of avatar ids is spent; restart it to reserve a new one"
                        .to_string(),
                ))
            })?,
            None => store.next_avatar_id().map_err(|e| {
                tracing::error!(error = %e, "cannot allocate an avatar id");
                Reject::new(RejectReason::HostFailure(e.to_string()))
            })?,
        };
        let (hash, body) = match worn {
            Some((accepted, bytes)) => {
                store.put_avatar(&accepted.hash, bytes).map_err(|e| {
                    tracing::error!(error = %e, "cannot keep an avatar file");
                    Reject::new(RejectReason::HostFailure(e.to_string()))
                })?;
                if let Some(link) = &self.cluster {
                    let (avatars, hash, bytes) =
                        (link.avatars.clone(), accepted.hash.clone(), bytes.clone());
                    tokio::spawn(async move {
                        if let Err(e) = avatars.put(&hash, &bytes).await {
                            tracing::warn!(hash, error = %e, "cannot share an avatar file: the other hosts show the default");
                        }
                    });
                }
                (Some(accepted.hash), accepted.body)
            }
            None => (None, self.default_body.clone()),
        };
        let members = self.roster.snapshot_except(id);
        self.animator.add(id, &body);
        self.relay.join(id);
        if msg.hello.watch {
            self.watchers.insert(id);
        }
        let token = self.fresh_token(id, &name, hash.as_deref());
        let out = msg.out.clone();
        let member = self.roster.insert(
            id,
            name.clone(),
            hash.clone(),
            body,
            Link::here(msg.out, msg.conn, token.clone()),
        );
        self.joins += 1;
        tracing::info!(id, name = %name, avatar = hash.as_deref().unwrap_or("default"), members = self.roster.len(), "member joined");
        self.say(BusEvent::Joined(member.clone()));
        self.broadcast_except(id, ServerMsg::MemberJoined(member));
        Ok(self.welcome(&out, id, name, members, token, false))
    }
}

impl Zone {
    /// The welcome, queued for the member before anything else the zone
    /// sends it (the session learns it from the answer to its join).
    fn welcome(
        &self,
        out: &Conn,
        id: AvatarId,
        name: String,
        members: Vec<Member>,
        resume_token: String,
        resumed: bool,
    ) -> Welcome {
        let welcome = Welcome {
            protocol: PROTOCOL_VERSION,
            you: id,
            name,
            members,
            heartbeat_ms: self.cfg.heartbeat_ms,
            timeout_ms: self.cfg.timeout_ms,
            max_message_bytes: self.cfg.max_message_bytes,
            reckoning: self.cfg.reckoning,
            room: self.room.clone(),
            resume_token,
            resumed,
            resume_window_ms: u32::try_from(self.cfg.resume_window.as_millis()).unwrap_or(u32::MAX),
        };
        out.send(&Outgoing::new(ServerMsg::Welcome(welcome.clone())));
        welcome
    }

    /// A member back on a new connection with its resume token: the same
    /// avatar, seat and place; the others are told nothing, since to them
    /// it never left. A connection it still had is closed.
    fn resume(&mut self, id: AvatarId, msg: Join, token: String) -> Result<Welcome, Reject> {
        self.roster.admit_resume(&msg.hello).map_err(Reject::new)?;
        let out = msg.out.clone();
        let (old, was_away) = self
            .roster
            .resume(id, msg.out, msg.conn, token.clone())
            .ok_or_else(|| Reject::new(RejectReason::HostFailure("the member vanished".into())))?;
        if !was_away {
            old.close(Closing {
                reason: "you reconnected on another connection; this one is closed".into(),
            });
        }
        if msg.hello.watch {
            self.watchers.insert(id);
        }
        let name = self
            .roster
            .names()
            .find(|(m, _)| *m == id)
            .map(|(_, n)| n.to_string())
            .unwrap_or_default();
        tracing::info!(id, name = %name, was_away, "member resumed");
        let members = self.roster.snapshot_except(id);
        Ok(self.welcome(&out, id, name, members, token, true))
    }
}

impl Handler<Leave> for Zone {
    type Result = ();

    /// Removes the member (once) and tells the others why it left. One
    /// whose connection dropped (rather than said goodbye or was expelled)
    /// is held away for the resume window first: its avatar stays where it
    /// was, brought to rest, and only if it does not come back are the
    /// others told (and the other hosts of a cluster, which go on seeing it
    /// in this host's beats meanwhile).
    fn handle(&mut self, msg: Leave, ctx: &mut Self::Context) {
        if !self.roster.is_current(msg.id, msg.conn) {
            // A connection the member has since replaced by resuming (or
            // not a member of this host at all).
            return;
        }
        let dropped = matches!(
            msg.reason,
            LeaveReason::Disconnected | LeaveReason::TimedOut | LeaveReason::Behind
        );
        if dropped && !self.closing && !self.cfg.resume_window.is_zero() {
            self.hold_away(msg.id, msg.conn);
            tracing::info!(id = msg.id, reason = ?msg.reason, "member away; held for a resume");
            let (id, conn, reason) = (msg.id, msg.conn, msg.reason);
            ctx.run_later(self.cfg.resume_window, move |act, _| {
                if act.roster.away_since(id, conn) {
                    act.depart(id, reason);
                }
            });
            return;
        }
        self.depart(msg.id, msg.reason);
    }
}

impl Handler<UpdateState> for Zone {
    type Result = ();

    /// Keeps the latest state for late joiners, relays it to those whose
    /// interest it meets now, and tells the other hosts.
    fn handle(&mut self, msg: UpdateState, _ctx: &mut Self::Context) {
        if self.local(msg.id).is_some() && self.take_state(msg.id, msg.state, &msg.sent) {
            self.say(BusEvent::State(PeerState {
                id: msg.id,
                state: msg.state,
            }));
        }
    }
}

impl Handler<ApplyIntent> for Zone {
    type Result = ();

    /// Applies a member's intent and answers it with its outcome. In a
    /// cluster, a change to a shared object goes into the zone's log
    /// instead, and is applied and answered when the log hands it back
    /// (`Handler<FromLog>`).
    fn handle(&mut self, msg: ApplyIntent, _ctx: &mut Self::Context) {
        if self.local(msg.id).is_none() {
            return;
        }
        let actor = self.actor(msg.id);
        let net::IntentMsg { seq, intent } = msg.msg;
        if let Some(link) = &self.cluster
            && !matches!(intent, Intent::Express { .. })
        {
            if !link.log.put(actor, seq, intent) {
                self.answer(Answer {
                    member: msg.id,
                    seq,
                    result: Err(Refusal::HostFailure(
                        "the host is shutting down".to_string(),
                    )),
                });
            }
            return;
        }
        let result = self.apply(&actor, &intent);
        self.answer(Answer {
            member: msg.id,
            seq,
            result,
        });
    }
}

impl Zone {
    /// Tells a member what became of its intent.
    fn answer(&self, a: Answer) {
        let outcome = match a.result {
            Ok(applied) => net::Outcome::Applied {
                object: applied.object,
                version: applied.version,
            },
            Err(reason) => net::Outcome::Refused {
                message: reason.to_string(),
                reason,
            },
        };
        if let Some(out) = self.local(a.member) {
            out.send(&Outgoing::new(ServerMsg::Outcome(net::IntentOutcome {
                seq: a.seq,
                outcome,
            })));
        }
    }
}

impl Handler<FromLog> for Zone {
    type Result = ();

    /// The zone's log, in its order: each entry applied to the room with
    /// the actor it names, as every host of the zone does, and told to
    /// this host's members; this host's own entries answered to their
    /// members once stored and applied ([`crate::cluster::log::ledger::Ledger`]).
    fn handle(&mut self, msg: FromLog, _ctx: &mut Self::Context) {
        let now = self.now_s();
        let Some(link) = &mut self.cluster else {
            return;
        };
        let answer = match msg {
            FromLog::Stored { n, member, seq } => link.log.ledger.stored(n, member, seq),
            FromLog::Unconfirmed {
                n,
                member,
                seq,
                reason,
            } => {
                tracing::debug!(n, member, seq, %reason, "intent not acked; waiting for its entry");
                link.log.ledger.unconfirmed(n, member, seq, now)
            }
            FromLog::Entry {
                stream_seq,
                entry,
                msg_id,
            } => {
                // Entries before the one caught up with at start are in
                // the room already.
                if stream_seq <= link.log.applied_seq {
                    return;
                }
                link.log.applied_seq = stream_seq;
                let result = crate::cluster::log::apply_entry(&mut self.room, &entry);
                let own = link.log.ours(&entry);
                link.log.maybe_snapshot(stream_seq, own, &self.room);
                let answer = link
                    .log
                    .own_number(&entry, msg_id.as_deref())
                    .and_then(|n| {
                        link.log.ledger.applied(
                            n,
                            Answer {
                                member: entry.actor.id,
                                seq: entry.seq,
                                result: result.clone(),
                            },
                        )
                    });
                match result {
                    Ok(applied) => {
                        if let Some(g) = &applied.gesture {
                            let now = self.now_s();
                            self.animator
                                .gesture(applied.actor, g, &self.room, &self.drones, now);
                        }
                        let out = Outgoing::new(ServerMsg::Changed(applied));
                        for h in self.locals() {
                            h.send(&out);
                        }
                    }
                    Err(why) => {
                        tracing::debug!(stream_seq, id = entry.actor.id, %why, "logged intent refused");
                    }
                }
                answer
            }
        };
        if let Some(a) = answer {
            self.answer(a);
        }
    }
}

impl Handler<RemoteAvatar> for Zone {
    type Result = ();

    /// Keeps a remote member's avatar file (served from here too now) and
    /// has the host's drone of it wear its body, if it is still a member
    /// wearing that file.
    fn handle(&mut self, msg: RemoteAvatar, _ctx: &mut Self::Context) {
        let RemoteAvatar {
            id,
            bytes,
            accepted,
        } = msg;
        let wears = self
            .roster
            .member(id)
            .is_some_and(|m| m.avatar.as_deref() == Some(accepted.hash.as_str()));
        if let Some(store) = &self.store
            && let Err(e) = store.put_avatar(&accepted.hash, &bytes)
        {
            tracing::warn!(error = %e, "cannot keep a remote member's avatar file");
        }
        if !wears {
            return;
        }
        self.animator.add(id, &accepted.body);
        self.roster.set_body(id, accepted.body);
        tracing::debug!(id, hash = %accepted.hash, "a remote member wears its avatar here");
    }
}

impl Handler<crate::host::mixer::SpeakerLevels> for Zone {
    type Result = ();

    /// Keeps who is talking, for the next pose frames.
    fn handle(&mut self, msg: crate::host::mixer::SpeakerLevels, _ctx: &mut Self::Context) {
        self.speaking = (msg.0, self.now_s());
    }
}

impl Handler<Look> for Zone {
    type Result = ();

    /// Turns the member's head in the host's animation (the viewers see
    /// it); not a shared change, so nobody is told.
    fn handle(&mut self, msg: Look, _ctx: &mut Self::Context) {
        self.animator.look(msg.id, msg.yaw_deg, msg.pitch_deg);
    }
}

impl Handler<GetAnimation> for Zone {
    type Result = Option<Animation>;

    /// The member's animation now (brought up to date if nobody watches
    /// it, and so the ticks leave it alone).
    fn handle(&mut self, msg: GetAnimation, _ctx: &mut Self::Context) -> Self::Result {
        let now = self.now_s();
        self.animator.refresh(msg.id, &self.drones, now);
        let c = self.animator.character(msg.id)?;
        Some(Animation {
            pose: *self.animator.pose(msg.id)?,
            world: c.world(),
            beam: c.beam(),
            palm: c.palm_reached(),
            sitting: c.sitting().is_some(),
        })
    }
}

impl Handler<Rtt> for Zone {
    type Result = ();

    fn handle(&mut self, msg: Rtt, _ctx: &mut Self::Context) {
        let now = self.now_s();
        if let Some(d) = self.drones.get_mut(&msg.id) {
            d.observe_rtt(msg.rtt_s, now);
        }
    }
}

impl Handler<Shutdown> for Zone {
    type Result = usize;

    fn handle(&mut self, msg: Shutdown, _ctx: &mut Self::Context) -> usize {
        self.closing = true;
        let notice = Closing { reason: msg.reason };
        for out in self.locals() {
            out.close(notice.clone());
        }
        self.say(BusEvent::Bye);
        self.locals().count()
    }
}

impl Handler<Close> for Zone {
    type Result = ();

    fn handle(&mut self, _msg: Close, ctx: &mut Self::Context) {
        self.closing = true;
        self.store = None;
        ctx.stop();
    }
}

impl Handler<GetStats> for Zone {
    type Result = MessageResult<GetStats>;

    fn handle(&mut self, _msg: GetStats, _ctx: &mut Self::Context) -> Self::Result {
        MessageResult(ZoneStats {
            members: self.roster.snapshot_except(0),
            joins: self.joins,
            states_relayed: self.states_relayed,
        })
    }
}

impl Handler<Admissible> for Zone {
    type Result = Result<(), Reject>;

    fn handle(&mut self, msg: Admissible, _ctx: &mut Self::Context) -> Self::Result {
        if self.closing {
            return Err(Reject::new(RejectReason::ShuttingDown));
        }
        if self.roster.resumable(&msg.hello).is_some() {
            return self.roster.admit_resume(&msg.hello).map_err(Reject::new);
        }
        let name = self.roster.admit(&msg.hello).map_err(Reject::new)?;
        self.not_an_orphans(&name, &msg.hello)
    }
}

impl Handler<GetAvatar> for Zone {
    type Result = Option<Vec<u8>>;

    /// The file from the store; `None` when unknown (or the store failed,
    /// which is logged).
    fn handle(&mut self, msg: GetAvatar, _ctx: &mut Self::Context) -> Self::Result {
        match self.store.as_ref()?.avatar(&msg.hash) {
            Ok(v) => v,
            Err(e) => {
                tracing::error!(error = %e, "cannot read an avatar file");
                None
            }
        }
    }
}

impl Handler<Wears> for Zone {
    type Result = bool;

    fn handle(&mut self, msg: Wears, _ctx: &mut Self::Context) -> bool {
        self.roster.wears(&msg.hash)
    }
}

impl Handler<GetBody> for Zone {
    type Result = Option<Arc<world::body::Body>>;

    fn handle(&mut self, msg: GetBody, _ctx: &mut Self::Context) -> Self::Result {
        self.roster.body(msg.id)
    }
}

impl Handler<crate::cluster::members::RecordSeen> for Zone {
    type Result = ();

    /// A membership record of the zone written or deleted, by any host.
    fn handle(&mut self, msg: crate::cluster::members::RecordSeen, _ctx: &mut Self::Context) {
        if let Some(link) = &mut self.cluster {
            link.records.seen(msg.id, msg.record);
        }
    }
}

impl Handler<FromBus> for Zone {
    type Result = ();

    /// What another host of the cluster said about its members.
    fn handle(&mut self, msg: FromBus, _ctx: &mut Self::Context) {
        let now = self.now_s();
        let Some(link) = &mut self.cluster else {
            return;
        };
        let env = msg.0;
        let gesture = match &env.event {
            BusEvent::Gesture(a) if link.peers.owner(a.actor) == Some(env.host.as_str()) => {
                Some(a.clone())
            }
            _ => None,
        };
        let host = env.host.clone();
        let changes = link.peers.heard(env, now);
        if let Some(applied) = gesture {
            if let Some(g) = &applied.gesture {
                self.animator
                    .gesture(applied.actor, g, &self.room, &self.drones, now);
            }
            let out = Outgoing::new(ServerMsg::Changed(applied));
            for h in self.locals() {
                h.send(&out);
            }
        }
        for change in changes {
            self.remote_change(change, &host);
        }
    }
}
