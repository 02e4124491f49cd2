//! # patrol-learn
//!
//! Everything that plays or trains guests against each other inside games: players (a WASM
//! guest instance or, later, a native mirror, behind one trait), sampling, parameter
//! initialisation, matches with confidence intervals, and (as they land) PPO, A2C, the value
//! function, PATROL and its baselines, attacks and certification.

pub mod init;
pub mod matches;
pub mod native;
pub mod player;
pub mod stats;

pub use matches::{MatchConfig, MatchReport, SideReport, play_match};
pub use player::{Player, sample};
