//! The host seen by a monitoring stack: `GET /metrics` passes Prometheus's
//! own linter (`promtool check metrics`), a real Prometheus server scraping
//! it every second reads the same members and voice counts as `/stats`,
//! and `/healthz` and `/readyz` answer as load balancers expect.
//! Prometheus (Debian package `prometheus`) is started by the test; without
//! it the test says so and skips, unless LIVINGSPACE_REQUIRE_DATA=1.

mod common;

use std::io::Write;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use common::process::{Proc, http, start_host};
use serde_json::Value;

/// `GET path` from the host at `addr`: the status and the body as text.
fn get(addr: &str, path: &str) -> (u16, String) {
    let (status, body) = http("GET", addr, path, None);
    (status, String::from_utf8_lossy(&body).into_owned())
}

fn addr_of(ws_url: &str) -> String {
    ws_url
        .trim_start_matches("ws://")
        .trim_end_matches("/ws")
        .to_string()
}

fn tool(name: &str) -> Option<String> {
    for dir in ["/usr/bin", "/usr/local/bin", "/usr/sbin"] {
        let p = format!("{dir}/{name}");
        if std::path::Path::new(&p).exists() {
            return Some(p);
        }
    }
    let required = std::env::var("LIVINGSPACE_REQUIRE_DATA").is_ok_and(|v| v == "1");
    assert!(
        !required,
        "{name} is not installed (Debian package prometheus); LIVINGSPACE_REQUIRE_DATA=1 needs it"
    );
    eprintln!("skipped: {name} is not installed (apt-get install prometheus)");
    None
}

/// The value of a metric line `name` (exact, labels included) in an
/// exposition.
fn sample(text: &str, name: &str) -> Option<f64> {
    text.lines()
        .find_map(|l| l.strip_prefix(name)?.strip_prefix(' ')?.parse().ok())
}

#[test]
fn health_and_readiness_answer_and_metrics_pass_promtool() {
    let (_host, url) = start_host(&[]);
    let addr = addr_of(&url);
    assert_eq!(get(&addr, "/healthz"), (200, "ok\n".to_string()));
    assert_eq!(get(&addr, "/readyz"), (200, "ready\n".to_string()));
    let (status, text) = get(&addr, "/metrics");
    assert_eq!(status, 200);
    assert_eq!(sample(&text, "livingspace_members"), Some(0.0), "{text}");
    let Some(promtool) = tool("promtool") else {
        return;
    };
    let mut check = Command::new(promtool)
        .args(["check", "metrics"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    check
        .stdin
        .take()
        .unwrap()
        .write_all(text.as_bytes())
        .unwrap();
    let out = check.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "promtool check metrics failed:\n{}{}\n{text}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Asks Prometheus's HTTP API for `query`'s single value, if it has one.
fn query(prom: &str, query: &str) -> Option<f64> {
    let q: String = query
        .bytes()
        .map(|b| match b {
            b'a'..=b'z' | b'A'..=b'Z' | b'0'..=b'9' | b'_' => (b as char).to_string(),
            _ => format!("%{b:02X}"),
        })
        .collect();
    let (status, body) = get(prom, &format!("/api/v1/query?query={q}"));
    if status != 200 {
        return None;
    }
    let v: Value = serde_json::from_str(&body).ok()?;
    v["data"]["result"][0]["value"][1].as_str()?.parse().ok()
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

#[test]
fn prometheus_scraping_the_host_reads_what_stats_says() {
    let Some(prometheus) = tool("prometheus") else {
        return;
    };
    let (_host, url) = start_host(&[]);
    let addr = addr_of(&url);
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("prometheus.yml");
    std::fs::write(
        &config,
        format!(
            "global:\n  scrape_interval: 1s\nscrape_configs:\n  - job_name: livingspace\n    static_configs:\n      - targets: ['{addr}']\n"
        ),
    )
    .unwrap();
    let prom = format!("127.0.0.1:{}", free_port());
    let mut server = Command::new(prometheus)
        .arg(format!("--config.file={}", config.display()))
        .arg(format!(
            "--storage.tsdb.path={}",
            dir.path().join("data").display()
        ))
        .arg(format!("--web.listen-address={prom}"))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    struct Kill(std::process::Child);
    impl Drop for Kill {
        fn drop(&mut self) {
            let _ = self.0.kill();
        }
    }
    let _ = &mut server;
    let _server = Kill(server);
    // Three members, two of them talking for 6 s.
    let join = |name: &str, mic: bool| {
        let mut args = vec!["join", &url, "--name", name, "--duration", "8"];
        if mic {
            args.extend_from_slice(&["--mic", "sine:440"]);
        }
        Proc::spawn(&args)
    };
    let members = [join("ann", true), join("bob", true), join("cy", false)];
    // While they are there, Prometheus reads 3 members, as /stats does.
    let t0 = Instant::now();
    loop {
        let stats: Value = serde_json::from_str(&get(&addr, "/stats").1).unwrap();
        let scraped = query(&prom, "livingspace_members");
        assert!(
            t0.elapsed() < Duration::from_secs(30),
            "Prometheus never read 3 members: /stats says {}, Prometheus {scraped:?}",
            stats["members"]
        );
        if stats["members"] == 3 && scraped == Some(3.0) {
            break;
        }
        std::thread::sleep(Duration::from_millis(250));
    }
    for m in members {
        let (ok, out) = m.wait(30);
        assert!(ok.success(), "a member failed: {out}");
    }
    // Once everyone has left the counts stand still: the scraped ones are
    // /stats's, and the latency histogram (every packet, fewer than the
    // 3000 /stats keeps) puts /stats's p99 in the bucket it reports.
    let stats: Value = serde_json::from_str(&get(&addr, "/stats").1).unwrap();
    let frames_in = stats["voice"]["frames_in"].as_f64().unwrap();
    assert!(frames_in > 300.0, "only {frames_in} frames heard");
    let t0 = Instant::now();
    loop {
        assert!(
            t0.elapsed() < Duration::from_secs(20),
            "Prometheus never read {frames_in} frames in"
        );
        if query(&prom, "livingspace_voice_frames_in_total") == Some(frames_in)
            && query(&prom, "livingspace_members") == Some(0.0)
        {
            break;
        }
        std::thread::sleep(Duration::from_millis(250));
    }
    let count = query(&prom, "livingspace_voice_server_latency_seconds_count").unwrap();
    assert!(count > 300.0 && count < 3000.0, "{count} latencies counted");
    let p99_s = stats["voice"]["latency_p99_us"].as_f64().unwrap() / 1e6;
    let (_, text) = get(&addr, "/metrics");
    // (upper bound, as written; count)
    let buckets: Vec<(f64, &str, f64)> = text
        .lines()
        .filter_map(|l| {
            let rest = l.strip_prefix("livingspace_voice_server_latency_seconds_bucket{le=\"")?;
            let (le, n) = rest.split_once("\"} ")?;
            Some((le.parse().unwrap_or(f64::INFINITY), le, n.parse().ok()?))
        })
        .collect();
    let &(le, le_text, inside) = buckets.iter().find(|b| b.0 >= p99_s).unwrap();
    let scraped = query(
        &prom,
        &format!("livingspace_voice_server_latency_seconds_bucket{{le=\"{le_text}\"}}"),
    );
    assert_eq!(scraped, Some(inside), "the bucket le={le} as scraped");
    assert!(
        inside >= 0.99 * count,
        "/stats p99 {p99_s} s, but only {inside} of {count} latencies are within {le} s"
    );
    if let Some(below) = buckets.iter().rev().find(|b| b.0 < le) {
        assert!(
            below.2 <= 0.99 * count + 1.0,
            "/stats p99 {p99_s} s, but {} of {count} are within {} s already",
            below.2,
            below.1
        );
    }
    println!(
        "members 3 → 0, frames in {frames_in}, {count} latencies, /stats p99 {:.1} ms in the le={le} bucket",
        p99_s * 1000.0
    );
}
