//! Durable job storage behind one interface, two backends: the embedded SQLite store (one
//! file in the data directory, the default) and PostgreSQL (shared by replicas). Static
//! dispatch through [`Store`], so the application state is not generic and no
//! `async-trait` is needed. The store knows SQL and nothing about HTTP or Parquet bytes'
//! meaning.
//!
//! States: `queued` → `running` → `succeeded` | `failed` | `cancelled`; `running` →
//! `queued` again when a worker is lost (restart, lease expiry). Comparisons and batches are
//! parent rows whose state is derived on read from their children.

#[macro_use]
mod machine;
mod postgres;
mod reserve;
mod sqlite;

pub use postgres::{CHANNEL, DONE_CHANNEL, PgStore};
pub use reserve::RESERVE_FILE;
pub use sqlite::SqliteStore;

use std::time::Duration;

use serde_json::{Value, json};

use crate::problem::ProblemKind;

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
    /// Every kind.
    pub const ALL: [JobKind; 3] = [JobKind::Run, JobKind::Comparison, JobKind::Batch];
    /// From the stored name; `None` for a name no kind has.
    pub fn parse(s: &str) -> Option<JobKind> {
        JobKind::ALL.into_iter().find(|k| k.as_str() == s)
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
    /// What the run keeps: its samples, or only its summary.
    pub keep: Keep,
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
    /// What the run keeps.
    pub keep: Keep,
    /// Born failed with this problem (a drawn scenario that is invalid): never queued.
    pub failed: Option<Value>,
}

impl NewJob {
    /// A run that enters the queue (not a parent, not born failed).
    pub fn queued(&self) -> bool {
        self.kind == JobKind::Run && self.failed.is_none()
    }
}

/// What a job keeps of its run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Keep {
    /// Every sample (a Parquet result), the summary and the events.
    Samples,
    /// The summary, metrics and events only; the samples are simulated again when asked
    /// for (runs are deterministic).
    Summary,
}

impl Keep {
    /// The stored and documented spelling.
    pub fn as_str(self) -> &'static str {
        match self {
            Keep::Samples => "samples",
            Keep::Summary => "summary",
        }
    }
    /// From that spelling.
    pub fn parse(s: &str) -> Option<Keep> {
        [Keep::Samples, Keep::Summary]
            .into_iter()
            .find(|k| k.as_str() == s)
    }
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
    /// Nothing was written: the queue already holds `depth` runs and these would take it
    /// past the limit. Exact under concurrent submissions (SQLite: inserts in flight are
    /// counted, and near the limit the queue is counted under the write lock;
    /// PostgreSQL: an advisory lock around the count and the insert).
    QueueFull {
        /// Runs waiting when the insert was refused.
        depth: i64,
    },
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
    /// A stored value this build does not know (a kind, a state, a `keep`): a corrupt row,
    /// or one written by another version; never read as some default.
    #[error("stored {column} {value:?} is not one this build knows")]
    Unknown {
        /// The column.
        column: &'static str,
        /// What it holds.
        value: String,
    },
    /// Another process has the embedded store's directory open.
    #[error(
        "data directory {0} is in use by another quadsim process (the embedded store has one owner; share a queue through PostgreSQL with --database-url)"
    )]
    Locked(String),
    /// The embedded store refuses writes while its disk reserve is released (the disk
    /// filled; see `store::reserve`).
    #[error("the disk is full: writes are refused until space is freed")]
    DiskFull,
}

/// What a store failure means for whoever asked: a passing outage, a full disk, or
/// something that retrying will not mend.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Fault {
    /// The database is unreachable or busy: retrying later may succeed (503).
    Unavailable,
    /// The disk (or the database's quota) is full: writes fail until space is freed (507).
    Full,
    /// A bug, a corrupt row or a refused value: retrying gives the same answer (500).
    Permanent,
}

/// Tries of a cancel that conflicts with the workers (see `request_cancel`): with its
/// backoff of 20, 40, … 640 ms, about 1.3 s of retrying at most.
pub(crate) const CANCEL_ATTEMPTS: u32 = 7;

impl StoreError {
    /// A conflict with a concurrent transaction on PostgreSQL (deadlock detected, lock not
    /// available, serialization failure): the same transaction again may well succeed.
    pub fn is_conflict(&self) -> bool {
        match self {
            StoreError::Database(sqlx::Error::Database(db)) => {
                db.try_downcast_ref::<sqlx::postgres::PgDatabaseError>()
                    .is_some()
                    && matches!(db.code().as_deref(), Some("40P01" | "40001" | "55P03"))
            }
            _ => false,
        }
    }

    /// Classifies the failure by the driver's error and, for database errors, by SQLite's
    /// primary result code or PostgreSQL's SQLSTATE.
    pub fn fault(&self) -> Fault {
        if matches!(self, StoreError::DiskFull) {
            return Fault::Full;
        }
        let StoreError::Database(e) = self else {
            // Stored JSON that does not parse and an unknown stored value are a corrupt
            // row; a locked directory is a start-up refusal.
            return Fault::Permanent;
        };
        match e {
            sqlx::Error::Io(io) if io.raw_os_error() == Some(28) => Fault::Full,
            sqlx::Error::Io(_)
            | sqlx::Error::PoolTimedOut
            | sqlx::Error::PoolClosed
            | sqlx::Error::WorkerCrashed
            | sqlx::Error::Tls(_)
            | sqlx::Error::Protocol(_) => Fault::Unavailable,
            sqlx::Error::Database(db) => database_fault(
                db.code().as_deref().unwrap_or(""),
                db.try_downcast_ref::<sqlx::postgres::PgDatabaseError>()
                    .is_some(),
            ),
            _ => Fault::Permanent,
        }
    }
}

/// SQLite reports its (extended) result code as a number, PostgreSQL its SQLSTATE (five
/// characters, often all digits too: which database spoke decides how to read it).
fn database_fault(code: &str, postgres: bool) -> Fault {
    if !postgres {
        // SQLite: the primary code is the low byte of an extended one.
        return match code.parse::<i64>().unwrap_or(0) & 0xff {
            13 => Fault::Full,                     // SQLITE_FULL
            5 | 6 | 10 | 14 => Fault::Unavailable, // BUSY, LOCKED, IOERR, CANTOPEN
            _ => Fault::Permanent,
        };
    }
    match code {
        // disk_full, out_of_memory, too_many_connections... class 53 is resources.
        "53100" => Fault::Full,
        c if c.starts_with("53") => Fault::Unavailable,
        // Connection exceptions, operator intervention (shutdown, cannot connect now),
        // serialization failures and deadlocks, lock not available: all pass.
        c if c.starts_with("08") || c.starts_with("57P") || c.starts_with("40") => {
            Fault::Unavailable
        }
        "55P03" => Fault::Unavailable,
        _ => Fault::Permanent,
    }
}

/// The store's condition as its callers have seen it: reachable or not, writable or full.
/// Each change is logged once (WARN when it goes bad, INFO when it clears), never once per
/// failed call; readiness reports it.
#[derive(Debug, Default)]
pub struct StoreHealth {
    unreachable: std::sync::atomic::AtomicBool,
    full: std::sync::atomic::AtomicBool,
    /// The embedded store's disk reserve, released when a call finds the disk full.
    reserve: Option<std::sync::Arc<reserve::Reserve>>,
}

impl StoreHealth {
    /// The health of a store that holds `reserve` on its disk.
    pub(super) fn with_reserve(reserve: std::sync::Arc<reserve::Reserve>) -> StoreHealth {
        StoreHealth {
            reserve: Some(reserve),
            ..StoreHealth::default()
        }
    }

    /// The disk reserve, when the store holds one.
    pub(super) fn reserve(&self) -> Option<&std::sync::Arc<reserve::Reserve>> {
        self.reserve.as_ref()
    }

    fn record<T>(&self, r: &Result<T, StoreError>, wrote: bool) {
        use std::sync::atomic::Ordering::SeqCst;
        match r {
            // Loads first: the flags are read on every call from every thread, and a
            // swap on each would bounce their cache line between cores.
            Ok(_) => {
                if self.unreachable.load(SeqCst) && self.unreachable.swap(false, SeqCst) {
                    tracing::info!("the job store answers again");
                }
                if wrote && self.full.load(SeqCst) && self.full.swap(false, SeqCst) {
                    tracing::info!("the job store accepts writes again");
                }
            }
            Err(e) => match e.fault() {
                Fault::Unavailable => {
                    if !self.unreachable.swap(true, SeqCst) {
                        tracing::warn!(error = %e, "the job store does not answer; requests get 503 until it does");
                    }
                }
                Fault::Full => {
                    if !self.full.swap(true, SeqCst) {
                        tracing::warn!(error = %e, "the job store is full; writes get 507 until space is freed");
                    }
                    if let Some(r) = &self.reserve {
                        r.release();
                    }
                }
                Fault::Permanent => {}
            },
        }
    }

    /// False after a failed call until a call succeeds again.
    pub fn reachable(&self) -> bool {
        !self.unreachable.load(std::sync::atomic::Ordering::SeqCst)
    }

    /// False after a write failed for want of space until a write succeeds again, and
    /// while the disk reserve is released.
    pub fn writable(&self) -> bool {
        !self.full.load(std::sync::atomic::Ordering::SeqCst)
            && !self.reserve.as_ref().is_some_and(|r| r.is_released())
    }
}

/// A claimed job handed to a worker.
#[derive(Clone, Debug)]
pub struct Claimed {
    /// The job.
    pub job: JobRecord,
    /// Lease token: every write by the worker carries it.
    pub lease: String,
}

/// Jobs claimed together under one lease: a run alone, or several queued children of one
/// batch (see `Store::claim_chunk`).
#[derive(Clone, Debug)]
pub struct Chunk {
    /// Lease token: every write by the worker carries it, and one heartbeat renews it for
    /// every job of the chunk.
    pub lease: String,
    /// The jobs, in their parent's order.
    pub jobs: Vec<JobRecord>,
}

/// How a worker ends one job of its chunk.
#[derive(Clone, Debug)]
pub enum Settle {
    /// running → succeeded, with the result.
    Succeeded(Completion),
    /// running → failed (with its problem) or cancelled.
    Ended {
        /// `Failed` or `Cancelled`.
        state: JobState,
        /// The problem of a failure.
        error: Option<Value>,
    },
    /// running → queued, without an attempt: the worker gives the job back unrun (at a
    /// graceful shutdown, or a chunk that ran past its budget).
    Released,
}

/// The result written by a worker.
#[derive(Clone, Debug)]
pub struct Completion {
    /// Outcome name.
    pub outcome: String,
    /// Summary JSON.
    pub summary: Value,
    /// The Parquet bytes and their strong ETag; `None` for a summary-only job.
    pub result: Option<(Vec<u8>, String)>,
}

/// Lease and retry policy, the same for both backends.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct StoreOptions {
    /// How long a claim lasts without a heartbeat. Workers heartbeat every 200 ms, so this
    /// is the time to notice a dead worker, not a limit on a job's length.
    pub lease: Duration,
    /// Runs started before a job whose worker keeps being lost fails for good.
    pub max_attempts: i64,
    /// The embedded store's disk reserve, bytes (0: none); see `store::reserve`.
    pub disk_reserve_bytes: u64,
}

/// 8 MiB: room for the WAL checkpoint to copy what at most a few seconds of writes left
/// uncopied (the checkpointer copies every 500 ms; a submission's rows are ~1 KB a run, a
/// settled result up to a few MB), small beside any disk a service runs on.
pub const DEFAULT_DISK_RESERVE_BYTES: u64 = 8 << 20;

impl Default for StoreOptions {
    /// 30 s: 150 missed heartbeats, far beyond a pause of the database or the network that
    /// a healthy worker survives; 3 attempts, as River and Oban default to.
    fn default() -> StoreOptions {
        StoreOptions {
            lease: Duration::from_secs(30),
            max_attempts: 3,
            disk_reserve_bytes: DEFAULT_DISK_RESERVE_BYTES,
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
            let mut p = ProblemKind::AttemptsExhausted.body(format!(
                "the job's worker was lost {} times (killed, or cut off from the store); it is not retried again",
                self.attempts
            ));
            p["errors"] = Value::Array(history.clone());
            p
        });
        Verdict {
            errors: Value::Array(history).to_string(),
            error,
        }
    }
}

/// A parent's children as counts, without the rows: a group's state, counts and progress
/// in one aggregate query, whatever its size.
#[derive(Clone, Debug, PartialEq)]
pub struct GroupTally {
    /// Children per state, every state present, in lifecycle order.
    pub counts: Vec<(JobState, i64)>,
    /// The sum of the progress of the unfinished children.
    open_progress: f64,
    /// The latest end of a child.
    pub finished_at: Option<i64>,
}

impl GroupTally {
    /// From (state, count, progress sum, latest end) rows, one per state present.
    fn from_rows(rows: Vec<(String, i64, f64, Option<i64>)>) -> GroupTally {
        let mut open_progress = 0.0;
        let mut finished_at = None;
        let mut counts = Vec::with_capacity(rows.len());
        for (state, n, progress, end) in rows {
            if JobState::parse(&state).is_some_and(|s| !s.is_terminal()) {
                open_progress += progress;
            }
            finished_at = finished_at.max(end);
            counts.push((state, n));
        }
        GroupTally {
            counts: state_counts(counts),
            open_progress,
            finished_at,
        }
    }

    /// Children in `state`.
    pub fn count(&self, state: JobState) -> i64 {
        self.counts
            .iter()
            .find(|(s, _)| *s == state)
            .map_or(0, |(_, n)| *n)
    }

    /// Every child.
    pub fn total(&self) -> i64 {
        self.counts.iter().map(|(_, n)| n).sum()
    }

    /// The parent's state, derived from its children: running while any is unfinished
    /// (queued if none started), then failed if any failed, cancelled if all were, else
    /// succeeded.
    pub fn state(&self) -> JobState {
        let (queued, running) = (self.count(JobState::Queued), self.count(JobState::Running));
        if queued + running > 0 {
            return if queued == self.total() {
                JobState::Queued
            } else {
                JobState::Running
            };
        }
        let total = self.total();
        if self.count(JobState::Failed) > 0 {
            JobState::Failed
        } else if total > 0 && self.count(JobState::Cancelled) == total {
            JobState::Cancelled
        } else {
            JobState::Succeeded
        }
    }

    /// 0..1: ended children count whole, the others by their progress (1 with none).
    pub fn progress(&self) -> f64 {
        let total = self.total();
        if total == 0 {
            return 1.0;
        }
        let ended = total - self.count(JobState::Queued) - self.count(JobState::Running);
        (ended as f64 + self.open_progress) / total as f64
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

/// Calls the backend; every result also updates the store's [`StoreHealth`]. A failure of
/// any call can mark the store full or unreachable; `write` marks the calls whose success
/// proves that writes work again (a call that found nothing to change writes nothing, so
/// its success proves nothing on a full disk).
macro_rules! dispatch {
    ($self:ident, $s:ident => $e:expr) => {
        dispatch!($self, read, $s => $e)
    };
    ($self:ident, $rw:ident, $s:ident => $e:expr) => {{
        let r = match $self {
            Store::Sqlite($s) => $e,
            Store::Postgres($s) => $e,
        };
        $self.health().record(&r, dispatch!(@write $rw));
        r
    }};
    (@write read) => { false };
    (@write write) => { true };
}

impl Store {
    /// What callers have seen of the store (reachable, writable).
    pub fn health(&self) -> &StoreHealth {
        match self {
            Store::Sqlite(s) => &s.health,
            Store::Postgres(s) => &s.health,
        }
    }
    /// Reachable and writable? A one-row write, so a full disk is seen (a `SELECT 1`
    /// answers on a full disk while every write fails).
    pub async fn probe(&self) -> Result<(), StoreError> {
        dispatch!(self, write, s => s.probe().await)
    }
    /// Inserts a top job and its children in one transaction, honouring `idempotency`,
    /// unless the queue would then hold more than `max_queued` runs.
    pub async fn insert(
        &self,
        jobs: &[NewJob],
        idempotency: Option<&Idempotency>,
        max_queued: i64,
    ) -> Result<Inserted, StoreError> {
        dispatch!(self, write, s => s.insert(jobs, idempotency, max_queued).await)
    }
    /// What an idempotency key of `owner` already names: `Replayed` (the same request),
    /// `KeyReused` (another one), or `None` (unused). A hint read before a costly
    /// submission is built; [`Store::insert`] decides exactly.
    pub async fn find_key(
        &self,
        owner: &Option<String>,
        idempotency: &Idempotency,
    ) -> Result<Option<Inserted>, StoreError> {
        dispatch!(self, s => s.find_key(owner, idempotency).await)
    }
    /// One job.
    pub async fn get(&self, id: &str) -> Result<Option<JobRecord>, StoreError> {
        dispatch!(self, s => s.get(id).await)
    }
    /// The children of a parent, in order.
    pub async fn children(&self, parent_id: &str) -> Result<Vec<JobRecord>, StoreError> {
        dispatch!(self, s => s.children(parent_id).await)
    }
    /// A page of a parent's children: those after `after_position` (−1: from the first),
    /// in order, at most `limit`. Positions are unique within a parent, so pages follow
    /// on without overlap; a batch of 10⁵ is read without holding it whole.
    pub async fn children_page(
        &self,
        parent_id: &str,
        after_position: i64,
        limit: i64,
    ) -> Result<Vec<JobRecord>, StoreError> {
        dispatch!(self, s => s.children_page(parent_id, after_position, limit).await)
    }
    /// A parent's children counted by state, with their progress and latest end.
    pub async fn tally(&self, parent_id: &str) -> Result<GroupTally, StoreError> {
        dispatch!(self, s => s.tally(parent_id).await)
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
    /// Claims the oldest queued run for `worker` and, when it is a child, up to
    /// `size(first) − 1` more queued children of its parent, in one transaction under one
    /// lease.
    pub async fn claim_chunk(
        &self,
        worker: &str,
        size: impl FnOnce(&JobRecord) -> i64,
    ) -> Result<Option<Chunk>, StoreError> {
        dispatch!(self, s => s.claim_chunk(worker, size).await)
    }
    /// Claims the oldest queued run alone.
    pub async fn claim(&self, worker: &str) -> Result<Option<Claimed>, StoreError> {
        let chunk = self.claim_chunk(worker, |_| 1).await?;
        Ok(
            chunk
                .and_then(|Chunk { lease, mut jobs }| jobs.pop().map(|job| Claimed { job, lease })),
        )
    }
    /// Renews every job of a lease and records `current`'s progress; returns the jobs
    /// still held, each with whether a cancel was requested.
    pub async fn heartbeat_chunk(
        &self,
        lease: &str,
        current: &str,
        progress: f64,
    ) -> Result<Vec<(String, bool)>, StoreError> {
        dispatch!(self, s => s.heartbeat_chunk(lease, current, progress).await)
    }
    /// One job's heartbeat: whether a cancel was requested (`None`: the lease is lost).
    pub async fn heartbeat(
        &self,
        id: &str,
        lease: &str,
        progress: f64,
    ) -> Result<Option<bool>, StoreError> {
        let held = self.heartbeat_chunk(lease, id, progress).await?;
        Ok(held.into_iter().find(|(h, _)| h == id).map(|(_, c)| c))
    }
    /// Writes the ends of a chunk's jobs in one transaction, each fenced by the lease;
    /// `true` where written.
    pub async fn settle(
        &self,
        lease: &str,
        ends: Vec<(String, Settle)>,
    ) -> Result<Vec<bool>, StoreError> {
        dispatch!(self, write, s => s.settle(lease, ends).await)
    }
    /// Fenced completion; false if the lease was lost.
    pub async fn complete(&self, id: &str, lease: &str, c: Completion) -> Result<bool, StoreError> {
        self.settle_one(id, lease, Settle::Succeeded(c)).await
    }
    /// Fenced terminal failure or cancellation.
    pub async fn finish(
        &self,
        id: &str,
        lease: &str,
        state: JobState,
        error: Option<&Value>,
    ) -> Result<bool, StoreError> {
        let error = error.cloned();
        self.settle_one(id, lease, Settle::Ended { state, error })
            .await
    }
    /// Fenced release back to the queue (graceful shutdown), without an attempt penalty.
    pub async fn release(&self, id: &str, lease: &str) -> Result<bool, StoreError> {
        self.settle_one(id, lease, Settle::Released).await
    }
    async fn settle_one(&self, id: &str, lease: &str, end: Settle) -> Result<bool, StoreError> {
        let written = self.settle(lease, vec![(id.to_string(), end)]).await?;
        Ok(written.first().copied().unwrap_or(false))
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn faults_follow_the_databases_codes() {
        // SQLite: primary codes, and extended ones by their low byte.
        assert_eq!(database_fault("13", false), Fault::Full); // SQLITE_FULL
        assert_eq!(database_fault("5", false), Fault::Unavailable); // SQLITE_BUSY
        assert_eq!(database_fault("517", false), Fault::Unavailable); // SQLITE_BUSY_SNAPSHOT
        assert_eq!(database_fault("2067", false), Fault::Permanent); // SQLITE_CONSTRAINT_UNIQUE
        assert_eq!(database_fault("11", false), Fault::Permanent); // SQLITE_CORRUPT
        // PostgreSQL SQLSTATEs.
        assert_eq!(database_fault("53100", true), Fault::Full); // disk_full
        assert_eq!(database_fault("53300", true), Fault::Unavailable); // too_many_connections
        assert_eq!(database_fault("08006", true), Fault::Unavailable); // connection_failure
        assert_eq!(database_fault("57P01", true), Fault::Unavailable); // admin_shutdown
        assert_eq!(database_fault("40001", true), Fault::Unavailable); // serialization_failure
        // A NUL the database refuses is not a passing outage: retrying cannot help.
        assert_eq!(database_fault("22021", true), Fault::Permanent);
        assert_eq!(database_fault("23505", true), Fault::Permanent); // unique_violation
        let io =
            |code| StoreError::Database(sqlx::Error::Io(std::io::Error::from_raw_os_error(code)));
        assert_eq!(io(28).fault(), Fault::Full); // ENOSPC
        assert_eq!(io(111).fault(), Fault::Unavailable); // ECONNREFUSED
        assert_eq!(
            StoreError::Database(sqlx::Error::PoolTimedOut).fault(),
            Fault::Unavailable
        );
        let corrupt = serde_json::from_str::<Value>("{").unwrap_err();
        assert_eq!(StoreError::Json(corrupt).fault(), Fault::Permanent);
    }

    #[test]
    fn health_changes_once_per_state_and_only_a_write_clears_full() {
        let h = StoreHealth::default();
        let full: Result<(), StoreError> = Err(StoreError::Database(sqlx::Error::Io(
            std::io::Error::from_raw_os_error(28),
        )));
        h.record(&full, false);
        assert!(!h.writable() && h.reachable());
        h.record(&Ok(()), false);
        assert!(!h.writable(), "a read that works says nothing of writes");
        h.record(&Ok(()), true);
        assert!(h.writable());
        h.record(
            &Err::<(), _>(StoreError::Database(sqlx::Error::PoolTimedOut)),
            false,
        );
        assert!(!h.reachable());
        h.record(&Ok(()), false);
        assert!(h.reachable());
    }
}
