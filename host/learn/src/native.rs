//! The native reference of a trainable guest's network: the guest's own MLP code
//! (`patrol-mlp-core`), compiled for the host. It agrees with the guest bit for bit, so it
//! proves parity and serves as the "native" baseline of benchmarks.

use patrol_mlp_core as core;
use patrol_runtime::{Activation, Distribution, Head, Layout};

/// The mlp-core view of a runtime layout.
pub fn core_layout(l: &Layout) -> core::Layout {
    core::Layout {
        obs_size: l.obs_size,
        layers: l
            .layers
            .iter()
            .map(|x| {
                core::Layer::new(
                    x.inputs,
                    x.outputs,
                    match x.activation {
                        Activation::Identity => core::Activation::Identity,
                        Activation::Tanh => core::Activation::Tanh,
                        Activation::Relu => core::Activation::Relu,
                    },
                )
            })
            .collect(),
        head: match &l.head {
            Head::Categorical { n } => core::Head::Categorical(*n),
            Head::Gaussian { low, high } => core::Head::Gaussian {
                low: low.clone(),
                high: high.clone(),
            },
        },
        obs_normalization: l.obs_normalization,
        obs_clip: l.obs_clip,
    }
}

/// A native MLP with the guest's exact arithmetic.
pub struct NativeMlp {
    mlp: core::Mlp,
    gaussian: bool,
}

impl NativeMlp {
    /// A network of `layout` with `params`.
    pub fn new(layout: &Layout, params: &[f32]) -> Result<Self, String> {
        let mut mlp = core::Mlp::new(core_layout(layout))?;
        mlp.set_params(params)?;
        Ok(NativeMlp {
            mlp,
            gaussian: matches!(layout.head, Head::Gaussian { .. }),
        })
    }

    /// The raw outputs (logits or mean).
    pub fn forward(&mut self, obs: &[f32]) -> &[f32] {
        self.mlp.forward(obs)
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

#[cfg(test)]
mod tests {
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
