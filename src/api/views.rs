//! The JSON views of jobs and groups (state derived from the children, links, counts),
//! and the other bodies the API answers with. Each body is a Rust type: what it
//! serialises to and its schema in the OpenAPI document come from one definition.

use std::borrow::Cow;
use std::collections::BTreeMap;

use schemars::{JsonSchema, Schema, SchemaGenerator, json_schema};
use serde::Serialize;
use serde_json::Value;

use super::problem::{ApiError, Problem};
use super::state::AppState;

use crate::output::RunSummaryDoc;
use crate::runner::{ComparisonTable, comparison_table};
use crate::store::{GroupTally, JobKind, JobRecord, JobState};
use crate::timefmt::rfc3339;

/// The names of states and kinds are the store's (`as_str`), said there once.
macro_rules! named_enum {
    ($ty:ty, $name:literal, $all:expr) => {
        impl Serialize for $ty {
            fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
                s.serialize_str(self.as_str())
            }
        }
        impl JsonSchema for $ty {
            fn schema_name() -> Cow<'static, str> {
                Cow::Borrowed($name)
            }
            fn json_schema(_: &mut SchemaGenerator) -> Schema {
                let names: Vec<&str> = $all.iter().map(|x| x.as_str()).collect();
                json_schema!({ "type": "string", "enum": names })
            }
        }
    };
}
named_enum!(JobState, "JobState", JobState::ALL);
named_enum!(
    JobKind,
    "JobKind",
    [JobKind::Run, JobKind::Comparison, JobKind::Batch]
);

pub(super) fn path_for(kind: JobKind) -> &'static str {
    match kind {
        JobKind::Run => "jobs",
        JobKind::Comparison => "comparisons",
        JobKind::Batch => "batches",
    }
}

/// A job of any kind: a run, or a comparison or batch (a parent whose state, progress and
/// counts are derived from its runs).
#[derive(Debug, Serialize, JsonSchema)]
pub struct Job {
    /// The job's id (a UUIDv7).
    pub id: String,
    /// What it is.
    pub kind: JobKind,
    /// Where it is in its lifecycle (a parent's: derived from its runs).
    pub state: JobState,
    /// From 0 to 1 (1 once succeeded).
    pub progress: f64,
    /// Times a worker started the run (a run may be started again after a lost worker).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub attempts: Option<i64>,
    /// RFC 3339, UTC.
    pub created_at: String,
    /// When a worker first started it (runs only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub started_at: Option<Option<String>>,
    /// When it ended (a parent: when its last run ended).
    pub finished_at: Option<String>,
    /// A run's scenario: its name and content hash.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub scenario: Option<ScenarioRef>,
    /// A parent's name (its scenario's, or the batch's).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    /// A cancel was asked for (a run stops at its next check).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cancel_requested: Option<bool>,
    /// The comparison or batch a run belongs to.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub parent_id: Option<String>,
    /// A run's label in its parent: the controller (comparisons) or the swept and drawn
    /// values (batches).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub label: Option<Value>,
    /// How a finished run ended (`completed`, `goal_reached`, `collided`, …).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub outcome: Option<String>,
    /// A succeeded run's summary: outcome, metrics, events, provenance.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schemars(with = "Option<RunSummaryDoc>")]
    pub summary: Option<Value>,
    /// Why a run failed.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schemars(with = "Option<Problem>")]
    pub error: Option<Value>,
    /// A parent's runs by state (every state present), and for a batch that skipped
    /// invalid draws, `skipped`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub counts: Option<BTreeMap<&'static str, i64>>,
    /// A comparison's runs, or a page of a batch's (`links.next` leads on).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub jobs: Option<Vec<JobBrief>>,
    /// A comparison's controllers, in the order asked for.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub controllers: Option<Vec<String>>,
    /// A comparison's side-by-side metrics.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schemars(with = "Option<ComparisonTable>")]
    pub table: Option<Value>,
    /// Where to go from here.
    pub links: JobLinks,
}

/// A run's scenario, by name and hash (the canonical text and the engine version).
#[derive(Debug, Serialize, JsonSchema)]
pub struct ScenarioRef {
    /// The scenario's `name`.
    pub name: String,
    /// Its content hash.
    pub hash: String,
}

/// The job's related resources, as paths on this server.
#[derive(Debug, Default, Serialize, JsonSchema)]
pub struct JobLinks {
    /// This job.
    #[serde(rename = "self")]
    pub self_: String,
    /// Cancel it.
    pub cancel: String,
    /// Its samples (runs, comparisons).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub result: Option<String>,
    /// One row per run (batches).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub metrics: Option<String>,
    /// One row per grid cell (batches).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub summary: Option<String>,
    /// The next page of the batch's runs.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub next: Option<String>,
}

/// A run as its parent lists it.
#[derive(Debug, Serialize, JsonSchema)]
pub struct JobBrief {
    /// The run's id.
    pub id: String,
    /// Its state.
    pub state: JobState,
    /// From 0 to 1.
    pub progress: f64,
    /// Its label (controller, or swept and drawn values).
    pub label: Option<Value>,
    /// How it ended.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub outcome: Option<String>,
    /// Why it failed.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schemars(with = "Option<Problem>")]
    pub error: Option<Value>,
    /// `self` and `result`.
    pub links: BriefLinks,
}

/// A listed run's links.
#[derive(Debug, Serialize, JsonSchema)]
pub struct BriefLinks {
    /// The run.
    #[serde(rename = "self")]
    pub self_: String,
    /// Its samples.
    pub result: String,
}

/// A page of `GET /v1/jobs`.
#[derive(Debug, Serialize, JsonSchema)]
pub struct JobPage {
    /// Newest first.
    #[schemars(with = "Vec<Job>")]
    pub jobs: Vec<Value>,
    /// Pass as `page_token` for the next page; empty on the last.
    pub next_page_token: String,
}

/// The answer of `POST /v1/scenarios/validate` for a valid scenario (an invalid one is a
/// 422 problem listing every fault).
#[derive(Debug, Serialize, JsonSchema)]
pub struct Validation {
    /// Always true here.
    pub valid: bool,
    /// Empty here.
    pub errors: Vec<super::problem::FieldProblem>,
    /// The scenario's name.
    pub name: String,
    /// Integration steps the run takes.
    pub steps: u64,
    /// Samples its result holds.
    pub output_rows: u64,
}

/// `/healthz` and `/readyz`.
#[derive(Debug, Serialize, JsonSchema)]
pub struct Health {
    /// `pass`, `fail` or `draining`.
    pub status: &'static str,
    /// What readiness checked.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub checks: Option<ReadinessChecks>,
}

/// The checks of `/readyz`.
#[derive(Debug, Serialize, JsonSchema)]
pub struct ReadinessChecks {
    /// `pass`, `full`, `unreachable` or `fail`.
    pub store: &'static str,
    /// The simulation workers.
    pub workers: WorkerCheck,
    /// The server is shutting down.
    pub draining: bool,
}

/// Workers alive against configured.
#[derive(Debug, Serialize, JsonSchema)]
pub struct WorkerCheck {
    /// `pass` or `fail`.
    pub status: &'static str,
    /// Workers running.
    pub alive: usize,
    /// Workers this process was started with.
    pub configured: usize,
}

/// `GET /v1/scenarios`.
#[derive(Debug, Serialize, JsonSchema)]
pub struct ScenarioList {
    /// The scenarios shipped in the binary.
    pub scenarios: Vec<ScenarioEntry>,
}

/// One shipped scenario.
#[derive(Debug, Serialize, JsonSchema)]
pub struct ScenarioEntry {
    /// Its name (the path segment of `GET /v1/scenarios/{name}`).
    pub name: &'static str,
    /// What it shows.
    pub description: Option<String>,
    /// `self`: the file.
    pub links: BTreeMap<&'static str, String>,
}

/// `GET /v1/vehicles` (its schema is written in `api::vehicle_list_schema`).
#[derive(Debug, Serialize)]
pub struct VehicleList {
    /// The presets a scenario's `vehicle.preset` names.
    pub vehicles: Vec<VehicleEntry>,
}

/// One vehicle preset.
#[derive(Debug, Serialize)]
pub struct VehicleEntry {
    /// Its name (the value of `vehicle.preset`).
    pub name: &'static str,
    /// What it is.
    pub description: &'static str,
    /// Where its values come from.
    pub source: &'static str,
    /// Its every value, as a scenario's `vehicle` section would give them.
    pub vehicle: crate::scenario::VehicleFile,
}

/// A typed body as the JSON value the handlers answer with (serialising these types
/// cannot fail: no map has non-string keys).
pub(super) fn to_json<T: Serialize>(body: &T) -> Value {
    serde_json::to_value(body).unwrap_or(Value::Null)
}

fn progress(j: &JobRecord) -> f64 {
    if j.state == JobState::Succeeded {
        1.0
    } else {
        j.progress
    }
}

fn parsed_label(j: &JobRecord) -> Option<Value> {
    j.label
        .as_deref()
        .map(|l| serde_json::from_str::<Value>(l).unwrap_or_else(|_| Value::String(l.into())))
}

/// The view of a run job.
pub(super) fn run_view(j: &JobRecord) -> Value {
    to_json(&run_job(j))
}

fn run_job(j: &JobRecord) -> Job {
    let base = format!("/v1/jobs/{}", j.id);
    Job {
        id: j.id.clone(),
        kind: JobKind::Run,
        state: j.state,
        progress: progress(j),
        attempts: Some(j.attempts),
        created_at: rfc3339(j.created_at),
        started_at: Some(j.started_at.map(rfc3339)),
        finished_at: j.finished_at.map(rfc3339),
        scenario: Some(ScenarioRef {
            name: j.name.clone(),
            hash: j.spec_hash.clone(),
        }),
        name: None,
        cancel_requested: Some(j.cancel_requested),
        parent_id: j.parent_id.clone(),
        label: parsed_label(j),
        outcome: j.outcome.clone(),
        summary: j.summary.clone(),
        error: j.error.clone(),
        counts: None,
        jobs: None,
        controllers: None,
        table: None,
        links: JobLinks {
            result: Some(format!("{base}/result")),
            cancel: format!("{base}/cancel"),
            self_: base,
            ..JobLinks::default()
        },
    }
}

/// The view of a parent (comparison or batch) with its derived state and counts.
pub(super) fn parent_view(p: &JobRecord, t: &GroupTally) -> Value {
    to_json(&parent_job(p, t))
}

/// A batch's invalid draws left out at submission (`on_invalid: "skip"`), when any: they
/// have no row, so the parent's spec keeps their count.
fn skipped(p: &JobRecord) -> Option<i64> {
    if p.kind != JobKind::Batch {
        return None;
    }
    serde_json::from_str::<Value>(&p.spec)
        .ok()?
        .get("skipped")?
        .as_i64()
        .filter(|n| *n > 0)
}

fn parent_job(p: &JobRecord, t: &GroupTally) -> Job {
    let base = format!("/v1/{}/{}", path_for(p.kind), p.id);
    let state = t.state();
    Job {
        id: p.id.clone(),
        kind: p.kind,
        state,
        progress: t.progress(),
        attempts: None,
        created_at: rfc3339(p.created_at),
        started_at: None,
        finished_at: if state.is_terminal() {
            t.finished_at.map(rfc3339)
        } else {
            None
        },
        scenario: None,
        name: Some(p.name.clone()),
        cancel_requested: None,
        parent_id: None,
        label: None,
        outcome: None,
        summary: None,
        error: None,
        counts: Some({
            let mut counts: BTreeMap<&'static str, i64> =
                t.counts.iter().map(|(s, n)| (s.as_str(), *n)).collect();
            if let Some(n) = skipped(p) {
                counts.insert("skipped", n);
            }
            counts
        }),
        jobs: None,
        controllers: None,
        table: None,
        links: JobLinks {
            cancel: format!("{base}/cancel"),
            self_: base,
            ..JobLinks::default()
        },
    }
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

fn child_brief(c: &JobRecord) -> JobBrief {
    JobBrief {
        id: c.id.clone(),
        state: c.state,
        progress: progress(c),
        label: c
            .label
            .as_deref()
            .and_then(|l| serde_json::from_str::<Value>(l).ok()),
        outcome: c.outcome.clone(),
        error: c.error.clone(),
        links: BriefLinks {
            self_: format!("/v1/jobs/{}", c.id),
            result: format!("/v1/jobs/{}/result", c.id),
        },
    }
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
    let mut job = parent_job(parent, tally);
    job.jobs = Some(children.iter().map(child_brief).collect());
    let id = &parent.id;
    if parent.kind == JobKind::Comparison {
        let labels: Vec<String> = children.iter().map(label_text).collect();
        let summaries: Vec<Value> = children
            .iter()
            .map(|c| c.summary.clone().unwrap_or(Value::Null))
            .collect();
        job.table = Some(comparison_table(&labels, &summaries));
        job.controllers = Some(labels);
        job.links.result = Some(format!("/v1/comparisons/{id}/result"));
    } else {
        job.links.metrics = Some(format!("/v1/batches/{id}/metrics"));
        job.links.summary = Some(format!("/v1/batches/{id}/summary"));
        job.links.next = next;
    }
    to_json(&job)
}

pub(super) fn label_text(c: &JobRecord) -> String {
    c.label
        .as_deref()
        .and_then(|l| serde_json::from_str::<Value>(l).ok())
        .and_then(|v| v.as_str().map(str::to_string))
        .unwrap_or_else(|| c.id.clone())
}
