//! What can go wrong between a host and the cluster, and the check of the
//! names that become subject tokens. Imports nothing else of the crate but `cluster::limits`.

use crate::cluster::limits::{CLUSTER_FORMAT, IDS_BUCKET, LOG_FORMAT, MAX_BUS_BYTES};

#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ClusterError {
    #[error(
        "bad {what} '{value}': use 1 to 64 letters, digits, '-' or '_' (it becomes part of a NATS subject)"
    )]
    BadName { what: &'static str, value: String },
    #[error(
        "cannot reach the NATS server at {url}: {reason} (is nats-server running with -js? start one with `nats-server -js -sd DIR`)"
    )]
    Connect { url: String, reason: String },
    #[error(
        "JetStream is not answering at {url}: {reason} (start nats-server with -js to enable it)"
    )]
    JetStream { url: String, reason: String },
    #[error("cannot reserve avatar ids in the NATS KV bucket {IDS_BUCKET}: {0}")]
    Ids(String),
    #[error("cannot subscribe to {subject}: {reason}")]
    Subscribe { subject: String, reason: String },
    #[error("bus message of {0} bytes, over the limit of {MAX_BUS_BYTES}")]
    TooLarge(usize),
    #[error("undecodable bus message: {0}")]
    Malformed(String),
    #[error(
        "bus message of cluster format {theirs} from host '{host}', this host reads {CLUSTER_FORMAT}: run matching livingspace builds"
    )]
    Format { host: String, theirs: u16 },
    #[error("bus message from host '{host}' holds a bad value: {reason}")]
    BadValue { host: String, reason: String },
    #[error(
        "an entry of the zone's log in format {theirs}, this host reads {LOG_FORMAT}: run matching livingspace builds"
    )]
    LogFormat { theirs: u16 },
    #[error(
        "zone '{zone}' is served from the world {theirs_file} (sha256 {theirs_hash}), and this host loads {ours_file} (sha256 {ours_hash}): every host of a zone must load the same world file; start this host with that one (--world), or, to give the zone a new world, stop all its hosts and delete its log and records (nats stream rm LIVINGSPACE_LOG_{zone}; nats kv del livingspace-rooms {zone}; nats kv del livingspace-rooms {zone}.world)"
    )]
    WorldMismatch {
        zone: String,
        ours_file: String,
        ours_hash: String,
        theirs_file: String,
        theirs_hash: String,
    },
    #[error(
        "zone '{zone}' holds a member whose connection dropped for {theirs_s} s (--resume-window), and this host would for {ours_s} s: every host of a zone must hold members as long, since a member may resume on any of them; start this host with --resume-window {theirs_s}, or, to change the zone's window, stop all its hosts and delete the record (nats kv del livingspace-rooms {zone}.resume_window_ms)"
    )]
    ResumeWindowMismatch {
        zone: String,
        ours_s: f64,
        theirs_s: f64,
    },
}

/// Checks a host id or zone name: it becomes one token of a subject.
pub fn check_name(what: &'static str, value: &str) -> Result<(), ClusterError> {
    let ok = (1..=64).contains(&value.len())
        && value
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_');
    if ok {
        Ok(())
    } else {
        Err(ClusterError::BadName {
            what,
            value: value.to_string(),
        })
    }
}

impl ClusterError {
    /// A JetStream call at `url` that failed with `e`.
    pub(crate) fn jetstream(url: &str, e: &dyn std::fmt::Display) -> Self {
        Self::JetStream {
            url: url.to_string(),
            reason: e.to_string(),
        }
    }
}
