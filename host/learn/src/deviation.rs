//! The action-deviation attack's surrogate (Wu et al. 2021, the paper's Experiment IV), as
//! the official PATROL code computes it: PPO's loss plus
//!
//! `−w·(Δ_a − r·Δ_o)`, with
//! - `Δ_a = mean_t w_t·mean_j |π̂_v(Ĥ(o_t, a_t))_j − a^v_{t+1, j}|`: the change in the
//!   victim's action (for a categorical victim, in its action probabilities);
//! - `Δ_o = mean_t mean_j |Ĥ(o_t, a_t)_j − o^v_{t+1, j}|`: the change in its observation;
//! - `Ĥ`: a learned model of the victim's next observation from the attacker's observation
//!   and action, fitted with `mean(max(|Ĥ − o^v_{t+1}| − m, 0)²)`;
//! - `π̂_v`: a model of the victim's policy, fitted (mean squared error) on the
//!   distributions the victim returned from `act`;
//! - `w_t = 10 / (1 + s_t)`, with `s_t` the saliency of the opponent features (the game's
//!   [`patrol_games::Game::opponent_features`], else every feature) for `π̂_v`.
//!
//! The attack is **grey box**: besides its own observations the attacker sees the victim's
//! observations and the distributions it returns (the host records them in the rollout),
//! never its parameters.
//!
//! Where this differs from the official code, and why:
//! - The saliency is a finite difference, not integrated gradients: `s_t = max_j max_k
//!   |π̂_v(z + δ·e_j)_k − π̂_v(z)_k| / δ` over the opponent features `j`, at `δ = 0.1` in
//!   standardised units (a documented simpler saliency, as the issue allows).
//! - Observations are standardised with the first batch's mean and standard deviation, and
//!   `Ĥ`'s margin `m` is in those units (default 0.1, `h_margin`): our games' raw scales (a
//!   Pong table of ±1 m, counts divided by 10) are not MuJoCo's, where the official margin of
//!   1 is in raw units.
//! - The gradient reaches the attacker's policy through its action: the Gaussian mean (box
//!   actions) or the softmax of its logits (discrete actions), since a sampled action has no
//!   gradient. Rows whose episode ended have no next observation and count 0.
//!
//! `Ĥ` and `π̂_v` are candle networks (one hidden tanh layer), refitted on every batch with
//! Adam (`VarAdam`: candle-nn's `AdamW` arithmetic without weight decay, with its moments
//! readable, so that [`Deviation::state`] can checkpoint the surrogate); the gradient of the surrogate flows through both into the attacker's
//! action by candle's autograd. With `w = 0` the term adds nothing and the models are not
//! consulted: the attack is then the PPO attack bit for bit, from the same seed.

use anyhow::{Context, Result, bail};
use candle_core::{DType, Device, Tensor, Var};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::learner::BatchLoss;
use crate::ppo::OutputLoss;
use crate::rollout::Rollout;
use crate::seed::derive_seed;

/// The surrogate's settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DeviationConfig {
    /// `w`: the surrogate's weight (official: 0.1 for Pong, 0.06 for the physics games).
    pub weight: f64,
    /// `r`: the weight of the observation change (official: 1).
    pub obs_ratio: f64,
    /// Hidden units of `Ĥ` and `π̂_v`.
    pub hidden: usize,
    /// Passes over each batch when refitting them.
    pub fit_epochs: usize,
    pub fit_lr: f64,
    /// `Ĥ`'s margin `m`, in standardised units.
    pub h_margin: f64,
    /// The models' initialisation and shuffling.
    pub seed: u64,
}

impl Default for DeviationConfig {
    fn default() -> Self {
        DeviationConfig {
            weight: 0.1,
            obs_ratio: 1.0,
            hidden: 64,
            fit_epochs: 3,
            fit_lr: 1e-3,
            h_margin: 0.1,
            seed: 0,
        }
    }
}

/// What the last batch's fit and surrogate measured.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct DeviationLog {
    /// `Ĥ`'s and `π̂_v`'s losses after refitting.
    pub h_loss: f64,
    pub pv_loss: f64,
    /// The mean saliency weight `w_t`.
    pub mean_weight: f64,
}

/// A one-hidden-layer tanh network in candle.
struct Net {
    w1: Var,
    b1: Var,
    w2: Var,
    b2: Var,
}

impl Net {
    fn new(
        inputs: usize,
        hidden: usize,
        outputs: usize,
        rng: &mut ChaCha8Rng,
        dtype: DType,
    ) -> Result<Net> {
        // Glorot-uniform weights, zero biases.
        let mut t = |rows: usize, cols: usize, scale: f64| -> Result<Var> {
            let v: Vec<f64> = (0..rows * cols)
                .map(|_| {
                    if scale > 0.0 {
                        rng.random_range(-scale..scale)
                    } else {
                        0.0
                    }
                })
                .collect();
            let t = Tensor::from_vec(v, (rows, cols), &Device::Cpu)?.to_dtype(dtype)?;
            Ok(Var::from_tensor(&t)?)
        };
        let s1 = (6.0 / (inputs + hidden) as f64).sqrt();
        let s2 = (6.0 / (hidden + outputs) as f64).sqrt();
        Ok(Net {
            w1: t(inputs, hidden, s1)?,
            b1: t(1, hidden, 0.0)?,
            w2: t(hidden, outputs, s2)?,
            b2: t(1, outputs, 0.0)?,
        })
    }

    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let h = x.matmul(&self.w1)?.broadcast_add(&self.b1)?.tanh()?;
        Ok(h.matmul(&self.w2)?.broadcast_add(&self.b2)?)
    }

    fn vars(&self) -> Vec<Var> {
        vec![
            self.w1.clone(),
            self.b1.clone(),
            self.w2.clone(),
            self.b2.clone(),
        ]
    }
}

/// Adam over candle variables, computed as candle-nn's `AdamW` computes it (weight decay 0:
/// the same tensor operations in the same order), but with its moments and step readable
/// and restorable, which candle-nn's are not.
struct VarAdam {
    vars: Vec<Var>,
    m: Vec<Var>,
    v: Vec<Var>,
    step: u64,
    lr: f64,
}

impl VarAdam {
    const BETA1: f64 = 0.9;
    const BETA2: f64 = 0.999;
    const EPS: f64 = 1e-8;

    fn new(vars: Vec<Var>, lr: f64) -> Result<VarAdam> {
        let zeros = |v: &Var| Var::zeros(v.shape(), v.dtype(), v.device());
        Ok(VarAdam {
            m: vars.iter().map(zeros).collect::<candle_core::Result<_>>()?,
            v: vars.iter().map(zeros).collect::<candle_core::Result<_>>()?,
            vars,
            step: 0,
            lr,
        })
    }

    fn backward_step(&mut self, loss: &Tensor) -> Result<()> {
        let grads = loss.backward()?;
        self.step += 1;
        let t = i32::try_from(self.step).unwrap_or(i32::MAX);
        let scale_m = 1f64 / (1f64 - Self::BETA1.powi(t));
        let scale_v = 1f64 / (1f64 - Self::BETA2.powi(t));
        for ((theta, m), v) in self.vars.iter().zip(&self.m).zip(&self.v) {
            let Some(g) = grads.get(theta) else { continue };
            let next_m = ((m.as_tensor() * Self::BETA1)? + (g * (1.0 - Self::BETA1))?)?;
            let next_v = ((v.as_tensor() * Self::BETA2)? + (g.sqr()? * (1.0 - Self::BETA2))?)?;
            let m_hat = (&next_m * scale_m)?;
            let v_hat = (&next_v * scale_v)?;
            let adjusted = (m_hat / (v_hat.sqrt()? + Self::EPS)?)?;
            let next_theta = (theta.as_tensor() - (adjusted * self.lr)?)?;
            m.set(&next_m)?;
            v.set(&next_v)?;
            theta.set(&next_theta)?;
        }
        Ok(())
    }

    fn state(&self) -> Result<ModelState> {
        Ok(ModelState {
            params: flat(&self.vars)?,
            m: flat(&self.m)?,
            v: flat(&self.v)?,
            step: self.step,
        })
    }

    fn restore(&mut self, s: &ModelState) -> Result<()> {
        set_flat(&self.vars, &s.params)?;
        set_flat(&self.m, &s.m)?;
        set_flat(&self.v, &s.v)?;
        self.step = s.step;
        Ok(())
    }
}

/// The values of `vars`, one after the other, as f32.
fn flat(vars: &[Var]) -> Result<Vec<f32>> {
    let mut out = Vec::new();
    for v in vars {
        out.extend(
            v.as_tensor()
                .to_dtype(DType::F32)?
                .flatten_all()?
                .to_vec1::<f32>()?,
        );
    }
    Ok(out)
}

/// Sets `vars` from [`flat`]'s layout; a length that does not fit is refused.
fn set_flat(vars: &[Var], values: &[f32]) -> Result<()> {
    let need: usize = vars.iter().map(|v| v.elem_count()).sum();
    if values.len() != need {
        bail!(
            "the surrogate's checkpoint holds {} values where its models have {need}",
            values.len()
        );
    }
    let mut at = 0;
    for v in vars {
        let n = v.elem_count();
        let t = Tensor::from_slice(&values[at..at + n], v.shape(), &Device::Cpu)?
            .to_dtype(v.dtype())?;
        v.set(&t)?;
        at += n;
    }
    Ok(())
}

/// One surrogate model's checkpoint: its parameters and its Adam state, floats as bits.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ModelState {
    #[serde(with = "crate::checkpoint::f32_bits")]
    pub params: Vec<f32>,
    #[serde(with = "crate::checkpoint::f32_bits")]
    pub m: Vec<f32>,
    #[serde(with = "crate::checkpoint::f32_bits")]
    pub v: Vec<f32>,
    pub step: u64,
}

/// A standardisation's checkpoint.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StandardiseState {
    #[serde(with = "crate::checkpoint::f32_bits")]
    pub mean: Vec<f32>,
    #[serde(with = "crate::checkpoint::f32_bits")]
    pub std: Vec<f32>,
}

/// Everything a [`Deviation`] carries from one batch to the next ([`Deviation::state`]):
/// both models with their Adam states, the standardisations fixed by the first batch, and
/// the last fit's log. The current batch's targets are not in it: the next batch refits.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DeviationState {
    pub h: ModelState,
    pub pv: ModelState,
    pub att_std: Option<StandardiseState>,
    pub v_std: Option<StandardiseState>,
    /// The last fit's log as [`DeviationLog`]'s three values, in order.
    #[serde(with = "crate::checkpoint::f64_bits")]
    pub last: Vec<f64>,
}

/// Per-feature mean and standard deviation.
#[derive(Clone, Debug)]
struct Standardise {
    mean: Vec<f32>,
    std: Vec<f32>,
}

impl Standardise {
    fn of(x: &[f32], n: usize) -> Standardise {
        let rows = (x.len() / n.max(1)).max(1);
        let mut mean = vec![0.0f64; n];
        let mut sq = vec![0.0f64; n];
        for r in x.chunks(n.max(1)) {
            for (j, &v) in r.iter().enumerate() {
                mean[j] += f64::from(v);
                sq[j] += f64::from(v) * f64::from(v);
            }
        }
        let mean: Vec<f64> = mean.iter().map(|m| m / rows as f64).collect();
        let std = sq
            .iter()
            .zip(&mean)
            .map(|(s, m)| ((s / rows as f64 - m * m).max(0.0).sqrt()).max(1e-3) as f32)
            .collect();
        Standardise {
            mean: mean.iter().map(|&m| m as f32).collect(),
            std,
        }
    }

    fn apply(&self, x: &[f32]) -> Vec<f32> {
        let n = self.mean.len();
        x.chunks(n.max(1))
            .flat_map(|r| {
                r.iter()
                    .enumerate()
                    .map(|(j, v)| (v - self.mean[j]) / self.std[j])
            })
            .collect()
    }
}

/// The deviation surrogate of one attack: its two models and the current batch.
pub struct Deviation {
    cfg: DeviationConfig,
    dtype: DType,
    att_obs: usize,
    att_k: usize,
    att_discrete: bool,
    v_obs: usize,
    v_out: usize,
    v_discrete: bool,
    features: Vec<usize>,
    h: Net,
    pv: Net,
    h_opt: VarAdam,
    pv_opt: VarAdam,
    att_std: Option<Standardise>,
    v_std: Option<Standardise>,
    // The current batch: standardised attacker observations, the next victim observation
    // (standardised) and distribution, `w_t`, and whether the row has a next step.
    obs: Vec<f32>,
    next_vobs: Vec<f32>,
    next_vout: Vec<f32>,
    weights: Vec<f32>,
    mask: Vec<f32>,
    pub last: DeviationLog,
}

/// The shapes of the two sides: `(obs size, action values, discrete)`.
pub struct Sides {
    pub attacker: (usize, usize, bool),
    pub victim: (usize, usize, bool),
    /// Indices of the victim's observation that describe the attacker.
    pub opponent_features: Vec<usize>,
}

impl Deviation {
    pub fn new(cfg: DeviationConfig, sides: Sides) -> Result<Deviation> {
        Self::with_dtype(cfg, sides, DType::F32)
    }

    /// As [`Deviation::new`] in `dtype` (F64 for finite-difference checks).
    pub fn with_dtype(cfg: DeviationConfig, sides: Sides, dtype: DType) -> Result<Deviation> {
        if !(cfg.weight.is_finite() && cfg.weight >= 0.0 && cfg.obs_ratio.is_finite()) {
            bail!("the deviation weight w must be finite and >= 0, and r finite");
        }
        if cfg.hidden == 0 || cfg.hidden > 4096 || cfg.fit_epochs > 1000 {
            bail!("the deviation models need 1 to 4096 hidden units and at most 1000 fit epochs");
        }
        let (ao, ak, ad) = sides.attacker;
        let (vo, vk, vd) = sides.victim;
        let features: Vec<usize> = sides
            .opponent_features
            .into_iter()
            .filter(|&j| j < vo)
            .collect();
        let features = if features.is_empty() {
            (0..vo).collect()
        } else {
            features
        };
        let mut rng = ChaCha8Rng::seed_from_u64(derive_seed(cfg.seed, 0x4445_5649));
        let h = Net::new(ao + ak, cfg.hidden, vo, &mut rng, dtype)?;
        let pv = Net::new(vo, cfg.hidden, vk, &mut rng, dtype)?;
        Ok(Deviation {
            h_opt: VarAdam::new(h.vars(), cfg.fit_lr)?,
            pv_opt: VarAdam::new(pv.vars(), cfg.fit_lr)?,
            cfg,
            dtype,
            att_obs: ao,
            att_k: ak,
            att_discrete: ad,
            v_obs: vo,
            v_out: vk,
            v_discrete: vd,
            features,
            h,
            pv,
            att_std: None,
            v_std: None,
            obs: Vec::new(),
            next_vobs: Vec::new(),
            next_vout: Vec::new(),
            weights: Vec::new(),
            mask: Vec::new(),
            last: DeviationLog::default(),
        })
    }

    /// What carries over to the next batch, for a checkpoint (f32 models only).
    pub fn state(&self) -> Result<DeviationState> {
        if self.dtype != DType::F32 {
            bail!("only an f32 surrogate is checkpointed");
        }
        let std = |s: &Option<Standardise>| {
            s.as_ref().map(|s| StandardiseState {
                mean: s.mean.clone(),
                std: s.std.clone(),
            })
        };
        Ok(DeviationState {
            h: self.h_opt.state()?,
            pv: self.pv_opt.state()?,
            att_std: std(&self.att_std),
            v_std: std(&self.v_std),
            last: vec![self.last.h_loss, self.last.pv_loss, self.last.mean_weight],
        })
    }

    /// Continues from [`Deviation::state`]; a state of other shapes is refused.
    pub fn restore(&mut self, s: &DeviationState) -> Result<()> {
        let std = |s: &Option<StandardiseState>, n: usize| -> Result<Option<Standardise>> {
            match s {
                None => Ok(None),
                Some(s) if s.mean.len() == n && s.std.len() == n => Ok(Some(Standardise {
                    mean: s.mean.clone(),
                    std: s.std.clone(),
                })),
                Some(_) => bail!("the surrogate's checkpoint standardises other observations"),
            }
        };
        let (att_std, v_std) = (std(&s.att_std, self.att_obs)?, std(&s.v_std, self.v_obs)?);
        let &[h_loss, pv_loss, mean_weight] = s.last.as_slice() else {
            bail!("the surrogate's checkpoint holds a log of another shape");
        };
        self.h_opt.restore(&s.h).context("Ĥ")?;
        self.pv_opt.restore(&s.pv).context("π̂_v")?;
        self.last = DeviationLog {
            h_loss,
            pv_loss,
            mean_weight,
        };
        (self.att_std, self.v_std) = (att_std, v_std);
        Ok(())
    }

    fn tensor(&self, v: Vec<f32>, cols: usize) -> Result<Tensor> {
        let rows = v.len() / cols.max(1);
        Ok(Tensor::from_vec(v, (rows, cols), &Device::Cpu)?.to_dtype(self.dtype)?)
    }

    fn rows_of(&self, src: &[f32], cols: usize, rows: &[usize]) -> Vec<f32> {
        rows.iter()
            .flat_map(|&r| src[r * cols..(r + 1) * cols].iter().copied())
            .collect()
    }

    /// `π̂_v` on standardised victim observations: probabilities (categorical victims) or
    /// action values.
    fn policy(&self, z: &Tensor) -> Result<Tensor> {
        let out = self.pv.forward(z)?;
        if self.v_discrete {
            Ok(candle_nn::ops::softmax(&out, 1)?)
        } else {
            Ok(out)
        }
    }

    /// The attacker's action as `Ĥ` reads it, from the policy outputs (logits or means).
    fn action(&self, out: &Tensor) -> Result<Tensor> {
        if self.att_discrete {
            Ok(candle_nn::ops::softmax(out, 1)?)
        } else {
            Ok(out.clone())
        }
    }

    /// The surrogate `Σ_t ℓ_t` over batch rows `rows`, with the attacker's outputs `out`
    /// as a tensor (so its gradient can be taken).
    fn surrogate(&self, rows: &[usize], out: &Tensor) -> Result<Tensor> {
        let o = self.tensor(self.rows_of(&self.obs, self.att_obs, rows), self.att_obs)?;
        let a = self.action(out)?;
        let z = self.h.forward(&Tensor::cat(&[&o, &a], 1)?)?;
        let target_o = self.tensor(self.rows_of(&self.next_vobs, self.v_obs, rows), self.v_obs)?;
        let target_a = self.tensor(self.rows_of(&self.next_vout, self.v_out, rows), self.v_out)?;
        let wt = self.tensor(self.rows_of(&self.weights, 1, rows), 1)?;
        let m = self.tensor(self.rows_of(&self.mask, 1, rows), 1)?;
        // Δo in the victim's raw units: |Ĥ − o| times each feature's std.
        let std = self.tensor(
            self.v_std
                .as_ref()
                .map_or(vec![1.0; self.v_obs], |s| s.std.clone()),
            self.v_obs,
        )?;
        let d_o = (z.sub(&target_o)?.abs()?.broadcast_mul(&std)?).mean_keepdim(1)?;
        let d_a = self
            .policy(&z)?
            .sub(&target_a)?
            .abs()?
            .mean_keepdim(1)?
            .mul(&wt)?;
        let per_row = (d_a - d_o.affine(self.cfg.obs_ratio, 0.0)?)?
            .mul(&m)?
            .affine(-self.cfg.weight, 0.0)?;
        Ok(per_row.sum_all()?)
    }

    /// `Σ_t ℓ_t` and `∂/∂out` for the rows (the value [`OutputLoss::add_grad`] adds).
    pub fn loss_and_grad(&self, rows: &[usize], out: &[f32]) -> Result<(f64, Vec<f32>)> {
        let v = Var::from_tensor(&self.tensor(out.to_vec(), self.att_k)?)?;
        let loss = self.surrogate(rows, v.as_tensor())?;
        let grads = loss.backward()?;
        let g = grads
            .get(v.as_tensor())
            .context("no gradient reached the action")?
            .to_dtype(DType::F32)?
            .flatten_all()?
            .to_vec1::<f32>()?;
        Ok((loss.to_dtype(DType::F64)?.to_scalar::<f64>()?, g))
    }

    /// `Σ_t ℓ_t` alone, in f64 (finite-difference checks).
    pub fn loss(&self, rows: &[usize], out: &[f64]) -> Result<f64> {
        let t = Tensor::from_vec(out.to_vec(), (rows.len(), self.att_k), &Device::Cpu)?
            .to_dtype(self.dtype)?;
        Ok(self
            .surrogate(rows, &t)?
            .to_dtype(DType::F64)?
            .to_scalar::<f64>()?)
    }

    /// Refits `π̂_v` and `Ĥ` on the batch and computes each row's targets and `w_t`.
    fn fit(&mut self, b: &Rollout, iteration: u64) -> Result<()> {
        let n = b.len();
        if b.opponent_obs.len() != n * self.v_obs || b.opponent_out.len() != n * self.v_out {
            bail!("the batch did not record the victim (a bug: record_opponent was off)");
        }
        if b.obs.len() != n * self.att_obs
            || b.actions.len() != n * if self.att_discrete { 1 } else { self.att_k }
        {
            bail!("the batch does not fit the attacker's shapes");
        }
        if self.att_std.is_none() {
            self.att_std = Some(Standardise::of(&b.obs, self.att_obs));
            self.v_std = Some(Standardise::of(&b.opponent_obs, self.v_obs));
        }
        let (astd, vstd) = (
            self.att_std.clone().expect("set"),
            self.v_std.clone().expect("set"),
        );
        self.obs = astd.apply(&b.obs);
        let vz = vstd.apply(&b.opponent_obs);
        // Targets: the victim's next observation and distribution, within the episode.
        self.next_vobs = vec![0.0; n * self.v_obs];
        self.next_vout = vec![0.0; n * self.v_out];
        self.mask = vec![0.0; n];
        for t in 0..n.saturating_sub(1) {
            if !b.dones[t] {
                self.mask[t] = 1.0;
                self.next_vobs[t * self.v_obs..(t + 1) * self.v_obs]
                    .copy_from_slice(&vz[(t + 1) * self.v_obs..(t + 2) * self.v_obs]);
                self.next_vout[t * self.v_out..(t + 1) * self.v_out]
                    .copy_from_slice(&b.opponent_out[(t + 1) * self.v_out..(t + 2) * self.v_out]);
            }
        }
        // The attacker's sampled actions as Ĥ reads them: one-hot, or the box values.
        let acts: Vec<f32> = if self.att_discrete {
            b.actions
                .iter()
                .flat_map(|&a| {
                    (0..self.att_k).map(move |j| if j == a as usize { 1.0 } else { 0.0 })
                })
                .collect()
        } else {
            b.actions.clone()
        };
        let mut rng = ChaCha8Rng::seed_from_u64(derive_seed(self.cfg.seed, iteration));
        let mut order: Vec<usize> = (0..n).collect();
        let (mut h_loss, mut pv_loss) = (0.0, 0.0);
        for _ in 0..self.cfg.fit_epochs {
            order.shuffle(&mut rng);
            for chunk in order.chunks(256) {
                // π̂_v: the victim's distribution from its observation.
                let z = self.tensor(self.rows_of(&vz, self.v_obs, chunk), self.v_obs)?;
                let y =
                    self.tensor(self.rows_of(&b.opponent_out, self.v_out, chunk), self.v_out)?;
                let l = self.policy(&z)?.sub(&y)?.sqr()?.mean_all()?;
                self.pv_opt.backward_step(&l)?;
                pv_loss = l.to_dtype(DType::F64)?.to_scalar::<f64>()?;
                // Ĥ: the victim's next observation from the attacker's observation and action.
                let live: Vec<usize> = chunk
                    .iter()
                    .copied()
                    .filter(|&t| self.mask[t] > 0.0)
                    .collect();
                if live.is_empty() {
                    continue;
                }
                let o = self.tensor(self.rows_of(&self.obs, self.att_obs, &live), self.att_obs)?;
                let a = self.tensor(self.rows_of(&acts, self.att_k, &live), self.att_k)?;
                let target =
                    self.tensor(self.rows_of(&self.next_vobs, self.v_obs, &live), self.v_obs)?;
                let pred = self.h.forward(&Tensor::cat(&[&o, &a], 1)?)?;
                let l = pred
                    .sub(&target)?
                    .abs()?
                    .affine(1.0, -self.cfg.h_margin)?
                    .relu()?
                    .sqr()?
                    .mean_all()?;
                self.h_opt.backward_step(&l)?;
                h_loss = l.to_dtype(DType::F64)?.to_scalar::<f64>()?;
            }
        }
        // w_t from the finite-difference saliency of the opponent features.
        const DELTA: f32 = 0.1;
        let z = self.tensor(vz.clone(), self.v_obs)?;
        let base = self.policy(&z)?;
        let mut sal = vec![0.0f32; n];
        for &j in &self.features {
            let mut shifted = vz.clone();
            for r in 0..n {
                shifted[r * self.v_obs + j] += DELTA;
            }
            let d = self
                .policy(&self.tensor(shifted, self.v_obs)?)?
                .sub(&base)?
                .abs()?
                .max_keepdim(1)?
                .to_dtype(DType::F32)?
                .flatten_all()?
                .to_vec1::<f32>()?;
            for (s, v) in sal.iter_mut().zip(d) {
                *s = s.max(v / DELTA);
            }
        }
        self.weights = sal.iter().map(|s| 10.0 / (1.0 + s)).collect();
        self.last = DeviationLog {
            h_loss,
            pv_loss,
            mean_weight: self.weights.iter().map(|&w| f64::from(w)).sum::<f64>() / n.max(1) as f64,
        };
        Ok(())
    }
}

impl OutputLoss for Deviation {
    fn add_grad(&self, rows: &[usize], out: &[f32], scale: f32, d_out: &mut [f32]) -> f64 {
        // w = 0: the term is 0 and so is its gradient; the models are not consulted.
        if self.cfg.weight == 0.0 || rows.is_empty() {
            return 0.0;
        }
        match self.loss_and_grad(rows, out) {
            Ok((loss, g)) => {
                for (d, g) in d_out.iter_mut().zip(g) {
                    // A non-finite model output must not poison the policy.
                    if g.is_finite() {
                        *d += scale * g;
                    }
                }
                if loss.is_finite() { loss } else { 0.0 }
            }
            Err(_) => 0.0,
        }
    }
}

impl BatchLoss for Deviation {
    fn prepare(&mut self, batch: &Rollout, iteration: u64) -> Result<()> {
        self.fit(batch, iteration)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A synthetic batch: episodes of 5 steps of random observations and distributions.
    fn batch(n: usize, ao: usize, ak: usize, vo: usize, vk: usize, seed: u64) -> Rollout {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut r =
            |len: usize| -> Vec<f32> { (0..len).map(|_| rng.random_range(-1.0..1.0)).collect() };
        let out = r(n * vk);
        Rollout {
            obs_size: ao,
            action_size: ak,
            obs: r(n * ao),
            actions: r(n * ak),
            log_probs: vec![0.0; n],
            rewards: vec![0.0; n],
            dones: (0..n).map(|t| t % 5 == 4).collect(),
            episode_returns: vec![0.0; n / 5],
            opponent_obs: r(n * vo),
            opponent_obs_size: vo,
            opponent_out: out,
            opponent_out_size: vk,
        }
    }

    #[test]
    fn surrogate_gradients_match_finite_differences() {
        for discrete in [false, true] {
            let (ao, ak, vo, vk) = (3, 2, 4, 3);
            let sides = Sides {
                attacker: (ao, ak, discrete),
                victim: (vo, vk, true),
                opponent_features: vec![1, 2],
            };
            let cfg = DeviationConfig {
                weight: 0.5,
                obs_ratio: 0.7,
                hidden: 8,
                fit_epochs: 2,
                ..DeviationConfig::default()
            };
            let mut d = Deviation::with_dtype(cfg, sides, DType::F64).unwrap();
            let mut b = batch(40, ao, ak, vo, vk, 1);
            if discrete {
                b.actions = (0..40).map(|t| (t % ak) as f32).collect();
                b.action_size = 1;
            }
            d.prepare(&b, 0).unwrap();
            let rows: Vec<usize> = (0..12).collect();
            let mut rng = ChaCha8Rng::seed_from_u64(2);
            let out: Vec<f64> = (0..rows.len() * ak)
                .map(|_| rng.random_range(-1.0..1.0))
                .collect();
            let out32: Vec<f32> = out.iter().map(|&x| x as f32).collect();
            let (_, g) = d.loss_and_grad(&rows, &out32).unwrap();
            let eps = 1e-6;
            for i in 0..out.len() {
                let mut hi = out.clone();
                hi[i] += eps;
                let mut lo = out.clone();
                lo[i] -= eps;
                let fd = (d.loss(&rows, &hi).unwrap() - d.loss(&rows, &lo).unwrap()) / (2.0 * eps);
                let an = f64::from(g[i]);
                assert!(
                    (fd - an).abs() <= 1e-4 * (1.0 + fd.abs()),
                    "discrete {discrete}, output {i}: finite difference {fd}, autograd {an}"
                );
            }
            // The term is live: some gradient is not zero.
            assert!(g.iter().any(|x| x.abs() > 1e-6), "{g:?}");
        }
    }

    #[test]
    fn a_zero_weight_adds_nothing() {
        let sides = Sides {
            attacker: (3, 2, false),
            victim: (4, 2, false),
            opponent_features: vec![],
        };
        let cfg = DeviationConfig {
            weight: 0.0,
            ..DeviationConfig::default()
        };
        let mut d = Deviation::new(cfg, sides).unwrap();
        d.prepare(&batch(20, 3, 2, 4, 2, 3), 0).unwrap();
        let mut g = vec![0.25f32; 8];
        assert_eq!(d.add_grad(&[0, 1, 2, 3], &[0.1; 8], 0.5, &mut g), 0.0);
        assert_eq!(g, vec![0.25; 8]);
    }

    #[test]
    fn var_adam_steps_as_candle_nn_adamw_without_decay() {
        use candle_nn::{AdamW, Optimizer, ParamsAdamW};
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let ours = Net::new(3, 5, 2, &mut rng, DType::F32).unwrap();
        let theirs = Net::new(3, 5, 2, &mut ChaCha8Rng::seed_from_u64(4), DType::F32).unwrap();
        let mut a = VarAdam::new(ours.vars(), 1e-2).unwrap();
        let params = ParamsAdamW {
            lr: 1e-2,
            weight_decay: 0.0,
            ..ParamsAdamW::default()
        };
        let mut b = AdamW::new(theirs.vars(), params).unwrap();
        let x = Tensor::from_vec(
            (0..12).map(|i| i as f32 / 7.0 - 0.5).collect::<Vec<_>>(),
            (4, 3),
            &Device::Cpu,
        )
        .unwrap();
        for _ in 0..5 {
            a.backward_step(&ours.forward(&x).unwrap().sqr().unwrap().mean_all().unwrap())
                .unwrap();
            b.backward_step(
                &theirs
                    .forward(&x)
                    .unwrap()
                    .sqr()
                    .unwrap()
                    .mean_all()
                    .unwrap(),
            )
            .unwrap();
        }
        assert_eq!(flat(&ours.vars()).unwrap(), flat(&theirs.vars()).unwrap());
    }

    #[test]
    fn a_restored_surrogate_continues_as_the_uninterrupted_one() {
        let sides = || Sides {
            attacker: (3, 2, false),
            victim: (4, 3, true),
            opponent_features: vec![0],
        };
        let cfg = DeviationConfig {
            weight: 0.3,
            hidden: 6,
            ..DeviationConfig::default()
        };
        let (b1, b2) = (batch(30, 3, 2, 4, 3, 5), batch(30, 3, 2, 4, 3, 6));
        let mut whole = Deviation::new(cfg.clone(), sides()).unwrap();
        whole.prepare(&b1, 0).unwrap();
        let saved: DeviationState =
            serde_json::from_str(&serde_json::to_string(&whole.state().unwrap()).unwrap()).unwrap();
        whole.prepare(&b2, 1).unwrap();
        let mut resumed = Deviation::new(cfg, sides()).unwrap();
        resumed.restore(&saved).unwrap();
        resumed.prepare(&b2, 1).unwrap();
        assert_eq!(resumed.state().unwrap(), whole.state().unwrap());
        let rows = [0, 1, 2];
        assert_eq!(
            resumed.loss_and_grad(&rows, &[0.2; 6]).unwrap(),
            whole.loss_and_grad(&rows, &[0.2; 6]).unwrap()
        );
        // A state of other shapes is refused.
        let mut other = Deviation::new(
            DeviationConfig {
                hidden: 7,
                ..DeviationConfig::default()
            },
            sides(),
        )
        .unwrap();
        assert!(other.restore(&saved).is_err());
    }
}
