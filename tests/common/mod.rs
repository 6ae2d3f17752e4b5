//! The multi-client harness: a real host in-process on port 0, real clients
//! (the `actors::join` code that `livingspace join` runs), and a raw socket
//! for saying what no well-behaved client would.

#![allow(dead_code)] // each test file uses a different part of the harness

pub mod cdp;
pub mod nats;
pub mod process;
pub mod spectral;

use std::time::Duration;

use actors::{ClientEvent, ClientHandle, Host, HostConfig, JoinOptions, SessionConfig};
use futures_util::{SinkExt, StreamExt};
use net::{ClientMsg, Encoding, Frame, Hello, Limits, OwnedFrame, PROTOCOL_VERSION, ServerMsg};
use tokio_tungstenite::tungstenite::Message;
use world::{Driver, Viewpoint};

pub const SOON: Duration = Duration::from_secs(3);

/// A host on a free port with short, test-sized heartbeats: sessions time
/// out after a second (and are held half a second for a resume), and pilots send a dead-reckoning heartbeat ten times
/// a second, so that a test sees states flow without waiting 5 s.
pub async fn host_with(f: impl FnOnce(&mut HostConfig)) -> Host {
    let mut cfg = HostConfig {
        bind: "127.0.0.1:0".parse().unwrap(),
        reckoning: world::reckon::Policy {
            heartbeat_s: 0.1,
            ..world::reckon::Policy::default()
        },
        session: SessionConfig {
            heartbeat: Duration::from_millis(200),
            timeout: Duration::from_secs(1),
            ..SessionConfig::default()
        },
        // A dropped member is held this long for a resume before the others
        // are told it left.
        resume_window: Duration::from_millis(500),
        ..HostConfig::default()
    };
    f(&mut cfg);
    Host::start(cfg).await.expect("host starts")
}

pub async fn host() -> Host {
    host_with(|_| {}).await
}

pub fn opts(host: &Host, name: &str) -> JoinOptions {
    JoinOptions::new(host.ws_url(), name)
}

pub async fn client(host: &Host, name: &str) -> ClientHandle {
    actors::join(opts(host, name)).await.expect("join")
}

pub async fn walker(host: &Host, name: &str, x: f32) -> ClientHandle {
    let mut o = opts(host, name);
    o.driver = Driver::Circle {
        radius: 1.0,
        speed: 1.0,
    };
    o.start = Viewpoint::new(glam::Vec3::new(x, 0.0, 0.0), 0.0);
    actors::join(o).await.expect("join")
}

/// Waits until `pred` holds of the client's report, or panics with `what`.
pub async fn until(c: &ClientHandle, what: &str, pred: impl Fn(&actors::Report) -> bool) {
    let deadline = tokio::time::Instant::now() + SOON;
    while !pred(&c.report()) {
        assert!(
            tokio::time::Instant::now() < deadline,
            "timed out waiting for {what}: {:#?}",
            c.report()
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

/// Updates `watcher` has received from `peer` so far.
pub fn updates_from(watcher: &ClientHandle, peer: u64) -> u64 {
    watcher
        .report()
        .peers
        .iter()
        .find(|p| p.id == peer)
        .map_or(0, |p| p.updates_received)
}

/// Asserts that `watcher` keeps receiving `peer`'s states: the host is
/// still serving everyone else.
pub async fn still_flowing(watcher: &ClientHandle, peer: u64) {
    let before = updates_from(watcher, peer);
    until(watcher, "states to keep flowing", |_| {
        updates_from(watcher, peer) >= before + 3
    })
    .await;
}

pub fn is_left(id: u64) -> impl Fn(&ClientEvent) -> bool {
    move |e| matches!(e, ClientEvent::MemberLeft { id: got, .. } if *got == id)
}

type Ws =
    tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

/// A raw WebSocket to the host: it sends exactly the bytes a test says.
pub struct Raw {
    pub ws: Ws,
    pub encoding: Encoding,
}

// One value at a time in a test: boxing the message would only make every
// match on it noisier.
#[allow(clippy::large_enum_variant)]
pub enum Recv {
    Msg(ServerMsg),
    Closed(Option<String>),
}

impl Raw {
    pub async fn connect(host: &Host, encoding: Encoding) -> Raw {
        let (ws, _) = tokio_tungstenite::connect_async(host.ws_url())
            .await
            .unwrap();
        Raw { ws, encoding }
    }

    /// Connects and says a valid hello; returns after the welcome.
    pub async fn joined(host: &Host, encoding: Encoding, name: &str) -> Raw {
        let mut raw = Raw::connect(host, encoding).await;
        raw.send(&ClientMsg::Hello(hello(name, encoding))).await;
        match raw.recv_skipping_pings().await {
            Recv::Msg(ServerMsg::Welcome(_)) => raw,
            _ => panic!("no welcome"),
        }
    }

    pub async fn send(&mut self, msg: &ClientMsg) {
        let frame = net::encode(msg, self.encoding).unwrap();
        self.send_frame(frame).await;
    }

    pub async fn send_frame(&mut self, frame: OwnedFrame) {
        let m = match frame {
            OwnedFrame::Text(t) => Message::Text(t.into()),
            OwnedFrame::Binary(b) => Message::Binary(b.into()),
        };
        self.ws.send(m).await.unwrap();
    }

    pub async fn text(&mut self, s: &str) {
        self.send_frame(OwnedFrame::Text(s.to_string())).await;
    }

    pub async fn binary(&mut self, b: &[u8]) {
        self.send_frame(OwnedFrame::Binary(b.to_vec())).await;
    }

    /// The next control message (either encoding), or the close.
    pub async fn recv(&mut self) -> Recv {
        let limits = Limits {
            max_message_bytes: usize::MAX,
        };
        loop {
            let next = tokio::time::timeout(SOON, self.ws.next())
                .await
                .expect("the host answers in time");
            let frame = match &next {
                Some(Ok(Message::Text(t))) => Frame::Text(t.as_str()),
                Some(Ok(Message::Binary(b))) => Frame::Binary(b),
                Some(Ok(Message::Close(c))) => {
                    return Recv::Closed(c.as_ref().map(|c| c.reason.to_string()));
                }
                Some(Ok(_)) => continue,
                Some(Err(_)) | None => return Recv::Closed(None),
            };
            return Recv::Msg(
                net::decode(frame, None, &limits).expect("host sends valid messages"),
            );
        }
    }

    pub async fn recv_skipping_pings(&mut self) -> Recv {
        loop {
            match self.recv().await {
                Recv::Msg(
                    ServerMsg::Ping(_)
                    | ServerMsg::State(_)
                    | ServerMsg::MemberJoined(_)
                    | ServerMsg::MemberLeft(_)
                    | ServerMsg::Chat(_)
                    | ServerMsg::Meeting(_)
                    | ServerMsg::Mix(_),
                ) => {}
                other => return other,
            }
        }
    }

    /// The next error reply: its code and message.
    pub async fn error(&mut self) -> (net::ErrorCode, String) {
        match self.recv_skipping_pings().await {
            Recv::Msg(ServerMsg::Error(e)) => (e.code, e.message),
            Recv::Msg(m) => panic!("expected an error, got {m:?}"),
            Recv::Closed(r) => panic!("expected an error, the host closed: {r:?}"),
        }
    }

    /// Proves the session still works: a ping gets its pong.
    pub async fn still_served(&mut self) {
        self.send(&ClientMsg::Ping(net::Ping { nonce: 77 })).await;
        match self.recv_skipping_pings().await {
            Recv::Msg(ServerMsg::Pong(p)) => assert_eq!(p.nonce, 77),
            _ => panic!("no pong"),
        }
    }
}

pub fn hello(name: &str, encoding: Encoding) -> Hello {
    Hello {
        protocol: PROTOCOL_VERSION,
        name: name.into(),
        token: None,
        encoding,
        avatar: None,
        watch: false,
        resume: None,
        password: None,
        moderator_token: None,
    }
}

/// A TCP proxy in front of the host that can cut every connection through
/// it at once, as a dropped network would (the host and the client each see
/// their socket end, and nothing else).
pub struct Cutter {
    pub addr: std::net::SocketAddr,
    cut: tokio::sync::watch::Sender<u64>,
}

impl Cutter {
    pub async fn start(to: std::net::SocketAddr) -> Cutter {
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
        let addr = listener.local_addr().unwrap();
        let (cut, cuts) = tokio::sync::watch::channel(0u64);
        tokio::spawn(async move {
            while let Ok((mut inbound, _)) = listener.accept().await {
                let mut cuts = cuts.clone();
                cuts.mark_unchanged();
                tokio::spawn(async move {
                    let Ok(mut outbound) = tokio::net::TcpStream::connect(to).await else {
                        return;
                    };
                    tokio::select! {
                        _ = tokio::io::copy_bidirectional(&mut inbound, &mut outbound) => {}
                        _ = cuts.changed() => {}
                    }
                });
            }
        });
        Cutter { addr, cut }
    }

    pub fn url(&self) -> String {
        format!("ws://{}/ws", self.addr)
    }

    pub fn cut(&self) {
        self.cut.send_modify(|n| *n += 1);
    }
}

/// A member joined with `o`, started 0.6 m in front of the conference
/// room's `chair`, facing it, and sat on it (acknowledged).
pub async fn seated(mut o: JoinOptions, chair: &str) -> ClientHandle {
    o.start = Viewpoint::new(
        world::scene::conference_room().chairs[chair].position + glam::Vec3::Z * 0.6,
        std::f32::consts::PI,
    );
    let name = o.name.clone();
    let c = actors::join(o).await.expect("join");
    let sat = c
        .acts()
        .act(world::objects::Intent::Sit {
            chair: Some(chair.into()),
        })
        .await;
    assert!(
        matches!(sat, Some(net::Outcome::Applied { .. })),
        "{name} sits: {sat:?}"
    );
    c
}
