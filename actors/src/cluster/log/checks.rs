//! What every host of a zone must agree on before it takes anyone in: the
//! world it loads ([`WorldId`], the SHA-256 of its room) and how long it
//! holds an away member for a resume. The zone's first host records each
//! in the rooms KV bucket; every later host checks its own against the
//! record, and is refused on a difference. Touches that bucket (opened by
//! `open`) and the cluster's errors only.

use std::time::Duration;

use async_nats::jetstream;
use serde::{Deserialize, Serialize};
use world::objects::Room;

use crate::cluster::error::ClusterError;

/// Which world a zone's hosts load: the SHA-256 of the room the world file
/// describes (as parsed, so two copies of one file agree wherever they
/// lie) and the file's name, for messages. The zone's first host records
/// it (key `ZONE.world` in the rooms bucket, `ROOMS_BUCKET`); a host with
/// another world is refused at start, before it takes anyone in, since it
/// would apply the zone's log to another room.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct WorldId {
    pub sha256: String,
    pub file: String,
}

impl WorldId {
    #[must_use]
    pub fn of(room: &Room, file: &str) -> Self {
        use sha2::{Digest, Sha256};
        let bytes = postcard::to_allocvec(room).unwrap_or_default();
        Self {
            sha256: Sha256::digest(&bytes)
                .iter()
                .map(|b| format!("{b:02x}"))
                .collect(),
            file: file.to_string(),
        }
    }

    /// This host (`self`) may serve a zone recorded as `theirs`.
    pub fn check(&self, zone: &str, theirs: &WorldId) -> Result<(), ClusterError> {
        if self.sha256 == theirs.sha256 {
            return Ok(());
        }
        Err(ClusterError::WorldMismatch {
            zone: zone.to_string(),
            ours_file: self.file.clone(),
            ours_hash: self.sha256.clone(),
            theirs_file: theirs.file.clone(),
            theirs_hash: theirs.sha256.clone(),
        })
    }
}

/// Records `ours` under `key` if nothing is there yet, else returns what
/// is (of two first hosts at once, one creates it and the other reads it).
async fn recorded_or(
    kv: &jetstream::kv::Store,
    key: &str,
    ours: Vec<u8>,
    url: &str,
) -> Result<Option<Vec<u8>>, ClusterError> {
    let js_err = |e: &dyn std::fmt::Display| ClusterError::jetstream(url, e);
    for _ in 0..3 {
        if let Some(found) = kv.get(key).await.map_err(|e| js_err(&e))? {
            return Ok(Some(found.to_vec()));
        }
        if kv.create(key, ours.clone().into()).await.is_ok() {
            return Ok(None);
        }
    }
    Err(js_err(&format!("cannot read or record {key}")))
}

/// Records the zone's world if none is, else checks this host's against
/// it.
pub(super) async fn check_world(
    kv: &jetstream::kv::Store,
    zone: &str,
    ours: &WorldId,
    url: &str,
) -> Result<(), ClusterError> {
    let bytes = postcard::to_allocvec(ours).unwrap_or_default();
    match recorded_or(kv, &format!("{zone}.world"), bytes, url).await? {
        Some(found) => {
            let theirs: WorldId = postcard::from_bytes(&found)
                .map_err(|e| ClusterError::Malformed(format!("the zone's world record: {e}")))?;
            ours.check(zone, &theirs)
        }
        None => {
            tracing::info!(zone, world = %ours.file, sha256 = %ours.sha256, "this host recorded the zone's world");
            Ok(())
        }
    }
}

/// Records how long the zone holds an away member for a resume (key
/// `ZONE.resume_window_ms`, milliseconds in decimal) if no host has yet,
/// else checks this host's against it: a member resumes on any host of
/// the zone, so each must hold it as long.
pub(super) async fn check_resume_window(
    kv: &jetstream::kv::Store,
    zone: &str,
    ours: Duration,
    url: &str,
) -> Result<(), ClusterError> {
    let ours_ms = u64::try_from(ours.as_millis()).unwrap_or(u64::MAX);
    let key = format!("{zone}.resume_window_ms");
    match recorded_or(kv, &key, ours_ms.to_string().into_bytes(), url).await? {
        Some(found) => {
            let theirs_ms: u64 = std::str::from_utf8(&found)
                .ok()
                .and_then(|t| t.trim().parse().ok())
                .ok_or_else(|| {
                    ClusterError::Malformed(format!("the zone's {key} record is not a number"))
                })?;
            resume_windows_agree(zone, ours_ms, theirs_ms)
        }
        None => {
            tracing::info!(
                zone,
                resume_window_ms = ours_ms,
                "this host recorded the zone's resume window"
            );
            Ok(())
        }
    }
}

/// This host's resume window (`ours_ms`) against the zone's.
pub fn resume_windows_agree(zone: &str, ours_ms: u64, theirs_ms: u64) -> Result<(), ClusterError> {
    if ours_ms == theirs_ms {
        return Ok(());
    }
    #[allow(clippy::cast_precision_loss)]
    let secs = |ms: u64| ms as f64 / 1e3;
    Err(ClusterError::ResumeWindowMismatch {
        zone: zone.to_string(),
        ours_s: secs(ours_ms),
        theirs_s: secs(theirs_ms),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_world_is_known_by_its_room_not_its_files_name() {
        let room = world::scene::conference_room();
        let ours = WorldId::of(&room, "a.toml");
        assert!(ours.check("main", &WorldId::of(&room, "b.toml")).is_ok());
        let mut other = room;
        other.name = "Another".into();
        let theirs = WorldId::of(&other, "b.toml");
        let e = ours.check("main", &theirs).unwrap_err().to_string();
        assert!(
            e.contains("a.toml") && e.contains("b.toml") && e.contains(&theirs.sha256),
            "{e}"
        );
        assert!(e.contains("LIVINGSPACE_LOG_main"), "{e}");
    }

    #[test]
    fn hosts_of_a_zone_hold_dropped_members_as_long() {
        assert!(resume_windows_agree("main", 30_000, 30_000).is_ok());
        let e = resume_windows_agree("main", 500, 30_000)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("for 30 s") && e.contains("for 0.5 s") && e.contains("--resume-window 30"),
            "{e}"
        );
        assert!(e.contains("main.resume_window_ms"), "{e}");
    }
}
