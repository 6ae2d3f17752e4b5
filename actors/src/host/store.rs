//! The host's embedded store (redb): what must outlive the process.
//!
//! The avatar id counter (an id never names two people, even across
//! restarts), the room's changes, the avatar files, and the chat: the
//! room's latest messages and the private ones among them, each durable
//! once stored. Without `--data` the store lives in memory.

use std::path::{Path, PathBuf};

use redb::{Database, ReadableDatabase, ReadableTable, ReadableTableMetadata, TableDefinition};
use world::AvatarId;

const META: TableDefinition<&str, u64> = TableDefinition::new("meta");
const NEXT_AVATAR_ID: &str = "next_avatar_id";
const FORMAT_VERSION: &str = "format_version";
/// The store format this build writes. A newer file is refused, never
/// rewritten.
pub const STORE_FORMAT: u64 = 1;
/// The room's applied changes, in order: sequence number → JSON of
/// `world::objects::Applied`.
const ROOM_LOG: TableDefinition<u64, &[u8]> = TableDefinition::new("room_log");
/// Accepted avatar files by content hash (hex SHA-256).
const AVATARS: TableDefinition<&str, &[u8]> = TableDefinition::new("avatars");

/// The room's chat, by the host's number: JSON of `net::ChatMessage`, the
/// latest [`net::meeting::CHAT_HISTORY`] kept.
const CHAT_ROOM: TableDefinition<u64, &[u8]> = TableDefinition::new("chat_room");
/// Private messages, by the same numbering: those older than the oldest
/// room message kept are forgotten, and never more than
/// [`PRIVATE_KEPT`].
const CHAT_PRIVATE: TableDefinition<u64, &[u8]> = TableDefinition::new("chat_private");
const NEXT_CHAT: &str = "next_chat";
/// Most private messages kept.
pub const PRIVATE_KEPT: u64 = 1000;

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
    #[error(
        "the store {path} has format {found}, newer than this host's {ours}; run a newer livingspace, or give another --data"
    )]
    NewerFormat { path: String, found: u64, ours: u64 },
    #[error("the store holds a change it cannot read ({0}); it was written by another build")]
    Corrupt(String),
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
        let store = Self { db, path };
        store.check_format()?;
        Ok(store)
    }

    /// Stamps a new store with [`STORE_FORMAT`]; refuses a newer one.
    fn check_format(&self) -> Result<(), StoreError> {
        let tx = self.db.begin_write().map_err(db_err)?;
        {
            let mut meta = tx.open_table(META).map_err(db_err)?;
            let found = meta.get(FORMAT_VERSION).map_err(db_err)?.map(|g| g.value());
            match found {
                Some(found) if found > STORE_FORMAT => {
                    return Err(StoreError::NewerFormat {
                        path: self
                            .path
                            .as_ref()
                            .map_or_else(|| "in memory".into(), |p| p.display().to_string()),
                        found,
                        ours: STORE_FORMAT,
                    });
                }
                Some(_) => {}
                None => {
                    meta.insert(FORMAT_VERSION, STORE_FORMAT).map_err(db_err)?;
                }
            }
        }
        tx.commit().map_err(db_err)?;
        Ok(())
    }

    /// Appends an applied change to the room's log, durably: when this
    /// returns, the change survives a crash.
    pub fn append_change(&self, applied: &world::objects::Applied) -> Result<u64, StoreError> {
        let bytes = serde_json::to_vec(applied).map_err(|e| StoreError::Corrupt(e.to_string()))?;
        let tx = self.db.begin_write().map_err(db_err)?;
        let seq = {
            let mut log = tx.open_table(ROOM_LOG).map_err(db_err)?;
            let seq = log
                .last()
                .map_err(db_err)?
                .map_or(1, |(k, _)| k.value() + 1);
            log.insert(seq, bytes.as_slice()).map_err(db_err)?;
            seq
        };
        tx.commit().map_err(db_err)?;
        Ok(seq)
    }

    /// Every change in the room's log, in order.
    pub fn changes(&self) -> Result<Vec<world::objects::Applied>, StoreError> {
        let tx = self.db.begin_read().map_err(db_err)?;
        let log = match tx.open_table(ROOM_LOG) {
            Ok(t) => t,
            Err(redb::TableError::TableDoesNotExist(_)) => return Ok(Vec::new()),
            Err(e) => return Err(db_err(e)),
        };
        let mut out = Vec::new();
        for row in log.iter().map_err(db_err)? {
            let (_, v) = row.map_err(db_err)?;
            out.push(
                serde_json::from_slice(v.value())
                    .map_err(|e| StoreError::Corrupt(e.to_string()))?,
            );
        }
        Ok(out)
    }

    /// Numbers and stores a chat message, durably (committed before it is
    /// sent to anyone or acknowledged), forgetting what falls out of the
    /// kept history. Answers with the message as stored.
    pub fn append_chat(&self, mut msg: net::ChatMessage) -> Result<net::ChatMessage, StoreError> {
        let tx = self.db.begin_write().map_err(db_err)?;
        {
            let mut meta = tx.open_table(META).map_err(db_err)?;
            let seq = meta
                .get(NEXT_CHAT)
                .map_err(db_err)?
                .map_or(1, |g| g.value());
            meta.insert(NEXT_CHAT, seq + 1).map_err(db_err)?;
            msg.seq = seq;
            let bytes = serde_json::to_vec(&msg).map_err(|e| StoreError::Corrupt(e.to_string()))?;
            let mut room = tx.open_table(CHAT_ROOM).map_err(db_err)?;
            let mut private = tx.open_table(CHAT_PRIVATE).map_err(db_err)?;
            if msg.to.is_some() {
                private.insert(seq, bytes.as_slice()).map_err(db_err)?;
            } else {
                room.insert(seq, bytes.as_slice()).map_err(db_err)?;
            }
            while room.len().map_err(db_err)? > net::meeting::CHAT_HISTORY as u64 {
                room.pop_first().map_err(db_err)?;
            }
            let oldest = room
                .first()
                .map_err(db_err)?
                .map_or(seq, |(k, _)| k.value());
            loop {
                let Some(k) = private.first().map_err(db_err)?.map(|(k, _)| k.value()) else {
                    break;
                };
                if k >= oldest && private.len().map_err(db_err)? <= PRIVATE_KEPT {
                    break;
                }
                private.remove(k).map_err(db_err)?;
            }
        }
        tx.commit().map_err(db_err)?;
        Ok(msg)
    }

    /// The chat kept: the room's latest messages and the private ones
    /// among them, in order.
    pub fn chat(&self) -> Result<Vec<net::ChatMessage>, StoreError> {
        let tx = self.db.begin_read().map_err(db_err)?;
        let mut out = Vec::new();
        for table in [CHAT_ROOM, CHAT_PRIVATE] {
            let t = match tx.open_table(table) {
                Ok(t) => t,
                Err(redb::TableError::TableDoesNotExist(_)) => continue,
                Err(e) => return Err(db_err(e)),
            };
            for row in t.iter().map_err(db_err)? {
                let (_, v) = row.map_err(db_err)?;
                out.push(
                    serde_json::from_slice::<net::ChatMessage>(v.value())
                        .map_err(|e| StoreError::Corrupt(e.to_string()))?,
                );
            }
        }
        out.sort_by_key(|m| m.seq);
        Ok(out)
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
    fn a_newer_store_is_refused_not_rewritten() {
        let dir = tempfile::tempdir().unwrap();
        {
            let s = Store::open(Some(dir.path())).unwrap();
            let tx = s.db.begin_write().unwrap();
            tx.open_table(META)
                .unwrap()
                .insert(FORMAT_VERSION, STORE_FORMAT + 1)
                .unwrap();
            tx.commit().unwrap();
        }
        let e = Store::open(Some(dir.path())).unwrap_err().to_string();
        assert!(e.contains("newer than this host's"), "{e}");
        assert!(e.contains(&format!("format {}", STORE_FORMAT + 1)), "{e}");
    }

    #[test]
    fn the_room_log_keeps_changes_in_order_across_a_restart() {
        use world::objects::{Applied, Change};
        let dir = tempfile::tempdir().unwrap();
        let change = |i: u32| Applied {
            actor: 1,
            object: "board".into(),
            version: u64::from(i),
            change: Change::Slide {
                board: "board".into(),
                index: i,
            },
            gesture: None,
        };
        {
            let s = Store::open(Some(dir.path())).unwrap();
            for i in 1..=3 {
                assert_eq!(s.append_change(&change(i)).unwrap(), u64::from(i));
            }
        }
        let s = Store::open(Some(dir.path())).unwrap();
        let got = s.changes().unwrap();
        assert_eq!(got, vec![change(1), change(2), change(3)]);
    }

    #[test]
    fn the_chat_keeps_the_latest_room_messages_and_their_private_ones_across_a_restart() {
        let dir = tempfile::tempdir().unwrap();
        let msg = |i: u64, to: Option<u64>| net::ChatMessage {
            seq: 0,
            time_ms: i,
            from: 1,
            name: "ada".into(),
            to,
            text: format!("m{i}"),
        };
        {
            let s = Store::open(Some(dir.path())).unwrap();
            assert!(s.chat().unwrap().is_empty());
            // A private message early on, then 250 room messages and one
            // more private one.
            assert_eq!(s.append_chat(msg(0, Some(2))).unwrap().seq, 1);
            for i in 1..=250 {
                assert_eq!(s.append_chat(msg(i, None)).unwrap().seq, i + 1);
            }
            s.append_chat(msg(251, Some(2))).unwrap();
        }
        let s = Store::open(Some(dir.path())).unwrap();
        let got = s.chat().unwrap();
        let room: Vec<u64> = got
            .iter()
            .filter(|m| m.to.is_none())
            .map(|m| m.time_ms)
            .collect();
        assert_eq!(room, (51..=250).collect::<Vec<_>>());
        let private: Vec<u64> = got
            .iter()
            .filter(|m| m.to.is_some())
            .map(|m| m.time_ms)
            .collect();
        assert_eq!(
            private,
            [251],
            "the early one fell out with its room messages"
        );
        assert!(got.windows(2).all(|w| w[0].seq < w[1].seq));
        assert_eq!(s.append_chat(msg(9, None)).unwrap().seq, 253);
    }

    #[test]
    fn memory_store_works_without_a_directory() {
        let s = Store::open(None).unwrap();
        assert_eq!(s.next_avatar_id().unwrap(), 1);
        assert_eq!(s.next_avatar_id().unwrap(), 2);
        assert!(s.path().is_none());
    }
}
