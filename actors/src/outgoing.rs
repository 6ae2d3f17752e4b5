//! A message the zone sends to many members, encoded once for them all.
//!
//! The zone relays each avatar state to every member whose interest it
//! meets — tens of them in a full room — and each member's session used to
//! encode it afresh (an allocation and a copy per receiver, on the
//! sessions' threads). An [`Outgoing`] carries the message with its frame in
//! each encoding, made by the first session that needs it and shared by
//! the others: axum's `Message` holds `Bytes`, so each receiver's copy is a
//! reference count, not a buffer.

use std::sync::OnceLock;

use axum::extract::ws::Message;
use net::{Encoding, OwnedFrame, ServerMsg};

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
