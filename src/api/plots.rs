//! Figures and reports over HTTP: `GET /v1/{jobs,comparisons}/{id}/plots/{name}.svg`,
//! `GET /v1/batches/{id}/plots/{metric}.svg?x=PATH`, `GET /v1/{jobs,comparisons}/{id}/report`.
//! Drawn from the stored results on the blocking pool (never on the runtime's threads);
//! job and comparison figures are immutable like the results they come from (ETag, 304).

use axum::extract::{Extension, Path, State};
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use serde::Deserialize;
use serde_json::json;

use super::caching::immutable_as;
use super::catalog::{Catalog, drawing_operations, keyed};
use super::docs::{Operation, drawing_response, file_param, id_param, op, with_errors};
use super::extract::ApiQuery;
use super::lookup::{drawn_paths, each_child, grid_paths, owned, result_of};
use super::problem::ApiError;
use super::state::RenderSlot;
use super::state::{AppState, Caller};
use super::views::label_text;
use crate::hash::content_hash;
use crate::output::Aggregates;
use crate::output::COMPARED_METRICS;
use crate::plot::report::{batch_report, comparison_report, run_report};
use crate::plot::study::{self as study_figures, StudyPoint};
use crate::plot::{FIGURES, RunData, caption, figure};
use crate::problem::ProblemKind;
use crate::store::{JobKind, JobRecord};

const SVG: &str = "image/svg+xml";
const HTML: &str = "text/html; charset=utf-8";

/// The figure name in `NAME.svg`, or 404 listing the names there are.
fn figure_name(file: &str) -> Result<&str, ApiError> {
    file.strip_suffix(".svg")
        .filter(|n| FIGURES.iter().any(|f| f.name == *n))
        .ok_or_else(|| {
            let names: Vec<String> = FIGURES.iter().map(|f| format!("{}.svg", f.name)).collect();
            ApiError::new(
                ProblemKind::NotFound,
                format!("figures are {}", names.join(", ")),
            )
        })
}

/// Every run of a job (one) or comparison (one per controller), with its result's ETag,
/// read under the render slot returned with them: a figure or report holds every sample
/// of its runs, so the slot, not the number of requests, bounds that memory.
async fn runs_of(
    state: &AppState,
    caller: &Caller,
    id: &str,
    kind: JobKind,
) -> Result<(RenderSlot, Vec<(String, Vec<u8>)>, String), ApiError> {
    let what = if kind == JobKind::Run {
        "job"
    } else {
        "comparison"
    };
    let top = owned(state, caller, id, Some(kind), what).await?;
    let slot = state.render_slot().await?;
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
    Ok((slot, runs, etags.join(",")))
}

/// Decodes `runs` and draws them on the blocking pool, holding `slot` (taken before the
/// runs were read) until done.
async fn render(
    slot: RenderSlot,
    runs: Vec<(String, Vec<u8>)>,
    draw: impl FnOnce(&[RunData]) -> Option<String> + Send + 'static,
) -> Result<Option<String>, ApiError> {
    tokio::task::spawn_blocking(move || -> Result<Option<String>, ApiError> {
        let _slot = slot;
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
    let (slot, runs, etags) = runs_of(&state, &caller, &id, kind).await?;
    let n = name.clone();
    let svg = render(slot, runs, move |data| figure(&n, data))
        .await?
        .ok_or_else(|| {
            ApiError::new(
                ProblemKind::NoSuchFigure,
                format!(
                    "{name}.svg: this {} has nothing to draw in it ({})",
                    if kind == JobKind::Run {
                        "run"
                    } else {
                        "comparison"
                    },
                    caption(&name, 1).unwrap_or_default()
                ),
            )
        })?;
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
    let (slot, runs, etags) = runs_of(&state, &caller, &id, kind).await?;
    let html = render(slot, runs, move |data| {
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
    /// The x path (default: a scatter's the first drawn path, else the first swept one;
    /// the other kinds' the first swept path, else the first drawn one).
    x: Option<String>,
    /// The second path: one line per value (lines), or the y axis (heatmap).
    by: Option<String>,
    /// `lines`, `heatmap`, `histogram`, `scatter` or `box` (default: lines for a grid,
    /// scatter for draws or a list); histograms, scatters and boxes are by cell of the
    /// swept paths.
    kind: Option<String>,
}

/// The points of a batch's figures and their paths: what [`study_points`] reads.
struct StudyRead {
    parent: JobRecord,
    points: Vec<StudyPoint>,
    grid: Vec<String>,
    drawn: Vec<String>,
    /// Held while the children are read and drawn: a study's points (and a report's
    /// aggregates) grow with its children, so slots bound that memory, not requests.
    slot: RenderSlot,
}

/// A batch's jobs as figure points for `metric`, with its swept and drawn paths, read
/// under a render slot.
async fn study_points(
    state: &AppState,
    caller: &Caller,
    id: &str,
    metric: &str,
) -> Result<StudyRead, ApiError> {
    let parent = owned(state, caller, id, Some(JobKind::Batch), "batch").await?;
    let slot = state.render_slot().await?;
    let mut points = Vec::new();
    each_child(&state.shared.store, id, |row| {
        points.push(StudyPoint {
            label: row.label.clone(),
            outcome: row.outcome.unwrap_or(row.state).to_string(),
            y: row.summary.and_then(|s| s["metrics"][metric].as_f64()),
        });
        Ok::<_, ApiError>(())
    })
    .await?;
    let (grid, drawn) = (grid_paths(&parent), drawn_paths(&parent));
    Ok(StudyRead {
        parent,
        points,
        grid,
        drawn,
        slot,
    })
}

/// What to draw: the figure kind and its paths, from the query and the study's shape.
fn batch_choice(
    q: &BatchPlotQuery,
    grid: &[String],
    drawn: &[String],
    points: &[StudyPoint],
) -> Result<(String, String, Option<String>), ApiError> {
    let mut known: Vec<String> = points
        .iter()
        .flat_map(|p| p.label.keys().cloned())
        .collect();
    known.sort();
    known.dedup();
    let check = |p: &String| -> Result<String, ApiError> {
        if known.contains(p) {
            Ok(p.clone())
        } else {
            Err(ApiError::bad_request(format!(
                "{p:?} is not a swept or drawn path of this batch (its paths: {})",
                if known.is_empty() {
                    "none".to_string()
                } else {
                    known.join(", ")
                }
            )))
        }
    };
    let asked = match q.kind.as_deref() {
        None => None,
        Some(k @ ("lines" | "heatmap" | "histogram" | "scatter" | "box")) => Some(k),
        Some(other) => {
            return Err(ApiError::bad_request(format!(
                "kind: {other:?}; expected lines, heatmap, histogram, scatter or box"
            )));
        }
    };
    let only_swept = !grid.is_empty() && drawn.is_empty();
    // The default for draws (or a list) is a scatter; for a grid, lines, or a box per
    // cell when the swept values are not numbers (controller sections) to draw against.
    let kind = asked.unwrap_or(if only_swept { "lines" } else { "scatter" });
    // A scatter is against a drawn value (the swept ones colour it, by cell); the
    // other kinds are against a swept one.
    let (first, then) = if kind == "scatter" {
        (drawn, grid)
    } else {
        (grid, drawn)
    };
    let x = match &q.x {
        Some(x) => check(x)?,
        None => first
            .first()
            .or(then.first())
            .cloned()
            .or_else(|| known.first().cloned())
            .ok_or_else(|| ApiError::bad_request("this batch has no values to plot against"))?,
    };
    let kind = if asked.is_none() && kind == "lines" && !points.iter().any(|p| p.at(&x).is_some()) {
        "box"
    } else {
        kind
    };
    let by = match &q.by {
        Some(b) => Some(check(b)?),
        None => grid.iter().find(|g| **g != x).cloned(),
    };
    if kind == "heatmap" && by.is_none() {
        return Err(ApiError::bad_request(
            "a heatmap needs two swept paths (give by=PATH)",
        ));
    }
    Ok((kind.to_string(), x, by))
}

/// The metric of a batch figure file (`position_error_max_m.svg`), or 404 naming them.
fn batch_metric(file: &str) -> Result<String, ApiError> {
    file.strip_suffix(".svg")
        .filter(|m| COMPARED_METRICS.iter().any(|(n, _)| n == m))
        .map(str::to_string)
        .ok_or_else(|| {
            let names: Vec<String> = COMPARED_METRICS
                .iter()
                .map(|(n, _)| format!("{n}.svg"))
                .collect();
            ApiError::new(
                ProblemKind::NotFound,
                format!("batch figures are {}", names.join(", ")),
            )
        })
}

/// Figure `kind` of `metric`: against `x` (by `by`), or by the cells of the swept `grid`.
fn draw(
    kind: &str,
    metric: &str,
    x: &str,
    by: Option<&str>,
    grid: &[String],
    points: &[StudyPoint],
) -> String {
    match (kind, by) {
        ("heatmap", Some(by)) => study_figures::heatmap(metric, x, by, points),
        ("histogram", _) => study_figures::histogram(metric, grid, points),
        ("box", _) => study_figures::boxes(metric, grid, points),
        ("scatter", _) => study_figures::scatter(metric, x, grid, points),
        _ => study_figures::lines(metric, x, by, points),
    }
}

/// `GET /v1/batches/{id}/plots/{metric}.svg?kind=&x=&by=`: a summary metric over the
/// batch's jobs: lines against a swept value (one per value of `by`), a heatmap of a
/// two-path grid, a histogram, or a scatter against a drawn value; outcomes other than
/// success are markers that never set the scale.
pub(super) async fn batch_plot(
    State(state): State<AppState>,
    Extension(caller): Extension<Caller>,
    Path((id, file)): Path<(String, String)>,
    ApiQuery(q): ApiQuery<BatchPlotQuery>,
) -> Result<Response, ApiError> {
    let metric = batch_metric(&file)?;
    let read = study_points(&state, &caller, &id, &metric).await?;
    let (kind, x, by) = batch_choice(&q, &read.grid, &read.drawn, &read.points)?;
    // `read.slot` stays with this handler until it returns, after the figure is drawn.
    let svg = tokio::task::spawn_blocking(move || {
        draw(&kind, &metric, &x, by.as_deref(), &read.grid, &read.points)
    })
    .await
    .map_err(ApiError::internal)?;
    Ok(fresh(SVG, svg))
}

/// A body that changes as the batch's jobs finish: never cached.
fn fresh(content_type: &'static str, body: String) -> Response {
    let mut res = (StatusCode::OK, body).into_response();
    res.headers_mut()
        .insert(header::CONTENT_TYPE, HeaderValue::from_static(content_type));
    res.headers_mut()
        .insert(header::CACHE_CONTROL, HeaderValue::from_static("no-store"));
    res
}

/// `GET /v1/batches/{id}/report`: one self-contained page: the aggregates per cell and
/// the study's figures of `position_error_max_m` (lines and a heatmap for a grid, a
/// histogram and a scatter for draws).
pub(super) async fn batch_report_page(
    State(state): State<AppState>,
    Extension(caller): Extension<Caller>,
    Path(id): Path<String>,
) -> Result<Response, ApiError> {
    let metric = "position_error_max_m".to_string();
    let read = study_points(&state, &caller, &id, &metric).await?;
    let mut aggregates = Aggregates::new(read.grid.clone());
    each_child(&state.shared.store, &id, |row| {
        aggregates.push(row);
        Ok::<_, ApiError>(())
    })
    .await?;
    let table = aggregates.into_table(Vec::new());
    let html = tokio::task::spawn_blocking(move || {
        let StudyRead {
            parent,
            points,
            grid,
            drawn,
            slot: _slot,
        } = read;
        let name = parent.name;
        let mut figures = Vec::new();
        let q = |kind: &str| BatchPlotQuery {
            x: None,
            by: None,
            kind: Some(kind.to_string()),
        };
        let mut kinds = Vec::new();
        // Lines against the first swept path where its values are numbers; a box per
        // cell where they are not (a sweep over controllers), or where draws fill a cell.
        let numeric = grid
            .first()
            .is_some_and(|g| points.iter().any(|p| p.at(g).is_some()));
        if numeric {
            kinds.push("lines");
        }
        if grid.len() >= 2 {
            kinds.push("heatmap");
        }
        if !drawn.is_empty() || grid.is_empty() {
            kinds.extend(["histogram", "scatter"]);
        }
        // Several runs in a cell (draws over a grid): their spread, cell by cell.
        if !grid.is_empty() && (!drawn.is_empty() || !numeric) {
            kinds.push("box");
        }
        for kind in kinds {
            if let Ok((kind, x, by)) = batch_choice(&q(kind), &grid, &drawn, &points) {
                let caption = format!(
                    "{metric}: {kind} ({x}{})",
                    by.as_deref()
                        .map(|b| format!(" by {b}"))
                        .unwrap_or_default()
                );
                figures.push((
                    caption,
                    draw(&kind, &metric, &x, by.as_deref(), &grid, &points),
                ));
            }
        }
        batch_report(&name, &table, &figures)
    })
    .await
    .map_err(ApiError::internal)?;
    let mut res = fresh(HTML, html);
    res.headers_mut().insert(
        header::CONTENT_SECURITY_POLICY,
        HeaderValue::from_static(REPORT_CSP),
    );
    Ok(res)
}

/// The routes of figures and reports: a run's, a comparison's, a batch's.
pub(super) fn operations(c: &mut Catalog<'_>) -> Vec<Operation> {
    let mut ops = Vec::new();
    ops.extend(drawing_operations(
        c.s,
        [
            "/v1/jobs/{id}/plots/{file}",
            "/v1/jobs/{id}/report",
            "job",
            "the run",
        ],
        [get(job_plot), get(job_report)],
    ));
    ops.extend(drawing_operations(
        c.s,
        [
            "/v1/comparisons/{id}/plots/{file}",
            "/v1/comparisons/{id}/report",
            "comparison",
            "every controller, one line each",
        ],
        [get(comparison_plot), get(comparison_page)],
    ));
    ops.extend([
        keyed(
            "get",
            "/v1/batches/{id}/plots/{file}",
            op(
                "get_batch_plot",
                "A summary metric over the batch's jobs (SVG): lines against a swept value (one per value of `by`), a heatmap of a two-path grid, a histogram, a scatter against a drawn value, or a box plot per cell; histograms, scatters and boxes draw each cell of the swept paths in its own colour; outcomes other than success are markers that never set the scale",
                vec![
                    id_param(),
                    file_param(
                        COMPARED_METRICS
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
                    c.s,
                    json!({ "200": drawing_response("The figure", "image/svg+xml", false) }),
                    &[
                        ("400", "x or by is not a path of the batch, or a bad kind"),
                        ("404", "No such batch (or not yours), or no such metric"),
                    ],
                ),
            ),
            get(batch_plot),
        ),
        keyed(
            "get",
            "/v1/batches/{id}/report",
            op(
                "get_batch_report",
                "One self-contained HTML page of a batch: the aggregates per cell and the study's figures",
                vec![id_param()],
                None,
                with_errors(
                    c.s,
                    json!({ "200": drawing_response("The page", "text/html", false) }),
                    &[("404", "No such batch (or not yours)")],
                ),
            ),
            get(batch_report_page),
        ),
    ]);
    ops
}
