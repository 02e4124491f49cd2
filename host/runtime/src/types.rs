//! Plain host-side mirrors of the WIT types, with serde, so callers never touch the generated
//! bindings and everything prints as JSON.

use serde::{Deserialize, Serialize};

use crate::bindings::exports::patrol::policy::{agent as wit, trainable as wtr};

pub use patrol_spaces::{Action, ActionSpace};

/// A guest's description of itself.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Spec {
    pub name: String,
    pub obs_size: u32,
    pub action_space: ActionSpace,
}

/// The distribution a guest plays, as returned by `act`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Distribution {
    /// Logits over discrete actions.
    Categorical { logits: Vec<f32> },
    /// A diagonal Gaussian.
    Gaussian { mean: Vec<f32>, log_std: Vec<f32> },
    /// A point mass.
    Exact { action: Action },
}

/// The nonlinearity after a layer.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Activation {
    Identity,
    Tanh,
    Relu,
}

/// One fully connected layer.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Layer {
    pub inputs: u32,
    pub outputs: u32,
    pub activation: Activation,
}

/// What the network's last layer means.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Head {
    Categorical { n: u32 },
    Gaussian { low: Vec<f32>, high: Vec<f32> },
}

impl Head {
    /// The head that plays `space`: logits for a discrete space, a Gaussian over a box (the
    /// inverse of [`Layout::action_space`]).
    pub fn for_space(space: &ActionSpace) -> Head {
        match space {
            ActionSpace::Discrete { n } => Head::Categorical { n: *n },
            ActionSpace::Box { low, high } => Head::Gaussian {
                low: low.clone(),
                high: high.clone(),
            },
        }
    }
}

/// A trainable guest's network, enough to rebuild it exactly (see `wit/policy.wit`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Layout {
    pub obs_size: u32,
    pub layers: Vec<Layer>,
    pub head: Head,
    pub obs_normalization: bool,
    pub obs_clip: f32,
}

impl Layout {
    /// The action dimension (box) or the number of logits (categorical).
    pub fn head_size(&self) -> usize {
        match &self.head {
            Head::Categorical { n } => *n as usize,
            Head::Gaussian { low, .. } => low.len(),
        }
    }

    /// The length of the flat parameter vector, in the order the WIT documents (mlp-core's
    /// `segments`, the one definition of that order). Saturates at `usize::MAX` for a layout
    /// too big to [`validate`](Layout::validate).
    pub fn param_count(&self) -> usize {
        self.to_core().param_count()
    }

    /// Checks that the layout describes a network: sizes with checked arithmetic, the first
    /// layer's inputs equal to the observation size, each layer's inputs equal to the
    /// previous outputs, the last outputs equal to the head's, a usable head and clip.
    pub fn validate(&self) -> Result<(), String> {
        self.to_core().validate()
    }

    /// The same layout as `patrol-mlp-core` (the guest's own network code) describes it.
    pub fn to_core(&self) -> patrol_mlp_core::Layout {
        use patrol_mlp_core as core;
        core::Layout {
            obs_size: self.obs_size,
            layers: self
                .layers
                .iter()
                .map(|x| {
                    let act = match x.activation {
                        Activation::Identity => core::Activation::Identity,
                        Activation::Tanh => core::Activation::Tanh,
                        Activation::Relu => core::Activation::Relu,
                    };
                    core::Layer::new(x.inputs, x.outputs, act)
                })
                .collect(),
            head: match &self.head {
                Head::Categorical { n } => core::Head::Categorical(*n),
                Head::Gaussian { low, high } => core::Head::Gaussian {
                    low: low.clone(),
                    high: high.clone(),
                },
            },
            obs_normalization: self.obs_normalization,
            obs_clip: self.obs_clip,
        }
    }

    /// The action space this layout plays.
    pub fn action_space(&self) -> ActionSpace {
        match &self.head {
            Head::Categorical { n } => ActionSpace::Discrete { n: *n },
            Head::Gaussian { low, high } => ActionSpace::Box {
                low: low.clone(),
                high: high.clone(),
            },
        }
    }

    /// A multilayer perceptron: `obs -> hidden... -> head`, with `activation` after each
    /// hidden layer and identity on the output.
    pub fn mlp(obs_size: u32, hidden: &[u32], activation: Activation, head: Head) -> Layout {
        let out = match &head {
            Head::Categorical { n } => *n,
            Head::Gaussian { low, .. } => low.len() as u32,
        };
        let mut layers = Vec::new();
        let mut inputs = obs_size;
        for &h in hidden {
            layers.push(Layer {
                inputs,
                outputs: h,
                activation,
            });
            inputs = h;
        }
        layers.push(Layer {
            inputs,
            outputs: out,
            activation: Activation::Identity,
        });
        Layout {
            obs_size,
            layers,
            head,
            obs_normalization: false,
            obs_clip: 10.0,
        }
    }
}

// ---- conversions from and to the generated bindings ----

impl From<wit::ActionSpace> for ActionSpace {
    fn from(a: wit::ActionSpace) -> Self {
        match a {
            wit::ActionSpace::Discrete(n) => ActionSpace::Discrete { n },
            wit::ActionSpace::Box(b) => ActionSpace::Box {
                low: b.low,
                high: b.high,
            },
        }
    }
}

impl From<&ActionSpace> for wit::ActionSpace {
    fn from(a: &ActionSpace) -> Self {
        match a {
            ActionSpace::Discrete { n } => wit::ActionSpace::Discrete(*n),
            ActionSpace::Box { low, high } => wit::ActionSpace::Box(wit::BoxSpace {
                low: low.clone(),
                high: high.clone(),
            }),
        }
    }
}

impl From<wit::Spec> for Spec {
    fn from(s: wit::Spec) -> Self {
        Spec {
            name: s.name,
            obs_size: s.obs_size,
            action_space: s.action_space.into(),
        }
    }
}

impl From<wit::Action> for Action {
    fn from(a: wit::Action) -> Self {
        match a {
            wit::Action::Discrete(i) => Action::Discrete(i),
            wit::Action::Box(v) => Action::Box(v),
        }
    }
}

impl From<&Action> for wit::Action {
    fn from(a: &Action) -> Self {
        match a {
            Action::Discrete(i) => wit::Action::Discrete(*i),
            Action::Box(v) => wit::Action::Box(v.clone()),
        }
    }
}

impl From<wit::Distribution> for Distribution {
    fn from(d: wit::Distribution) -> Self {
        match d {
            wit::Distribution::Categorical(logits) => Distribution::Categorical { logits },
            wit::Distribution::Gaussian(g) => Distribution::Gaussian {
                mean: g.mean,
                log_std: g.log_std,
            },
            wit::Distribution::Exact(a) => Distribution::Exact { action: a.into() },
        }
    }
}

impl From<wtr::Activation> for Activation {
    fn from(a: wtr::Activation) -> Self {
        match a {
            wtr::Activation::Identity => Activation::Identity,
            wtr::Activation::Tanh => Activation::Tanh,
            wtr::Activation::Relu => Activation::Relu,
        }
    }
}

impl From<Activation> for wtr::Activation {
    fn from(a: Activation) -> Self {
        match a {
            Activation::Identity => wtr::Activation::Identity,
            Activation::Tanh => wtr::Activation::Tanh,
            Activation::Relu => wtr::Activation::Relu,
        }
    }
}

impl From<wtr::Layout> for Layout {
    fn from(l: wtr::Layout) -> Self {
        Layout {
            obs_size: l.obs_size,
            layers: l
                .layers
                .into_iter()
                .map(|x| Layer {
                    inputs: x.inputs,
                    outputs: x.outputs,
                    activation: x.activation.into(),
                })
                .collect(),
            head: match l.head {
                wtr::Head::Categorical(n) => Head::Categorical { n },
                wtr::Head::Gaussian(b) => Head::Gaussian {
                    low: b.low,
                    high: b.high,
                },
            },
            obs_normalization: l.obs_normalization,
            obs_clip: l.obs_clip,
        }
    }
}

impl From<&Layout> for wtr::Layout {
    fn from(l: &Layout) -> Self {
        wtr::Layout {
            obs_size: l.obs_size,
            layers: l
                .layers
                .iter()
                .map(|x| wtr::Layer {
                    inputs: x.inputs,
                    outputs: x.outputs,
                    activation: x.activation.into(),
                })
                .collect(),
            head: match &l.head {
                Head::Categorical { n } => wtr::Head::Categorical(*n),
                Head::Gaussian { low, high } => wtr::Head::Gaussian(wtr::Bounds {
                    low: low.clone(),
                    high: high.clone(),
                }),
            },
            obs_normalization: l.obs_normalization,
            obs_clip: l.obs_clip,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_overflowing_layout_is_invalid_not_small() {
        // 1 -> 2^31 -> 2^32-1 -> 2: the weights overflow u32 and the sum wraps in 32 bits.
        let layout = Layout {
            obs_size: 1,
            layers: vec![
                Layer {
                    inputs: 1,
                    outputs: 1 << 31,
                    activation: Activation::Tanh,
                },
                Layer {
                    inputs: 1 << 31,
                    outputs: u32::MAX,
                    activation: Activation::Tanh,
                },
                Layer {
                    inputs: u32::MAX,
                    outputs: 2,
                    activation: Activation::Identity,
                },
            ],
            head: Head::Categorical { n: 2 },
            obs_normalization: false,
            obs_clip: 10.0,
        };
        assert!(layout.validate().is_err());
        assert!(layout.param_count() > 1 << 40, "{}", layout.param_count());
    }

    #[test]
    fn a_broken_chain_is_named() {
        let mut layout = Layout::mlp(3, &[4], Activation::Tanh, Head::Categorical { n: 2 });
        assert_eq!(layout.validate(), Ok(()));
        layout.layers[1].inputs = 5;
        let e = layout.validate().unwrap_err();
        assert!(
            e.contains("layer 1 has 5 inputs but layer 0 has 4 outputs"),
            "{e}"
        );
        layout.layers[1].inputs = 4;
        layout.layers[0].inputs = 2;
        let e = layout.validate().unwrap_err();
        assert!(e.contains("the observation has 3 values"), "{e}");
    }
}
