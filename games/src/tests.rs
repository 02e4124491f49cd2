//! Random play through every registered game (OpenSpiel's RandomSimTest): the Game API's
//! promises, checked on each game with random actions.
//!
//! For every registry entry (with its default parameters, plus a few descriptions for the
//! entries that need parameters) and a few seeds:
//! - observation lengths match the spec, rewards are finite and `r2 == -r1` bit for bit,
//!   `outcome` is set exactly when `done`, and the episode ends within `max_steps`;
//! - invalid actions (discrete out of range, NaN, wrong dimension, wrong kind) give
//!   `InvalidAction` errors, not panics, and leave the state unchanged: a replay of the same
//!   seed and valid actions without them gives bitwise identical steps;
//! - a `boxed_clone` taken after reset plays on identically;
//! - stepping before reset or after the end is an error.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::registry::entries;
use crate::{Action, ActionSpace, Game, GameError, GameSpec, Step, load_game};

/// Entries that need parameters, with a description that loads each.
const WITH_PARAMS: &[&str] = &[
    "matrix(payoff=[[4,1,3],[0,3,2]])",
    "euclid(f=\"(x-1)^2 - (y+0.5)^2\", x=[-2,2], y=[-2,2], nash=[1,-0.5])",
];

/// Longest episode played per game and seed (a game with a larger limit is cut there).
const MAX_TEST_STEPS: u32 = 3000;

fn random_action(rng: &mut ChaCha8Rng, space: &ActionSpace) -> Action {
    match space {
        ActionSpace::Discrete { n } => Action::Discrete(rng.random_range(0..*n)),
        ActionSpace::Box { low, high } => Action::Box(
            low.iter()
                .zip(high)
                .map(|(&lo, &hi)| {
                    let (lo, hi) = if lo.is_finite() && hi.is_finite() {
                        (lo, hi)
                    } else {
                        (-10.0, 10.0)
                    };
                    // A quarter of the width beyond each side, to exercise the clipping.
                    let w = 0.25 * (hi - lo);
                    rng.random_range(lo - w..=hi + w)
                })
                .collect(),
        ),
    }
}

fn invalid_actions(space: &ActionSpace) -> Vec<Action> {
    match space {
        ActionSpace::Discrete { n } => vec![
            Action::Discrete(*n),
            Action::Discrete(u32::MAX),
            Action::Box(vec![0.0]),
        ],
        ActionSpace::Box { low, .. } => {
            let d = low.len();
            let mut v = vec![
                Action::Box(vec![f32::NAN; d.max(1)]),
                Action::Box(vec![0.0; d + 1]),
                Action::Discrete(0),
            ];
            if d > 0 {
                v.push(Action::Box(Vec::new()));
                let mut one_nan = vec![0.0; d];
                one_nan[d - 1] = f32::NAN;
                v.push(Action::Box(one_nan));
            }
            v
        }
    }
}

fn same_bits(a: &Step, b: &Step) -> bool {
    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    bits(&a.obs[0]) == bits(&b.obs[0])
        && bits(&a.obs[1]) == bits(&b.obs[1])
        && bits(&a.rewards) == bits(&b.rewards)
        && a.done == b.done
        && a.outcome == b.outcome
}

fn check_obs(desc: &str, spec: &GameSpec, obs: &[Vec<f32>; 2], when: &str) {
    for (p, o) in obs.iter().enumerate() {
        assert_eq!(
            o.len(),
            spec.players[p].obs_size,
            "{desc}: player {} observation length {when}",
            p + 1
        );
    }
}

/// Plays one episode with random actions, trying invalid ones before each step when
/// `probe`; returns the joint actions and the steps.
fn episode(
    desc: &str,
    game: &mut dyn Game,
    seed: u64,
    probe: bool,
) -> (Vec<[Action; 2]>, Vec<Step>) {
    let spec = game.spec().clone();
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed);
    let obs = game.reset(seed);
    check_obs(desc, &spec, &obs, "after reset");
    let (mut actions, mut steps) = (Vec::new(), Vec::new());
    for t in 1..=spec.max_steps.min(MAX_TEST_STEPS) {
        let joint = [
            random_action(&mut rng, &spec.players[0].action_space),
            random_action(&mut rng, &spec.players[1].action_space),
        ];
        if probe {
            for p in 0..2 {
                for bad in invalid_actions(&spec.players[p].action_space) {
                    let mut probe = joint.clone();
                    probe[p] = bad.clone();
                    match game.step(&probe) {
                        Err(GameError::InvalidAction { player, .. }) => {
                            assert_eq!(player, p, "{desc}: {bad:?} blamed the wrong player")
                        }
                        other => panic!("{desc}: invalid action {bad:?} gave {other:?}"),
                    }
                }
            }
        }
        let step = game
            .step(&joint)
            .unwrap_or_else(|e| panic!("{desc}: step {t} with {joint:?}: {e}"));
        check_obs(desc, &spec, &step.obs, &format!("at step {t}"));
        assert!(
            step.rewards[0].is_finite(),
            "{desc}: reward {:?}",
            step.rewards
        );
        assert_eq!(
            step.rewards[1].to_bits(),
            (-step.rewards[0]).to_bits(),
            "{desc}: r2 != -r1 at step {t}"
        );
        assert_eq!(
            step.outcome.is_some(),
            step.done,
            "{desc}: outcome {:?} with done = {} at step {t}",
            step.outcome,
            step.done
        );
        if t == spec.max_steps {
            assert!(step.done, "{desc}: not done after max_steps = {t}");
        }
        let done = step.done;
        actions.push(joint);
        steps.push(step);
        if done {
            let again = [actions[0][0].clone(), actions[0][1].clone()];
            assert!(game.step(&again).is_err(), "{desc}: step after the end");
            break;
        }
    }
    (actions, steps)
}

fn random_sim(desc: &str) {
    let mut game = load_game(desc).unwrap_or_else(|e| panic!("{desc}: {e}"));
    let spec = game.spec().clone();
    assert!(spec.max_steps >= 1, "{desc}: max_steps 0");
    let first = [
        random_action(
            &mut ChaCha8Rng::seed_from_u64(0),
            &spec.players[0].action_space,
        ),
        random_action(
            &mut ChaCha8Rng::seed_from_u64(1),
            &spec.players[1].action_space,
        ),
    ];
    assert!(game.step(&first).is_err(), "{desc}: step before reset");
    for seed in [0u64, 1, 2] {
        let (actions, steps) = episode(desc, game.as_mut(), seed, true);
        // The same seed and actions on a fresh game, without the invalid probes, and on a
        // clone taken after reset: bitwise the same steps.
        let mut fresh = load_game(desc).unwrap();
        let obs = fresh.reset(seed);
        let mut clone = fresh.boxed_clone();
        let mut replay = game.boxed_clone();
        let obs_again = replay.reset(seed);
        assert_eq!(obs, obs_again, "{desc}: reset({seed}) is not deterministic");
        // `step_into` over one reused step, as the episode loop steps.
        let mut into = load_game(desc).unwrap();
        into.reset(seed);
        let mut reused = Step::default();
        // A clone taken half way (of the game refused invalid moves before every step)
        // replays the episode so far.
        let mut halfway = None;
        for (t, (joint, step)) in actions.iter().zip(&steps).enumerate() {
            if t == steps.len() / 2 {
                halfway = Some(into.boxed_clone());
            }
            for (who, g) in [
                ("a fresh game", &mut fresh),
                ("a clone", &mut clone),
                ("a reset", &mut replay),
            ]
            .into_iter()
            .chain(halfway.as_mut().map(|g| ("a clone taken half way", g)))
            {
                let s = g.step(joint).unwrap();
                assert!(
                    same_bits(&s, step),
                    "{desc}: seed {seed} step {} differs on {who}: {s:?} vs {step:?}",
                    t + 1
                );
            }
            for p in 0..2 {
                for bad in invalid_actions(&spec.players[p].action_space) {
                    let mut probe = joint.clone();
                    probe[p] = bad;
                    let before = reused.clone();
                    assert!(into.step_into(&probe, &mut reused).is_err());
                    assert_eq!(reused, before, "{desc}: a refused step_into wrote its step");
                }
            }
            into.step_into(joint, &mut reused).unwrap();
            assert!(
                same_bits(&reused, step),
                "{desc}: seed {seed} step {} differs with step_into: {reused:?} vs {step:?}",
                t + 1
            );
        }
    }
}

#[test]
fn random_play_through_every_registered_game() {
    let mut descs: Vec<String> = Vec::new();
    for e in entries() {
        // Entries that need parameters are covered by WITH_PARAMS.
        if load_game(e.name).is_ok() {
            descs.push(e.name.to_string());
        }
    }
    descs.extend(WITH_PARAMS.iter().map(|s| s.to_string()));
    assert!(descs.len() >= 10, "{descs:?}");
    for desc in &descs {
        random_sim(desc);
    }
}

#[test]
fn every_entry_loads_or_explains_why() {
    for e in entries() {
        if let Err(err) = load_game(e.name) {
            assert!(
                matches!(
                    err,
                    GameError::BadDescription { .. } | GameError::BadFile { .. }
                ),
                "{}: {err}",
                e.name
            );
            assert!(
                !e.params.is_empty(),
                "{} needs parameters but lists none",
                e.name
            );
        }
    }
}
