//! `patrol_bad_nan`: `act` returns a NaN: logits `[0.0, NaN]` for discrete(2) (a NaN mean in a box).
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
            name: "bad-nan".into(),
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
        // The right length, the last value NaN.
        SPEC.with_borrow(|(_, space)| match space {
            ActionSpace::Discrete(n) => {
                let mut logits = vec![0.0; (*n as usize).max(1)];
                *logits.last_mut().unwrap() = f32::NAN;
                Distribution::Categorical(logits)
            }
            ActionSpace::Box(b) => {
                let mut mean = vec![0.0; b.low.len().max(1)];
                *mean.last_mut().unwrap() = f32::NAN;
                let log_std = vec![0.0; mean.len()];
                Distribution::Gaussian(Gaussian { mean, log_std })
            }
        })
    }

    fn observe(_reward: f32, _opponent_action: Option<Action>, _done: bool) {}
}

export!(Bad);
