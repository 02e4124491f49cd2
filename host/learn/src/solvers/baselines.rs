//! The baselines of the paper's Experiment I, on PATROL's PPO machinery and budget (see
//! [`super`]): one policy per side (one in all for a symmetric game under self-play), trained
//! in rounds of `l` PPO iterations per side, `I · K` rounds in all.
//!
//! - `self-play`, the paper's standard self-play: each round each side trains against a
//!   frozen past policy of the other drawn uniformly from its snapshots (the start and one
//!   per round so far).
//! - `self-play-latest`: each round both sides train against a frozen copy of the other's
//!   latest policy.
//! - `self-play-VA`: against the strongest past opponent: every round each side's current
//!   policy is evaluated (`M` episodes) against the last `va_pool` snapshots of the other
//!   side (one kept every `va_snapshot_every` rounds) and its latest policy, and trains
//!   against the one that holds its value lowest ([`super::strongest_past_opponent`]).
//! - `self-play-VB`: the standard self-play (a uniformly drawn past opponent) with A2C
//!   ([`crate::a2c`]) in place of PPO: the same batch, so the same environment samples, and
//!   one optimiser step per batch.
//! - `fictitious-play`: a best response to the average of past opponents: the opponent is a
//!   [`MixturePlayer`] over every snapshot so far, drawing one uniformly each episode, which
//!   plays exactly the average (mixed) strategy.
//! - `iterated-adversarial`: iterated adversarial retraining (Appendix A.1): player 2 trains
//!   `adversarial_phase` PPO iterations against frozen player 1, then player 1 against
//!   frozen player 2, and so on, until each side has used its budget.

use std::sync::Arc;

use anyhow::{Result, anyhow};
use patrol_runtime::{Action, Distribution, GuestError, Layout};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::population::{estimate_pair, strongest_past_opponent};
use super::{
    Checkpoints, IterationLog, Meter, Method, Populations, Problem, Progress, RunState, SaveState,
    Solution, SolverConfig, config_text,
};
use crate::checkpoint::RngState;
use crate::learner::{Learner, TrainStats};
use crate::native::NativeMlp;
use crate::player::Player;
use crate::rollout::NativePolicy;
use crate::seed::derive_seed;

const LEARNER_STREAM: u64 = 0x5041_5452;
const CHOICE_STREAM: u64 = 0x4348_4f49;
const EVAL_STREAM: u64 = 0x4556_414c;

/// An opponent that plays a uniformly drawn member of a pool each episode (the draw is a
/// function of the episode's seed, so rollouts stay reproducible). Against a best-responder
/// it is the average strategy of the pool.
pub struct MixturePlayer {
    layout: Layout,
    pool: Arc<Vec<Arc<Vec<f32>>>>,
    current: Option<(usize, NativeMlp)>,
}

impl MixturePlayer {
    pub fn new(layout: Layout, pool: Arc<Vec<Arc<Vec<f32>>>>) -> Result<Self> {
        if pool.is_empty() {
            return Err(anyhow!("a mixture needs at least one policy"));
        }
        Ok(MixturePlayer {
            layout,
            pool,
            current: None,
        })
    }

    /// The member an episode with this reset seed plays.
    pub fn member_for(&self, seed: u64) -> usize {
        (derive_seed(seed, 0x4d49_5854) % self.pool.len() as u64) as usize
    }
}

impl Player for MixturePlayer {
    fn label(&self) -> String {
        format!("mixture of {} past policies", self.pool.len())
    }
    fn reset(&mut self, seed: u64) -> Result<(), GuestError> {
        let i = self.member_for(seed);
        if self.current.as_ref().map(|c| c.0) != Some(i) {
            let mlp = NativeMlp::new(&self.layout, &self.pool[i]).map_err(|e| {
                GuestError::new(
                    "mixture",
                    patrol_runtime::ErrorKind::Refused {
                        call: "reset",
                        message: e,
                    },
                )
            })?;
            self.current = Some((i, mlp));
        }
        Ok(())
    }
    fn act(&mut self, obs: &[f32]) -> Result<Distribution, GuestError> {
        if self.current.is_none() {
            self.reset(0)?;
        }
        Ok(self
            .current
            .as_mut()
            .expect("reset above")
            .1
            .distribution(obs))
    }
    fn observe(&mut self, _: f32, _: Option<&Action>, _: bool) -> Result<(), GuestError> {
        Ok(())
    }
}

/// Whom a side trains against this round.
enum Opponent {
    /// One fixed policy (its parameters), with its index in the history for the log.
    Fixed(Vec<f32>, usize),
    /// The uniform mixture of the whole history.
    Mixture(Arc<Vec<Arc<Vec<f32>>>>),
}

/// Runs a baseline (every [`Method`] but PATROL).
pub fn baseline(
    method: Method,
    problem: &Problem,
    cfg: &SolverConfig,
    seed: u64,
    progress: &mut Progress,
    checkpoints: &mut Checkpoints,
) -> Result<Solution> {
    if method == Method::Patrol {
        return Err(anyhow!("PATROL is not a baseline; call solvers::patrol"));
    }
    problem.check(1)?;
    let game = problem.game;
    let symmetric = cfg.symmetric
        && problem.layouts[0] == problem.layouts[1]
        && method != Method::IteratedAdversarial;
    let mut meter = Meter::new();
    let learner_seed = |side: usize| derive_seed(seed ^ LEARNER_STREAM, side as u64);
    let mut learners = [
        Learner::from_params(
            problem.layouts[0].clone(),
            problem.starts[0][0].clone(),
            learner_seed(0),
        )?,
        Learner::from_params(
            problem.layouts[1].clone(),
            if symmetric {
                problem.starts[0][0].clone()
            } else {
                problem.starts[1][0].clone()
            },
            learner_seed(1),
        )?,
    ];
    let mut choice_rng = ChaCha8Rng::seed_from_u64(derive_seed(seed, CHOICE_STREAM));
    let params = |l: &[Learner; 2]| -> [Vec<f32>; 2] {
        if symmetric {
            [l[0].params(), l[0].params()]
        } else {
            [l[0].params(), l[1].params()]
        }
    };
    let pops = |p: &[Vec<f32>; 2]| -> Populations { [vec![p[0].clone()], vec![p[1].clone()]] };
    // Snapshots of each side, oldest first (the starting policy included).
    let start = params(&learners);
    let mut history: [Vec<Arc<Vec<f32>>>; 2] = [
        vec![Arc::new(start[0].clone())],
        vec![Arc::new(start[1].clone())],
    ];
    let mut log = vec![meter.log(method, 0)];
    // Each side's last training return (NaN until it trains: iterated-adversarial's
    // player 1 waits for its first phase).
    let mut returns = if method == Method::IteratedAdversarial {
        [f64::NAN; 2]
    } else {
        [0.0f64; 2]
    };
    let save = |save: &mut Option<&mut SaveState>,
                learners: &[Learner; 2],
                history: &[Vec<Arc<Vec<f32>>>; 2],
                choice_rng: &ChaCha8Rng,
                returns: [f64; 2],
                meter: &Meter,
                log: &[IterationLog]| {
        match save {
            Some(f) => f(&RunState {
                method,
                seed,
                config: config_text(cfg),
                iteration: log.len() - 1,
                learners: [0, 1].map(|s| vec![learners[s].checkpoint()]),
                train_samples: meter.train,
                eval_samples: meter.eval,
                seconds: meter.seconds(),
                eval_seconds: meter.eval_seconds,
                log: log.to_vec(),
                table: None,
                history: [0, 1].map(|s| {
                    history[s]
                        .iter()
                        .map(|p| p.iter().map(|x| x.to_bits()).collect())
                        .collect()
                }),
                choice_rng: Some(RngState::of(choice_rng)),
                returns: returns.map(f64::to_bits),
                format: RunState::FORMAT,
            }),
            None => Ok(()),
        }
    };
    match checkpoints.from.take() {
        Some(state) => {
            let [mut a, mut b] = state.restore_learners()?;
            let (Some(l0), Some(l1), true) = (a.pop(), b.pop(), a.is_empty() && b.is_empty())
            else {
                return Err(anyhow!("the checkpoint does not hold one learner per side"));
            };
            learners = [l0, l1];
            history = state.history.clone().map(|h| {
                h.into_iter()
                    .map(|p| Arc::new(p.into_iter().map(f32::from_bits).collect()))
                    .collect()
            });
            choice_rng = state
                .choice_rng
                .as_ref()
                .ok_or_else(|| anyhow!("the checkpoint has no generator state"))?
                .restore();
            returns = state.returns.map(f64::from_bits);
            meter = Meter::resumed(&state);
            log = state.log;
        }
        None => {
            progress(&log[0], &pops(&start));
            save(
                &mut checkpoints.save,
                &learners,
                &history,
                &choice_rng,
                returns,
                &meter,
                &log,
            )?;
        }
    }
    // Logged iterations already done (all but the first on a resumed run).
    let done = log.len() - 1;

    let l = cfg.inner_iterations;
    let per_iteration = cfg.pairs.max(1);
    let rounds = cfg.iterations * per_iteration;
    let mut train_game = super::TrainGame::new(game, cfg)?;
    let train = |learner: &mut Learner,
                 side: usize,
                 opp: &Opponent,
                 iters: u32,
                 game: &dyn patrol_games::Game|
     -> Result<TrainStats> {
        let layout = &problem.layouts[1 - side];
        let factory = || -> Result<Box<dyn Player>> {
            Ok(match opp {
                Opponent::Fixed(p, _) => Box::new(NativePolicy::new("opponent", layout, p)?),
                Opponent::Mixture(pool) => {
                    Box::new(MixturePlayer::new(layout.clone(), pool.clone())?)
                }
            })
        };
        let seed = learner_seed(side);
        if method == Method::SelfPlayVb {
            let mut a2c = cfg.a2c.clone();
            a2c.envs = cfg.ppo.envs;
            a2c.steps_per_env = cfg.ppo.steps_per_env;
            learner.train_a2c_against(game, side, &factory, iters, &a2c, seed, &mut |_| {})
        } else {
            learner.train_against(game, side, &factory, iters, &cfg.ppo, seed, &mut |_| {})
        }
    };

    if method == Method::IteratedAdversarial {
        // Chunks of l iterations of the side in its best-response phase; player 2 (the
        // adversary of the fixed player 1) goes first.
        let chunks = 2 * rounds;
        let phase_chunks = (cfg.adversarial_phase as usize).div_ceil(l as usize).max(1);
        for c in done * 2 * per_iteration..chunks {
            let side = if (c / phase_chunks).is_multiple_of(2) {
                1
            } else {
                0
            };
            let frozen = learners[1 - side].params();
            let g = train_game.at(game, c as f64 / chunks as f64)?;
            let stats = train(&mut learners[side], side, &Opponent::Fixed(frozen, 0), l, g)?;
            meter.train += stats.samples;
            returns[side] = stats.last_mean_return;
            if (c + 1) % (2 * per_iteration) == 0 {
                let p = params(&learners);
                let entry = IterationLog {
                    train_return: Some(returns),
                    ..meter.log(method, (c + 1) / (2 * per_iteration))
                };
                progress(&entry, &pops(&p));
                log.push(entry);
                save(
                    &mut checkpoints.save,
                    &learners,
                    &history,
                    &choice_rng,
                    returns,
                    &meter,
                    &log,
                )?;
            }
        }
    } else {
        let mut opponents = Vec::new();
        for r in done * per_iteration..rounds {
            let snap = params(&learners);
            let mut chosen = [0usize; 2];
            let sides: &[usize] = if symmetric { &[0] } else { &[0, 1] };
            for &side in sides {
                let other = 1 - side;
                let opp = match method {
                    Method::SelfPlayLatest => {
                        Opponent::Fixed(snap[other].clone(), history[other].len())
                    }
                    Method::SelfPlay | Method::SelfPlayVb => {
                        let i = choice_rng.random_range(0..history[other].len());
                        Opponent::Fixed(history[other][i].to_vec(), i)
                    }
                    Method::SelfPlayVa => {
                        // Candidates: the last va_pool snapshots and the latest policy.
                        let from = history[other].len().saturating_sub(cfg.va_pool);
                        let cands: Vec<&[f32]> = history[other][from..]
                            .iter()
                            .map(|p| &p[..])
                            .chain([snap[other].as_slice()])
                            .collect();
                        let mut values = Vec::with_capacity(cands.len());
                        // Every candidate plays the same episode seeds (common random
                        // numbers, as PATROL's value table): the comparison between them
                        // then measures the candidates, not the draws.
                        let eval_seed =
                            derive_seed(seed ^ EVAL_STREAM, ((r as u64) << 32) | side as u64);
                        let me = (&problem.layouts[side], snap[side].as_slice());
                        for &cand in &cands {
                            let them = (&problem.layouts[other], cand);
                            let (p1, p2) = if side == 0 { (me, them) } else { (them, me) };
                            let started = std::time::Instant::now();
                            let (v, steps) =
                                estimate_pair(game, p1, p2, cfg.eval_episodes, eval_seed)?;
                            meter.eval += steps;
                            meter.eval_seconds += started.elapsed().as_secs_f64();
                            values.push(v);
                        }
                        let best = strongest_past_opponent(&values, side);
                        Opponent::Fixed(cands[best].to_vec(), from + best)
                    }
                    Method::FictitiousPlay => Opponent::Mixture(Arc::new(history[other].clone())),
                    Method::Patrol | Method::IteratedAdversarial => unreachable!(),
                };
                if let Opponent::Fixed(_, i) = &opp {
                    chosen[side] = *i;
                }
                let g = train_game.at(game, r as f64 / rounds as f64)?;
                let stats = train(&mut learners[side], side, &opp, l, g)?;
                meter.train += stats.samples;
                returns[side] = stats.last_mean_return;
            }
            if symmetric {
                returns[1] = -returns[0];
            }
            let p = params(&learners);
            let keep = match method {
                Method::SelfPlayVa => (r + 1) % cfg.va_snapshot_every == 0,
                _ => true,
            };
            if keep {
                for side in 0..2 {
                    history[side].push(Arc::new(p[side].clone()));
                }
            }
            if matches!(
                method,
                Method::SelfPlay | Method::SelfPlayVa | Method::SelfPlayVb
            ) {
                // Indices into the other side's history: [player 1's opponent, player 2's].
                opponents.push([chosen[0], chosen[1]]);
            }
            if (r + 1) % per_iteration == 0 {
                let entry = IterationLog {
                    opponents: std::mem::take(&mut opponents),
                    train_return: Some(returns),
                    ..meter.log(method, (r + 1) / per_iteration)
                };
                progress(&entry, &pops(&p));
                log.push(entry);
                save(
                    &mut checkpoints.save,
                    &learners,
                    &history,
                    &choice_rng,
                    returns,
                    &meter,
                    &log,
                )?;
            }
        }
    }
    let policies = params(&learners);
    Ok(Solution {
        method,
        seed,
        policies,
        picked: None,
        final_table: None,
        samples: meter.train + meter.eval,
        train_samples: meter.train,
        eval_samples: meter.eval,
        side_iterations: cfg.side_budget(),
        optimizer_steps: cfg.optimizer_steps(method),
        seconds: meter.seconds(),
        eval_seconds: meter.eval_seconds,
        log,
    })
}
