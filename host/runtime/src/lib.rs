//! # patrol-runtime
//!
//! Sandboxed loading and calling of patrol guests: policies, bots and attackers compiled to
//! WebAssembly components that implement `wit/policy.wit`. This is the crate a game vendor
//! embeds; it depends on wasmtime and serde only.
//!
//! ## Concepts, and what each costs
//!
//! - [`Runtime`]: the engine and its settings ([`RuntimeConfig`], [`Mode`]). Make one per
//!   process. Cheap to clone, `Send + Sync`.
//! - [`Guest`]: a component compiled and checked once ([`Runtime::load_file`],
//!   [`Runtime::load_bytes`]): ~30-55 ms for a small Rust guest, seconds for Python or JS.
//!   Loading refuses anything that is not a component implementing the contract, and any
//!   guest that imports anything: guests get no files, network, clock or entropy.
//!   Cheap to clone, `Send + Sync`.
//! - [`Instance`]: a live guest with its own store, memory and per-call budget
//!   ([`Guest::instantiate`]: a few µs with the pooling allocator). One per match or worker.
//!   Every answer is checked (lengths, NaN, ranges); any failure is a [`GuestError`] naming
//!   the guest, and poisons only that instance.
//! - [`Limits`]: per-guest budgets, plain serialisable data with safe defaults.
//! - Bot files ([`bot`]): a guest with trained parameters and metadata in one `.wasm`.
//!
//! ```no_run
//! use patrol_runtime::{Limits, Runtime, RuntimeConfig};
//!
//! let runtime = Runtime::new(RuntimeConfig::default())?;
//! let bot = runtime.load_file("bot.wasm".as_ref(), Limits::default())?;
//! let mut player = bot.instantiate()?;
//! player.reset(42)?;
//! let dist = player.act(&vec![0.0; bot.spec().obs_size as usize])?;
//! println!("{dist:?}");
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod bindings;
pub mod bot;
mod error;
mod guest;
mod limits;
mod types;

pub use bot::{Bot, BotMeta};
pub use error::{ErrorKind, GuestError, Result};
pub use guest::{
    AGENT_INTERFACE, Guest, Instance, Runtime, TRAINABLE_INTERFACE, check_distribution,
};
pub use limits::{Limits, Mode, RuntimeConfig};
pub use types::{Action, ActionSpace, Activation, Distribution, Head, Layer, Layout, Spec};

// The README's examples compile as `patrol-learn`'s doctests (that crate sees every crate
// they use, this one included).
