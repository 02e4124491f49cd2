//! The round robin: entries, the schedule, chunks played in parallel and committed in
//! schedule order, faults and disqualification.

use std::collections::HashSet;
use std::path::Path;

use anyhow::{Context, Result, bail};
use patrol_games::{Game, Outcome};
use patrol_learn::matches::{fitted, play_episode};
use patrol_learn::player::Player;
use patrol_learn::seed::derive_seed;
use patrol_learn::work::{Backend, Resources, Work};
use patrol_runtime::{Action, Distribution, Guest, GuestError, Limits, Runtime};
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::config::TournamentConfig;
use crate::store::{ChunkResult, Store, StoredEntry};

/// The most entries a tournament takes.
pub const MAX_ENTRIES: usize = 1000;

/// An entry: its file, hash and, if it loaded, the guest and the sides it fits.
pub struct Entry {
    pub id: i64,
    pub name: String,
    pub sha256: String,
    pub guest: Option<Guest>,
    pub reason: Option<String>,
    /// 1, 2 or both.
    pub sides: Vec<u8>,
}

impl Entry {
    pub fn stored(&self) -> StoredEntry {
        StoredEntry {
            id: self.id,
            name: self.name.clone(),
            sha256: self.sha256.clone(),
            status: if self.guest.is_some() {
                "ok"
            } else {
                "rejected"
            }
            .into(),
            reason: self.reason.clone(),
            sides: self.sides.clone(),
        }
    }
}

fn one_line(s: &str, max: usize) -> String {
    let s = s.replace(['\n', '\r'], " ");
    if s.chars().count() > max {
        format!("{}…", s.chars().take(max).collect::<String>())
    } else {
        s
    }
}

/// Loads every `*.wasm` in `dir` (name order). A duplicate file (the same sha256 twice), a
/// folder without entries or one too large is an error; an entry that does not load or fits
/// no side of the game is listed as rejected with its reason.
pub fn load_entries(
    runtime: &Runtime,
    dir: &Path,
    limits: &Limits,
    game: &dyn Game,
) -> Result<Vec<Entry>> {
    let mut files: Vec<std::path::PathBuf> = std::fs::read_dir(dir)
        .with_context(|| format!("cannot read the entries folder `{}`", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "wasm") && p.is_file())
        .collect();
    files.sort();
    if files.is_empty() {
        bail!(
            "the entries folder `{}` has no entries: put the entries' .wasm files in it",
            dir.display()
        );
    }
    if files.len() > MAX_ENTRIES {
        bail!(
            "`{}` has {} entries; at most {MAX_ENTRIES}",
            dir.display(),
            files.len()
        );
    }
    let mut seen: Vec<(String, String)> = Vec::new();
    let mut out = Vec::new();
    for (i, path) in files.iter().enumerate() {
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().to_string())
            .unwrap_or_default();
        let size = std::fs::metadata(path)?.len();
        let (bytes, reason) = if size > limits.max_component_bytes {
            (
                Vec::new(),
                Some(format!(
                    "{size} bytes, more than the limit of {}",
                    limits.max_component_bytes
                )),
            )
        } else {
            (
                std::fs::read(path).with_context(|| format!("cannot read `{}`", path.display()))?,
                None,
            )
        };
        let sha256 = hex::encode(Sha256::digest(&bytes));
        if reason.is_none() {
            if let Some((other, _)) = seen.iter().find(|(_, h)| *h == sha256) {
                bail!("`{name}` and `{other}` are the same entry (sha256 {sha256}): remove one");
            }
            seen.push((name.clone(), sha256.clone()));
        }
        let mut entry = Entry {
            id: i as i64 + 1,
            name: name.clone(),
            sha256,
            guest: None,
            reason,
            sides: Vec::new(),
        };
        if entry.reason.is_none() {
            match runtime.load_bytes(&name, &bytes, limits.clone()) {
                Err(e) => entry.reason = Some(one_line(&e.to_string(), 300)),
                Ok(g) => {
                    let mut why = None;
                    for side in 0..2 {
                        match fitted(&g, game.spec(), side) {
                            Ok(_) => entry.sides.push(side as u8 + 1),
                            Err(e) => why = why.or(Some(format!("{e:#}"))),
                        }
                    }
                    if entry.sides.is_empty() {
                        entry.reason = Some(one_line(
                            &format!(
                                "fits no side of `{}`: {}",
                                game.spec().name,
                                why.unwrap_or_default()
                            ),
                            300,
                        ));
                    } else {
                        entry.guest = Some(g);
                    }
                }
            }
        }
        out.push(entry);
    }
    Ok(out)
}

/// A player that remembers its first failure (so a fault is charged to the right entry).
struct Tracked {
    inner: Box<dyn Player>,
    failed: Option<String>,
}

impl Tracked {
    fn note<T>(&mut self, r: Result<T, GuestError>) -> Result<T, GuestError> {
        if let Err(e) = &r
            && self.failed.is_none()
        {
            self.failed = Some(one_line(&e.to_string(), 300));
        }
        r
    }
}

impl Player for Tracked {
    fn label(&self) -> String {
        self.inner.label()
    }
    fn reset(&mut self, seed: u64) -> Result<(), GuestError> {
        let r = self.inner.reset(seed);
        self.note(r)
    }
    fn act(&mut self, obs: &[f32]) -> Result<Distribution, GuestError> {
        let r = self.inner.act(obs);
        self.note(r)
    }
    fn observe(&mut self, reward: f32, opp: Option<&Action>, done: bool) -> Result<(), GuestError> {
        let r = self.inner.observe(reward, opp, done);
        self.note(r)
    }
}

/// The seed of a pair's episodes: from the tournament's seed and both entries' hashes, so a
/// pair plays the same episodes whatever else is in the tournament.
pub fn pair_seed(seed: u64, a: &str, b: &str) -> u64 {
    let d = Sha256::new()
        .chain_update(a.as_bytes())
        .chain_update(b"/")
        .chain_update(b.as_bytes())
        .finalize();
    derive_seed(
        seed,
        u64::from_le_bytes(d[..8].try_into().expect("8 bytes")),
    )
}

/// One scheduled chunk: the pair (indices into the entries) and the chunk number.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Item {
    pub p1: usize,
    pub p2: usize,
    pub chunk: u64,
}

/// Every ordered pair of entries that fit player 1 and player 2, never an entry against
/// itself, each in `ceil(episodes / chunk)` chunks: the schedule, in order.
pub fn schedule(entries: &[Entry], cfg: &TournamentConfig) -> Vec<Item> {
    let chunks = cfg.episodes.div_ceil(cfg.chunk_len());
    let ok = |e: &Entry, s: u8| e.guest.is_some() && e.sides.contains(&s);
    let mut out = Vec::new();
    for (i, a) in entries.iter().enumerate() {
        for (j, b) in entries.iter().enumerate() {
            if i != j && ok(a, 1) && ok(b, 2) {
                out.extend((0..chunks).map(|chunk| Item {
                    p1: i,
                    p2: j,
                    chunk,
                }));
            }
        }
    }
    out
}

/// One side of a chunk: the entry's id, file name (its faults name it) and sha256 (its guest
/// is found by the hash).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Seat {
    pub id: i64,
    pub name: String,
    pub sha256: String,
}

/// One chunk of a pair's episodes as a unit of work: everything its result depends on.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ChunkWork {
    /// The game's registry description.
    pub game: String,
    pub p1: Seat,
    pub p2: Seat,
    pub chunk: u64,
    /// The tournament's settings, the chunk length resolved.
    pub config: TournamentConfig,
}

impl Work for ChunkWork {
    const KIND: &'static str = "tournament-chunk";
    type Output = ChunkResult;

    fn run(&self, resources: &dyn Resources) -> Result<ChunkResult> {
        let game = resources.game(&self.game)?;
        let guest = |seat: &Seat| {
            resources
                .guest(
                    &seat.sha256,
                    &seat.name,
                    self.config.metering.mode(),
                    &self.config.limits,
                )
                .map_err(|e| one_line(&format!("{e:#}"), 300))
        };
        let (ga, gb) = (guest(&self.p1), guest(&self.p2));
        Ok(play_chunk(
            game.as_ref(),
            [(&self.p1, &ga), (&self.p2, &gb)],
            self.chunk,
            &self.config,
        ))
    }
}

/// Plays one chunk. An episode in which an entry faults is forfeited by it (the other
/// wins), and the entry gets a fresh instance for the next episode. An entry whose guest
/// could not be had (`Err`) faults in every episode it starts.
fn play_chunk(
    game: &dyn Game,
    seats: [(&Seat, &Result<Guest, String>); 2],
    chunk: u64,
    cfg: &TournamentConfig,
) -> ChunkResult {
    let [(a, ga), (b, gb)] = seats;
    let spec = game.spec().clone();
    let seed = pair_seed(cfg.seed, &a.sha256, &b.sha256);
    let start = chunk * cfg.chunk_len();
    let end = (start + cfg.chunk_len()).min(cfg.episodes);
    let mut g = game.boxed_clone();
    let mut r = ChunkResult::default();
    let fresh = |guest: &Result<Guest, String>, side: usize| -> Tracked {
        match guest
            .as_ref()
            .map_err(|e| e.clone())
            .and_then(|g| fitted(g, &spec, side).map_err(|e| one_line(&format!("{e:#}"), 300)))
        {
            Ok(p) => Tracked {
                inner: p,
                failed: None,
            },
            Err(e) => Tracked {
                inner: Box::new(Broken),
                failed: Some(e),
            },
        }
    };
    let (mut x, mut y) = (fresh(ga, 0), fresh(gb, 1));
    let cap = u64::from(cfg.max_faults.max(1));
    let charged = |r: &ChunkResult, id: i64| r.faults.iter().filter(|f| f.1 == id).count() as u64;
    for ep in start..end {
        r.episodes += 1;
        // An entry that used up its faults in this chunk forfeits the rest of it unplayed.
        let (out_a, out_b) = (charged(&r, a.id) >= cap, charged(&r, b.id) >= cap);
        if out_a || out_b {
            r.forfeits += 1;
            match (out_a, out_b) {
                (true, false) => r.p2_wins += 1,
                (false, true) => r.p1_wins += 1,
                _ => r.draws += 1,
            }
            continue;
        }
        let played = if x.failed.is_some() || y.failed.is_some() {
            Err(anyhow::anyhow!("could not start"))
        } else {
            play_episode(
                g.as_mut(),
                [&mut x, &mut y],
                derive_seed(seed, ep),
                &mut |_| {},
            )
        };
        match played {
            Ok(res) => {
                match res.outcome {
                    Outcome::Player1Wins => r.p1_wins += 1,
                    Outcome::Player2Wins => r.p2_wins += 1,
                    Outcome::Draw => r.draws += 1,
                }
                r.p1_return_sum += res.returns[0];
                r.p1_return_sq += res.returns[0] * res.returns[0];
            }
            Err(_) => {
                r.forfeits += 1;
                match (x.failed.take(), y.failed.take()) {
                    (Some(why), _) => {
                        r.p2_wins += 1;
                        r.faults.push((ep, a.id, why));
                        x = fresh(ga, 0);
                    }
                    (None, Some(why)) => {
                        r.p1_wins += 1;
                        r.faults.push((ep, b.id, why));
                        y = fresh(gb, 1);
                    }
                    // Not an entry's fault (the game itself): a draw, no one charged.
                    (None, None) => r.draws += 1,
                }
                // A fresh game: the failed episode may have left it mid-way.
                g = game.boxed_clone();
            }
        }
    }
    r
}

/// A stand-in for an entry that could not even be instantiated (its fault is recorded).
struct Broken;

impl Player for Broken {
    fn label(&self) -> String {
        "broken".into()
    }
    fn reset(&mut self, _: u64) -> Result<(), GuestError> {
        Ok(())
    }
    fn act(&mut self, _: &[f32]) -> Result<Distribution, GuestError> {
        Ok(Distribution::Categorical { logits: vec![0.0] })
    }
    fn observe(&mut self, _: f32, _: Option<&Action>, _: bool) -> Result<(), GuestError> {
        Ok(())
    }
}

/// A disqualified entry's chunk: every episode a forfeit (both disqualified: draws).
fn forfeited(item: Item, dq: &HashSet<usize>, cfg: &TournamentConfig) -> ChunkResult {
    let start = item.chunk * cfg.chunk_len();
    let n = (start + cfg.chunk_len()).min(cfg.episodes) - start;
    let (a, b) = (dq.contains(&item.p1), dq.contains(&item.p2));
    ChunkResult {
        episodes: n,
        p1_wins: if b && !a { n } else { 0 },
        p2_wins: if a && !b { n } else { 0 },
        draws: if a && b { n } else { 0 },
        forfeits: n,
        ..ChunkResult::default()
    }
}

/// Runs the schedule against the store: chunks already stored are kept (and their faults
/// counted); the rest are played a window at a time on the current rayon pool, and each is
/// committed in schedule order as soon as its window is done. Disqualification follows the
/// faults in schedule order, so it does not depend on the thread count. `progress` is called
/// with the number of chunks done.
/// What a run did, for benchmarks.
#[derive(Clone, Copy, Debug, Default)]
pub struct RunStats {
    /// Chunks played (not taken from the store, not forfeited unplayed).
    pub chunks_played: u64,
    /// Episodes in them.
    pub episodes_played: u64,
    /// Time spent committing to the store, in seconds.
    pub store_seconds: f64,
    /// The whole schedule's wall time (entries loaded before), in seconds.
    pub seconds: f64,
}

pub fn run(
    game_name: &str,
    entries: &[Entry],
    cfg: &TournamentConfig,
    store: &mut Store,
    backend: &Backend,
    window: usize,
    progress: &mut dyn FnMut(u64),
) -> Result<RunStats> {
    let mut stats = RunStats::default();
    let started = std::time::Instant::now();
    let items = schedule(entries, cfg);
    let stored: std::collections::HashMap<crate::store::ChunkKey, ChunkResult> =
        store.chunks()?.into_iter().collect();
    let key = |it: &Item| (entries[it.p1].id, entries[it.p2].id, it.chunk);
    let seat = |e: &Entry| Seat {
        id: e.id,
        name: e.name.clone(),
        sha256: e.sha256.clone(),
    };
    let mut faults = vec![0u32; entries.len()];
    let mut dq: HashSet<usize> = HashSet::new();
    let window = window.max(1);
    let mut done = 0u64;
    let mut i = 0;
    while i < items.len() {
        let end = (i + window).min(items.len());
        let batch = &items[i..end];
        // Play what is neither stored nor certain to be forfeited.
        let todo: Vec<usize> = (0..batch.len())
            .filter(|&k| {
                let it = &batch[k];
                !(stored.contains_key(&key(it)) || dq.contains(&it.p1) || dq.contains(&it.p2))
            })
            .collect();
        let work: Vec<ChunkWork> = todo
            .iter()
            .map(|&k| ChunkWork {
                game: game_name.to_string(),
                p1: seat(&entries[batch[k].p1]),
                p2: seat(&entries[batch[k].p2]),
                chunk: batch[k].chunk,
                config: cfg.clone(),
            })
            .collect();
        let mut played: Vec<Option<ChunkResult>> = vec![None; batch.len()];
        for (k, answer) in todo.iter().zip(backend.run_all(&work)?) {
            played[*k] = Some(answer.map_err(|e| {
                anyhow::anyhow!("a chunk could not be played (not an entry's fault): {e}")
            })?);
        }
        let mut commit: Vec<(crate::store::ChunkKey, ChunkResult)> = Vec::new();
        for (it, result) in batch.iter().zip(played) {
            let r = match stored.get(&key(it)) {
                Some(r) => r.clone(),
                None => {
                    let r = if dq.contains(&it.p1) || dq.contains(&it.p2) {
                        forfeited(*it, &dq, cfg)
                    } else {
                        stats.chunks_played += 1;
                        let r = result.expect("played");
                        stats.episodes_played += r.episodes;
                        r
                    };
                    commit.push((key(it), r.clone()));
                    r
                }
            };
            for (_, entry, _) in &r.faults {
                if let Some(ix) = entries.iter().position(|e| e.id == *entry) {
                    faults[ix] += 1;
                    if faults[ix] >= cfg.max_faults.max(1) {
                        dq.insert(ix);
                    }
                }
            }
            done += 1;
        }
        // The window's new chunks, in one transaction.
        let t = std::time::Instant::now();
        let refs: Vec<(crate::store::ChunkKey, &ChunkResult)> =
            commit.iter().map(|(k, r)| (*k, r)).collect();
        store.put_chunks(&refs)?;
        stats.store_seconds += t.elapsed().as_secs_f64();
        progress(done);
        i = end;
    }
    stats.seconds = started.elapsed().as_secs_f64();
    Ok(stats)
}
