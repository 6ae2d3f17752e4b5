//! `livingspace`: host a conferencing session, join one, or run the demo.
//!
//! A thin shell over the crates: it parses arguments, starts an actix system
//! and calls into `actors`. `anyhow` lives here and nowhere else.

mod cmd;

use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::Duration;

use actors::{ClientEvent, Host, HostConfig, JoinOptions, Report};
use anyhow::{Context, Result, bail};
use clap::{Args, Parser, Subcommand};
use cmd::{
    VIEWER_PAGE, after, animate, announce, avatar, host, interrupted, load, reckon, seconds,
};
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
    Host(host::HostArgs),
    /// Join a session as a participant.
    Join(JoinArgs),
    /// Run a host and a few simulated participants in one process.
    Demo(DemoArgs),
    /// Measure dead reckoning on a trajectory: updates sent and the drones'
    /// error, per prediction model.
    Reckon(reckon::ReckonArgs),
    /// Render a motion of an avatar to BVH and measure it.
    Animate(animate::AnimateArgs),
    /// Tools for H-Anim avatar files.
    #[command(subcommand)]
    Avatar(avatar::AvatarCmd),
    /// Load a host with simulated participants and measure it: relay
    /// latency, voice, bytes, errors, the host's CPU and memory
    /// (docs/load.md).
    Load(load::LoadArgs),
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

fn main() -> Result<()> {
    let cli = Cli::parse();
    if let Cmd::Avatar(a) = &cli.cmd {
        return avatar::run(a);
    }
    cmd::init_logging();
    actix_rt::System::new().block_on(async move {
        match cli.cmd {
            Cmd::Host(a) => host::run(a).await,
            Cmd::Join(a) => join(a).await,
            Cmd::Demo(a) => demo(a).await,
            Cmd::Reckon(a) => reckon::run(&a),
            Cmd::Animate(a) => animate::run(a),
            Cmd::Load(a) => load::run(a).await,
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
