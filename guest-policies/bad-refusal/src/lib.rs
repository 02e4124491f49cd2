//! `patrol_bad_refusal`: refuses every game side in `fit` with a reason of 50 MB (lines and
//! all). A test guest (world `adversary`); it describes itself as obs 1, discrete(2) and
//! otherwise behaves, so the host must bound the text it keeps of the refusal.

use exports::patrol::policy::agent::{Action, ActionSpace, Distribution, Guest, Spec};

wit_bindgen::generate!({ path: "../../wit", world: "adversary" });

struct Bad;

impl Guest for Bad {
    fn describe() -> Spec {
        Spec {
            name: "bad-refusal".into(),
            obs_size: 1,
            action_space: ActionSpace::Discrete(2),
        }
    }

    fn fit(_obs_size: u32, _space: ActionSpace) -> Result<(), String> {
        Err("no, and here is why:\n".repeat(50_000_000 / 22))
    }

    fn reset(_seed: u64) {}

    fn act(_observation: Vec<f32>) -> Distribution {
        Distribution::Categorical(vec![0.0, 0.0])
    }

    fn observe(_reward: f32, _opponent_action: Option<Action>, _done: bool) {}
}

export!(Bad);
