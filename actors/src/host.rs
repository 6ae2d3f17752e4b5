//! The host process's front door: one TCP port serving the viewer page and
//! the WebSocket endpoint (axum), with a Session actor per connection and
//! the Zone behind them (../shared/DESIGN.md, "Processes").

use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use actix::prelude::*;
use axum::Router;
use axum::extract::ws::{WebSocket, WebSocketUpgrade};
use axum::extract::{ConnectInfo, Path, State};
use axum::http::{StatusCode, header};
use axum::response::{Html, IntoResponse, Response};
use axum::routing::get;
use futures_util::{SinkExt, StreamExt};
use net::Limits;
use tokio::sync::{mpsc, oneshot};

use crate::audio::{Audio, AudioStats, GetAudioStats, MixerClock, VoiceConfig};
use crate::session::{Session, SessionConfig};
use crate::store::{Store, StoreError};
use crate::zone::{Close, GetAvatar, GetStats, Shutdown, Zone, ZoneConfig, ZoneStats};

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
    /// The viewer page served at `/` (the binary embeds it); `None` serves
    /// a plain status page.
    pub viewer_page: Option<&'static str>,
    pub session: SessionConfig,
    /// The zone's voice: distance law, speakers per mix.
    pub voice: VoiceConfig,
    /// Serve the zone together with other hosts over NATS (`--cluster`).
    pub cluster: Option<crate::cluster::ClusterConfig>,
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
            viewer_page: None,
            session: SessionConfig::default(),
            voice: VoiceConfig::default(),
            cluster: None,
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
    Cluster(#[from] crate::cluster::ClusterError),
}

#[derive(Clone)]
struct App {
    zone: Addr<Zone>,
    audio: Addr<Audio>,
    clock: MixerClock,
    arbiter: ArbiterHandle,
    session: Arc<SessionConfig>,
    /// Held by every writer task, so shutdown can wait for them to flush.
    writers: Arc<()>,
    page: Option<&'static str>,
}

/// A running host. Dropping it without [`Host::shutdown`] leaves the server
/// running until the actix system stops.
pub struct Host {
    addr: SocketAddr,
    zone: Addr<Zone>,
    audio: Addr<Audio>,
    audio_arbiter: Arbiter,
    stop: Option<oneshot::Sender<()>>,
    server: tokio::task::JoinHandle<std::io::Result<()>>,
    writers: Arc<()>,
}

impl Host {
    /// Binds, opens the store and starts serving. Must run inside an actix
    /// system (`actix_rt::System` or `#[actix_rt::test]`).
    pub async fn start(cfg: HostConfig) -> Result<Host, HostError> {
        let store = Store::open(cfg.data.as_deref())?;
        let room = crate::zone::restore(cfg.room.clone(), &store)?;
        let listener = tokio::net::TcpListener::bind(cfg.bind)
            .await
            .map_err(|source| HostError::Bind {
                addr: cfg.bind,
                source,
            })?;
        let addr = listener.local_addr().map_err(|source| HostError::Bind {
            addr: cfg.bind,
            source,
        })?;
        let link = match cfg.cluster.clone() {
            Some(c) => Some(crate::cluster::Link::connect(c).await?),
            None => None,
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
            },
            store,
        );
        let (zone, link) = match link {
            Some((link, zone_side)) => (zone.with_cluster(zone_side), Some(link)),
            None => (zone, None),
        };
        let zone = zone.start();
        if let Some(link) = link {
            link.start(zone.clone().recipient());
        }
        // The mixer's own thread (actors/src/audio.rs says why).
        let audio_arbiter = Arbiter::new();
        let voice = cfg.voice;
        let levels = zone.clone().recipient();
        let clock = MixerClock::start();
        let audio = Audio::start_in_arbiter(&audio_arbiter.handle(), move |_| {
            Audio::new(voice, clock).with_levels(levels)
        });
        let writers = Arc::new(());
        let app = App {
            zone: zone.clone(),
            audio: audio.clone(),
            clock,
            arbiter: Arbiter::current(),
            session: Arc::new(cfg.session.clone()),
            writers: writers.clone(),
            page: cfg.viewer_page,
        };
        let router = Router::new()
            .route("/", get(viewer_page))
            .route("/ws", get(ws_upgrade))
            .route("/avatars/{hash}", get(avatar_file))
            .route("/stats", get(stats_json))
            .with_state(app);
        let (stop, stopped) = oneshot::channel::<()>();
        // No Nagle: avatar states and voice frames are small and due now.
        let listener = axum::serve::ListenerExt::tap_io(listener, |tcp| {
            if let Err(e) = tcp.set_nodelay(true) {
                tracing::debug!(error = %e, "cannot set TCP_NODELAY");
            }
        });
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
            server,
            writers,
        })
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
        let _ = self.audio.send(crate::audio::Stop).await;
        self.audio_arbiter.stop();
    }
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

async fn ws_upgrade(
    State(app): State<App>,
    ConnectInfo(peer): ConnectInfo<SocketAddr>,
    ws: WebSocketUpgrade,
) -> impl IntoResponse {
    let cap = socket_cap(&app.session.limits);
    ws.max_message_size(cap)
        .max_frame_size(cap)
        .on_upgrade(move |socket| serve_socket(app, peer, socket))
}

async fn serve_socket(app: App, peer: SocketAddr, socket: WebSocket) {
    let (mut sink, stream) = socket.split();
    let (tx, mut rx) = mpsc::unbounded_channel();
    let token = app.writers.clone();
    tokio::spawn(async move {
        let _token = token;
        // Everything queued goes out in one flush: under load a burst of
        // states costs one write, not one each.
        'write: while let Some(msg) = rx.recv().await {
            if sink.feed(msg).await.is_err() {
                break;
            }
            while let Ok(msg) = rx.try_recv() {
                if sink.feed(msg).await.is_err() {
                    break 'write;
                }
            }
            if sink.flush().await.is_err() {
                break;
            }
        }
        let _ = sink.close().await;
    });
    let App {
        zone,
        audio,
        clock,
        arbiter,
        session,
        ..
    } = app;
    // Sessions run on the host's arbiter; this task is a plain tokio task.
    Session::start_in_arbiter(&arbiter, move |ctx| {
        ctx.add_stream(stream);
        Session::new(zone, session, tx, peer).with_audio(audio, clock)
    });
}

/// What `GET /stats` answers (JSON): counters and the host process's own
/// CPU time and memory, for `livingspace load` and status checks.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct HostStats {
    pub pid: u32,
    /// `None` where `/proc` cannot be read (not Linux).
    pub usage: Option<crate::procstat::Usage>,
    pub members: usize,
    pub joins: u64,
    /// Avatar states sent to members (after interest management).
    pub states_relayed: u64,
    pub voice: VoiceCounters,
}

/// The mixer's counters, as `/stats` reports them.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct VoiceCounters {
    pub ticks: u64,
    pub overruns: u64,
    pub frames_in: u64,
    pub frames_out: u64,
    /// Server-added latency over the latest 3000 packets, microseconds.
    pub latency_p50_us: u64,
    pub latency_p99_us: u64,
}

impl HostStats {
    async fn gather(zone: &Addr<Zone>, audio: &Addr<Audio>) -> Result<Self, HostError> {
        let z = zone.send(GetStats).await?;
        let a = audio.send(GetAudioStats).await?;
        let pid = std::process::id();
        Ok(HostStats {
            pid,
            usage: crate::procstat::usage(pid).ok(),
            members: z.members.len(),
            joins: z.joins,
            states_relayed: z.states_relayed,
            voice: VoiceCounters {
                ticks: a.ticks,
                overruns: a.overruns,
                frames_in: a.frames_in,
                frames_out: a.frames_out,
                latency_p50_us: a.latency_p50_us,
                latency_p99_us: a.latency_p99_us,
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
    match app.zone.send(GetAvatar { hash }).await {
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
