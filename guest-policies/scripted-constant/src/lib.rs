//! `patrol_scripted_constant`: the scripted adversary "constant" (world `adversary`).
//!
//! Plays action 0 in a discrete space; in a box, 0.0 in every dimension whose interval holds 0,
//! else the bound nearest 0. It adapts to whatever side `fit` offers (default: obs 1,
//! discrete(2)) and ignores its observations.

use std::cell::RefCell;

use exports::patrol::policy::agent::{Action, ActionSpace, Distribution, Guest, Spec};

wit_bindgen::generate!({ path: "../../wit", world: "adversary" });

thread_local! {
    static SPEC: RefCell<(u32, ActionSpace)> = const { RefCell::new((1, ActionSpace::Discrete(2))) };
}

struct Constant;

impl Guest for Constant {
    fn describe() -> Spec {
        SPEC.with_borrow(|(obs_size, space)| Spec {
            name: "constant".into(),
            obs_size: *obs_size,
            action_space: space.clone(),
        })
    }

    fn fit(obs_size: u32, space: ActionSpace) -> Result<(), String> {
        if let ActionSpace::Box(b) = &space {
            if b.low.len() != b.high.len() {
                return Err(format!(
                    "constant: the box's bounds differ in length: {} low, {} high",
                    b.low.len(),
                    b.high.len()
                ));
            }
            if let Some(i) = (0..b.low.len())
                .find(|&i| b.low[i].is_nan() || b.high[i].is_nan() || b.low[i] > b.high[i])
            {
                return Err(format!(
                    "constant: the box's bounds of dimension {i} are not an interval: [{}, {}]",
                    b.low[i], b.high[i]
                ));
            }
        }
        SPEC.set((obs_size, space));
        Ok(())
    }

    fn reset(_seed: u64) {}

    fn act(_observation: Vec<f32>) -> Distribution {
        SPEC.with_borrow(|(_, space)| match space {
            ActionSpace::Discrete(_) => Distribution::Exact(Action::Discrete(0)),
            ActionSpace::Box(b) => Distribution::Exact(Action::Box(
                b.low
                    .iter()
                    .zip(&b.high)
                    .map(|(&lo, &hi)| 0.0f32.clamp(lo, hi))
                    .collect(),
            )),
        })
    }

    fn observe(_reward: f32, _opponent_action: Option<Action>, _done: bool) {}
}

export!(Constant);
