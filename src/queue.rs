//! The queue as one process sees it: the store, the wake-ups of idle workers, the
//! announcements of finished jobs to waiters, the cancel flags of the jobs running here,
//! and the draining flag. The API and the workers share it; neither owns it.

use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};

use tokio::sync::{Notify, broadcast, watch};

use crate::store::Store;
use crate::telemetry::Metrics;

/// State shared by the API and the workers of one process.
#[derive(Debug)]
pub struct Shared {
    /// The store.
    pub store: Store,
    /// Wakes idle workers when a job is queued.
    pub work_available: Notify,
    /// Announces finished jobs to waiters (`Prefer: wait`, `?wait=`), who re-read only
    /// the job they wait for: no herd of reads on every completion.
    pub finished: broadcast::Sender<Finished>,
    /// Cancel flags of the jobs running in this process.
    pub running: Mutex<HashMap<String, Arc<AtomicBool>>>,
    /// Workers alive.
    pub alive: AtomicUsize,
    /// Workers running a job.
    pub busy: AtomicUsize,
    /// Metrics.
    pub metrics: Metrics,
    /// True from the start of a shutdown: readiness fails, submissions get 503, long
    /// polls answer at once, workers claim nothing more.
    pub draining: watch::Sender<bool>,
}

impl Shared {
    /// Shared state around a store.
    pub fn new(store: Store) -> Shared {
        Shared {
            store,
            work_available: Notify::new(),
            finished: broadcast::channel(1024).0,
            running: Mutex::new(HashMap::new()),
            alive: AtomicUsize::new(0),
            busy: AtomicUsize::new(0),
            metrics: Metrics::default(),
            draining: watch::channel(false).0,
        }
    }

    /// Whether a shutdown has begun.
    pub fn is_draining(&self) -> bool {
        *self.draining.borrow()
    }

    /// Begins a shutdown (idempotent): see [`Shared::draining`].
    pub fn begin_drain(&self) {
        self.draining.send_replace(true);
        self.work_available.notify_waiters();
    }

    /// Tells waiters that `id` (a child of `parent_id`, if any) may have finished.
    pub fn announce_finished(&self, id: &str, parent_id: Option<&str>) {
        // No receiver is not an error: nobody is waiting.
        let _ = self.finished.send(Finished {
            id: id.to_string(),
            parent_id: parent_id.map(str::to_string),
        });
    }

    /// Sets the in-process cancel flag of a running job (a cancel request for a job on
    /// another process reaches it through its heartbeat).
    pub fn cancel_local(&self, id: &str) {
        if let Ok(map) = self.running.lock()
            && let Some(flag) = map.get(id)
        {
            flag.store(true, Ordering::SeqCst);
        }
    }
}

/// A job that reached a terminal state (or may have: waiters re-read it).
#[derive(Clone, Debug)]
pub struct Finished {
    /// The job.
    pub id: String,
    /// Its comparison or batch.
    pub parent_id: Option<String>,
}

impl Finished {
    /// Whether a waiter on `id` should look again.
    pub fn concerns(&self, id: &str) -> bool {
        self.id == id || self.parent_id.as_deref() == Some(id)
    }
}
