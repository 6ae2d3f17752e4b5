//! The load figures issue 8 asks for, as tests that run the documented
//! measurement (docs/load.md) and check its report. They need the release
//! build (`cargo build --release --features libopus --bin livingspace
//! --example floor`: the host a full room wants, docs/voice.md), take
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
        "host p99 {host} ms, floor p99 {floor} ms; the machine: {}",
        r["host"]["machine"]
    );
}

#[test]
#[ignore = "goal (issue 8): 200 clients, relay p99 within 2 x the floor's; met: on the quiet machine at main 94ffb2e (--features libopus) 1.00 (host p99 3.70 ms, floor 3.70 ms, load average 1.7-2.3); at b189ba6 1.64 and 1.06; left ignored as a timed load run that needs the release build (docs/load.md)"]
fn goal_200_clients_relay_p99_within_twice_the_floor() {
    p99_within_twice_the_floor(200, 3);
}

#[test]
#[ignore = "goal (issue 8): 1,000 clients, relay p99 within 2 x the floor's; met: on the quiet machine at main 94ffb2e (--features libopus) 0.50 (host 20.9 ms, floor 41.9 ms); 0.56 at b189ba6; left ignored as a timed load run that needs the release build (docs/load.md)"]
fn goal_1000_clients_relay_p99_within_twice_the_floor() {
    p99_within_twice_the_floor(1000, 1);
}

#[test]
#[ignore = "goal (issue 8): 200 clients with 8 talking, p99 under 10 ms, mixer overruns at most 1%, no errors; close: at main 94ffb2e built with --features libopus, met in ten of ten quiet 60 s host-and-load runs (p99 5.55-9.88 ms, overruns 0-0.70%, no errors) but missed in this test's one quiet run (p99 12.10 ms, 1.90%); three of five at fad5c70 (docs/load.md); left ignored as a timed load run that needs the release build"]
fn goal_200_clients_8_talking_p99_under_10_ms() {
    let r = measure(200, 8, 3, 60);
    let h = &r["host"];
    assert_eq!(f(h, &["error_count"]), 0.0, "{h}");
    // What the hypervisor took from the machine meanwhile, for a reader
    // of a failure (docs/load.md, "Stolen time").
    let machine = &h["machine"];
    let p99 = f(h, &["relay_latency", "p99_ms"]);
    assert!(p99 < 10.0, "relay p99 {p99} ms; the machine: {machine}");
    let overruns = f(h, &["voice", "mixer_overrun_percent"]);
    assert!(
        overruns <= 1.0,
        "{overruns}% of the mixer's ticks overran; the machine: {machine}"
    );
}
