//! `livingspace demo`: a host and a few simulated participants in one
//! process, so there is something to look at in the viewer: bots walk in
//! circles humming their own notes, each in a body of its own (the
//! default avatar recoloured, taller or shorter, broader or slighter), a
//! presenter moves the slideboard on every 8 s, and the zone's figures are
//! printed every 5 s until `--duration` is over or Ctrl-C. Everything it runs is in memory (the
//! host keeps no store); it touches the network only on `--bind`.

use std::net::SocketAddr;
use std::time::Duration;

use actors::{Host, HostConfig, JoinOptions};
use anyhow::{Context, Result};
use clap::Args;
use world::{Driver, Viewpoint};

use super::{VIEWER_PAGE, after, announce, interrupted, seconds};

#[derive(Args)]
pub struct DemoArgs {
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

impl DemoArgs {
    /// How long to run, if told: a positive number of seconds.
    pub fn duration(&self) -> Result<Option<Duration>> {
        self.duration.map(|d| seconds(d, "--duration")).transpose()
    }

    /// The demo's host: the built-in room and the viewer page, on `--bind`.
    pub fn host_config(&self) -> HostConfig {
        HostConfig {
            bind: self.bind,
            viewer_page: Some(VIEWER_PAGE),
            ..HostConfig::default()
        }
    }
}

const BOT_NAMES: [&str; 8] = [
    "Ada", "Brian", "Chen", "Dana", "Emeka", "Fatima", "Goran", "Hana",
];

pub async fn run(a: DemoArgs) -> Result<()> {
    let duration = a.duration()?;
    let host = Host::start(a.host_config()).await?;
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
        // Each wears a body of its own: the default avatar in other
        // colours, heights and builds.
        let avatar = world::hanim::default_variant(i);
        let height = world::hanim::parse(avatar.as_bytes(), &name)
            .map(|a| a.measures().standing_height)
            .context("a variant of the default avatar loads")?;
        opts.avatar = Some(avatar.into_bytes());
        println!(
            "{name} walks {} humming {} Hz, {height:.2} m tall",
            opts.driver,
            hz.round()
        );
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
async fn present(acts: actors::Acts) {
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
