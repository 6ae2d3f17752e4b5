//! The floor to measure a host against: a bare tokio-tungstenite broadcast
//! relay. Every message a client sends goes to every other client, and
//! nothing else happens — no hello, no decoding, no zone. Not part of the
//! product; `livingspace load --floor URL` drives it with the same walkers
//! as the host (docs/load.md).
//!
//! ```text
//! cargo run --release -p livingspace-load --example floor -- --bind 127.0.0.1:7979 [--threads N]
//! ```

use std::net::SocketAddr;
use std::sync::{Arc, Mutex};

use clap::Parser;
use futures_util::{SinkExt, StreamExt};
use tokio::sync::mpsc;
use tokio_tungstenite::tungstenite::Message;

#[derive(Parser)]
#[command(about = "A bare WebSocket broadcast relay: the floor for `livingspace load`")]
struct Args {
    /// Address to listen on.
    #[arg(long, default_value = "127.0.0.1:7979")]
    bind: SocketAddr,
    /// Runtime worker threads (default: one per core).
    #[arg(long)]
    threads: Option<usize>,
}

type Peers = Arc<Mutex<Vec<(u64, mpsc::UnboundedSender<Message>)>>>;

fn main() -> std::io::Result<()> {
    let args = Args::parse();
    let mut rt = tokio::runtime::Builder::new_multi_thread();
    if let Some(n) = args.threads {
        rt.worker_threads(n.max(1));
    }
    rt.enable_all().build()?.block_on(serve(args.bind))
}

async fn serve(bind: SocketAddr) -> std::io::Result<()> {
    let listener = tokio::net::TcpListener::bind(bind).await?;
    println!(
        "floor listening on ws://{}/ (pid {})",
        listener.local_addr()?,
        std::process::id()
    );
    let peers: Peers = Arc::default();
    let mut next_id = 0u64;
    loop {
        let (tcp, _) = listener.accept().await?;
        let _ = tcp.set_nodelay(true);
        next_id += 1;
        tokio::spawn(client(tcp, next_id, peers.clone()));
    }
}

async fn client(tcp: tokio::net::TcpStream, id: u64, peers: Peers) {
    // The host's read buffer (tungstenite zeroes all of it before every
    // read; the 128 KiB default is most of a relay's CPU).
    let config = tokio_tungstenite::tungstenite::protocol::WebSocketConfig::default()
        .read_buffer_size(actors::READ_BUFFER);
    let Ok(ws) = tokio_tungstenite::accept_async_with_config(tcp, Some(config)).await else {
        return;
    };
    let (mut sink, mut stream) = ws.split();
    let (tx, mut rx) = mpsc::unbounded_channel::<Message>();
    peers
        .lock()
        .unwrap_or_else(|p| p.into_inner())
        .push((id, tx));
    // What is queued goes out in one flush, as the host's writers do.
    let writer = tokio::spawn(async move {
        'write: while let Some(m) = rx.recv().await {
            if sink.feed(m).await.is_err() {
                break;
            }
            while let Ok(m) = rx.try_recv() {
                if sink.feed(m).await.is_err() {
                    break 'write;
                }
            }
            if sink.flush().await.is_err() {
                break;
            }
        }
    });
    while let Some(Ok(m)) = stream.next().await {
        if m.is_close() {
            break;
        }
        if !(m.is_binary() || m.is_text()) {
            continue;
        }
        for (other, tx) in peers.lock().unwrap_or_else(|p| p.into_inner()).iter() {
            if *other != id {
                let _ = tx.send(m.clone());
            }
        }
    }
    peers
        .lock()
        .unwrap_or_else(|p| p.into_inner())
        .retain(|(other, _)| *other != id);
    writer.abort();
}
