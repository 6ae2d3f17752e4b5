//! What a run is asked to do, and why it could not.

use std::time::Duration;

/// What to run.
#[derive(Debug, Clone)]
pub struct LoadConfig {
    /// The host's WebSocket URL.
    pub url: String,
    /// More hosts serving the same zone (a cluster, docs/cluster.md):
    /// participant `i` joins the `i`-th of `url` and these, in turn, and
    /// the hosts' figures are summed.
    pub also: Vec<String>,
    /// The floor's (a bare relay), to run the same walkers against after
    /// the host.
    pub floor: Option<String>,
    /// The floor's process id, for its CPU and memory.
    pub floor_pid: Option<u32>,
    pub clients: usize,
    /// How many of them talk.
    pub talkers: usize,
    /// How many of them stand at the slideboard and press its buttons.
    pub actors: usize,
    /// The measured window.
    pub duration: Duration,
    /// Time after everyone has joined before measuring starts.
    pub warmup: Duration,
    /// Course changes (so updates) per walker per second, on average.
    pub rate_hz: f32,
    /// Floor area per walker: they walk a square of side
    /// `spacing_m * sqrt(clients)`.
    pub spacing_m: f32,
    pub token: Option<String>,
    /// Seeds the walks: the same seed, the same paths.
    pub seed: u64,
    /// Most participants connecting at once.
    pub join_concurrency: usize,
    /// How often each presenter presses the board's "next".
    pub press_every: Duration,
    /// The host's full-rate band (`near_m` of its world's `[interest]`):
    /// relay latency counts the receivers this close to the sender, which
    /// the host sends every update at once; farther ones get held-back
    /// states by design, counted apart.
    pub near_m: f32,
    /// Threads the participants run on (each a current-thread runtime with
    /// its share of them).
    pub threads: usize,
}

impl Default for LoadConfig {
    fn default() -> Self {
        Self {
            url: "ws://127.0.0.1:7878/ws".into(),
            also: Vec::new(),
            floor: None,
            floor_pid: None,
            clients: 200,
            talkers: 0,
            actors: 0,
            duration: Duration::from_secs(60),
            warmup: Duration::from_secs(5),
            rate_hz: 3.0,
            spacing_m: 4.0,
            token: None,
            seed: 1,
            join_concurrency: 32,
            press_every: Duration::from_secs(5),
            near_m: world::interest::Interest::default().near_m,
            threads: std::thread::available_parallelism().map_or(1, usize::from),
        }
    }
}

#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum LoadError {
    #[error("{0}")]
    Config(String),
    #[error("bad URL: {0}")]
    Url(#[from] actors::JoinError),
    #[error("nobody could join {url}: {first}")]
    NobodyJoined { url: String, first: String },
    #[error("cannot start the load's threads: {0}")]
    Thread(#[source] std::io::Error),
}
