//! The meeting from the participant's side: acts out (chat, hands,
//! moderation, one's own mix), numbered and matched to their outcomes,
//! and what the host tells of the meeting (chat messages, its state, our
//! own mix) into the report. Reaches the Client actor only through a
//! `Recipient<Meet>`; uses `client::report`.

use std::collections::HashMap;
use std::time::{Duration, Instant};

use actix::prelude::*;
use net::{ChatMessage, MeetingAct, MeetingOutcome, MeetingResult, MeetingState, MixSettings};
use tokio::sync::oneshot;

use crate::client::report::{ChatSeen, ChatSent, MeetingActReport, Shared, tally};

/// Send a meeting act; answers with its result (`None` if the connection
/// ended first, or no outcome came in time).
#[derive(Message)]
#[rtype(result = "()")]
pub(crate) struct Meet {
    pub(crate) act: MeetingAct,
    pub(crate) reply: oneshot::Sender<MeetingResult>,
}

/// Which row of the report an act has.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Row {
    Chat(usize),
    Act(usize),
}

/// Meeting acts awaiting their outcome.
#[derive(Debug)]
pub(crate) struct Meets {
    next: u32,
    waiting: HashMap<u32, (Row, oneshot::Sender<MeetingResult>, Instant)>,
    timeout: Duration,
}

impl Default for Meets {
    fn default() -> Self {
        Self {
            next: 0,
            waiting: HashMap::new(),
            timeout: Duration::from_secs(30),
        }
    }
}

impl Meets {
    /// Numbers an act about to be sent and gives it a row of the report,
    /// `unanswered` until its outcome comes.
    pub(crate) fn number(&mut self, shared: &Shared, act: &MeetingAct) -> (u32, Row) {
        let seq = self.next;
        self.next = self.next.wrapping_add(1);
        let mut t = tally(shared);
        let t_s = t.started.elapsed().as_secs_f64();
        let row = match act {
            MeetingAct::Say { text } | MeetingAct::Tell { text, .. } => {
                t.report.chat_sent.push(ChatSent {
                    t_s,
                    to: act.target(),
                    text: text.clone(),
                    result: "unanswered".into(),
                    seq: None,
                    reason: None,
                });
                Row::Chat(t.report.chat_sent.len() - 1)
            }
            _ => {
                t.report.meeting_acts.push(MeetingActReport {
                    t_s,
                    act: serde_json::to_value(act).unwrap_or_default(),
                    result: "unanswered".into(),
                    reason: None,
                });
                Row::Act(t.report.meeting_acts.len() - 1)
            }
        };
        (seq, row)
    }

    pub(crate) fn sent(&mut self, seq: u32, row: Row, reply: oneshot::Sender<MeetingResult>) {
        self.waiting.insert(seq, (row, reply, Instant::now()));
    }

    /// The connection is gone: no outcome will come.
    pub(crate) fn forget(&mut self) {
        self.waiting.clear();
    }

    /// Gives up on acts that have waited longer than the timeout (the
    /// report keeps them `unanswered`).
    pub(crate) fn expire(&mut self, now: Instant) {
        let timeout = self.timeout;
        self.waiting
            .retain(|_, (_, _, at)| now.saturating_duration_since(*at) < timeout);
    }

    pub(crate) fn resolve(&mut self, shared: &Shared, o: MeetingOutcome) {
        let Some((row, tx, _)) = self.waiting.remove(&o.seq) else {
            return;
        };
        let (result, reason, chat) = match &o.result {
            MeetingResult::Done { chat } => ("done", None, *chat),
            MeetingResult::Refused { message, .. } => ("refused", Some(message.clone()), None),
        };
        {
            let mut t = tally(shared);
            match row {
                Row::Chat(i) => {
                    if let Some(c) = t.report.chat_sent.get_mut(i) {
                        c.result = result.into();
                        c.reason = reason;
                        c.seq = chat;
                    }
                }
                Row::Act(i) => {
                    if let Some(a) = t.report.meeting_acts.get_mut(i) {
                        a.result = result.into();
                        a.reason = reason;
                    }
                }
            }
        }
        let _ = tx.send(o.result);
    }
}

/// A chat message from the host, into the report (once: one seen again
/// after a resume's welcome is not counted twice).
pub(crate) fn chat_seen(shared: &Shared, m: &ChatMessage) -> bool {
    let mut t = tally(shared);
    if t.report.chat_received.iter().any(|c| c.seq == m.seq) {
        return false;
    }
    let t_s = t.started.elapsed().as_secs_f64();
    t.report.chat_received.push(ChatSeen {
        t_s,
        seq: m.seq,
        from: m.from,
        name: m.name.clone(),
        to: m.to,
        text: m.text.clone(),
    });
    true
}

pub(crate) fn meeting_seen(shared: &Shared, s: &MeetingState) {
    tally(shared).report.meeting = s.clone();
}

pub(crate) fn mix_seen(shared: &Shared, m: MixSettings) {
    tally(shared).report.mix = m;
}
