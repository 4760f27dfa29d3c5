//! The embedded store: one SQLite file in the data directory (WAL, `synchronous = NORMAL`:
//! a committed transaction survives a process kill; only a power loss can drop the last
//! few). One process owns the file, so claims need no row locks: SQLite serialises writers
//! and an `UPDATE … WHERE id = (SELECT …) RETURNING` is atomic. Parquet results are BLOBs
//! in the same file, so a job and its result are never out of step. An exclusive lock on
//! `quadsim.lock` makes "one process owns the file" true rather than assumed: a second
//! process on the same directory is refused at start (use PostgreSQL to share a queue).

use std::path::Path;
use std::str::FromStr;
use std::time::Duration;

use serde_json::Value;
use sqlx::Row;
use sqlx::sqlite::{
    SqliteConnectOptions, SqliteJournalMode, SqlitePool, SqlitePoolOptions, SqliteRow,
    SqliteSynchronous,
};

use super::{
    Claimed, Completion, Expired, Fault, Idempotency, Inserted, JobKind, JobRecord, JobState,
    ListQuery, NewJob, Reaped, StoreError, StoreHealth, StoreOptions,
};
use crate::timefmt::now_ms;

/// The schema, applied idempotently at open.
const SCHEMA: &str = r#"
CREATE TABLE IF NOT EXISTS jobs (
    id TEXT PRIMARY KEY,
    kind TEXT NOT NULL,
    parent_id TEXT REFERENCES jobs(id) ON DELETE CASCADE,
    owner TEXT,
    state TEXT NOT NULL CHECK (state IN ('queued', 'running', 'succeeded', 'failed', 'cancelled')),
    name TEXT NOT NULL,
    spec TEXT NOT NULL,
    spec_hash TEXT NOT NULL,
    label TEXT,
    position INTEGER NOT NULL DEFAULT 0,
    idempotency_key TEXT,
    request_fingerprint TEXT,
    attempts INTEGER NOT NULL DEFAULT 0,
    lease TEXT,
    lease_owner TEXT,
    cancel_requested INTEGER NOT NULL DEFAULT 0,
    progress REAL NOT NULL DEFAULT 0,
    created_at INTEGER NOT NULL,
    started_at INTEGER,
    finished_at INTEGER,
    outcome TEXT,
    summary TEXT,
    error TEXT
);
CREATE UNIQUE INDEX IF NOT EXISTS jobs_idempotency ON jobs (coalesce(owner, ''), idempotency_key) WHERE idempotency_key IS NOT NULL;
CREATE INDEX IF NOT EXISTS jobs_queue ON jobs (created_at, id) WHERE state = 'queued' AND kind = 'run';
CREATE INDEX IF NOT EXISTS jobs_parent ON jobs (parent_id, position);
CREATE INDEX IF NOT EXISTS jobs_listing ON jobs (created_at DESC, id DESC);
CREATE TABLE IF NOT EXISTS results (
    job_id TEXT PRIMARY KEY REFERENCES jobs(id) ON DELETE CASCADE,
    parquet BLOB NOT NULL,
    etag TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS probe (id INTEGER PRIMARY KEY, at INTEGER NOT NULL);
"#;

/// Later schema versions, applied in order when `PRAGMA user_version` is below theirs.
const MIGRATIONS: &[(i64, &str)] = &[(
    2,
    "ALTER TABLE jobs ADD COLUMN lease_expires_at INTEGER; ALTER TABLE jobs ADD COLUMN errors TEXT;",
)];

/// The columns of a [`JobRecord`], as a macro so queries stay `&'static str` (sqlx 0.9
/// rejects dynamic SQL unless audited).
macro_rules! columns {
    () => {
        "id, kind, parent_id, owner, state, name, spec, spec_hash, label, position, attempts, \
         progress, cancel_requested, created_at, started_at, finished_at, outcome, summary, error"
    };
}

/// The embedded SQLite store.
#[derive(Clone, Debug)]
pub struct SqliteStore {
    pool: SqlitePool,
    options: StoreOptions,
    /// Runs being inserted right now on the fast and the exact path (this process owns
    /// the file, so these are all of them): see `insert`.
    inserting: std::sync::Arc<[std::sync::atomic::AtomicI64; 2]>,
    pub(super) health: std::sync::Arc<StoreHealth>,
    /// Held open for the store's life: the lock is released when the last clone drops.
    _lock: std::sync::Arc<std::fs::File>,
}

fn record(row: &SqliteRow) -> Result<JobRecord, StoreError> {
    let json = |name: &str| -> Result<Option<Value>, StoreError> {
        let text: Option<String> = row.try_get(name)?;
        Ok(match text {
            Some(t) => Some(serde_json::from_str(&t)?),
            None => None,
        })
    };
    let state: String = row.try_get("state")?;
    let kind: String = row.try_get("kind")?;
    let cancel: i64 = row.try_get("cancel_requested")?;
    Ok(JobRecord {
        id: row.try_get("id")?,
        kind: JobKind::parse(&kind),
        parent_id: row.try_get("parent_id")?,
        owner: row.try_get("owner")?,
        state: JobState::parse(&state).unwrap_or(JobState::Failed),
        name: row.try_get("name")?,
        spec: row.try_get("spec")?,
        spec_hash: row.try_get("spec_hash")?,
        label: row.try_get("label")?,
        position: row.try_get("position")?,
        attempts: row.try_get("attempts")?,
        progress: row.try_get("progress")?,
        cancel_requested: cancel != 0,
        created_at: row.try_get("created_at")?,
        started_at: row.try_get("started_at")?,
        finished_at: row.try_get("finished_at")?,
        outcome: row.try_get("outcome")?,
        summary: json("summary")?,
        error: json("error")?,
    })
}

/// A WAL past this size is truncated once every frame in it has been checkpointed: a
/// PASSIVE checkpoint copies frames but leaves the file at its largest (333 MB after a
/// run of 7 000 batch jobs), and on a full disk that file is the space to win back. Each
/// truncation holds the write lock for a moment (the file's blocks are freed): at 64 MiB,
/// every ≈ 5 s under 500 submissions/s, it put POST p99 at 10.8–11.6 ms; at 256 MiB it
/// comes four times less often (BENCHMARKS.md).
const WAL_TRUNCATE_BYTES: u64 = 256 << 20;

/// How long a TRUNCATE checkpoint may wait for readers. It holds the write lock while it
/// waits: with the connection's 5 s busy timeout and truncations every 64 MiB, POST p99
/// was 18.7–72 ms under load; with 10 ms it was 10.8–11.6 ms, and past 256 MiB 5.3–6.4 ms
/// (BENCHMARKS.md). When readers do not leave in time it gives up and tries on the next
/// pass.
const TRUNCATE_WAIT: Duration = Duration::from_millis(10);

/// Runs an insert has registered as in flight on one path, until released or dropped.
struct InFlight<'a> {
    counter: &'a std::sync::atomic::AtomicI64,
    runs: i64,
}

impl<'a> InFlight<'a> {
    fn register(counter: &'a std::sync::atomic::AtomicI64, runs: i64) -> InFlight<'a> {
        counter.fetch_add(runs, std::sync::atomic::Ordering::SeqCst);
        InFlight { counter, runs }
    }
}

impl Drop for InFlight<'_> {
    fn drop(&mut self) {
        self.counter
            .fetch_sub(self.runs, std::sync::atomic::Ordering::SeqCst);
    }
}

/// Every 500 ms, a PASSIVE checkpoint on a connection of its own: it copies committed WAL
/// frames into the database and fsyncs without taking the write lock, so writers never
/// wait for the disk. When it has copied every frame and the WAL file is over
/// [`WAL_TRUNCATE_BYTES`] (or the store is full), a TRUNCATE checkpoint empties the file,
/// waiting at most [`TRUNCATE_WAIT`] for readers. (The WAL restarts from its beginning on
/// its own only when a checkpoint finds no reader in it, which under steady traffic never
/// happens: it grew to 333 MB in a run of 7 000 jobs.) Ends when the store is dropped
/// (`alive` no longer upgrades).
fn spawn_checkpointer(
    connect: SqliteConnectOptions,
    wal: std::path::PathBuf,
    health: std::sync::Arc<StoreHealth>,
    alive: std::sync::Weak<std::fs::File>,
) {
    use sqlx::ConnectOptions;
    let connect = connect.busy_timeout(TRUNCATE_WAIT);
    tokio::spawn(async move {
        let mut conn = match connect.connect().await {
            Ok(c) => c,
            Err(e) => {
                tracing::warn!(error = %e, "no WAL checkpointer: SQLite checkpoints at close only");
                return;
            }
        };
        let mut failing = false;
        while alive.strong_count() > 0 {
            match checkpoint(&mut conn, &wal, !health.writable()).await {
                Ok(()) if failing => {
                    failing = false;
                    tracing::info!("WAL checkpoints succeed again");
                }
                Ok(()) => {}
                Err(e) if !failing => {
                    failing = true;
                    tracing::warn!(error = %e, "WAL checkpoint failed; retrying every 500 ms");
                }
                Err(_) => {}
            }
            tokio::time::sleep(Duration::from_millis(500)).await;
        }
    });
}

/// One checkpoint pass (see [`spawn_checkpointer`]); `full`: truncate whatever the size.
async fn checkpoint(
    conn: &mut sqlx::SqliteConnection,
    wal: &Path,
    full: bool,
) -> Result<(), StoreError> {
    // (busy, frames in the WAL, frames checkpointed); -1 when not in WAL mode.
    let (_, log, done): (i64, i64, i64) = sqlx::query_as("PRAGMA wal_checkpoint(PASSIVE)")
        .fetch_one(&mut *conn)
        .await?;
    let size = std::fs::metadata(wal).map_or(0, |m| m.len());
    if log >= 0 && log == done && size > 0 && (full || size > WAL_TRUNCATE_BYTES) {
        sqlx::query("PRAGMA wal_checkpoint(TRUNCATE)")
            .execute(&mut *conn)
            .await?;
    }
    Ok(())
}

impl SqliteStore {
    /// Opens (creating if missing) `dir/quadsim.sqlite3` and applies the schema; fails with
    /// [`StoreError::Locked`] when another process has the directory open.
    pub async fn open(dir: &Path, options: StoreOptions) -> Result<SqliteStore, StoreError> {
        let io = |e| StoreError::Database(sqlx::Error::Io(e));
        std::fs::create_dir_all(dir).map_err(io)?;
        let lock = std::fs::OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(dir.join("quadsim.lock"))
            .map_err(io)?;
        match lock.try_lock() {
            Ok(()) => {}
            Err(std::fs::TryLockError::WouldBlock) => {
                return Err(StoreError::Locked(dir.display().to_string()));
            }
            Err(std::fs::TryLockError::Error(e)) => return Err(io(e)),
        }
        let url = format!("sqlite://{}", dir.join("quadsim.sqlite3").display());
        let connect = SqliteConnectOptions::from_str(&url)?
            .create_if_missing(true)
            .journal_mode(SqliteJournalMode::Wal)
            .synchronous(SqliteSynchronous::Normal)
            .foreign_keys(true)
            .busy_timeout(Duration::from_secs(5))
            // No checkpoint inside a commit: a checkpoint's fsync took up to 1.3 s on this
            // machine's disk and held up the submission that triggered it (BENCHMARKS.md).
            // The checkpointer below does them in the background instead.
            .pragma("wal_autocheckpoint", "0")
            // When a writer restarts the WAL from its beginning, it cuts the file to this.
            .pragma("journal_size_limit", "67108864");
        // Four connections: WAL lets readers proceed beside the one writer.
        let pool = SqlitePoolOptions::new()
            .max_connections(4)
            .connect_with(connect.clone())
            .await?;
        // On a full disk the schema (already there) and the migrations (already applied)
        // write nothing, or fail with SQLITE_FULL: then the store still opens, for reads,
        // and writes answer 507 until space is freed.
        let schema = async {
            let mut tx = pool.begin_with("BEGIN IMMEDIATE").await?;
            sqlx::raw_sql(SCHEMA).execute(&mut *tx).await?;
            tx.commit().await
        };
        if let Err(e) = schema.await.map_err(StoreError::from) {
            if e.fault() != Fault::Full {
                return Err(e);
            }
            tracing::warn!(error = %e, "the disk is full: the store opens for reads only until space is freed");
        }
        let version: i64 = sqlx::query_scalar("PRAGMA user_version")
            .fetch_one(&pool)
            .await?;
        for (v, sql) in MIGRATIONS {
            if *v > version {
                let mut tx = pool.begin_with("BEGIN IMMEDIATE").await?;
                sqlx::raw_sql(*sql).execute(&mut *tx).await?;
                // PRAGMA takes no bind parameters; the versions are this file's constants.
                let set: &'static str = match v {
                    2 => "PRAGMA user_version = 2",
                    _ => unreachable!("a migration without its PRAGMA"),
                };
                sqlx::raw_sql(set).execute(&mut *tx).await?;
                tx.commit().await?;
            }
        }
        let lock = std::sync::Arc::new(lock);
        let health = std::sync::Arc::new(StoreHealth::default());
        spawn_checkpointer(
            connect,
            dir.join("quadsim.sqlite3-wal"),
            std::sync::Arc::clone(&health),
            std::sync::Arc::downgrade(&lock),
        );
        Ok(SqliteStore {
            pool,
            options,
            inserting: std::sync::Arc::new([
                std::sync::atomic::AtomicI64::new(0),
                std::sync::atomic::AtomicI64::new(0),
            ]),
            health,
            _lock: lock,
        })
    }

    fn lease_ms(&self) -> i64 {
        i64::try_from(self.options.lease.as_millis()).unwrap_or(i64::MAX)
    }

    pub(super) async fn probe(&self) -> Result<(), StoreError> {
        sqlx::query("INSERT INTO probe (id, at) VALUES (1, ?) ON CONFLICT (id) DO UPDATE SET at = excluded.at")
            .bind(now_ms())
            .execute(&self.pool)
            .await?;
        Ok(())
    }

    /// Truncates the WAL now (tests: a full disk is then full for the WAL too).
    pub async fn truncate_wal(&self) -> Result<(), StoreError> {
        sqlx::query("PRAGMA wal_checkpoint(TRUNCATE)")
            .execute(&self.pool)
            .await?;
        Ok(())
    }

    pub(super) async fn insert(
        &self,
        jobs: &[NewJob],
        idem: Option<&Idempotency>,
        max_queued: i64,
    ) -> Result<Inserted, StoreError> {
        let Some(top) = jobs.first() else {
            return Ok(Inserted::KeyReused);
        };
        // The queue limit, exactly, without counting the queue under the write lock on
        // every insert (O(depth) there doubled POST p99). Fast path: register these runs
        // as in flight, then count what is committed outside the lock; if that and every
        // run in flight fit, insert. Of two concurrent inserts the later to register sees
        // the earlier (in flight, or counted), so together they cannot pass the limit.
        // Near the limit: the exact path counts under the write lock, plus the fast-path
        // runs in flight (each will commit), and only it ever refuses.
        let runs = jobs.iter().filter(|j| j.kind == JobKind::Run).count() as i64;
        let load = |i: usize| self.inserting[i].load(std::sync::atomic::Ordering::SeqCst);
        let fast = InFlight::register(&self.inserting[0], runs);
        let mut in_flight = if self.queue_depth().await? + load(0) + load(1) <= max_queued {
            fast
        } else {
            drop(fast);
            InFlight::register(&self.inserting[1], runs)
        };
        let exact = std::ptr::eq(in_flight.counter, &self.inserting[1]);
        // BEGIN IMMEDIATE takes the write lock first, so the key check and the insert are
        // one atomic step and a lock upgrade can never fail with SQLITE_BUSY.
        let mut tx = self.pool.begin_with("BEGIN IMMEDIATE").await?;
        if let Some(idem) = idem {
            let existing = sqlx::query(
                "SELECT id, request_fingerprint FROM jobs WHERE coalesce(owner, '') = coalesce(?, '') AND idempotency_key = ?",
            )
            .bind(&top.owner)
            .bind(&idem.key)
            .fetch_optional(&mut *tx)
            .await?;
            if let Some(row) = existing {
                let id: String = row.try_get("id")?;
                let fp: Option<String> = row.try_get("request_fingerprint")?;
                tx.rollback().await?;
                return Ok(if fp.as_deref() == Some(idem.fingerprint.as_str()) {
                    Inserted::Replayed(id)
                } else {
                    Inserted::KeyReused
                });
            }
        }
        if exact {
            let depth: i64 = sqlx::query_scalar(
                "SELECT count(*) FROM jobs WHERE state = 'queued' AND kind = 'run'",
            )
            .fetch_one(&mut *tx)
            .await?;
            if depth + load(0) + runs > max_queued {
                tx.rollback().await?;
                return Ok(Inserted::QueueFull { depth });
            }
        }
        let now = now_ms();
        for (i, j) in jobs.iter().enumerate() {
            let (key, fp) = match (i, idem) {
                (0, Some(idem)) => (Some(idem.key.as_str()), Some(idem.fingerprint.as_str())),
                _ => (None, None),
            };
            sqlx::query(
                "INSERT INTO jobs (id, kind, parent_id, owner, state, name, spec, spec_hash, label, position, \
                 idempotency_key, request_fingerprint, created_at) VALUES (?, ?, ?, ?, 'queued', ?, ?, ?, ?, ?, ?, ?, ?)",
            )
            .bind(&j.id)
            .bind(j.kind.as_str())
            .bind(&j.parent_id)
            .bind(&j.owner)
            .bind(&j.name)
            .bind(&j.spec)
            .bind(&j.spec_hash)
            .bind(&j.label)
            .bind(j.position)
            .bind(key)
            .bind(fp)
            .bind(now)
            .execute(&mut *tx)
            .await?;
        }
        // Released while the lock is still held: an exact check after this commit counts
        // these runs as committed, never also as in flight.
        in_flight.runs = 0;
        in_flight
            .counter
            .fetch_sub(runs, std::sync::atomic::Ordering::SeqCst);
        tx.commit().await?;
        Ok(Inserted::Created(top.id.clone()))
    }

    pub(super) async fn get(&self, id: &str) -> Result<Option<JobRecord>, StoreError> {
        let row = sqlx::query(concat!("SELECT ", columns!(), " FROM jobs WHERE id = ?"))
            .bind(id)
            .fetch_optional(&self.pool)
            .await?;
        row.as_ref().map(record).transpose()
    }

    pub(super) async fn children(&self, parent_id: &str) -> Result<Vec<JobRecord>, StoreError> {
        let rows = sqlx::query(concat!(
            "SELECT ",
            columns!(),
            " FROM jobs WHERE parent_id = ? ORDER BY position, id"
        ))
        .bind(parent_id)
        .fetch_all(&self.pool)
        .await?;
        rows.iter().map(record).collect()
    }

    pub(super) async fn unfinished_children(&self, parent_id: &str) -> Result<i64, StoreError> {
        let n: i64 = sqlx::query_scalar(
            "SELECT count(*) FROM jobs WHERE parent_id = ? AND state IN ('queued', 'running')",
        )
        .bind(parent_id)
        .fetch_one(&self.pool)
        .await?;
        Ok(n)
    }

    pub(super) async fn list(&self, q: &ListQuery) -> Result<Vec<JobRecord>, StoreError> {
        let (before_t, before_id) = q.before.clone().unwrap_or((i64::MAX, String::new()));
        let rows = sqlx::query(concat!(
            "SELECT ",
            columns!(),
            " FROM jobs WHERE parent_id IS NULL \
             AND (? IS NULL OR owner = ?) AND (? IS NULL OR state = ?) AND (? IS NULL OR kind = ?) \
             AND (created_at < ? OR (created_at = ? AND (? = '' OR id < ?))) \
             ORDER BY created_at DESC, id DESC LIMIT ?"
        ))
        .bind(&q.owner)
        .bind(&q.owner)
        .bind(q.state.map(JobState::as_str))
        .bind(q.state.map(JobState::as_str))
        .bind(q.kind.map(JobKind::as_str))
        .bind(q.kind.map(JobKind::as_str))
        .bind(before_t)
        .bind(before_t)
        .bind(&before_id)
        .bind(&before_id)
        .bind(q.limit)
        .fetch_all(&self.pool)
        .await?;
        rows.iter().map(record).collect()
    }

    pub(super) async fn queue_depth(&self) -> Result<i64, StoreError> {
        let n: i64 =
            sqlx::query_scalar("SELECT count(*) FROM jobs WHERE state = 'queued' AND kind = 'run'")
                .fetch_one(&self.pool)
                .await?;
        Ok(n)
    }

    pub(super) async fn counts(&self) -> Result<Vec<(JobState, i64)>, StoreError> {
        let rows =
            sqlx::query("SELECT state, count(*) AS n FROM jobs WHERE kind = 'run' GROUP BY state")
                .fetch_all(&self.pool)
                .await?;
        let mut pairs = Vec::new();
        for row in rows {
            pairs.push((row.try_get::<String, _>("state")?, row.try_get("n")?));
        }
        Ok(super::state_counts(pairs))
    }

    pub(super) async fn claim(&self, worker: &str) -> Result<Option<Claimed>, StoreError> {
        let lease = uuid::Uuid::now_v7().to_string();
        // One autocommit statement, stepped to its end (`fetch_all`): the commit happens
        // in the last step, so a commit that fails (a full disk) is an error here. With
        // `fetch_optional` the first row came back before the commit, whose failure was
        // then lost, and a worker ran a job nobody had given it. (An explicit transaction
        // would hold the write lock across three round trips: POST p99 36 ms, measured.)
        let rows = sqlx::query(concat!(
            "UPDATE jobs SET state = 'running', attempts = attempts + 1, lease = ?, lease_owner = ?, \
             lease_expires_at = ?, started_at = coalesce(started_at, ?), progress = 0 \
             WHERE id = (SELECT id FROM jobs WHERE state = 'queued' AND kind = 'run' ORDER BY created_at, id LIMIT 1) \
             RETURNING ",
            columns!()
        ))
        .bind(&lease)
        .bind(worker)
        .bind(now_ms().saturating_add(self.lease_ms()))
        .bind(now_ms())
        .fetch_all(&self.pool)
        .await?;
        match rows.first() {
            Some(row) => Ok(Some(Claimed {
                job: record(row)?,
                lease,
            })),
            None => Ok(None),
        }
    }

    pub(super) async fn heartbeat(
        &self,
        id: &str,
        lease: &str,
        progress: f64,
    ) -> Result<Option<bool>, StoreError> {
        // Stepped to its end for the same reason as `claim`: the answer counts once committed.
        let rows = sqlx::query("UPDATE jobs SET progress = ?, lease_expires_at = ? WHERE id = ? AND lease = ? AND state = 'running' RETURNING cancel_requested")
            .bind(progress)
            .bind(now_ms().saturating_add(self.lease_ms()))
            .bind(id)
            .bind(lease)
            .fetch_all(&self.pool)
            .await?;
        match rows.first() {
            Some(r) => Ok(Some(r.try_get::<i64, _>("cancel_requested")? != 0)),
            None => Ok(None),
        }
    }

    pub(super) async fn complete(
        &self,
        id: &str,
        lease: &str,
        c: Completion,
    ) -> Result<bool, StoreError> {
        let mut tx = self.pool.begin_with("BEGIN IMMEDIATE").await?;
        let done = sqlx::query(
            "UPDATE jobs SET state = 'succeeded', progress = 1, finished_at = ?, outcome = ?, summary = ?, lease = NULL, lease_expires_at = NULL \
             WHERE id = ? AND lease = ? AND state = 'running'",
        )
        .bind(now_ms())
        .bind(&c.outcome)
        .bind(c.summary.to_string())
        .bind(id)
        .bind(lease)
        .execute(&mut *tx)
        .await?
        .rows_affected();
        if done == 0 {
            tx.rollback().await?;
            return Ok(false);
        }
        sqlx::query("INSERT OR REPLACE INTO results (job_id, parquet, etag) VALUES (?, ?, ?)")
            .bind(id)
            .bind(c.parquet)
            .bind(&c.etag)
            .execute(&mut *tx)
            .await?;
        tx.commit().await?;
        Ok(true)
    }

    pub(super) async fn finish(
        &self,
        id: &str,
        lease: &str,
        state: JobState,
        error: Option<&Value>,
    ) -> Result<bool, StoreError> {
        let n = sqlx::query(
            "UPDATE jobs SET state = ?, finished_at = ?, error = ?, lease = NULL, lease_expires_at = NULL \
             WHERE id = ? AND lease = ? AND state = 'running'",
        )
        .bind(state.as_str())
        .bind(now_ms())
        .bind(error.map(Value::to_string))
        .bind(id)
        .bind(lease)
        .execute(&self.pool)
        .await?
        .rows_affected();
        Ok(n > 0)
    }

    pub(super) async fn release(&self, id: &str, lease: &str) -> Result<bool, StoreError> {
        let n = sqlx::query(
            "UPDATE jobs SET state = 'queued', lease = NULL, lease_owner = NULL, lease_expires_at = NULL, progress = 0, \
             attempts = max(attempts - 1, 0) \
             WHERE id = ? AND lease = ? AND state = 'running'",
        )
        .bind(id)
        .bind(lease)
        .execute(&self.pool)
        .await?
        .rows_affected();
        Ok(n > 0)
    }

    pub(super) async fn request_cancel(&self, ids: &[String]) -> Result<u64, StoreError> {
        let mut tx = self.pool.begin_with("BEGIN IMMEDIATE").await?;
        let now = now_ms();
        let mut touched = 0;
        for id in ids {
            touched += sqlx::query("UPDATE jobs SET state = 'cancelled', finished_at = ?, cancel_requested = 1 WHERE id = ? AND state = 'queued'")
                .bind(now)
                .bind(id)
                .execute(&mut *tx)
                .await?
                .rows_affected();
            touched += sqlx::query(
                "UPDATE jobs SET cancel_requested = 1 WHERE id = ? AND state = 'running'",
            )
            .bind(id)
            .execute(&mut *tx)
            .await?
            .rows_affected();
        }
        tx.commit().await?;
        Ok(touched)
    }

    pub(super) async fn delete(&self, id: &str) -> Result<bool, StoreError> {
        let n = sqlx::query("DELETE FROM jobs WHERE id = ?")
            .bind(id)
            .execute(&self.pool)
            .await?
            .rows_affected();
        Ok(n > 0)
    }

    pub(super) async fn result(&self, id: &str) -> Result<Option<(Vec<u8>, String)>, StoreError> {
        let row = sqlx::query("SELECT parquet, etag FROM results WHERE job_id = ?")
            .bind(id)
            .fetch_optional(&self.pool)
            .await?;
        Ok(match row {
            Some(r) => Some((r.try_get("parquet")?, r.try_get("etag")?)),
            None => None,
        })
    }

    pub(super) async fn requeue_orphans(&self) -> Result<u64, StoreError> {
        // One process owns the file, so every `running` row at start-up is an orphan of a
        // process that died. Runs are deterministic: the re-run gives the same result.
        let n = sqlx::query("UPDATE jobs SET state = 'queued', lease = NULL, lease_owner = NULL, lease_expires_at = NULL, progress = 0 WHERE state = 'running'")
            .execute(&self.pool)
            .await?
            .rows_affected();
        Ok(n)
    }

    pub(super) async fn reap_expired(&self) -> Result<Reaped, StoreError> {
        // Within one process this only matters for a worker task that hung; the same rules
        // as PostgreSQL keep the two backends' state machines identical.
        let mut tx = self.pool.begin_with("BEGIN IMMEDIATE").await?;
        let now = now_ms();
        let rows = sqlx::query(
            "SELECT id, lease, lease_owner, attempts, errors FROM jobs \
             WHERE state = 'running' AND lease_expires_at < ? ORDER BY lease_expires_at LIMIT 100",
        )
        .bind(now)
        .fetch_all(&mut *tx)
        .await?;
        let mut reaped = Reaped::default();
        for row in rows {
            let expired = Expired {
                id: row.try_get("id")?,
                lease_owner: row.try_get("lease_owner")?,
                attempts: row.try_get("attempts")?,
                errors: row.try_get("errors")?,
                now_ms: now,
            };
            let lease: Option<String> = row.try_get("lease")?;
            let verdict = expired.verdict(self.options.max_attempts);
            match &verdict.error {
                None => {
                    sqlx::query(
                        "UPDATE jobs SET state = 'queued', lease = NULL, lease_owner = NULL, \
                         lease_expires_at = NULL, progress = 0, errors = ? WHERE id = ? AND lease = ?",
                    )
                    .bind(&verdict.errors)
                    .bind(&expired.id)
                    .bind(&lease)
                    .execute(&mut *tx)
                    .await?;
                    reaped.requeued += 1;
                }
                Some(problem) => {
                    sqlx::query(
                        "UPDATE jobs SET state = 'failed', finished_at = ?, lease = NULL, \
                         lease_expires_at = NULL, errors = ?, error = ? WHERE id = ? AND lease = ?",
                    )
                    .bind(now)
                    .bind(&verdict.errors)
                    .bind(problem.to_string())
                    .bind(&expired.id)
                    .bind(&lease)
                    .execute(&mut *tx)
                    .await?;
                    reaped.failed += 1;
                }
            }
        }
        tx.commit().await?;
        Ok(reaped)
    }

    pub(super) async fn purge_finished_before(&self, cutoff_ms: i64) -> Result<u64, StoreError> {
        // A parent is purged with its children (ON DELETE CASCADE) once every child is final.
        let n = sqlx::query(
            "DELETE FROM jobs WHERE parent_id IS NULL AND created_at < ? AND \
             ((kind = 'run' AND state IN ('succeeded', 'failed', 'cancelled') AND finished_at < ?) OR \
              (kind != 'run' AND NOT EXISTS (SELECT 1 FROM jobs c WHERE c.parent_id = jobs.id AND \
                 (c.state IN ('queued', 'running') OR c.finished_at >= ?))))",
        )
        .bind(cutoff_ms)
        .bind(cutoff_ms)
        .bind(cutoff_ms)
        .execute(&self.pool)
        .await?
        .rows_affected();
        Ok(n)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wal_len(dir: &Path) -> u64 {
        std::fs::metadata(dir.join("quadsim.sqlite3-wal")).map_or(0, |m| m.len())
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn a_checkpointed_wal_is_truncated_when_large_or_when_the_store_is_full() {
        let dir = std::env::temp_dir().join(format!("quadsim-wal-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let store = SqliteStore::open(&dir, StoreOptions::default())
            .await
            .unwrap();
        for _ in 0..20 {
            store.probe().await.unwrap();
        }
        let mut conn = store.pool.acquire().await.unwrap();
        checkpoint(&mut conn, &dir.join("quadsim.sqlite3-wal"), false)
            .await
            .unwrap();
        let before = wal_len(&dir);
        assert!(before > 0, "a small WAL is left as it is");
        assert!(before < WAL_TRUNCATE_BYTES);
        checkpoint(&mut conn, &dir.join("quadsim.sqlite3-wal"), true)
            .await
            .unwrap();
        assert_eq!(
            wal_len(&dir),
            0,
            "on a full store the WAL's space is given back"
        );
        drop(conn);
        drop(store);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
