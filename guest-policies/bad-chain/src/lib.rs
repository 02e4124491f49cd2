//! `patrol_bad_chain`: a trainable guest (world `policy`) whose `get-layout` has layers that do
//! not chain: 1 -> 4, then a layer of 5 inputs -> 2. Small sizes, a plausible parameter
//! count (1·4 + 4 + 5·2 + 2 = 20, of a network that cannot exist), and `params` returns
//! that many values; everything else behaves (obs 1, discrete(2), uniform play).

use exports::patrol::policy::agent::{self, Action, ActionSpace, Distribution, Spec};
use exports::patrol::policy::trainable::{self, Activation, Head, Layer, Layout};

wit_bindgen::generate!({ path: "../../wit", world: "policy" });

struct Bad;

impl agent::Guest for Bad {
    fn describe() -> Spec {
        Spec {
            name: "bad-chain".into(),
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
        Layout {
            obs_size: 1,
            layers: vec![
                Layer {
                    inputs: 1,
                    outputs: 4,
                    activation: Activation::Tanh,
                },
                Layer {
                    inputs: 5,
                    outputs: 2,
                    activation: Activation::Identity,
                },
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
        vec![0.0; 20]
    }

    fn set_params(_params: Vec<f32>) -> Result<(), String> {
        Ok(())
    }
}

export!(Bad);
