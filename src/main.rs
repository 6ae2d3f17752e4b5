//! `livingspace`: host a conferencing session, join one, or run the demo.
//!
//! A thin shell over the crates: it parses arguments and hands each
//! subcommand to its module in `cmd` (its flags, their checks, its run),
//! on an actix system for those that need one; `avatar` runs without.
//! `anyhow` lives in this binary and nowhere else.

mod cmd;

use anyhow::Result;
use clap::{CommandFactory, Parser, Subcommand};
use cmd::{animate, avatar, demo, host, join, load, reckon, store};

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
    Join(join::JoinArgs),
    /// Run a host and a few simulated participants in one process.
    Demo(demo::DemoArgs),
    /// Measure dead reckoning on a trajectory: updates sent and the drones'
    /// error, per prediction model.
    Reckon(reckon::ReckonArgs),
    /// Render a motion of an avatar to BVH and measure it.
    Animate(animate::AnimateArgs),
    /// Tools for avatar files (H-Anim, VRM, glTF).
    #[command(subcommand)]
    Avatar(avatar::AvatarCmd),
    /// Load a host with simulated participants and measure it: relay
    /// latency, voice, bytes, errors, the host's CPU and memory
    /// (docs/load.md).
    Load(load::LoadArgs),
    /// A stopped host's store: check it, or back it up.
    #[command(subcommand)]
    Store(store::StoreCmd),
}

fn main() -> Result<()> {
    // `host --config FILE` is the file's flags, then the command line's.
    let cli = Cli::command();
    let host = cli
        .find_subcommand("host")
        .expect("the host subcommand exists");
    let cli = Cli::parse_from(cmd::config::expand(std::env::args_os().collect(), host)?);
    if let Cmd::Avatar(a) = &cli.cmd {
        return avatar::run(a);
    }
    if let Cmd::Store(s) = &cli.cmd {
        return store::run(s);
    }
    cmd::init_logging();
    actix_rt::System::new().block_on(async move {
        match cli.cmd {
            Cmd::Host(a) => host::run(a).await,
            Cmd::Join(a) => join::run(a).await,
            Cmd::Demo(a) => demo::run(a).await,
            Cmd::Reckon(a) => reckon::run(&a),
            Cmd::Animate(a) => animate::run(a),
            Cmd::Load(a) => load::run(a).await,
            Cmd::Avatar(_) | Cmd::Store(_) => unreachable!("handled before the runtime starts"),
        }
    })
}
