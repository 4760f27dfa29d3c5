//! Figures and reports over HTTP: `GET /v1/{jobs,comparisons}/{id}/plots/{name}.svg`,
//! `GET /v1/batches/{id}/plots/{metric}.svg?x=PATH`, `GET /v1/{jobs,comparisons}/{id}/report`.
//! Drawn from the stored results on the blocking pool (never on the runtime's threads);
//! job and comparison figures are immutable like the results they come from (ETag, 304).

use axum::extract::{Extension, Path, State};
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::Deserialize;
use serde_json::Value;

use super::caching::immutable_as;
use super::extract::ApiQuery;
use super::lookup::{group, owned, result_of};
use super::problem::ApiError;
use super::state::{AppState, Caller};
use super::views::label_text;
use crate::hash::content_hash;
use crate::plot::report::{comparison_report, run_report};
use crate::plot::{FIGURES, RunData, batch_figure, figure};
use crate::problem::ProblemKind;
use crate::runner::COMPARED_METRICS;
use crate::store::{JobKind, JobRecord, JobState};

const SVG: &str = "image/svg+xml";
const HTML: &str = "text/html; charset=utf-8";

/// The figure name in `NAME.svg`, or 404 listing the names there are.
fn figure_name(file: &str) -> Result<&str, ApiError> {
    file.strip_suffix(".svg")
        .filter(|n| FIGURES.iter().any(|(f, _)| f == n))
        .ok_or_else(|| {
            let names: Vec<String> = FIGURES.iter().map(|(n, _)| format!("{n}.svg")).collect();
            ApiError::new(
                ProblemKind::NotFound,
                format!("figures are {}", names.join(", ")),
            )
        })
}

/// Every run of a job (one) or comparison (one per controller), with its result's ETag.
async fn runs_of(
    state: &AppState,
    caller: &Caller,
    id: &str,
    kind: JobKind,
) -> Result<(Vec<(String, Vec<u8>)>, String), ApiError> {
    let what = if kind == JobKind::Run {
        "job"
    } else {
        "comparison"
    };
    let top = owned(state, caller, id, Some(kind), what).await?;
    let members: Vec<JobRecord> = if kind == JobKind::Run {
        vec![top]
    } else {
        state.shared.store.children(id).await?
    };
    if members.is_empty() {
        // Every run of the comparison was deleted one by one.
        return Err(ApiError::new(
            ProblemKind::NoResult,
            "the comparison has no runs left to draw",
        ));
    }
    let mut runs = Vec::new();
    let mut etags = Vec::new();
    for m in &members {
        let (bytes, etag) = result_of(state, m).await?;
        let label = if kind == JobKind::Run {
            m.summary
                .as_ref()
                .and_then(|s| s["controller"].as_str())
                .unwrap_or("run")
                .to_string()
        } else {
            label_text(m)
        };
        runs.push((label, bytes));
        etags.push(etag);
    }
    Ok((runs, etags.join(",")))
}

async fn render(
    state: &AppState,
    runs: Vec<(String, Vec<u8>)>,
    draw: impl FnOnce(&[RunData]) -> Option<String> + Send + 'static,
) -> Result<Option<String>, ApiError> {
    // A figure decodes every sample of its runs: one render slot, like a JSON result.
    let _slot = state.render_slot().await?;
    tokio::task::spawn_blocking(move || -> Result<Option<String>, ApiError> {
        let data = runs
            .into_iter()
            .map(|(label, bytes)| RunData::from_parquet(&label, bytes))
            .collect::<Result<Vec<_>, _>>()
            .map_err(ApiError::internal)?;
        Ok(draw(&data))
    })
    .await
    .map_err(ApiError::internal)?
}

async fn plot(
    state: AppState,
    caller: Caller,
    id: String,
    file: String,
    kind: JobKind,
    headers: HeaderMap,
) -> Result<Response, ApiError> {
    let name = figure_name(&file)?.to_string();
    let (runs, etags) = runs_of(&state, &caller, &id, kind).await?;
    let n = name.clone();
    let svg = render(&state, runs, move |data| figure(&n, data))
        .await?
        .ok_or_else(|| ApiError::internal("figure missing"))?;
    let tag = format!("{}-{name}", content_hash(etags.as_bytes()));
    Ok(immutable_as(&headers, &tag, SVG, svg.into_bytes()))
}

/// `GET /v1/jobs/{id}/plots/{name}.svg`.
pub(super) async fn job_plot(
    State(state): State<AppState>,
    Extension(caller): Extension<Caller>,
    Path((id, file)): Path<(String, String)>,
    headers: HeaderMap,
) -> Result<Response, ApiError> {
    plot(state, caller, id, file, JobKind::Run, headers).await
}

/// `GET /v1/comparisons/{id}/plots/{name}.svg`: one line per controller.
pub(super) async fn comparison_plot(
    State(state): State<AppState>,
    Extension(caller): Extension<Caller>,
    Path((id, file)): Path<(String, String)>,
    headers: HeaderMap,
) -> Result<Response, ApiError> {
    plot(state, caller, id, file, JobKind::Comparison, headers).await
}

async fn report(
    state: AppState,
    caller: Caller,
    id: String,
    kind: JobKind,
    headers: HeaderMap,
) -> Result<Response, ApiError> {
    let (runs, etags) = runs_of(&state, &caller, &id, kind).await?;
    let html = render(&state, runs, move |data| {
        Some(if kind == JobKind::Run {
            run_report(&data[0])
        } else {
            comparison_report(data)
        })
    })
    .await?
    .unwrap_or_default();
    let tag = format!("{}-report", content_hash(etags.as_bytes()));
    let mut res = immutable_as(&headers, &tag, HTML, html.into_bytes());
    // The page is self-contained: inline styles and data: images, nothing else, so a
    // scenario name that smuggled markup past the escaping still could not run or load.
    res.headers_mut().insert(
        header::CONTENT_SECURITY_POLICY,
        HeaderValue::from_static(REPORT_CSP),
    );
    Ok(res)
}

/// The reports' Content-Security-Policy.
pub(super) const REPORT_CSP: &str = "default-src 'none'; style-src 'unsafe-inline'; img-src data:";

/// `GET /v1/jobs/{id}/report`: one self-contained HTML page.
pub(super) async fn job_report(
    State(state): State<AppState>,
    Extension(caller): Extension<Caller>,
    Path(id): Path<String>,
    headers: HeaderMap,
) -> Result<Response, ApiError> {
    report(state, caller, id, JobKind::Run, headers).await
}

/// `GET /v1/comparisons/{id}/report`: the side-by-side page.
pub(super) async fn comparison_page(
    State(state): State<AppState>,
    Extension(caller): Extension<Caller>,
    Path(id): Path<String>,
    headers: HeaderMap,
) -> Result<Response, ApiError> {
    report(state, caller, id, JobKind::Comparison, headers).await
}

/// Query of a batch figure.
#[derive(Debug, Deserialize)]
pub(super) struct BatchPlotQuery {
    x: Option<String>,
}

/// `GET /v1/batches/{id}/plots/{metric}.svg?x=PATH`: a summary metric of every succeeded
/// job against the swept value at PATH (default: the first swept path).
pub(super) async fn batch_plot(
    State(state): State<AppState>,
    Extension(caller): Extension<Caller>,
    Path((id, file)): Path<(String, String)>,
    ApiQuery(q): ApiQuery<BatchPlotQuery>,
) -> Result<Response, ApiError> {
    let metric = file
        .strip_suffix(".svg")
        .filter(|m| COMPARED_METRICS.iter().any(|(n, _)| n == m))
        .ok_or_else(|| {
            let names: Vec<String> = COMPARED_METRICS
                .iter()
                .map(|(n, _)| format!("{n}.svg"))
                .collect();
            ApiError::new(
                ProblemKind::NotFound,
                format!("batch figures are {}", names.join(", ")),
            )
        })?
        .to_string();
    let (parent, children) = group(&state, &caller, &id, Some(JobKind::Batch), "batch").await?;
    let rows: Vec<(serde_json::Map<String, Value>, Value)> = children
        .iter()
        .filter(|c| c.state == JobState::Succeeded)
        .map(|c| {
            let swept = c
                .label
                .as_deref()
                .and_then(|l| serde_json::from_str::<Value>(l).ok())
                .and_then(|v| v.as_object().cloned())
                .unwrap_or_default();
            (swept, c.summary.clone().unwrap_or(Value::Null))
        })
        .collect();
    let mut paths: Vec<String> = children
        .iter()
        .filter_map(|c| c.label.as_deref())
        .filter_map(|l| serde_json::from_str::<Value>(l).ok())
        .filter_map(|v| v.as_object().map(|o| o.keys().cloned().collect::<Vec<_>>()))
        .flatten()
        .collect();
    paths.sort();
    paths.dedup();
    let x = match q.x {
        Some(x) if paths.contains(&x) => x,
        Some(x) => {
            return Err(ApiError::bad_request(format!(
                "x: {x:?} is not a swept path of this batch (swept: {})",
                if paths.is_empty() {
                    "none: it is a list of scenarios".to_string()
                } else {
                    paths.join(", ")
                }
            )));
        }
        None => paths.first().cloned().ok_or_else(|| {
            ApiError::bad_request(
                "this batch is a list of scenarios, not a sweep: nothing to plot against",
            )
        })?,
    };
    let name = parent.name.clone();
    let _slot = state.render_slot().await?;
    let svg = tokio::task::spawn_blocking(move || batch_figure(&name, &metric, &x, &rows))
        .await
        .map_err(ApiError::internal)?;
    let mut res = (StatusCode::OK, svg).into_response();
    // Not immutable: it grows as the batch's jobs finish.
    res.headers_mut()
        .insert(header::CONTENT_TYPE, HeaderValue::from_static(SVG));
    res.headers_mut()
        .insert(header::CACHE_CONTROL, HeaderValue::from_static("no-store"));
    Ok(res)
}
