//! The magnet of `patrol-proximal`: a pull of each learner towards its side's magnet, a slow
//! average of the side's policies, added to PPO's loss.
//!
//! Why: on general matrix games Algorithm 1's K pairs settle at an equilibrium of the
//! K × K value table in which the policies of a side sit apart (their mixture is near the
//! NE, each one is exploitable) and every policy's strongest opponent is nearly
//! indifferent, so nothing pulls them together (the README's "PATROL on general matrix
//! games"). The magnet is that missing pull. Because it averages the iterates (an
//! exponential moving average of the side's mean parameters, [`super::SolverConfig::magnet_rate`])
//! and lags behind them, it also damps the cycling of the merged pairs around the NE, as
//! the magnet of magnetic mirror descent (Sokota et al., ICLR 2023) and the regularisation
//! policy of R-NaD (Perolat et al., Science 2022) do.
//!
//! The term is `α · KL(μ(·|s) ‖ π(·|s))` per batch row, μ the magnet's distribution: for a
//! categorical head its gradient with respect to the logits is `α (π − μ)`; for a Gaussian
//! head the term is `α/2 · ‖m − m̄‖²` on the means (unit variance, so that the pull does not
//! depend on the learner's current spread). A magnet of several policies is their mixture
//! (categorical) or the mean of their means (Gaussian). A categorical magnet may have a
//! floor ([`super::SolverConfig::magnet_floor`], [`Magnet::with_floor`]): δ of the uniform
//! distribution mixed in, so that an action whose probability fell near 0 can come back.

use anyhow::{Result, anyhow};
use patrol_runtime::{Head, Layout};

use super::{Populations, RunState, SolverConfig};
use crate::learner::BatchLoss;
use crate::native::NativeMlp;
use crate::ppo::OutputLoss;
use crate::rollout::Rollout;

/// The magnet of one learner: the policies of its side it is pulled towards.
pub struct Magnet {
    members: Vec<NativeMlp>,
    categorical: bool,
    out_size: usize,
    weight: f32,
    /// δ: the uniform share of a categorical magnet ([`SolverConfig::magnet_floor`]).
    floor: f32,
    /// The magnet's output for each row of the current batch: probabilities (categorical)
    /// or the mean of the members' means (Gaussian), `rows x out_size`.
    target: Vec<f32>,
}

impl Magnet {
    /// The magnet of a side's `members` (flat parameters of `layout`), with weight `α`.
    pub fn new(layout: &Layout, members: &[Vec<f32>], weight: f64) -> Result<Magnet> {
        let (categorical, out_size) = match &layout.head {
            Head::Categorical { n } => (true, *n as usize),
            Head::Gaussian { low, .. } => (false, low.len()),
        };
        let members = members
            .iter()
            .map(|p| NativeMlp::new(layout, p).map_err(|e| anyhow!("the magnet's policy: {e}")))
            .collect::<Result<Vec<_>>>()?;
        if members.is_empty() {
            return Err(anyhow!("a magnet needs at least one policy"));
        }
        Ok(Magnet {
            members,
            categorical,
            out_size,
            weight: weight as f32,
            floor: 0.0,
            target: Vec::new(),
        })
    }

    /// The same magnet with `δ` of the uniform distribution mixed in (categorical heads;
    /// a Gaussian magnet is unchanged).
    pub fn with_floor(mut self, floor: f64) -> Magnet {
        self.floor = floor as f32;
        self
    }
}

/// What `patrol-proximal` keeps per side beside Algorithm 1's state: the magnet each
/// learner is pulled towards, and the averaged policy the run outputs. Both are exponential
/// moving averages of the side's mean parameters, started at the mean of its starting
/// policies and moved after every iteration: the magnet at rate β
/// ([`SolverConfig::magnet_rate`]), close behind the iterates, the output at the slower
/// rate [`SolverConfig::average_rate`] (Polyak averaging: what noise and cycling are left
/// in the last iterates averages out).
#[derive(Clone, Debug, PartialEq)]
pub struct Averages {
    pub magnets: [Vec<f32>; 2],
    pub outputs: [Vec<f32>; 2],
}

impl Averages {
    /// Both averages at the sides' mean policies.
    pub fn start(pops: &Populations) -> Averages {
        let mean = pops.each_ref().map(|side| mean_params(side));
        Averages {
            magnets: mean.clone(),
            outputs: mean,
        }
    }

    /// After an iteration: each average moves towards its side's current mean.
    pub fn update(&mut self, pops: &Populations, cfg: &SolverConfig) {
        for (side, pop) in pops.iter().enumerate() {
            let mean = mean_params(pop);
            for (avg, rate) in [
                (&mut self.magnets[side], cfg.magnet_rate),
                (&mut self.outputs[side], cfg.average_rate),
            ] {
                for (a, b) in avg.iter_mut().zip(&mean) {
                    *a += rate as f32 * (b - *a);
                }
            }
        }
    }

    /// As a checkpoint's `history`: per side, the magnet then the output, as bit patterns.
    pub fn to_history(&self) -> [Vec<Vec<u32>>; 2] {
        let bits = |p: &[f32]| p.iter().map(|x| x.to_bits()).collect::<Vec<u32>>();
        [0, 1].map(|s| vec![bits(&self.magnets[s]), bits(&self.outputs[s])])
    }

    /// Restored from a checkpoint of a run whose policies are `pops`.
    pub fn from_history(state: &RunState, pops: &Populations) -> Result<Averages> {
        let side = |s: usize| -> Result<[Vec<f32>; 2]> {
            let len = pops[s].first().map_or(0, Vec::len);
            match state.history[s].as_slice() {
                [m, o] if m.len() == len && o.len() == len => {
                    let floats = |b: &[u32]| b.iter().map(|&x| f32::from_bits(x)).collect();
                    Ok([floats(m), floats(o)])
                }
                _ => Err(anyhow!(
                    "the checkpoint holds no magnet and average of player {}'s length; start \
                     the run afresh (--force)",
                    s + 1
                )),
            }
        };
        let ([m0, o0], [m1, o1]) = (side(0)?, side(1)?);
        Ok(Averages {
            magnets: [m0, m1],
            outputs: [o0, o1],
        })
    }
}

/// The mean of a side's parameter vectors (its K policies).
fn mean_params(side: &[Vec<f32>]) -> Vec<f32> {
    let mut mean = vec![0.0f32; side.first().map_or(0, Vec::len)];
    for p in side {
        for (m, x) in mean.iter_mut().zip(p) {
            *m += x / side.len() as f32;
        }
    }
    mean
}

/// Softmax of `logits` into `out`.
fn softmax_into(logits: &[f32], out: &mut [f32]) {
    let m = logits.iter().cloned().fold(f32::NEG_INFINITY, f32::max);
    let mut sum = 0.0;
    for (o, z) in out.iter_mut().zip(logits) {
        *o = (z - m).exp();
        sum += *o;
    }
    for o in out.iter_mut() {
        *o /= sum;
    }
}

impl BatchLoss for Magnet {
    fn prepare(&mut self, batch: &Rollout, _iteration: u64) -> Result<()> {
        let (n, k) = (batch.obs.len() / batch.obs_size.max(1), self.out_size);
        self.target.clear();
        self.target.resize(n * k, 0.0);
        let share = 1.0 / self.members.len() as f32;
        let mut probs = vec![0.0f32; k];
        for (r, obs) in batch.obs.chunks(batch.obs_size.max(1)).enumerate() {
            let t = &mut self.target[r * k..(r + 1) * k];
            for m in &mut self.members {
                let out = m.forward(obs);
                if self.categorical {
                    softmax_into(out, &mut probs);
                } else {
                    probs.copy_from_slice(&out[..k]);
                }
                for (t, p) in t.iter_mut().zip(&probs) {
                    *t += share * p;
                }
            }
            if self.categorical && self.floor > 0.0 {
                let uniform = self.floor / k as f32;
                for t in t.iter_mut() {
                    *t = (1.0 - self.floor) * *t + uniform;
                }
            }
        }
        Ok(())
    }
}

impl OutputLoss for Magnet {
    fn add_grad(&self, rows: &[usize], out: &[f32], scale: f32, d_out: &mut [f32]) -> f64 {
        let k = self.out_size;
        let mut probs = vec![0.0f32; k];
        let mut loss = 0.0f64;
        for (r, &row) in rows.iter().enumerate() {
            let (o, d) = (&out[r * k..(r + 1) * k], &mut d_out[r * k..(r + 1) * k]);
            let Some(mu) = self.target.get(row * k..(row + 1) * k) else {
                continue;
            };
            if self.categorical {
                // KL(μ ‖ π) = Σ μ (log μ − log π); ∂/∂z = π − μ.
                softmax_into(o, &mut probs);
                for j in 0..k {
                    if mu[j] > 0.0 {
                        loss += f64::from(self.weight * mu[j] * (mu[j].ln() - probs[j].ln()));
                    }
                    d[j] += scale * self.weight * (probs[j] - mu[j]);
                }
            } else {
                for j in 0..k {
                    let diff = o[j] - mu[j];
                    loss += f64::from(0.5 * self.weight * diff * diff);
                    d[j] += scale * self.weight * diff;
                }
            }
        }
        loss
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use patrol_runtime::{Head, Layout};

    fn layout(head: Head) -> Layout {
        Layout {
            obs_size: 1,
            layers: Vec::new(),
            head,
            obs_normalization: false,
            obs_clip: 10.0,
        }
    }

    fn batch(rows: usize) -> Rollout {
        Rollout {
            obs_size: 1,
            action_size: 1,
            obs: vec![0.0; rows],
            ..Rollout::default()
        }
    }

    /// The term's value at `out` for one row.
    fn value(m: &Magnet, out: &[f32]) -> f64 {
        let mut d = vec![0.0; out.len()];
        m.add_grad(&[0], out, 1.0, &mut d)
    }

    #[test]
    fn gradients_match_finite_differences_and_vanish_at_the_magnet() {
        for head in [
            Head::Categorical { n: 3 },
            Head::Gaussian {
                low: vec![-1.0; 3],
                high: vec![1.0; 3],
            },
        ] {
            let gaussian = matches!(head, Head::Gaussian { .. });
            let l = layout(head);
            // Zero-layer policies: the parameters are the outputs (then log-stds).
            let member = |v: [f32; 3]| {
                let mut p = v.to_vec();
                if gaussian {
                    p.extend([0.0; 3]);
                }
                p
            };
            let members = [member([0.3, -1.0, 0.5]), member([-0.4, 0.8, 0.0])];
            let mut m = Magnet::new(&l, &members, 0.7).unwrap();
            m.prepare(&batch(2), 0).unwrap();
            let out = [0.9f32, 0.1, -0.6];
            let mut d = vec![0.0; 3];
            m.add_grad(&[0], &out, 1.0, &mut d);
            for j in 0..3 {
                let h = 1e-3;
                let (mut up, mut down) = (out, out);
                up[j] += h;
                down[j] -= h;
                let fd = (value(&m, &up) - value(&m, &down)) / (2.0 * f64::from(h));
                assert!((fd - f64::from(d[j])).abs() < 1e-3, "{j}: {fd} vs {}", d[j]);
            }
            // At the magnet itself the pull is zero: a single member is its own magnet.
            let mut one = Magnet::new(&l, &members[..1], 0.7).unwrap();
            one.prepare(&batch(1), 0).unwrap();
            let mut d = vec![0.0; 3];
            one.add_grad(&[0], &[0.3, -1.0, 0.5], 1.0, &mut d);
            assert!(d.iter().all(|g| g.abs() < 1e-6), "{d:?}");
        }
    }

    #[test]
    fn the_categorical_magnet_is_the_mixture_of_the_sides_policies() {
        let l = layout(Head::Categorical { n: 2 });
        // P(first) = 0.1 and 0.8: the mixture plays 0.45.
        let logit = |p: f32| vec![(p / (1.0 - p)).ln(), 0.0];
        let mut m = Magnet::new(&l, &[logit(0.1), logit(0.8)], 1.0).unwrap();
        m.prepare(&batch(1), 0).unwrap();
        assert!((m.target[0] - 0.45).abs() < 1e-6, "{:?}", m.target);
    }

    #[test]
    fn a_floor_mixes_the_uniform_distribution_into_a_categorical_magnet_only() {
        let logit = |p: f32| vec![(p / (1.0 - p)).ln(), 0.0];
        let l = layout(Head::Categorical { n: 2 });
        let mut m = Magnet::new(&l, &[logit(0.1)], 1.0).unwrap().with_floor(0.2);
        m.prepare(&batch(1), 0).unwrap();
        // 0.8 · (0.1, 0.9) + 0.2 · (0.5, 0.5).
        assert!((m.target[0] - 0.18).abs() < 1e-6, "{:?}", m.target);
        assert!((m.target[1] - 0.82).abs() < 1e-6, "{:?}", m.target);
        // An action the magnet had given up is pulled back up: π(first) = 0.01 < 0.18.
        let mut d = vec![0.0; 2];
        m.add_grad(&[0], &logit(0.01), 1.0, &mut d);
        assert!(d[0] < 0.0, "gradient descent raises the first logit: {d:?}");
        let g = layout(Head::Gaussian {
            low: vec![-1.0],
            high: vec![1.0],
        });
        let mut m = Magnet::new(&g, &[vec![0.3, 0.0]], 1.0)
            .unwrap()
            .with_floor(0.2);
        m.prepare(&batch(1), 0).unwrap();
        assert_eq!(m.target, vec![0.3]);
    }
}
