//! Matches: many episodes between two guests, in parallel, reproducible from a seed whatever
//! the number of threads, with win/draw/loss rates and mean returns and their 95% intervals.
//!
//! Episodes are grouped in fixed chunks; each chunk gets fresh instances of both guests (one
//! store per worker at a time), and episode `i` draws everything from a seed derived from
//! `(seed, i)`. So the report depends on the seed and the chunk size, never on scheduling.

use std::sync::Mutex;

use anyhow::{Context, Result, anyhow};
use patrol_games::{Game, Outcome, Step};
use patrol_runtime::{Action, Distribution, Guest, Instance};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::player::{Player, sample_into};
use crate::seed::derive_seed;
use crate::stats::{Estimate, Moments, wilson};
use crate::work::{Backend, GuestRef, Resources, Work};

/// How to play a match.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MatchConfig {
    pub episodes: u64,
    pub seed: u64,
    /// Worker threads; `None` uses rayon's global pool.
    pub threads: Option<usize>,
    /// Episodes per pair of fresh instances; `None`: [`default_chunk`] for the game.
    pub chunk: Option<u64>,
}

/// Episodes per pair of fresh instances when a match sets none: 1,000 for a one-step game
/// (two fresh bot instances cost about 150 µs here, more than 16 such episodes; at 16 a
/// matching-pennies match ran 4.5-5x slower than the tournament's chunks of 1,000), 16 for
/// any other, whose episodes dwarf it. A chunk is also the unit of parallel work, and a
/// stateful guest's results depend on it, so it is part of what a match's report depends on.
pub fn default_chunk(max_steps: u32) -> u64 {
    if max_steps <= 1 { 1000 } else { 16 }
}

impl Default for MatchConfig {
    fn default() -> Self {
        MatchConfig {
            episodes: 100,
            seed: 0,
            threads: None,
            chunk: None,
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

/// Instantiates `guest` for `player` (0 or 1) of `game` and checks that it fits that side.
pub fn instantiate_for(guest: &Guest, game: &dyn Game, player: usize) -> Result<Instance> {
    instantiate_for_spec(guest, game.spec(), player)
}

/// [`instantiate_for`] from the game's spec alone; the error says what the side needs.
pub fn instantiate_for_spec(
    guest: &Guest,
    spec: &patrol_games::GameSpec,
    player: usize,
) -> Result<Instance> {
    let side = &spec.players[player];
    let mut inst = guest.instantiate()?;
    inst.fit(side.obs_size as u32, &side.action_space)
        .with_context(|| {
            format!(
                "player {} of `{}` observes {} values and plays {}",
                player + 1,
                spec.name,
                side.obs_size,
                serde_json::to_string(&side.action_space).unwrap_or_default()
            )
        })?;
    Ok(inst)
}

/// One step of an episode as [`play_observed`] saw it.
pub struct Moment<'a> {
    /// What each player observed before acting.
    pub obs: &'a [Vec<f32>; 2],
    /// The distributions the players returned.
    pub dists: [&'a Distribution; 2],
    /// The actions drawn from them, with their log-probabilities.
    pub actions: [&'a Action; 2],
    pub log_probs: [f32; 2],
    /// What the game answered.
    pub step: &'a Step,
}

/// Sees an episode as it is played: replays record frames, rollouts record one side's
/// trajectory. Both methods do nothing by default.
pub trait Observer {
    /// After the game and both players are reset.
    fn reset(&mut self, _game: &dyn Game) {}
    /// After each step (the game already stepped; the players not yet told).
    fn step(&mut self, _game: &dyn Game, _moment: &Moment) {}
}

/// An observer that sees the game after reset and after every step, nothing more.
struct Frames<'a>(&'a mut dyn FnMut(&dyn Game));

impl Observer for Frames<'_> {
    fn reset(&mut self, game: &dyn Game) {
        (self.0)(game)
    }
    fn step(&mut self, game: &dyn Game, _: &Moment) {
        (self.0)(game)
    }
}

/// Plays one episode. `on_step` sees the game after reset and after every step (replays).
pub fn play_episode(
    game: &mut dyn Game,
    players: [&mut dyn Player; 2],
    seed: u64,
    on_step: &mut dyn FnMut(&dyn Game),
) -> Result<EpisodeResult> {
    play_observed(game, players, seed, &mut Frames(on_step))
}

/// The one episode loop (matches, tournaments, pair values, attacks, certificates, replays
/// and rollouts): the game and the players reset from `seed`, then each step both players
/// act on their observations, player 1's action is drawn first and player 2's second from
/// one generator seeded with `seed`, the game steps, `observer` sees it, and each player is
/// told its reward and the other's action, until the game says it is done.
pub fn play_observed(
    game: &mut dyn Game,
    players: [&mut dyn Player; 2],
    seed: u64,
    observer: &mut dyn Observer,
) -> Result<EpisodeResult> {
    let [p1, p2] = players;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut obs = game.reset(seed);
    p1.reset(derive_seed(seed, 1))?;
    p2.reset(derive_seed(seed, 2))?;
    observer.reset(game);
    let mut returns = [0.0f64; 2];
    let max_steps = game.spec().max_steps.max(1);
    // Every step writes over the same distributions, actions and step (no allocation in
    // players and games that act and step into them: `act_into`, `step_into`).
    let mut dists = [0, 1].map(|_| Distribution::Categorical { logits: Vec::new() });
    let mut actions = [Action::Discrete(0), Action::Discrete(0)];
    let mut step = Step::default();
    for t in 0..max_steps {
        p1.act_into(&obs[0], &mut dists[0])?;
        p2.act_into(&obs[1], &mut dists[1])?;
        let l1 = sample_into(&dists[0], &mut rng, &mut actions[0]);
        let l2 = sample_into(&dists[1], &mut rng, &mut actions[1]);
        game.step_into(&actions, &mut step)
            .map_err(|e| anyhow!("the game refused a move: {e}"))?;
        let [a1, a2] = &actions;
        returns[0] += f64::from(step.rewards[0]);
        returns[1] += f64::from(step.rewards[1]);
        observer.step(
            game,
            &Moment {
                obs: &obs,
                dists: [&dists[0], &dists[1]],
                actions: [a1, a2],
                log_probs: [l1, l2],
                step: &step,
            },
        );
        p1.observe(step.rewards[0], Some(a2), step.done)?;
        p2.observe(step.rewards[1], Some(a1), step.done)?;
        // The new observations become the current ones; the old vectors are the next
        // step's to write over.
        std::mem::swap(&mut obs, &mut step.obs);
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

/// Plays one episode like [`play_episode`] and records it as a replay (the game's
/// `render_state` after reset and after every step), for `patrol replay` and tournament
/// reports. `None` when the game has nothing to draw (a one-shot toy game).
pub fn record_episode(
    game: &mut dyn Game,
    game_desc: &str,
    players: [&mut dyn Player; 2],
    seed: u64,
) -> Result<Option<(patrol_games::replay::Replay, EpisodeResult)>> {
    let labels = [players[0].label(), players[1].label()];
    let mut frames = Vec::new();
    let result = play_episode(game, players, seed, &mut |g| {
        if let Some(f) = g.render_state() {
            frames.push(f);
        }
    })?;
    if frames.is_empty() {
        return Ok(None);
    }
    let replay = patrol_games::replay::Replay {
        game: game_desc.to_string(),
        seed,
        players: labels,
        frames,
        outcome: Some(result.outcome),
        returns: result.returns,
        steps: result.steps,
    };
    Ok(Some((replay, result)))
}

/// [`play_match_on`] here.
pub fn play_match(
    game: &dyn Game,
    p1: &Guest,
    p2: &Guest,
    config: &MatchConfig,
) -> Result<MatchReport> {
    play_match_on(game, p1, p2, config, None)
}

/// Episodes per match work item (rounded up to whole chunks).
const MATCH_ITEM: u64 = 4096;

/// Where a match's episodes run instead of here: the workers (and the game's description)
/// and both guests as the workers fetch them, with the mode and limits they were loaded
/// with.
pub struct RemoteMatch<'a> {
    pub workers: crate::solvers::Workers<'a>,
    pub players: [GuestRef; 2],
    pub mode: patrol_runtime::Mode,
    pub limits: patrol_runtime::Limits,
}

/// Episodes `start..end` of a match as a unit of work, fresh instances every `chunk`
/// episodes (from a multiple of it), as [`play_factories`] plays them here.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct MatchWork {
    pub game: String,
    pub players: [GuestRef; 2],
    pub mode: patrol_runtime::Mode,
    pub limits: patrol_runtime::Limits,
    pub seed: u64,
    pub chunk: u64,
    pub start: u64,
    pub end: u64,
}

/// An episode's result on the wire (returns as bits).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct WireEpisode {
    pub steps: u32,
    #[serde(with = "crate::work::f64_bits")]
    pub r1: f64,
    #[serde(with = "crate::work::f64_bits")]
    pub r2: f64,
    pub outcome: Outcome,
}

impl WireEpisode {
    pub fn result(&self) -> EpisodeResult {
        EpisodeResult {
            steps: self.steps,
            returns: [self.r1, self.r2],
            outcome: self.outcome,
        }
    }
}

/// A match item's episodes, in order.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct MatchEpisodes(pub Vec<WireEpisode>);

impl Work for MatchWork {
    const KIND: &'static str = "match-chunk";
    type Output = MatchEpisodes;

    fn run(&self, resources: &dyn Resources) -> Result<MatchEpisodes> {
        if self.chunk == 0
            || !self.start.is_multiple_of(self.chunk)
            || self.end < self.start
            || self.end - self.start > 64 * MATCH_ITEM.max(self.chunk)
        {
            return Err(anyhow!(
                "a match item must start at a multiple of its chunk and span at most {} \
                 episodes",
                64 * MATCH_ITEM.max(self.chunk)
            ));
        }
        let game = resources.game(&self.game)?;
        let spec = game.spec().clone();
        let [a, b] = &self.players;
        let ga = resources.guest(&a.sha256, &a.name, self.mode, &self.limits)?;
        let gb = resources.guest(&b.sha256, &b.name, self.mode, &self.limits)?;
        let mut out = Vec::with_capacity((self.end - self.start) as usize);
        let mut start = self.start;
        while start < self.end {
            let end = (start + self.chunk).min(self.end);
            let played = play_range(
                game.boxed_clone().as_mut(),
                [&|| fitted(&ga, &spec, 0), &|| fitted(&gb, &spec, 1)],
                self.seed,
                start..end,
            )?;
            out.extend(played.iter().map(|r| WireEpisode {
                steps: r.steps,
                r1: r.returns[0],
                r2: r.returns[1],
                outcome: r.outcome,
            }));
            start = end;
        }
        Ok(MatchEpisodes(out))
    }
}

/// Plays `config.episodes` episodes of `game` between `p1` and `p2`. Results are folded
/// chunk by chunk in episode order ([`Tally`]), so memory does not grow with the count;
/// counts above [`MAX_EPISODES`](crate::bounds::MAX_EPISODES) are refused, and so are more
/// than [`MAX_THREADS`](crate::bounds::MAX_THREADS) threads.
pub fn play_match_on(
    game: &dyn Game,
    p1: &Guest,
    p2: &Guest,
    config: &MatchConfig,
    remote: Option<&RemoteMatch>,
) -> Result<MatchReport> {
    let episodes = crate::bounds::episodes(config.episodes, "episodes")?;
    let threads = match config.threads {
        Some(n) => Some(crate::bounds::threads(Some(n), "threads")?),
        None => None,
    };
    // Check both sides before any episode, so a misfit is reported once, clearly.
    instantiate_for(p1, game, 0)?;
    instantiate_for(p2, game, 1)?;

    let mut tally = Tally::default();
    let spec = game.spec().clone();
    let chunk = config
        .chunk
        .unwrap_or_else(|| default_chunk(spec.max_steps))
        .max(1);
    if let Some(r) = remote {
        play_remote(r, episodes, config.seed, chunk, &mut |e| tally.add(e))?;
        return Ok(tally.report(&game.spec().name, [p1.label(), p2.label()], config.seed));
    }
    // The pool's closure must be Send: the game goes in behind a mutex.
    let prototype = Mutex::new(game.boxed_clone());
    let mut run = || {
        let game = prototype.lock().expect("no panics while cloning");
        play_factories(
            game.as_ref(),
            [&|| fitted(p1, &spec, 0), &|| fitted(p2, &spec, 1)],
            episodes,
            config.seed,
            chunk,
            &mut |r| tally.add(r),
        )
    };
    match threads {
        Some(n) => rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .context("cannot start the worker threads")?
            .install(run)?,
        None => run()?,
    };
    Ok(tally.report(&game.spec().name, [p1.label(), p2.label()], config.seed))
}

/// The one episode loop of matches and evaluations: `episodes` episodes of `game` between
/// players from the two factories, in parallel chunks of `chunk` episodes (fresh players per
/// chunk), episode `i` seeded `derive_seed(seed, i)`, on the current rayon pool. `fold` sees
/// every result in episode order, so what it computes does not depend on the thread count.
pub fn play_factories(
    game: &dyn Game,
    players: [&crate::rollout::PlayerFactory; 2],
    episodes: u64,
    seed: u64,
    chunk: u64,
    fold: &mut dyn FnMut(&EpisodeResult),
) -> Result<()> {
    let chunk = chunk.max(1);
    let prototype = Mutex::new(game.boxed_clone());
    fold_chunks(
        episodes.div_ceil(chunk),
        |c| -> Result<Vec<EpisodeResult>> {
            let start = c * chunk;
            let end = start.saturating_add(chunk).min(episodes);
            let mut game = prototype
                .lock()
                .expect("no panics while cloning")
                .boxed_clone();
            play_range(game.as_mut(), players, seed, start..end)
        },
        |results| results.iter().for_each(&mut *fold),
    )
}

/// One chunk of [`play_factories`]: episodes `range` of `game` (episode `i` seeded
/// `derive_seed(seed, i)`) between two fresh players from the factories, in order. What a
/// work item plays of a chunk, too.
pub fn play_range(
    game: &mut dyn Game,
    players: [&crate::rollout::PlayerFactory; 2],
    seed: u64,
    range: std::ops::Range<u64>,
) -> Result<Vec<EpisodeResult>> {
    let mut x = players[0]().context("creating player 1")?;
    let mut y = players[1]().context("creating player 2")?;
    range
        .map(|ep| {
            play_episode(
                game,
                [x.as_mut(), y.as_mut()],
                derive_seed(seed, ep),
                &mut |_| {},
            )
            .with_context(|| format!("episode {ep}"))
        })
        .collect()
}

/// [`play_factories`] between two guests on `remote`'s workers: items of whole chunks of
/// about `MATCH_ITEM` episodes, and `fold` sees every result in episode order, so what it
/// computes is what the local run computes.
pub fn play_remote(
    remote: &RemoteMatch,
    episodes: u64,
    seed: u64,
    chunk: u64,
    fold: &mut dyn FnMut(&EpisodeResult),
) -> Result<()> {
    let chunk = chunk.max(1);
    let per_item = chunk * MATCH_ITEM.div_ceil(chunk).max(1);
    let items: Vec<MatchWork> = (0..episodes.div_ceil(per_item))
        .map(|i| MatchWork {
            game: remote.workers.game.to_string(),
            players: remote.players.clone(),
            mode: remote.mode,
            limits: remote.limits.clone(),
            seed,
            chunk,
            start: i * per_item,
            end: ((i + 1) * per_item).min(episodes),
        })
        .collect();
    for answer in Backend::Remote(remote.workers.remote).run_all(&items)? {
        let played = answer.map_err(|e| anyhow!("a worker could not play it: {e}"))?;
        played.0.iter().for_each(|w| fold(&w.result()));
    }
    Ok(())
}

/// [`instantiate_for_spec`] as a boxed [`Player`].
pub fn fitted(
    guest: &Guest,
    spec: &patrol_games::GameSpec,
    player: usize,
) -> Result<Box<dyn Player>> {
    Ok(Box::new(instantiate_for_spec(guest, spec, player)?))
}

/// Chunks in flight per worker thread in [`fold_chunks`]: enough to keep every worker busy
/// while the window's slowest chunk finishes, few enough that a window's results are small.
const WINDOW_PER_THREAD: u64 = 8;

/// Runs `run(c)` for every chunk `c` in `0..chunks` on the current rayon pool, a window of
/// chunks at a time, and passes the results to `fold` in chunk order: memory is one window's,
/// whatever the number of chunks, and the fold sees the same sequence at any thread count.
/// The first error in chunk order is returned.
pub fn fold_chunks<T: Send>(
    chunks: u64,
    run: impl Fn(u64) -> Result<T> + Sync,
    mut fold: impl FnMut(T),
) -> Result<()> {
    let window = (rayon::current_num_threads() as u64 * WINDOW_PER_THREAD).max(1);
    let mut first = 0;
    while first < chunks {
        let last = first.saturating_add(window).min(chunks);
        let parts: Vec<Result<T>> = (first..last).into_par_iter().map(&run).collect();
        for p in parts {
            fold(p?);
        }
        first = last;
    }
    Ok(())
}

/// Win/draw/loss counts, steps and returns of a match so far, in constant memory. Episodes
/// are added in episode order, so the report is a function of the seed alone.
#[derive(Clone, Debug, Default)]
pub struct Tally {
    episodes: u64,
    steps: u64,
    wins: [u64; 2],
    losses: [u64; 2],
    returns: [Moments; 2],
}

impl Tally {
    pub fn add(&mut self, r: &EpisodeResult) {
        self.episodes += 1;
        self.steps += u64::from(r.steps);
        for p in 0..2 {
            match r.outcome.score(p).cmp(&0) {
                std::cmp::Ordering::Greater => self.wins[p] += 1,
                std::cmp::Ordering::Less => self.losses[p] += 1,
                std::cmp::Ordering::Equal => {}
            }
            self.returns[p].add(r.returns[p]);
        }
    }

    /// Rates with Wilson intervals and mean returns with normal intervals.
    pub fn report(&self, game: &str, labels: [&str; 2], seed: u64) -> MatchReport {
        let n = self.episodes;
        let side = |p: usize| {
            let (wins, losses) = (self.wins[p], self.losses[p]);
            let draws = n - wins - losses;
            SideReport {
                guest: labels[p].to_string(),
                wins,
                draws,
                losses,
                win_rate: wilson(wins, n),
                draw_rate: wilson(draws, n),
                loss_rate: wilson(losses, n),
                mean_return: self.returns[p].interval(),
            }
        };
        MatchReport {
            game: game.to_string(),
            episodes: n,
            seed,
            mean_steps: if n == 0 {
                0.0
            } else {
                self.steps as f64 / n as f64
            },
            players: [side(0), side(1)],
        }
    }
}

/// Rates and means from episode results (as [`Tally`], from a slice).
pub fn summarise(
    game: &str,
    labels: [&str; 2],
    config: &MatchConfig,
    results: &[EpisodeResult],
) -> MatchReport {
    let mut tally = Tally::default();
    results.iter().for_each(|r| tally.add(r));
    tally.report(game, labels, config.seed)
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stats::mean_interval;

    fn episode(i: u64) -> EpisodeResult {
        let r = ((i * 7919) % 13) as f64 / 4.0 - 1.5;
        EpisodeResult {
            steps: (i % 5) as u32 + 1,
            returns: [r, -r],
            outcome: Outcome::from_return(r),
        }
    }

    #[test]
    fn a_folded_match_reports_what_the_whole_list_of_episodes_gives() {
        let results: Vec<EpisodeResult> = (0..500).map(episode).collect();
        let report = summarise("g", ["a", "b"], &MatchConfig::default(), &results);
        // The same figures computed from the whole list at once, as matches did before they
        // were folded.
        for p in 0..2 {
            let side = &report.players[p];
            let wins = results.iter().filter(|r| r.outcome.score(p) > 0).count() as u64;
            let losses = results.iter().filter(|r| r.outcome.score(p) < 0).count() as u64;
            assert_eq!((side.wins, side.losses), (wins, losses));
            assert_eq!(side.draws, 500 - wins - losses);
            assert_eq!(side.win_rate, wilson(wins, 500));
            let returns: Vec<f64> = results.iter().map(|r| r.returns[p]).collect();
            let n = returns.len() as f64;
            let mean = returns.iter().sum::<f64>() / n;
            let var = returns.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0);
            assert_eq!(side.mean_return.value, mean);
            let half = side.mean_return.high - mean;
            assert!((half - stats_half(var, n)).abs() < 1e-12, "{half}");
            assert_eq!(side.mean_return, mean_interval(&returns));
        }
        let steps = results.iter().map(|r| f64::from(r.steps)).sum::<f64>() / 500.0;
        assert_eq!(report.mean_steps, steps);
    }

    fn stats_half(var: f64, n: f64) -> f64 {
        crate::stats::Z95 * (var / n).sqrt()
    }

    #[test]
    fn chunks_fold_in_order_whatever_the_window_and_threads() {
        for threads in [1, 3] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            let mut seen = Vec::new();
            pool.install(|| fold_chunks(1000, Ok, |c| seen.push(c)))
                .unwrap();
            assert_eq!(seen, (0..1000).collect::<Vec<u64>>(), "{threads} threads");
        }
        // The first error in chunk order wins.
        let e = fold_chunks(
            100,
            |c| {
                if c % 40 == 39 {
                    Err(anyhow!("chunk {c}"))
                } else {
                    Ok(c)
                }
            },
            |_| {},
        )
        .unwrap_err();
        assert_eq!(e.to_string(), "chunk 39");
    }
}
