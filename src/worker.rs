//! The worker pool: the only code in the service that runs simulations. Each of N worker
//! tasks claims work from the store and runs it on its own simulation thread, never on
//! the runtime's threads, at a lower scheduling priority (nice 10 on Linux): when
//! requests and simulations compete for the cores, requests go first, so HTTP latency does
//! not depend on the simulation load.
//!
//! A claim is a chunk under one lease: a run alone, or, for the children of a batch,
//! about 50 ms of them (`CHUNK_WORK`) as this worker measured that batch (its first claim
//! of a batch takes one job, to measure it). The chunk's jobs run one after another; their
//! ends are written in one transaction when the chunk is done, so a study of 1 ms jobs costs a
//! few transactions per 50 jobs, not two per job. Progress and cancellation go through the
//! core's observer; a heartbeat every 200 ms renews the whole lease, writes the current
//! job's progress and reads cancel requests for each job; a job that panics is failed
//! with a problem and the worker lives on; a job over its wall-clock budget fails as
//! timed out; at shutdown the running job gets a grace period and the chunk's unstarted
//! jobs go back to the queue at once. A process killed mid-chunk loses only the chunk's
//! unwritten ends: the jobs are still `running` under the dead lease, and are run again
//! (runs are deterministic, so with the same result) after a restart or the lease's
//! expiry.

use std::ops::ControlFlow;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use quadsim_core::{Outcome, ResourceLimits};
use serde_json::Value;
use tokio::sync::watch;

use crate::hash::{etag_hash, fnv1a64, hex};
use crate::output::summary_json;
use crate::problem::ProblemKind;
use crate::queue::Shared;
use crate::runner::{StoredRunError, run_stored};
use crate::store::{Chunk, Completion, JobRecord, JobState, Keep, Settle};
use crate::study::Study;

/// Worker settings.
#[derive(Clone, Debug)]
pub struct WorkerConfig {
    /// Worker tasks (0: this process only serves the API).
    pub workers: usize,
    /// Wall-clock budget of one job.
    pub job_timeout: Duration,
    /// How long running jobs may finish after shutdown starts.
    pub drain_timeout: Duration,
    /// Limits applied when a job's scenario is rebuilt.
    pub limits: ResourceLimits,
    /// Test seam: called with the job's scenario (its canonical text) on the simulation
    /// thread before each run (tests make it panic to check that a failing job leaves its
    /// worker alive). `None` in production.
    pub before_run: Option<fn(&str)>,
}

/// A worker's own simulation thread. Jobs run there one at a time; a panic fails that job
/// and the thread lives on. The thread ends when its worker drops this.
struct SimThread {
    jobs: std::sync::mpsc::Sender<Box<dyn FnOnce() + Send>>,
}

/// Niceness of the simulation threads: weight 110 against the runtime's 1024 under the
/// Linux scheduler, so a request waiting for a core gets it within a scheduler tick.
pub const SIM_NICENESS: i32 = 10;

impl SimThread {
    fn spawn(index: usize) -> std::io::Result<SimThread> {
        let (jobs, queue) = std::sync::mpsc::channel::<Box<dyn FnOnce() + Send>>();
        std::thread::Builder::new()
            .name(format!("quadsim-sim-{index}"))
            .spawn(move || {
                lower_priority();
                for job in queue {
                    job();
                }
            })?;
        Ok(SimThread { jobs })
    }

    /// Runs `f` on the thread; `Err` with the panic's message if it panicked.
    async fn run<T: Send + 'static>(
        &self,
        f: impl FnOnce() -> T + Send + 'static,
    ) -> Result<T, String> {
        let (done, result) = tokio::sync::oneshot::channel();
        let job = Box::new(move || {
            let _ = done.send(catch(f));
        });
        if self.jobs.send(job).is_err() {
            return Err("the simulation thread is gone".to_string());
        }
        result
            .await
            .unwrap_or_else(|_| Err("the simulation thread is gone".to_string()))
    }
}

/// Simulation threads shared by on-demand runs outside the queue (a summary-only job's
/// samples, simulated again when asked for): the same priority as the workers', a panic
/// fails only its run, and the caller bounds how many wait (the API's render slots).
#[derive(Debug)]
pub struct SimPool {
    jobs: Mutex<std::sync::mpsc::Sender<Box<dyn FnOnce() + Send>>>,
}

impl SimPool {
    /// `threads` threads (at least one) reading one queue of runs. A thread the system
    /// refuses is logged; with none, every run answers `Err`.
    pub fn spawn(threads: usize) -> SimPool {
        let (jobs, queue) = std::sync::mpsc::channel::<Box<dyn FnOnce() + Send>>();
        let queue = Arc::new(Mutex::new(queue));
        for index in 0..threads.max(1) {
            let queue = Arc::clone(&queue);
            let started = std::thread::Builder::new()
                .name(format!("quadsim-replay-{index}"))
                .spawn(move || {
                    lower_priority();
                    loop {
                        // The lock is held only to take the next run, not while it runs.
                        let next = queue.lock().ok().and_then(|q| q.recv().ok());
                        match next {
                            Some(job) => job(),
                            None => return,
                        }
                    }
                });
            if let Err(e) = started {
                tracing::error!(error = %e, "could not start a replay thread");
            }
        }
        SimPool {
            jobs: Mutex::new(jobs),
        }
    }

    /// Runs `f` on a pool thread; `Err` with the panic's message if it panicked.
    pub async fn run<T: Send + 'static>(
        &self,
        f: impl FnOnce() -> T + Send + 'static,
    ) -> Result<T, String> {
        let (done, result) = tokio::sync::oneshot::channel();
        let job: Box<dyn FnOnce() + Send> = Box::new(move || {
            let _ = done.send(catch(f));
        });
        let sent = self
            .jobs
            .lock()
            .map(|s| s.send(job).is_ok())
            .unwrap_or(false);
        if !sent {
            return Err("the simulation threads are gone".to_string());
        }
        result
            .await
            .unwrap_or_else(|_| Err("the simulation threads are gone".to_string()))
    }
}

/// Runs `f`, turning a panic into its message.
fn catch<T>(f: impl FnOnce() -> T) -> Result<T, String> {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)).map_err(|p| {
        p.downcast_ref::<&str>()
            .map(|s| (*s).to_string())
            .or_else(|| p.downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "a panic".to_string())
    })
}

/// Lowers the calling thread's priority to [`SIM_NICENESS`]; where the system refuses, the
/// thread keeps the default priority (correct, only less responsive under load).
fn lower_priority() {
    use thread_priority::{ThreadPriority, ThreadPriorityValue, set_current_thread_priority};
    // The crate maps 0..=99 onto niceness 19..=-20, truncating: 22 is nice 10 (tested).
    let value = ThreadPriorityValue::try_from(22u8);
    if let Ok(v) = value
        && let Err(e) = set_current_thread_priority(ThreadPriority::Crossplatform(v))
    {
        tracing::warn!(error = ?e, "could not lower the simulation thread's priority");
    }
}

/// Why a run stopped early.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum StopReason {
    Cancelled,
    TimedOut,
    Draining,
}

/// How one job's run ended on the simulation thread.
enum JobEnd {
    Done(Box<Completion>, u64),
    Stopped(StopReason),
    Invalid(Value),
    Panicked(String),
}

/// The simulated work a claim aims at: with it, a chunk's claim, heartbeats and settling
/// write are a few transactions per 50 ms of simulation rather than two per job (a 1 s
/// scenario simulates in ≈ 1 ms, and its two transactions cost ≈ 3 ms: BENCHMARKS.md),
/// while a result waits at most this long (plus the job itself) to be committed.
const CHUNK_WORK: Duration = Duration::from_millis(50);

/// The most jobs a chunk holds: bounds a settling transaction, and the results held in
/// memory until it (64 × 56 KB for 1 s jobs that keep their samples; a worker holds two
/// chunks' at most, the one being written and the one running).
const MAX_CHUNK: i64 = 64;

/// A chunk starts no job after this much of its time: the rest is released, unrun, for
/// the next claim to size again (a batch whose first jobs were short and later ones long
/// costs one chunk of long jobs, not 64).
const CHUNK_OVERRUN: Duration = Duration::from_millis(200);

/// What a worker has measured of the batch it ran last: its parent and the simulation
/// time per job.
#[derive(Clone, Debug, Default)]
struct Estimate {
    parent: Option<String>,
    seconds_per_job: f64,
}

impl Estimate {
    /// Jobs to claim with `first`: enough of its batch's for [`CHUNK_WORK`] when this
    /// worker has run that batch before, else `first` alone (so it is measured). A run
    /// without a parent is always alone: a single POSTed job keeps its latency.
    fn size(&self, first: &JobRecord) -> i64 {
        match (&first.parent_id, &self.parent) {
            (Some(p), Some(q)) if p == q && self.seconds_per_job > 0.0 => {
                let n = CHUNK_WORK.as_secs_f64() / self.seconds_per_job;
                (n as i64).clamp(1, MAX_CHUNK)
            }
            _ => 1,
        }
    }
}

/// One job of a chunk as its worker and its simulation thread share it.
#[derive(Debug, Default)]
struct Slot {
    /// Set by a cancel request (local or read by a heartbeat), a lost lease, the job's
    /// timeout or the end of the drain grace; the run stops at its next sample.
    cancel: Arc<AtomicBool>,
    /// Why, when known (the first reason wins); a bare cancel flag means cancelled.
    reason: Mutex<Option<StopReason>>,
}

impl Slot {
    fn stop(&self, why: StopReason) {
        if let Ok(mut r) = self.reason.lock() {
            r.get_or_insert(why);
        }
        self.cancel.store(true, Ordering::SeqCst);
    }
    fn reason(&self) -> StopReason {
        self.reason
            .lock()
            .ok()
            .and_then(|r| *r)
            .unwrap_or(StopReason::Cancelled)
    }
}

/// Spawns the worker tasks; they stop when `shutdown` turns true (after draining).
pub fn spawn(
    shared: Arc<Shared>,
    config: WorkerConfig,
    shutdown: watch::Receiver<bool>,
) -> Vec<tokio::task::JoinHandle<()>> {
    (0..config.workers)
        .map(|i| {
            let shared = Arc::clone(&shared);
            let config = config.clone();
            let shutdown = shutdown.clone();
            tokio::spawn(async move {
                shared.alive.fetch_add(1, Ordering::SeqCst);
                worker_loop(i, &shared, &config, shutdown).await;
                shared.alive.fetch_sub(1, Ordering::SeqCst);
            })
        })
        .collect()
}

async fn worker_loop(
    index: usize,
    shared: &Arc<Shared>,
    config: &WorkerConfig,
    mut shutdown: watch::Receiver<bool>,
) {
    let name = format!("{}-{index}", std::process::id());
    let sim = match SimThread::spawn(index) {
        Ok(t) => t,
        Err(e) => {
            tracing::error!(error = %e, "could not start a simulation thread; worker not started");
            return;
        }
    };
    let mut failures = 0u32;
    let mut estimate = Estimate::default();
    // A batch chunk's ends, run but not yet written, and the write of the one before, in
    // flight: a chunk's ends are written while the next chunk simulates (at most one
    // write in flight per worker), so the simulation thread does not idle through the
    // settling transaction (for `keep: samples` children, ≈ 300 KB of Parquet a job).
    let mut pending: Option<Settlement> = None;
    let mut writing: Option<tokio::task::JoinHandle<()>> = None;
    loop {
        if *shutdown.borrow() || shared.is_draining() {
            if let Some(p) = pending.take() {
                p.write(shared).await;
            }
            if let Some(w) = writing.take() {
                let _ = w.await;
            }
            return;
        }
        // Register for the wake-up before looking at the queue: a job queued between the
        // look and the wait then still wakes us (no lost wake-up).
        let notified = shared.work_available.notified();
        tokio::pin!(notified);
        notified.as_mut().enable();
        let claimed = shared
            .store
            .claim_chunk(&name, |first| estimate.size(first))
            .await;
        // The previous chunk's ends: written beside the next chunk's run when there is
        // one, else here before idling (the claim first: its short transaction then does
        // not queue behind the settling one for the write lock, and the new chunk's
        // simulation starts at once).
        if let Some(p) = pending.take() {
            if let Some(w) = writing.take() {
                let _ = w.await;
            }
            if matches!(claimed, Ok(Some(_))) {
                let shared = Arc::clone(shared);
                writing = Some(tokio::spawn(async move { p.write(&shared).await }));
            } else {
                p.write(shared).await;
            }
        }
        match claimed {
            Ok(Some(chunk)) => {
                shared.metrics.claims.inc_by(1);
                shared.metrics.claimed_jobs.inc_by(chunk.jobs.len() as u64);
                shared.busy.fetch_add(1, Ordering::SeqCst);
                let ran = run_chunk(shared, config, &sim, chunk, shutdown.clone()).await;
                if let Some(measured) = ran.estimate() {
                    estimate = measured;
                }
                if ran.overlaps_next() {
                    pending = Some(ran);
                } else {
                    ran.write(shared).await;
                }
                shared.busy.fetch_sub(1, Ordering::SeqCst);
            }
            Ok(None) => {
                // Idle: wait for a submission, with a 1 s poll as a safety net (jobs made
                // runnable by another process, or a missed notification).
                tokio::select! {
                    _ = &mut notified => {}
                    _ = tokio::time::sleep(Duration::from_secs(1)) => {}
                    _ = shutdown.changed() => {}
                }
            }
            Err(e) => {
                // The store's health logs the outage or the full disk once; this worker
                // backs off (so N workers do not hammer a sick store N times a second).
                failures = failures.saturating_add(1);
                let pause = backoff(failures, index);
                tracing::debug!(error = %e, pause_ms = pause.as_millis() as u64, "claim failed; backing off");
                tokio::select! {
                    _ = tokio::time::sleep(pause) => {}
                    _ = shutdown.changed() => {}
                }
                continue;
            }
        }
        failures = 0;
    }
}

/// The pause after `failures` failed claims in a row: 100 ms doubling to 5 s, each
/// ±25 % (jitter from the clock and the worker's index, so workers spread out).
fn backoff(failures: u32, worker: usize) -> Duration {
    let base_ms = (100u64 << failures.saturating_sub(1).min(6)).min(5_000);
    let noise = fnv1a64(format!("{worker} {}", crate::timefmt::now_ms()).as_bytes());
    let jitter = (noise % 501) as f64 / 1000.0 - 0.25; // -0.25 ..= 0.25
    Duration::from_millis((base_ms as f64 * (1.0 + jitter)) as u64)
}

/// What the simulation thread hands back for one job of a chunk: how it ended and its
/// wall time, or `None` when it was not started (released).
type Ran = Option<(JobEnd, f64)>;

/// Runs a chunk's jobs one after another on the worker's simulation thread, heartbeating
/// the lease meanwhile, then writes every job's end in one transaction. Returns what was
/// measured of the chunk's batch, for the next claim's size.
async fn run_chunk(
    shared: &Arc<Shared>,
    config: &WorkerConfig,
    sim: &SimThread,
    chunk: Chunk,
    mut shutdown: watch::Receiver<bool>,
) -> Settlement {
    let Chunk { lease, jobs } = chunk;
    let slots: Arc<[Slot]> = jobs.iter().map(|_| Slot::default()).collect();
    if let Ok(mut map) = shared.running.lock() {
        for (job, slot) in jobs.iter().zip(slots.iter()) {
            map.insert(job.id.clone(), Arc::clone(&slot.cancel));
        }
    }
    // Children of a designed study keep no scenario: it is rebuilt from their parent's
    // document, read once per chunk (a chunk's jobs share their parent).
    let parent = jobs
        .iter()
        .find(|j| j.spec.is_empty())
        .and_then(|j| j.parent_id.clone());
    let parent_spec = match parent {
        None => None,
        Some(parent) => match shared.store.get(&parent).await {
            Ok(p) => p.map(|p| p.spec),
            Err(e) => {
                // Nothing ran: the chunk goes back to the queue for the next claim.
                tracing::debug!(error = %e, "could not read the chunk's batch");
                if let Ok(mut map) = shared.running.lock() {
                    for job in &jobs {
                        map.remove(&job.id);
                    }
                }
                let ran = jobs.iter().map(|_| None).collect();
                return Settlement::new(config, lease, jobs, ran);
            }
        },
    };
    let current = Arc::new(AtomicUsize::new(0));
    let progress = Arc::new(AtomicU64::new(0f64.to_bits()));
    // Set when a shutdown begins: no further job of the chunk starts.
    let no_more = Arc::new(AtomicBool::new(false));
    let handle = {
        let work: Vec<(String, Keep, i64)> = jobs
            .iter()
            .map(|j| (j.spec.clone(), j.keep, j.position))
            .collect();
        let (slots, current, progress, no_more) = (
            Arc::clone(&slots),
            Arc::clone(&current),
            Arc::clone(&progress),
            Arc::clone(&no_more),
        );
        let (limits, before_run, timeout) = (config.limits, config.before_run, config.job_timeout);
        sim.run(move || -> Vec<Ran> {
            let began = Instant::now();
            let study = parent_spec.as_deref().map(Study::from_parent_spec);
            let mut out = Vec::with_capacity(work.len());
            for (i, (spec, keep, position)) in work.iter().enumerate() {
                let overrun = i > 0 && began.elapsed() > CHUNK_OVERRUN;
                if no_more.load(Ordering::SeqCst) || overrun {
                    out.push(None);
                    continue;
                }
                let slot = &slots[i];
                if slot.cancel.load(Ordering::SeqCst) {
                    out.push(Some((JobEnd::Stopped(slot.reason()), 0.0)));
                    continue;
                }
                progress.store(0f64.to_bits(), Ordering::Relaxed);
                current.store(i, Ordering::SeqCst);
                let started = Instant::now();
                let end = match Study::stored_spec(spec, *position, study.as_ref(), &limits) {
                    Ok(spec) => catch(|| {
                        let deadline = started + timeout;
                        run_one(&spec, *keep, &limits, before_run, slot, &progress, deadline)
                    })
                    .unwrap_or_else(JobEnd::Panicked),
                    Err(e) => JobEnd::Invalid(
                        ProblemKind::InvalidScenario.body(format!("the stored scenario: {e}")),
                    ),
                };
                out.push(Some((end, started.elapsed().as_secs_f64())));
            }
            out
        })
    };

    // The first heartbeat after 200 ms, not at once: the claim has just written the rows,
    // and most short chunks finish before any heartbeat is due.
    let beat = Duration::from_millis(200);
    let mut tick = tokio::time::interval_at(tokio::time::Instant::now() + beat, beat);
    tokio::pin!(handle);
    let mut drain_deadline: Option<tokio::time::Instant> = None;
    let joined = loop {
        tokio::select! {
            r = &mut handle => break r,
            _ = tick.tick() => {
                let now = current.load(Ordering::SeqCst);
                let p = f64::from_bits(progress.load(Ordering::Relaxed));
                match shared.store.heartbeat_chunk(&lease, &jobs[now].id, p).await {
                    Ok(held) => {
                        let held: std::collections::HashMap<String, bool> = held.into_iter().collect();
                        for (job, slot) in jobs.iter().zip(slots.iter()) {
                            match held.get(&job.id) {
                                Some(true) => slot.stop(StopReason::Cancelled),
                                Some(false) => {}
                                // Lost (deleted, or claimed elsewhere after expiry): stop,
                                // and the fenced write will write nothing.
                                None => slot.stop(StopReason::Cancelled),
                            }
                        }
                    }
                    Err(e) => tracing::debug!(error = %e, "heartbeat failed"),
                }
                if let Some(d) = drain_deadline && tokio::time::Instant::now() >= d {
                    slots[current.load(Ordering::SeqCst)].stop(StopReason::Draining);
                }
            }
            _ = shutdown.changed(), if drain_deadline.is_none() => {
                no_more.store(true, Ordering::SeqCst);
                drain_deadline = Some(tokio::time::Instant::now() + config.drain_timeout);
            }
        }
    };
    if let Ok(mut map) = shared.running.lock() {
        for job in &jobs {
            map.remove(&job.id);
        }
    }
    let ran: Vec<Ran> = match joined {
        Ok(ran) => ran,
        Err(panic) => jobs
            .iter()
            .map(|_| Some((JobEnd::Panicked(panic.clone()), 0.0)))
            .collect(),
    };
    Settlement::new(config, lease, jobs, ran)
}

/// Runs one job on the simulation thread: progress into `progress`, stopping when its
/// slot says so or at `deadline`.
fn run_one(
    spec: &str,
    keep: Keep,
    limits: &ResourceLimits,
    before_run: Option<fn(&str)>,
    slot: &Slot,
    progress: &AtomicU64,
    deadline: Instant,
) -> JobEnd {
    // The clock is read on every 16th call only: at 100 Hz samples that is every 160 steps
    // (≈ 50 µs of CPU), far inside the timeout's resolution, and reading it at every
    // sample cost 0.5 ms of a 50 s job on this VM.
    let mut calls = 0u32;
    // The test seam: a test's hook sees the job's scenario (its canonical text) first.
    if let Some(hook) = before_run {
        hook(spec);
    }
    let ran = run_stored(spec, limits, keep, |fraction| {
        progress.store(fraction.clamp(0.0, 1.0).to_bits(), Ordering::Relaxed);
        if slot.cancel.load(Ordering::Relaxed) {
            return ControlFlow::Break(());
        }
        calls = calls.wrapping_add(1);
        if calls.is_multiple_of(16) && Instant::now() > deadline {
            slot.stop(StopReason::TimedOut);
            return ControlFlow::Break(());
        }
        ControlFlow::Continue(())
    });
    let (meta, summary, parquet) = match ran {
        Ok(x) => x,
        Err(StoredRunError::Invalid(p)) => {
            return JobEnd::Invalid(
                ProblemKind::InvalidScenario.body(format!("the stored scenario: {p}")),
            );
        }
        Err(StoredRunError::Encoding(e)) => {
            tracing::error!(error = %e, "result encoding failed");
            return JobEnd::Invalid(
                ProblemKind::Internal
                    .body("the result could not be encoded; the log has the cause"),
            );
        }
    };
    if summary.outcome == Outcome::Stopped {
        return JobEnd::Stopped(slot.reason());
    }
    JobEnd::Done(
        Box::new(Completion {
            outcome: summary.outcome.name().to_string(),
            summary: summary_json(&meta, &summary),
            result: parquet.map(|p| {
                let etag = hex(etag_hash(&p));
                (p, etag)
            }),
        }),
        summary.metrics.steps,
    )
}

/// A chunk's ends as its worker will write them: what each job's end is, its metric label
/// (the outcome of a success, else the end; none for a release), wall time and steps.
struct Settlement {
    lease: String,
    jobs: Vec<JobRecord>,
    ends: Vec<(String, Settle)>,
    tally: Vec<(Option<String>, f64, u64)>,
    /// Simulation wall time of the jobs started, and how many were.
    simulated_s: f64,
    started: usize,
}

impl Settlement {
    fn new(
        config: &WorkerConfig,
        lease: String,
        jobs: Vec<JobRecord>,
        ran: Vec<Ran>,
    ) -> Settlement {
        let mut tally: Vec<(Option<String>, f64, u64)> = Vec::with_capacity(jobs.len());
        let mut ends = Vec::with_capacity(jobs.len());
        let (mut simulated_s, mut started) = (0.0, 0usize);
        for (job, r) in jobs.iter().zip(ran) {
            let failed = |p: Value| Settle::Ended {
                state: JobState::Failed,
                error: Some(p),
            };
            let (end, label, wall, steps) = match r {
                None => (Settle::Released, None, 0.0, 0),
                Some((end, wall)) => {
                    simulated_s += wall;
                    started += 1;
                    match end {
                        JobEnd::Done(c, steps) => {
                            let outcome = c.outcome.clone();
                            (Settle::Succeeded(*c), Some(outcome), wall, steps)
                        }
                        JobEnd::Stopped(StopReason::Draining) => (Settle::Released, None, wall, 0),
                        JobEnd::Stopped(StopReason::Cancelled) => (
                            Settle::Ended {
                                state: JobState::Cancelled,
                                error: None,
                            },
                            Some("cancelled".to_string()),
                            wall,
                            0,
                        ),
                        JobEnd::Stopped(StopReason::TimedOut) => {
                            let p = ProblemKind::JobTimeout.body(format!(
                                "stopped after {:.1} s of wall-clock time",
                                config.job_timeout.as_secs_f64()
                            ));
                            (failed(p), Some("timed_out".to_string()), wall, 0)
                        }
                        JobEnd::Invalid(p) => (failed(p), Some("failed".to_string()), wall, 0),
                        JobEnd::Panicked(panic) => {
                            // A panic inside the simulation: fail this job, keep the worker.
                            tracing::error!(id = %job.id, error = %panic, "job panicked");
                            let p = ProblemKind::Internal
                                .body("the simulation stopped unexpectedly; this is a bug");
                            (failed(p), Some("failed".to_string()), wall, 0)
                        }
                    }
                }
            };
            ends.push((job.id.clone(), end));
            tally.push((label, wall, steps));
        }
        Settlement {
            lease,
            jobs,
            ends,
            tally,
            simulated_s,
            started,
        }
    }

    /// What the chunk measured of its batch, for the next claim's size.
    fn estimate(&self) -> Option<Estimate> {
        (self.started > 0).then(|| Estimate {
            parent: self.jobs.first().and_then(|j| j.parent_id.clone()),
            seconds_per_job: self.simulated_s / self.started as f64,
        })
    }

    /// Whether these ends may be written beside the next chunk's run: a batch's children,
    /// whose waiters wait for the batch. A run alone is written at once, so a single
    /// POSTed job keeps its latency.
    fn overlaps_next(&self) -> bool {
        self.jobs.iter().all(|j| j.parent_id.is_some())
    }

    /// Writes the ends in one transaction, then counts, logs and announces each one
    /// written. A job's end is counted once its write is committed, never for a write
    /// that failed or found its lease gone.
    async fn write(self, shared: &Shared) {
        let Settlement {
            lease,
            jobs,
            ends,
            tally,
            simulated_s,
            ..
        } = self;
        match shared.store.settle(&lease, ends).await {
            Ok(written) => {
                // A job alone logs its end at INFO; a chunk logs one INFO line, its jobs'
                // ends at DEBUG (a 10⁵-job study would otherwise write 10⁵ lines, and
                // formatting them took a tenth of a core beside the simulations).
                let alone = jobs.len() == 1;
                let (mut ended, mut released, mut lost) = (0usize, 0usize, 0usize);
                for ((job, (label, wall, steps)), ok) in jobs.iter().zip(tally).zip(written) {
                    let span = tracing::info_span!("job", id = %job.id, name = %job.name, attempt = job.attempts);
                    let _entered = span.enter();
                    match (ok, label) {
                        (true, Some(label)) => {
                            ended += 1;
                            if alone {
                                tracing::info!(end = %label, wall_s = wall, steps, "job ended");
                            } else {
                                tracing::debug!(end = %label, wall_s = wall, steps, "job ended");
                            }
                            shared.metrics.job_finished(&label, wall, steps);
                        }
                        (true, None) => {
                            released += 1;
                            tracing::debug!("job released for the next claim");
                        }
                        (false, _) => {
                            lost += 1;
                            tracing::warn!(
                                "lease lost before the job's end was written; nothing overwritten"
                            )
                        }
                    }
                }
                if !alone {
                    let batch = jobs
                        .first()
                        .and_then(|j| j.parent_id.as_deref())
                        .unwrap_or("");
                    tracing::info!(
                        batch,
                        jobs = jobs.len(),
                        ended,
                        released,
                        lost,
                        simulated_s,
                        "chunk settled"
                    );
                } else if released == 1 {
                    tracing::info!(id = %jobs[0].id, "job released for the next claim");
                }
                if jobs.len() > 1 {
                    // Released rows may wait for an idle worker of this process.
                    shared.work_available.notify_waiters();
                }
            }
            // The store's health logs an outage or a full disk once; the lease expires and
            // the jobs run again elsewhere (or after the restart).
            Err(e) => tracing::debug!(error = %e, "could not record the chunk's ends"),
        }
        for job in &jobs {
            shared.announce_finished(&job.id, job.parent_id.as_deref());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The nice value of the calling thread (Linux: field 19 of its stat line).
    #[cfg(target_os = "linux")]
    fn own_niceness() -> Option<i32> {
        let stat = std::fs::read_to_string("/proc/thread-self/stat").ok()?;
        // The command name may hold spaces: count fields after its closing parenthesis.
        let rest = &stat[stat.rfind(')')? + 2..];
        rest.split(' ').nth(16)?.parse().ok()
    }

    #[cfg(target_os = "linux")]
    #[tokio::test]
    async fn simulations_run_on_a_lower_priority_thread_that_survives_panics() {
        let sim = SimThread::spawn(0).unwrap();
        let (nice, name) = sim
            .run(|| {
                (
                    own_niceness(),
                    std::thread::current().name().map(str::to_string),
                )
            })
            .await
            .unwrap();
        assert_eq!(nice, Some(SIM_NICENESS));
        assert_eq!(name.as_deref(), Some("quadsim-sim-0"));
        assert_eq!(own_niceness(), Some(0), "the runtime's threads keep theirs");
        let boom = sim.run(|| -> u8 { panic!("on purpose") }).await;
        assert_eq!(boom, Err("on purpose".to_string()));
        assert_eq!(sim.run(|| 7).await, Ok(7), "the thread lives on");
    }
}
