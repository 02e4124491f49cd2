//! # patrol-learn
//!
//! Everything that plays or trains guests against each other inside games: players (a WASM
//! guest instance or a native policy, behind one trait), sampling, parameter initialisation,
//! matches with confidence intervals, and the learning core:
//!
//! - [`native`]: the guest's own network compiled for the host (`NativeMlp`, what rollouts
//!   run) and the check that a trainable guest computes it (`check_guest`);
//! - [`mirror`]: the candle mirror of a layout, the autograd reference of the fused update;
//! - [`net`]: the fused batched forward/backward on the flat parameter vector, Adam, clipping;
//! - [`rollout`]: seeded parallel rollouts, thread-count independent; [`rollout::NativePolicy`];
//! - [`ppo`]: PPO with CleanRL's details, GAE, the candle reference loss, JSON-line logs;
//! - [`a2c`]: synchronous A2C (the self-play-VB baseline);
//! - [`value`]: the value of a pair with its Hoeffding ε, and `V_η` of Eqn 7;
//! - [`checkpoint`]: exact save/resume of a training run;
//! - [`learner`]: [`Learner`], what the solvers call;
//! - [`bounds`]: the documented limits on threads, episodes, batches and pairs, checked up
//!   front;
//! - [`output`]: atomic writes, and the one rule for run folders and output files;
//! - [`bench`](mod@bench): update and rollout throughput against PyTorch's.
//!
//! - [`attack`]: the PPO-based attack on a frozen sandboxed bot, and self-adapting
//!   adversary guests, with their curves and, on toy games, exact values;
//! - [`deviation`]: the action-deviation attack's surrogate (learned victim models in candle,
//!   their gradient into the attacker's action);
//! - [`crossplay`]: Experiment II (cross-play tables of PATROL against each baseline, paired
//!   t-tests, Markdown and SVG);
//! - [`experiments`]: Experiments III-IV (attack curves per victim method, paired t-tests,
//!   Markdown and SVG);
//! - [`certify`]: certificates (the value against the NE partner, the Hoeffding ε, the
//!   training gap, the exact worst case on toy games, the audit of attacks).
//!
//! PATROL and its baselines build on these.

pub mod a2c;
pub mod attack;
pub mod bench;
pub mod bounds;
pub mod certify;
pub mod checkpoint;
pub mod crossplay;
pub mod deviation;
pub mod experiments;
pub mod init;
pub mod learner;
pub mod matches;
pub mod mirror;
pub mod native;
pub mod net;
pub mod output;
pub mod player;
pub mod ppo;
pub mod rollout;
pub mod seed;
pub mod solvers;
pub mod stats;
pub mod value;
pub mod work;

// The README's examples (embedding the runtime, training from Rust) must keep compiling.
#[cfg(doctest)]
#[doc = include_str!("../../../README.md")]
struct ReadmeDoctests;

pub use a2c::A2cConfig;
pub use learner::{Learner, TrainStats};
pub use matches::{MatchConfig, MatchReport, SideReport, play_match};
pub use player::{Player, sample};
pub use ppo::{PpoConfig, UpdateLog};
pub use rollout::{NativePolicy, PlayerFactory};
pub use value::{PairEvaluator, ValueEstimate, ValueFunction, hoeffding_epsilon};
