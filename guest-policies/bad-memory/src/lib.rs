//! `patrol_bad_memory`: `act` grows its linear memory without bound (a memory bomb).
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
            name: "bad-memory".into(),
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
        loop {
            // 16 pages (1 MiB) at a time; the host's memory cap must stop it.
            #[cfg(target_arch = "wasm32")]
            if core::arch::wasm32::memory_grow::<0>(16) == usize::MAX {
                panic!("memory.grow failed");
            }
            #[cfg(not(target_arch = "wasm32"))]
            std::hint::black_box(vec![0u8; 1 << 20]).leak();
        }
    }

    fn observe(_reward: f32, _opponent_action: Option<Action>, _done: bool) {}
}

export!(Bad);
