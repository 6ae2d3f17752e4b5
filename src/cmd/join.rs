//! `livingspace join`: one participant. It checks the flags into
//! `actors::JoinOptions` (reading and checking the avatar to wear and the
//! script, choosing the microphone and speakers), joins, runs the script
//! beside a watch that prints who comes and goes, leaves after
//! `--duration` or on Ctrl-C, and may write the JSON report. It reads the
//! avatar, script, BVH and WAV files named, writes the report and any
//! recording, and opens the sound devices in a build with `device`.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use actors::{ClientEvent, ClientHandle, JoinOptions, Report};
use anyhow::{Context, Result, bail};
use clap::Args;
use world::{Driver, Viewpoint};

use super::{after, interrupted, seconds};

#[derive(Args)]
pub struct JoinArgs {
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
    /// The session's moderator token (`host --moderator-token`): join as a
    /// moderator.
    #[arg(long, value_name = "SECRET")]
    moderator_token: Option<String>,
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
    /// The avatar to wear (H-Anim VRML97 .wrl/.wrz or X3D .x3d, VRM .vrm,
    /// or a skinned glTF .glb/.gltf, at most 4 MiB); without it you wear
    /// the host's default avatar.
    #[arg(long)]
    avatar: Option<PathBuf>,
    /// A timeline of actions, one a line: SECONDS ACTION, e.g. `1.5 slide
    /// next`, `2 sit`, `3 touch board.next`, `4 stroke 0.1,0.1 0.9,0.9`,
    /// `5 wave`; `#` starts a comment (docs/report.md lists them all).
    #[arg(long)]
    script: Option<PathBuf>,
    /// Slide images (PNG or JPEG, at most 8 MiB and 4096 × 4096 each) to
    /// bring: uploaded after joining and made the first board's deck, in
    /// the order given. Needs a moderator, or the floor, where the meeting
    /// has moderators.
    #[arg(long, num_args = 1.., value_name = "FILE")]
    slides: Vec<PathBuf>,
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

/// A join's flags, checked and read: what to join with, how long to stay,
/// the script's file and text, where to write the report.
pub struct Plan {
    opts: JoinOptions,
    duration: Option<Duration>,
    /// The script as named on the command line, and its text.
    script: Option<(String, String)>,
    report: Option<PathBuf>,
    /// The slide images to bring, read and checked.
    slides: Vec<actors::SlideFile>,
}

impl JoinArgs {
    /// Checks every flag in turn (the first bad one is the error), reading
    /// the avatar and the script; says which avatar is worn and, in a
    /// build without devices, that voice is off when neither side is set.
    pub fn plan(self) -> Result<Plan> {
        let duration = self
            .duration
            .map(|d| seconds(d, "--duration"))
            .transpose()?;
        let mut opts = JoinOptions::new(self.url, self.name);
        opts.fallback = self.fallback;
        opts.token = self.token;
        opts.moderator_token = self.moderator_token;
        opts.password = self.password;
        opts.driver = self.drive;
        opts.start = self.start;
        if let Some(path) = &self.avatar {
            opts.avatar = Some(avatar_file(path)?);
        }
        let script = self
            .script
            .as_ref()
            .map(|p| {
                std::fs::read_to_string(p)
                    .with_context(|| format!("cannot read the script {}", p.display()))
                    .map(|text| (p.display().to_string(), text))
            })
            .transpose()?;
        let slides = self
            .slides
            .iter()
            .map(|p| slide_file(p))
            .collect::<Result<Vec<_>>>()?;
        opts.mic = parse_mic(self.mic.as_deref())?;
        opts.speaker = parse_speaker(self.speaker.as_deref())?;
        #[cfg(not(feature = "device"))]
        if opts.mic.is_none() && opts.speaker.is_none() {
            println!("voice is off: {NO_DEVICES}");
        }
        Ok(Plan {
            opts,
            duration,
            script,
            report: self.report,
            slides,
        })
    }
}

pub async fn run(a: JoinArgs) -> Result<()> {
    let plan = a.plan()?;
    let mut handle = actors::join(plan.opts).await?;
    let started = Instant::now();
    let script = match plan.script {
        Some((file, text)) => {
            let board = handle
                .welcome()
                .room
                .boards
                .keys()
                .next()
                .cloned()
                .unwrap_or_default();
            actors::parse_script(&text, &board).map_err(|e| anyhow::anyhow!("{file}: {e}"))?
        }
        None => Vec::new(),
    };
    if !plan.slides.is_empty() {
        let w = handle.welcome();
        let board =
            w.room.boards.keys().next().cloned().ok_or_else(|| {
                anyhow::anyhow!("--slides: this room has no board to show them on")
            })?;
        let version = actors::bring_slides(
            &handle.acts(),
            &handle.report().host,
            &w.resume_token,
            &board,
            &plan.slides,
        )
        .await
        .map_err(|e| anyhow::anyhow!("--slides: {e}"))?;
        println!(
            "slides: {} image(s) on board '{board}' (version {version})",
            plan.slides.len()
        );
    }
    let acting = actors::run_script(handle.acts(), script, started);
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
        () = after(plan.duration) => handle.leave("duration over").await,
        () = interrupted() => handle.leave("interrupted").await,
        report = acting => report,
    };
    write_report(&report, plan.report.as_deref())?;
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

/// Waits for the client's connection to end, printing who comes and goes.
async fn watch(handle: &mut ClientHandle) -> String {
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
            Some(ClientEvent::Chat(m)) => {
                let me = handle.id();
                let to = match m.to {
                    None => String::new(),
                    Some(to) if to == me => " (to you)".to_string(),
                    Some(to) => format!(" (to avatar {to})"),
                };
                // One line a message: a newline in it is shown, not obeyed.
                println!("chat {}{to}: {}", m.name, m.text.escape_debug());
            }
            Some(ClientEvent::Meeting(s)) => {
                if let Some(notice) = &s.notice {
                    println!("meeting: {notice}");
                }
                if !s.hands.is_empty() {
                    println!("meeting: hands up {:?}", s.hands);
                }
            }
            Some(ClientEvent::Place(Some(place))) => println!("now in place {place}"),
            Some(ClientEvent::Place(None)) => println!("now in no place"),
            None => {}
        }
    }
}

fn write_report(report: &Report, path: Option<&Path>) -> Result<()> {
    let Some(path) = path else { return Ok(()) };
    let json = serde_json::to_string_pretty(report)?;
    std::fs::write(path, json + "\n")
        .with_context(|| format!("cannot write the report to {}", path.display()))
}

/// Reads and checks a slide image before it is uploaded, so a bad one is
/// named here with its reason (the host checks it again).
fn slide_file(path: &Path) -> Result<actors::SlideFile> {
    let bytes = std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
    world::objects::picture::check(&bytes)
        .map_err(|e| anyhow::anyhow!("--slides {}: {e}", path.display()))?;
    let name = path.file_stem().map_or_else(
        || path.display().to_string(),
        |s| s.to_string_lossy().into_owned(),
    );
    Ok(actors::SlideFile { name, bytes })
}

/// Reads and checks an avatar file before it is sent, so a bad one is
/// reported here, with the loader's reason, rather than by the host.
fn avatar_file(path: &Path) -> Result<Vec<u8>> {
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
