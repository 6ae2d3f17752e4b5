//! The built binary as a child process: its stdout lines, Ctrl-C, and a
//! host on a free port (for the tests that drive `livingspace` itself).

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::Duration;

pub const BIN: &str = env!("CARGO_BIN_EXE_livingspace");

pub struct Proc {
    pub child: Child,
    pub lines: mpsc::Receiver<String>,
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
        Proc {
            child,
            lines,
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
                let mut err = String::new();
                use std::io::Read;
                let _ = self.child.stderr.take().unwrap().read_to_string(&mut err);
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
