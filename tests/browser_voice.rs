//! The page's voice in real Chromium (headless, its fake microphone), heard
//! by a native listener (`livingspace join --speaker none --report`) 2 m
//! away for 20 s: on `http://` straight from the host, and on `https://`
//! through a real TLS reverse proxy (Caddy, with its own CA) in front of
//! it, where the page's socket is `wss://`. The listener's report says how
//! many of its frames were concealed; the host's `/stats` and the page's
//! own counters say where any went missing.

mod common;

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use common::cdp::{Chrome, chromium};
use common::process::{Proc, start_host};
use serde_json::Value;

/// How long the listener listens, seconds.
const LISTEN_S: u64 = 20;

/// The measuring tests one at a time: two Chromiums with their hosts on
/// the same cores would measure each other.
static MEASURING: tokio::sync::Mutex<()> = tokio::sync::Mutex::const_new(());

/// Debian's Caddy, if installed (`.ci/run` installs it); `None` (and why,
/// on stderr) when it is not, unless `LIVINGSPACE_REQUIRE_DATA=1` says the
/// test must run.
fn caddy() -> Option<&'static str> {
    let found = ["/usr/bin/caddy", "/usr/local/bin/caddy"]
        .into_iter()
        .find(|p| Path::new(p).exists());
    if found.is_none() {
        assert!(
            std::env::var("LIVINGSPACE_REQUIRE_DATA").as_deref() != Ok("1"),
            "caddy is missing (LIVINGSPACE_REQUIRE_DATA=1): apt-get install caddy"
        );
        eprintln!("skipping: no caddy (apt-get install caddy)");
    }
    found
}

/// Caddy as a TLS reverse proxy on `https://localhost:PORT` in front of a
/// host, with a certificate from its internal CA; the same host under
/// the path prefix `/meet/` too. This is what `caddy
/// reverse-proxy --from https://localhost:PORT --to HOST --internal-certs`
/// runs, written as a Caddyfile so as to leave the machine alone: that
/// command installs its CA's root in the system's trust store (as root it
/// can) and takes port 80 for its HTTP-to-HTTPS redirects.
struct Caddy {
    child: Child,
    port: u16,
    _home: tempfile::TempDir,
}

impl Caddy {
    fn start(bin: &str, to: &str) -> Caddy {
        let home = tempfile::tempdir().unwrap();
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap()
            .port();
        let config = home.path().join("Caddyfile");
        std::fs::write(
            &config,
            format!(
                "{{\n\tadmin off\n\tskip_install_trust\n\tauto_https disable_redirects\n}}\n\
                 https://localhost:{port} {{\n\tbind 127.0.0.1\n\ttls internal\n\t\
                 handle_path /meet/* {{\n\t\treverse_proxy {to}\n\t}}\n\t\
                 handle {{\n\t\treverse_proxy {to}\n\t}}\n}}\n"
            ),
        )
        .unwrap();
        let log = std::fs::File::create(home.path().join("caddy.log")).unwrap();
        let child = Command::new(bin)
            .args(["run", "--adapter", "caddyfile", "--config"])
            .arg(&config)
            // Its certificates, CA and autosaved config under the test's
            // own folder.
            .env("HOME", home.path())
            .env("XDG_DATA_HOME", home.path().join("data"))
            .env("XDG_CONFIG_HOME", home.path().join("config"))
            .stdout(Stdio::null())
            .stderr(log)
            .spawn()
            .expect("caddy runs");
        let c = Caddy {
            child,
            port,
            _home: home,
        };
        let deadline = std::time::Instant::now() + Duration::from_secs(20);
        while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
            assert!(
                std::time::Instant::now() < deadline,
                "caddy did not listen on {port} within 20 s: {}",
                c.log()
            );
            std::thread::sleep(Duration::from_millis(100));
        }
        c
    }

    fn log(&self) -> String {
        std::fs::read_to_string(self._home.path().join("caddy.log")).unwrap_or_default()
    }
}

impl Drop for Caddy {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// What one run measured.
struct Heard {
    /// The listener's frames of the host's mix: received and concealed.
    received: u64,
    concealed: u64,
    report: Value,
}

/// A page opened at `page_url` (the host at `ws_url`, maybe behind a
/// proxy) joins and talks; a native listener 2 m from it listens for
/// [`LISTEN_S`] s. Returns what the listener heard, having printed the
/// page's, the host's and the listener's figures.
async fn page_talker_heard(
    chrome: &str,
    ws_url: &str,
    page_url: &str,
    switches: &[&str],
    label: &str,
) -> Heard {
    let mut page = Chrome::open_with(chrome, &format!("{page_url}?name=Talker"), switches).await;
    // The socket follows the page: wss:// on an https page, the page's
    // path prefix kept.
    let socket = page
        .eval("import('./net.js').then(m => [m.socketUrl(location.href), m.socketUrl('https://h.example/prefix/?name=x')])")
        .await;
    let scheme = if page_url.starts_with("https:") {
        "wss:"
    } else {
        "ws:"
    };
    assert!(
        socket[0].as_str().unwrap().starts_with(scheme),
        "{label}: the page's socket {socket}"
    );
    assert_eq!(socket[1], "wss://h.example/prefix/ws", "{label}");
    page.wait_for(
        "(v => v.error || v.sent > 25)(window.livingspace.voice)",
        "the page joined and talking",
        30,
    )
    .await;
    assert_eq!(
        page.eval("window.livingspace.voice.error").await,
        Value::Null,
        "{label}"
    );
    let me = page.eval("window.livingspace.me()").await;
    let at = page
        .wait_for(
            "(() => { const a = window.livingspace.avatars().find(a => a.id === window.livingspace.me()); return a ? a.root : null; })()",
            "the page's own avatar",
            10,
        )
        .await;
    let (x, z) = (at[0].as_f64().unwrap() + 2.0, at[2].as_f64().unwrap());
    let r = listen(ws_url, x, z, label);
    let v = &r["voice"];
    // The host's view of the page's stream, and the page's own counters.
    let stats = page.eval("fetch('stats').then(r => r.json())").await;
    let stream = &stats["voice"]["streams"][me.to_string()];
    let own = page
        .eval("(v => ({ sent: v.sent, silent: v.silent, unmatched: v.unmatched, restamped: v.restamped, clock: v.clock, timing: v.timing }))(window.livingspace.voice)")
        .await;
    let errors = page.console_errors().to_vec();
    assert!(errors.is_empty(), "{label}: the console: {errors:#?}");
    let (received, concealed) = (
        v["frames_received"].as_u64().unwrap(),
        v["frames_concealed"].as_u64().unwrap(),
    );
    println!(
        "{label}: the listener 2 m away, {LISTEN_S} s: {concealed} of {received} frames concealed ({:.2}%), played {}, fec {}, late {}, jitter {:.2} ms, depth {}",
        100.0 * concealed as f64 / received.max(1) as f64,
        v["frames_played"],
        v["frames_fec"],
        v["frames_late"],
        v["jitter_ms"].as_f64().unwrap_or(0.0),
        v["jitter_depth"],
    );
    println!("{label}: the host's stream of the page: {stream}");
    println!("{label}: the page: {own}");
    // The page is what the listener heard.
    let speakers = v["speakers"].as_array().unwrap();
    assert!(
        speakers.iter().any(|s| s["id"] == me),
        "{label}: the listener heard {speakers:?}, not the page ({me})"
    );
    Heard {
        received,
        concealed,
        report: r,
    }
}

/// For comparison, on the same machine at the same time: a native talker
/// (`join --mic sine:330`) where the page stood, heard by the same
/// listener. Prints the listener's and the host's figures.
/// A native listener at (`x`, `z`) for [`LISTEN_S`] s: its report.
fn listen(ws_url: &str, x: f64, z: f64, label: &str) -> Value {
    let dir = tempfile::tempdir().unwrap();
    let report = dir.path().join("listener.json");
    let listener = Proc::spawn(&[
        "join",
        ws_url,
        "--name",
        "Listener",
        &format!("--start={x:.2},{z:.2}"),
        "--duration",
        &LISTEN_S.to_string(),
        "--speaker",
        "none",
        "--report",
        report.to_str().unwrap(),
    ]);
    listener.line_with("joined", 20);
    let (status, err) = listener.wait(LISTEN_S + 30);
    assert!(status.success(), "{label}: the listener failed: {err}");
    serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap()
}

async fn native_talker_heard(ws_url: &str) {
    let talker = Proc::spawn(&[
        "join",
        ws_url,
        "--name",
        "Native",
        "--duration",
        &(LISTEN_S + 15).to_string(),
        "--mic",
        "sine:330",
    ]);
    talker.line_with("joined", 20);
    let r = listen(ws_url, 2.0, 0.0, "native");
    let v = &r["voice"];
    let native = r["peers"]
        .as_array()
        .unwrap()
        .iter()
        .find(|p| p["name"] == "Native")
        .and_then(|p| p["id"].as_u64())
        .expect("the listener saw the native talker");
    let stats = load::host_stats(ws_url).await.expect("GET /stats").voice;
    println!(
        "native (for comparison): the listener 2 m away, {LISTEN_S} s: {} of {} frames concealed, late {}, jitter {:.2} ms, depth {}",
        v["frames_concealed"],
        v["frames_received"],
        v["frames_late"],
        v["jitter_ms"].as_f64().unwrap_or(0.0),
        v["jitter_depth"],
    );
    println!(
        "native (for comparison): the host's stream of the talker: {}",
        serde_json::to_string(&stats.streams.get(&native)).unwrap()
    );
}

/// At most 1% of the listener's frames concealed, over 20 s of frames at
/// least.
fn assert_whole(h: &Heard, label: &str) {
    let frames = LISTEN_S * 50;
    assert!(
        h.received >= frames * 9 / 10,
        "{label}: the listener received {} frames in {LISTEN_S} s: {}",
        h.received,
        h.report["voice"]
    );
    assert!(
        h.concealed * 100 <= h.received,
        "{label}: {} of {} frames concealed (more than 1%): {}",
        h.concealed,
        h.received,
        h.report["voice"]
    );
}

#[actix_rt::test]
async fn a_page_talker_is_heard_whole_on_http() {
    let _alone = common::cdp::ONE_BROWSER.lock().await;
    let Some(chrome) = chromium() else { return };
    let _alone = MEASURING.lock().await;
    let (_host, ws_url) = start_host(&["--heartbeat", "1"]);
    let http = ws_url.replace("ws://", "http://").replace("/ws", "/");
    let h = page_talker_heard(chrome, &ws_url, &http, &[], "http").await;
    // (The page has gone: it talks no more.)
    native_talker_heard(&ws_url).await;
    assert_whole(&h, "http");
}

#[actix_rt::test]
async fn a_page_behind_a_tls_proxy_talks_over_wss_and_is_heard_whole() {
    let _alone = common::cdp::ONE_BROWSER.lock().await;
    let Some(chrome) = chromium() else { return };
    let Some(caddy) = caddy() else { return };
    let _alone = MEASURING.lock().await;
    let (_host, ws_url) = start_host(&["--heartbeat", "1"]);
    let to = ws_url
        .trim_start_matches("ws://")
        .trim_end_matches("/ws")
        .to_string();
    let proxy = Caddy::start(caddy, &to);
    let https = format!("https://localhost:{}/", proxy.port);
    // The test's CA is no CA Chromium knows.
    let h = page_talker_heard(
        chrome,
        &ws_url,
        &https,
        &["--ignore-certificate-errors"],
        "https through caddy",
    )
    .await;
    assert_whole(&h, "https through caddy");

    // Under a path prefix the page loads and connects beside itself.
    let mut page = Chrome::open_with(
        chrome,
        &format!("https://localhost:{}/meet/?name=Prefixed", proxy.port),
        &["--ignore-certificate-errors"],
    )
    .await;
    page.wait_for(
        "window.livingspace && window.livingspace.joined",
        "the page under /meet/ to join",
        30,
    )
    .await;
    let socket = page
        .eval("import('./net.js').then(m => m.socketUrl(location.href))")
        .await;
    assert_eq!(
        socket,
        Value::String(format!("wss://localhost:{}/meet/ws", proxy.port))
    );
    let errors = page.console_errors().to_vec();
    assert!(errors.is_empty(), "under /meet/: the console: {errors:#?}");
}

/// A page on plain `http://` from a name other than localhost (as from
/// another machine) is no secure page, where browsers give no voice: it
/// still joins, and its voice line says that voice needs `https://`.
#[actix_rt::test]
async fn a_page_on_plain_http_from_afar_says_the_microphone_needs_https() {
    let _alone = common::cdp::ONE_BROWSER.lock().await;
    let Some(chrome) = chromium() else { return };
    let (_host, ws_url) = start_host(&[]);
    let port = ws_url
        .trim_start_matches("ws://127.0.0.1:")
        .trim_end_matches("/ws")
        .to_string();
    // The name leads to this machine, but Chromium cannot know it is local.
    let mut page = Chrome::open_with(
        chrome,
        &format!("http://meet.test:{port}/?name=Far"),
        &["--host-resolver-rules=MAP meet.test 127.0.0.1"],
    )
    .await;
    let line = page
        .wait_for(
            "(t => t.includes('secure') && t)(document.getElementById('voice').textContent)",
            "the voice line to say why there is no voice",
            30,
        )
        .await;
    assert!(
        line.as_str()
            .unwrap()
            .contains("only to a secure page: open this one at https://"),
        "{line}"
    );
    assert_eq!(
        page.eval("window.isSecureContext").await,
        Value::Bool(false)
    );
    assert_eq!(
        page.eval("window.livingspace.joined").await,
        Value::Bool(true)
    );
}
