//! The OpenAPI 3.1 document, generated from the code: the scenario schemas are derived
//! from the serde types (schemars, JSON Schema 2020-12, which OpenAPI 3.1 uses), the paths
//! follow the route table (`ROUTES`, beside the router). Committed as `openapi/openapi.json`; a test fails when the
//! two drift (`quadsim openapi > openapi/openapi.json` regenerates it).

use schemars::generate::SchemaSettings;
use serde_json::{Map, Value, json};

use crate::scenario::{ControllerFile, ScenarioFile};

fn problem_response(description: &str) -> Value {
    json!({ "description": description, "content": { "application/problem+json": { "schema": { "$ref": "#/components/schemas/Problem" } } } })
}

fn json_response(description: &str, schema: &str) -> Value {
    json!({ "description": description, "content": { "application/json": { "schema": { "$ref": format!("#/components/schemas/{schema}") } } } })
}

fn with_errors(mut responses: Value, codes: &[(&str, &str)]) -> Value {
    for (code, text) in codes {
        responses[*code] = problem_response(text);
    }
    responses
}

const COMMON: &[(&str, &str)] = &[
    (
        "401",
        "Missing or invalid API key (when keys are configured)",
    ),
    (
        "500",
        "Server failure; its log has the cause under the response's x-request-id",
    ),
    (
        "503",
        "Storage unavailable, or every render slot busy; see Retry-After",
    ),
    (
        "507",
        "The store is full: writes fail until space is freed (reads still work)",
    ),
];

fn id_param() -> Value {
    json!({ "name": "id", "in": "path", "required": true, "schema": { "type": "string" } })
}

fn format_param() -> Value {
    json!({ "name": "format", "in": "query", "required": false, "schema": { "type": "string", "enum": ["json", "parquet"] },
            "description": "Overrides Accept: `json` or `parquet`." })
}

fn file_param(names: Vec<String>, description: &str) -> Value {
    json!({ "name": "file", "in": "path", "required": true, "schema": { "type": "string", "enum": names }, "description": description })
}

fn figure_param() -> Value {
    file_param(
        crate::plot::FIGURES
            .iter()
            .map(|(n, _)| format!("{n}.svg"))
            .collect(),
        "The figure: `NAME.svg`.",
    )
}

fn drawing_response(description: &str, media: &str, immutable: bool) -> Value {
    let mut r = json!({ "description": description, "content": { media: { "schema": { "type": "string" } } } });
    if immutable {
        r["headers"] = json!({ "ETag": { "schema": { "type": "string" } } });
    }
    r
}

fn json_body(schema: &str, description: &str) -> Value {
    json!({ "required": true, "description": description, "content": { "application/json": { "schema": { "$ref": format!("#/components/schemas/{schema}") } } } })
}

fn result_response(description: &str) -> Value {
    json!({
        "description": description,
        "headers": { "ETag": { "schema": { "type": "string" } } },
        "content": {
            "application/json": { "schema": { "type": "object" } },
            "application/vnd.apache.parquet": { "schema": { "type": "string", "format": "binary" } }
        }
    })
}

fn accepted(schema: &str) -> Value {
    json!({
        "202": { "description": "Accepted; poll the Location", "headers": { "Location": { "schema": { "type": "string" } } },
                 "content": { "application/json": { "schema": { "$ref": format!("#/components/schemas/{schema}") } } } },
        "200": json_response("Finished within `Prefer: wait=N`", schema),
    })
}

fn op(id: &str, summary: &str, params: Vec<Value>, body: Option<Value>, responses: Value) -> Value {
    let mut o = json!({ "operationId": id, "summary": summary, "responses": responses });
    if !params.is_empty() {
        o["parameters"] = Value::Array(params);
    }
    if let Some(b) = body {
        o["requestBody"] = b;
    }
    o
}

fn submission_headers() -> Vec<Value> {
    vec![
        json!({ "name": "Idempotency-Key", "in": "header", "required": false, "schema": { "type": "string", "maxLength": 255 },
                "description": "The same key and body give the same job (kept with the job); the same key with another body is 422." }),
        json!({ "name": "Prefer", "in": "header", "required": false, "schema": { "type": "string" },
                "description": "`wait=N` (N <= 30): answer 200 with the finished job if it finishes within N seconds." }),
    ]
}

/// The document served at `/openapi.json`.
pub fn openapi_document() -> Value {
    let mut generator = SchemaSettings::draft2020_12()
        .with(|s| s.definitions_path = "/components/schemas".into())
        .into_generator();
    let scenario = generator.subschema_for::<ScenarioFile>();
    let controller = generator.subschema_for::<ControllerFile>();
    let mut schemas: Map<String, Value> = generator.take_definitions(true).into_iter().collect();
    schemas.insert(
        "ScenarioFile".into(),
        schemas
            .get("ScenarioFile")
            .cloned()
            .unwrap_or_else(|| scenario.to_value()),
    );
    schemas.insert("Problem".into(), json!({
        "type": "object", "required": ["type", "title", "status"],
        "properties": {
            "type": { "type": "string" }, "title": { "type": "string" }, "status": { "type": "integer" },
            "detail": { "type": "string" }, "instance": { "type": "string" },
            "errors": { "type": "array", "items": { "type": "object", "properties": { "pointer": { "type": "string" }, "detail": { "type": "string" } } } }
        }
    }));
    let state = json!({ "type": "string", "enum": ["queued", "running", "succeeded", "failed", "cancelled"] });
    schemas.insert("Job".into(), json!({
        "type": "object", "required": ["id", "kind", "state", "progress", "created_at", "links"],
        "properties": {
            "id": { "type": "string" }, "kind": { "type": "string", "enum": ["run", "comparison", "batch"] }, "state": state,
            "progress": { "type": "number", "minimum": 0, "maximum": 1 }, "attempts": { "type": "integer" },
            "created_at": { "type": "string" }, "started_at": { "type": ["string", "null"] }, "finished_at": { "type": ["string", "null"] },
            "scenario": { "type": "object" }, "outcome": { "type": "string" }, "summary": { "type": "object" }, "error": { "$ref": "#/components/schemas/Problem" },
            "counts": { "type": "object" }, "jobs": { "type": "array", "items": { "type": "object" } }, "table": { "type": "object" },
            "links": { "type": "object" }
        }
    }));
    schemas.insert("JobList".into(), json!({
        "type": "object", "required": ["jobs", "next_page_token"],
        "properties": { "jobs": { "type": "array", "items": { "$ref": "#/components/schemas/Job" } }, "next_page_token": { "type": "string" } }
    }));
    schemas.insert("ComparisonRequest".into(), json!({
        "type": "object", "required": ["scenario"], "additionalProperties": false,
        "properties": {
            "scenario": { "$ref": "#/components/schemas/ScenarioFile" },
            "controllers": { "type": "array", "minItems": 2, "maxItems": 8, "items": { "oneOf": [
                { "type": "object", "required": ["type"], "additionalProperties": false, "properties": { "type": { "type": "string", "enum": ["hierarchical", "geometric"] } } },
                controller.to_value()
            ] } }
        }
    }));
    let cap = crate::study::DEFAULT_MAX_BATCH_JOBS;
    let keep = json!({ "type": "string", "enum": ["samples", "summary"], "default": "samples",
        "description": "What each job keeps: every sample (a Parquet result), or its summary, metrics and events only (about 1 KB); a summary-only job's samples, figures and report are simulated again when asked for (same bytes), or 410 after an engine upgrade." });
    let number = json!({ "type": "number" });
    let positive = json!({ "type": "number", "exclusiveMinimum": 0 });
    let law = |name: &str, required: &[&str], props: Value| {
        let mut p = props;
        p["type"] = json!({ "const": name });
        let mut req = vec!["type"];
        req.extend_from_slice(required);
        json!({ "type": "object", "required": req, "additionalProperties": false, "properties": p })
    };
    schemas.insert("Distribution".into(), json!({
        "description": "The law of one drawn scalar (a vector path is drawn component by component), sampled by its inverse CDF.",
        "oneOf": [
            law("uniform", &["low", "high"], json!({ "low": number, "high": number })),
            law("normal", &["mean", "std"], json!({ "mean": number, "std": positive, "low": number, "high": number })),
            law("lognormal", &["mu", "sigma"], json!({ "mu": number, "sigma": positive })),
            law("choice", &["values"], json!({ "values": { "type": "array", "minItems": 1 } })),
        ]
    }));
    schemas.insert("Draws".into(), json!({
        "type": "object", "required": ["count", "parameters"], "additionalProperties": false,
        "description": "Monte Carlo draws: draw i of a path depends only on (seed, i, path) (latin_hypercube also on count), so a study gives the same draws on any machine and any number of workers. Every grid cell gets the same draws.",
        "properties": {
            "count": { "type": "integer", "minimum": 1, "maximum": cap },
            "seed": { "type": "integer", "minimum": 0, "maximum": u64::MAX, "default": 0 },
            "method": { "type": "string", "enum": ["random", "latin_hypercube"], "default": "random" },
            "parameters": { "type": "object", "minProperties": 1, "additionalProperties": { "$ref": "#/components/schemas/Distribution" },
                            "description": "Dotted JSON paths (`vehicle.mass_kg`, `initial.position_m.0`, `controller.kp`) to distributions." }
        }
    }));
    schemas.insert("BatchRequest".into(), json!({
        "oneOf": [
            { "type": "object", "required": ["scenarios"], "additionalProperties": false, "properties": {
                "name": { "type": "string" },
                "keep": keep,
                "scenarios": { "type": "array", "minItems": 1, "maxItems": cap, "items": { "$ref": "#/components/schemas/ScenarioFile" } } } },
            { "type": "object", "required": ["base"], "additionalProperties": false,
              "anyOf": [{ "required": ["sweep"] }, { "required": ["draws"] }],
              "properties": {
                "name": { "type": "string" },
                "keep": keep,
                "base": { "$ref": "#/components/schemas/ScenarioFile" },
                "sweep": { "type": "object", "minProperties": 1, "additionalProperties": { "type": "array", "minItems": 1 },
                           "description": format!("Dotted JSON paths (`controller.kv`, `obstacles[0].radius_m`) to lists of values, expanded as a grid (paths sorted, the last fastest); grid × draws at most {cap} jobs (`--max-batch-jobs`).") },
                "draws": { "$ref": "#/components/schemas/Draws" } } }
        ]
    }));
    schemas.insert("Validation".into(), json!({
        "type": "object", "required": ["valid", "errors"],
        "properties": { "valid": { "type": "boolean" }, "errors": { "type": "array", "items": { "type": "object" } },
                        "name": { "type": "string" }, "steps": { "type": "integer" }, "output_rows": { "type": "integer" } }
    }));
    schemas.insert("Health".into(), json!({ "type": "object", "required": ["status"], "properties": { "status": { "type": "string" }, "checks": { "type": "object" } } }));
    schemas.insert("ScenarioList".into(), json!({ "type": "object", "required": ["scenarios"], "properties": { "scenarios": { "type": "array", "items": { "type": "object" } } } }));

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
        ("401", "Missing or invalid API key"),
        ("503", "Queue full or draining; see Retry-After"),
    ];
    let result_errors: &[(&str, &str)] = &[
        ("400", "Bad format parameter"),
        ("404", "No such job"),
        ("406", "Neither JSON nor Parquet acceptable"),
        ("409", "No result (yet): see Retry-After"),
        (
            "410",
            "A summary-only job that an earlier engine ran: its samples cannot be reproduced",
        ),
    ];
    let mut paths = Map::new();
    let mut add = |path: &str, method: &str, operation: Value| {
        let entry = paths.entry(path.to_string()).or_insert_with(|| json!({}));
        entry[method] = operation;
    };
    let id = id_param;
    let wait = json!({ "name": "wait", "in": "query", "required": false, "schema": { "type": "integer", "minimum": 0 }, "description": "Long-poll up to N seconds (capped at 30) until the job is finished." });

    add(
        "/v1/jobs",
        "post",
        op(
            "submit_job",
            "Submit a scenario",
            submission_headers(),
            Some(json_body("ScenarioFile", "A scenario file")),
            with_errors(accepted("Job"), submit_errors),
        ),
    );
    add(
        "/v1/jobs",
        "get",
        op(
            "list_jobs",
            "List jobs, newest first",
            vec![
                json!({ "name": "state", "in": "query", "required": false, "schema": state }),
                json!({ "name": "kind", "in": "query", "required": false, "schema": { "type": "string", "enum": ["run", "comparison", "batch"] } }),
                json!({ "name": "page_size", "in": "query", "required": false, "schema": { "type": "integer", "minimum": 0 } }),
                json!({ "name": "page_token", "in": "query", "required": false, "schema": { "type": "string" } }),
            ],
            None,
            with_errors(
                json!({ "200": json_response("A page of jobs", "JobList") }),
                &[("400", "Bad filter or page token")],
            ),
        ),
    );
    add(
        "/v1/jobs/{id}",
        "get",
        op(
            "get_job",
            "A job's state",
            vec![id(), wait.clone()],
            None,
            with_errors(
                json!({ "200": json_response("The job", "Job") }),
                &[
                    ("400", "Bad query parameter"),
                    ("404", "No such job (or not yours)"),
                ],
            ),
        ),
    );
    add(
        "/v1/jobs/{id}",
        "delete",
        op(
            "delete_job",
            "Delete a finished job and its result",
            vec![id()],
            None,
            with_errors(
                json!({ "204": { "description": "Deleted" } }),
                &[("404", "No such job"), ("409", "Not finished")],
            ),
        ),
    );
    add(
        "/v1/jobs/{id}/result",
        "get",
        op(
            "get_job_result",
            "Samples and summary, JSON (columnar) or Parquet",
            vec![id(), format_param()],
            None,
            with_errors(
                json!({ "200": result_response("The result"), "304": { "description": "Not modified" } }),
                result_errors,
            ),
        ),
    );
    for (kind, what, one) in [
        ("jobs", "job", "the run"),
        (
            "comparisons",
            "comparison",
            "every controller, one line each",
        ),
    ] {
        add(
            &format!("/v1/{kind}/{{id}}/plots/{{file}}"),
            "get",
            op(
                &format!("get_{what}_plot"),
                &format!("A figure (SVG) of {one}"),
                vec![id(), figure_param()],
                None,
                with_errors(
                    json!({ "200": drawing_response("The figure", "image/svg+xml", true), "304": { "description": "Not modified" } }),
                    &[
                        ("404", "No such job (or not yours), or no such figure"),
                        ("409", "No result (yet): see Retry-After"),
                        ("410", "A summary-only run that an earlier engine ran"),
                    ],
                ),
            ),
        );
        add(
            &format!("/v1/{kind}/{{id}}/report"),
            "get",
            op(
                &format!("get_{what}_report"),
                &format!(
                    "One self-contained HTML page of {one}: scenario, outcome, metrics, figures"
                ),
                vec![id()],
                None,
                with_errors(
                    json!({ "200": drawing_response("The page", "text/html", true), "304": { "description": "Not modified" } }),
                    &[
                        ("404", "No such job (or not yours)"),
                        ("409", "No result (yet): see Retry-After"),
                        ("410", "A summary-only run that an earlier engine ran"),
                    ],
                ),
            ),
        );
    }
    add(
        "/v1/batches/{id}/plots/{file}",
        "get",
        op(
            "get_batch_plot",
            "A summary metric over the batch's jobs (SVG): lines against a swept value (one per value of `by`), a heatmap of a two-path grid, a histogram, or a scatter against a drawn value; outcomes other than success are markers that never set the scale",
            vec![
                id(),
                file_param(
                    crate::runner::COMPARED_METRICS
                        .iter()
                        .map(|(n, _)| format!("{n}.svg"))
                        .collect(),
                    "The metric: `METRIC.svg`.",
                ),
                json!({ "name": "x", "in": "query", "required": false, "schema": { "type": "string" },
                        "description": "The swept or drawn JSON path on the x axis (default: the first swept path, else the first drawn one)." }),
                json!({ "name": "by", "in": "query", "required": false, "schema": { "type": "string" },
                        "description": "A second path: one line per value (lines), or the y axis (heatmap); default: the next swept path." }),
                json!({ "name": "kind", "in": "query", "required": false, "schema": { "type": "string", "enum": ["lines", "heatmap", "histogram", "scatter"] },
                        "description": "The figure (default: lines for a grid, scatter for draws or a list)." }),
            ],
            None,
            with_errors(
                json!({ "200": drawing_response("The figure", "image/svg+xml", false) }),
                &[
                    ("400", "x or by is not a path of the batch, or a bad kind"),
                    ("404", "No such batch (or not yours), or no such metric"),
                ],
            ),
        ),
    );
    add(
        "/v1/batches/{id}/report",
        "get",
        op(
            "get_batch_report",
            "One self-contained HTML page of a batch: the aggregates per cell and the study's figures",
            vec![id()],
            None,
            with_errors(
                json!({ "200": drawing_response("The page", "text/html", false) }),
                &[("404", "No such batch (or not yours)")],
            ),
        ),
    );
    add(
        "/v1/jobs/{id}/cancel",
        "post",
        op(
            "cancel_job",
            "Cancel (idempotent)",
            vec![id()],
            None,
            with_errors(
                json!({ "200": json_response("Cancelled or already finished", "Job"), "202": json_response("Stopping", "Job") }),
                &[
                    ("400", "Bad query parameter"),
                    ("404", "No such job (or not yours)"),
                ],
            ),
        ),
    );
    add(
        "/v1/comparisons",
        "post",
        op(
            "submit_comparison",
            "One scenario under 2 to 8 controllers",
            submission_headers(),
            Some(json_body("ComparisonRequest", "Scenario and controllers")),
            with_errors(accepted("Job"), submit_errors),
        ),
    );
    add(
        "/v1/comparisons/{id}",
        "get",
        op(
            "get_comparison",
            "State and side-by-side metrics table",
            vec![id(), wait.clone()],
            None,
            with_errors(
                json!({ "200": json_response("The comparison", "Job") }),
                &[
                    ("400", "Bad query parameter"),
                    ("404", "No such job (or not yours)"),
                ],
            ),
        ),
    );
    add(
        "/v1/comparisons/{id}/result",
        "get",
        op(
            "get_comparison_result",
            "Every controller's samples with a controller column",
            vec![id(), format_param()],
            None,
            with_errors(
                json!({ "200": result_response("The results"), "304": { "description": "Not modified" } }),
                result_errors,
            ),
        ),
    );
    add(
        "/v1/comparisons/{id}/cancel",
        "post",
        op(
            "cancel_comparison",
            "Cancel every unfinished job",
            vec![id()],
            None,
            with_errors(
                json!({ "200": json_response("Finished", "Job"), "202": json_response("Stopping", "Job") }),
                &[
                    ("400", "Bad query parameter"),
                    ("404", "No such job (or not yours)"),
                ],
            ),
        ),
    );
    add(
        "/v1/batches",
        "post",
        op(
            "submit_batch",
            "A list of scenarios or a sweep grid",
            submission_headers(),
            Some(json_body("BatchRequest", "Scenarios or base and sweep")),
            with_errors(accepted("Job"), submit_errors),
        ),
    );
    add(
        "/v1/batches/{id}",
        "get",
        op(
            "get_batch",
            "Counts by state, progress, and a page of the jobs (links.next and Link rel=next lead to the next page)",
            vec![
                id(),
                wait.clone(),
                json!({ "name": "after", "in": "query", "required": false, "description": "Jobs after this position (the last job's on the previous page)", "schema": { "type": "integer" } }),
                json!({ "name": "limit", "in": "query", "required": false, "description": format!("Jobs on the page (default {})", super::views::BATCH_PAGE), "schema": { "type": "integer", "minimum": 1, "maximum": super::views::MAX_BATCH_PAGE } }),
            ],
            None,
            with_errors(
                json!({ "200": json_response("The batch", "Job") }),
                &[
                    ("400", "Bad query parameter"),
                    ("404", "No such job (or not yours)"),
                ],
            ),
        ),
    );
    add(
        "/v1/batches/{id}/metrics",
        "get",
        op(
            "get_batch_metrics",
            "One row per job: swept values and summary metrics",
            vec![id(), format_param()],
            None,
            with_errors(
                json!({ "200": result_response("The table") }),
                &[
                    ("400", "Bad format parameter"),
                    ("404", "No such batch"),
                    ("406", "Not acceptable"),
                ],
            ),
        ),
    );
    add(
        "/v1/batches/{id}/summary",
        "get",
        op(
            "get_batch_summary",
            "One row per grid cell (the whole batch without a grid): counts by state and outcome, the success rate (completed or goal_reached, over the runs that ended) with its 95 % Wilson interval, and each metric's count, mean, std, min, p5, p50, p95 and max over the successful runs; readable while the batch runs (Retry-After until it ends)",
            vec![id(), format_param()],
            None,
            with_errors(
                json!({ "200": result_response("The table") }),
                &[
                    ("400", "Bad format parameter"),
                    ("404", "No such batch"),
                    ("406", "Not acceptable"),
                ],
            ),
        ),
    );
    add(
        "/v1/batches/{id}/cancel",
        "post",
        op(
            "cancel_batch",
            "Cancel every unfinished job",
            vec![id()],
            None,
            with_errors(
                json!({ "200": json_response("Finished", "Job"), "202": json_response("Stopping", "Job") }),
                &[
                    ("400", "Bad query parameter"),
                    ("404", "No such job (or not yours)"),
                ],
            ),
        ),
    );
    add(
        "/v1/scenarios",
        "get",
        op(
            "list_scenarios",
            "The scenarios shipped in the binary",
            vec![],
            None,
            json!({ "200": json_response("Names and descriptions", "ScenarioList") }),
        ),
    );
    add(
        "/v1/scenarios/{name}",
        "get",
        op(
            "get_scenario",
            "One shipped scenario file",
            vec![
                json!({ "name": "name", "in": "path", "required": true, "schema": { "type": "string" } }),
            ],
            None,
            with_errors(
                json!({ "200": json_response("The file", "ScenarioFile") }),
                &[("404", "No such scenario")],
            ),
        ),
    );
    add(
        "/v1/scenarios/validate",
        "post",
        op(
            "validate_scenario",
            "Every problem with its JSON pointer; nothing is run",
            vec![],
            Some(json_body("ScenarioFile", "A scenario file")),
            with_errors(
                json!({ "200": json_response("The verdict", "Validation") }),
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
    );
    add(
        "/healthz",
        "get",
        op(
            "healthz",
            "Liveness (checks nothing)",
            vec![],
            None,
            json!({ "200": json_response("Alive", "Health") }),
        ),
    );
    add(
        "/readyz",
        "get",
        op(
            "readyz",
            "Readiness: store, workers, not draining",
            vec![],
            None,
            json!({ "200": json_response("Ready", "Health"), "503": json_response("Not ready", "Health") }),
        ),
    );
    add(
        "/metrics",
        "get",
        op(
            "metrics",
            "Prometheus metrics",
            vec![],
            None,
            json!({ "200": { "description": "Text exposition format", "content": { "text/plain": { "schema": { "type": "string" } } } } }),
        ),
    );
    add(
        "/openapi.json",
        "get",
        op(
            "openapi",
            "This document",
            vec![],
            None,
            json!({ "200": { "description": "OpenAPI 3.1", "content": { "application/json": { "schema": { "type": "object" } } } } }),
        ),
    );

    // Every /v1 operation may also answer 401, 500, 503 and 507.
    for (path, item) in paths.iter_mut() {
        if !path.starts_with("/v1/") {
            continue;
        }
        if let Some(ops) = item.as_object_mut() {
            for operation in ops.values_mut() {
                for (code, text) in COMMON {
                    if operation["responses"].get(*code).is_none() {
                        operation["responses"][*code] = problem_response(text);
                    }
                }
            }
        }
    }
    json!({
        "openapi": "3.1.0",
        "info": {
            "title": "quadsim",
            "version": env!("CARGO_PKG_VERSION"),
            "description": "Quadrotor simulation jobs: submit JSON scenarios, poll, fetch results as JSON or Parquet, compare controllers, sweep gains. Frame NED, SI units. Errors are RFC 9457 problem+json."
        },
        "paths": paths,
        "components": {
            "schemas": schemas,
            "securitySchemes": { "bearer": { "type": "http", "scheme": "bearer", "description": "Required on /v1 when the server has API keys." } }
        }
    })
}
