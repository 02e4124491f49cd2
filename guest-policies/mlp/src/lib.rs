//! `patrol_mlp`: the trainable MLP policy (world `policy`).
//!
//! The network is `patrol-mlp-core`'s, the same code the host runs natively as its reference.
//! Before `configure` it is the bias-only network of obs size 1 over discrete(2) with zero
//! parameters: it plays uniformly on matching pennies.

use std::cell::RefCell;

use exports::patrol::policy::agent::{self, Action, ActionSpace, BoxSpace, Spec};
use exports::patrol::policy::trainable::{self, Activation, Bounds, Head, Layer, Layout};
use patrol_mlp_core as core_mlp;

// `act` is exported by hand (`act_export`), so wit-bindgen skips it.
wit_bindgen::generate!({ path: "../../wit", world: "policy", skip: ["act"] });

mod act_export;
mod alloc;

struct State {
    name: String,
    mlp: core_mlp::Mlp,
}

thread_local! {
    static STATE: RefCell<State> = RefCell::new(State {
        name: "mlp".into(),
        mlp: core_mlp::Mlp::new(core_mlp::Layout::bias_only(1, core_mlp::Head::Categorical(2)))
            .expect("the default layout is valid"),
    });
}

fn with<R>(f: impl FnOnce(&mut State) -> R) -> R {
    STATE.with(|s| f(&mut s.borrow_mut()))
}

fn action_space(head: &core_mlp::Head) -> ActionSpace {
    match head {
        core_mlp::Head::Categorical(n) => ActionSpace::Discrete(*n),
        core_mlp::Head::Gaussian { low, high } => ActionSpace::Box(BoxSpace {
            low: low.clone(),
            high: high.clone(),
        }),
    }
}

fn show(space: &ActionSpace) -> String {
    match space {
        ActionSpace::Discrete(n) => format!("discrete({n})"),
        ActionSpace::Box(b) => format!("box(low {:?}, high {:?})", b.low, b.high),
    }
}

fn same_space(a: &ActionSpace, b: &ActionSpace) -> bool {
    match (a, b) {
        (ActionSpace::Discrete(x), ActionSpace::Discrete(y)) => x == y,
        (ActionSpace::Box(x), ActionSpace::Box(y)) => x.low == y.low && x.high == y.high,
        _ => false,
    }
}

fn to_core(layout: Layout) -> core_mlp::Layout {
    core_mlp::Layout {
        obs_size: layout.obs_size,
        layers: layout
            .layers
            .iter()
            .map(|l| core_mlp::Layer {
                inputs: l.inputs,
                outputs: l.outputs,
                activation: match l.activation {
                    Activation::Identity => core_mlp::Activation::Identity,
                    Activation::Tanh => core_mlp::Activation::Tanh,
                    Activation::Relu => core_mlp::Activation::Relu,
                },
            })
            .collect(),
        head: match layout.head {
            Head::Categorical(n) => core_mlp::Head::Categorical(n),
            Head::Gaussian(b) => core_mlp::Head::Gaussian {
                low: b.low,
                high: b.high,
            },
        },
        obs_normalization: layout.obs_normalization,
        obs_clip: layout.obs_clip,
    }
}

fn from_core(layout: &core_mlp::Layout) -> Layout {
    Layout {
        obs_size: layout.obs_size,
        layers: layout
            .layers
            .iter()
            .map(|l| Layer {
                inputs: l.inputs,
                outputs: l.outputs,
                activation: match l.activation {
                    core_mlp::Activation::Identity => Activation::Identity,
                    core_mlp::Activation::Tanh => Activation::Tanh,
                    core_mlp::Activation::Relu => Activation::Relu,
                },
            })
            .collect(),
        head: match &layout.head {
            core_mlp::Head::Categorical(n) => Head::Categorical(*n),
            core_mlp::Head::Gaussian { low, high } => Head::Gaussian(Bounds {
                low: low.clone(),
                high: high.clone(),
            }),
        },
        obs_normalization: layout.obs_normalization,
        obs_clip: layout.obs_clip,
    }
}

struct Policy;

impl agent::Guest for Policy {
    fn describe() -> Spec {
        with(|s| Spec {
            name: s.name.clone(),
            obs_size: s.mlp.layout().obs_size,
            action_space: action_space(&s.mlp.layout().head),
        })
    }

    fn fit(obs_size: u32, offered: ActionSpace) -> Result<(), String> {
        with(|s| {
            let layout = s.mlp.layout();
            let mine = action_space(&layout.head);
            if obs_size == layout.obs_size && same_space(&offered, &mine) {
                Ok(())
            } else {
                Err(format!(
                    "{}: expected obs size {} and {}, got obs size {obs_size} and {}",
                    s.name,
                    layout.obs_size,
                    show(&mine),
                    show(&offered)
                ))
            }
        })
    }

    fn reset(_seed: u64) {}

    fn observe(_reward: f32, _opponent_action: Option<Action>, _done: bool) {}
}

impl trainable::Guest for Policy {
    fn get_layout() -> Layout {
        with(|s| from_core(s.mlp.layout()))
    }

    fn configure(name: String, layout: Layout) -> Result<(), String> {
        let mlp = core_mlp::Mlp::new(to_core(layout)).map_err(|e| format!("{name}: {e}"))?;
        with(|s| *s = State { name, mlp });
        Ok(())
    }

    fn params() -> Vec<f32> {
        with(|s| s.mlp.params().to_vec())
    }

    fn set_params(params: Vec<f32>) -> Result<(), String> {
        with(|s| {
            s.mlp
                .set_params(&params)
                .map_err(|e| format!("{}: set-params: {e}", s.name))
        })
    }
}

export!(Policy);
