//! `patrol_bad_loop`: `act` loops forever; only fuel or an epoch deadline stops it.
//!
//! A test guest (world `adversary`): `describe`, `fit` (accepts anything and adapts; default
//! obs 1, discrete(2)), `reset` and `observe` behave; only `act` misbehaves, so a test can
//! load it and see the failure on the call.

use std::cell::RefCell;

use exports::patrol::policy::agent::{Action, ActionSpace, Distribution, Guest, Spec};

wit_bindgen::generate!({ path: "../../wit", world: "adversary" });

thread_local! {
    static SPEC: RefCell<(u32, ActionSpace)> = const { RefCell::new((1, ActionSpace::Discrete(2))) };
}

struct Bad;

impl Guest for Bad {
    fn describe() -> Spec {
        SPEC.with_borrow(|(obs_size, space)| Spec {
            name: "bad-loop".into(),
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
        let mut x = 0u64;
        loop {
            // black_box: the loop has an effect the optimiser must keep.
            x = core::hint::black_box(x.wrapping_add(1));
        }
    }

    fn observe(_reward: f32, _opponent_action: Option<Action>, _done: bool) {}
}

export!(Bad);
