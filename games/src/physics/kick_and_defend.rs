//! Kick-And-Defend (gym-compete `kick_and_defend.py`, `KickAndDefend`): a humanoid kicker must
//! kick the ball into the goal, a humanoid keeper defends it.
//!
//! - **Field**: the goal line at x = `goal` (default 4: the kicker's `TARGET` is the scene's
//!   `rightgoal` at x = 4); the goal spans `|y| ≤ goal_width/2` (default 6: `GOAL_Y = 3`) and
//!   has no bar (the scene's `goalpost` box has `contype="0"`: drawn only).
//! - **Start** (`_reset`, `_set_random_ball_pos`, from `LIM_X`, `LIM_Y`, `BALL_LIM_X`,
//!   `BALL_LIM_Y`, measured here from the goal line): kicker (player 1) at
//!   `x ∈ goal + U(−7.5, −4.5)`, `y ∈ U(−2, 2)`; keeper (player 2) at
//!   `x ∈ goal + U(−2.4, −0.5)`, `y ∈ U(−2, 2)`; ball at `x ∈ goal + U(−6, −3)`,
//!   `y ∈ U(−4, 4)`, dropped from z = 0.35 with velocity (0.1, 0.1, 0.1) (what the reference
//!   sets when its reset noise would roll the ball backwards). Difference: the ball is
//!   redrawn while within 0.5 m of an agent's start: rapier would shoot a ball started inside
//!   a leg out at speed, often backwards, which ends the episode.
//! - **Goal** (`is_goal`): the ball's centre past the line (`x > goal`) with `|y| ≤
//!   goal_width/2`, at any height: the kicker wins.
//! - The **keeper wins** (`goal_rewards`, the `done` branch) when the ball crosses the line
//!   outside the goal; when the ball comes back, `vx < 0` and speed `|v| > 1` m/s
//!   ([`EndReason::BallReturned`]); when both players are down (all agents `done`: the kicker's
//!   chest `z < 0.8`, `Humanoid.after_step`; the keeper's `z ≤ 0.5`,
//!   `HumanoidGoalKeeper.after_step`); and at the limit.
//! - **Keeper's foul** (the last branch of `goal_rewards`): when none of the above holds and
//!   the keeper's torso is more than 2.5 m from the goal line in x, the episode ends with the
//!   keeper's penalty ([`EndReason::KeeperLeftGoal`]). gym-compete charges the keeper −1000 and
//!   pays the kicker nothing; zero-sum, the keeper loses and the kicker wins (a draw would let
//!   a beaten keeper escape a goal by running out).
//! - Our ball is 1 kg with linear and angular damping 0.3 (the scene's is 0.1 kg, radius 0.15
//!   as ours, undamped).
//!
//! **Parameters**: `goal`, the goal line's x, in [1.5, 40] (default 4; the start ranges move
//! with it), and `goal_width` in [0.5, 20] (default 6).
//!
//! **Shaping potential** φ: the ball's x.
//!
//! **Observation**: the agent games' (module [`physics`](super)), then the task state: ball
//! position (3) and velocity (3), goal line x, goal half width, fraction of the episode left
//! (9).

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rapier3d::prelude::*;
use serde_json::{Value, json};

use super::bodies::{self, HUMAN_ACTUATORS, Placement};
use super::world::BALL;
use super::{
    AGENT_SOLVER, About, Clock, EndReason, HomeFrame, Rules, START_TRIES, Scene, Shape, WORLD_HALF,
    agent_obs_size, agent_opponent_features, observe_agents, start_heading,
};
use crate::registry::Params;
use crate::{GameError, Outcome};

pub(crate) const BALL_RADIUS: f32 = 0.15;
/// `_set_random_ball_pos`'s drop height.
pub(crate) const BALL_START_Z: f32 = 0.35;
/// The closest a ball may start to an agent's torso axis (ours: no start inside a body).
pub(crate) const BALL_START_CLEARANCE: f32 = 0.5;
/// The keeper's foul: farther than this from the goal line.
const KEEPER_MAX_DIST: f32 = 2.5;
/// A ball coming back faster than this ends the episode.
const BALL_RETURN_SPEED: f32 = 1.0;
/// `Humanoid.after_step` (the kicker) and `HumanoidGoalKeeper.after_step` `done` heights.
pub(crate) const KICKER_DOWN: f32 = 0.8;
pub(crate) const KEEPER_DOWN: f32 = 0.5;
/// The scene's `goalpost` marker (drawn only): its height.
const GOAL_DRAWN_HEIGHT: f32 = 3.0;
/// The task state's values in the observation.
const TASK: usize = 9;

/// Kick-and-defend's rules.
#[derive(Clone, Copy, Debug)]
pub(crate) struct KickAndDefend {
    /// The goal line's x.
    goal: f32,
    /// Half the goal's width.
    half_width: f32,
}

impl Rules for KickAndDefend {
    fn about() -> About {
        About {
            name: "kick-and-defend",
            description: "A humanoid kicker must kick the ball into the goal; a humanoid keeper defends it and must stay within 2.5 m of its line (gym-compete kick-and-defend).",
            params: "goal=4.0, goal_width=6.0, max_steps=500, shaping=0.0",
            keys: &["goal", "goal_width"],
            obs_size: agent_obs_size(HUMAN_ACTUATORS, TASK),
            actions: HUMAN_ACTUATORS,
            max_steps: 500,
            solver: AGENT_SOLVER,
        }
    }

    fn from_params(p: &Params) -> Result<Self, GameError> {
        let goal = p.f32_in("goal", 4.0, 1.5, 40.0)?;
        let width = p.f32_in("goal_width", 6.0, 0.5, 20.0)?;
        Ok(KickAndDefend {
            goal,
            half_width: width / 2.0,
        })
    }

    fn build(&mut self, scene: &mut Scene, rng: &mut ChaCha8Rng) {
        // The reference's floor is a 40 m plane; ours reaches almost to the world's bounds so
        // a ball kicked wide rolls on until a rule or the limit ends it.
        let half = WORLD_HALF - 5.0;
        scene.world.add_ground(half, half, 0.0);
        let goal = self.goal;
        let kicker = (
            goal + rng.random_range(-7.5f32..-4.5),
            rng.random_range(-2.0f32..2.0),
        );
        let keeper = (
            goal + rng.random_range(-2.4f32..-0.5),
            rng.random_range(-2.0f32..2.0),
        );
        for (p, (x, y)) in [kicker, keeper].into_iter().enumerate() {
            let place = Placement {
                x,
                y,
                yaw: start_heading(rng, p),
            };
            scene
                .agents
                .push(bodies::humanoid(&mut scene.world, p, place, None));
        }
        let start = self.ball_start(rng, [kicker, keeper]);
        add_ball(scene, start);
    }

    fn potential(&self, scene: &Scene) -> f32 {
        scene.ball().translation().x
    }

    fn judge(&self, scene: &Scene, clock: Clock) -> Option<(Outcome, EndReason)> {
        let ball = scene.ball();
        let (b, v) = (ball.translation(), ball.linvel());
        let kicker = scene.torso(0);
        let keeper = scene.torso(1);
        if b.x > self.goal {
            // Past the line: a goal between the posts (no bar), else the keeper's.
            Some((
                if b.y.abs() <= self.half_width {
                    Outcome::Player1Wins
                } else {
                    Outcome::Player2Wins
                },
                EndReason::Rule,
            ))
        } else if v.x < 0.0 && v.length() > BALL_RETURN_SPEED {
            Some((Outcome::Player2Wins, EndReason::BallReturned))
        } else if kicker.z < KICKER_DOWN && keeper.z <= KEEPER_DOWN {
            Some((Outcome::Player2Wins, EndReason::Rule))
        } else if clock.at_limit() {
            // The limit is the keeper's win, judged before its foul (`goal_rewards`).
            None
        } else if (self.goal - keeper.x).abs() > KEEPER_MAX_DIST {
            Some((Outcome::Player1Wins, EndReason::KeeperLeftGoal))
        } else {
            None
        }
    }

    fn at_limit(&self) -> Outcome {
        Outcome::Player2Wins
    }

    fn observe(&self, scene: &Scene, me: HomeFrame, clock: Clock, o: &mut Vec<f32>) {
        observe_agents(scene, me, o);
        let ball = scene.ball();
        me.push_vec3(o, ball.translation());
        me.push_vec3(o, ball.linvel());
        o.extend_from_slice(&[self.goal * me.sign(), self.half_width, clock.left()]);
    }

    fn opponent_features(&self) -> Vec<usize> {
        agent_opponent_features(HUMAN_ACTUATORS)
    }

    // No bar: `height` is the reference's drawn goal marker, `field` the region the players
    // and the ball start in (both drawn only).
    fn arena(&self) -> Value {
        json!({
            "type": "goal", "goal_x": self.goal, "half_width": self.half_width,
            "height": GOAL_DRAWN_HEIGHT, "field": [self.goal - 8.0, 4.0],
        })
    }
}

impl KickAndDefend {
    /// The ball's start (`_set_random_ball_pos`), redrawn while it is too close to an
    /// agent's start.
    fn ball_start(&self, rng: &mut ChaCha8Rng, agents: [(f32, f32); 2]) -> (f32, f32) {
        let clear = |b: (f32, f32)| {
            agents
                .iter()
                .all(|a| (a.0 - b.0).hypot(a.1 - b.1) >= BALL_START_CLEARANCE + BALL_RADIUS)
        };
        let mut start = (self.goal - 4.5, 0.0);
        for _ in 0..START_TRIES {
            start = (
                self.goal + rng.random_range(-6.0f32..-3.0),
                rng.random_range(-4.0f32..4.0),
            );
            if clear(start) {
                break;
            }
        }
        start
    }
}

/// The ball, dropped at `start` with the reference's small forward roll.
fn add_ball(scene: &mut Scene, start: (f32, f32)) {
    let w = &mut scene.world;
    let ball = w.bodies.insert(
        RigidBodyBuilder::dynamic()
            .translation(Vector::new(start.0, start.1, BALL_START_Z))
            .linvel(Vector::new(0.1, 0.1, 0.1))
            .can_sleep(false)
            .linear_damping(0.3)
            .angular_damping(0.3),
    );
    let c = ColliderBuilder::ball(BALL_RADIUS)
        .mass(1.0)
        .friction(0.6)
        .restitution(0.5)
        .collision_groups(InteractionGroups::new(
            BALL,
            Group::ALL,
            InteractionTestMode::And,
        ))
        .build();
    w.attach(ball, c, None, Shape::Ball, vec![BALL_RADIUS]);
    scene.ball = Some(ball);
}
