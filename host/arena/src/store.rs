//! The result store: an SQLite database (`DIR/tournament.sqlite`) that a tournament commits
//! every finished chunk to, and resumes from.
//!
//! Schema (open it with `sqlite3 DIR/tournament.sqlite`):
//!
//! ```sql
//! CREATE TABLE meta    (key TEXT PRIMARY KEY, value TEXT NOT NULL);
//!     -- 'args': the tournament's arguments as JSON; 'finished': present once done
//! CREATE TABLE entries (id INTEGER PRIMARY KEY, name TEXT NOT NULL, sha256 TEXT NOT NULL,
//!                       status TEXT NOT NULL,   -- 'ok' or 'rejected'
//!                       reason TEXT,            -- why it was rejected
//!                       sides TEXT NOT NULL);   -- JSON: the sides it fits, e.g. [1,2]
//! CREATE TABLE chunks  (p1 INTEGER NOT NULL, p2 INTEGER NOT NULL, chunk INTEGER NOT NULL,
//!                       episodes INTEGER NOT NULL, p1_wins INTEGER NOT NULL,
//!                       p2_wins INTEGER NOT NULL, draws INTEGER NOT NULL,
//!                       p1_return_sum REAL NOT NULL, p1_return_sq REAL NOT NULL,
//!                       forfeits INTEGER NOT NULL,
//!                       PRIMARY KEY (p1, p2, chunk));
//! CREATE TABLE faults  (p1 INTEGER NOT NULL, p2 INTEGER NOT NULL, chunk INTEGER NOT NULL,
//!                       episode INTEGER NOT NULL, entry INTEGER NOT NULL,
//!                       reason TEXT NOT NULL);
//! ```
//!
//! `p1`, `p2` and `entry` are `entries.id`s. The chunks of a window (the chunks played at
//! once, a few per thread) are committed with their faults in one transaction as soon as
//! the window is done, so a tournament killed at any moment has each chunk wholly or not at
//! all.

use std::path::Path;

use anyhow::{Context, Result, bail};
use rusqlite::{Connection, OptionalExtension, params};
use serde::{Deserialize, Serialize};

/// The database's file name inside the tournament's folder.
pub const DB_FILE: &str = "tournament.sqlite";

const SCHEMA: &str = "
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS entries (id INTEGER PRIMARY KEY, name TEXT NOT NULL,
    sha256 TEXT NOT NULL, status TEXT NOT NULL, reason TEXT, sides TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS chunks (p1 INTEGER NOT NULL, p2 INTEGER NOT NULL,
    chunk INTEGER NOT NULL, episodes INTEGER NOT NULL, p1_wins INTEGER NOT NULL,
    p2_wins INTEGER NOT NULL, draws INTEGER NOT NULL, p1_return_sum REAL NOT NULL,
    p1_return_sq REAL NOT NULL, forfeits INTEGER NOT NULL, PRIMARY KEY (p1, p2, chunk));
CREATE TABLE IF NOT EXISTS faults (p1 INTEGER NOT NULL, p2 INTEGER NOT NULL,
    chunk INTEGER NOT NULL, episode INTEGER NOT NULL, entry INTEGER NOT NULL,
    reason TEXT NOT NULL);
";

/// A chunk's place in the schedule: `(p1 id, p2 id, chunk)`.
pub type ChunkKey = (i64, i64, u64);

/// One chunk's results.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ChunkResult {
    pub episodes: u64,
    pub p1_wins: u64,
    pub p2_wins: u64,
    pub draws: u64,
    #[serde(with = "patrol_learn::work::f64_bits")]
    pub p1_return_sum: f64,
    #[serde(with = "patrol_learn::work::f64_bits")]
    pub p1_return_sq: f64,
    pub forfeits: u64,
    /// `(episode, entry id, reason)` of each fault.
    pub faults: Vec<(u64, i64, String)>,
}

/// An entry as stored.
#[derive(Clone, Debug, PartialEq)]
pub struct StoredEntry {
    pub id: i64,
    pub name: String,
    pub sha256: String,
    pub status: String,
    pub reason: Option<String>,
    pub sides: Vec<u8>,
}

pub struct Store {
    conn: Connection,
}

impl Store {
    /// Opens (or creates) the store in `dir`.
    pub fn open(dir: &Path) -> Result<Store> {
        let path = dir.join(DB_FILE);
        let conn = Connection::open(&path)
            .with_context(|| format!("cannot open the result store `{}`", path.display()))?;
        // Write-ahead log, synchronous NORMAL: a commit survives the process being killed at
        // any moment (SIGKILL included); only an operating-system crash or power loss may lose
        // the last commits, never corrupt the store. (FULL, an fsync per commit, cost ~45% of
        // a toy-game tournament's time here.)
        conn.execute_batch("PRAGMA journal_mode=WAL; PRAGMA synchronous=NORMAL;")
            .context("cannot set up the result store")?;
        conn.execute_batch(SCHEMA)
            .with_context(|| format!("`{}` is not a tournament's store", path.display()))?;
        Ok(Store { conn })
    }

    pub fn meta(&self, key: &str) -> Result<Option<String>> {
        Ok(self
            .conn
            .query_row("SELECT value FROM meta WHERE key = ?1", [key], |r| r.get(0))
            .optional()?)
    }

    pub fn set_meta(&self, key: &str, value: &str) -> Result<()> {
        self.conn.execute(
            "INSERT OR REPLACE INTO meta (key, value) VALUES (?1, ?2)",
            params![key, value],
        )?;
        Ok(())
    }

    /// Records the entries (once, on a new store).
    pub fn put_entries(&mut self, entries: &[StoredEntry]) -> Result<()> {
        let tx = self.conn.transaction()?;
        for e in entries {
            tx.execute(
                "INSERT INTO entries (id, name, sha256, status, reason, sides) VALUES \
                 (?1, ?2, ?3, ?4, ?5, ?6)",
                params![
                    e.id,
                    e.name,
                    e.sha256,
                    e.status,
                    e.reason,
                    serde_json::to_string(&e.sides)?
                ],
            )?;
        }
        tx.commit()?;
        Ok(())
    }

    pub fn entries(&self) -> Result<Vec<StoredEntry>> {
        let mut st = self
            .conn
            .prepare("SELECT id, name, sha256, status, reason, sides FROM entries ORDER BY id")?;
        let rows = st.query_map([], |r| {
            Ok((
                r.get::<_, i64>(0)?,
                r.get::<_, String>(1)?,
                r.get::<_, String>(2)?,
                r.get::<_, String>(3)?,
                r.get::<_, Option<String>>(4)?,
                r.get::<_, String>(5)?,
            ))
        })?;
        let mut out = Vec::new();
        for row in rows {
            let (id, name, sha256, status, reason, sides) = row?;
            out.push(StoredEntry {
                id,
                name,
                sha256,
                status,
                reason,
                sides: serde_json::from_str(&sides).unwrap_or_default(),
            });
        }
        Ok(out)
    }

    /// Commits chunks and their faults in one transaction (all or none).
    pub fn put_chunks(&mut self, chunks: &[(ChunkKey, &ChunkResult)]) -> Result<()> {
        let tx = self.conn.transaction()?;
        for ((p1, p2, chunk), r) in chunks {
            let n = tx
                .prepare_cached(
                    "INSERT OR IGNORE INTO chunks (p1, p2, chunk, episodes, p1_wins, p2_wins, \
                 draws, p1_return_sum, p1_return_sq, forfeits) VALUES (?1, ?2, ?3, ?4, ?5, ?6, \
                 ?7, ?8, ?9, ?10)",
                )?
                .execute(params![
                    p1,
                    p2,
                    *chunk as i64,
                    r.episodes as i64,
                    r.p1_wins as i64,
                    r.p2_wins as i64,
                    r.draws as i64,
                    r.p1_return_sum,
                    r.p1_return_sq,
                    r.forfeits as i64
                ])?;
            if n == 0 {
                bail!(
                    "chunk {chunk} of {p1} v {p2} is already stored (a bug: it would count twice)"
                );
            }
            for (episode, entry, reason) in &r.faults {
                tx.prepare_cached(
                    "INSERT INTO faults (p1, p2, chunk, episode, entry, reason) VALUES \
                     (?1, ?2, ?3, ?4, ?5, ?6)",
                )?
                .execute(params![
                    p1,
                    p2,
                    *chunk as i64,
                    *episode as i64,
                    entry,
                    reason
                ])?;
            }
        }
        tx.commit()?;
        Ok(())
    }

    /// Every stored chunk: `((p1, p2, chunk), result)`.
    pub fn chunks(&self) -> Result<Vec<(ChunkKey, ChunkResult)>> {
        let mut st = self.conn.prepare(
            "SELECT p1, p2, chunk, episodes, p1_wins, p2_wins, draws, p1_return_sum, \
             p1_return_sq, forfeits FROM chunks ORDER BY p1, p2, chunk",
        )?;
        let rows = st.query_map([], |r| {
            Ok((
                (
                    r.get::<_, i64>(0)?,
                    r.get::<_, i64>(1)?,
                    r.get::<_, i64>(2)? as u64,
                ),
                ChunkResult {
                    episodes: r.get::<_, i64>(3)? as u64,
                    p1_wins: r.get::<_, i64>(4)? as u64,
                    p2_wins: r.get::<_, i64>(5)? as u64,
                    draws: r.get::<_, i64>(6)? as u64,
                    p1_return_sum: r.get(7)?,
                    p1_return_sq: r.get(8)?,
                    forfeits: r.get::<_, i64>(9)? as u64,
                    faults: Vec::new(),
                },
            ))
        })?;
        let mut out = Vec::new();
        for row in rows {
            out.push(row?);
        }
        let mut st = self
            .conn
            .prepare("SELECT p1, p2, chunk, episode, entry, reason FROM faults ORDER BY rowid")?;
        let faults = st.query_map([], |r| {
            Ok((
                (
                    r.get::<_, i64>(0)?,
                    r.get::<_, i64>(1)?,
                    r.get::<_, i64>(2)? as u64,
                ),
                (
                    r.get::<_, i64>(3)? as u64,
                    r.get::<_, i64>(4)?,
                    r.get::<_, String>(5)?,
                ),
            ))
        })?;
        for f in faults {
            let (key, fault) = f?;
            if let Some((_, c)) = out.iter_mut().find(|(k, _)| *k == key) {
                c.faults.push(fault);
            }
        }
        Ok(out)
    }
}
