//! Reaching a host: the URL mended to a ws:// one, the handshake (hello,
//! then the welcome or the refusal), the socket's writer task, and the
//! backoff between reconnection attempts. Imports nothing else of the
//! crate.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use futures_util::{SinkExt, StreamExt};
use net::{
    ClientMsg, Encoding, Frame, Hello, Limits, OwnedFrame, ServerMsg, Welcome, decode, encode,
};
use tokio::sync::mpsc;
use tokio_tungstenite::tungstenite::{self, Message};

use crate::client::JoinError;

/// The host's address as a `ws://` URL: `http://` and a bare `HOST:PORT`
/// are taken, the path defaults to `/ws`; `wss://` and other schemes are
/// refused with the fix.
pub fn mend_url(url: &str) -> Result<String, JoinError> {
    let bad = |why: &str| JoinError::Url {
        url: url.to_string(),
        why: why.to_string(),
    };
    let rest = if let Some(r) = url.strip_prefix("ws://") {
        r
    } else if let Some(r) = url.strip_prefix("http://") {
        r
    } else if url.starts_with("wss://") || url.starts_with("https://") {
        return Err(bad(
            "TLS is not supported yet; use ws:// (or put a TLS proxy in front of the host)",
        ));
    } else if url.contains("://") {
        return Err(bad("use a ws:// URL such as ws://127.0.0.1:7878/ws"));
    } else {
        url
    };
    let (authority, path) = rest.split_once('/').unwrap_or((rest, ""));
    if authority.is_empty() {
        return Err(bad("no host in the URL; use ws://HOST:PORT/ws"));
    }
    let path = if path.is_empty() { "ws" } else { path };
    Ok(format!("ws://{authority}/{path}"))
}

/// The current connection's writer task (a reconnect starts a new one).
pub(crate) type Writer = Arc<Mutex<Option<tokio::task::JoinHandle<()>>>>;

pub(crate) enum WriterCmd {
    Send(Message),
    /// Stop everything but keep the TCP connection open (a simulated kill).
    Freeze,
}

pub(crate) type Ws =
    tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

/// What the client reads: each frame of connection `generation`, then
/// `None` when that connection's stream ends.
pub(crate) type Tagged = (u64, Option<Result<Message, tungstenite::Error>>);

pub(crate) fn tagged(
    stream: futures_util::stream::SplitStream<Ws>,
    generation: u64,
) -> impl futures_util::Stream<Item = Tagged> {
    stream
        .map(move |m| (generation, Some(m)))
        .chain(futures_util::stream::once(
            async move { (generation, None) },
        ))
}

/// Connects to `url`, says `hello` and waits for the welcome; answers with
/// the socket, the welcome and the bytes sent and received.
pub(crate) async fn handshake(
    url: &str,
    hello: &Hello,
    within: Duration,
) -> Result<(Ws, Welcome, u64, u64), JoinError> {
    let timeout = || JoinError::Timeout {
        url: url.to_string(),
        secs: within.as_secs(),
    };
    let (mut ws, _) = tokio::time::timeout(
        within,
        // No Nagle: states and voice frames are small and due now.
        tokio_tungstenite::connect_async_with_config(url, None, true),
    )
    .await
    .map_err(|_| timeout())?
    .map_err(|e| JoinError::Connect {
        url: url.to_string(),
        source: Box::new(e),
    })?;
    let mut bytes_sent = 0u64;
    let mut bytes_received = 0u64;
    let frame = encode(&ClientMsg::Hello(hello.clone()), Encoding::Binary)
        .map_err(|e| JoinError::Protocol(e.to_string()))?;
    bytes_sent += frame.len() as u64;
    ws.send(to_message(frame))
        .await
        .map_err(|e| JoinError::Connect {
            url: url.to_string(),
            source: Box::new(e),
        })?;
    let limits = Limits {
        max_message_bytes: usize::MAX,
    };
    let welcome = tokio::time::timeout(within, async {
        while let Some(msg) = ws.next().await {
            let msg = msg.map_err(|e| JoinError::Protocol(e.to_string()))?;
            let Message::Binary(b) = msg else {
                if let Message::Close(_) = msg {
                    return Err(JoinError::Closed);
                }
                continue;
            };
            bytes_received += b.len() as u64;
            match decode::<ServerMsg>(Frame::Binary(&b), Some(Encoding::Binary), &limits) {
                Ok(ServerMsg::Welcome(w)) => return Ok(w),
                Ok(ServerMsg::Reject(r)) => return Err(JoinError::Rejected(r)),
                Ok(ServerMsg::Error(e)) => {
                    return Err(JoinError::Protocol(format!(
                        "the host answered the hello with an error: {}",
                        e.message
                    )));
                }
                Ok(_) => continue,
                Err(e) => return Err(JoinError::Protocol(e.to_string())),
            }
        }
        Err(JoinError::Closed)
    })
    .await
    .map_err(|_| timeout())??;
    Ok((ws, welcome, bytes_sent, bytes_received))
}

pub(crate) fn to_message(frame: OwnedFrame) -> Message {
    match frame {
        OwnedFrame::Text(t) => Message::Text(t.into()),
        OwnedFrame::Binary(b) => Message::Binary(b.into()),
    }
}

pub(crate) async fn write_loop<S>(mut sink: S, mut rx: mpsc::UnboundedReceiver<WriterCmd>)
where
    S: futures_util::Sink<Message> + Unpin,
{
    while let Some(cmd) = rx.recv().await {
        match cmd {
            WriterCmd::Send(msg) => {
                if sink.send(msg).await.is_err() {
                    return;
                }
            }
            WriterCmd::Freeze => {
                // Hold the socket open and silent for as long as the runtime
                // lives: to the host this looks like a cut network.
                std::future::pending::<()>().await;
            }
        }
    }
    let _ = sink.close().await;
}

/// Backoff before reconnection attempt `n` (from 0): 100 ms doubling to
/// 1.6 s.
pub(crate) fn backoff(n: u32) -> Duration {
    Duration::from_millis(100 << n.min(4))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn urls_are_mended_or_refused() {
        assert_eq!(mend_url("ws://h:1/ws").unwrap(), "ws://h:1/ws");
        assert_eq!(mend_url("http://h:1/").unwrap(), "ws://h:1/ws");
        assert_eq!(mend_url("h:1").unwrap(), "ws://h:1/ws");
        assert_eq!(mend_url("ws://h:1/custom").unwrap(), "ws://h:1/custom");
        assert!(
            mend_url("wss://h/ws")
                .unwrap_err()
                .to_string()
                .contains("TLS")
        );
        assert!(mend_url("ftp://h/ws").is_err());
        assert!(mend_url("ws:///ws").is_err());
    }
}
