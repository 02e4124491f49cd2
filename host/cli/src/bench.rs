//! `patrol bench`: speed figures as ratios against baselines measured in the same run.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, anyhow};
use clap::{Args, ValueEnum};
use patrol_learn::bench::{BenchRow, PYTORCH_PEER, PYTORCH_SCRIPT, bench_ppo_update};
use patrol_learn::init::init_params;
use patrol_learn::native::NativeMlp;
use patrol_runtime::{
    ActionSpace, Activation, Head, Instance, Layout, Limits, Mode, Runtime, RuntimeConfig,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::{Value, json};

#[derive(Clone, Copy, ValueEnum)]
pub enum Suite {
    /// Sandboxed `act` against native, the boundary cost, instantiation.
    Runtime,
    /// Simulator speed of the physics games and the macro simulator, with random actions.
    Games,
    /// PPO update throughput against PyTorch's figures, and rollout speed on 1 and 2 threads.
    Learn,
    /// The round robin's episodes/s on 1 and 2 threads, against `patrol match` on the same
    /// pairs, and the result store's share of the time.
    Tournament,
    /// The PPO attack's training throughput on sumo-ants against a sandboxed MLP victim (the
    /// default mode), beside training against the same network run natively, and the share
    /// of the time spent in the victim's `act`.
    Attack,
    /// PATROL training on `patrol worker`s (`--nats URL`, and `--workers N` to start some
    /// here): the two sides of a pair at once against one after the other, in alternated
    /// rounds; `--iters` PATROL iterations on Pong (default 2), `--rounds` rounds (default 3).
    Nats,
    /// What a value table's M = 32 episodes per cell buy: episode standard deviations, the
    /// differences two cells of a row show on the table's shared seeds against independent
    /// ones, and the M that orders a tenth of the value range. `--iters` episodes per cell
    /// (default 512); the bots committed in docs/bots/ (run from the repository's root), or
    /// `--game G --p1 BOT --p2 BOT`.
    Table,
}

#[derive(Args)]
pub struct BenchArgs {
    #[arg(value_enum, default_value_t = Suite::Runtime)]
    pub suite: Suite,
    /// Calls per round and variant for `runtime` (default 2,000), steps per game for
    /// `games` (default 20,000), PPO iterations for `attack` (default 3), episodes per cell
    /// for `table` (default 512); more is steadier and slower.
    #[arg(long)]
    pub iters: Option<u32>,
    /// Interleaved rounds: for `runtime` (default 100) every round times each variant once;
    /// for `learn --pytorch` (default 3) every round runs our update and PyTorch's once.
    #[arg(long)]
    pub rounds: Option<u32>,
    /// For `learn`: also run PyTorch's CleanRL update (`scripts/pytorch_ppo_update.py`,
    /// built into the binary) with this Python interpreter, round by round between our own
    /// update's, and report the median of the per-round ratios. The interpreter needs
    /// `torch` (`pip install torch`).
    #[arg(long, value_name = "PYTHON")]
    pub pytorch: Option<PathBuf>,
    /// For `games`: also run MuJoCo's two-ant sumo (`scripts/mujoco_sumo.py`, built into the
    /// binary) with this Python interpreter, between our own sumo-ants runs, and report the
    /// ratios to it. The interpreter needs `mujoco` (`pip install mujoco`).
    #[arg(long, value_name = "PYTHON")]
    pub mujoco: Option<PathBuf>,
    /// Print JSON only.
    #[arg(long)]
    pub json: bool,
    /// For `nats`: the server the workers take their items from.
    #[command(flatten)]
    pub nats: crate::worker::NatsArgs,
    /// For `nats`: start this many `patrol worker`s here (one thread each) for the
    /// benchmark's time, beside any already running (default 0).
    #[arg(long, value_name = "N")]
    pub workers: Option<usize>,
    /// For `table`: the game of `--p1` and `--p2` (default: the committed bots' games).
    #[arg(long)]
    pub game: Option<String>,
    /// For `table`: the bot in player 1's seat (its row of the table).
    #[arg(long)]
    pub p1: Option<String>,
    /// For `table`: the bot in player 2's seat (its column).
    #[arg(long)]
    pub p2: Option<String>,
}

pub fn run(a: BenchArgs) -> Result<()> {
    if a.pytorch.is_some() && !matches!(a.suite, Suite::Learn) {
        return Err(anyhow!(
            "--pytorch compares the PPO update, so it goes with `patrol bench learn` only"
        ));
    }
    if a.mujoco.is_some() && !matches!(a.suite, Suite::Games) {
        return Err(anyhow!(
            "--mujoco compares the physics simulators, so it goes with `patrol bench games` only"
        ));
    }
    let nats = matches!(a.suite, Suite::Nats);
    if (a.nats.nats.is_some() || a.workers.is_some()) && !nats {
        return Err(anyhow!(
            "--nats and --workers time training on workers, so they go with `patrol bench nats` \
             only"
        ));
    }
    if (a.game.is_some() || a.p1.is_some() || a.p2.is_some()) && !matches!(a.suite, Suite::Table) {
        return Err(anyhow!(
            "--game, --p1 and --p2 name the bots `patrol bench table` plays, so they go with it \
             only"
        ));
    }
    let rounds_apply = match a.suite {
        Suite::Runtime | Suite::Nats => true,
        Suite::Learn => a.pytorch.is_some(),
        Suite::Games | Suite::Attack | Suite::Tournament | Suite::Table => false,
    };
    if a.rounds.is_some() && !rounds_apply {
        return Err(anyhow!(
            "--rounds goes with `patrol bench runtime`, `patrol bench nats` or `patrol bench \
             learn --pytorch PYTHON`"
        ));
    }
    match a.suite {
        Suite::Runtime => runtime_suite(
            a.iters.unwrap_or(2_000).max(100),
            a.rounds.unwrap_or(100).max(1),
            a.json,
        ),
        Suite::Games => crate::bench_games::run(
            u64::from(a.iters.unwrap_or(20_000).clamp(100, 20_000)),
            a.mujoco.as_deref(),
            a.json,
        ),
        Suite::Learn => learn_suite(a.pytorch.as_deref(), a.rounds.unwrap_or(3).max(1), a.json),
        Suite::Attack => attack_suite(a.iters.unwrap_or(3).clamp(1, 100), a.json),
        Suite::Tournament => {
            tournament_suite(a.iters.unwrap_or(10_000).clamp(100, 100_000), a.json)
        }
        Suite::Nats => crate::bench_nats::run(
            &a.nats,
            a.workers.unwrap_or(0).min(64),
            a.iters.unwrap_or(2).clamp(1, 100),
            a.rounds.unwrap_or(3).clamp(1, 100),
            a.json,
        ),
        Suite::Table => crate::bench_table::run(
            a.game.as_deref(),
            a.p1.as_deref(),
            a.p2.as_deref(),
            u64::from(a.iters.unwrap_or(512).clamp(2, 1 << 20)),
            a.json,
        ),
    }
}

/// `patrol bench tournament`: 6 matching-pennies MLP entries (1-64-64-2), `episodes` per
/// ordered pair (default 10,000), the round robin on 1 and 2 threads (fresh stores; the
/// schedule's time, after the entries are loaded) and `play_match` over the same 30 pairs on
/// 2 threads; the store's share is its commit time over the schedule's.
fn tournament_suite(episodes: u32, json_only: bool) -> Result<()> {
    let dir = tempfile_dir()?;
    let entries = dir.join("entries");
    std::fs::create_dir_all(&entries)?;
    let runtime = crate::commands::runtime_for(Mode::default(), 2, None)?;
    let layout = Layout::mlp(1, &[64, 64], Activation::Tanh, Head::Categorical { n: 2 });
    for i in 0..6u64 {
        let bot = crate::commands::make_bot(
            &runtime,
            "entry",
            &layout,
            ("matching-pennies".into(), 1, "init".into(), i),
            Some(init_params(&layout, i, 1.0)),
            serde_json::Value::Null,
        )?;
        std::fs::write(entries.join(format!("e{i}.wasm")), bot)?;
    }
    let game = patrol_games::load_game("matching-pennies")?;
    let cfg = patrol_arena::TournamentConfig {
        episodes: u64::from(episodes),
        ..patrol_arena::TournamentConfig::default()
    };
    let chunk = cfg.resolved(game.spec().max_steps).chunk_len();
    // Rounds of (1 thread, 2 threads) back to back: the machine's speed drifts between
    // runs here (up to 2x), so both counts are measured in every round.
    const ROUNDS: usize = 5;
    let mut per = [Vec::new(), Vec::new()];
    let mut store = [Vec::new(), Vec::new()];
    for round in 0..ROUNDS {
        for (k, threads) in [1usize, 2].into_iter().enumerate() {
            let opts = patrol_arena::TournamentOptions {
                game: game.as_ref(),
                game_name: "matching-pennies".into(),
                entries: entries.clone(),
                out: dir.join(format!("t{threads}-{round}")),
                config: cfg.clone(),
                force: false,
                threads,
                remote: None,
            };
            let (_, stats) = patrol_arena::run_with_stats(&runtime, &opts, &mut |_, _| {})?;
            // The schedule's time: the entries are loaded (and compiled) before it.
            per[k].push(stats.episodes_played as f64 / stats.seconds);
            store[k].push(stats.store_seconds / stats.seconds);
        }
    }
    let mut ratios: Vec<f64> = (0..ROUNDS).map(|r| per[1][r] / per[0][r]).collect();
    let paired = median(&mut ratios);
    // Other tenants only ever slow a run down, so each thread count's best round is its
    // least disturbed one; their ratio is the headline, the paired median beside it.
    let best = |k: usize| per[k].iter().copied().fold(0.0, f64::max);
    let speedup = best(1) / best(0);
    let mut rows = Vec::new();
    for (k, threads) in [1usize, 2].into_iter().enumerate() {
        let share = store[k].iter().copied().fold(0.0, f64::max);
        rows.push(json!({
            "what": "tournament", "threads": threads,
            "episodes_per_sec": best(k),
            "store_share": share,
            "rounds": per[k],
        }));
    }
    // patrol match over the same ordered pairs, 2 threads.
    let guests: Vec<_> = (0..6)
        .map(|i| runtime.load_file(&entries.join(format!("e{i}.wasm")), Limits::default()))
        .collect::<std::result::Result<_, _>>()?;
    let t = Instant::now();
    let mut n = 0u64;
    for a in &guests {
        for b in &guests {
            if std::ptr::eq(a, b) {
                continue;
            }
            let r = patrol_learn::play_match(
                game.as_ref(),
                a,
                b,
                &patrol_learn::MatchConfig {
                    episodes: u64::from(episodes),
                    threads: Some(2),
                    ..patrol_learn::MatchConfig::default()
                },
            )?;
            n += r.episodes;
        }
    }
    let matched = n as f64 / t.elapsed().as_secs_f64();
    rows.push(
        json!({"what": "patrol match, same pairs", "threads": 2, "episodes_per_sec": matched}),
    );
    rows.push(json!({
        "what": "speed-up, 2 threads over 1", "best_rounds": speedup,
        "median_of_paired_rounds": paired, "chunk": chunk,
    }));
    let _ = std::fs::remove_dir_all(&dir);
    if !json_only {
        let eps = |i: usize| rows[i]["episodes_per_sec"].as_f64().unwrap_or(0.0);
        println!(
            "tournament benchmark (matching pennies, 6 MLP entries 1-64-64-2, 30 ordered pairs x \
             {episodes} episodes, chunks of {chunk} (the game's default), fuel)"
        );
        println!(
            "  round robin, 1 thread:  {:>9.0} episodes/s, best of {ROUNDS} (store at most {:.1}% of the time)",
            eps(0),
            100.0 * rows[0]["store_share"].as_f64().unwrap_or(0.0)
        );
        println!(
            "  round robin, 2 threads: {:>9.0} episodes/s, best of {ROUNDS} (store at most {:.1}% of the time)",
            eps(1),
            100.0 * rows[1]["store_share"].as_f64().unwrap_or(0.0),
        );
        println!(
            "  speed-up, 2 threads over 1: {speedup:.2}x (best rounds); median of the rounds' \
             ratios {paired:.2}x ({})",
            ratios
                .iter()
                .map(|r| format!("{r:.2}"))
                .collect::<Vec<_>>()
                .join(", ")
        );
        println!(
            "  patrol match, 2 threads, the same pairs: {:>9.0} episodes/s; the tournament runs at {:.2}x",
            eps(2),
            eps(1) / eps(2)
        );
    }
    println!("{}", serde_json::to_string(&rows)?);
    Ok(())
}

/// A fresh temporary folder for a benchmark's files.
pub(crate) fn tempfile_dir() -> Result<PathBuf> {
    let d = std::env::temp_dir().join(format!("patrol-bench-{}", std::process::id()));
    if d.exists() {
        std::fs::remove_dir_all(&d)?;
    }
    std::fs::create_dir_all(&d)?;
    Ok(d)
}

/// `patrol bench attack`: see [`Suite::Attack`]. `iters` PPO iterations (default 3) per
/// configuration, after a warm-up iteration.
fn attack_suite(iters: u32, json_only: bool) -> Result<()> {
    let game = patrol_games::load_game("sumo-ants")?;
    let runtime = crate::commands::runtime_for(Mode::default(), 2, None)?;
    let p = &game.spec().players[1];
    let layout = Layout::mlp(
        p.obs_size as u32,
        &[64, 64],
        Activation::Tanh,
        patrol_learn::player::head_for(&p.action_space),
    );
    let bot = crate::commands::make_bot(
        &runtime,
        "victim",
        &layout,
        ("sumo-ants".into(), 2, "init".into(), 3),
        None,
        serde_json::Value::Null,
    )?;
    let victim = runtime.load_bytes("victim", &bot, Limits::default())?;
    let rows = patrol_learn::bench::bench_attack(game.as_ref(), &victim, iters)?;
    if !json_only {
        println!(
            "attack benchmark (sumo-ants, 64-64 tanh MLPs, PPO 8 x 256 steps, {iters} iterations; \
             the victim in the default mode, fuel)"
        );
        for r in &rows {
            println!(
                "  {:<28} threads {} {:>8.0} samples/s, {:>5.1}% of the time in the opponent's act",
                r.what,
                r.threads,
                r.samples_per_sec,
                100.0 * r.opponent_act_share
            );
        }
        for t in [1, 2] {
            let of = |w: &str| {
                rows.iter()
                    .find(|r| r.threads == t && r.what.starts_with(w))
            };
            if let (Some(a), Some(n)) = (of("attack"), of("train")) {
                println!(
                    "  threads {t}: the attack trains at {:.2}x the native-opponent speed",
                    a.samples_per_sec / n.samples_per_sec
                );
            }
        }
    }
    println!("{}", serde_json::to_string(&rows)?);
    Ok(())
}

fn learn_suite(python: Option<&Path>, rounds: u32, json_only: bool) -> Result<()> {
    if let Some(python) = python {
        // Fail before minutes of benchmarks, not after.
        check_pytorch(python)?;
    }
    let mut rows = patrol_learn::bench::bench_learn();
    if let Some(python) = python {
        rows.extend(pytorch_alongside(python, rounds, json_only)?);
    }
    if !json_only {
        println!("learning benchmark (380-64-64-17 actor, 380-64-64-1 critic)");
        for r in &rows {
            println!(
                "  {:<50} mb {:>5} threads {} {:>9.0}/s  {}",
                r.what,
                r.minibatch
                    .map(|m| m.to_string())
                    .unwrap_or_else(|| "-".into()),
                r.threads,
                r.per_sec,
                match (r.ratio_to_pytorch, r.ratio_to_pytorch_alongside) {
                    (_, Some(x)) => format!("{x:.2}× PyTorch run alongside (paired median)"),
                    (Some(x), None) => format!("{x:.2}× PyTorch's recorded figure"),
                    (None, None) => r
                        .vs_baseline
                        .iter()
                        .map(|b| format!("{:.2}× {} (paired median)", b.paired_speedup, b.baseline))
                        .collect::<Vec<_>>()
                        .join(", "),
                }
            );
        }
    }
    println!("{}", serde_json::to_string(&rows)?);
    Ok(())
}

/// Our fused update and PyTorch's ([`PYTORCH_SCRIPT`] fed to `python`), in `rounds` rounds
/// of the four minibatch and thread settings each, ours first in every round: PyTorch's
/// best round per setting, our best round, and the median over rounds of our figure over
/// PyTorch's in the same round (which holds when the machine's speed changes between rounds).
fn pytorch_alongside(python: &Path, rounds: u32, quiet: bool) -> Result<Vec<BenchRow>> {
    let configs = PYTORCH_PEER.map(|(mb, threads, _)| (mb, threads));
    let mut ours = vec![Vec::new(); configs.len()];
    let mut theirs = vec![Vec::new(); configs.len()];
    let pb = crate::train::bar(u64::from(rounds), "ours and PyTorch's, rounds");
    if quiet {
        pb.set_draw_target(indicatif::ProgressDrawTarget::hidden());
    }
    for round in 0..rounds {
        pb.set_message("ours");
        for (i, &(mb, threads)) in configs.iter().enumerate() {
            ours[i].push(bench_ppo_update(mb, threads));
        }
        pb.set_message("PyTorch's");
        let got = run_pytorch(python, round, &configs)?;
        for (i, per_sec) in got.into_iter().enumerate() {
            theirs[i].push(per_sec);
        }
        pb.inc(1);
    }
    pb.finish_and_clear();
    let best = |v: &[f64]| v.iter().copied().fold(0.0, f64::max);
    let mut rows = Vec::new();
    for (i, &(mb, threads)) in configs.iter().enumerate() {
        let mut ratios: Vec<f64> = ours[i].iter().zip(&theirs[i]).map(|(o, t)| o / t).collect();
        rows.push(BenchRow {
            what: "ppo update (fused, PyTorch alongside), samples/s".into(),
            minibatch: Some(mb),
            threads,
            per_sec: best(&ours[i]),
            ratio_to_pytorch: None,
            ratio_to_pytorch_alongside: Some(median(&mut ratios)),
            vs_baseline: vec![],
        });
        rows.push(BenchRow {
            what: "ppo update (PyTorch, CleanRL's loop), samples/s".into(),
            minibatch: Some(mb),
            threads,
            per_sec: best(&theirs[i]),
            ratio_to_pytorch: None,
            ratio_to_pytorch_alongside: None,
            vs_baseline: vec![],
        });
    }
    Ok(rows)
}

/// Whether `python` runs and imports what the PyTorch script needs.
fn check_pytorch(python: &Path) -> Result<()> {
    let out = Command::new(python)
        .args(["-c", "import numpy, torch"])
        .stdin(Stdio::null())
        .output()
        .with_context(|| pytorch_help(python))?;
    if !out.status.success() {
        let last = stderr_tail(&out, 1);
        return Err(anyhow!("it cannot import numpy and torch ({last})"))
            .with_context(|| pytorch_help(python));
    }
    Ok(())
}

/// The last `n` lines a child wrote to stderr, joined with ` | ` ("no message" for none).
fn stderr_tail(out: &std::process::Output, n: usize) -> String {
    let err = String::from_utf8_lossy(&out.stderr);
    let lines: Vec<&str> = err.lines().collect();
    match lines.len() {
        0 => "no message".into(),
        len => lines[len.saturating_sub(n)..].join(" | "),
    }
}

fn pytorch_help(python: &Path) -> String {
    format!(
        "running the PyTorch peer with `{}` (give an interpreter that has torch: \
         `--pytorch PATH/TO/python`, after `pip install torch`)",
        python.display()
    )
}

/// Runs a peer benchmark script: `script` fed to `python` on stdin with `args`; every line it
/// prints to stdout, as JSON. A script that fails or prints anything else is an error that
/// says so, in the context `how` gives (which interpreter, and what it needs).
pub(crate) fn run_peer(
    python: &Path,
    script: &str,
    args: &[String],
    how: &dyn Fn() -> String,
) -> Result<Vec<serde_json::Value>> {
    let mut child = Command::new(python)
        .arg("-")
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .with_context(how)?;
    child
        .stdin
        .take()
        .expect("piped stdin")
        .write_all(script.as_bytes())
        .with_context(how)?;
    let out = child.wait_with_output().with_context(how)?;
    if !out.status.success() {
        return Err(anyhow!(
            "the script exited with {}: {}",
            out.status,
            stderr_tail(&out, 3)
        ))
        .with_context(how);
    }
    let read = || format!("reading what `{}` printed", python.display());
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|line| {
            serde_json::from_str(line)
                .with_context(|| format!("the script printed `{line}`, not JSON"))
                .with_context(read)
        })
        .collect()
}

/// One round of the PyTorch script: samples/s for each of `configs`, in order.
fn run_pytorch(python: &Path, round: u32, configs: &[(usize, usize)]) -> Result<Vec<f64>> {
    let list = configs
        .iter()
        .map(|(mb, t)| format!("{mb}x{t}"))
        .collect::<Vec<_>>()
        .join(",");
    let args = [
        "--rounds".to_string(),
        "1".into(),
        "--first-round".into(),
        round.to_string(),
        "--configs".into(),
        list,
    ];
    let lines = run_peer(python, PYTORCH_SCRIPT, &args, &|| pytorch_help(python))?;
    let read = || format!("reading what `{}` printed", python.display());
    let mut figures = Vec::new();
    for v in lines {
        let field = |k: &str| v.get(k).and_then(serde_json::Value::as_f64);
        match (field("minibatch"), field("threads"), field("per_sec")) {
            (Some(mb), Some(t), Some(per_sec)) => {
                figures.push(((mb as usize, t as usize), per_sec))
            }
            _ => {
                return Err(anyhow!(
                    "the PyTorch script printed `{v}`: no minibatch, threads and per_sec"
                ))
                .with_context(read);
            }
        }
    }
    let got: Vec<(usize, usize)> = figures.iter().map(|f| f.0).collect();
    if got != configs {
        return Err(anyhow!(
            "the PyTorch script measured {got:?}, not the settings asked for ({configs:?})"
        ))
        .with_context(read);
    }
    Ok(figures.into_iter().map(|f| f.1).collect())
}

/// The best of `reps` runs of `f`, per call, in nanoseconds. The minimum is the least
/// disturbed by other load on a shared machine.
fn best_ns(reps: u32, iters: u32, mut f: impl FnMut()) -> f64 {
    // Warm up caches and branch predictors.
    for _ in 0..iters / 10 {
        f();
    }
    (0..reps)
        .map(|_| per_call_ns(iters, &mut f))
        .fold(f64::INFINITY, f64::min)
}

/// `iters` calls of `f`, per call, in nanoseconds of wall-clock time.
fn per_call_ns(iters: u32, mut f: impl FnMut()) -> f64 {
    let t = Instant::now();
    for _ in 0..iters {
        f();
    }
    t.elapsed().as_nanos() as f64 / f64::from(iters)
}

/// One timed variant: runs the given number of calls and answers nanoseconds per call.
type Variant<'a> = Box<dyn FnMut(u32) -> Result<f64> + 'a>;

/// What [`interleaved`] measured: each variant's best round, and the median over rounds of
/// its time divided by the first variant's time in the same round.
struct Interleaved {
    best: Vec<f64>,
    median_ratio: Vec<f64>,
}

/// The middle value (the upper one of an even count; NaN for none). Sorts `v`.
pub(crate) fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
}

/// Times all variants in `rounds` interleaved rounds of `iters` calls each, after one
/// untimed warm-up round. Interleaving gives every variant the same machine state (clock
/// frequency, other load, the epoch ticker, which runs while the timed runtime lives); the
/// starting variant rotates from round to round so none always runs first or after the same
/// neighbour. (Timed one after the other, the timed variant alone ran with the ticker's 1 ms
/// wake-ups, which slow any code on this 2-core VM by up to ~0.5–1 µs per call: most of the
/// timed mode's apparent cost then.)
///
/// Two summaries: the best round of each variant, and the median of the per-round ratios to
/// the first variant. The best rounds are the figures of a quiet machine; the paired ratios
/// hold when the machine's speed changes for seconds at a time (seen on this VM: every
/// variant up to 2x slower for a while), where the best rounds of two variants may come from
/// different phases.
fn interleaved(rounds: u32, iters: u32, variants: &mut [Variant<'_>]) -> Result<Interleaved> {
    for v in variants.iter_mut() {
        v(iters)?;
    }
    let k = variants.len();
    let mut best = vec![f64::INFINITY; k];
    let mut ratios = vec![Vec::with_capacity(rounds as usize); k];
    let mut round = vec![0.0; k];
    for r in 0..rounds as usize {
        for j in 0..k {
            let i = (r + j) % k;
            round[i] = variants[i](iters)?;
            best[i] = best[i].min(round[i]);
        }
        for i in 0..k {
            ratios[i].push(round[i] / round[0]);
        }
    }
    let median_ratio = ratios.iter_mut().map(|v| median(v)).collect();
    Ok(Interleaved { best, median_ratio })
}

fn runtime_suite(iters: u32, rounds: u32, json_only: bool) -> Result<()> {
    let acts = act_timings(iters, rounds)?;
    let loads = load_timings(iters)?;
    let report = runtime_report(&acts, &loads, iters, rounds);
    if json_only {
        println!("{}", serde_json::to_string_pretty(&report)?);
        return Ok(());
    }
    print_runtime(&acts, &loads, iters, rounds);
    println!("{}", serde_json::to_string(&report)?);
    Ok(())
}

/// The network every runtime figure uses: 380-64-64-17, tanh, categorical.
fn bench_layout() -> Layout {
    Layout::mlp(
        380,
        &[64, 64],
        Activation::Tanh,
        Head::Categorical { n: 17 },
    )
}

/// Per-call `act` times (best round, ns) of the same MLP natively and in each sandbox mode,
/// with the boundary alone, and the paired medians of each mode's time over native's.
struct ActTimings {
    native: f64,
    /// Trusted, fuel, deterministic, timed: the best round and the paired median ratio.
    modes: [(f64, f64); 4],
    boundary: f64,
    /// Native, fuel and epoch again, each call on the next of 1,024 different observations
    /// (as in play) instead of one repeated: (best round, paired median ratio to native).
    varied: [(f64, f64); 3],
}

/// The sandbox modes in [`ActTimings::modes`]' order, with their report names and lines.
const MODES: [(Mode, &str, &str); 4] = [
    (Mode::Trusted, "trusted", "act, sandbox, no limits"),
    (Mode::Fuel, "fuel", "act, sandbox, fuel"),
    (
        Mode::Deterministic,
        "deterministic",
        "act, fuel + NaN canonicalised",
    ),
    (Mode::Timed, "epoch", "act, sandbox, epoch deadline"),
];

/// Interleaved rounds of native, the four modes and the boundary, `iters` calls each.
fn act_timings(iters: u32, rounds: u32) -> Result<ActTimings> {
    let layout = bench_layout();
    let params = init_params(&layout, 1, 1.0);
    let obs: Vec<f32> = (0..380).map(|i| ((i as f32) * 0.37).sin()).collect();
    // Native: the guest's own forward code compiled for the host, on the same baseline
    // kernels as the guest (training's native network adds AVX2 where the CPU has it: see
    // `patrol bench learn`).
    let mut native = NativeMlp::new(&layout, &params)
        .map_err(|e| anyhow!(e))?
        .baseline();
    let mlp_in = |mode: Mode| -> Result<Instance> {
        let runtime = Runtime::new(RuntimeConfig {
            mode,
            ..RuntimeConfig::default()
        })
        .map_err(|e| anyhow!(e))?;
        let guest = runtime.load_bytes("builtin:mlp", patrol_guests::MLP, Limits::default())?;
        let mut inst = guest.instantiate()?;
        inst.configure("bench", &layout)?;
        inst.set_params(&params)?;
        Ok(inst)
    };
    let mut sandboxed = MODES
        .iter()
        .map(|(mode, _, _)| mlp_in(*mode))
        .collect::<Result<Vec<_>>>()?;
    // The boundary alone: 380 floats in, a point mass out, nothing computed.
    let runtime = Runtime::new(RuntimeConfig::default()).map_err(|e| anyhow!(e))?;
    let constant = runtime.load_bytes(
        "builtin:constant",
        patrol_guests::SCRIPTED_CONSTANT,
        Limits::default(),
    )?;
    let mut c = constant.instantiate()?;
    c.fit(380, &ActionSpace::Discrete { n: 17 })?;
    let obs = &obs;
    // Play's observations differ from step to step; one repeated observation lets the branch
    // predictor learn every branch taken inside the network.
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let many: Vec<Vec<f32>> = (0..1024)
        .map(|_| {
            (0..380)
                .map(|_| rng.sample::<f32, _>(rand_distr::StandardNormal))
                .collect()
        })
        .collect();
    // `n` calls of `inst.act`, each on the next of `all` (in turn from `at`).
    let act_on = |all: &[Vec<f32>], inst: &mut Instance, n: u32, at: &mut usize| -> Result<f64> {
        let mut failed = None;
        let ns = per_call_ns(n, || {
            *at = (*at + 1) % all.len();
            if let Err(e) = inst.act(std::hint::black_box(&all[*at])) {
                failed = Some(e);
            }
        });
        match failed {
            Some(e) => Err(e.into()),
            None => Ok(ns),
        }
    };
    // The same, natively.
    let mut forward_on = |all: &[Vec<f32>], n: u32, at: &mut usize| -> Result<f64> {
        Ok(per_call_ns(n, || {
            *at = (*at + 1) % all.len();
            std::hint::black_box(native.forward(std::hint::black_box(&all[*at])));
        }))
    };
    let act = |inst: &mut Instance, n: u32| act_on(std::slice::from_ref(obs), inst, n, &mut 0);
    let act_varied = |inst: &mut Instance, n: u32, at: &mut usize| act_on(&many, inst, n, at);
    let [trusted, fuel, deterministic, epoch] = &mut sandboxed[..] else {
        unreachable!("four modes")
    };
    let timed = interleaved(
        rounds,
        iters,
        &mut [
            Box::new(|n| forward_on(std::slice::from_ref(obs), n, &mut 0)),
            Box::new(|n| act(trusted, n)),
            Box::new(|n| act(fuel, n)),
            Box::new(|n| act(deterministic, n)),
            Box::new(|n| act(epoch, n)),
            Box::new(|n| {
                Ok(per_call_ns(n, || {
                    let _ = std::hint::black_box(c.act(std::hint::black_box(obs)));
                }))
            }),
        ],
    )?;
    let (mut at_native, mut at_fuel, mut at_epoch) = (0, 0, 0);
    let varied = interleaved(
        rounds,
        iters,
        &mut [
            Box::new(|n| forward_on(&many, n, &mut at_native)),
            Box::new(|n| act_varied(fuel, n, &mut at_fuel)),
            Box::new(|n| act_varied(epoch, n, &mut at_epoch)),
        ],
    )?;
    Ok(ActTimings {
        native: timed.best[0],
        modes: [1, 2, 3, 4].map(|k| (timed.best[k], timed.median_ratio[k])),
        boundary: timed.best[5],
        varied: [0, 1, 2].map(|k| (varied.best[k], varied.median_ratio[k])),
    })
}

/// Instantiating a compiled guest (InstancePre + pooling), compiling the guest, and loading
/// it from the compile cache (digest check, deserialisation, the load's checks), in ns.
struct LoadTimings {
    instantiate: f64,
    from_cache: f64,
    compile: Duration,
}

fn load_timings(iters: u32) -> Result<LoadTimings> {
    let runtime = Runtime::new(RuntimeConfig::default()).map_err(|e| anyhow!(e))?;
    let mlp = runtime.load_bytes("builtin:mlp", patrol_guests::MLP, Limits::default())?;
    let instantiate = best_ns(7, iters, || {
        std::hint::black_box(mlp.instantiate().expect("instantiate"));
    });
    let cache_dir = std::env::temp_dir().join(format!("patrol-bench-cache-{}", std::process::id()));
    let cached = Runtime::new(RuntimeConfig {
        cache_dir: Some(cache_dir.clone()),
        ..RuntimeConfig::default()
    })
    .map_err(|e| anyhow!(e))?;
    let compile = {
        let t = Instant::now();
        cached.load_bytes("builtin:mlp", patrol_guests::MLP, Limits::default())?;
        t.elapsed()
    };
    let from_cache = best_ns(3, 50, || {
        let g = cached
            .load_bytes("builtin:mlp", patrol_guests::MLP, Limits::default())
            .expect("load from the cache");
        assert!(g.from_cache(), "the bench's cache was not used");
        std::hint::black_box(g);
    });
    let _ = std::fs::remove_dir_all(&cache_dir);
    Ok(LoadTimings {
        instantiate,
        from_cache,
        compile,
    })
}

/// The runtime figures as JSON (µs, ratios to native, and the goals).
fn runtime_report(acts: &ActTimings, loads: &LoadTimings, iters: u32, rounds: u32) -> Value {
    let us = |ns: f64| ns / 1000.0;
    let mut report = json!({
        "mlp": "380-64-64-17 tanh, categorical",
        "iters": iters,
        "rounds": rounds,
        "native_forward_us": us(acts.native),
        "boundary_call_380_floats_us": us(acts.boundary),
        "instantiate_us": us(loads.instantiate),
        "load_from_compile_cache_us": us(loads.from_cache),
        "compile_ms": loads.compile.as_secs_f64() * 1000.0,
        "goals": {
            "act_with_limits_vs_native": "<= 1.3",
            "boundary_us": "<= 1.0",
            "instantiate_us": "<= 20",
        },
    });
    for (name, (ns, paired)) in ["native", "fuel", "epoch"].iter().zip(acts.varied) {
        report[format!("varied_obs_{name}_us")] = json!(us(ns));
        report[format!("paired_median_ratio_varied_obs_{name}_vs_native")] = json!(paired);
    }
    for ((_, name, _), (ns, paired)) in MODES.iter().zip(acts.modes) {
        report[format!("act_{name}_us")] = json!(us(ns));
        report[format!("ratio_{name}_vs_native")] = json!(ns / acts.native);
        report[format!("paired_median_ratio_{name}_vs_native")] = json!(paired);
    }
    report
}

fn print_runtime(acts: &ActTimings, loads: &LoadTimings, iters: u32, rounds: u32) {
    let d = |ns: f64| format!("{:>9.2} µs", ns / 1000.0);
    println!(
        "runtime benchmark (best of {rounds} interleaved rounds × {iters} calls; MLP 380-64-64-17;"
    );
    println!(
        "  paired: the median over rounds of the variant's time / native's in the same round)"
    );
    println!("  native forward (same code)     {}", d(acts.native));
    for ((mode, _, line), (ns, paired)) in MODES.iter().zip(acts.modes) {
        let goal = if *mode == Mode::Timed {
            "  (goal ≤ 1.3×)"
        } else {
            ""
        };
        println!(
            "  {line:<31}{}   {:.2}× native, paired {paired:.2}×{goal}",
            d(ns),
            ns / acts.native
        );
    }
    println!("  on 1,024 different observations in turn:");
    let [(native, _), fuel, epoch] = acts.varied;
    println!("  native forward (same code)     {}", d(native));
    for (line, (ns, paired)) in [
        ("act, sandbox, fuel", fuel),
        ("act, sandbox, epoch deadline", epoch),
    ] {
        println!(
            "  {line:<31}{}   {:.2}× native, paired {paired:.2}×",
            d(ns),
            ns / native
        );
    }
    println!(
        "  boundary, 380 floats in        {}   (goal ≤ 1 µs)",
        d(acts.boundary)
    );
    println!(
        "  instantiate compiled guest     {}   (goal ≤ 20 µs)",
        d(loads.instantiate)
    );
    println!("  load from the compile cache    {}", d(loads.from_cache));
    println!(
        "  compile the MLP guest          {:>9.2} ms",
        loads.compile.as_secs_f64() * 1000.0
    );
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use std::os::unix::fs::PermissionsExt;

    /// Held by every test here that writes or runs a program. Writing an executable while
    /// another thread forks lets the child inherit the open file until it execs, and running
    /// the file then fails with "Text file busy" (seen in CI): these tests take turns.
    static SPAWNING: std::sync::Mutex<()> = std::sync::Mutex::new(());

    pub(crate) fn turn() -> std::sync::MutexGuard<'static, ()> {
        SPAWNING.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// A stand-in interpreter: a shell script that drains its stdin (the PyTorch script)
    /// and runs `body`.
    fn fake_python(dir: &Path, name: &str, body: &str) -> PathBuf {
        let path = dir.join(name);
        std::fs::write(&path, format!("#!/bin/sh\ncat > /dev/null\n{body}\n")).unwrap();
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o755)).unwrap();
        path
    }

    const CONFIGS: [(usize, usize); 2] = [(512, 1), (2048, 2)];

    #[test]
    fn the_peer_script_is_read_round_by_round() {
        let _turn = turn();
        let dir = tempfile::tempdir().unwrap();
        // Echoes the round it was given, so the test sees the arguments arrive.
        let py = fake_python(
            dir.path(),
            "py",
            r#"r=$5
echo "{\"minibatch\": 512, \"threads\": 1, \"round\": $r, \"per_sec\": 1000.5}"
echo "{\"minibatch\": 2048, \"threads\": 2, \"round\": $r, \"per_sec\": $((r + 7))}"
echo "{\"torch\": \"fake\"}" >&2"#,
        );
        assert_eq!(run_pytorch(&py, 0, &CONFIGS).unwrap(), vec![1000.5, 7.0]);
        assert_eq!(run_pytorch(&py, 3, &CONFIGS).unwrap(), vec![1000.5, 10.0]);
    }

    #[test]
    fn a_misbehaving_peer_script_is_a_clear_error() {
        let _turn = turn();
        let dir = tempfile::tempdir().unwrap();
        let cases = [
            (
                "echo 'Traceback'; echo 'boom: no torch' >&2; exit 1",
                "exited",
            ),
            ("echo 'samples: 5'", "not JSON"),
            (
                "echo '{\"minibatch\": 512}'",
                "no minibatch, threads and per_sec",
            ),
            (
                r#"echo '{"minibatch": 512, "threads": 1, "per_sec": 1}'"#,
                "not the settings asked for",
            ),
        ];
        for (i, (body, want)) in cases.iter().enumerate() {
            let py = fake_python(dir.path(), &format!("py{i}"), body);
            let err = format!("{:#}", run_pytorch(&py, 0, &CONFIGS).unwrap_err());
            assert!(err.contains(want), "{body}: {err}");
            assert!(err.contains(&py.display().to_string()), "{err}");
            if i == 0 {
                assert!(err.contains("boom: no torch"), "{err}");
                assert!(err.contains("--pytorch PATH/TO/python"), "{err}");
            }
        }
        let err = format!(
            "{:#}",
            run_pytorch(&dir.path().join("none"), 0, &CONFIGS).unwrap_err()
        );
        assert!(err.contains("No such file"), "{err}");
        let py = fake_python(
            dir.path(),
            "noimport",
            "echo 'ModuleNotFoundError: torch' >&2; exit 1",
        );
        let err = format!("{:#}", check_pytorch(&py).unwrap_err());
        assert!(
            err.contains("cannot import numpy and torch (ModuleNotFoundError: torch)"),
            "{err}"
        );
        let py = fake_python(dir.path(), "fine", "true");
        check_pytorch(&py).unwrap();
    }

    /// The embedded script is valid Python and parses its arguments without torch (the
    /// benchmark itself needs torch and runs only by hand).
    #[test]
    fn the_embedded_peer_script_parses_its_arguments() {
        let _turn = turn();
        let run = |args: &[&str]| {
            let mut child = Command::new("python3")
                .arg("-")
                .args(args)
                .stdin(Stdio::piped())
                .stdout(Stdio::piped())
                .stderr(Stdio::piped())
                .spawn()
                .expect("python3 (the CI machine has it)");
            let mut stdin = child.stdin.take().unwrap();
            stdin.write_all(PYTORCH_SCRIPT.as_bytes()).unwrap();
            drop(stdin);
            child.wait_with_output().unwrap()
        };
        let help = run(&["--help"]);
        assert!(help.status.success(), "{help:?}");
        let text = String::from_utf8_lossy(&help.stdout);
        for flag in ["--rounds", "--first-round", "--configs", "--min-time"] {
            assert!(text.contains(flag), "{text}");
        }
        let bad = run(&["--configs", "512"]);
        assert!(!bad.status.success());
        assert!(String::from_utf8_lossy(&bad.stderr).contains("MINIBATCHxTHREADS"));
    }
}
