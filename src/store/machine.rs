//! The queue's state machine, written once for both backends: one small function per
//! transition (claim, heartbeat, complete, finish, release, cancel, reap) and per read,
//! and one migration mechanism. A backend supplies only what differs: its statements
//! where the SQL dialects differ ([`statements!`] takes them, and its clock expression,
//! and spells every other statement once for both), how a write transaction begins
//! (SQLite takes the write lock first), and what it announces after a commit
//! (PostgreSQL's `NOTIFY`; nothing in-process). The conformance suite in
//! `tests/it/store.rs` runs on both and is the judge.
//!
//! Placeholders are `$N` in every statement: PostgreSQL's, and SQLite's numbered named
//! parameters (bound by number, however often and in whatever order they appear).

/// The statements of one backend: the shared ones spelled here once with the backend's
/// clock (`now`: an SQL expression of the current unix time in ms), the dialect's own
/// passed in.
macro_rules! statements {
    (
        now: ($($now:tt)*),
        lock: $lock:expr,
        probe: $probe:expr,
        reap_select: $reap_select:expr,
        cancel_guard: $cancel_guard:expr,
        cancel_queued: $cancel_queued:expr,
        cancel_running: $cancel_running:expr
        ,
        completions: $completions:expr,
        chunk_fence: $fence:expr $(,)?
    ) => {
        $crate::store::machine::Statements {
            now: concat!("SELECT ", $($now)*),
            probe: $probe,
            claim: claim!(($($now)*), $lock, "", "1"),
            claim_siblings: claim!(($($now)*), $lock, " AND parent_id = $4", "$5"),
            reap_select: $reap_select,
            cancel_guard: $cancel_guard,
            cancel_queued: $cancel_queued,
            cancel_running: $cancel_running,
            get: concat!("SELECT ", columns!(), " FROM jobs WHERE id = $1"),
            children: concat!(
                "SELECT ",
                columns!(),
                " FROM jobs WHERE parent_id = $1 ORDER BY position, id"
            ),
            children_page: concat!(
                "SELECT ",
                columns!(),
                " FROM jobs WHERE parent_id = $1 AND position > $2 ORDER BY position, id LIMIT $3"
            ),
            tally: "SELECT state, count(*) AS n, sum(progress) AS progress, \
                    max(finished_at) AS finished FROM jobs WHERE parent_id = $1 GROUP BY state",
            unfinished_children: "SELECT count(*) FROM jobs WHERE parent_id = $1 \
                                  AND state IN ('queued', 'running')",
            list: concat!(
                "SELECT ",
                columns!(),
                " FROM jobs WHERE parent_id IS NULL \
                 AND (CAST($1 AS TEXT) IS NULL OR owner = $1) \
                 AND (CAST($2 AS TEXT) IS NULL OR state = $2) \
                 AND (CAST($3 AS TEXT) IS NULL OR kind = $3) \
                 AND (created_at < $4 OR (created_at = $4 AND ($5 = '' OR id < $5))) \
                 ORDER BY created_at DESC, id DESC LIMIT $6"
            ),
            queue_depth: "SELECT count(*) FROM jobs WHERE state = 'queued' AND kind = 'run'",
            counts: "SELECT state, count(*) AS n FROM jobs WHERE kind = 'run' GROUP BY state",
            find_key: "SELECT id, request_fingerprint FROM jobs \
                       WHERE coalesce(owner, '') = coalesce($1, '') AND idempotency_key = $2",
            insert: "INSERT INTO jobs (id, kind, parent_id, owner, state, name, spec, spec_hash, \
                     label, position, idempotency_key, request_fingerprint, created_at, keep, \
                     error, finished_at) \
                     VALUES ($1, $2, $3, $4, $13, $5, $6, $7, $8, $9, $10, $11, $12, $14, $15, $16)",
            // Every row of the lease is renewed; only the one running now has progress.
            heartbeat: concat!(
                "UPDATE jobs SET progress = CASE WHEN id = $3 THEN $1 ELSE progress END, \
                 lease_expires_at = ",
                $($now)*,
                " + $2 WHERE lease = $4 AND state = 'running' RETURNING id, cancel_requested"
            ),
            complete: concat!(
                "UPDATE jobs SET state = 'succeeded', progress = 1, finished_at = ",
                $($now)*,
                ", outcome = $1, summary = $2, lease = NULL, lease_expires_at = NULL \
                 WHERE id = $3 AND lease = $4 AND state = 'running'"
            ),
            complete_chunk: complete_chunk!(($($now)*), $completions, $fence),
            store_result: "INSERT INTO results (job_id, parquet, etag) VALUES ($1, $2, $3) \
                           ON CONFLICT (job_id) DO UPDATE SET parquet = excluded.parquet, \
                           etag = excluded.etag",
            finish: concat!(
                "UPDATE jobs SET state = $1, finished_at = ",
                $($now)*,
                ", error = $2, lease = NULL, lease_expires_at = NULL \
                 WHERE id = $3 AND lease = $4 AND state = 'running'"
            ),
            // A release is not an attempt: the worker gave the job back unrun.
            release: "UPDATE jobs SET state = 'queued', lease = NULL, lease_owner = NULL, \
                      lease_expires_at = NULL, progress = 0, \
                      attempts = CASE WHEN attempts > 0 THEN attempts - 1 ELSE 0 END \
                      WHERE id = $1 AND lease = $2 AND state = 'running'",
            delete: "DELETE FROM jobs WHERE id = $1",
            result: "SELECT parquet, etag FROM results WHERE job_id = $1",
            reap_requeue: "UPDATE jobs SET state = 'queued', lease = NULL, lease_owner = NULL, \
                           lease_expires_at = NULL, progress = 0, errors = $1 \
                           WHERE id = $2 AND lease = $3",
            reap_fail: concat!(
                "UPDATE jobs SET state = 'failed', finished_at = ",
                $($now)*,
                ", lease = NULL, lease_expires_at = NULL, errors = $1, error = $2 \
                 WHERE id = $3 AND lease = $4"
            ),
            // A parent is purged with its children (ON DELETE CASCADE) once every child
            // is final.
            purge: "DELETE FROM jobs WHERE parent_id IS NULL AND created_at < $1 AND \
                    ((kind = 'run' AND state IN ('succeeded', 'failed', 'cancelled') \
                      AND finished_at < $1) OR \
                     (kind != 'run' AND NOT EXISTS (SELECT 1 FROM jobs c \
                      WHERE c.parent_id = jobs.id AND \
                      (c.state IN ('queued', 'running') OR c.finished_at >= $1))))",
            migrations_table: "CREATE TABLE IF NOT EXISTS quadsim_migrations (\
                               version BIGINT PRIMARY KEY, description TEXT NOT NULL)",
            migrations_applied: "SELECT version FROM quadsim_migrations ORDER BY version",
            migration_record: "INSERT INTO quadsim_migrations (version, description) \
                               VALUES ($1, $2)",
        }
    };
}

/// A chunk's summary-only successes in one statement: `$completions` is the backend's
/// spelling of a relation `v` of `{id, outcome, summary}` read from the JSON array `$1`
/// (the summary as JSON text, stored as given), `$fence` its test of the lease (`$2`) and
/// state. One statement rather than one per job: a transaction that awaits 64 statements
/// holds the write lock for their round trips (on SQLite, through sqlx's connection
/// thread, a POST waited 9–14 ms behind a chunk's settle and claim, seen in sqlx's
/// statement log; on PostgreSQL each is a network round trip).
macro_rules! complete_chunk {
    (($($now:tt)*), $completions:expr, $fence:expr) => {
        concat!(
            "UPDATE jobs SET state = 'succeeded', progress = 1, finished_at = ",
            $($now)*,
            ", outcome = v.outcome, summary = v.summary, lease = NULL, lease_expires_at = NULL \
             FROM ",
            $completions,
            " WHERE jobs.id = v.id AND ",
            $fence,
            " RETURNING jobs.id"
        )
    };
}

/// queued → running: the oldest queued runs (`$filter` narrows them, `$limit` counts
/// them) under lease `$1` of worker `$2` for `$3` ms, returning their rows. The candidates
/// are chosen in a `MATERIALIZED` CTE with the backend's row lock (`$lock`: PostgreSQL's
/// `FOR UPDATE SKIP LOCKED`; nothing in SQLite, whose writers are serialised): the fence
/// keeps the planner from re-running the LIMIT subquery and updating more rows than asked
/// (Oban's `basic.ex` engine), and concurrent claimers never block on, or both take, a row.
macro_rules! claim {
    (($($now:tt)*), $lock:expr, $filter:expr, $limit:expr) => {
        concat!(
            "WITH next AS MATERIALIZED (SELECT id FROM jobs \
             WHERE state = 'queued' AND kind = 'run'",
            $filter,
            " ORDER BY created_at, id LIMIT ",
            $limit,
            $lock,
            ") UPDATE jobs SET state = 'running', attempts = attempts + 1, lease = $1, \
             lease_owner = $2, lease_expires_at = ",
            $($now)*,
            " + $3, started_at = coalesce(started_at, ",
            $($now)*,
            "), progress = 0 WHERE id IN (SELECT id FROM next) RETURNING ",
            columns!()
        )
    };
}

/// The columns of a [`super::JobRecord`], as a macro so statements stay `&'static str`
/// (sqlx 0.9 refuses dynamic SQL unless audited).
macro_rules! columns {
    () => {
        "id, kind, parent_id, owner, state, name, spec, spec_hash, label, position, attempts, \
         progress, cancel_requested, created_at, started_at, finished_at, outcome, summary, error, \
         keep"
    };
}

/// Every statement the state machine runs (see [`statements!`]).
#[derive(Debug)]
pub(super) struct Statements {
    pub(super) now: &'static str,
    pub(super) probe: &'static str,
    pub(super) claim: &'static str,
    pub(super) claim_siblings: &'static str,
    pub(super) reap_select: &'static str,
    /// Run first in a cancel's transaction: PostgreSQL's lock wait bound (a cancel that
    /// waits on a worker's rows gives up and is retried, instead of deadlocking with it).
    pub(super) cancel_guard: &'static str,
    pub(super) cancel_queued: &'static str,
    pub(super) cancel_running: &'static str,
    pub(super) get: &'static str,
    pub(super) children: &'static str,
    pub(super) children_page: &'static str,
    pub(super) tally: &'static str,
    pub(super) unfinished_children: &'static str,
    pub(super) list: &'static str,
    pub(super) queue_depth: &'static str,
    pub(super) counts: &'static str,
    pub(super) find_key: &'static str,
    pub(super) insert: &'static str,
    pub(super) heartbeat: &'static str,
    pub(super) complete: &'static str,
    pub(super) complete_chunk: &'static str,
    pub(super) store_result: &'static str,
    pub(super) finish: &'static str,
    pub(super) release: &'static str,
    pub(super) delete: &'static str,
    pub(super) result: &'static str,
    pub(super) reap_requeue: &'static str,
    pub(super) reap_fail: &'static str,
    pub(super) purge: &'static str,
    pub(super) migrations_table: &'static str,
    pub(super) migrations_applied: &'static str,
    pub(super) migration_record: &'static str,
}

/// The indexes chunked claims need, the same SQL in both dialects (a migration of each
/// backend). A chunk takes the next queued runs of one parent, a heartbeat renews every
/// row of its lease, and a batch's waiters count its unfinished children every 20 ms:
/// without these, each is a scan of the batch or of the table (the count alone took a
/// quarter of the CPU of a 10⁴-job study, measured with perf).
pub(super) const CHUNK_INDEXES: &str = "CREATE INDEX jobs_queue_parent ON jobs (parent_id, created_at, id) \
     WHERE state = 'queued' AND kind = 'run'; \
     CREATE INDEX jobs_lease ON jobs (lease) WHERE state = 'running'; \
     CREATE INDEX jobs_unfinished ON jobs (parent_id) WHERE state IN ('queued', 'running');";

/// Whose write transaction begins: the API's (a submission, a cancel: a request waits for
/// it) or a worker's or the reaper's (claims, settles: nobody waits on the line). A backend
/// with one writer at a time lets the API's go first (`sqlite`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Writer {
    Api,
    Worker,
}

/// One schema migration: applied once, in order, in one transaction with its record.
pub(super) type Migration = (i64, &'static str, &'static str);

/// The transitions and reads of the queue for one backend type: `$store` has `pool`,
/// `options`, `const SQL: Statements`, `const MIGRATIONS`, and the hooks `clock` (the time
/// an insert stamps its rows with), `begin_write` (a write transaction and the turn that
/// must outlive it), `begin_migration`, `adopt_legacy`,
/// `announce_work` and `announce_done` (each in a transaction: delivered at commit).
macro_rules! state_machine {
    ($store:ty, $db:ty) => {
        fn record(row: &<$db as sqlx::Database>::Row) -> Result<JobRecord, StoreError> {
            use sqlx::Row;
            let json = |name: &str| -> Result<Option<serde_json::Value>, StoreError> {
                let text: Option<String> = row.try_get(name)?;
                Ok(match text {
                    Some(t) => Some(serde_json::from_str(&t)?),
                    None => None,
                })
            };
            let text = |column: &'static str| -> Result<String, StoreError> {
                Ok(row.try_get(column)?)
            };
            let unknown = |column: &'static str, value: String| StoreError::Unknown { column, value };
            let kind = text("kind")?;
            let kind = JobKind::parse(&kind).ok_or_else(|| unknown("kind", kind))?;
            let state = text("state")?;
            let state = JobState::parse(&state).ok_or_else(|| unknown("state", state))?;
            let keep = text("keep")?;
            let keep = Keep::parse(&keep).ok_or_else(|| unknown("keep", keep))?;
            Ok(JobRecord {
                id: row.try_get("id")?,
                kind,
                parent_id: row.try_get("parent_id")?,
                owner: row.try_get("owner")?,
                state,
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
                keep,
            })
        }

        /// Applies every migration not yet applied, each in one transaction with its
        /// record, the first under the backend's write lock (replicas starting together
        /// apply each one exactly once).
        async fn migrate(store: &$store) -> Result<(), StoreError> {
            let (_turn, mut tx) = store.begin_migration().await?;
            sqlx::query(<$store>::SQL.migrations_table)
                .execute(&mut *tx)
                .await?;
            let applied: Vec<i64> = sqlx::query_scalar(<$store>::SQL.migrations_applied)
                .fetch_all(&mut *tx)
                .await?;
            let applied = store.adopt_legacy(&mut tx, applied).await?;
            for (version, description, sql) in <$store>::MIGRATIONS {
                if applied.contains(version) {
                    continue;
                }
                sqlx::raw_sql(*sql).execute(&mut *tx).await?;
                sqlx::query(<$store>::SQL.migration_record)
                    .bind(version)
                    .bind(description)
                    .execute(&mut *tx)
                    .await?;
                tracing::info!(version, description, "database migration applied");
            }
            tx.commit().await?;
            Ok(())
        }

        impl $store {
            fn lease_ms(&self) -> i64 {
                i64::try_from(self.options.lease.as_millis()).unwrap_or(i64::MAX)
            }

            /// Versions applied, ascending (for tests and operators).
            pub async fn migrations(&self) -> Result<Vec<i64>, StoreError> {
                Ok(sqlx::query_scalar(Self::SQL.migrations_applied)
                    .fetch_all(&self.pool)
                    .await?)
            }

            pub(super) async fn probe(&self) -> Result<(), StoreError> {
                self.space_for_writes().await?;
                sqlx::query(Self::SQL.probe).execute(&self.pool).await?;
                Ok(())
            }

            /// The idempotency check inside an insert's transaction: `Some` answer when
            /// the key was used before.
            async fn replay(
                tx: &mut sqlx::Transaction<'_, $db>,
                owner: &Option<String>,
                idem: Option<&Idempotency>,
            ) -> Result<Option<Inserted>, StoreError> {
                let Some(idem) = idem else {
                    return Ok(None);
                };
                let existing = sqlx::query(Self::SQL.find_key)
                    .bind(owner)
                    .bind(&idem.key)
                    .fetch_optional(&mut **tx)
                    .await?;
                Self::keyed(existing, idem)
            }

            /// What a stored key's row says of a request with `idem`.
            fn keyed(
                existing: Option<<$db as sqlx::Database>::Row>,
                idem: &Idempotency,
            ) -> Result<Option<Inserted>, StoreError> {
                use sqlx::Row;
                let Some(row) = existing else {
                    return Ok(None);
                };
                let id: String = row.try_get("id")?;
                let fp: Option<String> = row.try_get("request_fingerprint")?;
                Ok(Some(if fp.as_deref() == Some(idem.fingerprint.as_str()) {
                    Inserted::Replayed(id)
                } else {
                    Inserted::KeyReused
                }))
            }

            /// What an idempotency key already names, read outside any insert: a
            /// submission asks first, so that a replay is answered without its expansion
            /// (the insert checks again in its own transaction, where it is exact).
            pub(super) async fn find_key(
                &self,
                owner: &Option<String>,
                idem: &Idempotency,
            ) -> Result<Option<Inserted>, StoreError> {
                let existing = sqlx::query(Self::SQL.find_key)
                    .bind(owner)
                    .bind(&idem.key)
                    .fetch_optional(&self.pool)
                    .await?;
                Self::keyed(existing, idem)
            }

            /// Writes the rows of one insert (the key on the first), all at one time.
            async fn insert_rows(
                tx: &mut sqlx::Transaction<'_, $db>,
                jobs: &[NewJob],
                idem: Option<&Idempotency>,
            ) -> Result<(), StoreError> {
                let now = Self::clock(tx).await?;
                for (i, j) in jobs.iter().enumerate() {
                    let (key, fp) = match (i, idem) {
                        (0, Some(idem)) => {
                            (Some(idem.key.as_str()), Some(idem.fingerprint.as_str()))
                        }
                        _ => (None, None),
                    };
                    sqlx::query(Self::SQL.insert)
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
                        .bind(if j.failed.is_some() {
                            "failed"
                        } else {
                            "queued"
                        })
                        .bind(j.keep.as_str())
                        .bind(j.failed.as_ref().map(serde_json::Value::to_string))
                        .bind(j.failed.as_ref().map(|_| now))
                        .execute(&mut **tx)
                        .await?;
                }
                if jobs.iter().any(NewJob::queued) {
                    Self::announce_work(tx).await?;
                }
                Ok(())
            }

            pub(super) async fn get(&self, id: &str) -> Result<Option<JobRecord>, StoreError> {
                let row = sqlx::query(Self::SQL.get)
                    .bind(id)
                    .fetch_optional(&self.pool)
                    .await?;
                row.as_ref().map(record).transpose()
            }

            pub(super) async fn children(
                &self,
                parent_id: &str,
            ) -> Result<Vec<JobRecord>, StoreError> {
                let rows = sqlx::query(Self::SQL.children)
                    .bind(parent_id)
                    .fetch_all(&self.pool)
                    .await?;
                rows.iter().map(record).collect()
            }

            pub(super) async fn children_page(
                &self,
                parent_id: &str,
                after_position: i64,
                limit: i64,
            ) -> Result<Vec<JobRecord>, StoreError> {
                let rows = sqlx::query(Self::SQL.children_page)
                    .bind(parent_id)
                    .bind(after_position)
                    .bind(limit)
                    .fetch_all(&self.pool)
                    .await?;
                rows.iter().map(record).collect()
            }

            pub(super) async fn tally(&self, parent_id: &str) -> Result<GroupTally, StoreError> {
                use sqlx::Row;
                let rows = sqlx::query(Self::SQL.tally)
                    .bind(parent_id)
                    .fetch_all(&self.pool)
                    .await?;
                let mut by_state = Vec::with_capacity(rows.len());
                for row in &rows {
                    by_state.push((
                        row.try_get::<String, _>("state")?,
                        row.try_get::<i64, _>("n")?,
                        row.try_get::<f64, _>("progress")?,
                        row.try_get::<Option<i64>, _>("finished")?,
                    ));
                }
                Ok(GroupTally::from_rows(by_state))
            }

            pub(super) async fn unfinished_children(
                &self,
                parent_id: &str,
            ) -> Result<i64, StoreError> {
                Ok(sqlx::query_scalar(Self::SQL.unfinished_children)
                    .bind(parent_id)
                    .fetch_one(&self.pool)
                    .await?)
            }

            pub(super) async fn list(&self, q: &ListQuery) -> Result<Vec<JobRecord>, StoreError> {
                let (before_t, before_id) = q.before.clone().unwrap_or((i64::MAX, String::new()));
                let rows = sqlx::query(Self::SQL.list)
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
                Ok(sqlx::query_scalar(Self::SQL.queue_depth)
                    .fetch_one(&self.pool)
                    .await?)
            }

            pub(super) async fn counts(&self) -> Result<Vec<(JobState, i64)>, StoreError> {
                let rows: Vec<(String, i64)> = sqlx::query_as(Self::SQL.counts)
                    .fetch_all(&self.pool)
                    .await?;
                Ok(super::state_counts(rows))
            }

            /// queued → running: the oldest queued run, leased to `worker`, and with it,
            /// when it has a parent, up to `size(first) − 1` more queued runs of that
            /// parent in queue order, all under one lease, in one transaction (a commit
            /// that fails, on a full disk, is an error here, and no worker runs a job
            /// nobody gave it). The chunk's rows come back in their parent's order.
            pub(super) async fn claim_chunk(
                &self,
                worker: &str,
                size: impl FnOnce(&JobRecord) -> i64,
            ) -> Result<Option<Chunk>, StoreError> {
                let lease = uuid::Uuid::now_v7().to_string();
                let (_turn, mut tx) = self.begin_write(Writer::Worker).await?;
                let rows = sqlx::query(Self::SQL.claim)
                    .bind(&lease)
                    .bind(worker)
                    .bind(self.lease_ms())
                    .fetch_all(&mut *tx)
                    .await?;
                let Some(first) = rows.first() else {
                    tx.rollback().await?;
                    return Ok(None);
                };
                let mut jobs = vec![record(first)?];
                let more = size(&jobs[0]).saturating_sub(1);
                if more > 0
                    && let Some(parent) = jobs[0].parent_id.clone()
                {
                    let rows = sqlx::query(Self::SQL.claim_siblings)
                        .bind(&lease)
                        .bind(worker)
                        .bind(self.lease_ms())
                        .bind(&parent)
                        .bind(more)
                        .fetch_all(&mut *tx)
                        .await?;
                    for row in &rows {
                        jobs.push(record(row)?);
                    }
                    jobs.sort_by_key(|j| j.position);
                }
                tx.commit().await?;
                Ok(Some(Chunk { lease, jobs }))
            }

            /// running → running: every row of the lease renewed, progress on `current`;
            /// the rows still held, each with whether a cancel was asked (a row missing
            /// is lost: deleted, or reaped and claimed elsewhere). Read to its end, so a
            /// failed commit is an error.
            pub(super) async fn heartbeat_chunk(
                &self,
                lease: &str,
                current: &str,
                progress: f64,
            ) -> Result<Vec<(String, bool)>, StoreError> {
                use sqlx::Row;
                let rows = sqlx::query(Self::SQL.heartbeat)
                    .bind(progress)
                    .bind(self.lease_ms())
                    .bind(current)
                    .bind(lease)
                    .fetch_all(&self.pool)
                    .await?;
                rows.iter()
                    .map(|r| Ok((r.try_get("id")?, r.try_get::<bool, _>("cancel_requested")?)))
                    .collect()
            }

            /// The ends of a chunk's jobs (children of one parent) in one transaction, each
            /// fenced by the lease
            /// (`true` where written): running → succeeded with the result, → failed or
            /// cancelled, or → queued again without an attempt (a release: the worker gave
            /// the job back unrun).
            pub(super) async fn settle(
                &self,
                lease: &str,
                ends: Vec<(String, Settle)>,
            ) -> Result<Vec<bool>, StoreError> {
                let (_turn, mut tx) = self.begin_write(Writer::Worker).await?;
                let mut written = vec![false; ends.len()];
                let mut ended = Vec::with_capacity(ends.len());
                let mut released = false;
                // The summary-only successes (a study's bulk) in one statement (see
                // `complete_chunk!`).
                let summary_only = |end: &Settle| {
                    matches!(end, Settle::Succeeded(c) if c.result.is_none())
                };
                let bulk: Vec<serde_json::Value> = ends
                    .iter()
                    .filter_map(|(id, end)| match end {
                        Settle::Succeeded(c) if c.result.is_none() => Some(serde_json::json!({
                            "id": id, "outcome": c.outcome, "summary": c.summary.to_string(),
                        })),
                        _ => None,
                    })
                    .collect();
                if !bulk.is_empty() {
                    let done: std::collections::HashSet<String> =
                        sqlx::query_scalar(Self::SQL.complete_chunk)
                            .bind(serde_json::Value::Array(bulk).to_string())
                            .bind(lease)
                            .fetch_all(&mut *tx)
                            .await?
                            .into_iter()
                            .collect();
                    for (i, (id, _)) in ends.iter().enumerate() {
                        if done.contains(id) {
                            written[i] = true;
                            ended.push(id.clone());
                        }
                    }
                }
                for (i, (id, end)) in ends.into_iter().enumerate() {
                    let (n, terminal) = match end {
                        ref end if summary_only(end) => continue,
                        Settle::Succeeded(c) => {
                            let n = sqlx::query(Self::SQL.complete)
                                .bind(&c.outcome)
                                .bind(c.summary.to_string())
                                .bind(&id)
                                .bind(lease)
                                .execute(&mut *tx)
                                .await?
                                .rows_affected();
                            if n > 0
                                && let Some((parquet, etag)) = c.result
                            {
                                sqlx::query(Self::SQL.store_result)
                                    .bind(&id)
                                    .bind(parquet)
                                    .bind(etag)
                                    .execute(&mut *tx)
                                    .await?;
                            }
                            (n, true)
                        }
                        Settle::Ended { state, error } => {
                            let n = sqlx::query(Self::SQL.finish)
                                .bind(state.as_str())
                                .bind(error.as_ref().map(serde_json::Value::to_string))
                                .bind(&id)
                                .bind(lease)
                                .execute(&mut *tx)
                                .await?
                                .rows_affected();
                            (n, true)
                        }
                        Settle::Released => {
                            let n = sqlx::query(Self::SQL.release)
                                .bind(&id)
                                .bind(lease)
                                .execute(&mut *tx)
                                .await?
                                .rows_affected();
                            released |= n > 0;
                            (n, false)
                        }
                    };
                    if n > 0 && terminal {
                        ended.push(id);
                    }
                    written[i] = n > 0;
                }
                if !ended.is_empty() {
                    Self::announce_done(&mut tx, &ended).await?;
                }
                if released {
                    // Another process's idle worker can take them now, not at its next poll.
                    Self::announce_work(&mut tx).await?;
                }
                tx.commit().await?;
                Ok(written)
            }

            /// queued → cancelled at once; running ones flagged (their heartbeat reads it).
            /// A cancel of many rows races the workers settling some of them: on PostgreSQL
            /// either may wait on the other's rows. The cancel waits at most its guard's
            /// bound, and a conflict (a deadlock, a lock not granted, a serialization
            /// failure) is retried with backoff, [`CANCEL_ATTEMPTS`] times in all.
            pub(super) async fn request_cancel(&self, ids: &[String]) -> Result<u64, StoreError> {
                let ids = serde_json::Value::from(ids.to_vec()).to_string();
                let mut attempt = 1;
                loop {
                    match self.cancel_once(&ids).await {
                        Err(e) if e.is_conflict() && attempt < super::CANCEL_ATTEMPTS => {
                            tracing::debug!(attempt, "cancel conflicted with a worker, retried: {e}");
                            let backoff_ms = 10u64 << attempt.min(6);
                            tokio::time::sleep(std::time::Duration::from_millis(backoff_ms)).await;
                            attempt += 1;
                        }
                        r => return r,
                    }
                }
            }

            async fn cancel_once(&self, ids: &str) -> Result<u64, StoreError> {
                let (_turn, mut tx) = self.begin_write(Writer::Api).await?;
                sqlx::query(Self::SQL.cancel_guard).execute(&mut *tx).await?;
                let queued = sqlx::query(Self::SQL.cancel_queued)
                    .bind(&ids)
                    .execute(&mut *tx)
                    .await?
                    .rows_affected();
                let running = sqlx::query(Self::SQL.cancel_running)
                    .bind(&ids)
                    .execute(&mut *tx)
                    .await?
                    .rows_affected();
                tx.commit().await?;
                Ok(queued + running)
            }

            pub(super) async fn delete(&self, id: &str) -> Result<bool, StoreError> {
                let n = sqlx::query(Self::SQL.delete)
                    .bind(id)
                    .execute(&self.pool)
                    .await?
                    .rows_affected();
                Ok(n > 0)
            }

            pub(super) async fn result(
                &self,
                id: &str,
            ) -> Result<Option<(Vec<u8>, String)>, StoreError> {
                Ok(sqlx::query_as(Self::SQL.result)
                    .bind(id)
                    .fetch_optional(&self.pool)
                    .await?)
            }

            /// running (lease expired) → queued while attempts are left, else failed
            /// with each attempt's reason. Every process runs this (no leader).
            pub(super) async fn reap_expired(&self) -> Result<Reaped, StoreError> {
                use sqlx::Row;
                let (_turn, mut tx) = self.begin_write(Writer::Worker).await?;
                let rows = sqlx::query(Self::SQL.reap_select)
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
                            sqlx::query(Self::SQL.reap_requeue)
                                .bind(&verdict.errors)
                                .bind(&expired.id)
                                .bind(&lease)
                                .execute(&mut *tx)
                                .await?;
                            reaped.requeued += 1;
                        }
                        Some(problem) => {
                            sqlx::query(Self::SQL.reap_fail)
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
                    Self::announce_work(&mut tx).await?;
                }
                tx.commit().await?;
                Ok(reaped)
            }

            /// Retention: deletes terminal top-level jobs finished before `cutoff_ms`.
            pub(super) async fn purge_finished_before(
                &self,
                cutoff_ms: i64,
            ) -> Result<u64, StoreError> {
                let n = sqlx::query(Self::SQL.purge)
                    .bind(cutoff_ms)
                    .execute(&self.pool)
                    .await?
                    .rows_affected();
                Ok(n)
            }
        }
    };
}
