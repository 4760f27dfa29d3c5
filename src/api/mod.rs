//! The HTTP API (v1, JSON; errors as RFC 9457 problem+json). [`build_app`] wires every
//! route; handlers by resource live in `jobs` (single runs), `groups` (comparisons and
//! batches) and `meta` (health, metrics, scenarios, OpenAPI). Handlers never run a
//! simulation: they write to the store and wake the workers.

mod docs;
mod groups;
mod jobs;
mod meta;
mod plots;
mod problem;
mod render;

use std::collections::HashMap;
use std::sync::Arc;
use std::time::{Duration, Instant};

use axum::Router;
use axum::body::Bytes;
use axum::extract::{DefaultBodyLimit, FromRequest, MatchedPath, Request};
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::middleware::{self, Next};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use quadsim_core::ResourceLimits;

pub use docs::openapi_document;
pub use meta::EMBEDDED_SCENARIOS;
pub use problem::ApiError;

use crate::worker::Shared;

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

impl ApiConfig {
    /// Defaults for in-process tests: `serve`'s defaults (from its flags), no keys, the
    /// core's default limits, two render slots.
    pub fn defaults(workers: usize) -> ApiConfig {
        let args = crate::server::ServeArgs::embedded(std::path::Path::new("."), workers);
        ApiConfig {
            max_body_bytes: args.max_body_bytes,
            max_batch_body_bytes: args.max_batch_body_bytes,
            max_queued_jobs: args.max_queued_jobs,
            max_batch_jobs: args.max_batch_jobs,
            api_keys: None,
            limits: ResourceLimits::default(),
            workers,
            body_timeout: Duration::from_secs_f64(args.http.body_timeout_s),
            max_renders: args.http.max_renders.unwrap_or(2),
            render_wait: Duration::from_secs_f64(args.http.render_wait_s),
            metrics_auth: args.http.metrics_auth,
        }
    }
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
}

impl AppState {
    /// The state for `config`.
    pub fn new(shared: Arc<Shared>, config: ApiConfig) -> AppState {
        AppState {
            renders: Arc::new(tokio::sync::Semaphore::new(config.max_renders.max(1))),
            shared,
            config: Arc::new(config),
        }
    }

    /// A render slot, waited for at most `render_wait`; 503 `busy` with Retry-After after.
    pub async fn render_slot(&self) -> Result<tokio::sync::OwnedSemaphorePermit, ApiError> {
        let slot = Arc::clone(&self.renders).acquire_owned();
        match tokio::time::timeout(self.config.render_wait, slot).await {
            Ok(Ok(permit)) => Ok(permit),
            _ => Err(ApiError::new(
                StatusCode::SERVICE_UNAVAILABLE,
                "busy",
                "Busy rendering",
                "every render slot is taken (JSON results, figures, reports); retry shortly",
            )
            .retry_after(1)),
        }
    }
}

/// The body limit of a route, read by [`JsonBody`].
#[derive(Clone, Copy, Debug)]
struct BodyLimit(usize);

/// `route` with a body limit of `bytes`: a declared `Content-Length` above it is 413
/// before a byte of the body is read, and reading stops at it otherwise.
fn limited(
    route: axum::routing::MethodRouter<AppState>,
    bytes: usize,
) -> axum::routing::MethodRouter<AppState> {
    route
        .layer::<_, std::convert::Infallible>(DefaultBodyLimit::max(bytes))
        .layer::<_, std::convert::Infallible>(axum::Extension(BodyLimit(bytes)))
}

/// Who is asking: the owner id of the API key, or `None` when keys are off.
#[derive(Clone, Debug)]
pub struct Caller(pub Option<String>);

/// Every route, as (method, path) in OpenAPI syntax; the drift test checks the document
/// and the router against it.
pub const ROUTES: &[(&str, &str)] = &[
    ("post", "/v1/jobs"),
    ("get", "/v1/jobs"),
    ("get", "/v1/jobs/{id}"),
    ("delete", "/v1/jobs/{id}"),
    ("get", "/v1/jobs/{id}/result"),
    ("get", "/v1/jobs/{id}/plots/{file}"),
    ("get", "/v1/jobs/{id}/report"),
    ("post", "/v1/jobs/{id}/cancel"),
    ("post", "/v1/comparisons"),
    ("get", "/v1/comparisons/{id}"),
    ("get", "/v1/comparisons/{id}/result"),
    ("get", "/v1/comparisons/{id}/plots/{file}"),
    ("get", "/v1/comparisons/{id}/report"),
    ("post", "/v1/comparisons/{id}/cancel"),
    ("post", "/v1/batches"),
    ("get", "/v1/batches/{id}"),
    ("get", "/v1/batches/{id}/metrics"),
    ("get", "/v1/batches/{id}/plots/{file}"),
    ("post", "/v1/batches/{id}/cancel"),
    ("get", "/v1/scenarios"),
    ("get", "/v1/scenarios/{name}"),
    ("post", "/v1/scenarios/validate"),
    ("get", "/healthz"),
    ("get", "/readyz"),
    ("get", "/metrics"),
    ("get", "/openapi.json"),
];

/// The application router (testable without a socket).
pub fn build_app(state: AppState) -> Router {
    let body = state.config.max_body_bytes;
    let batch_body = state.config.max_batch_body_bytes;
    let v1 = Router::new()
        .route(
            "/v1/jobs",
            limited(post(jobs::submit).get(jobs::list), body),
        )
        .route("/v1/jobs/{id}", get(jobs::get_job).delete(jobs::delete_job))
        .route("/v1/jobs/{id}/result", get(jobs::result))
        .route("/v1/jobs/{id}/plots/{file}", get(plots::job_plot))
        .route("/v1/jobs/{id}/report", get(plots::job_report))
        .route("/v1/jobs/{id}/cancel", post(jobs::cancel))
        .route(
            "/v1/comparisons",
            limited(post(groups::submit_comparison), body),
        )
        .route("/v1/comparisons/{id}", get(groups::get_comparison))
        .route(
            "/v1/comparisons/{id}/result",
            get(groups::comparison_result),
        )
        .route("/v1/comparisons/{id}/cancel", post(groups::cancel_group))
        .route(
            "/v1/comparisons/{id}/plots/{file}",
            get(plots::comparison_plot),
        )
        .route("/v1/comparisons/{id}/report", get(plots::comparison_page))
        .route(
            "/v1/batches",
            limited(post(groups::submit_batch), batch_body),
        )
        .route("/v1/batches/{id}", get(groups::get_batch))
        .route("/v1/batches/{id}/metrics", get(groups::batch_metrics))
        .route("/v1/batches/{id}/plots/{file}", get(plots::batch_plot))
        .route("/v1/batches/{id}/cancel", post(groups::cancel_group))
        .route("/v1/scenarios", get(meta::list_scenarios))
        .route(
            "/v1/scenarios/validate",
            limited(post(meta::validate), body),
        )
        .route("/v1/scenarios/{name}", get(meta::get_scenario))
        .route_layer(middleware::from_fn_with_state(state.clone(), authenticate));
    Router::new()
        .merge(v1)
        .route("/healthz", get(meta::healthz))
        .route("/readyz", get(meta::readyz))
        .route(
            "/metrics",
            get(meta::metrics).route_layer(middleware::from_fn_with_state(
                state.clone(),
                authenticate_metrics,
            )),
        )
        .route("/openapi.json", get(meta::openapi))
        .fallback(|| async {
            ApiError::new(
                StatusCode::NOT_FOUND,
                "not-found",
                "Not found",
                "no such route",
            )
        })
        .method_not_allowed_fallback(|| async {
            ApiError::new(
                StatusCode::METHOD_NOT_ALLOWED,
                "method-not-allowed",
                "Method not allowed",
                "this route does not take that method",
            )
        })
        .layer(middleware::from_fn_with_state(state.clone(), observe))
        .layer(tower_http::catch_panic::CatchPanicLayer::custom(
            |_: Box<dyn std::any::Any + Send>| {
                ApiError::new(
                    StatusCode::INTERNAL_SERVER_ERROR,
                    "internal",
                    "Internal error",
                    "the server failed; this is a bug",
                )
                .into_response()
            },
        ))
        .with_state(state)
}

/// Request id, structured log line, and the HTTP metrics, by matched route.
async fn observe(
    axum::extract::State(state): axum::extract::State<AppState>,
    req: Request,
    next: Next,
) -> Response {
    let request_id = req
        .headers()
        .get("x-request-id")
        .and_then(|v| v.to_str().ok())
        .filter(|v| !v.is_empty() && v.len() <= 128)
        .map_or_else(|| uuid::Uuid::now_v7().to_string(), str::to_string);
    let route = req
        .extensions()
        .get::<MatchedPath>()
        .map_or("unmatched", |m| m.as_str())
        .to_string();
    let method = req.method().as_str().to_string();
    let started = Instant::now();
    let span = tracing::info_span!("request", %request_id);
    let mut res = tracing::Instrument::instrument(next.run(req), span).await;
    let status = res.status().as_u16();
    let elapsed = started.elapsed();
    state
        .shared
        .metrics
        .http(&method, &route, status, elapsed.as_secs_f64());
    let ms = elapsed.as_secs_f64() * 1e3;
    if matches!(route.as_str(), "/healthz" | "/readyz" | "/metrics") {
        // Probes and scrapes come every few seconds from machines: at INFO they were most
        // of the log (and a fifth of /healthz's throughput went to writing it).
        tracing::debug!(%request_id, %method, %route, status, duration_ms = ms, "request");
    } else if status >= 500 && !matches!(status, 503 | 507) {
        tracing::error!(%request_id, %method, %route, status, duration_ms = ms, "request");
    } else {
        // 503 and 507 are a state of the service (queue full, draining, store down or
        // full), logged once per change where the state is kept, not once per request.
        tracing::info!(%request_id, %method, %route, status, duration_ms = ms, "request");
    }
    let h = res.headers_mut();
    if let Ok(v) = HeaderValue::from_str(&request_id) {
        h.insert("x-request-id", v);
    }
    h.insert(
        header::X_CONTENT_TYPE_OPTIONS,
        HeaderValue::from_static("nosniff"),
    );
    res
}

/// The bearer token of `Authorization` (the scheme is case-insensitive, RFC 9110 §11.1).
fn bearer_token(headers: &HeaderMap) -> Option<&str> {
    let value = headers.get(header::AUTHORIZATION)?.to_str().ok()?.trim();
    let (scheme, token) = value.split_once([' ', '\t'])?;
    scheme
        .eq_ignore_ascii_case("bearer")
        .then(|| token.trim())
        .filter(|t| !t.is_empty())
}

/// The caller of a request: open (`Caller(None)`) without keys, else the key's owner, or
/// the 401 to answer.
fn caller_of(state: &AppState, headers: &HeaderMap) -> Result<Caller, Response> {
    let Some(keys) = &state.config.api_keys else {
        return Ok(Caller(None));
    };
    match bearer_token(headers).and_then(|t| keys.get(t)) {
        Some(owner) => Ok(Caller(Some(owner.clone()))),
        None => {
            let mut res = ApiError::new(
                StatusCode::UNAUTHORIZED,
                "unauthorized",
                "Unauthorized",
                "send `Authorization: Bearer <key>` with a valid key",
            )
            .into_response();
            res.headers_mut()
                .insert(header::WWW_AUTHENTICATE, HeaderValue::from_static("Bearer"));
            Err(res)
        }
    }
}

/// With API keys configured, every /v1 request needs `Authorization: Bearer KEY`.
async fn authenticate(
    axum::extract::State(state): axum::extract::State<AppState>,
    mut req: Request,
    next: Next,
) -> Response {
    match caller_of(&state, req.headers()) {
        Ok(caller) => {
            req.extensions_mut().insert(caller);
            next.run(req).await
        }
        Err(res) => res,
    }
}

/// `/metrics` behind the keys too, with `--metrics-auth`.
async fn authenticate_metrics(
    axum::extract::State(state): axum::extract::State<AppState>,
    req: Request,
    next: Next,
) -> Response {
    if state.config.metrics_auth
        && let Err(res) = caller_of(&state, req.headers())
    {
        return res;
    }
    next.run(req).await
}

/// A JSON request body: content type checked (415); a declared length over the route's
/// limit refused before reading (413); read whole within the limit and the body timeout
/// (408). After a 408 or 413 the connection is closed: the rest of the body is not read.
pub struct JsonBody(pub Bytes);

fn closing(e: ApiError) -> ApiError {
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
                StatusCode::UNSUPPORTED_MEDIA_TYPE,
                "unsupported-media-type",
                "Unsupported media type",
                "send the body as application/json",
            ));
        }
        let too_large = |limit: usize| {
            closing(ApiError::new(
                StatusCode::PAYLOAD_TOO_LARGE,
                "payload-too-large",
                "Payload too large",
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
                StatusCode::REQUEST_TIMEOUT,
                "request-timeout",
                "Request timeout",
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

impl<S: Send + Sync, T: serde::de::DeserializeOwned> axum::extract::FromRequestParts<S>
    for ApiQuery<T>
{
    type Rejection = ApiError;

    async fn from_request_parts(
        parts: &mut axum::http::request::Parts,
        state: &S,
    ) -> Result<ApiQuery<T>, ApiError> {
        match axum::extract::Query::<T>::from_request_parts(parts, state).await {
            Ok(axum::extract::Query(v)) => Ok(ApiQuery(v)),
            Err(e) => Err(ApiError::bad_request(e.body_text())),
        }
    }
}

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
    serde_json::from_slice(body).map_err(|e| {
        ApiError::new(
            StatusCode::BAD_REQUEST,
            "invalid-json",
            "Malformed JSON",
            e.to_string(),
        )
    })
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
            StatusCode::NOT_ACCEPTABLE,
            "not-acceptable",
            "Not acceptable",
            "available as application/json or application/vnd.apache.parquet",
        )
    })
}

/// `Prefer: wait=N` (RFC 7240), capped at 30 s.
pub fn prefer_wait(headers: &HeaderMap) -> Option<Duration> {
    let v = headers.get("prefer")?.to_str().ok()?;
    v.split(',')
        .filter_map(|p| p.trim().strip_prefix("wait="))
        .filter_map(|n| n.trim().parse::<u64>().ok())
        .map(|n| Duration::from_secs(n.min(30)))
        .next()
}
