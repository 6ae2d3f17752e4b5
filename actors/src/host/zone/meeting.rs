//! The zone's side of the meeting: a member's act decided by the plain
//! rules ([`crate::host::meeting`]) and carried out — chat stored (before
//! anyone hears of it or its sender's outcome) and sent to the room or to
//! its two members, the meeting's state told to everyone, who is muted
//! and each listener's own gains told to the mixer, a removed member's
//! connection closed, the meeting ended. A hello is checked against the
//! meeting (removed, locked, ended, moderator token), and a member
//! welcomed is given what it may read of the chat, the meeting's state and
//! its own mix; a hand raised or lowered is shown by the member's avatar.
//! In a cluster, the acts others see are checked here and carried out at
//! their turn in the zone's log, on every host (`zone::logged`).
//! Uses the zone, `host::meeting`, `host::mixer`, `host::avatar`, `conn` and
//! `cluster::members` (the wall clock, tokens).

use actix::prelude::*;
use net::{
    ChatMessage, Closing, LeaveReason, MeetingOutcome, MeetingRefusal, MeetingResult, Reject,
    RejectReason, ServerMsg,
};
use world::AvatarId;

use crate::cluster::members::unix_ms;
use crate::conn::outgoing::{Conn, Outgoing};
use crate::host::avatar::RaiseHand;
use crate::host::meeting::Effect;
use crate::host::mixer::{Gains, Muted};
use crate::host::zone::{Meet, Zone};

impl Zone {
    /// The meeting's say on a hello: refused (its member removed, a
    /// newcomer to a locked room, the meeting over, a wrong moderator
    /// token), or whether it makes a moderator.
    pub(super) fn meeting_admits(
        &self,
        hello: &net::Hello,
        resuming: bool,
    ) -> Result<bool, Reject> {
        // In a cluster a resume token names its member: one removed on any
        // host stays out.
        if let Some(id) = hello
            .resume
            .as_deref()
            .and_then(crate::cluster::members::token_id)
            && self.meeting.is_removed(id)
        {
            return Err(Reject::new(RejectReason::Removed(
                "a moderator removed this membership".into(),
            )));
        }
        if let Some(r) = self
            .meeting
            .refuses(hello.name.trim(), hello.resume.as_deref(), resuming)
        {
            return Err(Reject::new(r.into()));
        }
        self.meeting
            .moderator_hello(hello.moderator_token.as_deref())
            .map_err(|()| Reject::new(RejectReason::BadModeratorToken))
    }

    /// A member came into the meeting: a moderator is shown to everyone
    /// (but the member itself when `welcomed` is false: its welcome comes
    /// first, and the state after it).
    pub(super) fn meeting_enter(&mut self, id: AvatarId, moderator: bool, welcomed: bool) {
        if moderator && !self.meeting.is_moderator(id) {
            self.meeting.enter(id, true);
            tracing::info!(id, "a moderator joined");
            if welcomed {
                self.tell_meeting();
            } else {
                self.broadcast_except(id, ServerMsg::Meeting(self.meeting.state()));
            }
            // The other hosts of a cluster learn it from the zone's log,
            // after every act it did before.
            self.log_moderator(id);
        }
    }

    /// What a member gets right after its welcome: the room's kept chat
    /// and its own private messages among it, in order, the meeting's
    /// state and its own mix.
    pub(super) fn greet(&self, out: &Conn, id: AvatarId) {
        let chat = match self.store.as_ref().map(crate::host::store::Store::chat) {
            Some(Ok(chat)) => chat,
            Some(Err(e)) => {
                tracing::error!(error = %e, "cannot read the chat");
                Vec::new()
            }
            None => Vec::new(),
        };
        let mut outs: Vec<Outgoing> = chat
            .into_iter()
            .filter(|m| m.to.is_none() || m.to == Some(id) || m.from == id)
            .map(|m| Outgoing::new(ServerMsg::Chat(m)))
            .collect();
        outs.push(Outgoing::new(ServerMsg::Meeting(self.meeting.state())));
        outs.push(Outgoing::new(ServerMsg::Mix(self.meeting.mix(id))));
        out.send_all(outs.iter());
    }

    /// Tells everyone connected here the meeting's state.
    pub(super) fn tell_meeting(&self) {
        let msg = Outgoing::new(ServerMsg::Meeting(self.meeting.state()));
        for out in self.locals() {
            out.send(&msg);
        }
    }

    /// Raises or lowers the hands of the avatars whose member's hand went
    /// up or down since `before`.
    pub(super) fn show_hands(&self, before: &[AvatarId]) {
        let now = self.meeting.state().hands;
        for (id, up) in before
            .iter()
            .filter(|h| !now.contains(h))
            .map(|h| (*h, false))
            .chain(
                now.iter()
                    .filter(|h| !before.contains(h))
                    .map(|h| (*h, true)),
            )
        {
            if let Some(a) = self.avatars.get(&id) {
                a.tell(RaiseHand(up));
            }
        }
    }

    /// Tells the mixer who is muted.
    pub(super) fn tell_voice(&self) {
        if let Some(audio) = &self.audio {
            audio.do_send(Muted(self.meeting.muted()));
        }
    }

    /// Tells a listener its own mix, and the mixer its gains.
    fn tell_mix(&self, id: AvatarId) {
        if let Some(audio) = &self.audio {
            audio.do_send(Gains {
                listener: id,
                gains: self.meeting.gains(id),
            });
        }
        if let Some(out) = self.local(id) {
            out.send(&Outgoing::new(ServerMsg::Mix(self.meeting.mix(id))));
        }
    }

    /// A member left for good: out of every mix, and out of the meeting's
    /// lists — on a single host at once; in a cluster at the `Left` entry's
    /// turn in the zone's log, which one host puts in (`put_in`: this one).
    pub(super) fn meeting_gone(&mut self, id: AvatarId, put_in: bool) {
        match &self.cluster {
            None => {
                if self.meeting.leave(id) {
                    self.tell_meeting();
                    self.tell_voice();
                }
            }
            Some(link) => {
                self.meeting.drop_mix(id);
                if put_in {
                    let left = crate::cluster::log::Logged::Meeting(
                        crate::cluster::log::MeetingEntry::Left,
                    );
                    link.log
                        .put(self.actor(id), crate::cluster::log::Ticket::Own, left);
                }
            }
        }
        if let Some(audio) = &self.audio {
            audio.do_send(Gains {
                listener: id,
                gains: Vec::new(),
            });
        }
    }

    /// Stores a chat message, then sends it to the room (or to its two
    /// members): its number, or why it could not be stored. On a single
    /// host the store numbers it; in a cluster (`msg.seq` given: its entry
    /// in the zone's log) it keeps the log's number, the same on every
    /// host.
    fn chat(&self, mut msg: ChatMessage, numbered: bool) -> Result<u64, String> {
        let store = self
            .store
            .as_ref()
            .ok_or_else(|| "the host is shutting down".to_string())?;
        if numbered {
            store
                .keep_chat(std::slice::from_ref(&msg), false)
                .map_err(|e| e.to_string())?;
        } else {
            msg = store.append_chat(msg).map_err(|e| e.to_string())?;
        }
        let seq = msg.seq;
        self.deliver_chat(msg);
        Ok(seq)
    }

    /// Sends a stored chat message to this host's members it is for.
    fn deliver_chat(&self, msg: ChatMessage) {
        let (from, to) = (msg.from, msg.to);
        let out = Outgoing::new(ServerMsg::Chat(msg));
        match to {
            None => self.locals().for_each(|c| c.send(&out)),
            Some(to) => {
                for id in [from, to] {
                    if let Some(c) = self.local(id) {
                        c.send(&out);
                    }
                    if from == to {
                        break;
                    }
                }
            }
        }
    }

    /// A moderator removed `who`: its connection closed with the reason,
    /// its resume token refused from now on, everyone told. (In a cluster
    /// every host does this at the removal's turn in the zone's log; a
    /// member of another host is closed and let go by its own host.)
    fn remove_by_moderator(&mut self, who: AvatarId, reason: &str) {
        if let Some(token) = self.roster.resume_token(who) {
            self.meeting.refuse_token(token);
        }
        if !self.roster.is_here(who) {
            self.tell_meeting();
            self.tell_voice();
            return;
        }
        if let Some(out) = self.local(who) {
            out.close(Closing {
                reason: format!("you were {reason}"),
            });
        }
        self.depart(who, LeaveReason::Removed);
        self.tell_meeting();
        self.tell_voice();
    }

    /// A moderator ended the meeting: everyone told and closed, nobody
    /// admitted, and the host told to exit.
    pub(super) fn end_meeting(&mut self) {
        self.closing = true;
        let why = self
            .meeting
            .state()
            .notice
            .unwrap_or_else(|| "the meeting has ended".into());
        let notice = Closing {
            reason: format!("the meeting has ended: {why}"),
        };
        for out in self.locals() {
            out.close(notice.clone());
        }
        self.ended.notify_one();
    }

    pub(super) fn answer_meeting(&self, id: AvatarId, seq: u32, result: MeetingResult) {
        if let Some(out) = self.local(id) {
            out.send(&Outgoing::new(ServerMsg::MeetingOutcome(MeetingOutcome {
                seq,
                result,
            })));
        }
    }
}

impl Zone {
    /// Carries out what the meeting's rules made of `id`'s act (`chat`: a
    /// chat message's number, time and sender's name in a cluster, from
    /// the zone's log; `None` on a single host, where the store numbers
    /// it): the result for its sender, and whether the meeting is over.
    pub(super) fn carry_out(
        &mut self,
        id: AvatarId,
        act: &net::MeetingAct,
        decided: Result<Effect, MeetingRefusal>,
        hands: &[AvatarId],
        chat: Option<(u64, u64, String)>,
    ) -> (MeetingResult, bool) {
        let done = MeetingResult::Done { chat: None };
        let result = match decided {
            Err(why) => MeetingResult::refused(why),
            Ok(Effect::Chat { to, text }) => {
                let numbered = chat.is_some();
                let (seq, time_ms, name) = chat.unwrap_or_else(|| {
                    let name = self
                        .roster
                        .names()
                        .find(|(m, _)| *m == id)
                        .map(|(_, n)| n.to_string())
                        .unwrap_or_default();
                    (0, unix_ms(), name)
                });
                let msg = ChatMessage {
                    seq,
                    time_ms,
                    from: id,
                    name,
                    to,
                    text,
                };
                match self.chat(msg, numbered) {
                    Ok(n) => MeetingResult::Done { chat: Some(n) },
                    Err(why) => {
                        tracing::error!(error = %why, "cannot store a chat message");
                        MeetingResult::refused(MeetingRefusal::HostFailure(why))
                    }
                }
            }
            Ok(Effect::State { voice }) => {
                if voice {
                    self.tell_voice();
                }
                self.show_hands(hands);
                self.tell_meeting();
                done
            }
            Ok(Effect::Mix) => {
                self.tell_mix(id);
                done
            }
            Ok(Effect::Remove { who, reason }) => {
                self.remove_by_moderator(who, &reason);
                done
            }
            Ok(Effect::End) => return (done, true),
        };
        if act.moderators_only() {
            tracing::info!(by = id, act = act.name(), who = ?act.target(), done = matches!(result, MeetingResult::Done { .. }), "moderation");
        }
        (result, false)
    }
}

impl Handler<Meet> for Zone {
    type Result = ();

    /// Decides a member's act by the meeting's rules and carries it out;
    /// the sender hears its outcome after the change has gone out (a chat
    /// message's outcome once it is stored). In a cluster, an act others
    /// see goes into the zone's log once its host has checked it, and is
    /// carried out on every host at its turn there (`zone::logged`).
    fn handle(&mut self, msg: Meet, _ctx: &mut Self::Context) {
        if self.local(msg.id).is_none() || self.closing {
            return;
        }
        let (id, net::MeetingMsg { seq, act }) = (msg.id, msg.msg);
        let names: std::collections::HashMap<AvatarId, String> = self
            .roster
            .names()
            .map(|(m, n)| (m, n.to_string()))
            .collect();
        let name = |m| names.get(&m).cloned();
        if self.cluster.is_some() && crate::host::meeting::logged(&act) {
            match self.meeting.check(id, &act, &name, self.now_s()) {
                Ok((me, their)) => self.log_meeting(id, seq, act, me, their),
                Err(why) => self.answer_meeting(id, seq, MeetingResult::refused(why)),
            }
            return;
        }
        let hands = self.meeting.state().hands;
        let decided = self
            .meeting
            .decide(id, &act, &name, self.now_s(), unix_ms());
        let (result, end) = self.carry_out(id, &act, decided, &hands, None);
        self.answer_meeting(id, seq, result);
        if end {
            self.end_meeting();
        }
    }
}
