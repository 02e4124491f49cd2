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
//! Where the time goes (380-64-64-17 actor + 380-64-64-1 critic, minibatch 2048, one
//! thread, measured on this machine's 2-core EPYC, whose AVX2+FMA peak is ~47 GFLOP/s per
//! core): ~75% in gemm's kernels, which run at ~45 GFLOP/s on these shapes (near peak; the
//! orientation of the operands makes no difference, gemm normalises it); ~6.5% in `tanh`,
//! ~5% copying (gathering the minibatch's rows, mostly), ~4% in gemm's packing, the rest
//! in the loss, Adam and the shard sums. So what is left to win is outside the kernels:
//! [`FusedFirst`] runs the actor's and critic's first layers (three quarters of the flops)
//! as one gemm each way; the tanh backward and the bias gradient are one pass
//! (`derive_and_sum`); the first layer's input gradient is never computed.
//!
//! Working on the flat vector means the trained parameters *are* the guest's parameters:
//! no conversion between a training layout and the shipped one.

use std::ops::Range;

use patrol_runtime::{Activation, Head, Layout};
use rayon::prelude::*;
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
    /// Where each part is in the flat vector: mlp-core's segments (the one definition of the
    /// parameter order), with what the trainer needs besides.
    pub fn new(layout: &Layout) -> Self {
        let seg = layout.to_core().segments();
        let gaussian = matches!(layout.head, Head::Gaussian { .. });
        let layers = layout
            .layers
            .iter()
            .zip(&seg.layers)
            .map(|(l, s)| LayerAt {
                inputs: l.inputs as usize,
                outputs: l.outputs as usize,
                activation: l.activation,
                weights: s.weights.clone(),
                bias: s.bias.clone(),
            })
            .collect();
        NetLayout {
            obs_size: layout.obs_size as usize,
            norm: layout
                .obs_normalization
                .then(|| (seg.obs_mean.clone(), seg.obs_std.clone())),
            obs_clip: layout.obs_clip,
            layers,
            bias: layout.layers.is_empty().then(|| seg.bias.clone()),
            log_std: gaussian.then(|| seg.log_std.clone()),
            out_size: layout.head_size(),
            categorical: !gaussian,
            // The normaliser comes first; everything after it is trained.
            trainable: seg.obs_std.end..seg.total,
            total: seg.total,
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
        self.forward_from(params, 0, x, self.obs_size, rows, ws)
    }

    /// Layers `from..` on `input` (`rows` rows of `layers[from].inputs`, row stride
    /// `input_rs`); the outputs of the last layer, kept in `ws`.
    fn forward_from<'w>(
        &self,
        params: &[f32],
        from: usize,
        input: &[f32],
        input_rs: usize,
        rows: usize,
        ws: &'w mut Workspace,
    ) -> &'w [f32] {
        ws.rows = rows;
        ws.acts.resize_with(self.layers.len(), Vec::new);
        for (li, l) in self.layers.iter().enumerate().skip(from) {
            let (before, rest) = ws.acts.split_at_mut(li);
            let (inp, rs): (&[f32], usize) = if li == from {
                (input, input_rs)
            } else {
                (&before[li - 1], l.inputs)
            };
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
                (inp, rs, 1),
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
        self.backward_from(params, 0, x, self.obs_size, ws, d_out, grad, true, None);
    }

    /// Backpropagates `d_out` through layers `from..` of the last forward kept in `ws`
    /// (`input`, row stride `input_rs`, is what layer `from` read): adds (`accumulate`) or
    /// writes the gradients of those layers' parameters into `grad`, and, with `d_input`
    /// (a buffer and its row stride), writes dLoss/d`input` there. Without it, layer
    /// `from`'s input gradient is never computed.
    #[allow(clippy::too_many_arguments)]
    fn backward_from(
        &self,
        params: &[f32],
        from: usize,
        input: &[f32],
        input_rs: usize,
        ws: &mut Workspace,
        d_out: &[f32],
        grad: &mut [f32],
        accumulate: bool,
        mut d_input: Option<(&mut [f32], usize)>,
    ) {
        let rows = ws.rows;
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
        for li in (from..n).rev() {
            let l = &self.layers[li];
            let (inp, rs): (&[f32], usize) = if li == from {
                (input, input_rs)
            } else {
                (&acts[li - 1], l.inputs)
            };
            derive_and_sum(
                l.activation,
                &acts[li],
                delta,
                &mut grad[l.bias.clone()],
                accumulate,
            );
            // dW[out x in] (+)= D^T[out x rows] . X[rows x in].
            mm(
                l.outputs,
                l.inputs,
                rows,
                &mut grad[l.weights.clone()],
                l.inputs,
                accumulate,
                (delta, 1, l.outputs),
                (inp, rs, 1),
            );
            // dX[rows x in] = D[rows x out] . W[out x in].
            let w = (&params[l.weights.clone()], l.inputs, 1);
            if li > from {
                delta2.resize(rows * l.inputs, 0.0);
                mm(
                    rows,
                    l.inputs,
                    l.outputs,
                    delta2,
                    l.inputs,
                    false,
                    (delta, l.outputs, 1),
                    w,
                );
                std::mem::swap(delta, delta2);
            } else if let Some((dx, dx_rs)) = d_input.as_mut() {
                mm(
                    rows,
                    l.inputs,
                    l.outputs,
                    dx,
                    *dx_rs,
                    false,
                    (delta, l.outputs, 1),
                    w,
                );
            }
        }
    }
}

/// The first layers of two networks that read the same input (PPO's actor and critic) run
/// as one: one gemm of both layers' outputs side by side forward (`rows x (a + b)`), one for
/// both weight gradients backward. A 380-64-64 actor and critic spend most of their flops in
/// these two layers; one gemm of width 128 reads and packs the input once instead of twice,
/// and gemm runs a 128-row weight gradient slightly faster than two of 64.
#[derive(Clone, Debug, Default)]
pub struct FusedFirst {
    /// Both first layers' weights stacked (`[a.outputs + b.outputs] x inputs`, row-major:
    /// the two layouts' own `[out x in]` blocks one after the other) and their biases.
    w: Vec<f32>,
    b: Vec<f32>,
    a_out: usize,
    inputs: usize,
    activation: Option<Activation>,
}

impl FusedFirst {
    /// Whether the first layers of `a` and `b` can be fused: both nets have a hidden layer
    /// (so neither first layer is an output layer) and their first layers read the same
    /// input through the same activation.
    pub fn applies(a: &NetLayout, b: &NetLayout) -> bool {
        a.layers.len() >= 2
            && b.layers.len() >= 2
            && a.obs_size == b.obs_size
            && a.layers[0].activation == b.layers[0].activation
    }

    /// Copies both first layers' current parameters in (once per minibatch: every shard
    /// reads the same copy).
    pub fn load(&mut self, a: &NetLayout, ap: &[f32], b: &NetLayout, bp: &[f32]) {
        assert!(Self::applies(a, b), "first layers cannot be fused");
        let (la, lb) = (&a.layers[0], &b.layers[0]);
        self.w.clear();
        self.w.extend_from_slice(&ap[la.weights.clone()]);
        self.w.extend_from_slice(&bp[lb.weights.clone()]);
        self.b.clear();
        self.b.extend_from_slice(&ap[la.bias.clone()]);
        self.b.extend_from_slice(&bp[lb.bias.clone()]);
        self.a_out = la.outputs;
        self.inputs = la.inputs;
        self.activation = Some(la.activation);
    }

    fn width(&self) -> usize {
        self.b.len()
    }

    /// Both nets' outputs for `rows` inputs `x` (`rows x inputs`), kept in `ws`.
    #[allow(clippy::too_many_arguments)]
    pub fn forward<'w>(
        &self,
        a: &NetLayout,
        ap: &[f32],
        b: &NetLayout,
        bp: &[f32],
        x: &[f32],
        rows: usize,
        ws: &'w mut PairWorkspace,
    ) -> (&'w [f32], &'w [f32]) {
        let (w, i) = (self.width(), self.inputs);
        assert_eq!(x.len(), rows * i, "input rows");
        let act = self.activation.expect("FusedFirst::load first");
        ws.h.resize(rows * w, 0.0);
        mm(rows, w, i, &mut ws.h, w, false, (x, i, 1), (&self.w, 1, i));
        bias_activate(act, &self.b, &mut ws.h);
        let ya = a.forward_from(ap, 1, &ws.h, w, rows, &mut ws.a);
        let yb = b.forward_from(bp, 1, &ws.h[self.a_out..], w, rows, &mut ws.b);
        (ya, yb)
    }

    /// Backpropagates `d_a` and `d_b` (dLoss/dOutputs of each net) through the last
    /// [`FusedFirst::forward`] and *writes* each net's parameter gradient into `grad_a` and
    /// `grad_b` (full flat lengths; entries of parameters outside the layers, such as a
    /// normaliser or a log-std, are left as they are).
    #[allow(clippy::too_many_arguments)]
    pub fn backward(
        &self,
        a: &NetLayout,
        ap: &[f32],
        b: &NetLayout,
        bp: &[f32],
        x: &[f32],
        ws: &mut PairWorkspace,
        d_a: &[f32],
        d_b: &[f32],
        grad_a: &mut [f32],
        grad_b: &mut [f32],
    ) {
        let (w, i) = (self.width(), self.inputs);
        let rows = ws.a.rows;
        assert_eq!(d_a.len(), rows * a.out_size);
        assert_eq!(d_b.len(), rows * b.out_size);
        assert!(grad_a.len() == a.total && grad_b.len() == b.total);
        let PairWorkspace {
            h,
            d,
            dw,
            db,
            a: wa,
            b: wb,
        } = ws;
        d.resize(rows * w, 0.0);
        let o = self.a_out;
        a.backward_from(ap, 1, h, w, wa, d_a, grad_a, false, Some((&mut d[..], w)));
        b.backward_from(
            bp,
            1,
            &h[o..],
            w,
            wb,
            d_b,
            grad_b,
            false,
            Some((&mut d[o..], w)),
        );
        let act = self.activation.expect("FusedFirst::load first");
        db.resize(w, 0.0);
        derive_and_sum(act, h, d, db, false);
        // dW[w x in] = D^T[w x rows] . X[rows x in]: both weight gradients, stacked.
        dw.resize(w * i, 0.0);
        mm(w, i, rows, dw, i, false, (d, 1, w), (x, i, 1));
        let (la, lb) = (&a.layers[0], &b.layers[0]);
        grad_a[la.weights.clone()].copy_from_slice(&dw[..o * i]);
        grad_b[lb.weights.clone()].copy_from_slice(&dw[o * i..]);
        grad_a[la.bias.clone()].copy_from_slice(&db[..o]);
        grad_b[lb.bias.clone()].copy_from_slice(&db[o..]);
    }
}

/// Buffers of one [`FusedFirst`] forward/backward pass, reused across minibatches.
#[derive(Clone, Debug, Default)]
pub struct PairWorkspace {
    /// The fused first layer's outputs and dLoss/d(pre-activation), `rows x width`.
    h: Vec<f32>,
    d: Vec<f32>,
    dw: Vec<f32>,
    db: Vec<f32>,
    a: Workspace,
    b: Workspace,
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
/// the same order, so both builds give the same bits). `tanh` has its own AVX2+FMA build,
/// [`tanh_with`] with fused multiply-adds (~1.2x faster than the AVX2 build), four vectors
/// at a time ([`tanh_x86`], ~1.3x faster again); its last bit can differ from the portable
/// build's (each is deterministic; both meet [`tanh`]'s accuracy).
fn bias_activate(a: Activation, b: &[f32], y: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        if a == Activation::Tanh && std::arch::is_x86_feature_detected!("fma") {
            // SAFETY: the CPU has AVX2 and FMA (checked just above).
            unsafe { bias_tanh_fma(b, y) };
            return;
        }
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

/// `tanh(y + b)` row by row with AVX2 and FMA: four vectors of eight at a time through
/// [`tanh_x86`], then one vector, then the scalar [`tanh_with`] for a tail (all three do the
/// same operations, so the same bits).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn bias_tanh_fma(b: &[f32], y: &mut [f32]) {
    use std::arch::x86_64::{_mm256_add_ps, _mm256_loadu_ps, _mm256_setzero_ps, _mm256_storeu_ps};
    /// `tanh(row + b)` on `N` vectors: `row` and `b` hold `8 * N` floats.
    #[target_feature(enable = "avx2,fma")]
    fn block<const N: usize>(row: &mut [f32], b: &[f32]) {
        assert!(row.len() == 8 * N && b.len() == 8 * N);
        let mut x = [_mm256_setzero_ps(); N];
        for (i, x) in x.iter_mut().enumerate() {
            // SAFETY: `8 * i + 8 <= 8 * N`, the length of both slices (asserted above).
            *x = unsafe {
                _mm256_add_ps(
                    _mm256_loadu_ps(row.as_ptr().add(8 * i)),
                    _mm256_loadu_ps(b.as_ptr().add(8 * i)),
                )
            };
        }
        let t = tanh_x86(x);
        for (i, t) in t.iter().enumerate() {
            // SAFETY: as above.
            unsafe { _mm256_storeu_ps(row.as_mut_ptr().add(8 * i), *t) };
        }
    }
    y.chunks_exact_mut(b.len()).for_each(|row| {
        let mut row = &mut row[..];
        let mut b = b;
        while row.len() >= 32 {
            let (head, rest) = row.split_at_mut(32);
            block::<4>(head, &b[..32]);
            (row, b) = (rest, &b[32..]);
        }
        while row.len() >= 8 {
            let (head, rest) = row.split_at_mut(8);
            block::<1>(head, &b[..8]);
            (row, b) = (rest, &b[8..]);
        }
        row.iter_mut()
            .zip(b)
            .for_each(|(v, bb)| *v = tanh_with::<true>(*v + bb));
    });
}

/// [`tanh_with`]`::<true>` on `N` vectors of eight, step by step across the vectors: Zen 1's
/// small floating-point scheduler ran one vector's long dependency chain (~35 operations)
/// with little overlap, and four interleaved chains ran ~1.3x faster (measured). The same
/// operations in the same order as the scalar code, so the same bits; a NaN stays a NaN
/// (its payload is not kept).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn tanh_x86<const N: usize>(x: [std::arch::x86_64::__m256; N]) -> [std::arch::x86_64::__m256; N] {
    use std::arch::x86_64::*;
    let c = _mm256_set1_ps;
    let abs_mask = _mm256_castsi256_ps(_mm256_set1_epi32(0x7fff_ffff));
    let neg = |v: __m256| _mm256_xor_ps(v, c(-0.0));
    // a = min(|x|, 10), with `min`'s operands so ordered that a NaN goes through.
    let a = x.map(|x| _mm256_min_ps(c(10.0), _mm256_and_ps(x, abs_mask)));
    let z = a.map(|a| _mm256_mul_ps(a, a));
    // The odd polynomial of |x| < 0.625.
    let mut p = z.map(|z| _mm256_fmadd_ps(c(-5.704_988_7e-3), z, c(2.063_909e-2)));
    for coef in [-5.373_971_6e-2, 1.333_144_2e-1, -3.333_328e-1] {
        for (p, z) in p.iter_mut().zip(&z) {
            *p = _mm256_fmadd_ps(*p, *z, c(coef));
        }
    }
    let mut small = p;
    for ((s, z), a) in small.iter_mut().zip(&z).zip(&a) {
        *s = _mm256_fmadd_ps(_mm256_mul_ps(*s, *z), *a, *a);
    }
    // exp(2a) as in `exp_small`, then 1 - 2 / (exp(2a) + 1).
    let x2 = a.map(|a| _mm256_add_ps(a, a));
    let k = x2.map(|x| _mm256_fmadd_ps(x, c(std::f32::consts::LOG2_E), c(12_582_912.0)));
    let n = k.map(|k| _mm256_sub_ps(k, c(12_582_912.0)));
    let mut r = x2;
    for ((r, n), x) in r.iter_mut().zip(&n).zip(&x2) {
        *r = _mm256_fmadd_ps(neg(*n), c(0.693_359_4), *x);
    }
    for (r, n) in r.iter_mut().zip(&n) {
        *r = _mm256_fmadd_ps(neg(*n), c(-2.121_944_4e-4), *r);
    }
    let mut q = r.map(|r| _mm256_fmadd_ps(c(1.987_569_1e-4), r, c(1.398_199_9e-3)));
    for coef in [8.333_452e-3, 4.166_579_6e-2, 1.666_666_5e-1, 0.5] {
        for (q, r) in q.iter_mut().zip(&r) {
            *q = _mm256_fmadd_ps(*q, *r, c(coef));
        }
    }
    let mut out = q;
    for (i, o) in out.iter_mut().enumerate() {
        let e = _mm256_add_ps(_mm256_fmadd_ps(*o, _mm256_mul_ps(r[i], r[i]), r[i]), c(1.0));
        let bits = _mm256_add_epi32(_mm256_castps_si256(k[i]), _mm256_set1_epi32(127));
        let e = _mm256_mul_ps(e, _mm256_castsi256_ps(_mm256_slli_epi32::<23>(bits)));
        let large = _mm256_sub_ps(c(1.0), _mm256_div_ps(c(2.0), _mm256_add_ps(e, c(1.0))));
        let is_small = _mm256_cmp_ps::<_CMP_LT_OQ>(a[i], c(0.625));
        let t = _mm256_blendv_ps(large, small[i], is_small);
        // copysign(t, x)
        *o = _mm256_or_ps(_mm256_and_ps(t, abs_mask), _mm256_andnot_ps(abs_mask, x[i]));
    }
    out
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
    tanh_with::<false>(v)
}

/// `a * b + c`, fused (one rounding) when `FUSED`: only inside code built with FMA, where it
/// is one instruction (elsewhere `mul_add` is a slow library call).
#[inline(always)]
fn mul_add<const FUSED: bool>(a: f32, b: f32, c: f32) -> f32 {
    if FUSED { a.mul_add(b, c) } else { a * b + c }
}

/// [`tanh`], its multiply-adds fused when `FUSED` (the same accuracy, tested).
#[inline(always)]
fn tanh_with<const FUSED: bool>(v: f32) -> f32 {
    let fma = mul_add::<FUSED>;
    let a = v.abs().min(10.0);
    let z = a * a;
    let p = fma(-5.704_988_7e-3, z, 2.063_909e-2);
    let p = fma(p, z, -5.373_971_6e-2);
    let p = fma(p, z, 1.333_144_2e-1);
    let p = fma(p, z, -3.333_328e-1);
    let small = fma(p * z, a, a);
    let large = 1.0 - 2.0 / (exp_small::<FUSED>(2.0 * a) + 1.0);
    let t = if a < 0.625 { small } else { large };
    // `min` dropped a NaN: give it back (a diverging update must stay visible).
    if v.is_nan() { v } else { t.copysign(v) }
}

/// `exp(x)` for `x` in [0, 20] (Cephes `expf`'s polynomial, ~1 ulp).
#[inline(always)]
fn exp_small<const FUSED: bool>(x: f32) -> f32 {
    let fma = mul_add::<FUSED>;
    // k = round(x log2 e) + 1.5 * 2^23: its low mantissa bits hold the integer.
    let k = fma(x, std::f32::consts::LOG2_E, 12_582_912.0);
    let n = k - 12_582_912.0;
    let r = fma(-n, 0.693_359_4, x);
    let r = fma(-n, -2.121_944_4e-4, r);
    let p = fma(1.987_569_1e-4, r, 1.398_199_9e-3);
    let p = fma(p, r, 8.333_452e-3);
    let p = fma(p, r, 4.166_579_6e-2);
    let p = fma(p, r, 1.666_666_5e-1);
    let p = fma(p, r, 0.5);
    let e = fma(p, r * r, r) + 1.0;
    // 2^n: the exponent field is n + 127; the 1.5 * 2^23 offset shifts out of the word.
    e * f32::from_bits(k.to_bits().wrapping_add(127) << 23)
}

/// `delta *= act'(pre)` (written in terms of the activation's output `y`), and the bias
/// gradient: the column sums of the result added (`accumulate`) or written into `gb`. One
/// pass, vectorised like [`bias_activate`] (the same operations in the same order on both
/// builds).
fn derive_and_sum(a: Activation, y: &[f32], delta: &mut [f32], gb: &mut [f32], accumulate: bool) {
    if !accumulate {
        gb.iter_mut().for_each(|g| *g = 0.0);
    }
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2 (checked just above).
        unsafe { derive_and_sum_avx2(a, y, delta, gb) };
        return;
    }
    derive_and_sum_generic(a, y, delta, gb);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn derive_and_sum_avx2(a: Activation, y: &[f32], delta: &mut [f32], gb: &mut [f32]) {
    derive_and_sum_generic(a, y, delta, gb);
}

#[inline(always)]
fn derive_and_sum_generic(a: Activation, y: &[f32], delta: &mut [f32], gb: &mut [f32]) {
    let n = gb.len();
    let rows = delta.chunks_exact_mut(n).zip(y.chunks_exact(n));
    match a {
        Activation::Identity => rows.for_each(|(d, _)| {
            gb.iter_mut().zip(d.iter()).for_each(|(g, d)| *g += d);
        }),
        Activation::Tanh => rows.for_each(|(d, y)| {
            gb.iter_mut()
                .zip(d.iter_mut().zip(y))
                .for_each(|(g, (d, y))| {
                    *d *= 1.0 - y * y;
                    *g += *d;
                });
        }),
        Activation::Relu => rows.for_each(|(d, y)| {
            gb.iter_mut()
                .zip(d.iter_mut().zip(y))
                .for_each(|(g, (d, y))| {
                    if *y <= 0.0 {
                        *d = 0.0
                    }
                    *g += *d;
                });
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

    /// One step over `params[range]` with `grad[range]` (full-length vectors), in parallel
    /// over chunks if `parallel` (the same bits either way).
    pub fn step(
        &mut self,
        params: &mut [f32],
        grad: &[f32],
        range: Range<usize>,
        lr: f64,
        parallel: bool,
    ) {
        self.step += 1;
        let t = self.step as i32;
        let step_size = (lr / (1.0 - self.beta1.powi(t))) as f32;
        let bc2_sqrt = (1.0 - self.beta2.powi(t)).sqrt() as f32;
        let k = AdamStep {
            b1: self.beta1 as f32,
            b2: self.beta2 as f32,
            eps: self.eps as f32,
            step_size,
            bc2_sqrt,
        };
        // In parallel over fixed chunks (each element's arithmetic is the same whatever the
        // split): on two threads a serial Adam was a visible share of a 512-row minibatch.
        // Not for small minibatches, whose gradient is one thread's: there the parallel step
        // woke the pool's sleeping threads for a few microseconds of work, 320 times an
        // update, and they spun on the cores the update needed.
        const CHUNK: usize = 8192;
        let (m, v) = (&mut self.m[range.clone()], &mut self.v[range.clone()]);
        let (p, g) = (&mut params[range.clone()], &grad[range]);
        if !parallel {
            adam_chunk(p, g, m, v, k);
            return;
        }
        p.par_chunks_mut(CHUNK)
            .zip(g.par_chunks(CHUNK))
            .zip(m.par_chunks_mut(CHUNK).zip(v.par_chunks_mut(CHUNK)))
            .for_each(|((p, g), (m, v))| adam_chunk(p, g, m, v, k));
    }
}

/// The scalars of one Adam step: the moments' decay rates, epsilon, the bias-corrected step
/// size and `sqrt(1 - beta2^t)`.
#[derive(Clone, Copy)]
struct AdamStep {
    b1: f32,
    b2: f32,
    eps: f32,
    step_size: f32,
    bc2_sqrt: f32,
}

fn adam_chunk(p: &mut [f32], g: &[f32], m: &mut [f32], v: &mut [f32], k: AdamStep) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2 (checked just above).
        unsafe { adam_chunk_avx2(p, g, m, v, k) };
        return;
    }
    adam_chunk_generic(p, g, m, v, k);
}

/// The same code built for AVX2 (no FMA: the same operations, so the same bits).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn adam_chunk_avx2(p: &mut [f32], g: &[f32], m: &mut [f32], v: &mut [f32], k: AdamStep) {
    adam_chunk_generic(p, g, m, v, k);
}

#[inline(always)]
fn adam_chunk_generic(p: &mut [f32], g: &[f32], m: &mut [f32], v: &mut [f32], k: AdamStep) {
    let AdamStep {
        b1,
        b2,
        eps,
        step_size,
        bc2_sqrt,
    } = k;
    // Zipped slices (no bounds checks), so the loop vectorises; same arithmetic per element.
    for (((p, &g), m), v) in p.iter_mut().zip(g).zip(m.iter_mut()).zip(v.iter_mut()) {
        *m = b1 * *m + (1.0 - b1) * g;
        *v = b2 * *v + (1.0 - b2) * g * g;
        *p -= step_size * *m / (v.sqrt() / bc2_sqrt + eps);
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
    fn every_tanh_build_is_within_the_documented_tolerance() {
        // What the layers run (on x86-64 with FMA: the fused build), over the same grid.
        let mut xs = Vec::new();
        let mut x = -12.0f32;
        while x < 12.0 {
            xs.push(x);
            x += if x.abs() < 1e-3 { 1e-7 } else { 1.7e-5 };
        }
        xs.extend([
            f32::NAN,
            0.0,
            -0.0,
            11.0,
            -1e30,
            f32::INFINITY,
            0.625,
            -0.625,
        ]);
        xs.resize(xs.len().div_ceil(64) * 64, 0.5);
        let mut y = xs.clone();
        // A bias of -0 leaves every input as it is (+0 would turn -0 into +0).
        bias_activate(Activation::Tanh, &[-0.0; 64], &mut y);
        let mut worst = 0.0f64;
        for (&x, &t) in xs.iter().zip(&y) {
            if x.is_nan() {
                assert!(t.is_nan());
                continue;
            }
            let (want, got) = (f64::from(x).tanh(), f64::from(t));
            worst = worst.max((got - want).abs());
            assert!(
                (got - want).abs() <= 1.5e-7 * want.abs(),
                "tanh({x}) = {got} vs {want}"
            );
            if x == 0.0 || x.abs() >= 10.0 {
                assert_eq!(t, want as f32, "tanh({x})");
                assert_eq!(t.is_sign_negative(), x.is_sign_negative(), "tanh({x})");
            }
        }
        assert!(worst < 8e-8, "{worst}");
    }

    #[test]
    fn the_vector_tanh_gives_the_scalar_codes_bits() {
        // Rows of 45 take every path of the AVX2 build: four vectors, one vector, a tail.
        let width = 45;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let b: Vec<f32> = (0..width).map(|_| rng.random_range(-0.5..0.5)).collect();
        let mut x: Vec<f32> = (0..width * 400)
            .map(|i| match i % 9 {
                0 => rng.random_range(-0.7..0.7),
                1 => rng.random_range(-12.0..12.0),
                _ => rng.random_range(-3.0..3.0),
            })
            .collect();
        x[3] = f32::INFINITY;
        x[50] = f32::NEG_INFINITY;
        x[100] = -b[100 % width];
        x[7] = f32::NAN;
        let mut y = x.clone();
        bias_activate(Activation::Tanh, &b, &mut y);
        for (i, (&x, &t)) in x.iter().zip(&y).enumerate() {
            let v = x + b[i % width];
            // The FMA build where the CPU has it (the scalar code with fused multiply-adds).
            #[cfg(target_arch = "x86_64")]
            let want = if std::arch::is_x86_feature_detected!("fma") {
                tanh_with::<true>(v)
            } else {
                tanh(v)
            };
            #[cfg(not(target_arch = "x86_64"))]
            let want = tanh(v);
            if v.is_nan() {
                assert!(t.is_nan(), "tanh(NaN) = {t}");
            } else {
                assert_eq!(t.to_bits(), want.to_bits(), "tanh({v}) = {t} vs {want}");
            }
        }
    }

    #[test]
    fn adam_matches_a_hand_computed_first_step() {
        // First step of bias-corrected Adam moves by ~lr * sign(g).
        let mut adam = Adam::new(2, 1e-8);
        let mut p = vec![1.0f32, -1.0];
        adam.step(&mut p, &[0.5, -2.0], 0..2, 0.1, false);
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
