//! Avatar files shared by the hosts of a cluster (docs/cluster.md,
//! "Avatars"): a member wears its own avatar on every host, not only on
//! the one it joined.
//!
//! The host a member joins puts the file it accepted in the JetStream
//! object store [`BUCKET`] under its content hash (the name it is served
//! under, `GET /avatars/HASH`); a member's announcement on the bus carries
//! that hash. Every other host takes the file from the store — never from a
//! URL anyone gave — and believes it only if its SHA-256 is the hash it
//! was asked for and it is no larger than the wire allows a hello's
//! avatar; then it checks the file as its own members' are
//! ([`crate::avatars::check`]) before its drone wears the body. The store
//! outlives the host that put the file in, so a member resuming on
//! another host after its own died keeps its avatar too.
//!
//! Slide images are shared the same way, in their own bucket
//! ([`SLIDES_BUCKET`], [`Avatars::open_slides`]): the host a deck was
//! uploaded to puts its images there, and every host serves
//! `GET /slides/HASH` from its own store or, failing that, from there.

use std::time::Duration;

use tokio::io::AsyncReadExt;

use crate::cluster::error::ClusterError;

/// The JetStream object store of avatar files, by content hash.
pub const BUCKET: &str = "livingspace-avatars";
/// The JetStream object store of slide images, by content hash.
pub const SLIDES_BUCKET: &str = "livingspace-slides";

/// How long a host waits for a file another host is still putting in.
const FETCH_PATIENCE: Duration = Duration::from_secs(5);

/// The zone's avatar files (or slide images) in the object store.
#[derive(Clone)]
pub struct Avatars {
    store: async_nats::jetstream::object_store::ObjectStore,
    /// Largest file believed, bytes.
    max: usize,
}

impl std::fmt::Debug for Avatars {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Avatars")
    }
}

/// Why a file did not come from the store.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum FetchError {
    #[error("no file {0} in the cluster's store")]
    Missing(String),
    #[error("the cluster's store holds {size} bytes under {hash}, over the limit of {max}")]
    TooLarge {
        hash: String,
        size: usize,
        max: usize,
    },
    #[error("the cluster's store holds a file under {want} whose SHA-256 is {got}: not believed")]
    WrongHash { want: String, got: String },
    #[error("the cluster's store did not answer: {0}")]
    Store(String),
}

impl Avatars {
    /// Opens (or makes) the object store.
    pub async fn open(client: &async_nats::Client, url: &str) -> Result<Self, ClusterError> {
        let js = async_nats::jetstream::new(client.clone());
        let store = crate::cluster::nats::object_bucket(
            &js,
            BUCKET,
            "livingspace: avatar files by content hash",
            url,
        )
        .await?;
        Ok(Self {
            store,
            max: net::MAX_AVATAR_BYTES,
        })
    }

    /// Opens (or makes) the object store of slide images.
    pub async fn open_slides(client: &async_nats::Client, url: &str) -> Result<Self, ClusterError> {
        let js = async_nats::jetstream::new(client.clone());
        let store = crate::cluster::nats::object_bucket(
            &js,
            SLIDES_BUCKET,
            "livingspace: slide images by content hash",
            url,
        )
        .await?;
        Ok(Self {
            store,
            max: world::objects::picture::MAX_IMAGE_BYTES,
        })
    }

    /// Puts an accepted file under its content `hash`, unless it is there.
    pub async fn put(&self, hash: &str, bytes: &[u8]) -> Result<(), String> {
        if self.store.info(hash).await.is_ok_and(|i| !i.deleted) {
            return Ok(());
        }
        let mut reader = bytes;
        self.store
            .put(hash, &mut reader)
            .await
            .map(|_| ())
            .map_err(|e| e.to_string())
    }

    /// The file under `hash`, checked against it; with `wait`, waits a
    /// while for one a host is still putting in (its member's announcement
    /// may come first).
    pub async fn get(&self, hash: &str, wait: bool) -> Result<Vec<u8>, FetchError> {
        let patience = if wait { FETCH_PATIENCE } else { Duration::ZERO };
        let deadline = tokio::time::Instant::now() + patience;
        loop {
            match self.try_get(hash).await {
                Err(FetchError::Missing(_)) if tokio::time::Instant::now() < deadline => {
                    tokio::time::sleep(Duration::from_millis(100)).await;
                }
                other => return other,
            }
        }
    }

    async fn try_get(&self, hash: &str) -> Result<Vec<u8>, FetchError> {
        use async_nats::jetstream::object_store::InfoErrorKind;
        let max = self.max;
        match self.store.info(hash).await {
            Ok(i) if i.deleted => return Err(FetchError::Missing(hash.to_string())),
            Ok(i) if i.size > max => {
                return Err(FetchError::TooLarge {
                    hash: hash.to_string(),
                    size: i.size,
                    max,
                });
            }
            Ok(_) => {}
            Err(e) if e.kind() == InfoErrorKind::NotFound => {
                return Err(FetchError::Missing(hash.to_string()));
            }
            Err(e) => return Err(FetchError::Store(e.to_string())),
        }
        let object = self
            .store
            .get(hash)
            .await
            .map_err(|e| FetchError::Store(e.to_string()))?;
        let mut bytes = Vec::new();
        // One byte over the limit tells a file that grew from one that fits.
        object
            .take(u64::try_from(max).unwrap_or(u64::MAX) + 1)
            .read_to_end(&mut bytes)
            .await
            .map_err(|e| FetchError::Store(e.to_string()))?;
        check_within(hash, bytes, max)
    }
}

/// Believes `bytes` as the file named `hash` only if they are that file
/// and no larger than `max`.
pub fn check_within(hash: &str, bytes: Vec<u8>, max: usize) -> Result<Vec<u8>, FetchError> {
    if bytes.len() > max {
        return Err(FetchError::TooLarge {
            hash: hash.to_string(),
            size: bytes.len(),
            max,
        });
    }
    let got = crate::avatars::content_hash(&bytes);
    if got != hash {
        return Err(FetchError::WrongHash {
            want: hash.to_string(),
            got,
        });
    }
    Ok(bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_file_is_believed_only_under_its_own_hash_and_bound() {
        let file = world::hanim::DEFAULT_AVATAR_X3D.to_vec();
        let hash = crate::avatars::content_hash(&file);
        assert_eq!(
            check_within(&hash, file.clone(), net::MAX_AVATAR_BYTES).unwrap(),
            file
        );
        let mut other = file.clone();
        other[0] ^= 1;
        assert!(matches!(
            check_within(&hash, other, net::MAX_AVATAR_BYTES),
            Err(FetchError::WrongHash { .. })
        ));
        let big = vec![b' '; net::MAX_AVATAR_BYTES + 1];
        let e = check_within(
            &crate::avatars::content_hash(&big),
            big,
            net::MAX_AVATAR_BYTES,
        )
        .unwrap_err();
        assert!(matches!(e, FetchError::TooLarge { .. }), "{e}");
    }
}
