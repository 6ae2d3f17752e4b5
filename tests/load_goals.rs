//! The load figures issue 8 asks for, as tests that run the documented
//! measurement (docs/load.md) and check its report. They need the release
//! build (`cargo build --release --features libopus --bin livingspace
//! --example floor`: the host a full room wants, docs/voice.md), take
//! minutes, and hold only on a machine whose cores are its own (docs/load.md:
//! other engineers' builds, or the hypervisor's stolen time, which the
//! report gives, make them miss), so they are ignored; run them on a quiet
//! machine with `cargo test --test load_goals -- --ignored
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
#[ignore = "goal (issue 8): 200 clients, relay p99 within 2 x the floor's; met: on the quiet machine at main 77aedae (--features libopus) 0.25 (host p99 2.47 ms, floor 9.88 ms); 1.00 at 94ffb2e; left ignored as a timed load run that needs the release build (docs/load.md)"]
fn goal_200_clients_relay_p99_within_twice_the_floor() {
    p99_within_twice_the_floor(200, 3);
}

#[test]
#[ignore = "goal (issue 8): 1,000 clients, relay p99 within 2 x the floor's; met: on the quiet machine at main 77aedae (--features libopus) 0.24 (host 11.75 ms, floor 48.4 ms); 0.50 at 94ffb2e; left ignored as a timed load run that needs the release build (docs/load.md)"]
fn goal_1000_clients_relay_p99_within_twice_the_floor() {
    p99_within_twice_the_floor(1000, 1);
}

#[test]
#[ignore = "goal (issue 8): 200 clients with 8 talking, p99 under 10 ms, mixer overruns at most 1%, no errors; met: at main 77aedae built with --features libopus, in seven of seven runs of this test on the quiet machine (p99 5.09-6.05 ms, overruns 0-0.13%, no errors, 0.2-1.5% of the machine stolen); runs with 6.6-19.5% stolen by the hypervisor miss, as every build's do (docs/load.md, \"Stolen time\"); left ignored as a timed load run that needs the release build"]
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
