//! The host's bounds on what it is asked to run: checked up front, before a thread is started
//! or a buffer allocated, so an impossible request is one clear error instead of an abort on
//! allocation or a panic deep inside a run. Each bound is far above what the paper's
//! experiments use and well inside what one machine can hold.

use anyhow::{Result, bail};

/// Worker threads a match, a training run or an experiment may ask for (256). Each match
/// worker holds two guest instances of the runtime's pool ([`pool_instances_for`]), and each
/// pooled instance reserves address space for its memories up front: 256 threads reserve a
/// few TiB of the 128 TiB a 64-bit process has. Far more threads than cores only adds
/// switching; results never depend on the count.
pub const MAX_THREADS: usize = 256;

/// Episodes one match or one value estimate may play (10^12). Results are folded chunk by
/// chunk, so memory does not grow with the count; the bound keeps every count exact in an
/// `f64` (exact to 2^53 ≈ 9·10^15) and the steps played countable in a `u64` for episodes of
/// up to a million steps. 10^12 episodes of a one-step game take days on one core.
pub const MAX_EPISODES: u64 = 1_000_000_000_000;

/// Rows of one rollout batch, `envs × steps_per_env` (2^21 = 2,097,152; the paper's largest
/// batch, MuJoCo's, is 560k). A row holds the observation twice (raw and normalised), the
/// action, its log-probability, reward, value, advantage and return: at 380 observation
/// values 2^21 rows are ~6.5 GB.
pub const MAX_BATCH_ROWS: usize = 1 << 21;

/// Policy pairs `K` PATROL may keep (256; the paper uses 2). The value table has `K²` cells
/// of `M` episodes each, and every pair holds two learners with their Adam states.
pub const MAX_PAIRS: usize = 256;

/// Fixed opponents (`anchors`) a PATROL run may add to its populations (64). Each is a
/// sandboxed guest played against every learner of the other side at each refit.
pub const MAX_ANCHORS: usize = 64;

/// Iterations `I` of one run (10^9). Each iteration is at least one PPO update, so a run this
/// long would take years; the bound keeps the budgets `I · K · l` far from overflowing.
pub const MAX_ITERATIONS: usize = 1_000_000_000;

/// Runs of one experiment, games × methods × seeds (10^6; Experiment I is 7 × 7 × 4 = 196).
/// Each run's settings and record are held in memory.
pub const MAX_RUNS: u64 = 1_000_000;

/// The thread count for `requested` (or all cores for `None`), refused above
/// [`MAX_THREADS`] or at 0. `what` names the setting in the error.
pub fn threads(requested: Option<usize>, what: &str) -> Result<usize> {
    match requested {
        Some(0) => bail!("{what} is 0; give at least 1 thread"),
        Some(n) if n > MAX_THREADS => bail!(
            "{what} is {n}, more than the maximum of {MAX_THREADS} threads; give at most \
             {MAX_THREADS} (this machine has {} cores)",
            cores()
        ),
        Some(n) => Ok(n),
        None => Ok(cores().min(MAX_THREADS)),
    }
}

/// The cores this process may use (1 if unknown).
pub fn cores() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// Guest instances a runtime's pool must hold for `threads` match workers: two per worker
/// (one per side), plus two for the checks made before the workers start.
pub fn pool_instances_for(threads: usize) -> u32 {
    let n = threads.min(MAX_THREADS) as u32;
    2 * n + 2
}

/// `episodes` refused at 0 or above [`MAX_EPISODES`]; `what` names the setting.
pub fn episodes(episodes: u64, what: &str) -> Result<u64> {
    if episodes == 0 {
        bail!("{what} is 0; give at least 1 episode");
    }
    if episodes > MAX_EPISODES {
        bail!(
            "{what} is {episodes}, more than the maximum of {MAX_EPISODES} (10^12) episodes; \
             split the work into several runs with different seeds"
        );
    }
    Ok(episodes)
}

/// The rows of a batch of `envs` environments of `steps_per_env` steps each, refused when
/// the product overflows or exceeds [`MAX_BATCH_ROWS`]; `what` names the config section.
pub fn batch_rows(envs: usize, steps_per_env: usize, what: &str) -> Result<usize> {
    match envs.checked_mul(steps_per_env) {
        Some(rows) if rows <= MAX_BATCH_ROWS => Ok(rows),
        _ => bail!(
            "{what}.envs × {what}.steps_per_env is {envs} × {steps_per_env}, more than the \
             maximum batch of {MAX_BATCH_ROWS} rows; use fewer environments or steps"
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bounds_refuse_zero_and_too_much_and_accept_the_rest() {
        assert_eq!(threads(Some(40), "--threads").unwrap(), 40);
        assert!(threads(None, "--threads").unwrap() >= 1);
        let e = threads(Some(10_000), "--threads").unwrap_err().to_string();
        assert!(e.contains("--threads is 10000") && e.contains("256"), "{e}");
        assert!(threads(Some(0), "x").is_err());
        assert_eq!(episodes(MAX_EPISODES, "e").unwrap(), MAX_EPISODES);
        assert!(episodes(u64::MAX, "e").is_err() && episodes(0, "e").is_err());
        assert_eq!(batch_rows(8, 1024, "ppo").unwrap(), 8192);
        let e = batch_rows(usize::MAX, 2, "ppo").unwrap_err().to_string();
        assert!(e.contains("ppo.envs × ppo.steps_per_env"), "{e}");
        assert!(batch_rows(MAX_BATCH_ROWS, 2, "ppo").is_err());
        assert_eq!(pool_instances_for(40), 82);
    }
}
