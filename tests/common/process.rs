//! The built binary as a child process: its stdout lines, Ctrl-C, and a
//! host on a free port (for the tests that drive `livingspace` itself).

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex, mpsc};
use std::time::Duration;

pub const BIN: &str = env!("CARGO_BIN_EXE_livingspace");

pub struct Proc {
    pub child: Child,
    pub lines: mpsc::Receiver<String>,
    /// Everything the child wrote to stderr so far. It is read as it comes
    /// (a pipe nobody reads stalls a chatty child once 64 KiB are
    /// waiting); with `LIVINGSPACE_CHILD_LOG=1` it is echoed too.
    pub stderr: Arc<Mutex<String>>,
    err_reader: Option<std::thread::JoinHandle<()>>,
    /// A store directory that lives as long as the process.
    pub _data: Option<tempfile::TempDir>,
}

impl Proc {
    pub fn spawn(args: &[&str]) -> Proc {
        let mut child = Command::new(BIN)
            .args(args)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("the binary runs");
        let (tx, lines) = mpsc::channel();
        let out = child.stdout.take().unwrap();
        std::thread::spawn(move || {
            for line in BufReader::new(out).lines().map_while(Result::ok) {
                let _ = tx.send(line);
            }
        });
        let stderr = Arc::new(Mutex::new(String::new()));
        let err = child.stderr.take().unwrap();
        let (keep, echo, pid) = (
            stderr.clone(),
            std::env::var("LIVINGSPACE_CHILD_LOG").as_deref() == Ok("1"),
            child.id(),
        );
        let err_reader = std::thread::spawn(move || {
            for line in BufReader::new(err).lines().map_while(Result::ok) {
                if echo {
                    eprintln!("[{pid}] {line}");
                }
                let mut all = keep
                    .lock()
                    .unwrap_or_else(std::sync::PoisonError::into_inner);
                all.push_str(&line);
                all.push('\n');
            }
        });
        Proc {
            child,
            lines,
            stderr,
            err_reader: Some(err_reader),
            _data: None,
        }
    }

    /// The first stdout line that contains `what`, within `secs`.
    pub fn line_with(&self, what: &str, secs: u64) -> String {
        let deadline = std::time::Instant::now() + Duration::from_secs(secs);
        loop {
            let left = deadline.saturating_duration_since(std::time::Instant::now());
            match self.lines.recv_timeout(left) {
                Ok(l) if l.contains(what) => return l,
                Ok(_) => {}
                Err(_) => panic!("no line with '{what}' within {secs} s"),
            }
        }
    }

    pub fn wait(mut self, secs: u64) -> (std::process::ExitStatus, String) {
        let deadline = std::time::Instant::now() + Duration::from_secs(secs);
        loop {
            if let Some(status) = self.child.try_wait().unwrap() {
                // The reader ends at the pipe's end: it has every line then.
                if let Some(r) = self.err_reader.take() {
                    let _ = r.join();
                }
                let err = self.stderr.lock().unwrap().clone();
                return (status, err);
            }
            if std::time::Instant::now() > deadline {
                let _ = self.child.kill();
                panic!("process did not exit within {secs} s");
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    pub fn interrupt(&self) {
        let ok = Command::new("kill")
            .args(["-INT", &self.child.id().to_string()])
            .status()
            .unwrap()
            .success();
        assert!(ok);
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.child.kill();
    }
}

/// A host on a free port with a store of its own (hosts in parallel tests
/// must not share the platform's data folder).
pub fn start_host(extra: &[&str]) -> (Proc, String) {
    let data = tempfile::tempdir().unwrap();
    let data_arg = data.path().to_str().unwrap().to_string();
    let mut args = vec!["host", "--bind", "127.0.0.1:0"];
    if !extra.contains(&"--data") {
        args.extend_from_slice(&["--data", &data_arg]);
    }
    args.extend_from_slice(extra);
    let mut host = Proc::spawn(&args);
    host._data = Some(data);
    let line = host.line_with("listening on", 20);
    let url = line
        .split_whitespace()
        .find(|w| w.starts_with("ws://"))
        .expect("the line names the ws URL")
        .to_string();
    assert!(!url.ends_with(":0/ws"), "the real port is printed: {line}");
    assert!(line.contains("http://"), "the viewer is printed: {line}");
    (host, url)
}

/// A raw HTTP request to a host (`ws://` or `http://` URL; only its
/// address is used) for `path`, with the bearer `token` if any: the status
/// and the body. Status 0 if nothing listens there (yet).
pub fn http(method: &str, url: &str, path: &str, token: Option<&str>) -> (u16, Vec<u8>) {
    use std::io::{Read, Write};
    let addr = url
        .trim_start_matches("ws://")
        .trim_start_matches("http://");
    let addr = addr.split('/').next().unwrap_or(addr);
    let Ok(mut s) = std::net::TcpStream::connect(addr) else {
        return (0, Vec::new());
    };
    s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    let auth = token.map_or_else(String::new, |t| format!("Authorization: Bearer {t}\r\n"));
    write!(
        s,
        "{method} {path} HTTP/1.1\r\nHost: {addr}\r\n{auth}Content-Length: 0\r\nConnection: close\r\n\r\n"
    )
    .unwrap();
    let mut all = Vec::new();
    s.read_to_end(&mut all).unwrap();
    let split = all
        .windows(4)
        .position(|w| w == b"\r\n\r\n")
        .unwrap_or(all.len());
    let head = String::from_utf8_lossy(&all[..split]).into_owned();
    let status = head
        .split_whitespace()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(0);
    (status, all.get(split + 4..).unwrap_or_default().to_vec())
}
