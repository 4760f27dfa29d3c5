//! `/v1/comparisons` (one scenario under 2–8 controllers, same reference, seed and
//! obstacles) and `/v1/batches` (a list of scenarios, or a base scenario and a sweep of
//! JSON paths expanded as a grid). Both are parent jobs whose state is derived from their
//! run children.

use axum::extract::{Extension, Path, State};
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use serde::Deserialize;
use serde_json::{Value, json};

use super::caching::{FormatQuery, attachment, immutable, is_fresh};
use super::catalog::{
    Catalog, RESULT_ERRORS, SUBMIT_ERRORS, TABLE_ERRORS, cancel_operation, keyed, state_operation,
    table_operations,
};
use super::docs::{
    Operation, accepted, batch_request, comparison_request, json_body, op, submission_headers,
    with_errors,
};
use super::extract::{ApiQuery, Format, JsonBody, PARQUET_MEDIA_TYPE, json_value, negotiate};
use super::lookup::{
    all_results, cancel_ids, each_child, each_child_blocking, grid_paths, group, label_columns,
    owned,
};
use super::problem::ApiError;
use super::render;
use super::state::{AppState, Caller};
use super::submit::{
    admit, failed_row, idempotency, insert, new_id, object, parent_row, parse_scenario, problem_at,
    reject_unknown, replayed, run_row, submitted,
};
use super::views::{BATCH_PAGE, MAX_BATCH_PAGE, batch_view, group_view, label_text, parent_view};
use super::waiting::WaitQuery;
use crate::hash::content_hash;
use crate::output::{
    Aggregates, LabelColumn, MetricsWriter, StreamError, long_form, spool_file, write_stacked_json,
    write_stacked_parquet, write_table_json,
};
use crate::scenario::{ControllerFile, ScenarioFile, ScenarioProblems, json_pointer, structural};
use crate::store::{JobKind, Store, StoreError};
use crate::study::{Refusal, Study, Verdict};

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
    let allowed = crate::runner::COMPARED_CONTROLLERS;
    if !allowed.contains(&entries.len()) {
        return Err(problem_at(
            "/controllers".into(),
            format!(
                "give {} to {} controllers, not {}",
                allowed.start(),
                allowed.end(),
                entries.len()
            ),
        ));
    }
    // Every entry is checked, and every problem of every entry is answered at once.
    let mut files = Vec::new();
    let mut labels: Vec<String> = Vec::new();
    let mut refused = Vec::new();
    for (i, entry) in entries.iter().enumerate() {
        let pointer = format!("/controllers/{i}");
        match compared(&file, entry, &pointer) {
            Ok((candidate, kind, given)) => {
                let label = match given {
                    Some(l) => l,
                    None if labels.contains(&kind) => format!("{kind}#{}", i + 1),
                    None => kind,
                };
                if let Some(j) = labels.iter().position(|l| *l == label) {
                    refused.push(problem_at(
                        format!("{pointer}/label"),
                        format!(
                            "`{label}` names controller {j} already: give each a label of its own"
                        ),
                    ));
                }
                labels.push(label);
                files.push(candidate);
            }
            Err(e) => {
                refused.push(e);
                // A place-holder keeps the later entries' indices in the messages.
                labels.push(String::new());
            }
        }
    }
    if !refused.is_empty() {
        return Err(ApiError::joined(refused));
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
    let tally = state.shared.store.tally(&id).await?;
    let body = group_view(&parent, &tally, &children, None);
    Ok((StatusCode::OK, axum::Json(body)).into_response())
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
            Format::Json => render::streamed(slot, move |w| write_stacked_json(runs, &mut &mut *w)),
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
    let tally = state.shared.store.tally(&id).await?;
    let status = if tally.state().is_terminal() {
        StatusCode::OK
    } else {
        StatusCode::ACCEPTED
    };
    Ok((status, axum::Json(parent_view(&parent, &tally))).into_response())
}

/// `POST /v1/batches`: `{"scenarios": [...]}`, or `{"base": {...}}` with a grid
/// (`"sweep": {"path": [values]}`, the paths in sorted order, the last varying fastest),
/// Monte Carlo `draws`, or both (every cell gets the same draws); `keep` says what each
/// child keeps. At most `max_batch_jobs` jobs (default 100 000). A listed or swept
/// scenario that is invalid refuses the batch; a drawn one fails alone, with its problem.
pub(super) async fn submit_batch(
    State(state): State<AppState>,
    Extension(caller): Extension<Caller>,
    headers: HeaderMap,
    ApiQuery(q): ApiQuery<SubmitBatchQuery>,
    JsonBody(body): JsonBody,
) -> Result<Response, ApiError> {
    let dry_run = q.dry_run.unwrap_or(false);
    let body = json_value(&body)?;
    // A replay is answered before the study is expanded (seconds and tens of MB at 10⁵
    // children); a dry run stores nothing, so no key applies to it.
    let idem = idempotency(&headers, "/v1/batches", &body.to_string())?;
    if !dry_run && let Some((id, replayed)) = replayed(&state, &caller.0, idem.as_ref()).await? {
        return submitted(&state, &headers, id, replayed, JobKind::Batch).await;
    }
    let study = Study::parse(&body, state.config.max_batch_jobs)
        .map_err(|p| problem_at(p.pointer, p.detail))?;
    let limits = state.config.limits;
    let owner = caller.0.clone();
    // Expanding and checking 10⁵ scenarios takes seconds of CPU: off the async threads.
    // Each child becomes its row at once (its scenario document and parsed file are
    // dropped), so the submission holds the rows only: measured, keeping every child's
    // document and file until the end took 1.5 GB at 10⁵ children.
    let expanded = tokio::task::block_in_place(|| -> Result<_, ApiError> {
        let parent = new_id();
        let mut rows = Vec::with_capacity(study.len() + 1);
        let mut first_name = None;
        let mut labels = Vec::new();
        let expansion = study
            .expand(&limits, |k, child, verdict| {
                if dry_run {
                    if labels.len() < DRY_RUN_LABELS {
                        labels.push(Value::Object(child.label));
                    }
                    return;
                }
                let label = Some(Value::Object(child.label.clone()).to_string());
                let mut row = match verdict {
                    Verdict::Run(file) => {
                        first_name.get_or_insert_with(|| file.name.clone());
                        let mut row = run_row(&file, &owner, Some(&parent), label, k as i64);
                        if study.rebuilds_children() {
                            // Rebuilt from the parent's document when run (its hash stays).
                            row.spec = String::new();
                        }
                        row
                    }
                    Verdict::Fail(p) => {
                        let problem = ApiError::invalid(&p, "").body();
                        let fallback = study.name.as_deref().unwrap_or("batch");
                        failed_row(&child.doc, fallback, &owner, &parent, label, k, problem)
                    }
                };
                row.keep = study.keep;
                rows.push(row);
            })
            .map_err(refused)?;
        if dry_run {
            return Ok(Err(dry_run_view(&study, &expansion, labels)));
        }
        let name = study
            .name
            .clone()
            .or(first_name)
            .unwrap_or_else(|| "batch".to_string());
        let mut spec = study.spec(&name, content_hash(body.to_string().as_bytes()), &body);
        spec["jobs"] = json!(expansion.jobs);
        spec["skipped"] = json!(expansion.skipped);
        let mut top = parent_row(JobKind::Batch, &owner, name.clone(), &spec);
        top.id = parent;
        rows.insert(0, top);
        Ok(Ok((name, rows)))
    })?;
    let (name, rows) = match expanded {
        Ok(submission) => submission,
        // Nothing is stored, so neither the idempotency key nor admission applies.
        Err(dry) => return Ok((StatusCode::OK, axum::Json(dry)).into_response()),
    };
    tracing::debug!(batch = %name, jobs = rows.len() - 1, "batch expanded");
    admit(&state)?;
    let (id, replayed) = insert(&state, &rows, idem.as_ref()).await?;
    submitted(&state, &headers, id, replayed, JobKind::Batch).await
}

/// One compared controller's entry laid over `file`: the scenario with that controller,
/// its kind, and the label it gives, or the entry's problem at `pointer`.
fn compared(
    file: &ScenarioFile,
    entry: &Value,
    pointer: &str,
) -> Result<(ScenarioFile, String, Option<String>), ApiError> {
    let (e, given) = entry_label(entry, pointer)?;
    let kind = e.get("type").and_then(Value::as_str).ok_or_else(|| {
        problem_at(
            format!("{pointer}/type"),
            "missing controller `type`".into(),
        )
    })?;
    let controller = match file.controller_overlaid(kind, &e) {
        None => {
            return Err(problem_at(
                format!("{pointer}/type"),
                format!(
                    "unknown controller `{kind}`; expected one of {}",
                    ControllerFile::KINDS.join(", ")
                ),
            ));
        }
        Some(Err(err)) => {
            let p = structural(err).problems.remove(0);
            return Err(problem_at(
                format!("{pointer}{}", json_pointer(&p.path)),
                p.message,
            ));
        }
        Some(Ok(c)) => c,
    };
    // Only the gains differ from the validated scenario: check the controller alone.
    controller.to_core().map_err(|problems| {
        ApiError::invalid(
            &ScenarioProblems {
                problems,
                syntax: false,
            },
            pointer,
        )
    })?;
    Ok((file.with_controller(controller), kind.to_string(), given))
}

/// A compared controller's entry without its `label`, and the label, checked.
fn entry_label(entry: &Value, pointer: &str) -> Result<(Value, Option<String>), ApiError> {
    let mut e = entry.clone();
    let Some(label) = e.as_object_mut().and_then(|m| m.remove("label")) else {
        return Ok((e, None));
    };
    let at = format!("{pointer}/label");
    let text = label
        .as_str()
        .ok_or_else(|| problem_at(at.clone(), "must be a string".into()))?;
    let chars = text.chars().count();
    if !(1..=super::docs::MAX_LABEL_CHARS).contains(&chars) {
        return Err(problem_at(
            at,
            format!("must be 1 to {} characters", super::docs::MAX_LABEL_CHARS),
        ));
    }
    if text.chars().any(char::is_control) {
        return Err(problem_at(at, "must not contain control characters".into()));
    }
    Ok((e, Some(text.to_string())))
}

/// `GET /v1/batches/{id}/summary`'s query.
#[derive(Debug, Deserialize)]
pub(super) struct SummaryQuery {
    format: Option<String>,
    /// `wide` (one row per cell, the default) or `long` (one row per cell and statistic).
    form: Option<String>,
}

/// `POST /v1/batches`' query.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct SubmitBatchQuery {
    /// Check and expand the study, queue nothing, and answer what would be queued.
    dry_run: Option<bool>,
}

/// Children whose labels a dry run shows.
const DRY_RUN_LABELS: usize = 10;

/// A dry run's answer: what submitting the study would queue.
#[derive(Debug, serde::Serialize, schemars::JsonSchema)]
pub(super) struct BatchDryRun {
    /// Always true: nothing was queued.
    pub dry_run: bool,
    /// Jobs the study would queue (valid children, and invalid draws under `on_invalid: "fail"`).
    pub jobs: usize,
    /// Grid cells (1 without a sweep; the scenarios of a list).
    pub cells: usize,
    /// Invalid draws that would be queued as failed jobs.
    pub failed: usize,
    /// Invalid draws that would be left out (`on_invalid: "skip"`).
    pub skipped: usize,
    /// The first invalid draw: its index, its values and its problem.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub first_invalid: Option<DryRunInvalid>,
    /// The swept and drawn values of the first queued children, in index order.
    #[schemars(with = "Vec<serde_json::Map<String, Value>>")]
    pub children: Vec<Value>,
}

/// The first invalid draw of a dry run.
#[derive(Debug, serde::Serialize, schemars::JsonSchema)]
pub(super) struct DryRunInvalid {
    /// The child's index in the study.
    pub index: usize,
    /// Its swept and drawn values.
    pub label: Value,
    /// Its problems, as a failed job would carry them.
    #[schemars(with = "crate::problem::Problem")]
    pub error: Value,
}

fn dry_run_view(
    study: &Study,
    expansion: &crate::study::Expansion,
    children: Vec<Value>,
) -> BatchDryRun {
    BatchDryRun {
        dry_run: true,
        jobs: expansion.jobs,
        cells: study.cells(),
        failed: expansion.failed,
        skipped: expansion.skipped,
        first_invalid: expansion.first_invalid.as_ref().map(|f| DryRunInvalid {
            index: f.index,
            label: Value::Object(f.label.clone()),
            error: ApiError::invalid(&f.problems, "/base").body(),
        }),
        children,
    }
}

/// A study refused as a whole: 422 at the document's pointer, or a scenario's problems
/// under its pointer with the cell or draw that made it.
fn refused(r: Refusal) -> ApiError {
    match r {
        Refusal::Document(p) => problem_at(p.pointer, p.detail),
        Refusal::Scenario {
            pointer,
            context,
            problems,
        } => {
            let mut e = ApiError::invalid(&problems, &pointer);
            if !context.is_empty() {
                e.detail = format!("{context}: {}", e.detail);
            }
            e
        }
    }
}

/// `GET /v1/batches/{id}`: counts by state and the jobs.
pub(super) async fn get_batch(
    State(state): State<AppState>,
    Extension(caller): Extension<Caller>,
    Path(id): Path<String>,
    ApiQuery(q): ApiQuery<BatchQuery>,
) -> Result<Response, ApiError> {
    let limit = q.limit.unwrap_or(BATCH_PAGE);
    if !(1..=MAX_BATCH_PAGE).contains(&limit) {
        return Err(ApiError::bad_request(format!(
            "limit must be 1 to {MAX_BATCH_PAGE}"
        )));
    }
    WaitQuery { wait: q.wait }.wait_for(&state, &id).await?;
    let parent = owned(&state, &caller, &id, Some(JobKind::Batch), "batch").await?;
    let body = batch_view(&state, &parent, q.after.unwrap_or(-1), limit).await?;
    let mut res = (StatusCode::OK, axum::Json(&body)).into_response();
    if let Some(next) = body["links"]["next"].as_str()
        && let Ok(v) = HeaderValue::from_str(&format!("<{next}>; rel=\"next\""))
    {
        res.headers_mut().insert(header::LINK, v);
    }
    Ok(res)
}

/// Query of `GET /v1/batches/{id}`: a long poll, and the page of jobs.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct BatchQuery {
    wait: Option<u64>,
    /// Jobs after this position (the last of the previous page).
    after: Option<i64>,
    /// Jobs on the page.
    limit: Option<i64>,
}

/// A batch table's response: its body, headers, `Retry-After` while jobs are unfinished
/// (the tables are readable at any time, unfinished jobs counted as such), and as Parquet
/// an attachment named `{name}.parquet` (as a run's result is).
fn table_response(body: axum::body::Body, format: Format, finished: bool, name: &str) -> Response {
    let ct = match format {
        Format::Json => "application/json",
        Format::Parquet => PARQUET_MEDIA_TYPE,
    };
    let mut res = (StatusCode::OK, body).into_response();
    let h = res.headers_mut();
    h.insert(header::CONTENT_TYPE, HeaderValue::from_static(ct));
    h.insert(header::CACHE_CONTROL, HeaderValue::from_static("no-store"));
    if format == Format::Parquet
        && let Ok(v) = HeaderValue::from_str(&attachment(&format!("{name}.parquet")))
    {
        h.insert(header::CONTENT_DISPOSITION, v);
    }
    if !finished {
        h.insert(header::RETRY_AFTER, HeaderValue::from_static("1"));
    }
    res
}

/// Reading the store or writing a streamed table failed (after the status was sent: the
/// body is cut and this is logged).
#[derive(Debug, thiserror::Error)]
enum TableError {
    #[error(transparent)]
    Store(#[from] StoreError),
    #[error(transparent)]
    Stream(#[from] StreamError),
}

/// `GET /v1/batches/{id}/metrics`: one row per job, the swept and drawn values and the
/// summary metrics (null for jobs without a result yet): the table a gain study plots.
/// Streamed: Parquet a row group at a time as the jobs are read; JSON (columnar, so each
/// column needs every row) from a spool file of that Parquet, one column at a time.
/// Memory is flat in the batch's size either way.
pub(super) async fn batch_metrics(
    State(state): State<AppState>,
    Extension(caller): Extension<Caller>,
    Path(id): Path<String>,
    ApiQuery(q): ApiQuery<FormatQuery>,
    headers: HeaderMap,
) -> Result<Response, ApiError> {
    let format = negotiate(q.format_str(), &headers)?;
    let parent = owned(&state, &caller, &id, Some(JobKind::Batch), "batch").await?;
    let labels = label_columns(&parent);
    // Before the first row is read: a job that ends meanwhile makes the header cautious,
    // never wrong the other way.
    let finished = state.shared.store.tally(&id).await?.state().is_terminal();
    let slot = state.render_slot().await?;
    let store = state.shared.store.clone();
    let runtime = tokio::runtime::Handle::current();
    let name = format!("{id}-metrics");
    let body = render::streamed(slot, move |mut out| -> Result<(), TableError> {
        // On the blocking pool: the store's pages are awaited here, rows encoded here.
        match format {
            Format::Parquet => write_metrics(out, labels, &store, &id, &runtime).map(drop),
            Format::Json => {
                let spool = spool_file().map_err(StreamError::from)?;
                let spool = write_metrics(spool, labels, &store, &id, &runtime)?;
                Ok(write_table_json(spool, &mut out)?)
            }
        }
    });
    Ok(table_response(body, format, finished, &name))
}

/// Batch `id`'s metrics table as Parquet to `out`, read from the store a page at a time.
fn write_metrics<W: std::io::Write + Send>(
    out: W,
    labels: Vec<LabelColumn>,
    store: &Store,
    id: &str,
    runtime: &tokio::runtime::Handle,
) -> Result<W, TableError> {
    let meta = [("quadsim.batch".to_string(), id.to_string())];
    let mut table = MetricsWriter::new(out, labels, &meta)?;
    each_child_blocking(runtime, store, id, |row| {
        table.push(row).map_err(TableError::from)
    })?;
    Ok(table.finish()?)
}

/// `GET /v1/batches/{id}/summary`: one row per grid cell (the whole batch without a
/// grid): counts by state and outcome, the success rate with its 95 % Wilson interval,
/// and each metric's count, mean, std, min, p5, p50, p95 and max over the successful runs
/// (see `output::study`).
pub(super) async fn batch_summary(
    State(state): State<AppState>,
    Extension(caller): Extension<Caller>,
    Path(id): Path<String>,
    ApiQuery(q): ApiQuery<SummaryQuery>,
    headers: HeaderMap,
) -> Result<Response, ApiError> {
    let format = negotiate(q.format.as_deref(), &headers)?;
    let long = match q.form.as_deref() {
        None | Some("wide") => false,
        Some("long") => true,
        Some(other) => {
            return Err(ApiError::bad_request(format!(
                "form={other}: expected wide or long"
            )));
        }
    };
    let parent = owned(&state, &caller, &id, Some(JobKind::Batch), "batch").await?;
    // The aggregates keep every successful child's metrics (the quantiles are exact): a
    // render slot bounds how many are held at once.
    let _slot = state.render_slot().await?;
    let mut table = Aggregates::new(grid_paths(&parent));
    let finished = each_child(&state.shared.store, &id, |row| {
        table.push(row);
        Ok::<_, ApiError>(())
    })
    .await?;
    let mut table = table.into_table(vec![("quadsim.batch".into(), id.to_string())]);
    let mut name = format!("{id}-summary");
    if long {
        table = long_form(&table);
        name.push_str("-long");
    }
    // One row per cell (a few hundred per cell in long form): small, written whole.
    let body = match format {
        Format::Json => serde_json::to_vec(&table.to_json()).map_err(ApiError::internal)?,
        Format::Parquet => table.to_parquet().map_err(ApiError::internal)?,
    };
    Ok(table_response(body.into(), format, finished, &name))
}

/// The routes of comparisons and batches: submit, read, cancel, and their tables.
pub(super) fn operations(c: &mut Catalog<'_>) -> Vec<Operation> {
    let body = c.config.max_body_bytes;
    let batch_body = c.config.max_batch_body_bytes;
    let comparison = comparison_request(c.s);
    let mut ops = vec![
        Operation {
            body_limit: Some(body),
            ..keyed(
                "post",
                "/v1/comparisons",
                op(
                    "submit_comparison",
                    "One scenario under several controllers",
                    submission_headers(),
                    Some(json_body(comparison, "Scenario and controllers", body)),
                    with_errors(
                        c.s,
                        accepted(
                            c.job.clone(),
                            &[
                                "get_comparison",
                                "get_comparison_result",
                                "cancel_comparison",
                            ],
                        ),
                        SUBMIT_ERRORS,
                    ),
                ),
                post(submit_comparison),
            )
        },
        state_operation(
            c.s,
            &c.job,
            [
                "/v1/comparisons/{id}",
                "get_comparison",
                "State and side-by-side metrics table",
                "The comparison",
            ],
            vec![],
            get(get_comparison),
        ),
        cancel_operation(
            c.s,
            &c.job,
            [
                "/v1/comparisons/{id}/cancel",
                "cancel_comparison",
                "Cancel every unfinished job",
                "Finished",
            ],
            post(cancel_group),
        ),
    ];
    let batch = batch_request(c.s, c.config);
    let dry = c.s.response::<BatchDryRun>();
    ops.extend([
        Operation {
            body_limit: Some(batch_body),
            ..keyed(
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
                        c.s,
                        {
                            let mut answers = accepted(
                                c.job.clone(),
                                &["get_batch", "get_batch_metrics", "get_batch_summary", "cancel_batch"],
                            );
                            answers["200"]["description"] = json!("Finished within `Prefer: wait=N`, or a dry run's answer (`?dry_run=true`)");
                            answers["200"]["content"]["application/json"]["schema"] = json!({ "anyOf": [c.job.clone(), dry] });
                            answers
                        },
                        SUBMIT_ERRORS,
                    ),
                ),
                post(submit_batch),
            )
        },
        state_operation(
            c.s,
            &c.job,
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
            get(get_batch),
        ),
        cancel_operation(
            c.s,
            &c.job,
            ["/v1/batches/{id}/cancel", "cancel_batch", "Cancel every unfinished job", "Finished"],
            post(cancel_group),
        ),
    ]);
    ops.extend(table_operations(
        c.s,
        [
            "/v1/comparisons/{id}/result",
            "/v1/comparisons/{id}/result.parquet",
        ],
        "get_comparison_result",
        "Every controller's samples with a controller column",
        true,
        RESULT_ERRORS,
        vec![],
        get(comparison_result),
    ));
    ops.extend(table_operations(
        c.s,
        [
            "/v1/batches/{id}/metrics",
            "/v1/batches/{id}/metrics.parquet",
        ],
        "get_batch_metrics",
        "One row per job: swept and drawn values, outcome and summary metrics",
        false,
        TABLE_ERRORS,
        vec![],
        get(batch_metrics),
    ));
    ops.extend(table_operations(
        c.s,
        ["/v1/batches/{id}/summary", "/v1/batches/{id}/summary.parquet"],
        "get_batch_summary",
        "One row per grid cell (the whole batch without a grid): counts by state and outcome, the success rate (completed or goal_reached, over the runs that ended) with its 95 % Wilson interval, and each metric's count, mean, std, min, p5, p50, p95 and max over the successful runs; readable while the batch runs (Retry-After until it ends)",
        false,
        TABLE_ERRORS,
        vec![json!({ "name": "form", "in": "query", "required": false, "schema": { "type": "string", "enum": ["wide", "long"], "default": "wide" },
                     "description": "`wide`: one row per cell, a column per metric and statistic; `long`: one row per cell and statistic (`cell`, the swept values, `metric`, `stat`, `value`, `unit`)." })],
        get(batch_summary),
    ));
    ops
}
