//! `patrol experiment crossplay` (the paper's Experiment II): trains every method `--runs`
//! times per game with `patrol train` (or takes the runs already in `--out`), plays every
//! player-1 bot of a run against every player-2 bot of the same run, and writes the paper's
//! Tables 2-4 ([`patrol_learn::crossplay`]).
//!
//! Layout of `--out`: `GAME/METHOD-RUN/` is a `patrol train` run folder (for a symmetric game
//! a self-play method has two, `METHOD-RUN-a` for its player-1 bot and `METHOD-RUN-b` for its
//! player-2 bot); `matches.json` holds every match played so far; `results.json`,
//! `results.md` and `GAME.svg` are recomputed from the bots and matches present each time.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, anyhow, bail};
use clap::Args;
use patrol_learn::bounds::MAX_RUNS;
use patrol_learn::crossplay::{self, MatchResult};
use patrol_learn::matches::{MatchConfig, play_match_on};
use patrol_learn::output::{read_saved, write_atomic};
use patrol_learn::seed::derive_seed;
use patrol_learn::solvers::Method;
use patrol_learn::solvers::toy::ToyStart;
use serde_json::json;
use sha2::{Digest, Sha256};

use crate::commands::{RunOpts, parse_episodes, parse_threads};
use crate::train::{TRAIN_DONE, TrainArgs, train};

#[derive(Args)]
pub struct CrossplayArgs {
    /// A game to run it on (a registry description); repeatable.
    #[arg(long = "game", value_name = "GAME", required = true)]
    pub games: Vec<String>,
    /// Comma-separated methods; `patrol` must be one of them.
    #[arg(long, default_value = "patrol,self-play,self-play-va,self-play-vb")]
    pub methods: String,
    /// Training runs per method (run r trains with seed r); runs already in --out are kept.
    #[arg(long, default_value_t = 4)]
    pub runs: u64,
    /// The experiment folder (see the module docs); the same command continues it.
    #[arg(long)]
    pub out: PathBuf,
    /// Solver settings for every run (a `SolverConfig` as JSON); without it `patrol train`'s
    /// defaults for each game. `"symmetric": true` trains each self-play method twice per
    /// run, for one policy per seat, as the paper does.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Settings for the PATROL runs (either variant) instead of --config, for what only PATROL
    /// takes (anchors, the cross-seat pick); the baselines keep --config. Give both the same
    /// budget (iterations, l, PPO settings): each run's samples are in `results.json`.
    #[arg(long, value_name = "FILE")]
    pub patrol_config: Option<PathBuf>,
    /// A trainable guest or bot file every run trains instead of the built-in MLP, as
    /// `patrol train --policy` (a trained bot is a warm start for each side's first policy).
    #[arg(long, value_name = "FILE")]
    pub policy: Option<PathBuf>,
    /// With --policy: PATROL's runs start every learner of a side from it, as `patrol train
    /// --warm-all`; the baselines, one policy a side, are unchanged.
    #[arg(long)]
    pub warm_all: bool,
    /// PATROL iterations I per run (the baselines get the same training budget).
    #[arg(long)]
    pub iterations: Option<usize>,
    /// Hidden layers of the built-in MLP for games that are not toy games.
    #[arg(long, default_value = "64,64")]
    pub hidden: String,
    /// Episodes per cross-play match, 1 to 10^12.
    #[arg(long, default_value_t = 1000, value_parser = parse_episodes)]
    pub episodes: u64,
    /// The matches' base seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Worker threads for the matches, 1 to 256 (default: all cores). Results do not depend
    /// on it.
    #[arg(long, value_parser = parse_threads)]
    pub threads: Option<usize>,
    #[command(flatten)]
    pub run: RunOpts,
    /// Each training run's episodes (see `patrol train --nats`) and the matches' episodes on
    /// workers; the bots and the tables are the same as without it.
    #[command(flatten)]
    pub nats: crate::worker::NatsArgs,
}

/// A folder name for a game description: letters, digits and `-`.
fn slug(game: &str) -> String {
    let s: String = game
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '-' })
        .collect();
    s.trim_matches('-').to_string()
}

/// The self-play family, trained twice per run on a symmetric game.
fn is_self_play(m: Method) -> bool {
    matches!(
        m,
        Method::SelfPlay | Method::SelfPlayLatest | Method::SelfPlayVa | Method::SelfPlayVb
    )
}

/// One training run of the experiment: where it goes, its seed, and which of its bots it
/// contributes (`None`: both).
struct Training {
    method: Method,
    run: u64,
    dir: PathBuf,
    seed: u64,
    seat: Option<u8>,
}

/// The seed of a symmetric game's second self-play copy of run r (the first uses r).
const SECOND_COPY: u64 = 1_000_000;

fn trainings(game_dir: &Path, methods: &[Method], runs: u64, symmetric: bool) -> Vec<Training> {
    let mut out = Vec::new();
    for run in 0..runs {
        for &method in methods {
            let name = format!("{}-{run}", method.name());
            if symmetric && is_self_play(method) {
                for (suffix, seat, seed) in [("a", 1, run), ("b", 2, run + SECOND_COPY)] {
                    out.push(Training {
                        method,
                        run,
                        dir: game_dir.join(format!("{name}-{suffix}")),
                        seed,
                        seat: Some(seat),
                    });
                }
            } else {
                out.push(Training {
                    method,
                    run,
                    dir: game_dir.join(name),
                    seed: run,
                    seat: None,
                });
            }
        }
    }
    out
}

/// The seed of the match of `p1`'s player-1 bot against `p2`'s player-2 bot of `run`.
fn match_seed(base: u64, game: &str, run: u64, p1: &str, p2: &str) -> u64 {
    let d = Sha256::digest(format!("{game}\n{run}\n{p1}\n{p2}").as_bytes());
    let mut b = [0u8; 8];
    b.copy_from_slice(&d[..8]);
    derive_seed(base, u64::from_le_bytes(b))
}

fn sha256_file(path: &Path) -> Result<String> {
    let bytes = std::fs::read(path).with_context(|| format!("cannot read `{}`", path.display()))?;
    Ok(hex::encode(Sha256::digest(&bytes)))
}

pub fn crossplay(a: CrossplayArgs) -> Result<()> {
    let methods: Vec<Method> = a
        .methods
        .split(',')
        .map(Method::parse)
        .collect::<Result<_>>()?;
    if !methods.contains(&Method::Patrol) || methods.len() < 2 {
        bail!(
            "--methods `{}` must hold patrol and at least one baseline to compare it with",
            a.methods
        );
    }
    let mut seen = std::collections::HashSet::new();
    if let Some(m) = methods.iter().find(|m| !seen.insert(**m)) {
        bail!("--methods names {m} twice");
    }
    if a.runs == 0 || a.runs > MAX_RUNS {
        bail!("--runs must be 1 to {MAX_RUNS}");
    }
    // The same reading and checks as `patrol train`'s, before any training.
    let symmetric = match &a.config {
        Some(p) => crate::train::read_config(Some(p), None, a.iterations)?.symmetric,
        None => false,
    };
    if let Some(p) = &a.patrol_config {
        crate::train::read_config(Some(p), None, a.iterations).context("--patrol-config")?;
    }
    crate::train::check_warm_all(a.warm_all, a.policy.is_some())?;
    // Every game first, so a misspelt one is reported before hours of training.
    for g in &a.games {
        patrol_games::load_game(g).with_context(|| format!("--game `{g}`"))?;
    }
    let mut slugs = std::collections::HashMap::new();
    for g in &a.games {
        if let Some(other) = slugs.insert(slug(g), g) {
            bail!(
                "--game `{g}` and `{other}` would share the folder `{}`",
                slug(g)
            );
        }
    }
    std::fs::create_dir_all(&a.out)
        .with_context(|| format!("cannot create `{}`", a.out.display()))?;
    let started = Instant::now();
    let threads = patrol_learn::bounds::threads(a.threads, "--threads")?;
    let runtime = a.run.runtime(threads)?;
    let limits = a.run.limits()?;
    // The same loading as every other guest, so a missing file or an unknown built-in is
    // named before any training.
    if let Some(p) = &a.policy {
        crate::commands::load_guest(&runtime, &p.to_string_lossy(), limits.clone())
            .with_context(|| format!("cannot load the --policy `{}`", p.display()))?;
    }
    let matches_path = a.out.join("matches.json");
    let mut played: Vec<MatchResult> = if matches_path.exists() {
        read_saved(&matches_path, "remove it to play the matches again")?
    } else {
        Vec::new()
    };
    let names: Vec<String> = methods.iter().map(|m| m.name().to_string()).collect();
    let mut tables = Vec::new();
    let mut training_log = Vec::new();
    for game in &a.games {
        let game_dir = a.out.join(slug(game));
        let todo = trainings(&game_dir, &methods, a.runs, symmetric);
        for (i, t) in todo.iter().enumerate() {
            if t.dir.join(TRAIN_DONE).exists() {
                eprintln!(
                    "[{}/{}] {game}: {} run {} is already trained ({})",
                    i + 1,
                    todo.len(),
                    t.method,
                    t.run,
                    t.dir.display()
                );
            } else {
                eprintln!(
                    "[{}/{}] {game}: training {} run {} into {}",
                    i + 1,
                    todo.len(),
                    t.method,
                    t.run,
                    t.dir.display()
                );
                train(TrainArgs {
                    game: game.clone(),
                    method: t.method.name().into(),
                    seed: t.seed,
                    out: t.dir.clone(),
                    policy: a.policy.clone(),
                    config: match &a.patrol_config {
                        Some(p) if t.method.is_patrol() => Some(p.clone()),
                        _ => a.config.clone(),
                    },
                    iterations: a.iterations,
                    hidden: a.hidden.clone(),
                    obs_normalization: false,
                    warm_all: a.warm_all && t.method.is_patrol(),
                    start: ToyStart::Spread,
                    force: false,
                    nats: a.nats.clone(),
                })
                .with_context(|| {
                    format!(
                        "training {} run {} of `{game}` into `{}` (a folder trained with \
                         other settings is refused: remove it, or use another --out)",
                        t.method,
                        t.run,
                        t.dir.display()
                    )
                })?;
            }
            let summary: serde_json::Value = serde_json::from_str(
                &std::fs::read_to_string(t.dir.join(TRAIN_DONE))
                    .with_context(|| format!("cannot read `{}`", t.dir.display()))?,
            )
            .with_context(|| format!("`{}` has a damaged summary", t.dir.display()))?;
            training_log.push(json!({
                "game": game,
                "method": t.method,
                "run": t.run,
                "seed": t.seed,
                "dir": t.dir,
                "samples": summary["samples"],
                "train_samples": summary["train_samples"],
                "optimizer_steps": summary["optimizer_steps"],
                "seconds": summary["seconds"],
                "eval_seconds": summary["eval_seconds"],
            }));
        }
        // Each method's bot of each seat in each run.
        let bot = |method: Method, run: u64, seat: u8| -> PathBuf {
            let t = todo
                .iter()
                .find(|t| t.method == method && t.run == run && t.seat.is_none_or(|s| s == seat))
                .expect("every method has a training of each run");
            t.dir.join(format!("p{seat}.wasm"))
        };
        let g = patrol_games::load_game(game)?;
        let coordinator = a.nats.coordinator_for(game)?;
        let pairs = a.runs * (methods.len() * methods.len()) as u64;
        let mut k = 0;
        for run in 0..a.runs {
            for &m1 in &methods {
                for &m2 in &methods {
                    k += 1;
                    let (b1, b2) = (bot(m1, run, 1), bot(m2, run, 2));
                    let sha256 = [sha256_file(&b1)?, sha256_file(&b2)?];
                    let seed = match_seed(a.seed, game, run, m1.name(), m2.name());
                    let fresh = |m: &MatchResult| {
                        m.game == *game
                            && m.run == run
                            && m.p1 == m1.name()
                            && m.p2 == m2.name()
                            && m.sha256 == sha256
                            && m.episodes == a.episodes
                            && m.seed == seed
                    };
                    if played.iter().any(fresh) {
                        continue;
                    }
                    eprintln!(
                        "[{k}/{pairs}] {game} run {run}: {m1}₁ against {m2}₂, {} episodes",
                        a.episodes
                    );
                    let load = |p: &Path| {
                        runtime
                            .load_file(p, limits.clone())
                            .with_context(|| format!("loading the bot `{}`", p.display()))
                    };
                    let (x, y) = (load(&b1)?, load(&b2)?);
                    let (s1, s2) = (b1.display().to_string(), b2.display().to_string());
                    let remote = match &coordinator {
                        None => None,
                        Some(c) => Some(crate::worker::remote_match(
                            c,
                            game,
                            [(&s1, &x), (&s2, &y)],
                            runtime.config().mode,
                            limits.clone(),
                        )?),
                    };
                    let report = play_match_on(
                        g.as_ref(),
                        &x,
                        &y,
                        &MatchConfig {
                            episodes: a.episodes,
                            seed,
                            threads: Some(threads),
                            ..MatchConfig::default()
                        },
                        remote.as_ref(),
                    )?;
                    let p = &report.players[0];
                    played.retain(|m| {
                        !(m.game == *game && m.run == run && m.p1 == m1.name() && m.p2 == m2.name())
                    });
                    played.push(MatchResult {
                        game: game.clone(),
                        run,
                        p1: m1.name().into(),
                        p2: m2.name().into(),
                        sha256,
                        episodes: a.episodes,
                        seed,
                        wins: p.wins,
                        draws: p.draws,
                        losses: p.losses,
                    });
                    // After every match: an interrupted experiment replays none it finished.
                    write_atomic(&matches_path, serde_json::to_string(&played)?.as_bytes())?;
                }
            }
        }
        let here: Vec<MatchResult> = played
            .iter()
            .filter(|m| m.game == *game && m.run < a.runs)
            .cloned()
            .collect();
        tables.extend(crossplay::tables(game, &names, &here));
        write_atomic(
            &a.out.join(format!("{}.svg", slug(game))),
            crossplay::svg(game, &names, &here).as_bytes(),
        )?;
    }
    let current: Vec<MatchResult> = played
        .iter()
        .filter(|m| a.games.contains(&m.game) && m.run < a.runs)
        .cloned()
        .collect();
    write_atomic(
        &a.out.join("results.md"),
        crossplay::markdown(&tables, &current).as_bytes(),
    )?;
    let results = json!({
        "experiment": "crossplay",
        "games": a.games,
        "methods": names,
        "runs": a.runs,
        "episodes": a.episodes,
        "seed": a.seed,
        "symmetric": symmetric,
        "trainings": training_log,
        "tables": tables,
        "matches": current,
        "seconds": started.elapsed().as_secs_f64(),
    });
    write_atomic(
        &a.out.join("results.json"),
        serde_json::to_string_pretty(&results)?.as_bytes(),
    )?;
    eprintln!(
        "{} tables from {} matches; wrote {}",
        tables.len(),
        current.len(),
        a.out.display()
    );
    if tables.is_empty() {
        return Err(anyhow!("no table could be made"));
    }
    Ok(())
}
