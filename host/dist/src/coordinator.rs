//! The coordinator's side: guests into the object store, items onto the work queue, answers
//! out of the results bucket.

use std::collections::HashSet;
use std::sync::Mutex;
use std::time::{Duration, Instant};

use anyhow::{Result, anyhow, bail};
use async_nats::HeaderMap;
use futures_util::StreamExt;
use patrol_learn::work::Remote;
use sha2::{Digest, Sha256};

use crate::{Answer, Conn, ENVELOPE_VERSION, Envelope, NatsOptions, SUBJECT, connect};

/// How often a coordinator that waits says so.
const WAIT_NOTE: Duration = Duration::from_secs(10);

/// A connection to the server for a command run with `--nats`.
pub struct Coordinator {
    rt: tokio::runtime::Runtime,
    conn: Conn,
    options: NatsOptions,
    offered: Mutex<HashSet<String>>,
}

impl Coordinator {
    /// Connects, and makes the server-side objects if they are missing.
    pub fn connect(options: NatsOptions) -> Result<Coordinator> {
        let rt = crate::tokio_runtime()?;
        let conn = rt.block_on(connect(&options, "patrol-coordinator"))?;
        Ok(Coordinator {
            rt,
            conn,
            options,
            offered: Mutex::new(HashSet::new()),
        })
    }

    async fn put_guest(&self, sha256: &str, bytes: &[u8]) -> Result<()> {
        if self.conn.guests.info(sha256).await.is_ok() {
            return Ok(());
        }
        let mut reader = bytes;
        self.conn
            .guests
            .put(sha256, &mut reader)
            .await
            .map_err(|e| anyhow!("cannot store the guest {sha256} for the workers: {e}"))?;
        Ok(())
    }

    async fn run(&self, kind: &str, items: Vec<String>) -> Result<Vec<Result<String, String>>> {
        let n = items.len();
        // A fresh id per call: answers stored by an earlier call (a failure of a worker of
        // another version, say) are never taken for this one's. A restarted command resumes
        // from its own checkpoints and result store, not from the bucket.
        let nonce = {
            use std::hash::BuildHasher;
            std::collections::hash_map::RandomState::new()
                .hash_one((std::process::id(), std::time::SystemTime::now()))
        };
        let mut h = Sha256::new();
        h.update(nonce.to_le_bytes());
        h.update(kind.as_bytes());
        for it in &items {
            h.update(b"\n");
            h.update(it.as_bytes());
        }
        let job = hex::encode(&h.finalize()[..12]);
        let key = |i: usize| format!("{job}.{i}");
        // Watch first, so no answer is missed.
        let mut watch = self
            .conn
            .results
            .watch_with_history(format!("{job}.>"))
            .await
            .map_err(|e| anyhow!("cannot watch the results bucket: {e}"))?;
        let max = self.options.limits.max_item_bytes;
        // Published back to back; the server's acks are awaited after (pipelined).
        let mut acks = Vec::with_capacity(n);
        for (i, item) in items.into_iter().enumerate() {
            let env = Envelope {
                v: ENVELOPE_VERSION,
                kind: kind.to_string(),
                id: key(i),
                item,
            };
            let payload = serde_json::to_vec(&env)?;
            if payload.len() > max {
                bail!(
                    "a {kind} work item of {} bytes is more than the {max} bytes a work item \
                     may have (DistLimits::max_item_bytes)",
                    payload.len()
                );
            }
            let mut headers = HeaderMap::new();
            headers.insert("Nats-Msg-Id", env.id.as_str());
            acks.push(
                self.conn
                    .js
                    .publish_with_headers(SUBJECT, headers, payload.into())
                    .await
                    .map_err(|e| anyhow!("cannot queue a work item: {e}"))?,
            );
        }
        for ack in acks {
            ack.await
                .map_err(|e| anyhow!("the server did not take a work item: {e}"))?;
        }
        let mut answers: Vec<Option<Result<String, String>>> = (0..n).map(|_| None).collect();
        let mut left = n;
        let started = Instant::now();
        let mut noted = Instant::now();
        while left > 0 {
            let next = tokio::time::timeout(WAIT_NOTE, watch.next()).await;
            let entry = match next {
                Err(_) => None,
                Ok(None) => bail!("the results bucket's watch ended"),
                Ok(Some(Err(e))) => bail!("reading the results bucket: {e}"),
                Ok(Some(Ok(e))) => Some(e),
            };
            if let Some(e) = entry
                && e.operation == async_nats::jetstream::kv::Operation::Put
                && let Some(i) = e
                    .key
                    .strip_prefix(&format!("{job}."))
                    .and_then(|s| s.parse::<usize>().ok())
                && i < n
                && answers[i].is_none()
            {
                // Each id counts once: a redelivered item answered twice is read once.
                let answer = match serde_json::from_slice::<Answer>(&e.value) {
                    Ok(Answer::Ok(json)) => Ok(json),
                    Ok(Answer::Err(why)) => Err(why),
                    Err(err) => Err(format!("a malformed answer: {err}")),
                };
                answers[i] = Some(answer);
                left -= 1;
            }
            if noted.elapsed() >= WAIT_NOTE && left > 0 {
                eprintln!(
                    "patrol: waiting for workers on {}: {} of {n} items answered after {:.0} s",
                    self.options.url,
                    n - left,
                    started.elapsed().as_secs_f64()
                );
                noted = Instant::now();
            }
        }
        Ok(answers
            .into_iter()
            .map(|a| a.expect("all answered"))
            .collect())
    }
}

impl Remote for Coordinator {
    fn offer_guest(&self, sha256: &str, bytes: &[u8]) -> Result<()> {
        crate::check_sha256(sha256)?;
        if self
            .offered
            .lock()
            .expect("no panics while held")
            .contains(sha256)
        {
            return Ok(());
        }
        self.rt.block_on(self.put_guest(sha256, bytes))?;
        self.offered
            .lock()
            .expect("no panics while held")
            .insert(sha256.to_string());
        Ok(())
    }

    fn run_json(&self, kind: &str, items: Vec<String>) -> Result<Vec<Result<String, String>>> {
        if items.is_empty() {
            return Ok(Vec::new());
        }
        self.rt.block_on(self.run(kind, items))
    }
}
