//! The subcommands.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, anyhow, bail};
use clap::{Args, ValueEnum};
use patrol_games::Game;
use patrol_learn::bounds;
use patrol_learn::init::{ACTOR_OUTPUT_GAIN, init_params};
use patrol_learn::output::{RunFolder, RunStatus, check_new_file, write_atomic};
use patrol_learn::{MatchConfig, play_match};
use patrol_runtime::{
    Activation, BotInfo, Guest, Head, Layout, Limits, Mode, Runtime, RuntimeConfig,
};
use serde_json::json;

/// Where a guest comes from, and how it runs.
#[derive(Args, Clone)]
pub struct RunOpts {
    /// Per-guest limits as a JSON file (fields: fuel_per_call, time_per_call_ms,
    /// memory_bytes, table_elements, max_list_len, max_name_len; all optional).
    #[arg(long, value_name = "FILE")]
    pub limits: Option<PathBuf>,
    /// How guests are metered: fuel (budgets in instructions: replayable on one
    /// architecture), deterministic (fuel and NaN canonicalisation: replayable on any, ~3x
    /// slower), timed (wall clock) or trusted (no checks; only for your own guests).
    #[arg(long, value_enum, default_value_t = ModeArg::Fuel)]
    pub mode: ModeArg,
    /// Where compiled guests are kept between runs (default: `$PATROL_CACHE_DIR`, else
    /// `$XDG_CACHE_HOME/patrol/compiled`, else `~/.cache/patrol/compiled`). Python and
    /// JavaScript guests take 15-30 s to compile; from the cache, about a millisecond.
    #[arg(long, value_name = "DIR")]
    pub cache_dir: Option<PathBuf>,
    /// Compile every guest afresh and keep nothing on disk.
    #[arg(long, conflicts_with = "cache_dir")]
    pub no_cache: bool,
}

#[derive(Clone, Copy, ValueEnum)]
pub enum ModeArg {
    Deterministic,
    Fuel,
    Timed,
    Trusted,
}

/// The compile cache's default folder (see `RunOpts::cache_dir`), if there is a home to put
/// it in.
pub fn default_cache_dir() -> Option<PathBuf> {
    let var = |name: &str| {
        std::env::var_os(name)
            .filter(|v| !v.is_empty())
            .map(PathBuf::from)
    };
    var("PATROL_CACHE_DIR")
        .or_else(|| var("XDG_CACHE_HOME").map(|d| d.join("patrol/compiled")))
        .or_else(|| var("HOME").map(|d| d.join(".cache/patrol/compiled")))
}

impl RunOpts {
    /// The metering mode asked for.
    pub fn mode(&self) -> Mode {
        match self.mode {
            ModeArg::Deterministic => Mode::Deterministic,
            ModeArg::Fuel => Mode::Fuel,
            ModeArg::Timed => Mode::Timed,
            ModeArg::Trusted => Mode::Trusted,
        }
    }

    /// A runtime whose instance pool holds what `threads` match workers use at once.
    pub fn runtime(&self, threads: usize) -> Result<Runtime> {
        runtime_for(self.mode(), threads, self.cache_location())
    }

    /// The compile cache's folder, or none with `--no-cache`.
    pub fn cache_location(&self) -> Option<PathBuf> {
        if self.no_cache {
            None
        } else {
            self.cache_dir.clone().or_else(default_cache_dir)
        }
    }

    pub fn limits(&self) -> Result<Limits> {
        match &self.limits {
            None => Ok(Limits::default()),
            Some(p) => {
                let text = read_fields_file(p, "limits file")?;
                Limits::from_json(&text).map_err(|e| anyhow!("limits file `{}`: {e}", p.display()))
            }
        }
    }
}

/// A runtime in `mode` whose pooling allocator holds the guest instances of `threads`
/// workers ([`bounds::pool_instances_for`]): the default pool of 64 would run out at 32
/// match workers.
pub fn runtime_for(mode: Mode, threads: usize, cache_dir: Option<PathBuf>) -> Result<Runtime> {
    let defaults = RuntimeConfig::default();
    Runtime::new(RuntimeConfig {
        mode,
        pool_instances: defaults
            .pool_instances
            .max(bounds::pool_instances_for(threads)),
        cache_dir,
        ..defaults
    })
    .map_err(|e| anyhow!(e))
}

/// Reads a settings file (limits, a solver config, a toy game) and checks its shape: a JSON
/// file must hold one object of fields (serde would otherwise take an array's items as the
/// fields in order). TOML files are tables by construction. Returns the text.
pub fn read_fields_file(path: &Path, what: &str) -> Result<String> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read the {what} `{}`", path.display()))?;
    let is_toml = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("toml"));
    if !is_toml {
        // A syntax error is left to the reader, which says where it is.
        if let Ok(v) = serde_json::from_str::<serde_json::Value>(&text) {
            let got = match v {
                serde_json::Value::Object(_) => return Ok(text),
                serde_json::Value::Array(_) => "an array",
                serde_json::Value::String(_) => "a string",
                serde_json::Value::Number(_) => "a number",
                serde_json::Value::Bool(_) => "a boolean",
                serde_json::Value::Null => "null",
            };
            bail!(
                "the {what} `{}` must be a JSON object of fields, got {got}",
                path.display()
            );
        }
    }
    Ok(text)
}

/// `--threads`: at least 1, at most [`bounds::MAX_THREADS`].
pub fn parse_threads(text: &str) -> std::result::Result<usize, String> {
    let n: usize = text
        .parse()
        .map_err(|_| format!("`{text}` is not a thread count"))?;
    bounds::threads(Some(n), "--threads").map_err(|e| e.to_string())
}

/// `--episodes`: at least 1, at most [`bounds::MAX_EPISODES`].
pub fn parse_episodes(text: &str) -> std::result::Result<u64, String> {
    let n: u64 = text
        .parse()
        .map_err(|_| format!("`{text}` is not a number of episodes"))?;
    bounds::episodes(n, "--episodes").map_err(|e| e.to_string())
}

/// The component of the built-in guest `name` (as in `builtin:NAME`).
pub fn builtin_bytes(name: &str) -> Result<&'static [u8]> {
    patrol_guests::by_name(name).ok_or_else(|| {
        anyhow!(
            "no built-in guest `{name}`; built-in guests: {}",
            patrol_guests::names().join(", ")
        )
    })
}

/// Loads a guest from a file, or a built-in one as `builtin:NAME`. A trainable guest file
/// without a bot section plays its own (untrained) parameters: say so on stderr, since that
/// is what a bot stripped by `wasm-tools strip` or `wasm-opt` looks like.
pub fn load_guest(runtime: &Runtime, source: &str, limits: Limits) -> Result<Guest> {
    if let Some(name) = source.strip_prefix("builtin:") {
        return Ok(runtime.load_bytes(source, builtin_bytes(name)?, limits)?);
    }
    let guest = runtime.load_file(Path::new(source), limits)?;
    if let Some(note) = no_bot_note(&guest) {
        eprintln!("note: `{source}` {note}");
    }
    Ok(guest)
}

/// What to say of a trainable guest that carries no bot section.
fn no_bot_note(guest: &Guest) -> Option<&'static str> {
    (guest.is_trainable() && guest.bot().is_none()).then_some(
        "has no `patrol-bot` section: it plays the guest's own parameters, untrained (a \
         plain guest, or a bot whose section `wasm-tools strip` or `wasm-opt` removed)",
    )
}

fn print_json(v: &impl serde::Serialize) -> Result<()> {
    println!("{}", serde_json::to_string_pretty(v)?);
    Ok(())
}

#[derive(Args)]
pub struct InspectArgs {
    /// A guest component or bot file, or `builtin:NAME`.
    pub file: String,
    #[command(flatten)]
    pub run: RunOpts,
}

pub fn inspect(a: InspectArgs) -> Result<()> {
    let runtime = a.run.runtime(1)?;
    let guest = load_guest(&runtime, &a.file, a.run.limits()?)?;
    let report = inspect_json(&guest);
    print_json(&report)
}

fn inspect_json(guest: &Guest) -> serde_json::Value {
    json!({
        "file": guest.label(),
        "sha256": guest.sha256(),
        "world": guest.world(),
        "spec": guest.spec(),
        "layout": guest.layout(),
        "param_count": guest.layout().map(Layout::param_count),
        "bot": guest.bot().map(|b| &b.meta),
        "bot_section": if guest.bot().is_some() { "present" } else { "absent" },
        "note": no_bot_note(guest),
        "compiled": if guest.from_cache() { "from the compile cache" } else { "now" },
        "limits": guest.limits(),
    })
}

#[derive(Args)]
pub struct ActArgs {
    /// A guest component or bot file, or `builtin:NAME`.
    pub file: String,
    /// The observation: comma-separated numbers (e.g. `--obs 0.5,-1,2`), or a JSON array.
    #[arg(long, allow_hyphen_values = true)]
    pub obs: String,
    /// The seed passed to the guest's `reset` before the call.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    #[command(flatten)]
    pub run: RunOpts,
}

/// Parses `--hidden 64,64` (empty: no hidden layers); every size must be positive.
pub fn parse_hidden(text: &str) -> Result<Vec<u32>> {
    if text.trim().is_empty() {
        return Ok(Vec::new());
    }
    text.split(',')
        .map(|h| {
            h.trim()
                .parse::<u32>()
                .ok()
                .filter(|&n| n > 0)
                .ok_or_else(|| anyhow!("--hidden: `{h}` is not a positive layer size"))
        })
        .collect()
}

/// Parses `1,2,3` or `[1,2,3]`.
pub fn parse_floats(text: &str) -> Result<Vec<f32>> {
    let t = text.trim();
    let inner = t
        .strip_prefix('[')
        .and_then(|s| s.strip_suffix(']'))
        .unwrap_or(t);
    if inner.trim().is_empty() {
        return Ok(Vec::new());
    }
    inner
        .split(',')
        .map(|x| {
            let x = x.trim();
            x.parse::<f32>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| anyhow!("`{x}` in `{text}` is not a finite number"))
        })
        .collect()
}

pub fn act(a: ActArgs) -> Result<()> {
    let runtime = a.run.runtime(1)?;
    let guest = load_guest(&runtime, &a.file, a.run.limits()?)?;
    let obs = parse_floats(&a.obs).context("bad --obs")?;
    let mut inst = guest.instantiate()?;
    inst.reset(a.seed)?;
    let d = inst.act(&obs)?;
    print_json(&d)
}

#[derive(Clone, Copy, ValueEnum)]
pub enum ActivationArg {
    Tanh,
    Relu,
    Identity,
}

#[derive(Args)]
pub struct NewBotArgs {
    /// Take the observation size and action space from this game (a registry description,
    /// e.g. `matching-pennies` or `euclid-2s`).
    #[arg(long)]
    pub game: Option<String>,
    /// Which side of the game the bot plays: 1 or 2.
    #[arg(long, default_value_t = 1)]
    pub player: u8,
    /// Without --game: the observation size.
    #[arg(long)]
    pub obs_size: Option<u32>,
    /// Without --game: a discrete action space of N actions.
    #[arg(long, value_name = "N")]
    pub discrete: Option<u32>,
    /// Without --game: a box action space, as `DIM:LOW:HIGH` (e.g. `2:-1:1`).
    #[arg(long = "box", value_name = "DIM:LOW:HIGH")]
    pub box_space: Option<String>,
    /// Hidden layer sizes, comma-separated (`64,64`); empty for a bias-only policy.
    #[arg(long, default_value = "64,64")]
    pub hidden: String,
    /// The activation after each hidden layer.
    #[arg(long, value_enum, default_value_t = ActivationArg::Tanh)]
    pub activation: ActivationArg,
    /// Normalise observations with a running mean/std stored in the bot.
    #[arg(long)]
    pub obs_normalization: bool,
    /// The seed of the orthogonal initialisation.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// The name the bot gives itself.
    #[arg(long, default_value = "mlp")]
    pub name: String,
    /// The bot's parameters instead of a fresh initialisation: a file holding a JSON array of
    /// numbers in the layout's order (see `patrol inspect` for the count). For toy games'
    /// bias-only layout (`--hidden ""`) these are the logits, or the Gaussian mean and
    /// log-std: `[1.3862944, 0]` plays heads with probability 0.8 in matching pennies.
    #[arg(long, value_name = "FILE")]
    pub params: Option<PathBuf>,
    /// Where to write the bot file (an existing file is refused without --force).
    #[arg(long)]
    pub out: PathBuf,
    /// Replace the --out file if it exists.
    #[arg(long)]
    pub force: bool,
}

/// Reads `--params`: a JSON array of finite numbers, exactly as many as `layout` needs.
fn read_params(path: &Path, layout: &Layout) -> Result<Vec<f32>> {
    let max = Limits::default().max_list_len;
    let meta = std::fs::metadata(path)
        .with_context(|| format!("cannot read the parameters `{}`", path.display()))?;
    // A JSON number takes at least 2 bytes with its comma; allow generous formatting.
    if meta.len() > max.saturating_mul(64) {
        bail!(
            "the parameters `{}` are {} bytes, more than {max} numbers can take",
            path.display(),
            meta.len()
        );
    }
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read the parameters `{}`", path.display()))?;
    let values: Vec<f64> = serde_json::from_str(&text).with_context(|| {
        format!(
            "the parameters `{}` must be a JSON array of numbers",
            path.display()
        )
    })?;
    if values.len() != layout.param_count() {
        bail!(
            "the parameters `{}` hold {} numbers but the layout needs {} (check --game,              --player and --hidden)",
            path.display(),
            values.len(),
            layout.param_count()
        );
    }
    values
        .iter()
        .enumerate()
        .map(|(i, &v)| {
            let f = v as f32;
            if f.is_finite() {
                Ok(f)
            } else {
                Err(anyhow!(
                    "the parameters `{}`: number {i} ({v}) is not a finite f32",
                    path.display()
                ))
            }
        })
        .collect()
}

/// The layout and spec for a new bot from the arguments.
fn new_bot_layout(a: &NewBotArgs) -> Result<(String, Layout)> {
    let hidden = parse_hidden(&a.hidden)?;
    let activation = match a.activation {
        ActivationArg::Tanh => Activation::Tanh,
        ActivationArg::Relu => Activation::Relu,
        ActivationArg::Identity => Activation::Identity,
    };
    let (game_name, obs_size, head) = if let Some(g) = &a.game {
        if a.obs_size.is_some() || a.discrete.is_some() || a.box_space.is_some() {
            bail!("give either --game or --obs-size with --discrete/--box, not both");
        }
        if a.player != 1 && a.player != 2 {
            bail!("--player must be 1 or 2, not {}", a.player);
        }
        let game = patrol_games::load_game(g)?;
        let side = &game.spec().players[usize::from(a.player - 1)];
        let head = patrol_learn::player::head_for(&side.action_space);
        (game.spec().name.clone(), side.obs_size as u32, head)
    } else {
        let obs = a.obs_size.ok_or_else(|| {
            anyhow!("give --game, or --obs-size with --discrete N or --box DIM:LOW:HIGH")
        })?;
        let head = match (a.discrete, &a.box_space) {
            (Some(n), None) => Head::Categorical { n },
            (None, Some(b)) => {
                let parts: Vec<&str> = b.split(':').collect();
                let bad = || anyhow!("--box `{b}` is not DIM:LOW:HIGH, e.g. 2:-1:1");
                if parts.len() != 3 {
                    return Err(bad());
                }
                let dim: usize = parts[0].parse().map_err(|_| bad())?;
                let low: f32 = parts[1].parse().map_err(|_| bad())?;
                let high: f32 = parts[2].parse().map_err(|_| bad())?;
                if !(low.is_finite() && high.is_finite() && low < high) {
                    bail!("--box `{b}`: LOW and HIGH must be finite with LOW < HIGH");
                }
                let max = Limits::default().max_list_len;
                if dim == 0 || dim as u64 > max {
                    bail!(
                        "--box `{b}`: the dimension must be in 1..={max} (the limits' max_list_len)"
                    );
                }
                Head::Gaussian {
                    low: vec![low; dim],
                    high: vec![high; dim],
                }
            }
            _ => bail!("give exactly one of --discrete N or --box DIM:LOW:HIGH"),
        };
        (String::new(), obs, head)
    };
    let mut layout = if hidden.is_empty() {
        Layout {
            obs_size,
            layers: Vec::new(),
            head,
            obs_normalization: false,
            obs_clip: 10.0,
        }
    } else {
        Layout::mlp(obs_size, &hidden, activation, head)
    };
    layout.obs_normalization = a.obs_normalization;
    check_param_count(&layout)?;
    Ok((game_name, layout))
}

/// Refuses a network with no outputs, or more parameters than one guest call may carry
/// (the default `max_list_len` of [`Limits`]), before anything is allocated for them. The
/// count is mlp-core's (checked, saturating), the one definition of the parameter order.
fn check_param_count(layout: &Layout) -> Result<()> {
    if layout.head_size() == 0 {
        bail!("the action space has no actions; give at least 1 (--discrete N, --box DIM:..)");
    }
    let count = layout.param_count();
    let max = Limits::default().max_list_len;
    if count as u64 > max {
        bail!(
            "that network has {} parameters, more than the {max} a guest call may carry \
             (the limits' max_list_len); use a smaller observation, action space or --hidden",
            if count == usize::MAX {
                "too many".to_string()
            } else {
                count.to_string()
            }
        );
    }
    Ok(())
}

/// Makes an MLP bot file's bytes: freshly initialised, or with `params`.
pub fn make_bot(
    runtime: &Runtime,
    name: &str,
    layout: &Layout,
    meta: (String, u8, String, u64),
    params: Option<Vec<f32>>,
    extra: serde_json::Value,
) -> Result<Vec<u8>> {
    let (game, player, method, seed) = meta;
    let mlp = runtime.load_bytes("builtin:mlp", patrol_guests::MLP, Limits::default())?;
    let params = params.unwrap_or_else(|| init_params(layout, seed, ACTOR_OUTPUT_GAIN));
    let info = BotInfo {
        game,
        player,
        method,
        seed,
        extra,
    };
    Ok(mlp.bake(name, layout, &params, info)?)
}

pub fn new_bot(a: NewBotArgs) -> Result<()> {
    let (game, layout) = new_bot_layout(&a)?;
    check_new_file(&a.out, "--out", a.force)?;
    let runtime = runtime_for(Mode::default(), 1, default_cache_dir())?;
    let params = match &a.params {
        None => None,
        Some(p) => Some(read_params(p, &layout)?),
    };
    let method = if params.is_some() { "given" } else { "init" };
    let bytes = make_bot(
        &runtime,
        &a.name,
        &layout,
        (game, a.player, method.into(), a.seed),
        params,
        serde_json::Value::Null,
    )?;
    write_atomic(&a.out, &bytes).context("cannot write the bot")?;
    // Prove the file loads before saying it was written.
    let guest = runtime.load_file(&a.out, Limits::default())?;
    eprintln!(
        "wrote {} ({} bytes, {} parameters, sha256 {})",
        a.out.display(),
        bytes.len(),
        layout.param_count(),
        guest.sha256()
    );
    Ok(())
}

#[derive(Args)]
pub struct GamesArgs {
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
}

pub fn games(a: GamesArgs) -> Result<()> {
    let games = patrol_games::registered_games();
    if a.json {
        return print_json(&games);
    }
    for g in &games {
        let spec = match &g.spec {
            Some(s) => format!(
                "p1 obs {} acts {} | p2 obs {} acts {} | ≤{} steps",
                s.players[0].obs_size,
                space_text(&s.players[0].action_space),
                s.players[1].obs_size,
                space_text(&s.players[1].action_space),
                s.max_steps
            ),
            None => "(needs parameters)".into(),
        };
        println!("{:<22} {}", g.name, g.description);
        if !g.params.is_empty() {
            println!("{:<22}   params: {}", "", g.params);
        }
        println!("{:<22}   {}", "", spec);
    }
    Ok(())
}

fn space_text(s: &patrol_games::ActionSpace) -> String {
    match s {
        patrol_games::ActionSpace::Discrete { n } => format!("discrete({n})"),
        patrol_games::ActionSpace::Box { low, high } => {
            let lo = low.iter().cloned().fold(f32::INFINITY, f32::min);
            let hi = high.iter().cloned().fold(f32::NEG_INFINITY, f32::max);
            format!("box({}, [{lo}, {hi}])", low.len())
        }
    }
}

/// The game and the two players of a match or a replay.
#[derive(Args)]
pub struct Pairing {
    /// The game, as a registry description (see `patrol games`).
    #[arg(long)]
    pub game: String,
    /// Player 1: a guest or bot file, or `builtin:NAME`.
    #[arg(long)]
    pub p1: String,
    /// Player 2: a guest or bot file, or `builtin:NAME`.
    #[arg(long)]
    pub p2: String,
}

impl Pairing {
    /// The game and both guests, loaded with `run`'s runtime and limits.
    fn load(&self, run: &RunOpts, threads: usize) -> Result<(Box<dyn Game>, Guest, Guest)> {
        let game = patrol_games::load_game(&self.game)?;
        let runtime = run.runtime(threads)?;
        let limits = run.limits()?;
        let p1 = load_guest(&runtime, &self.p1, limits.clone())?;
        let p2 = load_guest(&runtime, &self.p2, limits)?;
        Ok((game, p1, p2))
    }
}

#[derive(Args)]
pub struct MatchArgs {
    #[command(flatten)]
    pub pair: Pairing,
    /// Episodes to play, 1 to 10^12 (results are folded as they come: memory does not grow
    /// with the count).
    #[arg(long, default_value_t = 100, value_parser = parse_episodes)]
    pub episodes: u64,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Worker threads, 1 to 256 (default: all cores, at most 256). Results do not depend on
    /// it.
    #[arg(long, value_parser = parse_threads)]
    pub threads: Option<usize>,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub run: RunOpts,
    /// The episodes on workers; the report is the same.
    #[command(flatten)]
    pub nats: crate::worker::NatsArgs,
}

pub fn play(a: MatchArgs) -> Result<()> {
    let threads = bounds::threads(a.threads, "--threads")?;
    let (game, p1, p2) = a.pair.load(&a.run, threads)?;
    let coordinator = a.nats.coordinator_for(&a.pair.game)?;
    let remote = match &coordinator {
        None => None,
        Some(c) => Some(crate::worker::remote_match(
            c,
            &a.pair.game,
            [(&a.pair.p1, &p1), (&a.pair.p2, &p2)],
            a.run.mode(),
            a.run.limits()?,
        )?),
    };
    let report = patrol_learn::matches::play_match_on(
        game.as_ref(),
        &p1,
        &p2,
        &MatchConfig {
            episodes: a.episodes,
            seed: a.seed,
            threads: Some(threads),
            ..MatchConfig::default()
        },
        remote.as_ref(),
    )?;
    if a.json {
        print_json(&report)
    } else {
        print!("{}", report.table());
        Ok(())
    }
}

#[derive(Args)]
pub struct DemoArgs {
    /// Where to write the demo's files (default: a `patrol-demo` folder here). A run folder:
    /// an interrupted demo continues, a finished one is refused without --force.
    #[arg(long, default_value = "patrol-demo")]
    pub out: PathBuf,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Discard a finished demo (or a folder that is not one) in --out and run it again.
    #[arg(long)]
    pub force: bool,
}

/// The demo's own files in its run folder (the training run has its own folder inside).
const DEMO_OUTPUTS: [&str; 3] = ["demo-bot.wasm", "demo-match.json", "demo.done"];

pub fn demo(a: DemoArgs) -> Result<()> {
    let (folder, status) = RunFolder::open(
        &a.out,
        "demo",
        &json!({"seed": a.seed}),
        "demo.done",
        &DEMO_OUTPUTS,
        a.force,
    )?;
    let game: Box<dyn Game> = patrol_games::load_game("matching-pennies")?;
    let threads = bounds::threads(None, "threads")?;
    let runtime = runtime_for(Mode::default(), threads, default_cache_dir())?;
    let side = &game.spec().players[0];
    let n = side.action_space.size() as u32;
    let layout = Layout::mlp(
        side.obs_size as u32,
        &[16],
        Activation::Tanh,
        Head::Categorical { n },
    );
    let bytes = make_bot(
        &runtime,
        "demo-bot",
        &layout,
        (game.spec().name.clone(), 1, "init".into(), a.seed),
        None,
        serde_json::Value::Null,
    )?;
    let path = folder.path("demo-bot.wasm");
    folder.write("demo-bot.wasm", &bytes)?;
    println!("1. created {} ({} bytes)", path.display(), bytes.len());
    let guest = runtime.load_file(&path, Limits::default())?;
    println!(
        "2. inspect:\n{}",
        serde_json::to_string_pretty(&inspect_json(&guest))?
    );
    let opponent = load_guest(&runtime, "builtin:uniform", Limits::default())?;
    let report = play_match(
        game.as_ref(),
        &guest,
        &opponent,
        &MatchConfig {
            episodes: 1000,
            seed: a.seed,
            threads: Some(threads),
            ..MatchConfig::default()
        },
    )?;
    println!("3. played it against builtin:uniform:\n{}", report.table());
    folder.write(
        "demo-match.json",
        serde_json::to_string_pretty(&report)?.as_bytes(),
    )?;
    println!("wrote {}", folder.path("demo-match.json").display());
    let train_out = folder.path("patrol-euclid-2s");
    println!(
        "4. trains both sides of euclid-2s (f = x^2 - y^2 - 2x, NE (1, 0)) with PATROL into {}:",
        train_out.display()
    );
    if status == RunStatus::Unfinished && train_out.join(crate::train::TRAIN_DONE).exists() {
        // Interrupted after its training finished: that run stands.
        eprintln!("(trained before this demo was interrupted)");
        return folder.write("demo.done", b"");
    }
    crate::train::train(crate::train::TrainArgs {
        game: "euclid-2s".into(),
        method: "patrol".into(),
        seed: a.seed,
        out: train_out,
        policy: None,
        config: None,
        iterations: None,
        hidden: "64,64".into(),
        obs_normalization: false,
        warm_all: false,
        start: patrol_learn::solvers::toy::ToyStart::Spread,
        force: a.force,
        nats: Default::default(),
    })?;
    folder.write("demo.done", b"")
}

#[derive(Args)]
pub struct NashArgs {
    /// A toy game: `matching-pennies`, `matrix(file=payoff.json)`, `euclid-2s`, ...
    #[arg(long)]
    pub game: String,
}

pub fn nash(a: NashArgs) -> Result<()> {
    let toy = patrol_games::toy::load_toy(&a.game)?;
    let spinner = lp_spinner(&toy);
    let report = toy.nash();
    if let Some(s) = spinner {
        s.finish_and_clear();
    }
    print_json(&report?)
}

#[derive(Args)]
pub struct ExploitabilityArgs {
    /// A toy game: `matching-pennies`, `matrix(payoff=[[1,-1],[-1,1]])`, `euclid-2s`, ...
    #[arg(long)]
    pub game: String,
    /// Player 1's strategy: a probability vector (`0.5,0.5`, or an action name) for a matrix
    /// game, x for a Euclidean game.
    #[arg(long, allow_hyphen_values = true)]
    pub p1: String,
    /// Player 2's strategy: a probability vector for a matrix game, y for a Euclidean game.
    #[arg(long, allow_hyphen_values = true)]
    pub p2: String,
}

pub fn exploitability(a: ExploitabilityArgs) -> Result<()> {
    let toy = patrol_games::toy::load_toy(&a.game)?;
    let s1 = toy.parse_strategy(0, &a.p1)?;
    let s2 = toy.parse_strategy(1, &a.p2)?;
    // The report includes the game's value, from the same LP as `nash`.
    let spinner = lp_spinner(&toy);
    let report = toy.exploitability(&s1, &s2);
    if let Some(s) = spinner {
        s.finish_and_clear();
    }
    print_json(&report?)
}

/// A spinner on stderr while a matrix game's equilibrium LP runs, for matrices large enough
/// that it may take a second or more: measured 0.6 s at 200 x 200 and 2 s at 300 x 300 (up
/// to `patrol_games::Limits::max_lp_entries`, 500 x 500, several seconds). indicatif draws
/// nothing when stderr is not a terminal.
fn lp_spinner(toy: &patrol_games::toy::Toy) -> Option<indicatif::ProgressBar> {
    const SHOW_FROM_ENTRIES: usize = 200 * 200;
    let m = toy.as_matrix()?;
    if m.rows() * m.cols() < SHOW_FROM_ENTRIES {
        return None;
    }
    let s = indicatif::ProgressBar::new_spinner();
    s.set_message(format!(
        "solving the {} x {} linear program for the equilibrium",
        m.rows(),
        m.cols()
    ));
    s.enable_steady_tick(std::time::Duration::from_millis(100));
    Some(s)
}

#[derive(Args)]
pub struct ReplayArgs {
    #[command(flatten)]
    pub pair: Pairing,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// The HTML page to write (open it in any browser; it needs no network). An existing
    /// file is refused without --force.
    #[arg(long)]
    pub out: PathBuf,
    /// Also write the replay as JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Replace the --out and --json files if they exist.
    #[arg(long)]
    pub force: bool,
    #[command(flatten)]
    pub run: RunOpts,
}

/// The most steps a replay records (a physics frame is ~1 KB of JSON, written twice: into
/// the page and, with --json, beside it). The built-in games' defaults are 500-1,000 steps.
pub const MAX_REPLAY_STEPS: u32 = 20_000;

pub fn replay(a: ReplayArgs) -> Result<()> {
    let (mut game, g1, g2) = a.pair.load(&a.run, 1)?;
    let steps = game.spec().max_steps;
    if steps > MAX_REPLAY_STEPS {
        bail!(
            "`{}` runs up to {steps} steps, more than a replay records ({MAX_REPLAY_STEPS}); \
             give the game a smaller max_steps, e.g. `{}(max_steps=1000)`",
            a.pair.game,
            a.pair.game.split('(').next().unwrap_or("game")
        );
    }
    let mut i1 = patrol_learn::matches::instantiate_for(&g1, game.as_ref(), 0)?;
    let mut i2 = patrol_learn::matches::instantiate_for(&g2, game.as_ref(), 1)?;
    let recorded = patrol_learn::matches::record_episode(
        game.as_mut(),
        &a.pair.game,
        [&mut i1, &mut i2],
        a.seed,
    )?;
    let Some((mut replay, result)) = recorded else {
        bail!(
            "`{}` has nothing to draw (a one-shot toy game); replays are for physics games \
             and the macro simulator",
            a.pair.game
        );
    };
    replay.players = [g1.label().to_string(), g2.label().to_string()];
    check_new_file(&a.out, "--out", a.force)?;
    if let Some(j) = &a.json {
        check_new_file(j, "--json", a.force)?;
    }
    if let Some(j) = &a.json {
        write_atomic(j, serde_json::to_string(&replay)?.as_bytes())?;
    }
    write_atomic(&a.out, patrol_games::replay::to_html(&replay).as_bytes())?;
    eprintln!(
        "wrote {} ({} frames, {} steps, {:?})",
        a.out.display(),
        replay.frames.len(),
        result.steps,
        result.outcome
    );
    Ok(())
}
