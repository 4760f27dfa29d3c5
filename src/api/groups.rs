//! `/v1/comparisons` (one scenario under 2–8 controllers, same reference, seed and
//! obstacles) and `/v1/batches` (a list of scenarios, or a base scenario and a sweep of
//! JSON paths expanded as a grid). Both are parent jobs whose state is derived from their
//! run children.

use axum::extract::{Extension, Path, State};
use axum::http::{HeaderMap, StatusCode};
use axum::response::{IntoResponse, Response};
use serde_json::{Value, json};

use super::caching::{FormatQuery, immutable, is_fresh};
use super::extract::{ApiQuery, Format, JsonBody, PARQUET_MEDIA_TYPE, json_value, negotiate};
use super::lookup::{all_results, cancel_ids, group, owned};
use super::problem::ApiError;
use super::state::{AppState, Caller};
use super::submit::{
    admit, idempotency, insert, object, parent_row, parse_scenario, problem_at, reject_unknown,
    run_row, submitted,
};
use super::views::{derived_state, group_view, label_text, parent_view};
use super::waiting::WaitQuery;
use crate::hash::content_hash;
use crate::output::{ColumnData, Table, TableColumn, write_stacked_json, write_stacked_parquet};
use crate::runner::COMPARED_METRICS;
use crate::scenario::{ControllerFile, ScenarioFile, ScenarioProblems, json_pointer, structural};
use crate::store::{JobKind, JobRecord};

/// `POST /v1/comparisons`: `{"scenario": {...}, "controllers": [{"type": "geometric"}, ...]}`.
/// A controller given by its type alone takes the scenario's gains when the scenario's
/// controller is of that type, else the documented defaults.
pub(super) async fn submit_comparison(
    State(state): State<AppState>,
    Extension(caller): Extension<Caller>,
    headers: HeaderMap,
    JsonBody(body): JsonBody,
) -> Result<Response, ApiError> {
    let body = json_value(&body)?;
    let map = object(&body)?;
    reject_unknown(map, &["scenario", "controllers"])?;
    let scenario = map
        .get("scenario")
        .ok_or_else(|| problem_at("/scenario".into(), "missing field `scenario`".into()))?;
    let file = parse_scenario(scenario, &state, "/scenario")?;
    let default_list = json!([{ "type": "hierarchical" }, { "type": "geometric" }]);
    let list = map.get("controllers").unwrap_or(&default_list);
    let entries = list
        .as_array()
        .ok_or_else(|| problem_at("/controllers".into(), "must be an array".into()))?;
    if !(2..=8).contains(&entries.len()) {
        return Err(problem_at(
            "/controllers".into(),
            format!("give 2 to 8 controllers, not {}", entries.len()),
        ));
    }
    let mut files = Vec::new();
    let mut labels: Vec<String> = Vec::new();
    for (i, e) in entries.iter().enumerate() {
        let pointer = format!("/controllers/{i}");
        let kind = e.get("type").and_then(Value::as_str).ok_or_else(|| {
            problem_at(
                format!("{pointer}/type"),
                "missing controller `type`".into(),
            )
        })?;
        let controller = if e.as_object().is_some_and(|o| o.len() == 1) {
            file.controller_of_kind(kind).ok_or_else(|| {
                problem_at(
                    format!("{pointer}/type"),
                    format!("unknown controller `{kind}`; expected hierarchical or geometric"),
                )
            })?
        } else {
            serde_path_to_error::deserialize::<_, ControllerFile>(e.clone()).map_err(|err| {
                let p = structural(err).problems.remove(0);
                problem_at(format!("{pointer}{}", json_pointer(&p.path)), p.message)
            })?
        };
        // Only the gains differ from the validated scenario: check the controller alone.
        controller.to_core().map_err(|problems| {
            ApiError::invalid(
                &ScenarioProblems {
                    problems,
                    syntax: false,
                },
                &pointer,
            )
        })?;
        let candidate = file.with_controller(controller);
        let label = if labels.iter().any(|l| l == kind) {
            format!("{kind}#{}", i + 1)
        } else {
            kind.to_string()
        };
        labels.push(label);
        files.push(candidate);
    }
    let spec = json!({ "scenario": serde_json::from_str::<Value>(&file.canonical_json()).unwrap_or(Value::Null), "controllers": labels });
    let mut rows = vec![parent_row(
        JobKind::Comparison,
        &caller.0,
        file.name.clone(),
        &spec,
    )];
    let parent = rows[0].id.clone();
    for (i, (f, l)) in files.iter().zip(&labels).enumerate() {
        rows.push(run_row(
            f,
            &caller.0,
            Some(&parent),
            Some(json!(l).to_string()),
            i as i64,
        ));
    }
    let idem = idempotency(&headers, "/v1/comparisons", &spec.to_string())?;
    admit(&state)?;
    let (id, replayed) = insert(&state, &rows, idem.as_ref()).await?;
    submitted(&state, &headers, id, replayed, JobKind::Comparison).await
}

/// `GET /v1/comparisons/{id}`: state, the jobs, and the side-by-side table (one row per
/// metric, one column per controller, the better value named in `best`).
pub(super) async fn get_comparison(
    State(state): State<AppState>,
    Extension(caller): Extension<Caller>,
    Path(id): Path<String>,
    ApiQuery(q): ApiQuery<WaitQuery>,
) -> Result<Response, ApiError> {
    q.wait_for(&state, &id).await?;
    let (parent, children) = group(
        &state,
        &caller,
        &id,
        Some(JobKind::Comparison),
        "comparison",
    )
    .await?;
    Ok((StatusCode::OK, axum::Json(group_view(&parent, &children))).into_response())
}

/// `GET /v1/comparisons/{id}/result`: every controller's samples, long format with a
/// `controller` column (same time grid: same dt, output rate, reference and seed).
pub(super) async fn comparison_result(
    State(state): State<AppState>,
    Extension(caller): Extension<Caller>,
    Path(id): Path<String>,
    ApiQuery(q): ApiQuery<FormatQuery>,
    headers: HeaderMap,
) -> Result<Response, ApiError> {
    let format = negotiate(q.format_str(), &headers)?;
    let (parent, children) = group(
        &state,
        &caller,
        &id,
        Some(JobKind::Comparison),
        "comparison",
    )
    .await?;
    let results = all_results(&state, &children).await?;
    let etag = content_hash(
        results
            .iter()
            .map(|(_, e)| e.as_str())
            .collect::<Vec<_>>()
            .join(",")
            .as_bytes(),
    );
    let runs: Vec<(String, bytes::Bytes)> = children
        .iter()
        .map(label_text)
        .zip(results)
        .map(|(label, (parquet, _))| (label, bytes::Bytes::from(parquet)))
        .collect();
    let name = parent.name.clone();
    let slot = if is_fresh(&headers, &etag, format) {
        None
    } else {
        Some(state.render_slot().await?)
    };
    let body = move || -> Result<axum::body::Body, ApiError> {
        let Some(slot) = slot else {
            return Ok(axum::body::Body::empty());
        };
        Ok(match format {
            Format::Json => {
                crate::api::render::streamed(slot, move |w| write_stacked_json(runs, &mut &mut *w))
            }
            // Stacked in one pass of record batches; the output is what was asked for.
            Format::Parquet => {
                let _slot = slot;
                let meta = vec![
                    ("quadsim.comparison".to_string(), name),
                    ("quadsim.frame".to_string(), "NED".to_string()),
                ];
                let bytes = tokio::task::block_in_place(|| write_stacked_parquet(runs, meta))
                    .map_err(ApiError::internal)?;
                axum::body::Body::from(bytes)
            }
        })
    };
    immutable(&headers, &etag, format, body, &parent.name)
}

/// `POST /v1/{comparisons,batches}/{id}/cancel`: cancels every unfinished child.
pub(super) async fn cancel_group(
    State(state): State<AppState>,
    Extension(caller): Extension<Caller>,
    Path(id): Path<String>,
) -> Result<Response, ApiError> {
    let parent = owned(&state, &caller, &id, None, "comparison or batch").await?;
    if parent.kind == JobKind::Run {
        return Err(ApiError::not_found("comparison or batch"));
    }
    let children = state.shared.store.children(&id).await?;
    let open: Vec<String> = children
        .iter()
        .filter(|c| !c.state.is_terminal())
        .map(|c| c.id.clone())
        .collect();
    cancel_ids(&state, &open).await?;
    let children = state.shared.store.children(&id).await?;
    let status = if derived_state(&children).is_terminal() {
        StatusCode::OK
    } else {
        StatusCode::ACCEPTED
    };
    Ok((status, axum::Json(parent_view(&parent, &children))).into_response())
}

/// Sets `value` at the dotted `path` (`controller.kv`, `obstacles[0].radius_m`) of `doc`,
/// creating objects for missing keys.
fn set_path(doc: &mut Value, path: &str, value: Value) -> Result<(), String> {
    let pointer = json_pointer(path);
    if pointer.is_empty() {
        return Err("the path is empty".into());
    }
    let mut cur = doc;
    let parts: Vec<&str> = pointer[1..].split('/').collect();
    for (i, raw) in parts.iter().enumerate() {
        let key = raw.replace("~1", "/").replace("~0", "~");
        let last = i + 1 == parts.len();
        cur = match cur {
            Value::Object(m) => {
                if last {
                    m.insert(key, value);
                    return Ok(());
                }
                m.entry(key).or_insert_with(|| json!({}))
            }
            Value::Array(a) => {
                let idx: usize = key
                    .parse()
                    .map_err(|_| format!("`{key}` is not an array index"))?;
                let len = a.len();
                let slot = a
                    .get_mut(idx)
                    .ok_or_else(|| format!("index {idx} is past the end (length {len})"))?;
                if last {
                    *slot = value;
                    return Ok(());
                }
                slot
            }
            _ => {
                return Err(format!(
                    "`{key}` is inside a value that is neither an object nor an array"
                ));
            }
        };
    }
    Ok(())
}

/// `POST /v1/batches`: `{"scenarios": [...]}` or `{"base": {...}, "sweep": {"path": [values]}}`.
/// A sweep is expanded as a grid over its paths in sorted order, the last path varying
/// fastest; at most `max_batch_jobs` jobs (default 1 000) in either form.
pub(super) async fn submit_batch(
    State(state): State<AppState>,
    Extension(caller): Extension<Caller>,
    headers: HeaderMap,
    JsonBody(body): JsonBody,
) -> Result<Response, ApiError> {
    let body = json_value(&body)?;
    let map = object(&body)?;
    reject_unknown(map, &["name", "scenarios", "base", "sweep"])?;
    let given_name = match map.get("name") {
        None => None,
        Some(Value::String(n)) if n.chars().any(char::is_control) => {
            return Err(problem_at(
                "/name".into(),
                "must not contain control characters".into(),
            ));
        }
        Some(Value::String(n)) => Some(n.clone()),
        // Found by schemathesis: `"name": {}` was accepted and ignored.
        Some(_) => return Err(problem_at("/name".into(), "must be a string".into())),
    };
    let cap = state.config.max_batch_jobs;
    let mut files: Vec<(ScenarioFile, Value)> = Vec::new();
    match (map.get("scenarios"), map.get("base"), map.get("sweep")) {
        (Some(list), None, None) => {
            let list = list
                .as_array()
                .ok_or_else(|| problem_at("/scenarios".into(), "must be an array".into()))?;
            if list.is_empty() || list.len() > cap {
                return Err(problem_at(
                    "/scenarios".into(),
                    format!("give 1 to {cap} scenarios, not {}", list.len()),
                ));
            }
            for (i, s) in list.iter().enumerate() {
                files.push((
                    parse_scenario(s, &state, &format!("/scenarios/{i}"))?,
                    json!({ "index": i }),
                ));
            }
        }
        (None, Some(base), Some(sweep)) => {
            let sweep = sweep.as_object().ok_or_else(|| {
                problem_at(
                    "/sweep".into(),
                    "must be an object of path → list of values".into(),
                )
            })?;
            if sweep.is_empty() {
                return Err(problem_at("/sweep".into(), "give at least one path".into()));
            }
            let mut axes: Vec<(&String, &Vec<Value>)> = Vec::new();
            let mut total: usize = 1;
            for (path, values) in sweep {
                let values = values.as_array().filter(|v| !v.is_empty()).ok_or_else(|| {
                    problem_at(
                        format!("/sweep/{}", path.replace('~', "~0").replace('/', "~1")),
                        "must be a non-empty array of values".into(),
                    )
                })?;
                total = total.saturating_mul(values.len());
                axes.push((path, values));
            }
            if total > cap {
                return Err(problem_at(
                    "/sweep".into(),
                    format!("the grid has {total} jobs; at most {cap} are allowed"),
                ));
            }
            for k in 0..total {
                let mut doc = base.clone();
                let mut swept = serde_json::Map::new();
                let mut rest = k;
                for (path, values) in axes.iter().rev() {
                    let v = values[rest % values.len()].clone();
                    rest /= values.len();
                    set_path(&mut doc, path, v.clone()).map_err(|e| {
                        problem_at(
                            format!("/sweep/{}", path.replace('~', "~0").replace('/', "~1")),
                            format!("{path}: {e}"),
                        )
                    })?;
                    swept.insert((*path).clone(), v);
                }
                let file = parse_scenario(&doc, &state, "/base").map_err(|mut e| {
                    e.detail = format!("with {}: {}", Value::Object(swept.clone()), e.detail);
                    e
                })?;
                files.push((file, Value::Object(swept)));
            }
        }
        _ => {
            return Err(problem_at(
                String::new(),
                "give either `scenarios`, or `base` and `sweep`".into(),
            ));
        }
    }
    let name = given_name.unwrap_or_else(|| files[0].0.name.clone());
    let spec = json!({ "name": name, "jobs": files.len(), "sweep": map.get("sweep"), "request_hash": content_hash(body.to_string().as_bytes()) });
    let mut rows = vec![parent_row(JobKind::Batch, &caller.0, name, &spec)];
    let parent = rows[0].id.clone();
    for (i, (f, label)) in files.iter().enumerate() {
        rows.push(run_row(
            f,
            &caller.0,
            Some(&parent),
            Some(label.to_string()),
            i as i64,
        ));
    }
    let idem = idempotency(&headers, "/v1/batches", &body.to_string())?;
    admit(&state)?;
    let (id, replayed) = insert(&state, &rows, idem.as_ref()).await?;
    submitted(&state, &headers, id, replayed, JobKind::Batch).await
}

/// `GET /v1/batches/{id}`: counts by state and the jobs.
pub(super) async fn get_batch(
    State(state): State<AppState>,
    Extension(caller): Extension<Caller>,
    Path(id): Path<String>,
    ApiQuery(q): ApiQuery<WaitQuery>,
) -> Result<Response, ApiError> {
    q.wait_for(&state, &id).await?;
    let (parent, children) = group(&state, &caller, &id, Some(JobKind::Batch), "batch").await?;
    Ok((StatusCode::OK, axum::Json(group_view(&parent, &children))).into_response())
}

/// `GET /v1/batches/{id}/metrics`: one row per job, the swept values and the summary
/// metrics (null for jobs without a result yet): the table a gain study plots.
pub(super) async fn batch_metrics(
    State(state): State<AppState>,
    Extension(caller): Extension<Caller>,
    Path(id): Path<String>,
    ApiQuery(q): ApiQuery<FormatQuery>,
    headers: HeaderMap,
) -> Result<Response, ApiError> {
    let format = negotiate(q.format_str(), &headers)?;
    let (_, children) = group(&state, &caller, &id, Some(JobKind::Batch), "batch").await?;
    let labels: Vec<serde_json::Map<String, Value>> = children
        .iter()
        .map(|c| {
            c.label
                .as_deref()
                .and_then(|l| serde_json::from_str::<Value>(l).ok())
                .and_then(|v| v.as_object().cloned())
                .unwrap_or_default()
        })
        .collect();
    let mut swept_keys: Vec<String> = labels.iter().flat_map(|l| l.keys().cloned()).collect();
    swept_keys.sort();
    swept_keys.dedup();
    let text =
        |f: fn(&JobRecord) -> Option<String>| ColumnData::Text(children.iter().map(f).collect());
    let mut columns = vec![
        TableColumn {
            name: "job_id".into(),
            unit: None,
            data: text(|c| Some(c.id.clone())),
        },
        TableColumn {
            name: "state".into(),
            unit: None,
            data: text(|c| Some(c.state.as_str().to_string())),
        },
        TableColumn {
            name: "outcome".into(),
            unit: None,
            data: text(|c| c.outcome.clone()),
        },
    ];
    for key in &swept_keys {
        let values: Vec<Option<&Value>> = labels.iter().map(|l| l.get(key)).collect();
        let data = if values.iter().all(|v| v.is_none_or(Value::is_number)) {
            ColumnData::Number(values.iter().map(|v| v.and_then(Value::as_f64)).collect())
        } else {
            ColumnData::Text(values.iter().map(|v| v.map(Value::to_string)).collect())
        };
        columns.push(TableColumn {
            name: key.clone(),
            unit: None,
            data,
        });
    }
    let metric =
        |name: &str, c: &JobRecord| c.summary.as_ref().and_then(|s| s["metrics"][name].as_f64());
    for (name, _) in COMPARED_METRICS {
        columns.push(TableColumn {
            name: (*name).to_string(),
            unit: unit_of_metric(name),
            data: ColumnData::Number(children.iter().map(|c| metric(name, c)).collect()),
        });
    }
    for (axis, suffix) in ["x", "y", "z"].iter().enumerate() {
        columns.push(TableColumn {
            name: format!("torque_max_{suffix}_nm"),
            unit: Some("N m".into()),
            data: ColumnData::Number(
                children
                    .iter()
                    .map(|c| {
                        c.summary
                            .as_ref()
                            .and_then(|s| s["metrics"]["torque_max_nm"][axis].as_f64())
                    })
                    .collect(),
            ),
        });
    }
    let table = Table {
        columns,
        metadata: vec![("quadsim.batch".into(), id.clone())],
    };
    let finished = derived_state(&children).is_terminal();
    let (body, ct) = match format {
        Format::Json => (
            serde_json::to_vec(&table.to_json()).unwrap_or_default(),
            "application/json",
        ),
        Format::Parquet => (
            table.to_parquet().map_err(ApiError::internal)?,
            PARQUET_MEDIA_TYPE,
        ),
    };
    let mut res = (StatusCode::OK, body).into_response();
    res.headers_mut().insert(
        axum::http::header::CONTENT_TYPE,
        axum::http::HeaderValue::from_static(ct),
    );
    res.headers_mut().insert(
        axum::http::header::CACHE_CONTROL,
        axum::http::HeaderValue::from_static("no-store"),
    );
    if !finished {
        res.headers_mut().insert(
            axum::http::header::RETRY_AFTER,
            axum::http::HeaderValue::from_static("1"),
        );
    }
    Ok(res)
}

fn unit_of_metric(name: &str) -> Option<String> {
    let u = if name.ends_with("_m_s") {
        "m/s"
    } else if name.ends_with("_m") {
        "m"
    } else if name.ends_with("_s") {
        "s"
    } else if name.ends_with("_rad") {
        "rad"
    } else if name.ends_with("_n") {
        "N"
    } else if name == "control_effort" {
        "N^2 m^2 s"
    } else {
        return None;
    };
    Some(u.to_string())
}
