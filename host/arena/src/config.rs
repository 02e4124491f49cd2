//! The tournament's config file (TOML): entries, budgets, episodes and the fault policy.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use patrol_runtime::Limits;
use serde::{Deserialize, Serialize};

/// Everything a tournament's results depend on, but the entries' bytes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TournamentConfig {
    /// The folder of entries (every `*.wasm` in it, in name order); `--entries` overrides.
    pub entries: Option<PathBuf>,
    /// Episodes per ordered pair (entry A as player 1 against entry B as player 2).
    pub episodes: u64,
    /// Episodes per chunk: the unit of work and of the result store's commits.
    pub chunk: u64,
    pub seed: u64,
    /// Faults (traps, fuel or time out, memory cap, a wrong answer) after which an entry is
    /// disqualified: its later episodes are forfeits. Counted in schedule order.
    pub max_faults: u32,
    /// How entries are metered: `fuel` (reproducible: faults do not depend on the machine) or
    /// `timed` (a wall-clock budget per call: faults depend on the machine's speed).
    pub metering: Metering,
    /// Per-move budgets and sizes (the runtime's [`Limits`]; unset fields take its
    /// defaults).
    pub limits: Limits,
}

/// How entries' calls are bounded.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Metering {
    Fuel,
    Timed,
}

impl Default for TournamentConfig {
    fn default() -> Self {
        TournamentConfig {
            entries: None,
            episodes: 100,
            chunk: 100,
            seed: 0,
            max_faults: 3,
            metering: Metering::Fuel,
            limits: Limits::default(),
        }
    }
}

/// The most episodes per pair and per chunk.
pub const MAX_EPISODES: u64 = 1_000_000;

impl TournamentConfig {
    /// Reads a config file (TOML), refusing unknown fields.
    pub fn read(path: &std::path::Path) -> Result<TournamentConfig> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read the tournament config `{}`", path.display()))?;
        let cfg: TournamentConfig = toml::from_str(&text).map_err(|e| {
            anyhow::anyhow!(
                "the tournament config `{}`: {}",
                path.display(),
                e.to_string().replace('\n', " ")
            )
        })?;
        cfg.check()?;
        Ok(cfg)
    }

    pub fn check(&self) -> Result<()> {
        if self.episodes == 0 || self.episodes > MAX_EPISODES {
            bail!(
                "episodes must be 1 to {MAX_EPISODES}, not {}",
                self.episodes
            );
        }
        if self.chunk == 0 || self.chunk > MAX_EPISODES {
            bail!("chunk must be 1 to {MAX_EPISODES}, not {}", self.chunk);
        }
        Ok(())
    }
}
