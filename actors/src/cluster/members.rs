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
//! The record also carries what a host needs to take the member in without
//! ever having known it — its name and avatar (written at admission) and,
//! once a live host found the member's host dead, when that was
//! (`orphaned_at_ms`, set by the first host to notice, with a
//! compare-and-set). A host started after the member's host died (it missed
//! that host's beats, so the member is in neither its roster nor its
//! orphans) takes a member whose record says orphaned within the resume
//! window in as its orphan: the same id, name, avatar and seat.
//!
//! The plain parts — the token's shape, the record and its coding — are
//! here with unit tests; [`Members`] is the thin async part over the
//! bucket.

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use tokio::sync::mpsc;
use world::AvatarId;

use crate::cluster::error::ClusterError;

/// The JetStream KV bucket of memberships.
pub const BUCKET: &str = "livingspace-members";

/// The version of [`Record`]'s shape. Format 1 (holder and token hash
/// only) is still read; a build that reads only format 1 takes a format 2
/// record for none (its member joins afresh there).
pub const RECORD_FORMAT: u16 = 2;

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
    /// The member's name; `None` in a record of format 1.
    pub name: Option<String>,
    /// Content hash of the avatar file it wears (in the object store
    /// `livingspace-avatars`); `None` for the default body.
    pub avatar: Option<String>,
    /// When (unix ms) a live host found `host` dead, the member with it:
    /// it may resume on any host within the resume window from then.
    pub orphaned_at_ms: Option<u64>,
}

/// Format 1's shape, read and brought up to date.
#[derive(Deserialize)]
struct RecordV1 {
    _format: u16,
    host: String,
    token_sha256: String,
}

impl Record {
    /// The record of a member admitted on `host` with `token`, under
    /// `name`, wearing `avatar`.
    #[must_use]
    pub fn new(host: &str, token: &str, name: &str, avatar: Option<&str>) -> Self {
        Self {
            format: RECORD_FORMAT,
            host: host.to_string(),
            token_sha256: token_hash(token),
            name: Some(name.to_string()),
            avatar: avatar.map(str::to_string),
            orphaned_at_ms: None,
        }
    }

    /// The membership as `host` holds it after taking it back with a new
    /// token: the same member, held again, so orphaned no longer. A record
    /// without a name (format 1) takes `known`'s, when the host knew the
    /// member.
    #[must_use]
    pub fn taken(&self, host: &str, token: &str, known: Option<&Known>) -> Self {
        let (name, avatar) = match (&self.name, known) {
            (None, Some(k)) => (Some(k.name.clone()), k.avatar.clone()),
            _ => (self.name.clone(), self.avatar.clone()),
        };
        Self {
            format: RECORD_FORMAT,
            host: host.to_string(),
            token_sha256: token_hash(token),
            name,
            avatar,
            orphaned_at_ms: None,
        }
    }

    /// Was this member's host found dead within `window` before `now_ms`
    /// (unix ms)? Then it is an orphan still, which any host may take in.
    #[must_use]
    pub fn orphaned_within(&self, window: std::time::Duration, now_ms: u64) -> bool {
        let window_ms = u64::try_from(window.as_millis()).unwrap_or(u64::MAX);
        self.orphaned_at_ms
            .is_some_and(|at| now_ms.saturating_sub(at) < window_ms)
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

    /// `None` for bytes of an unknown format or none at all (such a record
    /// opens nothing: the member joins afresh). Format 1 is read as a
    /// record of no name, avatar or orphaning.
    #[must_use]
    pub fn decode(bytes: &[u8]) -> Option<Self> {
        let (format, _): (u16, _) = postcard::take_from_bytes(bytes).ok()?;
        match format {
            1 => {
                let r: RecordV1 = postcard::from_bytes(bytes).ok()?;
                Some(Self {
                    format: RECORD_FORMAT,
                    host: r.host,
                    token_sha256: r.token_sha256,
                    name: None,
                    avatar: None,
                    orphaned_at_ms: None,
                })
            }
            RECORD_FORMAT => postcard::from_bytes(bytes).ok(),
            _ => None,
        }
    }
}

/// What the claiming host knows of the member already (it is in its
/// roster or among its orphans), for a record that does not say.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Known {
    pub name: String,
    pub avatar: Option<String>,
}

/// Unix time in ms, as records hold it.
#[must_use]
pub fn unix_ms() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| u64::try_from(d.as_millis()).unwrap_or(u64::MAX))
}

/// The bucket's key of member `id` in `zone`.
#[must_use]
pub fn key(zone: &str, id: AvatarId) -> String {
    format!("{zone}.{id}")
}

/// What came of presenting a token at this host.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Claim {
    /// The membership is this host's now, under the new token; the record
    /// it replaced says who the member is and whether it was orphaned.
    Won(Record),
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
    /// `host` was found dead at `at_ms`: the member's record says so, if
    /// it still names `host` and no other host said so first.
    Orphaned {
        id: AvatarId,
        host: String,
        at_ms: u64,
    },
}

/// What came of forgetting an orphan at the resume window's end.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Expired {
    /// Its record was deleted (or already gone): nobody holds it, and its
    /// seat, if it sat, is to be freed.
    Gone,
    /// Another host took it back meanwhile: it is that host's member.
    Held,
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
        let kv = crate::cluster::nats::kv_bucket(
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
                    Write::Orphaned { id, host, at_ms } => {
                        orphaned(&store, &key(&zone_name, id), &host, at_ms).await;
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

    /// Records member `id`, admitted afresh on `host` with `token` under
    /// `name`, wearing `avatar`.
    pub fn put(&self, id: AvatarId, host: &str, token: &str, name: &str, avatar: Option<&str>) {
        let record = Record::new(host, token, name, avatar);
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

    /// Says that member `id`'s host `host` was found dead at `at_ms` (unix
    /// ms), unless another host said so first or the member was taken back.
    pub fn orphaned(&self, id: AvatarId, host: &str, at_ms: u64) {
        let host = host.to_string();
        if self
            .writes
            .send(Write::Orphaned { id, host, at_ms })
            .is_err()
        {
            tracing::debug!(id, "membership writer gone; orphaning dropped");
        }
    }

    /// Member `id`'s record as it stands, without claiming it; `None` when
    /// there is none or the bucket does not answer (the claim will say).
    pub async fn peek(&self, id: AvatarId) -> Option<Record> {
        let entry = live_entry(&self.kv, &key(&self.zone, id)).await.ok()??;
        Record::decode(&entry.value)
    }

    /// Takes membership `id` for `host` with `token`, handing it over to
    /// `new_token`: a compare-and-set on the record's revision, so that one
    /// claim of two made at once wins. A write in between that changed
    /// only the orphaning (the token still opens it) is no rival claim:
    /// the claim is made again on the newer revision.
    pub async fn claim(
        &self,
        id: AvatarId,
        token: &str,
        new_token: &str,
        host: &str,
        known: Option<Known>,
    ) -> Claim {
        let key = key(&self.zone, id);
        // One try, and one more per orphaning written meanwhile (every
        // live host of the zone may try to write it once).
        for _ in 0..4 {
            let entry = match live_entry(&self.kv, &key).await {
                Ok(Some(e)) => e,
                Ok(None) => return Claim::NotHeld,
                Err(e) => return Claim::Failed(e.to_string()),
            };
            let old = match Record::decode(&entry.value) {
                Some(r) if r.opens(token) => r,
                Some(_) => return Claim::Superseded,
                None => return Claim::NotHeld,
            };
            let next = old.taken(host, new_token, known.as_ref()).encode();
            match self
                .kv
                .update(key.clone(), next.into(), entry.revision)
                .await
            {
                Ok(_) => return Claim::Won(old),
                Err(e)
                    if e.kind()
                        == async_nats::jetstream::kv::UpdateErrorKind::WrongLastRevision => {}
                Err(e) => return Claim::Failed(e.to_string()),
            }
        }
        Claim::Lost
    }

    /// Forgets orphan `id` of the dead host `host` at the resume window's
    /// end: its record is deleted, with a compare-and-set, if it still
    /// names `host` (else another host took it back: [`Expired::Held`]).
    /// The bucket not answering counts as gone (said in a warning): a
    /// member nobody could take back meanwhile, since claims go through
    /// the bucket too.
    pub async fn expire(&self, id: AvatarId, host: &str) -> Expired {
        let key = key(&self.zone, id);
        // One try, and one more per write in between that left the record
        // with `host` (another host's orphaning).
        for _ in 0..4 {
            let entry = match live_entry(&self.kv, &key).await {
                Ok(Some(e)) => e,
                Ok(None) => return Expired::Gone,
                Err(e) => {
                    tracing::warn!(id, error = %e, "cannot read an orphan's membership; taking it as gone");
                    return Expired::Gone;
                }
            };
            if Record::decode(&entry.value).is_some_and(|r| r.host != host) {
                return Expired::Held;
            }
            if kv_delete(&self.kv, &key, entry.revision).await {
                return Expired::Gone;
            }
        }
        tracing::warn!(
            id,
            "an orphan's membership kept changing; taking it as gone"
        );
        Expired::Gone
    }
}

/// A change to a record of the zone's, as the bucket's watch tells it, for
/// the Zone's [`Mirror`]: `None` when the record was deleted.
#[derive(actix::Message, Debug)]
#[rtype(result = "()")]
pub struct RecordSeen {
    pub id: AvatarId,
    pub record: Option<Record>,
}

/// The member a key of zone `zone`'s names; `None` for another zone's.
#[must_use]
pub fn key_id(zone: &str, key: &str) -> Option<AvatarId> {
    key.strip_prefix(zone)?.strip_prefix('.')?.parse().ok()
}

impl Members {
    /// Every record of the zone as it stands, and a watch on its changes
    /// from before the reading began (so nothing written meanwhile is
    /// missed), for [`Mirror`]. Read once, when the host starts.
    pub async fn mirror(&self, url: &str) -> Result<(Mirror, Watching), ClusterError> {
        use futures_util::StreamExt;
        let failed = |e: &dyn std::fmt::Display| ClusterError::jetstream(url, e);
        let watch = self
            .kv
            .watch(format!("{}.>", self.zone))
            .await
            .map_err(|e| failed(&e))?;
        let mut keys = self.kv.keys().await.map_err(|e| failed(&e))?;
        let mut mirror = Mirror::default();
        while let Some(key) = keys.next().await {
            let key = key.map_err(|e| failed(&e))?;
            let Some(id) = key_id(&self.zone, &key) else {
                continue;
            };
            let entry = live_entry(&self.kv, &key).await.map_err(|e| failed(&e))?;
            if let Some(record) = entry.and_then(|e| Record::decode(&e.value)) {
                mirror.seen(id, Some(record));
            }
        }
        Ok((
            mirror,
            Watching {
                watch,
                zone: self.zone.clone(),
            },
        ))
    }
}

/// The watch on the zone's records that keeps a host's [`Mirror`] up to
/// date (started with the cluster's link).
pub struct Watching {
    watch: async_nats::jetstream::kv::Watch,
    zone: String,
}

impl Watching {
    /// Hands every change to `to` until the watch or the Zone ends.
    pub fn start(self, to: actix::Recipient<RecordSeen>) {
        use async_nats::jetstream::kv::Operation;
        use futures_util::StreamExt;
        let Self { mut watch, zone } = self;
        tokio::spawn(async move {
            while let Some(entry) = watch.next().await {
                let entry = match entry {
                    Ok(e) => e,
                    Err(e) => {
                        tracing::warn!(error = %e, "the watch on the zone's memberships failed; a late host's orphans are tidied no more");
                        break;
                    }
                };
                let Some(id) = key_id(&zone, &entry.key) else {
                    continue;
                };
                let record = match entry.operation {
                    Operation::Put => Record::decode(&entry.value),
                    Operation::Delete | Operation::Purge => None,
                };
                if to.send(RecordSeen { id, record }).await.is_err() {
                    break;
                }
            }
        });
    }
}

/// A host's copy of every membership record of its zone, whoever holds
/// it, so that it knows the members it never heard of on the bus: it
/// keeps their names from newcomers while they may still come back
/// ([`Mirror::holds_name`]), and the first host of the zone forgets them
/// when nobody will ([`Mirror::sweep`]) — an orphan whose window passed
/// with no host left that held it, or a record whose host died with
/// nobody to notice.
#[derive(Debug, Default)]
pub struct Mirror {
    records: std::collections::BTreeMap<AvatarId, Record>,
    /// Since when (unix ms) each record has been one nobody holds.
    unclaimed_since: std::collections::BTreeMap<AvatarId, u64>,
    /// Records being forgotten now (their deletion not yet seen).
    tidying: std::collections::BTreeSet<AvatarId>,
}

/// What [`Mirror::sweep`] goes by.
pub struct Sweep<'a> {
    pub now_ms: u64,
    /// The zone's resume window.
    pub window: std::time::Duration,
    /// How long a record must have been one nobody holds before it is
    /// forgotten: long enough for a join's or a claim's news to arrive.
    pub linger_ms: u64,
    /// This host's id.
    pub me: &'a str,
    /// Is this host the one that forgets (the first of the zone's)?
    pub act: bool,
    /// At most this many records handed out by one sweep (a host that
    /// finds thousands left by a cluster that died whole forgets them over
    /// a few sweeps rather than all at once).
    pub most: usize,
}

impl Mirror {
    /// Takes in one record as the bucket holds it now.
    pub fn seen(&mut self, id: AvatarId, record: Option<Record>) {
        match record {
            Some(r) => {
                self.records.insert(id, r);
            }
            None => {
                self.records.remove(&id);
                self.unclaimed_since.remove(&id);
                self.tidying.remove(&id);
            }
        }
    }

    /// Is `name` (any case) that of a member of a dead host, other than
    /// `except`, that may still come back within `window`, to any host,
    /// under it?
    #[must_use]
    pub fn holds_name(
        &self,
        name: &str,
        except: Option<AvatarId>,
        window: std::time::Duration,
        now_ms: u64,
    ) -> bool {
        let lower = name.to_lowercase();
        self.records.iter().any(|(id, r)| {
            Some(*id) != except
                && r.orphaned_within(window, now_ms)
                && r.name.as_ref().is_some_and(|n| n.to_lowercase() == lower)
        })
    }

    /// The records to forget now, with the host each names (to delete
    /// only if it still does): those nobody has held for `linger_ms`. A
    /// record is held by this host or its orphans when `known` says so,
    /// by a live host (`live`) that it names and that has not been found
    /// dead, or by nobody for the rest of its window while it is an orphan
    /// any host may take in. Returns nothing unless `sweep.act`.
    pub fn sweep(
        &mut self,
        sweep: &Sweep,
        known: impl Fn(AvatarId) -> bool,
        live: impl Fn(&str) -> bool,
    ) -> Vec<(AvatarId, String)> {
        let mut due = Vec::new();
        for (id, r) in &self.records {
            let held = known(*id)
                || r.orphaned_within(sweep.window, sweep.now_ms)
                || (r.host != sweep.me && r.orphaned_at_ms.is_none() && live(&r.host));
            if held {
                self.unclaimed_since.remove(id);
                continue;
            }
            let since = *self.unclaimed_since.entry(*id).or_insert(sweep.now_ms);
            if sweep.act
                && due.len() < sweep.most
                && sweep.now_ms.saturating_sub(since) >= sweep.linger_ms
                && self.tidying.insert(*id)
            {
                due.push((*id, r.host.clone()));
            }
        }
        due
    }

    /// Forgetting `id` is over (it may be forgotten again if its record
    /// stays).
    pub fn tidied(&mut self, id: AvatarId) {
        self.tidying.remove(&id);
    }
}

/// The record's entry at `key`; `None` when there is none (never put, or
/// deleted).
async fn live_entry(
    kv: &async_nats::jetstream::kv::Store,
    key: &str,
) -> Result<Option<async_nats::jetstream::kv::Entry>, async_nats::jetstream::kv::EntryError> {
    use async_nats::jetstream::kv::Operation;
    Ok(kv
        .entry(key.to_string())
        .await?
        .filter(|e| e.operation == Operation::Put))
}

/// [`live_entry`], with a warning naming what it was read for when the
/// bucket does not answer.
async fn entry_or_warn(
    kv: &async_nats::jetstream::kv::Store,
    key: &str,
    to: &str,
) -> Option<async_nats::jetstream::kv::Entry> {
    live_entry(kv, key).await.unwrap_or_else(|e| {
        tracing::warn!(key, error = %e, "cannot read a membership to {to}");
        None
    })
}

/// Deletes `key` if it is still at `revision`; false if it was written
/// meanwhile (or the bucket did not answer).
async fn kv_delete(kv: &async_nats::jetstream::kv::Store, key: &str, revision: u64) -> bool {
    match kv.delete_expect_revision(key, Some(revision)).await {
        Ok(()) => true,
        Err(e) => {
            tracing::debug!(key, error = %e, "membership not deleted (written meanwhile?)");
            false
        }
    }
}

/// Marks `key`'s member orphaned at `at_ms`, if its record still names the
/// dead `host` and no other host marked it first (a compare-and-set: of
/// the hosts that notice, the first write stands).
async fn orphaned(kv: &async_nats::jetstream::kv::Store, key: &str, host: &str, at_ms: u64) {
    let Some(entry) = entry_or_warn(
        kv,
        key,
        "mark it orphaned: a host that never knew it cannot take it in",
    )
    .await
    else {
        return;
    };
    let Some(mut r) = Record::decode(&entry.value) else {
        return;
    };
    if r.host != host || r.orphaned_at_ms.is_some() {
        return;
    }
    r.orphaned_at_ms = Some(at_ms);
    if let Err(e) = kv.update(key, r.encode().into(), entry.revision).await {
        tracing::debug!(key, error = %e, "orphaning not written (another host wrote first, or a claim)");
    }
}

/// Deletes `key` if its record names `host`, with a compare-and-set on its
/// revision (so a claim by another host in between is kept).
async fn release(kv: &async_nats::jetstream::kv::Store, key: &str, host: &str) {
    let Some(entry) = entry_or_warn(kv, key, "release it").await else {
        return;
    };
    if Record::decode(&entry.value).is_some_and(|r| r.host != host) {
        return;
    }
    kv_delete(kv, key, entry.revision).await;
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
        let r = Record::new("h1", &t, "ada", Some("ab12"));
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

    #[test]
    fn a_format_1_record_is_read_as_one_without_name_or_orphaning() {
        #[derive(Serialize)]
        struct V1<'a> {
            format: u16,
            host: &'a str,
            token_sha256: &'a str,
        }
        let t = token(7);
        let hash = token_hash(&t);
        let bytes = postcard::to_allocvec(&V1 {
            format: 1,
            host: "h1",
            token_sha256: &hash,
        })
        .unwrap();
        let r = Record::decode(&bytes).expect("format 1 is read");
        assert_eq!(r.format, RECORD_FORMAT);
        assert_eq!(r.host, "h1");
        assert!(r.opens(&t));
        assert_eq!((r.name.as_deref(), r.avatar.as_deref()), (None, None));
        assert_eq!(r.orphaned_at_ms, None);
        // Taken back by a host that knew the member, it gains its name and
        // avatar; by one that did not, it stays nameless.
        let known = Known {
            name: "ada".into(),
            avatar: Some("ff00".into()),
        };
        let t2 = token(7);
        let by_knower = r.taken("h2", &t2, Some(&known));
        assert_eq!(by_knower.name.as_deref(), Some("ada"));
        assert_eq!(by_knower.avatar.as_deref(), Some("ff00"));
        assert!(by_knower.opens(&t2) && !by_knower.opens(&t));
        assert_eq!(r.taken("h2", &t2, None).name, None);
        // What format 2 writes, format 2 reads; a format it does not know
        // opens nothing, nor do truncated bytes.
        let v2 = by_knower.encode();
        assert_eq!(Record::decode(&v2), Some(by_knower));
        assert_eq!(Record::decode(&v2[..v2.len() - 1]), None);
        let mut v3 = v2;
        v3[0] = 3;
        assert_eq!(Record::decode(&v3), None);
    }

    #[test]
    fn an_orphaned_record_is_taken_with_its_member_and_the_window_counts_from_the_orphaning() {
        let t = token(11);
        let mut r = Record::new("h1", &t, "ada", Some("ab12"));
        let window = std::time::Duration::from_secs(30);
        assert!(!r.orphaned_within(window, 1_000_000), "never orphaned");
        r.orphaned_at_ms = Some(1_000_000);
        assert!(r.orphaned_within(window, 1_000_000));
        assert!(r.orphaned_within(window, 1_029_999));
        assert!(
            !r.orphaned_within(window, 1_030_000),
            "the window has passed"
        );
        // A clock a little behind the orphaning host's is within it too.
        assert!(r.orphaned_within(window, 999_000));
        assert_eq!(Record::decode(&r.encode()), Some(r.clone()));
        // Taken back: the same member, held by the new host, orphaned no
        // longer (whatever the claimer thought it knew).
        let t2 = token(11);
        let other = Known {
            name: "eve".into(),
            avatar: None,
        };
        let taken = r.taken("h3", &t2, Some(&other));
        assert_eq!(taken.host, "h3");
        assert_eq!(taken.name.as_deref(), Some("ada"));
        assert_eq!(taken.avatar.as_deref(), Some("ab12"));
        assert_eq!(taken.orphaned_at_ms, None);
        assert!(taken.opens(&t2) && !taken.opens(&t));
    }

    fn orphan(host: &str, name: &str, at_ms: Option<u64>) -> Record {
        let mut r = Record::new(host, &token(1), name, None);
        r.orphaned_at_ms = at_ms;
        r
    }

    #[test]
    fn a_mirror_keeps_an_orphans_name_for_its_window_only() {
        let window = std::time::Duration::from_secs(30);
        let mut m = Mirror::default();
        m.seen(5, Some(orphan("h1", "Ada", Some(1_000_000))));
        m.seen(6, Some(orphan("h2", "bob", None)));
        assert!(m.holds_name("ada", None, window, 1_010_000));
        assert!(m.holds_name("ADA", Some(6), window, 1_029_999));
        assert!(
            !m.holds_name("ada", Some(5), window, 1_010_000),
            "ada herself, coming back"
        );
        assert!(
            !m.holds_name("ada", None, window, 1_030_000),
            "the window passed"
        );
        assert!(
            !m.holds_name("bob", None, window, 1_010_000),
            "a live host's member's name is its roster's business"
        );
        m.seen(5, None);
        assert!(!m.holds_name("ada", None, window, 1_010_000), "deleted");
        assert_eq!(key_id("main", "main.42"), Some(42));
        assert_eq!(key_id("main", "mainx.42"), None);
        assert_eq!(key_id("main", "other.42"), None);
        assert_eq!(key_id("main", "main.x"), None);
    }

    #[test]
    fn a_mirror_forgets_only_what_nobody_holds_once_it_has_lingered() {
        let window = std::time::Duration::from_secs(30);
        let mut m = Mirror::default();
        // An orphan of dead h1, its window passing at 1_030_000.
        m.seen(1, Some(orphan("h1", "ada", Some(1_000_000))));
        // A live host's member; the same of a host that is not live (its
        // host died with nobody to notice); one of this host's own that
        // it does not know (left from an earlier run under its id).
        m.seen(2, Some(orphan("h2", "bob", None)));
        m.seen(3, Some(orphan("h9", "cy", None)));
        m.seen(4, Some(orphan("me", "dee", None)));
        // One this host knows (in its roster or among its orphans).
        m.seen(5, Some(orphan("h1", "eve", Some(900_000))));
        let live = |h: &str| h == "h2";
        let known = |id| id == 5;
        let at = |now_ms, act| Sweep {
            now_ms,
            window,
            linger_ms: 3_000,
            me: "me",
            act,
            most: 8,
        };
        assert!(m.sweep(&at(1_010_000, true), known, live).is_empty());
        // 3 and 4 lingered long enough; the orphan is still in its window.
        let due = m.sweep(&at(1_013_000, true), known, live);
        assert_eq!(due, vec![(3, "h9".into()), (4, "me".into())]);
        // Not handed out twice while they are being forgotten.
        assert!(m.sweep(&at(1_014_000, true), known, live).is_empty());
        // The orphan's window passes; a host that does not forget keeps
        // count but says nothing, and the first host, later, forgets it.
        assert!(m.sweep(&at(1_030_000, false), known, live).is_empty());
        assert_eq!(
            m.sweep(&at(1_033_000, true), known, live),
            vec![(1, "h1".into())]
        );
        // A record taken back meanwhile by a live host is held again: its
        // count starts over if it is ever unclaimed again.
        m.tidied(1);
        m.seen(1, Some(orphan("h2", "ada", None)));
        assert!(m.sweep(&at(1_040_000, true), known, live).is_empty());
        m.seen(1, Some(orphan("h7", "ada", None)));
        assert!(m.sweep(&at(1_042_000, true), known, live).is_empty());
        // Deleted records are gone from the mirror.
        for id in [1, 3, 4] {
            m.seen(id, None);
        }
        assert_eq!(m.records.len(), 2);
        assert!(m.sweep(&at(1_100_000, true), known, live).is_empty());
        // Many at once are handed out a few at a time.
        for id in 100..120 {
            m.seen(id, Some(orphan("h9", "x", None)));
        }
        let counts: Vec<usize> = [1_200_000, 1_203_000, 1_204_000, 1_205_000, 1_206_000]
            .into_iter()
            .map(|now_ms| m.sweep(&at(now_ms, true), known, live).len())
            .collect();
        assert_eq!(counts, vec![0, 8, 8, 4, 0]);
    }
}
