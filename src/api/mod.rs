//! The HTTP API (v1, JSON; errors as RFC 9457 problem+json). [`build_app`] wires every
//! route; handlers by resource live in `jobs` (single runs), `groups` (comparisons and
//! batches), `plots` (figures and reports) and `meta` (health, metrics, scenarios,
//! OpenAPI). What they share is in leaf helper modules (`state`, `extract`, `problem`,
//! `submit`, `lookup`, `views`, `waiting`, `caching`, `render`, `docs`, `catalog`) that import no
//! handler, so the module graph is acyclic. Each handler module lists its own routes
//! (`operations`, built with `catalog`), and [`build_app`] and the OpenAPI document join
//! the lists. Handlers never run a simulation: they write to the store and wake the
//! workers.

// Handlers, one module per resource; each imports only the helpers below, never another
// handler module (tested in `tests/it/tidy.rs`).
mod groups;
mod jobs;
mod meta;
mod plots;

// Helpers: leaf modules shared by the handlers. None imports a handler module.
mod caching;
mod catalog;
mod docs;
mod extract;
mod lookup;
mod problem;
mod render;
mod state;
mod submit;
mod views;
mod waiting;

use std::sync::Arc;
use std::time::Instant;

use axum::Router;
use axum::extract::{MatchedPath, Request};
use axum::http::{HeaderMap, HeaderValue, header};
use axum::middleware::{self, Next};
use axum::response::{IntoResponse, Response};
use serde_json::Value;

pub use crate::scenario::scenario_schema;
pub use docs::Document;
pub use extract::{
    ApiQuery, Format, JsonBody, PARQUET_MEDIA_TYPE, json_value, negotiate, parse_off_runtime,
    prefer_wait,
};
pub use meta::EMBEDDED_SCENARIOS;
pub use problem::ApiError;
pub use problem::{FieldProblem, Problem};
pub use state::{ApiConfig, AppState, Caller, RenderSlot};
pub use views::{
    BriefLinks, Health, Job, JobBrief, JobLinks, JobPage, ReadinessChecks, ScenarioEntry,
    ScenarioList, ScenarioRef, Validation, VehicleEntry, VehicleList, WorkerCheck,
};
pub use waiting::MAX_WAIT_S;

use crate::problem::ProblemKind;
use docs::{Access, Operation, Schemas};
use extract::limited;

/// Every route: its handler and its description, declared together (see `docs`), each
/// handler module listing its own. The router and the OpenAPI document are both built
/// from this list and from `config`.
fn operations(s: &mut Schemas, config: &ApiConfig) -> Vec<Operation> {
    let mut c = catalog::Catalog::new(s, config);
    let lists: [fn(&mut catalog::Catalog<'_>) -> Vec<Operation>; 4] = [
        jobs::operations,
        groups::operations,
        plots::operations,
        meta::operations,
    ];
    lists.into_iter().flat_map(|list| list(&mut c)).collect()
}

/// The OpenAPI document of a server with `config`.
pub fn openapi_document(config: &ApiConfig) -> Value {
    let mut schemas = Schemas::new();
    let ops = operations(&mut schemas, config);
    docs::document(config, schemas, &ops)
}

/// The application router (testable without a socket), and its document at
/// `/openapi.json`, built from the same operations.
pub fn build_app(state: AppState) -> Router {
    let config = Arc::clone(&state.config);
    let mut schemas = Schemas::new();
    let ops = operations(&mut schemas, &config);
    let document = Arc::new(Document(docs::document(&config, schemas, &ops).to_string()));
    let mut router = Router::new();
    for o in ops {
        let mut route = o.route;
        if let Some(bytes) = o.body_limit {
            route = limited(route, bytes);
        }
        route = match o.access {
            Access::Key => {
                route.route_layer(middleware::from_fn_with_state(state.clone(), authenticate))
            }
            Access::Metrics => route.route_layer(middleware::from_fn_with_state(
                state.clone(),
                authenticate_metrics,
            )),
            Access::Open => route,
        };
        router = router.route(o.path, route);
    }
    router
        .layer(axum::Extension(document))
        .fallback(|| async { ApiError::new(ProblemKind::NotFound, "no such route") })
        .method_not_allowed_fallback(|| async {
            ApiError::new(
                ProblemKind::MethodNotAllowed,
                "this route does not take that method",
            )
        })
        // Inside `observe`, so a panic's 500 is logged, counted and given its request id.
        .layer(tower_http::catch_panic::CatchPanicLayer::custom(
            |_: Box<dyn std::any::Any + Send>| {
                ApiError::internal("a handler panicked (its message is in the panic log)")
                    .into_response()
            },
        ))
        .layer(middleware::from_fn_with_state(state.clone(), observe))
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
    let path = req.uri().path().to_string();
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
    problem::finish(&mut res, &path, &request_id);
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
                ProblemKind::Unauthorized,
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
