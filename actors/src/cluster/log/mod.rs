//! The zone's log, when several hosts serve one zone (docs/cluster.md,
//! "Shared objects"): a JetStream stream per zone that orders every host's
//! shared-object intents and the meeting's shared acts.
//!
//! A host puts its members' intents in the log, each with the actor as that
//! host saw it (where its drone stood, the reach of its arms); every host
//! reads the log from its start, in its one order, and applies each entry
//! to its own [`Room`](world::objects::Room) with the actor the entry
//! names, so every host's room goes through the same changes and a
//! contested change (two people, one chair) resolves the same everywhere.
//! The host that put an entry in answers its member once JetStream has
//! stored the entry (the publish ack) and the entry's turn in the log has
//! come (its outcome): see [`Ledger`](ledger::Ledger). Snapshots of the
//! room, every so many entries, in a JetStream object store, bound the
//! replay of a host that starts later.
//!
//! One file a concern: `entry` (the entry and snapshot formats, and
//! [`apply_entry`]), `ledger` ([`Ledger`](ledger::Ledger)), `checks` (the
//! world and the resume window every host of the zone must share,
//! [`WorldId`]), `side` (the Zone's [`LogSide`], and the messages between
//! it and the tasks), `open` (the stream, the latest snapshot and the
//! catch-up replay, [`open`]) and `tasks` ([`split`], and the [`LogTasks`]
//! between JetStream and the Zone). The plain ones carry the unit tests;
//! the async ones are thin. They import one another, never this file nor
//! `host`; what the rest of the crate uses is re-exported here.

mod checks;
mod entry;
mod ledger;
mod open;
mod side;
mod tasks;

pub use crate::cluster::log::checks::WorldId;
pub use crate::cluster::log::entry::{
    LogEntry, Logged, MeetingEntry, MeetingSnapshot, apply_entry,
};
pub use crate::cluster::log::ledger::{Answer, Outcome, Ticket};
pub use crate::cluster::log::open::open;
pub use crate::cluster::log::side::{FromLog, LogSide, SNAPSHOT_EVERY};
pub use crate::cluster::log::tasks::{LogTasks, split};
