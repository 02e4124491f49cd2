//! Sumo-Ants and Sumo-Humans (gym-compete `sumo.py`, `SumoEnv`): two agents in a round ring;
//! one rules type, `Sumo`, over either body.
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
//! **Parameters**: `arena`, the ring's radius in m, in [1.5, 20]: given → fixed for every
//! episode; absent → drawn per episode from the reference's range. `heading`, `true` or
//! `false` (default): the heading-frame observation values below. `torque`, in [1, 10⁴] N·m:
//! given → the joints are torque motors of that strength (gym-compete's ant has `<motor
//! gear="150">` on every hip and ankle, and its joint `range`s as limits), so a zero action is
//! limp; absent → the position servos of every agent game, which hold the stance under a zero
//! action. Differences: gym-compete's ant is light (geom density 5, about 0.9 kg) with a rotor
//! inertia (`armature="1"`) and damping 1 on every joint; ours weighs 60 kg and has neither, so
//! its `G` is set for our masses, not copied from the reference's 150.
//!
//! **Shaping potential** φ (player 1's; the game's `shaping` weight scales its changes), three
//! terms, all zero-sum:
//! - *ring position*: the opponent's distance from the centre minus one's own;
//! - *push*: how far the two torsos together have moved so far towards the opponent's side,
//!   each step along the line from oneself to the opponent (player 1's forward steps and
//!   player 2 being driven back count for player 1; player 2's for player 2). This is a
//!   path term, accumulated step by step, so it rewards closing in and pressing forward;
//!   the ring position alone is best served by standing in the centre and never engaging;
//! - *ring end*: 1 once the opponent has fallen or left the ring, minus 1 once oneself has.
//!   gym-compete charges a player that falls or leaves the ring its `GOAL_REWARD` even when
//!   the agents never touched (`SumoEnv.goal_rewards`); the outcome is still a draw then,
//!   so only the shaping carries that charge here.
//!
//! gym-compete's own dense reward (`AntFighter.after_step`: staying near the centre, a
//! survival bonus, control and contact costs) is per agent and not zero-sum; these terms are
//! the zero-sum reading of it with an approach term added, for the trainer to anneal away.
//!
//! **Observation**: the agent games' (module [`physics`](super)), then the task state: this
//! episode's arena radius, own and opponent's horizontal distance from the centre, fraction
//! of the episode left (4). With `heading=true`, 6 more values come before the fraction
//! left, in the torso's *heading frame* (x along the torso's forward axis projected on the
//! ground, y to its left): the opponent's torso position and velocity relative to one's own
//! (2 + 2), and the ring's centre (2). They repeat what the home-frame values already hold,
//! turned by the torso's yaw: a tanh MLP finds "which way is the opponent, and the centre,
//! from where I face" hard to compute from a quaternion. They need no home frame, so both
//! seats read them alike. gym-compete's observation has neither (MuJoCo's full state). Off
//! by default, so that bots trained on the plain observation keep playing `sumo-ants`.

use std::marker::PhantomData;

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rapier3d::prelude::{RigidBody, Vector};
use serde_json::{Value, json};

use super::bodies::{self, Agent, Drive, Placement};
use super::world::World;
use super::{
    AGENT_SOLVER, About, Clock, EndReason, HomeFrame, PhysicsGame, Rules, START_TRIES, Scene,
    agent_obs_size, agent_opponent_features, observe_agents, start_heading,
};
use crate::registry::Params;
use crate::{GameError, Outcome};

/// `SumoEnv._is_fallen`'s limit for the ant, above the arena's top.
pub(crate) const ANT_FALL_HEIGHT: f32 = 0.3;
/// `SumoEnv._is_fallen`'s limit for the humanoid, above the arena's top.
pub(crate) const HUMAN_FALL_HEIGHT: f32 = 0.5;
/// The task state's values in the observation.
const TASK: usize = 4;
/// The heading-frame values `heading=true` appends.
const HEADING: usize = 6;

/// A body sumo is played with: its registry facts and its reference's ring.
pub(crate) trait Wrestler: Clone + Send + 'static {
    const NAME: &'static str;
    const DESCRIPTION: &'static str;
    const PARAMS: &'static str;
    const ACTUATORS: usize;
    /// The arena radius range of the reference's registration.
    const RADII: (f32, f32);
    /// The torso height at or below which the body has fallen.
    const FALL_HEIGHT: f32;
    /// How far the body reaches horizontally from its torso's centre in its stance.
    fn reach() -> f32;
    fn build(world: &mut World, player: usize, place: Placement, torque: Drive) -> Agent;
}

/// Sumo-Ants' body.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Ants;

impl Wrestler for Ants {
    const NAME: &'static str = "sumo-ants";
    const DESCRIPTION: &'static str = "Two ants in a round arena; a player wins when the other, after they touched, falls or leaves the ring (gym-compete sumo).";
    const PARAMS: &'static str = "arena=R (optional: absent, drawn per episode from [2.5, 4.5]), torque=G (optional: absent, position servos; given, torque motors of G N·m, limp under a zero action), heading=false (true: 6 heading-frame observation values appended), max_steps=500, shaping=0.0";
    const ACTUATORS: usize = bodies::ANT_ACTUATORS;
    const RADII: (f32, f32) = (2.5, 4.5);
    const FALL_HEIGHT: f32 = ANT_FALL_HEIGHT;
    fn reach() -> f32 {
        bodies::ant_reach()
    }
    fn build(world: &mut World, player: usize, place: Placement, torque: Drive) -> Agent {
        bodies::ant(world, player, place, torque)
    }
}

/// Sumo-Humans' body.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Humans;

impl Wrestler for Humans {
    const NAME: &'static str = "sumo-humans";
    const DESCRIPTION: &'static str = "Two humanoids in a round arena; a player wins when the other, after they touched, falls or leaves the ring (gym-compete sumo).";
    const PARAMS: &'static str = "arena=R (optional: absent, drawn per episode from [1.5, 3.5]), torque=G (optional: absent, position servos; given, torque motors of G N·m, limp under a zero action), heading=false (true: 6 heading-frame observation values appended), max_steps=500, shaping=0.0";
    const ACTUATORS: usize = bodies::HUMAN_ACTUATORS;
    const RADII: (f32, f32) = (1.5, 3.5);
    const FALL_HEIGHT: f32 = HUMAN_FALL_HEIGHT;
    fn reach() -> f32 {
        bodies::HUMAN_REACH
    }
    fn build(world: &mut World, player: usize, place: Placement, torque: Drive) -> Agent {
        bodies::humanoid(world, player, place, torque)
    }
}

/// Sumo's rules, with bodies `B`.
#[derive(Clone, Debug)]
pub(crate) struct Sumo<B> {
    /// The fixed radius, or `None` to draw one per episode.
    arena: Option<f32>,
    /// The `torque` param: how the bodies' joints are driven.
    torque: Drive,
    /// The `heading` param: whether the observation ends with the heading-frame values.
    heading: bool,
    bout: Bout,
    body: PhantomData<B>,
}

/// What a sumo episode has drawn and seen so far.
#[derive(Clone, Copy, Debug, Default)]
struct Bout {
    /// This episode's arena radius.
    radius: f32,
    /// Whether the agents have touched during this episode.
    touched: bool,
    /// The push so far: how far the two torsos together have moved towards player 2's
    /// side, along the line from player 1 to player 2 at each step (the shaping's path term).
    push: f32,
}

impl<B: Wrestler> Rules for Sumo<B> {
    fn about() -> About {
        About {
            name: B::NAME,
            description: B::DESCRIPTION,
            params: B::PARAMS,
            keys: &["arena", "torque", "heading"],
            obs_size: agent_obs_size(B::ACTUATORS, TASK),
            actions: B::ACTUATORS,
            max_steps: 500,
            solver: AGENT_SOLVER,
        }
    }

    fn from_params(p: &Params) -> Result<Self, GameError> {
        let arena = p.f32_opt("arena", 1.5, 20.0)?;
        let torque = p.f32_opt("torque", 1.0, 10_000.0)?;
        Ok(Sumo {
            arena,
            torque,
            heading: p.bool_or("heading", false)?,
            bout: Bout::default(),
            body: PhantomData,
        })
    }

    fn build(&mut self, scene: &mut Scene, rng: &mut ChaCha8Rng) {
        let (lo, hi) = B::RADII;
        let r = self.arena.unwrap_or_else(|| rng.random_range(lo..hi));
        self.bout = Bout {
            radius: r,
            touched: false,
            push: 0.0,
        };
        let starts = sumo_starts(rng, r, lo, B::reach());
        scene.world.add_ground(r + 3.0, r + 3.0, 0.0);
        for (p, (x, y)) in starts.into_iter().enumerate() {
            let place = Placement {
                x,
                y,
                yaw: start_heading(rng, p),
            };
            scene
                .agents
                .push(B::build(&mut scene.world, p, place, self.torque));
        }
    }

    fn advance(&mut self, scene: &mut Scene, actions: [&[f32]; 2], _rng: &mut ChaCha8Rng) {
        let before = [0, 1].map(|p| scene.torso(p).truncate());
        scene.drive_and_step(actions);
        self.bout.touched = self.bout.touched || scene.world.agents_touching();
        let after = [0, 1].map(|p| scene.torso(p).truncate());
        let line = (before[1] - before[0]).normalize_or_zero();
        let moved = (after[0] - before[0]) + (after[1] - before[1]);
        if moved.is_finite() {
            self.bout.push += moved.dot(line);
        }
    }

    fn potential(&self, scene: &Scene) -> f32 {
        let radial = |p: usize| scene.torso(p).truncate().length();
        let [fallen, out] = self.ended(scene);
        let lost = |p: usize| f32::from(u8::from(fallen[p] || out[p]));
        radial(1) - radial(0) + self.bout.push + lost(1) - lost(0)
    }

    fn judge(&self, scene: &Scene, _clock: Clock) -> Option<(Outcome, EndReason)> {
        let [fallen, out] = self.ended(scene);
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
            _ if !self.bout.touched => (Outcome::Draw, EndReason::NoContact),
            [true, false] => (Outcome::Player2Wins, EndReason::Rule),
            _ => (Outcome::Player1Wins, EndReason::Rule),
        })
    }

    fn observe(&self, scene: &Scene, me: HomeFrame, clock: Clock, o: &mut Vec<f32>) {
        observe_agents(scene, me, o);
        o.extend_from_slice(&[
            self.bout.radius,
            scene.torso(me.player).truncate().length(),
            scene.torso(1 - me.player).truncate().length(),
        ]);
        if self.heading {
            let w = &scene.world;
            let own = &w.bodies[scene.agents[me.player].torso];
            let opp = &w.bodies[scene.agents[1 - me.player].torso];
            let turn = heading_frame(own);
            o.extend_from_slice(&turn(opp.translation() - own.translation()));
            o.extend_from_slice(&turn(opp.linvel() - own.linvel()));
            o.extend_from_slice(&turn(-own.translation()));
        }
        o.push(clock.left());
    }

    fn extra_obs(&self) -> usize {
        if self.heading { HEADING } else { 0 }
    }

    fn opponent_features(&self) -> Vec<usize> {
        let mut f = agent_opponent_features(B::ACTUATORS);
        if self.heading {
            // The opponent's relative position and velocity, the first 4 heading values,
            // after the agent games' values and the first 3 task values.
            let start = agent_obs_size(B::ACTUATORS, TASK) - 1;
            f.extend(start..start + 4);
        }
        f
    }

    fn arena(&self) -> Value {
        json!({"type": "ring", "radius": self.bout.radius})
    }
}

impl<B: Wrestler> Sumo<B> {
    /// Which players have fallen (`SumoEnv._is_fallen`) and which are out of the ring
    /// (`SumoEnv._past_arena`).
    fn ended(&self, scene: &Scene) -> [[bool; 2]; 2] {
        let fallen = [0, 1].map(|p| scene.torso(p).z <= B::FALL_HEIGHT);
        let out = [0, 1].map(|p| scene.torso(p).truncate().length() > self.bout.radius);
        [fallen, out]
    }
}

/// A world vector's horizontal part in `body`'s heading frame: x along the body's forward
/// axis (its local x) projected on the ground, y to its left. A body facing straight up or
/// down has no heading; its frame is then the world's.
pub(super) fn heading_frame(body: &RigidBody) -> impl Fn(Vector) -> [f32; 2] {
    let forward = *body.rotation() * Vector::X;
    let yaw = forward.y.atan2(forward.x);
    let (s, c) = if yaw.is_finite() {
        yaw.sin_cos()
    } else {
        (0.0, 1.0)
    };
    move |v: Vector| [c * v.x + s * v.y, c * v.y - s * v.x]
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

/// A uniform draw from `[lo, hi)`, or `lo` when the range is empty.
fn uniform(rng: &mut ChaCha8Rng, lo: f32, hi: f32) -> f32 {
    if hi > lo {
        rng.random_range(lo..hi)
    } else {
        lo
    }
}

impl PhysicsGame {
    /// Sumo: this episode's arena radius (the `arena` param, or the radius drawn at reset).
    pub fn arena_radius(&self) -> Option<f32> {
        self.scene.as_ref()?;
        self.bout().map(|b| b.radius)
    }

    /// Sumo: whether the agents have touched so far in this episode (what a win needs).
    pub fn agents_touched(&self) -> bool {
        self.bout().is_some_and(|b| b.touched)
    }

    fn bout(&self) -> Option<Bout> {
        let ants = self.rules_as::<Sumo<Ants>>().map(|s| s.bout);
        ants.or_else(|| self.rules_as::<Sumo<Humans>>().map(|s| s.bout))
    }
}
