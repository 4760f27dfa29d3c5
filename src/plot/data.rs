//! One run as the figures see it ([`RunData`]): its columns by name, its scenario and its
//! summary, from a stored result (Parquet) or a run just made; both give the same bytes.

use std::collections::HashMap;

use serde_json::Value;

use crate::output::{ParquetError, Trajectory, read_parquet_columns};
use crate::runner::RunResult;
use crate::scenario::ScenarioFile;

/// One run as the figures see it.
#[derive(Clone, Debug)]
pub struct RunData {
    /// Legend label (the controller, in a comparison).
    pub label: String,
    /// Columns by name (nulls as NaN).
    pub columns: HashMap<String, Vec<f64>>,
    /// The scenario as run (its canonical JSON).
    pub scenario: Option<ScenarioFile>,
    /// The summary JSON (outcome, metrics, events).
    pub summary: Value,
}

impl RunData {
    /// From a run just made (the CLI).
    pub fn from_result(label: &str, r: &RunResult) -> RunData {
        RunData::from_parts(
            label,
            &r.trajectory,
            &r.meta.scenario_json,
            crate::output::summary_json(&r.meta, &r.summary),
        )
    }

    fn from_parts(label: &str, t: &Trajectory, scenario_json: &str, summary: Value) -> RunData {
        let mut columns: HashMap<String, Vec<f64>> = t
            .set
            .columns()
            .zip(&t.columns)
            .map(|(c, v)| (c.name.to_string(), v.clone()))
            .collect();
        columns.insert(
            crate::output::CLEARANCE_COLUMN.0.to_string(),
            t.clearance.iter().map(|v| v.unwrap_or(f64::NAN)).collect(),
        );
        RunData {
            label: label.to_string(),
            columns,
            scenario: serde_json::from_str(scenario_json).ok(),
            summary,
        }
    }

    /// From a stored result (the service).
    pub fn from_parquet(label: &str, bytes: Vec<u8>) -> Result<RunData, ParquetError> {
        let (cols, meta) = read_parquet_columns(bytes)?;
        let kv: HashMap<String, String> = meta.into_iter().collect();
        Ok(RunData {
            label: label.to_string(),
            columns: cols.into_iter().collect(),
            scenario: kv
                .get("quadsim.scenario")
                .and_then(|s| serde_json::from_str(s).ok()),
            summary: kv
                .get("quadsim.summary")
                .and_then(|s| serde_json::from_str(s).ok())
                .unwrap_or(Value::Null),
        })
    }

    pub(super) fn col(&self, name: &str) -> &[f64] {
        self.columns.get(name).map_or(&[], Vec::as_slice)
    }

    pub(super) fn norm(&self, names: [&str; 3]) -> Vec<f64> {
        let [a, b, c] = names.map(|n| self.col(n));
        a.iter()
            .zip(b)
            .zip(c)
            .map(|((x, y), z)| (x * x + y * y + z * z).sqrt())
            .collect()
    }

    pub(super) fn name(&self) -> String {
        self.summary["scenario"]
            .as_str()
            .map(str::to_string)
            .or_else(|| self.scenario.as_ref().map(|s| s.name.clone()))
            .unwrap_or_else(|| "unnamed".to_string())
    }
}
