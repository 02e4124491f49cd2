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
//! Each game is one rules type in its own module — [`sumo`], [`you_shall_not_pass`],
//! [`kick_and_defend`], [`pong`], whose docs give its rules with their references — over the
//! shared world and bodies described here. [`PhysicsGame`] holds what every game shares:
//! stepping the world, checking actions, the step counter and the episode limit, rewards
//! and shaping, the guards, replays and clones.
//!
//! # Adding a game
//!
//! Write a file with a type implementing `Rules` (its registry facts and spec, its
//! parameters, the scene it builds, its shaping potential, how it judges a step and the
//! limit, its observation, its opponent features and its drawn arena), declare the module,
//! and add one line naming the type to `GAMES`. `push_ball_tests.rs` is a complete example.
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
//!   a hip (yaw, target ±0.5 rad) and a shin on a knee (pitch, target ±0.2 rad, so that
//!   bending the knees never lowers the torso to the fall limit, as in gym-compete's ant):
//!   8 actuators (hip₀, knee₀, hip₁, knee₁, … for legs at 45°, 135°, 225°, 315°). Its torso stands at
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
//! The sumo games also take `torque=G`: torque motors instead of servos, as gym-compete's
//! `<motor gear="150">` actuators are. An action `a_i` then applies `a_i · G` N·m, each axis is
//! limited to `±range_i`, and a zero action leaves the body limp (`bodies::Drive`). That is the
//! reference's zero-action opponent: a limp body, not one holding its stance at full strength.
//!
//! # Rules
//!
//! The rules are those of the references: gym-compete (openai/multiagent-competition,
//! `gym-compete/gym_compete/new_envs/`, cited in each game's module by file and function) and
//! Roboschool (openai/roboschool, `roboschool/gym_pong.py`). They are judged after every
//! step, and every game ends at its episode limit `max_steps` at the latest.
//!
//! Rewards are sparse and zero-sum: at the end player 1 gets +1 (win), −1 (loss) or 0 (draw),
//! and `r2 = −r1` always. The references pay ±1000 (gym-compete) or ±1 per point (Roboschool),
//! not always zero-sum; the outcome here is the side the reference declares the winner
//! (gym-compete's `infos[i]['winner']`, Roboschool's point), and a draw where it declares
//! none — with one exception, the goalkeeper's foul ([`kick_and_defend`]).
//!
//! # Parameters
//!
//! - every game: `max_steps` (default 500; Pong 1000) and `shaping` (below, default 0);
//! - each game's own, in its module: `arena` ([`sumo`]), `finish` ([`you_shall_not_pass`]),
//!   `goal` and `goal_width` ([`kick_and_defend`]), `ball_speed` ([`pong`]).
//!
//! **Dense shaping** (param `shaping=w`, default 0 = off): each step adds `w · (φ_t − φ_{t−1})`
//! to player 1's reward (and subtracts it from player 2's, so the game stays zero-sum), with the
//! potential φ each game's module gives. The competition anneals its dense reward to zero over
//! training: the trainer does that by lowering `w`.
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
//! - then the task state, given in each game's module, ending with the fraction of the
//!   episode left.
//!
//! Pong's observation is in [`pong`].
//!
//! # Actions
//!
//! Boxes in `[−1, 1]^d`, clipped by [`ActionSpace::check`] (a NaN or a wrong size is refused
//! with an error and leaves the state unchanged).
//!
//! # Guards
//!
//! Clipped actions bound every motor target, and after every step body velocities are clamped
//! (linear ≤ 30 m/s, angular ≤ 60 rad/s). If the state nevertheless becomes non-finite (rapier
//! quarantines such bodies) or a body leaves the world (|x|, |y| > 50 m, z outside [−5, 50] m),
//! the episode ends at once as a draw with [`EndReason::Unstable`]; no observation ever carries
//! a NaN (non-finite values are reported as 0).

pub mod bench;
mod bodies;
pub mod kick_and_defend;
pub mod pong;
pub mod sumo;
mod world;
pub mod you_shall_not_pass;

#[cfg(test)]
mod push_ball_tests;
#[cfg(test)]
mod tests;

use std::any::Any;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rapier3d::prelude::*;
use serde_json::{Value, json};

use crate::registry::{Entry, Params};
use crate::{
    Action, ActionSpace, CheckAction, Game, GameError, GameSpec, Outcome, PlayerSpec, Step,
};

use bodies::Agent;
use kick_and_defend::KickAndDefend;
pub use pong::PONG_DT;
use pong::Pong;
use sumo::{Ants, Humans, Sumo};
use world::World;
use you_shall_not_pass::YouShallNotPass;

/// Every physics game, one line each: its rules type. `entries` and [`load_physics`] read
/// this list and nothing else.
const GAMES: &[Registered] = &[
    registered::<Sumo<Ants>>(),
    registered::<Sumo<Humans>>(),
    registered::<YouShallNotPass>(),
    registered::<KickAndDefend>(),
    registered::<Pong>(),
];

/// Seconds of simulated time per game step in the agent games.
pub const AGENT_DT: f32 = 0.025;
/// Rapier solver substeps per agent-game step.
pub const AGENT_SOLVER_ITERATIONS: usize = 4;
/// Constraint-solver passes per substep in the agent games.
pub const AGENT_PGS_ITERATIONS: usize = 2;

/// How the agent games' world steps.
pub(crate) const AGENT_SOLVER: Solver = Solver {
    dt: AGENT_DT,
    substeps: AGENT_SOLVER_ITERATIONS,
    pgs_iterations: AGENT_PGS_ITERATIONS,
};

const MAX_LINVEL: f32 = 30.0;
const MAX_ANGVEL: f32 = 60.0;
/// A body farther than this from the centre in x or y (or above it in z) has left the world.
pub(crate) const WORLD_HALF: f32 = 50.0;
/// Start draws tried before a game's fallback placement.
pub(crate) const START_TRIES: usize = 64;

/// The largest `|shaping|` weight. A step's potential change is at most a few metres, so a
/// step's reward stays below ~1e4 and a return over the longest episode (1e6 steps) far
/// inside `f32`; the competition's own weights are below 1.
pub const MAX_SHAPING: f32 = 1000.0;

/// The parameters every physics game takes after its own.
const SHARED_KEYS: [&str; 2] = ["max_steps", "shaping"];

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
    /// The name `render_state` gives the shape.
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

/// How a game's world steps: simulated seconds per game step and rapier's solver passes.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Solver {
    pub dt: f32,
    /// Rapier's substeps per step.
    pub substeps: usize,
    /// Constraint-solver passes per substep.
    pub pgs_iterations: usize,
}

/// What a physics game is before any episode: its registry facts and its spec.
#[derive(Clone, Copy, Debug)]
pub(crate) struct About {
    /// The registry name, e.g. `sumo-ants`.
    pub name: &'static str,
    /// One sentence for listings.
    pub description: &'static str,
    /// The parameters with their defaults, for listings (the shared `max_steps` and
    /// `shaping` included).
    pub params: &'static str,
    /// The game's own parameter keys; the shared `max_steps` and `shaping` follow them.
    pub keys: &'static [&'static str],
    /// Each player's observation size.
    pub obs_size: usize,
    /// Each player's actuators: its action space is the box `[-1, 1]^actions`.
    pub actions: usize,
    /// The default episode limit.
    pub max_steps: u32,
    pub solver: Solver,
}

/// Where an episode stands when the rules judge or observe it.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Clock {
    /// Steps taken.
    pub step: u32,
    pub max_steps: u32,
}

impl Clock {
    /// Whether the episode has reached its limit.
    pub fn at_limit(self) -> bool {
        self.step >= self.max_steps
    }

    /// The fraction of the episode left (the last value of every observation).
    pub fn left(self) -> f32 {
        1.0 - self.step as f32 / self.max_steps as f32
    }
}

/// A player's home frame: the world frame for player 1, turned half a turn about z for
/// player 2.
#[derive(Clone, Copy, Debug)]
pub(crate) struct HomeFrame {
    pub player: usize,
}

impl HomeFrame {
    /// The sign x and y take in this frame: +1 for player 1, −1 for player 2.
    pub fn sign(self) -> f32 {
        if self.player == 0 { 1.0 } else { -1.0 }
    }

    /// Appends a world vector as this frame sees it.
    pub fn push_vec3(self, o: &mut Vec<f32>, v: Vector) {
        let s = self.sign();
        o.extend_from_slice(&[v.x * s, v.y * s, v.z]);
    }

    /// Appends a body's position and velocity in the plane, as this frame sees them.
    pub fn push_planar(self, o: &mut Vec<f32>, x: Vector, v: Vector) {
        let s = self.sign();
        o.extend_from_slice(&[x.x * s, x.y * s, v.x * s, v.y * s]);
    }

    /// A world orientation as this frame sees it: for player 2, turned by −180° about z.
    ///
    /// A turn of +180° is the same rotation but the other unit quaternion of the pair:
    /// player 2's start heading (yaw π + δ) would then read (0, 0, −sin δ/2, −cos δ/2) where
    /// player 1's (yaw δ) reads (0, 0, sin δ/2, cos δ/2), every component's sign flipped, and a
    /// policy trained in one seat would see an orientation it never met in the other. With
    /// −180° the two seats' mirrored states read the same four numbers.
    pub fn rotation(self, q: Rotation) -> Rotation {
        if self.player == 0 {
            q
        } else {
            Rotation::from_rotation_z(-std::f32::consts::PI) * q
        }
    }
}

/// An episode's bodies: the world and the handles the shared code and the rules read.
pub(crate) struct Scene {
    pub world: World,
    /// The players' articulated bodies, player 1's first (agent games).
    pub agents: Vec<Agent>,
    /// The players' paddles, player 1's first (Pong).
    pub paddles: Vec<RigidBodyHandle>,
    /// The ball, in games with one.
    pub ball: Option<RigidBodyHandle>,
}

impl Scene {
    fn new(solver: Solver) -> Self {
        Scene {
            world: World::new(solver.dt, solver.substeps, solver.pgs_iterations),
            agents: Vec::new(),
            paddles: Vec::new(),
            ball: None,
        }
    }

    /// Player `p`'s torso position (agent games).
    pub fn torso(&self, p: usize) -> Vector {
        self.world.bodies[self.agents[p].torso].translation()
    }

    /// The ball's body; only games that built one ask.
    pub fn ball(&self) -> &RigidBody {
        &self.world.bodies[self.ball.expect("this game has a ball")]
    }

    /// Sets both agents' motor targets from their checked actions and steps the world.
    pub fn drive_and_step(&mut self, actions: [&[f32]; 2]) {
        self.agents[0].drive(&mut self.world, actions[0]);
        self.agents[1].drive(&mut self.world, actions[1]);
        self.world.step();
    }

    /// Clamps body velocities; reports whether the state is sane (finite, inside the world).
    fn guard(&mut self) -> bool {
        let w = &mut self.world;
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

    /// Every drawn collider, as `render_state` lists it.
    fn drawn_bodies(&self) -> Vec<Value> {
        let w = &self.world;
        w.drawn
            .iter()
            .enumerate()
            .map(|(i, d)| {
                let pose = w.colliders[d.collider].position();
                json!({
                    "id": i,
                    "player": d.player,
                    "shape": d.shape.name(),
                    "size": d.size,
                    "pos": pose.translation.to_array(),
                    "rot": pose.rotation.to_array(),
                })
            })
            .collect()
    }
}

/// The observation size of an agent game whose bodies have `actuators` actuators and whose
/// task state has `task` values (see the module docs for the layout).
pub(crate) const fn agent_obs_size(actuators: usize, task: usize) -> usize {
    13 + 2 * actuators + 6 + task
}

/// The start of every agent game's observation, in `me`'s home frame: own torso position,
/// orientation, velocities, joint angles and velocities, then the opponent's torso position
/// and velocity.
pub(crate) fn observe_agents(scene: &Scene, me: HomeFrame, o: &mut Vec<f32>) {
    let w = &scene.world;
    let agent = &scene.agents[me.player];
    let torso = &w.bodies[agent.torso];
    me.push_vec3(o, torso.translation());
    o.extend_from_slice(&me.rotation(*torso.rotation()).to_array());
    me.push_vec3(o, torso.linvel());
    me.push_vec3(o, torso.angvel());
    agent.joint_angles(w, o);
    agent.joint_velocities(w, o);
    let opp = &w.bodies[scene.agents[1 - me.player].torso];
    me.push_vec3(o, opp.translation());
    me.push_vec3(o, opp.linvel());
}

/// Where [`observe_agents`] puts the opponent's torso position and velocity, for bodies with
/// `actuators` actuators: `[13 + 2d .. 19 + 2d]`.
pub(crate) fn agent_opponent_features(actuators: usize) -> Vec<usize> {
    (13 + 2 * actuators..19 + 2 * actuators).collect()
}

/// Player `p`'s start heading: facing the other side, jittered by up to ±0.1 rad.
pub(crate) fn start_heading(rng: &mut ChaCha8Rng, p: usize) -> f32 {
    let pi = std::f32::consts::PI;
    (if p == 0 { 0.0 } else { pi }) + rng.random_range(-0.1f32..0.1)
}

/// What one physics game decides, over the shared [`Scene`]: everything else (stepping,
/// action checks, the clock, rewards, shaping, guards, replays) is [`PhysicsGame`]'s.
///
/// A rules value holds the game's parameters and its episode state; [`Rules::build`] resets
/// the episode state, so a copy taken at any time replays an episode from its seed.
pub(crate) trait Rules: CloneRules + Any + Send {
    /// The game's registry facts and spec.
    fn about() -> About
    where
        Self: Sized;

    /// Reads the game's own parameters ([`About::keys`]: the description has been checked to
    /// hold no others but the shared ones, which the caller reads).
    fn from_params(p: &Params) -> Result<Self, GameError>
    where
        Self: Sized;

    /// Builds an episode's bodies into `scene` (an empty world) from the episode's random
    /// stream, and resets the rules' episode state.
    fn build(&mut self, scene: &mut Scene, rng: &mut ChaCha8Rng);

    /// One game step: applies both players' checked actions and steps the world once. The
    /// default drives the agents' motors.
    fn advance(&mut self, scene: &mut Scene, actions: [&[f32]; 2], _rng: &mut ChaCha8Rng) {
        scene.drive_and_step(actions);
    }

    /// Player 1's shaping potential φ.
    fn potential(&self, scene: &Scene) -> f32;

    /// The outcome the rules decide after a step, if any, and why.
    fn judge(&self, scene: &Scene, clock: Clock) -> Option<(Outcome, EndReason)>;

    /// The outcome of an episode that reaches its limit undecided.
    fn at_limit(&self) -> Outcome {
        Outcome::Draw
    }

    /// How many values these rules' parameters add to [`About::obs_size`] (an optional
    /// observation extension, such as sumo's `heading`).
    fn extra_obs(&self) -> usize {
        0
    }

    /// Appends `me`'s observation: [`About::obs_size`] plus [`Rules::extra_obs`] values
    /// (non-finite ones are reported as 0 by the caller).
    fn observe(&self, scene: &Scene, me: HomeFrame, clock: Clock, o: &mut Vec<f32>);

    /// The indices of a player's observation that describe its opponent.
    fn opponent_features(&self) -> Vec<usize>;

    /// What `render_state` draws around the bodies: its `arena` object, with a `type`.
    fn arena(&self) -> Value;
}

/// Copies boxed rules (what a clone replays with); every `Clone` rules type has it.
pub(crate) trait CloneRules {
    fn clone_rules(&self) -> Box<dyn Rules>;
}

impl<R: Rules + Clone> CloneRules for R {
    fn clone_rules(&self) -> Box<dyn Rules> {
        Box::new(self.clone())
    }
}

/// A registered physics game: how to list it and load it.
#[derive(Clone, Copy)]
pub(crate) struct Registered {
    pub about: fn() -> About,
    pub load: fn(&Params) -> Result<Box<dyn Game>, GameError>,
    pub build: fn(&Params) -> Result<PhysicsGame, GameError>,
}

/// The registration of the rules type `R`.
pub(crate) const fn registered<R: Rules>() -> Registered {
    Registered {
        about: R::about,
        load: load::<R>,
        build: build::<R>,
    }
}

impl Registered {
    /// The registry entry.
    pub fn entry(&self) -> Entry {
        let about = (self.about)();
        Entry {
            name: about.name,
            description: about.description,
            params: about.params,
            load: self.load,
        }
    }
}

/// The registry entries of this family of games.
pub fn entries() -> Vec<Entry> {
    GAMES.iter().map(Registered::entry).collect()
}

fn load<R: Rules>(p: &Params) -> Result<Box<dyn Game>, GameError> {
    Ok(Box::new(build::<R>(p)?))
}

/// Reads `p` (the game's own parameters, then the shared ones) into a game of rules `R`.
fn build<R: Rules>(p: &Params) -> Result<PhysicsGame, GameError> {
    let mut about = R::about();
    let keys: Vec<&str> = about.keys.iter().copied().chain(SHARED_KEYS).collect();
    p.only(&keys)?;
    let rules = R::from_params(p)?;
    about.obs_size += rules.extra_obs();
    let max_steps = p.u32_in(
        "max_steps",
        about.max_steps,
        1,
        crate::Limits::DEFAULT.max_episode_steps,
    )?;
    let shaping = p.f32_in("shaping", 0.0, -MAX_SHAPING, MAX_SHAPING)?;
    let name = p.input.trim().to_string();
    Ok(PhysicsGame::new(
        about,
        Box::new(rules),
        name,
        max_steps,
        shaping,
    ))
}

/// Loads one of this module's games as its concrete type (for tests, benchmarks and tools
/// that need [`PhysicsGame::end_reason`] and the other inspection methods).
pub fn load_physics(description: &str) -> Result<PhysicsGame, GameError> {
    load_from(GAMES, description)
}

/// Loads `description` as one of `games`.
pub(crate) fn load_from(games: &[Registered], description: &str) -> Result<PhysicsGame, GameError> {
    let (name, params) = crate::registry::parse_description(description)?;
    match games.iter().find(|g| (g.about)().name == name) {
        Some(g) => (g.build)(&params),
        None => Err(GameError::UnknownGame {
            name,
            known: games
                .iter()
                .map(|g| (g.about)().name)
                .collect::<Vec<_>>()
                .join(", "),
        }),
    }
}

/// Something that changed the world: what a clone replays.
#[derive(Clone, Debug)]
enum Event {
    /// A step; its checked actions are the next two of [`PhysicsGame::actions`].
    Step,
    Shove(usize, [f32; 3], [f32; 3]),
    PushTorso(usize, [f32; 3]),
    PlaceBall([f32; 3], [f32; 3]),
}

/// One physics game: a rapier world, two players and the rules of one game (sumo,
/// you-shall-not-pass, kick-and-defend, pong).
///
/// Cloning replays the episode from its seed (bit for bit the same state), which costs as
/// much as the steps taken so far.
pub struct PhysicsGame {
    spec: GameSpec,
    about: About,
    rules: Box<dyn Rules>,
    shaping: f32,
    /// The episode's bodies, once reset.
    scene: Option<Scene>,
    /// The episode's random stream after the start was drawn (Pong's serves).
    rng: ChaCha8Rng,
    t: u32,
    done: bool,
    outcome: Option<Outcome>,
    end: Option<EndReason>,
    potential: f32,
    returns: [f32; 2],
    seed: u64,
    log: Vec<Event>,
    /// The checked actions of every step in `log`, player 1's then player 2's, flat (so a
    /// step appends to a buffer the next episode reuses, and allocates nothing).
    actions: Vec<f32>,
}

impl PhysicsGame {
    fn new(
        about: About,
        rules: Box<dyn Rules>,
        name: String,
        max_steps: u32,
        shaping: f32,
    ) -> Self {
        let player = PlayerSpec {
            obs_size: about.obs_size,
            action_space: ActionSpace::uniform_box(about.actions, -1.0, 1.0),
        };
        PhysicsGame {
            spec: GameSpec {
                name,
                players: [player.clone(), player],
                max_steps,
            },
            about,
            rules,
            shaping,
            scene: None,
            rng: ChaCha8Rng::seed_from_u64(0),
            t: 0,
            done: false,
            outcome: None,
            end: None,
            potential: 0.0,
            returns: [0.0; 2],
            seed: 0,
            log: Vec::new(),
            actions: Vec::new(),
        }
    }

    /// The rules, as their own type when they are `R`.
    pub(crate) fn rules_as<R: Rules>(&self) -> Option<&R> {
        let rules: &dyn Any = self.rules.as_ref();
        rules.downcast_ref()
    }

    /// The ball's velocity, in games with a ball.
    pub fn ball_velocity(&self) -> Option<[f32; 3]> {
        let s = self.scene.as_ref()?;
        Some(s.world.bodies[s.ball?].linvel().to_array())
    }

    /// A player's whole-body centre of mass (agent games), in world coordinates.
    pub fn center_of_mass(&self, player: usize) -> Option<[f32; 3]> {
        let s = self.scene.as_ref()?;
        Some(s.agents.get(player)?.center_of_mass(&s.world).to_array())
    }

    /// Why the last episode ended, once it has.
    pub fn end_reason(&self) -> Option<EndReason> {
        self.end
    }

    /// Simulated seconds per game step.
    pub fn dt(&self) -> f32 {
        self.about.solver.dt
    }

    /// Steps taken in this episode.
    pub fn steps(&self) -> u32 {
        self.t
    }

    /// The torso (agent games) or paddle (pong) position of `player`, in world coordinates.
    pub fn torso_position(&self, player: usize) -> Option<[f32; 3]> {
        let s = self.scene.as_ref()?;
        let h = if s.paddles.is_empty() {
            s.agents.get(player)?.torso
        } else {
            *s.paddles.get(player)?
        };
        Some(s.world.bodies[h].translation().to_array())
    }

    /// The ball's position, in games with a ball.
    pub fn ball_position(&self) -> Option<[f32; 3]> {
        let s = self.scene.as_ref()?;
        Some(s.world.bodies[s.ball?].translation().to_array())
    }

    /// Test and tool hook: moves a player's whole body (or paddle) by `delta` and sets its
    /// velocity, as a scripted push would.
    pub fn shove(&mut self, player: usize, delta: [f32; 3], velocity: [f32; 3]) {
        let Some(s) = self.scene.as_mut() else { return };
        self.log.push(Event::Shove(player, delta, velocity));
        let handles: Vec<RigidBodyHandle> = if s.paddles.is_empty() {
            s.agents[player].bodies.clone()
        } else {
            vec![s.paddles[player]]
        };
        for h in handles {
            let b = &mut s.world.bodies[h];
            let p = b.translation() + Vector::from_array(delta);
            b.set_translation(p, true);
            b.set_linvel(Vector::from_array(velocity), true);
        }
    }

    /// Test and tool hook: sets the velocity of a player's torso alone, as a blow to the
    /// chest would.
    pub fn push_torso(&mut self, player: usize, velocity: [f32; 3]) {
        let Some(s) = self.scene.as_mut() else { return };
        self.log.push(Event::PushTorso(player, velocity));
        if let Some(a) = s.agents.get(player) {
            s.world.bodies[a.torso].set_linvel(Vector::from_array(velocity), true);
        }
    }

    /// Test and tool hook: places the ball and sets its velocity.
    pub fn place_ball(&mut self, pos: [f32; 3], velocity: [f32; 3]) {
        let Some(s) = self.scene.as_mut() else { return };
        let Some(h) = s.ball else { return };
        self.log.push(Event::PlaceBall(pos, velocity));
        let b = &mut s.world.bodies[h];
        b.set_translation(Vector::from_array(pos), true);
        b.set_linvel(Vector::from_array(velocity), true);
    }

    /// A new game in the same state, by replaying this episode from its seed.
    pub fn replayed(&self) -> PhysicsGame {
        let mut g = PhysicsGame::new(
            self.about,
            self.rules.clone_rules(),
            self.spec.name.clone(),
            self.spec.max_steps,
            self.shaping,
        );
        if self.scene.is_none() {
            return g;
        }
        g.reset(self.seed);
        let mut steps = self.actions.chunks_exact(self.about.actions);
        for e in &self.log {
            match e {
                Event::Step => {
                    let (Some(a0), Some(a1)) = (steps.next(), steps.next()) else {
                        unreachable!("every logged step has both players' actions")
                    };
                    // Replaying checked actions of a running episode cannot fail.
                    let _ = g.step(&[Action::Box(a0.to_vec()), Action::Box(a1.to_vec())]);
                }
                Event::Shove(p, d, v) => g.shove(*p, *d, *v),
                Event::PushTorso(p, v) => g.push_torso(*p, *v),
                Event::PlaceBall(x, v) => g.place_ball(*x, *v),
            }
        }
        g
    }

    fn clock(&self) -> Clock {
        Clock {
            step: self.t,
            max_steps: self.spec.max_steps,
        }
    }

    fn scene(&self) -> &Scene {
        self.scene.as_ref().expect("reset")
    }

    /// Both actions checked against their spaces, as the boxes they are.
    /// Appends both players' checked actions to [`Self::actions`] and returns where they
    /// start; on an error nothing is appended.
    fn append_checked(&mut self, actions: &[Action; 2]) -> Result<usize, GameError> {
        let start = self.actions.len();
        for (p, a) in actions.iter().enumerate() {
            let space = &self.spec.players[p].action_space;
            if let Err(e) = space.check_into(p, a, &mut self.actions) {
                self.actions.truncate(start);
                return Err(e);
            }
        }
        Ok(start)
    }

    /// The shaping reward of the step just taken, `w · (φ_t − φ_{t−1})` (0 when off).
    fn shaping_reward(&mut self) -> f32 {
        if self.shaping == 0.0 {
            return 0.0;
        }
        let phi = self.rules.potential(self.scene());
        let r = self.shaping * (phi - self.potential);
        self.potential = phi;
        r
    }

    /// Ends the episode when the rules or the limit decide it.
    fn judge(&mut self) {
        let clock = self.clock();
        let decided = match self.rules.judge(self.scene(), clock) {
            Some(d) => Some(d),
            None if clock.at_limit() => Some((self.rules.at_limit(), EndReason::Limit)),
            None => None,
        };
        if let Some((o, why)) = decided {
            self.end(o, why);
        }
    }

    fn end(&mut self, outcome: Outcome, why: EndReason) {
        self.done = true;
        self.outcome = Some(outcome);
        self.end = Some(why);
    }

    /// Player 1's reward for the step just taken: shaping, then the outcome's score if the
    /// step ended the episode. A state gone unsound ends it as a draw, unshaped.
    fn settle_step(&mut self) -> f32 {
        let scene = self.scene.as_mut().expect("reset");
        if !scene.guard() {
            self.end(Outcome::Draw, EndReason::Unstable);
            return 0.0;
        }
        let mut r1 = 0.0;
        r1 += self.shaping_reward();
        self.judge();
        if let Some(o) = self.outcome {
            r1 += o.score(0) as f32;
        }
        r1
    }

    /// Player `p`'s observation, written over `o`.
    fn observe_into(&self, p: usize, o: &mut Vec<f32>) {
        o.clear();
        o.reserve(self.about.obs_size);
        let me = HomeFrame { player: p };
        self.rules.observe(self.scene(), me, self.clock(), o);
        debug_assert_eq!(o.len(), self.about.obs_size);
        for x in o.iter_mut() {
            if !x.is_finite() {
                *x = 0.0;
            }
        }
    }

    fn observe_both(&self) -> [Vec<f32>; 2] {
        [0, 1].map(|p| {
            let mut o = Vec::new();
            self.observe_into(p, &mut o);
            o
        })
    }
}

impl Game for PhysicsGame {
    fn spec(&self) -> &GameSpec {
        &self.spec
    }

    fn reset(&mut self, seed: u64) -> [Vec<f32>; 2] {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut scene = Scene::new(self.about.solver);
        self.rules.build(&mut scene, &mut rng);
        self.scene = Some(scene);
        self.rng = rng;
        self.seed = seed;
        self.log.clear();
        self.actions.clear();
        self.t = 0;
        self.done = false;
        self.outcome = None;
        self.end = None;
        self.returns = [0.0; 2];
        self.potential = self.rules.potential(self.scene());
        self.observe_both()
    }

    fn step(&mut self, actions: &[Action; 2]) -> Result<Step, GameError> {
        let mut out = Step::default();
        self.step_into(actions, &mut out)?;
        Ok(out)
    }

    fn step_into(&mut self, actions: &[Action; 2], out: &mut Step) -> Result<(), GameError> {
        if self.scene.is_none() {
            return Err(GameError::NotReset);
        }
        if self.done {
            return Err(GameError::EpisodeOver);
        }
        let start = self.append_checked(actions)?;
        let (a0, a1) = self.actions[start..].split_at(self.about.actions);
        let scene = self.scene.as_mut().expect("reset");
        self.rules.advance(scene, [a0, a1], &mut self.rng);
        self.log.push(Event::Step);
        self.t += 1;
        let r1 = self.settle_step();
        self.returns[0] += r1;
        self.returns[1] -= r1;
        for (p, o) in out.obs.iter_mut().enumerate() {
            self.observe_into(p, o);
        }
        out.rewards = [r1, -r1];
        out.done = self.done;
        out.outcome = self.outcome;
        Ok(())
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

    /// gym-compete's and the official code's way: shaping annealed to the sparse reward.
    fn shaped_by_default(&self) -> bool {
        true
    }

    /// Each game's own: the agent games give the opponent's torso position and velocity
    /// (`[13 + 2d .. 19 + 2d]`, `d` actuators), Pong the opponent paddle's (`[4..8]`).
    fn opponent_features(&self, _player: usize) -> Option<Vec<usize>> {
        Some(self.rules.opponent_features())
    }

    fn render_state(&self) -> Option<Value> {
        let scene = self.scene.as_ref()?;
        Some(json!({
            "kind": "bodies",
            "game": self.spec.name,
            "t": self.t as f32 * self.dt(),
            "step": self.t,
            "bodies": scene.drawn_bodies(),
            "arena": self.rules.arena(),
            "score": {
                "returns": self.returns,
                "outcome": self.outcome,
            },
        }))
    }
}
