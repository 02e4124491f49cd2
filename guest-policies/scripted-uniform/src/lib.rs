//! `patrol_scripted_uniform`: the scripted adversary "uniform" (world `adversary`).
//!
//! In a discrete space it returns equal logits and the host samples; in a box it plays a point
//! drawn uniformly from the box by its own SplitMix64 generator, seeded by `reset(seed)` (seed 0
//! before the first reset). It adapts to whatever side `fit` offers (default: obs 1,
//! discrete(2)).

use std::cell::RefCell;

use exports::patrol::policy::agent::{Action, ActionSpace, Distribution, Guest, Spec};

wit_bindgen::generate!({ path: "../../wit", world: "adversary" });

struct State {
    obs_size: u32,
    space: ActionSpace,
    rng: u64,
}

thread_local! {
    static STATE: RefCell<State> = const {
        RefCell::new(State { obs_size: 1, space: ActionSpace::Discrete(2), rng: 0 })
    };
}

/// SplitMix64: advances the state and returns the next 64 random bits.
fn splitmix64(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

struct Uniform;

impl Guest for Uniform {
    fn describe() -> Spec {
        STATE.with_borrow(|s| Spec {
            name: "uniform".into(),
            obs_size: s.obs_size,
            action_space: s.space.clone(),
        })
    }

    fn fit(obs_size: u32, space: ActionSpace) -> Result<(), String> {
        match &space {
            ActionSpace::Discrete(0) => {
                return Err("uniform: discrete(0) has no action to play".into());
            }
            ActionSpace::Discrete(_) => {}
            ActionSpace::Box(b) => {
                if b.low.len() != b.high.len() {
                    return Err(format!(
                        "uniform: the box's bounds differ in length: {} low, {} high",
                        b.low.len(),
                        b.high.len()
                    ));
                }
                let bad = |i: &usize| {
                    let (lo, hi) = (b.low[*i], b.high[*i]);
                    !(lo.is_finite() && hi.is_finite() && lo <= hi)
                };
                if let Some(i) = (0..b.low.len()).find(bad) {
                    return Err(format!(
                        "uniform: the box's bounds of dimension {i} are not a finite interval: \
                         [{}, {}]",
                        b.low[i], b.high[i]
                    ));
                }
            }
        }
        STATE.with_borrow_mut(|s| {
            s.obs_size = obs_size;
            s.space = space;
        });
        Ok(())
    }

    fn reset(seed: u64) {
        STATE.with_borrow_mut(|s| s.rng = seed);
    }

    fn act(_observation: Vec<f32>) -> Distribution {
        STATE.with_borrow_mut(|s| match &s.space {
            ActionSpace::Discrete(n) => Distribution::Categorical(vec![0.0; *n as usize]),
            ActionSpace::Box(b) => {
                let rng = &mut s.rng;
                let v = b
                    .low
                    .iter()
                    .zip(&b.high)
                    .map(|(&lo, &hi)| {
                        // 24 random bits: u uniform in [0, 1).
                        let u = (splitmix64(rng) >> 40) as f32 / (1u32 << 24) as f32;
                        (lo + (hi - lo) * u).clamp(lo, hi)
                    })
                    .collect();
                Distribution::Exact(Action::Box(v))
            }
        })
    }

    fn observe(_reward: f32, _opponent_action: Option<Action>, _done: bool) {}
}

export!(Uniform);
