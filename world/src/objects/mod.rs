//! Shared objects and their affordances: what an avatar can do with a thing
//! (sit on a chair; later slideboards and sensors).

pub mod chair;

pub use chair::{Box3, Chair, ChairError};
