//! Shared objects and their affordances: what an avatar can do with a thing
//! (sit on a chair, advance and draw on a slideboard, touch a sensor), and
//! the rules by which the zone applies intents to them; slide images and
//! decks.

pub mod chair;
pub mod deck;
pub mod picture;
pub mod room;
pub mod slideboard;

pub use chair::{Box3, Chair, ChairError};
pub use room::{
    Actor, Applied, Change, ClearRule, Expression, Gesture, Intent, Refusal, Room, SlideTo,
};
pub use slideboard::{Slide, Slideboard, Stroke};

#[cfg(test)]
mod rules_props;
#[cfg(test)]
mod rules_tests;
