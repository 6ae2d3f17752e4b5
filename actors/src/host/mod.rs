//! The host process's front door: one TCP port serving the viewer page and
//! the WebSocket endpoint (axum), with a Session actor per connection and
//! the Zone behind them (../shared/DESIGN.md, "Processes").

pub mod avatar;
pub mod meeting;
pub mod mixer;
pub mod page;
pub mod poses;
pub mod procstat;
pub mod roster;
pub mod session;
pub mod store;
pub mod zone;

use std::collections::HashMap;
use std::net::{IpAddr, Ipv4Addr, Ipv6Addr, SocketAddr};
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use actix::prelude::*;
use axum::Router;
use axum::extract::ws::{WebSocket, WebSocketUpgrade};
use axum::extract::{ConnectInfo, Path, State};
use axum::http::{HeaderMap, StatusCode, header};
use axum::response::{Html, IntoResponse, Response};
use axum::routing::get;
use futures_util::StreamExt;
use net::Limits;
use tokio::sync::oneshot;

use crate::conn::outbox::Outlet;
use crate::conn::spread::{Spread, thread_of};
use crate::host::mixer::{Audio, AudioStats, GetAudioStats, VoiceConfig};
use crate::host::session::{Session, SessionConfig};
use crate::host::store::{Store, StoreError};
use crate::host::zone::{Close, GetAvatar, GetStats, Shutdown, Wears, Zone, ZoneConfig, ZoneStats};
use audio::clock::MixerClock;

/// Everything `livingspace host` can be told.
#[derive(Debug, Clone)]
pub struct HostConfig {
    pub bind: SocketAddr,
    /// Shared secret every hello must carry, if set.
    pub token: Option<String>,
    /// Directory of the embedded store; in memory when `None`.
    pub data: Option<PathBuf>,
    /// Most members in the zone at once.
    pub capacity: usize,
    /// The zone's dead-reckoning thresholds and heartbeat.
    pub reckoning: world::reckon::Policy,
    /// The zone's contents (`--world FILE`, else the conference room).
    pub room: world::objects::Room,
    /// Who hears of whom (the world file's `[interest]`).
    pub interest: world::interest::Interest,
    /// The zone's password (`--password`, or the world file's), if any.
    pub password: Option<String>,
    /// How long a member whose connection dropped is held for a resume
    /// with its token (`--resume-window`, 30 s); zero: it leaves at once.
    pub resume_window: Duration,
    /// The kernel's send buffer of each connection, bytes; `None` leaves
    /// it to the kernel (which grows it up to `net.ipv4.tcp_wmem`, 4 MiB
    /// here). What a stalled member's socket can hold before the host's own
    /// bounded queue ([`crate::conn::outbox`]) starts to fill.
    pub socket_send_buffer: Option<usize>,
    /// The viewer page served at `/` ([`crate::host::page::INDEX`]), its modules
    /// beside it ([`crate::host::page::routes`]); `None` serves a plain status page.
    pub viewer_page: Option<&'static str>,
    pub session: SessionConfig,
    /// The zone's voice: distance law, speakers per mix.
    pub voice: VoiceConfig,
    /// Serve the zone together with other hosts over NATS (`--cluster`).
    pub cluster: Option<crate::cluster::ClusterConfig>,
    /// Most WebSocket connections at once (joined or not); `0` allows
    /// `capacity` plus 64 (watchers, and room for hellos in flight).
    pub max_connections: usize,
    /// Most WebSocket connections at once from one remote address; `0`
    /// for no cap.
    pub max_per_address: usize,
    /// Addresses the per-address cap does not apply to: by default the
    /// loopback addresses, where a TLS reverse proxy in front of the host
    /// connects from (every participant would share its address; the proxy
    /// is the place to cap them, see docs/deploy.md).
    pub per_address_exempt: Vec<IpAddr>,
    /// Web origins (`https://example.org`) whose pages may open the
    /// WebSocket besides the host's own (`--allow-origin`). A request
    /// without an Origin header (any non-browser client) is always let in.
    pub allowed_origins: Vec<String>,
    /// Threads (actix arbiters) the sessions run on, each connection on
    /// the one whose reactor watches its socket (`crate::conn::spread`): their
    /// reads, decoding and socket writes leave the zone's thread. 1 keeps
    /// everything on the zone's thread.
    pub session_threads: usize,
    /// The meeting's moderator token and chat limits.
    pub meeting: crate::host::meeting::MeetingConfig,
}

impl Default for HostConfig {
    fn default() -> Self {
        Self {
            bind: SocketAddr::from(([127, 0, 0, 1], 7878)),
            token: None,
            data: None,
            capacity: 256,
            reckoning: world::reckon::Policy::default(),
            room: world::scene::conference_room(),
            interest: world::interest::Interest::default(),
            password: None,
            resume_window: Duration::from_secs(30),
            socket_send_buffer: None,
            viewer_page: None,
            session: SessionConfig::default(),
            voice: VoiceConfig::default(),
            cluster: None,
            max_connections: 0,
            max_per_address: 32,
            per_address_exempt: vec![
                IpAddr::V4(Ipv4Addr::LOCALHOST),
                IpAddr::V6(Ipv6Addr::LOCALHOST),
            ],
            allowed_origins: Vec::new(),
            session_threads: std::thread::available_parallelism().map_or(1, usize::from),
            meeting: crate::host::meeting::MeetingConfig::default(),
        }
    }
}

/// Open connections, in total and by remote address, against their caps.
#[derive(Debug)]
struct Connections {
    max_total: usize,
    max_per_address: usize,
    exempt: Vec<IpAddr>,
    open: Mutex<(usize, HashMap<IpAddr, usize>)>,
}

/// Why a connection was turned away before the WebSocket upgrade.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
enum Turned {
    #[error("this host has {0} connections open, its limit; try again later")]
    Full(usize),
    #[error(
        "{0} connections from your address are open, this host's limit per address; close one first"
    )]
    PerAddress(usize),
    #[error(
        "a page from {origin} may not open this host's WebSocket: only pages the host serves itself{extra} may"
    )]
    Origin { origin: String, extra: String },
}

/// Counts one open connection until dropped.
struct Ticket {
    conns: Arc<Connections>,
    ip: IpAddr,
}

impl Connections {
    fn lock(&self) -> std::sync::MutexGuard<'_, (usize, HashMap<IpAddr, usize>)> {
        // Counts only: always consistent, so a poisoned lock is still good.
        self.open
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    fn admit(self: &Arc<Self>, ip: IpAddr) -> Result<Ticket, Turned> {
        let mut open = self.lock();
        if open.0 >= self.max_total {
            return Err(Turned::Full(self.max_total));
        }
        let mine = open.1.entry(ip).or_insert(0);
        if self.max_per_address > 0 && !self.exempt.contains(&ip) && *mine >= self.max_per_address {
            return Err(Turned::PerAddress(self.max_per_address));
        }
        *mine += 1;
        open.0 += 1;
        Ok(Ticket {
            conns: self.clone(),
            ip,
        })
    }
}

impl Drop for Ticket {
    fn drop(&mut self) {
        let mut open = self.conns.lock();
        open.0 -= 1;
        if let Some(n) = open.1.get_mut(&self.ip) {
            *n -= 1;
            if *n == 0 {
                open.1.remove(&self.ip);
            }
        }
    }
}

/// May a page from `origin` open the WebSocket of the host reached as
/// `host` (the request's Host header)? Pages the host serves itself may,
/// and those of the `allowed` origins; a request without an Origin (not a
/// browser) may.
fn origin_allowed(
    origin: Option<&str>,
    host: Option<&str>,
    allowed: &[String],
) -> Result<(), Turned> {
    let Some(origin) = origin else { return Ok(()) };
    let trimmed = origin.trim_end_matches('/');
    let authority = trimmed.split_once("://").map(|(_, a)| a);
    if let (Some(a), Some(h)) = (authority, host)
        && a.eq_ignore_ascii_case(h)
    {
        return Ok(());
    }
    if allowed
        .iter()
        .any(|o| o == "*" || o.trim_end_matches('/').eq_ignore_ascii_case(trimmed))
    {
        return Ok(());
    }
    Err(Turned::Origin {
        origin: origin.to_string(),
        extra: if allowed.is_empty() {
            " (the host's operator can add others with --allow-origin)".to_string()
        } else {
            format!(" and those of {}", allowed.join(", "))
        },
    })
}

#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum HostError {
    #[error(
        "cannot listen on {addr}: {source} (is another host running there? try --bind 127.0.0.1:0 for a free port)"
    )]
    Bind {
        addr: SocketAddr,
        source: std::io::Error,
    },
    #[error(transparent)]
    Store(#[from] StoreError),
    #[error("the zone is not answering: {0}")]
    Zone(#[from] MailboxError),
    #[error(transparent)]
    Cluster(#[from] crate::cluster::error::ClusterError),
}

#[derive(Clone)]
struct App {
    zone: Addr<Zone>,
    /// Who is connected and where, as the zone publishes it: each session
    /// relays its member's near band from it.
    nearby: Arc<crate::conn::nearby::Nearby>,
    audio: Addr<Audio>,
    clock: MixerClock,
    /// Where sessions run: each on the one its socket is watched by
    /// ([`thread_of`]).
    arbiters: Arc<[ArbiterHandle]>,
    session: Arc<SessionConfig>,
    /// Held by every writer task, so shutdown can wait for them to flush.
    writers: Arc<()>,
    /// The viewer page as served.
    page: Option<Arc<str>>,
    conns: Arc<Connections>,
    origins: Arc<Vec<String>>,
    /// In a cluster, the zone's avatar files: one this host has not got
    /// yet is served from there (a remote member's, asked for before the
    /// zone has fetched it).
    avatars: Option<crate::cluster::avatars::Avatars>,
}

/// A running host. Dropping it without [`Host::shutdown`] leaves the server
/// running until the actix system stops.
pub struct Host {
    addr: SocketAddr,
    zone: Addr<Zone>,
    audio: Addr<Audio>,
    audio_arbiter: Arbiter,
    stop: Option<oneshot::Sender<()>>,
    /// The sessions' own threads (none when they share the zone's).
    session_threads: Vec<Arbiter>,
    server: tokio::task::JoinHandle<std::io::Result<()>>,
    writers: Arc<()>,
    ended: Arc<tokio::sync::Notify>,
}

impl Host {
    /// Binds, opens the store and starts serving. Must run inside an actix
    /// system (`actix_rt::System` or `#[actix_rt::test]`).
    pub async fn start(cfg: HostConfig) -> Result<Host, HostError> {
        let store = Store::open(cfg.data.as_deref())?;
        let listener =
            listen(cfg.bind, cfg.socket_send_buffer).map_err(|source| HostError::Bind {
                addr: cfg.bind,
                source,
            })?;
        let addr = listener.local_addr().map_err(|source| HostError::Bind {
            addr: cfg.bind,
            source,
        })?;
        // In a cluster the room is the zone's log replayed (from its latest
        // snapshot), not this host's store.
        let (link, room) = match cfg.cluster.clone() {
            Some(c) => {
                let (link, zone_side, room) =
                    crate::cluster::ClusterLink::connect(c, cfg.room.clone(), cfg.resume_window)
                        .await?;
                (Some((link, zone_side)), room)
            }
            None => (None, crate::host::zone::restore(cfg.room.clone(), &store)?),
        };
        let s = &cfg.session;
        let zone = Zone::new(
            ZoneConfig {
                token: cfg.token.clone(),
                capacity: cfg.capacity,
                heartbeat_ms: millis(s.heartbeat),
                timeout_ms: millis(s.timeout),
                max_message_bytes: u32::try_from(s.limits.max_message_bytes).unwrap_or(u32::MAX),
                reckoning: cfg.reckoning,
                room,
                interest: cfg.interest,
                password: cfg.password.clone(),
                resume_window: cfg.resume_window,
                meeting: cfg.meeting.clone(),
            },
            store,
        );
        // The Zone and the mixer each need the other's address: the Zone's
        // is made first, the actor started once the mixer runs.
        let zone_ctx = Context::<Zone>::new();
        let zone_addr = zone_ctx.address();
        // In a cluster the mixer puts its talkers' frames on the bus.
        let bus = link.as_ref().map(|(_, zone_side)| zone_side.tx.clone());
        // The mixer's own thread (actors/src/host/mixer.rs says why).
        let audio_arbiter = Arbiter::new();
        let voice = cfg.voice;
        let levels = zone_addr.clone().recipient();
        let clock = MixerClock::start();
        let poses = Arc::new(crate::host::poses::Poses::new(clock.frame_zero()));
        let mixer_poses = poses.clone();
        let audio = Audio::start_in_arbiter(&audio_arbiter.handle(), move |_| {
            let audio = Audio::new(voice, clock)
                .with_levels(levels)
                .with_poses(mixer_poses);
            match bus {
                Some(bus) => audio.with_bus(bus),
                None => audio,
            }
        });
        let writers = Arc::new(());
        let session_threads: Vec<Arbiter> = if cfg.session_threads > 1 {
            (0..cfg.session_threads).map(|_| Arbiter::new()).collect()
        } else {
            Vec::new()
        };
        let own: Arc<[ArbiterHandle]> = session_threads.iter().map(Arbiter::handle).collect();
        // The members' avatars run on the sessions' threads (their
        // animation off the zone's), all on one clock: the mixer's.
        let zone = zone
            .with_audio(audio.clone())
            .with_poses(poses.clone())
            .with_avatar_threads(own.clone());
        let shared_avatars = link.as_ref().map(|(_, z)| z.avatars.clone());
        let (zone, link) = match link {
            Some((link, zone_side)) => (zone.with_cluster(zone_side), Some(link)),
            None => (zone, None),
        };
        let nearby = zone.nearby();
        let ended = zone.ended();
        let zone = zone_ctx.run(zone);
        if let Some(link) = link {
            link.start(
                zone.clone().recipient(),
                zone.clone().recipient(),
                audio.clone().recipient(),
                zone.clone().recipient(),
            );
        }
        let arbiters: Arc<[ArbiterHandle]> = if own.is_empty() {
            Arc::new([Arbiter::current()])
        } else {
            own.clone()
        };
        let app = App {
            nearby,
            avatars: shared_avatars,
            zone: zone.clone(),
            audio: audio.clone(),
            clock,
            arbiters,
            session: Arc::new(cfg.session.clone()),
            writers: writers.clone(),
            page: cfg.viewer_page.map(Arc::from),
            conns: Arc::new(Connections {
                max_total: if cfg.max_connections == 0 {
                    cfg.capacity.saturating_add(64)
                } else {
                    cfg.max_connections
                },
                max_per_address: cfg.max_per_address,
                exempt: cfg.per_address_exempt.clone(),
                open: Mutex::new((0, HashMap::new())),
            }),
            origins: Arc::new(cfg.allowed_origins.clone()),
        };
        let router = Router::new()
            .route("/", get(viewer_page))
            .route("/ws", get(ws_upgrade))
            .route("/avatars/{hash}", get(avatar_file))
            .route("/stats", get(stats_json))
            .merge(crate::host::page::routes(cfg.viewer_page.is_some()))
            .with_state(app);
        let (stop, stopped) = oneshot::channel::<()>();
        // Each connection's socket is watched by its session's thread
        // (`crate::conn::spread`); the no-op tap gives handlers the peer's
        // address (axum's `ConnectInfo` for a listener of our own).
        let listener = axum::serve::ListenerExt::tap_io(Spread::new(listener, own), |_| {});
        let server = tokio::spawn(async move {
            axum::serve(
                listener,
                router.into_make_service_with_connect_info::<SocketAddr>(),
            )
            .with_graceful_shutdown(async move {
                let _ = stopped.await;
            })
            .await
        });
        tracing::info!(%addr, "host listening");
        Ok(Host {
            addr,
            zone,
            audio,
            audio_arbiter,
            stop: Some(stop),
            session_threads,
            server,
            writers,
            ended,
        })
    }

    /// Resolves once a moderator has ended the meeting (everyone told).
    pub async fn ended(&self) {
        self.ended.notified().await;
    }

    #[must_use]
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// The WebSocket endpoint participants join.
    #[must_use]
    pub fn ws_url(&self) -> String {
        format!("ws://{}/ws", self.addr)
    }

    /// The viewer page.
    #[must_use]
    pub fn viewer_url(&self) -> String {
        format!("http://{}/", self.addr)
    }

    #[must_use]
    pub fn zone(&self) -> &Addr<Zone> {
        &self.zone
    }

    /// The voice mixer's counters.
    pub async fn audio_stats(&self) -> Result<AudioStats, HostError> {
        Ok(self.audio.send(GetAudioStats).await?)
    }

    /// What `GET /stats` answers.
    pub async fn host_stats(&self) -> Result<HostStats, HostError> {
        HostStats::gather(&self.zone, &self.audio).await
    }

    pub async fn stats(&self) -> Result<ZoneStats, HostError> {
        Ok(self.zone.send(GetStats).await?)
    }

    /// Tells every member why the host is going, closes their connections
    /// (waiting up to two seconds for the goodbyes to be written) and stops
    /// serving.
    pub async fn shutdown(mut self, reason: &str) {
        let told = self
            .zone
            .send(Shutdown {
                reason: reason.to_string(),
            })
            .await
            .unwrap_or(0);
        tracing::info!(members = told, "host shutting down");
        if let Some(stop) = self.stop.take() {
            let _ = stop.send(());
        }
        let deadline = tokio::time::Instant::now() + Duration::from_secs(2);
        while Arc::strong_count(&self.writers) > 1 && tokio::time::Instant::now() < deadline {
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
        let _ = tokio::time::timeout(Duration::from_secs(2), &mut self.server).await;
        let _ = self.zone.send(Close).await;
        let _ = self.audio.send(crate::host::mixer::Stop).await;
        self.audio_arbiter.stop();
        for a in &self.session_threads {
            a.stop();
        }
    }
}

/// The listening socket; accepted connections inherit its send buffer.
fn listen(
    addr: SocketAddr,
    send_buffer: Option<usize>,
) -> std::io::Result<tokio::net::TcpListener> {
    let socket = if addr.is_ipv4() {
        tokio::net::TcpSocket::new_v4()?
    } else {
        tokio::net::TcpSocket::new_v6()?
    };
    // As std's and tokio's own `bind` do: a restarted host may take its port
    // back while old connections linger in TIME_WAIT.
    #[cfg(unix)]
    socket.set_reuseaddr(true)?;
    if let Some(bytes) = send_buffer {
        socket.set_send_buffer_size(u32::try_from(bytes).unwrap_or(u32::MAX))?;
    }
    socket.bind(addr)?;
    socket.listen(1024)
}

fn millis(d: Duration) -> u32 {
    u32::try_from(d.as_millis()).unwrap_or(u32::MAX)
}

/// Largest WebSocket message the socket layer buffers at all. Frames above
/// the session limit but below this get an error reply naming the limit;
/// beyond this the connection is cut, since buffering it would be the attack.
fn socket_cap(limits: &Limits) -> usize {
    limits
        .max_message_bytes
        .saturating_mul(16)
        .max(1 << 20)
        .max(net::MAX_HELLO_BYTES)
}

/// Bytes a WebSocket reads at once.
pub const READ_BUFFER: usize = 8 * 1024;

/// `GET /ws`: the Origin and the connection caps are checked before the
/// upgrade, so a refused page or a flood costs no session.
async fn ws_upgrade(
    State(app): State<App>,
    ConnectInfo(peer): ConnectInfo<SocketAddr>,
    headers: HeaderMap,
    ws: WebSocketUpgrade,
) -> Response {
    let text = |name| {
        headers
            .get(name)
            .and_then(|v: &header::HeaderValue| v.to_str().ok())
    };
    if let Err(why) = origin_allowed(text(header::ORIGIN), text(header::HOST), &app.origins) {
        tracing::info!(%peer, reason = %why, "WebSocket refused");
        return (StatusCode::FORBIDDEN, format!("{why}\n")).into_response();
    }
    let ticket = match app.conns.admit(peer.ip()) {
        Ok(t) => t,
        Err(why) => {
            tracing::info!(%peer, reason = %why, "connection refused");
            let status = match why {
                Turned::PerAddress(_) => StatusCode::TOO_MANY_REQUESTS,
                _ => StatusCode::SERVICE_UNAVAILABLE,
            };
            return (status, format!("{why}\n")).into_response();
        }
    };
    let cap = socket_cap(&app.session.limits);
    ws.max_message_size(cap)
        .max_frame_size(cap)
        // tungstenite zeroes a whole read buffer before every read: its
        // 128 KiB default cost this host a third of its CPU under load
        // (docs/load.md). Larger messages still arrive, over several reads.
        .read_buffer_size(READ_BUFFER)
        .on_upgrade(move |socket| serve_socket(app, peer, socket, ticket))
        .into_response()
}

async fn serve_socket(app: App, peer: SocketAddr, socket: WebSocket, ticket: Ticket) {
    let (sink, stream) = socket.split();
    let outlet = Arc::new(Outlet::new(app.session.outbox));
    let token = app.writers.clone();
    let tx = outlet.clone();
    let arbiter = app.arbiters[thread_of(peer, app.arbiters.len())].clone();
    // The session and its writer share a thread, the one whose reactor
    // watches the socket: a frame read, a message written, wake no other.
    arbiter.spawn(async move {
        let _token = token;
        // The connection counts as open until its writer is done.
        let _ticket = ticket;
        crate::conn::outbox::drain(outlet, sink).await;
    });
    let App {
        zone,
        nearby,
        audio,
        clock,
        session,
        ..
    } = app;
    Session::start_in_arbiter(&arbiter, move |ctx| {
        ctx.add_stream(stream);
        Session::new(zone, session, tx, peer)
            .with_audio(audio, clock)
            .with_nearby(nearby)
    });
}

/// What `GET /stats` answers (JSON): counters and the host process's own
/// CPU time and memory, for `livingspace load` and status checks.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct HostStats {
    pub pid: u32,
    /// `None` where `/proc` cannot be read (not Linux).
    pub usage: Option<crate::host::procstat::Usage>,
    pub members: usize,
    pub joins: u64,
    /// Avatar states sent to members (after interest management).
    pub states_relayed: u64,
    pub voice: VoiceCounters,
    /// The meeting's latest moderation acts: who did what to whom, when.
    #[serde(default)]
    pub moderation: Vec<crate::host::meeting::ModerationAct>,
}

/// The mixer's counters, as `/stats` reports them.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct VoiceCounters {
    pub ticks: u64,
    pub overruns: u64,
    /// The overruns by kind.
    #[serde(flatten)]
    pub overrun_kinds: crate::host::mixer::OverrunKinds,
    pub frames_in: u64,
    pub frames_out: u64,
    /// In a cluster: this host's talkers' frames put on the bus (once each,
    /// whatever the number of hosts and listeners), and other hosts'
    /// frames taken off it.
    #[serde(default)]
    pub bus_frames_out: u64,
    #[serde(default)]
    pub bus_frames_in: u64,
    /// Server-added latency over the latest 3000 packets, microseconds.
    pub latency_p50_us: u64,
    pub latency_p99_us: u64,
    /// The mixes' encoder complexity now (`audio::governor`: 5, stepped
    /// down to 1 and 0 while the ticks take most of a frame), and how many
    /// times it has stepped.
    #[serde(default)]
    pub encoder_complexity: u8,
    #[serde(default)]
    pub complexity_steps: u64,
    /// Each talker's stream as the mixer's jitter buffer saw it, by
    /// avatar id: counters, and when its packets land before the tick.
    #[serde(default)]
    pub streams: std::collections::BTreeMap<world::AvatarId, crate::host::mixer::StreamStats>,
}

impl HostStats {
    async fn gather(zone: &Addr<Zone>, audio: &Addr<Audio>) -> Result<Self, HostError> {
        let z = zone.send(GetStats).await?;
        let a = audio.send(GetAudioStats).await?;
        let pid = std::process::id();
        Ok(HostStats {
            pid,
            usage: crate::host::procstat::usage(pid).ok(),
            members: z.members.len(),
            joins: z.joins,
            states_relayed: z.states_relayed,
            moderation: z.moderation,
            voice: VoiceCounters {
                ticks: a.ticks,
                overruns: a.overruns,
                overrun_kinds: a.overrun_kinds,
                frames_in: a.frames_in,
                frames_out: a.frames_out,
                bus_frames_out: a.bus_frames_out,
                bus_frames_in: a.bus_frames_in,
                latency_p50_us: a.latency_p50_us,
                latency_p99_us: a.latency_p99_us,
                encoder_complexity: a.encoder_complexity,
                complexity_steps: a.complexity_steps,
                streams: a.streams,
            },
        })
    }
}

/// `GET /stats`: [`HostStats`] as JSON.
async fn stats_json(State(app): State<App>) -> Response {
    match HostStats::gather(&app.zone, &app.audio).await {
        Ok(s) => (
            [(header::CONTENT_TYPE, "application/json")],
            serde_json::to_string(&s).unwrap_or_default(),
        )
            .into_response(),
        Err(e) => (StatusCode::SERVICE_UNAVAILABLE, format!("{e}\n")).into_response(),
    }
}

/// `GET /avatars/HASH`: an avatar file the zone accepted, by content hash.
async fn avatar_file(State(app): State<App>, Path(hash): Path<String>) -> Response {
    if !crate::avatars::is_hash(&hash) {
        return (
            StatusCode::BAD_REQUEST,
            "an avatar is named by the 64 hex digits of its SHA-256\n",
        )
            .into_response();
    }
    let found = match app.zone.send(GetAvatar { hash: hash.clone() }).await {
        Ok(None) => match &app.avatars {
            // Waiting for a file still on its way only if a member wears
            // it: a stranger's guess is answered at once.
            Some(shared) => match shared
                .get(
                    &hash,
                    app.zone.send(Wears { hash: hash.clone() }).await == Ok(true),
                )
                .await
            {
                Ok(bytes) => Ok(Some(bytes)),
                Err(e) => {
                    tracing::debug!(error = %e, "avatar not in the cluster's store");
                    Ok(None)
                }
            },
            None => Ok(None),
        },
        other => other,
    };
    match found {
        Ok(Some(bytes)) => (
            [
                (header::CONTENT_TYPE, crate::avatars::media_type(&bytes)),
                (header::CACHE_CONTROL, "public, max-age=31536000, immutable"),
            ],
            bytes,
        )
            .into_response(),
        Ok(None) => (StatusCode::NOT_FOUND, "no avatar with that hash here\n").into_response(),
        Err(e) => (
            StatusCode::SERVICE_UNAVAILABLE,
            format!("the zone is not answering: {e}\n"),
        )
            .into_response(),
    }
}

async fn viewer_page(State(app): State<App>) -> Html<String> {
    if let Some(page) = app.page {
        return Html(page.to_string());
    }
    let stats = app.zone.send(GetStats).await.unwrap_or_default();
    let mut members = String::new();
    for m in &stats.members {
        let pos = m
            .state
            .map(|s| format!(" at ({:.1}, {:.1})", s.pos_world.x, s.pos_world.z))
            .unwrap_or_default();
        let avatar = m.avatar.as_ref().map_or_else(
            || " (default avatar)".to_string(),
            |h| format!(" (<a href=\"/avatars/{h}\">avatar</a>)"),
        );
        members.push_str(&format!(
            "<li>{}{}{}</li>",
            escape_html(&m.name),
            pos,
            avatar
        ));
    }
    Html(format!(
        "<!doctype html><meta charset=utf-8><title>livingspace</title>\
         <h1>livingspace</h1><p>This host is running. The 3D viewer is not built yet; \
         participants join with <code>livingspace join ws://HOST/ws --name NAME</code>.</p>\
         <h2>{} in the zone</h2><ul>{}</ul>",
        stats.members.len(),
        members
    ))
}

fn escape_html(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_the_hosts_own_pages_and_listed_origins_may_open_the_socket() {
        let host = Some("meet.example.org:7878");
        assert!(origin_allowed(None, host, &[]).is_ok(), "not a browser");
        assert!(origin_allowed(Some("http://meet.example.org:7878"), host, &[]).is_ok());
        assert!(origin_allowed(Some("https://MEET.example.org:7878/"), host, &[]).is_ok());
        let e = origin_allowed(Some("https://evil.example"), host, &[]).unwrap_err();
        assert!(e.to_string().contains("--allow-origin"), "{e}");
        assert!(origin_allowed(Some("null"), host, &[]).is_err());
        // A different port is a different origin.
        assert!(origin_allowed(Some("http://meet.example.org:8080"), host, &[]).is_err());
        let list = vec!["https://app.example.org".to_string()];
        assert!(origin_allowed(Some("https://app.example.org"), host, &list).is_ok());
        let e = origin_allowed(Some("https://evil.example"), host, &list).unwrap_err();
        assert!(e.to_string().contains("app.example.org"), "{e}");
        assert!(origin_allowed(Some("https://evil.example"), None, &["*".into()]).is_ok());
        assert!(origin_allowed(Some("https://evil.example"), None, &[]).is_err());
    }

    #[test]
    fn connections_are_capped_in_total_and_per_address_and_freed_on_drop() {
        let lo = IpAddr::V4(Ipv4Addr::LOCALHOST);
        let a: IpAddr = "192.0.2.1".parse().unwrap();
        let b: IpAddr = "192.0.2.2".parse().unwrap();
        let conns = Arc::new(Connections {
            max_total: 4,
            max_per_address: 2,
            exempt: vec![lo],
            open: Mutex::new((0, HashMap::new())),
        });
        let a1 = conns.admit(a).unwrap();
        let _a2 = conns.admit(a).unwrap();
        assert_eq!(conns.admit(a).err(), Some(Turned::PerAddress(2)));
        let _b1 = conns.admit(b).unwrap();
        let _l1 = conns.admit(lo).unwrap();
        assert_eq!(conns.admit(lo).err(), Some(Turned::Full(4)));
        drop(a1);
        let _a3 = conns.admit(a).unwrap();
        assert_eq!(conns.lock().0, 4);
    }
}
