//! `patrol_bad_length`: `act` returns one logit too many (3 logits for discrete(2); in a box, a
//! mean and log-std one too long).
//!
//! A test guest (world `adversary`): `describe`, `fit` (accepts anything and adapts; default
//! obs 1, discrete(2)), `reset` and `observe` behave; only `act` misbehaves, so a test can
//! load it and see the failure on the call.

use std::cell::RefCell;

use exports::patrol::policy::agent::{Action, ActionSpace, Distribution, Gaussian, Guest, Spec};

wit_bindgen::generate!({ path: "../../wit", world: "adversary" });

thread_local! {
    static SPEC: RefCell<(u32, ActionSpace)> = const { RefCell::new((1, ActionSpace::Discrete(2))) };
}

struct Bad;

impl Guest for Bad {
    fn describe() -> Spec {
        SPEC.with_borrow(|(obs_size, space)| Spec {
            name: "bad-length".into(),
            obs_size: *obs_size,
            action_space: space.clone(),
        })
    }

    fn fit(obs_size: u32, space: ActionSpace) -> Result<(), String> {
        SPEC.set((obs_size, space));
        Ok(())
    }

    fn reset(_seed: u64) {}

    fn act(_observation: Vec<f32>) -> Distribution {
        SPEC.with_borrow(|(_, space)| match space {
            ActionSpace::Discrete(n) => Distribution::Categorical(vec![0.0; *n as usize + 1]),
            ActionSpace::Box(b) => Distribution::Gaussian(Gaussian {
                mean: vec![0.0; b.low.len() + 1],
                log_std: vec![0.0; b.low.len() + 1],
            }),
        })
    }

    fn observe(_reward: f32, _opponent_action: Option<Action>, _done: bool) {}
}

export!(Bad);
