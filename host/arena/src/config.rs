//! The tournament's config file (TOML): entries, budgets, episodes and the fault policy.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use patrol_runtime::{Limits, Mode};
use serde::{Deserialize, Serialize};

/// Everything a tournament's results depend on, but the entries' bytes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TournamentConfig {
    /// The folder of entries (every `*.wasm` in it, in name order); `--entries` overrides.
    pub entries: Option<PathBuf>,
    /// Episodes per ordered pair (entry A as player 1 against entry B as player 2).
    pub episodes: u64,
    /// Episodes per chunk: the unit of work and of the result store's commits. Each chunk
    /// starts both entries from fresh instances. Unset: [`TournamentConfig::default_chunk`]
    /// for the game (1,000 episodes of a one-step game, 100 of any other).
    pub chunk: Option<u64>,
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

impl Metering {
    /// The runtime mode that meters this way.
    pub fn mode(self) -> Mode {
        match self {
            Metering::Fuel => Mode::Fuel,
            Metering::Timed => Mode::Timed,
        }
    }
}

impl Default for TournamentConfig {
    fn default() -> Self {
        TournamentConfig {
            entries: None,
            episodes: 100,
            chunk: None,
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

    /// The chunk a game gets when the config sets none. A chunk's fixed cost is two fresh
    /// instances of bots (instantiation, `set-params`, `fit`, and the page faults of a reset
    /// memory: about 150 µs here), which is 15% of 100 one-step episodes but nothing beside
    /// 100 episodes of a physics game; `patrol bench tournament` measured the one-step
    /// round robin 1.35x faster at 1,000 than at 100, and scaling from 1 to 2 threads
    /// 1.7x → 1.9x.
    pub fn default_chunk(max_steps: u32) -> u64 {
        if max_steps <= 1 { 1000 } else { 100 }
    }

    /// This config with its unset chunk filled in for a game whose episodes last at most
    /// `max_steps` steps (what a tournament runs with, stores and reports).
    pub fn resolved(&self, max_steps: u32) -> TournamentConfig {
        TournamentConfig {
            chunk: Some(self.chunk.unwrap_or_else(|| Self::default_chunk(max_steps))),
            ..self.clone()
        }
    }

    /// Episodes per chunk (the default chunk of a multi-step game if unresolved).
    pub fn chunk_len(&self) -> u64 {
        self.chunk.unwrap_or(100)
    }

    pub fn check(&self) -> Result<()> {
        if self.episodes == 0 || self.episodes > MAX_EPISODES {
            bail!(
                "episodes must be 1 to {MAX_EPISODES}, not {}",
                self.episodes
            );
        }
        if let Some(chunk) = self.chunk
            && (chunk == 0 || chunk > MAX_EPISODES)
        {
            bail!("chunk must be 1 to {MAX_EPISODES}, not {chunk}");
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_unset_chunk_follows_the_games_horizon_and_a_set_one_is_kept() {
        let unset = TournamentConfig::default();
        assert_eq!(unset.resolved(1).chunk, Some(1000));
        assert_eq!(unset.resolved(1000).chunk, Some(100));
        let set = TournamentConfig {
            chunk: Some(7),
            ..TournamentConfig::default()
        };
        assert_eq!(set.resolved(1).chunk, Some(7));
        let toml: TournamentConfig = toml::from_str("chunk = 0").unwrap();
        assert!(
            toml.check()
                .unwrap_err()
                .to_string()
                .contains("chunk must be 1")
        );
    }
}
