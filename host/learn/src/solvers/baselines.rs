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
use crate::rollout::{NativePolicy, OpponentSpec, Params, RemoteRollouts};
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
        let mut out = Distribution::Categorical { logits: Vec::new() };
        self.act_into(obs, &mut out)?;
        Ok(out)
    }
    fn act_into(&mut self, obs: &[f32], out: &mut Distribution) -> Result<(), GuestError> {
        if self.current.is_none() {
            self.reset(0)?;
        }
        let mlp = &mut self.current.as_mut().expect("reset above").1;
        mlp.distribution_into(obs, out);
        Ok(())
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

/// Runs a baseline (every [`Method`] but PATROL): starts (or resumes) the run, plays its
/// rounds, and returns what it trained.
pub fn baseline(
    method: Method,
    problem: &Problem,
    cfg: &SolverConfig,
    seed: u64,
    progress: &mut Progress,
    checkpoints: &mut Checkpoints,
) -> Result<Solution> {
    if method.is_patrol() {
        return Err(anyhow!("{method} is not a baseline; call solvers::patrol"));
    }
    problem.check(1)?;
    let mut run = Run::start(method, problem, cfg, seed)?;
    match checkpoints.from.take() {
        Some(state) => run.resume(state)?,
        None => {
            progress(&run.log[0], &run.populations());
            run.save(&mut checkpoints.save)?;
        }
    }
    // Logged iterations already done (all but the first on a resumed run).
    let done = run.log.len() - 1;
    let mut train_game = super::TrainGame::new(problem.game, cfg)?;
    if method == Method::IteratedAdversarial {
        run.iterated_adversarial(done, &mut train_game, progress, checkpoints)?;
    } else {
        run.rounds(done, &mut train_game, progress, checkpoints)?;
    }
    Ok(run.solution())
}

/// A baseline run: its settings, and the state a checkpoint holds (both learners, each
/// side's snapshots, the opponent-choice generator, the last training returns, the meter and
/// the log).
struct Run<'a> {
    method: Method,
    problem: &'a Problem<'a>,
    cfg: &'a SolverConfig,
    seed: u64,
    /// One policy for both sides (a symmetric game under self-play).
    symmetric: bool,
    learners: [Learner; 2],
    /// Snapshots of each side, oldest first (the starting policy included).
    history: [Vec<Arc<Vec<f32>>>; 2],
    choice_rng: ChaCha8Rng,
    /// Each side's last training return (NaN until it trains: iterated-adversarial's
    /// player 1 waits for its first phase).
    returns: [f64; 2],
    meter: Meter,
    log: Vec<IterationLog>,
}

impl<'a> Run<'a> {
    fn start(
        method: Method,
        problem: &'a Problem<'a>,
        cfg: &'a SolverConfig,
        seed: u64,
    ) -> Result<Self> {
        let symmetric = cfg.symmetric
            && problem.layouts[0] == problem.layouts[1]
            && method != Method::IteratedAdversarial;
        let start = |side: usize| {
            if symmetric {
                problem.starts[0][0].clone()
            } else {
                problem.starts[side][0].clone()
            }
        };
        let learner = |side: usize| {
            Learner::from_params(
                problem.layouts[side].clone(),
                start(side),
                Self::learner_seed(seed, side),
            )
        };
        let meter = Meter::new();
        let mut run = Run {
            method,
            problem,
            cfg,
            seed,
            symmetric,
            learners: [learner(0)?, learner(1)?],
            history: [Vec::new(), Vec::new()],
            choice_rng: ChaCha8Rng::seed_from_u64(derive_seed(seed, CHOICE_STREAM)),
            returns: if method == Method::IteratedAdversarial {
                [f64::NAN; 2]
            } else {
                [0.0f64; 2]
            },
            log: vec![meter.log(method, 0)],
            meter,
        };
        run.history = run.params().map(|p| vec![Arc::new(p)]);
        Ok(run)
    }

    fn learner_seed(seed: u64, side: usize) -> u64 {
        derive_seed(seed ^ LEARNER_STREAM, side as u64)
    }

    /// Continues from an interrupted run's state.
    fn resume(&mut self, state: RunState) -> Result<()> {
        let [mut a, mut b] = state.restore_learners()?;
        let (Some(l0), Some(l1), true) = (a.pop(), b.pop(), a.is_empty() && b.is_empty()) else {
            return Err(anyhow!("the checkpoint does not hold one learner per side"));
        };
        self.learners = [l0, l1];
        self.history = state.history.clone().map(|h| {
            h.into_iter()
                .map(|p| Arc::new(p.into_iter().map(f32::from_bits).collect()))
                .collect()
        });
        self.choice_rng = state
            .choice_rng
            .as_ref()
            .ok_or_else(|| anyhow!("the checkpoint has no generator state"))?
            .restore();
        self.returns = state.returns.map(f64::from_bits);
        self.meter = Meter::resumed(&state);
        self.log = state.log;
        Ok(())
    }

    /// Both sides' current policies (one learner's twice when symmetric).
    fn params(&self) -> [Vec<f32>; 2] {
        let second = if self.symmetric { 0 } else { 1 };
        [self.learners[0].params(), self.learners[second].params()]
    }

    /// The current policies as one-member populations, for the progress callback.
    fn populations(&self) -> Populations {
        self.params().map(|p| vec![p])
    }

    /// The run's state after the last logged iteration.
    fn state(&self) -> RunState {
        RunState {
            method: self.method,
            seed: self.seed,
            config: config_text(self.cfg),
            iteration: self.log.len() - 1,
            learners: [0, 1].map(|s| vec![self.learners[s].checkpoint()]),
            train_samples: self.meter.train,
            eval_samples: self.meter.eval,
            seconds: self.meter.seconds(),
            eval_seconds: self.meter.eval_seconds,
            log: self.log.clone(),
            table: None,
            history: self.history.each_ref().map(|h| {
                h.iter()
                    .map(|p| p.iter().map(|x| x.to_bits()).collect())
                    .collect()
            }),
            choice_rng: Some(RngState::of(&self.choice_rng)),
            returns: self.returns.map(f64::to_bits),
            format: RunState::FORMAT,
        }
    }

    fn save(&self, save: &mut Option<&mut SaveState>) -> Result<()> {
        match save {
            Some(f) => f(&self.state()),
            None => Ok(()),
        }
    }

    /// Logs iteration `iteration` (with the opponents chosen since the last one), reports it
    /// and saves the state.
    fn log_iteration(
        &mut self,
        iteration: usize,
        opponents: Vec<[usize; 2]>,
        progress: &mut Progress,
        checkpoints: &mut Checkpoints,
    ) -> Result<()> {
        let entry = IterationLog {
            opponents,
            train_return: Some(self.returns),
            ..self.meter.log(self.method, iteration)
        };
        progress(&entry, &self.populations());
        self.log.push(entry);
        self.save(&mut checkpoints.save)
    }

    /// `iters` training iterations of `side` against `opp` on `game` (PPO, or A2C for
    /// self-play-VB), counted in the meter; the rollouts on the problem's workers if it has
    /// them (`shaping`: the game's shaping weight now).
    fn train(
        &mut self,
        side: usize,
        opp: &Opponent,
        iters: u32,
        game: &dyn patrol_games::Game,
        shaping: Option<f32>,
    ) -> Result<()> {
        let how = self.how();
        let stats = how.train(
            &mut self.learners[side],
            side,
            opp,
            iters,
            game,
            shaping,
            self.problem.workers,
        )?;
        self.record(side, &stats);
        Ok(())
    }

    /// What training a side needs of the run, apart from the run (so both sides can train
    /// at once).
    fn how(&self) -> HowToTrain<'a> {
        HowToTrain {
            method: self.method,
            layouts: &self.problem.layouts,
            cfg: self.cfg,
            seed: self.seed,
        }
    }

    fn record(&mut self, side: usize, stats: &TrainStats) {
        self.meter.train += stats.samples;
        self.returns[side] = stats.last_mean_return;
    }

    /// Iterated adversarial retraining: chunks of `l` iterations of the side in its
    /// best-response phase against the other frozen; player 2 (the adversary of the fixed
    /// player 1) goes first.
    fn iterated_adversarial(
        &mut self,
        done: usize,
        train_game: &mut super::TrainGame,
        progress: &mut Progress,
        checkpoints: &mut Checkpoints,
    ) -> Result<()> {
        let (cfg, game) = (self.cfg, self.problem.game);
        let l = cfg.inner_iterations;
        let per_iteration = cfg.pairs.max(1);
        let chunks = 2 * cfg.iterations * per_iteration;
        let phase_chunks = (cfg.adversarial_phase as usize).div_ceil(l as usize).max(1);
        for c in done * 2 * per_iteration..chunks {
            let side = if (c / phase_chunks).is_multiple_of(2) {
                1
            } else {
                0
            };
            let frozen = self.learners[1 - side].params();
            let (g, w) = train_game.at(game, c as f64 / chunks as f64)?;
            self.train(side, &Opponent::Fixed(frozen, 0), l, g, w)?;
            if (c + 1) % (2 * per_iteration) == 0 {
                self.log_iteration(
                    (c + 1) / (2 * per_iteration),
                    Vec::new(),
                    progress,
                    checkpoints,
                )?;
            }
        }
        Ok(())
    }

    /// The other baselines: `I · K` rounds, each training every side (one when symmetric)
    /// `l` iterations against the opponent its method picks, then taking snapshots.
    fn rounds(
        &mut self,
        done: usize,
        train_game: &mut super::TrainGame,
        progress: &mut Progress,
        checkpoints: &mut Checkpoints,
    ) -> Result<()> {
        let (cfg, game) = (self.cfg, self.problem.game);
        let per_iteration = cfg.pairs.max(1);
        let rounds = cfg.iterations * per_iteration;
        let mut opponents = Vec::new();
        for r in done * per_iteration..rounds {
            let snap = self.params();
            let mut chosen = [0usize; 2];
            let sides: &[usize] = if self.symmetric { &[0] } else { &[0, 1] };
            // Each side's opponent comes from the round's snapshots and the histories, never
            // from the other side's training this round: pick both (in side order, as the
            // choices draw from one generator), then train them at once (with workers, one
            // side's update runs here while the other side's batch is played there).
            let mut opps = Vec::with_capacity(2);
            for &side in sides {
                let opp = self.opponent(side, r, &snap)?;
                if let Opponent::Fixed(_, i) = &opp {
                    chosen[side] = *i;
                }
                opps.push(opp);
            }
            let (g, w) = train_game.at(game, r as f64 / rounds as f64)?;
            let iters = cfg.inner_iterations;
            match &opps[..] {
                [o0, o1] => {
                    let (how, workers) = (self.how(), self.problem.workers);
                    let [l0, l1] = &mut self.learners;
                    let (g0, g1) = (g.boxed_clone(), g.boxed_clone());
                    let stats = super::train_both(
                        workers,
                        move || how.train(l0, 0, o0, iters, g0.as_ref(), w, workers),
                        move || how.train(l1, 1, o1, iters, g1.as_ref(), w, workers),
                    )?;
                    for (side, st) in stats.iter().enumerate() {
                        self.record(side, st);
                    }
                }
                _ => {
                    for (&side, opp) in sides.iter().zip(&opps) {
                        self.train(side, opp, iters, g, w)?;
                    }
                }
            }
            if self.symmetric {
                self.returns[1] = -self.returns[0];
            }
            let keep = match self.method {
                Method::SelfPlayVa => (r + 1) % cfg.va_snapshot_every == 0,
                _ => true,
            };
            if keep {
                let p = self.params();
                for (side, p) in p.into_iter().enumerate() {
                    self.history[side].push(Arc::new(p));
                }
            }
            if matches!(
                self.method,
                Method::SelfPlay | Method::SelfPlayVa | Method::SelfPlayVb
            ) {
                // Indices into the other side's history: [player 1's opponent, player 2's].
                opponents.push(chosen);
            }
            if (r + 1) % per_iteration == 0 {
                let iteration = (r + 1) / per_iteration;
                self.log_iteration(
                    iteration,
                    std::mem::take(&mut opponents),
                    progress,
                    checkpoints,
                )?;
            }
        }
        Ok(())
    }

    /// Whom `side` trains against in round `r`, by the method; `snap` holds both sides'
    /// policies at the round's start.
    fn opponent(&mut self, side: usize, r: usize, snap: &[Vec<f32>; 2]) -> Result<Opponent> {
        let other = 1 - side;
        let history = &self.history[other];
        Ok(match self.method {
            Method::SelfPlayLatest => Opponent::Fixed(snap[other].clone(), history.len()),
            Method::SelfPlay | Method::SelfPlayVb => {
                let i = self.choice_rng.random_range(0..history.len());
                Opponent::Fixed(history[i].to_vec(), i)
            }
            Method::SelfPlayVa => self.strongest_past(side, r, snap)?,
            Method::FictitiousPlay => Opponent::Mixture(Arc::new(history.clone())),
            Method::Patrol | Method::PatrolProximal | Method::IteratedAdversarial => {
                unreachable!()
            }
        })
    }

    /// self-play-VA's opponent: of the other side's last `va_pool` snapshots and its latest
    /// policy, the one that holds `side`'s value lowest, each evaluated over `M` episodes.
    fn strongest_past(&mut self, side: usize, r: usize, snap: &[Vec<f32>; 2]) -> Result<Opponent> {
        let (cfg, problem, other) = (self.cfg, self.problem, 1 - side);
        let history = &self.history[other];
        let from = history.len().saturating_sub(cfg.va_pool);
        let cands: Vec<&[f32]> = history[from..]
            .iter()
            .map(|p| &p[..])
            .chain([snap[other].as_slice()])
            .collect();
        let mut values = Vec::with_capacity(cands.len());
        // Every candidate plays the same episode seeds (common random numbers, as PATROL's
        // value table): the comparison between them then measures the candidates, not the
        // draws.
        let eval_seed = derive_seed(self.seed ^ EVAL_STREAM, ((r as u64) << 32) | side as u64);
        let me = (&problem.layouts[side], snap[side].as_slice());
        for &cand in &cands {
            let them = (&problem.layouts[other], cand);
            let (p1, p2) = if side == 0 { (me, them) } else { (them, me) };
            let started = std::time::Instant::now();
            let (v, steps) = estimate_pair(
                problem.game,
                problem.workers.as_ref(),
                p1,
                p2,
                cfg.eval_episodes,
                eval_seed,
            )?;
            self.meter.eval += steps;
            self.meter.eval_seconds += started.elapsed().as_secs_f64();
            values.push(v);
        }
        let best = strongest_past_opponent(&values, side);
        Ok(Opponent::Fixed(cands[best].to_vec(), from + best))
    }

    fn solution(self) -> Solution {
        let policies = self.params();
        let meter = &self.meter;
        Solution {
            method: self.method,
            seed: self.seed,
            policies,
            picked: None,
            final_table: None,
            samples: meter.train + meter.eval,
            train_samples: meter.train,
            eval_samples: meter.eval,
            side_iterations: self.cfg.side_budget(),
            optimizer_steps: self.cfg.optimizer_steps(self.method),
            seconds: meter.seconds(),
            eval_seconds: meter.eval_seconds,
            log: self.log,
        }
    }
}

/// The settings a side's training reads ([`Run::how`]).
#[derive(Clone, Copy)]
struct HowToTrain<'a> {
    method: Method,
    layouts: &'a [Layout; 2],
    cfg: &'a SolverConfig,
    seed: u64,
}

impl HowToTrain<'_> {
    /// `iters` training iterations of `learner` (side `side`) against `opp` on `game`: PPO,
    /// or A2C for self-play-VB; the rollouts on `workers` if given.
    #[allow(clippy::too_many_arguments)]
    fn train(
        &self,
        learner: &mut Learner,
        side: usize,
        opp: &Opponent,
        iters: u32,
        game: &dyn patrol_games::Game,
        shaping: Option<f32>,
        workers: Option<super::Workers>,
    ) -> Result<TrainStats> {
        let layout = &self.layouts[1 - side];
        let factory = || -> Result<Box<dyn Player>> {
            Ok(match opp {
                Opponent::Fixed(p, _) => Box::new(NativePolicy::new("opponent", layout, p)?),
                Opponent::Mixture(pool) => {
                    Box::new(MixturePlayer::new(layout.clone(), pool.clone())?)
                }
            })
        };
        let remote = workers.map(|workers| RemoteRollouts {
            workers,
            shaping,
            opponent: match opp {
                Opponent::Fixed(p, _) => OpponentSpec::Native {
                    layout: layout.clone(),
                    params: Params(p.clone()),
                },
                Opponent::Mixture(pool) => OpponentSpec::Pool {
                    layout: layout.clone(),
                    members: pool.iter().map(|p| Params(p.to_vec())).collect(),
                },
            },
        });
        let remote = remote.as_ref();
        let seed = Run::learner_seed(self.seed, side);
        let cfg = self.cfg;
        if self.method == Method::SelfPlayVb {
            let mut a2c = cfg.a2c.clone();
            a2c.envs = cfg.ppo.envs;
            a2c.steps_per_env = cfg.ppo.steps_per_env;
            learner.train_a2c_against_on(
                remote,
                game,
                side,
                &factory,
                iters,
                &a2c,
                seed,
                &mut |_| {},
            )
        } else {
            learner.train_against_on(
                remote,
                game,
                side,
                &factory,
                iters,
                &cfg.ppo,
                seed,
                &mut |_| {},
                None,
            )
        }
    }
}
