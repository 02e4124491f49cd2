//! # patrol-dist
//!
//! Episodes on other machines, through NATS JetStream. A coordinator (`--nats URL` on a
//! command) is a [`patrol_learn::work::Remote`]: it puts each guest it needs in an object
//! store under its sha256, publishes work items on a work-queue stream, and reads each item's
//! answer from a key-value store. `patrol worker` ([`worker`]) pulls items, runs them with
//! the same code a local run uses, stores the answer under the item's id and only then
//! acknowledges the item. A worker that dies mid-item leaves it unacknowledged; JetStream
//! redelivers it after the ack wait, another worker answers it, and the coordinator counts
//! each id once. Every seed is in the item, so the answers do not depend on which worker ran
//! what.
//!
//! What lives where on the server (created on first use, the same by both sides):
//! - stream [`STREAM`] (subject [`SUBJECT`], work-queue retention, at most
//!   [`DistLimits::max_item_bytes`] per message, duplicates dropped by item id for
//!   [`DUPLICATE_WINDOW`]) with the durable pull consumer [`CONSUMER`];
//! - key-value bucket [`RESULTS`]: `job.index` → the item's answer, kept [`RESULT_AGE`];
//! - object store [`GUESTS`]: guest components by sha256.
//!
//! The runtime never depends on this crate; the CLI does.

pub mod coordinator;
pub mod worker;

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context, Result, anyhow, bail};
use async_nats::jetstream::{self, consumer, kv, object_store, stream};
use serde::{Deserialize, Serialize};

pub use coordinator::Coordinator;
pub use worker::{WorkerOptions, WorkerStats};

/// The work-queue stream.
pub const STREAM: &str = "PATROL_WORK";
/// Its one subject.
pub const SUBJECT: &str = "patrol.work";
/// The workers' durable pull consumer.
pub const CONSUMER: &str = "patrol-workers";
/// The answers' key-value bucket.
pub const RESULTS: &str = "patrol_results";
/// The guests' object store.
pub const GUESTS: &str = "patrol_guests";
/// How long the stream remembers an item id to drop a second publication of it.
pub const DUPLICATE_WINDOW: Duration = Duration::from_secs(120);
/// How long answers are kept.
pub const RESULT_AGE: Duration = Duration::from_secs(24 * 3600);

/// Bounds on what crosses the wire; a work item or answer over them is refused with an
/// error that says so.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DistLimits {
    /// The largest work item, in bytes (default 1 MiB, NATS's default `max_payload`).
    pub max_item_bytes: usize,
    /// The largest answer, in bytes (default 1 MiB).
    pub max_answer_bytes: usize,
    /// How long a worker may hold an item without word before it is redelivered (default
    /// 30 s; a busy worker extends it every third of it).
    pub ack_wait: Duration,
    /// Deliveries of one item before JetStream gives up on it (default 10).
    pub max_deliver: i64,
}

impl Default for DistLimits {
    fn default() -> Self {
        DistLimits {
            max_item_bytes: 1 << 20,
            max_answer_bytes: 1 << 20,
            ack_wait: Duration::from_secs(30),
            max_deliver: 10,
        }
    }
}

/// How to reach the server.
#[derive(Clone, Debug, Default)]
pub struct NatsOptions {
    /// `nats://host:port` (or `tls://host:port` to require TLS).
    pub url: String,
    /// An authentication token (the server's `authorization { token }`).
    pub token: Option<String>,
    /// An nkey seed (`SU...`) for nkey authentication.
    pub nkey: Option<String>,
    /// A CA certificate (PEM) to trust for TLS.
    pub ca: Option<PathBuf>,
    pub limits: DistLimits,
}

impl NatsOptions {
    /// The options for `url`, with the token and nkey from `PATROL_NATS_TOKEN` and
    /// `PATROL_NATS_NKEY` and the CA from `PATROL_NATS_CA` when set.
    pub fn from_env(url: &str) -> NatsOptions {
        let var = |k: &str| std::env::var(k).ok().filter(|v| !v.is_empty());
        NatsOptions {
            url: url.to_string(),
            token: var("PATROL_NATS_TOKEN"),
            nkey: var("PATROL_NATS_NKEY"),
            ca: var("PATROL_NATS_CA").map(PathBuf::from),
            limits: DistLimits::default(),
        }
    }
}

/// A work item on the wire.
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Envelope {
    /// Format version ([`ENVELOPE_VERSION`]).
    pub v: u32,
    /// The kind of work ([`patrol_learn::work::Work::KIND`]).
    pub kind: String,
    /// The key its answer is stored under: `job.index`.
    pub id: String,
    /// The item, as JSON.
    pub item: String,
}

/// The envelope format this build writes and reads.
pub const ENVELOPE_VERSION: u32 = 1;

/// An item's answer as stored.
#[derive(Debug, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Answer {
    /// The item's output, as JSON.
    Ok(String),
    /// Why it failed.
    Err(String),
}

/// The connection and the server-side objects both sides use.
pub(crate) struct Conn {
    pub js: jetstream::Context,
    pub consumer: consumer::PullConsumer,
    pub results: kv::Store,
    pub guests: object_store::ObjectStore,
}

/// Connects and makes (or finds) the stream, consumer, bucket and object store.
pub(crate) async fn connect(o: &NatsOptions, name: &str) -> Result<Conn> {
    let mut opts = async_nats::ConnectOptions::new()
        .name(name)
        .connection_timeout(Duration::from_secs(5));
    if let Some(t) = &o.token {
        opts = opts.token(t.clone());
    }
    if let Some(k) = &o.nkey {
        opts = opts.nkey(k.clone());
    }
    if let Some(ca) = &o.ca {
        opts = opts.add_root_certificates(ca.clone());
    }
    if o.url.starts_with("tls://") {
        opts = opts.require_tls(true);
    }
    let client = opts.connect(o.url.as_str()).await.map_err(|e| {
        use async_nats::ConnectErrorKind as K;
        let hint = match e.kind() {
            K::AuthorizationViolation | K::Authentication => {
                "; the server wants credentials: set PATROL_NATS_TOKEN (a token) or \
                 PATROL_NATS_NKEY (an nkey seed)"
            }
            K::Tls => "; for TLS give the server's CA with PATROL_NATS_CA",
            _ => "; is nats-server running there with JetStream (`nats-server -js`)?",
        };
        anyhow!("cannot connect to the NATS server at {}: {e}{hint}", o.url)
    })?;
    let js = jetstream::new(client);
    let l = &o.limits;
    // Workers and coordinators start in any order and each makes what is missing; two that
    // find a stream or the consumer missing at once both create it, and the second creation
    // can fail (nats-server 2.9: "subjects overlap with an existing stream"; a consumer whose
    // settings differ, such as a worker's `--ack-wait` against a coordinator's default).
    // Then the first one's is there to take. (Without this a worker could exit at its start
    // while its coordinator waited for it: seen in CI, and by three workers started at once.)
    let made = js
        .get_or_create_stream(stream::Config {
            name: STREAM.into(),
            subjects: vec![SUBJECT.into()],
            retention: stream::RetentionPolicy::WorkQueue,
            max_message_size: i32::try_from(l.max_item_bytes).unwrap_or(i32::MAX),
            duplicate_window: DUPLICATE_WINDOW,
            storage: stream::StorageType::File,
            ..Default::default()
        })
        .await;
    let stream = made_or_there(made, js.get_stream(STREAM), |e| {
        anyhow!("cannot make the work stream {STREAM}: {e} (is JetStream on?)")
    })
    .await?;
    let made = stream
        .get_or_create_consumer(
            CONSUMER,
            consumer::pull::Config {
                durable_name: Some(CONSUMER.into()),
                ack_policy: consumer::AckPolicy::Explicit,
                ack_wait: l.ack_wait,
                max_deliver: l.max_deliver,
                ..Default::default()
            },
        )
        .await;
    let consumer = made_or_there(made, stream.get_consumer(CONSUMER), |e| {
        anyhow!("cannot make the workers' consumer {CONSUMER}: {e}")
    })
    .await?;
    // The bucket's stream made by hand, as the client's `create_key_value` would make it:
    // that call first reads the account's info, whose shape nats-server 2.9 (Debian's)
    // answers in a form this client does not parse.
    let results = match js.get_key_value(RESULTS).await {
        Ok(kv) => kv,
        Err(_) => {
            let made = js
                .get_or_create_stream(stream::Config {
                    name: format!("KV_{RESULTS}"),
                    subjects: vec![format!("$KV.{RESULTS}.>")],
                    max_messages_per_subject: 1,
                    max_age: RESULT_AGE,
                    max_message_size: i32::try_from(l.max_answer_bytes).unwrap_or(i32::MAX),
                    storage: stream::StorageType::File,
                    allow_rollup: true,
                    deny_delete: true,
                    allow_direct: true,
                    discard: stream::DiscardPolicy::New,
                    ..Default::default()
                })
                .await;
            // A failed creation may be another process's at the same moment (above): the
            // bucket is then there to open.
            js.get_key_value(RESULTS).await.map_err(|open| match made {
                Err(e) => anyhow!("cannot make the results bucket {RESULTS}: {e}"),
                Ok(_) => anyhow!("cannot open the results bucket {RESULTS}: {open}"),
            })?
        }
    };
    let guests = match js.get_object_store(GUESTS).await {
        Ok(s) => s,
        Err(_) => {
            let made = js
                .create_object_store(object_store::Config {
                    bucket: GUESTS.into(),
                    storage: stream::StorageType::File,
                    ..Default::default()
                })
                .await;
            made_or_there(made, js.get_object_store(GUESTS), |e| {
                anyhow!("cannot make the guests' object store {GUESTS}: {e}")
            })
            .await?
        }
    };
    Ok(Conn {
        js,
        consumer,
        results,
        guests,
    })
}

/// What `made` made, or if making it failed, what `there` finds: the same thing, made at the
/// same moment by another process (see `connect`). `why` words the creation's error if
/// neither holds. `there` runs only after a failure.
async fn made_or_there<T, E, F>(
    made: std::result::Result<T, E>,
    there: impl std::future::Future<Output = std::result::Result<T, F>>,
    why: impl FnOnce(E) -> anyhow::Error,
) -> Result<T> {
    match made {
        Ok(t) => Ok(t),
        Err(e) => there.await.map_err(|_| why(e)),
    }
}

/// A runtime for async work on the calling thread (the client's tasks run while it waits).
pub(crate) fn tokio_runtime() -> Result<tokio::runtime::Runtime> {
    tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("cannot start the NATS client's runtime")
}

/// Publishes raw bytes as a work item, as a third party could: for tests of what a worker
/// does with malformed and oversized items. Returns the server's refusal as an error.
pub fn publish_raw(o: &NatsOptions, payload: Vec<u8>) -> Result<()> {
    tokio_runtime()?.block_on(async {
        let c = connect(o, "patrol-publish-raw").await?;
        let ack =
            c.js.publish(SUBJECT, payload.into())
                .await
                .map_err(|e| anyhow!("cannot publish: {e}"))?;
        ack.await
            .map_err(|e| anyhow!("the server refused it: {e}"))?;
        Ok(())
    })
}

/// Checks a sha256 given as hex: 64 lowercase hex digits.
pub(crate) fn check_sha256(s: &str) -> Result<()> {
    if s.len() != 64
        || !s
            .bytes()
            .all(|b| b.is_ascii_digit() || (b'a'..=b'f').contains(&b))
    {
        bail!(
            "`{}` is not a sha256 (64 lowercase hex digits)",
            s.escape_debug()
        );
    }
    Ok(())
}
