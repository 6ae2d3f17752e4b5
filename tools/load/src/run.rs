//! A run: its participants started on their threads, the window
//! measured, the servers probed before and after, and the report.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use glam::Vec3;
use tokio::sync::{Semaphore, mpsc, oneshot, watch};

use crate::config::{LoadConfig, LoadError};
use crate::participant::Participant;
use crate::probe::{probe, process_figures};
use crate::shared::{Role, Server, Shared};
use crate::stats::{self, IntentFigures, LoadReport, ProcessFigures, RunReport, VoiceFigures};
use crate::walk::Wanderer;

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
