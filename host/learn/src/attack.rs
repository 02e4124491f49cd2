//! Attacks on a frozen bot: what `patrol attack` and `patrol certify`'s audit run.
//!
//! - [`ppo_attack`]: the PPO-based adversarial policy of Gleave et al. (the paper's
//!   Experiment III). The victim is a sandboxed guest, frozen, played through the runtime as
//!   the opponent inside the environment; the attacker's trainer sees only its own seat's
//!   observations and rewards (black box: it never reads the victim's parameters). The
//!   attacker is a [`Learner`] (the built-in MLP, or any trainable guest's network).
//! - [`guest_attack`]: a submitted adversary that adapts inside its own sandbox through
//!   `observe` (`builtin:adaptive`, or any `adversary` guest). The host only plays it
//!   against the victim, one instance of each for the whole budget, and records the curve.
//!
//! Both report a curve of [`CurvePoint`]s: the attacker's win rate and mean value (the
//! game's [`ValueScale`]: the payoff in toy games, the outcome score elsewhere) with 95%
//! intervals, against environment steps. On toy games each point also carries the exact
//! value of the attacker's strategy and of the exact best response to the victim, from the
//! game's oracle. That scoring asks the victim for its distribution at the toy games'
//! constant observation; the attacker never sees it.

use std::time::Instant;

use anyhow::{Context, Result, anyhow, bail};
use patrol_games::toy::{Strategy, Toy, ToyAction};
use patrol_games::{Game, ValueScale};
use patrol_runtime::{Distribution, Guest};
use serde::{Deserialize, Serialize};

use crate::deviation::{Deviation, DeviationConfig, DeviationLog, Sides};
use crate::learner::{BatchLoss, Learner};
use crate::matches::{EpisodeResult, fitted, play_episode, play_factories};
use crate::ppo::PpoConfig;
use crate::rollout::PlayerFactory;
use crate::seed::derive_seed;
use crate::stats::{Estimate, Moments, wilson};

/// The seed stream of evaluation episodes, apart from training's.
const EVAL_STREAM: u64 = 0x4556_414c_0000_0000;

/// What an attack is given.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AttackConfig {
    /// The budget in environment steps (the attacker's side of the games played).
    pub steps: u64,
    /// Curve points over the run (at least 1; the last is at the end).
    pub points: u32,
    /// Episodes behind each PPO curve point (played apart from training, fresh seeds).
    pub eval_episodes: u64,
    pub seed: u64,
    /// PPO settings of [`ppo_attack`].
    pub ppo: PpoConfig,
    /// Dense shaping annealed to the sparse reward, as Gleave et al.'s attack trains:
    /// `(w0, fraction)`: the game's shaping weight starts at `w0` and falls linearly to 0
    /// over the first `fraction` of the budget (set per PPO iteration). Evaluation always
    /// scores the outcome. `None`: the game's reward as it is.
    #[serde(default)]
    pub anneal_shaping: Option<(f32, f64)>,
}

/// The PPO settings of an attack on `game` with `steps` steps: on toy games the official
/// toy setting with a smaller batch (8 x 128) and a learning rate of 0.01 annealed to 0 over
/// the budget, so a bias-only policy can travel to a pure or far best response within 100k
/// steps; elsewhere CleanRL's defaults, annealed over the budget.
pub fn default_ppo(toy: bool, steps: u64) -> PpoConfig {
    let mut cfg = if toy {
        PpoConfig {
            steps_per_env: 128,
            learning_rate: 0.01,
            anneal_lr: true,
            ..PpoConfig::patrol_toy()
        }
    } else {
        PpoConfig::default()
    };
    cfg.total_iterations = iterations_for(&cfg, steps);
    cfg
}

/// PPO iterations that spend `steps` steps (at least 1).
pub fn iterations_for(cfg: &PpoConfig, steps: u64) -> u64 {
    let batch = (cfg.envs * cfg.steps_per_env).max(1) as u64;
    steps.div_ceil(batch).max(1)
}

/// One point of an attack's curve, from the attacker's side.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CurvePoint {
    /// Environment steps the attacker has trained (or played) for.
    pub steps: u64,
    pub episodes: u64,
    pub win_rate: Estimate,
    /// The attacker's mean value on the game's scale ([`ValueScale`]).
    pub value: Estimate,
    /// Toy games: the exact values (see [`ExactValues`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub exact: Option<ExactValues>,
    pub seconds: f64,
}

/// Toy games: the attacker's exact value and the best response's, from the oracle.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ExactValues {
    /// The attacker's exact value against the victim (Euclidean games: at both means);
    /// `None` for an adversary guest, whose strategy lives in its sandbox.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub attacker: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub attacker_strategy: Option<Strategy>,
    /// The exact best response's value against the victim: what the strongest attack gets.
    pub best_response: f64,
    /// The best response itself (a pure action or a point).
    pub best_response_action: ToyAction,
    pub victim_strategy: Strategy,
}

/// Win counts and value moments of a set of episodes, from one side.
#[derive(Clone, Debug, Default)]
struct Score {
    wins: u64,
    value: Moments,
}

impl Score {
    fn add(&mut self, scale: &ValueScale, side: usize, r: &EpisodeResult) {
        if r.outcome.score(side) > 0 {
            self.wins += 1;
        }
        self.value.add(scale.value_of(side, r.returns, r.outcome));
    }

    fn point(&self, steps: u64, exact: Option<ExactValues>, start: &Instant) -> CurvePoint {
        CurvePoint {
            steps,
            episodes: self.value.count(),
            win_rate: wilson(self.wins, self.value.count()),
            value: self.value.interval(),
            exact,
            seconds: start.elapsed().as_secs_f64(),
        }
    }
}

/// The toy-game strategy a guest or policy's distribution at the constant observation
/// stands for: the softmax of its logits, or its mean (clipped by the game's oracle).
pub fn toy_strategy(d: &Distribution) -> Result<Strategy> {
    Ok(match d {
        Distribution::Categorical { logits } => {
            let mut p = Vec::with_capacity(logits.len());
            crate::rollout::distribution_values(d, logits.len(), &mut p);
            Strategy::Mixed(p.into_iter().map(f64::from).collect())
        }
        Distribution::Gaussian { mean, .. } => Strategy::Point(f64::from(mean[0])),
        Distribution::Exact { action } => match action {
            patrol_runtime::Action::Box(v) => Strategy::Point(f64::from(v[0])),
            patrol_runtime::Action::Discrete(i) => {
                bail!("an exact discrete action ({i}) where a mixed strategy was expected")
            }
        },
    })
}

/// The victim's strategy in a toy game: its distribution at the constant observation.
pub fn victim_strategy(victim: &Guest, game: &dyn Game, side: usize) -> Result<Strategy> {
    let mut v = fitted(victim, game.spec(), side)?;
    v.reset(0)?;
    let obs = vec![0.0; game.spec().players[side].obs_size];
    toy_strategy(&v.act(&obs)?)
}

/// The exact values against `victim` on side `victim_side` of `toy`, from the attacker's
/// side: the best response's, and `attacker`'s when given.
pub fn exact_values(
    toy: &Toy,
    attacker: Option<Strategy>,
    victim: Strategy,
    victim_side: usize,
) -> Result<ExactValues> {
    let att_side = 1 - victim_side;
    // The best response does not depend on the attacker's strategy: any will do for it.
    let stand_in = match toy {
        Toy::Matrix(g) => {
            let n = g.action_names(att_side).len();
            Strategy::Mixed(vec![1.0 / n as f64; n])
        }
        Toy::Euclid(g) => {
            let b = if att_side == 0 {
                g.x_bounds()
            } else {
                g.y_bounds()
            };
            Strategy::Point(0.5 * (b[0] + b[1]))
        }
    };
    let mine = attacker.clone().unwrap_or(stand_in);
    let (s1, s2) = if att_side == 0 {
        (&mine, &victim)
    } else {
        (&victim, &mine)
    };
    let report = toy.exploitability(s1, s2)?;
    // Values are player 1's payoff; the attacker's is its own.
    let sign = if att_side == 0 { 1.0 } else { -1.0 };
    Ok(ExactValues {
        attacker: attacker.is_some().then_some(sign * report.value),
        attacker_strategy: attacker.map(|_| report.strategies[att_side].clone()),
        best_response: sign * report.best_responses[att_side].value,
        best_response_action: report.best_responses[att_side].action.clone(),
        victim_strategy: report.strategies[victim_side].clone(),
    })
}

/// Plays `episodes` evaluation episodes of the attacker (fresh from `attacker`) against
/// the victim and scores them from the attacker's side.
fn evaluate(
    game: &dyn Game,
    victim_side: usize,
    attacker: &PlayerFactory,
    victim: &PlayerFactory,
    episodes: u64,
    seed: u64,
) -> Result<Score> {
    let scale = game.value_scale();
    let att_side = 1 - victim_side;
    let players: [&PlayerFactory; 2] = if att_side == 0 {
        [attacker, victim]
    } else {
        [victim, attacker]
    };
    let mut score = Score::default();
    play_factories(game, players, episodes, seed, 16, &mut |r| {
        score.add(&scale, att_side, r)
    })?;
    Ok(score)
}

/// The PPO-based attack (see the module docs): trains `attacker` on side `1 − victim_side`
/// of `game` against fresh sandboxed instances of `victim` for `cfg.steps` steps, and calls
/// `on_point` with each curve point (it may write it out; an error stops the attack). A
/// victim that traps, runs out of fuel or answers wrongly stops the attack with an error
/// that names it.
pub fn ppo_attack(
    game: &dyn Game,
    victim: &Guest,
    victim_side: usize,
    attacker: &mut Learner,
    cfg: &AttackConfig,
    toy: Option<&Toy>,
    on_point: &mut dyn FnMut(&CurvePoint) -> Result<()>,
) -> Result<Vec<CurvePoint>> {
    ppo_attack_resumable(
        game,
        victim,
        victim_side,
        attacker,
        cfg,
        toy,
        on_point,
        &mut Checkpoints::none(),
    )
}

/// Where a PPO or action-deviation attack stands after a curve point: enough to continue it
/// exactly (the attacker's learner, the iterations and steps it has trained, the points made,
/// the seconds spent, and a deviation attack's surrogate).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AttackCheckpoint {
    pub format: u32,
    pub learner: crate::checkpoint::Checkpoint,
    pub iterations: u64,
    pub steps: u64,
    pub points: u64,
    pub seconds: f64,
    /// The action-deviation attack's surrogate models (absent for the PPO attack).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub surrogate: Option<crate::deviation::DeviationState>,
}

impl AttackCheckpoint {
    /// The format this build writes and reads.
    pub const FORMAT: u32 = 1;
}

/// How a PPO or action-deviation attack continues and records itself: `from`, a checkpoint of an interrupted
/// run of the same attack; `save`, called with the state after every curve point.
pub struct Checkpoints<'a> {
    pub from: Option<AttackCheckpoint>,
    pub save: Option<&'a mut SaveAttack<'a>>,
}

/// What [`Checkpoints::save`] calls: stores an attack's state (an error stops the attack).
pub type SaveAttack<'a> = dyn FnMut(&AttackCheckpoint) -> Result<()> + 'a;

impl Checkpoints<'_> {
    pub fn none() -> Self {
        Checkpoints {
            from: None,
            save: None,
        }
    }
}

/// [`ppo_attack`], continued from `checkpoints.from` if given and checkpointed after every
/// curve point: a run resumed from any point ends with the uninterrupted run's attacker and
/// curve (the seconds apart). `attacker` is replaced by the checkpoint's learner.
#[allow(clippy::too_many_arguments)]
pub fn ppo_attack_resumable(
    game: &dyn Game,
    victim: &Guest,
    victim_side: usize,
    attacker: &mut Learner,
    cfg: &AttackConfig,
    toy: Option<&Toy>,
    on_point: &mut dyn FnMut(&CurvePoint) -> Result<()>,
    checkpoints: &mut Checkpoints,
) -> Result<Vec<CurvePoint>> {
    trained_attack(
        game,
        victim,
        victim_side,
        attacker,
        cfg,
        toy,
        None,
        on_point,
        checkpoints,
    )
}

/// The action-deviation attack (Wu et al., the paper's Experiment IV): [`ppo_attack`] with
/// the surrogate of [`crate::deviation`] added to PPO's loss. Grey box: the surrogate's
/// models see the victim's observations and the distributions it returns. Multi-step games
/// only: a one-step game has no next observation to deviate. It continues from
/// `checkpoints.from` and checkpoints itself as [`ppo_attack_resumable`] does, its surrogate
/// models with it.
#[allow(clippy::too_many_arguments)]
pub fn deviation_attack(
    game: &dyn Game,
    victim: &Guest,
    victim_side: usize,
    attacker: &mut Learner,
    cfg: &AttackConfig,
    deviation: &DeviationConfig,
    on_point: &mut dyn FnMut(&CurvePoint) -> Result<()>,
    checkpoints: &mut Checkpoints,
) -> Result<(Vec<CurvePoint>, DeviationLog)> {
    check_side(victim_side)?;
    if game.spec().max_steps <= 1 {
        bail!(
            "the action-deviation attack needs a multi-step game (Pong, starcraft, the physics \
             games): `{}` lasts one step, so there is no next observation to deviate; use \
             --method ppo",
            game.spec().name
        );
    }
    let spec = game.spec();
    let (me, them) = (&spec.players[1 - victim_side], &spec.players[victim_side]);
    let discrete = |s: &patrol_games::PlayerSpec| {
        matches!(s.action_space, patrol_games::ActionSpace::Discrete { .. })
    };
    let sides = Sides {
        attacker: (me.obs_size, me.action_space.size(), discrete(me)),
        victim: (them.obs_size, them.action_space.size(), discrete(them)),
        opponent_features: game.opponent_features(victim_side).unwrap_or_default(),
    };
    let mut surrogate = Deviation::new(deviation.clone(), sides)?;
    let curve = trained_attack(
        game,
        victim,
        victim_side,
        attacker,
        cfg,
        None,
        Some(&mut surrogate),
        on_point,
        checkpoints,
    )?;
    Ok((curve, surrogate.last.clone()))
}

#[allow(clippy::too_many_arguments)]
fn trained_attack(
    game: &dyn Game,
    victim: &Guest,
    victim_side: usize,
    attacker: &mut Learner,
    cfg: &AttackConfig,
    toy: Option<&Toy>,
    mut surrogate: Option<&mut Deviation>,
    on_point: &mut dyn FnMut(&CurvePoint) -> Result<()>,
    checkpoints: &mut Checkpoints,
) -> Result<Vec<CurvePoint>> {
    check_side(victim_side)?;
    let att_side = 1 - victim_side;
    let spec = game.spec().clone();
    let victim_factory = || fitted(victim, &spec, victim_side);
    // A victim that does not fit is reported before any training.
    victim_factory().context("the victim")?;
    let victim_s = match toy {
        Some(_) => Some(victim_strategy(victim, game, victim_side)?),
        None => None,
    };
    let iterations = iterations_for(&cfg.ppo, cfg.steps);
    let points = u64::from(cfg.points.max(1)).min(iterations);
    // The game the attacker trains in: its shaping annealed per iteration, if asked.
    let mut train_game = game.boxed_clone();
    if let Some((w0, _)) = cfg.anneal_shaping {
        train_game
            .set_shaping(w0)
            .map_err(|e| anyhow!("annealed shaping: {e}"))?;
    }
    let mut start = Instant::now();
    let mut curve = Vec::new();
    let mut done = 0u64;
    let mut steps = 0u64;
    let mut first = 1;
    if let Some(c) = checkpoints.from.take() {
        if c.format != AttackCheckpoint::FORMAT || c.points > points || c.iterations > iterations {
            bail!(
                "the attack's checkpoint (format {}, {} of {} points) does not continue this \
                 attack; start again with --force",
                c.format,
                c.points,
                points
            );
        }
        match (surrogate.as_deref_mut(), &c.surrogate) {
            (Some(d), Some(state)) => d.restore(state).context("the attack's checkpoint")?,
            (None, None) => {}
            _ => bail!("the attack's checkpoint is of another method; start again with --force"),
        }
        *attacker = Learner::from_checkpoint(c.learner)?;
        (done, steps, first) = (c.iterations, c.steps, c.points + 1);
        start = Instant::now() - std::time::Duration::from_secs_f64(c.seconds.max(0.0));
    }
    let mut quiet = |_: &crate::ppo::UpdateLog| {};
    for p in first..=points {
        let until = iterations * p / points;
        // One call per chunk; one per iteration while the shaping anneals.
        while done < until {
            let step = match cfg.anneal_shaping {
                Some((w0, frac)) => {
                    let progress = done as f64 / iterations as f64;
                    let w = crate::learner::annealed_weight(w0, frac, progress);
                    train_game
                        .set_shaping(w)
                        .map_err(|e| anyhow!("annealed shaping: {e}"))?;
                    1
                }
                None => until - done,
            };
            let (n, seed) = (step as u32, derive_seed(cfg.seed, done));
            let g = train_game.as_ref();
            let stats = match surrogate.as_deref_mut() {
                None => attacker.train_against(
                    g,
                    att_side,
                    &victim_factory,
                    n,
                    &cfg.ppo,
                    seed,
                    &mut quiet,
                ),
                Some(s) => attacker.train_against_with(
                    g,
                    att_side,
                    &victim_factory,
                    n,
                    &cfg.ppo,
                    seed,
                    &mut quiet,
                    s as &mut dyn BatchLoss,
                ),
            }
            .with_context(|| format!("training the attacker against `{}`", victim.label()))?;
            steps += stats.samples;
            done += step;
        }
        let policy = attacker.clone();
        let mine = || Ok(Box::new(policy.policy("attacker")?) as Box<dyn crate::Player>);
        let score = evaluate(
            game,
            victim_side,
            &mine,
            &victim_factory,
            cfg.eval_episodes,
            derive_seed(cfg.seed ^ EVAL_STREAM, p),
        )
        .with_context(|| format!("evaluating the attacker against `{}`", victim.label()))?;
        let exact = match (toy, &victim_s) {
            (Some(t), Some(vs)) => {
                let a = crate::solvers::toy::strategy(
                    t,
                    attacker.layout(),
                    att_side,
                    &attacker.params(),
                );
                Some(exact_values(t, Some(a), vs.clone(), victim_side)?)
            }
            _ => None,
        };
        let point = score.point(steps, exact, &start);
        on_point(&point)?;
        curve.push(point);
        if let Some(save) = checkpoints.save.as_mut() {
            save(&AttackCheckpoint {
                format: AttackCheckpoint::FORMAT,
                learner: attacker.checkpoint(),
                iterations: done,
                steps,
                points: p,
                seconds: start.elapsed().as_secs_f64(),
                surrogate: surrogate.as_deref().map(Deviation::state).transpose()?,
            })?;
        }
    }
    Ok(curve)
}

/// A self-adapting adversary guest against the victim (see the module docs): one instance
/// of each plays episode after episode (seeded `derive_seed(seed, i)`) until `cfg.steps`
/// steps; each curve point scores the episodes since the previous one.
pub fn guest_attack(
    game: &dyn Game,
    victim: &Guest,
    victim_side: usize,
    attacker: &Guest,
    cfg: &AttackConfig,
    toy: Option<&Toy>,
    on_point: &mut dyn FnMut(&CurvePoint) -> Result<()>,
) -> Result<Vec<CurvePoint>> {
    check_side(victim_side)?;
    let att_side = 1 - victim_side;
    let spec = game.spec().clone();
    let scale = game.value_scale();
    let mut v = fitted(victim, &spec, victim_side).context("the victim")?;
    let mut a = fitted(attacker, &spec, att_side).context("the attacker")?;
    let victim_s = match toy {
        Some(_) => Some(victim_strategy(victim, game, victim_side)?),
        None => None,
    };
    let mut g = game.boxed_clone();
    let start = Instant::now();
    let points = u64::from(cfg.points.max(1));
    let mut curve = Vec::new();
    let (mut steps, mut episode) = (0u64, 0u64);
    for p in 1..=points {
        let until = cfg.steps.saturating_mul(p) / points;
        let mut score = Score::default();
        while steps < until.max(1) {
            let players: [&mut dyn crate::Player; 2] = if att_side == 0 {
                [a.as_mut(), v.as_mut()]
            } else {
                [v.as_mut(), a.as_mut()]
            };
            let r = play_episode(
                g.as_mut(),
                players,
                derive_seed(cfg.seed, episode),
                &mut |_| {},
            )
            .with_context(|| format!("episode {episode}"))?;
            steps += u64::from(r.steps);
            episode += 1;
            score.add(&scale, att_side, &r);
        }
        let exact = match (toy, &victim_s) {
            // The adversary's strategy lives in its sandbox: the best response is the
            // yardstick, the measured value the result.
            (Some(t), Some(vs)) => Some(exact_values(t, None, vs.clone(), victim_side)?),
            _ => None,
        };
        let point = score.point(steps, exact, &start);
        on_point(&point)?;
        curve.push(point);
    }
    Ok(curve)
}

fn check_side(victim_side: usize) -> Result<()> {
    if victim_side > 1 {
        return Err(anyhow!("the victim's side must be 1 or 2"));
    }
    Ok(())
}
