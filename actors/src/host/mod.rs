//! The host process's front door: one TCP port serving the viewer page and
//! the WebSocket endpoint (axum), with a Session actor per connection and
//! the Zone behind them (../shared/DESIGN.md, "Processes").

pub mod avatar;
mod bodies;
mod gate;
pub mod meeting;
pub mod metrics;
pub mod mixer;
pub mod page;
pub mod poses;
pub mod procstat;
pub mod roster;
pub mod session;
mod slides;
pub mod stats;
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
use axum::extract::{ConnectInfo, State};
use axum::http::{HeaderMap, StatusCode, header};
use axum::response::{Html, IntoResponse, Response};
use axum::routing::get;
use futures_util::StreamExt;
use net::Limits;
use tokio::sync::oneshot;

use crate::conn::outbox::Outlet;
use crate::conn::spread::{Spread, thread_of};
use crate::host::gate::{Connections, Ticket, Turned, origin_allowed};
use crate::host::mixer::{Audio, AudioStats, GetAudioStats, VoiceConfig};
use crate::host::session::{Session, SessionConfig};
pub use crate::host::stats::{HostStats, VoiceCounters};
use crate::host::store::{Store, StoreError};
use crate::host::zone::{Close, Drain, GetStats, Restart, Shutdown, Zone, ZoneConfig, ZoneStats};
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
    /// The checked images the room's slides name (the world file's), kept
    /// in the store at start and served at `/slides/HASH`.
    pub slide_images: Vec<world::scene::SlideImage>,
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
    /// The operator's secret for `POST /drain` (`--admin-token`); without
    /// one the route answers that it is off.
    pub admin_token: Option<String>,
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
            slide_images: Vec::new(),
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
            admin_token: None,
        }
    }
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
    /// What `/metrics` reports that is counted as it happens.
    metrics: crate::host::metrics::Metrics,
    /// In a cluster, whether the bus is up (for `/readyz`).
    bus: Option<crate::cluster::BusProbe>,
    /// `POST /drain`'s secret, and whom it tells.
    admin: Option<Arc<str>>,
    drain_asked: Arc<tokio::sync::Notify>,
    /// In a cluster, the zone's avatar files: one this host has not got
    /// yet is served from there (a remote member's, asked for before the
    /// zone has fetched it).
    avatars: Option<crate::cluster::avatars::Avatars>,
    /// Each avatar's body as glTF, made once.
    bodies: Arc<bodies::Bodies>,
    /// In a cluster, the zone's slide images (one uploaded to another host).
    slides: Option<crate::cluster::avatars::Avatars>,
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
    /// Told by `POST /drain`.
    drain_asked: Arc<tokio::sync::Notify>,
}

impl Host {
    /// Binds, opens the store and starts serving. Must run inside an actix
    /// system (`actix_rt::System` or `#[actix_rt::test]`).
    pub async fn start(cfg: HostConfig) -> Result<Host, HostError> {
        let store = Store::open(cfg.data.as_deref())?;
        let images = || {
            cfg.slide_images
                .iter()
                .map(|i| (i.hash.as_str(), &*i.bytes))
        };
        store.put_slides(images())?;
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
        let places = cfg.room.places.clone();
        let levels = zone_addr.clone().recipient();
        let clock = MixerClock::start();
        let poses = Arc::new(crate::host::poses::Poses::new(clock.frame_zero()));
        let mixer_poses = poses.clone();
        let metrics = crate::host::metrics::Metrics::default();
        let mixer_metrics = metrics.clone();
        let audio = Audio::start_in_arbiter(&audio_arbiter.handle(), move |_| {
            let audio = Audio::new(voice, clock)
                .with_metrics(mixer_metrics)
                .with_levels(levels)
                .with_places(&places)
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
            .with_metrics(metrics.clone())
            .with_audio(audio.clone())
            .with_poses(poses.clone())
            .with_avatar_threads(own.clone());
        let shared_avatars = link.as_ref().map(|(_, z)| z.avatars.clone());
        let shared_slides = link.as_ref().map(|(_, z)| z.slides.clone());
        if let Some(shared) = &shared_slides {
            slides::share(shared, &cfg.slide_images).await;
        }
        let bus = link.as_ref().map(|(l, _)| l.bus_probe());
        let (zone, link) = match link {
            Some((link, zone_side)) => (zone.with_cluster(zone_side), Some(link)),
            None => (zone, None),
        };
        let nearby = zone.nearby();
        let ended = zone.ended();
        let zone = zone_ctx.run(zone);
        if let Some(link) = link {
            let link = link.with_log_lag(metrics.log_lag.clone());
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
        let drain_asked = Arc::new(tokio::sync::Notify::new());
        let app = App {
            metrics,
            bus,
            admin: cfg.admin_token.as_deref().map(Arc::from),
            drain_asked: drain_asked.clone(),
            nearby,
            avatars: shared_avatars,
            slides: shared_slides,
            bodies: Arc::default(),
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
            .route("/avatars/{hash}", get(bodies::avatar_file))
            .route("/avatars/{hash}/body.glb", get(bodies::body_glb))
            .route("/slides", axum::routing::post(slides::upload))
            .route("/slides/{hash}", get(slides::image))
            .route("/stats", get(stats_json))
            .route("/metrics", get(metrics_text))
            .route("/healthz", get(healthz))
            .route("/readyz", get(readyz))
            .route("/drain", axum::routing::post(drain))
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
            drain_asked,
        })
    }

    /// Resolves once the operator has asked for a drain (`POST /drain`
    /// with the admin token; a cluster's host only).
    pub async fn drain_asked(&self) {
        self.drain_asked.notified().await;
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
        Ok(HostStats::gather(&self.zone, &self.audio).await?)
    }

    pub async fn stats(&self) -> Result<ZoneStats, HostError> {
        Ok(self.zone.send(GetStats).await?)
    }

    /// Tells every member why the host is going, closes their connections
    /// (waiting up to two seconds for the goodbyes to be written) and stops
    /// serving.
    /// Drains a cluster's host for an upgrade: takes no newcomers, moves
    /// every member to another host of the zone (their clients resume
    /// there with their tokens: same id, seat and avatar, and nobody is
    /// told they left), waits up to `within` for their connections to
    /// close, then shuts down. Answers with how many were moved.
    pub async fn drain(self, reason: &str, within: Duration) -> usize {
        let moved = self
            .zone
            .send(Drain {
                reason: reason.to_string(),
            })
            .await
            .unwrap_or(0);
        let deadline = tokio::time::Instant::now() + within;
        while Arc::strong_count(&self.writers) > 1 && tokio::time::Instant::now() < deadline {
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
        self.shutdown(reason).await;
        moved
    }

    pub async fn shutdown(self, reason: &str) {
        let told = self
            .zone
            .send(Shutdown {
                reason: reason.to_string(),
            })
            .await
            .unwrap_or(0);
        tracing::info!(members = told, "host shutting down");
        self.stop().await;
    }

    /// Stops a single host to start again on the same `--data`: its members
    /// kept in the store and told to come back (`net::close::RESTARTING`),
    /// then the host stops as [`Host::shutdown`] does. Answers with how
    /// many were kept; if they cannot be kept (said why), the host shuts
    /// down as without a restart and none are.
    pub async fn restart(self, reason: &str) -> usize {
        let msg = Restart {
            reason: reason.to_string(),
        };
        match self.zone.send(msg).await {
            Ok(Ok(kept)) => {
                self.stop().await;
                kept
            }
            Ok(Err(why)) => {
                tracing::error!(%why, "cannot keep the members for a restart; they join afresh");
                self.shutdown(reason).await;
                0
            }
            Err(e) => {
                tracing::error!(error = %e, "the zone is gone");
                0
            }
        }
    }

    /// Waits up to two seconds for the connections to close, then stops.
    async fn stop(mut self) {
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
    let (bytes_in, bytes_out) = (app.metrics.bytes_in.clone(), app.metrics.bytes_out.clone());
    let sink = futures_util::SinkExt::with(sink, move |m: axum::extract::ws::Message| {
        bytes_out.inc_by(payload_len(&m));
        std::future::ready(Ok::<_, axum::Error>(m))
    });
    let stream = stream.inspect(move |m| {
        if let Ok(m) = m {
            bytes_in.inc_by(payload_len(m));
        }
    });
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
        metrics,
        ..
    } = app;
    Session::start_in_arbiter(&arbiter, move |ctx| {
        ctx.add_stream(stream);
        Session::new(zone, session, tx, peer)
            .with_metrics(metrics)
            .with_audio(audio, clock)
            .with_nearby(nearby)
    });
}

/// A WebSocket message's payload bytes.
fn payload_len(m: &axum::extract::ws::Message) -> u64 {
    use axum::extract::ws::Message;
    let n = match m {
        Message::Text(t) => t.len(),
        Message::Binary(b) | Message::Ping(b) | Message::Pong(b) => b.len(),
        Message::Close(_) => 0,
    };
    n as u64
}

/// `GET /metrics`: everything in the Prometheus text format.
async fn metrics_text(State(app): State<App>) -> Response {
    match HostStats::gather(&app.zone, &app.audio).await {
        Ok(s) => {
            let open = app.conns.open.lock().map_or(0, |g| g.0);
            (
                [(header::CONTENT_TYPE, crate::host::metrics::CONTENT_TYPE)],
                s.exposition(&app.metrics, open),
            )
                .into_response()
        }
        Err(e) => (StatusCode::SERVICE_UNAVAILABLE, format!("{e}\n")).into_response(),
    }
}

/// `POST /drain` with `Authorization: Bearer ADMIN_TOKEN`: a cluster's
/// host is drained as on SIGTERM (its members move to the zone's other
/// hosts) and stops. Off without `--admin-token`; a single host has
/// nowhere to move its members.
async fn drain(State(app): State<App>, headers: HeaderMap) -> Response {
    let Some(want) = &app.admin else {
        return (
            StatusCode::NOT_FOUND,
            "draining over HTTP is off: start the host with --admin-token SECRET\n",
        )
            .into_response();
    };
    let given = headers
        .get(header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.strip_prefix("Bearer "));
    if !given.is_some_and(|g| crate::host::roster::same_secret(g, want)) {
        return (
            StatusCode::UNAUTHORIZED,
            "give the host's admin token: Authorization: Bearer SECRET\n",
        )
            .into_response();
    }
    if app.bus.is_none() {
        return (
            StatusCode::CONFLICT,
            "a single host has no other host to move its members to: stop it with SIGTERM\n",
        )
            .into_response();
    }
    app.drain_asked.notify_one();
    (
        StatusCode::ACCEPTED,
        "draining: members move to the zone's other hosts\n",
    )
        .into_response()
}

/// `GET /healthz`: the process serves HTTP.
async fn healthz() -> &'static str {
    "ok\n"
}

/// `GET /readyz`: ready for members: the zone and the mixer answer (the
/// zone holds the store open, and in a cluster joined the zone's log
/// before the host started serving), and in a cluster the bus is up.
async fn readyz(State(app): State<App>) -> Response {
    if let Some((state, false)) = app.bus.as_ref().map(crate::cluster::BusProbe::state) {
        return (
            StatusCode::SERVICE_UNAVAILABLE,
            format!("not ready: the NATS server is {state}\n"),
        )
            .into_response();
    }
    let asked = tokio::time::timeout(
        Duration::from_secs(2),
        HostStats::gather(&app.zone, &app.audio),
    )
    .await;
    match asked {
        Ok(Ok(_)) => "ready\n".into_response(),
        Ok(Err(e)) => {
            (StatusCode::SERVICE_UNAVAILABLE, format!("not ready: {e}\n")).into_response()
        }
        Err(_) => (
            StatusCode::SERVICE_UNAVAILABLE,
            "not ready: the zone or the mixer did not answer within 2 s\n",
        )
            .into_response(),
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
