//! The seam between "a policy" and how it runs: a WASM guest instance today, a native candle
//! mirror for training. Matches and rollouts only see [`Player`].

use patrol_runtime::{Action, Distribution, GuestError, Instance};
use rand::Rng;
use rand_distr::{Distribution as _, StandardNormal};

/// Something that plays one side of a game.
pub trait Player {
    /// A label for errors and tables.
    fn label(&self) -> String;
    fn reset(&mut self, seed: u64) -> Result<(), GuestError>;
    fn act(&mut self, obs: &[f32]) -> Result<Distribution, GuestError>;
    /// [`Self::act`] written over `out`, reusing its vectors: the episode loop's way, so that
    /// a player that overrides it (the native networks training plays) acts without
    /// allocating. It gives exactly what `act` gives.
    fn act_into(&mut self, obs: &[f32], out: &mut Distribution) -> Result<(), GuestError> {
        *out = self.act(obs)?;
        Ok(())
    }
    fn observe(
        &mut self,
        reward: f32,
        opponent: Option<&Action>,
        done: bool,
    ) -> Result<(), GuestError>;
}

impl Player for Instance {
    fn label(&self) -> String {
        Instance::label(self).to_string()
    }
    fn reset(&mut self, seed: u64) -> Result<(), GuestError> {
        Instance::reset(self, seed)
    }
    fn act(&mut self, obs: &[f32]) -> Result<Distribution, GuestError> {
        Instance::act(self, obs)
    }
    fn observe(
        &mut self,
        reward: f32,
        opponent: Option<&Action>,
        done: bool,
    ) -> Result<(), GuestError> {
        Instance::observe(self, reward, opponent, done)
    }
}

/// A player that, each episode, plays one of `others` instead of `main` with probability
/// `share` (the one drawn uniformly): PATROL's [`crate::solvers::SolverConfig::anchor_share`].
/// Both draws are functions of the episode's reset seed, so rollouts stay reproducible.
pub struct ShareMix {
    /// The main player first, then the others.
    members: Vec<Box<dyn Player>>,
    share: f64,
    /// The index in `members` of the one playing this episode.
    current: usize,
}

impl ShareMix {
    pub fn new(main: Box<dyn Player>, others: Vec<Box<dyn Player>>, share: f64) -> Self {
        let mut members = vec![main];
        members.extend(others);
        ShareMix {
            members,
            share,
            current: 0,
        }
    }

    /// Who plays the episode whose reset seed is `seed`: 0 for the main player, `1 + i` for
    /// `others[i]`.
    pub fn member_for(&self, seed: u64) -> usize {
        let others = self.members.len() as u64 - 1;
        if others == 0 {
            return 0;
        }
        let u = (crate::seed::derive_seed(seed, 0x5348_4152) >> 11) as f64 / (1u64 << 53) as f64;
        if u >= self.share {
            return 0;
        }
        1 + (crate::seed::derive_seed(seed, 0x414e_4348) % others) as usize
    }
}

impl Player for ShareMix {
    fn label(&self) -> String {
        self.members[self.current].label()
    }
    fn reset(&mut self, seed: u64) -> Result<(), GuestError> {
        self.current = self.member_for(seed);
        self.members[self.current].reset(seed)
    }
    fn act(&mut self, obs: &[f32]) -> Result<Distribution, GuestError> {
        self.members[self.current].act(obs)
    }
    fn act_into(&mut self, obs: &[f32], out: &mut Distribution) -> Result<(), GuestError> {
        self.members[self.current].act_into(obs, out)
    }
    fn observe(
        &mut self,
        reward: f32,
        opponent: Option<&Action>,
        done: bool,
    ) -> Result<(), GuestError> {
        self.members[self.current].observe(reward, opponent, done)
    }
}

/// Draws an action from a distribution with the host's generator, and returns it with its
/// log-probability (0 for exact actions). Categorical sampling uses a numerically stable
/// softmax; Gaussian sampling `mean + exp(log_std) * N(0, 1)`.
pub fn sample(d: &Distribution, rng: &mut impl Rng) -> (Action, f32) {
    let mut a = Action::Discrete(0);
    let logp = sample_into(d, rng, &mut a);
    (a, logp)
}

/// Categorical distributions up to this many actions are sampled without allocating.
const SAMPLE_STACK: usize = 64;

/// [`sample`] written over `out` (a box action's vector reused), returning the
/// log-probability: the same draws, the same action, without allocating.
pub fn sample_into(d: &Distribution, rng: &mut impl Rng, out: &mut Action) -> f32 {
    match d {
        Distribution::Categorical { logits } => {
            // The weights on the stack for the usual few actions (no allocation).
            let mut stack = [0f64; SAMPLE_STACK];
            let mut heap = Vec::new();
            let weights = if logits.len() <= SAMPLE_STACK {
                &mut stack[..logits.len()]
            } else {
                heap.resize(logits.len(), 0.0);
                &mut heap[..]
            };
            let max = logits.iter().cloned().fold(f32::NEG_INFINITY, f32::max);
            for (w, l) in weights.iter_mut().zip(logits) {
                *w = f64::from(l - max).exp();
            }
            let total: f64 = weights.iter().sum();
            let mut u = rng.random::<f64>() * total;
            let mut pick = weights.len() - 1;
            for (i, w) in weights.iter().enumerate() {
                if u < *w {
                    pick = i;
                    break;
                }
                u -= w;
            }
            *out = Action::Discrete(pick as u32);
            (weights[pick] / total).ln() as f32
        }
        Distribution::Gaussian { mean, log_std } => {
            if !matches!(out, Action::Box(_)) {
                *out = Action::Box(Vec::with_capacity(mean.len()));
            }
            let Action::Box(a) = out else {
                unreachable!("made a box above")
            };
            a.clear();
            let mut logp = 0.0f32;
            a.extend(mean.iter().zip(log_std).map(|(m, ls)| {
                let z: f32 = StandardNormal.sample(rng);
                logp += -0.5 * z * z - ls - 0.5 * (2.0 * std::f32::consts::PI).ln();
                m + ls.exp() * z
            }));
            logp
        }
        Distribution::Exact { action } => {
            out.clone_from(action);
            0.0
        }
    }
}

/// The network head that plays a game's action space (the runtime's `Head::for_space`: game
/// and runtime share one `ActionSpace`).
pub fn head_for(s: &patrol_games::ActionSpace) -> patrol_runtime::Head {
    patrol_runtime::Head::for_space(s)
}

/// The built-in policy's network on `side` of a game, as training and the attacks make it:
/// bias-only on toy games (`toy`), else an MLP of `hidden` tanh layers.
pub fn builtin_layout(
    spec: &patrol_games::GameSpec,
    side: usize,
    toy: bool,
    hidden: &[u32],
) -> patrol_runtime::Layout {
    if toy {
        return crate::solvers::toy::toy_layout(spec, side);
    }
    let p = &spec.players[side];
    patrol_runtime::Layout::mlp(
        p.obs_size as u32,
        hidden,
        patrol_runtime::Activation::Tanh,
        head_for(&p.action_space),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn categorical_sampling_follows_the_softmax() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let d = Distribution::Categorical {
            logits: vec![0.0, (3.0f32).ln()],
        };
        let n = 20_000;
        let ones = (0..n)
            .filter(|_| sample(&d, &mut rng).0 == Action::Discrete(1))
            .count();
        let p = ones as f64 / n as f64;
        assert!((p - 0.75).abs() < 0.015, "{p}");
        let (_, logp) = sample(&d, &mut rng);
        assert!((logp - 0.75f32.ln()).abs() < 1e-5 || (logp - 0.25f32.ln()).abs() < 1e-5);
    }

    /// Plays one fixed logit, its tag, and counts its resets.
    struct Tagged(f32, std::rc::Rc<std::cell::Cell<u32>>);

    impl Player for Tagged {
        fn label(&self) -> String {
            format!("tag {}", self.0)
        }
        fn reset(&mut self, _: u64) -> Result<(), GuestError> {
            self.1.set(self.1.get() + 1);
            Ok(())
        }
        fn act(&mut self, _: &[f32]) -> Result<Distribution, GuestError> {
            Ok(Distribution::Categorical {
                logits: vec![self.0],
            })
        }
        fn observe(&mut self, _: f32, _: Option<&Action>, _: bool) -> Result<(), GuestError> {
            Ok(())
        }
    }

    #[test]
    fn a_share_mix_plays_the_others_in_that_share_of_episodes_by_the_seed() {
        let resets: Vec<_> = (0..3)
            .map(|_| std::rc::Rc::new(std::cell::Cell::new(0)))
            .collect();
        let make = || {
            let others: Vec<Box<dyn Player>> = vec![
                Box::new(Tagged(1.0, resets[1].clone())),
                Box::new(Tagged(2.0, resets[2].clone())),
            ];
            ShareMix::new(Box::new(Tagged(0.0, resets[0].clone())), others, 0.3)
        };
        let (mut a, b) = (make(), make());
        let n = 20_000u64;
        let mut counts = [0u32; 3];
        for seed in 0..n {
            a.reset(seed).unwrap();
            let Distribution::Categorical { logits } = a.act(&[]).unwrap() else {
                panic!("a categorical tag")
            };
            let who = logits[0] as usize;
            // The member is the one the seed names, and it is the one that was reset.
            assert_eq!(who, b.member_for(seed));
            assert_eq!(a.label(), format!("tag {}", who as f32));
            counts[who] += 1;
        }
        for (c, r) in counts.iter().zip(&resets) {
            assert_eq!(*c, r.get(), "each reset reaches the member that plays");
        }
        let share = |c: u32| f64::from(c) / n as f64;
        assert!((share(counts[0]) - 0.7).abs() < 0.015, "{counts:?}");
        assert!((share(counts[1]) - 0.15).abs() < 0.015, "{counts:?}");
        assert!((share(counts[2]) - 0.15).abs() < 0.015, "{counts:?}");
        // Share 0 is the main player alone.
        let mut none = ShareMix::new(Box::new(Tagged(0.0, resets[0].clone())), vec![], 0.0);
        assert!((0..100).all(|s| none.reset(s).is_ok() && none.member_for(s) == 0));
    }
}
