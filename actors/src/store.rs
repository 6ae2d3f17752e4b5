//! The host's embedded store (redb): what must outlive the process.
//!
//! For now that is the avatar id counter, so that an id never names two
//! people even across restarts; shared objects and resume tokens join it
//! as their issues land. Without `--data` the store lives in memory.

use std::path::{Path, PathBuf};

use redb::{Database, ReadableDatabase, ReadableTable, TableDefinition};
use world::AvatarId;

const META: TableDefinition<&str, u64> = TableDefinition::new("meta");
const NEXT_AVATAR_ID: &str = "next_avatar_id";
/// Accepted avatar files by content hash (hex SHA-256).
const AVATARS: TableDefinition<&str, &[u8]> = TableDefinition::new("avatars");

/// File name of the database inside the `--data` directory.
pub const DB_FILE: &str = "livingspace.redb";

#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum StoreError {
    #[error("cannot create data directory {path}: {source}")]
    Dir {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("cannot open store {path}: {source} (is another host using this --data directory?)")]
    Open { path: PathBuf, source: redb::Error },
    #[error("store failure: {0}")]
    Db(#[from] redb::Error),
}

pub struct Store {
    db: Database,
    path: Option<PathBuf>,
}

impl std::fmt::Debug for Store {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Store").field("path", &self.path).finish()
    }
}

fn db_err(e: impl Into<redb::Error>) -> StoreError {
    StoreError::Db(e.into())
}

impl Store {
    /// Opens (creating if needed) the store in `dir`, or an in-memory store.
    pub fn open(dir: Option<&Path>) -> Result<Self, StoreError> {
        let (db, path) = match dir {
            Some(dir) => {
                std::fs::create_dir_all(dir).map_err(|source| StoreError::Dir {
                    path: dir.to_path_buf(),
                    source,
                })?;
                let path = dir.join(DB_FILE);
                let db = Database::create(&path).map_err(|e| StoreError::Open {
                    path: path.clone(),
                    source: e.into(),
                })?;
                (db, Some(path))
            }
            None => (
                Database::builder()
                    .create_with_backend(redb::backends::InMemoryBackend::new())
                    .map_err(db_err)?,
                None,
            ),
        };
        Ok(Self { db, path })
    }

    /// Where the store lives on disk, if it does.
    #[must_use]
    pub fn path(&self) -> Option<&Path> {
        self.path.as_deref()
    }

    /// Allocates a fresh avatar id, durably (committed before it is used).
    pub fn next_avatar_id(&self) -> Result<AvatarId, StoreError> {
        let tx = self.db.begin_write().map_err(db_err)?;
        let id = {
            let mut meta = tx.open_table(META).map_err(db_err)?;
            let id = meta
                .get(NEXT_AVATAR_ID)
                .map_err(db_err)?
                .map_or(1, |g| g.value());
            meta.insert(NEXT_AVATAR_ID, id + 1).map_err(db_err)?;
            id
        };
        tx.commit().map_err(db_err)?;
        Ok(id)
    }

    /// Keeps an accepted avatar file under its content hash (once: the same
    /// hash is the same file).
    pub fn put_avatar(&self, hash: &str, bytes: &[u8]) -> Result<(), StoreError> {
        let tx = self.db.begin_write().map_err(db_err)?;
        {
            let mut t = tx.open_table(AVATARS).map_err(db_err)?;
            if t.get(hash).map_err(db_err)?.is_none() {
                t.insert(hash, bytes).map_err(db_err)?;
            }
        }
        tx.commit().map_err(db_err)?;
        Ok(())
    }

    /// An avatar file by content hash.
    pub fn avatar(&self, hash: &str) -> Result<Option<Vec<u8>>, StoreError> {
        let tx = self.db.begin_read().map_err(db_err)?;
        match tx.open_table(AVATARS) {
            Ok(t) => Ok(t.get(hash).map_err(db_err)?.map(|g| g.value().to_vec())),
            Err(redb::TableError::TableDoesNotExist(_)) => Ok(None),
            Err(e) => Err(db_err(e)),
        }
    }

    /// The id the next join will get (for reports; allocates nothing).
    pub fn peek_next_avatar_id(&self) -> Result<AvatarId, StoreError> {
        let tx = self.db.begin_read().map_err(db_err)?;
        match tx.open_table(META) {
            Ok(meta) => Ok(meta
                .get(NEXT_AVATAR_ID)
                .map_err(db_err)?
                .map_or(1, |g| g.value())),
            Err(redb::TableError::TableDoesNotExist(_)) => Ok(1),
            Err(e) => Err(db_err(e)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids_are_unique_and_survive_a_restart() {
        let dir = tempfile::tempdir().unwrap();
        let first: Vec<_> = {
            let s = Store::open(Some(dir.path())).unwrap();
            assert_eq!(s.peek_next_avatar_id().unwrap(), 1);
            (0..3).map(|_| s.next_avatar_id().unwrap()).collect()
        };
        assert_eq!(first, [1, 2, 3]);
        let s = Store::open(Some(dir.path())).unwrap();
        assert_eq!(s.next_avatar_id().unwrap(), 4);
        assert!(s.path().unwrap().ends_with(DB_FILE));
    }

    #[test]
    fn avatars_are_kept_by_hash_across_a_restart() {
        let dir = tempfile::tempdir().unwrap();
        {
            let s = Store::open(Some(dir.path())).unwrap();
            assert_eq!(s.avatar("abc").unwrap(), None);
            s.put_avatar("abc", b"file").unwrap();
            s.put_avatar("abc", b"file").unwrap();
        }
        let s = Store::open(Some(dir.path())).unwrap();
        assert_eq!(s.avatar("abc").unwrap().as_deref(), Some(&b"file"[..]));
    }

    #[test]
    fn memory_store_works_without_a_directory() {
        let s = Store::open(None).unwrap();
        assert_eq!(s.next_avatar_id().unwrap(), 1);
        assert_eq!(s.next_avatar_id().unwrap(), 2);
        assert!(s.path().is_none());
    }
}
