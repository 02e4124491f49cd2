//! The candle mirror of a trainable guest: a candle network built from the guest's own
//! [`Layout`], with parameters moved both ways between the flat WIT-order vector and candle
//! [`Var`]s (the observation normaliser's mean/std are constants, the Gaussian log-std is a
//! `Var`), and a parity check against a reference distribution (`NativeMlp` in the tests; a
//! guest itself is checked against `NativeMlp`, the network training runs, by
//! [`crate::native::check_guest`]).
//!
//! Parity tolerance: candle's matmul sums in a different order than the guest's 8-lane dot
//! product and its `tanh` is the platform's, not `libm::tanhf` (they differ by up to ~4e-6),
//! so the mirror agrees with the guest's network to [`PARITY_TOLERANCE`], in the mixed sense
//! `|mirror - guest| <= tol * max(1, |guest|)` (relative for large outputs, absolute near 0).
//!
//! The mirror is the reference the learner's fused update ([`crate::net`]) is tested against:
//! its autograd gradients, in f32 and f64, pin the hand-written backward pass.

use anyhow::{Context, Result, anyhow, bail};
use candle_core::backprop::GradStore;
use candle_core::{DType, Device, Tensor, Var};
use patrol_runtime::{Activation, Distribution, Layout};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::net::NetLayout;

/// The largest mixed relative/absolute difference the parity check accepts.
pub const PARITY_TOLERANCE: f32 = 1e-5;

/// A candle network with a guest's layout and parameters.
pub struct Mirror {
    layout: Layout,
    net: NetLayout,
    device: Device,
    dtype: DType,
    norm: Option<(Tensor, Tensor)>,
    /// Per layer `W [out, in]`, `b [out]` and the activation.
    layers: Vec<(Var, Var, Activation)>,
    bias: Option<Var>,
    log_std: Option<Var>,
}

impl Mirror {
    /// A mirror of `layout` holding `params` (WIT order), in `dtype` (F32 or F64) on the CPU.
    pub fn new(layout: &Layout, params: &[f32], dtype: DType) -> Result<Self> {
        let p: Vec<f64> = params.iter().map(|&x| f64::from(x)).collect();
        Self::new_f64(layout, &p, dtype)
    }

    /// As [`Mirror::new`], from f64 parameters (finite-difference checks).
    pub fn new_f64(layout: &Layout, params: &[f64], dtype: DType) -> Result<Self> {
        let net = NetLayout::new(layout);
        check_len(&net, params.len())?;
        let device = Device::Cpu;
        let t = |r: std::ops::Range<usize>, shape: &[usize]| -> Result<Tensor> {
            Ok(Tensor::from_slice(&params[r], shape, &device)?.to_dtype(dtype)?)
        };
        let norm = match &net.norm {
            Some((m, s)) => Some((
                t(m.clone(), &[1, net.obs_size])?,
                t(s.clone(), &[1, net.obs_size])?,
            )),
            None => None,
        };
        let mut layers = Vec::new();
        for l in &net.layers {
            layers.push((
                Var::from_tensor(&t(l.weights.clone(), &[l.outputs, l.inputs])?)?,
                Var::from_tensor(&t(l.bias.clone(), &[l.outputs])?)?,
                l.activation,
            ));
        }
        let bias = match &net.bias {
            Some(r) => Some(Var::from_tensor(&t(r.clone(), &[net.out_size])?)?),
            None => None,
        };
        let log_std = match &net.log_std {
            Some(r) => Some(Var::from_tensor(&t(r.clone(), &[net.out_size])?)?),
            None => None,
        };
        Ok(Mirror {
            layout: layout.clone(),
            net,
            device,
            dtype,
            norm,
            layers,
            bias,
            log_std,
        })
    }

    pub fn layout(&self) -> &Layout {
        &self.layout
    }

    pub fn dtype(&self) -> DType {
        self.dtype
    }

    pub fn device(&self) -> &Device {
        &self.device
    }

    /// The raw outputs (logits or Gaussian mean), `[rows, out]`, of `obs` `[rows, obs_size]`.
    pub fn forward(&self, obs: &Tensor) -> candle_core::Result<Tensor> {
        let mut x = obs.clone();
        if let Some((mean, std)) = &self.norm {
            let c = f64::from(self.layout.obs_clip);
            x = x.broadcast_sub(mean)?.broadcast_div(std)?.clamp(-c, c)?;
        }
        if let Some(b) = &self.bias {
            let rows = obs.dim(0)?;
            return b.as_tensor().unsqueeze(0)?.repeat((rows, 1));
        }
        for (w, b, act) in &self.layers {
            x = x
                .matmul(&w.as_tensor().t()?)?
                .broadcast_add(b.as_tensor())?;
            x = match act {
                Activation::Identity => x,
                Activation::Tanh => x.tanh()?,
                Activation::Relu => x.relu()?,
            };
        }
        Ok(x)
    }

    /// The Gaussian head's log-std `[out]`.
    pub fn log_std(&self) -> Option<&Var> {
        self.log_std.as_ref()
    }

    /// The trainable variables in the WIT order (normaliser excluded).
    pub fn vars(&self) -> Vec<Var> {
        let mut v = Vec::new();
        if let Some(b) = &self.bias {
            v.push(b.clone());
        }
        for (w, b, _) in &self.layers {
            v.push(w.clone());
            v.push(b.clone());
        }
        if let Some(l) = &self.log_std {
            v.push(l.clone());
        }
        v
    }

    /// The flat parameter vector (WIT order, normaliser included).
    pub fn params(&self) -> Result<Vec<f32>> {
        Ok(self.params_f64()?.into_iter().map(|x| x as f32).collect())
    }

    /// The flat parameter vector in f64.
    pub fn params_f64(&self) -> Result<Vec<f64>> {
        let mut out = Vec::with_capacity(self.net.total);
        if let Some((m, s)) = &self.norm {
            out.extend(flat(m)?);
            out.extend(flat(s)?);
        }
        for v in self.vars() {
            out.extend(flat(v.as_tensor())?);
        }
        Ok(out)
    }

    /// Replaces every parameter (the normaliser too) from a flat WIT-order vector.
    pub fn set_params(&mut self, params: &[f32]) -> Result<()> {
        let p: Vec<f64> = params.iter().map(|&x| f64::from(x)).collect();
        self.set_params_f64(&p)
    }

    /// As [`Mirror::set_params`], in f64.
    pub fn set_params_f64(&mut self, params: &[f64]) -> Result<()> {
        let fresh = Mirror::new_f64(&self.layout, params, self.dtype)?;
        for (mine, theirs) in self.vars().iter().zip(fresh.vars()) {
            mine.set(theirs.as_tensor())?;
        }
        self.norm = fresh.norm;
        Ok(())
    }

    /// The gradient of every parameter in the WIT order (zeros for the normaliser and for
    /// variables the loss does not reach).
    pub fn flat_grad(&self, grads: &GradStore) -> Result<Vec<f64>> {
        let mut out = Vec::with_capacity(self.net.total);
        if self.norm.is_some() {
            out.extend(std::iter::repeat_n(0.0, 2 * self.net.obs_size));
        }
        for v in self.vars() {
            match grads.get(v.as_tensor()) {
                Some(g) => out.extend(flat(g)?),
                None => out.extend(std::iter::repeat_n(0.0, v.as_tensor().elem_count())),
            }
        }
        Ok(out)
    }

    /// The distribution the guest would play for one observation.
    pub fn distribution(&self, obs: &[f32]) -> Result<Distribution> {
        let x = Tensor::from_slice(obs, &[1, obs.len()], &self.device)?.to_dtype(self.dtype)?;
        let out: Vec<f32> = flat(&self.forward(&x)?)?
            .into_iter()
            .map(|x| x as f32)
            .collect();
        Ok(match &self.log_std {
            Some(l) => Distribution::Gaussian {
                mean: out,
                log_std: flat(l.as_tensor())?.into_iter().map(|x| x as f32).collect(),
            },
            None => Distribution::Categorical { logits: out },
        })
    }
}

fn check_len(net: &NetLayout, len: usize) -> Result<()> {
    if len != net.total {
        bail!(
            "the layout needs {} parameters but {len} were given",
            net.total
        );
    }
    Ok(())
}

fn flat(t: &Tensor) -> Result<Vec<f64>> {
    Ok(t.flatten_all()?.to_dtype(DType::F64)?.to_vec1::<f64>()?)
}

/// How closely the mirror follows the guest.
#[derive(Clone, Debug, Serialize)]
pub struct Parity {
    pub inputs: usize,
    pub max_abs: f32,
    /// The largest `|mirror - guest| / max(1, |guest|)`.
    pub max_mixed: f32,
    pub tolerance: f32,
}

/// Compares the mirror with `reference` (the guest's `act`, or [`crate::native::NativeMlp`])
/// on `inputs` random observations (standard normal times 2, seeded) and fails if any output
/// differs by more than [`PARITY_TOLERANCE`].
pub fn check_parity(
    mirror: &Mirror,
    reference: &mut dyn FnMut(&[f32]) -> Result<Distribution>,
    inputs: usize,
    seed: u64,
) -> Result<Parity> {
    let n = mirror.layout.obs_size as usize;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut report = Parity {
        inputs,
        max_abs: 0.0,
        max_mixed: 0.0,
        tolerance: PARITY_TOLERANCE,
    };
    for i in 0..inputs {
        let obs: Vec<f32> = (0..n)
            .map(|_| 2.0 * rng.sample::<f32, _>(rand_distr::StandardNormal))
            .collect();
        let want = reference(&obs).with_context(|| format!("reference on input {i}"))?;
        let got = mirror.distribution(&obs)?;
        let pairs: Vec<(f32, f32)> = match (&got, &want) {
            (Distribution::Categorical { logits: a }, Distribution::Categorical { logits: b })
                if a.len() == b.len() =>
            {
                a.iter().copied().zip(b.iter().copied()).collect()
            }
            (
                Distribution::Gaussian {
                    mean: a,
                    log_std: la,
                },
                Distribution::Gaussian {
                    mean: b,
                    log_std: lb,
                },
            ) if a.len() == b.len() && la.len() == lb.len() => a
                .iter()
                .chain(la)
                .copied()
                .zip(b.iter().chain(lb).copied())
                .collect(),
            _ => bail!("the mirror plays {got:?} but the guest plays {want:?} on input {i}"),
        };
        for (a, b) in pairs {
            let d = (a - b).abs();
            report.max_abs = report.max_abs.max(d);
            report.max_mixed = report.max_mixed.max(d / b.abs().max(1.0));
        }
    }
    if report.max_mixed.is_nan() || report.max_mixed > PARITY_TOLERANCE {
        return Err(anyhow!(
            "the candle mirror disagrees with the guest: max difference {} (tolerance {}); \
             the guest does not compute the network its layout describes",
            report.max_mixed,
            PARITY_TOLERANCE
        ));
    }
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::init::init_params;
    use crate::native::NativeMlp;
    use patrol_runtime::Head;

    fn randomised(layout: &Layout, seed: u64) -> Vec<f32> {
        let mut p = init_params(layout, seed, 1.0);
        let net = NetLayout::new(layout);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        if let Some((m, s)) = net.norm {
            for i in m {
                p[i] = rng.random_range(-1.0..1.0);
            }
            for i in s {
                p[i] = rng.random_range(0.5..2.0);
            }
        }
        for i in net.trainable {
            p[i] += rng.random_range(-0.05..0.05);
        }
        p
    }

    #[test]
    fn params_round_trip_through_the_mirror() {
        let mut layout = Layout::mlp(
            6,
            &[5],
            Activation::Relu,
            Head::Gaussian {
                low: vec![-1.0; 2],
                high: vec![1.0; 2],
            },
        );
        layout.obs_normalization = true;
        let p = randomised(&layout, 3);
        let mut m = Mirror::new(&layout, &p, DType::F32).unwrap();
        assert_eq!(m.params().unwrap(), p);
        let q = randomised(&layout, 4);
        m.set_params(&q).unwrap();
        assert_eq!(m.params().unwrap(), q);
        assert!(m.set_params(&q[1..]).is_err());
    }

    #[test]
    fn mirror_matches_native_including_bias_only_layouts() {
        let mut big = Layout::mlp(
            380,
            &[64, 64],
            Activation::Tanh,
            Head::Categorical { n: 17 },
        );
        big.obs_normalization = true;
        let layouts = [
            big,
            Layout {
                layers: vec![],
                ..Layout::mlp(
                    1,
                    &[],
                    Activation::Tanh,
                    Head::Gaussian {
                        low: vec![-10.0],
                        high: vec![10.0],
                    },
                )
            },
        ];
        for layout in layouts {
            let p = randomised(&layout, 7);
            let m = Mirror::new(&layout, &p, DType::F32).unwrap();
            let mut native = NativeMlp::new(&layout, &p).unwrap();
            let r = check_parity(&m, &mut |o| Ok(native.distribution(o)), 50, 1).unwrap();
            assert!(r.max_mixed <= PARITY_TOLERANCE, "{r:?}");
        }
    }
}
