//! The one error envelope of the HTTP boundary: RFC 9457 `application/problem+json` with
//! `type` (a tag URI, listed in the README), `title`, `status`, `detail`, `instance`, and
//! for invalid scenarios `errors: [{detail, pointer}]` (RFC 6901 pointers). Client errors
//! are not logged as server errors; a server error is logged once, here, without its
//! detail reaching the client.

use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde_json::{Value, json};

use crate::scenario::{ScenarioProblems, json_pointer};
use crate::store::{Fault, StoreError};

/// An HTTP error.
#[derive(Debug)]
pub struct ApiError {
    /// Status.
    pub status: StatusCode,
    /// Short slug: `invalid-scenario`, `not-found`, ...
    pub kind: &'static str,
    /// Human title.
    pub title: &'static str,
    /// What happened, for this request.
    pub detail: String,
    /// Validation problems.
    pub errors: Vec<Value>,
    /// Seconds for `Retry-After`.
    pub retry_after: Option<u64>,
    /// Close the connection after this answer (`Connection: close`): a body left unread.
    pub close: bool,
}

impl ApiError {
    /// A problem without per-field errors.
    pub fn new(
        status: StatusCode,
        kind: &'static str,
        title: &'static str,
        detail: impl Into<String>,
    ) -> ApiError {
        ApiError {
            status,
            kind,
            title,
            detail: detail.into(),
            errors: Vec::new(),
            retry_after: None,
            close: false,
        }
    }
    /// 404.
    pub fn not_found(what: &str) -> ApiError {
        ApiError::new(
            StatusCode::NOT_FOUND,
            "not-found",
            "Not found",
            format!("no {what} with that id"),
        )
    }
    /// 400 for a malformed request (not the scenario).
    pub fn bad_request(detail: impl Into<String>) -> ApiError {
        ApiError::new(
            StatusCode::BAD_REQUEST,
            "bad-request",
            "Bad request",
            detail,
        )
    }
    /// 422 for problems found in a scenario, each with its pointer under `prefix`.
    pub fn invalid(problems: &ScenarioProblems, prefix: &str) -> ApiError {
        let errors: Vec<Value> = problems
            .problems
            .iter()
            .map(|p| json!({ "pointer": format!("{prefix}{}", json_pointer(&p.path)), "detail": p.message }))
            .collect();
        let detail = if errors.len() == 1 {
            format!("1 problem: {}", problems.problems[0])
        } else {
            format!("{} problems, listed in `errors`", errors.len())
        };
        ApiError {
            status: StatusCode::UNPROCESSABLE_ENTITY,
            kind: "invalid-scenario",
            title: "Invalid scenario",
            detail,
            errors,
            retry_after: None,
            close: false,
        }
    }
    /// 500 for a failure of the server: the cause goes to the log, the client gets a fixed
    /// message (a server's internals are not the client's business, and may be secret).
    pub fn internal(cause: impl std::fmt::Display) -> ApiError {
        tracing::error!(cause = %cause, "internal error");
        ApiError::new(
            StatusCode::INTERNAL_SERVER_ERROR,
            "internal",
            "Internal error",
            "the server failed; its log has the cause under this response's x-request-id",
        )
    }
    /// Adds `Retry-After`.
    pub fn retry_after(mut self, seconds: u64) -> ApiError {
        self.retry_after = Some(seconds);
        self
    }
}

/// A store failure as the client sees it: an outage is 503 with Retry-After (the store's
/// health logs it once, not per request), a full disk 507, anything else (a corrupt row,
/// a refused value) 500 with its cause logged: retrying those would give the same answer.
impl From<StoreError> for ApiError {
    fn from(e: StoreError) -> ApiError {
        match e.fault() {
            Fault::Unavailable => ApiError::new(
                StatusCode::SERVICE_UNAVAILABLE,
                "store-unavailable",
                "Storage unavailable",
                "the job store did not answer; try again",
            )
            .retry_after(2),
            Fault::Full => ApiError::new(
                StatusCode::INSUFFICIENT_STORAGE,
                "insufficient-storage",
                "Insufficient storage",
                "the job store is full: nothing can be written until space is freed; stored results can still be read",
            ),
            Fault::Permanent => ApiError::internal(format!("store: {e}")),
        }
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let mut body = json!({
            "type": format!("tag:quadsim,2026:problem/{}", self.kind),
            "title": self.title,
            "status": self.status.as_u16(),
            "detail": self.detail,
        });
        if !self.errors.is_empty() {
            body["errors"] = Value::Array(self.errors);
        }
        let mut res = (self.status, body.to_string()).into_response();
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
        res
    }
}
