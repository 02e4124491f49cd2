//! The value function of the paper's Eqn 7 and the value estimates PATROL's solvers compare.
//!
//! - [`hoeffding_epsilon`]: with `m` episodes whose returns lie in a range of width `range`,
//!   the mean return is within `ε = range · sqrt(ln(2/p) / (2m))` of the true value with
//!   probability at least `1 - p` ([`episodes_for`] inverts it).
//! - [`PairEvaluator::estimate`]: `V1(π1, π2)` of a pair, the mean Monte-Carlo return of
//!   player 1 over `M` episodes played in parallel (fixed chunks, seeded: thread-count
//!   independent), with its Hoeffding ε. For one-shot toy games this *is* the pair's value.
//! - [`ValueFunction`]: `V_η(s)`, an MLP (or a learned scalar) fitted by Adam to Monte-Carlo
//!   returns-to-go, minimising `Σ (V_η(s_t) - G_t)^2` (Eqn 7), for games whose value depends
//!   on the state.

use anyhow::Result;
use patrol_games::Game;
use patrol_runtime::{Head, Layout};
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::init::init_params;
use crate::net::{Adam, NetLayout, Workspace};
use crate::rollout::PlayerFactory;
use crate::work::{Resources, Work};

/// Hoeffding's ε: `range · sqrt(ln(2/p) / (2m))`.
pub fn hoeffding_epsilon(m: u64, range: f64, p: f64) -> f64 {
    range * ((2.0 / p).ln() / (2.0 * m.max(1) as f64)).sqrt()
}

/// The fewest episodes whose Hoeffding ε is at most `epsilon`.
pub fn episodes_for(epsilon: f64, range: f64, p: f64) -> u64 {
    (range * range * (2.0 / p).ln() / (2.0 * epsilon * epsilon)).ceil() as u64
}

/// Evaluation episodes `start..end` (episode `e` seeded `derive_seed(seed, e)`) between two
/// native MLP policies, as a unit of work: one chunk of [`PairEvaluator::mean_return`].
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct EvalWork {
    /// The game's registry description.
    pub game: String,
    pub players: [NativeSide; 2],
    pub seed: u64,
    pub start: u64,
    pub end: u64,
}

/// A native MLP policy in a work item: its layout and parameters (as bits on the wire).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct NativeSide {
    pub layout: Layout,
    #[serde(with = "crate::work::f32s_bits")]
    pub params: Vec<f32>,
}

/// A chunk's player-1 returns summed in episode order from 0, and its steps.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ChunkSum {
    #[serde(with = "crate::work::f64_bits")]
    pub sum: f64,
    pub steps: u64,
}

/// The most episodes one evaluation item may ask for.
pub const MAX_EVAL_ITEM_EPISODES: u64 = 1 << 20;

impl Work for EvalWork {
    const KIND: &'static str = "eval-chunk";
    type Output = ChunkSum;

    fn run(&self, resources: &dyn Resources) -> Result<ChunkSum> {
        let n = self
            .end
            .checked_sub(self.start)
            .filter(|&n| n <= MAX_EVAL_ITEM_EPISODES);
        let Some(_) = n else {
            anyhow::bail!(
                "episodes {}..{} are not a range of at most {MAX_EVAL_ITEM_EPISODES}",
                self.start,
                self.end
            );
        };
        let mut game = resources.game(&self.game)?;
        let [a, b] = &self.players;
        let played = crate::matches::play_range(
            game.as_mut(),
            [
                &|| {
                    Ok(Box::new(crate::rollout::NativePolicy::new(
                        "player 1", &a.layout, &a.params,
                    )?))
                },
                &|| {
                    Ok(Box::new(crate::rollout::NativePolicy::new(
                        "player 2", &b.layout, &b.params,
                    )?))
                },
            ],
            self.seed,
            self.start..self.end,
        )?;
        // Summed in episode order from 0, as `PairEvaluator::mean_return` sums a chunk.
        let (mut sum, mut steps) = (0.0f64, 0u64);
        for r in &played {
            sum += r.returns[0];
            steps += u64::from(r.steps);
        }
        Ok(ChunkSum { sum, steps })
    }
}

/// `V1(π1, π2)` estimated from episodes, with its guarantee.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ValueEstimate {
    /// Player 1's mean return.
    pub value: f64,
    pub episodes: u64,
    /// `|value - V1| <= epsilon` with probability `confidence`.
    pub epsilon: f64,
    pub confidence: f64,
    /// The sample standard error (a tighter, asymptotic yardstick).
    pub std_error: f64,
}

/// How solvers estimate the value of a pair.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PairEvaluator {
    /// `M`, episodes per estimate.
    pub episodes: u64,
    /// The width of the range player 1's return lies in (e.g. 2 for ±1 payoffs).
    pub reward_range: f64,
    /// Failure probability `p` of the Hoeffding bound.
    pub p: f64,
    /// Episodes per pair of fresh players (one Store per worker at a time).
    pub chunk: u64,
}

impl PairEvaluator {
    /// The ε every estimate of this evaluator carries.
    pub fn epsilon(&self) -> f64 {
        hoeffding_epsilon(self.episodes, self.reward_range, self.p)
    }

    /// Plays `episodes` episodes of `p1` against `p2` (episode `i` seeded
    /// `derive_seed(seed, i)`), on the current rayon pool.
    pub fn estimate(
        &self,
        game: &dyn Game,
        p1: &PlayerFactory,
        p2: &PlayerFactory,
        seed: u64,
    ) -> Result<ValueEstimate> {
        let returns = self.returns(game, p1, p2, seed)?;
        let n = returns.len().max(1) as f64;
        let mean = returns.iter().sum::<f64>() / n;
        let var = returns.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / (n - 1.0).max(1.0);
        Ok(ValueEstimate {
            value: mean,
            episodes: returns.len() as u64,
            epsilon: self.epsilon(),
            confidence: 1.0 - self.p,
            std_error: (var / n).sqrt(),
        })
    }

    /// Player 1's mean return over the episodes, and the steps played, in constant memory.
    /// The sum is taken chunk by chunk (each chunk's returns in order from 0, then the chunk
    /// sums in order), the same at any thread count.
    pub fn mean_return(
        &self,
        game: &dyn Game,
        p1: &PlayerFactory,
        p2: &PlayerFactory,
        seed: u64,
    ) -> Result<(f64, u64)> {
        let chunk = self.chunk.max(1);
        let (mut sum, mut part, mut steps, mut seen) = (0.0f64, 0.0f64, 0u64, 0u64);
        crate::matches::play_factories(game, [p1, p2], self.episodes, seed, chunk, &mut |r| {
            part += r.returns[0];
            steps += u64::from(r.steps);
            seen += 1;
            if seen % chunk == 0 || seen == self.episodes {
                sum += part;
                part = 0.0;
            }
        })?;
        Ok((sum / self.episodes.max(1) as f64, steps))
    }

    /// Player 1's return of every episode, in order.
    pub fn returns(
        &self,
        game: &dyn Game,
        p1: &PlayerFactory,
        p2: &PlayerFactory,
        seed: u64,
    ) -> Result<Vec<f64>> {
        let mut out = Vec::with_capacity(self.episodes.min(1 << 20) as usize);
        crate::matches::play_factories(
            game,
            [p1, p2],
            self.episodes,
            seed,
            self.chunk,
            &mut |r| out.push(r.returns[0]),
        )?;
        Ok(out)
    }
}

impl Default for PairEvaluator {
    fn default() -> Self {
        PairEvaluator {
            episodes: 1000,
            reward_range: 2.0,
            p: 0.05,
            chunk: 16,
        }
    }
}

/// Discounted returns-to-go of each step; `dones[t]` ends an episode after step `t`.
pub fn monte_carlo_returns(rewards: &[f32], dones: &[bool], gamma: f64) -> Vec<f32> {
    let mut out = vec![0.0f32; rewards.len()];
    let mut g = 0.0f64;
    for t in (0..rewards.len()).rev() {
        if dones[t] {
            g = 0.0;
        }
        g = f64::from(rewards[t]) + gamma * g;
        out[t] = g as f32;
    }
    out
}

/// `V_η`: a value network fitted by Adam to Monte-Carlo returns (Eqn 7).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ValueFunction {
    pub layout: Layout,
    #[serde(with = "crate::checkpoint::f32_bits")]
    pub params: Vec<f32>,
    pub adam: Adam,
}

impl ValueFunction {
    /// A tanh MLP `obs -> hidden... -> 1`; `hidden = []` gives a learned scalar (toy games).
    pub fn new(obs_size: u32, hidden: &[u32], seed: u64) -> Self {
        let head = Head::Categorical { n: 1 };
        let layout = if hidden.is_empty() {
            Layout {
                layers: vec![],
                ..Layout::mlp(obs_size, &[], patrol_runtime::Activation::Tanh, head)
            }
        } else {
            Layout::mlp(obs_size, hidden, patrol_runtime::Activation::Tanh, head)
        };
        let params = init_params(&layout, seed, 1.0);
        let adam = Adam::new(params.len(), 1e-5);
        ValueFunction {
            layout,
            params,
            adam,
        }
    }

    /// `V_η` of `rows` observations.
    pub fn predict(&self, obs: &[f32]) -> Vec<f32> {
        let net = NetLayout::new(&self.layout);
        let rows = obs.len() / net.obs_size.max(1);
        net.forward(&self.params, obs, rows, &mut Workspace::default())
            .to_vec()
    }

    /// Minimises the mean squared error to `returns` by Adam over shuffled minibatches;
    /// returns the final mean squared error over all rows.
    pub fn fit(
        &mut self,
        obs: &[f32],
        returns: &[f32],
        epochs: usize,
        minibatch: usize,
        lr: f64,
        seed: u64,
    ) -> f64 {
        let net = NetLayout::new(&self.layout);
        let os = net.obs_size;
        let rows = returns.len();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut idx: Vec<usize> = (0..rows).collect();
        let mut ws = Workspace::default();
        let mut grad = vec![0.0f32; net.total];
        let (mut x, mut d) = (Vec::new(), Vec::new());
        for _ in 0..epochs {
            idx.shuffle(&mut rng);
            for c in idx.chunks(minibatch.max(1)) {
                x.clear();
                for &i in c {
                    x.extend_from_slice(&obs[i * os..(i + 1) * os]);
                }
                let v = net.forward(&self.params, &x, c.len(), &mut ws);
                d.clear();
                let inv = 1.0 / c.len() as f32;
                d.extend(c.iter().zip(v).map(|(&i, v)| 2.0 * (v - returns[i]) * inv));
                grad.iter_mut().for_each(|g| *g = 0.0);
                net.backward(&self.params, &x, &mut ws, &d, &mut grad);
                let parallel = crate::ppo::sharded(c.len());
                self.adam
                    .step(&mut self.params, &grad, net.trainable.clone(), lr, parallel);
            }
        }
        let v = self.predict(obs);
        v.iter()
            .zip(returns)
            .map(|(a, b)| f64::from(a - b).powi(2))
            .sum::<f64>()
            / rows.max(1) as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::player::Player;
    use crate::rollout::FixedPlayer;
    use patrol_runtime::Distribution;

    #[test]
    fn hoeffding_matches_the_formula_and_inverts() {
        let e = hoeffding_epsilon(1000, 2.0, 0.05);
        assert!((e - 2.0 * ((40.0f64).ln() / 2000.0).sqrt()).abs() < 1e-12);
        let m = episodes_for(e, 2.0, 0.05);
        assert!((999..=1001).contains(&m), "{m}");
        assert!(hoeffding_epsilon(m, 2.0, 0.05) <= e + 1e-12);
    }

    #[test]
    fn pair_value_of_matching_pennies_and_a_fitted_scalar() {
        let game = patrol_games::load_game("matching-pennies").unwrap();
        let fixed = |p: f32| {
            move || {
                Ok(Box::new(FixedPlayer {
                    label: "f".into(),
                    distribution: Distribution::Categorical {
                        logits: vec![p.ln(), (1.0 - p).ln()],
                    },
                }) as Box<dyn Player>)
            }
        };
        // Heads 0.8 vs heads 0.3: V1 = P(same) - P(differ) = 0.38 - 0.62 = -0.24.
        let ev = PairEvaluator {
            episodes: 4000,
            ..PairEvaluator::default()
        };
        let e = ev
            .estimate(game.as_ref(), &fixed(0.8), &fixed(0.3), 3)
            .unwrap();
        assert!((e.value + 0.24).abs() < e.epsilon, "{e:?}");
        assert!((e.value + 0.24).abs() < 4.0 * e.std_error, "{e:?}");
        let again = ev
            .estimate(game.as_ref(), &fixed(0.8), &fixed(0.3), 3)
            .unwrap();
        assert_eq!(e, again);
        // V_η as a scalar fitted to the returns converges to their mean.
        let returns: Vec<f32> = ev
            .returns(game.as_ref(), &fixed(0.8), &fixed(0.3), 3)
            .unwrap()
            .iter()
            .map(|&r| r as f32)
            .collect();
        let obs = vec![0.0f32; returns.len()];
        let mut vf = ValueFunction::new(1, &[], 1);
        vf.fit(&obs, &returns, 30, 256, 0.02, 1);
        let v = vf.predict(&[0.0])[0];
        assert!((f64::from(v) - e.value).abs() < 0.02, "{v} vs {}", e.value);
    }

    #[test]
    fn monte_carlo_returns_reset_at_episode_ends() {
        let r = monte_carlo_returns(&[1.0, 1.0, 2.0], &[false, true, true], 0.5);
        assert_eq!(r, vec![1.5, 1.0, 2.0]);
    }
}
