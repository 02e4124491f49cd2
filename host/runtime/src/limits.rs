//! What a guest may use, as plain serialisable data (a manifest, like Extism's), and how the
//! engine enforces it.
//!
//! Two kinds of setting:
//! - [`Mode`] is engine-wide: it decides which checks are compiled into every guest.
//! - [`Limits`] are per guest: the budgets those checks enforce, the memory cap and the bounds
//!   on what a guest may return.

use serde::{Deserialize, Serialize};

use crate::error::ConfigError;

/// How guests are metered. Fixed when the [`crate::Runtime`] is made: the checks are compiled
/// into the guest's code.
///
/// The trade-off: fuel (the first two) makes budgets, faults and results independent of the
/// machine's speed, which tournaments and distributed runs need to be reproducible; epochs
/// are cheaper but stop a runaway guest after a wall-clock time.
///
/// The default is [`Mode::Fuel`]: NaN canonicalisation, which only matters to replays across
/// architectures, cost ~3x native more on the MLP's `act` (a compare-and-blend after every
/// float operation), where fuel alone costs ~0.1x (`patrol bench runtime`; see the README).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Mode {
    /// Fuel metering and NaN canonicalisation. Every call costs the same fuel on every run and
    /// every machine, so an endless loop stops at the same instruction and a match replays bit
    /// for bit from its seed on any architecture. Costs a counter update on each loop
    /// back-edge and call, plus a compare-and-blend after every float operation.
    Deterministic,
    /// Fuel metering without NaN canonicalisation: the same budgets, the same fault points and
    /// bit-for-bit replays on one architecture (x86-64 and aarch64 may differ in the bits of a
    /// NaN a guest computes, which can only matter to a guest that inspects them). The
    /// default.
    #[default]
    Fuel,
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
///
/// Three kinds: what a guest may cost to *compile* (checked on its bytes before compiling),
/// what each *call* may cost (fuel or time, memory), and how much of a guest's *answer* the
/// host will take (list lengths, names, messages; checked before anything is copied).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Limits {
    /// Fuel per call in [`Mode::Fuel`] and [`Mode::Deterministic`] (about one unit per
    /// WebAssembly operator).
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
    /// The longest guest text (a refusal's reason, a trap message) kept for an error, a
    /// report or a file, in bytes; longer text is cut with a note of its length (default
    /// 1,024).
    pub max_message_len: u64,
    /// The most layers a trainable guest's layout may have (default 256).
    pub max_layers: u64,
    /// The largest component (or bot file, less its parameters) loaded, in bytes (default
    /// 64 MiB: the Python guests componentize-py makes are ~18 MB, JavaScript ~12 MB).
    pub max_component_bytes: u64,
    /// The most functions all of a component's core modules may define together (default
    /// 100,000). Compile time grows with it: a component of 300,000 empty functions took
    /// 30 s and 1.7 GB; componentize-py's Python guests define ~13,500, jco's JavaScript
    /// ~12,700.
    pub max_functions: u64,
    /// The most bytes of code all of a component's core modules may hold together (default
    /// 32 MiB; JavaScript guests hold ~9 MB, Python ~6.6 MB, which compile in ~25 s here).
    pub max_code_bytes: u64,
    /// How deep modules and components may nest inside a component (default 16; jco's
    /// QuickJS guests nest 3 deep).
    pub max_nesting: u64,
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
            max_message_len: 1_024,
            max_layers: 256,
            max_component_bytes: 64 << 20,
            max_functions: 100_000,
            max_code_bytes: 32 << 20,
            max_nesting: 16,
        }
    }
}

impl Limits {
    /// Reads limits from a JSON object; unknown fields, wrong types and anything but an
    /// object (an array's items would otherwise be taken as the fields in order) are refused.
    pub fn from_json(text: &str) -> Result<Limits, ConfigError> {
        let value: serde_json::Value = serde_json::from_str(text)
            .map_err(|e| ConfigError::Parse(format!("limits are not valid JSON: {e}")))?;
        if !value.is_object() {
            return Err(ConfigError::Parse(format!(
                "limits must be a JSON object of fields, got {}",
                json_kind(&value)
            )));
        }
        serde_json::from_value(value).map_err(|e| ConfigError::Parse(format!("bad limits: {e}")))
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
    /// How many guest instances may be alive at once with pooling (default 64, at most
    /// [`RuntimeConfig::MAX_POOL_INSTANCES`]). A match holds two per worker thread: size it
    /// from the thread count (the CLI uses `2 * threads + 2`). A full pool is an
    /// [`ErrorKind::Host`](crate::ErrorKind::Host) error, not the guest's.
    pub pool_instances: u32,
    /// The largest memory cap any guest may have with pooling, in bytes (default 1 GiB).
    pub pool_max_memory_bytes: u64,
    /// Where to keep compiled guests, so a guest that takes seconds to compile (Python, JS)
    /// loads in about a millisecond the next time. Keyed by the guest's sha256 and the
    /// engine's compatibility hash; created owner-only; every artifact is checked against
    /// the digest recorded when it was written, and recompiled on any mismatch (compiled
    /// code is run as is, so a tampered file must never load). `None`: compile every time.
    pub cache_dir: Option<std::path::PathBuf>,
    /// [`Mode::Timed`]: how often the runtime's ticker thread advances the engine's epoch, in
    /// milliseconds (default 10; 1 to 60,000). Time budgets are counted in these ticks, so this
    /// is their resolution. Each tick wakes a thread, and at 1 ms the 1,000 wake-ups a second
    /// slowed everything on a 2-core VM here (the native MLP forward measured 4.39–5.24 µs with
    /// a 1 ms ticker alive, 4.39–4.40 µs without); at 10 ms there are a tenth as many.
    pub epoch_tick_ms: u64,
}

impl Default for RuntimeConfig {
    fn default() -> Self {
        RuntimeConfig {
            mode: Mode::Fuel,
            pooling: true,
            pool_instances: 64,
            pool_max_memory_bytes: 1 << 30,
            cache_dir: None,
            epoch_tick_ms: 10,
        }
    }
}

impl RuntimeConfig {
    /// The most instances a pool may hold (each reserves address space for its memories).
    pub const MAX_POOL_INSTANCES: u32 = 10_000;

    /// Every setting within its range; each one that is not is named.
    pub fn check(&self) -> Result<(), ConfigError> {
        let out = |field: &'static str, value: String, range: &'static str| {
            Err(ConfigError::OutOfRange {
                field,
                value,
                range,
            })
        };
        if self.pooling && !(1..=Self::MAX_POOL_INSTANCES).contains(&self.pool_instances) {
            return out(
                "pool_instances",
                self.pool_instances.to_string(),
                "1..=10000",
            );
        }
        if self.pooling && !(1 << 16..=1 << 32).contains(&self.pool_max_memory_bytes) {
            return out(
                "pool_max_memory_bytes",
                self.pool_max_memory_bytes.to_string(),
                "65536..=4294967296",
            );
        }
        if !(1..=60_000).contains(&self.epoch_tick_ms) {
            return out("epoch_tick_ms", self.epoch_tick_ms.to_string(), "1..=60000");
        }
        Ok(())
    }
}

/// What a JSON value is, for an error.
fn json_kind(v: &serde_json::Value) -> &'static str {
    match v {
        serde_json::Value::Null => "null",
        serde_json::Value::Bool(_) => "a boolean",
        serde_json::Value::Number(_) => "a number",
        serde_json::Value::String(_) => "a string",
        serde_json::Value::Array(_) => "an array",
        serde_json::Value::Object(_) => "an object",
    }
}
