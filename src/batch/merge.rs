//! Shards of a study and `quadsim batch merge`: a study's children split into N
//! deterministic slices, each run by `quadsim batch --shard K/N` in a process of its own
//! (a Kubernetes Indexed Job's pod, a Slurm array task), and the summary made from the
//! parts' metrics tables afterwards.
//!
//! A part is an ordinary metrics table (Parquet, one schema for every shard of a study,
//! since its columns are fixed by the document), so the parts read as one dataset in
//! pyarrow, polars or DuckDB. Merging reads them back in shard order, row by row, into the
//! same [`Aggregates`] a whole run feeds: a metric is the f64 the child's summary held,
//! and a count comes back exact, so the merged summary is the whole study's, cell for cell
//! and bit for bit (tested). Memory: one row group of a part at a time, and the
//! aggregates' values (see [`crate::output::study`]).

use std::fmt;
use std::path::PathBuf;

use arrow_array::{Array, Float64Array, Int64Array, RecordBatch, StringArray};
use clap::Args;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use serde_json::{Map, Value, json};

use super::tables::{render_cells, write_metrics, write_table};
use crate::cli::error::CliError;
use crate::output::{
    Aggregates, ENCODING_KEY, JSON_ENCODING, LabelColumn, LabelKind, StudyRow, TORQUE_COLUMNS,
    long_form, table_metrics,
};

/// The metrics table's metadata key for the study's swept paths (a JSON list).
pub(super) const GRID_KEY: &str = "quadsim.grid";
/// The metrics table's metadata key for the shard a part holds (`K/N`).
pub(super) const SHARD_KEY: &str = "quadsim.shard";

/// Slice `index` of `count` of a study.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    /// K, from 0.
    pub index: usize,
    /// N, at least 1.
    pub count: usize,
}

impl Shard {
    /// `K/N` with 0 ≤ K < N.
    pub fn parse(s: &str) -> Result<Shard, String> {
        let bad = || {
            format!(
                "`{s}`: give K/N with 0 ≤ K < N (K from 0, as a Kubernetes Indexed Job's index)"
            )
        };
        let (k, n) = s.split_once('/').ok_or_else(bad)?;
        let (index, count): (usize, usize) = (
            k.trim().parse().map_err(|_| bad())?,
            n.trim().parse().map_err(|_| bad())?,
        );
        if index >= count {
            return Err(bad());
        }
        Ok(Shard { index, count })
    }

    /// The children of a study of `len` this shard runs: ⌊K·len/N⌋ to ⌊(K+1)·len/N⌋ − 1
    /// (contiguous, sizes within one of each other, every child in exactly one shard).
    pub fn range(self, len: usize) -> std::ops::Range<usize> {
        let at = |k: usize| (k as u128 * len as u128 / self.count as u128) as usize;
        at(self.index)..at(self.index + 1)
    }
}

impl fmt::Display for Shard {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// `quadsim batch merge`.
#[derive(Debug, Args)]
pub struct MergeArgs {
    /// The parts: each shard's `--metrics` Parquet, in any order; every shard of the study
    /// once.
    #[arg(required = true)]
    pub parts: Vec<PathBuf>,
    /// Write the study's aggregates here: `.parquet` or `.json`.
    #[arg(long, value_name = "FILE")]
    pub summary: Option<PathBuf>,
    /// Write them in long form here.
    #[arg(long, value_name = "FILE")]
    pub summary_long: Option<PathBuf>,
    /// Write the whole metrics table here (the parts in order, one table).
    #[arg(long, value_name = "FILE")]
    pub metrics: Option<PathBuf>,
}

/// One part, opened: its shard, its study's grid and its file.
struct Part {
    path: PathBuf,
    shard: Shard,
    grid: Vec<String>,
    name: String,
}

fn open(
    path: &PathBuf,
) -> Result<(Part, ParquetRecordBatchReaderBuilder<std::fs::File>), CliError> {
    let fail = |m: String| CliError::Usage(format!("{}: {m}", path.display()));
    let file = std::fs::File::open(path).map_err(|e| fail(format!("cannot read: {e}")))?;
    let builder = ParquetRecordBatchReaderBuilder::try_new(file)
        .map_err(|e| fail(format!("not a Parquet metrics table: {e}")))?;
    let meta = builder.schema().metadata().clone();
    let shard = meta
        .get(SHARD_KEY)
        .ok_or_else(|| {
            fail(
                "no shard in its metadata: write it with `quadsim batch --shard K/N --metrics`"
                    .into(),
            )
        })
        .and_then(|s| Shard::parse(s).map_err(fail))?;
    let grid: Vec<String> = meta
        .get(GRID_KEY)
        .and_then(|g| serde_json::from_str(g).ok())
        .ok_or_else(|| fail(format!("no `{GRID_KEY}` in its metadata")))?;
    let name = meta.get("quadsim.batch").cloned().unwrap_or_default();
    Ok((
        Part {
            path: path.clone(),
            shard,
            grid,
            name,
        },
        builder,
    ))
}

/// The label columns of a part: every column that is not the job's or a metric.
fn label_columns(schema: &arrow_schema::Schema) -> Vec<LabelColumn> {
    use arrow_schema::DataType;
    let metric = |n: &str| table_metrics().any(|(m, _)| m == n);
    schema
        .fields()
        .iter()
        .filter(|f| {
            !["job_id", "state", "outcome"].contains(&f.name().as_str()) && !metric(f.name())
        })
        .map(|f| LabelColumn {
            path: f.name().clone(),
            kind: match f.data_type() {
                DataType::Int64 => LabelKind::Integer,
                DataType::Float64 => LabelKind::Number,
                _ if f.metadata().get(ENCODING_KEY).map(String::as_str) == Some(JSON_ENCODING) => {
                    LabelKind::Json
                }
                _ => LabelKind::Text,
            },
        })
        .collect()
}

/// Row `k` of `column` as JSON (a JSON-encoded text parsed back).
fn value_at(column: &dyn Array, k: usize, json_text: bool) -> Value {
    if column.is_null(k) {
        return Value::Null;
    }
    if let Some(a) = column.as_any().downcast_ref::<Float64Array>() {
        json!(a.value(k))
    } else if let Some(a) = column.as_any().downcast_ref::<Int64Array>() {
        json!(a.value(k))
    } else if let Some(a) = column.as_any().downcast_ref::<StringArray>() {
        if json_text {
            serde_json::from_str(a.value(k)).unwrap_or(Value::Null)
        } else {
            json!(a.value(k))
        }
    } else {
        Value::Null
    }
}

/// One row of a part as the tables see a child: state, outcome, label, and a summary
/// holding its metrics (the torque maxima as the summary's vector).
struct OwnedRow {
    state: String,
    outcome: Option<String>,
    label: Map<String, Value>,
    summary: Option<Value>,
}

fn rows_of(batch: &RecordBatch, labels: &[LabelColumn]) -> Vec<OwnedRow> {
    let column = |name: &str| batch.column_by_name(name);
    let text = |name: &str, k: usize| {
        column(name).and_then(|c| value_at(c.as_ref(), k, false).as_str().map(str::to_string))
    };
    (0..batch.num_rows())
        .map(|k| {
            let state = text("state", k).unwrap_or_default();
            let label = labels
                .iter()
                .filter_map(|l| {
                    let v = value_at(column(&l.path)?.as_ref(), k, l.kind == LabelKind::Json);
                    (!v.is_null()).then(|| (l.path.clone(), v))
                })
                .collect();
            let summary = (state == "succeeded").then(|| {
                let mut metrics = Map::new();
                for (name, _) in table_metrics() {
                    if let Some(c) = column(name) {
                        metrics.insert(name.to_string(), value_at(c.as_ref(), k, false));
                    }
                }
                let torque: Vec<Value> = TORQUE_COLUMNS
                    .iter()
                    .map(|t| metrics.remove(*t).unwrap_or(Value::Null))
                    .collect();
                metrics.insert("torque_max_nm".into(), Value::Array(torque));
                json!({ "metrics": metrics })
            });
            OwnedRow {
                outcome: text("outcome", k),
                state,
                label,
                summary,
            }
        })
        .collect()
}

/// `quadsim batch merge PART… --summary FILE [--summary-long FILE] [--metrics FILE]`.
pub fn cmd_merge(args: &MergeArgs) -> Result<(), CliError> {
    let mut parts = Vec::new();
    for path in &args.parts {
        parts.push(open(path)?.0);
    }
    parts.sort_by_key(|p| p.shard.index);
    let count = parts[0].shard.count;
    let expected: Vec<usize> = (0..count).collect();
    let got: Vec<usize> = parts.iter().map(|p| p.shard.index).collect();
    if parts.iter().any(|p| p.shard.count != count) || got != expected {
        let names: Vec<String> = parts.iter().map(|p| p.shard.to_string()).collect();
        return Err(CliError::Usage(format!(
            "give every shard of one study once: got {}, want 0/{count} to {}/{count}",
            names.join(", "),
            count - 1
        )));
    }
    if parts
        .iter()
        .any(|p| p.grid != parts[0].grid || p.name != parts[0].name)
    {
        return Err(CliError::Usage(
            "the parts are of different studies (their names or grids differ)".into(),
        ));
    }
    let grid = parts[0].grid.clone();
    let name = parts[0].name.clone();
    let mut aggregates = Aggregates::new(grid.clone());
    let mut rows: Vec<OwnedRow> = Vec::new();
    let mut labels: Option<Vec<LabelColumn>> = None;
    for part in &parts {
        let (_, builder) = open(&part.path)?;
        let these = label_columns(builder.schema());
        if labels.as_ref().is_some_and(|l| *l != these) {
            return Err(CliError::Usage(format!(
                "{}: its columns differ from the first part's",
                part.path.display()
            )));
        }
        let reader = builder
            .build()
            .map_err(|e| CliError::Failed(format!("{}: {e}", part.path.display())))?;
        for batch in reader {
            let batch =
                batch.map_err(|e| CliError::Failed(format!("{}: {e}", part.path.display())))?;
            for row in rows_of(&batch, &these) {
                aggregates.push(as_study_row(&row));
                if args.metrics.is_some() {
                    rows.push(row);
                }
            }
        }
        labels = Some(these);
    }
    let meta = vec![
        ("quadsim.batch".to_string(), name),
        (GRID_KEY.to_string(), Value::from(grid).to_string()),
    ];
    if let Some(path) = &args.metrics {
        write_metrics(
            path,
            labels.unwrap_or_default(),
            &meta,
            rows.iter().map(as_study_row),
        )?;
    }
    let summary = aggregates.into_table(meta);
    if let Some(path) = &args.summary_long {
        write_table(long_form(&summary), path)?;
    }
    match &args.summary {
        Some(path) => write_table(summary, path),
        None if args.summary_long.is_none() && args.metrics.is_none() => {
            use std::io::Write;
            let _ = write!(std::io::stdout().lock(), "{}", render_cells(&summary));
            Ok(())
        }
        None => Ok(()),
    }
}

fn as_study_row(r: &OwnedRow) -> StudyRow<'_> {
    StudyRow {
        job_id: None,
        state: &r.state,
        outcome: r.outcome.as_deref(),
        label: &r.label,
        summary: r.summary.as_ref(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_cover_every_child_once_in_slices_of_near_equal_size() {
        for (len, n) in [(10, 4), (3, 4), (1_000_003, 7), (0, 2)] {
            let ranges: Vec<_> = (0..n)
                .map(|k| Shard { index: k, count: n }.range(len))
                .collect();
            assert_eq!(ranges[0].start, 0);
            assert_eq!(ranges[n - 1].end, len);
            for w in ranges.windows(2) {
                assert_eq!(w[0].end, w[1].start);
            }
            let sizes: Vec<usize> = ranges.iter().map(|r| r.len()).collect();
            assert!(
                sizes.iter().max().unwrap() - sizes.iter().min().unwrap() <= 1,
                "{sizes:?}"
            );
        }
    }

    #[test]
    fn a_shard_is_k_of_n_from_zero() {
        assert_eq!(Shard::parse("2/4"), Ok(Shard { index: 2, count: 4 }));
        for bad in ["0/0", "5/4", "4/4", "1", "-1/4", "a/b", "1/4/2"] {
            assert!(Shard::parse(bad).is_err(), "{bad}");
        }
        assert_eq!(Shard { index: 3, count: 8 }.to_string(), "3/8");
    }
}
