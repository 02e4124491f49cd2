//! Experiment I: the solvers on the toy games (matching pennies, the six Euclidean games of
//! Table 1, and user-defined toy games), judged exactly by the games' own analysis.
//!
//! Fidelity to the official implementation (Henrygwb/rl_robust_minimax):
//! - a policy is a zero-layer network ([`toy_layout`]): a matrix player's parameters are its
//!   logits; a Euclidean player's are `[mean, log_std]` of a Gaussian whose sample, clipped
//!   into the box by the game, is the action; the critic is one learned scalar;
//! - a Euclidean policy starts at log-std 0 and a mean set by [`ToyStart`]: by default
//!   drawn uniformly from the middle half of the player's box, from the seed (the paper's
//!   "different initial states"); [`ToyStart::Official`] keeps the official code's single
//!   start, mean 3.5 for every seed (④-C's listed NE `(6, 0)` is a local saddle whose
//!   basin that start lies in), clamped into the player's box: the official games evaluate
//!   `f` at the raw sample, ours clip the action into the box (as CleanRL does), so a mean
//!   of 3.5 in ④-S's `[-2, 2]` would see almost only the clipped action 2 and no gradient
//!   at all;
//! - matrix policies start from seeded random logits ([`toy_starts`]), drawn again until the
//!   start is at least 0.15 from the equilibrium in some action, so no run starts at the NE;
//!   they depend only on the game, the seed, the side and k, so every method starts from
//!   the same policies (both [`ToyStart`]s: the official code has no single matrix start);
//! - PPO as [`crate::PpoConfig::patrol_toy`], K = 2; see [`experiment_config`] for the
//!   batch, `l`, `M` and budget each kind of game gets and why.
//!
//! A run has **converged** when its final pair is an ε-NE by exact NashConv (the sum of
//! both players' best-response gains, over the whole box or all actions): ε is 1% of the
//! payoff range (max − min of the matrix) for a matrix game, 0.1% of the range of `f` over
//! the box ([`EuclidGame::f_range`]) for a Euclidean game. Beside it each record keeps the
//! distance to the listed equilibrium and whether the run *reached the listed point*: every
//! action's probability within 0.05 of the equilibrium's (matrix games), or `x` and `y`
//! each within 2% of that player's interval (Euclidean games). The two differ where the
//! listed point is only a local saddle (④-C: its NE on the ±50 box is `(−50, 0)`), and where
//! a run sits near the listed point but is still exploitable.

use anyhow::{Context, Result, anyhow};
use patrol_games::GameSpec;
use patrol_games::toy::{EuclidGame, Strategy, Toy, ToyKind, load_toy};
use patrol_runtime::Layout;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::{Method, Problem, Solution, SolverConfig, solve};
use crate::ppo::PpoConfig;
use crate::seed::derive_seed;

/// Where every Euclidean policy's mean starts under [`ToyStart::Official`] (the official
/// code's initial point), clamped into the player's box.
pub const EUCLID_START: f32 = 3.5;
/// Matrix games: a converged run's NashConv, as a fraction of the payoff range.
pub const MATRIX_NASHCONV: f64 = 0.01;
/// Euclidean games: a converged run's NashConv, as a fraction of the range of `f` over the
/// box.
pub const EUCLID_NASHCONV: f64 = 0.001;

/// Where a Euclidean policy's mean starts (matrix policies start from seeded random logits
/// under both).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ToyStart {
    /// Drawn uniformly from the middle half of the player's box, from the seed, the side
    /// and the pair: every seed starts elsewhere, every method of a seed at the same point.
    #[default]
    Spread,
    /// The official code's mean 3.5 for every seed, clamped into the box.
    Official,
}

impl ToyStart {
    pub fn name(self) -> &'static str {
        match self {
            ToyStart::Spread => "spread",
            ToyStart::Official => "official",
        }
    }

    /// Parses `spread` or `official`.
    pub fn parse(text: &str) -> Result<ToyStart> {
        match text.trim() {
            "spread" => Ok(ToyStart::Spread),
            "official" => Ok(ToyStart::Official),
            other => Err(anyhow!(
                "unknown start `{other}`; starts: spread (the middle half of the box, from the \
                 seed) or official (mean 3.5 for every seed)"
            )),
        }
    }
}
/// Matrix games: the largest `|P - P*|` of a converged policy.
pub const MATRIX_TOLERANCE: f64 = 0.05;
/// Euclidean games: the largest `|x - x*|` of a converged policy, as a fraction of the
/// player's interval.
pub const EUCLID_TOLERANCE: f64 = 0.02;

/// The zero-layer policy of a toy game's side: logits, or `[mean, log_std]`.
pub fn toy_layout(spec: &GameSpec, side: usize) -> Layout {
    let p = &spec.players[side];
    let head = crate::player::head_for(&p.action_space);
    Layout {
        obs_size: p.obs_size as u32,
        layers: Vec::new(),
        head,
        obs_normalization: false,
        obs_clip: 10.0,
    }
}

fn softmax(logits: &[f32]) -> Vec<f64> {
    let m = logits.iter().cloned().fold(f32::NEG_INFINITY, f32::max);
    let e: Vec<f64> = logits.iter().map(|z| f64::from(z - m).exp()).collect();
    let s: f64 = e.iter().sum();
    e.iter().map(|x| x / s).collect()
}

/// The starting parameters of `pairs` policies per side (see the module docs).
pub fn toy_starts(
    toy: &Toy,
    pairs: usize,
    seed: u64,
    start: ToyStart,
) -> Result<[Vec<Vec<f32>>; 2]> {
    let nash = toy.nash().ok();
    let mut out: [Vec<Vec<f32>>; 2] = [Vec::new(), Vec::new()];
    for (side, starts) in out.iter_mut().enumerate() {
        for k in 0..pairs.max(1) {
            let p = match toy {
                Toy::Euclid(g) => {
                    let [lo, hi] = if side == 0 {
                        g.x_bounds()
                    } else {
                        g.y_bounds()
                    };
                    let mean = match start {
                        ToyStart::Official => f64::from(EUCLID_START).clamp(lo, hi),
                        ToyStart::Spread => {
                            let mut rng = ChaCha8Rng::seed_from_u64(derive_seed(
                                seed,
                                0x5350_5244_0000 | ((side as u64) << 8) | k as u64,
                            ));
                            let quarter = (hi - lo) / 4.0;
                            lo + quarter + rng.random::<f64>() * 2.0 * quarter
                        }
                    };
                    vec![mean as f32, 0.0]
                }
                Toy::Matrix(g) => {
                    let n = g.action_names(side).len();
                    let star = match nash.as_ref().map(|r| &r.strategies[side]) {
                        Some(Strategy::Mixed(v)) => v.clone(),
                        _ => vec![1.0 / n as f64; n],
                    };
                    let mut rng = ChaCha8Rng::seed_from_u64(derive_seed(
                        seed,
                        0x5354_4152_0000 | ((side as u64) << 8) | k as u64,
                    ));
                    let mut logits = vec![0.0f32; n];
                    for _ in 0..1000 {
                        logits = (0..n).map(|_| rng.random_range(-1.5f32..1.5)).collect();
                        let p = softmax(&logits);
                        let far = p
                            .iter()
                            .zip(&star)
                            .map(|(a, b)| (a - b).abs())
                            .fold(0.0, f64::max);
                        if far >= 0.15 {
                            break;
                        }
                    }
                    logits
                }
            };
            starts.push(p);
        }
    }
    Ok(out)
}

/// The strategy a toy policy of `layout` plays at the game's constant observation: the
/// softmax of its logits, or its mean clipped into the box (the action it plays once its
/// standard deviation has shrunk).
pub fn strategy(toy: &Toy, layout: &Layout, side: usize, params: &[f32]) -> Strategy {
    let out = match crate::native::NativeMlp::new(layout, params) {
        Ok(mut mlp) => mlp.forward(&vec![0.0; layout.obs_size as usize]).to_vec(),
        Err(_) => params.to_vec(),
    };
    match toy {
        Toy::Matrix(_) => Strategy::Mixed(softmax(&out)),
        Toy::Euclid(g) => {
            let b = if side == 0 {
                g.x_bounds()
            } else {
                g.y_bounds()
            };
            Strategy::Point(f64::from(out[0]).clamp(b[0], b[1]))
        }
    }
}

/// The settings of Experiment I for one kind of toy game; every method runs with them.
///
/// Both start from the official PPO settings (lr 3e-4, 4 epochs x 4 minibatches, no entropy
/// bonus, clip 0.2, Adam eps 1e-5, K = 2); what differs is what each kind of game asks of
/// training:
///
/// - **Euclidean games** need distance: a mean travels from 3.5 to a listed NE up to 7.5
///   away (②-C, ③-C) against a clean gradient. 8 games x 64 steps (512 per batch instead of
///   8 x 1024): Adam moves a parameter by about `lr` per minibatch step whatever the batch,
///   so the distance per iteration is the same, and a one-step game's gradient is clean
///   enough at 128 samples per minibatch. I = 1,000 iterations of l = 2 let a mean travel
///   ~16 · 3e-4 per PPO iteration, 19 in all. M = 4,096 episodes per value estimate, half
///   the official 8,192: ④-S, where player 2 is indifferent at x = 0, needs more than 2,048
///   (with one table per iteration seed 0 ended 0.080 from the NE, its tolerance 0.08;
///   0.073 at 4,096 and 0.072 at 8,192), and self-play-VA, which compares five candidates per
///   side per round with the same M, would take twice as long at 8,192.
/// - **Matrix games** need precision: near the NE every policy's gradient is a small signal
///   in the noise of ±1 payoffs, and with K = 2 one side's pair can straddle the equilibrium
///   (P = 0.2 and 0.8) while the other side's pair sits at it; the straddling pair is pulled
///   inwards only by the other pair's small spread (see the README's Experiment I). The
///   official batch (8 x 1024), `inneriter` (l = 5) and M = 8,192 keep that signal above the
///   noise, and the learning rate anneals to 0 over the run so that the pairs do not cycle
///   around the NE once they meet. I = 500.
pub fn experiment_config(kind: ToyKind) -> SolverConfig {
    match kind {
        ToyKind::Euclidean => SolverConfig {
            iterations: 1000,
            eval_episodes: 4096,
            ppo: PpoConfig {
                envs: 8,
                steps_per_env: 64,
                threads: None,
                ..PpoConfig::patrol_toy()
            },
            ..SolverConfig::default()
        },
        ToyKind::Matrix => SolverConfig {
            iterations: 500,
            inner_iterations: 5,
            eval_episodes: 8192,
            ppo: PpoConfig {
                anneal_lr: true,
                threads: None,
                ..PpoConfig::patrol_toy()
            },
            ..SolverConfig::default()
        },
    }
}

/// One run of Experiment I.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ToyRecord {
    /// The game's registry description.
    pub game: String,
    /// Its human name (②-S, a file's name...).
    pub title: String,
    pub kind: ToyKind,
    pub method: Method,
    pub seed: u64,
    /// The final policy of each player: a probability vector, or the mean action.
    pub policies: [Strategy; 2],
    /// Two-action matrix games: each player's probability of its first action (P(H)).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub p_first: Option<[f64; 2]>,
    /// The listed (Euclidean) or linear-programming (matrix) equilibrium.
    pub nash: [Strategy; 2],
    /// Each player's distance to it: `max |P - P*|` over actions, or `|x - x*|`.
    pub distance: [f64; 2],
    /// The distance each player must be within to count as having reached the listed point.
    pub tolerance: [f64; 2],
    /// Whether both players ended within `tolerance` of the listed equilibrium.
    pub at_listed: bool,
    /// Whether the listed equilibrium is only a local saddle (④-C).
    #[serde(default)]
    pub listed_local: bool,
    /// Whether the final pair is an ε-NE: `exploitability <= nash_conv_tolerance`.
    pub converged: bool,
    /// The exact NashConv of the final pair (the sum of both best-response gains).
    pub exploitability: f64,
    /// ε: 1% of the payoff range (matrix games), 0.1% of the range of `f` over the box
    /// (Euclidean games).
    pub nash_conv_tolerance: f64,
    /// Where the Euclidean policies started.
    pub start: ToyStart,
    /// Optimiser steps each side took ([`Solution::optimizer_steps`]).
    #[serde(default)]
    pub optimizer_steps: u64,
    pub samples: u64,
    pub train_samples: u64,
    pub eval_samples: u64,
    pub seconds: f64,
}

/// Each player's distance to the equilibrium and its tolerance.
pub fn distance_to_nash(
    toy: &Toy,
    s: &[Strategy; 2],
    nash: &[Strategy; 2],
) -> ([f64; 2], [f64; 2]) {
    let mut d = [0.0; 2];
    let mut tol = [0.0; 2];
    for side in 0..2 {
        match (&s[side], &nash[side]) {
            (Strategy::Mixed(p), Strategy::Mixed(q)) => {
                d[side] = p
                    .iter()
                    .zip(q)
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0, f64::max);
                tol[side] = MATRIX_TOLERANCE;
            }
            (Strategy::Point(x), Strategy::Point(y)) => {
                d[side] = (x - y).abs();
                let b = match toy {
                    Toy::Euclid(g) if side == 0 => g.x_bounds(),
                    Toy::Euclid(g) => g.y_bounds(),
                    Toy::Matrix(_) => [0.0, 1.0],
                };
                tol[side] = EUCLID_TOLERANCE * (b[1] - b[0]);
            }
            _ => d[side] = f64::INFINITY,
        }
    }
    (d, tol)
}

/// The NashConv a converged run of `toy` stays within (see the module docs).
pub fn nash_conv_tolerance(toy: &Toy) -> f64 {
    match toy {
        Toy::Matrix(g) => {
            let all = g.payoff().iter().flatten();
            let hi = all.clone().cloned().fold(f64::NEG_INFINITY, f64::max);
            let lo = all.cloned().fold(f64::INFINITY, f64::min);
            MATRIX_NASHCONV * (hi - lo)
        }
        Toy::Euclid(g) => euclid_nash_conv_tolerance(g),
    }
}

fn euclid_nash_conv_tolerance(g: &EuclidGame) -> f64 {
    let [lo, hi] = g.f_range();
    EUCLID_NASHCONV * (hi - lo)
}

/// Runs `method` on the toy game `game` (a registry description) with `seed`, on the
/// current rayon pool.
pub fn run_toy(
    game: &str,
    method: Method,
    seed: u64,
    start: ToyStart,
    cfg: &SolverConfig,
    progress: &mut super::Progress,
) -> Result<(ToyRecord, Solution)> {
    let toy = load_toy(game)?;
    let nash_report = toy
        .nash()
        .with_context(|| format!("`{game}` has no listed equilibrium to compare with"))?;
    let g = toy.clone().into_game();
    let spec = g.spec().clone();
    let problem = Problem {
        game: g.as_ref(),
        layouts: [toy_layout(&spec, 0), toy_layout(&spec, 1)],
        starts: toy_starts(&toy, cfg.pairs, seed, start)?,
        workers: None,
        anchors: &[],
    };
    let sol = solve(method, &problem, cfg, seed, progress)?;
    let policies = [
        strategy(&toy, &problem.layouts[0], 0, &sol.policies[0]),
        strategy(&toy, &problem.layouts[1], 1, &sol.policies[1]),
    ];
    let nash = nash_report.strategies.clone();
    let (distance, tolerance) = distance_to_nash(&toy, &policies, &nash);
    let exploitability = toy
        .exploitability(&policies[0], &policies[1])
        .map_err(|e| anyhow!("{e}"))?
        .nash_conv;
    let nash_conv_tolerance = nash_conv_tolerance(&toy);
    let p_first = match &policies {
        [Strategy::Mixed(p), Strategy::Mixed(q)] if p.len() == 2 && q.len() == 2 => {
            Some([p[0], q[0]])
        }
        _ => None,
    };
    let record = ToyRecord {
        game: game.to_string(),
        title: toy.title().to_string(),
        kind: toy.kind(),
        method,
        seed,
        policies,
        p_first,
        nash,
        distance,
        tolerance,
        at_listed: distance[0] <= tolerance[0] && distance[1] <= tolerance[1],
        listed_local: toy.as_euclid().is_some_and(EuclidGame::is_local_nash),
        converged: exploitability <= nash_conv_tolerance,
        exploitability,
        nash_conv_tolerance,
        start,
        optimizer_steps: sol.optimizer_steps,
        samples: sol.samples,
        train_samples: sol.train_samples,
        eval_samples: sol.eval_samples,
        seconds: sol.seconds,
    };
    Ok((record, sol))
}

/// One run of an experiment.
#[derive(Clone, Debug)]
pub struct ToyRun {
    /// A registry description.
    pub game: String,
    pub method: Method,
    pub seed: u64,
    pub start: ToyStart,
    pub config: SolverConfig,
}

/// Runs every [`ToyRun`] on `threads` workers, one run per worker at a time, each
/// run single-threaded (no nested parallelism); `done` sees each record as it finishes.
/// Records come back in the order of `runs`.
pub fn experiment(
    runs: &[ToyRun],
    threads: usize,
    done: &(dyn Fn(&ToyRecord) + Sync),
) -> Result<Vec<ToyRecord>> {
    // `threads` plain workers pull runs from a counter; each runs them on its own one-thread
    // rayon pool (a rayon-parallel outer loop would let a waiting worker start more runs).
    let next = std::sync::atomic::AtomicUsize::new(0);
    let slots: Vec<std::sync::Mutex<Option<Result<ToyRecord>>>> =
        runs.iter().map(|_| std::sync::Mutex::new(None)).collect();
    std::thread::scope(|scope| {
        for _ in 0..threads.clamp(1, runs.len().max(1)) {
            scope.spawn(|| {
                let one = match rayon::ThreadPoolBuilder::new().num_threads(1).build() {
                    Ok(p) => p,
                    Err(e) => {
                        let i = next.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
                        if let Some(slot) = slots.get(i) {
                            *slot.lock().expect("no panics") =
                                Some(Err(anyhow!("cannot start a worker thread: {e}")));
                        }
                        return;
                    }
                };
                loop {
                    let i = next.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
                    let Some(ToyRun {
                        game,
                        method,
                        seed,
                        start,
                        config: cfg,
                    }) = runs.get(i)
                    else {
                        break;
                    };
                    let result = one
                        .install(|| run_toy(game, *method, *seed, *start, cfg, &mut |_, _| {}))
                        .map(|(rec, _)| rec)
                        .with_context(|| format!("{method} on `{game}` with seed {seed}"));
                    if let Ok(rec) = &result {
                        done(rec);
                    }
                    *slots[i].lock().expect("no panics") = Some(result);
                }
            });
        }
    });
    slots
        .into_iter()
        .map(|s| {
            s.into_inner()
                .expect("no panics")
                .unwrap_or_else(|| Err(anyhow!("a run was not started")))
        })
        .collect()
}

fn fmt_strategy(s: &Strategy) -> String {
    match s {
        Strategy::Point(x) => format!("{x:.3}"),
        Strategy::Mixed(p) if p.len() == 2 => format!("{:.3}", p[0]),
        Strategy::Mixed(p) => format!(
            "[{}]",
            p.iter()
                .map(|x| format!("{x:.2}"))
                .collect::<Vec<_>>()
                .join(", ")
        ),
    }
}

/// A column of the reports: a game under one start.
struct Column {
    game: String,
    start: ToyStart,
    /// Its title, with the start when it is not the default.
    title: String,
}

impl Column {
    fn holds(&self, r: &ToyRecord) -> bool {
        r.game == self.game && r.start == self.start
    }
}

/// Games (under each start) in the order they first appear.
fn games_of(records: &[ToyRecord]) -> Vec<Column> {
    let mut out: Vec<Column> = Vec::new();
    for r in records {
        if !out.iter().any(|c| c.holds(r)) {
            let title = match r.start {
                ToyStart::Spread => r.title.clone(),
                ToyStart::Official => format!("{}, start {EUCLID_START}", r.title),
            };
            out.push(Column {
                game: r.game.clone(),
                start: r.start,
                title,
            });
        }
    }
    out
}

fn methods_of(records: &[ToyRecord]) -> Vec<Method> {
    let mut out: Vec<Method> = Vec::new();
    for r in records {
        if !out.contains(&r.method) {
            out.push(r.method);
        }
    }
    out
}

/// A Markdown report: runs at the NE per method and game, then every run.
pub fn markdown(records: &[ToyRecord]) -> String {
    let games = games_of(records);
    let methods = methods_of(records);
    let mut s = String::from("# Experiment I: toy games\n\n");
    let header = |s: &mut String, listed: bool| {
        s.push_str("| method |");
        for c in &games {
            let local = listed && records.iter().any(|r| c.holds(r) && r.listed_local);
            let note = if local { ", a local saddle" } else { "" };
            s.push_str(&format!(" {} (`{}`{note}) |", c.title, c.game));
        }
        s.push_str("\n|---|");
        s.push_str(&"---|".repeat(games.len()));
        s.push('\n');
    };
    let cells = |s: &mut String, cell: &dyn Fn(&[&ToyRecord]) -> String| {
        for m in &methods {
            s.push_str(&format!("| {m} |"));
            for c in &games {
                let rs: Vec<&ToyRecord> = records
                    .iter()
                    .filter(|r| r.method == *m && c.holds(r))
                    .collect();
                s.push_str(&format!(" {} |", cell(&rs)));
            }
            s.push('\n');
        }
    };
    s.push_str(
        "## At the NE\n\nRuns whose final pair is an ε-NE by exact NashConv (ε = 1% of the \
         payoff range for a matrix game, 0.1% of the range of f over the box for a Euclidean \
         one), and the mean NashConv.\n\n",
    );
    header(&mut s, false);
    cells(&mut s, &|rs| {
        let ok = rs.iter().filter(|r| r.converged).count();
        let conv = rs.iter().map(|r| r.exploitability).sum::<f64>() / rs.len().max(1) as f64;
        format!("{ok}/{} (NashConv {conv:.3})", rs.len())
    });
    s.push_str(
        "\n## At the listed point\n\nRuns that ended within tolerance of the listed \
         equilibrium (matrix: |P − P*| ≤ 0.05 for every action of both players; Euclidean: \
         |x − x*| and |y − y*| each within 2% of the player's interval), and the mean largest \
         distance. Where the listed point is only a local saddle this counts runs that \
         reached it, not runs at the NE.\n\n",
    );
    header(&mut s, true);
    cells(&mut s, &|rs| {
        let ok = rs.iter().filter(|r| r.at_listed).count();
        let d = rs
            .iter()
            .map(|r| r.distance[0].max(r.distance[1]))
            .sum::<f64>()
            / rs.len().max(1) as f64;
        format!("{ok}/{} (distance {d:.3})", rs.len())
    });
    s.push_str(
        "\n## Every run\n\nPolicies: P(first action) for 2-action matrix games, the \
         probability vector for larger ones, the mean action for Euclidean games. ε-NE: \
         NashConv ≤ ε; listed: within tolerance of the listed point. Optimiser steps are each \
         side's (A2C takes one per batch, PPO `update_epochs · num_minibatches`).\n\n\
         | game | start | method | seed | player 1 | player 2 | listed point | distance | \
         listed | NashConv | ε | ε-NE | samples | optimiser steps | seconds |\n\
         |---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in records {
        s.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} | ({}, {}) | ({:.3}, {:.3}) | {} | {:.4} | {:.4} | \
             {} | {} | {} | {:.1} |\n",
            r.title,
            r.start.name(),
            r.method,
            r.seed,
            fmt_strategy(&r.policies[0]),
            fmt_strategy(&r.policies[1]),
            fmt_strategy(&r.nash[0]),
            fmt_strategy(&r.nash[1]),
            r.distance[0],
            r.distance[1],
            if r.at_listed { "yes" } else { "no" },
            r.exploitability,
            r.nash_conv_tolerance,
            if r.converged { "yes" } else { "no" },
            r.samples,
            r.optimizer_steps,
            r.seconds
        ));
    }
    s
}

/// A scalar view of a strategy for plotting: P(first action), or the point.
fn coordinate(s: &Strategy) -> f64 {
    match s {
        Strategy::Point(x) => *x,
        Strategy::Mixed(p) => p.first().copied().unwrap_or(0.0),
    }
}

const COLORS: [&str; 8] = [
    "#d62728", "#1f77b4", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf",
];

/// An SVG figure in the spirit of the paper's Fig. 2: one panel per game, player 1's final
/// policy on the horizontal axis and player 2's on the vertical (P(first action) for matrix
/// games, x and y for Euclidean games), one dot per run coloured by method, the NE as a
/// black cross and the convergence tolerance as a dashed box around it. Euclidean panels are
/// zoomed around the NE to fit every run.
pub fn svg(records: &[ToyRecord]) -> String {
    let games = games_of(records);
    let methods = methods_of(records);
    let (pw, ph, pad) = (220.0f64, 220.0f64, 40.0f64);
    let cols = games.len().clamp(1, 4);
    let rows = games.len().div_ceil(cols).max(1);
    let legend_h = 24.0 * methods.len() as f64 + 20.0;
    let width = cols as f64 * (pw + 2.0 * pad);
    let height = rows as f64 * (ph + 2.0 * pad) + legend_h;
    let mut s = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{width}\" height=\"{height}\" \
         font-family=\"sans-serif\" font-size=\"11\">\n<rect width=\"100%\" height=\"100%\" \
         fill=\"white\"/>\n"
    );
    for (gi, column) in games.iter().enumerate() {
        let title = &column.title;
        let rs: Vec<&ToyRecord> = records.iter().filter(|r| column.holds(r)).collect();
        let Some(first) = rs.first() else { continue };
        let ne = [coordinate(&first.nash[0]), coordinate(&first.nash[1])];
        let (x0, y0) = (
            (gi % cols) as f64 * (pw + 2.0 * pad) + pad,
            (gi / cols) as f64 * (ph + 2.0 * pad) + pad,
        );
        // Axis ranges: [0, 1] for matrix games; around the NE for Euclidean ones.
        let mut range = [[0.0, 1.0], [0.0, 1.0]];
        if first.kind == ToyKind::Euclidean {
            for (side, r) in range.iter_mut().enumerate() {
                let mut half = 4.0 * first.tolerance[side];
                for rec in &rs {
                    half = half.max(1.1 * (coordinate(&rec.policies[side]) - ne[side]).abs());
                }
                *r = [ne[side] - half, ne[side] + half];
            }
        }
        let px = |v: f64| x0 + (v - range[0][0]) / (range[0][1] - range[0][0]) * pw;
        let py = |v: f64| y0 + ph - (v - range[1][0]) / (range[1][1] - range[1][0]) * ph;
        s.push_str(&format!(
            "<rect x=\"{x0}\" y=\"{y0}\" width=\"{pw}\" height=\"{ph}\" fill=\"none\" \
             stroke=\"#444\"/>\n<text x=\"{}\" y=\"{}\" text-anchor=\"middle\" \
             font-size=\"13\">{}</text>\n",
            x0 + pw / 2.0,
            y0 - 8.0,
            xml_escape(title)
        ));
        let (xl, yl) = if first.kind == ToyKind::Euclidean {
            ("x (player 1)", "y (player 2)")
        } else {
            ("P1: P(first action)", "P2: P(first action)")
        };
        s.push_str(&format!(
            "<text x=\"{}\" y=\"{}\" text-anchor=\"middle\">{xl}</text>\n<text x=\"{}\" \
             y=\"{}\" text-anchor=\"middle\" transform=\"rotate(-90 {} {})\">{yl}</text>\n",
            x0 + pw / 2.0,
            y0 + ph + 28.0,
            x0 - 26.0,
            y0 + ph / 2.0,
            x0 - 26.0,
            y0 + ph / 2.0
        ));
        for (v, anchor) in [(range[0][0], "start"), (range[0][1], "end")] {
            s.push_str(&format!(
                "<text x=\"{}\" y=\"{}\" text-anchor=\"{anchor}\" fill=\"#666\">{v:.2}</text>\n",
                px(v),
                y0 + ph + 13.0
            ));
        }
        for v in [range[1][0], range[1][1]] {
            s.push_str(&format!(
                "<text x=\"{}\" y=\"{}\" text-anchor=\"end\" fill=\"#666\">{v:.2}</text>\n",
                x0 - 3.0,
                py(v) + 4.0
            ));
        }
        let (tx, ty) = (first.tolerance[0], first.tolerance[1]);
        s.push_str(&format!(
            "<rect x=\"{}\" y=\"{}\" width=\"{}\" height=\"{}\" fill=\"none\" stroke=\"#999\" \
             stroke-dasharray=\"3,3\"/>\n",
            px(ne[0] - tx),
            py(ne[1] + ty),
            px(ne[0] + tx) - px(ne[0] - tx),
            py(ne[1] - ty) - py(ne[1] + ty)
        ));
        for rec in &rs {
            let mi = methods.iter().position(|m| *m == rec.method).unwrap_or(0);
            let (cx, cy) = (
                px(coordinate(&rec.policies[0])),
                py(coordinate(&rec.policies[1])),
            );
            s.push_str(&format!(
                "<circle cx=\"{cx:.2}\" cy=\"{cy:.2}\" r=\"4\" fill=\"{}\" fill-opacity=\"0.7\">\
                 <title>{} seed {}</title></circle>\n",
                COLORS[mi % COLORS.len()],
                rec.method,
                rec.seed
            ));
        }
        let (nx, ny) = (px(ne[0]), py(ne[1]));
        s.push_str(&format!(
            "<path d=\"M{} {} L{} {} M{} {} L{} {}\" stroke=\"black\" stroke-width=\"2\"/>\n",
            nx - 6.0,
            ny - 6.0,
            nx + 6.0,
            ny + 6.0,
            nx - 6.0,
            ny + 6.0,
            nx + 6.0,
            ny - 6.0
        ));
    }
    let ly = rows as f64 * (ph + 2.0 * pad) + 10.0;
    for (mi, m) in methods.iter().enumerate() {
        let y = ly + 24.0 * mi as f64;
        s.push_str(&format!(
            "<circle cx=\"{}\" cy=\"{}\" r=\"5\" fill=\"{}\"/><text x=\"{}\" y=\"{}\">{m}</text>\n",
            pad + 6.0,
            y + 6.0,
            COLORS[mi % COLORS.len()],
            pad + 18.0,
            y + 10.0
        ));
    }
    s.push_str(&format!(
        "<text x=\"{}\" y=\"{}\">× the NE; dashed: the convergence tolerance</text>\n</svg>\n",
        pad + 200.0,
        ly + 10.0
    ));
    s
}

fn xml_escape(t: &str) -> String {
    t.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::solvers::baselines::MixturePlayer;
    use crate::solvers::{IterationLog, Populations};
    use std::sync::Arc;

    /// A small, fast configuration for tests: batch 256, a larger learning rate.
    fn quick(iterations: usize, lr: f64) -> SolverConfig {
        SolverConfig {
            iterations,
            eval_episodes: 400,
            ppo: PpoConfig {
                envs: 4,
                steps_per_env: 64,
                learning_rate: lr,
                threads: Some(1),
                ..PpoConfig::patrol_toy()
            },
            ..SolverConfig::default()
        }
    }

    #[test]
    fn patrol_converges_on_euclid_2s() {
        let (rec, sol) = run_toy(
            "euclid-2s",
            Method::Patrol,
            1,
            ToyStart::Official,
            &quick(150, 1e-3),
            &mut |_, _| {},
        )
        .unwrap();
        assert!(rec.converged, "{rec:?}");
        assert!(rec.exploitability < 0.01, "{rec:?}");
        // The log records the estimated maximin/minimax and their gap every iteration.
        assert_eq!(sol.log.len(), 151);
        let first = sol.log[0].gap.unwrap();
        let last = sol.log[150].gap.unwrap();
        assert!(last <= first, "gap {first} -> {last}");
        assert_eq!(sol.train_samples, 150 * 2 * 2 * 2 * 256);
        // The table's share of the time is measured apart.
        assert!(
            sol.eval_seconds > 0.0 && sol.eval_seconds < sol.seconds,
            "{sol:?}"
        );
    }

    #[test]
    fn patrol_converges_on_matching_pennies() {
        // Seed 3 starts with player 2's pair straddling the NE (P(H) = 0.23 and 0.90), the
        // start that stalls PATROL at small batches. A smaller version of the matrix-game
        // setting of Experiment I (batch 2,048 instead of 8,192, M = 2,048, l = 5, I = 150,
        // a larger learning rate annealed to 0 over the run).
        let cfg = SolverConfig {
            iterations: 150,
            inner_iterations: 5,
            eval_episodes: 2048,
            ppo: PpoConfig {
                envs: 8,
                steps_per_env: 256,
                learning_rate: 1e-3,
                anneal_lr: true,
                threads: Some(1),
                ..PpoConfig::patrol_toy()
            },
            ..SolverConfig::default()
        };
        let mut starts: Populations = [Vec::new(), Vec::new()];
        let (rec, sol) = run_toy(
            "matching-pennies",
            Method::Patrol,
            3,
            ToyStart::Official,
            &cfg,
            &mut |log: &IterationLog, pops: &Populations| {
                if log.iteration == 0 {
                    starts = pops.clone();
                }
            },
        )
        .unwrap();
        let toy = load_toy("matching-pennies").unwrap();
        let layout = toy_layout(toy.spec(), 1);
        let heads: Vec<f64> = starts[1]
            .iter()
            .map(|p| match strategy(&toy, &layout, 1, p) {
                Strategy::Mixed(v) => v[0],
                other => panic!("{other:?}"),
            })
            .collect();
        assert!(
            heads.iter().any(|&h| h < 0.4) && heads.iter().any(|&h| h > 0.6),
            "{heads:?}"
        );
        assert!(rec.converged, "{rec:?}");
        // Annealed over each learner's own run: I · l PPO iterations.
        assert_eq!(sol.train_samples, 150 * 2 * 2 * 5 * 2048);
    }

    /// A user-defined toy game written to a file, as `patrol experiment toy --game-file`
    /// passes it.
    fn user_game(name: &str, text: &str) -> String {
        let dir = std::env::temp_dir().join(format!("patrol-toy-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join(name);
        std::fs::write(&path, text).unwrap();
        format!("toy(file=\"{}\")", path.display())
    }

    #[test]
    fn patrol_converges_on_a_matrix_game_from_a_file() {
        // Not in the paper: column 2 strictly dominates for player 2 (who minimises), row 1
        // is player 1's strict best response to it, so (row 1, column 2) is the unique NE.
        let game = user_game(
            "dominance.json",
            r#"{ "kind": "matrix", "name": "dominance", "payoff": [[2, 1, 3], [0, -1, 4]] }"#,
        );
        for seed in [0, 1] {
            let (rec, _) = run_toy(
                &game,
                Method::Patrol,
                seed,
                ToyStart::Official,
                &quick(60, 1e-3),
                &mut |_, _| {},
            )
            .unwrap();
            assert_eq!(
                rec.nash,
                [
                    Strategy::Mixed(vec![1.0, 0.0]),
                    Strategy::Mixed(vec![0.0, 1.0, 0.0])
                ],
                "{rec:?}"
            );
            // At this small budget the pair reaches the pure NE's neighbourhood (every
            // probability within 0.05), not yet an ε-NE at 1% of the payoff range: a
            // softmax policy's gradient shrinks with p(1 - p) as it nears a pure strategy.
            assert!(rec.at_listed && rec.exploitability < 0.25, "{rec:?}");
        }
    }

    #[test]
    fn patrol_converges_on_a_euclidean_expression_not_in_the_paper() {
        // Convex in x, concave in y, with a coupling term: the first-order conditions
        // 2(x - 1) + y/2 = 0 and -2(y + 0.5) + x/2 = 0 give the unique NE (18/17, -4/17).
        // Both players start at the clamped 3.5, i.e. on the box's edge at 2.
        let game = user_game(
            "saddle.toml",
            "kind = \"euclidean\"\nf = \"(x-1)^2 - (y+0.5)^2 + 0.5*x*y\"\nx = [-2, 2]\ny = [-2, 2]\nnash = [1.0588235, -0.2352941]\n",
        );
        for seed in [0, 1] {
            let (rec, _) = run_toy(
                &game,
                Method::Patrol,
                seed,
                ToyStart::Official,
                &quick(150, 1e-3),
                &mut |_, _| {},
            )
            .unwrap();
            assert!(rec.converged, "{rec:?}");
        }
    }

    #[test]
    fn matrix_starts_are_seeded_off_the_equilibrium_and_shared_by_methods() {
        let toy = load_toy("matching-pennies").unwrap();
        let a = toy_starts(&toy, 2, 7, ToyStart::Official).unwrap();
        assert_eq!(a, toy_starts(&toy, 2, 7, ToyStart::Official).unwrap());
        assert_ne!(a, toy_starts(&toy, 2, 8, ToyStart::Official).unwrap());
        for side in &a {
            for p in side {
                let s = softmax(p);
                assert!((s[0] - 0.5).abs() >= 0.15, "{s:?}");
            }
        }
        let e = load_toy("euclid-4c").unwrap();
        assert_eq!(
            toy_starts(&e, 2, 3, ToyStart::Official).unwrap()[1][1],
            vec![3.5, 0.0]
        );
        // ④-S plays in [-2, 2]: the official 3.5 is clamped to the box's edge.
        let s = load_toy("euclid-4s").unwrap();
        assert_eq!(
            toy_starts(&s, 2, 3, ToyStart::Official).unwrap()[0][0],
            vec![2.0, 0.0]
        );
    }

    #[test]
    fn spread_starts_lie_in_the_middle_half_and_differ_by_seed_only() {
        let e = load_toy("euclid-4c").unwrap();
        let means = |seed| -> Vec<f32> {
            toy_starts(&e, 2, seed, ToyStart::Spread)
                .unwrap()
                .iter()
                .flatten()
                .map(|p| {
                    assert_eq!(p[1], 0.0, "log-std starts at 0");
                    p[0]
                })
                .collect()
        };
        let mut all = Vec::new();
        for seed in 0..8 {
            let m = means(seed);
            // Every method of a seed starts from the same point.
            assert_eq!(m, means(seed));
            // ±50 box: the middle half is [-25, 25].
            assert!(m.iter().all(|x| (-25.0..=25.0).contains(x)), "{m:?}");
            all.extend(m);
        }
        all.sort_by(f32::total_cmp);
        all.dedup();
        assert_eq!(all.len(), 32, "every seed, side and pair starts elsewhere");
        assert!(all[0] < -10.0 && all[31] > 10.0, "{all:?}");
        assert_eq!(ToyStart::parse("official").unwrap(), ToyStart::Official);
        assert!(
            ToyStart::parse("3.5")
                .unwrap_err()
                .to_string()
                .contains("spread")
        );
    }

    #[test]
    fn convergence_is_scored_by_nash_conv_apart_from_the_listed_point() {
        let pennies = load_toy("matching-pennies").unwrap();
        assert!((nash_conv_tolerance(&pennies) - 0.02).abs() < 1e-12);
        // ④-C: the range of f = x^3 - 9x^2 - 2y^2x^2 over the ±50 box is
        // [f(-50, ±50), f(50, 0)] = [-12647500, 102500].
        let e = load_toy("euclid-4c").unwrap();
        let tol = nash_conv_tolerance(&e);
        assert!(
            (tol - 0.001 * (102_500.0 + 12_647_500.0)).abs() < 1.0,
            "{tol}"
        );
        let nash_conv = |x: f64, y: f64| {
            e.exploitability(&Strategy::Point(x), &Strategy::Point(y))
                .unwrap()
                .nash_conv
        };
        // The listed local saddle (6, 0) is far from an ε-NE; (-50, 0) is the NE.
        assert!(nash_conv(6.0, 0.0) > 1e5 && nash_conv(-50.0, 0.0) < 1e-6);
    }

    #[test]
    fn a_run_resumed_from_any_iteration_equals_the_uninterrupted_run() {
        use crate::solvers::{Checkpoints, solve_resumable};
        let toy = load_toy("euclid-3s").unwrap();
        let g = toy.clone().into_game();
        let spec = g.spec().clone();
        let cfg = SolverConfig {
            pairs: 2,
            inner_iterations: 1,
            adversarial_phase: 1,
            va_snapshot_every: 1,
            ..quick(3, 1e-3)
        };
        let problem = Problem {
            game: g.as_ref(),
            layouts: [toy_layout(&spec, 0), toy_layout(&spec, 1)],
            starts: toy_starts(&toy, cfg.pairs, 5, ToyStart::Official).unwrap(),
            workers: None,
            anchors: &[],
        };
        for m in Method::ALL {
            let (straight, states) = run_saving(m, &problem, &cfg, 5);
            assert_eq!(states.len(), cfg.iterations + 1, "{m}");
            for state in states {
                let at = state.iteration;
                let mut ck = Checkpoints {
                    from: Some(state),
                    save: None,
                };
                let resumed =
                    solve_resumable(m, &problem, &cfg, 5, &mut |_, _| {}, &mut ck).unwrap();
                let bits = |s: &Solution| {
                    s.policies
                        .clone()
                        .map(|p| p.iter().map(|x| x.to_bits()).collect::<Vec<_>>())
                };
                assert_eq!(bits(&resumed), bits(&straight), "{m} resumed at {at}");
                assert_eq!(resumed.samples, straight.samples, "{m} resumed at {at}");
                assert_eq!(resumed.picked, straight.picked, "{m} resumed at {at}");
                assert_eq!(resumed.log.len(), straight.log.len(), "{m} resumed at {at}");
            }
        }
        // Another seed's checkpoint is refused.
        let mut states = run_saving(Method::SelfPlay, &problem, &cfg, 5).1;
        let mut ck = Checkpoints {
            from: states.pop(),
            save: None,
        };
        let e = solve_resumable(Method::SelfPlay, &problem, &cfg, 6, &mut |_, _| {}, &mut ck)
            .unwrap_err()
            .to_string();
        assert!(e.contains("another run"), "{e}");
    }

    /// `builtin:constant` (action 0 on a matrix game), loaded as an anchor.
    fn constant_anchor() -> [patrol_runtime::Guest; 1] {
        use patrol_runtime::{Limits, Runtime, RuntimeConfig};
        let rt = Runtime::new(RuntimeConfig::default()).unwrap();
        let bytes = patrol_guests::by_name("constant").unwrap();
        [rt.load_bytes("builtin:constant", bytes, Limits::default())
            .unwrap()]
    }

    #[test]
    fn patrol_chooses_among_learners_and_anchors_and_resumes_with_them() {
        use crate::solvers::{Checkpoints, ValueTable, solve_resumable};
        let anchors = constant_anchor();
        let toy = load_toy("matching-pennies").unwrap();
        let g = toy.clone().into_game();
        let spec = g.spec().clone();
        let cfg = SolverConfig {
            pairs: 2,
            inner_iterations: 1,
            anchors: vec!["builtin:constant".into()],
            ..quick(4, 1e-2)
        };
        let problem = Problem {
            game: g.as_ref(),
            layouts: [toy_layout(&spec, 0), toy_layout(&spec, 1)],
            starts: toy_starts(&toy, cfg.pairs, 5, ToyStart::Spread).unwrap(),
            workers: None,
            anchors: &anchors,
        };
        let m = Method::Patrol;
        let (straight, states) = run_saving(m, &problem, &cfg, 5);
        // K + 1 rows and columns, the anchor last; the anchor against itself (action 0 both)
        // is estimated once and is a pure outcome.
        let tables: Vec<ValueTable> = straight
            .log
            .iter()
            .map(|e| ValueTable::from_values(e.values.clone().unwrap()))
            .collect();
        let corner = tables[0].values[2][2];
        assert_eq!(corner.abs(), 1.0);
        for t in &tables {
            assert_eq!((t.rows(), t.cols()), (3, 3));
            assert_eq!(t.values[2][2], corner);
        }
        // Pair 0 chooses by the table the last iteration ended with, anchor included.
        let mut chose_the_anchor = false;
        for (t, entry) in straight.log.iter().enumerate().skip(1) {
            let before = &tables[t - 1];
            let want = [
                before.strongest_opponent_of_p1(0),
                before.strongest_opponent_of_p2(0),
            ];
            assert_eq!(entry.opponents[0], want, "iteration {t}");
            chose_the_anchor |= entry.opponents.iter().flatten().any(|&o| o == 2);
        }
        assert!(chose_the_anchor, "{:?}", straight.log);
        // The output is a learner, never the anchor.
        assert!(straight.picked.unwrap().iter().all(|&i| i < 2));
        for state in states {
            let at = state.iteration;
            let mut ck = Checkpoints {
                from: Some(state),
                save: None,
            };
            let resumed = solve_resumable(m, &problem, &cfg, 5, &mut |_, _| {}, &mut ck).unwrap();
            assert_eq!(resumed.policies, straight.policies, "resumed at {at}");
            assert_eq!(resumed.final_table, straight.final_table, "resumed at {at}");
        }
        // Anchors are PATROL's: a baseline refuses them, and the settings must name them.
        let e = solve_resumable(Method::SelfPlay, &problem, &cfg, 5, &mut |_, _| {}, &mut {
            Checkpoints::default()
        })
        .unwrap_err()
        .to_string();
        assert!(e.contains("remove `anchors`"), "{e}");
        let unnamed = SolverConfig {
            anchors: Vec::new(),
            ..cfg.clone()
        };
        let e = solve_resumable(m, &problem, &unnamed, 5, &mut |_, _| {}, &mut {
            Checkpoints::default()
        })
        .unwrap_err()
        .to_string();
        assert!(e.contains("name 0 anchors but 1 were loaded"), "{e}");
    }

    #[test]
    fn an_anchor_share_keeps_the_learners_training_against_the_anchors() {
        use crate::solvers::{Checkpoints, solve_resumable};
        let anchors = constant_anchor();
        // Matching pennies: the anchor always plays H, so player 1's best response is H and
        // player 2's is T; at the NE every learner plays both halves.
        let toy = load_toy("matching-pennies").unwrap();
        let g = toy.clone().into_game();
        let spec = g.spec().clone();
        let layouts = [toy_layout(&spec, 0), toy_layout(&spec, 1)];
        let problem = Problem {
            game: g.as_ref(),
            layouts: layouts.clone(),
            starts: toy_starts(&toy, 2, 3, ToyStart::Spread).unwrap(),
            workers: None,
            anchors: &anchors,
        };
        // How much each side's learners win against the anchor, and which opponents they
        // chose, after a run with `share`.
        let run = |share: f64| {
            let cfg = SolverConfig {
                pairs: 2,
                inner_iterations: 2,
                anchors: vec!["builtin:constant".into()],
                anchor_share: share,
                ..quick(12, 1e-2)
            };
            let mut last = None;
            let sol = solve_resumable(
                Method::Patrol,
                &problem,
                &cfg,
                3,
                &mut |_, pops: &Populations| last = Some(pops.clone()),
                &mut Checkpoints::default(),
            )
            .unwrap();
            let pops = last.unwrap();
            let Toy::Matrix(m) = &toy else { panic!() };
            let h = [1.0, 0.0];
            let edge = [0, 1].map(|side| {
                pops[side]
                    .iter()
                    .map(|p| match strategy(&toy, &layouts[side], side, p) {
                        Strategy::Mixed(q) if side == 0 => m.value(&q, &h),
                        Strategy::Mixed(q) => -m.value(&h, &q),
                        Strategy::Point(_) => unreachable!(),
                    })
                    .sum::<f64>()
                    / 2.0
            });
            (edge, sol)
        };
        let (plain, _) = run(0.0);
        let (shared, sol) = run(0.9);
        // With most episodes against H, every side leans to its best response to it, far
        // more than Algorithm 1's learners, which train against H only when the table names it.
        for side in 0..2 {
            assert!(
                shared[side] > 0.5 && shared[side] > plain[side] + 0.3,
                "side {side}: {shared:?} with the share, {plain:?} without"
            );
        }
        // The same run again is the same run (the draws are the episodes' seeds).
        let (again, sol2) = run(0.9);
        assert_eq!((again, sol2.policies), (shared, sol.policies));
    }

    #[test]
    fn the_cross_seat_pick_outputs_the_learner_that_plays_each_seat_best() {
        use crate::solvers::patrol::cross_seat_table;
        use crate::solvers::{Checkpoints, FinalPick, ValueTable, solve_resumable};
        // By hand: K = 2 and one anchor, so the extended table is 5 × 5: each seat's own
        // learners (0, 1), the other side's learners in that seat (2, 3), the anchor (4).
        let table = ValueTable::from_values(vec![
            vec![0.0, 0.25, 0.0],
            vec![0.5, 0.5, 0.5],
            vec![0.0, -0.25, 0.0],
        ]);
        let mut asked = Vec::new();
        // Player 2's learner 1 in seat 1 (row 3) wins 0.75 against everything; player 1's
        // learners in seat 2 (columns 2, 3) score as player 2's learner 0 (column 0).
        let mut cell = |r: usize, c: usize| {
            asked.push((r, c));
            Ok(match (r, c) {
                (3, _) => 0.75,
                (2, _) => -1.0,
                (r, _) => [0.0, 0.5, 0.0, 0.0, 0.0][r],
            })
        };
        let (full, picked) = cross_seat_table(&table, 2, FinalPick::BestMean, &mut cell).unwrap();
        // Seat 1 outputs row 3, player 2's learner 1; seat 2 keeps its own learner 0 (ties
        // go to the seat's own learners).
        assert_eq!(picked, [3, 0]);
        assert_eq!(full.values[1], vec![0.5, 0.5, 0.5, 0.5, 0.5]);
        assert_eq!(full.values[4], vec![0.0, -0.25, 0.0, 0.0, 0.0]);
        assert_eq!(full.values[3], vec![0.75; 5]);
        // Only the cells the table lacks are played: rows or columns 2 and 3.
        assert_eq!(asked.len(), 25 - 9);
        assert!(
            asked
                .iter()
                .all(|&(r, c)| (2..4).contains(&r) || (2..4).contains(&c))
        );
        // Worse from the other seat than the own learners: each seat keeps its own pick.
        let (_, picked) = cross_seat_table(&table, 2, FinalPick::BestMean, &mut |r, c| {
            Ok(if (2..4).contains(&r) {
                -1.0
            } else if (2..4).contains(&c) {
                1.0
            } else {
                0.0
            })
        })
        .unwrap();
        assert_eq!(picked, table.pick_among(FinalPick::BestMean, 2, 2));

        // A run: training is unchanged, and each seat outputs the learner the pick names.
        let toy = load_toy("rock-paper-scissors").unwrap();
        let g = toy.clone().into_game();
        let spec = g.spec().clone();
        let plain = SolverConfig {
            pairs: 2,
            inner_iterations: 1,
            ..quick(3, 1e-2)
        };
        let cfg = SolverConfig {
            cross_seat_pick: true,
            ..plain.clone()
        };
        let problem = Problem {
            game: g.as_ref(),
            layouts: [toy_layout(&spec, 0), toy_layout(&spec, 1)],
            starts: toy_starts(&toy, cfg.pairs, 5, ToyStart::Spread).unwrap(),
            workers: None,
            anchors: &[],
        };
        let m = Method::Patrol;
        let (sol, mut states) = run_saving(m, &problem, &cfg, 5);
        let base = solve_resumable(m, &problem, &plain, 5, &mut |_, _| {}, &mut {
            Checkpoints::default()
        })
        .unwrap();
        // The learners' cells are the plain run's; the output is the learner `picked` names.
        let (full, plain_table) = (sol.final_table.clone().unwrap(), base.final_table.unwrap());
        assert_eq!((full.rows(), full.cols()), (4, 4));
        for i in 0..2 {
            assert_eq!(full.values[i][..2], plain_table.values[i][..]);
        }
        for (a, b) in sol.log.iter().zip(&base.log) {
            assert_eq!((&a.values, &a.opponents), (&b.values, &b.opponents));
        }
        let picked = sol.picked.unwrap();
        assert_eq!(picked, full.pick_among(cfg.final_pick, 4, 4));
        let last = states.last().unwrap().restore_learners().unwrap();
        for seat in 0..2 {
            let side = (seat + picked[seat] / 2) % 2;
            let from = &last[side][picked[seat] % 2];
            assert_eq!(sol.policies[seat], from.params(), "seat {}", seat + 1);
        }
        // The same output from the last checkpoint.
        let mut ck = Checkpoints {
            from: states.pop(),
            save: None,
        };
        let resumed = solve_resumable(m, &problem, &cfg, 5, &mut |_, _| {}, &mut ck).unwrap();
        assert_eq!(resumed.policies, sol.policies);
        assert_eq!(resumed.final_table, sol.final_table);
        // Refused: another method, and a game whose seats differ.
        for other in [Method::PatrolProximal, Method::SelfPlay] {
            let e = solve_resumable(other, &problem, &cfg, 5, &mut |_, _| {}, &mut {
                Checkpoints::default()
            })
            .unwrap_err()
            .to_string();
            assert!(e.contains("remove `cross_seat_pick`"), "{other}: {e}");
        }
        let uneven = load_toy("matrix(payoff=[[4,1,3],[0,3,2]])").unwrap();
        let ug = uneven.clone().into_game();
        let us = ug.spec().clone();
        let problem = Problem {
            game: ug.as_ref(),
            layouts: [toy_layout(&us, 0), toy_layout(&us, 1)],
            starts: toy_starts(&uneven, cfg.pairs, 5, ToyStart::Spread).unwrap(),
            workers: None,
            anchors: &[],
        };
        let e = solve_resumable(m, &problem, &cfg, 5, &mut |_, _| {}, &mut {
            Checkpoints::default()
        })
        .unwrap_err()
        .to_string();
        assert!(e.contains("needs a symmetric game"), "{e}");
    }

    #[test]
    fn a_run_trains_in_one_pool_of_its_configured_threads() {
        // Every iteration of the run happens inside the one pool the solver builds (before,
        // each training call built its own, and the run itself stayed on the caller).
        let mut cfg = quick(2, 1e-3);
        cfg.ppo.threads = Some(3);
        for m in [Method::Patrol, Method::SelfPlay] {
            let mut seen = Vec::new();
            run_toy("euclid-2s", m, 1, ToyStart::Official, &cfg, &mut |_, _| {
                seen.push((
                    rayon::current_thread_index().is_some(),
                    rayon::current_num_threads(),
                ))
            })
            .unwrap();
            assert_eq!(seen, vec![(true, 3); 3], "{m}");
        }
    }

    #[test]
    fn every_method_gets_the_same_training_budget() {
        let cfg = quick(3, 3e-4);
        let mut budgets = Vec::new();
        for m in Method::ALL {
            let (rec, sol) =
                run_toy("euclid-3s", m, 2, ToyStart::Official, &cfg, &mut |_, _| {}).unwrap();
            assert_eq!(sol.side_iterations, 3 * 2 * 2, "{m}");
            // A2C takes one optimiser step per batch, PPO 4 epochs x 4 minibatches.
            let per_batch = if m == Method::SelfPlayVb { 1 } else { 16 };
            assert_eq!(sol.optimizer_steps, 3 * 2 * 2 * per_batch, "{m}");
            budgets.push((m, rec.train_samples));
        }
        assert!(budgets.iter().all(|b| b.1 == budgets[0].1), "{budgets:?}");
    }

    #[test]
    fn iterated_adversarial_retraining_moves_one_side_at_a_time() {
        let cfg = SolverConfig {
            pairs: 1,
            inner_iterations: 1,
            adversarial_phase: 2,
            ..quick(6, 1e-3)
        };
        let mut seen: Vec<Populations> = Vec::new();
        run_toy(
            "euclid-2s",
            Method::IteratedAdversarial,
            3,
            ToyStart::Official,
            &cfg,
            &mut |_: &IterationLog, p: &Populations| seen.push(p.clone()),
        )
        .unwrap();
        // One log per two chunks of one iteration; phases of two chunks: player 2 first.
        assert_eq!(seen.len(), 7);
        for (t, w) in seen.windows(2).enumerate() {
            let moved = [w[0][0] != w[1][0], w[0][1] != w[1][1]];
            let expect = if t % 2 == 0 {
                [false, true]
            } else {
                [true, false]
            };
            assert_eq!(moved, expect, "log {t}");
        }
    }

    #[test]
    fn symmetric_self_play_trains_one_policy_for_both_sides() {
        let cfg = SolverConfig {
            symmetric: true,
            ..quick(2, 1e-3)
        };
        let (rec, sol) = run_toy(
            "euclid-2s",
            Method::SelfPlay,
            1,
            ToyStart::Official,
            &cfg,
            &mut |_, _| {},
        )
        .unwrap();
        assert_eq!(sol.policies[0], sol.policies[1]);
        assert_eq!(rec.policies[0], rec.policies[1]);
    }

    #[test]
    fn self_play_va_trains_against_candidates_of_its_pool() {
        let cfg = SolverConfig {
            va_pool: 2,
            va_snapshot_every: 1,
            ..quick(3, 1e-3)
        };
        let (_, sol) = run_toy(
            "matching-pennies",
            Method::SelfPlayVa,
            1,
            ToyStart::Official,
            &cfg,
            &mut |_, _| {},
        )
        .unwrap();
        // Round r (0-based) has r + 1 snapshots; candidates are the last 2 and the latest.
        let mut r = 0;
        for entry in &sol.log[1..] {
            for o in &entry.opponents {
                let from = (r + 1usize).saturating_sub(2);
                assert!(o[0] >= from && o[0] <= r + 1, "round {r}: {o:?}");
                r += 1;
            }
        }
        assert_eq!(r, 6);
        assert!(sol.eval_samples > 0);
    }

    #[test]
    fn standard_self_play_draws_past_opponents_and_latest_plays_the_latest() {
        let cfg = quick(4, 1e-3);
        for m in [Method::SelfPlay, Method::SelfPlayVb] {
            let (_, sol) = run_toy(
                "matching-pennies",
                m,
                3,
                ToyStart::Official,
                &cfg,
                &mut |_, _| {},
            )
            .unwrap();
            // Round r (0-based) draws from the r + 1 snapshots kept so far (the start and
            // one per earlier round), both sides independently.
            let chosen: Vec<[usize; 2]> = sol.log[1..]
                .iter()
                .flat_map(|e| e.opponents.clone())
                .collect();
            assert_eq!(chosen.len(), 8, "{m}");
            for (r, o) in chosen.iter().enumerate() {
                assert!(o[0] <= r && o[1] <= r, "{m} round {r}: {o:?}");
            }
            assert!(
                chosen.iter().enumerate().any(|(r, o)| o[0] < r || o[1] < r),
                "{m} always drew the latest: {chosen:?}"
            );
        }
        // self-play-latest always plays the other side's current policy: nothing to log.
        let (_, sol) = run_toy(
            "matching-pennies",
            Method::SelfPlayLatest,
            3,
            ToyStart::Official,
            &cfg,
            &mut |_, _| {},
        )
        .unwrap();
        assert!(sol.log.iter().all(|e| e.opponents.is_empty()));
        let e = Method::parse("self-play-past").unwrap_err().to_string();
        assert!(e.contains("now called `self-play`"), "{e}");
    }

    /// Every state a run of `method` saves, in order.
    /// A run of `method` and the state it saved after every iteration, each through JSON
    /// as a checkpoint file holds it.
    fn run_saving(
        method: Method,
        problem: &Problem,
        cfg: &SolverConfig,
        seed: u64,
    ) -> (Solution, Vec<crate::solvers::RunState>) {
        let mut states = Vec::new();
        let mut keep = |s: &crate::solvers::RunState| {
            states.push(serde_json::from_str(&serde_json::to_string(s)?)?);
            Ok(())
        };
        let mut ck = crate::solvers::Checkpoints {
            from: None,
            save: Some(&mut keep),
        };
        let sol =
            crate::solvers::solve_resumable(method, problem, cfg, seed, &mut |_, _| {}, &mut ck)
                .unwrap();
        (sol, states)
    }

    #[test]
    fn a_checkpoint_of_an_older_format_is_refused() {
        use crate::solvers::{Checkpoints, solve_resumable};
        let toy = load_toy("matching-pennies").unwrap();
        let g = toy.clone().into_game();
        let spec = g.spec().clone();
        let cfg = quick(1, 1e-3);
        let problem = Problem {
            game: g.as_ref(),
            layouts: [toy_layout(&spec, 0), toy_layout(&spec, 1)],
            starts: toy_starts(&toy, cfg.pairs, 5, ToyStart::Official).unwrap(),
            workers: None,
            anchors: &[],
        };
        let states = run_saving(Method::SelfPlay, &problem, &cfg, 5).1;
        // A checkpoint from before formats were recorded (then `self-play` was the latest).
        let mut old = serde_json::to_value(&states[0]).unwrap();
        old.as_object_mut().unwrap().remove("format");
        let mut ck = Checkpoints {
            from: Some(serde_json::from_value(old).unwrap()),
            save: None,
        };
        let e = solve_resumable(Method::SelfPlay, &problem, &cfg, 5, &mut |_, _| {}, &mut ck)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("another version") && e.contains("--force"),
            "{e}"
        );
    }

    #[test]
    fn the_mixture_plays_every_past_policy_equally_often() {
        let spec = load_toy("matching-pennies").unwrap().spec().clone();
        let pool = Arc::new(
            (0..4)
                .map(|i| Arc::new(vec![i as f32, 0.0]))
                .collect::<Vec<_>>(),
        );
        let m = MixturePlayer::new(toy_layout(&spec, 0), pool).unwrap();
        let mut counts = [0usize; 4];
        for s in 0..4000u64 {
            counts[m.member_for(derive_seed(9, s))] += 1;
        }
        assert!(
            counts.iter().all(|&c| (900..1100).contains(&c)),
            "{counts:?}"
        );
    }

    #[test]
    fn reports_render() {
        let (rec, _) = run_toy(
            "euclid-2s",
            Method::SelfPlay,
            0,
            ToyStart::Official,
            &quick(2, 1e-3),
            &mut |_, _| {},
        )
        .unwrap();
        let md = markdown(std::slice::from_ref(&rec));
        assert!(md.contains("| self-play |") && md.contains("②-S"), "{md}");
        let svg = svg(&[rec]);
        assert!(svg.starts_with("<svg") && svg.contains("<circle"), "{svg}");
    }
}
