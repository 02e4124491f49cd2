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

/// Draws an action from a distribution with the host's generator, and returns it with its
/// log-probability (0 for exact actions). Categorical sampling uses a numerically stable
/// softmax; Gaussian sampling `mean + exp(log_std) * N(0, 1)`.
pub fn sample(d: &Distribution, rng: &mut impl Rng) -> (Action, f32) {
    match d {
        Distribution::Categorical { logits } => {
            let max = logits.iter().cloned().fold(f32::NEG_INFINITY, f32::max);
            let weights: Vec<f64> = logits.iter().map(|l| f64::from(l - max).exp()).collect();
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
            let logp = (weights[pick] / total).ln() as f32;
            (Action::Discrete(pick as u32), logp)
        }
        Distribution::Gaussian { mean, log_std } => {
            let mut logp = 0.0f32;
            let a = mean
                .iter()
                .zip(log_std)
                .map(|(m, ls)| {
                    let z: f32 = StandardNormal.sample(rng);
                    logp += -0.5 * z * z - ls - 0.5 * (2.0 * std::f32::consts::PI).ln();
                    m + ls.exp() * z
                })
                .collect();
            (Action::Box(a), logp)
        }
        Distribution::Exact { action } => (action.clone(), 0.0),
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
}
