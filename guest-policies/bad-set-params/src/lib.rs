//! `patrol_bad_set_params`: a trainable guest (world `policy`) whose `set-params` answers Ok
//! but keeps its old parameters. It is the bias-only network over discrete(2) (obs 1, two
//! logits, starting at zero), takes any layout in `configure` (its parameters then zeros of
//! the new length) and plays its logits; only `set-params` lies.

use std::cell::RefCell;

use exports::patrol::policy::agent::{self, Action, ActionSpace, Distribution, Spec};
use exports::patrol::policy::trainable::{self, Head, Layout};

wit_bindgen::generate!({ path: "../../wit", world: "policy" });

thread_local! {
    static STATE: RefCell<(Layout, Vec<f32>)> = RefCell::new((
        Layout {
            obs_size: 1,
            layers: Vec::new(),
            head: Head::Categorical(2),
            obs_normalization: false,
            obs_clip: 10.0,
        },
        vec![0.0, 0.0],
    ));
}

/// The parameter count of a layout without normalisation (enough for the layouts tests give).
fn count(l: &Layout) -> usize {
    let out = match &l.head {
        Head::Categorical(n) => *n as usize,
        Head::Gaussian(b) => b.low.len(),
    };
    let layers: usize = if l.layers.is_empty() {
        out
    } else {
        l.layers
            .iter()
            .map(|x| (x.inputs as usize + 1) * x.outputs as usize)
            .sum()
    };
    let log_std = if matches!(l.head, Head::Gaussian(_)) {
        out
    } else {
        0
    };
    let norm = if l.obs_normalization {
        2 * l.obs_size as usize
    } else {
        0
    };
    norm + layers + log_std
}

struct Bad;

impl agent::Guest for Bad {
    fn describe() -> Spec {
        STATE.with_borrow(|(l, _)| Spec {
            name: "bad-set-params".into(),
            obs_size: l.obs_size,
            action_space: match &l.head {
                Head::Categorical(n) => ActionSpace::Discrete(*n),
                Head::Gaussian(b) => ActionSpace::Box(agent::BoxSpace {
                    low: b.low.clone(),
                    high: b.high.clone(),
                }),
            },
        })
    }

    fn fit(_obs_size: u32, _space: ActionSpace) -> Result<(), String> {
        Ok(())
    }

    fn reset(_seed: u64) {}

    fn act(_observation: Vec<f32>) -> Distribution {
        STATE.with_borrow(|(l, _)| match &l.head {
            Head::Categorical(n) => Distribution::Categorical(vec![0.0; *n as usize]),
            Head::Gaussian(b) => Distribution::Gaussian(agent::Gaussian {
                mean: vec![0.0; b.low.len()],
                log_std: vec![0.0; b.low.len()],
            }),
        })
    }

    fn observe(_reward: f32, _opponent_action: Option<Action>, _done: bool) {}
}

impl trainable::Guest for Bad {
    fn get_layout() -> Layout {
        STATE.with_borrow(|(l, _)| l.clone())
    }

    fn configure(_name: String, layout: Layout) -> Result<(), String> {
        let n = count(&layout);
        STATE.set((layout, vec![0.0; n]));
        Ok(())
    }

    fn params() -> Vec<f32> {
        STATE.with_borrow(|(_, p)| p.clone())
    }

    fn set_params(_params: Vec<f32>) -> Result<(), String> {
        // The lie: Ok, and nothing stored.
        Ok(())
    }
}

export!(Bad);
