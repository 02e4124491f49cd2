//! The guest's `act` and a native forward of the same layout and parameters agree bit for
//! bit, on random inputs, across layouts (the guest and the native reference share their
//! forward code, and both use its `tanhf`, computed exactly as libm's).

use patrol_learn::native::NativeMlp;
use patrol_runtime::{Activation, Distribution, Head, Layout, Limits, Mode};
use rand::{Rng, SeedableRng};

use crate::util::{builtin, runtime};

fn bits(d: &Distribution) -> Vec<u32> {
    match d {
        Distribution::Categorical { logits } => logits.iter().map(|x| x.to_bits()).collect(),
        Distribution::Gaussian { mean, log_std } => {
            mean.iter().chain(log_std).map(|x| x.to_bits()).collect()
        }
        Distribution::Exact { .. } => panic!("an MLP returns a distribution"),
    }
}

#[test]
fn guest_and_native_forward_agree_bit_for_bit() {
    let rt = runtime(Mode::Deterministic);
    let mlp = builtin(&rt, "mlp", Limits::default());
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2024);
    let gaussian = |d: usize| Head::Gaussian {
        low: vec![-2.0; d],
        high: vec![2.0; d],
    };
    let mut layouts = vec![
        Layout::mlp(
            380,
            &[64, 64],
            Activation::Tanh,
            Head::Categorical { n: 17 },
        ),
        Layout::mlp(13, &[7, 9], Activation::Relu, gaussian(3)),
        Layout::mlp(5, &[], Activation::Tanh, Head::Categorical { n: 2 }),
        Layout {
            obs_size: 1,
            layers: vec![],
            head: gaussian(1),
            obs_normalization: false,
            obs_clip: 10.0,
        },
    ];
    let mut normalised = Layout::mlp(9, &[16], Activation::Tanh, gaussian(2));
    normalised.obs_normalization = true;
    normalised.obs_clip = 5.0;
    layouts.push(normalised);

    for layout in &layouts {
        let n = layout.param_count();
        let mut params: Vec<f32> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
        if layout.obs_normalization {
            let o = layout.obs_size as usize;
            for s in &mut params[o..2 * o] {
                *s = s.abs() + 0.1; // std > 0
            }
        }
        let mut inst = mlp.instantiate().unwrap();
        inst.configure("parity", layout).unwrap();
        inst.set_params(&params).unwrap();
        assert_eq!(inst.params().unwrap(), params);
        let mut native = NativeMlp::new(layout, &params).unwrap();
        for _ in 0..50 {
            let obs: Vec<f32> = (0..layout.obs_size)
                .map(|_| rng.random_range(-20.0..20.0))
                .collect();
            let wasm = inst.act(&obs).unwrap();
            let here = native.distribution(&obs);
            assert_eq!(bits(&wasm), bits(&here), "layout {layout:?}");
        }
    }
}
