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

use sqlx::sqlite::{
    SqliteConnectOptions, SqliteJournalMode, SqlitePool, SqlitePoolOptions, SqliteSynchronous,
};

use super::machine::{Migration, Statements, Writer};
use super::reserve::Reserve;
use super::{
    Chunk, Fault, GroupTally, Idempotency, Inserted, JobKind, JobRecord, JobState, Keep, ListQuery,
    NewJob, Reaped, Settle, StoreError, StoreHealth, StoreOptions,
};

/// The migrations, in order (see `machine::state_machine!`'s `migrate`). The first two
/// were applied through `PRAGMA user_version` before this table existed: a database from
/// then is adopted at the version it records (`adopt_legacy`).
const MIGRATIONS: &[Migration] = &[
    (
        1,
        "jobs and results",
        r#"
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
"#,
    ),
    (
        2,
        "leases and attempt history",
        "ALTER TABLE jobs ADD COLUMN lease_expires_at INTEGER; ALTER TABLE jobs ADD COLUMN errors TEXT;",
    ),
    (
        3,
        "readiness probe row",
        "CREATE TABLE IF NOT EXISTS probe (id INTEGER PRIMARY KEY, at INTEGER NOT NULL);",
    ),
    (
        4,
        "what a job keeps of its run",
        "ALTER TABLE jobs ADD COLUMN keep TEXT NOT NULL DEFAULT 'samples';",
    ),
    (5, "claims in chunks", super::machine::CHUNK_INDEXES),
];

/// SQLite's clock: the system's, in unix ms (one process owns the file, so it is the only
/// clock there is).
macro_rules! now {
    () => {
        "CAST(unixepoch('subsec') * 1000 AS INTEGER)"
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
    /// Whose write transaction is next (see [`WriteTurn`]).
    turns: WriteTurns,
}

/// Write transactions wait for their turn here, in this process, not in SQLite: a writer
/// that finds the write lock taken sleeps in SQLite's busy handler (1, 2, 5, 10, 15 … ms
/// between tries), so a POST behind a worker's 1.5 ms settle was seen waiting 9–13 ms
/// (sqlx's statement log, BENCHMARKS.md). Here a turn passes the moment the last
/// transaction ends, and the API's go first: the workers line up for one place in the
/// queue (`workers`), so a submission waits for at most the transaction under way and
/// one worker's.
#[derive(Clone, Debug, Default)]
struct WriteTurns {
    turn: std::sync::Arc<tokio::sync::Mutex<()>>,
    workers: std::sync::Arc<tokio::sync::Mutex<()>>,
}

/// A write transaction's turn: held until the transaction ends (the store's code binds it
/// beside the transaction, and a turn dropped first would let the next writer into
/// SQLite's busy handler). Fields drop in order: the turn passes, then the workers' place.
pub(super) struct WriteTurn {
    _turn: tokio::sync::OwnedMutexGuard<()>,
    _worker: Option<tokio::sync::OwnedMutexGuard<()>>,
}

impl WriteTurns {
    async fn take(&self, writer: Writer) -> WriteTurn {
        let worker = match writer {
            Writer::Api => None,
            Writer::Worker => Some(std::sync::Arc::clone(&self.workers).lock_owned().await),
        };
        WriteTurn {
            _turn: std::sync::Arc::clone(&self.turn).lock_owned().await,
            _worker: worker,
        }
    }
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
        let mut pass: u64 = 0;
        while alive.strong_count() > 0 {
            pass += 1;
            // Every other pass (1 s) while the reserve is released: take it back once the
            // disk has room, with nobody asking readiness. A try on a full disk stops at
            // its first short write.
            if let Some(reserve) = health
                .reserve()
                .filter(|r| r.is_released() && pass.is_multiple_of(2))
            {
                let reserve = std::sync::Arc::clone(reserve);
                let _ = tokio::task::spawn_blocking(move || reserve.rearm()).await;
            }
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
            .pragma("journal_size_limit", "67108864")
            // 16 MiB of page cache per connection (the default is 2 MiB): a study's
            // claims, settles and counts walk tens of MB of rows, and with the default
            // every other page was read again from the file (`pread`, seen with perf).
            .pragma("cache_size", "-16384");
        // Four connections: WAL lets readers proceed beside the one writer.
        let pool = SqlitePoolOptions::new()
            .max_connections(4)
            .connect_with(connect.clone())
            .await?;
        let lock = std::sync::Arc::new(lock);
        let reserve = std::sync::Arc::new(Reserve::open(dir, options.disk_reserve_bytes));
        let health = std::sync::Arc::new(StoreHealth::with_reserve(reserve));
        let store = SqliteStore {
            pool,
            options,
            inserting: std::sync::Arc::new([
                std::sync::atomic::AtomicI64::new(0),
                std::sync::atomic::AtomicI64::new(0),
            ]),
            health,
            _lock: lock,
            turns: WriteTurns::default(),
        };
        // On a full disk the migrations (already applied) write nothing, or fail with
        // SQLITE_FULL: then the store still opens, for reads, and writes answer 507 until
        // space is freed.
        if let Err(e) = migrate(&store).await {
            if e.fault() != Fault::Full {
                return Err(e);
            }
            tracing::warn!(error = %e, "the disk is full: the store opens for reads only until space is freed");
        }
        spawn_checkpointer(
            connect,
            dir.join("quadsim.sqlite3-wal"),
            std::sync::Arc::clone(&store.health),
            std::sync::Arc::downgrade(&store._lock),
        );
        Ok(store)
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
        // as in flight, read every run in flight, then count what is committed outside
        // the lock; if together they fit, insert. A run leaves the in-flight count only
        // after its commit (and before its writer's turn passes), so whichever of the two
        // reads comes second sees it: of two concurrent inserts the later to register sees
        // the earlier, in flight or committed (or both, and falls back), and together they
        // cannot pass the limit. Near the limit: the exact path counts under the write lock
        // (its turn taken after every earlier writer left the in-flight count), plus the
        // fast-path runs in flight (each will commit), and only it ever refuses.
        let runs = jobs.iter().filter(|j| j.queued()).count() as i64;
        let load = |i: usize| self.inserting[i].load(std::sync::atomic::Ordering::SeqCst);
        let fast = InFlight::register(&self.inserting[0], runs);
        let in_flight_now = load(0) + load(1);
        let mut in_flight = if self.queue_depth().await? + in_flight_now <= max_queued {
            fast
        } else {
            drop(fast);
            InFlight::register(&self.inserting[1], runs)
        };
        let exact = std::ptr::eq(in_flight.counter, &self.inserting[1]);
        // BEGIN IMMEDIATE takes the write lock first, so the key check and the insert are
        // one atomic step and a lock upgrade can never fail with SQLITE_BUSY.
        let (_turn, mut tx) = self.begin_write(Writer::Api).await?;
        if let Some(answer) = Self::replay(&mut tx, &top.owner, idem).await? {
            tx.rollback().await?;
            return Ok(answer);
        }
        if exact {
            let depth: i64 = sqlx::query_scalar(Self::SQL.queue_depth)
                .fetch_one(&mut *tx)
                .await?;
            if depth + load(0) + runs > max_queued {
                tx.rollback().await?;
                return Ok(Inserted::QueueFull { depth });
            }
        }
        Self::insert_rows(&mut tx, jobs, idem).await?;
        tx.commit().await?;
        // Released after the commit, while this writer's turn is still held: a fast-path
        // count outside the lock never misses these runs (before: in flight; after:
        // committed), and an exact check, which takes its turn after this, counts them as
        // committed and never also as in flight. (Released before the commit, a
        // concurrent fast path counted them neither way: 11 of a limit of 10 got in.)
        in_flight.runs = 0;
        in_flight
            .counter
            .fetch_sub(runs, std::sync::atomic::Ordering::SeqCst);
        drop(_turn);
        Ok(Inserted::Created(top.id.clone()))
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

    /// The readiness probe's first step: with the reserve released, take it again if the
    /// disk now has room (then the probe's write proves the rest), else refuse.
    async fn space_for_writes(&self) -> Result<(), StoreError> {
        let Some(reserve) = self.health.reserve().filter(|r| r.is_released()) else {
            return Ok(());
        };
        let reserve = std::sync::Arc::clone(reserve);
        let held = tokio::task::spawn_blocking(move || reserve.rearm())
            .await
            .unwrap_or(false);
        if held {
            Ok(())
        } else {
            Err(StoreError::DiskFull)
        }
    }

    /// The process's clock, read here rather than by a statement: an insert holds the
    /// write lock, and every statement under it delays the next writer.
    async fn clock(_tx: &mut sqlx::Transaction<'_, sqlx::Sqlite>) -> Result<i64, StoreError> {
        Ok(crate::timefmt::now_ms())
    }

    /// A write transaction: `BEGIN IMMEDIATE` takes the write lock at once, so the
    /// transaction never has to upgrade a read lock (which fails with SQLITE_BUSY).
    /// The transaction begins once it is `writer`'s turn (see [`WriteTurns`]).
    async fn begin_write(
        &self,
        writer: Writer,
    ) -> Result<(WriteTurn, sqlx::Transaction<'_, sqlx::Sqlite>), StoreError> {
        // While the reserve is released, no write may take the space the WAL checkpoint
        // needs (a worker took freed space within a second in the review).
        if self.health.reserve().is_some_and(|r| r.is_released()) {
            return Err(StoreError::DiskFull);
        }
        let turn = self.turns.take(writer).await;
        Ok((turn, self.pool.begin_with("BEGIN IMMEDIATE").await?))
    }

    async fn begin_migration(
        &self,
    ) -> Result<(WriteTurn, sqlx::Transaction<'_, sqlx::Sqlite>), StoreError> {
        self.begin_write(Writer::Worker).await
    }

    /// A database from before the migrations table records its version in
    /// `PRAGMA user_version` (2 after the second migration; 0 with the first only).
    async fn adopt_legacy(
        &self,
        tx: &mut sqlx::Transaction<'_, sqlx::Sqlite>,
        applied: Vec<i64>,
    ) -> Result<Vec<i64>, StoreError> {
        if !applied.is_empty() {
            return Ok(applied);
        }
        let has_jobs: i64 = sqlx::query_scalar(
            "SELECT count(*) FROM sqlite_master WHERE type = 'table' AND name = 'jobs'",
        )
        .fetch_one(&mut **tx)
        .await?;
        if has_jobs == 0 {
            return Ok(applied);
        }
        let version: i64 = sqlx::query_scalar("PRAGMA user_version")
            .fetch_one(&mut **tx)
            .await?;
        let adopted: Vec<i64> = if version >= 2 { vec![1, 2] } else { vec![1] };
        for v in &adopted {
            let description = MIGRATIONS
                .iter()
                .find(|(n, _, _)| n == v)
                .map_or("", |m| m.1);
            sqlx::query(Self::SQL.migration_record)
                .bind(v)
                .bind(description)
                .execute(&mut **tx)
                .await?;
        }
        Ok(adopted)
    }

    /// In process, the queue's `Notify` wakes the workers: nothing to announce here.
    async fn announce_work(
        _tx: &mut sqlx::Transaction<'_, sqlx::Sqlite>,
    ) -> Result<(), StoreError> {
        Ok(())
    }

    /// In process, the queue's broadcast announces finished jobs.
    async fn announce_done(
        _tx: &mut sqlx::Transaction<'_, sqlx::Sqlite>,
        _ids: &[String],
    ) -> Result<(), StoreError> {
        Ok(())
    }

    /// The statements of SQLite.
    const SQL: Statements = statements! {
        now: (now!()),
        // One process owns the file and SQLite serialises writers: a claim needs no row
        // lock.
        lock: "",
        probe: concat!(
            "INSERT INTO probe (id, at) VALUES (1, ",
            now!(),
            ") ON CONFLICT (id) DO UPDATE SET at = excluded.at"
        ),
        // Within one process this only matters for a worker task that hung.
        reap_select: concat!(
            "SELECT id, lease, lease_owner, attempts, errors, ", now!(), " AS now FROM jobs \
             WHERE state = 'running' AND lease_expires_at < ", now!(), " \
             ORDER BY lease_expires_at LIMIT 100"
        ),
        // One writer at a time: nothing to wait for.
        cancel_guard: "SELECT 1",
        cancel_queued: concat!(
            "UPDATE jobs SET state = 'cancelled', finished_at = ", now!(), ", \
             cancel_requested = true \
             WHERE id IN (SELECT value FROM json_each($1)) AND state = 'queued'"
        ),
        cancel_running: "UPDATE jobs SET cancel_requested = true \
                         WHERE id IN (SELECT value FROM json_each($1)) AND state = 'running'",
        completions: "(SELECT json_extract(value, '$.id') AS id, \
                      json_extract(value, '$.outcome') AS outcome, \
                      json_extract(value, '$.summary') AS summary FROM json_each($1)) AS v",
        // The unary `+` keeps the lease's index out of the plan (SQLite's documented way
        // to disqualify a term): with it, the planner took the lease's rows as the outer
        // loop and scanned the `json_each`, parsing the JSON again, for each of them
        // (35 ms a 64-job chunk); without it, the JSON is the outer loop and each row is
        // found by its key (1.4 ms, as fast as 64 separate `UPDATE`s without their round
        // trips; measured with the `sqlite3` module, summaries of 1.6 KB).
        chunk_fence: "+jobs.lease = $2 AND +jobs.state = 'running'",
    };

    const MIGRATIONS: &'static [Migration] = MIGRATIONS;
}

state_machine!(SqliteStore, sqlx::Sqlite);

#[cfg(test)]
mod tests {
    use super::*;

    /// A store in a fresh scratch directory named after `name`, and that directory.
    async fn scratch_store(name: &str) -> (SqliteStore, std::path::PathBuf) {
        let dir = std::env::temp_dir().join(format!("quadsim-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let store = SqliteStore::open(&dir, StoreOptions::default())
            .await
            .unwrap();
        (store, dir)
    }

    /// The API's write goes before a worker's that was waiting first: a worker holds the
    /// turn, a second worker then waits, then a submission; when the turn passes, the
    /// submission has it first (one FIFO lock would give it to the second worker).
    #[tokio::test]
    async fn the_apis_write_turn_comes_before_a_waiting_workers() {
        let turns = WriteTurns::default();
        let held = turns.take(Writer::Worker).await;
        let order = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
        let wait = |writer: Writer| {
            let (turns, order) = (turns.clone(), std::sync::Arc::clone(&order));
            tokio::spawn(async move {
                let _turn = turns.take(writer).await;
                order.lock().unwrap().push(writer);
                tokio::time::sleep(Duration::from_millis(5)).await;
            })
        };
        let worker = wait(Writer::Worker);
        tokio::time::sleep(Duration::from_millis(20)).await;
        let api = wait(Writer::Api);
        tokio::time::sleep(Duration::from_millis(20)).await;
        assert!(
            order.lock().unwrap().is_empty(),
            "a turn was taken while held"
        );
        drop(held);
        api.await.unwrap();
        worker.await.unwrap();
        assert_eq!(*order.lock().unwrap(), [Writer::Api, Writer::Worker]);
    }

    fn wal_len(dir: &Path) -> u64 {
        std::fs::metadata(dir.join("quadsim.sqlite3-wal")).map_or(0, |m| m.len())
    }

    /// A database written before the migrations table (its version in `user_version`)
    /// is adopted at that version: nothing is applied twice, the rest is applied.
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn a_database_from_before_the_migrations_table_is_adopted() {
        let (store, dir) = scratch_store("legacy").await;
        assert_eq!(store.migrations().await.unwrap(), [1, 2, 3, 4, 5]);
        // As the earlier mechanism left it: no table of migrations, version 2, no probe.
        sqlx::raw_sql(
            "DROP TABLE quadsim_migrations; DROP TABLE probe; ALTER TABLE jobs DROP COLUMN keep; \
             DROP INDEX jobs_queue_parent; DROP INDEX jobs_lease; DROP INDEX jobs_unfinished; PRAGMA user_version = 2;",
        )
        .execute(&store.pool)
        .await
        .unwrap();
        drop(store);
        let store = SqliteStore::open(&dir, StoreOptions::default())
            .await
            .unwrap();
        assert_eq!(store.migrations().await.unwrap(), [1, 2, 3, 4, 5]);
        store.probe().await.unwrap();
        drop(store);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn a_checkpointed_wal_is_truncated_when_large_or_when_the_store_is_full() {
        let (store, dir) = scratch_store("wal").await;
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
        // The store's own checkpointer may hold the checkpoint lock at this moment (then
        // the pass gives up, as it does in service, and the next one truncates).
        for _ in 0..20 {
            checkpoint(&mut conn, &dir.join("quadsim.sqlite3-wal"), true)
                .await
                .unwrap();
            if wal_len(&dir) == 0 {
                break;
            }
            tokio::time::sleep(std::time::Duration::from_millis(50)).await;
        }
        assert_eq!(
            wal_len(&dir),
            0,
            "on a full store the WAL's space is given back"
        );
        drop(conn);
        drop(store);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn a_chunks_settle_finds_each_row_by_its_key() {
        let (store, dir) = scratch_store("plan").await;
        use sqlx::Row;
        let explain = format!("EXPLAIN QUERY PLAN {}", SqliteStore::SQL.complete_chunk);
        let plan: Vec<String> = sqlx::query(sqlx::AssertSqlSafe(explain))
            .bind("[]")
            .bind("lease")
            .fetch_all(&store.pool)
            .await
            .unwrap()
            .iter()
            .map(|r| r.get::<String, _>("detail"))
            .collect();
        // The JSON is the outer loop, parsed once; each job is found by its primary key.
        assert!(plan[0].starts_with("SCAN json_each"), "{plan:?}");
        assert!(
            plan.iter()
                .any(|p| p.contains("sqlite_autoindex_jobs_1 (id=?)")),
            "{plan:?}"
        );
        drop(store);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
