//! `patrol train` (one run of PATROL or a baseline, saved as bots) and `patrol experiment toy`
//! (the paper's Experiment I).

use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::Instant;

use anyhow::{Context, Result, anyhow, bail};
use clap::{Args, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use patrol_games::Game;
use patrol_games::toy::{Toy, ToyKind, load_toy, paper_toy_games};
use patrol_learn::Learner;
use patrol_learn::bounds::MAX_RUNS;
use patrol_learn::certify::TrainingRecord;
use patrol_learn::init::{ACTOR_OUTPUT_GAIN, init_params};
use patrol_learn::matches::{fitted, instantiate_for};
use patrol_learn::output::{RunFolder, RunStatus, read_saved, write_atomic};
use patrol_learn::seed::derive_seed;
use patrol_learn::solvers::toy::{
    self, ToyRecord, ToyRun, ToyStart, experiment_config, strategy, toy_layout,
};
use patrol_learn::solvers::{
    Checkpoints, IterationLog, Method, Populations, Problem, RunState, SolverConfig, Workers,
    solve_resumable,
};
use patrol_runtime::certificate::TrainingGap;
use patrol_runtime::{BotInfo, Guest, Layout, Limits, Mode, Runtime};
use serde_json::json;

use crate::commands::{
    builtin_bytes, load_guest, make_bot, parse_threads, read_fields_file, runtime_for,
};

#[derive(Args)]
pub struct TrainArgs {
    /// The game, as a registry description (see `patrol games`).
    #[arg(long)]
    pub game: String,
    /// patrol (the paper's Algorithm 1), patrol-proximal (Algorithm 1 with a magnet, beyond
    /// the paper), self-play (the paper's: a random past opponent), self-play-latest,
    /// self-play-va, self-play-vb, fictitious-play or iterated-adversarial.
    #[arg(long, default_value = "patrol")]
    pub method: String,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// The run folder to write p1.wasm, p2.wasm, curve.jsonl and summary.json into (with
    /// run.json, the arguments, and checkpoint.json, the state after the last iteration).
    /// The same command on an interrupted run continues it from its checkpoint; a finished
    /// run, or a folder made with other arguments, is refused without --force.
    #[arg(long)]
    pub out: PathBuf,
    /// A trainable guest (component or bot file, or `builtin:NAME`) to train instead of the
    /// built-in MLP; its layout is read from it and the bots are saved from its bytes. Each
    /// side's first policy starts from the guest's own parameters (so a trained bot is a warm
    /// start), the others from fresh draws; toy games keep their seeded starts.
    #[arg(long, value_name = "FILE")]
    pub policy: Option<PathBuf>,
    /// With --policy: every policy of each side starts from the guest's parameters, not only
    /// the first, so no learner spends its budget learning to move from a fresh draw (the K
    /// learners then differ by their training seeds alone).
    #[arg(long)]
    pub warm_all: bool,
    /// Every solver setting as JSON (a `SolverConfig`; missing fields take their defaults).
    /// Without it a toy game trains with Experiment I's settings for its kind (matrix or
    /// Euclidean), any other game with the multi-step defaults (CleanRL PPO, l = 4, M = 32).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// PATROL iterations I (the baselines get the same training budget).
    #[arg(long)]
    pub iterations: Option<usize>,
    /// Hidden layers of the built-in MLP for games that are not toy games.
    #[arg(long, default_value = "64,64")]
    pub hidden: String,
    /// The built-in MLP normalises its observations with a running mean and std, stored in
    /// the bots (CleanRL's `NormalizeObservation`); games that are not toy games only.
    #[arg(long)]
    pub obs_normalization: bool,
    /// Euclidean toy games: where the policies' means start, `spread` (drawn from the middle
    /// half of the box, from the seed) or `official` (3.5 for every seed, the official code's).
    #[arg(long, default_value = "spread", value_parser = parse_start)]
    pub start: ToyStart,
    /// Discard what --out holds (a finished run, a run with other arguments) and start
    /// afresh.
    #[arg(long)]
    pub force: bool,
    /// Evaluation episodes (PATROL's value table, self-play-VA's search) on workers; PPO's
    /// rollouts and updates stay here.
    #[command(flatten)]
    pub nats: crate::worker::NatsArgs,
}

fn parse_start(text: &str) -> Result<ToyStart> {
    ToyStart::parse(text)
}

/// The file `train` writes last: a run folder with it is finished.
pub const TRAIN_DONE: &str = "summary.json";
/// Every file `train` writes into its run folder.
const TRAIN_OUTPUTS: [&str; 5] = [
    "checkpoint.json",
    "curve.jsonl",
    "p1.wasm",
    "p2.wasm",
    TRAIN_DONE,
];

/// The solver settings: the `--config` file if given, else Experiment I's settings for a
/// toy game of `toy` kind, else the multi-step games' ([`SolverConfig::multi_step`]);
/// `--iterations` overrides I.
pub(crate) fn read_config(
    path: Option<&Path>,
    toy: Option<ToyKind>,
    iterations: Option<usize>,
) -> Result<SolverConfig> {
    let mut cfg = match (path, toy) {
        (Some(p), _) => {
            let text = read_fields_file(p, "config")?;
            serde_json::from_str(&text)
                .with_context(|| format!("`{}` is not a solver config", p.display()))?
        }
        (None, Some(kind)) => experiment_config(kind),
        (None, None) => SolverConfig::multi_step(),
    };
    if let Some(i) = iterations {
        cfg.iterations = i;
    }
    cfg.check()?;
    Ok(cfg)
}

/// Where the policies come from: the built-in MLP, or a user's trainable guest.
struct PolicySource {
    /// The component the bots are saved from (`None`: the built-in MLP via `make_bot`).
    bytes: Option<Vec<u8>>,
    /// Its sha256, recorded with the run's arguments.
    sha256: Option<String>,
    layouts: [Layout; 2],
    starts: [Vec<Vec<f32>>; 2],
}

/// The freshly initialised parameters of learner `k` of `side` in a run of `seed` (orthogonal,
/// seeded per side and learner).
pub(crate) fn fresh_params(layout: &Layout, seed: u64, side: usize, k: usize) -> Vec<f32> {
    init_params(
        layout,
        derive_seed(seed, ((side as u64) << 16) | k as u64),
        ACTOR_OUTPUT_GAIN,
    )
}

fn policy_source(
    a: &TrainArgs,
    runtime: &Runtime,
    game: &dyn patrol_games::Game,
    toy: Option<&Toy>,
    cfg: &SolverConfig,
) -> Result<PolicySource> {
    let spec = game.spec();
    let toy_starts = |layouts: &[Layout; 2]| -> Result<Option<[Vec<Vec<f32>>; 2]>> {
        match toy {
            Some(t) if (0..2).all(|s| layouts[s] == toy_layout(spec, s)) => {
                Ok(Some(toy::toy_starts(t, cfg.pairs, a.seed, a.start)?))
            }
            _ => Ok(None),
        }
    };
    let fresh = |layout: &Layout, side: usize, k: usize| fresh_params(layout, a.seed, side, k);
    check_warm_all(a.warm_all, a.policy.is_some())?;
    if let Some(path) = &a.policy {
        if a.obs_normalization {
            bail!(
                "--obs-normalization is for the built-in MLP; a --policy guest trains its own \
                 layout (make one with a normaliser: `patrol new-bot --obs-normalization`)"
            );
        }
        let source = path.display().to_string();
        // The same names as everywhere else: a file, or a built-in guest. Read once: the
        // bots are saved from these bytes.
        let bytes = match source.strip_prefix("builtin:") {
            Some(name) => builtin_bytes(name)?.to_vec(),
            None => {
                std::fs::read(path).with_context(|| format!("cannot read the policy `{source}`"))?
            }
        };
        let guest = runtime.load_bytes(&source, &bytes, Limits::default())?;
        if !guest.is_trainable() {
            bail!(
                "`{}` is not trainable (world `{}`): --policy needs a guest that exports the \
                 trainable interface",
                path.display(),
                guest.world()
            );
        }
        let mut layouts = Vec::new();
        let mut own = Vec::new();
        for side in 0..2 {
            let mut inst = instantiate_for(&guest, game, side)?;
            // Parity-checked mirror: the learner trains exactly what the guest runs.
            let learner = Learner::from_guest(&mut inst, a.seed).with_context(|| {
                format!("mirroring `{}` for player {}", path.display(), side + 1)
            })?;
            layouts.push(learner.layout().clone());
            own.push(learner.params());
        }
        let layouts: [Layout; 2] = [layouts[0].clone(), layouts[1].clone()];
        let starts = match toy_starts(&layouts)? {
            Some(s) => s,
            None => {
                let mut s: [Vec<Vec<f32>>; 2] = [Vec::new(), Vec::new()];
                for side in 0..2 {
                    s[side].push(own[side].clone());
                    for k in 1..cfg.pairs {
                        s[side].push(match a.warm_all {
                            true => own[side].clone(),
                            false => fresh(&layouts[side], side, k),
                        });
                    }
                }
                s
            }
        };
        return Ok(PolicySource {
            bytes: Some(bytes),
            sha256: Some(guest.sha256().to_string()),
            layouts,
            starts,
        });
    }
    if a.obs_normalization && toy.is_some() {
        bail!(
            "--obs-normalization is for the built-in MLP of games that are not toy games; \
             `{}` trains a bias-only policy, which has no observations to normalise",
            a.game
        );
    }
    let hidden = match toy {
        Some(_) => Vec::new(),
        None => crate::commands::parse_hidden(&a.hidden)?,
    };
    let layouts = [0, 1].map(|side| {
        let mut layout = patrol_learn::player::builtin_layout(spec, side, toy.is_some(), &hidden);
        layout.obs_normalization = a.obs_normalization;
        layout
    });
    let starts = match toy_starts(&layouts)? {
        Some(s) => s,
        None => [0, 1].map(|side| {
            (0..cfg.pairs)
                .map(|k| fresh(&layouts[side], side, k))
                .collect()
        }),
    };
    Ok(PolicySource {
        bytes: None,
        sha256: None,
        layouts,
        starts,
    })
}

/// A bot file of `params` for `side`, from the built-in MLP or the user's guest bytes; loaded
/// back to prove it plays with exactly these parameters.
fn save_bot(
    runtime: &Runtime,
    src: &PolicySource,
    side: usize,
    params: &[f32],
    meta: (String, String, u64),
    extra: serde_json::Value,
    path: &Path,
) -> Result<String> {
    let (game, method, seed) = meta;
    let layout = &src.layouts[side];
    let name = format!("{method}-p{}", side + 1);
    let bytes = match &src.bytes {
        None => make_bot(
            runtime,
            &name,
            layout,
            (game, side as u8 + 1, method, seed),
            Some(params.to_vec()),
            extra,
        )?,
        Some(component) => {
            let guest = runtime.load_bytes("policy", component, Limits::default())?;
            let info = BotInfo {
                game,
                player: side as u8 + 1,
                method,
                seed,
                extra,
            };
            guest.bake(&name, layout, params, info)?
        }
    };
    write_atomic(path, &bytes).context("cannot write the bot")?;
    let guest = runtime.load_file(path, Limits::default())?;
    let mut inst = guest.instantiate()?;
    if inst.params()? != params {
        bail!(
            "the bot `{}` did not load back with its trained parameters",
            path.display()
        );
    }
    Ok(guest.sha256().to_string())
}

/// The settings' `anchors`, loaded in order, each checked to play either seat of the game.
fn load_anchors(runtime: &Runtime, game: &dyn Game, sources: &[String]) -> Result<Vec<Guest>> {
    sources
        .iter()
        .map(|source| {
            let guest = load_guest(runtime, source, Limits::default())
                .with_context(|| format!("the anchor `{source}` in the settings"))?;
            for seat in 0..2 {
                fitted(&guest, game.spec(), seat).with_context(|| {
                    format!(
                        "the anchor `{source}` cannot play player {} of this game",
                        seat + 1
                    )
                })?;
            }
            Ok(guest)
        })
        .collect()
}

/// A training run's id: the sha256 of its recorded arguments (what its results depend on),
/// the first 128 bits in hex. The same command gives the same id.
pub fn run_id(args: &serde_json::Value) -> String {
    use sha2::{Digest, Sha256};
    let digest = Sha256::digest(args.to_string().as_bytes());
    hex::encode(&digest[..16])
}

pub(crate) fn bar(len: u64, what: &str) -> ProgressBar {
    let pb = ProgressBar::new(len);
    pb.set_style(
        ProgressStyle::with_template(&format!(
            "{what} {{bar:30}} {{pos}}/{{len}} [{{elapsed_precise}} < {{eta_precise}}] {{msg}}"
        ))
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    pb
}

pub fn train(a: TrainArgs) -> Result<()> {
    let method = Method::parse(&a.method)?;
    let game = patrol_games::load_game(&a.game)?;
    let toy = load_toy(&a.game).ok();
    let mut cfg = read_config(
        a.config.as_deref(),
        toy.as_ref().map(Toy::kind),
        a.iterations,
    )?;
    // The games that train on their dense shaping by default (the physics games) do so
    // annealed to the sparse reward over the first half of the run (the defaults only: a
    // --config says what it wants).
    if a.config.is_none() && toy.is_none() && game.shaped_by_default() {
        cfg.anneal_shaping = Some(SolverConfig::DEFAULT_SHAPING);
    }
    // Toy games' payoffs are bounded by their spec: the value table carries Hoeffding's ε.
    if cfg.reward_range.is_none() && toy.is_some() {
        let s = game.value_scale();
        cfg.reward_range = Some(s.high - s.low);
    }
    let runtime = runtime_for(Mode::default(), 1, crate::commands::default_cache_dir())?;
    let src = policy_source(&a, &runtime, game.as_ref(), toy.as_ref(), &cfg)?;
    // What the run's results depend on (not --out, not --force, not the thread count).
    let mut recorded = cfg.clone();
    recorded.ppo.threads = None;
    recorded.a2c.threads = None;
    let mut args = json!({
        "game": a.game,
        "method": method,
        "seed": a.seed,
        "policy": a.policy.as_ref().map(|p| p.display().to_string()),
        "policy_sha256": src.sha256,
        "hidden": a.hidden,
        "start": toy.as_ref().map(|_| a.start),
        "config": recorded,
    });
    // Recorded only when on, so runs made before the flag keep their ids.
    if a.obs_normalization {
        args["obs_normalization"] = json!(true);
    }
    if a.warm_all {
        args["warm_all"] = json!(true);
    }
    // Before anything is written.
    cfg.check_method(method)?;
    cfg.check_cross_seat(game.spec(), &src.layouts)?;
    let anchors = load_anchors(&runtime, game.as_ref(), &cfg.anchors)?;
    if !anchors.is_empty() {
        // A bot file given as an anchor that changes is another run.
        args["anchors_sha256"] = json!(anchors.iter().map(|g| g.sha256()).collect::<Vec<_>>());
    }
    let (folder, status) =
        RunFolder::open(&a.out, "train", &args, TRAIN_DONE, &TRAIN_OUTPUTS, a.force)?;
    let coordinator = a.nats.coordinator_for(&a.game)?;
    let problem = Problem {
        game: game.as_ref(),
        layouts: src.layouts.clone(),
        starts: src.starts.clone(),
        workers: coordinator.as_ref().map(|c| Workers {
            remote: c,
            game: &a.game,
            sides_at_once: true,
        }),
        anchors: &anchors,
    };
    let checkpoint_path = folder.path("checkpoint.json");
    let curve_path = folder.path("curve.jsonl");
    // An interrupted run: its state after the last iteration it finished, and the curve up
    // to there (a curve line is written before the checkpoint of its iteration).
    let (from, curve) = if status == RunStatus::Unfinished && checkpoint_path.exists() {
        let state: RunState = read_saved(&checkpoint_path, "pass --force to start the run again")?;
        let text = std::fs::read_to_string(&curve_path).unwrap_or_default();
        let lines: Vec<String> = text.lines().map(str::to_string).collect();
        if lines.len() < state.log.len() {
            bail!(
                "`{}` has {} lines but the checkpoint is at iteration {}; pass --force to \
                 start the run again",
                curve_path.display(),
                lines.len(),
                state.iteration
            );
        }
        eprintln!(
            "resuming {} from iteration {} of {}",
            a.out.display(),
            state.iteration,
            cfg.iterations
        );
        let keep = state.log.len();
        (Some(state), lines.into_iter().take(keep).collect())
    } else {
        (None, Vec::new())
    };
    let curve = Mutex::new(curve);
    let pb = bar(cfg.iterations as u64, &format!("{method} on {}", a.game));
    if let Some(s) = &from {
        pb.set_position(s.iteration as u64);
    }
    let mut on_iteration = |log: &IterationLog, pops: &Populations| {
        let mut line = serde_json::to_value(log).unwrap_or_default();
        if let Some(t) = &toy {
            // Toy games: each policy's strategy, so the curve shows where the pairs went.
            line["strategies"] = json!([0, 1].map(|side| {
                pops[side]
                    .iter()
                    .map(|p| strategy(t, &src.layouts[side], side, p))
                    .collect::<Vec<_>>()
            }));
        }
        curve
            .lock()
            .expect("no panics while holding the curve")
            .push(line.to_string());
        pb.set_position(log.iteration as u64);
        if let (Some(lo), Some(hi)) = (log.maximin, log.minimax) {
            pb.set_message(format!(
                "maximin {lo:.4} minimax {hi:.4} gap {:.4}",
                hi - lo
            ));
        }
    };
    // After every iteration: the curve so far, then the state to resume from.
    let mut save = |state: &RunState| -> Result<()> {
        let mut text = curve
            .lock()
            .expect("no panics while holding the curve")
            .join("\n");
        text.push('\n');
        folder.write("curve.jsonl", text.as_bytes())?;
        folder.write("checkpoint.json", serde_json::to_string(state)?.as_bytes())
    };
    let mut checkpoints = Checkpoints {
        from,
        save: Some(&mut save),
    };
    let sol = solve_resumable(
        method,
        &problem,
        &cfg,
        a.seed,
        &mut on_iteration,
        &mut checkpoints,
    )?;
    pb.finish_and_clear();
    // Both bots record the run (its id, the sha256 of its recorded arguments) and PATROL's
    // final table, so `patrol certify` can find the partner and the gap.
    let run_id = run_id(&args);
    let gap = sol.final_table.as_ref().map(|t| TrainingGap {
        maximin: t.maximin().1,
        minimax: t.minimax().1,
        gap: t.gap(),
        epsilon: t.epsilon,
        episodes: t.episodes,
    });
    let extra = json!({"training": TrainingRecord { run_id: run_id.clone(), gap }});
    let mut bots = Vec::new();
    for side in 0..2 {
        let path = folder.path(&format!("p{}.wasm", side + 1));
        let sha = save_bot(
            &runtime,
            &src,
            side,
            &sol.policies[side],
            (a.game.clone(), method.name().into(), a.seed),
            extra.clone(),
            &path,
        )?;
        bots.push(json!({"player": side + 1, "file": path, "sha256": sha}));
    }
    let analysis = match &toy {
        Some(t) => {
            let s = [
                strategy(t, &src.layouts[0], 0, &sol.policies[0]),
                strategy(t, &src.layouts[1], 1, &sol.policies[1]),
            ];
            let nash = t.nash().ok().map(|n| n.strategies);
            let dist = nash.as_ref().map(|n| toy::distance_to_nash(t, &s, n));
            let exploitability = t.exploitability(&s[0], &s[1])?;
            let tolerance = toy::nash_conv_tolerance(t);
            json!({
                "policies": s,
                "nash": nash,
                "distance": dist.map(|d| d.0),
                "tolerance": dist.map(|d| d.1),
                "at_listed": dist.map(|(d, tol)| d[0] <= tol[0] && d[1] <= tol[1]),
                "nash_conv_tolerance": tolerance,
                "converged": exploitability.nash_conv <= tolerance,
                "exploitability": exploitability,
            })
        }
        None => serde_json::Value::Null,
    };
    let summary = json!({
        "game": a.game,
        "method": method,
        "seed": a.seed,
        "run_id": run_id,
        "policy": a.policy.as_ref().map(|p| p.display().to_string()).unwrap_or("builtin:mlp".into()),
        // As the run used them: the learning rate's horizon and the method's defaults filled in.
        "config": cfg.for_method(method),
        "samples": sol.samples,
        "train_samples": sol.train_samples,
        "eval_samples": sol.eval_samples,
        "side_iterations": sol.side_iterations,
        "optimizer_steps": sol.optimizer_steps,
        "seconds": sol.seconds,
        "eval_seconds": sol.eval_seconds,
        "picked": sol.picked,
        "final_table": sol.final_table,
        "final_log": sol.log.last(),
        "bots": bots,
        "toy": analysis,
    });
    // Last: a folder with a summary is a finished run.
    folder.write(
        TRAIN_DONE,
        serde_json::to_string_pretty(&summary)?.as_bytes(),
    )?;
    eprintln!(
        "{method} on {}: {} samples in {:.1} s; wrote {}",
        a.game,
        sol.samples,
        sol.seconds,
        a.out.display()
    );
    if let Some(conv) = analysis.get("converged") {
        eprintln!(
            "final policies {} (listed NE {}): an ε-NE by NashConv: {conv}, at the listed \
             point: {}",
            analysis["policies"], analysis["nash"], analysis["at_listed"]
        );
    }
    Ok(())
}

#[derive(Args)]
pub struct ExperimentArgs {
    #[command(subcommand)]
    pub which: ExperimentKind,
}

#[derive(Subcommand)]
pub enum ExperimentKind {
    /// Experiment I: every method x the seven toy games of the paper (plus --game-file
    /// games) x seeds; writes results.json, results.md and fig2.svg.
    Toy(ToyExperimentArgs),
    /// Experiments III-IV: attack the bots of `patrol train` runs (one folder per run and
    /// method) with the PPO or the action-deviation attack, several runs per victim and
    /// side; writes results.json, results.md and attacks.svg.
    Attacks(crate::attack::AttackExperimentArgs),
    /// PATROL on m × n matrix games: a seeded set of random games per size plus constructed
    /// games whose NE has partial support, Algorithm 1 (`patrol`) and `patrol-proximal`
    /// with the same budget, --seeds seeds each; writes results.json and results.md.
    Matrix(crate::matrix::MatrixExperimentArgs),
    /// Experiment II: trains every method --runs times per game (or takes the runs already
    /// in --out), plays every player-1 bot against every player-2 bot of the same run, and
    /// writes the paper's Tables 2-4: results.json, results.md and an SVG heat map per game.
    Crossplay(crate::crossplay::CrossplayArgs),
}

/// What every toy-game experiment (`toy`, `matrix`) takes: its run folder, seeds, budget
/// and workers.
#[derive(Args)]
pub struct ExperimentRun {
    /// The run folder to write results.json and results.md (and `toy`'s fig2.svg) into,
    /// with run.json, the arguments, and checkpoint.json, the runs done so far. The same
    /// command on an interrupted experiment continues it; a finished one, or a folder made
    /// with other arguments, is refused without --force.
    #[arg(long)]
    pub out: PathBuf,
    /// Discard what --out holds and start afresh.
    #[arg(long)]
    pub force: bool,
    /// Seeds 0..N per game and method.
    #[arg(long, default_value_t = 4)]
    pub seeds: u64,
    /// PATROL iterations I per run (the baselines get the same training budget).
    #[arg(long)]
    pub iterations: Option<usize>,
    /// Runs in parallel (each run is single-threaded), 1 to 256.
    #[arg(long, default_value_t = 2, value_parser = parse_threads)]
    pub threads: usize,
}

impl ExperimentRun {
    /// Refuses an experiment of `games` × `methods` × `--seeds` runs that is empty or larger
    /// than [`MAX_RUNS`].
    pub(crate) fn check_count(&self, games: usize, methods: usize) -> Result<()> {
        let count = (games as u64)
            .checked_mul(methods as u64)
            .and_then(|n| n.checked_mul(self.seeds))
            .filter(|&n| n <= MAX_RUNS);
        if count.is_none() || count == Some(0) {
            bail!(
                "{games} games × {methods} methods × --seeds {} is not 1 to {MAX_RUNS} runs; \
                 give fewer games, methods or seeds",
                self.seeds
            );
        }
        Ok(())
    }
}

#[derive(Args)]
pub struct ToyExperimentArgs {
    #[command(flatten)]
    pub run: ExperimentRun,
    /// A user-defined toy game file (JSON or TOML, matrix or Euclidean); repeatable.
    #[arg(long = "game-file", value_name = "FILE")]
    pub game_files: Vec<PathBuf>,
    /// Replace the paper's seven games by these registry descriptions (repeatable).
    #[arg(long = "game", value_name = "GAME")]
    pub games: Vec<String>,
    /// Comma-separated methods (default: every method but the variants of Algorithm 1
    /// beyond the paper, e.g. patrol-proximal).
    #[arg(long)]
    pub methods: Option<String>,
    /// Every solver setting as JSON (a `SolverConfig`) for every game; without it each game
    /// runs with the settings for its kind (matrix or Euclidean), recorded in results.json.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Where the Euclidean games' policies start: `spread` (the middle half of the box, from
    /// the seed) or `official` (3.5 for every seed).
    #[arg(long, default_value = "spread", value_parser = parse_start)]
    pub start: ToyStart,
    /// Comma-separated games that also run under the other start, as extra columns
    /// (`none` for none). Default: `euclid-4c` when the experiment runs it (④-C's listed NE
    /// is a local saddle whose basin the official start lies in).
    #[arg(long)]
    pub both_starts: Option<String>,
}

/// The file `experiment toy` writes last: a run folder with it is finished.
pub(crate) const EXPERIMENT_DONE: &str = "results.json";
/// Every file `experiment toy` writes into its run folder.
const EXPERIMENT_OUTPUTS: [&str; 4] =
    ["checkpoint.json", "results.md", "fig2.svg", EXPERIMENT_DONE];

pub fn experiment(a: ExperimentArgs) -> Result<()> {
    match a.which {
        ExperimentKind::Toy(t) => toy_experiment(t),
        ExperimentKind::Matrix(t) => crate::matrix::matrix_experiment(t),
        ExperimentKind::Attacks(t) => crate::attack::attack_experiment(t),
        ExperimentKind::Crossplay(t) => crate::crossplay::crossplay(t),
    }
}

fn toy_experiment(a: ToyExperimentArgs) -> Result<()> {
    let mut games: Vec<String> = if a.games.is_empty() {
        paper_toy_games().iter().map(|g| g.to_string()).collect()
    } else {
        a.games.clone()
    };
    for f in &a.game_files {
        let text = f.display().to_string();
        if text.contains('"') {
            bail!("--game-file `{text}`: a path with a double quote is not supported");
        }
        read_fields_file(f, "toy game file")?;
        games.push(format!("toy(file=\"{text}\")"));
    }
    // Each game's settings: `--config` (read once) for all, else Experiment I's for its kind.
    let given = match a.config.as_deref() {
        Some(p) => Some(read_config(Some(p), None, a.run.iterations)?),
        None => None,
    };
    let mut configs = Vec::with_capacity(games.len());
    for g in &games {
        let t = load_toy(g).with_context(|| format!("game `{g}`"))?;
        t.nash()
            .with_context(|| format!("`{g}` lists no equilibrium to compare the runs with"))?;
        configs.push(match &given {
            Some(cfg) => cfg.clone(),
            None => read_config(None, Some(t.kind()), a.run.iterations)?,
        });
    }
    let methods: Vec<Method> = match &a.methods {
        None => Method::ALL
            .into_iter()
            .filter(|m| !m.is_variant())
            .collect(),
        Some(m) => m.split(',').map(Method::parse).collect::<Result<_>>()?,
    };
    a.run.check_count(games.len(), methods.len())?;
    let other = match a.start {
        ToyStart::Spread => ToyStart::Official,
        ToyStart::Official => ToyStart::Spread,
    };
    let both: Vec<String> = match a.both_starts.as_deref().map(str::trim) {
        None => ["euclid-4c"]
            .into_iter()
            .filter(|g| games.iter().any(|x| x == g))
            .map(String::from)
            .collect(),
        Some("" | "none") => Vec::new(),
        Some(list) => list.split(',').map(|g| g.trim().to_string()).collect(),
    };
    for g in &both {
        if !games.contains(g) {
            bail!(
                "--both-starts names `{g}`, which is not among the experiment's games ({}); \
                 give games it runs, or `none`",
                games.join(", ")
            );
        }
    }
    let mut runs = Vec::new();
    for (g, cfg) in games.iter().zip(&configs) {
        let mut starts = vec![a.start];
        if both.contains(g) {
            starts.push(other);
        }
        for start in starts {
            for m in &methods {
                for s in 0..a.run.seeds {
                    runs.push(ToyRun {
                        game: g.clone(),
                        method: *m,
                        seed: s,
                        start,
                        config: cfg.clone(),
                    });
                }
            }
        }
    }
    let args = json!({
        "games": games,
        "methods": methods,
        "seeds": a.run.seeds,
        "start": a.start,
        "both_starts": both,
        "configs": configs,
    });
    let (folder, records, wall) = run_experiment(
        &a.run,
        "experiment toy",
        &args,
        &EXPERIMENT_OUTPUTS,
        &runs,
        "experiment I",
    )?;
    let results = json!({
        "experiment": "toy",
        "games": games,
        "methods": methods,
        "configs": games.iter().zip(&configs).map(|(g, c)| json!({"game": g, "config": c})).collect::<Vec<_>>(),
    });
    let figure = [("fig2.svg", toy::svg(&records))];
    write_results(
        &folder,
        &a.run,
        &records,
        wall,
        results,
        toy::markdown(&records),
        &figure,
    )
}

/// Runs the toy `runs` of an experiment in the run folder `run.out` (recorded with `args`):
/// resumes the runs `checkpoint.json` holds, saves every finished run there, and shows a
/// progress bar. Returns the folder, every run's record in the order of `runs`, and the wall
/// time of this sitting.
/// Writes a toy-game experiment's outputs into its run folder: `results.md` (`md` with the
/// runs, samples and wall time below it), the `extra` files, and last `results.json`
/// (`results` with the seeds, threads, wall time, samples and every run added), so that a
/// folder with `results.json` is a finished experiment; then says what it wrote.
pub(crate) fn write_results(
    folder: &RunFolder,
    run: &ExperimentRun,
    records: &[ToyRecord],
    wall: f64,
    mut results: serde_json::Value,
    mut md: String,
    extra: &[(&str, String)],
) -> Result<()> {
    let samples: u64 = records.iter().map(|r| r.samples).sum();
    results["seeds"] = json!(run.seeds);
    results["threads"] = json!(run.threads);
    results["wall_seconds"] = json!(wall);
    results["total_samples"] = json!(samples);
    results["runs"] = serde_json::to_value(records)?;
    md.push_str(&format!(
        "\n{} runs, {samples} samples, {wall:.1} s wall time on {} threads.\n",
        records.len(),
        run.threads
    ));
    folder.write("results.md", md.as_bytes())?;
    for (name, text) in extra {
        folder.write(name, text.as_bytes())?;
    }
    folder.write(
        EXPERIMENT_DONE,
        serde_json::to_string_pretty(&results)?.as_bytes(),
    )?;
    let ok = records.iter().filter(|r| r.converged).count();
    eprintln!(
        "{} runs ({ok} at an ε-NE by NashConv) in {wall:.1} s; wrote {}",
        records.len(),
        run.out.display()
    );
    Ok(())
}

pub(crate) fn run_experiment(
    run: &ExperimentRun,
    command: &str,
    args: &serde_json::Value,
    outputs: &[&str],
    runs: &[ToyRun],
    label: &str,
) -> Result<(RunFolder, Vec<ToyRecord>, f64)> {
    let (out, threads) = (&run.out, run.threads);
    let (folder, status) =
        RunFolder::open(out, command, args, EXPERIMENT_DONE, outputs, run.force)?;
    // An interrupted experiment: the runs it finished.
    let checkpoint = folder.path("checkpoint.json");
    let done: Vec<ToyRecord> = if status == RunStatus::Unfinished && checkpoint.exists() {
        read_saved(&checkpoint, "pass --force to start again")?
    } else {
        Vec::new()
    };
    let key = |g: &str, m: Method, s: u64, start: ToyStart| (g.to_string(), m, s, start);
    let finished: std::collections::HashMap<_, ToyRecord> = done
        .into_iter()
        .map(|r| (key(&r.game, r.method, r.seed, r.start), r))
        .collect();
    let todo: Vec<ToyRun> = runs
        .iter()
        .filter(|r| !finished.contains_key(&key(&r.game, r.method, r.seed, r.start)))
        .cloned()
        .collect();
    if !finished.is_empty() {
        eprintln!(
            "resuming {}: {} of {} runs done",
            out.display(),
            finished.len(),
            runs.len()
        );
    }
    let t0 = Instant::now();
    let pb = bar(runs.len() as u64, label);
    pb.set_position(finished.len() as u64);
    let so_far = Mutex::new((&pb, finished.values().cloned().collect::<Vec<_>>(), None));
    let new_records = toy::experiment(&todo, threads, &|r: &ToyRecord| {
        let mut guard = so_far.lock().expect("no panics while holding the records");
        let (pb, records, failed) = &mut *guard;
        pb.inc(1);
        pb.set_message(format!(
            "{} {} seed {}: {}",
            r.title,
            r.method,
            r.seed,
            if r.converged { "ε-NE" } else { "not an ε-NE" }
        ));
        records.push(r.clone());
        let saved = serde_json::to_string(records)
            .map_err(anyhow::Error::from)
            .and_then(|text| folder.write("checkpoint.json", text.as_bytes()));
        if let Err(e) = saved {
            failed.get_or_insert(e);
        }
    })?;
    if let Some(e) = so_far.into_inner().expect("no panics").2 {
        return Err(e);
    }
    // Every run in the order of `runs`, the resumed ones from the checkpoint.
    let mut new_records = new_records.into_iter();
    let records: Vec<ToyRecord> = runs
        .iter()
        .map(
            |r| match finished.get(&key(&r.game, r.method, r.seed, r.start)) {
                Some(rec) => Ok(rec.clone()),
                None => new_records.next().ok_or_else(|| {
                    anyhow!(
                        "run {} on `{}` seed {} has no record",
                        r.method,
                        r.game,
                        r.seed
                    )
                }),
            },
        )
        .collect::<Result<_>>()?;
    pb.finish_and_clear();
    Ok((folder, records, t0.elapsed().as_secs_f64()))
}

/// `--warm-all` needs `--policy`, the bot every learner starts from (`patrol train` and
/// `patrol experiment crossplay`).
pub(crate) fn check_warm_all(warm_all: bool, policy: bool) -> Result<()> {
    if warm_all && !policy {
        bail!(
            "--warm-all starts every learner from the --policy guest's parameters, but no \
             --policy was given: name the trained bot to start from, or drop --warm-all"
        );
    }
    Ok(())
}
