//! The multilayer perceptron of patrol's trainable guests.
//!
//! One implementation, used twice: inside the `patrol_mlp` guest (wasm32, simd128) and by the
//! host natively as the reference forward pass. Both run this exact code, so they agree bit for
//! bit: every float operation is written out in a fixed order (Rust never reassociates or
//! contracts float arithmetic), and the only transcendental is [`tanhf`]: computed exactly as
//! `libm::tanhf` (a port of its code, bit for bit the same for every `f32`; tested), inlined so
//! the sandbox runs it without a call.
//!
//! The types mirror the `trainable` interface of `wit/policy.wit`.
//!
//! # The flat parameter vector
//!
//! In this order (see [`Layout::segments`] for the index ranges):
//! 1. if `obs_normalization`: the normaliser `mean` (`obs_size` values), then its `std`
//!    (`obs_size` values, each `> 0`);
//! 2. for each layer: `W` row by row (`outputs * inputs` values, `W[o][i]` at `o * inputs + i`),
//!    then `b` (`outputs` values);
//!    **with zero layers**, in place of the layers: the output bias (`output_size` values: the
//!    `n` logits of a categorical head, or the mean of a gaussian head). The network is then the
//!    bias alone and ignores its observation: the paper's "direct" policy of one-shot toy games;
//! 3. for a gaussian head: the state-independent `log_std` (action dimension values).
//!
//! For example a Euclidean player with a gaussian head over a 1-D box and no layers has the two
//! parameters `[mean, log_std]`; a categorical(2) player with no layers has `[logit0, logit1]`.
//!
//! # The forward pass
//!
//! `o'[i] = clamp((o[i] - mean[i]) / std[i], -obs_clip, obs_clip)` if normalising, then for each
//! layer `y = act(W x + b)`. Each row's dot product is accumulated in [`LANES`] independent lanes
//! (lane `l` sums the products of inputs `l, l + 8, l + 16, ...` of the whole multiples of 8), the
//! lanes are summed in the fixed tree order of [`hsum`], then the remaining `inputs % 8` products
//! are added one by one in order, then the bias. See [`dot`].
#![no_std]

extern crate alloc;
#[cfg(test)]
extern crate std;

use alloc::format;
use alloc::string::String;
use alloc::vec;
use alloc::vec::Vec;
use core::ops::Range;

mod tanh;
#[cfg(target_arch = "x86_64")]
pub use tanh::tanh_all_avx2;
pub use tanh::{tanh_all, tanhf};

/// The number of independent accumulators of a dot product.
pub const LANES: usize = 8;

/// The largest parameter vector [`Layout::validate`] accepts (256 MiB of `f32`).
pub const MAX_PARAMS: usize = 1 << 26;

/// The nonlinearity after a layer.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Activation {
    /// `y = x`.
    Identity,
    /// `y = tanh(x)`, computed exactly as `libm::tanhf`, inlined ([`tanhf`]).
    Tanh,
    /// `y = x` if `x > 0`, else `+0.0` (also for `-0.0` and NaN).
    Relu,
}

impl Activation {
    /// Applies the activation to one value.
    #[inline]
    pub fn apply(self, x: f32) -> f32 {
        match self {
            Activation::Identity => x,
            Activation::Tanh => tanhf(x),
            Activation::Relu => {
                if x > 0.0 {
                    x
                } else {
                    0.0
                }
            }
        }
    }

    /// Applies the activation in place.
    #[inline]
    pub fn apply_all(self, xs: &mut [f32]) {
        match self {
            Activation::Identity => {}
            Activation::Tanh => tanh_all(xs),
            Activation::Relu => xs.iter_mut().for_each(|x| *x = self.apply(*x)),
        }
    }
}

/// One fully connected layer: `y = act(W x + b)`, `W` of shape `outputs x inputs`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Layer {
    pub inputs: u32,
    pub outputs: u32,
    pub activation: Activation,
}

impl Layer {
    pub fn new(inputs: u32, outputs: u32, activation: Activation) -> Self {
        Layer {
            inputs,
            outputs,
            activation,
        }
    }
}

/// What the network's last layer means.
#[derive(Clone, Debug, PartialEq)]
pub enum Head {
    /// `n` logits over discrete actions.
    Categorical(u32),
    /// The mean of a diagonal Gaussian with a learned, state-independent log-std, over the box
    /// `low[i] <= a[i] <= high[i]`.
    Gaussian { low: Vec<f32>, high: Vec<f32> },
}

impl Head {
    /// The number of network outputs: `n` for a categorical head, the box dimension for a
    /// gaussian head.
    pub fn output_size(&self) -> usize {
        match self {
            Head::Categorical(n) => *n as usize,
            Head::Gaussian { low, .. } => low.len(),
        }
    }
}

/// Enough to rebuild the network exactly (the WIT `layout`).
#[derive(Clone, Debug, PartialEq)]
pub struct Layout {
    pub obs_size: u32,
    pub layers: Vec<Layer>,
    pub head: Head,
    pub obs_normalization: bool,
    /// The clip of normalised observations; used only with `obs_normalization`, then `> 0`
    /// (`f32::INFINITY` means no clipping).
    pub obs_clip: f32,
}

/// The index ranges of each part of the flat parameter vector (empty ranges for absent parts).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Segments {
    /// The normaliser mean (`obs_size` values) if normalising.
    pub obs_mean: Range<usize>,
    /// The normaliser std (`obs_size` values) if normalising.
    pub obs_std: Range<usize>,
    /// Per layer: `W` (row-major, `outputs * inputs`) and `b` (`outputs`).
    pub layers: Vec<LayerSegments>,
    /// With zero layers only: the output bias (`output_size` values); empty otherwise.
    pub bias: Range<usize>,
    /// The gaussian head's log-std (action dimension values); empty for a categorical head.
    pub log_std: Range<usize>,
    /// The length of the whole vector.
    pub total: usize,
}

/// Where one layer's parameters are.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct LayerSegments {
    pub weights: Range<usize>,
    pub bias: Range<usize>,
}

impl Layout {
    /// A network of no layers: its output is a learned bias (the "direct" policy of toy games).
    pub fn bias_only(obs_size: u32, head: Head) -> Self {
        Layout {
            obs_size,
            layers: Vec::new(),
            head,
            obs_normalization: false,
            obs_clip: 10.0,
        }
    }

    /// An MLP `obs_size -> hidden[0] -> ... -> output_size`, with `activation` after every
    /// hidden layer and identity after the last; no normalisation.
    pub fn mlp(obs_size: u32, hidden: &[u32], activation: Activation, head: Head) -> Self {
        let mut layers = Vec::with_capacity(hidden.len() + 1);
        let mut inputs = obs_size;
        for &h in hidden {
            layers.push(Layer::new(inputs, h, activation));
            inputs = h;
        }
        let outputs = u32::try_from(head.output_size()).unwrap_or(u32::MAX);
        layers.push(Layer::new(inputs, outputs, Activation::Identity));
        Layout {
            obs_size,
            layers,
            head,
            obs_normalization: false,
            obs_clip: 10.0,
        }
    }

    /// The number of network outputs: the `n` logits of a categorical head, or the action
    /// dimension (the mean's length) of a gaussian head.
    pub fn output_size(&self) -> usize {
        self.head.output_size()
    }

    /// The action dimension of a gaussian head (the length of its mean and log-std); for a
    /// categorical head, its `n`. The same as [`Layout::output_size`].
    pub fn action_dim(&self) -> usize {
        self.head.output_size()
    }

    /// The length of the log-std part: the action dimension for a gaussian head, else 0.
    pub fn log_std_len(&self) -> usize {
        match self.head {
            Head::Categorical(_) => 0,
            Head::Gaussian { .. } => self.head.output_size(),
        }
    }

    /// The widest vector the forward pass holds (observation or any layer's output).
    pub fn max_width(&self) -> usize {
        self.layers
            .iter()
            .map(|l| l.outputs as usize)
            .fold(self.obs_size as usize, usize::max)
    }

    /// Checks that the layout describes a network this crate can run. The messages say what is
    /// wrong, e.g. `layer 1 has 32 inputs but layer 0 has 64 outputs`.
    pub fn validate(&self) -> Result<(), String> {
        match &self.head {
            Head::Categorical(0) => return Err("the categorical head has 0 actions".into()),
            Head::Categorical(_) => {}
            Head::Gaussian { low, high } => {
                if low.is_empty() {
                    return Err("the gaussian head's box has dimension 0".into());
                }
                if low.len() != high.len() {
                    return Err(format!(
                        "the gaussian head's bounds differ in length: {} low, {} high",
                        low.len(),
                        high.len()
                    ));
                }
                for (i, (&lo, &hi)) in low.iter().zip(high).enumerate() {
                    if !lo.is_finite() || !hi.is_finite() {
                        return Err(format!(
                            "the gaussian head's bounds of dimension {i} are not finite: \
                             [{lo}, {hi}]"
                        ));
                    }
                    if lo > hi {
                        return Err(format!(
                            "the gaussian head's bounds of dimension {i} are reversed: \
                             low {lo} > high {hi}"
                        ));
                    }
                }
            }
        }
        if self.obs_normalization && (self.obs_clip.is_nan() || self.obs_clip <= 0.0) {
            return Err(format!(
                "obs-clip must be > 0 with observation normalisation, got {}",
                self.obs_clip
            ));
        }
        let mut width = self.obs_size;
        for (i, layer) in self.layers.iter().enumerate() {
            if layer.inputs == 0 || layer.outputs == 0 {
                return Err(format!(
                    "layer {i} has {} inputs and {} outputs; both must be > 0 \
                     (for a bias-only network use zero layers)",
                    layer.inputs, layer.outputs
                ));
            }
            if layer.inputs != width {
                return Err(if i == 0 {
                    format!(
                        "layer 0 has {} inputs but the observation has {width} values",
                        layer.inputs
                    )
                } else {
                    format!(
                        "layer {i} has {} inputs but layer {} has {width} outputs",
                        layer.inputs,
                        i - 1
                    )
                });
            }
            width = layer.outputs;
        }
        let out = self.output_size();
        if let Some(last) = self.layers.last()
            && last.outputs as usize != out
        {
            let what = match self.head {
                Head::Categorical(n) => format!("the categorical head's {n} actions"),
                Head::Gaussian { .. } => format!("the gaussian head's action dimension {out}"),
            };
            return Err(format!(
                "the last layer ({}) has {} outputs but {what} need {out}",
                self.layers.len() - 1,
                last.outputs
            ));
        }
        match self.param_count_checked() {
            Some(n) if n <= MAX_PARAMS => Ok(()),
            _ => Err(format!(
                "the network has more than {MAX_PARAMS} parameters, the most supported"
            )),
        }
    }

    fn param_count_checked(&self) -> Option<usize> {
        let mut n: u64 = 0;
        if self.obs_normalization {
            n = n.checked_add(2 * u64::from(self.obs_size))?;
        }
        if self.layers.is_empty() {
            n = n.checked_add(self.output_size() as u64)?;
        }
        for l in &self.layers {
            let w = u64::from(l.outputs).checked_mul(u64::from(l.inputs))?;
            n = n.checked_add(w)?.checked_add(u64::from(l.outputs))?;
        }
        n = n.checked_add(self.log_std_len() as u64)?;
        usize::try_from(n).ok()
    }

    /// The length of the flat parameter vector (saturating at `usize::MAX` for a layout too big
    /// to [`validate`](Layout::validate)).
    pub fn param_count(&self) -> usize {
        self.param_count_checked().unwrap_or(usize::MAX)
    }

    /// Where each part of the flat parameter vector is. Meaningful for a valid layout.
    pub fn segments(&self) -> Segments {
        let obs = self.obs_size as usize;
        let mut at = 0;
        let mut take = |n: usize| {
            let r = at..at + n;
            at += n;
            r
        };
        let (obs_mean, obs_std) = if self.obs_normalization {
            (take(obs), take(obs))
        } else {
            (0..0, 0..0)
        };
        let bias = if self.layers.is_empty() {
            take(self.output_size())
        } else {
            0..0
        };
        let layers = self
            .layers
            .iter()
            .map(|l| {
                let (i, o) = (l.inputs as usize, l.outputs as usize);
                LayerSegments {
                    weights: take(o * i),
                    bias: take(o),
                }
            })
            .collect();
        let log_std = take(self.log_std_len());
        Segments {
            obs_mean,
            obs_std,
            layers,
            bias,
            log_std,
            total: at,
        }
    }

    /// The parameters a freshly configured network starts with: zeros, except the normaliser's
    /// `std`, which is 1 (a std of 0 would divide by zero; with it the normaliser starts as
    /// the identity, and the vector passes [`Layout::check_params`]).
    pub fn initial_params(&self) -> Vec<f32> {
        let seg = self.segments();
        let mut p = vec![0.0; seg.total];
        p[seg.obs_std].fill(1.0);
        p
    }

    /// Checks a flat parameter vector against this layout: its length, that every value is
    /// finite, and that the normaliser's `std` values are `> 0`.
    pub fn check_params(&self, params: &[f32]) -> Result<(), String> {
        let seg = self.segments();
        if params.len() != seg.total {
            return Err(format!(
                "expected {} parameters, got {}",
                seg.total,
                params.len()
            ));
        }
        if let Some(i) = params.iter().position(|p| !p.is_finite()) {
            return Err(format!("parameter {i} is not finite: {}", params[i]));
        }
        if let Some(j) = params[seg.obs_std.clone()].iter().position(|&s| s <= 0.0) {
            return Err(format!(
                "parameter {} (the normaliser std of observation {j}) must be > 0, got {}",
                seg.obs_std.start + j,
                params[seg.obs_std.start + j]
            ));
        }
        Ok(())
    }
}

/// The sum of 8 lanes in a fixed tree order: `((a0 + a4) + (a2 + a6)) + ((a1 + a5) + (a3 + a7))`.
#[inline(always)]
pub fn hsum(a: [f32; LANES]) -> f32 {
    hsum4([a[0] + a[4], a[1] + a[5], a[2] + a[6], a[3] + a[7]])
}

#[inline(always)]
fn hsum4(h: [f32; 4]) -> f32 {
    (h[0] + h[2]) + (h[1] + h[3])
}

/// Four `f32` lanes, with plain IEEE lane-wise `+` and `*` (no fused multiply-add): simd128 on
/// wasm32, SSE on x86_64, NEON on aarch64, scalar elsewhere. Every version computes the same
/// bits; the intrinsics only make sure the compiler vectorises lane-wise.
mod v4 {
    #[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
    mod imp {
        use core::arch::wasm32 as arch;
        pub type V = arch::v128;
        #[inline(always)]
        pub fn zero() -> V {
            arch::f32x4_splat(0.0)
        }
        #[inline(always)]
        pub fn add(a: V, b: V) -> V {
            arch::f32x4_add(a, b)
        }
        #[inline(always)]
        pub fn mul(a: V, b: V) -> V {
            arch::f32x4_mul(a, b)
        }
    }

    #[cfg(all(target_arch = "x86_64", target_feature = "sse"))]
    mod imp {
        use core::arch::x86_64 as arch;
        pub type V = arch::__m128;
        #[inline(always)]
        pub fn zero() -> V {
            // SAFETY: the target feature is enabled at compile time (the `cfg` above).
            unsafe { arch::_mm_setzero_ps() }
        }
        #[inline(always)]
        pub fn add(a: V, b: V) -> V {
            // SAFETY: the target feature is enabled at compile time (the `cfg` above).
            unsafe { arch::_mm_add_ps(a, b) }
        }
        #[inline(always)]
        pub fn mul(a: V, b: V) -> V {
            // SAFETY: the target feature is enabled at compile time (the `cfg` above).
            unsafe { arch::_mm_mul_ps(a, b) }
        }
    }

    #[cfg(all(target_arch = "aarch64", target_feature = "neon"))]
    mod imp {
        use core::arch::aarch64 as arch;
        pub type V = arch::float32x4_t;
        #[inline(always)]
        pub fn zero() -> V {
            // SAFETY: the target feature is enabled at compile time (the `cfg` above).
            unsafe { arch::vdupq_n_f32(0.0) }
        }
        #[inline(always)]
        pub fn add(a: V, b: V) -> V {
            // SAFETY: the target feature is enabled at compile time (the `cfg` above).
            unsafe { arch::vaddq_f32(a, b) }
        }
        #[inline(always)]
        pub fn mul(a: V, b: V) -> V {
            // SAFETY: the target feature is enabled at compile time (the `cfg` above).
            unsafe { arch::vmulq_f32(a, b) }
        }
    }

    #[cfg(not(any(
        all(target_arch = "wasm32", target_feature = "simd128"),
        all(target_arch = "x86_64", target_feature = "sse"),
        all(target_arch = "aarch64", target_feature = "neon"),
    )))]
    mod imp {
        pub type V = [f32; 4];
        #[inline(always)]
        pub fn zero() -> V {
            [0.0; 4]
        }
        #[inline(always)]
        pub fn add(a: V, b: V) -> V {
            [a[0] + b[0], a[1] + b[1], a[2] + b[2], a[3] + b[3]]
        }
        #[inline(always)]
        pub fn mul(a: V, b: V) -> V {
            [a[0] * b[0], a[1] * b[1], a[2] * b[2], a[3] * b[3]]
        }
    }

    pub use imp::{V, add, mul, zero};

    /// Loads 4 values (any alignment).
    #[inline(always)]
    pub fn load(c: &[f32; 4]) -> V {
        // SAFETY: every `V` is 16 bytes of 4 `f32` lanes in memory order, valid for any bits;
        // `read_unaligned` needs no alignment.
        unsafe { core::ptr::read_unaligned(c.as_ptr().cast::<V>()) }
    }

    #[inline(always)]
    pub fn to_array(v: V) -> [f32; 4] {
        // SAFETY: as in `load`.
        unsafe { core::mem::transmute::<V, [f32; 4]>(v) }
    }
}

#[inline(always)]
fn tail_dot(mut s: f32, w: &[f32], x: &[f32]) -> f32 {
    for (w, x) in w.iter().zip(x) {
        s += w * x;
    }
    s
}

/// One quarter chunk: the 4 inputs at `x + k` into one vector of accumulators per row, the
/// weights at `w[r] + k`.
///
/// # Safety
/// The 4 values from `x + k` and from every `w[r] + k` are in bounds.
#[inline(always)]
unsafe fn quad<const R: usize>(acc: &mut [v4::V; R], w: &[*const f32; R], x: *const f32, k: usize) {
    // SAFETY: the caller's contract.
    let x4 = v4::load(unsafe { &*x.add(k).cast::<[f32; 4]>() });
    for r in 0..R {
        // SAFETY: the caller's contract.
        let w4 = v4::load(unsafe { &*w[r].add(k).cast::<[f32; 4]>() });
        acc[r] = v4::add(acc[r], v4::mul(w4, x4));
    }
}

/// `R` dot products with one `x`, each exactly as [`dot`] computes it, in one pass over `x`:
/// lanes `0..4` and `4..8` of each row are two vectors of accumulators.
///
/// The loop is shaped for Cranelift (the sandbox's compiler) as much as for LLVM:
/// - it steps by quarter chunks (4 inputs into the low, then the high accumulators), each
///   followed by its own exit test. Cranelift computes pure arithmetic just before its first
///   use, which without the tests is the back edge: every load of the iteration would be live
///   at once and spill. An exit passes the accumulators on, so each quarter's arithmetic sits
///   right after its 5 loads (about 14 vector registers live, no spills);
/// - the row and input pointers move once per iteration and each quarter loads at a constant
///   offset from them, which the wasm build (with LLVM's loop strength reduction off, see
///   `guest-policies/.cargo/config.toml`) puts in the load itself: Cranelift folds it into the
///   x86 address. An offset added by wasm code instead wraps at 2^32, so Cranelift computes
///   each such address apart, one more instruction per load;
/// - each exit test compares the count of quarters left with a constant. Tests of a running
///   index plus a constant cost Cranelift two more instructions each (it recomputes the sum
///   at every use rather than keep it live);
/// - 16 chunks (128 inputs) per iteration: the fuel and epoch checks come only with each back
///   edge (wasmtime's cold out-of-budget call uses the default convention, so the
///   accumulators are spilled around each check). Longer bodies measured much slower in the sandbox (48 quarters: +2 µs per
///   `act`; 96: +2 µs without limits), shorter ones check more often.
#[inline(always)]
fn dot_rows<const R: usize>(w: [&[f32]; R], x: &[f32]) -> [f32; R] {
    let n = x.len();
    for row in &w {
        assert_eq!(row.len(), n, "dot of vectors of different lengths");
    }
    let chunks = n / LANES;
    let whole = chunks * LANES;
    let mut lo = [v4::zero(); R];
    let mut hi = [v4::zero(); R];
    let quads = 2 * chunks;
    // The same number, but LLVM cannot see that it is even: otherwise it drops the tests
    // between a chunk's two halves (above). `min` keeps the unchecked loads in bounds whatever
    // `black_box` returns.
    let stop = core::hint::black_box(quads).min(quads);
    let mut px = x.as_ptr();
    let mut pw = w.map(|row| row.as_ptr());
    // The quarters left from the pointers on: each exit test compares it with a constant.
    let mut left = stop;
    // The quarter `j` of this iteration (inputs `4 * j..4 * j + 4` from the pointers), after
    // its exit test. Written out (not a `for` loop, which LLVM folds back into a loop of one
    // quarter per iteration).
    macro_rules! quarter {
        ($acc:ident, $j:expr) => {
            if left <= $j {
                break;
            }
            // SAFETY: the pointers are at input `4 * (stop - left)` and `j < left`, so the
            // quarter ends at most at input `4 * stop <= 4 * quads = whole <= n`, the length
            // of `x` and of every row (asserted above).
            unsafe { quad(&mut $acc, &pw, px, 4 * $j) };
        };
    }
    macro_rules! chunk {
        ($c:expr) => {
            quarter!(lo, 2 * $c);
            quarter!(hi, 2 * $c + 1);
        };
    }
    loop {
        chunk!(0);
        chunk!(1);
        chunk!(2);
        chunk!(3);
        chunk!(4);
        chunk!(5);
        chunk!(6);
        chunk!(7);
        chunk!(8);
        chunk!(9);
        chunk!(10);
        chunk!(11);
        chunk!(12);
        chunk!(13);
        chunk!(14);
        chunk!(15);
        left -= 32;
        // SAFETY: all 32 quarters were in bounds (`left` was > 31), so the pointers move to
        // input `4 * (stop - left) <= whole`: in bounds or one past the end.
        px = unsafe { px.add(4 * 32) };
        for p in &mut pw {
            // SAFETY: as above.
            *p = unsafe { p.add(4 * 32) };
        }
    }
    let mut out = [0.0; R];
    for r in 0..R {
        // hsum of the 8 lanes [lo, hi]: first lo + hi = [a0 + a4, a1 + a5, a2 + a6, a3 + a7].
        let h = v4::to_array(v4::add(lo[r], hi[r]));
        out[r] = tail_dot(hsum4(h), &w[r][whole..], &x[whole..]);
    }
    out
}

/// The dot product of `w` and `x` (equal lengths), in the documented order: lane `l` of
/// [`LANES`] accumulates `w[i] * x[i]` for `i = l, l + 8, ...` below the last multiple of 8
/// (each step one rounded product, then one rounded sum), then [`hsum`] of the lanes, then the
/// remaining products added one by one in order.
pub fn dot(w: &[f32], x: &[f32]) -> f32 {
    dot_rows([w], x)[0]
}

/// `y = W x + b`, `W` row-major of shape `y.len() x x.len()`. Each `y[o]` is exactly
/// `dot(W[o], x) + b[o]`; rows are computed four at a time.
///
/// Out of line on purpose: inlined into the guest's `act` (with the activations and the
/// export's code around it), Cranelift's register allocation of that one big function kept
/// more of the row loop's state on the stack, and with epoch checks each loop check spilled
/// and reloaded more of it. As a function of its own: ~0.05 µs less per sandboxed `act` of a
/// 380-64-64-17 MLP with a time budget (about 0.01-0.02 of the ratio to native, measured in
/// alternating runs of both builds of `patrol bench runtime`), no change without limits or
/// natively. Groups of four rows are split off one `chunks_exact` of `4 * n_in` (one bounds
/// test per group, not four).
#[inline(never)]
pub fn affine(w: &[f32], b: &[f32], x: &[f32], y: &mut [f32]) {
    affine_by::<Baseline>(w, b, x, y)
}

/// One layer, `y = act(W x + b)`: with the AVX2 kernels if `avx2` (set only by
/// [`Mlp::use_avx2`], whose caller vouched for AVX2; there are none off x86_64).
#[inline(always)]
fn layer_forward(avx2: bool, w: &[f32], b: &[f32], x: &[f32], y: &mut [f32], act: Activation) {
    #[cfg(target_arch = "x86_64")]
    if avx2 {
        // SAFETY: see above.
        unsafe {
            affine_avx2(w, b, x, y);
            if act == Activation::Tanh {
                tanh_all_avx2(y);
            } else {
                act.apply_all(y);
            }
        }
        return;
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = avx2;
    affine(w, b, x, y);
    act.apply_all(y);
}

/// [`affine`] with AVX2: the same bits. Each row's eight lanes are one 256-bit accumulator
/// (lane `l` of inputs `l, l + 8, ...`, added in the same order), summed as [`hsum`] does
/// (high half onto low half, then [`hsum4`]), then the tail and the bias as in [`dot`]; four
/// rows at a time, with each 8-input chunk of `x` loaded once for the four.
///
/// # Safety
/// The CPU must support AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
pub unsafe fn affine_avx2(w: &[f32], b: &[f32], x: &[f32], y: &mut [f32]) {
    affine_by::<Avx2Dots>(w, b, x, y)
}

/// Dot products of one row, or four, with one input, each exactly as [`dot`] computes it.
trait Dots {
    fn four(w: [&[f32]; 4], x: &[f32]) -> [f32; 4];
    fn one(w: &[f32], x: &[f32]) -> f32;
}

/// [`dot_rows`]: 4-lane vectors (SSE2, simd128, NEON or scalar).
struct Baseline;

impl Dots for Baseline {
    #[inline(always)]
    fn four(w: [&[f32]; 4], x: &[f32]) -> [f32; 4] {
        dot_rows(w, x)
    }
    #[inline(always)]
    fn one(w: &[f32], x: &[f32]) -> f32 {
        dot(w, x)
    }
}

/// [`dot_rows_avx2`]; only [`affine_avx2`] (AVX2 by its caller's contract) uses it.
#[cfg(target_arch = "x86_64")]
struct Avx2Dots;

#[cfg(target_arch = "x86_64")]
impl Dots for Avx2Dots {
    #[inline(always)]
    fn four(w: [&[f32]; 4], x: &[f32]) -> [f32; 4] {
        // SAFETY: reached only from `affine_avx2`, whose caller guarantees AVX2.
        unsafe { dot_rows_avx2(w, x) }
    }
    #[inline(always)]
    fn one(w: &[f32], x: &[f32]) -> f32 {
        // SAFETY: as above.
        unsafe { dot_rows_avx2([w], x)[0] }
    }
}

/// The body of [`affine`] and [`affine_avx2`], with their dot products.
#[inline(always)]
fn affine_by<D: Dots>(w: &[f32], b: &[f32], x: &[f32], y: &mut [f32]) {
    let (n_in, n_out) = (x.len(), y.len());
    assert_eq!(w.len(), n_in * n_out, "affine: W has the wrong size");
    assert_eq!(b.len(), n_out, "affine: b has the wrong size");
    if n_in == 0 {
        y.copy_from_slice(b);
        return;
    }
    let mut groups = w.chunks_exact(4 * n_in);
    let mut o = 0;
    for g in &mut groups {
        let (r0, g) = g.split_at(n_in);
        let (r1, g) = g.split_at(n_in);
        let (r2, r3) = g.split_at(n_in);
        let s = D::four([r0, r1, r2, r3], x);
        for k in 0..4 {
            y[o + k] = s[k] + b[o + k];
        }
        o += 4;
    }
    for row in groups.remainder().chunks_exact(n_in) {
        y[o] = D::one(row, x) + b[o];
        o += 1;
    }
}

/// [`dot_rows`] with 256-bit accumulators (see [`affine_avx2`]).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
fn dot_rows_avx2<const R: usize>(w: [&[f32]; R], x: &[f32]) -> [f32; R] {
    use core::arch::x86_64::*;
    let n = x.len();
    for row in &w {
        assert_eq!(row.len(), n, "dot of vectors of different lengths");
    }
    let whole = n / LANES * LANES;
    let mut acc = [_mm256_setzero_ps(); R];
    let mut k = 0;
    while k < whole {
        // SAFETY: `k + 8 <= whole <= n`, the length of `x` and of every row (asserted).
        let xv = unsafe { _mm256_loadu_ps(x.as_ptr().add(k)) };
        for r in 0..R {
            // SAFETY: as above.
            let wv = unsafe { _mm256_loadu_ps(w[r].as_ptr().add(k)) };
            acc[r] = _mm256_add_ps(acc[r], _mm256_mul_ps(wv, xv));
        }
        k += LANES;
    }
    let mut out = [0.0; R];
    for r in 0..R {
        let h = _mm_add_ps(
            _mm256_castps256_ps128(acc[r]),
            _mm256_extractf128_ps::<1>(acc[r]),
        );
        let mut lanes = [0.0f32; 4];
        // SAFETY: 4 floats into a 4-float array.
        unsafe { _mm_storeu_ps(lanes.as_mut_ptr(), h) };
        out[r] = tail_dot(hsum4(lanes), &w[r][whole..], &x[whole..]);
    }
    out
}

/// A `[f32]` whose first value is at a multiple of 16 bytes. In wasm32 the allocator aligns a
/// `Vec<f32>` only to 8 bytes; then every fourth 16-byte load of a dot product straddles two
/// cache lines (an x86 split load). Aligned, rows whose offsets are multiples of 4 values (all
/// rows of the usual layouts) are loaded without splits, natively and in the sandbox (measured:
/// ~0.4 µs less per sandboxed `act` of a 380-64-64-17 MLP; natively no change, where `malloc`
/// already aligns to 16).
#[derive(Clone)]
struct Aligned {
    blocks: Vec<Block>,
    len: usize,
}

#[derive(Clone, Copy)]
#[repr(C, align(16))]
struct Block([f32; 4]);

impl Aligned {
    fn zeros(len: usize) -> Self {
        Aligned {
            blocks: vec![Block([0.0; 4]); len.div_ceil(4)],
            len,
        }
    }

    fn from_slice(values: &[f32]) -> Self {
        let mut a = Aligned::zeros(values.len());
        a.as_mut_slice().copy_from_slice(values);
        a
    }

    fn as_slice(&self) -> &[f32] {
        // SAFETY: `blocks` holds `4 * blocks.len() >= len` initialised `f32`s, contiguous
        // (`Block` is `repr(C)` of `[f32; 4]`, size 16, no padding).
        unsafe { core::slice::from_raw_parts(self.blocks.as_ptr().cast::<f32>(), self.len) }
    }

    fn as_mut_slice(&mut self) -> &mut [f32] {
        // SAFETY: as in `as_slice`, and borrowed mutably.
        unsafe { core::slice::from_raw_parts_mut(self.blocks.as_mut_ptr().cast::<f32>(), self.len) }
    }
}

impl core::fmt::Debug for Aligned {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        self.as_slice().fmt(f)
    }
}

/// A network with its parameters and the buffers of its forward pass.
#[derive(Clone, Debug)]
pub struct Mlp {
    layout: Layout,
    segments: Segments,
    params: Aligned,
    normalized: Aligned,
    buf: [Aligned; 2],
    /// Whether the forward pass runs its AVX2 kernels ([`Mlp::use_avx2`]).
    avx2: bool,
}

impl Mlp {
    /// A network of this layout with [`Layout::initial_params`].
    pub fn new(layout: Layout) -> Result<Self, String> {
        layout.validate()?;
        let params = layout.initial_params();
        Ok(Self::build(layout, params))
    }

    /// A network of this layout with these parameters (checked by [`Layout::check_params`]).
    pub fn with_params(layout: Layout, params: Vec<f32>) -> Result<Self, String> {
        layout.validate()?;
        layout.check_params(&params)?;
        Ok(Self::build(layout, params))
    }

    fn build(layout: Layout, params: Vec<f32>) -> Self {
        let segments = layout.segments();
        let width = layout.max_width();
        let normalized = if layout.obs_normalization {
            Aligned::zeros(layout.obs_size as usize)
        } else {
            Aligned::zeros(0)
        };
        Mlp {
            segments,
            params: Aligned::from_slice(&params),
            normalized,
            buf: [Aligned::zeros(width), Aligned::zeros(width)],
            layout,
            avx2: false,
        }
    }

    /// Runs the forward pass with AVX2 from now on ([`affine_avx2`], [`tanh_all_avx2`]): the
    /// same bits, eight lanes at a time (the host's native network; the guest has no AVX).
    ///
    /// # Safety
    /// The CPU must support AVX2 (`is_x86_feature_detected!("avx2")`).
    #[cfg(target_arch = "x86_64")]
    pub unsafe fn use_avx2(&mut self) {
        self.avx2 = true;
    }

    /// Runs the forward pass with the baseline code again (SSE2 on x86_64).
    pub fn use_baseline(&mut self) {
        self.avx2 = false;
    }

    /// Whether the forward pass runs the AVX2 kernels.
    pub fn uses_avx2(&self) -> bool {
        self.avx2
    }

    pub fn layout(&self) -> &Layout {
        &self.layout
    }

    pub fn segments(&self) -> &Segments {
        &self.segments
    }

    /// The flat parameter vector.
    pub fn params(&self) -> &[f32] {
        self.params.as_slice()
    }

    /// Replaces every parameter; on an error (see [`Layout::check_params`]) the old ones stay.
    pub fn set_params(&mut self, params: &[f32]) -> Result<(), String> {
        self.layout.check_params(params)?;
        self.params.as_mut_slice().copy_from_slice(params);
        Ok(())
    }

    /// The gaussian head's log-std (empty for a categorical head).
    pub fn log_std(&self) -> &[f32] {
        &self.params.as_slice()[self.segments.log_std.clone()]
    }

    /// The network's output for one observation: the logits (categorical head) or the mean
    /// (gaussian head), of length [`Layout::output_size`].
    ///
    /// # Panics
    /// If `obs.len() != obs_size`.
    pub fn forward(&mut self, obs: &[f32]) -> &[f32] {
        let Mlp {
            layout,
            segments,
            params,
            normalized,
            buf,
            avx2,
        } = self;
        let params = params.as_slice();
        let normalized = normalized.as_mut_slice();
        assert_eq!(
            obs.len(),
            layout.obs_size as usize,
            "the observation has {} values, the network expects {}",
            obs.len(),
            layout.obs_size
        );
        if layout.layers.is_empty() {
            return &params[segments.bias.clone()];
        }
        let mut x: &[f32] = obs;
        if layout.obs_normalization {
            let mean = &params[segments.obs_mean.clone()];
            let std = &params[segments.obs_std.clone()];
            let clip = layout.obs_clip;
            for (((n, &o), &m), &s) in normalized.iter_mut().zip(obs).zip(mean).zip(std) {
                *n = ((o - m) / s).clamp(-clip, clip);
            }
            x = normalized;
        }
        let [a, b] = buf;
        let (mut src, mut dst) = (a.as_mut_slice(), b.as_mut_slice());
        let mut width = 0;
        for (i, (layer, seg)) in layout.layers.iter().zip(&segments.layers).enumerate() {
            let out = &mut dst[..layer.outputs as usize];
            let input = if i == 0 { x } else { &src[..width] };
            let (w, b) = (&params[seg.weights.clone()], &params[seg.bias.clone()]);
            layer_forward(*avx2, w, b, input, out, layer.activation);
            width = layer.outputs as usize;
            core::mem::swap(&mut src, &mut dst);
        }
        &src[..width]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use alloc::vec;

    fn cat(obs: u32, layers: Vec<Layer>, n: u32) -> Layout {
        Layout {
            obs_size: obs,
            layers,
            head: Head::Categorical(n),
            obs_normalization: false,
            obs_clip: 5.0,
        }
    }

    fn gauss(dim: usize) -> Head {
        Head::Gaussian {
            low: vec![-1.0; dim],
            high: vec![1.0; dim],
        }
    }

    #[test]
    fn validate_accepts_good_layouts() {
        Layout::mlp(380, &[64, 64], Activation::Tanh, Head::Categorical(17))
            .validate()
            .unwrap();
        Layout::bias_only(1, gauss(1)).validate().unwrap();
        Layout::bias_only(0, Head::Categorical(2))
            .validate()
            .unwrap();
    }

    #[test]
    fn validate_reports_what_is_wrong() {
        let err = |l: Layout| l.validate().unwrap_err();
        let a = Activation::Relu;
        assert!(err(cat(4, vec![Layer::new(3, 2, a)], 2)).contains("observation has 4"));
        let e = err(cat(4, vec![Layer::new(4, 8, a), Layer::new(7, 2, a)], 2));
        assert!(
            e.contains("layer 1 has 7 inputs but layer 0 has 8 outputs"),
            "{e}"
        );
        let e = err(cat(4, vec![Layer::new(4, 3, a)], 2));
        assert!(e.contains("3 outputs") && e.contains("2 actions"), "{e}");
        assert!(err(cat(4, vec![Layer::new(4, 0, a)], 2)).contains("> 0"));
        assert!(err(cat(1, vec![], 0)).contains("0 actions"));
        let e = err(Layout::bias_only(
            1,
            Head::Gaussian {
                low: vec![0.0, 0.0],
                high: vec![1.0],
            },
        ));
        assert!(e.contains("differ in length"), "{e}");
        let e = err(Layout::bias_only(
            1,
            Head::Gaussian {
                low: vec![2.0],
                high: vec![1.0],
            },
        ));
        assert!(e.contains("reversed"), "{e}");
        let e = err(Layout::bias_only(
            1,
            Head::Gaussian {
                low: vec![f32::NEG_INFINITY],
                high: vec![1.0],
            },
        ));
        assert!(e.contains("not finite"), "{e}");
        assert!(err(Layout::bias_only(1, gauss(0))).contains("dimension 0"));
        let mut l = cat(2, vec![Layer::new(2, 2, a)], 2);
        l.obs_normalization = true;
        l.obs_clip = 0.0;
        assert!(err(l.clone()).contains("obs-clip"));
        l.obs_clip = f32::NAN;
        assert!(err(l.clone()).contains("obs-clip"));
        l.obs_clip = f32::INFINITY;
        l.validate().unwrap();
        let huge = cat(
            u32::MAX,
            vec![
                Layer::new(u32::MAX, u32::MAX, a),
                Layer::new(u32::MAX, 2, a),
            ],
            2,
        );
        assert!(err(huge).contains("more than"));
    }

    #[test]
    fn param_count_and_segments() {
        let l = Layout::mlp(380, &[64, 64], Activation::Tanh, Head::Categorical(17));
        assert_eq!(l.param_count(), 380 * 64 + 64 + 64 * 64 + 64 + 64 * 17 + 17);
        let mut g = Layout::mlp(3, &[4], Activation::Relu, gauss(2));
        g.obs_normalization = true;
        assert_eq!(g.param_count(), 3 + 3 + (12 + 4) + (8 + 2) + 2);
        let s = g.segments();
        assert_eq!(s.obs_mean, 0..3);
        assert_eq!(s.obs_std, 3..6);
        assert_eq!(s.layers[0].weights, 6..18);
        assert_eq!(s.layers[0].bias, 18..22);
        assert_eq!(s.layers[1].weights, 22..30);
        assert_eq!(s.layers[1].bias, 30..32);
        assert_eq!(s.bias, 0..0);
        assert_eq!(s.log_std, 32..34);
        assert_eq!(s.total, 34);
        assert_eq!(g.action_dim(), 2);
        assert_eq!(g.log_std_len(), 2);
        assert_eq!(l.action_dim(), 17);
        assert_eq!(l.log_std_len(), 0);
    }

    #[test]
    fn zero_layers_is_a_bias() {
        let l = Layout::bias_only(1, gauss(1));
        assert_eq!(l.param_count(), 2);
        let s = l.segments();
        assert_eq!((s.bias, s.log_std), (0..1, 1..2));
        let mut m = Mlp::new(l).unwrap();
        assert_eq!(m.forward(&[3.0]), &[0.0]);
        m.set_params(&[0.25, -1.5]).unwrap();
        assert_eq!(m.forward(&[3.0]), &[0.25]);
        assert_eq!(m.forward(&[-7.0]), &[0.25]);
        assert_eq!(m.log_std(), &[-1.5]);

        let mut c = Mlp::new(Layout::bias_only(2, Head::Categorical(2))).unwrap();
        assert_eq!(c.params(), &[0.0, 0.0]);
        assert_eq!(c.forward(&[1.0, 2.0]), &[0.0, 0.0]);
        assert!(c.log_std().is_empty());
        // With normalisation the normaliser still takes its place (unused).
        let mut l = Layout::bias_only(2, Head::Categorical(3));
        l.obs_normalization = true;
        assert_eq!(l.param_count(), 2 + 2 + 3);
        assert_eq!(l.segments().bias, 4..7);
        assert_eq!(l.initial_params(), vec![0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0]);
    }

    #[test]
    fn tiny_forward_by_hand() {
        // obs 2 -> 2 (relu) -> 1 (identity), gaussian head of dimension 1.
        let l = Layout {
            obs_size: 2,
            layers: vec![
                Layer::new(2, 2, Activation::Relu),
                Layer::new(2, 1, Activation::Identity),
            ],
            head: gauss(1),
            obs_normalization: false,
            obs_clip: 1.0,
        };
        #[rustfmt::skip]
        let p = vec![
            1.0, 2.0,  -1.0, 1.0,   // W1 rows
            0.5, -0.5,              // b1
            3.0, -2.0,              // W2
            0.25,                   // b2
            -0.7,                   // log-std
        ];
        let mut m = Mlp::with_params(l, p).unwrap();
        // h = relu([1*1 + 2*2 + 0.5, -1*1 + 1*2 - 0.5]) = [5.5, 0.5]; y = 3*5.5 - 2*0.5 + 0.25
        assert_eq!(m.forward(&[1.0, 2.0]), &[15.75]);
        // h = relu([-3 + 0.5, 3 - 0.5]) = [0, 2.5]; y = -5 + 0.25
        assert_eq!(m.forward(&[-3.0, 0.0]), &[-4.75]);
        assert_eq!(m.log_std(), &[-0.7]);
    }

    #[test]
    fn tanh_and_normalisation() {
        let mut l = cat(2, vec![Layer::new(2, 2, Activation::Tanh)], 2);
        l.obs_normalization = true;
        l.obs_clip = 2.0;
        #[rustfmt::skip]
        let p = vec![
            1.0, -1.0,        // mean
            2.0, 0.5,         // std
            1.0, 0.0, 0.0, 1.0,
            0.0, 0.0,
        ];
        let mut m = Mlp::with_params(l.clone(), p).unwrap();
        // o' = [(3 - 1) / 2, clamp((9 + 1) / 0.5, -2, 2)] = [1, 2]
        assert_eq!(
            m.forward(&[3.0, 9.0]),
            &[libm::tanhf(1.0), libm::tanhf(2.0)]
        );
        assert_eq!(m.forward(&[-99.0, -1.0]), &[libm::tanhf(-2.0), 0.0]);
        let e = m.set_params(&[0.0; 10]).unwrap_err();
        assert!(e.contains("std") && e.contains("must be > 0"), "{e}");
        // A fresh network normalises with std 1 and outputs zeros.
        let mut fresh = Mlp::new(l).unwrap();
        assert_eq!(fresh.forward(&[5.0, 6.0]), &[0.0, 0.0]);
    }

    #[test]
    fn relu_and_activations() {
        assert_eq!(Activation::Relu.apply(-2.0), 0.0);
        assert_eq!(Activation::Relu.apply(2.5), 2.5);
        assert!(Activation::Relu.apply(-0.0).is_sign_positive());
        assert_eq!(Activation::Relu.apply(f32::NAN), 0.0);
        assert_eq!(Activation::Tanh.apply(0.0), 0.0);
        assert!((Activation::Tanh.apply(0.5) - 0.462_117_16).abs() < 1e-7);
        assert_eq!(Activation::Tanh.apply(30.0), 1.0);
        assert_eq!(Activation::Identity.apply(-3.5), -3.5);
    }

    #[test]
    fn set_params_refuses_and_keeps_old() {
        let mut m = Mlp::new(Layout::bias_only(1, Head::Categorical(2))).unwrap();
        m.set_params(&[1.0, 2.0]).unwrap();
        let e = m.set_params(&[1.0]).unwrap_err();
        assert!(e.contains("expected 2 parameters, got 1"), "{e}");
        let e = m.set_params(&[1.0, f32::NAN]).unwrap_err();
        assert!(e.contains("parameter 1 is not finite"), "{e}");
        assert!(m.set_params(&[f32::INFINITY, 0.0]).is_err());
        assert_eq!(m.params(), &[1.0, 2.0]);
    }

    #[test]
    #[should_panic(expected = "the observation has 3 values, the network expects 2")]
    fn wrong_observation_length_panics() {
        let mut m = Mlp::new(Layout::bias_only(2, Head::Categorical(2))).unwrap();
        m.forward(&[0.0; 3]);
    }

    /// A small deterministic generator for the tests.
    fn values(n: usize, mut s: u64) -> Vec<f32> {
        (0..n)
            .map(|_| {
                s = s
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                ((s >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
            })
            .collect()
    }

    #[test]
    fn affine_rows_match_dot_and_documented_order() {
        for (n_in, n_out) in [(1, 1), (7, 3), (8, 4), (13, 5), (380, 17), (64, 64)] {
            let w = values(n_in * n_out, 1);
            let b = values(n_out, 2);
            let x = values(n_in, 3);
            let mut y = vec![0.0; n_out];
            affine(&w, &b, &x, &mut y);
            for o in 0..n_out {
                let row = &w[o * n_in..(o + 1) * n_in];
                assert_eq!(y[o].to_bits(), (dot(row, &x) + b[o]).to_bits());
                // The documented order, written out plainly.
                let whole = n_in / LANES * LANES;
                let mut acc = [0.0f32; LANES];
                for i in 0..whole {
                    acc[i % LANES] += row[i] * x[i];
                }
                let mut s = hsum(acc);
                for i in whole..n_in {
                    s += row[i] * x[i];
                }
                assert_eq!(y[o].to_bits(), (s + b[o]).to_bits());
                let exact: f64 = row.iter().zip(&x).map(|(a, b)| *a as f64 * *b as f64).sum();
                assert!((s as f64 - exact).abs() < 1e-4);
            }
        }
    }

    #[test]
    fn big_forward_runs() {
        let l = Layout::mlp(380, &[64, 64], Activation::Tanh, Head::Categorical(17));
        let p = values(l.param_count(), 9).iter().map(|v| v * 0.1).collect();
        let mut m = Mlp::with_params(l, p).unwrap();
        let obs = values(380, 4);
        let y = m.forward(&obs).to_vec();
        assert_eq!(y.len(), 17);
        assert!(y.iter().all(|v| v.is_finite()));
        assert_eq!(m.forward(&obs), &y[..]);
    }
}
