//! The engine, compiled guests and their instances.

use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use sha2::{Digest, Sha256};
use wasmtime::component::{Component, InstancePre, Linker};
use wasmtime::{Config, Engine, Store, Trap};

use crate::abi::{
    Budget, ExportIndices, Exports, Floats, RawAction, RawActionSpace, RawBox, RawDistribution,
    RawHead, RawLayout, Text, TooLong, with_budget,
};
use crate::bindings::exports::patrol::policy::{agent as wit, trainable as wtr};
use crate::bot::{self, Bot, BotMeta};
use crate::cache::CompileCache;
use crate::error::{ConfigError, ErrorKind, GuestError, Result, clip};
use crate::limits::{Limits, Mode, RuntimeConfig};
use crate::precheck;
use crate::types::{Action, ActionSpace, Distribution, Layer, Layout, Spec};

/// The name of the agent interface every guest exports.
pub const AGENT_INTERFACE: &str = "patrol:policy/agent@0.1.0";
/// The name of the interface trainable guests export.
pub const TRAINABLE_INTERFACE: &str = "patrol:policy/trainable@0.1.0";

/// Compiles and runs guests. Make one per process (or per [`Mode`]); it is cheap to clone
/// and `Send + Sync`.
///
/// Costs, measured on this machine: compiling a component ~30-55 ms (once per guest, or
/// ~0.3 ms from the compile cache); instantiating a compiled guest ~10 µs with the pooling
/// allocator.
#[derive(Clone)]
pub struct Runtime {
    engine: Engine,
    linker: Arc<Linker<StoreState>>,
    cache: Option<Arc<CompileCache>>,
    config: RuntimeConfig,
}

/// What each guest's store holds: its memory limiter.
struct StoreState {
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
    /// An engine with the given mode and allocator. Refuses settings out of range.
    pub fn new(config: RuntimeConfig) -> std::result::Result<Runtime, ConfigError> {
        config.check()?;
        let mut c = Config::new();
        c.parallel_compilation(true);
        match config.mode {
            Mode::Deterministic => {
                c.consume_fuel(true);
                c.cranelift_nan_canonicalization(true);
                c.relaxed_simd_deterministic(true);
            }
            Mode::Fuel => {
                c.consume_fuel(true);
                c.relaxed_simd_deterministic(true);
            }
            Mode::Timed => {
                c.epoch_interruption(true);
            }
            Mode::Trusted => {}
        }
        if config.pooling {
            let mut pool = wasmtime::PoolingAllocationConfig::default();
            let n = config.pool_instances;
            pool.total_component_instances(n);
            pool.total_core_instances(n.saturating_mul(4));
            pool.total_memories(n.saturating_mul(2));
            pool.total_tables(n.saturating_mul(4));
            pool.max_memory_size(config.pool_max_memory_bytes as usize);
            c.allocation_strategy(wasmtime::InstanceAllocationStrategy::Pooling(pool));
        }
        let engine = Engine::new(&c).map_err(|e| ConfigError::Engine(format!("{e:#}")))?;
        if config.mode == Mode::Timed {
            start_epoch_ticker(&engine, config.epoch_tick_ms)?;
        }
        let cache = match &config.cache_dir {
            Some(dir) => Some(Arc::new(CompileCache::open(dir, &engine)?)),
            None => None,
        };
        Ok(Runtime {
            linker: Arc::new(Linker::new(&engine)),
            engine,
            cache,
            config,
        })
    }

    /// The settings this runtime was made with.
    pub fn config(&self) -> &RuntimeConfig {
        &self.config
    }

    /// Loads a guest component or bot file from disk. The guest is named by its file name in
    /// errors. A file larger than `limits.max_component_bytes` is refused before it is read.
    pub fn load_file(&self, path: &Path, limits: Limits) -> Result<Guest> {
        let label = path.display().to_string();
        let io = |e: std::io::Error| GuestError::new(&label, ErrorKind::Io(e.to_string()));
        let size = std::fs::metadata(path).map_err(io)?.len();
        // A bot file is the component plus its parameters: allow for them too.
        let cap = limits
            .max_component_bytes
            .saturating_add(limits.max_list_len.saturating_mul(4))
            .saturating_add(1 << 20);
        if size > cap {
            return Err(GuestError::new(
                &label,
                ErrorKind::TooLarge {
                    what: "bytes".into(),
                    got: size,
                    limit: cap,
                    field: "max_component_bytes".into(),
                },
            ));
        }
        let bytes = std::fs::read(path).map_err(io)?;
        self.load_bytes(&label, &bytes, limits)
    }

    /// Like [`Runtime::load_file`], but the file must be a bot: a component without a
    /// `patrol-bot` section (a plain guest, or a bot whose section a tool such as
    /// `wasm-tools strip` or `wasm-opt` removed) is refused instead of playing untrained.
    pub fn load_bot_file(&self, path: &Path, limits: Limits) -> Result<Guest> {
        let guest = self.load_file(path, limits)?;
        if guest.bot().is_none() {
            return Err(GuestError::new(guest.label(), ErrorKind::NotABot));
        }
        Ok(guest)
    }

    /// Loads a guest component or bot file from bytes; `label` names it in errors.
    ///
    /// Checks, in order, before compiling anything: WebAssembly magic; component, not core
    /// module; bot section integrity; the size, function count, code size and nesting
    /// against `limits`; no imports; exports the agent interface. Then compiles (or takes
    /// the compiled guest from the cache), checks every export's types, and instantiates
    /// once to read and check its spec (and layout, for trainable guests). A bot file's
    /// parameters are checked against its layout.
    pub fn load_bytes(&self, label: &str, bytes: &[u8], limits: Limits) -> Result<Guest> {
        let err = |kind| GuestError::new(label, kind);
        let (component_bytes, bot) = check_header_and_split(bytes).map_err(err)?;
        if limits.memory_bytes > self.config.pool_max_memory_bytes && self.config.pooling {
            return Err(err(ErrorKind::Host(format!(
                "its memory cap of {} bytes is above the runtime's pool maximum of {} bytes",
                limits.memory_bytes, self.config.pool_max_memory_bytes
            ))));
        }
        check_shape(&component_bytes, &limits).map_err(err)?;
        let (shared, from_cache) = self.prepare(label, component_bytes, limits)?;
        let (spec, layout) = read_spec(&shared, bot.as_ref())?;
        let content_hash = crate::certificate::content_hash(
            &shared.component,
            bot.as_ref().map(|b| (&b.meta, b.params.as_slice())),
        );
        Ok(Guest {
            info: Arc::new(Info {
                spec,
                layout,
                bot,
                sha256: hex::encode(Sha256::digest(bytes)),
                content_hash,
                from_cache,
            }),
            shared,
        })
    }

    /// Compiles a component that passed [`check_shape`] (or takes it from the compile
    /// cache), finds its exports and pre-links it: what every instance of the guest shares.
    /// Says whether it came from the cache.
    fn prepare(
        &self,
        label: &str,
        component_bytes: Vec<u8>,
        limits: Limits,
    ) -> Result<(Arc<Shared>, bool)> {
        let err = |kind| GuestError::new(label, kind);
        let (component, from_cache) = self
            .compile(&component_bytes)
            .map_err(|e| err(ErrorKind::Invalid(e)))?;
        let wrong_world = |e: String| err(ErrorKind::WrongWorld(e));
        let agent = component
            .get_export_index(None, AGENT_INTERFACE)
            .ok_or_else(|| wrong_world(format!("it does not export `{AGENT_INTERFACE}`")))?;
        let trainable = component.get_export_index(None, TRAINABLE_INTERFACE);
        let indices =
            ExportIndices::new(&component, &agent, trainable.as_ref()).map_err(wrong_world)?;
        let pre = self
            .linker
            .instantiate_pre(&component)
            .map_err(|e| err(ErrorKind::Host(format!("{e:#}"))))?;
        let shared = Arc::new(Shared {
            label: label.to_string(),
            runtime: self.clone(),
            pre,
            indices,
            limits,
            component: component_bytes.into(),
            set_params_checked: AtomicBool::new(false),
        });
        Ok((shared, from_cache))
    }

    /// Compiles a component, through the compile cache when there is one. Says whether it
    /// came from the cache.
    fn compile(&self, bytes: &[u8]) -> std::result::Result<(Component, bool), String> {
        if let Some(cache) = &self.cache
            && let Some(c) = cache.get(&self.engine, bytes)
        {
            return Ok((c, true));
        }
        let component = Component::new(&self.engine, bytes).map_err(|e| format!("{e:#}"))?;
        if let Some(cache) = &self.cache {
            // A cache that cannot be written only costs time.
            cache.put(bytes, &component);
        }
        Ok((component, false))
    }
}

/// Refuses, before compiling, a component that imports anything or does not export the
/// agent interface (from its parsed shape, within the limits' bounds).
fn check_shape(component_bytes: &[u8], limits: &Limits) -> std::result::Result<(), ErrorKind> {
    let shape = precheck::shape(component_bytes, limits)?;
    if !shape.imports.is_empty() {
        return Err(ErrorKind::ForbiddenImport {
            imports: clip_names(&shape.imports, limits),
        });
    }
    if !shape.exports.iter().any(|e| e == AGENT_INTERFACE) {
        return Err(ErrorKind::WrongWorld(if shape.exports.is_empty() {
            "it exports nothing".into()
        } else {
            format!(
                "it exports {}",
                clip_names(&shape.exports, limits).join(", ")
            )
        }));
    }
    Ok(())
}

/// Reads a guest's spec (and a trainable guest's layout) once, through a probe instance
/// given the bot's parameters if there is a bot; a bot whose recorded spec is not the one
/// its guest plays is refused.
fn read_spec(shared: &Arc<Shared>, bot: Option<&Bot>) -> Result<(Spec, Option<Layout>)> {
    let mut inst = Instance::new(shared, None)?;
    if let Some(bot) = bot {
        inst.apply_bot(bot)?;
    }
    let spec = inst.describe()?;
    inst.spec = spec.clone();
    inst.probe = false;
    let layout = if inst.is_trainable() {
        Some(inst.layout()?)
    } else {
        None
    };
    if let Some(bot) = bot
        && spec != bot.meta.spec
    {
        return Err(GuestError::new(
            &shared.label,
            ErrorKind::SpecMismatch(format!(
                "the bot file says {}, the guest says {}",
                clip(
                    &serde_json::to_string(&bot.meta.spec).unwrap_or_default(),
                    512
                ),
                clip(&serde_json::to_string(&spec).unwrap_or_default(), 512)
            )),
        ));
    }
    Ok((spec, layout))
}

/// The WebAssembly header checks, then the component without its bot section and the bot.
fn check_header_and_split(bytes: &[u8]) -> std::result::Result<(Vec<u8>, Option<Bot>), ErrorKind> {
    if bytes.len() < 8 || &bytes[..4] != b"\0asm" {
        return Err(ErrorKind::NotWasm);
    }
    match bytes[4..8] {
        [0x01, 0x00, 0x00, 0x00] => return Err(ErrorKind::NotComponent),
        [0x0d, 0x00, 0x01, 0x00] => {}
        _ => {
            return Err(ErrorKind::Invalid(format!(
                "unknown WebAssembly version/layer bytes {:02x?}",
                &bytes[4..8]
            )));
        }
    }
    bot::read_bot(bytes).map_err(|e| ErrorKind::BadBotFile(e.to_string()))
}

/// At most 16 names, each clipped, for an error message.
fn clip_names(names: &[String], limits: &Limits) -> Vec<String> {
    let each = (limits.max_message_len as usize / 8).max(16);
    let mut out: Vec<String> = names.iter().take(16).map(|n| clip(n, each)).collect();
    if names.len() > 16 {
        out.push(format!("and {} more", names.len() - 16));
    }
    out
}

/// Bumps the engine's epoch every `tick_ms` milliseconds while the engine lives.
fn start_epoch_ticker(engine: &Engine, tick_ms: u64) -> std::result::Result<(), ConfigError> {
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
        .map(|_| ())
        .map_err(|e| ConfigError::Engine(format!("cannot start the epoch thread: {e}")))
}

/// What every instance of one guest shares.
struct Shared {
    label: String,
    runtime: Runtime,
    pre: InstancePre<StoreState>,
    indices: ExportIndices,
    limits: Limits,
    /// The component without any bot section, for [`Guest::bake`].
    component: Arc<[u8]>,
    /// Whether a `set-params` was read back once and kept its values.
    set_params_checked: AtomicBool,
}

/// What loading found out about a guest.
struct Info {
    spec: Spec,
    layout: Option<Layout>,
    bot: Option<Bot>,
    sha256: String,
    content_hash: String,
    from_cache: bool,
}

/// A compiled, checked guest. Cheap to clone and `Send + Sync`: share it between threads and
/// [`Guest::instantiate`] one [`Instance`] per match or worker.
#[derive(Clone)]
pub struct Guest {
    shared: Arc<Shared>,
    info: Arc<Info>,
}

impl std::fmt::Debug for Guest {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Guest")
            .field("label", &self.shared.label)
            .field("spec", &self.info.spec)
            .finish()
    }
}

/// Who made a bot and how, for [`Guest::bake`]; the spec, layout and time are filled in.
#[derive(Clone, Debug, PartialEq)]
pub struct BotInfo {
    /// The game it was trained for, as a registry description.
    pub game: String,
    /// Which side it plays: 1 or 2.
    pub player: u8,
    /// How it was made: `init`, `patrol`, `self-play`, ...
    pub method: String,
    /// The seed of the run that made it.
    pub seed: u64,
    /// Anything else to record (a training summary...); `null` for nothing.
    pub extra: serde_json::Value,
}

impl Guest {
    /// The file name or label that names this guest in errors.
    pub fn label(&self) -> &str {
        &self.shared.label
    }

    /// The spec the guest reported at load (after its bot configuration, if any).
    pub fn spec(&self) -> &Spec {
        &self.info.spec
    }

    /// The network layout, for trainable guests.
    pub fn layout(&self) -> Option<&Layout> {
        self.info.layout.as_ref()
    }

    /// Whether the guest exports the trainable interface.
    pub fn is_trainable(&self) -> bool {
        self.shared.indices.is_trainable()
    }

    /// The bot metadata and parameters, when loaded from a bot file.
    pub fn bot(&self) -> Option<&Bot> {
        self.info.bot.as_ref()
    }

    /// The limits every instance runs under.
    pub fn limits(&self) -> &Limits {
        &self.shared.limits
    }

    /// The sha256 of the file as loaded, in hex: what certificates name a bot by.
    pub fn sha256(&self) -> &str {
        &self.info.sha256
    }

    /// The bot's content hash, hex: the sha256 of its component without the `patrol-bot`
    /// section, its parameters and its metadata without any certificate
    /// ([`crate::certificate::content_hash`]). What a certificate names, so a certificate
    /// embedded into the file does not change it.
    pub fn content_hash(&self) -> &str {
        &self.info.content_hash
    }

    /// The certificate embedded in the bot file (`patrol certify --embed`), if there is one
    /// *and* it names this very bot. A file whose `patrol-bot` section was removed or renamed
    /// has no bot, so no certificate: it never passes as certified. The certificate's value
    /// and signature are for [`crate::certificate::Certificate`]'s checks and `patrol verify`.
    pub fn certificate(&self) -> Option<&crate::certificate::Certificate> {
        let cert = self.info.bot.as_ref()?.meta.certificate.as_deref()?;
        cert.check_names(&self.info.content_hash).ok()?;
        Some(cert)
    }

    /// Whether the compiled code came from the runtime's compile cache (rather than being
    /// compiled by this load).
    pub fn from_cache(&self) -> bool {
        self.info.from_cache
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
        let mut inst = Instance::new(&self.shared, Some(self.info.spec.clone()))?;
        if let Some(bot) = &self.info.bot {
            inst.apply_bot(bot)?;
        }
        Ok(inst)
    }

    /// A bot file: this guest's component (without any earlier bot section) with `params`
    /// for `layout` and the metadata embedded. The guest is configured with the layout and
    /// given the parameters first (its `set-params` read back), so a file that would not
    /// play these parameters is never written. A bot's own layout and parameters are applied
    /// first, as [`Guest::instantiate`] does: its bare component's default layout need not
    /// fit the bot's game.
    pub fn bake(
        &self,
        name: &str,
        layout: &Layout,
        params: &[f32],
        info: BotInfo,
    ) -> Result<Vec<u8>> {
        let mut inst = self.instantiate()?;
        if inst.layout()? != *layout {
            inst.configure(name, layout)?;
        }
        inst.set_params(params)?;
        let meta = BotMeta {
            game: info.game,
            player: info.player,
            method: info.method,
            seed: info.seed,
            created: bot::now_rfc3339(),
            spec: inst.describe()?,
            layout: layout.clone(),
            extra: info.extra,
            certificate: None,
        };
        bot::write_bot(&self.shared.component, &meta, params)
            .map_err(|e| GuestError::new(&self.shared.label, ErrorKind::BadBotFile(e.to_string())))
    }
}

/// One live instance of a guest: its own store, memory and budgets. Not shared between
/// threads; make one per worker. After any failure it is poisoned and refuses further calls.
pub struct Instance {
    shared: Arc<Shared>,
    /// The spec this instance plays now (a generic guest changes it when it fits a game).
    spec: Spec,
    /// The load-time probe before it has read the guest's spec: `spec` is a stand-in, and
    /// a layout is not checked against it.
    probe: bool,
    store: Store<StoreState>,
    exports: Exports,
    /// The layout's parameter count, once read.
    param_count: Option<usize>,
    poisoned: bool,
}

impl Instance {
    /// A fresh instance that plays `spec`; `None` for the load-time probe, which has yet to
    /// read it (see [`read_spec`]).
    fn new(shared: &Arc<Shared>, spec: Option<Spec>) -> Result<Instance> {
        let limits = &shared.limits;
        let mut store = Store::new(
            &shared.runtime.engine,
            StoreState {
                limiter: CapLimiter {
                    memory_cap: limits.memory_bytes,
                    table_cap: limits.table_elements,
                    hit: None,
                },
            },
        );
        store.limiter(|s| &mut s.limiter);
        arm(&mut store, shared);
        let label = || shared.label.clone();
        let instance = match shared.pre.instantiate(&mut store) {
            Ok(i) => i,
            Err(e) => {
                return Err(GuestError::new(
                    label(),
                    map_error(&mut store, shared, "instantiate", e),
                ));
            }
        };
        let exports = shared
            .indices
            .load(&mut store, &instance)
            .map_err(|e| GuestError::new(label(), ErrorKind::WrongWorld(e)))?;
        Ok(Instance {
            shared: shared.clone(),
            probe: spec.is_none(),
            spec: spec.unwrap_or(Spec {
                name: String::new(),
                obs_size: 0,
                action_space: ActionSpace::Discrete { n: 1 },
            }),
            store,
            exports,
            param_count: None,
            poisoned: false,
        })
    }

    /// The file name or label of the guest this is an instance of.
    pub fn label(&self) -> &str {
        &self.shared.label
    }

    /// The spec this instance plays now.
    pub fn spec(&self) -> &Spec {
        &self.spec
    }

    fn err(&self, kind: ErrorKind) -> GuestError {
        GuestError::new(&self.shared.label, kind)
    }

    /// A failed answer: poisons the instance.
    fn bad(&mut self, kind: ErrorKind) -> GuestError {
        self.poisoned = true;
        self.err(kind)
    }

    fn limits(&self) -> &Limits {
        &self.shared.limits
    }

    /// Turns a wasmtime error into a typed one, and poisons the instance.
    fn fail(&mut self, call: &'static str, e: wasmtime::Error) -> GuestError {
        self.poisoned = true;
        let kind = map_error(&mut self.store, &self.shared, call, e);
        self.err(kind)
    }

    fn ready(&mut self) -> Result<()> {
        if self.poisoned {
            return Err(self.err(ErrorKind::Poisoned));
        }
        arm(&mut self.store, &self.shared);
        Ok(())
    }

    /// Whether this guest exports the trainable interface.
    pub fn is_trainable(&self) -> bool {
        self.exports.is_trainable()
    }

    /// What each kind of list or string in an answer may hold, from the limits.
    fn budget(&self) -> Budget {
        let l = self.limits();
        let cap = |v: u64| usize::try_from(v).unwrap_or(usize::MAX);
        Budget {
            floats: cap(l.max_list_len),
            layers: cap(l.max_layers),
            text: cap(l.max_message_len),
        }
    }

    /// A guest's message (a refusal) as one line of at most `max_message_len` bytes.
    fn message(&self, t: Text) -> String {
        let max = self.limits().max_message_len as usize;
        if t.len > t.text.len() {
            // Cut while it was lifted: say how long it was.
            format!("{}... ({} bytes in all)", clip(&t.text, max), t.len)
        } else {
            clip(&t.text, max)
        }
    }

    /// A list of floats the guest returned, checked to have `expected` finite values.
    fn floats(
        &mut self,
        call: &'static str,
        what: &str,
        list: Floats,
        expected: usize,
    ) -> Result<Vec<f32>> {
        let v = list.0;
        if v.len() != expected {
            return Err(self.bad(ErrorKind::WrongOutputLength {
                call,
                what: what.to_string(),
                expected,
                got: v.len(),
            }));
        }
        if !v.iter().all(|x| x.is_finite()) {
            return Err(self.bad(ErrorKind::NonFinite {
                call,
                what: what.to_string(),
            }));
        }
        Ok(v)
    }

    /// A box the guest described (its lists already bounded by `max_list_len` in the lift).
    fn raw_box(&mut self, call: &'static str, b: RawBox) -> Result<(Vec<f32>, Vec<f32>)> {
        let dim = b.low.0.len();
        let low = self.floats(call, "the box's low bounds", b.low, dim)?;
        let high = self.floats(call, "the box's high bounds", b.high, dim)?;
        Ok((low, high))
    }

    /// Asks the guest to describe itself, and checks the answer.
    pub fn describe(&mut self) -> Result<Spec> {
        self.ready()?;
        let max_name = self.limits().max_name_len;
        let budget = Budget {
            text: usize::try_from(max_name).unwrap_or(usize::MAX),
            ..self.budget()
        };
        let f = self.exports.describe();
        let (raw,) = match with_budget(budget, || f.call(&mut self.store, ())) {
            Ok(r) => r,
            Err(e) => return Err(self.fail("describe", e)),
        };
        let call = "describe";
        let bad = |reason: String| ErrorKind::InvalidOutput { call, reason };
        if raw.name.len as u64 > max_name {
            return Err(self.bad(bad(format!(
                "a name of {} bytes, more than the limit of {max_name}",
                raw.name.len
            ))));
        }
        let name = raw.name.text;
        let action_space = match raw.action_space {
            RawActionSpace::Discrete(n) => ActionSpace::Discrete { n },
            RawActionSpace::Box(b) => {
                let (low, high) = self.raw_box(call, b)?;
                ActionSpace::Box { low, high }
            }
        };
        let spec = Spec {
            name,
            obs_size: raw.obs_size,
            action_space,
        };
        let max_list = self.limits().max_list_len;
        if spec.obs_size == 0 || u64::from(spec.obs_size) > max_list {
            return Err(self.bad(bad(format!(
                "an observation size of {} (must be 1..={max_list})",
                spec.obs_size
            ))));
        }
        if let Some(p) = spec.action_space.problem(max_list as usize) {
            return Err(self.bad(bad(format!("an action space that is {p}"))));
        }
        Ok(spec)
    }

    /// Offers the guest a side of a game; it adapts or refuses with a reason.
    pub fn fit(&mut self, obs_size: u32, action_space: &ActionSpace) -> Result<()> {
        self.ready()?;
        let space: wit::ActionSpace = action_space.into();
        let f = self.exports.fit();
        let budget = self.budget();
        let answer = match with_budget(budget, || f.call(&mut self.store, (obs_size, &space))) {
            Ok((r,)) => r,
            Err(e) => return Err(self.fail("fit", e)),
        };
        match answer {
            Ok(()) => {
                let spec = self.describe()?;
                if spec.obs_size != obs_size || &spec.action_space != action_space {
                    return Err(self.bad(ErrorKind::SpecMismatch(format!(
                        "it accepted the game's side but then describes itself as {}",
                        clip(&serde_json::to_string(&spec).unwrap_or_default(), 512)
                    ))));
                }
                self.spec = spec;
                Ok(())
            }
            Err(message) => {
                let message = self.message(message);
                Err(self.err(ErrorKind::SpecMismatch(format!(
                    "it refused the game's side (observation size {obs_size}, action space \
                     {}): {message}",
                    clip(
                        &serde_json::to_string(action_space).unwrap_or_default(),
                        512
                    )
                ))))
            }
        }
    }

    /// Starts an episode.
    pub fn reset(&mut self, seed: u64) -> Result<()> {
        self.ready()?;
        let f = self.exports.reset();
        with_budget(Budget::default(), || f.call(&mut self.store, (seed,)))
            .map_err(|e| self.fail("reset", e))
    }

    /// The distribution of the next action. The observation must have the guest's size; the
    /// answer is checked against its action space (lengths before anything is copied).
    pub fn act(&mut self, observation: &[f32]) -> Result<Distribution> {
        let expected = self.spec.obs_size as usize;
        if observation.len() != expected {
            return Err(self.err(ErrorKind::WrongObservationSize {
                expected,
                got: observation.len(),
            }));
        }
        self.ready()?;
        // Every list of the answer has the action space's size: a longer one is refused as
        // it is lifted, before it is copied.
        let budget = Budget {
            floats: self.spec.action_space.size(),
            layers: 0,
            text: 0,
        };
        let f = self.exports.act();
        let (raw,) = match with_budget(budget, || f.call(&mut self.store, (observation,))) {
            Ok(r) => r,
            Err(e) => {
                if let Some(t) = e.downcast_ref::<TooLong>() {
                    let what = match self.spec.action_space {
                        ActionSpace::Discrete { .. } => "logits",
                        ActionSpace::Box { .. } => "the Gaussian's mean or log-std, or the action",
                    };
                    let (expected, got) = (t.max, t.len);
                    return Err(self.bad(ErrorKind::WrongOutputLength {
                        call: "act",
                        what: what.into(),
                        expected,
                        got,
                    }));
                }
                return Err(self.fail("act", e));
            }
        };
        self.lift_distribution(raw)
    }

    /// Checks a distribution against this instance's action space and copies it.
    fn lift_distribution(&mut self, raw: RawDistribution) -> Result<Distribution> {
        // The space's size, not a copy of it: a box's bounds are two lists.
        let (discrete, size) = match &self.spec.action_space {
            ActionSpace::Discrete { n } => (true, *n as usize),
            ActionSpace::Box { low, .. } => (false, low.len()),
        };
        let got = match (raw, discrete) {
            (RawDistribution::Categorical(logits), true) => {
                return Ok(Distribution::Categorical {
                    logits: self.floats("act", "logits", logits, size)?,
                });
            }
            (RawDistribution::Gaussian(g), false) => {
                let mean = self.floats("act", "the Gaussian mean", g.mean, size)?;
                let log_std = self.floats("act", "the Gaussian log-std", g.log_std, size)?;
                return Ok(Distribution::Gaussian { mean, log_std });
            }
            (RawDistribution::Exact(RawAction::Discrete(a)), true) => {
                if (a as usize) < size {
                    return Ok(Distribution::Exact {
                        action: Action::Discrete(a),
                    });
                }
                return Err(self.bad(ErrorKind::InvalidOutput {
                    call: "act",
                    reason: format!("action {a} out of range 0..{size}"),
                }));
            }
            (RawDistribution::Exact(RawAction::Box(v)), false) => {
                return Ok(Distribution::Exact {
                    action: Action::Box(self.floats("act", "the action", v, size)?),
                });
            }
            (RawDistribution::Exact(RawAction::Discrete(_)), _) => "discrete action",
            (RawDistribution::Exact(RawAction::Box(_)), _) => "box action",
            (RawDistribution::Categorical(_), _) => "categorical distribution",
            (RawDistribution::Gaussian(_), _) => "Gaussian distribution",
        };
        let reason = format!(
            "a {got} for the action space {}",
            clip(
                &serde_json::to_string(&self.spec.action_space).unwrap_or_default(),
                256
            )
        );
        Err(self.bad(ErrorKind::InvalidOutput {
            call: "act",
            reason,
        }))
    }

    /// Tells the guest its reward, the opponent's action and whether the episode ended.
    pub fn observe(&mut self, reward: f32, opponent: Option<&Action>, done: bool) -> Result<()> {
        self.ready()?;
        let opp: Option<wit::Action> = opponent.map(Into::into);
        let f = self.exports.observe();
        with_budget(Budget::default(), || {
            f.call(&mut self.store, (reward, opp.as_ref(), done))
        })
        .map_err(|e| self.fail("observe", e))
    }

    fn not_trainable(&self) -> GuestError {
        self.err(ErrorKind::NotTrainable)
    }

    /// The network layout of a trainable guest, validated: sizes with checked arithmetic,
    /// each layer's inputs equal to the previous outputs, the first to the observation size,
    /// the last outputs to the head, and the head to the action space the guest describes.
    pub fn layout(&mut self) -> Result<Layout> {
        let f = self
            .exports
            .get_layout()
            .ok_or_else(|| self.not_trainable())?;
        self.ready()?;
        let budget = self.budget();
        let (raw,) = match with_budget(budget, || f.call(&mut self.store, ())) {
            Ok(r) => r,
            Err(e) => return Err(self.fail("get-layout", e)),
        };
        let layout = self.lift_layout(raw)?;
        if let Err(reason) = layout.validate() {
            return Err(self.bad(ErrorKind::InvalidOutput {
                call: "get-layout",
                reason: format!("a layout that does not describe a network: {reason}"),
            }));
        }
        let spec = &self.spec;
        // The load-time probe has no spec yet; every other instance checks against it.
        if !self.probe
            && (layout.obs_size != spec.obs_size || layout.action_space() != spec.action_space)
        {
            let reason = format!(
                "a layout for observations of {} values and the action space {}, but it \
                 describes itself as playing {} values and {}",
                layout.obs_size,
                clip(
                    &serde_json::to_string(&layout.action_space()).unwrap_or_default(),
                    256
                ),
                spec.obs_size,
                clip(
                    &serde_json::to_string(&spec.action_space).unwrap_or_default(),
                    256
                ),
            );
            return Err(self.bad(ErrorKind::InvalidOutput {
                call: "get-layout",
                reason,
            }));
        }
        self.param_count = Some(layout.param_count());
        Ok(layout)
    }

    /// The host's form of a layout (its lists bounded by the limits in the lift).
    fn lift_layout(&mut self, raw: RawLayout) -> Result<Layout> {
        let call = "get-layout";
        let layers: Vec<wtr::Layer> = raw.layers.0;
        let head = match raw.head {
            RawHead::Categorical(n) => crate::types::Head::Categorical { n },
            RawHead::Gaussian(b) => {
                let (low, high) = self.raw_box(call, b)?;
                crate::types::Head::Gaussian { low, high }
            }
        };
        Ok(Layout {
            obs_size: raw.obs_size,
            layers: layers
                .into_iter()
                .map(|l| Layer {
                    inputs: l.inputs,
                    outputs: l.outputs,
                    activation: l.activation.into(),
                })
                .collect(),
            head,
            obs_normalization: raw.obs_normalization,
            obs_clip: raw.obs_clip,
        })
    }

    /// Asks a trainable guest to take a layout (and a name).
    pub fn configure(&mut self, name: &str, layout: &Layout) -> Result<()> {
        let f = self
            .exports
            .configure()
            .ok_or_else(|| self.not_trainable())?;
        self.ready()?;
        let wl: wtr::Layout = layout.into();
        let budget = self.budget();
        let answer = match with_budget(budget, || f.call(&mut self.store, (name, &wl))) {
            Ok((r,)) => r,
            Err(e) => return Err(self.fail("configure", e)),
        };
        match answer {
            Ok(()) => {
                self.param_count = None;
                self.spec = self.describe()?;
                Ok(())
            }
            Err(m) => self.refused("configure", m),
        }
    }

    fn refused<T>(&self, call: &'static str, m: Text) -> Result<T> {
        let message = self.message(m);
        Err(self.err(ErrorKind::Refused { call, message }))
    }

    /// The parameter count of the current layout (read from the guest once).
    fn param_count(&mut self) -> Result<usize> {
        match self.param_count {
            Some(n) => Ok(n),
            None => Ok(self.layout()?.param_count()),
        }
    }

    /// The flat parameter vector, checked against the layout's length before it is copied.
    pub fn params(&mut self) -> Result<Vec<f32>> {
        let f = self.exports.params().ok_or_else(|| self.not_trainable())?;
        let expected = self.param_count()?;
        self.ready()?;
        let budget = Budget {
            floats: expected,
            layers: 0,
            text: 0,
        };
        let (list,) = match with_budget(budget, || f.call(&mut self.store, ())) {
            Ok(r) => r,
            Err(e) => return Err(self.fail("params", e)),
        };
        self.floats("params", "the parameter vector", list, expected)
    }

    /// Replaces every parameter. The length is checked against the layout first. The first
    /// time any instance of this guest takes parameters, they are read back: a guest whose
    /// `set-params` answers Ok but keeps other values is refused here, by name, before
    /// anything trains on it or bakes it into a bot.
    pub fn set_params(&mut self, params: &[f32]) -> Result<()> {
        let f = self
            .exports
            .set_params()
            .ok_or_else(|| self.not_trainable())?;
        let expected = self.param_count()?;
        if params.len() != expected {
            return Err(self.err(ErrorKind::WrongParamCount {
                expected,
                got: params.len(),
            }));
        }
        self.ready()?;
        let budget = self.budget();
        let answer = match with_budget(budget, || f.call(&mut self.store, (params,))) {
            Ok((r,)) => r,
            Err(e) => return Err(self.fail("set-params", e)),
        };
        if let Err(m) = answer {
            return self.refused("set-params", m);
        }
        if !self.shared.set_params_checked.load(Ordering::Relaxed) {
            let back = self.params()?;
            if let Some(i) = (0..expected).find(|&i| back[i].to_bits() != params[i].to_bits()) {
                return Err(self.bad(ErrorKind::InvalidOutput {
                    call: "set-params",
                    reason: format!(
                        "it accepted {expected} parameters but `params` then returns others \
                         (parameter {i}: set {}, read back {}); its `set-params` must store \
                         the values it accepts",
                        params[i], back[i]
                    ),
                }));
            }
            self.shared
                .set_params_checked
                .store(true, Ordering::Relaxed);
        }
        Ok(())
    }

    /// Configures and loads a bot's parameters.
    fn apply_bot(&mut self, bot: &Bot) -> Result<()> {
        if !self.is_trainable() {
            return Err(self.err(ErrorKind::BadBotFile(
                "it holds parameters but the guest is not trainable".into(),
            )));
        }
        bot.meta.layout.validate().map_err(|reason| {
            self.err(ErrorKind::BadBotFile(format!(
                "its layout does not describe a network: {reason}"
            )))
        })?;
        let expected = bot.meta.layout.param_count();
        if bot.params.len() != expected {
            return Err(self.err(ErrorKind::WrongParamCount {
                expected,
                got: bot.params.len(),
            }));
        }
        self.configure(&bot.meta.spec.name, &bot.meta.layout)?;
        self.set_params(&bot.params)
    }

    /// Fuel left from the current call's budget (fuel modes), for diagnostics.
    pub fn fuel_left(&self) -> Option<u64> {
        self.store.get_fuel().ok()
    }
}

/// Refills the per-call budget.
fn arm(store: &mut Store<StoreState>, shared: &Shared) {
    let limits = &shared.limits;
    let config = &shared.runtime.config;
    match config.mode {
        Mode::Deterministic | Mode::Fuel => {
            store
                .set_fuel(limits.fuel_per_call)
                .expect("fuel is enabled in the fuel modes");
        }
        Mode::Timed => {
            // The budget in whole ticks, plus one: the first tick may come at once, so a
            // call never gets less than its budget.
            store.set_epoch_deadline(
                limits
                    .time_per_call_ms
                    .div_ceil(config.epoch_tick_ms)
                    .saturating_add(1),
            );
        }
        Mode::Trusted => {}
    }
}

/// What a wasmtime error from a guest call means.
fn map_error(
    store: &mut Store<StoreState>,
    shared: &Shared,
    call: &'static str,
    e: wasmtime::Error,
) -> ErrorKind {
    let limits = &shared.limits;
    if let Some(requested) = store.data_mut().limiter.hit.take() {
        return ErrorKind::MemoryCap {
            call,
            cap: limits.memory_bytes,
            requested,
        };
    }
    if let Some(t) = e.downcast_ref::<TooLong>() {
        // `params` budgets exactly the expected length (`act` says which list itself);
        // other answers the limits.
        return match call {
            "params" => ErrorKind::WrongOutputLength {
                call,
                what: "a list".into(),
                expected: t.max,
                got: t.len,
            },
            _ => ErrorKind::InvalidOutput {
                call,
                reason: format!("{t} (raise `max_list_len` or `max_layers` if intended)"),
            },
        };
    }
    if let Some(p) = e.downcast_ref::<wasmtime::PoolConcurrencyLimitError>() {
        return ErrorKind::Host(format!(
            "{p}: the runtime's pool holds {} live instances (`pool_instances`); make the \
             runtime with a larger pool or run fewer at once",
            shared.runtime.config.pool_instances
        ));
    }
    match e.downcast_ref::<Trap>() {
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
        None => ErrorKind::Trap {
            call,
            message: clip(&format!("{e:#}"), limits.max_message_len as usize),
        },
    }
}
