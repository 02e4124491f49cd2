//! The engine, compiled guests and their instances.

use std::path::Path;
use std::sync::Arc;
use std::time::Duration;

use sha2::{Digest, Sha256};
use wasmtime::component::{Component, InstancePre, Linker};
use wasmtime::{Config, Engine, Store, Trap};

use crate::bindings::exports::patrol::policy::{agent, trainable};
use crate::bot::{self, Bot};
use crate::error::{ErrorKind, GuestError, Result};
use crate::limits::{Limits, Mode, RuntimeConfig};
use crate::types::{Action, ActionSpace, Distribution, Layout, Spec};

/// The name of the agent interface every guest exports.
pub const AGENT_INTERFACE: &str = "patrol:policy/agent@0.1.0";
/// The name of the interface trainable guests export.
pub const TRAINABLE_INTERFACE: &str = "patrol:policy/trainable@0.1.0";

/// Compiles and runs guests. Make one per process (or per [`Mode`]); it is cheap to clone
/// and `Send + Sync`.
///
/// Costs, measured on this machine: compiling a component ~30-55 ms (once per guest);
/// instantiating a compiled guest ~4 µs with the pooling allocator.
#[derive(Clone)]
pub struct Runtime {
    engine: Engine,
    linker: Arc<Linker<HostState>>,
    config: RuntimeConfig,
}

/// What each guest's store holds: its memory limiter.
pub struct HostState {
    limiter: CapLimiter,
}

/// Enforces the memory and table caps, and remembers when one was hit so the error can say so.
struct CapLimiter {
    memory_cap: u64,
    table_cap: u64,
    hit: Option<u64>,
}

impl wasmtime::ResourceLimiter for CapLimiter {
    fn memory_growing(
        &mut self,
        _current: usize,
        desired: usize,
        _maximum: Option<usize>,
    ) -> wasmtime::Result<bool> {
        if desired as u64 > self.memory_cap {
            self.hit = Some(desired as u64);
            // An error (rather than `Ok(false)`) traps the guest at once instead of handing it
            // a failed `memory.grow` it could ignore and retry forever.
            return Err(wasmtime::Error::msg("memory cap reached"));
        }
        Ok(true)
    }

    fn table_growing(
        &mut self,
        _current: usize,
        desired: usize,
        _maximum: Option<usize>,
    ) -> wasmtime::Result<bool> {
        if desired as u64 > self.table_cap {
            return Err(wasmtime::Error::msg(format!(
                "table cap of {} elements reached",
                self.table_cap
            )));
        }
        Ok(true)
    }
}

impl Runtime {
    /// An engine with the given mode and allocator.
    pub fn new(config: RuntimeConfig) -> std::result::Result<Runtime, String> {
        let mut c = Config::new();
        c.parallel_compilation(true);
        match config.mode {
            Mode::Deterministic => {
                c.consume_fuel(true);
                c.cranelift_nan_canonicalization(true);
                c.relaxed_simd_deterministic(true);
            }
            Mode::Timed => {
                c.epoch_interruption(true);
            }
            Mode::Trusted => {}
        }
        if config.pooling {
            let mut pool = wasmtime::PoolingAllocationConfig::default();
            let n = config.pool_instances.max(1);
            pool.total_component_instances(n);
            pool.total_core_instances(n * 4);
            pool.total_memories(n * 2);
            pool.total_tables(n * 4);
            pool.max_memory_size(config.pool_max_memory_bytes as usize);
            c.allocation_strategy(wasmtime::InstanceAllocationStrategy::Pooling(pool));
        }
        let engine = Engine::new(&c).map_err(|e| format!("cannot create the engine: {e}"))?;
        if config.mode == Mode::Timed {
            start_epoch_ticker(&engine, config.epoch_tick_ms.max(1));
        }
        Ok(Runtime {
            linker: Arc::new(Linker::new(&engine)),
            engine,
            config,
        })
    }

    /// The settings this runtime was made with.
    pub fn config(&self) -> &RuntimeConfig {
        &self.config
    }

    /// Loads a guest component or bot file from disk. The guest is named by its file name in
    /// errors.
    pub fn load_file(&self, path: &Path, limits: Limits) -> Result<Guest> {
        let label = path.display().to_string();
        let bytes = std::fs::read(path)
            .map_err(|e| GuestError::new(&label, ErrorKind::Io(e.to_string())))?;
        self.load_bytes(&label, &bytes, limits)
    }

    /// Loads a guest component or bot file from bytes; `label` names it in errors.
    ///
    /// Checks, in order: WebAssembly magic; component, not core module; bot section
    /// integrity; compiles; no imports; exports the agent interface with the right types;
    /// then instantiates once to read and check its spec (and layout, for trainable
    /// guests). A bot file's parameters are checked against its layout.
    pub fn load_bytes(&self, label: &str, bytes: &[u8], limits: Limits) -> Result<Guest> {
        let err = |kind| GuestError::new(label, kind);
        if bytes.len() < 8 || &bytes[..4] != b"\0asm" {
            return Err(err(ErrorKind::NotWasm));
        }
        match bytes[4..8] {
            [0x01, 0x00, 0x00, 0x00] => return Err(err(ErrorKind::NotComponent)),
            [0x0d, 0x00, 0x01, 0x00] => {}
            _ => {
                return Err(err(ErrorKind::Invalid(format!(
                    "unknown WebAssembly version/layer bytes {:02x?}",
                    &bytes[4..8]
                ))));
            }
        }
        let (component_bytes, bot) =
            bot::read_bot(bytes).map_err(|e| err(ErrorKind::BadBotFile(e)))?;
        if limits.memory_bytes > self.config.pool_max_memory_bytes && self.config.pooling {
            return Err(err(ErrorKind::Host(format!(
                "its memory cap of {} bytes is above the runtime's pool maximum of {} bytes",
                limits.memory_bytes, self.config.pool_max_memory_bytes
            ))));
        }
        let component = self
            .compile(&component_bytes)
            .map_err(|e| err(ErrorKind::Invalid(e)))?;

        let ty = component.component_type();
        let imports: Vec<String> = ty
            .imports(&self.engine)
            .map(|(n, _)| n.to_string())
            .collect();
        if !imports.is_empty() {
            return Err(err(ErrorKind::ForbiddenImport { imports }));
        }
        let exports: Vec<String> = ty
            .exports(&self.engine)
            .map(|(n, _)| n.to_string())
            .collect();
        if !exports.iter().any(|e| e == AGENT_INTERFACE) {
            return Err(err(ErrorKind::WrongWorld(if exports.is_empty() {
                "it exports nothing".into()
            } else {
                format!("it exports {}", exports.join(", "))
            })));
        }
        let pre = self
            .linker
            .instantiate_pre(&component)
            .map_err(|e| err(ErrorKind::Host(format!("{e:#}"))))?;
        let agent_idx = agent::GuestIndices::new(&pre).map_err(|e| {
            err(ErrorKind::WrongWorld(format!(
                "its `{AGENT_INTERFACE}` has other types than the contract's: {e:#}"
            )))
        })?;
        let trainable_idx = if exports.iter().any(|e| e == TRAINABLE_INTERFACE) {
            Some(trainable::GuestIndices::new(&pre).map_err(|e| {
                err(ErrorKind::WrongWorld(format!(
                    "its `{TRAINABLE_INTERFACE}` has other types than the contract's: {e:#}"
                )))
            })?)
        } else {
            None
        };

        let sha256 = hex::encode(Sha256::digest(bytes));
        let mut guest = Guest {
            inner: Arc::new(Inner {
                label: label.to_string(),
                runtime: self.clone(),
                pre,
                agent_idx,
                trainable_idx,
                limits,
                bot: None,
                spec: Spec {
                    name: String::new(),
                    obs_size: 0,
                    action_space: ActionSpace::Discrete { n: 1 },
                },
                layout: None,
                sha256,
            }),
        };

        // Read the spec (and layout) once, through a real instance.
        let mut inst = guest.instantiate_raw()?;
        if let Some(bot) = &bot {
            inst.apply_bot(bot)?;
        }
        let spec = inst.describe()?;
        let layout = if inst.is_trainable() {
            Some(inst.layout()?)
        } else {
            None
        };
        if let Some(bot) = &bot
            && spec != bot.meta.spec
        {
            return Err(err(ErrorKind::SpecMismatch(format!(
                "the bot file says {}, the guest says {}",
                serde_json::to_string(&bot.meta.spec).unwrap_or_default(),
                serde_json::to_string(&spec).unwrap_or_default()
            ))));
        }
        drop(inst);
        let inner = Arc::get_mut(&mut guest.inner).expect("no other handle yet");
        inner.spec = spec;
        inner.layout = layout;
        inner.bot = bot;
        Ok(guest)
    }
}

impl Runtime {
    /// Compiles a component, through the cache directory when there is one.
    fn compile(&self, bytes: &[u8]) -> std::result::Result<Component, String> {
        let Some(dir) = &self.config.cache_dir else {
            return Component::new(&self.engine, bytes).map_err(|e| format!("{e:#}"));
        };
        use std::hash::{Hash, Hasher};
        let mut h = std::collections::hash_map::DefaultHasher::new();
        self.engine.precompile_compatibility_hash().hash(&mut h);
        let path = dir.join(format!(
            "{}-{:016x}.cwasm",
            hex::encode(Sha256::digest(bytes)),
            h.finish()
        ));
        if let Ok(compiled) = std::fs::read(&path) {
            // SAFETY: the file was written by `Component::serialize` of this same engine
            // configuration (the key covers it) into a directory the host owns. A corrupt
            // or foreign file is caught by wasmtime's header checks and recompiled below.
            if let Ok(c) = unsafe { Component::deserialize(&self.engine, &compiled) } {
                return Ok(c);
            }
        }
        let component = Component::new(&self.engine, bytes).map_err(|e| format!("{e:#}"))?;
        if let Ok(serialized) = component.serialize() {
            // A cache that cannot be written only costs time.
            let _ = std::fs::create_dir_all(dir);
            let tmp = path.with_extension(format!("tmp{}", std::process::id()));
            if std::fs::write(&tmp, serialized).is_ok() {
                let _ = std::fs::rename(&tmp, &path);
            }
        }
        Ok(component)
    }

    /// The precompiled form of a component, for [`Runtime::deserialize_component`].
    pub fn precompile(&self, bytes: &[u8]) -> std::result::Result<Vec<u8>, String> {
        self.engine
            .precompile_component(bytes)
            .map_err(|e| format!("{e:#}"))
    }

    /// A compiled component from [`Runtime::precompile`] bytes, ready to instantiate.
    ///
    /// # Safety
    /// `compiled` must come from `precompile` of a runtime with the same settings: wasmtime
    /// checks the header, but a crafted file could run arbitrary native code.
    pub unsafe fn deserialize_component(
        &self,
        compiled: &[u8],
    ) -> std::result::Result<Component, String> {
        unsafe { Component::deserialize(&self.engine, compiled) }.map_err(|e| format!("{e:#}"))
    }
}

/// Bumps the engine's epoch every `tick_ms` milliseconds while the engine lives.
fn start_epoch_ticker(engine: &Engine, tick_ms: u64) {
    let weak = engine.weak();
    std::thread::Builder::new()
        .name("patrol-epoch".into())
        .spawn(move || {
            while let Some(engine) = weak.upgrade() {
                engine.increment_epoch();
                drop(engine);
                std::thread::sleep(Duration::from_millis(tick_ms));
            }
        })
        .expect("spawn the epoch thread");
}

struct Inner {
    label: String,
    runtime: Runtime,
    pre: InstancePre<HostState>,
    agent_idx: agent::GuestIndices,
    trainable_idx: Option<trainable::GuestIndices>,
    limits: Limits,
    bot: Option<Bot>,
    spec: Spec,
    layout: Option<Layout>,
    sha256: String,
}

/// A compiled, checked guest. Cheap to clone and `Send + Sync`: share it between threads and
/// [`Guest::instantiate`] one [`Instance`] per match or worker.
#[derive(Clone)]
pub struct Guest {
    inner: Arc<Inner>,
}

impl std::fmt::Debug for Guest {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Guest")
            .field("label", &self.inner.label)
            .field("spec", &self.inner.spec)
            .finish()
    }
}

impl Guest {
    /// The file name or label that names this guest in errors.
    pub fn label(&self) -> &str {
        &self.inner.label
    }

    /// The spec the guest reported at load (after its bot configuration, if any).
    pub fn spec(&self) -> &Spec {
        &self.inner.spec
    }

    /// The network layout, for trainable guests.
    pub fn layout(&self) -> Option<&Layout> {
        self.inner.layout.as_ref()
    }

    /// Whether the guest exports the trainable interface.
    pub fn is_trainable(&self) -> bool {
        self.inner.trainable_idx.is_some()
    }

    /// The bot metadata and parameters, when loaded from a bot file.
    pub fn bot(&self) -> Option<&Bot> {
        self.inner.bot.as_ref()
    }

    /// The limits every instance runs under.
    pub fn limits(&self) -> &Limits {
        &self.inner.limits
    }

    /// The sha256 of the file as loaded, in hex: what certificates name a bot by.
    pub fn sha256(&self) -> &str {
        &self.inner.sha256
    }

    /// The world the guest implements: `policy` (agent + trainable) or `adversary`.
    pub fn world(&self) -> &'static str {
        if self.is_trainable() {
            "policy"
        } else {
            "adversary"
        }
    }

    /// A fresh instance with its own store and memory. A bot's parameters are already set.
    pub fn instantiate(&self) -> Result<Instance> {
        let mut inst = self.instantiate_raw()?;
        if let Some(bot) = &self.inner.bot {
            inst.apply_bot(bot)?;
        }
        Ok(inst)
    }

    fn instantiate_raw(&self) -> Result<Instance> {
        let inner = &self.inner;
        let mut store = Store::new(
            &inner.runtime.engine,
            HostState {
                limiter: CapLimiter {
                    memory_cap: inner.limits.memory_bytes,
                    table_cap: inner.limits.table_elements,
                    hit: None,
                },
            },
        );
        store.limiter(|s| &mut s.limiter);
        let mut inst = Instance {
            spec: inner.spec.clone(),
            guest: self.clone(),
            store,
            agent: None,
            trainable: None,
            poisoned: false,
        };
        inst.arm();
        let instance = match inner.pre.instantiate(&mut inst.store) {
            Ok(i) => i,
            Err(e) => return Err(inst.map_error("instantiate", e)),
        };
        let agent = inner
            .agent_idx
            .load(&mut inst.store, &instance)
            .map_err(|e| inst.map_error("instantiate", e))?;
        let trainable = match &inner.trainable_idx {
            Some(idx) => Some(
                idx.load(&mut inst.store, &instance)
                    .map_err(|e| inst.map_error("instantiate", e))?,
            ),
            None => None,
        };
        inst.agent = Some(agent);
        inst.trainable = trainable;
        Ok(inst)
    }
}

/// One live instance of a guest: its own store, memory and budgets. Not shared between
/// threads; make one per worker. After any failure it is poisoned and refuses further calls.
pub struct Instance {
    guest: Guest,
    /// The spec this instance plays now (a generic guest changes it when it fits a game).
    spec: Spec,
    store: Store<HostState>,
    agent: Option<agent::Guest>,
    trainable: Option<trainable::Guest>,
    poisoned: bool,
}

impl Instance {
    /// The guest this is an instance of.
    pub fn guest(&self) -> &Guest {
        &self.guest
    }

    /// The spec this instance plays now.
    pub fn spec(&self) -> &Spec {
        &self.spec
    }

    fn err(&self, kind: ErrorKind) -> GuestError {
        GuestError::new(&self.guest.inner.label, kind)
    }

    /// Refills the per-call budget.
    fn arm(&mut self) {
        let limits = &self.guest.inner.limits;
        match self.guest.inner.runtime.config.mode {
            Mode::Deterministic => {
                self.store
                    .set_fuel(limits.fuel_per_call)
                    .expect("fuel is enabled in deterministic mode");
            }
            Mode::Timed => {
                // The budget in whole ticks, plus one: the first tick may come at once, so a
                // call never gets less than its budget.
                let tick = self.guest.inner.runtime.config.epoch_tick_ms.max(1);
                self.store
                    .set_epoch_deadline(limits.time_per_call_ms.div_ceil(tick) + 1);
            }
            Mode::Trusted => {}
        }
    }

    /// Turns a wasmtime error into a typed one, and poisons the instance.
    fn map_error(&mut self, call: &'static str, e: wasmtime::Error) -> GuestError {
        self.poisoned = true;
        let limits = &self.guest.inner.limits;
        if let Some(requested) = self.store.data_mut().limiter.hit.take() {
            return self.err(ErrorKind::MemoryCap {
                call,
                cap: limits.memory_bytes,
                requested,
            });
        }
        let kind = match e.downcast_ref::<Trap>() {
            Some(Trap::OutOfFuel) => ErrorKind::OutOfFuel {
                call,
                budget: limits.fuel_per_call,
            },
            Some(Trap::Interrupt) => ErrorKind::OutOfTime {
                call,
                budget_ms: limits.time_per_call_ms,
            },
            Some(t) => ErrorKind::Trap {
                call,
                message: t.to_string(),
            },
            None => {
                let msg = format!("{e:#}");
                if msg.contains("pool") || msg.contains("resource limit") {
                    ErrorKind::Host(msg)
                } else {
                    ErrorKind::Trap { call, message: msg }
                }
            }
        };
        self.err(kind)
    }

    fn ready(&mut self) -> Result<()> {
        if self.poisoned {
            return Err(self.err(ErrorKind::Poisoned));
        }
        self.arm();
        Ok(())
    }

    fn agent(&self) -> agent::Guest {
        self.agent.clone().expect("loaded at instantiation")
    }

    fn trainable(&self) -> Result<trainable::Guest> {
        self.trainable
            .clone()
            .ok_or_else(|| self.err(ErrorKind::NotTrainable))
    }

    /// Whether this guest exports the trainable interface.
    pub fn is_trainable(&self) -> bool {
        self.trainable.is_some()
    }

    /// Asks the guest to describe itself, and checks the answer.
    pub fn describe(&mut self) -> Result<Spec> {
        self.ready()?;
        let a = self.agent();
        let spec: Spec = match a.call_describe(&mut self.store) {
            Ok(s) => s.into(),
            Err(e) => return Err(self.map_error("describe", e)),
        };
        let limits = &self.guest.inner.limits;
        let bad = |reason: String| ErrorKind::InvalidOutput {
            call: "describe",
            reason,
        };
        if spec.name.len() as u64 > limits.max_name_len {
            return Err(self.err(bad(format!(
                "a name of {} bytes, more than the limit of {}",
                spec.name.len(),
                limits.max_name_len
            ))));
        }
        if spec.obs_size == 0 || u64::from(spec.obs_size) > limits.max_list_len {
            return Err(self.err(bad(format!(
                "an observation size of {} (must be 1..={})",
                spec.obs_size, limits.max_list_len
            ))));
        }
        if let Some(p) = spec.action_space.problem(limits.max_list_len as usize) {
            return Err(self.err(bad(format!("an action space that is {p}"))));
        }
        Ok(spec)
    }

    /// Offers the guest a side of a game; it adapts or refuses with a reason.
    pub fn fit(&mut self, obs_size: u32, action_space: &ActionSpace) -> Result<()> {
        self.ready()?;
        let a = self.agent();
        match a.call_fit(&mut self.store, obs_size, &action_space.into()) {
            Ok(Ok(())) => {
                let spec = self.describe()?;
                if spec.obs_size != obs_size || &spec.action_space != action_space {
                    return Err(self.err(ErrorKind::SpecMismatch(format!(
                        "it accepted the game's side but then describes itself as {}",
                        serde_json::to_string(&spec).unwrap_or_default()
                    ))));
                }
                self.spec = spec;
                Ok(())
            }
            Ok(Err(message)) => Err(self.err(ErrorKind::SpecMismatch(format!(
                "it refused the game's side (observation size {obs_size}, action space {}): \
                 {message}",
                serde_json::to_string(action_space).unwrap_or_default()
            )))),
            Err(e) => Err(self.map_error("fit", e)),
        }
    }

    /// Starts an episode.
    pub fn reset(&mut self, seed: u64) -> Result<()> {
        self.ready()?;
        let a = self.agent();
        a.call_reset(&mut self.store, seed)
            .map_err(|e| self.map_error("reset", e))
    }

    /// The distribution of the next action. The observation must have the guest's size; the
    /// answer is checked against its action space.
    pub fn act(&mut self, observation: &[f32]) -> Result<Distribution> {
        let expected = self.spec.obs_size as usize;
        if observation.len() != expected {
            return Err(self.err(ErrorKind::WrongObservationSize {
                expected,
                got: observation.len(),
            }));
        }
        self.ready()?;
        let a = self.agent();
        let d: Distribution = match a.call_act(&mut self.store, observation) {
            Ok(d) => d.into(),
            Err(e) => return Err(self.map_error("act", e)),
        };
        if let Err(kind) = check_distribution(&d, &self.spec.action_space) {
            self.poisoned = true;
            return Err(self.err(kind));
        }
        Ok(d)
    }

    /// Tells the guest its reward, the opponent's action and whether the episode ended.
    pub fn observe(&mut self, reward: f32, opponent: Option<&Action>, done: bool) -> Result<()> {
        self.ready()?;
        let a = self.agent();
        let opp = opponent.map(Into::into);
        a.call_observe(&mut self.store, reward, opp.as_ref(), done)
            .map_err(|e| self.map_error("observe", e))
    }

    /// The network layout of a trainable guest.
    pub fn layout(&mut self) -> Result<Layout> {
        let t = self.trainable()?;
        self.ready()?;
        let layout: Layout = match t.call_get_layout(&mut self.store) {
            Ok(l) => l.into(),
            Err(e) => return Err(self.map_error("layout", e)),
        };
        let count = layout.param_count();
        if count as u64 > self.guest.inner.limits.max_list_len.max(1 << 24) {
            return Err(self.err(ErrorKind::InvalidOutput {
                call: "layout",
                reason: format!("a layout of {count} parameters, too many"),
            }));
        }
        Ok(layout)
    }

    /// Asks a trainable guest to take a layout (and a name).
    pub fn configure(&mut self, name: &str, layout: &Layout) -> Result<()> {
        let t = self.trainable()?;
        self.ready()?;
        match t.call_configure(&mut self.store, name, &layout.into()) {
            Ok(Ok(())) => {
                self.spec = self.describe()?;
                Ok(())
            }
            Ok(Err(message)) => Err(self.err(ErrorKind::Refused {
                call: "configure",
                message,
            })),
            Err(e) => Err(self.map_error("configure", e)),
        }
    }

    /// The flat parameter vector, checked against the layout's length.
    pub fn params(&mut self) -> Result<Vec<f32>> {
        let t = self.trainable()?;
        let expected = self.layout()?.param_count();
        self.ready()?;
        let p = match t.call_params(&mut self.store) {
            Ok(p) => p,
            Err(e) => return Err(self.map_error("params", e)),
        };
        if p.len() != expected {
            return Err(self.err(ErrorKind::WrongOutputLength {
                call: "params",
                what: "the parameter vector".into(),
                expected,
                got: p.len(),
            }));
        }
        if p.iter().any(|x| !x.is_finite()) {
            return Err(self.err(ErrorKind::NonFinite {
                call: "params",
                what: "parameters".into(),
            }));
        }
        Ok(p)
    }

    /// Replaces every parameter. The length is checked against the layout first.
    pub fn set_params(&mut self, params: &[f32]) -> Result<()> {
        let t = self.trainable()?;
        let expected = self.layout()?.param_count();
        self.set_params_unchecked_len(&t, params, expected)
    }

    fn set_params_unchecked_len(
        &mut self,
        t: &trainable::Guest,
        params: &[f32],
        expected: usize,
    ) -> Result<()> {
        if params.len() != expected {
            return Err(self.err(ErrorKind::WrongParamCount {
                expected,
                got: params.len(),
            }));
        }
        self.ready()?;
        match t.call_set_params(&mut self.store, params) {
            Ok(Ok(())) => Ok(()),
            Ok(Err(message)) => Err(self.err(ErrorKind::Refused {
                call: "set-params",
                message,
            })),
            Err(e) => Err(self.map_error("set-params", e)),
        }
    }

    /// Configures and loads a bot's parameters.
    fn apply_bot(&mut self, bot: &Bot) -> Result<()> {
        let t = self.trainable().map_err(|_| {
            self.err(ErrorKind::BadBotFile(
                "it holds parameters but the guest is not trainable".into(),
            ))
        })?;
        let expected = bot.meta.layout.param_count();
        if bot.params.len() != expected {
            return Err(self.err(ErrorKind::WrongParamCount {
                expected,
                got: bot.params.len(),
            }));
        }
        self.configure(&bot.meta.spec.name, &bot.meta.layout)?;
        self.set_params_unchecked_len(&t, &bot.params, expected)
    }

    /// Fuel left from the current call's budget (deterministic mode), for diagnostics.
    pub fn fuel_left(&self) -> Option<u64> {
        self.store.get_fuel().ok()
    }
}

/// Checks a distribution against an action space.
pub fn check_distribution(
    d: &Distribution,
    space: &ActionSpace,
) -> std::result::Result<(), ErrorKind> {
    let len = |what: &str, expected: usize, got: usize| {
        if expected == got {
            Ok(())
        } else {
            Err(ErrorKind::WrongOutputLength {
                call: "act",
                what: what.to_string(),
                expected,
                got,
            })
        }
    };
    let finite = |what: &str, v: &[f32]| {
        if v.iter().all(|x| x.is_finite()) {
            Ok(())
        } else {
            Err(ErrorKind::NonFinite {
                call: "act",
                what: what.to_string(),
            })
        }
    };
    let kind_mismatch = |got: &str| {
        Err(ErrorKind::InvalidOutput {
            call: "act",
            reason: format!(
                "a {got} for the action space {}",
                serde_json::to_string(space).unwrap_or_default()
            ),
        })
    };
    match (d, space) {
        (Distribution::Categorical { logits }, ActionSpace::Discrete { n }) => {
            len("logits", *n as usize, logits.len())?;
            finite("logits", logits)
        }
        (Distribution::Gaussian { mean, log_std }, ActionSpace::Box { low, .. }) => {
            len("the Gaussian mean", low.len(), mean.len())?;
            len("the Gaussian log-std", low.len(), log_std.len())?;
            finite("Gaussian mean", mean)?;
            finite("Gaussian log-std", log_std)
        }
        (Distribution::Exact { action }, space) => match (action, space) {
            (Action::Discrete(a), ActionSpace::Discrete { n }) => {
                if a < n {
                    Ok(())
                } else {
                    Err(ErrorKind::InvalidOutput {
                        call: "act",
                        reason: format!("action {a} out of range 0..{n}"),
                    })
                }
            }
            (Action::Box(v), ActionSpace::Box { low, .. }) => {
                len("the action", low.len(), v.len())?;
                finite("action values", v)
            }
            (Action::Discrete(_), _) => kind_mismatch("discrete action"),
            (Action::Box(_), _) => kind_mismatch("box action"),
        },
        (Distribution::Categorical { .. }, _) => kind_mismatch("categorical distribution"),
        (Distribution::Gaussian { .. }, _) => kind_mismatch("Gaussian distribution"),
    }
}
