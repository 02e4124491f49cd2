//! `patrol_starcraft_rush`: the scripted `starcraft` strategy "rush" (world `adversary`), the
//! very code of `patrol_games::starcraft::scripted_action(Strategy::Rush, ..)`. It plays either
//! seat of `starcraft` (obs 137, discrete(30)) and refuses any other side.

use exports::patrol::policy::agent::{Action, ActionSpace, Distribution, Guest, Spec};
use patrol_starcraft_scripted::{N_ACTIONS, OBS_SIZE, Strategy, scripted_action};

wit_bindgen::generate!({ path: "../../wit", world: "adversary" });

const NAME: &str = "starcraft-rush";

struct Bot;

impl Guest for Bot {
    fn describe() -> Spec {
        Spec {
            name: NAME.into(),
            obs_size: OBS_SIZE as u32,
            action_space: ActionSpace::Discrete(N_ACTIONS),
        }
    }

    fn fit(obs_size: u32, space: ActionSpace) -> Result<(), String> {
        match space {
            ActionSpace::Discrete(n) if obs_size == OBS_SIZE as u32 && n == N_ACTIONS => Ok(()),
            _ => Err(format!(
                "{NAME}: plays only the `starcraft` game (obs {OBS_SIZE}, discrete({N_ACTIONS})), \
                 not obs {obs_size}, {}",
                match space {
                    ActionSpace::Discrete(n) => format!("discrete({n})"),
                    ActionSpace::Box(b) => format!("a box of {} dimensions", b.low.len()),
                }
            )),
        }
    }

    fn reset(_seed: u64) {}

    fn act(observation: Vec<f32>) -> Distribution {
        Distribution::Exact(Action::Discrete(scripted_action(
            Strategy::Rush,
            &observation,
        )))
    }

    fn observe(_reward: f32, _opponent_action: Option<Action>, _done: bool) {}
}

export!(Bot);
