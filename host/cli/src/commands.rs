//! The subcommands.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, anyhow, bail};
use clap::{Args, ValueEnum};
use patrol_games::Game;
use patrol_learn::init::{ACTOR_OUTPUT_GAIN, init_params};
use patrol_learn::{MatchConfig, play_match};
use patrol_runtime::{
    Activation, BotMeta, Guest, Head, Layout, Limits, Mode, Runtime, RuntimeConfig, Spec, bot,
};
use serde_json::json;

/// Where a guest comes from, and how it runs.
#[derive(Args, Clone)]
pub struct RunOpts {
    /// Per-guest limits as a JSON file (fields: fuel_per_call, time_per_call_ms,
    /// memory_bytes, table_elements, max_list_len, max_name_len; all optional).
    #[arg(long, value_name = "FILE")]
    pub limits: Option<PathBuf>,
    /// How guests are metered: deterministic (fuel, replayable), timed (wall clock) or
    /// trusted (no checks; only for your own guests).
    #[arg(long, value_enum, default_value_t = ModeArg::Deterministic)]
    pub mode: ModeArg,
}

#[derive(Clone, Copy, ValueEnum)]
pub enum ModeArg {
    Deterministic,
    Timed,
    Trusted,
}

impl RunOpts {
    pub fn runtime(&self) -> Result<Runtime> {
        let mode = match self.mode {
            ModeArg::Deterministic => Mode::Deterministic,
            ModeArg::Timed => Mode::Timed,
            ModeArg::Trusted => Mode::Trusted,
        };
        Runtime::new(RuntimeConfig {
            mode,
            ..RuntimeConfig::default()
        })
        .map_err(|e| anyhow!(e))
    }

    pub fn limits(&self) -> Result<Limits> {
        match &self.limits {
            None => Ok(Limits::default()),
            Some(p) => {
                let text = std::fs::read_to_string(p)
                    .with_context(|| format!("cannot read limits file `{}`", p.display()))?;
                Limits::from_json(&text).map_err(|e| anyhow!("limits file `{}`: {e}", p.display()))
            }
        }
    }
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

/// Loads a guest from a file, or a built-in one as `builtin:NAME`.
pub fn load_guest(runtime: &Runtime, source: &str, limits: Limits) -> Result<Guest> {
    if let Some(name) = source.strip_prefix("builtin:") {
        Ok(runtime.load_bytes(source, builtin_bytes(name)?, limits)?)
    } else {
        Ok(runtime.load_file(Path::new(source), limits)?)
    }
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
    let runtime = a.run.runtime()?;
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
    let runtime = a.run.runtime()?;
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
    /// Where to write the bot file.
    #[arg(long)]
    pub out: PathBuf,
}

/// The layout and spec for a new bot from the arguments.
fn new_bot_layout(a: &NewBotArgs) -> Result<(String, Layout)> {
    let hidden: Vec<u32> = if a.hidden.trim().is_empty() {
        Vec::new()
    } else {
        a.hidden
            .split(',')
            .map(|h| {
                h.trim()
                    .parse::<u32>()
                    .ok()
                    .filter(|&n| n > 0)
                    .ok_or_else(|| anyhow!("--hidden: `{h}` is not a positive layer size"))
            })
            .collect::<Result<_>>()?
    };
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
        let head = match &side.action_space {
            patrol_games::ActionSpace::Discrete { n } => Head::Categorical { n: *n },
            patrol_games::ActionSpace::Box { low, high } => Head::Gaussian {
                low: low.clone(),
                high: high.clone(),
            },
        };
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
    Ok((game_name, layout))
}

/// Makes a freshly initialised MLP bot file's bytes.
pub fn make_bot(
    runtime: &Runtime,
    name: &str,
    layout: &Layout,
    meta: (String, u8, String, u64),
    params: Option<Vec<f32>>,
) -> Result<Vec<u8>> {
    let (game, player, method, seed) = meta;
    let mlp = runtime.load_bytes("builtin:mlp", patrol_guests::MLP, Limits::default())?;
    let mut inst = mlp.instantiate()?;
    inst.configure(name, layout)?;
    let params = params.unwrap_or_else(|| init_params(layout, seed, ACTOR_OUTPUT_GAIN));
    inst.set_params(&params)?;
    let spec: Spec = inst.describe()?;
    let meta = BotMeta {
        game,
        player,
        method,
        seed,
        created: bot::now_rfc3339(),
        spec,
        layout: layout.clone(),
        extra: serde_json::Value::Null,
    };
    bot::write_bot(patrol_guests::MLP, &meta, &params).map_err(|e| anyhow!(e))
}

pub fn new_bot(a: NewBotArgs) -> Result<()> {
    let (game, layout) = new_bot_layout(&a)?;
    let runtime = Runtime::new(RuntimeConfig::default()).map_err(|e| anyhow!(e))?;
    let bytes = make_bot(
        &runtime,
        &a.name,
        &layout,
        (game, a.player, "init".into(), a.seed),
        None,
    )?;
    std::fs::write(&a.out, &bytes)
        .with_context(|| format!("cannot write the bot to `{}`", a.out.display()))?;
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
    fn load(&self, run: &RunOpts) -> Result<(Box<dyn Game>, Guest, Guest)> {
        let game = patrol_games::load_game(&self.game)?;
        let runtime = run.runtime()?;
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
    #[arg(long, default_value_t = 100)]
    pub episodes: u64,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Worker threads (default: all cores). Results do not depend on it.
    #[arg(long)]
    pub threads: Option<usize>,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub run: RunOpts,
}

pub fn play(a: MatchArgs) -> Result<()> {
    let (game, p1, p2) = a.pair.load(&a.run)?;
    if a.episodes == 0 {
        bail!("--episodes must be at least 1");
    }
    let report = play_match(
        game.as_ref(),
        &p1,
        &p2,
        &MatchConfig {
            episodes: a.episodes,
            seed: a.seed,
            threads: a.threads,
            ..MatchConfig::default()
        },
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
    /// Where to write the demo's files (default: a `patrol-demo` folder here).
    #[arg(long, default_value = "patrol-demo")]
    pub out: PathBuf,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

pub fn demo(a: DemoArgs) -> Result<()> {
    std::fs::create_dir_all(&a.out)
        .with_context(|| format!("cannot create `{}`", a.out.display()))?;
    let game: Box<dyn Game> = patrol_games::load_game("matching-pennies")?;
    let runtime = Runtime::new(RuntimeConfig::default()).map_err(|e| anyhow!(e))?;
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
    )?;
    let path = a.out.join("demo-bot.wasm");
    std::fs::write(&path, &bytes)?;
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
            ..MatchConfig::default()
        },
    )?;
    println!("3. played it against builtin:uniform:\n{}", report.table());
    let json_path = a.out.join("demo-match.json");
    std::fs::write(&json_path, serde_json::to_string_pretty(&report)?)?;
    println!("wrote {}", json_path.display());
    let train_out = a.out.join("patrol-euclid-2s");
    println!(
        "4. trains both sides of euclid-2s (f = x^2 - y^2 - 2x, NE (1, 0)) with PATROL into {}:",
        train_out.display()
    );
    crate::train::train(crate::train::TrainArgs {
        game: "euclid-2s".into(),
        method: "patrol".into(),
        seed: a.seed,
        out: train_out,
        policy: None,
        config: None,
        iterations: None,
        hidden: "64,64".into(),
    })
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
    /// The HTML page to write (open it in any browser; it needs no network).
    #[arg(long)]
    pub out: PathBuf,
    /// Also write the replay as JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
    #[command(flatten)]
    pub run: RunOpts,
}

pub fn replay(a: ReplayArgs) -> Result<()> {
    let (mut game, g1, g2) = a.pair.load(&a.run)?;
    let mut i1 = patrol_learn::matches::instantiate_for(&g1, game.as_ref(), 0)?;
    let mut i2 = patrol_learn::matches::instantiate_for(&g2, game.as_ref(), 1)?;
    let mut frames = Vec::new();
    let result =
        patrol_learn::matches::play_episode(game.as_mut(), [&mut i1, &mut i2], a.seed, &mut |g| {
            if let Some(f) = g.render_state() {
                frames.push(f);
            }
        })?;
    if frames.is_empty() {
        bail!(
            "`{}` has nothing to draw (a one-shot toy game); replays are for physics games \
             and the macro simulator",
            a.pair.game
        );
    }
    let replay = patrol_games::replay::Replay {
        game: a.pair.game.clone(),
        seed: a.seed,
        players: [g1.label().to_string(), g2.label().to_string()],
        frames,
        outcome: Some(result.outcome),
        returns: result.returns,
        steps: result.steps,
    };
    std::fs::write(&a.out, patrol_games::replay::to_html(&replay))
        .with_context(|| format!("cannot write `{}`", a.out.display()))?;
    if let Some(j) = &a.json {
        std::fs::write(j, serde_json::to_string(&replay)?)
            .with_context(|| format!("cannot write `{}`", j.display()))?;
    }
    eprintln!(
        "wrote {} ({} frames, {} steps, {:?})",
        a.out.display(),
        replay.frames.len(),
        result.steps,
        result.outcome
    );
    Ok(())
}
