//! Which thread serves a connection, and where its socket is watched.
//!
//! Sessions run on arbiters of their own (`host --session-threads`). A
//! socket's readiness is dispatched by the reactor of the runtime that
//! registered it: accepted by the zone's (the actix system's) runtime, every
//! frame a member sent woke the zone's thread first, which then woke the
//! session's — a thread crossing on the way in, besides the two a relayed
//! state makes anyway (to the zone, then to the receiver's writer), and the
//! zone's thread busy with every socket's events. [`Spread`] accepts on the
//! zone's runtime and registers each connection with the reactor of the
//! arbiter that will run its session ([`thread_of`]), so its reads wake
//! that thread alone.

use std::hash::{DefaultHasher, Hash, Hasher};
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;

use actix::ArbiterHandle;
use tokio::net::{TcpListener, TcpStream};

/// The session thread (of `n`) that serves the connection from `peer`:
/// the same for the listener, which registers the socket there, and for
/// the upgrade, which starts the session there. Consecutive ports of one
/// address take the threads in turn.
#[must_use]
pub fn thread_of(peer: SocketAddr, n: usize) -> usize {
    if n <= 1 {
        return 0;
    }
    let mut h = DefaultHasher::new();
    peer.ip().hash(&mut h);
    let spread = h.finish().wrapping_add(u64::from(peer.port()));
    usize::try_from(spread % n as u64).unwrap_or(0)
}

/// A listener whose connections are watched by their session's thread.
pub struct Spread {
    listener: TcpListener,
    /// The sessions' threads; empty when they share the zone's (nothing to
    /// move).
    threads: Arc<[ArbiterHandle]>,
}

impl Spread {
    #[must_use]
    pub fn new(listener: TcpListener, threads: Arc<[ArbiterHandle]>) -> Self {
        Self { listener, threads }
    }

    /// Registers `tcp` with the reactor of the thread that will serve it.
    async fn settle(&self, tcp: TcpStream, peer: SocketAddr) -> std::io::Result<TcpStream> {
        if self.threads.is_empty() {
            return Ok(tcp);
        }
        let std = tcp.into_std()?;
        let (tx, rx) = tokio::sync::oneshot::channel();
        let thread = &self.threads[thread_of(peer, self.threads.len())];
        if !thread.spawn(async move {
            let _ = tx.send(TcpStream::from_std(std));
        }) {
            return Err(std::io::Error::other("the session thread has stopped"));
        }
        rx.await
            .map_err(|_| std::io::Error::other("the session thread has stopped"))?
    }
}

impl axum::serve::Listener for Spread {
    type Io = TcpStream;
    type Addr = SocketAddr;

    async fn accept(&mut self) -> (TcpStream, SocketAddr) {
        loop {
            let (tcp, peer) = match self.listener.accept().await {
                Ok(accepted) => accepted,
                Err(e) => {
                    // As axum's own listener: a connection that failed
                    // before it was accepted is that peer's problem; any
                    // other error (out of file descriptors) gets a pause,
                    // not a busy loop.
                    if !is_connection_error(&e) {
                        tracing::error!(error = %e, "cannot accept a connection; retrying in 1 s");
                        tokio::time::sleep(Duration::from_secs(1)).await;
                    }
                    continue;
                }
            };
            // No Nagle: avatar states and voice frames are small and due
            // now.
            if let Err(e) = tcp.set_nodelay(true) {
                tracing::debug!(error = %e, "cannot set TCP_NODELAY");
            }
            match self.settle(tcp, peer).await {
                Ok(tcp) => return (tcp, peer),
                Err(e) => {
                    tracing::warn!(%peer, error = %e, "cannot hand a connection to its thread")
                }
            }
        }
    }

    fn local_addr(&self) -> std::io::Result<SocketAddr> {
        self.listener.local_addr()
    }
}

fn is_connection_error(e: &std::io::Error) -> bool {
    use std::io::ErrorKind::{ConnectionAborted, ConnectionRefused, ConnectionReset};
    matches!(
        e.kind(),
        ConnectionRefused | ConnectionAborted | ConnectionReset
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn consecutive_ports_take_the_threads_in_turn() {
        let at = |port| SocketAddr::from(([127, 0, 0, 1], port));
        let mut counts = [0usize; 2];
        for port in 40_000..40_200 {
            counts[thread_of(at(port), 2)] += 1;
            assert_eq!(thread_of(at(port), 2), thread_of(at(port), 2));
            assert_ne!(thread_of(at(port), 2), thread_of(at(port + 1), 2));
        }
        assert_eq!(counts, [100, 100]);
        assert_eq!(thread_of(at(1), 1), 0);
        assert_eq!(thread_of(at(1), 0), 0);
    }

    #[actix_rt::test]
    async fn a_connection_is_registered_on_its_sessions_thread_and_still_works() {
        use tokio::io::{AsyncReadExt, AsyncWriteExt};
        let threads: Arc<[ArbiterHandle]> = Arc::new([actix::Arbiter::new().handle()]);
        let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
        let addr = listener.local_addr().unwrap();
        let mut spread = Spread::new(listener, threads.clone());
        let client = tokio::spawn(async move {
            let mut c = TcpStream::connect(addr).await.unwrap();
            c.write_all(b"ping").await.unwrap();
            let mut back = [0u8; 4];
            c.read_exact(&mut back).await.unwrap();
            back
        });
        let (mut tcp, _) = axum::serve::Listener::accept(&mut spread).await;
        assert!(tcp.nodelay().unwrap());
        let mut got = [0u8; 4];
        tcp.read_exact(&mut got).await.unwrap();
        tcp.write_all(&got).await.unwrap();
        assert_eq!(&client.await.unwrap(), b"ping");
        threads[0].stop();
    }
}
