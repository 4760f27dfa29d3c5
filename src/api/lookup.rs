//! Finding what a caller may see: a resource by id (another owner's is 404, like a
//! missing one), a finished job's result, every result of a group, cancellation.

use super::problem::ApiError;
use super::state::{AppState, Caller};

use crate::problem::ProblemKind;
use crate::store::{JobKind, JobRecord, JobState};

/// Looks a job up for `caller`; another owner's job is 404, like a missing one.
pub(super) async fn owned(
    state: &AppState,
    caller: &Caller,
    id: &str,
    kind: Option<JobKind>,
    what: &str,
) -> Result<JobRecord, ApiError> {
    let job = state
        .shared
        .store
        .get(id)
        .await?
        .ok_or_else(|| ApiError::not_found(what))?;
    if caller.0.is_some() && job.owner != caller.0 {
        return Err(ApiError::not_found(what));
    }
    if kind.is_some_and(|k| k != job.kind) {
        return Err(ApiError::not_found(what));
    }
    Ok(job)
}

/// Requests cancellation in the store and sets the local flags at once.
pub(super) async fn cancel_ids(state: &AppState, ids: &[String]) -> Result<(), ApiError> {
    state.shared.store.request_cancel(ids).await?;
    for id in ids {
        state.shared.cancel_local(id);
        state.shared.announce_finished(id, None);
    }
    Ok(())
}

/// 409 for a run without a result: Retry-After while it can still finish.
pub(super) fn not_ready(job: &JobRecord) -> ApiError {
    if job.state.is_terminal() {
        ApiError::new(
            ProblemKind::NoResult,
            format!("the job ended {} without a result", job.state.as_str()),
        )
    } else {
        ApiError::new(
            ProblemKind::ResultNotReady,
            format!("the job is {}", job.state.as_str()),
        )
        .retry_after(1)
    }
}

pub(super) async fn all_results(
    state: &AppState,
    children: &[JobRecord],
) -> Result<Vec<(Vec<u8>, String)>, ApiError> {
    if let Some(c) = children.iter().find(|c| c.state != JobState::Succeeded) {
        return Err(not_ready(c));
    }
    let mut out = Vec::new();
    for c in children {
        out.push(
            state
                .shared
                .store
                .result(&c.id)
                .await?
                .ok_or_else(|| not_ready(c))?,
        );
    }
    Ok(out)
}

/// A comparison or batch the caller may see, with its children in order: the prologue of
/// every group handler.
pub(super) async fn group(
    state: &AppState,
    caller: &Caller,
    id: &str,
    kind: Option<JobKind>,
    what: &str,
) -> Result<(JobRecord, Vec<JobRecord>), ApiError> {
    let parent = owned(state, caller, id, kind, what).await?;
    let children = state.shared.store.children(id).await?;
    Ok((parent, children))
}
