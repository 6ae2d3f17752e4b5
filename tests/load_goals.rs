//! The load figures issue 8 asks for, as tests that run the documented
//! measurement (docs/load.md) and check its report. They need the release
//! build (`cargo build --release --bin livingspace --example floor`), take
//! minutes, and were not shown to hold on the shared 2-core machine they
//! were measured on (docs/load.md says why), so they are ignored; run them
//! on a quiet machine with `cargo test --test load_goals -- --ignored
//! --test-threads 1`.

use std::process::Command;

use serde_json::Value;

/// Runs `docs/load/run.sh` and reads its JSON report.
fn measure(clients: u32, talkers: u32, rate: u32, secs: u32) -> Value {
    let report = std::env::temp_dir().join(format!("load-goal-{clients}-{talkers}.json"));
    let target = std::env::var("CARGO_TARGET_DIR").unwrap_or_else(|_| "target".into());
    let status = Command::new("docs/load/run.sh")
        .args([clients, talkers, rate, secs].map(|n| n.to_string()))
        .arg(&report)
        .env("CARGO_TARGET_DIR", target)
        .status()
        .expect("docs/load/run.sh runs (build the release binaries first)");
    assert!(status.success(), "the measurement failed: {status}");
    serde_json::from_str(&std::fs::read_to_string(&report).expect("the report")).unwrap()
}

fn f(v: &Value, path: &[&str]) -> f64 {
    path.iter()
        .fold(v, |v, k| &v[*k])
        .as_f64()
        .unwrap_or_else(|| panic!("{path:?} in {v}"))
}

fn p99_within_twice_the_floor(clients: u32, rate: u32) {
    let r = measure(clients, 0, rate, 60);
    let (host, floor) = (
        f(&r, &["host", "relay_latency", "p99_ms"]),
        f(&r, &["floor", "relay_latency", "p99_ms"]),
    );
    assert_eq!(f(&r, &["host", "error_count"]), 0.0, "{r}");
    assert!(
        host <= 2.0 * floor,
        "host p99 {host} ms, floor p99 {floor} ms"
    );
}

#[test]
#[ignore = "goal (issue 8): 200 clients, relay p99 within 2 x the floor's; needs the release build and a quiet machine; at the edge on the quiet machine before the far band was spread (main 23b41be: 2.06, 1.89, 1.22); after it within 2 in all eight runs: 1.03, 0.89, 1.12 at main 066674e (load average 2.9-5.5; host p99 5.1-5.9 ms), 0.87-1.73 in five on a busy machine; left ignored as a timed load run for the quiet re-measure; the 390 ms state was the load's, fixed (docs/load.md)"]
fn goal_200_clients_relay_p99_within_twice_the_floor() {
    p99_within_twice_the_floor(200, 3);
}

#[test]
#[ignore = "goal (issue 8): 1,000 clients, relay p99 within 2 x the floor's; needs the release build and a quiet machine; met in one quiet run at main 23b41be: 0.82 (host 70.4 ms, floor 86.2 ms; was 2.00); at main 066674e 0.13 (host 54.3 ms; the floor's 410 ms mostly the load's own lag); left ignored as a timed load run (docs/load.md)"]
fn goal_1000_clients_relay_p99_within_twice_the_floor() {
    p99_within_twice_the_floor(1000, 1);
}

#[test]
#[ignore = "goal (issue 8): 200 clients with 8 talking, p99 under 10 ms, mixer overruns at most 1%, no errors; not met: on a quiet machine at main 23b41be p99 16.2 ms, 94.5% of mixer ticks overran, server-added p99 210 ms; at main 066674e p99 18.7 ms, 93.9% overran, server-added p99 207 ms (the mixer alone fits 20 ms on two cores; beside the relay and the load it does not; the mixer at nice 10 gave the relay 12.5-18.7 ms and the mixer 97.5% overruns; docs/load.md); at main 8bf2a05 (the panner 2.1-2.4x cheaper, ticks when the frames are in, the encoder complexity stepped down under load) on the busy machine (load average 4-6, the host given 69% of a core) 81.5% overran, tick median 19.6 ms, relay p99 72.5 ms, no errors (docs/voice.md)"]
fn goal_200_clients_8_talking_p99_under_10_ms() {
    let r = measure(200, 8, 3, 60);
    let h = &r["host"];
    assert_eq!(f(h, &["error_count"]), 0.0, "{h}");
    let p99 = f(h, &["relay_latency", "p99_ms"]);
    assert!(p99 < 10.0, "relay p99 {p99} ms");
    let overruns = f(h, &["voice", "mixer_overrun_percent"]);
    assert!(overruns <= 1.0, "{overruns}% of the mixer's ticks overran");
}
