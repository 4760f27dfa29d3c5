//! What each handler module's list of operations is built from: the [`Catalog`] they
//! share (the schemas being collected, the server's limits, the documents most operations
//! answer with) and the builders of the operations that repeat across resources (a job's
//! state, its cancel, a table as JSON and as Parquet, a figure and a report). Each
//! handler module lists its own routes with these (`jobs::operations`, …), beside the
//! handlers that serve them, and `api::operations` joins the lists. A leaf helper: it
//! imports no handler.

use axum::extract::Request;
use axum::middleware;
use axum::routing::MethodRouter;
use serde_json::{Value, json};

use super::docs::{
    Access, Operation, Schemas, drawing_response, file_param, id_param, json_response, op,
    table_response, wait_param, with_errors,
};
use super::extract::PARQUET_MEDIA_TYPE;
use super::state::{ApiConfig, AppState};
use super::views::Job;
use crate::scenario::ScenarioFile;

/// What every handler module's list is built with.
pub(super) struct Catalog<'a> {
    /// The schemas the operations refer to, collected as they are declared.
    pub(super) s: &'a mut Schemas,
    /// The server's limits (body sizes, the batch cap), which the document states.
    pub(super) config: &'a ApiConfig,
    /// A job's view: what submissions, state reads and cancels answer with.
    pub(super) job: Value,
    /// A scenario file: what a run's submission and a validation take.
    pub(super) scenario: Value,
}

impl Catalog<'_> {
    /// The catalogue of a server with `config`, its schemas going into `s`.
    pub(super) fn new<'a>(s: &'a mut Schemas, config: &'a ApiConfig) -> Catalog<'a> {
        let job = s.response::<Job>();
        let scenario = s.request::<ScenarioFile>();
        Catalog {
            s,
            config,
            job,
            scenario,
        }
    }
}

/// The errors of a submission (a run, a comparison, a batch).
pub(super) const SUBMIT_ERRORS: &[(&str, &str)] = &[
    ("400", "Malformed JSON or header"),
    ("408", "The body did not arrive within the body timeout"),
    (
        "413",
        "Body too large (a declared length is refused before the body is read)",
    ),
    ("415", "Not application/json"),
    (
        "422",
        "Invalid scenario (every problem with its JSON pointer) or reused idempotency key",
    ),
    ("503", "Queue full or draining; see Retry-After"),
];

/// The errors of reading a run's or a comparison's samples.
pub(super) const RESULT_ERRORS: &[(&str, &str)] = &[
    ("400", "Bad format parameter"),
    ("404", "No such job (or not yours)"),
    ("406", "Neither JSON nor Parquet acceptable"),
    ("409", "No result (yet): see Retry-After"),
    (
        "410",
        "A summary-only job that an earlier engine ran: its samples cannot be reproduced",
    ),
];

/// The errors of reading a batch's tables.
pub(super) const TABLE_ERRORS: &[(&str, &str)] = &[
    ("400", "Bad format parameter"),
    ("404", "No such batch (or not yours)"),
    ("406", "Not acceptable"),
];

/// An operation behind the API keys (every `/v1` route).
pub(super) fn keyed(
    method: &'static str,
    path: &'static str,
    spec: Value,
    route: MethodRouter<AppState>,
) -> Operation {
    Operation {
        method,
        path,
        access: Access::Key,
        body_limit: None,
        spec,
        route,
    }
}

/// An operation anyone may call (probes, this document).
pub(super) fn open(
    method: &'static str,
    path: &'static str,
    spec: Value,
    route: MethodRouter<AppState>,
) -> Operation {
    Operation {
        access: Access::Open,
        ..keyed(method, path, spec, route)
    }
}

/// A run's or a comparison's figure and report (immutable once it has ended):
/// `[figure path, report path, operation id's noun, what they show]`.
pub(super) fn drawing_operations(
    s: &mut Schemas,
    [plot_path, report_path, what, one]: [&'static str; 4],
    [plot, report]: [MethodRouter<AppState>; 2],
) -> [Operation; 2] {
    let errors: &[(&str, &str)] = &[
        (
            "404",
            "No such job (or not yours), no such figure, or nothing to draw in it (`no-such-figure`)",
        ),
        ("409", "No result (yet): see Retry-After"),
        ("410", "A summary-only run that an earlier engine ran"),
    ];
    let figures = file_param(
        crate::plot::FIGURES
            .iter()
            .map(|f| format!("{}.svg", f.name))
            .collect(),
        "The figure: `NAME.svg`.",
    );
    let mut answer = |description, media| {
        let r = json!({ "200": drawing_response(description, media, true), "304": { "description": "Not modified" } });
        with_errors(s, r, errors)
    };
    let plot_spec = op(
        &format!("get_{what}_plot"),
        &format!("A figure (SVG) of {one}"),
        vec![id_param(), figures],
        None,
        answer("The figure", "image/svg+xml"),
    );
    let report_spec = op(
        &format!("get_{what}_report"),
        &format!("One self-contained HTML page of {one}: scenario, outcome, metrics, figures"),
        vec![id_param()],
        None,
        answer("The page", "text/html"),
    );
    [
        keyed("get", plot_path, plot_spec, plot),
        keyed("get", report_path, report_spec, report),
    ]
}

/// The errors of reading or cancelling one job.
const STATE_ERRORS: &[(&str, &str)] = &[
    ("400", "Bad query parameter"),
    ("404", "No such job (or not yours)"),
];

/// `GET` of a job of any kind (long-polled with `?wait`): `[path, operation id, summary,
/// answer]`, with `params` after `id` and `wait`.
pub(super) fn state_operation(
    s: &mut Schemas,
    job: &Value,
    [path, id, summary, answer]: [&'static str; 4],
    params: Vec<Value>,
    route: MethodRouter<AppState>,
) -> Operation {
    let mut all = vec![id_param(), wait_param()];
    all.extend(params);
    let responses = json!({ "200": json_response(answer, job.clone()) });
    let spec = op(
        id,
        summary,
        all,
        None,
        with_errors(s, responses, STATE_ERRORS),
    );
    keyed("get", path, spec, route)
}

/// `POST …/cancel` of a job of any kind (idempotent): `[path, operation id, summary, the
/// 200's description]`; 202 while it stops.
pub(super) fn cancel_operation(
    s: &mut Schemas,
    job: &Value,
    [path, id, summary, done]: [&'static str; 4],
    route: MethodRouter<AppState>,
) -> Operation {
    let responses = json!({ "200": json_response(done, job.clone()), "202": json_response("Stopping", job.clone()) });
    let errors = with_errors(s, responses, STATE_ERRORS);
    keyed(
        "post",
        path,
        op(id, summary, vec![id_param()], None, errors),
        route,
    )
}

/// A table's two operations: columnar JSON at `paths[0]`, and the same as a Parquet file
/// at `paths[1]` (one media type per operation: generated clients read one per answer).
#[allow(clippy::too_many_arguments)]
pub(super) fn table_operations(
    s: &mut Schemas,
    paths: [&'static str; 2],
    id: &str,
    summary: &str,
    immutable: bool,
    errors: &[(&str, &str)],
    params: Vec<Value>,
    route: MethodRouter<AppState>,
) -> [Operation; 2] {
    let columnar = s.response::<crate::output::ColumnarDoc>();
    let not_modified = |mut r: Value| {
        if immutable {
            r["304"] = json!({ "description": "Not modified" });
        }
        r
    };
    let file = paths[1].rsplit('/').next().unwrap_or_default();
    let json = op(
        id,
        &format!("{summary}, as columnar JSON (the Parquet file: `{file}`)"),
        std::iter::once(id_param())
            .chain(params.iter().cloned())
            .collect(),
        None,
        with_errors(
            s,
            not_modified(
                json!({ "200": table_response(summary, "application/json", columnar, immutable) }),
            ),
            errors,
        ),
    );
    let parquet = op(
        &format!("{id}_parquet"),
        &format!("{summary}, as a Parquet file (units and provenance in its metadata)"),
        std::iter::once(id_param()).chain(params).collect(),
        None,
        with_errors(
            s,
            not_modified(
                json!({ "200": table_response(summary, PARQUET_MEDIA_TYPE, Value::Null, immutable) }),
            ),
            errors,
        ),
    );
    [
        keyed("get", paths[0], json, route.clone()),
        keyed(
            "get",
            paths[1],
            parquet,
            route.route_layer(middleware::map_request(as_parquet)),
        ),
    ]
}

/// A `.parquet` route's request, as its JSON route's handler reads one that asks for Parquet.
async fn as_parquet(mut req: Request) -> Request {
    let path = req.uri().path().to_string();
    // The other parameters stay (`summary.parquet?form=long`); a `format` is overruled.
    let mut query: Vec<&str> = req
        .uri()
        .query()
        .unwrap_or("")
        .split('&')
        .filter(|kv| !kv.is_empty() && !kv.starts_with("format="))
        .collect();
    query.push("format=parquet");
    let query = query.join("&");
    let mut parts = req.uri().clone().into_parts();
    parts.path_and_query = format!("{path}?{query}").parse().ok();
    if let Ok(uri) = axum::http::Uri::from_parts(parts) {
        *req.uri_mut() = uri;
    }
    req
}
