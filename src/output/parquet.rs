//! The full result as Parquet: one row per sample, one Float64 column per [`COLUMNS`]
//! entry (plus the nullable `min_clearance_m`), each field carrying its `unit` and
//! `description` in its metadata; the file's key-value metadata holds the scenario, the
//! summary, the engine version, the seed, the frame and every column's unit
//! (`quadsim.units`). Snappy-compressed (the one codec
//! built in, to keep C out of the build).

use std::collections::HashMap;
use std::io::Write;
use std::sync::Arc;

use arrow_array::{Array, ArrayRef, Float64Array, Int64Array, RecordBatch};
use arrow_schema::{DataType, Field, Schema};
use parquet::arrow::ArrowWriter;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::basic::{Compression, Encoding};
use parquet::file::metadata::KeyValue;
use parquet::file::properties::WriterProperties;

use quadsim_core::{RunSummary, Sample};

use super::columns::{CLEARANCE_COLUMN, ColumnSet, Trajectory};
use super::summary::{ResultMeta, summary_json};
use serde_json::{Map, Value, json};

/// Writing or reading Parquet failed.
#[derive(Debug, thiserror::Error)]
pub enum ParquetError {
    /// From the parquet crate.
    #[error("parquet: {0}")]
    Parquet(#[from] parquet::errors::ParquetError),
    /// From arrow.
    #[error("arrow: {0}")]
    Arrow(#[from] arrow_schema::ArrowError),
}

fn field(name: &str, unit: &str, description: &str, nullable: bool) -> Field {
    Field::new(name, DataType::Float64, nullable).with_metadata(HashMap::from([
        ("unit".to_string(), unit.to_string()),
        ("description".to_string(), description.to_string()),
    ]))
}

/// The key of a Parquet file's key-value metadata that holds `{column: unit}` as JSON:
/// the units where every reader finds them (polars and DuckDB read no Arrow field
/// metadata; DuckDB's `parquet_kv_metadata` reads this).
pub const UNITS_KEY: &str = "quadsim.units";

/// `metadata` with [`UNITS_KEY`] set from the `unit` of each of `fields` that has one (an
/// entry already there, as in a table read back from a file, is replaced).
pub(super) fn with_units(fields: &[Field], metadata: &[(String, String)]) -> Vec<(String, String)> {
    let units: Map<String, Value> = fields
        .iter()
        .filter_map(|f| Some((f.name().clone(), json!(f.metadata().get("unit")?))))
        .collect();
    metadata
        .iter()
        .filter(|(k, _)| k != UNITS_KEY)
        .cloned()
        .chain([(UNITS_KEY.to_string(), Value::Object(units).to_string())])
        .collect()
}

/// Rows buffered before they are encoded: 8 192 rows × 48 columns × 8 bytes ≈ 3 MiB.
const CHUNK_ROWS: usize = 8192;

/// Rows per row group: 65 536 rows (≈ 13 MB of samples, ≈ 1.3 MB encoded) bound what the
/// writer holds while a long run streams to a file, and let readers decode a group at a
/// time.
const ROW_GROUP_ROWS: usize = 65_536;

/// The key-value metadata known before a run ends (the summary is added at the end; the
/// units, from the fields, by [`with_units`]).
fn provenance(meta: &ResultMeta) -> Vec<(String, String)> {
    [
        ("quadsim.scenario", meta.scenario_json.clone()),
        ("quadsim.engine_version", meta.engine_version.clone()),
        ("quadsim.seed", meta.seed.to_string()),
        ("quadsim.scenario_hash", meta.scenario_hash.clone()),
        ("quadsim.controller", meta.controller.clone()),
        ("quadsim.frame", "NED".to_string()),
        ("quadsim.euler_order", "ZYX".to_string()),
    ]
    .map(|(k, v)| (k.to_string(), v))
    .into()
}

/// A result's Parquet, written as the run goes: samples are buffered 8 192 at a
/// time and encoded into row groups of 65 536 rows, so memory is flat in the run's
/// length whatever `W` is (a file for the CLI, a `Vec` for the worker, which must hold the
/// bytes anyway). [`ParquetSink::finish`] adds the summary and writes the footer.
pub struct ParquetSink<W: Write + Send> {
    writer: ArrowWriter<W>,
    schema: Arc<Schema>,
    buffer: Trajectory,
}

impl<W: Write + Send> ParquetSink<W> {
    /// A sink writing to `out`; `rows`: the run's expected rows (sizes the buffer).
    pub fn new(
        out: W,
        meta: &ResultMeta,
        set: ColumnSet,
        rows: usize,
    ) -> Result<ParquetSink<W>, ParquetError> {
        let mut fields: Vec<Field> = set
            .columns()
            .map(|c| field(c.name, c.unit, c.description, false))
            .collect();
        fields.push(field(
            CLEARANCE_COLUMN.0,
            CLEARANCE_COLUMN.1,
            CLEARANCE_COLUMN.2,
            true,
        ));
        let kv = with_units(&fields, &provenance(meta));
        let schema = Arc::new(
            Schema::new(fields).with_metadata(kv.iter().cloned().collect::<HashMap<_, _>>()),
        );
        // Simulated floats barely repeat: dictionaries cost time and then fall back, and
        // snappy finds little in raw IEEE bytes. BYTE_STREAM_SPLIT groups each byte
        // position (exponents together), which snappy does compress. Measured on the 50 s
        // report result (BENCHMARKS.md): 1.45 MB in 4.9 ms before, 1.00 MB in 2.7 ms.
        let props = WriterProperties::builder()
            .set_dictionary_enabled(false)
            .set_encoding(Encoding::BYTE_STREAM_SPLIT)
            .set_compression(Compression::SNAPPY)
            .set_max_row_group_row_count(Some(ROW_GROUP_ROWS))
            .set_key_value_metadata(Some(
                kv.into_iter().map(|(k, v)| KeyValue::new(k, v)).collect(),
            ))
            .build();
        // The Arrow schema (field units, and the summary in its metadata, where pyarrow's
        // `table.schema.metadata` finds it) is embedded at `finish`, once the summary is
        // known: the writer would otherwise embed it now, without.
        let writer = ArrowWriter::try_new_with_options(
            out,
            Arc::clone(&schema),
            parquet::arrow::arrow_writer::ArrowWriterOptions::new()
                .with_properties(props)
                .with_skip_arrow_metadata(true),
        )?;
        Ok(ParquetSink {
            writer,
            schema,
            buffer: Trajectory::with_capacity(set, rows.min(CHUNK_ROWS)),
        })
    }

    /// Adds one sample (encoding a chunk when the buffer is full).
    pub fn push(&mut self, sample: &Sample) -> Result<(), ParquetError> {
        self.buffer.push(sample);
        if self.buffer.len() >= CHUNK_ROWS {
            let set = self.buffer.set;
            let full =
                std::mem::replace(&mut self.buffer, Trajectory::with_capacity(set, CHUNK_ROWS));
            self.write(full)?;
        }
        Ok(())
    }

    /// Encodes `t` (its columns become the Arrow arrays without a copy).
    pub fn write(&mut self, t: Trajectory) -> Result<(), ParquetError> {
        if t.is_empty() {
            return Ok(());
        }
        let mut arrays: Vec<ArrayRef> = t
            .columns
            .into_iter()
            .map(|c| Arc::new(Float64Array::from(c)) as ArrayRef)
            .collect();
        arrays.push(Arc::new(Float64Array::from(t.clearance)));
        let batch = RecordBatch::try_new(Arc::clone(&self.schema), arrays)?;
        // In chunks of the streamed size (zero-copy slices): the writer then sees the same
        // sequence of batches however the rows arrived, and writes the same bytes.
        let mut at = 0;
        while at < batch.num_rows() {
            let n = CHUNK_ROWS.min(batch.num_rows() - at);
            self.writer.write(&batch.slice(at, n))?;
            at += n;
        }
        Ok(())
    }

    /// Writes what is buffered, the summary and the footer; returns the output.
    pub fn finish(mut self, meta: &ResultMeta, summary: &RunSummary) -> Result<W, ParquetError> {
        let rest = std::mem::take(&mut self.buffer);
        self.write(rest)?;
        let summary = summary_json(meta, summary).to_string();
        let mut metadata = self.schema.metadata().clone();
        metadata.insert("quadsim.summary".to_string(), summary.clone());
        let complete = Schema::new(self.schema.fields().clone()).with_metadata(metadata);
        self.writer.append_key_value_metadata(KeyValue::new(
            parquet::arrow::ARROW_SCHEMA_META_KEY.to_string(),
            parquet::arrow::encode_arrow_schema(&complete),
        ));
        self.writer
            .append_key_value_metadata(KeyValue::new("quadsim.summary".to_string(), summary));
        Ok(self.writer.into_inner()?)
    }
}

/// Encodes a collected result as Parquet bytes (the same bytes as a [`ParquetSink`] fed
/// sample by sample). Takes the trajectory by value: its columns become the arrays.
pub fn write_parquet(
    meta: &ResultMeta,
    summary: &RunSummary,
    t: Trajectory,
) -> Result<Vec<u8>, ParquetError> {
    let mut sink = ParquetSink::new(Vec::new(), meta, t.set, 0)?;
    sink.write(t)?;
    sink.finish(meta, summary)
}

/// A Parquet file's key-value metadata as a map (a key without a value maps to "").
pub(super) fn key_values(m: &parquet::file::metadata::ParquetMetaData) -> HashMap<String, String> {
    m.file_metadata()
        .key_value_metadata()
        .map(|v| {
            v.iter()
                .map(|k| (k.key.clone(), k.value.clone().unwrap_or_default()))
                .collect()
        })
        .unwrap_or_default()
}

/// Columns by name, in file order.
pub type NamedColumns = Vec<(String, Vec<f64>)>;

/// Reads Parquet bytes back: (column name → values with nulls as NaN, key-value metadata).
/// For tests and tools.
pub fn read_parquet_columns(
    bytes: Vec<u8>,
) -> Result<(NamedColumns, HashMap<String, String>), ParquetError> {
    let builder = ParquetRecordBatchReaderBuilder::try_new(bytes::Bytes::from(bytes))?;
    let kv = key_values(builder.metadata());
    let schema = builder.schema().clone();
    let mut out: Vec<(String, Vec<f64>)> = schema
        .fields()
        .iter()
        .map(|f| (f.name().clone(), Vec::new()))
        .collect();
    for batch in builder.build()? {
        let batch = batch?;
        for (i, col) in batch.columns().iter().enumerate() {
            if let Some(a) = col.as_any().downcast_ref::<Float64Array>() {
                out[i]
                    .1
                    .extend((0..a.len()).map(|k| if a.is_null(k) { f64::NAN } else { a.value(k) }));
            } else if let Some(a) = col.as_any().downcast_ref::<Int64Array>() {
                // Counts and indices: exact in f64 below 2⁵³.
                out[i].1.extend((0..a.len()).map(|k| {
                    if a.is_null(k) {
                        f64::NAN
                    } else {
                        a.value(k) as f64
                    }
                }));
            }
        }
    }
    Ok((out, kv))
}
