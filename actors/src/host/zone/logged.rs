//! The zone's log (a cluster's) as the zone reads it: every entry applied
//! in the log's one order — a room intent to the room, a meeting act to
//! the meeting (chat numbered by its entry, the same on every host; hands,
//! the floor, the lock, mutes, removals, moderators and the end alike
//! everywhere) — and this host's own entries answered to their members
//! once stored and applied (the log's `Ledger`). Also this host's members'
//! meeting acts put in once checked, the meeting taken from the log at
//! start (its snapshot, then the entries after it), and given to the
//! snapshots. Uses the zone, `cluster::log` and `host::meeting`.

use std::time::Duration;

use actix::prelude::*;
use net::{MeetingAct, MeetingRefusal, MeetingResult, ServerMsg};
use world::AvatarId;

use crate::cluster::log::{
    Answer, FromLog, LogEntry, Logged, MeetingEntry, MeetingSnapshot, Outcome, Ticket, apply_entry,
};
use crate::cluster::members::unix_ms;
use crate::conn::outgoing::Outgoing;
use crate::host::zone::Zone;

/// How long a host whose moderator ended the meeting waits, once the end's
/// turn in the log has come, before it closes its members: the moderator's
/// outcome (due once JetStream's ack is in too) goes out first.
const END_AFTER: Duration = Duration::from_millis(250);

impl Zone {
    /// Puts member `id`'s meeting act (its number `seq`) in the zone's log,
    /// as checked here (`me`: its name, `their`: its target's).
    pub(super) fn log_meeting(
        &mut self,
        id: AvatarId,
        seq: u32,
        act: MeetingAct,
        me: String,
        their: Option<String>,
    ) {
        let Some(link) = &self.cluster else {
            return;
        };
        let entry = Logged::Meeting(MeetingEntry::Act {
            act,
            name: me,
            target: their,
            time_ms: unix_ms(),
        });
        if !link.log.put(self.actor(id), Ticket::Meeting(seq), entry) {
            self.answer_meeting(
                id,
                seq,
                MeetingResult::refused(MeetingRefusal::HostFailure(
                    "the host is shutting down".into(),
                )),
            );
        }
    }

    /// Tells the zone's other hosts, through its log, that member `id`
    /// came in as a moderator (on a single host, nothing to do).
    pub(super) fn log_moderator(&self, id: AvatarId) {
        if let Some(link) = &self.cluster {
            link.log.put(
                self.actor(id),
                Ticket::Own,
                Logged::Meeting(MeetingEntry::Moderator),
            );
        }
    }

    /// A meeting entry's turn in the log (entry `stream_seq`): applied to
    /// the meeting as every host applies it, and carried out here. The
    /// result for its member, and whether the meeting is over.
    fn meeting_from_log(
        &mut self,
        stream_seq: u64,
        entry: &LogEntry,
        m: &MeetingEntry,
    ) -> (MeetingResult, bool) {
        let by = entry.actor.id;
        match m {
            MeetingEntry::Moderator => {
                if !self.meeting.is_moderator(by) {
                    self.meeting.enter(by, true);
                    self.tell_meeting();
                }
                (MeetingResult::Done { chat: None }, false)
            }
            MeetingEntry::Left => {
                if self.meeting.leave(by) {
                    self.tell_meeting();
                    self.tell_voice();
                }
                (MeetingResult::Done { chat: None }, false)
            }
            MeetingEntry::Act {
                act,
                name,
                target,
                time_ms,
            } => {
                let names: std::collections::HashMap<AvatarId, String> = self
                    .roster
                    .names()
                    .map(|(m, n)| (m, n.to_string()))
                    .collect();
                let hands = self.meeting.state().hands;
                let decided = self.meeting.apply(
                    by,
                    act,
                    (name, target.as_deref()),
                    &|m| names.get(&m).cloned(),
                    *time_ms,
                );
                self.carry_out(
                    by,
                    act,
                    decided,
                    &hands,
                    Some((stream_seq, *time_ms, name.clone())),
                )
            }
        }
    }

    /// Takes the meeting as the zone's log had it when this host opened it:
    /// the snapshot's (its chat kept in the store in place of what it held),
    /// then the meeting entries after it, in order.
    pub(super) fn meeting_caught_up(&mut self) {
        let Some((snapshot, entries)) = self
            .cluster
            .as_mut()
            .and_then(|l| l.log.meeting_at_start.take())
        else {
            return;
        };
        self.meeting.restore(&snapshot);
        if let Some(store) = &self.store
            && let Err(e) = store.keep_chat(&snapshot.chat, true)
        {
            tracing::error!(error = %e, "cannot keep the zone's chat");
        }
        for (seq, entry) in &entries {
            if let Logged::Meeting(m) = &entry.act {
                self.meeting_from_log(*seq, entry, m);
            }
        }
        tracing::info!(
            chat = snapshot.chat.len(),
            replayed = entries.len(),
            hands = snapshot.hands.len(),
            locked = snapshot.locked,
            "meeting caught up with the zone's log"
        );
    }

    /// Once this host has heard every live host (the cluster's timeout
    /// after it started), takes out of the meeting's lists the members the
    /// log's replay named but that left before this host heard of them.
    pub(super) fn prune_meeting(&mut self, now: f64) {
        let settled = self.cluster.as_ref().is_some_and(|l| now >= l.settled_s());
        if !settled || self.meeting_pruned {
            return;
        }
        self.meeting_pruned = true;
        let roster = &self.roster;
        if self.meeting.keep_present(&|id| roster.contains(id)) {
            tracing::info!(
                "meeting: members who left before this host started taken out of its lists"
            );
            self.tell_meeting();
            self.tell_voice();
        }
    }

    /// The meeting as a snapshot of the zone's log holds it.
    fn meeting_snapshot(
        meeting: &crate::host::meeting::Meeting,
        store: Option<&crate::host::store::Store>,
    ) -> MeetingSnapshot {
        let chat = match store.map(crate::host::store::Store::chat) {
            Some(Ok(chat)) => chat,
            Some(Err(e)) => {
                tracing::error!(error = %e, "cannot read the chat for a snapshot");
                Vec::new()
            }
            None => Vec::new(),
        };
        meeting.snapshot(chat)
    }

    /// Tells a member what became of its intent or its meeting act.
    pub(super) fn answer(&self, a: Answer) {
        let result = match a.result {
            Outcome::Meeting(result) => {
                if let Ticket::Meeting(seq) = a.seq {
                    self.answer_meeting(a.member, seq, result);
                }
                return;
            }
            Outcome::Room(result) => result,
        };
        let Ticket::Intent(seq) = a.seq else {
            return;
        };
        match &result {
            Ok(_) => self.metrics.applied(),
            Err(reason) => self.metrics.refused(reason),
        }
        let outcome = match result {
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
                seq,
                outcome,
            })));
        }
    }

    /// A room entry's turn: told to this host's members if it applied.
    fn room_from_log(
        &mut self,
        stream_seq: u64,
        entry: &LogEntry,
        intent: &world::objects::Intent,
    ) -> Outcome {
        let result = apply_entry(&mut self.room, &entry.actor, intent);
        match &result {
            Ok(applied) => {
                if let Some(g) = &applied.gesture {
                    self.avatar_did(applied.actor, g);
                }
                let out = Outgoing::new(ServerMsg::Changed(applied.clone()));
                for h in self.locals() {
                    h.send(&out);
                }
            }
            Err(why) => {
                tracing::debug!(stream_seq, id = entry.actor.id, %why, "logged intent refused");
            }
        }
        Outcome::Room(result)
    }
}

impl Handler<FromLog> for Zone {
    type Result = ();

    /// The zone's log, in its order: each entry applied with the actor it
    /// names, as every host of the zone does, and told to this host's
    /// members; this host's own entries answered to their members once
    /// stored and applied (the log's `Ledger`).
    fn handle(&mut self, msg: FromLog, ctx: &mut Self::Context) {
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
                tracing::debug!(n, member, ?seq, %reason, "entry not acked; waiting for its turn");
                link.log.ledger.unconfirmed(n, member, seq, now)
            }
            FromLog::Unreachable {
                n,
                member,
                seq,
                reason,
            } => {
                tracing::warn!(n, member, ?seq, %reason, "entry refused: the zone's log is unreachable");
                Some(link.log.ledger.unreachable(member, seq, &reason))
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
                let own = link.log.ours(&entry);
                let n = link.log.own_number(&entry, msg_id.as_deref());
                let (result, ticket, end) = match &entry.act {
                    Logged::Room(intent) => (
                        self.room_from_log(stream_seq, &entry, intent),
                        Ticket::Intent(entry.seq),
                        false,
                    ),
                    Logged::Meeting(m) => {
                        let (r, end) = self.meeting_from_log(stream_seq, &entry, m);
                        let ticket = match m {
                            MeetingEntry::Moderator | MeetingEntry::Left => Ticket::Own,
                            MeetingEntry::Act { .. } => Ticket::Meeting(entry.seq),
                        };
                        (Outcome::Meeting(r), ticket, end)
                    }
                };
                let (meeting, store) = (&self.meeting, self.store.as_ref());
                let Some(link) = &mut self.cluster else {
                    return;
                };
                link.log.maybe_snapshot(stream_seq, own, &self.room, || {
                    Self::meeting_snapshot(meeting, store)
                });
                let answer = n.and_then(|n| {
                    link.log.ledger.applied(
                        n,
                        Answer {
                            member: entry.actor.id,
                            seq: ticket,
                            result,
                        },
                    )
                });
                if end {
                    if let Some(a) = answer {
                        self.answer(a);
                    }
                    if own {
                        ctx.run_later(END_AFTER, |act, _| act.end_meeting());
                    } else {
                        self.end_meeting();
                    }
                    return;
                }
                answer
            }
        };
        if let Some(a) = answer {
            self.answer(a);
        }
    }
}
