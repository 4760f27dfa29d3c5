//! The worker pool: the only code in the service that runs simulations. Each of N worker
//! tasks claims one job at a time from the store and runs it on its own simulation thread,
//! never on the runtime's threads, at a lower scheduling priority (nice 10 on Linux): when
//! requests and simulations compete for the cores, requests go first, so HTTP latency does
//! not depend on the simulation load. Progress and cancellation go through the core's observer; a
//! heartbeat every 200 ms writes progress and reads cancel requests; a job that panics is
//! failed with a problem and the worker lives on; a job over its wall-clock budget fails
//! as timed out; at shutdown running jobs get a grace period, then go back to the queue.

use std::ops::ControlFlow;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use quadsim_core::{Outcome, ResourceLimits};
use serde_json::Value;
use tokio::sync::watch;
use tracing::Instrument;

use crate::hash::{etag_hash, fnv1a64, hex};
use crate::output::summary_json;
use crate::problem::ProblemKind;
use crate::queue::Shared;
use crate::runner::{StoredRunError, run_stored};
use crate::store::{Claimed, Completion, JobState};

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
    /// Test seam: called with the scenario name on the blocking thread before each run
    /// (tests make it panic to check that a failing job leaves its worker alive). `None`
    /// in production.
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

enum JobEnd {
    Done(Box<Completion>, u64),
    Stopped(StopReason),
    Invalid(Value),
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
    loop {
        if *shutdown.borrow() || shared.is_draining() {
            return;
        }
        // Register for the wake-up before looking at the queue: a job queued between the
        // look and the wait then still wakes us (no lost wake-up).
        let notified = shared.work_available.notified();
        tokio::pin!(notified);
        notified.as_mut().enable();
        match shared.store.claim(&name).await {
            Ok(Some(claimed)) => {
                shared.busy.fetch_add(1, Ordering::SeqCst);
                let span = tracing::info_span!("job", id = %claimed.job.id, name = %claimed.job.name, attempt = claimed.job.attempts);
                let (id, parent) = (claimed.job.id.clone(), claimed.job.parent_id.clone());
                run_job(shared, config, &sim, claimed, shutdown.clone())
                    .instrument(span)
                    .await;
                shared.busy.fetch_sub(1, Ordering::SeqCst);
                shared.announce_finished(&id, parent.as_deref());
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

async fn run_job(
    shared: &Arc<Shared>,
    config: &WorkerConfig,
    sim: &SimThread,
    claimed: Claimed,
    mut shutdown: watch::Receiver<bool>,
) {
    let Claimed { job, lease } = claimed;
    let id = job.id.clone();
    let cancel = Arc::new(AtomicBool::new(false));
    let reason = Arc::new(Mutex::new(None::<StopReason>));
    let progress = Arc::new(AtomicU64::new(0f64.to_bits()));
    if let Ok(mut map) = shared.running.lock() {
        map.insert(id.clone(), Arc::clone(&cancel));
    }
    let started = Instant::now();
    let deadline = started + config.job_timeout;
    let limits = config.limits;
    let before_run = config.before_run;
    let spec = job.spec.clone();
    let keep = job.keep;
    let (c2, r2, p2) = (
        Arc::clone(&cancel),
        Arc::clone(&reason),
        Arc::clone(&progress),
    );
    let handle = sim.run(move || -> JobEnd {
        // The clock is read on every 16th call only: at 100 Hz samples that is every
        // 160 steps (≈ 50 µs of CPU), far inside the timeout's resolution, and reading it
        // at every sample cost 0.5 ms of a 50 s job on this VM.
        let mut calls = 0u32;
        let ran = run_stored(&spec, &limits, keep, before_run, |fraction| {
            p2.store(fraction.clamp(0.0, 1.0).to_bits(), Ordering::Relaxed);
            if c2.load(Ordering::Relaxed) {
                return ControlFlow::Break(());
            }
            calls = calls.wrapping_add(1);
            if calls.is_multiple_of(16) && Instant::now() > deadline {
                if let Ok(mut r) = r2.lock() {
                    r.get_or_insert(StopReason::TimedOut);
                }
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
            let why = r2
                .lock()
                .ok()
                .and_then(|r| *r)
                .unwrap_or(StopReason::Cancelled);
            return JobEnd::Stopped(why);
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
    });

    // The first heartbeat after 200 ms, not at once: the claim has just written the row,
    // and most short jobs finish before any heartbeat is due.
    let beat = Duration::from_millis(200);
    let mut tick = tokio::time::interval_at(tokio::time::Instant::now() + beat, beat);
    tokio::pin!(handle);
    let mut drain_deadline: Option<tokio::time::Instant> = None;
    let joined = loop {
        tokio::select! {
            r = &mut handle => break r,
            _ = tick.tick() => {
                let p = f64::from_bits(progress.load(Ordering::Relaxed));
                match shared.store.heartbeat(&id, &lease, p).await {
                    Ok(Some(true)) => cancel.store(true, Ordering::SeqCst),
                    Ok(Some(false)) => {}
                    Ok(None) => {
                        // Lease lost (deleted, or claimed elsewhere after expiry): stop, write nothing.
                        if let Ok(mut r) = reason.lock() { r.get_or_insert(StopReason::Cancelled); }
                        cancel.store(true, Ordering::SeqCst);
                    }
                    Err(e) => tracing::debug!(error = %e, "heartbeat failed"),
                }
                if let Some(d) = drain_deadline && tokio::time::Instant::now() >= d {
                    if let Ok(mut r) = reason.lock() { r.get_or_insert(StopReason::Draining); }
                    cancel.store(true, Ordering::SeqCst);
                }
            }
            _ = shutdown.changed(), if drain_deadline.is_none() => {
                drain_deadline = Some(tokio::time::Instant::now() + config.drain_timeout);
            }
        }
    };
    if let Ok(mut map) = shared.running.lock() {
        map.remove(&id);
    }
    let wall = started.elapsed().as_secs_f64();
    let store = &shared.store;
    // (metric label, steps, the write): a job's end is counted once its write is
    // committed, never for a write that failed or found its lease gone.
    let (label, steps, write) = match joined {
        Ok(JobEnd::Done(c, steps)) => {
            tracing::info!(outcome = %c.outcome, wall_s = wall, steps, "job succeeded");
            let label = c.outcome.clone();
            (Some(label), steps, store.complete(&id, &lease, *c).await)
        }
        Ok(JobEnd::Stopped(StopReason::Draining)) => {
            tracing::info!("job released for the next start");
            (None, 0, store.release(&id, &lease).await)
        }
        Ok(JobEnd::Stopped(StopReason::Cancelled)) => (
            Some("cancelled".to_string()),
            0,
            store.finish(&id, &lease, JobState::Cancelled, None).await,
        ),
        Ok(JobEnd::Stopped(StopReason::TimedOut)) => {
            let p = ProblemKind::JobTimeout.body(format!(
                "stopped after {:.1} s of wall-clock time",
                config.job_timeout.as_secs_f64()
            ));
            (
                Some("timed_out".to_string()),
                0,
                store.finish(&id, &lease, JobState::Failed, Some(&p)).await,
            )
        }
        Ok(JobEnd::Invalid(p)) => (
            Some("failed".to_string()),
            0,
            store.finish(&id, &lease, JobState::Failed, Some(&p)).await,
        ),
        Err(panic) => {
            // A panic inside the simulation: fail this job, keep the worker.
            tracing::error!(error = %panic, "job panicked");
            let p =
                ProblemKind::Internal.body("the simulation stopped unexpectedly; this is a bug");
            (
                Some("failed".to_string()),
                0,
                store.finish(&id, &lease, JobState::Failed, Some(&p)).await,
            )
        }
    };
    match write {
        Ok(true) => {
            if let Some(label) = label {
                shared.metrics.job_finished(&label, wall, steps);
            }
        }
        Ok(false) => {
            tracing::warn!("lease lost before the result was written; nothing overwritten")
        }
        // The store's health logs an outage or a full disk once; the lease expires and
        // the job runs again elsewhere (or after the restart).
        Err(e) => tracing::debug!(error = %e, "could not record the job's end"),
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
