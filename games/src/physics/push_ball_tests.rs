//! A sixth physics game defined entirely here, the way every physics game is: one rules type
//! and its registration. The test game, `push-ball`: two ants and a ball between them on a
//! field; the ball's centre past `x = line` is player 1's win, past `x = −line` player 2's;
//! at the limit it is a draw (the `Rules` default).
//!
//! The tests load it through its registry entry and play scripted and random episodes
//! through the [`Game`] trait.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rapier3d::prelude::*;
use serde_json::{Value, json};

use super::bodies::{self, ANT_ACTUATORS, Placement};
use super::world::BALL;
use super::{
    AGENT_SOLVER, About, Clock, EndReason, HomeFrame, PhysicsGame, Registered, Rules, Scene, Shape,
    agent_obs_size, agent_opponent_features, load_from, observe_agents, registered, start_heading,
};
use crate::registry::{Params, parse_description};
use crate::{Action, Game, GameError, Outcome};

const BALL_RADIUS: f32 = 0.3;
/// The ants' start |x|.
const START_X: f32 = 1.5;

/// Push-ball's rules.
#[derive(Clone, Copy, Debug)]
struct PushBall {
    /// The scoring lines' |x|.
    line: f32,
}

impl Rules for PushBall {
    fn about() -> About {
        About {
            name: "push-ball",
            description: "Two ants push a ball; the side it passes loses.",
            params: "line=2.0, max_steps=500, shaping=0.0",
            keys: &["line"],
            obs_size: agent_obs_size(ANT_ACTUATORS, 5),
            actions: ANT_ACTUATORS,
            max_steps: 500,
            solver: AGENT_SOLVER,
        }
    }

    fn from_params(p: &Params) -> Result<Self, GameError> {
        Ok(PushBall {
            line: p.f32_in("line", 2.0, 1.2, 10.0)?,
        })
    }

    fn build(&mut self, scene: &mut Scene, rng: &mut ChaCha8Rng) {
        scene.world.add_ground(self.line + 3.0, 4.0, 0.0);
        for (p, x) in [(0, -START_X), (1, START_X)] {
            let place = Placement {
                x,
                y: rng.random_range(-0.2f32..0.2),
                yaw: start_heading(rng, p),
            };
            scene
                .agents
                .push(bodies::ant(&mut scene.world, p, place, None));
        }
        let y = rng.random_range(-0.5f32..0.5);
        let w = &mut scene.world;
        let ball = w.bodies.insert(
            RigidBodyBuilder::dynamic()
                .translation(Vector::new(0.0, y, BALL_RADIUS))
                .can_sleep(false)
                .linear_damping(0.5),
        );
        let c = ColliderBuilder::ball(BALL_RADIUS)
            .mass(2.0)
            .friction(0.6)
            .collision_groups(InteractionGroups::new(
                BALL,
                Group::ALL,
                InteractionTestMode::And,
            ))
            .build();
        w.attach(ball, c, None, Shape::Ball, vec![BALL_RADIUS]);
        scene.ball = Some(ball);
    }

    fn potential(&self, scene: &Scene) -> f32 {
        scene.ball().translation().x
    }

    fn judge(&self, scene: &Scene, _clock: Clock) -> Option<(Outcome, EndReason)> {
        let x = scene.ball().translation().x;
        if x > self.line {
            Some((Outcome::Player1Wins, EndReason::Rule))
        } else if x < -self.line {
            Some((Outcome::Player2Wins, EndReason::Rule))
        } else {
            None
        }
    }

    fn observe(&self, scene: &Scene, me: HomeFrame, clock: Clock, o: &mut Vec<f32>) {
        observe_agents(scene, me, o);
        me.push_vec3(o, scene.ball().translation());
        o.extend_from_slice(&[self.line, clock.left()]);
    }

    fn opponent_features(&self) -> Vec<usize> {
        agent_opponent_features(ANT_ACTUATORS)
    }

    fn arena(&self) -> Value {
        json!({"type": "field", "finish_x": self.line, "half_width": 4.0})
    }
}

/// The test's registry: the one line a new game adds to `GAMES`.
const GAMES: &[Registered] = &[registered::<PushBall>()];

fn load(description: &str) -> PhysicsGame {
    load_from(GAMES, description).unwrap()
}

fn zeros() -> [Action; 2] {
    [0, 1].map(|_| Action::Box(vec![0.0; ANT_ACTUATORS]))
}

#[test]
fn physics_extra_game_loads_through_its_registry_entry() {
    let entry = GAMES[0].entry();
    assert_eq!(entry.name, "push-ball");
    let (_, params) = parse_description("push-ball(line=1.5, max_steps=60)").unwrap();
    let mut g = (entry.load)(&params).unwrap();
    assert_eq!(g.spec().name, "push-ball(line=1.5, max_steps=60)");
    assert_eq!(g.spec().max_steps, 60);
    for p in 0..2 {
        assert_eq!(g.spec().players[p].obs_size, 13 + 16 + 6 + 5);
        assert_eq!(g.spec().players[p].action_space.size(), 8);
    }
    let obs = g.reset(3);
    assert!(obs.iter().all(|o| o.len() == 40));
    assert_eq!(obs[0][38], 1.5);
    assert_eq!(g.render_state().unwrap()["arena"]["type"], "field");
    // Its own key and the shared ones, nothing else.
    for bad in [
        "push-ball(arena=2)",
        "push-ball(line=0.5)",
        "push-ball(max_steps=0)",
    ] {
        assert!(
            matches!(
                load_from(GAMES, bad).err(),
                Some(GameError::BadDescription { .. })
            ),
            "{bad}"
        );
    }
    let err = load_from(GAMES, "push-ball(arena=2)").err().unwrap();
    assert!(
        err.to_string().contains("line, max_steps, shaping"),
        "{err}"
    );
    assert!(matches!(
        load_from(GAMES, "sumo-ants").err(),
        Some(GameError::UnknownGame { .. })
    ));
}

#[test]
fn physics_extra_game_judges_its_lines_and_its_limit() {
    let mut g = load("push-ball");
    for (x, outcome, rewards) in [
        (2.1f32, Outcome::Player1Wins, [1.0, -1.0]),
        (-2.1, Outcome::Player2Wins, [-1.0, 1.0]),
    ] {
        g.reset(1);
        g.place_ball([x, 0.0, BALL_RADIUS], [0.0; 3]);
        let s = g.step(&zeros()).unwrap();
        assert!(s.done);
        assert_eq!(s.outcome, Some(outcome));
        assert_eq!(s.rewards, rewards);
        assert_eq!(g.end_reason(), Some(EndReason::Rule));
        assert!(matches!(g.step(&zeros()), Err(GameError::EpisodeOver)));
    }
    // Zero actions: the ants stand, the ball stays inside the lines: a draw at the limit.
    let mut g = load("push-ball(max_steps=80)");
    g.reset(2);
    let mut last = None;
    for _ in 0..80 {
        last = Some(g.step(&zeros()).unwrap());
    }
    let s = last.unwrap();
    assert!(s.done);
    assert_eq!(s.outcome, Some(Outcome::Draw));
    assert_eq!(g.end_reason(), Some(EndReason::Limit));
    assert_eq!(g.steps(), 80);
}

#[test]
fn physics_extra_game_plays_zero_sum_random_episodes() {
    let mut g: Box<dyn Game> = Box::new(load("push-ball(line=1.2, max_steps=150, shaping=0.5)"));
    let features = g.opponent_features(0).unwrap();
    assert_eq!(features, (29..35).collect::<Vec<_>>());
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut outcomes = Vec::new();
    for seed in 0..16 {
        let obs = g.reset(seed);
        let mut sum = 0.0f32;
        loop {
            let a = [0, 1]
                .map(|_| Action::Box((0..8).map(|_| rng.random_range(-1.0f32..1.0)).collect()));
            let s = g.step(&a).unwrap();
            assert!(s.obs.iter().all(|o| o.len() == 40));
            assert!(s.obs.iter().flatten().all(|x| x.is_finite()));
            assert_eq!(s.rewards[1], -s.rewards[0]);
            sum += s.rewards[0];
            if s.done {
                // Shaping telescopes: the return is the outcome plus w · (φ_T − φ_0).
                let ball_x = s.obs[0][35];
                let outcome = s.outcome.unwrap().score(0) as f32;
                let expect = outcome + 0.5 * (ball_x - obs[0][35]);
                assert!((sum - expect).abs() < 1e-4, "{sum} vs {expect}");
                outcomes.push(s.outcome.unwrap());
                break;
            }
        }
    }
    // These seeds end by both lines and by the limit (random ants rarely score: 2 of 16).
    for o in [Outcome::Player1Wins, Outcome::Player2Wins, Outcome::Draw] {
        assert!(outcomes.contains(&o), "{outcomes:?}");
    }
    // A clone continues bit for bit.
    g.reset(9);
    g.step(&zeros()).unwrap();
    let mut c = g.boxed_clone();
    for _ in 0..20 {
        let (s1, s2) = (g.step(&zeros()).unwrap(), c.step(&zeros()).unwrap());
        assert_eq!(s1.obs, s2.obs);
        assert_eq!(s1.rewards, s2.rewards);
    }
}

#[test]
fn physics_extra_game_observes_in_each_players_home_frame() {
    let mut g = load("push-ball");
    let obs = g.reset(4);
    let features = g.opponent_features(0).unwrap();
    for (p, o) in obs.iter().enumerate() {
        let sign = if p == 0 { 1.0 } else { -1.0 };
        let opp = g.torso_position(1 - p).unwrap();
        let seen = &o[features[0]..features[0] + 3];
        assert_eq!(seen, [opp[0] * sign, opp[1] * sign, opp[2]]);
        // Each sees itself on the −x side.
        assert!(o[0] < 0.0, "{p}: {}", o[0]);
    }
}
