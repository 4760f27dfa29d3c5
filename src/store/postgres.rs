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

use serde_json::Value;
use sqlx::Row;
use sqlx::postgres::{PgConnectOptions, PgListener, PgPool, PgPoolOptions, PgRow};

use super::{
    Claimed, Completion, Idempotency, Inserted, JobKind, JobRecord, JobState, ListQuery, NewJob,
    Reaped, StoreError, StoreHealth, StoreOptions,
};

/// The channel new runnable jobs are announced on.
pub const CHANNEL: &str = "quadsim_jobs";
/// The channel finished jobs are announced on (payload: the id), for long polls elsewhere.
pub const DONE_CHANNEL: &str = "quadsim_done";

/// Announces a finished job as "ID PARENT_ID" (parent empty for a top-level job).
const DONE_NOTIFY: &str =
    "SELECT pg_notify($1, $2 || ' ' || coalesce((SELECT parent_id FROM jobs WHERE id = $2), ''))";

/// An arbitrary constant naming quadsim's migration lock among the database's advisory
/// locks ("qsim" in ASCII).
const MIGRATION_LOCK: i64 = 0x7173_696d;

/// The advisory lock that serialises enqueues, so the queue is counted and filled in one
/// step and `--max-queued-jobs` is exact across replicas ("qsiq").
const QUEUE_LOCK: i64 = 0x7173_6971;

/// The embedded migrations, in order; each runs once, in one transaction with its record.
const MIGRATIONS: &[(i64, &str, &str)] = &[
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
];

/// The columns of a [`JobRecord`] (a macro so queries stay `&'static str`).
macro_rules! columns {
    () => {
        "id, kind, parent_id, owner, state, name, spec, spec_hash, label, position, attempts, \
         progress, cancel_requested, created_at, started_at, finished_at, outcome, summary, error"
    };
}

/// The PostgreSQL store.
#[derive(Clone, Debug)]
pub struct PgStore {
    pool: PgPool,
    options: StoreOptions,
    pub(super) health: std::sync::Arc<StoreHealth>,
}

fn record(row: &PgRow) -> Result<JobRecord, StoreError> {
    let json = |name: &str| -> Result<Option<Value>, StoreError> {
        let text: Option<String> = row.try_get(name)?;
        Ok(match text {
            Some(t) => Some(serde_json::from_str(&t)?),
            None => None,
        })
    };
    let state: String = row.try_get("state")?;
    let kind: String = row.try_get("kind")?;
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
        cancel_requested: row.try_get("cancel_requested")?,
        created_at: row.try_get("created_at")?,
        started_at: row.try_get("started_at")?,
        finished_at: row.try_get("finished_at")?,
        outcome: row.try_get("outcome")?,
        summary: json("summary")?,
        error: json("error")?,
    })
}

fn lease_ms(options: &StoreOptions) -> i64 {
    i64::try_from(options.lease.as_millis()).unwrap_or(i64::MAX)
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
        migrate(&pool).await?;
        Ok(PgStore {
            pool,
            options,
            health: std::sync::Arc::default(),
        })
    }

    /// Versions applied, ascending (for tests and operators).
    pub async fn migrations(&self) -> Result<Vec<i64>, StoreError> {
        Ok(
            sqlx::query_scalar("SELECT version FROM quadsim_migrations ORDER BY version")
                .fetch_all(&self.pool)
                .await?,
        )
    }

    /// A listener on [`CHANNEL`], on its own connection.
    pub async fn listener(&self) -> Result<PgListener, StoreError> {
        let mut l = PgListener::connect_with(&self.pool).await?;
        l.listen_all([CHANNEL, DONE_CHANNEL]).await?;
        Ok(l)
    }

    pub(super) async fn probe(&self) -> Result<(), StoreError> {
        sqlx::query("INSERT INTO quadsim_probe (id, at) VALUES (1, quadsim_now_ms()) ON CONFLICT (id) DO UPDATE SET at = excluded.at")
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
            let existing = sqlx::query(
                "SELECT id, request_fingerprint FROM jobs WHERE coalesce(owner, '') = coalesce($1, '') AND idempotency_key = $2",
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
        let runs = jobs.iter().filter(|j| j.kind == JobKind::Run).count() as i64;
        if runs > 0 {
            // Taken after the idempotency lock, always in that order: no deadlock.
            sqlx::query("SELECT pg_advisory_xact_lock($1)")
                .bind(QUEUE_LOCK)
                .execute(&mut *tx)
                .await?;
            let depth: i64 = sqlx::query_scalar(
                "SELECT count(*) FROM jobs WHERE state = 'queued' AND kind = 'run'",
            )
            .fetch_one(&mut *tx)
            .await?;
            if depth + runs > max_queued {
                tx.rollback().await?;
                return Ok(Inserted::QueueFull { depth });
            }
        }
        let now: i64 = sqlx::query_scalar("SELECT quadsim_now_ms()")
            .fetch_one(&mut *tx)
            .await?;
        for (i, j) in jobs.iter().enumerate() {
            let (key, fp) = match (i, idem) {
                (0, Some(idem)) => (Some(idem.key.as_str()), Some(idem.fingerprint.as_str())),
                _ => (None, None),
            };
            sqlx::query(
                "INSERT INTO jobs (id, kind, parent_id, owner, state, name, spec, spec_hash, label, position, \
                 idempotency_key, request_fingerprint, created_at) VALUES ($1, $2, $3, $4, 'queued', $5, $6, $7, $8, $9, $10, $11, $12)",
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
        if jobs.iter().any(|j| j.kind == JobKind::Run) {
            sqlx::query("SELECT pg_notify($1, '')")
                .bind(CHANNEL)
                .execute(&mut *tx)
                .await?;
        }
        tx.commit().await?;
        Ok(Inserted::Created(top.id.clone()))
    }

    pub(super) async fn get(&self, id: &str) -> Result<Option<JobRecord>, StoreError> {
        let row = sqlx::query(concat!("SELECT ", columns!(), " FROM jobs WHERE id = $1"))
            .bind(id)
            .fetch_optional(&self.pool)
            .await?;
        row.as_ref().map(record).transpose()
    }

    pub(super) async fn children(&self, parent_id: &str) -> Result<Vec<JobRecord>, StoreError> {
        let rows = sqlx::query(concat!(
            "SELECT ",
            columns!(),
            " FROM jobs WHERE parent_id = $1 ORDER BY position, id"
        ))
        .bind(parent_id)
        .fetch_all(&self.pool)
        .await?;
        rows.iter().map(record).collect()
    }

    pub(super) async fn unfinished_children(&self, parent_id: &str) -> Result<i64, StoreError> {
        let n: i64 = sqlx::query_scalar(
            "SELECT count(*) FROM jobs WHERE parent_id = $1 AND state IN ('queued', 'running')",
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
             AND ($1::text IS NULL OR owner = $1) AND ($2::text IS NULL OR state = $2) \
             AND ($3::text IS NULL OR kind = $3) \
             AND (created_at < $4 OR (created_at = $4 AND ($5 = '' OR id < $5))) \
             ORDER BY created_at DESC, id DESC LIMIT $6"
        ))
        .bind(&q.owner)
        .bind(q.state.map(JobState::as_str))
        .bind(q.kind.map(JobKind::as_str))
        .bind(before_t)
        .bind(&before_id)
        .bind(q.limit)
        .fetch_all(&self.pool)
        .await?;
        rows.iter().map(record).collect()
    }

    pub(super) async fn queue_depth(&self) -> Result<i64, StoreError> {
        Ok(
            sqlx::query_scalar("SELECT count(*) FROM jobs WHERE state = 'queued' AND kind = 'run'")
                .fetch_one(&self.pool)
                .await?,
        )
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
        // One autocommit statement read to its end (see the SQLite store's `claim`): a
        // failed commit is an error, not a claim.
        let rows = sqlx::query(concat!(
            "WITH next AS MATERIALIZED (\
                 SELECT id FROM jobs WHERE state = 'queued' AND kind = 'run' \
                 ORDER BY created_at, id LIMIT 1 FOR UPDATE SKIP LOCKED) \
             UPDATE jobs SET state = 'running', attempts = attempts + 1, lease = $1, lease_owner = $2, \
                 lease_expires_at = quadsim_now_ms() + $3, \
                 started_at = coalesce(started_at, quadsim_now_ms()), progress = 0 \
             WHERE id IN (SELECT id FROM next) RETURNING ",
            columns!()
        ))
        .bind(&lease)
        .bind(worker)
        .bind(lease_ms(&self.options))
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
        // Read to its end, like `claim`.
        let rows = sqlx::query(
            "UPDATE jobs SET progress = $1, lease_expires_at = quadsim_now_ms() + $2 \
             WHERE id = $3 AND lease = $4 AND state = 'running' RETURNING cancel_requested",
        )
        .bind(progress)
        .bind(lease_ms(&self.options))
        .bind(id)
        .bind(lease)
        .fetch_all(&self.pool)
        .await?;
        match rows.first() {
            Some(r) => Ok(Some(r.try_get::<bool, _>("cancel_requested")?)),
            None => Ok(None),
        }
    }

    pub(super) async fn complete(
        &self,
        id: &str,
        lease: &str,
        c: Completion,
    ) -> Result<bool, StoreError> {
        let mut tx = self.pool.begin().await?;
        let done = sqlx::query(
            "UPDATE jobs SET state = 'succeeded', progress = 1, finished_at = quadsim_now_ms(), outcome = $1, \
             summary = $2, lease = NULL, lease_expires_at = NULL \
             WHERE id = $3 AND lease = $4 AND state = 'running'",
        )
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
        sqlx::query(
            "INSERT INTO results (job_id, parquet, etag) VALUES ($1, $2, $3) \
             ON CONFLICT (job_id) DO UPDATE SET parquet = excluded.parquet, etag = excluded.etag",
        )
        .bind(id)
        .bind(c.parquet)
        .bind(&c.etag)
        .execute(&mut *tx)
        .await?;
        notify_done(&mut tx, id).await?;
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
            "UPDATE jobs SET state = $1, finished_at = quadsim_now_ms(), error = $2, lease = NULL, \
             lease_expires_at = NULL WHERE id = $3 AND lease = $4 AND state = 'running'",
        )
        .bind(state.as_str())
        .bind(error.map(Value::to_string))
        .bind(id)
        .bind(lease)
        .execute(&self.pool)
        .await?
        .rows_affected();
        if n > 0 {
            sqlx::query(DONE_NOTIFY)
                .bind(DONE_CHANNEL)
                .bind(id)
                .execute(&self.pool)
                .await?;
        }
        Ok(n > 0)
    }

    pub(super) async fn release(&self, id: &str, lease: &str) -> Result<bool, StoreError> {
        let n = sqlx::query(
            "UPDATE jobs SET state = 'queued', lease = NULL, lease_owner = NULL, lease_expires_at = NULL, \
             progress = 0, attempts = greatest(attempts - 1, 0) \
             WHERE id = $1 AND lease = $2 AND state = 'running'",
        )
        .bind(id)
        .bind(lease)
        .execute(&self.pool)
        .await?
        .rows_affected();
        if n > 0 {
            // Another process's idle worker can take it now rather than at its next poll.
            sqlx::query("SELECT pg_notify($1, '')")
                .bind(CHANNEL)
                .execute(&self.pool)
                .await?;
        }
        Ok(n > 0)
    }

    pub(super) async fn request_cancel(&self, ids: &[String]) -> Result<u64, StoreError> {
        let mut tx = self.pool.begin().await?;
        let queued = sqlx::query(
            "UPDATE jobs SET state = 'cancelled', finished_at = quadsim_now_ms(), cancel_requested = true \
             WHERE id = ANY($1) AND state = 'queued'",
        )
        .bind(ids)
        .execute(&mut *tx)
        .await?
        .rows_affected();
        let running = sqlx::query(
            "UPDATE jobs SET cancel_requested = true WHERE id = ANY($1) AND state = 'running'",
        )
        .bind(ids)
        .execute(&mut *tx)
        .await?
        .rows_affected();
        tx.commit().await?;
        Ok(queued + running)
    }

    pub(super) async fn delete(&self, id: &str) -> Result<bool, StoreError> {
        let n = sqlx::query("DELETE FROM jobs WHERE id = $1")
            .bind(id)
            .execute(&self.pool)
            .await?
            .rows_affected();
        Ok(n > 0)
    }

    pub(super) async fn result(&self, id: &str) -> Result<Option<(Vec<u8>, String)>, StoreError> {
        let row = sqlx::query("SELECT parquet, etag FROM results WHERE job_id = $1")
            .bind(id)
            .fetch_optional(&self.pool)
            .await?;
        Ok(match row {
            Some(r) => Some((r.try_get("parquet")?, r.try_get("etag")?)),
            None => None,
        })
    }

    pub(super) async fn requeue_orphans(&self) -> Result<u64, StoreError> {
        // Other processes share this database: a `running` row may belong to a live worker
        // elsewhere. Orphans are found by lease expiry instead ([`PgStore::reap_expired`]).
        Ok(0)
    }

    pub(super) async fn reap_expired(&self) -> Result<Reaped, StoreError> {
        let mut tx = self.pool.begin().await?;
        // SKIP LOCKED: two processes reaping at once split the rows instead of waiting.
        let rows = sqlx::query(
            "SELECT id, lease, lease_owner, attempts, errors, quadsim_now_ms() AS now FROM jobs \
             WHERE state = 'running' AND lease_expires_at < quadsim_now_ms() \
             ORDER BY lease_expires_at LIMIT 100 FOR UPDATE SKIP LOCKED",
        )
        .fetch_all(&mut *tx)
        .await?;
        let mut reaped = Reaped::default();
        for row in rows {
            let expired = super::Expired {
                id: row.try_get("id")?,
                lease_owner: row.try_get("lease_owner")?,
                attempts: row.try_get("attempts")?,
                errors: row.try_get("errors")?,
                now_ms: row.try_get("now")?,
            };
            let lease: Option<String> = row.try_get("lease")?;
            let verdict = expired.verdict(self.options.max_attempts);
            match &verdict.error {
                None => {
                    sqlx::query(
                        "UPDATE jobs SET state = 'queued', lease = NULL, lease_owner = NULL, \
                         lease_expires_at = NULL, progress = 0, errors = $1 WHERE id = $2 AND lease = $3",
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
                        "UPDATE jobs SET state = 'failed', finished_at = quadsim_now_ms(), lease = NULL, \
                         lease_expires_at = NULL, errors = $1, error = $2 WHERE id = $3 AND lease = $4",
                    )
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
        if reaped.requeued > 0 {
            sqlx::query("SELECT pg_notify($1, '')")
                .bind(CHANNEL)
                .execute(&mut *tx)
                .await?;
        }
        tx.commit().await?;
        Ok(reaped)
    }

    pub(super) async fn purge_finished_before(&self, cutoff_ms: i64) -> Result<u64, StoreError> {
        let n = sqlx::query(
            "DELETE FROM jobs WHERE parent_id IS NULL AND created_at < $1 AND \
             ((kind = 'run' AND state IN ('succeeded', 'failed', 'cancelled') AND finished_at < $1) OR \
              (kind != 'run' AND NOT EXISTS (SELECT 1 FROM jobs c WHERE c.parent_id = jobs.id AND \
                 (c.state IN ('queued', 'running') OR c.finished_at >= $1))))",
        )
        .bind(cutoff_ms)
        .execute(&self.pool)
        .await?
        .rows_affected();
        Ok(n)
    }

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

async fn notify_done(
    tx: &mut sqlx::Transaction<'_, sqlx::Postgres>,
    id: &str,
) -> Result<(), StoreError> {
    sqlx::query(DONE_NOTIFY)
        .bind(DONE_CHANNEL)
        .bind(id)
        .execute(&mut **tx)
        .await?;
    Ok(())
}

async fn migrate(pool: &PgPool) -> Result<(), StoreError> {
    let mut tx = pool.begin().await?;
    // Transaction-scoped: released at commit or rollback, even if this process dies.
    sqlx::query("SELECT pg_advisory_xact_lock($1)")
        .bind(MIGRATION_LOCK)
        .execute(&mut *tx)
        .await?;
    sqlx::raw_sql(
        "CREATE TABLE IF NOT EXISTS quadsim_migrations (version BIGINT PRIMARY KEY, \
         description TEXT NOT NULL, applied_at TIMESTAMPTZ NOT NULL DEFAULT now())",
    )
    .execute(&mut *tx)
    .await?;
    let applied: Vec<i64> = sqlx::query_scalar("SELECT version FROM quadsim_migrations")
        .fetch_all(&mut *tx)
        .await?;
    for (version, description, sql) in MIGRATIONS {
        if applied.contains(version) {
            continue;
        }
        sqlx::raw_sql(*sql).execute(&mut *tx).await?;
        sqlx::query("INSERT INTO quadsim_migrations (version, description) VALUES ($1, $2)")
            .bind(version)
            .bind(description)
            .execute(&mut *tx)
            .await?;
        tracing::info!(version, description, "database migration applied");
    }
    tx.commit().await?;
    Ok(())
}
