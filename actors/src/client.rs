//! The participant side of a connection: [`join`] says hello, waits for the
//! welcome, then starts a Client actor that owns the connection and a Pilot
//! that feeds it avatar states. The same code runs `livingspace join`, the
//! demo's bots and the integration tests' clients.
//!
//! The [`Report`] is the JSON that `join --report` writes (documented in
//! docs/report.md); the client keeps it current as it goes, so it can be
//! read at any time, including after the connection is gone.
//!
//! A connection that drops (an error, an end without a close, a silent
//! host) is not the end: the client reconnects by itself, backing off from
//! 100 ms to 1.6 s between tries, with the resume token of its last welcome,
//! for as long as the host holds members for a resume (the welcome's
//! `resume_window_ms`). Within it, it comes back as the same avatar, on its
//! seat, where it stood; a host that no longer knows the token (restarted,
//! or the window passed) takes it in afresh, and the report says so. With
//! fallback hosts (a cluster's, [`JoinOptions::fallback`]) it tries the
//! host it was on, then each fallback in turn: the token works on any host
//! of the zone.

use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use actix::prelude::*;
use futures_util::{SinkExt, StreamExt};
use net::{
    ClientMsg, Encoding, ErrorMsg, Frame, Hello, Leave, LeaveReason, Limits, OwnedFrame,
    PROTOCOL_VERSION, Ping, Pong, Reject, ServerMsg, Welcome, decode, encode,
};
use serde::Serialize;
use tokio::sync::mpsc;
use tokio_tungstenite::tungstenite::{self, Message};
use world::{AvatarId, Driver, Viewpoint};

use ::audio::phone::{Phone, PhoneError, PhoneStats};
use ::audio::{SinkSpec, SourceSpec};

use crate::pilot::{DroneError, Echo, Pilot, PilotState, Resend};

/// How to join, and how to move once in.
#[derive(Debug, Clone)]
pub struct JoinOptions {
    /// `ws://HOST:PORT/ws` (an `http://` URL or one without `/ws` is
    /// accepted and mended).
    pub url: String,
    pub name: String,
    pub token: Option<String>,
    pub driver: Driver,
    pub start: Viewpoint,
    /// Driver sampling rate, Hz.
    pub sample_hz: f32,
    /// Give up on the connection and welcome after this long.
    pub connect_timeout: Duration,
    /// Overrides the protocol version in the hello (tests of the version
    /// check; leave `None`).
    pub protocol_override: Option<u16>,
    /// The avatar file to wear, sent in the hello (`None`: the host's
    /// default avatar).
    pub avatar: Option<Vec<u8>>,
    /// What this participant says (`None`: silent).
    pub mic: Option<SourceSpec>,
    /// Where the host's mix goes (`None`: counted, then dropped).
    pub speaker: Option<SinkSpec>,
    /// Loses and delays this participant's outgoing voice frames (tests
    /// of the jitter buffer over a real host; leave `None`).
    pub uplink: Option<::audio::link::LinkConfig>,
    /// The zone's password, if it has one.
    pub password: Option<String>,
    /// Reconnect by itself when the connection drops (see the module
    /// docs); `false` ends the client instead.
    pub reconnect: bool,
    /// Other hosts of the same zone (a cluster, docs/cluster.md) to
    /// reconnect to when `url`'s is gone: tried in turn after it, each
    /// with the resume token, which works on any host of the zone.
    pub fallback: Vec<String>,
    /// How long an intent waits for its outcome before `act` gives up with
    /// `None` (the host answers every intent it reads; one it drops unread
    /// over a rate limit gets no answer).
    pub act_timeout: Duration,
}

impl JoinOptions {
    #[must_use]
    pub fn new(url: impl Into<String>, name: impl Into<String>) -> Self {
        Self {
            url: url.into(),
            name: name.into(),
            token: None,
            driver: Driver::Still,
            start: Viewpoint::new(glam::Vec3::ZERO, 0.0),
            sample_hz: 60.0,
            connect_timeout: Duration::from_secs(10),
            protocol_override: None,
            avatar: None,
            mic: None,
            speaker: None,
            uplink: None,
            password: None,
            reconnect: true,
            fallback: Vec::new(),
            act_timeout: Duration::from_secs(30),
        }
    }
}

#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum JoinError {
    #[error("bad host URL '{url}': {why}")]
    Url { url: String, why: String },
    #[error("cannot connect to {url}: {source} (is `livingspace host` running there?)")]
    Connect {
        url: String,
        source: Box<tungstenite::Error>,
    },
    #[error("the host refused to let us in: {}", .0.message)]
    Rejected(Reject),
    #[error("no welcome from {url} within {secs} s")]
    Timeout { url: String, secs: u64 },
    #[error("the host broke the protocol: {0}")]
    Protocol(String),
    #[error("the connection closed before the welcome")]
    Closed,
    #[error("voice: {0}")]
    Voice(#[from] PhoneError),
}

/// Something a test or a UI may want to react to.
#[derive(Debug, Clone, PartialEq)]
pub enum ClientEvent {
    MemberJoined {
        id: AvatarId,
        name: String,
    },
    MemberLeft {
        id: AvatarId,
        reason: LeaveReason,
    },
    Error(ErrorMsg),
    /// The connection is over; why, in words.
    Closed {
        reason: String,
    },
    /// The connection dropped and is back: as the same member (`resumed`),
    /// or afresh as avatar `id` when the host no longer knew us.
    Reconnected {
        id: AvatarId,
        resumed: bool,
    },
}

/// What one participant saw of another.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct PeerReport {
    pub id: AvatarId,
    pub name: String,
    pub updates_received: u64,
    /// Last known root position `[x, y, z]`, metres; `null` before any state.
    pub last_position: Option<[f32; 3]>,
    /// Still in the zone when the report was taken.
    pub present: bool,
    /// Why it left, when it did.
    pub left: Option<LeaveReason>,
    /// Content hash of the avatar it wears (`GET /avatars/HASH`); `null`
    /// for the host's default avatar.
    pub avatar: Option<String>,
}

impl PeerReport {
    /// A member as first seen (in the welcome, or joining later).
    fn seen(m: &net::Member) -> Self {
        Self {
            id: m.id,
            name: m.name.clone(),
            updates_received: 0,
            last_position: m.state.map(|s| s.pos_world.to_array()),
            present: true,
            left: None,
            avatar: m.avatar.clone(),
        }
    }
}

/// The report `join --report FILE` writes (docs/report.md).
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Report {
    pub id: AvatarId,
    pub name: String,
    pub host: String,
    pub protocol: u16,
    pub duration_s: f64,
    pub updates_sent: u64,
    /// Updates sent per second of connection (dead reckoning's figure).
    pub updates_per_s: f64,
    pub updates_received: u64,
    pub bytes_sent: u64,
    pub bytes_received: u64,
    pub peers: Vec<PeerReport>,
    pub errors: Vec<String>,
    /// Why the connection ended (`null` while it is open).
    pub closed: Option<String>,
    /// How far the host's drone of this avatar was from the truth, from
    /// the host's echoes (`null` before the first).
    pub drone_error: Option<DroneErrorReport>,
    /// Every intent sent, with what became of it.
    pub actions: Vec<crate::acts::ActionReport>,
    /// Every gesture seen (by anyone, this member included): who did what
    /// to which object.
    pub gestures_seen: Vec<crate::acts::GestureSeen>,
    /// Every change to a shared object seen (gestures aside), in order.
    pub changes_seen: Vec<crate::acts::ChangeSeen>,
    /// Each slideboard as this member last saw it.
    pub boards: BTreeMap<String, crate::acts::BoardReport>,
    pub voice: VoiceReport,
    /// Times the connection dropped and came back.
    pub reconnects: u64,
}

/// The host's drone of this avatar against where the pilot really was.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct DroneErrorReport {
    pub echoes: u64,
    pub pos_p95_m: f32,
    pub pos_max_m: f32,
    pub heading_p95_deg: f32,
    pub heading_max_deg: f32,
}

fn p95(xs: &[f32]) -> f32 {
    let mut v = xs.to_vec();
    v.sort_by(f32::total_cmp);
    v.get(((v.len().saturating_sub(1)) as f32 * 0.95).round() as usize)
        .copied()
        .unwrap_or(0.0)
}

/// The `voice` object of the report (docs/report.md).
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct VoiceReport {
    /// The `--mic` source, `null` when silent.
    pub mic: Option<String>,
    /// The `--speaker` sink, `null` when none.
    pub speaker: Option<String>,
    /// The phone's counters, as fields of this object.
    #[serde(flatten)]
    pub stats: PhoneStats,
    /// Who the host mixed into what we heard, by share (from the host's
    /// per-listener mix metadata), loudest first.
    pub speakers: Vec<SpeakerShare>,
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct SpeakerShare {
    pub id: AvatarId,
    /// The speaker's name, when we know it.
    pub name: Option<String>,
    /// Mean share of the mix's energy, 0–1.
    pub share: f64,
}

#[derive(Debug)]
pub(crate) struct Tally {
    pub(crate) started: Instant,
    pub(crate) report: Report,
    /// The room as this member sees it: the welcome's, with every change
    /// since applied in the zone's order.
    pub(crate) room: world::objects::Room,
    peers: BTreeMap<AvatarId, PeerReport>,
    /// (position m, heading °) errors of the host's drone, per echo.
    drone_errors: Vec<(f32, f32)>,
}

pub(crate) type Shared = Arc<Mutex<Tally>>;

pub(crate) fn tally(shared: &Shared) -> std::sync::MutexGuard<'_, Tally> {
    // A panic while holding this lock cannot leave the counters
    // inconsistent in a way worth refusing to report, so take it anyway.
    shared
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

pub(crate) fn mend_url(url: &str) -> Result<String, JoinError> {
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

enum WriterCmd {
    Send(Message),
    /// Stop everything but keep the TCP connection open (a simulated kill).
    Freeze,
}

/// Joins a host and starts piloting. Must run inside an actix system.
pub async fn join(opts: JoinOptions) -> Result<ClientHandle, JoinError> {
    let url = mend_url(&opts.url)?;
    let mut urls = vec![url.clone()];
    for u in &opts.fallback {
        urls.push(mend_url(u)?);
    }
    // Open the voice files first: a missing WAV should fail the join, not
    // a minute into it.
    let phone = Phone::open(opts.mic.as_ref(), opts.speaker.as_ref())?;
    let hello = Hello {
        protocol: opts.protocol_override.unwrap_or(PROTOCOL_VERSION),
        name: opts.name.clone(),
        token: opts.token.clone(),
        encoding: Encoding::Binary,
        avatar: opts.avatar.clone(),
        watch: false,
        resume: None,
        password: opts.password.clone(),
    };
    let (ws, welcome, bytes_sent, bytes_received) =
        handshake(&url, &hello, opts.connect_timeout).await?;
    let peers = welcome
        .members
        .iter()
        .map(|m| (m.id, PeerReport::seen(m)))
        .collect();
    let shared: Shared = Arc::new(Mutex::new(Tally {
        started: Instant::now(),
        report: Report {
            id: welcome.you,
            name: welcome.name.clone(),
            host: url.clone(),
            protocol: welcome.protocol,
            duration_s: 0.0,
            updates_sent: 0,
            updates_per_s: 0.0,
            updates_received: 0,
            bytes_sent,
            bytes_received,
            peers: Vec::new(),
            errors: Vec::new(),
            closed: None,
            drone_error: None,
            actions: Vec::new(),
            gestures_seen: Vec::new(),
            changes_seen: Vec::new(),
            boards: BTreeMap::new(),
            voice: VoiceReport {
                mic: opts.mic.as_ref().map(ToString::to_string),
                speaker: opts.speaker.as_ref().map(ToString::to_string),
                ..VoiceReport::default()
            },
            reconnects: 0,
        },
        room: welcome.room.clone(),
        peers,
        drone_errors: Vec::new(),
    }));

    let (sink, stream) = ws.split();
    let (out_tx, out_rx) = mpsc::unbounded_channel();
    let writer = Arc::new(Mutex::new(Some(tokio::spawn(write_loop(sink, out_rx)))));
    let resume_window = Duration::from_millis(u64::from(welcome.resume_window_ms));
    let resume_token = welcome.resume_token.clone();
    let (reconnect, client_writer) = (opts.reconnect, writer.clone());
    let (connect_timeout, act_timeout) = (opts.connect_timeout, opts.act_timeout);
    let (ev_tx, ev_rx) = mpsc::unbounded_channel();
    let heartbeat = Duration::from_millis(u64::from(welcome.heartbeat_ms.max(100)));
    let host_timeout = Duration::from_millis(u64::from(welcome.timeout_ms.max(500)));
    let policy = welcome.reckoning;
    let (driver, start, sample_hz) = (opts.driver.clone(), opts.start, opts.sample_hz);
    let tally = shared.clone();
    let uplink = opts.uplink.map(::audio::link::Conditioner::new);
    let addr = Client::start_in_arbiter(&Arbiter::current(), move |ctx| {
        let reading = Some(ctx.add_stream(tagged(stream, 1)));
        let me = ctx.address();
        let pilot = Pilot::new(
            driver,
            start,
            sample_hz,
            policy,
            me.clone().recipient(),
            me.recipient(),
        )
        .start();
        Client {
            out: Some(out_tx),
            shared: tally,
            events: ev_tx,
            last_heard: Instant::now(),
            heartbeat,
            host_timeout,
            nonce: 0,
            pilot: pilot.clone().recipient(),
            resend: pilot.recipient(),
            acts: crate::acts::Pending::new(act_timeout),
            phone: Some(phone),
            uplink,
            t0: Instant::now(),
            voice_t0: Instant::now(),
            voice_ticks: 0,
            ping_sent: None,
            link: Link {
                urls,
                at: 0,
                hello,
                connect_timeout,
                reconnect,
                resume_token,
                resume_window,
                reconnecting: None,
                attempt: 0,
                generation: 1,
                reading,
                writer: client_writer,
            },
        }
    });
    Ok(ClientHandle {
        addr,
        welcome,
        shared,
        events: ev_rx,
        writer,
    })
}

type Ws =
    tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

/// What the client reads: each frame of connection `generation`, then
/// `None` when that connection's stream ends.
type Tagged = (u64, Option<Result<Message, tungstenite::Error>>);

fn tagged(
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
async fn handshake(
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

fn to_message(frame: OwnedFrame) -> Message {
    match frame {
        OwnedFrame::Text(t) => Message::Text(t.into()),
        OwnedFrame::Binary(b) => Message::Binary(b.into()),
    }
}

async fn write_loop<S>(mut sink: S, mut rx: mpsc::UnboundedReceiver<WriterCmd>)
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

/// A joined participant.
pub struct ClientHandle {
    addr: Addr<Client>,
    welcome: Welcome,
    shared: Shared,
    events: mpsc::UnboundedReceiver<ClientEvent>,
    /// The current connection's writer (a reconnect starts a new one).
    writer: Writer,
}

type Writer = Arc<Mutex<Option<tokio::task::JoinHandle<()>>>>;

impl ClientHandle {
    #[must_use]
    pub fn id(&self) -> AvatarId {
        self.welcome.you
    }

    /// The welcome as the host sent it (the zone's snapshot at join).
    #[must_use]
    pub fn welcome(&self) -> &Welcome {
        &self.welcome
    }

    /// The report as of now.
    #[must_use]
    pub fn report(&self) -> Report {
        snapshot(&self.shared)
    }

    /// The next event, or `None` after `within` or once the client is gone.
    pub async fn next_event(&mut self, within: Duration) -> Option<ClientEvent> {
        tokio::time::timeout(within, self.events.recv())
            .await
            .ok()
            .flatten()
    }

    /// Waits up to `within` for an event that `pred` accepts, skipping others.
    pub async fn wait_for(
        &mut self,
        within: Duration,
        mut pred: impl FnMut(&ClientEvent) -> bool,
    ) -> Option<ClientEvent> {
        let deadline = tokio::time::Instant::now() + within;
        loop {
            let ev = tokio::time::timeout_at(deadline, self.events.recv())
                .await
                .ok()??;
            if pred(&ev) {
                return Some(ev);
            }
        }
    }

    /// Says goodbye, waits (up to two seconds) for it to be written, and
    /// returns the final report.
    pub async fn leave(self, reason: &str) -> Report {
        let _ = self
            .addr
            .send(LeaveNow {
                reason: reason.to_string(),
            })
            .await;
        let writer = self
            .writer
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .take();
        if let Some(writer) = writer {
            let _ = tokio::time::timeout(Duration::from_secs(2), writer).await;
        }
        snapshot(&self.shared)
    }

    /// Simulates a killed process or a cut cable: the client stops at once,
    /// says nothing, and leaves the TCP connection open, so the host hears
    /// only silence.
    /// A handle for acting on the room (intents), which may be moved to
    /// another task.
    #[must_use]
    pub fn acts(&self) -> crate::acts::Acts {
        crate::acts::Acts::new(self.addr.clone(), self.shared.clone())
    }

    pub fn vanish(self) {
        self.addr.do_send(Vanish);
    }
}

fn snapshot(shared: &Shared) -> Report {
    let t = tally(shared);
    let mut r = t.report.clone();
    if r.closed.is_none() {
        r.duration_s = t.started.elapsed().as_secs_f64();
    }
    r.peers = t.peers.values().cloned().collect();
    r.boards = crate::acts::boards(&t.room);
    r.updates_per_s = r.updates_sent as f64 / r.duration_s.max(1e-9);
    if !t.drone_errors.is_empty() {
        let pos: Vec<f32> = t.drone_errors.iter().map(|e| e.0).collect();
        let head: Vec<f32> = t.drone_errors.iter().map(|e| e.1).collect();
        r.drone_error = Some(DroneErrorReport {
            echoes: pos.len() as u64,
            pos_p95_m: p95(&pos),
            pos_max_m: pos.iter().copied().fold(0.0, f32::max),
            heading_p95_deg: p95(&head),
            heading_max_deg: head.iter().copied().fold(0.0, f32::max),
        });
    }
    r
}

#[derive(Message)]
#[rtype(result = "()")]
struct LeaveNow {
    reason: String,
}

#[derive(Message)]
#[rtype(result = "()")]
struct Vanish;

pub(crate) struct Client {
    out: Option<mpsc::UnboundedSender<WriterCmd>>,
    pub(crate) shared: Shared,
    events: mpsc::UnboundedSender<ClientEvent>,
    last_heard: Instant,
    heartbeat: Duration,
    host_timeout: Duration,
    nonce: u64,
    pilot: Recipient<Echo>,
    /// Asks the pilot for a state at once, on a new connection.
    resend: Recipient<Resend>,
    pub(crate) acts: crate::acts::Pending,
    /// `None` once the connection is over (the sink is closed).
    phone: Option<Phone>,
    uplink: Option<::audio::link::Conditioner>,
    t0: Instant,
    /// Frame 0 of the voice clock: moved to time frames to the host's
    /// mixer (audio::clock).
    voice_t0: Instant,
    voice_ticks: u64,
    /// The last ping's nonce and when it left, for its round trip.
    ping_sent: Option<(u64, Instant)>,
    link: Link,
}

/// What it takes to connect again, and where reconnecting stands.
struct Link {
    /// The host joined first, then the fallbacks.
    urls: Vec<String>,
    /// Which of `urls` the connection is (or was last) on.
    at: usize,
    hello: Hello,
    connect_timeout: Duration,
    reconnect: bool,
    /// From the last welcome.
    resume_token: String,
    resume_window: Duration,
    /// Since when the connection has been down, while reconnecting.
    reconnecting: Option<Instant>,
    attempt: u32,
    /// The connection being read: frames of older ones are ignored.
    generation: u64,
    reading: Option<SpawnHandle>,
    writer: Writer,
}

/// Backoff before reconnection attempt `n` (from 0): 100 ms doubling to
/// 1.6 s.
fn backoff(n: u32) -> Duration {
    Duration::from_millis(100 << n.min(4))
}

impl Client {
    /// The connection is gone: reconnect with the resume token (see the
    /// module docs), or end when that is not to be.
    fn connection_lost(&mut self, why: String, ctx: &mut Context<Self>) {
        if let Some(h) = self.link.reading.take() {
            ctx.cancel_future(h);
        }
        self.link.generation += 1;
        if !self.link.reconnect || self.link.resume_window.is_zero() {
            self.error(why);
            return self.finish("connection lost".into(), ctx);
        }
        self.error(format!("{why}; reconnecting"));
        // Dropping the sender ends the old writer.
        self.out = None;
        // Outcomes that were due on the old connection will not come.
        self.acts.forget();
        self.link.reconnecting.get_or_insert_with(Instant::now);
        self.link.attempt = 0;
        self.reconnect(ctx);
    }

    /// One attempt, after the backoff; on failure the next, until the
    /// host's resume window has passed.
    fn reconnect(&mut self, ctx: &mut Context<Self>) {
        let Some(since) = self.link.reconnecting else {
            return;
        };
        if since.elapsed() >= self.link.resume_window {
            let secs = self.link.resume_window.as_secs_f64();
            self.error(format!("could not reconnect within {secs:.0} s"));
            return self.finish("connection lost".into(), ctx);
        }
        let delay = backoff(self.link.attempt);
        self.link.attempt += 1;
        let mut hello = self.link.hello.clone();
        hello.resume = Some(self.link.resume_token.clone());
        // The host it was on first (the drop may have been the network's),
        // then each fallback in turn.
        let n = self.link.urls.len();
        let at = (self.link.at + self.link.attempt as usize - 1) % n;
        let url = self.link.urls[at].clone();
        let within = self.link.connect_timeout.min(Duration::from_secs(5));
        let attempt = async move {
            tokio::time::sleep(delay).await;
            handshake(&url, &hello, within).await
        };
        ctx.spawn(attempt.into_actor(self).map(move |res, act, ctx| match res {
            Ok(back) => {
                act.link.at = at;
                act.reconnected(back, ctx);
            }
            // A host going away may leave others of the zone to try.
            Err(JoinError::Rejected(r))
                if act.link.urls.len() > 1 && r.reason == net::RejectReason::ShuttingDown =>
            {
                tracing::debug!(url = %act.link.urls[at], "that host is shutting down; trying the next");
                act.reconnect(ctx);
            }
            Err(JoinError::Rejected(r)) => {
                act.error(format!("the host would not take us back: {}", r.message));
                act.finish("connection lost".into(), ctx);
            }
            Err(e) => {
                tracing::debug!(error = %e, "reconnection attempt failed");
                act.reconnect(ctx);
            }
        }));
    }

    /// Back on a new connection: the same member if the welcome says it
    /// resumed, a new one if not.
    fn reconnected(&mut self, back: (Ws, Welcome, u64, u64), ctx: &mut Context<Self>) {
        let (ws, welcome, sent, received) = back;
        let (sink, stream) = ws.split();
        let (out_tx, out_rx) = mpsc::unbounded_channel();
        *self
            .link
            .writer
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner) =
            Some(tokio::spawn(write_loop(sink, out_rx)));
        self.out = Some(out_tx);
        self.link.generation += 1;
        self.link.reading = Some(ctx.add_stream(tagged(stream, self.link.generation)));
        self.link.reconnecting = None;
        self.link.attempt = 0;
        self.link.resume_token = welcome.resume_token.clone();
        self.last_heard = Instant::now();
        self.ping_sent = None;
        {
            let mut t = tally(&self.shared);
            t.report.reconnects += 1;
            t.report.host.clone_from(&self.link.urls[self.link.at]);
            t.report.bytes_sent += sent;
            t.report.bytes_received += received;
            if !welcome.resumed {
                let note = format!(
                    "the host no longer knew us (it restarted, or we were away too long): joined afresh as avatar {}",
                    welcome.you
                );
                t.report.id = welcome.you;
                t.report.name = welcome.name.clone();
                t.report.errors.push(note);
                t.peers = welcome
                    .members
                    .iter()
                    .map(|m| (m.id, PeerReport::seen(m)))
                    .collect();
            } else {
                // Whoever left while we were away.
                for p in t.peers.values_mut() {
                    p.present = welcome.members.iter().any(|m| m.id == p.id);
                }
            }
            t.room = welcome.room.clone();
        }
        // The host may hold no state of us (a fresh member, or one that
        // never knew us and took us in from our record): where we are goes
        // at once, not at the pilot's next heartbeat.
        let _ = self.resend.try_send(Resend);
        tracing::info!(id = welcome.you, resumed = welcome.resumed, "reconnected");
        let _ = self.events.send(ClientEvent::Reconnected {
            id: welcome.you,
            resumed: welcome.resumed,
        });
    }

    /// Every 20 ms: sends the microphone's next frame and plays the next
    /// frame of the host's mix.
    /// Runs every voice frame that is due by the wall clock (a late timer
    /// catches up; more than five frames behind, it skips ahead).
    fn voice_catch_up(&mut self, ctx: &mut Context<Self>) {
        let due = u64::try_from(self.voice_t0.elapsed().as_micros()).unwrap_or(u64::MAX) / 20_000;
        if due > self.voice_ticks + 5 {
            self.voice_ticks = due - 1;
        }
        while self.voice_ticks < due && self.phone.is_some() {
            self.voice_tick(ctx);
        }
        // The next frame at its due time, not on a polling interval: a
        // sender's timing jitter is the host's jitter buffer's depth.
        if self.phone.is_some() {
            let wait = crate::audio::until_frame(self.voice_t0, self.voice_ticks + 1);
            ctx.run_later(wait, |act, ctx| act.voice_catch_up(ctx));
        }
    }

    fn voice_tick(&mut self, ctx: &mut Context<Self>) {
        self.voice_ticks += 1;
        let Some(phone) = self.phone.as_mut() else {
            return;
        };
        let captured = phone.capture();
        let played = phone.play();
        let mut problems = Vec::new();
        match captured {
            Ok(Some(c)) => {
                let bytes = net::VoiceFrame::uplink(c.seq, c.timestamp, c.packet).encode();
                let n = bytes.len() as u64;
                let fate = self.uplink.as_mut().map(|c| c.route());
                match fate {
                    None => self.send_voice(bytes, n),
                    // Lost on the conditioned link.
                    Some(None) => {}
                    Some(Some(delay)) => {
                        ctx.run_later(delay, move |act, _| act.send_voice(bytes, n));
                    }
                }
            }
            Ok(None) => {}
            Err(e) => problems.push(format!("voice capture: {e}")),
        }
        if let Err(e) = played {
            problems.push(format!("voice playback: {e}"));
        }
        if !problems.is_empty() {
            // A broken sink or source stops voice, not the connection.
            for p in problems {
                self.error(p);
            }
            self.close_phone();
            return;
        }
        if self.voice_ticks.is_multiple_of(10) {
            self.report_voice();
        }
    }

    /// Times the voice clock so that frames land just before the host's
    /// mixer ticks (audio::clock says why), from a pong to our last ping.
    fn align_voice(&mut self, pong: net::HostPong) {
        use ::audio::clock::{MARGIN_US, REALIGN_US, phase_offset_us, send_phase_us};
        let Some((nonce, sent)) = self.ping_sent else {
            return;
        };
        if nonce != pong.nonce || pong.mixer_tick_in_us == 0 || self.phone.is_none() {
            return;
        }
        let now = Instant::now();
        let micros = |d: Duration| u64::try_from(d.as_micros()).unwrap_or(u64::MAX);
        let rtt = micros(now - sent);
        let recv = micros(now - self.voice_t0);
        let tick_in = u64::from(pong.mixer_tick_in_us);
        let phase = send_phase_us(recv, rtt, tick_in, MARGIN_US, 20_000);
        let off = phase_offset_us(0, phase, 20_000);
        if off.unsigned_abs() <= REALIGN_US {
            return;
        }
        // Frame 0 moves to the new phase, a frame back so it stays in the
        // past; the frames already sent count as done.
        self.voice_t0 = self.voice_t0 + Duration::from_micros(phase) - Duration::from_millis(20);
        self.voice_ticks = micros(now - self.voice_t0) / 20_000;
    }

    /// Copies the phone's counters into the report.
    fn report_voice(&mut self) {
        let Some(phone) = self.phone.as_ref() else {
            return;
        };
        let (stats, shares) = (phone.stats(), phone.speaker_shares());
        let mut t = tally(&self.shared);
        let names: BTreeMap<AvatarId, String> = t
            .peers
            .iter()
            .map(|(id, p)| (*id, p.name.clone()))
            .collect();
        let v = &mut t.report.voice;
        v.stats = stats;
        let mut speakers: Vec<SpeakerShare> = shares
            .iter()
            .map(|(id, share)| SpeakerShare {
                id: *id,
                name: names.get(id).cloned(),
                share: *share,
            })
            .collect();
        speakers.sort_by(|a, b| b.share.total_cmp(&a.share));
        v.speakers = speakers;
    }

    /// Final counters, then the sink closed (an Ogg file ends its stream).
    fn close_phone(&mut self) {
        self.report_voice();
        if let Some(mut phone) = self.phone.take()
            && let Err(e) = phone.finish()
        {
            self.error(format!("voice sink: {e}"));
        }
    }

    fn on_voice(&mut self, bytes: &[u8]) {
        match net::VoiceFrame::parse(bytes) {
            Ok(f) => {
                let now = u64::try_from(self.t0.elapsed().as_micros()).unwrap_or(u64::MAX);
                if let Some(phone) = self.phone.as_mut() {
                    phone.receive(f.seq, f.timestamp, now, f.packet, f.mix.as_deref());
                }
            }
            Err(e) => self.error(format!("bad voice frame from the host: {e}")),
        }
    }

    /// Queues an encoded voice frame of `n` bytes, counting it as sent.
    fn send_voice(&self, bytes: Vec<u8>, n: u64) {
        if let Some(out) = &self.out
            && out
                .send(WriterCmd::Send(Message::Binary(bytes.into())))
                .is_ok()
        {
            tally(&self.shared).report.bytes_sent += n;
        }
    }

    pub(crate) fn send(&mut self, msg: &ClientMsg) -> bool {
        let Some(out) = &self.out else { return false };
        match encode(msg, Encoding::Binary) {
            Ok(frame) => {
                let n = frame.len() as u64;
                if out.send(WriterCmd::Send(to_message(frame))).is_ok() {
                    tally(&self.shared).report.bytes_sent += n;
                    return true;
                }
                false
            }
            Err(e) => {
                self.error(format!("cannot encode: {e}"));
                false
            }
        }
    }

    fn error(&mut self, what: String) {
        tracing::warn!(error = %what, "client error");
        tally(&self.shared).report.errors.push(what);
    }

    /// Ends the connection: records why, closes the socket, stops.
    fn finish(&mut self, reason: String, ctx: &mut Context<Self>) {
        self.close_phone();
        {
            let mut t = tally(&self.shared);
            if t.report.closed.is_none() {
                t.report.duration_s = t.started.elapsed().as_secs_f64();
                t.report.closed = Some(reason.clone());
            }
        }
        if let Some(out) = self.out.take() {
            let _ = out.send(WriterCmd::Send(Message::Close(None)));
        }
        let _ = self.events.send(ClientEvent::Closed { reason });
        ctx.stop();
    }

    fn on_server(&mut self, msg: ServerMsg, ctx: &mut Context<Self>) {
        match msg {
            ServerMsg::State(p) => {
                let mut t = tally(&self.shared);
                t.report.updates_received += 1;
                match t.peers.get_mut(&p.id) {
                    Some(peer) => {
                        peer.updates_received += 1;
                        peer.last_position = Some(p.state.pos_world.to_array());
                    }
                    None => {
                        drop(t);
                        self.error(format!("state for avatar {} which never joined", p.id));
                    }
                }
            }
            ServerMsg::MemberJoined(m) => {
                tally(&self.shared).peers.insert(m.id, PeerReport::seen(&m));
                let _ = self.events.send(ClientEvent::MemberJoined {
                    id: m.id,
                    name: m.name,
                });
            }
            ServerMsg::MemberLeft(l) => {
                if let Some(p) = tally(&self.shared).peers.get_mut(&l.id) {
                    p.present = false;
                    p.left = Some(l.reason);
                }
                let _ = self.events.send(ClientEvent::MemberLeft {
                    id: l.id,
                    reason: l.reason,
                });
            }
            ServerMsg::Ping(p) => {
                self.send(&ClientMsg::Pong(Pong { nonce: p.nonce }));
            }
            ServerMsg::Pong(p) => self.align_voice(p),
            ServerMsg::Error(e) => {
                self.error(format!("host error ({:?}): {}", e.code, e.message));
                let _ = self.events.send(ClientEvent::Error(e));
            }
            ServerMsg::Closing(c) => {
                self.finish(format!("host closing: {}", c.reason), ctx);
            }
            ServerMsg::Outcome(o) => self.acts.resolve(&self.shared, o),
            // Only watchers (the viewer page) ask for poses.
            ServerMsg::Poses(_) => {}
            ServerMsg::Changed(a) => crate::acts::changed(&self.shared, a),
            ServerMsg::DroneEcho(e) => {
                let _ = self.pilot.try_send(Echo(e));
            }
            ServerMsg::Welcome(_) | ServerMsg::Reject(_) => {
                self.error("the host sent a second welcome or reject".into());
            }
        }
    }
}

impl Actor for Client {
    type Context = Context<Self>;

    /// Pings the host every heartbeat; gives up on a silent host.
    fn started(&mut self, ctx: &mut Self::Context) {
        self.t0 = Instant::now();
        self.voice_t0 = self.t0;
        ctx.run_later(crate::audio::until_frame(self.voice_t0, 1), |act, ctx| {
            act.voice_catch_up(ctx);
        });
        // A ping at once: its pong times the voice clock to the mixer.
        self.ping();
        ctx.run_interval(self.heartbeat, |act, ctx| {
            act.acts.expire(&act.shared, Instant::now());
            if act.link.reconnecting.is_some() {
                return;
            }
            if act.last_heard.elapsed() > act.host_timeout {
                let secs = act.host_timeout.as_secs_f32();
                act.connection_lost(format!("heard nothing from the host for {secs:.1} s"), ctx);
                return;
            }
            act.ping();
        });
    }
}

impl Client {
    fn ping(&mut self) {
        self.nonce += 1;
        let nonce = self.nonce;
        self.ping_sent = Some((nonce, Instant::now()));
        self.send(&ClientMsg::Ping(Ping { nonce }));
    }
}

impl Handler<PilotState> for Client {
    type Result = ();

    fn handle(&mut self, msg: PilotState, _ctx: &mut Self::Context) {
        if self.send(&ClientMsg::State(msg.0)) {
            tally(&self.shared).report.updates_sent += 1;
        }
    }
}

impl Handler<DroneError> for Client {
    type Result = ();

    fn handle(&mut self, msg: DroneError, _ctx: &mut Self::Context) {
        tally(&self.shared)
            .drone_errors
            .push((msg.pos_m, msg.heading_deg));
    }
}

impl Handler<LeaveNow> for Client {
    type Result = ();

    fn handle(&mut self, msg: LeaveNow, ctx: &mut Self::Context) {
        self.send(&ClientMsg::Leave(Leave {
            reason: msg.reason.clone(),
        }));
        self.finish(format!("left: {}", msg.reason), ctx);
    }
}

impl Handler<Vanish> for Client {
    type Result = ();

    fn handle(&mut self, _msg: Vanish, ctx: &mut Self::Context) {
        self.close_phone();
        if let Some(out) = self.out.take() {
            let _ = out.send(WriterCmd::Freeze);
        }
        tally(&self.shared).report.closed = Some("vanished".into());
        ctx.stop();
    }
}

impl StreamHandler<Tagged> for Client {
    fn handle(&mut self, (generation, item): Tagged, ctx: &mut Self::Context) {
        if generation != self.link.generation {
            // A connection given up on.
            return;
        }
        let Some(item) = item else {
            if self.out.is_some() {
                self.connection_lost("the connection ended without a close".into(), ctx);
            }
            return;
        };
        self.last_heard = Instant::now();
        let limits = Limits {
            max_message_bytes: usize::MAX,
        };
        let frame = match &item {
            Ok(Message::Binary(b)) => Frame::Binary(b),
            Ok(Message::Text(t)) => Frame::Text(t.as_str()),
            Ok(Message::Close(c)) => {
                let why = c
                    .as_ref()
                    .map(|c| c.reason.to_string())
                    .filter(|r| !r.is_empty())
                    .unwrap_or_else(|| "no reason given".into());
                // Dropped for silence or for falling behind: the network's
                // fault, so worth coming back.
                let code = c.as_ref().map(|c| u16::from(c.code));
                if code.is_some_and(net::close::reconnect) {
                    return self.connection_lost(format!("host closed the connection: {why}"), ctx);
                }
                return self.finish(format!("host closed the connection: {why}"), ctx);
            }
            Ok(_) => return,
            Err(e) => {
                return self.connection_lost(format!("connection error: {e}"), ctx);
            }
        };
        tally(&self.shared).report.bytes_received += frame.len() as u64;
        if let Frame::Binary(b) = frame
            && net::is_voice(b)
        {
            return self.on_voice(b);
        }
        match decode::<ServerMsg>(frame, Some(Encoding::Binary), &limits) {
            Ok(msg) => self.on_server(msg, ctx),
            Err(e) => self.error(format!("bad message from the host: {e}")),
        }
    }

    /// Each connection's end arrives as an item (see [`tagged`]); a
    /// finished stream must not stop the client, which may be reconnecting.
    fn finished(&mut self, _ctx: &mut Self::Context) {}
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
