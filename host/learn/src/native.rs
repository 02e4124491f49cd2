//! The native reference of a trainable guest's network: the guest's own MLP code
//! (`patrol-mlp-core`), compiled for the host. It agrees with the guest bit for bit, so it
//! proves parity and serves as the "native" baseline of benchmarks.

use anyhow::{Context, Result, anyhow};
use patrol_mlp_core as core;
use patrol_runtime::{Distribution, Head, Instance, Layout};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The mlp-core view of a runtime layout.
pub fn core_layout(l: &Layout) -> core::Layout {
    l.to_core()
}

/// A native MLP with the guest's exact arithmetic.
pub struct NativeMlp {
    mlp: core::Mlp,
    gaussian: bool,
}

impl NativeMlp {
    /// A network of `layout` with `params`, running mlp-core's AVX2 kernels where the CPU has
    /// AVX2 (the same bits as its baseline code, which the guest runs).
    pub fn new(layout: &Layout, params: &[f32]) -> Result<Self, String> {
        let mut mlp = core::Mlp::new(core_layout(layout))?;
        mlp.set_params(params)?;
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2 (detected just now).
            unsafe { mlp.use_avx2() };
        }
        Ok(NativeMlp {
            mlp,
            gaussian: matches!(layout.head, Head::Gaussian { .. }),
        })
    }

    /// The same network on mlp-core's baseline code (SSE2 on x86_64, as the guest's simd128):
    /// the baseline of benchmarks and parity tests.
    pub fn baseline(mut self) -> Self {
        self.mlp.use_baseline();
        self
    }

    /// Whether this network runs the AVX2 kernels.
    pub fn uses_avx2(&self) -> bool {
        self.mlp.uses_avx2()
    }

    /// The raw outputs (logits or mean).
    pub fn forward(&mut self, obs: &[f32]) -> &[f32] {
        self.mlp.forward(obs)
    }

    /// [`Self::distribution`] written over `out`, its vectors reused (no allocation once
    /// `out` is of this network's kind and size).
    pub fn distribution_into(&mut self, obs: &[f32], out: &mut Distribution) {
        match out {
            Distribution::Gaussian { mean, log_std } if self.gaussian => {
                mean.clear();
                mean.extend_from_slice(self.mlp.forward(obs));
                log_std.clear();
                log_std.extend_from_slice(self.mlp.log_std());
            }
            Distribution::Categorical { logits } if !self.gaussian => {
                logits.clear();
                logits.extend_from_slice(self.mlp.forward(obs));
            }
            _ => *out = self.distribution(obs),
        }
    }

    /// The distribution the guest would return.
    pub fn distribution(&mut self, obs: &[f32]) -> Distribution {
        let out = self.mlp.forward(obs).to_vec();
        if self.gaussian {
            Distribution::Gaussian {
                mean: out,
                log_std: self.mlp.log_std().to_vec(),
            }
        } else {
            Distribution::Categorical { logits: out }
        }
    }
}

/// How closely a trainable guest computes the network training runs.
#[derive(Clone, Debug, PartialEq)]
pub struct GuestParity {
    pub inputs: usize,
    /// Every output equal to [`NativeMlp`]'s bit for bit (the built-in guest, and any guest
    /// built on `patrol-mlp-core`).
    pub bit_exact: bool,
    /// The largest `|guest - native| / max(1, |native|)`.
    pub max_mixed: f32,
}

/// The mixed difference a guest written elsewhere (its own `tanh`, another summation order)
/// may show against [`NativeMlp`] and still be trained as this network.
pub const GUEST_TOLERANCE: f32 = 1e-5;

/// Checks a trainable guest against the network that training runs: [`NativeMlp`], the
/// guest's own `patrol-mlp-core` code compiled for the host. The guest is given seeded
/// random parameters (so its `set-params` is exercised, and read back by the runtime), then
/// its `act` on `inputs` random observations must agree with `NativeMlp` (bit for bit for
/// guests built on mlp-core, within [`GUEST_TOLERANCE`] otherwise); then its own parameters
/// go back. Returns its layout, its own parameters and the parity found.
pub fn check_guest(
    inst: &mut Instance,
    inputs: usize,
    seed: u64,
) -> Result<(Layout, Vec<f32>, GuestParity)> {
    let layout = inst.layout().context("reading the guest's layout")?;
    let own = inst.params().context("reading the guest's parameters")?;
    let probe = probe_params(&layout, seed);
    inst.set_params(&probe)
        .context("giving the guest test parameters")?;
    let mut native = NativeMlp::new(&layout, &probe).map_err(|e| anyhow!(e))?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x9e37_79b9);
    let mut parity = GuestParity {
        inputs,
        bit_exact: true,
        max_mixed: 0.0,
    };
    for i in 0..inputs {
        let obs: Vec<f32> = (0..layout.obs_size)
            .map(|_| rng.random_range(-4.0..4.0))
            .collect();
        let guest = inst
            .act(&obs)
            .with_context(|| format!("the guest on input {i}"))?;
        let want = native.distribution(&obs);
        let (a, b) = match (&guest, &want) {
            (Distribution::Categorical { logits: a }, Distribution::Categorical { logits: b }) => {
                (a.clone(), b.clone())
            }
            (
                Distribution::Gaussian { mean, log_std },
                Distribution::Gaussian {
                    mean: m2,
                    log_std: l2,
                },
            ) => (
                mean.iter().chain(log_std).copied().collect(),
                m2.iter().chain(l2).copied().collect(),
            ),
            _ => {
                return Err(anyhow!(
                    "the guest plays {guest:?} where its layout's network plays {want:?} \
                     (input {i})"
                ));
            }
        };
        if a.len() != b.len() {
            return Err(anyhow!(
                "the guest returns {} values where its layout's network returns {} (input {i})",
                a.len(),
                b.len()
            ));
        }
        for (x, y) in a.iter().zip(&b) {
            parity.bit_exact &= x.to_bits() == y.to_bits();
            let d = (x - y).abs() / y.abs().max(1.0);
            parity.max_mixed = parity
                .max_mixed
                .max(if d.is_nan() { f32::INFINITY } else { d });
        }
    }
    if parity.max_mixed > GUEST_TOLERANCE {
        return Err(anyhow!(
            "the guest does not compute the network its layout describes: it differs from \
             that network by up to {} (tolerance {GUEST_TOLERANCE}) on {inputs} random inputs",
            parity.max_mixed
        ));
    }
    inst.set_params(&own)
        .context("giving the guest its parameters back")?;
    Ok((layout, own, parity))
}

/// Seeded parameters of `layout` for the parity probe: weights and biases in [-0.5, 0.5),
/// normaliser means in [-1, 1), stds in [0.5, 2), log-stds in [-1, 0).
fn probe_params(layout: &Layout, seed: u64) -> Vec<f32> {
    let seg = layout.to_core().segments();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut p: Vec<f32> = (0..seg.total)
        .map(|_| rng.random_range(-0.5..0.5))
        .collect();
    for x in &mut p[seg.obs_mean] {
        *x = rng.random_range(-1.0..1.0);
    }
    for x in &mut p[seg.obs_std] {
        *x = rng.random_range(0.5..2.0);
    }
    for x in &mut p[seg.log_std] {
        *x = rng.random_range(-1.0..0.0);
    }
    p
}

#[cfg(test)]
mod tests {
    use super::*;
    use patrol_runtime::{Activation, Limits, Runtime, RuntimeConfig};

    fn instance(name: &str) -> Instance {
        let rt = Runtime::new(RuntimeConfig::default()).unwrap();
        let bytes = patrol_guests::by_name(name).unwrap();
        rt.load_bytes(name, bytes, Limits::default())
            .unwrap()
            .instantiate()
            .unwrap()
    }

    #[test]
    fn the_built_in_guest_is_the_native_network_bit_for_bit() {
        let mut inst = instance("mlp");
        let mut layout = Layout::mlp(
            12,
            &[16, 16],
            Activation::Tanh,
            Head::Gaussian {
                low: vec![-1.0; 3],
                high: vec![1.0; 3],
            },
        );
        layout.obs_normalization = true;
        inst.configure("parity", &layout).unwrap();
        let own = probe_params(&layout, 99);
        inst.set_params(&own).unwrap();
        let (l, p, parity) = check_guest(&mut inst, 40, 2).unwrap();
        assert_eq!(l, layout);
        assert_eq!(p, own, "its own parameters come back");
        assert_eq!(inst.params().unwrap(), own);
        assert!(parity.bit_exact, "{parity:?}");
    }

    #[test]
    fn a_guest_that_ignores_set_params_fails_the_check() {
        let mut inst = instance("bad-set-params");
        let e = check_guest(&mut inst, 8, 1).unwrap_err();
        assert!(format!("{e:#}").contains("bad-set-params"), "{e:#}");
    }
    /// The four-lane activation (SSE2 here) is the scalar `tanhf` on every 61st f32 bit
    /// pattern, NaNs and infinities included, in blocks whose tails run the scalar code.
    #[test]
    fn mlp_cores_four_lane_tanh_is_its_scalar_tanh() {
        let step = if cfg!(debug_assertions) { 509 } else { 61 };
        let (mut b, mut bad) = (0u64, 0usize);
        let mut block = Vec::with_capacity(4099);
        while b <= u64::from(u32::MAX) {
            block.clear();
            while block.len() < 4099 && b <= u64::from(u32::MAX) {
                block.push(f32::from_bits(b as u32));
                b += step;
            }
            let mut out = block.clone();
            patrol_mlp_core::tanh_all(&mut out);
            let mut wrong = |out: &[f32]| {
                bad += block
                    .iter()
                    .zip(out)
                    .filter(|(x, y)| patrol_mlp_core::tanhf(**x).to_bits() != y.to_bits())
                    .count()
            };
            wrong(&out);
            #[cfg(target_arch = "x86_64")]
            if std::is_x86_feature_detected!("avx2") {
                let mut out = block.clone();
                // SAFETY: the CPU has AVX2 (detected).
                unsafe { patrol_mlp_core::tanh_all_avx2(&mut out) };
                wrong(&out);
            }
        }
        assert_eq!(bad, 0);
    }

    /// The AVX2 forward pass is the baseline one bit for bit, on layouts whose widths leave
    /// every remainder (rows not a multiple of 4, inputs not a multiple of 8), with and without
    /// normalisation, and with identity, tanh and relu layers.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn the_avx2_forward_is_the_baseline_bit_for_bit() {
        if !std::is_x86_feature_detected!("avx2") {
            eprintln!("no AVX2 here: nothing to compare");
            return;
        }
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        for (obs, hidden, act) in [
            (15, vec![64, 64], Activation::Tanh),
            (137, vec![64, 64], Activation::Tanh),
            (7, vec![13, 5], Activation::Relu),
            (9, vec![3], Activation::Tanh),
            (380, vec![], Activation::Identity),
        ] {
            for head in [
                Head::Categorical { n: 5 },
                Head::Gaussian {
                    low: vec![-1.0; 3],
                    high: vec![1.0; 3],
                },
            ] {
                let mut layout = Layout::mlp(obs, &hidden, act, head);
                layout.obs_normalization = obs % 2 == 1;
                let params = probe_params(&layout, rng.random());
                let mut fast = NativeMlp::new(&layout, &params).unwrap();
                assert!(fast.uses_avx2());
                let mut base = NativeMlp::new(&layout, &params).unwrap().baseline();
                for _ in 0..50 {
                    let o: Vec<f32> = (0..obs).map(|_| rng.random_range(-6.0..6.0)).collect();
                    let (a, b) = (fast.forward(&o).to_vec(), base.forward(&o).to_vec());
                    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                    assert_eq!(bits(&a), bits(&b), "{obs} {hidden:?} {act:?}");
                }
            }
        }
    }

    /// The same inside the sandbox (simd128 compiled by Cranelift): a guest whose network is
    /// two identity layers, the first with tanh, returns `tanhf` of each of its 64 inputs as
    /// its logits, bit for bit, on every 40,009th finite f32 bit pattern.
    #[test]
    fn the_guests_activation_is_libms_tanh_bit_for_bit() {
        let n = 64;
        let mut inst = instance("mlp");
        let layout = Layout::mlp(n, &[n], Activation::Tanh, Head::Categorical { n });
        inst.configure("tanh", &layout).unwrap();
        let identity: Vec<f32> = (0..n * n)
            .map(|i| if i % (n + 1) == 0 { 1.0 } else { 0.0 })
            .collect();
        let zeros = vec![0.0; n as usize];
        let params = [&identity[..], &zeros, &identity, &zeros].concat();
        inst.set_params(&params).unwrap();
        let xs: Vec<f32> = (0..=u32::MAX)
            .step_by(40_009)
            .map(f32::from_bits)
            .filter(|x| x.is_finite())
            .collect();
        let mut bad = Vec::new();
        for obs in xs.chunks_exact(n as usize) {
            let Distribution::Categorical { logits } = inst.act(obs).unwrap() else {
                panic!("a categorical network")
            };
            for (x, y) in obs.iter().zip(&logits) {
                // The identity's dot product sums `x` with zeros: -0 becomes +0.
                let want = libm::tanhf(*x + 0.0);
                if want.to_bits() != y.to_bits() {
                    bad.push((*x, *y, want));
                }
            }
        }
        assert!(xs.len() > 100_000, "{}", xs.len());
        assert!(
            bad.is_empty(),
            "{} differ, e.g. (x, guest, libm) {:?}",
            bad.len(),
            bad[0]
        );
    }

    /// The guest's inlined tanh is a port of `libm::tanhf`: the same bits on a sweep of every
    /// 61st f32 bit pattern (70M inputs, NaNs and infinities included). mlp-core has the same
    /// test, but it is not a member of this workspace, so this is the one the test command
    /// runs.
    #[test]
    fn mlp_core_tanh_is_libms_bit_for_bit() {
        let step = if cfg!(debug_assertions) { 509 } else { 61 };
        let mut b: u64 = 0;
        while b <= u64::from(u32::MAX) {
            let x = f32::from_bits(b as u32);
            let (mine, libms) = (patrol_mlp_core::tanhf(x), libm::tanhf(x));
            assert_eq!(mine.to_bits(), libms.to_bits(), "tanh({x:e})");
            b += step;
        }
    }
}
