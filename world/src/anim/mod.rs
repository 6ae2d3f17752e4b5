//! Motion computed, not recorded: walk, turn, sit, stand, wave, nod, look,
//! point and press, fitted to each body, and their layering.

pub mod gait;
