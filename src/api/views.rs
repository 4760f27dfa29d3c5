//! The JSON views of jobs and groups (state derived from the children, links, counts).

use serde_json::{Value, json};

use super::problem::ApiError;
use super::state::AppState;

use crate::runner::comparison_table;
use crate::store::{GroupTally, JobKind, JobRecord, JobState};
use crate::timefmt::rfc3339;

pub(super) fn path_for(kind: JobKind) -> &'static str {
    match kind {
        JobKind::Run => "jobs",
        JobKind::Comparison => "comparisons",
        JobKind::Batch => "batches",
    }
}

/// The JSON view of a run job.
pub(super) fn run_view(j: &JobRecord) -> Value {
    let base = format!("/v1/jobs/{}", j.id);
    let mut v = json!({
        "id": j.id,
        "kind": "run",
        "state": j.state.as_str(),
        "progress": if j.state == JobState::Succeeded { 1.0 } else { j.progress },
        "attempts": j.attempts,
        "created_at": rfc3339(j.created_at),
        "started_at": j.started_at.map(rfc3339),
        "finished_at": j.finished_at.map(rfc3339),
        "scenario": { "name": j.name, "hash": j.spec_hash },
        "cancel_requested": j.cancel_requested,
        "links": { "self": base, "result": format!("{base}/result"), "cancel": format!("{base}/cancel") },
    });
    if let Some(p) = &j.parent_id {
        v["parent_id"] = json!(p);
    }
    if let Some(l) = &j.label {
        v["label"] = serde_json::from_str::<Value>(l).unwrap_or_else(|_| json!(l));
    }
    if let Some(o) = &j.outcome {
        v["outcome"] = json!(o);
    }
    if let Some(s) = &j.summary {
        v["summary"] = s.clone();
    }
    if let Some(e) = &j.error {
        v["error"] = e.clone();
    }
    v
}

/// The JSON view of a parent (comparison or batch) with its derived state and counts.
pub(super) fn parent_view(p: &JobRecord, t: &GroupTally) -> Value {
    let base = format!("/v1/{}/{}", path_for(p.kind), p.id);
    let state = t.state();
    let counts: serde_json::Map<String, Value> = t
        .counts
        .iter()
        .map(|(s, n)| (s.as_str().to_string(), json!(n)))
        .collect();
    json!({
        "id": p.id,
        "kind": p.kind.as_str(),
        "state": state.as_str(),
        "progress": t.progress(),
        "created_at": rfc3339(p.created_at),
        "finished_at": if state.is_terminal() { t.finished_at.map(rfc3339) } else { None },
        "name": p.name,
        "counts": counts,
        "links": { "self": base.clone(), "cancel": format!("{base}/cancel") },
    })
}

/// Jobs on one page of a batch's view, unless the query asks otherwise (at most
/// [`MAX_BATCH_PAGE`]): a batch of 10⁵ answers in constant memory, its counts whole.
pub(super) const BATCH_PAGE: i64 = 100;
/// The largest page of a batch's jobs.
pub(super) const MAX_BATCH_PAGE: i64 = 1000;

/// A batch's view with the page of its jobs after position `after` (−1: from the
/// first), and the link to the next page when this one is full.
pub(super) async fn batch_view(
    state: &AppState,
    batch: &JobRecord,
    after: i64,
    limit: i64,
) -> Result<Value, ApiError> {
    let store = &state.shared.store;
    let tally = store.tally(&batch.id).await?;
    let page = store.children_page(&batch.id, after, limit).await?;
    let next = match page.last() {
        Some(last) if page.len() as i64 == limit => Some(format!(
            "/v1/batches/{}?after={}&limit={limit}",
            batch.id, last.position
        )),
        _ => None,
    };
    Ok(group_view(batch, &tally, &page, next))
}

/// The view of any job kind.
pub(super) async fn view(state: &AppState, j: &JobRecord) -> Result<Value, ApiError> {
    Ok(match j.kind {
        JobKind::Run => run_view(j),
        JobKind::Batch => batch_view(state, j, -1, BATCH_PAGE).await?,
        JobKind::Comparison => {
            let children = state.shared.store.children(&j.id).await?;
            let tally = state.shared.store.tally(&j.id).await?;
            group_view(j, &tally, &children, None)
        }
    })
}

pub(super) fn child_brief(c: &JobRecord) -> Value {
    let mut v = json!({
        "id": c.id,
        "state": c.state.as_str(),
        "progress": if c.state == JobState::Succeeded { 1.0 } else { c.progress },
        "label": c.label.as_deref().and_then(|l| serde_json::from_str::<Value>(l).ok()),
        "links": { "self": format!("/v1/jobs/{}", c.id), "result": format!("/v1/jobs/{}/result", c.id) },
    });
    if let Some(o) = &c.outcome {
        v["outcome"] = json!(o);
    }
    if let Some(e) = &c.error {
        v["error"] = e.clone();
    }
    v
}

/// The full view of a comparison (with its table: `children` are all its runs) or a batch
/// (`children` are a page of its jobs, `next` the link to the next page): the body of
/// both the submission answer and `GET`.
pub(super) fn group_view(
    parent: &JobRecord,
    tally: &GroupTally,
    children: &[JobRecord],
    next: Option<String>,
) -> Value {
    let mut body = parent_view(parent, tally);
    body["jobs"] = Value::Array(children.iter().map(child_brief).collect());
    let id = &parent.id;
    if parent.kind == JobKind::Comparison {
        let labels: Vec<String> = children.iter().map(label_text).collect();
        let summaries: Vec<Value> = children
            .iter()
            .map(|c| c.summary.clone().unwrap_or(Value::Null))
            .collect();
        body["controllers"] = json!(labels);
        body["table"] = comparison_table(&labels, &summaries);
        body["links"]["result"] = json!(format!("/v1/comparisons/{id}/result"));
    } else {
        body["links"]["metrics"] = json!(format!("/v1/batches/{id}/metrics"));
        body["links"]["summary"] = json!(format!("/v1/batches/{id}/summary"));
        if let Some(next) = next {
            body["links"]["next"] = json!(next);
        }
    }
    body
}

pub(super) fn label_text(c: &JobRecord) -> String {
    c.label
        .as_deref()
        .and_then(|l| serde_json::from_str::<Value>(l).ok())
        .and_then(|v| v.as_str().map(str::to_string))
        .unwrap_or_else(|| c.id.clone())
}
