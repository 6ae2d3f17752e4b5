//! What reaches one member: the bounded outbox and its writer
//! (`outbox`), the member's handle and what it is sent (`outgoing`),
//! who is near whom for the relay (`nearby`), the spread of members over
//! writer threads (`spread`) and the per-connection rate limits (`rate`).
//! Imports nothing else of the crate.

pub mod nearby;
pub mod outbox;
pub mod outgoing;
pub mod rate;
pub mod spread;
