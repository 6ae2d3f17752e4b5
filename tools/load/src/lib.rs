//! `livingspace load`: many simulated participants in one process, and the
//! figures a host is judged by (issue 8, docs/load.md). A measuring tool,
//! not part of the product: the `livingspace` binary's `load` subcommand
//! runs it, and the floor it compares a host with — a bare relay — is this
//! crate's example (`cargo run --release -p livingspace-load --example
//! floor`).
//!
//! What it may use: `world`, `net` and `audio` freely (it is a client like
//! any other: the real codec, the real pilot, the real voice path), and
//! `actors` only through that crate's root (`actors::{HostStats, Usage,
//! usage, OverrunKinds, mend_url, READ_BUFFER, JoinError}`), never a module
//! path: the host's insides are not the load tool's business.
//!
//! A participant here is lean — one task, no actors — but it speaks the
//! real protocol through the real codec (`net`) and moves by the real
//! pilot's dead reckoning (`world::reckon::PilotReckoner`, direct control,
//! as `join --drive` bots do) along varied paths of `world::drive`
//! segments ([`walk`]). Some talk, with the real voice path
//! (`audio::phone`: a simulated source, Opus), and some stand at the
//! slideboard and press its buttons (intents). The same walkers can be run
//! against the floor in the same command, for the figure to compare with.
//!
//! Relay latency is the receiver's clock at receipt minus the state's
//! `time_us`: every participant of a run takes `time_us` from one clock of
//! this process, and sends a state the moment its pilot makes it, so that
//! difference is send to receipt with no clock offset to estimate.
//!
//! The participants are spread over several threads (`threads`, one per
//! core by default), each a current-thread runtime holding every n-th
//! participant: one thread saturates near a thousand participants, and a
//! saturated load process would send less than it was asked to and take
//! its own lateness for the server's. Whether it kept up is in the report:
//! how many updates the walkers sent for the course changes their paths
//! asked for, and how late participants woke for their timers.
//!
//! Layout (each module uses only those listed above it):
//! - `machine`: the whole machine's CPU times from `/proc/stat`.
//! - [`stats`]: the latency histogram and the report, plain code.
//! - [`walk`]: the walkers' paths, plain code over `world::drive`.
//! - `config`: what a run is asked to do ([`LoadConfig`]) and its errors.
//! - `shared`: the counters a run's participants add to; server and role.
//! - `probe`: the servers' counters (`/stats`, `/proc`) at the window's ends.
//! - `participant`: one simulated participant, joining and living.
//! - `run`: a run, its participants on their threads, and the report.

mod config;
mod machine;
mod participant;
mod probe;
mod run;
mod shared;
pub mod stats;
pub mod walk;

pub use config::{LoadConfig, LoadError};
pub use machine::MachineFigures;
pub use probe::host_stats;
pub use run::run;
pub use stats::{LoadReport, RunReport};
