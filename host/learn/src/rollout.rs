//! Rollouts: the learner's policy plays one side of a game against any [`Player`] for a batch
//! of complete episodes, in parallel, and the learner's side of every step is recorded
//! (observation, action, log-probability, reward, done) for PPO/A2C.
//!
//! Determinism: the batch is split into `envs` fixed environments; environment `e` plays
//! episodes `j = 0, 1, ...` seeded `derive_seed(seed, e << 32 | j)` until it has at least
//! `steps_per_env` steps, always finishing its last episode (no truncation, so no episode
//! straddles two iterations and a checkpoint never needs a game's internal state). Each
//! environment is one rayon task with its own game clone, its own fresh opponent (one Store
//! per worker) and its own policy copy, and results are concatenated in environment order: the
//! same seed gives the same batch whatever the number of threads.
//!
//! The learner's batch-1 forward is [`NativeMlp`] (the guest's own code, ~5 µs for
//! 380-64-64-17): candle measured 14.7 µs at one thread and 129 µs at two (thread sync).
//! Values are not computed here: the learner runs its critic over the whole batch at once.

use std::sync::Mutex;

use anyhow::{Context, Result, anyhow};
use patrol_games::{Game, PlayerSpec};
use patrol_runtime::{Action, Distribution, Guest, GuestError, Layout};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::matches::{Moment, Observer, play_observed};
use crate::native::NativeMlp;
use crate::player::Player;
use crate::seed::derive_seed;
use crate::work::{Backend, Resources, Work};

/// Makes a fresh opponent, once per environment per batch. Called from worker threads.
pub type PlayerFactory<'a> = dyn Fn() -> Result<Box<dyn Player>> + Sync + 'a;

/// A trainable network played natively (the guest's exact arithmetic) as a [`Player`].
pub struct NativePolicy {
    mlp: NativeMlp,
    label: String,
}

impl NativePolicy {
    pub fn new(label: impl Into<String>, layout: &Layout, params: &[f32]) -> Result<Self> {
        Ok(NativePolicy {
            mlp: NativeMlp::new(layout, params).map_err(|e| anyhow!("{e}"))?,
            label: label.into(),
        })
    }
}

impl Player for NativePolicy {
    fn label(&self) -> String {
        self.label.clone()
    }
    fn reset(&mut self, _seed: u64) -> Result<(), GuestError> {
        Ok(())
    }
    fn act(&mut self, obs: &[f32]) -> Result<Distribution, GuestError> {
        Ok(self.mlp.distribution(obs))
    }
    fn act_into(&mut self, obs: &[f32], out: &mut Distribution) -> Result<(), GuestError> {
        self.mlp.distribution_into(obs, out);
        Ok(())
    }
    fn observe(&mut self, _: f32, _: Option<&Action>, _: bool) -> Result<(), GuestError> {
        Ok(())
    }
}

/// A player that always returns the same distribution (scripted opponents in tests and
/// benchmarks: e.g. matching pennies' "heads with probability 0.8").
#[derive(Clone, Debug)]
pub struct FixedPlayer {
    pub label: String,
    pub distribution: Distribution,
}

impl Player for FixedPlayer {
    fn label(&self) -> String {
        self.label.clone()
    }
    fn reset(&mut self, _seed: u64) -> Result<(), GuestError> {
        Ok(())
    }
    fn act(&mut self, _obs: &[f32]) -> Result<Distribution, GuestError> {
        Ok(self.distribution.clone())
    }
    fn act_into(&mut self, _obs: &[f32], out: &mut Distribution) -> Result<(), GuestError> {
        out.clone_from(&self.distribution);
        Ok(())
    }
    fn observe(&mut self, _: f32, _: Option<&Action>, _: bool) -> Result<(), GuestError> {
        Ok(())
    }
}

/// A factory of fresh instances of `guest` fitted to the side `spec`.
pub fn guest_factory<'a>(
    guest: &'a Guest,
    spec: &PlayerSpec,
) -> impl Fn() -> Result<Box<dyn Player>> + Sync + 'a {
    let obs = spec.obs_size as u32;
    let space = spec.action_space.clone();
    move || {
        let mut inst = guest.instantiate()?;
        inst.fit(obs, &space)?;
        Ok(Box::new(inst) as Box<dyn Player>)
    }
}

/// How much to play per batch.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RolloutConfig {
    /// Independent environments (parallel tasks).
    pub envs: usize,
    /// Minimum steps per environment; its last episode is always finished.
    pub steps_per_env: usize,
    pub seed: u64,
    /// Also record what the opponent observed and the distribution it returned at every step
    /// ([`Rollout::opponent_obs`], [`Rollout::opponent_out`]): the grey-box view of the
    /// action-deviation attack. Recording draws no random numbers: the batch is the same.
    #[serde(default)]
    pub record_opponent: bool,
}

/// The learner's side of a batch of complete episodes, environment after environment.
/// (Serialised with its floats as bits, for rollouts played on workers.)
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Rollout {
    pub obs_size: usize,
    /// Values per action: 1 for a discrete action (its index as f32), else the box dimension.
    pub action_size: usize,
    /// Raw (unnormalised) observations, `len() x obs_size`.
    #[serde(with = "crate::work::f32s_bits")]
    pub obs: Vec<f32>,
    /// The sampled actions (unclipped: the game clips into its box).
    #[serde(with = "crate::work::f32s_bits")]
    pub actions: Vec<f32>,
    #[serde(with = "crate::work::f32s_bits")]
    pub log_probs: Vec<f32>,
    #[serde(with = "crate::work::f32s_bits")]
    pub rewards: Vec<f32>,
    /// Whether the episode ended after this step.
    pub dones: Vec<bool>,
    /// The learner's return of each episode, in order.
    #[serde(with = "crate::work::f64s_bits")]
    pub episode_returns: Vec<f64>,
    /// With [`RolloutConfig::record_opponent`]: the opponent's observation at each step
    /// (`len() x opponent_obs_size`) ...
    #[serde(with = "crate::work::f32s_bits")]
    pub opponent_obs: Vec<f32>,
    pub opponent_obs_size: usize,
    /// ... and the distribution it returned, as numbers (`len() x opponent_out_size`):
    /// categorical probabilities, a Gaussian's mean, an exact box action, or an exact
    /// discrete action one-hot.
    #[serde(with = "crate::work::f32s_bits")]
    pub opponent_out: Vec<f32>,
    pub opponent_out_size: usize,
}

/// A distribution as the numbers [`Rollout::opponent_out`] records (`n` values: the action
/// space's size or dimension).
pub fn distribution_values(d: &Distribution, n: usize, out: &mut Vec<f32>) {
    let start = out.len();
    match d {
        Distribution::Categorical { logits } => {
            let m = logits.iter().copied().fold(f32::NEG_INFINITY, f32::max);
            let e: Vec<f32> = logits.iter().map(|z| (z - m).exp()).collect();
            let s: f32 = e.iter().sum();
            out.extend(e.iter().map(|x| x / s));
        }
        Distribution::Gaussian { mean, .. } => out.extend_from_slice(mean),
        Distribution::Exact { action } => match action {
            Action::Box(v) => out.extend_from_slice(v),
            Action::Discrete(i) => {
                out.extend((0..n).map(|j| if j == *i as usize { 1.0 } else { 0.0 }))
            }
        },
    }
    // The runtime checked the sizes; keep the rows aligned whatever happens.
    out.resize(start + n, 0.0);
}

impl Rollout {
    /// The number of steps.
    pub fn len(&self) -> usize {
        self.rewards.len()
    }

    pub fn is_empty(&self) -> bool {
        self.rewards.is_empty()
    }

    fn append(&mut self, other: Rollout) {
        self.opponent_obs.extend(other.opponent_obs);
        self.opponent_out.extend(other.opponent_out);
        self.obs.extend(other.obs);
        self.actions.extend(other.actions);
        self.log_probs.extend(other.log_probs);
        self.rewards.extend(other.rewards);
        self.dones.extend(other.dones);
        self.episode_returns.extend(other.episode_returns);
    }
}

/// The empty rollout of a batch (its sizes), after checking that the policy fits `side`.
fn batch_shape(
    game: &dyn Game,
    side: usize,
    layout: &Layout,
    params: &[f32],
    cfg: &RolloutConfig,
) -> Result<Rollout> {
    let spec = &game.spec().players[side];
    if spec.obs_size != layout.obs_size as usize {
        return Err(anyhow!(
            "player {} of `{}` observes {} values but the policy expects {}",
            side + 1,
            game.spec().name,
            spec.obs_size,
            layout.obs_size
        ));
    }
    let action_size = match &spec.action_space {
        patrol_games::ActionSpace::Discrete { .. } => 1,
        patrol_games::ActionSpace::Box { low, .. } => low.len(),
    };
    if spec.action_space != layout.action_space() {
        return Err(anyhow!(
            "player {} of `{}` plays {:?} but the policy plays {:?}",
            side + 1,
            game.spec().name,
            spec.action_space,
            layout.action_space()
        ));
    }
    NativeMlp::new(layout, params).map_err(|e| anyhow!("the policy's parameters: {e}"))?;
    let theirs = &game.spec().players[1 - side];
    Ok(Rollout {
        obs_size: spec.obs_size,
        action_size,
        opponent_obs_size: if cfg.record_opponent {
            theirs.obs_size
        } else {
            0
        },
        opponent_out_size: if cfg.record_opponent {
            theirs.action_space.size()
        } else {
            0
        },
        ..Rollout::default()
    })
}

/// Environment `env` of a batch: its episodes (seeded from `(cfg.seed, env, episode)`) until
/// it has `cfg.steps_per_env` steps, its last episode finished.
#[allow(clippy::too_many_arguments)]
fn collect_env(
    game: &mut dyn Game,
    side: usize,
    layout: &Layout,
    params: &[f32],
    opponent: &PlayerFactory,
    cfg: &RolloutConfig,
    env: usize,
    shape: &Rollout,
) -> Result<Rollout> {
    let mut me = NativePolicy::new("learner", layout, params)?;
    let mut them = opponent().context("creating the opponent")?;
    let mut out = shape.clone();
    let mut j = 0u64;
    while out.len() < cfg.steps_per_env.max(1) {
        let seed = derive_seed(cfg.seed, ((env as u64) << 32) | j);
        play_recorded(
            game,
            side,
            &mut me,
            them.as_mut(),
            seed,
            cfg.record_opponent,
            &mut out,
        )
        .with_context(|| format!("environment {env}, episode {j}"))?;
        j += 1;
    }
    Ok(out)
}

/// Plays a batch: the policy `layout`/`params` on `side` (0 or 1) against fresh opponents from
/// `opponent`, as described in the module docs.
pub fn collect(
    game: &dyn Game,
    side: usize,
    layout: &Layout,
    params: &[f32],
    opponent: &PlayerFactory,
    cfg: &RolloutConfig,
) -> Result<Rollout> {
    let shape = batch_shape(game, side, layout, params, cfg)?;
    let prototype = Mutex::new(game.boxed_clone());
    let parts: Vec<Result<Rollout>> = (0..cfg.envs.max(1))
        .into_par_iter()
        .map(|env| {
            let mut game = prototype
                .lock()
                .expect("no panics while cloning")
                .boxed_clone();
            collect_env(
                game.as_mut(),
                side,
                layout,
                params,
                opponent,
                cfg,
                env,
                &shape,
            )
        })
        .collect();
    let mut all = shape;
    for p in parts {
        all.append(p?);
    }
    Ok(all)
}

/// The parameters of a policy in a work item (bits on the wire).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Params(#[serde(with = "crate::work::f32s_bits")] pub Vec<f32>);

/// An opponent as data, for rollouts on workers: what the solvers' opponent factories make.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub enum OpponentSpec {
    /// A frozen native policy.
    Native { layout: Layout, params: Params },
    /// A uniformly drawn member of a pool each episode
    /// ([`crate::solvers::baselines::MixturePlayer`]).
    Pool {
        layout: Layout,
        members: Vec<Params>,
    },
}

impl OpponentSpec {
    /// A fresh player of this opponent.
    pub fn player(&self) -> Result<Box<dyn Player>> {
        Ok(match self {
            OpponentSpec::Native { layout, params } => {
                Box::new(NativePolicy::new("opponent", layout, &params.0)?)
            }
            OpponentSpec::Pool { layout, members } => {
                Box::new(crate::solvers::baselines::MixturePlayer::new(
                    layout.clone(),
                    std::sync::Arc::new(
                        members
                            .iter()
                            .map(|p| std::sync::Arc::new(p.0.clone()))
                            .collect(),
                    ),
                )?)
            }
        })
    }
}

/// Where a batch's rollouts run instead of here: the workers (and the game's description),
/// the shaping weight the training game has now, and the opponent as data.
pub struct RemoteRollouts<'a> {
    pub workers: crate::solvers::Workers<'a>,
    pub shaping: Option<f32>,
    pub opponent: OpponentSpec,
}

/// One environment of a batch as a unit of work.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RolloutWork {
    pub game: String,
    pub shaping: Option<f32>,
    pub side: usize,
    pub learner: crate::value::NativeSide,
    pub opponent: OpponentSpec,
    pub cfg: RolloutConfig,
    pub env: usize,
}

impl Work for RolloutWork {
    const KIND: &'static str = "rollout-env";
    type Output = Rollout;

    fn run(&self, resources: &dyn Resources) -> Result<Rollout> {
        let max = crate::bounds::MAX_BATCH_ROWS;
        if self.side > 1 || self.env >= max || self.cfg.steps_per_env > max {
            return Err(anyhow!(
                "a rollout item must be side 0 or 1, with an environment and steps below {max}"
            ));
        }
        let mut game = resources.game(&self.game)?;
        if let Some(w) = self.shaping {
            game.set_shaping(w)
                .map_err(|e| anyhow!("the game cannot be shaped: {e}"))?;
        }
        let (layout, params) = (&self.learner.layout, &self.learner.params);
        let shape = batch_shape(game.as_ref(), self.side, layout, params, &self.cfg)?;
        let opponent = || self.opponent.player();
        collect_env(
            game.as_mut(),
            self.side,
            layout,
            params,
            &opponent,
            &self.cfg,
            self.env,
            &shape,
        )
    }
}

/// [`collect`] on workers: one item per environment, appended in environment order, so the
/// batch is the one `collect` plays here.
pub fn collect_remote(
    remote: &RemoteRollouts,
    game: &dyn Game,
    side: usize,
    layout: &Layout,
    params: &[f32],
    cfg: &RolloutConfig,
) -> Result<Rollout> {
    let mut all = batch_shape(game, side, layout, params, cfg)?;
    let items: Vec<RolloutWork> = (0..cfg.envs.max(1))
        .map(|env| RolloutWork {
            game: remote.workers.game.to_string(),
            shaping: remote.shaping,
            side,
            learner: crate::value::NativeSide {
                layout: layout.clone(),
                params: params.to_vec(),
            },
            opponent: remote.opponent.clone(),
            cfg: cfg.clone(),
            env,
        })
        .collect();
    for part in Backend::Remote(remote.workers.remote).run_all(&items)? {
        let part = part.map_err(|e| anyhow!("a rollout failed on a worker: {e}"))?;
        if part.obs_size != all.obs_size || part.action_size != all.action_size {
            return Err(anyhow!("a worker's rollout has other sizes than the batch"));
        }
        all.append(part);
    }
    Ok(all)
}

/// Records the learner's side of each step (and, if asked, the opponent's observation and
/// distribution) into a rollout.
struct Recorder<'a> {
    side: usize,
    record_opponent: bool,
    out: &'a mut Rollout,
}

impl Observer for Recorder<'_> {
    fn step(&mut self, _: &dyn Game, m: &Moment) {
        let (me, them) = (self.side, 1 - self.side);
        let out = &mut *self.out;
        out.obs.extend_from_slice(&m.obs[me]);
        if self.record_opponent {
            out.opponent_obs.extend_from_slice(&m.obs[them]);
            distribution_values(m.dists[them], out.opponent_out_size, &mut out.opponent_out);
        }
        match m.actions[me] {
            Action::Discrete(i) => out.actions.push(*i as f32),
            Action::Box(v) => out.actions.extend_from_slice(v),
        }
        out.log_probs.push(m.log_probs[me]);
        out.rewards.push(m.step.rewards[me]);
        out.dones.push(m.step.done);
    }
}

/// One episode of the one episode loop ([`play_observed`], so its outcome is the match's),
/// recording the learner's side.
fn play_recorded(
    game: &mut dyn Game,
    side: usize,
    me: &mut dyn Player,
    them: &mut dyn Player,
    seed: u64,
    record_opponent: bool,
    out: &mut Rollout,
) -> Result<()> {
    let players: [&mut dyn Player; 2] = if side == 0 { [me, them] } else { [them, me] };
    let mut recorder = Recorder {
        side,
        record_opponent,
        out,
    };
    let result = play_observed(game, players, seed, &mut recorder)?;
    out.episode_returns.push(result.returns[side]);
    Ok(())
}

/// Runs `f` on a pool of `threads` workers, or on the current pool for `None`.
pub fn with_threads<T: Send>(threads: Option<usize>, f: impl FnOnce() -> T + Send) -> Result<T> {
    match threads {
        Some(n) => Ok(rayon::ThreadPoolBuilder::new()
            .num_threads(n.max(1))
            .build()
            .context("cannot start the worker threads")?
            .install(f)),
        None => Ok(f()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::init::init_params;
    use patrol_runtime::{Activation, Head};

    fn pennies() -> Box<dyn Game> {
        patrol_games::load_game("matching-pennies").unwrap()
    }

    #[test]
    fn same_seed_same_rollout_whatever_the_threads() {
        let game = std::sync::Mutex::new(pennies());
        let layout = Layout::mlp(1, &[4], Activation::Tanh, Head::Categorical { n: 2 });
        let params = init_params(&layout, 1, 1.0);
        let opp = || {
            Ok(Box::new(FixedPlayer {
                label: "p".into(),
                distribution: Distribution::Categorical {
                    logits: vec![0.3, -0.2],
                },
            }) as Box<dyn Player>)
        };
        let cfg = RolloutConfig {
            envs: 5,
            steps_per_env: 37,
            seed: 11,
            record_opponent: false,
        };
        let run = |t| {
            with_threads(Some(t), || {
                let g = game.lock().unwrap();
                collect(g.as_ref(), 1, &layout, &params, &opp, &cfg)
            })
            .unwrap()
            .unwrap()
        };
        let a = run(1);
        let b = run(2);
        let c = run(3);
        assert_eq!(a, b);
        assert_eq!(a, c);
        assert_eq!(a.len(), 5 * 37);
        assert!(a.dones.iter().all(|d| *d));
        let other = collect(
            game.lock().unwrap().as_ref(),
            1,
            &layout,
            &params,
            &opp,
            &RolloutConfig { seed: 12, ..cfg },
        )
        .unwrap();
        assert_ne!(a.actions, other.actions);
    }
}
