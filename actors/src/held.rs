//! Resume tokens that work on any host of a cluster (docs/cluster.md,
//! "Reconnecting to another host").
//!
//! A single host keeps its members' resume tokens in its roster. In a
//! cluster a member may come back to any host — its own may be dead — so
//! every membership also has a record in the JetStream KV bucket
//! [`BUCKET`], key `ZONE.ID`: which host holds it now and the SHA-256 of
//! its current token (never the token itself). A cluster token names its
//! avatar id in the clear (`ID-SECRET`, the id in hex), so the host it is
//! presented to finds the record without a search; the secret is checked
//! against the record's hash.
//!
//! Taking a membership back is a compare-and-set on the record's revision
//! that writes the new token's hash and the new host: of two hosts given
//! the same token at once, one writes first and the other's write is
//! refused ([`Claim::Lost`]), so one connection wins, wherever they are.
//!
//! The plain parts — the token's shape, the record and its coding — are
//! here with unit tests; [`Members`] is the thin async part over the
//! bucket.

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use tokio::sync::mpsc;
use world::AvatarId;

use crate::cluster::ClusterError;

/// The JetStream KV bucket of memberships.
pub const BUCKET: &str = "livingspace-members";

/// The version of [`Record`]'s shape.
pub const RECORD_FORMAT: u16 = 1;

/// A fresh cluster resume token for member `id`: its id in hex, a dash,
/// and 128 random bits from the OS-seeded generator, in hex.
#[must_use]
pub fn token(id: AvatarId) -> String {
    format!("{id:x}-{:032x}", rand::random::<u128>())
}

/// The member a cluster token names; `None` for anything not shaped like
/// one (a single host's token, or garbage: either joins afresh).
#[must_use]
pub fn token_id(token: &str) -> Option<AvatarId> {
    let (id, secret) = token.split_once('-')?;
    if id.is_empty()
        || id.len() > 16
        || secret.len() != 32
        || !secret.bytes().all(|b| b.is_ascii_hexdigit())
    {
        return None;
    }
    AvatarId::from_str_radix(id, 16).ok()
}

/// What the bucket keeps of a token: its SHA-256, in hex.
#[must_use]
pub fn token_hash(token: &str) -> String {
    Sha256::digest(token.as_bytes())
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// One membership, as the bucket holds it.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Record {
    pub format: u16,
    /// The host that holds the member now (serves it, or holds it away).
    pub host: String,
    /// [`token_hash`] of the member's current token.
    pub token_sha256: String,
}

impl Record {
    #[must_use]
    pub fn new(host: &str, token: &str) -> Self {
        Self {
            format: RECORD_FORMAT,
            host: host.to_string(),
            token_sha256: token_hash(token),
        }
    }

    /// Does `token` open this membership? (Compared without an early exit.)
    #[must_use]
    pub fn opens(&self, token: &str) -> bool {
        let (a, b) = (token_hash(token), &self.token_sha256);
        a.len() == b.len() && a.bytes().zip(b.bytes()).fold(0u8, |d, (x, y)| d | (x ^ y)) == 0
    }

    #[must_use]
    pub fn encode(&self) -> Vec<u8> {
        // Serializing these types into a Vec cannot fail.
        postcard::to_allocvec(self).unwrap_or_default()
    }

    /// `None` for bytes of another format or none at all (such a record
    /// opens nothing: the member joins afresh).
    #[must_use]
    pub fn decode(bytes: &[u8]) -> Option<Self> {
        let r: Self = postcard::from_bytes(bytes).ok()?;
        (r.format == RECORD_FORMAT).then_some(r)
    }
}

/// The bucket's key of member `id` in `zone`.
#[must_use]
pub fn key(zone: &str, id: AvatarId) -> String {
    format!("{zone}.{id}")
}

/// What came of presenting a token at this host.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Claim {
    /// The membership is this host's now, under the new token.
    Won,
    /// No record of this member (never one, or the member is gone).
    NotHeld,
    /// The member's record opens with another token now: another
    /// connection took the membership back with this one before.
    Superseded,
    /// Another connection took it back at the same moment, and won.
    Lost,
    /// The bucket did not answer.
    Failed(String),
}

/// Changes to the bucket that nobody waits for, made in their order by
/// one task.
#[derive(Debug)]
enum Write {
    /// A member admitted here afresh.
    Put { id: AvatarId, record: Record },
    /// A member gone for good: its record is deleted if `host` still holds
    /// it (another host may have taken it back meanwhile).
    Release { id: AvatarId, host: String },
}

/// The zone's memberships in the bucket.
#[derive(Debug, Clone)]
pub struct Members {
    kv: async_nats::jetstream::kv::Store,
    zone: String,
    writes: mpsc::UnboundedSender<Write>,
}

impl Members {
    /// Opens (or makes) the bucket and starts the task that writes to it.
    pub async fn open(
        client: &async_nats::Client,
        zone: &str,
        url: &str,
    ) -> Result<Self, ClusterError> {
        let js = async_nats::jetstream::new(client.clone());
        let kv = crate::cluster::kv_bucket(
            &js,
            BUCKET,
            "livingspace: which host holds each member, and its resume token's hash",
            url,
        )
        .await?;
        let (writes, mut rx) = mpsc::unbounded_channel::<Write>();
        let (store, zone_name) = (kv.clone(), zone.to_string());
        tokio::spawn(async move {
            while let Some(w) = rx.recv().await {
                match w {
                    Write::Put { id, record } => {
                        if let Err(e) = store.put(key(&zone_name, id), record.encode().into()).await
                        {
                            tracing::warn!(id, error = %e, "cannot record a membership: it cannot be resumed on another host");
                        }
                    }
                    Write::Release { id, host } => {
                        release(&store, &key(&zone_name, id), &host).await;
                    }
                }
            }
        });
        Ok(Self {
            kv,
            zone: zone.to_string(),
            writes,
        })
    }

    /// Records member `id`, admitted afresh on `host` with `token`.
    pub fn put(&self, id: AvatarId, host: &str, token: &str) {
        let record = Record::new(host, token);
        if self.writes.send(Write::Put { id, record }).is_err() {
            tracing::debug!(id, "membership writer gone; record dropped");
        }
    }

    /// Forgets member `id`, if `host` still holds it.
    pub fn release(&self, id: AvatarId, host: &str) {
        let host = host.to_string();
        if self.writes.send(Write::Release { id, host }).is_err() {
            tracing::debug!(id, "membership writer gone; release dropped");
        }
    }

    /// Takes membership `id` for `host` with `token`, handing it over to
    /// `new_token`: a compare-and-set on the record's revision, so that one
    /// claim of two made at once wins.
    pub async fn claim(&self, id: AvatarId, token: &str, new_token: &str, host: &str) -> Claim {
        use async_nats::jetstream::kv::Operation;
        let key = key(&self.zone, id);
        let entry = match self.kv.entry(key.clone()).await {
            Ok(Some(e)) if e.operation == Operation::Put => e,
            Ok(_) => return Claim::NotHeld,
            Err(e) => return Claim::Failed(e.to_string()),
        };
        match Record::decode(&entry.value) {
            Some(r) if r.opens(token) => {}
            Some(_) => return Claim::Superseded,
            None => return Claim::NotHeld,
        }
        let next = Record::new(host, new_token).encode();
        match self.kv.update(key, next.into(), entry.revision).await {
            Ok(_) => Claim::Won,
            Err(e) if e.kind() == async_nats::jetstream::kv::UpdateErrorKind::WrongLastRevision => {
                Claim::Lost
            }
            Err(e) => Claim::Failed(e.to_string()),
        }
    }
}

/// Deletes `key` if its record names `host`, with a compare-and-set on its
/// revision (so a claim by another host in between is kept).
async fn release(kv: &async_nats::jetstream::kv::Store, key: &str, host: &str) {
    use async_nats::jetstream::kv::Operation;
    let entry = match kv.entry(key.to_string()).await {
        Ok(Some(e)) if e.operation == Operation::Put => e,
        Ok(_) => return,
        Err(e) => {
            tracing::warn!(key, error = %e, "cannot read a membership to release it");
            return;
        }
    };
    if Record::decode(&entry.value).is_some_and(|r| r.host != host) {
        return;
    }
    if let Err(e) = kv.delete_expect_revision(key, Some(entry.revision)).await {
        tracing::debug!(key, error = %e, "membership not released (taken back meanwhile?)");
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_token_names_its_member_and_nothing_else_parses() {
        for id in [1u64, 1 << 20, (3 << 20) + 17, u64::MAX] {
            let t = token(id);
            assert_eq!(token_id(&t), Some(id), "{t}");
        }
        assert_ne!(token(5), token(5), "tokens are random");
        // A single host's token (32 hex digits, no id) and garbage are not
        // cluster tokens.
        for bad in [
            format!("{:032x}", 7u128),
            String::new(),
            "-".into(),
            format!("-{:032x}", 7u128),
            format!("zz-{:032x}", 7u128),
            "5-short".into(),
            format!("5-{}", "g".repeat(32)),
            format!("{}-{:032x}", "f".repeat(17), 7u128),
        ] {
            assert_eq!(token_id(&bad), None, "{bad}");
        }
    }

    #[test]
    fn a_record_opens_with_its_token_only_and_round_trips() {
        let t = token(9);
        let r = Record::new("h1", &t);
        assert!(r.opens(&t));
        assert!(!r.opens(&token(9)));
        assert!(!r.opens(""));
        assert!(!r.token_sha256.contains(t.split_once('-').unwrap().1));
        assert_eq!(Record::decode(&r.encode()), Some(r.clone()));
        let mut other = r;
        other.format = RECORD_FORMAT + 1;
        assert_eq!(Record::decode(&other.encode()), None);
        assert_eq!(Record::decode(&[1, 2, 3]), None);
        assert_eq!(key("main", 42), "main.42");
    }
}
