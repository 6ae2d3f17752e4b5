//! The subcommands, one module each: its clap arguments, their checks and
//! its `run`. What more than one of them needs is here: logging, the dead
//! reckoning flags, the embedded viewer page, and waiting for Ctrl-C or a
//! duration.
//!
//! Layout (each may use `world`, `audio`, `net`, `actors` and this module):
//! - `host`: `livingspace host`, one conferencing session.
//! - `join`: `livingspace join`, one participant.
//! - `demo`: `livingspace demo`, a host and simulated participants.
//! - `reckon`: `livingspace reckon`, dead reckoning measured on a trajectory.
//! - `animate`: `livingspace animate`, a motion rendered to BVH.
//! - `avatar`: `livingspace avatar inspect`, what an avatar file holds;
//!   `avatar convert`, the file as a skinned glTF binary.
//! - `load`: `livingspace load`, a host loaded with simulated participants.
//! - `store`: `livingspace store check` and `store backup`, a host's store.
//! - `config`: `host --config FILE`, the host's flags from a TOML file.

pub mod animate;
pub mod avatar;
pub mod config;
pub mod demo;
pub mod host;
pub mod join;
pub mod load;
pub mod reckon;
pub mod store;

use std::time::Duration;

use actors::Host;
use anyhow::{Context, Result, bail};
use clap::Args;
use world::reckon::Policy;

/// Logs go to stderr, coloured on a terminal; `RUST_LOG` overrides the
/// default filter.
pub fn init_logging() {
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| "warn,actors=info,livingspace=info".into()),
        )
        .init();
}

/// A zone's dead-reckoning policy, for `host` and for `reckon`.
#[derive(Args)]
pub struct ReckoningArgs {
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

impl ReckoningArgs {
    /// The policy, each figure checked to be a positive number.
    pub fn policy(&self) -> Result<Policy> {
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

/// A flag's seconds as a duration, refused unless positive and finite.
pub fn seconds(s: f64, what: &str) -> Result<Duration> {
    Duration::try_from_secs_f64(s)
        .ok()
        .filter(|d| !d.is_zero())
        .with_context(|| format!("{what} must be a positive number of seconds, not {s}"))
}

/// The viewer page (src/web, plain JavaScript and canvas; the actors crate
/// embeds it and serves its modules).
pub const VIEWER_PAGE: &str = actors::VIEWER_PAGE;

/// Prints where a host listens, for participants and for the viewer.
pub fn announce(host: &Host) {
    println!(
        "livingspace host listening on {} (viewer: {})",
        host.ws_url(),
        host.viewer_url()
    );
}

/// Resolves on Ctrl-C (or SIGTERM on Unix).
pub async fn interrupted() {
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
pub async fn after(d: Option<Duration>) {
    match d {
        Some(d) => tokio::time::sleep(d).await,
        None => std::future::pending().await,
    }
}
