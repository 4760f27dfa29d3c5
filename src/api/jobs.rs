//! `/v1/jobs`: submit one scenario, read its state, long-poll, fetch the result as JSON or
//! Parquet, cancel, delete, list. Shared helpers for the views and waits of every kind.

use std::time::Duration;

use axum::body::Body;
use axum::extract::{Extension, Path, State};
use axum::http::{HeaderMap, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::routing::{delete, get, post};
use serde::Deserialize;
use serde_json::json;

use super::caching::{FormatQuery, immutable, is_fresh};
use super::catalog::{
    Catalog, RESULT_ERRORS, SUBMIT_ERRORS, cancel_operation, keyed, state_operation,
    table_operations,
};
use super::docs::{
    Operation, accepted, id_param, json_body, json_response, op, submission_headers, with_errors,
};
use super::extract::{ApiQuery, Format, JsonBody, negotiate, parse_off_runtime};
use super::lookup::{cancel_ids, owned, result_of};
use super::problem::ApiError;
use super::state::{AppState, Caller};
use super::submit::{admit, idempotency, insert, run_row, submitted, with_headers};
use super::views::{JobPage, run_view, to_json, view};
use super::waiting::{MAX_WAIT_S, WaitQuery, wait_terminal};
use crate::output::write_run_json;
use crate::problem::ProblemKind;
use crate::store::{JobKind, JobRecord, JobState, ListQuery};

/// Jobs on a page of the list unless `page_size` says otherwise.
pub(super) const DEFAULT_PAGE: i64 = 50;
/// The largest page of the list (a larger `page_size` gets this many): each job on it is a
/// store read and about 1 KB of JSON.
pub(super) const MAX_PAGE: i64 = 500;

/// `POST /v1/jobs`.
pub(super) async fn submit(
    State(state): State<AppState>,
    Extension(caller): Extension<Caller>,
    headers: HeaderMap,
    JsonBody(body): JsonBody,
) -> Result<Response, ApiError> {
    let (file, _) =
        parse_off_runtime(&body, &state.config.limits).map_err(|p| ApiError::invalid(&p, ""))?;
    let row = run_row(&file, &caller.0, None, None, 0);
    let idem = idempotency(&headers, "/v1/jobs", &row.spec)?;
    admit(&state)?;
    let (id, replayed) = insert(&state, &[row], idem.as_ref()).await?;
    submitted(&state, &headers, id, replayed, JobKind::Run).await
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
        && let Some(j) = wait_terminal(&state, &id, Duration::from_secs(w.min(MAX_WAIT_S))).await?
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
        _ => state.shared.store.tally(&id).await?.state().is_terminal(),
    };
    if !finished {
        return Err(ApiError::new(
            ProblemKind::ConflictState,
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
    let (parquet, etag) = result_of(&state, &job).await?;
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
                (Format::Json, Some(slot)) => crate::api::render::streamed(slot, move |w| {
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
        Some(k) => Some(JobKind::parse(k).ok_or_else(|| {
            ApiError::bad_request(format!("kind={k}: expected run, comparison or batch"))
        })?),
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
        None | Some(0) => DEFAULT_PAGE,
        Some(n) if n < 0 => return Err(ApiError::bad_request("page_size must be >= 0")),
        Some(n) => n.min(MAX_PAGE),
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
        // The next page keeps this page's filters (the token is bound to them, so a link
        // without them would be refused). Both are checked names: nothing to escape.
        let mut query = String::new();
        for (key, value) in [("state", &p.state), ("kind", &p.kind)] {
            if let Some(v) = value {
                query.push_str(&format!("{key}={v}&"));
            }
        }
        extra.push((
            "link",
            format!("</v1/jobs?{query}page_token={next}&page_size={size}>; rel=\"next\""),
        ));
    }
    Ok(with_headers(
        StatusCode::OK,
        to_json(&JobPage {
            jobs,
            next_page_token: next,
        }),
        None,
        &extra,
    ))
}

/// The routes of single runs: submit, list, read, delete, cancel, and the result.
pub(super) fn operations(c: &mut Catalog<'_>) -> Vec<Operation> {
    let body = c.config.max_body_bytes;
    let page = c.s.response::<JobPage>();
    let mut ops = vec![
        Operation {
            body_limit: Some(body),
            ..keyed(
                "post",
                "/v1/jobs",
                op(
                    "submit_job",
                    "Submit a scenario",
                    submission_headers(),
                    Some(json_body(c.scenario.clone(), "A scenario file", body)),
                    with_errors(
                        c.s,
                        accepted(c.job.clone(), &["get_job", "get_job_result", "cancel_job"]),
                        SUBMIT_ERRORS,
                    ),
                ),
                post(submit),
            )
        },
        keyed(
            "get",
            "/v1/jobs",
            op(
                "list_jobs",
                "List jobs, newest first (Link rel=next, with the same filters, leads to the next page)",
                vec![
                    json!({ "name": "state", "in": "query", "required": false, "schema": c.s.response::<JobState>(),
                            "description": "Runs in this state (a parent's state is derived, so this lists runs)." }),
                    json!({ "name": "kind", "in": "query", "required": false, "schema": c.s.response::<JobKind>() }),
                    json!({ "name": "page_size", "in": "query", "required": false, "schema": { "type": "integer", "minimum": 0 },
                            "description": format!("Jobs per page (0 or absent: {DEFAULT_PAGE}; at most {MAX_PAGE}).") }),
                    json!({ "name": "page_token", "in": "query", "required": false, "schema": { "type": "string" },
                            "description": "The previous page's next_page_token." }),
                ],
                None,
                with_errors(
                    c.s,
                    json!({ "200": json_response("A page of jobs", page) }),
                    &[("400", "Bad filter or page token")],
                ),
            ),
            get(list),
        ),
        state_operation(
            c.s,
            &c.job,
            ["/v1/jobs/{id}", "get_job", "A job's state", "The job"],
            vec![],
            get(get_job),
        ),
        keyed(
            "delete",
            "/v1/jobs/{id}",
            op(
                "delete_job",
                "Delete a finished job and its result",
                vec![id_param()],
                None,
                with_errors(
                    c.s,
                    json!({ "204": { "description": "Deleted" } }),
                    &[
                        ("404", "No such job (or not yours)"),
                        ("409", "Not finished"),
                    ],
                ),
            ),
            delete(delete_job),
        ),
        cancel_operation(
            c.s,
            &c.job,
            [
                "/v1/jobs/{id}/cancel",
                "cancel_job",
                "Cancel (idempotent)",
                "Cancelled or already finished",
            ],
            post(cancel),
        ),
    ];
    ops.extend(table_operations(
        c.s,
        ["/v1/jobs/{id}/result", "/v1/jobs/{id}/result.parquet"],
        "get_job_result",
        "Samples and summary",
        true,
        RESULT_ERRORS,
        vec![],
        get(result),
    ));
    ops
}
