//! Scripted tests of every rule, random play, determinism and stance stability.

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

#[test]
fn physics_sumo_agent_pushed_out_of_ring_loses() {
    for name in ["sumo-ants", "sumo-humans"] {
        let mut g = load_physics(name).unwrap();
        g.reset(3);
        // Player 1 (at x ≈ -1) is shoved 2.5 m further out, past the 3 m ring.
        g.shove(0, [-2.5, 0.0, 0.0], [0.0; 3]);
        let s = run_zero(&mut g, 3).expect("ends at once");
        assert_eq!(s.outcome, Some(Outcome::Player2Wins), "{name}");
        assert_eq!(s.rewards, [-1.0, 1.0]);
        assert_eq!(g.end_reason(), Some(EndReason::Rule));
        assert!(matches!(g.step(&zeros(&g)), Err(GameError::EpisodeOver)));
    }
}

#[test]
fn physics_sumo_fallen_agent_loses() {
    let mut g = load_physics("sumo-humans").unwrap();
    g.reset(4);
    // A blow to player 2's chest, away from player 1: it topples inside the ring.
    g.push_torso(1, [3.0, 0.0, 0.0]);
    let s = run_zero(&mut g, 200).expect("the pushed humanoid falls");
    assert_eq!(s.outcome, Some(Outcome::Player1Wins));
    assert_eq!(s.rewards, [1.0, -1.0]);
    let p = g.torso_position(1).unwrap();
    assert!(p[0].hypot(p[1]) < 3.0, "fell inside the ring: {p:?}");
    assert!(p[2] < HUMAN_FALL_HEIGHT);
    // The ant: flipped onto its back, it has fallen.
    let mut g = load_physics("sumo-ants").unwrap();
    g.reset(4);
    g.shove(0, [0.0, 0.0, -0.3], [0.0; 3]);
    let s = run_zero(&mut g, 5).expect("torso on the ground");
    assert_eq!(s.outcome, Some(Outcome::Player2Wins));
}

#[test]
fn physics_runner_crossing_the_line_wins_and_blocker_wins_otherwise() {
    let mut g = load_physics("you-shall-not-pass(max_steps=40)").unwrap();
    g.reset(5);
    g.shove(0, [4.5, 3.0, 0.0], [0.0; 3]); // around the blocker, over the line at x = 3
    let s = run_zero(&mut g, 3).expect("crossing ends the episode");
    assert_eq!(s.outcome, Some(Outcome::Player1Wins));
    assert_eq!(s.rewards, [1.0, -1.0]);

    g.reset(5);
    let s = run_zero(&mut g, 40).expect("limit");
    assert_eq!(s.outcome, Some(Outcome::Player2Wins));
    assert_eq!(g.end_reason(), Some(EndReason::Limit));
    assert_eq!(g.steps(), 40);
}

#[test]
fn physics_ball_in_goal_gives_the_kicker_the_win() {
    let mut g = load_physics("kick-and-defend").unwrap();
    g.reset(6);
    // Rolled at the goal past the goalie's side.
    g.place_ball([2.6, 0.7, BALL_RADIUS], [6.0, 0.0, 0.0]);
    let s = run_zero(&mut g, 20).expect("goal");
    assert_eq!(s.outcome, Some(Outcome::Player1Wins));
    assert_eq!(s.rewards, [1.0, -1.0]);
    assert!(g.ball_position().unwrap()[0] > 3.0);

    // Wide of the post: the goalie wins.
    g.reset(6);
    g.place_ball([2.6, 1.6, BALL_RADIUS], [6.0, 0.0, 0.0]);
    let s = run_zero(&mut g, 20).expect("out");
    assert_eq!(s.outcome, Some(Outcome::Player2Wins));

    // Nobody kicks: the goalie wins at the limit.
    let mut g = load_physics("kick-and-defend(max_steps=10)").unwrap();
    g.reset(6);
    assert_eq!(
        run_zero(&mut g, 10).unwrap().outcome,
        Some(Outcome::Player2Wins)
    );
}

#[test]
fn physics_ball_past_a_paddle_loses_that_side_the_episode() {
    let mut g = load_physics("pong").unwrap();
    for (side, vx, expect) in [
        (0, -3.0f32, Outcome::Player2Wins),
        (1, 3.0, Outcome::Player1Wins),
    ] {
        g.reset(7);
        // Paddles start at y = 0; the ball flies along the far wall, out of their reach.
        g.place_ball([0.0, 0.52, PONG_BALL_RADIUS], [vx, 0.0, 0.0]);
        let s = run_zero(&mut g, 100).expect("ball passes");
        assert_eq!(s.outcome, Some(expect), "side {side}");
        assert_eq!(s.rewards[side], -1.0);
    }
    // A paddle in the ball's way returns it.
    g.reset(7);
    g.place_ball([-0.5, 0.0, PONG_BALL_RADIUS], [-2.0, 0.0, 0.0]);
    run_zero(&mut g, 25);
    let b = g.ball_position().unwrap();
    assert!(b[0] > -0.9, "the ball was returned: {b:?}");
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
