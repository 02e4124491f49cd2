//! Pong (Roboschool `roboschool/gym_pong.py`, `PongScene`, and
//! `models_robot/roboschool_pong.xml`): two paddles and a ball on a table.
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
//! **Parameters**: `ball_speed`, every serve's speed in m/s, in [0.6, 8]: absent →
//! Roboschool's drawn serve.
//!
//! **Shaping potential** φ: the ball's x.
//!
//! **Observation** (in the player's home frame, module [`physics`](super)): own paddle
//! position (x, y) and velocity (2 + 2), opponent paddle position and velocity (2 + 2), ball
//! position and velocity (2 + 2), the scoring line's |x| (1.65), the sides' |y| (1.0),
//! fraction of the episode left.
//!
//! **Action**: `[vx, vy]` as a fraction of the paddle's top speed, in the player's home frame.

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rapier3d::prelude::*;
use serde_json::{Value, json};

use super::world::{self, BALL, agent_group};
use super::{About, Clock, EndReason, HomeFrame, Rules, Scene, Shape, Solver};
use crate::registry::Params;
use crate::{GameError, Outcome};

/// Seconds of simulated time per Pong step.
pub const PONG_DT: f32 = 0.0165;
/// The ball's centre scores past |x| > this.
pub(crate) const PONG_HALF_L: f32 = 1.65;
/// The ball's centre reflects at |y| = this.
pub(crate) const PONG_HALF_W: f32 = 1.0;
/// The paddles' centre |x|, the half depth of their zones and their |y| range.
const PONG_PADDLE_X: f32 = 1.3;
const PONG_ZONE: f32 = 0.3;
const PONG_PADDLE_Y: f32 = 1.1;
const PONG_PADDLE: [f32; 3] = [0.03, 0.15, 0.03];
pub(crate) const PONG_PADDLE_SPEED: f32 = 3.0;
pub(crate) const PONG_BALL_RADIUS: f32 = 0.025;
const PONG_MAX_SPEED: f32 = 8.0;
/// Steps without a return before the ball is served again.
pub(crate) const PONG_TIMEOUT: u32 = 150;

/// Pong's rules.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Pong {
    /// The serve's fixed speed, or `None` for Roboschool's drawn serve.
    ball_speed: Option<f32>,
    rally: Rally,
}

/// Pong's rally state (Roboschool's `timeout_dir` and `timeout`).
#[derive(Clone, Copy, Debug, Default)]
struct Rally {
    /// The sign of the ball's x velocity the rally expects (+1 towards player 2).
    dir: f32,
    /// Steps left before the ball is served again.
    clock: u32,
}

impl Rules for Pong {
    fn about() -> About {
        About {
            name: "pong",
            description: "Two paddles and a ball on a table; the side the ball gets past after a return loses (Roboschool Pong).",
            params: "ball_speed=S (optional: absent, Roboschool's drawn serve), max_steps=1000, shaping=0.0",
            keys: &["ball_speed"],
            obs_size: 15,
            actions: 2,
            max_steps: 1000,
            solver: Solver {
                dt: PONG_DT,
                substeps: 2,
                pgs_iterations: 1,
            },
        }
    }

    fn from_params(p: &Params) -> Result<Self, GameError> {
        let ball_speed = p.f32_opt("ball_speed", 0.6, PONG_MAX_SPEED)?;
        Ok(Pong {
            ball_speed,
            rally: Rally::default(),
        })
    }

    fn build(&mut self, scene: &mut Scene, rng: &mut ChaCha8Rng) {
        add_paddles(scene);
        add_walls(scene);
        add_ball(scene);
        let leftwards = rng.random_bool(0.5);
        self.serve(scene, rng, leftwards);
    }

    fn advance(&mut self, scene: &mut Scene, actions: [&[f32]; 2], rng: &mut ChaCha8Rng) {
        move_paddles(scene, actions);
        scene.world.step();
        let h = scene.ball.expect("ball");
        let b = &mut scene.world.bodies[h];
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
                self.serve(scene, rng, v.x < 0.0);
            }
        }
    }

    fn potential(&self, scene: &Scene) -> f32 {
        scene.ball().translation().x
    }

    fn judge(&self, scene: &Scene, _clock: Clock) -> Option<(Outcome, EndReason)> {
        let b = scene.ball().translation();
        if b.x.abs() <= PONG_HALF_L {
            None
        } else if b.x < 0.0 {
            Some((Outcome::Player2Wins, EndReason::Rule))
        } else {
            Some((Outcome::Player1Wins, EndReason::Rule))
        }
    }

    fn observe(&self, scene: &Scene, me: HomeFrame, clock: Clock, o: &mut Vec<f32>) {
        let w = &scene.world;
        for h in [scene.paddles[me.player], scene.paddles[1 - me.player]] {
            let b = &w.bodies[h];
            // A kinematic body's velocity is its last commanded motion.
            me.push_planar(o, b.translation(), b.linvel());
        }
        let ball = scene.ball();
        me.push_planar(o, ball.translation(), ball.linvel());
        o.extend_from_slice(&[PONG_HALF_L, PONG_HALF_W, clock.left()]);
    }

    /// The opponent paddle's position and velocity.
    fn opponent_features(&self) -> Vec<usize> {
        (4..8).collect()
    }

    fn arena(&self) -> Value {
        json!({
            "type": "table", "half_length": PONG_HALF_L, "half_width": PONG_HALF_W,
        })
    }
}

impl Pong {
    /// Serves from the centre (Roboschool's `restart_from_center`) and restarts the rally.
    fn serve(&mut self, scene: &mut Scene, rng: &mut ChaCha8Rng, leftwards: bool) {
        let dir = if leftwards { -1.0 } else { 1.0 };
        let y = rng.random_range(-0.9f32..0.9);
        let vx = dir * rng.random_range(2.0f32..2.5);
        let vy = rng.random_range(-2.0f32..2.0);
        let mut v = Vector::new(vx, vy, 0.0);
        if let Some(speed) = self.ball_speed {
            v *= speed / v.length();
        }
        let h = scene.ball.expect("ball");
        let b = &mut scene.world.bodies[h];
        b.set_translation(Vector::new(0.0, y, PONG_BALL_RADIUS), true);
        b.set_linvel(v, true);
        self.rally = Rally {
            dir,
            clock: PONG_TIMEOUT,
        };
    }
}

/// Moves each paddle at its commanded velocity (the action, in its player's home frame),
/// kept to its zone.
fn move_paddles(scene: &mut Scene, actions: [&[f32]; 2]) {
    let dt = PONG_DT;
    for (p, a) in actions.iter().enumerate() {
        let h = scene.paddles[p];
        let sign = HomeFrame { player: p }.sign();
        let v = Vector::new(a[0], a[1], 0.0) * (PONG_PADDLE_SPEED * sign);
        let b = &mut scene.world.bodies[h];
        let cur = b.translation();
        let home = sign * -PONG_PADDLE_X;
        let next = Vector::new(
            (cur.x + v.x * dt).clamp(home - PONG_ZONE, home + PONG_ZONE),
            (cur.y + v.y * dt).clamp(-PONG_PADDLE_Y, PONG_PADDLE_Y),
            cur.z,
        );
        b.set_next_kinematic_translation(next);
    }
}

fn add_paddles(scene: &mut Scene) {
    let w = &mut scene.world;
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
        scene.paddles.push(h);
    }
}

/// Side walls, drawn as part of the table: their inner faces stop the ball's centre at
/// |y| = [`PONG_HALF_W`].
fn add_walls(scene: &mut Scene) {
    let w = &mut scene.world;
    let z = PONG_PADDLE[2];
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
}

/// The ball, at rest at the centre until the serve.
fn add_ball(scene: &mut Scene) {
    let w = &mut scene.world;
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
    scene.ball = Some(ball);
}
