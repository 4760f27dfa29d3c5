//! Tables of named, typed columns rendered as columnar JSON or Parquet: the shape of the
//! comparison results (every controller's samples, long format with a `controller`
//! column) and of a batch's metrics (one row per job). Also renders a stored run result
//! (Parquet) back to the columnar JSON of [`super::result_json`].

use std::collections::HashMap;
use std::sync::Arc;

use arrow_array::{Array, ArrayRef, Float64Array, Int64Array, RecordBatch, StringArray};
use arrow_schema::{DataType, Field, Schema, SchemaRef};
use parquet::arrow::ArrowWriter;
use parquet::basic::Compression;
use parquet::file::metadata::KeyValue;
use parquet::file::properties::{WriterProperties, WriterPropertiesBuilder};
use serde_json::{Map, Value, json};

use super::columns::{CLEARANCE_COLUMN, every_column};
use super::parquet::{ParquetError, read_parquet_columns, with_units};

/// One column's values.
#[derive(Clone, Debug, PartialEq)]
pub enum ColumnData {
    /// Numbers; `None` is null.
    Number(Vec<Option<f64>>),
    /// Counts and indices (Int64 in Parquet, integers in JSON); `None` is null.
    Integer(Vec<Option<i64>>),
    /// Text; `None` is null.
    Text(Vec<Option<String>>),
}

impl ColumnData {
    fn len(&self) -> usize {
        match self {
            ColumnData::Number(v) => v.len(),
            ColumnData::Integer(v) => v.len(),
            ColumnData::Text(v) => v.len(),
        }
    }

    /// Row `k` as JSON (null for a missing or non-finite value).
    pub fn json_at(&self, k: usize) -> Value {
        match self {
            ColumnData::Number(v) => num(v[k]),
            ColumnData::Integer(v) => v[k].map_or(Value::Null, |x| json!(x)),
            ColumnData::Text(v) => v[k].clone().map_or(Value::Null, Value::String),
        }
    }

    /// The Arrow type of the column.
    pub(super) fn data_type(&self) -> DataType {
        match self {
            ColumnData::Number(_) => DataType::Float64,
            ColumnData::Integer(_) => DataType::Int64,
            ColumnData::Text(_) => DataType::Utf8,
        }
    }

    fn has_null(&self) -> bool {
        match self {
            ColumnData::Number(v) => v.iter().any(Option::is_none),
            ColumnData::Integer(v) => v.iter().any(Option::is_none),
            ColumnData::Text(v) => v.iter().any(Option::is_none),
        }
    }

    /// The column as an Arrow array.
    pub(super) fn to_array(&self) -> ArrayRef {
        match self {
            ColumnData::Number(v) => Arc::new(Float64Array::from(v.clone())),
            ColumnData::Integer(v) => Arc::new(Int64Array::from(v.clone())),
            ColumnData::Text(v) => Arc::new(StringArray::from(v.clone())),
        }
    }
}

/// A named column with an optional unit.
#[derive(Clone, Debug, PartialEq)]
pub struct TableColumn {
    /// snake_case name.
    pub name: String,
    /// Unit, when it has one.
    pub unit: Option<String>,
    /// Values.
    pub data: ColumnData,
    /// Text that is JSON (a swept object, a mixed list of values): Parquet's field
    /// metadata and the JSON table's `encodings` say so (`"json"`).
    pub json_text: bool,
}

/// A table plus file-level metadata.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Table {
    /// Columns, all of one length.
    pub columns: Vec<TableColumn>,
    /// Key-value metadata (Parquet) / `meta` object (JSON).
    pub metadata: Vec<(String, String)>,
}

fn num(x: Option<f64>) -> Value {
    match x {
        Some(v) if v.is_finite() => json!(v),
        _ => Value::Null,
    }
}

impl Table {
    /// Rows.
    pub fn rows(&self) -> usize {
        self.columns.first().map_or(0, |c| c.data.len())
    }

    /// `{"units": {...}, "columns": {...}}`, column order kept in a separate `column_order`.
    pub fn to_json(&self) -> Value {
        let mut columns = Map::new();
        let mut units = Map::new();
        let mut encodings = Map::new();
        let mut order = Vec::new();
        for c in &self.columns {
            order.push(json!(c.name));
            if let Some(u) = &c.unit {
                units.insert(c.name.clone(), json!(u));
            }
            let values = (0..c.data.len()).map(|k| c.data.json_at(k)).collect();
            if c.json_text {
                encodings.insert(c.name.clone(), json!(JSON_ENCODING));
            }
            columns.insert(c.name.clone(), Value::Array(values));
        }
        let mut doc = json!({ "rows": self.rows(), "column_order": order, "units": units, "columns": columns });
        if !encodings.is_empty() {
            doc["encodings"] = Value::Object(encodings);
        }
        doc
    }

    /// Snappy Parquet, units in each field's metadata.
    pub fn to_parquet(&self) -> Result<Vec<u8>, ParquetError> {
        let fields: Vec<Field> = self
            .columns
            .iter()
            .map(|c| {
                let field = unit_field(
                    &c.name,
                    c.data.data_type(),
                    c.data.has_null(),
                    c.unit.clone(),
                );
                if c.json_text {
                    json_field(field)
                } else {
                    field
                }
            })
            .collect();
        let (schema, props) = table_layout(fields, &self.metadata);
        let arrays: Vec<ArrayRef> = self.columns.iter().map(|c| c.data.to_array()).collect();
        let batch = RecordBatch::try_new(Arc::clone(&schema), arrays)?;
        let mut writer = ArrowWriter::try_new(Vec::new(), schema, Some(props.build()))?;
        writer.write(&batch)?;
        Ok(writer.into_inner()?)
    }
}

/// A table's Arrow schema (its fields, and `metadata` as the schema's, where pyarrow's
/// `schema.metadata` finds it) and its writer properties (snappy, the one codec built in,
/// and `metadata` as the file's key-value metadata); both with the units entry.
pub(super) fn table_layout(
    fields: Vec<Field>,
    metadata: &[(String, String)],
) -> (SchemaRef, WriterPropertiesBuilder) {
    let metadata = with_units(&fields, metadata);
    let props = WriterProperties::builder()
        .set_compression(Compression::SNAPPY)
        .set_key_value_metadata(Some(
            metadata
                .iter()
                .map(|(k, v)| KeyValue::new(k.clone(), v.clone()))
                .collect(),
        ));
    let schema = Arc::new(
        Schema::new(fields).with_metadata(metadata.into_iter().collect::<HashMap<_, _>>()),
    );
    (schema, props)
}

/// A field with its unit, when it has one, in its metadata.
pub(super) fn unit_field(name: &str, ty: DataType, nullable: bool, unit: Option<String>) -> Field {
    let meta: HashMap<String, String> = unit
        .map(|u| HashMap::from([("unit".to_string(), u)]))
        .unwrap_or_default();
    Field::new(name, ty, nullable).with_metadata(meta)
}

/// A table cell as text for a terminal: `-` for null, a count whole, a number to four
/// decimals (or three significant digits in exponent form when tiny or huge), a string
/// itself, anything else its JSON.
pub fn cell_text(v: &Value) -> String {
    match v {
        Value::Null => "-".into(),
        Value::Number(n) => match n.as_f64() {
            Some(x) if n.is_u64() || n.is_i64() => format!("{x:.0}"),
            Some(x) if x != 0.0 && (x.abs() < 1e-3 || x.abs() >= 1e6) => format!("{x:.3e}"),
            Some(x) => format!("{x:.4}"),
            None => n.to_string(),
        },
        Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

/// Rows of cells as aligned text: each column as wide as its widest cell, two spaces
/// between columns, a line per row (trailing spaces trimmed).
pub fn aligned(lines: &[Vec<String>]) -> String {
    let columns = lines.iter().map(Vec::len).max().unwrap_or(0);
    let widths: Vec<usize> = (0..columns)
        .map(|c| {
            lines
                .iter()
                .filter_map(|l| l.get(c))
                .map(|cell| cell.chars().count())
                .max()
                .unwrap_or(0)
        })
        .collect();
    let mut out = String::new();
    for line in lines {
        let cells: Vec<String> = line
            .iter()
            .zip(&widths)
            .map(|(cell, w)| format!("{cell:<w$}"))
            .collect();
        out.push_str(cells.join("  ").trim_end());
        out.push('\n');
    }
    out
}

/// The field metadata key that marks a text column holding JSON, and its value.
pub const ENCODING_KEY: &str = "quadsim.encoding";
/// See [`ENCODING_KEY`].
pub const JSON_ENCODING: &str = "json";

/// `field` marked as holding JSON text.
pub(super) fn json_field(field: Field) -> Field {
    let mut meta = field.metadata().clone();
    meta.insert(ENCODING_KEY.to_string(), JSON_ENCODING.to_string());
    field.with_metadata(meta)
}

/// The unit of a result column, from the column table.
pub(super) fn unit_of(name: &str) -> Option<String> {
    every_column()
        .find(|c| c.name == name)
        .map(|c| c.unit.to_string())
        .or_else(|| (name == CLEARANCE_COLUMN.0).then(|| CLEARANCE_COLUMN.1.to_string()))
}

/// A stored run result as a table (NaN in Parquet's nullable clearance becomes null).
pub fn run_table(parquet: Vec<u8>) -> Result<Table, ParquetError> {
    let (columns, kv) = read_parquet_columns(parquet)?;
    let mut metadata: Vec<(String, String)> = kv.into_iter().collect();
    metadata.sort();
    Ok(Table {
        columns: columns
            .into_iter()
            .map(|(name, values)| TableColumn {
                unit: unit_of(&name),
                data: ColumnData::Number(
                    values
                        .into_iter()
                        .map(|x| if x.is_nan() { None } else { Some(x) })
                        .collect(),
                ),
                json_text: false,
                name,
            })
            .collect(),
        metadata,
    })
}

/// Several runs' tables stacked in long format with a leading `controller` column.
pub fn stack_runs(runs: Vec<(String, Table)>, metadata: Vec<(String, String)>) -> Table {
    let mut out: Vec<TableColumn> = vec![TableColumn {
        name: "controller".into(),
        unit: None,
        data: ColumnData::Text(Vec::new()),
        json_text: false,
    }];
    for (label, table) in runs {
        let n = table.rows();
        if let ColumnData::Text(v) = &mut out[0].data {
            v.extend(std::iter::repeat_n(Some(label.clone()), n));
        }
        for col in table.columns {
            let slot = match out.iter().position(|c| c.name == col.name) {
                Some(i) => i,
                None => {
                    // A column first seen now: earlier rows have no value.
                    let earlier = out[0].data.len() - n;
                    out.push(TableColumn {
                        name: col.name.clone(),
                        unit: col.unit.clone(),
                        data: ColumnData::Number(vec![None; earlier]),
                        json_text: false,
                    });
                    out.len() - 1
                }
            };
            if let (ColumnData::Number(dst), ColumnData::Number(src)) =
                (&mut out[slot].data, col.data)
            {
                dst.extend(src);
            }
        }
    }
    Table {
        columns: out,
        metadata,
    }
}

/// Names of the Parquet columns, for the tests.
pub fn column_names(t: &Table) -> Vec<&str> {
    t.columns.iter().map(|c| c.name.as_str()).collect()
}

/// True if the column is textual.
pub fn is_text(c: &TableColumn) -> bool {
    matches!(c.data, ColumnData::Text(_))
}

/// Reads a text column from Parquet bytes (tests and tools).
pub fn read_text_column(bytes: Vec<u8>, name: &str) -> Result<Vec<Option<String>>, ParquetError> {
    let builder = parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(
        bytes::Bytes::from(bytes),
    )?;
    let index = builder.schema().index_of(name)?;
    let mut out = Vec::new();
    for batch in builder.build()? {
        let batch = batch?;
        if let Some(a) = batch.column(index).as_any().downcast_ref::<StringArray>() {
            out.extend((0..a.len()).map(|i| {
                if a.is_null(i) {
                    None
                } else {
                    Some(a.value(i).to_string())
                }
            }));
        }
    }
    Ok(out)
}
