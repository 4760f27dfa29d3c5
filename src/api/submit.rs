//! Submission: a validated scenario or group as the rows to store, idempotency keys, the
//! queue's admission (draining, full), and the answer to a `POST` (201/202 with its
//! Location, or the finished resource under `Prefer: wait`).

use axum::Json;
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde_json::Value;

use super::extract::prefer_wait;
use super::problem::ApiError;
use super::state::AppState;
use super::views::{path_for, view};
use super::waiting::wait_terminal;

use crate::hash::{content_hash, scenario_hash};
use crate::problem::ProblemKind;
use crate::scenario::{ScenarioFile, ScenarioProblems, validate};
use crate::store::{Idempotency, Inserted, JobKind, JobState, Keep, NewJob};

/// A new UUIDv7 (time-ordered) id.
pub(super) fn new_id() -> String {
    uuid::Uuid::now_v7().to_string()
}

/// A validated scenario as the row to store.
pub(super) fn run_row(
    file: &ScenarioFile,
    owner: &Option<String>,
    parent: Option<&str>,
    label: Option<String>,
    position: i64,
) -> NewJob {
    let spec = file.canonical_json();
    NewJob {
        id: new_id(),
        kind: JobKind::Run,
        parent_id: parent.map(str::to_string),
        owner: owner.clone(),
        name: file.name.clone(),
        spec_hash: scenario_hash(&spec),
        spec,
        label,
        position,
        keep: Keep::Samples,
        failed: None,
    }
}

/// A child born failed: a drawn scenario that does not validate. Its spec is the document
/// as drawn (it has no canonical form), its error the problem with its pointers.
pub(super) fn failed_row(
    doc: &Value,
    fallback_name: &str,
    owner: &Option<String>,
    parent: &str,
    label: Option<String>,
    position: usize,
    problem: Value,
) -> NewJob {
    let spec = doc.to_string();
    NewJob {
        id: new_id(),
        kind: JobKind::Run,
        parent_id: Some(parent.to_string()),
        owner: owner.clone(),
        name: doc["name"]
            .as_str()
            .filter(|n| !n.chars().any(char::is_control))
            .unwrap_or(fallback_name)
            .to_string(),
        spec_hash: content_hash(spec.as_bytes()),
        spec,
        label,
        position: position as i64,
        keep: Keep::Samples,
        failed: Some(problem),
    }
}

/// The `Idempotency-Key` header (≤ 255 chars, quotes allowed) with the request fingerprint.
pub(super) fn idempotency(
    headers: &HeaderMap,
    route: &str,
    canonical_body: &str,
) -> Result<Option<Idempotency>, ApiError> {
    let Some(raw) = headers.get("idempotency-key") else {
        return Ok(None);
    };
    let key = raw
        .to_str()
        .map_err(|_| ApiError::bad_request("Idempotency-Key must be visible ASCII"))?
        .trim()
        .trim_matches('"');
    // The header as sent is measured (the document's maxLength), not what is left after
    // trimming quotes and spaces: 256 characters are refused however they are made up.
    if key.is_empty() || raw.len() > 255 {
        return Err(ApiError::bad_request(
            "Idempotency-Key must be 1 to 255 characters",
        ));
    }
    Ok(Some(Idempotency {
        key: key.to_string(),
        fingerprint: content_hash(format!("{route}\n{canonical_body}").as_bytes()),
    }))
}

/// 503 while draining. (A full queue is found by the store's insert, exactly under
/// concurrent submissions: see `insert`.)
pub(super) fn admit(state: &AppState) -> Result<(), ApiError> {
    if state.shared.is_draining() {
        return Err(draining());
    }
    Ok(())
}

pub(super) fn draining() -> ApiError {
    ApiError::new(
        ProblemKind::Draining,
        "this server is draining; submit again shortly",
    )
    .retry_after(5)
}

/// Inserts and reports (job id, replayed); 503 `queue-full` when the rows would take the
/// queue past its limit.
pub(super) async fn insert(
    state: &AppState,
    rows: &[NewJob],
    idem: Option<&Idempotency>,
) -> Result<(String, bool), ApiError> {
    let limit = state.config.max_queued_jobs;
    let inserted = state.shared.store.insert(rows, idem, limit).await?;
    if let Inserted::Created(_) = &inserted {
        state
            .shared
            .metrics
            .submitted(rows.iter().filter(|r| r.kind == JobKind::Run).count() as u64);
        state.shared.work_available.notify_waiters();
        // A worker that was between its claim and its wait misses notify_waiters;
        // notify_one stores a permit for it.
        state.shared.work_available.notify_one();
    }
    answer(state, inserted)
}

/// A key already used, read before a costly submission is built (a batch's expansion):
/// `Some` answer as [`insert`] would give it, `None` when the key is new (or absent).
pub(super) async fn replayed(
    state: &AppState,
    owner: &Option<String>,
    idem: Option<&Idempotency>,
) -> Result<Option<(String, bool)>, ApiError> {
    let Some(idem) = idem else {
        return Ok(None);
    };
    match state.shared.store.find_key(owner, idem).await? {
        None => Ok(None),
        Some(found) => answer(state, found).map(Some),
    }
}

/// What an insert's outcome answers: (job id, replayed), or the problem.
fn answer(state: &AppState, inserted: Inserted) -> Result<(String, bool), ApiError> {
    let limit = state.config.max_queued_jobs;
    match inserted {
        Inserted::Created(id) => Ok((id, false)),
        Inserted::Replayed(id) => Ok((id, true)),
        Inserted::KeyReused => Err(ApiError::new(
            ProblemKind::IdempotencyKeyReused,
            "this Idempotency-Key was used with a different request",
        )),
        Inserted::QueueFull { depth } => {
            // About the time the workers need for the queue at 20 jobs/s each, 1-60 s.
            let retry = (depth / (state.config.workers.max(1) as i64 * 20)).clamp(1, 60) as u64;
            Err(ApiError::new(
                ProblemKind::QueueFull,
                format!("{depth} jobs are waiting (limit {limit}); retry later"),
            )
            .retry_after(retry))
        }
    }
}

pub(super) fn with_headers(
    status: StatusCode,
    body: Value,
    location: Option<String>,
    extra: &[(&'static str, String)],
) -> Response {
    let mut res = (status, Json(body)).into_response();
    let h = res.headers_mut();
    h.insert(header::CACHE_CONTROL, HeaderValue::from_static("no-store"));
    if let Some(l) = location
        && let Ok(v) = HeaderValue::from_str(&l)
    {
        h.insert(header::LOCATION, v);
    }
    for (k, v) in extra {
        if let Ok(v) = HeaderValue::from_str(v) {
            h.insert(*k, v);
        }
    }
    res
}

/// The answer to a submission: 202 + Location + Retry-After, or 200 when `Prefer: wait`
/// saw it finish; `Idempotent-Replayed: true` on a replay.
pub(super) async fn submitted(
    state: &AppState,
    headers: &HeaderMap,
    id: String,
    replayed: bool,
    kind: JobKind,
) -> Result<Response, ApiError> {
    let location = format!("/v1/{}/{id}", path_for(kind));
    let mut extra = Vec::new();
    if replayed {
        extra.push(("idempotent-replayed", "true".to_string()));
    }
    let (record, finished) = match prefer_wait(headers) {
        Some(wait) => {
            extra.push(("preference-applied", format!("wait={}", wait.as_secs())));
            let r = wait_terminal(state, &id, wait).await?;
            let fin = match &r {
                Some(j) if j.kind == JobKind::Run => j.state.is_terminal(),
                Some(j) => state.shared.store.tally(&j.id).await?.state().is_terminal(),
                None => false,
            };
            (r, fin)
        }
        None => (state.shared.store.get(&id).await?, false),
    };
    let record = record.ok_or_else(|| ApiError::not_found("job"))?;
    let body = view(state, &record).await?;
    // Without `Prefer: wait` the answer is 202 whatever the state; a short job may have
    // ended before it was read back (or a replay finds it ended), and then there is
    // nothing to retry after.
    let ended = body["state"]
        .as_str()
        .and_then(JobState::parse)
        .is_some_and(JobState::is_terminal);
    if !ended {
        extra.push(("retry-after", "1".to_string()));
    }
    Ok(with_headers(
        if finished {
            StatusCode::OK
        } else {
            StatusCode::ACCEPTED
        },
        body,
        Some(location),
        &extra,
    ))
}

pub(super) fn problem_at(pointer: String, detail: String) -> ApiError {
    ApiError::at(ProblemKind::InvalidRequest, pointer, detail)
}

pub(super) fn object(body: &Value) -> Result<&serde_json::Map<String, Value>, ApiError> {
    body.as_object()
        .ok_or_else(|| problem_at(String::new(), "the body must be a JSON object".into()))
}

pub(super) fn reject_unknown(
    map: &serde_json::Map<String, Value>,
    allowed: &[&str],
) -> Result<(), ApiError> {
    match map.keys().find(|k| !allowed.contains(&k.as_str())) {
        Some(k) => Err(problem_at(
            format!("/{k}"),
            format!("unknown field `{k}`, expected one of {allowed:?}"),
        )),
        None => Ok(()),
    }
}

pub(super) fn parse_scenario(
    v: &Value,
    state: &AppState,
    pointer: &str,
) -> Result<ScenarioFile, ApiError> {
    tokio::task::block_in_place(|| {
        let (file, _) = validate(v, &state.config.limits)?;
        Ok(file)
    })
    .map_err(|p: ScenarioProblems| ApiError::invalid(&p, pointer))
}

pub(super) fn parent_row(
    kind: JobKind,
    owner: &Option<String>,
    name: String,
    spec: &Value,
) -> NewJob {
    let text = spec.to_string();
    NewJob {
        id: new_id(),
        kind,
        parent_id: None,
        owner: owner.clone(),
        name,
        spec_hash: content_hash(text.as_bytes()),
        spec: text,
        label: None,
        position: 0,
        keep: Keep::Samples,
        failed: None,
    }
}
