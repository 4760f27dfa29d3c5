//! `quadsim run --samples FILE`: a sampled reference read from a CSV or Parquet file into
//! the scenario's `planner.samples` (the service takes samples inline only; a file on the
//! server's disk is not the client's to name). Columns by name, in any order: `t_s`,
//! `x_m`, `y_m`, `z_m` (required), `yaw_rad`, `vx_m_s`, `vy_m_s`, `vz_m_s`, `ax_m_s2`,
//! `ay_m_s2`, `az_m_s2` (optional, a group all or none); NED, SI.

use std::collections::BTreeMap;
use std::path::Path;

use arrow_array::{Array, Float64Array};
use serde_json::{Value, json};

use crate::cli::CliError;

/// The columns a sample file may have: required first.
const REQUIRED: [&str; 4] = ["t_s", "x_m", "y_m", "z_m"];
const VELOCITY: [&str; 3] = ["vx_m_s", "vy_m_s", "vz_m_s"];
const ACCELERATION: [&str; 3] = ["ax_m_s2", "ay_m_s2", "az_m_s2"];
const YAW: &str = "yaw_rad";

/// The document with `planner.samples` taken from `path`; its planner must be `sampled`.
pub(crate) fn with_samples(mut doc: Value, path: &Path) -> Result<Value, CliError> {
    let usage = |m: String| CliError::Usage(format!("{}: {m}", path.display()));
    if doc.pointer("/planner/type") != Some(&json!("sampled")) {
        return Err(CliError::Usage(format!(
            "--samples {}: the scenario's planner must be {{\"type\": \"sampled\"}}",
            path.display()
        )));
    }
    let columns = match path.extension().and_then(|e| e.to_str()) {
        Some("csv") => read_csv(path).map_err(usage)?,
        Some("parquet") => read_parquet(path).map_err(usage)?,
        _ => return Err(usage("must end in .csv or .parquet".into())),
    };
    doc["planner"]["samples"] = samples(&columns).map_err(usage)?;
    Ok(doc)
}

/// The columns as the format's `samples` object.
fn samples(columns: &BTreeMap<String, Vec<f64>>) -> Result<Value, String> {
    let column = |name: &str| columns.get(name).ok_or(format!("has no column `{name}`"));
    for name in REQUIRED {
        column(name)?;
    }
    let n = columns["t_s"].len();
    let rows = |names: [&str; 3]| -> Result<Option<Value>, String> {
        match names.iter().filter(|n| columns.contains_key(**n)).count() {
            0 => Ok(None),
            3 => Ok(Some(Value::Array(
                (0..n)
                    .map(|i| {
                        json!([
                            columns[names[0]][i],
                            columns[names[1]][i],
                            columns[names[2]][i]
                        ])
                    })
                    .collect(),
            ))),
            _ => Err(format!("must have all of {} or none", names.join(", "))),
        }
    };
    let mut out = json!({
        "t_s": columns["t_s"],
        "position_m": rows(["x_m", "y_m", "z_m"])?,
    });
    if let Some(yaw) = columns.get(YAW) {
        out["yaw_rad"] = json!(yaw);
    }
    if let Some(v) = rows(VELOCITY)? {
        out["velocity_m_s"] = v;
    }
    if let Some(a) = rows(ACCELERATION)? {
        out["acceleration_m_s2"] = a;
    }
    Ok(out)
}

fn known(name: &str) -> bool {
    REQUIRED.contains(&name)
        || VELOCITY.contains(&name)
        || ACCELERATION.contains(&name)
        || name == YAW
}

/// A CSV file with a header line; every cell a number.
fn read_csv(path: &Path) -> Result<BTreeMap<String, Vec<f64>>, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("cannot read: {e}"))?;
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    let (_, header) = lines.next().ok_or("is empty")?;
    let names: Vec<String> = header.split(',').map(|h| h.trim().to_string()).collect();
    if let Some(unknown) = names.iter().find(|n| !known(n)) {
        return Err(format!("has an unknown column `{unknown}`"));
    }
    let mut columns: BTreeMap<String, Vec<f64>> =
        names.iter().map(|n| (n.clone(), Vec::new())).collect();
    for (line, text) in lines {
        let cells: Vec<&str> = text.split(',').collect();
        if cells.len() != names.len() {
            return Err(format!(
                "line {}: {} cells, the header has {}",
                line + 1,
                cells.len(),
                names.len()
            ));
        }
        for (name, cell) in names.iter().zip(cells) {
            let x: f64 = cell.trim().parse().map_err(|_| {
                format!(
                    "line {}: `{name}` is not a number: `{}`",
                    line + 1,
                    cell.trim()
                )
            })?;
            columns.entry(name.clone()).or_default().push(x);
        }
    }
    Ok(columns)
}

/// A Parquet file of float64 columns.
fn read_parquet(path: &Path) -> Result<BTreeMap<String, Vec<f64>>, String> {
    let bytes = std::fs::read(path).map_err(|e| format!("cannot read: {e}"))?;
    let reader = parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(
        bytes::Bytes::from(bytes),
    )
    .and_then(|b| b.build())
    .map_err(|e| format!("is not a Parquet file: {e}"))?;
    let mut columns: BTreeMap<String, Vec<f64>> = BTreeMap::new();
    for batch in reader {
        let batch = batch.map_err(|e| format!("cannot be read: {e}"))?;
        for (field, array) in batch.schema().fields().iter().zip(batch.columns()) {
            if !known(field.name()) {
                return Err(format!("has an unknown column `{}`", field.name()));
            }
            let values = array
                .as_any()
                .downcast_ref::<Float64Array>()
                .ok_or(format!("column `{}` must be float64", field.name()))?;
            if values.null_count() > 0 {
                return Err(format!("column `{}` has nulls", field.name()));
            }
            columns
                .entry(field.name().clone())
                .or_default()
                .extend(values.values().iter().copied());
        }
    }
    Ok(columns)
}
