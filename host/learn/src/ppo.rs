//! PPO with CleanRL's details (`ppo_continuous_action.py` / `ppo.py`), in the order it runs:
//!
//! 1. roll out a batch with the current policy ([`crate::rollout`]), observations normalised by
//!    the policy's own normaliser (frozen for the batch, so the guest and the update see the
//!    same inputs);
//! 2. values of the whole batch with the critic (a separate host-side MLP), then [`gae`];
//! 3. `update_epochs` passes over shuffled minibatches: per-minibatch advantage normalisation,
//!    the clipped surrogate, the clipped value loss, the entropy bonus, one global
//!    gradient-norm clip over actor and critic, one Adam step (eps 1e-5), optional linear LR
//!    annealing and an optional target-KL early stop;
//! 4. the running observation mean/var (gym's `RunningMeanStd`) absorbs the batch and is
//!    written into the policy's normaliser parameters, so the shipped bot sees what it was
//!    trained on;
//! 5. one [`UpdateLog`] (approx KL, clip fraction, explained variance, losses, samples/s).
//!
//! The gradient is computed by [`crate::net`]'s fused forward/backward (no autograd graph, no
//! allocation per minibatch; the actor's and critic's first layers as one gemm each way,
//! [`crate::net::FusedFirst`]), split into fixed shards of [`shard_rows`] rows that run in
//! parallel and are summed in order: results do not depend on the number of threads. Each
//! shard gathers its own rows of the batch (in parallel, into a buffer its core then reads
//! in both directions), and the shard sums and Adam run in parallel over fixed chunks of the
//! parameter vector, so little of a minibatch is serial on two threads.
//! [`candle_loss`] is the same loss in candle; the tests check the fused gradient against
//! candle's autograd, and candle's against finite differences in f64.

use std::io::Write;

use candle_core::Tensor;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::mirror::Mirror;
use crate::net::{Adam, FusedFirst, NetLayout, PairWorkspace, Workspace, clip_global_norm};

/// Every PPO hyperparameter. Defaults are CleanRL's `ppo_continuous_action.py`
/// (`update_epochs` 10, `num_minibatches` 32, batch 2048, LR annealing on), except that the
/// 2048-step batch is gathered from 8 environments of 256 steps, so rollouts use both cores.
/// [`PpoConfig::patrol_toy`] is the official PATROL implementation's toy-game setting.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
// A misspelt setting in a config file is an error, not silently the default.
#[serde(default, deny_unknown_fields)]
pub struct PpoConfig {
    /// Parallel environments per batch (CleanRL: `num_envs`).
    pub envs: usize,
    /// Minimum steps per environment per batch (CleanRL: `num_steps`); episodes are finished.
    pub steps_per_env: usize,
    /// Adam's learning rate (3e-4).
    pub learning_rate: f64,
    /// Linear annealing of the learning rate to 0 over `total_iterations` (on), or to
    /// [`Self::anneal_to`] of it.
    pub anneal_lr: bool,
    /// With `anneal_lr`, the share of `learning_rate` the annealing ends at, in `[0, 1]`
    /// (`None`, the default: 0, CleanRL's). Annealed to 0, a run's last iterations barely
    /// move its policy, so a slow approach to the end point (a dominated action's
    /// probability fading) is frozen where the budget leaves it. Not written when `None`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub anneal_to: Option<f64>,
    /// The run length annealing counts against (the learner's global iteration count). The
    /// solvers set it to each learner's budget ([`crate::solvers::SolverConfig::for_method`]).
    pub total_iterations: u64,
    /// Discount (0.99).
    pub gamma: f64,
    /// GAE lambda (0.95).
    pub gae_lambda: f64,
    /// Minibatches per epoch (32).
    pub num_minibatches: usize,
    /// Passes over the batch (10).
    pub update_epochs: usize,
    /// Per-minibatch advantage normalisation (on).
    pub norm_adv: bool,
    /// With `norm_adv`, the least standard deviation the advantages are divided by (0:
    /// CleanRL's, the minibatch's own). When the opponent plays nearly one action, a
    /// player's returns are nearly deterministic and their std tiny; dividing by it blows
    /// up payoff differences of a few thousandths into full-size steps, and a nearly
    /// indifferent player races off at full speed. A floor caps that amplification at
    /// `1/floor`. In reward units. `None` (the default): the method's own, which is 0
    /// (CleanRL's) for every method but `patrol-proximal`, whose default is
    /// [`crate::solvers::PROXIMAL_ADV_STD_FLOOR`] ([`crate::solvers::SolverConfig::for_method`]
    /// fills it in). Not written when `None`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub adv_std_floor: Option<f64>,
    /// The least log standard deviation a Gaussian policy keeps (`None`, the default:
    /// CleanRL's, no floor). After every Adam step the log-std parameters below it are set
    /// to it. Without a floor, the Sumo-Ants attacks' log std fell from 0 to about −4 (std
    /// 0.02) within a few million steps: exploration stopped and the win rate stalled. An
    /// entropy bonus is no fix there: actions are clipped to the box, so past it more noise
    /// costs nothing and the bonus drives the std up without bound (0.01: log std +5 on
    /// most joints and every win lost). In `[-20, 2]`. Not written when `None`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub log_std_min: Option<f64>,
    /// How many samples a warm start's observation statistics count for when training goes
    /// on (`None`, the default: CleanRL's `NormalizeObservation`, whose count starts at 1e-4,
    /// so the first batch replaces the mean and variance the start learned). A bot stores its
    /// normaliser's mean and std but not how many samples they summarise; with a prior of N
    /// the first batch of B samples moves them by B / (N + B) of the way. Applied when a
    /// learner starts (its first iteration), to policies that normalise their observations.
    /// In `[0, 1e12]`. Not written when `None`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub obs_norm_prior: Option<f64>,
    /// Iterations at a learner's start in which only the critic learns (`None`, the default:
    /// none). A warm start brings its policy but not its critic, which starts fresh: its
    /// first advantages are the untrained critic's errors, and PPO's first updates move the
    /// policy by them. Counted on the learner's own iteration count (a resumed learner is
    /// past them). The observation normaliser, which is not trained, still updates every
    /// iteration. At most 10^6. Not written when `None`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub critic_warmup: Option<u64>,
    /// The surrogate clip (0.2).
    pub clip_coef: f64,
    /// The clipped value loss (on).
    pub clip_vloss: bool,
    /// Entropy bonus (0.0).
    pub ent_coef: f64,
    /// Value loss weight (0.5).
    pub vf_coef: f64,
    /// Global gradient-norm clip (0.5).
    pub max_grad_norm: f64,
    /// Stop an update's epochs once approx KL exceeds this (off).
    pub target_kl: Option<f64>,
    /// Adam's epsilon (1e-5, CleanRL's, not PyTorch's 1e-8).
    pub adam_eps: f64,
    /// Worker threads for rollouts and updates; `None` uses rayon's current pool.
    pub threads: Option<usize>,
}

impl Default for PpoConfig {
    fn default() -> Self {
        PpoConfig {
            envs: 8,
            steps_per_env: 256,
            learning_rate: 3e-4,
            anneal_lr: true,
            anneal_to: None,
            total_iterations: 488, // CleanRL: 1M steps / 2048
            gamma: 0.99,
            gae_lambda: 0.95,
            num_minibatches: 32,
            update_epochs: 10,
            norm_adv: true,
            adv_std_floor: None,
            log_std_min: None,
            obs_norm_prior: None,
            critic_warmup: None,
            clip_coef: 0.2,
            clip_vloss: true,
            ent_coef: 0.0,
            vf_coef: 0.5,
            max_grad_norm: 0.5,
            target_kl: None,
            adam_eps: 1e-5,
            threads: None,
        }
    }
}

impl PpoConfig {
    /// The official PATROL implementation's matrix/function-game setting: 1024 steps x 8
    /// games, 4 epochs x 4 minibatches, no annealing; the rest as CleanRL.
    pub fn patrol_toy() -> Self {
        PpoConfig {
            envs: 8,
            steps_per_env: 1024,
            anneal_lr: false,
            num_minibatches: 4,
            update_epochs: 4,
            ..PpoConfig::default()
        }
    }

    /// Refuses settings PPO cannot run with, naming the field and its range.
    pub fn check(&self) -> anyhow::Result<()> {
        let mut c = Checks::new("ppo");
        c.at_least_one("envs", self.envs);
        c.at_least_one("steps_per_env", self.steps_per_env);
        c.batch(self.envs, self.steps_per_env);
        c.at_least_one("num_minibatches", self.num_minibatches);
        c.at_least_one("update_epochs", self.update_epochs);
        c.positive("learning_rate", self.learning_rate);
        c.unit("gamma", self.gamma);
        c.unit("gae_lambda", self.gae_lambda);
        c.positive("clip_coef", self.clip_coef);
        c.non_negative("ent_coef", self.ent_coef);
        if let Some(end) = self.anneal_to
            && !(0.0..=1.0).contains(&end)
        {
            c.fail(
                "anneal_to",
                end,
                "must be a share of learning_rate in [0, 1] (or absent to anneal to 0)",
            );
        }
        if let Some(floor) = self.adv_std_floor {
            c.non_negative("adv_std_floor", floor);
        }
        if let Some(m) = self.log_std_min
            && !(-20.0..=2.0).contains(&m)
        {
            c.fail(
                "log_std_min",
                m,
                "must be in [-20, 2] (or absent for no floor)",
            );
        }
        if let Some(n) = self.obs_norm_prior
            && !(0.0..=1e12).contains(&n)
        {
            c.fail(
                "obs_norm_prior",
                n,
                "must be a sample count in [0, 1e12] (or absent for CleanRL's)",
            );
        }
        if let Some(n) = self.critic_warmup
            && n > 1_000_000
        {
            c.fail(
                "critic_warmup",
                n,
                "must be a number of iterations in 0..=1000000 (or absent for none)",
            );
        }
        c.non_negative("vf_coef", self.vf_coef);
        c.positive_or_inf("max_grad_norm", self.max_grad_norm);
        c.positive("adam_eps", self.adam_eps);
        if let Some(kl) = self.target_kl {
            c.positive("target_kl", kl);
        }
        c.threads(self.threads);
        c.done()
    }

    /// The learning rate of global iteration `iteration` (0-based).
    pub fn lr_at(&self, iteration: u64) -> f64 {
        if self.anneal_lr && self.total_iterations > 0 {
            let frac = (1.0 - (iteration as f64 / self.total_iterations as f64)).max(0.0);
            match self.anneal_to {
                None => self.learning_rate * frac,
                Some(end) => self.learning_rate * (end + (1.0 - end) * frac),
            }
        } else {
            self.learning_rate
        }
    }
}

/// Collects what is wrong with a config (every field at once, so one fix-and-retry does).
pub(crate) struct Checks {
    section: &'static str,
    wrong: Vec<String>,
}

impl Checks {
    pub(crate) fn new(section: &'static str) -> Self {
        Checks {
            section,
            wrong: Vec::new(),
        }
    }

    fn fail(&mut self, field: &str, value: impl std::fmt::Display, want: &str) {
        self.wrong
            .push(format!("{}.{field} is {value}, {want}", self.section));
    }

    pub(crate) fn at_least_one(&mut self, field: &str, v: usize) {
        if v == 0 {
            self.fail(field, v, "must be at least 1");
        }
    }

    pub(crate) fn positive(&mut self, field: &str, v: f64) {
        if !(v.is_finite() && v > 0.0) {
            self.fail(field, v, "must be a positive number");
        }
    }

    pub(crate) fn positive_or_inf(&mut self, field: &str, v: f64) {
        if v.is_nan() || v <= 0.0 {
            self.fail(field, v, "must be positive (inf for no limit)");
        }
    }

    pub(crate) fn non_negative(&mut self, field: &str, v: f64) {
        if !(v.is_finite() && v >= 0.0) {
            self.fail(field, v, "must be 0 or more");
        }
    }

    pub(crate) fn unit(&mut self, field: &str, v: f64) {
        if !(0.0..=1.0).contains(&v) {
            self.fail(field, v, "must be in [0, 1]");
        }
    }

    pub(crate) fn threads(&mut self, v: Option<usize>) {
        if v == Some(0) {
            self.fail("threads", 0, "must be at least 1 (or absent for all cores)");
        }
        if let Some(n) = v.filter(|&n| n > crate::bounds::MAX_THREADS) {
            let want = format!("must be at most {}", crate::bounds::MAX_THREADS);
            self.fail("threads", n, &want);
        }
    }

    /// `envs × steps_per_env` within [`crate::bounds::MAX_BATCH_ROWS`] (checked arithmetic:
    /// nothing is allocated for a batch that cannot be held).
    pub(crate) fn batch(&mut self, envs: usize, steps_per_env: usize) {
        if let Err(e) = crate::bounds::batch_rows(envs, steps_per_env, self.section) {
            self.wrong.push(e.to_string());
        }
    }

    pub(crate) fn done(self) -> anyhow::Result<()> {
        if self.wrong.is_empty() {
            Ok(())
        } else {
            Err(anyhow::anyhow!("{}", self.wrong.join("; ")))
        }
    }
}

/// Generalised advantage estimation, as CleanRL (in f32): `dones[t]` is whether the episode
/// ended after step `t`; `last_value` bootstraps a batch whose last step did not end its
/// episode. Returns `(advantages, returns = advantages + values)`.
pub fn gae(
    rewards: &[f32],
    values: &[f32],
    dones: &[bool],
    last_value: f32,
    gamma: f64,
    lambda: f64,
) -> (Vec<f32>, Vec<f32>) {
    let n = rewards.len();
    assert!(values.len() == n && dones.len() == n);
    let (g, l) = (gamma as f32, lambda as f32);
    let mut adv = vec![0.0f32; n];
    let mut last = 0.0f32;
    for t in (0..n).rev() {
        let nonterminal = if dones[t] { 0.0 } else { 1.0 };
        let next_value = if t + 1 < n { values[t + 1] } else { last_value };
        let delta = rewards[t] + g * next_value * nonterminal - values[t];
        last = delta + g * l * nonterminal * last;
        adv[t] = last;
    }
    let returns = adv.iter().zip(values).map(|(a, v)| a + v).collect();
    (adv, returns)
}

/// CleanRL's explained variance `1 - Var(y - ŷ) / Var(y)` (NaN when `Var(y) = 0`).
pub fn explained_variance(pred: &[f32], target: &[f32]) -> f64 {
    let var = |x: &mut dyn Iterator<Item = f64>| {
        let v: Vec<f64> = x.collect();
        let m = v.iter().sum::<f64>() / v.len().max(1) as f64;
        v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / v.len().max(1) as f64
    };
    let vy = var(&mut target.iter().map(|&x| f64::from(x)));
    if vy == 0.0 {
        return f64::NAN;
    }
    let vd = var(&mut target
        .iter()
        .zip(pred)
        .map(|(y, p)| f64::from(*y) - f64::from(*p)));
    1.0 - vd / vy
}

/// Which policy-gradient loss.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Objective {
    /// PPO's clipped surrogate `max(-A r, -A clip(r, 1-c, 1+c))`.
    ClippedSurrogate,
    /// The vanilla policy gradient `-A log π(a|s)` (A2C).
    PolicyGradient,
}

/// The loss `pg - ent_coef * entropy + vf_coef * v_loss`, averaged over the minibatch.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct LossCoefs {
    pub objective: Objective,
    pub clip_coef: f32,
    /// Clip the value loss around the old values by `clip_coef`.
    pub clip_vloss: bool,
    pub ent_coef: f32,
    pub vf_coef: f32,
}

/// One minibatch, contiguous: normalised observations, actions, and the batch's old
/// log-probabilities, (already normalised) advantages, returns and old values. ([`run_epochs`]
/// leaves `obs` empty: its shards gather their own rows from the batch.)
#[derive(Clone, Debug, Default)]
pub struct Minibatch {
    pub rows: usize,
    pub obs: Vec<f32>,
    pub actions: Vec<f32>,
    pub old_log_probs: Vec<f32>,
    pub advantages: Vec<f32>,
    pub returns: Vec<f32>,
    pub old_values: Vec<f32>,
}

/// An extra loss term on the actor's outputs, added to PPO's (the action-deviation attack's
/// surrogate, [`crate::deviation`]). `rows` are the batch rows of a shard, `out` the actor's
/// outputs on them (`rows.len() x out_size`: logits or Gaussian means). It adds
/// `scale * ∂loss_r/∂out_r` into `d_out` for each row and returns `Σ_r loss_r`; the update
/// minimises `PPO's loss + mean_r loss_r`.
pub trait OutputLoss: Sync {
    fn add_grad(&self, rows: &[usize], out: &[f32], scale: f32, d_out: &mut [f32]) -> f64;
}

/// Sums over a minibatch's rows of the loss terms and diagnostics.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LossSums {
    pub pg: f64,
    pub value: f64,
    pub entropy: f64,
    pub old_approx_kl: f64,
    pub approx_kl: f64,
    pub clipped: f64,
    /// An [`OutputLoss`]'s sum (0 without one).
    pub extra: f64,
}

impl LossSums {
    fn add(&mut self, o: &LossSums) {
        self.extra += o.extra;
        self.pg += o.pg;
        self.value += o.value;
        self.entropy += o.entropy;
        self.old_approx_kl += o.old_approx_kl;
        self.approx_kl += o.approx_kl;
        self.clipped += o.clipped;
    }
}

/// Rows per shard of a minibatch's gradient, at least: [`shard_rows`] doubles it for
/// minibatches of 2048 rows and more.
pub const SHARD_ROWS: usize = 256;

/// Rows per shard of a `rows`-row minibatch: a function of the minibatch alone, so results
/// do not depend on threads. 256 gives a 512-row minibatch two shards for two cores; from
/// 2048 rows on, shards of 512 (still at least four) were ~2% faster at one thread
/// (fewer packings of the weights and fewer shard gradients to sum).
pub fn shard_rows(rows: usize) -> usize {
    if rows >= 8 * SHARD_ROWS {
        SHARD_ROWS_BIG
    } else {
        SHARD_ROWS
    }
}

const SHARD_ROWS_BIG: usize = 2 * SHARD_ROWS;

/// Whether a `rows`-row minibatch's gradient is split over shards (threads); the steps over
/// its parameter vectors (the shard sum, Adam) run in parallel only then.
pub fn sharded(rows: usize) -> bool {
    rows > shard_rows(rows)
}

/// The buffers of one shard, reused across minibatches.
#[derive(Clone, Debug, Default)]
pub struct Shard {
    /// The shard's observations when it gathers them itself (from a [`Prepared`] batch).
    x: Vec<f32>,
    pair_ws: PairWorkspace,
    actor_ws: Workspace,
    critic_ws: Workspace,
    d_out: Vec<f32>,
    d_value: Vec<f32>,
    actor_grad: Vec<f32>,
    critic_grad: Vec<f32>,
    /// One row's categorical log-probabilities and probabilities.
    logp: Vec<f32>,
    probs: Vec<f32>,
    d_log_std: Vec<f32>,
    std_dev: Vec<f32>,
    inv_var: Vec<f32>,
    sums: LossSums,
}

/// What [`loss_and_grad`] reuses across minibatches: the shards' buffers and the fused
/// first layers ([`FusedFirst`]).
#[derive(Clone, Debug, Default)]
pub struct GradScratch {
    shards: Vec<Shard>,
    fused: FusedFirst,
}

/// Where a minibatch's (normalised) observations are: contiguous, or rows of a batch each
/// shard gathers for itself (in parallel, and into a buffer its own core then reuses).
#[derive(Clone, Copy)]
enum Obs<'a> {
    Rows(&'a [f32]),
    Gather(&'a [f32], &'a [usize]),
}

const LN_2PI: f32 = 1.837_877_1;

/// The fused loss gradient of one minibatch: writes dLoss/dθ into `actor_grad` and
/// `critic_grad` (full flat lengths, overwritten) and returns the row sums of the terms.
#[allow(clippy::too_many_arguments)]
pub fn loss_and_grad(
    actor: &NetLayout,
    actor_params: &[f32],
    critic: &NetLayout,
    critic_params: &[f32],
    mb: &Minibatch,
    coefs: &LossCoefs,
    scratch: &mut GradScratch,
    actor_grad: &mut [f32],
    critic_grad: &mut [f32],
) -> LossSums {
    loss_and_grad_of(
        actor,
        actor_params,
        critic,
        critic_params,
        mb,
        Obs::Rows(&mb.obs),
        coefs,
        None,
        scratch,
        actor_grad,
        critic_grad,
    )
}

#[allow(clippy::too_many_arguments)]
fn loss_and_grad_of(
    actor: &NetLayout,
    actor_params: &[f32],
    critic: &NetLayout,
    critic_params: &[f32],
    mb: &Minibatch,
    obs: Obs,
    coefs: &LossCoefs,
    extra: Option<&dyn OutputLoss>,
    scratch: &mut GradScratch,
    actor_grad: &mut [f32],
    critic_grad: &mut [f32],
) -> LossSums {
    let rows = mb.rows;
    let per = shard_rows(rows);
    let count = rows.div_ceil(per).max(1);
    let GradScratch { shards, fused } = scratch;
    if shards.len() < count {
        shards.resize_with(count, Shard::default);
    }
    let fused = if FusedFirst::applies(actor, critic) {
        fused.load(actor, actor_params, critic, critic_params);
        Some(&*fused)
    } else {
        None
    };
    let inv_b = 1.0 / rows.max(1) as f32;
    let work = |(s, shard): (usize, &mut Shard)| {
        let start = s * per;
        let end = (start + per).min(rows);
        shard_grad(
            actor,
            actor_params,
            critic,
            critic_params,
            fused,
            mb,
            obs,
            coefs,
            extra,
            start..end,
            inv_b,
            shard,
        );
    };
    if count > 1 {
        shards[..count].par_iter_mut().enumerate().for_each(work);
    } else {
        shards[..1].iter_mut().enumerate().for_each(work);
    }
    let shards = &shards[..count];
    sum_shards(actor_grad, shards, |sh| &sh.actor_grad);
    sum_shards(critic_grad, shards, |sh| &sh.critic_grad);
    let mut sums = LossSums::default();
    for sh in shards {
        sums.add(&sh.sums);
    }
    sums
}

/// Elements per task of the parallel loops over a parameter vector (summing the shards'
/// gradients, Adam): each element's arithmetic is the same whatever the split, so the
/// results do not depend on the threads.
const PAR_CHUNK: usize = 8192;

/// `out = Σ grad(shard)`, in shard order, in parallel over chunks of the vector.
fn sum_shards(out: &mut [f32], shards: &[Shard], grad: impl Fn(&Shard) -> &Vec<f32> + Sync) {
    if let [one] = shards {
        // One thread's gradient: a copy, without waking the pool.
        out.copy_from_slice(&grad(one)[..out.len()]);
        return;
    }
    out.par_chunks_mut(PAR_CHUNK)
        .enumerate()
        .for_each(|(c, out)| {
            let at = c * PAR_CHUNK;
            let range = at..at + out.len();
            out.copy_from_slice(&grad(&shards[0])[range.clone()]);
            for sh in &shards[1..] {
                out.iter_mut()
                    .zip(&grad(sh)[range.clone()])
                    .for_each(|(g, s)| *g += s);
            }
        });
}

#[allow(clippy::too_many_arguments)]
fn shard_grad(
    actor: &NetLayout,
    ap: &[f32],
    critic: &NetLayout,
    cp: &[f32],
    fused: Option<&FusedFirst>,
    mb: &Minibatch,
    obs: Obs,
    c: &LossCoefs,
    extra: Option<&dyn OutputLoss>,
    range: std::ops::Range<usize>,
    inv_b: f32,
    sh: &mut Shard,
) {
    let rows = range.len();
    clear_grads(actor, critic, fused.is_some(), sh);
    let x = gather_rows(obs, range.clone(), actor.obs_size, &mut sh.x);
    let k = actor.out_size;
    let (out, values) = match fused {
        Some(f) => f.forward(actor, ap, critic, cp, x, rows, &mut sh.pair_ws),
        None => (
            actor.forward(ap, x, rows, &mut sh.actor_ws),
            critic.forward(cp, x, rows, &mut sh.critic_ws),
        ),
    };
    sh.d_out.clear();
    sh.d_out.resize(rows * k, 0.0);
    sh.d_value.clear();
    sh.d_value.resize(rows, 0.0);
    let g_ent = -c.ent_coef * inv_b;
    let log_std = actor.log_std.as_ref().map(|r| &ap[r.clone()]);
    let Shard {
        d_out,
        d_value,
        logp: logp_all,
        probs,
        d_log_std,
        std_dev,
        inv_var,
        sums,
        ..
    } = sh;
    d_log_std.clear();
    d_log_std.resize(if log_std.is_some() { k } else { 0 }, 0.0);
    // A Gaussian's std and 1/variance, once per shard rather than per row.
    std_dev.clear();
    inv_var.clear();
    if let Some(ls) = log_std {
        std_dev.extend(ls.iter().map(|l| l.exp()));
        inv_var.extend(ls.iter().map(|l| (-2.0 * l).exp()));
    }
    logp_all.resize(k, 0.0);
    probs.resize(k, 0.0);
    for r in 0..rows {
        let i = range.start + r;
        let o = &out[r * k..(r + 1) * k];
        let d = &mut d_out[r * k..(r + 1) * k];
        // log-probability and entropy of the new policy
        let (logp, ent) = match log_std {
            Some(ls) => gaussian_logp_entropy(&mb.actions[i * k..(i + 1) * k], o, std_dev, ls),
            None => categorical_logp_entropy(o, mb.actions[i] as usize, probs, logp_all),
        };
        let adv = mb.advantages[i];
        let logratio = logp - mb.old_log_probs[i];
        let (pg, g_logp) = policy_loss(c, adv, logp, logratio, inv_b, sums);
        sums.pg += f64::from(pg);
        sums.entropy += f64::from(ent);
        // gradients of log-probability and entropy with respect to the outputs
        if log_std.is_some() {
            let a = &mb.actions[i * k..(i + 1) * k];
            for j in 0..k {
                let inv_var = inv_var[j];
                let diff = a[j] - o[j];
                d[j] = g_logp * diff * inv_var;
                d_log_std[j] += g_logp * (diff * diff * inv_var - 1.0) + g_ent;
            }
        } else {
            let a = mb.actions[i] as usize;
            for j in 0..k {
                let (lpj, p) = (logp_all[j], probs[j]);
                let onehot = if j == a { 1.0 } else { 0.0 };
                d[j] = g_logp * (onehot - p) + g_ent * (-p * (lpj + ent));
            }
        }
        let (vl, g_v) = value_loss(c, values[r], mb.returns[i], mb.old_values[i]);
        sums.value += f64::from(vl);
        d_value[r] = g_v * c.vf_coef * inv_b;
    }
    // The extra term needs the batch rows: only gathered minibatches (the update's) have them.
    if let (Some(e), Obs::Gather(_, idx)) = (extra, obs) {
        sums.extra += e.add_grad(&idx[range.clone()], &out[..rows * k], inv_b, d_out);
    }
    match fused {
        Some(f) => f.backward(
            actor,
            ap,
            critic,
            cp,
            x,
            &mut sh.pair_ws,
            &sh.d_out,
            &sh.d_value,
            &mut sh.actor_grad,
            &mut sh.critic_grad,
        ),
        None => {
            actor.backward(ap, x, &mut sh.actor_ws, &sh.d_out, &mut sh.actor_grad);
            critic.backward(cp, x, &mut sh.critic_ws, &sh.d_value, &mut sh.critic_grad);
        }
    }
    if let Some(r) = &actor.log_std {
        sh.actor_grad[r.clone()].copy_from_slice(&sh.d_log_std);
    }
}

/// The shard's observation rows: a slice of the batch, or (a minibatch) its rows gathered
/// into `buf`.
fn gather_rows<'a>(
    obs: Obs<'a>,
    range: std::ops::Range<usize>,
    os: usize,
    buf: &'a mut Vec<f32>,
) -> &'a [f32] {
    match obs {
        Obs::Rows(o) => &o[range.start * os..range.end * os],
        Obs::Gather(o, idx) => {
            buf.clear();
            let idx = &idx[range];
            for (j, &i) in idx.iter().enumerate() {
                // The rows are scattered over a batch larger than the cache: ask for the
                // one after next while copying this one.
                if let Some(&n) = idx.get(j + 2) {
                    prefetch_row(&o[n * os..(n + 1) * os]);
                }
                buf.extend_from_slice(&o[i * os..(i + 1) * os]);
            }
            buf
        }
    }
}

/// Sizes the shard's gradients and zeroes what the backward pass does not write: the fused
/// path writes every gradient entry of the layers, so only a normaliser's (which stays 0) is
/// cleared (a log-std's is written after it); the unfused path adds, so all is cleared.
fn clear_grads(actor: &NetLayout, critic: &NetLayout, fused: bool, sh: &mut Shard) {
    sh.actor_grad.resize(actor.total, 0.0);
    sh.critic_grad.resize(critic.total, 0.0);
    if !fused {
        sh.actor_grad.iter_mut().for_each(|g| *g = 0.0);
        sh.critic_grad.iter_mut().for_each(|g| *g = 0.0);
    } else {
        for (net, g) in [(actor, &mut sh.actor_grad), (critic, &mut sh.critic_grad)] {
            if let Some((m, s)) = &net.norm {
                g[m.start..s.end].iter_mut().for_each(|g| *g = 0.0);
            }
        }
    }
    sh.sums = LossSums::default();
}

/// A diagonal Gaussian's log-probability of action `a` at mean `o`, and its entropy.
#[inline(always)]
fn gaussian_logp_entropy(a: &[f32], o: &[f32], std_dev: &[f32], log_std: &[f32]) -> (f32, f32) {
    let mut lp = 0.0f32;
    let mut h = 0.0f32;
    for j in 0..o.len() {
        let z = (a[j] - o[j]) / std_dev[j];
        lp += -0.5 * z * z - log_std[j] - 0.5 * LN_2PI;
        h += log_std[j] + 0.5 + 0.5 * LN_2PI;
    }
    (lp, h)
}

/// A categorical's log-probability of action `a` from logits `o`, and its entropy. Each
/// row's log-softmax and softmax are computed once (one `exp` per logit) into `logp` and
/// `probs`, kept for the gradient.
#[inline(always)]
fn categorical_logp_entropy(
    o: &[f32],
    a: usize,
    probs: &mut [f32],
    logp: &mut [f32],
) -> (f32, f32) {
    let max = o.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    let mut sum = 0.0f32;
    for (p, &z) in probs.iter_mut().zip(o) {
        *p = (z - max).exp();
        sum += *p;
    }
    let lse = max + sum.ln();
    let inv_sum = 1.0 / sum;
    let mut h = 0.0f32;
    for ((lp, p), &z) in logp.iter_mut().zip(probs.iter_mut()).zip(o) {
        *lp = z - lse;
        *p *= inv_sum;
        h -= *p * *lp;
    }
    (o[a] - lse, h)
}

/// One row's policy loss and its gradient with respect to the log-probability (scaled by
/// `inv_b`), with the KL and clip-fraction diagnostics added to `sums`.
#[inline(always)]
fn policy_loss(
    c: &LossCoefs,
    adv: f32,
    logp: f32,
    logratio: f32,
    inv_b: f32,
    sums: &mut LossSums,
) -> (f32, f32) {
    let ratio = logratio.exp();
    sums.old_approx_kl += f64::from(-logratio);
    sums.approx_kl += f64::from((ratio - 1.0) - logratio);
    match c.objective {
        Objective::ClippedSurrogate => {
            let pg1 = -adv * ratio;
            let pg2 = -adv * ratio.clamp(1.0 - c.clip_coef, 1.0 + c.clip_coef);
            if (ratio - 1.0).abs() > c.clip_coef {
                sums.clipped += 1.0;
            }
            if pg2 > pg1 {
                (pg2, 0.0)
            } else {
                (pg1, -adv * ratio * inv_b)
            }
        }
        Objective::PolicyGradient => (-adv * logp, -adv * inv_b),
    }
}

/// One row's value loss (CleanRL's, clipped around the old value if `clip_vloss`) and its
/// gradient with respect to the value.
#[inline(always)]
fn value_loss(c: &LossCoefs, v: f32, ret: f32, old: f32) -> (f32, f32) {
    let unclipped = (v - ret) * (v - ret);
    if !c.clip_vloss {
        return (0.5 * unclipped, v - ret);
    }
    let inside = (v - old).abs() < c.clip_coef;
    let vc = old + (v - old).clamp(-c.clip_coef, c.clip_coef);
    let clipped = (vc - ret) * (vc - ret);
    let g_c = if inside { vc - ret } else { 0.0 };
    if unclipped > clipped {
        (0.5 * unclipped, v - ret)
    } else if clipped > unclipped {
        (0.5 * clipped, g_c)
    } else {
        (0.5 * unclipped, 0.5 * ((v - ret) + g_c))
    }
}

/// Hints the CPU to start loading `row` into the cache (a no-op off x86-64).
#[inline(always)]
fn prefetch_row(row: &[f32]) {
    #[cfg(target_arch = "x86_64")]
    for line in row.chunks(16) {
        // SAFETY: a prefetch never faults, and the pointer is inside `row` anyway.
        unsafe {
            std::arch::x86_64::_mm_prefetch::<{ std::arch::x86_64::_MM_HINT_T0 }>(
                line.as_ptr().cast(),
            )
        };
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = row;
}

/// The same loss in candle (autograd reference): `obs` `[rows, obs_size]` go through the
/// mirrors (their own normalisers, if any); `advantages` are used as given.
#[allow(clippy::too_many_arguments)]
pub fn candle_loss(
    actor: &Mirror,
    critic: &Mirror,
    obs: &Tensor,
    actions: &[f32],
    old_log_probs: &[f32],
    advantages: &[f32],
    returns: &[f32],
    old_values: &[f32],
    c: &LossCoefs,
) -> candle_core::Result<Tensor> {
    let dev = actor.device();
    let dt = actor.dtype();
    let rows = obs.dim(0)?;
    let vec = |v: &[f32]| Tensor::from_slice(v, rows, dev)?.to_dtype(dt);
    let out = actor.forward(obs)?;
    let k = out.dim(1)?;
    let (logp, ent) = match actor.log_std() {
        Some(ls) => {
            let a = Tensor::from_slice(actions, (rows, k), dev)?.to_dtype(dt)?;
            let ls = ls.as_tensor().unsqueeze(0)?;
            let z = a.sub(&out)?.broadcast_div(&ls.exp()?)?;
            let lp = ((z.sqr()? * -0.5)?.broadcast_sub(&ls)? - 0.5 * f64::from(LN_2PI))?;
            let h = (ls + (0.5 + 0.5 * f64::from(LN_2PI)))?.sum_all()?;
            (lp.sum(1)?, h.broadcast_as(rows)?)
        }
        None => {
            let lse = out.log_sum_exp(1)?.unsqueeze(1)?;
            let logp_all = out.broadcast_sub(&lse)?;
            let idx: Vec<u32> = actions.iter().map(|&a| a as u32).collect();
            let idx = Tensor::from_vec(idx, (rows, 1), dev)?;
            let lp = logp_all.gather(&idx, 1)?.squeeze(1)?;
            let h = (logp_all.exp()? * &logp_all)?.sum(1)?.neg()?;
            (lp, h)
        }
    };
    let adv = vec(advantages)?;
    let ratio = (&logp - vec(old_log_probs)?)?.exp()?;
    let pg = match c.objective {
        Objective::ClippedSurrogate => {
            let cc = f64::from(c.clip_coef);
            let pg1 = (adv.neg()? * &ratio)?;
            let pg2 = (adv.neg()? * ratio.clamp(1.0 - cc, 1.0 + cc)?)?;
            pg1.maximum(&pg2)?.mean_all()?
        }
        Objective::PolicyGradient => (adv.neg()? * &logp)?.mean_all()?,
    };
    let v = critic.forward(obs)?.squeeze(1)?;
    let ret = vec(returns)?;
    let unclipped = v.sub(&ret)?.sqr()?;
    let vloss = if c.clip_vloss {
        let vo = vec(old_values)?;
        let cc = f64::from(c.clip_coef);
        let vc = (&vo + v.sub(&vo)?.clamp(-cc, cc)?)?;
        let clipped = vc.sub(&ret)?.sqr()?;
        (unclipped.maximum(&clipped)?.mean_all()? * 0.5)?
    } else {
        (unclipped.mean_all()? * 0.5)?
    };
    let ent = ent.mean_all()?;
    (pg - (ent * f64::from(c.ent_coef))?)? + (vloss * f64::from(c.vf_coef))?
}

/// What one update logs (one JSON line).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct UpdateLog {
    pub algorithm: String,
    /// The learner's global iteration (0-based).
    pub iteration: u64,
    pub learning_rate: f64,
    /// Steps in this batch and in the whole run.
    pub samples: u64,
    pub total_samples: u64,
    pub episodes: u64,
    pub mean_episode_return: f64,
    pub policy_loss: f64,
    pub value_loss: f64,
    pub entropy: f64,
    pub old_approx_kl: f64,
    pub approx_kl: f64,
    pub clip_fraction: f64,
    pub explained_variance: f64,
    /// The global gradient norm before clipping, averaged over minibatches.
    pub grad_norm: f64,
    pub epochs_run: usize,
    /// Rollout steps per second and gradient samples (rows x epochs) per second.
    pub rollout_steps_per_sec: f64,
    pub update_samples_per_sec: f64,
    /// Whole-iteration steps per second (rollout + update).
    pub samples_per_sec: f64,
}

/// A log sink that writes each update as a JSON line to `w` (errors are ignored: logs must
/// not stop training).
pub fn json_lines<W: Write>(mut w: W) -> impl FnMut(&UpdateLog) {
    move |log: &UpdateLog| {
        if let Ok(s) = serde_json::to_string(log) {
            let _ = writeln!(w, "{s}");
        }
    }
}

/// A prepared batch for the epochs: normalised observations and everything per step.
#[derive(Clone, Debug, Default)]
pub struct Prepared {
    pub rows: usize,
    pub obs_size: usize,
    pub action_size: usize,
    pub obs: Vec<f32>,
    pub actions: Vec<f32>,
    pub log_probs: Vec<f32>,
    pub advantages: Vec<f32>,
    pub returns: Vec<f32>,
    pub values: Vec<f32>,
}

/// What the epochs of one update tell.
#[derive(Clone, Copy, Debug, Default)]
pub struct EpochStats {
    pub sums: LossSums,
    pub rows: u64,
    pub grad_norm_sum: f64,
    pub steps: u64,
    pub epochs_run: usize,
    pub last_approx_kl: f64,
}

/// The optimisation settings shared by PPO and A2C.
#[derive(Clone, Debug)]
pub struct UpdateSettings {
    pub coefs: LossCoefs,
    pub epochs: usize,
    pub num_minibatches: usize,
    pub norm_adv: bool,
    /// [`PpoConfig::adv_std_floor`].
    pub adv_std_floor: f32,
    /// [`PpoConfig::log_std_min`].
    pub log_std_min: Option<f32>,
    pub max_grad_norm: f64,
    pub target_kl: Option<f64>,
    pub lr: f64,
    /// Step the critic only ([`PpoConfig::critic_warmup`]): the actor's gradient is left
    /// out of the norm clip, and its Adam step (and the log-std floor after it) is skipped.
    pub freeze_actor: bool,
}

/// Reusable buffers of an update.
#[derive(Clone, Debug, Default)]
pub struct UpdateBuffers {
    pub mb: Minibatch,
    pub scratch: GradScratch,
    pub actor_grad: Vec<f32>,
    pub critic_grad: Vec<f32>,
    perm: Vec<usize>,
}

/// The epochs over one batch: shuffles with `rng`, steps both Adams on every minibatch.
#[allow(clippy::too_many_arguments)]
pub fn run_epochs(
    actor: &NetLayout,
    actor_params: &mut [f32],
    actor_adam: &mut Adam,
    critic: &NetLayout,
    critic_params: &mut [f32],
    critic_adam: &mut Adam,
    data: &Prepared,
    s: &UpdateSettings,
    extra: Option<&dyn OutputLoss>,
    rng: &mut ChaCha8Rng,
    buf: &mut UpdateBuffers,
) -> EpochStats {
    let n = data.rows;
    let mut st = EpochStats::default();
    if n == 0 {
        return st;
    }
    let mb_size = n.div_ceil(s.num_minibatches.max(1));
    buf.actor_grad.resize(actor.total, 0.0);
    buf.critic_grad.resize(critic.total, 0.0);
    for _ in 0..s.epochs.max(1) {
        buf.perm.clear();
        buf.perm.extend(0..n);
        buf.perm.shuffle(rng);
        let mut epoch_kl = 0.0;
        let mut epoch_rows = 0.0;
        for chunk in buf.perm.chunks(mb_size) {
            gather(data, chunk, &mut buf.mb);
            if s.norm_adv && chunk.len() > 1 {
                normalise_advantages(&mut buf.mb.advantages, s.adv_std_floor);
            }
            let sums = loss_and_grad_of(
                actor,
                actor_params,
                critic,
                critic_params,
                &buf.mb,
                Obs::Gather(&data.obs, chunk),
                &s.coefs,
                extra,
                &mut buf.scratch,
                &mut buf.actor_grad,
                &mut buf.critic_grad,
            );
            if s.freeze_actor {
                buf.actor_grad.fill(0.0);
            }
            let norm = clip_global_norm(
                &mut [&mut buf.actor_grad[..], &mut buf.critic_grad[..]],
                s.max_grad_norm,
            );
            let parallel = sharded(chunk.len());
            if !s.freeze_actor {
                actor_adam.step(
                    actor_params,
                    &buf.actor_grad,
                    actor.trainable.clone(),
                    s.lr,
                    parallel,
                );
                if let (Some(min), Some(r)) = (s.log_std_min, &actor.log_std) {
                    for x in &mut actor_params[r.clone()] {
                        *x = x.max(min);
                    }
                }
            }
            critic_adam.step(
                critic_params,
                &buf.critic_grad,
                critic.trainable.clone(),
                s.lr,
                parallel,
            );
            st.sums.add(&sums);
            st.rows += chunk.len() as u64;
            st.grad_norm_sum += norm;
            st.steps += 1;
            epoch_kl += sums.approx_kl;
            epoch_rows += chunk.len() as f64;
        }
        st.epochs_run += 1;
        st.last_approx_kl = epoch_kl / epoch_rows;
        if let Some(t) = s.target_kl
            && st.last_approx_kl > t
        {
            break;
        }
    }
    st
}

fn gather(d: &Prepared, idx: &[usize], mb: &mut Minibatch) {
    let asz = d.action_size;
    mb.rows = idx.len();
    // The observations stay where they are: each shard gathers its own rows.
    mb.obs.clear();
    mb.actions.clear();
    mb.old_log_probs.clear();
    mb.advantages.clear();
    mb.returns.clear();
    mb.old_values.clear();
    for &i in idx {
        mb.actions
            .extend_from_slice(&d.actions[i * asz..(i + 1) * asz]);
        mb.old_log_probs.push(d.log_probs[i]);
        mb.advantages.push(d.advantages[i]);
        mb.returns.push(d.returns[i]);
        mb.old_values.push(d.values[i]);
    }
}

/// `(a - mean) / (max(std, std_floor) + 1e-8)` with the unbiased std, as
/// `torch.Tensor.std` (CleanRL's with `std_floor` 0).
pub fn normalise_advantages(a: &mut [f32], std_floor: f32) {
    let n = a.len() as f64;
    let mean = a.iter().map(|&x| f64::from(x)).sum::<f64>() / n;
    let var = a
        .iter()
        .map(|&x| (f64::from(x) - mean).powi(2))
        .sum::<f64>()
        / (n - 1.0).max(1.0);
    let (m, s) = (
        mean as f32,
        (var.sqrt().max(f64::from(std_floor)) + 1e-8) as f32,
    );
    a.iter_mut().for_each(|x| *x = (*x - m) / s);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::init::init_params;
    use candle_core::{DType, Device};
    use patrol_runtime::{Activation, Head, Layout};
    use rand::{Rng, SeedableRng};

    #[test]
    fn an_advantage_std_floor_caps_the_amplification_of_nearly_equal_advantages() {
        // A nearly deterministic return: differences of a few thousandths.
        let raw = [0.762f32, 0.767, 0.762, 0.767];
        let mut own = raw;
        normalise_advantages(&mut own, 0.0);
        let spread = own[1] - own[0];
        assert!(spread > 1.0, "CleanRL's: blown up to {spread}");
        let mut floored = raw;
        normalise_advantages(&mut floored, 0.05);
        let spread = floored[1] - floored[0];
        assert!(
            (spread - 0.1).abs() < 1e-3,
            "capped at 1/0.05 x 0.005: {spread}"
        );
        assert!(floored.iter().sum::<f32>().abs() < 1e-5, "still centred");
        // Where the std is above the floor, nothing changes.
        let wide = [-1.0f32, 0.5, 1.0, -0.5];
        let (mut a, mut b) = (wide, wide);
        normalise_advantages(&mut a, 0.0);
        normalise_advantages(&mut b, 0.05);
        assert_eq!(a, b);
    }

    /// A batch of `c`'s observations whose advantages reward the sampled actions less the
    /// further they are from the policy's mean.
    fn far_from_mean_batch(c: &Case, ap: &[f32], rng: &mut ChaCha8Rng) -> Prepared {
        let mirror = Mirror::new(&c.actor, ap, DType::F32).unwrap();
        let mut data = Prepared {
            rows: c.mb.rows,
            obs_size: 4,
            action_size: 2,
            obs: c.mb.obs.clone(),
            ..Prepared::default()
        };
        for o in c.mb.obs.chunks(4) {
            let d = mirror.distribution(o).unwrap();
            let (a, lp) = crate::player::sample(&d, rng);
            let (
                patrol_runtime::Action::Box(a),
                patrol_runtime::Distribution::Gaussian { mean, .. },
            ) = (a, d)
            else {
                unreachable!("a Gaussian policy")
            };
            let far: f32 = a.iter().zip(&mean).map(|(x, m)| (x - m).abs()).sum();
            data.actions.extend(&a);
            data.log_probs.push(lp);
            data.advantages.push(0.5 - far);
            data.returns.push(0.0);
            data.values.push(0.0);
        }
        data
    }

    fn gaussian_settings(log_std_min: Option<f32>, freeze_actor: bool) -> UpdateSettings {
        UpdateSettings {
            coefs: LossCoefs {
                ent_coef: 0.0,
                ..coefs(Objective::ClippedSurrogate)
            },
            epochs: 10,
            num_minibatches: 4,
            norm_adv: true,
            adv_std_floor: 0.0,
            log_std_min,
            max_grad_norm: 0.5,
            target_kl: None,
            lr: 0.05,
            freeze_actor,
        }
    }

    #[test]
    fn a_log_std_floor_holds_a_gaussian_policys_noise_up() {
        // Advantages that reward the sampled actions less the further they are from the
        // mean push the log std down; with a floor it stops there.
        let c = case(true, 64, 9);
        let (actor, critic) = (NetLayout::new(&c.actor), NetLayout::new(&c.critic));
        let r = actor.log_std.clone().unwrap();
        let run = |floor: Option<f32>| {
            let (mut ap, mut cp) = (c.ap.clone(), c.cp.clone());
            ap[r.clone()].iter_mut().for_each(|x| *x = -0.9);
            let mut rng = ChaCha8Rng::seed_from_u64(3);
            let data = far_from_mean_batch(&c, &ap, &mut rng);
            let s = gaussian_settings(floor, false);
            let (mut aa, mut ca) = (Adam::new(ap.len(), 1e-5), Adam::new(cp.len(), 1e-5));
            let mut buf = UpdateBuffers::default();
            run_epochs(
                &actor, &mut ap, &mut aa, &critic, &mut cp, &mut ca, &data, &s, None, &mut rng,
                &mut buf,
            );
            ap[r.clone()].to_vec()
        };
        let free = run(None);
        assert!(free.iter().all(|x| *x < -1.0), "the log std fell: {free:?}");
        let floored = run(Some(-1.0));
        assert!(
            floored.iter().all(|x| *x >= -1.0),
            "held at the floor: {floored:?}"
        );
        assert!(floored.contains(&-1.0), "and it was reached: {floored:?}");
    }

    #[test]
    fn a_frozen_actor_leaves_the_policy_alone_and_the_critic_learns_as_alone() {
        // The critic's steps with the actor frozen are those of an update whose actor
        // gradient is zero: the actor's gradient neither moves the policy nor shrinks the
        // critic's step through the shared norm clip.
        let c = case(true, 64, 9);
        let (actor, critic) = (NetLayout::new(&c.actor), NetLayout::new(&c.critic));
        let run = |freeze: bool, adv_scale: f32| {
            let (mut ap, mut cp) = (c.ap.clone(), c.cp.clone());
            let mut rng = ChaCha8Rng::seed_from_u64(3);
            let mut data = far_from_mean_batch(&c, &ap, &mut rng);
            data.advantages.iter_mut().for_each(|a| *a *= adv_scale);
            let s = UpdateSettings {
                norm_adv: false,
                ..gaussian_settings(None, freeze)
            };
            let (mut aa, mut ca) = (Adam::new(ap.len(), 1e-5), Adam::new(cp.len(), 1e-5));
            let mut buf = UpdateBuffers::default();
            run_epochs(
                &actor, &mut ap, &mut aa, &critic, &mut cp, &mut ca, &data, &s, None, &mut rng,
                &mut buf,
            );
            (ap, cp)
        };
        let (ap, cp) = run(true, 1.0);
        assert_eq!(ap, c.ap, "the policy is untouched");
        assert_ne!(cp, c.cp, "the critic learned");
        let (moved, _) = run(false, 1.0);
        assert_ne!(moved, c.ap, "unfrozen, the same batch moves the policy");
        // Zero advantages give the actor no gradient (and no entropy term): the critic's
        // steps are then the frozen run's, bit for bit.
        let (_, alone) = run(false, 0.0);
        assert_eq!(cp, alone);
    }

    #[test]
    fn configs_out_of_range_are_refused_field_by_field() {
        PpoConfig::default().check().unwrap();
        PpoConfig::patrol_toy().check().unwrap();
        crate::A2cConfig::default().check().unwrap();
        let bad = PpoConfig {
            num_minibatches: 0,
            gamma: 1.5,
            learning_rate: f64::NAN,
            max_grad_norm: f64::INFINITY, // allowed: no clipping
            target_kl: Some(-0.1),
            threads: Some(0),
            log_std_min: Some(5.0),
            obs_norm_prior: Some(-1.0),
            critic_warmup: Some(2_000_000),
            ..PpoConfig::default()
        };
        let e = bad.check().unwrap_err().to_string();
        for want in [
            "ppo.num_minibatches is 0, must be at least 1",
            "ppo.gamma is 1.5, must be in [0, 1]",
            "ppo.learning_rate is NaN",
            "ppo.target_kl is -0.1",
            "ppo.threads is 0",
            "ppo.log_std_min is 5, must be in [-20, 2]",
            "ppo.obs_norm_prior is -1, must be a sample count",
            "ppo.critic_warmup is 2000000, must be a number of iterations in 0..=1000000",
        ] {
            assert!(e.contains(want), "{want} missing from: {e}");
        }
        assert!(!e.contains("max_grad_norm"), "{e}");
        let bad = crate::A2cConfig {
            steps_per_env: 0,
            vf_coef: -1.0,
            ..crate::A2cConfig::default()
        };
        let e = bad.check().unwrap_err().to_string();
        assert!(
            e.contains("a2c.steps_per_env is 0") && e.contains("a2c.vf_coef is -1"),
            "{e}"
        );
    }

    #[test]
    fn gae_matches_a_hand_computed_case() {
        // Two episodes: [r=1, r=2 (done)], [r=3 (not done, bootstrap 0.5)].
        let (g, l) = (0.9, 0.8);
        let rewards = [1.0, 2.0, 3.0];
        let values = [0.5, 1.0, 2.0];
        let dones = [false, true, false];
        let (adv, ret) = gae(&rewards, &values, &dones, 0.5, g, l);
        let d2 = 3.0 + 0.9 * 0.5 - 2.0; // 1.45
        let d1 = 2.0 - 1.0; // terminal: 1.0
        let d0 = 1.0 + 0.9 * 1.0 - 0.5; // 1.4
        let a1 = d1;
        let a0 = d0 + 0.9 * 0.8 * a1; // 2.12
        let want = [a0, a1, d2];
        for (a, w) in adv.iter().zip(want) {
            assert!((f64::from(*a) - w).abs() < 1e-6, "{adv:?} vs {want:?}");
        }
        for i in 0..3 {
            assert!((ret[i] - (adv[i] + values[i])).abs() < 1e-7);
        }
    }

    struct Case {
        actor: Layout,
        critic: Layout,
        ap: Vec<f32>,
        cp: Vec<f32>,
        mb: Minibatch,
    }

    fn case(gaussian: bool, rows: usize, seed: u64) -> Case {
        case_with(gaussian, rows, seed, &[6])
    }

    /// `critic_hidden` empty: a critic without a hidden layer, whose first layer cannot be
    /// fused with the actor's (the unfused path).
    fn case_with(gaussian: bool, rows: usize, seed: u64, critic_hidden: &[u32]) -> Case {
        let head = if gaussian {
            Head::Gaussian {
                low: vec![-1.0; 2],
                high: vec![1.0; 2],
            }
        } else {
            Head::Categorical { n: 3 }
        };
        let actor = Layout::mlp(4, &[5, 3], Activation::Tanh, head);
        let critic = Layout::mlp(
            4,
            critic_hidden,
            Activation::Tanh,
            Head::Categorical { n: 1 },
        );
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut ap = init_params(&actor, seed, 1.0);
        let cp = init_params(&critic, seed + 1, 1.0);
        if let Some(r) = NetLayout::new(&actor).log_std {
            for i in r {
                ap[i] = rng.random_range(-0.5..0.3);
            }
        }
        let k = if gaussian { 2 } else { 1 };
        let mut mb = Minibatch {
            rows,
            ..Default::default()
        };
        let mirror = Mirror::new(&actor, &ap, DType::F32).unwrap();
        for _ in 0..rows {
            let o: Vec<f32> = (0..4).map(|_| rng.random_range(-2.0..2.0)).collect();
            mb.obs.extend(&o);
            let d = mirror.distribution(&o).unwrap();
            let (a, lp) = crate::player::sample(&d, &mut rng);
            match a {
                patrol_runtime::Action::Discrete(i) => mb.actions.push(i as f32),
                patrol_runtime::Action::Box(v) => mb.actions.extend(v),
            }
            // Old log-probs off by up to ±0.4: some ratios fall outside the clip range.
            mb.old_log_probs.push(lp + rng.random_range(-0.4..0.4));
            mb.advantages.push(rng.random_range(-1.5..1.5));
            mb.returns.push(rng.random_range(-1.0..1.0));
            mb.old_values.push(rng.random_range(-1.0..1.0));
        }
        assert_eq!(mb.actions.len(), rows * k);
        Case {
            actor,
            critic,
            ap,
            cp,
            mb,
        }
    }

    fn coefs(objective: Objective) -> LossCoefs {
        LossCoefs {
            objective,
            clip_coef: 0.2,
            clip_vloss: true,
            ent_coef: 0.05,
            vf_coef: 0.5,
        }
    }

    fn candle_grad(c: &Case, co: &LossCoefs, dt: DType, ap: &[f64], cp: &[f64]) -> (f64, Vec<f64>) {
        let a = Mirror::new_f64(&c.actor, ap, dt).unwrap();
        let cr = Mirror::new_f64(&c.critic, cp, dt).unwrap();
        let obs = Tensor::from_slice(&c.mb.obs, (c.mb.rows, 4), &Device::Cpu)
            .unwrap()
            .to_dtype(dt)
            .unwrap();
        let m = &c.mb;
        let loss = candle_loss(
            &a,
            &cr,
            &obs,
            &m.actions,
            &m.old_log_probs,
            &m.advantages,
            &m.returns,
            &m.old_values,
            co,
        )
        .unwrap();
        let grads = loss.backward().unwrap();
        let mut g = a.flat_grad(&grads).unwrap();
        g.extend(cr.flat_grad(&grads).unwrap());
        let l = loss
            .to_dtype(DType::F64)
            .unwrap()
            .to_scalar::<f64>()
            .unwrap();
        (l, g)
    }

    #[test]
    fn candle_loss_gradient_matches_finite_differences_in_f64() {
        for gaussian in [false, true] {
            for obj in [Objective::ClippedSurrogate, Objective::PolicyGradient] {
                let c = case(gaussian, 24, 3);
                let co = coefs(obj);
                let ap: Vec<f64> = c.ap.iter().map(|&x| f64::from(x)).collect();
                let cp: Vec<f64> = c.cp.iter().map(|&x| f64::from(x)).collect();
                let (_, g) = candle_grad(&c, &co, DType::F64, &ap, &cp);
                let h = 1e-6;
                let mut all: Vec<f64> = ap.iter().chain(&cp).copied().collect();
                for i in 0..all.len() {
                    let x = all[i];
                    let mut f = |v: f64| {
                        all[i] = v;
                        let (a, b) = all.split_at(ap.len());
                        candle_grad(&c, &co, DType::F64, a, b).0
                    };
                    let fd = (f(x + h) - f(x - h)) / (2.0 * h);
                    all[i] = x;
                    assert!(
                        (fd - g[i]).abs() < 1e-6 * (1.0 + g[i].abs()),
                        "param {i} (gaussian {gaussian}, {obj:?}): fd {fd} vs autograd {}",
                        g[i]
                    );
                }
            }
        }
    }

    #[test]
    fn fused_gradient_is_bit_identical_whatever_the_threads() {
        // Five shards of 256 rows and five of 512, the last one partial each time.
        for rows in [1100, 2100] {
            bit_identical_whatever_the_threads(rows);
        }
    }

    fn bit_identical_whatever_the_threads(rows: usize) {
        let c = case(false, rows, 7);
        let co = coefs(Objective::ClippedSurrogate);
        let (an, cn) = (NetLayout::new(&c.actor), NetLayout::new(&c.critic));
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| {
                let (mut ga, mut gc) = (vec![0.0; an.total], vec![0.0; cn.total]);
                let sums = loss_and_grad(
                    &an,
                    &c.ap,
                    &cn,
                    &c.cp,
                    &c.mb,
                    &co,
                    &mut GradScratch::default(),
                    &mut ga,
                    &mut gc,
                );
                let bits: Vec<u32> = ga.iter().chain(&gc).map(|x| x.to_bits()).collect();
                (bits, sums.pg.to_bits(), sums.value.to_bits())
            })
        };
        let one = run(1);
        assert_eq!(one, run(2));
        assert_eq!(one, run(3));
    }

    #[test]
    fn fused_gradient_matches_candle_autograd() {
        for gaussian in [false, true] {
            for (obj, critic_hidden) in [
                (Objective::ClippedSurrogate, &[6][..]),
                (Objective::PolicyGradient, &[6]),
                (Objective::ClippedSurrogate, &[]),
            ] {
                // 600 rows: three shards, the last one partial.
                let c = case_with(gaussian, 600, 5, critic_hidden);
                let (an, cn) = (NetLayout::new(&c.actor), NetLayout::new(&c.critic));
                assert_eq!(FusedFirst::applies(&an, &cn), !critic_hidden.is_empty());
                let co = coefs(obj);
                let ap: Vec<f64> = c.ap.iter().map(|&x| f64::from(x)).collect();
                let cp: Vec<f64> = c.cp.iter().map(|&x| f64::from(x)).collect();
                let (loss, want) = candle_grad(&c, &co, DType::F64, &ap, &cp);
                let mut ga = vec![0.0; an.total];
                let mut gc = vec![0.0; cn.total];
                let sums = loss_and_grad(
                    &an,
                    &c.ap,
                    &cn,
                    &c.cp,
                    &c.mb,
                    &co,
                    &mut GradScratch::default(),
                    &mut ga,
                    &mut gc,
                );
                let n = c.mb.rows as f64;
                let fused_loss = sums.pg / n - 0.05 * sums.entropy / n + 0.5 * sums.value / n;
                assert!((fused_loss - loss).abs() < 1e-5, "{fused_loss} vs {loss}");
                let got: Vec<f64> = ga.iter().chain(&gc).map(|&x| f64::from(x)).collect();
                let scale = want.iter().fold(0.0f64, |m, x| m.max(x.abs()));
                for (i, (g, w)) in got.iter().zip(&want).enumerate() {
                    assert!(
                        (g - w).abs() < 1e-4 * scale,
                        "param {i} (gaussian {gaussian}, {obj:?}, critic {critic_hidden:?}): fused {g} vs candle {w}"
                    );
                }
            }
        }
    }
}
