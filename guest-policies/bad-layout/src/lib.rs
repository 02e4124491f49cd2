//! `patrol_bad_layout`: a trainable guest (world `policy`) whose `get-layout` is the chain
//! 1 -> 2^31 -> 2^32-1 -> 2, whose parameter count (about 9.2e18) wraps to a small number in
//! 32- or 64-bit arithmetic done without checks. Everything else behaves: it describes
//! itself as obs 1, discrete(2), and `act` plays uniformly, so only the layout is wrong.

use exports::patrol::policy::agent::{self, Action, ActionSpace, Distribution, Spec};
use exports::patrol::policy::trainable::{self, Activation, Head, Layer, Layout};

wit_bindgen::generate!({ path: "../../wit", world: "policy" });

struct Bad;

impl agent::Guest for Bad {
    fn describe() -> Spec {
        Spec {
            name: "bad-layout".into(),
            obs_size: 1,
            action_space: ActionSpace::Discrete(2),
        }
    }

    fn fit(_obs_size: u32, _space: ActionSpace) -> Result<(), String> {
        Ok(())
    }

    fn reset(_seed: u64) {}

    fn act(_observation: Vec<f32>) -> Distribution {
        Distribution::Categorical(vec![0.0, 0.0])
    }

    fn observe(_reward: f32, _opponent_action: Option<Action>, _done: bool) {}
}

impl trainable::Guest for Bad {
    fn get_layout() -> Layout {
        let layer = |inputs, outputs, activation| Layer {
            inputs,
            outputs,
            activation,
        };
        Layout {
            obs_size: 1,
            layers: vec![
                layer(1, 1 << 31, Activation::Tanh),
                layer(1 << 31, u32::MAX, Activation::Tanh),
                layer(u32::MAX, 2, Activation::Identity),
            ],
            head: Head::Categorical(2),
            obs_normalization: false,
            obs_clip: 10.0,
        }
    }

    fn configure(_name: String, _layout: Layout) -> Result<(), String> {
        Ok(())
    }

    fn params() -> Vec<f32> {
        vec![0.0]
    }

    fn set_params(_params: Vec<f32>) -> Result<(), String> {
        Ok(())
    }
}

export!(Bad);
