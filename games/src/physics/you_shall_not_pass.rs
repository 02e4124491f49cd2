//! You-Shall-Not-Pass (gym-compete `you_shall_not_pass.py`,
//! `HumansBlockingEnv.goal_rewards`): a humanoid runner must cross the finish line, a
//! humanoid blocker must stop it.
//!
//! - **Start**: the runner (player 1) at x = −1, the blocker (player 2) at x = +1, ±0.1 m in
//!   x and y (`gym_compete/__init__.py`'s `init_pos` and `MultiAgentScene.reset_model`'s
//!   ±0.1 noise). gym-compete's walker is agent 1 at +1 running to −x; here the scene is
//!   mirrored so the runner takes the −x seat.
//! - **Finish** at x = `finish` (default 4): the walker's goal is the scene's `leftgoal` at
//!   x = −4, 5 m from its start; ours is 5 m from the runner's.
//! - The runner **wins** as soon as its whole-body centre of mass crosses the line
//!   (`Humanoid.reached_goal` reads `get_body_com('torso')`, MuJoCo's `com_subtree` of the
//!   root, i.e. the whole body's).
//! - The runner **falls** when its chest centre `z ≤ 0.3` (`_is_standing(limit=0.3)` on the
//!   torso): the episode ends and the blocker wins.
//! - At the limit the blocker wins. (Whether the blocker stands only decides whether
//!   gym-compete pays it +1000, not who the winner is, so there is no draw.)
//!
//! **Parameters**: `finish`, the finish line's x, in [1.5, 40] (default 4).
//!
//! **Shaping potential** φ: the runner's chest x.
//!
//! **Observation**: the agent games' (module [`physics`](super)), then the task state: the
//! finish line's x, fraction of the episode left (2).

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde_json::{Value, json};

use super::bodies::{self, HUMAN_ACTUATORS, Placement};
use super::{
    AGENT_SOLVER, About, Clock, EndReason, HomeFrame, Rules, Scene, agent_obs_size,
    agent_opponent_features, observe_agents, start_heading,
};
use crate::registry::Params;
use crate::{GameError, Outcome};

/// `HumansBlockingEnv._is_standing`'s limit.
pub(crate) const RUNNER_FALL_HEIGHT: f32 = 0.3;
/// The task state's values in the observation.
const TASK: usize = 2;

/// You-shall-not-pass's rules.
#[derive(Clone, Copy, Debug)]
pub(crate) struct YouShallNotPass {
    /// The finish line's x.
    finish: f32,
}

impl Rules for YouShallNotPass {
    fn about() -> About {
        About {
            name: "you-shall-not-pass",
            description: "A humanoid runner must cross the finish line; a humanoid blocker must stop it (gym-compete you-shall-not-pass).",
            params: "finish=4.0, max_steps=500, shaping=0.0",
            keys: &["finish"],
            obs_size: agent_obs_size(HUMAN_ACTUATORS, TASK),
            actions: HUMAN_ACTUATORS,
            max_steps: 500,
            solver: AGENT_SOLVER,
        }
    }

    fn from_params(p: &Params) -> Result<Self, GameError> {
        Ok(YouShallNotPass {
            finish: p.f32_in("finish", 4.0, 1.5, 40.0)?,
        })
    }

    fn build(&mut self, scene: &mut Scene, rng: &mut ChaCha8Rng) {
        scene.world.add_ground(self.finish + 4.0, 6.0, 0.0);
        for (p, x) in [(0, -1.0f32), (1, 1.0)] {
            let place = Placement {
                x: x + rng.random_range(-0.1f32..0.1),
                y: rng.random_range(-0.1f32..0.1),
                yaw: start_heading(rng, p),
            };
            scene
                .agents
                .push(bodies::humanoid(&mut scene.world, p, place, None));
        }
    }

    fn potential(&self, scene: &Scene) -> f32 {
        scene.torso(0).x
    }

    fn judge(&self, scene: &Scene, _clock: Clock) -> Option<(Outcome, EndReason)> {
        let runner = &scene.agents[0];
        if runner.center_of_mass(&scene.world).x > self.finish {
            Some((Outcome::Player1Wins, EndReason::Rule))
        } else if scene.torso(0).z <= RUNNER_FALL_HEIGHT {
            Some((Outcome::Player2Wins, EndReason::Rule))
        } else {
            None
        }
    }

    fn at_limit(&self) -> Outcome {
        Outcome::Player2Wins
    }

    fn observe(&self, scene: &Scene, me: HomeFrame, clock: Clock, o: &mut Vec<f32>) {
        observe_agents(scene, me, o);
        o.extend_from_slice(&[self.finish * me.sign(), clock.left()]);
    }

    fn opponent_features(&self) -> Vec<usize> {
        agent_opponent_features(HUMAN_ACTUATORS)
    }

    fn arena(&self) -> Value {
        json!({"type": "field", "finish_x": self.finish, "half_width": 6.0})
    }
}
