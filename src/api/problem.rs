//! The one error envelope of the HTTP boundary: RFC 9457 `application/problem+json` with
//! `type` (a tag URI; the kinds are [`ProblemKind`]), `title`, `status`, `detail`, `instance`
//! (the request's path), and
//! for invalid scenarios `errors: [{detail, pointer}]` (RFC 6901 pointers). Client errors
//! are not logged as server errors; a server error is logged once, here, without its
//! detail reaching the client.

use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde_json::Value;

use crate::problem::ProblemKind;
pub use crate::problem::{FieldProblem, Problem};
use crate::scenario::{ScenarioProblems, json_pointer};
use crate::store::{Fault, StoreError};

/// An HTTP error: a [`ProblemKind`] (which fixes the status and title) and what happened.
#[derive(Debug)]
pub struct ApiError {
    /// The kind: slug, status and title.
    pub kind: ProblemKind,
    /// What happened, for this request.
    pub detail: String,
    /// Validation problems.
    pub errors: Vec<FieldProblem>,
    /// Seconds for `Retry-After`.
    pub retry_after: Option<u64>,
    /// Close the connection after this answer (`Connection: close`): a body left unread.
    pub close: bool,
}

/// The problem body of a response, kept as an extension until [`finish`] adds the
/// request's `instance` (and the request id of a server error) and writes it.
#[derive(Clone, Debug)]
struct PendingProblem {
    kind: ProblemKind,
    body: Value,
}

impl ApiError {
    /// A problem without per-field errors.
    pub fn new(kind: ProblemKind, detail: impl Into<String>) -> ApiError {
        ApiError {
            kind,
            detail: detail.into(),
            errors: Vec::new(),
            retry_after: None,
            close: false,
        }
    }
    /// Its HTTP status.
    pub fn status(&self) -> StatusCode {
        StatusCode::from_u16(self.kind.status()).unwrap_or(StatusCode::INTERNAL_SERVER_ERROR)
    }
    /// 404.
    pub fn not_found(what: &str) -> ApiError {
        ApiError::new(ProblemKind::NotFound, format!("no {what} with that id"))
    }
    /// 400 for a malformed request (not the scenario).
    pub fn bad_request(detail: impl Into<String>) -> ApiError {
        ApiError::new(ProblemKind::BadRequest, detail)
    }
    /// 422 `kind` with one problem at `pointer`.
    pub fn at(kind: ProblemKind, pointer: String, detail: String) -> ApiError {
        ApiError {
            errors: vec![FieldProblem {
                pointer,
                detail: detail.clone(),
            }],
            ..ApiError::new(kind, detail)
        }
    }
    /// 422 for problems found in a scenario, each with its pointer under `prefix`; 400
    /// `invalid-json` when the document is not JSON at all.
    pub fn invalid(problems: &ScenarioProblems, prefix: &str) -> ApiError {
        if problems.syntax {
            let detail = problems.problems.first().map(|p| p.message.clone());
            return ApiError::new(ProblemKind::InvalidJson, detail.unwrap_or_default());
        }
        let errors: Vec<FieldProblem> = problems
            .problems
            .iter()
            .map(|p| FieldProblem {
                pointer: format!("{prefix}{}", json_pointer(&p.path)),
                detail: p.message.clone(),
            })
            .collect();
        let detail = if errors.len() == 1 {
            format!("1 problem: {}", problems.problems[0])
        } else {
            format!("{} problems, listed in `errors`", errors.len())
        };
        ApiError {
            errors,
            ..ApiError::new(ProblemKind::InvalidScenario, detail)
        }
    }
    /// Several request problems in one answer: the first one's kind, every one's
    /// `errors` in order.
    pub fn joined(mut all: Vec<ApiError>) -> ApiError {
        if all.len() == 1 {
            return all.remove(0);
        }
        let kind = all.first().map_or(ProblemKind::InvalidRequest, |e| e.kind);
        let errors: Vec<FieldProblem> = all.into_iter().flat_map(|e| e.errors).collect();
        ApiError {
            detail: format!("{} problems, listed in `errors`", errors.len()),
            errors,
            ..ApiError::new(kind, String::new())
        }
    }
    /// 500 for a failure of the server: the cause goes to the log, the client gets a fixed
    /// message with the request id (a server's internals are not the client's business,
    /// and may be secret).
    pub fn internal(cause: impl std::fmt::Display) -> ApiError {
        tracing::error!(cause = %cause, "internal error");
        ApiError::new(ProblemKind::Internal, INTERNAL_DETAIL)
    }
    /// The problem body without `instance` (for a problem stored with a job).
    pub fn body(&self) -> Value {
        let mut problem = self.kind.problem(self.detail.clone());
        problem.errors.clone_from(&self.errors);
        serde_json::to_value(problem).unwrap_or(Value::Null)
    }
    /// Adds `Retry-After`.
    pub fn retry_after(mut self, seconds: u64) -> ApiError {
        self.retry_after = Some(seconds);
        self
    }
}

/// The one detail a server error sends; [`finish`] appends the request id.
const INTERNAL_DETAIL: &str = "the server failed; its log has the cause under request id";

/// A store failure as the client sees it: an outage is 503 with Retry-After (the store's
/// health logs it once, not per request), a full disk 507, anything else (a corrupt row,
/// a refused value) 500 with its cause logged: retrying those would give the same answer.
impl From<StoreError> for ApiError {
    fn from(e: StoreError) -> ApiError {
        match e.fault() {
            Fault::Unavailable => ApiError::new(
                ProblemKind::StoreUnavailable,
                "the job store did not answer; try again",
            )
            .retry_after(2),
            Fault::Full => ApiError::new(
                ProblemKind::InsufficientStorage,
                "the job store is full: nothing can be written until space is freed; stored results can still be read",
            ),
            Fault::Permanent => ApiError::internal(format!("store: {e}")),
        }
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let status = self.status();
        let body = self.body();
        let mut res = (status, body.to_string()).into_response();
        res.headers_mut().insert(
            header::CONTENT_TYPE,
            HeaderValue::from_static("application/problem+json"),
        );
        res.headers_mut()
            .insert(header::CACHE_CONTROL, HeaderValue::from_static("no-store"));
        if let Some(s) = self.retry_after
            && let Ok(v) = HeaderValue::from_str(&s.to_string())
        {
            res.headers_mut().insert(header::RETRY_AFTER, v);
        }
        if self.close {
            res.headers_mut()
                .insert(header::CONNECTION, HeaderValue::from_static("close"));
        }
        res.extensions_mut().insert(PendingProblem {
            kind: self.kind,
            body,
        });
        res
    }
}

/// Completes a problem response on its way out (called by the router's outermost
/// middleware, which knows the request): `instance` is the request's path, and a server
/// error's fixed detail names the request id the log has the cause under.
pub(super) fn finish(res: &mut Response, path: &str, request_id: &str) {
    let Some(PendingProblem { kind, mut body }) = res.extensions_mut().remove() else {
        return;
    };
    body["instance"] = Value::String(path.to_string());
    if kind == ProblemKind::Internal {
        body["detail"] = Value::String(format!("{INTERNAL_DETAIL} {request_id}"));
    }
    *res.body_mut() = axum::body::Body::from(body.to_string());
    res.headers_mut().remove(header::CONTENT_LENGTH);
}
