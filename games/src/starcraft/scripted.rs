//! Scripted strategies: plain functions of the observation vector, deterministic. They live in
//! `guest-policies/starcraft-scripted` (`no_std`), shared with the scripted guests
//! `starcraft-rush`, `starcraft-economy` and `starcraft-tech`, which run the very same code.

pub use patrol_starcraft_scripted::{Strategy, scripted_action};
