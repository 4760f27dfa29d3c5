//! Operations and catalogue: `/healthz` (alive, checks nothing), `/readyz` (store reachable,
//! workers alive, not draining), `/metrics` (Prometheus), `/openapi.json`, the scenarios
//! embedded in the binary, and validation without running.

use std::sync::atomic::Ordering;

use axum::Json;
use axum::extract::{Path, State};
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use serde_json::{Value, json};

use crate::store::Fault;

use super::catalog::{Catalog, keyed, open};
use super::docs::{Access, Operation, Schemas, json_body, json_response, op, with_errors};
use super::extract::{JsonBody, parse_off_runtime};
use super::problem::ApiError;
use super::state::AppState;
use super::views::{
    Health, ReadinessChecks, ScenarioEntry, ScenarioList, Validation, VehicleEntry, VehicleList,
    WorkerCheck,
};
use crate::scenario::{PresetFile, VehicleFile};

/// The files of `scenarios/`, compiled in (a test checks none is missing).
pub const EMBEDDED_SCENARIOS: &[(&str, &str)] = &[
    (
        "crazyflie-1-report-move-lag",
        include_str!("../../scenarios/crazyflie-1-report-move-lag.json"),
    ),
    (
        "crazyflie-2-saturation",
        include_str!("../../scenarios/crazyflie-2-saturation.json"),
    ),
    (
        "dryden-apf-seed-1",
        include_str!("../../scenarios/dryden-apf-seed-1.json"),
    ),
    (
        "dryden-apf-seed-2",
        include_str!("../../scenarios/dryden-apf-seed-2.json"),
    ),
    (
        "dryden-apf-seed-3",
        include_str!("../../scenarios/dryden-apf-seed-3.json"),
    ),
    (
        "example-actuator-limits-wind",
        include_str!("../../scenarios/example-actuator-limits-wind.json"),
    ),
    (
        "example-point-cloud-forest",
        include_str!("../../scenarios/example-point-cloud-forest.json"),
    ),
    (
        "example-random-walk-escape",
        include_str!("../../scenarios/example-random-walk-escape.json"),
    ),
    (
        "gust-1-poly7-estimator",
        include_str!("../../scenarios/gust-1-poly7-estimator.json"),
    ),
    (
        "gust-2-poly7-compensated",
        include_str!("../../scenarios/gust-2-poly7-compensated.json"),
    ),
    (
        "report-1-hierarchical-low-gains",
        include_str!("../../scenarios/report-1-hierarchical-low-gains.json"),
    ),
    (
        "report-2-hierarchical-high-gains",
        include_str!("../../scenarios/report-2-hierarchical-high-gains.json"),
    ),
    (
        "report-3-hierarchical-attitude-damping",
        include_str!("../../scenarios/report-3-hierarchical-attitude-damping.json"),
    ),
    (
        "report-4-geometric",
        include_str!("../../scenarios/report-4-geometric.json"),
    ),
    (
        "report-5-apf-hierarchical",
        include_str!("../../scenarios/report-5-apf-hierarchical.json"),
    ),
    (
        "report-6-apf-geometric",
        include_str!("../../scenarios/report-6-apf-geometric.json"),
    ),
    (
        "report-7-local-minimum",
        include_str!("../../scenarios/report-7-local-minimum.json"),
    ),
    (
        "report-8-local-minimum-escape",
        include_str!("../../scenarios/report-8-local-minimum-escape.json"),
    ),
    (
        "sampled-1-lissajous",
        include_str!("../../scenarios/sampled-1-lissajous.json"),
    ),
    (
        "waypoints-1-poly7-square",
        include_str!("../../scenarios/waypoints-1-poly7-square.json"),
    ),
    (
        "waypoints-2-apf-past-the-local-minimum",
        include_str!("../../scenarios/waypoints-2-apf-past-the-local-minimum.json"),
    ),
    (
        "waypoints-3-min-snap-square",
        include_str!("../../scenarios/waypoints-3-min-snap-square.json"),
    ),
    (
        "wrench-estimator-convergence",
        include_str!("../../scenarios/wrench-estimator-convergence.json"),
    ),
];

/// `GET /healthz`.
pub(super) async fn healthz() -> Response {
    let body = Health {
        status: "pass",
        checks: None,
    };
    (StatusCode::OK, Json(body)).into_response()
}

/// `GET /readyz`: 503 + Retry-After unless the store takes a write (a one-row update: a
/// `SELECT 1` answers on a full disk while every write fails), the workers live and the
/// server is not draining.
pub(super) async fn readyz(State(state): State<AppState>) -> Response {
    let store = match state.shared.store.probe().await {
        Ok(()) => "pass",
        Err(e) => match e.fault() {
            Fault::Full => "full",
            Fault::Unavailable => "unreachable",
            Fault::Permanent => "fail",
        },
    };
    let store_ok = store == "pass";
    let alive = state.shared.alive.load(Ordering::SeqCst);
    let workers_ok = alive >= state.config.workers;
    let draining = state.shared.is_draining();
    let ready = store_ok && workers_ok && !draining;
    let body = Health {
        status: if ready {
            "pass"
        } else if draining {
            "draining"
        } else {
            "fail"
        },
        checks: Some(ReadinessChecks {
            store,
            workers: WorkerCheck {
                status: if workers_ok { "pass" } else { "fail" },
                alive,
                configured: state.config.workers,
            },
            draining,
        }),
    };
    let mut res = (
        if ready {
            StatusCode::OK
        } else {
            StatusCode::SERVICE_UNAVAILABLE
        },
        Json(body),
    )
        .into_response();
    res.headers_mut()
        .insert(header::CACHE_CONTROL, HeaderValue::from_static("no-store"));
    if !ready {
        res.headers_mut()
            .insert(header::RETRY_AFTER, HeaderValue::from_static("5"));
    }
    res
}

/// `GET /metrics`.
pub(super) async fn metrics(State(state): State<AppState>) -> Response {
    // During a store outage the process metrics still render (that is when they are
    // wanted); the job counts, which come from the store, are left out.
    let counts = state.shared.store.counts().await.unwrap_or_default();
    let depth = state.shared.store.queue_depth().await.ok();
    let named: Vec<(&str, i64)> = counts.iter().map(|(s, n)| (s.as_str(), *n)).collect();
    let mut text =
        state
            .shared
            .metrics
            .render(&named, depth, state.shared.busy.load(Ordering::SeqCst));
    let health = state.shared.store.health();
    crate::telemetry::Metrics::render_store(&mut text, health.reachable(), health.writable());
    let mut res = (StatusCode::OK, text).into_response();
    res.headers_mut().insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static("text/plain; version=0.0.4; charset=utf-8"),
    );
    res
}

/// `GET /openapi.json`: the document of this server (its limits and its security),
/// built once with its router.
pub(super) async fn openapi(
    axum::Extension(doc): axum::Extension<std::sync::Arc<super::docs::Document>>,
) -> Response {
    let mut res = (StatusCode::OK, doc.0.clone()).into_response();
    res.headers_mut().insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static("application/json"),
    );
    res
}

/// `GET /v1/schemas/scenario.json`.
pub(super) async fn scenario_schema() -> Response {
    let mut res = (
        StatusCode::OK,
        crate::scenario::scenario_schema().to_string(),
    )
        .into_response();
    res.headers_mut().insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static("application/schema+json"),
    );
    res
}

/// `GET /v1/scenarios`.
pub(super) async fn list_scenarios() -> Response {
    let scenarios = EMBEDDED_SCENARIOS
        .iter()
        .map(|(name, text)| {
            let doc: Value = serde_json::from_str(text).unwrap_or(Value::Null);
            ScenarioEntry {
                name,
                description: doc["description"].as_str().map(str::to_string),
                links: [("self", format!("/v1/scenarios/{name}"))].into(),
            }
        })
        .collect();
    (StatusCode::OK, Json(ScenarioList { scenarios })).into_response()
}

/// `GET /v1/vehicles`: the presets with every value they set.
pub(super) async fn list_vehicles() -> Response {
    let vehicles = PresetFile::ALL
        .iter()
        .map(|&p| VehicleEntry {
            name: p.name(),
            description: p.airframe().description(),
            source: p.airframe().source(),
            vehicle: VehicleFile::of_preset(p),
        })
        .collect();
    (StatusCode::OK, Json(VehicleList { vehicles })).into_response()
}

/// `GET /v1/scenarios/{name}`: the file as shipped, ready to submit.
pub(super) async fn get_scenario(Path(name): Path<String>) -> Result<Response, ApiError> {
    let (_, text) = EMBEDDED_SCENARIOS
        .iter()
        .find(|(n, _)| *n == name)
        .ok_or_else(|| ApiError::not_found("scenario"))?;
    let mut res = (StatusCode::OK, *text).into_response();
    res.headers_mut().insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static("application/json"),
    );
    Ok(res)
}

/// `POST /v1/scenarios/validate`: 200 with the run's size when valid; 422 with every
/// problem (pointer and rule) when not, as a job submission would. Nothing is run or stored.
pub(super) async fn validate(
    State(state): State<AppState>,
    JsonBody(body): JsonBody,
) -> Result<Response, ApiError> {
    let (file, scenario) =
        parse_off_runtime(&body, &state.config.limits).map_err(|p| ApiError::invalid(&p, ""))?;
    let s = scenario.settings();
    let doc = Validation {
        valid: true,
        errors: Vec::new(),
        name: file.name,
        steps: s.steps,
        output_rows: s.output_rows(),
    };
    Ok((StatusCode::OK, Json(doc)).into_response())
}

/// The routes of the service itself: the shipped scenarios and presets, the scenario
/// schema, validation, the probes, the metrics and this document.
pub(super) fn operations(c: &mut Catalog<'_>) -> Vec<Operation> {
    let body = c.config.max_body_bytes;
    let verdict = c.s.response::<Validation>();
    let health = c.s.response::<Health>();
    vec![
        keyed(
            "get",
            "/v1/scenarios",
            op(
                "list_scenarios",
                "The scenarios shipped in the binary",
                vec![],
                None,
                json!({ "200": json_response("Names and descriptions", c.s.response::<ScenarioList>()) }),
            ),
            get(list_scenarios),
        ),
        keyed(
            "get",
            "/v1/vehicles",
            op(
                "list_vehicles",
                "The vehicle presets (`vehicle.preset`) with every value each sets and its source",
                vec![],
                None,
                json!({ "200": json_response("The presets", vehicle_list_schema(c.s)) }),
            ),
            get(list_vehicles),
        ),
        keyed(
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
                    c.s,
                    json!({ "200": json_response("The file", c.scenario.clone()) }),
                    &[("404", "No such scenario")],
                ),
            ),
            get(get_scenario),
        ),
        // Editors fetch it to check a file as it is typed: no key needed.
        open(
            "get",
            "/v1/schemas/scenario.json",
            op(
                "get_scenario_schema",
                "The JSON Schema of a scenario file, with the bounds the validator checks each value against (what other checks remain is in the 422 of a submission)",
                vec![],
                None,
                json!({ "200": { "description": "JSON Schema 2020-12", "content": { "application/schema+json": { "schema": { "type": "object" } } } } }),
            ),
            get(scenario_schema),
        ),
        Operation {
            body_limit: Some(body),
            ..keyed(
                "post",
                "/v1/scenarios/validate",
                op(
                    "validate_scenario",
                    "Every problem with its JSON pointer; nothing is run",
                    vec![],
                    Some(json_body(c.scenario.clone(), "A scenario file", body)),
                    with_errors(
                        c.s,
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
                post(validate),
            )
        },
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
            get(healthz),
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
            get(readyz),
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
                        c.s,
                        json!({ "200": { "description": "Text exposition format", "content": { "text/plain": { "schema": { "type": "string" } } } } }),
                        &[("401", "Missing or invalid API key (with --metrics-auth)")],
                    ),
                ),
                get(metrics),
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
            get(openapi),
        ),
    ]
}

/// `GET /v1/vehicles`'s body, written out: its `vehicle` is the request schema of a
/// scenario's `vehicle` (what the entry is for is being pasted into one), which a derived
/// response schema would not be (it would require every field it always writes).
fn vehicle_list_schema(s: &mut Schemas) -> Value {
    let vehicle = s.request::<VehicleFile>();
    let names: Vec<&str> = PresetFile::ALL.iter().map(|p| p.name()).collect();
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
