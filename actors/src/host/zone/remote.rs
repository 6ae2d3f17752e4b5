//! The zone served by a cluster: what the bus says of the other hosts'
//! members (joins, states, departures, hosts fallen silent, members taken
//! over) applied to the roster, the orphans of dead hosts let go at their
//! window's end, the records nobody holds tidied, avatar files fetched
//! from the cluster. Uses `cluster` through
//! the Zone's `ZoneLink`, and the zone's own modules.

use actix::prelude::*;
use net::{Closing, ServerMsg};
use world::AvatarId;
use world::objects::{Actor as RoomActor, Intent};

use crate::avatars;
use crate::cluster::bus::{BusEvent, Change, FromBus};
use crate::conn::outgoing::Outgoing;
use crate::host::roster::Presence;
use crate::host::zone::admit::Entrant;
use crate::host::zone::orphans::{Orphan, tidy_due};
use crate::host::zone::{RemoteAvatar, TIDY_MOST, Zone};

impl Zone {
    /// Drops the members of hosts fallen silent.
    pub(super) fn expire_hosts(&mut self, ctx: &mut Context<Self>) {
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
    pub(super) fn expire_orphans(&mut self, now: f64, ctx: &mut Context<Self>) {
        let Some(link) = &self.cluster else {
            return;
        };
        let first = link.peers.first();
        for o in self.orphans.expire(now) {
            tracing::info!(id = o.member.id, name = %o.member.name, "a member of a dead host did not come back");
            if first {
                self.forget(ctx, o.member.id, o.host, Some(o.actor));
            }
        }
    }

    /// Deletes member `id`'s record if it still names `holder` (a
    /// compare-and-set: a host that took the member back meanwhile keeps
    /// it) and, unless it was taken back, stands the member up through the
    /// log if the room seats it: as `actor` when this host saw it last, else
    /// where its drone has it.
    pub(super) fn forget(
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
                link.log.put_intent(actor, 0, Intent::Stand);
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
    pub(super) fn tidy_records(&mut self, ctx: &mut Context<Self>) {
        let now = self.now_s();
        self.prune_meeting(now);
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
        let due = tidy_due(
            &mut link.records,
            &sweep,
            |id| roster.contains(id),
            orphans,
            |h| peers.hosts().any(|p| p == h),
        );
        for (id, holder) in due {
            self.forget(ctx, id, holder, None);
        }
    }

    /// Applies what the bus said about a member of another host (`host`).
    pub(super) fn remote_change(&mut self, change: Change, host: &str) {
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
                self.orphans.take(m.id);
                if let (Some(audio), Some(host)) = (
                    &self.audio,
                    self.cluster.as_ref().and_then(|c| c.peers.owner(m.id)),
                ) {
                    audio.do_send(crate::host::mixer::RemoteTalker {
                        id: m.id,
                        host: host.to_string(),
                    });
                }
                tracing::info!(id = m.id, name = %m.name, "remote member joined");
                self.enter(Entrant {
                    id: m.id,
                    name: m.name,
                    avatar: m.avatar,
                    body: self.default_body.clone(),
                    presence: Presence::Elsewhere,
                    watch: false,
                    fetch: true,
                    state: m.state,
                });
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
                    self.orphans.hold(orphan);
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
    pub(super) fn fetch_avatar(&self, id: AvatarId, hash: &str) {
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
    pub(super) fn send_elsewhere(&mut self, id: AvatarId, host: &str) {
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
        self.start_avatar(id, &accepted.body);
        self.roster.set_body(id, accepted.body);
        tracing::debug!(id, hash = %accepted.hash, "a remote member wears its avatar here");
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
                self.avatar_did(applied.actor, g);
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
