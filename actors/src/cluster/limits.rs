//! The cluster's formats and bounds: the versions of the bus's and the
//! log's encodings, the largest bus message, how avatar ids are blocked
//! out and where the blocks are counted. Imports nothing.

/// The version of the bus envelope's shape; hosts of
/// another version are ignored (with a warning), not misread.
pub const CLUSTER_FORMAT: u16 = 5;

/// The version of the zone log's entries' and snapshots' shape. A log
/// entry of another format is skipped by every host alike (so rooms stay
/// alike), with a warning naming the fix.
pub const LOG_FORMAT: u16 = 2;

/// Largest bus message read, bytes (a beat lists every member of a host).
pub const MAX_BUS_BYTES: usize = 1 << 20;

/// Ids a host reserves at once: block `b` holds `b << ID_BLOCK_BITS` up to
/// the next block's first id. Block 0 is never handed out, so a cluster's
/// ids never meet a single host's (which count from 1).
pub const ID_BLOCK_BITS: u32 = 20;

/// The JetStream KV bucket holding the cluster's next free id block.
pub const IDS_BUCKET: &str = "livingspace-ids";
