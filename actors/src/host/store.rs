//! The host's embedded store (redb): what must outlive the process.
//!
//! The avatar id counter (an id never names two people, even across
//! restarts), the room's changes, the avatar files, the slide images, and
//! the chat: the
//! room's latest messages and the private ones among them, each durable
//! once stored; and, over a single host's restart, its members with their
//! resume tokens' SHA-256 (never the tokens). Without `--data` the store
//! lives in memory.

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
/// Checked slide images (`world::objects::picture`) by content hash.
const SLIDES: TableDefinition<&str, &[u8]> = TableDefinition::new("slides");

/// The room's chat, by the host's number: JSON of `net::ChatMessage`, the
/// latest [`net::meeting::CHAT_HISTORY`] kept.
const CHAT_ROOM: TableDefinition<u64, &[u8]> = TableDefinition::new("chat_room");
/// Private messages, by the same numbering: those older than the oldest
/// room message kept are forgotten, and never more than
/// [`PRIVATE_KEPT`].
const CHAT_PRIVATE: TableDefinition<u64, &[u8]> = TableDefinition::new("chat_private");
const NEXT_CHAT: &str = "next_chat";
/// A single host's members as it stopped to restart, by id: JSON of
/// [`KeptMember`]. Read once at the next start, and emptied.
const KEPT_MEMBERS: TableDefinition<u64, &[u8]> = TableDefinition::new("kept_members");
/// The meeting as that host stopped (JSON of
/// `host::meeting::KeptMeeting`, key [`KEPT_MEETING`]), read and emptied
/// with the members.
const KEPT: TableDefinition<&str, &[u8]> = TableDefinition::new("kept");
const KEPT_MEETING: &str = "meeting";
/// Most private messages kept.
pub const PRIVATE_KEPT: u64 = 1000;

/// A member kept over a restart: who it is, where it stood, and the
/// SHA-256 (hex) of the resume token that brings it back.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct KeptMember {
    pub member: net::Member,
    pub resume_sha256: String,
    /// When the host stopped, milliseconds since the Unix epoch.
    pub stopped_ms: u64,
}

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
    #[error(
        "the store {path} is damaged ({reason}); it was left as it is. Start with --data naming another folder, or put back a copy made by `livingspace store backup` (`livingspace store check --data DIR` checks one)"
    )]
    Damaged { path: PathBuf, reason: String },
    #[error("there is no store in {0} (no {DB_FILE}); give the --data folder a host used")]
    Missing(PathBuf),
    #[error("cannot copy the store to {path}: {source}")]
    Copy {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{0} holds a store already; back up into an empty or new folder")]
    BackupExists(PathBuf),
    /// The disk failed a write (full, or failing): nothing was kept;
    /// writes are tried again as they come.
    #[error("the host's store cannot write now ({0})")]
    Unavailable(String),
}

/// What `livingspace store check` and `store backup` found in a store.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Checked {
    pub path: PathBuf,
    /// redb's integrity check passed as the file was (it was not repaired).
    pub intact: bool,
    pub format: u64,
    /// Entries of the room's log, and avatar files and slide images kept.
    pub changes: u64,
    pub avatars: u64,
    pub slides: u64,
}

/// An existing store file opened for writing, or why it cannot be: a file
/// redb refuses is damaged, and left alone (an empty one too: a store is
/// never silently replaced).
fn open_existing(path: &Path) -> Result<Database, StoreError> {
    let damaged = |reason: String| StoreError::Damaged {
        path: path.to_path_buf(),
        reason,
    };
    let len = std::fs::metadata(path)
        .map_err(|e| damaged(e.to_string()))?
        .len();
    if len == 0 {
        return Err(damaged("the file is empty".into()));
    }
    Database::open(path).map_err(|e| match e {
        redb::DatabaseError::DatabaseAlreadyOpen => StoreError::Open {
            path: path.to_path_buf(),
            source: e.into(),
        },
        other => damaged(other.to_string()),
    })
}

pub struct Store {
    /// `None` after an I/O error (redb refuses everything after one until
    /// it is reopened): opened again at the next use.
    db: std::sync::Mutex<Option<Database>>,
    path: Option<PathBuf>,
    /// Where each write transaction's time is counted, if anywhere.
    commits: Option<prometheus::Histogram>,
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
                let db = if path.exists() {
                    open_existing(&path)?
                } else {
                    Database::create(&path).map_err(|e| StoreError::Open {
                        path: path.clone(),
                        source: e.into(),
                    })?
                };
                (db, Some(path))
            }
            None => (
                Database::builder()
                    .create_with_backend(redb::backends::InMemoryBackend::new())
                    .map_err(db_err)?,
                None,
            ),
        };
        let store = Self {
            db: std::sync::Mutex::new(Some(db)),
            path,
            commits: None,
        };
        store.check_format()?;
        Ok(store)
    }

    /// The database, opened again if an I/O error closed it; an error
    /// that is the disk's (full, failing) closes it and is
    /// [`StoreError::Unavailable`].
    fn with_db<R>(
        &self,
        f: impl FnOnce(&Database) -> Result<R, StoreError>,
    ) -> Result<R, StoreError> {
        let mut held = self
            .db
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        if held.is_none() {
            let path = self
                .path
                .as_ref()
                .ok_or_else(|| StoreError::Unavailable("the in-memory store failed".into()))?;
            let db = Database::open(path).map_err(|e| StoreError::Unavailable(e.to_string()))?;
            tracing::info!(path = %path.display(), "the store is open again");
            *held = Some(db);
        }
        let db = held
            .as_ref()
            .ok_or_else(|| StoreError::Unavailable("closed".into()))?;
        match f(db) {
            Err(StoreError::Db(e @ (redb::Error::Io(_) | redb::Error::PreviousIo))) => {
                // Closed now; the next use opens it again (redb recovers
                // to the last commit).
                *held = None;
                Err(StoreError::Unavailable(e.to_string()))
            }
            other => other,
        }
    }

    /// A read transaction.
    fn begin_read(&self) -> Result<redb::ReadTransaction, StoreError> {
        self.with_db(|db| db.begin_read().map_err(db_err))
    }

    /// Stamps a new store with [`STORE_FORMAT`]; refuses a newer one.
    fn check_format(&self) -> Result<(), StoreError> {
        self.with_db(|db| self.check_format_in(db))
    }

    fn check_format_in(&self, db: &Database) -> Result<(), StoreError> {
        let tx = db.begin_write().map_err(db_err)?;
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
        self.write(|tx| {
            let mut log = tx.open_table(ROOM_LOG).map_err(db_err)?;
            let seq = log
                .last()
                .map_err(db_err)?
                .map_or(1, |(k, _)| k.value() + 1);
            log.insert(seq, bytes.as_slice()).map_err(db_err)?;
            Ok(seq)
        })
    }

    /// Every change in the room's log, in order.
    pub fn changes(&self) -> Result<Vec<world::objects::Applied>, StoreError> {
        let tx = self.begin_read()?;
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

    /// Checks the store in `dir` with redb's own integrity check (a file
    /// redb can repair is repaired, and said to be not intact) and counts
    /// what it holds. Refuses a folder without a store, and one a running
    /// host holds open.
    pub fn check(dir: &Path) -> Result<Checked, StoreError> {
        let path = dir.join(DB_FILE);
        if !path.exists() {
            return Err(StoreError::Missing(dir.to_path_buf()));
        }
        let mut db = open_existing(&path)?;
        let intact = db.check_integrity().map_err(|e| StoreError::Damaged {
            path: path.clone(),
            reason: e.to_string(),
        })?;
        let tx = db.begin_read().map_err(db_err)?;
        let count = |n: Result<u64, redb::StorageError>| n.map_err(db_err);
        let format = match tx.open_table(META) {
            Ok(t) => t
                .get(FORMAT_VERSION)
                .map_err(db_err)?
                .map_or(0, |g| g.value()),
            Err(redb::TableError::TableDoesNotExist(_)) => 0,
            Err(e) => return Err(db_err(e)),
        };
        let changes = match tx.open_table(ROOM_LOG) {
            Ok(t) => count(t.len())?,
            Err(redb::TableError::TableDoesNotExist(_)) => 0,
            Err(e) => return Err(db_err(e)),
        };
        let avatars = match tx.open_table(AVATARS) {
            Ok(t) => count(t.len())?,
            Err(redb::TableError::TableDoesNotExist(_)) => 0,
            Err(e) => return Err(db_err(e)),
        };
        let slides = match tx.open_table(SLIDES) {
            Ok(t) => count(t.len())?,
            Err(redb::TableError::TableDoesNotExist(_)) => 0,
            Err(e) => return Err(db_err(e)),
        };
        Ok(Checked {
            path,
            intact,
            format,
            changes,
            avatars,
            slides,
        })
    }

    /// Copies the store in `dir` into the folder `to` (made if needed;
    /// refused if it holds a store), while holding the source open so
    /// nothing writes it meanwhile, then checks the copy.
    pub fn backup(dir: &Path, to: &Path) -> Result<Checked, StoreError> {
        let from = dir.join(DB_FILE);
        if !from.exists() {
            return Err(StoreError::Missing(dir.to_path_buf()));
        }
        let dest = to.join(DB_FILE);
        if dest.exists() {
            return Err(StoreError::BackupExists(to.to_path_buf()));
        }
        std::fs::create_dir_all(to).map_err(|source| StoreError::Dir {
            path: to.to_path_buf(),
            source,
        })?;
        {
            // Held open (redb locks the file) for the copy: no host can
            // open it for writing meanwhile.
            let held = open_existing(&from)?;
            std::fs::copy(&from, &dest).map_err(|source| StoreError::Copy {
                path: dest.clone(),
                source,
            })?;
            drop(held);
        }
        Self::check(to)
    }

    /// Counts each write transaction, begun to committed, in `commits`
    /// (seconds).
    pub fn time_commits(&mut self, commits: prometheus::Histogram) {
        self.commits = Some(commits);
    }

    /// Runs `f` in one write transaction and commits it, timed.
    fn write<R>(
        &self,
        f: impl FnOnce(&redb::WriteTransaction) -> Result<R, StoreError>,
    ) -> Result<R, StoreError> {
        let t0 = std::time::Instant::now();
        let r = self.with_db(|db| {
            let tx = db.begin_write().map_err(db_err)?;
            let r = f(&tx)?;
            tx.commit().map_err(db_err)?;
            Ok(r)
        })?;
        if let Some(h) = &self.commits {
            h.observe(t0.elapsed().as_secs_f64());
        }
        Ok(r)
    }

    /// Numbers and stores a chat message, durably (committed before it is
    /// sent to anyone or acknowledged), forgetting what falls out of the
    /// kept history. Answers with the message as stored.
    pub fn append_chat(&self, mut msg: net::ChatMessage) -> Result<net::ChatMessage, StoreError> {
        self.write(|tx| {
            let mut meta = tx.open_table(META).map_err(db_err)?;
            let seq = meta
                .get(NEXT_CHAT)
                .map_err(db_err)?
                .map_or(1, |g| g.value());
            meta.insert(NEXT_CHAT, seq + 1).map_err(db_err)?;
            msg.seq = seq;
            put_chat(tx, &msg)
        })?;
        Ok(msg)
    }

    /// Stores a chat message numbered elsewhere (a cluster's by its entry
    /// in the zone's log), durably, as [`Store::append_chat`] does; one
    /// whose number it holds already is kept once. With `replace`, the
    /// chat kept so far is forgotten first (a host of a cluster starting,
    /// given the log's chat).
    pub fn keep_chat(&self, msgs: &[net::ChatMessage], replace: bool) -> Result<(), StoreError> {
        self.write(|tx| {
            if replace {
                for table in [CHAT_ROOM, CHAT_PRIVATE] {
                    match tx.delete_table(table) {
                        Ok(_) | Err(redb::TableError::TableDoesNotExist(_)) => {}
                        Err(e) => return Err(db_err(e)),
                    }
                }
            }
            let mut meta = tx.open_table(META).map_err(db_err)?;
            let next = meta
                .get(NEXT_CHAT)
                .map_err(db_err)?
                .map_or(1, |g| g.value());
            let last = msgs.iter().map(|m| m.seq + 1).max().unwrap_or(1);
            meta.insert(NEXT_CHAT, if replace { last } else { next.max(last) })
                .map_err(db_err)?;
            drop(meta);
            for m in msgs {
                put_chat(tx, m)?;
            }
            Ok(())
        })
    }

    /// Keeps the members of a host stopping to restart, and its meeting
    /// (`meeting`, JSON), in place of any kept before, in one transaction.
    pub fn keep_members(&self, members: &[KeptMember], meeting: &[u8]) -> Result<(), StoreError> {
        self.write(|tx| {
            match tx.delete_table(KEPT_MEMBERS) {
                Ok(_) | Err(redb::TableError::TableDoesNotExist(_)) => {}
                Err(e) => return Err(db_err(e)),
            }
            tx.open_table(KEPT)
                .map_err(db_err)?
                .insert(KEPT_MEETING, meeting)
                .map_err(db_err)?;
            let mut t = tx.open_table(KEPT_MEMBERS).map_err(db_err)?;
            for m in members {
                let bytes =
                    serde_json::to_vec(m).map_err(|e| StoreError::Corrupt(e.to_string()))?;
                t.insert(m.member.id, bytes.as_slice()).map_err(db_err)?;
            }
            Ok(())
        })
    }

    /// The members kept at the last stop, and the meeting's JSON if one
    /// was kept, taken out of the store (a host holds them in memory from
    /// then on, and keeps them again if it stops before they are back).
    pub fn take_members(&self) -> Result<(Vec<KeptMember>, Option<Vec<u8>>), StoreError> {
        self.write(|tx| {
            let mut out = Vec::new();
            let meeting = tx
                .open_table(KEPT)
                .map_err(db_err)?
                .remove(KEPT_MEETING)
                .map_err(db_err)?
                .map(|v| v.value().to_vec());
            {
                let t = tx.open_table(KEPT_MEMBERS).map_err(db_err)?;
                for row in t.iter().map_err(db_err)? {
                    let (_, v) = row.map_err(db_err)?;
                    out.push(
                        serde_json::from_slice::<KeptMember>(v.value())
                            .map_err(|e| StoreError::Corrupt(e.to_string()))?,
                    );
                }
            }
            match tx.delete_table(KEPT_MEMBERS) {
                Ok(_) | Err(redb::TableError::TableDoesNotExist(_)) => {}
                Err(e) => return Err(db_err(e)),
            }
            Ok((out, meeting))
        })
    }

    /// The chat kept: the room's latest messages and the private ones
    /// among them, in order.
    pub fn chat(&self) -> Result<Vec<net::ChatMessage>, StoreError> {
        let tx = self.begin_read()?;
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
        self.write(|tx| {
            let mut meta = tx.open_table(META).map_err(db_err)?;
            let id = meta
                .get(NEXT_AVATAR_ID)
                .map_err(db_err)?
                .map_or(1, |g| g.value());
            meta.insert(NEXT_AVATAR_ID, id + 1).map_err(db_err)?;
            Ok(id)
        })
    }

    /// Keeps an accepted avatar file under its content hash (once: the same
    /// hash is the same file).
    pub fn put_avatar(&self, hash: &str, bytes: &[u8]) -> Result<(), StoreError> {
        self.write(|tx| {
            let mut t = tx.open_table(AVATARS).map_err(db_err)?;
            if t.get(hash).map_err(db_err)?.is_none() {
                t.insert(hash, bytes).map_err(db_err)?;
            }
            Ok(())
        })
    }

    /// An avatar file by content hash.
    pub fn avatar(&self, hash: &str) -> Result<Option<Vec<u8>>, StoreError> {
        self.get_file(AVATARS, hash)
    }

    /// Keeps checked slide images under their content hashes, durably, in
    /// one transaction (each once: the same hash is the same file).
    pub fn put_slides<'a>(
        &self,
        images: impl IntoIterator<Item = (&'a str, &'a [u8])>,
    ) -> Result<(), StoreError> {
        self.write(|tx| {
            let mut t = tx.open_table(SLIDES).map_err(db_err)?;
            for (hash, bytes) in images {
                if t.get(hash).map_err(db_err)?.is_none() {
                    t.insert(hash, bytes).map_err(db_err)?;
                }
            }
            Ok(())
        })
    }

    /// A slide image by content hash.
    pub fn slide(&self, hash: &str) -> Result<Option<Vec<u8>>, StoreError> {
        self.get_file(SLIDES, hash)
    }

    /// Whether the store holds the slide image `hash`.
    pub fn has_slide(&self, hash: &str) -> Result<bool, StoreError> {
        let tx = self.begin_read()?;
        match tx.open_table(SLIDES) {
            Ok(t) => Ok(t.get(hash).map_err(db_err)?.is_some()),
            Err(redb::TableError::TableDoesNotExist(_)) => Ok(false),
            Err(e) => Err(db_err(e)),
        }
    }

    fn get_file(
        &self,
        table: TableDefinition<&str, &[u8]>,
        hash: &str,
    ) -> Result<Option<Vec<u8>>, StoreError> {
        let tx = self.begin_read()?;
        match tx.open_table(table) {
            Ok(t) => Ok(t.get(hash).map_err(db_err)?.map(|g| g.value().to_vec())),
            Err(redb::TableError::TableDoesNotExist(_)) => Ok(None),
            Err(e) => Err(db_err(e)),
        }
    }

    /// The id the next join will get (for reports; allocates nothing).
    pub fn peek_next_avatar_id(&self) -> Result<AvatarId, StoreError> {
        let tx = self.begin_read()?;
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

/// Writes one numbered chat message in `tx`, forgetting what falls out of
/// the kept history (the room's oldest beyond [`net::meeting::CHAT_HISTORY`],
/// and private ones older than the oldest room message kept or beyond
/// [`PRIVATE_KEPT`]).
fn put_chat(tx: &redb::WriteTransaction, msg: &net::ChatMessage) -> Result<(), StoreError> {
    let seq = msg.seq;
    let bytes = serde_json::to_vec(msg).map_err(|e| StoreError::Corrupt(e.to_string()))?;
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
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Member 1 turning the board to slide `i`, as version `i`.
    fn slide_change(i: u32) -> world::objects::Applied {
        world::objects::Applied {
            actor: 1,
            object: "board".into(),
            version: u64::from(i),
            change: world::objects::Change::Slide {
                board: "board".into(),
                index: i,
            },
            gesture: None,
        }
    }

    /// A store with a few changes and an avatar, closed.
    fn filled(dir: &Path) {
        let s = Store::open(Some(dir)).unwrap();
        for i in 1..=40u32 {
            s.append_change(&slide_change(i)).unwrap();
        }
        s.put_avatar("abc", &[7u8; 20_000]).unwrap();
        s.put_slides([("def", &[8u8; 20_000][..])]).unwrap();
    }

    #[test]
    fn a_truncated_store_is_refused_at_every_length_and_left_alone() {
        let dir = tempfile::tempdir().unwrap();
        filled(dir.path());
        let file = dir.path().join(DB_FILE);
        let whole = std::fs::read(&file).unwrap();
        assert!(whole.len() > 4096, "{} bytes", whole.len());
        // Every length from nothing to one byte short, in ~60 steps plus
        // the edges of the first pages.
        let step = (whole.len() / 60).max(1);
        let mut lens: Vec<usize> = (0..whole.len()).step_by(step).collect();
        lens.extend([1, 511, 512, 4095, 4096, 4097, whole.len() - 1]);
        for len in lens {
            std::fs::write(&file, &whole[..len]).unwrap();
            match Store::open(Some(dir.path())) {
                Err(StoreError::Damaged { reason, .. }) => {
                    assert!(!reason.is_empty());
                }
                Err(e) => panic!("cut at {len}: {e}"),
                Ok(_) => panic!("a store cut at {len} of {} bytes was opened", whole.len()),
            }
            assert_eq!(
                std::fs::read(&file).unwrap().len(),
                len,
                "cut at {len}: rewritten"
            );
        }
        let e = Store::open(Some(dir.path())).unwrap_err().to_string();
        assert!(e.contains("--data") && e.contains("store backup"), "{e}");
    }

    #[test]
    fn a_backup_is_a_checked_copy_and_check_counts_what_is_kept() {
        let dir = tempfile::tempdir().unwrap();
        filled(dir.path());
        let c = Store::check(dir.path()).unwrap();
        assert!(c.intact);
        assert_eq!(
            (c.format, c.changes, c.avatars, c.slides),
            (STORE_FORMAT, 40, 1, 1)
        );
        let to = dir.path().join("backup");
        let b = Store::backup(dir.path(), &to).unwrap();
        assert_eq!((b.changes, b.avatars), (40, 1));
        assert!(b.path.starts_with(&to));
        let s = Store::open(Some(&to)).unwrap();
        assert_eq!(s.changes().unwrap().len(), 40);
        drop(s);
        // Not over another store; not while a host holds the source.
        assert!(matches!(
            Store::backup(dir.path(), &to),
            Err(StoreError::BackupExists(_))
        ));
        let held = Store::open(Some(dir.path())).unwrap();
        let e = Store::backup(dir.path(), &dir.path().join("b2")).unwrap_err();
        assert!(e.to_string().contains("another host"), "{e}");
        drop(held);
        let empty = tempfile::tempdir().unwrap();
        assert!(matches!(
            Store::check(empty.path()),
            Err(StoreError::Missing(_))
        ));
    }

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
    fn slide_images_are_kept_by_hash_across_a_restart_apart_from_avatars() {
        let dir = tempfile::tempdir().unwrap();
        {
            let s = Store::open(Some(dir.path())).unwrap();
            assert!(!s.has_slide("h1").unwrap());
            s.put_slides([("h1", &b"one"[..]), ("h2", &b"two"[..])])
                .unwrap();
            s.put_slides([("h1", &b"one"[..])]).unwrap();
        }
        let s = Store::open(Some(dir.path())).unwrap();
        assert!(s.has_slide("h1").unwrap() && s.has_slide("h2").unwrap());
        assert_eq!(s.slide("h2").unwrap().as_deref(), Some(&b"two"[..]));
        assert_eq!(s.avatar("h1").unwrap(), None);
    }

    #[test]
    fn a_newer_store_is_refused_not_rewritten() {
        let dir = tempfile::tempdir().unwrap();
        {
            let s = Store::open(Some(dir.path())).unwrap();
            s.write(|tx| {
                tx.open_table(META)
                    .unwrap()
                    .insert(FORMAT_VERSION, STORE_FORMAT + 1)
                    .unwrap();
                Ok(())
            })
            .unwrap();
        }
        let e = Store::open(Some(dir.path())).unwrap_err().to_string();
        assert!(e.contains("newer than this host's"), "{e}");
        assert!(e.contains(&format!("format {}", STORE_FORMAT + 1)), "{e}");
    }

    #[test]
    fn the_room_log_keeps_changes_in_order_across_a_restart() {
        let dir = tempfile::tempdir().unwrap();
        let change = slide_change;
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
    fn members_kept_for_a_restart_are_read_once_at_the_next_start() {
        let dir = tempfile::tempdir().unwrap();
        let kept = KeptMember {
            member: net::Member {
                id: 4,
                name: "ada".into(),
                state: None,
                avatar: Some("ab".into()),
            },
            resume_sha256: "00ff".into(),
            stopped_ms: 9,
        };
        {
            let s = Store::open(Some(dir.path())).unwrap();
            assert_eq!(s.take_members().unwrap(), (Vec::new(), None));
            s.keep_members(std::slice::from_ref(&kept), b"{}").unwrap();
        }
        let s = Store::open(Some(dir.path())).unwrap();
        assert_eq!(
            s.take_members().unwrap(),
            (vec![kept], Some(b"{}".to_vec()))
        );
        assert_eq!(s.take_members().unwrap(), (Vec::new(), None), "taken once");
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
