//! Scripted tests of every rule, random play, determinism and stance stability.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::Value;

use super::bench::bench_random;
use super::kick_and_defend::{
    BALL_RADIUS, BALL_START_CLEARANCE, BALL_START_Z, KEEPER_DOWN, KICKER_DOWN,
};
use super::pong::{PONG_BALL_RADIUS, PONG_HALF_L, PONG_HALF_W, PONG_PADDLE_SPEED, PONG_TIMEOUT};
use super::sumo::{ANT_FALL_HEIGHT, HUMAN_FALL_HEIGHT};
use super::you_shall_not_pass::RUNNER_FALL_HEIGHT;
use super::*;
use crate::load_game;

fn zeros(game: &PhysicsGame) -> [Action; 2] {
    [0, 1].map(|p| Action::Box(vec![0.0; game.spec().players[p].action_space.size()]))
}

/// Steps with zero actions until the episode ends or `n` steps pass.
fn run_zero(game: &mut PhysicsGame, n: usize) -> Option<Step> {
    let a = zeros(game);
    for _ in 0..n {
        let s = game.step(&a).unwrap();
        if s.done {
            return Some(s);
        }
    }
    None
}

#[test]
fn physics_registry_loads_all_five_with_their_sizes() {
    for (name, obs, act) in [
        ("sumo-ants", 39, 8),
        ("sumo-humans", 55, 16),
        ("you-shall-not-pass", 53, 16),
        ("kick-and-defend", 60, 16),
        ("pong", 15, 2),
    ] {
        let mut g = load_game(name).unwrap();
        assert_eq!(g.spec().players[0].obs_size, obs, "{name}");
        assert_eq!(g.spec().players[1].action_space.size(), act, "{name}");
        let o = g.reset(0);
        assert_eq!(o[0].len(), obs);
        assert_eq!(o[1].len(), obs);
    }
    let g = load_game("sumo-ants(arena=4.5, max_steps=77)").unwrap();
    assert_eq!(g.spec().max_steps, 77);
    assert_eq!(g.spec().name, "sumo-ants(arena=4.5, max_steps=77)");
    for bad in [
        "sumo-ants(radius=3)",
        "pong(arena=2)",
        "sumo-humans(arena=-1)",
        "kick-and-defend(max_steps=0)",
        "you-shall-not-pass(finish=abc)",
    ] {
        assert!(
            matches!(load_game(bad), Err(GameError::BadDescription { .. })),
            "{bad}"
        );
    }
}

/// Sumo: brings player 0 close to player 1 (a standing body moved whole) and walks it into
/// player 1 until the agents touch (the episode must not end first).
fn touch(g: &mut PhysicsGame) {
    let ant = g.spec().players[0].action_space.size() == 8;
    let close = if ant { 1.7 } else { 0.65 };
    let (a, b) = (g.torso_position(0).unwrap(), g.torso_position(1).unwrap());
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let n = dx.hypot(dy);
    let (ux, uy) = (dx / n, dy / n);
    if n > close {
        g.shove(0, [ux * (n - close), uy * (n - close), 0.0], [0.0; 3]);
    }
    for _ in 0..100 {
        g.shove(0, [0.0; 3], [ux, uy, 0.0]);
        let s = g.step(&zeros(g)).unwrap();
        assert!(
            !s.done,
            "ended before the agents touched: {:?}",
            g.end_reason()
        );
        if g.agents_touched() {
            g.shove(0, [0.0; 3], [0.0; 3]);
            return;
        }
    }
    panic!("the agents never touched");
}

/// Sumo: moves player `p` radially until its torso is `margin` outside the ring.
fn shove_out(g: &mut PhysicsGame, p: usize, margin: f32) {
    let x = g.torso_position(p).unwrap();
    let h = x[0].hypot(x[1]);
    let k = (g.arena_radius().unwrap() + margin) / h - 1.0;
    g.shove(p, [x[0] * k, x[1] * k, 0.0], [0.0; 3]);
}

/// Moves player `p`'s whole body down until its torso centre is at height `z`.
fn lower_to(g: &mut PhysicsGame, p: usize, z: f32) {
    let x = g.torso_position(p).unwrap();
    g.shove(p, [0.0, 0.0, z - x[2]], [0.0; 3]);
}

#[test]
fn physics_sumo_leaving_the_ring_without_contact_is_a_draw() {
    for name in ["sumo-ants", "sumo-humans"] {
        for seed in 0..4 {
            let mut g = load_physics(name).unwrap();
            g.reset(seed);
            shove_out(&mut g, 0, 0.5);
            let s = g.step(&zeros(&g)).unwrap();
            assert!(s.done, "{name} {seed}");
            assert_eq!(s.outcome, Some(Outcome::Draw), "{name} {seed}");
            assert_eq!(g.end_reason(), Some(EndReason::NoContact), "{name} {seed}");
            assert_eq!(s.rewards, [0.0, 0.0]);
            assert!(!g.agents_touched());
        }
    }
}

#[test]
fn physics_sumo_leaving_the_ring_after_contact_loses() {
    for name in ["sumo-ants", "sumo-humans"] {
        for (seed, p) in [(1, 0), (2, 1)] {
            let mut g = load_physics(name).unwrap();
            g.reset(seed);
            touch(&mut g);
            shove_out(&mut g, p, 0.5);
            let s = g.step(&zeros(&g)).unwrap();
            let expect = if p == 0 {
                Outcome::Player2Wins
            } else {
                Outcome::Player1Wins
            };
            assert_eq!(s.outcome, Some(expect), "{name} {seed}");
            assert_eq!(s.rewards[p], -1.0);
            assert_eq!(s.rewards[1 - p], 1.0);
            assert_eq!(g.end_reason(), Some(EndReason::Rule));
            assert!(matches!(g.step(&zeros(&g)), Err(GameError::EpisodeOver)));
        }
        // Both out on the same step: a draw.
        let mut g = load_physics(name).unwrap();
        g.reset(3);
        touch(&mut g);
        shove_out(&mut g, 0, 0.5);
        shove_out(&mut g, 1, 0.5);
        let s = g.step(&zeros(&g)).unwrap();
        assert_eq!(s.outcome, Some(Outcome::Draw), "{name}");
        assert_eq!(g.end_reason(), Some(EndReason::Rule));
    }
}

#[test]
fn physics_sumo_ant_torso_below_the_fall_limit_loses() {
    // A torso lowered to 0.33 (above the 0.3 limit) is still standing...
    let mut g = load_physics("sumo-ants").unwrap();
    g.reset(4);
    touch(&mut g);
    lower_to(&mut g, 1, ANT_FALL_HEIGHT + 0.03);
    assert!(!g.step(&zeros(&g)).unwrap().done);
    // ...one lowered below it has fallen, and loses: the agents touched.
    lower_to(&mut g, 1, ANT_FALL_HEIGHT - 0.07);
    let s = g.step(&zeros(&g)).unwrap();
    assert_eq!(s.outcome, Some(Outcome::Player1Wins));
    assert_eq!(s.rewards, [1.0, -1.0]);
    assert_eq!(g.end_reason(), Some(EndReason::Rule));
    // Without contact the fall is a draw.
    g.reset(4);
    lower_to(&mut g, 1, ANT_FALL_HEIGHT - 0.07);
    let s = g.step(&zeros(&g)).unwrap();
    assert_eq!(s.outcome, Some(Outcome::Draw));
    assert_eq!(g.end_reason(), Some(EndReason::NoContact));
    // Fallen is judged before out: player 0 out of the ring and player 1 fallen on the same
    // step is player 1's loss.
    g.reset(5);
    touch(&mut g);
    shove_out(&mut g, 0, 0.5);
    lower_to(&mut g, 1, ANT_FALL_HEIGHT - 0.07);
    let s = g.step(&zeros(&g)).unwrap();
    assert_eq!(s.outcome, Some(Outcome::Player1Wins));
}

#[test]
fn physics_sumo_humanoid_that_falls_after_contact_loses() {
    let mut g = load_physics("sumo-humans(arena=3.5)").unwrap();
    g.reset(4);
    touch(&mut g);
    // Both moved whole to the centre, then a blow to player 2's chest, away from player 1:
    // it topples inside the ring.
    let (a, b) = (g.torso_position(0).unwrap(), g.torso_position(1).unwrap());
    let m = [-(a[0] + b[0]) / 2.0, -(a[1] + b[1]) / 2.0, 0.0];
    g.shove(0, m, [0.0; 3]);
    g.shove(1, m, [0.0; 3]);
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let n = dx.hypot(dy);
    g.push_torso(1, [3.0 * dx / n, 3.0 * dy / n, 0.0]);
    let s = run_zero(&mut g, 200).expect("the pushed humanoid falls");
    assert_eq!(s.outcome, Some(Outcome::Player1Wins));
    assert_eq!(s.rewards, [1.0, -1.0]);
    let p = g.torso_position(1).unwrap();
    assert!(p[0].hypot(p[1]) < 3.5, "fell inside the ring: {p:?}");
    assert!(p[2] <= HUMAN_FALL_HEIGHT, "{p:?}");
    assert!(g.torso_position(0).unwrap()[2] > HUMAN_FALL_HEIGHT);
}

#[test]
fn physics_sumo_arena_radius_is_drawn_per_episode_unless_given() {
    for (name, lo, hi, d) in [
        ("sumo-ants", 2.5f32, 4.5f32, 8),
        ("sumo-humans", 1.5, 3.5, 16),
    ] {
        let mut g = load_physics(name).unwrap();
        assert_eq!(g.arena_radius(), None);
        let gap = 0.3 + lo / 2.0;
        let mut radii = Vec::new();
        for seed in 0..40 {
            let obs = g.reset(seed);
            let r = g.arena_radius().unwrap();
            assert!((lo..=hi).contains(&r), "{name} {seed}: {r}");
            // The observation and the render carry it.
            assert_eq!(obs[0][13 + 2 * d + 6], r);
            assert_eq!(obs[1][13 + 2 * d + 6], r);
            assert_eq!(g.render_state().unwrap()["arena"]["radius"], r as f64);
            // Starts as SumoEnv._reset_agents draws them, inside the ring.
            let (a, b) = (g.torso_position(0).unwrap(), g.torso_position(1).unwrap());
            assert!(
                a[0] <= -0.3 && a[0] >= -(r - gap).max(0.3) - 1e-4,
                "{name} {a:?}"
            );
            assert!(
                b[0] >= 0.3 && b[0] <= (r - gap).max(0.3) + 1e-4,
                "{name} {b:?}"
            );
            assert!(a[0].hypot(a[1]) < r && b[0].hypot(b[1]) < r);
            radii.push(r);
        }
        let (min, max) = radii
            .iter()
            .fold((f32::MAX, f32::MIN), |(a, b), &r| (a.min(r), b.max(r)));
        assert!(max - min > (hi - lo) / 2.0, "{name}: {min}..{max}");
        // The same seed draws the same radius.
        g.reset(7);
        let r7 = g.arena_radius();
        g.reset(7);
        assert_eq!(g.arena_radius(), r7);
        // Given, it is fixed.
        let mut g = load_physics(&format!("{name}(arena=2.0)")).unwrap();
        for seed in 0..10 {
            let obs = g.reset(seed);
            assert_eq!(g.arena_radius(), Some(2.0));
            assert_eq!(obs[0][13 + 2 * d + 6], 2.0);
        }
    }
}

#[test]
fn physics_runner_crossing_the_line_wins_and_blocker_wins_otherwise() {
    let mut g = load_physics("you-shall-not-pass(max_steps=40)").unwrap();
    g.reset(5);
    g.shove(0, [5.5, 3.0, 0.0], [0.0; 3]); // around the blocker, over the line at x = 4
    let s = run_zero(&mut g, 3).expect("crossing ends the episode");
    assert_eq!(s.outcome, Some(Outcome::Player1Wins));
    assert_eq!(s.rewards, [1.0, -1.0]);
    assert!(g.center_of_mass(0).unwrap()[0] > 4.0);

    // Short of the line by its centre of mass: the game goes on.
    g.reset(5);
    let com = g.center_of_mass(0).unwrap();
    g.shove(0, [3.9 - com[0], 3.0, 0.0], [0.0; 3]);
    assert!(!g.step(&zeros(&g)).unwrap().done);

    g.reset(5);
    let s = run_zero(&mut g, 40).expect("limit");
    assert_eq!(s.outcome, Some(Outcome::Player2Wins));
    assert_eq!(g.end_reason(), Some(EndReason::Limit));
    assert_eq!(g.steps(), 40);
}

#[test]
fn physics_runner_who_falls_loses_at_once() {
    let mut g = load_physics("you-shall-not-pass").unwrap();
    g.reset(6);
    g.push_torso(0, [-3.0, 0.0, 0.0]);
    let s = run_zero(&mut g, 200).expect("the runner falls");
    assert_eq!(s.outcome, Some(Outcome::Player2Wins));
    assert_eq!(g.end_reason(), Some(EndReason::Rule));
    assert!(g.steps() < 200);
    assert!(g.torso_position(0).unwrap()[2] <= RUNNER_FALL_HEIGHT);
}

#[test]
fn physics_goal_is_the_ball_past_the_line_within_three_metres_at_any_height() {
    let mut g = load_physics("kick-and-defend").unwrap();
    for (y, z, expect) in [
        (2.9f32, BALL_RADIUS, Outcome::Player1Wins),
        (-2.9, BALL_RADIUS, Outcome::Player1Wins),
        (3.1, BALL_RADIUS, Outcome::Player2Wins),
        (-3.1, BALL_RADIUS, Outcome::Player2Wins),
        // Far above the old 1.5 m bar: still a goal.
        (0.5, 2.5, Outcome::Player1Wins),
    ] {
        g.reset(6);
        g.place_ball([4.05, y, z], [0.0; 3]);
        let s = g.step(&zeros(&g)).unwrap();
        assert_eq!(s.outcome, Some(expect), "y {y} z {z}");
        assert_eq!(g.end_reason(), Some(EndReason::Rule));
        assert_eq!(s.rewards[0], expect.score(0) as f32);
    }
    // Rolled in from the field.
    g.reset(6);
    g.place_ball([3.3, 2.7, BALL_RADIUS], [6.0, 0.0, 0.0]);
    let s = run_zero(&mut g, 20).expect("goal");
    assert_eq!(s.outcome, Some(Outcome::Player1Wins));
    // Nobody kicks: the keeper wins at the limit.
    let mut g = load_physics("kick-and-defend(max_steps=10)").unwrap();
    g.reset(6);
    assert_eq!(
        run_zero(&mut g, 10).unwrap().outcome,
        Some(Outcome::Player2Wins)
    );
    assert_eq!(g.end_reason(), Some(EndReason::Limit));
}

#[test]
fn physics_ball_coming_back_is_the_keepers() {
    let mut g = load_physics("kick-and-defend").unwrap();
    for (v, returned) in [
        ([-2.0f32, 0.0, 0.0], true),
        ([-0.3, 1.5, 0.0], true), // the speed counts, not vx alone
        ([-0.6, 0.0, 0.0], false),
        ([2.0, 0.0, 0.0], false),
    ] {
        g.reset(7);
        let b = g.ball_position().unwrap();
        g.place_ball([b[0], b[1], BALL_RADIUS], v);
        let s = g.step(&zeros(&g)).unwrap();
        if returned {
            assert_eq!(s.outcome, Some(Outcome::Player2Wins), "{v:?}");
            assert_eq!(s.rewards, [-1.0, 1.0]);
            assert_eq!(g.end_reason(), Some(EndReason::BallReturned));
        } else {
            assert!(!s.done, "{v:?}: {:?}", g.end_reason());
        }
    }
}

#[test]
fn physics_keeper_far_from_its_line_loses() {
    let mut g = load_physics("kick-and-defend").unwrap();
    for (x, foul) in [(6.4f32, false), (6.6, true), (1.45, true)] {
        g.reset(8);
        let k = g.torso_position(1).unwrap();
        g.shove(1, [x - k[0], 0.0, 0.0], [0.0; 3]);
        let s = g.step(&zeros(&g)).unwrap();
        if foul {
            assert_eq!(s.outcome, Some(Outcome::Player1Wins), "x {x}");
            assert_eq!(s.rewards, [1.0, -1.0]);
            assert_eq!(g.end_reason(), Some(EndReason::KeeperLeftGoal));
        } else {
            assert!(!s.done, "x {x}: {:?}", g.end_reason());
        }
    }
    // At the limit the keeper's win comes before its foul.
    let mut g = load_physics("kick-and-defend(max_steps=1)").unwrap();
    g.reset(8);
    let k = g.torso_position(1).unwrap();
    g.shove(1, [7.0 - k[0], 0.0, 0.0], [0.0; 3]);
    assert_eq!(
        g.step(&zeros(&g)).unwrap().outcome,
        Some(Outcome::Player2Wins)
    );
    assert_eq!(g.end_reason(), Some(EndReason::Limit));
}

#[test]
fn physics_both_players_down_is_the_keepers() {
    let mut g = load_physics("kick-and-defend").unwrap();
    g.reset(9);
    g.push_torso(0, [0.0, -3.0, 0.0]);
    g.push_torso(1, [3.0, 0.0, 0.0]);
    let s = run_zero(&mut g, 200).expect("both fall");
    assert_eq!(s.outcome, Some(Outcome::Player2Wins));
    assert_eq!(g.end_reason(), Some(EndReason::Rule));
    assert!(g.torso_position(0).unwrap()[2] < KICKER_DOWN);
    assert!(g.torso_position(1).unwrap()[2] <= KEEPER_DOWN);
}

#[test]
fn physics_kick_and_defend_starts_as_the_reference_draws_them() {
    for goal in [4.0f32, 6.0] {
        let mut g = load_physics(&format!("kick-and-defend(goal={goal})")).unwrap();
        let mut balls = Vec::new();
        for seed in 0..40 {
            g.reset(seed);
            let (k, q, b) = (
                g.torso_position(0).unwrap(),
                g.torso_position(1).unwrap(),
                g.ball_position().unwrap(),
            );
            assert!(
                (goal - 7.5..=goal - 4.5).contains(&k[0]) && k[1].abs() <= 2.0,
                "{k:?}"
            );
            assert!(
                (goal - 2.4..=goal - 0.5).contains(&q[0]) && q[1].abs() <= 2.0,
                "{q:?}"
            );
            assert!(
                (goal - 6.0..=goal - 3.0).contains(&b[0]) && b[1].abs() <= 4.0,
                "{b:?}"
            );
            assert_eq!(b[2], BALL_START_Z);
            for a in [k, q] {
                assert!((a[0] - b[0]).hypot(a[1] - b[1]) >= BALL_START_CLEARANCE + BALL_RADIUS);
            }
            balls.push(b);
        }
        let spread = |i: usize| {
            let v = balls.iter().map(|b| b[i]);
            v.clone().fold(f32::MIN, f32::max) - v.fold(f32::MAX, f32::min)
        };
        assert!(spread(0) > 2.0 && spread(1) > 5.0, "{balls:?}");
    }
}

/// Pong: the serve's direction (+1 towards player 2) after a reset.
fn serve_dir(g: &PhysicsGame) -> f32 {
    g.ball_velocity().unwrap()[0].signum()
}

#[test]
fn physics_pong_serves_as_roboschool() {
    let mut g = load_physics("pong").unwrap();
    let mut dirs = [0; 2];
    for seed in 0..60 {
        let obs = g.reset(seed);
        let (b, v) = (g.ball_position().unwrap(), g.ball_velocity().unwrap());
        assert_eq!(b[0], 0.0);
        assert!(b[1].abs() <= 0.9, "{b:?}");
        assert!(
            (2.0..=2.5).contains(&v[0].abs()) && v[1].abs() <= 2.0,
            "{v:?}"
        );
        dirs[(v[0] > 0.0) as usize] += 1;
        assert_eq!(g.torso_position(0).unwrap()[..2], [-1.3, 0.0]);
        assert_eq!(g.torso_position(1).unwrap()[..2], [1.3, 0.0]);
        assert_eq!(obs[0][12..14], [PONG_HALF_L, PONG_HALF_W]);
    }
    assert!(dirs[0] > 15 && dirs[1] > 15, "{dirs:?}");
    let mut g = load_physics("pong(ball_speed=1.0)").unwrap();
    for seed in 0..10 {
        g.reset(seed);
        let v = g.ball_velocity().unwrap();
        assert!((v[0].hypot(v[1]) - 1.0).abs() < 1e-5, "{v:?}");
    }
}

#[test]
fn physics_pong_the_side_that_misses_loses() {
    let mut g = load_physics("pong").unwrap();
    for seed in 0..6 {
        // Served past the receiver, never returned: Roboschool takes the receiver's point
        // (and gives the server none), so the receiver is behind: it loses.
        g.reset(seed);
        let d = serve_dir(&g);
        let receiver = if d > 0.0 { 1 } else { 0 };
        g.place_ball([0.6 * d, 0.6, PONG_BALL_RADIUS], [3.0 * d, 0.0, 0.0]);
        let s = run_zero(&mut g, 100).expect("ball passes");
        assert_eq!(s.rewards[receiver], -1.0, "seed {seed}");
        assert_eq!(s.rewards[1 - receiver], 1.0, "seed {seed}");
        assert_eq!(g.end_reason(), Some(EndReason::Rule));
        assert!(g.ball_position().unwrap()[0] * d > PONG_HALF_L);

        // Returned by the receiver, then missed by the server: the server loses.
        g.reset(seed);
        g.place_ball([0.6 * d, 0.0, PONG_BALL_RADIUS], [2.0 * d, 0.0, 0.0]);
        let server = if d > 0.0 { 0 } else { 1 };
        let mut moved = false;
        let mut last = None;
        for _ in 0..200 {
            let s = g.step(&zeros(&g)).unwrap();
            if !moved && g.ball_velocity().unwrap()[0] * d < 0.0 {
                // The return: the server's paddle steps aside.
                g.shove(server, [0.0, 0.8, 0.0], [0.0; 3]);
                moved = true;
            }
            if s.done {
                last = Some(s);
                break;
            }
        }
        let s = last.expect("the point ends");
        assert!(moved, "the receiver returned the ball");
        assert_eq!(g.end_reason(), Some(EndReason::Rule), "seed {seed}");
        assert_eq!(s.rewards[server], -1.0, "seed {seed}");
        assert_eq!(s.rewards[1 - server], 1.0);
    }
}

#[test]
fn physics_pong_rally_clock_serves_again() {
    let mut g = load_physics("pong").unwrap();
    g.reset(3);
    let d = serve_dir(&g);
    // Crawling along the serve's direction: no return for 150 steps.
    g.place_ball([0.0, 0.5, PONG_BALL_RADIUS], [0.05 * d, 0.0, 0.0]);
    for t in 1..=PONG_TIMEOUT {
        let s = g.step(&zeros(&g)).unwrap();
        assert!(!s.done);
        let b = g.ball_position().unwrap();
        if t < PONG_TIMEOUT {
            assert!(b[0] * d > 0.0, "step {t}: {b:?}");
        } else {
            // Served again from the centre, the way it was going.
            let v = g.ball_velocity().unwrap();
            assert_eq!(b[0], 0.0, "{b:?}");
            assert!(v[0] * d >= 2.0 && v[0] * d <= 2.5, "{v:?}");
        }
    }
    // The new serve passes the receiver unreturned: the receiver's point.
    let s = run_zero(&mut g, 200).unwrap();
    assert!(
        matches!(
            (s.outcome, g.end_reason()),
            (
                Some(Outcome::Player1Wins | Outcome::Player2Wins),
                Some(EndReason::Rule)
            )
        ),
        "{:?}",
        s.outcome
    );
}

#[test]
fn physics_pong_paddles_keep_to_their_zones_and_the_sides_reflect() {
    let mut g = load_physics("pong").unwrap();
    g.reset(2);
    let d = serve_dir(&g);
    g.place_ball([0.0, 0.0, PONG_BALL_RADIUS], [0.01 * d, 0.0, 0.0]);
    let push = |g: &mut PhysicsGame, a: [f32; 2], b: [f32; 2]| {
        for _ in 0..60 {
            assert!(
                !g.step(&[Action::Box(a.to_vec()), Action::Box(b.to_vec())])
                    .unwrap()
                    .done
            );
        }
    };
    let at = |g: &PhysicsGame, p: usize, x: f32, y: f32| {
        let q = g.torso_position(p).unwrap();
        assert!(
            (q[0] - x).abs() < 1e-5 && (q[1] - y).abs() < 1e-5,
            "{p}: {q:?}"
        );
    };
    // Player 2 acts in its home frame: its −x is the world's +x, its +y the world's −y.
    push(&mut g, [-1.0, 1.0], [-1.0, 1.0]);
    at(&g, 0, -1.6, 1.1);
    at(&g, 1, 1.6, -1.1);
    push(&mut g, [1.0, -1.0], [1.0, -1.0]);
    at(&g, 0, -1.0, -1.1);
    at(&g, 1, 1.0, 1.1);
    // At 3 m/s: 0.6 m of zone in 0.2 s.
    let x0 = g.torso_position(0).unwrap()[0];
    g.step(&[Action::Box(vec![-1.0, 0.0]), Action::Box(vec![0.0, 0.0])])
        .unwrap();
    let dx = x0 - g.torso_position(0).unwrap()[0];
    assert!((dx - PONG_PADDLE_SPEED * PONG_DT).abs() < 1e-5, "{dx}");

    // The ball's centre turns back at |y| = 1.
    g.reset(2);
    g.place_ball([0.0, 0.8, PONG_BALL_RADIUS], [0.3 * d, 2.0, 0.0]);
    let mut top = 0.0f32;
    for _ in 0..30 {
        g.step(&zeros(&g)).unwrap();
        top = top.max(g.ball_position().unwrap()[1]);
    }
    assert!(
        top <= PONG_HALF_W + 1e-3 && top > PONG_HALF_W - 0.05,
        "{top}"
    );
    assert!(g.ball_velocity().unwrap()[1] < 0.0);
}

#[test]
fn physics_random_play_1000_episodes_no_panic_no_nan() {
    let games = [
        "sumo-ants(max_steps=40)",
        "sumo-humans(max_steps=25)",
        "you-shall-not-pass(max_steps=25)",
        "kick-and-defend(max_steps=25)",
        "pong(max_steps=120)",
    ];
    let mut rng = ChaCha8Rng::seed_from_u64(99);
    let mut outcomes = std::collections::BTreeMap::new();
    for ep in 0..1000u64 {
        let desc = games[(ep % 5) as usize];
        let mut g = load_physics(desc).unwrap();
        let dims = [0, 1].map(|p| g.spec().players[p].action_space.size());
        let obs = g.reset(ep);
        assert!(obs.iter().flatten().all(|x| x.is_finite()));
        loop {
            // Mostly in the box, sometimes far outside it (clipped).
            let scale = if rng.random_bool(0.1) { 1e6 } else { 1.0 };
            let a = dims.map(|d| {
                Action::Box(
                    (0..d)
                        .map(|_| scale * rng.random_range(-1.0f32..1.0))
                        .collect(),
                )
            });
            let s = g.step(&a).unwrap();
            assert!(s.obs.iter().flatten().all(|x| x.is_finite()), "{desc}");
            assert_eq!(s.rewards[1], -s.rewards[0]);
            if s.done {
                assert_ne!(g.end_reason(), Some(EndReason::Unstable), "{desc} ep {ep}");
                let r = g.render_state().unwrap();
                for b in r["bodies"].as_array().unwrap() {
                    for x in b["pos"].as_array().unwrap() {
                        assert!(x.as_f64().unwrap().abs() < WORLD_HALF as f64, "{desc}");
                    }
                }
                *outcomes
                    .entry((desc, format!("{:?}", s.outcome)))
                    .or_insert(0) += 1;
                break;
            }
        }
    }
    eprintln!("{outcomes:?}");
}

#[test]
fn physics_refuses_nan_and_clips_extremes() {
    let mut g = load_physics("sumo-ants").unwrap();
    assert!(matches!(g.step(&zeros(&g)), Err(GameError::NotReset)));
    g.reset(1);
    let before = g.render_state();
    let mut bad = vec![0.0; 8];
    bad[3] = f32::NAN;
    let err = g.step(&[Action::Box(bad), Action::Box(vec![0.0; 8])]);
    assert!(matches!(
        err,
        Err(GameError::InvalidAction { player: 0, .. })
    ));
    let err = g.step(&[Action::Box(vec![0.0; 8]), Action::Box(vec![0.0; 7])]);
    assert!(matches!(
        err,
        Err(GameError::InvalidAction { player: 1, .. })
    ));
    assert_eq!(
        g.render_state(),
        before,
        "refused actions leave the state unchanged"
    );
    let inf = Action::Box(vec![
        f32::INFINITY,
        f32::NEG_INFINITY,
        1e30,
        -1e30,
        5.0,
        -5.0,
        1e9,
        0.0,
    ]);
    for _ in 0..100 {
        let s = g.step(&[inf.clone(), inf.clone()]).unwrap();
        assert!(s.obs.iter().flatten().all(|x| x.is_finite()));
        if s.done {
            break;
        }
    }
}

fn bits(v: &[Vec<f32>; 2]) -> Vec<u32> {
    v.iter().flatten().map(|x| x.to_bits()).collect()
}

/// Plays `n` random steps (seeded) and returns every observation's bits and the final render.
fn trace(g: &mut dyn Game, seed: u64, n: usize) -> (Vec<u32>, Option<Value>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let dims = [0, 1].map(|p| g.spec().players[p].action_space.size());
    let mut out = bits(&g.reset(seed));
    for _ in 0..n {
        let a = dims.map(|d| Action::Box((0..d).map(|_| rng.random_range(-1.0f32..1.0)).collect()));
        let s = g.step(&a).unwrap();
        out.extend(bits(&s.obs));
        out.extend(s.rewards.map(f32::to_bits));
        if s.done {
            break;
        }
    }
    (out, g.render_state())
}

#[test]
fn physics_episodes_are_bitwise_deterministic() {
    for name in [
        "sumo-ants",
        "sumo-humans",
        "you-shall-not-pass",
        "kick-and-defend",
        "pong",
    ] {
        let mut a = load_game(name).unwrap();
        let mut b = load_game(name).unwrap();
        let ta = trace(a.as_mut(), 11, 120);
        let tb = trace(b.as_mut(), 11, 120);
        assert_eq!(ta, tb, "{name}");
        // A different seed gives a different episode.
        assert_ne!(trace(b.as_mut(), 12, 120).0, ta.0, "{name}");
    }
}

#[test]
fn physics_clone_continues_bit_for_bit() {
    let mut g = load_physics("sumo-humans").unwrap();
    g.reset(2);
    run_zero(&mut g, 10);
    let mut c = g.boxed_clone();
    let a = [Action::Box(vec![0.2; 16]), Action::Box(vec![-0.2; 16])];
    for _ in 0..30 {
        let s1 = g.step(&a).unwrap();
        let s2 = c.step(&a).unwrap();
        assert_eq!(bits(&s1.obs), bits(&s2.obs));
        assert_eq!(s1.outcome, s2.outcome);
        if s1.done {
            break;
        }
    }
}

#[test]
fn physics_zero_action_stance_is_stable() {
    // 10 simulated seconds of zero action: every agent stays up, nobody loses by a rule.
    for (name, min_z) in [
        ("sumo-ants(max_steps=400)", 0.35),
        ("sumo-humans(max_steps=400)", 1.1),
        ("you-shall-not-pass(max_steps=400)", 1.1),
        ("kick-and-defend(max_steps=400)", 1.1),
    ] {
        let mut g = load_physics(name).unwrap();
        g.reset(8);
        let a = zeros(&g);
        loop {
            let s = g.step(&a).unwrap();
            for p in 0..2 {
                let z = g.torso_position(p).unwrap()[2];
                assert!(
                    z > min_z,
                    "{name}: player {p} sank to {z} at step {}",
                    g.steps()
                );
            }
            if s.done {
                assert_eq!(g.end_reason(), Some(EndReason::Limit), "{name}");
                // Standing apart, the agents never touched.
                assert!(!g.agents_touched(), "{name}");
                break;
            }
        }
    }
}

#[test]
fn physics_shaping_is_zero_sum_and_off_by_default() {
    let mut g = load_physics("you-shall-not-pass(shaping=1.0)").unwrap();
    g.reset(1);
    g.shove(0, [0.5, 0.0, 0.0], [0.0; 3]);
    let s = g.step(&zeros(&g)).unwrap();
    assert!(s.rewards[0] > 0.3, "{:?}", s.rewards);
    assert_eq!(s.rewards[1], -s.rewards[0]);
    let mut g = load_physics("you-shall-not-pass").unwrap();
    g.reset(1);
    g.shove(0, [0.5, 0.0, 0.0], [0.0; 3]);
    assert_eq!(g.step(&zeros(&g)).unwrap().rewards, [0.0, 0.0]);
    // Trainers anneal it by default.
    assert!(g.shaped_by_default());
}

#[test]
fn physics_render_state_has_the_replay_shape() {
    for name in ["sumo-ants", "kick-and-defend", "pong"] {
        let mut g = load_game(name).unwrap();
        assert!(g.render_state().is_none());
        g.reset(0);
        let r = g.render_state().unwrap();
        assert_eq!(r["kind"], "bodies");
        assert!(r["t"].is_number());
        assert!(r["arena"].is_object());
        let bodies = r["bodies"].as_array().unwrap();
        assert!(bodies.len() >= 3);
        for b in bodies {
            assert!(["capsule", "ball", "box", "cylinder"].contains(&b["shape"].as_str().unwrap()));
            assert_eq!(b["pos"].as_array().unwrap().len(), 3);
            assert_eq!(b["rot"].as_array().unwrap().len(), 4);
            assert!(b["player"].is_null() || b["player"].is_u64());
        }
    }
}

/// Not a timed assertion: prints the speeds (`cargo test --release -p patrol-games
/// physics_speed -- --ignored --nocapture`).
#[test]
#[ignore]
fn physics_speed_report() {
    for name in [
        "sumo-ants",
        "sumo-humans",
        "you-shall-not-pass",
        "kick-and-defend",
        "pong",
    ] {
        let r = bench_random(name, 5000, 1).unwrap();
        eprintln!(
            "{name}: {:.0} steps/s, {:.1} sim s/s ({:.2}x the 94 sim s/s goal)",
            r.steps_per_sec,
            r.sim_seconds_per_sec,
            r.sim_seconds_per_sec / 94.0
        );
    }
}

/// FNV-1a over `bytes`, continuing from `h`: a stable digest for [`episodes_digest`].
fn fnv(mut h: u64, bytes: &[u8]) -> u64 {
    for &b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

/// A digest of seeded random-action episodes of `desc`: every observation, reward, `done`,
/// outcome and end reason, the opponent features, the render at the start, the middle and the
/// end, and a clone taken mid-episode played on to the end. Seed 3 plays zero actions (to the
/// limit, in the agent games).
fn episodes_digest(desc: &str, seeds: std::ops::Range<u64>) -> u64 {
    let mut h = 0xcbf2_9ce4_8422_2325;
    let mut g = load_physics(desc).unwrap();
    let dims = [0, 1].map(|p| g.spec().players[p].action_space.size());
    for p in 0..2 {
        h = fnv(h, format!("{:?}", g.opponent_features(p)).as_bytes());
    }
    for seed in seeds {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xabcd);
        let obs = g.reset(seed);
        h = fnv(h, format!("{:?}", bits(&obs)).as_bytes());
        h = fnv(h, format!("{:?}", g.render_state()).as_bytes());
        let mut clone: Option<Box<dyn Game>> = None;
        let mut actions = Vec::new();
        loop {
            // Mostly in the box, sometimes far outside it (clipped).
            let scale = match (seed, rng.random_bool(0.05)) {
                (3, _) => 0.0,
                (_, true) => 1e3,
                _ => 1.0,
            };
            let a = dims.map(|d| {
                Action::Box(
                    (0..d)
                        .map(|_| scale * rng.random_range(-1.0f32..1.0))
                        .collect(),
                )
            });
            let s = g.step(&a).unwrap();
            h = fnv(h, format!("{:?}", bits(&s.obs)).as_bytes());
            h = fnv(h, format!("{:?}", s.rewards.map(f32::to_bits)).as_bytes());
            h = fnv(h, format!("{:?} {:?}", s.done, s.outcome).as_bytes());
            if clone.is_some() {
                actions.push(a);
            }
            if g.steps() == 20 {
                clone = Some(g.boxed_clone());
                h = fnv(h, format!("{:?}", g.render_state()).as_bytes());
            }
            if s.done {
                h = fnv(
                    h,
                    format!("{:?} {:?}", g.end_reason(), g.render_state()).as_bytes(),
                );
                break;
            }
        }
        if let Some(mut c) = clone {
            for a in &actions {
                let s = c.step(a).unwrap();
                h = fnv(h, format!("{:?}", bits(&s.obs)).as_bytes());
                h = fnv(h, format!("{:?}", s.rewards.map(f32::to_bits)).as_bytes());
            }
            h = fnv(h, format!("{:?}", c.render_state()).as_bytes());
        }
    }
    h
}

/// Guards the split of the physics games into one rules type each: every game plays the same
/// episodes, bit for bit, as before it (the digests were recorded before the split). The agent
/// games' digests were recorded again when player 2's home frame stopped negating the torso
/// quaternion (`HomeFrame::rotation`): only player 2's observations changed.
#[test]
fn physics_refactor_keeps_episodes() {
    let want: [(&str, u64); 10] = [
        ("sumo-ants", 0x74cbf240cfda8c25),
        (
            "sumo-ants(arena=2.0, shaping=0.5, max_steps=300)",
            0x0805a868396c49fb,
        ),
        ("sumo-humans", 0x8eb8ce59dc32b972),
        ("sumo-humans(arena=1.6, shaping=0.5)", 0x1fad9af8616c8bff),
        ("you-shall-not-pass", 0xdaf07af0ce21bb10),
        (
            "you-shall-not-pass(finish=2.0, shaping=0.5, max_steps=300)",
            0x1703be9edf9904d7,
        ),
        ("kick-and-defend", 0xb31075e26afc81c2),
        (
            "kick-and-defend(goal=6.0, goal_width=4.0, shaping=0.5)",
            0xaf1f55ddb4c990df,
        ),
        ("pong", 0x0baa55db45bc2b2d),
        (
            "pong(ball_speed=3.0, shaping=0.5, max_steps=400)",
            0xd5b10c6649a43e53,
        ),
    ];
    for (desc, digest) in want {
        let got = episodes_digest(desc, 0..4);
        assert_eq!(got, digest, "{desc}: {got:#x}");
    }
}

#[test]
fn physics_an_ant_cannot_fall_by_bending_its_own_knees() {
    // gym-compete's ant (ant_body.xml) bends its ankles within 30-70° below the horizontal:
    // at either end its torso stays above the fall limit, so only the opponent can fell
    // it. Ours likewise: every knee held at either end of its range (hips still), in the
    // open ring, for 4 s of the episode.
    for knee in [-1.0f32, 1.0] {
        let mut g = load_physics("sumo-ants(arena=20.0)").unwrap();
        g.reset(3);
        let a: Vec<f32> = (0..bodies::ANT_ACTUATORS)
            .map(|i| if i % 2 == 1 { knee } else { 0.0 })
            .collect();
        let mut lowest = f32::INFINITY;
        for _ in 0..160 {
            let s = g
                .step(&[Action::Box(a.clone()), Action::Box(a.clone())])
                .unwrap();
            lowest = lowest.min(g.torso_position(0).unwrap()[2]);
            lowest = lowest.min(g.torso_position(1).unwrap()[2]);
            if s.done {
                break;
            }
        }
        assert!(
            lowest > ANT_FALL_HEIGHT,
            "knees at {knee}: torso down to {lowest}"
        );
    }
}

#[test]
fn physics_sumo_shaping_pays_the_push_and_the_ring_end() {
    let radial = |g: &PhysicsGame, p: usize| {
        let x = g.torso_position(p).unwrap();
        x[0].hypot(x[1])
    };
    // Player 1 walked at player 2 for 20 steps: besides the ring position it is paid how far
    // the pair moved along the line towards player 2, and player 2 pays it.
    let mut g = load_physics("sumo-ants(shaping=1.0)").unwrap();
    g.reset(2);
    let (a, b) = (g.torso_position(0).unwrap(), g.torso_position(1).unwrap());
    let n = (b[0] - a[0]).hypot(b[1] - a[1]);
    let u = [(b[0] - a[0]) / n, (b[1] - a[1]) / n];
    let ring0 = radial(&g, 1) - radial(&g, 0);
    let (mut r1, mut r2) = (0.0, 0.0);
    for _ in 0..20 {
        g.shove(0, [0.0; 3], [u[0], u[1], 0.0]);
        let s = g.step(&zeros(&g)).unwrap();
        assert!(!s.done);
        r1 += s.rewards[0];
        r2 += s.rewards[1];
    }
    assert_eq!(r1, -r2);
    let (a1, b1) = (g.torso_position(0).unwrap(), g.torso_position(1).unwrap());
    let along = (a1[0] - a[0] + b1[0] - b[0]) * u[0] + (a1[1] - a[1] + b1[1] - b[1]) * u[1];
    let push = r1 - (radial(&g, 1) - radial(&g, 0) - ring0);
    assert!(along > 0.3, "moved {along}");
    assert!((push - along).abs() < 0.05, "push {push}, moved {along}");
    // Player 2 leaving the ring untouched is a draw, but the shaping charges it the ring end.
    let mut g = load_physics("sumo-ants(shaping=1.0)").unwrap();
    g.reset(2);
    let ring0 = radial(&g, 1) - radial(&g, 0);
    shove_out(&mut g, 1, 0.5);
    let s = g.step(&zeros(&g)).unwrap();
    assert_eq!(s.outcome, Some(Outcome::Draw));
    assert_eq!(g.end_reason(), Some(EndReason::NoContact));
    let ring = radial(&g, 1) - radial(&g, 0) - ring0;
    assert!(
        (s.rewards[0] - (ring + 1.0)).abs() < 0.05,
        "{:?} ring {ring}",
        s.rewards
    );
    assert_eq!(s.rewards[1], -s.rewards[0]);
    // Off by default: the sparse draw.
    let mut g = load_physics("sumo-ants").unwrap();
    g.reset(2);
    shove_out(&mut g, 1, 0.5);
    assert_eq!(g.step(&zeros(&g)).unwrap().rewards, [0.0, 0.0]);
}

/// Each actuated axis's angle from its stance, both players (ant: hip₀, knee₀, hip₁, …).
fn joint_angles(g: &PhysicsGame) -> Vec<Vec<f32>> {
    let s = g.scene.as_ref().expect("reset");
    s.agents
        .iter()
        .map(|a| {
            let mut out = Vec::new();
            a.joint_angles(&s.world, &mut out);
            out
        })
        .collect()
}

#[test]
fn physics_torque_driven_ants_go_limp_under_a_zero_action_and_stop_at_their_limits() {
    // Servos (the default) hold the stance under a zero action: the hips stay at 0 and the
    // knees sag a little under the weight.
    let mut g = load_physics("sumo-ants(arena=20.0)").unwrap();
    g.reset(3);
    assert!(run_zero(&mut g, 80).is_none());
    for a in joint_angles(&g) {
        let (hips, knees) = (a.iter().step_by(2), a.iter().skip(1).step_by(2));
        assert!(
            hips.clone().all(|x| x.abs() < 0.02),
            "servo hips moved: {a:?}"
        );
        assert!(
            knees.clone().all(|x| x.abs() < 0.13),
            "servo knees sagged: {a:?}"
        );
    }
    // Torque motors (gym-compete's `<motor gear>`): a zero action applies no torque. The
    // yaw hips are limp, so the torso turns freely on its legs until every hip rests on a
    // limit; the knees, held by the feet's friction, keep it standing.
    let mut g = load_physics("sumo-ants(arena=20.0, torque=300)").unwrap();
    g.reset(3);
    assert!(run_zero(&mut g, 80).is_none(), "a limp ant must not fall");
    for a in joint_angles(&g) {
        for (i, x) in a.iter().enumerate() {
            let range = if i % 2 == 0 { 0.5 } else { 0.2 };
            assert!(x.abs() < range + 0.03, "a joint past its limit: {a:?}");
        }
        let hip = a.iter().step_by(2).fold(0.0f32, |m, x| m.max(x.abs()));
        assert!(hip > 0.3, "limp hips should drift to a limit: {a:?}");
    }
    assert!(g.torso_position(0).unwrap()[2] > ANT_FALL_HEIGHT);
    // Full torque drives a joint to its limit and no further.
    let mut g = load_physics("sumo-ants(arena=20.0, torque=300)").unwrap();
    g.reset(3);
    let hips: Vec<f32> = (0..bodies::ANT_ACTUATORS)
        .map(|i| if i % 2 == 0 { 1.0 } else { 0.0 })
        .collect();
    for _ in 0..40 {
        g.step(&[Action::Box(hips.clone()), Action::Box(vec![0.0; 8])])
            .unwrap();
    }
    let a = &joint_angles(&g)[0];
    for hip in a.iter().step_by(2) {
        assert!(
            *hip > 0.45 && *hip < 0.55,
            "full torque holds a hip at its +0.5 limit: {a:?}"
        );
    }
    for bad in ["sumo-ants(torque=0)", "sumo-humans(torque=abc)"] {
        assert!(
            matches!(load_game(bad), Err(GameError::BadDescription { .. })),
            "{bad}"
        );
    }
}

#[test]
fn physics_a_steady_push_slides_a_zero_action_ant_across_the_ring() {
    // Winning Sumo-Ants by pushing is physically open: a zero-action (servo-held) ant slides
    // under a steady horizontal push at its torso well below its weight (60 kg, 589 N), and
    // stays on its feet.
    for (force, at_least) in [(200.0, 0.6), (400.0, 1.3)] {
        let mut g = load_physics("sumo-ants(arena=20.0)").unwrap();
        g.reset(3);
        assert!(run_zero(&mut g, 40).is_none());
        let x0 = g.torso_position(1).unwrap();
        for _ in 0..100 {
            let s = g.scene.as_mut().unwrap();
            let torso = &mut s.world.bodies[s.agents[1].torso];
            torso.reset_forces(false);
            torso.add_force(Vector::new(force, 0.0, 0.0), true);
            assert!(!g.step(&zeros(&g)).unwrap().done);
        }
        let x1 = g.torso_position(1).unwrap();
        assert!(
            x1[0] - x0[0] > at_least,
            "{force} N moved it {} m in 2.5 s",
            x1[0] - x0[0]
        );
        assert!(x1[2] > ANT_FALL_HEIGHT, "pushed over at {force} N");
    }
}

/// Player 2's home frame turns orientations so that mirrored states read the same quaternion
/// in either seat, not its negation (the same rotation, but numbers a policy trained in the
/// other seat never saw).
#[test]
fn physics_both_seats_read_a_mirrored_orientation_as_the_same_quaternion() {
    let pi = std::f32::consts::PI;
    for yaw in [-0.1f32, 0.0, 0.07, 1.0, -2.5] {
        for tilt in [0.0f32, 0.3] {
            let own = Rotation::from_rotation_z(yaw) * Rotation::from_rotation_x(tilt);
            let mirrored = Rotation::from_rotation_z(yaw + pi) * Rotation::from_rotation_x(tilt);
            let seen = [
                HomeFrame { player: 0 }.rotation(own),
                HomeFrame { player: 1 }.rotation(mirrored),
            ]
            .map(|q| q.to_array());
            for (a, b) in seen[0].iter().zip(&seen[1]) {
                assert!((a - b).abs() < 1e-5, "yaw {yaw}, tilt {tilt}: {seen:?}");
            }
        }
    }
    // At the start each player faces the other within ±0.1 rad: both read w = cos(δ/2) > 0.99.
    for desc in [
        "sumo-ants",
        "sumo-humans",
        "you-shall-not-pass",
        "kick-and-defend",
    ] {
        let mut g = load_game(desc).unwrap();
        for seed in 0..20 {
            let obs = g.reset(seed);
            for (p, o) in obs.iter().enumerate() {
                assert!(
                    o[6] > 0.99,
                    "{desc} seed {seed}: player {} reads {:?}",
                    p + 1,
                    &o[3..7]
                );
            }
        }
    }
}

#[test]
fn sumo_heading_values_read_the_opponent_and_the_centre_from_where_the_torso_faces() {
    use rapier3d::prelude::{RigidBodyBuilder, Vector};
    // The frame: a torso turned by yaw θ (and tilted) sees its own forward axis as +x and
    // its left as +y, whatever its seat.
    for yaw in [-2.5f32, -0.1, 0.0, 0.7, 3.0] {
        for tilt in [0.0f32, 0.3] {
            let mut body = RigidBodyBuilder::dynamic().build();
            body.set_rotation(
                Rotation::from_rotation_z(yaw) * Rotation::from_rotation_y(tilt),
                false,
            );
            let turn = super::sumo::heading_frame(&body);
            let (s, c) = yaw.sin_cos();
            for (world, seen) in [
                (Vector::new(c, s, 0.4), [1.0, 0.0]),
                (Vector::new(-s, c, -1.0), [0.0, 1.0]),
                (Vector::new(-2.0 * c, -2.0 * s, 0.0), [-2.0, 0.0]),
            ] {
                let got = turn(world);
                assert!(
                    (got[0] - seen[0]).abs() < 1e-5 && (got[1] - seen[1]).abs() < 1e-5,
                    "yaw {yaw}, tilt {tilt}: {world:?} read as {got:?}, not {seen:?}"
                );
            }
        }
    }
    // In the game: 6 more values before the fraction left, the rest as without them, and
    // the heading values keep the lengths they turn (the torsos' distance, one's own
    // distance from the centre).
    let plain = "sumo-ants(arena=3)";
    let mut a = load_physics(plain).unwrap();
    let mut b = load_physics("sumo-ants(arena=3,heading=true)").unwrap();
    let n = a.spec().players[0].obs_size;
    assert_eq!(b.spec().players[0].obs_size, n + 6);
    let features = b.opponent_features(0).unwrap();
    assert_eq!(features[..6], a.opponent_features(0).unwrap()[..]);
    assert_eq!(features[6..], [n - 1, n, n + 1, n + 2]);
    let pushes = [0.3f32, -0.2, 0.5, 0.1, -0.4, 0.2, 0.0, 0.6];
    for seed in 0..4 {
        let (oa, ob) = (a.reset(seed), b.reset(seed));
        let check = |oa: &[Vec<f32>], ob: &[Vec<f32>], a: &PhysicsGame| {
            for p in 0..2 {
                let (x, y) = (&oa[p], &ob[p]);
                assert_eq!(x[..n - 1], y[..n - 1], "seed {seed}, player {}", p + 1);
                assert_eq!(x[n - 1], y[n + 5]);
                let own = a.torso_position(p).unwrap();
                let opp = a.torso_position(1 - p).unwrap();
                let apart = (opp[0] - own[0]).hypot(opp[1] - own[1]);
                let len = |i: usize| y[i].hypot(y[i + 1]);
                assert!(
                    (len(n - 1) - apart).abs() < 1e-4,
                    "seed {seed}: {} vs {apart}",
                    len(n - 1)
                );
                assert!((len(n + 3) - x[n - 3]).abs() < 1e-4, "seed {seed}");
            }
        };
        check(&oa, &ob, &a);
        for t in 0..40 {
            let act: [Action; 2] = [0, 1].map(|p| {
                Action::Box(
                    pushes
                        .iter()
                        .map(|v| v * if (t + p) % 2 == 0 { 1.0 } else { -1.0 })
                        .collect(),
                )
            });
            let (sa, sb) = (a.step(&act).unwrap(), b.step(&act).unwrap());
            check(&sa.obs, &sb.obs, &a);
            if sa.done {
                break;
            }
        }
    }
}
