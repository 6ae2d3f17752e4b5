//! The zone's side of the meeting: a member's act decided by the plain
//! rules ([`crate::host::meeting`]) and carried out — chat stored (before
//! anyone hears of it or its sender's outcome) and sent to the room or to
//! its two members, the meeting's state told to everyone, who is muted
//! and each listener's own gains told to the mixer, a removed member's
//! connection closed, the meeting ended. A hello is checked against the
//! meeting (removed, locked, ended, moderator token), and a member
//! welcomed is given what it may read of the chat, the meeting's state and
//! its own mix; a hand raised or lowered is shown by the member's avatar.
//! In a cluster, chat messages, mutes, removals, hands, the floor, the lock
//! and moderators go to the other hosts on the bus (each host stores the
//! chat it hears, numbered in its own order).
//! Uses the zone, `host::meeting`, `host::mixer`, `host::avatar`, `conn` and
//! `cluster::{bus, members}` (the bus's events, the wall clock, tokens).

use actix::prelude::*;
use net::{
    ChatMessage, Closing, LeaveReason, MeetingOutcome, MeetingRefusal, MeetingResult, Reject,
    RejectReason, ServerMsg,
};
use world::AvatarId;

use crate::cluster::bus::BusEvent;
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
            self.say(BusEvent::Meeting {
                hand: None,
                floor: None,
                locked: None,
                moderator: Some(id),
            });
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
    fn show_hands(&self, before: &[AvatarId]) {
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

    /// Tells the other hosts of a cluster what `by`'s act changed of the
    /// meeting's hands, floor and lock.
    fn say_meeting(&self, by: AvatarId, act: &net::MeetingAct) {
        let (hand, floor, locked) = match act {
            net::MeetingAct::Hand { up } => (Some((by, *up)), None, None),
            net::MeetingAct::Next => (None, self.meeting.state().floor, None),
            net::MeetingAct::Lock => (None, None, Some(true)),
            net::MeetingAct::Unlock => (None, None, Some(false)),
            _ => return,
        };
        self.say(BusEvent::Meeting {
            hand,
            floor,
            locked,
            moderator: None,
        });
    }

    /// Tells the mixer who is muted.
    fn tell_voice(&self) {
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

    /// A member left for good: out of the meeting's lists and every mix.
    pub(super) fn meeting_gone(&mut self, id: AvatarId) {
        if self.meeting.leave(id) {
            self.tell_meeting();
            self.tell_voice();
        }
        if let Some(audio) = &self.audio {
            audio.do_send(Gains {
                listener: id,
                gains: Vec::new(),
            });
        }
    }

    /// Stores a chat message of `from`, then sends it to the room (or to
    /// its two members): its number, or why it could not be stored.
    fn chat(&self, from: AvatarId, to: Option<AvatarId>, text: String) -> Result<u64, String> {
        let store = self
            .store
            .as_ref()
            .ok_or_else(|| "the host is shutting down".to_string())?;
        let name = self
            .roster
            .names()
            .find(|(m, _)| *m == from)
            .map(|(_, n)| n.to_string())
            .unwrap_or_default();
        let msg = store
            .append_chat(ChatMessage {
                seq: 0,
                time_ms: unix_ms(),
                from,
                name,
                to,
                text,
            })
            .map_err(|e| e.to_string())?;
        let seq = msg.seq;
        self.say(BusEvent::Chat(msg.clone()));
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

    /// What another host of a cluster said of the meeting: a chat message
    /// of one of its members (stored here too, and given to this host's
    /// members), or a member its moderator removed (kept out here too;
    /// closed here if it is connected here).
    pub(super) fn meeting_from_bus(&mut self, event: BusEvent) {
        match event {
            BusEvent::Chat(m) => {
                let Some(store) = &self.store else { return };
                match store.append_chat(m) {
                    Ok(stored) => self.deliver_chat(stored),
                    Err(e) => {
                        tracing::error!(error = %e, "cannot store another host's chat message")
                    }
                }
            }
            BusEvent::Meeting {
                hand,
                floor,
                locked,
                moderator,
            } => {
                let before = self.meeting.state().hands;
                self.meeting
                    .changed_elsewhere(hand, floor, locked, moderator);
                self.show_hands(&before);
                self.tell_meeting();
            }
            BusEvent::Muted { id, muted } => {
                self.meeting.muted_elsewhere(id, muted);
                self.tell_voice();
                self.tell_meeting();
            }
            BusEvent::Removed { id, name, reason } => {
                self.meeting.removed_elsewhere(id, &name, &reason);
                if let Some(out) = self.local(id) {
                    out.close(Closing {
                        reason: format!("you were {reason}"),
                    });
                    self.depart(id, LeaveReason::Removed);
                }
                self.tell_meeting();
                self.tell_voice();
            }
            _ => {}
        }
    }

    /// A moderator removed `who`: its connection closed with the reason,
    /// its resume token refused from now on, everyone told.
    fn remove_by_moderator(&mut self, who: AvatarId, reason: &str) {
        if let Some(token) = self.roster.resume_token(who) {
            self.meeting.refuse_token(token);
        }
        let name = self.roster.member(who).map(|m| m.name).unwrap_or_default();
        self.say(BusEvent::Removed {
            id: who,
            name,
            reason: reason.to_string(),
        });
        // A member of another host: its own host closes it, hearing this.
        if self.remote(who) {
            self.tell_meeting();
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
    fn end_meeting(&mut self) {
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

    fn answer_meeting(&self, id: AvatarId, seq: u32, result: MeetingResult) {
        if let Some(out) = self.local(id) {
            out.send(&Outgoing::new(ServerMsg::MeetingOutcome(MeetingOutcome {
                seq,
                result,
            })));
        }
    }
}

impl Handler<Meet> for Zone {
    type Result = ();

    /// Decides a member's act by the meeting's rules and carries it out;
    /// the sender hears its outcome after the change has gone out (a chat
    /// message's outcome once it is stored).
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
        let hands = self.meeting.state().hands;
        let decided = self.meeting.decide(
            id,
            &act,
            &|m| names.get(&m).cloned(),
            self.now_s(),
            unix_ms(),
        );
        if act.moderators_only() {
            tracing::info!(by = id, act = act.name(), who = ?act.target(), done = decided.is_ok(), "moderation");
        }
        let done = MeetingResult::Done { chat: None };
        let result = match decided {
            Err(why) => MeetingResult::refused(why),
            Ok(Effect::Chat { to, text }) => match self.chat(id, to, text) {
                Ok(n) => MeetingResult::Done { chat: Some(n) },
                Err(why) => {
                    tracing::error!(error = %why, "cannot store a chat message");
                    MeetingResult::refused(MeetingRefusal::HostFailure(why))
                }
            },
            Ok(Effect::State { voice }) => {
                if voice {
                    self.tell_voice();
                    if let net::MeetingAct::Mute { who } | net::MeetingAct::Unmute { who } = act {
                        self.say(BusEvent::Muted {
                            id: who,
                            muted: matches!(act, net::MeetingAct::Mute { .. }),
                        });
                    }
                }
                self.show_hands(&hands);
                self.say_meeting(id, &act);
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
            Ok(Effect::End) => {
                self.answer_meeting(id, seq, done);
                self.end_meeting();
                return;
            }
        };
        self.answer_meeting(id, seq, result);
    }
}
