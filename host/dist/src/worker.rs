//! `patrol worker`: pulls work items, runs them, stores each answer, then acknowledges.
//!
//! - A batch of at most `threads` items is pulled at a time and run in parallel; while it
//!   runs, each item's ack wait is extended every third of it, so a long item is not
//!   redelivered while a live worker holds it.
//! - An item that is not a well-formed envelope, or is larger than
//!   [`crate::DistLimits::max_item_bytes`], is logged and terminated (never redelivered); an
//!   item of a kind this build does not know is answered with that error.
//! - SIGTERM or SIGINT: the worker finishes the batch it holds, acknowledges it and stops.
//! - Guests come from the object store by sha256, are checked against it, and are loaded
//!   once per mode and limits (the runtime's compile cache keeps them compiled on disk).

use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{Result, anyhow, bail};
use async_nats::jetstream::{AckKind, Message};
use futures_util::StreamExt;
use patrol_arena::tournament::ChunkWork;
use patrol_games::Game;
use patrol_learn::matches::MatchWork;
use patrol_learn::rollout::RolloutWork;
use patrol_learn::value::EvalWork;
use patrol_learn::work::{Resources, Work, run_json};
use patrol_runtime::{Guest, Limits, Mode, Runtime};
use sha2::{Digest, Sha256};
use tokio::io::AsyncReadExt;

use crate::{Answer, ENVELOPE_VERSION, Envelope, NatsOptions, connect};

/// What runs the items.
pub struct WorkerOptions {
    /// Items run at once.
    pub threads: usize,
    /// Stop after this many items (for tests).
    pub max_items: Option<u64>,
    /// The largest item this worker takes (the stream's own bound, from
    /// [`crate::DistLimits::max_item_bytes`], may be larger when another side made it).
    pub max_item_bytes: usize,
    /// A runtime in the given mode (the CLI's, with its compile cache).
    pub runtime: Box<dyn Fn(Mode) -> Result<Runtime> + Send + Sync>,
}

/// What a worker did.
#[derive(Clone, Copy, Debug, Default)]
pub struct WorkerStats {
    pub items: u64,
    pub rejected: u64,
    pub redelivered: u64,
}

/// Runs every kind of work this build knows.
pub fn dispatch(kind: &str, doc: &str, resources: &dyn Resources) -> Result<String, String> {
    match kind {
        ChunkWork::KIND => run_json::<ChunkWork>(doc, resources),
        EvalWork::KIND => run_json::<EvalWork>(doc, resources),
        RolloutWork::KIND => run_json::<RolloutWork>(doc, resources),
        MatchWork::KIND => run_json::<MatchWork>(doc, resources),
        other => Err(format!(
            "this worker does not know work of kind `{}`: run a `patrol worker` of the \
             coordinator's version",
            other.escape_debug()
        )),
    }
}

/// One line of the worker's log, on stderr.
fn log(msg: &str) {
    let t = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs_f64())
        .unwrap_or(0.0);
    eprintln!("[{t:.3} worker {}] {msg}", std::process::id());
}

/// Guests and games as a worker has them.
struct Held {
    handle: tokio::runtime::Handle,
    store: async_nats::jetstream::object_store::ObjectStore,
    runtime: Box<dyn Fn(Mode) -> Result<Runtime> + Send + Sync>,
    runtimes: Mutex<HashMap<Mode, Runtime>>,
    /// By sha256, name, mode and limits (as JSON).
    guests: Mutex<HashMap<(String, String, Mode, String), Guest>>,
    games: Mutex<HashMap<String, Box<dyn Game>>>,
}

impl Held {
    fn fetch(&self, sha256: &str, max: u64) -> Result<Vec<u8>> {
        crate::check_sha256(sha256)?;
        let bytes = self.handle.block_on(async {
            let obj = self
                .store
                .get(sha256)
                .await
                .map_err(|e| anyhow!("the guest {sha256} is not in the object store: {e}"))?;
            let mut bytes = Vec::new();
            // One byte over the limit tells a guest too large from one exactly at it.
            obj.take(max.saturating_add(1))
                .read_to_end(&mut bytes)
                .await
                .map_err(|e| anyhow!("cannot read the guest {sha256}: {e}"))?;
            Ok::<_, anyhow::Error>(bytes)
        })?;
        if bytes.len() as u64 > max {
            bail!("the guest {sha256} is more than max_component_bytes ({max})");
        }
        if hex::encode(Sha256::digest(&bytes)) != sha256 {
            bail!("the object store's copy of the guest {sha256} has another sha256");
        }
        Ok(bytes)
    }
}

impl Resources for Held {
    fn guest(&self, sha256: &str, name: &str, mode: Mode, limits: &Limits) -> Result<Guest> {
        let key = (
            sha256.to_string(),
            name.to_string(),
            mode,
            serde_json::to_string(limits)?,
        );
        if let Some(g) = self.guests.lock().expect("no panics while held").get(&key) {
            return Ok(g.clone());
        }
        let bytes = self.fetch(sha256, limits.max_component_bytes)?;
        let runtime = {
            let mut rts = self.runtimes.lock().expect("no panics while held");
            match rts.get(&mode) {
                Some(r) => r.clone(),
                None => {
                    let r = (self.runtime)(mode)?;
                    rts.insert(mode, r.clone());
                    r
                }
            }
        };
        let guest = runtime.load_bytes(name, &bytes, limits.clone())?;
        self.guests
            .lock()
            .expect("no panics while held")
            .insert(key, guest.clone());
        Ok(guest)
    }

    fn game(&self, description: &str) -> Result<Box<dyn Game>> {
        let mut games = self.games.lock().expect("no panics while held");
        if let Some(g) = games.get(description) {
            return Ok(g.boxed_clone());
        }
        let g = patrol_games::load_game(description)?;
        let out = g.boxed_clone();
        games.insert(description.to_string(), g);
        Ok(out)
    }
}

/// Checks a message: the envelope to run, or `None` for a bad one (logged and terminated).
async fn accept(msg: Message, max: usize, stats: &mut WorkerStats) -> Option<(Message, Envelope)> {
    let why = if msg.payload.len() > max {
        Some(format!(
            "a work item of {} bytes, more than the {max} allowed (--max-item-bytes)",
            msg.payload.len()
        ))
    } else {
        match serde_json::from_slice::<Envelope>(&msg.payload) {
            Ok(env) if env.v != ENVELOPE_VERSION => Some(format!(
                "a work item of format version {}, this worker reads {ENVELOPE_VERSION}",
                env.v
            )),
            Ok(env) if !valid_id(&env.id) => Some(format!(
                "a work item whose id `{}` is not `job.index`",
                env.id.escape_debug()
            )),
            Ok(env) => {
                if let Ok(info) = msg.info()
                    && info.delivered > 1
                {
                    stats.redelivered += 1;
                    log(&format!(
                        "item {} ({}) redelivered: delivery {}",
                        env.id, env.kind, info.delivered
                    ));
                }
                return Some((msg, env));
            }
            Err(e) => Some(format!("a malformed work item: {e}")),
        }
    };
    stats.rejected += 1;
    log(&format!(
        "rejected {}; it is dropped",
        why.unwrap_or_default()
    ));
    if let Err(e) = msg.ack_with(AckKind::Term).await {
        log(&format!("could not drop it: {e}"));
    }
    None
}

/// A results-bucket key: `job.index` of hex and digits.
fn valid_id(id: &str) -> bool {
    let Some((job, index)) = id.split_once('.') else {
        return false;
    };
    !job.is_empty()
        && job.len() <= 64
        && job.bytes().all(|b| b.is_ascii_hexdigit())
        && !index.is_empty()
        && index.len() <= 20
        && index.bytes().all(|b| b.is_ascii_digit())
}

/// Runs a worker until SIGTERM/SIGINT or `max_items`.
pub fn run(nats: &NatsOptions, options: WorkerOptions) -> Result<WorkerStats> {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .map_err(|e| anyhow!("cannot start the NATS client's runtime: {e}"))?;
    rt.block_on(serve(nats, options))
}

async fn serve(nats: &NatsOptions, options: WorkerOptions) -> Result<WorkerStats> {
    let conn = connect(nats, "patrol-worker").await?;
    let threads = options.threads.max(1);
    let pool = Arc::new(
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .map_err(|e| anyhow!("cannot start the worker threads: {e}"))?,
    );
    let held = Arc::new(Held {
        handle: tokio::runtime::Handle::current(),
        store: conn.guests.clone(),
        runtime: options.runtime,
        runtimes: Mutex::new(HashMap::new()),
        guests: Mutex::new(HashMap::new()),
        games: Mutex::new(HashMap::new()),
    });
    let stop = Arc::new(AtomicBool::new(false));
    for kind in [
        tokio::signal::unix::SignalKind::terminate(),
        tokio::signal::unix::SignalKind::interrupt(),
    ] {
        let mut sig = tokio::signal::unix::signal(kind)
            .map_err(|e| anyhow!("cannot listen for signals: {e}"))?;
        let stop = stop.clone();
        tokio::spawn(async move {
            sig.recv().await;
            log("asked to stop: finishing the items it holds");
            stop.store(true, Ordering::SeqCst);
        });
    }
    log(&format!("serving {} with {threads} thread(s)", nats.url));
    let mut stats = WorkerStats::default();
    let limits = &nats.limits;
    // Items pulled at once: `threads`, doubled while batches finish quickly (short items
    // would otherwise pay a round trip each), halved back when they are slow.
    let mut per_pull = threads;
    let most = threads.saturating_mul(64);
    let max_item_bytes = options.max_item_bytes;
    while !stop.load(Ordering::SeqCst) {
        let want = match options.max_items {
            Some(m) if stats.items >= m => break,
            Some(m) => (m - stats.items).min(per_pull as u64) as usize,
            None => per_pull,
        };
        // A server that is away (restarting, a network blip) is waited for: the client
        // reconnects by itself, and unacknowledged items come back to some worker.
        let mut batch = match conn
            .consumer
            .fetch()
            .max_messages(want)
            .expires(Duration::from_millis(500))
            .messages()
            .await
        {
            Ok(b) => b,
            Err(e) => {
                log(&format!("cannot pull work ({e}); trying again in 1 s"));
                tokio::time::sleep(Duration::from_secs(1)).await;
                continue;
            }
        };
        let mut run: Vec<(Message, Envelope)> = Vec::new();
        while let Some(m) = batch.next().await {
            let m = match m {
                Ok(m) => m,
                Err(e) => {
                    log(&format!("pulling: {e}"));
                    continue;
                }
            };
            run.extend(accept(m, max_item_bytes, &mut stats).await);
        }
        if run.is_empty() {
            continue;
        }
        for (_, env) in &run {
            log(&format!("running item {} ({})", env.id, env.kind));
        }
        let started = Instant::now();
        let docs: Vec<(String, String)> = run
            .iter()
            .map(|(_, e)| (e.kind.clone(), e.item.clone()))
            .collect();
        let (pool2, held2) = (pool.clone(), held.clone());
        let mut job = tokio::task::spawn_blocking(move || {
            use rayon::prelude::*;
            pool2.install(|| {
                docs.par_iter()
                    .map(|(kind, doc)| dispatch(kind, doc, held2.as_ref()))
                    .collect::<Vec<_>>()
            })
        });
        // While the items run, tell the server they are in hand.
        let mut tick = tokio::time::interval(limits.ack_wait / 3);
        tick.tick().await;
        let answers = loop {
            tokio::select! {
                done = &mut job => break done.map_err(|e| anyhow!("a work item panicked: {e}"))?,
                _ = tick.tick() => {
                    for (m, _) in &run {
                        let _ = m.ack_with(AckKind::Progress).await;
                    }
                }
            }
        };
        let count = run.len();
        // Stored first, acknowledged after: a worker that dies between the two leaves an item
        // that is redelivered and answered again, the same. The puts go out together.
        let puts = run.iter().zip(answers).map(|((_, env), answer)| {
            let stored = match answer {
                Ok(json) => Answer::Ok(json),
                Err(why) => {
                    log(&format!("item {} failed: {why}", env.id));
                    Answer::Err(why)
                }
            };
            let mut value = serde_json::to_vec(&stored).unwrap_or_default();
            if value.len() > limits.max_answer_bytes {
                value = serde_json::to_vec(&Answer::Err(format!(
                    "the answer of {} bytes is more than the {} allowed",
                    value.len(),
                    limits.max_answer_bytes
                )))
                .unwrap_or_default();
            }
            let results = conn.results.clone();
            async move {
                results
                    .put(&env.id, value.into())
                    .await
                    .map_err(|e| anyhow!("cannot store the answer of {}: {e}", env.id))
            }
        });
        // An answer that could not be stored is not acknowledged: its item comes back after
        // the ack wait, to this worker or another.
        let stored: Vec<bool> = futures_util::future::join_all(puts)
            .await
            .into_iter()
            .map(|put| match put {
                Ok(_) => true,
                Err(e) => {
                    log(&format!("{e}; it will be redelivered"));
                    false
                }
            })
            .collect();
        for ((msg, env), ok) in run.iter().zip(&stored) {
            if *ok && let Err(e) = msg.ack().await {
                log(&format!(
                    "cannot acknowledge {} ({e}): it may be answered again",
                    env.id
                ));
            }
        }
        stats.items += stored.iter().filter(|&&ok| ok).count() as u64;
        let took = started.elapsed();
        per_pull = if took < Duration::from_millis(100) {
            (per_pull * 2).min(most)
        } else {
            (per_pull / 2).max(threads)
        };
        log(&format!(
            "answered {} item(s) in {:.3} s ({} in all)",
            count,
            started.elapsed().as_secs_f64(),
            stats.items
        ));
    }
    log(&format!(
        "stopped after {} item(s) ({} rejected, {} redelivered to it)",
        stats.items, stats.rejected, stats.redelivered
    ));
    Ok(stats)
}
