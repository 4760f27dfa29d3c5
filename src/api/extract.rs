//! What a handler reads from a request: the JSON body (type, size and time limits), the
//! query string, the representation asked for (`Accept`, `?format=`), `Prefer: wait`.

use std::time::Duration;

use axum::body::Bytes;
use axum::extract::{DefaultBodyLimit, FromRequest, Request};
use axum::http::{HeaderMap, StatusCode, header};
use quadsim_core::ResourceLimits;

use super::problem::ApiError;
use super::state::AppState;
use super::waiting::MAX_WAIT_S;

use crate::problem::ProblemKind;

/// The body limit of a route, read by [`JsonBody`].
#[derive(Clone, Copy, Debug)]
pub(super) struct BodyLimit(usize);

/// `route` with a body limit of `bytes`: a declared `Content-Length` above it is 413
/// before a byte of the body is read, and reading stops at it otherwise.
pub(super) fn limited(
    route: axum::routing::MethodRouter<AppState>,
    bytes: usize,
) -> axum::routing::MethodRouter<AppState> {
    route
        .layer::<_, std::convert::Infallible>(DefaultBodyLimit::max(bytes))
        .layer::<_, std::convert::Infallible>(axum::Extension(BodyLimit(bytes)))
}

/// A JSON request body: content type checked (415); a declared length over the route's
/// limit refused before reading (413); read whole within the limit and the body timeout
/// (408). After a 408 or 413 the connection is closed: the rest of the body is not read.
pub struct JsonBody(pub Bytes);

pub(super) fn closing(e: ApiError) -> ApiError {
    ApiError { close: true, ..e }
}

impl FromRequest<AppState> for JsonBody {
    type Rejection = ApiError;

    async fn from_request(req: Request, state: &AppState) -> Result<JsonBody, ApiError> {
        let is_json = req
            .headers()
            .get(header::CONTENT_TYPE)
            .and_then(|v| v.to_str().ok())
            .and_then(|v| v.split(';').next())
            .map(|m| {
                let m = m.trim().to_ascii_lowercase();
                m == "application/json" || (m.starts_with("application/") && m.ends_with("+json"))
            })
            .unwrap_or(false);
        if !is_json {
            return Err(ApiError::new(
                ProblemKind::UnsupportedMediaType,
                "send the body as application/json",
            ));
        }
        let too_large = |limit: usize| {
            closing(ApiError::new(
                ProblemKind::PayloadTooLarge,
                format!("the body exceeds this route's limit of {limit} bytes"),
            ))
        };
        let limit = req.extensions().get::<BodyLimit>().map(|l| l.0);
        let declared = req
            .headers()
            .get(header::CONTENT_LENGTH)
            .and_then(|v| v.to_str().ok())
            .and_then(|v| v.trim().parse::<u64>().ok());
        if let (Some(limit), Some(n)) = (limit, declared)
            && n > limit as u64
        {
            return Err(too_large(limit));
        }
        match tokio::time::timeout(state.config.body_timeout, Bytes::from_request(req, state)).await
        {
            Ok(Ok(b)) => Ok(JsonBody(b)),
            Ok(Err(rejection)) if rejection.status() == StatusCode::PAYLOAD_TOO_LARGE => {
                Err(too_large(limit.unwrap_or(0)))
            }
            Ok(Err(rejection)) => Err(ApiError::bad_request(rejection.body_text())),
            Err(_) => Err(closing(ApiError::new(
                ProblemKind::RequestTimeout,
                format!(
                    "the body did not arrive within {} s",
                    state.config.body_timeout.as_secs_f64()
                ),
            ))),
        }
    }
}

/// A query string, its rejections as problem+json 400 (axum's own are text/plain).
pub struct ApiQuery<T>(pub T);

/// Parses and validates a scenario off the async worker: a large point cloud's k-d tree
/// takes real CPU time, which must not stall other requests on this runtime thread.
pub fn parse_off_runtime(
    bytes: &[u8],
    limits: &ResourceLimits,
) -> Result<
    (crate::scenario::ScenarioFile, quadsim_core::Scenario),
    crate::scenario::ScenarioProblems,
> {
    tokio::task::block_in_place(|| crate::scenario::parse(bytes, limits))
}

/// Parses a body as JSON: a syntax error is 400 `invalid-json`.
pub fn json_value(body: &Bytes) -> Result<serde_json::Value, ApiError> {
    serde_json::from_slice(body).map_err(|e| ApiError::new(ProblemKind::InvalidJson, e.to_string()))
}

/// The representation a client asked for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    /// application/json (default).
    Json,
    /// application/vnd.apache.parquet.
    Parquet,
}

/// The registered Parquet media type.
pub const PARQUET_MEDIA_TYPE: &str = "application/vnd.apache.parquet";

/// `?format=` wins; else `Accept` with q-values (RFC 9110 §12.5.1): absent or `*/*` is
/// JSON, Parquet (or `application/octet-stream`) preferred is Parquet, nothing acceptable
/// is 406.
pub fn negotiate(format: Option<&str>, headers: &HeaderMap) -> Result<Format, ApiError> {
    match format {
        Some("json") => return Ok(Format::Json),
        Some("parquet") => return Ok(Format::Parquet),
        Some(other) => {
            return Err(ApiError::bad_request(format!(
                "format={other}: expected json or parquet"
            )));
        }
        None => {}
    }
    let Some(accept) = headers.get(header::ACCEPT).and_then(|v| v.to_str().ok()) else {
        return Ok(Format::Json);
    };
    let mut best: Option<(f32, Format)> = None;
    for part in accept.split(',') {
        let mut pieces = part.split(';');
        let media = pieces.next().unwrap_or("").trim().to_ascii_lowercase();
        let q = pieces
            .filter_map(|p| {
                p.trim()
                    .strip_prefix("q=")
                    .and_then(|q| q.parse::<f32>().ok())
            })
            .next()
            .unwrap_or(1.0);
        let format = match media.as_str() {
            "application/json" | "application/*" | "*/*" => Some(Format::Json),
            PARQUET_MEDIA_TYPE | "application/octet-stream" => Some(Format::Parquet),
            _ => None,
        };
        if let Some(f) = format
            && q > 0.0
            && best.is_none_or(|(bq, _)| q > bq)
        {
            best = Some((q, f));
        }
    }
    best.map(|(_, f)| f).ok_or_else(|| {
        ApiError::new(
            ProblemKind::NotAcceptable,
            "available as application/json or application/vnd.apache.parquet",
        )
    })
}

/// `Prefer: wait=N` (RFC 7240), capped at [`MAX_WAIT_S`].
pub fn prefer_wait(headers: &HeaderMap) -> Option<Duration> {
    let v = headers.get("prefer")?.to_str().ok()?;
    v.split(',')
        .filter_map(|p| p.trim().strip_prefix("wait="))
        .filter_map(|n| n.trim().parse::<u64>().ok())
        .map(|n| Duration::from_secs(n.min(MAX_WAIT_S)))
        .next()
}
