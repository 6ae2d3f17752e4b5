//! A real nats-server (Debian's, with JetStream) on a free loopback port,
//! for the cluster tests; `None` (and why, on stderr) when it is not
//! installed, unless `LIVINGSPACE_REQUIRE_DATA=1` says the test must run.

use std::net::{TcpListener, TcpStream};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

pub struct Nats {
    child: Child,
    pub url: String,
    bin: &'static str,
    port: u16,
    _dir: tempfile::TempDir,
}

/// Starts `nats-server -js` on a free port with its JetStream store in a
/// fresh directory, and waits until it accepts connections.
pub fn nats_server() -> Option<Nats> {
    let bin = ["/usr/sbin/nats-server", "/usr/bin/nats-server"]
        .into_iter()
        .find(|p| Path::new(p).exists());
    let Some(bin) = bin else {
        assert!(
            std::env::var("LIVINGSPACE_REQUIRE_DATA").as_deref() != Ok("1"),
            "nats-server is missing (LIVINGSPACE_REQUIRE_DATA=1): apt-get install nats-server"
        );
        eprintln!("skipping: no nats-server (apt-get install nats-server)");
        return None;
    };
    let port = TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let dir = tempfile::tempdir().unwrap();
    let child = spawn(bin, port, dir.path());
    Some(Nats {
        child,
        url: format!("nats://127.0.0.1:{port}"),
        bin,
        port,
        _dir: dir,
    })
}

/// `nats-server -js` on `port` with its store in `dir`, once it listens.
fn spawn(bin: &str, port: u16, dir: &Path) -> Child {
    let child = Command::new(bin)
        .args(["-a", "127.0.0.1", "-p", &port.to_string(), "-js", "-sd"])
        .arg(dir)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("nats-server runs");
    let deadline = Instant::now() + Duration::from_secs(10);
    while TcpStream::connect(("127.0.0.1", port)).is_err() {
        assert!(
            Instant::now() < deadline,
            "nats-server did not listen within 10 s"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    child
}

impl Nats {
    /// Stops the server in its tracks (SIGSTOP): it takes nothing in and
    /// answers nothing until [`Nats::go_on`], as a stalled server would.
    ///
    /// `kill` returns once the signal is queued; the process stops only
    /// when one of its threads next runs and takes it, and on a loaded
    /// machine its other threads can go on answering meanwhile (seen: an
    /// ack 2 ms after `kill -STOP` returned, at load average 15). So this
    /// returns only once every thread of the server is stopped.
    pub fn stall(&self) {
        self.signal("-STOP");
        let deadline = Instant::now() + Duration::from_secs(10);
        while !self.stopped() {
            assert!(
                Instant::now() < deadline,
                "nats-server did not stop within 10 s of SIGSTOP"
            );
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    /// Whether every thread of the server is stopped (state `T` in
    /// `/proc/PID/task/TID/stat`).
    fn stopped(&self) -> bool {
        let tasks = format!("/proc/{}/task", self.child.id());
        let Ok(dir) = std::fs::read_dir(&tasks) else {
            return false;
        };
        dir.flatten().all(|t| {
            std::fs::read_to_string(t.path().join("stat")).is_ok_and(|stat| {
                // "TID (COMM) STATE ...": COMM may hold spaces and ')'.
                stat.rsplit_once(')')
                    .and_then(|(_, rest)| rest.split_whitespace().next())
                    .is_some_and(|state| state == "T" || state == "t")
            })
        })
    }

    /// Kills the server (SIGKILL), as a crash would; nothing listens on
    /// its port until [`Nats::restart`].
    pub fn kill(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }

    /// Starts the server again on the same port and JetStream store.
    pub fn restart(&mut self) {
        self.child = spawn(self.bin, self.port, self._dir.path());
    }

    /// Lets a stalled server go on (SIGCONT): it reads what waited.
    pub fn go_on(&self) {
        self.signal("-CONT");
    }

    fn signal(&self, which: &str) {
        let ok = Command::new("kill")
            .args([which, &self.child.id().to_string()])
            .status()
            .is_ok_and(|s| s.success());
        assert!(ok, "kill {which} nats-server");
    }
}

impl Drop for Nats {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}
