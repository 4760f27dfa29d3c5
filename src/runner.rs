//! Running a parsed scenario: the one place in this package that calls the core's `run`
//! (synchronously, on the caller's thread), with provenance for the outputs, and
//! side-by-side comparison of controllers.

use std::collections::BTreeMap;
use std::ops::ControlFlow;

use schemars::JsonSchema;
use serde::Serialize;

use serde_json::Value;

use quadsim_core::{ENGINE_VERSION, ResourceLimits, RunSummary, Scenario, run};

use crate::hash::scenario_hash;
use crate::output::{
    Better, BodyDoc, ColumnSet, ModelDoc, ParquetError, ParquetSink, ResultMeta, Trajectory,
    TrajectoryCollector,
};
use crate::scenario::{ControllerFile, ScenarioFile, ScenarioProblems};

/// A finished run.
#[derive(Clone, Debug)]
pub struct RunResult {
    /// Provenance.
    pub meta: ResultMeta,
    /// Outcome, metrics, events.
    pub summary: RunSummary,
    /// The samples.
    pub trajectory: Trajectory,
}

/// Provenance for `file` as validated into `scenario`, whose canonical JSON is
/// `canonical` (given by the caller, who often has it already: a stored job's spec is its
/// canonical form).
pub fn meta_for(file: &ScenarioFile, scenario: &Scenario, canonical: String) -> ResultMeta {
    let hash = scenario_hash(&canonical);
    let v = scenario.vehicle();
    ResultMeta {
        scenario_name: file.name.clone(),
        controller: file.controller.kind().to_string(),
        engine_version: ENGINE_VERSION.to_string(),
        seed: file.simulation.seed,
        scenario_json: canonical,
        scenario_hash: hash,
        mass_kg: v.mass_kg,
        inertia_kg_m2: std::array::from_fn(|i| std::array::from_fn(|j| v.inertia_kg_m2[(i, j)])),
        model: file.controller.model().map(|_| ModelDoc {
            believed: BodyDoc::of(scenario.model(), scenario.model_rotors()),
            plant: BodyDoc::of(v, scenario.rotors()),
        }),
    }
}

/// Runs `scenario`, collecting every sample; `on_progress(fraction)` is called as the
/// run advances and may stop it.
pub fn run_collect(
    file: &ScenarioFile,
    scenario: &Scenario,
    mut on_progress: impl FnMut(f64) -> ControlFlow<()>,
) -> RunResult {
    let end = scenario.settings().end_time_s().max(f64::MIN_POSITIVE);
    let rows = usize::try_from(scenario.settings().output_rows()).unwrap_or(0);
    let mut collector =
        TrajectoryCollector::with_progress(ColumnSet::of(scenario), rows, |t| on_progress(t / end));
    let summary = run(scenario, &mut collector);
    RunResult {
        meta: meta_for(file, scenario, file.canonical_json()),
        summary,
        trajectory: collector.trajectory,
    }
}

/// Calls `on_progress(fraction)` at each sample and poll; keeps nothing.
struct Progress<F: FnMut(f64) -> ControlFlow<()>> {
    end_s: f64,
    on_progress: F,
}

impl<F: FnMut(f64) -> ControlFlow<()>> quadsim_core::Observer for Progress<F> {
    fn on_sample(&mut self, sample: &quadsim_core::Sample) -> ControlFlow<()> {
        (self.on_progress)(sample.t_s / self.end_s)
    }
    fn poll(&mut self, t_s: f64) -> ControlFlow<()> {
        (self.on_progress)(t_s / self.end_s)
    }
}

/// Runs `scenario` (provenance `meta`, [`meta_for`]) for its summary only: no sample is
/// kept (memory does not grow with the run's length).
pub fn run_summary(
    meta: ResultMeta,
    scenario: &Scenario,
    on_progress: impl FnMut(f64) -> ControlFlow<()>,
) -> (ResultMeta, RunSummary) {
    let end_s = scenario.settings().end_time_s().max(f64::MIN_POSITIVE);
    let summary = run(scenario, &mut Progress { end_s, on_progress });
    (meta, summary)
}

/// Why a stored job could not be run.
#[derive(Debug, thiserror::Error)]
pub enum StoredRunError {
    /// Its scenario no longer validates (limits changed since it was stored).
    #[error("the stored scenario: {0}")]
    Invalid(ScenarioProblems),
    /// The Parquet result could not be written.
    #[error(transparent)]
    Encoding(#[from] ParquetError),
}

/// A stored job's run: its provenance, summary and (when it keeps samples) its Parquet.
pub type StoredRun = (ResultMeta, RunSummary, Option<Vec<u8>>);

/// Runs a stored job's scenario (`spec`, its canonical text, which is also the result's
/// provenance), keeping what `keep` says: the worker's run and a summary-only job's
/// replay are this one function, so a replay gives the bytes a stored result has.
pub fn run_stored(
    spec: &str,
    limits: &ResourceLimits,
    keep: crate::store::Keep,
    on_progress: impl FnMut(f64) -> ControlFlow<()>,
) -> Result<StoredRun, StoredRunError> {
    let (file, scenario) =
        crate::scenario::parse(spec.as_bytes(), limits).map_err(StoredRunError::Invalid)?;
    let meta = meta_for(&file, &scenario, spec.to_string());
    Ok(match keep {
        crate::store::Keep::Samples => {
            let (meta, summary, parquet) = run_parquet(meta, &scenario, Vec::new(), on_progress)?;
            (meta, summary, Some(parquet))
        }
        crate::store::Keep::Summary => {
            let (meta, summary) = run_summary(meta, &scenario, on_progress);
            (meta, summary, None)
        }
    })
}

/// Feeds each sample to a [`ParquetSink`]; a write error stops the run and is kept.
struct ToParquet<W: std::io::Write + Send, F: FnMut(f64) -> ControlFlow<()>> {
    sink: ParquetSink<W>,
    error: Option<ParquetError>,
    progress: Progress<F>,
}

impl<W: std::io::Write + Send, F: FnMut(f64) -> ControlFlow<()>> quadsim_core::Observer
    for ToParquet<W, F>
{
    fn on_sample(&mut self, sample: &quadsim_core::Sample) -> ControlFlow<()> {
        if let Err(e) = self.sink.push(sample) {
            self.error = Some(e);
            return ControlFlow::Break(());
        }
        self.progress.on_sample(sample)
    }
    fn poll(&mut self, t_s: f64) -> ControlFlow<()> {
        self.progress.poll(t_s)
    }
}

/// Runs `scenario` with provenance `meta` ([`meta_for`]), writing its result as Parquet
/// to `out` while it runs (memory flat in the run's length); returns the provenance, the
/// summary and the output.
pub fn run_parquet<W: std::io::Write + Send>(
    meta: ResultMeta,
    scenario: &Scenario,
    out: W,
    on_progress: impl FnMut(f64) -> ControlFlow<()>,
) -> Result<(ResultMeta, RunSummary, W), ParquetError> {
    let rows = usize::try_from(scenario.settings().output_rows()).unwrap_or(0);
    let end_s = scenario.settings().end_time_s().max(f64::MIN_POSITIVE);
    let mut observer = ToParquet {
        sink: ParquetSink::new(out, &meta, ColumnSet::of(scenario), rows)?,
        error: None,
        progress: Progress { end_s, on_progress },
    };
    let summary = run(scenario, &mut observer);
    if let Some(e) = observer.error {
        return Err(e);
    }
    let out = observer.sink.finish(&meta, &summary)?;
    Ok((meta, summary, out))
}

/// The scenario files of a comparison: one per controller kind, same everything else;
/// see [`ScenarioFile::controller_of_kind`] for the gains.
pub fn comparison_files(
    file: &ScenarioFile,
    kinds: &[String],
) -> Result<Vec<ScenarioFile>, ScenarioProblems> {
    kinds
        .iter()
        .enumerate()
        .map(|(i, kind)| {
            file.controller_of_kind(kind)
                .map(|c| file.with_controller(c))
                .ok_or_else(|| {
                    ScenarioProblems::one(
                        format!("controllers[{i}]"),
                        format!(
                            "unknown controller `{kind}`; expected one of {}",
                            ControllerFile::KINDS.join(", ")
                        ),
                    )
                })
        })
        .collect()
}

/// Validates and runs each file on its own thread (the runs are independent and
/// deterministic, so the order of completion does not matter).
pub fn run_comparison(
    files: &[ScenarioFile],
    limits: &ResourceLimits,
) -> Result<Vec<RunResult>, ScenarioProblems> {
    let scenarios: Vec<Scenario> = files
        .iter()
        .map(|f| f.to_scenario(limits))
        .collect::<Result<_, _>>()?;
    let results = std::thread::scope(|scope| {
        let handles: Vec<_> = files
            .iter()
            .zip(&scenarios)
            .map(|(f, s)| scope.spawn(move || run_collect(f, s, |_| ControlFlow::Continue(()))))
            .collect();
        handles.into_iter().map(|h| h.join()).collect::<Vec<_>>()
    });
    Ok(results
        .into_iter()
        .map(|r| r.unwrap_or_else(|panic| std::panic::resume_unwind(panic)))
        .collect())
}

/// How many controllers a comparison runs: at least two to compare, at most eight on one
/// figure's legend and one table's width.
pub const COMPARED_CONTROLLERS: std::ops::RangeInclusive<usize> = 2..=8;

/// A controller is marked best at a metric only when it beats every other by more than
/// `max(BEST_ABSOLUTE, BEST_RELATIVE × |its value|)`: closer than that, two runs differ by
/// less than a change of step size or seed moves them, and a table that stars 17.193 s
/// over 17.196 s says more than the runs do.
pub const BEST_RELATIVE: f64 = 1e-2;
/// See [`BEST_RELATIVE`]: 1 nm, 1 nrad, 1 ns, … in each metric's SI unit, so that two
/// errors at round-off (1e-12 against 3e-12 m) are not ranked.
pub const BEST_ABSOLUTE: f64 = 1e-9;

/// The side-by-side table of a comparison.
#[derive(Debug, Serialize, JsonSchema)]
pub struct ComparisonTable {
    /// The controllers' labels, in the order asked for.
    pub controllers: Vec<String>,
    /// Each controller's outcome (null before its run ends).
    #[schemars(with = "BTreeMap<String, Option<String>>")]
    pub outcomes: serde_json::Map<String, Value>,
    /// One row per compared metric.
    pub rows: Vec<TableRow>,
    /// How far a best value must be from every other to be marked.
    pub best_rule: BestRule,
}

/// [`BEST_RELATIVE`] and [`BEST_ABSOLUTE`], as a table states them.
#[derive(Debug, Serialize, JsonSchema)]
pub struct BestRule {
    /// A best value beats every other by more than this share of itself…
    pub relative: f64,
    /// …and by more than this, in the metric's unit.
    pub absolute: f64,
}

/// One metric across the controllers.
#[derive(Debug, Serialize, JsonSchema)]
pub struct TableRow {
    /// The metric's name in a run's `summary.metrics`.
    pub metric: &'static str,
    /// Its unit (SI; null for a ratio or a count).
    pub unit: Option<String>,
    /// Which way is better by definition: `lower`, `higher` or `none` (informative only:
    /// a thrust range, a path length, a step count).
    pub better: &'static str,
    /// Each controller's value (null when absent).
    #[schemars(with = "BTreeMap<String, Option<f64>>")]
    pub values: serde_json::Map<String, Value>,
    /// The controller with the best value: null for a `none` metric, and when no value
    /// beats every other by the table's `best_rule`.
    pub best: Option<String>,
}

/// The index of the value that is best by `better` and beats every other by more than
/// the [`BEST_RELATIVE`]/[`BEST_ABSOLUTE`] margin; `None` without one.
fn best_of(numeric: &[Option<f64>], better: Better) -> Option<usize> {
    let sign = match better {
        Better::Lower => 1.0,
        Better::Higher => -1.0,
        Better::Neither => return None,
    };
    let (i, x) = numeric
        .iter()
        .enumerate()
        .filter_map(|(i, v)| v.filter(|x| x.is_finite()).map(|x| (i, x)))
        .min_by(|a, b| (sign * a.1).total_cmp(&(sign * b.1)))?;
    let margin = BEST_ABSOLUTE.max(BEST_RELATIVE * x.abs());
    let others: Vec<f64> = numeric
        .iter()
        .enumerate()
        .filter(|(k, _)| *k != i)
        .filter_map(|(_, v)| *v)
        .collect();
    // A value among others that are all absent (a run without the metric) is not "best".
    (!others.is_empty()
        && others
            .iter()
            .all(|y| !y.is_finite() || sign * (y - x) > margin))
    .then_some(i)
}

/// The side-by-side table: one row per metric, one value per controller, the best marked.
pub fn comparison_table(labels: &[String], summaries: &[Value]) -> Value {
    let rows: Vec<TableRow> = crate::output::table_metrics()
        .map(|(name, better)| {
            let values: Vec<Value> = summaries
                .iter()
                .map(|s| crate::output::metric_value(&s["metrics"], name))
                .collect();
            let numeric: Vec<Option<f64>> = values.iter().map(Value::as_f64).collect();
            TableRow {
                metric: name,
                unit: crate::output::unit_of_metric(name),
                better: match better {
                    Better::Lower => "lower",
                    Better::Higher => "higher",
                    Better::Neither => "none",
                },
                values: labels.iter().cloned().zip(values).collect(),
                best: best_of(&numeric, better).map(|i| labels[i].clone()),
            }
        })
        .collect();
    let table = ComparisonTable {
        controllers: labels.to_vec(),
        outcomes: labels
            .iter()
            .zip(summaries)
            .map(|(l, s)| (l.clone(), s["outcome"].clone()))
            .collect(),
        rows,
        best_rule: BestRule {
            relative: BEST_RELATIVE,
            absolute: BEST_ABSOLUTE,
        },
    };
    serde_json::to_value(table).unwrap_or(Value::Null)
}
