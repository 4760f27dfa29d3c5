//! The full result as Parquet: one row per sample, one Float64 column per [`COLUMNS`]
//! entry (plus the nullable `min_clearance_m`), each field carrying its `unit` and
//! `description` in its metadata; the file's key-value metadata holds the scenario, the
//! summary, the engine version, the seed and the frame. Snappy-compressed (the one codec
//! built in, to keep C out of the build).

use std::collections::HashMap;
use std::sync::Arc;

use arrow_array::{Array, ArrayRef, Float64Array, RecordBatch};
use arrow_schema::{DataType, Field, Schema};
use parquet::arrow::ArrowWriter;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::basic::{Compression, Encoding};
use parquet::file::metadata::KeyValue;
use parquet::file::properties::WriterProperties;

use quadsim_core::RunSummary;

use super::columns::{CLEARANCE_COLUMN, COLUMNS, Trajectory};
use super::summary::{ResultMeta, summary_json};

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

/// Encodes a result as Parquet bytes. Takes the trajectory by value: its columns become
/// the Arrow arrays without a copy (2 MB for a 50 s run at 100 Hz).
pub fn write_parquet(
    meta: &ResultMeta,
    summary: &RunSummary,
    t: Trajectory,
) -> Result<Vec<u8>, ParquetError> {
    let mut fields: Vec<Field> = COLUMNS
        .iter()
        .map(|c| field(c.name, c.unit, c.description, false))
        .collect();
    fields.push(field(
        CLEARANCE_COLUMN.0,
        CLEARANCE_COLUMN.1,
        CLEARANCE_COLUMN.2,
        true,
    ));
    let kv = vec![
        ("quadsim.scenario", meta.scenario_json.clone()),
        ("quadsim.summary", summary_json(meta, summary).to_string()),
        ("quadsim.engine_version", meta.engine_version.clone()),
        ("quadsim.seed", meta.seed.to_string()),
        ("quadsim.scenario_hash", meta.scenario_hash.clone()),
        ("quadsim.controller", meta.controller.clone()),
        ("quadsim.frame", "NED".to_string()),
        ("quadsim.euler_order", "ZYX".to_string()),
    ];
    let schema = Arc::new(
        Schema::new(fields).with_metadata(
            kv.iter()
                .map(|(k, v)| (k.to_string(), v.clone()))
                .collect::<HashMap<String, String>>(),
        ),
    );
    let mut arrays: Vec<ArrayRef> = t
        .columns
        .into_iter()
        .map(|c| Arc::new(Float64Array::from(c)) as ArrayRef)
        .collect();
    arrays.push(Arc::new(Float64Array::from(t.clearance)));
    let batch = RecordBatch::try_new(Arc::clone(&schema), arrays)?;
    // Simulated floats barely repeat: dictionaries cost time and then fall back, and
    // snappy finds little in raw IEEE bytes. BYTE_STREAM_SPLIT groups each byte position
    // (exponents together), which snappy does compress. Measured on the 50 s report result
    // (BENCHMARKS.md): 1.45 MB in 4.9 ms before, 1.00 MB in 2.7 ms with this.
    let props = WriterProperties::builder()
        .set_dictionary_enabled(false)
        .set_encoding(Encoding::BYTE_STREAM_SPLIT)
        .set_compression(Compression::SNAPPY)
        .set_key_value_metadata(Some(
            kv.into_iter()
                .map(|(k, v)| KeyValue::new(k.to_string(), v))
                .collect(),
        ))
        .build();
    let mut writer = ArrowWriter::try_new(Vec::new(), schema, Some(props))?;
    writer.write(&batch)?;
    Ok(writer.into_inner()?)
}

/// Columns by name, in file order.
pub type NamedColumns = Vec<(String, Vec<f64>)>;

/// Reads Parquet bytes back: (column name → values with nulls as NaN, key-value metadata).
/// For tests and tools.
pub fn read_parquet_columns(
    bytes: Vec<u8>,
) -> Result<(NamedColumns, HashMap<String, String>), ParquetError> {
    let builder = ParquetRecordBatchReaderBuilder::try_new(bytes::Bytes::from(bytes))?;
    let kv: HashMap<String, String> = builder
        .metadata()
        .file_metadata()
        .key_value_metadata()
        .map(|v| {
            v.iter()
                .map(|k| (k.key.clone(), k.value.clone().unwrap_or_default()))
                .collect()
        })
        .unwrap_or_default();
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
            }
        }
    }
    Ok((out, kv))
}
