//! Run outputs: the column table shared by every format, a collecting observer, the
//! summary as JSON, the full result as columnar JSON or Parquet. Knows nothing of HTTP.

mod columns;
mod parquet;
mod summary;
mod tables;

pub use self::columns::{CLEARANCE_COLUMN, COLUMNS, Column, Trajectory, TrajectoryCollector};
pub use self::parquet::{NamedColumns, ParquetError, read_parquet_columns, write_parquet};
pub use self::summary::{ResultMeta, result_json, summary_json};
pub use self::tables::{
    ColumnData, Table, TableColumn, column_names, is_text, read_text_column, run_result_json,
    run_table, stack_runs,
};
