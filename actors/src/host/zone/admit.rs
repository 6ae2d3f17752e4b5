//! Admitting a member: the plain decisions (where a resuming hello goes
//! once its claim on the zone's membership records is answered, how long
//! a hello waits to be sure of the cluster) with their tests, and the
//! Zone's admission itself — a new member, one resuming here, one taken
//! over from another host, one of a dead host — each entering the zone
//! through one [`Zone::enter`]. Uses the zone's own modules,
//! `cluster::members` and the crate's `avatars` and `conn`.

use std::time::Duration;

use net::{Closing, Member, PROTOCOL_VERSION, Reject, RejectReason, ServerMsg, Welcome};
use world::AvatarId;

use crate::avatars;
use crate::cluster::bus::BusEvent;
use crate::cluster::members::{Claim, Record, token, unix_ms};
use crate::conn::outgoing::{Conn, Outgoing};
use crate::host::roster::Presence;
use crate::host::zone::orphans::{Orphans, name_kept};
use crate::host::zone::{Join, Zone, resume_token};

/// Where a resuming hello goes once its claim is won.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Placed {
    /// A member of this host, back on a new connection.
    Resume,
    /// A member of another host, live or not yet found silent: this
    /// host's now.
    TakeOver,
    /// A member of a dead host, held here or known from its record only.
    Orphan(Member),
    /// The record outlived its member (gone for good meanwhile, or its
    /// host died with nobody left to notice): the claim is void, the
    /// record is released and the hello joins afresh.
    Void { holder: String },
}

/// What a claim's answer means for the hello: the record it replaced
/// (`Some`), nobody holds the member (`None`: a fresh join), or a
/// refusal the member is told.
pub(crate) fn claimed(id: AvatarId, got: Claim) -> Result<Option<Record>, Reject> {
    match got {
        Claim::Won(old) => Ok(Some(old)),
        Claim::NotHeld => Ok(None),
        Claim::Lost | Claim::Superseded => {
            tracing::info!(id, outcome = ?got, "a resume token another connection used first");
            Err(Reject::new(RejectReason::TakenBack))
        }
        Claim::Failed(why) => {
            tracing::error!(id, error = %why, "cannot claim a membership");
            Err(Reject::new(RejectReason::HostFailure(format!(
                "cannot reach the zone's memberships ({why}); try again"
            ))))
        }
    }
}

/// Where member `id`, its claim won over record `old`, goes: `here` and
/// `in_roster` say how this host knows it; an orphan held here is taken
/// out of `orphans`.
pub(crate) fn place(
    id: AvatarId,
    here: bool,
    in_roster: bool,
    orphans: &mut Orphans,
    old: &Record,
    window: Duration,
    now_ms: u64,
) -> Placed {
    if here {
        return Placed::Resume;
    }
    if in_roster {
        return Placed::TakeOver;
    }
    if let Some(o) = orphans.take(id) {
        return Placed::Orphan(o.member);
    }
    match &old.name {
        Some(name) if old.orphaned_within(window, now_ms) => Placed::Orphan(Member {
            id,
            name: name.clone(),
            state: None,
            avatar: old.avatar.clone(),
        }),
        _ => Placed::Void {
            holder: old.host.clone(),
        },
    }
}

/// How long the resume of a member this host does not `know` waits before
/// it claims: a host that has listened to the bus for less than the
/// cluster's timeout (until zone time `settled_s`) may not have heard
/// every live host's beat, and cannot tell a member of a live host from
/// one whose host died unnoticed; by then (and a beat longer) the others
/// have found such a host silent and marked its members' records
/// orphaned.
#[must_use]
pub(crate) fn unsure_for(known: bool, settled_s: f64, now_s: f64) -> Duration {
    if known {
        Duration::ZERO
    } else {
        Duration::from_secs_f64((settled_s - now_s).max(0.0))
    }
}

/// A member entering the zone's roster.
pub(crate) struct Entrant {
    pub(crate) id: AvatarId,
    pub(crate) name: String,
    pub(crate) avatar: Option<String>,
    pub(crate) body: std::sync::Arc<world::body::Body>,
    pub(crate) presence: Presence<Conn>,
    /// Wants pose frames (the viewer page).
    pub(crate) watch: bool,
    /// Its avatar file is to be had from the cluster (it was not handed
    /// in here).
    pub(crate) fetch: bool,
    /// Where it stands, when known.
    pub(crate) state: Option<world::AvatarState>,
}

impl Zone {
    /// A member enters: animated, placed for interest, in the roster, its
    /// avatar fetched if it must be, the others told, its state taken.
    /// Answers with the member as the roster holds it.
    pub(super) fn enter(&mut self, e: Entrant) -> Member {
        self.meeting.back(e.id);
        self.start_avatar(e.id, &e.body);
        self.relay.join(e.id);
        let member = self
            .roster
            .insert(e.id, e.name, e.avatar, e.body, e.presence);
        if e.watch {
            self.watchers.insert(e.id);
            self.refresh_wanted();
        }
        if e.fetch
            && let Some(hash) = &member.avatar
        {
            self.fetch_avatar(e.id, hash);
        }
        self.broadcast_except(e.id, ServerMsg::MemberJoined(member.clone()));
        if let Some(state) = e.state {
            self.take_state(e.id, state, &[]);
        }
        member
    }

    /// A resuming hello after its claim: the member back here (from this
    /// host, another, or a dead one), or a fresh join when nobody holds it.
    pub(super) fn join_claimed(
        &mut self,
        mut msg: Join,
        id: AvatarId,
        got: Claim,
        token: String,
    ) -> Result<Welcome, Reject> {
        if self.closing || self.draining {
            return Err(Reject::new(RejectReason::ShuttingDown));
        }
        let Some(old) = claimed(id, got)? else {
            return self.join_now(msg);
        };
        self.meeting_admits(&msg.hello, true)?;
        self.roster.admit_resume(&msg.hello).map_err(Reject::new)?;
        let (here, in_roster) = (self.roster.is_here(id), self.roster.contains(id));
        let window = self.cfg.resume_window;
        match place(
            id,
            here,
            in_roster,
            &mut self.orphans,
            &old,
            window,
            unix_ms(),
        ) {
            Placed::Resume => self.resume(id, msg, token),
            Placed::TakeOver => self.take_over(id, msg, token),
            Placed::Orphan(member) => Ok(self.take_orphan(member, msg, token)),
            Placed::Void { holder } => {
                // A seat the member still holds in the room, nobody will
                // free but this host.
                if let Some(link) = &self.cluster {
                    tracing::info!(id, holder = %holder, "a resume token of a member nobody holds; joining afresh");
                    link.members.release(id, &link.host_id);
                    if self.room.seat_of(id).is_some() {
                        link.log
                            .put_intent(self.actor(id), 0, world::objects::Intent::Stand);
                    }
                }
                msg.hello.resume = None;
                self.join_now(msg)
            }
        }
    }

    /// A member of another (live or not yet silent) host back here: this
    /// host's now, for everyone else the same member as before.
    pub(super) fn take_over(
        &mut self,
        id: AvatarId,
        msg: Join,
        token: String,
    ) -> Result<Welcome, Reject> {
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
            self.refresh_wanted();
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
    pub(super) fn take_orphan(&mut self, m: Member, msg: Join, token: String) -> Welcome {
        let id = m.id;
        if let Some(audio) = &self.audio {
            audio.do_send(crate::host::mixer::Forget { id, conn: 0 });
        }
        let out = msg.out.clone();
        let name = m.name.clone();
        let member = self.enter(Entrant {
            id,
            name: m.name,
            avatar: m.avatar,
            body: self.default_body.clone(),
            presence: Presence::here(msg.out, msg.conn, token.clone()),
            watch: msg.hello.watch,
            fetch: true,
            state: m.state,
        });
        tracing::info!(id, name = %name, "member of a dead host resumed here");
        // As the roster has it now, with the state it came back with.
        let announced = self.roster.member(id).unwrap_or(member);
        self.say(BusEvent::Took(announced.clone()));
        let members = self.roster.snapshot_except(id);
        self.welcome(&out, id, announced.name, members, token, true)
    }

    /// Refuses a new member the name of a member of a dead host that may
    /// come back under it within the resume window ([`name_kept`]).
    pub(super) fn name_free(&self, name: &str, hello: &net::Hello) -> Result<(), Reject> {
        let records = self.cluster.as_ref().map(|link| &link.records);
        let window = self.cfg.resume_window;
        if name_kept(
            name,
            hello.resume.as_deref(),
            &self.orphans,
            records,
            window,
            unix_ms(),
        ) {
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
    pub(super) fn fresh_token(&self, id: AvatarId, name: &str, avatar: Option<&str>) -> String {
        match &self.cluster {
            Some(link) => {
                let token = token(id);
                link.members.put(id, &link.host_id, &token, name, avatar);
                token
            }
            None => resume_token(),
        }
    }

    /// Admits a hello now: a member here resuming, or a new member.
    pub(super) fn join_now(&mut self, msg: Join) -> Result<Welcome, Reject> {
        if self.closing || self.draining {
            return Err(Reject::new(RejectReason::ShuttingDown));
        }
        let resumable = self.roster.resumable(&msg.hello);
        let moderator = self.meeting_admits(&msg.hello, resumable.is_some())?;
        if let Some(id) = resumable {
            let (name, avatar) = self
                .roster
                .member(id)
                .map(|m| (m.name, m.avatar))
                .unwrap_or_default();
            let token = self.fresh_token(id, &name, avatar.as_deref());
            let welcome = self.resume(id, msg, token)?;
            self.meeting_enter(id, moderator, true);
            return Ok(welcome);
        }
        // The token, capacity and name first: nobody gets a file parsed
        // before they may join.
        let name = self.roster.admit(&msg.hello).map_err(Reject::new)?;
        self.name_free(&name, &msg.hello)?;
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
        let token = self.fresh_token(id, &name, hash.as_deref());
        let out = msg.out.clone();
        let member = self.enter(Entrant {
            id,
            name: name.clone(),
            avatar: hash.clone(),
            body,
            presence: Presence::here(msg.out, msg.conn, token.clone()),
            watch: msg.hello.watch,
            fetch: false,
            state: None,
        });
        self.joins += 1;
        self.meeting_enter(id, moderator, false);
        tracing::info!(id, name = %name, avatar = hash.as_deref().unwrap_or("default"), members = self.roster.len(), "member joined");
        self.say(BusEvent::Joined(member));
        Ok(self.welcome(&out, id, name, members, token, false))
    }

    /// The welcome, queued for the member before anything else the zone
    /// sends it (the session learns it from the answer to its join).
    pub(super) fn welcome(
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
        self.greet(out, id);
        welcome
    }

    /// A member back on a new connection with its resume token: the same
    /// avatar, seat and place; the others are told nothing, since to them
    /// it never left. A connection it still had is closed.
    pub(super) fn resume(
        &mut self,
        id: AvatarId,
        msg: Join,
        token: String,
    ) -> Result<Welcome, Reject> {
        self.roster.admit_resume(&msg.hello).map_err(Reject::new)?;
        let out = msg.out.clone();
        let (old, was_away) = self
            .roster
            .resume(id, msg.out, msg.conn, token.clone())
            .ok_or_else(|| Reject::new(RejectReason::HostFailure("the member vanished".into())))?;
        if let Some(old) = old
            && !was_away
        {
            old.close(Closing {
                reason: "you reconnected on another connection; this one is closed".into(),
            });
        }
        if msg.hello.watch {
            self.watchers.insert(id);
            self.refresh_wanted();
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::host::zone::orphans::tests::orphan;

    fn record(host: &str, name: &str, orphaned_at_ms: Option<u64>) -> Record {
        let mut r = Record::new(host, &token(5), name, None);
        r.orphaned_at_ms = orphaned_at_ms;
        r
    }

    const WINDOW: Duration = Duration::from_secs(30);

    #[test]
    fn a_lost_or_failed_claim_is_refused_and_an_unheld_one_joins_afresh() {
        assert_eq!(claimed(5, Claim::NotHeld).unwrap(), None);
        let r = record("h1", "ada", None);
        assert_eq!(claimed(5, Claim::Won(r.clone())).unwrap(), Some(r));
        for got in [Claim::Lost, Claim::Superseded] {
            let e = claimed(5, got).unwrap_err();
            assert!(matches!(e.reason, RejectReason::TakenBack), "{e:?}");
        }
        let e = claimed(5, Claim::Failed("timed out".into())).unwrap_err();
        assert!(
            matches!(&e.reason, RejectReason::HostFailure(m) if m.contains("timed out")),
            "{e:?}"
        );
    }

    #[test]
    fn a_member_of_another_host_is_taken_over_and_one_of_this_host_resumes() {
        let mut orphans = Orphans::default();
        let old = record("h2", "ada", None);
        assert_eq!(
            place(5, true, true, &mut orphans, &old, WINDOW, 0),
            Placed::Resume
        );
        assert_eq!(
            place(5, false, true, &mut orphans, &old, WINDOW, 0),
            Placed::TakeOver
        );
    }

    #[test]
    fn a_member_of_a_dead_host_comes_back_held_here_or_from_its_record() {
        let mut orphans = Orphans::default();
        orphans.hold(orphan(5, "ada", "h1", 30.0));
        let old = record("h1", "ada", None);
        let Placed::Orphan(m) = place(5, false, false, &mut orphans, &old, WINDOW, 0) else {
            panic!("held here: an orphan");
        };
        assert_eq!((m.id, m.name.as_str()), (5, "ada"));
        assert!(!orphans.contains(5), "taken out of the orphans");
        // Never held here, but its record says its host died 10 s ago.
        let old = record("h1", "bob", Some(1_000_000));
        let Placed::Orphan(m) = place(5, false, false, &mut orphans, &old, WINDOW, 1_010_000)
        else {
            panic!("from its record: an orphan");
        };
        assert_eq!(m.name, "bob");
    }

    #[test]
    fn a_record_that_outlived_its_member_is_void() {
        let mut orphans = Orphans::default();
        // Orphaned, but its window passed: nobody will take it back.
        let old = record("h1", "ada", Some(1_000_000));
        assert_eq!(
            place(5, false, false, &mut orphans, &old, WINDOW, 1_030_000),
            Placed::Void {
                holder: "h1".into()
            }
        );
        // Held by a host nobody here knows of, never orphaned.
        let old = record("h9", "ada", None);
        assert_eq!(
            place(5, false, false, &mut orphans, &old, WINDOW, 0),
            Placed::Void {
                holder: "h9".into()
            }
        );
    }

    #[test]
    fn only_a_member_this_host_does_not_know_waits_for_the_cluster() {
        assert_eq!(unsure_for(true, 10.0, 2.0), Duration::ZERO);
        assert_eq!(unsure_for(false, 10.0, 2.0), Duration::from_secs(8));
        assert_eq!(unsure_for(false, 10.0, 12.0), Duration::ZERO);
    }
}
