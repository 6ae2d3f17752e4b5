//! Which of this host's entries in the zone's log are answered to their
//! members, and when ([`Ledger`]): once JetStream has stored an entry and
//! its turn in the log has come; without the ack, once its turn comes or
//! the wait for it is over. Plain code (the Zone passes the zone time);
//! touches the room's and the meeting's outcome types only.

use std::collections::BTreeMap;

use world::AvatarId;
use world::objects::{Applied, Refusal};

/// Which of a member's requests an entry is: an intent (`IntentMsg`'s
/// number) or a meeting act (`MeetingMsg`'s), each numbered by the member
/// on its own.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ticket {
    Intent(u32),
    Meeting(u32),
    /// The host's own entry (a moderator come in): answered to nobody.
    Own,
}

/// What became of an entry: the room's outcome, or the meeting's.
#[derive(Debug, Clone, PartialEq)]
pub enum Outcome {
    Room(Result<Applied, Refusal>),
    Meeting(net::MeetingResult),
}

impl Outcome {
    /// `why` refused, as the ticket's kind says it.
    fn refused(ticket: Ticket, why: Refusal) -> Self {
        match ticket {
            Ticket::Intent(_) | Ticket::Own => Outcome::Room(Err(why)),
            Ticket::Meeting(_) => Outcome::Meeting(net::MeetingResult::refused(
                net::MeetingRefusal::HostFailure(why.to_string()),
            )),
        }
    }
}

/// An entry's outcome, due to its member.
#[derive(Debug, Clone, PartialEq)]
pub struct Answer {
    pub member: AvatarId,
    pub seq: Ticket,
    pub result: Outcome,
}

/// How long an intent whose publish JetStream never acked (the ack was
/// lost or late, though the entry may be stored) waits for its entry to
/// come round in the log before it is refused.
pub const UNCONFIRMED_WAIT_S: f64 = 10.0;

/// This host's entries in flight, by the number this run gave each
/// (`LogSide::put`; it travels as the entry's `Nats-Msg-Id`): each is
/// answered once both JetStream's ack (it is stored) and its turn in the
/// log (its outcome) have come, whichever comes last.
///
/// When the ack does not come (the publish timed out, even after retries
/// with the same message id, which JetStream stores once), the entry may
/// still be in the log: then its turn answers it, with what the room made
/// of it, as on every host. Only one not seen in the log within
/// [`UNCONFIRMED_WAIT_S`] is refused. The outcome follows the log.
#[derive(Debug, Default)]
pub struct Ledger {
    acked: BTreeMap<u64, (AvatarId, Ticket)>,
    applied: BTreeMap<u64, Answer>,
    /// Not acked: `(member, seq, refused after this zone time)`.
    unconfirmed: BTreeMap<u64, (AvatarId, Ticket, f64)>,
    /// Refused as unconfirmed: if one turns up after all, nobody is
    /// answered again.
    gave_up: std::collections::BTreeSet<u64>,
}

impl Ledger {
    /// JetStream stored entry `n`, `member`'s intent `seq`.
    pub fn stored(&mut self, n: u64, member: AvatarId, seq: Ticket) -> Option<Answer> {
        match self.applied.remove(&n) {
            Some(a) => Some(a),
            None => {
                self.acked.insert(n, (member, seq));
                None
            }
        }
    }

    /// JetStream did not ack entry `n` at `now_s`: answered when it comes
    /// round in the log (if it came already, now).
    pub fn unconfirmed(
        &mut self,
        n: u64,
        member: AvatarId,
        seq: Ticket,
        now_s: f64,
    ) -> Option<Answer> {
        match self.applied.remove(&n) {
            Some(a) => Some(a),
            None => {
                self.unconfirmed
                    .insert(n, (member, seq, now_s + UNCONFIRMED_WAIT_S));
                None
            }
        }
    }

    /// This host's entry `n` came round in the log with this outcome.
    pub fn applied(&mut self, n: u64, answer: Answer) -> Option<Answer> {
        if self.acked.remove(&n).is_some() || self.unconfirmed.remove(&n).is_some() {
            return Some(answer);
        }
        if self.gave_up.remove(&n) {
            return None;
        }
        self.applied.insert(n, answer);
        None
    }

    /// Unconfirmed entries not seen in the log by `now_s`: refused, as not
    /// stored. (If one turns up later all the same, it applies on every
    /// host, and its member sees it as a `changed`.)
    pub fn expire(&mut self, now_s: f64) -> Vec<Answer> {
        let late: Vec<u64> = self
            .unconfirmed
            .iter()
            .filter(|(_, (_, _, until))| *until <= now_s)
            .map(|(n, _)| *n)
            .collect();
        self.gave_up.extend(late.iter().copied());
        late.into_iter()
            .filter_map(|n| self.unconfirmed.remove(&n))
            .map(|(member, seq, _)| Answer {
                member,
                seq,
                result: Outcome::refused(
                    seq,
                    Refusal::HostFailure(format!(
                        "the zone's log did not confirm it within {UNCONFIRMED_WAIT_S} s; try again"
                    )),
                ),
            })
            .collect()
    }

    /// Entry `n` was never sent (the bus is down): refused, nothing
    /// changed, `reason` said.
    pub fn unreachable(&mut self, member: AvatarId, seq: Ticket, reason: &str) -> Answer {
        Answer {
            member,
            seq,
            result: Outcome::refused(
                seq,
                Refusal::StoreUnavailable(format!("the zone's log cannot be reached: {reason}")),
            ),
        }
    }

    /// Entries waiting for their ack or their turn.
    #[must_use]
    pub fn waiting(&self) -> usize {
        self.acked.len() + self.applied.len() + self.unconfirmed.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn answer(member: AvatarId, seq: u32) -> Answer {
        Answer {
            member,
            seq: Ticket::Intent(seq),
            result: Outcome::Room(Err(Refusal::HostFailure("x".into()))),
        }
    }

    fn t(seq: u32) -> Ticket {
        Ticket::Intent(seq)
    }

    #[test]
    fn the_ledger_answers_once_both_the_ack_and_the_turn_have_come() {
        let mut l = Ledger::default();
        // Ack first, then the turn.
        assert_eq!(l.stored(4, 7, t(1)), None);
        assert_eq!(l.applied(4, answer(7, 1)), Some(answer(7, 1)));
        // The turn first, then the ack.
        assert_eq!(l.applied(6, answer(7, 2)), None);
        assert_eq!(l.stored(6, 7, t(2)), Some(answer(7, 2)));
        assert_eq!(l.waiting(), 0);
        // Acks in another order than the turns: each is paired by number.
        assert_eq!(l.stored(9, 7, t(4)), None);
        assert_eq!(l.applied(8, answer(7, 3)), None);
        assert_eq!(l.applied(9, answer(7, 4)), Some(answer(7, 4)));
        assert_eq!(l.stored(8, 7, t(3)), Some(answer(7, 3)));
        assert_eq!(l.waiting(), 0);
    }

    #[test]
    fn an_unacked_entry_is_answered_by_the_log_or_refused_in_time() {
        let mut l = Ledger::default();
        // No ack, but the entry was stored: its turn answers it, with the
        // room's outcome, whichever comes first.
        assert_eq!(l.unconfirmed(1, 7, t(1), 0.0), None);
        assert_eq!(l.applied(1, answer(7, 1)), Some(answer(7, 1)));
        assert_eq!(l.applied(2, answer(7, 2)), None);
        assert_eq!(l.unconfirmed(2, 7, t(2), 0.5), Some(answer(7, 2)));
        assert_eq!(l.waiting(), 0);
        // Not stored: refused once the wait is over, not before.
        assert_eq!(l.unconfirmed(3, 7, t(3), 1.0), None);
        assert!(l.expire(1.0 + UNCONFIRMED_WAIT_S - 0.1).is_empty());
        let refused = l.expire(1.0 + UNCONFIRMED_WAIT_S);
        assert_eq!(refused.len(), 1);
        assert_eq!((refused[0].member, refused[0].seq), (7, t(3)));
        assert!(
            matches!(&refused[0].result, Outcome::Room(Err(Refusal::HostFailure(m))) if m.contains("did not confirm")),
            "{refused:?}"
        );
        // Turning up later all the same, it is answered to nobody again.
        assert_eq!(l.applied(3, answer(7, 3)), None);
        assert_eq!(l.waiting(), 0);
    }

    #[test]
    fn a_meeting_act_the_log_cannot_take_is_refused_as_a_meeting_act() {
        let mut l = Ledger::default();
        let a = l.unreachable(7, Ticket::Meeting(4), "the NATS server is disconnected");
        assert_eq!(a.seq, Ticket::Meeting(4));
        assert!(
            matches!(&a.result, Outcome::Meeting(net::MeetingResult::Refused { message, .. }) if message.contains("cannot be reached")),
            "{a:?}"
        );
        assert_eq!(l.unconfirmed(5, 7, Ticket::Meeting(5), 0.0), None);
        let late = l.expire(UNCONFIRMED_WAIT_S);
        assert!(matches!(
            late[0].result,
            Outcome::Meeting(net::MeetingResult::Refused { .. })
        ));
    }
}
