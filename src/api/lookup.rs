//! Finding what a caller may see: a resource by id (another owner's is 404, like a
//! missing one), a finished job's result, every result of a group, cancellation.

use super::problem::ApiError;
use super::state::{AppState, Caller};

use std::ops::ControlFlow;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use quadsim_core::ENGINE_VERSION;

use crate::hash::{etag_hash, hex};
use crate::problem::ProblemKind;
use crate::runner::run_stored;
use serde_json::Value;

use crate::output::{LabelColumn, StudyRow};
use crate::store::{JobKind, JobRecord, JobState, Keep, Store, StoreError};
use crate::study::Study;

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

/// A succeeded run's Parquet and its ETag: stored, or (a summary-only job) simulated
/// again from its stored scenario on the replay threads, holding a render slot, stopped
/// if the request goes away. The same function runs it as the worker did, so the bytes
/// (and the ETag) are those a stored result would have. 410 when the engine that ran the
/// job is not this one.
pub(super) async fn result_of(
    state: &AppState,
    job: &JobRecord,
) -> Result<(Vec<u8>, String), ApiError> {
    if job.state != JobState::Succeeded {
        return Err(not_ready(job));
    }
    if let Some(stored) = state.shared.store.result(&job.id).await? {
        return Ok(stored);
    }
    if job.keep != Keep::Summary {
        return Err(not_ready(job));
    }
    let ran_with = job
        .summary
        .as_ref()
        .and_then(|s| s["engine_version"].as_str())
        .unwrap_or("unknown");
    if ran_with != ENGINE_VERSION {
        return Err(ApiError::new(
            ProblemKind::EngineChanged,
            format!(
                "the job kept only its summary and ran on engine {ran_with}; this server runs {ENGINE_VERSION}, which may not reproduce its samples: submit the scenario again"
            ),
        ));
    }
    let _slot = state.render_slot().await?;
    // Set when this future is dropped (the client went away): the run stops.
    let stop = Arc::new(AtomicBool::new(false));
    let _guard = StopOnDrop(Arc::clone(&stop));
    // A child of a designed study keeps no scenario: its parent's document rebuilds it.
    let parent_spec = match (&job.parent_id, job.spec.is_empty()) {
        (Some(parent), true) => state.shared.store.get(parent).await?.map(|p| p.spec),
        _ => None,
    };
    let (spec, position, limits) = (job.spec.clone(), job.position, state.config.limits);
    let ran = state
        .replays
        .run(move || {
            let study = parent_spec.as_deref().map(Study::from_parent_spec);
            let spec = Study::stored_spec(&spec, position, study.as_ref(), &limits)?;
            run_stored(&spec, &limits, Keep::Samples, |_| {
                if stop.load(Ordering::Relaxed) {
                    ControlFlow::Break(())
                } else {
                    ControlFlow::Continue(())
                }
            })
            .map_err(|e| e.to_string())
        })
        .await
        .map_err(ApiError::internal)?
        .map_err(ApiError::internal)?;
    let parquet = ran
        .2
        .ok_or_else(|| ApiError::internal("a replay kept no samples"))?;
    let etag = hex(etag_hash(&parquet));
    Ok((parquet, etag))
}

/// Sets its flag when dropped.
struct StopOnDrop(Arc<AtomicBool>);

impl Drop for StopOnDrop {
    fn drop(&mut self) {
        self.0.store(true, Ordering::Relaxed);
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
        out.push(result_of(state, c).await?);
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

/// Jobs read per page when a batch's tables are built: about 3 MB of rows at once.
const PAGE: i64 = 1000;

/// Feeds every child of batch `id` to `each`, a page at a time (memory flat in the
/// batch's size), until `each` fails; returns whether every child has finished.
pub(super) async fn each_child<E: From<StoreError>>(
    store: &Store,
    id: &str,
    mut each: impl FnMut(StudyRow<'_>) -> Result<(), E>,
) -> Result<bool, E> {
    let mut pages = Pages::default();
    while let Some(after) = pages.after {
        let page = store.children_page(id, after, PAGE).await?;
        pages.feed(&page, &mut each)?;
    }
    Ok(pages.finished)
}

/// [`each_child`] from a thread of the blocking pool: each page is awaited on `runtime`,
/// and `each` runs outside it (it may block, as a streamed body's writer does).
pub(super) fn each_child_blocking<E: From<StoreError>>(
    runtime: &tokio::runtime::Handle,
    store: &Store,
    id: &str,
    mut each: impl FnMut(StudyRow<'_>) -> Result<(), E>,
) -> Result<bool, E> {
    let mut pages = Pages::default();
    while let Some(after) = pages.after {
        let page = runtime.block_on(store.children_page(id, after, PAGE))?;
        pages.feed(&page, &mut each)?;
    }
    Ok(pages.finished)
}

/// Where a walk through a batch's children is: the position to read after (none at the
/// end), and whether every child seen had finished.
struct Pages {
    after: Option<i64>,
    finished: bool,
}

impl Default for Pages {
    fn default() -> Pages {
        Pages {
            after: Some(-1),
            finished: true,
        }
    }
}

impl Pages {
    fn feed<E>(
        &mut self,
        page: &[JobRecord],
        each: &mut impl FnMut(StudyRow<'_>) -> Result<(), E>,
    ) -> Result<(), E> {
        for c in page {
            let label = c
                .label
                .as_deref()
                .and_then(|l| serde_json::from_str::<Value>(l).ok())
                .and_then(|v| match v {
                    Value::Object(m) => Some(m),
                    _ => None,
                })
                .unwrap_or_default();
            self.finished &= c.state.is_terminal();
            each(StudyRow {
                job_id: Some(&c.id),
                state: c.state.as_str(),
                outcome: c.outcome.as_deref(),
                label: &label,
                summary: c.summary.as_ref(),
            })?;
        }
        self.after = match page.last() {
            Some(last) if page.len() as i64 == PAGE => Some(last.position),
            _ => None,
        };
        Ok(())
    }
}

/// The label columns of a batch's metrics table, from the study its spec keeps (a
/// design); a list's spec keeps no document, and its one label is the index.
pub(super) fn label_columns(parent: &JobRecord) -> Vec<LabelColumn> {
    match Study::from_parent_spec(&parent.spec) {
        Ok(study) => study.label_columns(),
        Err(_) => Study::list_label_columns(),
    }
}

/// The swept paths of a batch, from its stored spec (sorted: the grid's order).
pub(super) fn grid_paths(parent: &JobRecord) -> Vec<String> {
    serde_json::from_str::<Value>(&parent.spec)
        .ok()
        .and_then(|s| s["sweep"].as_object().map(|m| m.keys().cloned().collect()))
        .unwrap_or_default()
}

/// The drawn paths of a batch (vector components with their index), from its stored spec.
pub(super) fn drawn_paths(parent: &JobRecord) -> Vec<String> {
    serde_json::from_str::<Value>(&parent.spec)
        .ok()
        .and_then(|s| {
            s["draws"]["paths"].as_array().map(|a| {
                a.iter()
                    .filter_map(|p| p.as_str().map(str::to_string))
                    .collect()
            })
        })
        .unwrap_or_default()
}
