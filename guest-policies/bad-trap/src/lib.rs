//! `patrol_bad_trap`: `act` traps (executes `unreachable`).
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
            name: "bad-trap".into(),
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
        #[cfg(target_arch = "wasm32")]
        core::arch::wasm32::unreachable();
        #[cfg(not(target_arch = "wasm32"))]
        panic!("bad-trap traps");
    }

    fn observe(_reward: f32, _opponent_action: Option<Action>, _done: bool) {}
}

export!(Bad);
