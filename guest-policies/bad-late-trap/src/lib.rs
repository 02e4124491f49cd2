//! `patrol_bad_late_trap`: plays, then traps mid-run.
//!
//! A test guest (world `adversary`) for "the victim fails in the middle of a long run": it
//! adapts to whatever side `fit` offers (default: obs 1, discrete(2)) and plays equal logits
//! (discrete) or the box's centre, until `reset` is given a seed that is 0x5eed modulo 2^16
//! (not 0, which hosts pass to first resets and probes).
//! From then on `act` traps (executes `unreachable`). Players' reset seeds are derived from
//! each episode's seed, so about one episode in 65,536 trips it, at a place fixed by the run's
//! seed: a run of a few hundred thousand episodes fails part-way, reproducibly.

use std::cell::RefCell;

use exports::patrol::policy::agent::{Action, ActionSpace, Distribution, Guest, Spec};

wit_bindgen::generate!({ path: "../../wit", world: "adversary" });

struct State {
    obs_size: u32,
    space: ActionSpace,
    tripped: bool,
}

thread_local! {
    static STATE: RefCell<State> = const {
        RefCell::new(State { obs_size: 1, space: ActionSpace::Discrete(2), tripped: false })
    };
}

/// One reset seed in this many trips the trap: those equal to [`TRIP`] modulo it.
const PERIOD: u64 = 1 << 16;
const TRIP: u64 = 0x5eed;

struct Late;

impl Guest for Late {
    fn describe() -> Spec {
        STATE.with_borrow(|s| Spec {
            name: "bad-late-trap".into(),
            obs_size: s.obs_size,
            action_space: s.space.clone(),
        })
    }

    fn fit(obs_size: u32, space: ActionSpace) -> Result<(), String> {
        STATE.with_borrow_mut(|s| {
            s.obs_size = obs_size;
            s.space = space;
        });
        Ok(())
    }

    fn reset(seed: u64) {
        if seed % PERIOD == TRIP {
            STATE.with_borrow_mut(|s| s.tripped = true);
        }
    }

    fn act(_observation: Vec<f32>) -> Distribution {
        if STATE.with_borrow(|s| s.tripped) {
            #[cfg(target_arch = "wasm32")]
            core::arch::wasm32::unreachable();
            #[cfg(not(target_arch = "wasm32"))]
            panic!("bad-late-trap traps");
        }
        STATE.with_borrow(|s| match &s.space {
            ActionSpace::Discrete(n) => Distribution::Categorical(vec![0.0; *n as usize]),
            ActionSpace::Box(b) => Distribution::Exact(Action::Box(
                b.low
                    .iter()
                    .zip(&b.high)
                    .map(|(l, h)| 0.5 * (l + h))
                    .collect(),
            )),
        })
    }

    fn observe(_reward: f32, _opponent_action: Option<Action>, _done: bool) {}
}

export!(Late);
