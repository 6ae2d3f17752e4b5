//! `livingspace host`: one conferencing session. It checks the flags into
//! an `actors::HostConfig` (resolving the store's folder, loading the world
//! file, naming this host in a cluster), starts the host with the embedded
//! viewer page, prints where it listens and runs until Ctrl-C or SIGTERM.
//! It reads the world file, the environment (`XDG_DATA_HOME`, `HOME`) and
//! `/etc/hostname`; the store and the network are the host's own.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::Duration;

use actors::{Host, HostConfig, SessionConfig};
use anyhow::{Context, Result, bail};
use clap::Args;
use net::Limits;

use super::{ReckoningArgs, VIEWER_PAGE, announce, interrupted, seconds};

#[derive(Args)]
pub struct HostArgs {
    /// A TOML file holding any of these flags (`bind = "0.0.0.0:7878"`,
    /// `allow_origin = ["https://a"]`); flags given here override it.
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Address to listen on (`127.0.0.1:0` picks a free port).
    #[arg(long, default_value = "127.0.0.1:7878")]
    bind: SocketAddr,
    /// Shared secret participants must give with --token.
    #[arg(long)]
    token: Option<String>,
    /// A participant joining with `--moderator-token` SECRET is a
    /// moderator (mute, remove, lock, end, give the floor).
    #[arg(long, value_name = "SECRET")]
    moderator_token: Option<String>,
    /// The operator's secret for `POST /drain` (Authorization: Bearer
    /// SECRET), which drains a cluster's host as SIGTERM does.
    #[arg(long, value_name = "SECRET")]
    admin_token: Option<String>,
    /// Directory for the host's store: avatar ids, avatar files and the
    /// room's shared objects. Default: the platform's data folder
    /// (`$XDG_DATA_HOME/livingspace`, else `~/.local/share/livingspace`);
    /// `memory` keeps it in memory (lost at exit).
    #[arg(long)]
    data: Option<PathBuf>,
    /// The world file (TOML) describing the zone and its objects; default:
    /// the built-in conference room.
    #[arg(long)]
    world: Option<PathBuf>,
    /// Most participants at once.
    #[arg(long, default_value_t = 256)]
    capacity: usize,
    /// Largest control message accepted, bytes.
    #[arg(long, default_value_t = net::codec::DEFAULT_MAX_MESSAGE_BYTES)]
    max_message_bytes: usize,
    /// Drop a participant heard from for this many seconds.
    #[arg(long, default_value_t = 5.0)]
    heartbeat_timeout: f64,
    #[command(flatten)]
    reckoning: ReckoningArgs,
    /// Serve the zone together with other hosts through this NATS server
    /// (JetStream enabled), e.g. nats://127.0.0.1:4222 (docs/cluster.md).
    #[arg(long, value_name = "nats://ADDR")]
    cluster: Option<String>,
    /// This host's name in the cluster, unique among its hosts (letters,
    /// digits, '-', '_'); default: the machine's name and this process id.
    #[arg(long, requires = "cluster")]
    host_id: Option<String>,
    /// The zone the cluster's hosts share.
    #[arg(long, default_value = "main", requires = "cluster")]
    zone: String,
    /// A cluster host not heard from for this many seconds is taken as
    /// gone, with its participants.
    #[arg(long, default_value_t = 3.0, requires = "cluster")]
    cluster_timeout: f64,
    /// How long a host waits for JetStream to ack an intent it put in the
    /// zone's log before it sends it again (twice; JetStream stores it
    /// once); one never acked is answered when it turns up in the log.
    #[arg(long, default_value_t = 5.0, requires = "cluster")]
    cluster_ack_timeout: f64,
    /// Snapshot the room after every this many entries of the zone's log
    /// (a host starting later loads the latest and replays the rest).
    #[arg(long, default_value_t = actors::SNAPSHOT_EVERY, requires = "cluster",
          value_parser = clap::value_parser!(u64).range(1..))]
    snapshot_every: u64,
    #[command(flatten)]
    access: AccessArgs,
    /// Threads the sessions (decoding, encoding, socket writes) run on;
    /// default: one per core. 1 runs them on the zone's thread.
    #[arg(long)]
    session_threads: Option<usize>,
    /// Threads the voice mixer's per-listener mixes and encodes run on;
    /// default: one per core. 1 keeps every tick on the mixer's own
    /// thread, leaving the other cores to the relay (docs/voice.md).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..64))]
    mixer_threads: Option<u64>,
}

/// What each connection may do, and who may connect (docs/access.md).
#[derive(Args)]
struct AccessArgs {
    /// The zone's password: every participant must give it with
    /// `join --password` (overrides the world file's `password`).
    #[arg(long)]
    password: Option<String>,
    /// Hold a participant whose connection dropped this many seconds, so
    /// that it comes back with the same avatar, seat and place; 0 lets it
    /// go at once.
    #[arg(long, default_value_t = 30.0)]
    resume_window: f64,
    /// Most WebSocket connections at once (default: --capacity plus 64).
    #[arg(long)]
    max_connections: Option<usize>,
    /// Most connections at once from one remote address, 0 for no cap
    /// (loopback is exempt: a TLS proxy in front connects from there).
    #[arg(long, default_value_t = 32)]
    max_per_address: usize,
    /// A web origin (https://example.org) whose pages may open the
    /// WebSocket besides the host's own; repeat for more, `*` for any.
    #[arg(long = "allow-origin")]
    allow_origin: Vec<String>,
    /// Messages a connection may send a second (voice included), 0 for no
    /// limit.
    #[arg(long, default_value_t = actors::RateLimits::default().messages_per_s)]
    max_messages_per_s: u32,
    /// Bytes a connection may send a second, 0 for no limit.
    #[arg(long, default_value_t = actors::RateLimits::default().bytes_per_s)]
    max_bytes_per_s: u32,
    /// Strokes a connection may draw a minute, 0 for no limit.
    #[arg(long, default_value_t = actors::RateLimits::default().strokes_per_min)]
    max_strokes_per_min: u32,
    /// Voice frames a connection may send a second (a talker sends 50), 0
    /// for no limit.
    #[arg(long, default_value_t = actors::RateLimits::default().voice_per_s)]
    max_voice_per_s: u32,
}

impl HostArgs {
    /// The host's configuration, every flag checked in turn (the first
    /// bad one is the error). On the way it prints where the store is
    /// kept and, in a cluster, which server, host name and zone it uses.
    pub fn config(&self) -> Result<HostConfig> {
        let x = &self.access;
        let mut session = SessionConfig {
            limits: Limits {
                max_message_bytes: self.max_message_bytes,
            },
            rates: actors::RateLimits {
                messages_per_s: x.max_messages_per_s,
                bytes_per_s: x.max_bytes_per_s,
                strokes_per_min: x.max_strokes_per_min,
                voice_per_s: x.max_voice_per_s,
            },
            ..SessionConfig::default()
        };
        if x.max_connections == Some(0) {
            bail!("--max-connections must be at least 1");
        }
        for o in &x.allow_origin {
            if o != "*" && !(o.starts_with("http://") || o.starts_with("https://")) {
                bail!(
                    "--allow-origin {o}: give an origin such as https://example.org (scheme and host, no path), or *"
                );
            }
        }
        session.timeout = seconds(self.heartbeat_timeout, "--heartbeat-timeout")?;
        session.heartbeat = session.timeout.min(Duration::from_secs(1)) / 2;
        if self.capacity == 0 {
            bail!("--capacity must be at least 1");
        }
        let reckoning = self.reckoning.policy()?;
        let zone = match &self.world {
            Some(path) => world::scene::load_world(path)
                .map_err(|e| anyhow::anyhow!("bad world file: {e}"))?,
            None => world::scene::World {
                room: world::scene::conference_room(),
                interest: world::interest::Interest::default(),
                password: None,
                moderators: None,
                images: Vec::new(),
            },
        };
        if self.admin_token.as_deref() == Some("") {
            bail!(
                "--admin-token is empty: give a secret, or leave it out (POST /drain is then off)"
            );
        }
        if self.moderator_token.as_deref() == Some("") {
            bail!(
                "--moderator-token is empty: give a secret, or leave it out for a meeting without moderators"
            );
        }
        if x.password.as_deref() == Some("") {
            bail!("--password is empty: give one, or leave it out for a zone without");
        }
        // The command line's password wins over the world file's.
        let password = x.password.clone().or(zone.password);
        let resume_window = if x.resume_window == 0.0 {
            Duration::ZERO
        } else {
            seconds(x.resume_window, "--resume-window")?
        };
        let data = match &self.data {
            Some(p) if p.as_os_str() == "memory" => None,
            Some(p) => Some(p.clone()),
            None => Some(platform_data_dir()?),
        };
        if let Some(dir) = &data {
            println!("store: {}", dir.display());
        }
        let cluster = match &self.cluster {
            Some(url) => Some(self.cluster_config(url)?),
            None => None,
        };
        Ok(HostConfig {
            bind: self.bind,
            token: self.token.clone(),
            data,
            capacity: self.capacity,
            reckoning,
            room: zone.room,
            slide_images: zone.images,
            interest: zone.interest,
            viewer_page: Some(VIEWER_PAGE),
            session,
            cluster,
            max_connections: x.max_connections.unwrap_or(0),
            max_per_address: x.max_per_address,
            allowed_origins: x.allow_origin.clone(),
            session_threads: self
                .session_threads
                .unwrap_or(HostConfig::default().session_threads),
            voice: actors::VoiceConfig {
                threads: self
                    .mixer_threads
                    .map_or(actors::VoiceConfig::default().threads, |n| {
                        usize::try_from(n).unwrap_or(1)
                    }),
                ..actors::VoiceConfig::default()
            },
            password,
            resume_window,
            meeting: actors::MeetingConfig {
                // The command line's token wins over the world file's.
                moderator_token: self.moderator_token.clone().or(zone.moderators),
                ..actors::MeetingConfig::default()
            },
            admin_token: self.admin_token.clone(),
            ..HostConfig::default()
        })
    }

    /// The cluster's side of the configuration, names and timeouts
    /// checked; prints the server, this host's name and the zone.
    fn cluster_config(&self, url: &str) -> Result<actors::ClusterConfig> {
        let host_id = self.host_id.clone().unwrap_or_else(default_host_id);
        actors::check_name("--host-id", &host_id)?;
        actors::check_name("--zone", &self.zone)?;
        let timeout = seconds(self.cluster_timeout, "--cluster-timeout")?;
        println!("cluster: {url} as host '{host_id}', zone '{}'", self.zone);
        Ok(actors::ClusterConfig {
            url: url.to_string(),
            host_id,
            zone: self.zone.clone(),
            timeout,
            snapshot_every: self.snapshot_every,
            ack_timeout: seconds(self.cluster_ack_timeout, "--cluster-ack-timeout")?,
            world: self.world.as_ref().map_or_else(
                || "the built-in conference room".to_string(),
                |p| p.display().to_string(),
            ),
        })
    }
}

pub async fn run(a: HostArgs) -> Result<()> {
    let cfg = a.config()?;
    let cluster = cfg.cluster.is_some();
    let host = Host::start(cfg).await?;
    announce(&host);
    // Stopped (SIGTERM, Ctrl-C, POST /drain) or ended by a moderator.
    let ended = tokio::select! {
        () = interrupted() => false,
        () = host.drain_asked() => false,
        () = host.ended() => true,
    };
    if cluster && !ended {
        // The zone goes on at its other hosts: members move there.
        println!("draining: members move to the zone's other hosts");
        let moved = host
            .drain(
                "this host is stopping; the zone goes on at its other hosts",
                Duration::from_secs(3),
            )
            .await;
        println!("drained ({moved} members moved); stopped");
    } else if ended {
        println!("shutting down: a moderator ended the meeting");
        host.shutdown("a moderator ended the meeting").await;
    } else {
        // A single host: its members come back once it is started again.
        println!("restarting: members resume once the host is back");
        let kept = host
            .restart("the host is restarting; come back within the resume window")
            .await;
        println!("stopped ({kept} members kept for their resume)");
    }
    Ok(())
}

/// A cluster host's name when not told: the machine's name (as a subject
/// token) and the process id.
fn default_host_id() -> String {
    let machine: String = std::fs::read_to_string("/etc/hostname")
        .unwrap_or_default()
        .trim()
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '-' })
        .take(40)
        .collect();
    let machine = if machine.is_empty() {
        "host".to_string()
    } else {
        machine
    };
    format!("{machine}-{}", std::process::id())
}

/// Where a host keeps its store when not told: the platform's data folder.
pub fn platform_data_dir() -> Result<PathBuf> {
    if let Some(d) = std::env::var_os("XDG_DATA_HOME").filter(|d| !d.is_empty()) {
        return Ok(PathBuf::from(d).join("livingspace"));
    }
    let home = std::env::var_os("HOME").filter(|h| !h.is_empty()).context(
        "no HOME or XDG_DATA_HOME to keep the store in; give --data DIR (or --data memory)",
    )?;
    Ok(PathBuf::from(home).join(".local/share/livingspace"))
}
