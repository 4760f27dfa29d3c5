//! Results written as they are read: columnar JSON and stacked Parquet from stored Parquet
//! runs, one column (JSON) or one record batch (Parquet) at a time, so memory stays flat
//! in a result's length. Before, a run of 10⁶ rows (19 MB of Parquet) became a 445 MB
//! JSON document built whole and then serialised whole: 4 GB for one request.
//!
//! The JSON is the document `serde_json` gives for the same table (keys in sorted order,
//! numbers as its shortest round-trip form, non-finite values as `null`): for a run
//! `{column_order, columns, meta, rows, summary, units}`, for stacked runs (a comparison)
//! `{column_order, columns, rows, units}` with a leading `controller` column.

use std::collections::HashMap;
use std::io::Write;
use std::sync::Arc;

use arrow_array::{Array, ArrayRef, Float64Array, Int64Array, RecordBatch, StringArray};
use arrow_schema::{DataType, Field};
use bytes::Bytes;
use parquet::arrow::ArrowWriter;
use parquet::arrow::ProjectionMask;
use parquet::arrow::arrow_reader::{
    ArrowReaderMetadata, ArrowReaderOptions, ParquetRecordBatchReaderBuilder,
};
use parquet::file::reader::ChunkReader;
use serde_json::{Map, Value, json};

use super::parquet::{ParquetError, key_values};
use super::tables::{ENCODING_KEY, table_layout, unit_field, unit_of};

/// Rows decoded at a time: 8 192 rows of one Float64 column are 64 KiB.
const BATCH_ROWS: usize = 8192;

/// Writing a streamed result failed.
#[derive(Debug, thiserror::Error)]
pub enum StreamError {
    /// Reading the stored Parquet.
    #[error(transparent)]
    Parquet(#[from] ParquetError),
    /// Writing the output (for a response: the client went away).
    #[error("write: {0}")]
    Io(#[from] std::io::Error),
}

impl From<parquet::errors::ParquetError> for StreamError {
    fn from(e: parquet::errors::ParquetError) -> StreamError {
        StreamError::Parquet(e.into())
    }
}

impl From<arrow_schema::ArrowError> for StreamError {
    fn from(e: arrow_schema::ArrowError) -> StreamError {
        StreamError::Parquet(e.into())
    }
}

/// Where a stored run's Parquet is read from: bytes in memory (a stored result) or a file
/// (the CLI's run, streamed to disk first).
pub trait ParquetSource: ChunkReader + Sized + 'static {
    /// Another handle on the same data, for one more pass over it.
    fn another(&self) -> std::io::Result<Self>;
}

impl ParquetSource for Bytes {
    fn another(&self) -> std::io::Result<Bytes> {
        Ok(self.clone())
    }
}

impl ParquetSource for std::fs::File {
    fn another(&self) -> std::io::Result<std::fs::File> {
        self.try_clone()
    }
}

/// One stored run: its Parquet source and footer, read once.
struct Part<R: ParquetSource> {
    source: R,
    meta: ArrowReaderMetadata,
    rows: usize,
}

impl<R: ParquetSource> Part<R> {
    fn open(source: R) -> Result<Part<R>, StreamError> {
        let meta = ArrowReaderMetadata::load(&source, ArrowReaderOptions::new())?;
        let rows = usize::try_from(meta.metadata().file_metadata().num_rows()).unwrap_or(0);
        Ok(Part { source, meta, rows })
    }

    fn index_of(&self, name: &str) -> Option<usize> {
        self.meta.schema().index_of(name).ok()
    }

    fn kv(&self) -> HashMap<String, String> {
        key_values(self.meta.metadata())
    }

    /// Record batches of the columns at `indices` (all columns when `None`).
    fn batches(
        &self,
        indices: Option<&[usize]>,
    ) -> Result<impl Iterator<Item = Result<RecordBatch, arrow_schema::ArrowError>>, StreamError>
    {
        let mut b = ParquetRecordBatchReaderBuilder::new_with_metadata(
            self.source.another()?,
            self.meta.clone(),
        )
        .with_batch_size(BATCH_ROWS);
        if let Some(ix) = indices {
            let mask = ProjectionMask::roots(b.parquet_schema(), ix.iter().copied());
            b = b.with_projection(mask);
        }
        Ok(b.build()?)
    }
}

fn write_number(out: &mut impl Write, x: Option<f64>) -> std::io::Result<()> {
    match x {
        Some(v) if v.is_finite() => {
            serde_json::to_writer(&mut *out, &v).map_err(std::io::Error::from)
        }
        _ => out.write_all(b"null"),
    }
}

/// Streams the values of column `name` of `part` (nulls and NaN as `null`); a part without
/// that column gives `null` for each of its rows.
fn write_column_values<R: ParquetSource>(
    out: &mut impl Write,
    part: &Part<R>,
    name: &str,
    first: &mut bool,
) -> Result<(), StreamError> {
    let mut sep = |out: &mut dyn Write| -> std::io::Result<()> {
        if !std::mem::take(first) {
            out.write_all(b",")?;
        }
        Ok(())
    };
    let Some(index) = part.index_of(name) else {
        for _ in 0..part.rows {
            sep(out)?;
            out.write_all(b"null")?;
        }
        return Ok(());
    };
    for batch in part.batches(Some(&[index]))? {
        let batch = batch?;
        let col = batch.column(0);
        if let Some(a) = col.as_any().downcast_ref::<Float64Array>() {
            for k in 0..a.len() {
                sep(out)?;
                write_number(out, (!a.is_null(k)).then(|| a.value(k)))?;
            }
        } else if let Some(a) = col.as_any().downcast_ref::<Int64Array>() {
            for k in 0..a.len() {
                sep(out)?;
                if a.is_null(k) {
                    out.write_all(b"null")?;
                } else {
                    write!(out, "{}", a.value(k))?;
                }
            }
        } else if let Some(a) = col.as_any().downcast_ref::<StringArray>() {
            for k in 0..a.len() {
                sep(out)?;
                if a.is_null(k) {
                    out.write_all(b"null")?;
                } else {
                    serde_json::to_writer(&mut *out, a.value(k)).map_err(std::io::Error::from)?;
                }
            }
        } else {
            for _ in 0..col.len() {
                sep(out)?;
                out.write_all(b"null")?;
            }
        }
    }
    Ok(())
}

/// The column names of `parts` in first-seen order.
fn column_union<R: ParquetSource>(parts: &[Part<R>]) -> Vec<String> {
    let mut names: Vec<String> = Vec::new();
    for p in parts {
        for f in p.meta.schema().fields() {
            if !names.iter().any(|n| n == f.name()) {
                names.push(f.name().clone());
            }
        }
    }
    names
}

// `write_columnar` writes this document column by column and never builds it; the type
// states its shape for the API's document, which schemathesis checks answers against.
/// A table as columnar JSON: `pandas.DataFrame(doc["columns"])[doc["column_order"]]`.
#[derive(schemars::JsonSchema)]
pub struct ColumnarDoc {
    /// The columns' names, in the table's order.
    pub column_order: Vec<String>,
    /// Each column's values by name: numbers, null where a value is absent, text for a
    /// label column (`controller`, a batch's outcome).
    pub columns: std::collections::BTreeMap<String, Vec<Cell>>,
    /// Rows in every column.
    pub rows: u64,
    /// Each column's unit by name (a column without one is absent).
    pub units: std::collections::BTreeMap<String, String>,
    /// A run's provenance: scenario, controller, engine version, seed, hash, frame (NED),
    /// Euler order (ZYX), the vehicle's mass and inertia (a run's result only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub meta: Option<Map<String, Value>>,
    /// A run's summary (a run's result only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub summary: Option<super::summary::RunSummaryDoc>,
}

/// One value of a column: a number, text, or null.
pub struct Cell;

impl schemars::JsonSchema for Cell {
    fn schema_name() -> std::borrow::Cow<'static, str> {
        "Cell".into()
    }
    fn json_schema(_: &mut schemars::SchemaGenerator) -> schemars::Schema {
        schemars::json_schema!({ "type": ["number", "string", "null"] })
    }
}

/// Writes `{"column_order": …, "columns": {…}, <tail keys>}` with the tail's keys (which
/// all sort after `columns`) in order; `labels`: a leading text column `controller`;
/// `unit`: each column's unit, by name.
fn write_columnar<R: ParquetSource>(
    out: &mut impl Write,
    parts: &[Part<R>],
    labels: Option<&[String]>,
    mut tail: Map<String, Value>,
    unit: &dyn Fn(&str) -> Option<String>,
) -> Result<(), StreamError> {
    let data = column_union(parts);
    let mut order: Vec<&str> = Vec::new();
    if labels.is_some() {
        order.push("controller");
    }
    order.extend(data.iter().map(String::as_str));
    let rows: usize = parts.iter().map(|p| p.rows).sum();
    let units: Map<String, Value> = data
        .iter()
        .filter_map(|n| unit(n).map(|u| (n.clone(), json!(u))))
        .collect();
    tail.insert("rows".into(), json!(rows));
    tail.insert("units".into(), Value::Object(units));

    out.write_all(b"{\"column_order\":")?;
    serde_json::to_writer(&mut *out, &order).map_err(std::io::Error::from)?;
    out.write_all(b",\"columns\":{")?;
    let mut sorted = order.clone();
    sorted.sort_unstable();
    for (i, name) in sorted.iter().enumerate() {
        if i > 0 {
            out.write_all(b",")?;
        }
        serde_json::to_writer(&mut *out, name).map_err(std::io::Error::from)?;
        out.write_all(b":[")?;
        let mut first = true;
        match labels {
            Some(labels) if *name == "controller" => {
                for (label, part) in labels.iter().zip(parts) {
                    let text = serde_json::to_string(label).map_err(std::io::Error::from)?;
                    for _ in 0..part.rows {
                        if !std::mem::take(&mut first) {
                            out.write_all(b",")?;
                        }
                        out.write_all(text.as_bytes())?;
                    }
                }
            }
            _ => {
                for part in parts {
                    write_column_values(out, part, name, &mut first)?;
                }
            }
        }
        out.write_all(b"]")?;
    }
    out.write_all(b"}")?;
    // serde_json's map is sorted: the tail's keys come out in order.
    for (k, v) in &tail {
        out.write_all(b",")?;
        serde_json::to_writer(&mut *out, k).map_err(std::io::Error::from)?;
        out.write_all(b":")?;
        serde_json::to_writer(&mut *out, v).map_err(std::io::Error::from)?;
    }
    out.write_all(b"}")?;
    Ok(())
}

/// The `meta` and `summary` of a run's JSON document, from its Parquet key-value metadata.
fn run_meta(kv: &HashMap<String, String>, rows: usize) -> (Value, Value) {
    let parse = |key: &str| -> Value {
        kv.get(key)
            .and_then(|s| serde_json::from_str(s).ok())
            .unwrap_or(Value::Null)
    };
    let summary = parse("quadsim.summary");
    let scenario = parse("quadsim.scenario");
    let meta = json!({
        "scenario": summary["scenario"],
        "controller": kv.get("quadsim.controller"),
        "engine_version": kv.get("quadsim.engine_version"),
        "seed": summary["seed"],
        "scenario_hash": kv.get("quadsim.scenario_hash"),
        "frame": "NED",
        "euler_order": "ZYX",
        "rows": rows,
        "vehicle": { "mass_kg": scenario["vehicle"]["mass_kg"], "inertia_kg_m2": scenario["vehicle"]["inertia_kg_m2"] },
    });
    (meta, summary)
}

/// A stored run result as the columnar JSON document `{column_order, columns, meta, rows,
/// summary, units}` (`pandas.DataFrame(doc["columns"])`), written to `out` column by
/// column.
pub fn write_run_json(
    parquet: impl ParquetSource,
    out: &mut impl Write,
) -> Result<(), StreamError> {
    let part = Part::open(parquet)?;
    let (meta, summary) = run_meta(&part.kv(), part.rows);
    let mut tail = Map::new();
    tail.insert("meta".into(), meta);
    tail.insert("summary".into(), summary);
    write_columnar(out, std::slice::from_ref(&part), None, tail, &unit_of)
}

/// An anonymous scratch file: created in the system's temporary directory and unlinked
/// at once, so nothing is left behind whatever becomes of the process (the open handle
/// keeps it until dropped).
pub fn spool_file() -> std::io::Result<std::fs::File> {
    static NEXT: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let n = NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let path = std::env::temp_dir().join(format!("quadsim-spool-{}-{n}", std::process::id()));
    let file = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .create_new(true)
        .open(&path)?;
    std::fs::remove_file(&path)?;
    Ok(file)
}

/// A table written as Parquet (a file: [`crate::output::MetricsWriter`]'s spool) turned
/// into the columnar JSON of [`crate::output::Table::to_json`], byte for byte, one column
/// at a time: `{column_order, columns, rows, units}`, units from the fields' metadata.
pub fn write_table_json(
    parquet: impl ParquetSource,
    out: &mut impl Write,
) -> Result<(), StreamError> {
    let part = Part::open(parquet)?;
    let schema = Arc::clone(part.meta.schema());
    let unit = |name: &str| {
        let field = schema.field_with_name(name).ok()?;
        field.metadata().get("unit").cloned()
    };
    // Text columns that hold JSON say so, as their Parquet fields do.
    let encodings: Map<String, Value> = schema
        .fields()
        .iter()
        .filter_map(|f| {
            let e = f.metadata().get(ENCODING_KEY)?;
            Some((f.name().clone(), json!(e)))
        })
        .collect();
    let mut tail = Map::new();
    if !encodings.is_empty() {
        tail.insert("encodings".into(), Value::Object(encodings));
    }
    write_columnar(out, std::slice::from_ref(&part), None, tail, &unit)
}

/// Several runs stacked in long format (a comparison): a leading `controller` column
/// with each run's label, then the union of their columns; as columnar JSON.
pub fn write_stacked_json(
    runs: Vec<(String, Bytes)>,
    out: &mut impl Write,
) -> Result<(), StreamError> {
    let (labels, parts) = open_all(runs)?;
    write_columnar(out, &parts, Some(&labels), Map::new(), &unit_of)
}

type Opened = (Vec<String>, Vec<Part<Bytes>>);

fn open_all(runs: Vec<(String, Bytes)>) -> Result<Opened, StreamError> {
    let mut labels = Vec::new();
    let mut parts = Vec::new();
    for (label, bytes) in runs {
        labels.push(label);
        parts.push(Part::open(bytes)?);
    }
    Ok((labels, parts))
}

/// The same stack as Parquet (snappy, units in the fields' metadata, `metadata` in the
/// file's), written one record batch at a time: memory is the output plus one batch.
pub fn write_stacked_parquet(
    runs: Vec<(String, Bytes)>,
    metadata: Vec<(String, String)>,
) -> Result<Vec<u8>, StreamError> {
    let (labels, parts) = open_all(runs)?;
    let names = column_union(&parts);
    let mut fields = vec![Field::new("controller", DataType::Utf8, false)];
    for n in &names {
        // Nullable when some run lacks the column, or the column itself is nullable.
        let nullable = parts.iter().any(|p| match p.index_of(n) {
            None => true,
            Some(i) => p.meta.schema().field(i).is_nullable(),
        });
        fields.push(unit_field(n, DataType::Float64, nullable, unit_of(n)));
    }
    let (schema, props) = table_layout(fields, &metadata);
    let mut writer = ArrowWriter::try_new(Vec::new(), Arc::clone(&schema), Some(props.build()))?;
    for (label, part) in labels.iter().zip(&parts) {
        for batch in part.batches(None)? {
            let batch = batch?;
            let n = batch.num_rows();
            let mut arrays: Vec<ArrayRef> =
                vec![Arc::new(StringArray::from(vec![label.as_str(); n]))];
            for name in &names {
                arrays.push(match part.index_of(name) {
                    Some(i) => Arc::clone(batch.column(i)),
                    None => Arc::new(Float64Array::from(vec![None::<f64>; n])),
                });
            }
            writer.write(&RecordBatch::try_new(Arc::clone(&schema), arrays)?)?;
        }
    }
    Ok(writer.into_inner()?)
}
