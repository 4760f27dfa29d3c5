//! The tables of a study, built row by row from any source (the store's pages of a
//! batch's jobs, or `quadsim batch`'s own runs), so the service and the CLI write the same
//! table: the metrics (one row per job: its drawn and swept values, state, outcome and
//! summary metrics) and the aggregates (one row per grid cell).
//!
//! Aggregates, per cell (one combination of swept values; the whole study without a
//! grid): job counts by state and by outcome; the success rate, a success being a run
//! that ended `completed` or `goal_reached`, over the runs that ended (a job that failed
//! before running, or was cancelled, is counted but is not a trial), with its 95 % Wilson
//! score interval (Wilson 1927; Brown, Cai & DasGupta 2001 recommend it over the Wald
//! interval at small n or extreme rates); and for every summary metric the count, mean,
//! standard deviation (n − 1), min, p5, p50, p95 and max over the cell's successful runs
//! (a diverged run's 10⁵ m error would swamp every mean; its count is in the outcome
//! columns). Quantiles interpolate linearly between order statistics (Hyndman & Fan's
//! type 7, the default of pandas and NumPy).
//!
//! Memory: the metrics table is written a row group at a time ([`MetricsWriter`]), flat in
//! the study's size. The aggregates hold one f64 per successful run and metric for the
//! quantiles: 13 metrics are 104 bytes a run, ≤ 11 MB at the batch cap of 10⁵ jobs. That
//! is not flat, and it is chosen: exact quantiles need every value in memory or several
//! passes over the data (Munro & Paterson 1980: p passes need Ω(n^(1/p)) memory), and a
//! sketch's p5/p95 would differ from what pandas computes from the metrics table.

use std::collections::BTreeMap;
use std::io::Write;
use std::sync::Arc;

use arrow_array::{ArrayRef, Float64Array, Int64Array, RecordBatch, StringArray};
use arrow_schema::{DataType, Field, SchemaRef};
use parquet::arrow::ArrowWriter;
use serde_json::{Map, Value};

use quadsim_core::Outcome;

use super::stream::StreamError;
use super::summary::{metric_value, table_metrics};
use super::tables::{ColumnData, Table, TableColumn, json_field, table_layout, unit_field};

/// One job of a study as the tables see it.
#[derive(Clone, Copy, Debug)]
pub struct StudyRow<'a> {
    /// The job's id (none for `quadsim batch`, which has no store).
    pub job_id: Option<&'a str>,
    /// Its state: `queued`, `running`, `succeeded`, `failed`, `cancelled`.
    pub state: &'a str,
    /// Its run's outcome, once succeeded.
    pub outcome: Option<&'a str>,
    /// The values that made it, by path (and `draw`, `index`).
    pub label: &'a Map<String, Value>,
    /// Its summary JSON, once succeeded.
    pub summary: Option<&'a Value>,
}

/// The metrics of a row, in [`metric_names`]' order.
fn metric_values(summary: Option<&Value>) -> Vec<Option<f64>> {
    let m = summary.map(|s| &s["metrics"]);
    metric_names()
        .map(|name| m.and_then(|m| metric_value(m, name).as_f64()))
        .collect()
}

/// The metric column names: every table metric.
fn metric_names() -> impl Iterator<Item = &'static str> {
    table_metrics().map(|(n, _)| n)
}

/// Units by name suffix, the longest first (`_m_s2` before `_m_s` before `_s`): this
/// project spells a quantity's unit at the end of its name.
const UNIT_SUFFIXES: &[(&str, &str)] = &[
    ("_kg_m2", "kg m^2"),
    ("_nm_s2", "N m s^2"),
    ("_n_s2", "N s^2"),
    ("_rad_s2", "rad/s^2"),
    ("_m_s2", "m/s^2"),
    ("_rad_s", "rad/s"),
    ("_m_s", "m/s"),
    ("_nm", "N m"),
    ("_kg", "kg"),
    ("_hz", "Hz"),
    ("_rad", "rad"),
    ("_m", "m"),
    ("_s", "s"),
    ("_n", "N"),
];

/// The unit of a metric, from its name's suffix.
pub fn unit_of_metric(name: &str) -> Option<String> {
    if name == "control_effort" {
        return Some("N^2 m^2 s".to_string());
    }
    UNIT_SUFFIXES
        .iter()
        .find(|(suffix, _)| name.ends_with(suffix))
        .map(|(_, unit)| unit.to_string())
}

/// The unit of a swept or drawn path, from its last field's name (`vehicle.mass_kg`: kg;
/// `initial.position_m.0`, a component: m; `controller.kp`: none).
pub fn unit_of_path(path: &str) -> Option<String> {
    let path = match path.rsplit_once('.') {
        Some((head, i)) if !i.is_empty() && i.bytes().all(|b| b.is_ascii_digit()) => head,
        _ => path,
    };
    let field = path.rsplit(['.', ']']).next().unwrap_or(path);
    unit_of_metric(field)
}

/// Metrics that count (steps): Int64 columns of the metrics table.
fn counts(name: &str) -> bool {
    name.ends_with("steps")
}

/// A label's values as one column, of the kind that holds them all.
fn value_column(name: &str, values: Vec<Option<Value>>) -> TableColumn {
    let kind = LabelKind::of(values.iter().flatten());
    TableColumn {
        name: name.to_string(),
        unit: unit_of_path(name),
        data: label_data(kind, values.iter().map(Option::as_ref)),
        json_text: kind == LabelKind::Json,
    }
}

/// Label values as a column of `kind`.
fn label_data<'a>(kind: LabelKind, values: impl Iterator<Item = Option<&'a Value>>) -> ColumnData {
    match kind {
        LabelKind::Integer => {
            ColumnData::Integer(values.map(|v| v.and_then(Value::as_i64)).collect())
        }
        LabelKind::Number => {
            ColumnData::Number(values.map(|v| v.and_then(Value::as_f64)).collect())
        }
        LabelKind::Text => ColumnData::Text(
            values
                .map(|v| v.and_then(Value::as_str).map(str::to_string))
                .collect(),
        ),
        LabelKind::Json => ColumnData::Text(values.map(|v| v.map(Value::to_string)).collect()),
    }
}

/// What a label column of the metrics table holds, known before any row from the
/// values it can take.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LabelKind {
    /// An index (`draw`, `index`): Int64.
    Integer,
    /// Numbers (a swept gain, a drawn mass): Float64, whatever the JSON's spelling.
    Number,
    /// Strings (a swept controller type): Utf8, the strings themselves.
    Text,
    /// Anything else (a swept whole controller, a mixed list): Utf8 of each value's JSON,
    /// the field marked `quadsim.encoding: json` (the JSON table's `encodings`).
    Json,
}

impl LabelKind {
    /// The kind that holds every one of `values` (none: numbers).
    pub fn of<'a>(values: impl IntoIterator<Item = &'a Value>) -> LabelKind {
        let (mut numbers, mut strings) = (true, true);
        for v in values {
            numbers &= v.is_number();
            strings &= v.is_string();
        }
        if numbers {
            LabelKind::Number
        } else if strings {
            LabelKind::Text
        } else {
            LabelKind::Json
        }
    }

    fn data_type(self) -> DataType {
        match self {
            LabelKind::Integer => DataType::Int64,
            LabelKind::Number => DataType::Float64,
            LabelKind::Text | LabelKind::Json => DataType::Utf8,
        }
    }
}

/// A label column of the metrics table, known before any row: a swept or drawn path (or
/// `draw`, `index`), and what it holds.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct LabelColumn {
    /// The path, or `draw`, `index`.
    pub path: String,
    /// What its values are.
    pub kind: LabelKind,
}

/// Rows per record batch and row group of the metrics table: 8 192 rows of a 10-path
/// study's 28 columns are ≈ 2 MB before encoding, the most the writer holds.
const METRICS_BATCH_ROWS: usize = 8192;

/// The metrics table (one row per job: `job_id`, `state`, `outcome`, the label columns in
/// path order, the metrics), written as Parquet to `W` a row group at a time, so memory
/// is one row group whatever the study's size. Its columns are fixed before the first row
/// (by the study's document), so a table read while the batch runs has the same schema
/// as the finished one.
pub struct MetricsWriter<W: Write + Send> {
    schema: SchemaRef,
    labels: Vec<LabelColumn>,
    writer: ArrowWriter<W>,
    job_id: Vec<Option<String>>,
    state: Vec<String>,
    outcome: Vec<Option<String>>,
    label_values: Vec<Vec<Option<Value>>>,
    metrics: Vec<Vec<Option<f64>>>,
}

impl<W: Write + Send> MetricsWriter<W> {
    /// A writer of a table with these label columns and file-level `metadata`.
    pub fn new(
        out: W,
        mut labels: Vec<LabelColumn>,
        metadata: &[(String, String)],
    ) -> Result<MetricsWriter<W>, StreamError> {
        labels.sort_by(|a, b| a.path.cmp(&b.path));
        labels.dedup_by(|a, b| a.path == b.path);
        let mut fields = vec![
            Field::new("job_id", DataType::Utf8, true),
            Field::new("state", DataType::Utf8, false),
            Field::new("outcome", DataType::Utf8, true),
        ];
        for l in &labels {
            let field = unit_field(&l.path, l.kind.data_type(), true, unit_of_path(&l.path));
            fields.push(if l.kind == LabelKind::Json {
                json_field(field)
            } else {
                field
            });
        }
        for name in metric_names() {
            let ty = if counts(name) {
                DataType::Int64
            } else {
                DataType::Float64
            };
            fields.push(unit_field(name, ty, true, unit_of_metric(name)));
        }
        let (schema, props) = table_layout(fields, metadata);
        let props = props
            .set_max_row_group_row_count(Some(METRICS_BATCH_ROWS))
            .build();
        let writer = ArrowWriter::try_new(out, Arc::clone(&schema), Some(props))?;
        Ok(MetricsWriter {
            schema,
            label_values: vec![Vec::new(); labels.len()],
            labels,
            writer,
            job_id: Vec::new(),
            state: Vec::new(),
            outcome: Vec::new(),
            metrics: vec![Vec::new(); metric_names().count()],
        })
    }

    /// Adds a job (in the study's order); writes a row group when one is full.
    pub fn push(&mut self, row: StudyRow<'_>) -> Result<(), StreamError> {
        self.job_id.push(row.job_id.map(str::to_string));
        self.state.push(row.state.to_string());
        self.outcome.push(row.outcome.map(str::to_string));
        for (l, values) in self.labels.iter().zip(&mut self.label_values) {
            values.push(row.label.get(&l.path).cloned());
        }
        for (column, v) in self.metrics.iter_mut().zip(metric_values(row.summary)) {
            column.push(v);
        }
        if self.state.len() >= METRICS_BATCH_ROWS {
            self.write_batch()?;
        }
        Ok(())
    }

    fn write_batch(&mut self) -> Result<(), StreamError> {
        if self.state.is_empty() {
            return Ok(());
        }
        let mut arrays: Vec<ArrayRef> = vec![
            Arc::new(StringArray::from(std::mem::take(&mut self.job_id))),
            Arc::new(StringArray::from(std::mem::take(&mut self.state))),
            Arc::new(StringArray::from(std::mem::take(&mut self.outcome))),
        ];
        for (l, values) in self.labels.iter().zip(&mut self.label_values) {
            let values = std::mem::take(values);
            arrays.push(label_data(l.kind, values.iter().map(Option::as_ref)).to_array());
        }
        for (column, name) in self.metrics.iter_mut().zip(metric_names()) {
            let column = std::mem::take(column);
            arrays.push(if counts(name) {
                // A count is exact in f64 (it is below 2⁵³) and comes back so.
                Arc::new(Int64Array::from_iter(
                    column.into_iter().map(|x| x.map(|x| x as i64)),
                ))
            } else {
                Arc::new(Float64Array::from(column))
            });
        }
        let batch = RecordBatch::try_new(Arc::clone(&self.schema), arrays)?;
        self.writer.write(&batch)?;
        Ok(())
    }

    /// Writes the last rows and the footer; the output.
    pub fn finish(mut self) -> Result<W, StreamError> {
        self.write_batch()?;
        Ok(self.writer.into_inner()?)
    }
}

/// One grid cell's counts and successful runs' metrics.
#[derive(Debug)]
struct Cell {
    values: Vec<Option<Value>>,
    jobs: u64,
    unfinished: u64,
    failed: u64,
    cancelled: u64,
    outcomes: [u64; Outcome::ALL.len()],
    metrics: Vec<Vec<f64>>,
}

/// The aggregates, a row at a time.
#[derive(Debug)]
pub struct Aggregates {
    grid: Vec<String>,
    cells: Vec<Cell>,
    index: BTreeMap<String, usize>,
}

/// Whether an outcome counts as a success.
fn success(outcome: &str) -> bool {
    outcome == Outcome::Completed.name() || outcome == Outcome::GoalReached.name()
}

/// The 95 % Wilson score interval of `s` successes in `n` trials.
pub fn wilson_95(s: u64, n: u64) -> Option<(f64, f64)> {
    if n == 0 {
        return None;
    }
    // Φ⁻¹(0.975).
    let z = 1.959_963_984_540_054_f64;
    let (n, p) = (n as f64, s as f64 / n as f64);
    let denom = 1.0 + z * z / n;
    let centre = (p + z * z / (2.0 * n)) / denom;
    let half = z * (p * (1.0 - p) / n + z * z / (4.0 * n * n)).sqrt() / denom;
    Some(((centre - half).max(0.0), (centre + half).min(1.0)))
}

/// The `q` quantile of sorted `xs` (type 7: linear between order statistics).
pub fn quantile(xs: &[f64], q: f64) -> Option<f64> {
    let last = xs.len().checked_sub(1)?;
    let h = last as f64 * q;
    let lo = h.floor() as usize;
    let hi = (lo + 1).min(last);
    Some(xs[lo] + (h - lo as f64) * (xs[hi] - xs[lo]))
}

/// The statistics of each metric, in column order.
const STATS: [&str; 8] = ["count", "mean", "std", "min", "p5", "p50", "p95", "max"];

fn stats(xs: &mut [f64]) -> [Option<f64>; 8] {
    xs.sort_by(f64::total_cmp);
    let n = xs.len();
    if n == 0 {
        return [Some(0.0), None, None, None, None, None, None, None];
    }
    let mean = xs.iter().sum::<f64>() / n as f64;
    let std = (n > 1)
        .then(|| (xs.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / (n - 1) as f64).sqrt());
    [
        Some(n as f64),
        Some(mean),
        std,
        Some(xs[0]),
        quantile(xs, 0.05),
        quantile(xs, 0.5),
        quantile(xs, 0.95),
        Some(xs[n - 1]),
    ]
}

impl Aggregates {
    /// Cells keyed by the values of `grid` (the swept paths; none: one cell).
    pub fn new(grid: Vec<String>) -> Aggregates {
        Aggregates {
            grid,
            cells: Vec::new(),
            index: BTreeMap::new(),
        }
    }

    /// Adds a job to its cell.
    pub fn push(&mut self, row: StudyRow<'_>) {
        let values: Vec<Option<Value>> = self
            .grid
            .iter()
            .map(|p| row.label.get(p).cloned())
            .collect();
        let key = Value::Array(
            values
                .iter()
                .map(|v| v.clone().unwrap_or(Value::Null))
                .collect(),
        )
        .to_string();
        let at = *self.index.entry(key).or_insert_with(|| {
            self.cells.push(Cell {
                values,
                jobs: 0,
                unfinished: 0,
                failed: 0,
                cancelled: 0,
                outcomes: [0; Outcome::ALL.len()],
                metrics: vec![Vec::new(); metric_names().count()],
            });
            self.cells.len() - 1
        });
        let cell = &mut self.cells[at];
        cell.jobs += 1;
        match row.state {
            "succeeded" => {
                let outcome = row.outcome.unwrap_or("");
                if let Some(i) = Outcome::ALL.iter().position(|o| o.name() == outcome) {
                    cell.outcomes[i] += 1;
                }
                if success(outcome) {
                    for (slot, v) in cell.metrics.iter_mut().zip(metric_values(row.summary)) {
                        if let Some(x) = v.filter(|x| x.is_finite()) {
                            slot.push(x);
                        }
                    }
                }
            }
            "failed" => cell.failed += 1,
            "cancelled" => cell.cancelled += 1,
            _ => cell.unfinished += 1,
        }
    }

    /// One row per cell, in the order cells were first seen (the grid's order).
    pub fn into_table(self, metadata: Vec<(String, String)>) -> Table {
        let cells = self.cells;
        let mut columns = Vec::new();
        for (i, path) in self.grid.iter().enumerate() {
            columns.push(value_column(
                path,
                cells.iter().map(|c| c.values[i].clone()).collect(),
            ));
        }
        let count = |name: String, f: &dyn Fn(&Cell) -> u64| TableColumn {
            name,
            unit: None,
            data: ColumnData::Integer(cells.iter().map(|c| i64::try_from(f(c)).ok()).collect()),
            json_text: false,
        };
        columns.push(count("jobs".into(), &|c| c.jobs));
        columns.push(count("unfinished".into(), &|c| c.unfinished));
        columns.push(count("failed".into(), &|c| c.failed));
        columns.push(count("cancelled".into(), &|c| c.cancelled));
        for (i, o) in Outcome::ALL.iter().enumerate() {
            columns.push(count(format!("outcome_{}", o.name()), &|c| c.outcomes[i]));
        }
        let ran = |c: &Cell| c.outcomes.iter().sum::<u64>();
        let successes = |c: &Cell| {
            Outcome::ALL
                .iter()
                .zip(c.outcomes)
                .filter(|(o, _)| success(o.name()))
                .map(|(_, n)| n)
                .sum::<u64>()
        };
        columns.push(count("ran".into(), &ran));
        columns.push(count("successes".into(), &successes));
        let number = |name: &str, v: Vec<Option<f64>>| TableColumn {
            name: name.to_string(),
            unit: None,
            data: ColumnData::Number(v),
            json_text: false,
        };
        let rates: Vec<Option<f64>> = cells
            .iter()
            .map(|c| (ran(c) > 0).then(|| successes(c) as f64 / ran(c) as f64))
            .collect();
        let intervals: Vec<Option<(f64, f64)>> = cells
            .iter()
            .map(|c| wilson_95(successes(c), ran(c)))
            .collect();
        columns.push(number("success_rate", rates));
        columns.push(number(
            "success_rate_ci95_low",
            intervals.iter().map(|i| i.map(|x| x.0)).collect(),
        ));
        columns.push(number(
            "success_rate_ci95_high",
            intervals.iter().map(|i| i.map(|x| x.1)).collect(),
        ));
        let mut per_cell: Vec<Vec<[Option<f64>; 8]>> = cells
            .into_iter()
            .map(|c| c.metrics.into_iter().map(|mut xs| stats(&mut xs)).collect())
            .collect();
        for (m, name) in metric_names().enumerate() {
            for (s, stat) in STATS.iter().enumerate() {
                let values = per_cell.iter_mut().map(|c| c[m][s]);
                columns.push(TableColumn {
                    name: format!("{name}_{stat}"),
                    unit: if *stat == "count" {
                        None
                    } else {
                        unit_of_metric(name)
                    },
                    data: if *stat == "count" {
                        ColumnData::Integer(values.map(|x| x.map(|x| x as i64)).collect())
                    } else {
                        ColumnData::Number(values.collect())
                    },
                    json_text: false,
                });
            }
        }
        Table { columns, metadata }
    }
}

/// The aggregates in long form: one row per cell and statistic (`cell`, the swept values,
/// `metric`, `stat`, `value`, `unit`), what `pandas.melt` would make of the wide table,
/// so a plot over metrics or a join on (`metric`, `stat`) needs no column-name parsing.
/// A metric's statistic is (`position_error_max_m`, `p95`); a count or a rate is itself
/// with `stat` `value` (`jobs`, `success_rate_ci95_low`).
pub fn long_form(wide: &Table) -> Table {
    let grid: Vec<&TableColumn> = wide
        .columns
        .iter()
        .take_while(|c| c.name != "jobs")
        .collect();
    let rest = &wide.columns[grid.len()..];
    let split = |name: &str| -> (String, &'static str) {
        for stat in STATS {
            if let Some(metric) = name.strip_suffix(stat).and_then(|m| m.strip_suffix('_'))
                && metric_names().any(|n| n == metric)
            {
                return (metric.to_string(), stat);
            }
        }
        (name.to_string(), "value")
    };
    let named: Vec<(String, &'static str)> = rest.iter().map(|c| split(&c.name)).collect();
    let (mut cell, mut metric, mut stat, mut value, mut unit) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut grid_values: Vec<Vec<Value>> = vec![Vec::new(); grid.len()];
    for row in 0..wide.rows() {
        for (c, (m, st)) in rest.iter().zip(&named) {
            cell.push(Some(row as i64));
            for (g, values) in grid.iter().zip(&mut grid_values) {
                values.push(g.data.json_at(row));
            }
            metric.push(Some(m.clone()));
            stat.push(Some(st.to_string()));
            value.push(c.data.json_at(row).as_f64());
            unit.push(c.unit.clone());
        }
    }
    let mut columns = vec![TableColumn {
        name: "cell".into(),
        unit: None,
        data: ColumnData::Integer(cell),
        json_text: false,
    }];
    for (g, values) in grid.iter().zip(grid_values) {
        let kind = LabelKind::of(values.iter().filter(|v| !v.is_null()));
        columns.push(TableColumn {
            name: g.name.clone(),
            unit: g.unit.clone(),
            data: label_data(kind, values.iter().map(|v| (!v.is_null()).then_some(v))),
            json_text: g.json_text,
        });
    }
    let text = |name: &str, v: Vec<Option<String>>| TableColumn {
        name: name.into(),
        unit: None,
        data: ColumnData::Text(v),
        json_text: false,
    };
    columns.push(text("metric", metric));
    columns.push(text("stat", stat));
    columns.push(TableColumn {
        name: "value".into(),
        unit: None,
        data: ColumnData::Number(value),
        json_text: false,
    });
    columns.push(text("unit", unit));
    Table {
        columns,
        metadata: wide.metadata.clone(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_metrics_table_streams_in_row_groups_and_its_json_has_every_row_in_order() {
        let n = 2 * METRICS_BATCH_ROWS + 5;
        let labels = vec![
            LabelColumn {
                path: "vehicle.mass_kg".into(),
                kind: LabelKind::Number,
            },
            LabelColumn {
                path: "controller.type".into(),
                kind: LabelKind::Text,
            },
            LabelColumn {
                path: "controller".into(),
                kind: LabelKind::Json,
            },
            LabelColumn {
                path: "draw".into(),
                kind: LabelKind::Integer,
            },
        ];
        let meta = [("quadsim.batch".to_string(), "b".to_string())];
        let mut w = MetricsWriter::new(Vec::new(), labels, &meta).unwrap();
        let mut sizes = Vec::new();
        for i in 0..n {
            let label = Map::from_iter([
                (
                    "vehicle.mass_kg".to_string(),
                    serde_json::json!(i as f64 * 0.5),
                ),
                (
                    "controller.type".to_string(),
                    serde_json::json!("geometric"),
                ),
                (
                    "controller".to_string(),
                    serde_json::json!({"type": "geometric", "kx": [i, 1, 1]}),
                ),
                ("draw".to_string(), serde_json::json!(i)),
            ]);
            let summary =
                serde_json::json!({"metrics": {"steps": i, "torque_max_nm": [1.0, 2.0, i]}});
            let id = format!("j{i}");
            w.push(StudyRow {
                job_id: Some(&id),
                state: if i % 3 == 0 { "queued" } else { "succeeded" },
                outcome: (i % 3 != 0).then_some("completed"),
                label: &label,
                summary: (i % 3 != 0).then_some(&summary),
            })
            .unwrap();
            sizes.push(w.writer.bytes_written());
        }
        // Row groups leave the writer as they fill: its output grows before the end.
        assert!(
            sizes[METRICS_BATCH_ROWS] > sizes[METRICS_BATCH_ROWS - 2],
            "{sizes:?}"
        );
        let bytes = w.finish().unwrap();
        let reader =
            parquet::file::reader::SerializedFileReader::new(bytes::Bytes::from(bytes.clone()))
                .unwrap();
        use parquet::file::reader::FileReader;
        assert_eq!(reader.metadata().num_row_groups(), 3);

        let mut json = Vec::new();
        crate::output::write_table_json(bytes::Bytes::from(bytes), &mut json).unwrap();
        let doc: Value = serde_json::from_slice(&json).unwrap();
        assert_eq!(doc["rows"], n);
        let order: Vec<&str> = doc["column_order"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_str().unwrap())
            .collect();
        assert_eq!(
            order[..7],
            [
                "job_id",
                "state",
                "outcome",
                "controller",
                "controller.type",
                "draw",
                "vehicle.mass_kg"
            ]
        );
        let col = |name: &str| doc["columns"][name].as_array().unwrap().clone();
        let (ids, mass, kind, steps, tz) = (
            col("job_id"),
            col("vehicle.mass_kg"),
            col("controller.type"),
            col("steps"),
            col("torque_max_z_nm"),
        );
        for i in [0, 1, METRICS_BATCH_ROWS, n - 1] {
            assert_eq!(ids[i], format!("j{i}"));
            assert_eq!(mass[i].as_f64(), Some(i as f64 * 0.5));
            // A string is itself; an object its JSON, marked as such; an index an integer.
            assert_eq!(kind[i], "geometric");
            let controller: Value =
                serde_json::from_str(col("controller")[i].as_str().unwrap()).unwrap();
            assert_eq!(controller["kx"][0], i);
            assert_eq!(col("draw")[i], serde_json::json!(i));
            if i % 3 == 0 {
                assert!(steps[i].is_null() && tz[i].is_null());
            } else {
                assert_eq!(steps[i], serde_json::json!(i));
                assert_eq!(tz[i].as_f64(), Some(i as f64));
            }
        }
        assert_eq!(doc["units"]["torque_max_z_nm"], "N m");
        assert_eq!(doc["units"]["vehicle.mass_kg"], "kg");
        assert_eq!(doc["encodings"], serde_json::json!({"controller": "json"}));
    }

    #[test]
    fn the_long_form_holds_every_value_of_the_wide_table_once() {
        let mut a = Aggregates::new(vec!["controller.kp".into()]);
        for (kp, err) in [(4.0, 0.5), (4.0, 0.25), (16.0, 0.125)] {
            let label = Map::from_iter([("controller.kp".to_string(), serde_json::json!(kp))]);
            let summary =
                serde_json::json!({"metrics": {"position_error_max_m": err, "steps": 10}});
            a.push(StudyRow {
                job_id: None,
                state: "succeeded",
                outcome: Some("completed"),
                label: &label,
                summary: Some(&summary),
            });
        }
        let wide = a.into_table(Vec::new());
        let long = long_form(&wide).to_json();
        let per_cell = wide.columns.len() - 1;
        assert_eq!(long["rows"], 2 * per_cell);
        let col = |n: &str| long["columns"][n].as_array().unwrap().clone();
        let at = |kp: f64, metric: &str, stat: &str| {
            let rows: Vec<usize> = (0..2 * per_cell)
                .filter(|&i| {
                    col("controller.kp")[i].as_f64() == Some(kp)
                        && col("metric")[i] == metric
                        && col("stat")[i] == stat
                })
                .collect();
            assert_eq!(rows.len(), 1, "{kp} {metric} {stat}");
            (col("value")[rows[0]].clone(), col("unit")[rows[0]].clone())
        };
        assert_eq!(
            at(4.0, "position_error_max_m", "max"),
            (serde_json::json!(0.5), serde_json::json!("m"))
        );
        assert_eq!(
            at(4.0, "position_error_max_m", "count").0,
            serde_json::json!(2.0)
        );
        assert_eq!(at(16.0, "jobs", "value").0, serde_json::json!(1.0));
        assert_eq!(at(16.0, "success_rate", "value").0, serde_json::json!(1.0));
        assert_eq!(col("cell")[0], 0);
    }

    #[test]
    fn a_path_has_the_unit_its_last_field_names() {
        assert_eq!(unit_of_path("vehicle.mass_kg").as_deref(), Some("kg"));
        assert_eq!(unit_of_path("initial.position_m.0").as_deref(), Some("m"));
        assert_eq!(unit_of_path("obstacles[0].radius_m").as_deref(), Some("m"));
        assert_eq!(
            unit_of_path("vehicle.inertia_kg_m2.2").as_deref(),
            Some("kg m^2")
        );
        assert_eq!(unit_of_path("wind.mean_m_s.1").as_deref(), Some("m/s"));
        assert_eq!(unit_of_path("controller.kp"), None);
        assert_eq!(unit_of_path("draw"), None);
    }

    #[test]
    fn the_wilson_interval_matches_its_published_values() {
        // Brown, Cai & DasGupta (2001), and the closed form at the extremes.
        let (lo, hi) = wilson_95(0, 10).unwrap();
        assert!(
            lo.abs() < 1e-15 && (hi - 0.277_532_799_862_889_7).abs() < 1e-12,
            "{hi}"
        );
        let (lo, hi) = wilson_95(5, 10).unwrap();
        assert!(
            (lo - 0.236_593_090_512_564_3).abs() < 1e-12
                && (hi - 0.763_406_909_487_435_8).abs() < 1e-12
        );
        assert!(wilson_95(0, 0).is_none());
    }

    #[test]
    fn quantiles_interpolate_like_numpy() {
        let xs = [1.0, 2.0, 3.0, 4.0];
        assert_eq!(quantile(&xs, 0.5).map(f64::to_bits), Some(2.5f64.to_bits()));
        // numpy.quantile([1, 2, 3, 4], 0.05) = 1.15.
        assert!((quantile(&xs, 0.05).unwrap() - 1.15).abs() < 1e-12);
        assert_eq!(
            quantile(&[7.0], 0.95).map(f64::to_bits),
            Some(7f64.to_bits())
        );
        assert!(quantile(&[], 0.5).is_none());
    }
}
