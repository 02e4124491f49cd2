//! `patrol tournament`: a thin front to `patrol_arena`.

use std::path::PathBuf;

use anyhow::{Result, bail};
use clap::Args;
use patrol_arena::{TournamentConfig, TournamentOptions};
use patrol_learn::bounds;

use crate::commands::{default_cache_dir, parse_threads, runtime_for};

#[derive(Args)]
pub struct TournamentArgs {
    /// The game, as a registry description.
    #[arg(long)]
    pub game: String,
    /// The folder of entries: every `*.wasm` in it (default: the config's `entries`).
    #[arg(long)]
    pub entries: Option<PathBuf>,
    /// Episodes per ordered pair (overrides the config's).
    #[arg(long)]
    pub episodes: Option<u64>,
    /// The tournament's folder: tournament.sqlite, report.json, report.md, report.html.
    #[arg(long)]
    pub out: PathBuf,
    /// The config (TOML): entries, episodes, chunk, seed, max_faults, metering, limits.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Worker threads, 1 to 256 (results do not depend on it).
    #[arg(long, value_parser = parse_threads)]
    pub threads: Option<usize>,
    /// The seed (overrides the config's).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Discard a finished tournament, or another tournament's store, in --out.
    #[arg(long)]
    pub force: bool,
    #[command(flatten)]
    pub nats: crate::worker::NatsArgs,
}

pub fn tournament(a: TournamentArgs) -> Result<()> {
    let mut cfg = match &a.config {
        Some(p) => TournamentConfig::read(p)?,
        None => TournamentConfig::default(),
    };
    if let Some(e) = a.episodes {
        cfg.episodes = e;
    }
    if let Some(s) = a.seed {
        cfg.seed = s;
    }
    let entries = match a.entries.clone().or_else(|| cfg.entries.clone()) {
        Some(e) => e,
        None => bail!("give the entries' folder with --entries DIR (or `entries` in the config)"),
    };
    // What the results depend on: not where the entries are.
    cfg.entries = None;
    cfg.check()?;
    let threads = bounds::threads(a.threads, "--threads")?;
    let game = patrol_games::load_game(&a.game)?;
    let runtime = runtime_for(cfg.metering.mode(), threads, default_cache_dir())?;
    let coordinator = a.nats.coordinator()?;
    let opts = TournamentOptions {
        game: game.as_ref(),
        game_name: a.game.clone(),
        entries,
        out: a.out.clone(),
        config: cfg,
        force: a.force,
        threads,
        remote: coordinator
            .as_ref()
            .map(|c| c as &dyn patrol_learn::work::Remote),
    };
    let pb = crate::train::bar(0, "tournament");
    let report = patrol_arena::run(&runtime, &opts, &mut |done, total| {
        pb.set_length(total);
        pb.set_position(done);
    })?;
    pb.finish_and_clear();
    let ok = report.entries.iter().filter(|e| e.status == "ok").count();
    let dq = report.entries.iter().filter(|e| e.disqualified).count();
    eprintln!(
        "tournament on {}: {} entries ({ok} playing, {} rejected, {dq} disqualified), {} \
         pairs; wrote {}",
        a.game,
        report.entries.len(),
        report.entries.len() - ok,
        report.table.len(),
        a.out.display()
    );
    Ok(())
}
