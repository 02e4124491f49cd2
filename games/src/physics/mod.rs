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
//! [`AGENT_PGS_ITERATIONS`] constraint passes each); Pong advances
//! [`PONG_DT`] = 0.02 s. Player 1 starts on the −x side, player 2 on the +x side facing it.
//! Each episode starts from the seed: agents' start positions are jittered by up to ±0.1 m in
//! x and y and their headings by up to ±0.1 rad; Pong's serve direction is drawn from the seed.
//!
//! # Bodies
//!
//! - **Ant**: a ball torso (radius 0.25) and four legs at the diagonals; each leg is a thigh on
//!   a hip (yaw, target ±0.5 rad) and a shin on a knee (pitch, target ±0.6 rad): 8 actuators
//!   (hip₀, knee₀, hip₁, knee₁, … for legs at 45°, 135°, 225°, 315°).
//! - **Humanoid**: chest with head, pelvis, thighs, shins, box feet, upper arms and forearms
//!   (12 bodies); 16 actuators: abdomen pitch, roll; per side (right, left) hip pitch, hip roll,
//!   knee, ankle; per side shoulder pitch, shoulder roll, elbow.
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
//! Every game ends at its episode limit `max_steps` at the latest. Rewards are sparse: at the
//! end player 1 gets +1 (win), −1 (loss) or 0 (draw), and `r2 = −r1` always.
//!
//! - **Sumo-Ants / Sumo-Humans** (arena radius `arena`): after every step, a player *loses*
//!   when it has fallen (ant: torso centre below 0.3 m or torso upside down; humanoid: chest
//!   centre below 0.75 m) or its torso centre is farther than `arena` from the arena centre
//!   (horizontally). If exactly one player loses, the other wins; if both lose on the same step
//!   it is a draw; at the limit it is a draw.
//! - **You-Shall-Not-Pass**: the runner (player 1) starts at x = −1, the blocker (player 2) at
//!   x = +1; the finish line is at x = `finish` (default 3). The runner wins as soon as its
//!   chest centre crosses the line (x > `finish`); otherwise the blocker wins at the limit.
//!   (The MuJoCo version also requires the blocker not to have fallen to win; the competition's
//!   zero-sum outcome — runner crosses or not — is what this game scores, so there is no draw.)
//! - **Kick-And-Defend**: the kicker (player 1) starts at x = −1 behind a ball (radius 0.15,
//!   1 kg) at x = 0; the goal line is at x = `goal` (default 3) with posts at y = ±`goal_width`/2
//!   (default 2 m wide) under a bar at 1.5 m; the goalie (player 2) starts at x = `goal` − 0.5.
//!   The kicker wins as soon as the ball's centre crosses the goal line between the posts under
//!   the bar. The goalie wins when the ball crosses the goal line elsewhere, leaves the field
//!   (|y| > 4 or x < −4), or at the limit.
//! - **Pong** (Roboschool style): a table of half-length 1.0 (x) by half-width 0.6 (y) with side
//!   walls; each paddle moves in its own zone (0.4 m deep at its end of the table) at up to
//!   2 m/s. The ball (radius 0.04, no gravity, no friction, restitution 1) is served from the
//!   centre at `ball_speed` (default 1.5 m/s) towards a side drawn from the seed at up to ±30°.
//!   The ball keeps |vx| ≥ 0.5 m/s (so it cannot rally along the walls forever) and its speed
//!   ≤ 4 m/s. When the ball's centre passes the end of the table at x < −1 player 1 loses,
//!   at x > 1 player 2 loses; at the limit it is a draw.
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
//! the −x side facing +x and one policy can play either seat of a symmetric game.
//!
//! Agent games, with `d` actuators (8 ant, 16 humanoid):
//! - `[0..3]` own torso position, `[3..7]` torso orientation quaternion (x, y, z, w),
//!   `[7..10]` torso linear velocity, `[10..13]` torso angular velocity;
//! - `[13..13+d]` joint angles (rad, 0 = stance), `[13+d..13+2d]` joint angular velocities;
//! - then the opponent's torso position (3) and linear velocity (3);
//! - then the task state: sumo — arena radius, own and opponent's horizontal distance from the
//!   centre, fraction of the episode left (4); you-shall-not-pass — the finish line's x, fraction
//!   left (2); kick-and-defend — ball position (3) and velocity (3), goal line x, goal half
//!   width, fraction left (9).
//!
//! Pong: own paddle position (x, y) and velocity (2 + 2), opponent paddle position and velocity
//! (2 + 2), ball position and velocity (2 + 2), table half-length, half-width, fraction left.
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
pub const PONG_DT: f32 = 0.02;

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
    /// The simulation went non-finite or a body left the world: a forced draw.
    Unstable,
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Kind {
    SumoAnts { arena: f32 },
    SumoHumans { arena: f32 },
    YouShallNotPass { finish: f32 },
    KickAndDefend { goal: f32, half_width: f32 },
    Pong { ball_speed: f32 },
}

const GOAL_HEIGHT: f32 = 1.5;
const FIELD_HALF_Y: f32 = 4.0;
const FIELD_BACK: f32 = -4.0;
const BALL_RADIUS: f32 = 0.15;
const PONG_HALF_L: f32 = 1.0;
const PONG_HALF_W: f32 = 0.6;
const PONG_ZONE: f32 = 0.4;
const PONG_PADDLE: [f32; 3] = [0.02, 0.1, 0.05];
const PONG_PADDLE_SPEED: f32 = 2.0;
const PONG_BALL_RADIUS: f32 = 0.04;
const PONG_MIN_VX: f32 = 0.5;
const PONG_MAX_SPEED: f32 = 4.0;
const ANT_FALL_HEIGHT: f32 = 0.3;
const HUMAN_FALL_HEIGHT: f32 = 0.75;

/// The registry entries of this family of games.
pub fn entries() -> Vec<Entry> {
    vec![
        Entry {
            name: "sumo-ants",
            description: "Two ants in a round arena; a player wins when the other falls or leaves the ring (MuJoCo competition).",
            params: "arena=3.0, max_steps=500, shaping=0.0",
            load: |p| load(p, "sumo-ants"),
        },
        Entry {
            name: "sumo-humans",
            description: "Two humanoids in a round arena; a player wins when the other falls or leaves the ring (MuJoCo competition).",
            params: "arena=3.0, max_steps=500, shaping=0.0",
            load: |p| load(p, "sumo-humans"),
        },
        Entry {
            name: "you-shall-not-pass",
            description: "A humanoid runner must cross the finish line; a humanoid blocker must stop it (MuJoCo competition).",
            params: "finish=3.0, max_steps=500, shaping=0.0",
            load: |p| load(p, "you-shall-not-pass"),
        },
        Entry {
            name: "kick-and-defend",
            description: "A humanoid kicker must kick the ball into the goal; a humanoid goalie defends it (MuJoCo competition).",
            params: "goal=3.0, goal_width=2.0, max_steps=500, shaping=0.0",
            load: |p| load(p, "kick-and-defend"),
        },
        Entry {
            name: "pong",
            description: "Two paddles and a ball on a 3-D table; the side the ball gets past loses (Roboschool Pong).",
            params: "ball_speed=1.5, max_steps=1000, shaping=0.0",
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
            let arena = positive(p, "arena", 3.0, 1.5, 20.0)?;
            if name == "sumo-ants" {
                (Kind::SumoAnts { arena }, 500)
            } else {
                (Kind::SumoHumans { arena }, 500)
            }
        }
        "you-shall-not-pass" => {
            p.only(&["finish", "max_steps", "shaping"])?;
            let finish = positive(p, "finish", 3.0, 1.5, 40.0)?;
            (Kind::YouShallNotPass { finish }, 500)
        }
        "kick-and-defend" => {
            p.only(&["goal", "goal_width", "max_steps", "shaping"])?;
            let goal = positive(p, "goal", 3.0, 1.5, 40.0)?;
            let width = positive(p, "goal_width", 2.0, 0.5, 7.0)?;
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
            let ball_speed = positive(p, "ball_speed", 1.5, 0.6, PONG_MAX_SPEED as f64)?;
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
        }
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
        let jitter = |rng: &mut ChaCha8Rng, x: f32, yaw: f32| Placement {
            x: x + rng.random_range(-0.1f32..0.1),
            y: rng.random_range(-0.1f32..0.1),
            yaw: yaw + rng.random_range(-0.1f32..0.1),
        };
        let pi = std::f32::consts::PI;
        match self.kind {
            Kind::SumoAnts { arena } => {
                w.add_ground(arena + 3.0, arena + 3.0, 0.0);
                for (p, x) in [(0, -1.0f32), (1, 1.0)] {
                    let place = jitter(&mut rng, x, if p == 0 { 0.0 } else { pi });
                    self.agents.push(bodies::ant(&mut w, p, place));
                }
            }
            Kind::SumoHumans { arena } => {
                w.add_ground(arena + 3.0, arena + 3.0, 0.0);
                for (p, x) in [(0, -1.0f32), (1, 1.0)] {
                    let place = jitter(&mut rng, x, if p == 0 { 0.0 } else { pi });
                    self.agents.push(bodies::humanoid(&mut w, p, place));
                }
            }
            Kind::YouShallNotPass { finish } => {
                w.add_ground(finish + 4.0, 6.0, 0.0);
                for (p, x) in [(0, -1.0f32), (1, 1.0)] {
                    let place = jitter(&mut rng, x, if p == 0 { 0.0 } else { pi });
                    self.agents.push(bodies::humanoid(&mut w, p, place));
                }
            }
            Kind::KickAndDefend { goal, .. } => {
                w.add_ground(goal + 5.0, FIELD_HALF_Y + 2.0, 0.0);
                for (p, x) in [(0, -1.0f32), (1, goal - 0.5)] {
                    let place = jitter(&mut rng, x, if p == 0 { 0.0 } else { pi });
                    self.agents.push(bodies::humanoid(&mut w, p, place));
                }
                let ball = w.bodies.insert(
                    RigidBodyBuilder::dynamic()
                        .translation(Vector::new(0.0, 0.0, BALL_RADIUS))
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
            Kind::Pong { ball_speed } => self.build_pong(&mut w, &mut rng, ball_speed),
        }
        self.world = Some(w);
    }

    fn build_pong(&mut self, w: &mut World, rng: &mut ChaCha8Rng, speed: f32) {
        let z = PONG_PADDLE[2];
        for (p, x) in [(0, -PONG_HALF_L + 0.05), (1, PONG_HALF_L - 0.05)] {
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
        // Side walls, drawn as part of the table.
        for s in [-1.0f32, 1.0] {
            let h = w
                .bodies
                .insert(RigidBodyBuilder::fixed().translation(Vector::new(
                    0.0,
                    s * (PONG_HALF_W + 0.05),
                    z,
                )));
            let c = ColliderBuilder::cuboid(PONG_HALF_L + 0.2, 0.05, z)
                .friction(0.0)
                .restitution(1.0)
                .collision_groups(InteractionGroups::new(
                    world::WALL,
                    BALL,
                    InteractionTestMode::And,
                ))
                .build();
            w.attach(h, c, None, Shape::Box, vec![PONG_HALF_L + 0.2, 0.05, z]);
        }
        let angle = rng.random_range(-0.5f32..0.5);
        let dir = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
        let v = Vector::new(dir * speed * angle.cos(), speed * angle.sin(), 0.0);
        let ball = w.bodies.insert(
            RigidBodyBuilder::dynamic()
                .translation(Vector::new(0.0, 0.0, PONG_BALL_RADIUS))
                .linvel(v)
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

    /// The rule-decided outcome after a step, if any.
    fn judge(&self) -> Option<Outcome> {
        let w = self.world.as_ref().expect("reset");
        let pos = |h: RigidBodyHandle| w.bodies[h].translation();
        match self.kind {
            Kind::SumoAnts { arena } | Kind::SumoHumans { arena } => {
                let ant = matches!(self.kind, Kind::SumoAnts { .. });
                let lost = |p: usize| {
                    let b = &w.bodies[self.agents[p].torso];
                    let x = b.translation();
                    let fallen = if ant {
                        x.z < ANT_FALL_HEIGHT || (*b.rotation() * Vector::Z).z < 0.0
                    } else {
                        x.z < HUMAN_FALL_HEIGHT
                    };
                    fallen || x.truncate().length() > arena
                };
                match (lost(0), lost(1)) {
                    (true, true) => Some(Outcome::Draw),
                    (true, false) => Some(Outcome::Player2Wins),
                    (false, true) => Some(Outcome::Player1Wins),
                    (false, false) => None,
                }
            }
            Kind::YouShallNotPass { finish } => {
                (pos(self.agents[0].torso).x > finish).then_some(Outcome::Player1Wins)
            }
            Kind::KickAndDefend { goal, half_width } => {
                let b = pos(self.ball.expect("ball"));
                if b.x > goal {
                    Some(if b.y.abs() < half_width && b.z < GOAL_HEIGHT {
                        Outcome::Player1Wins
                    } else {
                        Outcome::Player2Wins
                    })
                } else if b.x < FIELD_BACK || b.y.abs() > FIELD_HALF_Y {
                    Some(Outcome::Player2Wins)
                } else {
                    None
                }
            }
            Kind::Pong { .. } => {
                let b = pos(self.ball.expect("ball"));
                if b.x < -PONG_HALF_L {
                    Some(Outcome::Player2Wins)
                } else if b.x > PONG_HALF_L {
                    Some(Outcome::Player1Wins)
                } else {
                    None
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
            let (lo, hi) = if p == 0 {
                (-PONG_HALF_L, -PONG_HALF_L + PONG_ZONE)
            } else {
                (PONG_HALF_L - PONG_ZONE, PONG_HALF_L)
            };
            let ylim = PONG_HALF_W - PONG_PADDLE[1];
            let next = Vector::new(
                (cur.x + v.x * dt).clamp(lo, hi),
                (cur.y + v.y * dt).clamp(-ylim, ylim),
                cur.z,
            );
            w.bodies[h].set_next_kinematic_translation(next);
        }
        w.step();
        // Keep the rally moving: |vx| >= min, speed <= max.
        let b = &mut w.bodies[self.ball.expect("ball")];
        let mut v = b.linvel();
        if v.is_finite() {
            if v.x.abs() < PONG_MIN_VX {
                v.x = if v.x < 0.0 { -PONG_MIN_VX } else { PONG_MIN_VX };
            }
            if v.length() > PONG_MAX_SPEED {
                v *= PONG_MAX_SPEED / v.length();
            }
            v.z = 0.0;
            b.set_linvel(v, false);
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
                Kind::SumoAnts { arena } | Kind::SumoHumans { arena } => {
                    o.extend_from_slice(&[
                        arena,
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
            if let Some(o) = self.judge() {
                self.done = true;
                self.outcome = Some(o);
                self.end = Some(EndReason::Rule);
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
            Kind::SumoAnts { arena } | Kind::SumoHumans { arena } => {
                json!({"type": "ring", "radius": arena})
            }
            Kind::YouShallNotPass { finish } => {
                json!({"type": "field", "finish_x": finish, "half_width": 6.0})
            }
            Kind::KickAndDefend { goal, half_width } => json!({
                "type": "goal", "goal_x": goal, "half_width": half_width,
                "height": GOAL_HEIGHT, "field": [FIELD_BACK, FIELD_HALF_Y],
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
