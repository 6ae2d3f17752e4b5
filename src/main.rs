//! `livingspace`: host a conferencing session, join one, or run the demo.
//!
//! A thin shell over the crates: it parses arguments, starts an actix system
//! and calls into `actors`. `anyhow` lives here and nowhere else.

mod animate;

use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::Duration;

use actors::{ClientEvent, Host, HostConfig, JoinOptions, Report, SessionConfig};
use anyhow::{Context, Result, bail};
use clap::{Args, Parser, Subcommand};
use net::Limits;
use world::reckon::Policy;
use world::{Driver, Viewpoint};

#[derive(Parser)]
#[command(
    name = "livingspace",
    version,
    about = "A shared 3D world for meetings: host a session, join one, or watch the demo"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Host a conferencing session.
    Host(HostArgs),
    /// Join a session as a participant.
    Join(JoinArgs),
    /// Run a host and a few simulated participants in one process.
    Demo(DemoArgs),
    /// Measure dead reckoning on a trajectory: updates sent and the drones'
    /// error, per prediction model.
    Reckon(ReckonArgs),
    /// Render a motion of an avatar to BVH and measure it.
    Animate(animate::AnimateArgs),
    /// Tools for H-Anim avatar files.
    #[command(subcommand)]
    Avatar(AvatarCmd),
    /// Load a host with simulated participants and measure it: relay
    /// latency, voice, bytes, errors, the host's CPU and memory
    /// (docs/load.md).
    Load(LoadArgs),
}

#[derive(Args)]
struct LoadArgs {
    /// The host's WebSocket URL (`ws://HOST:PORT/ws`).
    url: String,
    /// Another host of the same cluster zone (repeatable): participants
    /// are spread over URL and these in turn, and the hosts' figures
    /// summed (docs/cluster.md, "Load").
    #[arg(long, value_name = "ws://HOST:PORT/ws")]
    also: Vec<String>,
    /// Simulated participants.
    #[arg(long, default_value_t = 200)]
    clients: usize,
    /// How many of them talk (a simulated voice through Opus).
    #[arg(long, default_value_t = 0)]
    talkers: usize,
    /// How many of them stand at the slideboard and press "next" every 5 s.
    #[arg(long, default_value_t = 2)]
    actors: usize,
    /// Seconds measured, after everyone has joined and a warm-up.
    #[arg(long, default_value_t = 60.0)]
    duration: f64,
    /// Seconds between the last join and the start of measuring.
    #[arg(long, default_value_t = 5.0)]
    warmup: f64,
    /// Course changes (so avatar updates) per walker per second.
    #[arg(long, default_value_t = 3.0)]
    rate: f32,
    /// Floor area per walker, as the side of its square, metres.
    #[arg(long, default_value_t = 4.0)]
    spacing: f32,
    /// Then run the same walkers against this bare relay (the floor:
    /// `cargo run --release --example floor`), for the figure to compare.
    #[arg(long)]
    floor: Option<String>,
    /// The floor's process id, for its CPU and memory.
    #[arg(long)]
    floor_pid: Option<u32>,
    /// The session's token, if the host wants one.
    #[arg(long)]
    token: Option<String>,
    /// Seeds the walks (the same seed walks the same paths).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// The host's full-rate interest band (`near_m` in its world file),
    /// metres: relay latency is judged on receivers this close to the
    /// sender.
    #[arg(long, default_value_t = world::interest::Interest::default().near_m)]
    near: f32,
    /// Threads the participants run on (default: one per core).
    #[arg(long)]
    load_threads: Option<usize>,
    /// Write the figures as JSON here.
    #[arg(long)]
    report: Option<PathBuf>,
}

#[derive(Subcommand)]
enum AvatarCmd {
    /// What an H-Anim file holds: format, joints, the joint serving each body
    /// part, lengths, eye height, warnings.
    Inspect {
        /// A VRML97 (.wrl, .wrz, .wrl.gz) or X3D (.x3d) file, or `default`
        /// for the built-in avatar.
        file: PathBuf,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
}

#[derive(Args)]
struct ReckonArgs {
    /// A BVH file (its root's path and facing), or synthetic:circle:R:SPEED,
    /// synthetic:line:SPEED, synthetic:stopstart, synthetic:walk:SPEED.
    #[arg(long)]
    trajectory: String,
    /// all, or one of hold, fpw, rpw, rvw, circle, ours.
    #[arg(long, default_value = "all")]
    model: String,
    #[command(flatten)]
    reckoning: ReckoningArgs,
    /// One-way latency of the simulated link, ms.
    #[arg(long, default_value_t = 0.0)]
    latency_ms: f64,
    /// Jitter (± uniform) of the simulated link, ms.
    #[arg(long, default_value_t = 0.0)]
    jitter_ms: f64,
    /// Probability that an update is lost, 0 to 1.
    #[arg(long, default_value_t = 0.0)]
    loss: f64,
    /// Seed of the simulated link's randomness (runs repeat exactly).
    #[arg(long, default_value_t = 0x5eed)]
    seed: u64,
    /// Loop a BVH clip for this long, as `join --drive bvh:FILE` does
    /// (each pass starting where the last ended).
    #[arg(long)]
    seconds: Option<f64>,
    /// Print JSON instead of a table.
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
struct HostArgs {
    /// Address to listen on (`127.0.0.1:0` picks a free port).
    #[arg(long, default_value = "127.0.0.1:7878")]
    bind: SocketAddr,
    /// Shared secret participants must give with --token.
    #[arg(long)]
    token: Option<String>,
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
    #[arg(long, default_value_t = actors::zonelog::SNAPSHOT_EVERY, requires = "cluster",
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
    #[arg(long, default_value_t = actors::rate::RateLimits::default().messages_per_s)]
    max_messages_per_s: u32,
    /// Bytes a connection may send a second, 0 for no limit.
    #[arg(long, default_value_t = actors::rate::RateLimits::default().bytes_per_s)]
    max_bytes_per_s: u32,
    /// Strokes a connection may draw a minute, 0 for no limit.
    #[arg(long, default_value_t = actors::rate::RateLimits::default().strokes_per_min)]
    max_strokes_per_min: u32,
    /// Voice frames a connection may send a second (a talker sends 50), 0
    /// for no limit.
    #[arg(long, default_value_t = actors::rate::RateLimits::default().voice_per_s)]
    max_voice_per_s: u32,
}

/// A zone's dead-reckoning policy, for `host` and for `reckon`.
#[derive(Args)]
struct ReckoningArgs {
    /// Dead reckoning: position drift that makes a pilot send, metres.
    #[arg(long, default_value_t = 0.05)]
    pos_threshold: f32,
    /// Dead reckoning: heading drift that makes a pilot send, degrees.
    #[arg(long, default_value_t = 3.0)]
    deg_threshold: f32,
    /// Dead reckoning: a pilot sends at least this often, seconds.
    #[arg(long, default_value_t = 5.0)]
    heartbeat: f32,
}

#[derive(Args)]
struct JoinArgs {
    /// The host's WebSocket endpoint, e.g. ws://127.0.0.1:7878/ws.
    url: String,
    /// Your name, as the others see it (1 to 64 characters, unique).
    #[arg(long)]
    name: String,
    /// Another host of the same zone (a cluster) to reconnect to if this
    /// one's connection is lost: tried in turn after URL, with the resume
    /// token, which every host of the zone honours. Repeatable.
    #[arg(long = "fallback", value_name = "URL")]
    fallback: Vec<String>,
    /// The session's token, if the host set one.
    #[arg(long)]
    token: Option<String>,
    /// The zone's password, if it has one.
    #[arg(long)]
    password: Option<String>,
    /// How to move: still, line:SPEED, circle:RADIUS:SPEED (metres, m/s; a
    /// negative radius circles to the right) or bvh:FILE (the root of a
    /// motion capture clip, looped).
    #[arg(long, default_value = "still")]
    drive: Driver,
    /// Where to start: X,Z[,HEADING_DEGREES] on the floor.
    #[arg(long, value_parser = parse_start, default_value = "0,0")]
    start: Viewpoint,
    /// Leave after this many seconds (default: run until Ctrl-C).
    #[arg(long)]
    duration: Option<f64>,
    /// Write a JSON report here on exit (see docs/report.md).
    #[arg(long)]
    report: Option<PathBuf>,
    /// The H-Anim avatar to wear (VRML97 .wrl/.wrz or X3D .x3d, at most
    /// 4 MiB); without it you wear the host's default avatar.
    #[arg(long)]
    avatar: Option<PathBuf>,
    /// A timeline of actions, one a line: SECONDS ACTION, e.g. `1.5 slide
    /// next`, `2 sit`, `3 touch board.next`, `4 stroke 0.1,0.1 0.9,0.9`,
    /// `5 wave`; `#` starts a comment (docs/report.md lists them all).
    #[arg(long)]
    script: Option<PathBuf>,
    /// What you say: sine:HZ, chirp, noise, wav:FILE (16-bit 48 kHz) or
    /// silence, or `default`, the microphone, which needs a build with the
    /// `device` feature and is then the default.
    #[arg(long)]
    mic: Option<String>,
    /// Where what you hear goes: none, wav:FILE or ogg:FILE (Ogg Opus), or
    /// `default`, the speakers, which needs a build with the `device`
    /// feature and is then the default.
    #[arg(long)]
    speaker: Option<String>,
}

/// Said when voice asks for a sound card this build cannot reach.
#[cfg(not(feature = "device"))]
const NO_DEVICES: &str = "this build has no audio devices (it lacks the cargo feature `device`): \
    talk with a simulated microphone such as --mic sine:440, and hear the \
    zone by recording it with --speaker ogg:FILE";

#[cfg(not(feature = "device"))]
fn parse_mic(s: Option<&str>) -> Result<Option<audio::SourceSpec>> {
    match s {
        None => Ok(None),
        Some("default") => bail!("--mic default: {NO_DEVICES}"),
        Some(s) => Ok(Some(s.parse().map_err(|e| anyhow::anyhow!("--mic: {e}"))?)),
    }
}

#[cfg(not(feature = "device"))]
fn parse_speaker(s: Option<&str>) -> Result<Option<audio::SinkSpec>> {
    match s {
        None => Ok(None),
        Some("default") => bail!("--speaker default: {NO_DEVICES}"),
        Some(s) => Ok(Some(
            s.parse().map_err(|e| anyhow::anyhow!("--speaker: {e}"))?,
        )),
    }
}

/// With feature `device`, the system's microphone unless told otherwise:
/// `--mic default` must open it (or the join fails, saying why); left
/// out, a machine without one joins with the microphone off, and says so.
#[cfg(feature = "device")]
fn parse_mic(s: Option<&str>) -> Result<Option<audio::SourceSpec>> {
    match s {
        None => match audio::device::Mic::open_default() {
            Ok(_) => Ok(Some(audio::SourceSpec::Device)),
            Err(e) => {
                println!("voice: {e}; the microphone is off");
                Ok(None)
            }
        },
        Some(s) => Ok(Some(s.parse().map_err(|e| anyhow::anyhow!("--mic: {e}"))?)),
    }
}

/// With feature `device`, the system's speakers unless told otherwise, as
/// for the microphone.
#[cfg(feature = "device")]
fn parse_speaker(s: Option<&str>) -> Result<Option<audio::SinkSpec>> {
    match s {
        None => match audio::device::Speaker::open_default() {
            Ok(_) => Ok(Some(audio::SinkSpec::Device)),
            Err(e) => {
                println!("voice: {e}; the speakers are off");
                Ok(None)
            }
        },
        Some(s) => Ok(Some(
            s.parse().map_err(|e| anyhow::anyhow!("--speaker: {e}"))?,
        )),
    }
}

#[derive(Args)]
struct DemoArgs {
    /// How many simulated participants walk about.
    #[arg(long, default_value_t = 4)]
    bots: usize,
    /// Address to listen on.
    #[arg(long, default_value = "127.0.0.1:7878")]
    bind: SocketAddr,
    /// Stop after this many seconds (default: run until Ctrl-C).
    #[arg(long)]
    duration: Option<f64>,
}

fn parse_start(s: &str) -> Result<Viewpoint, String> {
    let parts: Vec<f32> = s
        .split(',')
        .map(|p| p.trim().parse::<f32>().ok().filter(|x| x.is_finite()))
        .collect::<Option<_>>()
        .ok_or_else(|| format!("'{s}' is not X,Z or X,Z,HEADING (numbers)"))?;
    match parts[..] {
        [x, z] => Ok(Viewpoint::new(glam::Vec3::new(x, 0.0, z), 0.0)),
        [x, z, h] => Ok(Viewpoint::new(glam::Vec3::new(x, 0.0, z), h.to_radians())),
        _ => Err(format!("'{s}' is not X,Z or X,Z,HEADING")),
    }
}

impl ReckoningArgs {
    fn policy(&self) -> Result<Policy> {
        for (v, what) in [
            (self.pos_threshold, "--pos-threshold"),
            (self.deg_threshold, "--deg-threshold"),
            (self.heartbeat, "--heartbeat"),
        ] {
            if !(v.is_finite() && v > 0.0) {
                bail!("{what} must be a positive number, not {v}");
            }
        }
        Ok(Policy {
            pos_threshold_m: self.pos_threshold,
            deg_threshold: self.deg_threshold,
            heartbeat_s: self.heartbeat,
        })
    }
}

fn seconds(s: f64, what: &str) -> Result<Duration> {
    Duration::try_from_secs_f64(s)
        .ok()
        .filter(|d| !d.is_zero())
        .with_context(|| format!("{what} must be a positive number of seconds, not {s}"))
}

fn main() -> Result<()> {
    let cli = Cli::parse();
    if let Cmd::Avatar(a) = &cli.cmd {
        return avatar(a);
    }
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| "warn,actors=info,livingspace=info".into()),
        )
        .init();
    actix_rt::System::new().block_on(async move {
        match cli.cmd {
            Cmd::Host(a) => host(a).await,
            Cmd::Join(a) => join(a).await,
            Cmd::Demo(a) => demo(a).await,
            Cmd::Reckon(a) => reckon(&a),
            Cmd::Animate(a) => animate::run(a),
            Cmd::Load(a) => load(a).await,
            Cmd::Avatar(_) => unreachable!("handled before the runtime starts"),
        }
    })
}

/// Reads and checks an avatar file before it is sent, so a bad one is
/// reported here, with the loader's reason, rather than by the host.
fn avatar_file(path: &std::path::Path) -> Result<Vec<u8>> {
    let avatar =
        world::hanim::load_file(path).with_context(|| format!("cannot wear {}", path.display()))?;
    let bytes = std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
    if bytes.len() > net::MAX_AVATAR_BYTES {
        bail!(
            "{} is {} bytes, over the {}-byte limit for an avatar sent at join; gzip it (.wrz) or drop its animations",
            path.display(),
            bytes.len(),
            net::MAX_AVATAR_BYTES
        );
    }
    println!(
        "wearing {} ({}, {:.2} m, {} warnings)",
        path.display(),
        avatar.humanoid.name,
        avatar.measures().standing_height,
        avatar.warnings.len()
    );
    Ok(bytes)
}

fn avatar(cmd: &AvatarCmd) -> Result<()> {
    match cmd {
        AvatarCmd::Inspect { file, json } => {
            let (shown, avatar) = if file.as_os_str() == "default" {
                ("default".to_string(), world::hanim::default_avatar())
            } else {
                let a = world::hanim::load_file(file)
                    .with_context(|| format!("cannot load {} as an avatar", file.display()))?;
                (file.display().to_string(), a)
            };
            let report = world::hanim::Report::new(&shown, &avatar);
            if *json {
                println!("{}", serde_json::to_string_pretty(&report)?);
            } else {
                print!("{report}");
            }
            Ok(())
        }
    }
}

/// Resolves on Ctrl-C (or SIGTERM on Unix).
async fn interrupted() {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{SignalKind, signal};
        if let Ok(mut term) = signal(SignalKind::terminate()) {
            tokio::select! {
                _ = tokio::signal::ctrl_c() => {}
                _ = term.recv() => {}
            }
            return;
        }
    }
    let _ = tokio::signal::ctrl_c().await;
}

/// Resolves after `d`, or never.
async fn after(d: Option<Duration>) {
    match d {
        Some(d) => tokio::time::sleep(d).await,
        None => std::future::pending().await,
    }
}

async fn host(a: HostArgs) -> Result<()> {
    let x = &a.access;
    let mut session = SessionConfig {
        limits: Limits {
            max_message_bytes: a.max_message_bytes,
        },
        rates: actors::rate::RateLimits {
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
    session.timeout = seconds(a.heartbeat_timeout, "--heartbeat-timeout")?;
    session.heartbeat = session.timeout.min(Duration::from_secs(1)) / 2;
    if a.capacity == 0 {
        bail!("--capacity must be at least 1");
    }
    let reckoning = a.reckoning.policy()?;
    let zone = match &a.world {
        Some(path) => {
            world::scene::load_world(path).map_err(|e| anyhow::anyhow!("bad world file: {e}"))?
        }
        None => world::scene::World {
            room: world::scene::conference_room(),
            interest: world::interest::Interest::default(),
            password: None,
        },
    };
    if a.access.password.as_deref() == Some("") {
        bail!("--password is empty: give one, or leave it out for a zone without");
    }
    // The command line's password wins over the world file's.
    let password = a.access.password.clone().or(zone.password);
    let resume_window = if a.access.resume_window == 0.0 {
        Duration::ZERO
    } else {
        seconds(a.access.resume_window, "--resume-window")?
    };
    let data = match a.data {
        Some(p) if p.as_os_str() == "memory" => None,
        Some(p) => Some(p),
        None => Some(platform_data_dir()?),
    };
    if let Some(dir) = &data {
        println!("store: {}", dir.display());
    }
    let cluster = match a.cluster {
        Some(url) => {
            let host_id = a.host_id.unwrap_or_else(default_host_id);
            actors::cluster::check_name("--host-id", &host_id)?;
            actors::cluster::check_name("--zone", &a.zone)?;
            let timeout = seconds(a.cluster_timeout, "--cluster-timeout")?;
            println!("cluster: {url} as host '{host_id}', zone '{}'", a.zone);
            Some(actors::cluster::ClusterConfig {
                url,
                host_id,
                zone: a.zone,
                timeout,
                snapshot_every: a.snapshot_every,
                ack_timeout: seconds(a.cluster_ack_timeout, "--cluster-ack-timeout")?,
                world: a.world.as_ref().map_or_else(
                    || "the built-in conference room".to_string(),
                    |p| p.display().to_string(),
                ),
            })
        }
        None => None,
    };
    let host = Host::start(HostConfig {
        bind: a.bind,
        token: a.token,
        data,
        capacity: a.capacity,
        reckoning,
        room: zone.room,
        interest: zone.interest,
        viewer_page: Some(VIEWER_PAGE),
        session,
        cluster,
        max_connections: a.access.max_connections.unwrap_or(0),
        max_per_address: a.access.max_per_address,
        allowed_origins: a.access.allow_origin.clone(),
        session_threads: a
            .session_threads
            .unwrap_or(HostConfig::default().session_threads),
        voice: actors::audio::VoiceConfig {
            threads: a
                .mixer_threads
                .map_or(actors::audio::VoiceConfig::default().threads, |n| {
                    usize::try_from(n).unwrap_or(1)
                }),
            ..actors::audio::VoiceConfig::default()
        },
        password,
        resume_window,
        ..HostConfig::default()
    })
    .await?;
    announce(&host);
    interrupted().await;
    println!("shutting down");
    host.shutdown("the host was stopped").await;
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
fn platform_data_dir() -> Result<PathBuf> {
    if let Some(d) = std::env::var_os("XDG_DATA_HOME").filter(|d| !d.is_empty()) {
        return Ok(PathBuf::from(d).join("livingspace"));
    }
    let home = std::env::var_os("HOME").filter(|h| !h.is_empty()).context(
        "no HOME or XDG_DATA_HOME to keep the store in; give --data DIR (or --data memory)",
    )?;
    Ok(PathBuf::from(home).join(".local/share/livingspace"))
}

/// The viewer page (src/web, plain JavaScript and canvas; `actors::page`
/// embeds it and serves its modules).
const VIEWER_PAGE: &str = actors::page::INDEX;

fn announce(host: &Host) {
    println!(
        "livingspace host listening on {} (viewer: {})",
        host.ws_url(),
        host.viewer_url()
    );
}

/// Waits for the client's connection to end, printing who comes and goes.
async fn watch(handle: &mut actors::ClientHandle) -> String {
    loop {
        match handle.next_event(Duration::from_secs(3600)).await {
            Some(ClientEvent::Closed { reason }) => return reason,
            Some(ClientEvent::MemberJoined { id, name }) => println!("{name} joined (avatar {id})"),
            Some(ClientEvent::MemberLeft { id, reason }) => {
                let name = handle
                    .report()
                    .peers
                    .into_iter()
                    .find(|p| p.id == id)
                    .map_or_else(|| format!("avatar {id}"), |p| p.name);
                println!("{name} left ({reason:?})");
            }
            Some(ClientEvent::Error(e)) => eprintln!("host says: {}", e.message),
            Some(ClientEvent::Reconnected { id, resumed: true }) => {
                println!("reconnected as avatar {id}");
            }
            Some(ClientEvent::Reconnected { id, resumed: false }) => {
                println!("reconnected; the host took us in afresh as avatar {id}");
            }
            None => {}
        }
    }
}

async fn join(a: JoinArgs) -> Result<()> {
    let duration = a.duration.map(|d| seconds(d, "--duration")).transpose()?;
    let mut opts = JoinOptions::new(a.url, a.name);
    opts.fallback = a.fallback;
    opts.token = a.token;
    opts.password = a.password;
    opts.driver = a.drive;
    opts.start = a.start;
    if let Some(path) = &a.avatar {
        opts.avatar = Some(avatar_file(path)?);
    }
    let script_text = a
        .script
        .as_ref()
        .map(|p| {
            std::fs::read_to_string(p)
                .with_context(|| format!("cannot read the script {}", p.display()))
        })
        .transpose()?;
    opts.mic = parse_mic(a.mic.as_deref())?;
    opts.speaker = parse_speaker(a.speaker.as_deref())?;
    #[cfg(not(feature = "device"))]
    if opts.mic.is_none() && opts.speaker.is_none() {
        println!("voice is off: {NO_DEVICES}");
    }
    let mut handle = actors::join(opts).await?;
    let started = std::time::Instant::now();
    let script = match script_text {
        Some(text) => {
            let board = handle
                .welcome()
                .room
                .boards
                .keys()
                .next()
                .cloned()
                .unwrap_or_default();
            let file = a
                .script
                .as_ref()
                .map(|p| p.display().to_string())
                .unwrap_or_default();
            actors::acts::parse_script(&text, &board).map_err(|e| anyhow::anyhow!("{file}: {e}"))?
        }
        None => Vec::new(),
    };
    let acting = actors::acts::run_script(handle.acts(), script, started);
    let w = handle.welcome();
    println!(
        "joined {} as {} (avatar {}); {} other(s) here",
        handle.report().host,
        w.name,
        w.you,
        w.members.len()
    );
    // The script runs beside the watch; once done it waits for the end.
    let acting = async {
        acting.await;
        std::future::pending::<Report>().await
    };
    let report = tokio::select! {
        reason = watch(&mut handle) => {
            println!("connection ended: {reason}");
            handle.report()
        }
        () = after(duration) => handle.leave("duration over").await,
        () = interrupted() => handle.leave("interrupted").await,
        report = acting => report,
    };
    write_report(&report, a.report.as_deref())?;
    println!(
        "sent {} updates, received {} from {} peer(s)",
        report.updates_sent,
        report.updates_received,
        report.peers.len()
    );
    let v = &report.voice;
    if v.mic.is_some() || v.speaker.is_some() {
        println!(
            "voice: sent {} frames, received {} ({} concealed), jitter buffer {} frames",
            v.stats.frames_sent,
            v.stats.frames_received,
            v.stats.frames_concealed,
            v.stats.jitter_depth
        );
    }
    Ok(())
}

fn write_report(report: &Report, path: Option<&std::path::Path>) -> Result<()> {
    let Some(path) = path else { return Ok(()) };
    let json = serde_json::to_string_pretty(report)?;
    std::fs::write(path, json + "\n")
        .with_context(|| format!("cannot write the report to {}", path.display()))
}

const BOT_NAMES: [&str; 8] = [
    "Ada", "Brian", "Chen", "Dana", "Emeka", "Fatima", "Goran", "Hana",
];

async fn demo(a: DemoArgs) -> Result<()> {
    let duration = a.duration.map(|d| seconds(d, "--duration")).transpose()?;
    let host = Host::start(HostConfig {
        bind: a.bind,
        viewer_page: Some(VIEWER_PAGE),
        ..HostConfig::default()
    })
    .await?;
    announce(&host);
    let mut bots = Vec::new();
    for i in 0..a.bots {
        let name = BOT_NAMES
            .get(i)
            .map_or_else(|| format!("bot-{}", i + 1), |n| (*n).to_string());
        let mut opts = JoinOptions::new(host.ws_url(), name.clone());
        let f = i as f32;
        let sign = if i % 2 == 0 { 1.0 } else { -1.0 };
        opts.driver = Driver::Circle {
            radius: sign * (1.5 + 0.5 * (f % 4.0)),
            speed: (60.0 + 15.0 * (f % 5.0)).round() / 100.0,
        };
        let angle = f * std::f32::consts::TAU / a.bots.max(1) as f32;
        opts.start = Viewpoint::new(
            glam::Vec3::new(3.0 * angle.cos(), 0.0, 3.0 * angle.sin()),
            angle,
        );
        // Each bot hums its own note, so the mix shows who is where.
        let hz = 220.0 * 2f32.powf(f32::from(u8::try_from(i % 12).unwrap_or(0)) / 12.0);
        opts.mic = Some(audio::SourceSpec::Sine(hz.round()));
        println!("{name} walks {} humming {} Hz", opts.driver, hz.round());
        bots.push(actors::join(opts).await?);
    }
    // A presenter stands by the board and moves it on every few seconds;
    // the demo's host shows the press, everyone's room follows.
    let presenter = demo_presenter(&host).await?;
    let presenting = present(presenter.acts());
    println!("open {} to look in; Ctrl-C stops", host.viewer_url());
    let status = async {
        let mut tick = tokio::time::interval(Duration::from_secs(5));
        tick.tick().await;
        loop {
            tick.tick().await;
            if let Ok(s) = host.stats().await {
                println!(
                    "{} in the zone, {} states relayed",
                    s.members.len(),
                    s.states_relayed
                );
            }
        }
    };
    tokio::select! {
        () = status => {}
        () = presenting => {}
        () = after(duration) => {}
        () = interrupted() => {}
    }
    presenter.leave("demo over").await;
    for bot in bots {
        bot.leave("demo over").await;
    }
    host.shutdown("the demo is over").await;
    println!("demo over");
    Ok(())
}

/// The demo's presenter: standing within reach of the board's "next"
/// button of the built-in room.
async fn demo_presenter(host: &Host) -> Result<actors::ClientHandle> {
    let room = world::scene::conference_room();
    let board = room
        .boards
        .values()
        .next()
        .context("the built-in room has a board")?;
    let button = board.button_world(world::objects::slideboard::BoardAction::Next);
    let at = glam::Vec3::new(button.x, 0.0, button.z) + board.normal_world() * 0.5;
    let mut opts = JoinOptions::new(host.ws_url(), "Presenter");
    opts.start = Viewpoint::new(at, std::f32::consts::PI);
    Ok(actors::join(opts).await?)
}

/// Every 8 s the presenter presses "next", and after the last slide goes
/// back to the first; each outcome is printed.
async fn present(acts: actors::acts::Acts) {
    use world::objects::{Intent, SlideTo};
    let mut tick = tokio::time::interval(Duration::from_secs(8));
    tick.tick().await;
    loop {
        tick.tick().await;
        let room = acts.room();
        let Some((id, board)) = room.boards.iter().next() else {
            return;
        };
        let intent = if board.current + 1 >= board.slide_count() {
            Intent::Slide {
                board: id.clone(),
                to: SlideTo::Index(0),
            }
        } else {
            let sensor = format!("{id}.next");
            match room.sensor(&sensor) {
                Some(s) => Intent::Touch {
                    sensor,
                    point: s.position,
                    normal: s.normal,
                },
                None => return,
            }
        };
        match acts.act(intent).await {
            Some(net::Outcome::Applied { object, version }) => {
                let slide = acts.room().boards.get(&object).map_or(0, |b| b.current + 1);
                println!("Presenter: {object} on slide {slide} (version {version})");
            }
            Some(net::Outcome::Refused { message, .. }) => println!("Presenter refused: {message}"),
            None => return,
        }
    }
}

async fn load(a: LoadArgs) -> Result<()> {
    let mut cfg = actors::load::LoadConfig {
        url: a.url,
        also: a.also,
        floor: a.floor,
        floor_pid: a.floor_pid,
        clients: a.clients,
        talkers: a.talkers,
        actors: a.actors.min(a.clients.saturating_sub(a.talkers)),
        duration: seconds(a.duration, "--duration")?,
        warmup: Duration::from_secs_f64(a.warmup.max(0.0)),
        rate_hz: a.rate,
        spacing_m: a.spacing,
        token: a.token,
        seed: a.seed,
        near_m: a.near,
        ..actors::load::LoadConfig::default()
    };
    if let Some(n) = a.load_threads {
        cfg.threads = n;
    }
    let report = actors::load::run(&cfg).await?;
    print!("{}", report.summary());
    if let Some(path) = &a.report {
        let json = serde_json::to_string_pretty(&report)?;
        std::fs::write(path, json + "\n")
            .with_context(|| format!("cannot write the report to {}", path.display()))?;
    }
    Ok(())
}

fn reckon(a: &ReckonArgs) -> Result<()> {
    use world::reckon::Model;
    use world::reckon::sim::{Link, Trajectory, simulate};
    let policy = a.reckoning.policy()?;
    if !(0.0..=1.0).contains(&a.loss) || a.latency_ms < 0.0 || a.jitter_ms < 0.0 {
        bail!("--loss must lie in 0..1 and --latency-ms, --jitter-ms must not be negative");
    }
    let traj = match a.trajectory.strip_prefix("synthetic:") {
        Some(spec) => Trajectory::synthetic(spec).map_err(anyhow::Error::msg)?,
        None => match a.seconds {
            Some(secs) => looped(&a.trajectory, secs)?,
            None => {
                let clip = world::bvh::Clip::load(
                    std::path::Path::new(&a.trajectory),
                    world::bvh::Units::Auto,
                )
                .with_context(|| format!("cannot read the trajectory {}", a.trajectory))?;
                Trajectory::from_clip(&clip, 60.0)
            }
        },
    };
    let models: Vec<Model> = if a.model == "all" {
        Model::ALL.to_vec()
    } else {
        vec![a.model.parse().map_err(anyhow::Error::msg)?]
    };
    let link = Link {
        latency_s: a.latency_ms / 1000.0,
        jitter_s: a.jitter_ms / 1000.0,
        loss: a.loss,
        seed: a.seed,
    };
    let results: Vec<_> = models
        .into_iter()
        .map(|m| simulate(&traj, m, policy, link, &actors::wire_len))
        .collect();
    if a.json {
        println!("{}", serde_json::to_string_pretty(&results)?);
        return Ok(());
    }
    println!(
        "{:7} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9}",
        "model",
        "upd/s",
        "bytes/s",
        "pos95 m",
        "posmax m",
        "head95 °",
        "headmax °",
        "loco95 m",
        "lhead95 °",
        "jump m"
    );
    for m in &results {
        println!(
            "{:7} {:9.2} {:9.0} {:9.3} {:9.3} {:9.2} {:9.2} {:9.3} {:9.2} {:9.4}",
            m.model,
            m.updates_per_s,
            m.bytes_per_s,
            m.pos_err_p95_m,
            m.pos_err_max_m,
            m.heading_err_p95_deg,
            m.heading_err_max_deg,
            m.loco_err_p95_m,
            m.loco_heading_err_p95_deg,
            m.max_jump_per_frame_m
        );
    }
    Ok(())
}

/// A BVH clip looped for `secs` at 60 Hz, exactly as `join --drive bvh:`
/// walks it.
fn looped(path: &str, secs: f64) -> Result<world::reckon::sim::Trajectory> {
    let driver = Driver::bvh(std::path::Path::new(path))?;
    let start = Viewpoint::new(glam::Vec3::ZERO, 0.0);
    let n = (secs * 60.0).max(1.0) as u64;
    let samples = (0..=n)
        .map(|k| {
            let t = k as f64 / 60.0;
            let vp = driver.viewpoint_at(start, t as f32);
            world::reckon::estimate::Sample {
                t_s: t,
                pos: vp.pos_world,
                heading: vp.heading,
            }
        })
        .collect();
    Ok(world::reckon::sim::Trajectory { samples })
}
