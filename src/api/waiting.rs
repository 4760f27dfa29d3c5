//! Long polls: `?wait=N` and `Prefer: wait=N` wait for a job or group to finish, woken by
//! the queue's announcements, answered at once when the server drains.

use std::time::Duration;

use serde::Deserialize;

use super::problem::ApiError;
use super::state::AppState;

use crate::store::{JobKind, JobRecord};

/// The shortest interval between two looks at a waited-for group (see `wait_terminal`).
pub(super) const GROUP_RECHECK: Duration = Duration::from_millis(20);

/// Waits until `id` is terminal or `timeout` passes; returns the latest record.
pub(super) async fn wait_terminal(
    state: &AppState,
    id: &str,
    timeout: Duration,
) -> Result<Option<JobRecord>, ApiError> {
    let deadline = tokio::time::Instant::now() + timeout;
    let mut draining = state.shared.draining.subscribe();
    loop {
        // Subscribe before reading: a finish between the read and the wait is still seen.
        let mut finished = state.shared.finished.subscribe();
        let job = state.shared.store.get(id).await?;
        let group = job.as_ref().is_some_and(|j| j.kind != JobKind::Run);
        let done = match &job {
            None => true,
            Some(j) if j.kind == JobKind::Run => j.state.is_terminal(),
            // A group is terminal when none of its children is queued or running (as
            // `GroupTally::state` has it): counted, not read, since this runs on every
            // child's end.
            Some(j) => state.shared.store.unfinished_children(&j.id).await? == 0,
        };
        // A shutdown answers every long poll with the state it has now: the listener is
        // about to close, and a cut connection would tell the client nothing.
        if done || *draining.borrow_and_update() || tokio::time::Instant::now() >= deadline {
            return Ok(job);
        }
        if group {
            // Children of a batch end hundreds a second: look again at most every
            // 20 ms, so a waiter costs O(checks), not one count per child.
            tokio::time::sleep_until(deadline.min(tokio::time::Instant::now() + GROUP_RECHECK))
                .await;
        }
        // Wait for news of this job (or, if we fell behind, any news), and read again at
        // least every second: a missed cross-process notification costs a second at most.
        let news = async {
            loop {
                match finished.recv().await {
                    Ok(f) if !f.concerns(id) => {}
                    Ok(_) | Err(_) => return,
                }
            }
        };
        let until = deadline.min(tokio::time::Instant::now() + Duration::from_secs(1));
        tokio::select! {
            _ = tokio::time::timeout_at(until, news) => {}
            _ = draining.changed() => {}
        }
    }
}

/// The longest long poll (`?wait=`, `Prefer: wait=`), s: well inside the 60 s idle
/// timeout of common proxies and load balancers, so a waiting request is not cut.
pub const MAX_WAIT_S: u64 = 30;

/// Query of `GET /v1/jobs/{id}`.
#[derive(Debug, Deserialize)]
pub(super) struct WaitQuery {
    pub(super) wait: Option<u64>,
}

impl WaitQuery {
    /// Long-polls (at most [`MAX_WAIT_S`]) when `wait` was given.
    pub(super) async fn wait_for(&self, state: &AppState, id: &str) -> Result<(), ApiError> {
        if let Some(w) = self.wait {
            wait_terminal(state, id, Duration::from_secs(w.min(MAX_WAIT_S))).await?;
        }
        Ok(())
    }
}
