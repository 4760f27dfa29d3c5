//! `/v1/jobs`: submit one scenario, read its state, long-poll, fetch the result as JSON or
//! Parquet, cancel, delete, list. Shared helpers for the views and waits of every kind.

use std::time::Duration;

use axum::Json;
use axum::body::Body;
use axum::extract::{Extension, Path, State};
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use quadsim_core::ENGINE_VERSION;
use serde::Deserialize;
use serde_json::{Value, json};

use super::{
    ApiError, ApiQuery, AppState, Caller, Format, JsonBody, PARQUET_MEDIA_TYPE, json_value,
    negotiate, prefer_wait,
};
use crate::output::write_run_json;
use crate::runner::fnv1a64;
use crate::scenario::ScenarioFile;
use crate::store::{Idempotency, Inserted, JobKind, JobRecord, JobState, ListQuery, NewJob};
use crate::timefmt::rfc3339;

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
        spec_hash: format!(
            "{:016x}",
            fnv1a64(format!("{spec}\n{ENGINE_VERSION}").as_bytes())
        ),
        spec,
        label,
        position,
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
    if key.is_empty() || key.len() > 255 {
        return Err(ApiError::bad_request(
            "Idempotency-Key must be 1 to 255 characters",
        ));
    }
    Ok(Some(Idempotency {
        key: key.to_string(),
        fingerprint: format!(
            "{:016x}",
            fnv1a64(format!("{route}\n{canonical_body}").as_bytes())
        ),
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

fn draining() -> ApiError {
    ApiError::new(
        StatusCode::SERVICE_UNAVAILABLE,
        "draining",
        "Shutting down",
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
    match state.shared.store.insert(rows, idem, limit).await? {
        Inserted::Created(id) => {
            state
                .shared
                .metrics
                .submitted(rows.iter().filter(|r| r.kind == JobKind::Run).count() as u64);
            state.shared.work_available.notify_waiters();
            // A worker that was between its claim and its wait misses notify_waiters;
            // notify_one stores a permit for it.
            state.shared.work_available.notify_one();
            Ok((id, false))
        }
        Inserted::Replayed(id) => Ok((id, true)),
        Inserted::KeyReused => Err(ApiError::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            "idempotency-key-reused",
            "Idempotency key reused",
            "this Idempotency-Key was used with a different request",
        )),
        Inserted::QueueFull { depth } => {
            // About the time the workers need for the queue at 20 jobs/s each, 1-60 s.
            let retry = (depth / (state.config.workers.max(1) as i64 * 20)).clamp(1, 60) as u64;
            Err(ApiError::new(
                StatusCode::SERVICE_UNAVAILABLE,
                "queue-full",
                "Queue full",
                format!("{depth} jobs are waiting (limit {limit}); retry later"),
            )
            .retry_after(retry))
        }
    }
}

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

/// The state of a parent, derived from its children: running while any is unfinished
/// (queued if none started), then failed if any failed, cancelled if all were, else
/// succeeded.
pub(super) fn derived_state(children: &[JobRecord]) -> JobState {
    if children.iter().any(|c| !c.state.is_terminal()) {
        return if children.iter().all(|c| c.state == JobState::Queued) {
            JobState::Queued
        } else {
            JobState::Running
        };
    }
    if children.iter().any(|c| c.state == JobState::Failed) {
        JobState::Failed
    } else if !children.is_empty() && children.iter().all(|c| c.state == JobState::Cancelled) {
        JobState::Cancelled
    } else {
        JobState::Succeeded
    }
}

fn path_for(kind: JobKind) -> &'static str {
    match kind {
        JobKind::Run => "jobs",
        JobKind::Comparison => "comparisons",
        JobKind::Batch => "batches",
    }
}

/// The JSON view of a run job.
pub(super) fn run_view(j: &JobRecord) -> Value {
    let base = format!("/v1/jobs/{}", j.id);
    let mut v = json!({
        "id": j.id,
        "kind": "run",
        "state": j.state.as_str(),
        "progress": if j.state == JobState::Succeeded { 1.0 } else { j.progress },
        "attempts": j.attempts,
        "created_at": rfc3339(j.created_at),
        "started_at": j.started_at.map(rfc3339),
        "finished_at": j.finished_at.map(rfc3339),
        "scenario": { "name": j.name, "hash": j.spec_hash },
        "cancel_requested": j.cancel_requested,
        "links": { "self": base, "result": format!("{base}/result"), "cancel": format!("{base}/cancel") },
    });
    if let Some(p) = &j.parent_id {
        v["parent_id"] = json!(p);
    }
    if let Some(l) = &j.label {
        v["label"] = serde_json::from_str::<Value>(l).unwrap_or_else(|_| json!(l));
    }
    if let Some(o) = &j.outcome {
        v["outcome"] = json!(o);
    }
    if let Some(s) = &j.summary {
        v["summary"] = s.clone();
    }
    if let Some(e) = &j.error {
        v["error"] = e.clone();
    }
    v
}

/// The JSON view of a parent (comparison or batch) with its derived state and counts.
pub(super) fn parent_view(p: &JobRecord, children: &[JobRecord]) -> Value {
    let base = format!("/v1/{}/{}", path_for(p.kind), p.id);
    let state = derived_state(children);
    let mut counts = serde_json::Map::new();
    for s in JobState::ALL {
        counts.insert(
            s.as_str().into(),
            json!(children.iter().filter(|c| c.state == s).count()),
        );
    }
    let progress = if children.is_empty() {
        1.0
    } else {
        children
            .iter()
            .map(|c| {
                if c.state.is_terminal() {
                    1.0
                } else {
                    c.progress
                }
            })
            .sum::<f64>()
            / children.len() as f64
    };
    json!({
        "id": p.id,
        "kind": p.kind.as_str(),
        "state": state.as_str(),
        "progress": progress,
        "created_at": rfc3339(p.created_at),
        "finished_at": if state.is_terminal() { children.iter().filter_map(|c| c.finished_at).max().map(rfc3339) } else { None },
        "name": p.name,
        "counts": counts,
        "links": { "self": base.clone(), "cancel": format!("{base}/cancel") },
    })
}

/// The shortest interval between two looks at a waited-for group (see `wait_terminal`).
const GROUP_RECHECK: Duration = Duration::from_millis(20);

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
            // `derived_state` has it): counted, not read, since this runs on every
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

fn with_headers(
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
                Some(j) => derived_state(&state.shared.store.children(&j.id).await?).is_terminal(),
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

/// The view of any job kind.
pub(super) async fn view(state: &AppState, j: &JobRecord) -> Result<Value, ApiError> {
    Ok(match j.kind {
        JobKind::Run => run_view(j),
        _ => {
            let children = state.shared.store.children(&j.id).await?;
            super::groups::group_view(j, &children)
        }
    })
}

/// `POST /v1/jobs`.
pub(super) async fn submit(
    State(state): State<AppState>,
    Extension(caller): Extension<Caller>,
    headers: HeaderMap,
    JsonBody(body): JsonBody,
) -> Result<Response, ApiError> {
    json_value(&body)?;
    let (file, _) = super::parse_off_runtime(&body, &state.config.limits)
        .map_err(|p| ApiError::invalid(&p, ""))?;
    let row = run_row(&file, &caller.0, None, None, 0);
    let idem = idempotency(&headers, "/v1/jobs", &row.spec)?;
    admit(&state)?;
    let (id, replayed) = insert(&state, &[row], idem.as_ref()).await?;
    submitted(&state, &headers, id, replayed, JobKind::Run).await
}

/// Query of `GET /v1/jobs/{id}`.
#[derive(Debug, Deserialize)]
pub(super) struct WaitQuery {
    wait: Option<u64>,
}

impl WaitQuery {
    /// Long-polls (at most 30 s) when `wait` was given.
    pub(super) async fn wait_for(&self, state: &AppState, id: &str) -> Result<(), ApiError> {
        if let Some(w) = self.wait {
            wait_terminal(state, id, Duration::from_secs(w.min(30))).await?;
        }
        Ok(())
    }
}

/// `GET /v1/jobs/{id}`.
pub(super) async fn get_job(
    State(state): State<AppState>,
    Extension(caller): Extension<Caller>,
    Path(id): Path<String>,
    ApiQuery(q): ApiQuery<WaitQuery>,
) -> Result<Response, ApiError> {
    let mut job = owned(&state, &caller, &id, None, "job").await?;
    if let Some(w) = q.wait
        && let Some(j) = wait_terminal(&state, &id, Duration::from_secs(w.min(30))).await?
    {
        job = j;
    }
    let body = view(&state, &job).await?;
    let terminal = body["state"]
        .as_str()
        .and_then(JobState::parse)
        .is_some_and(JobState::is_terminal);
    let extra: Vec<(&'static str, String)> = if terminal {
        vec![]
    } else {
        vec![("retry-after", "1".into())]
    };
    Ok(with_headers(StatusCode::OK, body, None, &extra))
}

/// `DELETE /v1/jobs/{id}`: a finished job and its result; 409 while it runs.
pub(super) async fn delete_job(
    State(state): State<AppState>,
    Extension(caller): Extension<Caller>,
    Path(id): Path<String>,
) -> Result<Response, ApiError> {
    let job = owned(&state, &caller, &id, None, "job").await?;
    let finished = match job.kind {
        JobKind::Run => job.state.is_terminal(),
        _ => derived_state(&state.shared.store.children(&id).await?).is_terminal(),
    };
    if !finished {
        return Err(ApiError::new(
            StatusCode::CONFLICT,
            "conflict-state",
            "Job not finished",
            "cancel the job first, or wait for it to finish",
        ));
    }
    state.shared.store.delete(&id).await?;
    Ok(StatusCode::NO_CONTENT.into_response())
}

/// `POST /v1/jobs/{id}/cancel`: idempotent; 202 while a running job stops, 200 otherwise.
pub(super) async fn cancel(
    State(state): State<AppState>,
    Extension(caller): Extension<Caller>,
    Path(id): Path<String>,
) -> Result<Response, ApiError> {
    let job = owned(&state, &caller, &id, Some(JobKind::Run), "job").await?;
    cancel_ids(&state, std::slice::from_ref(&job.id)).await?;
    let job = state
        .shared
        .store
        .get(&id)
        .await?
        .ok_or_else(|| ApiError::not_found("job"))?;
    let status = if job.state == JobState::Running {
        StatusCode::ACCEPTED
    } else {
        StatusCode::OK
    };
    Ok(with_headers(status, run_view(&job), None, &[]))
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

/// Query of `GET /v1/jobs/{id}/result`.
#[derive(Debug, Deserialize)]
pub(super) struct FormatQuery {
    format: Option<String>,
}

impl FormatQuery {
    /// The `format` parameter.
    pub(super) fn format_str(&self) -> Option<&str> {
        self.format.as_deref()
    }
}

/// 409 for a run without a result: Retry-After while it can still finish.
pub(super) fn not_ready(job: &JobRecord) -> ApiError {
    if job.state.is_terminal() {
        ApiError::new(
            StatusCode::CONFLICT,
            "no-result",
            "No result",
            format!("the job ended {} without a result", job.state.as_str()),
        )
    } else {
        ApiError::new(
            StatusCode::CONFLICT,
            "result-not-ready",
            "Result not ready",
            format!("the job is {}", job.state.as_str()),
        )
        .retry_after(1)
    }
}

/// Whether `If-None-Match` names the entity tag `tag` (quoted), or `*`.
pub(super) fn if_none_match(headers: &HeaderMap, tag: &str) -> bool {
    headers
        .get(header::IF_NONE_MATCH)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| {
            v.split(',')
                .any(|t| t.trim() == "*" || t.trim().trim_start_matches("W/") == tag)
        })
}

/// A representation of immutable data with the strong ETag `"tag"`: 200 with
/// `content_type`, or 304 on a matching If-None-Match; cached for a year either way.
pub(super) fn immutable_as(
    headers: &HeaderMap,
    tag: &str,
    content_type: &'static str,
    body: impl Into<Body>,
) -> Response {
    let tag = format!("\"{tag}\"");
    let matches = if_none_match(headers, &tag);
    let mut res = if matches {
        StatusCode::NOT_MODIFIED.into_response()
    } else {
        (StatusCode::OK, body.into()).into_response()
    };
    let h = res.headers_mut();
    if let Ok(v) = HeaderValue::from_str(&tag) {
        h.insert(header::ETAG, v);
    }
    h.insert(
        header::CACHE_CONTROL,
        HeaderValue::from_static("private, max-age=31536000, immutable"),
    );
    if !matches {
        h.insert(header::CONTENT_TYPE, HeaderValue::from_static(content_type));
    }
    res
}

/// The entity tag of a result in `format` (without quotes).
fn format_tag(etag: &str, format: Format) -> String {
    let suffix = if format == Format::Json {
        "json"
    } else {
        "parquet"
    };
    format!("{etag}-{suffix}")
}

/// Whether the client's `If-None-Match` already names the result in `format` (a 304).
pub(super) fn is_fresh(headers: &HeaderMap, etag: &str, format: Format) -> bool {
    if_none_match(headers, &format!("\"{}\"", format_tag(etag, format)))
}

/// A result in `format` ([`immutable_as`], varying by Accept; Parquet as an attachment);
/// `body` is called only when the client does not have it already.
pub(super) fn immutable(
    headers: &HeaderMap,
    etag: &str,
    format: Format,
    body: impl FnOnce() -> Result<Body, ApiError>,
    filename: &str,
) -> Result<Response, ApiError> {
    let ct = if format == Format::Json {
        "application/json"
    } else {
        PARQUET_MEDIA_TYPE
    };
    let tag = format_tag(etag, format);
    // A client that has it gets 304 without a render.
    let body = if is_fresh(headers, etag, format) {
        Body::empty()
    } else {
        body()?
    };
    let mut res = immutable_as(headers, &tag, ct, body);
    let not_modified = res.status() == StatusCode::NOT_MODIFIED;
    let h = res.headers_mut();
    h.insert(header::VARY, HeaderValue::from_static("Accept"));
    if !not_modified
        && format == Format::Parquet
        && let Ok(v) = HeaderValue::from_str(&attachment(&format!("{filename}.parquet")))
    {
        h.insert(header::CONTENT_DISPOSITION, v);
    }
    Ok(res)
}

/// `attachment` with `filename` as RFC 6266 has it: an ASCII fallback in a quoted string
/// (anything but letters, digits and `._-` replaced by `_`, so no quote, backslash,
/// semicolon or control character can end it early), and the exact name in
/// `filename*=UTF-8''…`, percent-encoded (RFC 8187).
pub(super) fn attachment(filename: &str) -> String {
    let safe = |c: char| c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-');
    let fallback: String = filename
        .chars()
        .map(|c| if safe(c) { c } else { '_' })
        .collect();
    let mut encoded = String::new();
    for b in filename.bytes() {
        if safe(char::from(b)) {
            encoded.push(char::from(b));
        } else {
            encoded.push_str(&format!("%{b:02X}"));
        }
    }
    format!("attachment; filename=\"{fallback}\"; filename*=UTF-8''{encoded}")
}

/// `GET /v1/jobs/{id}/result`.
pub(super) async fn result(
    State(state): State<AppState>,
    Extension(caller): Extension<Caller>,
    Path(id): Path<String>,
    ApiQuery(q): ApiQuery<FormatQuery>,
    headers: HeaderMap,
) -> Result<Response, ApiError> {
    let format = negotiate(q.format_str(), &headers)?;
    let job = owned(&state, &caller, &id, Some(JobKind::Run), "job").await?;
    if job.state != JobState::Succeeded {
        return Err(not_ready(&job));
    }
    let (parquet, etag) = state
        .shared
        .store
        .result(&id)
        .await?
        .ok_or_else(|| not_ready(&job))?;
    // A JSON render takes a slot, unless the client already has it (a 304 renders nothing).
    let slot = if format == Format::Json && !is_fresh(&headers, &etag, format) {
        Some(state.render_slot().await?)
    } else {
        None
    };
    immutable(
        &headers,
        &etag,
        format,
        move || {
            Ok(match (format, slot) {
                (Format::Json, Some(slot)) => super::render::streamed(slot, move |w| {
                    write_run_json(bytes::Bytes::from(parquet), &mut &mut *w)
                }),
                _ => Body::from(parquet),
            })
        },
        &job.name,
    )
}

/// Query of `GET /v1/jobs`.
#[derive(Debug, Deserialize)]
pub(super) struct ListParams {
    state: Option<String>,
    kind: Option<String>,
    page_size: Option<i64>,
    page_token: Option<String>,
}

fn encode_token(created_at: i64, id: &str, filter: &str) -> String {
    format!("{created_at}.{id}.{filter}")
        .bytes()
        .map(|b| format!("{b:02x}"))
        .collect()
}

fn decode_token(token: &str) -> Option<(i64, String, String)> {
    let bytes: Option<Vec<u8>> = (0..token.len())
        .step_by(2)
        .map(|i| {
            token
                .get(i..i + 2)
                .and_then(|h| u8::from_str_radix(h, 16).ok())
        })
        .collect();
    let text = String::from_utf8(bytes?).ok()?;
    let mut parts = text.splitn(3, '.');
    Some((
        parts.next()?.parse().ok()?,
        parts.next()?.to_string(),
        parts.next()?.to_string(),
    ))
}

/// `GET /v1/jobs`: newest first; `state`, `kind` filters; cursor pages (AIP-158).
pub(super) async fn list(
    State(state): State<AppState>,
    Extension(caller): Extension<Caller>,
    ApiQuery(p): ApiQuery<ListParams>,
) -> Result<Response, ApiError> {
    let job_state = match p.state.as_deref() {
        None => None,
        Some(s) => Some(JobState::parse(s).ok_or_else(|| {
            ApiError::bad_request(format!(
                "state={s}: expected queued, running, succeeded, failed or cancelled"
            ))
        })?),
    };
    let kind = match p.kind.as_deref() {
        None => None,
        Some(k @ ("run" | "comparison" | "batch")) => Some(JobKind::parse(k)),
        Some(k) => {
            return Err(ApiError::bad_request(format!(
                "kind={k}: expected run, comparison or batch"
            )));
        }
    };
    // A parent's state is derived from its children, not stored: the filter is for runs.
    let kind = match (job_state, kind) {
        (Some(_), None) => Some(JobKind::Run),
        (Some(_), Some(k)) if k != JobKind::Run => {
            return Err(ApiError::bad_request(
                "state filters run jobs only; use kind=run or leave kind out",
            ));
        }
        (_, k) => k,
    };
    let size = match p.page_size {
        None => 50,
        Some(n) if n < 0 => return Err(ApiError::bad_request("page_size must be >= 0")),
        Some(0) => 50,
        Some(n) => n.min(500),
    };
    let filter = format!(
        "{}:{}",
        p.state.as_deref().unwrap_or(""),
        p.kind.as_deref().unwrap_or("")
    );
    let before = match p.page_token.as_deref().filter(|t| !t.is_empty()) {
        None => None,
        Some(t) => {
            let (at, id, f) = decode_token(t)
                .ok_or_else(|| ApiError::bad_request("page_token is not one this server issued"))?;
            if f != filter {
                return Err(ApiError::bad_request(
                    "the filters changed between pages; start again without page_token",
                ));
            }
            Some((at, id))
        }
    };
    let rows = state
        .shared
        .store
        .list(&ListQuery {
            owner: caller.0.clone(),
            state: job_state,
            kind,
            before,
            limit: size + 1,
        })
        .await?;
    let more = rows.len() as i64 > size;
    let page: Vec<&JobRecord> = rows.iter().take(size as usize).collect();
    let mut jobs = Vec::with_capacity(page.len());
    for j in &page {
        jobs.push(view(&state, j).await?);
    }
    let next = if more {
        page.last()
            .map(|j| encode_token(j.created_at, &j.id, &filter))
            .unwrap_or_default()
    } else {
        String::new()
    };
    let mut extra = Vec::new();
    if !next.is_empty() {
        extra.push((
            "link",
            format!("</v1/jobs?page_token={next}&page_size={size}>; rel=\"next\""),
        ));
    }
    Ok(with_headers(
        StatusCode::OK,
        json!({ "jobs": jobs, "next_page_token": next }),
        None,
        &extra,
    ))
}
