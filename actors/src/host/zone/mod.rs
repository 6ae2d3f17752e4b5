//! The Zone actor: membership and the relay of avatar state.
//!
//! One per host for now. It owns the [`Roster`] and the [`Store`], admits
//! or rejects hellos, tells everyone of joins and departures, and relays
//! each member's state to the others. Each member has an Avatar actor
//! ([`crate::host::avatar`]) the zone starts and stops with its membership:
//! it owns the member's drone (dead reckoning, the host's view of where
//! the avatar is between updates), which the zone feeds its states, and its
//! animated character, which the zone tells of what happened to it (sat,
//! pressed, pointed). Where everyone stands and the frames viewers are sent
//! come from the host's pose source ([`crate::host::poses`]) the avatars
//! publish in. Once a second the zone tells each member where its own
//! drone stands, so a pilot can measure what the others see. States are
//! relayed by interest ([`world::interest`]): everything of near avatars,
//! less of far ones, nothing beyond the zone's radius. A local member's
//! near band has its states from the member's own session, at once
//! ([`crate::conn::nearby`], from the places and connections the zone publishes
//! every pass); the zone sends everyone else.
//!
//! A member is connected here or to another host of a cluster
//! ([`crate::host::roster::Presence`]); the zone reaches only those here, through
//! their connections' queues ([`Conn`]). One here whose connection drops
//! is held away for the resume window (its avatar brought to rest where it stood, on its
//! seat if it sat) and comes back with its resume token. In a cluster the
//! token works on any host ([`crate::cluster::members`]): a member of another host may
//! come back here (taken over, with nobody told), one of this host's may
//! come back on another (then it is elsewhere here), and the members of a
//! host that died are held here for the resume window, seat kept. A single
//! host keeps its members in the store over a restart (`restart`).

mod admit;
mod logged;
mod meeting;
mod messages;
mod orphans;
mod relay;
mod remote;
mod restart;
mod slides;
mod stop;
mod talking;

pub use crate::host::avatar::Animation;
pub use messages::{
    Admissible, ApplyIntent, Close, Drain, GetAnimation, GetAvatar, GetBody, GetStats, Join, Leave,
    Look, Meet, RemoteAvatar, Restart, Rtt, Shutdown, UpdateState, Wears, ZoneConfig, ZoneStats,
};
pub use slides::{GetSlide, KeepSlide, MayUpload};

use std::collections::HashMap;
use std::sync::Arc;
use std::time::{Duration, Instant};

use actix::prelude::*;
use net::{LeaveReason, MemberLeft, PeerState, Reject, RejectReason, ServerMsg, Welcome};
use world::AvatarId;
use world::interest::Relay;
use world::objects::{Actor as RoomActor, Applied, Intent, Refusal, Room};

use crate::cluster::ZoneLink;
use crate::cluster::bus::BusEvent;
use crate::cluster::log::{Answer, Outcome, Ticket};
use crate::conn::nearby::Nearby;
use crate::conn::outgoing::{Conn, Outgoing};
use crate::host::avatar::{AvatarHandle, Did, LookAt};
use crate::host::poses::Poses;
use crate::host::roster::Roster;
use crate::host::store::Store;
use crate::host::zone::admit::unsure_for;
use crate::host::zone::orphans::Orphans;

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
    /// Drained ([`Drain`]): newcomers are refused, members moved away.
    draining: bool,
    /// Restarting ([`Restart`]): the members are kept in the store, and
    /// their connections' ends change nothing.
    restarting: bool,
    /// What `/metrics` counts of intents (the store counts its commits).
    metrics: crate::host::metrics::Metrics,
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
    /// Every member's avatar actor, and its entry of the pose source.
    avatars: HashMap<AvatarId, AvatarHandle>,
    /// The host's pose source, the avatars publish in; its clock is the
    /// zone's.
    poses: Arc<Poses>,
    /// Where the avatars run (the zone's own thread when `None`).
    avatar_threads: Option<Arc<[ArbiterHandle]>>,
    /// Worn by members who bring no avatar.
    default_body: Arc<world::body::Body>,
    room: Room,
    /// Members who asked for pose frames (the viewer page).
    watchers: std::collections::BTreeSet<AvatarId>,
    relay: Relay,
    /// Who the mixer last heard talking, and when (zone time, seconds).
    speaking: (Vec<net::Speaking>, f64),
    /// The other hosts serving this zone, when it is served by a cluster.
    cluster: Option<ZoneLink>,
    /// The mixer, told of the other hosts' members (who they are, when
    /// they go; where they stand it reads from [`Zone::poses`]) so that
    /// this host's listeners hear them placed.
    audio: Option<Addr<crate::host::mixer::Audio>>,
    /// Members of hosts that died, held for the resume window: they may
    /// come back to any host with their resume token, on their seat.
    orphans: Orphans,
    /// This zone's address, for the tasks it starts to answer to.
    me: Option<Addr<Zone>>,
    /// Who is connected here and where, for the sessions' threads to relay
    /// the near band from.
    nearby: Arc<Nearby>,
    /// The roster's generation [`Zone::nearby`] was last told of.
    nearby_generation: Option<u64>,
    /// Chat, hands, moderators, mutes, each listener's mix.
    meeting: crate::host::meeting::Meeting,
    /// Told once a moderator ends the meeting (the host then exits).
    ended: Arc<tokio::sync::Notify>,
    /// The meeting's lists were checked against the roster once the
    /// cluster settled (`zone::logged`).
    meeting_pruned: bool,
}

impl Zone {
    #[must_use]
    pub fn new(cfg: ZoneConfig, store: Store) -> Self {
        let roster =
            Roster::new(cfg.capacity, cfg.token.clone()).with_password(cfg.password.clone());
        let room = cfg.room.clone();
        Self {
            meeting: crate::host::meeting::Meeting::new(cfg.meeting.clone()),
            ended: Arc::new(tokio::sync::Notify::new()),
            meeting_pruned: false,
            nearby: Arc::new(Nearby::new(cfg.interest.near_m)),
            nearby_generation: None,
            relay: Relay::new(cfg.interest),
            speaking: (Vec::new(), 0.0),
            room,
            watchers: std::collections::BTreeSet::new(),
            cfg,
            store: Some(store),
            roster,
            closing: false,
            joins: 0,
            states_relayed: 0,
            deferred: std::collections::HashSet::new(),
            avatars: HashMap::new(),
            poses: Arc::new(Poses::new(Instant::now())),
            avatar_threads: None,
            default_body: Arc::new(world::hanim::default_avatar().body),
            cluster: None,
            audio: None,
            orphans: Orphans::default(),
            me: None,
            metrics: crate::host::metrics::Metrics::default(),
            draining: false,
            restarting: false,
        }
    }

    /// Counts intents and store commits into `metrics`.
    #[must_use]
    pub fn with_metrics(mut self, metrics: crate::host::metrics::Metrics) -> Self {
        if let Some(store) = &mut self.store {
            store.time_commits(metrics.store_commit.clone());
        }
        self.metrics = metrics;
        self
    }

    /// Tells `audio` of remote members (a single host's sessions tell it
    /// of their own).
    #[must_use]
    pub fn with_audio(mut self, audio: Addr<crate::host::mixer::Audio>) -> Self {
        self.audio = Some(audio);
        self
    }

    /// Has the avatars publish in `poses` (the one the mixer reads too).
    #[must_use]
    pub fn with_poses(mut self, poses: Arc<Poses>) -> Self {
        self.poses = poses;
        self
    }

    /// Runs the avatars on `threads`, each member's on one of them.
    #[must_use]
    pub fn with_avatar_threads(mut self, threads: Arc<[ArbiterHandle]>) -> Self {
        if !threads.is_empty() {
            self.avatar_threads = Some(threads);
        }
        self
    }

    /// Starts member `id`'s avatar wearing `body` (or has the one it has
    /// wear it).
    fn start_avatar(&mut self, id: AvatarId, body: &world::body::Body) {
        if let Some(a) = self.avatars.get(&id) {
            a.tell(crate::host::avatar::Wear(Arc::new(body.clone())));
            return;
        }
        let arbiter = match &self.avatar_threads {
            Some(t) => t[usize::try_from(id).unwrap_or(0) % t.len()].clone(),
            None => Arbiter::current(),
        };
        let handle = AvatarHandle::start(id, body, &self.poses, &arbiter);
        self.avatars.insert(id, handle);
    }

    /// Tells a member's avatar what the zone made it do.
    fn avatar_did(&self, id: AvatarId, gesture: &world::objects::Gesture) {
        let Some(a) = self.avatars.get(&id) else {
            return;
        };
        let chair = match gesture {
            world::objects::Gesture::Sit { chair } => self.room.chairs.get(chair).copied(),
            _ => None,
        };
        a.tell(Did {
            gesture: gesture.clone(),
            chair,
        });
    }

    /// Tells each avatar whether some watcher hears of it (and so whether
    /// to animate it).
    fn refresh_wanted(&mut self) {
        let (watchers, relay) = (&self.watchers, &self.relay);
        for (id, a) in &mut self.avatars {
            a.set_wanted(watchers.iter().any(|w| relay.hears(*w, *id)));
        }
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

    /// Notified once a moderator ends the meeting.
    #[must_use]
    pub fn ended(&self) -> Arc<tokio::sync::Notify> {
        self.ended.clone()
    }

    fn remote(&self, id: AvatarId) -> bool {
        self.roster.contains(id) && !self.roster.is_here(id)
    }

    /// Serves the zone together with the other hosts of a cluster: the
    /// meeting as the zone's log has it.
    #[must_use]
    pub fn with_cluster(mut self, link: ZoneLink) -> Self {
        self.cluster = Some(link);
        self.meeting_caught_up();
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
                    link.log.put_intent(actor, 0, Intent::Stand);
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
        if let Some(a) = self.avatars.remove(&id) {
            a.stop(id);
        }
        self.watchers.remove(&id);
        self.relay.leave(id);
        self.meeting_gone(id, stand_up);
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
        let Some(rest) = self.avatars.get(&id).and_then(AvatarHandle::halt) else {
            return;
        };
        self.roster.update(id, rest);
        self.relay_state(id, rest, now, &[]);
        self.say(BusEvent::State(PeerState { id, state: rest }));
    }

    /// The host's clock (the pose source's), seconds.
    fn now_s(&self) -> f64 {
        self.poses.now_s()
    }

    /// A member as the rules see it: where its drone stands now, and the
    /// reach of its own arms.
    fn actor(&self, id: AvatarId) -> RoomActor {
        let (pos, heading) = self
            .avatars
            .get(&id)
            .and_then(AvatarHandle::place)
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
                Some(store) => store.append_change(&applied).map_err(|e| match e {
                    crate::host::store::StoreError::Unavailable(why) => {
                        Refusal::StoreUnavailable(why)
                    }
                    other => Refusal::HostFailure(other.to_string()),
                }),
                None => Err(Refusal::HostFailure(
                    "the host is shutting down".to_string(),
                )),
            };
            if let Err(why) = stored {
                tracing::error!(error = %why, "cannot store a change");
                self.room = before;
                return Err(why);
            }
        }
        if let Some(g) = &applied.gesture {
            self.avatar_did(actor.id, g);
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
}

impl Actor for Zone {
    type Context = Context<Self>;

    fn started(&mut self, ctx: &mut Self::Context) {
        self.me = Some(ctx.address());
        self.restore_members(ctx);
        ctx.run_interval(ECHO_EVERY, |act, _| act.echo());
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
            (Some(link), Some(token)) if !self.closing && !self.draining => {
                crate::cluster::members::token_id(token).map(|id| {
                    (
                        link.members.clone(),
                        link.host_id.clone(),
                        id,
                        token.to_string(),
                        link.settled_s(),
                    )
                })
            }
            _ => None,
        };
        let Some((members, host, id, token, settled_s)) = claim else {
            return Box::pin(fut::ready(self.join_now(msg)));
        };
        let known = self
            .roster
            .member(id)
            .or_else(|| self.orphans.member(id).cloned())
            .map(|m| crate::cluster::members::Known {
                name: m.name,
                avatar: m.avatar,
            });
        let unsure = unsure_for(known.is_some(), settled_s, self.now_s());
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

impl Handler<Leave> for Zone {
    type Result = ();

    /// Removes the member (once) and tells the others why it left. One
    /// whose connection dropped (rather than said goodbye or was expelled)
    /// is held away for the resume window first: its avatar stays where it
    /// was, brought to rest, and only if it does not come back are the
    /// others told (and the other hosts of a cluster, which go on seeing it
    /// in this host's beats meanwhile).
    fn handle(&mut self, msg: Leave, ctx: &mut Self::Context) {
        if self.restarting || !self.roster.is_current(msg.id, msg.conn) {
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
        if let Some(why) = self.deck_refusal(msg.id, &intent) {
            return self.answer(Answer {
                member: msg.id,
                seq: Ticket::Intent(seq),
                result: Outcome::Room(Err(why)),
            });
        }
        if let Some(link) = &self.cluster
            && !matches!(intent, Intent::Express { .. })
        {
            if !link.log.put_intent(actor, seq, intent) {
                self.answer(Answer {
                    member: msg.id,
                    seq: Ticket::Intent(seq),
                    result: Outcome::Room(Err(Refusal::HostFailure(
                        "the host is shutting down".to_string(),
                    ))),
                });
            }
            return;
        }
        let result = self.apply(&actor, &intent);
        self.answer(Answer {
            member: msg.id,
            seq: Ticket::Intent(seq),
            result: Outcome::Room(result),
        });
    }
}

impl Handler<Look> for Zone {
    type Result = ();

    /// Turns the member's head in the host's animation (the viewers see
    /// it); not a shared change, so nobody is told.
    fn handle(&mut self, msg: Look, _ctx: &mut Self::Context) {
        if let Some(a) = self.avatars.get(&msg.id) {
            a.tell(LookAt {
                yaw_deg: msg.yaw_deg,
                pitch_deg: msg.pitch_deg,
            });
        }
    }
}

impl Handler<GetAnimation> for Zone {
    type Result = ResponseFuture<Option<Animation>>;

    /// The member's animation now, as its avatar has it (brought up to
    /// date if nobody watches it, and so its frames leave it alone).
    fn handle(&mut self, msg: GetAnimation, _ctx: &mut Self::Context) -> Self::Result {
        match self.avatars.get(&msg.id) {
            Some(a) => Box::pin(a.animation()),
            None => Box::pin(async { None }),
        }
    }
}

impl Handler<Rtt> for Zone {
    type Result = ();

    fn handle(&mut self, msg: Rtt, _ctx: &mut Self::Context) {
        if let Some(a) = self.avatars.get(&msg.id) {
            a.observe_rtt(msg.rtt_s);
        }
    }
}

impl Handler<GetStats> for Zone {
    type Result = MessageResult<GetStats>;

    fn handle(&mut self, _msg: GetStats, _ctx: &mut Self::Context) -> Self::Result {
        MessageResult(ZoneStats {
            members: self.roster.snapshot_except(0),
            joins: self.joins,
            states_relayed: self.states_relayed,
            avatars: self.poses.avatars(),
            poses: self.poses.len(),
            moderation: self.meeting.acts(),
        })
    }
}

impl Handler<Admissible> for Zone {
    type Result = Result<(), Reject>;

    fn handle(&mut self, msg: Admissible, _ctx: &mut Self::Context) -> Self::Result {
        if self.closing || self.draining {
            return Err(Reject::new(RejectReason::ShuttingDown));
        }
        let resuming = self.roster.resumable(&msg.hello).is_some();
        self.meeting_admits(&msg.hello, resuming)?;
        if resuming {
            return self.roster.admit_resume(&msg.hello).map_err(Reject::new);
        }
        let name = self.roster.admit(&msg.hello).map_err(Reject::new)?;
        self.name_free(&name, &msg.hello)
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
