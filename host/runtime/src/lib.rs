//! # patrol-runtime
//!
//! Sandboxed loading and calling of patrol guests: policies, bots and attackers compiled to
//! WebAssembly components that implement `wit/policy.wit`. This is the crate a game vendor
//! embeds; it depends on wasmtime and serde, and small pure-Rust crates (wasmparser, sha2,
//! hex, humantime, ed25519-dalek for certificates), never on candle, rapier, clap or SQLite.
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
//! - Bot files ([`bot`]): a guest with trained parameters and metadata in one `.wasm`
//!   ([`Guest::bake`] writes one; [`Runtime::load_bot_file`] requires one).
//! - Certificates ([`certificate`]): a bot's certified lower bound as data, the bot's content
//!   hash it names, and its ed25519 signature; [`Guest::certificate`] returns an embedded one.
//! - The compile cache ([`RuntimeConfig::cache_dir`]): a compiled guest kept on disk, checked
//!   against its recorded digest before it runs; a Python or JS guest then loads in ~1 ms
//!   instead of ~25 s.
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

mod abi;
mod bindings;
pub mod bot;
mod cache;
pub mod certificate;
mod error;
mod guest;
mod limits;
mod precheck;
mod types;

pub use bot::{Bot, BotMeta};
pub use certificate::{Certificate, CertificateError};
pub use error::{BotError, ConfigError, ErrorKind, GuestError, Result, clip};
pub use guest::{AGENT_INTERFACE, BotInfo, Guest, Instance, Runtime, TRAINABLE_INTERFACE};
pub use limits::{Limits, Mode, RuntimeConfig};
pub use types::{Action, ActionSpace, Activation, Distribution, Head, Layer, Layout, Spec};

// The README's examples compile as `patrol-learn`'s doctests (that crate sees every crate
// they use, this one included).
