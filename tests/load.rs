//! `livingspace load` against a real host: a small run joins everyone,
//! measures relay latency, voice and intents, reads the host's `/stats`,
//! and reports no errors; bad settings are refused with the reason.

mod common;

use std::time::Duration;

use common::*;
use load::{LoadConfig, run};

#[actix_rt::test]
async fn a_small_load_run_measures_everything_without_errors() {
    let host = host_with(|c| {
        c.room = world::scene::load(std::path::Path::new("docs/load/hall.toml")).unwrap();
    })
    .await;
    let cfg = LoadConfig {
        url: host.ws_url(),
        clients: 8,
        talkers: 2,
        actors: 1,
        duration: Duration::from_secs(3),
        warmup: Duration::from_millis(500),
        rate_hz: 3.0,
        spacing_m: 2.0,
        press_every: Duration::from_millis(700),
        ..LoadConfig::default()
    };
    let report = run(&cfg).await.expect("the run");
    let r = &report.host;
    println!("{}", report.summary());
    assert_eq!(r.joined, 8);
    assert_eq!(r.error_count, 0, "{:?}", r.errors);
    // Walkers change course three times a second; the test host's
    // heartbeat (0.1 s) sends more.
    assert!(r.updates_per_client_s > 2.5, "{}", r.updates_per_client_s);
    // Everyone is within 8 m of everyone: all hear every update.
    assert!(r.updates_received >= r.updates_sent * 6, "{r:?}");
    let (l, all) = (&r.relay_latency, &r.relay_latency_all);
    assert!(all.samples == r.updates_received && l.samples > 0 && l.samples <= all.samples);
    assert!(l.p50_ms > 0.0 && l.p99_ms >= l.p50_ms);
    // The walkers (all but the presenter) kept up with their paths, on
    // the load's threads, and the report says so.
    let threads = std::thread::available_parallelism().map_or(1, usize::from);
    assert_eq!((r.walkers, r.load_threads), (7, threads.min(8)));
    assert!(
        r.walker_changes_per_s > 1.0 && r.walker_updates_per_s >= r.walker_changes_per_s,
        "{r:?}"
    );
    assert!(r.warnings.is_empty(), "{:?}", r.warnings);
    // The whole machine over the window, the hypervisor's share with it.
    let m = r.machine.expect("the machine's figures (Linux)");
    let all = m.busy_percent + m.idle_percent + m.steal_percent;
    assert!(m.cores >= 1 && (all - 100.0).abs() < 1e-6, "{m:?}");
    assert!(r.load_wake_lag.samples > 0, "{:?}", r.load_wake_lag);
    assert!(r.voice.frames_sent >= 2 * 100, "{:?}", r.voice);
    assert!(r.voice.frames_received > 0, "{:?}", r.voice);
    assert!(r.voice.server_added_p99_ms.is_some());
    assert!(r.voice.mixer_ticks >= 100, "{:?}", r.voice);
    assert!(
        r.intents.sent >= 2 && r.intents.applied >= 1,
        "{:?}",
        r.intents
    );
    let p = r.server_process.as_ref().expect("the host's /proc figures");
    assert_eq!(p.pid, std::process::id());
    assert!(p.rss_mib > 1.0 && p.cpu_percent > 0.0, "{p:?}");
    assert!(r.bytes_up_per_client_s > 0.0 && r.bytes_down_per_client_s > r.bytes_up_per_client_s);
    assert!(report.floor.is_none() && report.p99_ratio.is_none());
}

#[actix_rt::test]
async fn participants_are_spread_over_every_host_given_and_their_figures_summed() {
    let (a, b) = (host().await, host().await);
    let cfg = LoadConfig {
        url: a.ws_url(),
        also: vec![b.ws_url()],
        clients: 6,
        talkers: 0,
        actors: 0,
        duration: Duration::from_secs(2),
        warmup: Duration::from_millis(300),
        spacing_m: 1.0,
        ..LoadConfig::default()
    };
    let report = run(&cfg).await.expect("the run");
    let r = &report.host;
    assert_eq!((r.joined, r.error_count), (6, 0), "{:?}", r.errors);
    // Three joined each (the hosts are not a cluster: each sees its own).
    for h in [&a, &b] {
        assert_eq!(h.stats().await.unwrap().joins, 3);
    }
    assert_eq!(r.per_host.len(), 2, "{r:?}");
    let sum: f64 = r.per_host.iter().map(|p| p.rss_mib).sum();
    let total = r.server_process.as_ref().expect("the summed figures");
    assert!(
        (total.rss_mib - sum).abs() < 1e-6,
        "{total:?} {:?}",
        r.per_host
    );
    assert!(
        r.url.contains(&a.ws_url()) && r.url.contains(&b.ws_url()),
        "{}",
        r.url
    );
    println!("{}", report.summary());
}

#[actix_rt::test]
async fn the_hosts_stats_endpoint_answers() {
    let host = host().await;
    let c = client(&host, "ada").await;
    let s = load::host_stats(&host.ws_url()).await.unwrap();
    assert_eq!((s.members, s.pid), (1, std::process::id()));
    assert!(s.usage.is_some());
    assert!(s.voice.ticks > 0 || s.voice.overruns == 0);
    // An idle mixer encodes at the downlink's own complexity.
    assert_eq!(
        (s.voice.encoder_complexity, s.voice.complexity_steps),
        (5, 0)
    );
    c.leave("done").await;
}

#[actix_rt::test]
async fn bad_settings_and_a_missing_host_are_refused_with_the_reason() {
    let too_many = LoadConfig {
        clients: 2,
        talkers: 3,
        ..LoadConfig::default()
    };
    let e = run(&too_many).await.unwrap_err().to_string();
    assert!(
        e.contains("--talkers (3)") && e.contains("--clients (2)"),
        "{e}"
    );
    let no_threads = LoadConfig {
        threads: 0,
        ..LoadConfig::default()
    };
    let e = run(&no_threads).await.unwrap_err().to_string();
    assert!(e.contains("--load-threads must be at least 1"), "{e}");
    let nobody = LoadConfig {
        url: "ws://127.0.0.1:9/ws".into(),
        clients: 2,
        ..LoadConfig::default()
    };
    let e = run(&nobody).await.unwrap_err().to_string();
    assert!(
        e.contains("nobody could join") && e.contains("cannot connect"),
        "{e}"
    );
}
