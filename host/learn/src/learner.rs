//! [`Learner`]: what the solvers (PATROL, self-play, fictitious play) train. It holds one
//! policy (a guest's layout and flat parameters), its host-side critic, both Adam states, the
//! running observation statistics, its generator and its iteration count, and trains against
//! any opponent with PPO ([`Learner::train_against`]) or A2C ([`Learner::train_a2c_against`]).
//!
//! ```ignore
//! let mut l = Learner::from_guest(&mut instance, seed)?;       // parity-checked mirror
//! l.train_against(game, 0, &opponents, 10, &PpoConfig::patrol_toy(), seed, &mut |_| {})?;
//! instance.set_params(&l.params())?;                           // write back into the guest
//! ```
//!
//! Determinism: iteration `t` of a learner (its global count, across calls and checkpoints)
//! rolls out with seed `derive_seed(seed, t)` and shuffles minibatches with the learner's own
//! generator, so `train(2); train(2)` equals `train(4)` and a resumed checkpoint equals the
//! uninterrupted run, bit for bit, whatever the number of threads.

use std::sync::Mutex;
use std::time::Instant;

use anyhow::{Result, anyhow};
use patrol_games::Game;
use patrol_runtime::{Activation, Head, Instance, Layout};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::a2c::A2cConfig;
use crate::init::{ACTOR_OUTPUT_GAIN, init_params};
use crate::net::{Adam, NetLayout};
use crate::ppo::{
    LossCoefs, Objective, OutputLoss, PpoConfig, Prepared, UpdateBuffers, UpdateLog,
    UpdateSettings, explained_variance, gae, run_epochs,
};
use crate::rollout::{PlayerFactory, RemoteRollouts, Rollout, RolloutConfig, collect};
use crate::seed::derive_seed;

/// gym's `RunningMeanStd` (count starts at 1e-4), merged batch by batch.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunningMeanStd {
    #[serde(with = "crate::checkpoint::f64_bits")]
    pub mean: Vec<f64>,
    #[serde(with = "crate::checkpoint::f64_bits")]
    pub var: Vec<f64>,
    #[serde(with = "crate::checkpoint::f64_bit")]
    pub count: f64,
}

impl RunningMeanStd {
    pub fn new(n: usize) -> Self {
        RunningMeanStd {
            mean: vec![0.0; n],
            var: vec![1.0; n],
            count: 1e-4,
        }
    }

    /// Absorbs `rows` observations (row-major).
    pub fn update(&mut self, obs: &[f32]) {
        let n = self.mean.len();
        let rows = obs.len() / n.max(1);
        if rows == 0 {
            return;
        }
        let bc = rows as f64;
        let mut bm = vec![0.0f64; n];
        for row in obs.chunks_exact(n) {
            bm.iter_mut()
                .zip(row)
                .for_each(|(m, &x)| *m += f64::from(x));
        }
        bm.iter_mut().for_each(|m| *m /= bc);
        let mut bv = vec![0.0f64; n];
        for row in obs.chunks_exact(n) {
            bv.iter_mut()
                .zip(row.iter().zip(&bm))
                .for_each(|(v, (&x, m))| *v += (f64::from(x) - m).powi(2));
        }
        bv.iter_mut().for_each(|v| *v /= bc);
        let tot = self.count + bc;
        for i in 0..n {
            let delta = bm[i] - self.mean[i];
            let m2 = self.var[i] * self.count + bv[i] * bc + delta * delta * self.count * bc / tot;
            self.mean[i] += delta * bc / tot;
            self.var[i] = m2 / tot;
        }
        self.count = tot;
    }

    /// Writes mean and `sqrt(var + 1e-8)` into a policy's normaliser parameters.
    pub fn write_into(&self, net: &NetLayout, params: &mut [f32]) {
        if let Some((m, s)) = &net.norm {
            for (i, (mean, var)) in self.mean.iter().zip(&self.var).enumerate() {
                params[m.start + i] = *mean as f32;
                params[s.start + i] = (var + 1e-8).sqrt() as f32;
            }
        }
    }
}

/// An extra loss of a training run ([`Learner::train_against_with`]): it sees each batch
/// (with the opponent recorded) before the update's epochs, then adds its term to every
/// minibatch's gradient ([`OutputLoss`]).
pub trait BatchLoss: OutputLoss {
    /// Called with each batch before its update; `iteration` is the learner's global one.
    fn prepare(&mut self, batch: &Rollout, iteration: u64) -> Result<()>;
}

/// A policy being trained, with everything needed to continue exactly.
#[derive(Clone, Debug)]
pub struct Learner {
    pub(crate) layout: Layout,
    pub(crate) actor_net: NetLayout,
    pub(crate) actor: Vec<f32>,
    pub(crate) critic_layout: Layout,
    pub(crate) critic_net: NetLayout,
    pub(crate) critic: Vec<f32>,
    pub(crate) actor_adam: Adam,
    pub(crate) critic_adam: Adam,
    pub(crate) obs_rms: Option<RunningMeanStd>,
    pub(crate) rng: ChaCha8Rng,
    pub(crate) iteration: u64,
    pub(crate) total_samples: u64,
}

/// What a training call returns.
#[derive(Clone, Debug, Default, Serialize)]
pub struct TrainStats {
    pub iterations: u32,
    pub samples: u64,
    /// The mean episode return of the last iteration's batch.
    pub last_mean_return: f64,
    pub logs: Vec<UpdateLog>,
}

/// A dense shaping weight annealed to 0: `w0` at `progress` 0, falling linearly to 0 at
/// `progress = fraction` (0 from the start when `fraction` is 0), as gym-compete's and Gleave
/// et al.'s training anneal their dense reward.
pub fn annealed_weight(w0: f32, fraction: f64, progress: f64) -> f32 {
    if fraction > 0.0 {
        (f64::from(w0) * (1.0 - progress / fraction)).max(0.0) as f32
    } else {
        0.0
    }
}

/// The default critic of a policy: the actor's hidden layers (and their activation) with one
/// output; bias-only (a learned scalar) when the actor has no layers, as in the toy games.
pub fn default_critic(layout: &Layout) -> Layout {
    let head = Head::Categorical { n: 1 };
    if layout.layers.is_empty() {
        return Layout {
            obs_size: layout.obs_size,
            layers: vec![],
            head,
            obs_normalization: false,
            obs_clip: layout.obs_clip,
        };
    }
    let hidden: Vec<u32> = layout.layers[..layout.layers.len() - 1]
        .iter()
        .map(|l| l.outputs)
        .collect();
    let act = layout
        .layers
        .first()
        .map(|l| l.activation)
        .unwrap_or(Activation::Tanh);
    Layout::mlp(layout.obs_size, &hidden, act, head)
}

impl Learner {
    /// A fresh policy of `layout` with CleanRL's orthogonal initialisation (actor output gain
    /// 0.01, critic output gain 1), and the [`default_critic`].
    pub fn new(layout: Layout, seed: u64) -> Result<Self> {
        let params = init_params(&layout, seed, ACTOR_OUTPUT_GAIN);
        Self::from_params(layout, params, seed)
    }

    /// A learner that starts from given actor parameters (a guest's, or a solver's chosen
    /// start such as the toy games' 3.5).
    pub fn from_params(layout: Layout, params: Vec<f32>, seed: u64) -> Result<Self> {
        let critic_layout = default_critic(&layout);
        let critic = init_params(&critic_layout, derive_seed(seed, 1), 1.0);
        Self::with_critic(layout, params, critic_layout, critic, seed)
    }

    /// Full control over the critic (any layout with a one-output categorical head, whose
    /// single "logit" is the value).
    pub fn with_critic(
        layout: Layout,
        params: Vec<f32>,
        critic_layout: Layout,
        critic: Vec<f32>,
        seed: u64,
    ) -> Result<Self> {
        if params.len() != layout.param_count() {
            return Err(anyhow!(
                "the layout needs {} parameters but {} were given",
                layout.param_count(),
                params.len()
            ));
        }
        if critic_layout.head_size() != 1 || critic_layout.obs_size != layout.obs_size {
            return Err(anyhow!(
                "the critic must observe {} values and have one output",
                layout.obs_size
            ));
        }
        if critic.len() != critic_layout.param_count() {
            return Err(anyhow!("the critic's parameters do not fit its layout"));
        }
        let actor_net = NetLayout::new(&layout);
        let critic_net = NetLayout::new(&critic_layout);
        let obs_rms = layout.obs_normalization.then(|| {
            let mut r = RunningMeanStd::new(layout.obs_size as usize);
            if let Some((m, s)) = &actor_net.norm {
                for i in 0..r.mean.len() {
                    r.mean[i] = f64::from(params[m.start + i]);
                    r.var[i] = (f64::from(params[s.start + i]).powi(2) - 1e-8).max(0.0);
                }
            }
            r
        });
        Ok(Learner {
            actor_adam: Adam::new(actor_net.total, 1e-5),
            critic_adam: Adam::new(critic_net.total, 1e-5),
            layout,
            actor_net,
            actor: params,
            critic_layout,
            critic_net,
            critic,
            obs_rms,
            rng: ChaCha8Rng::seed_from_u64(derive_seed(seed, 2)),
            iteration: 0,
            total_samples: 0,
        })
    }

    /// Reads a trainable guest's layout and parameters, checks the guest against the network
    /// training runs ([`crate::native::check_guest`]: its `set-params` and `act` on 32 random
    /// inputs, bit for bit for mlp-core guests), and starts a learner from them.
    pub fn from_guest(inst: &mut Instance, seed: u64) -> Result<Self> {
        let (layout, params, _parity) = crate::native::check_guest(inst, 32, seed)?;
        Self::from_params(layout, params, seed)
    }

    /// The policy's flat parameters (WIT order, normaliser included), for
    /// `Instance::set_params` or a bot file.
    pub fn params(&self) -> Vec<f32> {
        self.actor.clone()
    }

    pub fn layout(&self) -> &Layout {
        &self.layout
    }

    pub fn critic_params(&self) -> &[f32] {
        &self.critic
    }

    pub fn critic_layout(&self) -> &Layout {
        &self.critic_layout
    }

    /// Global iterations trained so far.
    pub fn iteration(&self) -> u64 {
        self.iteration
    }

    /// Replaces the policy's parameters (e.g. a solver resetting a population member); the
    /// optimiser state is kept.
    pub fn set_params(&mut self, params: Vec<f32>) -> Result<()> {
        if params.len() != self.actor.len() {
            return Err(anyhow!(
                "the layout needs {} parameters but {} were given",
                self.actor.len(),
                params.len()
            ));
        }
        self.actor = params;
        Ok(())
    }

    /// The policy as a native [`crate::player::Player`].
    pub fn policy(&self, label: &str) -> Result<crate::rollout::NativePolicy> {
        crate::rollout::NativePolicy::new(label, &self.layout, &self.actor)
    }

    /// The critic's values of `rows` raw observations (normalised with the policy's
    /// normaliser first).
    pub fn values(&self, obs: &[f32]) -> Vec<f32> {
        let mut x = Vec::new();
        self.actor_net.normalise(&self.actor, obs, &mut x);
        let rows = obs.len() / self.actor_net.obs_size.max(1);
        let mut ws = crate::net::Workspace::default();
        self.critic_net
            .forward(&self.critic, &x, rows, &mut ws)
            .to_vec()
    }

    /// `iterations` PPO iterations of `side` (0 or 1) of `game` against fresh opponents from
    /// `opponent`; every update is passed to `log`.
    #[allow(clippy::too_many_arguments)]
    pub fn train_against(
        &mut self,
        game: &dyn Game,
        side: usize,
        opponent: &PlayerFactory,
        iterations: u32,
        cfg: &PpoConfig,
        seed: u64,
        log: &mut dyn FnMut(&UpdateLog),
    ) -> Result<TrainStats> {
        self.ppo(game, side, opponent, None, iterations, cfg, seed, log, None)
    }

    /// As [`Learner::train_against`] (with `extra` as [`Learner::train_against_with`]), the
    /// rollouts played on `remote`'s workers when given: the same batches, so the same run.
    #[allow(clippy::too_many_arguments)]
    pub fn train_against_on(
        &mut self,
        remote: Option<&RemoteRollouts>,
        game: &dyn Game,
        side: usize,
        opponent: &PlayerFactory,
        iterations: u32,
        cfg: &PpoConfig,
        seed: u64,
        log: &mut dyn FnMut(&UpdateLog),
        extra: Option<&mut dyn BatchLoss>,
    ) -> Result<TrainStats> {
        self.ppo(
            game, side, opponent, remote, iterations, cfg, seed, log, extra,
        )
    }

    #[allow(clippy::too_many_arguments)]
    fn ppo(
        &mut self,
        game: &dyn Game,
        side: usize,
        opponent: &PlayerFactory,
        remote: Option<&RemoteRollouts>,
        iterations: u32,
        cfg: &PpoConfig,
        seed: u64,
        log: &mut dyn FnMut(&UpdateLog),
        extra: Option<&mut dyn BatchLoss>,
    ) -> Result<TrainStats> {
        cfg.check()?;
        let plan = Plan {
            algorithm: "ppo",
            envs: cfg.envs,
            steps_per_env: cfg.steps_per_env,
            gamma: cfg.gamma,
            lambda: cfg.gae_lambda,
            adam_eps: cfg.adam_eps,
            threads: cfg.threads,
            obs_norm_prior: cfg.obs_norm_prior,
            critic_warmup: cfg.critic_warmup,
            settings: UpdateSettings {
                coefs: LossCoefs {
                    objective: Objective::ClippedSurrogate,
                    clip_coef: cfg.clip_coef as f32,
                    clip_vloss: cfg.clip_vloss,
                    ent_coef: cfg.ent_coef as f32,
                    vf_coef: cfg.vf_coef as f32,
                },
                epochs: cfg.update_epochs,
                num_minibatches: cfg.num_minibatches,
                norm_adv: cfg.norm_adv,
                adv_std_floor: cfg.adv_std_floor.unwrap_or(0.0) as f32,
                log_std_min: cfg.log_std_min.map(|m| m as f32),
                max_grad_norm: cfg.max_grad_norm,
                target_kl: cfg.target_kl,
                lr: cfg.learning_rate,
                freeze_actor: false,
            },
            lr_at: &|t| cfg.lr_at(t),
        };
        self.train(
            game, side, opponent, remote, iterations, &plan, seed, log, extra,
        )
    }

    /// As [`Learner::train_against`], with an extra loss on the actor's outputs that sees
    /// each batch first (the action-deviation attack, [`crate::deviation`]). The rollouts
    /// record the opponent's observations and distributions for it (which draws no random
    /// numbers: with a loss that adds nothing, the run is [`Learner::train_against`]'s).
    #[allow(clippy::too_many_arguments)]
    pub fn train_against_with(
        &mut self,
        game: &dyn Game,
        side: usize,
        opponent: &PlayerFactory,
        iterations: u32,
        cfg: &PpoConfig,
        seed: u64,
        log: &mut dyn FnMut(&UpdateLog),
        extra: &mut dyn BatchLoss,
    ) -> Result<TrainStats> {
        self.ppo(
            game,
            side,
            opponent,
            None,
            iterations,
            cfg,
            seed,
            log,
            Some(extra),
        )
    }

    /// As [`Learner::train_against`] with synchronous A2C ([`crate::a2c`]).
    #[allow(clippy::too_many_arguments)]
    pub fn train_a2c_against(
        &mut self,
        game: &dyn Game,
        side: usize,
        opponent: &PlayerFactory,
        iterations: u32,
        cfg: &A2cConfig,
        seed: u64,
        log: &mut dyn FnMut(&UpdateLog),
    ) -> Result<TrainStats> {
        self.train_a2c_against_on(None, game, side, opponent, iterations, cfg, seed, log)
    }

    /// As [`Learner::train_a2c_against`], the rollouts on `remote`'s workers when given.
    #[allow(clippy::too_many_arguments)]
    pub fn train_a2c_against_on(
        &mut self,
        remote: Option<&RemoteRollouts>,
        game: &dyn Game,
        side: usize,
        opponent: &PlayerFactory,
        iterations: u32,
        cfg: &A2cConfig,
        seed: u64,
        log: &mut dyn FnMut(&UpdateLog),
    ) -> Result<TrainStats> {
        cfg.check()?;
        let plan = Plan {
            algorithm: "a2c",
            envs: cfg.envs,
            steps_per_env: cfg.steps_per_env,
            gamma: cfg.gamma,
            lambda: cfg.gae_lambda,
            adam_eps: cfg.adam_eps,
            threads: cfg.threads,
            obs_norm_prior: None,
            critic_warmup: None,
            settings: UpdateSettings {
                coefs: LossCoefs {
                    objective: Objective::PolicyGradient,
                    clip_coef: 0.0,
                    clip_vloss: false,
                    ent_coef: cfg.ent_coef as f32,
                    vf_coef: cfg.vf_coef as f32,
                },
                epochs: 1,
                num_minibatches: 1,
                norm_adv: cfg.norm_adv,
                adv_std_floor: 0.0,
                log_std_min: None,
                max_grad_norm: cfg.max_grad_norm,
                target_kl: None,
                lr: cfg.learning_rate,
                freeze_actor: false,
            },
            lr_at: &|_| cfg.learning_rate,
        };
        self.train(
            game, side, opponent, remote, iterations, &plan, seed, log, None,
        )
    }

    #[allow(clippy::too_many_arguments)]
    fn train(
        &mut self,
        game: &dyn Game,
        side: usize,
        opponent: &PlayerFactory,
        remote: Option<&RemoteRollouts>,
        iterations: u32,
        plan: &Plan,
        seed: u64,
        log: &mut dyn FnMut(&UpdateLog),
        extra: Option<&mut dyn BatchLoss>,
    ) -> Result<TrainStats> {
        if side > 1 {
            return Err(anyhow!(
                "side must be 0 (player 1) or 1 (player 2), not {side}"
            ));
        }
        let pool = match plan.threads {
            Some(n) => Some(
                rayon::ThreadPoolBuilder::new()
                    .num_threads(n.max(1))
                    .build()
                    .map_err(|e| anyhow!("cannot start the worker threads: {e}"))?,
            ),
            None => None,
        };
        let proto = Mutex::new(game.boxed_clone());
        let mut stats = TrainStats::default();
        let mut buf = UpdateBuffers::default();
        let mut extra = extra;
        self.actor_adam.eps = plan.adam_eps;
        self.critic_adam.eps = plan.adam_eps;
        // A warm start's statistics weigh as the prior's count of samples (once, as it
        // starts; a resumed learner's count is in its checkpoint).
        if self.iteration == 0
            && let (Some(rms), Some(n)) = (&mut self.obs_rms, plan.obs_norm_prior)
        {
            rms.count = rms.count.max(n);
        }
        for _ in 0..iterations {
            let t0 = Instant::now();
            let rcfg = RolloutConfig {
                envs: plan.envs,
                steps_per_env: plan.steps_per_env,
                seed: derive_seed(seed, self.iteration),
                record_opponent: extra.is_some(),
            };
            let (layout, actor) = (&self.layout, &self.actor);
            let ro = match remote {
                None => in_pool(pool.as_ref(), || {
                    let g = proto.lock().expect("no panics while holding the game");
                    collect(g.as_ref(), side, layout, actor, opponent, &rcfg)
                })?,
                Some(r) => crate::rollout::collect_remote(r, game, side, layout, actor, &rcfg)?,
            };
            let t1 = Instant::now();
            // Values and advantages of the whole batch at once.
            let mut data = Prepared {
                rows: ro.len(),
                obs_size: ro.obs_size,
                action_size: ro.action_size,
                ..Prepared::default()
            };
            self.actor_net
                .normalise(&self.actor, &ro.obs, &mut data.obs);
            let mut ws = crate::net::Workspace::default();
            data.values = self
                .critic_net
                .forward(&self.critic, &data.obs, ro.len(), &mut ws)
                .to_vec();
            let (adv, ret) = gae(
                &ro.rewards,
                &data.values,
                &ro.dones,
                0.0,
                plan.gamma,
                plan.lambda,
            );
            data.advantages = adv;
            data.returns = ret;
            data.actions = ro.actions.clone();
            data.log_probs = ro.log_probs.clone();
            let mut settings = plan.settings.clone();
            settings.lr = (plan.lr_at)(self.iteration);
            settings.freeze_actor = plan.critic_warmup.is_some_and(|n| self.iteration < n);
            if let Some(e) = extra.as_deref_mut() {
                e.prepare(&ro, self.iteration)?;
            }
            let extra_loss: Option<&dyn OutputLoss> = match extra.as_deref() {
                Some(e) => Some(e),
                None => None,
            };
            let Learner {
                actor_net,
                actor,
                actor_adam,
                critic_net,
                critic,
                critic_adam,
                rng,
                ..
            } = self;
            let ep = in_pool(pool.as_ref(), || {
                run_epochs(
                    actor_net,
                    actor,
                    actor_adam,
                    critic_net,
                    critic,
                    critic_adam,
                    &data,
                    &settings,
                    extra_loss,
                    rng,
                    &mut buf,
                )
            });
            if let Some(rms) = &mut self.obs_rms {
                rms.update(&ro.obs);
                rms.write_into(&self.actor_net, &mut self.actor);
            }
            let t2 = Instant::now();
            let n = ro.len() as u64;
            let rows = ep.rows.max(1) as f64;
            let mean_return =
                ro.episode_returns.iter().sum::<f64>() / ro.episode_returns.len().max(1) as f64;
            self.total_samples += n;
            let entry = UpdateLog {
                algorithm: plan.algorithm.into(),
                iteration: self.iteration,
                learning_rate: settings.lr,
                samples: n,
                total_samples: self.total_samples,
                episodes: ro.episode_returns.len() as u64,
                mean_episode_return: mean_return,
                policy_loss: ep.sums.pg / rows,
                value_loss: ep.sums.value / rows,
                entropy: ep.sums.entropy / rows,
                old_approx_kl: ep.sums.old_approx_kl / rows,
                approx_kl: ep.sums.approx_kl / rows,
                clip_fraction: ep.sums.clipped / rows,
                explained_variance: explained_variance(&data.values, &data.returns),
                grad_norm: ep.grad_norm_sum / ep.steps.max(1) as f64,
                epochs_run: ep.epochs_run,
                rollout_steps_per_sec: n as f64 / (t1 - t0).as_secs_f64().max(1e-9),
                update_samples_per_sec: ep.rows as f64 / (t2 - t1).as_secs_f64().max(1e-9),
                samples_per_sec: n as f64 / (t2 - t0).as_secs_f64().max(1e-9),
            };
            log(&entry);
            stats.iterations += 1;
            stats.samples += n;
            stats.last_mean_return = mean_return;
            stats.logs.push(entry);
            self.iteration += 1;
        }
        Ok(stats)
    }
}

struct Plan<'a> {
    algorithm: &'static str,
    envs: usize,
    steps_per_env: usize,
    gamma: f64,
    lambda: f64,
    adam_eps: f64,
    threads: Option<usize>,
    /// [`PpoConfig::obs_norm_prior`].
    obs_norm_prior: Option<f64>,
    /// [`PpoConfig::critic_warmup`].
    critic_warmup: Option<u64>,
    settings: UpdateSettings,
    lr_at: &'a dyn Fn(u64) -> f64,
}

fn in_pool<T: Send>(pool: Option<&rayon::ThreadPool>, f: impl FnOnce() -> T + Send) -> T {
    match pool {
        Some(p) => p.install(f),
        None => f(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::player::Player;
    use crate::rollout::FixedPlayer;
    use patrol_games::{
        Action, ActionSpace, CheckAction, GameError, GameSpec, Outcome, PlayerSpec, Step,
    };
    use patrol_runtime::Distribution;

    /// A one-step bandit for player 1 (player 2 has one action and gets the negation):
    /// continuous reward `-(a - c)^2`, or a discrete arm's payoff.
    #[derive(Clone)]
    struct Bandit {
        spec: GameSpec,
        target: f32,
        arms: Vec<f32>,
    }

    impl Bandit {
        fn continuous(c: f32) -> Self {
            Self::make(ActionSpace::uniform_box(1, -5.0, 5.0), c, vec![])
        }
        fn discrete(arms: Vec<f32>) -> Self {
            let n = arms.len() as u32;
            Self::make(ActionSpace::Discrete { n }, 0.0, arms)
        }
        fn make(space: ActionSpace, target: f32, arms: Vec<f32>) -> Self {
            Bandit {
                spec: GameSpec {
                    name: "bandit".into(),
                    players: [
                        PlayerSpec {
                            obs_size: 1,
                            action_space: space,
                        },
                        PlayerSpec {
                            obs_size: 1,
                            action_space: ActionSpace::Discrete { n: 1 },
                        },
                    ],
                    max_steps: 1,
                },
                target,
                arms,
            }
        }
    }

    impl Game for Bandit {
        fn spec(&self) -> &GameSpec {
            &self.spec
        }
        fn reset(&mut self, _seed: u64) -> [Vec<f32>; 2] {
            [vec![1.0], vec![1.0]]
        }
        fn step(&mut self, actions: &[Action; 2]) -> Result<Step, GameError> {
            let a = self.spec.players[0].action_space.check(0, &actions[0])?;
            let r = match a {
                Action::Box(v) => -(v[0] - self.target).powi(2),
                Action::Discrete(i) => self.arms[i as usize],
            };
            Ok(Step {
                obs: [vec![1.0], vec![1.0]],
                rewards: [r, -r],
                done: true,
                outcome: Some(Outcome::from_return(f64::from(r))),
            })
        }
        fn boxed_clone(&self) -> Box<dyn Game> {
            Box::new(self.clone())
        }
    }

    /// A player that always plays these categorical logits.
    fn fixed(label: &str, logits: Vec<f32>) -> Result<Box<dyn Player>> {
        Ok(Box::new(FixedPlayer {
            label: label.into(),
            distribution: Distribution::Categorical { logits },
        }))
    }

    fn dummy() -> Result<Box<dyn Player>> {
        fixed("dummy", vec![0.0])
    }

    fn bias_only(head: Head) -> Layout {
        Layout {
            layers: vec![],
            ..Layout::mlp(1, &[], Activation::Tanh, head)
        }
    }

    fn gaussian_1d() -> Head {
        Head::Gaussian {
            low: vec![-5.0],
            high: vec![5.0],
        }
    }

    fn fast_ppo() -> PpoConfig {
        PpoConfig {
            envs: 4,
            steps_per_env: 128,
            learning_rate: 1e-2,
            anneal_lr: false,
            num_minibatches: 4,
            update_epochs: 4,
            threads: Some(2),
            ..PpoConfig::default()
        }
    }

    fn fast_a2c() -> A2cConfig {
        A2cConfig {
            envs: 8,
            steps_per_env: 16,
            learning_rate: 1e-2,
            norm_adv: true,
            threads: Some(2),
            ..A2cConfig::default()
        }
    }

    fn probs(l: &Learner) -> Vec<f32> {
        let mut p = l.policy("x").unwrap();
        match p.act(&[1.0]).unwrap() {
            Distribution::Categorical { logits } => {
                let m = logits.iter().cloned().fold(f32::NEG_INFINITY, f32::max);
                let e: Vec<f32> = logits.iter().map(|z| (z - m).exp()).collect();
                let s: f32 = e.iter().sum();
                e.iter().map(|x| x / s).collect()
            }
            d => panic!("{d:?}"),
        }
    }

    #[test]
    fn ppo_learns_a_continuous_bandit() {
        let c = 1.3;
        let game = Bandit::continuous(c);
        let mut l = Learner::new(bias_only(gaussian_1d()), 1).unwrap();
        let mut lines = Vec::new();
        l.train_against(
            &game,
            0,
            &dummy,
            60,
            &fast_ppo(),
            7,
            &mut crate::ppo::json_lines(&mut lines),
        )
        .unwrap();
        let mean = l.params()[0];
        assert!(
            (mean - c).abs() < 0.05,
            "mean {mean}, params {:?}",
            l.params()
        );
        // One JSON line per update, with the CleanRL diagnostics.
        let text = String::from_utf8(lines).unwrap();
        assert_eq!(text.lines().count(), 60);
        let first: serde_json::Value = serde_json::from_str(text.lines().next().unwrap()).unwrap();
        for k in [
            "approx_kl",
            "clip_fraction",
            "explained_variance",
            "policy_loss",
            "value_loss",
            "entropy",
            "samples_per_sec",
        ] {
            assert!(first.get(k).is_some(), "missing {k}");
        }
    }

    #[test]
    fn ppo_learns_a_discrete_bandit_with_an_mlp() {
        let game = Bandit::discrete(vec![0.0, 1.0, 0.3]);
        let layout = Layout::mlp(1, &[8], Activation::Tanh, Head::Categorical { n: 3 });
        let mut l = Learner::new(layout, 2).unwrap();
        l.train_against(&game, 0, &dummy, 30, &fast_ppo(), 8, &mut |_| {})
            .unwrap();
        let p = probs(&l);
        assert!(p[1] > 0.9, "{p:?}");
    }

    #[test]
    fn ppo_best_responds_in_matching_pennies() {
        let game = patrol_games::load_game("matching-pennies").unwrap();
        let heads_08 = || fixed("heads-0.8", vec![0.8f32.ln(), 0.2f32.ln()]);
        let mut l = Learner::new(bias_only(Head::Categorical { n: 2 }), 3).unwrap();
        let stats = l
            .train_against(game.as_ref(), 0, &heads_08, 30, &fast_ppo(), 9, &mut |_| {})
            .unwrap();
        let p = probs(&l);
        assert!(p[0] > 0.9, "P(H) = {}", p[0]);
        assert!(stats.last_mean_return > 0.4, "{}", stats.last_mean_return);
    }

    #[test]
    fn a2c_learns_both_bandits() {
        let c = -0.7;
        let mut l = Learner::new(bias_only(gaussian_1d()), 4).unwrap();
        l.train_a2c_against(
            &Bandit::continuous(c),
            0,
            &dummy,
            300,
            &fast_a2c(),
            1,
            &mut |_| {},
        )
        .unwrap();
        let mean = l.params()[0];
        assert!((mean - c).abs() < 0.05, "mean {mean}");

        let mut l = Learner::new(bias_only(Head::Categorical { n: 3 }), 5).unwrap();
        l.train_a2c_against(
            &Bandit::discrete(vec![0.0, 1.0, 0.3]),
            0,
            &dummy,
            150,
            &fast_a2c(),
            2,
            &mut |_| {},
        )
        .unwrap();
        let p = probs(&l);
        assert!(p[1] > 0.9, "{p:?}");
    }

    #[test]
    fn a_damaged_checkpoint_is_refused_and_saving_replaces_the_file_whole() {
        let layout = Layout::mlp(2, &[4], Activation::Tanh, Head::Categorical { n: 2 });
        let l = Learner::new(layout, 1).unwrap();
        let dir = std::env::temp_dir().join(format!("patrol-ckpt-dir-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("run.json");
        l.save(&path).unwrap();
        l.save(&path).unwrap(); // over an existing checkpoint
        let names: Vec<_> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, ["run.json"], "no partial file is left behind");
        assert_eq!(Learner::load(&path).unwrap().checkpoint(), l.checkpoint());
        let text = std::fs::read_to_string(&path).unwrap();
        std::fs::write(&path, &text[..text.len() / 2]).unwrap();
        let e = format!("{:#}", Learner::load(&path).unwrap_err());
        assert!(e.contains("run.json is not a patrol checkpoint"), "{e}");
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn resumed_checkpoint_equals_the_uninterrupted_run() {
        let game = patrol_games::load_game("matching-pennies").unwrap();
        let opp = || fixed("o", vec![0.5, 0.0]);
        let mut layout = Layout::mlp(1, &[8, 8], Activation::Tanh, Head::Categorical { n: 2 });
        layout.obs_normalization = true;
        let cfg = PpoConfig {
            envs: 3,
            steps_per_env: 40,
            num_minibatches: 2,
            update_epochs: 2,
            total_iterations: 4,
            threads: Some(1),
            ..PpoConfig::default()
        };
        let mut straight = Learner::new(layout.clone(), 6).unwrap();
        straight
            .train_against(game.as_ref(), 1, &opp, 4, &cfg, 10, &mut |_| {})
            .unwrap();

        let mut first = Learner::new(layout, 6).unwrap();
        first
            .train_against(game.as_ref(), 1, &opp, 2, &cfg, 10, &mut |_| {})
            .unwrap();
        let path = std::env::temp_dir().join(format!("patrol-ckpt-{}.json", std::process::id()));
        first.save(&path).unwrap();
        let mut resumed = Learner::load(&path).unwrap();
        std::fs::remove_file(&path).ok();
        assert_eq!(resumed.checkpoint(), first.checkpoint());
        // Resume on two threads: thread count does not matter either.
        let cfg2 = PpoConfig {
            threads: Some(2),
            ..cfg
        };
        resumed
            .train_against(game.as_ref(), 1, &opp, 2, &cfg2, 10, &mut |_| {})
            .unwrap();
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&resumed.params()), bits(&straight.params()));
        assert_eq!(
            bits(resumed.critic_params()),
            bits(straight.critic_params())
        );
        assert_eq!(resumed.checkpoint(), straight.checkpoint());
        assert_ne!(
            straight.params(),
            Learner::new(straight.layout().clone(), 6).unwrap().params()
        );
    }

    #[test]
    fn a_prior_keeps_a_warm_starts_observation_statistics() {
        let game = patrol_games::load_game("matching-pennies").unwrap();
        let opp = || fixed("o", vec![0.0, 0.0]);
        let mut layout = Layout::mlp(1, &[4], Activation::Tanh, Head::Categorical { n: 2 });
        layout.obs_normalization = true;
        // A start whose normaliser learned mean 5 and std 2, which this game's constant
        // observation is far from.
        let fresh = Learner::new(layout.clone(), 6).unwrap();
        let mut start = fresh.params();
        let (m, sd) = fresh.actor_net.norm.clone().unwrap();
        start[m.start] = 5.0;
        start[sd.start] = 2.0;
        let after_one = |prior: Option<f64>| {
            let mut l = Learner::from_params(layout.clone(), start.clone(), 6).unwrap();
            let cfg = PpoConfig {
                envs: 3,
                steps_per_env: 40,
                num_minibatches: 2,
                update_epochs: 1,
                threads: Some(1),
                obs_norm_prior: prior,
                ..PpoConfig::default()
            };
            l.train_against(game.as_ref(), 0, &opp, 1, &cfg, 10, &mut |_| {})
                .unwrap();
            let rms = l.obs_rms.as_ref().unwrap();
            (rms.mean[0], rms.var[0].sqrt(), l.params()[m.start])
        };
        // CleanRL's count: the first batch replaces what the start learned.
        let (mean, _, written) = after_one(None);
        assert!((mean - 5.0).abs() > 1.0, "{mean}");
        assert_eq!(written, mean as f32);
        // With a prior of 10^9 samples, 120 new ones barely move it.
        let (mean, std, written) = after_one(Some(1e9));
        assert!(
            (mean - 5.0).abs() < 1e-3 && (std - 2.0).abs() < 1e-3,
            "{mean} {std}"
        );
        assert!((written - 5.0).abs() < 1e-3, "{written}");
    }

    #[test]
    fn trained_params_load_back_into_the_wasm_guest() {
        use patrol_runtime::{Limits, Runtime, RuntimeConfig};
        let rt = Runtime::new(RuntimeConfig::default()).unwrap();
        let guest = rt
            .load_bytes("mlp", patrol_guests::MLP, Limits::default())
            .unwrap();
        let mut inst = guest.instantiate().unwrap();
        let layout = Layout::mlp(1, &[4], Activation::Tanh, Head::Categorical { n: 2 });
        inst.configure("pennies", &layout).unwrap();
        inst.set_params(&init_params(&layout, 3, ACTOR_OUTPUT_GAIN))
            .unwrap();
        let mut l = Learner::from_guest(&mut inst, 1).unwrap();
        let game = patrol_games::load_game("matching-pennies").unwrap();
        // The opponent is the guest too, configured with zero parameters (uniform play).
        let opp = || {
            let mut i = guest.instantiate()?;
            i.configure("opponent", &layout)?;
            Ok(Box::new(i) as Box<dyn Player>)
        };
        l.train_against(game.as_ref(), 0, &opp, 1, &fast_ppo(), 1, &mut |_| {})
            .unwrap();
        inst.set_params(&l.params()).unwrap();
        assert_eq!(inst.params().unwrap(), l.params());
    }
}
