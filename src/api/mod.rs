//! The HTTP API (v1, JSON; errors as RFC 9457 problem+json). [`build_app`] wires every
//! route; handlers by resource live in `jobs` (single runs), `groups` (comparisons and
//! batches), `plots` (figures and reports) and `meta` (health, metrics, scenarios,
//! OpenAPI). What they share is in leaf helper modules (`state`, `extract`, `problem`,
//! `submit`, `lookup`, `views`, `waiting`, `caching`, `render`, `docs`) that import no
//! handler, so the module graph is acyclic. Handlers never run a simulation: they write
//! to the store and wake the workers.

// Handlers, one module per resource; each imports only the helpers below, never another
// handler module (tested in `tests/it/tidy.rs`).
mod groups;
mod jobs;
mod meta;
mod plots;

// Helpers: leaf modules shared by the handlers. None imports a handler module.
mod caching;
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
use axum::routing::{delete, get, post};
use serde_json::{Value, json};

pub use crate::scenario::scenario_schema;
pub use docs::Document;
pub use extract::{
    ApiQuery, Format, JsonBody, PARQUET_MEDIA_TYPE, json_value, negotiate, parse_off_runtime,
    prefer_wait,
};
pub use meta::EMBEDDED_SCENARIOS;
pub use problem::ApiError;
pub use problem::{FieldProblem, Problem};
pub use state::{ApiConfig, AppState, Caller};
pub use views::{
    BriefLinks, Health, Job, JobBrief, JobLinks, JobPage, ReadinessChecks, ScenarioEntry,
    ScenarioList, ScenarioRef, Validation, VehicleEntry, VehicleList, WorkerCheck,
};
pub use waiting::MAX_WAIT_S;

use crate::problem::ProblemKind;
use crate::scenario::ScenarioFile;
use crate::store::{JobKind, JobState};
use docs::{Access, Operation, Schemas};
use extract::limited;
use views::{BATCH_PAGE, MAX_BATCH_PAGE};

/// `GET /v1/vehicles`'s body, written out: its `vehicle` is the request schema of a
/// scenario's `vehicle` (what the entry is for is being pasted into one), which a derived
/// response schema would not be (it would require every field it always writes).
fn vehicle_list_schema(s: &mut Schemas) -> Value {
    let vehicle = s.request::<crate::scenario::VehicleFile>();
    let names: Vec<&str> = crate::scenario::PresetFile::ALL
        .iter()
        .map(|p| p.name())
        .collect();
    let text = json!({ "type": "string" });
    s.written(
        "VehicleList",
        json!({
            "type": "object",
            "description": "The vehicle presets a scenario's `vehicle.preset` names.",
            "required": ["vehicles"],
            "properties": { "vehicles": { "type": "array", "items": {
                "type": "object",
                "required": ["name", "description", "source", "vehicle"],
                "properties": {
                    "name": { "type": "string", "enum": names, "description": "The value of `vehicle.preset`." },
                    "description": text,
                    "source": { "type": "string", "description": "Where its values come from." },
                    "vehicle": vehicle
                }
            } } }
        }),
    )
}

/// Every route: its handler and its description, declared together (see `docs`). The
/// router and the OpenAPI document are both built from this list and from `config`.
fn operations(s: &mut Schemas, config: &ApiConfig) -> Vec<Operation> {
    use docs::{
        accepted, batch_request, comparison_request, drawing_response, file_param, id_param as id,
        json_body, json_response, op, submission_headers, with_errors,
    };
    let body = config.max_body_bytes;
    let batch_body = config.max_batch_body_bytes;
    let job = s.response::<Job>();
    let scenario = s.request::<ScenarioFile>();
    let page = s.response::<JobPage>();
    let verdict = s.response::<Validation>();
    let submit_errors: &[(&str, &str)] = &[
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
    let result_errors: &[(&str, &str)] = &[
        ("400", "Bad format parameter"),
        ("404", "No such job (or not yours)"),
        ("406", "Neither JSON nor Parquet acceptable"),
        ("409", "No result (yet): see Retry-After"),
        (
            "410",
            "A summary-only job that an earlier engine ran: its samples cannot be reproduced",
        ),
    ];
    let key = |method, path, spec, route| Operation {
        method,
        path,
        access: Access::Key,
        body_limit: None,
        spec,
        route,
    };
    let mut ops = vec![
        Operation {
            body_limit: Some(body),
            ..key(
                "post",
                "/v1/jobs",
                op(
                    "submit_job",
                    "Submit a scenario",
                    submission_headers(),
                    Some(json_body(scenario.clone(), "A scenario file", body)),
                    with_errors(
                        s,
                        accepted(job.clone(), &["get_job", "get_job_result", "cancel_job"]),
                        submit_errors,
                    ),
                ),
                post(jobs::submit),
            )
        },
        key(
            "get",
            "/v1/jobs",
            op(
                "list_jobs",
                "List jobs, newest first (Link rel=next, with the same filters, leads to the next page)",
                vec![
                    json!({ "name": "state", "in": "query", "required": false, "schema": s.response::<JobState>(),
                            "description": "Runs in this state (a parent's state is derived, so this lists runs)." }),
                    json!({ "name": "kind", "in": "query", "required": false, "schema": s.response::<JobKind>() }),
                    json!({ "name": "page_size", "in": "query", "required": false, "schema": { "type": "integer", "minimum": 0 },
                            "description": format!("Jobs per page (0 or absent: {}; at most {}).", jobs::DEFAULT_PAGE, jobs::MAX_PAGE) }),
                    json!({ "name": "page_token", "in": "query", "required": false, "schema": { "type": "string" },
                            "description": "The previous page's next_page_token." }),
                ],
                None,
                with_errors(
                    s,
                    json!({ "200": json_response("A page of jobs", page) }),
                    &[("400", "Bad filter or page token")],
                ),
            ),
            get(jobs::list),
        ),
        state_operation(
            s,
            &job,
            ["/v1/jobs/{id}", "get_job", "A job's state", "The job"],
            vec![],
            get(jobs::get_job),
        ),
        key(
            "delete",
            "/v1/jobs/{id}",
            op(
                "delete_job",
                "Delete a finished job and its result",
                vec![id()],
                None,
                with_errors(
                    s,
                    json!({ "204": { "description": "Deleted" } }),
                    &[
                        ("404", "No such job (or not yours)"),
                        ("409", "Not finished"),
                    ],
                ),
            ),
            delete(jobs::delete_job),
        ),
        cancel_operation(
            s,
            &job,
            [
                "/v1/jobs/{id}/cancel",
                "cancel_job",
                "Cancel (idempotent)",
                "Cancelled or already finished",
            ],
            post(jobs::cancel),
        ),
    ];
    let comparison = comparison_request(s);
    ops.extend([
        Operation {
            body_limit: Some(body),
            ..key(
                "post",
                "/v1/comparisons",
                op(
                    "submit_comparison",
                    "One scenario under several controllers",
                    submission_headers(),
                    Some(json_body(comparison, "Scenario and controllers", body)),
                    with_errors(
                        s,
                        accepted(
                            job.clone(),
                            &[
                                "get_comparison",
                                "get_comparison_result",
                                "cancel_comparison",
                            ],
                        ),
                        submit_errors,
                    ),
                ),
                post(groups::submit_comparison),
            )
        },
        state_operation(
            s,
            &job,
            [
                "/v1/comparisons/{id}",
                "get_comparison",
                "State and side-by-side metrics table",
                "The comparison",
            ],
            vec![],
            get(groups::get_comparison),
        ),
        cancel_operation(
            s,
            &job,
            [
                "/v1/comparisons/{id}/cancel",
                "cancel_comparison",
                "Cancel every unfinished job",
                "Finished",
            ],
            post(groups::cancel_group),
        ),
    ]);
    let batch = batch_request(s, config);
    let dry = s.response::<groups::BatchDryRun>();
    ops.extend([
        Operation {
            body_limit: Some(batch_body),
            ..key(
                "post",
                "/v1/batches",
                op(
                    "submit_batch",
                    "A list of scenarios, or a base with a sweep grid and Monte Carlo draws; every child is checked before any is queued (`?dry_run=true`: checked and answered, nothing queued)",
                    {
                        let mut params = submission_headers();
                        params.push(json!({ "name": "dry_run", "in": "query", "required": false, "schema": { "type": "boolean", "default": false },
                                            "description": "Check and expand the study, queue nothing: 200 with the jobs it would queue, its first children's values and its first invalid draw; 422 where the submission would be refused." }));
                        params
                    },
                    Some(json_body(batch, "Scenarios, or a base with a sweep and draws", batch_body)),
                    with_errors(
                        s,
                        {
                            let mut answers = accepted(
                                job.clone(),
                                &["get_batch", "get_batch_metrics", "get_batch_summary", "cancel_batch"],
                            );
                            answers["200"]["description"] = json!("Finished within `Prefer: wait=N`, or a dry run's answer (`?dry_run=true`)");
                            answers["200"]["content"]["application/json"]["schema"] = json!({ "anyOf": [job.clone(), dry] });
                            answers
                        },
                        submit_errors,
                    ),
                ),
                post(groups::submit_batch),
            )
        },
        state_operation(
            s,
            &job,
            [
                "/v1/batches/{id}",
                "get_batch",
                "Counts by state, progress, and a page of the jobs (links.next and Link rel=next lead to the next page)",
                "The batch",
            ],
            vec![
                json!({ "name": "after", "in": "query", "required": false, "description": "Jobs after this position (the last job's on the previous page)", "schema": { "type": "integer" } }),
                json!({ "name": "limit", "in": "query", "required": false, "description": format!("Jobs on the page (default {BATCH_PAGE})"), "schema": { "type": "integer", "minimum": 1, "maximum": MAX_BATCH_PAGE } }),
            ],
            get(groups::get_batch),
        ),
        key(
            "get",
            "/v1/batches/{id}/plots/{file}",
            op(
                "get_batch_plot",
                "A summary metric over the batch's jobs (SVG): lines against a swept value (one per value of `by`), a heatmap of a two-path grid, a histogram, a scatter against a drawn value, or a box plot per cell; histograms, scatters and boxes draw each cell of the swept paths in its own colour; outcomes other than success are markers that never set the scale",
                vec![
                    id(),
                    file_param(
                        crate::output::COMPARED_METRICS
                            .iter()
                            .map(|(n, _)| format!("{n}.svg"))
                            .collect(),
                        "The metric: `METRIC.svg`.",
                    ),
                    json!({ "name": "x", "in": "query", "required": false, "schema": { "type": "string" },
                            "description": "The swept or drawn JSON path on the x axis (default: a scatter's the first drawn path, else the first swept one; the other kinds' the first swept path, else the first drawn one)." }),
                    json!({ "name": "by", "in": "query", "required": false, "schema": { "type": "string" },
                            "description": "A second path: one line per value (lines), or the y axis (heatmap); default: the next swept path." }),
                    json!({ "name": "kind", "in": "query", "required": false, "schema": { "type": "string", "enum": ["lines", "heatmap", "histogram", "scatter", "box"] },
                            "description": "The figure (default: lines for a grid, scatter for draws or a list); a histogram, a scatter and a box plot draw each cell of the swept paths in its own colour." }),
                ],
                None,
                with_errors(
                    s,
                    json!({ "200": drawing_response("The figure", "image/svg+xml", false) }),
                    &[
                        ("400", "x or by is not a path of the batch, or a bad kind"),
                        ("404", "No such batch (or not yours), or no such metric"),
                    ],
                ),
            ),
            get(plots::batch_plot),
        ),
        key(
            "get",
            "/v1/batches/{id}/report",
            op(
                "get_batch_report",
                "One self-contained HTML page of a batch: the aggregates per cell and the study's figures",
                vec![id()],
                None,
                with_errors(
                    s,
                    json!({ "200": drawing_response("The page", "text/html", false) }),
                    &[("404", "No such batch (or not yours)")],
                ),
            ),
            get(plots::batch_report_page),
        ),
        cancel_operation(
            s,
            &job,
            ["/v1/batches/{id}/cancel", "cancel_batch", "Cancel every unfinished job", "Finished"],
            post(groups::cancel_group),
        ),
        key(
            "get",
            "/v1/scenarios",
            op(
                "list_scenarios",
                "The scenarios shipped in the binary",
                vec![],
                None,
                json!({ "200": json_response("Names and descriptions", s.response::<ScenarioList>()) }),
            ),
            get(meta::list_scenarios),
        ),
        key(
            "get",
            "/v1/vehicles",
            op(
                "list_vehicles",
                "The vehicle presets (`vehicle.preset`) with every value each sets and its source",
                vec![],
                None,
                json!({ "200": json_response("The presets", vehicle_list_schema(s)) }),
            ),
            get(meta::list_vehicles),
        ),
        key(
            "get",
            "/v1/scenarios/{name}",
            op(
                "get_scenario",
                "One shipped scenario file",
                vec![
                    json!({ "name": "name", "in": "path", "required": true, "schema": { "type": "string", "enum": EMBEDDED_SCENARIOS.iter().map(|(n, _)| *n).collect::<Vec<_>>() } }),
                ],
                None,
                with_errors(
                    s,
                    json!({ "200": json_response("The file", scenario.clone()) }),
                    &[("404", "No such scenario")],
                ),
            ),
            get(meta::get_scenario),
        ),
        Operation {
            // Editors fetch it to check a file as it is typed: no key needed.
            access: Access::Open,
            ..key(
                "get",
                "/v1/schemas/scenario.json",
                op(
                    "get_scenario_schema",
                    "The JSON Schema of a scenario file, with the bounds the validator checks each value against (what other checks remain is in the 422 of a submission)",
                    vec![],
                    None,
                    json!({ "200": { "description": "JSON Schema 2020-12", "content": { "application/schema+json": { "schema": { "type": "object" } } } } }),
                ),
                get(meta::scenario_schema),
            )
        },
        Operation {
            body_limit: Some(body),
            ..key(
                "post",
                "/v1/scenarios/validate",
                op(
                    "validate_scenario",
                    "Every problem with its JSON pointer; nothing is run",
                    vec![],
                    Some(json_body(scenario, "A scenario file", body)),
                    with_errors(
                        s,
                        json!({ "200": json_response("The verdict", verdict) }),
                        &[
                            ("400", "Malformed JSON"),
                            ("408", "The body did not arrive within the body timeout"),
                            ("413", "Body too large"),
                            ("415", "Not application/json"),
                            (
                                "422",
                                "Invalid scenario: every problem with its JSON pointer",
                            ),
                        ],
                    ),
                ),
                post(meta::validate),
            )
        },
    ]);
    ops.extend(table_operations(
        s,
        ["/v1/jobs/{id}/result", "/v1/jobs/{id}/result.parquet"],
        "get_job_result",
        "Samples and summary",
        true,
        result_errors,
        vec![],
        get(jobs::result),
    ));
    ops.extend(table_operations(
        s,
        [
            "/v1/comparisons/{id}/result",
            "/v1/comparisons/{id}/result.parquet",
        ],
        "get_comparison_result",
        "Every controller's samples with a controller column",
        true,
        result_errors,
        vec![],
        get(groups::comparison_result),
    ));
    ops.extend(table_operations(
        s,
        [
            "/v1/batches/{id}/metrics",
            "/v1/batches/{id}/metrics.parquet",
        ],
        "get_batch_metrics",
        "One row per job: swept and drawn values, outcome and summary metrics",
        false,
        &[
            ("400", "Bad format parameter"),
            ("404", "No such batch (or not yours)"),
            ("406", "Not acceptable"),
        ],
        vec![],
        get(groups::batch_metrics),
    ));
    ops.extend(table_operations(
        s,
        ["/v1/batches/{id}/summary", "/v1/batches/{id}/summary.parquet"],
        "get_batch_summary",
        "One row per grid cell (the whole batch without a grid): counts by state and outcome, the success rate (completed or goal_reached, over the runs that ended) with its 95 % Wilson interval, and each metric's count, mean, std, min, p5, p50, p95 and max over the successful runs; readable while the batch runs (Retry-After until it ends)",
        false,
        &[
                    ("400", "Bad format parameter"),
                    ("404", "No such batch (or not yours)"),
                    ("406", "Not acceptable"),
                ],
        vec![json!({ "name": "form", "in": "query", "required": false, "schema": { "type": "string", "enum": ["wide", "long"], "default": "wide" },
                     "description": "`wide`: one row per cell, a column per metric and statistic; `long`: one row per cell and statistic (`cell`, the swept values, `metric`, `stat`, `value`, `unit`)." })],
        get(groups::batch_summary),
        ));
    ops.extend(drawing_operations(
        s,
        [
            "/v1/jobs/{id}/plots/{file}",
            "/v1/jobs/{id}/report",
            "job",
            "the run",
        ],
        [get(plots::job_plot), get(plots::job_report)],
    ));
    ops.extend(drawing_operations(
        s,
        [
            "/v1/comparisons/{id}/plots/{file}",
            "/v1/comparisons/{id}/report",
            "comparison",
            "every controller, one line each",
        ],
        [get(plots::comparison_plot), get(plots::comparison_page)],
    ));
    let health = s.response::<Health>();
    let open = |method, path, spec, route| Operation {
        method,
        path,
        access: Access::Open,
        body_limit: None,
        spec,
        route,
    };
    ops.extend([
        open(
            "get",
            "/healthz",
            op(
                "healthz",
                "Liveness (checks nothing)",
                vec![],
                None,
                json!({ "200": json_response("Alive", health.clone()) }),
            ),
            get(meta::healthz),
        ),
        open(
            "get",
            "/readyz",
            op(
                "readyz",
                "Readiness: store, workers, not draining",
                vec![],
                None,
                json!({ "200": json_response("Ready", health.clone()), "503": json_response("Not ready", health) }),
            ),
            get(meta::readyz),
        ),
        Operation {
            access: Access::Metrics,
            ..open(
                "get",
                "/metrics",
                op(
                    "metrics",
                    "Prometheus metrics",
                    vec![],
                    None,
                    with_errors(
                        s,
                        json!({ "200": { "description": "Text exposition format", "content": { "text/plain": { "schema": { "type": "string" } } } } }),
                        &[("401", "Missing or invalid API key (with --metrics-auth)")],
                    ),
                ),
                get(meta::metrics),
            )
        },
        open(
            "get",
            "/openapi.json",
            op(
                "openapi",
                "This document",
                vec![],
                None,
                json!({ "200": { "description": "OpenAPI 3.1", "content": { "application/json": { "schema": { "type": "object" } } } } }),
            ),
            get(meta::openapi),
        ),
    ]);
    ops
}

/// A run's or a comparison's figure and report (immutable once it has ended):
/// `[figure path, report path, operation id's noun, what they show]`.
fn drawing_operations(
    s: &mut Schemas,
    [plot_path, report_path, what, one]: [&'static str; 4],
    [plot, report]: [axum::routing::MethodRouter<AppState>; 2],
) -> [Operation; 2] {
    use docs::{drawing_response, file_param, id_param, op, with_errors};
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
    let operation = |path, spec, route| Operation {
        method: "get",
        path,
        access: Access::Key,
        body_limit: None,
        spec,
        route,
    };
    [
        operation(plot_path, plot_spec, plot),
        operation(report_path, report_spec, report),
    ]
}

/// The errors of reading or cancelling one job.
const STATE_ERRORS: &[(&str, &str)] = &[
    ("400", "Bad query parameter"),
    ("404", "No such job (or not yours)"),
];

/// `GET` of a job of any kind (long-polled with `?wait`): `[path, operation id, summary,
/// answer]`, with `params` after `id` and `wait`.
fn state_operation(
    s: &mut Schemas,
    job: &Value,
    [path, id, summary, answer]: [&'static str; 4],
    params: Vec<Value>,
    route: axum::routing::MethodRouter<AppState>,
) -> Operation {
    use docs::{id_param, json_response, op, wait_param, with_errors};
    let mut all = vec![id_param(), wait_param()];
    all.extend(params);
    let responses = json!({ "200": json_response(answer, job.clone()) });
    Operation {
        method: "get",
        path,
        access: Access::Key,
        body_limit: None,
        spec: op(
            id,
            summary,
            all,
            None,
            with_errors(s, responses, STATE_ERRORS),
        ),
        route,
    }
}

/// `POST …/cancel` of a job of any kind (idempotent): `[path, operation id, summary, the
/// 200's description]`; 202 while it stops.
fn cancel_operation(
    s: &mut Schemas,
    job: &Value,
    [path, id, summary, done]: [&'static str; 4],
    route: axum::routing::MethodRouter<AppState>,
) -> Operation {
    use docs::{id_param, json_response, op, with_errors};
    let responses = json!({ "200": json_response(done, job.clone()), "202": json_response("Stopping", job.clone()) });
    Operation {
        method: "post",
        path,
        access: Access::Key,
        body_limit: None,
        spec: op(
            id,
            summary,
            vec![id_param()],
            None,
            with_errors(s, responses, STATE_ERRORS),
        ),
        route,
    }
}

/// A table's two operations: columnar JSON at `paths[0]`, and the same as a Parquet file
/// at `paths[1]` (one media type per operation: generated clients read one per answer).
#[allow(clippy::too_many_arguments)]
fn table_operations(
    s: &mut Schemas,
    paths: [&'static str; 2],
    id: &str,
    summary: &str,
    immutable: bool,
    errors: &[(&str, &str)],
    params: Vec<Value>,
    route: axum::routing::MethodRouter<AppState>,
) -> [Operation; 2] {
    use docs::{id_param, op, table_response, with_errors};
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
    let operation = |path, spec, route| Operation {
        method: "get",
        path,
        access: Access::Key,
        body_limit: None,
        spec,
        route,
    };
    [
        operation(paths[0], json, route.clone()),
        operation(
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
