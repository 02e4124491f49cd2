//! What a guest may use, as plain serialisable data (a manifest, like Extism's), and how the
//! engine enforces it.
//!
//! Two kinds of setting:
//! - [`Mode`] is engine-wide: it decides which checks are compiled into every guest.
//! - [`Limits`] are per guest: the budgets those checks enforce, the memory cap and the bounds
//!   on what a guest may return.

use serde::{Deserialize, Serialize};

/// How guests are metered. Fixed when the [`crate::Runtime`] is made: the checks are compiled
/// into the guest's code.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Mode {
    /// Fuel metering and NaN canonicalisation. Every call costs the same fuel on every run and
    /// every machine, so an endless loop stops at the same instruction and a match replays bit
    /// for bit from its seed. Costs a counter update on each loop back-edge and call, plus a
    /// compare-and-blend after every float operation for the NaN canonicalisation (measured
    /// here: the MLP's `act` ~4x native, most of it the canonicalisation).
    #[default]
    Deterministic,
    /// Epoch interruption: a wall-clock budget per call, checked on loop back-edges against a
    /// counter a host thread bumps every [`RuntimeConfig::epoch_tick_ms`] (10 ms by default).
    /// Cheaper than fuel (one load, compare and branch per loop back-edge), but where a runaway
    /// guest stops depends on the machine's speed, so only the *results* of calls that finish
    /// are reproducible.
    Timed,
    /// No checks at all: a guest that loops forever hangs its caller. Only for guests you
    /// wrote yourself (benchmark baselines, trusted bots). Memory caps still apply.
    Trusted,
}

/// Per-guest limits, with safe defaults. Unknown fields in a limits file are refused.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Limits {
    /// Fuel per call in [`Mode::Deterministic`] (about one unit per WebAssembly operator).
    /// The default, 200 million, is ~0.1-0.5 s of work: ~10,000 forward passes of a
    /// 380-64-64-17 MLP. Costs nothing extra to raise; guarantees that every call ends.
    pub fuel_per_call: u64,
    /// Wall-clock budget per call in [`Mode::Timed`], in milliseconds, counted in ticks of
    /// [`RuntimeConfig::epoch_tick_ms`]. Guarantees that a call gets at least this long and
    /// ends within about this time plus one tick.
    pub time_per_call_ms: u64,
    /// Cap on the guest's linear memory, in bytes (default 64 MiB). Growing past it traps the
    /// guest; it cannot exhaust the host. Memory is reserved lazily, so a high cap costs
    /// address space, not RAM.
    pub memory_bytes: u64,
    /// Cap on table elements (function tables), default 100,000.
    pub table_elements: u64,
    /// The longest list a guest may return or take: logits, action vectors, parameters are
    /// checked against the spec anyway; this bounds what a spec may announce (default 2^20).
    pub max_list_len: u64,
    /// The longest name a guest may give itself (default 256 bytes).
    pub max_name_len: u64,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            fuel_per_call: 200_000_000,
            time_per_call_ms: 1_000,
            memory_bytes: 64 << 20,
            table_elements: 100_000,
            max_list_len: 1 << 20,
            max_name_len: 256,
        }
    }
}

impl Limits {
    /// Reads limits from JSON; unknown fields and wrong types are refused.
    pub fn from_json(text: &str) -> Result<Limits, String> {
        serde_json::from_str(text).map_err(|e| format!("bad limits: {e}"))
    }
}

/// Engine-wide settings of a [`crate::Runtime`].
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RuntimeConfig {
    /// Which checks guests are compiled with.
    pub mode: Mode,
    /// Use the pooling instance allocator: instantiation takes ~4 µs instead of ~12 µs, at the
    /// price of reserving address space for `pool_instances` guests up front.
    pub pooling: bool,
    /// How many guest instances may be alive at once with pooling (default 64).
    pub pool_instances: u32,
    /// The largest memory cap any guest may have with pooling, in bytes (default 1 GiB).
    pub pool_max_memory_bytes: u64,
    /// Where to keep compiled guests (`<sha256>-<engine>.cwasm`), so a guest that takes
    /// seconds to compile (Python, JS) loads in about a millisecond the next time. The key
    /// covers the guest's bytes and every engine setting. `None`: compile every time.
    pub cache_dir: Option<std::path::PathBuf>,
    /// [`Mode::Timed`]: how often the runtime's ticker thread advances the engine's epoch, in
    /// milliseconds (default 10, at least 1). Time budgets are counted in these ticks, so this
    /// is their resolution. Each tick wakes a thread, and at 1 ms the 1,000 wake-ups a second
    /// slowed everything on a 2-core VM here (the native MLP forward measured 4.39–5.24 µs with
    /// a 1 ms ticker alive, 4.39–4.40 µs without); at 10 ms there are a tenth as many.
    pub epoch_tick_ms: u64,
}

impl Default for RuntimeConfig {
    fn default() -> Self {
        RuntimeConfig {
            mode: Mode::Deterministic,
            pooling: true,
            pool_instances: 64,
            pool_max_memory_bytes: 1 << 30,
            cache_dir: None,
            epoch_tick_ms: 10,
        }
    }
}
