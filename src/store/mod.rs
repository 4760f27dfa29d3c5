//! Durable job storage behind one interface, two backends: the embedded SQLite store (one
//! file in the data directory, the default) and PostgreSQL (shared by replicas). Static
//! dispatch through [`Store`], so the application state is not generic and no
//! `async-trait` is needed. The store knows SQL and nothing about HTTP or Parquet bytes'
//! meaning.
//!
//! States: `queued` → `running` → `succeeded` | `failed` | `cancelled`; `running` →
//! `queued` again when a worker is lost (restart, lease expiry). Comparisons and batches are
//! parent rows whose state is derived on read from their children.

mod postgres;
mod sqlite;

pub use postgres::{CHANNEL, DONE_CHANNEL, PgStore};
pub use sqlite::SqliteStore;

use std::time::Duration;

use serde_json::{Value, json};

/// Kind of a job row.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum JobKind {
    /// One simulation.
    Run,
    /// A parent of one run per controller.
    Comparison,
    /// A parent of many runs.
    Batch,
}

impl JobKind {
    /// Stored name.
    pub fn as_str(self) -> &'static str {
        match self {
            JobKind::Run => "run",
            JobKind::Comparison => "comparison",
            JobKind::Batch => "batch",
        }
    }
    /// From the stored name.
    pub fn parse(s: &str) -> JobKind {
        match s {
            "comparison" => JobKind::Comparison,
            "batch" => JobKind::Batch,
            _ => JobKind::Run,
        }
    }
}

/// Lifecycle state.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum JobState {
    /// Waiting for a worker.
    Queued,
    /// On a worker.
    Running,
    /// Finished with a result.
    Succeeded,
    /// Finished without one (the error says why).
    Failed,
    /// Stopped on request.
    Cancelled,
}

impl JobState {
    /// All states, in lifecycle order.
    pub const ALL: [JobState; 5] = [
        JobState::Queued,
        JobState::Running,
        JobState::Succeeded,
        JobState::Failed,
        JobState::Cancelled,
    ];

    /// Stored name.
    pub fn as_str(self) -> &'static str {
        match self {
            JobState::Queued => "queued",
            JobState::Running => "running",
            JobState::Succeeded => "succeeded",
            JobState::Failed => "failed",
            JobState::Cancelled => "cancelled",
        }
    }
    /// From the stored name.
    pub fn parse(s: &str) -> Option<JobState> {
        JobState::ALL.into_iter().find(|x| x.as_str() == s)
    }
    /// No further change.
    pub fn is_terminal(self) -> bool {
        matches!(
            self,
            JobState::Succeeded | JobState::Failed | JobState::Cancelled
        )
    }
}

/// A job as stored.
#[derive(Clone, Debug, PartialEq)]
pub struct JobRecord {
    /// UUIDv7 text.
    pub id: String,
    /// Kind.
    pub kind: JobKind,
    /// Parent (comparison or batch), if any.
    pub parent_id: Option<String>,
    /// Owner (API key id), if keys are on.
    pub owner: Option<String>,
    /// State (for parents: as stored; the API derives it from the children).
    pub state: JobState,
    /// Scenario name or parent label.
    pub name: String,
    /// Canonical scenario JSON (runs) or the request (parents).
    pub spec: String,
    /// Content hash of the spec and engine version.
    pub spec_hash: String,
    /// Controller label (comparison child) or swept values JSON (batch child).
    pub label: Option<String>,
    /// Order within the parent.
    pub position: i64,
    /// Runs started so far.
    pub attempts: i64,
    /// 0..1.
    pub progress: f64,
    /// Cancellation requested.
    pub cancel_requested: bool,
    /// Unix ms.
    pub created_at: i64,
    /// Unix ms.
    pub started_at: Option<i64>,
    /// Unix ms.
    pub finished_at: Option<i64>,
    /// Run outcome when succeeded.
    pub outcome: Option<String>,
    /// Summary JSON when succeeded.
    pub summary: Option<Value>,
    /// Problem JSON when failed.
    pub error: Option<Value>,
}

/// A new job to insert.
#[derive(Clone, Debug)]
pub struct NewJob {
    /// UUIDv7 text.
    pub id: String,
    /// Kind.
    pub kind: JobKind,
    /// Parent.
    pub parent_id: Option<String>,
    /// Owner.
    pub owner: Option<String>,
    /// Name.
    pub name: String,
    /// Spec JSON.
    pub spec: String,
    /// Hash.
    pub spec_hash: String,
    /// Label.
    pub label: Option<String>,
    /// Order within the parent.
    pub position: i64,
}

/// An idempotency key on an insert: the same owner and key give the same job back when the
/// fingerprint matches, and an error when it does not.
#[derive(Clone, Debug)]
pub struct Idempotency {
    /// The client's key.
    pub key: String,
    /// Hash of the route and canonical body.
    pub fingerprint: String,
}

/// What an idempotent insert found.
#[derive(Clone, Debug, PartialEq)]
pub enum Inserted {
    /// New rows were written; the first is the top job.
    Created(String),
    /// The key was used before with the same request: that job.
    Replayed(String),
    /// The key was used before with another request.
    KeyReused,
}

/// Filter and page of a listing.
#[derive(Clone, Debug, Default)]
pub struct ListQuery {
    /// Only this owner's jobs (None: keys off).
    pub owner: Option<String>,
    /// Only this state.
    pub state: Option<JobState>,
    /// Only this kind (default: top-level jobs of every kind).
    pub kind: Option<JobKind>,
    /// Keyset cursor: jobs strictly older than this (created_at, id).
    pub before: Option<(i64, String)>,
    /// Page size.
    pub limit: i64,
}

/// Store failures (infrastructure only: not found is `Option::None`).
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    /// From the database driver.
    #[error("database: {0}")]
    Database(#[from] sqlx::Error),
    /// Stored JSON did not parse.
    #[error("stored JSON: {0}")]
    Json(#[from] serde_json::Error),
    /// Another process has the embedded store's directory open.
    #[error(
        "data directory {0} is in use by another quadsim process (the embedded store has one owner; share a queue through PostgreSQL with --database-url)"
    )]
    Locked(String),
}

/// A claimed job handed to a worker.
#[derive(Clone, Debug)]
pub struct Claimed {
    /// The job.
    pub job: JobRecord,
    /// Lease token: every write by the worker carries it.
    pub lease: String,
}

/// The result written by a worker.
#[derive(Clone, Debug)]
pub struct Completion {
    /// Outcome name.
    pub outcome: String,
    /// Summary JSON.
    pub summary: Value,
    /// Parquet bytes.
    pub parquet: Vec<u8>,
    /// Strong ETag of the bytes.
    pub etag: String,
}

/// Lease and retry policy, the same for both backends.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct StoreOptions {
    /// How long a claim lasts without a heartbeat. Workers heartbeat every 200 ms, so this
    /// is the time to notice a dead worker, not a limit on a job's length.
    pub lease: Duration,
    /// Runs started before a job whose worker keeps being lost fails for good.
    pub max_attempts: i64,
}

impl Default for StoreOptions {
    /// 30 s: 150 missed heartbeats, far beyond a pause of the database or the network that
    /// a healthy worker survives; 3 attempts, as River and Oban default to.
    fn default() -> StoreOptions {
        StoreOptions {
            lease: Duration::from_secs(30),
            max_attempts: 3,
        }
    }
}

/// What a reaper pass did with expired leases.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Reaped {
    /// Put back in the queue (attempts left).
    pub requeued: u64,
    /// Failed (no attempts left).
    pub failed: u64,
}

/// A running job whose lease expired, as a reaper read it.
struct Expired {
    id: String,
    lease_owner: Option<String>,
    attempts: i64,
    /// JSON array text of earlier lost attempts.
    errors: Option<String>,
    now_ms: i64,
}

/// What to write for an [`Expired`] job.
struct Verdict {
    /// The attempt history with this loss appended (JSON text).
    errors: String,
    /// The problem when no attempt is left; `None`: queue it again.
    error: Option<Value>,
}

impl Expired {
    fn verdict(&self, max_attempts: i64) -> Verdict {
        let mut history: Vec<Value> = self
            .errors
            .as_deref()
            .and_then(|t| serde_json::from_str(t).ok())
            .unwrap_or_default();
        history.push(json!({
            "attempt": self.attempts,
            "worker": self.lease_owner,
            "reason": "lease expired: the worker stopped heartbeating (killed, or cut off from the store)",
            "at": crate::timefmt::rfc3339(self.now_ms),
        }));
        let error = (self.attempts >= max_attempts).then(|| {
            json!({
                "type": "tag:quadsim,2026:problem/attempts-exhausted",
                "title": "Every attempt was lost",
                "status": 500,
                "detail": format!(
                    "the job's worker was lost {} times (killed, or cut off from the store); it is not retried again",
                    self.attempts
                ),
                "errors": history,
            })
        });
        Verdict {
            errors: Value::Array(history).to_string(),
            error,
        }
    }
}

/// Counts per state from (state, count) rows, every state present.
fn state_counts(rows: Vec<(String, i64)>) -> Vec<(JobState, i64)> {
    let mut out: Vec<(JobState, i64)> = JobState::ALL.iter().map(|s| (*s, 0)).collect();
    for (s, n) in rows {
        if let Some(st) = JobState::parse(&s)
            && let Some(slot) = out.iter_mut().find(|(x, _)| *x == st)
        {
            slot.1 = n;
        }
    }
    out
}

/// The configured backend.
#[derive(Clone, Debug)]
pub enum Store {
    /// Embedded SQLite.
    Sqlite(SqliteStore),
    /// Shared PostgreSQL.
    Postgres(PgStore),
}

macro_rules! dispatch {
    ($self:ident, $s:ident => $e:expr) => {
        match $self {
            Store::Sqlite($s) => $e,
            Store::Postgres($s) => $e,
        }
    };
}

impl Store {
    /// Reachable?
    pub async fn ping(&self) -> Result<(), StoreError> {
        dispatch!(self, s => s.ping().await)
    }
    /// Inserts a top job and its children in one transaction, honouring `idempotency`.
    pub async fn insert(
        &self,
        jobs: &[NewJob],
        idempotency: Option<&Idempotency>,
    ) -> Result<Inserted, StoreError> {
        dispatch!(self, s => s.insert(jobs, idempotency).await)
    }
    /// One job.
    pub async fn get(&self, id: &str) -> Result<Option<JobRecord>, StoreError> {
        dispatch!(self, s => s.get(id).await)
    }
    /// The children of a parent, in order.
    pub async fn children(&self, parent_id: &str) -> Result<Vec<JobRecord>, StoreError> {
        dispatch!(self, s => s.children(parent_id).await)
    }
    /// How many children of a parent are queued or running (0: the group is terminal).
    /// A count, not the rows: a batch's waiters ask it on every child's end.
    pub async fn unfinished_children(&self, parent_id: &str) -> Result<i64, StoreError> {
        dispatch!(self, s => s.unfinished_children(parent_id).await)
    }
    /// Newest first.
    pub async fn list(&self, q: &ListQuery) -> Result<Vec<JobRecord>, StoreError> {
        dispatch!(self, s => s.list(q).await)
    }
    /// Runs waiting.
    pub async fn queue_depth(&self) -> Result<i64, StoreError> {
        dispatch!(self, s => s.queue_depth().await)
    }
    /// Count of run jobs per state.
    pub async fn counts(&self) -> Result<Vec<(JobState, i64)>, StoreError> {
        dispatch!(self, s => s.counts().await)
    }
    /// Claims the oldest queued run for `worker`.
    pub async fn claim(&self, worker: &str) -> Result<Option<Claimed>, StoreError> {
        dispatch!(self, s => s.claim(worker).await)
    }
    /// Records progress; returns whether a cancel was requested (and the lease still held).
    pub async fn heartbeat(
        &self,
        id: &str,
        lease: &str,
        progress: f64,
    ) -> Result<Option<bool>, StoreError> {
        dispatch!(self, s => s.heartbeat(id, lease, progress).await)
    }
    /// Fenced completion; false if the lease was lost.
    pub async fn complete(&self, id: &str, lease: &str, c: Completion) -> Result<bool, StoreError> {
        dispatch!(self, s => s.complete(id, lease, c).await)
    }
    /// Fenced terminal failure or cancellation.
    pub async fn finish(
        &self,
        id: &str,
        lease: &str,
        state: JobState,
        error: Option<&Value>,
    ) -> Result<bool, StoreError> {
        dispatch!(self, s => s.finish(id, lease, state, error).await)
    }
    /// Fenced release back to the queue (graceful shutdown), without an attempt penalty.
    pub async fn release(&self, id: &str, lease: &str) -> Result<bool, StoreError> {
        dispatch!(self, s => s.release(id, lease).await)
    }
    /// Requests cancellation: queued runs are cancelled at once, running ones flagged.
    /// Returns the number of rows touched.
    pub async fn request_cancel(&self, ids: &[String]) -> Result<u64, StoreError> {
        dispatch!(self, s => s.request_cancel(ids).await)
    }
    /// Deletes a job, its children and results.
    pub async fn delete(&self, id: &str) -> Result<bool, StoreError> {
        dispatch!(self, s => s.delete(id).await)
    }
    /// The Parquet bytes and ETag of a succeeded run.
    pub async fn result(&self, id: &str) -> Result<Option<(Vec<u8>, String)>, StoreError> {
        dispatch!(self, s => s.result(id).await)
    }
    /// At start-up: runs left `running` by a dead process go back to the queue.
    pub async fn requeue_orphans(&self) -> Result<u64, StoreError> {
        dispatch!(self, s => s.requeue_orphans().await)
    }
    /// Expired leases: queued again while attempts are left, else failed with each
    /// attempt's reason. Every process runs this (no leader); row locks split the work.
    pub async fn reap_expired(&self) -> Result<Reaped, StoreError> {
        dispatch!(self, s => s.reap_expired().await)
    }
    /// Which backend, for logs and metrics.
    pub fn backend(&self) -> &'static str {
        match self {
            Store::Sqlite(_) => "sqlite",
            Store::Postgres(_) => "postgres",
        }
    }
    /// Deletes terminal top-level jobs finished before `cutoff_ms`; returns how many.
    pub async fn purge_finished_before(&self, cutoff_ms: i64) -> Result<u64, StoreError> {
        dispatch!(self, s => s.purge_finished_before(cutoff_ms).await)
    }
}
