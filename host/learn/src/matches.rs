//! Matches: many episodes between two guests, in parallel, reproducible from a seed whatever
//! the number of threads, with win/draw/loss rates and mean returns and their 95% intervals.
//!
//! Episodes are grouped in fixed chunks; each chunk gets fresh instances of both guests (one
//! store per worker at a time), and episode `i` draws everything from a seed derived from
//! `(seed, i)`. So the report depends on the seed and the chunk size, never on scheduling.

use std::sync::Mutex;

use anyhow::{Context, Result, anyhow};
use patrol_games::{Game, Outcome};
use patrol_runtime::{Action, Guest, Instance};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::player::{Player, sample, to_game_action, to_runtime_space};
use crate::stats::{Estimate, mean_interval, wilson};

/// How to play a match.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MatchConfig {
    pub episodes: u64,
    pub seed: u64,
    /// Worker threads; `None` uses rayon's global pool.
    pub threads: Option<usize>,
    /// Episodes per pair of fresh instances (default 16).
    pub chunk: u64,
}

impl Default for MatchConfig {
    fn default() -> Self {
        MatchConfig {
            episodes: 100,
            seed: 0,
            threads: None,
            chunk: 16,
        }
    }
}

/// One side's results.
#[derive(Clone, Debug, Serialize)]
pub struct SideReport {
    pub guest: String,
    pub wins: u64,
    pub draws: u64,
    pub losses: u64,
    pub win_rate: Estimate,
    pub draw_rate: Estimate,
    pub loss_rate: Estimate,
    pub mean_return: Estimate,
}

/// What a match reports, as a table ([`MatchReport::table`]) or JSON.
#[derive(Clone, Debug, Serialize)]
pub struct MatchReport {
    pub game: String,
    pub episodes: u64,
    pub seed: u64,
    pub mean_steps: f64,
    /// Player 1, then player 2.
    pub players: [SideReport; 2],
}

/// How one episode ended.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct EpisodeResult {
    pub steps: u32,
    pub returns: [f64; 2],
    pub outcome: Outcome,
}

/// A seed for item `i` of a run seeded with `seed` (SplitMix64 of both).
pub fn derive_seed(seed: u64, i: u64) -> u64 {
    let mut z = seed
        ^ i.wrapping_mul(0x9E37_79B9_7F4A_7C15)
            .wrapping_add(0x632B_E59B_D9B4_E019);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Instantiates `guest` for `player` (0 or 1) of `game` and checks that it fits that side.
pub fn instantiate_for(guest: &Guest, game: &dyn Game, player: usize) -> Result<Instance> {
    let side = &game.spec().players[player];
    let mut inst = guest.instantiate()?;
    inst.fit(side.obs_size as u32, &to_runtime_space(&side.action_space))
        .with_context(|| {
            format!(
                "player {} of `{}` observes {} values and plays {}",
                player + 1,
                game.spec().name,
                side.obs_size,
                serde_json::to_string(&side.action_space).unwrap_or_default()
            )
        })?;
    Ok(inst)
}

/// Plays one episode. `on_step` sees the game after reset and after every step (replays).
pub fn play_episode(
    game: &mut dyn Game,
    players: [&mut dyn Player; 2],
    seed: u64,
    on_step: &mut dyn FnMut(&dyn Game),
) -> Result<EpisodeResult> {
    let [p1, p2] = players;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut obs = game.reset(seed);
    p1.reset(derive_seed(seed, 1))?;
    p2.reset(derive_seed(seed, 2))?;
    on_step(game);
    let mut returns = [0.0f64; 2];
    let max_steps = game.spec().max_steps.max(1);
    for t in 0..max_steps {
        let d1 = p1.act(&obs[0])?;
        let d2 = p2.act(&obs[1])?;
        let (a1, _) = sample(&d1, &mut rng);
        let (a2, _) = sample(&d2, &mut rng);
        let step = game
            .step(&[to_game_action(&a1), to_game_action(&a2)])
            .map_err(|e| anyhow!("the game refused a move: {e}"))?;
        returns[0] += f64::from(step.rewards[0]);
        returns[1] += f64::from(step.rewards[1]);
        on_step(game);
        p1.observe(step.rewards[0], Some(&a2), step.done)?;
        p2.observe(step.rewards[1], Some(&a1), step.done)?;
        obs = step.obs;
        if step.done {
            return Ok(EpisodeResult {
                steps: t + 1,
                returns,
                outcome: step.outcome.unwrap_or(Outcome::from_return(returns[0])),
            });
        }
    }
    Err(anyhow!(
        "the game did not end within its own limit of {max_steps} steps (a bug in the game)"
    ))
}

/// Plays `config.episodes` episodes of `game` between `p1` and `p2`.
pub fn play_match(
    game: &dyn Game,
    p1: &Guest,
    p2: &Guest,
    config: &MatchConfig,
) -> Result<MatchReport> {
    // Check both sides before any episode, so a misfit is reported once, clearly.
    instantiate_for(p1, game, 0)?;
    instantiate_for(p2, game, 1)?;

    let chunk = config.chunk.max(1);
    let chunks: Vec<(u64, u64)> = (0..config.episodes)
        .step_by(chunk as usize)
        .map(|s| (s, (s + chunk).min(config.episodes)))
        .collect();
    let prototype = Mutex::new(game.boxed_clone());
    let run = || -> Result<Vec<EpisodeResult>> {
        let per_chunk: Vec<Result<Vec<EpisodeResult>>> = chunks
            .par_iter()
            .map(|&(start, end)| {
                let mut game = prototype
                    .lock()
                    .expect("no panics while cloning")
                    .boxed_clone();
                let mut i1 = instantiate_for(p1, game.as_ref(), 0)?;
                let mut i2 = instantiate_for(p2, game.as_ref(), 1)?;
                (start..end)
                    .map(|ep| {
                        play_episode(
                            game.as_mut(),
                            [&mut i1, &mut i2],
                            derive_seed(config.seed, ep),
                            &mut |_| {},
                        )
                        .with_context(|| format!("episode {ep}"))
                    })
                    .collect()
            })
            .collect();
        let mut all = Vec::with_capacity(config.episodes as usize);
        for r in per_chunk {
            all.extend(r?);
        }
        Ok(all)
    };
    let results = match config.threads {
        Some(n) => rayon::ThreadPoolBuilder::new()
            .num_threads(n.max(1))
            .build()
            .context("cannot start the worker threads")?
            .install(run)?,
        None => run()?,
    };
    Ok(summarise(
        &game.spec().name,
        [p1.label(), p2.label()],
        config,
        &results,
    ))
}

/// Rates and means from episode results.
pub fn summarise(
    game: &str,
    labels: [&str; 2],
    config: &MatchConfig,
    results: &[EpisodeResult],
) -> MatchReport {
    let n = results.len() as u64;
    let side = |p: usize| {
        let wins = results.iter().filter(|r| r.outcome.score(p) > 0).count() as u64;
        let losses = results.iter().filter(|r| r.outcome.score(p) < 0).count() as u64;
        let draws = n - wins - losses;
        let returns: Vec<f64> = results.iter().map(|r| r.returns[p]).collect();
        SideReport {
            guest: labels[p].to_string(),
            wins,
            draws,
            losses,
            win_rate: wilson(wins, n),
            draw_rate: wilson(draws, n),
            loss_rate: wilson(losses, n),
            mean_return: mean_interval(&returns),
        }
    };
    MatchReport {
        game: game.to_string(),
        episodes: n,
        seed: config.seed,
        mean_steps: if n == 0 {
            0.0
        } else {
            results.iter().map(|r| f64::from(r.steps)).sum::<f64>() / n as f64
        },
        players: [side(0), side(1)],
    }
}

impl MatchReport {
    /// A plain-text table for people.
    pub fn table(&self) -> String {
        let mut s = format!(
            "{} — {} episodes, seed {}, {:.1} steps per episode\n",
            self.game, self.episodes, self.seed, self.mean_steps
        );
        s.push_str(&format!(
            "{:<8} {:<28} {:>22} {:>22} {:>22} {:>26}\n",
            "player", "guest", "win", "draw", "loss", "mean return"
        ));
        for (i, p) in self.players.iter().enumerate() {
            let rate = |e: &Estimate| format!("{:.3} [{:.3}, {:.3}]", e.value, e.low, e.high);
            let name = if p.guest.chars().count() > 28 {
                let tail: String = p
                    .guest
                    .chars()
                    .rev()
                    .take(27)
                    .collect::<Vec<_>>()
                    .into_iter()
                    .rev()
                    .collect();
                format!("…{tail}")
            } else {
                p.guest.clone()
            };
            s.push_str(&format!(
                "{:<8} {:<28} {:>22} {:>22} {:>22} {:>26}\n",
                i + 1,
                name,
                rate(&p.win_rate),
                rate(&p.draw_rate),
                rate(&p.loss_rate),
                format!(
                    "{:.4} [{:.4}, {:.4}]",
                    p.mean_return.value, p.mean_return.low, p.mean_return.high
                ),
            ));
        }
        s
    }
}

/// The opponent's action as the runtime sees it (for observers that log).
pub fn runtime_action(a: &patrol_games::Action) -> Action {
    match a {
        patrol_games::Action::Discrete(i) => Action::Discrete(*i),
        patrol_games::Action::Box(v) => Action::Box(v.clone()),
    }
}
