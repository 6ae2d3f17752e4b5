//! What the zone sends members, and how it reaches them.
//!
//! The zone relays each avatar state to every member whose interest it
//! meets — a hundred and more in a full room. An [`Outgoing`] carries the
//! message with its frame in each encoding, made the first time a receiver
//! needs it and shared by the others: axum's `Message` holds `Bytes`, so
//! each receiver's copy is a reference count, not a buffer.
//!
//! A [`Conn`] is a member's connection as the zone holds it: the zone puts
//! the frame straight into the connection's bounded queue ([`Outlet`]),
//! which the socket's writer drains. A relayed state used to go to the
//! receiver's session actor first (a message across threads per receiver
//! — about 200,000 a second in a room of a thousand — and a turn of the
//! session's thread before the writer saw it); now a burst of states to one
//! receiver wakes its writer once. The session is told only what it must
//! act on: a closing notice, or that the member fell behind.

use std::sync::{Arc, OnceLock};

use actix::prelude::*;
use axum::extract::ws::Message;
use net::{Closing, Encoding, OwnedFrame, ServerMsg};

use crate::conn::outbox::{Behind, Key, Kind, Outlet};

/// What a member's session must act on. (Messages for the member go
/// straight into its connection's queue: [`Conn::send`].)
#[derive(Message, Debug, Clone)]
#[rtype(result = "()")]
pub enum Outbound {
    /// Deliver this closing notice, then close the connection.
    Close(Closing),
    /// The member's queue is past its bounds: disconnect it, saying why.
    Behind(Behind),
    /// The host is drained for an upgrade: close with `net::close::MOVED`
    /// and this reason, so the client resumes on another host of the zone.
    Move(String),
    /// A single host is restarting, keeping its members: close with
    /// `net::close::RESTARTING` and this reason, so the client resumes
    /// here once the host is back.
    Restart(String),
}

#[derive(Debug)]
pub struct Outgoing {
    msg: ServerMsg,
    binary: OnceLock<Result<Message, String>>,
    json: OnceLock<Result<Message, String>>,
}

impl Outgoing {
    #[must_use]
    pub fn new(msg: ServerMsg) -> Self {
        Self {
            msg,
            binary: OnceLock::new(),
            json: OnceLock::new(),
        }
    }

    #[must_use]
    pub fn msg(&self) -> &ServerMsg {
        &self.msg
    }

    /// The message's frame in `encoding`, encoded the first time it is
    /// asked for and shared after. Errs (every time) if it cannot be
    /// encoded.
    pub fn frame(&self, encoding: Encoding) -> Result<Message, String> {
        let cell = match encoding {
            Encoding::Binary => &self.binary,
            Encoding::Json => &self.json,
        };
        cell.get_or_init(|| {
            net::encode(&self.msg, encoding)
                .map(to_message)
                .map_err(|e| e.to_string())
        })
        .clone()
    }
}

/// How a message may be thinned in a member's outbox.
#[must_use]
pub fn kind_of(msg: &ServerMsg) -> Kind {
    match msg {
        ServerMsg::State(p) => Kind::Latest(Key::Avatar(p.id)),
        ServerMsg::Poses(_) => Kind::Latest(Key::Poses),
        ServerMsg::DroneEcho(_) => Kind::Latest(Key::Echo),
        _ => Kind::Control,
    }
}

/// A latest-only message's place in its key's order: an avatar state's
/// `time_us` (the sender's pilot clock, which the drones order by too).
#[must_use]
pub fn order_of(msg: &ServerMsg) -> u64 {
    match msg {
        ServerMsg::State(p) => p.state.time_us,
        _ => 0,
    }
}

/// A member's connection, as the zone reaches it.
#[derive(Clone)]
pub struct Conn {
    /// The member's session: told to close, or that the member fell
    /// behind.
    pub session: Recipient<Outbound>,
    /// The queue the connection's writer drains.
    pub outlet: Arc<Outlet<Message>>,
    /// The encoding the member chose in its hello.
    pub encoding: Encoding,
}

impl Conn {
    /// Queues `out` for the member, in its encoding. A member found behind
    /// is left to its session, which disconnects it with the reason (the
    /// outlet drops what comes after).
    pub fn send(&self, out: &Outgoing) {
        self.send_all([out]);
    }

    /// Queues several messages for the member at once: one lock of its
    /// queue and one wake of its writer (see [`Outlet::push_all`]).
    pub fn send_all<'a>(&self, outs: impl IntoIterator<Item = &'a Outgoing>) {
        self.queue(outs, true);
    }

    /// Queues messages that may wait for the member's next write
    /// ([`Outlet::push_all_deferred`]); the caller has them written within
    /// its bound with [`Conn::wake_deferred`].
    pub fn send_deferred<'a>(&self, outs: impl IntoIterator<Item = &'a Outgoing>) {
        self.queue(outs, false);
    }

    /// Has the member's deferred messages written if the first has waited
    /// `longer_than`; answers whether some still wait
    /// ([`Outlet::wake_deferred`]).
    pub fn wake_deferred(&self, longer_than: std::time::Duration) -> bool {
        self.outlet.wake_deferred(longer_than)
    }

    fn queue<'a>(&self, outs: impl IntoIterator<Item = &'a Outgoing>, wake: bool) {
        let frames = outs
            .into_iter()
            .filter_map(|out| match out.frame(self.encoding) {
                Ok(frame) => Some((kind_of(out.msg()), order_of(out.msg()), frame)),
                Err(e) => {
                    tracing::error!(error = %e, "cannot encode a message for a member");
                    None
                }
            });
        let queued = if wake {
            self.outlet.push_all_ordered(frames)
        } else {
            self.outlet.push_all_deferred(frames)
        };
        if let Err(behind) = queued {
            self.session.do_send(Outbound::Behind(behind));
        }
    }

    /// Queues one of the mixer's voice frames for the member (dropped past
    /// the queue's voice bound, as the outbox's rules say).
    pub fn send_voice(&self, frame: Vec<u8>) {
        if let Err(behind) = self.outlet.push(Kind::Voice, Message::Binary(frame.into())) {
            self.session.do_send(Outbound::Behind(behind));
        }
    }

    /// Tells the member the host is closing its connection, and why; the
    /// session sends the notice and closes.
    pub fn close(&self, closing: Closing) {
        self.session.do_send(Outbound::Close(closing));
    }

    /// Closes the connection so that its client resumes elsewhere
    /// ([`Outbound::Move`]).
    pub fn move_away(&self, reason: String) {
        self.session.do_send(Outbound::Move(reason));
    }

    /// Closes the connection so that its client resumes here once the
    /// host has restarted ([`Outbound::Restart`]).
    pub fn restarting(&self, reason: String) {
        self.session.do_send(Outbound::Restart(reason));
    }
}

/// A frame as the WebSocket sends it.
#[must_use]
pub fn to_message(frame: OwnedFrame) -> Message {
    match frame {
        OwnedFrame::Text(t) => Message::Text(t.into()),
        OwnedFrame::Binary(b) => Message::Binary(b.into()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use net::PeerState;

    #[test]
    fn each_encoding_is_made_once_and_shared() {
        let state = ServerMsg::State(PeerState {
            id: 7,
            state: world::AvatarState::default(),
        });
        let out = Outgoing::new(state.clone());
        let (Ok(Message::Binary(a)), Ok(Message::Binary(b))) =
            (out.frame(Encoding::Binary), out.frame(Encoding::Binary))
        else {
            panic!("binary frames");
        };
        // The same buffer, not a copy; the bytes a session would have made.
        assert_eq!(a.as_ptr(), b.as_ptr());
        let Ok(OwnedFrame::Binary(want)) = net::encode(&state, Encoding::Binary) else {
            panic!("encodes");
        };
        assert_eq!(&a[..], &want[..]);
        let (Ok(Message::Text(j)), Ok(Message::Text(k))) =
            (out.frame(Encoding::Json), out.frame(Encoding::Json))
        else {
            panic!("text frames");
        };
        assert_eq!(j.as_str().as_ptr(), k.as_str().as_ptr());
        let Ok(OwnedFrame::Text(want)) = net::encode(&state, Encoding::Json) else {
            panic!("encodes");
        };
        assert_eq!(j.as_str(), want);
        assert!(matches!(out.msg(), ServerMsg::State(p) if p.id == 7));
    }
}
