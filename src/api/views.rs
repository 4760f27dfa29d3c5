//! The JSON views of jobs and groups (state derived from the children, links, counts).

use serde_json::{Value, json};

use super::problem::ApiError;
use super::state::AppState;

use crate::runner::comparison_table;
use crate::store::{JobKind, JobRecord, JobState};
use crate::timefmt::rfc3339;

/// The state of a parent, derived from its children: running while any is unfinished
/// (queued if none started), then failed if any failed, cancelled if all were, else
/// succeeded.
pub(super) fn derived_state(children: &[JobRecord]) -> JobState {
    if children.iter().any(|c| !c.state.is_terminal()) {
        return if children.iter().all(|c| c.state == JobState::Queued) {
            JobState::Queued
        } else {
            JobState::Running
        };
    }
    if children.iter().any(|c| c.state == JobState::Failed) {
        JobState::Failed
    } else if !children.is_empty() && children.iter().all(|c| c.state == JobState::Cancelled) {
        JobState::Cancelled
    } else {
        JobState::Succeeded
    }
}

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
pub(super) fn parent_view(p: &JobRecord, children: &[JobRecord]) -> Value {
    let base = format!("/v1/{}/{}", path_for(p.kind), p.id);
    let state = derived_state(children);
    let mut counts = serde_json::Map::new();
    for s in JobState::ALL {
        counts.insert(
            s.as_str().into(),
            json!(children.iter().filter(|c| c.state == s).count()),
        );
    }
    let progress = if children.is_empty() {
        1.0
    } else {
        children
            .iter()
            .map(|c| {
                if c.state.is_terminal() {
                    1.0
                } else {
                    c.progress
                }
            })
            .sum::<f64>()
            / children.len() as f64
    };
    json!({
        "id": p.id,
        "kind": p.kind.as_str(),
        "state": state.as_str(),
        "progress": progress,
        "created_at": rfc3339(p.created_at),
        "finished_at": if state.is_terminal() { children.iter().filter_map(|c| c.finished_at).max().map(rfc3339) } else { None },
        "name": p.name,
        "counts": counts,
        "links": { "self": base.clone(), "cancel": format!("{base}/cancel") },
    })
}

/// The view of any job kind.
pub(super) async fn view(state: &AppState, j: &JobRecord) -> Result<Value, ApiError> {
    Ok(match j.kind {
        JobKind::Run => run_view(j),
        _ => {
            let children = state.shared.store.children(&j.id).await?;
            group_view(j, &children)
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

/// The full view of a comparison (with its table) or a batch (with its jobs): the body of
/// both the submission answer and `GET`.
pub(super) fn group_view(parent: &JobRecord, children: &[JobRecord]) -> Value {
    let mut body = parent_view(parent, children);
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
