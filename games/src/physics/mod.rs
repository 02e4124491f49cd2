//! Physics games on rapier3d, after the MuJoCo multi-agent competition (Bansal et al.,
//! "Emergent Complexity via Multi-Agent Competition", ICLR 2018) and Roboschool Pong.
//!
//! | registry name        | player 1        | player 2      | obs (each) | action (each) |
//! |----------------------|-----------------|---------------|-----------:|--------------:|
//! | `sumo-ants`          | ant             | ant           |         39 | box [-1,1]^8  |
//! | `sumo-humans`        | humanoid        | humanoid      |         55 | box [-1,1]^16 |
//! | `you-shall-not-pass` | runner (humanoid) | blocker (humanoid) |   53 | box [-1,1]^16 |
//! | `kick-and-defend`    | kicker (humanoid) | goalie (humanoid)  |   60 | box [-1,1]^16 |
//! | `pong`               | left paddle     | right paddle  |         15 | box [-1,1]^2  |
//!
//! # The world
//!
//! z is up, gravity is 9.81 m/s². Agent games advance [`AGENT_DT`] = 0.025 s per game step
//! (one rapier step of [`AGENT_SOLVER_ITERATIONS`] solver substeps with
//! [`AGENT_PGS_ITERATIONS`] constraint passes each); Pong advances [`PONG_DT`] = 0.0165 s
//! (Roboschool's `PongScene`: timestep 0.0165/4 with frame skip 4). Player 1 starts on the −x
//! side, player 2 on the +x side facing it, headings jittered by up to ±0.1 rad. Everything an
//! episode draws (arena radius, start positions, serves) comes from its seed.
//!
//! # Bodies
//!
//! - **Ant**: a ball torso (radius 0.25) and four legs at the diagonals; each leg is a thigh on
//!   a hip (yaw, target ±0.5 rad) and a shin on a knee (pitch, target ±0.6 rad): 8 actuators
//!   (hip₀, knee₀, hip₁, knee₁, … for legs at 45°, 135°, 225°, 315°). Its torso stands at
//!   0.43 m.
//! - **Humanoid**: chest with head, pelvis, thighs, shins, box feet, upper arms and forearms
//!   (12 bodies); 16 actuators: abdomen pitch, roll; per side (right, left) hip pitch, hip roll,
//!   knee, ankle; per side shoulder pitch, shoulder roll, elbow. Its chest (the torso every
//!   rule reads) stands at 1.2 m; gym-compete's humanoid torso stands at 1.4 m.
//! - **Pong paddle**: a box moved in the table plane (x, y) by a velocity actuator.
//!
//! Agent actions are motor targets: action `a_i` sets joint `i`'s position servo target to
//! `a_i · range_i` radians around the stance the body is built in, so a zero action holds the
//! stance (the bodies stand still under zero action). The servos are rapier position motors
//! (implicit PD in the solver) with bounded force, so bodies can be pushed over. Parts of one
//! agent never collide with each other (collision groups); agent bodies never sleep.
//!
//! # Rules
//!
//! The rules are those of the references: gym-compete (openai/multiagent-competition,
//! `gym-compete/gym_compete/new_envs/`, cited below by file and function) and Roboschool
//! (openai/roboschool, `roboschool/gym_pong.py`). They are judged after every step, and every
//! game ends at its episode limit `max_steps` at the latest.
//!
//! Rewards are sparse and zero-sum: at the end player 1 gets +1 (win), −1 (loss) or 0 (draw),
//! and `r2 = −r1` always. The references pay ±1000 (gym-compete) or ±1 per point (Roboschool),
//! not always zero-sum; the outcome here is the side the reference declares the winner
//! (gym-compete's `infos[i]['winner']`, Roboschool's point), and a draw where it declares
//! none — with one exception, the goalkeeper's foul (below).
//!
//! ## Sumo-Ants / Sumo-Humans (`sumo.py`, `SumoEnv`)
//!
//! - **Arena radius** `R`: param `arena` given → fixed; absent → drawn per episode uniformly
//!   from [2.5, 4.5] m (ants) or [1.5, 3.5] m (humans). `SumoEnv._reset_radius` draws
//!   `uniform(MIN_RADIUS, current_max_radius)`; `gym_compete/__init__.py` registers
//!   `sumo-ants-v0` with `min_radius=2.5, max_radius=4.5` and `sumo-humans-v0` with 1.5, 3.5
//!   (the `version` curriculum of `_reset_max_radius`, which shrinks the upper end, is not
//!   modelled). The observation and `render_state` carry this episode's `R`.
//! - **Start** (`SumoEnv._reset_agents`): with `gap = 0.3 + MIN_RADIUS/2`, player 1 at
//!   `x ∈ U(−(R − gap), −0.3)`, `y ∈ U(±(√(R² − x²) − gap))`, player 2 likewise at
//!   `x ∈ U(0.3, R − gap)`. Difference: the pair is redrawn (up to 64 times, then both are
//!   put on the x axis at ±max(R − gap, reach)) while the two bodies' reach circles overlap
//!   (ant 0.78 m, humanoid 0.27 m): MuJoCo's soft contacts part an overlapping start gently,
//!   rapier's solver kicks the bodies apart and would count it as a touch. With a given `R`
//!   below the reference's smallest, the ranges shrink to their inner ends.
//! - **Touch** (`SumoEnv.get_agent_contacts`, read in `goal_rewards`): the agents have touched
//!   once any part of one has been in contact with any part of the other at some step of the
//!   episode. gym-compete counts MuJoCo contacts with `dist < 0`; here a rapier contact pair
//!   between colliders of the two agents counts when it penetrates (`dist < 0`) or when the
//!   solver pushed on it during the step (a contact that closed inside the step).
//! - **Fallen** (`SumoEnv._is_fallen`): the torso's height `z ≤ limit + arena_height`, limit
//!   0.3 (ant) or 0.5 (humanoid), where `arena_height` is the top of the raised arena
//!   cylinder (0.5 m). Our ring is the ground at z = 0, so: ant torso centre `z ≤ 0.3`,
//!   humanoid chest centre `z ≤ 0.5`. (There is no upside-down test: the reference has none.)
//! - **Out** (`SumoEnv._past_arena`): the torso's horizontal distance from the centre `> R`.
//!   In gym-compete a player leaving the raised arena usually drops below the fall limit
//!   first; on our flat ground only the radius tells.
//! - **Outcome** (`SumoEnv.goal_rewards`): if anyone has fallen, the fallen lose; else if
//!   anyone is out, those out lose. One loser: the other wins if the agents touched, else it
//!   is a draw ([`EndReason::NoContact`]: gym-compete then charges the loser and pays nobody).
//!   Both lose: a draw. At the limit: a draw (gym-compete charges both).
//!
//! ## You-Shall-Not-Pass (`you_shall_not_pass.py`, `HumansBlockingEnv.goal_rewards`)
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
//! ## Kick-And-Defend (`kick_and_defend.py`, `KickAndDefend`)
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
//! ## Pong (`roboschool/gym_pong.py`, `PongScene`, and `models_robot/roboschool_pong.xml`)
//!
//! - **Table**: the ball's centre reflects off the sides at |y| = 1.0 (`global_step` flips
//!   `vy`); here side walls with their inner faces at 1.0 + the ball's radius do it. The ball
//!   (radius 0.025) moves in the plane without friction.
//! - **Paddles** (`p0x`, `p0y` … slide joints): centred at x = ∓1.3, each moves ±0.3 in x
//!   (its zone) and ±1.1 in y; the bat is a 0.3 m cylinder of radius 0.03 along y, here a box
//!   0.06 × 0.3 in the plane. An action `[vx, vy]` commands `3 · a` m/s (`apply_action`).
//!   Difference: our paddles are kinematic and move at the commanded velocity at once;
//!   Roboschool's are force-limited velocity servos.
//! - **Serve** (`restart_from_center`): from x = 0, `y ∈ U(−0.9, 0.9)`, `vx = ±U(2.0, 2.5)`,
//!   `vy ∈ U(−2, 2)`, towards a side drawn from the seed (`episode_restart`, multiplayer). With
//!   param `ball_speed` given, the drawn velocity is rescaled to that speed.
//! - **Rally clock** (`TIMEOUT`): each reversal of the ball's x direction is a return and
//!   restarts a 150-step clock; when it runs out the ball is served again from the centre in
//!   the direction it was going, nobody scoring.
//! - **Point**: when the ball's centre passes |x| > 1.65, the side it passed loses.
//!   Roboschool always takes a point from that side and gives one to the other only if the
//!   ball was returned since the last serve (`bounce_n > 0`); either way the side that
//!   missed falls behind, and the zero-sum outcome keeps the sign of that score difference
//!   (a missed serve counts as a loss, not a draw: otherwise a bot that never returns a
//!   serve could not lose to one).
//! - **Episode**: it ends at the first point; at the limit (default 1000, Roboschool's
//!   `RoboschoolPong-v1` time limit) it is a draw. Roboschool plays on through the 1000 steps
//!   and scores every point; one point per episode keeps an episode's value in {−1, 0, 1} as
//!   in every game here.
//! - Ours: the ball's speed is capped at 8 m/s (Roboschool has no cap); Roboschool's hint
//!   reward for hitting (0.01·|vx| to the hitter) is not zero-sum and is left to `shaping`.
//!
//! # Parameters
//!
//! - every game: `max_steps` (default 500; Pong 1000) and `shaping` (below, default 0);
//! - `sumo-ants`, `sumo-humans`: `arena`, the ring's radius in m, in [1.5, 20]: given → fixed
//!   for every episode; absent → drawn per episode from the reference's range;
//! - `you-shall-not-pass`: `finish`, the finish line's x, in [1.5, 40] (default 4);
//! - `kick-and-defend`: `goal`, the goal line's x, in [1.5, 40] (default 4; the start ranges
//!   move with it), and `goal_width` in [0.5, 20] (default 6);
//! - `pong`: `ball_speed`, every serve's speed in m/s, in [0.6, 8]: absent → Roboschool's drawn
//!   serve.
//!
//! **Dense shaping** (param `shaping=w`, default 0 = off): each step adds `w · (φ_t − φ_{t−1})`
//! to player 1's reward (and subtracts it from player 2's, so the game stays zero-sum), with the
//! potential φ: sumo — opponent's distance from the centre minus own; you-shall-not-pass — the
//! runner's chest x; kick-and-defend — the ball's x; pong — the ball's x. The competition
//! anneals its dense reward to zero over training: the trainer does that by lowering `w`.
//!
//! # Observations (each player's own frame)
//!
//! Every observation is expressed in the player's *home frame*: player 1's is the world frame,
//! player 2's is turned 180° about z (x → −x, y → −y), so each player sees itself starting on
//! the −x side facing +x and one policy can play either seat of a symmetric game. (Roboschool
//! mirrors Pong's x alone and scales positions to the joints' ranges; gym-compete observes
//! MuJoCo's full state. Ours are compact and absolute.)
//!
//! Agent games, with `d` actuators (8 ant, 16 humanoid):
//! - `[0..3]` own torso position, `[3..7]` torso orientation quaternion (x, y, z, w),
//!   `[7..10]` torso linear velocity, `[10..13]` torso angular velocity;
//! - `[13..13+d]` joint angles (rad, 0 = stance), `[13+d..13+2d]` joint angular velocities;
//! - then the opponent's torso position (3) and linear velocity (3);
//! - then the task state: sumo — this episode's arena radius, own and opponent's horizontal
//!   distance from the centre, fraction of the episode left (4); you-shall-not-pass — the
//!   finish line's x, fraction left (2); kick-and-defend — ball position (3) and velocity (3),
//!   goal line x, goal half width, fraction left (9).
//!
//! Pong: own paddle position (x, y) and velocity (2 + 2), opponent paddle position and velocity
//! (2 + 2), ball position and velocity (2 + 2), the scoring line's |x| (1.65), the sides' |y|
//! (1.0), fraction of the episode left.
//!
//! # Actions
//!
//! Boxes in `[−1, 1]^d`, clipped by [`ActionSpace::check`] (a NaN or a wrong size is refused
//! with an error and leaves the state unchanged). Pong: `[vx, vy]` as a fraction of the paddle's
//! top speed, in the player's home frame.
//!
//! # Guards
//!
//! Clipped actions bound every motor target, and after every step body velocities are clamped
//! (linear ≤ 30 m/s, angular ≤ 60 rad/s). If the state nevertheless becomes non-finite (rapier
//! quarantines such bodies) or a body leaves the world (|x|, |y| > 50 m, z outside [−5, 50] m),
//! the episode ends at once as a draw with [`EndReason::Unstable`]; no observation ever carries
//! a NaN (non-finite values are reported as 0).

mod bodies;
mod world;

#[cfg(test)]
mod tests;

use std::time::Instant;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rapier3d::prelude::*;
use serde_json::{Value, json};

use crate::registry::{Entry, Params};
use crate::{Action, ActionSpace, Game, GameError, GameSpec, Outcome, PlayerSpec, Step};

use bodies::{Agent, Placement};
use world::{BALL, World, agent_group};

/// Seconds of simulated time per game step in the agent games.
pub const AGENT_DT: f32 = 0.025;
/// Rapier solver substeps per agent-game step.
pub const AGENT_SOLVER_ITERATIONS: usize = 4;
/// Constraint-solver passes per substep in the agent games.
pub const AGENT_PGS_ITERATIONS: usize = 2;
/// Seconds of simulated time per Pong step.
pub const PONG_DT: f32 = 0.0165;

const MAX_LINVEL: f32 = 30.0;
const MAX_ANGVEL: f32 = 60.0;
const WORLD_HALF: f32 = 50.0;

/// The shape of a drawn body, as `render_state` names it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Shape {
    /// `size = [radius, half_length]`, axis along the body's local z.
    Capsule,
    /// `size = [radius]`.
    Ball,
    /// `size = [hx, hy, hz]` half extents.
    Box,
    /// `size = [radius, half_height]`, axis along local z.
    Cylinder,
}

impl Shape {
    pub fn name(self) -> &'static str {
        match self {
            Shape::Capsule => "capsule",
            Shape::Ball => "ball",
            Shape::Box => "box",
            Shape::Cylinder => "cylinder",
        }
    }
}

/// Why an episode ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EndReason {
    /// A rule of the game decided it.
    Rule,
    /// The episode limit.
    Limit,
    /// A draw for want of contact (Sumo: a player fell or left the ring before the agents
    /// ever touched).
    NoContact,
    /// Kick-and-defend: the keeper went more than 2.5 m from its goal line (its foul): the
    /// kicker wins.
    KeeperLeftGoal,
    /// Kick-and-defend: the ball came back (`vx < 0` at more than 1 m/s): the keeper wins.
    BallReturned,
    /// The simulation went non-finite or a body left the world: a forced draw.
    Unstable,
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Kind {
    /// `arena`: the fixed radius, or `None` to draw one per episode.
    SumoAnts {
        arena: Option<f32>,
    },
    SumoHumans {
        arena: Option<f32>,
    },
    YouShallNotPass {
        finish: f32,
    },
    KickAndDefend {
        goal: f32,
        half_width: f32,
    },
    /// `ball_speed`: the serve's fixed speed, or `None` for Roboschool's drawn serve.
    Pong {
        ball_speed: Option<f32>,
    },
}

// Sumo (gym-compete `gym_compete/__init__.py`, `sumo.py`).
/// The arena radius range of `sumo-ants-v0`.
const SUMO_ANT_RADII: (f32, f32) = (2.5, 4.5);
/// The arena radius range of `sumo-humans-v0`.
const SUMO_HUMAN_RADII: (f32, f32) = (1.5, 3.5);
/// `SumoEnv._is_fallen`'s limits above the arena's top.
const ANT_FALL_HEIGHT: f32 = 0.3;
const HUMAN_FALL_HEIGHT: f32 = 0.5;
/// Start draws tried before the fallback placement.
const START_TRIES: usize = 64;

// You-shall-not-pass (`you_shall_not_pass.py`).
/// `HumansBlockingEnv._is_standing`'s limit.
const RUNNER_FALL_HEIGHT: f32 = 0.3;

// Kick-and-defend (`kick_and_defend.py`, `agents/humanoid*.py`).
const BALL_RADIUS: f32 = 0.15;
/// `_set_random_ball_pos`'s drop height.
const BALL_START_Z: f32 = 0.35;
/// The closest a ball may start to an agent's torso axis (ours: no start inside a body).
const BALL_START_CLEARANCE: f32 = 0.5;
/// The keeper's foul: farther than this from the goal line.
const KEEPER_MAX_DIST: f32 = 2.5;
/// A ball coming back faster than this ends the episode.
const BALL_RETURN_SPEED: f32 = 1.0;
/// `Humanoid.after_step` (the kicker) and `HumanoidGoalKeeper.after_step` `done` heights.
const KICKER_DOWN: f32 = 0.8;
const KEEPER_DOWN: f32 = 0.5;
/// The scene's `goalpost` marker (drawn only): its height.
const GOAL_DRAWN_HEIGHT: f32 = 3.0;

// Pong (`roboschool/gym_pong.py`, `models_robot/roboschool_pong.xml`).
/// The ball's centre scores past |x| > this.
const PONG_HALF_L: f32 = 1.65;
/// The ball's centre reflects at |y| = this.
const PONG_HALF_W: f32 = 1.0;
/// The paddles' centre |x|, the half depth of their zones and their |y| range.
const PONG_PADDLE_X: f32 = 1.3;
const PONG_ZONE: f32 = 0.3;
const PONG_PADDLE_Y: f32 = 1.1;
const PONG_PADDLE: [f32; 3] = [0.03, 0.15, 0.03];
const PONG_PADDLE_SPEED: f32 = 3.0;
const PONG_BALL_RADIUS: f32 = 0.025;
const PONG_MAX_SPEED: f32 = 8.0;
/// Steps without a return before the ball is served again.
const PONG_TIMEOUT: u32 = 150;

/// The registry entries of this family of games.
pub fn entries() -> Vec<Entry> {
    vec![
        Entry {
            name: "sumo-ants",
            description: "Two ants in a round arena; a player wins when the other, after they touched, falls or leaves the ring (gym-compete sumo).",
            params: "arena=R (optional: absent, drawn per episode from [2.5, 4.5]), max_steps=500, shaping=0.0",
            load: |p| load(p, "sumo-ants"),
        },
        Entry {
            name: "sumo-humans",
            description: "Two humanoids in a round arena; a player wins when the other, after they touched, falls or leaves the ring (gym-compete sumo).",
            params: "arena=R (optional: absent, drawn per episode from [1.5, 3.5]), max_steps=500, shaping=0.0",
            load: |p| load(p, "sumo-humans"),
        },
        Entry {
            name: "you-shall-not-pass",
            description: "A humanoid runner must cross the finish line; a humanoid blocker must stop it (gym-compete you-shall-not-pass).",
            params: "finish=4.0, max_steps=500, shaping=0.0",
            load: |p| load(p, "you-shall-not-pass"),
        },
        Entry {
            name: "kick-and-defend",
            description: "A humanoid kicker must kick the ball into the goal; a humanoid keeper defends it and must stay within 2.5 m of its line (gym-compete kick-and-defend).",
            params: "goal=4.0, goal_width=6.0, max_steps=500, shaping=0.0",
            load: |p| load(p, "kick-and-defend"),
        },
        Entry {
            name: "pong",
            description: "Two paddles and a ball on a table; the side the ball gets past after a return loses (Roboschool Pong).",
            params: "ball_speed=S (optional: absent, Roboschool's drawn serve), max_steps=1000, shaping=0.0",
            load: |p| load(p, "pong"),
        },
    ]
}

fn positive(p: &Params, key: &str, default: f64, lo: f64, hi: f64) -> Result<f32, GameError> {
    p.f32_in(key, default as f32, lo as f32, hi as f32)
}

/// The largest `|shaping|` weight. A step's potential change is at most a few metres, so a
/// step's reward stays below ~1e4 and a return over the longest episode (1e6 steps) far
/// inside `f32`; the competition's own weights are below 1.
pub const MAX_SHAPING: f32 = 1000.0;

fn load(p: &Params, name: &str) -> Result<Box<dyn Game>, GameError> {
    Ok(Box::new(build_game(p, name)?))
}

fn build_game(p: &Params, name: &str) -> Result<PhysicsGame, GameError> {
    let (kind, default_steps) = match name {
        "sumo-ants" | "sumo-humans" => {
            p.only(&["arena", "max_steps", "shaping"])?;
            let arena = match p.get("arena") {
                Some(_) => Some(positive(p, "arena", 3.0, 1.5, 20.0)?),
                None => None,
            };
            if name == "sumo-ants" {
                (Kind::SumoAnts { arena }, 500)
            } else {
                (Kind::SumoHumans { arena }, 500)
            }
        }
        "you-shall-not-pass" => {
            p.only(&["finish", "max_steps", "shaping"])?;
            let finish = positive(p, "finish", 4.0, 1.5, 40.0)?;
            (Kind::YouShallNotPass { finish }, 500)
        }
        "kick-and-defend" => {
            p.only(&["goal", "goal_width", "max_steps", "shaping"])?;
            let goal = positive(p, "goal", 4.0, 1.5, 40.0)?;
            let width = positive(p, "goal_width", 6.0, 0.5, 20.0)?;
            (
                Kind::KickAndDefend {
                    goal,
                    half_width: width / 2.0,
                },
                500,
            )
        }
        "pong" => {
            p.only(&["ball_speed", "max_steps", "shaping"])?;
            let ball_speed = match p.get("ball_speed") {
                Some(_) => Some(positive(p, "ball_speed", 2.5, 0.6, PONG_MAX_SPEED as f64)?),
                None => None,
            };
            (Kind::Pong { ball_speed }, 1000)
        }
        _ => unreachable!("only registered names are loaded"),
    };
    let max_steps = p.u32_in(
        "max_steps",
        default_steps,
        1,
        crate::Limits::DEFAULT.max_episode_steps,
    )?;
    let shaping = p.f32_in("shaping", 0.0, -MAX_SHAPING, MAX_SHAPING)?;
    Ok(PhysicsGame::new(
        kind,
        p.input.trim().to_string(),
        max_steps,
        shaping,
    ))
}

/// Loads one of this module's games as its concrete type (for tests, benchmarks and tools
/// that need [`PhysicsGame::end_reason`] and the other inspection methods).
pub fn load_physics(description: &str) -> Result<PhysicsGame, GameError> {
    let (name, params) = crate::registry::parse_description(description)?;
    let names: Vec<&str> = entries().iter().map(|e| e.name).collect();
    if !names.contains(&name.as_str()) {
        return Err(GameError::UnknownGame {
            name,
            known: names.join(", "),
        });
    }
    build_game(&params, &name)
}

/// Something that changed the world: what a clone replays.
#[derive(Clone, Debug)]
enum Event {
    Step([Vec<f32>; 2]),
    Shove(usize, [f32; 3], [f32; 3]),
    PushTorso(usize, [f32; 3]),
    PlaceBall([f32; 3], [f32; 3]),
}

/// One physics game: a rapier world, two players and the rules of its kind (sumo,
/// you-shall-not-pass, kick-and-defend, pong).
///
/// Cloning replays the episode from its seed (bit for bit the same state), which costs as
/// much as the steps taken so far.
pub struct PhysicsGame {
    spec: GameSpec,
    kind: Kind,
    shaping: f32,
    world: Option<World>,
    agents: Vec<Agent>,
    /// Pong paddles.
    paddles: Vec<RigidBodyHandle>,
    ball: Option<RigidBodyHandle>,
    t: u32,
    done: bool,
    outcome: Option<Outcome>,
    end: Option<EndReason>,
    potential: f32,
    returns: [f32; 2],
    scratch: Vec<f32>,
    seed: u64,
    log: Vec<Event>,
    /// Sumo: this episode's arena radius.
    arena: f32,
    /// Sumo: whether the agents have touched during this episode.
    touched: bool,
    /// Pong: the rally since the last serve.
    rally: Rally,
    /// The episode's random stream after the start was drawn (Pong's serves).
    rng: ChaCha8Rng,
}

/// Pong's rally state (Roboschool's `timeout_dir` and `timeout`).
#[derive(Clone, Copy, Debug, Default)]
struct Rally {
    /// The sign of the ball's x velocity the rally expects (+1 towards player 2).
    dir: f32,
    /// Steps left before the ball is served again.
    clock: u32,
}

/// A uniform draw from `[lo, hi)`, or `lo` when the range is empty.
fn uniform(rng: &mut ChaCha8Rng, lo: f32, hi: f32) -> f32 {
    if hi > lo {
        rng.random_range(lo..hi)
    } else {
        lo
    }
}

impl PhysicsGame {
    fn new(kind: Kind, name: String, max_steps: u32, shaping: f32) -> Self {
        let (obs, act) = match kind {
            Kind::SumoAnts { .. } => (13 + 16 + 6 + 4, 8),
            Kind::SumoHumans { .. } => (13 + 32 + 6 + 4, 16),
            Kind::YouShallNotPass { .. } => (13 + 32 + 6 + 2, 16),
            Kind::KickAndDefend { .. } => (13 + 32 + 6 + 9, 16),
            Kind::Pong { .. } => (15, 2),
        };
        let player = PlayerSpec {
            obs_size: obs,
            action_space: ActionSpace::uniform_box(act, -1.0, 1.0),
        };
        PhysicsGame {
            spec: GameSpec {
                name,
                players: [player.clone(), player],
                max_steps,
            },
            kind,
            shaping,
            world: None,
            agents: Vec::new(),
            paddles: Vec::new(),
            ball: None,
            t: 0,
            done: false,
            outcome: None,
            end: None,
            potential: 0.0,
            returns: [0.0; 2],
            scratch: Vec::new(),
            seed: 0,
            log: Vec::new(),
            arena: 0.0,
            touched: false,
            rally: Rally::default(),
            rng: ChaCha8Rng::seed_from_u64(0),
        }
    }

    /// Sumo: this episode's arena radius (the `arena` param, or the radius drawn at reset).
    pub fn arena_radius(&self) -> Option<f32> {
        match self.kind {
            Kind::SumoAnts { .. } | Kind::SumoHumans { .. } if self.world.is_some() => {
                Some(self.arena)
            }
            _ => None,
        }
    }

    /// Sumo: whether the agents have touched so far in this episode (what a win needs).
    pub fn agents_touched(&self) -> bool {
        self.touched
    }

    /// The ball's velocity, in games with a ball.
    pub fn ball_velocity(&self) -> Option<[f32; 3]> {
        Some(self.world.as_ref()?.bodies[self.ball?].linvel().to_array())
    }

    /// A player's whole-body centre of mass (agent games), in world coordinates.
    pub fn center_of_mass(&self, player: usize) -> Option<[f32; 3]> {
        let w = self.world.as_ref()?;
        let a = self.agents.get(player)?;
        Some(Self::com(w, a).to_array())
    }

    fn com(w: &World, a: &Agent) -> Vector {
        let (mut m, mut c) = (0.0, Vector::ZERO);
        for &h in &a.bodies {
            let b = &w.bodies[h];
            m += b.mass();
            c += b.center_of_mass() * b.mass();
        }
        c / m
    }

    /// Why the last episode ended, once it has.
    pub fn end_reason(&self) -> Option<EndReason> {
        self.end
    }

    /// Simulated seconds per game step.
    pub fn dt(&self) -> f32 {
        match self.kind {
            Kind::Pong { .. } => PONG_DT,
            _ => AGENT_DT,
        }
    }

    /// Steps taken in this episode.
    pub fn steps(&self) -> u32 {
        self.t
    }

    /// The torso (agent games) or paddle (pong) position of `player`, in world coordinates.
    pub fn torso_position(&self, player: usize) -> Option<[f32; 3]> {
        let w = self.world.as_ref()?;
        let h = if self.paddles.is_empty() {
            self.agents.get(player)?.torso
        } else {
            *self.paddles.get(player)?
        };
        Some(w.bodies[h].translation().to_array())
    }

    /// The ball's position, in games with a ball.
    pub fn ball_position(&self) -> Option<[f32; 3]> {
        Some(
            self.world.as_ref()?.bodies[self.ball?]
                .translation()
                .to_array(),
        )
    }

    /// Test and tool hook: moves a player's whole body (or paddle) by `delta` and sets its
    /// velocity, as a scripted push would.
    pub fn shove(&mut self, player: usize, delta: [f32; 3], velocity: [f32; 3]) {
        let Some(w) = self.world.as_mut() else { return };
        self.log.push(Event::Shove(player, delta, velocity));
        let handles: Vec<RigidBodyHandle> = if self.paddles.is_empty() {
            self.agents[player].bodies.clone()
        } else {
            vec![self.paddles[player]]
        };
        for h in handles {
            let b = &mut w.bodies[h];
            let p = b.translation() + Vector::from_array(delta);
            b.set_translation(p, true);
            b.set_linvel(Vector::from_array(velocity), true);
        }
    }

    /// Test and tool hook: sets the velocity of a player's torso alone, as a blow to the
    /// chest would.
    pub fn push_torso(&mut self, player: usize, velocity: [f32; 3]) {
        let Some(w) = self.world.as_mut() else { return };
        self.log.push(Event::PushTorso(player, velocity));
        if let Some(a) = self.agents.get(player) {
            w.bodies[a.torso].set_linvel(Vector::from_array(velocity), true);
        }
    }

    /// Test and tool hook: places the ball and sets its velocity.
    pub fn place_ball(&mut self, pos: [f32; 3], velocity: [f32; 3]) {
        let (Some(w), Some(h)) = (self.world.as_mut(), self.ball) else {
            return;
        };
        self.log.push(Event::PlaceBall(pos, velocity));
        let b = &mut w.bodies[h];
        b.set_translation(Vector::from_array(pos), true);
        b.set_linvel(Vector::from_array(velocity), true);
    }

    fn build(&mut self, seed: u64) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let pong = matches!(self.kind, Kind::Pong { .. });
        let mut w = if pong {
            World::new(PONG_DT, 2, 1)
        } else {
            World::new(AGENT_DT, AGENT_SOLVER_ITERATIONS, AGENT_PGS_ITERATIONS)
        };
        self.agents.clear();
        self.paddles.clear();
        self.ball = None;
        self.touched = false;
        let pi = std::f32::consts::PI;
        let heading = |rng: &mut ChaCha8Rng, p: usize| {
            (if p == 0 { 0.0 } else { pi }) + rng.random_range(-0.1f32..0.1)
        };
        match self.kind {
            Kind::SumoAnts { arena } | Kind::SumoHumans { arena } => {
                let ant = matches!(self.kind, Kind::SumoAnts { .. });
                let (lo, hi) = if ant {
                    SUMO_ANT_RADII
                } else {
                    SUMO_HUMAN_RADII
                };
                let r = arena.unwrap_or_else(|| rng.random_range(lo..hi));
                self.arena = r;
                let reach = if ant {
                    bodies::ant_reach()
                } else {
                    bodies::HUMAN_REACH
                };
                let starts = sumo_starts(&mut rng, r, lo, reach);
                w.add_ground(r + 3.0, r + 3.0, 0.0);
                for (p, (x, y)) in starts.into_iter().enumerate() {
                    let place = Placement {
                        x,
                        y,
                        yaw: heading(&mut rng, p),
                    };
                    self.agents.push(if ant {
                        bodies::ant(&mut w, p, place)
                    } else {
                        bodies::humanoid(&mut w, p, place)
                    });
                }
            }
            Kind::YouShallNotPass { finish } => {
                w.add_ground(finish + 4.0, 6.0, 0.0);
                for (p, x) in [(0, -1.0f32), (1, 1.0)] {
                    let place = Placement {
                        x: x + rng.random_range(-0.1f32..0.1),
                        y: rng.random_range(-0.1f32..0.1),
                        yaw: heading(&mut rng, p),
                    };
                    self.agents.push(bodies::humanoid(&mut w, p, place));
                }
            }
            Kind::KickAndDefend { goal, .. } => {
                // The reference's floor is a 40 m plane; ours reaches almost to the world's
                // bounds so a ball kicked wide rolls on until a rule or the limit ends it.
                let half = WORLD_HALF - 5.0;
                w.add_ground(half, half, 0.0);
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
                        yaw: heading(&mut rng, p),
                    };
                    self.agents.push(bodies::humanoid(&mut w, p, place));
                }
                let clear = |b: (f32, f32)| {
                    [kicker, keeper]
                        .iter()
                        .all(|a| (a.0 - b.0).hypot(a.1 - b.1) >= BALL_START_CLEARANCE + BALL_RADIUS)
                };
                let mut start = (goal - 4.5, 0.0);
                for _ in 0..START_TRIES {
                    start = (
                        goal + rng.random_range(-6.0f32..-3.0),
                        rng.random_range(-4.0f32..4.0),
                    );
                    if clear(start) {
                        break;
                    }
                }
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
                self.ball = Some(ball);
            }
            Kind::Pong { .. } => self.build_pong(&mut w),
        }
        self.world = Some(w);
        self.rng = rng;
        if pong {
            let leftwards = self.rng.random_bool(0.5);
            self.serve(leftwards);
        }
    }

    fn build_pong(&mut self, w: &mut World) {
        let z = PONG_PADDLE[2];
        for (p, x) in [(0, -PONG_PADDLE_X), (1, PONG_PADDLE_X)] {
            let h = w.bodies.insert(
                RigidBodyBuilder::kinematic_position_based().translation(Vector::new(x, 0.0, z)),
            );
            let c = ColliderBuilder::cuboid(PONG_PADDLE[0], PONG_PADDLE[1], PONG_PADDLE[2])
                .friction(0.0)
                .restitution(1.0)
                .collision_groups(InteractionGroups::new(
                    agent_group(p),
                    BALL,
                    InteractionTestMode::And,
                ))
                .build();
            w.attach(h, c, Some(p), Shape::Box, PONG_PADDLE.to_vec());
            self.paddles.push(h);
        }
        // Side walls, drawn as part of the table: their inner faces stop the ball's centre at
        // |y| = PONG_HALF_W.
        let wall = [PONG_HALF_L + 0.2, 0.05, z];
        for s in [-1.0f32, 1.0] {
            let h = w
                .bodies
                .insert(RigidBodyBuilder::fixed().translation(Vector::new(
                    0.0,
                    s * (PONG_HALF_W + PONG_BALL_RADIUS + wall[1]),
                    z,
                )));
            let c = ColliderBuilder::cuboid(wall[0], wall[1], wall[2])
                .friction(0.0)
                .restitution(1.0)
                .collision_groups(InteractionGroups::new(
                    world::WALL,
                    BALL,
                    InteractionTestMode::And,
                ))
                .build();
            w.attach(h, c, None, Shape::Box, wall.to_vec());
        }
        let ball = w.bodies.insert(
            RigidBodyBuilder::dynamic()
                .translation(Vector::new(0.0, 0.0, PONG_BALL_RADIUS))
                .enabled_translations(true, true, false)
                .lock_rotations()
                .gravity_scale(0.0)
                .can_sleep(false)
                .ccd_enabled(true),
        );
        let c = ColliderBuilder::ball(PONG_BALL_RADIUS)
            .friction(0.0)
            .restitution(1.0)
            .restitution_combine_rule(CoefficientCombineRule::Max)
            .friction_combine_rule(CoefficientCombineRule::Min)
            .collision_groups(InteractionGroups::new(
                BALL,
                agent_group(0) | agent_group(1) | world::WALL,
                InteractionTestMode::And,
            ))
            .build();
        w.attach(ball, c, None, Shape::Ball, vec![PONG_BALL_RADIUS]);
        self.ball = Some(ball);
    }

    /// Pong: serves from the centre (Roboschool's `restart_from_center`) and restarts the
    /// rally.
    fn serve(&mut self, leftwards: bool) {
        let dir = if leftwards { -1.0 } else { 1.0 };
        let y = self.rng.random_range(-0.9f32..0.9);
        let vx = dir * self.rng.random_range(2.0f32..2.5);
        let vy = self.rng.random_range(-2.0f32..2.0);
        let mut v = Vector::new(vx, vy, 0.0);
        if let Kind::Pong {
            ball_speed: Some(speed),
        } = self.kind
        {
            v *= speed / v.length();
        }
        let w = self.world.as_mut().expect("reset");
        let b = &mut w.bodies[self.ball.expect("ball")];
        b.set_translation(Vector::new(0.0, y, PONG_BALL_RADIUS), true);
        b.set_linvel(v, true);
        self.rally = Rally {
            dir,
            clock: PONG_TIMEOUT,
        };
    }

    /// Player 1's shaping potential.
    fn potential(&self) -> f32 {
        let w = self.world.as_ref().expect("reset");
        let pos = |h: RigidBodyHandle| w.bodies[h].translation();
        let radial = |h: RigidBodyHandle| pos(h).truncate().length();
        match self.kind {
            Kind::SumoAnts { .. } | Kind::SumoHumans { .. } => {
                radial(self.agents[1].torso) - radial(self.agents[0].torso)
            }
            Kind::YouShallNotPass { .. } => pos(self.agents[0].torso).x,
            Kind::KickAndDefend { .. } | Kind::Pong { .. } => pos(self.ball.expect("ball")).x,
        }
    }

    /// The rule-decided outcome after a step, if any, and why.
    fn judge(&self) -> Option<(Outcome, EndReason)> {
        let w = self.world.as_ref().expect("reset");
        let pos = |h: RigidBodyHandle| w.bodies[h].translation();
        let win = |loser: usize| {
            if loser == 0 {
                Outcome::Player2Wins
            } else {
                Outcome::Player1Wins
            }
        };
        match self.kind {
            Kind::SumoAnts { .. } | Kind::SumoHumans { .. } => {
                let limit = if matches!(self.kind, Kind::SumoAnts { .. }) {
                    ANT_FALL_HEIGHT
                } else {
                    HUMAN_FALL_HEIGHT
                };
                let torso = |p: usize| pos(self.agents[p].torso);
                let fallen = [0, 1].map(|p| torso(p).z <= limit);
                let out = [0, 1].map(|p| torso(p).truncate().length() > self.arena);
                // SumoEnv.goal_rewards: the fallen lose first; only then those out.
                let losers = if fallen.contains(&true) {
                    fallen
                } else if out.contains(&true) {
                    out
                } else {
                    return None;
                };
                Some(match losers {
                    [true, true] => (Outcome::Draw, EndReason::Rule),
                    _ if !self.touched => (Outcome::Draw, EndReason::NoContact),
                    [true, false] => (Outcome::Player2Wins, EndReason::Rule),
                    _ => (Outcome::Player1Wins, EndReason::Rule),
                })
            }
            Kind::YouShallNotPass { finish } => {
                let runner = &self.agents[0];
                if Self::com(w, runner).x > finish {
                    Some((Outcome::Player1Wins, EndReason::Rule))
                } else if pos(runner.torso).z <= RUNNER_FALL_HEIGHT {
                    Some((Outcome::Player2Wins, EndReason::Rule))
                } else {
                    None
                }
            }
            Kind::KickAndDefend { goal, half_width } => {
                let ball = &w.bodies[self.ball.expect("ball")];
                let (b, v) = (ball.translation(), ball.linvel());
                let kicker = pos(self.agents[0].torso);
                let keeper = pos(self.agents[1].torso);
                if b.x > goal {
                    // Past the line: a goal between the posts (no bar), else the keeper's.
                    Some((
                        if b.y.abs() <= half_width {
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
                } else if self.t >= self.spec.max_steps {
                    // The limit is the keeper's win, judged before its foul (`goal_rewards`).
                    None
                } else if (goal - keeper.x).abs() > KEEPER_MAX_DIST {
                    Some((Outcome::Player1Wins, EndReason::KeeperLeftGoal))
                } else {
                    None
                }
            }
            Kind::Pong { .. } => {
                let b = pos(self.ball.expect("ball"));
                if b.x.abs() <= PONG_HALF_L {
                    None
                } else {
                    Some((win(if b.x < 0.0 { 0 } else { 1 }), EndReason::Rule))
                }
            }
        }
    }

    /// The outcome at the episode limit.
    fn at_limit(&self) -> Outcome {
        match self.kind {
            Kind::YouShallNotPass { .. } | Kind::KickAndDefend { .. } => Outcome::Player2Wins,
            _ => Outcome::Draw,
        }
    }

    /// Clamps velocities; reports whether the state is sane.
    fn guard(&mut self) -> bool {
        let w = self.world.as_mut().expect("reset");
        if w.quarantined() {
            return false;
        }
        let mut sane = true;
        for (_, b) in w.bodies.iter_mut() {
            if !b.is_dynamic() {
                continue;
            }
            let x = b.translation();
            if !x.is_finite()
                || !b.rotation().is_finite()
                || x.x.abs() > WORLD_HALF
                || x.y.abs() > WORLD_HALF
                || !(-5.0..=WORLD_HALF).contains(&x.z)
            {
                sane = false;
                continue;
            }
            let v = b.linvel();
            if !v.is_finite() {
                sane = false;
            } else if v.length_squared() > MAX_LINVEL * MAX_LINVEL {
                b.set_linvel(v * (MAX_LINVEL / v.length()), false);
            }
            let o = b.angvel();
            if !o.is_finite() {
                sane = false;
            } else if o.length_squared() > MAX_ANGVEL * MAX_ANGVEL {
                b.set_angvel(o * (MAX_ANGVEL / o.length()), false);
            }
        }
        sane
    }

    fn pong_step(&mut self, actions: [&[f32]; 2]) {
        let dt = PONG_DT;
        let w = self.world.as_mut().expect("reset");
        for (p, a) in actions.iter().enumerate() {
            let h = self.paddles[p];
            let sign = if p == 0 { 1.0 } else { -1.0 };
            let v = Vector::new(a[0], a[1], 0.0) * (PONG_PADDLE_SPEED * sign);
            let cur = w.bodies[h].translation();
            let home = sign * -PONG_PADDLE_X;
            let next = Vector::new(
                (cur.x + v.x * dt).clamp(home - PONG_ZONE, home + PONG_ZONE),
                (cur.y + v.y * dt).clamp(-PONG_PADDLE_Y, PONG_PADDLE_Y),
                cur.z,
            );
            w.bodies[h].set_next_kinematic_translation(next);
        }
        w.step();
        let b = &mut w.bodies[self.ball.expect("ball")];
        let mut v = b.linvel();
        if !v.is_finite() {
            return;
        }
        if v.length() > PONG_MAX_SPEED {
            v *= PONG_MAX_SPEED / v.length();
        }
        v.z = 0.0;
        b.set_linvel(v, false);
        // Roboschool's rally clock: a reversal in x is a return and restarts the clock; when
        // it runs out the ball is served again, the way it was going.
        if v.x * self.rally.dir < 0.0 {
            self.rally.dir = -self.rally.dir;
            self.rally.clock = PONG_TIMEOUT;
        } else {
            self.rally.clock = self.rally.clock.saturating_sub(1);
            if self.rally.clock == 0 {
                self.serve(v.x < 0.0);
            }
        }
    }

    fn observe(&mut self, p: usize) -> Vec<f32> {
        let w = self.world.as_ref().expect("reset");
        let n = self.spec.players[p].obs_size;
        let mut o = Vec::with_capacity(n);
        // Home frame: player 2's is turned half a turn about z.
        let flip = if p == 0 { 1.0 } else { -1.0 };
        let vec3 =
            |o: &mut Vec<f32>, v: Vector| o.extend_from_slice(&[v.x * flip, v.y * flip, v.z]);
        let left = 1.0 - self.t as f32 / self.spec.max_steps as f32;
        if !self.paddles.is_empty() {
            let ball = &w.bodies[self.ball.expect("ball")];
            for h in [self.paddles[p], self.paddles[1 - p]] {
                let b = &w.bodies[h];
                let x = b.translation();
                // A kinematic body's velocity is its last commanded motion.
                let v = b.linvel();
                o.extend_from_slice(&[x.x * flip, x.y * flip, v.x * flip, v.y * flip]);
            }
            let (x, v) = (ball.translation(), ball.linvel());
            o.extend_from_slice(&[x.x * flip, x.y * flip, v.x * flip, v.y * flip]);
            o.extend_from_slice(&[PONG_HALF_L, PONG_HALF_W, left]);
        } else {
            let me = &self.agents[p];
            let torso = &w.bodies[me.torso];
            vec3(&mut o, torso.translation());
            let q = *torso.rotation();
            let q = if p == 0 {
                q
            } else {
                Rotation::from_rotation_z(std::f32::consts::PI) * q
            };
            o.extend_from_slice(&q.to_array());
            vec3(&mut o, torso.linvel());
            vec3(&mut o, torso.angvel());
            let mut vels = std::mem::take(&mut self.scratch);
            vels.clear();
            me.joint_state(w, &mut o, &mut vels);
            o.extend_from_slice(&vels);
            self.scratch = vels;
            let opp = &w.bodies[self.agents[1 - p].torso];
            vec3(&mut o, opp.translation());
            vec3(&mut o, opp.linvel());
            match self.kind {
                Kind::SumoAnts { .. } | Kind::SumoHumans { .. } => {
                    o.extend_from_slice(&[
                        self.arena,
                        torso.translation().truncate().length(),
                        opp.translation().truncate().length(),
                        left,
                    ]);
                }
                Kind::YouShallNotPass { finish } => o.extend_from_slice(&[finish * flip, left]),
                Kind::KickAndDefend { goal, half_width } => {
                    let ball = &w.bodies[self.ball.expect("ball")];
                    vec3(&mut o, ball.translation());
                    vec3(&mut o, ball.linvel());
                    o.extend_from_slice(&[goal * flip, half_width, left]);
                }
                Kind::Pong { .. } => unreachable!(),
            }
        }
        debug_assert_eq!(o.len(), n);
        for x in &mut o {
            if !x.is_finite() {
                *x = 0.0;
            }
        }
        o
    }

    /// A new game in the same state, by replaying this episode from its seed.
    pub fn replayed(&self) -> PhysicsGame {
        let mut g = PhysicsGame::new(
            self.kind,
            self.spec.name.clone(),
            self.spec.max_steps,
            self.shaping,
        );
        if self.world.is_none() {
            return g;
        }
        g.reset(self.seed);
        for e in &self.log {
            match e {
                Event::Step([a0, a1]) => {
                    // Replaying checked actions of a running episode cannot fail.
                    let _ = g.step(&[Action::Box(a0.clone()), Action::Box(a1.clone())]);
                }
                Event::Shove(p, d, v) => g.shove(*p, *d, *v),
                Event::PushTorso(p, v) => g.push_torso(*p, *v),
                Event::PlaceBall(x, v) => g.place_ball(*x, *v),
            }
        }
        g
    }

    fn observe_both(&mut self) -> [Vec<f32>; 2] {
        [self.observe(0), self.observe(1)]
    }
}

impl Game for PhysicsGame {
    fn spec(&self) -> &GameSpec {
        &self.spec
    }

    fn reset(&mut self, seed: u64) -> [Vec<f32>; 2] {
        self.build(seed);
        self.seed = seed;
        self.log.clear();
        self.t = 0;
        self.done = false;
        self.outcome = None;
        self.end = None;
        self.returns = [0.0; 2];
        self.potential = self.potential();
        self.observe_both()
    }

    fn step(&mut self, actions: &[Action; 2]) -> Result<Step, GameError> {
        if self.world.is_none() {
            return Err(GameError::NotReset);
        }
        if self.done {
            return Err(GameError::EpisodeOver);
        }
        let a0 = self.spec.players[0].action_space.check(0, &actions[0])?;
        let a1 = self.spec.players[1].action_space.check(1, &actions[1])?;
        let (Action::Box(a0), Action::Box(a1)) = (a0, a1) else {
            unreachable!("box spaces check to box actions")
        };
        self.log.push(Event::Step([a0.clone(), a1.clone()]));
        if self.paddles.is_empty() {
            let w = self.world.as_mut().expect("reset");
            self.agents[0].drive(w, &a0);
            self.agents[1].drive(w, &a1);
            w.step();
            if matches!(self.kind, Kind::SumoAnts { .. } | Kind::SumoHumans { .. }) {
                self.touched = self.touched || w.agents_touching();
            }
        } else {
            self.pong_step([&a0, &a1]);
        }
        self.t += 1;
        let sane = self.guard();
        let mut r1 = 0.0;
        if !sane {
            self.done = true;
            self.outcome = Some(Outcome::Draw);
            self.end = Some(EndReason::Unstable);
        } else {
            if self.shaping != 0.0 {
                let phi = self.potential();
                r1 += self.shaping * (phi - self.potential);
                self.potential = phi;
            }
            if let Some((o, why)) = self.judge() {
                self.done = true;
                self.outcome = Some(o);
                self.end = Some(why);
            } else if self.t >= self.spec.max_steps {
                self.done = true;
                self.outcome = Some(self.at_limit());
                self.end = Some(EndReason::Limit);
            }
            if let Some(o) = self.outcome {
                r1 += o.score(0) as f32;
            }
        }
        self.returns[0] += r1;
        self.returns[1] -= r1;
        Ok(Step {
            obs: self.observe_both(),
            rewards: [r1, -r1],
            done: self.done,
            outcome: self.outcome,
        })
    }

    fn boxed_clone(&self) -> Box<dyn Game> {
        Box::new(self.replayed())
    }

    fn set_shaping(&mut self, weight: f32) -> Result<(), String> {
        if !(weight.is_finite() && weight.abs() <= MAX_SHAPING) {
            return Err(format!(
                "a shaping weight must be finite and at most {MAX_SHAPING} in size, not {weight}"
            ));
        }
        self.shaping = weight;
        Ok(())
    }

    /// Pong: the opponent paddle's position and velocity (`[4..8]`); the agent games: the
    /// opponent's torso position and velocity (`[13 + 2d .. 19 + 2d]`, `d` actuators).
    fn opponent_features(&self, player: usize) -> Option<Vec<usize>> {
        match self.kind {
            Kind::Pong { .. } => Some((4..8).collect()),
            _ => {
                let d = self.spec.players[player].action_space.size();
                Some((13 + 2 * d..19 + 2 * d).collect())
            }
        }
    }

    fn render_state(&self) -> Option<Value> {
        let w = self.world.as_ref()?;
        let bodies: Vec<Value> = w
            .drawn
            .iter()
            .enumerate()
            .map(|(i, d)| {
                let c = &w.colliders[d.collider];
                let pose = c.position();
                json!({
                    "id": i,
                    "player": d.player,
                    "shape": d.shape.name(),
                    "size": d.size,
                    "pos": pose.translation.to_array(),
                    "rot": pose.rotation.to_array(),
                })
            })
            .collect();
        let arena = match self.kind {
            Kind::SumoAnts { .. } | Kind::SumoHumans { .. } => {
                json!({"type": "ring", "radius": self.arena})
            }
            Kind::YouShallNotPass { finish } => {
                json!({"type": "field", "finish_x": finish, "half_width": 6.0})
            }
            // No bar: `height` is the reference's drawn goal marker, `field` the region the
            // players and the ball start in (both drawn only).
            Kind::KickAndDefend { goal, half_width } => json!({
                "type": "goal", "goal_x": goal, "half_width": half_width,
                "height": GOAL_DRAWN_HEIGHT, "field": [goal - 8.0, 4.0],
            }),
            Kind::Pong { .. } => json!({
                "type": "table", "half_length": PONG_HALF_L, "half_width": PONG_HALF_W,
            }),
        };
        Some(json!({
            "kind": "bodies",
            "game": self.spec.name,
            "t": self.t as f32 * self.dt(),
            "step": self.t,
            "bodies": bodies,
            "arena": arena,
            "score": {
                "returns": self.returns,
                "outcome": self.outcome,
            },
        }))
    }
}

/// Sumo's start positions (gym-compete `SumoEnv._reset_agents`) in a ring of radius `r`
/// whose smallest drawn radius is `min_r`, redrawn while the bodies (reaching `reach` from
/// their torsos) would overlap.
fn sumo_starts(rng: &mut ChaCha8Rng, r: f32, min_r: f32, reach: f32) -> [(f32, f32); 2] {
    let gap = 0.3 + min_r / 2.0;
    let apart = 2.0 * reach + 0.05;
    let x_far = (r - gap).max(0.3);
    let draw = |rng: &mut ChaCha8Rng, side: f32| {
        let x = side * uniform(rng, 0.3, x_far);
        let h = ((r * r - x * x).max(0.0).sqrt() - gap).max(0.0);
        (x, uniform(rng, -h, h))
    };
    for _ in 0..START_TRIES {
        let (a, b) = (draw(rng, -1.0), draw(rng, 1.0));
        if (a.0 - b.0).hypot(a.1 - b.1) >= apart {
            return [a, b];
        }
    }
    let x = x_far.max(apart / 2.0);
    [(-x, 0.0), (x, 0.0)]
}

/// What [`bench_random`] measured.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct BenchResult {
    pub steps: u64,
    pub steps_per_sec: f64,
    /// Simulated seconds per wall-clock second.
    pub sim_seconds_per_sec: f64,
    pub episodes: u64,
}

/// Plays `steps` game steps of uniformly random actions (in the box, from `seed`), resetting
/// after each episode, and times them (resets included). For bench harnesses.
pub fn bench_random(game_desc: &str, steps: u64, seed: u64) -> Result<BenchResult, GameError> {
    let mut game = load_physics(game_desc)?;
    let dt = game.dt() as f64;
    let dims = [
        game.spec().players[0].action_space.size(),
        game.spec().players[1].action_space.size(),
    ];
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed);
    let mut episode_seed = seed;
    game.reset(episode_seed);
    let mut episodes = 0;
    let start = Instant::now();
    for _ in 0..steps {
        let actions =
            dims.map(|d| Action::Box((0..d).map(|_| rng.random_range(-1.0..1.0)).collect()));
        let s = game.step(&actions)?;
        if s.done {
            episodes += 1;
            episode_seed += 1;
            game.reset(episode_seed);
        }
    }
    let secs = start.elapsed().as_secs_f64().max(1e-9);
    Ok(BenchResult {
        steps,
        steps_per_sec: steps as f64 / secs,
        sim_seconds_per_sec: steps as f64 * dt / secs,
        episodes,
    })
}
