//! Typed errors. Each names the guest (its file or label) and says what happened and, where
//! there is one, what to do about it.

use std::fmt;

/// What went wrong with a guest.
#[derive(Debug, Clone, PartialEq)]
pub enum ErrorKind {
    /// The file could not be read.
    Io(String),
    /// The bytes are not WebAssembly at all.
    NotWasm,
    /// A core WebAssembly module, not a component.
    NotComponent,
    /// WebAssembly the engine refused to compile.
    Invalid(String),
    /// The guest imports something the host does not grant.
    ForbiddenImport { imports: Vec<String> },
    /// The guest does not export the contract, or exports it with other types.
    WrongWorld(String),
    /// A trainable interface was needed but the guest exports only `agent`.
    NotTrainable,
    /// What the guest says it is does not match what was expected.
    SpecMismatch(String),
    /// A guest's answer has the wrong length.
    WrongOutputLength {
        call: &'static str,
        what: String,
        expected: usize,
        got: usize,
    },
    /// A guest's answer has NaN or infinite values.
    NonFinite { call: &'static str, what: String },
    /// A guest's answer is otherwise not valid (an action out of range, an empty name...).
    InvalidOutput { call: &'static str, reason: String },
    /// The host was about to call the guest with an observation of the wrong size.
    WrongObservationSize { expected: usize, got: usize },
    /// The guest trapped.
    Trap { call: &'static str, message: String },
    /// The guest used its whole fuel budget in one call.
    OutOfFuel { call: &'static str, budget: u64 },
    /// The guest used its whole time budget in one call.
    OutOfTime { call: &'static str, budget_ms: u64 },
    /// The guest tried to grow its memory past the cap.
    MemoryCap {
        call: &'static str,
        cap: u64,
        requested: u64,
    },
    /// `set-params` was given (or the bot file holds) a vector of the wrong length.
    WrongParamCount { expected: usize, got: usize },
    /// The guest refused a request (`fit`, `configure`, `set-params`) with its own message.
    Refused { call: &'static str, message: String },
    /// A bot file whose patrol section is damaged, truncated or was modified.
    BadBotFile(String),
    /// The instance failed before and cannot be called again.
    Poisoned,
    /// The host could not set up the guest (engine or pool exhausted...).
    Host(String),
    /// The guest is bigger than a [`Limits`](crate::Limits) bound on what the host compiles;
    /// refused before compiling.
    TooLarge {
        /// What was counted (`functions`, `bytes of code`...).
        what: String,
        got: u64,
        limit: u64,
        /// The `Limits` field that sets the bound.
        field: String,
    },
    /// A bot was required but the file has no `patrol-bot` section.
    NotABot,
}

/// An error about one guest.
#[derive(Debug, Clone, PartialEq)]
pub struct GuestError {
    /// The guest's file name or label.
    pub guest: String,
    pub kind: ErrorKind,
}

impl GuestError {
    pub fn new(guest: impl Into<String>, kind: ErrorKind) -> Self {
        GuestError {
            guest: guest.into(),
            kind,
        }
    }
}

impl std::error::Error for GuestError {}

impl fmt::Display for GuestError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let g = &self.guest;
        use ErrorKind::*;
        match &self.kind {
            Io(e) => write!(f, "cannot read guest `{g}`: {e}"),
            NotWasm => write!(
                f,
                "`{g}` is not a WebAssembly file (it does not start with the \\0asm magic); \
                 give a guest component or a bot file"
            ),
            NotComponent => write!(
                f,
                "`{g}` is a core WebAssembly module, not a component; build the guest with \
                 `linker = \"wasm-component-ld\"` or wrap it with `wasm-tools component new`"
            ),
            Invalid(e) => write!(f, "guest `{g}` is not valid WebAssembly: {e}"),
            ForbiddenImport { imports } => write!(
                f,
                "guest `{g}` imports {} the host does not grant: {}; guests get no \
                 capabilities, so build it without them (e.g. wasm32-unknown-unknown, or \
                 componentize-py --stub-wasi)",
                if imports.len() == 1 {
                    "an interface"
                } else {
                    "interfaces"
                },
                imports.join(", ")
            ),
            WrongWorld(e) => write!(
                f,
                "guest `{g}` does not implement the patrol contract: {e}; it must export \
                 `patrol:policy/agent@0.1.0` (world `adversary`) and, to be trained, \
                 `patrol:policy/trainable@0.1.0` (world `policy`)"
            ),
            NotTrainable => write!(
                f,
                "guest `{g}` is not trainable: it exports only `patrol:policy/agent`, not \
                 `patrol:policy/trainable`"
            ),
            SpecMismatch(e) => write!(f, "guest `{g}` does not fit: {e}"),
            WrongOutputLength {
                call,
                what,
                expected,
                got,
            } => write!(
                f,
                "guest `{g}` returned {got} values for {what} from `{call}`, expected {expected}"
            ),
            NonFinite { call, what } => {
                write!(
                    f,
                    "guest `{g}` returned NaN or infinite {what} from `{call}`"
                )
            }
            InvalidOutput { call, reason } => {
                write!(
                    f,
                    "guest `{g}` returned an invalid answer from `{call}`: {reason}"
                )
            }
            WrongObservationSize { expected, got } => write!(
                f,
                "observation of {got} values for guest `{g}`, which expects {expected}"
            ),
            Trap { call, message } => write!(f, "guest `{g}` trapped in `{call}`: {message}"),
            OutOfFuel { call, budget } => write!(
                f,
                "guest `{g}` ran out of fuel in `{call}` (budget {budget} per call); it may \
                 loop forever, or raise `fuel_per_call` in its limits"
            ),
            OutOfTime { call, budget_ms } => write!(
                f,
                "guest `{g}` ran out of time in `{call}` (budget {budget_ms} ms per call); it \
                 may loop forever, or raise `time_per_call_ms` in its limits"
            ),
            MemoryCap {
                call,
                cap,
                requested,
            } => write!(
                f,
                "guest `{g}` tried to grow its memory to {requested} bytes in `{call}`, past \
                 its cap of {cap} bytes; raise `memory_bytes` in its limits if that is intended"
            ),
            WrongParamCount { expected, got } => write!(
                f,
                "wrong parameter count for guest `{g}`: {got} values given, its layout has \
                 {expected}"
            ),
            Refused { call, message } => write!(f, "guest `{g}` refused `{call}`: {message}"),
            BadBotFile(e) => write!(f, "bot file `{g}` is unusable: {e}"),
            Poisoned => write!(
                f,
                "guest `{g}` failed earlier in this instance and cannot be called again; \
                 instantiate it anew"
            ),
            Host(e) => write!(f, "cannot run guest `{g}`: {e}"),
            TooLarge {
                what,
                got,
                limit,
                field,
            } => write!(
                f,
                "guest `{g}` has {got} {what}, more than the limit of {limit}; it was not \
                 compiled (raise `{field}` in its limits if it is meant to be this big)"
            ),
            NotABot => write!(
                f,
                "`{g}` is not a bot: it has no `patrol-bot` section, so it would play the \
                 guest's untrained parameters; it is a plain guest, or its bot section was \
                 removed (`wasm-tools strip` and `wasm-opt` drop custom sections): use the \
                 file `patrol train` or `patrol new-bot` wrote"
            ),
        }
    }
}

pub type Result<T, E = GuestError> = std::result::Result<T, E>;

/// `text` cut to at most `max` bytes (on a character boundary), with a note of how long it
/// was, and with control characters (newlines included) shown as spaces: guest text in a
/// message stays one bounded line.
pub fn clip(text: &str, max: usize) -> String {
    let mut end = text.len().min(max);
    while !text.is_char_boundary(end) {
        end -= 1;
    }
    let mut out: String = text[..end]
        .chars()
        .map(|c| if c.is_control() { ' ' } else { c })
        .collect();
    if end < text.len() {
        out.push_str(&format!("... ({} bytes in all)", text.len()));
    }
    out
}

/// An error in the host's own settings: a runtime configuration or a limits file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ConfigError {
    /// A setting is out of its range.
    OutOfRange {
        field: &'static str,
        value: String,
        range: &'static str,
    },
    /// A limits or settings text that is not a JSON object of known fields.
    Parse(String),
    /// wasmtime could not create the engine, or the compile cache could not be opened.
    Engine(String),
}

impl std::error::Error for ConfigError {}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ConfigError::OutOfRange {
                field,
                value,
                range,
            } => write!(f, "runtime setting `{field}` is {value}, outside {range}"),
            ConfigError::Parse(e) => write!(f, "{e}"),
            ConfigError::Engine(e) => write!(f, "cannot set up the runtime: {e}"),
        }
    }
}

/// A bot file that cannot be read or written.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BotError(pub String);

impl std::error::Error for BotError {}

impl fmt::Display for BotError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

#[cfg(test)]
mod tests {
    use super::clip;

    #[test]
    fn clip_bounds_length_and_lines() {
        assert_eq!(clip("short", 10), "short");
        assert_eq!(clip("a\nb", 10), "a b");
        let long = "x".repeat(50_000_000);
        let c = clip(&long, 100);
        assert!(c.len() < 140, "{}", c.len());
        assert!(c.ends_with("(50000000 bytes in all)"));
        // Never cuts inside a character.
        assert_eq!(clip("ééé", 3), "é... (6 bytes in all)");
    }
}
