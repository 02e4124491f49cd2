//! # patrol-arena
//!
//! Tournaments of untrusted entries (`patrol tournament`): every entry plays every seat it
//! fits against every other entry, in a round robin reproducible from the seed and the same
//! at any thread count; results go to an SQLite store ([`store`]) chunk by chunk, so a
//! tournament killed at any moment resumes where it stopped, loses nothing and counts
//! nothing twice; a hostile entry forfeits the episodes it breaks and, after
//! `max_faults`, is disqualified ([`tournament`]); the report ([`report`]) has the
//! cross-play table, ratings and faults as JSON, Markdown and HTML.
//!
//! The runtime never depends on this crate (nor on SQLite).

pub mod config;
pub mod report;
pub mod store;
pub mod tournament;

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use patrol_games::Game;
use patrol_learn::output::write_atomic;
use patrol_learn::work::{Backend, Remote, Resources};
use patrol_runtime::{Guest, Limits, Mode, Runtime};
use serde_json::json;

pub use config::{Metering, TournamentConfig};
pub use report::Report;

/// The files a tournament writes into its folder besides the store.
pub const REPORT_FILES: [&str; 3] = ["report.json", "report.md", "report.html"];

/// What to run.
pub struct TournamentOptions<'a> {
    pub game: &'a dyn Game,
    /// The game's registry description (as given).
    pub game_name: String,
    pub entries: PathBuf,
    pub out: PathBuf,
    pub config: TournamentConfig,
    pub force: bool,
    /// Worker threads (results do not depend on it).
    pub threads: usize,
    /// Play the chunks on these workers instead of here (results do not depend on it).
    pub remote: Option<&'a dyn Remote>,
}

/// The entries' guests and the game, for chunks played in this process.
struct Here {
    game: std::sync::Mutex<Box<dyn Game>>,
    guests: std::collections::HashMap<String, Guest>,
}

impl Resources for Here {
    fn guest(&self, sha256: &str, _: &str, _: Mode, _: &Limits) -> Result<Guest> {
        // Loaded with its name, the tournament's mode and limits: all its chunks name.
        self.guests
            .get(sha256)
            .cloned()
            .ok_or_else(|| anyhow::anyhow!("no entry has the sha256 {sha256}"))
    }

    fn game(&self, _: &str) -> Result<Box<dyn Game>> {
        Ok(self
            .game
            .lock()
            .expect("no panics while cloning")
            .boxed_clone())
    }
}

/// Chunks a remote backend gets at once: enough to keep many workers busy.
const REMOTE_WINDOW: usize = 512;

/// Runs (or resumes) a tournament and writes its report. See the crate docs.
pub fn run(
    runtime: &Runtime,
    o: &TournamentOptions,
    progress: &mut (dyn FnMut(u64, u64) + Send),
) -> Result<Report> {
    Ok(run_with_stats(runtime, o, progress)?.0)
}

/// As [`run`], with what the run did (chunks played, the store's time).
pub fn run_with_stats(
    runtime: &Runtime,
    o: &TournamentOptions,
    progress: &mut (dyn FnMut(u64, u64) + Send),
) -> Result<(Report, tournament::RunStats)> {
    o.config.check()?;
    // What runs, is stored (a resume compares it) and is reported: the chunk filled in.
    let config = o.config.resolved(o.game.spec().max_steps);
    let entries = tournament::load_entries(runtime, &o.entries, &config.limits, o.game)?;
    let args = json!({
        "game": o.game_name,
        "config": config,
        "entries": entries.iter().map(|e| json!([e.name, e.sha256])).collect::<Vec<_>>(),
    })
    .to_string();
    let db = o.out.join(store::DB_FILE);
    if db.exists() {
        let s = store::Store::open(&o.out)?;
        let old = s.meta("args")?;
        let finished = s.meta("finished")?.is_some();
        drop(s);
        let why = if old.as_deref() != Some(args.as_str()) {
            Some(format!(
                "`{}` holds another tournament (other entries, game or settings): it is not \
                 merged",
                o.out.display()
            ))
        } else if finished {
            Some(format!("`{}` holds a finished tournament", o.out.display()))
        } else {
            None
        };
        if let Some(why) = why {
            if !o.force {
                bail!("{why}; pass --force to discard it and start again, or choose another --out");
            }
            for name in [
                store::DB_FILE,
                "tournament.sqlite-wal",
                "tournament.sqlite-shm",
            ]
            .iter()
            .chain(REPORT_FILES.iter())
            {
                let p = o.out.join(name);
                if p.exists() {
                    std::fs::remove_file(&p)
                        .with_context(|| format!("cannot remove `{}`", p.display()))?;
                }
            }
        }
    } else if o.out.exists()
        && std::fs::read_dir(&o.out).map_or(true, |mut d| d.next().is_some())
        && !o.force
    {
        bail!(
            "`{}` exists and is not a tournament's folder (no {}); choose another --out",
            o.out.display(),
            store::DB_FILE
        );
    }
    std::fs::create_dir_all(&o.out)
        .with_context(|| format!("cannot create `{}`", o.out.display()))?;
    let mut st = store::Store::open(&o.out)?;
    if st.meta("args")?.is_none() {
        st.put_entries(&entries.iter().map(|e| e.stored()).collect::<Vec<_>>())?;
        st.set_meta("args", &args)?;
    }
    let total = tournament::schedule(&entries, &config).len() as u64;
    let here = Here {
        game: std::sync::Mutex::new(o.game.boxed_clone()),
        guests: entries
            .iter()
            .filter_map(|e| e.guest.clone().map(|g| (e.sha256.clone(), g)))
            .collect(),
    };
    let cfg = &config;
    let game_name = o.game_name.as_str();
    let stats = match o.remote {
        Some(remote) => {
            offer_entries(remote, &o.entries, &entries)?;
            tournament::run(
                game_name,
                &entries,
                cfg,
                &mut st,
                &Backend::Remote(remote),
                REMOTE_WINDOW,
                &mut |d| progress(d, total),
            )?
        }
        None => rayon::ThreadPoolBuilder::new()
            .num_threads(o.threads.max(1))
            .build()
            .context("cannot start the worker threads")?
            .install(|| {
                tournament::run(
                    game_name,
                    &entries,
                    cfg,
                    &mut st,
                    &Backend::Local(&here),
                    rayon::current_num_threads() * 16,
                    &mut |d| progress(d, total),
                )
            })?,
    };
    let exploitability = toy_exploitability(o, &entries);
    let mut report = report::build(
        &o.game_name,
        &config,
        &st.entries()?,
        &st.chunks()?,
        &exploitability,
    );
    write_replays(o, &entries, &mut report)?;
    write_reports(&o.out, &report)?;
    st.set_meta("finished", "1")?;
    Ok((report, stats))
}

/// Gives the workers every playing entry's bytes, read again and checked against the hash
/// the tournament loaded.
fn offer_entries(remote: &dyn Remote, dir: &Path, entries: &[tournament::Entry]) -> Result<()> {
    use sha2::{Digest, Sha256};
    for e in entries.iter().filter(|e| e.guest.is_some()) {
        let path = dir.join(&e.name);
        let bytes =
            std::fs::read(&path).with_context(|| format!("cannot read `{}`", path.display()))?;
        if hex::encode(Sha256::digest(&bytes)) != e.sha256 {
            bail!(
                "`{}` changed while the tournament started: run it again",
                path.display()
            );
        }
        remote.offer_guest(&e.sha256, &bytes)?;
    }
    Ok(())
}

/// Replays are written for tournaments of at most this many playing entries (one page per
/// ordered pair).
pub const MAX_REPLAY_ENTRIES: usize = 24;

/// For games that draw (physics games, the macro simulator) and at most
/// [`MAX_REPLAY_ENTRIES`] playing entries: each pair's first episode as `replays/A-B.html`
/// (entry ids), the same episode the tournament played, linked from the heat map. A pair
/// whose first episode faults gets none.
fn write_replays(
    o: &TournamentOptions,
    entries: &[tournament::Entry],
    report: &mut Report,
) -> Result<()> {
    let playing = entries.iter().filter(|e| e.guest.is_some()).count();
    let mut probe = o.game.boxed_clone();
    probe.reset(0);
    if probe.render_state().is_none()
        || playing > MAX_REPLAY_ENTRIES
        || o.game.spec().max_steps > 20_000
    {
        return Ok(());
    }
    let dir = o.out.join("replays");
    std::fs::create_dir_all(&dir).with_context(|| format!("cannot create `{}`", dir.display()))?;
    let spec = o.game.spec().clone();
    for cell in &mut report.table {
        let (Some(a), Some(b)) = (
            entries.iter().find(|e| e.name == cell.p1),
            entries.iter().find(|e| e.name == cell.p2),
        ) else {
            continue;
        };
        let (Some(ga), Some(gb)) = (&a.guest, &b.guest) else {
            continue;
        };
        let (Ok(mut x), Ok(mut y)) = (
            patrol_learn::matches::fitted(ga, &spec, 0),
            patrol_learn::matches::fitted(gb, &spec, 1),
        ) else {
            continue;
        };
        let seed = patrol_learn::seed::derive_seed(
            tournament::pair_seed(o.config.seed, &a.sha256, &b.sha256),
            0,
        );
        let mut g = o.game.boxed_clone();
        let recorded = patrol_learn::matches::record_episode(
            g.as_mut(),
            &o.game_name,
            [x.as_mut(), y.as_mut()],
            seed,
        );
        if let Ok(Some((mut replay, _))) = recorded {
            replay.players = [a.name.clone(), b.name.clone()];
            let name = format!("replays/{}-{}.html", a.id, b.id);
            write_atomic(
                &o.out.join(&name),
                patrol_games::replay::to_html(&replay).as_bytes(),
            )?;
            cell.replay = Some(name);
        }
    }
    Ok(())
}

fn write_reports(dir: &Path, r: &Report) -> Result<()> {
    write_atomic(
        &dir.join("report.json"),
        serde_json::to_string_pretty(r)?.as_bytes(),
    )?;
    write_atomic(&dir.join("report.md"), r.markdown().as_bytes())?;
    write_atomic(&dir.join("report.html"), r.html().as_bytes())
}

/// Toy games: each entry's exact exploitability on each side it fits (the game's value for
/// that side minus the entry's value against the exact best response).
fn toy_exploitability(o: &TournamentOptions, entries: &[tournament::Entry]) -> Vec<(i64, u8, f64)> {
    let Ok(toy) = patrol_games::toy::load_toy(&o.game_name) else {
        return Vec::new();
    };
    let Ok(nash) = toy.nash() else {
        return Vec::new();
    };
    let mut out = Vec::new();
    for e in entries {
        let Some(g) = &e.guest else { continue };
        for &side in &e.sides {
            let s = usize::from(side - 1);
            let Ok(strategy) = patrol_learn::attack::victim_strategy(g, o.game, s) else {
                continue;
            };
            if let Ok(x) = patrol_learn::attack::exact_values(&toy, None, strategy, s) {
                let value = if s == 0 { nash.value } else { -nash.value };
                out.push((e.id, side, value + x.best_response));
            }
        }
    }
    out
}
