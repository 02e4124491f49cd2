//! PATROL (the paper's Algorithm 1) and the baselines it is compared with, all on the same
//! PPO machinery ([`crate::Learner`]) and the same budgets.
//!
//! | [`Method`] | what it trains each round |
//! |---|---|
//! | `patrol` | K pairs; each `π1_k` against its strongest opponent among all `π2_j` (by the value table), each `π2_k` likewise; `l` PPO iterations; then the table is refitted |
//! | `patrol-proximal` | beyond the paper: Algorithm 1 with a magnet, each learner's PPO loss also pulls it towards a slow average of its side's policies ([`magnet`], [`SolverConfig::magnet_weight`], [`SolverConfig::magnet_rate`], and by default two floors: [`SolverConfig::magnet_floor`] and, for nearly indifferent players, [`crate::ppo::PpoConfig::adv_std_floor`]) |
//! | `self-play` | the paper's standard self-play: each side against a uniformly drawn past policy of the other (its start included) |
//! | `self-play-latest` | each side against the other's latest policy |
//! | `self-play-va` | against the strongest of the recent past snapshots, by estimated value (the paper: "instead of randomly selecting a previous policy as the opponent, we choose the strongest") |
//! | `self-play-vb` | the standard self-play with A2C in place of PPO: the same environment samples, one optimiser step per batch instead of PPO's `update_epochs · num_minibatches` ([`Solution::optimizer_steps`]) |
//! | `fictitious-play` | against the average of all past snapshots: every episode the opponent is a uniformly drawn snapshot, which plays the average strategy |
//! | `iterated-adversarial` | alternately trains one side to a best response against the frozen other (the paper's Appendix A.1) |
//!
//! **Budgets.** A PATROL run of `I` iterations trains each side for `I · K · l` PPO
//! iterations (K learners, `l` each per iteration). Every baseline trains its single policy
//! per side for the same `I · K · l` iterations of the same batch size, so all methods see the
//! same number of training samples; evaluation episodes (PATROL's value table, self-play-VA's
//! opponent search) are counted on top, in [`Solution::samples`].
//!
//! Everything is seeded: a run is a function of its [`Problem`], [`SolverConfig`] and seed.
//! Run a solver inside a one-thread rayon pool to run several solvers side by side (the
//! rollouts use the current pool).

pub mod baselines;
pub mod magnet;
pub mod matrix;
pub mod patrol;
pub mod population;
pub mod toy;

use std::time::Instant;

use anyhow::{Result, anyhow};
use patrol_games::{Game, GameSpec};
use patrol_runtime::Layout;
use serde::{Deserialize, Serialize};

use crate::a2c::A2cConfig;
use crate::bounds::{MAX_ANCHORS, MAX_ITERATIONS, MAX_PAIRS};
use crate::checkpoint::{Checkpoint, RngState};
use crate::learner::Learner;
use crate::ppo::PpoConfig;

pub use population::{
    FinalPick, ValueTable, estimate_table, strongest_opponent, strongest_past_opponent,
};

/// A training method, named as in the paper.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    Patrol,
    /// Beyond the paper: Algorithm 1 with a proximal magnet ([`magnet`]).
    PatrolProximal,
    /// The paper's standard self-play (a uniformly drawn past opponent).
    SelfPlay,
    /// Self-play against the latest opponent.
    SelfPlayLatest,
    SelfPlayVa,
    SelfPlayVb,
    FictitiousPlay,
    IteratedAdversarial,
}

impl Method {
    /// Every method, PATROL first.
    pub const ALL: [Method; 8] = [
        Method::Patrol,
        Method::PatrolProximal,
        Method::SelfPlay,
        Method::SelfPlayLatest,
        Method::SelfPlayVa,
        Method::SelfPlayVb,
        Method::FictitiousPlay,
        Method::IteratedAdversarial,
    ];

    /// Whether the method is a variant of Algorithm 1 beyond the paper (`patrol-proximal`):
    /// `patrol experiment toy` runs those only when `--methods` names them, so that its
    /// default is the set Experiment I's committed table reports.
    pub fn is_variant(self) -> bool {
        matches!(self, Method::PatrolProximal)
    }

    /// Whether the method is Algorithm 1 (K pairs, the value table, the final pick), as the
    /// paper's `patrol` or a variant of it.
    pub fn is_patrol(self) -> bool {
        matches!(self, Method::Patrol | Method::PatrolProximal)
    }

    /// The method's name on the command line and in results.
    pub fn name(self) -> &'static str {
        match self {
            Method::Patrol => "patrol",
            Method::PatrolProximal => "patrol-proximal",
            Method::SelfPlay => "self-play",
            Method::SelfPlayLatest => "self-play-latest",
            Method::SelfPlayVa => "self-play-va",
            Method::SelfPlayVb => "self-play-vb",
            Method::FictitiousPlay => "fictitious-play",
            Method::IteratedAdversarial => "iterated-adversarial",
        }
    }

    /// Parses a method name (as [`Method::name`]).
    pub fn parse(text: &str) -> Result<Method> {
        if text.trim() == "self-play-past" {
            return Err(anyhow!(
                "`self-play-past` is now called `self-play`, the paper's standard self-play \
                 (a uniformly drawn past opponent); the latest-opponent version is \
                 `self-play-latest`"
            ));
        }
        Method::ALL
            .iter()
            .copied()
            .find(|m| m.name() == text.trim())
            .ok_or_else(|| {
                anyhow!(
                    "unknown method `{text}`; methods: {}",
                    Method::ALL.map(Method::name).join(", ")
                )
            })
    }
}

impl std::fmt::Display for Method {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Every setting of every solver, with the official toy-game values as defaults
/// (Henrygwb/rl_robust_minimax): K = 2, PPO as [`PpoConfig::patrol_toy`]; l = 2 (the
/// official `inneriter` defaults to 5, which Experiment I's matrix games use).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
// A misspelt setting in a config file is an error, not silently the default.
#[serde(default, deny_unknown_fields)]
pub struct SolverConfig {
    /// `K`: policy pairs PATROL keeps (2).
    pub pairs: usize,
    /// `I`: PATROL iterations; the baselines get the same training budget (see the module
    /// docs).
    pub iterations: usize,
    /// `l`: PPO iterations per learner per PATROL iteration (2; the official `inneriter`);
    /// also the baselines' PPO iterations per round.
    pub inner_iterations: u32,
    /// `M`: episodes behind every value estimate (a pair's value in PATROL's table,
    /// self-play-VA's value of a past opponent).
    pub eval_episodes: u64,
    /// The width of the range player 1's return lies in, for the Hoeffding ε reported with
    /// the value table (2 for ±1 payoffs); `None` reports no ε.
    pub reward_range: Option<f64>,
    /// The Hoeffding bound's failure probability `p`.
    pub confidence_p: f64,
    /// How PATROL picks its output among the K policies of each side at the end.
    pub final_pick: FinalPick,
    /// PPO for every method but self-play-VB.
    pub ppo: PpoConfig,
    /// A2C for self-play-VB (its batch is set to PPO's so budgets match).
    pub a2c: A2cConfig,
    /// self-play-VA: how many past snapshots of the opponent are candidates (the most recent).
    pub va_pool: usize,
    /// self-play-VA: a snapshot of each side is kept every this many rounds.
    pub va_snapshot_every: usize,
    /// iterated-adversarial: PPO iterations per best-response phase.
    pub adversarial_phase: u32,
    /// Whether the game is symmetric (both sides interchangeable): self-play methods then
    /// train one policy and play it on both sides, as the paper describes.
    pub symmetric: bool,
    /// Dense shaping annealed to the sparse reward, as gym-compete and the official code
    /// train: `[w0, fraction]`, the game's shaping weight (`Game::set_shaping`) starts at `w0`
    /// and falls linearly to 0 over the first `fraction` of the run. Only the learners'
    /// rollouts are shaped; value tables and every evaluation play the game as given.
    /// `None` (the default) trains on the game as given.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub anneal_shaping: Option<(f32, f64)>,
    /// `patrol-proximal`: α, the weight of the pull towards the side's magnet, on the scale of PPO's normalised
    /// advantages ([`magnet`]). Not written when it is the default, so the settings of every
    /// other run read as before.
    #[serde(
        default = "default_magnet_weight",
        skip_serializing_if = "is_default_magnet_weight"
    )]
    pub magnet_weight: f64,
    /// `patrol-proximal`: β, how far each side's magnet moves towards the side's current
    /// mean policy after every iteration (an exponential moving average of the iterates,
    /// over about `1/β` iterations). Not written when it is the default.
    #[serde(
        default = "default_magnet_rate",
        skip_serializing_if = "is_default_magnet_rate"
    )]
    pub magnet_rate: f64,
    /// `patrol-proximal`: the rate of the slower average of each side's policies that the
    /// run outputs (about the last `1/rate` iterations). Not written when it is the default.
    #[serde(
        default = "default_average_rate",
        skip_serializing_if = "is_default_average_rate"
    )]
    pub average_rate: f64,
    /// `patrol-proximal`: δ, the share of the uniform distribution mixed into a categorical
    /// magnet, `(1 − δ_t)·μ + δ_t/n`, with `δ_t` annealed linearly from δ to 0 over the run.
    /// With δ = 0 an action whose probability fell to about 0 stays there: the magnet,
    /// close behind the policy, pulls it back down as hard as a better payoff pushes it up.
    /// Annealed, because a floor left on biases the end point (a dominated action keeps
    /// some probability). `None` (the default) is [`MAGNET_FLOOR`]; not written then.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub magnet_floor: Option<f64>,
    /// PATROL and `patrol-proximal` (beyond the paper): fixed opponents, as guest sources
    /// (`builtin:NAME` or a bot file), that join both sides' populations as members that never
    /// train. Each learner's strongest opponent is chosen among the other side's K learners
    /// and these, by the same value table ([`solvers::patrol`](patrol) has the details).
    /// Empty (the default): Algorithm 1 as the paper has it; not written then.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub anchors: Vec<String>,
    /// PATROL (beyond the paper), for symmetric games, whose two seats have one spec and the
    /// learners one layout: each seat's output is picked among both sides' learners. After
    /// the last iteration the final table is extended so that every learner plays both
    /// seats (module [`patrol`](mod@patrol)), and each seat's pick ([`Self::final_pick`])
    /// ranks all 2K learners in it. Training is unchanged. `false` (the default): each
    /// seat's output is one of its own learners, as in Algorithm 1; not written then.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub cross_seat_pick: bool,
    /// PATROL and `patrol-proximal` with [`Self::anchors`] (beyond the paper): the share of
    /// each learner's training episodes played against an anchor, drawn uniformly, instead of
    /// its strongest opponent when that opponent is a learner. Step 2.1 then picks only
    /// learners to beat the strongest opponent in the table: an anchor that is no longer
    /// anyone's strongest opponent is never trained against again, and a learner can forget
    /// how to beat it. This keeps it in every learner's batches. Such batches play on this
    /// machine, as an anchor's do. 0 (the default): Algorithm 1's choice; not written then.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub anchor_share: f64,
}

fn is_zero(x: &f64) -> bool {
    *x == 0.0
}

/// [`SolverConfig::magnet_floor`]'s default, δ = 0.05 (the README's "A floor under the
/// magnet": 93% of the m × n benchmark's runs at an ε-NE with it, 86% without).
pub const MAGNET_FLOOR: f64 = 0.05;

/// `patrol-proximal`'s default [`crate::ppo::PpoConfig::adv_std_floor`], 0.2 in reward
/// units (the README's "A floor under the advantages' std": with both floors 98% of the
/// m × n benchmark's runs at an ε-NE). Other methods default to 0, CleanRL's PPO.
pub const PROXIMAL_ADV_STD_FLOOR: f64 = 0.2;

/// [`SolverConfig::average_rate`]'s default.
pub const AVERAGE_RATE: f64 = 0.05;

fn default_average_rate() -> f64 {
    AVERAGE_RATE
}

fn is_default_average_rate(w: &f64) -> bool {
    *w == AVERAGE_RATE
}

/// [`SolverConfig::magnet_rate`]'s default.
pub const MAGNET_RATE: f64 = 0.2;

fn default_magnet_rate() -> f64 {
    MAGNET_RATE
}

fn is_default_magnet_rate(w: &f64) -> bool {
    *w == MAGNET_RATE
}

/// [`SolverConfig::magnet_weight`]'s default.
pub const MAGNET_WEIGHT: f64 = 0.7;

fn default_magnet_weight() -> f64 {
    MAGNET_WEIGHT
}

fn is_default_magnet_weight(w: &f64) -> bool {
    *w == MAGNET_WEIGHT
}

impl Default for SolverConfig {
    fn default() -> Self {
        SolverConfig {
            pairs: 2,
            iterations: 100,
            inner_iterations: 2,
            eval_episodes: 1000,
            reward_range: None,
            confidence_p: 0.05,
            final_pick: FinalPick::BestMean,
            ppo: PpoConfig::patrol_toy(),
            a2c: A2cConfig::default(),
            va_pool: 4,
            va_snapshot_every: 10,
            adversarial_phase: 40,
            symmetric: false,
            anneal_shaping: None,
            magnet_weight: MAGNET_WEIGHT,
            magnet_rate: MAGNET_RATE,
            average_rate: AVERAGE_RATE,
            magnet_floor: None,
            anchors: Vec::new(),
            cross_seat_pick: false,
            anchor_share: 0.0,
        }
    }
}

impl SolverConfig {
    /// The shaping `patrol train` anneals on games that have it, without a `--config`:
    /// weight 1 falling to 0 over the first half of the run (the attack's default too).
    pub const DEFAULT_SHAPING: (f32, f64) = (1.0, 0.5);

    /// The defaults for multi-step games (the physics games, Pong, the macro RTS), where the
    /// paper gives no settings: PPO as CleanRL's `ppo_continuous_action.py`
    /// ([`PpoConfig::default`]: batch 2,048, 10 epochs × 32 minibatches, lr 3e-4 annealed over
    /// each learner's run), `l` = 4 PPO iterations per learner per PATROL iteration, and
    /// `M` = 32 episodes per value estimate, near the official MuJoCo code's 30 per pair.
    /// M only has to tell the K opponents apart: the table's cells share their episode seeds
    /// (common random numbers), so their differences are far more precise than each cell's
    /// Hoeffding ε (0.48 for ±1 outcomes at M = 32, p = 0.05); a certificate estimates its
    /// value afresh with its own M. At the toy defaults' M = 1,000 the table took 96% of a
    /// Sumo-Ants run's samples.
    ///
    /// `patrol train` adds [`Self::DEFAULT_SHAPING`] on games with dense shaping.
    pub fn multi_step() -> SolverConfig {
        SolverConfig {
            inner_iterations: 4,
            eval_episodes: 32,
            ppo: PpoConfig {
                threads: None,
                ..PpoConfig::default()
            },
            ..SolverConfig::default()
        }
    }

    /// PPO iterations each side trains in a run: `I · K · l`.
    pub fn side_budget(&self) -> u64 {
        self.iterations as u64 * self.pairs.max(1) as u64 * u64::from(self.inner_iterations)
    }

    /// PPO iterations each learner of `method` trains in a run: `I · l` for each of PATROL's
    /// K learners per side, `I · K · l` ([`Self::side_budget`]) for a baseline's one.
    pub fn learner_budget(&self, method: Method) -> u64 {
        match method {
            m if m.is_patrol() => self.iterations as u64 * u64::from(self.inner_iterations),
            _ => self.side_budget(),
        }
    }

    /// Optimiser steps each side takes in a run of `method` ([`Solution::optimizer_steps`]).
    pub fn optimizer_steps(&self, method: Method) -> u64 {
        let per_iteration = match method {
            Method::SelfPlayVb => 1,
            _ => (self.ppo.update_epochs as u64).saturating_mul(self.ppo.num_minibatches as u64),
        };
        self.side_budget().saturating_mul(per_iteration)
    }

    /// The settings a run of `method` trains with: with `ppo.anneal_lr` the learning rate
    /// anneals to 0 over each learner's own run ([`Self::learner_budget`]), whatever
    /// `ppo.total_iterations` says (a solver knows its budget; a fixed count would stop
    /// learning early in a long run, or never reach 0 in a short one). For
    /// `patrol-proximal`, the floors left at `None` get their defaults ([`MAGNET_FLOOR`],
    /// [`PROXIMAL_ADV_STD_FLOOR`]), so a run's recorded settings say what it used.
    pub fn for_method(&self, method: Method) -> SolverConfig {
        let mut cfg = self.clone();
        if cfg.ppo.anneal_lr {
            cfg.ppo.total_iterations = self.learner_budget(method);
        }
        if method == Method::PatrolProximal {
            cfg.magnet_floor = Some(self.magnet_floor());
            cfg.ppo.adv_std_floor.get_or_insert(PROXIMAL_ADV_STD_FLOOR);
        }
        cfg
    }

    /// Refuses settings that `method` cannot use: anchors outside PATROL, the cross-seat
    /// pick outside plain PATROL.
    pub fn check_method(&self, method: Method) -> Result<()> {
        if !self.anchors.is_empty() && !method.is_patrol() {
            return Err(anyhow!(
                "anchors are fixed opponents of PATROL's populations; {method} has none: \
                 remove `anchors` from the settings or train patrol or patrol-proximal"
            ));
        }
        if self.cross_seat_pick && method != Method::Patrol {
            return Err(anyhow!(
                "cross_seat_pick chooses each seat's output among PATROL's learners; {method} \
                 outputs {}: remove `cross_seat_pick` from the settings or train patrol",
                match method {
                    Method::PatrolProximal => "each side's averaged policy",
                    _ => "one policy per side",
                }
            ));
        }
        Ok(())
    }

    /// Refuses [`Self::cross_seat_pick`] on a game whose seats differ or with learners of
    /// two layouts: a learner can then not play the other seat.
    pub fn check_cross_seat(&self, spec: &GameSpec, layouts: &[Layout; 2]) -> Result<()> {
        if !self.cross_seat_pick {
            return Ok(());
        }
        if spec.players[0] != spec.players[1] {
            return Err(anyhow!(
                "cross_seat_pick needs a symmetric game, but the two seats of this one differ \
                 (observations or actions): remove `cross_seat_pick` from the settings"
            ));
        }
        if layouts[0] != layouts[1] {
            return Err(anyhow!(
                "cross_seat_pick plays each side's learners in the other seat, but the two \
                 sides' networks differ: give both sides one policy, or remove \
                 `cross_seat_pick` from the settings"
            ));
        }
        Ok(())
    }

    /// δ, [`Self::magnet_floor`] or its default [`MAGNET_FLOOR`].
    pub fn magnet_floor(&self) -> f64 {
        self.magnet_floor.unwrap_or(MAGNET_FLOOR)
    }

    /// Refuses settings no solver can run with.
    pub fn check(&self) -> Result<()> {
        if self.pairs == 0 {
            return Err(anyhow!("pairs (K) must be at least 1"));
        }
        if self.iterations == 0 {
            return Err(anyhow!("iterations (I) must be at least 1"));
        }
        if self.inner_iterations == 0 {
            return Err(anyhow!("inner_iterations (l) must be at least 1"));
        }
        if self.eval_episodes == 0 {
            return Err(anyhow!("eval_episodes (M) must be at least 1"));
        }
        if self.pairs > MAX_PAIRS {
            return Err(anyhow!(
                "pairs (K) is {}, more than the maximum of {MAX_PAIRS}",
                self.pairs
            ));
        }
        if self.iterations > MAX_ITERATIONS {
            return Err(anyhow!(
                "iterations (I) is {}, more than the maximum of {MAX_ITERATIONS}",
                self.iterations
            ));
        }
        if !(self.anchor_share.is_finite() && (0.0..1.0).contains(&self.anchor_share)) {
            return Err(anyhow!(
                "anchor_share is {}, must be a share of the episodes in [0, 1) (e.g. 0.25)",
                self.anchor_share
            ));
        }
        if self.anchor_share > 0.0 && self.anchors.is_empty() {
            return Err(anyhow!(
                "anchor_share is {} but there are no anchors to play: list them in `anchors` \
                 (e.g. [\"builtin:constant\"]) or remove `anchor_share`",
                self.anchor_share
            ));
        }
        if self.anchors.len() > MAX_ANCHORS {
            return Err(anyhow!(
                "anchors lists {} opponents, more than the maximum of {MAX_ANCHORS}",
                self.anchors.len()
            ));
        }
        crate::bounds::episodes(self.eval_episodes, "eval_episodes (M)")?;
        let budget = (self.iterations as u64)
            .checked_mul(self.pairs as u64)
            .and_then(|n| n.checked_mul(u64::from(self.inner_iterations)));
        if budget.is_none() {
            return Err(anyhow!(
                "the budget I · K · l = {} · {} · {} PPO iterations is too large to count; \
                 lower iterations or inner_iterations",
                self.iterations,
                self.pairs,
                self.inner_iterations
            ));
        }
        if !(self.confidence_p > 0.0 && self.confidence_p < 1.0) {
            return Err(anyhow!(
                "confidence_p is {}, must be a probability in (0, 1) (e.g. 0.05)",
                self.confidence_p
            ));
        }
        if let Some(r) = self.reward_range.filter(|r| !(r.is_finite() && *r > 0.0)) {
            return Err(anyhow!(
                "reward_range is {r}, must be the finite, positive width high - low of the \
                 range player 1's return lies in (2 for ±1 payoffs)"
            ));
        }
        let wrong: Vec<String> = [self.ppo.check(), self.a2c.check()]
            .into_iter()
            .filter_map(|r| r.err().map(|e| e.to_string()))
            .collect();
        if !wrong.is_empty() {
            return Err(anyhow!("{}", wrong.join("; ")));
        }
        if let Some((w0, frac)) = self.anneal_shaping
            && !(w0.is_finite() && w0 >= 0.0 && (0.0..=1.0).contains(&frac))
        {
            return Err(anyhow!(
                "anneal_shaping is [{w0}, {frac}]: the start weight must be finite and at \
                 least 0, the fraction of the run it anneals over in [0, 1] (e.g. [1, 0.5])"
            ));
        }
        if !(self.magnet_weight.is_finite() && self.magnet_weight >= 0.0) {
            return Err(anyhow!(
                "magnet_weight is {}, must be finite and at least 0 (e.g. {MAGNET_WEIGHT})",
                self.magnet_weight
            ));
        }
        for (name, rate, example) in [
            ("magnet_rate", self.magnet_rate, MAGNET_RATE),
            ("average_rate", self.average_rate, AVERAGE_RATE),
            ("magnet_floor", self.magnet_floor(), MAGNET_FLOOR),
        ] {
            if !(0.0..=1.0).contains(&rate) {
                return Err(anyhow!(
                    "{name} is {rate}, must be in [0, 1] (e.g. {example})"
                ));
            }
        }
        if self.va_pool == 0 || self.va_snapshot_every == 0 || self.adversarial_phase == 0 {
            return Err(anyhow!(
                "va_pool, va_snapshot_every and adversarial_phase must be at least 1"
            ));
        }
        Ok(())
    }
}

/// What to solve: a game, each side's network layout, and the starting parameters of each
/// side's policies (`starts[side][k]` for PATROL's pair k; the baselines start from
/// `starts[side][0]`).
pub struct Problem<'a> {
    pub game: &'a dyn Game,
    pub layouts: [Layout; 2],
    pub starts: [Vec<Vec<f32>>; 2],
    /// Evaluate values (PATROL's table, self-play-VA's search) on these workers instead of
    /// here; the results are the same.
    pub workers: Option<Workers<'a>>,
    /// PATROL's fixed opponents ([`SolverConfig::anchors`], loaded in that order); they play
    /// here, on this machine, also when `workers` are given.
    pub anchors: &'a [patrol_runtime::Guest],
}

/// Workers that play evaluation episodes, and the game's registry description for them (a
/// description that names a file works only where the workers can read that file).
#[derive(Clone, Copy)]
pub struct Workers<'a> {
    pub remote: &'a dyn crate::work::Remote,
    pub game: &'a str,
    /// Whether the two sides of a PATROL pair or a baseline's round train at once, one
    /// side's update here while the other side's batch is played on the workers (`true`,
    /// what every command does), or one side after the other (`false`: the baseline of
    /// `patrol bench nats`). The same results either way.
    pub sides_at_once: bool,
}

/// Trains both sides, `a` then `b`: at once (`rayon::join`) unless `workers` ask for one
/// after the other ([`Workers::sides_at_once`]); one after the other, an error of `a` stops
/// before `b` starts.
fn train_both<T: Send>(
    workers: Option<Workers>,
    a: impl FnOnce() -> Result<T> + Send,
    b: impl FnOnce() -> Result<T> + Send,
) -> Result<[T; 2]> {
    if workers.is_none_or(|w| w.sides_at_once) {
        let (a, b) = rayon::join(a, b);
        Ok([a?, b?])
    } else {
        Ok([a()?, b()?])
    }
}

impl Problem<'_> {
    fn check(&self, pairs: usize) -> Result<()> {
        for side in 0..2 {
            if self.starts[side].len() < pairs {
                return Err(anyhow!(
                    "player {} has {} starting policies but {pairs} are needed",
                    side + 1,
                    self.starts[side].len()
                ));
            }
            for p in &self.starts[side] {
                if p.len() != self.layouts[side].param_count() {
                    return Err(anyhow!(
                        "a starting policy of player {} has {} parameters, its layout needs {}",
                        side + 1,
                        p.len(),
                        self.layouts[side].param_count()
                    ));
                }
            }
        }
        Ok(())
    }
}

/// One line of the training curve.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct IterationLog {
    pub method: String,
    /// 0 is the state before training; PATROL logs after each iteration's refit, the
    /// baselines after each round.
    pub iteration: usize,
    /// Samples so far: training steps plus evaluation episodes' steps.
    pub samples: u64,
    pub train_samples: u64,
    pub eval_samples: u64,
    pub seconds: f64,
    /// Of `seconds`, those spent estimating values (PATROL's table, self-play-VA's search);
    /// the rest trained.
    #[serde(default)]
    pub eval_seconds: f64,
    /// PATROL: `max_i min_j V(π1_i, π2_j)`, the estimated maximin value.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub maximin: Option<f64>,
    /// PATROL: `min_j max_i V(π1_i, π2_j)`, the estimated minimax value.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub minimax: Option<f64>,
    /// PATROL: `minimax - maximin` (Eqn 8's gap; it shrinks as the pairs approach the NE).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gap: Option<f64>,
    /// PATROL: the value table `V[i][j]` behind those numbers.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub values: Option<Vec<Vec<f64>>>,
    /// The opponents trained against this iteration: PATROL `[j*, i*]` per pair k (indices
    /// into the other side's population); self-play, -VA and -VB the snapshot indices.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub opponents: Vec<[usize; 2]>,
    /// The mean training return of each side's last batch (player 1, player 2); NaN (null in
    /// JSON) for a side not trained yet.
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "nan_pair"
    )]
    pub train_return: Option<[f64; 2]>,
}

/// Reads a pair of returns written with NaN as `null`.
fn nan_pair<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Option<[f64; 2]>, D::Error> {
    let v: Option<[Option<f64>; 2]> = Deserialize::deserialize(d)?;
    Ok(v.map(|p| p.map(|x| x.unwrap_or(f64::NAN))))
}

/// The current policies of both sides (`[side][k]`), passed to progress callbacks.
pub type Populations = [Vec<Vec<f32>>; 2];

/// Called after every logged iteration.
pub type Progress<'a> = dyn FnMut(&IterationLog, &Populations) + Send + 'a;

/// A solver's result.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Solution {
    pub method: Method,
    pub seed: u64,
    /// The output policy of each side (its flat parameters).
    pub policies: [Vec<f32>; 2],
    /// PATROL: which of the K policies of each side was output, as indices into
    /// [`Self::final_table`]'s rows and columns. With [`SolverConfig::cross_seat_pick`],
    /// indices from K to 2K are the other side's learners playing that seat.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub picked: Option<[usize; 2]>,
    /// PATROL: the final table (every `π1_j` against every `π2_j`; with
    /// [`SolverConfig::cross_seat_pick`], every learner in either seat, see
    /// [`patrol`](mod@patrol)).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub final_table: Option<ValueTable>,
    pub samples: u64,
    pub train_samples: u64,
    pub eval_samples: u64,
    /// PPO (or A2C) iterations each side was trained for.
    pub side_iterations: u64,
    /// Of `seconds`, those spent estimating values (the rest trained).
    #[serde(default)]
    pub eval_seconds: f64,
    /// Optimiser (Adam) steps each side took: `side_iterations · update_epochs ·
    /// num_minibatches` under PPO, `side_iterations` under A2C (self-play-VB), whose batch
    /// is PPO's; PPO's `target_kl`, when set, may stop an iteration's epochs earlier.
    #[serde(default)]
    pub optimizer_steps: u64,
    pub seconds: f64,
    pub log: Vec<IterationLog>,
}

/// Runs `method` on `problem`.
pub fn solve(
    method: Method,
    problem: &Problem,
    cfg: &SolverConfig,
    seed: u64,
    progress: &mut Progress,
) -> Result<Solution> {
    let mut none = Checkpoints::default();
    solve_resumable(method, problem, cfg, seed, progress, &mut none)
}

/// As [`solve`], continuing from `checkpoints.from` if given and passing the run's state to
/// `checkpoints.save` after every logged iteration. A run resumed from a state equals the
/// uninterrupted run bit for bit (its policies, tables and samples; not its clock).
pub fn solve_resumable(
    method: Method,
    problem: &Problem,
    cfg: &SolverConfig,
    seed: u64,
    progress: &mut Progress,
    checkpoints: &mut Checkpoints,
) -> Result<Solution> {
    cfg.check()?;
    let mut cfg = cfg.for_method(method);
    // One worker pool for the whole run, not one per training call: the learners then train
    // on the current pool. Results do not depend on the thread count, so it is not part of
    // the settings a checkpoint is compared with.
    let threads = match method {
        Method::SelfPlayVb => cfg.a2c.threads,
        _ => cfg.ppo.threads,
    };
    cfg.ppo.threads = None;
    cfg.a2c.threads = None;
    let cfg = &cfg;
    if let Some(state) = &checkpoints.from {
        state.check(method, cfg, seed)?;
    }
    // The game crosses into the pool behind a lock (a game is `Send`, not `Sync`).
    let game = std::sync::Mutex::new(problem.game.boxed_clone());
    let (layouts, starts, workers) = (&problem.layouts, &problem.starts, problem.workers);
    let anchors = problem.anchors;
    if anchors.len() != cfg.anchors.len() {
        return Err(anyhow!(
            "the settings name {} anchors but {} were loaded",
            cfg.anchors.len(),
            anchors.len()
        ));
    }
    cfg.check_method(method)?;
    let mut run = || {
        let game = game.lock().expect("no panics while holding the game");
        let problem = &Problem {
            game: game.as_ref(),
            layouts: layouts.clone(),
            starts: starts.clone(),
            workers,
            anchors,
        };
        match method {
            m if m.is_patrol() => patrol::patrol(m, problem, cfg, seed, progress, checkpoints),
            _ => baselines::baseline(method, problem, cfg, seed, progress, checkpoints),
        }
    };
    match threads {
        Some(n) => rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .map_err(|e| anyhow!("cannot start the worker threads: {e}"))?
            .install(run),
        None => run(),
    }
}

/// The settings as [`RunState::config`] records them.
pub(crate) fn config_text(cfg: &SolverConfig) -> String {
    serde_json::to_string(cfg).unwrap_or_default()
}

/// Values as f64 bit patterns.
pub(crate) fn table_bits(t: &ValueTable) -> Vec<Vec<u64>> {
    t.values
        .iter()
        .map(|row| row.iter().map(|v| v.to_bits()).collect())
        .collect()
}

/// Where a run starts from and where its state goes after every logged iteration.
#[derive(Default)]
pub struct Checkpoints<'a> {
    /// A state saved by an earlier, interrupted run of the same method, settings and seed.
    pub from: Option<RunState>,
    /// Called with the state after every logged iteration (iteration 0 included).
    pub save: Option<&'a mut SaveState<'a>>,
}

/// What [`Checkpoints::save`] calls: stores a run's state (an error stops the run).
pub type SaveState<'a> = dyn FnMut(&RunState) -> Result<()> + Send + 'a;

/// A solver's state after a logged iteration: everything needed to continue it exactly.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunState {
    pub method: Method,
    pub seed: u64,
    /// The settings the run trains with ([`SolverConfig::for_method`]), as JSON text (compared
    /// as text: a float read back from JSON may differ in its last bit).
    pub config: String,
    /// Logged iterations done (the last entry of `log`).
    pub iteration: usize,
    /// Every learner, `[side][k]` (a baseline: one per side).
    pub learners: [Vec<Checkpoint>; 2],
    pub train_samples: u64,
    pub eval_samples: u64,
    pub seconds: f64,
    #[serde(default)]
    pub eval_seconds: f64,
    pub log: Vec<IterationLog>,
    /// PATROL: the values of the table after the last refit, as f64 bit patterns.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub table: Option<Vec<Vec<u64>>>,
    /// Baselines: each side's snapshots, oldest first, as f32 bit patterns.
    #[serde(default)]
    pub history: [Vec<Vec<u32>>; 2],
    /// Baselines: the generator that draws self-play's and self-play-VB's past opponents.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub choice_rng: Option<RngState>,
    /// Baselines: each side's last training return, as f64 bit patterns (NaN before a side
    /// has trained).
    #[serde(default)]
    pub returns: [u64; 2],
    /// The checkpoint format ([`RunState::FORMAT`]; 0 for the versions before it was
    /// recorded, when `self-play` meant what `self-play-latest` means now).
    #[serde(default)]
    pub format: u32,
}

impl RunState {
    /// The format this version writes: 1 since `self-play` became the paper's (a past
    /// opponent).
    pub const FORMAT: u32 = 1;

    fn check(&self, method: Method, cfg: &SolverConfig, seed: u64) -> Result<()> {
        if self.format != Self::FORMAT {
            return Err(anyhow!(
                "the checkpoint was written by another version of patrol (format {}, this \
                 one writes {}; before format 1 `self-play` meant today's \
                 `self-play-latest`): start the run afresh (--force)",
                self.format,
                Self::FORMAT
            ));
        }
        if self.method != method || self.seed != seed || self.config != config_text(cfg) {
            return Err(anyhow!(
                "the checkpoint is of another run ({} seed {}, not {method} seed {seed}, or \
                 other settings)",
                self.method,
                self.seed
            ));
        }
        if self.iteration + 1 != self.log.len() || self.iteration > cfg.iterations {
            return Err(anyhow!(
                "the checkpoint is inconsistent: iteration {} with {} log entries",
                self.iteration,
                self.log.len()
            ));
        }
        Ok(())
    }

    /// PATROL's table, restored.
    pub(crate) fn restore_table(&self, cfg: &SolverConfig) -> Result<ValueTable> {
        let bits = self
            .table
            .as_ref()
            .ok_or_else(|| anyhow!("the checkpoint has no value table"))?;
        let values = bits
            .iter()
            .map(|row| row.iter().map(|&b| f64::from_bits(b)).collect())
            .collect();
        Ok(ValueTable::of_estimates(
            values,
            cfg.eval_episodes,
            cfg.reward_range,
            cfg.confidence_p,
        ))
    }

    /// The learners, restored.
    pub(crate) fn restore_learners(&self) -> Result<[Vec<Learner>; 2]> {
        let side = |s: usize| -> Result<Vec<Learner>> {
            self.learners[s]
                .iter()
                .map(|c| Learner::from_checkpoint(c.clone()))
                .collect()
        };
        Ok([side(0)?, side(1)?])
    }
}

/// The game the learners train in: with [`SolverConfig::anneal_shaping`], a copy whose
/// shaping weight follows the schedule ([`crate::learner::annealed_weight`]); otherwise the
/// game as given.
pub(crate) struct TrainGame {
    shaped: Option<(Box<dyn Game>, f32, f64)>,
}

impl TrainGame {
    pub fn new(game: &dyn Game, cfg: &SolverConfig) -> Result<Self> {
        let shaped = match cfg.anneal_shaping {
            None => None,
            Some((w0, frac)) => {
                let mut g = game.boxed_clone();
                g.set_shaping(w0).map_err(|e| {
                    anyhow!(
                        "anneal_shaping: `{}` cannot be shaped: {e}",
                        game.spec().name
                    )
                })?;
                Some((g, w0, frac))
            }
        };
        Ok(TrainGame { shaped })
    }

    /// The game to train in at `progress` (0 at the start of the run, 1 at its end), and its
    /// shaping weight (`None`: the game as given) for rollouts played on workers, who shape
    /// their own copy.
    pub fn at<'a>(
        &'a mut self,
        game: &'a dyn Game,
        progress: f64,
    ) -> Result<(&'a dyn Game, Option<f32>)> {
        match &mut self.shaped {
            None => Ok((game, None)),
            Some((g, w0, frac)) => {
                let w = crate::learner::annealed_weight(*w0, *frac, progress);
                g.set_shaping(w)
                    .map_err(|e| anyhow!("anneal_shaping: {e}"))?;
                Ok((&**g, Some(w)))
            }
        }
    }
}

/// Sample and time accounting shared by the solvers.
#[derive(Clone, Debug)]
pub(crate) struct Meter {
    start: Instant,
    /// Seconds spent before a resume.
    before: f64,
    pub train: u64,
    pub eval: u64,
    /// Seconds spent estimating values, resumed runs included.
    pub eval_seconds: f64,
}

impl Meter {
    pub fn new() -> Self {
        Meter {
            start: Instant::now(),
            before: 0.0,
            train: 0,
            eval: 0,
            eval_seconds: 0.0,
        }
    }

    /// The meter of a run resumed from `state`.
    pub fn resumed(state: &RunState) -> Self {
        Meter {
            before: state.seconds,
            train: state.train_samples,
            eval: state.eval_samples,
            eval_seconds: state.eval_seconds,
            ..Meter::new()
        }
    }

    pub fn seconds(&self) -> f64 {
        self.before + self.start.elapsed().as_secs_f64()
    }

    pub fn log(&self, method: Method, iteration: usize) -> IterationLog {
        IterationLog {
            method: method.name().into(),
            iteration,
            samples: self.train + self.eval,
            train_samples: self.train,
            eval_samples: self.eval,
            seconds: self.seconds(),
            eval_seconds: self.eval_seconds,
            ..IterationLog::default()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shaping_anneals_and_a_game_without_it_is_refused() {
        use crate::learner::annealed_weight;
        assert_eq!(annealed_weight(1.0, 0.5, 0.0), 1.0);
        assert_eq!(annealed_weight(1.0, 0.5, 0.25), 0.5);
        assert_eq!(annealed_weight(1.0, 0.5, 0.75), 0.0);
        assert_eq!(annealed_weight(2.0, 0.0, 0.0), 0.0);
        let game = patrol_games::load_game("matching-pennies").unwrap();
        let cfg = SolverConfig {
            anneal_shaping: Some((1.0, 0.5)),
            ..SolverConfig::default()
        };
        let e = TrainGame::new(game.as_ref(), &cfg)
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("cannot be shaped"), "{e}");
        let pong = patrol_games::load_game("pong").unwrap();
        let mut t = TrainGame::new(pong.as_ref(), &cfg).unwrap();
        assert!(t.at(pong.as_ref(), 0.3).is_ok());
        let bad = SolverConfig {
            anneal_shaping: Some((1.0, 2.0)),
            ..SolverConfig::default()
        };
        assert!(
            bad.check()
                .unwrap_err()
                .to_string()
                .contains("anneal_shaping")
        );
    }

    #[test]
    fn the_proximal_variant_gets_its_floors_unless_the_settings_name_them() {
        let cfg = SolverConfig::default();
        let prox = cfg.for_method(Method::PatrolProximal);
        assert_eq!(prox.magnet_floor, Some(MAGNET_FLOOR));
        assert_eq!(prox.ppo.adv_std_floor, Some(PROXIMAL_ADV_STD_FLOOR));
        // Algorithm 1 and the baselines keep CleanRL's PPO.
        for m in [Method::Patrol, Method::SelfPlay, Method::SelfPlayVa] {
            let c = cfg.for_method(m);
            assert_eq!((c.magnet_floor, c.ppo.adv_std_floor), (None, None), "{m:?}");
        }
        // Named settings win, 0 included, and survive a round trip through JSON.
        let mut off = cfg.clone();
        off.magnet_floor = Some(0.0);
        off.ppo.adv_std_floor = Some(0.0);
        let off: SolverConfig =
            serde_json::from_str(&serde_json::to_string(&off).unwrap()).unwrap();
        let prox = off.for_method(Method::PatrolProximal);
        assert_eq!(
            (prox.magnet_floor, prox.ppo.adv_std_floor),
            (Some(0.0), Some(0.0))
        );
        // Left out, they are not written, so earlier runs' settings read as they were.
        let text = serde_json::to_string(&cfg).unwrap();
        assert!(
            !text.contains("magnet_floor") && !text.contains("adv_std_floor"),
            "{text}"
        );
    }

    #[test]
    fn an_anchor_share_needs_anchors_and_a_share_below_one() {
        let mut cfg = SolverConfig {
            anchor_share: 0.25,
            ..SolverConfig::default()
        };
        let err = cfg.check().unwrap_err().to_string();
        assert!(
            err.contains("no anchors") && err.contains("`anchors`"),
            "{err}"
        );
        cfg.anchors = vec!["builtin:constant".into()];
        cfg.check().unwrap();
        for bad in [1.0, -0.1, f64::NAN] {
            cfg.anchor_share = bad;
            let err = cfg.check().unwrap_err().to_string();
            assert!(
                err.contains("anchor_share") && err.contains("[0, 1)"),
                "{err}"
            );
        }
        // Left at 0 it is not written, so earlier runs' settings read as they were.
        let text = serde_json::to_string(&SolverConfig::default()).unwrap();
        assert!(!text.contains("anchor_share"), "{text}");
    }

    #[test]
    fn annealing_spans_each_learners_own_run() {
        let mut cfg = SolverConfig {
            iterations: 30,
            inner_iterations: 5,
            ..SolverConfig::default()
        };
        cfg.ppo.anneal_lr = true;
        cfg.ppo.total_iterations = 7;
        // PATROL's K learners per side train I · l iterations each; a baseline's one I · K · l.
        assert_eq!(cfg.for_method(Method::Patrol).ppo.total_iterations, 150);
        assert_eq!(cfg.for_method(Method::SelfPlay).ppo.total_iterations, 300);
        let ppo = cfg.for_method(Method::Patrol).ppo;
        assert_eq!(ppo.lr_at(0), ppo.learning_rate);
        assert_eq!(ppo.lr_at(150), 0.0);
        // Annealed to a quarter: the same start, a quarter at the end, linear between.
        let quarter = PpoConfig {
            anneal_to: Some(0.25),
            ..ppo.clone()
        };
        assert_eq!(quarter.lr_at(0), ppo.learning_rate);
        assert!((quarter.lr_at(75) - 0.625 * ppo.learning_rate).abs() < 1e-15);
        assert_eq!(quarter.lr_at(150), 0.25 * ppo.learning_rate);
        assert_eq!(quarter.lr_at(400), 0.25 * ppo.learning_rate);
        assert!(quarter.check().is_ok());
        let err = PpoConfig {
            anneal_to: Some(1.5),
            ..ppo.clone()
        }
        .check()
        .unwrap_err()
        .to_string();
        assert!(err.contains("anneal_to") && err.contains("[0, 1]"), "{err}");
        // Not written when absent: earlier runs' settings read and print as before.
        assert!(!serde_json::to_string(&ppo).unwrap().contains("anneal_to"));
        // Without annealing nothing changes.
        cfg.ppo.anneal_lr = false;
        assert_eq!(cfg.for_method(Method::Patrol), cfg);
    }
}
