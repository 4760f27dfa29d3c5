//! The OpenAPI 3.1 document, from the same declarations as the router: each route of the
//! handler modules' lists (`operations` in each) is an [`Operation`] holding both its
//! handler and its description,
//! so a route cannot be served undocumented or documented unserved. Bodies' schemas are
//! derived from their Rust types (schemars, JSON Schema 2020-12, which OpenAPI 3.1 uses):
//! requests as serde reads them, responses as serde writes them. Limits come from the
//! server's own [`ApiConfig`]. The default configuration's document is committed as
//! `openapi/openapi.json`; a test fails when the two drift (`quadsim openapi >
//! openapi/openapi.json` regenerates it).

use axum::routing::MethodRouter;
use schemars::generate::{Contract, SchemaSettings};
use schemars::{JsonSchema, SchemaGenerator};
use serde_json::{Map, Value, json};

use super::problem::Problem;
use super::state::{ApiConfig, AppState};
use crate::scenario::{ControllerFile, ScenarioFile};

/// Who may call an operation.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Access {
    /// `/v1`: a bearer key when the server has keys.
    Key,
    /// `/metrics`: a key too with `--metrics-auth`.
    Metrics,
    /// Probes and this document: anyone.
    Open,
}

/// One route: what the router serves and what the document says about it.
pub(super) struct Operation {
    /// `get`, `post` or `delete` (OpenAPI's spelling).
    pub method: &'static str,
    /// The path in OpenAPI syntax (axum's too: `{id}`).
    pub path: &'static str,
    /// Who may call it.
    pub access: Access,
    /// The largest body, bytes (413 above), for operations that take one.
    pub body_limit: Option<usize>,
    /// The OpenAPI operation object, without `security` (added from `access`).
    pub spec: Value,
    /// The handler.
    pub route: MethodRouter<AppState>,
}

/// The schemas the operations refer to: requests as serde deserialises them (defaults
/// optional, unknown fields refused), responses as serde serialises them (a field that is
/// always written is required).
pub(super) struct Schemas {
    requests: SchemaGenerator,
    responses: SchemaGenerator,
    /// Request documents read by hand rather than by serde (comparisons and batches: their
    /// problems' pointers reach into the scenarios inside), so their schemas are written here.
    written: Map<String, Value>,
}

impl Schemas {
    pub(super) fn new() -> Schemas {
        let generator = |contract: Contract| {
            SchemaSettings::draft2020_12()
                .with(|s| {
                    s.definitions_path = "/components/schemas".into();
                    s.contract = contract;
                })
                .into_generator()
        };
        Schemas {
            requests: generator(Contract::Deserialize),
            responses: generator(Contract::Serialize),
            written: Map::new(),
        }
    }
    /// A `$ref` to a schema written by hand under `name`.
    pub(super) fn written(&mut self, name: &str, schema: Value) -> Value {
        self.written.insert(name.to_string(), schema);
        json!({ "$ref": format!("#/components/schemas/{name}") })
    }
    /// The schema (a `$ref` for a named type) of a request body of type `T`.
    pub(super) fn request<T: JsonSchema>(&mut self) -> Value {
        self.requests.subschema_for::<T>().to_value()
    }
    /// The schema of a response body of type `T`.
    pub(super) fn response<T: JsonSchema>(&mut self) -> Value {
        self.responses.subschema_for::<T>().to_value()
    }
    fn components(mut self) -> Map<String, Value> {
        let mut all: Map<String, Value> = self.requests.take_definitions(true);
        all.append(&mut self.written);
        for (name, schema) in self.responses.take_definitions(true) {
            // A type in both directions must read and write the same shape; the drift
            // test's document would show the two otherwise.
            debug_assert!(
                all.get(&name).is_none_or(|s| *s == schema),
                "{name} differs between request and response"
            );
            all.entry(name).or_insert(schema);
        }
        for (name, schema) in &mut all {
            crate::scenario::title_variants(name, schema);
        }
        all
    }
}

/// A response answering with JSON of `schema`.
pub(super) fn json_response(description: &str, schema: Value) -> Value {
    json!({ "description": description, "content": { "application/json": { "schema": schema } } })
}

fn problem_response(schemas: &mut Schemas, description: &str) -> Value {
    json!({ "description": description, "content": { "application/problem+json": { "schema": schemas.response::<Problem>() } } })
}

/// `responses` with a problem response for each (status, description).
pub(super) fn with_errors(
    schemas: &mut Schemas,
    mut responses: Value,
    codes: &[(&str, &str)],
) -> Value {
    for (code, text) in codes {
        responses[*code] = problem_response(schemas, text);
    }
    responses
}

/// What every `/v1` operation may also answer.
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

pub(super) fn id_param() -> Value {
    json!({ "name": "id", "in": "path", "required": true, "schema": { "type": "string" }, "description": "The job's id." })
}

pub(super) fn wait_param() -> Value {
    json!({ "name": "wait", "in": "query", "required": false, "schema": { "type": "integer", "minimum": 0 },
            "description": format!("Long-poll up to N seconds (capped at {}) until the job is finished.", super::waiting::MAX_WAIT_S) })
}

pub(super) fn file_param(names: Vec<String>, description: &str) -> Value {
    json!({ "name": "file", "in": "path", "required": true, "schema": { "type": "string", "enum": names }, "description": description })
}

/// An SVG or HTML answer (`media`); an immutable one carries its ETag.
pub(super) fn drawing_response(description: &str, media: &str, immutable: bool) -> Value {
    let mut r = json!({ "description": description, "content": { media: { "schema": { "type": "string" } } } });
    if immutable {
        r["headers"] = json!({ "ETag": { "schema": { "type": "string" } } });
    }
    r
}

/// A request body of `schema`, at most `limit` bytes.
pub(super) fn json_body(schema: Value, description: &str, limit: usize) -> Value {
    json!({ "required": true, "description": format!("{description}; at most {limit} bytes (413 above)."),
            "content": { "application/json": { "schema": schema } } })
}

/// A table or samples as `media`: columnar JSON of `schema`, or a Parquet file (one media
/// type per operation, as generated clients read one per response).
pub(super) fn table_response(
    description: &str,
    media: &str,
    schema: Value,
    immutable: bool,
) -> Value {
    let schema = if media == "application/json" {
        schema
    } else {
        json!({ "type": "string", "format": "binary", "contentMediaType": media })
    };
    let mut r = json!({ "description": description, "content": { media: { "schema": schema } } });
    if immutable {
        r["headers"] = json!({ "ETag": { "schema": { "type": "string" } } });
    }
    r
}

/// The answers to a submission: 202 with the new job, or 200 once it finished within
/// `Prefer: wait`; both link to the operations on what was created (OpenAPI links, which
/// clients and schemathesis' stateful phase follow).
pub(super) fn accepted(schema: Value, links: &[&str]) -> Value {
    let links: Map<String, Value> = links
        .iter()
        .map(|op| {
            (
                (*op).to_string(),
                json!({ "operationId": op, "parameters": { "id": "$response.body#/id" } }),
            )
        })
        .collect();
    json!({
        "202": { "description": "Accepted; poll the Location",
                 "headers": { "Location": { "schema": { "type": "string" }, "description": "The new job." } },
                 "content": { "application/json": { "schema": schema.clone() } },
                 "links": links.clone() },
        "200": { "description": "Finished within `Prefer: wait=N`",
                 "content": { "application/json": { "schema": schema } },
                 "links": links },
    })
}

/// An operation object.
pub(super) fn op(
    id: &str,
    summary: &str,
    params: Vec<Value>,
    body: Option<Value>,
    responses: Value,
) -> Value {
    let mut o = json!({ "operationId": id, "summary": summary, "responses": responses });
    if !params.is_empty() {
        o["parameters"] = Value::Array(params);
    }
    if let Some(b) = body {
        o["requestBody"] = b;
    }
    o
}

/// The headers a submission takes.
pub(super) fn submission_headers() -> Vec<Value> {
    vec![
        json!({ "name": "Idempotency-Key", "in": "header", "required": false, "schema": { "type": "string", "minLength": 1, "maxLength": 255 },
                "description": "The same key and body give the same job (kept with the job); the same key with another body is 422." }),
        json!({ "name": "Prefer", "in": "header", "required": false, "schema": { "type": "string" },
                "description": format!("`wait=N` (N <= {}): answer 200 with the finished job if it finishes within N seconds.", super::waiting::MAX_WAIT_S) }),
    ]
}

/// The security requirement of `access` on a server with `config`: a server with keys
/// needs the bearer on `/v1`; one without accepts a request with or without it.
fn security(access: Access, config: &ApiConfig) -> Value {
    let keys = config.api_keys.is_some();
    match access {
        Access::Key if keys => json!([{ "bearer": [] }]),
        Access::Key => json!([{ "bearer": [] }, {}]),
        Access::Metrics if keys && config.metrics_auth => json!([{ "bearer": [] }]),
        Access::Metrics | Access::Open => json!([]),
    }
}

/// The document of `operations` on a server with `config`.
pub(super) fn document(
    config: &ApiConfig,
    mut schemas: Schemas,
    operations: &[Operation],
) -> Value {
    let mut paths = Map::new();
    for o in operations {
        let mut spec = o.spec.clone();
        spec["security"] = security(o.access, config);
        if o.access == Access::Key {
            for (code, text) in COMMON {
                if spec["responses"].get(code).is_none() {
                    spec["responses"][code] = problem_response(&mut schemas, text);
                }
            }
        }
        let item = paths.entry(o.path.to_string()).or_insert_with(|| json!({}));
        item[o.method] = spec;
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
            "schemas": schemas.components(),
            "securitySchemes": { "bearer": { "type": "http", "scheme": "bearer", "description": "Required on /v1 when the server has API keys." } }
        }
    })
}

/// The longest label of a compared controller, in characters.
pub(super) const MAX_LABEL_CHARS: usize = 64;

/// `POST /v1/comparisons`' body.
pub(super) fn comparison_request(schemas: &mut Schemas) -> Value {
    let scenario = schemas.request::<ScenarioFile>();
    let label = json!({ "type": "string", "minLength": 1, "maxLength": MAX_LABEL_CHARS,
        "description": "The controller's name in the results (default: its type, `type#N` for a second one of a type); unique in the comparison, no control characters." });
    // A controller with its gains, and a label: each variant of the scenario's controller
    // schema with one more property (they refuse unknown ones).
    let mut controller = ControllerFile::json_schema(&mut schemas.requests).to_value();
    for variant in controller["oneOf"].as_array_mut().into_iter().flatten() {
        variant["properties"]["label"] = label.clone();
    }
    controller["description"] =
        json!("A controller with its gains (the scenario's `controller`), and a `label`.");
    let controller = schemas.written("ComparedController", controller);
    let kinds: Vec<&str> = ControllerFile::KINDS.to_vec();
    let allowed = crate::runner::COMPARED_CONTROLLERS;
    schemas.written("ComparisonRequest", json!({
        "type": "object", "required": ["scenario"], "additionalProperties": false,
        "properties": {
            "scenario": scenario,
            "controllers": { "type": "array", "minItems": allowed.start(), "maxItems": allowed.end(),
                "description": "Each controller by its type alone (the scenario's gains when the scenario's controller is of that type, else the defaults), or with its gains. Default: hierarchical and geometric.",
                "items": { "anyOf": [
                    { "title": "ControllerByType", "type": "object", "required": ["type"], "additionalProperties": false, "properties": { "type": { "type": "string", "enum": kinds }, "label": label } },
                    controller
                ] } }
        }
    }))
}

/// `POST /v1/batches`' body, with this server's largest batch.
pub(super) fn batch_request(schemas: &mut Schemas, config: &ApiConfig) -> Value {
    let cap = config.max_batch_jobs;
    let scenario = schemas.request::<ScenarioFile>();
    let keep = json!({ "type": "string", "enum": ["samples", "summary"], "default": "samples",
        "description": "What each job keeps: every sample (a Parquet result), or its summary, metrics and events only (about 1 KB); a summary-only job's samples, figures and report are simulated again when asked for (same bytes), or 410 after an engine upgrade." });
    let number = json!({ "type": "number" });
    let positive = json!({ "type": "number", "exclusiveMinimum": 0 });
    let relative = json!({ "type": "string", "enum": ["scale", "offset"],
        "description": "Drawn about the base's value b: `scale` gives b × (1 + x), `offset` b + x (absent: x replaces b)." });
    let law = |name: &str, required: &[&str], props: Value| {
        let mut p = props;
        p["type"] = json!({ "const": name });
        let mut req = vec!["type"];
        req.extend_from_slice(required);
        json!({ "type": "object", "required": req, "additionalProperties": false, "properties": p })
    };
    let distribution = schemas.written("Distribution", json!({
        "description": "The law of one drawn scalar (a vector path is drawn component by component), sampled by its inverse CDF.",
        "oneOf": [
            law("uniform", &["low", "high"], json!({ "low": number, "high": number, "relative": relative })),
            law("normal", &["mean", "std"], json!({ "mean": number, "std": positive, "low": number, "high": number, "relative": relative })),
            law("lognormal", &["mu", "sigma"], json!({ "mu": number, "sigma": positive, "relative": relative })),
            law("choice", &["values"], json!({ "values": { "type": "array", "minItems": 1, "items": {} } })),
        ]
    }));
    let draws = schemas.written("Draws", json!({
        "type": "object", "required": ["count", "parameters"], "additionalProperties": false,
        "description": "Monte Carlo draws: draw i of a path depends only on (seed, i, path) (latin_hypercube also on count), so a study gives the same draws on any machine and any number of workers. Every grid cell gets the same draws.",
        "properties": {
            "count": { "type": "integer", "minimum": 1, "maximum": cap },
            "seed": { "type": "integer", "minimum": 0, "maximum": u64::MAX, "default": 0 },
            "method": { "type": "string", "enum": ["random", "latin_hypercube"], "default": "random" },
            "parameters": { "type": "object", "minProperties": 1, "additionalProperties": distribution,
                            "description": "Dotted JSON paths (`vehicle.mass_kg`, `initial.position_m.0`, `controller.kp`) to distributions; each must name a number of the base scenario (its defaults included), or any field for a `choice` (422 with the nearest names otherwise)." }
        }
    }));
    let list = schemas.written("BatchList", json!({
        "type": "object", "required": ["scenarios"], "additionalProperties": false,
        "description": "A list of scenarios, one job each.",
        "properties": {
            "name": { "type": "string" },
            "keep": keep,
            "scenarios": { "type": "array", "minItems": 1, "maxItems": cap, "items": scenario.clone() } }
    }));
    let designed = schemas.written("BatchStudy", json!({
        "type": "object", "required": ["base"], "additionalProperties": false,
        "description": "A base scenario with a grid (`sweep`), Monte Carlo draws, or both (every cell gets the same draws); one of the two at least (422 without).",
        "properties": {
            "name": { "type": "string" },
            "keep": keep,
            "base": scenario,
            "on_invalid": { "type": "string", "enum": crate::study::OnInvalid::NAMES, "default": "refuse",
                            "description": "With draws, what becomes of a drawn scenario that is invalid: the batch is refused (422, with the draw's index), the draw is queued as a failed job, or it is skipped (no job; `counts.skipped`). Every child is checked at submission; a swept cell invalid without any draw always refuses the batch." },
            "sweep": { "type": "object", "minProperties": 1, "additionalProperties": { "type": "array", "minItems": 1, "items": {} },
                       "description": format!("Dotted JSON paths (`controller.kv`, `obstacles[0].radius_m`) to lists of values, expanded as a grid (paths sorted, the last fastest); grid × draws at most {cap} jobs on this server (`--max-batch-jobs`).") },
            "draws": draws }
    }));
    schemas.written("BatchRequest", json!({ "oneOf": [list, designed] }))
}

/// The served document, rendered once when the router is built.
#[derive(Debug)]
pub struct Document(pub String);
