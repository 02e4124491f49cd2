//! Simulator speed of the physics games with random actions, for bench harnesses
//! (`patrol bench games`) and the speed report among the physics tests.

use std::time::Instant;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::load_physics;
use crate::{Action, Game, GameError};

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
