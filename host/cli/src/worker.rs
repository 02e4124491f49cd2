//! `patrol worker` and the `--nats` flags shared by the commands that can use workers.

use std::time::Duration;

use anyhow::{Result, bail};
use clap::Args;
use patrol_dist::{Coordinator, DistLimits, NatsOptions};

use crate::commands::{default_cache_dir, parse_threads, runtime_for};

/// How a command reaches the workers (`--nats`).
#[derive(Args, Clone, Debug, Default)]
pub struct NatsArgs {
    /// Play the episodes on `patrol worker`s through this NATS server (JetStream on), e.g.
    /// nats://127.0.0.1:4222 (tls://... requires TLS). Credentials from PATROL_NATS_TOKEN or
    /// PATROL_NATS_NKEY, a CA from PATROL_NATS_CA. Results are the same as without it.
    #[arg(long, value_name = "URL")]
    pub nats: Option<String>,
}

impl NatsArgs {
    /// A coordinator if `--nats` was given.
    pub fn coordinator(&self) -> Result<Option<Coordinator>> {
        match &self.nats {
            None => Ok(None),
            Some(url) => Ok(Some(Coordinator::connect(nats_options(url)?)?)),
        }
    }

    /// A coordinator for items that name the game by `description`, which workers load
    /// themselves: one that names a file of this machine is refused.
    pub fn coordinator_for(&self, description: &str) -> Result<Option<Coordinator>> {
        if self.nats.is_some() && description.contains("file=") {
            bail!(
                "--nats: the workers load the game from its description and cannot read `{}`'s \
                 file; give the game inline (e.g. matrix(payoff=[[1,-1],[-1,1]])) or run \
                 without --nats",
                description.escape_debug()
            );
        }
        self.coordinator()
    }
}

/// The options for a URL, checked.
fn nats_options(url: &str) -> Result<NatsOptions> {
    if !(url.starts_with("nats://") || url.starts_with("tls://")) {
        bail!(
            "--nats wants a URL such as nats://127.0.0.1:4222 or tls://host:4222, not `{}`",
            url.escape_debug()
        );
    }
    Ok(NatsOptions::from_env(url))
}

#[derive(Args)]
pub struct WorkerArgs {
    /// The NATS server (JetStream on), e.g. nats://127.0.0.1:4222. Credentials from
    /// PATROL_NATS_TOKEN or PATROL_NATS_NKEY, a CA from PATROL_NATS_CA.
    #[arg(long, value_name = "URL")]
    pub nats: String,
    /// Items run at once, 1 to 256 (default: all cores).
    #[arg(long, value_parser = parse_threads)]
    pub threads: Option<usize>,
    /// Stop after this many items.
    #[arg(long)]
    pub max_items: Option<u64>,
    /// Seconds an item may go without word before the server redelivers it (used when this
    /// worker is the first to create the workers' consumer; default 30).
    #[arg(long, value_name = "SECONDS")]
    pub ack_wait: Option<u64>,
    /// The largest work item this worker takes, in bytes (default 1 MiB).
    #[arg(long, value_name = "BYTES")]
    pub max_item_bytes: Option<usize>,
}

pub fn worker(a: WorkerArgs) -> Result<()> {
    let threads = patrol_learn::bounds::threads(a.threads, "--threads")?;
    let mut nats = nats_options(&a.nats)?;
    let defaults = DistLimits::default();
    let max_item_bytes = match a.max_item_bytes {
        Some(0) => bail!("--max-item-bytes must be at least 1"),
        Some(b) => b,
        None => defaults.max_item_bytes,
    };
    nats.limits = DistLimits {
        ack_wait: match a.ack_wait {
            Some(0) => bail!("--ack-wait must be at least 1 second"),
            Some(s) if s > 3600 => bail!("--ack-wait must be at most 3600 seconds, not {s}"),
            Some(s) => Duration::from_secs(s),
            None => defaults.ack_wait,
        },
        ..defaults
    };
    let cache = default_cache_dir();
    let stats = patrol_dist::worker::run(
        &nats,
        patrol_dist::WorkerOptions {
            threads,
            max_items: a.max_items,
            max_item_bytes,
            runtime: Box::new(move |mode| runtime_for(mode, threads, cache.clone())),
        },
    )?;
    eprintln!(
        "worker: {} item(s) answered, {} rejected, {} redelivered to it",
        stats.items, stats.rejected, stats.redelivered
    );
    Ok(())
}

/// Offers a guest loaded from `source` (a file or `builtin:NAME`) to the workers: its bytes,
/// checked against the hash it was loaded with. Returns how work items name it.
pub fn offer(
    coordinator: &Coordinator,
    source: &str,
    guest: &patrol_runtime::Guest,
) -> Result<patrol_learn::work::GuestRef> {
    use anyhow::Context;
    use patrol_learn::work::Remote;
    use sha2::Digest;
    let bytes = match source.strip_prefix("builtin:") {
        Some(name) => crate::commands::builtin_bytes(name)?.to_vec(),
        None => std::fs::read(source).with_context(|| format!("cannot read `{source}`"))?,
    };
    let sha = hex::encode(sha2::Sha256::digest(&bytes));
    if sha != guest.sha256() {
        bail!("`{source}` changed while it was in use: run the command again");
    }
    coordinator.offer_guest(&sha, &bytes)?;
    Ok(patrol_learn::work::GuestRef {
        sha256: sha,
        name: source.to_string(),
    })
}

/// The two guests of a match (player 1, player 2), loaded from these sources, offered to the
/// workers of `coordinator` for a match there in `mode` with `limits`.
pub fn remote_match<'a>(
    coordinator: &'a Coordinator,
    game: &'a str,
    players: [(&str, &patrol_runtime::Guest); 2],
    mode: patrol_runtime::Mode,
    limits: patrol_runtime::Limits,
) -> Result<patrol_learn::matches::RemoteMatch<'a>> {
    let [a, b] = players.map(|(source, guest)| offer(coordinator, source, guest));
    Ok(patrol_learn::matches::RemoteMatch {
        workers: patrol_learn::solvers::Workers {
            remote: coordinator,
            game,
            sides_at_once: true,
        },
        players: [a?, b?],
        mode,
        limits,
    })
}
