//! The tables `quadsim batch` writes and prints: a table file by its extension
//! (`.parquet` or `.json`), the metrics table by the writer the service streams with, and
//! the per-cell text a terminal shows; shared by a study's run and by `merge`.

use std::io::Write;
use std::path::Path;

use serde_json::Value;

use crate::cli::error::CliError;
use crate::output::{
    LabelColumn, MetricsWriter, StreamError, StudyRow, Table, spool_file, write_table_json,
};

/// The headline metrics of the cells' table, shown when any cell has a value.
const HEADLINE: [&str; 5] = [
    "position_error_max_m",
    "position_error_rms_m",
    "settling_time_1e3_s",
    "goal_reached_time_s",
    "nav_position_error_rms_m",
];

/// The aggregates as aligned text, a line per cell: its swept values, jobs, failed, the
/// success rate with its 95 % interval, and each headline metric's median and p95 over
/// the successful runs (`quadsim compare`'s table, for a study).
pub(super) fn render_cells(summary: &Table) -> String {
    let column = |name: &str| summary.columns.iter().find(|c| c.name == name);
    let grid: Vec<&crate::output::TableColumn> = summary
        .columns
        .iter()
        .take_while(|c| c.name != "jobs")
        .collect();
    let metrics: Vec<&str> = HEADLINE
        .into_iter()
        .filter(|m| {
            column(&format!("{m}_p50"))
                .is_some_and(|c| (0..summary.rows()).any(|r| !c.data.json_at(r).is_null()))
        })
        .collect();
    let mut header: Vec<String> = grid.iter().map(|c| c.name.clone()).collect();
    header.extend(["jobs", "failed", "success", "95% CI"].map(String::from));
    for m in &metrics {
        header.push(format!("{m} p50"));
        header.push("p95".into());
    }
    let at = |name: &str, row: usize| column(name).map_or(Value::Null, |c| c.data.json_at(row));
    let text = |v: Value| crate::output::cell_text(&v);
    let mut lines = vec![header];
    for row in 0..summary.rows() {
        let mut line: Vec<String> = grid.iter().map(|c| text(c.data.json_at(row))).collect();
        line.push(text(at("jobs", row)));
        line.push(text(at("failed", row)));
        line.push(text(at("success_rate", row)));
        line.push(format!(
            "[{}, {}]",
            text(at("success_rate_ci95_low", row)),
            text(at("success_rate_ci95_high", row))
        ));
        for m in &metrics {
            line.push(text(at(&format!("{m}_p50"), row)));
            line.push(text(at(&format!("{m}_p95"), row)));
        }
        lines.push(line);
    }
    crate::output::aligned(&lines)
}

/// A table file's format, by its extension.
fn table_format(path: &Path) -> Result<TableFormat, CliError> {
    match path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
        .as_deref()
    {
        Some("parquet") => Ok(TableFormat::Parquet),
        Some("json") => Ok(TableFormat::Json),
        _ => Err(CliError::Usage(format!(
            "{}: must end in .json or .parquet",
            path.display()
        ))),
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum TableFormat {
    Parquet,
    Json,
}

fn failed(path: &Path) -> impl Fn(&dyn std::fmt::Display) -> CliError + '_ {
    move |e| CliError::Failed(format!("{}: {e}", path.display()))
}

/// Writes a table as `.parquet` or `.json` (by the extension).
pub(super) fn write_table(table: Table, path: &Path) -> Result<(), CliError> {
    let bytes = match table_format(path)? {
        TableFormat::Parquet => table.to_parquet().map_err(|e| failed(path)(&e))?,
        TableFormat::Json => serde_json::to_vec(&table.to_json()).map_err(|e| failed(path)(&e))?,
    };
    std::fs::write(path, bytes).map_err(|e| failed(path)(&e))
}

/// Writes the metrics table by the writer the service streams with: the same bytes.
pub(super) fn write_metrics<'a>(
    path: &Path,
    labels: Vec<LabelColumn>,
    meta: &[(String, String)],
    rows: impl Iterator<Item = StudyRow<'a>>,
) -> Result<(), CliError> {
    let format = table_format(path)?;
    let fail = failed(path);
    let parquet = |out: std::fs::File| -> Result<std::fs::File, StreamError> {
        let mut table = MetricsWriter::new(out, labels, meta)?;
        for row in rows {
            table.push(row)?;
        }
        table.finish()
    };
    let file = std::fs::File::create(path).map_err(|e| fail(&e))?;
    match format {
        TableFormat::Parquet => parquet(file).map(drop).map_err(|e| fail(&e)),
        TableFormat::Json => {
            let spool = parquet(spool_file().map_err(|e| fail(&e))?).map_err(|e| fail(&e))?;
            let mut out = std::io::BufWriter::new(file);
            write_table_json(spool, &mut out).map_err(|e| fail(&e))?;
            out.flush().map_err(|e| fail(&e))
        }
    }
}
