//! The shared store: PostgreSQL, for several replicas and worker processes on one database.
//!
//! - Claims take the oldest queued run with `FOR UPDATE SKIP LOCKED` inside a
//!   `MATERIALIZED` CTE (the fence keeps the planner from re-running the LIMIT subquery and
//!   updating more rows than asked; Oban's `basic.ex` engine). Concurrent claimers never
//!   block on, or both take, the same row.
//! - Each claim is a lease with a deadline on the **database clock** (replicas' clocks may
//!   differ; the database's is the one every process agrees on). Heartbeats renew it; every
//!   worker write carries the lease id and `state = 'running'`, so a worker that lost its
//!   lease updates zero rows and overwrites nothing. Every process reaps expired leases
//!   (no leader): attempts left → queued again, none → failed with each attempt's reason.
//! - `NOTIFY quadsim_jobs` is sent in the enqueue transaction (delivered on commit, never
//!   for a rolled-back insert); workers `LISTEN` and wake at once.
//! - Results are BYTEA rows in the same database, written in the completing transaction:
//!   any replica serves any result, and a job and its result are never out of step.
//! - Migrations are embedded and run at start under a transaction-scoped advisory lock, so
//!   replicas starting together apply each one exactly once.
//!
//! JSON is stored as TEXT, not JSONB: the canonical scenario text is the input of the
//! content hash, and JSONB would reorder keys and drop the exact float spelling.

use std::str::FromStr;
use std::time::Duration;

use sqlx::postgres::{PgConnectOptions, PgListener, PgPool, PgPoolOptions};

use super::machine::{Migration, Statements, Writer};
use super::{
    Chunk, GroupTally, Idempotency, Inserted, JobKind, JobRecord, JobState, Keep, ListQuery,
    NewJob, Reaped, Settle, StoreError, StoreHealth, StoreOptions,
};

/// The channel new runnable jobs are announced on.
pub const CHANNEL: &str = "quadsim_jobs";
/// The channel finished jobs are announced on (payload: "PARENT_ID|ID …"), for long polls
/// elsewhere.
pub const DONE_CHANNEL: &str = "quadsim_done";

/// Announces finished jobs of one parent as "PARENT_ID|ID ID …" (the parent empty for a
/// top-level job): one notification per chunk, not one per job (each is a statement, and
/// PostgreSQL's own CPU shares the machine: 0.55 of 2 cores for a 10⁴-job study).
const DONE_NOTIFY: &str =
    "SELECT pg_notify($1, coalesce((SELECT parent_id FROM jobs WHERE id = $2), '') || '|' || $3)";

/// Ids in one notification: 100 × 37 bytes, inside PostgreSQL's 8 000-byte payload limit.
const IDS_PER_NOTIFY: usize = 100;

/// An arbitrary constant naming quadsim's migration lock among the database's advisory
/// locks ("qsim" in ASCII).
const MIGRATION_LOCK: i64 = 0x7173_696d;

/// The advisory lock that serialises enqueues, so the queue is counted and filled in one
/// step and `--max-queued-jobs` is exact across replicas ("qsiq").
const QUEUE_LOCK: i64 = 0x7173_6971;

/// The embedded migrations, in order; each runs once, in one transaction with its record.
const MIGRATIONS: &[Migration] = &[
    (
        1,
        "jobs and results",
        r#"
CREATE FUNCTION quadsim_now_ms() RETURNS bigint
    LANGUAGE sql VOLATILE AS $$ SELECT (extract(epoch FROM clock_timestamp()) * 1000)::bigint $$;
CREATE TABLE jobs (
    id TEXT PRIMARY KEY,
    kind TEXT NOT NULL,
    parent_id TEXT REFERENCES jobs(id) ON DELETE CASCADE,
    owner TEXT,
    state TEXT NOT NULL CHECK (state IN ('queued', 'running', 'succeeded', 'failed', 'cancelled')),
    name TEXT NOT NULL,
    spec TEXT NOT NULL,
    spec_hash TEXT NOT NULL,
    label TEXT,
    position BIGINT NOT NULL DEFAULT 0,
    idempotency_key TEXT,
    request_fingerprint TEXT,
    attempts BIGINT NOT NULL DEFAULT 0,
    lease TEXT,
    lease_owner TEXT,
    lease_expires_at BIGINT,
    cancel_requested BOOLEAN NOT NULL DEFAULT false,
    progress DOUBLE PRECISION NOT NULL DEFAULT 0,
    created_at BIGINT NOT NULL,
    started_at BIGINT,
    finished_at BIGINT,
    outcome TEXT,
    summary TEXT,
    error TEXT,
    errors TEXT
);
CREATE UNIQUE INDEX jobs_idempotency ON jobs (coalesce(owner, ''), idempotency_key) WHERE idempotency_key IS NOT NULL;
CREATE INDEX jobs_queue ON jobs (created_at, id) WHERE state = 'queued' AND kind = 'run';
CREATE INDEX jobs_leases ON jobs (lease_expires_at) WHERE state = 'running';
CREATE INDEX jobs_parent ON jobs (parent_id, position);
CREATE INDEX jobs_listing ON jobs (created_at DESC, id DESC);
CREATE TABLE results (
    job_id TEXT PRIMARY KEY REFERENCES jobs(id) ON DELETE CASCADE,
    parquet BYTEA NOT NULL,
    etag TEXT NOT NULL
);
"#,
    ),
    (
        2,
        "readiness probe row",
        "CREATE TABLE quadsim_probe (id INT PRIMARY KEY, at BIGINT NOT NULL);",
    ),
    (
        3,
        "what a job keeps of its run",
        "ALTER TABLE jobs ADD COLUMN keep TEXT NOT NULL DEFAULT 'samples';",
    ),
    (4, "claims in chunks", super::machine::CHUNK_INDEXES),
];

/// The PostgreSQL store.
#[derive(Clone, Debug)]
pub struct PgStore {
    pool: PgPool,
    options: StoreOptions,
    pub(super) health: std::sync::Arc<StoreHealth>,
}

impl PgStore {
    /// Connects to `url` and applies any migration not yet applied (safe when several
    /// processes start at once). `workers` sizes the pool: one connection per worker (its
    /// heartbeats and writes) plus four for the API.
    pub async fn connect(
        url: &str,
        workers: usize,
        options: StoreOptions,
    ) -> Result<PgStore, StoreError> {
        let connect = PgConnectOptions::from_str(url)?.application_name("quadsim");
        let pool = PgPoolOptions::new()
            .max_connections(u32::try_from(workers).unwrap_or(64).saturating_add(4))
            // During an outage a request fails within 2 s with 503 rather than holding its
            // client for the driver's default (every request waited 10 s).
            .acquire_timeout(Duration::from_secs(2))
            .connect_with(connect)
            .await?;
        let store = PgStore {
            pool,
            options,
            health: std::sync::Arc::default(),
        };
        migrate(&store).await?;
        Ok(store)
    }

    /// A listener on [`CHANNEL`], on its own connection.
    pub async fn listener(&self) -> Result<PgListener, StoreError> {
        let mut l = PgListener::connect_with(&self.pool).await?;
        l.listen_all([CHANNEL, DONE_CHANNEL]).await?;
        Ok(l)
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
        let mut tx = self.pool.begin().await?;
        if let Some(idem) = idem {
            // Serialise inserts of one (owner, key): the check and the insert are then one
            // step, and two racing requests get one job, not a unique-violation error.
            sqlx::query(
                "SELECT pg_advisory_xact_lock(hashtextextended(coalesce($1, '') || '\n' || $2, 0))",
            )
            .bind(&top.owner)
            .bind(&idem.key)
            .execute(&mut *tx)
            .await?;
            if let Some(answer) = Self::replay(&mut tx, &top.owner, Some(idem)).await? {
                tx.rollback().await?;
                return Ok(answer);
            }
        }
        let runs = jobs.iter().filter(|j| j.queued()).count() as i64;
        if runs > 0 {
            // Taken after the idempotency lock, always in that order: no deadlock.
            sqlx::query("SELECT pg_advisory_xact_lock($1)")
                .bind(QUEUE_LOCK)
                .execute(&mut *tx)
                .await?;
            let depth: i64 = sqlx::query_scalar(Self::SQL.queue_depth)
                .fetch_one(&mut *tx)
                .await?;
            if depth + runs > max_queued {
                tx.rollback().await?;
                return Ok(Inserted::QueueFull { depth });
            }
        }
        Self::insert_rows(&mut tx, jobs, idem).await?;
        tx.commit().await?;
        Ok(Inserted::Created(top.id.clone()))
    }

    pub(super) async fn requeue_orphans(&self) -> Result<u64, StoreError> {
        // Other processes share this database: a `running` row may belong to a live worker
        // elsewhere. Orphans are found by lease expiry instead ([`PgStore::reap_expired`]).
        Ok(0)
    }

    /// The database server's disk is its own: nothing to check here.
    async fn space_for_writes(&self) -> Result<(), StoreError> {
        Ok(())
    }

    /// The database's clock, which every replica agrees on.
    async fn clock(tx: &mut sqlx::Transaction<'_, sqlx::Postgres>) -> Result<i64, StoreError> {
        Ok(sqlx::query_scalar(Self::SQL.now)
            .fetch_one(&mut **tx)
            .await?)
    }

    /// Writers take no turn here: PostgreSQL locks rows, not the database.
    async fn begin_write(
        &self,
        _writer: Writer,
    ) -> Result<((), sqlx::Transaction<'_, sqlx::Postgres>), StoreError> {
        Ok(((), self.pool.begin().await?))
    }

    /// Migrations run under a transaction-scoped advisory lock: released at commit or
    /// rollback, even if this process dies, and replicas starting together wait their turn.
    async fn begin_migration(
        &self,
    ) -> Result<((), sqlx::Transaction<'_, sqlx::Postgres>), StoreError> {
        let mut tx = self.pool.begin().await?;
        sqlx::query("SELECT pg_advisory_xact_lock($1)")
            .bind(MIGRATION_LOCK)
            .execute(&mut *tx)
            .await?;
        Ok(((), tx))
    }

    /// The migrations table has been there from the first version.
    async fn adopt_legacy(
        &self,
        _tx: &mut sqlx::Transaction<'_, sqlx::Postgres>,
        applied: Vec<i64>,
    ) -> Result<Vec<i64>, StoreError> {
        Ok(applied)
    }

    /// `NOTIFY quadsim_jobs` in the transaction (delivered at commit, never for a
    /// rollback): idle workers of every process wake at once.
    async fn announce_work(
        tx: &mut sqlx::Transaction<'_, sqlx::Postgres>,
    ) -> Result<(), StoreError> {
        sqlx::query("SELECT pg_notify($1, '')")
            .bind(CHANNEL)
            .execute(&mut **tx)
            .await?;
        Ok(())
    }

    /// `NOTIFY quadsim_done` with "PARENT_ID|ID …" in the transaction: long polls on other
    /// replicas wake once it commits.
    async fn announce_done(
        tx: &mut sqlx::Transaction<'_, sqlx::Postgres>,
        ids: &[String],
    ) -> Result<(), StoreError> {
        for some in ids.chunks(IDS_PER_NOTIFY) {
            sqlx::query(DONE_NOTIFY)
                .bind(DONE_CHANNEL)
                .bind(&some[0])
                .bind(some.join(" "))
                .execute(&mut **tx)
                .await?;
        }
        Ok(())
    }

    /// The statements of PostgreSQL: times on the database clock, which every replica
    /// agrees on.
    const SQL: Statements = statements! {
        now: ("quadsim_now_ms()"),
        // Concurrent claimers skip each other's rows instead of waiting for them.
        lock: " FOR UPDATE SKIP LOCKED",
        probe: "INSERT INTO quadsim_probe (id, at) VALUES (1, quadsim_now_ms()) \
                ON CONFLICT (id) DO UPDATE SET at = excluded.at",
        // SKIP LOCKED: two processes reaping at once split the rows instead of waiting.
        reap_select: "SELECT id, lease, lease_owner, attempts, errors, quadsim_now_ms() AS now \
                      FROM jobs WHERE state = 'running' AND lease_expires_at < quadsim_now_ms() \
                      ORDER BY lease_expires_at LIMIT 100 FOR UPDATE SKIP LOCKED",
        // 200 ms: a worker holds a chunk's rows for one settle (milliseconds); a wait longer
        // than that is a conflict, retried, well before PostgreSQL's 1 s deadlock check.
        cancel_guard: "SET LOCAL lock_timeout = '200ms'",
        cancel_queued: "UPDATE jobs SET state = 'cancelled', finished_at = quadsim_now_ms(), \
                        cancel_requested = true \
                        WHERE id IN (SELECT json_array_elements_text($1::json)) \
                        AND state = 'queued'",
        cancel_running: "UPDATE jobs SET cancel_requested = true \
                         WHERE id IN (SELECT json_array_elements_text($1::json)) \
                         AND state = 'running'",
        completions: "json_to_recordset($1::json) AS v(id text, outcome text, summary text)",
        chunk_fence: "jobs.lease = $2 AND jobs.state = 'running'",
    };

    const MIGRATIONS: &'static [Migration] = MIGRATIONS;

    /// The worker that holds, or last held, a job's lease (tests and operators).
    pub async fn lease_owner(&self, id: &str) -> Result<Option<String>, StoreError> {
        Ok(
            sqlx::query_scalar("SELECT lease_owner FROM jobs WHERE id = $1")
                .bind(id)
                .fetch_optional(&self.pool)
                .await?
                .flatten(),
        )
    }
}

state_machine!(PgStore, sqlx::Postgres);
