//! The learner's hot path: a trainable guest's MLP run forward and backward over a whole
//! minibatch, directly on the flat parameter vector in the WIT order, with `gemm` (the matrix
//! kernels candle's CPU backend calls) into preallocated buffers, plus Adam and global
//! gradient-norm clipping over the same flat vectors.
//!
//! Why not candle's autograd here: measured on this machine, a candle PPO update of a
//! 380-64-64-17 actor and critic spends most of its time in per-op allocation and graph
//! bookkeeping (~33k samples/s at minibatch 512), against ~134k for PyTorch. This module does
//! the same arithmetic with one gemm per layer and direction, no allocation after the first
//! minibatch and one fused Adam loop; [`crate::mirror::Mirror`] is the candle reference its
//! gradients are tested against (`ppo::tests`).
//!
//! Working on the flat vector means the trained parameters *are* the guest's parameters:
//! no conversion between a training layout and the shipped one.

use std::ops::Range;

use patrol_runtime::{Activation, Head, Layout};
use serde::{Deserialize, Serialize};

/// One layer's place in the flat vector.
#[derive(Clone, Debug, PartialEq)]
pub struct LayerAt {
    pub inputs: usize,
    pub outputs: usize,
    pub activation: Activation,
    pub weights: Range<usize>,
    pub bias: Range<usize>,
}

/// Where everything is in a layout's flat parameter vector (the WIT order).
#[derive(Clone, Debug, PartialEq)]
pub struct NetLayout {
    pub obs_size: usize,
    /// The normaliser's mean and std, if the layout normalises.
    pub norm: Option<(Range<usize>, Range<usize>)>,
    pub obs_clip: f32,
    pub layers: Vec<LayerAt>,
    /// With zero layers: the learned output bias.
    pub bias: Option<Range<usize>>,
    /// A Gaussian head's state-independent log-std.
    pub log_std: Option<Range<usize>>,
    pub out_size: usize,
    pub categorical: bool,
    /// Everything gradient descent moves (all but the normaliser).
    pub trainable: Range<usize>,
    pub total: usize,
}

impl NetLayout {
    pub fn new(layout: &Layout) -> Self {
        let obs = layout.obs_size as usize;
        let mut at = 0;
        fn take(at: &mut usize, n: usize) -> Range<usize> {
            let r = *at..*at + n;
            *at += n;
            r
        }
        let norm = if layout.obs_normalization {
            Some((take(&mut at, obs), take(&mut at, obs)))
        } else {
            None
        };
        let start = at;
        let mut layers = Vec::new();
        let mut bias = None;
        if layout.layers.is_empty() {
            bias = Some(take(&mut at, layout.head_size()));
        }
        for l in &layout.layers {
            let (i, o) = (l.inputs as usize, l.outputs as usize);
            let weights = take(&mut at, i * o);
            let b = take(&mut at, o);
            layers.push(LayerAt {
                inputs: i,
                outputs: o,
                activation: l.activation,
                weights,
                bias: b,
            });
        }
        let log_std = match layout.head {
            Head::Gaussian { .. } => Some(take(&mut at, layout.head_size())),
            Head::Categorical { .. } => None,
        };
        NetLayout {
            obs_size: obs,
            norm,
            obs_clip: layout.obs_clip,
            layers,
            bias,
            log_std,
            out_size: layout.head_size(),
            categorical: matches!(layout.head, Head::Categorical { .. }),
            trainable: start..at,
            total: at,
        }
    }

    /// Normalises `rows` observations into `out` exactly as the guest does:
    /// `clamp((o - mean) / std, -clip, clip)`; a copy without a normaliser.
    pub fn normalise(&self, params: &[f32], obs: &[f32], out: &mut Vec<f32>) {
        out.clear();
        match &self.norm {
            None => out.extend_from_slice(obs),
            Some((m, s)) => {
                let (mean, std) = (&params[m.clone()], &params[s.clone()]);
                let clip = self.obs_clip;
                for row in obs.chunks_exact(self.obs_size) {
                    out.extend(
                        row.iter()
                            .zip(mean.iter().zip(std))
                            .map(|(o, (m, s))| ((o - m) / s).clamp(-clip, clip)),
                    );
                }
            }
        }
    }

    /// The network's outputs for `rows` (already normalised) inputs, kept in `ws`.
    pub fn forward<'w>(
        &self,
        params: &[f32],
        x: &[f32],
        rows: usize,
        ws: &'w mut Workspace,
    ) -> &'w [f32] {
        assert_eq!(x.len(), rows * self.obs_size, "input rows");
        ws.rows = rows;
        if let Some(b) = &self.bias {
            let out = &mut ws.out;
            out.clear();
            for _ in 0..rows {
                out.extend_from_slice(&params[b.clone()]);
            }
            return &ws.out;
        }
        ws.acts.resize_with(self.layers.len(), Vec::new);
        for (li, l) in self.layers.iter().enumerate() {
            let (before, rest) = ws.acts.split_at_mut(li);
            let input: &[f32] = if li == 0 { x } else { &before[li - 1] };
            let y = &mut rest[0];
            y.resize(rows * l.outputs, 0.0);
            // Y[rows x out] = X[rows x in] . W^T, W row-major [out x in].
            mm(
                rows,
                l.outputs,
                l.inputs,
                y,
                l.outputs,
                false,
                (input, l.inputs, 1),
                (&params[l.weights.clone()], 1, l.inputs),
            );
            bias_activate(l.activation, &params[l.bias.clone()], y);
        }
        &ws.acts[self.layers.len() - 1]
    }

    /// Backpropagates `d_out` (dLoss/dOutputs, `rows x out_size`) through the last
    /// [`NetLayout::forward`] kept in `ws`, *adding* the parameter gradients into `grad`
    /// (the full flat length). The input gradient is not computed.
    pub fn backward(
        &self,
        params: &[f32],
        x: &[f32],
        ws: &mut Workspace,
        d_out: &[f32],
        grad: &mut [f32],
    ) {
        let rows = ws.rows;
        assert_eq!(d_out.len(), rows * self.out_size);
        assert_eq!(grad.len(), self.total);
        if let Some(b) = &self.bias {
            let g = &mut grad[b.clone()];
            for row in d_out.chunks_exact(self.out_size) {
                for (gi, d) in g.iter_mut().zip(row) {
                    *gi += d;
                }
            }
            return;
        }
        let n = self.layers.len();
        let Workspace {
            acts,
            delta,
            delta2,
            ..
        } = ws;
        // delta = dLoss/d(pre-activation) of the current layer.
        delta.clear();
        delta.extend_from_slice(d_out);
        for li in (0..n).rev() {
            let l = &self.layers[li];
            let y = &acts[li];
            derive(l.activation, y, delta);
            let input: &[f32] = if li == 0 { x } else { &acts[li - 1] };
            // dW[out x in] += D^T[out x rows] . X[rows x in].
            mm(
                l.outputs,
                l.inputs,
                rows,
                &mut grad[l.weights.clone()],
                l.inputs,
                true,
                (delta, 1, l.outputs),
                (input, l.inputs, 1),
            );
            let gb = &mut grad[l.bias.clone()];
            for row in delta.chunks_exact(l.outputs) {
                for (g, d) in gb.iter_mut().zip(row) {
                    *g += d;
                }
            }
            if li > 0 {
                // dX[rows x in] = D[rows x out] . W[out x in].
                delta2.resize(rows * l.inputs, 0.0);
                mm(
                    rows,
                    l.inputs,
                    l.outputs,
                    delta2,
                    l.inputs,
                    false,
                    (delta, l.outputs, 1),
                    (&params[l.weights.clone()], l.inputs, 1),
                );
                std::mem::swap(delta, delta2);
            }
        }
    }
}

/// Buffers of one forward/backward pass, reused across minibatches.
#[derive(Clone, Debug, Default)]
pub struct Workspace {
    rows: usize,
    acts: Vec<Vec<f32>>,
    out: Vec<f32>,
    delta: Vec<f32>,
    delta2: Vec<f32>,
}

/// `y[r][j] = act(y[r][j] + b[j])` over every row of `y`, vectorised: on x86-64 an AVX2
/// build of the same code is picked at run time (plain IEEE adds, multiplies and divides in
/// the same order, so both builds give the same bits).
fn bias_activate(a: Activation, b: &[f32], y: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2 (checked just above).
        unsafe { bias_activate_avx2(a, b, y) };
        return;
    }
    bias_activate_generic(a, b, y);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn bias_activate_avx2(a: Activation, b: &[f32], y: &mut [f32]) {
    bias_activate_generic(a, b, y);
}

#[inline(always)]
fn bias_activate_generic(a: Activation, b: &[f32], y: &mut [f32]) {
    let n = b.len();
    match a {
        Activation::Identity => y.chunks_exact_mut(n).for_each(|row| {
            row.iter_mut().zip(b).for_each(|(v, bb)| *v += bb);
        }),
        Activation::Tanh => y.chunks_exact_mut(n).for_each(|row| {
            row.iter_mut().zip(b).for_each(|(v, bb)| *v = tanh(*v + bb));
        }),
        Activation::Relu => y.chunks_exact_mut(n).for_each(|row| {
            row.iter_mut()
                .zip(b)
                .for_each(|(v, bb)| *v = (*v + bb).max(0.0));
        }),
    }
}

/// The trainer's tanh: branch-free (so the row loops vectorise), ~15x cheaper than
/// `libm::tanhf`, which the profile showed as 44% of a PPO update. Accuracy: at most 7.8e-8
/// absolute (1.4e-7 relative) from the correctly rounded value over [-12, 12] (measured on a
/// 3e-6 grid; libm's `tanhf`: 8.2e-8), exact 0 at 0, odd, exactly ±1 beyond ±10, NaN for NaN. So it
/// differs from the guest's `tanhf` by at most ~1.6e-7 per activation: rollouts (which run
/// the guest's code) and the update see the same network to that tolerance, far inside
/// what PPO's ratio notices (`net::tests` checks the outputs against the guest code).
///
/// `|x| < 0.625`: Cephes' `tanhf` odd polynomial; else `1 - 2 / (exp(2|x|) + 1)`, with a
/// Cephes-style `exp` whose `2^n` comes from the rounding constant's bits (no float-to-int
/// conversion, which would not vectorise).
#[inline(always)]
pub(crate) fn tanh(v: f32) -> f32 {
    let a = v.abs().min(10.0);
    let z = a * a;
    let small =
        ((((-5.704_988_7e-3 * z + 2.063_909e-2) * z - 5.373_971_6e-2) * z + 1.333_144_2e-1) * z
            - 3.333_328e-1)
            * z
            * a
            + a;
    let large = 1.0 - 2.0 / (exp_small(2.0 * a) + 1.0);
    let t = if a < 0.625 { small } else { large };
    // `min` dropped a NaN: give it back (a diverging update must stay visible).
    if v.is_nan() { v } else { t.copysign(v) }
}

/// `exp(x)` for `x` in [0, 20] (Cephes `expf`'s polynomial, ~1 ulp).
#[inline(always)]
fn exp_small(x: f32) -> f32 {
    // k = round(x log2 e) + 1.5 * 2^23: its low mantissa bits hold the integer.
    let k = x * std::f32::consts::LOG2_E + 12_582_912.0;
    let n = k - 12_582_912.0;
    let r = x - n * 0.693_359_4 - n * -2.121_944_4e-4;
    let p = 1.987_569_1e-4 * r + 1.398_199_9e-3;
    let p = p * r + 8.333_452e-3;
    let p = p * r + 4.166_579_6e-2;
    let p = p * r + 1.666_666_5e-1;
    let p = p * r + 0.5;
    let e = p * (r * r) + r + 1.0;
    // 2^n: the exponent field is n + 127; the 1.5 * 2^23 offset shifts out of the word.
    e * f32::from_bits(k.to_bits().wrapping_add(127) << 23)
}

/// `delta *= act'(pre)`, written in terms of the activation's output `y`.
fn derive(a: Activation, y: &[f32], delta: &mut [f32]) {
    match a {
        Activation::Identity => {}
        Activation::Tanh => delta.iter_mut().zip(y).for_each(|(d, y)| *d *= 1.0 - y * y),
        Activation::Relu => delta.iter_mut().zip(y).for_each(|(d, y)| {
            if *y <= 0.0 {
                *d = 0.0
            }
        }),
    }
}

/// `dst[m x n]` (row-major, row stride `dst_rs`) `(+)= lhs[m x k] . rhs[k x n]`, the operands
/// given as `(slice, row stride, column stride)`. Single-threaded: the learner parallelises
/// over fixed shards of a minibatch instead, which keeps results independent of threads.
#[allow(clippy::too_many_arguments)]
pub(crate) fn mm(
    m: usize,
    n: usize,
    k: usize,
    dst: &mut [f32],
    dst_rs: usize,
    accumulate: bool,
    lhs: (&[f32], usize, usize),
    rhs: (&[f32], usize, usize),
) {
    if m == 0 || n == 0 {
        return;
    }
    let last = |rows: usize, cols: usize, rs: usize, cs: usize| (rows - 1) * rs + (cols - 1) * cs;
    assert!(last(m, n, dst_rs, 1) < dst.len(), "gemm dst out of bounds");
    if k > 0 {
        assert!(
            last(m, k, lhs.1, lhs.2) < lhs.0.len(),
            "gemm lhs out of bounds"
        );
        assert!(
            last(k, n, rhs.1, rhs.2) < rhs.0.len(),
            "gemm rhs out of bounds"
        );
    }
    // SAFETY: every index gemm touches is inside the slices (checked above); dst does not
    // alias the operands (it is borrowed mutably).
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            dst.as_mut_ptr(),
            1,
            dst_rs as isize,
            accumulate,
            lhs.0.as_ptr(),
            lhs.2 as isize,
            lhs.1 as isize,
            rhs.0.as_ptr(),
            rhs.2 as isize,
            rhs.1 as isize,
            if accumulate { 1.0 } else { 0.0 },
            1.0,
            false,
            false,
            false,
            gemm::Parallelism::None,
        );
    }
}

/// Adam exactly as `torch.optim.Adam` (CleanRL's optimiser): bias-corrected moments,
/// `p -= lr / (1 - b1^t) * m / (sqrt(v) / sqrt(1 - b2^t) + eps)`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Adam {
    #[serde(with = "crate::checkpoint::f32_bits")]
    pub m: Vec<f32>,
    #[serde(with = "crate::checkpoint::f32_bits")]
    pub v: Vec<f32>,
    pub step: u64,
    #[serde(with = "crate::checkpoint::f64_bit")]
    pub beta1: f64,
    #[serde(with = "crate::checkpoint::f64_bit")]
    pub beta2: f64,
    #[serde(with = "crate::checkpoint::f64_bit")]
    pub eps: f64,
}

impl Adam {
    pub fn new(len: usize, eps: f64) -> Self {
        Adam {
            m: vec![0.0; len],
            v: vec![0.0; len],
            step: 0,
            beta1: 0.9,
            beta2: 0.999,
            eps,
        }
    }

    /// One step over `params[range]` with `grad[range]` (full-length vectors).
    pub fn step(&mut self, params: &mut [f32], grad: &[f32], range: Range<usize>, lr: f64) {
        self.step += 1;
        let t = self.step as i32;
        let step_size = (lr / (1.0 - self.beta1.powi(t))) as f32;
        let bc2_sqrt = (1.0 - self.beta2.powi(t)).sqrt() as f32;
        let (b1, b2, eps) = (self.beta1 as f32, self.beta2 as f32, self.eps as f32);
        // Zipped slices (no bounds checks), so the loop vectorises; same arithmetic per element.
        let (m, v) = (&mut self.m[range.clone()], &mut self.v[range.clone()]);
        let (p, g) = (&mut params[range.clone()], &grad[range]);
        for (((p, &g), m), v) in p.iter_mut().zip(g).zip(m.iter_mut()).zip(v.iter_mut()) {
            *m = b1 * *m + (1.0 - b1) * g;
            *v = b2 * *v + (1.0 - b2) * g * g;
            *p -= step_size * *m / (v.sqrt() / bc2_sqrt + eps);
        }
    }
}

/// `torch.nn.utils.clip_grad_norm_` over several gradient slices at once: returns the global
/// norm before clipping and scales every slice by `min(1, max_norm / (norm + 1e-6))`.
pub fn clip_global_norm(grads: &mut [&mut [f32]], max_norm: f64) -> f64 {
    // Eight interleaved partial sums (a fixed order, so still deterministic): one serial
    // chain of f64 adds was a visible cost at every minibatch.
    let mut lanes = [0.0f64; 8];
    for g in grads.iter() {
        let chunks = g.chunks_exact(8);
        let tail = chunks.remainder();
        for c in chunks {
            for (l, &x) in lanes.iter_mut().zip(c) {
                *l += f64::from(x) * f64::from(x);
            }
        }
        for (l, &x) in lanes.iter_mut().zip(tail) {
            *l += f64::from(x) * f64::from(x);
        }
    }
    let sq: f64 = lanes.iter().sum();
    let norm = sq.sqrt();
    let coef = (max_norm / (norm + 1e-6)).min(1.0) as f32;
    if coef < 1.0 {
        for g in grads.iter_mut() {
            g.iter_mut().for_each(|x| *x *= coef);
        }
    }
    norm
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::init::init_params;
    use crate::native::NativeMlp;
    use rand::{Rng, SeedableRng};

    #[test]
    fn batched_forward_matches_the_guest_code() {
        let mut layout = Layout::mlp(7, &[9, 5], Activation::Tanh, Head::Categorical { n: 4 });
        layout.obs_normalization = true;
        let mut p = init_params(&layout, 4, 1.0);
        let net = NetLayout::new(&layout);
        let (m, s) = net.norm.clone().unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        for i in m {
            p[i] = rng.random_range(-1.0..1.0);
        }
        for i in s {
            p[i] = rng.random_range(0.5..2.0);
        }
        let rows = 13;
        let obs: Vec<f32> = (0..rows * 7).map(|_| rng.random_range(-3.0..3.0)).collect();
        let mut x = Vec::new();
        net.normalise(&p, &obs, &mut x);
        let mut ws = Workspace::default();
        let out = net.forward(&p, &x, rows, &mut ws).to_vec();
        let mut native = NativeMlp::new(&layout, &p).unwrap();
        for r in 0..rows {
            let want = native.forward(&obs[r * 7..(r + 1) * 7]);
            for (a, b) in out[r * 4..(r + 1) * 4].iter().zip(want) {
                assert!((a - b).abs() <= 1e-6 * (1.0 + b.abs()), "{a} vs {b}");
            }
        }
    }

    #[test]
    fn fast_tanh_is_within_its_documented_tolerance() {
        let mut worst = 0.0f64;
        let mut x = -12.0f32;
        while x < 12.0 {
            let want = f64::from(x).tanh();
            let got = f64::from(tanh(x));
            worst = worst.max((got - want).abs());
            assert!(
                (got - want).abs() <= 1.5e-7 * want.abs(),
                "tanh({x}) = {got} vs {want}"
            );
            x += if x.abs() < 1e-3 { 1e-7 } else { 1.7e-5 };
        }
        assert!(worst < 8e-8, "{worst}");
        assert!(tanh(f32::NAN).is_nan());
        assert_eq!(tanh(0.0).to_bits(), 0.0f32.to_bits());
        assert_eq!(tanh(-0.0).to_bits(), (-0.0f32).to_bits());
        assert_eq!(
            (tanh(11.0), tanh(-1e30), tanh(f32::INFINITY)),
            (1.0, -1.0, 1.0)
        );
    }

    #[test]
    fn adam_matches_a_hand_computed_first_step() {
        // First step of bias-corrected Adam moves by ~lr * sign(g).
        let mut adam = Adam::new(2, 1e-8);
        let mut p = vec![1.0f32, -1.0];
        adam.step(&mut p, &[0.5, -2.0], 0..2, 0.1);
        assert!(
            (p[0] - 0.9).abs() < 1e-6 && (p[1] + 0.9).abs() < 1e-6,
            "{p:?}"
        );
    }

    #[test]
    fn clipping_scales_to_the_max_norm() {
        let mut a = [3.0f32];
        let mut b = [4.0f32];
        let n = clip_global_norm(&mut [&mut a[..], &mut b[..]], 1.0);
        assert!((n - 5.0).abs() < 1e-9);
        assert!((a[0] - 0.6).abs() < 1e-5 && (b[0] - 0.8).abs() < 1e-5);
    }
}
