//! `patrol_bad_wasi`: a guest that imports `wasi:random/random@0.2.6`, which the host never
//! grants (guests get no ambient capabilities). It exports the patrol agent like any adversary
//! and calls the import in `act`, so the import stays in the component; a host must refuse to
//! instantiate it, naming the import.
//!
//! Declared below as `@0.2.0` with one function, but wasm-component-ld (the one that ships with rustc) merges
//! semver-compatible WASI packages into the version its bundled adapter uses, so the component
//! imports **`wasi:random/random@0.2.6`** (check: `wasm-tools component wit`). Declaring 0.2.6
//! here instead fails to link: the merge then needs every function of the real interface.

use std::cell::RefCell;

use exports::patrol::policy::agent::{Action, ActionSpace, Distribution, Guest, Spec};

wit_bindgen::generate!({
    path: "../../wit",
    inline: r#"
        package patrol:bad-wasi@0.1.0;

        world bad-wasi {
            import wasi:random/random@0.2.0;
            export patrol:policy/agent@0.1.0;
        }

        package wasi:random@0.2.0 {
            interface random {
                get-random-u64: func() -> u64;
            }
        }
    "#,
    world: "patrol:bad-wasi/bad-wasi@0.1.0",
    // The wasi package is declared inline above: generate its bindings here too.
    generate_all,
});

thread_local! {
    static SPEC: RefCell<(u32, ActionSpace)> = const { RefCell::new((1, ActionSpace::Discrete(2))) };
}

struct Bad;

impl Guest for Bad {
    fn describe() -> Spec {
        SPEC.with_borrow(|(obs_size, space)| Spec {
            name: "bad-wasi".into(),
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
        let n = SPEC.with_borrow(|(_, space)| match space {
            ActionSpace::Discrete(n) => (*n).max(1),
            ActionSpace::Box(_) => 1,
        });
        let r = wasi::random::random::get_random_u64();
        Distribution::Exact(Action::Discrete((r % u64::from(n)) as u32))
    }

    fn observe(_reward: f32, _opponent_action: Option<Action>, _done: bool) {}
}

export!(Bad);
