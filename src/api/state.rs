//! The handlers' shared state: the queue, the settings, the render slots, and who is asking.

use std::time::Duration;

use quadsim_core::ResourceLimits;

use super::problem::ApiError;

use crate::queue::Shared;
use std::collections::HashMap;
use std::sync::Arc;

use crate::problem::ProblemKind;

/// API settings.
#[derive(Clone, Debug)]
pub struct ApiConfig {
    /// Largest body for a job, comparison or validation, bytes.
    pub max_body_bytes: usize,
    /// Largest body for a batch, bytes.
    pub max_batch_body_bytes: usize,
    /// Queue depth at which submissions get 503.
    pub max_queued_jobs: i64,
    /// Largest number of jobs one batch may expand to.
    pub max_batch_jobs: usize,
    /// Bearer tokens → owner id; `None` leaves the API open.
    pub api_keys: Option<HashMap<String, String>>,
    /// Limits every scenario is validated against.
    pub limits: ResourceLimits,
    /// Workers this process runs (readiness wants them alive).
    pub workers: usize,
    /// A request body must arrive within this once its handler reads it (then 408).
    pub body_timeout: Duration,
    /// JSON results, figures and reports rendered at once.
    pub max_renders: usize,
    /// How long a render waits for a slot before 503.
    pub render_wait: Duration,
    /// With API keys, `/metrics` needs one too.
    pub metrics_auth: bool,
}

/// Shared state of the handlers.
#[derive(Clone, Debug)]
pub struct AppState {
    /// Store, wake-ups, metrics, cancel flags.
    pub shared: Arc<Shared>,
    /// Settings.
    pub config: Arc<ApiConfig>,
    /// Slots for heavy renders (JSON results, figures, reports): a burst waits for one,
    /// or gets 503, instead of taking the machine's memory.
    pub renders: Arc<tokio::sync::Semaphore>,
    /// Simulation threads for summary-only jobs' samples, one per render slot (a replay
    /// holds a slot while it runs).
    pub replays: Arc<crate::worker::SimPool>,
}

impl AppState {
    /// The state for `config`.
    pub fn new(shared: Arc<Shared>, config: ApiConfig) -> AppState {
        AppState {
            renders: Arc::new(tokio::sync::Semaphore::new(config.max_renders.max(1))),
            replays: Arc::new(crate::worker::SimPool::spawn(config.max_renders.max(1))),
            shared,
            config: Arc::new(config),
        }
    }

    /// A render slot, waited for at most `render_wait`; 503 `busy` with Retry-After after.
    pub async fn render_slot(&self) -> Result<RenderSlot, ApiError> {
        let slot = Arc::clone(&self.renders).acquire_owned();
        match tokio::time::timeout(self.config.render_wait, slot).await {
            Ok(Ok(permit)) => Ok(RenderSlot {
                permit: Some(permit),
                renders: Arc::clone(&self.renders),
                slots: self.config.max_renders.max(1),
            }),
            _ => Err(ApiError::new(
                ProblemKind::Busy,
                "every render slot is taken (JSON results, figures, reports); retry shortly",
            )
            .retry_after(1)),
        }
    }
}

/// A held render slot. The last one given back returns the memory the renders freed to
/// the system ([`crate::memory`]), on the blocking pool: the heavy reads are bounded by
/// the slots while they run, and hold nothing resident once none does.
#[derive(Debug)]
pub struct RenderSlot {
    permit: Option<tokio::sync::OwnedSemaphorePermit>,
    renders: Arc<tokio::sync::Semaphore>,
    slots: usize,
}

impl Drop for RenderSlot {
    fn drop(&mut self) {
        drop(self.permit.take());
        if self.renders.available_permits() == self.slots {
            // Never on the async runtime's threads: a trim of a large heap takes
            // milliseconds.
            match tokio::runtime::Handle::try_current() {
                Ok(runtime) => drop(runtime.spawn_blocking(crate::memory::return_freed)),
                Err(_) => crate::memory::return_freed(),
            }
        }
    }
}

/// Who is asking: the owner id of the API key, or `None` when keys are off.
#[derive(Clone, Debug)]
pub struct Caller(pub Option<String>);
