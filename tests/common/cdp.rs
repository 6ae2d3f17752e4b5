//! Headless Chromium driven over the Chrome DevTools Protocol, on its own
//! WebSocket with tokio-tungstenite (already ours): no chromedriver, no
//! WebDriver crate. Enough of the protocol for the browser tests: open a
//! page, evaluate script, press keys, click and drag, screenshots, and the
//! console's errors.

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use futures_util::{SinkExt, StreamExt};
use serde_json::{Value, json};
use tokio_tungstenite::tungstenite::Message;

type Ws =
    tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

/// One browser at a time, within a test binary: each drives a Chromium
/// rendering in software and timing its audio, and two side by side on
/// this 2-core machine measure each other's load rather than the page.
pub static ONE_BROWSER: tokio::sync::Mutex<()> = tokio::sync::Mutex::const_new(());

/// Debian's Chromium, if installed (`.ci/run` installs it); `None` (and
/// why, on stderr) when it is not, unless `LIVINGSPACE_REQUIRE_BROWSER=1`
/// says the test must run.
pub fn chromium() -> Option<&'static str> {
    let found = ["/usr/bin/chromium", "/usr/bin/chromium-browser"]
        .into_iter()
        .find(|p| Path::new(p).exists());
    if found.is_none() {
        assert!(
            std::env::var("LIVINGSPACE_REQUIRE_BROWSER").as_deref() != Ok("1"),
            "chromium is missing (LIVINGSPACE_REQUIRE_BROWSER=1): apt-get install chromium"
        );
        eprintln!("skipping: no chromium (apt-get install chromium)");
    }
    found
}

pub struct Chrome {
    child: Child,
    ws: Ws,
    session: String,
    next_id: u64,
    /// Console errors and uncaught exceptions, as text.
    errors: Vec<String>,
    _profile: tempfile::TempDir,
}

impl Chrome {
    /// Starts `chrome` headless with a fake microphone (that needs no
    /// permission prompt) and opens `url` in a 1280×800 page.
    pub async fn open(chrome: &str, url: &str) -> Chrome {
        Self::open_with(chrome, url, &[]).await
    }

    /// As [`Chrome::open`], with more command-line switches
    /// (`--ignore-certificate-errors` for a test's own CA, `--disable-webgl`).
    pub async fn open_with(chrome: &str, url: &str, switches: &[&str]) -> Chrome {
        let profile = tempfile::tempdir().unwrap();
        let mut child = Command::new(chrome)
            .args(switches)
            .args([
                "--headless=new",
                "--no-sandbox",
                "--use-angle=swiftshader",
                "--enable-unsafe-swiftshader",
                // This machine has no network: without these Chromium keeps
                // knocking on closed doors at start.
                "--disable-background-networking",
                "--disable-component-update",
                "--disable-sync",
                "--no-first-run",
                "--use-fake-ui-for-media-stream",
                "--use-fake-device-for-media-stream",
                "--autoplay-policy=no-user-gesture-required",
                "--window-size=1280,800",
                "--remote-debugging-port=0",
                &format!("--user-data-dir={}", profile.path().display()),
                "about:blank",
            ])
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("chromium starts");
        // Chromium names its DevTools endpoint on stderr.
        let (tx, rx) = std::sync::mpsc::channel();
        let err = child.stderr.take().unwrap();
        std::thread::spawn(move || {
            for line in BufReader::new(err).lines().map_while(Result::ok) {
                if let Some(at) = line.find("ws://") {
                    let _ = tx.send(line[at..].trim().to_string());
                }
            }
        });
        let endpoint = rx
            .recv_timeout(Duration::from_secs(30))
            .expect("chromium prints its DevTools endpoint within 30 s");
        let (ws, _) = tokio_tungstenite::connect_async(endpoint.as_str())
            .await
            .expect("the DevTools endpoint accepts a connection");
        let mut c = Chrome {
            child,
            ws,
            session: String::new(),
            next_id: 0,
            errors: Vec::new(),
            _profile: profile,
        };
        let target = c
            .call_browser("Target.createTarget", json!({ "url": "about:blank" }))
            .await;
        let target = target["targetId"].as_str().unwrap().to_string();
        let attached = c
            .call_browser(
                "Target.attachToTarget",
                json!({ "targetId": target, "flatten": true }),
            )
            .await;
        c.session = attached["sessionId"].as_str().unwrap().to_string();
        for m in ["Runtime.enable", "Log.enable", "Page.enable"] {
            c.call(m, json!({})).await;
        }
        c.call(
            "Emulation.setFocusEmulationEnabled",
            json!({ "enabled": true }),
        )
        .await;
        c.call(
            "Emulation.setDeviceMetricsOverride",
            json!({ "width": 1280, "height": 800, "deviceScaleFactor": 1, "mobile": false }),
        )
        .await;
        c.navigate(url).await;
        c
    }

    /// Opens `url` in the page and waits for it to load.
    pub async fn navigate(&mut self, url: &str) {
        self.call("Page.navigate", json!({ "url": url })).await;
        // Script evaluated before the load may run in the old document, or
        // be lost with it.
        self.wait_event("Page.loadEventFired").await;
    }

    /// Reads events until one named `method` arrives.
    async fn wait_event(&mut self, method: &str) {
        loop {
            let v = self.next_message(method).await;
            if v["method"] == method {
                return;
            }
            self.event(&v);
        }
    }

    /// The next message from DevTools (an answer or an event), while
    /// waiting for `what`.
    async fn next_message(&mut self, what: &str) -> Value {
        let next = tokio::time::timeout(Duration::from_secs(60), self.ws.next())
            .await
            .unwrap_or_else(|_| panic!("nothing from DevTools within 60 s, waiting for {what}"));
        let Some(Ok(Message::Text(t))) = next else {
            panic!("the DevTools connection ended waiting for {what}: {next:?}");
        };
        serde_json::from_str(t.as_str()).expect("DevTools sends JSON")
    }

    async fn call_browser(&mut self, method: &str, params: Value) -> Value {
        self.send(None, method, params).await
    }

    /// A command to the page; its result (panics on a protocol error).
    pub async fn call(&mut self, method: &str, params: Value) -> Value {
        let session = self.session.clone();
        self.send(Some(session), method, params).await
    }

    async fn send(&mut self, session: Option<String>, method: &str, params: Value) -> Value {
        self.next_id += 1;
        let id = self.next_id;
        let mut msg = json!({ "id": id, "method": method, "params": params });
        if let Some(s) = session {
            msg["sessionId"] = json!(s);
        }
        self.ws
            .send(Message::Text(msg.to_string().into()))
            .await
            .unwrap();
        loop {
            let v = self.next_message(method).await;
            if v["id"].as_u64() == Some(id) {
                assert!(v.get("error").is_none(), "{method}: {}", v["error"]);
                return v["result"].clone();
            }
            self.event(&v);
        }
    }

    /// Keeps what the console says in error.
    fn event(&mut self, v: &Value) {
        let p = &v["params"];
        match v["method"].as_str() {
            Some("Runtime.consoleAPICalled") if p["type"] == "error" => {
                self.errors.push(format!("console.error: {}", p["args"]));
            }
            Some("Runtime.exceptionThrown") => {
                self.errors
                    .push(format!("uncaught: {}", p["exceptionDetails"]));
            }
            Some("Log.entryAdded") if p["entry"]["level"] == "error" => {
                self.errors.push(format!("log: {}", p["entry"]["text"]));
            }
            _ => {}
        }
    }

    /// Errors the console has shown so far.
    pub fn console_errors(&self) -> &[String] {
        &self.errors
    }

    /// Evaluates `expr` in the page (awaiting a promise) and returns its
    /// value; panics with the exception when it throws.
    pub async fn eval(&mut self, expr: &str) -> Value {
        let r = self
            .call(
                "Runtime.evaluate",
                json!({ "expression": expr, "awaitPromise": true, "returnByValue": true }),
            )
            .await;
        assert!(
            r.get("exceptionDetails").is_none(),
            "{expr} threw: {}",
            r["exceptionDetails"]
        );
        r["result"]["value"].clone()
    }

    /// Polls `expr` until it is truthy (as JavaScript has it: not null,
    /// false, 0 or ""), an empty list counting as false too
    /// (its value), or panics naming `what`.
    pub async fn wait_for(&mut self, expr: &str, what: &str, secs: u64) -> Value {
        let deadline = std::time::Instant::now() + Duration::from_secs(secs);
        loop {
            let v = self.eval(expr).await;
            if !(v.is_null()
                || v == json!(false)
                || v == json!(0)
                || v == json!("")
                || v == json!([]))
            {
                return v;
            }
            assert!(
                std::time::Instant::now() < deadline,
                "timed out after {secs} s waiting for {what} ({expr})"
            );
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
    }

    /// Presses or releases a key, by its DOM code (`KeyW`, `ArrowUp`).
    pub async fn key(&mut self, code: &str, down: bool) {
        let (key, vk) = match code {
            c if c.starts_with("Key") && c.len() == 4 => {
                let ch = c.as_bytes()[3];
                (
                    ((ch as char).to_ascii_lowercase()).to_string(),
                    u32::from(ch),
                )
            }
            "ArrowUp" => ("ArrowUp".into(), 38),
            "ArrowDown" => ("ArrowDown".into(), 40),
            "ArrowLeft" => ("ArrowLeft".into(), 37),
            "ArrowRight" => ("ArrowRight".into(), 39),
            other => (other.to_string(), 0),
        };
        self.call(
            "Input.dispatchKeyEvent",
            json!({
                "type": if down { "keyDown" } else { "keyUp" },
                "code": code, "key": key, "windowsVirtualKeyCode": vk,
            }),
        )
        .await;
    }

    async fn mouse(&mut self, kind: &str, x: f64, y: f64) {
        self.call(
            "Input.dispatchMouseEvent",
            json!({ "type": kind, "x": x, "y": y, "button": "left", "buttons": if kind == "mouseReleased" { 0 } else { 1 }, "clickCount": 1 }),
        )
        .await;
    }

    /// A left click at a CSS pixel.
    pub async fn click(&mut self, x: f64, y: f64) {
        self.mouse("mouseMoved", x, y).await;
        self.mouse("mousePressed", x, y).await;
        self.mouse("mouseReleased", x, y).await;
    }

    /// A left-button drag through `points` (CSS pixels).
    pub async fn drag(&mut self, points: &[(f64, f64)]) {
        let (&(x0, y0), rest) = points.split_first().expect("a drag has points");
        self.mouse("mouseMoved", x0, y0).await;
        self.mouse("mousePressed", x0, y0).await;
        let mut last = (x0, y0);
        for &(x, y) in rest {
            self.mouse("mouseMoved", x, y).await;
            tokio::time::sleep(Duration::from_millis(15)).await;
            last = (x, y);
        }
        self.mouse("mouseReleased", last.0, last.1).await;
    }

    /// Saves a PNG of the page.
    pub async fn screenshot(&mut self, path: &Path) {
        let r = self
            .call("Page.captureScreenshot", json!({ "format": "png" }))
            .await;
        let png = base64_decode(r["data"].as_str().expect("screenshot data"));
        assert!(png.starts_with(b"\x89PNG"), "not a PNG");
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).unwrap();
        }
        std::fs::write(path, png).unwrap();
    }
}

impl Drop for Chrome {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Standard base64 (RFC 4648 §4), as DevTools sends screenshots.
pub fn base64_decode(s: &str) -> Vec<u8> {
    let value = |c: u8| match c {
        b'A'..=b'Z' => Some(c - b'A'),
        b'a'..=b'z' => Some(c - b'a' + 26),
        b'0'..=b'9' => Some(c - b'0' + 52),
        b'+' => Some(62),
        b'/' => Some(63),
        _ => None,
    };
    let mut out = Vec::with_capacity(s.len() * 3 / 4);
    let (mut acc, mut bits) = (0u32, 0);
    for v in s.bytes().filter_map(value) {
        acc = (acc << 6) | u32::from(v);
        bits += 6;
        if bits >= 8 {
            bits -= 8;
            out.push((acc >> bits) as u8);
        }
    }
    out
}

/// Where the tests put screenshots: `screenshots/` in the target folder.
pub fn screenshot_dir() -> std::path::PathBuf {
    let target = std::env::var_os("CARGO_TARGET_DIR").map_or_else(
        || Path::new(env!("CARGO_MANIFEST_DIR")).join("target"),
        std::path::PathBuf::from,
    );
    target.join("screenshots")
}
