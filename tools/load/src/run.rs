//! A run: its participants started on their threads, the window
//! measured, the servers probed before and after, and the report.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use futures_util::{FutureExt, SinkExt, StreamExt};
use glam::Vec3;
use net::{ClientMsg, Encoding, Frame, Hello, Limits, PROTOCOL_VERSION, ServerMsg};
use tokio::sync::{Semaphore, mpsc, oneshot, watch};
use tokio_tungstenite::tungstenite::Message;
use world::objects::slideboard::BoardAction;
use world::objects::{Intent, SlideTo};
use world::reckon::{Model, PilotReckoner, Policy};
use world::{AvatarState, Viewpoint};

use crate::stats::{self, Histogram, IntentFigures, LoadReport, ProcessFigures, RunReport, VoiceFigures};
use crate::walk::Wanderer;

/// What to run.
#[derive(Debug, Clone)]
pub struct LoadConfig {
    /// The host's WebSocket URL.
    pub url: String,
    /// More hosts serving the same zone (a cluster, docs/cluster.md):
    /// participant `i` joins the `i`-th of `url` and these, in turn, and
    /// the hosts' figures are summed.
    pub also: Vec<String>,
    /// The floor's (a bare relay), to run the same walkers against after
    /// the host.
    pub floor: Option<String>,
    /// The floor's process id, for its CPU and memory.
    pub floor_pid: Option<u32>,
    pub clients: usize,
    /// How many of them talk.
    pub talkers: usize,
    /// How many of them stand at the slideboard and press its buttons.
    pub actors: usize,
    /// The measured window.
    pub duration: Duration,
    /// Time after everyone has joined before measuring starts.
    pub warmup: Duration,
    /// Course changes (so updates) per walker per second, on average.
    pub rate_hz: f32,
    /// Floor area per walker: they walk a square of side
    /// `spacing_m * sqrt(clients)`.
    pub spacing_m: f32,
    pub token: Option<String>,
    /// Seeds the walks: the same seed, the same paths.
    pub seed: u64,
    /// Most participants connecting at once.
    pub join_concurrency: usize,
    /// How often each presenter presses the board's "next".
    pub press_every: Duration,
    /// The host's full-rate band (`near_m` of its world's `[interest]`):
    /// relay latency counts the receivers this close to the sender, which
    /// the host sends every update at once; farther ones get held-back
    /// states by design, counted apart.
    pub near_m: f32,
    /// Threads the participants run on (each a current-thread runtime with
    /// its share of them).
    pub threads: usize,
}

impl Default for LoadConfig {
    fn default() -> Self {
        Self {
            url: "ws://127.0.0.1:7878/ws".into(),
            also: Vec::new(),
            floor: None,
            floor_pid: None,
            clients: 200,
            talkers: 0,
            actors: 0,
            duration: Duration::from_secs(60),
            warmup: Duration::from_secs(5),
            rate_hz: 3.0,
            spacing_m: 4.0,
            token: None,
            seed: 1,
            join_concurrency: 32,
            press_every: Duration::from_secs(5),
            near_m: world::interest::Interest::default().near_m,
            threads: std::thread::available_parallelism().map_or(1, usize::from),
        }
    }
}

#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum LoadError {
    #[error("{0}")]
    Config(String),
    #[error("bad URL: {0}")]
    Url(#[from] actors::JoinError),
    #[error("nobody could join {url}: {first}")]
    NobodyJoined { url: String, first: String },
    #[error("cannot start the load's threads: {0}")]
    Thread(#[source] std::io::Error),
}

/// Where one run's participants report.
struct Shared {
    clock: Instant,
    measuring: AtomicBool,
    /// Receivers within the near band.
    latency: Histogram,
    /// Every receiver.
    latency_all: Histogram,
    updates_sent: AtomicU64,
    /// Updates sent by the participants that walk (not the presenters).
    walker_updates: AtomicU64,
    /// Course changes the walkers' paths made: what they were asked to
    /// send an update for.
    walker_changes: AtomicU64,
    /// Walking participants that joined.
    walkers_joined: AtomicU64,
    /// How late participants woke for their timers (the load process's
    /// own lag).
    wake_lag: Histogram,
    updates_received: AtomicU64,
    bytes_up: AtomicU64,
    bytes_down: AtomicU64,
    voice_sent: AtomicU64,
    voice_received: AtomicU64,
    intents: [AtomicU64; 3],
    errors: Mutex<BTreeMap<String, u64>>,
}

impl Shared {
    fn new() -> Self {
        Self {
            clock: Instant::now(),
            measuring: AtomicBool::new(false),
            latency: Histogram::default(),
            latency_all: Histogram::default(),
            updates_sent: AtomicU64::new(0),
            walker_updates: AtomicU64::new(0),
            walker_changes: AtomicU64::new(0),
            walkers_joined: AtomicU64::new(0),
            wake_lag: Histogram::default(),
            updates_received: AtomicU64::new(0),
            bytes_up: AtomicU64::new(0),
            bytes_down: AtomicU64::new(0),
            voice_sent: AtomicU64::new(0),
            voice_received: AtomicU64::new(0),
            intents: Default::default(),
            errors: Mutex::new(BTreeMap::new()),
        }
    }

    fn now_us(&self) -> u64 {
        u64::try_from(self.clock.elapsed().as_micros()).unwrap_or(u64::MAX)
    }

    fn measuring(&self) -> bool {
        self.measuring.load(Ordering::Relaxed)
    }

    fn count(&self, c: &AtomicU64, n: u64) {
        if self.measuring() {
            c.fetch_add(n, Ordering::Relaxed);
        }
    }

    fn error(&self, what: String) {
        let mut e = self.errors.lock().unwrap_or_else(|p| p.into_inner());
        *e.entry(what).or_default() += 1;
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Server {
    Host,
    Floor,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Role {
    Walker,
    Talker,
    Actor,
}

/// Runs the load against the host, then (if asked) the same walkers against
/// the floor, and reports both.
pub async fn run(cfg: &LoadConfig) -> Result<LoadReport, LoadError> {
    if cfg.clients == 0 {
        return Err(LoadError::Config("--clients must be at least 1".into()));
    }
    if cfg.talkers + cfg.actors > cfg.clients {
        return Err(LoadError::Config(format!(
            "--talkers ({}) and --actors ({}) are more than --clients ({})",
            cfg.talkers, cfg.actors, cfg.clients
        )));
    }
    if cfg.threads == 0 {
        return Err(LoadError::Config(
            "--load-threads must be at least 1".into(),
        ));
    }
    if !(cfg.rate_hz > 0.0 && cfg.spacing_m > 0.0) {
        return Err(LoadError::Config(
            "--rate and --spacing must be positive".into(),
        ));
    }
    let mut urls = vec![actors::mend_url(&cfg.url)?];
    for u in &cfg.also {
        urls.push(actors::mend_url(u)?);
    }
    let host = run_one(cfg, &urls, Server::Host).await?;
    let floor = match &cfg.floor {
        Some(f) => {
            let f = actors::mend_url(f)?;
            Some(run_one(cfg, &[f], Server::Floor).await?)
        }
        None => None,
    };
    let p99_ratio = floor
        .as_ref()
        .filter(|f| f.relay_latency.p99_ms > 0.0)
        .map(|f| host.relay_latency.p99_ms / f.relay_latency.p99_ms);
    Ok(LoadReport {
        host,
        floor,
        p99_ratio,
        clock: "receipt on this process's clock minus the state's time_us, which every participant takes from that same clock when its pilot makes the state and sends it".into(),
    })
}

/// One run against `urls` (participants spread over them in turn).
async fn run_one(
    cfg: &LoadConfig,
    urls: &[String],
    server: Server,
) -> Result<RunReport, LoadError> {
    let url = urls.join(" ");
    let shared = Arc::new(Shared::new());
    let gate = Arc::new(Semaphore::new(cfg.join_concurrency.max(1)));
    let (stop_tx, stop_rx) = watch::channel(false);
    let (joined_tx, mut joined_rx) = mpsc::unbounded_channel::<Result<(), String>>();
    let half_m = 0.5 * cfg.spacing_m * (cfg.clients as f32).sqrt();
    let (talkers, actors) = match server {
        Server::Host => (cfg.talkers, cfg.actors),
        // The floor relays bytes: it has no mixer to talk to and no board
        // to press, so it carries the walkers' states only.
        Server::Floor => (0, 0),
    };
    let threads = cfg.threads.clamp(1, cfg.clients);
    let mut shares: Vec<Vec<Participant>> = (0..threads).map(|_| Vec::new()).collect();
    for i in 0..cfg.clients {
        let role = if i < actors {
            Role::Actor
        } else if i < actors + talkers {
            Role::Talker
        } else {
            Role::Walker
        };
        shares[i % threads].push(Participant {
            i,
            role,
            server,
            url: urls[i % urls.len()].clone(),
            token: cfg.token.clone(),
            seed: cfg.seed,
            press_every: cfg.press_every,
            near_m: cfg.near_m,
            joined_at: Instant::now(),
            walk: Wanderer::new(
                cfg.seed.wrapping_mul(1_000_003).wrapping_add(i as u64),
                Vec3::ZERO,
                half_m,
                cfg.rate_hz,
            ),
            shared: shared.clone(),
        });
    }
    let mut done = Vec::with_capacity(threads);
    for (k, share) in shares.into_iter().enumerate() {
        let (gate, stop, joined) = (gate.clone(), stop_rx.clone(), joined_tx.clone());
        match participants_thread(k, share, gate, stop, joined) {
            Ok(d) => done.push(d),
            Err(e) => {
                let _ = stop_tx.send(true);
                return Err(LoadError::Thread(e));
            }
        }
    }
    drop(joined_tx);
    let mut joined = 0;
    let mut first_failure = None;
    let started = Instant::now();
    for n in 1..=cfg.clients {
        match joined_rx.recv().await {
            Some(Ok(())) => joined += 1,
            Some(Err(e)) => {
                first_failure.get_or_insert(e);
            }
            None => break,
        }
        if n % 100 == 0 {
            tracing::info!(n, joined, secs = started.elapsed().as_secs(), "joining");
        }
    }
    if joined == 0 {
        let _ = stop_tx.send(true);
        return Err(LoadError::NobodyJoined {
            url: url.to_string(),
            first: first_failure.unwrap_or_else(|| "no reason".into()),
        });
    }
    tracing::info!(
        joined,
        secs = started.elapsed().as_secs_f32(),
        "all in; warming up"
    );
    tokio::time::sleep(cfg.warmup).await;
    let before = probe(cfg, urls, server).await;
    let machine_before = crate::machine::machine();
    let t0 = Instant::now();
    shared.measuring.store(true, Ordering::Relaxed);
    tokio::time::sleep(cfg.duration).await;
    shared.measuring.store(false, Ordering::Relaxed);
    let window_s = t0.elapsed().as_secs_f64();
    let machine = machine_before
        .zip(crate::machine::machine())
        .and_then(|(a, b)| crate::machine::MachineFigures::between(a, b));
    let after = probe(cfg, urls, server).await;
    let _ = stop_tx.send(true);
    // Each thread ends within a few seconds of the stop (it gives its
    // participants 5 s to leave, then drops them).
    for d in done {
        let _ = d.await;
    }

    let load = |c: &AtomicU64| c.load(Ordering::Relaxed);
    let per_client_s = |c: &AtomicU64| load(c) as f64 / joined as f64 / window_s;
    let mut voice = VoiceFigures {
        frames_sent: load(&shared.voice_sent),
        frames_received: load(&shared.voice_received),
        ..VoiceFigures::default()
    };
    let per_host: Vec<ProcessFigures> = match (&before, &after) {
        (Some(b), Some(a)) if a.each.len() > 1 => b
            .each
            .iter()
            .zip(&a.each)
            .filter_map(|(b, a)| process_figures(b, a, window_s))
            .collect(),
        _ => Vec::new(),
    };
    let (before, after) = (before.map(|p| p.total), after.map(|p| p.total));
    let mut server_process = None;
    if let (Some(b), Some(a)) = (&before, &after) {
        voice.mixer_ticks = a.voice.ticks.saturating_sub(b.voice.ticks);
        voice.mixer_overruns = a.voice.overruns.saturating_sub(b.voice.overruns);
        voice.overrun_kinds = a.voice.overrun_kinds.since(b.voice.overrun_kinds);
        voice.mixer_overrun_percent = if voice.mixer_ticks > 0 {
            100.0 * voice.mixer_overruns as f64 / voice.mixer_ticks as f64
        } else {
            0.0
        };
        if server == Server::Host && talkers > 0 {
            voice.server_added_p99_ms = Some(a.voice.latency_p99_us as f64 / 1000.0);
            voice.encoder_complexity = Some(a.voice.encoder_complexity);
            voice.complexity_steps = a
                .voice
                .complexity_steps
                .saturating_sub(b.voice.complexity_steps);
        }
        server_process = process_figures(b, a, window_s);
    }
    let walkers = load(&shared.walkers_joined);
    let per_walker_s = |c: &AtomicU64| {
        if walkers == 0 {
            0.0
        } else {
            load(c) as f64 / walkers as f64 / window_s
        }
    };
    let (walker_updates_per_s, walker_changes_per_s) = (
        per_walker_s(&shared.walker_updates),
        per_walker_s(&shared.walker_changes),
    );
    let load_wake_lag = shared.wake_lag.summary();
    let warnings: Vec<String> =
        stats::fell_behind(walker_updates_per_s, walker_changes_per_s, &load_wake_lag)
            .into_iter()
            .collect();
    for w in warnings
        .iter()
        .cloned()
        .chain(machine.as_ref().and_then(stats::starved))
    {
        tracing::warn!(server = ?server, "{w}");
    }
    let errors = shared
        .errors
        .lock()
        .unwrap_or_else(|p| p.into_inner())
        .clone();
    Ok(RunReport {
        server: match server {
            Server::Host => "host",
            Server::Floor => "floor",
        }
        .into(),
        url: url.to_string(),
        clients: cfg.clients,
        joined,
        talkers,
        actors,
        duration_s: window_s,
        updates_sent: load(&shared.updates_sent),
        updates_received: load(&shared.updates_received),
        updates_per_client_s: per_client_s(&shared.updates_sent),
        walkers: usize::try_from(walkers).unwrap_or(usize::MAX),
        walker_changes_per_s,
        walker_updates_per_s,
        rate_asked_hz: cfg.rate_hz,
        load_wake_lag,
        load_threads: threads,
        warnings,
        relay_latency: shared.latency.summary(),
        relay_latency_all: shared.latency_all.summary(),
        near_m: cfg.near_m,
        bytes_up_per_client_s: per_client_s(&shared.bytes_up),
        bytes_down_per_client_s: per_client_s(&shared.bytes_down),
        voice,
        intents: IntentFigures {
            sent: load(&shared.intents[0]),
            applied: load(&shared.intents[1]),
            refused: load(&shared.intents[2]),
        },
        error_count: errors.values().sum(),
        errors,
        server_process,
        per_host,
        machine,
    })
}

/// Starts thread `k` of a run: a current-thread runtime of its own running
/// `share` of the participants, so that each participant's timers and
/// socket stay on one thread. The receiver hears when all of them have
/// ended (at most 5 s after `stop`, when the stragglers are dropped).
fn participants_thread(
    k: usize,
    share: Vec<Participant>,
    gate: Arc<Semaphore>,
    mut stop: watch::Receiver<bool>,
    joined: mpsc::UnboundedSender<Result<(), String>>,
) -> std::io::Result<oneshot::Receiver<()>> {
    let (done_tx, done_rx) = oneshot::channel();
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    std::thread::Builder::new()
        .name(format!("load-{k}"))
        .spawn(move || {
            let local = tokio::task::LocalSet::new();
            local.block_on(&rt, async move {
                let all = futures_util::future::join_all(share.into_iter().map(|p| {
                    let (gate, stop, joined) = (gate.clone(), stop.clone(), joined.clone());
                    tokio::task::spawn_local(p.run(gate, stop, joined))
                }));
                drop(joined);
                let stopped = async {
                    let _ = stop.wait_for(|s| *s).await;
                    tokio::time::sleep(Duration::from_secs(5)).await;
                };
                tokio::select! {
                    _ = all => {}
                    () = stopped => {}
                }
            });
            let _ = done_tx.send(());
        })?;
    Ok(done_rx)
}

/// A process's CPU over the window and its memory at the end.
fn process_figures(
    b: &actors::HostStats,
    a: &actors::HostStats,
    window_s: f64,
) -> Option<ProcessFigures> {
    let (ub, ua) = (b.usage?, a.usage?);
    Some(ProcessFigures {
        pid: a.pid,
        cpu_percent: 100.0 * (ua.cpu_s - ub.cpu_s) / window_s,
        rss_mib: ua.rss_bytes as f64 / (1 << 20) as f64,
        peak_rss_mib: ua.peak_rss_bytes as f64 / (1 << 20) as f64,
    })
}

/// The servers' counters at one moment: each host's, and their sum (CPU
/// time, memory, mixer ticks and overruns added; the worst latency).
struct Probe {
    each: Vec<actors::HostStats>,
    total: actors::HostStats,
}

fn sum_stats(each: &[actors::HostStats]) -> actors::HostStats {
    let mut total = each.first().cloned().unwrap_or_default();
    for s in each.iter().skip(1) {
        total.usage = match (total.usage, s.usage) {
            (Some(t), Some(u)) => Some(actors::Usage {
                cpu_s: t.cpu_s + u.cpu_s,
                rss_bytes: t.rss_bytes + u.rss_bytes,
                peak_rss_bytes: t.peak_rss_bytes + u.peak_rss_bytes,
            }),
            _ => None,
        };
        total.states_relayed += s.states_relayed;
        let (t, v) = (&mut total.voice, &s.voice);
        t.ticks += v.ticks;
        t.overruns += v.overruns;
        t.overrun_kinds += v.overrun_kinds;
        t.frames_in += v.frames_in;
        t.frames_out += v.frames_out;
        t.bus_frames_in += v.bus_frames_in;
        t.bus_frames_out += v.bus_frames_out;
        t.latency_p50_us = t.latency_p50_us.max(v.latency_p50_us);
        t.latency_p99_us = t.latency_p99_us.max(v.latency_p99_us);
        t.encoder_complexity = t.encoder_complexity.min(v.encoder_complexity);
        t.complexity_steps += v.complexity_steps;
    }
    total
}

/// The servers' counters now: each host's `/stats`, or the floor's
/// process read from `/proc` (it has no counters). `None`, with a warning,
/// when they cannot be read.
async fn probe(cfg: &LoadConfig, urls: &[String], server: Server) -> Option<Probe> {
    match server {
        Server::Host => {
            let mut each = Vec::with_capacity(urls.len());
            for url in urls {
                match host_stats(url).await {
                    Ok(s) => each.push(s),
                    Err(e) => {
                        tracing::warn!(%url, error = %e, "cannot read the host's /stats; no CPU, memory or mixer figures");
                        return None;
                    }
                }
            }
            let total = sum_stats(&each);
            Some(Probe { each, total })
        }
        Server::Floor => {
            let pid = cfg.floor_pid?;
            match actors::usage(pid) {
                Ok(u) => {
                    let total = actors::HostStats {
                        pid,
                        usage: Some(u),
                        ..actors::HostStats::default()
                    };
                    Some(Probe {
                        each: vec![total.clone()],
                        total,
                    })
                }
                Err(e) => {
                    tracing::warn!(error = %e, "cannot read the floor's process");
                    None
                }
            }
        }
    }
}

/// `GET /stats` of the host whose WebSocket is at `ws_url`.
pub async fn host_stats(ws_url: &str) -> Result<actors::HostStats, String> {
    let rest = ws_url.strip_prefix("ws://").unwrap_or(ws_url);
    let authority = rest.split('/').next().unwrap_or(rest);
    let body = http_get(authority, "/stats").await?;
    serde_json::from_str(&body).map_err(|e| format!("GET /stats answered something else: {e}"))
}

/// A plain HTTP/1.1 GET (the host serves `Content-Length` bodies), for
/// the one request the load tool makes besides WebSockets.
async fn http_get(authority: &str, path: &str) -> Result<String, String> {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let get = async {
        let mut s = tokio::net::TcpStream::connect(authority)
            .await
            .map_err(|e| format!("cannot connect to {authority}: {e}"))?;
        let req = format!("GET {path} HTTP/1.1\r\nHost: {authority}\r\nConnection: close\r\n\r\n");
        s.write_all(req.as_bytes())
            .await
            .map_err(|e| e.to_string())?;
        let mut buf = Vec::new();
        s.read_to_end(&mut buf).await.map_err(|e| e.to_string())?;
        let text = String::from_utf8_lossy(&buf).into_owned();
        let (head, body) = text
            .split_once("\r\n\r\n")
            .ok_or("no HTTP header in the answer")?;
        let status = head.lines().next().unwrap_or_default();
        if !status.contains(" 200 ") {
            return Err(format!("GET {path}: {status}"));
        }
        Ok(body.to_string())
    };
    tokio::time::timeout(Duration::from_secs(10), get)
        .await
        .map_err(|_| format!("GET {path} on {authority}: no answer within 10 s"))?
}

type Ws =
    tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

struct Participant {
    i: usize,
    role: Role,
    server: Server,
    url: String,
    token: Option<String>,
    seed: u64,
    press_every: Duration,
    near_m: f32,
    /// When it joined: its walk's clock starts here.
    joined_at: Instant,
    walk: Wanderer,
    shared: Arc<Shared>,
}

/// What a participant learnt on joining.
struct Joined {
    policy: Policy,
    room: Option<world::objects::Room>,
}

impl Participant {
    async fn run(
        mut self,
        gate: Arc<Semaphore>,
        stop: watch::Receiver<bool>,
        joined: mpsc::UnboundedSender<Result<(), String>>,
    ) {
        let permit = gate.acquire().await;
        let got = tokio::time::timeout(Duration::from_secs(30), self.join()).await;
        drop(permit);
        let (mut ws, welcome) = match got {
            Ok(Ok(j)) => j,
            Ok(Err(e)) => {
                self.shared.error(e.clone());
                let _ = joined.send(Err(e));
                return;
            }
            Err(_) => {
                let e = "no welcome within 30 s".to_string();
                self.shared.error(e.clone());
                let _ = joined.send(Err(e));
                return;
            }
        };
        if self.role != Role::Actor {
            self.shared.walkers_joined.fetch_add(1, Ordering::Relaxed);
        }
        let _ = joined.send(Ok(()));
        if let Err(e) = self.live(&mut ws, welcome, stop).await {
            self.shared.error(e);
        }
    }

    async fn join(&self) -> Result<(Ws, Joined), String> {
        // No Nagle: a state is small and must leave at once.
        let config = tokio_tungstenite::tungstenite::protocol::WebSocketConfig::default()
            .read_buffer_size(actors::READ_BUFFER);
        let (mut ws, _) =
            tokio_tungstenite::connect_async_with_config(&self.url, Some(config), true)
                .await
                .map_err(|e| format!("cannot connect: {e}"))?;
        if self.server == Server::Floor {
            return Ok((
                ws,
                Joined {
                    policy: Policy::default(),
                    room: None,
                },
            ));
        }
        let hello = ClientMsg::Hello(Hello {
            protocol: PROTOCOL_VERSION,
            name: format!("load-{}-{}", self.seed, self.i),
            token: self.token.clone(),
            encoding: Encoding::Binary,
            avatar: None,
            watch: false,
            resume: None,
            password: None,
        });
        ws.send(Message::Binary(binary(&hello)?.into()))
            .await
            .map_err(|e| format!("cannot say hello: {e}"))?;
        let limits = Limits {
            max_message_bytes: usize::MAX,
        };
        while let Some(msg) = ws.next().await {
            let msg = msg.map_err(|e| format!("connection error before the welcome: {e}"))?;
            let Message::Binary(b) = msg else {
                if let Message::Close(c) = msg {
                    return Err(format!(
                        "closed before the welcome: {}",
                        c.map(|c| c.reason.to_string()).unwrap_or_default()
                    ));
                }
                continue;
            };
            match net::decode::<ServerMsg>(Frame::Binary(&b), Some(Encoding::Binary), &limits) {
                Ok(ServerMsg::Welcome(w)) => {
                    return Ok((
                        ws,
                        Joined {
                            policy: w.reckoning,
                            room: Some(w.room),
                        },
                    ));
                }
                Ok(ServerMsg::Reject(r)) => return Err(format!("refused: {}", r.message)),
                Ok(_) => {}
                Err(e) => return Err(format!("bad message before the welcome: {e}")),
            }
        }
        Err("closed before the welcome".into())
    }

    /// Walks (talks, presses) until told to stop; an error ends it early.
    async fn live(
        &mut self,
        ws: &mut Ws,
        joined: Joined,
        mut stop: watch::Receiver<bool>,
    ) -> Result<(), String> {
        let sh = self.shared.clone();
        let mut pilot = PilotReckoner::new(Model::Circle, joined.policy);
        let heartbeat = Duration::from_secs_f32(joined.policy.heartbeat_s.max(0.05));
        // The presenters stand in front of the board's "next" button.
        let mut press = None;
        if self.role == Role::Actor
            && let Some((id, board)) = joined.room.as_ref().and_then(|r| r.boards.iter().next())
        {
            let button = board.button_world(BoardAction::Next);
            let n = board.normal_world();
            let at = Vec3::new(button.x, 0.0, button.z) + n * 0.5;
            self.walk = Wanderer::standing(Viewpoint::new(at, (-n.x).atan2(-n.z)));
            press = Some(id.clone());
        }
        let mut phone = if self.role == Role::Talker {
            let source = if self.i.is_multiple_of(2) {
                ::audio::SourceSpec::Chirp
            } else {
                ::audio::SourceSpec::Sine(180.0 + 20.0 * (self.i % 10) as f32)
            };
            Some(
                ::audio::phone::Phone::open(Some(&source), None)
                    .map_err(|e| format!("voice: {e}"))?,
            )
        } else {
            None
        };
        let mut voice = tokio::time::interval(Duration::from_millis(20));
        let mut presses = tokio::time::interval_at(
            tokio::time::Instant::now() + self.press_every.mul_f32(1.0 + (self.i % 7) as f32 / 7.0),
            self.press_every,
        );
        let mut seq = 0u32;
        let mut reset_board = false;
        self.joined_at = Instant::now();
        let joined_at = self.joined_at;
        let mut last_sent = Instant::now();
        let wake = tokio::time::sleep_until(tokio::time::Instant::now());
        tokio::pin!(wake);
        let limits = Limits {
            max_message_bytes: usize::MAX,
        };
        loop {
            tokio::select! {
                _ = stop.changed() => break,
                msg = ws.next() => {
                    let mut msg = Some(msg);
                    // Take everything already here before looking at the
                    // timers again.
                    while let Some(m) = msg {
                        let m = match m {
                            None => return Err("the connection ended without a close".into()),
                            Some(Err(e)) => return Err(format!("connection error: {e}")),
                            Some(Ok(m)) => m,
                        };
                        if let Some(reply) = self.on_message(&m, &limits, &mut reset_board)? {
                            self.send(ws, &reply).await?;
                        }
                        msg = ws.next().now_or_never();
                    }
                }
                () = &mut wake => {
                    if sh.measuring() {
                        let late = Instant::now().saturating_duration_since(wake.deadline().into_std());
                        sh.wake_lag.record(u64::try_from(late.as_micros()).unwrap_or(u64::MAX));
                    }
                    let t = joined_at.elapsed().as_secs_f32();
                    let changes = self.walk.advance(t);
                    let walking = self.role != Role::Actor;
                    if walking {
                        sh.count(&sh.walker_changes, changes);
                    }
                    let (vp, v, w) = self.walk.at(t);
                    let now = sh.now_us();
                    if let Some(u) = pilot.direct(now, vp.pos_world, vp.heading, v, w) {
                        self.send(ws, &ClientMsg::State(u.state)).await?;
                        sh.count(&sh.updates_sent, 1);
                        if walking {
                            sh.count(&sh.walker_updates, 1);
                        }
                        last_sent = Instant::now();
                    }
                    // Wake for the next course change or the heartbeat,
                    // whichever is first (and a few samples' worth for the
                    // pilot's first update).
                    let change = joined_at + Duration::from_secs_f32(self.walk.next_change_s().min(1e6));
                    let beat = last_sent + heartbeat + Duration::from_millis(1);
                    let soon = Instant::now() + Duration::from_millis(16);
                    let at = if pilot.last_sent().is_none() { soon } else { change.min(beat) };
                    wake.as_mut().reset(tokio::time::Instant::from_std(at));
                }
                _ = voice.tick(), if phone.is_some() => {
                    let Some(p) = phone.as_mut() else { continue };
                    if let Some(c) = p.capture().map_err(|e| format!("voice: {e}"))? {
                        let bytes = net::VoiceFrame::uplink(c.seq, c.timestamp, c.packet).encode();
                        sh.count(&sh.bytes_up, bytes.len() as u64);
                        ws.send(Message::Binary(bytes.into())).await.map_err(|e| format!("cannot send: {e}"))?;
                        sh.count(&sh.voice_sent, 1);
                    }
                }
                _ = presses.tick(), if press.is_some() => {
                    let Some(board) = press.clone() else { continue };
                    let intent = if std::mem::take(&mut reset_board) {
                        Intent::Slide { board, to: SlideTo::Index(0) }
                    } else {
                        let sensor = format!("{board}.next");
                        let Some(s) = joined.room.as_ref().and_then(|r| r.sensor(&sensor)) else {
                            continue;
                        };
                        Intent::Touch { sensor, point: s.position, normal: s.normal }
                    };
                    seq += 1;
                    self.send(ws, &ClientMsg::Intent(net::IntentMsg { seq, intent })).await?;
                    sh.count(&sh.intents[0], 1);
                }
            }
        }
        if self.server == Server::Host {
            let _ = self
                .send(
                    ws,
                    &ClientMsg::Leave(net::Leave {
                        reason: "load run over".into(),
                    }),
                )
                .await;
        }
        let _ = tokio::time::timeout(Duration::from_secs(2), ws.close(None)).await;
        Ok(())
    }

    /// One message from the server: counted, measured, and answered when
    /// it needs an answer (a ping).
    fn on_message(
        &self,
        msg: &Message,
        limits: &Limits,
        reset_board: &mut bool,
    ) -> Result<Option<ClientMsg>, String> {
        let sh = &self.shared;
        let bytes = match msg {
            Message::Binary(b) => &b[..],
            Message::Close(c) => {
                return Err(format!(
                    "the server closed the connection: {}",
                    c.as_ref().map(|c| c.reason.to_string()).unwrap_or_default()
                ));
            }
            Message::Text(_) => return Err("a text frame on a binary session".into()),
            _ => return Ok(None),
        };
        sh.count(&sh.bytes_down, bytes.len() as u64);
        if net::is_voice(bytes) {
            sh.count(&sh.voice_received, 1);
            return Ok(None);
        }
        let now = sh.now_us();
        let frame = Frame::Binary(bytes);
        if self.server == Server::Floor {
            match net::decode::<ClientMsg>(frame, Some(Encoding::Binary), limits) {
                Ok(ClientMsg::State(s)) => self.received(&s, now),
                Ok(_) => {}
                Err(e) => sh.error(format!("bad frame from the floor: {e}")),
            }
            return Ok(None);
        }
        match net::decode::<ServerMsg>(frame, Some(Encoding::Binary), limits) {
            Ok(ServerMsg::State(p)) => self.received(&p.state, now),
            Ok(ServerMsg::Ping(p)) => {
                return Ok(Some(ClientMsg::Pong(net::Pong { nonce: p.nonce })));
            }
            Ok(ServerMsg::Error(e)) => {
                sh.error(format!("host error ({:?}): {}", e.code, e.message))
            }
            Ok(ServerMsg::Closing(c)) => return Err(format!("the host is closing: {}", c.reason)),
            Ok(ServerMsg::Outcome(o)) => match o.outcome {
                net::Outcome::Applied { .. } => sh.count(&sh.intents[1], 1),
                net::Outcome::Refused { .. } => {
                    sh.count(&sh.intents[2], 1);
                    *reset_board = true;
                }
            },
            Ok(_) => {}
            Err(e) => sh.error(format!("bad message from the host: {e}")),
        }
        Ok(None)
    }

    fn received(&self, s: &AvatarState, now_us: u64) {
        let sh = &self.shared;
        if sh.measuring() {
            sh.updates_received.fetch_add(1, Ordering::Relaxed);
            let us = now_us.saturating_sub(s.time_us);
            sh.latency_all.record(us);
            // Where this participant stands now, not at its last wake (a
            // third of a second and half a metre ago, or more): the host
            // holds back a far state it judged beyond `near_m`, and a
            // receiver placed by its last wake took some of those for near
            // ones, 300-400 ms late. A metre's slack still: the host judges
            // by where the receiver's drone stood at its last pass.
            let here = self
                .walk
                .at(self.joined_at.elapsed().as_secs_f32())
                .0
                .pos_world;
            let d = Vec3::new(s.pos_world.x - here.x, 0.0, s.pos_world.z - here.z).length();
            if d <= self.near_m - 1.0 {
                sh.latency.record(us);
            }
        }
    }

    async fn send(&self, ws: &mut Ws, msg: &ClientMsg) -> Result<(), String> {
        let bytes = binary(msg)?;
        self.shared.count(&self.shared.bytes_up, bytes.len() as u64);
        ws.send(Message::Binary(bytes.into()))
            .await
            .map_err(|e| format!("cannot send: {e}"))
    }
}

/// A message in the binary encoding.
fn binary(msg: &ClientMsg) -> Result<Vec<u8>, String> {
    match net::encode(msg, Encoding::Binary) {
        Ok(net::OwnedFrame::Binary(b)) => Ok(b),
        Ok(net::OwnedFrame::Text(_)) => Err("the binary encoding gave a text frame".into()),
        Err(e) => Err(format!("cannot encode: {e}")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stats(cpu_s: f64, rss: u64, ticks: u64, p99: u64) -> actors::HostStats {
        let mut s = actors::HostStats {
            usage: Some(actors::Usage {
                cpu_s,
                rss_bytes: rss,
                peak_rss_bytes: 2 * rss,
            }),
            states_relayed: 10,
            ..actors::HostStats::default()
        };
        s.voice.ticks = ticks;
        s.voice.overruns = 1;
        s.voice.latency_p99_us = p99;
        s
    }

    #[test]
    fn several_hosts_figures_add_up_and_keep_the_worst_latency() {
        let total = sum_stats(&[stats(1.0, 100, 50, 900), stats(2.5, 40, 50, 1500)]);
        let u = total.usage.unwrap();
        assert!((u.cpu_s - 3.5).abs() < 1e-9);
        assert_eq!((u.rss_bytes, u.peak_rss_bytes), (140, 280));
        assert_eq!(total.states_relayed, 20);
        assert_eq!((total.voice.ticks, total.voice.overruns), (100, 2));
        assert_eq!(total.voice.latency_p99_us, 1500);
        // A host whose process cannot be read leaves the sum unknown.
        let mut blind = stats(1.0, 1, 1, 1);
        blind.usage = None;
        assert!(sum_stats(&[stats(1.0, 1, 1, 1), blind]).usage.is_none());
    }
}
