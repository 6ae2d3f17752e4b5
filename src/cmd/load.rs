//! `livingspace load`: loads a host (or a cluster's hosts) with simulated
//! participants and measures it: relay latency, voice, bytes, errors, the
//! host's CPU and memory (docs/load.md). The work is the `load` crate (tools/load); this
//! checks the flags, prints the summary and may write the JSON report.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context, Result};
use clap::Args;
use load::LoadConfig;

use super::seconds;

#[derive(Args)]
pub struct LoadArgs {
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
    /// `cargo run --release -p livingspace-load --example floor`), for the figure to compare.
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

impl LoadArgs {
    /// The run's configuration, checked: the actors at the board are at
    /// most the participants who do not talk.
    pub fn config(&self) -> Result<LoadConfig> {
        let mut cfg = LoadConfig {
            url: self.url.clone(),
            also: self.also.clone(),
            floor: self.floor.clone(),
            floor_pid: self.floor_pid,
            clients: self.clients,
            talkers: self.talkers,
            actors: self.actors.min(self.clients.saturating_sub(self.talkers)),
            duration: seconds(self.duration, "--duration")?,
            warmup: Duration::try_from_secs_f64(self.warmup)
                .ok()
                .with_context(|| {
                    format!(
                        "--warmup must be zero or a positive number of seconds, not {}",
                        self.warmup
                    )
                })?,
            rate_hz: self.rate,
            spacing_m: self.spacing,
            token: self.token.clone(),
            seed: self.seed,
            near_m: self.near,
            ..LoadConfig::default()
        };
        if let Some(n) = self.load_threads {
            cfg.threads = n;
        }
        Ok(cfg)
    }
}

pub async fn run(a: LoadArgs) -> Result<()> {
    let cfg = a.config()?;
    let report = load::run(&cfg).await?;
    print!("{}", report.summary());
    if let Some(path) = &a.report {
        let json = serde_json::to_string_pretty(&report)?;
        std::fs::write(path, json + "\n")
            .with_context(|| format!("cannot write the report to {}", path.display()))?;
    }
    Ok(())
}
